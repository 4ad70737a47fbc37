"""The velocity-limit filter (Algorithm 1) and the jerk filter (Algorithm 2), on known answers."""

import numpy as np
import pytest

from problems import Obstacle, jerk_filter, jerk_filter_problem, velocity_limit_filter
from problems.jerk_filter import jerk_limited_ramp, ramp_time_at

from .conftest import BUILTINS, straight_road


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
    r = jerk_filter_problem(p, of.v_limit)
    assert r.feasible, r.diagnosis
    assert r.v[0] == p.v0
    assert np.all(r.v <= of.v_limit + 1e-12)
    assert np.all(r.v <= r.v_forward + 1e-12) and np.all(r.v <= r.v_backward + 1e-12)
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


# ------------------------------------------------------------------------------ obstacle filter
def test_obstacle_filter_follows_the_paper_on_normal(scenarios):
    p = scenarios["normal"]
    of = velocity_limit_filter(p)
    ev = of.events[0]
    obs = p.obstacles[0]
    assert not ev.ignored
    assert np.all(of.v_limit <= p.v_limit)
    # v_alpha = (s_out - s_alpha) / (t_out - t_alpha) (Section III.A)
    assert ev.v_alpha == pytest.approx((obs.s_out - ev.s_alpha) / (obs.t_out - ev.t_alpha))
    assert ev.s_alpha < ev.s_beta
    i_alpha = int(np.flatnonzero(p.s == ev.s_alpha)[0])
    i_beta = int(np.flatnonzero(p.s == ev.s_beta)[0])
    np.testing.assert_allclose(of.v_limit[i_alpha:i_beta], np.minimum(ev.v_alpha, p.v_limit[i_alpha:i_beta]))
    during = (of.t_ref >= ev.t_beta) & (of.t_ref <= obs.t_out)
    np.testing.assert_allclose(of.v_limit[during], np.minimum(obs.v, p.v_limit[during]))
    after = of.t_ref > obs.t_out
    np.testing.assert_array_equal(of.v_limit[after], p.v_limit[after])
    # the reference trajectory at the lowered limit stays behind the obstacle
    window = (of.t_ref >= obs.t_in) & (of.t_ref <= obs.t_out)
    gap = obs.s_in + obs.v * (of.t_ref[window] - obs.t_in) - p.s[window]
    assert gap.min() > 0


def test_reference_times_are_driven_at_the_lowered_limit(scenarios):
    p = scenarios["normal"]
    of = velocity_limit_filter(p)
    np.testing.assert_allclose(np.diff(of.t_ref)[:-1], (p.ds / of.v_limit[:-1])[:-1])


def test_static_obstacle_ends_the_plan_in_a_stop(scenarios):
    p = scenarios["stop"]
    of = velocity_limit_filter(p)
    ev = of.events[0]
    assert ev.stop_at is not None and ev.stop_at < p.obstacles[0].s_in
    k = int(np.flatnonzero(p.s == ev.stop_at)[0])
    assert np.all(of.v_limit[k:] == 0.0) and np.all(of.v_limit[:k] > 0.0)


def test_obstacle_cutting_in_behind_is_ignored():
    p = straight_road(v_max=5.0, length=60.0, ds=0.1, v0=5.0, obstacles=(Obstacle(s_in=2.0, t_in=5.0, t_out=9.0, v=1.0),))
    of = velocity_limit_filter(p)
    assert of.events[0].ignored
    np.testing.assert_array_equal(of.v_limit, p.v_limit)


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
        assert np.sum(single.v_limit) > np.sum(of.v_limit)
