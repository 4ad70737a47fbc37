"""The ``jerkplan`` command line.

Exit status: 0 solved, 1 a solver did not solve (infeasible / failed), 2 bad input (one line on
stderr, never a traceback), 3 the plan runs into an obstacle (status ``unsafe``; the line says
which obstacle, when and by how much).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Sequence

from problems.errors import JerkplanError


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def _parse_value(text: str) -> Any:
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return {"true": True, "false": False, "none": None}.get(text.lower(), text)


def _options(pairs: Sequence[str]) -> dict[str, Any]:
    out = {}
    for pair in pairs or ():
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise JerkplanError(f"--option {pair!r}: expected KEY=VALUE, e.g. w_smooth=20")
        out[key] = _parse_value(value)
    return out


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="jerkplan", description="Jerk-constrained velocity planning: exact NLP, pseudo-jerk QP, "
                                              "filtered LP.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    s = sub.add_parser("solve", help="solve one scenario with one formulation")
    s.add_argument("scenario", help="built-in scenario name or path to a TOML file")
    s.add_argument("--formulation", "-f", default="lp",
                   help="lp, qp, nlp, lp_soft or any registered name (default: lp; see `jerkplan solvers`)")
    s.add_argument("--solver", "-s", default=None, help="solver name (default: the formulation's)")
    s.add_argument("--option", "-o", action="append", metavar="KEY=VALUE",
                   help="formulation option, e.g. w_smooth=20, objective=normalized, init=paper")
    s.add_argument("--out", type=Path, help="write the profile CSV (s,v,a,jerk,t)")
    s.add_argument("--metrics", type=Path, help="write the metrics JSON")
    s.add_argument("--plot", type=Path, help="write a velocity/acceleration/jerk figure (PNG)")

    c = sub.add_parser("compare", help="solve one scenario with nlp, qp and lp; write compare.png and metrics.csv")
    c.add_argument("scenario")
    c.add_argument("--out", type=Path, required=True, help="output folder")
    c.add_argument("--formulations", default="nlp,qp,lp", help="comma-separated (default: nlp,qp,lp)")

    sub.add_parser("scenarios", help="list the built-in scenarios")
    sub.add_parser("solvers", help="list formulations and the solvers each accepts, with availability")
    from . import bench
    bench.add_parser(sub)
    return p


def _cmd_solve(args) -> int:
    from formulations import solve
    from problems.scenario import load_scenario

    from .report import write_metrics_json, write_profile

    problem = load_scenario(args.scenario)
    result = solve(problem, args.formulation, solver=args.solver, **_options(args.option))
    m = result.metrics
    travel = "inf (stops before the end of the path)" if m.travel_time_s == float("inf") else f"{m.travel_time_s:.3f} s"
    print(f"{problem.name}: {result.formulation} [{result.solver}] {result.status} - {result.message}")
    if result.status in ("solved", "unsafe"):
        print(f"  objective {result.objective:.6g}, travel time {travel}, exact jerk in "
              f"[{m.min_jerk:.4g}, {m.max_jerk:.4g}] m/s^3, violations v {m.max_v_violation:.2g} "
              f"a {m.max_a_violation:.2g} j {m.max_jerk_violation:.2g}")
        print(f"  build {result.build_time * 1e3:.1f} ms, filters {result.extras.get('filter_time_s', 0) * 1e3:.2f} ms, "
              f"solve {result.solve_time * 1e3:.2f} ms")
        print(f"  {_safety_line(result)}")
    if args.out:
        write_profile(result, args.out)
    if args.metrics:
        write_metrics_json(result, args.metrics)
    if args.plot:
        from .plots import plot_comparison, save_figure

        save_figure(plot_comparison([result], title=f"{problem.name}: {result.formulation} [{result.solver}]",
                                    st_panel=bool(problem.obstacles)), args.plot)
    return _exit_code([result])


def _safety_line(result) -> str:
    """One line: the smallest gap to the obstacles ahead, or which one the plan runs into."""
    m, problem = result.metrics, result.problem
    if not problem.obstacles:
        return "obstacles: none"
    bad = m.first_unsafe
    if bad is not None:
        return f"UNSAFE: {bad.describe(problem.obstacles[bad.index])}"
    ahead = [c for c in m.clearances if c.ahead and c.min_gap_m != float("inf")]
    if not ahead:
        return f"safe: none of the {len(problem.obstacles)} obstacle(s) is ahead of the plan while it is on the path"
    c = min(ahead, key=lambda c: c.min_gap_m)
    return (f"safe: smallest gap {c.min_gap_m:.3f} m to obstacle {c.index} at t = {c.t_min_gap_s:.2f} s "
            f"({c.margin_to_d_beta_m:+.3f} m against d_beta = {problem.d_beta:g} m)")


def _exit_code(results) -> int:
    """3 if any plan is unsafe, else 1 if any did not solve, else 0."""
    if any(r.status == "unsafe" for r in results):
        return 3
    return 0 if all(r.solved for r in results) else 1


def _cmd_compare(args) -> int:
    from problems.scenario import load_scenario

    from .compare import compare, write_comparison

    problem = load_scenario(args.scenario)
    names = [f.strip() for f in args.formulations.split(",") if f.strip()]
    results = compare(problem, names)
    for path in write_comparison(results, args.out):
        print(f"wrote {path}")
    for r in results:
        m = r.metrics
        print(f"  {r.formulation:4s} [{r.solver}] {r.status}: travel time {m.travel_time_s:.3f} s, "
              f"objective {r.objective:.6g}, jerk [{m.min_jerk:.3g}, {m.max_jerk:.3g}]; {_safety_line(r)}")
    return _exit_code(results)


def _cmd_scenarios(args) -> int:
    from problems.scenario import describe_builtins

    for name, description in describe_builtins():
        print(f"{name:14s} {description}")
    return 0


def _cmd_solvers(args) -> int:
    from formulations import FORMULATIONS, SOLVERS

    for name, f in FORMULATIONS.items():
        marks = [f"{s}{'' if SOLVERS[s].available() else ' (not installed)'}" for s in f.solvers]
        print(f"{name:4s} {f.description}\n     solvers: {', '.join(marks)} (default {f.default_solver})")
    return 0


COMMANDS = {"solve": _cmd_solve, "compare": _cmd_compare, "scenarios": _cmd_scenarios, "solvers": _cmd_solvers}


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    handler = COMMANDS.get(args.command) or getattr(args, "handler", None)
    try:
        return handler(args)
    except JerkplanError as exc:
        print(f"jerkplan: error: {exc}", file=sys.stderr)
        return 2
    except (OSError, ValueError, TypeError) as exc:  # e.g. an unwritable --out path
        print(f"jerkplan: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
