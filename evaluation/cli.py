"""The ``jerkplan`` command line.

Exit status: 0 solved, 1 a solver did not solve (infeasible / failed), 2 bad input (one line on
stderr, never a traceback), 3 the plan runs into an obstacle (status ``unsafe``; the line says
which obstacle, when and by how much). ``simulate``: 0 no collision and every cycle solved or
recovered, 1 planner failures not recovered, 3 a collision.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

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


def _options(pairs: Sequence[str] | None) -> dict[str, Any]:
    """``KEY=VALUE`` strings -> {key: value} (numbers and true/false/none parsed). A pair with no
    ``=``, no key or no value, a NaN value (no option means anything by it) or a key given twice
    is a one-line error naming it, before anything is solved."""
    out: dict[str, Any] = {}
    for pair in pairs or ():
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise JerkplanError(f"--option {pair!r}: expected KEY=VALUE, e.g. w_smooth=20")
        if not value:
            raise JerkplanError(f"--option {pair!r}: no value after '=' (give {key}=VALUE)")
        parsed = _parse_value(value)
        if isinstance(parsed, float) and math.isnan(parsed):
            raise JerkplanError(f"--option {pair!r}: {key} is not a number (NaN); give a finite value")
        if key in out:
            raise JerkplanError(f"--option {key}: given twice ({key}={out[key]!r} and {pair}); give it once")
        out[key] = parsed
    return out


def _split_options(formulation: str, pairs: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """``KEY=VALUE`` pairs of ``--option`` -> (formulation options, solver options).

    A key the formulation has (``w_smooth``, ``objective``, ...) is a formulation option; any
    other key passes through to the solver (``tol=1e-6`` for the C solvers, ``ipopt.tol=1e-8``
    (a dotted key: a nested CasADi option), ``time_limit``, ``max_iter``), which validates it.
    """
    from formulations import get_formulation
    from formulations.base import COMMON_DEFAULTS

    f = get_formulation(formulation)
    known = {**COMMON_DEFAULTS, **f.defaults}
    form: dict[str, Any] = {}
    solver: dict[str, Any] = {}
    for key, value in pairs.items():
        if key in known:
            form[key] = value
            continue
        *heads, last = key.split(".")
        if not all(heads) or not last:
            raise JerkplanError(f"--option {key}: a dotted key needs a name on both sides of every dot, e.g. ipopt.tol")
        node = solver
        for depth, h in enumerate(heads):
            if not isinstance(node.setdefault(h, {}), dict):  # ipopt=1 given, then ipopt.tol
                raise JerkplanError(f"--option {key}: {'.'.join(heads[:depth + 1])} is also given a value; "
                                    "give the nested options or the value, not both")
            node = node[h]
        if isinstance(node.get(last), dict):  # ipopt.tol given, then ipopt=1
            raise JerkplanError(f"--option {key}: also given nested options ({key}.KEY); give one or the other")
        node[last] = value
    return form, solver


def _solve_cli(problem, formulation: str, solver: str | None, pairs: Mapping[str, Any], **limits):
    """:func:`formulations.solve` with ``--option`` pairs routed (:func:`_split_options`).

    A passed-through key the solver rejects is a one-line :class:`JerkplanError` naming the keys
    and the formulation's own options (exit 2), whether the solver refuses it when built (an
    error), raises on it, or only when called (CasADi's HiGHS, CLP and FATROP read their
    options in the call: a ``failed`` result whose message is a ``solver error``). Without
    solver options of the user's a solver's error is not turned into bad input.
    """
    from formulations import SOLVERS, get_formulation, solve
    from formulations.base import COMMON_DEFAULTS
    from formulations.conic import first_line
    from formulations.solvers import LIMIT_OPTIONS

    form, solver_options = _split_options(formulation, pairs)
    limits = {k: v for k, v in limits.items() if v is not None}
    both = [k for k in limits if k in solver_options]
    if both:  # which would win is not obvious: refuse, as a key given twice
        raise JerkplanError(f"--{both[0].replace('_', '-')} and --option {both[0]}: the same limit given twice; "
                            "give one")
    raw = {k: v for k, v in solver_options.items() if k not in LIMIT_OPTIONS}  # the user's, not jerkplan's limits

    def rejected(cause: str) -> JerkplanError:
        valid = ", ".join(sorted({**COMMON_DEFAULTS, **get_formulation(formulation).defaults}))
        pairs = _flat(raw)
        passed = ", ".join(f"{k}={v!r}" for k, v in pairs)
        name = solver or get_formulation(formulation).default_solver
        spec = SOLVERS.get(name)
        flat = [k for k, _ in pairs if "." not in k and spec is not None and k != spec.plugin]
        hint = ""  # CasADi's plugins (but qpOASES) take their own options in a dictionary under their name
        if spec is not None and spec.interface in ("conic", "nlpsol") and name != "qpoases" and flat:
            hint = f"; {name}'s own options are nested: e.g. {spec.plugin}.{flat[0]}=..."
        return JerkplanError(f"{cause} (--option {passed}: not options of formulation {formulation!r}, so passed "
                             f"to the solver{hint}; the formulation's own are {valid})")

    try:
        result = solve(problem, formulation, solver=solver, solver_options=solver_options or None, **limits, **form)
    except JerkplanError as exc:
        if raw and "option" in str(exc).lower():
            raise rejected(str(exc)) from None
        raise
    except Exception as exc:  # noqa: BLE001 - a plugin that raises on an option it does not know (HPIPM, ProxQP)
        if not raw:
            raise
        name = solver or get_formulation(formulation).default_solver
        raise rejected(f"solver {name!r} raised on its options: {_cause(first_line(exc))}") from None
    if raw and result.status == "failed" and "solver error:" in result.message:
        cause = _cause(result.message.split("solver error:", 1)[1])
        raise rejected(f"solver {result.solver!r} failed on its options: {cause}")
    return result


def _cause(text: str) -> str:
    """A solver's error without CasADi's source location (``.../clp_interface.cpp:333: ``)."""
    return re.sub(r"^\S*\.(?:cpp|hpp|cc|c|h):\d+:\s*", "", text.strip())


def _flat(options: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """Nested solver options as dotted ``(key, value)`` pairs, as they were given."""
    out: list[tuple[str, Any]] = []
    for k, v in options.items():
        out += _flat(v, f"{prefix}{k}.") if isinstance(v, Mapping) else [(f"{prefix}{k}", v)]
    return out


def _scoped(pairs: Sequence[str] | None, flag: str, names: Sequence[str]) -> dict[str, list[str]]:
    """``[F:]KEY=VALUE`` (compare): per formulation, the pairs for it. An unscoped key that is an
    option of some of the formulations goes to those (``w_smooth``: the QP); any other unscoped
    key to every formulation's solver (``time_limit=2``). A scoped pair overrides an unscoped
    one of the same key, whatever their order (``-o obstacle_model=paper -o lp:obstacle_model=safe``);
    a key given twice at one level is refused later, by :func:`_options`."""
    from formulations import get_formulation
    from formulations.base import COMMON_DEFAULTS

    unscoped: dict[str, list[str]] = {n: [] for n in names}
    scoped: dict[str, list[str]] = {n: [] for n in names}
    for pair in pairs or ():
        head, sep, rest = pair.partition(":")
        if sep and "=" not in head:
            if head not in scoped:
                raise JerkplanError(f"{flag} {pair!r}: {head!r} is not one of the compared formulations "
                                    f"({', '.join(names)})")
            if not rest.partition("=")[0] or "=" not in rest:
                raise JerkplanError(f"{flag} {pair!r}: expected F:KEY=VALUE after {head}:, e.g. qp:w_smooth=20")
            scoped[head].append(rest)
            continue
        key = pair.partition("=")[0]
        having = [n for n in names if key in {**COMMON_DEFAULTS, **get_formulation(n).defaults}]
        for n in having or names:
            unscoped[n].append(pair)
    key = lambda pair: pair.partition("=")[0]  # noqa: E731
    return {n: [p for p in unscoped[n] if key(p) not in {key(q) for q in scoped[n]}] + scoped[n] for n in names}


def _solver_map(values: Sequence[str] | None, names: Sequence[str]) -> dict[str, str]:
    """``--solver F=S`` (or one ``S`` for every formulation) -> {formulation: solver}; an empty
    name, a formulation not compared, or one given two solvers is a one-line error."""
    out: dict[str, str] = {}
    for value in values or ():
        f, sep, s = value.partition("=")
        if not sep:
            if not value.strip():
                raise JerkplanError(f"--solver {value!r}: empty; give SOLVER or FORMULATION=SOLVER, e.g. lp=highspy")
            pairs = {n: value for n in names}
        elif f not in names or not s.strip():
            raise JerkplanError(f"--solver {value!r}: expected FORMULATION=SOLVER with FORMULATION one of "
                                f"{', '.join(names)}, e.g. lp=highspy")
        else:
            pairs = {f: s}
        for n, s in pairs.items():
            if n in out and out[n] != s:
                raise JerkplanError(f"--solver: formulation {n!r} given two solvers ({out[n]} and {s}); give one")
            out[n] = s
    return out


def _same_file(a: Path, b: Path) -> bool:
    """Whether two paths name one file: the same inode if both exist (links), else the same
    absolute path with every symbolic link resolved."""
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return a.resolve() == b.resolve()


def check_outputs(inputs: Iterable[Path], outputs: Mapping[str, Path]) -> None:
    """Refuse (one line, exit 2) an output path that is an input file or another output.

    ``outputs`` maps the option that names it (``--out``, ``--metrics``, ...) to the path.
    Checked before anything is solved or written, so that a scenario is never overwritten.
    """
    inputs = [Path(p) for p in inputs]
    seen: list[tuple[str, Path]] = []
    for flag, path in outputs.items():
        path = Path(path)
        for src in inputs:
            if _same_file(path, src):
                raise JerkplanError(f"{flag} {path}: is the input scenario file {src}; refusing to overwrite it")
        for other_flag, other in seen:
            if _same_file(path, other):
                raise JerkplanError(f"{flag} {path}: is also the {other_flag} output; give each output its own path")
        if path.is_dir():
            raise JerkplanError(f"{flag} {path}: is a directory; give a file name")
        seen.append((flag, path))


def _scenario_file(name: str) -> list[Path]:
    """The file a scenario argument reads (a built-in's own file too): never an output."""
    from problems.scenario import builtin_scenarios

    builtins = builtin_scenarios()
    return [builtins[name]] if name in builtins else [Path(name)]


def _path(text: str) -> Path:
    """An argparse type: a path, never the empty string (``Path("")`` is the working folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("empty path; give a file or folder name")
    return Path(text)


def _add_limits(p: argparse.ArgumentParser) -> None:
    """``--time-limit`` and ``--max-iter``: jerkplan's limits on each solver call."""
    p.add_argument("--time-limit", type=float, default=None, metavar="SECONDS",
                   help="wall-clock limit of each solver call (failed when exceeded)")
    p.add_argument("--max-iter", type=int, default=None, help="iteration limit of each solver call")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="jerkplan", description="Jerk-constrained velocity planning: exact NLP, pseudo-jerk QP, "
                                              "filtered LP.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND",
                           help="what to do (jerkplan COMMAND --help for its arguments)")

    s = sub.add_parser("solve", help="solve one scenario with one formulation")
    s.add_argument("scenario", help="built-in scenario name (`jerkplan scenarios`) or path to a TOML file")
    s.add_argument("--formulation", "-f", default="lp",
                   help="lp, qp, nlp, lp_soft or any registered name (default: lp; see `jerkplan solvers`)")
    s.add_argument("--solver", "-s", default=None, help="solver name (default: the formulation's)")
    s.add_argument("--option", "-o", action="append", metavar="KEY=VALUE",
                   help="formulation option, e.g. w_smooth=20, objective=normalized, init=paper; any other key goes "
                        "to the solver, e.g. tol=1e-6, ipopt.tol=1e-8 (dotted: nested)")
    _add_limits(s)
    s.add_argument("--out", type=_path, help="write the profile CSV (s,v,a,jerk,t)")
    s.add_argument("--metrics", type=_path, help="write the metrics JSON")
    s.add_argument("--plot", type=_path, help="write a velocity/acceleration/jerk figure (PNG)")

    c = sub.add_parser("compare", help="solve one scenario with nlp, qp and lp; write compare.png and metrics.csv")
    c.add_argument("scenario", help="built-in scenario name (`jerkplan scenarios`) or path to a TOML file")
    c.add_argument("--out", type=_path, required=True, help="output folder")
    c.add_argument("--formulations", default="nlp,qp,lp", help="comma-separated (default: nlp,qp,lp)")
    c.add_argument("--solver", "-s", action="append", metavar="F=SOLVER",
                   help="solver of one formulation, e.g. lp=highspy (repeatable; a bare SOLVER: every formulation)")
    c.add_argument("--option", "-o", action="append", metavar="[F:]KEY=VALUE",
                   help="option of formulation F (or of every one without F:), e.g. qp:w_smooth=20; a key that is not "
                        "a formulation option goes to the solver, e.g. lp:tol=1e-6, time_limit=2")
    _add_limits(c)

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
    m.add_argument("--initial-state", choices=("plan", "measured"), default="plan",
                   help="re-plan from the last plan's state where the vehicle is (default) or from the measured one")
    m.add_argument("--replan-deviation", type=float, default=0.5,
                   help="largest |v measured - v plan|, m/s, at which --initial-state plan starts from the plan (default 0.5)")
    m.add_argument("--on-failure", choices=("last_plan", "lp_soft"), default="last_plan",
                   help="a cycle not solved follows the last plan (default) or lp_soft's closest profile")
    m.add_argument("--preview", type=float, default=None,
                   help="the command takes the plan's acceleration this far ahead, s (default: --lag)")
    m.add_argument("--no-jerk-limit", action="store_true", help="do not limit the command's rate to the jerk limits")
    m.add_argument("--out", type=_path, default=None, help="output folder for trace.csv and summary.json")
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
    w.add_argument("--out", type=_path, required=True, help="output folder (a rerun into it resumes)")
    w.add_argument("--no-progress", action="store_true", help="no progress bar (off anyway when stderr is not a terminal)")

    sc = sub.add_parser("scenarios", help="list the built-in scenarios, or write one as TOML to start from")
    sc.add_argument("--dump", metavar="NAME", default=None,
                    help="write built-in NAME as a scenario file (to stdout, or to --out)")
    sc.add_argument("--out", type=_path, default=None, help="with --dump: the file to write (not an existing one)")
    sub.add_parser("solvers", help="list formulations and the solvers each accepts, with availability")
    from . import bench
    bench.add_parser(sub)
    return p


def _cmd_solve(args) -> int:
    from problems.scenario import load_scenario

    from .report import write_metrics_json, write_profile

    check_outputs(_scenario_file(args.scenario),
                  {k: v for k, v in (("--out", args.out), ("--metrics", args.metrics), ("--plot", args.plot)) if v})
    if args.plot is not None:
        _check_figure_format(args.plot)
    problem = load_scenario(args.scenario)
    result = _solve_cli(problem, args.formulation, args.solver, _options(args.option), time_limit=args.time_limit,
                        max_iter=args.max_iter)
    m = result.metrics
    travel = _travel(result)
    print(f"{problem.name}: {result.formulation} [{result.solver}] {result.status} - {result.message}")
    if result.status in ("solved", "unsafe"):
        print(f"  objective {result.objective:.6g}, {travel}, exact jerk in "
              f"[{m.min_jerk:.4g}, {m.max_jerk:.4g}] m/s^3, violations v {m.max_v_violation:.2g} "
              f"a {m.max_a_violation:.2g} j {m.max_jerk_violation:.2g}")
        print(f"  build {result.build_time * 1e3:.1f} ms, filters {result.extras.get('filter_time_s', 0) * 1e3:.2f} ms, "
              f"pre-check {result.extras.get('precheck_time_s', 0) * 1e3:.2f} ms, solve {result.solve_time * 1e3:.2f} ms")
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


def _check_figure_format(path: Path) -> None:
    """Refuse, before solving, a ``--plot`` suffix matplotlib cannot write (none: PNG)."""
    from matplotlib.backend_bases import FigureCanvasBase

    fmt = path.suffix.lstrip(".").lower()
    formats = FigureCanvasBase.get_supported_filetypes()
    if fmt and fmt not in formats:
        raise JerkplanError(f"--plot {path}: .{fmt} is not a figure format (one of {', '.join(sorted(formats))})")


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


def _travel(result) -> str:
    """The travel time, or where the plan stops for good (never "inf s")."""
    m = result.metrics
    if m.travel_time_s != float("inf"):
        return f"travel time {m.travel_time_s:.3f} s"
    where = m.stalled_at_s
    return "no travel time (the plan stops before the end of the path)" if where is None else \
        f"stops at s = {where:g} m (before the end of the path, {result.problem.s[-1]:g} m)"


def _exit_code(results) -> int:
    """3 if any plan is unsafe, else 1 if any did not solve, else 0."""
    if any(r.status == "unsafe" for r in results):
        return 3
    return 0 if all(r.solved for r in results) else 1


def _cmd_compare(args) -> int:
    from problems.scenario import load_scenario

    from .compare import write_comparison

    names = [f.strip() for f in args.formulations.split(",") if f.strip()]
    if not names:
        raise JerkplanError("--formulations: give at least one, e.g. nlp,qp,lp")
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise JerkplanError(f"--formulations: {', '.join(twice)} given twice (one row each in metrics.csv)")
    from formulations import get_formulation

    for n in names:
        get_formulation(n)  # an unknown name fails here, before anything is solved
    check_outputs(_scenario_file(args.scenario), {"--out (compare.png)": args.out / "compare.png",
                                                  "--out (metrics.csv)": args.out / "metrics.csv"})
    problem = load_scenario(args.scenario)
    solvers = _solver_map(args.solver, names)
    pairs = _scoped(args.option, "--option", names)
    results = [_solve_cli(problem, f, solvers.get(f), _options(pairs[f]), time_limit=args.time_limit,
                          max_iter=args.max_iter) for f in names]
    for path in write_comparison(results, args.out):
        print(f"wrote {path}")
    for r in results:
        m = r.metrics
        print(f"  {r.formulation:4s} [{r.solver}] {r.status}: {_travel(r)}, "
              f"objective {r.objective:.6g}, jerk [{m.min_jerk:.3g}, {m.max_jerk:.3g}]; {_safety_line(r)}")
    return _exit_code(results)


def _cmd_simulate(args) -> int:
    from problems.scenario import load_scenario

    from .simulate import check_out_dir, simulate

    if args.out:
        check_outputs(_scenario_file(args.scenario), {"--out (trace.csv)": args.out / "trace.csv",
                                                      "--out (summary.json)": args.out / "summary.json"})
    problem = load_scenario(args.scenario)
    if args.out:
        check_out_dir(args.out)  # before a long run, not after it
    sim = simulate(problem, args.formulation, solver=args.solver, rate=args.rate, lag=args.lag,
                   speed_gain=args.speed_gain, noise=args.noise, seed=args.seed, horizon=args.horizon,
                   duration=args.duration, options=_options(args.option), initial_state=args.initial_state,
                   replan_deviation=args.replan_deviation, on_failure=args.on_failure, preview=args.preview,
                   jerk_limit=not args.no_jerk_limit, progress=False if args.no_progress else None)
    s = sim.summary
    gap = "no obstacle ahead" if s["min_gap_m"] is None else f"min gap {s['min_gap_m']:.3f} m"
    # where the run ended, in words and metres (never an infinite arrival time)
    end = f"arrived at {s['arrival_time_s']:.2f} s" if s["arrival_time_s"] is not None else (
        f"stops at s = {s['final_s_m']:.3g} m, before the end of the path ({problem.s[-1]:g} m)"
        if s["end"] == "stopped" else
        f"did not arrive within {s['duration_s']:g} s (at s = {s['final_s_m']:.3g} m of {problem.s[-1]:g} m)")
    statuses = ", ".join(f"{n} {k}" for k, n in s["statuses"].items())
    solve_ms = "" if s["median_solve_ms"] is None else \
        f", solve median {s['median_solve_ms']:.2f} ms, max {s['max_solve_ms']:.2f} ms"
    print(f"{problem.name}: {sim.formulation} [{sim.solver}] closed loop, {s['cycles']} cycles at {s['rate_hz']:g} Hz "
          f"({statuses}); {end}")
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
    if args.solvers is not None and not names(args.solvers):
        raise JerkplanError(f"--solvers {args.solvers!r}: give at least one solver, e.g. highs,piqp (or leave it out)")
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
    from problems.files import atomic_write_text
    from problems.scenario import builtin_scenarios, describe_builtins, load_scenario

    if args.dump is None:
        if args.out is not None:
            raise JerkplanError("--out: only with --dump NAME")
        for name, description in describe_builtins():
            print(f"{name:14s} {description}")
        return 0
    builtins = builtin_scenarios()
    if args.dump not in builtins:
        raise JerkplanError(f"--dump {args.dump!r}: not a built-in scenario (one of {', '.join(sorted(builtins))})")
    # the built-in's own file: its zones and comments are the best start (it loads back to the
    # same Problem: tests/test_cli.py); load_scenario first, so a broken built-in is not passed on
    load_scenario(args.dump)
    text = builtins[args.dump].read_text(encoding="utf-8")
    if args.out is None:
        sys.stdout.write(text)
        return 0
    check_outputs([builtins[args.dump]], {"--out": args.out})
    if args.out.exists():
        raise JerkplanError(f"--out {args.out}: exists; refusing to overwrite it (remove it or pick another name)")
    print(f"wrote {atomic_write_text(args.out, text)}")
    return 0


def _extras() -> dict[str, str]:
    """Python package -> the jerkplan extra that installs it (``pyproject.toml``'s optional
    dependencies, read from the installed metadata); empty where it cannot be read."""
    import importlib.metadata

    try:
        requires = importlib.metadata.requires("jerkplan") or []
    except importlib.metadata.PackageNotFoundError:
        return {}
    out: dict[str, str] = {}
    for req in requires:
        m = re.match(r"\s*([A-Za-z0-9_.-]+).*;\s*extra\s*==\s*[\"']([^\"']+)[\"']", req)
        if m and m.group(2) != "test":  # the test extra pulls in everything the tests need; name the real one
            out.setdefault(m.group(1).lower(), m.group(2))
    return out


def _install_hint(package: str, extras: Mapping[str, str], fallback: str) -> str:
    """How to get Python package ``package``: its jerkplan extra where it has one."""
    extra = extras.get(package.lower())
    return f"pip install -e '.[{extra}]' (or pip install {package})" if extra else fallback


def _cmd_solvers(args) -> int:
    import importlib.util

    from formulations import FORMULATIONS, SOLVERS

    from .oracles import ORACLES

    extras = _extras()
    print("formulations (the default solver is the first installed one of its list):")
    for name, f in FORMULATIONS.items():
        marks = [f"{s}{'' if SOLVERS[s].available() else ' (missing)'}" for s in f.solvers]
        print(f"  {name:11s} {f.description}\n              solvers: {', '.join(marks)} (default {f.default_solver})")
    print("solvers:")
    for name, spec in SOLVERS.items():
        how = _install_hint(spec.plugin, extras, spec.install) if spec.interface == "python" else spec.install
        state = "installed" if spec.available() else f"MISSING: {how}"
        print(f"  {name:14s} {'/'.join(sorted(spec.classes)):10s} {state}; {spec.note}")
    print("baselines (jerkplan bench only):")
    for module, what in (("gurobipy", "Gurobi, LP and QP"), ("nlopt", "NLOPT SLSQP, NLP")):  # package = module
        state = "installed" if importlib.util.find_spec(module) else \
            f"MISSING: {_install_hint(module, extras, f'pip install {module}')}"
        print(f"  {module:14s} {what}: {state}")
    print("oracles (jerkplan bench: travel-time bounds and a peer):")
    for name, (package, module, what) in ORACLES.items():
        state = "installed" if importlib.util.find_spec(module) else \
            f"MISSING: {_install_hint(package, extras, f'pip install {package}')}"
        print(f"  {name:14s} {what}: {state}")
    dask = "installed" if importlib.util.find_spec("distributed") else \
        f"MISSING: {_install_hint('dask', extras, 'pip install dask[distributed]')}"
    print(f"sweep on a Dask cluster (jerkplan sweep --scheduler): {dask}")
    return 0


COMMANDS = {"solve": _cmd_solve, "compare": _cmd_compare, "simulate": _cmd_simulate, "sweep": _cmd_sweep,
            "scenarios": _cmd_scenarios, "solvers": _cmd_solvers}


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
        print(f"jerkplan: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except RecursionError:
        print("jerkplan: error: input nested too deeply to read", file=sys.stderr)
        return 2
    except MemoryError:
        print("jerkplan: error: not enough memory for this input (see `Problem size and limits` in the README)",
              file=sys.stderr)
        return 2


def _one_line(exc: BaseException) -> str:
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    return lines[0] if lines else type(exc).__name__


if __name__ == "__main__":
    sys.exit(main())
