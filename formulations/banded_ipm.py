"""``banded_ipm``: an interior-point method for LPs and convex QPs with banded structure.

The filtered LP in ``b`` alone (:mod:`formulations.lp`) has rows of first and second differences
of ``b``, so the normal equations of an interior-point method, :math:`(\\Sigma_x + M^T \\Sigma_s M)
\\Delta x = r`, are pentadiagonal: a banded Cholesky factorisation per iteration, O(N) work,
instead of a general sparse LU; the QP's pseudo-jerk penalty in ``b`` is pentadiagonal too and
only adds to that matrix. ``banded_ipm.c`` implements Mehrotra's predictor-corrector on exactly
that structure (compiled once per machine, :mod:`problems.native`); this module feeds it
the LP compiled from the symbolic description, like the other adapters.

Rows may be *soft* (``soft``: a weight :math:`w_k > 0` per row, 0 = hard): the row then costs
:math:`w_k\\,\\mathrm{dist}((Mx)_k, [l_k, u_k])` instead of constraining ``x``, i.e. it has its own
slack columns, :math:`(Mx)_k = s_k + p_k - q_k`, :math:`l_k \\le s_k \\le u_k`, :math:`p_k, q_k \\ge 0`
at cost :math:`w_k`. They appear in row k alone, so eliminating them per iteration only changes
that row's weight in the normal equations (:math:`1/\\Sigma_k = 1/\\Sigma_s + p/z_p + q/z_q`): the
soft LP (:mod:`formulations.soft_lp`) in ``b`` alone keeps the LP's band and its O(N) iterations.
The dual bound extends to them: :math:`-w_k \\le y_k \\le w_k` keeps their Lagrangian terms
finite (y is clipped there), and a soft row on one column (a soft bound) is minimised with its
column instead of being relaxed. The objective is that of ``x`` itself, a row's violation below
the rounding of its value (8 ulps of its terms) being free, as in a simplex's tolerances. Near
the optimum, once the dual residual stalls, the normal equations are solved in extended
precision (x87 ``long double``, where the compiler has it): that is what certifies the 30 m road
with N = 3000 .. 10 000 points (the wall is now between 10 000 and 12 000).

What it does not do: equality rows with more than one free column (an equality row whose other
columns are fixed fixes its last column and is dropped, which covers the LP's ``a_0`` row), and
it does not prove infeasibility: when the iterations diverge or hit the limit the status says
so (``failed``), and ``solve(..., solver=None)`` moves on to the next solver, whose verdict is
final. The answer is an interior point of the optimal face, not a vertex: where the LP's
optimum is not unique its profile differs from a simplex's by ~1e-3 m/s at the same objective.
"""

from __future__ import annotations

import ctypes
import time
from typing import Any, Mapping

import casadi as ca
import numpy as np

from problems import native, native_api
from problems.errors import JerkplanError, UnknownNameError

from .program import SolverOutput, extract, finish
from .solvers import SolverSpec

_C_LONG = f"i{ctypes.sizeof(ctypes.c_long)}"  # the C code's row starts are longs

_FAILURES = {  # the C function's status codes (jerkplan_native.h, mirrored in problems.native_api)
    native_api.ITERATION_LIMIT: "iteration limit reached",
    native_api.NO_DIRECTION: "no usable Newton direction left",
    native_api.INVALID_INPUT: "invalid input: a row outside the columns",
    native_api.TIME_LIMIT: "time limit reached",
}


def library():
    """The compiled C solver's functions by name (:mod:`problems.native`), or ``None`` (no C
    compiler here, and no library built at install time)."""
    return native.functions("banded_ipm")


def available() -> bool:
    """Whether the C solver compiles and loads on this machine."""
    return library() is not None


def solver_options(solver: str, tol: float, max_iter: int, options: Mapping[str, Any] | None):
    """``(tol, gap_tol, max_iter, limits)`` of one of jerkplan's banded solvers: its defaults
    (``gap_tol`` 1e-8 for both) updated by ``options``; ``time_limit`` (wall-clock seconds,
    checked by the C code once per iteration) and ``max_iter`` are jerkplan's generic limits
    (:class:`~formulations.solvers.Limits`). An unknown key or a value that is not a finite
    number >= 0 is a one-line error naming it."""
    from .solvers import split_limits

    rest, limits = split_limits(options)
    opts = {"tol": tol, "gap_tol": 1e-8}
    for key, value in rest.items():
        if key not in opts:
            raise UnknownNameError(f"{solver} option {key!r} is unknown: valid options are "
                                   f"{', '.join(sorted([*opts, 'max_iter', 'time_limit']))}")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value < 0:
            raise JerkplanError(f"{solver} option {key!r} must be a finite number >= 0, got {value!r}")
        opts[key] = value
    return float(opts["tol"]), float(opts["gap_tol"]), limits.max_iter or int(max_iter), limits


def row_windows(pattern: ca.Sparsity, solver: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The nonzeros of the constraint Jacobian's sparsity ``pattern`` (``rows, cols``, CasADi's
    triplet order) and each row's first column (0 for an empty row), after checking that every
    row's nonzeros lie within three consecutive columns: the banded form both banded solvers take."""
    n_g, n_x = pattern.shape
    rows, cols = (np.asarray(v, dtype=np.int64) for v in pattern.get_triplet())
    first = np.full(n_g, n_x, dtype=np.int64)
    np.minimum.at(first, rows, cols)
    last = np.full(n_g, -1, dtype=np.int64)
    np.maximum.at(last, rows, cols)
    if np.any(last - first > 2):
        raise ValueError(f"{solver} needs rows whose nonzeros lie within three consecutive columns")
    first[last < 0] = 0  # empty rows
    return rows, cols, first


class BandedIPMProgram:
    """``min c'x + x'Hx/2 s.t. lbg <= A x + g0 <= ubg, lbx <= x <= ubx`` with banded A and H.

    Parameters are those of :class:`~formulations.conic.ConicProgram`; ``A`` must have the
    nonzeros of each row within three consecutive columns and the Hessian of ``f`` (constant,
    positive semidefinite) within two diagonals of the main one (checked here, once).
    Options: ``tol`` (rows and bounds, relative to the bounds' size; default 1e-10), ``gap_tol``
    (the relative optimality gap a dual bound must certify; default 1e-8, as MOSEK's and
    Gurobi's barrier defaults) and ``max_iter`` (default 200).

    ``border=True``: the last column of ``x`` is a *border column*, allowed in every row besides
    its three consecutive columns among the others (``qp_linf``'s :math:`\\psi`, see
    :func:`linf_eliminated`); the normal equations are then an arrowhead, factored with the
    border last, still O(N) per iteration (``banded_ipm.c``).

    ``soft`` (optional, an expression in ``p`` with one entry per row of ``g``) makes rows
    soft: row k with :math:`w_k > 0` adds :math:`w_k\\,\\mathrm{dist}(g_k, [lbg_k, ubg_k])` to the
    objective instead of constraining ``x`` (an L1 penalty; ``w_k = 0``: a hard row). Soft rows
    on fixed columns only are constants: dropped, their penalty added to the objective.

    No multipliers are returned (``lam_x``, ``lam_g`` are ``None``): the C code keeps those of
    the rows it was handed, not of the rows eliminated or dropped here.
    """

    warm_start = False

    def __init__(self, x: ca.SX, p: ca.SX, f: ca.SX, g: ca.SX, spec: SolverSpec, problem_class: str,
                 options: Mapping[str, Any] | None = None, soft: ca.SX | None = None, border: bool = False):
        t0 = time.perf_counter()
        self.tol, self.gap_tol, self.max_iter, self.limits = solver_options("banded_ipm", 1e-10, 200, options)
        self.data = extract(x, p, f, g, "banded_ipm")
        hr, hc = (np.asarray(v, dtype=np.int64) for v in self.data.H_sparsity.get_triplet())
        if np.any(np.abs(hr - hc) > 2):
            raise ValueError("banded_ipm needs a Hessian within two diagonals of the main one")
        if border and self.data.n_x < 2:
            raise ValueError("banded_ipm's border column needs at least one other column")
        self._h_rows, self._h_cols = hr, hc
        if soft is None:
            soft = ca.DM.zeros(g.shape[0])
        if soft.shape[0] != g.shape[0] or ca.depends_on(ca.SX(soft), x):
            raise ValueError("banded_ipm's soft row weights are one per row and may depend on the parameters only")
        self._soft_weights = ca.Function("soft_weights", [p], [soft])  # this solver's own input
        self.n_x, self.n_g = self.data.n_x, self.data.n_g
        pattern = self.data.A_sparsity
        self._border = bool(border)
        if border:  # the band: the rows without the last column, whose nonzeros go to their own array
            n_band = self.n_x - 1
            band = pattern.sub(list(range(self.n_g)), list(range(n_band)), False)[0]
            rows, cols, first = row_windows(band, "banded_ipm")
            all_rows, all_cols = (np.asarray(v, dtype=np.int64) for v in pattern.get_triplet())
            self._on_border = all_cols == n_band  # in CasADi's triplet order, as the values come
            in_band = ~self._on_border
            rows, cols = all_rows[in_band], all_cols[in_band]
            self._border_rows = all_rows[self._on_border]
        else:
            rows, cols, first = row_windows(pattern, "banded_ipm")
            self._on_border = np.zeros(rows.size, dtype=bool)
            self._border_rows = np.zeros(0, dtype=np.int64)
        self._nz_rows, self._first = rows, first
        self._offset = cols - first[rows]  # 0, 1 or 2: the slot of each nonzero in its row
        self._p: np.ndarray | None = None
        self._generation = 0  # counts the evaluations of the data (the workspace copies the latest)
        self.spec, self.problem_class = spec, problem_class
        self.build_time = time.perf_counter() - t0

    def _evaluate(self, p: np.ndarray) -> None:
        mats = self.data(p)
        self._soft = np.asarray(self._soft_weights(p), dtype=float).ravel()
        self._cost = np.array(mats.h)  # (the workspace may be this array: not the cached one)
        # H's bands: h[0] diagonal, h[1][j] = H[j, j-1], h[2][j] = H[j, j-2] (lower triangle)
        h = np.zeros((3, self.n_x))
        lower = self._h_rows >= self._h_cols
        vals = mats.h_values
        h[(self._h_rows - self._h_cols)[lower], self._h_rows[lower]] = vals[lower]
        self._hess = h
        self._g0 = mats.g0
        coef = np.zeros((self.n_g, 3))
        vals = np.asarray(mats.a_values, dtype=float)
        coef[self._nz_rows, self._offset] = vals[~self._on_border]
        self._coef = coef
        bc = np.zeros(self.n_g)
        bc[self._border_rows] = vals[self._on_border]
        self._border_coef = bc  # each row's coefficient on the border column (all 0 without one)
        self._p = np.array(p, dtype=float)
        self._generation += 1  # (not id(self._coef): a freed array's id comes back)

    def solve(self, p: np.ndarray, lbg: np.ndarray, ubg: np.ndarray, lbx: np.ndarray, ubx: np.ndarray,
              x0: np.ndarray | None = None, warm: bool = False, loose: bool = False) -> SolverOutput:
        """Solve for parameters ``p`` and bounds (``x0``, ``warm``: ignored, an IPM starts inside).

        ``loose``: the soft rows are expected to be violated (lp_soft where the jerk filter
        found the hard problem infeasible): their slacks start at 1 instead of 1 / weight. A
        hint for the starting point only: the answer and its certificate do not depend on it.
        """
        t0 = time.perf_counter()
        if self._p is None or not np.array_equal(p, self._p):
            self._evaluate(p)
        lbx = np.array(lbx, dtype=float)
        ubx = np.array(ubx, dtype=float)
        # a column whose bounds are 1e-12 apart is fixed (at its upper bound): a barrier on so
        # narrow a box makes its multipliers explode (b in [0, v_terminal^2] with v_terminal = 1e-10)
        narrow = (ubx - lbx <= 1e-12 * (1.0 + np.abs(ubx))) & (ubx > lbx) & np.isfinite(ubx)
        lbx[narrow] = ubx[narrow]
        lr = np.asarray(lbg, dtype=float) - self._g0
        ur = np.asarray(ubg, dtype=float) - self._g0
        keep, why = self._eliminate_equalities(lr, ur, lbx, ubx)
        if why:
            return self._output(np.full(self.n_x, np.nan), why, None, t0)
        keep, offset = self._drop_constant_soft_rows(keep, lr, ur, lbx, ubx)
        lib = library()
        n, m = self.n_x, int(keep.size)
        ws = self._workspace(keep)  # the rows kept are the same from call to call: reused
        ws["soft"][:] = self._soft[keep]
        ws["lr"][:] = lr[keep]
        ws["ur"][:] = ur[keep]
        ws["lx"][:] = lbx
        ws["ux"][:] = ubx
        a = ws["addr"]
        it = lib["banded_lp_ipm"](n, m, a["start"], a["coef"], a["border"] if self._border else None, a["cost"],
                               a["h0"], a["h1"], a["h2"], a["soft"],
                               int(bool(loose)), a["lr"], a["ur"], a["lx"], a["ux"], self.max_iter, self.tol,
                               self.gap_tol, self.limits.time_limit or 0.0, a["x"], a["y"], a["cert"], a["work"], a["flags"])
        x = ws["x"].copy()
        cert, size, objective = ws["cert"].tolist()  # the solver's own figures for its last point judged
        objective += offset
        if it >= 0:
            if cert < -self.gap_tol * size:  # a dual bound above the objective: x'Hx lost to round-off
                return self._output(x, f"optimal (its own objective, c'x + x'Hx/2, is lost to round-off: its dual "
                                       f"bound exceeds it by a relative {-cert / size:.1e}; no certified gap)",
                                    it, t0, objective=objective)
            return self._output(x, f"optimal (certified relative gap {cert / size:.1e})", it, t0, objective=objective)
        cert = cert / size if np.all(np.isfinite(x)) else float("inf")
        why = _FAILURES.get(it, f"error {it}")
        text = (f"{why}; the best dual bound certifies a relative gap of {cert:.1e} (gap_tol {self.gap_tol:g})"
                if np.isfinite(cert) else f"{why} and no dual bound (no proof either way: another solver can tell)")
        return self._output(np.full(n, np.nan), text, None, t0)

    def _workspace(self, keep: np.ndarray) -> dict:
        """Arrays handed to the C solver for the rows ``keep``, and their addresses (taking an
        address costs ~1 us, the whole solve a few hundred). New parameters with the same rows
        kept (lp_soft's jerk rows carry v_f in the matrix) are copied into the same arrays."""
        key = keep.tobytes()
        ws = getattr(self, "_ws", None)
        if ws is not None and ws["key"] == key:
            if ws["generation"] != self._generation:
                ws["coef"][:] = self._coef[keep]
                ws["border"][:] = self._border_coef[keep]
                ws["cost"][:] = self._cost
                ws["h0"][:], ws["h1"][:], ws["h2"][:] = self._hess
                ws["generation"] = self._generation
            return ws
        lib = library()
        n, m = self.n_x, int(keep.size)
        ws = {"key": key, "start": np.ascontiguousarray(self._first[keep], dtype=_C_LONG),
              "coef": np.ascontiguousarray(self._coef[keep]), "border": np.ascontiguousarray(self._border_coef[keep]),
              "cost": np.ascontiguousarray(self._cost),
              "h0": self._hess[0].copy(), "h1": self._hess[1].copy(), "h2": self._hess[2].copy(),
              "soft": np.zeros(m), "lr": np.zeros(m), "ur": np.zeros(m), "lx": np.zeros(n), "ux": np.zeros(n),
              "x": np.zeros(n), "y": np.zeros(m), "cert": np.zeros(3), "work": np.zeros(lib["banded_lp_ipm_work"](n, m)),
              "flags": np.zeros(lib["banded_lp_ipm_flags"](n, m), dtype=np.uint8)}
        ws["addr"] = {k: v.ctypes.data for k, v in ws.items() if isinstance(v, np.ndarray)}
        ws["generation"] = self._generation
        self._ws = ws
        return ws

    def _eliminate_equalities(self, lr, ur, lbx, ubx) -> tuple[np.ndarray, str]:
        """Fix the last free column of each equality row whose other columns are fixed (in
        ``lbx``/``ubx``, in place) and drop the row; the remaining rows' indices, or a reason."""
        eq = np.flatnonzero(lr == ur)
        keep = np.ones(self.n_g, dtype=bool)
        if np.any(self._soft[eq] > 0):
            return keep, "soft equality rows are not supported"
        last = self.n_x - 1
        for k in eq:  # few: the LP has one (a_0)
            j0 = self._first[k]
            coef = {j0 + o: self._coef[k, o] for o in range(3) if self._coef[k, o] != 0.0}
            if self._border_coef[k] != 0.0:
                coef[last] = self._border_coef[k]
            cols = list(coef)
            free = [j for j in cols if lbx[j] != ubx[j]]
            if len(free) > 1:
                return keep, "equality rows with several free columns are not supported"
            fixed_part = sum(coef[j] * lbx[j] for j in cols if j not in free)
            keep[k] = False
            if not free:
                if abs(fixed_part - lr[k]) > 1e-9 * (1.0 + abs(lr[k])):
                    return keep, "infeasible: an equality row on fixed columns does not hold"
                continue
            j = free[0]
            value = (lr[k] - fixed_part) / coef[j]
            if not lbx[j] - 1e-9 * (1 + abs(lbx[j])) <= value <= ubx[j] + 1e-9 * (1 + abs(ubx[j])):
                return keep, "infeasible: the initial state puts the next point outside its bounds"
            lbx[j] = ubx[j] = min(max(value, lbx[j]), ubx[j])
        return np.flatnonzero(keep), ""

    def _drop_constant_soft_rows(self, keep, lr, ur, lbx, ubx) -> tuple[np.ndarray, float]:
        """Drop the soft rows of ``keep`` whose columns are all fixed (lp_soft's rows at b_0 and
        the fixed a_0, a_{N-1}): their penalty is a constant, returned to add to the objective."""
        soft = keep[self._soft[keep] > 0]
        if soft.size == 0:
            return keep, 0.0
        cols = np.minimum(self._first[soft, None] + np.arange(3), self.n_x - 1)  # (slots past the end: coef 0)
        free = (self._coef[soft] != 0.0) & (lbx[cols] != ubx[cols])
        last = self.n_x - 1
        on_border = self._border_coef[soft] != 0.0
        const = soft[~free.any(axis=1) & ~(on_border & (lbx[last] != ubx[last]))]
        if const.size == 0:
            return keep, 0.0
        c = self._coef[const]
        at = lbx[np.minimum(self._first[const, None] + np.arange(3), self.n_x - 1)]
        value = (c * np.where(c != 0.0, at, 0.0)).sum(axis=1)  # fixed columns: lbx = ubx
        value += np.where(self._border_coef[const] != 0.0, self._border_coef[const] * lbx[last], 0.0)
        with np.errstate(invalid="ignore"):  # -inf/+inf bounds: no violation on that side
            dist = np.maximum(np.maximum(lr[const] - value, value - ur[const]), 0.0)
        offset = float(np.dot(self._soft[const], dist))
        return np.setdiff1d(keep, const, assume_unique=True), offset

    def _output(self, x, text, iterations, t0, objective=float("nan")) -> SolverOutput:
        ok = text.startswith("optimal")
        return finish(x, objective if ok else float("nan"), ok, text, iterations, t0, self.limits, self.build_time)


def _eliminated_a(G, a_end: str) -> ca.SX:
    """``a`` as the b-only forms substitute it: :meth:`~problems.symbolic.SymbolicGrid.accel_of_b`,
    with ``a_{N-1} = a_{N-2}`` (no jerk over the last segment) where the end is ``"free"``."""
    a = G.accel_of_b()
    return ca.vertcat(a[:-1], a[-2]) if a_end == "free" else a


def acceleration_eliminated(t, a_end: str = "zero") -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
    r"""A ``[b, a]`` model's transcription (:meth:`problems.model.Model.transcribe`) posed in ``b`` alone.

    Its dynamics rows :math:`b_{i+1} - b_i = 2 a_i \Delta s_i` are its only rows (checked); they
    are solved for the acceleration, :math:`a_i = (b_{i+1} - b_i)/(2\Delta s_i)`
    (:meth:`problems.symbolic.SymbolicGrid.accel_of_b`: :math:`a_{N-1} = 0`, or with
    ``a_end="free"`` :math:`a_{N-1} = a_{N-2}`, which costs no last pseudo-jerk term), and that
    is substituted into the model's objective. What were bounds on ``a_0 .. a_{N-2}`` become
    rows (in that order; their bounds are the model's ``lbx[n:2n-1]``, ``ubx[n:2n-1]``), each
    within three consecutive ``b``: the banded form this solver takes, with the pseudo-jerk
    penalty pentadiagonal in ``b``. Returns ``(x, p, f, g)`` for :class:`BandedIPMProgram`.
    """
    G, n = t.grid, t.n
    if t.x.shape[0] != 2 * n or not ca.is_equal(t.x, ca.vertcat(G.b, G.a)):
        raise ValueError("acceleration_eliminated needs a model with the unknowns [b, a]")
    others = [name for name in t.names if name != "dynamics" and t.rows_of(name).size]
    if others or t.rows_of("dynamics").size != t.g.shape[0]:
        raise ValueError(f"acceleration_eliminated needs the dynamics as the only rows (also: {', '.join(others)})")
    a = _eliminated_a(G, a_end)
    return G.b, t.p, ca.substitute(t.f, G.a, a), a[:-1]


class SoftForm:
    r"""An L1-soft ``[b, a, slacks]`` model posed in ``b`` alone with soft rows (:func:`slacks_eliminated`).

    ``x, p, f, g, soft`` are :class:`BandedIPMProgram`'s arguments; :meth:`bounds` turns the
    model's numbers (:meth:`problems.model.Model.numbers`) into this form's.
    """

    def __init__(self, x, p, f, g, soft, n, hard_a, scale, group, lead, target):
        self.x, self.p, self.f, self.g, self.soft = x, p, f, g, soft
        self._n, self._hard_a = n, hard_a
        self._scale = scale  # p -> the slack's coefficient c_j in each model soft row (the buffer below needs it)
        # per model soft row: its soft row here, the model row whose |c| that soft row divides by,
        # its index in the model's g
        self._group, self._lead, self._target = group, lead, target
        self._n_soft = int(group.max()) + 1 if group.size else 0
        # evaluated through CasADi's buffer interface: a plain call converts DMs, ~270 us at N = 300
        # against ~8 us, as much as a fifth of the soft LP's whole solve
        self._p_in = np.zeros(scale.nnz_in(0))
        self._c = np.zeros(scale.nnz_out(0))
        self._buffer, self._call = scale.buffer()
        self._buffer.set_arg(0, memoryview(self._p_in))
        self._buffer.set_res(0, memoryview(self._c))
        self._plan = None

    def _plan_for(self, c: np.ndarray) -> tuple:
        """For the slack coefficients ``c`` (checked): the model's soft rows by the side their
        slack relaxes (``c < 0``: the upper), each as (soft rows, rows in the model's g, ``|c|``,
        one row per soft row?), after ``c`` itself (kept: a new grid makes a new plan)."""
        if np.any(c == 0.0) or np.any(np.abs(c) != np.abs(c[self._lead])):
            raise ValueError("slacks_eliminated needs a nonzero slack coefficient, the same |c| in the rows of a slack")
        up = c < 0
        sides = []
        for rows in (np.flatnonzero(up), np.flatnonzero(~up)):
            g = self._group[rows]
            sides.append((g, self._target[rows], np.abs(c[rows]), np.unique(g).size == g.size))
        return (c.copy(), *sides)

    def bounds(self, p: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, lbg: np.ndarray, ubg: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        r"""``lbg, ubg, lbx, ubx`` of this form from the model's ``p, lbx, ubx, lbg, ubg``.

        ``b`` keeps its bounds; a bounded :math:`a_i` becomes its hard row with those bounds; the
        rows :math:`r_j + c_j \sigma_k \in [l_j, u_j]` of slack :math:`\sigma_k` become one soft
        row :math:`r/|c|` with :math:`[\max_{c_j > 0} l_j/c_j,\ \min_{c_j < 0} u_j/|c_j|]`: at
        :math:`\sigma_k \ge 0` a row with :math:`c_j < 0` relaxes only its upper side, so its lower
        side must be :math:`-\infty` (and the upper one :math:`+\infty` where :math:`c_j > 0`; checked).
        """
        n = self._n
        lbx, ubx = np.asarray(lbx, dtype=float), np.asarray(ubx, dtype=float)
        lbg, ubg = np.asarray(lbg, dtype=float), np.asarray(ubg, dtype=float)
        if np.any(lbx[2 * n:] != 0.0) or np.any(ubx[2 * n:] != np.inf):
            raise ValueError("slacks_eliminated needs every slack bounded by [0, inf)")
        a_last = (lbx[2 * n - 1], ubx[2 * n - 1])  # a_{N-1}: no row (0, or a_{N-2} and unbounded)
        if not (a_last == (-np.inf, np.inf) or a_last[0] <= 0.0 <= a_last[1]):
            raise ValueError("slacks_eliminated needs a_{N-1} = 0 or unbounded")
        self._p_in[:] = p
        self._call()
        if self._plan is None or not np.array_equal(self._c, self._plan[0]):
            self._plan = self._plan_for(self._c)
        _, (gu, tu, scale_u, unique_u), (gl, tl, scale_l, unique_l) = self._plan
        hi_row, lo_row = ubg[tu], lbg[tl]
        if np.any(lbg[tu] != -np.inf) or np.any(ubg[tl] != np.inf):
            raise ValueError("slacks_eliminated needs each slack to relax one side of its rows")
        lo, hi = np.full(self._n_soft, -np.inf), np.full(self._n_soft, np.inf)
        for out, reduce, g, value, unique in ((hi, np.minimum, gu, hi_row / scale_u, unique_u),
                                              (lo, np.maximum, gl, lo_row / scale_l, unique_l)):
            if unique:  # one row per slack on this side (lp_soft's): no reduction needed
                out[g] = value
            else:
                reduce.at(out, g, value)
        a_rows = n + self._hard_a
        return (np.concatenate([lbx[a_rows], lo]), np.concatenate([ubx[a_rows], hi]),
                lbx[:n].copy(), ubx[:n].copy())


def slacks_eliminated(t, a_end: str = "zero") -> SoftForm:
    r"""An L1-soft model's transcription (unknowns ``[b, a]`` and slacks) posed in ``b`` alone.

    The acceleration is eliminated through the dynamics as in :func:`acceleration_eliminated`
    (:math:`a_{N-1}` is 0, or :math:`a_{N-2}` with ``a_end="free"``, and never a row); an element
    :math:`a_i` some block bounds (:math:`a_0`) becomes a hard row. Every other row must be
    :math:`r_j(b, a) + c_j(p)\,\sigma_k` with one slack element :math:`\sigma_k \ge 0` whose cost
    :math:`w_k(p)\,\sigma_k` is linear: minimised out, the rows of :math:`\sigma_k` (the same
    :math:`r` and :math:`|c|`) are the one soft row :math:`r/|c|`, of weight :math:`w_k`, costing
    :math:`w_k\,\mathrm{dist}(r/|c|, [l, u])` (:meth:`SoftForm.bounds`): the slack at its
    smallest is that distance. Rows are the hard ones, then one per slack in the order of the
    slacks' first rows (block order). Returns a :class:`SoftForm`.
    """
    G, n = t.grid, t.n
    names = [name for name, _, _ in t.offsets]
    if names[:2] != ["b", "a"] or not set(names[2:]) <= {"sv", "sa", "sj"} or len(names) < 3:
        raise ValueError("slacks_eliminated needs a model with the unknowns [b, a] and slacks")
    S = t.x[2 * n:]
    a = _eliminated_a(G, a_end)
    # the elements of a that some block bounds, a_{N-1} aside: hard rows
    bounded = set()
    for _, _, ix, _, _ in t.targets:
        for j in np.arange(t.nx)[ix]:
            if n <= j < 2 * n - 1:
                bounded.add(int(j) - n)
    hard_a = np.array(sorted(bounded), dtype=np.int64)
    dyn = t.rows_of("dynamics")
    rest = np.setdiff1d(np.arange(t.ng), dyn)
    g = t.g[rest.tolist()] if rest.size else ca.SX(0, 1)
    J = ca.jacobian(g, S)
    rows, cols = (np.asarray(v, dtype=np.int64) for v in J.sparsity().get_triplet())
    if np.bincount(rows, minlength=rest.size).tolist() != [1] * rest.size:
        raise ValueError("slacks_eliminated needs one slack element in every row but the dynamics")
    order = np.argsort(rows, kind="stable")
    rows, cols = rows[order], cols[order]
    coef = J.nz[order.tolist()]  # J's nonzeros are in the triplets' order
    if ca.depends_on(coef, t.x):
        raise ValueError("slacks_eliminated needs rows linear in the slacks")
    zero = ca.DM.zeros(S.shape[0])
    r = ca.substitute(g, S, zero)
    weights = ca.jacobian(t.f, S).T
    if ca.depends_on(weights, t.x):
        raise ValueError("slacks_eliminated needs a cost linear in the slacks")
    slacks, group = np.unique(cols, return_inverse=True)
    first = np.full(slacks.size, rows.size)  # each slack's first row, whose r and c it keeps
    np.minimum.at(first, group, np.arange(rows.size))
    by_first = np.argsort(first, kind="stable")  # the soft rows in the order of their slacks' first rows
    rank = np.empty(slacks.size, dtype=np.int64)
    rank[by_first] = np.arange(slacks.size)
    group, first = rank[group], first[by_first]
    lead = first[group]
    others = np.flatnonzero(lead != np.arange(rows.size))
    if others.size and not ca.is_equal(r[others.tolist()], r[lead[others].tolist()], 20):
        raise ValueError("slacks_eliminated needs the rows of one slack to be the same expression")
    soft_rows = r[first.tolist()] / ca.fabs(coef[first.tolist()])
    g_new = ca.vertcat(*[a[int(i)] for i in hard_a], ca.substitute(soft_rows, G.a, a))
    f_new = ca.substitute(ca.substitute(t.f, S, zero), G.a, a)
    soft = ca.vertcat(ca.DM.zeros(hard_a.size), weights[cols[first].tolist()])
    scale = ca.Function("slack_scale", [t.p], [ca.densify(coef)])
    return SoftForm(G.b, t.p, f_new, g_new, soft, n, hard_a, scale, group, lead, rest[rows])


class BorderedForm:
    r"""A ``[b, a, psi]`` model posed in ``[b, a_{N-1}, psi]`` with ``psi`` a border column
    (:func:`linf_eliminated`); ``x, p, f, g`` are :class:`BandedIPMProgram`'s arguments (with
    ``border=True``), :meth:`bounds` and :meth:`model_x` translate to and from the model's layout.
    """

    def __init__(self, x, p, f, g, n: int, rows: np.ndarray, ds: ca.Function):
        self.x, self.p, self.f, self.g = x, p, f, g
        self.n = self._n = n
        self._rows, self._ds = rows, ds

    def bounds(self, lbx, ubx, lbg, ubg) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``lbg, ubg, lbx, ubx`` of this form from the model's: the bounds of
        :math:`a_0 .. a_{N-2}` become those of their rows, then the model's other rows'; ``b``,
        :math:`a_{N-1}` and ``psi`` keep theirs."""
        n = self._n
        lbx, ubx = np.asarray(lbx, dtype=float), np.asarray(ubx, dtype=float)
        lbg, ubg = np.asarray(lbg, dtype=float), np.asarray(ubg, dtype=float)
        return (np.concatenate([lbx[n:2 * n - 1], lbg[self._rows]]), np.concatenate([ubx[n:2 * n - 1], ubg[self._rows]]),
                np.concatenate([lbx[:n], lbx[2 * n - 1:]]), np.concatenate([ubx[:n], ubx[2 * n - 1:]]))

    def model_x(self, x: np.ndarray, p: np.ndarray) -> np.ndarray:
        r"""The model's ``[b, a, psi]`` from this form's ``[b, a_{N-1}, psi]``: :math:`a_i =
        (b_{i+1} - b_i) / (2 \Delta s_i)` for :math:`i < N-1` (the dynamics, exactly)."""
        n = self._n
        b = x[:n]
        ds = np.asarray(self._ds(p), dtype=float).ravel()
        return np.concatenate([b, np.diff(b) / (2.0 * ds), x[n:]])


def linf_eliminated(t) -> BorderedForm:
    r"""A ``[b, a, psi]`` model's transcription posed for :class:`BandedIPMProgram` with a border.

    The dynamics :math:`b_{i+1} - b_i = 2 a_i \Delta s_i` are solved for
    :math:`a_0 .. a_{N-2}` (:meth:`~problems.symbolic.SymbolicGrid.accel_of_b`) and substituted
    everywhere; :math:`a_{N-1}`, which no dynamics row defines, stays an unknown, next to
    :math:`b_{N-1}`, so both ``a_end`` are the model's own bounds on it, not a compiled choice
    (exact: the same optimum as the model). Unknowns ``[b_0 .. b_{N-1}, a_{N-1}, psi]``; rows
    the former bounds on :math:`a_0 .. a_{N-2}`, then the model's other rows in its order. The
    pseudo-jerk :math:`(a_{i+1} - a_i)/\Delta s_i` is then within ``b_i, b_{i+1}, b_{i+2}``
    (:math:`b_{N-2}, b_{N-1}, a_{N-1}` for the last), three consecutive columns, plus ``psi``
    in every such row: the border column. Returns a :class:`BorderedForm`.
    """
    G, n = t.grid, t.n
    names = [name for name, _, _ in t.offsets]
    if names != ["b", "a", "psi"] or t.x.shape[0] != 2 * n + 1:
        raise ValueError("linf_eliminated needs a model with the unknowns [b, a, psi]")
    dyn = t.rows_of("dynamics")
    if dyn.size != n - 1:
        raise ValueError("linf_eliminated needs the model's dynamics rows")
    rest = np.setdiff1d(np.arange(t.ng), dyn)
    a = ca.vertcat((G.b[1:] - G.b[:-1]) / (2 * G.ds), G.a[-1])
    psi = t.x[2 * n:]
    g_rest = ca.substitute(t.g[rest.tolist()], G.a, a) if rest.size else ca.SX(0, 1)
    x = ca.vertcat(G.b, G.a[-1], psi)
    f = ca.substitute(t.f, G.a, a)
    ds = ca.Function("ds", [t.p], [G.ds])
    return BorderedForm(x, t.p, f, ca.vertcat(a[:-1], g_rest), n, rest, ds)
