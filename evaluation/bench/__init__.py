"""``jerkplan bench``: every formulation x solver, the paper's baselines, scaling, receding horizon.

Writes ``<out>/results.csv`` (one row per scenario x N x formulation x solver x mode),
``<out>/report.md`` (machine, versions, tables, ratios to the baselines, speed targets with
PASS/MISS and the measured figure) and ``figures/bench_scaling.png``.

One module per concern:

===========  ==================================================================================
cases        which problems and how much effort: scenarios, sizes, solver groups, oracle problems
timing       warm-up, adaptive run counts, medians, sizes interleaved (:mod:`.timing` says how)
breakdown    where the time of one LP and one NLP solve goes, part by part
runner       the named tasks that measure the rows, and :func:`run`
targets      the PASS/MISS targets and the comparisons (SLP beside Ipopt, baselines, peers)
report       the Markdown report, the scaling figure, machine and versions
cli          ``jerkplan bench`` / ``python -m evaluation.bench``
===========  ==================================================================================

The problem families (:func:`problems.families.scaling_problem`, :func:`problems.families.perturbed`)
live in :mod:`problems`, below the formulations.
"""

from .breakdown import time_breakdown
from .cases import NATIVE_SOLVERS, PEER_SOLVERS, SLOW_IN_QUICK, WARM_SOLVERS, oracle_problems
from .cli import add_parser, main
from .report import BASELINES_HINT, NOT_INSTALLED
from .runner import COLUMNS, oracle_table, run
from .targets import slp_vs_ipopt, targets

__all__ = ["BASELINES_HINT", "COLUMNS", "NATIVE_SOLVERS", "NOT_INSTALLED", "PEER_SOLVERS", "SLOW_IN_QUICK",
           "WARM_SOLVERS", "add_parser", "main", "oracle_problems", "oracle_table", "run", "slp_vs_ipopt",
           "targets", "time_breakdown"]
