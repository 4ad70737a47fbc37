"""The ``jerkplan`` command line.

Exit status: 0 solved, 1 a solver did not solve (infeasible / failed), 2 bad input (one line on
stderr, never a traceback), 3 the plan runs into an obstacle (status ``unsafe``; the line says
which obstacle, when and by how much). ``simulate``: 0 no collision and every cycle solved or
recovered, 1 planner failures not recovered, 3 a collision.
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

    m = sub.add_parser("simulate", help="closed loop: re-plan every cycle while a vehicle with actuator lag follows the "
                                        "plans; write trace.csv and summary.json")
    m.add_argument("scenario", help="built-in scenario name or path to a TOML file")
    m.add_argument("--formulation", "-f", default="lp", help="lp, qp, nlp, lp_soft or any registered name (default: lp)")
    m.add_argument("--solver", "-s", default=None, help="solver name (default: the formulation's)")
    m.add_argument("--option", "-o", action="append", metavar="KEY=VALUE",
                   help="formulation option, e.g. obstacle_model=paper (a_end is always free)")
    m.add_argument("--rate", type=float, default=10.0, help="planning cycles per second, Hz (default 10)")
    m.add_argument("--lag", type=float, default=0.2, help="actuator time constant, s (default 0.2; 0: none)")
    m.add_argument("--speed-gain", type=float, default=1.0,
                   help="speed feedback added to the plan's acceleration, 1/s (default 1; 0: none)")
    m.add_argument("--noise", type=float, default=0.0, help="std of the obstacles' measured speed, m/s (default 0)")
    m.add_argument("--seed", type=int, default=0, help="seed of that noise (default 0)")
    m.add_argument("--horizon", type=float, default=None, help="planning horizon, m (default: the scenario's length)")
    m.add_argument("--duration", type=float, default=120.0, help="longest simulated time, s (default 120)")
    m.add_argument("--out", type=Path, default=None, help="output folder for trace.csv and summary.json")
    m.add_argument("--no-progress", action="store_true", help="no progress bar (off anyway when stderr is not a terminal)")

    w = sub.add_parser("sweep", help="generated scenarios x formulations x solvers, locally or on Dask; write "
                                     "results.csv and summary.md (resumable)")
    w.add_argument("--scenarios", type=int, default=1000, help="number of generated scenarios (default 1000)")
    w.add_argument("--seed", type=int, default=0, help="generator seed (default 0)")
    w.add_argument("--formulations", default="lp,qp,nlp", help="comma-separated (default: lp,qp,nlp)")
    w.add_argument("--solvers", default=None,
                   help="comma-separated: each formulation with those it accepts (default: each one's default)")
    w.add_argument("--option", "-o", action="append", metavar="KEY=VALUE",
                   help="formulation option for all (w_smooth=20) or one formulation (qp.w_smooth=20)")
    w.add_argument("--workers", type=int, default=None, help="local processes (default: the cores; 0: in process)")
    w.add_argument("--scheduler", default=None, help="Dask scheduler address, e.g. tcp://host:8786 (needs .[sweep])")
    w.add_argument("--write-scenarios", action="store_true", help="also write every scenario as DIR/scenarios/*.toml")
    w.add_argument("--out", type=Path, required=True, help="output folder (a rerun into it resumes)")
    w.add_argument("--no-progress", action="store_true", help="no progress bar (off anyway when stderr is not a terminal)")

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


def _cmd_simulate(args) -> int:
    from problems.scenario import load_scenario

    from .simulate import check_out_dir, simulate

    problem = load_scenario(args.scenario)
    if args.out:
        check_out_dir(args.out)  # before a long run, not after it
    sim = simulate(problem, args.formulation, solver=args.solver, rate=args.rate, lag=args.lag,
                   speed_gain=args.speed_gain, noise=args.noise, seed=args.seed, horizon=args.horizon,
                   duration=args.duration, options=_options(args.option), progress=False if args.no_progress else None)
    s = sim.summary
    gap = "no obstacle ahead" if s["min_gap_m"] is None else f"min gap {s['min_gap_m']:.3f} m"
    arrival = "did not arrive" if s["arrival_time_s"] is None else f"arrived at {s['arrival_time_s']:.2f} s"
    statuses = ", ".join(f"{n} {k}" for k, n in s["statuses"].items())
    solve_ms = "" if s["median_solve_ms"] is None else \
        f", solve median {s['median_solve_ms']:.2f} ms, max {s['max_solve_ms']:.2f} ms"
    print(f"{problem.name}: {sim.formulation} [{sim.solver}] closed loop, {s['cycles']} cycles at {s['rate_hz']:g} Hz "
          f"({statuses}); end: {s['end']}, {arrival}")
    print(f"  collisions {s['collisions']}, {gap}; experienced jerk in [{s['min_jerk']:.3f}, {s['max_jerk']:.3f}] "
          f"m/s^3 (limits [{s['j_min']:g}, {s['j_max']:g}]), max |a| {s['max_abs_a']:.3f} m/s^2, "
          f"v over limit by {s['max_v_violation']:.3g} m/s{solve_ms}")
    if s["unrecovered_failures"]:
        first = s["failures"][0] if s["failures"] else None
        why = f": first at t = {first['t']:.2f} s, {first['status']}: {first['message']}" if first else ""
        print(f"  {s['unrecovered_failures']} planner failure(s) not recovered{why}")
    if args.out:
        for path in sim.write(args.out):
            print(f"wrote {path}")
    return sim.exit_code


def _cmd_sweep(args) -> int:
    from .sweep import sweep

    names = lambda text: [x.strip() for x in text.split(",") if x.strip()]  # noqa: E731
    try:
        res = sweep(args.out, scenarios=args.scenarios, seed=args.seed, formulations=names(args.formulations),
                    solvers=None if args.solvers is None else names(args.solvers), options=_options(args.option),
                    workers=args.workers, scheduler=args.scheduler, progress=False if args.no_progress else None,
                    write_scenarios=args.write_scenarios)
    except KeyboardInterrupt:  # every finished row is on disk: say so, not a traceback
        print(f"jerkplan: sweep interrupted; the finished rows are in {args.out / 'results.csv'}, "
              "the same command resumes", file=sys.stderr)
        return 130
    failed = sum(r["status"] == "failed" for r in res.rows)
    print(f"sweep: {len(res.rows)} rows ({res.ran} solved now, {res.skipped} already done; {res.where}); "
          f"{failed} failed")
    for path in res.paths:
        print(f"wrote {path}")
    return 0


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


COMMANDS = {"solve": _cmd_solve, "compare": _cmd_compare, "simulate": _cmd_simulate, "sweep": _cmd_sweep, "scenarios": _cmd_scenarios, "solvers": _cmd_solvers}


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
