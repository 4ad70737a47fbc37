r"""Forward/backward jerk filter (the paper's Section III.B, Algorithm 2, typos corrected).

The filter estimates the fastest velocity profile that the acceleration and jerk limits allow
under a speed limit; the filtered LP uses it both as its ceiling and as the reference velocity
that linearises the jerk constraint.

**Forward pass** (from the initial state :math:`(v_0, a_0)`, with :math:`a_{\max}, j_{\max}`),
for each segment:

.. math::

    dt = \min\!\Big(\frac{\Delta s}{\max(v, 10^{-6})}, \sqrt[3]{6 \Delta s / j_{\max}}\Big),\quad
    j = \min\!\Big(j_{\max}, \frac{a_{\max} - a}{dt}\Big),\quad
    v \mathrel{+}= a\,dt + \tfrac12 j\,dt^2,\quad a \mathrel{+}= j\,dt,

the second term of ``dt`` being the time to cover :math:`\Delta s` from rest at constant jerk
(bounded at :math:`v = 0`, where :math:`\Delta s / v` is not). When ``v`` exceeds the limit it is
clipped to it and the acceleration reset to 0 (the paper's ``max`` is a typo for this clip).

**Backward pass**: the same pass run from the end of the path towards the start, on the
forward result, with :math:`|a_{\min}|, |j_{\min}|`, starting from the last point's limit with
zero acceleration; accelerations are negated when reversed back.

**Merge**: ``min(forward, backward)`` point by point. If the backward profile starts below
``v0`` the vehicle cannot slow down in time under the limits; the filter then rolls out the
hardest jerk-limited braking from :math:`(v_0, a_0)` (as Autoware does) until it meets the
backward profile, and reports ``feasible = False`` with the place where the braking profile
exceeds the speed limit, so no downstream formulation mistakes it for a valid ceiling.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .problem import Problem

_V_EPS = 1e-6


@dataclass(frozen=True)
class JerkFilterResult:
    """Output of :func:`jerk_filter`; all arrays have shape (N,).

    Attributes
    ----------
    v : ndarray
        Merged filtered velocity :math:`v_f` (the LP's ceiling and jerk reference).
    v_forward, a_forward : ndarray
        Forward pass.
    v_backward, a_backward : ndarray
        Backward pass (accelerations already negated back to the forward direction).
    feasible : bool
        ``False`` if the initial state cannot meet the speed limit under the limits.
    diagnosis : str
        Empty when feasible; otherwise which limit is violated and where.
    """

    v: np.ndarray
    v_forward: np.ndarray
    a_forward: np.ndarray
    v_backward: np.ndarray
    a_backward: np.ndarray
    feasible: bool
    diagnosis: str = ""


def _pass(ds: np.ndarray, v_ceiling: np.ndarray, v_start: float, a_start: float,
          a_lim: np.ndarray, j_lim: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One accelerating pass along ``ds`` (length N-1) under ``v_ceiling`` (length N)."""
    n = len(v_ceiling)
    v_out = np.empty(n)
    a_out = np.empty(n)
    v, a = v_start, a_start
    v_out[0], a_out[0] = v, a
    for i in range(n - 1):
        h, jm = ds[i], j_lim[i]
        dt = min(h / max(v, _V_EPS), (6.0 * h / jm) ** (1.0 / 3.0))
        j = min(jm, (a_lim[i + 1] - a) / dt)
        v = v + a * dt + 0.5 * j * dt * dt
        a = a + j * dt
        if v > v_ceiling[i + 1]:
            v, a = v_ceiling[i + 1], 0.0
        elif v < 0.0:
            v, a = 0.0, 0.0
        v_out[i + 1], a_out[i + 1] = v, a
    return v_out, a_out


def _braking_rollout(ds: np.ndarray, v0: float, a0: float, a_min: np.ndarray,
                     j_min: np.ndarray) -> np.ndarray:
    """Hardest jerk-limited braking from (v0, a0): velocity at every grid point (0 once stopped)."""
    n = len(ds) + 1
    out = np.zeros(n)
    v, a = v0, a0
    out[0] = v
    for i in range(n - 1):
        if v <= 0.0:
            break
        h = ds[i]
        dt = h / max(v, _V_EPS)
        j = max(j_min[i], (a_min[i + 1] - a) / dt)
        v_new = v + a * dt + 0.5 * j * dt * dt
        a = a + j * dt
        v = max(v_new, 0.0)
        out[i + 1] = v
    return out


def jerk_filter(s: np.ndarray, v_limit: np.ndarray, v0: float, a0: float, a_min: np.ndarray,
                a_max: np.ndarray, j_min: np.ndarray, j_max: np.ndarray) -> JerkFilterResult:
    """Forward/backward jerk filter of the speed limit ``v_limit`` on the grid ``s``.

    Parameters
    ----------
    s : ndarray, shape (N,)
        Arc-length grid.
    v_limit : ndarray, shape (N,)
        Speed limit to filter (typically the obstacle-filtered limit).
    v0, a0 : float
        Initial state.
    a_min, a_max, j_min, j_max : ndarray, shape (N,)
        Limits per point (``a_min``, ``j_min`` negative).

    Returns
    -------
    JerkFilterResult
    """
    s = np.asarray(s, dtype=float)
    v_limit = np.asarray(v_limit, dtype=float)
    ds = np.diff(s)
    v_fw, a_fw = _pass(ds, v_limit, v0, a0, a_max, j_max)
    # Backward: the same pass on the reversed forward profile.
    v_bw_r, a_bw_r = _pass(ds[::-1], v_fw[::-1], float(v_fw[-1]), 0.0, -a_min[::-1], -j_min[::-1])
    v_bw, a_bw = v_bw_r[::-1].copy(), -a_bw_r[::-1]

    if v_bw[0] >= v0 - 1e-12:
        v = np.minimum(v_fw, v_bw)
        v[0] = v0
        feasible, diagnosis = True, ""
    else:
        brake = _braking_rollout(ds, v0, a0, a_min, j_min)
        meet = np.flatnonzero(brake <= v_bw)
        k = int(meet[0]) if meet.size else len(s) - 1
        v = v_bw.copy()
        v[:k] = brake[:k]
        over = np.flatnonzero(brake[: k + 1] > v_limit[: k + 1] + 1e-9)
        i = int(over[0]) if over.size else k
        diagnosis = (
            f"cannot slow down in time: from v0 = {v0:g} m/s, a0 = {a0:g} m/s^2 the hardest braking "
            f"(a_min = {a_min[0]:g}, j_min = {j_min[0]:g}) is still at {brake[i]:.3g} m/s at "
            f"s = {s[i]:g} m where the limit is {v_limit[i]:g} m/s"
        )
        feasible = False
    for arr in (v, v_fw, a_fw, v_bw, a_bw):
        arr.setflags(write=False)
    return JerkFilterResult(v, v_fw, a_fw, v_bw, a_bw, feasible, diagnosis)


def jerk_filter_problem(problem: Problem, v_limit: np.ndarray | None = None) -> JerkFilterResult:
    """:func:`jerk_filter` with the limits and initial state of ``problem``."""
    return jerk_filter(problem.s, problem.v_limit if v_limit is None else v_limit, problem.v0, problem.a0,
                       problem.a_min, problem.a_max, problem.j_min, problem.j_max)


def jerk_limited_ramp(v0: float, a0: float, j: float, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closed-form constant-jerk motion: ``(s, v, a)`` at times ``t`` (for tests and oracles)."""
    t = np.asarray(t, dtype=float)
    return v0 * t + 0.5 * a0 * t**2 + j * t**3 / 6.0, v0 + a0 * t + 0.5 * j * t**2, a0 + j * t


def ramp_time_at(s_target: float, v0: float, a0: float, j: float) -> float:
    """Time at which constant-jerk motion from ``(v0, a0)`` reaches ``s_target`` (>= 0)."""
    lo, hi = 0.0, 1.0
    while v0 * hi + 0.5 * a0 * hi**2 + j * hi**3 / 6.0 < s_target:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if v0 * mid + 0.5 * a0 * mid**2 + j * mid**3 / 6.0 < s_target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi) if math.isfinite(hi) else math.inf
