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
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from problems.model import accel_excess, dynamics_residual, jerk_excess, speed_excess
from problems.obstacle_filter import GAP_TOL
from problems.problem import Obstacle, Problem

#: Velocity below which a point counts as "at rest" (m/s).
V_REST = 1e-6
#: Segment time from which a segment whose speeds sum to at most ``2 V_REST`` counts as a rest
#: (its time infinite), s. A segment is at rest by the time it takes, not by its speeds alone:
#: 1e-6 m covered at 1e-6 m/s takes 1.4 s, part of the trip (with the speed test alone it read as
#: a rest, and the plan after it as never driven).
T_REST = 3600.0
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
    t = np.concatenate([[0.0], np.cumsum(segment_times(ds, v))])
    return Profile(s=s, b=b, v=v, a=a, jerk=jerk, t=t)


def segment_times(ds: np.ndarray, v: np.ndarray) -> np.ndarray:
    r"""The exact time of each segment, :math:`2 \Delta s_i / (v_i + v_{i+1})`, shape (N-1,), and
    ``inf`` for a segment at rest: speeds summing to at most ``2 V_REST`` and a time of at least
    :data:`T_REST` (a time, not a speed, decides: a 1e-6 m segment at 1e-6 m/s takes 1.4 s)."""
    vsum = v[:-1] + v[1:]
    with np.errstate(divide="ignore", over="ignore"):
        seg = 2.0 * ds / np.maximum(vsum, 1e-300)
    seg[(vsum <= 2 * V_REST) & ~(seg < T_REST)] = np.inf
    return seg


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
    wait_s, wait_at_m : float
        For a plan that rests and then drives on (:func:`clearance`): the wait at the rest at
        ``wait_at_m`` of the worst case the verdict is of (0: driving on at once); NaN otherwise.
    """

    index: int
    ahead: bool
    min_gap_m: float
    t_min_gap_s: float
    s_ego_m: float
    margin_to_d_beta_m: float
    safe: bool
    wait_s: float = math.nan
    wait_at_m: float = math.nan

    def describe(self, obstacle: Obstacle) -> str:
        """One line: which obstacle, when, where and by how much."""
        kind = "static obstacle" if obstacle.v == 0 else f"obstacle moving at {obstacle.v:g} m/s"
        text = (f"runs into obstacle {self.index} ({kind}, on the path from t = {obstacle.t_in:g} s at "
                f"s = {obstacle.s_in:g} m): overlap {-self.min_gap_m:.3g} m at t = {self.t_min_gap_s:.3f} s, "
                f"s = {self.s_ego_m:.3f} m")
        if self.wait_s > 0:  # (NaN: no wait to choose)
            text += (f", after a wait of {self.wait_s:.3g} s at the rest at s = {self.wait_at_m:g} m (the plan drives "
                     f"on after it; the model leaves the wait open, so every wait must be clear)")
        return text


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
    with np.errstate(divide="ignore", invalid="ignore"):  # a rest passed without waiting: dt 0, never picked
        acc = (vg[i + 1] - vg[i]) / dt
    tau = np.clip(t - tg[i], 0.0, dt)
    out = sg[i] + vg[i] * tau + 0.5 * acc * tau**2
    # never past the segment's end by round-off
    out = np.minimum(out, sg[i + 1])
    out[t >= tg[last]] = sg[last]
    out[t <= tg[0]] = sg[0]
    return out


def clearance(problem: Problem, profile: Profile, index: int) -> Clearance:
    r"""The exact :class:`Clearance` of ``profile`` against ``problem.obstacles[index]``.

    A plan that comes to rest (a segment of infinite time, :func:`segment_times`) and then
    drives on leaves the wait open: the model says nothing of how long the vehicle stands
    there (a stop line, a red light). Its verdict must hold for *every* wait. Waiting longer
    puts the vehicle at or behind where it would otherwise be at every instant, while the
    obstacle's position :math:`s_{in} + v (t - t_{in})` does not depend on the wait, so a longer
    wait can only widen the gap to an obstacle that counts; it changes the verdict only by
    making an obstacle count that entered behind the vehicle without it. So the worst waits are
    the shortest that make the obstacle enter ahead: none at all, or, at one rest, just long
    enough that the vehicle is exactly at :math:`s_{in}` at :math:`t_{in}`. Both are checked (every
    rest before :math:`s_{in}` in turn) and the smallest gap is the verdict; ``wait_s`` says which.
    A plan that rests for good (never moves again) or never rests has no choice to make.
    """
    obstacle = problem.obstacles[index]
    s, v = profile.s, profile.v
    if not (np.all(np.isfinite(s)) and np.all(np.isfinite(v))):
        nan = math.nan
        return Clearance(index, True, nan, nan, nan, nan, False)
    seg = _waits_and_stop(segment_times(problem.ds, v))
    rest = np.flatnonzero(np.isinf(seg[:-1]) & np.isfinite(seg[1:])) if seg.size > 1 else np.array([], int)
    if rest.size == 0:  # no rest it drives on after, or a rest for good
        return _clearance_along(problem, obstacle, index, profile)
    worst = None
    for wait, at in _worst_waits(profile, seg, rest, obstacle):
        timed = replace(profile, t=waited_times(seg, wait, at))
        c = _clearance_along(problem, obstacle, index, timed, wait=wait, wait_at=float(s[at]))
        if worst is None or (c.ahead and (not worst.ahead or c.min_gap_m < worst.min_gap_m)):
            worst = c
    return worst


def _waits_and_stop(seg: np.ndarray) -> np.ndarray:
    """``seg`` (:func:`segment_times`) with every segment from the first run of two or more rest
    segments on at rest (``inf``): a single rest segment (both its ends at rest, as a stop line's
    point and the next) is a wait the plan drives on after, but the vehicle cannot cross a
    stretch of several points at rest, so it stays at the stretch's start for good."""
    rest = np.isinf(seg)
    run = np.flatnonzero(rest[:-1] & rest[1:])
    if run.size:
        seg = seg.copy()
        seg[run[0]:] = np.inf
    return seg


def waited_times(seg: np.ndarray, wait: float, at: int) -> np.ndarray:
    """Arrival times, shape (N,), of segment times ``seg`` (:func:`_waits_and_stop` of
    :func:`segment_times`) in which the single rest segment ``at`` takes ``wait`` seconds, every
    other single one none, and a rest for good stays one (``inf`` from there): one timing of a
    plan that rests and then drives on."""
    single = np.isinf(seg) & np.concatenate([np.isfinite(seg[1:]), [False]])
    tw = np.concatenate([[0.0], np.cumsum(np.where(single, 0.0, seg))])
    if wait > 0.0:
        tw[at + 1:] += wait
    return tw


def verdict_times(problem: Problem, profile: Profile, clearance: "Clearance") -> np.ndarray:
    """The arrival times of the timing a :class:`Clearance` judged: the plan's own
    (``profile.t``), or for a plan that rests and then drives on the waited one of its worst
    case (:func:`clearance`), which the safe obstacle model's next pass lowers the limit along."""
    if not math.isfinite(clearance.wait_s):
        return profile.t
    seg = _waits_and_stop(segment_times(problem.ds, profile.v))
    at = int(np.flatnonzero(np.isinf(seg) & (profile.s[:-1] == clearance.wait_at_m))[0])
    wait = clearance.wait_s
    if wait > 0:  # the filter places the reference between points linearly: one segment later, so
        # that it too sees the vehicle at or behind s_in when the obstacle enters
        k = int(np.clip(np.searchsorted(profile.s, problem.obstacles[clearance.index].s_in) - 1, 0, len(seg) - 1))
        wait += float(seg[k]) if math.isfinite(seg[k]) else 0.0
    return waited_times(seg, wait, at)


def _worst_waits(profile: Profile, seg: np.ndarray, rest: np.ndarray, obstacle: Obstacle
                 ) -> list[tuple[float, int]]:
    """``(wait, rest segment)`` pairs of :func:`clearance`'s worst cases: no wait (at the first
    rest), and per rest segment starting at or before ``s_in`` the wait that brings the vehicle
    to ``s_in`` exactly at ``t_in`` (where it would pass earlier without it)."""
    s = profile.s
    t0 = waited_times(seg, 0.0, int(rest[0]))  # arrival times without any wait
    out = [(0.0, int(rest[0]))]
    reach = s[np.isfinite(t0)][-1]  # the furthest it gets (the end, or where it rests for good)
    if not s[0] <= obstacle.s_in <= reach:
        return out  # it never passes s_in: no wait makes the obstacle count that does not already
    # when the vehicle passes s_in without waiting: within the segment that contains it
    t_pass = _time_at(replace(profile, t=t0), obstacle.s_in)
    for i in rest:
        if s[i] > obstacle.s_in + GAP_TOL or t_pass >= obstacle.t_in:
            continue
        out.append((float(obstacle.t_in - t_pass), int(i)))
    return out


def _time_at(profile: Profile, x: float) -> float:
    """The first time the (finite-time) ``profile`` reaches position ``x`` (exact within the
    constant-acceleration segment that contains it)."""
    s, v, t = profile.s, profile.v, profile.t
    i = int(np.clip(np.searchsorted(s, x, side="left") - 1, 0, len(s) - 2))
    if x <= s[0]:
        return float(t[0])
    d, dt = x - s[i], t[i + 1] - t[i]
    if dt <= 0.0:
        return float(t[i + 1])
    acc = (v[i + 1] - v[i]) / dt
    if abs(acc) < 1e-12:
        tau = d / max(v[i], 1e-300)
    else:  # s_i + v_i tau + acc tau^2 / 2 = x, the root within the segment
        disc = max(v[i] ** 2 + 2.0 * acc * d, 0.0)
        tau = 2.0 * d / (v[i] + math.sqrt(disc))
    return float(t[i] + min(max(tau, 0.0), dt))


def _clearance_along(problem: Problem, obstacle: Obstacle, index: int, profile: Profile,
                     wait: float = math.nan, wait_at: float = math.nan) -> Clearance:
    """The :class:`Clearance` along the profile's arrival times (``inf`` after a rest for good)."""
    nan, inf = math.nan, math.inf
    t, v = profile.t, profile.v
    finite = np.isfinite(t)
    t_end = float(t[finite][-1])
    # On the path until it arrives; for good if it stopped (a stall, or at rest at the end).
    at_rest_for_good = (not finite.all()) or v[-1] <= V_REST
    horizon = math.inf if at_rest_for_good else t_end
    lo, hi = obstacle.t_in, min(obstacle.t_out, horizon)
    behind = Clearance(index, False, inf, nan, nan, inf, True, wait, wait_at)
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
    k, dt = k[dt > 0], dt[dt > 0]  # (a rest passed without waiting takes no time)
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
    return Clearance(index, True, g, float(times[j]), float(s_ego[j]), g - problem.d_beta, g >= -GAP_TOL,
                     wait, wait_at)


def _moving_time(problem: Problem, p: Profile) -> float:
    seg = segment_times(problem.ds, p.v)
    return float(np.sum(seg[np.isfinite(seg)]))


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
