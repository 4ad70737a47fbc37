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

import ctypes
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import native, native_api
from .deprecated import renamed
from .errors import ProblemError
from .jerk_filter import _grid_of, earliest_times_problem, forward_pass_problem, new_buffer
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
    v_hat : ndarray, shape (N,)
        The lowered speed limit :math:`\\hat v_{\\max}`, m/s. ``v_limit`` is its old name,
        which still reads with a :class:`DeprecationWarning`.
    t_ref : ndarray, shape (N,)
        Reference times along it (``inf`` after a stop for good).
    events : tuple of ObstacleEvent
        One per obstacle, in the problem's order.
    """

    v_hat: np.ndarray
    t_ref: np.ndarray
    events: tuple[ObstacleEvent, ...]

    # old names (issue 13), read-only and warning
    v_limit = renamed("ObstacleFilterResult", "v_limit", "v_hat")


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


_KERNEL_SOURCE = Path(__file__).with_name("obstacle_kernel.c")
_P, _D, _L = ctypes.c_void_p, ctypes.c_double, ctypes.c_long
_KERNEL_SIGNATURE = {"obstacle_filter": ([_L, _P, _P, _L, _P, _P, _P, _P, _P, _D, _D, _P, _P, _P, _P], None),
                     "plan_times": ([_L, _P, _P, _P], None),
                     "obstacle_along": ([_L, _P, _P, _L, _P, _P, _P, _P, _P, _P, _D, _D, _P, _P], None)}
_signature_checked = False


def _kernels() -> dict | None:
    """The C functions of ``obstacle_kernel.c`` (:mod:`problems.native`), or ``None`` without a
    compiler. (By the library's name, and :data:`_KERNEL_SIGNATURE` checked against the API on
    the first call only: looking a library up by its source path costs ~10 us.)"""
    global _signature_checked
    fns = native.functions(native_api.library_of(_KERNEL_SOURCE) if not _signature_checked else "obstacle_kernel",
                           None if _signature_checked else _KERNEL_SIGNATURE)
    _signature_checked = True
    return fns


def _kernel():
    """The C loop (``obstacle_kernel.c``, :mod:`problems.native`), or ``None`` without a compiler."""
    fns = _kernels()
    return None if fns is None else fns["obstacle_filter"]


def _native_fns() -> dict | None:
    """:func:`_kernels` where :func:`_kernel` is there (tests take it away to run the references)."""
    return None if _kernel() is None else _kernels()


class _Obstacles:
    """A problem's obstacles packed for the kernels (rows s_in, t_in, t_out, s_out, v; one
    column per obstacle) and its road limit, with their addresses and that of ``s``: constants
    of the immutable problem, kept with its jerk-filter constants
    (:func:`problems.jerk_filter._grid_of`, whose block holds ``s``)."""

    def __init__(self, problem: Problem, grid):
        obstacles = problem.obstacles
        self.m = m = len(obstacles)
        k, n = max(m, 1), problem.n
        flat, base = new_buffer(5 * k + n)
        data = flat[: 5 * k].reshape(5, k)
        for j, o in enumerate(obstacles):
            data[:, j] = o.s_in, o.t_in, o.t_out, o.s_out, o.v
        flat[5 * k :] = problem.v_limit
        flat.setflags(write=False)
        self.data = data
        self.rows = tuple(base + 8 * k * r for r in range(5))
        self.v_limit_address = base + 8 * 5 * k
        self._grid_block, address = grid.native()  # (held: its address is used beyond the grid's life)
        self.s_address = address + 8 * 7 * n


def _obstacles_of(problem: Problem) -> _Obstacles:
    grid = _grid_of(problem)
    if grid.obstacles is None:
        grid.obstacles = _Obstacles(problem, grid)
    return grid.obstacles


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
        Bit-identical to :func:`_reference_filter`: the reference loop :func:`_reference_loop`
        written in C (``obstacle_kernel.c``) where it loads, else that loop itself.
    """
    kernel = _kernel()
    return _keep_initial_speed(problem, _native_filter(problem, kernel) if kernel else _reference_loop(problem))


def _native_filter(problem: Problem, kernel) -> ObstacleFilterResult:
    """:func:`_reference_loop` run by the C kernel (the same operations in the same order)."""
    n, obstacles = problem.n, problem.obstacles
    packed = _obstacles_of(problem)
    m = packed.m
    # one buffer for every output (one address to take): v_hat, t, ev (m x 6), relevant (C longs)
    out, p = new_buffer(2 * n + 7 * max(m, 1))
    v_hat, t = out[:n], out[n : 2 * n]
    ev = out[2 * n : 2 * n + 6 * max(m, 1)].reshape(max(m, 1), 6)
    relevant = out[2 * n + 6 * max(m, 1) :].view(f"i{ctypes.sizeof(ctypes.c_long)}")  # C long, as wide as a double
    kernel(n, packed.s_address, packed.v_limit_address, m, *packed.rows, float(problem.d_alpha),
           float(problem.d_beta), p, p + 8 * n, p + 8 * (2 * n + 6 * max(m, 1)), p + 16 * n)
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
    if result.v_hat[0] >= problem.v0:
        return result
    v = np.array(result.v_hat, dtype=float)
    v[0] = problem.v0
    v.setflags(write=False)
    return ObstacleFilterResult(v, result.t_ref, result.events)


def _reference_filter(problem: Problem) -> ObstacleFilterResult:
    """:func:`_reference_loop` with the same first-point rule as :func:`velocity_limit_filter`."""
    return _keep_initial_speed(problem, _reference_loop(problem))


def _reference_loop(problem: Problem) -> ObstacleFilterResult:
    """The reference implementation of :func:`velocity_limit_filter`: a plain loop over the
    points, as the module docstring describes it (without the first-point rule).

    The readable definition, the test oracle of the C kernel (``obstacle_kernel.c``, the same
    loop operation for operation: the same arrays and events, bit for bit) and what runs where
    the kernel cannot be built. Inputs and output as there.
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
    (constant acceleration over a segment); ``inf`` from the first segment at rest on.

    The C loop ``plan_times`` (``obstacle_kernel.c``) where it loads, else
    :func:`_plan_times_reference`: the same bits.
    """
    s, v = np.asarray(s, dtype=float), np.asarray(v, dtype=float)
    fns = _native_fns()
    if fns is None or s.ndim != 1 or s.shape != v.shape or s.size < 1:  # (its errors are numpy's)
        return _plan_times_reference(s, v)
    n = s.size
    buf, p = new_buffer(3 * n)  # s, v and t in one buffer: one address
    buf[:n], buf[n : 2 * n] = s, v
    fns["plan_times"](n, p, p + 8 * n, p + 16 * n)
    return buf[2 * n :]


def _plan_times_reference(s: np.ndarray, v: np.ndarray) -> np.ndarray:
    """:func:`plan_times` in numpy: the specification of the C loop and what runs without it."""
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
    if _native_fns() is not None:  # the three steps below in one C loop (the same bits)
        t = earliest_times_problem(problem)
        if t is not None:
            return t
    return plan_times(problem.s, np.minimum(forward_pass_problem(problem), problem.v_limit))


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

    Raises
    ------
    ProblemError
        ``t_ref`` or ``ceiling`` not of shape (N,), named.

    The C loop ``obstacle_along`` (``obstacle_kernel.c``) where it loads, else
    :func:`_along_reference`, with the same bits; which obstacles are ignored (the reference's
    position when they enter, by :func:`numpy.interp`) is decided here for both.
    """
    s = problem.s
    t = np.asarray(t_ref, dtype=float)
    if t.shape != s.shape:
        raise ProblemError("t_ref", f"must have shape {s.shape} like the problem's s, got {t.shape}")
    if ceiling is not None and np.shape(ceiling) != s.shape:
        raise ProblemError("ceiling", f"must have shape {s.shape} like the problem's s, got {np.shape(ceiling)}")
    fns = _native_fns()
    if fns is None or not problem.obstacles:
        return _along_reference(problem, t_ref, ceiling)
    n, packed = problem.n, _obstacles_of(problem)
    m = packed.m
    # one buffer (one address to take): t, v_hat, whether each obstacle counts, its events (m x 6)
    buf, p = new_buffer(2 * n + 7 * m)
    buf[:n] = t
    v_hat = buf[n : 2 * n]
    v_hat[:] = problem.v_limit if ceiling is None else ceiling
    rel = buf[2 * n : 2 * n + m]
    finite = np.isfinite(t)
    all_finite = bool(finite.all())
    tf, sf = (t, s) if all_finite else (t[finite], s[finite])
    for k, obs in enumerate(problem.obstacles):
        rel[k] = _counts(obs, tf, sf, all_finite)
    fns["obstacle_along"](n, packed.s_address, p, m, *packed.rows, p + 16 * n, float(problem.d_alpha),
                          float(problem.d_beta), p + 8 * n, p + 8 * (2 * n + m))
    events = []
    for obs, counts, f in zip(problem.obstacles, rel.tolist(), buf[2 * n + m :].reshape(m, 6).tolist()):
        if not counts:
            events.append(ObstacleEvent(obs, True))
            continue
        f = [None if x != x else x for x in f]  # NaN: that stage was not reached
        events.append(ObstacleEvent(obs, False, *f[:5], obs.v if f[3] is not None else None, f[5]))
    v_hat[0] = max(v_hat[0], problem.v0)  # the vehicle is already there at that speed
    v_hat.setflags(write=False)
    return ObstacleFilterResult(v_hat, t, tuple(events))


def _counts(obs: Obstacle, tf: np.ndarray, sf: np.ndarray, all_finite: bool) -> bool:
    """Whether the reference (finite times ``tf`` at ``sf``) is behind ``obs`` when it enters:
    interpolated, or its last finite point once it rests for good; not if it left the path
    before ``t_in``."""
    if obs.t_in > tf[-1] and all_finite:
        return False
    return not float(np.interp(obs.t_in, tf, sf)) > obs.s_in + GAP_TOL  # the verdict's rule (metrics.clearance)


def _along_reference(problem: Problem, t_ref: np.ndarray, ceiling: np.ndarray | None = None
                     ) -> ObstacleFilterResult:
    """:func:`velocity_limit_along` in numpy: the specification of the C loop ``obstacle_along``
    and what runs without it. Inputs and output as there."""
    s = problem.s
    t = np.asarray(t_ref, dtype=float)
    v_hat = np.array(problem.v_limit if ceiling is None else ceiling, dtype=float)
    finite = np.isfinite(t)
    tf, sf = t[finite], s[finite]
    events = []
    all_finite = bool(finite.all())
    for obs in problem.obstacles:
        if not _counts(obs, tf, sf, all_finite):  # gone, or the reference is past s_in when it enters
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
