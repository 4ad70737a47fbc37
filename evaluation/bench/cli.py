"""``jerkplan bench [--quick]`` and ``python -m evaluation.bench``: the arguments and the command."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Sequence

from .cases import CASE_BUDGET_S, SOLVE_LIMIT_S


def _seconds(text: str) -> float:
    """A cap's value: a positive finite number of seconds (argparse names the flag)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number of seconds: {text!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive finite number of seconds, got {text!r}")
    return v


def _arguments(b: argparse.ArgumentParser) -> argparse.ArgumentParser:
    b.add_argument("--quick", action="store_true", help="one scenario, few runs, small scaling (< 1 min)")
    b.add_argument("--out", type=Path, default=Path("bench"), help="output folder (default: bench/)")
    b.add_argument("--runs", type=int, default=None, help="timed runs per configuration (default 30; quick 5)")
    b.add_argument("--figure", type=Path, default=None,
                   help="scaling figure (default: figures/bench_scaling.png; quick: <out>/bench_scaling.png)")
    b.add_argument("--case-budget", type=_seconds, default=CASE_BUDGET_S, metavar="S",
                   help=f"wall-time cap of one configuration in s: its repeats stop there, and one whose first call "
                        f"cannot be repeated within it is reported from that call (default {CASE_BUDGET_S:g})")
    b.add_argument("--solve-limit", type=_seconds, default=SOLVE_LIMIT_S, metavar="S",
                   help=f"hard limit on one call in s: it is killed and its row says 'timeout after S s' "
                        f"(default {SOLVE_LIMIT_S:g})")
    b.add_argument("--no-progress", action="store_true", help="no progress bar")
    b.add_argument("--render", action="store_true",
                   help="measure nothing: re-draw report.md and the figure from a finished run in --out (run.json)")
    b.set_defaults(handler=_cmd_bench)
    return b


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``bench`` sub-command."""
    return _arguments(subparsers.add_parser(
        "bench", help="benchmark formulations x solvers against the paper's baselines"))


def _cmd_bench(args) -> int:
    from .runner import render, run

    paths = render(args.out, args.figure) if args.render else run(quick=args.quick, out=args.out, runs=args.runs, figure=args.figure, progress=not args.no_progress,
                case_budget_s=args.case_budget, solve_limit_s=args.solve_limit)
    for p in paths:
        print(f"wrote {p}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m evaluation.bench [--quick] ...``: the same as ``jerkplan bench ...``."""
    parser = _arguments(argparse.ArgumentParser(prog="python -m evaluation.bench",
                                                description="benchmark formulations x solvers against the "
                                                            "paper's baselines"))
    args = parser.parse_args(argv)
    from problems.errors import JerkplanError

    try:
        return args.handler(args)
    except JerkplanError as exc:  # one line, as jerkplan bench says it
        print(f"python -m evaluation.bench: error: {exc}", file=sys.stderr)
        return 2
