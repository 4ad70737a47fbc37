r"""The velocity-limit filter as the authors' public code computes it (a selectable variant).

jerkplan's own filter (:mod:`problems.obstacle_filter`) follows the paper's Algorithm 1. The
authors' C++ test code (pflab-ut/jerk_optimal_velocity_planning, ``max_velocity_filter.cpp``
and ``main.cpp``) decides differently; this module re-implements *its* decisions in Python so
that their committed result can be reproduced (``obs_filtered_velocity`` and
``obs_filtered_time`` of their ``result/optimization_result.csv``, the ``normal`` scenario) and
compared like for like. Nothing here is translated from their source: it is the same
arithmetic, written from a reading of it.

The steps, for one obstacle (:math:`s_{in}, t_{in}, t_{out}, v`, :math:`s_{out} = s_{in} + v (t_{out} - t_{in})`):

1. **Road limit.** :math:`\bar v_i = v_{\lim,i}`, set to 0 from its first zero
   (:math:`|v_{\lim,i}| < 10^{-6}` at some :math:`i = k \le N-2`) to the end of the path.
2. **Reference trajectory** along it, in the s-t plane: :math:`t_0 = 0`,
   :math:`t_{i+1} = t_i + \Delta s_i / \bar v_i` for :math:`i < k`; from the stop on the position
   stays :math:`s_k` and every further point adds 0.1 s (their convention, used only to classify).
3. **Classification** (their ``categorizeObstacles``), with the obstacle's segment
   :math:`O = (t_{in}, s_{in}) \to (t_{out}, s_{out})`, its intercept
   :math:`y_0 = s_{in} - v t_{in}` (the s-t line extended back to :math:`t = 0`), and the region
   *ahead of* the reference :math:`R = \{0 \le t \le t_{N-1},\; s_{ref}(t) \le s \le s_{ref,N-1}\}`:

   * if :math:`O` meets the reference trajectory: *static* if :math:`v < 10^{-3}`, else
     *positive intercept* if :math:`y_0 > 0`, else *negative intercept*, "left" when the part of
     :math:`O` up to the meeting time (less 1 ms, not before :math:`t_{in}`) lies within
     :math:`R`, "right" otherwise;
   * if it does not: **ignored** when all of :math:`O` lies within :math:`R` (the vehicle at
     the road limit never reaches it); otherwise *static* / *positive* / *negative right* by
     the same tests. An obstacle wholly behind the reference is *not* ignored.

4. **Meeting point.** A search line is intersected with the reference trajectory (first
   segment in path order); no meeting point: the obstacle does not act.

   * static, positive and negative-left: the extended line :math:`(0, y_0) \to (t_{out}, s_{out})`;
     for positive, the meeting point :math:`c` is moved to :math:`P = (t_{in}, s_{in})` when
     :math:`t_{in} < t_c` (the obstacle is then taken as standing at :math:`s_{in}` before it
     enters, see stage 1); negative-left moves it there also when :math:`t_c < t_{in}` and
     :math:`s_{in} - s_c > d_\alpha`; static keeps :math:`P = c`.
   * negative-right: the line :math:`(0, s_{in}) \to (t_{in}, s_{in})` (the obstacle waiting at
     :math:`s_{in}` before it enters), :math:`P = c`, and stages 1-2 below use speed 0.

5. **Three stages** along the grid, each point's time accumulated with the speed of its
   segment, the gap always tested at the *next* point :math:`(t_{i+1}, s_{i+1})`:

   * *stage 1* (:math:`d_\alpha`): :math:`\hat v_i = \bar v_i` while
     :math:`s_P + w \max(t_{i+1} - t_P, 0) - s_{i+1} \ge d_\alpha` (:math:`w = v`, or 0 for
     negative-right); the first failing :math:`i` is :math:`i_\alpha`, with
     :math:`(t_\alpha, s_\alpha) = (t_{i_\alpha}, s_{i_\alpha})`;
   * *stage 2* (:math:`d_\beta`): :math:`\hat v_i = \min(\bar v_i, v_\alpha)` with
     :math:`v_\alpha = (s_{out} - s_\alpha) / (t_{out} - t_\alpha)`
     (negative-right: :math:`(s_{in} - d_\beta - s_\alpha)/(t_{in} - t_\alpha)`) while
     :math:`s_P + w (t_{i+1} - t_P) - s_{i+1} \ge d_\beta` (no clamp at :math:`t_P` here); the
     first failing :math:`i` is :math:`i_\beta`;
   * *stage 3*: static: :math:`\hat v_i = 0` from :math:`i_\beta` to the end. Otherwise
     :math:`\hat v_i = \min(\bar v_i, v)` until the reference time passes :math:`t_{out}` (the
     segment in which it does is timed at :math:`v` up to :math:`t_{out}` and at
     :math:`\bar v_i` for the rest of its length), then the road limit :math:`\bar v_i` again.

Checked against their filter itself (their ``max_velocity_filter.cpp`` and ``obstacle.cpp``
compiled outside this repository with a small test driver, single obstacles, the road limit
ending in 0 as in all their scenarios): the same limit and times, to the last bit, on the six
built-ins, and to 1e-9 on 3500 random problems (piecewise-constant limits, some with a zero
inside, moving and static obstacles, every class) wherever their output is defined; on about
9 % of them their stage loops run past the end of their arrays (crash or garbage).

What is decided here where their code has none (it handles one obstacle and does not guard
its loops):

* **Several obstacles**: each obstacle's rule is applied on its own to the same road limit
  and reference trajectory; the filtered limit is the point-wise minimum, and each segment's
  reference time is the longest of the obstacles' times for it (for one obstacle: exactly
  theirs). This is not the paper's Algorithm 1 either (there the reference slows down for one
  obstacle before it meets the next).
* **A stage that reaches the end of the path** (no break): the rest of the path stays in that
  stage. Their loops would index out of bounds there.
* **Times at rest**: :math:`\Delta s / 0` is :math:`\infty`: ``t_ref`` is ``inf`` after the
  first point where the filtered limit is 0 for good (jerkplan's contract); their output
  writes ``t + 0.1`` per point there instead.
* **The last point** keeps the problem's own limit (their code writes 0 there always; all their
  scenarios end in a stop), lowered to the last segment's value where an obstacle acts on it.
* **The first point** keeps at least ``v0``, as in :func:`problems.obstacle_filter.velocity_limit_filter`.
* :math:`v_\alpha` is clipped at 0 and is :math:`\infty` when :math:`t_\alpha \ge t_{out}`
  (their division would give a negative speed).
* The region test ("lies within R") is the geometric one their Boost.Geometry call intends:
  every point of the segment in the closed region and some point in its interior. Measured
  against ``boost::geometry::within`` (Boost 1.74) on their polygon, built as their code builds
  it, for 3000 random segments per scenario: the same answer on every one for ``normal``,
  ``accelerate``, ``stop`` and ``wait``. Where the road limit is 0 before the last point
  (``zero_maximum``) their reference ends in a wait along the top edge, the polygon gets a
  zero-width spike, and Boost's answer is no longer the geometric one (about a quarter of the
  segments differ, both ways); there this variant keeps the geometric test. On their
  ``zero_maximum`` obstacle both give the same result (it does not act).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from .obstacle_filter import ObstacleEvent, ObstacleFilterResult
from .problem import Obstacle, Problem

#: Below this the road limit counts as zero (their ``modifyMaximumVelocity``).
ZERO_LIMIT = 1e-6
#: Below this an obstacle counts as static (their ``low_velocity_threshold``).
STATIC_SPEED = 1e-3
#: Time added per point of the reference trajectory once it is at rest (their convention), s.
REST_STEP = 0.1
#: Segments whose cross product is below this are taken as parallel (no meeting point).
_PARALLEL = 1e-6
#: The part of a negative-intercept obstacle tested for "left" ends this long before the meeting.
_BEFORE_MEETING = 1e-3

_STATIC, _POSITIVE, _NEG_LEFT, _NEG_RIGHT, _IGNORE = "static", "positive", "negative-left", "negative-right", "ignore"


@dataclass(frozen=True)
class _Reference:
    """The reference trajectory along the road limit: its points (t, s) and the lowered limit."""

    t: list[float]
    s: list[float]
    v_road: list[float]


def _road_limit(v_limit: np.ndarray) -> tuple[np.ndarray, int]:
    """Road limit with zeros from the first zero (among points 0..N-2) on, and that index (N-1: none)."""
    v = np.array(v_limit, dtype=float)
    zero = np.flatnonzero(np.abs(v[:-1]) < ZERO_LIMIT)
    k = int(zero[0]) if zero.size else len(v) - 1
    if k < len(v) - 1:
        v[k:] = 0.0
    return v, k


def _reference(s: np.ndarray, v_road: np.ndarray, k: int) -> _Reference:
    s_l, v_l = s.tolist(), v_road.tolist()
    n = len(s_l)
    t = [0.0] * n
    pos = list(s_l)
    for i in range(n - 1):
        if i < k:
            t[i + 1] = t[i] + (s_l[i + 1] - s_l[i]) / v_l[i]
        else:
            t[i + 1] = t[i] + REST_STEP
            pos[i + 1] = s_l[k]
    return _Reference(t, pos, v_l)


def _cross(ax: float, ay: float, bx: float, by: float) -> float:
    return ax * by - ay * bx


def _meet(p0, p1, q0, q1):
    """Where segment p0-p1 meets segment q0-q1 (points as (t, s)), or None (also when parallel)."""
    rx, ry = p1[0] - p0[0], p1[1] - p0[1]
    qx, qy = q1[0] - q0[0], q1[1] - q0[1]
    den = _cross(rx, ry, qx, qy)
    if abs(den) < _PARALLEL:
        return None
    u = _cross(q0[0] - p0[0], q0[1] - p0[1], qx, qy) / den  # along p
    w = _cross(rx, ry, p0[0] - q0[0], p0[1] - q0[1]) / den  # along q
    if u < 0.0 or u > 1.0 or w < 0.0 or w > 1.0:
        return None
    return (p0[0] + u * rx, p0[1] + u * ry)


def _first_meeting(ref: _Reference, q0, q1):
    """The first reference segment (in path order) that meets q0-q1, and the point."""
    t, s = ref.t, ref.s
    for i in range(len(t) - 1):
        hit = _meet((t[i], s[i]), (t[i + 1], s[i + 1]), q0, q1)
        if hit is not None:
            return hit
    return None


def _s_ref_at(ref: _Reference, tq: float) -> float:
    """Reference position at time tq (piecewise linear in t; times are non-decreasing)."""
    t = ref.t
    j = bisect.bisect_right(t, tq)
    if j <= 0:
        return ref.s[0]
    if j >= len(t):
        return ref.s[-1]
    t0, t1 = t[j - 1], t[j]
    if t1 <= t0:
        return ref.s[j]
    return ref.s[j - 1] + (tq - t0) / (t1 - t0) * (ref.s[j] - ref.s[j - 1])


def _lies_ahead(ref: _Reference, a, b) -> bool:
    r"""Whether segment a-b (points (t, s), t_a <= t_b) lies within the region ahead of the reference.

    The region is :math:`\{0 \le t \le t_{N-1},\ s_{ref}(t) \le s \le s_{ref,N-1}\}`. The test is
    exact for the piecewise-linear reference: the segment minus the reference is linear between
    the reference's breakpoints, so it is checked at those and at the segment's ends; "some
    interior point" is checked at the midpoints between them.
    """
    if a[0] > b[0]:
        a, b = b, a
    t_end, s_top = ref.t[-1], ref.s[-1]
    if a[0] < ref.t[0] or b[0] > t_end or max(a[1], b[1]) > s_top:
        return False
    inner = [x for x in ref.t if a[0] < x < b[0]]
    knots = [a[0], *inner, b[0]]

    def seg_s(tq: float) -> float:
        if b[0] == a[0]:
            return a[1]
        return a[1] + (tq - a[0]) / (b[0] - a[0]) * (b[1] - a[1])

    if any(seg_s(x) < _s_ref_at(ref, x) for x in knots):
        return False
    if len(knots) == 1 or b[0] == a[0]:
        mids = [a[0]]
    else:
        mids = [0.5 * (x + y) for x, y in zip(knots[:-1], knots[1:])]
    return any(
        ref.t[0] < x < t_end and _s_ref_at(ref, x) < seg_s(x) < s_top for x in mids
    )


def _classify(ref: _Reference, obs: Obstacle) -> str:
    o_in, o_out = (obs.t_in, obs.s_in), (obs.t_out, obs.s_out)
    y0 = obs.s_in - obs.v * obs.t_in
    hit = _first_meeting(ref, o_in, o_out)
    if hit is None and _lies_ahead(ref, o_in, o_out):
        return _IGNORE
    if obs.v < STATIC_SPEED:
        return _STATIC
    if y0 > 0.0:
        return _POSITIVE
    if hit is None:
        return _NEG_RIGHT
    t_cut = max(hit[0] - _BEFORE_MEETING, obs.t_in)
    s_cut = obs.s_in + obs.v * (t_cut - obs.t_in)
    return _NEG_LEFT if _lies_ahead(ref, o_in, (t_cut, s_cut)) else _NEG_RIGHT


def _time(ds: float, v: float) -> float:
    return ds / v if v > 0.0 else math.inf


@dataclass
class _Rule:
    """One obstacle's effect: limit per point, time per segment, and its event."""

    v: list[float]
    dt: list[float]
    event: ObstacleEvent
    acts_on_last_segment: bool


def _no_effect(ref: _Reference, s: list[float], obs: Obstacle, ignored: bool = True) -> _Rule:
    dt = [_time(s[i + 1] - s[i], ref.v_road[i]) for i in range(len(s) - 1)]
    return _Rule(list(ref.v_road), dt, ObstacleEvent(obstacle=obs, ignored=ignored), False)


def _apply(ref: _Reference, s: list[float], obs: Obstacle, d_alpha: float, d_beta: float) -> _Rule:
    """The authors' rule for one obstacle (module docstring, steps 3-5)."""
    kind = _classify(ref, obs)
    if kind == _IGNORE:
        return _no_effect(ref, s, obs)
    y0 = obs.s_in - obs.v * obs.t_in
    if kind == _NEG_RIGHT:
        hit = _first_meeting(ref, (0.0, obs.s_in), (obs.t_in, obs.s_in))
    else:
        hit = _first_meeting(ref, (0.0, y0), (obs.t_out, obs.s_out))
    if hit is None:
        return _no_effect(ref, s, obs)
    tp, sp = hit
    if kind == _POSITIVE and obs.t_in < tp:
        tp, sp = obs.t_in, obs.s_in
    elif kind == _NEG_LEFT and (obs.t_in < tp or (tp < obs.t_in and obs.s_in - sp > d_alpha)):
        tp, sp = obs.t_in, obs.s_in
    w = 0.0 if kind == _NEG_RIGHT else obs.v  # speed of the obstacle in stages 1 and 2

    n = len(s)
    v_road = ref.v_road
    v = list(v_road)
    dt = [_time(s[j + 1] - s[j], v_road[j]) for j in range(n - 1)]  # the road limit's, where no stage acts
    t = 0.0
    # stage 1: at the road limit while the next point stays d_alpha behind the obstacle
    i = 0
    while i < n - 1:
        h = s[i + 1] - s[i]
        step = _time(h, v_road[i])
        gap = sp + w * max(t + step - tp, 0.0) - s[i + 1] if w > 0.0 else sp - s[i + 1]
        if gap < d_alpha:
            break
        dt[i] = step
        t += step
        i += 1
    if i >= n - 1:  # never within d_alpha
        return _no_effect(ref, s, obs, ignored=False)
    i_alpha, t_alpha, s_alpha = i, t, s[i]
    if kind == _NEG_RIGHT:
        num, den = obs.s_in - d_beta - s_alpha, obs.t_in - t_alpha
    else:
        num, den = obs.s_out - s_alpha, obs.t_out - t_alpha
    v_alpha = max(num, 0.0) / den if den > 0.0 else math.inf
    # stage 2: at min(road, v_alpha) while the next point stays d_beta behind the obstacle
    while i < n - 1:
        h = s[i + 1] - s[i]
        vi = min(v_alpha, v_road[i])
        step = _time(h, vi)
        gap = sp + w * (t + step - tp) - s[i + 1] if w > 0.0 else sp - s[i + 1]
        if gap < d_beta:
            break
        v[i], dt[i] = vi, step
        t += step
        i += 1
    if i >= n - 1:  # never within d_beta: v_alpha to the end
        event = ObstacleEvent(obs, False, s_alpha, t_alpha, v_alpha)
        return _Rule(v, dt, event, True)
    i_beta, t_beta = i, t
    if kind == _STATIC:  # stage 3: stop for good
        for j in range(i_beta, n):
            v[j] = 0.0
        for j in range(i_beta, n - 1):
            dt[j] = math.inf
        event = ObstacleEvent(obs, False, s_alpha, t_alpha, v_alpha, s[i_beta], t_beta, obs.v, s[i_beta])
        return _Rule(v, dt, event, True)
    # stage 3: at min(road, v) until the reference passes t_out, then the road limit
    acts_last = False
    while i < n - 1:
        h = s[i + 1] - s[i]
        vi = min(obs.v, v_road[i])
        step = _time(h, vi)
        if t < obs.t_out < t + step:  # leaves during this segment: the rest at the road limit
            first = obs.t_out - t
            step = first + _time(h - vi * first, v_road[i]) if h - vi * first > 0.0 else first
        v[i], dt[i] = vi, step
        t += step
        acts_last = i == n - 2
        i += 1
        if obs.t_out <= t:
            break
    event = ObstacleEvent(obs, False, s_alpha, t_alpha, v_alpha, s[i_beta], t_beta, obs.v)
    return _Rule(v, dt, event, acts_last)


def authors_velocity_limit_filter(problem: Problem) -> ObstacleFilterResult:
    r"""Lower the speed limit for the obstacles as the authors' public code does.

    See the module docstring for the rule, its three stages and what is decided where their
    code has no answer. With one obstacle this is their ``modifyMaximumVelocity`` followed by
    ``categorizeObstacles`` and the ``calc*ObsVelocity`` of its class; with several, the
    point-wise minimum of the per-obstacle limits:

    .. math::

        \hat v_i = \min\big(\bar v_i,\ \min_k \hat v^{(k)}_i\big),\qquad
        t_{i+1} = t_i + \max_k \Delta t^{(k)}_i,

    where :math:`\Delta t^{(k)}_i` is obstacle :math:`k`'s time for segment :math:`i`
    (:math:`\Delta s_i / \bar v_i` where it does not act).

    Parameters
    ----------
    problem : Problem
        Uses ``s``, ``v_limit`` (road limit with curvature and terminal velocity), ``v0``, the
        obstacles, ``d_alpha`` (their ``margin_s1``, 3 m) and ``d_beta`` (``margin_s2``, 1 m).

    Returns
    -------
    ObstacleFilterResult
        ``v_hat``: the lowered limit (read-only); ``t_ref``: the reference times along it
        (``inf`` after a stop for good); ``events``: one per obstacle, ``ignored`` when the
        obstacle does not act (their class *ignore*, or no meeting point with the reference),
        ``s_alpha``/``t_alpha``/``v_alpha`` where stage 2 starts, ``s_beta``/``t_beta``/``v_beta``
        where stage 3 starts, ``stop_at`` for a static obstacle.

    Examples
    --------
    >>> from problems import load_scenario
    >>> r = authors_velocity_limit_filter(load_scenario("normal"))
    >>> [round(float(x), 6) for x in (r.events[0].v_alpha, r.v_hat[60], r.v_hat[150], r.t_ref[-1])]
    [2.4375, 2.4375, 2.0, 10.076026]
    """
    s_arr = problem.s
    v_road, k = _road_limit(problem.v_limit)
    s = s_arr.tolist()
    ref = _reference(s_arr, v_road, k)
    rules = [_apply(ref, s, obs, problem.d_alpha, problem.d_beta) for obs in problem.obstacles]
    if not rules:
        rules_v = [list(ref.v_road)]
        dt = [_time(s[i + 1] - s[i], ref.v_road[i]) for i in range(len(s) - 1)]
        acts_last = False
    else:
        rules_v = [r.v for r in rules]
        dt = [max(col) for col in zip(*(r.dt for r in rules))]
        acts_last = any(r.acts_on_last_segment for r in rules)
    v = np.min(np.array(rules_v), axis=0)
    v[-1] = min(v_road[-1], v[-2]) if acts_last else v_road[-1]
    if v[0] < problem.v0:  # the vehicle is already there at that speed
        v[0] = problem.v0
    t = np.zeros(len(s))
    t[1:] = np.cumsum(dt)  # sequential sums, as the stages accumulate them
    v.setflags(write=False)
    t.setflags(write=False)
    return ObstacleFilterResult(v, t, tuple(r.event for r in rules))
