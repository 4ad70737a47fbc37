r"""Measure a velocity profile against the *exact* constraints of a problem.

Whatever formulation produced it, a profile ``(b, a)`` on the grid is judged by the exact
discrete model of the paper (eq. 5):

* velocity :math:`v_i = \sqrt{\max(b_i, 0)}` against the speed limit ``problem.v_limit``;
* acceleration against :math:`[a_{\min,i}, a_{\max,i}]`;
* exact jerk :math:`j_i = (a_{i+1}-a_i)\,v_i/\Delta s_i` against :math:`[j_{\min,i}, j_{\max,i}]`;
* dynamics residual :math:`|b_{i+1} - b_i - 2 a_i \Delta s_i|`;
* arrival times with the exact segment time :math:`2\Delta s_i/(v_i+v_{i+1})` of a constant
  acceleration;
* the smallest gap to each obstacle in the s-t plane.

Standstill: where :math:`v_i = 0` the jerk row of the model vanishes (:math:`j_i = 0` whatever
:math:`a_{i+1}-a_i`), so a jump of acceleration at rest is not bounded by the model. Such a jerk
is reported as ``NaN`` ("not supported by the model") and counted in
``standstill_accel_jumps``; a segment with both ends at rest takes infinite time, so every later
arrival time and the travel time are ``inf``, and ``stalled_at_s`` says where the vehicle stopped.
The last point has no following segment: its jerk is ``NaN``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from problems.problem import Obstacle, Problem

#: Velocity below which a point counts as "at rest" (m/s).
V_REST = 1e-6
#: Acceleration change at rest that counts as a jump (m/s^2).
DA_JUMP = 1e-6


@dataclass(frozen=True)
class Profile:
    """A velocity profile on the grid, shape (N,) each; ``jerk[-1]`` is NaN (no next segment)."""

    s: np.ndarray
    b: np.ndarray
    v: np.ndarray
    a: np.ndarray
    jerk: np.ndarray
    t: np.ndarray


def profile_from(problem: Problem, b: np.ndarray, a: np.ndarray) -> Profile:
    """Rebuild ``v``, the exact jerk and arrival times from ``(b, a)`` (see the module docstring)."""
    s = problem.s
    b = np.asarray(b, dtype=float)
    a = np.asarray(a, dtype=float)
    v = np.sqrt(np.maximum(b, 0.0))
    ds = problem.ds
    da = np.diff(a)
    jerk = np.full(len(s), np.nan)
    jerk[:-1] = da * v[:-1] / ds
    jump = (v[:-1] <= V_REST) & (np.abs(da) > DA_JUMP)
    jerk[:-1][jump] = np.nan
    vsum = v[:-1] + v[1:]
    with np.errstate(divide="ignore"):
        seg = np.where(vsum > 2 * V_REST, 2.0 * ds / np.maximum(vsum, 1e-300), np.inf)
    t = np.concatenate([[0.0], np.cumsum(seg)])
    return Profile(s=s, b=b, v=v, a=a, jerk=jerk, t=t)


@dataclass(frozen=True)
class Metrics:
    """Exact-constraint measurements of one profile.

    All violations are ``>= 0`` (0 means satisfied), in the constraint's units: m/s, m/s^2,
    m/s^3, (m/s)^2 for the dynamics residual.
    """

    travel_time_s: float
    max_v_violation: float
    max_a_violation: float
    max_jerk_violation: float
    max_dynamics_residual: float
    max_jerk: float
    min_jerk: float
    max_abs_a: float
    standstill_accel_jumps: int
    stalled_at_s: float | None
    min_obstacle_gap_m: tuple[float, ...] = field(default_factory=tuple)
    #: Time spent moving: the sum of the finite segment times (equals the travel time unless
    #: the vehicle waits at rest somewhere, where the model cannot say for how long).
    moving_time_s: float = math.nan

    def as_dict(self) -> dict[str, Any]:
        """Plain-Python values (``inf``/``NaN`` become ``None``) for JSON and CSV."""
        out = asdict(self)
        out["min_obstacle_gap_m"] = [_finite_or_none(g) for g in self.min_obstacle_gap_m]
        for k, val in out.items():
            if isinstance(val, float):
                out[k] = _finite_or_none(val)
        return out

    @property
    def min_gap_m(self) -> float | None:
        """Smallest gap over all obstacles (None without obstacles)."""
        gaps = [g for g in self.min_obstacle_gap_m if math.isfinite(g)]
        return min(gaps) if gaps else None


def _finite_or_none(x: float) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


def obstacle_gap(profile: Profile, obstacle: Obstacle) -> float:
    """Smallest signed gap (m) between the ego vehicle and ``obstacle`` while it is on the path.

    Positive: clear. For an obstacle that cuts in ahead of the ego vehicle the gap is
    ``s_obs - s_ego``; for one that cuts in behind it, ``s_ego - s_obs``. ``inf`` if the
    ego vehicle never shares the time window with it.
    """
    t, s = profile.t, profile.s
    finite = np.isfinite(t)
    tf, sf = t[finite], s[finite]
    # After arrival the vehicle has left the path: only times up to arrival count. A stalled
    # vehicle stays where it stopped forever (np.interp clamps to that position).
    horizon = tf[-1] if finite.all() else math.inf
    lo, hi = obstacle.t_in, min(obstacle.t_out, horizon)
    if lo > hi:
        return math.inf
    times = np.concatenate([[lo, hi], tf[(tf > lo) & (tf < hi)]])
    s_ego = np.interp(times, tf, sf)
    s_obs = obstacle.s_in + obstacle.v * (times - obstacle.t_in)
    ahead = s_ego[0] <= obstacle.s_in
    gap = (s_obs - s_ego) if ahead else (s_ego - s_obs)
    return float(gap.min())


def _moving_time(problem: Problem, p: Profile) -> float:
    vsum = p.v[:-1] + p.v[1:]
    moving = vsum > 2 * V_REST  # the same test as the segment times of profile_from
    return float(np.sum(2.0 * problem.ds[moving] / vsum[moving]))


def measure(problem: Problem, b: np.ndarray, a: np.ndarray) -> tuple[Profile, Metrics]:
    """Profile and exact-constraint metrics of ``(b, a)`` on ``problem``.

    Parameters
    ----------
    problem : Problem
    b, a : ndarray, shape (N,)
        Squared velocity and acceleration at the grid points.
    """
    p = profile_from(problem, b, a)
    if not (np.all(np.isfinite(p.b)) and np.all(np.isfinite(p.a))):
        nan = math.nan
        return p, Metrics(nan, nan, nan, nan, nan, nan, nan, nan, 0, None,
                          tuple(nan for _ in problem.obstacles))
    v_viol = float(np.max(np.maximum(p.v - problem.v_limit, 0.0)))
    a_viol = float(np.max(np.maximum(np.maximum(p.a - problem.a_max, problem.a_min - p.a), 0.0)))
    j = p.jerk[:-1]
    defined = np.isfinite(j)
    j_viol = np.maximum(np.maximum(j - problem.j_max[:-1], problem.j_min[:-1] - j), 0.0)
    j_viol = float(np.max(j_viol[defined])) if defined.any() else 0.0
    dyn = float(np.max(np.abs(np.diff(p.b) - 2.0 * p.a[:-1] * problem.ds)))
    jumps = int(np.count_nonzero(~defined))
    stalled = None
    if not np.isfinite(p.t[-1]):
        k = int(np.flatnonzero(~np.isfinite(p.t))[0]) - 1
        stalled = float(p.s[k])
    gaps = tuple(obstacle_gap(p, o) for o in problem.obstacles)
    m = Metrics(
        travel_time_s=float(p.t[-1]),
        max_v_violation=v_viol,
        max_a_violation=a_viol,
        max_jerk_violation=j_viol,
        max_dynamics_residual=dyn,
        max_jerk=float(np.max(j[defined])) if defined.any() else 0.0,
        min_jerk=float(np.min(j[defined])) if defined.any() else 0.0,
        max_abs_a=float(np.max(np.abs(p.a))),
        standstill_accel_jumps=jumps,
        stalled_at_s=stalled,
        min_obstacle_gap_m=gaps,
        moving_time_s=_moving_time(problem, p),
    )
    return p, m
