"""A plan that rests and then drives on is judged for every wait (red-team findings 1, 2, 4).

The exact model gives a segment with both ends at rest an infinite time: how long the vehicle
stands there (a stop line) is left open, and the plan after it is still driven. The safety verdict
(:func:`problems.metrics.clearance`) must hold for every wait, and "at rest" is decided by a
segment's time, not by its speeds alone. Each test checks the verdict against an independent
brute force: the plan's exact constant-acceleration position, sampled densely, over a range of
waits.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from formulations import solve
from problems import Obstacle, Problem, load_scenario
from problems.metrics import T_REST, V_REST, clearance, measure, profile_from, segment_times


def _brute_gap(problem: Problem, b: np.ndarray, obstacle: Obstacle, wait: float) -> float:
    """Smallest gap to ``obstacle`` when every single rest segment takes ``wait`` s (a run of rest
    segments: rest for good there), over 200 001 samples of the obstacle's window; ``inf`` when it
    enters behind. Written apart from problems.metrics."""
    v = np.sqrt(np.maximum(b, 0.0))
    ds = np.diff(problem.s)
    vsum = v[:-1] + v[1:]
    with np.errstate(divide="ignore"):
        seg = np.where(vsum > 0, 2 * ds / np.where(vsum > 0, vsum, 1.0), np.inf)
    seg[(vsum <= 2 * V_REST) & (seg >= T_REST)] = np.inf
    rest = np.isinf(seg)
    runs = np.flatnonzero(rest[:-1] & rest[1:])
    last = runs[0] if runs.size else len(seg)  # beyond it the vehicle never gets
    seg = np.where(rest, wait, seg)[:last]
    t = np.concatenate([[0.0], np.cumsum(seg)])
    s, vv = problem.s[: last + 1], v[: last + 1]

    def pos(ts):
        i = np.clip(np.searchsorted(t, ts, side="right") - 1, 0, len(t) - 2)
        dt = t[i + 1] - t[i]
        with np.errstate(divide="ignore", invalid="ignore"):
            acc = np.where(dt > 0, (vv[i + 1] - vv[i]) / dt, 0.0)
        tau = np.clip(ts - t[i], 0.0, dt)
        x = np.minimum(s[i] + vv[i] * tau + 0.5 * acc * tau**2, s[i + 1])
        x = np.where(ts >= t[-1], s[-1], x)
        return x

    stays = runs.size or v[-1] <= V_REST  # on the path for good, else it leaves at the end
    hi = obstacle.t_out if stays else min(obstacle.t_out, t[-1])
    if obstacle.t_in > hi or pos(np.array([obstacle.t_in]))[0] > obstacle.s_in + 1e-9:
        return math.inf
    ts = np.linspace(obstacle.t_in, hi, 200001)
    return float(np.min(obstacle.s_in + obstacle.v * (ts - obstacle.t_in) - pos(ts)))


def test_a_short_first_segment_is_driven_not_rested_on():
    """1e-6 m at v_1 = 1.4e-6 m/s takes 1.4 s: a finite time, and the plan drives the road (it
    read as stalled at s = 0 m with an infinite travel time)."""
    p = Problem.uniform(0.1, 301, v_max=3.0, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8, v0=0.0, a0=1e-6)
    s = np.concatenate([[0.0, 1e-6], p.s[2:]])
    q = Problem(s=s, v_max=p.v_max, a_min=p.a_min, a_max=p.a_max, j_min=p.j_min, j_max=p.j_max, v0=0.0, a0=1e-6)
    r = solve(q, "nlp")
    assert r.solved
    seg = segment_times(q.ds, r.v)
    assert math.isfinite(seg[0]) and 1.0 < seg[0] < 2.0  # 2 ds / v_1
    assert r.metrics.stalled_at_s is None
    assert r.metrics.travel_time_s == pytest.approx(float(np.sum(2 * q.ds / (r.v[:-1] + r.v[1:]))), rel=1e-12)
    # a true rest is still one: b = 0 at both ends of a 0.1 m segment
    v = np.array([0.0, 0.0, 1.0])
    assert np.isinf(segment_times(np.array([0.1, 0.1]), v)[0])


def test_a_plan_that_drives_on_after_a_stop_line_keeps_clear_for_every_wait():
    """zero_maximum's stop line at 15 m with a static obstacle at 17 m from half a second before
    the plan gets there, for good: every wait at the line runs into it. Each formulation now
    plans to stop short of it, and its verdict agrees with the brute force for all waits."""
    p = load_scenario("zero_maximum")
    free = solve(p.replace(obstacles=()), "lp")
    ob = Obstacle(s_in=17.0, t_in=float(free.t[150]) - 0.5, t_out=1e6, v=0.0)
    q = p.replace(obstacles=(ob,))
    for f in ("lp", "nlp", "slp"):
        r = solve(q, f)
        assert r.status == "solved", (f, r.message)
        worst = min(_brute_gap(q, r.b, ob, w) for w in (0.0, 0.1, 1.0, 10.0, 1e3, 1e5))
        assert worst >= -1e-6, (f, worst)
        assert r.metrics.min_gap_m <= worst + 1e-6, (f, r.metrics.min_gap_m, worst)
    # the old plan (no obstacle) judged against it: unsafe, at the shortest wait
    c = clearance(q, profile_from(q, free.b, free.a), 0)
    assert not c.safe and c.wait_s == 0.0 and c.wait_at_m == pytest.approx(15.0)
    assert c.min_gap_m == pytest.approx(_brute_gap(q, free.b, ob, 0.0), abs=1e-3)


def test_the_worst_wait_makes_an_obstacle_count_that_enters_behind_without_it():
    """The plan reaches the stop line at ~9.3 s and passes 20 m at ~12 s. An obstacle entering at
    20 m at t = 30 s is behind a plan that drives on at once, but a wait of ~18 s at the line
    brings the vehicle to 20 m just then: that wait must be clear too, and it is not."""
    p = load_scenario("zero_maximum").replace(obstacles=())
    r = solve(p, "lp")
    ob = Obstacle(s_in=20.0, t_in=30.0, t_out=40.0, v=0.0)
    q = p.replace(obstacles=(ob,))
    c = clearance(q, profile_from(q, r.b, r.a), 0)
    assert c.ahead and not c.safe
    assert 10.0 < c.wait_s < 30.0 and c.wait_at_m == pytest.approx(15.0)
    assert _brute_gap(q, r.b, ob, 0.0) == math.inf  # without the wait it entered behind
    assert c.min_gap_m == pytest.approx(_brute_gap(q, r.b, ob, c.wait_s), abs=1e-3)
    assert "after a wait of" in c.describe(ob)
    # an obstacle gone before the vehicle reaches the line never counts, whatever the wait
    gone = p.replace(obstacles=(Obstacle(s_in=18.0, t_in=2.0, t_out=7.0, v=0.0),))
    assert measure(gone, r.b, r.a)[1].safe


def test_waits_hold_on_random_rest_then_drive_plans():
    """Plans that rest at one point and drive on (a stop line at a random place), random
    obstacles: the verdict's gap is never above the brute force's smallest over many waits,
    and a safe verdict is never contradicted by one of them."""
    rng = np.random.default_rng(7)
    base = load_scenario("zero_maximum").replace(obstacles=())
    r = solve(base, "lp")
    for _ in range(150):
        t_in = float(rng.uniform(0, 40))
        ob = Obstacle(s_in=float(rng.uniform(0, 30)), t_in=t_in, t_out=t_in + float(rng.uniform(0.1, 30)),
                      v=float(rng.choice([0.0, rng.uniform(0, 3)])))
        q = base.replace(obstacles=(ob,))
        c = clearance(q, profile_from(q, r.b, r.a), 0)
        brute = min(_brute_gap(q, r.b, ob, w) for w in (0.0, 0.5, 2.0, 5.0, 10.0, 20.0, 40.0, 1e4)
                    + ((c.wait_s,) if math.isfinite(c.wait_s) else ()))
        if brute < -1e-3:
            assert not c.safe, (ob, c, brute)
        if c.ahead:
            assert c.min_gap_m <= brute + 1e-3, (ob, c, brute)
