"""Infeasible and hard problems, the soft LP, and solver failures: never a crash, never a lie."""

import numpy as np
import pytest

from formulations import solve
from formulations.base import braking_check
from formulations.result import FAILED, INFEASIBLE, SOLVED
from problems import Problem, load_scenario

LIMITS = dict(a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8)


def short_stop():
    """v0 = 3 m/s and a stop at the end of a 2 m road: braking at -1 m/s^2 needs 4.5 m."""
    return Problem.uniform(0.1, 21, v_max=5.0, v0=3.0, v_terminal=0.0, **LIMITS)


def zero_limit_ahead():
    """A speed limit of 0 half a metre ahead of a vehicle at 3 m/s."""
    v_max = np.full(40, 5.0)
    v_max[5] = 0.0
    return Problem.uniform(0.1, 40, v_max=v_max, v0=3.0, **LIMITS)


def jerk_only_stop():
    """Feasible with infinite jerk (b: 4 - 2*1*2.4 < 0) but not with j_min = -0.2 from a0 = 0."""
    return Problem.uniform(0.1, 25, v_max=5.0, v0=2.0, v_terminal=0.0, a_min=-1.0, a_max=1.0, j_min=-0.2,
                           j_max=0.2)


@pytest.mark.parametrize("make", [short_stop, zero_limit_ahead])
@pytest.mark.parametrize("formulation", ["lp", "qp", "nlp"])
def test_infeasible_with_diagnosis(make, formulation):
    r = solve(make(), formulation)
    assert r.status == INFEASIBLE
    assert "cannot slow down" in r.message and "s = " in r.message and "limit" in r.message
    assert "\n" not in r.message
    assert not r.solved


def test_jerk_only_infeasible():
    p = jerk_only_stop()
    assert braking_check(p, p.v_limit, jerk=False)[0]
    ok, why = braking_check(p, p.v_limit, jerk=True)
    assert not ok and "j_min = -0.2" in why
    assert solve(p, "lp").status == INFEASIBLE
    assert solve(p, "nlp").status == INFEASIBLE
    qp = solve(p, "qp")  # the QP has no jerk row: it solves, and says the exact problem cannot be
    assert qp.status == SOLVED and qp.extras["exact_feasible"] is False and "no jerk constraint" in qp.message
    assert qp.metrics.max_jerk_violation > 0


def test_start_decelerating_to_a_stop_in_the_first_segment():
    p = Problem.uniform(1.0, 10, v_max=5.0, v0=0.5, a0=-0.5, **LIMITS)  # b1 = 0.25 - 1 < 0
    for f in ("lp", "qp", "nlp", "lp_soft"):
        r = solve(p, f)
        assert r.status == INFEASIBLE, (f, r.message)


def test_braking_check_is_silent_on_feasible_builtins():
    for name in ("paper", "normal", "stop", "wait", "zero_maximum", "accelerate"):
        p = load_scenario(name)
        assert braking_check(p, p.v_limit)[0], name


@pytest.mark.parametrize("make", [short_stop, zero_limit_ahead, jerk_only_stop])
def test_soft_lp_returns_the_closest_profile(make):
    p = make()
    r = solve(p, "lp_soft")
    assert r.status == SOLVED and r.extras["softened"]
    assert "softened: exceeds" in r.message
    viol = r.extras["violations"]
    assert viol and all(v["max"] > 0 and "s" in v for v in viol.values())
    # the metrics see the same violations on the exact constraints
    m = r.metrics
    assert m.max_v_violation > 0 or m.max_a_violation > 0 or m.max_jerk_violation > 0
    assert m.max_dynamics_residual < 1e-6
    assert r.b[0] == p.v0**2 and r.a[0] == p.a0 and r.a[-1] == 0.0


@pytest.mark.parametrize("name", ["paper", "stop", "zero_maximum"])
def test_soft_lp_equals_hard_lp_when_feasible(name):
    p = load_scenario(name)
    hard, soft = solve(p, "lp"), solve(p, "lp_soft")
    assert hard.solved and soft.solved and not soft.extras["softened"]
    assert "no limit violated" in soft.message
    np.testing.assert_allclose(soft.v, hard.v, atol=1e-6)
    assert soft.objective == pytest.approx(hard.objective, rel=1e-9, abs=1e-9)


def test_soft_weights_trade_off():
    p = short_stop()
    cheap_v = solve(p, "lp_soft", w_slack_v=1.0, w_slack_a=1e5, w_slack_j=1e5)
    cheap_a = solve(p, "lp_soft", w_slack_v=1e5, w_slack_a=1.0, w_slack_j=1.0)
    assert cheap_v.solved and cheap_a.solved
    assert cheap_a.metrics.max_v_violation < cheap_v.metrics.max_v_violation


# ------------------------------------------------------------------ solver failures
def test_ipopt_iteration_limit_is_failed_not_solved():
    r = solve(load_scenario("paper"), "nlp", solver_options={"ipopt": {"max_iter": 1}})
    assert r.status == FAILED and not r.solved
    assert "Maximum_Iterations_Exceeded" in r.message


@pytest.mark.parametrize("formulation", ["lp", "qp"])
def test_qpoases_working_set_limit_is_failed_not_solved(formulation):
    r = solve(load_scenario("paper"), formulation, solver="qpoases", solver_options={"nWSR": 2})
    assert r.status == FAILED and not r.solved
    assert "qpoases" in r.message and "working set" in r.message


def test_highs_iteration_limit_is_not_solved():
    r = solve(load_scenario("paper"), "lp", solver_options={"highs": {"simplex_iteration_limit": 1}})
    assert r.status != SOLVED and r.message.startswith("highs:")


def test_piqp_iteration_limit_is_not_solved():
    r = solve(load_scenario("paper"), "qp", solver="piqp", solver_options={"piqp": {"max_iter": 1}})
    assert r.status != SOLVED and "piqp" in r.message

