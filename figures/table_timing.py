"""Table: the paper's timing result, measured on this machine.

LP total (obstacle filter + jerk filter + LP solve) with the share spent in the pre-filters
(with the default solver, jerkplan's ``banded_simplex``, beside HiGHS's simplex and
``banded_ipm``), QP (PIQP and ``banded_ipm``) and NLP; the median of ``RUNS`` repeated solves
after a warm-up (the one-off CasADi build is excluded and reported separately). The NLP starts from the LP's solution (its default), whose
time is included in its total. Machine and versions are written beside the table.
"""

from __future__ import annotations

from pathlib import Path

from evaluation.report import write_csv
from evaluation.tables import TIMING_COLUMNS, machine_info, markdown, time_solves, timing_table
from formulations import SOLVERS
from problems.files import atomic_write_text
from problems.scenario import load_scenario

from ._common import out_path, run

SCENARIO = "paper"
RUNS = 20
WARMUP = 2
MACHINE_COLUMNS = ("platform", "cpu_count", "python", "numpy", "casadi")


def main(out_dir: str | Path | None = None, runs: int = RUNS) -> list[Path]:
    problem = load_scenario(SCENARIO)
    rows = timing_table(problem, ("lp", "qp", "nlp"), runs=runs, warmup=WARMUP)
    # beside the defaults: the other LP solvers of interest (HiGHS's simplex, the established
    # reference; jerkplan's interior point) and banded_ipm for the QP, where installed
    lp_rows = [r for r in rows if r["formulation"] == "lp"]
    for sname in ("highspy", "banded_ipm"):
        if SOLVERS[sname].available() and all(r["solver"] != sname for r in lp_rows):
            lp_rows.append(time_solves(problem, "lp", runs=runs, warmup=WARMUP, solver=sname))
    qp_rows = [r for r in rows if r["formulation"] == "qp"]
    if SOLVERS["banded_ipm"].available() and all(r["solver"] != "banded_ipm" for r in qp_rows):
        qp_rows.append(time_solves(problem, "qp", runs=runs, warmup=WARMUP, solver="banded_ipm"))
    rows = lp_rows + qp_rows + [r for r in rows if r["formulation"] == "nlp"]
    env = machine_info()
    for row in rows:
        row.update({k: env[k] for k in MACHINE_COLUMNS})
    csv_path = write_csv(rows, out_path(out_dir, "table_timing.csv"), TIMING_COLUMNS + MACHINE_COLUMNS)
    lines = [
        f"# Timing ({SCENARIO} scenario, N = {problem.n})",
        "",
        f"Median of {runs} solves after {WARMUP} warm-up solves; times in ms; build (CasADi compile, once per "
        "grid size) excluded from the totals. `median_total_ms` = pre-filters + solver call; "
        "`filter_share_pct` = share of the total spent in the pre-filters (obstacle filter, and the jerk "
        "filter for the LP). The NLP (Ipopt) starts from the LP's solution; that LP's time is included. "
        "`paper_ms`: the paper's numbers (MacBook Pro 2019, i9 2.4 GHz; Gurobi / OSQP / NLOPT SLSQP), "
        "for comparison only.",
        "",
        markdown(rows, TIMING_COLUMNS),
        "Machine and versions:",
        "",
        *[f"- {k}: {v}" for k, v in env.items()],
        "",
    ]
    md_path = atomic_write_text(out_path(out_dir, "table_timing.md"), "\n".join(lines))
    return [md_path, csv_path]


if __name__ == "__main__":
    run(main)
