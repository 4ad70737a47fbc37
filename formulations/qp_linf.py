r"""``qp_linf``: the L-infinity pseudo-jerk variant (Autoware's ``LinfPseudoJerkSmoother``).

One bound :math:`\psi` on every pseudo-jerk, penalised linearly, instead of the QP's sum of
squares:

.. math::

    \min_{b, a, \psi} -\sum_i w_i b_i + w_{smooth}\, \psi \quad\text{s.t.}\quad
    b_{i+1} - b_i = 2 a_i \Delta s_i,\;
    -\psi \le \frac{a_{i+1} - a_i}{\Delta s_i} \le \psi,\;
    0 \le b_i \le \hat v_{\max,i}^2,\; a_{\min,i} \le a_i \le a_{\max,i},

with the obstacle-filtered ceiling :math:`\hat v_{\max}`, :math:`b_0 = v_0^2`, :math:`a_0 = a_0` and
the last acceleration as ``a_end`` says. It is a linear program (so the LP solvers take it).
Like the QP it has no jerk constraint: the exact jerk, the pseudo-jerk times :math:`\sqrt{b}`,
is within :math:`[-\psi \sqrt{b}, \psi \sqrt{b}]` and so within its limits only where
:math:`\psi \sqrt{b} \le j`. ``w_smooth`` defaults to
Autoware's 200 (its ``pseudo_jerk_weight`` for this smoother); Autoware's version also
softens v and a with slacks (``over_v`` 1e5, ``over_a`` 5000), which ``lp_soft`` and
``autoware_qp`` show for the other forms, so this one keeps them hard, as ``qp`` does.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from problems.errors import ProblemError
from problems.obstacle_filter import ObstacleFilterResult
from problems.problem import Problem
from problems.model import (ACCELERATION, INITIAL_ACCELERATION, LINF_BOUND, LINF_PSEUDO_JERK, TERMINAL_ACCELERATION,
                            Model, dynamics, initial_speed, speed_ceiling)

from .base import Formulation, braking_check, clip_to_bounds, register
from .conic import ConicProgram
from .result import INFEASIBLE, Result, make_result
from .solvers import SolverSpec
from .status import conic_status

#: The L-infinity pseudo-jerk LP as blocks: unknowns [b, a, psi]; rows: the dynamics (= 0), then
#: pj - psi (<= 0) and pj + psi (>= 0); the rest are bounds.
MODEL = Model(unknowns=("b", "a", "psi"), params=("ds", "w", "w_smooth"), blocks=(
    dynamics(), speed_ceiling("b"), ACCELERATION, initial_speed("b"), INITIAL_ACCELERATION,
    TERMINAL_ACCELERATION, LINF_PSEUDO_JERK, LINF_BOUND))


@register
class LinfPseudoJerk(Formulation):
    name = "qp_linf"
    description = "L-infinity pseudo-jerk (Autoware's LinfPseudoJerkSmoother): one bound psi on |da/ds|, weighted"
    klass = "lp"
    solvers = ("highs", "piqp", "clp", "qpoases")
    defaults = {"objective": "sum_b", "w_smooth": 200.0}
    model = MODEL
    hard = MODEL.hard  # no jerk row, as the QP

    def _compile(self, n: int, spec: SolverSpec, solver_options: Mapping[str, Any], a_end: str):
        t = MODEL.transcribe(n)
        return ConicProgram(t.x, t.p, t.f, t.g, spec, "lp", solver_options)

    def _solve(self, problem: Problem, spec: SolverSpec, solver_options: Mapping[str, Any] | None,
               options: dict[str, Any], obstacle: ObstacleFilterResult) -> Result:
        w = options["w_smooth"]
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w) or w < 0:
            raise ProblemError("w_smooth", f"must be a finite number >= 0, got {w!r}")
        n = problem.n
        v_hat = np.asarray(obstacle.v_limit, dtype=float)
        extras: dict[str, Any] = {"filter_time_s": 0.0, "w_smooth": float(w), "objective_kind": options["objective"]}
        common = dict(v_ceiling=v_hat, v_obstacle=v_hat, extras=extras)
        feasible, diagnosis = braking_check(problem, v_hat, jerk=False)  # no jerk row, as the QP
        if not feasible:
            nan = np.full(n, np.nan)
            return make_result(problem, self.name, spec.name, INFEASIBLE, f"pre-check: {diagnosis}", nan, nan,
                               objective=float("nan"), iterations=None, build_time=0.0, solve_time=0.0, **common)
        program, build = self.compiled(n, spec, solver_options)  # a_end is in the bounds only
        pval, lbx, ubx, lbg, ubg = self.numbers(problem, v_hat, **options)
        out = program.solve(pval, lbg, ubg, lbx, ubx)
        status, message = conic_status(spec, out)
        x = clip_to_bounds(out.x, lbx, ubx) if np.all(np.isfinite(out.x)) else out.x
        extras["psi"] = float(x[-1])
        return make_result(problem, self.name, spec.name, status, message, x[:n], x[n:2 * n],
                           objective=out.objective, iterations=out.iterations, build_time=build,
                           solve_time=out.solve_time, **common)
