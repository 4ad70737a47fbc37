"""HiGHS through its own Python API (highspy), for LPs whose matrix depends on the grid only.

The same symbolic data as :class:`~formulations.conic.ConicProgram` (a CasADi function
``p -> (H, h, A, g0)``), but the model lives in one ``highspy.Highs`` object: a new solve on the
same grid only changes costs and bounds in place (``changeColsCost``, ``changeColsBounds``,
``changeRowsBounds``) instead of handing CasADi's plugin a whole new model. The matrix is passed
again only when its numbers change (a new grid spacing).

By default every solve is cold (the basis is cleared first), so that the same input always
gives the same vertex bit for bit. ``warm=True`` keeps the previous optimal basis: the dual
simplex then re-optimises from it, which is what a receding-horizon planner wants when it
re-solves after a small change of the initial state and limits.
"""

from __future__ import annotations

import time
from typing import Any, Mapping

import casadi as ca
import numpy as np

from problems.errors import UnknownNameError

from .conic import ConicOutput, first_line
from .solvers import SolverSpec, quiet_output


_NO_DUALS = np.empty(0)


class HighsDirectProgram:
    """An LP ``min h'x s.t. lbg <= A x + g0 <= ubg, lbx <= x <= ubx`` kept alive in highspy.

    Parameters are those of :class:`~formulations.conic.ConicProgram` (``f`` must be linear).
    """

    def __init__(self, x: ca.SX, p: ca.SX, f: ca.SX, g: ca.SX, spec: SolverSpec, klass: str,
                 options: Mapping[str, Any] | None = None):
        import highspy

        t0 = time.perf_counter()
        zero = ca.DM.zeros(x.shape)
        grad = ca.gradient(f, x)
        if ca.depends_on(grad, x):
            raise ValueError("HighsDirectProgram solves linear programs only")
        A = ca.jacobian(g, x)
        if ca.depends_on(A, x):
            raise ValueError("HighsDirectProgram needs linear constraints")
        self.data = ca.Function("lp_data", [p], [ca.substitute(grad, x, zero), A, ca.substitute(g, x, zero)])
        self.sparsity = A.sparsity()
        self.n_x, self.n_g = x.shape[0], g.shape[0]
        self.spec, self.klass = spec, klass
        self._hp = highspy
        with quiet_output():
            self.highs = highspy.Highs()
        # Dantzig pricing (edge weight strategy 0): on these banded LPs ~7 % fewer dual simplex
        # iterations and cheaper ones than the default dual steepest edge, ~30 % less time;
        # presolve only costs here (measured on the built-in scenarios).
        opts = {"output_flag": False, "presolve": "off", "solver": "simplex",
                "simplex_dual_edge_weight_strategy": 0,
                "primal_feasibility_tolerance": 1e-9, "dual_feasibility_tolerance": 1e-9}
        user, self.limits = spec.native_options(klass, options)  # time_limit, max_iter -> HiGHS's own
        opts.update(user)
        for key, value in opts.items():
            if isinstance(value, (dict, list, tuple)) or value is None:
                raise UnknownNameError(f"highspy option {key!r}: give HiGHS options flat, e.g. "
                                       f"{{'presolve': 'on'}}, not {type(value).__name__} values")
            if self.highs.setOptionValue(key, value) != highspy.HighsStatus.kOk:
                raise UnknownNameError(f"highspy option {key!r} = {value!r} is not a valid HiGHS option value")
        self._a_values: np.ndarray | None = None
        self._p: np.ndarray | None = None
        self._cols = np.arange(self.n_x, dtype=np.int32)
        self._rows = np.arange(self.n_g, dtype=np.int32)
        self.inf = self.highs.getInfinity()
        self.build_time = time.perf_counter() - t0

    def _pass_model(self, cost, a_values, lbx, ubx, lba, uba) -> None:
        hp = self._hp
        lp = hp.HighsLp()
        lp.num_col_, lp.num_row_ = self.n_x, self.n_g
        lp.col_cost_, lp.col_lower_, lp.col_upper_ = cost, lbx, ubx
        lp.row_lower_, lp.row_upper_ = lba, uba
        lp.a_matrix_.format_ = hp.MatrixFormat.kColwise
        lp.a_matrix_.start_ = np.asarray(self.sparsity.colind(), dtype=np.int32)
        lp.a_matrix_.index_ = np.asarray(self.sparsity.row(), dtype=np.int32)
        lp.a_matrix_.value_ = a_values
        self.highs.passModel(lp)
        self._a_values = a_values.copy()

    def solve(self, p: np.ndarray, lbg: np.ndarray, ubg: np.ndarray, lbx: np.ndarray, ubx: np.ndarray,
              x0: np.ndarray | None = None, warm: bool = False) -> ConicOutput:
        """Solve for parameters ``p`` and bounds; cold unless ``warm`` (see the module docstring)."""
        t0 = time.perf_counter()
        h = self.highs
        inf = self.inf
        same_p = self._p is not None and np.array_equal(p, self._p)
        if not same_p:  # new grid or weights: evaluate the symbolic data again
            cost, A, g0 = self.data(p)
            self._cost = np.asarray(cost, dtype=float).ravel()
            self._g0 = np.asarray(g0, dtype=float).ravel()
            a_values = np.asarray(A.nonzeros(), dtype=float)
            self._p = np.array(p, dtype=float)
        g0 = self._g0
        lba = np.where(np.isfinite(lbg), lbg - g0, -inf)
        uba = np.where(np.isfinite(ubg), ubg - g0, inf)
        lbx = np.where(np.isfinite(lbx), lbx, -inf)
        ubx = np.where(np.isfinite(ubx), ubx, inf)
        if not same_p and (self._a_values is None or not np.array_equal(a_values, self._a_values)):
            self._pass_model(self._cost, a_values, lbx, ubx, lba, uba)
        else:
            if not warm:
                h.clearSolver()
            if not same_p:
                h.changeColsCost(self.n_x, self._cols, self._cost)
            h.changeColsBounds(self.n_x, self._cols, lbx, ubx)
            h.changeRowsBounds(self.n_g, self._rows, lba, uba)
        try:
            h.run()
            status = h.getModelStatus()
            text = h.modelStatusToString(status)
            sol = h.getSolution()
            info = h.getInfo()
        except Exception as exc:  # (MemoryError, a C++ exception through pybind11): a status, not a traceback
            elapsed = time.perf_counter() - t0
            nan = np.full(self.n_x, np.nan)
            text = f"solver error: {first_line(exc)}"
            return ConicOutput(nan, float("nan"), False, text, None, elapsed, _NO_DUALS, _NO_DUALS,
                               self.limits.verdict(False, text, elapsed))
        optimal = status == self._hp.HighsModelStatus.kOptimal
        x = np.asarray(sol.col_value, dtype=float) if sol.value_valid else np.full(self.n_x, np.nan)
        elapsed = time.perf_counter() - t0
        return ConicOutput(
            x=x,
            objective=float(info.objective_function_value) if optimal else float("nan"),
            success=bool(optimal),
            return_status=text,
            iterations=int(info.simplex_iteration_count),
            solve_time=elapsed,
            # multipliers are not collected: converting them would cost as much as a warm re-solve
            lam_x=_NO_DUALS,
            lam_a=_NO_DUALS,
            limit_hit=self.limits.verdict(bool(optimal), text, elapsed),
        )
