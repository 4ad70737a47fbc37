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

import math
from dataclasses import dataclass

import numpy as np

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


def velocity_limit_filter(problem: Problem) -> ObstacleFilterResult:
    """Lower the speed limit of ``problem`` so that the vehicle keeps clear of its obstacles.

    Parameters
    ----------
    problem : Problem
        Uses ``s``, ``v_limit`` (road limit with curvature and terminal velocity), the
        obstacles, ``d_alpha`` and ``d_beta``.

    Returns
    -------
    ObstacleFilterResult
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
                    st["v_alpha"] = (obs.s_out - s_i) / (obs.t_out - t_i)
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
