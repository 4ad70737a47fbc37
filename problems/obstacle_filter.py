r"""Velocity-limit filter (the paper's Section III.A, Algorithm 1): obstacles -> lower speed limit.

The ego vehicle is imagined driving at the (already lowered) limit, point by point, with
reference times :math:`t_{i+1} = t_i + \Delta s_i / \hat v_i`. For every obstacle that is
*ahead* of the ego vehicle when it cuts in, the gap :math:`g_i = s_{obs}(t_i) - s_i` is watched
while the obstacle is on the path:

* :math:`g_i \le d_\beta`: the limit becomes :math:`v_\beta = v_{obs}` (follow it);
* :math:`g_i \le d_\alpha`: the limit becomes
  :math:`v_\alpha = (s_{out} - s_\alpha) / (t_{out} - t_\alpha)`, fixed at the first point
  :math:`(s_\alpha, t_\alpha)` where the gap drops below :math:`d_\alpha`: the speed that
  reaches the obstacle's exit point :math:`s_{out}` when it leaves;
* otherwise the limit is unchanged.

Every obstacle is handled (the authors' code handles one): the new limit is the minimum of
the rules of all obstacles. Two cases the paper leaves open are decided here:

* An obstacle that cuts in *behind* the ego vehicle (the reference trajectory has already
  passed ``s_in`` at ``t_in``) is ignored.
* A static obstacle (``v = 0``) within ``d_beta``: the vehicle must stop and wait, which an
  arc-length parametrisation cannot represent (time is infinite at rest). The limit is 0
  from that point to the end of the path: the plan ends in a stop, and a receding-horizon
  planner re-plans once the obstacle has left.

A zero speed limit of the road at an isolated point (a stop line) is a touch-and-go stop: the
reference time of its segment is :math:`2\Delta s / v_{i+1}` (the exact time of a constant
acceleration from rest) instead of :math:`\Delta s / 0`.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import native
from .problem import Obstacle, Problem


@dataclass(frozen=True)
class ObstacleEvent:
    """Where the filter acted for one obstacle (for plots such as the paper's Fig. 1).

    ``s_alpha``/``t_alpha``: first point within ``d_alpha`` (``v_alpha`` applied from there);
    ``s_beta``/``t_beta``: first point within ``d_beta`` (``v_beta`` applied from there);
    ``None`` where that stage was never reached; ``ignored`` for obstacles behind the ego.
    """

    obstacle: Obstacle
    ignored: bool
    s_alpha: float | None = None
    t_alpha: float | None = None
    v_alpha: float | None = None
    s_beta: float | None = None
    t_beta: float | None = None
    v_beta: float | None = None
    stop_at: float | None = None


@dataclass(frozen=True)
class ObstacleFilterResult:
    """Output of :func:`velocity_limit_filter`.

    Attributes
    ----------
    v_limit : ndarray, shape (N,)
        The lowered speed limit :math:`\\hat v_{\\max}`.
    t_ref : ndarray, shape (N,)
        Reference times along it (``inf`` after a stop for good).
    events : tuple of ObstacleEvent
        One per obstacle, in the problem's order.
    """

    v_limit: np.ndarray
    t_ref: np.ndarray
    events: tuple[ObstacleEvent, ...]


def reference_times(s: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Times along a speed profile driven exactly at ``v``; isolated zeros are touch-and-go."""
    s, v = np.asarray(s, dtype=float).tolist(), np.asarray(v, dtype=float).tolist()  # floats: fast loop
    t = [0.0] * len(s)
    for i in range(len(s) - 1):
        t[i + 1] = t[i] + _segment_time(s[i + 1] - s[i], v[i], v[i + 1])
    return np.array(t)


def _segment_time(ds: float, v_here: float, v_next: float) -> float:
    if v_here > 0:
        return ds / v_here
    if v_next > 0:
        return 2.0 * ds / v_next
    return math.inf


# Classes of an obstacle at a reference point (the fast filter's bookkeeping). The limit an
# obstacle imposes at a point depends only on its class there: nothing, v_alpha or v_beta.
_UNDECIDED = 0  # t_i < t_in: not on the path yet, relevance not decided
_IGNORED = 1  # cut in behind the ego vehicle (final)
_OUTSIDE = 2  # relevant, but it has left the path: t_i > t_out (final: times only increase)
_CLEAR = 3  # relevant, on the path, gap > d_alpha
_ALPHA = 4  # d_beta < gap <= d_alpha: limit v_alpha
_BETA = 5  # gap <= d_beta: limit v_beta = v

# When the classes change at points only _NEAR points apart _STREAK times in a row (a gap that
# hovers at d_alpha or d_beta), the next points are processed one by one, as the loop does:
# _SCALAR_RUN of them, doubled each time the chatter goes on.
_NEAR = 8
_STREAK = 3
_SCALAR_RUN = 32
# A clear obstacle's bound is moved on by the cheap distance argument while it gains this much.
_LEAP = 8
# Below this limit (m/s) a segment time ds / c may overflow to inf.
_TINY_SPEED = 1e-250
_SILENT = contextlib.nullcontext()


_KERNEL_SOURCE = Path(__file__).with_name("obstacle_kernel.c")
_P, _D, _L = ctypes.c_void_p, ctypes.c_double, ctypes.c_long
_KERNEL_SIGNATURE = {"obstacle_filter": ([_L, _P, _P, _L, _P, _P, _P, _P, _P, _D, _D, _P, _P, _P, _P], None)}


def _kernel():
    """The C loop (``obstacle_kernel.c``, :mod:`problems.native`), or ``None`` without a compiler."""
    fns = native.functions(_KERNEL_SOURCE, _KERNEL_SIGNATURE)
    return None if fns is None else fns["obstacle_filter"]


def velocity_limit_filter(problem: Problem) -> ObstacleFilterResult:
    """Lower the speed limit of ``problem`` so that the vehicle keeps clear of its obstacles.

    The limit at the first point is never put below ``v0``: the vehicle is already there at
    that speed (an obstacle within ``d_beta`` of the start can only act from the next point).

    Parameters
    ----------
    problem : Problem
        Uses ``s``, ``v_limit`` (road limit with curvature and terminal velocity), the
        obstacles, ``d_alpha`` and ``d_beta``.

    Returns
    -------
    ObstacleFilterResult
        Bit-identical to :func:`_reference_filter`, the specification: computed by its loop
        written in C where a C compiler is available (``obstacle_kernel.c``), else by the
        vectorised numpy path :func:`_fast_filter`.
    """
    kernel = _kernel()
    return _keep_initial_speed(problem, _native_filter(problem, kernel) if kernel else _fast_filter(problem))


def _native_filter(problem: Problem, kernel) -> ObstacleFilterResult:
    """:func:`_reference_loop` run by the C kernel (the same operations in the same order)."""
    s, v_road = problem.s, problem.v_limit
    n, obstacles = len(s), problem.obstacles
    m = len(obstacles)
    data = np.array([[o.s_in, o.t_in, o.t_out, o.s_out, o.v] for o in obstacles], dtype=float).T.copy() \
        if m else np.zeros((5, 1))
    v_hat, t = np.empty(n), np.empty(n)
    relevant = np.empty(max(m, 1), dtype=f"i{ctypes.sizeof(ctypes.c_long)}")  # C long
    ev = np.empty((max(m, 1), 6))
    s_c, v_c = np.ascontiguousarray(s, dtype=float), np.ascontiguousarray(v_road, dtype=float)
    base, row = data.ctypes.data, data.strides[0]
    kernel(n, s_c.ctypes.data, v_c.ctypes.data, m, base, base + row, base + 2 * row, base + 3 * row,
           base + 4 * row, float(problem.d_alpha), float(problem.d_beta), v_hat.ctypes.data, t.ctypes.data,
           relevant.ctypes.data, ev.ctypes.data)
    rel = relevant.tolist()
    # Python floats, and None where the kernel wrote NaN (the loop's "not reached"); the fields
    # are s_alpha, t_alpha, v_alpha, s_beta, t_beta, then v_beta (the obstacle's speed once
    # within d_beta) and stop_at
    fields = [[None if x != x else x for x in row] for row in ev.tolist()]
    events = tuple([
        ObstacleEvent(obs, rel[k] != 1, *f[:5], obs.v if f[3] is not None else None, f[5])
        for k, (obs, f) in enumerate(zip(obstacles, fields))
    ])
    if m:  # as the loop: without obstacles it returns a writeable copy of the road limit
        v_hat.setflags(write=False)
    return ObstacleFilterResult(v_hat, t, events)


def _keep_initial_speed(problem: Problem, result: ObstacleFilterResult) -> ObstacleFilterResult:
    if result.v_limit[0] >= problem.v0:
        return result
    v = np.array(result.v_limit, dtype=float)
    v[0] = problem.v0
    v.setflags(write=False)
    return ObstacleFilterResult(v, result.t_ref, result.events)


def _fast_filter(problem: Problem) -> ObstacleFilterResult:
    """The fast path of :func:`velocity_limit_filter`, bit-identical to :func:`_reference_loop`.

    Notes
    -----
    The rule at a point depends only on each obstacle's class there (undecided, ignored, off
    the path, clear, within ``d_alpha``, within ``d_beta``). While the classes stay as they
    are, the limit is ``min(v_road, c)`` for one constant ``c``, and the reference times of the
    rest of the path are a cumulative sum of segment times, with the loop's order of additions.
    The first point where some class would change along these candidate times is found with
    vectorised comparisons; everything before it is final, that point is processed exactly as
    the loop does, and the candidate is rebuilt only if the change lowers or raises the limit
    somewhere ahead. Each obstacle changes class only a few times, so a handful of O(N) numpy
    passes replace the per-point loop.
    """
    s, v_road = problem.s, problem.v_limit
    n = len(s)
    ds = s[1:] - s[:-1]
    v_here = v_road[:-1]
    v_low = v_here.min()
    no_zero = bool(v_low > 0.0)
    if no_zero:
        road_tiny = bool(v_low < _TINY_SPEED)
    else:  # some limit in (0, _TINY_SPEED): more such values than zeros
        road_tiny = np.count_nonzero(v_road < _TINY_SPEED) > n - np.count_nonzero(v_road)
    # seg_road[j]: the time of segment j at the road limit (the loop's _segment_time)
    with np.errstate(over="ignore") if road_tiny else _SILENT:
        if no_zero:
            seg_road = ds / v_here
        else:  # divisions only where they are defined (np.errstate would cost more than the rest)
            v_next = v_road[1:]
            seg_road = np.full(n - 1, math.inf)
            np.divide(2.0 * ds, v_next, out=seg_road, where=v_next > 0)
            np.divide(ds, v_here, out=seg_road, where=v_here > 0)
    t = np.empty(n)
    t[0] = 0.0
    obstacles = problem.obstacles
    if not obstacles:
        t[1:] = seg_road
        with np.errstate(over="ignore") if road_tiny else _SILENT:
            np.add.accumulate(t, out=t)  # sequential sums: t[i+1] = t[i] + seg[i], as the loop
        return ObstacleFilterResult(v_road.copy(), t, ())

    d_alpha, d_beta = problem.d_alpha, problem.d_beta
    m = len(obstacles)
    cls = [_UNDECIDED] * m
    s_alpha: list[float | None] = [None] * m
    t_alpha: list[float | None] = [None] * m
    v_alpha: list[float | None] = [None] * m
    s_beta: list[float | None] = [None] * m
    t_beta: list[float | None] = [None] * m
    stop_at: list[float | None] = [None] * m
    v_hat = v_road.copy()
    s_item, v_road_item, t_item = s.item, v_road.item, t.item
    inf = math.inf

    def process(i: int, t_i: float, s_i: float) -> float:
        """The loop's rule at point i (t[i] = t_i set): the obstacles' limit there (inf: none),
        or -1.0 to stop for good. The limit stays the same while no class changes."""
        limit = inf
        stop = False
        for k in range(m):
            c = cls[k]
            if c == _IGNORED or c == _OUTSIDE:
                continue
            obs = obstacles[k]
            if c == _UNDECIDED:
                if not t_i >= obs.t_in:
                    continue
                if i == 0:
                    s_ego_at_tin = s_i
                elif math.isinf(t_i):
                    s_ego_at_tin = s_item(i - 1)
                else:
                    t_prev, s_prev = t_item(i - 1), s_item(i - 1)
                    w = (obs.t_in - t_prev) / (t_i - t_prev)
                    s_ego_at_tin = s_prev + w * (s_i - s_prev)
                if not s_ego_at_tin <= obs.s_in:
                    cls[k] = _IGNORED
                    continue
            if not (obs.t_in <= t_i <= obs.t_out):
                cls[k] = _OUTSIDE  # t_i >= t_in once decided: it has left
                continue
            gap = obs.s_in + obs.v * (t_i - obs.t_in) - s_i
            if gap <= d_beta:
                cls[k] = _BETA
                if s_beta[k] is None:
                    s_beta[k], t_beta[k] = s_i, t_i
                limit = min(limit, obs.v)
                if obs.v <= 0.0:
                    stop_at[k] = s_i
                    stop = True
            elif gap <= d_alpha:
                cls[k] = _ALPHA
                if v_alpha[k] is None:
                    s_alpha[k], t_alpha[k] = s_i, t_i
                    v_alpha[k] = (obs.s_out - s_i) / (obs.t_out - t_i) if t_i < obs.t_out else inf
                limit = min(limit, v_alpha[k])
            else:
                cls[k] = _CLEAR
        return -1.0 if stop else limit

    lists: list[list[float]] = []

    def scalar_run(start: int, stop_before: int) -> tuple[int, float]:
        """Points start .. stop_before-1 one by one, as the loop (start >= 1).

        Returns the last point processed and the obstacles' limit there (-1.0: stopped)."""
        if not lists:
            lists.extend((s.tolist(), v_road.tolist()))
        s_l, v_road_l = lists
        t_i = t_item(start - 1)
        v_prev = v_hat.item(start - 1)
        for i in range(start, stop_before):
            s_i = s_l[i]
            v_next = v_road_l[i]
            if v_prev > 0:  # _segment_time, inline
                t_i = t_i + (s_i - s_l[i - 1]) / v_prev
            elif v_next > 0:
                t_i = t_i + 2.0 * (s_i - s_l[i - 1]) / v_next
            else:
                t_i = t_i + inf
            t[i] = t_i
            c = process(i, t_i, s_i)
            if c < 0.0:
                v_hat[i] = 0.0
                return i, c
            v_prev = min(v_next, c)
            v_hat[i] = v_prev
        return stop_before - 1, c

    s_abs = max(abs(s_item(0)), abs(s_item(n - 1)))
    win = [n] * m  # along the candidate: the first point with t > t_out (it leaves the path)

    def clear_bound(k: int, q: int) -> int:
        """A point up to which a clear obstacle certainly stays clear (q <= result <= win[k]).

        The gap shrinks at most by the distance driven, so it stays above d_alpha while
        s_j - s_q < gap_q - d_alpha (with a margin far above the rounding errors of the gaps).
        """
        obs = obstacles[k]
        s_q = s_item(q)
        gap_q = obs.s_in + obs.v * (t_item(q) - obs.t_in) - s_q
        margin = 1e-9 * (1.0 + abs(obs.s_in) + abs(obs.s_out) + s_abs + abs(d_alpha))
        x = gap_q - d_alpha - 2.0 * margin
        if not x > 0.0:
            return q
        return q + int(s[q:win[k]].searchsorted(s_q + x, "right"))

    def gap_change(k: int, q: int) -> int:
        """First point >= q where obstacle k's class differs from cls[k] (exact, vectorised)."""
        obs = obstacles[k]
        ck = cls[k]
        w = win[k]
        if w > q:
            gap = obs.s_in + obs.v * (t[q:w] - obs.t_in) - s[q:w]
            if ck == _CLEAR:
                change = gap <= d_alpha
            elif ck == _ALPHA:
                change = (gap <= d_beta) | (gap > d_alpha)
            else:
                change = gap > d_beta
            idx = int(change.argmax())
            if change[idx]:
                return q + idx
        return w

    def first_change(k: int, q: int) -> None:
        """ev[k]: no class change of obstacle k on q .. ev[k]-1; exact[k]: it changes at ev[k]."""
        obs = obstacles[k]
        ck = cls[k]
        if ck == _UNDECIDED:
            ev[k], exact[k] = q + int(t[q:].searchsorted(obs.t_in)), True  # first t >= t_in
            return
        win[k] = w = q + int(t[q:].searchsorted(obs.t_out, "right"))  # first t > t_out: it leaves
        if ck == _CLEAR and w > q:
            j = clear_bound(k, q)
            if j > q:
                ev[k], exact[k] = j, j >= w
                return
        elif w > q and c_cand >= obs.v and (w - 1 <= q or v_road[q:w - 1].min() >= obs.v):
            # The ego vehicle is nowhere slower than the obstacle, so the gap does not grow (but
            # for rounding: far below the margin). Within d_beta it stays there; within d_alpha
            # it stays there until it drops to d_beta, found by bisection.
            s_in, v, t_in = obs.s_in, obs.v, obs.t_in
            margin = 1e-12 * (w - q + 2) * (v * abs(t_item(w - 1)) + abs(s_in) + s_abs + 1.0)
            gap_q = s_in + v * (t_item(q) - t_in) - s_item(q)
            if ck == _BETA:
                if gap_q <= d_beta - margin:
                    ev[k], exact[k] = w, True
                    return
            elif gap_q <= d_alpha - margin:
                lo, hi = q - 1, w  # the gap at lo (>= p, alpha there) is above d_beta; hi: within, or w
                while hi - lo > 1:
                    mid = (lo + hi) >> 1
                    if s_in + v * (t_item(mid) - t_in) - s_item(mid) > d_beta:
                        lo = mid
                    else:
                        hi = mid
                if lo < q or s_in + v * (t_item(lo) - t_in) - s_item(lo) > d_beta + margin:
                    ev[k], exact[k] = hi, True  # and no point before lo is within d_beta
                    return
        ev[k], exact[k] = gap_change(k, q), True

    def refine(k: int) -> None:
        """Move the bound ev[k] of a clear obstacle on: leap while the gap is large, then search."""
        q = ev[k]
        j = clear_bound(k, q)
        if j >= q + _LEAP:
            ev[k], exact[k] = j, j >= win[k]
        else:
            ev[k], exact[k] = gap_change(k, q), True

    live = list(range(m))  # obstacles whose class can still change
    ev = [n] * m  # next class change of each live obstacle along the candidate times...
    exact = [True] * m  # ... or, where False, only a point before which it does not change
    c = process(0, 0.0, s_item(0))
    stopped = c < 0.0
    v_hat[0] = 0.0 if stopped else min(v_road_item(0), c)
    live = [k for k in live if cls[k] != _IGNORED and cls[k] != _OUTSIDE]
    p = 0  # last point processed: t[:p+1], v_hat[:p+1] and the classes at p are final
    c_cand = inf  # the candidate (t, v_hat after the last rebuild) is driven at min(v_road, c_cand)
    fresh = True  # the candidate must be (re)built from p
    road_from = 0  # v_hat[road_from + 1:] is still v_road
    changed = live
    streak, run = 0, _SCALAR_RUN
    while not stopped and p < n - 1:
        if fresh:
            fresh = False
            changed = live
            if not c > 0.0:  # cannot happen (a stop ends the plan, v_alpha > 0); stay exact anyway
                p, c = scalar_run(p + 1, n)
                stopped = c < 0.0
                break
            # the rest of the path driven at v_hat = min(v_road, c): times are the loop's sums
            # a speed of ~1e-300 m/s: segment times overflow to inf, as the loop's floats do
            # silently (np.errstate only then: it costs microseconds)
            with np.errstate(over="ignore") if road_tiny or c < _TINY_SPEED else _SILENT:
                if c == inf:
                    if road_from > p:
                        v_hat[p + 1:] = v_road[p + 1:]
                        road_from = p
                    t[p + 1:] = seg_road[p:]
                else:
                    np.minimum(v_road[p + 1:], c, out=v_hat[p + 1:])
                    road_from = n
                    if no_zero:
                        np.divide(ds[p:], v_hat[p:-1], out=t[p + 1:])
                    else:
                        t[p + 1:] = np.where(v_here[p:] > c, ds[p:] / c, seg_road[p:])  # v_hat: c or v_road
                tail = t[p:]
                np.add.accumulate(tail, out=tail)  # sequential: t[i+1] = t[i] + seg[i], as the loop
            c_cand = c
        for k in changed:
            first_change(k, p + 1)
        while True:  # the next class change: the earliest ev, made exact where it is a bound
            e, k_e = n, -1
            for k in live:
                if ev[k] < e:
                    e, k_e = ev[k], k
            if k_e < 0 or exact[k_e]:
                break
            refine(k_e)
        if e >= n:
            break
        # the next class change: point e exactly as the loop does
        c = process(e, t_item(e), s_item(e))
        stopped = c < 0.0
        v_hat[e] = 0.0 if stopped else min(v_road_item(e), c)
        streak = streak + 1 if e - p <= _NEAR else 0
        p = e
        if stopped or e == n - 1:
            break
        live = [k for k in live if cls[k] != _IGNORED and cls[k] != _OUTSIDE]
        if c != c_cand:
            # the candidate stays exact if min(v_road, c) is the same everywhere ahead
            lo = min(c, c_cand)
            fresh = not (lo >= v_road_item(e) and lo >= v_road[e:].max())
        if streak >= _STREAK:  # the classes chatter: point by point for a while
            p, c = scalar_run(e + 1, min(n, e + 1 + run))
            stopped = c < 0.0
            streak, run = 0, 2 * run
            live = [k for k in live if cls[k] != _IGNORED and cls[k] != _OUTSIDE]
            fresh = True
        elif streak == 0:
            run = _SCALAR_RUN
        if not fresh:
            changed = [k for k in live if ev[k] == e]

    if stopped and p < n - 1:  # waiting for a static obstacle: the plan ends in a stop
        v_hat[p:] = 0.0
        v_next = v_road[p + 1:]
        seg = np.full(n - 1 - p, inf)
        with np.errstate(over="ignore") if road_tiny else _SILENT:
            np.divide(2.0 * ds[p:], v_next, out=seg, where=v_next > 0)  # _segment_time(ds, 0, v_next)
            t[p + 1:] = seg
            tail = t[p:]
            np.add.accumulate(tail, out=tail)

    events = tuple([
        ObstacleEvent(  # positional (faster): obstacle, ignored, s/t/v_alpha, s/t/v_beta, stop_at
            obs, cls[k] == _UNDECIDED or cls[k] == _IGNORED, s_alpha[k], t_alpha[k], v_alpha[k],
            s_beta[k], t_beta[k], obs.v if s_beta[k] is not None else None, stop_at[k],
        )
        for k, obs in enumerate(obstacles)
    ])
    v_hat.setflags(write=False)
    return ObstacleFilterResult(v_hat, t, events)


def _reference_filter(problem: Problem) -> ObstacleFilterResult:
    """:func:`_reference_loop` with the same first-point rule as :func:`velocity_limit_filter`."""
    return _keep_initial_speed(problem, _reference_loop(problem))


def _reference_loop(problem: Problem) -> ObstacleFilterResult:
    """The specification of :func:`velocity_limit_filter`: a plain loop over the points.

    Kept as the readable definition (and the test oracle); :func:`velocity_limit_filter`
    returns exactly the same arrays and events, only faster. Inputs and output as there.
    """
    s, v_road = problem.s, problem.v_limit
    n = len(s)
    if not problem.obstacles:
        return ObstacleFilterResult(v_road.copy(), reference_times(s, v_road), ())

    d_alpha, d_beta = problem.d_alpha, problem.d_beta
    # Plain Python floats in the loop: numpy scalar arithmetic is ~10x slower per operation.
    s_l, v_road_l = s.tolist(), v_road.tolist()
    v_hat = list(v_road_l)
    t = [0.0] * n
    state = [dict(relevant=None, s_alpha=None, t_alpha=None, v_alpha=None, s_beta=None, t_beta=None)
             for _ in problem.obstacles]
    stop_at: list[float | None] = [None] * len(problem.obstacles)
    stopped = False
    for i in range(n):
        s_i = s_l[i]
        if i > 0:
            t[i] = t[i - 1] + _segment_time(s_i - s_l[i - 1], v_hat[i - 1], v_road_l[i])
        t_i = t[i]
        if stopped:
            v_hat[i] = 0.0
            continue
        limit = v_road_l[i]
        for k, obs in enumerate(problem.obstacles):
            st = state[k]
            if st["relevant"] is None and t_i >= obs.t_in:
                # Decide once, when the obstacle appears: ahead of the ego, or cut in behind it?
                # t_in lies in (t[i-1], t[i]]: interpolate the reference position there.
                if i == 0:
                    s_ego_at_tin = s_i
                elif math.isinf(t_i):
                    s_ego_at_tin = s_l[i - 1]
                else:
                    w = (obs.t_in - t[i - 1]) / (t_i - t[i - 1])
                    s_ego_at_tin = s_l[i - 1] + w * (s_i - s_l[i - 1])
                st["relevant"] = bool(s_ego_at_tin <= obs.s_in)
            if not st["relevant"] or not (obs.t_in <= t_i <= obs.t_out):
                continue
            gap = obs.s_in + obs.v * (t_i - obs.t_in) - s_i
            if gap <= d_beta:
                if st["s_beta"] is None:
                    st["s_beta"], st["t_beta"] = s_i, t_i
                limit = min(limit, obs.v)
                if obs.v <= 0.0:
                    stop_at[k] = s_i
            elif gap <= d_alpha:
                if st["v_alpha"] is None:
                    st["s_alpha"], st["t_alpha"] = s_i, t_i
                    # at t_out itself the obstacle is leaving: no speed is needed to reach s_out
                    st["v_alpha"] = (obs.s_out - s_i) / (obs.t_out - t_i) if t_i < obs.t_out else math.inf
                limit = min(limit, st["v_alpha"])
        v_hat[i] = limit
        if any(x is not None for x in stop_at):
            stopped = True  # waiting for a static obstacle: the plan ends in a stop
            v_hat[i] = 0.0
    v_hat = np.array(v_hat)
    t = np.array(t)

    events = tuple(
        ObstacleEvent(
            obstacle=obs,
            ignored=not bool(st["relevant"]),
            s_alpha=st["s_alpha"], t_alpha=st["t_alpha"], v_alpha=st["v_alpha"],
            s_beta=st["s_beta"], t_beta=st["t_beta"],
            v_beta=obs.v if st["s_beta"] is not None else None,
            stop_at=stop_at[k],
        )
        for k, (obs, st) in enumerate(zip(problem.obstacles, state))
    )
    v_hat.setflags(write=False)
    return ObstacleFilterResult(v_hat, t, events)


# ---------------------------------------------------------------------------- the safe model
#: The obstacle models a formulation can use (option ``obstacle_model``); the first is the default.
OBSTACLE_MODELS = ("safe", "paper", "authors")
#: Overlap (m) below which a gap still counts as kept, and an obstacle entering this close
#: behind the vehicle still counts as ahead: 1 um, nothing physical. Round-off of the summed
#: segment times is ~1e-12 m; an interior point's b ~ 1e-18 above a zero ceiling creeps by
#: ~2e-9 m over a 2 s wait, which 1e-9 m called a collision.
GAP_TOL = 1e-6


def plan_times(s: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Arrival times of a profile with the exact segment time ``2 ds / (v_i + v_{i+1})``
    (constant acceleration over a segment); ``inf`` from the first segment at rest on."""
    ds = np.diff(np.asarray(s, dtype=float))
    v = np.asarray(v, dtype=float)
    vsum = v[:-1] + v[1:]
    with np.errstate(divide="ignore", over="ignore"):  # v ~ 1e-300: a segment of "infinite" time, as meant
        seg = np.where(vsum > 0, 2.0 * ds / np.where(vsum > 0, vsum, 1.0), np.inf)
    return np.concatenate([[0.0], np.cumsum(seg)])


def earliest_times(problem: Problem) -> np.ndarray:
    """Arrival times of the fastest plan the limits allow, the safe model's first reference.

    The jerk filter's forward pass from ``(v0, a0)`` under the road limit accelerates as hard
    as ``a_max`` and ``j_max`` let it, so no jerk-limited plan is faster at any point (for a
    plan without jerk limit, such as the QP's, it is a good guess, no bound: the safe model's
    verification covers it). Its exact segment times give each point's earliest arrival.
    """
    from .jerk_filter import forward_pass_problem  # the jerk filter imports nothing from here

    v = np.minimum(forward_pass_problem(problem), problem.v_limit)
    return plan_times(problem.s, v)


def velocity_limit_along(problem: Problem, t_ref: np.ndarray, ceiling: np.ndarray | None = None
                         ) -> ObstacleFilterResult:
    r"""The velocity-limit filter's rule evaluated along given arrival times ``t_ref``.

    The rule is Algorithm 1's: for an obstacle that is ahead of the reference when it enters
    (:math:`s_{ref}(t_{in}) \le s_{in}`, position interpolated between points), the gap
    :math:`g_i = s_{obs}(\max(t_i, t_{in})) - s_i` at every point reached before it leaves,
    :math:`t_i \le t_{out}` (before :math:`t_{in}` it is taken as standing at :math:`s_{in}`:
    the vehicle will be behind it when it appears), lowers the limit to :math:`v_{obs}` where
    :math:`g_i \le d_\beta` (to 0 from there to the end of the path for a static obstacle) and
    to :math:`v_\alpha = (s_{out} - s_\alpha)/(t_{out} - t_\alpha)` where
    :math:`d_\beta < g_i \le d_\alpha`, with :math:`(s_\alpha, t_\alpha)` the first such point.
    Unlike Algorithm 1, whose times are those of driving at the lowered limit itself, the
    times here are given (the earliest arrivals of :func:`earliest_times`, or the solved
    plan's own), so every point is independent of the others and no loop is needed.

    Parameters
    ----------
    problem : Problem
    t_ref : ndarray, shape (N,)
        Non-decreasing reference arrival times (``inf`` once the reference rests for good).
    ceiling : ndarray, shape (N,), optional
        A limit to lower further (default: the road limit ``problem.v_limit``): the result is
        at most ``ceiling`` everywhere, so repeated calls lower the limit monotonically.

    Returns
    -------
    ObstacleFilterResult
        The lowered limit (never below ``v0`` at the first point), ``t_ref`` and one event per
        obstacle.
    """
    s = problem.s
    t = np.asarray(t_ref, dtype=float)
    v_hat = np.array(problem.v_limit if ceiling is None else ceiling, dtype=float)
    finite = np.isfinite(t)
    tf, sf = t[finite], s[finite]
    events = []
    for obs in problem.obstacles:
        # where the reference is when the obstacle enters: interpolated, or its last finite
        # point once it rests for good; gone if it left the path before t_in
        if obs.t_in > tf[-1] and finite.all():
            events.append(ObstacleEvent(obs, True))
            continue
        s_at_tin = float(np.interp(obs.t_in, tf, sf))
        if s_at_tin > obs.s_in + GAP_TOL:  # the verdict's rule (problems.metrics.clearance)
            events.append(ObstacleEvent(obs, True))
            continue
        # Ahead of the reference when it enters, so the vehicle is behind s_in at t_in: before
        # then the obstacle is taken as standing at s_in (as the authors' code does), so that a
        # plan close to s_in when it appears slows down before, not only after, t_in.
        window = finite & (t <= obs.t_out)
        t_w = np.where(window, np.maximum(t, obs.t_in), obs.t_in)
        gap = np.where(window, obs.s_in + obs.v * (t_w - obs.t_in) - s, np.inf)
        beta = np.flatnonzero(gap <= problem.d_beta)
        alpha = np.flatnonzero((gap > problem.d_beta) & (gap <= problem.d_alpha))
        ev: dict = {}
        if alpha.size:
            i = int(alpha[0])
            # at t_out itself the obstacle is leaving: no speed is needed to reach s_out
            v_alpha = (obs.s_out - s[i]) / (obs.t_out - t[i]) if t[i] < obs.t_out else math.inf
            v_hat[alpha] = np.minimum(v_hat[alpha], v_alpha)
            ev.update(s_alpha=float(s[i]), t_alpha=float(t[i]), v_alpha=float(v_alpha))
        if beta.size:
            i = int(beta[0])
            ev.update(s_beta=float(s[i]), t_beta=float(t[i]), v_beta=obs.v)
            if obs.v <= 0.0:
                v_hat[i:] = 0.0  # wait behind a static obstacle: the plan ends in a stop
                ev["stop_at"] = float(s[i])
            else:
                v_hat[beta] = np.minimum(v_hat[beta], obs.v)
        events.append(ObstacleEvent(obs, False, **ev))
    v_hat[0] = max(v_hat[0], problem.v0)  # the vehicle is already there at that speed
    v_hat.setflags(write=False)
    return ObstacleFilterResult(v_hat, t, tuple(events))
