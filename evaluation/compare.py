"""Solve one problem with several formulations and put the results side by side."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

from formulations import solve
from problems.problem import Problem

from .plots import plot_comparison, save_figure
from .report import METRIC_COLUMNS, metrics_rows, write_csv

DEFAULT_FORMULATIONS = ("nlp", "qp", "lp")


def compare(problem: Problem, formulations: Sequence[str] = DEFAULT_FORMULATIONS,
            solvers: Mapping[str, str] | None = None, options: Mapping[str, Mapping[str, Any]] | None = None) -> list:
    """Solve ``problem`` with each formulation (its default solver unless ``solvers`` names one).

    ``options`` maps a formulation name to its formulation options, e.g.
    ``{"qp": {"w_smooth": 20}}``.
    """
    solvers = dict(solvers or {})
    options = dict(options or {})
    return [solve(problem, f, solver=solvers.get(f), **dict(options.get(f, {}))) for f in formulations]


def write_comparison(results: Sequence, out_dir: str | Path, *, title: str | None = None) -> list[Path]:
    """Write ``compare.png`` (profiles + s-t panel) and ``metrics.csv`` into ``out_dir``."""
    out = Path(out_dir)
    problem = results[0].problem
    fig = plot_comparison(results, title=title or f"{problem.name}: {problem.description}",
                          st_panel=bool(problem.obstacles))
    written = save_figure(fig, out / "compare.png")
    written.append(write_csv(metrics_rows(results), out / "metrics.csv", METRIC_COLUMNS))
    return written
