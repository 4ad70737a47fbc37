"""The NLP/QP/LP comparison on each of the five scenarios of the authors' public code.

For each scenario ``scenario_<name>.png/.pdf`` (velocity, acceleration, exact jerk and the s-t
plane) and ``table_scenario_<name>.md/.csv`` (travel time, objective, max exact jerk, max |a|,
min obstacle gap, solve time per formulation); plus ``table_scenarios.md/.csv`` with all rows.
A travel time of ``inf`` means the plan stops before the end of the path (``stops_at_s``).
Solve time: pre-filters + solver call, median of ``RUNS`` solves, build excluded.
"""

from __future__ import annotations

import statistics
from pathlib import Path

from evaluation.compare import compare
from evaluation.plots import plot_comparison
from evaluation.report import write_csv
from evaluation.tables import SUMMARY_COLUMNS, markdown, summary_row
from formulations import solve
from problems.files import atomic_write_text
from problems.scenario import load_scenario

from ._common import PUBLIC_SCENARIOS, out_path, run, save
from .fig4_compare import title_of

FORMULATIONS = ("nlp", "qp", "lp")
RUNS = 5

NOTE = ("Travel time `inf (stops)`: the plan stops before the end of the path, at `stops_at_s` (a static obstacle "
        "ahead). Jerk in m/s^3 (the exact jerk (da/ds) sqrt(b)), `max_abs_a` in m/s^2, `min_obstacle_gap_m`: "
        "smallest gap to the obstacle while it is on the path (negative: the ego vehicle overlaps it), solve "
        "time: pre-filters + solver call, median of {runs} solves (build excluded).")


def scenario_rows(results, runs: int = RUNS) -> list[dict]:
    rows = []
    for r in results:
        times = [r.total_time] + [solve(r.problem, r.formulation, solver=r.solver).total_time for _ in range(runs - 1)]
        rows.append(summary_row(r, statistics.median(times)))
    return rows


def main(out_dir: str | Path | None = None, scenarios=PUBLIC_SCENARIOS, runs: int = RUNS) -> list[Path]:
    written: list[Path] = []
    all_rows: list[dict] = []
    for name in scenarios:
        problem = load_scenario(name)
        results = compare(problem, FORMULATIONS)
        title = f"{title_of(results)}\n{problem.description}"
        written += save(plot_comparison(results, title=title, st_panel=True), out_dir, f"scenario_{name}")
        rows = scenario_rows(results, runs)
        all_rows += rows
        written.append(write_csv(rows, out_path(out_dir, f"table_scenario_{name}.csv"), SUMMARY_COLUMNS))
        text = f"# Scenario `{name}`\n\n{problem.description}\n\n{markdown(rows, SUMMARY_COLUMNS)}\n{NOTE.format(runs=runs)}\n"
        written.append(atomic_write_text(out_path(out_dir, f"table_scenario_{name}.md"), text))
    written.append(write_csv(all_rows, out_path(out_dir, "table_scenarios.csv"), SUMMARY_COLUMNS))
    text = f"# The five public scenarios\n\n{markdown(all_rows, SUMMARY_COLUMNS)}\n{NOTE.format(runs=runs)}\n"
    written.append(atomic_write_text(out_path(out_dir, "table_scenarios.md"), text))
    return written


if __name__ == "__main__":
    run(main)
