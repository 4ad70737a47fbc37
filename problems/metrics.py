r"""Measure a velocity profile against the *exact* constraints of a problem.

Whatever formulation produced it, a profile ``(b, a)`` on the grid is judged by the exact
discrete model of the paper (eq. 5):

* velocity :math:`v_i = \sqrt{\max(b_i, 0)}` against the speed limit ``problem.v_limit``;
* acceleration against :math:`[a_{\min,i}, a_{\max,i}]`;
* exact jerk :math:`j_i = (a_{i+1}-a_i)\,v_i/\Delta s_i` against :math:`[j_{\min,i}, j_{\max,i}]`;
* dynamics residual :math:`|b_{i+1} - b_i - 2 a_i \Delta s_i|`;
* arrival times with the exact segment time :math:`2\Delta s_i/(v_i+v_{i+1})` of a constant
  acceleration;
* the smallest gap to each obstacle that enters ahead of the vehicle, minimised exactly
  between grid points (:func:`clearance`): the safety verdict of the plan.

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

from problems.model import accel_excess, dynamics_residual, jerk_excess, speed_excess
from problems.obstacle_filter import GAP_TOL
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
    #: The exact safety verdict per obstacle (:class:`Clearance`), in the problem's order.
    clearances: tuple["Clearance", ...] = field(default_factory=tuple)

    @property
    def safe(self) -> bool:
        """Whether the profile keeps a gap ``>= 0`` to every obstacle that enters ahead of it."""
        return all(c.safe for c in self.clearances)

    @property
    def first_unsafe(self) -> "Clearance | None":
        """The obstacle with the largest overlap, or ``None`` when the profile is safe."""
        bad = [c for c in self.clearances if not c.safe]
        return min(bad, key=lambda c: c.min_gap_m if math.isfinite(c.min_gap_m) else -math.inf) if bad else None

    def as_dict(self) -> dict[str, Any]:
        """Plain-Python values (``inf``/``NaN`` become ``None``) for JSON and CSV."""
        out = asdict(self)
        out.pop("clearances")
        out["safe"] = self.safe
        out["obstacle_gap_time_s"] = [_finite_or_none(c.t_min_gap_s) for c in self.clearances]
        out["obstacle_margin_to_d_beta_m"] = [_finite_or_none(c.margin_to_d_beta_m) for c in self.clearances]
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




@dataclass(frozen=True)
class Clearance:
    r"""The safety verdict of one profile against one obstacle, in the exact model.

    The obstacle counts (``ahead``) when it enters the path ahead of the ego vehicle,
    :math:`s_{in} \ge s_{ego}(t_{in})`, while the vehicle is still on the path (or at rest at
    its last point). Then the gap :math:`g(t) = s_{obs}(t) - s_{ego}(t)` must stay
    :math:`\ge 0` over :math:`[t_{in}, t_{out}]`; it is minimised exactly between grid points,
    where the plan has constant acceleration.

    Attributes
    ----------
    index : int
        The obstacle's position in ``problem.obstacles``.
    ahead : bool
        Whether it entered ahead of the vehicle (only then is it a constraint).
    min_gap_m : float
        Smallest :math:`g(t)` over the window (``inf`` when the windows do not meet or the
        obstacle entered behind).
    t_min_gap_s, s_ego_m : float
        When that smallest gap occurs and where the vehicle is then (NaN if ``inf``).
    margin_to_d_beta_m : float
        ``min_gap_m - d_beta``: negative where the plan comes closer than the filter's
        following distance (closer than intended, not a collision).
    safe : bool
        ``min_gap_m >= -GAP_TOL`` (always true for an obstacle that entered behind).
    """

    index: int
    ahead: bool
    min_gap_m: float
    t_min_gap_s: float
    s_ego_m: float
    margin_to_d_beta_m: float
    safe: bool

    def describe(self, obstacle: Obstacle) -> str:
        """One line: which obstacle, when, where and by how much."""
        kind = "static obstacle" if obstacle.v == 0 else f"obstacle moving at {obstacle.v:g} m/s"
        return (f"runs into obstacle {self.index} ({kind}, on the path from t = {obstacle.t_in:g} s at "
                f"s = {obstacle.s_in:g} m): overlap {-self.min_gap_m:.3g} m at t = {self.t_min_gap_s:.3f} s, "
                f"s = {self.s_ego_m:.3f} m")


def ego_position(profile: Profile, t: np.ndarray) -> np.ndarray:
    """Where the vehicle is at times ``t``: exact within each constant-acceleration segment.

    Segment ``i`` starts at ``t_i`` with speed ``v_i`` and acceleration
    ``(v_{i+1} - v_i) / dt_i`` (the one its exact time ``dt_i = 2 ds_i / (v_i + v_{i+1})``
    implies), so ``s = s_i + v_i tau + acc tau^2 / 2``. Before ``t_0`` it is at ``s_0``; after the
    last finite time it stays at the last point it reached (at rest for good, or at the end of
    the path).
    """
    tg, sg, vg = profile.t, profile.s, profile.v
    t = np.asarray(t, dtype=float)
    finite = np.flatnonzero(np.isfinite(tg))
    last = int(finite[-1])
    i = np.clip(np.searchsorted(tg[: last + 1], t, side="right") - 1, 0, max(last - 1, 0))
    out = np.empty_like(t)
    if last == 0:
        out[:] = sg[0]
        return out
    dt = tg[i + 1] - tg[i]
    acc = (vg[i + 1] - vg[i]) / dt
    tau = np.clip(t - tg[i], 0.0, dt)
    out = sg[i] + vg[i] * tau + 0.5 * acc * tau**2
    # never past the segment's end by round-off
    out = np.minimum(out, sg[i + 1])
    out[t >= tg[last]] = sg[last]
    out[t <= tg[0]] = sg[0]
    return out


def clearance(problem: Problem, profile: Profile, index: int) -> Clearance:
    """The exact :class:`Clearance` of ``profile`` against ``problem.obstacles[index]``."""
    obstacle = problem.obstacles[index]
    nan, inf = math.nan, math.inf
    t, s, v = profile.t, profile.s, profile.v
    if not (np.all(np.isfinite(s)) and np.all(np.isfinite(v))):
        return Clearance(index, True, nan, nan, nan, nan, False)
    finite = np.isfinite(t)
    t_end = float(t[finite][-1])
    # On the path until it arrives; for good if it stopped (a stall, or at rest at the end).
    at_rest_for_good = (not finite.all()) or v[-1] <= V_REST
    horizon = math.inf if at_rest_for_good else t_end
    lo, hi = obstacle.t_in, min(obstacle.t_out, horizon)
    behind = Clearance(index, False, inf, nan, nan, inf, True)
    if lo > hi:
        return behind
    s_at_tin = float(ego_position(profile, np.array([lo]))[0])
    if s_at_tin > obstacle.s_in + GAP_TOL:
        return behind  # it entered behind the vehicle: not the vehicle's to avoid
    # Candidates for the smallest gap: the window's ends, the grid times inside it and, in
    # decelerating segments (a convex gap), the instant the vehicle's speed falls to v_obs.
    inside = np.flatnonzero(finite & (t > lo) & (t < hi))
    cand = [np.array([lo, hi]), t[inside]]
    k = np.flatnonzero(finite[1:] & finite[:-1])
    dt = t[k + 1] - t[k]
    acc = (v[k + 1] - v[k]) / dt
    dec = acc < 0
    tau = (v[k][dec] - obstacle.v) / (-acc[dec])
    ok = (tau > 0) & (tau < dt[dec])
    cand.append(t[k][dec][ok] + tau[ok])
    times = np.concatenate(cand)
    times = times[(times >= lo) & (times <= hi)]
    s_ego = ego_position(profile, times)
    gap = obstacle.s_in + obstacle.v * (times - obstacle.t_in) - s_ego
    j = int(np.argmin(gap))
    g = float(gap[j])
    return Clearance(index, True, g, float(times[j]), float(s_ego[j]), g - problem.d_beta, g >= -GAP_TOL)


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
                          tuple(nan for _ in problem.obstacles),
                          clearances=tuple(Clearance(k, True, nan, nan, nan, nan, False)
                                           for k in range(len(problem.obstacles))))
    # the violations are the model's blocks' own measures (problems.model), against the road's limits
    v_viol = float(np.max(np.maximum(speed_excess(p.v, problem.v_limit), 0.0)))
    a_viol = float(np.max(np.maximum(accel_excess(problem, p.a), 0.0)))
    j = p.jerk[:-1]
    defined = np.isfinite(j)
    j_viol = float(np.max(np.maximum(jerk_excess(problem, p), 0.0)[defined])) if defined.any() else 0.0
    dyn = float(np.max(dynamics_residual(problem, p.b, p.a)))
    jumps = int(np.count_nonzero(~defined))
    stalled = None
    if not np.isfinite(p.t[-1]):
        k = int(np.flatnonzero(~np.isfinite(p.t))[0]) - 1
        stalled = float(p.s[k])
    clear = tuple(clearance(problem, p, k) for k in range(len(problem.obstacles)))
    gaps = tuple(c.min_gap_m for c in clear)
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
        clearances=clear,
    )
    return p, m
