"""``banded_simplex``: a dual simplex for banded LPs that re-solves warm from its last basis.

A receding-horizon planner re-solves the filtered LP every cycle after a small change of the
initial state and the limits. Neither the cost nor the matrix changes (:mod:`formulations.lp`
puts every number that changes into the bounds), so the previous optimal basis stays dual
feasible and a dual simplex needs only the few pivots that restore primal feasibility. HiGHS
does the same from its kept basis, but a call costs ~0.3 ms before its first pivot; this
solver's basis matrix is banded (its rows sorted by first column: two diagonals each side, see
``banded_simplex.c``), so a factorisation costs O(N), and its pivots work only where B^-1 is
nonzero: ~1.3-1.7 us per pivot at N = 300, ~0.03 ms for a call that needs none.

``solve(..., warm=True)`` starts from the basis of the previous optimal solve, if there is one
and it is still nonsingular for the new numbers; constraints whose multipliers have the wrong
sign for them are held at their other bound (every constraint is boxed), which the dual simplex
then repairs. ``warm=False`` always starts cold, from the bounds (each ``x_j`` at the bound its
cost pushes it to), so that the same input gives the same vertex bit for bit. Optimal is
declared only with a Lagrangian dual bound that certifies the objective within ``gap_tol`` (as
:mod:`formulations.banded_ipm`), infeasible only with a dual ray that passes a Farkas check.
"""

from __future__ import annotations

import ctypes
import time
from typing import Any, Mapping

import casadi as ca
import numpy as np

from problems import native, native_api

from .banded_ipm import row_windows, solver_options
from .program import SolverOutput, extract, finish
from .solvers import SolverSpec

_C_LONG = f"i{ctypes.sizeof(ctypes.c_long)}"

_FAILURES = {  # the C function's status codes (jerkplan_native.h, mirrored in problems.native_api)
    native_api.ITERATION_LIMIT: "iteration limit reached",
    native_api.INFEASIBLE: "infeasible (a violated row whose dual ray no multiplier limits: a Farkas certificate)",
    native_api.SINGULAR: "the basis became numerically singular",
    native_api.INVALID_INPUT: "invalid input: a row outside the columns",
    native_api.NO_COLD_START: "no cold start: a cost pushes a column towards an infinite bound",
    native_api.GAP_NOT_CERTIFIED: "the dual bound does not certify the gap",
    native_api.TIME_LIMIT: "time limit reached",
    # (no word "infeasible" in it: the status is read from the words, and this is no verdict)
    native_api.RAY_NOT_PROVEN: "a dual ray that rounding keeps from being a proof (no verdict either way: another solver can tell)",
}


def library():
    """The compiled C solver's functions by name (:mod:`problems.native`), or ``None`` (no C
    compiler here, and no library built at install time)."""
    return native.functions("banded_simplex")


def available() -> bool:
    """Whether the C solver compiles and loads on this machine."""
    return library() is not None


class BandedSimplexProgram:
    """``min c'x s.t. lbg <= A x + g0 <= ubg, lbx <= x <= ubx`` with each row of ``A`` within
    three consecutive columns, kept with its last optimal basis.

    Parameters are those of :class:`~formulations.conic.ConicProgram` (``f`` linear). Options:
    ``tol`` (constraint violation allowed, absolute; default 1e-9, as the HiGHS settings of
    :mod:`formulations.highs_direct`, so that both call the same problems infeasible), ``gap_tol`` (default 1e-8) and
    ``max_iter`` (pivots; default ``10 N + 100``). No multipliers are returned (``lam_x``,
    ``lam_g`` are ``None``): the certificate is checked inside the C code.
    """

    warm_start = True

    def __init__(self, x: ca.SX, p: ca.SX, f: ca.SX, g: ca.SX, spec: SolverSpec, problem_class: str,
                 options: Mapping[str, Any] | None = None):
        t0 = time.perf_counter()
        n = x.shape[0]
        self.tol, self.gap_tol, self.max_iter, self.limits = solver_options("banded_simplex", 1e-9, 10 * n + 100,
                                                                            options)
        self.data = extract(x, p, f, g, "banded_simplex", linear=True)
        self.n_x, self.n_g = self.data.n_x, self.data.n_g
        rows, cols, first = row_windows(self.data.A_sparsity, "banded_simplex")
        self._start = np.ascontiguousarray(np.minimum(first, max(n - 3, 0)), dtype=_C_LONG)
        self._rows, self._slot = rows, cols - self._start[rows]  # windows start at most at n-3: inside
        self._p_key: bytes | None = None  # the bytes of the p last evaluated: what a call's p is compared with
        self._basis: np.ndarray | None = None  # the last optimal basis, for warm starts
        self.spec, self.problem_class = spec, problem_class
        self.build_time = time.perf_counter() - t0

    def _evaluate(self, p: np.ndarray) -> None:
        mats = self.data(p)
        lib = library()
        n, m = self.n_x, self.n_g
        coef = np.zeros((m, 3))
        coef[self._rows, self._slot] = mats.a_values
        # the kept basis stays: the C code starts from it if it is still nonsingular for the new
        # numbers (a new grid or cost often leaves it so), flipping wrong-signed sides, else cold
        self._g0 = mats.g0
        ws = {"coef": np.ascontiguousarray(coef), "cost": np.array(mats.h), "lr": np.zeros(m), "ur": np.zeros(m),
              "lx": np.zeros(n), "ux": np.zeros(n), "x": np.zeros(n),
              "cert": np.zeros(3), "work": np.zeros(lib["banded_dual_simplex_work"](n, m)),
              "iwork": np.zeros(lib["banded_dual_simplex_iwork"](n, m), dtype=_C_LONG),
              "basis": np.full(n, -1, dtype=_C_LONG), "side": np.zeros(n + m, dtype=np.int8),
              "flags": np.zeros(2, dtype=_C_LONG), "start": self._start}
        a = {k: v.ctypes.data for k, v in ws.items() if isinstance(v, np.ndarray)}  # (self._ws keeps them alive)
        # the call's arguments as ctypes objects, made once per workspace: converting 20 Python
        # numbers at every call cost ~6 us of a warm re-solve's ~35
        long_, double, ptr = ctypes.c_long, ctypes.c_double, ctypes.c_void_p
        self._args = (long_(n), long_(m), *(ptr(a[k]) for k in ("start", "coef", "cost", "lr", "ur", "lx", "ux")),
                      long_(self.max_iter), double(self.tol), double(self.gap_tol),
                      double(self.limits.time_limit or 0.0),
                      *(ptr(a[k]) for k in ("basis", "side", "x", "cert", "work", "iwork", "flags")))
        self._ws, self._ptr = ws, a  # (the addresses too: ndarray.ctypes costs ~2 us an array)
        self._p_key = np.asarray(p, dtype=float).tobytes()

    def solve(self, p: np.ndarray, lbg: np.ndarray, ubg: np.ndarray, lbx: np.ndarray, ubx: np.ndarray,
              x0: np.ndarray | None = None, warm: bool = False) -> SolverOutput:
        """Solve for parameters ``p`` and bounds; cold unless ``warm`` (module docstring; ``x0``:
        ignored, a simplex starts from a basis)."""
        t0 = time.perf_counter()
        p = np.asarray(p, dtype=float)
        # the same bytes are the same numbers (np.array_equal costs 6 us here, this 1 us); -0.0 for
        # 0.0 only evaluates the data again
        if self._p_key is None or p.tobytes() != self._p_key:
            self._evaluate(p)
        ws = self._ws
        np.subtract(lbg, self._g0, out=ws["lr"])
        np.subtract(ubg, self._g0, out=ws["ur"])
        ws["lx"][:] = lbx
        ws["ux"][:] = ubx
        if warm and self._basis is not None:
            ws["basis"][:] = self._basis
            ws["side"][:] = self._side
        else:
            ws["basis"][0] = -1
        it = library()["banded_dual_simplex"](*self._args)
        before = ""
        if it < 0 and ws["flags"][0] and it not in (native_api.INFEASIBLE, native_api.TIME_LIMIT):
            # a warm start that ends uncertified (its flipped sides can leave the multipliers dual
            # infeasible: 3 of 545 random re-solves) is no answer; a cold start from the bounds may
            # be one. An infeasibility it proved stays a proof, and a time limit stays reached.
            before = f"; the warm start failed first ({self._failure(it)}), so it was re-solved cold"
            ws["basis"][0] = -1
            it = library()["banded_dual_simplex"](*self._args)
        gap, size, objective = ws["cert"].tolist()
        if it >= 0:
            self._basis, self._side = ws["basis"].copy(), ws["side"].copy()
            start = "warm" if ws["flags"][0] else "cold"
            return self._output(ws["x"].copy(), f"optimal (certified relative gap {gap / size:.1e}, {start} start"
                                f"{before})", it, t0, objective)
        self._basis = None
        return self._output(np.full(self.n_x, np.nan), self._failure(it) + before, None, t0)

    def _failure(self, it: int) -> str:
        """The message of the C function's status ``it < 0`` (its certificate in the workspace)."""
        text = _FAILURES.get(it, f"error {it}")
        if it == native_api.GAP_NOT_CERTIFIED:
            gap, size, _ = self._ws["cert"].tolist()
            text += f": relative gap {gap / size:.1e} > gap_tol {self.gap_tol:g}"
        return text

    def _output(self, x, text, iterations, t0, objective=float("nan")) -> SolverOutput:
        ok = text.startswith("optimal")
        return finish(x, objective if ok else float("nan"), ok, text, iterations, t0, self.limits, self.build_time)
