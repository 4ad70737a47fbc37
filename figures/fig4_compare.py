"""Fig. 4: NLP, QP and LP on the paper scenario: velocity, acceleration and exact jerk sharing
the s axis, limits dashed, plus the s-t plane with the obstacle.
"""

from __future__ import annotations

from pathlib import Path

from evaluation.compare import compare
from evaluation.plots import plot_comparison
from problems.scenario import load_scenario

from ._common import run, save

SCENARIO = "paper"


def title_of(results) -> str:
    """Scenario name and each formulation's travel time."""
    problem = results[0].problem
    parts = []
    for r in results:
        t = r.metrics.travel_time_s
        parts.append(f"{r.formulation.upper()} {'stops' if t == float('inf') else f'{t:.2f} s'}")
    return f"{problem.name}: NLP vs QP vs LP (arrival: {', '.join(parts)})"


def main(out_dir: str | Path | None = None) -> list[Path]:
    problem = load_scenario(SCENARIO)
    results = compare(problem, ("nlp", "qp", "lp"))
    title = "Fig. 4 - " + title_of(results)
    return save(plot_comparison(results, title=title, st_panel=True), out_dir, "fig4_compare")


if __name__ == "__main__":
    run(main)
