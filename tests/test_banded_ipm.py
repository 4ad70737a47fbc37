"""jerkplan's banded interior point (``solver="banded_ipm"``) against HiGHS and analytic cases."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from formulations import SOLVERS, solve
from formulations.banded_ipm import BandedIPMProgram
from problems.errors import SolverUnavailableError, UnknownNameError
from problems.problem import Problem
from problems.scenario import builtin_scenarios, load_scenario
from problems.symbolic import SymbolicGrid

pytestmark = pytest.mark.skipif(not SOLVERS["banded_ipm"].available(), reason="no C compiler on this machine")


@pytest.mark.parametrize("name", sorted(builtin_scenarios()))
@pytest.mark.parametrize("formulation, reference", [("lp", "highspy"), ("qp", "piqp")])
def test_same_optimum_as_an_established_solver(formulation, reference, name):
    """The LP against HiGHS's simplex; the QP (in b alone, penalty pentadiagonal in b) against PIQP."""
    p = load_scenario(name)
    ref = solve(p, formulation, solver=reference)
    r = solve(p, formulation, solver="banded_ipm")
    assert r.solved, r.message
    assert "certified relative gap" in r.message
    # certified to gap_tol = 1e-8; it lands ~1e-10 (LP) and ~2e-9 (QP) from the reference
    np.testing.assert_allclose(r.objective, ref.objective, rtol=1e-8, err_msg=name)
    m = r.metrics
    assert m.max_v_violation <= 1e-9 and m.max_a_violation <= 1e-9, name
    if formulation == "lp":  # the LP's linearised jerk bounds the exact jerk
        assert m.max_jerk_violation <= 1e-9, name
    else:  # the penalty makes the QP's optimum unique: the profiles agree to the solvers' tolerances
        np.testing.assert_allclose(r.v, ref.v, atol=1e-5, err_msg=name)
    assert r.b[0] == p.v0**2 and r.a[0] == p.a0 and r.a[-1] == 0.0


def test_cruise_at_the_limit_is_the_analytic_optimum():
    """Start at the limit with a = 0 under a constant limit and no stop: b = v_max^2 everywhere."""
    s = np.linspace(0.0, 20.0, 81)
    p = Problem(s=s, v_max=4.0, a_min=-1.0, a_max=1.0, j_min=-1.0, j_max=1.0, v0=4.0, a0=0.0)
    r = solve(p, "lp", solver="banded_ipm")
    assert r.solved, r.message
    # certified within gap_tol = 1e-8 of sum b = 81 * 16, so b is within ~1e-8 of 16 and
    # a = db / (2 ds) within ~2e-8 (ds = 0.25)
    np.testing.assert_allclose(r.b, 16.0, atol=1e-8)
    np.testing.assert_allclose(r.a, 0.0, atol=5e-8)


def test_fine_grids_up_to_a_thousand_points():
    from evaluation.bench import scaling_problem

    for family in ("fixed_road", "fixed_ds"):
        p = scaling_problem(1000, family)
        ref = solve(p, "lp", solver="highspy")
        r = solve(p, "lp", solver="banded_ipm")
        assert r.solved, (family, r.message)
        np.testing.assert_allclose(r.objective, ref.objective, rtol=1e-8, err_msg=family)


def test_an_uncertifiable_gap_is_a_failure_not_a_solution():
    """With a gap tolerance below what rounding lets the dual bound reach, the answer is
    'failed' with the certified gap in the message, never 'solved'."""
    p = load_scenario("normal")
    r = solve(p, "lp", solver="banded_ipm", solver_options={"gap_tol": 1e-16})
    assert r.status == "failed", r.message
    assert "certifies a relative gap of" in r.message
    assert np.all(np.isnan(r.b))


def test_an_initial_state_that_leaves_the_bounds_is_infeasible():
    s = np.linspace(0.0, 10.0, 41)
    p = Problem(s=s, v_max=1.0, a_min=-1.0, a_max=1.0, j_min=-1.0, j_max=1.0, v0=1.0, a0=0.9)
    r = solve(p, "lp", solver="banded_ipm")
    assert r.status == "infeasible", r.message


def test_rows_must_be_banded_and_options_known():
    G = SymbolicGrid(5)
    far = ca.vertcat(G.b[0] - G.b[4])  # a row over five columns
    with pytest.raises(ValueError, match="three consecutive columns"):
        BandedIPMProgram(G.b, G.w, G.progress(), far, SOLVERS["banded_ipm"], "lp")
    with pytest.raises(UnknownNameError, match="gap_tol"):
        solve(load_scenario("normal"), "lp", solver="banded_ipm", solver_options={"tolerance": 1.0})


def test_without_a_compiler_it_is_unavailable_with_a_clear_message(monkeypatch):
    from formulations import solvers

    monkeypatch.setitem(solvers._AVAILABLE, ("native", "banded_ipm"), False)
    with pytest.raises(SolverUnavailableError, match="needs a C compiler"):
        solve(load_scenario("normal"), "lp", solver="banded_ipm")


def test_hessian_must_be_banded():
    G = SymbolicGrid(6)
    f = G.progress() + (G.b[0] - G.b[5]) ** 2  # couples columns five apart
    with pytest.raises(ValueError, match="two diagonals"):
        BandedIPMProgram(G.b, G.w, f, G.b[1:] - G.b[:-1], SOLVERS["banded_ipm"], "qp")
