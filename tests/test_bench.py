"""The benchmark (evaluation/bench/): its quick run end to end, and each concern on its own --
which problems (cases), how a configuration is timed (timing), the targets and comparisons
drawn from the rows (targets), the exponent fit and figure (report), the command line."""

from __future__ import annotations

import csv
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from problems.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]

REQUIRED = ["scenario", "n", "formulation", "solver", "mode", "median_ms", "min_ms", "max_ms", "runs", "build_ms",
            "objective", "travel_time_s", "max_jerk_violation", "status"]


@pytest.fixture(scope="module")
def quick_rows(tmp_path_factory):
    from evaluation.bench import run

    out = tmp_path_factory.mktemp("bench")
    paths = run(quick=True, out=out, runs=1, progress=False, sizes=(100, 300))
    assert all(p.exists() for p in paths)
    with open(out / "results.csv", newline="") as fh:
        reader = csv.DictReader(fh)
        header = reader.fieldnames
        rows = list(reader)
    return header, rows, (out / "report.md").read_text()


def test_header_and_statuses(quick_rows):
    header, rows, report = quick_rows
    assert header[: len(REQUIRED)] == REQUIRED
    assert rows
    allowed = {"solved", "infeasible", "failed", "not installed", "skipped", "timeout"}
    assert {r["status"] for r in rows} <= allowed
    assert {r["mode"] for r in rows} <= {"cold", "warm", "rounds"}
    names = {(r["formulation"], r["solver"]) for r in rows}
    assert ("filters", "obstacle+jerk") in names
    assert ("lp", "gurobi") in names and ("nlp", "nlopt_slsqp") in names
    for r in rows:
        if r["status"] == "solved":
            assert float(r["median_ms"]) > 0 and float(r["min_ms"]) <= float(r["median_ms"]) <= float(r["max_ms"])
            assert int(r["runs"]) >= 1
        if r["status"] == "timeout":  # killed at the hard limit: no time, no answer, and the note says so
            assert (r["runs"], r["median_ms"], r["objective"]) == ("0", "", "")
            assert r["note"].startswith("timeout after 10 s")
    assert "PASS" in report or "MISS" in report


def test_solvers_agree(quick_rows):
    _, rows, _ = quick_rows
    groups: dict[tuple, list[float]] = {}
    for r in rows:
        if r["status"] == "solved" and r["objective"] and r["formulation"] != "filters":
            groups.setdefault((r["scenario"], r["n"], r["formulation"], r["note"].startswith("re-plan")),
                              []).append(float(r["objective"]))
    assert groups
    for key, objs in groups.items():
        ref = objs[0]
        for o in objs:
            assert abs(o - ref) <= 1e-5 * max(1.0, abs(ref)), (key, objs)


def test_report_has_the_peers_and_the_oracles(quick_rows):
    """The peers are timed next to banded_ipm in the same run, and every formulation's plan on
    normal is at least TOPP-RA's time (a lower bound on every plan, up to its round-off)."""
    from evaluation import oracles as O

    _, rows, report = quick_rows
    assert "## Solver peers" in report and "## Oracles" in report
    peers = {r["solver"] for r in rows if r["formulation"] in ("lp", "qp") and r["status"] == "solved"}
    for name in ("hpipm", "fatrop", "proxqp"):
        if name in peers:  # installed here: its ratio to banded_ipm is in the report
            assert f"| normal | qp | {name} | solved |" in report
    if O.available("toppra"):
        T = O.toppra_oracle(load_scenario("normal")).travel_time_s
        assert f"| normal | toppra | bound | solved | {T:.4g} |" in report
        for r in rows:
            if r["scenario"] == "normal" and r["status"] == "solved" and r["travel_time_s"] and r["n"] == "300":
                assert float(r["travel_time_s"]) >= T * (1 - 1e-9), (r["formulation"], r["solver"])


def test_time_breakdown_parts_add_up():
    """The report's breakdown: a HiGHS call from its own optimal basis takes 0 iterations and
    costs less than the cold call; the NLP's function evaluations are a part of its Ipopt call."""
    from evaluation.bench import time_breakdown

    parts = {(r["formulation"], r["part"]): r for r in time_breakdown(runs=2)}
    cold = parts[("lp", "HiGHS, from the slack basis")]
    floor = parts[("lp", "HiGHS, from its optimal basis")]
    assert floor["median_ms"] < cold["median_ms"]
    assert int(cold["note"].split()[0]) > 100  # the normal scenario needs ~250 dual simplex iterations
    assert 0 < parts[("lp", "one simplex iteration")]["median_ms"] < 0.1
    if ("lp", "banded_simplex, from its optimal basis") in parts:  # compiled here
        spx_floor = parts[("lp", "banded_simplex, from its optimal basis")]["median_ms"]
        assert spx_floor < parts[("lp", "banded_simplex, from the bounds' basis")]["median_ms"]
        assert int(parts[("lp", "banded_simplex, from the bounds' basis")]["note"].split()[0]) > 100
    call = parts[("nlp", "Ipopt call")]["median_ms"]
    assert 0 < parts[("nlp", "of which CasADi function evaluations")]["median_ms"] < call



# ------------------------------------------------------------------ cases
def test_cases_of_the_full_and_the_quick_run():
    from evaluation.bench.cases import QUICK_SIZES, SIZES, cases
    from problems.scenario import builtin_scenarios

    full, quick = cases(False), cases(True)
    assert full.names == tuple(n for n in builtin_scenarios() if not n.startswith("onroad_"))
    assert "paper" in full.names and "paper" not in full.replan_names
    assert set(full.replan_names) == set(full.names) - {"paper"}
    assert (full.runs, full.budget_s, full.sizes, full.scaling_reference) == (30, 2.0, SIZES, "paper")
    assert (quick.names, quick.replan_names, quick.runs, quick.budget_s) == (("normal",), ("normal",), 5, 0.4)
    assert quick.sizes == QUICK_SIZES and quick.scaling_reference == "normal"
    assert cases(True, runs=2, sizes=[50, 80]).sizes == (50, 80)


def test_oracle_problems():
    from evaluation.bench.cases import oracle_problems

    quick = oracle_problems(["normal"], quick=True)
    assert list(quick) == ["normal", "straight_30m_free", "straight_30m_stop"]
    free, stop = quick["straight_30m_free"], quick["straight_30m_stop"]
    assert free.n == stop.n == 301 and math.isclose(free.s[-1], 30.0)
    assert free.v_terminal is None and stop.v_terminal == 0.0
    assert {"onroad_stop", "onroad_cutin"} <= set(oracle_problems(["normal"], quick=False))


def test_plan_measures_the_n300_rows_before_the_scaling_that_reads_them():
    from evaluation.bench.cases import cases
    from evaluation.bench.runner import Session, plan
    from formulations import FORMULATIONS

    labels = [label for label, _ in plan(Session(cases=cases(True), has={}))]
    assert labels[0] == "normal: filters"
    n_conf = sum(len(f.solvers) for f in FORMULATIONS.values())
    assert labels[1:1 + n_conf] == [f"normal: {f} {s}" for f, form in FORMULATIONS.items() for s in form.solvers]
    assert labels[1 + n_conf:4 + n_conf] == ["normal: lp gurobi", "normal: qp gurobi", "normal: nlp nlopt_slsqp"]
    rest = labels[4 + n_conf:]
    assert rest[:4] == ["filters, slp and ipopt in interleaved rounds", "where the time goes", "oracles",
                        "normal: receding horizon"]
    assert rest[4:] == [f"scaling {fam} {f}" for fam in ("fixed_road", "fixed_ds") for f in FORMULATIONS]


# ------------------------------------------------------------------ timing
def test_adaptive_runs_stay_within_the_budget():
    from evaluation.bench.timing import adaptive_runs, stats

    assert adaptive_runs(0.1, 30, 2.0) == 20  # 2 s of 0.1 s calls
    assert adaptive_runs(1e-9, 30, 2.0) == 30  # capped by runs
    assert adaptive_runs(10.0, 30, 2.0) == 1  # at least one
    st = stats([0.003, 0.001, 0.002])
    assert st == {"median_ms": 2.0, "min_ms": 1.0, "max_ms": 3.0, "runs": 3}


def test_interleaved_timing_gives_every_size_its_runs_and_the_plain_answer():
    from evaluation.bench.timing import time_interleaved, time_solve
    from formulations import solve
    from problems.families import scaling_problem

    problems = {n: scaling_problem(n, "fixed_road") for n in (30, 60)}
    rows = time_interleaved(problems, "lp", "highspy", runs=4, budget_s=60.0, rounds=3)
    assert list(rows) == [30, 60]
    for n, row in rows.items():
        ref = solve(problems[n], "lp", solver="highspy")
        assert row["runs"] == 4 and row["status"] == "solved"
        assert 0 < row["min_ms"] <= row["median_ms"] <= row["max_ms"]
        assert row["solver_ms"] <= row["call_ms"]
        assert math.isclose(row["objective"], ref.objective, rel_tol=1e-9)
        assert row["max_jerk_violation"] <= 1e-9
    one = time_solve(problems[30], "lp", "highspy", runs=3, budget_s=60.0)
    assert one["runs"] == 3 and math.isclose(one["objective"], rows[30]["objective"], rel_tol=1e-9)


def test_rounds_interleave_and_give_the_plain_answer():
    """Every configuration gets its runs, one per round, each visit an untimed then a timed call,
    the rounds starting one configuration later each time; the rows carry the solve's answer."""
    from evaluation.bench.timing import rounds_row, time_rounds
    from formulations import solve
    from problems.families import scaling_problem

    order = []

    def call(key, problem):
        def go():
            order.append(key)
            return solve(problem, "lp", solver="highspy")
        return go

    problems = {n: scaling_problem(n, "fixed_road") for n in (30, 60, 90)}
    timed = time_rounds({n: call(n, p) for n, p in problems.items()}, rounds=3, budget_s=60.0)
    assert list(timed) == [30, 60, 90]
    tail = order[-18:]  # the rounds: 3 x 3 visits of two calls each, after every warm-up
    visits = tail[::2]
    assert tail[1::2] == visits  # the untimed call, then the timed one, of the same configuration
    assert visits == [30, 60, 90, 60, 90, 30, 90, 30, 60]
    for n, t in timed.items():
        row = rounds_row(t)
        ref = solve(problems[n], "lp", solver="highspy")
        assert row["runs"] == 3 and row["status"] == "solved"
        assert 0 < row["min_ms"] <= row["median_ms"] <= row["max_ms"]
        assert math.isclose(row["objective"], ref.objective, rel_tol=1e-9)
    cold = time_rounds({30: call(30, problems[30])}, rounds=2, budget_s=60.0, hot=False)
    assert rounds_row(cold[30])["runs"] == 2


def test_head_to_head_rows_are_what_the_targets_read():
    """The filters, the SLP and Ipopt of the quick run in mode "rounds"; the issue-14 targets read
    those rows where a run has them, the cold rows otherwise."""
    from evaluation.bench.cases import cases
    from evaluation.bench.runner import Session, time_head_to_head
    from evaluation.bench.targets import slp_vs_ipopt, target_mode, targets
    from formulations import FORMULATIONS

    s = Session(cases=cases(True, runs=3), has={})
    time_head_to_head(s)
    got = {(r["formulation"], r["solver"]): r for r in s.rows}
    slp = FORMULATIONS["slp"].default_solver
    assert set(got) == {("filters", "obstacle+jerk"), ("slp", slp), ("nlp", "ipopt")}
    for r in got.values():
        assert (r["scenario"], r["n"], r["mode"], r["status"], r["runs"]) == ("normal", 300, "rounds", "solved", 3)
    assert got["slp", slp]["max_jerk_violation"] <= 1e-9
    assert abs(got["slp", slp]["objective"] - got["nlp", "ipopt"]["objective"]) <= 1e-3 * abs(got["nlp", "ipopt"]["objective"])
    assert target_mode(s.rows) == "rounds" and target_mode([_row("slp", slp, 1.0)]) == "cold"
    # a cold pair beside the rounds' is not what the targets compare
    rows = s.rows + [_row("slp", slp, 99.0), _row("nlp", "ipopt", 1.0), _row("filters", "obstacle+jerk", 9.0)]
    (cmp,) = slp_vs_ipopt(rows)
    assert cmp["slp_ms"] == got["slp", slp]["median_ms"] and cmp["ipopt_ms"] == got["nlp", "ipopt"]["median_ms"]
    t = {x["target"]: x for x in targets(rows, {})}
    assert t["filters (obstacle + jerk), worst scenario"]["measured"] == f"{got['filters', 'obstacle+jerk']['median_ms']:.4g} ms"
    assert "3 interleaved rounds" in t["filters (obstacle + jerk), worst scenario"]["detail"]


# ------------------------------------------------------------------ targets
def _row(formulation, solver, median_ms, status="solved", scenario="normal", n=300, mode="cold", **kw):
    return {"scenario": scenario, "n": n, "formulation": formulation, "solver": solver, "mode": mode,
            "median_ms": median_ms, "status": status, "note": kw.pop("note", ""), "build_ms": kw.pop("build_ms", None),
            "objective": kw.pop("objective", -100.0), "iterations": kw.pop("iterations", 3),
            "max_jerk_violation": kw.pop("max_jerk_violation", 0.0), **kw}


def test_check_passes_misses_and_does_not_measure():
    from evaluation.bench.targets import check

    assert check("t", 0.99, 1.0)["result"] == "PASS"
    assert check("t", 1.01, 1.0)["result"] == "MISS"
    assert check("t", 0.5, 0.5, cmp="<")["result"] == "MISS"
    assert check("t", 120, 100, unit="x", cmp=">=")["result"] == "PASS"
    for missing in (None, math.nan, math.inf):
        row = check("t", missing, 1.0)
        assert (row["measured"], row["result"]) == ("not measured", "MISS")


def test_targets_from_rows():
    """The LP target takes the fastest solved solver (not a baseline, not a re-plan); Ipopt that
    did not solve is 'not measured', never a PASS; growth is met by the slowest-growing solver."""
    from evaluation.bench.targets import targets

    rows = [_row("lp", "highspy", 1.4), _row("lp", "banded_simplex", 0.6), _row("lp", "gurobi", 0.1),
            _row("lp", "banded_ipm", 0.2, note="re-plan after a small change, cold"),
            _row("qp", "piqp", 2.0), _row("nlp", "ipopt", 12.0, status="failed"),
            _row("filters", "obstacle+jerk", 0.05, build_ms=None)]
    got = {t["target"]: t for t in targets(rows, {("fixed_road", "lp", "highspy"): 1.5,
                                                 ("fixed_road", "lp", "banded_ipm"): 1.1})}
    lp = got["LP filters + solve (best solver)"]
    assert (lp["measured"], lp["result"], lp["detail"]) == ("0.6 ms", "PASS", "banded_simplex")
    assert got["LP / Gurobi on the identical LP"]["result"] == "MISS"  # 6x Gurobi's time
    assert got["QP filters + solve (best solver)"]["result"] == "MISS"
    nlp = got["NLP Ipopt"]
    assert (nlp["measured"], nlp["result"]) == ("not measured", "MISS")
    growth = got["growth exponent lp, fixed_road"]
    assert growth["result"] == "PASS" and growth["detail"] == "banded_ipm 1.10, highspy 1.50"
    assert got["filters (obstacle + jerk), worst scenario"]["result"] == "PASS"


def test_slp_beside_ipopt_and_the_ratios():
    from evaluation.bench.targets import baseline_ratios, peer_rows, slp_vs_ipopt
    from formulations import FORMULATIONS

    slp = FORMULATIONS["slp"].default_solver
    rows = [_row("slp", slp, 2.0, objective=-101.0, max_jerk_violation=1e-12), _row("nlp", "ipopt", 20.0),
            _row("lp", "banded_simplex", 0.5, objective=-99.0), _row("lp", "gurobi", 5.0, objective=-99.0),
            _row("qp", "banded_ipm", 0.4), _row("qp", "piqp", 1.2, objective=-100.1)]
    (c,) = slp_vs_ipopt(rows)
    assert c["speed-up"] == 10.0 and math.isclose(c["gap"], -0.01)
    (r,) = baseline_ratios(rows)
    assert (r["solver"], r["baseline"], r["speed-up"], r["objective rel. diff"]) == ("banded_simplex", "gurobi",
                                                                                     10.0, 0.0)
    (peer,) = peer_rows(rows)
    assert peer["peer"] == "piqp" and math.isclose(peer["peer / banded_ipm"], 3.0)
    assert math.isclose(peer["objective rel. diff"], 1e-3)


# ------------------------------------------------------------------ report
def test_exponent_fit_and_the_figure(tmp_path):
    from evaluation.bench.report import fit_exponent, scaling_figure

    ns = np.array([100, 300, 1000, 3000])
    assert math.isclose(fit_exponent(ns, 0.02 * ns ** 1.3), 1.3, rel_tol=1e-9)
    assert math.isnan(fit_exponent([100, 300], [1.0, math.nan]))
    rows = [_row("lp", "highspy", 0.01 * n, scenario=f"scaling_{fam}", n=n) for n in ns
            for fam in ("fixed_road", "fixed_ds")]
    rows += [_row("qp", "piqp", 0.02 * n, scenario="scaling_fixed_ds", n=n, status="failed" if n == 3000 else "solved")
             for n in ns]
    exps = scaling_figure(rows, tmp_path / "s.png")
    assert sorted(exps) == [("fixed_ds", "lp", "highspy"), ("fixed_road", "lp", "highspy")]  # qp failed once: none
    assert math.isclose(exps[("fixed_ds", "lp", "highspy")], 1.0, rel_tol=1e-9)
    assert (tmp_path / "s.png").read_bytes()[:4] == b"\x89PNG"


# ------------------------------------------------------------------ command line
def test_python_m_evaluation_bench_is_the_bench_command():
    run = lambda *a: subprocess.run([sys.executable, "-m", "evaluation.bench", *a], cwd=ROOT,  # noqa: E731
                                    capture_output=True, text=True, timeout=120)
    ok = run("--help")
    assert ok.returncode == 0 and "--quick" in ok.stdout and "--no-progress" in ok.stdout
    bad = run("--frobnicate")
    assert bad.returncode == 2 and "unrecognized arguments: --frobnicate" in bad.stderr
    from evaluation.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["bench", "--help"])
    assert exc.value.code == 0


# ------------------------------------------------------------------ the baselines' rows
def test_baseline_rows_without_the_baselines_installed(monkeypatch):
    """Gurobi's and NLOPT's tasks give a full row whatever is installed: here with stand-ins
    for their solve calls (answering with HiGHS's LP optimum and the NLP's), judged by the exact
    model like every other row; and 'not installed' rows when they are missing."""
    from evaluation import baselines
    from evaluation.bench.cases import cases
    from evaluation.bench.runner import COLUMNS, Session, time_gurobi, time_nlopt
    from formulations import solve

    p = load_scenario("normal")
    lp, nlp = solve(p, "lp", solver="highspy"), solve(p, "nlp")
    from formulations.program import SolverOutput

    monkeypatch.setattr(baselines, "gurobi_solve", lambda d: SolverOutput(
        "solved", "optimal", lp.b.copy(), lp.objective, 3, 1e-3, 0.0, success=True, extras={"runtime_s": 4e-4}))

    class FakeSLSQP:
        def __init__(self, n):
            assert n == p.n

        def solve(self, problem):
            return SolverOutput("solved", "xtol reached", np.concatenate([nlp.b, nlp.a]), nlp.objective, None, 5e-2,
                                0.0, success=True, extras={"nlopt_result": 4, "evaluations": 77, "filter_time_s": 2e-3})

    monkeypatch.setattr(baselines, "NloptSLSQP", FakeSLSQP)
    s = Session(cases=cases(False, runs=2), has={"gurobipy": True, "nlopt": True})
    time_gurobi(s, "normal", p, "lp")
    time_nlopt(s, "normal", p)
    g, sl = s.rows
    assert list(g) == list(COLUMNS) and g["status"] == "solved" and g["runs"] >= 1
    assert g["objective"] == lp.objective and math.isclose(g["travel_time_s"], lp.metrics.travel_time_s)
    assert g["max_jerk_violation"] <= 1e-9 and "optimize() alone (Gurobi Runtime, last run) 0.4 ms" in g["note"]
    assert sl["runs"] == 1 and math.isclose(sl["median_ms"], 52.0) and sl["solver_ms"] == 50.0
    assert math.isclose(sl["travel_time_s"], nlp.metrics.travel_time_s, rel_tol=1e-9)
    assert sl["note"] == "one run (no warm-up): nlopt result 4, 77 evaluations"

    s = Session(cases=cases(True, runs=1), has={"gurobipy": False, "nlopt": True})
    time_gurobi(s, "normal", p, "qp")
    time_nlopt(s, "normal", p)
    assert [(r["solver"], r["status"]) for r in s.rows] == [("gurobi", "not installed"), ("nlopt_slsqp", "skipped")]
