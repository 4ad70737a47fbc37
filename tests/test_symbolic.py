"""The symbolic description agrees with the numeric measurement of a solved profile."""

import casadi as ca
import numpy as np

from formulations import solve
from problems.symbolic import SymbolicGrid


def test_symbolic_expressions_match_the_exact_metrics(scenarios):
    r = solve(scenarios["paper"], "lp")
    p = r.problem
    G = SymbolicGrid(p.n)
    f = ca.Function("f", [G.b, G.a, G.v, G.ds, G.v_f],
                    [G.dynamics(), G.velocity_link(), G.jerk_exact(), G.pseudo_jerk(), G.jerk_linearized(),
                     G.passing_time(), G.accel_of_b()])
    dyn, link, jerk, pseudo, lin, t, a_of_b = (np.asarray(x).ravel()
                                               for x in f(r.b, r.a, r.v, p.ds, r.v_f))
    np.testing.assert_allclose(dyn, 0.0, atol=1e-12, err_msg="dynamics row on the LP solution")
    np.testing.assert_allclose(link, 0.0, atol=1e-12)
    np.testing.assert_allclose(jerk, r.jerk[:-1], rtol=1e-12, atol=1e-12, err_msg="exact jerk vs metrics")
    np.testing.assert_allclose(pseudo * r.v[:-1], r.jerk[:-1], rtol=1e-12, atol=1e-12)  # j = v * j_pseudo
    # the linearised jerk bounds the exact one: |j_lin| >= |j| because v_f >= v (eq. 17)
    assert np.all(np.abs(lin) >= np.abs(jerk) - 1e-12) and np.all(np.abs(lin) <= 0.8 + 1e-9)
    np.testing.assert_allclose(t, r.t, rtol=1e-12, err_msg="passing time vs metrics")
    np.testing.assert_allclose(a_of_b[1:], r.a[1:], rtol=1e-12, atol=1e-12)


def test_velocity_form_is_the_same_problem(scenarios):
    """The NLP's b = v^2 substitution: objective and dynamics over (v, a) equal those over (b, a)."""
    r = solve(scenarios["paper"], "nlp")
    p = r.problem
    G = SymbolicGrid(p.n)
    f = ca.Function("f", [G.b, G.a, G.v, G.ds, G.w],
                    [G.progress(), G.in_velocity(G.progress()), G.dynamics(), G.in_velocity(G.dynamics())])
    w = np.ones(p.n)
    obj_b, obj_v, dyn_b, dyn_v = (np.asarray(x).ravel() for x in f(r.b, r.a, r.v, p.ds, w))
    np.testing.assert_allclose(obj_v, obj_b, rtol=1e-14)
    np.testing.assert_allclose(obj_v, r.objective, rtol=1e-10, err_msg="the solver's objective (before clipping to the bounds)")
    np.testing.assert_allclose(dyn_v, dyn_b, atol=1e-12)
    np.testing.assert_allclose(dyn_v, 0.0, atol=1e-8, err_msg="dynamics on the NLP solution")
