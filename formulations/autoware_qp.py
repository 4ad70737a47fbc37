r"""``autoware_qp``: Autoware's jerk-filtered smoother, the paper's production descendant.

As ``autoware_velocity_smoother``'s ``JerkFilteredSmoother`` poses it (read from its public
code; see ``../shared/anchors.md`` section 3), with unknowns
:math:`x = [b, a, \sigma_v, \sigma_a, \sigma_j]`:

.. math::

    \min\; -\sum_i \frac{\Delta s_i}{\max(\hat v_{\max,i}, 0.1)^2} b_i
      + w_j \sum_i \frac{\big((a_{i+1} - a_i)\, v_{ref,i}\big)^2}{\Delta s_i}
      + w_v \sum_i \sigma_{v,i}^2 + w_a \sum_i \sigma_{a,i}^2 + w_{jk} \sum_i \sigma_{j,i}^2

subject to :math:`b_{i+1} - b_i = 2 a_i \Delta s_i` and the *soft* limits

.. math::

    0 \le b_i - \sigma_{v,i} \le \hat v_{\max,i}^2,\quad
    a_{\min,i} \le a_i - \sigma_{a,i} \le a_{\max,i},\quad
    j_{\min,i}\Delta s_i \le (a_{i+1}-a_i)\, v_{ref,i} - \sigma_{j,i}\Delta s_i \le j_{\max,i}\Delta s_i,

with :math:`b_0 = v_0^2`, :math:`a_0 = a_0`, the last acceleration as ``a_end`` says, and the
acceleration fixed to 0 where the ceiling is 0 (a stop point). :math:`\hat v_{\max}` is the
obstacle-filtered limit and :math:`v_{ref,i} = (v_{f,i} + v_{f,i+1})/2` the mean of the
jerk-filtered velocity over the segment. Nothing bounds ``b`` from below but the soft row, so
``b`` may go (slightly) negative, as in Autoware; the slacks are free and penalised
quadratically, so every limit can be broken at a price: whatever the solver says, the result is
judged on the exact constraints (``metrics``), which is what this formulation is here to show.

Weights: ``weights="default"`` (the smoother's parameter file: jerk 10, over_v 1e5, over_a 5000,
over_j 2000) or ``"launch"`` (the production override: 0.1, 1e4, 500, 200), or each one given
as ``w_jerk``, ``w_over_v``, ``w_over_a``, ``w_over_j``.

As blocks (:mod:`problems.model`): the dynamics, :data:`~problems.model.STOP_POINTS`, the initial
state and the terminal condition, :data:`~problems.model.MEAN_JERK_COST` and the three soft limits
with squared slacks (``QUADRATIC_SOFT_SPEED``, ``_ACCELERATION``, ``_JERK``); the block numbers
(:class:`problems.model.Numbers`) carry Autoware's progress weights as ``weights``, ``w_jerk`` as
``w_smooth``, the three slack weights as ``w_slack`` and :math:`v_f` as ``v_f`` (its mean over
a segment is the parameter ``v_mid``). The program and numbers are those of the hand-written form
these blocks replaced, bit for bit (``tests/test_autoware_blocks.py``).
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from problems.errors import UnknownNameError
from problems.model import (INITIAL_ACCELERATION, MEAN_JERK_COST, QUADRATIC_SOFT_ACCELERATION, QUADRATIC_SOFT_JERK,
                            QUADRATIC_SOFT_SPEED, STOP_POINTS, TERMINAL_ACCELERATION, Model, Numbers, dynamics,
                            initial_speed)
from problems.obstacle_filter import ObstacleFilterResult
from problems.problem import Problem

from .base import Formulation, check_weight, register
from .conic import ConicProgram
from .lp import prefilter
from .result import FAILED, INFEASIBLE, Result, make_result, no_plan
from .solvers import SolverSpec
from .status import conic_status

#: Autoware's weights: the smoother's parameter file and the production launch override.
WEIGHTS = {"default": (10.0, 1e5, 5000.0, 2000.0), "launch": (0.1, 1e4, 500.0, 200.0)}

#: Autoware's QP as blocks: unknowns [b, a, sv, sa, sj]; rows the dynamics (= 0), then the soft
#: speed (b - sv in [0, v_hat^2]), acceleration and jerk rows; the rest are bounds (b_0, a_0, the
#: stop points' a = 0, a_{N-1} = 0 with a_end="zero"). The costs in the hand-written order: the
#: jerk, then the slacks of v, a and j.
MODEL = Model(unknowns=("b", "a", "sv", "sa", "sj"),
              params=("ds", "w", "v_mid", "w_smooth", "w_slack_v", "w_slack_a", "w_slack_j"),
              blocks=(dynamics(), STOP_POINTS, initial_speed("b"), INITIAL_ACCELERATION, TERMINAL_ACCELERATION,
                      MEAN_JERK_COST, QUADRATIC_SOFT_SPEED, QUADRATIC_SOFT_ACCELERATION, QUADRATIC_SOFT_JERK))


@register
class AutowareQP(Formulation):
    name = "autoware_qp"
    description = "Autoware's JerkFilteredSmoother: soft v/a/j limits, jerk as a cost with v_ref = mean v_f"
    problem_class = "qp"
    # not HiGHS: its QP solver answers "Optimal" far from the optimum on the pseudo-jerk QP
    # (formulations/qp.py) and "Not Set" on this one's normal
    solvers = ("piqp", "qpoases", "osqp")
    # (its objective is its own: the "objective" option only says so)
    defaults = {"objective": "sum_b", "weights": "default", "w_jerk": None, "w_over_v": None, "w_over_a": None,
                "w_over_j": None}
    model = MODEL
    hard = MODEL.hard  # none: v, a and j are softened, as Autoware's smoother does

    def context(self, problem: Problem, ceiling: np.ndarray, options: Mapping[str, Any],
                v_f: np.ndarray | None = None) -> Numbers:
        """The blocks' numbers under the obstacle-filtered ``ceiling`` :math:`\\hat v_{\\max}` with the
        jerk reference ``v_f`` (:math:`v_f`; default the ceiling): Autoware's progress weights
        :math:`\\Delta s_i / \\max(\\hat v_{\\max,i}, 0.1)^2` (the last point weighed by the last
        segment), ``w_jerk`` as ``w_smooth`` and ``(w_over_v, w_over_a, w_over_j)`` as ``w_slack``."""
        ceiling = np.asarray(ceiling, dtype=float)
        ds = problem.ds
        w_jerk, *w_slack = self.weights({**self.defaults, **options})
        return Numbers(ceiling=ceiling, weights=np.concatenate([ds, ds[-1:]]) / np.maximum(ceiling, 0.1) ** 2,
                       v_f=ceiling if v_f is None else np.asarray(v_f, dtype=float), w_smooth=w_jerk,
                       a_end=options.get("a_end", "zero"), w_slack=tuple(w_slack))

    def _compile(self, n: int, spec: SolverSpec, solver_options: Mapping[str, Any], a_end: str):
        t = MODEL.transcribe(n)  # a_end is in the bounds only
        return ConicProgram(t.x, t.p, t.f, t.g, spec, "qp", solver_options)

    def weights(self, options: Mapping[str, Any]) -> tuple[float, float, float, float]:
        """``(w_jerk, w_over_v, w_over_a, w_over_j)`` from the options (validated)."""
        preset = options["weights"]
        if preset not in WEIGHTS:
            raise UnknownNameError(f"weights {preset!r} is unknown: choose one of {', '.join(WEIGHTS)}")
        out = []
        for key, base in zip(("w_jerk", "w_over_v", "w_over_a", "w_over_j"), WEIGHTS[preset]):
            out.append(check_weight(key, base if options[key] is None else options[key]))
        return tuple(out)

    def _solve(self, problem: Problem, spec: SolverSpec, solver_options: Mapping[str, Any] | None,
               options: dict[str, Any], obstacle: ObstacleFilterResult) -> Result:
        w = self.weights(options)
        n, ds = problem.n, problem.ds
        obstacle, jerk, extras = prefilter(problem, obstacle)
        v_hat = np.asarray(obstacle.v_hat, dtype=float)
        v_f = np.asarray(jerk.v_f, dtype=float)
        extras.update({"objective_kind": "autoware", "weights": w})
        common = dict(v_ceiling=v_hat, v_hat=v_hat, v_f=v_f, extras=extras)
        if problem.v0**2 + 2.0 * problem.a0 * ds[0] < 0:  # no slack moves b_1: a0 is held over it
            return no_plan(problem, self.name, spec.name, INFEASIBLE,
                           f"a0 = {problem.a0:g} m/s^2 stops v0 = {problem.v0:g} m/s within the first segment", **common)
        program, build = self.compiled(n, spec, solver_options)
        build += extras["filter_build_time_s"]
        pval, lbx, ubx, lbg, ubg = MODEL.numbers(problem, self.context(problem, v_hat, options, v_f))
        out = program.solve(pval, lbg, ubg, lbx, ubx)
        status, message = conic_status(spec, out)
        if status == INFEASIBLE:
            # any a with its fixed values gives a b through the dynamics (b is free) and every
            # limit has a slack: past the check above this QP always has a point. PIQP and OSQP
            # called it infeasible where the penalties reach 1e8 (HiGHS and qpOASES solved it).
            status, message = FAILED, (f"{message}: not so, Autoware's QP has a feasible point by construction "
                                       f"(free b, a slack on every limit), the solver failed numerically")
        x = out.x
        b, a = x[:n].copy(), x[n:2 * n].copy()
        if np.all(np.isfinite(x)):
            b[0], a[0] = problem.v0**2, problem.a0
            sv, sa, sj = x[2 * n:3 * n], x[3 * n:4 * n], x[4 * n:]
            extras.update({"slack_v_max": float(np.max(np.abs(sv))), "slack_a_max": float(np.max(np.abs(sa))),
                           "slack_j_max": float(np.max(np.abs(sj))), "b_min": float(np.min(b))})
        return make_result(problem, self.name, spec.name, status, message, b, a, objective=out.objective,
                           iterations=out.iterations, build_time=build, solve_time=out.solve_time, **common)
