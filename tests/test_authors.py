"""The authors' committed result for `normal` reproduced, and the authors' obstacle-filter variant.

The data are the authors' ``result/optimization_result.csv`` (pflab-ut/jerk_optimal_velocity_planning,
commit e920383), kept in ``../shared/authors/`` beside the clone (see its README). Their values are
printed with 6 significant digits, so a value x is known to half a unit in its 6th digit,
``|x - printed| <= 5e-6 |x|``: columns that the code computes directly are compared with
``rtol=5e-6`` (``atol=5e-6`` for the zeros); times rebuilt from their *printed* velocities carry
that rounding twice (once in each velocity, once in the printed time): ``rtol=1e-5``.
"""

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from evaluation.authors import authors_arrival_times, authors_travel_time
from problems import Obstacle, Problem, jerk_filter_problem, load_scenario
from problems.obstacle_authors import authors_velocity_limit_filter

AUTHORS = Path(__file__).resolve().parents[1].parent / "shared" / "authors"
RESULT = AUTHORS / "normal_optimization_result.csv"
PRINTED = dict(rtol=5e-6, atol=5e-6)  # half a unit in the 6th significant digit
REBUILT = dict(rtol=1e-5, atol=0.0)  # from printed velocities, then printed itself


@pytest.fixture(scope="module")
def theirs():
    if not RESULT.is_file():
        pytest.skip(f"the authors' committed result is not there: {RESULT} (the shared/ folder beside the clone)")
    with RESULT.open(newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0] if k}


@pytest.fixture(scope="module")
def normal():
    return load_scenario("normal")


def road(n=300, v_max=3.0, obstacles=(), **kw):
    """A 0.1 m grid with the authors' limits."""
    return Problem.uniform(0.1, n, v_max=v_max, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8,
                           v0=kw.pop("v0", 0.5), obstacles=obstacles, **kw)


# ------------------------------------------------------------------ their committed run


def test_normal_is_their_problem(theirs, normal):
    np.testing.assert_array_equal(normal.v_limit, theirs["max_velocity"])
    np.testing.assert_allclose(normal.s, theirs["position"], **PRINTED)
    obs = np.loadtxt(AUTHORS / "normal_obs.csv", delimiter=",", skiprows=1)  # (t, s) at entry and exit
    (o,) = normal.obstacles
    assert (o.t_in, o.s_in, o.t_out, o.s_out) == (obs[0, 0], obs[0, 1], obs[1, 0], obs[1, 1])


def test_reference_times_along_the_road_limit_are_theirs(theirs, normal):
    """Without obstacles the variant's times are their max_time: t_{i+1} = t_i + ds / v_max,i."""
    r = authors_velocity_limit_filter(normal.replace(obstacles=()))
    np.testing.assert_allclose(r.t_ref, theirs["max_time"], **PRINTED)
    np.testing.assert_array_equal(r.v_limit, normal.v_limit)


def test_authors_obstacle_filter_reproduces_their_obs_filtered_limit_and_times(theirs, normal):
    r = authors_velocity_limit_filter(normal)
    np.testing.assert_allclose(r.v_limit, theirs["obs_filtered_velocity"], **PRINTED)
    assert np.isfinite(r.t_ref).all()  # defined everywhere on normal (their last point is the stop)
    np.testing.assert_allclose(r.t_ref, theirs["obs_filtered_time"], **PRINTED)
    (ev,) = r.events
    # positive intercept (y0 = 8 - 2 * 2 = 4 m): the extended line meets the reference at
    # t = 3.56 s > t_in, so the obstacle is taken as standing at s_in = 8 m before t_in = 2 s;
    # 5.1 m is the first point within d_alpha = 3 m of it, and v_alpha = (18 - 5) / (7 - 5/3)
    assert not ev.ignored and ev.stop_at is None
    assert ev.s_alpha == pytest.approx(5.0) and ev.t_alpha == pytest.approx(5.0 / 3.0)
    assert ev.v_alpha == pytest.approx(13.0 / (7.0 - 5.0 / 3.0))
    assert ev.v_beta == 2.0 and ev.s_beta == pytest.approx(12.4)


def test_jerk_filter_reproduces_their_jerk_filtered_limit(theirs, normal):
    """jerkplan's jerk filter, fed their obstacle-filtered limit or the variant's, gives theirs."""
    from_their_limit = jerk_filter_problem(normal, theirs["obs_filtered_velocity"])
    from_the_variant = jerk_filter_problem(normal, authors_velocity_limit_filter(normal).v_limit)
    for jf in (from_their_limit, from_the_variant):
        assert jf.feasible
        np.testing.assert_allclose(jf.v, theirs["jerk_filtered_velocity"], **PRINTED)
    # their jerk_filtered_time is the arrival-time convention applied to it
    np.testing.assert_allclose(authors_arrival_times(normal.s, from_the_variant.v), theirs["jerk_filtered_time"],
                               **PRINTED)


@pytest.mark.parametrize("method, travel", [("lp", 15.51), ("qp", 18.90), ("nc", 21.71)])
def test_their_arrival_times_follow_their_convention(theirs, method, travel):
    t = authors_arrival_times(theirs["position"], theirs[f"{method}_velocity"])
    np.testing.assert_allclose(t, theirs[f"{method}_time"], **REBUILT)
    assert round(authors_travel_time(theirs["position"], theirs[f"{method}_velocity"]), 2) == travel


def test_their_convention_is_not_the_exact_time(theirs):
    """The same LP profile takes 16.16 s with the exact segment times 2 ds / (v_i + v_i+1)."""
    s, v = theirs["position"], theirs["lp_velocity"]
    exact = float(np.sum(2.0 * np.diff(s) / (v[:-1] + v[1:])))
    assert round(exact, 2) == 16.16 and authors_travel_time(s, v) < exact - 0.6


# ------------------------------------------------------------------ the arrival-time convention


def test_arrival_times_by_hand():
    t = authors_arrival_times([0.0, 0.1, 0.3, 0.4, 0.5], [1.0, 0.5, 2.0, 0.0, 5e-7])
    np.testing.assert_allclose(t, [0.0, 0.2, 0.3, 0.4, 0.5])  # ds / v at the segment's end, 0.1 s at rest
    assert authors_arrival_times([0.0], [1.0]).tolist() == [0.0]
    with pytest.raises(ValueError):
        authors_arrival_times([0.0, 0.1], [1.0])


# ------------------------------------------------------------------ the variant on other input


def _check_result(p, r):
    n = p.n
    assert r.v_limit.shape == (n,) and r.t_ref.shape == (n,)
    assert len(r.events) == len(p.obstacles)
    assert not r.v_limit.flags.writeable and not r.t_ref.flags.writeable
    assert (r.v_limit >= 0).all() and (r.v_limit[1:] <= p.v_limit[1:] + 1e-12).all()
    assert r.v_limit[0] >= p.v0
    assert r.t_ref[0] == 0.0 and not np.isnan(r.t_ref).any()
    finite = np.isfinite(r.t_ref)
    assert (np.diff(r.t_ref[finite]) > 0).all()
    if not finite.all():  # inf only as a tail, after a stop for good
        first_inf = int(np.argmin(finite))
        assert not finite[first_inf:].any()
        assert r.v_limit[first_inf - 1] == 0.0 or first_inf == 1  # (the first point keeps v0)


def test_no_obstacle_keeps_the_road_limit_with_zeros_from_the_first_on():
    v_max = np.full(300, 3.0)
    v_max[150] = 0.0  # a stop line: their code stops there for good
    p = road(v_max=v_max)
    r = authors_velocity_limit_filter(p)
    _check_result(p, r)
    assert r.events == ()
    np.testing.assert_array_equal(r.v_limit[:150], 3.0)
    np.testing.assert_array_equal(r.v_limit[150:], 0.0)
    assert math.isfinite(r.t_ref[150]) and np.isinf(r.t_ref[151:]).all()
    np.testing.assert_allclose(r.t_ref[150], 15.0 / 3.0)


def test_zero_limits_everywhere_and_at_the_end():
    p = road(v_max=0.0, v0=0.0, obstacles=(Obstacle(8.0, 2.0, 7.0, 2.0),))
    r = authors_velocity_limit_filter(p)
    _check_result(p, r)
    assert (r.v_limit == 0).all() and r.events[0].ignored
    p = road(v_terminal=0.0, obstacles=(Obstacle(8.0, 2.0, 7.0, 2.0),))  # only the last point at 0
    r = authors_velocity_limit_filter(p)
    _check_result(p, r)
    assert r.v_limit[-1] == 0.0 and np.isfinite(r.t_ref).all()


def test_last_point_keeps_the_problems_own_limit():
    """Their code writes 0 at the last point always; the variant keeps the problem's limit there."""
    r = authors_velocity_limit_filter(road())
    assert r.v_limit[-1] == 3.0


def test_static_obstacle_stops_the_plan_for_good(scenarios):
    p = scenarios["stop"]  # static at 15 m (17 m less the margin) during 3-13 s
    r = authors_velocity_limit_filter(p)
    _check_result(p, r)
    (ev,) = r.events
    # the first point whose successor is within d_beta = 1 m of 15 m, and from there 0
    assert ev.stop_at == pytest.approx(14.0) and ev.v_beta == 0.0
    i = int(np.flatnonzero(np.isclose(p.s, 14.0))[0])
    assert (r.v_limit[i:] == 0).all() and (r.v_limit[:i] > 0).all()
    assert math.isfinite(r.t_ref[i]) and np.isinf(r.t_ref[i + 1:]).all()
    # a static obstacle counts from t = 0 (its line is extended back): the same at t_in = 8 s,
    # though the vehicle at the road limit would have passed 15 m by then
    late = p.replace(obstacles=(Obstacle(15.0, 8.0, 13.0, 0.0),))
    np.testing.assert_array_equal(authors_velocity_limit_filter(late).v_limit, r.v_limit)


@pytest.mark.parametrize("v", [0.0, 1.0])
def test_obstacle_at_the_start(v):
    p = road(obstacles=(Obstacle(0.5, 0.0, 5.0, v),))
    r = authors_velocity_limit_filter(p)
    _check_result(p, r)
    if v == 0.0:  # a stop from the first point, which keeps v0: the vehicle is already there
        assert r.v_limit[0] == p.v0 and (r.v_limit[1:] == 0).all()
    else:
        assert r.v_limit[0] == r.v_limit[1] == 1.0 and r.v_limit.max() == 3.0  # follow it, then the road


def test_obstacle_that_the_reference_never_reaches_is_ignored():
    p = road(obstacles=(Obstacle(25.0, 0.0, 1.0, 1.0), Obstacle(100.0, 0.0, 1.0, 1.0)))
    r = authors_velocity_limit_filter(p)
    _check_result(p, r)
    assert all(ev.ignored for ev in r.events)
    np.testing.assert_array_equal(r.v_limit, p.v_limit)


def test_obstacle_behind_the_reference_is_not_ignored():
    """Their rule: only an obstacle wholly ahead of the reference is ignored; one that enters at
    1 m at t = 5 s (the vehicle at 15 m) is taken as waiting at 1 m from t = 0 and slows the start."""
    p = road(obstacles=(Obstacle(1.0, 5.0, 8.0, 1.0),))
    r = authors_velocity_limit_filter(p)
    _check_result(p, r)
    assert not r.events[0].ignored
    assert r.v_limit[1] == 1.0


def test_two_obstacles_take_the_minimum_of_each_rule():
    a, b = Obstacle(8.0, 2.0, 7.0, 2.0), Obstacle(22.0, 0.0, 30.0, 0.0)
    p = road(v_max=np.r_[np.full(100, 3.0), np.full(100, 5.0), np.full(100, 4.0)], v_terminal=0.0,
             obstacles=(a, b))
    r = authors_velocity_limit_filter(p)
    _check_result(p, r)
    alone = [authors_velocity_limit_filter(p.replace(obstacles=(o,))) for o in (a, b)]
    np.testing.assert_array_equal(r.v_limit, np.minimum(alone[0].v_limit, alone[1].v_limit))
    assert r.events == (alone[0].events[0], alone[1].events[0])
    for one in alone:  # each segment is timed by the slowest rule
        assert (r.t_ref >= one.t_ref - 1e-12).all()
    assert r.events[1].stop_at == pytest.approx(21.0)
    # order does not matter; an obstacle that does not act changes nothing
    swapped = authors_velocity_limit_filter(p.replace(obstacles=(b, a)))
    np.testing.assert_array_equal(swapped.v_limit, r.v_limit)
    np.testing.assert_array_equal(swapped.t_ref, r.t_ref)
    extra = authors_velocity_limit_filter(p.replace(obstacles=(a, Obstacle(100.0, 0.0, 1.0, 1.0))))
    np.testing.assert_array_equal(extra.v_limit, alone[0].v_limit)
    np.testing.assert_array_equal(extra.t_ref, alone[0].t_ref)


@pytest.mark.parametrize("name", ["accelerate", "normal", "paper", "stop", "wait", "zero_maximum"])
def test_every_builtin_runs(name, scenarios):
    p = scenarios[name]
    _check_result(p, authors_velocity_limit_filter(p))
