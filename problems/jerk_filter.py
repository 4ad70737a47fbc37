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

**Backward pass**: the same pass run from the end of the path towards the start, under the
same limit (as the authors' code that produced their committed result does), with
:math:`|a_{\min}|, |j_{\min}|`, starting from the last point's limit with zero acceleration;
accelerations are negated when reversed back. It is the fastest profile from which the limits
ahead can still be met (in the pass's own discretisation). Running it on the *forward* profile
instead, as an earlier version did, clipped it into the dip that the forward pass makes when
:math:`a_0 < 0` (with its acceleration reset to 0 there), so that it started below
:math:`v_0` and a feasible problem was called infeasible.

**Braking envelope** :math:`E` (:func:`braking_envelope`, shared with
:func:`formulations.base.braking_check`): from :math:`(v_0, a_0)` in the LP's own model,
:math:`b_1 = v_0^2 + 2 a_0 \Delta s_0`, then
:math:`b_{i+1} = \max(0, b_i + 2 a_i \Delta s_i)`,
:math:`a_{i+1} = \max(a_{\min,i+1}, a_i + j_{\min,i} \Delta s_i / \sqrt{b_i})`: a lower bound of
every trajectory of the exact discrete model, hence of the NLP's and the LP's.

**Merge**: :math:`v_f = \min(\text{forward}, \text{backward})`, :math:`v_{f,0} = v_0`, then
met with the initial state. The LP, whose jerk rows take :math:`v_f` as the reference speed,
can change its acceleration by at most :math:`j \Delta s / v_{f,i}` per step; its hardest
braking under that reference is rolled out from :math:`(v_0, a_0)` like :math:`E` (with the
speed :math:`\max(v_{f,i}, \sqrt{b_i})`). Where it first ends above :math:`v_f` beyond the
solvers' tolerance on ``b``, at point :math:`k` (e.g. :math:`v_0` above the backward profile
while already braking, or a large :math:`a_0` carried into a lower limit), :math:`v_f` becomes
:math:`E` on the points after the previous such place up to :math:`k`: with :math:`E` as its
ceiling *and* reference the LP's hardest braking is :math:`E` itself. The rollout resumes from
:math:`k` until it stays below :math:`v_f`. Finally :math:`v_f \le v_{\lim}` after the first
point.

What the filter guarantees (``tests/test_filters.py``, ``tests/test_properties.py``):

* :math:`v_{f,i} \le v_{\lim,i}` for :math:`i \ge 1`, :math:`v_{f,0} = v_0`, always;
* ``feasible = False`` exactly when :math:`E` breaks the limit (or :math:`a_0` reverses the
  vehicle on the first segment): :func:`formulations.base.braking_check`'s proof, with the same
  words, that no trajectory of the exact model exists under ``v_limit`` (the NLP is then
  infeasible too);
* otherwise the LP's hardest braking with :math:`v_f` as ceiling and jerk reference stays below
  :math:`v_f` (so :math:`v_f \ge E`): the ceiling never cuts off the motion that the initial
  state forces on the LP, and where :math:`v_f` had to become :math:`E` the LP has a feasible
  point there (the hardest braking itself).

It does not guarantee that the LP is feasible whenever the exact problem is. The LP's jerk rows
use :math:`v_f \ge \sqrt b` as their reference, which limits how fast it can change its
acceleration wherever it runs below :math:`v_f`, and the passes' own discretisation
(``dt = ds / v``, the time bound from rest) puts :math:`v_f` above any speed the discrete model
can have just before a stop, where the LP must ease off its braking to reach
:math:`a = 0`. ``evaluation/filter_audit.py`` counts how often the LP's solver then says
``infeasible`` where the exact NLP solves (README, "jerk_filter"). Since :math:`\sqrt{b_i} \le v_{f,i}` is one of the LP's own rows, its exact jerk stays within
the limits whatever :math:`v_f` is.

The passes, the merge's rollout and the braking envelope have two implementations that give the
same bits: the references :func:`_pass`, :func:`_first_overrun_reference` and
:func:`_braking_envelope_reference`, plain loops over Python floats, and the same loops in C
(:mod:`problems.jerk_kernel`: ``jerk_passes``, ``jerk_overrun``, ``jerk_braking_envelope``),
which run wherever they could be built (the references run without a C compiler, or with
``JERKPLAN_JERK_KERNEL=python``). What depends only on the grid and the limits (``ds``, the cube
roots, the tolerance on ``b``) is computed once per problem (:class:`_Grid`); each call has its
own kernel buffer, so calls share no state (threads included).
"""

from __future__ import annotations

import ctypes
import math
import threading
import time
import weakref
from dataclasses import dataclass

import numpy as np

from . import jerk_kernel
from .deprecated import renamed
from .errors import ProblemError
from .problem import Problem

_V_EPS = 1e-6


@dataclass(frozen=True)
class JerkFilterResult:
    """Output of :func:`jerk_filter`; all arrays have shape (N,).

    Attributes
    ----------
    v_f : ndarray
        Merged filtered velocity :math:`v_f`, m/s (the LP's ceiling and jerk reference): ``v0`` at
        the first point, never above ``v_limit`` after it. ``v`` is its old name, which still
        reads with a :class:`DeprecationWarning`.
    v_forward, a_forward : ndarray
        Forward pass.
    v_backward, a_backward : ndarray
        Backward pass (accelerations already negated back to the forward direction).
    feasible : bool
        ``False`` exactly when the hardest braking of the exact model from ``(v0, a0)`` breaks
        ``v_limit`` (:func:`braking_envelope`): then no trajectory stays below it.
    diagnosis : str
        Empty when feasible; otherwise which limit is violated and where.
    """

    v_f: np.ndarray
    v_forward: np.ndarray
    a_forward: np.ndarray
    v_backward: np.ndarray
    a_backward: np.ndarray
    feasible: bool
    diagnosis: str = ""

    # old names (issue 13), read-only and warning
    v = renamed("JerkFilterResult", "v", "v_f")


def _pass(ds: np.ndarray, v_ceiling: np.ndarray, v_start: float, a_start: float,
          a_lim: np.ndarray, j_lim: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r"""One accelerating pass along ``ds`` (length N-1) under ``v_ceiling`` (length N).

    The reference implementation of both passes (the module docstring's step, one segment per
    iteration); ``jerk_kernel.c`` is the same loop in C, operation for operation, and the tests
    compare the two bit for bit. The backward pass is this pass on the reversed arrays
    (:func:`_reference_passes`).

    Returns
    -------
    v, a : ndarray, shape (N,)
        The speed and acceleration at every point, ``(v_start, a_start)`` at the first.
    """
    n = len(v_ceiling)
    # the time to cover h from rest at constant jerk, (6 h / jm)^(1/3), by numpy's power on the
    # whole array as the kernel's caller computes it: numpy's (SIMD) power can differ from the C
    # library's pow, which Python's ** calls, in the last bit
    rest = np.power(6.0 * np.asarray(ds, dtype=float)[: n - 1] / np.asarray(j_lim, dtype=float)[: n - 1],
                    1.0 / 3.0).tolist()
    # Python floats: indexing numpy arrays element by element costs ~5x more per step
    hs, jms = np.asarray(ds, dtype=float).tolist(), np.asarray(j_lim, dtype=float).tolist()
    a_lims, v_ceils = np.asarray(a_lim, dtype=float).tolist(), np.asarray(v_ceiling, dtype=float).tolist()
    v, a = float(v_start), float(a_start)
    v_out, a_out = [v], [a]
    for i in range(n - 1):
        dt = min(hs[i] / max(v, _V_EPS), rest[i])
        x = a_lims[i + 1] - a
        # x / dt; dt = 0 only where ds / v is below the smallest double, and there Python raises
        # where IEEE (and C) give x / +0: +inf, -inf or NaN
        j = min(jms[i], x / dt if dt != 0.0 else math.inf if x > 0.0 else -math.inf if x < 0.0 else math.nan)
        v = v + a * dt + 0.5 * j * dt * dt
        a = a + j * dt
        if v > v_ceils[i + 1]:
            v, a = v_ceils[i + 1], 0.0
        elif v < 0.0:
            v, a = 0.0, 0.0
        v_out.append(v)
        a_out.append(a)
    return np.array(v_out), np.array(a_out)


def _reference_passes(ds, v_limit, v0, a0, a_min, a_max, j_min, j_max):
    """Forward and backward passes by :func:`_pass` (what runs without a C compiler).

    The backward pass is the forward pass on the reversed limit, from its last point at zero
    acceleration, with ``-a_min`` and ``-j_min``, reversed back with its accelerations negated.
    Returns ``(v_fw, a_fw, v_bw, a_bw)``.
    """
    v_fw, a_fw = _pass(ds, v_limit, v0, a0, a_max, j_max)
    v_r, a_r = _pass(ds[::-1], v_limit[::-1], float(v_limit[-1]), 0.0, -a_min[::-1], -j_min[::-1])
    return v_fw, a_fw, v_r[::-1].copy(), -a_r[::-1]


#: Absolute tolerance on ``b`` (m^2/s^2) of the solvers' rows (see :func:`b_tolerance`).
B_TOL = 1e-9


def b_tolerance(ds: np.ndarray) -> float:
    """The solvers' feasibility tolerance expressed on ``b`` (m^2/s^2) for the segments ``ds``.

    A solver meets each row to about :data:`B_TOL`; the acceleration rows reach ``b`` through
    ``b_{i+1} - b_i = 2 a_i ds_i``, magnified by ``2 ds``. Every tolerance-level judgement on
    ``b`` (this filter, the pre-check, soft-LP slacks, the NLP's v ceiling) uses this one number,
    so that they agree with the solvers and with each other.
    """
    return B_TOL * (1.0 + 2.0 * float(np.asarray(ds).max()))


def braking_envelope(ds: np.ndarray, v0: float, a0: float, a_min: np.ndarray, j_min: np.ndarray, *,
                     jerk: bool = True) -> tuple[np.ndarray, np.ndarray]:
    r"""Lower envelope ``(b, a)`` of every trajectory of the discrete model from ``(v0, a0)``.

    :math:`b_1 = v_0^2 + 2 a_0 \Delta s_0` (clipped at 0), then
    :math:`b_{i+1} = \max(0, b_i + 2 a_i \Delta s_i)` and
    :math:`a_{i+1} = \max(a_{\min,i+1}, a_i + j_{\min,i}\Delta s_i / \sqrt{b_i})` (the jerk term
    only with ``jerk=True`` and where :math:`b_i > 0`: the exact jerk row vanishes at rest).
    Every feasible trajectory has :math:`b_i \ge \underline b_i` and :math:`a_i \ge \underline a_i`
    (by induction: a lower speed allows a larger change of acceleration), whatever its ceiling.

    Rolled out by the C kernel's ``jerk_braking_envelope`` where it loads (float64 arrays, float
    ``v0`` and ``a0``: what a :class:`~problems.problem.Problem` holds), else by the reference
    :func:`_braking_envelope_reference`; the two give the same bits (``tests/test_jerk_kernel_envelope.py``).
    """
    n = len(ds) + 1
    fns = _program(n)[0] if _float64s(ds, a_min, j_min) and isinstance(v0, float) and isinstance(a0, float) \
        else None
    if fns is None or len(a_min) < n or len(j_min) < n - 1:  # (short limits: the reference's IndexError)
        return _braking_envelope_reference(ds, v0, a0, a_min, j_min, jerk=jerk)
    return _envelope_in_c(fns, n, ds.ctypes.data, v0, a0, a_min.ctypes.data, j_min.ctypes.data, jerk)


def braking_envelope_problem(problem: Problem, *, jerk: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """:func:`braking_envelope` of ``problem`` (its ``ds``, ``v0``, ``a0``, ``a_min``, ``j_min``;
    the same bits), read by the C kernel from the problem's constants (:class:`_Grid`, kept per
    problem): what :func:`formulations.base.braking_check` calls before every solve."""
    grid = _grid_of(problem)
    fns = _program(grid.n)[0] if isinstance(problem.v0, float) and isinstance(problem.a0, float) else None
    if fns is None:
        return _braking_envelope_reference(grid.ds, problem.v0, problem.a0, grid.a_min, grid.j_min, jerk=jerk)
    const, row = grid.native()[1], 8 * grid.n
    return _envelope_in_c(fns, grid.n, const, problem.v0, problem.a0, const + row, const + 3 * row, jerk)


def _envelope_in_c(fns: dict, n: int, ds: int, v0: float, a0: float, a_min: int, j_min: int, jerk: bool):
    """``jerk_braking_envelope`` on the arrays at the addresses ``ds``, ``a_min``, ``j_min``:
    ``(b, a)``, two views of one new buffer. ``b_0 = v0**2`` is computed here, by Python, as the
    reference does (a ``float``'s ``**`` is the C library's ``pow``, and it raises on overflow)."""
    out, p = new_buffer(2 * n)
    fns["jerk_braking_envelope"](n, ds, v0**2, a0, a_min, j_min, 1 if jerk else 0, p, p + 8 * n)
    return out[:n], out[n:]


def _float64s(*arrays) -> bool:
    """Whether every argument is a contiguous 1-D float64 array (what the C kernel reads as is)."""
    return all(type(x) is np.ndarray and x.dtype == np.float64 and x.ndim == 1 and x.flags.c_contiguous
               for x in arrays)


def _braking_envelope_reference(ds: np.ndarray, v0: float, a0: float, a_min: np.ndarray, j_min: np.ndarray, *,
                                jerk: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """:func:`braking_envelope` as a plain loop: the specification of the C kernel's
    ``jerk_braking_envelope`` (the same operations in the same order), and what runs without it."""
    n = len(ds) + 1
    b_out, a_out = np.empty(n), np.empty(n)
    b, a = v0**2, a0
    b_out[0], a_out[0] = b, a
    for i in range(n - 1):
        b_next = max(b + 2.0 * a * ds[i], 0.0)
        v = math.sqrt(max(b, 0.0))
        a_next = a_min[i + 1]
        if jerk and v > 0.0:
            a_next = max(a_next, a + j_min[i] * ds[i] / v)
        b, a = b_next, a_next
        b_out[i + 1], a_out[i + 1] = b, a
    return b_out, a_out


def _first_overrun_reference(grid: "_Grid", v: np.ndarray, start: int, b: float, a: float) -> int:
    r"""Where the LP's hardest braking under the ceiling and jerk reference ``v`` first ends above
    ``v`` (beyond the tolerance), or -1.

    The rollout of :func:`braking_envelope` from the state ``(b, a)`` at point ``start``, except
    that the jerk term's speed is :math:`\max(v_i, \sqrt{b_i})`: the LP's jerk rows use ``v``
    (the reference is never below the speed, so this envelope lies above the exact one, and
    above the LP's own wherever it is below ``v``). It stops once :math:`a_i \le 0` and
    :math:`b_i \le \min_{j \ge i} v_j^2`: from there on it cannot rise again.

    The specification of the C loop ``jerk_overrun`` (``jerk_kernel.c``, the same operations in
    the same order), and what runs without it.
    """
    n, i, chunk = len(v), start, 8
    tol_b, head = grid.tol_b, len(grid.ds_head)
    while i < n - 1:  # in chunks of Python floats (it usually stops within a few points)
        hi = min(i + chunk, n - 1)
        if hi < head:  # the grid's first points as Python floats, kept (most rollouts end there)
            hs, jms, ams = grid.ds_head[i:hi], grid.j_min_head[i:hi], grid.a_min_head[i + 1 : hi + 1]
        else:
            hs, jms, ams = grid.ds[i:hi].tolist(), grid.j_min[i:hi].tolist(), grid.a_min[i + 1 : hi + 1].tolist()
        vs = v[i : hi + 1].tolist()
        # the suffix minima of v over this chunk, min_{j >= k} v_j (NaN as np.minimum has it)
        low = float(v[hi:].min())
        sts = [0.0] * (hi - i)
        for k in range(hi - i - 1, -1, -1):
            x = vs[k + 1]
            low = x if (x < low or x != x) else low
            sts[k] = low
        for k in range(hi - i):
            h = hs[k]
            b_next = max(b + 2.0 * a * h, 0.0)
            ref = max(vs[k], math.sqrt(max(b, 0.0)))
            a_next = ams[k]
            if ref > 0.0:
                a_next = max(a_next, a + jms[k] * h / ref)
            b, a = b_next, a_next
            if b > vs[k + 1] ** 2 * (1 + 1e-9) + tol_b:
                return i + k + 1
            if a <= 0.0 and b <= sts[k] ** 2:
                return -1
        i, chunk = hi, min(2 * chunk, 1024)
    return -1


def braking_violation(s: np.ndarray, b: np.ndarray, ceiling: np.ndarray, v0: float, a0: float,
                      a_min: np.ndarray, j_min: np.ndarray, *, jerk: bool = True, road: np.ndarray | None = None
                      ) -> str:
    """Where the braking envelope ``b`` (of :func:`braking_envelope`, possibly cut short) breaks
    ``ceiling`` beyond the solvers' tolerance: a one-line diagnosis, or ``""`` if nowhere.

    Either ``a0`` reverses the vehicle on the first segment (``v0^2 + 2 a0 ds_0 < 0``; ``a0`` is
    held over it), or the hardest braking is still above the ceiling somewhere. ``road``: the
    road's own limit; where the ceiling is below it there, the diagnosis says that the limit
    broken is the obstacle filter's (a proof about that ceiling, not about the obstacle).
    """
    ds = np.diff(s)
    tol_b = b_tolerance(ds)
    b0 = v0**2
    if b0 + 2.0 * a0 * ds[0] < -tol_b * max(1.0, b0):  # the solvers accept b_1 = -1e-12
        return (f"a0 = {a0:g} m/s^2 stops v0 = {v0:g} m/s before s = {s[1]:g} m: the model "
                f"needs v0^2 + 2 a0 ds >= 0 on the first segment (a0 is held over it)")
    m = len(b)
    c = np.asarray(ceiling, dtype=float)[1:m]
    over = np.flatnonzero(b[1:] > c**2 * (1 + 1e-9) + tol_b)
    if not over.size:
        return ""
    i = int(over[0]) + 1
    lo_a, lo_j = float(np.min(a_min[: i + 1])), float(np.min(j_min[:i]))
    limits = f"a_min = {lo_a:g} m/s^2" + (f", j_min = {lo_j:g} m/s^3" if jerk else "")
    where = f"the limit is {c[i - 1]:g} m/s"
    if road is not None and c[i - 1] < float(road[i]):
        where = (f"the obstacle filter's limit is {c[i - 1]:g} m/s (the road's is {float(road[i]):g} m/s: this "
                 f"proves that no plan stays under the filtered ceiling, not that none avoids the obstacle; "
                 f"nlp_time poses the obstacle itself)")
    return (f"cannot slow down in time: from v0 = {v0:g} m/s, a0 = {a0:g} m/s^2 the hardest braking the "
            f"limits allow ({limits}) is still at {math.sqrt(b[i]):.4g} m/s at s = {s[i]:g} m where {where}")


class _Grid:
    """What the jerk filter computes from its grid and limits alone, once per problem.

    A :class:`~problems.problem.Problem` is immutable (read-only arrays that it owns), so these
    are constants of it (:func:`_grid_of` keeps them for the last :data:`_GRIDS_KEPT` problems):
    ``ds``, the tolerance on ``b``, the merge's first points as Python floats and, for the C
    kernels, one block with the rows ``ds, a_min, a_max, j_min, j_max``, the cube roots
    :math:`(6 \\Delta s_i / j_{\\max,i})^{1/3}`, :math:`(6 \\Delta s_i / -j_{\\min,i+1})^{1/3}`
    (computed by numpy's power on the whole array, as :func:`_pass` does) and ``s``, with its
    address.
    Nothing here depends on the speed limit or the initial state.
    """

    #: Points of the merge's rollout kept as Python floats (it usually ends within a few).
    HEAD = 64

    def __init__(self, s: np.ndarray, a_min: np.ndarray, a_max: np.ndarray, j_min: np.ndarray,
                 j_max: np.ndarray):
        self.n = len(s)
        self.s = s
        self.ds = ds = s[1:] - s[:-1]  # np.diff's operation (the same bits), without its overhead
        self.a_min, self.a_max, self.j_min, self.j_max = a_min, a_max, j_min, j_max
        self.tol_b = b_tolerance(ds)
        self.ds0 = float(ds[0])
        self.ds_head = ds[: self.HEAD].tolist()
        self.j_min_head = j_min[: self.HEAD].tolist()
        self.a_min_head = a_min[: self.HEAD + 1].tolist()
        self._native: tuple[np.ndarray, int] | None = None
        #: the obstacle filter's packed obstacles (problems.obstacle_filter._obstacles_of)
        self.obstacles = None

    def native(self) -> tuple[np.ndarray, int]:
        """The kernels' constant rows (8 x N: ds, a_min, a_max, j_min, j_max, rest_fw, rest_bw,
        s) and their address, built on first use and never replaced (callers keep the address
        only: another thread's block must not replace, and free, the one they use)."""
        if self._native is None:
            flat, address = new_buffer(8 * self.n)
            blk = flat.reshape(8, self.n)
            blk[0, :-1] = self.ds
            blk[1], blk[2], blk[3], blk[4], blk[7] = self.a_min, self.a_max, self.j_min, self.j_max, self.s
            np.power(6.0 * blk[0, :-1] / blk[4, :-1], 1.0 / 3.0, out=blk[5, :-1])
            np.power(6.0 * blk[0, :-1] / -blk[3, 1:], 1.0 / 3.0, out=blk[6, :-1])
            blk.setflags(write=False)
            with _NATIVE_LOCK:
                if self._native is None:
                    self._native = (blk, address)
        return self._native

    def passes(self, kernel, v_limit: np.ndarray, v0: float, a0: float) -> tuple[np.ndarray, int]:
        """Both passes by the C kernel: a new 7 x N block ``(v_limit, v_fw, a_fw, v_bw, a_bw,
        free, free)`` and its address (its own buffer per call: no state shared between calls
        or threads; the free rows are the merge's)."""
        _, const = self.native()
        n, row = self.n, 8 * self.n
        flat, p = new_buffer(7 * n)
        out = flat.reshape(7, n)
        out[0] = v_limit
        kernel(n, const, p, v0, a0, const + row, const + 2 * row, const + 3 * row, const + 4 * row,
               const + 5 * row, const + 6 * row, p + row, p + 2 * row, p + 3 * row, p + 4 * row)
        return out, p


def earliest_times_problem(problem: Problem) -> np.ndarray | None:
    """The safe obstacle model's earliest arrivals by the C kernel (``jerk_earliest_times``),
    or ``None`` without it: exactly ``plan_times(s, np.minimum(forward_pass_problem(problem),
    v_limit))`` (:func:`problems.obstacle_filter.earliest_times`), in one loop."""
    grid = _grid_of(problem)
    fns, _ = _program(grid.n)
    if fns is None:
        return None
    _, const = grid.native()
    n, row = grid.n, 8 * grid.n
    buf, p = new_buffer(2 * n)
    buf[:n] = problem.v_limit
    fns["jerk_earliest_times"](n, const, p, problem.v0, problem.a0, const + 2 * row, const + 4 * row,
                               const + 5 * row, p + 8 * n)
    return buf[n:]


_NATIVE_LOCK = threading.Lock()


def new_buffer(size: int) -> tuple[np.ndarray, int]:
    """A new (zeroed) float array of ``size`` elements for a C kernel, and its address.

    Its memory is a ctypes array, whose address costs ~0.1 us where a numpy array's
    (``.ctypes.data``) costs ~2 us: a kernel's outputs and inputs share one such buffer per call.
    """
    raw = (ctypes.c_double * size)()
    return np.frombuffer(raw, dtype=float), ctypes.addressof(raw)


#: How many problems' constants :func:`_grid_of` keeps (a few KB each at N = 300).
_GRIDS_KEPT = 32
_GRIDS: dict[int, tuple[weakref.ref, _Grid]] = {}


def _grid_of(problem: Problem) -> _Grid:
    """The :class:`_Grid` of ``problem``: kept for the last :data:`_GRIDS_KEPT` problems, by
    identity (a weak reference: a new problem at a recycled address is not taken for the old)."""
    hit = _GRIDS.get(id(problem))
    if hit is not None and hit[0]() is problem:
        return hit[1]
    grid = _Grid(problem.s, problem.a_min, problem.a_max, problem.j_min, problem.j_max)
    try:
        ref = weakref.ref(problem)
    except TypeError:  # (a stand-in for a Problem that takes no weak reference: not kept)
        return grid
    _GRIDS[id(problem)] = (ref, grid)
    if len(_GRIDS) > _GRIDS_KEPT:  # the oldest goes (insertion order)
        _GRIDS.pop(next(iter(_GRIDS)), None)
    return grid


def _grid_of_arrays(s, a_min, a_max, j_min, j_max, v_limit) -> tuple[_Grid, np.ndarray]:
    """A :class:`_Grid` of the arguments of :func:`jerk_filter` (checked: every array of the
    grid's N points, N >= 2) and ``v_limit`` as a float array."""
    s = np.ascontiguousarray(s, dtype=float)
    if s.ndim != 1 or s.size < 2:
        raise ProblemError("s", f"must be a 1-D grid of at least 2 points, got shape {s.shape}")
    if not np.all(np.isfinite(s)) or np.any(np.diff(s) <= 0):
        bad = int(np.flatnonzero(~np.isfinite(s))[0]) if not np.all(np.isfinite(s)) else \
            int(np.flatnonzero(np.diff(s) <= 0)[0]) + 1
        raise ProblemError("s", f"must be finite and strictly increasing, got s[{bad}] = {s[bad]:g} "
                                f"after s[{max(bad - 1, 0)}] = {s[max(bad - 1, 0)]:g}")
    arrays = {}
    for name, x in (("v_limit", v_limit), ("a_min", a_min), ("a_max", a_max), ("j_min", j_min), ("j_max", j_max)):
        arrays[name] = x = np.ascontiguousarray(x, dtype=float)
        if x.shape != s.shape:
            raise ProblemError(name, f"must have shape {s.shape} like s, got shape {x.shape}")
    return _Grid(s, arrays["a_min"], arrays["a_max"], arrays["j_min"], arrays["j_max"]), arrays["v_limit"]


def _program(n: int) -> tuple[dict | None, bool]:
    """The C kernel's functions (``None`` without it, or with ``JERKPLAN_JERK_KERNEL=python``)
    and whether they were loaded just now (``n``, the number of points, needs nothing of its own)."""
    fns, fresh = jerk_kernel.load_once()  # compiles the C source the first time on this machine
    return fns, fresh and fns is not None


def ensure_compiled(n: int) -> float:
    """Load (compiling if need be) the C kernel; the seconds it took (0 when done before, or
    without a kernel: the reference needs nothing).

    Lets callers count the one-off compilation as build time, apart from the filter's run time.
    """
    t0 = time.perf_counter()
    _, loaded = _program(n)
    return time.perf_counter() - t0 if loaded else 0.0


def _passes(grid: _Grid, v_limit: np.ndarray, v0: float, a0: float, fns: dict | None):
    """Forward and backward passes ``(v_fw, a_fw, v_bw, a_bw)`` by the C kernel ``fns`` (the
    block of :meth:`_Grid.passes` and its address follow), else by the reference
    :func:`_reference_passes` (the same bits; ``None, 0`` follow)."""
    if fns is None:
        return (*_reference_passes(grid.ds, v_limit, float(v0), float(a0), grid.a_min, grid.a_max, grid.j_min,
                                   grid.j_max), None, 0)
    out, p = grid.passes(fns["jerk_passes"], v_limit, float(v0), float(a0))
    return out[1], out[2], out[3], out[4], out, p


def jerk_filter(s: np.ndarray, v_limit: np.ndarray, v0: float, a0: float, a_min: np.ndarray,
                a_max: np.ndarray, j_min: np.ndarray, j_max: np.ndarray) -> JerkFilterResult:
    """Forward/backward jerk filter of the speed limit ``v_limit`` on the grid ``s``.

    Parameters
    ----------
    s : ndarray, shape (N,)
        Arc-length grid, N >= 2.
    v_limit : ndarray, shape (N,)
        Speed limit to filter (typically the obstacle-filtered limit).
    v0, a0 : float
        Initial state.
    a_min, a_max, j_min, j_max : ndarray, shape (N,)
        Limits per point (``a_min``, ``j_min`` negative).

    Returns
    -------
    JerkFilterResult

    Raises
    ------
    ProblemError
        An array that is not of the grid's shape (N,), named.
    """
    grid, v_limit = _grid_of_arrays(s, a_min, a_max, j_min, j_max, v_limit)
    return _filter(grid, v_limit, v0, a0)


def _filter(grid: _Grid, v_limit: np.ndarray, v0: float, a0: float) -> JerkFilterResult:
    """:func:`jerk_filter` on the constants ``grid`` (``v_limit`` a float array of its N points)."""
    ds, n = grid.ds, grid.n
    fns, _ = _program(n)
    # Forward pass, and backward = the same pass on the reversed limit, reversed back with the
    # accelerations negated (_reference_passes; in C where the kernel loads)
    v_fw, a_fw, v_bw, a_bw, block, p = _passes(grid, v_limit, v0, a0, fns)
    if fns is None:
        v = np.minimum(v_fw, v_bw)

        def overrun(i, b, a):
            return _first_overrun_reference(grid, v, i, b, a)
    else:  # v and the rollout's workspace in the kernel's block, the rollout in C
        v = np.minimum(v_fw, v_bw, out=block[5])
        kernel, const, row = fns["jerk_overrun"], grid.native()[1], 8 * n

        def overrun(i, b, a):
            return kernel(n, const, p + 5 * row, const + row, const + 3 * row, i, b, a, grid.tol_b, p + 6 * row)
    v[0] = v0
    # Can the LP, whose jerk reference is v, brake below v from (v0, a0)? Where it cannot, v
    # becomes the exact hardest braking E on the prefix up to there (the LP can then follow it
    # exactly: E is its hardest braking under that reference), and the check resumes after it.
    tol_b = grid.tol_b
    diagnosis, b_env, a_env = "", None, None
    i, b, a = 0, v0**2, float(a0)
    # (a0 reversing the vehicle on the first segment is clipped away by the rollout: asked apart)
    reverses = b + 2.0 * a * grid.ds0 < -tol_b * max(1.0, b)
    while reverses or (k := overrun(i, b, a)) >= 0:
        if b_env is None:
            b_env, a_env = braking_envelope(ds, v0, a0, grid.a_min, grid.j_min)
            diagnosis = braking_violation(grid.s, b_env, v_limit, v0, a0, grid.a_min, grid.j_min)
            if diagnosis:  # no trajectory of the exact model stays below the limit
                over = np.flatnonzero(b_env[1:] > v_limit[1:] ** 2 * (1 + 1e-9) + tol_b)
                k = int(over[0]) + 1 if over.size else 1
                v[1 : k + 1] = np.sqrt(b_env[1 : k + 1])
                break
        v[i + 1 : k + 1] = np.sqrt(b_env[i + 1 : k + 1])
        i, b, a = k, float(b_env[k]), float(a_env[k])
    np.minimum(v[1:], v_limit[1:], out=v[1:])
    feasible = diagnosis == ""
    for arr in (v, v_fw, a_fw, v_bw, a_bw):
        arr.setflags(write=False)
    return JerkFilterResult(v, v_fw, a_fw, v_bw, a_bw, feasible, diagnosis)


def _problem_limit(problem: Problem, v_limit) -> np.ndarray:
    if v_limit is None:
        return problem.v_limit
    v_limit = np.asarray(v_limit, dtype=float)
    if v_limit.shape != problem.s.shape:
        raise ProblemError("v_limit", f"must have shape {problem.s.shape} like the problem's s, got {v_limit.shape}")
    return v_limit


def jerk_filter_problem(problem: Problem, v_limit: np.ndarray | None = None) -> JerkFilterResult:
    """:func:`jerk_filter` with the limits and initial state of ``problem`` (and its constants,
    :class:`_Grid`, computed once per problem)."""
    return _filter(_grid_of(problem), _problem_limit(problem, v_limit), problem.v0, problem.a0)


def forward_pass_problem(problem: Problem, v_limit: np.ndarray | None = None) -> np.ndarray:
    """The forward pass of :func:`jerk_filter_problem` alone (its ``v_forward``, same bits),
    without the merge: for callers that need only the fastest profile (``earliest_times``)."""
    grid = _grid_of(problem)
    lim, fns = _problem_limit(problem, v_limit), _program(grid.n)[0]
    if fns is None:  # the reference's forward pass alone (_reference_passes' first): no backward pass to drop
        return _pass(grid.ds, lim, float(problem.v0), float(problem.a0), grid.a_max, grid.j_max)[0]
    return _passes(grid, lim, problem.v0, problem.a0, fns)[0]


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
