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
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from problems.families import perturbed, scaling_problem

from .breakdown import time_breakdown
from .cases import NATIVE_SOLVERS, SLOW_IN_QUICK, WARM_SOLVERS, Cases, cases, oracle_problems
from .report import NOT_INSTALLED, scaling_figure, write_report
from .targets import best
from .timing import finite, stats, time_fn, time_interleaved, time_solve

COLUMNS = ("scenario", "n", "formulation", "solver", "mode", "median_ms", "min_ms", "max_ms", "runs", "build_ms",
           "objective", "travel_time_s", "max_jerk_violation", "status", "call_ms", "solver_ms", "iterations", "note")


@dataclass
class Session:
    """A run in progress: its :class:`Cases`, which baselines are importable, and what it measured."""

    cases: Cases
    has: dict[str, bool]
    rows: list[dict[str, Any]] = field(default_factory=list)
    breakdown: list[dict[str, Any]] = field(default_factory=list)
    oracle_rows: list[dict[str, Any]] = field(default_factory=list)
    excess_rows: list[dict[str, Any]] = field(default_factory=list)

    def add(self, scenario: str, n: int, formulation: str, solver: str, mode: str = "cold", **columns) -> None:
        """Append one row (the :data:`COLUMNS`; the missing ones empty)."""
        row = {"scenario": scenario, "n": n, "formulation": formulation, "solver": solver, "mode": mode, **columns}
        self.rows.append({k: row.get(k) for k in COLUMNS})


def importable(module: str) -> bool:
    """Whether ``module`` can be imported here (without importing it)."""
    import importlib.util

    return importlib.util.find_spec(module) is not None


def measure_x(problem, x: np.ndarray) -> dict[str, Any]:
    """Travel time and exact jerk violation of a baseline's solution ``x`` (``b``, or ``b`` then ``a``)."""
    from formulations.lp import accel_of_b
    from problems.metrics import measure

    n = problem.n
    if not np.all(np.isfinite(x)):
        return {"travel_time_s": None, "max_jerk_violation": None}
    b = np.maximum(x[:n], 0.0)
    a = accel_of_b(problem, b) if len(x) == n else x[n:2 * n]  # the LP's unknown is b alone
    _, m = measure(problem, b, a)
    return {"travel_time_s": finite(m.travel_time_s), "max_jerk_violation": finite(m.max_jerk_violation)}


# ----------------------------------------------------------------------------- the tasks
def time_filters(s: Session, name: str, problem) -> None:
    """The obstacle filter's first pass (the default, safe model) and the jerk filter."""
    from formulations.base import obstacle_limit
    from problems.jerk_filter import jerk_filter_problem

    def fn():
        t0 = time.perf_counter()
        o = obstacle_limit(problem)
        t1 = time.perf_counter()
        jerk_filter_problem(problem, o.v_limit)
        return ("solved", float("nan"), None, 0.0, time.perf_counter() - t0, t1 - t0)

    st, _ = time_fn(fn, max(s.cases.runs, 100), s.cases.budget_s)
    s.add(name, problem.n, "filters", "obstacle+jerk", **st, status="solved", build_ms=None)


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
                                                                s.cases.budget_s))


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

    st, o = time_fn(fn, s.cases.runs, s.cases.budget_s)
    status = o[0]
    note = (f"median_ms = filters + assembly + gurobipy model build + optimize; optimize() alone "
            f"(Gurobi Runtime, last run) {o[5] * 1e3:.3g} ms") if status == "solved" else f"{o[0]}: {o[6]}"[:120]
    s.add(name, problem.n, formulation, "gurobi", **st, objective=finite(o[1]), **measure_x(problem, o[2]),
          status=status, note=note)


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
    t0 = time.perf_counter()
    o = slsqp.solve(problem)
    wall = time.perf_counter() - t0
    s.add(name, n, "nlp", "nlopt_slsqp", **stats([o.extras["filter_time_s"] + o.solve_time]), call_ms=wall * 1e3,
          solver_ms=o.solve_time * 1e3, objective=finite(o.objective), **measure_x(problem, o.x), status=o.status,
          note=f"one run (no warm-up): nlopt result {o.extras['nlopt_result']}, {o.extras['evaluations']} evaluations")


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
        timed = time_solve(nxt, fname, sname, c.runs, c.budget_s)
        s.add(name, n, fname, sname, "cold", **{**timed, "note": "re-plan after a small change, cold"})
    for sname in WARM_SOLVERS:
        if not SOLVERS[sname].available():
            s.add(name, n, "lp", sname, "warm", status=NOT_INSTALLED)
            continue
        for mode in ("cold", "warm"):
            st, o = time_fn(functools.partial(_replan_once, problem, nxt, sname, mode == "warm"), c.runs, c.budget_s)
            s.add(name, n, "lp", sname, mode, **st, objective=finite(o[1]), **measure_x(nxt, o[2]), status=o[0],
                  iterations=o[5],
                  note="re-plan after a small change" + (" from the previous basis" if mode == "warm" else ""))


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
        timed = time_interleaved(problems, formulation, solver, s.cases.runs, s.cases.budget_s)
        for n in s.cases.sizes:
            s.add(f"scaling_{family}", n, formulation, solver, **timed[n])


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
    tasks.append(("where the time goes", p(time_parts, s)))
    tasks.append(("oracles", p(time_oracles, s)))
    tasks += [(f"{name}: receding horizon", p(time_replans, s, name, load_scenario(name)))
              for name in s.cases.replan_names]
    tasks += [(f"scaling {family} {fname}", p(time_scaling, s, family, fname))
              for family in ("fixed_road", "fixed_ds") for fname in FORMULATIONS]
    return tasks


def run(quick: bool = False, out: str | Path = "bench", runs: int | None = None, figure: str | Path | None = None,
        progress: bool = True, sizes: Sequence[int] | None = None) -> list[Path]:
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
    """
    from tqdm import tqdm

    from ..report import write_csv

    s = Session(cases=cases(quick, runs, sizes), has={m: importable(m) for m in ("gurobipy", "nlopt", "highspy")})
    bar = tqdm(plan(s), desc="bench", unit="case", disable=not progress)
    for label, task in bar:
        bar.set_postfix_str(label[:40])
        task()
    bar.close()

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = write_csv(s.rows, out / "results.csv", COLUMNS)
    fig_path = Path(figure) if figure else (out / "bench_scaling.png" if quick else Path("figures/bench_scaling.png"))
    exponents = scaling_figure(s.rows, fig_path)
    md_path = write_report(s.rows, out / "report.md", exponents, s.has, quick, s.cases.runs, breakdown=s.breakdown,
                           oracle_rows=s.oracle_rows, excess_rows=s.excess_rows)
    return [csv_path, md_path, fig_path]
