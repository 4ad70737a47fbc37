r"""``nlp``: the exact non-convex problem (the paper's eq. 5 without the passing-time row).

.. math::

    \min_{b, a, v} -\sum_i w_i b_i \quad\text{s.t.}\quad
    b_{i+1} - b_i = 2 a_i \Delta s_i,\; v_i^2 = b_i,\; 0 \le v_i \le \hat v_{\max,i},\;
    a_{\min,i} \le a_i \le a_{\max,i},\;
    j_{\min,i}\Delta s_i \le (a_{i+1} - a_i)\, v_i \le j_{\max,i}\Delta s_i,

with :math:`b_0 = v_0^2`, :math:`a_0 = a_0`, :math:`a_{N-1} = 0` and the obstacle-filtered
ceiling. The auxiliary :math:`v = \sqrt{b}` keeps the exact jerk row smooth at :math:`b = 0`
without changing it anywhere (see :mod:`problems.symbolic`). Solved by Ipopt with exact first
and second derivatives from CasADi.

Ipopt sees ``b = v^2`` substituted: unknowns ``x = [v, a]`` (2N instead of 3N, no ``v^2 = b``
rows), the same problem with a KKT system of about 5N instead of 7N rows. Measured on scenario
"normal", N = 300: 22 instead of 30 iterations, Ipopt call 35.0 -> 20.7 ms. The first dynamics
row, ``v_1^2 = v_0^2 + 2 a_0 \Delta s_0``, holds fixed numbers only and is replaced by fixing
``v_1`` through its bounds: as a row it has a zero gradient at a start from rest
(``v_0 = a_0 = 0`` gives ``v_1^2 = 0``), which breaks Ipopt's step computation (why an earlier
substitution was reverted). Every other dynamics row has the gradient ``-2\Delta s_i`` in its free
``a_i`` (``a_{\min} < 0 < a_{\max}``), so the rows stay independent at rest.

Initial guess (option ``init``): ``"lp"`` (default) starts from the filtered LP's solution, a
feasible point of this problem, so a converged NLP is at least as good as the LP; ``"paper"``
starts from :math:`b = \hat v_{\max}^2`, :math:`a = 0` as the authors' code does.
"""

from __future__ import annotations

import math
import time
from typing import Any, Mapping

import casadi as ca
import numpy as np

from problems.errors import UnknownNameError
from problems.obstacle_filter import ObstacleFilterResult
from problems.problem import Problem
from problems.symbolic import SymbolicGrid

from .base import FORMULATIONS, Formulation, braking_check, clip_to_bounds, objective_weights, register, state_bounds
from .result import INFEASIBLE, SOLVED, Result, make_result
from .conic import first_line, make_solver
from .solvers import SolverSpec, limit_keywords, quiet_output, split_limits
from .status import nlp_status


def nlp_numbers(problem: Problem, v_hat: np.ndarray, objective: str = "sum_b", a_end: str = "zero"):
    """Parameters and bounds of the exact NLP of ``problem`` under the ceiling ``v_hat``.

    Returns ``(p, lbx, ubx, lbg, ubg)`` for the variables ``x = [v, a]`` and the rows
    ``[dynamics 1..N-2 (N-2), jerk * ds (N-1)]`` of :class:`CompiledNLP` (equality rows have
    ``lbg == ubg``); shared with the NLOPT baseline so both solve the identical problem.
    """
    n = problem.n
    lb_b, ub_b, lb_a, ub_a = state_bounds(problem, v_hat, a_end)
    # b = v^2 exactly, so v <= v_hat is b's ceiling itself (no tolerance needed on v).
    lb_v, ub_v = np.sqrt(lb_b), np.asarray(v_hat, dtype=float).copy()
    lb_v[0] = ub_v[0] = problem.v0  # not sqrt(v0^2): for a tiny v0 it rounds above v0 (lbx > ubx)
    # v_1 follows from the fixed initial state (the dynamics row 0, dropped: see the module doc).
    # The pre-check lets b_1 miss [0, v_hat_1^2] by b_tolerance; clip it into the ceiling.
    b1 = problem.v0**2 + 2.0 * problem.a0 * problem.ds[0]
    lb_v[1] = ub_v[1] = math.sqrt(min(max(b1, 0.0), ub_v[1] ** 2))
    ds = problem.ds
    lbg = np.concatenate([np.zeros(n - 2), problem.j_min[:-1] * ds])
    ubg = np.concatenate([np.zeros(n - 2), problem.j_max[:-1] * ds])
    pval = np.concatenate([ds, objective_weights(problem, objective, v_hat)])
    return (pval, np.concatenate([lb_v, lb_a]), np.concatenate([ub_v, ub_a]), lbg, ubg)


class CompiledNLP:
    """An ``nlpsol`` built once for ``n`` grid points."""

    def __init__(self, n: int, spec: SolverSpec, solver_options: Mapping[str, Any]):
        G = SymbolicGrid(n)
        self.n = n
        # b = v^2 substituted (see the module doc): unknowns [v, a], the dynamics
        # v_{i+1}^2 - v_i^2 = 2 a_i ds_i for i >= 1 (row 0 is fixed by v_1's bounds) and the exact
        # jerk rows; the objective -sum w b becomes -sum w v^2.
        self.x = ca.vertcat(G.v, G.a)
        self.p = ca.vertcat(G.ds, G.w)
        self.f = G.in_velocity(G.progress())
        dynamics = G.in_velocity(G.dynamics())[1:]
        self.g = ca.vertcat(dynamics, G.jerk_exact_rows())
        self.limits = split_limits(solver_options)[1]
        self.solver = make_solver(spec, lambda: ca.nlpsol(
            "exact_nlp", spec.plugin, {"x": self.x, "p": self.p, "f": self.f, "g": self.g},
            spec.build_options("nlp", solver_options)))


@register
class ExactNLP(Formulation):
    name = "nlp"
    description = "exact non-convex NLP (paper eq. 5): exact jerk (a[i+1]-a[i]) sqrt(b[i]) / ds"
    klass = "nlp"
    solvers = ("ipopt",)
    defaults = {"objective": "sum_b", "init": "lp", "init_solver": None}

    def profile_objective(self, result: Result, options: Mapping[str, Any]) -> float:
        """:math:`-\\sum_i w_i b_i` of the profile (reference: the obstacle-filtered ceiling)."""
        return float(-objective_weights(result.problem, options["objective"], result.v_obstacle) @ result.b)

    def _compile(self, n: int, spec: SolverSpec, solver_options: Mapping[str, Any], a_end: str) -> CompiledNLP:
        return CompiledNLP(n, spec, solver_options)

    def initial_guess(self, problem: Problem, v_ceiling: np.ndarray, options: dict[str, Any],
                      obstacle: ObstacleFilterResult | None = None, limits: Mapping[str, Any] | None = None
                      ) -> tuple[np.ndarray, dict]:
        """``x0 = [v, a]`` and a record of where it came from.

        The LP start is solved under the same obstacle-filtered limit ``obstacle`` as the NLP
        (its ceiling ``v_f`` is then below the NLP's, so its solution is feasible for the NLP).
        """
        n = problem.n
        if options["init"] == "paper":
            v = np.asarray(v_ceiling, dtype=float).copy()
            v[0] = problem.v0
            a = np.zeros(n)
            a[0] = problem.a0
            return np.concatenate([v, a]), {"init": "paper"}
        if options["init"] != "lp":
            raise UnknownNameError(f"init {options['init']!r} is unknown: choose 'lp' or 'paper'")
        # the LP start runs under the NLP's time_limit / max_iter too (limits: their keywords)
        lp_options = dict(objective=options["objective"], a_end=options["a_end"], **(limits or {}))
        if obstacle is None:
            lp = FORMULATIONS["lp"].solve(problem, solver=options["init_solver"], **lp_options)
        else:
            lp = FORMULATIONS["lp"].solve_with_limit(problem, obstacle, solver=options["init_solver"], **lp_options)
        info = {"init": "lp", "init_status": lp.status, "init_objective": lp.objective,
                "init_time_s": lp.total_time, "init_solver": lp.solver}
        if lp.status not in ("solved", "unsafe"):  # fall back to the paper's guess, and say so
            x0, _ = self.initial_guess(problem, v_ceiling, {**options, "init": "paper"})
            info["init"] = f"paper (the LP was {lp.status}: {lp.message})"
            return x0, info
        return np.concatenate([lp.v, lp.a]), info

    def _solve(self, problem: Problem, spec: SolverSpec, solver_options: Mapping[str, Any] | None,
               options: dict[str, Any], obstacle: ObstacleFilterResult) -> Result:
        n = problem.n
        v_hat = np.asarray(obstacle.v_limit)
        feasible, diagnosis = braking_check(problem, v_hat, jerk=True)
        if not feasible:  # proven infeasible: no initial guess, no Ipopt call
            nan = np.full(n, np.nan)
            extras = {"filter_time_s": 0.0, "objective_kind": options["objective"]}
            return make_result(problem, self.name, spec.name, INFEASIBLE, f"pre-check: {diagnosis}", nan, nan,
                               objective=float("nan"), iterations=None, build_time=0.0, solve_time=0.0,
                               v_ceiling=v_hat, v_obstacle=v_hat, extras=extras)
        x0, init_info = self.initial_guess(problem, v_hat, options, obstacle, limit_keywords(solver_options))
        program, build = self.compiled(n, spec, solver_options)  # a_end is in the bounds only

        pval, lbx, ubx, lbg, ubg = nlp_numbers(problem, v_hat, options["objective"], options["a_end"])
        t2 = time.perf_counter()
        status, message, x, objective, stats = _ipopt_call(program, spec, x0, pval, lbx, ubx, lbg, ubg, n)
        # the start on the NLP's own objective (with "normalized_ref" the LP's weights are not the NLP's)
        init_objective = float(-np.dot(pval[n - 1:], x0[:n] ** 2)) if init_info.get("init") == "lp" else None
        if status == SOLVED and spec.plugin == "ipopt" and init_info.get("init") == "lp" \
                and objective > init_objective + 1e-9 * (1.0 + abs(init_objective)):
            # Ipopt pushes the start 1e-2 into the interior (bound_push, bound_frac) and can then
            # end at a local optimum worse than the feasible LP start (1 in ~1000 random problems,
            # e.g. -179.5 against the LP's -192.0). From the start kept at its bounds it finds
            # a better one (-195.2 there); the better of the two is returned.
            retry_options = {**(solver_options or {}), "ipopt": {**dict((solver_options or {}).get("ipopt", {})),
                                                                 "bound_push": 1e-8, "bound_frac": 1e-8}}
            program2, build2 = self.compiled(n, spec, retry_options)
            build += build2
            again = _ipopt_call(program2, spec, x0, pval, lbx, ubx, lbg, ubg, n)
            if again[0] == SOLVED and again[3] < objective:
                first = objective
                status, message, x, objective, stats = again
                message += (f" (re-solved with bound_push = bound_frac = 1e-8: the first point, {first:.6g}, "
                            f"was worse than the LP start, {init_objective:.6g})")
        solve_time = time.perf_counter() - t2
        finite = bool(np.all(np.isfinite(x)))
        if finite:
            x = clip_to_bounds(x, lbx, ubx)
        extras = {"filter_time_s": 0.0, "objective_kind": options["objective"], **init_info}
        b = x[:n] ** 2  # the profile is rebuilt from b, as for the other formulations
        if finite:
            b[0] = problem.v0**2  # bit-exact (v0**2 can differ from sqrt(v0**2)**2 in the last bit)
        return make_result(problem, self.name, spec.name, status, message, b, x[n:],
                           objective=objective, iterations=stats.get("iter_count"), build_time=build,
                           solve_time=solve_time, v_ceiling=v_hat, v_obstacle=v_hat, extras=extras)


def _ipopt_call(program, spec: SolverSpec, x0, pval, lbx, ubx, lbg, ubg, n: int):
    """One nlpsol call: ``(status, message, x, objective, stats)``; a solver exception is a status."""
    t0 = time.perf_counter()
    try:
        with quiet_output(spec.noisy):
            sol = program.solver(x0=x0, p=pval, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        stats = program.solver.stats()
        x = np.asarray(sol["x"]).ravel()
        objective = float(sol["f"])
    except Exception as exc:  # (MemoryError, a C++ exception): a status, never a traceback
        stats = {"return_status": f"solver error: {first_line(exc)}", "success": False}
        x, objective = np.full(2 * n, np.nan), float("nan")
    status, message = nlp_status(spec, stats, bool(np.all(np.isfinite(x))), program.limits,
                                 time.perf_counter() - t0)
    return status, message, x, objective, stats
