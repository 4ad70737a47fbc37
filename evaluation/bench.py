"""``jerkplan bench``: every formulation x solver, the paper's baselines, scaling, receding horizon.

Writes ``<out>/results.csv`` (one row per scenario x N x formulation x solver x mode),
``<out>/report.md`` (machine, versions, tables, ratios to the baselines, speed targets with
PASS/MISS and the measured figure) and ``figures/bench_scaling.png``.

Timing: each configuration is run once as a warm-up (which also compiles it: ``build_ms``),
then ``runs`` times; ``median_ms``/``min_ms``/``max_ms`` are over those runs of *filters +
solve* (:attr:`formulations.Result.total_time`: the filters, the evaluation of the compiled
problem data and the solver call; not the metric evaluation that ``solve`` also does, which
is reported apart as ``call_ms``, the wall time of the whole ``solve()`` call).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

COLUMNS = ("scenario", "n", "formulation", "solver", "mode", "median_ms", "min_ms", "max_ms", "runs", "build_ms",
           "objective", "travel_time_s", "max_jerk_violation", "status", "call_ms", "solver_ms", "iterations", "note")

NOT_INSTALLED = "not installed"
#: How to get the paper's baselines (Gurobi with its size-limited pip licence, NLOPT); make bench runs it.
BASELINES_HINT = "pip install -e '.[baselines]' (gurobipy, nlopt; make bench installs them)"


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``bench`` sub-command."""
    b = subparsers.add_parser("bench", help="benchmark formulations x solvers against the paper's baselines")
    b.add_argument("--quick", action="store_true", help="one scenario, few runs, small scaling (< 1 min)")
    b.add_argument("--out", type=Path, default=Path("bench"), help="output folder (default: bench/)")
    b.add_argument("--runs", type=int, default=None, help="timed runs per configuration (default 30; quick 5)")
    b.add_argument("--figure", type=Path, default=None,
                   help="scaling figure (default: figures/bench_scaling.png; quick: <out>/bench_scaling.png)")
    b.add_argument("--no-progress", action="store_true", help="no progress bar")
    b.set_defaults(handler=_cmd_bench)
    return b


def _cmd_bench(args) -> int:
    paths = run(quick=args.quick, out=args.out, runs=args.runs, figure=args.figure, progress=not args.no_progress)
    for p in paths:
        print(f"wrote {p}")
    return 0


# ----------------------------------------------------------------------------- timing helpers
def _stats(times: Sequence[float]) -> dict[str, float]:
    t = np.asarray(times) * 1e3
    return {"median_ms": float(np.median(t)), "min_ms": float(t.min()), "max_ms": float(t.max()), "runs": len(t)}


def _adaptive_runs(first_s: float, runs: int, budget_s: float) -> int:
    return int(max(1, min(runs, budget_s / max(first_s, 1e-6))))


def _warm_up(fn: Callable[[], Any], first_s: float) -> None:
    """More untimed calls of a fast configuration: the first timed runs of a sub-millisecond
    call are otherwise ~40 % slower (cold caches and branch predictors, CPU clock ramping up)."""
    if first_s < 0.01:
        t_end = time.perf_counter() + 0.05
        for _ in range(50):
            fn()
            if time.perf_counter() > t_end:
                break


def _time_solve(problem, formulation: str, solver: str | None, runs: int, budget_s: float, **opts) -> dict[str, Any]:
    from formulations import solve

    t0 = time.perf_counter()
    r = solve(problem, formulation, solver=solver, **opts)  # warm-up (compiles)
    first = time.perf_counter() - t0
    build = r.build_time
    t0 = time.perf_counter()
    solve(problem, formulation, solver=solver, **opts)
    _warm_up(lambda: solve(problem, formulation, solver=solver, **opts), time.perf_counter() - t0)
    k = _adaptive_runs(first, runs, budget_s)
    totals, calls, solver_only = [], [], []
    for _ in range(k):
        t0 = time.perf_counter()
        r = solve(problem, formulation, solver=solver, **opts)
        calls.append(time.perf_counter() - t0)
        totals.append(r.total_time)
        solver_only.append(r.solve_time)
    return _timed_row(totals, calls, solver_only, build, r)


def _timed_row(totals, calls, solver_only, build_s: float, r) -> dict[str, Any]:
    """A results row from the timed runs of one configuration and its last result ``r``."""
    m = r.metrics
    return {**_stats(totals), "build_ms": build_s * 1e3, "call_ms": float(np.median(calls) * 1e3),
            "solver_ms": float(np.median(solver_only) * 1e3), "objective": _f(r.objective),
            "travel_time_s": _f(m.travel_time_s), "max_jerk_violation": _f(m.max_jerk_violation),
            "status": r.status, "iterations": r.iterations, "note": "" if r.solved else r.message[:120]}


def _time_interleaved(problems: dict[int, Any], formulation: str, solver: str, runs: int, budget_s: float,
                      rounds: int = 5) -> dict[int, dict[str, Any]]:
    """:func:`_time_solve` for one formulation x solver over several grid sizes, interleaved:
    the timed runs of every size are spread over ``rounds`` rounds that each visit all sizes,
    so that the machine's speed drifting over the minutes of a run (30-50 % on this VM) moves
    every size alike instead of bending the growth exponent fitted across them."""
    from formulations import solve

    plan, last = {}, {}
    for n, problem in problems.items():  # warm-up (compiles), then the runs each size can afford
        r = solve(problem, formulation, solver=solver)
        build = r.build_time
        t0 = time.perf_counter()
        solve(problem, formulation, solver=solver)
        first = time.perf_counter() - t0
        _warm_up(lambda: solve(problem, formulation, solver=solver), first)
        plan[n] = {"k": _adaptive_runs(first, runs, budget_s), "build": build, "totals": [], "calls": [], "solver": []}
    for rnd in range(rounds):
        for n, problem in problems.items():
            p_ = plan[n]
            todo = p_["k"] * (rnd + 1) // rounds - len(p_["totals"])  # this round's share of the runs
            for _ in range(max(todo, 0)):  # k >= 1: the last round brings every size to its k
                t0 = time.perf_counter()
                r = solve(problem, formulation, solver=solver)
                p_["calls"].append(time.perf_counter() - t0)
                p_["totals"].append(r.total_time)
                p_["solver"].append(r.solve_time)
                last[n] = r
    return {n: _timed_row(p_["totals"], p_["calls"], p_["solver"], p_["build"], last[n]) for n, p_ in plan.items()}


def _f(x) -> float | None:
    return float(x) if x is not None and math.isfinite(float(x)) else None


def _measure_x(problem, x: np.ndarray) -> dict[str, Any]:
    from problems.metrics import measure

    from formulations.lp import accel_of_b

    n = problem.n
    if not np.all(np.isfinite(x)):
        return {"travel_time_s": None, "max_jerk_violation": None}
    b = np.maximum(x[:n], 0.0)
    a = accel_of_b(problem, b) if len(x) == n else x[n:2 * n]  # the LP's unknown is b alone
    _, m = measure(problem, b, a)
    return {"travel_time_s": _f(m.travel_time_s), "max_jerk_violation": _f(m.max_jerk_violation)}


def _time_fn(fn: Callable[[], tuple], runs: int, budget_s: float) -> tuple[dict[str, Any], tuple]:
    """``fn() -> (status, objective, x, filter_s, solve_s, ...)``; times filter_s + solve_s."""
    t0 = time.perf_counter()
    out = fn()
    first = time.perf_counter() - t0
    _warm_up(fn, first)
    k = _adaptive_runs(first, runs, budget_s)
    totals, solver_only = [], []
    for _ in range(k):
        out = fn()
        totals.append(out[3] + out[4])
        solver_only.append(out[4])
    return {**_stats(totals), "solver_ms": float(np.median(solver_only) * 1e3)}, out


# ----------------------------------------------------------------------------- problems
def scaling_problem(n: int, family: str):
    """Obstacle-free 3/5/4 m/s speed zones in thirds, v0 = 0.5, stop at the end.

    ``family="fixed_road"``: a 30 m road, ``ds = 30 / (n - 1)``; ``"fixed_ds"``: ``ds = 0.1``
    and the road grows with ``n``.
    """
    from problems.problem import Problem

    length = 30.0 if family == "fixed_road" else 0.1 * (n - 1)
    s = np.linspace(0.0, length, n)
    v_max = np.where(s < length / 3, 3.0, np.where(s < 2 * length / 3, 5.0, 4.0))
    return Problem(s=s, v_max=v_max, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8, v0=0.5, a0=0.0,
                   v_terminal=0.0, name=f"scaling_{family}")


def perturbed(problem):
    """A receding-horizon re-plan: initial state and limits changed a little."""
    lowered = problem.replace(v0=0.0, v_max=problem.v_max * 0.99,
                              v_terminal=None if problem.v_terminal is None else problem.v_terminal * 0.99)
    v0 = min(problem.v0 + 0.05, 0.99 * float(lowered.v_limit[0]))  # below the lowered limit (a0 > 0)
    return lowered.replace(v0=v0, a0=min(problem.a0 + 0.02, float(problem.a_max[0])))


#: LP solvers that keep their basis between solves (``warm_start=True``), timed on re-plans
WARM_SOLVERS = ("banded_simplex", "highspy")
#: jerkplan's own structure-exploiting solvers, timed on the scaling families too
NATIVE_SOLVERS = ("banded_simplex", "banded_ipm")


# ----------------------------------------------------------------------------- the run
#: Configurations the quick run leaves out, with why (measured on ``normal``, N = 300, this machine).
SLOW_IN_QUICK = {("autoware_qp", "qpoases"): "one solve takes ~130 s (4226 working-set changes of the sparse "
                                             "qpOASES on Autoware's QP; it cannot be interrupted)"}


def run(quick: bool = False, out: str | Path = "bench", runs: int | None = None, figure: str | Path | None = None,
        progress: bool = True, sizes: Sequence[int] | None = None) -> list[Path]:
    """Run the benchmark; returns the written paths."""
    from tqdm import tqdm

    from formulations import FORMULATIONS, SOLVERS, solve
    from problems.jerk_filter import jerk_filter_problem
    from formulations.base import obstacle_limit
    from problems.scenario import builtin_scenarios, load_scenario

    from . import baselines
    from .report import write_csv

    out = Path(out)
    runs = runs or (5 if quick else 30)
    budget = 0.4 if quick else 2.0  # seconds of timed runs per configuration, at most
    # the N = 300 built-ins (the on-road scenarios have their own grids: `jerkplan simulate`)
    names = ["normal"] if quick else [n_ for n_ in builtin_scenarios() if not n_.startswith("onroad_")]
    sizes = list(sizes or ([100, 300, 1000] if quick else [100, 300, 1000, 3000, 10000]))
    rows: list[dict[str, Any]] = []
    has = {m: _importable(m) for m in ("gurobipy", "nlopt", "highspy")}

    tasks: list[tuple[str, Callable[[], None]]] = []

    def add(row):
        rows.append({k: row.get(k) for k in COLUMNS})

    def base(scenario, n, formulation, solver, mode="cold"):
        return {"scenario": scenario, "n": n, "formulation": formulation, "solver": solver, "mode": mode}

    for name in names:
        problem = load_scenario(name)
        n = problem.n

        def filters_task(problem=problem, name=name, n=n):
            def fn():
                t0 = time.perf_counter()
                o = obstacle_limit(problem)  # the default (safe) model's first pass
                t1 = time.perf_counter()
                jerk_filter_problem(problem, o.v_limit)
                return ("solved", float("nan"), None, 0.0, time.perf_counter() - t0, t1 - t0)
            st, o = _time_fn(fn, max(runs, 100), budget)
            add({**base(name, n, "filters", "obstacle+jerk"), **st, "status": "solved", "build_ms": None})
        tasks.append((f"{name}: filters", filters_task))

        for fname, form in FORMULATIONS.items():
            for sname in form.solvers:
                def t(problem=problem, name=name, n=n, fname=fname, sname=sname):
                    if not SOLVERS[sname].available():
                        add({**base(name, n, fname, sname), "status": NOT_INSTALLED})
                        return
                    if quick and (fname, sname) in SLOW_IN_QUICK:
                        add({**base(name, n, fname, sname), "status": "skipped",
                             "note": f"skipped in --quick: {SLOW_IN_QUICK[fname, sname]}"})
                        return
                    add({**base(name, n, fname, sname), **_time_solve(problem, fname, sname, runs, budget)})
                tasks.append((f"{name}: {fname} {sname}", t))

        for fname, data_fn in (("lp", baselines.lp_data), ("qp", baselines.qp_data)):
            def g(problem=problem, name=name, n=n, fname=fname, data_fn=data_fn):
                if not has["gurobipy"]:
                    add({**base(name, n, fname, "gurobi"), "status": NOT_INSTALLED})
                    return

                def fn():
                    d = data_fn(problem)
                    t0 = time.perf_counter()
                    d = data_fn(problem)  # time the assembly apart from the filters
                    assembly = time.perf_counter() - t0 - d.filter_time
                    st, obj, x, solver_s, runtime_s = baselines.gurobi_solve(d)
                    return st, obj, x, d.filter_time, assembly + solver_s, runtime_s
                st, o = _time_fn(fn, runs, budget)
                status = o[0] if o[0] in ("solved", "infeasible") else "failed"
                note = (f"median_ms = filters + assembly + gurobipy model build + optimize; optimize() alone "
                        f"(Gurobi Runtime, last run) {o[5] * 1e3:.3g} ms") if status == "solved" else o[0][:120]
                add({**base(name, n, fname, "gurobi"), **st, "objective": _f(o[1]), **_measure_x(problem, o[2]),
                     "status": status, "note": note})
            tasks.append((f"{name}: {fname} gurobi", g))

        if name == "normal":
            def nl(problem=problem, name=name, n=n):
                if not has["nlopt"]:
                    add({**base(name, n, "nlp", "nlopt_slsqp"), "status": NOT_INSTALLED})
                    return
                if quick:
                    add({**base(name, n, "nlp", "nlopt_slsqp"), "status": "skipped",
                         "note": "skipped in --quick (tens of seconds per solve)"})
                    return
                slsqp = baselines.NloptSLSQP(n)
                t0 = time.perf_counter()
                o = slsqp.solve(problem)
                wall = time.perf_counter() - t0
                add({**base(name, n, "nlp", "nlopt_slsqp"), **_stats([o[3] + o[4]]), "call_ms": wall * 1e3,
                     "solver_ms": o[4] * 1e3, "objective": _f(o[1]), **_measure_x(problem, o[2]), "status": o[0],
                     "note": f"one run (no warm-up): nlopt result {o[5]['nlopt_result']}, "
                             f"{o[5]['evaluations']} evaluations"})
            tasks.append((f"{name}: nlp nlopt_slsqp", nl))

    # measured next to the N = 300 rows it explains (after the big scaling runs the same
    # calls are slower, so not at the end)
    breakdown: list[dict[str, Any]] = []
    tasks.append(("where the time goes", lambda: breakdown.extend(time_breakdown(runs))))

    # the oracles' travel times on the same problems (each formulation's excess is in the report)
    oracle_rows: list[dict[str, Any]] = []
    excess_rows: list[dict[str, Any]] = []

    def oracle_task():
        o, e = oracle_table(oracle_problems(names, quick))
        oracle_rows.extend(o)
        excess_rows.extend(e)
    tasks.append(("oracles", oracle_task))

    # receding horizon: re-solve after a small change, cold and warm
    rh_names = ["normal"] if quick else [n_ for n_ in names if n_ != "paper"]
    for name in rh_names:
        problem = load_scenario(name)
        nxt = perturbed(problem)

        def rh(problem=problem, nxt=nxt, name=name):
            n = problem.n
            for fname in FORMULATIONS:
                form = FORMULATIONS[fname]
                sname = form.default_solver
                add({**base(name, n, fname, sname, "cold"), **_time_solve(nxt, fname, sname, runs, budget),
                     "note": "re-plan after a small change, cold"})
            for sname in WARM_SOLVERS:  # the solvers that keep a basis between solves
                if not SOLVERS[sname].available():
                    add({**base(name, n, "lp", sname, "warm"), "status": NOT_INSTALLED})
                    continue
                for mode in ("cold", "warm"):
                    def fn(mode=mode, sname=sname):
                        warm = {"warm_start": True} if mode == "warm" else {}
                        solve(problem, "lp", solver=sname, **warm)  # the previous plan
                        r = solve(nxt, "lp", solver=sname, **warm)  # the re-plan, timed
                        return (r.status, r.objective, np.concatenate([r.b, r.a]),
                                r.extras.get("filter_time_s", 0.0), r.solve_time, r.iterations)
                    st, o = _time_fn(fn, runs, budget)
                    add({**base(name, n, "lp", sname, mode), **st, "objective": _f(o[1]),
                         **_measure_x(nxt, o[2]), "status": o[0], "iterations": o[5],
                         "note": "re-plan after a small change" + (" from the previous basis" if mode == "warm" else "")})
        tasks.append((f"{name}: receding horizon", rh))

    # scaling, each formulation with its best solver: the fastest at N = 300 in this run
    ref_scenario = names[0] if "paper" not in names else "paper"
    for family in ("fixed_road", "fixed_ds"):
        for fname in FORMULATIONS:
            def sc(family=family, fname=fname):
                problems = {n: scaling_problem(n, family) for n in sizes}
                best = _best(rows, ref_scenario, fname)
                sname = best["solver"] if best else FORMULATIONS[fname].default_solver
                # a simplex's pivots grow like N on a fixed road, an interior point's
                # iterations barely: also time the default solver, PIQP's interior point and
                # jerkplan's banded solvers where the formulation accepts them
                default = FORMULATIONS[fname].default_solver
                others = [s for s in dict.fromkeys((default, "piqp", *NATIVE_SOLVERS))
                          if s in FORMULATIONS[fname].solvers and s != sname and SOLVERS[s].available()]
                for s in [sname, *others]:
                    timed = _time_interleaved(problems, fname, s, runs, budget)
                    for n in sizes:
                        add({**base(f"scaling_{family}", n, fname, s), **timed[n]})
            tasks.append((f"scaling {family} {fname}", sc))

    bar = tqdm(tasks, desc="bench", unit="case", disable=not progress)
    for label, task in bar:
        bar.set_postfix_str(label[:40])
        task()
    bar.close()

    out.mkdir(parents=True, exist_ok=True)
    csv_path = write_csv(rows, out / "results.csv", COLUMNS)
    fig_path = Path(figure) if figure else (out / "bench_scaling.png" if quick else Path("figures/bench_scaling.png"))
    exponents = _scaling_figure(rows, fig_path)
    md_path = _write_report(rows, out / "report.md", exponents, has, quick, runs, breakdown, oracle_rows, excess_rows)
    return [csv_path, md_path, fig_path]


def oracle_problems(names: Sequence[str], quick: bool = False) -> dict[str, Any]:
    """The oracles' problems: the benchmark's built-ins (speed zones: TOPP-RA and COPP only), two
    straight 30 m roads with constant limits where Ruckig applies too (free end, stop at the
    end) and, in the full run, the straight on-road scenarios (a static obstacle, a cut-in)."""
    from problems.problem import Problem
    from problems.scenario import load_scenario

    out = {name: load_scenario(name) for name in names}
    for end in (None, 0.0):
        label = "straight_30m_" + ("free" if end is None else "stop")
        out[label] = Problem.uniform(0.1, 301, v_max=3.0, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8, v0=0.5,
                                     v_terminal=end, name=label)
    if not quick:
        out.update({name: load_scenario(name) for name in ("onroad_stop", "onroad_cutin")})
    return out


def oracle_table(problems: dict[str, Any]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Every oracle (:mod:`evaluation.oracles`) on each problem, and each formulation's excess.

    Returns ``(oracle_rows, excess_rows)``: one row per problem x oracle (status, travel time,
    solve time, what it relaxed or why it was skipped), and one per problem x formulation (its
    default solver's plan, one untimed solve) with ``(T - T_oracle) / T_oracle`` per oracle
    (none for Ruckig on a plan that is not jerk-limited: the QP's)."""
    from formulations import FORMULATIONS, solve

    from . import oracles as O

    oracle_rows, excess_rows = [], []
    for name, problem in problems.items():
        ors = O.oracles(problem)
        for oname, o in ors.items():
            oracle_rows.append({"scenario": name, "oracle": oname, "status": o.status,
                                "kind": "bound" if o.lower_bound else "peer", "travel_time_s": _f(o.travel_time_s),
                                "solve_ms": o.solve_time_s * 1e3, "note": o.reason})
        for fname in FORMULATIONS:
            r = solve(problem, fname)
            T = r.metrics.travel_time_s if r.solved else math.nan
            jerk_ok = r.solved and r.metrics.max_jerk_violation <= 1e-6
            row = {"scenario": name, "formulation": fname, "status": r.status, "travel_time_s": _f(T),
                   "max_jerk_violation": _f(r.metrics.max_jerk_violation)}
            for oname, o in ors.items():
                e = O.excess(T, o) if (oname != "ruckig" or jerk_ok) else math.nan
                row[f"vs {oname}"] = _f(e)
            excess_rows.append(row)
    return oracle_rows, excess_rows


#: solvers timed against banded_ipm in the report's "solver peers" section
PEER_SOLVERS = ("hpipm", "fatrop", "proxqp", "piqp", "highs", "osqp")


def _peer_rows(rows) -> list[dict[str, Any]]:
    """banded_ipm against the peers, LP and QP, N = 300, same run: medians, ratio, objective."""
    out = []
    for r in rows:
        if r["n"] != 300 or r["mode"] != "cold" or r["formulation"] not in ("lp", "qp") \
                or r["solver"] not in PEER_SOLVERS or "re-plan" in (r["note"] or "") \
                or r["scenario"].startswith("scaling_"):
            continue
        ref = _find(rows, scenario=r["scenario"], n=300, formulation=r["formulation"], solver="banded_ipm", mode="cold")
        if ref is None or ref["status"] != "solved" or ref["median_ms"] is None:
            continue
        ok = r["status"] == "solved" and r["median_ms"] is not None
        out.append({"scenario": r["scenario"], "formulation": r["formulation"], "peer": r["solver"],
                    "status": r["status"], "peer_ms": r["median_ms"] if ok else None,
                    "banded_ipm_ms": ref["median_ms"],
                    "peer / banded_ipm": r["median_ms"] / ref["median_ms"] if ok else None,
                    "objective rel. diff": _rel(r["objective"], ref["objective"]) if ok else None})
    return out


def time_breakdown(runs: int = 30, scenario: str = "normal") -> list[dict[str, Any]]:
    """The parts of the LP's and the NLP's time on ``scenario``, each timed on its own.

    LP (highspy): the two filters, the assembly of the LP's numbers, the HiGHS call from the
    slack basis (with its simplex iterations) and the same call re-solved from its own optimal
    basis (0 iterations: what any HiGHS call costs); their difference over the iterations is
    the cost of one iteration; the same three for ``banded_simplex``. NLP (Ipopt): the LP start,
    the Ipopt call, its iterations and the share of CasADi's function evaluations in it (Ipopt's
    own linear algebra is the rest).
    """
    from formulations import FORMULATIONS, SOLVERS, solve
    from formulations.lp import lp_numbers, prefilter
    from problems.scenario import load_scenario

    problem = load_scenario(scenario)
    med = lambda xs: float(np.median(xs) * 1e3)  # noqa: E731
    out: list[dict[str, Any]] = []

    def part(formulation, name, ms, note=""):
        out.append({"formulation": formulation, "part": name, "median_ms": ms, "note": note})

    def simplex(sname, label, start, floor_note):
        """A simplex from its cold basis, the same call from its own optimal basis (0 iterations:
        its fixed cost) and their difference per iteration."""
        lp = FORMULATIONS["lp"]
        program, _ = lp.compiled(problem.n, lp.spec(sname), None)
        _, jf, _ = prefilter(problem)
        pval, lbx, ubx, lbg, ubg = lp_numbers(problem, np.asarray(jf.v))
        cold, floor, iters = [], [], []
        for _ in range(runs + 1):
            o = program.solve(pval, lbg, ubg, lbx, ubx)
            cold.append(o.solve_time)
            iters.append(o.iterations)
            floor.append(program.solve(pval, lbg, ubg, lbx, ubx, warm=True).solve_time)
        k = int(np.median(iters))
        part("lp", f"{label}, from {start}", med(cold), f"{k} dual simplex iterations")
        part("lp", f"{label}, from its optimal basis", med(floor), floor_note)
        return k, med(cold), med(floor)

    if SOLVERS["highspy"].available():
        obst, jerk, asm = [], [], []
        for _ in range(runs + 1):
            _, jf, ex = prefilter(problem)
            obst.append(ex["obstacle_filter_time_s"])
            jerk.append(ex["jerk_filter_time_s"])
            t0 = time.perf_counter()
            lp_numbers(problem, np.asarray(jf.v))
            asm.append(time.perf_counter() - t0)
        part("lp", "obstacle filter", med(obst))
        part("lp", "jerk filter", med(jerk))
        part("lp", "assembly (lp_numbers)", med(asm), "bounds and parameters of the LP")
        k, cold, floor = simplex("highspy", "HiGHS", "the slack basis",
                                 "0 iterations: the fixed cost of a HiGHS call (bounds in, factorisation, solution out)")
        if k:
            part("lp", "one simplex iteration", (cold - floor) / k, "(slack basis - optimal basis) / iterations")
    if SOLVERS["banded_simplex"].available():  # the same parts for jerkplan's dual simplex
        k, cold, floor = simplex("banded_simplex", "banded_simplex", "the bounds' basis",
                                 "0 iterations: the fixed cost of a call (bounds in, one factorisation, certificate, "
                                 "solution out)")
        if k:
            part("lp", "one banded_simplex iteration", (cold - floor) / k, "(bounds' basis - optimal basis) / iterations")
    if SOLVERS["ipopt"].available():
        nlp = FORMULATIONS["nlp"]
        program, _ = nlp.compiled(problem.n, nlp.spec("ipopt"), None)
        init, call, iters, evals = [], [], [], []
        for _ in range(max(3, runs // 3)):
            r = solve(problem, "nlp")
            st = program.solver.stats()
            init.append(r.extras.get("init_time_s", 0.0))
            call.append(r.solve_time)
            iters.append(r.iterations or 0)
            evals.append(sum(v for k_, v in st.items() if k_.startswith("t_wall_nlp_")))
        k = int(np.median(iters))
        part("nlp", "LP start (filters + LP)", med(init))
        part("nlp", "Ipopt call", med(call), f"{k} iterations, {med(call) / max(k, 1):.3g} ms each")
        part("nlp", "of which CasADi function evaluations", med(evals),
             "objective, constraints, their derivatives and the Hessian; the rest is Ipopt (MUMPS)")
    return out


def _importable(module: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(module) is not None


# ----------------------------------------------------------------------------- scaling
def _fit(ns, ts) -> float:
    ns, ts = np.asarray(ns, float), np.asarray(ts, float)
    ok = np.isfinite(ts) & (ts > 0)
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(ns[ok]), np.log(ts[ok]), 1)[0])


def _scaling_figure(rows, path: Path) -> dict[tuple[str, str], float]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from problems.files import atomic_write

    exps: dict[tuple[str, str, str], float] = {}
    fig, axes = plt.subplots(1, 2, figsize=(11, 5.6), sharey=True)
    # one colour per formulation x solver in both panels
    pairs = list(dict.fromkeys((r["formulation"], r["solver"]) for r in rows if r["scenario"].startswith("scaling_")))
    colour = {pair: plt.cm.tab10(i % 10) for i, pair in enumerate(pairs)}
    for ax, family in zip(axes, ("fixed_road", "fixed_ds")):
        sc = [r for r in rows if r["scenario"] == f"scaling_{family}"]
        for fname, sname in dict.fromkeys((r["formulation"], r["solver"]) for r in sc):
            series = [r for r in sc if r["formulation"] == fname and r["solver"] == sname]
            rs = sorted((r for r in series if r["status"] == "solved"), key=lambda r: r["n"])
            if not rs:
                continue
            ns, ts = [r["n"] for r in rs], [r["median_ms"] for r in rs]
            k = _fit(ns, ts)
            failed = sorted(r["n"] for r in series if r["status"] != "solved")
            if failed:  # an exponent over the sizes it solved only would flatter it: not a result
                ax.loglog(ns, ts, "o--", alpha=0.6, color=colour[(fname, sname)],
                          label=f"{fname} [{sname}]: failed at N = {', '.join(map(str, failed))}")
                continue
            exps[(family, fname, sname)] = k
            ax.loglog(ns, ts, "o-", color=colour[(fname, sname)], label=f"{fname} [{sname}]: N^{k:.2f}")
        ax.set_title("fixed 30 m road, ds shrinking" if family == "fixed_road" else "fixed ds = 0.1 m, road growing")
        ax.set_xlabel("grid points N")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2, fontsize=8, frameon=False)
    axes[0].set_ylabel("filters + solve, median ms")
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=120, format="png"))
    plt.close(fig)
    return exps


# ----------------------------------------------------------------------------- report
def _versions(has) -> dict[str, str]:
    import casadi
    import numpy
    import scipy

    v = {"python": platform.python_version(), "casadi": casadi.__version__, "numpy": numpy.__version__,
         "scipy": scipy.__version__}
    if has.get("highspy"):
        import highspy

        h = highspy.Highs
        try:
            v["highspy (HiGHS)"] = f"{h().version()}" if hasattr(h, "version") else "installed"
        except Exception:
            v["highspy (HiGHS)"] = "installed"
    try:
        from importlib.metadata import version

        for pkg in ("highspy", "gurobipy", "nlopt", "jerkplan"):
            try:
                v[pkg] = version(pkg)
            except Exception:
                v[pkg] = NOT_INSTALLED
    except ImportError:
        pass
    v.pop("highspy (HiGHS)", None)
    return v


def _machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} logical cores, {platform.system()} {platform.release()}"


def _find(rows, **kw):
    for r in rows:
        if all(r.get(k) == v for k, v in kw.items()):
            return r
    return None


def _best(rows, scenario, formulation, mode="cold", exclude=("gurobi", "nlopt_slsqp")):
    cands = [r for r in rows if r["scenario"] == scenario and r["formulation"] == formulation and r["mode"] == mode
             and r["status"] == "solved" and "re-plan" not in (r["note"] or "") and r["solver"] not in exclude and r["median_ms"] is not None
             and r["n"] == 300]
    return min(cands, key=lambda r: r["median_ms"]) if cands else None


def slp_vs_ipopt(rows) -> list[dict[str, Any]]:
    """Per N = 300 built-in scenario where both solved: the SLP (its default solver) beside Ipopt,
    from the same run: medians, speed-up, relative objective gap ``(slp - ipopt) / |ipopt|``
    (negative: the SLP is better), iterations and the SLP's exact jerk violation."""
    from formulations import FORMULATIONS

    if "slp" not in FORMULATIONS:
        return []
    sname = FORMULATIONS["slp"].default_solver
    out = []
    for r in rows:
        if r["formulation"] != "slp" or r["solver"] != sname or r["n"] != 300 or r["mode"] != "cold" \
                or r["status"] != "solved" or "re-plan" in (r["note"] or "") or r["scenario"].startswith("scaling"):
            continue
        ip = next((q for q in rows if q["scenario"] == r["scenario"] and q["formulation"] == "nlp"
                   and q["solver"] == "ipopt" and q["n"] == 300 and q["mode"] == "cold"
                   and "re-plan" not in (q["note"] or "")), None)
        if not ip or ip["status"] != "solved" or not ip["median_ms"] or r["objective"] is None:
            continue
        out.append({"scenario": r["scenario"], "slp_ms": r["median_ms"], "ipopt_ms": ip["median_ms"],
                    "speed-up": ip["median_ms"] / r["median_ms"], "iterations": r["iterations"],
                    "gap": (r["objective"] - ip["objective"]) / max(abs(ip["objective"]), 1e-12),
                    "max_jerk_violation": r["max_jerk_violation"] or 0.0})
    return out


def _targets(rows, exponents) -> list[dict[str, Any]]:
    sc = "normal"
    out = []

    def target(name, value, limit, unit="ms", cmp="<=", detail=""):
        if value is None or not math.isfinite(value):
            out.append({"target": name, "measured": "not measured", "limit": f"{cmp} {limit:g} {unit}",
                        "result": "MISS", "detail": detail or "no measurement"})
            return
        ok = value <= limit if cmp == "<=" else (value < limit if cmp == "<" else value >= limit)
        out.append({"target": name, "measured": f"{value:.4g} {unit}", "limit": f"{cmp} {limit:g} {unit}",
                    "result": "PASS" if ok else "MISS", "detail": detail})

    lp = _best(rows, sc, "lp")
    target("LP filters + solve (best solver)", lp and lp["median_ms"], 1.0,
           detail=lp and f"{lp['solver']}" or "")
    g = _find(rows, scenario=sc, formulation="lp", solver="gurobi", mode="cold")
    if lp and g and g["status"] == "solved":
        target("LP / Gurobi on the identical LP", lp["median_ms"] / g["median_ms"], 1 / 3, unit="x",
               detail=f"{lp['median_ms']:.3g} ms vs Gurobi {g['median_ms']:.3g} ms")
    else:
        target("LP / Gurobi on the identical LP", None, 1 / 3, unit="x",
               detail=f"Gurobi: {g['status'] if g else 'no row'} {g and g.get('note') or ''}")
    qp = _best(rows, sc, "qp")
    target("QP filters + solve (best solver)", qp and qp["median_ms"], 1.5, detail=qp and qp["solver"] or "")
    ip = _find(rows, scenario=sc, formulation="nlp", solver="ipopt", mode="cold")
    ok_ip = ip and ip["status"] == "solved"
    target("NLP Ipopt", ok_ip and ip["median_ms"], 30.0)
    sl = _find(rows, scenario=sc, formulation="nlp", solver="nlopt_slsqp")
    if ok_ip and sl and sl["median_ms"] is not None:
        target("NLOPT SLSQP / Ipopt", sl["median_ms"] / ip["median_ms"], 100, unit="x", cmp=">=",
               detail=f"SLSQP {sl['median_ms']:.4g} ms ({sl['status']}) vs Ipopt {ip['median_ms']:.3g} ms")
    else:
        target("NLOPT SLSQP / Ipopt", None, 100, unit="x", cmp=">=",
               detail=f"SLSQP: {sl['status'] if sl else 'no row'}")
    cmp = slp_vs_ipopt(rows)
    if cmp:  # issue 14: the exact problem at LP speed, measured beside Ipopt in this run
        med = float(np.median([c["slp_ms"] for c in cmp]))
        target("SLP filters + solve, median over the N = 300 built-ins", med, 2.0,
               detail=", ".join(f"{c['scenario']} {c['slp_ms']:.3g}" for c in cmp))
        slow = min(cmp, key=lambda c: c["speed-up"])
        target("Ipopt / SLP on the same problem (smallest)", slow["speed-up"], 10.0, unit="x", cmp=">=",
               detail=f"{slow['scenario']}: Ipopt {slow['ipopt_ms']:.3g} ms vs SLP {slow['slp_ms']:.3g} ms; median "
                      f"{float(np.median([c['speed-up'] for c in cmp])):.3g}x")
        far = max(cmp, key=lambda c: c["gap"])
        target("SLP objective above Ipopt's (largest)", 100 * far["gap"], 0.1, unit="%",
               detail=f"on {far['scenario']} (negative: SLP better)")
        bad = max(cmp, key=lambda c: c["max_jerk_violation"])
        target("SLP exact jerk violation (largest)", bad["max_jerk_violation"], 1e-9, unit="m/s^3",
               detail=f"on {bad['scenario']}")
    else:
        target("SLP filters + solve, median over the N = 300 built-ins", None, 2.0, detail="slp or ipopt not solved")
    fl = [r for r in rows if r["formulation"] == "filters" and r["n"] == 300]
    worst = max(fl, key=lambda r: r["median_ms"]) if fl else None
    target("filters (obstacle + jerk), worst scenario", worst and worst["median_ms"], 0.1,
           detail=worst and f"on {worst['scenario']}" or "")
    for family, fname in dict.fromkeys((f, n) for f, n, _ in sorted(exponents)):
        # a formulation meets the target with the solver that grows slowest; all are listed
        per_solver = {s: k for (f, n, s), k in exponents.items() if (f, n) == (family, fname)}
        best_s = min(per_solver, key=per_solver.get)
        detail = ", ".join(f"{s} {k:.2f}" for s, k in sorted(per_solver.items()))
        target(f"growth exponent {fname}, {family}", per_solver[best_s], 1.2, unit="", detail=detail)
    # per warm-starting solver its worst scenario; the target is met with the best solver
    worst_warm: dict[str, dict] = {}
    for r in rows:
        if r["mode"] == "warm" and r["formulation"] == "lp" and r["status"] == "solved":
            if r["solver"] not in worst_warm or r["median_ms"] > worst_warm[r["solver"]]["median_ms"]:
                worst_warm[r["solver"]] = r
    wr = min(worst_warm.values(), key=lambda r: r["median_ms"]) if worst_warm else None
    others = ", ".join(f"{s} {r['median_ms']:.3g} ms on {r['scenario']}" for s, r in sorted(worst_warm.items()))
    target("warm LP re-solve (worst scenario)", wr and wr["median_ms"], 0.3,
           detail=wr and f"{wr['solver']} on {wr['scenario']} (worst per solver: {others})" or "")
    builds = [r for r in rows if r["n"] == 300 and r["build_ms"] is not None and r["status"] == "solved"
              and not r["scenario"].startswith("scaling")]  # compiled once: the first scenario pays
    wb = max(builds, key=lambda r: r["build_ms"]) if builds else None
    target("first build at N = 300 (worst formulation x solver)", wb and wb["build_ms"] / 1e3, 0.5, unit="s",
           cmp="<", detail=wb and f"{wb['formulation']} [{wb['solver']}]" or "")
    return out


def _write_report(rows, path: Path, exponents, has, quick: bool, runs: int,
                  breakdown: Sequence[dict[str, Any]] = (), oracle_rows: Sequence[dict[str, Any]] = (),
                  excess_rows: Sequence[dict[str, Any]] = ()) -> Path:
    from problems.files import atomic_write_text

    from .report import markdown_table

    lines = ["# jerkplan benchmark", ""]
    if quick:
        lines += ["**Quick run** (`--quick`): one scenario, few runs, N <= 1000; not the full benchmark.", ""]
    lines += [f"- Machine: {_machine()}", f"- Timed runs per configuration: up to {runs} after one warm-up "
              "(fewer for slow configurations, within a time budget); medians in ms of filters + solve.", ""]
    lines += ["## Versions", "", markdown_table([{"package": k, "version": v} for k, v in _versions(has).items()],
                                                 ["package", "version"]), ""]
    tg = _targets(rows, exponents)
    lines += ["## Targets (medians, N = 300, scenario `normal` unless noted)", "",
              markdown_table(tg, ["target", "measured", "limit", "result", "detail"]), ""]
    if breakdown:
        lines += ["## Where the time goes (scenario `normal`, N = 300, medians of this run)", "",
                  markdown_table(list(breakdown), ["formulation", "part", "median_ms", "note"]), ""]
    cmp = slp_vs_ipopt(rows)
    if cmp:
        lines += ["## SLP beside Ipopt (issue 14: the exact problem by sequential conservative LPs; same run)", "",
                  markdown_table(cmp, ["scenario", "slp_ms", "ipopt_ms", "speed-up", "iterations", "gap",
                                       "max_jerk_violation"]), "",
                  "`gap`: (SLP - Ipopt) / |Ipopt| of the objective; `iterations`: LPs after the filtered LP.", ""]
    # ratios to the baselines
    ratio_rows = []
    for r in rows:
        if r["n"] != 300 or r["mode"] != "cold" or r["status"] != "solved" or r["median_ms"] is None \
                or "re-plan" in (r["note"] or ""):
            continue
        ref = "gurobi" if r["formulation"] in ("lp", "qp") else ("nlopt_slsqp" if r["formulation"] == "nlp" else None)
        if not ref or r["solver"] == ref:
            continue
        b = _find(rows, scenario=r["scenario"], n=300, formulation=r["formulation"], solver=ref, mode="cold")
        if b and b["status"] == "solved" and b["median_ms"]:
            ratio_rows.append({"scenario": r["scenario"], "formulation": r["formulation"], "solver": r["solver"],
                               "median_ms": r["median_ms"], "baseline": ref, "baseline_ms": b["median_ms"],
                               "speed-up": b["median_ms"] / r["median_ms"],
                               "objective rel. diff": _rel(r["objective"], b["objective"])})
    lines += ["## Ratios to the paper's baselines (same run)", "",
              markdown_table(ratio_rows, ["scenario", "formulation", "solver", "median_ms", "baseline", "baseline_ms",
                                          "speed-up", "objective rel. diff"]) if ratio_rows
              else f"No baseline measured (not installed, or failed): {BASELINES_HINT}.\n", ""]
    peers = _peer_rows(rows)
    lines += ["## Solver peers: banded_ipm against HPIPM, FATROP, ProxQP, PIQP, HiGHS, OSQP (N = 300, same run)", "",
              "Medians of filters + solve; `peer / banded_ipm` > 1 means banded_ipm is faster. HPIPM and FATROP "
              "solve the stage-wise form (`formulations/stagewise.py`), ProxQP and the rest the formulation's own.", "",
              markdown_table(peers, ["scenario", "formulation", "peer", "status", "peer_ms", "banded_ipm_ms",
                                     "peer / banded_ipm", "objective rel. diff"]) if peers
              else "No peer measured (banded_ipm or the peers unavailable).\n", ""]
    if oracle_rows:
        lines += ["## Oracles (`evaluation/oracles.py`): time-optimal references, obstacles ignored", "",
                  "Ruckig (jerk-limited, constant limits) and TOPP-RA (no jerk limits) are lower bounds on every "
                  "plan's travel time (Ruckig on the jerk-limited ones); COPP's TOPP3-LP is a peer.", "",
                  markdown_table(list(oracle_rows), ["scenario", "oracle", "kind", "status", "travel_time_s",
                                                     "solve_ms", "note"]), "",
                  "Each formulation's travel time (default solver, one untimed solve) over each oracle's, "
                  "relative (empty: the plan rests for good, was not solved, or, for Ruckig, leaves the exact "
                  "jerk limit: the QPs have no jerk row):", ""]
        onames = list(dict.fromkeys(o["oracle"] for o in oracle_rows))
        lines += [markdown_table(list(excess_rows), ["scenario", "formulation", "status", "travel_time_s",
                                                     "max_jerk_violation", *[f"vs {o}" for o in onames]]), ""]
    cols = ["scenario", "formulation", "solver", "status", "median_ms", "min_ms", "max_ms", "runs", "build_ms",
            "call_ms", "objective", "travel_time_s", "max_jerk_violation", "note"]
    main = [r for r in rows if r["n"] == 300 and r["mode"] == "cold" and not r["scenario"].startswith("scaling")
            and "re-plan" not in (r["note"] or "")]
    lines += ["## All formulations x solvers at N = 300", "", markdown_table(main, cols), ""]
    rh = [r for r in rows if "re-plan" in (r["note"] or "") or r["mode"] == "warm"]
    lines += ["## Receding horizon: re-solve after a small change of v0, a0 and the limits", "",
              markdown_table(rh, ["scenario", "formulation", "solver", "mode", "status", "median_ms", "min_ms",
                                  "iterations", "objective", "note"]), ""]
    sc = [r for r in rows if r["scenario"].startswith("scaling")]
    lines += ["## Scaling (figure: `bench_scaling.png`)", "",
              markdown_table(sc, ["scenario", "n", "formulation", "solver", "status", "median_ms", "runs",
                                  "iterations", "build_ms", "max_jerk_violation"]), "",
              markdown_table([{"family": f, "formulation": k, "solver": s, "exponent": e}
                              for (f, k, s), e in sorted(exponents.items())],
                             ["family", "formulation", "solver", "exponent"]), ""]
    return atomic_write_text(path, "\n".join(lines) + "\n")


def _rel(a, b) -> float | None:
    if a is None or b is None:
        return None
    return abs(a - b) / max(abs(b), 1e-12)
