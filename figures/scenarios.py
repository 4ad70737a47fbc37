"""The NLP/QP/LP comparison on each of the five scenarios of the authors' public code.

For each scenario ``scenario_<name>.png/.pdf`` (velocity, acceleration, exact jerk and the s-t
plane) and ``table_scenario_<name>.md/.csv`` (travel time, objective, max exact jerk, max |a|,
min obstacle gap and the safety verdict per formulation); plus ``table_scenarios.md/.csv`` with all rows.
A travel time of ``inf`` means the plan stops before the end of the path (``stops_at_s``).
No timings: they depend on the machine (``table_timing.py`` writes them, untracked).
"""

from __future__ import annotations

from pathlib import Path

from evaluation.compare import compare
from evaluation.plots import plot_comparison
from evaluation.report import write_csv
from evaluation.tables import STABLE_SUMMARY_COLUMNS, markdown, summary_row
from problems.files import atomic_write_text
from problems.scenario import load_scenario

from ._common import PUBLIC_SCENARIOS, out_path, run, save
from .fig4_compare import title_of

FORMULATIONS = ("nlp", "qp", "lp")

NOTE = ("Travel time `inf (stops)`: the plan stops before the end of the path, at `stops_at_s` (a static obstacle "
        "ahead). Jerk in m/s^3 (the exact jerk (da/ds) sqrt(b)), `max_abs_a` in m/s^2, `min_obstacle_gap_m`: "
        "smallest gap to an obstacle that enters ahead while it is on the path (`-`: none is ahead; `safe`: the "
        "exact verdict, see the README). Solve times depend on the machine: they are in `table_timing.md` "
        "(written by `make figures`, not tracked), not here, so that these tables stay the same on every run.")


def scenario_rows(results) -> list[dict]:
    """The machine-independent summary rows (:data:`STABLE_SUMMARY_COLUMNS`) of ``results``."""
    return [{k: v for k, v in summary_row(r).items() if k in STABLE_SUMMARY_COLUMNS} for r in results]


def main(out_dir: str | Path | None = None, scenarios=PUBLIC_SCENARIOS) -> list[Path]:
    written: list[Path] = []
    all_rows: list[dict] = []
    for name in scenarios:
        problem = load_scenario(name)
        results = compare(problem, FORMULATIONS)
        title = f"{title_of(results)}\n{problem.description}"
        written += save(plot_comparison(results, title=title, st_panel=True), out_dir, f"scenario_{name}")
        rows = scenario_rows(results)
        all_rows += rows
        written.append(write_csv(rows, out_path(out_dir, f"table_scenario_{name}.csv"), STABLE_SUMMARY_COLUMNS))
        text = f"# Scenario `{name}`\n\n{problem.description}\n\n{markdown(rows, STABLE_SUMMARY_COLUMNS)}\n{NOTE}\n"
        written.append(atomic_write_text(out_path(out_dir, f"table_scenario_{name}.md"), text))
    written.append(write_csv(all_rows, out_path(out_dir, "table_scenarios.csv"), STABLE_SUMMARY_COLUMNS))
    text = f"# The five public scenarios\n\n{markdown(all_rows, STABLE_SUMMARY_COLUMNS)}\n{NOTE}\n"
    written.append(atomic_write_text(out_path(out_dir, "table_scenarios.md"), text))
    return written


if __name__ == "__main__":
    run(main)
