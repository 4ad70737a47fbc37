r"""``qp``: the pseudo-jerk quadratic program (the paper's eq. 9, after Zhang et al.).

.. math::

    \min_{b, a} -\sum_i w_i b_i + w_{smooth} \sum_i \frac{(a_{i+1} - a_i)^2}{\Delta s_i}
    \quad\text{s.t.}\quad b_{i+1} - b_i = 2 a_i \Delta s_i,\;
    0 \le b_i \le \hat v_{\max,i}^2,\; a_{\min,i} \le a_i \le a_{\max,i},

with the obstacle-filtered limit :math:`\hat v_{\max}` as ceiling, :math:`b_0 = v_0^2`,
:math:`a_0 = a_0`, :math:`a_{N-1} = 0`. There is no jerk constraint: the exact jerk is only
discouraged through the pseudo-jerk :math:`(a_{i+1}-a_i)/\Delta s_i = j_i / v_i`, which
under-weights it at high speed and over-weights it near standstill. The penalty is the
authors' code's :math:`(w_{smooth}/\Delta s)\sum (a_{i+1}-a_i)^2` written for any grid
(:meth:`problems.symbolic.SymbolicGrid.smoothness`); ``w_smooth`` defaults to the paper's 500.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from problems.obstacle_filter import ObstacleFilterResult
from problems.problem import Problem
from problems.model import (ACCELERATION, INITIAL_ACCELERATION, PSEUDO_JERK_PENALTY, TERMINAL_ACCELERATION, Model,
                            accel_of_b, dynamics, initial_speed, speed_ceiling)

from .banded_ipm import BandedIPMProgram, acceleration_eliminated
from .base import Formulation, check_weight, clip_to_bounds, register, timed_braking_check
from .conic import ConicProgram
from .proxsuite_direct import ProxsuiteProgram
from .stagewise import STAGEWISE_PLUGINS, StagewiseProgram
from .result import INFEASIBLE, Result, make_result, no_plan
from .solvers import SolverSpec
from .status import conic_status


#: The pseudo-jerk QP as blocks: unknowns [b, a], the dynamics rows; the rest are bounds.
MODEL = Model(unknowns=("b", "a"), params=("ds", "w", "w_smooth"), blocks=(
    dynamics(), speed_ceiling("b"), ACCELERATION, initial_speed("b"), INITIAL_ACCELERATION,
    TERMINAL_ACCELERATION, PSEUDO_JERK_PENALTY))



@register
class PseudoJerkQP(Formulation):
    name = "qp"
    description = "pseudo-jerk QP (paper eq. 9): smoothness penalty on da/ds, no jerk constraint"
    problem_class = "qp"
    # not HiGHS: its QP solver says "Optimal" at -0.0208 where six others agree on -4.2753 (a
    # 13-point grid with a 1e-5 m segment, tests/test_cross_solver.py; -0.0020 vs -2.2775 on another)
    solvers = ("piqp", "banded_ipm", "qpoases", "osqp", "hpipm", "fatrop", "proxqp")
    defaults = {"objective": "sum_b", "w_smooth": 500.0}
    precheck_decides = True  # no jerk row: the braking pre-check (jerk=False) is exact
    model = MODEL
    hard = MODEL.hard  # no jerk row: the exact jerk is only penalised

    def _compile(self, n: int, spec: SolverSpec, solver_options: Mapping[str, Any], a_end: str):
        if spec.interface == "native":
            # banded_ipm: the model in b alone (a from the dynamics, as the LP), whose pseudo-jerk
            # penalty is then pentadiagonal in b and its rows the a_i bounds (banded_ipm.acceleration_eliminated)
            return BandedIPMProgram(*acceleration_eliminated(MODEL.transcribe(n), a_end), spec, "qp", solver_options)
        if spec.plugin in STAGEWISE_PLUGINS:  # the same QP in the OCP form HPIPM and FATROP read
            return StagewiseProgram(n, spec, "qp", solver_options)
        t = MODEL.transcribe(n)  # x = [b, a], the dynamics rows
        program = ProxsuiteProgram if spec.plugin == "proxsuite" else ConicProgram
        return program(t.x, t.p, t.f, t.g, spec, "qp", solver_options)

    def _solve(self, problem: Problem, spec: SolverSpec, solver_options: Mapping[str, Any] | None,
               options: dict[str, Any], obstacle: ObstacleFilterResult) -> Result:
        w_smooth = check_weight("w_smooth", options["w_smooth"])
        n = problem.n
        # The QP has no jerk row: it is infeasible exactly when the acceleration limits cannot
        # slow the vehicle down in time; the exact problem may be infeasible on its jerk alone.
        feasible, diagnosis, precheck_s = timed_braking_check(problem, obstacle.v_hat, jerk=False)
        exact_feasible, exact_diagnosis, exact_s = timed_braking_check(problem, obstacle.v_hat, jerk=True) \
            if feasible else (False, diagnosis, 0.0)
        extras = {"filter_time_s": 0.0, "precheck_time_s": precheck_s + exact_s, "w_smooth": float(w_smooth),
                  "obstacle_events": obstacle.events, "objective_kind": options["objective"],
                  "exact_feasible": exact_feasible}
        if not feasible:
            return no_plan(problem, self.name, spec.name, INFEASIBLE, f"pre-check: {diagnosis}",
                           v_ceiling=obstacle.v_hat, v_hat=obstacle.v_hat, extras=extras)
        a_end = options["a_end"]
        program, build = self.compiled(n, spec, solver_options, a_end if spec.interface == "native" else "zero")
        pval, lbx, ubx, lbg, ubg = self.numbers(problem, obstacle.v_hat, **options)
        if isinstance(program, BandedIPMProgram):  # unknown b, rows a_0 .. a_{N-2}
            lbg, ubg, lbx, ubx = lbx[n:2 * n - 1], ubx[n:2 * n - 1], lbx[:n], ubx[:n]
        out = program.solve(pval, lbg, ubg, lbx, ubx)
        status, message = conic_status(spec, out)
        x = clip_to_bounds(out.x, lbx, ubx) if np.all(np.isfinite(out.x)) else out.x
        if isinstance(program, BandedIPMProgram):
            a = accel_of_b(problem, x)
            if a_end == "free":
                a[-1] = a[-2]  # as compiled
            a[0] = problem.a0  # given, not decided: its row holds to the solver's tolerance
            x = np.concatenate([x, a])
        if not exact_feasible:
            message += f" (the QP has no jerk constraint; the exact problem is infeasible: {exact_diagnosis})"
        return make_result(problem, self.name, spec.name, status, message, x[:n], x[n:],
                           objective=out.objective, iterations=out.iterations, build_time=build,
                           solve_time=out.solve_time, v_ceiling=obstacle.v_hat, v_hat=obstacle.v_hat,
                           extras=extras)
