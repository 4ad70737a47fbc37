r"""``lp``: the filtered linear program (the paper's eq. 16).

Pipeline: velocity-limit filter (obstacles -> :math:`\hat v_{\max}`), forward/backward jerk
filter (:math:`\hat v_{\max}` -> :math:`v_f`), then

.. math::

    \min_{b, a} -\sum_i w_i b_i \quad\text{s.t.}\quad
    b_{i+1} - b_i = 2 a_i \Delta s_i,\quad 0 \le b_i \le v_{f,i}^2,\quad
    a_{\min,i} \le a_i \le a_{\max,i},\quad
    j_{\min,i}\Delta s_i \le (a_{i+1} - a_i)\, v_{f,i} \le j_{\max,i}\Delta s_i,

with :math:`b_0 = v_0^2`, :math:`a_0 = a_0`, :math:`a_{N-1} = 0`.

The dynamics are solved for the acceleration, :math:`a_i = (b_{i+1} - b_i)/(2\Delta s_i)`
(:meth:`problems.symbolic.SymbolicGrid.accel_of_b`), so ``b`` is the only unknown: N columns and
2(N-1) rows of first and second differences, about half the simplex iterations of the
``[b, a]`` form with the same feasible set. The jerk rows are posed as bounds on the
pseudo-jerk, :math:`j_{\min,i} / v_{f,i} \le (a_{i+1} - a_i)/\Delta s_i \le j_{\max,i} / v_{f,i}`
(the same set for :math:`v_{f,i} > 0`; no row where :math:`v_{f,i} = 0`, as in eq. 16), so that the
constraint matrix depends on the grid only and :math:`v_f` enters the bounds: a new solve on the
same grid changes numbers in vectors, never in the matrix (what lets ``banded_simplex`` and
``highspy`` re-solve warm). The bounds are clipped to the range the acceleration bounds already
allow, which keeps them finite. Rows in these units (1/s^2) stay of order one on any grid,
where the increments themselves shrink with ds: on a 30 m road with 10 000 points PIQP needs
172 instead of 548 ms for the same LP.

Because
:math:`\sqrt{b_i} \le v_{f,i}`, the exact jerk :math:`(a_{i+1}-a_i)\sqrt{b_i}/\Delta s_i` lies
between :math:`j_{\min,i}\sqrt{b_i}/v_{f,i}` and :math:`j_{\max,i}\sqrt{b_i}/v_{f,i}`: within the
limits (eq. 17), so the LP's solution is feasible for the exact problem.
"""

from __future__ import annotations

import time
from typing import Any, Mapping

import numpy as np

from problems.errors import UnknownNameError
from problems.jerk_filter import ensure_compiled, jerk_filter_problem
from problems.obstacle_filter import ObstacleFilterResult
from problems.problem import Problem
from problems.model import (ACCELERATION, INITIAL_ACCELERATION, LINEARISED_JERK, TERMINAL_ACCELERATION, CrossedBounds,
                            Model, accel_of_b, dynamics, initial_speed, speed_ceiling)

from .base import Formulation, clip_to_bounds, obstacle_limit, register, timed_braking_check
from .banded_ipm import BandedIPMProgram
from .banded_simplex import BandedSimplexProgram
from .conic import ConicProgram
from .highs_direct import HighsDirectProgram
from .proxsuite_direct import ProxsuiteProgram
from .stagewise import STAGEWISE_PLUGINS, StagewiseProgram
from .result import INFEASIBLE, Result, make_result, no_plan
from .solvers import SolverSpec
from .status import conic_status
from problems.metrics import profile_from


def prefilter(problem: Problem, obstacle: ObstacleFilterResult | None = None, obstacle_model: str = "safe"):
    """Both pre-filters of the filtered LP, timed apart: ``(obstacle, jerk, extras)``.

    ``obstacle`` is the obstacle-filtered limit to use (default: the first pass of
    ``obstacle_model``, :func:`formulations.base.obstacle_limit`). ``extras`` holds
    ``obstacle_filter_time_s`` (0 when ``obstacle`` is given), ``jerk_filter_time_s``,
    ``filter_time_s``, the obstacle events, the jerk-filter result and
    ``filter_build_time_s`` (the jerk filter's one-off compilation for this grid size, which
    callers add to their build time).
    """
    compile_s = ensure_compiled(problem.n)  # a one-off per grid size: build time, not filter time
    t0 = time.perf_counter()
    if obstacle is None:
        obstacle = obstacle_limit(problem, obstacle_model)
    t1 = time.perf_counter()
    jerk = jerk_filter_problem(problem, obstacle.v_hat)
    t2 = time.perf_counter()
    extras: dict[str, Any] = {"obstacle_filter_time_s": t1 - t0, "jerk_filter_time_s": t2 - t1,
                              "filter_time_s": t2 - t0, "obstacle_events": obstacle.events, "jerk_filter": jerk,
                              "filter_build_time_s": compile_s}
    return obstacle, jerk, extras


#: The filtered LP as blocks: b alone is unknown (a from the dynamics), the acceleration rows
#: a_0 .. a_{N-2} (a_0 fixed by the initial state, a_{N-1} = 0 eliminated), then the linearised jerk.
MODEL = Model(unknowns=("b",), blocks=(
    dynamics(), speed_ceiling("b"), ACCELERATION, initial_speed("b"), INITIAL_ACCELERATION,
    TERMINAL_ACCELERATION, LINEARISED_JERK))


# the LP's own adapters (by plugin name; the rest go through CasADi's conic interface), and
# those that keep a basis between solves for ``warm_start``
_PROGRAMS = {"highspy": HighsDirectProgram, "banded_ipm": BandedIPMProgram, "banded_simplex": BandedSimplexProgram,
             "proxsuite": ProxsuiteProgram}
_WARM = (HighsDirectProgram, BandedSimplexProgram)


@register
class FilteredLP(Formulation):
    name = "lp"
    description = "filtered LP (paper eq. 16): obstacle filter + jerk filter + linearised jerk"
    problem_class = "lp"
    solvers = ("banded_simplex", "highspy", "banded_ipm", "highs", "piqp", "clp", "qpoases", "hpipm", "fatrop", "proxqp")
    defaults = {"objective": "sum_b", "warm_start": False}

    model = MODEL
    hard = MODEL.hard

    def options_for_other_solver(self, options: dict[str, Any]) -> dict[str, Any]:
        """A fallback starts cold: a warm start is the first solver's basis, not the problem's."""
        return {**options, "warm_start": False}

    def _compile(self, n: int, spec: SolverSpec, solver_options: Mapping[str, Any], a_end: str):
        if spec.plugin in STAGEWISE_PLUGINS:  # the same LP in the OCP form HPIPM and FATROP read
            return StagewiseProgram(n, spec, "lp", solver_options)
        t = MODEL.transcribe(n)  # x = b; rows [a_0 .. a_{N-2}, pseudo-jerk da/ds (rows of O(1))]
        program = _PROGRAMS.get(spec.plugin, ConicProgram)
        return program(t.x, t.p, t.f, t.g, spec, "lp", solver_options)

    def _solve(self, problem: Problem, spec: SolverSpec, solver_options: Mapping[str, Any] | None,
               options: dict[str, Any], obstacle: ObstacleFilterResult) -> Result:
        n = problem.n
        obstacle, jerk, extras = prefilter(problem, obstacle)
        extras["objective_kind"] = options["objective"]
        common = dict(v_hat=obstacle.v_hat, v_f=jerk.v_f, extras=extras)
        if not jerk.feasible:
            return no_plan(problem, self.name, spec.name, INFEASIBLE, f"jerk filter: {jerk.diagnosis}",
                           v_ceiling=jerk.v_f, **common)

        program, build = self.compiled(n, spec, solver_options)  # a_end is in the bounds only
        build += extras["filter_build_time_s"]
        v_f = np.asarray(jerk.v_f)
        ctx = self.context(problem, v_f, options)
        try:
            pval, lbx, ubx, lbg, ubg = MODEL.numbers(problem, ctx)
        except CrossedBounds as proof:  # a row no point can meet is a proof; the solvers would refuse it
            return no_plan(problem, self.name, spec.name, INFEASIBLE, f"pre-check: {proof}", build_time=build,
                           v_ceiling=v_f, **common)
        warm = bool(options.get("warm_start", False))
        if warm and not isinstance(program, _WARM):
            raise UnknownNameError(f"warm_start needs the solver 'banded_simplex' or 'highspy' (got {spec.name!r})")
        if isinstance(program, _WARM):
            out = program.solve(pval, lbg, ubg, lbx, ubx, warm=warm)
        else:
            out = program.solve(pval, lbg, ubg, lbx, ubx)
        status, message = conic_status(spec, out)
        if status == INFEASIBLE:  # say why when the shared pre-check can tell
            feasible, diagnosis, extras["precheck_time_s"] = timed_braking_check(problem, v_f, jerk=True)
            if not feasible:
                message += f" ({diagnosis})"
        b = clip_to_bounds(out.x, lbx, ubx) if np.all(np.isfinite(out.x)) else out.x
        a = accel_of_b(problem, b, options["a_end"])
        a[0] = problem.a0  # given, not decided: its row holds to the solver's tolerance
        if b is not out.x and np.any(b != out.x):
            # The projection moves b by round-off, which the second differences of a 1 mm
            # segment turn into 1e-4 m/s^3 beyond the jerk limit: keep the solver's own point
            # where it meets the verdict's checks and the projected one does not.
            a_raw = accel_of_b(problem, out.x, options["a_end"])
            a_raw[0] = problem.a0
            if MODEL.breaches(problem, profile_from(problem, b, a), ctx) \
                    and not MODEL.breaches(problem, profile_from(problem, out.x, a_raw), ctx):
                b, a = out.x, a_raw
        return make_result(problem, self.name, spec.name, status, message, b, a,
                           objective=out.objective, iterations=out.iterations, build_time=build,
                           solve_time=out.solve_time, v_ceiling=v_f, **common)
