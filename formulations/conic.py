r"""Compile a linear or quadratic program from symbolic expressions into a reusable solver.

Given decision variables ``x``, parameters ``p``, an objective ``f(x; p)`` (at most quadratic in
``x``) and constraint rows ``g(x; p)`` (linear in ``x``), this builds once:

* a CasADi function ``p -> (H, h, A, g0)`` with ``f = 1/2 x'Hx + h'x + const`` and
  ``g = A x + g0``, whose sparsity patterns depend on the grid size only;
* a CasADi ``conic`` solver for those patterns.

Each solve then only evaluates the function and calls the solver with new numbers, which is
what "compiled once per grid size, reused with new parameters" means here.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Mapping

import casadi as ca
import numpy as np

from problems.errors import JerkplanError

from .solvers import Limits, SolverSpec, quiet_output, split_limits


@dataclass
class ConicOutput:
    """Raw output of one conic solve."""

    x: np.ndarray
    objective: float
    success: bool
    return_status: str
    iterations: int | None
    solve_time: float
    lam_x: np.ndarray
    lam_a: np.ndarray
    #: Which of jerkplan's limits (:class:`~formulations.solvers.Limits`) the call hit, "" if none.
    limit_hit: str = ""


class ConicProgram:
    """An LP/QP ``min f(x;p) s.t. lbg <= g(x;p) <= ubg, lbx <= x <= ubx`` compiled for one size.

    Parameters
    ----------
    x, p : casadi.SX
        Decision variables and parameters (column vectors).
    f : casadi.SX
        Objective, at most quadratic in ``x``.
    g : casadi.SX
        Constraint rows, linear in ``x``.
    spec : SolverSpec
        The solver adapter.
    klass : {"lp", "qp"}
        Problem class (selects solver options such as qpOASES's ``hessian_type``).
    options : mapping, optional
        Extra CasADi options for the solver.
    """

    def __init__(self, x: ca.SX, p: ca.SX, f: ca.SX, g: ca.SX, spec: SolverSpec, klass: str,
                 options: Mapping[str, Any] | None = None):
        t0 = time.perf_counter()
        zero = ca.DM.zeros(x.shape)
        H, grad = ca.hessian(f, x)
        h = ca.substitute(grad, x, zero)
        A = ca.jacobian(g, x)
        g0 = ca.substitute(g, x, zero)
        if ca.depends_on(H, x) or ca.depends_on(A, x):
            raise ValueError("ConicProgram needs a quadratic objective and linear constraints")
        self.data = ca.Function("conic_data", [p], [H, h, A, g0])
        self.n_x, self.n_g = x.shape[0], g.shape[0]
        self.spec, self.klass = spec, klass
        self.limits: Limits = split_limits(options)[1]
        opts = spec.build_options(klass, options)
        self._build = lambda: ca.conic("solver", spec.plugin, {"h": H.sparsity(), "a": A.sparsity()}, opts)
        self.solver = make_solver(spec, self._build)
        # CasADi's qpOASES hot-starts every call after the first from the last one's working
        # set: the same QP then got a different answer after another problem (28 of 200 random
        # LPs, some "solved" where a fresh solver fails or the reverse). A fresh solver per call
        # makes the answer the input's alone.
        self._fresh = spec.plugin == "qpoases"
        self._last_p: np.ndarray | None = None
        self._last_data: tuple | None = None
        self._called = False
        self.build_time = time.perf_counter() - t0

    def solve(self, p: np.ndarray, lbg: np.ndarray, ubg: np.ndarray, lbx: np.ndarray, ubx: np.ndarray,
              x0: np.ndarray | None = None) -> ConicOutput:
        """Solve for parameter values ``p`` and bounds; never raises on solver failure."""
        t0 = time.perf_counter()
        if self._last_p is None or not np.array_equal(p, self._last_p):
            # the matrices depend on the parameters only (grid, weights): re-evaluate on change
            H, h, A, g0 = self.data(p)
            self._last_data = (H, h, A, np.asarray(g0).ravel())
            self._last_p = np.array(p, dtype=float)
        H, h, A, g0 = self._last_data
        args = dict(h=H, g=h, a=A, lba=lbg - g0, uba=ubg - g0, lbx=lbx, ubx=ubx)
        if x0 is not None:
            args["x0"] = x0
        if self._fresh and self._called:
            with quiet_output(self.spec.noisy):
                self.solver = self._build()
        self._called = True
        try:
            with quiet_output(self.spec.noisy):
                out = self.solver(**args)
            stats = self.solver.stats()
            success = bool(stats.get("success", False))
            status = str(stats.get("return_status", "unknown"))
        except Exception as exc:  # a plugin that throws despite error_on_fail (qpOASES: std::bad_alloc)
            out, success, status, stats = None, False, f"solver error: {first_line(exc)}", {}
        elapsed = time.perf_counter() - t0
        hit = self.limits.verdict(success, status, elapsed)
        if out is None:
            nan = np.full(self.n_x, np.nan)
            return ConicOutput(nan, float("nan"), False, status, None, elapsed, nan, np.full(self.n_g, np.nan), hit)
        return ConicOutput(
            x=np.asarray(out["x"]).ravel(),
            objective=float(out["cost"]),
            success=success,
            return_status=status,
            iterations=_iterations(stats),
            solve_time=elapsed,
            lam_x=np.asarray(out["lam_x"]).ravel(),
            lam_a=np.asarray(out["lam_a"]).ravel(),
            limit_hit=hit,
        )


def make_solver(spec: SolverSpec, build):
    """``build()`` (a CasADi solver constructor) with its errors turned into one line: an option
    the plugin rejects is a :class:`~problems.errors.JerkplanError` naming it."""
    try:
        with quiet_output(spec.noisy):
            return build()
    except RuntimeError as exc:
        # CasADi's text: "<file>:<line>: Unknown option: x" first, then suggestions; keep the cause
        lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
        cause = next((ln for ln in lines if "option" in ln.lower() and not ln.startswith("Use print_options")),
                     first_line(exc))
        raise JerkplanError(f"solver {spec.name!r} rejects its options: {cause.split(': ', 1)[-1]}") from None


def _iterations(stats: Mapping[str, Any]) -> int | None:
    for key in ("iter_count", "n_iter", "iter", "simplex_iteration_count", "ipm_iteration_count"):
        if key in stats:
            try:
                k = int(stats[key])
            except (TypeError, ValueError):
                continue
            return k if k >= 0 else None  # -1: the plugin does not report it (PIQP)
    return None


def first_line(exc: BaseException) -> str:
    """An exception in one line: its last non-empty line (CasADi puts the cause last), or its
    type's name (``MemoryError()`` has no text)."""
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    text = lines[-1] if lines else ""
    return f"{type(exc).__name__}: {text}" if text and not isinstance(exc, RuntimeError) else (text or type(exc).__name__)
