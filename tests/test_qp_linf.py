"""``qp_linf``: one L-infinity bound on the pseudo-jerk, weighted (Autoware's Linf smoother)."""

from __future__ import annotations

import numpy as np
import pytest

from formulations import SOLVERS, solve
from problems.errors import ProblemError
from problems.families import scaling_problem
from problems.generator import property_problems
from problems.scenario import builtin_scenarios, load_scenario


@pytest.mark.parametrize("name", ["normal", "stop", "wait"])
def test_psi_is_the_largest_pseudo_jerk_and_shrinks_with_its_weight(name):
    p = load_scenario(name)
    psis, sums = [], []
    for w in (20.0, 200.0, 2000.0):
        r = solve(p, "qp_linf", w_smooth=w)
        assert r.status == "solved", r.message
        pj = np.abs(np.diff(r.a) / p.ds)
        # at the optimum psi sits on the largest |da/ds| (any larger psi costs w more)
        assert r.extras["psi"] == pytest.approx(pj.max(), rel=1e-6, abs=1e-9)
        assert r.metrics.max_v_violation <= 1e-6 and r.metrics.max_a_violation <= 1e-6
        psis.append(r.extras["psi"])
        sums.append(-float(np.sum(r.b)))
    # a larger weight on psi buys a smaller psi at the price of progress (-sum b grows)
    assert psis[0] >= psis[1] >= psis[2] and psis[0] > psis[2]
    assert sums[0] <= sums[1] <= sums[2]


def test_at_autowares_weight_the_exact_jerk_is_not_limited():
    """No jerk constraint: at w = 200 on normal the exact jerk leaves [-0.8, 0.8] by > 1 m/s^3."""
    r = solve(load_scenario("normal"), "qp_linf")
    assert r.solved and r.extras["w_smooth"] == 200.0
    assert r.metrics.max_jerk_violation > 1.0


def test_same_optimum_from_every_lp_solver():
    p = load_scenario("normal")
    ref = solve(p, "qp_linf", solver="highs")
    for s in ("piqp", "clp"):
        r = solve(p, "qp_linf", solver=s)
        assert r.solved, r.message
        assert r.objective == pytest.approx(ref.objective, rel=1e-6), s


def test_w_smooth_is_validated():
    with pytest.raises(ProblemError, match="w_smooth"):
        solve(load_scenario("normal"), "qp_linf", w_smooth=-1.0)


needs_native = pytest.mark.skipif(not SOLVERS["banded_ipm"].available(), reason="banded_ipm is not built here")


@needs_native
@pytest.mark.parametrize("a_end", ["zero", "free"])
def test_banded_ipm_reaches_highs_optimum_on_every_builtin(a_end):
    """banded_ipm on the bordered form ([b, a_{N-1}, psi], psi in every row): HiGHS's optimum
    (its objective to 1e-8 relative, the gap banded_ipm certifies; measured <= 1.7e-9), the same
    profile to 1e-5 m/s (measured 4.1e-6 on stop, a_end free: an interior point of an optimal
    face that is nearly flat there) and psi to 1e-6 1/s (2.2e-8), passing the exact-model verdict."""
    for name in builtin_scenarios():
        p = load_scenario(name)
        ref = solve(p, "qp_linf", solver="highs", a_end=a_end)
        r = solve(p, "qp_linf", solver="banded_ipm", a_end=a_end)
        assert r.status == ref.status, (name, r.message)
        if ref.status != "solved":
            continue
        assert r.solver == "banded_ipm" and r.message.startswith("banded_ipm: optimal"), (name, r.message)
        np.testing.assert_allclose(r.objective, ref.objective, rtol=1e-8, err_msg=name)
        np.testing.assert_allclose(r.v, ref.v, atol=1e-5, err_msg=name)
        np.testing.assert_allclose(r.extras["psi"], ref.extras["psi"], atol=1e-6, err_msg=name)
        # the verdict's checks hold: the dynamics between b and a, a_0 given, a_{N-1} as a_end says
        np.testing.assert_allclose(np.diff(r.b), 2 * r.a[:-1] * p.ds, atol=1e-9 * max(1.0, float(r.b.max())))
        assert r.a[0] == p.a0 and (a_end == "free" or r.a[-1] == 0.0)


@needs_native
def test_banded_ipm_agrees_with_highs_on_random_problems():
    """300 sampled problems (problems.generator.property_problems, both a_end): the same status,
    and where solved the same objective to 1e-8 of 1 + |objective| (measured <= 4.6e-9) and a plan the
    verdict passes; the profiles may differ where the optimum is not unique (0.11 m/s on one)."""
    for i, p in enumerate(property_problems(300, seed=5)):
        a_end = "zero" if i % 2 else "free"
        ref = solve(p, "qp_linf", solver="highs", a_end=a_end)
        r = solve(p, "qp_linf", solver="banded_ipm", a_end=a_end)
        assert r.status == ref.status, (i, r.message, ref.message)
        if r.status == "solved":
            # relative to 1 + |objective|, as the certified gap (objectives near 0 occur)
            assert abs(r.objective - ref.objective) <= 1e-8 * (1.0 + abs(ref.objective)), i
            assert r.metrics.max_v_violation <= 1e-6 and r.metrics.max_a_violation <= 1e-6, i


@needs_native
def test_banded_ipm_on_a_fine_grid_is_piqps_optimum():
    """The scaling family's 30 m road on 3000 points (the bench's case): PIQP's objective to 1e-8."""
    p = scaling_problem(3000, "fixed_road")
    ref = solve(p, "qp_linf", solver="piqp")
    r = solve(p, "qp_linf", solver="banded_ipm")
    assert r.solved and ref.solved, (r.message, ref.message)
    np.testing.assert_allclose(r.objective, ref.objective, rtol=1e-8)
    np.testing.assert_allclose(r.extras["psi"], ref.extras["psi"], rtol=1e-6)
