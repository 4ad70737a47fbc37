r"""The model written once: named constraint blocks, and their transcription into a program.

A *block* is one constraint (or penalty) of the velocity-planning model, stated once over the
grid symbols of :class:`problems.symbolic.SymbolicGrid`:

* its rows, either general expressions (``rows``) or elements of one grid variable (``on`` and
  ``at``: e.g. :math:`b_0`, every :math:`a_i`);
* their bounds as numbers of the problem, ``bounds(problem, ctx) -> (lo, hi)``, where ``ctx``
  (:class:`Numbers`) carries the formulation's own numbers (ceiling, reference speed, weights);
* its objective term, if any (``cost``, symbolic, and ``profile_cost``, on a returned profile);
* its check on a returned profile in user units, ``breach(problem, profile, ctx)``: what the
  verdict (:mod:`formulations.verdict`) reports, with its tolerance.

A formulation is a :class:`Model`: its unknowns (``("b",)``, ``("b", "a")``, ``("v", "a")``, ...),
its parameters, its objective and its blocks. :meth:`Model.transcribe` turns it into
``(x, p, f, g)`` for a grid size and :meth:`Model.numbers` gives ``(p, lbx, ubx, lbg, ubg)`` for a
problem. Grid variables that are not unknowns are eliminated: without ``a``, the dynamics are
solved for it, :math:`a_i = (b_{i+1}-b_i)/(2\Delta s_i)`, :math:`a_{N-1} = 0`
(:meth:`~problems.symbolic.SymbolicGrid.accel_of_b`; the dynamics block then has no rows);
without ``b``, :math:`b = v^2`. An element row on an unknown becomes a bound of that unknown; an
element row on an eliminated variable becomes a row of its expression (dropped where that is a
constant, e.g. :math:`a_{N-1} = 0`); the same element named by two blocks is one row or bound,
the later block's bounds replacing the earlier's (a boundary condition fixes a value inside its
limits). The remaining rows follow in block order. Numbers whose lower side is above the upper
one (beyond :data:`CROSSING_RTOL`) prove the model infeasible: :meth:`Model.numbers` raises
:class:`CrossedBounds`, naming the block and the place, which a formulation reports as
``infeasible`` without calling a solver.

Tolerances of the checks (:data:`V_TOL`, :data:`A_TOL`, :data:`J_TOL`) are ``1e-6`` in their
unit, times ``max(1, |limit|)`` for the limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable

import casadi as ca
import numpy as np

from .errors import JerkplanError
from .jerk_filter import B_TOL
from .symbolic import SymbolicGrid

if TYPE_CHECKING:  # pragma: no cover
    from .metrics import Profile
    from .problem import Problem

#: Tolerance on speeds, m/s.
V_TOL = 1e-6
#: Tolerance on accelerations (limits, initial state, the dynamics), m/s^2.
A_TOL = 1e-6
#: Tolerance on the exact jerk, m/s^3.
J_TOL = 1e-6
#: Round-off allowed on ``b`` (m^2/s^2) where the dynamics are checked in m/s, per segment
#: ``B_ROUNDOFF (1 + 2 ds_i)``: the solvers' feasibility tolerance on ``b``
#: (:data:`problems.jerk_filter.B_TOL`, magnified by ``2 ds`` through the acceleration rows). At rest
#: the square root turns it into up to 3.3e-5 m/s (an honest interior point, Ipopt or ProxQP,
#: leaves 0.6-2.7e-5 m/s there); a residual of 3.7e-9 on a 5 cm segment (6.1e-5 m/s) is not one.
B_ROUNDOFF = B_TOL
#: Largest crossing of a row's or a bound's two sides (relative to their size, ``max(1, |lo|, |hi|)``)
#: taken as round-off: the two are set equal; beyond it the crossing proves the model infeasible.
CROSSING_RTOL = 1e-9


@dataclass(frozen=True)
class Breach:
    """One constraint the profile breaks beyond its tolerance."""

    what: str      # e.g. "exact jerk limit"
    amount: float  # by how much, in ``unit``
    unit: str
    s: float       # where (m)
    tol: float

    def describe(self) -> str:
        return f"breaks the {self.what} by {self.amount:.3g} {self.unit} at s = {self.s:g} m (tolerance {self.tol:g})"


def worst(excess: np.ndarray, tol: np.ndarray | float, s: np.ndarray, what: str, unit: str) -> Breach | None:
    """The largest ``excess - tol`` > 0, as a :class:`Breach` (``None`` when all are within)."""
    if excess.size == 0:
        return None
    over = excess - tol
    bad = ~(over <= 0)  # NaN counts as a breach
    if not bad.any():
        return None
    k = int(np.nanargmax(np.where(bad, np.nan_to_num(over, nan=np.inf), -np.inf)))
    t = tol[k] if np.ndim(tol) else tol
    return Breach(what, float(excess[k]), unit, float(s[k]), float(t))


@dataclass(frozen=True)
class Numbers:
    """A formulation's own numbers for one problem, which the blocks' bounds and checks read.

    ``ceiling``: its speed ceiling (N,), m/s; ``weights``: ``w`` of the progress ``-sum w_i b_i``;
    ``v_f``: the jerk-filtered speed :math:`v_f` (N,), m/s, the reference speed of a linearised
    jerk (:meth:`formulations.base.Formulation.context` puts the ceiling there when a formulation
    has none, which no block of it reads then), or ``None``;
    ``w_smooth``: the weight of a pseudo-jerk penalty; ``a_end``: ``"zero"`` or ``"free"``;
    ``w_slack``: the weights of the soft limits' slacks (speed, acceleration, jerk); ``windows``:
    the arrival-time windows of one branch of ``nlp_time`` (its ``Windows``: ``lb_t``, ``ub_t``,
    ``tangent``, ``tangent_len``, ``pass_mu``, ``pass_l``, ``pass_u``, ``frozen``) and ``dt_max``
    the longest segment time, s, which its time blocks read. ``expansion``: the point :math:`b^{(k)}`
    (N,) at which ``slp``'s tangent jerk rows are linearised (``None``: its LP 0, the filtered LP's
    pseudo-jerk bounds at ``v_f``), ``b_floor`` the smallest expansion point near rest, m^2/s^2
    (:data:`TANGENT_JERK`).
    """

    ceiling: np.ndarray
    weights: np.ndarray
    v_f: np.ndarray | None = None
    w_smooth: float = 0.0
    a_end: str = "zero"
    w_slack: tuple[float, float, float] = (0.0, 0.0, 0.0)  # of the speed, acceleration, jerk slacks
    windows: Any = None
    dt_max: float = math.inf
    expansion: np.ndarray | None = None
    b_floor: float = 0.01


@dataclass(frozen=True)
class Block:
    """One named constraint or penalty of the model (see the module docstring).

    Either ``rows(G) -> SX`` (general rows) or ``on`` (a grid variable: ``"b"``, ``"a"``, ``"v"``,
    ``"psi"``) with ``at`` (an index or slice of it); ``bounds(problem, ctx) -> (lo, hi)`` of those
    rows (broadcast to their number); ``breach(problem, profile, ctx) -> [Breach]``; ``cost(G)`` and
    ``profile_cost(problem, profile, ctx)`` for a penalty; ``limit`` the name of the hard limit it
    poses (``"ceiling"``, ``"a"``, ``"j"``: :attr:`formulations.base.Formulation.hard`).
    ``defines_a``: its rows are the dynamics, which eliminating ``a`` solves (then it has no rows).
    ``explain(problem, ctx, k, lo, hi) -> str``: why its row ``k`` (the element ``k`` of ``on``
    with ``at=None``) cannot hold when its bounds cross, ``lo > hi`` (:meth:`Model.crossing`;
    without it the message gives the two numbers).
    """

    name: str
    rows: Callable[[SymbolicGrid], ca.SX] | None = None
    on: str | None = None
    at: Any = None  # an index or slice of ``on``; None: every element
    bounds: Callable[["Problem", Numbers], tuple[Any, Any]] | None = None
    breach: Callable[["Problem", "Profile", Numbers], list[Breach]] | None = None
    cost: Callable[[SymbolicGrid], ca.SX] | None = None
    profile_cost: Callable[["Problem", "Profile", Numbers], float] | None = None
    limit: str | None = None
    defines_a: bool = False
    explain: Callable[["Problem", Numbers, int, float, float], str] | None = None


class ModelGrid(SymbolicGrid):
    """:class:`~problems.symbolic.SymbolicGrid` with the symbols only some models use:
    ``v_mid`` (N-1), a reference speed per segment (Autoware's mean of the jerk-filtered speed);
    the arrival times ``t`` (N) and, per segment, the time blocks' parameters ``r``, ``sigma``,
    ``c``, ``mu`` (N-1 each; :data:`SEGMENT_TIME`, :data:`YIELD_TANGENT`, :data:`WINDOW_INTERPOLATION`);
    ``c_up``, ``c_lo`` (N-1 each), the tangent coefficients of ``slp``'s jerk rows (:data:`TANGENT_JERK`)."""

    def __init__(self, n: int):
        super().__init__(n)
        self.v_mid = ca.SX.sym("v_ref_mid", n - 1)
        self.t = ca.SX.sym("t", n)
        self.r, self.sigma, self.c, self.mu = (ca.SX.sym(name, n - 1) for name in ("r", "sigma", "c", "mu"))
        # the segment times t_{i+1} - t_i, one expression shared by the rows that use them (as the
        # hand-written NLP shared it: its derivatives then sum in the same order, to the bit)
        self.dt = self.t[1:] - self.t[:-1]
        self.c_up, self.c_lo = ca.SX.sym("c_up", n - 1), ca.SX.sym("c_lo", n - 1)


# ---------------------------------------------------------------------------- the checks' numbers
def speed_excess(v: np.ndarray, ceiling: np.ndarray) -> np.ndarray:
    """:math:`v_i - v_{ceiling,i}`, m/s (> 0: over)."""
    return v - np.asarray(ceiling, dtype=float)


def accel_excess(problem: "Problem", a: np.ndarray) -> np.ndarray:
    """Distance of :math:`a_i` outside :math:`[a_{\\min,i}, a_{\\max,i}]`, m/s^2 (> 0: outside)."""
    return np.maximum(a - problem.a_max, problem.a_min - a)


def jerk_excess(problem: "Problem", profile: "Profile") -> np.ndarray:
    """Distance of the exact jerk outside its limits, m/s^3, shape (N-1,); 0 where the jerk is
    not defined (an acceleration jump at rest, which the model allows)."""
    j = profile.jerk[:-1]
    exc = np.maximum(j - problem.j_max[:-1], problem.j_min[:-1] - j)
    return np.where(np.isfinite(j), exc, 0.0)


def dynamics_residual(problem: "Problem", b: np.ndarray, a: np.ndarray) -> np.ndarray:
    """:math:`|b_{i+1} - b_i - 2 a_i \\Delta s_i|`, (m/s)^2, shape (N-1,)."""
    return np.abs(np.diff(b) - 2.0 * a[:-1] * problem.ds)


def dynamics_speed_residual(problem: "Problem", b: np.ndarray, a: np.ndarray) -> np.ndarray:
    r""":math:`|\sqrt{b_{i+1}} - \sqrt{\max(b_i + 2 a_i \Delta s_i, 0)}|`, m/s, shape (N-1,): the
    dynamics' miss in the speed it produces (speeds read as :math:`\sqrt{\max(\cdot, 0)}`, as the
    profile's are; ``b_i`` itself unclipped, so a formulation whose ``b`` may dip below 0 is judged
    on its own dynamics)."""
    return np.abs(np.sqrt(np.maximum(b[1:], 0.0)) - np.sqrt(np.maximum(b[:-1] + 2.0 * a[:-1] * problem.ds, 0.0)))


# ---------------------------------------------------------------------------- the standard blocks
def _dynamics_breach(problem, profile, ctx) -> list[Breach]:
    b, a, s = profile.b, profile.a, problem.s
    out = [worst(np.abs(np.diff(b) / (2.0 * problem.ds) - a[:-1]), A_TOL, s[:-1], "dynamics b' = 2a", "m/s^2")]
    # in m/s too: next to standstill 1e-6 m/s^2 over a 5 cm segment is 3e-4 m/s of speed
    v_tol = V_TOL * np.maximum(1.0, np.maximum(profile.v[:-1], profile.v[1:])) \
        + np.sqrt(B_ROUNDOFF * (1.0 + 2.0 * problem.ds))
    out.append(worst(dynamics_speed_residual(problem, b, a), v_tol, s[:-1], "dynamics in speed", "m/s"))
    return [x for x in out if x is not None]


def dynamics(first: int = 0) -> Block:
    """:math:`b_{i+1} - b_i - 2 a_i \\Delta s_i = 0` for ``i >= first`` (:math:`db/ds = 2a`);
    checked in m/s^2 and in m/s (:func:`dynamics_speed_residual`) on every segment."""
    return Block("dynamics", rows=lambda G: G.dynamics()[first:], bounds=lambda p, c: (0.0, 0.0),
                 breach=_dynamics_breach, defines_a=True)


def speed_ceiling(on: str = "b") -> Block:
    """:math:`0 \\le b_i \\le v_{ceiling,i}^2` (``on="b"``) or :math:`0 \\le v_i \\le v_{ceiling,i}`
    (``on="v"``: the same set for :math:`b = v^2`, without squaring the ceiling's numbers)."""
    def bounds(problem, ctx):
        c = np.asarray(ctx.ceiling, dtype=float)
        return np.zeros(problem.n), (c**2 if on == "b" else c.copy())

    def breach(problem, profile, ctx):
        c = np.asarray(ctx.ceiling, dtype=float)
        return _some(worst(speed_excess(profile.v, c), V_TOL * np.maximum(1.0, c), problem.s, "speed ceiling", "m/s"))
    return Block("speed ceiling", on=on, bounds=bounds, breach=breach, limit="ceiling")


def _accel_breach(problem, profile, ctx):
    lo, hi = problem.a_min, problem.a_max
    return _some(worst(accel_excess(problem, profile.a), A_TOL * np.maximum(1.0, np.maximum(-lo, hi)), problem.s,
                       "acceleration limit", "m/s^2"))


def _accel_empty(problem, ctx, k, lo, hi) -> str:
    return f"the acceleration bounds at s = {problem.s[k]:g} m are empty ([{lo:g}, {hi:g}] m/s^2)"


#: :math:`a_{\min,i} \le a_i \le a_{\max,i}`.
ACCELERATION = Block("acceleration", on="a", bounds=lambda p, c: (p.a_min.copy(), p.a_max.copy()),
                     breach=_accel_breach, limit="a", explain=_accel_empty)


def _exact_jerk_check(problem, profile) -> Breach | None:
    lo, hi = problem.j_min[:-1], problem.j_max[:-1]
    return worst(jerk_excess(problem, profile), J_TOL * np.maximum(1.0, np.maximum(-lo, hi)), problem.s[:-1],
                 "exact jerk limit", "m/s^3")


#: Exact jerk rows :math:`j_{\min,i}\Delta s_i \le (a_{i+1}-a_i) v_i \le j_{\max,i}\Delta s_i`.
EXACT_JERK = Block("exact jerk", rows=lambda G: G.jerk_exact_rows(),
                   bounds=lambda p, c: (p.j_min[:-1] * p.ds, p.j_max[:-1] * p.ds),
                   breach=lambda p, prof, c: _some(_exact_jerk_check(p, prof)), limit="j")


def initial_speed(on: str = "b") -> Block:
    """:math:`b_0 = v_0^2` (``on="b"``) or :math:`v_0 = v0` (``on="v"``, exact for a tiny v0,
    whose square root of its square can round above it)."""
    def bounds(problem, ctx):
        x = problem.v0**2 if on == "b" else problem.v0
        return x, x

    def breach(problem, profile, ctx):
        return _some(worst(np.array([abs(profile.v[0] - problem.v0)]), V_TOL, problem.s[:1], "initial speed v0",
                           "m/s"))
    return Block("initial speed", on=on, at=0, bounds=bounds, breach=breach)


#: :math:`a_0 = a0`.
INITIAL_ACCELERATION = Block(
    "initial acceleration", on="a", at=0, bounds=lambda p, c: (p.a0, p.a0),
    breach=lambda p, prof, c: _some(worst(np.array([abs(prof.a[0] - p.a0)]), A_TOL, p.s[:1],
                                          "initial acceleration a0", "m/s^2")))


def _first_speed(problem, ctx):
    # b_1 from the fixed initial state; the pre-check lets it miss [0, ceiling_1^2] by b_tolerance
    b1 = problem.v0**2 + 2.0 * problem.a0 * problem.ds[0]
    v1 = math.sqrt(min(max(b1, 0.0), float(ctx.ceiling[1]) ** 2))
    return v1, v1


#: :math:`v_1 = \sqrt{v_0^2 + 2 a_0 \Delta s_0}` (clipped into the ceiling): the first dynamics row,
#: which holds fixed numbers only, as a bound (for the velocity form, see :mod:`formulations.nlp`).
FIRST_SPEED = Block("first speed", on="v", at=1, bounds=_first_speed)


def _terminal_bounds(problem, ctx):
    return (0.0, 0.0) if ctx.a_end == "zero" else None  # free: nothing beyond the other blocks' bounds


def _terminal_breach(problem, profile, ctx):
    if ctx.a_end != "zero":
        return []
    return _some(worst(np.array([abs(profile.a[-1])]), A_TOL, problem.s[-1:], "terminal condition a = 0", "m/s^2"))


#: :math:`a_{N-1} = 0` with ``a_end="zero"``; nothing with ``a_end="free"`` (the limits, if any, hold).
TERMINAL_ACCELERATION = Block("terminal acceleration", on="a", at=-1, bounds=_terminal_bounds,
                              breach=_terminal_breach)


def accel_state_bounds(problem: "Problem", a_end: str = "zero") -> tuple[np.ndarray, np.ndarray]:
    """Bounds of ``a`` from the blocks :data:`ACCELERATION`, :data:`INITIAL_ACCELERATION` and
    :data:`TERMINAL_ACCELERATION` (in that order: a boundary condition replaces the limits)."""
    lo, hi = problem.a_min.copy(), problem.a_max.copy()
    ctx = Numbers(ceiling=None, weights=None, a_end=a_end)  # these blocks read a_end only
    for block, k in ((INITIAL_ACCELERATION, 0), (TERMINAL_ACCELERATION, -1)):
        given = block.bounds(problem, ctx)
        if given is not None:
            lo[k], hi[k] = given
    return lo, hi


def pseudo_jerk_bounds(problem: "Problem", v_f: np.ndarray, lb_a: np.ndarray, ub_a: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    r"""Bounds of :math:`(a_{i+1} - a_i)/\Delta s_i` equivalent to the linearised jerk rows with ``v_f``.

    :math:`j_i / v_{f,i}`, clipped to what the acceleration bounds allow anyway
    (``(ub_a[i+1] - lb_a[i]) / ds`` and ``(lb_a[i+1] - ub_a[i]) / ds``), which also covers
    ``v_f = 0``.
    """
    ds = problem.ds
    v = np.asarray(v_f, dtype=float)[:-1]
    widest_hi = (ub_a[1:] - lb_a[:-1]) / ds
    widest_lo = (lb_a[1:] - ub_a[:-1]) / ds
    with np.errstate(divide="ignore", over="ignore"):  # v_f = 1e-309: inf, clipped below
        hi = np.where(v > 0, problem.j_max[:-1] / np.where(v > 0, v, 1.0), np.inf)
        lo = np.where(v > 0, problem.j_min[:-1] / np.where(v > 0, v, 1.0), -np.inf)
    return np.maximum(lo, widest_lo), np.minimum(hi, widest_hi)


def _linearised_bounds(problem, ctx):
    lb_a, ub_a = accel_state_bounds(problem, "zero")
    lo, hi = pseudo_jerk_bounds(problem, ctx.v_f, lb_a, ub_a)
    if ctx.a_end == "free":  # the row is (0 - a_{N-2}) / ds: within these bounds for every feasible a_{N-2}
        lo[-1], hi[-1] = -ub_a[-2] / problem.ds[-1], -lb_a[-2] / problem.ds[-1]
    return lo, hi


def linear_jerk_breach(prob: "Problem", b: np.ndarray, a: np.ndarray, lo_pj: np.ndarray, hi_pj: np.ndarray,
                       what: str = "LP's linearised jerk row") -> Breach | None:
    """The worst breach of the pseudo-jerk rows ``lo_pj <= (a_{i+1} - a_i)/ds_i <= hi_pj``
    (shape (N-1,)), in m/s^3: a row's excess times ``j_max_i / hi_pj_i`` (``j_min_i / lo_pj_i``
    below), i.e. times the reference speed the row was linearised at. So a solution of the
    formulation's *own* problem is checked in the exact jerk's units, whatever ``1/ds`` scales
    its rows by (on a 1e-4 m segment a row in 1/s^2 units is 1e4 times larger), allowing for
    the round-off of ``a`` computed from ``b``."""
    ds = prob.ds
    pj = np.diff(a) / ds
    upper, lower = np.isfinite(hi_pj) & (hi_pj > 0), np.isfinite(lo_pj) & (lo_pj < 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        to_jerk_up = np.where(upper, prob.j_max[:-1] / np.where(upper, hi_pj, 1.0), 0.0)
        to_jerk_down = np.where(lower, prob.j_min[:-1] / np.where(lower, lo_pj, -1.0), 0.0)
        exc = np.maximum(np.where(upper, (pj - hi_pj) * to_jerk_up, 0.0),
                         np.where(lower, (lo_pj - pj) * to_jerk_down, 0.0))
    # ten times the exact jerk's: the row is a surrogate (the exact jerk is checked at J_TOL),
    # and an interior point such as FATROP stops ~1e-6 outside it
    tol = 10.0 * J_TOL * np.maximum(1.0, np.maximum(-prob.j_min[:-1], prob.j_max[:-1]))
    # a from b in double precision: eps b / ds per acceleration, / ds again per row. On a 1e-5 m
    # segment beside b ~ 4 m^2/s^2 that is ~9e-6 /s^2 (x v_f in m/s^3), far above any solver's
    # tolerance: the row cannot be checked more finely than that (the last row: a_{N-1} is given)
    bb = np.abs(np.asarray(b, dtype=float))
    rough = np.zeros(ds.size)
    if ds.size > 1:
        big = np.maximum(np.maximum(bb[:-2], bb[1:-1]), bb[2:])
        rough[:-1] = 4.0 * np.finfo(float).eps * big / (ds[:-1] * np.minimum(ds[:-1], ds[1:]))
    return worst(exc, tol + rough * to_jerk_up, prob.s[:-1], what, "m/s^3")


def _linearised_breach(problem, profile, ctx):
    lo, hi = _linearised_bounds(problem, ctx)
    if ctx.a_end == "free":  # its last row binds nothing (see _linearised_bounds)
        lo[-1], hi[-1] = -np.inf, np.inf
    # the rows imply the exact jerk limits (eq. 17): both are the formulation's promise
    return _some(_exact_jerk_check(problem, profile), linear_jerk_breach(problem, profile.b, profile.a, lo, hi))


def _linearised_crossed(problem, ctx, i, lo, hi) -> str:
    # row i is bounded by the jerk limits at v_f and by what the acceleration bounds at i and
    # i+1 allow: a start beyond the next point's range that the jerk limit cannot bring back
    # within one segment crosses them (a0 = -2 towards a_min = -1 at 2 m/s, 0.25 m, jerk 1)
    v = np.asarray(ctx.v_f, dtype=float)[i]
    return (f"the jerk limits [{problem.j_min[i]:g}, {problem.j_max[i]:g}] m/s^3 at v_f = {v:.4g} m/s cannot take "
            f"the acceleration from its range at s = {problem.s[i]:g} m into the range at s = {problem.s[i + 1]:g} m "
            f"(the jerk row needs (a[{i + 1}] - a[{i}]) / ds in [{lo:.6g}, {hi:.6g}] 1/s^2)")


#: The LP's linearised jerk (eq. 15) posed as pseudo-jerk bounds
#: :math:`j_{\min,i}/v_{f,i} \le (a_{i+1}-a_i)/\Delta s_i \le j_{\max,i}/v_{f,i}` (rows of O(1)
#: whose matrix depends on the grid only; :func:`pseudo_jerk_bounds`). Checked as those rows and
#: as the exact jerk, which they imply for :math:`\sqrt{b} \le v_{f}` (eq. 17).
LINEARISED_JERK = Block("linearised jerk", rows=lambda G: G.pseudo_jerk(), bounds=_linearised_bounds,
                        breach=_linearised_breach, limit="j", explain=_linearised_crossed)

def tangent_jerk_rows(problem: "Problem", ctx: Numbers) -> tuple[np.ndarray, ...]:
    r"""Coefficients and bounds of ``slp``'s two tangent jerk rows, shape (N-1,) each.

    Returns ``c_up, lo_up, hi_up, c_lo, lo_lo, hi_lo``: row ``i`` of the upper side is
    ``lo_up <= p_i + c_up b_i <= hi_up``, of the lower side ``lo_lo <= p_i + c_lo b_i <= hi_lo``,
    :math:`p_i = (a_{i+1}-a_i)/\Delta s_i` the pseudo-jerk.

    At an expansion point ``ctx.expansion`` :math:`= b^{(k)}` (a free :math:`b_i`: its
    ceiling above 0 and :math:`i > 0`), the tangent of :math:`\varphi(b) = b^{-1/2}` at
    :math:`\bar b_i`, which lies below :math:`\varphi` for every :math:`b > 0`:

    .. math::

        p_i + \tfrac12 j_{\max,i} \bar b_i^{-3/2} b_i \le \tfrac32 j_{\max,i} \bar b_i^{-1/2},
        \qquad p_i + \tfrac12 j_{\min,i} \bar b_i^{-3/2} b_i \ge \tfrac32 j_{\min,i} \bar b_i^{-1/2},

    so each implies the exact row :math:`j_{\min,i} \le p_i \sqrt{b_i} \le j_{\max,i}`. The expansion
    point is :math:`\bar b_i = \max(b_i, 0)`, raised where it is below ``ctx.b_floor`` to
    :math:`\max(b_i, \min(b_{floor}, (j_{\max,i}/p_i)^2))` (the last term only where
    :math:`p_i > 0`, the lower side alike with :math:`j_{\min}`, :math:`p_i < 0`): ``b^{(k)}`` stays
    feasible and the coefficient bounded at rest. A fixed :math:`b_i = \beta` (:math:`b_0 = v_0^2`,
    a zero ceiling) gives the exact linear row :math:`j/\sqrt\beta` (none for :math:`\beta = 0`), with
    coefficient 0. The side no tangent sets is what the acceleration bounds allow anyway
    (:math:`(a_{\min,i+1} - a_{\max,i})/\Delta s_i` and :math:`(a_{\max,i+1} - a_{\min,i})/\Delta s_i`,
    plus :math:`c\, v_{ceiling,i}^2` for the side a coefficient shifts), so every row is finite.

    Without an expansion point (``None``): LP 0 of the sequence, the filtered LP posed in these
    rows: coefficients 0, the linearised jerk bounds at ``ctx.v_f`` (:data:`LINEARISED_JERK`'s)
    on both copies of :math:`p_i`, each copy bounded on one side.

    With ``a_end="free"`` the last row binds nothing beyond the acceleration bounds of
    :math:`a_{N-2}` (as the filtered LP's). ``slp``'s loop writes these numbers in place
    (``formulations.slp.Linearisation.rows``); ``tests/test_slp_blocks.py`` holds the two equal
    to the bit.
    """
    ds, m = problem.ds, problem.n - 1
    lb_a, ub_a = accel_state_bounds(problem, "zero")
    widest_hi = (ub_a[1:] - lb_a[:-1]) / ds
    widest_lo = (lb_a[1:] - ub_a[:-1]) / ds
    if ctx.expansion is None:  # LP 0: the pseudo-jerk row twice, at v_f
        lo, hi = _linearised_bounds(problem, ctx)
        return np.zeros(m), np.minimum(widest_lo, lo), hi, np.zeros(m), lo, np.maximum(widest_hi, hi)
    jmax, jmin, floor = problem.j_max[:-1], problem.j_min[:-1], float(ctx.b_floor)
    # the b bounds of the blocks speed_ceiling("b") and initial_speed("b")
    lb_b, ub_b = np.zeros(problem.n), np.asarray(ctx.ceiling, dtype=float) ** 2
    lb_b[0] = ub_b[0] = problem.v0**2
    ub, free = ub_b[:-1], lb_b[:-1] != ub_b[:-1]
    b = np.asarray(ctx.expansion, dtype=float)
    p = np.diff(accel_of_b(problem, b, "zero")) / ds  # the rows' a: a_{N-1} = 0, a_0 from b
    bi = np.maximum(b[:-1], 0.0)
    low = bi < floor
    with np.errstate(divide="ignore", over="ignore"):
        # how far the expansion point may rise before the iterate leaves the tangent row
        cap_up = np.where(p > 0, (jmax / np.where(p > 0, p, 1.0)) ** 2, np.inf)
        cap_lo = np.where(p < 0, (jmin / np.where(p < 0, p, -1.0)) ** 2, np.inf)
        e_up = np.where(low, np.maximum(bi, np.minimum(floor, cap_up)), bi)
        e_lo = np.where(low, np.maximum(bi, np.minimum(floor, cap_lo)), bi)
        inv_up, inv_lo = 1.0 / np.sqrt(e_up), 1.0 / np.sqrt(e_lo)
    beta = np.maximum(lb_b[:-1], 0.0)
    pos = ~free & (beta > 0)
    root = np.sqrt(np.where(pos, beta, 1.0))
    c_up = np.where(free, 0.5 * jmax * inv_up**3, 0.0)
    c_lo = np.where(free, 0.5 * jmin * inv_lo**3, 0.0)
    r_up = np.where(free, 1.5 * jmax * inv_up, np.where(pos, jmax / root, np.inf))
    r_lo = np.where(free, 1.5 * jmin * inv_lo, np.where(pos, jmin / root, -np.inf))
    hi_up = np.minimum(r_up, widest_hi + c_up * ub)
    lo_lo = np.maximum(r_lo, widest_lo + c_lo * ub)
    lo_up, hi_lo = widest_lo, widest_hi
    if ctx.a_end == "free":  # the row is (0 - a_{N-2}) / ds: no tangent, the bounds of a_{N-2}
        c_up[-1] = c_lo[-1] = 0.0
        lo_up[-1] = lo_lo[-1] = -ub_a[-2] / ds[-1]
        hi_up[-1] = hi_lo[-1] = -lb_a[-2] / ds[-1]
    return c_up, lo_up, hi_up, c_lo, lo_lo, hi_lo


def _tangent_jerk_bounds(problem, ctx):
    _, lo_up, hi_up, _, lo_lo, hi_lo = tangent_jerk_rows(problem, ctx)
    return np.concatenate([lo_up, lo_lo]), np.concatenate([hi_up, hi_lo])


def _tangent_jerk_expressions(G) -> ca.SX:
    pj, b = G.pseudo_jerk(), G.b[:-1]  # one pseudo-jerk for both sides
    return ca.vertcat(pj + G.c_up * b, pj + G.c_lo * b)


#: ``slp``'s tangent jerk rows :math:`p_i + c_{up,i} b_i` and :math:`p_i + c_{lo,i} b_i` (parameters
#: ``c_up``, ``c_lo``; coefficients and bounds from the expansion point ``ctx.expansion``,
#: :func:`tangent_jerk_rows`): an inner approximation of the exact jerk rows, which is what a
#: returned profile is checked on (the expansion point is the solver's, not the profile's).
TANGENT_JERK = Block("tangent jerk", rows=_tangent_jerk_expressions, bounds=_tangent_jerk_bounds,
                     breach=lambda p, prof, c: _some(_exact_jerk_check(p, prof)), limit="j")

#: The pseudo-jerk penalty :math:`w_{smooth}\sum_i (a_{i+1}-a_i)^2/\Delta s_i` (the QP's, eq. 9).
PSEUDO_JERK_PENALTY = Block(
    "pseudo-jerk penalty", cost=lambda G: G.smoothness(),
    profile_cost=lambda p, prof, c: float(c.w_smooth) * float(np.sum(np.diff(prof.a) ** 2 / p.ds)))


def _linf_bounds(problem, ctx):
    m = problem.n - 1
    return (np.concatenate([np.full(m, -np.inf), np.zeros(m)]), np.concatenate([np.zeros(m), np.full(m, np.inf)]))


#: The L-infinity pseudo-jerk: :math:`-\psi \le (a_{i+1}-a_i)/\Delta s_i \le \psi`, cost
#: :math:`w_{smooth}\psi` (on a profile: :math:`\psi` at its smallest, the largest pseudo-jerk).
LINF_PSEUDO_JERK = Block(
    "L-infinity pseudo-jerk", rows=lambda G: ca.vertcat(G.pseudo_jerk() - G.psi, G.pseudo_jerk() + G.psi),
    bounds=_linf_bounds, cost=lambda G: G.w_smooth * G.psi,
    profile_cost=lambda p, prof, c: float(c.w_smooth) * float(np.max(np.abs(np.diff(prof.a)) / p.ds)))
#: :math:`\psi \ge 0` (implied by the rows above; a bound for the solver).
LINF_BOUND = Block("L-infinity bound", on="psi", at=0, bounds=lambda p, c: (0.0, np.inf))


#: :math:`b_i \ge 0` without a ceiling (a soft formulation's: its ceiling is a soft row).
NONNEGATIVE_SPEED = Block("b >= 0", on="b", bounds=lambda p, c: (0.0, np.inf))


def _slack_bound(name: str) -> Block:
    return Block(f"slack {name} >= 0", on=name, bounds=lambda p, c: (0.0, np.inf))


#: :math:`\sigma \ge 0` for each slack.
SLACK_BOUNDS = tuple(_slack_bound(k) for k in ("sv", "sa", "sj"))


def _linearised_rows_value(problem, profile, ctx):
    return np.diff(profile.a) * np.asarray(ctx.v_f, dtype=float)[:-1] / problem.ds


#: Soft linearised jerk: :math:`(j_{\min,i} - \sigma^j_i)\Delta s_i \le (a_{i+1}-a_i) v_{f,i}
#: \le (j_{\max,i} + \sigma^j_i)\Delta s_i`, cost :math:`w^j \sum_i \sigma^j_i` (on a profile: each
#: slack the row's violation, in m/s^3 at the reference speed).
SOFT_JERK = Block(
    "soft linearised jerk",
    rows=lambda G: ca.vertcat(G.jerk_linearized_rows() - G.sj * G.ds, G.jerk_linearized_rows() + G.sj * G.ds),
    bounds=lambda p, c: (np.concatenate([np.full(p.n - 1, -np.inf), p.j_min[:-1] * p.ds]),
                         np.concatenate([p.j_max[:-1] * p.ds, np.full(p.n - 1, np.inf)])),
    cost=lambda G: G.w_slack_j * ca.sum1(G.sj),
    profile_cost=lambda p, prof, c: float(c.w_slack[2]) * float(np.sum(np.maximum(np.maximum(
        _linearised_rows_value(p, prof, c) - p.j_max[:-1], p.j_min[:-1] - _linearised_rows_value(p, prof, c)), 0.0))))

#: Soft acceleration: :math:`a_{\min,i} - \sigma^a_i \le a_i \le a_{\max,i} + \sigma^a_i`, cost :math:`w^a \sum_i \sigma^a_i`.
SOFT_ACCELERATION = Block(
    "soft acceleration", rows=lambda G: ca.vertcat(G.a - G.sa, G.a + G.sa),
    bounds=lambda p, c: (np.concatenate([np.full(p.n, -np.inf), p.a_min]), np.concatenate([p.a_max, np.full(p.n, np.inf)])),
    cost=lambda G: G.w_slack_a * ca.sum1(G.sa),
    profile_cost=lambda p, prof, c: float(c.w_slack[1]) * float(np.sum(np.maximum(accel_excess(p, prof.a), 0.0))))

#: Soft speed ceiling in ``b``: :math:`b_i \le v_{ceiling,i}^2 + \sigma^v_i`, cost :math:`w^v \sum_i \sigma^v_i`.
SOFT_SPEED = Block(
    "soft speed ceiling", rows=lambda G: G.b - G.sv,
    bounds=lambda p, c: (-np.inf, np.asarray(c.ceiling, dtype=float) ** 2),
    cost=lambda G: G.w_slack_v * ca.sum1(G.sv),
    profile_cost=lambda p, prof, c: float(c.w_slack[0]) * float(np.sum(np.maximum(
        prof.b - np.asarray(c.ceiling, dtype=float) ** 2, 0.0))))


#: Below this ceiling (m/s) a point is a stop point of Autoware's smoother: its acceleration is fixed to 0.
STOP_V = 1e-3


def _stop_bounds(problem, ctx):
    lo, hi = np.full(problem.n, -np.inf), np.full(problem.n, np.inf)
    stop = np.asarray(ctx.ceiling, dtype=float) < STOP_V
    lo[stop] = hi[stop] = 0.0
    return lo, hi


#: Autoware's stop points: :math:`a_i = 0` where :math:`v_{ceiling,i} <` :data:`STOP_V`, nothing
#: elsewhere (its acceleration limits are soft rows); a boundary condition after it replaces it.
STOP_POINTS = Block("stop points", on="a", bounds=_stop_bounds)


def _mean_reference(ctx) -> np.ndarray:
    """:math:`(v_{f,i} + v_{f,i+1})/2`, shape (N-1,): Autoware's jerk reference over a segment."""
    v = np.asarray(ctx.v_f, dtype=float)
    return 0.5 * (v[:-1] + v[1:])


def _mean_jerk_rows(problem, profile, ctx) -> np.ndarray:
    return np.diff(profile.a) * _mean_reference(ctx)


#: Autoware's jerk cost :math:`w_{smooth} \sum_i ((a_{i+1}-a_i)\, \bar v_i)^2 / \Delta s_i`,
#: :math:`\bar v_i` the mean of the jerk-filtered speed over the segment (parameter ``v_mid``):
#: the linearised jerk squared, times :math:`\Delta s_i`.
MEAN_JERK_COST = Block(
    "jerk cost", cost=lambda G: G.w_smooth * ca.sum1((G.da * G.v_mid) ** 2 / G.ds),
    profile_cost=lambda p, prof, c: float(c.w_smooth) * float(np.sum(_mean_jerk_rows(p, prof, c) ** 2 / p.ds)))


#: Autoware's soft speed ceiling: :math:`0 \le b_i - \sigma^v_i \le v_{ceiling,i}^2` (``b`` may
#: dip below 0, by the slack), cost :math:`w^v \sum_i (\sigma^v_i)^2`.
QUADRATIC_SOFT_SPEED = Block(
    "soft speed ceiling (squared slack)", rows=lambda G: G.b - G.sv,
    bounds=lambda p, c: (0.0, np.asarray(c.ceiling, dtype=float) ** 2),
    cost=lambda G: G.w_slack_v * ca.sumsqr(G.sv),
    profile_cost=lambda p, prof, c: float(c.w_slack[0]) * float(np.sum(
        (prof.b - np.clip(prof.b, 0.0, np.asarray(c.ceiling, dtype=float) ** 2)) ** 2)))

#: Autoware's soft acceleration: :math:`a_{\min,i} \le a_i - \sigma^a_i \le a_{\max,i}`, cost
#: :math:`w^a \sum_i (\sigma^a_i)^2`.
QUADRATIC_SOFT_ACCELERATION = Block(
    "soft acceleration (squared slack)", rows=lambda G: G.a - G.sa, bounds=lambda p, c: (p.a_min, p.a_max),
    cost=lambda G: G.w_slack_a * ca.sumsqr(G.sa),
    profile_cost=lambda p, prof, c: float(c.w_slack[1]) * float(np.sum(
        (prof.a - np.clip(prof.a, p.a_min, p.a_max)) ** 2)))


def _mean_jerk_slack(problem, profile, ctx) -> np.ndarray:
    jr, ds = _mean_jerk_rows(problem, profile, ctx), problem.ds
    return (jr - np.clip(jr, problem.j_min[:-1] * ds, problem.j_max[:-1] * ds)) / ds


#: Autoware's soft jerk: :math:`j_{\min,i}\Delta s_i \le (a_{i+1}-a_i)\,\bar v_i - \sigma^j_i\Delta s_i
#: \le j_{\max,i}\Delta s_i` (:math:`\bar v` as in :data:`MEAN_JERK_COST`), cost :math:`w^j \sum_i (\sigma^j_i)^2`.
QUADRATIC_SOFT_JERK = Block(
    "soft jerk (squared slack)", rows=lambda G: G.da * G.v_mid - G.sj * G.ds,
    bounds=lambda p, c: (p.j_min[:-1] * p.ds, p.j_max[:-1] * p.ds),
    cost=lambda G: G.w_slack_j * ca.sumsqr(G.sj),
    profile_cost=lambda p, prof, c: float(c.w_slack[2]) * float(np.sum(_mean_jerk_slack(p, prof, c) ** 2)))


# ---------------------------------------------------------------------------- arrival times (nlp_time)
#: The time of a segment of constant acceleration multiplied out,
#: :math:`(t_{i+1} - t_i)(v_i + v_{i+1} + \sigma_i) - r_i = 0`: with :math:`r_i = 2\Delta s_i`,
#: :math:`\sigma_i = 0` the exact :math:`2\Delta s_i/(v_i + v_{i+1})` (nothing divides by a speed); with
#: :math:`r_i = 0`, :math:`\sigma_i = 1` a frozen segment at rest (its time 0, the row still regular).
SEGMENT_TIME = Block("segment time", rows=lambda G: G.dt * (G.v[:-1] + G.v[1:] + G.sigma) - G.r,
                     bounds=lambda p, c: (0.0, 0.0))

#: :math:`0 \le t_{i+1} - t_i \le \Delta t_{\max}` (``ctx.dt_max``): bounds every segment's mean speed
#: from below by :math:`2\Delta s_i/\Delta t_{\max}`, so that the plan does not rest before its horizon.
TIME_STEP = Block("time step", rows=lambda G: G.dt, bounds=lambda p, c: (0.0, c.dt_max))


def _tangent_bounds(problem, ctx):
    w = ctx.windows
    return -np.inf, np.where(np.isfinite(w.tangent), w.tangent_len, np.inf)


#: A yield window between grid points: :math:`v_i (c_i - t_i) \le \ell_i` (``windows.tangent``,
#: ``tangent_len``; free where no window needs it): the arrival time's tangent at :math:`s_i` stays
#: above the obstacle's line over the segment.
YIELD_TANGENT = Block("yield tangent", rows=lambda G: G.v[:-1] * (G.c - G.t[:-1]), bounds=_tangent_bounds)

#: The arrival time inside a segment, :math:`l_i \le t_i + \mu_i (t_{i+1} - t_i) \le u_i`
#: (``windows.pass_mu``, ``pass_l``, ``pass_u``): a pass (:math:`\mu = \sqrt\theta`), or the end of a yield
#: window inside the segment; free where neither is.
WINDOW_INTERPOLATION = Block("window interpolation", rows=lambda G: G.t[:-1] + G.mu * G.dt,
                             bounds=lambda p, c: (c.windows.pass_l, c.windows.pass_u))

#: The arrival times' bounds of a branch, ``windows.lb_t <= t <= windows.ub_t`` (:math:`t_0 = 0`,
#: a yield's earliest arrivals).
ARRIVAL_WINDOWS = Block("arrival windows", on="t", bounds=lambda p, c: (c.windows.lb_t, c.windows.ub_t))


def _some(*found: Breach | None) -> list[Breach]:
    return [x for x in found if x is not None]


#: The order of the checks in a verdict's message (the first is the one named).
CHECK_ORDER = ("initial speed v0", "initial acceleration a0", "dynamics b' = 2a", "dynamics in speed",
               "terminal condition a = 0", "speed ceiling", "acceleration limit", "exact jerk limit",
               "LP's linearised jerk row")


# ---------------------------------------------------------------------------- transcription
@dataclass(frozen=True)
class Crossing:
    """Rows (or bounds) of one block whose lower side is above the upper one: a proof that the
    model has no feasible point (:meth:`Model.crossing`)."""

    block: str
    kind: str      # "rows" (of g) or "bounds" (of x)
    row: int       # the block's row (its element, for a block on one variable)
    s: float       # where (m): the first grid point the row involves
    lower: float
    upper: float
    why: str       # the block's own explanation, or the two numbers

    def describe(self) -> str:
        return f"the {self.kind} of block '{self.block}' cannot hold at s = {self.s:g} m: {self.why}"


class CrossedBounds(JerkplanError):
    """:meth:`Model.numbers` of a problem on which some block's lower bound is above its upper
    one (beyond :data:`CROSSING_RTOL`): no point meets them, and every solver refuses such a
    program. A formulation turns it into the status ``infeasible``, ``"pre-check: ..."``
    (:meth:`formulations.base.Formulation._verified`); a direct caller gets this one-line error."""

    def __init__(self, crossing: Crossing, model: "Model"):
        self.crossing, self.model = crossing, model
        super().__init__(crossing.describe())


@dataclass(frozen=True)
class Transcription:
    """A :class:`Model` on ``n`` grid points: ``x, p, f, g`` and where each block's rows went."""

    n: int
    grid: SymbolicGrid
    x: ca.SX
    p: ca.SX
    f: ca.SX
    g: ca.SX
    # per block: its number of rows, (rows into x: block row index, x index), (into g: same); each
    # index a slice where it is a contiguous run
    targets: tuple[tuple[int, Any, Any, Any, Any], ...]
    names: tuple[str, ...]
    plan: tuple = ()
    nx: int = 0
    ng: int = 0
    offsets: tuple[tuple[str, int, int], ...] = ()  # per unknown: (name, first index in x, size)

    def rows_of(self, name: str) -> np.ndarray:
        """Indices into ``g`` of the rows of the block ``name`` (e.g. the equalities of a baseline)."""
        rows = [t[4] for t, b in zip(self.targets, self.names) if b == name]
        return np.concatenate([np.arange(r.start, r.stop) if isinstance(r, slice) else r for r in rows]
                              or [np.zeros(0, int)])


@dataclass(frozen=True)
class Model:
    r"""A formulation as data: unknowns, parameters, objective and blocks (module docstring).

    Parameters
    ----------
    unknowns : tuple of str
        Grid variables that are unknowns, in the order of ``x``: from ``"b"``, ``"a"``, ``"v"``,
        ``"psi"`` and the slacks ``"sv"``, ``"sa"``, ``"sj"``.
    blocks : tuple of Block
    params : tuple of str
        Grid parameters in the order of ``p``: from ``"ds"``, ``"v_f"``, ``"v_mid"`` (the mean of
        ``v_f`` over each segment), ``"w"``, ``"w_smooth"``, ``"w_slack_v"``, ``"w_slack_a"``,
        ``"w_slack_j"``, the time blocks' ``"r"``, ``"sigma"``, ``"c"``, ``"mu"`` and the tangent
        coefficients ``"c_up"``, ``"c_lo"``.
    objective : callable, optional
        ``G -> SX``; default the progress :math:`-\sum_i w_i b_i`. The blocks' costs are added.
    """

    unknowns: tuple[str, ...]
    blocks: tuple[Block, ...]
    params: tuple[str, ...] = ("ds", "w")
    objective: Callable[[SymbolicGrid], ca.SX] = field(default=lambda G: G.progress())
    _cache: dict = field(default_factory=dict, compare=False, hash=False, repr=False)

    @property
    def hard(self) -> frozenset:
        """The hard limits its blocks pose (``"ceiling"``, ``"a"``, ``"j"``)."""
        return frozenset(b.limit for b in self.blocks if b.limit)

    def unpack(self, x: np.ndarray, n: int) -> dict[str, np.ndarray]:
        """The unknowns' values in a solution ``x`` on ``n`` points, by name (views of ``x``)."""
        out, k = {}, 0
        for u in self.unknowns:
            size = {"psi": 1, "sj": n - 1}.get(u, n)
            out[u], k = x[k:k + size], k + size
        return out

    def transcribe(self, n: int) -> Transcription:
        """``(x, p, f, g)`` on ``n`` points and the blocks' row targets (cached per ``n``)."""
        if n in self._cache:
            return self._cache[n]
        G = ModelGrid(n)
        sizes = {"b": n, "a": n, "v": n, "t": n, "psi": 1, "sv": n, "sa": n, "sj": n - 1}
        offset, k = {}, 0
        for u in self.unknowns:
            offset[u], k = k, k + sizes[u]
        x = ca.vertcat(*(getattr(G, u) for u in self.unknowns))
        old, new = [], []  # the elimination of the grid variables that are not unknowns
        if "a" not in offset:
            old.append(G.a), new.append(G.accel_of_b)
        if "b" not in offset and "v" in offset:
            old.append(G.b), new.append(lambda: G.v**2)

        def sub(e: ca.SX) -> ca.SX:
            # each call its own expressions of the eliminated variables, as a hand-written form
            # substitutes per expression: a node shared by f and g would sum the Lagrangian's
            # second derivatives in another order (a last-bit difference for Ipopt)
            return ca.substitute([e], old, [make() for make in new])[0] if old else e

        rows: list[ca.SX] = []
        keyed: dict[tuple[str, int], int] = {}
        targets = []
        for block in self.blocks:
            kx, ix, kg, ig, size = [], [], [], [], 0
            if block.on is not None:
                var = block.on
                idx = np.atleast_1d(np.arange(sizes[var])[slice(None) if block.at is None else block.at])
                expr, size = (None if var in offset else sub(getattr(G, var))), idx.size
                for j, i in enumerate(idx):
                    if expr is None:
                        kx.append(j), ix.append(offset[var] + int(i))
                    elif not expr[int(i)].is_constant():  # a constant (a_{N-1} = 0 eliminated): no row
                        if (var, int(i)) not in keyed:
                            keyed[(var, int(i))] = len(rows)
                            rows.append(expr[int(i)])
                        kg.append(j), ig.append(keyed[(var, int(i))])
            elif block.rows is not None and not (block.defines_a and "a" not in offset):
                e = sub(block.rows(G))
                size = e.shape[0]
                kg, ig = list(range(e.shape[0])), list(range(len(rows), len(rows) + e.shape[0]))
                rows.extend(ca.vertsplit(e))
            targets.append((size, *(_as_index(t) for t in (kx, ix, kg, ig))))
        # what numbers() does per block: (block index, into g?, block rows, targets), the empty left out
        plan = tuple((j, into_g, k, i) for j, (_, kx, ix, kg, ig) in enumerate(targets)
                     for into_g, k, i in ((False, kx, ix), (True, kg, ig)) if not _empty(k))
        f = self.objective(G)
        for block in self.blocks:
            if block.cost is not None:
                f = f + block.cost(G)
        f = sub(f)
        g = ca.vertcat(*rows) if rows else ca.SX(0, 1)
        p = ca.vertcat(*(getattr(G, name) for name in self.params))
        free = {str(s) for s in ca.symvar(ca.vertcat(f, g))} - {str(s) for s in ca.symvar(ca.vertcat(x, p))}
        if free:
            raise ValueError(f"the model uses symbols that are neither unknowns nor parameters: {sorted(free)[:3]}")
        out = Transcription(n, G, x, p, f, g, tuple(targets), tuple(b.name for b in self.blocks), plan,
                            x.shape[0], g.shape[0], tuple((u, offset[u], sizes[u]) for u in self.unknowns))
        self._cache[n] = out
        return out

    def numbers(self, problem: "Problem", ctx: Numbers) -> tuple[np.ndarray, ...]:
        """``(p, lbx, ubx, lbg, ubg)`` of ``problem`` for the transcription on ``problem.n`` points:
        each block's bounds where its rows went, in block order (a later block replaces an earlier
        one's bounds on the same element); unbounded where no block bounds.

        Raises :class:`CrossedBounds` where a lower bound is above its upper one beyond round-off
        (:meth:`crossing`, which closes the round-off ones in place)."""
        t = self.transcribe(problem.n)
        lbx, ubx = np.full(t.nx, -np.inf), np.full(t.nx, np.inf)
        lbg, ubg = np.full(t.ng, -np.inf), np.full(t.ng, np.inf)
        given: dict[int, Any] = {}
        for j, into_g, k, i in t.plan:
            if j not in given:
                bounds = self.blocks[j].bounds
                given[j] = None if bounds is None else bounds(problem, ctx)
            if given[j] is None:  # no bounds, or none for these numbers (a free terminal acceleration)
                continue
            for z, target in zip(given[j], (lbg, ubg) if into_g else (lbx, ubx)):
                z = np.asarray(z, dtype=float)
                target[i] = z if z.ndim == 0 else z[k]  # a scalar holds for every row
        pval = np.concatenate([np.asarray(_param_value(name, problem, ctx), dtype=float) for name in self.params])
        crossed = self.crossing(problem, ctx, lbx, ubx, lbg, ubg)
        if crossed is not None:
            raise CrossedBounds(crossed, self)
        return pval, lbx, ubx, lbg, ubg

    def crossing(self, problem: "Problem", ctx: Numbers, lbx: np.ndarray, ubx: np.ndarray, lbg: np.ndarray,
                 ubg: np.ndarray) -> Crossing | None:
        r"""The first row, then bound, whose lower side is above its upper one, or ``None``.

        A crossing :math:`lo - hi \le` :data:`CROSSING_RTOL` :math:`\max(1, |lo|, |hi|)` is round-off
        of the blocks' arithmetic: both sides are set to their mean, in place (CasADi's solvers
        refuse any ``lbg > ubg``). A larger one proves that no point meets the block's rows; it is
        named by the block whose bounds the row holds (the later block where two bound one
        element), the row's place (the first grid point its expression involves) and the block's
        :attr:`Block.explain` (e.g. the LP's first jerk row, which ``a0`` far below the next
        point's ``a_min`` crosses at a low speed).
        """
        for into_g, lo, hi in ((True, lbg, ubg), (False, lbx, ubx)):
            if not (lo > hi).any():  # the common case: one comparison per side
                continue
            gap = lo - hi
            scale = CROSSING_RTOL * np.maximum(1.0, np.maximum(np.abs(lo), np.abs(hi)))
            tiny = (gap > 0) & (gap <= scale)
            if tiny.any():
                lo[tiny] = hi[tiny] = 0.5 * (lo[tiny] + hi[tiny])
            bad = np.flatnonzero(gap > scale)
            if bad.size:
                return self._crossing_at(problem, ctx, self.transcribe(problem.n), into_g, int(bad[0]),
                                         float(lo[bad[0]]), float(hi[bad[0]]))
        return None

    def _crossing_at(self, problem, ctx, t: Transcription, into_g: bool, r: int, lo: float, hi: float) -> Crossing:
        """The :class:`Crossing` of row ``r`` of ``g`` (``into_g``) or element ``r`` of ``x``."""
        j, k = len(self.blocks) - 1, r
        for j, plan_g, rows, targets in reversed(t.plan):  # the last block that set it (numbers' order)
            bounds = self.blocks[j].bounds
            if plan_g != into_g or bounds is None or bounds(problem, ctx) is None:
                continue
            hit = np.flatnonzero(np.arange(t.ng if into_g else t.nx)[targets] == r)
            if hit.size:
                k = int(np.arange(t.targets[j][0])[rows][hit[0]])
                break
        # the first grid point the row (or element) involves: its columns' elements of the unknowns
        cols = np.asarray(ca.jacobian(t.g[r], t.x).sparsity().get_col()) if into_g else np.array([r])
        points = [c - first for c in cols for _, first, size in t.offsets if first <= c < first + size and size > 1]
        s = float(problem.s[min(points)]) if points else float(problem.s[0])
        block = self.blocks[j]
        why = block.explain(problem, ctx, k, lo, hi) if block.explain is not None else \
            f"lower {lo:.6g} > upper {hi:.6g}"
        return Crossing(block.name, "rows" if into_g else "bounds", k, s, lo, hi, why)

    def breaches(self, problem: "Problem", profile: "Profile", ctx: Numbers) -> list[Breach]:
        """Every block's check that ``profile`` fails, in :data:`CHECK_ORDER` (empty: it passes)."""
        if not (np.all(np.isfinite(profile.b)) and np.all(np.isfinite(profile.a))):
            return [Breach("finite profile", math.nan, "", float(problem.s[0]), 0.0)]
        found = [x for block in self.blocks if block.breach is not None for x in block.breach(problem, profile, ctx)]
        rank = {w: k for k, w in enumerate(CHECK_ORDER)}
        return sorted(found, key=lambda x: rank.get(x.what, len(rank)))

    def profile_objective(self, problem: "Problem", profile: "Profile", ctx: Numbers) -> float:
        """The objective on a returned profile: :math:`-\\sum_i w_i b_i` plus every block's cost
        at its smallest for the profile (e.g. :math:`\\psi` = the largest pseudo-jerk)."""
        f = -float(np.asarray(ctx.weights, dtype=float) @ profile.b)
        return f + sum(b.profile_cost(problem, profile, ctx) for b in self.blocks if b.profile_cost is not None)


def _param_value(name: str, problem: "Problem", ctx: Numbers) -> Any:
    """The numbers of the grid parameter ``name`` (:attr:`Model.params`) for ``problem``."""
    if name == "ds":
        return problem.ds
    if name in ("w", "v_f"):
        return ctx.weights if name == "w" else ctx.v_f
    if name == "w_smooth":
        return [float(ctx.w_smooth)]
    if name.startswith("w_slack_"):
        k = "vaj".index(name[-1])
        return ctx.w_slack[k:k + 1]
    if name == "v_mid":
        return _mean_reference(ctx)
    if name in ("c_up", "c_lo"):
        c_up, _, _, c_lo, _, _ = tangent_jerk_rows(problem, ctx)
        return c_up if name == "c_up" else c_lo
    w = ctx.windows  # the time blocks' numbers of one branch
    if name == "r":  # a frozen segment (at rest, beyond the horizon) has r = 0, sigma = 1
        return np.where(w.frozen, 0.0, 2.0 * problem.ds)
    if name == "sigma":
        return w.frozen.astype(float)
    if name == "c":
        return np.where(np.isfinite(w.tangent), w.tangent, 0.0)
    if name == "mu":
        return w.pass_mu
    raise ValueError(f"unknown model parameter {name!r}")


def _as_index(t: list) -> slice | np.ndarray:
    """``t`` as a slice where it is a contiguous run (the common case: numbers() then copies views)."""
    a = np.asarray(t, dtype=int)
    if a.size and np.array_equal(a, np.arange(a[0], a[0] + a.size)):
        return slice(int(a[0]), int(a[0]) + a.size)
    return a


def _empty(index: slice | np.ndarray) -> bool:
    return (index.stop - index.start == 0) if isinstance(index, slice) else index.size == 0


def accel_of_b(problem: "Problem", b: np.ndarray, a_end: str = "zero") -> np.ndarray:
    r"""``a`` from ``b`` through the dynamics, :math:`a_i = (b_{i+1} - b_i) / (2 \Delta s_i)`:
    :meth:`SymbolicGrid.accel_of_b`, the definition the eliminated models are transcribed with, in
    numpy (bit for bit the same, ``tests/test_model.py``; a CasADi call costs 118 us here against
    9 us, paid once per LP solve and once per sequential LP).

    ``a_{N-1}`` is 0 (``a_end="zero"``) or, free, the last segment's acceleration within the
    last point's limits (no jerk over the last segment where the limits allow it).
    """
    b = np.asarray(b, dtype=float)
    a = np.concatenate([np.diff(b) / (2.0 * problem.ds), [0.0]])
    if a_end == "free":
        a[-1] = min(max(a[-2], problem.a_min[-1]), problem.a_max[-1])
    return a
