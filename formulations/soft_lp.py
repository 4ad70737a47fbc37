r"""``lp_soft``: the filtered LP with L1 slacks on velocity, acceleration and jerk.

The hard LP (:mod:`formulations.lp`) is infeasible when the vehicle cannot slow down in time.
This variant always returns the *closest* profile instead, as the authors' soft LP (weight
1000) and Autoware's ``JerkFilteredSmoother`` (``slack_v``, ``slack_a``, ``slack_j``) do:

.. math::

    \min_{b, a, \sigma} -\sum_i w_i b_i + w_v \sum_i \sigma^v_i + w_a \sum_i \sigma^a_i
    + w_j \sum_i \sigma^j_i \quad\text{s.t.}\quad b_{i+1} - b_i = 2 a_i \Delta s_i,\;
    0 \le b_i \le v_{c,i}^2 + \sigma^v_i,\;
    a_{\min,i} - \sigma^a_i \le a_i \le a_{\max,i} + \sigma^a_i,

.. math::

    (j_{\min,i} - \sigma^j_i)\Delta s_i \le (a_{i+1} - a_i)\, v_{f,i}
    \le (j_{\max,i} + \sigma^j_i)\Delta s_i,\qquad \sigma \ge 0,

with the ceiling :math:`v_c = \min(v_f, \hat v_{\max})` (the jerk-filtered velocity where the
filter is feasible, the obstacle-filtered limit where its braking rollout exceeds it) and the
jerk reference :math:`v_f` of the jerk filter. An L1 penalty is exact once its weight exceeds
the multipliers of the rows it softens: then, where the hard LP is feasible, every slack stays
at 0 and the profile is the hard LP's. The speed slack lives in ``b = v^2``, where a point with
a zero limit has a large multiplier: the authors' 1000 let the solver buy 0.017 m/s over a zero
limit for progress (found by the property tests), so ``w_slack_v`` defaults to Autoware's 1e5.
``w_slack_a`` and ``w_slack_j`` default to 1e5 too: with the authors' 1000, a single point with
a low ``a_max`` inside a jerk-limited ramp (a bottleneck whose multiplier is ~1000: every later
point gains from it) was bought over by 0.02 m/s^2 for 0.16 of progress on a feasible problem
(found by 2000-example property runs). Smaller weights trade limits for progress on purpose
(see ``test_soft_weights_trade_off``).
``b_0``, ``a_0`` and ``a_{N-1} = 0`` stay hard.

With ``solver="banded_ipm"`` the same LP is posed in ``b`` alone, as the hard LP is
(:mod:`formulations.lp`): :math:`a_i = (b_{i+1} - b_i)/(2\Delta s_i)` (:math:`a_{N-1} = 0`), and every
softened limit is one *soft row* of :class:`~formulations.banded_ipm.BandedIPMProgram` whose
violation costs its weight,

.. math::

    \min_b -\sum_i w_i b_i + w_v \sum_i (b_i - v_{c,i}^2)_+
    + w_a \sum_i \mathrm{dist}(a_i, [a_{\min,i}, a_{\max,i}])
    + w_j \sum_i \mathrm{dist}\Big(\frac{(a_{i+1} - a_i)\, v_{f,i}}{\Delta s_i}, [j_{\min,i}, j_{\max,i}]\Big)
    \quad\text{s.t.}\quad b \ge 0,\; b_0 = v_0^2,\; a_0 = a_0,

which is the problem above with the slacks minimised out (at the optimum each slack is the
violation of its row; the jerk rows divided by :math:`\Delta s_i > 0`, which leaves the slack's
scale alone). Each row touches at most three consecutive ``b``, so the interior point's normal
equations stay pentadiagonal: O(N) per iteration instead of a general sparse factorisation.
The rows at ``b_0`` (and ``b_1``, fixed by ``a_0``) are constants and enter the objective as such.

The status is that of the solver on the *softened* problem; the violations it needed are in
``Result.extras`` (``violations``, ``slack_v``/``slack_a``/``slack_j``, ``softened``), in the
message, and measured on the exact constraints in ``Result.metrics``.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from problems.obstacle_filter import ObstacleFilterResult
from problems.problem import Problem
from problems.metrics import profile_from
from problems.model import (INITIAL_ACCELERATION, NONNEGATIVE_SPEED, SLACK_BOUNDS, SOFT_ACCELERATION, SOFT_JERK,
                            SOFT_SPEED, TERMINAL_ACCELERATION, Model, Numbers, accel_of_b, dynamics,
                            initial_speed)

from .base import Formulation, b_tolerance, check_weight, register
from .conic import ConicProgram
from .banded_ipm import BandedIPMProgram, slacks_eliminated
from .lp import prefilter
from .result import INFEASIBLE, SOLVED, Result, make_result, no_plan
from .verdict import OBJ_RTOL
from .solvers import SolverSpec
from .status import conic_status

#: Slack below which a constraint counts as met (solver round-off).
SLACK_TOL = 1e-7


#: The soft LP's ``[b, a, sv, sa, sj]`` form as blocks: rows the dynamics (= 0), the soft jerk
#: (<= j_max ds, >= j_min ds), the soft acceleration (<= a_max, >= a_min), the soft speed (<= v_c^2).
MODEL = Model(unknowns=("b", "a", "sv", "sa", "sj"), params=("ds", "v_f", "w", "w_slack_v", "w_slack_a", "w_slack_j"),
              blocks=(dynamics(), NONNEGATIVE_SPEED, initial_speed("b"), INITIAL_ACCELERATION, TERMINAL_ACCELERATION,
                      SOFT_JERK, SOFT_ACCELERATION, SOFT_SPEED) + SLACK_BOUNDS)


@register
class SoftLP(Formulation):
    name = "lp_soft"
    description = "filtered LP with L1 slacks on v, a, j (authors' soft LP / Autoware): the closest profile"
    problem_class = "lp"
    # banded_ipm first: 1.4-1.9 ms at N = 300 on the built-ins (HiGHS 6-10 ms, PIQP 5-6.5 ms), the same
    # optimum to ~1e-9 (certified 1e-8) and O(N) per iteration; without a C compiler HiGHS is the default
    solvers = ("banded_ipm", "highs", "piqp", "clp", "qpoases")
    defaults = {"objective": "sum_b", "w_slack_v": 1e5, "w_slack_a": 1e5, "w_slack_j": 1e5}
    model = MODEL
    hard = MODEL.hard  # none: v, a and j are softened, what they needed is in the message and extras
    weights_reference = "v_f"  # "normalized_ref" weighs with v_f, the ceiling is min(v_f, v_hat)

    def proven_feasible(self, problem: Problem, result: Result, options: Mapping[str, Any]) -> str:
        r"""Only ``b_0``, ``a_0``, ``a_{N-1}`` and ``b >= 0`` are hard: with
        :math:`b_1 = v_0^2 + 2 a_0 \Delta s_0 \ge 0` the point ``a_i = 0`` for ``i >= 1`` (``b``
        constant from ``b_1`` on) meets them, and every softened limit has its slack; so a
        solver's ``infeasible`` past that is a solver failure (formulations.base)."""
        b1 = problem.v0**2 + 2.0 * problem.a0 * problem.ds[0]
        if b1 >= 0.0:
            return (f"the soft LP has a point whenever b_1 = v0^2 + 2 a0 ds_0 >= 0 (here {b1:.6g} m^2/s^2): "
                    f"a = 0 after the first segment, a slack for every limit")
        return ""

    def _compile(self, n: int, spec: SolverSpec, solver_options: Mapping[str, Any], a_end: str):
        if spec.interface == "native":
            return self._compile_banded(n, spec, solver_options, a_end)
        t = MODEL.transcribe(n)
        return ConicProgram(t.x, t.p, t.f, t.g, spec, "lp", solver_options)

    @staticmethod
    def _compile_banded(n: int, spec: SolverSpec, solver_options: Mapping[str, Any],
                        a_end: str = "zero") -> BandedIPMProgram:
        """The b-only form with soft rows (module docstring), derived from :data:`MODEL`
        (:func:`formulations.banded_ipm.slacks_eliminated`); ``program.form.bounds`` maps the
        model's numbers to its rows ``[a_0, jerk, a, b]``."""
        form = slacks_eliminated(MODEL.transcribe(n), a_end)
        program = BandedIPMProgram(form.x, form.p, form.f, form.g, spec, "lp", solver_options, soft=form.soft)
        program.form = form
        return program

    def _solve(self, problem: Problem, spec: SolverSpec, solver_options: Mapping[str, Any] | None,
               options: dict[str, Any], obstacle: ObstacleFilterResult) -> Result:
        weights = [check_weight(key, options[key], positive=True) for key in ("w_slack_v", "w_slack_a", "w_slack_j")]
        n = problem.n
        obstacle, jerk, extras = prefilter(problem, obstacle)
        v_f = np.asarray(jerk.v_f, dtype=float)
        v_c = np.minimum(v_f, obstacle.v_hat)
        extras.update({
            "objective_kind": options["objective"],
            "w_slack": tuple(weights),
        })
        common = dict(v_ceiling=v_c, v_hat=obstacle.v_hat, v_f=jerk.v_f, extras=extras)
        ds = problem.ds
        if problem.v0**2 + 2.0 * problem.a0 * ds[0] < -b_tolerance(problem):  # as braking_check
            return no_plan(problem, self.name, spec.name, INFEASIBLE,
                           f"a0 = {problem.a0:g} m/s^2 stops v0 = {problem.v0:g} m/s within the first segment "
                           f"(a0 is held over it); no slack can change that", **common)

        a_end = options["a_end"]
        program, build = self.compiled(n, spec, solver_options, a_end if spec.interface == "native" else "zero")
        build += extras["filter_build_time_s"]
        ctx = self.context(problem, v_c, options, v_f)
        pval, lbx, ubx, lbg, ubg = MODEL.numbers(problem, ctx)
        if isinstance(program, BandedIPMProgram):
            # where the jerk filter found no feasible profile, slacks will be needed: start them loose
            out = program.solve(pval, *program.form.bounds(pval, lbx, ubx, lbg, ubg), loose=not jerk.feasible)
            b = out.x.copy()
            a = np.full(n, np.nan)
        else:
            out = program.solve(pval, lbg, ubg, lbx, ubx)
            b, a = out.x[:n].copy(), out.x[n:2 * n].copy()
        status, message = conic_status(spec, out)
        if np.all(np.isfinite(out.x)):
            b = np.maximum(b, 0.0)
            if isinstance(program, BandedIPMProgram):  # a from b through the dynamics, as in the hard LP
                a = accel_of_b(problem, b)
                if a_end == "free":
                    a[-1] = a[-2]  # as compiled
            b[0], a[0] = problem.v0**2, problem.a0
            if a_end == "zero":
                a[-1] = 0.0
        if status == SOLVED:
            # the solver's own point, for the verdict's objective check (its optimality is about it)
            extras["solver_profile"] = (b.copy(), a.copy())
            b2, a2 = _settle(problem, b, a, v_c, a_end, isinstance(program, BandedIPMProgram))
            # the projection is for round-off: where it moves the objective (2.6e-3 of 0.43 with a
            # 1e-5 m segment beside a zero ceiling) it is not round-off, and the solver's point stays
            f0 = _soft_objective(problem, b, a, ctx)
            if abs(_soft_objective(problem, b2, a2, ctx) - f0) <= OBJ_RTOL * (1.0 + abs(f0)):
                b, a = b2, a2
            extras.update(_violations(problem, b, a, v_c))
            message += "; " + extras["violation_summary"]
        return make_result(problem, self.name, spec.name, status, message, b, a, objective=out.objective,
                           iterations=out.iterations, build_time=build, solve_time=out.solve_time, **common)


def _soft_objective(problem: Problem, b: np.ndarray, a: np.ndarray, ctx: Numbers) -> float:
    """``-w . b`` plus each slack at its smallest for ``(b, a)``: the soft LP's objective of a
    profile, from its blocks (:meth:`problems.model.Model.profile_objective`)."""
    return MODEL.profile_objective(problem, profile_from(problem, b, a), ctx)


def _settle(problem: Problem, b: np.ndarray, a: np.ndarray, v_c: np.ndarray, a_end: str, b_only: bool):
    """``(b, a)`` with ``b`` projected onto the ceiling where the solver ended within its
    tolerance above it (an interior point ends ``b ~ 7e-12`` above a zero ceiling: 2.7e-6 m/s),
    unless the projection itself makes a limit worse (on a 1 mm segment the move of ``b``
    becomes jerk); ``a`` follows ``b`` in the b-only form."""
    tol_b = b_tolerance(problem) * (1.0 + v_c**2)
    over = (b > v_c**2) & (b - v_c**2 <= tol_b)
    if not over.any():
        return b, a
    b2 = b.copy()
    b2[over] = v_c[over] ** 2
    b2[0] = problem.v0**2
    a2 = a
    if b_only:
        a2 = accel_of_b(problem, b2)
        if a_end == "free":
            a2[-1] = a2[-2]
        a2[0] = problem.a0
    before, after = _violations(problem, b, a, v_c)["violations"], _violations(problem, b2, a2, v_c)["violations"]
    worse = any(after.get(k, {"max": 0.0})["max"] > before.get(k, {"max": 0.0})["max"] + SLACK_TOL for k in ("a", "j"))
    return (b, a) if worse else (b2, a2)


def _violations(problem: Problem, b: np.ndarray, a: np.ndarray, v_c: np.ndarray) -> dict[str, Any]:
    """How far the profile leaves each limit, per point, in m/s, m/s^2 and m/s^3 (what the
    metrics measure, not ``b``), and a one-line summary."""
    s, ds = problem.s, problem.ds
    v = np.sqrt(np.maximum(b, 0.0))
    slack_v = np.maximum(v - v_c, 0.0)
    slack_a = np.maximum(np.maximum(a - problem.a_max, problem.a_min - a), 0.0)
    jerk = np.diff(a) * v[:-1] / ds
    slack_j = np.maximum(np.maximum(jerk - problem.j_max[:-1], problem.j_min[:-1] - jerk), 0.0)
    out: dict[str, Any] = {"slack_v": slack_v, "slack_a": slack_a, "slack_j": slack_j}
    parts, viol = [], {}
    for key, arr, unit in (("v", slack_v, "m/s"), ("a", slack_a, "m/s^2"), ("j", slack_j, "m/s^3")):
        k = int(np.argmax(arr))
        if arr[k] > SLACK_TOL:
            viol[key] = {"max": float(arr[k]), "s": float(s[k]), "points": int(np.count_nonzero(arr > SLACK_TOL))}
            parts.append(f"{key} by {arr[k]:.3g} {unit} at s = {s[k]:g} m")
    out["violations"] = viol
    out["softened"] = bool(viol)
    out["violation_summary"] = ("softened: exceeds " + ", ".join(parts)) if parts else "no limit violated"
    return out
