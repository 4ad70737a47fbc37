r"""CasADi's ``conic`` plugins (HiGHS, PIQP, CLP, qpOASES, OSQP, ...) on a program compiled once.

The matrices ``p -> (H, h, A, g0)`` come from :func:`formulations.program.extract`; this adapter
adds a CasADi ``conic`` solver for their sparsity patterns, built once. Each solve then only
evaluates the matrices (when the parameters change) and calls the solver with new numbers,
which is what "compiled once per grid size, reused with new parameters" means here.
"""

from __future__ import annotations

import time
from typing import Any, Mapping

import casadi as ca
import numpy as np

from problems.errors import JerkplanError

from .program import SolverOutput, extract, failed, finish, first_line
from .solvers import Limits, SolverSpec, quiet_output, split_limits


class ConicProgram:
    """An LP/QP ``min f(x;p) s.t. lbg <= g(x;p) <= ubg, lbx <= x <= ubx`` on a CasADi ``conic`` plugin.

    Parameters
    ----------
    x, p : casadi.SX
        Decision variables and parameters (column vectors).
    f : casadi.SX
        Objective, at most quadratic in ``x``.
    g : casadi.SX
        Constraint rows, linear in ``x``.
    spec : SolverSpec
        The solver.
    problem_class : {"lp", "qp"}
        Selects solver options such as qpOASES's ``hessian_type``.
    options : mapping, optional
        Extra CasADi options for the solver, and jerkplan's ``time_limit`` / ``max_iter``.
    """

    warm_start = False

    def __init__(self, x: ca.SX, p: ca.SX, f: ca.SX, g: ca.SX, spec: SolverSpec, problem_class: str,
                 options: Mapping[str, Any] | None = None):
        t0 = time.perf_counter()
        self.data = extract(x, p, f, g, f"{spec.name} (CasADi conic)")
        self.n_x, self.n_g = self.data.n_x, self.data.n_g
        self.spec, self.problem_class = spec, problem_class
        self.limits: Limits = split_limits(options)[1]
        opts = spec.build_options(problem_class, options)
        patterns = {"h": self.data.H_sparsity, "a": self.data.A_sparsity}
        self._build = lambda: ca.conic("solver", spec.plugin, patterns, opts)
        self.solver = make_solver(spec, self._build)
        # CasADi's qpOASES hot-starts every call after the first from the last one's working
        # set: the same QP then got a different answer after another problem (28 of 200 random
        # LPs, some "solved" where a fresh solver fails or the reverse). A fresh solver per call
        # makes the answer the input's alone.
        self._fresh = spec.plugin == "qpoases"
        self._called = False
        self.build_time = time.perf_counter() - t0

    def solve(self, p: np.ndarray, lbg: np.ndarray, ubg: np.ndarray, lbx: np.ndarray, ubx: np.ndarray,
              x0: np.ndarray | None = None, warm: bool = False) -> SolverOutput:
        """Solve for parameter values ``p`` and bounds (``x0``: the plugin's initial guess;
        ``warm``: ignored, every call is cold); never raises on solver failure."""
        t0 = time.perf_counter()
        H, h, A, g0 = self.data(p)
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
            return failed(self.n_x, f"solver error: {first_line(exc)}", t0, self.limits, self.build_time)
        return finish(np.asarray(out["x"]).ravel(), float(out["cost"]), success, status, iterations_of(stats), t0,
                      self.limits, self.build_time, lam_x=np.asarray(out["lam_x"]).ravel(),
                      lam_g=np.asarray(out["lam_a"]).ravel())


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


def iterations_of(stats: Mapping[str, Any]) -> int | None:
    """The solver's iteration count from a CasADi ``stats()`` (each plugin names it its own way),
    ``None`` where it reports none. HiGHS counts per phase (simplex, interior point, crossover,
    QP): their sum; its generic ``iter_count`` is -1."""
    phases = [stats[k] for k in _HIGHS_PHASES if k in stats]
    if phases:
        try:
            return int(sum(int(k) for k in phases))
        except (TypeError, ValueError):
            pass
    for key in ("iter_count", "n_iter", "iter"):
        if key in stats:
            try:
                k = int(stats[key])
            except (TypeError, ValueError):
                continue
            return k if k >= 0 else None  # -1: the plugin does not report it (PIQP, CLP)
    return None


_HIGHS_PHASES = ("simplex_iteration_count", "ipm_iteration_count", "crossover_iteration_count", "qp_iteration_count")
