"""HiGHS through its own Python API (highspy), for LPs whose matrix depends on the grid only.

The matrices come from :func:`formulations.program.extract`, as for every adapter (``H`` is
empty: an LP), but the model lives in one ``highspy.Highs`` object: a new solve on the
same grid only changes costs and bounds in place (``changeColsCost``, ``changeColsBounds``,
``changeRowsBounds``) instead of handing CasADi's plugin a whole new model. The matrix is passed
again only when its numbers change (a new grid spacing). This is solver ``highspy``; solver
``highs`` is the same HiGHS through CasADi's ``conic`` plugin (:mod:`formulations.conic`), which
builds the model anew on every call and also takes QPs.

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

from .program import SolverOutput, extract, failed, finish, first_line
from .solvers import SolverSpec, quiet_output


class HighsDirectProgram:
    """An LP ``min h'x s.t. lbg <= A x + g0 <= ubg, lbx <= x <= ubx`` kept alive in highspy.

    Parameters are those of :class:`~formulations.conic.ConicProgram` (``f`` must be linear).
    The multipliers are not collected (``lam_x``, ``lam_g`` are ``None``): converting them would
    cost as much as a warm re-solve.
    """

    warm_start = True

    def __init__(self, x: ca.SX, p: ca.SX, f: ca.SX, g: ca.SX, spec: SolverSpec, problem_class: str,
                 options: Mapping[str, Any] | None = None):
        import highspy

        t0 = time.perf_counter()
        self.data = extract(x, p, f, g, "highspy", linear=True)
        self.n_x, self.n_g = self.data.n_x, self.data.n_g
        self.spec, self.problem_class = spec, problem_class
        self._hp = highspy
        with quiet_output():
            self.highs = highspy.Highs()
        # Dantzig pricing (edge weight strategy 0): on these banded LPs ~7 % fewer dual simplex
        # iterations and cheaper ones than the default dual steepest edge, ~30 % less time;
        # presolve only costs here (measured on the built-in scenarios).
        opts = {"output_flag": False, "presolve": "off", "solver": "simplex",
                "simplex_dual_edge_weight_strategy": 0,
                "primal_feasibility_tolerance": 1e-9, "dual_feasibility_tolerance": 1e-9}
        user, self.limits = spec.native_options(problem_class, options)  # time_limit, max_iter -> HiGHS's own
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
        lp.a_matrix_.start_ = np.asarray(self.data.A_sparsity.colind(), dtype=np.int32)
        lp.a_matrix_.index_ = np.asarray(self.data.A_sparsity.row(), dtype=np.int32)
        lp.a_matrix_.value_ = a_values
        self.highs.passModel(lp)
        self._a_values = a_values.copy()

    def solve(self, p: np.ndarray, lbg: np.ndarray, ubg: np.ndarray, lbx: np.ndarray, ubx: np.ndarray,
              x0: np.ndarray | None = None, warm: bool = False) -> SolverOutput:
        """Solve for parameters ``p`` and bounds; cold unless ``warm`` (see the module docstring;
        ``x0``: ignored, a simplex starts from a basis)."""
        t0 = time.perf_counter()
        h = self.highs
        inf = self.inf
        same_p = self._p is not None and np.array_equal(p, self._p)
        if not same_p:  # new grid or weights: evaluate the symbolic data again
            m = self.data(p)
            self._cost, self._g0, a_values = m.h, m.g0, m.a_values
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
            return failed(self.n_x, f"solver error: {first_line(exc)}", t0, self.limits, self.build_time)
        optimal = bool(status == self._hp.HighsModelStatus.kOptimal)
        x = np.asarray(sol.col_value, dtype=float) if sol.value_valid else np.full(self.n_x, np.nan)
        objective = float(info.objective_function_value) if optimal else float("nan")
        return finish(x, objective, optimal, text, int(info.simplex_iteration_count), t0, self.limits,
                      self.build_time)
