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

import time
from typing import Any, Mapping

import casadi as ca
import numpy as np

from problems.errors import UnknownNameError
from problems.obstacle_filter import ObstacleFilterResult
from problems.problem import Problem
from problems.model import (ACCELERATION, EXACT_JERK, FIRST_SPEED, INITIAL_ACCELERATION, TERMINAL_ACCELERATION, Model,
                            dynamics, initial_speed, speed_ceiling)

from .base import FORMULATIONS, Formulation, clip_to_bounds, register, timed_braking_check
from .result import INFEASIBLE, SOLVED, Result, make_result, no_plan
from .conic import first_line, make_solver
from .solvers import SolverSpec, limit_keywords, quiet_output, split_limits
from .program import SolverOutput, failed, finish
from .status import conic_status


#: The exact NLP as blocks: unknowns [v, a] (b = v^2 eliminated); rows: the dynamics from the
#: second segment on (the first holds fixed numbers only: ``v_1`` is fixed by its bounds,
#: :data:`problems.model.FIRST_SPEED`), then the exact jerk times ds; the rest are bounds.
MODEL = Model(unknowns=("v", "a"), blocks=(
    dynamics(first=1), speed_ceiling("v"), ACCELERATION, EXACT_JERK, initial_speed("v"), INITIAL_ACCELERATION,
    FIRST_SPEED, TERMINAL_ACCELERATION))



class CompiledNLP:
    """An ``nlpsol`` built once for ``n`` grid points."""

    def __init__(self, n: int, spec: SolverSpec, solver_options: Mapping[str, Any]):
        t = MODEL.transcribe(n)
        self.n = n
        # b = v^2 substituted (see the module doc): unknowns [v, a], the dynamics
        # v_{i+1}^2 - v_i^2 = 2 a_i ds_i for i >= 1 and the exact jerk rows; -sum w b = -sum w v^2
        self.x, self.p, self.f, self.g = t.x, t.p, t.f, t.g
        self.limits = split_limits(solver_options)[1]
        self.solver = make_solver(spec, lambda: ca.nlpsol(
            "exact_nlp", spec.plugin, {"x": self.x, "p": self.p, "f": self.f, "g": self.g},
            spec.build_options("nlp", solver_options)))


@register
class ExactNLP(Formulation):
    name = "nlp"
    description = "exact non-convex NLP (paper eq. 5): exact jerk (a[i+1]-a[i]) sqrt(b[i]) / ds"
    problem_class = "nlp"
    solvers = ("ipopt",)
    defaults = {"objective": "sum_b", "init": "lp", "init_solver": None}

    model = MODEL
    hard = MODEL.hard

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
        v_hat = np.asarray(obstacle.v_hat)
        feasible, diagnosis, precheck_s = timed_braking_check(problem, v_hat, jerk=True)
        if not feasible:  # proven infeasible: no initial guess, no Ipopt call
            extras = {"filter_time_s": 0.0, "precheck_time_s": precheck_s, "objective_kind": options["objective"]}
            return no_plan(problem, self.name, spec.name, INFEASIBLE, f"pre-check: {diagnosis}", v_ceiling=v_hat,
                           v_hat=v_hat, extras=extras)
        x0, init_info = self.initial_guess(problem, v_hat, options, obstacle, limit_keywords(solver_options))
        program, build = self.compiled(n, spec, solver_options)  # a_end is in the bounds only

        pval, lbx, ubx, lbg, ubg = self.numbers(problem, v_hat, **options)
        t2 = time.perf_counter()
        out = _ipopt_call(program, spec, x0, pval, lbx, ubx, lbg, ubg, n)
        status, message = conic_status(spec, out)
        x, objective = out.x, out.objective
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
            if again.status == SOLVED and again.objective < objective:
                first = objective
                out = again
                (status, message), x, objective = conic_status(spec, out), out.x, out.objective
                message += (f" (re-solved with bound_push = bound_frac = 1e-8: the first point, {first:.6g}, "
                            f"was worse than the LP start, {init_objective:.6g})")
        solve_time = time.perf_counter() - t2
        finite = bool(np.all(np.isfinite(x)))
        if finite:
            x = clip_to_bounds(x, lbx, ubx)
        extras = {"filter_time_s": 0.0, "precheck_time_s": precheck_s, "objective_kind": options["objective"],
                  **init_info}
        b = x[:n] ** 2  # the profile is rebuilt from b, as for the other formulations
        if finite:
            b[0] = problem.v0**2  # bit-exact (v0**2 can differ from sqrt(v0**2)**2 in the last bit)
        return make_result(problem, self.name, spec.name, status, message, b, x[n:],
                           objective=objective, iterations=out.iterations, build_time=build,
                           solve_time=solve_time, v_ceiling=v_hat, v_hat=v_hat, extras=extras)


def _ipopt_call(program, spec: SolverSpec, x0, pval, lbx, ubx, lbg, ubg, n: int, n_x: int | None = None
                ) -> SolverOutput:
    """One nlpsol call as a :class:`~formulations.program.SolverOutput`, as every LP/QP adapter
    returns: the status from the one classifier (:func:`formulations.program.finish`: Ipopt's
    ``return_status`` and ``success``, the limits of ``program.limits``), its text as the message,
    ``x = [v, a]`` (``n_x`` unknowns, ``2n`` unless given: ``nlp_time``'s ``[v, a, t]``), the
    objective, Ipopt's ``iter_count``, the call's wall time and the multipliers (CasADi's
    convention). A solver exception is a status, never a traceback."""
    t0 = time.perf_counter()
    try:
        with quiet_output(spec.noisy):
            sol = program.solver(x0=x0, p=pval, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        stats = program.solver.stats()
    except Exception as exc:  # (MemoryError, a C++ exception): a status, never a traceback
        return failed(2 * n if n_x is None else n_x, f"solver error: {first_line(exc)}", t0, program.limits, 0.0)
    iterations = stats.get("iter_count")
    return finish(np.asarray(sol["x"]).ravel(), float(sol["f"]), bool(stats.get("success", False)),
                  str(stats.get("return_status", "unknown")), None if iterations is None else int(iterations), t0,
                  program.limits, 0.0, lam_x=np.asarray(sol["lam_x"]).ravel(), lam_g=np.asarray(sol["lam_g"]).ravel())
