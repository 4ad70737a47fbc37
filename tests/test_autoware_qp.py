"""``autoware_qp``: Autoware's jerk-filtered smoother, judged on the exact constraints."""

from __future__ import annotations

import pytest

from formulations import solve
from problems.errors import ProblemError, UnknownNameError
from problems.scenario import load_scenario


@pytest.mark.parametrize("name", ["normal", "wait", "stop"])
def test_default_weights_keep_jerk_and_bend_the_speed_limit_by_millimetres(name):
    """over_v = 1e5 on b's slack squared is cheap near a zero ceiling: b ~ 5e-5 is 7 mm/s over
    it; the jerk (w_over_j 2000 on its slack, and its cost) stays within the limit."""
    r = solve(load_scenario(name), "autoware_qp")
    assert r.status == "solved", r.message
    m = r.metrics
    assert 1e-3 < m.max_v_violation < 1e-2, m.max_v_violation
    assert m.max_jerk_violation < 1e-3 and m.max_a_violation < 1e-3
    assert m.max_dynamics_residual < 1e-6
    assert r.extras["b_min"] > -1e-6  # b may go below zero in this model; here it does not


def test_the_launch_weights_trade_the_jerk_limit_for_speed():
    """With the production override (jerk 0.1, over_j 200) the exact jerk leaves its limit by
    ~0.7 m/s^3, and the plan arrives sooner than the LP, whose jerk is exact."""
    p = load_scenario("normal")
    soft, lp = solve(p, "autoware_qp", weights="launch"), solve(p, "lp")
    assert soft.solved and lp.solved
    assert soft.metrics.max_jerk_violation > 0.5
    assert lp.metrics.max_jerk_violation < 1e-9
    assert soft.metrics.travel_time_s < lp.metrics.travel_time_s


def test_weights_are_validated():
    p = load_scenario("normal")
    with pytest.raises(UnknownNameError, match="weights 'x' is unknown"):
        solve(p, "autoware_qp", weights="x")
    with pytest.raises(ProblemError, match="w_over_v"):
        solve(p, "autoware_qp", w_over_v=-1.0)
    r = solve(p, "autoware_qp", w_over_v=1e9)  # a stiffer speed limit: the violation shrinks
    assert r.solved and r.metrics.max_v_violation < solve(p, "autoware_qp").metrics.max_v_violation
