"""The benchmark's run: one named task per measured group of rows, in a fixed order.

:func:`plan` lists the tasks of a :class:`Cases` (filters, every formulation x solver, the
Gurobi and NLOPT baselines per scenario, the time breakdown, the oracles, the receding-horizon
re-plans, the scaling families) and :func:`run` executes them under a progress bar, then writes
``results.csv``, the figure and ``report.md``. Each task appends its rows to the shared
:class:`Session`; the scaling tasks read the rows of the N = 300 tasks before them (the fastest
solver per formulation), so the order matters.
"""

from __future__ import annotations

import functools
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from problems.errors import JerkplanError
from problems.families import perturbed, scaling_problem
from problems.files import atomic_write_text

from .breakdown import time_breakdown
from .cases import CASE_BUDGET_S, NATIVE_SOLVERS, NLOPT_LIMIT_S, SOLVE_LIMIT_S, SLOW_IN_QUICK, WARM_SOLVERS, Cases, cases, oracle_problems
from .report import NOT_INSTALLED, scaling_figure, write_report
from .targets import best
from .timing import TIMEOUT, call_limited, error_row, finite, rounds_row, stats, time_fn, time_interleaved, \
    time_rounds, time_solve, timeout_row

COLUMNS = ("scenario", "n", "formulation", "solver", "mode", "median_ms", "min_ms", "max_ms", "runs", "build_ms",
           "objective", "travel_time_s", "max_jerk_violation", "status", "call_ms", "solver_ms", "iterations", "note",
           "max_v_violation", "max_a_violation", "min_gap_m")
#: The exact limits a baseline's plan is held to (the problem's own speed limit, not a filter's
#: ceiling; the pseudo-jerk QP has no jerk row), as jerkplan's verdict holds its own plans.
BASELINE_HARD = {"lp": frozenset({"ceiling", "a", "j"}), "qp": frozenset({"ceiling", "a"}),
                 "nlp": frozenset({"ceiling", "a", "j"})}


@dataclass
class Session:
    """A run in progress: its :class:`Cases`, which baselines are importable, and what it measured."""

    cases: Cases
    has: dict[str, bool]
    rows: list[dict[str, Any]] = field(default_factory=list)
    breakdown: list[dict[str, Any]] = field(default_factory=list)
    oracle_rows: list[dict[str, Any]] = field(default_factory=list)
    excess_rows: list[dict[str, Any]] = field(default_factory=list)
    load: dict[str, Any] = field(default_factory=dict)  # load averages at the start, after each task, at the end
    task_s: list[tuple[str, float]] = field(default_factory=list)  # each task's wall time
    wall_s: float | None = None

    def add(self, scenario: str, n: int, formulation: str, solver: str, mode: str = "cold", **columns) -> None:
        """Append one row (the :data:`COLUMNS`; the missing ones empty)."""
        row = {"scenario": scenario, "n": n, "formulation": formulation, "solver": solver, "mode": mode, **columns}
        self.rows.append({k: row.get(k) for k in COLUMNS})

    def add_fn(self, scenario: str, n: int, formulation: str, solver: str, timed: dict[str, Any],
               out: tuple | None, columns: Callable[[tuple], dict[str, Any]], mode: str = "cold") -> None:
        """Append the row of a :func:`time_fn` measurement: ``columns(out)`` (status, objective,
        ...) beside the timing columns, the notes of both joined; a first call that timed out
        or raised (``out`` is ``None``) keeps its own status and says why."""
        timed = dict(timed)
        cap = timed.pop("note", "")
        if out is None:
            self.add(scenario, n, formulation, solver, mode, **timed, note=cap)
            return
        cols = columns(out)
        note = "; ".join(x for x in (cap, cols.pop("note", "")) if x)
        self.add(scenario, n, formulation, solver, mode, **timed, **cols, note=note)


def importable(module: str) -> bool:
    """Whether ``module`` can be imported here (without importing it)."""
    import importlib.util

    return importlib.util.find_spec(module) is not None


def measure_x(problem, x: np.ndarray | None, measured: tuple | None = None) -> dict[str, Any]:
    """Travel time and exact violations (speed over the problem's limit, acceleration, jerk,
    smallest obstacle gap) of a baseline's solution ``x`` (``b``, or ``b`` then ``a``);
    ``measured``: ``_metrics_x(problem, x)`` where the caller has it already."""
    m = (measured or _metrics_x(problem, x))[1]
    if m is None:
        return {"travel_time_s": None, "max_jerk_violation": None}
    return {"travel_time_s": finite(m.travel_time_s), "max_jerk_violation": finite(m.max_jerk_violation),
            "max_v_violation": finite(m.max_v_violation), "max_a_violation": finite(m.max_a_violation),
            "min_gap_m": finite(m.min_gap_m) if m.min_gap_m is not None else None}


def _metrics_x(problem, x):
    from formulations.lp import accel_of_b
    from problems.metrics import measure

    n = problem.n
    if x is None or not np.all(np.isfinite(x)):
        return None, None
    b = np.maximum(x[:n], 0.0)
    a = accel_of_b(problem, b) if len(x) == n else x[n:2 * n]  # the LP's unknown is b alone
    return measure(problem, b, a)


def baseline_verdict(problem, formulation: str, x: np.ndarray | None, status: str,
                     measured: tuple | None = None) -> tuple[str, str]:
    """A baseline's ``solved`` checked on the exact model as jerkplan's verdict checks its own
    (:func:`formulations.verdict.profile_breaches`: initial state, dynamics, the terminal
    acceleration, :data:`BASELINE_HARD`, each to 1e-6 in its unit times the limit) and against
    the obstacles: ``(status, why)``, ``("failed", ...)`` / ``("unsafe", ...)`` when it breaks one,
    else unchanged with ``""``. Its own word is all a ratio to it would otherwise rest on."""
    from formulations.verdict import profile_breaches

    if status != "solved":
        return status, ""
    p, m = measured or _metrics_x(problem, x)
    if m is None:
        return "failed", "said solved without a finite solution"
    found = profile_breaches(problem, p, problem.v_limit, BASELINE_HARD[formulation], "zero")
    if found:
        more = f" (and {len(found) - 1} more)" if len(found) > 1 else ""
        return "failed", f"not solved on the exact model: the plan {found[0].describe()}{more}"
    if not m.safe:
        return "unsafe", "the plan runs into an obstacle (exact model)"
    return status, ""


# ----------------------------------------------------------------------------- the tasks
@dataclass(frozen=True)
class FilterRun:
    """One call of the filters as :func:`~evaluation.bench.timing.time_rounds` reads a result:
    ``total_time`` obstacle + jerk filter, ``solve_time`` the obstacle filter's part."""

    total_time: float
    solve_time: float
    build_time: float = 0.0


def _filters_call(problem) -> Callable[[], FilterRun]:
    """One timed call of the filters on ``problem``: the obstacle filter's first pass (the default,
    safe model), then the jerk filter under its limit."""
    from formulations.base import obstacle_limit
    from problems.jerk_filter import jerk_filter_problem

    def call():
        t0 = time.perf_counter()
        o = obstacle_limit(problem)
        t1 = time.perf_counter()
        jerk_filter_problem(problem, o.v_hat)
        return FilterRun(time.perf_counter() - t0, t1 - t0)
    return call


def time_filters(s: Session, name: str, problem) -> None:
    """The obstacle filter's first pass (the default, safe model) and the jerk filter."""
    call = _filters_call(problem)

    def fn():  # as time_fn reads it: the whole as the "solve", the obstacle filter's part apart
        run = call()
        return ("solved", float("nan"), None, 0.0, run.total_time, run.solve_time)

    st, out = time_fn(fn, max(s.cases.runs, 100), s.cases.budget_s, s.cases.caps)
    s.add_fn(name, problem.n, "filters", "obstacle+jerk", st, out, lambda o: {"status": "solved", "build_ms": None})


#: The configurations issue 14's targets compare, timed side by side in :func:`time_head_to_head`.
ROUNDS_CONFIGURATIONS = (("filters", "obstacle+jerk"), ("slp", None), ("nlp", "ipopt"))


def time_head_to_head(s: Session) -> None:
    """Issue 14's targets' configurations on every N = 300 built-in (the filters, the SLP with its
    default solver, Ipopt on the exact NLP), timed together in interleaved rounds
    (:func:`~evaluation.bench.timing.time_rounds`): rows of mode ``rounds``, which the targets
    read. The same configurations' ``cold`` rows, each timed on its own, stay in the tables."""
    from formulations import FORMULATIONS, SOLVERS, solve
    from problems.scenario import load_scenario

    calls, n_of = {}, {}
    for name in s.cases.names:
        problem = load_scenario(name)
        for fname, sname in ROUNDS_CONFIGURATIONS:
            if fname == "filters":
                calls[name, fname, sname] = _filters_call(problem)
                continue
            if fname not in FORMULATIONS:
                continue
            sname = sname or FORMULATIONS[fname].default_solver
            if not SOLVERS[sname].available():
                s.add(name, problem.n, fname, sname, "rounds", status=NOT_INSTALLED)
                continue
            calls[name, fname, sname] = functools.partial(solve, problem, fname, solver=sname)
        n_of[name] = problem.n
    # every configuration in every round if the case budget allows (Ipopt: 41 visits of two ~27 ms
    # calls, 2.2 s, past the 2 s of timed runs a configuration timed alone gets)
    budget = max(s.cases.budget_s, s.cases.caps.case_s or 0.0)
    timed = time_rounds(calls, s.cases.rounds, budget, s.cases.caps)
    for (name, fname, sname), t in timed.items():
        if fname == "filters" and "row" not in t:
            s.add(name, n_of[name], fname, sname, "rounds", **stats(t["totals"]), status="solved",
                  solver_ms=float(np.median(t["solver"]) * 1e3), call_ms=float(np.median(t["calls"]) * 1e3),
                  note="solver_ms: the obstacle filter's part")
        else:
            s.add(name, n_of[name], fname, sname, "rounds", **rounds_row(t, s.cases.caps))


def time_configuration(s: Session, name: str, problem, formulation: str, solver: str) -> None:
    """One formulation x solver, cold (or why not: not installed, too slow for ``--quick``)."""
    from formulations import SOLVERS

    if not SOLVERS[solver].available():
        s.add(name, problem.n, formulation, solver, status=NOT_INSTALLED)
    elif s.cases.quick and (formulation, solver) in SLOW_IN_QUICK:
        s.add(name, problem.n, formulation, solver, status="skipped",
              note=f"skipped in --quick: {SLOW_IN_QUICK[formulation, solver]}")
    else:
        s.add(name, problem.n, formulation, solver, **time_solve(problem, formulation, solver, s.cases.runs,
                                                                s.cases.budget_s, s.cases.caps))


def time_gurobi(s: Session, name: str, problem, formulation: str) -> None:
    """The paper's Gurobi baseline on the identical LP or QP (:mod:`evaluation.baselines`)."""
    from .. import baselines

    if not s.has["gurobipy"]:
        s.add(name, problem.n, formulation, "gurobi", status=NOT_INSTALLED)
        return
    data_fn = {"lp": baselines.lp_data, "qp": baselines.qp_data}[formulation]

    def fn():
        d = data_fn(problem)
        t0 = time.perf_counter()
        d = data_fn(problem)  # time the assembly apart from the filters
        assembly = time.perf_counter() - t0 - d.filter_time
        out = baselines.gurobi_solve(d)
        return out.status, out.objective, out.x, d.filter_time, assembly + out.solve_time, out.extras["runtime_s"], \
            out.message

    def columns(o):
        status = o[0] if o[0] in ("solved", "infeasible") else "failed"
        note = (f"median_ms = filters + assembly + gurobipy model build + optimize; optimize() alone "
                f"(Gurobi Runtime, last run) {o[5] * 1e3:.3g} ms") if status == "solved" else f"{o[0]}: {o[6]}"[:120]
        measured = _metrics_x(problem, o[2])  # once, for the verdict and the columns
        status, why = baseline_verdict(problem, formulation, o[2], status, measured)
        return {"objective": finite(o[1]), **measure_x(problem, o[2], measured), "status": status,
                "note": f"{why}; Gurobi said optimal" if why else note}

    st, o = time_fn(fn, s.cases.runs, s.cases.budget_s, s.cases.caps)
    s.add_fn(name, problem.n, formulation, "gurobi", st, o, columns)


def time_nlopt(s: Session, name: str, problem) -> None:
    """The paper's NLOPT SLSQP baseline on the NLP: one run, no warm-up (tens of seconds)."""
    from .. import baselines

    n = problem.n
    if not s.has["nlopt"]:
        s.add(name, n, "nlp", "nlopt_slsqp", status=NOT_INSTALLED)
        return
    if s.cases.quick:
        s.add(name, n, "nlp", "nlopt_slsqp", status="skipped", note="skipped in --quick (tens of seconds per solve)")
        return
    slsqp = baselines.NloptSLSQP(n)
    limit = None if s.cases.caps.limit_s is None else max(s.cases.caps.limit_s, NLOPT_LIMIT_S)
    kind, o, wall = call_limited(lambda: slsqp.solve(problem), limit)  # in a child: bounded, as every first call
    if kind == TIMEOUT:
        s.add(name, n, "nlp", "nlopt_slsqp", **timeout_row(limit, "nlopt_slsqp"))
        return
    if kind != "ok":
        s.add(name, n, "nlp", "nlopt_slsqp", **error_row(o))
        return
    measured = _metrics_x(problem, o.x)  # once, for the verdict and the columns
    status, why = baseline_verdict(problem, "nlp", o.x, o.status, measured)
    s.add(name, n, "nlp", "nlopt_slsqp", **stats([o.extras["filter_time_s"] + o.solve_time]), call_ms=wall * 1e3,
          solver_ms=o.solve_time * 1e3, objective=finite(o.objective), **measure_x(problem, o.x, measured), status=status,
          note="; ".join(x for x in (why, f"one run (no warm-up): nlopt result {o.extras['nlopt_result']}, "
                                          f"{o.extras['evaluations']} evaluations") if x))


def time_parts(s: Session) -> None:
    """:func:`time_breakdown`, measured next to the N = 300 rows it explains (after the big
    scaling runs the same calls are slower, so not at the end)."""
    s.breakdown.extend(time_breakdown(s.cases.runs))


def oracle_table(problems: dict[str, Any]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Every oracle (:mod:`evaluation.oracles`) on each problem, and each formulation's excess.

    Returns ``(oracle_rows, excess_rows)``: one row per problem x oracle (status, travel time,
    solve time, what it relaxed or why it was skipped), and one per problem x formulation (its
    default solver's plan, one untimed solve) with ``(T - T_oracle) / T_oracle`` per oracle
    (none for Ruckig on a plan that is not jerk-limited: the QP's)."""
    from formulations import FORMULATIONS, solve

    from .. import oracles as O

    oracle_rows, excess_rows = [], []
    for name, problem in problems.items():
        ors = O.oracles(problem)
        for oname, o in ors.items():
            oracle_rows.append({"scenario": name, "oracle": oname, "status": o.status,
                                "kind": "bound" if o.lower_bound else "peer", "travel_time_s": finite(o.travel_time_s),
                                "solve_ms": o.solve_time_s * 1e3, "note": o.reason})
        for fname in FORMULATIONS:
            r = solve(problem, fname)
            T = r.metrics.travel_time_s if r.solved else math.nan
            jerk_ok = r.solved and r.metrics.max_jerk_violation <= 1e-6
            row = {"scenario": name, "formulation": fname, "status": r.status, "travel_time_s": finite(T),
                   "max_jerk_violation": finite(r.metrics.max_jerk_violation)}
            for oname, o in ors.items():
                e = O.excess(T, o) if (oname != "ruckig" or jerk_ok) else math.nan
                row[f"vs {oname}"] = finite(e)
            excess_rows.append(row)
    return oracle_rows, excess_rows


def time_oracles(s: Session) -> None:
    """The oracles' travel times on the same problems (each formulation's excess is in the report)."""
    o, e = oracle_table(oracle_problems(s.cases.names, s.cases.quick))
    s.oracle_rows.extend(o)
    s.excess_rows.extend(e)


def time_replans(s: Session, name: str, problem) -> None:
    """Receding horizon: re-solve after :func:`perturbed`, every formulation cold with its default
    solver, and the LP with each warm-starting solver cold and from the previous plan's basis."""
    from formulations import FORMULATIONS, SOLVERS

    nxt, n, c = perturbed(problem), problem.n, s.cases
    for fname, form in FORMULATIONS.items():
        sname = form.default_solver
        timed = time_solve(nxt, fname, sname, c.runs, c.budget_s, c.caps)
        s.add(name, n, fname, sname, "cold",
              **{**timed, "note": "; ".join(x for x in ("re-plan after a small change, cold", timed["note"]) if x)})
    for sname in WARM_SOLVERS:
        if not SOLVERS[sname].available():
            s.add(name, n, "lp", sname, "warm", status=NOT_INSTALLED)
            continue
        for mode in ("cold", "warm"):
            st, o = time_fn(functools.partial(_replan_once, problem, nxt, sname, mode == "warm"), c.runs, c.budget_s,
                            c.caps)
            what = "re-plan after a small change" + (" from the previous basis" if mode == "warm" else "")
            if o is None:  # timed out or raised: still a re-plan row
                st = {**st, "note": f"{what}; {st.get('note', '')}"}
            s.add_fn(name, n, "lp", sname, st, o, lambda o: {"objective": finite(o[1]), **measure_x(nxt, o[2]),
                                                             "status": o[0], "iterations": o[5], "note": what},
                     mode=mode)


def _replan_once(problem, nxt, solver: str, warm: bool) -> tuple:
    """The previous plan, then the re-plan (timed by its own parts), as :func:`time_fn` wants it."""
    from formulations import solve

    opts = {"warm_start": True} if warm else {}
    solve(problem, "lp", solver=solver, **opts)
    r = solve(nxt, "lp", solver=solver, **opts)
    return (r.status, r.objective, np.concatenate([r.b, r.a]), r.extras.get("filter_time_s", 0.0), r.solve_time,
            r.iterations)


def scaling_solvers(s: Session, formulation: str) -> list[str]:
    """The solvers timed on the scaling families: the fastest at N = 300 in this run first, then
    the default, PIQP's interior point and jerkplan's banded solvers where the formulation accepts
    them (a simplex's pivots grow like N on a fixed road, an interior point's iterations barely)."""
    from formulations import FORMULATIONS, SOLVERS

    form = FORMULATIONS[formulation]
    fastest = best(s.rows, s.cases.scaling_reference, formulation)
    first = fastest["solver"] if fastest else form.default_solver
    others = [x for x in dict.fromkeys((form.default_solver, "piqp", *NATIVE_SOLVERS))
              if x in form.solvers and x != first and SOLVERS[x].available()]
    return [first, *others]


def time_scaling(s: Session, family: str, formulation: str) -> None:
    """One formulation on a scaling family, each of its :func:`scaling_solvers` over all sizes, interleaved."""
    problems = {n: scaling_problem(n, family) for n in s.cases.sizes}
    for solver in scaling_solvers(s, formulation):
        timed = time_interleaved(problems, formulation, solver, s.cases.runs, s.cases.budget_s,
                                 caps=s.cases.scaling_caps)
        for n in s.cases.sizes:
            s.add(f"scaling_{family}", n, formulation, solver, **timed[n])


def run_info(s: Session) -> dict[str, Any]:
    """What the report says about the run itself: wall time, machine load, caps, slowest tasks."""
    import os

    during = [x[0] for x in s.load.get("during", []) if x]
    return {"wall_s": s.wall_s, "load_start": s.load.get("start"), "load_end": s.load.get("end"),
            "load_1min_range": [min(during), max(during)] if during else None,
            "case_budget_s": s.cases.caps.case_s, "solve_limit_s": s.cases.caps.limit_s,
            "scaling_limit_s": s.cases.scaling_caps.limit_s,
            "slowest_tasks": sorted(s.task_s, key=lambda t: -t[1])[:5], "cores": os.cpu_count()}


def plan(s: Session) -> list[tuple[str, Callable[[], None]]]:
    """The run's tasks, ``(label, task)``, in the order they run."""
    from formulations import FORMULATIONS
    from problems.scenario import load_scenario

    p = functools.partial
    tasks: list[tuple[str, Callable[[], None]]] = []
    for name in s.cases.names:
        problem = load_scenario(name)
        tasks.append((f"{name}: filters", p(time_filters, s, name, problem)))
        for fname, form in FORMULATIONS.items():
            tasks += [(f"{name}: {fname} {sname}", p(time_configuration, s, name, problem, fname, sname))
                      for sname in form.solvers]
        tasks += [(f"{name}: {fname} gurobi", p(time_gurobi, s, name, problem, fname)) for fname in ("lp", "qp")]
        if name == "normal":
            tasks.append((f"{name}: nlp nlopt_slsqp", p(time_nlopt, s, name, problem)))
    tasks.append(("filters, slp and ipopt in interleaved rounds", p(time_head_to_head, s)))
    tasks.append(("where the time goes", p(time_parts, s)))
    tasks.append(("oracles", p(time_oracles, s)))
    tasks += [(f"{name}: receding horizon", p(time_replans, s, name, load_scenario(name)))
              for name in s.cases.replan_names]
    tasks += [(f"scaling {family} {fname}", p(time_scaling, s, family, fname))
              for family in ("fixed_road", "fixed_ds") for fname in FORMULATIONS]
    return tasks


def loadavg() -> tuple[float, float, float] | None:
    """The 1, 5 and 15 minute load averages (``None`` where the OS has none)."""
    import os

    try:
        return tuple(round(x, 2) for x in os.getloadavg())
    except (AttributeError, OSError):
        return None


def run(quick: bool = False, out: str | Path = "bench", runs: int | None = None, figure: str | Path | None = None,
        progress: bool = True, sizes: Sequence[int] | None = None, case_budget_s: float | None = CASE_BUDGET_S,
        solve_limit_s: float | None = SOLVE_LIMIT_S) -> list[Path]:
    """Run the benchmark; returns the written paths ``[results.csv, report.md, figure]``.

    Parameters
    ----------
    quick : bool
        One scenario, few runs, N <= 1000 (:func:`evaluation.bench.cases.cases`).
    out : path
        Folder of ``results.csv`` and ``report.md``.
    runs : int, optional
        Timed runs per configuration at most (default 30; quick 5).
    figure : path, optional
        The scaling figure (default ``figures/bench_scaling.png``; quick ``<out>/bench_scaling.png``).
    progress : bool
        A progress bar on stderr.
    sizes : sequence of int, optional
        Grid sizes of the scaling families instead of the run's own.
    case_budget_s, solve_limit_s : float or None
        The caps (:class:`~evaluation.bench.timing.Caps`): wall time of one configuration, and
        of one call before it is killed (``timeout``); ``None``: uncapped.
    """
    from tqdm import tqdm

    from ..report import write_csv

    s = Session(cases=cases(quick, runs, sizes, case_budget_s, solve_limit_s),
                has={m: importable(m) for m in ("gurobipy", "nlopt", "highspy")})
    s.load["start"] = loadavg()
    t_start = time.perf_counter()
    bar = tqdm(plan(s), desc="bench", unit="case", disable=not progress)
    for label, task in bar:
        bar.set_postfix_str(label[:40])
        t0 = time.perf_counter()
        task()
        s.task_s.append((label, time.perf_counter() - t0))
        s.load.setdefault("during", []).append(loadavg())
    bar.close()
    s.load["end"] = loadavg()
    s.wall_s = time.perf_counter() - t_start

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = write_csv(s.rows, out / "results.csv", COLUMNS)
    atomic_write_text(out / RUN_FILE, json.dumps(
        {"rows": s.rows, "breakdown": s.breakdown, "oracle_rows": s.oracle_rows, "excess_rows": s.excess_rows,
         "has": s.has, "quick": quick, "runs": s.cases.runs, "run_info": run_info(s)}, default=_json_default))
    return [csv_path, *render(out, figure)]


#: Everything a report is drawn from, beside results.csv: ``render`` re-draws the report from it.
RUN_FILE = "run.json"


def _json_default(x):
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"not JSON: {type(x).__name__}")


def _check_run(d: Any, path: Path) -> None:
    """What :func:`render` reads of a ``run.json``, checked: a one-line
    :class:`~problems.errors.JerkplanError` naming the file and the first field that is missing
    or of the wrong kind (a damaged or hand-edited file is bad input, not a traceback). A row's
    columns other than those that name it may be absent: they are set empty, in place."""
    def bad(field: str, why: str):
        raise JerkplanError(f"--render: {path}: {field} {why}")

    if not isinstance(d, dict):
        bad("the file", f"must hold a JSON object, got {type(d).__name__}")
    kinds = {"rows": list, "breakdown": list, "oracle_rows": list, "excess_rows": list, "has": dict,
             "quick": bool, "runs": int, "run_info": dict}
    for key, kind in kinds.items():
        if key not in d:
            bad(f'"{key}"', "is missing")
        if not isinstance(d[key], kind) or (kind is int and isinstance(d[key], bool)):
            bad(f'"{key}"', f"must be a JSON {kind.__name__}, got {type(d[key]).__name__}")
    numeric = ("n", "median_ms", "min_ms", "max_ms", "runs", "build_ms", "objective", "travel_time_s",
               "max_jerk_violation", "call_ms", "solver_ms", "max_v_violation", "max_a_violation", "min_gap_m")
    for i, r in enumerate(d["rows"]):
        if not isinstance(r, dict):
            bad(f"rows[{i}]", f"must be a JSON object, got {type(r).__name__}")
        for col in ("scenario", "n", "formulation", "solver", "mode", "status"):  # what names a row
            if col not in r:
                bad(f'rows[{i}]["{col}"]', "is missing")
        for col in COLUMNS:  # the others may be left out, as Session.add leaves them empty
            r.setdefault(col, None)
        for col in ("scenario", "formulation", "solver", "mode", "status"):
            if not isinstance(r[col], str):
                bad(f'rows[{i}]["{col}"]', f"must be a string, got {type(r[col]).__name__}")
        for col in numeric:
            x = r[col]
            if x is not None and (isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x)):
                bad(f'rows[{i}]["{col}"]', f"must be a finite number or null, got {x!r}")
        if r["n"] is None or r["n"] < 2:
            bad(f'rows[{i}]["n"]', f"must be a grid size >= 2, got {r['n']!r}")


def render(out: str | Path = "bench", figure: str | Path | None = None) -> list[Path]:
    """Draw ``report.md`` and the scaling figure from a finished run's ``<out>/run.json`` (what
    :func:`run` does last; ``jerkplan bench --render`` re-draws them after a change of the
    targets or the report, without measuring again). Returns ``[report.md, figure]``."""
    out = Path(out)
    try:
        d = json.loads((out / RUN_FILE).read_text())
    except (OSError, ValueError) as e:
        raise JerkplanError(f"--render: no finished run in {out} ({RUN_FILE}: {e})") from None
    _check_run(d, out / RUN_FILE)
    quick = d["quick"]
    fig_path = Path(figure) if figure else (out / "bench_scaling.png" if quick else Path("figures/bench_scaling.png"))
    exponents = scaling_figure(d["rows"], fig_path)
    md_path = write_report(d["rows"], out / "report.md", exponents, d["has"], quick, d["runs"],
                           breakdown=d["breakdown"], oracle_rows=d["oracle_rows"], excess_rows=d["excess_rows"],
                           run_info=d["run_info"])
    return [md_path, fig_path]
