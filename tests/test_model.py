"""The model as constraint blocks (problems/model.py): transcription, numbers, checks, the README's walk-through."""

import re
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from formulations import FORMULATIONS, solve
from formulations.lp import prefilter
from problems.metrics import profile_from
from problems.model import (ACCELERATION, B_ROUNDOFF, INITIAL_ACCELERATION, TERMINAL_ACCELERATION, Model, Numbers,
                            accel_of_b, dynamics, initial_speed, speed_ceiling)
from problems.problem import Problem
from problems.symbolic import SymbolicGrid

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_add_a_formulation_snippet_runs_and_matches_qp_linf(scenarios):
    text = README.read_text()
    snippet = re.search(r"<!-- add-a-formulation -->\s*```python\n(.*?)```", text, re.S).group(1)
    try:
        exec(compile(snippet, "README.md", "exec"), {})
        mine, ref = solve(scenarios["normal"], "my_linf"), solve(scenarios["normal"], "qp_linf")
    finally:
        FORMULATIONS.pop("my_linf", None)
    assert mine.status == ref.status == "solved"
    assert mine.objective == pytest.approx(ref.objective, rel=1e-12)
    assert mine.extras["psi"] == pytest.approx(ref.extras["psi"], rel=1e-9)
    np.testing.assert_allclose(mine.v, ref.v, atol=1e-9)


def _hand_written(form: str, n: int):
    """The rows as the formulations stated them by hand before the blocks (the paper's forms)."""
    G = SymbolicGrid(n)
    if form == "lp":  # eq. 16 in b alone: a_0 .. a_{N-2}, then the pseudo-jerk da/ds
        a = G.accel_of_b()
        return G.b, ca.vertcat(G.ds, G.w), G.progress(), ca.vertcat(a[:-1], (a[1:] - a[:-1]) / G.ds)
    if form == "qp":  # eq. 9: [b, a], the dynamics rows
        return (ca.vertcat(G.b, G.a), ca.vertcat(G.ds, G.w, G.w_smooth), G.progress() + G.smoothness(),
                G.dynamics())
    if form == "qp_linf":
        pj = G.pseudo_jerk()
        return (ca.vertcat(G.b, G.a, G.psi), ca.vertcat(G.ds, G.w, G.w_smooth), G.progress() + G.w_smooth * G.psi,
                ca.vertcat(G.dynamics(), pj - G.psi, pj + G.psi))
    if form == "lp_soft":  # [b, a, sv, sa, sj]: dynamics, soft jerk, soft acceleration, soft speed in b
        jr = G.jerk_linearized_rows()
        return (ca.vertcat(G.b, G.a, G.sv, G.sa, G.sj),
                ca.vertcat(G.ds, G.v_f, G.w, G.w_slack_v, G.w_slack_a, G.w_slack_j),
                G.progress() + G.w_slack_v * ca.sum1(G.sv) + G.w_slack_a * ca.sum1(G.sa) + G.w_slack_j * ca.sum1(G.sj),
                ca.vertcat(G.dynamics(), jr - G.sj * G.ds, jr + G.sj * G.ds, G.a - G.sa, G.a + G.sa, G.b - G.sv))
    # nlp, eq. 5 in [v, a]: dynamics from the second segment on, exact jerk times ds
    return (ca.vertcat(G.v, G.a), ca.vertcat(G.ds, G.w), G.in_velocity(G.progress()),
            ca.vertcat(G.in_velocity(G.dynamics())[1:], G.jerk_exact_rows()))


@pytest.mark.parametrize("form", ["lp", "qp", "qp_linf", "nlp", "lp_soft"])
def test_blocks_transcribe_to_the_hand_written_program(form):
    """Same unknowns, parameters, objective and rows, in the same order: equal to the last bit (the
    objective's value to round-off: the blocks add the penalties in another order)."""
    n = 7
    t = FORMULATIONS[form].model.transcribe(n)
    x, p, f, g = _hand_written(form, n)
    assert [str(s) for s in ca.vertsplit(t.x)] == [str(s) for s in ca.vertsplit(x)]
    assert [str(s) for s in ca.vertsplit(t.p)] == [str(s) for s in ca.vertsplit(p)]
    rng = np.random.default_rng(3)
    xv, pv = rng.uniform(0.1, 2.0, x.shape[0]), rng.uniform(0.1, 2.0, p.shape[0])
    # and the Hessian of the Lagrangian, Ipopt's: f and g share no node of an eliminated variable
    lam_m, lam_r = ca.SX.sym("l", t.g.shape[0]), ca.SX.sym("l", g.shape[0])
    lv = rng.normal(size=g.shape[0])
    mine = ca.Function("m", [t.x, t.p, lam_m], [t.f, t.g, ca.jacobian(t.g, t.x), ca.hessian(t.f, t.x)[0],
                                                ca.hessian(t.f + ca.dot(lam_m, t.g), t.x)[0]])
    ref = ca.Function("r", [x, p, lam_r], [f, g, ca.jacobian(g, x), ca.hessian(f, x)[0],
                                           ca.hessian(f + ca.dot(lam_r, g), x)[0]])
    (f_mine, *rest_mine), (f_ref, *rest_ref) = mine(xv, pv, lv), ref(xv, pv, lv)
    assert float(f_mine) == pytest.approx(float(f_ref), rel=1e-14)
    for a, b in zip(rest_mine, rest_ref):
        np.testing.assert_array_equal(np.asarray(ca.DM(a).full()), np.asarray(ca.DM(b).full()))


def test_numbers_of_the_lp_and_the_nlp(scenarios):
    p = scenarios["normal"]
    _, jerk, _ = prefilter(p)
    v_f = np.asarray(jerk.v_f)
    pval, lbx, ubx, lbg, ubg = FORMULATIONS["lp"].numbers(p, v_f)
    n = p.n
    assert lbx.shape == (n,) and lbg.shape == (2 * (n - 1),)
    assert lbx[0] == ubx[0] == p.v0**2 and np.array_equal(ubx[1:], v_f[1:] ** 2) and np.all(lbx[1:] == 0)
    assert lbg[0] == ubg[0] == p.a0  # the initial acceleration replaces the limits on the same element
    assert np.array_equal(lbg[1:n - 1], p.a_min[1:n - 1]) and np.array_equal(pval, np.concatenate([p.ds, np.ones(n)]))
    pval, lbx, ubx, lbg, ubg = FORMULATIONS["nlp"].numbers(p, v_f, a_end="free")
    assert lbx[0] == ubx[0] == p.v0 and lbx[1] == ubx[1] == np.sqrt(p.v0**2 + 2 * p.a0 * p.ds[0])
    assert lbx[2 * n - 1] == p.a_min[-1] and ubx[2 * n - 1] == p.a_max[-1]  # a_end="free": the limits
    np.testing.assert_array_equal(lbg, np.concatenate([np.zeros(n - 2), p.j_min[:-1] * p.ds]))


def test_accel_of_b_is_the_symbolic_expression_evaluated():
    rng = np.random.default_rng(0)
    ds = rng.uniform(1e-5, 2.0, 9)
    p = Problem(s=np.concatenate([[0.0], np.cumsum(ds)]), v_max=10.0, a_min=-1.0, a_max=1.0, j_min=-1.0, j_max=1.0,
                v0=1.0)
    b = rng.uniform(0.0, 50.0, 10)
    a = accel_of_b(p, b)
    G = SymbolicGrid(p.n)  # the numeric form and the symbolic one the models are built from agree bit for bit
    symbolic = np.asarray(ca.Function("a", [G.b, G.ds], [G.accel_of_b()])(b, p.ds)).ravel()
    np.testing.assert_array_equal(a, symbolic)
    np.testing.assert_array_equal(a[:-1], np.diff(b) / (2.0 * p.ds))
    assert a[-1] == 0.0


def test_a_model_with_an_undeclared_parameter_is_refused():
    bad = Model(unknowns=("b", "a"), params=("ds",), blocks=(dynamics(), ACCELERATION))  # progress needs w
    with pytest.raises(ValueError, match="neither unknowns nor parameters"):
        bad.transcribe(5)


def _stop_problem():
    """Four points 5 cm apart, braking at -0.1 m/s^2 to rest at a zero ceiling at the last one."""
    return Problem(s=np.array([0.0, 0.05, 0.1, 0.15]), v_max=np.array([1.0, 1.0, 1.0, 0.0]), a_min=-1.0, a_max=1.0,
                   j_min=-5.0, j_max=5.0, v0=float(np.sqrt(0.03)), a0=-0.1)


def test_a_dynamics_residual_of_1e8_mps2_that_hides_1e4_mps_is_a_breach():
    """Issue 11's FATROP class: at rest beside a zero ceiling, 3.7e-8 m/s^2 of dynamics residual on
    a 5 cm segment is the 6.1e-5 m/s the plan really has there; in m/s^2 it passes."""
    p = _stop_problem()
    lp = FORMULATIONS["lp"].model
    ctx = Numbers(ceiling=p.v_limit, weights=np.ones(p.n), v_f=p.v_limit)
    b = np.array([0.03, 0.02, 0.01, 0.0])
    honest = np.array([-0.1, -0.1, -0.1, 0.0])
    assert lp.breaches(p, profile_from(p, b, honest), ctx) == []
    hiding = honest.copy()
    hiding[2] += 3.7e-8  # b_2 + 2 ds a_2 = 3.7e-9: 6.1e-5 m/s, where the profile says 0
    found = lp.breaches(p, profile_from(p, b, hiding), ctx)
    assert [x.what for x in found] == ["dynamics in speed"]
    assert found[0].amount == pytest.approx(np.sqrt(3.7e-9), rel=1e-6) and found[0].s == pytest.approx(0.1)


def test_interior_point_round_off_at_rest_is_not_a_breach():
    """b ~ -1e-12 at rest, and b_i + 2 ds a_i ~ 1e-10 (a speed of 1e-5 m/s): within the solvers'
    tolerance on b (an Ipopt solution leaves 6e-6 m/s at rest), not a plan."""
    p = _stop_problem()
    model = Model(unknowns=("b", "a"), blocks=(dynamics(), speed_ceiling("b"), ACCELERATION, initial_speed("b"),
                                               INITIAL_ACCELERATION, TERMINAL_ACCELERATION))
    ctx = Numbers(ceiling=p.v_limit, weights=np.ones(p.n))
    b = np.array([0.03, 0.02, 0.01, -1e-12])
    a = np.array([-0.1, -0.1, -0.1 + 1e-10 / 0.1, 0.0])
    assert np.sqrt(B_ROUNDOFF) < np.sqrt(3.7e-9) / 1.5  # the allowance is well below the hiding case above
    assert model.breaches(p, profile_from(p, b, a), ctx) == []
