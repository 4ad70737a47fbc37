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
import time
from dataclasses import dataclass

import casadi as ca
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
    """One accelerating pass along ``ds`` (length N-1) under ``v_ceiling`` (length N).

    The readable specification of the compiled passes below (tests check them against it).
    """
    n = len(v_ceiling)
    v_out = np.empty(n)
    a_out = np.empty(n)
    # the time to cover h from rest at constant jerk, (6 h / jm)^(1/3), by numpy's power on the
    # whole array as the compiled passes' callers compute it: numpy's (SIMD) power can differ
    # from the C library's pow, which Python's ** calls, in the last bit
    rest = np.power(6.0 * np.asarray(ds, dtype=float)[: n - 1] / np.asarray(j_lim, dtype=float)[: n - 1], 1.0 / 3.0)
    v, a = v_start, a_start
    v_out[0], a_out[0] = v, a
    for i in range(n - 1):
        h, jm = ds[i], j_lim[i]
        dt = min(h / max(v, _V_EPS), rest[i])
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


class _CompiledPasses:
    """Forward + backward pass for ``n`` points as one expanded CasADi SX function.

    The step is exactly :func:`_pass`'s arithmetic (same operations in the same order, IEEE
    ``fmin``/``fmax``/``pow``), unrolled by ``mapaccum`` and evaluated through a preallocated
    buffer, so a call costs microseconds instead of a Python loop over N points. Results equal
    :func:`_pass` bit for bit on the built-in scenarios (tests/test_bench.py checks it).
    """

    def __init__(self, n: int):
        m = n - 1
        v, a = ca.SX.sym("v"), ca.SX.sym("a")
        h, jm, al, vc, rest = (ca.SX.sym(k) for k in ("h", "jm", "al", "vc", "rest"))
        # rest = (6 h / jm)^(1/3), the time to cover h from rest, computed outside by numpy's power
        # (as _pass and the C kernel's caller do: the same bits) instead of once per step in the
        # virtual machine
        dt = ca.fmin(h / ca.fmax(v, _V_EPS), rest)
        j = ca.fmin(jm, (al - a) / dt)
        vn = v + a * dt + 0.5 * j * dt * dt
        an = a + j * dt
        over, under = vn > vc, vn < 0.0
        vo = ca.if_else(over, vc, ca.if_else(under, 0.0, vn))
        ao = ca.if_else(over, 0.0, ca.if_else(under, 0.0, an))
        step = ca.Function("jerk_step", [ca.vertcat(v, a), ca.vertcat(h, jm, al, vc, rest)],
                           [ca.vertcat(vo, ao)])
        acc = step.mapaccum("jerk_pass", m)
        # inputs: [v0, a0] and rows ds, j_max[:-1], a_max[1:], v_lim[1:], rest_fw,
        #         ds[::-1], -j_min[::-1][:-1], -a_min[::-1][1:], rest_bw
        x0 = ca.MX.sym("x0", 2)
        data = ca.MX.sym("data", 9, m)
        fw = acc(x0, ca.vertcat(data[0:4, :], data[4, :]))
        v_fw = ca.horzcat(x0[0], fw[0, :])  # 1 x n
        rev = list(range(n - 1, -1, -1))
        v_fw_r = v_fw[0, rev]
        bw = acc(ca.vertcat(v_fw_r[0, 0], 0.0), ca.vertcat(data[5:8, :], v_fw_r[0, 1:], data[8, :]))
        f = ca.Function("jerk_passes", [x0, data], [fw, bw]).expand()
        self.n = n
        self._x0 = np.zeros(2)
        self._data = np.zeros((9, m), order="F")
        self._fw = np.zeros((2, m), order="F")
        self._bw = np.zeros((2, m), order="F")
        self._buf, self._eval = f.buffer()
        self._buf.set_arg(0, memoryview(self._x0))
        self._buf.set_arg(1, memoryview(self._data.reshape(-1, order="F")))
        self._buf.set_res(0, memoryview(self._fw.reshape(-1, order="F")))
        self._buf.set_res(1, memoryview(self._bw.reshape(-1, order="F")))
        self._fn = f  # keep the function alive with its buffer

    def __call__(self, ds, v_limit, v0, a0, a_min, a_max, j_min, j_max):
        d = self._data
        self._x0[0], self._x0[1] = v0, a0
        d[0] = ds
        d[1] = j_max[:-1]
        d[2] = a_max[1:]
        d[3] = v_limit[1:]
        d[4] = np.power(6.0 * d[0] / d[1], 1.0 / 3.0)
        d[5] = ds[::-1]
        d[6] = j_min[:0:-1]
        d[6] *= -1.0
        d[7] = a_min[-2::-1]
        d[7] *= -1.0
        d[8] = np.power(6.0 * d[5] / d[6], 1.0 / 3.0)
        self._eval()
        n = self.n
        v_fw, a_fw = np.empty(n), np.empty(n)
        v_fw[0], a_fw[0] = v0, a0
        v_fw[1:], a_fw[1:] = self._fw[0], self._fw[1]
        v_bw_r, a_bw_r = np.empty(n), np.empty(n)
        v_bw_r[0], a_bw_r[0] = v_fw[-1], 0.0
        v_bw_r[1:], a_bw_r[1:] = self._bw[0], self._bw[1]
        return v_fw, a_fw, v_bw_r[::-1].copy(), -a_bw_r[::-1]


class _NativePasses:
    """The same two passes through the C kernel of :mod:`problems.jerk_kernel` (same bits).

    Inputs and outputs go through one preallocated block whose row addresses are taken once
    (taking a numpy array's address costs about 1 us, the whole kernel a few).
    """

    _ROWS = ("ds", "v_lim", "a_min", "a_max", "j_min", "j_max", "rest_fw", "rest_bw", "v_fw", "a_fw", "v_bw", "a_bw")

    def __init__(self, n: int, kernel):
        self.n = n
        self._kernel = kernel
        self._block = np.zeros((len(self._ROWS), n))
        base, stride = self._block.ctypes.data, self._block.strides[0]
        self._ptr = [base + k * stride for k in range(len(self._ROWS))]
        self._rest_of = b""  # bytes of (ds, j_min, j_max) the cube roots were computed for

    def __call__(self, ds, v_limit, v0, a0, a_min, a_max, j_min, j_max):
        blk, n = self._block, self.n
        blk[0, :-1] = ds
        blk[1] = v_limit
        blk[2] = a_min
        blk[3] = a_max
        blk[4] = j_min
        blk[5] = j_max
        key = blk[[0, 4, 5]].tobytes()
        if key != self._rest_of:  # they depend on the grid and the jerk limits only
            np.power(6.0 * blk[0, :-1] / blk[5, :-1], 1.0 / 3.0, out=blk[6, :-1])
            np.power(6.0 * blk[0, :-1] / -blk[4, 1:], 1.0 / 3.0, out=blk[7, :-1])
            self._rest_of = key
        p = self._ptr
        self._kernel(n, p[0], p[1], v0, a0, p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11])
        return blk[8].copy(), blk[9].copy(), blk[10].copy(), blk[11].copy()


_COMPILED: dict[tuple[int, bool], "_CompiledPasses | _NativePasses"] = {}


def _program(n: int) -> "tuple[_CompiledPasses | _NativePasses, bool]":
    """The passes for ``n`` points, and whether they were built just now."""
    from . import jerk_kernel

    kernel = jerk_kernel.load()  # compiles the C source the first time on this machine
    key = (n, kernel is not None)
    prog = _COMPILED.get(key)
    if prog is not None:
        return prog, False
    prog = _COMPILED[key] = _CompiledPasses(n) if kernel is None else _NativePasses(n, kernel)
    return prog, True


def ensure_compiled(n: int) -> float:
    """Compile the passes for ``n`` points if needed; the seconds it took (0 when cached).

    The C kernel (:mod:`problems.jerk_kernel`) when a C compiler is available, else the CasADi
    function. Lets callers count the one-off compilation as build time, apart from the filter's
    run time.
    """
    t0 = time.perf_counter()
    _, built = _program(n)
    return time.perf_counter() - t0 if built else 0.0


def _passes(ds, v_limit, v0, a0, a_min, a_max, j_min, j_max):
    """Forward and backward passes (compiled once per grid size)."""
    prog, _ = _program(len(v_limit))
    return prog(ds, v_limit, float(v0), float(a0), np.asarray(a_min, dtype=float), np.asarray(a_max, dtype=float),
                np.asarray(j_min, dtype=float), np.asarray(j_max, dtype=float))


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
    # Forward pass, then backward = the same pass on the reversed forward profile
    # (_pass(ds[::-1], v_fw[::-1], v_fw[-1], 0, -a_min[::-1], -j_min[::-1]) reversed back, with the
    # accelerations negated), both compiled (see _CompiledPasses).
    v_fw, a_fw, v_bw, a_bw = _passes(ds, v_limit, v0, a0, a_min, a_max, j_min, j_max)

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
