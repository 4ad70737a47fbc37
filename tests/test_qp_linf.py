"""``qp_linf``: one L-infinity bound on the pseudo-jerk, weighted (Autoware's Linf smoother)."""

from __future__ import annotations

import numpy as np
import pytest

from formulations import solve
from problems.errors import ProblemError
from problems.scenario import load_scenario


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
