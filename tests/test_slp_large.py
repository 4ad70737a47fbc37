"""``slp`` on fine grids: an LP whose point misses the exact jerk is no convergence, the acceptance
floor is the arithmetic's, tightened rows make the points exact, and ``banded_ipm`` solves the
sequence to N = 10 000 with iterations that barely grow."""

from __future__ import annotations

import numpy as np
import pytest

import formulations.slp as slp
from formulations import solve
from formulations.base import state_bounds
from formulations.slp import EXACT_TOL, UNIT_ROUNDOFF, Linearisation
from problems.families import scaling_problem
from problems.scenario import builtin_scenarios, load_scenario

BUILTINS = sorted(builtin_scenarios())


def _lin(problem, result):
    lb_b, ub_b, lb_a, ub_a = state_bounds(problem, result.v_ceiling)
    return Linearisation(problem, lb_b, ub_b, lb_a, ub_a, "zero", 0.01)


def _iterates_within_floor(problem, result):
    """Every accepted iterate's exact-jerk excess against its own floor (<= 0: accepted honestly)."""
    lin = _lin(problem, result)
    worst = -np.inf
    for b in result.extras["iterates_b"][1:]:  # LP 0 (the filtered LP's point) is taken unchecked
        a = lin.accel(b)
        worst = max(worst, float(np.max(lin.excess_rows(b, a) - lin.accept_tol(b))))
    return worst


def test_a_rejected_lp_is_no_convergence(monkeypatch):
    """The 30 m road with N = 3000 (1 cm segments): without re-solves LP 1's point misses the exact
    jerk by ~1.8e-9 m/s^3, over its floor (1.1e-9; 1.5e-7 before banded_simplex kept only snaps
    onto a bound that leave every row within its tolerance). The
    result keeps LP 0's plan, solved, but says it did not converge, which LP missed by how much,
    and the bench's row carries that."""
    from evaluation.bench.timing import timed_row

    monkeypatch.setattr(slp, "MAX_RETRIES", 0)
    p = scaling_problem(3000, "fixed_road")
    r = solve(p, "slp", solver="banded_simplex")
    assert r.status == "solved", r.message
    e = r.extras
    assert e["converged"] is False and e["stopped"] == "rejected"
    assert e["iterations"] == 1 and len(e["objectives"]) == 1  # LP 1 solved, not taken
    assert r.objective == pytest.approx(e["lp_objective"], rel=1e-12)  # LP 0's plan
    assert "not converged" in r.message and "converged after" not in r.message
    assert "LP 1's point misses the exact jerk by" in r.message and "the plan is LP 0's" in r.message
    miss = float(r.message.split("misses the exact jerk by ")[1].split(" ")[0])
    assert 1.1e-9 < miss < 1e-6  # above the floor (1.1e-9 here), far below the verdict's 1e-6
    row = timed_row([r.total_time], [r.total_time], [r.solve_time], 0.0, r)
    assert row["status"] == "solved" and row["note"].startswith("stopped early, not converged")


def test_rows_tightened_where_a_point_missed_converge_exactly():
    """The same grid with the default re-solves: the rows LP 1 missed are tightened by the
    simplex's margin, the sequence converges, every accepted iterate meets its floor, and it ends
    at the objective of highspy's sequence (whose points need no re-solve) to 1e-8 relative
    (measured 2.1e-9: the margin's cost on the tightened rows)."""
    p = scaling_problem(3000, "fixed_road")
    r, h = solve(p, "slp", solver="banded_simplex"), solve(p, "slp", solver="highspy")
    assert r.status == h.status == "solved", (r.message, h.message)
    assert r.extras["converged"] and r.extras["retried"] and r.extras["tightened_rows"] > 0
    assert h.extras["converged"] and not h.extras["retried"]
    assert _iterates_within_floor(p, r) <= 0.0
    assert r.metrics.max_jerk_violation <= 1e-9
    assert abs(r.objective - h.objective) <= 1e-8 * abs(h.objective)
    # 4.3 % better than the filtered LP: the plan it would have kept before
    assert r.extras["improvement"] > 0.04


def test_acceptance_floor_is_the_arithmetics():
    """accept_tol's floor 4u v_i T_i(b): on the 30 m road with N = 10 000 (3 mm) it is ~1.2e-8 m/s^3
    at 5 m/s (8u b^1.5 / ds^2), above EXACT_TOL, and of the size by which rounding b to doubles moves
    the exact jerk: random relative perturbations of one unit round-off move it by at most a
    quarter of the floor (u v T_i), and by a good part of that somewhere."""
    p = scaling_problem(10000, "fixed_road")
    lb_b, ub_b, lb_a, ub_a = state_bounds(p, p.v_max)
    lin = Linearisation(p, lb_b, ub_b, lb_a, ub_a, "zero", 0.01)
    b = np.full(p.n, 25.0)
    b[0] = p.v0**2
    tol = lin.accept_tol(b)
    ds = float(p.ds[1])
    assert np.all(tol >= EXACT_TOL)
    assert tol[1:-1] == pytest.approx(8 * UNIT_ROUNDOFF * 25.0**1.5 / ds**2, rel=1e-6)
    assert 1e-8 < tol[5000] < 1.5e-8
    # a smooth ramp and its exact perturbations (b (1 + d), |d| <= u, evaluated in extended precision)
    s = p.s
    b = 9.0 + 16.0 * (s / s[-1]) ** 2
    rng = np.random.default_rng(0)
    d = rng.uniform(-1.0, 1.0, p.n) * UNIT_ROUNDOFF
    bl = b.astype(np.longdouble)
    moved = bl * (1 + d.astype(np.longdouble))
    dsl = p.ds.astype(np.longdouble)

    def jerk(x):
        a = np.diff(x) / (2 * dsl)
        a = np.append(a, 0.0)
        return np.diff(a)[:-1] * np.sqrt(x[:-2]) / dsl[:-1]

    shift = np.abs(jerk(moved) - jerk(bl)).astype(float)
    quarter = lin.accept_tol(b)[:-1] / 4
    floor_part = (4 * UNIT_ROUNDOFF * np.sqrt(b[:-1]) * lin.row_terms(b))[:-1] / 4
    assert np.all(shift <= quarter * (1 + 1e-6))
    assert shift.max() >= 0.3 * floor_part.max()


@pytest.mark.parametrize("name", BUILTINS)
def test_banded_ipm_sequence_is_exact_and_at_the_simplex_optimum(name):
    """banded_ipm as slp's solver: every tangent row tightened by its margin, so every accepted
    iterate meets the exact jerk (measured: violation 0), converged, at the simplex's objective
    within 5e-8 relative (measured 3.6e-11 .. 8.9e-9: the margins and its 1e-6 gap_tol)."""
    p = load_scenario(name)
    r, ref = solve(p, "slp", solver="banded_ipm"), solve(p, "slp")
    assert r.status == ref.status == "solved", r.message
    assert r.extras["converged"] and r.extras["stopped"] == "gain"
    assert r.extras["tightened_rows"] == p.n - 1
    assert _iterates_within_floor(p, r) <= 0.0
    assert r.metrics.max_jerk_violation <= EXACT_TOL
    assert 0.0 <= (r.objective - ref.objective) / abs(ref.objective) <= 5e-8


def test_an_lp_failing_after_lp0_keeps_the_last_plan():
    """banded_ipm capped at 24 iterations on `normal` (LPs 0-1 need 16 and 23, LP 2 24): LP 2
    fails, and the result is LP 1's exact-feasible plan, solved but not converged, saying why."""
    p = load_scenario("normal")
    full = solve(p, "slp", solver="banded_ipm")
    assert full.extras["pivots"][:3] == [16, 23, 24]
    r = solve(p, "slp", solver="banded_ipm", solver_options={"max_iter": 24})
    assert r.status == "solved", r.message
    assert r.extras["converged"] is False and r.extras["stopped"] == "lp_failed"
    assert "LP 2 of the sequence: iteration limit reached" in r.message and "the plan is LP 1's" in r.message
    assert r.objective == pytest.approx(full.extras["objectives"][1], rel=1e-12)
    assert r.metrics.max_jerk_violation <= EXACT_TOL


def test_banded_ipm_solves_the_fine_road_to_n_10000():
    """The 30 m road with N = 10 000 (3 mm segments), where banded_simplex's own LP 0 point breaks the
    verdict (4.9e-5 m/s^3, failed): banded_ipm's sequence converges, exact-feasible, at highspy's
    objective (measured 5e-9 relative below it; 1e-7 allowed), and its iterations grow 2x over 10x
    N (125 at N = 1000, 253 here), each O(N)."""
    small, big = scaling_problem(1000, "fixed_road"), scaling_problem(10000, "fixed_road")
    rs, rb = solve(small, "slp", solver="banded_ipm"), solve(big, "slp", solver="banded_ipm")
    assert rs.status == rb.status == "solved", rb.message
    assert rs.extras["converged"] and rb.extras["converged"]
    assert rb.metrics.max_jerk_violation <= 1e-9
    assert _iterates_within_floor(big, rb) <= 0.0
    assert abs(rb.objective - (-101787.36974940685)) <= 1e-7 * 101787.4  # highspy's, measured once (7.9 s)
    assert sum(rb.extras["pivots"]) <= 2.5 * sum(rs.extras["pivots"])


def test_the_floor_never_accepts_what_the_verdict_fails():
    """On 0.01 mm segments 4u v T_i would be ~1e-5 m/s^3 at 5 m/s: the floor stops at half the
    verdict's tolerance (J_TOL max(1, |j|)), so an accepted point always passes the verdict."""
    from problems.model import J_TOL
    from problems.problem import Problem

    p = Problem.uniform(1e-5, 50, v_max=5.0, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=2.5, v0=5.0)
    lb_b, ub_b, lb_a, ub_a = state_bounds(p, p.v_max)
    lin = Linearisation(p, lb_b, ub_b, lb_a, ub_a, "zero", 0.01)
    b = np.full(p.n, 25.0)
    raw = 4 * UNIT_ROUNDOFF * 5.0 * lin.row_terms(b)
    assert raw.min() > 1e-6  # the arithmetic's floor alone would exceed the verdict's bar
    np.testing.assert_allclose(lin.accept_tol(b), 0.5 * J_TOL * 2.5)


def test_the_interior_points_coefficients_written_in_place_are_the_models():
    """_TangentIPM writes a new linearisation's coefficients into its kept table instead of
    evaluating the CasADi data again: the same table (to the rounding of adding and removing the
    old coefficient) as a fresh evaluation, and the same sequence as the model's numbers give."""
    from formulations import FORMULATIONS
    from formulations.solvers import solver_spec

    slp_form = FORMULATIONS["slp"]
    n = 60
    spec = solver_spec("banded_ipm", "lp")
    fast, fresh = slp_form._compile(n, spec, {}, "zero"), slp_form._compile(n, spec, {}, "zero")
    rng = np.random.default_rng(1)
    head = np.concatenate([rng.uniform(0.05, 0.5, n - 1), rng.uniform(0.5, 2.0, n)])
    for k in range(3):
        p = np.concatenate([head, rng.uniform(0.0, 50.0, 2 * (n - 1)) * np.repeat([1.0, -1.0], n - 1)])
        fast._evaluate(p)
        if k == 0:
            fast.data = None  # from here on the in-place path only: the data cannot be evaluated
        fresh._p = None
        fresh._base = None
        fresh._evaluate(p)
        np.testing.assert_allclose(fast._coef, fresh._coef, rtol=1e-14, atol=1e-12)
        assert fast._p.tobytes() == p.tobytes()
