"""The benchmark's caps (evaluation/bench/timing.py): the hard limit on one call, the case budget
on one configuration, and how the rows, the targets and the report say what they cut.

No test here times anything: each asserts the fields of the rows (status, runs, note) that a
cap must leave, with budgets far from the calls' real times (a 30-point LP takes ~1 ms, the
budgets here are 1e-6 s, 1-2 s or 1e6 s; a stand-in that sleeps 60 s is killed at 0.3-1 s)."""

from __future__ import annotations

import math
import os
import time

import pytest

from problems.families import scaling_problem


@pytest.fixture(scope="module")
def small():
    return scaling_problem(30, "fixed_road")


def _slow_solve(*args, **kwargs):
    time.sleep(60)  # far past every limit below: only the kill ends it


# ------------------------------------------------------------------ the child process
def test_call_limited_returns_value_error_and_timeout():
    from evaluation.bench.timing import TIMEOUT, call_limited

    kind, value, elapsed = call_limited(lambda: ("solved", [1.0, 2.0]), 30.0)
    assert (kind, value) == ("ok", ("solved", [1.0, 2.0])) and 0 <= elapsed < 30.0
    kind, value, _ = call_limited(lambda: 1 / 0, 30.0)
    assert kind == "error" and value == "ZeroDivisionError: division by zero"
    t0 = time.monotonic()
    kind, value, elapsed = call_limited(lambda: time.sleep(60), 0.3)
    assert (kind, value, elapsed) == (TIMEOUT, None, 0.3)
    assert time.monotonic() - t0 < 30  # killed, not waited for (60 s)


def test_call_limited_dies_without_an_answer_is_an_error():
    from evaluation.bench.timing import call_limited

    kind, value, _ = call_limited(lambda: os._exit(3), 30.0)
    assert (kind, value) == ("error", "the child process died without an answer")


def test_call_limited_leaves_the_parent_unchanged():
    """The child works on a copy: what it changes does not reach the parent."""
    from evaluation.bench.timing import call_limited

    box = [0]
    kind, value, _ = call_limited(lambda: box.append(1) or len(box), 30.0)
    assert (kind, value, box) == ("ok", 2, [0])


# ------------------------------------------------------------------ time_solve under the caps
def test_hard_limit_makes_a_timeout_row(monkeypatch, small):
    """A call that does not end within the hard limit: status timeout, no times, runs 0, the
    limit in the note; the run goes on."""
    import formulations
    from evaluation.bench.timing import Caps, time_solve

    monkeypatch.setattr(formulations, "solve", _slow_solve)
    row = time_solve(small, "lp", "highspy", runs=30, budget_s=2.0, caps=Caps(case_s=5.0, limit_s=0.3))
    assert row["status"] == "timeout" and row["runs"] == 0
    assert row.get("median_ms") is None and row.get("objective") is None
    assert row["note"].startswith("timeout after 0.3 s: one highspy call, killed at the hard limit")


def test_case_budget_too_small_for_repeats_gives_the_first_call_alone(small):
    """A first call that three more cannot follow within the budget is the row: one cold run,
    the same answer as a plain solve, the note says why."""
    from evaluation.bench.timing import Caps, time_solve
    from formulations import solve

    row = time_solve(small, "lp", "highspy", runs=30, budget_s=2.0, caps=Caps(case_s=1e-6, limit_s=60.0))
    ref = solve(small, "lp", solver="highspy")
    assert row["status"] == "solved" and row["runs"] == 1
    assert row["min_ms"] == row["median_ms"] == row["max_ms"] > 0
    assert math.isclose(row["objective"], ref.objective, rel_tol=1e-9)
    assert row["note"].startswith("capped: one cold run (the first call took ")
    assert row["note"].endswith("three more do not fit the case budget 1e-06 s)")


def test_case_budget_stops_the_repeats_and_the_row_says_how_many(small):
    """Planned: a million runs (runs and the adaptive budget allow them); the case budget of
    1 s stops them long before, and ``runs`` is the number the medians are of."""
    from evaluation.bench.timing import Caps, time_solve

    row = time_solve(small, "lp", "highspy", runs=10**6, budget_s=1e6, caps=Caps(case_s=1.0, limit_s=60.0))
    assert row["status"] == "solved" and 1 <= row["runs"] < 10**6
    assert row["note"] == f"capped: {row['runs']} of 1000000 timed runs within the case budget 1 s"
    assert row["min_ms"] <= row["median_ms"] <= row["max_ms"]


def test_uncapped_rows_say_nothing_about_caps(small):
    from evaluation.bench.timing import Caps, time_solve

    row = time_solve(small, "lp", "highspy", runs=3, budget_s=1e6, caps=Caps(case_s=1e6, limit_s=60.0))
    assert (row["runs"], row["note"], row["status"]) == (3, "", "solved")


def test_interleaved_sizes_are_capped_one_by_one(monkeypatch, small):
    """Over several sizes each is a case of its own: a size whose call times out is a timeout
    row, the others are timed, at most to the case budget."""
    import formulations
    from evaluation.bench.timing import Caps, time_interleaved

    problems = {30: small, 40: scaling_problem(40, "fixed_road")}
    real = formulations.solve

    def solve(problem, *a, **kw):
        if problem.n == 40:
            _slow_solve()
        return real(problem, *a, **kw)

    monkeypatch.setattr(formulations, "solve", solve)
    rows = time_interleaved(problems, "lp", "highspy", runs=10**6, budget_s=1e6, rounds=2,
                            caps=Caps(case_s=2.0, limit_s=1.0))
    assert list(rows) == [30, 40]
    assert rows[40]["status"] == "timeout" and rows[40]["runs"] == 0
    assert rows[30]["status"] == "solved" and 1 <= rows[30]["runs"] < 10**6
    assert rows[30]["note"] == f"capped: {rows[30]['runs']} of 1000000 timed runs within the case budget 2 s"


def test_time_fn_timeout_and_the_session_row(monkeypatch):
    """A time_fn task (Gurobi, filters, warm re-plans) whose call hangs: its row is a timeout,
    with no objective from a call that never ended."""
    from evaluation.bench.cases import cases
    from evaluation.bench.runner import COLUMNS, Session
    from evaluation.bench.timing import Caps, time_fn

    st, out = time_fn(lambda: _slow_solve(), runs=5, budget_s=1.0, caps=Caps(case_s=5.0, limit_s=0.3))
    assert out is None and st["status"] == "timeout"
    s = Session(cases=cases(True), has={})
    s.add_fn("normal", 300, "lp", "gurobi", st, out, lambda o: {"status": "solved", "objective": o[1]})
    (row,) = s.rows
    assert list(row) == list(COLUMNS)
    assert (row["status"], row["runs"], row["objective"], row["median_ms"]) == ("timeout", 0, None, None)
    assert row["note"].startswith("timeout after 0.3 s")


def test_bad_caps_are_one_line_errors():
    from evaluation.bench.cases import cases
    from problems.errors import JerkplanError

    for bad in (0, -1.0, math.nan, math.inf, True, "5"):
        with pytest.raises(JerkplanError, match="case_budget_s must be a positive finite number of seconds"):
            cases(case_budget_s=bad)
    with pytest.raises(JerkplanError, match="solve_limit_s must be a positive finite number"):
        cases(solve_limit_s=-3)
    c = cases(case_budget_s=None, solve_limit_s=7)
    assert (c.caps.case_s, c.caps.limit_s) == (None, 7.0)


# ------------------------------------------------------------------ what the targets and the report make of them
def _row(formulation, solver, median_ms, status="solved", scenario="normal", n=300, mode="cold", **kw):
    return {"scenario": scenario, "n": n, "formulation": formulation, "solver": solver, "mode": mode,
            "median_ms": median_ms, "status": status, "note": kw.pop("note", ""), "build_ms": kw.pop("build_ms", None),
            "objective": kw.pop("objective", -100.0), "iterations": kw.pop("iterations", 3),
            "max_jerk_violation": kw.pop("max_jerk_violation", 0.0), "runs": kw.pop("runs", 5), **kw}


def test_a_timeout_is_never_the_best_and_never_a_ratio():
    from evaluation.bench.targets import baseline_ratios, best, peer_rows

    rows = [_row("lp", "qpoases", None, status="timeout", runs=0, objective=None, note="timeout after 10 s"),
            _row("lp", "highspy", 1.5), _row("lp", "gurobi", None, status="timeout", runs=0, objective=None),
            _row("lp", "banded_ipm", 0.5), _row("lp", "hpipm", None, status="timeout", runs=0, objective=None)]
    assert best(rows, "normal", "lp")["solver"] == "banded_ipm"
    assert baseline_ratios(rows) == []
    (peer,) = peer_rows(rows)
    assert (peer["peer"], peer["status"], peer["peer / banded_ipm"]) == ("hpipm", "timeout", None)


def test_report_states_the_run_load_caps_and_cut_rows():
    from evaluation.bench.report import report_markdown

    rows = [_row("lp", "banded_simplex", 0.5),
            _row("lp_soft", "qpoases", None, status="timeout", runs=0, objective=None,
                 note="timeout after 10 s: one qpoases call, killed at the hard limit (--solve-limit); not timed"),
            _row("qp", "osqp", 4200.0, runs=1, note="capped: one cold run (the first call took 4.2 s; three more "
                                                    "do not fit the case budget 5 s)")]
    info = {"wall_s": 1234.0, "load_start": [1.5, 2.0, 2.5], "load_end": [3.0, 2.5, 2.0],
            "load_1min_range": [1.5, 4.25], "case_budget_s": 5.0, "solve_limit_s": 10.0, "cores": 2,
            "slowest_tasks": [["normal: lp_soft qpoases", 10.2]]}
    md = report_markdown(rows, {}, {}, quick=False, runs=30, run_info=info)
    assert "- Wall time of the run: 20.6 min (1234 s)" in md
    assert ("start 1.50 / 2.00 / 2.50, end 3.00 / 2.50 / 2.00; 1-min average after each task 1.50-4.25 "
            "(a load above the core count") in md
    assert "case budget 5 s per configuration" in md and "hard limit 10 s per call" in md
    assert "1 rows timed out, 1 rows have fewer timed runs than planned" in md
    assert "| normal | 300 | lp_soft | qpoases | cold | timeout | - | 0 | timeout after 10 s" in md
    assert "| normal | 300 | qp | osqp | cold | solved | 4200 | 1 | capped: one cold run" in md
    assert "- Slowest tasks: normal: lp_soft qpoases 10 s" in md


def test_render_redraws_the_report_of_a_finished_run(tmp_path):
    """run.json holds everything report.md is drawn from: --render gives the same report
    without measuring, and a folder without a run is a one-line error."""
    import json

    from evaluation.bench.runner import RUN_FILE, render
    from problems.errors import JerkplanError

    rows = [_row("lp", "banded_simplex", 0.5), _row("filters", "obstacle+jerk", 0.05)]
    rows += [_row("lp", "banded_simplex", 0.01 * n, scenario=f"scaling_{fam}", n=n) for n in (100, 300)
             for fam in ("fixed_road", "fixed_ds")]
    (tmp_path / RUN_FILE).write_text(json.dumps({
        "rows": rows, "breakdown": [], "oracle_rows": [], "excess_rows": [], "has": {}, "quick": True, "runs": 5,
        "run_info": {"wall_s": 60.0, "load_start": None, "load_end": None, "load_1min_range": None,
                     "case_budget_s": 5.0, "solve_limit_s": 10.0, "cores": 2, "slowest_tasks": []}}))
    md, fig = render(tmp_path)
    text = md.read_text()
    assert "| LP filters + solve (best solver) | 0.5 ms | <= 1 ms | PASS | banded_simplex |" in text
    assert "start unknown, end unknown" in text and fig.read_bytes()[:4] == b"\x89PNG"
    assert "| fixed_road | lp | banded_simplex | 1 |" in text  # the exponent, fitted again from the rows
    with pytest.raises(JerkplanError, match="--render: no finished run in"):
        render(tmp_path / "empty")
    # a damaged run.json: one line naming the file and the field (red-team finding 3), never a KeyError
    good = json.loads((tmp_path / RUN_FILE).read_text())
    damaged = {'"rows" is missing': {k: v for k, v in good.items() if k != "rows"},
               'rows\\[0\\]\\["scenario"\\] is missing': {**good, "rows": [{k: v for k, v in rows[0].items()
                                                                    if k != "scenario"}]},
               'rows\\[0\\]\\["median_ms"\\] must be a finite number or null, got \'fast\'':
                   {**good, "rows": [{**rows[0], "median_ms": "fast"}]},
               "the file must hold a JSON object, got list": [1, 2],
               '"rows" must be a JSON list, got str': {**good, "rows": "x"},
               '"quick" must be a JSON bool, got str': {**good, "quick": "yes"},
               'rows\\[0\\]\\["n"\\] must be a grid size >= 2, got -1': {**good, "rows": [{**rows[0], "n": -1}]}}
    for k, (why, obj) in enumerate(damaged.items()):
        folder = tmp_path / f"damaged{k}"
        folder.mkdir()
        (folder / RUN_FILE).write_text(json.dumps(obj))
        with pytest.raises(JerkplanError, match=f"--render: .*run.json: {why}"):
            render(folder, figure=folder / "f.png")


# ------------------------------------------------------------------ a hostile reading of the targets
def test_a_failed_slsqp_run_is_no_ratio():
    """NLOPT SLSQP's time over Ipopt's only from a solved SLSQP run: a failed one (stopped at its
    evaluation limit, say) would otherwise pass the >= 100x target on its time alone."""
    from evaluation.bench.targets import targets

    rows = [_row("nlp", "ipopt", 20.0), _row("nlp", "nlopt_slsqp", 30000.0, status="failed", note="nlopt result -1")]
    got = {t["target"]: t for t in targets(rows, {})}
    sl = got["NLOPT SLSQP / Ipopt"]
    assert (sl["measured"], sl["result"]) == ("not measured", "MISS")
    assert sl["detail"] == "SLSQP: failed nlopt result -1"
    rows[1]["status"] = "solved"
    assert {t["target"]: t for t in targets(rows, {})}["NLOPT SLSQP / Ipopt"]["result"] == "PASS"


def test_slp_median_names_the_scenarios_it_leaves_out():
    from evaluation.bench.targets import targets
    from formulations import FORMULATIONS

    slp = FORMULATIONS["slp"].default_solver
    rows = [_row("slp", slp, 1.0, objective=-100.0), _row("nlp", "ipopt", 20.0),
            _row("slp", slp, None, status="failed", scenario="stop", objective=None),
            _row("nlp", "ipopt", 25.0, scenario="stop"),
            _row("slp", slp, 1.5, scenario="wait"), _row("nlp", "ipopt", None, status="timeout", scenario="wait")]
    got = {t["target"]: t for t in targets(rows, {})}
    med = got["SLP filters + solve, median over the N = 300 built-ins"]
    assert med["measured"] == "1 ms"
    assert med["detail"] == "normal 1 (timed alone, 5 runs); left out: stop (slp failed), wait (ipopt timeout)"


def test_growth_target_of_a_formulation_without_a_complete_series_is_a_miss():
    """A formulation timed on a family whose every series broke somewhere has no exponent: its
    target row says so (MISS, with which status at which N), instead of vanishing."""
    from evaluation.bench.targets import targets

    rows = [_row("lp", "highspy", 1.0, scenario="scaling_fixed_road", n=n) for n in (100, 300)]
    rows += [_row("nlp", "ipopt", 5.0, scenario="scaling_fixed_road", n=100),
             _row("nlp", "ipopt", None, status="timeout", scenario="scaling_fixed_road", n=300)]
    got = {t["target"]: t for t in targets(rows, {("fixed_road", "lp", "highspy"): 0.9})}
    assert got["growth exponent lp, fixed_road"]["result"] == "PASS"
    nlp = got["growth exponent nlp, fixed_road"]
    assert (nlp["measured"], nlp["result"], nlp["detail"]) == ("not measured", "MISS", "ipopt none (timeout at N = 300)")


def test_warm_target_counts_only_a_solver_that_solved_every_scenario():
    from evaluation.bench.targets import targets

    rows = [_row("lp", "banded_simplex", 0.1, mode="warm"), _row("lp", "banded_simplex", None, mode="warm",
                                                                  status="failed", scenario="stop"),
            _row("lp", "highspy", 0.9, mode="warm"), _row("lp", "highspy", 1.1, mode="warm", scenario="stop")]
    warm = {t["target"]: t for t in targets(rows, {})}["warm LP re-solve (worst scenario)"]
    assert (warm["measured"], warm["result"]) == ("1.1 ms", "MISS")
    assert warm["detail"] == ("highspy on stop (worst per solver: highspy 1.1 ms on stop, banded_simplex not solved "
                              "on stop failed)")


def test_a_baselines_solved_is_checked_on_the_exact_model():
    """Gurobi's or SLSQP's 'solved' is held to the checks of jerkplan's verdict: jerkplan's own
    LP plan passes as the LP and the QP; the same plan 1 % faster breaks the initial speed and
    the speed limit and is failed, saying which; NaN is failed; a non-solved status stays."""
    import numpy as np

    from evaluation.bench.runner import baseline_verdict, measure_x
    from formulations import solve
    from problems.scenario import load_scenario

    p = load_scenario("normal")
    lp = solve(p, "lp")
    assert baseline_verdict(p, "lp", lp.b, "solved") == ("solved", "")
    assert baseline_verdict(p, "qp", np.concatenate([lp.b, lp.a]), "solved") == ("solved", "")
    status, why = baseline_verdict(p, "lp", lp.b * 1.0201, "solved")  # v 1 % above the plan's
    assert status == "failed" and why.startswith("not solved on the exact model: the plan breaks the initial speed")
    assert baseline_verdict(p, "lp", np.full(p.n, np.nan), "solved")[0] == "failed"
    assert baseline_verdict(p, "lp", None, "infeasible") == ("infeasible", "")
    m = measure_x(p, lp.b)
    assert m["max_v_violation"] <= 1e-9 and m["max_jerk_violation"] <= 1e-9
    assert math.isclose(m["travel_time_s"], lp.metrics.travel_time_s, rel_tol=1e-9)
