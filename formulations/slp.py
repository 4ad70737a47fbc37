r"""``slp``: the exact NLP (eq. 5) by a sequence of conservative LPs (issue 14, part 1).

The exact jerk row of eq. 5 is, with the pseudo-jerk :math:`p_i = (a_{i+1} - a_i)/\Delta s_i`
(a linear function of ``b`` once :math:`a_i = (b_{i+1} - b_i)/(2\Delta s_i)` is substituted, as
in :mod:`formulations.lp`),

.. math::

    j_{\min,i} \le p_i \sqrt{b_i} \le j_{\max,i}, \qquad j_{\min,i} < 0 < j_{\max,i}.

Where :math:`b_i > 0` it reads :math:`p_i \le j_{\max,i}\, b_i^{-1/2}` and
:math:`p_i \ge j_{\min,i}\, b_i^{-1/2}` (where :math:`b_i = 0` the row vanishes and binds
nothing). :math:`\varphi(b) = b^{-1/2}` is **convex** on :math:`b > 0`, so each of the two sides
is the region under a convex function (or over a concave one): not convex, but its tangent is
a global *under*-estimator, :math:`\varphi(b) \ge \varphi(\bar b) + \varphi'(\bar b)(b - \bar b)
= \tfrac32 \bar b^{-1/2} - \tfrac12 \bar b^{-3/2} b` for every :math:`b > 0` and every expansion
point :math:`\bar b > 0`. Hence the linear rows

.. math::

    p_i + \tfrac12 j_{\max,i}\, \bar b_i^{-3/2}\, b_i \le \tfrac32 j_{\max,i}\, \bar b_i^{-1/2},
    \qquad
    p_i + \tfrac12 j_{\min,i}\, \underline b_i^{-3/2}\, b_i \ge \tfrac32 j_{\min,i}\, \underline b_i^{-1/2}

**imply the exact ones**: for :math:`b_i > 0`, :math:`p_i \le j_{\max}(\tfrac32 \bar b^{-1/2} -
\tfrac12 \bar b^{-3/2} b_i) \le j_{\max} b_i^{-1/2}` (multiply the tangent inequality by
:math:`j_{\max} > 0`), so :math:`p_i\sqrt{b_i} \le j_{\max}`; the lower side likewise with
:math:`j_{\min} < 0`, which turns the tangent's under-estimate into an over-estimate; for
:math:`b_i = 0` the exact row holds trivially. This is inner approximation without any trust
region (the tangent of the concave :math:`\sqrt{\cdot}` of COPP, written for :math:`1/\sqrt{\cdot}`):
**every feasible point of every LP of the sequence satisfies the exact jerk limits**, and the
speed and acceleration rows are the exact ones (:math:`0 \le b \le \hat v_{\max}^2`, the
acceleration bounds, the dynamics substituted), so every iterate is feasible for eq. 5 with the
obstacle-filtered ceiling :math:`\hat v_{\max}` that :mod:`formulations.nlp` uses.

Where :math:`b_i` is fixed (``b_0 = v_0^2``, or a zero ceiling) the row is linear already: the exact
bounds :math:`j/\sqrt{b_i}` on :math:`p_i` (none where :math:`b_i = 0`).

**The sequence.** LP 0 is the filtered LP (:mod:`formulations.lp`: ceiling and jerk reference
:math:`v_f`) posed in this program's rows (tangent coefficients 0, the pseudo-jerk row written
twice, each copy bounded on one side), so its solution :math:`b^{(0)}` is the filtered LP's
(feasible for eq. 5, since :math:`v_f \le \hat v_{\max}`) and its basis starts the sequence. Then
linearise at :math:`\bar b = \underline b = b^{(k)}`, lift the ceiling to :math:`\hat v_{\max}`,
solve the LP for :math:`b^{(k+1)}`, repeat. At :math:`\bar b_i = b^{(k)}_i` the tangent row at the
current iterate is the exact row itself, which the iterate satisfies; so :math:`b^{(k)}` is
feasible for LP :math:`k+1` and the objective never increases (the convex-concave procedure; a
fixed point is a KKT point of eq. 5, which is non-convex: a *local* optimum, see below). Where
:math:`b^{(k)}_i` is small (below ``b_floor``, default (0.1 m/s)^2) the expansion point is raised to
:math:`\bar b_i = \max(b^{(k)}_i, \min(b_{floor}, (j_{\max,i}/p^{(k)}_i)^2))` (the last term only
where :math:`p^{(k)}_i > 0`; the lower side alike with :math:`j_{\min}`). That keeps the iterate
feasible: at :math:`b^{(k)}_i \le \bar b_i` the row reads :math:`p^{(k)}_i \le j_{\max}\bar
b_i^{-1/2}(\tfrac32 - \tfrac12 b^{(k)}_i/\bar b_i)`, whose right side is at least
:math:`j_{\max}\bar b_i^{-1/2}`, which is :math:`\ge p^{(k)}_i` because :math:`\bar b_i \le
(j_{\max}/p^{(k)}_i)^2` (trivially where :math:`p^{(k)}_i \le 0`); and the coefficients
:math:`\bar b^{-3/2}` stay bounded (a vehicle at rest would otherwise give an infinite one).
Each LP is re-solved warm from the last optimal basis (``banded_simplex``: only the tangent
coefficients and the bounds change, written in place; the rows stay within three columns, so its
banded factorisation applies; ``highspy``: the same model, ``changeCoeff``; ``banded_ipm``: each LP
a cold interior-point solve, whose ~15-45 iterations barely grow with N where a simplex's pivots
grow like N on a fixed road, each O(N); its tangent rows are tightened from LP 1 on, see below). It stops when an
iteration improves the objective by less than ``rtol`` (relative; default 1e-9) or after
``max_lps`` (default 30) LPs. Near an optimum at which the active rows fix ``b`` (a vertex, as
the bang-bang profiles here are), the tangent rows are Newton's linearisation of the active
jerk rows: on the built-ins LP 1 needs ~20-200 pivots from LP 0's basis, the later ones 0-4 (the
basis stays, the vertex moves), and the objective's gap to Ipopt falls like 1e-3, 1e-6, 1e-10.

**The stop rule** (``stop``). ``"gain"``: only the rule above, so the last LP is always one that
confirms convergence by improving less than ``rtol``. ``"newton"`` (the default) also stops after LP
:math:`k` when LPs :math:`k-1` and :math:`k` both kept the basis (0 pivots: Newton's method on a
fixed active set, :math:`e_{k+1} \approx C e_k^2` for the objective's error), the gains
:math:`g_k = f_{k-1} - f_k` shrink superlinearly (:math:`r = g_k / g_{k-1} \le 0.01`) and the next
gain this predicts, :math:`g_{k+1} \approx g_k^3 / g_{k-1}^2 = g_k r^2`, is below a tenth of the
``rtol`` threshold. That saves the confirming LP (a warm re-solve and a re-linearisation, ~0.1 ms at
N = 300) where the rate is evidently quadratic; every iterate is exact-feasible either way. Measured
(212 solved problems: the built-ins and 300 of ``tests/test_slp.py``'s random ones): it stops one
LP earlier on 89, and its objective is at most 5.7e-11 (relative) above the ``"gain"`` rule's
(``normal``: predicted 1.7e-11, the confirming LP's actual gain 5.7e-11).

Optional trust region (``trust_region``, m^2/s^2, default ``inf``: none): :math:`|b_i - b^{(k)}_i|
\le \Delta` at every free point. It is not needed for feasibility (the tangent rows hold
globally) and, measured on ``normal``, ``stop`` and ``wait``, it does not help: the same optimum,
about the same pivots with a radius of 1-5, and 7-20 LPs instead of 4-7 with 0.2.

**Acceptance, and an honest stop.** Each iterate is checked on the exact rows (the arithmetic
of :mod:`problems.metrics`, :meth:`Linearisation.excess_rows`) and accepted where its exact-jerk
excess is at most :meth:`Linearisation.accept_tol`, :math:`\max(\epsilon_J,\ 4u\, v_i T_i(b))`,
``EXACT_TOL`` :math:`= \epsilon_J = 10^{-9}` m/s^3 or the arithmetic's floor: :math:`T_i(b) =
\sum_k |A_{ik}| b_k \approx 2 b / \Delta s^2` is the size of the pseudo-jerk's terms, so rounding
``b`` to doubles alone moves an active row's jerk by :math:`u\, v_i T_i` (:math:`u = 2^{-53}`), a
solver's evaluation of it by :math:`3u\, v_i T_i` more: 1.2e-8 m/s^3 at 5 m/s on 3 mm segments
(N = 10 000 on the 30 m road), 1e-9 at 1 cm; the verdict's bar is 1e-6. A solver's point lies
beyond a row it calls held by up to its tolerance (1e-9 on :math:`p_i` for both simplexes) and what
it does to ``x`` afterwards: ``banded_simplex`` snaps a coordinate within :math:`10^{-12}(1 +
\max|x|)` of a bound onto it, which where the ceiling steps (a basic ``b_i`` at the ceiling) moves
the rows by :math:`2 \cdot 10^{-12}(1+\max|x|)/\Delta s^2`: LP 1 on the 30 m road missed by 1.4e-9
(N = 1000) and 1.5e-7 m/s^3 (N = 3000). So an LP whose point misses is solved again (warm) with
the rows it missed, and the two neighbours each side (the rows of the same ``b``), tightened by the
solver's margin :math:`\mu_i` (:func:`solver_margin`), which covers exactly that; tightened rows stay
so for the later LPs (at most ``MAX_RETRIES`` re-solves per LP). ``banded_ipm``'s point is interior
but holds active rows only to its tolerance, so all its tangent rows are tightened from LP 1 on
(measured on the built-ins: 1.5e-9 to 8.9e-9 relative of objective against the simplex's, exact
jerk violations 0). A row tightened by :math:`\mu_i` that the solver calls held implies the exact
row in exact arithmetic at the returned ``b``; the iterate :math:`b^{(k)}` may then miss LP k+1's
tightened rows by :math:`\mu_i`, which the warm simplex repairs, and the objective may rise by that
much (it is no longer a strict descent, which the gain test reads as convergence).

An LP whose point still misses is **not convergence**: the sequence stops at the last accepted
iterate, ``extras["converged"]`` is False, ``extras["stopped"]`` is ``"rejected"`` and the
message says which LP missed the exact jerk, by how much, where, and whose plan is returned. The
status stays ``solved`` (the plan is an accepted, exact-feasible iterate, which the verdict checks
again), as after ``max_lps`` (``"max_lps"``) or an LP that the solver fails after LP 0
(``"lp_failed"``: with tightened rows the last iterate may miss the LP by its margin, so that is
no longer only a solver's failure). ``stopped`` is ``"gain"`` or ``"newton"`` when converged; the
bench's rows carry the message of a solved, unconverged plan in their note. Only LP 0, the
filtered LP's own point, is taken unchecked: on grids with sub-millimetre segments the round-off
of ``b`` alone makes the exact jerk of any solver's point (the LP's, Ipopt's) miss by 1e-8 to 1e-4
m/s^3; the verdict judges it when the sequence keeps it.

What it does not do: it is a local method. From the filtered LP it ends at Ipopt's objective
(started from the same LP) to ~3e-10 on the built-ins, but on 4 of 277 random feasible problems
(``tests/test_slp.py``'s generator, seed 2026) at a different, worse KKT point, 0.014 % to 1.8 %
above Ipopt's. Where LP 0 is infeasible (the filtered LP is more conservative than eq. 5) there
is no start: the status is ``failed`` (not ``infeasible``, which only the braking envelope, the
jerk filter's verdict, proves). With ``a_end="free"`` the last row binds nothing and
``a_{N-1}`` is chosen afterwards, as in the filtered LP (no jerk over the last segment where the
last point's acceleration limits allow it).

``extras``: ``iterations`` (LPs after LP 0), ``objectives`` (LP 0's and each accepted iterate's
objective, on this formulation's weights), ``lp_objective`` (LP 0's), ``improvement``
(relative, LP 0 to the end), ``converged``, ``stopped`` (why: ``"gain"``, ``"newton"``,
``"max_lps"``, ``"rejected"``, ``"lp_failed"``), ``pivots`` (simplex pivots or interior-point
iterations per LP, re-solves included, LP 0 first), ``retried`` (the LPs solved again with rows
tightened), ``tightened_rows`` (how many, at the end), ``iterates_b`` (each accepted iterate's
``b``, LP 0's first), and the filters' times.
"""

from __future__ import annotations

import math
import time
from typing import Any, Mapping

import numpy as np

from problems.errors import ProblemError
from problems.model import (ACCELERATION, INITIAL_ACCELERATION, J_TOL, TANGENT_JERK, TERMINAL_ACCELERATION, Model,
                            accel_of_b, dynamics, initial_speed, pseudo_jerk_bounds, speed_ceiling)
from problems.obstacle_filter import ObstacleFilterResult
from problems.problem import Problem

from .banded_ipm import BandedIPMProgram
from .banded_simplex import BandedSimplexProgram
from .base import Formulation, clip_to_bounds, objective_weights, register, state_bounds, timed_braking_check
from .highs_direct import HighsDirectProgram
from .lp import prefilter
from .result import FAILED, INFEASIBLE, SOLVED, Result, make_result
from .solvers import SolverSpec

#: Largest exact-jerk excess (m/s^3) an accepted iterate may have where the grid's arithmetic
#: resolves it (:meth:`Linearisation.accept_tol`: beyond that floor, ``max(EXACT_TOL, floor)``); the
#: tests hold the returned plans to it.
EXACT_TOL = 1e-9
#: The unit round-off of a double, 2^-53: rounding to nearest moves a number x by at most u |x|.
UNIT_ROUNDOFF = 2.0**-53
#: ``banded_ipm``'s gap_tol in the sequence (its own default 1e-8): on the 30 m road with N = 7000 and
#: 10 000 points its dual bound stalls at a relative 5e-8 and 1.2e-7 on the tangent LPs ("no usable Newton
#: direction left"), though the iterates converge; certified to 1e-6, the sequence's final objective is
#: the one with 1e-8 to 1e-9 where both are certified (N = 1000, 3000).
IPM_GAP_TOL = 1e-6
#: Re-solves of one LP with the rows its point missed tightened by the solver's margin
#: (:func:`solver_margin`) before the sequence stops there.
MAX_RETRIES = 2

class _TangentSimplex(BandedSimplexProgram):
    """``banded_simplex`` for the sequence: a new linearisation changes only the tangent
    coefficients (one nonzero per tangent row, on the column of ``b_i``), which are written into
    the kept coefficient table in place instead of evaluating the CasADi data and allocating the
    workspace again (0.27 of 0.30 ms per LP at N = 300). The basis is kept either way."""

    def set_layout(self, n: int) -> None:
        """Where the tangent coefficients sit: rows ``N-1 + i`` and ``2(N-1) + i`` (i < N-1),
        column ``i``; the parameter tail ``[c_up, c_lo]`` holds their values."""
        m = n - 1
        trow = np.concatenate([np.arange(m, 2 * m), np.arange(2 * m, 3 * m)])
        self._tflat = 3 * trow + np.concatenate([np.arange(m), np.arange(m)]) - self._start[trow]  # in coef (m, 3)
        self._tail = 2 * m

    def _evaluate(self, p: np.ndarray) -> None:
        head, tail = p[:-self._tail], p[-self._tail:]
        if self._p_key is not None and head.tobytes() == self._p_key[:head.nbytes]:
            self._ws["coef"].reshape(-1)[self._tflat] = self._base + tail
            self._p_key = p.tobytes()  # (p: a float array, from solve())
            return
        super()._evaluate(p)
        self._base = self._ws["coef"].reshape(-1)[self._tflat] - tail


class _TangentHighs(HighsDirectProgram):
    """``highspy`` for the sequence: a new linearisation changes matrix entries, which
    ``changeCoeff`` updates in the kept model (``HighsDirectProgram`` would pass a new model and
    lose the basis)."""

    def set_layout(self, n: int) -> None:
        rows = np.asarray(self.data.A_sparsity.row(), dtype=np.int64)
        cols = np.repeat(np.arange(self.n_x), np.diff(np.asarray(self.data.A_sparsity.colind())))
        self._entries = (rows, cols)

    def solve(self, p, lbg, ubg, lbx, ubx, x0=None, warm=False):
        if self._a_values is not None and self._p is not None and not np.array_equal(p, self._p):
            a_values = self.data(p).a_values
            rows, cols = self._entries
            for k in np.nonzero(a_values != self._a_values)[0]:
                self.highs.changeCoeff(int(rows[k]), int(cols[k]), float(a_values[k]))
            self._a_values = a_values
        return super().solve(p, lbg, ubg, lbx, ubx, x0=x0, warm=warm)


class _TangentIPM(BandedIPMProgram):
    """``banded_ipm`` for the sequence: each LP is a cold interior-point solve (an IPM starts inside;
    its ~20-30 iterations barely grow with N, each O(N)), the tangent coefficients written into
    the kept coefficient table in place as for ``banded_simplex``. Its point is interior but holds
    the active rows only to its tolerance, so every tangent row is tightened by :func:`solver_margin`
    from the first LP on (``boxed = False``: the sides no tangent sets are left infinite, since its
    tolerance is relative to the largest finite bound and the acceleration bounds' implied
    ``(a_max - a_min) / ds`` would inflate it 100-fold on fine grids)."""

    boxed = False

    def set_layout(self, n: int) -> None:
        """Where the tangent coefficients sit in ``_coef`` (n_g, 3): rows ``N-1 + i`` and ``2(N-1) + i``,
        the slot of column ``i`` in the row's window."""
        m = n - 1
        self._trow = np.concatenate([np.arange(m, 2 * m), np.arange(2 * m, 3 * m)])
        self._tslot = np.concatenate([np.arange(m), np.arange(m)]) - self._first[self._trow]
        self._tail = 2 * m
        self._base = None

    def _evaluate(self, p: np.ndarray) -> None:
        tail = self._tail
        if self._base is not None and np.array_equal(p[:-tail], self._p[:-tail]):
            self._coef[self._trow, self._tslot] = self._base + p[-tail:]
            self._p = np.array(p, dtype=float)
            self._generation += 1  # the workspace copies the new coefficients
            return
        super()._evaluate(p)
        self._base = self._coef[self._trow, self._tslot] - p[-tail:]


_PROGRAMS = {"banded_simplex": _TangentSimplex, "highspy": _TangentHighs, "banded_ipm": _TangentIPM}


def solver_margin(program, lin: "Linearisation", c_up: np.ndarray, c_lo: np.ndarray, lbx: np.ndarray,
                  ubx: np.ndarray, lbg: np.ndarray, ubg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r"""How far (in the rows' unit, the pseudo-jerk's 1/s^2) a solver's point may lie
    beyond a tangent row it reports as held: ``(mu_up, mu_lo)``, shape (N-1,) each.

    With :math:`T_i = \sum_k |A_{ik}|\, \hat b_k` the row's terms at the ceiling :math:`\hat b =
    \hat v^2` (:meth:`Linearisation.terms`, the tangent coefficient's term :math:`|c_i| \hat b_i`
    included), a row the solver holds to its tolerance ``tol`` is held in exact arithmetic to

    .. math::

        \mu_i = tol + \delta_x \sum_k |A_{ik}| + 4u\, T_i,

    ``4u T_i`` the rounding of the solver's and the check's evaluation of it (three products and
    two sums, :math:`\gamma_3 \le 3.01 u`, and one more rounding of the result), :math:`\delta_x`
    how far the solver moves a coordinate after its solve. ``banded_simplex``: ``tol`` its absolute
    row tolerance (1e-9), :math:`\delta_x = 10^{-12}(1 + \max_k |x_k|)`, its snap of a coordinate
    that lies that close to a bound onto it (a basic ``b_i`` where the ceiling steps, 1e-11 of
    ``b``, moves a row by :math:`2 \delta_x / \Delta s^2`: 5e-7 at 1 cm segments with b <= 25). ``highspy``: its
    primal feasibility tolerance, 1e-9, :math:`\delta_x = 0`. ``banded_ipm``: its rows hold to
    ``tol`` (1e-10) times the largest finite bound, beyond the rounding it allows itself, 8 ulps of
    the row's terms (:math:`16 u T_i`), :math:`\delta_x = 0`. Tightened by :math:`\mu_i`, a tangent
    row the solver reports as held implies the exact row in exact arithmetic at the point returned.
    """
    u = UNIT_ROUNDOFF
    up = lin.terms + np.abs(c_up) * lin.ub
    lo = lin.terms + np.abs(c_lo) * lin.ub
    if isinstance(program, _TangentIPM):
        bounds = [np.abs(x[np.isfinite(x)]) for x in (lbx, ubx, lbg, ubg)]
        scale = max(1.0, *(float(x.max()) for x in bounds if x.size))  # as banded_ipm.c's scale_b
        tol, shift = program.tol * scale, 20.0 * u  # 16 u: its 8 ulps; 4 u: the evaluation's
    elif isinstance(program, _TangentSimplex):
        tol, shift = program.tol, 4.0 * u
        snap = 1e-12 * (1.0 + float(np.max(np.abs(ubx[np.isfinite(ubx)]), initial=0.0)))
        tol = tol + snap * lin.coef_sum
    else:
        tol, shift = 1e-9, 4.0 * u
    mu_up, mu_lo = tol + shift * up, tol + shift * lo
    if lin.a_end == "free":  # the last row binds nothing (no jerk over the last segment)
        mu_up[-1] = mu_lo[-1] = 0.0
    return mu_up, mu_lo


def _onto_bounds(x: np.ndarray, lbx: np.ndarray, ubx: np.ndarray) -> np.ndarray:
    """:func:`formulations.base.clip_to_bounds` of a solver's fresh ``x``, which is returned itself
    where nothing lies outside the bounds (the simplex's vertices mostly: 3 us instead of 12)."""
    if (x < lbx).any() or (x > ubx).any():
        return clip_to_bounds(x, lbx, ubx)
    return x


def exact_jerk_excess(problem: Problem, b: np.ndarray, a: np.ndarray) -> float:
    r"""Largest excess of the exact jerk :math:`(a_{i+1}-a_i)\sqrt{\max(b_i,0)}/\Delta s_i` over its
    limits, m/s^3 (0 when within), computed as :func:`problems.metrics.profile_from` does."""
    v = np.sqrt(np.maximum(b[:-1], 0.0))
    j = np.diff(a) * v / problem.ds
    return float(max(0.0, np.max(j - problem.j_max[:-1]), np.max(problem.j_min[:-1] - j)))


class Linearisation:
    r"""The tangent jerk rows of one problem, re-linearised at each iterate (module docstring).

    Everything that does not depend on the iterate is computed once here, so that a
    re-linearisation (:meth:`tangents`) costs only the few array operations of its formulas: the
    sequence makes one per LP, and at N = 300 each LP's warm re-solve takes tens of microseconds.

    Parameters
    ----------
    problem : Problem
    lb_b, ub_b, lb_a, ub_a : ndarray, shape (N,)
        Bounds of ``b`` and ``a`` (:func:`formulations.base.state_bounds` with ``a_end="zero"``).
    a_end : {"zero", "free"}
    b_floor : float
        Smallest expansion point used where the iterate's ``b_i`` is below it (m^2/s^2).
    """

    def __init__(self, problem: Problem, lb_b: np.ndarray, ub_b: np.ndarray, lb_a: np.ndarray, ub_a: np.ndarray,
                 a_end: str, b_floor: float):
        self.problem = problem
        self.ds = ds = problem.ds
        self.two_ds = 2.0 * ds
        self.a0, self.a_end, self.b_floor = problem.a0, a_end, b_floor
        self.a_lo_end, self.a_hi_end = float(problem.a_min[-1]), float(problem.a_max[-1])
        self.jmax, self.jmin = problem.j_max[:-1], problem.j_min[:-1]
        self.half_up, self.half_lo = 0.5 * self.jmax, 0.5 * self.jmin  # the tangent's slope and value factors
        self.three_up, self.three_lo = 1.5 * self.jmax, 1.5 * self.jmin
        self.widest_hi = (ub_a[1:] - lb_a[:-1]) / ds  # what the acceleration bounds already allow
        self.widest_lo = (lb_a[1:] - ub_a[:-1]) / ds
        self.ub = ub_b[:-1]
        self.fixed = fixed = np.flatnonzero(lb_b[:-1] == ub_b[:-1])
        beta = np.maximum(lb_b[fixed], 0.0)
        pos = beta > 0  # a fixed b_i = beta > 0: the exact row is linear, j / sqrt(beta) on p_i
        root = np.sqrt(np.where(pos, beta, 1.0))
        self.fixed_up = np.where(pos, self.jmax[fixed] / root, np.inf)  # beta = 0: no row
        self.fixed_lo = np.where(pos, self.jmin[fixed] / root, -np.inf)
        self.lb_a, self.ub_a = lb_a, ub_a
        # the bounds no tangent sets: those the acceleration bounds imply anyway, and with a free end
        # the last row as the filtered LP's (it binds nothing; a_{N-1} is chosen afterwards)
        self.lo_up, self.hi_lo = self.widest_lo.copy(), self.widest_hi.copy()
        if a_end == "free":
            self.lo_up[-1] = self.end_lo = -ub_a[-2] / ds[-1]
            self.hi_lo[-1] = self.end_hi = -lb_a[-2] / ds[-1]
        self._a = np.zeros(problem.n)  # the rows' own a (SymbolicGrid.accel_of_b): a_{N-1} = 0
        # |A_ik|: the pseudo-jerk row i's coefficients on b_i, b_{i+1}, b_{i+2} (a_{N-1} = 0 in the rows)
        w0 = 1.0 / (2.0 * ds * ds)
        w2 = np.zeros(ds.size)
        w2[:-1] = 1.0 / (2.0 * ds[:-1] * ds[1:])
        self._w = (w0, w0 + w2, w2)
        self.coef_sum = 2.0 * (w0 + w2)
        self.terms = self.row_terms(np.maximum(ub_b, 0.0))
        self._u4 = 4.0 * UNIT_ROUNDOFF
        # half the verdict's exact-jerk tolerance: the floor never accepts what the verdict would fail
        self.verdict_half = 0.5 * J_TOL * np.maximum(1.0, np.maximum(-self.jmin, self.jmax))

    def filtered_lp(self, v_f: np.ndarray) -> tuple[np.ndarray, ...]:
        r"""The filtered LP's bounds under the jerk-filtered ``v_f`` (LP 0): ``lbx, ubx`` of ``b`` (``0 <=
        b <= v_f^2``, ``b_0 = v_0^2``) and ``lo, hi`` of its pseudo-jerk rows (``j / v_f`` clipped to what
        the acceleration bounds allow; with a free end the last row binds nothing). The same functions
        of :mod:`problems.model` that :meth:`formulations.lp.FilteredLP.numbers` composes, called
        directly (its generic block loop costs ~80 us here); ``tests/test_slp.py`` holds the two equal."""
        lbx, ubx, _, _ = state_bounds(self.problem, v_f)
        lo, hi = pseudo_jerk_bounds(self.problem, v_f, self.lb_a, self.ub_a)
        if self.a_end == "free":
            lo[-1], hi[-1] = self.end_lo, self.end_hi
        return lbx, ubx, lo, hi

    def accel(self, b: np.ndarray) -> np.ndarray:
        """The profile's ``a`` of ``b``: :func:`problems.model.accel_of_b` with the cached grid (the same
        arithmetic, bit for bit) and ``a_0`` given."""
        a = np.empty(b.size)
        np.divide(b[1:] - b[:-1], self.two_ds, out=a[:-1])  # np.diff's arithmetic, without its 4 us of checks
        a[-1] = min(max(a[-2], self.a_lo_end), self.a_hi_end) if self.a_end == "free" else 0.0
        a[0] = self.a0
        return a

    def exact_excess(self, b: np.ndarray, a: np.ndarray) -> float:
        """:func:`exact_jerk_excess` with the cached grid (the same arithmetic)."""
        j = (a[1:] - a[:-1]) * np.sqrt(np.maximum(b[:-1], 0.0)) / self.ds
        return max(0.0, float((j - self.jmax).max()), float((self.jmin - j).max()))

    def row_terms(self, b: np.ndarray) -> np.ndarray:
        r""":math:`T_i(b) = \sum_k |A_{ik}|\, |b_k|`, shape (N-1,): the size of the terms of the pseudo-jerk
        :math:`p_i = \sum_k A_{ik} b_k`, whose rounding bounds how well any arithmetic resolves it."""
        w0, w1, w2 = self._w
        b = np.abs(b)
        t = w0 * b[:-1] + w1 * b[1:]
        t[:-1] += w2[:-1] * b[2:]
        return t

    def excess_rows(self, b: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Each row's exact-jerk excess (m/s^3; <= 0 within), the arithmetic of :meth:`exact_excess`."""
        j = (a[1:] - a[:-1]) * np.sqrt(np.maximum(b[:-1], 0.0)) / self.ds
        return np.maximum(j - self.jmax, self.jmin - j)

    def accept_tol(self, b: np.ndarray) -> np.ndarray:
        r"""The exact-jerk excess (m/s^3) an iterate ``b`` may have at each row: :math:`\max(\epsilon_J,
        4u\, v_i\, T_i(b))` with :math:`\epsilon_J` = ``EXACT_TOL``, :math:`v_i = \sqrt{b_i}`,
        :math:`u = 2^{-53}` and :math:`T_i` :meth:`row_terms`.

        The floor is the arithmetic's: the exact jerk :math:`j_i = v_i \sum_k A_{ik} b_k` of a vector of
        doubles moves by up to :math:`u\, v_i T_i(b)` when each :math:`b_k` is rounded to its nearest
        double, so no solver can place an active row's jerk closer to its limit than that; a solver's
        own evaluation of the row (three products, two sums: :math:`\gamma_3 \le 3.01u`) adds
        :math:`3u\, T_i`, :mod:`problems.metrics`' evaluation (Sterbenz-exact differences of nearby
        numbers, four roundings of :math:`|a| \le a_{\max}`) :math:`\le 8u\, v_i (|a_i| + |a_{i+1}|) /
        \Delta s_i`, which is far below :math:`u\, v_i T_i` (:math:`T_i \sim 2 b / \Delta s^2`). With
        :math:`T_i \approx 2b/\Delta s^2` the floor is :math:`8u\, b^{3/2} / \Delta s^2`: 1.2e-8 m/s^3 at
        5 m/s on 3 mm segments (N = 10 000 on a 30 m road), below ``EXACT_TOL`` for segments longer
        than ~1 cm at that speed. It is capped at half the verdict's tolerance (``J_TOL`` = 1e-6 times
        :math:`\max(1, |j|)`): on sub-millimetre segments the floor exceeds it (1e-5 m/s^3 and more at
        0.01 mm), and a point accepted there would make the whole result fail the verdict; rejected,
        the sequence keeps the last iterate that meets it (or LP 0's, which the verdict judges)."""
        floor = np.minimum(self._u4 * np.sqrt(np.maximum(b[:-1], 0.0)) * self.row_terms(b), self.verdict_half)
        return np.maximum(EXACT_TOL, floor)

    def tangents(self, b: np.ndarray) -> tuple[np.ndarray, ...]:
        r"""The part of the tangent rows that moves with the iterate ``b``: ``c_up, hi_up, c_lo, lo_lo``
        (shape (N-1,) each; :meth:`rows` has the rest)."""
        e_up = np.maximum(b[:-1], 0.0)
        e_up[self.fixed] = np.inf  # their rows are set below, not from a tangent (inf: no 1/0, no raising)
        e_lo = e_up
        low = e_up < self.b_floor
        if low.any():  # raise the expansion point, but not beyond what keeps the iterate feasible
            a = self._a  # the iterate's pseudo-jerk p, from the rows' own a (a_0 is fixed by its row's bounds)
            np.divide(b[1:] - b[:-1], self.two_ds, out=a[:-1])
            p = (a[1:] - a[:-1]) / self.ds
            bi, pl = e_up[low], p[low]
            with np.errstate(divide="ignore"):
                cap_up = np.where(pl > 0, (self.jmax[low] / np.where(pl > 0, pl, 1.0)) ** 2, np.inf)
                cap_lo = np.where(pl < 0, (self.jmin[low] / np.where(pl < 0, pl, -1.0)) ** 2, np.inf)
            e_lo = e_up.copy()
            e_up[low] = np.maximum(bi, np.minimum(self.b_floor, cap_up))
            e_lo[low] = np.maximum(bi, np.minimum(self.b_floor, cap_lo))
        inv_up = 1.0 / np.sqrt(e_up)
        # bbar^-1.5 as ** 3 (pow(), ~9 us; two products would differ by an ulp from the model's
        # TANGENT_JERK block, which tests/test_slp_blocks.py holds equal to these rows to the bit),
        # once where both sides share the expansion point
        cube_up = inv_up**3
        if e_lo is e_up:
            inv_lo, cube_lo = inv_up, cube_up
        else:
            inv_lo = 1.0 / np.sqrt(e_lo)
            cube_lo = inv_lo**3
        c_up, c_lo = self.half_up * cube_up, self.half_lo * cube_lo
        r_up, r_lo = self.three_up * inv_up, self.three_lo * inv_lo
        c_up[self.fixed] = c_lo[self.fixed] = 0.0  # b_i fixed: the exact row is linear
        r_up[self.fixed], r_lo[self.fixed] = self.fixed_up, self.fixed_lo
        hi_up = np.minimum(r_up, self.widest_hi + c_up * self.ub)
        lo_lo = np.maximum(r_lo, self.widest_lo + c_lo * self.ub)
        if self.a_end == "free":
            c_up[-1] = c_lo[-1] = 0.0
            hi_up[-1], lo_lo[-1] = self.end_hi, self.end_lo
        return c_up, hi_up, c_lo, lo_lo

    def rows(self, b: np.ndarray) -> tuple[np.ndarray, ...]:
        r"""Coefficients and bounds of the two tangent rows at the iterate ``b``, shape (N-1,) each.

        Returns ``c_up, lo_up, hi_up, c_lo, lo_lo, hi_lo``: row ``i`` of the upper side is
        ``lo_up <= p_i + c_up b_i <= hi_up``, of the lower side ``lo_lo <= p_i + c_lo b_i <= hi_lo``.
        The bounds no tangent sets are the ones the acceleration bounds imply anyway (``c_up >= 0 >=
        c_lo`` and ``0 <= b <= ub``), so every row is boxed and finite, as ``banded_simplex`` wants.
        """
        c_up, hi_up, c_lo, lo_lo = self.tangents(b)
        return c_up, self.lo_up.copy(), hi_up, c_lo, lo_lo, self.hi_lo.copy()


#: The sequence's LPs as blocks: ``b`` alone is unknown (``a`` from the dynamics), the exact speed
#: and acceleration rows (``a_0`` fixed, ``a_{N-1} = 0`` eliminated), then the two tangent jerk rows
#: (:data:`problems.model.TANGENT_JERK`, parameters ``c_up``, ``c_lo``). ``Model.numbers`` with
#: ``Numbers.expansion = b^{(k)}`` and the ceiling ``v_hat`` gives LP k+1's numbers, without it (ceiling
#: and ``v_ref`` ``v_f``) LP 0's; the loop writes the same numbers in place (:class:`Linearisation`).
#: The verdict checks a returned plan on these blocks: the exact jerk, not the tangent rows.
MODEL = Model(unknowns=("b",), params=("ds", "w", "c_up", "c_lo"), blocks=(
    dynamics(), speed_ceiling("b"), ACCELERATION, initial_speed("b"), INITIAL_ACCELERATION,
    TERMINAL_ACCELERATION, TANGENT_JERK))


@register
class SequentialLP(Formulation):
    name = "slp"
    description = "exact NLP (eq. 5) by sequential conservative LPs: tangent rows of 1/sqrt(b), from the filtered LP"
    problem_class = "lp"
    solvers = ("banded_simplex", "highspy", "banded_ipm")
    defaults = {"objective": "sum_b", "max_lps": 30, "rtol": 1e-9, "b_floor": 0.01, "trust_region": math.inf,
                "stop": "newton"}

    model = MODEL
    hard = MODEL.hard

    def _compile(self, n: int, spec: SolverSpec, solver_options: Mapping[str, Any], a_end: str):
        # x = b; rows [a_0 .. a_{N-2}, p + c_up b, p + c_lo b]; p = [ds, w, c_up, c_lo]: the layout
        # the loop writes into by slices and set_layout assumes (a_end is in the bounds only)
        t = MODEL.transcribe(n)
        if spec.plugin == "banded_ipm":  # its certificate stalls at 5e-8..1.2e-7 on 3-4 mm grids (IPM_GAP_TOL)
            solver_options = {"gap_tol": IPM_GAP_TOL, **solver_options}
        program = _PROGRAMS[spec.plugin](t.x, t.p, t.f, t.g, spec, "lp", solver_options)
        program.set_layout(n)
        return program

    def _options(self, options: dict[str, Any]) -> tuple[int, float, float, float, bool]:
        def number(key, low, integer=False):
            x = options[key]
            ok = not isinstance(x, bool) and isinstance(x, (int,) if integer else (int, float))
            if not ok or (not integer and math.isnan(x)) or x < low:
                raise ProblemError(key, f"must be {'an integer' if integer else 'a number'} >= {low:g}, got {x!r}")
            return x
        max_lps = number("max_lps", 0, integer=True)
        rtol, b_floor, tr = number("rtol", 0.0), number("b_floor", 1e-12), number("trust_region", 0.0)
        if not math.isfinite(b_floor) or not math.isfinite(rtol):
            raise ProblemError("b_floor" if not math.isfinite(b_floor) else "rtol", "must be finite")
        if options["stop"] not in ("newton", "gain"):
            raise ProblemError("stop", f"must be 'newton' or 'gain', got {options['stop']!r}")
        return int(max_lps), float(rtol), float(b_floor), float(tr), options["stop"] == "newton"

    def _solve(self, problem: Problem, spec: SolverSpec, solver_options: Mapping[str, Any] | None,
               options: dict[str, Any], obstacle: ObstacleFilterResult) -> Result:
        max_lps, rtol, b_floor, trust, newton = self._options(options)
        n, a_end = problem.n, options["a_end"]
        v_hat = np.asarray(obstacle.v_hat, dtype=float)
        obstacle, jerk, extras = prefilter(problem, obstacle)
        extras["objective_kind"] = options["objective"]
        common = dict(v_ceiling=v_hat, v_hat=v_hat, v_f=jerk.v_f, extras=extras)
        nan = np.full(n, np.nan)

        def give_up(status, message, build=0.0, solve_time=0.0):
            return make_result(problem, self.name, spec.name, status, message, nan, nan, objective=float("nan"),
                               iterations=None, build_time=build, solve_time=solve_time, **common)

        if not jerk.feasible:  # the filter's verdict is braking_check's proof (same envelope)
            return give_up(INFEASIBLE, f"jerk filter: {jerk.diagnosis}")
        # eq. 5's own proof, as the NLP's
        feasible, diagnosis, extras["precheck_time_s"] = timed_braking_check(problem, v_hat, jerk=True)
        if not feasible:
            return give_up(INFEASIBLE, f"pre-check: {diagnosis}")
        program, build = self.compiled(n, spec, solver_options)
        build += extras["filter_build_time_s"]
        t0 = time.perf_counter()
        lb_b, ub_b, lb_a, ub_a = state_bounds(problem, v_hat)
        w = objective_weights(problem, options["objective"], v_hat)
        head = np.concatenate([problem.ds, w])
        zero = np.zeros(n - 1)
        # LP 0: the filtered LP itself (tangent coefficients 0, v_f as ceiling and reference; the
        # pseudo-jerk row written twice, each copy bounded on one side), solved by this program so
        # that its basis starts the sequence
        v_f = np.asarray(jerk.v_f, dtype=float)
        lin = Linearisation(problem, lb_b, ub_b, lb_a, ub_a, a_end, b_floor)
        lbx0, ubx0, lo_pj, hi_pj = lin.filtered_lp(v_f)
        boxed = getattr(program, "boxed", True)  # banded_simplex wants every row finite; banded_ipm not
        lbg = np.concatenate([lb_a[:-1], np.minimum(lin.widest_lo, lo_pj) if boxed else np.full(n - 1, -np.inf), lo_pj])
        ubg = np.concatenate([ub_a[:-1], hi_pj, np.maximum(lin.widest_hi, hi_pj) if boxed else np.full(n - 1, np.inf)])
        out = program.solve(np.concatenate([head, zero, zero]), lbg, ubg, lbx0, ubx0, warm=False)
        pivots = [out.iterations]
        if not out.success:
            # the filtered LP is more conservative than eq. 5: its infeasibility proves nothing here
            return give_up(FAILED, f"no exact-feasible start: the filtered LP (LP 0) is {out.message}",
                           build, time.perf_counter() - t0)
        b = _onto_bounds(out.x, lbx0, ubx0)
        objectives = [float(-w @ b)]
        iterates = [b]
        converged, message, stopped = False, "", "max_lps"
        # the LPs of the sequence differ only in the tangent rows: the rest of p, lbg and ubg is
        # written once, the tangents into their slices (p = [ds, w, c_up, c_lo]; rows [a, up, lo])
        m = n - 1
        pv = np.concatenate([head, zero, zero])
        lbg = np.concatenate([lb_a[:-1], lin.lo_up if boxed else np.full(m, -np.inf), zero])
        ubg = np.concatenate([ub_a[:-1], zero, lin.hi_lo if boxed else np.full(m, np.inf)])
        k_up = head.size
        # the rows tightened by the solver's margin (solver_margin): banded_ipm's all along (an interior
        # point holds active rows only to its tolerance); the others' where a point missed the exact
        # jerk, kept for the later LPs (the rows where the ceiling steps miss again)
        always = isinstance(program, _TangentIPM)
        tight = np.full(m, always)
        retried: list[int] = []
        for _ in range(max_lps):
            c_up, hi_up, c_lo, lo_lo = lin.tangents(b)
            pv[k_up:k_up + m], pv[k_up + m:] = c_up, c_lo
            lbx, ubx = lb_b, ub_b
            if math.isfinite(trust):
                lbx, ubx = np.maximum(lb_b, b - trust), np.minimum(ub_b, b + trust)
            k, count, bad = len(pivots), 0, None  # this LP's number, its pivots, its rows that miss
            for attempt in range(MAX_RETRIES + 1):
                ubg[m:2 * m], lbg[2 * m:] = hi_up, lo_lo
                if tight.any():
                    mu_up, mu_lo = solver_margin(program, lin, c_up, c_lo, lbx, ubx, lbg, ubg)
                    ubg[m:2 * m][tight] -= mu_up[tight]
                    lbg[2 * m:][tight] += mu_lo[tight]
                out = program.solve(pv, lbg, ubg, lbx, ubx, warm=True)
                count += out.iterations or 0
                if not out.success:
                    break
                nb = _onto_bounds(out.x, lbx, ubx)
                na = lin.accel(nb)
                excess = lin.exact_excess(nb, na)
                bad = None
                if excess <= EXACT_TOL:
                    break
                over = lin.excess_rows(nb, na) - lin.accept_tol(nb)
                bad = np.flatnonzero(over > 0.0)
                if bad.size == 0:  # within the arithmetic's floor (accept_tol)
                    bad = None
                    break
                near = (bad[:, None] + np.arange(-2, 3)).ravel()  # the rows of the b's these rows share
                near = near[(near >= 0) & (near < m)]
                if attempt == MAX_RETRIES or tight[near].all():
                    break
                tight[near] = True
                retried.append(k)
            pivots.append(count)
            if not out.success:  # a solver failure (with a margin the last iterate may miss the tightened rows)
                stopped, message = "lp_failed", f"LP {k} of the sequence: {out.message}; the plan is LP {k - 1}'s"
                break
            if bad is not None:  # beyond the solver's tolerance even so: keep the last iterate
                i = int(bad[np.argmax(over[bad])])  # the row furthest beyond what it may miss by
                allowed = float(lin.accept_tol(nb)[i])
                stopped = "rejected"
                message = (f"LP {k}'s point misses the exact jerk by {over[i] + allowed:.1e} m/s^3 at s = "
                           f"{problem.s[i]:.6g} m (allowed {allowed:.1e}"
                           f"{', its row tightened by the solver margin' if tight[i] else ''}), "
                           f"not taken: the plan is LP {k - 1}'s")
                break
            f_new = float(-w @ nb)
            gain = objectives[-1] - f_new
            b = nb
            objectives.append(f_new)
            iterates.append(b)
            tol = rtol * max(1.0, abs(f_new))
            if gain <= tol:
                converged, stopped = True, "gain"
                break
            if newton and pivots[-1] == pivots[-2] == 0 and len(objectives) >= 3:
                # the last two LPs kept the basis: Newton's method on its active rows, whose gains
                # square (e_{k+1} ~ C e_k^2, so gain_{k+1} ~ gain_k^3 / gain_{k-1}^2); stop when the
                # next LP would bring less than a tenth of rtol and the rate is evidently superlinear
                rate = gain / (objectives[-3] - objectives[-2])
                if 0.0 < rate <= 0.01 and gain * rate * rate <= 0.1 * tol:
                    converged, stopped = True, "newton"
                    message = f"the next LP's gain, extrapolated quadratically, is {gain * rate * rate / max(1.0, abs(f_new)):.0e} (relative)"
                    break
        solve_time = time.perf_counter() - t0
        a = accel_of_b(problem, b, a_end)
        a[0] = problem.a0  # given, not decided
        first = objectives[0]
        n_lp = len(pivots) - 1
        extras.update(iterations=n_lp, objectives=objectives, lp_objective=first, converged=converged,
                      stopped=stopped, retried=retried, tightened_rows=int(tight.sum()),
                      improvement=(first - objectives[-1]) / max(1.0, abs(first)), pivots=pivots,
                      iterates_b=iterates)
        head_text = {"gain": "converged", "newton": "converged", "max_lps": "stopped at max_lps"}.get(
            stopped, "stopped early, not converged,")
        text = f"{head_text} after {n_lp} LPs beyond the filtered LP, objective {first:.6g} -> {objectives[-1]:.6g}"
        if message:
            text += f"; {message}"
        return make_result(problem, self.name, spec.name, SOLVED, text, b, a, objective=objectives[-1],
                           iterations=n_lp, build_time=build, solve_time=solve_time, **common)
