"""Tables of the paper's results: timing of repeated solves and a per-scenario summary.

Used by the scripts in ``figures/`` and by the notebooks; every number comes from a real run.
"""

from __future__ import annotations

import math
import os
import platform
import statistics
from typing import Any, Mapping, Sequence

import numpy as np

from formulations import solve
from problems.problem import Problem

#: Columns of the timing table, in order.
TIMING_COLUMNS = ("formulation", "solver", "status", "runs", "median_total_ms", "median_filter_ms",
                  "filter_share_pct", "median_solver_ms", "min_total_ms", "max_total_ms", "build_ms",
                  "paper_ms")

#: The paper's reported times (MacBook Pro 2019, i9 2.4 GHz), for comparison only.
PAPER_MS = {"lp": 5.10, "qp": 7.21, "nlp": 3463.0}

#: Columns of the scenario summary, in order.
SUMMARY_COLUMNS = ("scenario", "formulation", "solver", "status", "safe", "travel_time_s", "stops_at_s", "objective",
                   "max_abs_jerk", "min_jerk", "max_jerk", "max_jerk_violation", "max_abs_a", "min_obstacle_gap_m",
                   "solve_time_ms")
#: The columns that do not depend on the machine (the tracked scenario tables use these).
STABLE_SUMMARY_COLUMNS = tuple(c for c in SUMMARY_COLUMNS if c != "solve_time_ms")


def machine_info() -> dict[str, Any]:
    """Platform, CPU count and the versions of Python, NumPy, CasADi (the solvers ship with it)."""
    import casadi
    import matplotlib

    return {
        "platform": platform.platform(),
        "machine": platform.machine(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "casadi": casadi.__version__,
        "matplotlib": matplotlib.__version__,
        "solvers": f"HiGHS, PIQP, Ipopt as bundled with CasADi {casadi.__version__}",
    }


def time_solves(problem: Problem, formulation: str, *, runs: int = 20, warmup: int = 2,
                solver: str | None = None, **options: Any) -> dict[str, Any]:
    """Median timing of ``runs`` repeated solves after ``warmup`` untimed ones (build excluded).

    ``total`` is the pre-filters plus the solver call (:attr:`Result.total_time`, which for the
    NLP started from the LP's solution includes the LP's own total time).
    """
    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs}")
    from formulations import get_formulation

    # the one-off build, measured on a fresh instance (the registered one may be compiled already)
    build = type(get_formulation(formulation))().solve(problem, solver=solver, **options).build_time
    result = None
    for _ in range(max(warmup, 1)):
        result = solve(problem, formulation, solver=solver, **options)
    totals, filters, solver_times = [], [], []
    for _ in range(runs):
        result = solve(problem, formulation, solver=solver, **options)
        init = float(result.extras.get("init_time_s", 0.0))
        totals.append(result.total_time)
        filters.append(float(result.extras.get("filter_time_s", 0.0)))
        solver_times.append(result.solve_time + init)
    med_total = statistics.median(totals)
    med_filter = statistics.median(filters)
    return {
        "formulation": formulation,
        "solver": result.solver,
        "status": result.status,
        "runs": runs,
        "median_total_ms": 1e3 * med_total,
        "median_filter_ms": 1e3 * med_filter,
        "filter_share_pct": 100.0 * med_filter / med_total if med_total > 0 else float("nan"),
        "median_solver_ms": 1e3 * statistics.median(solver_times),
        "min_total_ms": 1e3 * min(totals),
        "max_total_ms": 1e3 * max(totals),
        "build_ms": 1e3 * build,
        "paper_ms": PAPER_MS.get(formulation),
    }


def timing_table(problem: Problem, formulations: Sequence[str] = ("lp", "qp", "nlp"), *, runs: int = 20,
                 warmup: int = 2, options: Mapping[str, Mapping[str, Any]] | None = None) -> list[dict[str, Any]]:
    """One :func:`time_solves` row per formulation."""
    options = dict(options or {})
    return [time_solves(problem, f, runs=runs, warmup=warmup, **dict(options.get(f, {}))) for f in formulations]


def summary_row(result, solve_time_s: float | None = None) -> dict[str, Any]:
    """The per-scenario summary of one result (``None`` where a value is undefined)."""
    m = result.metrics

    def num(x):
        return float(x) if x is not None and math.isfinite(x) else None

    travel = m.travel_time_s
    jerk_ok = result.solved and math.isfinite(m.max_jerk)
    t = result.total_time if solve_time_s is None else solve_time_s
    return {
        "scenario": result.problem.name,
        "formulation": result.formulation,
        "solver": result.solver,
        "status": result.status,
        # the exact safety verdict against the obstacles (None where there is no profile)
        "safe": ("yes" if m.safe else "NO") if result.status in ("solved", "unsafe") else None,
        # inf: the plan stops before the end of the path (stops_at_s says where)
        "travel_time_s": float(travel) if result.status in ("solved", "unsafe") and not math.isnan(travel) else None,
        "stops_at_s": m.stalled_at_s,
        "objective": num(result.objective),
        "max_abs_jerk": max(abs(m.max_jerk), abs(m.min_jerk)) if jerk_ok else None,
        "min_jerk": num(m.min_jerk) if jerk_ok else None,
        "max_jerk": num(m.max_jerk) if jerk_ok else None,
        "max_jerk_violation": num(m.max_jerk_violation),
        "max_abs_a": num(m.max_abs_a),
        "min_obstacle_gap_m": m.min_gap_m,
        "solve_time_ms": 1e3 * t,
    }


def format_cell(value: Any, column: str = "") -> str:
    """Readable text for a table cell: ``-`` for undefined, ``inf`` for a stop, 4 significant digits."""
    if value is None:
        return "-"
    if isinstance(value, float):
        if math.isinf(value):
            return "inf (stops)" if column == "travel_time_s" else ("inf" if value > 0 else "-inf")
        if math.isnan(value):
            return "nan"
        return f"{value:.4g}"
    return str(value).replace("|", "\\|")


def markdown(rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> str:
    """A GitHub-flavoured Markdown table with :func:`format_cell` cells."""
    lines = ["| " + " | ".join(columns) + " |", "|" + "|".join("---" for _ in columns) + "|"]
    lines += ["| " + " | ".join(format_cell(r.get(c), c) for c in columns) + " |" for r in rows]
    return "\n".join(lines) + "\n"
