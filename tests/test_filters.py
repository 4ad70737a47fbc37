"""The velocity-limit filter (Algorithm 1) and the jerk filter (Algorithm 2), on known answers.

Every test runs twice: on the C kernels, and on the reference loops that run without a C
compiler (``tests/test_jerk_kernel.py`` and ``tests/test_obstacle_filter_fast.py`` check that
the two agree bit for bit)."""

import numpy as np
import pytest

from formulations import solve
from formulations.base import braking_check
from problems import Obstacle, Problem, jerk_filter, jerk_filter_problem, native, obstacle_filter, \
    velocity_limit_filter
from problems.jerk_filter import _program, braking_envelope, jerk_limited_ramp, ramp_time_at

from .conftest import BUILTINS, straight_road


@pytest.fixture(autouse=True, params=["kernels", "reference"])
def implementation(request, monkeypatch):
    """Both filters on their C kernels, or on their reference loops."""
    if request.param == "reference":
        monkeypatch.setenv("JERKPLAN_JERK_KERNEL", "python")
        monkeypatch.setattr(obstacle_filter, "_kernel", lambda: None)
        assert _program(300)[0] is None
    else:
        if obstacle_filter._kernel() is None and native.compiler() is None:
            pytest.skip("no C compiler on this machine")
        monkeypatch.setenv("JERKPLAN_JERK_KERNEL", "c")
        assert _program(300)[0] is not None and obstacle_filter._kernel() is not None
    return request.param


# ------------------------------------------------------------------------------ jerk filter
def _free_ramp(ds, v0=1.0, a0=0.2, j=0.8, length=10.0):
    n = int(round(length / ds)) + 1
    s = np.arange(n) * ds
    big = np.full(n, 100.0)  # limits that never bind: a pure constant-jerk ramp
    r = jerk_filter(s, big, v0, a0, -big, big, -np.full(n, j), np.full(n, j))
    t = np.array([ramp_time_at(x, v0, a0, j) for x in s])
    _, v, a = jerk_limited_ramp(v0, a0, j, t)
    return r, v, a


def test_forward_pass_matches_the_closed_form_jerk_limited_ramp():
    r, v, a = _free_ramp(0.01)
    np.testing.assert_allclose(r.v_forward, v, rtol=1.5e-3, err_msg="forward pass vs closed-form ramp")
    np.testing.assert_allclose(r.a_forward, a, atol=2e-3)


def test_forward_pass_converges_at_first_order():
    # dt = ds / v is a left-point rule: the error must halve with ds.
    errs = []
    for ds in (0.02, 0.01, 0.005):
        r, v, _ = _free_ramp(ds)
        errs.append(np.max(np.abs(r.v_forward - v) / v))
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all((ratios > 1.8) & (ratios < 2.2)), ratios


def test_start_from_rest_uses_the_constant_jerk_time_bound():
    ds, j = 0.1, 0.8
    s = np.arange(50) * ds
    big = np.full(50, 100.0)
    r = jerk_filter(s, big, 0.0, 0.0, -big, big, -np.full(50, j), np.full(50, j))
    dt = (6 * ds / j) ** (1 / 3)  # covers ds from rest at jerk j exactly
    assert r.v_forward[1] == pytest.approx(0.5 * j * dt**2, rel=1e-12)
    assert r.a_forward[1] == pytest.approx(j * dt, rel=1e-12)


def test_forward_pass_caps_acceleration_and_clips_to_the_limit():
    p = straight_road(v_max=5.0, length=60.0, ds=0.1)
    r = jerk_filter_problem(p)
    assert np.max(r.a_forward) == pytest.approx(1.0)
    assert np.all(r.v_forward <= p.v_limit + 1e-12)
    hit = int(np.argmax(r.v_forward >= 5.0))
    assert hit > 0 and np.all(r.v_forward[hit:] == 5.0) and np.all(r.a_forward[hit:] == 0.0)


@pytest.mark.parametrize("name", BUILTINS)
def test_merged_profile_is_below_both_passes_and_the_limit(name, scenarios):
    p = scenarios[name]
    of = velocity_limit_filter(p)
    r = jerk_filter_problem(p, of.v_hat)
    assert r.feasible, r.diagnosis
    assert r.v_f[0] == p.v0
    assert np.all(r.v_f <= of.v_hat + 1e-12)
    assert np.all(r.v_f <= r.v_forward + 1e-12) and np.all(r.v_f <= r.v_backward + 1e-12)
    assert np.all(r.a_forward <= p.a_max + 1e-12) and np.all(r.a_backward >= p.a_min - 1e-12)


def test_backward_pass_is_a_jerk_limited_ramp_from_the_stop():
    # Read from the end, the backward pass is the constant-jerk ramp from rest with |j_min|.
    ds, j = 0.01, 0.8
    p = straight_road(v_max=4.0, length=10.0, ds=ds, v0=4.0, v_terminal=0.0).replace(a_min=-10.0, j_min=-j)
    r = jerk_filter_problem(p)
    d = p.s[-1] - p.s  # distance to the stop
    sel = (d > 1.0) & (d < 4.0)  # away from rest, where dt = ds/v has its largest (first-order) error
    t = np.array([ramp_time_at(x, 0.0, 0.0, j) for x in d[sel]])
    _, v, a = jerk_limited_ramp(0.0, 0.0, j, t)
    np.testing.assert_allclose(r.v_backward[sel], v, rtol=2e-2, err_msg="backward pass vs ramp from the stop")
    np.testing.assert_allclose(r.a_backward[sel], -a, rtol=2e-2)


def test_stop_too_close_is_reported_infeasible_with_a_diagnosis():
    p = straight_road(v_max=5.0, length=3.0, ds=0.1, v0=4.0, v_terminal=0.0)
    r = jerk_filter_problem(p)
    assert not r.feasible
    assert "cannot slow down in time" in r.diagnosis and "s = " in r.diagnosis
    # the verdict is the shared pre-check's proof on the same limit, word for word
    assert braking_check(p, p.v_limit) == (False, r.diagnosis)
    assert np.all(r.v_f[1:] <= p.v_limit[1:])  # the ceiling stays below the limit all the same


def test_a0_that_reverses_the_vehicle_on_the_first_segment_is_infeasible():
    p = straight_road(v_max=5.0, length=10.0, ds=0.5, v0=0.5, a0=-1.0)  # v0^2 + 2 a0 ds < 0
    r = jerk_filter_problem(p)
    assert not r.feasible and "stops v0 = 0.5 m/s before s = 0.5 m" in r.diagnosis
    assert braking_check(p, p.v_limit) == (False, r.diagnosis)


# ---------------------------------------------- the merge with the initial state
def test_braking_start_is_feasible_the_backward_pass_runs_on_the_limit():
    """The reproducer: a0 < 0 makes the forward pass dip (1.49 m/s at 1.9 m). The backward pass
    used to run on the forward profile, was clipped into that dip with its acceleration reset,
    started below v0 and called this feasible problem infeasible. On the limit it is 3 m/s at the
    start; the LP solves, within the exact limits, and the NLP does at least as well."""
    p = Problem.uniform(0.1, 300, v_max=3.0, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8, v0=2.0, a0=-0.9,
                        v_terminal=0.0)
    r = jerk_filter_problem(p)
    assert r.feasible, r.diagnosis
    assert r.v_forward.min() < 1.5 and r.v_backward[0] == 3.0
    assert r.v_f[0] == p.v0 and np.all(r.v_f[1:] <= p.v_limit[1:])
    lp, nlp = solve(p, "lp"), solve(p, "nlp")
    assert lp.solved, lp.message
    m = lp.metrics
    assert m.max_v_violation <= 1e-6 and m.max_a_violation <= 1e-6 and m.max_jerk_violation <= 1e-6
    assert np.all(lp.v <= r.v_f + 1e-9)  # sqrt(b) <= v_f: the LP's jerk reference bounds its speed
    assert nlp.solved and nlp.objective <= lp.objective + 1e-6 * abs(lp.objective)


def test_where_the_lp_cannot_brake_below_the_minimum_the_ceiling_is_the_hardest_braking():
    """Accelerating hard (a0 = 1.85) up to a 2 m/s limit: under min(forward, backward) as its
    jerk reference the LP cannot shed the acceleration in time (its rows allow j_min ds / v_f per
    step, and v_f = 2 there is above its speed), so it was infeasible, though the exact model is
    not. There the ceiling is the exact hardest braking from (v0, a0), which the LP can follow."""
    p = Problem.uniform(0.4, 40, v_max=2.0, a_min=-2.0, a_max=2.5, j_min=-1.5, j_max=0.6, v0=0.8, a0=1.85)
    r = jerk_filter_problem(p)
    assert r.feasible, r.diagnosis
    b_env, _ = braking_envelope(p.ds, p.v0, p.a0, p.a_min, p.j_min)
    plain = np.minimum(r.v_forward, r.v_backward)
    plain[0] = p.v0
    changed = np.flatnonzero(r.v_f != plain)
    assert changed.size and np.array_equal(changed, np.arange(1, changed[-1] + 1))  # a prefix
    np.testing.assert_array_equal(r.v_f[changed], np.sqrt(b_env[changed]))
    assert np.all(r.v_f[1:] <= p.v_limit[1:])
    lp = solve(p, "lp")
    assert lp.solved, lp.message
    assert lp.metrics.max_jerk_violation <= 1e-6 and lp.metrics.max_v_violation <= 1e-6
    assert solve(p, "nlp").solved


# ------------------------------------------------------------------------------ obstacle filter
def test_obstacle_filter_follows_the_paper_on_normal(scenarios):
    p = scenarios["normal"]
    of = velocity_limit_filter(p)
    ev = of.events[0]
    obs = p.obstacles[0]
    assert not ev.ignored
    assert np.all(of.v_hat <= p.v_limit)
    # v_alpha = (s_out - s_alpha) / (t_out - t_alpha) (Section III.A)
    assert ev.v_alpha == pytest.approx((obs.s_out - ev.s_alpha) / (obs.t_out - ev.t_alpha))
    assert ev.s_alpha < ev.s_beta
    i_alpha = int(np.flatnonzero(p.s == ev.s_alpha)[0])
    i_beta = int(np.flatnonzero(p.s == ev.s_beta)[0])
    np.testing.assert_allclose(of.v_hat[i_alpha:i_beta], np.minimum(ev.v_alpha, p.v_limit[i_alpha:i_beta]))
    during = (of.t_ref >= ev.t_beta) & (of.t_ref <= obs.t_out)
    np.testing.assert_allclose(of.v_hat[during], np.minimum(obs.v, p.v_limit[during]))
    after = of.t_ref > obs.t_out
    np.testing.assert_array_equal(of.v_hat[after], p.v_limit[after])
    # the reference trajectory at the lowered limit stays behind the obstacle
    window = (of.t_ref >= obs.t_in) & (of.t_ref <= obs.t_out)
    gap = obs.s_in + obs.v * (of.t_ref[window] - obs.t_in) - p.s[window]
    assert gap.min() > 0


def test_reference_times_are_driven_at_the_lowered_limit(scenarios):
    p = scenarios["normal"]
    of = velocity_limit_filter(p)
    np.testing.assert_allclose(np.diff(of.t_ref)[:-1], (p.ds / of.v_hat[:-1])[:-1])


def test_static_obstacle_ends_the_plan_in_a_stop(scenarios):
    p = scenarios["stop"]
    of = velocity_limit_filter(p)
    ev = of.events[0]
    assert ev.stop_at is not None and ev.stop_at < p.obstacles[0].s_in
    k = int(np.flatnonzero(p.s == ev.stop_at)[0])
    assert np.all(of.v_hat[k:] == 0.0) and np.all(of.v_hat[:k] > 0.0)


def test_obstacle_cutting_in_behind_is_ignored():
    p = straight_road(v_max=5.0, length=60.0, ds=0.1, v0=5.0, obstacles=(Obstacle(s_in=2.0, t_in=5.0, t_out=9.0, v=1.0),))
    of = velocity_limit_filter(p)
    assert of.events[0].ignored
    np.testing.assert_array_equal(of.v_hat, p.v_limit)


def test_every_obstacle_is_handled():
    obstacles = (Obstacle(s_in=12.0, t_in=1.0, t_out=5.0, v=1.0), Obstacle(s_in=40.0, t_in=8.0, t_out=14.0, v=1.5))
    p = straight_road(v_max=5.0, length=80.0, ds=0.1, v0=3.0, obstacles=obstacles)
    of = velocity_limit_filter(p)
    for ev, obs in zip(of.events, obstacles):
        assert not ev.ignored and ev.s_beta is not None, ev
        window = (of.t_ref >= obs.t_in) & (of.t_ref <= obs.t_out)
        gap = obs.s_in + obs.v * (of.t_ref[window] - obs.t_in) - p.s[window]
        assert gap.min() > 0
    # each obstacle alone lowers the limit less than both together
    for obs in obstacles:
        single = velocity_limit_filter(p.replace(obstacles=(obs,)))
        assert np.sum(single.v_hat) > np.sum(of.v_hat)
