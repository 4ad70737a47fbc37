r"""A formulation that is its model alone: blocks in, a solved profile out.

:class:`ModelFormulation` compiles its :class:`problems.model.Model` for a CasADi conic solver
and solves it under the obstacle-filtered ceiling :math:`\hat v_{\max}`: the braking pre-check
(with the jerk where the model poses a jerk limit), the blocks' numbers
(:meth:`problems.model.Model.numbers`), one solver call, round-off projected onto the bounds,
and the profile :math:`(b, a)` read from the unknowns (``a`` from ``b`` through the dynamics
where it is eliminated, ``b = v^2`` where ``v`` is the unknown). Scalar unknowns (such as the
L-infinity bound :math:`\psi`) are reported in ``Result.extras`` under their names. The verdict
and the profile's objective come from the same blocks (:mod:`formulations.verdict`).
Adding such a formulation is one subclass listing its blocks and one ``@register``
(README, "Add a formulation"); ``qp_linf`` is one.
"""

from __future__ import annotations

from typing import Any, ClassVar, Mapping

import numpy as np

from problems.model import accel_of_b
from problems.obstacle_filter import ObstacleFilterResult
from problems.problem import Problem

from .base import Formulation, check_weight, clip_to_bounds, timed_braking_check
from .conic import ConicProgram
from .result import INFEASIBLE, Result, make_result, no_plan
from .solvers import SolverSpec
from .status import conic_status


class ModelFormulation(Formulation):
    """A :class:`Formulation` given by ``model`` alone (conic solvers; see the module docstring)."""

    #: Options that are penalty weights: each must be a finite number >= 0.
    weights: ClassVar[tuple[str, ...]] = ("w_smooth",)

    def _compile(self, n: int, spec: SolverSpec, solver_options: Mapping[str, Any], a_end: str) -> ConicProgram:
        t = self.model.transcribe(n)  # a_end is in the bounds only
        return ConicProgram(t.x, t.p, t.f, t.g, spec, self.problem_class, solver_options)

    def _solve(self, problem: Problem, spec: SolverSpec, solver_options: Mapping[str, Any] | None,
               options: dict[str, Any], obstacle: ObstacleFilterResult) -> Result:
        extras: dict[str, Any] = {"filter_time_s": 0.0, "objective_kind": options["objective"]}
        for key in self.weights:
            if key in options:
                extras[key] = check_weight(key, options[key])
        n = problem.n
        v_hat = np.asarray(obstacle.v_hat, dtype=float)
        common = dict(v_ceiling=v_hat, v_hat=v_hat, extras=extras)
        feasible, diagnosis, extras["precheck_time_s"] = timed_braking_check(problem, v_hat, jerk="j" in self.hard)
        if not feasible:
            return no_plan(problem, self.name, spec.name, INFEASIBLE, f"pre-check: {diagnosis}", **common)
        program, build = self.compiled(n, spec, solver_options)
        pval, lbx, ubx, lbg, ubg = self.numbers(problem, v_hat, **options)
        out = program.solve(pval, lbg, ubg, lbx, ubx)
        status, message = conic_status(spec, out)
        # (a program that derives some unknowns from others projects its own point: qp_linf's banded_ipm)
        clip = getattr(program, "clip", clip_to_bounds)
        x = clip(out.x, lbx, ubx) if np.all(np.isfinite(out.x)) else out.x
        parts = self.model.unpack(x, n)
        b = parts["b"] if "b" in parts else parts["v"] ** 2
        if "a" in parts:
            a = parts["a"]
        else:
            a = accel_of_b(problem, b, options["a_end"])
            a[0] = problem.a0  # given, not decided: its row holds to the solver's tolerance
        extras.update({k: float(v[0]) for k, v in parts.items() if v.size == 1})
        return make_result(problem, self.name, spec.name, status, message, b, a,
                           objective=out.objective, iterations=out.iterations, build_time=build,
                           solve_time=out.solve_time, **common)
