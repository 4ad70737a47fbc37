"""The result of one solve: profiles, status, timings and exact-constraint metrics."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from problems.deprecated import renamed
from problems.metrics import Metrics, Profile, measure
from problems.problem import Problem

SOLVED, INFEASIBLE, FAILED = "solved", "infeasible", "failed"
#: A plan the solver solved that runs into an obstacle (see :func:`problems.metrics.clearance`).
UNSAFE = "unsafe"


@dataclass(frozen=True, eq=False)
class Result:
    """What a formulation returns.

    Attributes
    ----------
    problem : Problem
        The problem that was solved.
    formulation, solver : str
        Registry names.
    status : {"solved", "infeasible", "failed", "unsafe"}
        ``solved`` only when the solver said so and the plan keeps clear of every obstacle
        that enters ahead of it; ``unsafe`` when the solver solved it but the plan overlaps an
        obstacle (the profile is kept, to be plotted; the message names the obstacle, time
        and overlap); the profile of ``infeasible`` or ``failed`` must not be trusted (it
        may be NaN).
    message : str
        The solver's own status text, or the reason (e.g. the jerk filter's diagnosis).
    profile : Profile
        ``s, b, v, a, jerk, t`` on the grid (see :mod:`problems.metrics`).
    metrics : Metrics
        Measured on the exact constraints, whatever the formulation.
    objective : float
        The formulation's own objective value at the solution.
    iterations : int or None
        Solver iterations when the solver reports them.
    build_time, solve_time : float
        Seconds spent compiling the formulation in this call (0 when reused) and solving it
        (data evaluation + solver call); the filters and the pre-check are timed in ``extras``
        (``filter_time_s``, ``precheck_time_s``; :attr:`total_time` adds them).
    v_ceiling : ndarray, shape (N,)
        The speed ceiling the formulation imposed, m/s: ``v_hat``, ``v_f`` (``lp``),
        ``min(v_f, v_hat)`` (``lp_soft``) or the road limit (``nlp_time``).
    v_hat : ndarray, shape (N,)
        The obstacle-filtered speed limit :math:`\\hat v_{\\max}`, m/s (for ``nlp_time``, which
        runs no obstacle filter, the road limit ``problem.v_limit``). Old name ``v_obstacle``.
    v_f : ndarray or None
        The jerk-filtered velocity :math:`v_f`, m/s, of the formulations that run the jerk
        filter (``lp``, ``lp_soft``, ``slp``, ``autoware_qp``), else ``None``. Old name
        ``v_filtered``.
    extras : dict
        Formulation-specific information (filter times, initial guess, options, ...).
    """

    problem: Problem
    formulation: str
    solver: str
    status: str
    message: str
    profile: Profile
    metrics: Metrics
    objective: float
    iterations: int | None
    build_time: float
    solve_time: float
    v_ceiling: np.ndarray
    v_hat: np.ndarray
    v_f: np.ndarray | None = None
    extras: dict[str, Any] = field(default_factory=dict)

    # convenient views of the profile
    s = property(lambda self: self.profile.s)
    v = property(lambda self: self.profile.v)
    a = property(lambda self: self.profile.a)
    b = property(lambda self: self.profile.b)
    jerk = property(lambda self: self.profile.jerk)
    t = property(lambda self: self.profile.t)

    @property
    def solved(self) -> bool:
        return self.status == SOLVED

    @property
    def total_time(self) -> float:
        """Filters + pre-check + solve, s (the paper's "computational time"; build excluded):
        ``extras["filter_time_s"] + extras["precheck_time_s"] + solve_time``.

        The pre-check is the braking envelope the formulations roll out before they solve
        (:func:`formulations.base.braking_check`, timed by
        :func:`~formulations.base.timed_braking_check`): part of the wait. Also includes the
        solve of an initial guess by another formulation (the NLP's LP start,
        ``extras["init_time_s"]``): it is part of getting this answer.
        """
        x = self.extras
        return self.solve_time + x.get("filter_time_s", 0.0) + x.get("precheck_time_s", 0.0) + x.get("init_time_s", 0.0)

    def summary(self) -> dict[str, Any]:
        """The metrics.json / metrics.csv record: plain values, ``None`` for inf/NaN."""
        m = self.metrics.as_dict()
        gaps = m.pop("min_obstacle_gap_m")
        out: dict[str, Any] = {
            "scenario": self.problem.name,
            "formulation": self.formulation,
            "solver": self.solver,
            "status": self.status,
            "message": self.message,
            "objective": _num(self.objective),
            "build_time_s": self.build_time,
            "solve_time_s": self.solve_time,
            "filter_time_s": self.extras.get("filter_time_s", 0.0),
            "precheck_time_s": self.extras.get("precheck_time_s", 0.0),
            "iterations": self.iterations,
        }
        out.update(m)
        out["min_obstacle_gap_m"] = gaps
        return out

    # old names (issue 13), read-only and warning
    v_obstacle = renamed("Result", "v_obstacle", "v_hat")
    v_filtered = renamed("Result", "v_filtered", "v_f")


def _num(x: float) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


def make_result(problem: Problem, formulation: str, solver: str, status: str, message: str,
                b: np.ndarray, a: np.ndarray, **kwargs: Any) -> Result:
    """Assemble a :class:`Result`, measuring the profile on the exact constraints."""
    profile, metrics = measure(problem, b, a)
    return Result(problem=problem, formulation=formulation, solver=solver, status=status, message=message,
                  profile=profile, metrics=metrics, **kwargs)


def no_plan(problem: Problem, formulation: str, solver: str, status: str, message: str, *,
            build_time: float = 0.0, solve_time: float = 0.0, **kwargs: Any) -> Result:
    """A :class:`Result` without a profile (a proof of infeasibility before any solver ran, a
    start that could not be made): ``b``, ``a`` and the objective NaN, no iterations; ``kwargs``
    as :func:`make_result`'s (the ceilings, ``extras``)."""
    nan = np.full(problem.n, np.nan)
    return make_result(problem, formulation, solver, status, message, nan, nan, objective=float("nan"),
                       iterations=None, build_time=build_time, solve_time=solve_time, **kwargs)
