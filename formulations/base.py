"""The formulation interface, its registry and the one-call :func:`solve`.

A formulation turns a :class:`~problems.problem.Problem` into an optimisation problem from the
shared symbolic description (:class:`problems.symbolic.SymbolicGrid`), compiles it once per grid
size and solver (cached on the formulation instance), and solves it with new numbers each call.
Most are a :class:`problems.model.Model` (unknowns, objective, a list of constraint blocks):
rows, bounds, the verdict's checks and the profile's objective all come from it. To add one,
subclass :class:`Formulation`, set ``model``, implement ``_compile`` and ``_solve``, and decorate
the class with :func:`register` (README, "Add a formulation").
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import replace
from abc import ABC, abstractmethod
from typing import Any, ClassVar, Mapping

import numpy as np

from problems.jerk_filter import B_TOL as _FILTER_B_TOL, braking_envelope, braking_envelope_problem, braking_violation
from problems.jerk_filter import b_tolerance as _b_tolerance_of_ds
from problems.errors import JerkplanError, ProblemError, UnknownNameError
from problems.obstacle_filter import (OBSTACLE_MODELS, ObstacleFilterResult, earliest_times, plan_times,
                                      velocity_limit_along, velocity_limit_filter)
from problems.metrics import profile_from, verdict_times
from problems.model import CrossedBounds, Model, Numbers, accel_state_bounds
from problems.problem import Problem

from .memory import check_memory
from .result import FAILED, INFEASIBLE, SOLVED, UNSAFE, Result, make_result
from .solvers import SolverSpec, check_limits, solver_spec
from .verdict import judge_profile

#: Options every formulation takes, with their defaults (a formulation's ``defaults`` add to them).
COMMON_DEFAULTS: dict[str, Any] = {"obstacle_model": "safe", "a_end": "zero"}
#: Terminal-acceleration conditions: ``a_{N-1} = 0`` (the authors' code) or free.
A_END = ("zero", "free")
#: Objectives ``-sum w_i b_i`` (see :func:`objective_weights`).
OBJECTIVES = ("sum_b", "normalized", "normalized_ref")
#: Most filter-and-solve passes of the safe obstacle model before it gives up (status unsafe).
MAX_OBSTACLE_PASSES = 8

#: name -> formulation instance
FORMULATIONS: dict[str, "Formulation"] = {}


def register(cls: type["Formulation"]) -> type["Formulation"]:
    """Class decorator: add an instance of ``cls`` to :data:`FORMULATIONS` under ``cls.name``."""
    FORMULATIONS[cls.name] = cls()
    return cls


def get_formulation(name: str) -> "Formulation":
    """The registered formulation ``name``; unknown names list the valid ones."""
    try:
        return FORMULATIONS[name]
    except (KeyError, TypeError):
        raise UnknownNameError(
            f"unknown formulation {name!r}: choose one of {', '.join(FORMULATIONS)}"
        ) from None


def solve(problem: Problem, formulation: str = "lp", solver: str | None = None,
          solver_options: Mapping[str, Any] | None = None, *, time_limit: float | None = None,
          max_iter: int | None = None, **options: Any) -> Result:
    """Solve ``problem`` with a registered formulation.

    Parameters
    ----------
    problem : Problem
    formulation : str
        ``"lp"`` (filtered LP), ``"qp"`` (pseudo-jerk QP), ``"nlp"`` (exact NLP), or any
        registered name (see :data:`FORMULATIONS`).
    solver : str, optional
        A solver the formulation accepts; its default when omitted.
    solver_options : mapping, optional
        Extra CasADi options for the solver (merged over jerkplan's defaults). The keys
        ``time_limit`` and ``max_iter`` are jerkplan's own, mapped to every solver's option
        (:class:`formulations.solvers.Limits`).
    time_limit : float, optional
        Wall-clock seconds allowed to *each solver call* (shorthand for
        ``solver_options={"time_limit": ...}``): Ipopt ``max_wall_time``, HiGHS ``time_limit``,
        CLP ``MaxWallSeconds``, the C solvers' own deadline; PIQP and OSQP (no such option
        through CasADi) and qpOASES (``CPUtime`` is passed, but CasADi's sparse qpOASES does not
        stop on it) are judged after the call. A call that exceeds it is
        ``failed`` with the limit named in the message. Like any solver option it turns the
        default solver's fallback off, so the bound holds for the solve (not once per solver).
    max_iter : int, optional
        The solver's own iteration cap (shorthand for ``solver_options={"max_iter": ...}``):
        Ipopt ``max_iter``, HiGHS simplex/IPM/QP iteration limits, CLP ``MaxNumIteration``,
        qpOASES ``nWSR``, PIQP and OSQP ``max_iter``, the C solvers' pivots / iterations.
    **options
        Formulation options, e.g. ``objective="normalized_ref"``, ``w_smooth=20``, ``init="paper"``;
        every formulation takes ``obstacle_model`` (``"safe"``, the default, ``"paper"`` or
        ``"authors"``, see :meth:`Formulation.solve`) and ``a_end`` (``"zero"``: the last
        acceleration is 0, the default; ``"free"``).

    Returns
    -------
    Result
        Never raises for solver failure or infeasibility: see ``Result.status``. A plan that
        runs into an obstacle is never ``solved``: its status is ``unsafe``.
    """
    if not isinstance(problem, Problem):
        raise JerkplanError(f"problem must be a Problem, got {type(problem).__name__} (solve(problem, formulation, ...))")
    return get_formulation(formulation).solve(problem, solver=solver, solver_options=solver_options,
                                              time_limit=time_limit, max_iter=max_iter, **options)


class Formulation(ABC):
    """Base class of a formulation: a name, the solvers it accepts, options, compile + solve."""

    #: Registry name.
    name: ClassVar[str]
    #: One-line description (CLI, tables).
    description: ClassVar[str]
    #: Problem class the solver sees: "lp", "qp" or "nlp".
    problem_class: ClassVar[str]
    #: Solvers accepted, in order of preference; the first is the default.
    solvers: ClassVar[tuple[str, ...]]
    #: Formulation options and their defaults (:data:`COMMON_DEFAULTS` are added to them).
    defaults: ClassVar[dict[str, Any]] = {"objective": "sum_b"}
    #: Whether the formulation keeps clear of obstacles through the velocity-limit filter's
    #: ceiling (``_solve`` then receives it); ``False`` for one that poses them itself.
    uses_obstacle_filter: ClassVar[bool] = True
    #: Whether the braking pre-check (:func:`braking_check` with ``jerk=False``) decides
    #: feasibility exactly: true of a formulation without jerk rows and with hard speed and
    #: acceleration limits (braking at ``a_min`` is then the whole question, and any ``b`` path
    #: above it can be met with ``a`` in its range), so a solver's uncertified ``infeasible``
    #: after a passing pre-check is refuted without asking another solver (qpOASES and PIQP both
    #: called a feasible QP infeasible on a grid with a 1e-5 m segment).
    precheck_decides: ClassVar[bool] = False
    #: Limits the formulation imposes as hard constraints, checked on every returned profile
    #: (:mod:`formulations.verdict`): a subset of ``{"ceiling", "a", "j"}`` (``"j"``: the exact jerk);
    #: for a formulation with a ``model``, its blocks' limits (``model.hard``), which the verdict checks.
    hard: ClassVar[frozenset] = frozenset({"ceiling", "a", "j"})
    #: The formulation as constraint blocks (:class:`problems.model.Model`), or ``None`` for one
    #: that states its rows itself (then ``hard`` and ``own_breaches`` say what the verdict checks).
    model: ClassVar[Model | None] = None
    #: The reference speed of the objective weights "normalized_ref": the formulation's
    #: ``"ceiling"`` or its linearisation reference ``"v_f"`` (the soft LP's :math:`v_f`).
    weights_reference: ClassVar[str] = "ceiling"

    def __init__(self) -> None:
        self._cache: dict[tuple, Any] = {}

    @property
    def default_solver(self) -> str:
        """The first accepted solver installed here (the first one if none is)."""
        from .solvers import SOLVERS

        return next((s for s in self.solvers if SOLVERS[s].available()), self.solvers[0])

    def spec(self, solver: str | None) -> SolverSpec:
        """Validate ``solver`` for this formulation and return its adapter."""
        name = self.default_solver if solver is None else solver
        if not isinstance(name, str) or name not in self.solvers:
            raise UnknownNameError(
                f"formulation {self.name!r} does not accept solver {name!r}: choose one of "
                f"{', '.join(self.solvers)} (`jerkplan solvers` shows which are installed)"
            )
        return solver_spec(name, self.problem_class)

    def check_options(self, options: Mapping[str, Any]) -> dict[str, Any]:
        """Options merged over the defaults; unknown names are rejected."""
        defaults = {**COMMON_DEFAULTS, **self.defaults}
        unknown = set(options) - set(defaults)
        if unknown:
            raise UnknownNameError(
                f"formulation {self.name!r} has no option {sorted(unknown)[0]!r}: valid options are "
                f"{', '.join(sorted(defaults))}"
            )
        merged = {**defaults, **options}
        if merged["obstacle_model"] not in OBSTACLE_MODELS:
            raise UnknownNameError(
                f"obstacle_model {merged['obstacle_model']!r} is unknown: choose one of {', '.join(OBSTACLE_MODELS)}"
            )
        if merged["a_end"] not in A_END:
            raise UnknownNameError(f"a_end {merged['a_end']!r} is unknown: choose 'zero' or 'free'")
        if merged["objective"] not in OBJECTIVES:
            raise UnknownNameError(
                f"objective {merged['objective']!r} is unknown: choose 'sum_b' (the paper's -sum b), "
                f"'normalized' (-sum b / max(v_max, 0.1)^2, v_max the road limit) or 'normalized_ref' "
                f"(-sum b / max(v_ref, 0.1)^2, v_ref the formulation's own ceiling: the authors' code)"
            )
        return merged

    def compiled(self, n: int, spec: SolverSpec, solver_options: Mapping[str, Any] | None,
                 a_end: str = "zero") -> tuple[Any, float]:
        """The compiled program for grid size ``n`` and terminal condition ``a_end`` (cached) and
        the build time paid now."""
        key = (n, spec.name, _freeze(solver_options), a_end)
        if key in self._cache:
            return self._cache[key], 0.0
        t0 = time.perf_counter()
        program = self._compile(n, spec, solver_options or {}, a_end)
        build = time.perf_counter() - t0
        self._cache[key] = program
        return program, build

    def solve(self, problem: Problem, solver: str | None = None,
              solver_options: Mapping[str, Any] | None = None, *, time_limit: float | None = None,
              max_iter: int | None = None, **options: Any) -> Result:
        """Solve ``problem`` (see :func:`formulations.solve`).

        Obstacles reach a formulation as a speed ceiling from the velocity-limit filter; how
        that ceiling is made is the option ``obstacle_model``:

        * ``"safe"`` (default): the filter's rule is first evaluated along the earliest arrival
          times any jerk-limited plan can have (:func:`problems.obstacle_filter.earliest_times`),
          and the problem solved under that ceiling. While the solved plan runs into an
          obstacle, the rule is evaluated again along *the plan's own* arrival times and the
          ceiling lowered to the minimum of both (monotonically), and the problem solved again,
          at most :data:`MAX_OBSTACLE_PASSES` times. ``extras["obstacle_passes"]`` counts them;
          solve and filter times are their sums.
        * ``"paper"``: Algorithm 1 as the paper writes it, one pass, reference times along the
          lowered limit (:func:`problems.obstacle_filter.velocity_limit_filter`).
        * ``"authors"``: the authors' public code's filter, one pass.

        Whatever the model, the returned plan is judged against the obstacles themselves
        (:func:`problems.metrics.clearance`): one that overlaps an obstacle that entered ahead
        of it has the status ``unsafe`` (profile kept), with the obstacle, time and overlap in
        the message.

        With ``solver=None``, a *failure* of the default solver (iteration limit, numerical
        trouble; not infeasibility) is retried with the formulation's other installed solvers in
        order (unless ``solver_options`` are given: they belong to one solver); the result then
        names the solver that answered and its message says which one failed first
        (``extras["fallback_from"]``). An explicitly chosen solver is never replaced.
        """
        solver_options = with_limits(solver_options, time_limit, max_iter)
        check_memory(problem, self, solver)
        return self._run(problem, solver, solver_options, options, None)

    def solve_with_limit(self, problem: Problem, limit: ObstacleFilterResult, solver: str | None = None,
                         solver_options: Mapping[str, Any] | None = None, *, time_limit: float | None = None,
                         max_iter: int | None = None, **options: Any) -> Result:
        """Solve ``problem`` under a given obstacle-filtered limit, in one pass (no obstacle
        model; the plan is still judged against the obstacles). For formulations that start
        from another's solution (the NLP's LP start) and for experiments with own limits."""
        if not isinstance(limit, ObstacleFilterResult) or np.shape(limit.v_hat) != (problem.n,):
            raise JerkplanError(f"limit must be an ObstacleFilterResult with a v_hat of shape ({problem.n},)")
        solver_options = with_limits(solver_options, time_limit, max_iter)
        check_memory(problem, self, solver)
        return self._run(problem, solver, solver_options, options, limit)

    def _run(self, problem: Problem, solver: str | None, solver_options: Mapping[str, Any] | None,
             options: Mapping[str, Any], limit: ObstacleFilterResult | None) -> Result:
        spec = self.spec(solver)
        opts = self.check_options(options)
        explicit = solver is not None or bool(solver_options)  # options are per solver
        result = self._solve_safely(problem, spec, solver_options, opts, limit)
        if result.status == INFEASIBLE:
            result = self._confirm_infeasible(problem, spec, explicit, opts, limit, result,
                                              limits=_limits_only(solver_options))
            if not (result.status == FAILED and result.extras.get("refuted")):  # else: fall back
                return result
        if explicit or result.status != FAILED:
            return result
        first = result
        for other in self._other_solvers(spec.name):
            retry = self._solve_safely(problem, other, None, self.options_for_other_solver(opts), limit)
            if retry.status == INFEASIBLE:
                retry = self._confirm_infeasible(problem, other, False, opts, limit, retry, tried=(spec.name,))
            if retry.status != FAILED:
                retry.extras["fallback_from"] = first.message
                return replace(retry, message=f"{retry.message} (after {first.message})")
        return first

    def options_for_other_solver(self, options: dict[str, Any]) -> dict[str, Any]:
        """The options a fallback or confirming solver runs with: the user's, less those that belong
        to the first solver's state (the LP's ``warm_start``: another solver has no basis to start from)."""
        return options

    def _other_solvers(self, *skip: str, native_only: bool = False):
        """The formulation's other installed solvers, in order of preference (``native_only``:
        jerkplan's own, without asking CasADi whether a plugin loads)."""
        from .solvers import SOLVERS

        for name in self.solvers:
            if name in skip or (native_only and SOLVERS[name].interface != "native"):
                continue
            try:
                yield self.spec(name)
            except JerkplanError:  # not installed here
                continue

    def _confirm_infeasible(self, problem: Problem, spec: SolverSpec, explicit: bool, opts: dict[str, Any],
                            limit: ObstacleFilterResult | None, result: Result, tried: tuple[str, ...] = (),
                            limits: Mapping[str, Any] | None = None) -> Result:
        """A solver's ``infeasible`` is final only when proven; otherwise it is ``failed``.

        Proofs, in order:

        1. the result's own (:func:`_certified`): the rigorous pre-check (:func:`braking_check`,
           the LP's jerk filter and crossed rows: messages ``pre-check:`` / ``jerk filter:``) or
           ``banded_simplex``'s Farkas certificate (its dual ray checked in interval sums in C);
        2. an exact argument that the formulation has a point (:meth:`proven_feasible`): then
           the verdict is refuted (``failed``) and the default path falls back to the next solver;
        3. the feasibility problem of the formulation's own rows (:meth:`certificate`): a dual
           ray checked by :func:`formulations.program.farkas_gap` certifies the verdict
           (``extras["certificate"]``); a point checked within the solvers' tolerance refutes it;
        4. the formulation's other installed solvers: one that solves the problem refutes the
           verdict (the default solver's result is then replaced by it, ``extras["fallback_from"]``;
           an explicitly chosen one becomes ``failed`` naming who solved it); one that says
           infeasible *with* a proof of kind 1 confirms it (``extras["confirmed_by"]``). Another
           uncertified solver's ``infeasible`` confirms nothing (qpOASES and PIQP both called one
           feasible QP infeasible): then the status is ``failed``, "unconfirmed: <solver> says
           infeasible, no certificate".

        ``limits`` (the caller's ``time_limit`` / ``max_iter``, no other solver option) bound the
        second solver too. A refuted result carries ``extras["refuted"] = True``.
        """
        if _certified(result):
            return result
        proof = self.envelope_proof(problem, result)
        if proof:
            result.extras["certificate"] = proof
            return replace(result, message=f"{result.message} (certified: {proof})")
        why = self.proven_feasible(problem, result, opts)
        if why:
            result.extras["refuted"] = True
            return replace(result, status=FAILED, message=f"{result.message}, refuted: {why}")
        cert = self.certificate(problem, result, opts)
        if cert is not None and cert.verdict == "infeasible":
            result.extras["certificate"] = cert.text
            return replace(result, message=f"{result.message} (certified: {cert.text})")
        if cert is not None and cert.verdict == "feasible":
            result.extras["refuted"] = True
            return replace(result, status=FAILED, message=f"{result.message}, refuted: {cert.text}")
        others = []
        for other in self._other_solvers(spec.name, *tried, native_only=_confirm_native_only()):
            second = self._solve_safely(problem, other, limits, self.options_for_other_solver(opts), limit)
            if second.status == INFEASIBLE and _certified(second):
                result.extras["confirmed_by"] = other.name
                result.extras["certificate"] = second.message
                return replace(result, message=f"{result.message} (confirmed by {second.message})")
            if second.status in (SOLVED, UNSAFE):
                if explicit:
                    return replace(result, status=FAILED, message=(
                        f"{result.message}, not confirmed: {other.name} solves it (objective "
                        f"{second.objective:.6g}, {second.status})"))
                second.extras["fallback_from"] = result.message
                return replace(second, message=f"{second.message} (after {result.message}, which another solver refutes)")
            others.append(f"{other.name} {'also says infeasible' if second.status == INFEASIBLE else 'fails'}")
        result.extras["confirmed_by"] = None
        detail = f"; {', '.join(others)}" if others else ""
        if cert is not None and cert.text:
            detail += f"; {cert.text}"
        return replace(result, status=FAILED, message=(
            f"{result.message}, unconfirmed: {spec.name} says infeasible, no certificate{detail}"))

    def envelope_proof(self, problem: Problem, result: Result) -> str:
        r"""An exact proof of infeasibility from the braking envelope, or ``""``.

        The pre-check (:func:`braking_check`) lets the envelope :math:`\underline b` exceed the
        ceiling by the solvers' tolerance on ``b`` (:func:`b_tolerance`), so that it never calls
        infeasible what the solvers would solve within theirs. Once a solver has said infeasible,
        an excess inside that band is still a proof: :math:`\underline b` is a lower bound of every
        trajectory with the exact dynamics and :math:`a \ge a_{\min}` (and, for an exact
        formulation, its jerk rows), computed in a few floating-point operations per point, so an
        excess beyond ``1e-12`` relative is no round-off. Only where the ceiling and the
        acceleration are hard limits (not ``lp_soft`` or ``autoware_qp``)."""
        if not {"ceiling", "a"} <= set(self.hard):
            return ""
        b, cap = _envelope_and_cap(problem, result.v_ceiling, jerk="j" in self.hard and self.problem_class == "nlp")
        over = b - cap - 1e-12 * np.maximum(1.0, cap)
        if not np.any(over > 0.0):
            return ""
        k = int(np.argmax(over))
        return (f"the braking envelope from v0 = {problem.v0:g} m/s, a0 = {problem.a0:g} m/s^2 reaches "
                f"b = {b[k]:.6g} m^2/s^2 at s = {problem.s[k + 1]:g} m, above the ceiling's {cap[k]:.6g} "
                f"(within the pre-check's tolerance, but exact)")

    def proven_feasible(self, problem: Problem, result: Result, options: Mapping[str, Any]) -> str:
        """Why the formulation has a feasible point on ``problem``, by an exact argument, or ``""``.

        Asked only after a solver said infeasible and the formulation's own pre-checks passed.
        Default: where :attr:`precheck_decides`, the braking envelope without jerk decides
        feasibility exactly, but the pre-check passed it within the solvers' tolerance on ``b``
        (:func:`b_tolerance`); so it refutes only where the envelope stays under the ceiling
        *without* that tolerance. In between (v0 = 0, a0 = 1e-8 held over 0.125 m: b_1 = 2.5e-9
        over a zero ceiling, within the 3e-9 allowed) the solvers' ``infeasible`` is neither
        refuted nor proven by it; the certificate or the other solvers decide. Otherwise no argument."""
        if not self.precheck_decides:
            return ""
        b, cap = _envelope_and_cap(problem, result.v_ceiling, jerk=False)
        if problem.v0**2 + 2.0 * problem.a0 * problem.ds[0] < 0.0 or np.any(b > cap):
            return ""
        return ("without a jerk row the braking envelope decides feasibility (a_min down to every ceiling), "
                "and it stays under the ceiling")

    def certificate(self, problem: Problem, result: Result, options: Mapping[str, Any]):
        """:func:`formulations.program.certify` on the rows and bounds of the formulation's model
        under ``result``'s ceiling and reference (:meth:`result_context`): a verified dual ray or
        a verified point, or ``None`` for a formulation that is no LP/QP model. For an exact
        formulation (``problem_class`` ``"nlp"`` with the exact jerk among its hard limits:
        ``nlp``, ``nlp_time``), whose jerk rows are nonlinear, a linear *relaxation* is certified
        instead (:func:`exact_relaxation_certificate`): its dual ray proves the exact problem
        infeasible, its point proves nothing.

        The model's form is checked, whatever form the solver saw (``banded_ipm``'s b-only
        rows, the stage-wise form): the sets are the same."""
        if self.problem_class == "nlp" and "j" in self.hard:
            return exact_relaxation_certificate(problem, result.v_ceiling, options.get("a_end", "zero"))
        if self.model is None or self.problem_class not in ("lp", "qp"):
            return None
        from .program import certify

        p, lbx, ubx, lbg, ubg = self.model.numbers(problem, self.result_context(result, options))
        return certify(_extracted(self.model, problem.n), p, lbg, ubg, lbx, ubx)

    def _solve_safely(self, problem: Problem, spec: SolverSpec, solver_options: Mapping[str, Any] | None,
                      opts: dict[str, Any], limit: ObstacleFilterResult | None) -> Result:
        """One solver: the obstacle model's passes (see :meth:`solve`), then the safety verdict."""
        if not self.uses_obstacle_filter:
            return _judge(self._verified(problem, spec, solver_options, opts, None))
        model = opts["obstacle_model"] if limit is None else "given"
        t0 = time.perf_counter()
        if limit is None:
            limit = obstacle_limit(problem, model)
        obstacle_time = time.perf_counter() - t0
        result = self._verified(problem, spec, solver_options, opts, limit)
        solve_time, build_time, filter_time, passes = result.solve_time, result.build_time, 0.0, 1
        filter_time += result.extras.get("filter_time_s", 0.0)
        precheck_time = result.extras.get("precheck_time_s", 0.0)
        while model == "safe" and result.status == SOLVED and not result.metrics.safe \
                and passes < MAX_OBSTACLE_PASSES:
            t0 = time.perf_counter()
            # along the timing the verdict found unsafe: the plan's own, or for a plan that rests and
            # then drives on its worst wait (a wait the model leaves open; problems.metrics.clearance)
            c = result.metrics.first_unsafe
            t_ref = result.t if c is None else verdict_times(problem, result.profile, c)
            lowered = velocity_limit_along(problem, t_ref, ceiling=limit.v_hat)
            obstacle_time += time.perf_counter() - t0
            if np.array_equal(lowered.v_hat, limit.v_hat):
                break  # the plan's own times lower nothing more: no safe plan from this model
            limit = lowered
            previous = result
            result = self._verified(problem, spec, solver_options, opts, limit)
            passes += 1
            if result.status != SOLVED:  # say that it is this ceiling, not the problem, that failed
                if _certified(result):  # the proof stays one under the prefix (for this pass's ceiling)
                    result.extras["certificate"] = result.extras.get("certificate") or result.message
                c = previous.metrics.first_unsafe
                result = replace(result, message=(
                    f"obstacle pass {passes}: {result.message} (the ceiling lowered because the plan of pass "
                    f"{passes - 1} {c.describe(problem.obstacles[c.index])})"))
            solve_time += result.solve_time
            build_time += result.build_time
            filter_time += result.extras.get("filter_time_s", 0.0)
            precheck_time += result.extras.get("precheck_time_s", 0.0)
        extras = result.extras
        extras["obstacle_model"] = model
        extras["obstacle_passes"] = passes
        extras["obstacle_events"] = limit.events
        extras["obstacle_limit"] = limit  # the final ceiling: solve_with_limit() reuses it
        extras["obstacle_filter_time_s"] = obstacle_time
        extras["filter_time_s"] = filter_time + obstacle_time
        extras["precheck_time_s"] = precheck_time
        result = replace(result, solve_time=solve_time, build_time=build_time)
        return _judge(result, passes if model == "safe" else None)

    def context(self, problem: Problem, ceiling: np.ndarray, options: Mapping[str, Any],
                v_f: np.ndarray | None = None) -> Numbers:
        """The numbers the blocks read (:class:`problems.model.Numbers`) under the formulation's
        ``ceiling``: the linearisation reference ``v_f`` (default: the ceiling), the objective
        weights with the ceiling as their reference (the LP's :math:`v_f`, the obstacle-filtered
        limit of the others; ``v_f`` where :attr:`weights_reference` says so), ``w_smooth``,
        the slack weights ``w_slack_v/a/j`` and ``a_end`` from ``options``."""
        ceiling = np.asarray(ceiling, dtype=float)
        v_f = ceiling if v_f is None else np.asarray(v_f, dtype=float)
        reference = v_f if self.weights_reference == "v_f" else ceiling
        w_smooth = options.get("w_smooth", 0.0)
        return Numbers(ceiling=ceiling, weights=objective_weights(problem, options.get("objective", "sum_b"), reference),
                       v_f=v_f, w_smooth=float(w_smooth) if w_smooth is not None else 0.0,
                       a_end=options.get("a_end", "zero"),
                       w_slack=tuple(float(options.get(k, 0.0)) for k in ("w_slack_v", "w_slack_a", "w_slack_j")))

    def numbers(self, problem: Problem, ceiling: np.ndarray, **options: Any) -> tuple[np.ndarray, ...]:
        """``(p, lbx, ubx, lbg, ubg)`` of the formulation's model for ``problem`` under ``ceiling``
        (:meth:`problems.model.Model.numbers`; options ``objective``, ``a_end``, ``w_smooth``)."""
        return self.model.numbers(problem, self.context(problem, ceiling, options))

    def result_context(self, result: Result, options: Mapping[str, Any]) -> Numbers:
        """:meth:`context` of a result: its ceiling and its jerk-filtered reference, if any."""
        return self.context(result.problem, result.v_ceiling, options, result.v_f)

    def profile_objective(self, result: Result, options: Mapping[str, Any]) -> float | None:
        """The formulation's objective evaluated on ``result``'s returned profile (numpy, from
        ``b`` and ``a``): what :mod:`formulations.verdict` reports instead of the solver's number.
        From the model's blocks (:meth:`problems.model.Model.profile_objective`); ``None`` for a
        formulation without a model that does not say (then the solver's number is kept)."""
        if self.model is None:
            return None
        profile = profile_from(result.problem, result.b, result.a)
        return self.model.profile_objective(result.problem, profile, self.result_context(result, options))

    def own_breaches(self, result: Result, options: Mapping[str, Any]) -> list:
        """For a formulation without a ``model`` (one with a model is checked by its blocks):
        breaches of the formulation's *own* rows beyond :data:`formulations.verdict.J_TOL`
        (a list of :class:`formulations.verdict.Breach`), beside the exact ones: a solver that
        reports the LP solved must return a point of the LP. Default: none to check."""
        return []

    def _verified(self, problem: Problem, spec: SolverSpec, solver_options: Mapping[str, Any] | None,
                  opts: dict[str, Any], limit: ObstacleFilterResult | None) -> Result:
        """One ``_solve`` and the verdict on its profile (:func:`formulations.verdict.judge_profile`).

        Bounds that cross on its own model (:class:`problems.model.CrossedBounds`, raised by
        :meth:`problems.model.Model.numbers` before any solver is called) are a proof: the status
        is ``infeasible``, ``"pre-check: ..."`` naming the block and the place. Crossed numbers
        of another formulation's model it builds on prove nothing about its own: ``failed``."""
        try:
            result = self._solve(problem, spec, solver_options, opts, limit)
        except CrossedBounds as proof:
            own = self.model is not None and proof.model is self.model
            ceiling = problem.v_limit if limit is None else limit.v_hat
            nan = np.full(problem.n, np.nan)
            result = make_result(problem, self.name, spec.name, INFEASIBLE if own else FAILED,
                                 f"pre-check: {proof}" if own else f"the numbers of a model it builds on: {proof}",
                                 nan, nan, objective=float("nan"), iterations=None, build_time=0.0, solve_time=0.0,
                                 v_ceiling=ceiling, v_hat=ceiling,
                                 extras={"filter_time_s": 0.0, "objective_kind": opts.get("objective")})
        return judge_profile(self, result, opts)

    @abstractmethod
    def _compile(self, n: int, spec: SolverSpec, solver_options: Mapping[str, Any], a_end: str) -> Any:
        """Build the solver object for ``n`` grid points and the terminal condition ``a_end``."""

    @abstractmethod
    def _solve(self, problem: Problem, spec: SolverSpec, solver_options: Mapping[str, Any] | None,
               options: dict[str, Any], obstacle: ObstacleFilterResult | None) -> Result:
        """Solve one problem under the obstacle-filtered limit ``obstacle.v_hat``.

        ``extras["filter_time_s"]`` holds the formulation's own filters' time (the jerk
        filter's); the obstacle filter is timed by the caller."""


def obstacle_limit(problem: Problem, model: str = "safe") -> ObstacleFilterResult:
    """The first obstacle-filtered limit of an obstacle model (see :meth:`Formulation.solve`)."""
    if model == "paper":
        return velocity_limit_filter(problem)
    if model == "authors":
        from problems.obstacle_authors import authors_velocity_limit_filter

        return authors_velocity_limit_filter(problem)
    if not problem.obstacles:
        return ObstacleFilterResult(problem.v_limit, plan_times(problem.s, problem.v_limit), ())
    return velocity_limit_along(problem, earliest_times(problem))


def _confirm_native_only() -> bool:
    """Under the sanitizers (tests/test_sanitize.py) CasADi's plugins cannot be loaded (they are
    opened with RTLD_DEEPBIND, which the ASan runtime refuses): confirm with native solvers only."""
    return os.environ.get("JERKPLAN_CONFIRM_NATIVE_ONLY") == "1"


def _limits_only(solver_options: Mapping[str, Any] | None) -> dict[str, Any] | None:
    """The jerkplan limits among ``solver_options`` (they apply to any solver; the rest do not)."""
    kept = {k: v for k, v in (solver_options or {}).items() if k in ("time_limit", "max_iter")}
    return kept or None


def _extracted(model: Model, n: int):
    """The model's matrices on ``n`` points (:func:`formulations.program.extract`), cached beside its
    transcription in the model's own cache (key ``("extract", n)``; the transcriptions' are ints)."""
    from .program import extract

    key = ("extract", n)
    if key not in model._cache:
        t = model.transcribe(n)
        model._cache[key] = extract(t.x, t.p, t.f, t.g, "certificate")
    return model._cache[key]


def exact_relaxation_certificate(problem: Problem, v_ceiling: np.ndarray, a_end: str = "zero"):
    r"""A verified proof that the *exact* problem under ``v_ceiling`` has no point, or none.

    Every feasible trajectory of the exact model has :math:`b_i \ge \underline b_i`, the braking
    envelope (:func:`problems.jerk_filter.braking_envelope`), so :math:`v_i \ge \underline v_i =
    \sqrt{\underline b_i}` and, where :math:`\underline v_i > 0`, its exact jerk row
    :math:`j_{\min} \Delta s_i \le (a_{i+1} - a_i) v_i \le j_{\max} \Delta s_i` implies the linear
    :math:`j_{\min}/\underline v_i \le (a_{i+1} - a_i)/\Delta s_i \le j_{\max}/\underline v_i`
    (:math:`j_{\min} < 0 < j_{\max}`). The filtered LP's blocks with reference :math:`\underline v`
    instead of :math:`v_f`, the ceiling ``v_ceiling`` and ``b >= b_lo`` are therefore a
    relaxation of the exact problem (it drops no feasible point; ``b_lo`` is lowered by
    :math:`10^{-9}(1 + \underline b)` against the rounding of the envelope's recursion). A dual ray
    of it, checked by :func:`formulations.program.certify`, proves the exact problem infeasible;
    a point of it proves nothing (its verdict is then ``""``).
    """

    from .program import Certificate, certify

    lp = FORMULATIONS["lp"]
    b_lo, _ = braking_envelope(problem.ds, problem.v0, problem.a0, problem.a_min, problem.j_min, jerk=True)
    b_lo = np.maximum(b_lo - 1e-9 * (1.0 + b_lo), 0.0)
    ctx = lp.context(problem, np.asarray(v_ceiling, dtype=float), {"a_end": a_end}, np.sqrt(b_lo))
    p, lbx, ubx, lbg, ubg = lp.model.numbers(problem, ctx)
    # b >= b_lo (b_0 stays fixed; where the ceiling is below b_lo the bound stops at it: the rows
    # then carry the contradiction, and lbx <= ubx keeps the box well-posed for HiGHS)
    lbx = np.maximum(lbx, np.minimum(b_lo, ubx))
    cert = certify(_extracted(lp.model, problem.n), p, lbg, ubg, lbx, ubx)
    if cert.verdict == "infeasible":
        return Certificate("infeasible", f"the exact problem's linear relaxation (jerk rows at the braking "
                                         f"envelope's speed): {cert.text}", cert.gap, cert.margin)
    return Certificate("", "its linear relaxation (jerk rows at the braking envelope's speed) has a point, "
                           "which proves nothing" if cert.verdict == "feasible" else cert.text)


def check_weight(key: str, w: Any, positive: bool = False) -> float:
    """A penalty weight option as a float: a finite real number ``>= 0`` (``> 0`` if ``positive``),
    else a :class:`~problems.errors.ProblemError` naming ``key`` (an int too large for a float
    too, which ``isfinite`` would raise on)."""
    ok = not isinstance(w, bool) and isinstance(w, (int, float))
    try:
        ok = ok and math.isfinite(w) and (w > 0 if positive else w >= 0)
    except OverflowError:
        ok = False
    if not ok:
        raise ProblemError(key, f"must be a finite number {'>' if positive else '>='} 0, got {w!r}")
    return float(w)


def _envelope_and_cap(problem: Problem, v_ceiling: np.ndarray, jerk: bool) -> tuple[np.ndarray, np.ndarray]:
    """The braking envelope's ``b`` at points ``1 .. N-1`` and the ceiling's ``v^2`` there: what
    :meth:`Formulation.envelope_proof` and :meth:`Formulation.proven_feasible` compare (point 0
    is the given state)."""
    b, _ = braking_envelope(problem.ds, problem.v0, problem.a0, problem.a_min, problem.j_min, jerk=jerk)
    return b[1:], np.asarray(v_ceiling, dtype=float)[1:] ** 2


def _certified(result: Result) -> bool:
    """Whether an ``infeasible`` carries its own proof (see :meth:`Formulation._confirm_infeasible`):
    the formulation's exact pre-check said it (the message *starts* with ``pre-check:`` or
    ``jerk filter:``; a message that quotes one further on, e.g. one branch of ``nlp_time``, is no
    proof for the whole; a later obstacle pass, which prefixes the message, keeps its proof in
    ``extras["certificate"]``), ``banded_simplex`` found a Farkas certificate, or one was verified
    (``extras["certificate"]``)."""
    m = result.message
    return (m.startswith(("pre-check:", "jerk filter:")) or (m.startswith("banded_simplex:") and "Farkas certificate" in m)
            or bool(result.extras.get("certificate")))


def _judge(result: Result, passes: int | None = None) -> Result:
    """The safety verdict: a plan that overlaps an obstacle ahead of it is ``unsafe``, never solved."""
    if result.status != SOLVED or result.metrics.safe:
        return result
    c = result.metrics.first_unsafe
    why = c.describe(result.problem.obstacles[c.index])
    if passes is not None:
        why += f" (no safe plan after {passes} obstacle pass{'es' if passes > 1 else ''})"
    return replace(result, status=UNSAFE, message=f"{why}; {result.message}")


def with_limits(solver_options: Mapping[str, Any] | None, time_limit: Any, max_iter: Any
                ) -> Mapping[str, Any] | None:
    """``solver_options`` with the keyword limits added (validated: a one-line error naming the
    field; the solver options' own ``time_limit`` / ``max_iter`` are validated the same way)."""
    if solver_options is not None and not isinstance(solver_options, Mapping):
        raise JerkplanError(f"solver_options must be a mapping of option names to values, got "
                            f"{type(solver_options).__name__}")
    given = {k: v for k, v in (("time_limit", time_limit), ("max_iter", max_iter)) if v is not None}
    merged = {**dict(solver_options or {}), **given}
    check_limits(merged.get("time_limit"), merged.get("max_iter"))
    return merged if (given or solver_options) else solver_options


def _freeze(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return tuple(sorted((k, _freeze(v)) for k, v in obj.items()))
    if isinstance(obj, (list, tuple)):
        return tuple(_freeze(v) for v in obj)
    return obj


# ---------------------------------------------------------------------------- shared numerics
def objective_weights(problem: Problem, objective: str, v_ref: np.ndarray | None = None) -> np.ndarray:
    """Weights ``w`` of ``-sum w_i b_i``: ones ("sum_b"), ``1 / max(v_limit, 0.1)^2`` with the
    road limit ("normalized"), or ``1 / max(v_ref, 0.1)^2`` with the formulation's own ceiling
    ``v_ref`` ("normalized_ref", the authors' code: the jerk-filtered limit for the LP, the
    obstacle-filtered limit for the QP and the NLP; the caller passes it)."""
    if objective == "normalized":
        return 1.0 / np.maximum(problem.v_limit, 0.1) ** 2
    if objective == "normalized_ref":
        if v_ref is None:
            raise ValueError("objective 'normalized_ref' needs the formulation's reference velocity v_ref")
        return 1.0 / np.maximum(np.asarray(v_ref, dtype=float), 0.1) ** 2
    return np.ones(problem.n)


def state_bounds(problem: Problem, v_ceiling: np.ndarray, a_end: str = "zero"
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Bounds of ``b`` and ``a``: ``0 <= b <= v_ceiling^2``, ``a_min <= a <= a_max``.

    The initial state is fixed (``b_0 = v0^2``, ``a_0 = a0``) and, with ``a_end="zero"``, the
    last acceleration is 0 (the authors' code: the plan ends without acceleration); a moving
    horizon needs ``a_end="free"``. Returns ``lb_b, ub_b, lb_a, ub_a``.
    """
    lb_b = np.zeros(problem.n)
    ub_b = np.asarray(v_ceiling, dtype=float) ** 2
    lb_b[0] = ub_b[0] = problem.v0**2
    lb_a, ub_a = accel_state_bounds(problem, a_end)  # the blocks' a bounds (problems.model)
    return lb_b, ub_b, lb_a, ub_a


def clip_to_bounds(x: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, tol: float = 1e-7) -> np.ndarray:
    """Project solver round-off (at most ``tol`` outside a bound) back onto the bounds.

    Interior-point solvers stop a hair outside active bounds; a velocity ceiling of 0 then
    reads as sqrt(1e-9) = 3e-5 m/s. Larger excursions are left alone so that the metrics
    report them.
    """
    x = x.copy()
    lo = (x < lbx) & (x >= lbx - tol)
    hi = (x > ubx) & (x <= ubx + tol)
    x[lo] = lbx[lo]
    x[hi] = ubx[hi]
    return x


# ---------------------------------------------------------------------------- feasibility pre-check
#: Absolute tolerance on ``b`` (m^2/s^2) of the pre-check: the solvers' own feasibility tolerance,
#: so that it never calls infeasible what a solver accepts (e.g. b_1 = 2 a0 ds = 2e-12 at a stop).
B_TOL = _FILTER_B_TOL


def b_tolerance(problem: Problem) -> float:
    """The feasibility tolerance of the solvers expressed on ``b`` (m^2/s^2).

    A solver meets each row to about :data:`B_TOL`; the acceleration rows reach ``b`` through
    ``b_{i+1} - b_i = 2 a_i ds_i``, magnified by ``2 ds``. Every tolerance-level judgement on
    ``b`` (pre-check, jerk filter, soft-LP slacks, the NLP's v ceiling) uses this one number
    (:func:`problems.jerk_filter.b_tolerance`), so that they agree with the solvers and with
    each other.
    """
    return _b_tolerance_of_ds(problem.ds)


def braking_check(problem: Problem, v_ceiling: np.ndarray, *, jerk: bool = True) -> tuple[bool, str]:
    r"""A cheap, rigorous infeasibility test shared by the formulations: can the vehicle slow down?

    Rolls out a *lower envelope* of every trajectory of the discrete model from the fixed
    initial state (:func:`problems.jerk_filter.braking_envelope`, which the jerk filter's merge
    uses too): :math:`b_1 = v_0^2 + 2 a_0 \Delta s_0` exactly, then
    :math:`\underline b_{i+1} = \max(0, \underline b_i + 2 \underline a_i \Delta s_i)` and
    :math:`\underline a_{i+1} = \max(a_{\min,i+1}, \underline a_i + j_{\min,i}\Delta s_i / \underline v_i)`
    (the jerk term only with ``jerk=True``, and only where :math:`\underline v_i > 0`, since the
    exact jerk row vanishes at rest). Every feasible trajectory has :math:`b_i \ge \underline b_i`
    and :math:`a_i \ge \underline a_i` (by induction: a lower speed allows a larger change of
    acceleration), so :math:`\underline b_i > v_{ceiling,i}^2` proves that no formulation whose
    ceiling is at least ``v_ceiling`` has a feasible point. The converse does not hold (the
    test is sufficient, not necessary): a solver's own infeasibility verdict covers the rest.

    Returns ``(feasible, diagnosis)``; the diagnosis names the limit and the place. The
    formulations call it through :func:`timed_braking_check`, which times it.
    """
    b, a = braking_envelope_problem(problem, jerk=jerk)  # (the C kernel's rollout where it loads)
    diagnosis = braking_violation(problem.s, b, v_ceiling, problem.v0, problem.a0, problem.a_min, problem.j_min,
                                  jerk=jerk, road=problem.v_limit)
    if diagnosis:
        return False, diagnosis
    if jerk and problem.v0 > 0:
        # the first exact jerk row has v_0 = v0 fixed, so it bounds a_1 to an exact interval
        # (Python floats, the numpy scalars' values: a few us less; they overflow to +-inf without a
        # warning, v0 near 1e-308 making the reach unbounded, as it is at rest)
        ds0, lo1, hi1 = float(problem.s[1] - problem.s[0]), float(problem.a_min[1]), float(problem.a_max[1])
        reach_lo = problem.a0 + float(problem.j_min[0]) * ds0 / problem.v0
        reach_hi = problem.a0 + float(problem.j_max[0]) * ds0 / problem.v0
        tol = 1e-9 * max(1.0, abs(lo1), abs(hi1))
        if reach_hi < lo1 - tol or reach_lo > hi1 + tol:
            return False, (f"the jerk limits [{problem.j_min[0]:g}, {problem.j_max[0]:g}] m/s^3 take a0 = "
                           f"{problem.a0:g} m/s^2 at v0 = {problem.v0:g} m/s at most to [{reach_lo:.6g}, {reach_hi:.6g}] "
                           f"m/s^2 at s = {problem.s[1]:g} m, outside its limits [{lo1:g}, {hi1:g}] m/s^2")
    if a[-1] > 1e-9:
        return False, (f"cannot bring the acceleration from a0 = {problem.a0:g} m/s^2 down to 0 at the last point "
                       f"s = {problem.s[-1]:g} m within the jerk limit j_min = {problem.j_min[0]:g} m/s^3")
    return True, ""


def timed_braking_check(problem: Problem, v_ceiling: np.ndarray, *, jerk: bool = True) -> tuple[bool, str, float]:
    """:func:`braking_check` and the seconds it took: ``(feasible, diagnosis, seconds)``.

    Every formulation's pre-check goes through here and puts the seconds, summed over its calls,
    into ``extras["precheck_time_s"]`` (summed over the obstacle passes by
    :meth:`Formulation.solve`), which :attr:`Result.total_time` counts: the user waits for it as
    for the filters and the solver.
    """
    t0 = time.perf_counter()
    feasible, diagnosis = braking_check(problem, v_ceiling, jerk=jerk)
    return feasible, diagnosis, time.perf_counter() - t0
