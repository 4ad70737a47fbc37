"""The scenario generator and ``jerkplan sweep``: seeded, resumable, the same rows wherever it runs.

One in-process reference sweep (module fixture, 24 scenarios x lp/qp/nlp) is what every other
run is compared with: scenarios are drawn independently per index, so a run of fewer scenarios
must reproduce its first rows exactly, in every column but the timings.
"""

from __future__ import annotations

import functools
import math
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from evaluation.sweep import (COLUMNS, JERK_TOL, KEY, TIMING_COLUMNS, SweepError, plan_tasks, read_results,
                              run_task, summarize, sweep)
from problems.errors import JerkplanError
from problems.generator import OBSTACLE_KINDS, features, generate, generate_many, parse_name, scenario_name
from problems.scenario import dump_scenario, load_scenario

ROOT = Path(__file__).resolve().parents[1]
REF_SCENARIOS = 24


def _strip(rows):
    """Rows without the timing columns, as a sorted list (order of completion differs by runner)."""
    return sorted(tuple((k, r[k]) for k in COLUMNS if k not in TIMING_COLUMNS) for r in rows)


def _first(rows, count):
    return [r for r in rows if int(r["index"]) < count]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    return sweep(tmp_path_factory.mktemp("ref"), scenarios=REF_SCENARIOS, seed=0, workers=0, progress=False)


# ----------------------------------------------------------------------------- the generator
def test_a_scenario_depends_on_its_seed_and_index_only():
    many = generate_many(12, seed=3)
    assert many[7] == generate(3, 7) == generate(3, 7)
    assert generate_many(3, seed=3, start=7)[0] == many[7]
    assert generate(3, 7) != generate(4, 7) and generate(3, 7) != generate(3, 8)
    assert parse_name(generate(3, 7).name) == (3, 7) == parse_name(scenario_name(3, 7))


def test_every_scenario_round_trips_through_toml(tmp_path):
    for i in range(30):
        p = generate(11, i)
        assert load_scenario(dump_scenario(p, tmp_path / f"{p.name}.toml")) == p, p.name


def test_the_generator_covers_what_issue_14_asks_for():
    """300 scenarios: both grids, every limit set and obstacle kind, zones, stops, curves, and
    obstacles of each kind where their kind says (ahead, behind, from t = 0)."""
    fs = [features(0, i) for i in range(300)]
    ps = [generate(0, i) for i in range(300)]
    assert {f["grid"] for f in fs} == {"uniform", "nonuniform"}
    assert {f["limits"] for f in fs} == {"paper", "onroad", "sporty", "random"}
    assert {f["terminal"] for f in fs} == {"free", "stop", "slow"}
    kinds = Counter(k for f in fs for k in f["obstacles"])
    assert set(kinds) == set(OBSTACLE_KINDS) and min(kinds.values()) >= 20
    assert any(f["stop_zone"] for f in fs) and any(f["curves"] for f in fs) and any(f["zones"] == 2 for f in fs)
    assert sum(not f["obstacles"] for f in fs) >= 30
    for p, f in zip(ps, fs):
        assert p.n == f["points"] and abs(p.length - f["length_m"]) < 1e-9
        if f["grid"] == "nonuniform":
            assert np.ptp(p.ds) > 1e-3 * p.ds.mean()
        else:
            assert np.ptp(p.ds) < 1e-9 * p.ds.mean()
        for o, kind in zip(p.obstacles, f["obstacles"]):
            if kind == "lead":
                assert o.t_in == 0 and 0 < o.v < p.v_max.max() and o.s_in > 0
            elif kind == "static":
                assert o.v == 0
            elif kind == "behind":  # where the ego already is at t_in, even at v0
                assert o.s_in <= 0.5 * p.v0 * o.t_in + 1e-12
            else:
                assert o.s_in >= min(p.v0 * o.t_in + 5.0, 0.9 * p.length) - 1e-9
        # Section V's following distance from the first obstacle's speed
        v1 = p.obstacles[0].v if p.obstacles else 0.0
        assert p.d_beta == pytest.approx(min(2 * v1, 3.0) + 2.0) and p.d_alpha >= p.d_beta


def test_bad_seed_names_the_field():
    with pytest.raises(JerkplanError, match="^seed: "):
        generate(-1, 0)
    with pytest.raises(JerkplanError, match="^index: "):
        generate(0, 1.5)


# ----------------------------------------------------------------------------- rows and summary
def test_reference_rows_hold_the_exact_model(reference):
    rows = reference.rows
    assert len(rows) == 3 * REF_SCENARIOS and len({tuple(r[k] for k in KEY) for r in rows}) == len(rows)
    status = Counter((r["formulation"], r["status"]) for r in rows)
    assert status[("lp", "solved")] >= REF_SCENARIOS // 2, status
    assert not any(r["status"] == "failed" for r in rows), [r["message"] for r in rows if r["status"] == "failed"]
    by = {(r["index"], r["formulation"]): r for r in rows}
    for r in rows:
        if r["status"] != "solved":
            assert r["sum_b"] == "" and r["max_jerk_violation"] == ""  # no metrics of a plan not to trust
            continue
        assert r["safe"] == "true"
        # the LP's exact jerk stays within its limits by construction; the NLP poses it exactly
        if r["formulation"] in ("lp", "nlp"):
            assert float(r["max_jerk_violation"]) <= JERK_TOL, r
        assert float(r["max_v_violation"]) <= 1e-6 and float(r["max_a_violation"]) <= 1e-6
        if r["formulation"] == "lp" and by[(r["index"], "nlp")]["status"] == "solved":
            # the NLP starts from the LP's plan, which is feasible for it: never worse on -sum b
            assert float(by[(r["index"], "nlp")]["sum_b"]) >= float(r["sum_b"]) * (1 - 1e-9)


def test_run_task_matches_solve():
    from formulations import solve

    [task] = [t for t in plan_tasks(3, seed=0, formulations=["lp"]) if t.index == 2]
    row = run_task(task)
    r = solve(generate(0, 2), "lp")
    assert row["status"] == r.status and float(row["sum_b"]) == float(np.sum(r.b))
    assert float(row["travel_time_s"]) == r.metrics.travel_time_s
    assert row["objective"] == repr(float(r.objective))


def test_summary_numbers_on_known_rows():
    """Two scenarios by hand: the LP 10 % below the NLP's sum b, then 1 % (gap 0.1, 0.01);
    travel times 11 / 10 and 20 / 20; one unsafe QP plan out of two."""
    def row(i, f, status, sum_b, t, jerk, solver="x"):
        return {c: "" for c in COLUMNS} | {"seed": "0", "index": str(i), "scenario": f"gen-0-{i}", "formulation": f,
                                           "solver": solver, "status": status, "sum_b": repr(sum_b),
                                           "travel_time_s": repr(t), "max_jerk_violation": repr(jerk),
                                           "max_a_violation": "0.0", "max_v_violation": "0.0", "solve_ms": "1.0"}
    rows = [row(0, "nlp", "solved", 100.0, 10.0, 0.0), row(0, "lp", "solved", 90.0, 11.0, 0.0),
            row(1, "nlp", "solved", 200.0, 20.0, 0.0), row(1, "lp", "solved", 198.0, 20.0, 0.0),
            row(0, "qp", "solved", 101.0, 9.0, 0.5), row(1, "qp", "unsafe", 250.0, 15.0, 0.0)]
    text = summarize(rows)
    # median gap of (0.1, 0.01) = 0.055, p95 (linear) 0.0955, worst 0.1; T ratios 1.1 and 1.0
    assert "| lp | x | 2 | 5.50e-02 | 9.55e-02 | 1.00e-01 | 0 | 1.0500 | 1.1000 |" in text
    assert "| qp | x | 1 | -1.00e-02 |" in text  # the QP above the NLP: a negative gap
    assert "| qp | x | 2 | 50.0 % | 0 | 0 | 1 | 50.0 % |" in text
    assert "| qp | x | 1 | 100.0 % | 0.5 | 0.5 | 0.5 |" in text  # one solved QP plan, 0.5 m/s^3 over
    assert "evaluation.oracles" in text  # the hook is named where the oracles are absent


# ----------------------------------------------------------------------------- resuming
def test_a_rerun_adds_only_what_is_missing(tmp_path, reference):
    first = sweep(tmp_path, scenarios=3, workers=0, progress=False)
    assert first.ran == 9 and first.skipped == 0
    more = sweep(tmp_path, scenarios=5, workers=0, progress=False)
    assert more.ran == 6 and more.skipped == 9
    assert _strip(more.rows) == _strip(_first(reference.rows, 5))
    again = sweep(tmp_path, scenarios=5, workers=0, progress=False)
    assert again.ran == 0 and len(read_results(tmp_path / "results.csv")) == 15


def test_a_row_cut_short_is_solved_again(tmp_path, reference):
    sweep(tmp_path, scenarios=2, workers=0, progress=False)
    path = tmp_path / "results.csv"
    text = path.read_text()
    last = text.rstrip("\n").rsplit("\n", 1)[1]
    path.write_text(text[: -len(last) - 1] + last[: len(last) // 2])  # killed while writing the last row
    assert len(read_results(path)) == 5
    res = sweep(tmp_path, scenarios=2, workers=0, progress=False)
    assert res.ran == 1 and _strip(read_results(path)) == _strip(_first(reference.rows, 2))


def _run_until(cmd, out, rows, sig):
    """Start the CLI, send ``sig`` once results.csv has ``rows`` rows; its exit code and stderr."""
    def own_session():  # SIGINT at its default (a shell's background job would ignore it)
        os.setsid()
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            preexec_fn=own_session)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None and len(read_results(out / "results.csv")) < rows:
        time.sleep(0.002)
    os.killpg(proc.pid, sig)  # the whole group, as a terminal's Ctrl-C
    _, err = proc.communicate(timeout=60)
    return proc.returncode, err


def test_an_interrupted_or_killed_run_loses_no_finished_row(tmp_path, reference):
    """Ctrl-C, then SIGKILL, then a full rerun: every row once, equal to the reference. Ctrl-C
    lets the solve in progress finish (raised inside Ipopt it came back as a failed row that a
    rerun would have kept: 1 interruption in 6 before)."""
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "evaluation.cli", "sweep", "--scenarios", str(REF_SCENARIOS), "--workers", "0",
           "--no-progress", "--out", str(out)]
    code, err = _run_until(cmd, out, 6, signal.SIGINT)
    kept = read_results(out / "results.csv")
    assert code == 130 and "interrupted" in err and "Traceback" not in err, err
    assert 6 <= len(kept) < 3 * REF_SCENARIOS, "the run ended before it could be interrupted"
    code, _ = _run_until(cmd, out, len(kept) + 6, signal.SIGKILL)
    assert code == -signal.SIGKILL
    killed = read_results(out / "results.csv")
    assert len(kept) + 6 <= len(killed) < 3 * REF_SCENARIOS
    resumed = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert resumed.returncode == 0, resumed.stderr
    assert f"{len(killed)} already done" in resumed.stdout
    rows = read_results(out / "results.csv")
    assert len(rows) == 3 * REF_SCENARIOS and _strip(rows) == _strip(reference.rows)


def test_a_changed_sweep_is_refused_in_the_same_folder(tmp_path):
    sweep(tmp_path, scenarios=1, formulations=["lp"], workers=0, progress=False)
    with pytest.raises(SweepError, match="--out .*use another folder"):
        sweep(tmp_path, scenarios=1, formulations=["lp"], options={"objective": "normalized"}, workers=0)


# ----------------------------------------------------------------------------- where it runs
def crash_once(marker: str, task):
    """A runner whose worker process dies the first time it meets scenario 1's NLP."""
    if task.index == 1 and task.formulation == "nlp":
        try:
            os.close(os.open(marker, os.O_CREAT | os.O_EXCL))
            os._exit(17)
        except FileExistsError:
            pass
    return run_task(task)


def crash_always(task):
    if task.index == 0 and task.formulation == "qp":
        os._exit(17)
    return run_task(task)


def test_local_pool_gives_the_reference_rows_and_survives_a_dead_worker(tmp_path, reference):
    res = sweep(tmp_path / "a", scenarios=6, workers=2, progress=False,
                runner=functools.partial(crash_once, str(tmp_path / "marker")))
    assert (tmp_path / "marker").exists()  # a worker did die
    assert res.where == "2 local processes"
    assert _strip(res.rows) == _strip(_first(reference.rows, 6))


def test_a_task_that_always_kills_its_worker_is_failed_not_fatal(tmp_path, reference):
    res = sweep(tmp_path, scenarios=2, workers=2, progress=False, runner=crash_always)
    bad = [r for r in res.rows if r["index"] == "0" and r["formulation"] == "qp"]
    assert len(bad) == 1 and bad[0]["status"] == "failed" and "worker process died" in bad[0]["message"]
    rest = [r for r in res.rows if r is not bad[0]]
    ref = [r for r in _first(reference.rows, 2) if not (r["index"] == "0" and r["formulation"] == "qp")]
    assert _strip(rest) == _strip(ref)


def test_dask_cluster_gives_the_reference_rows_and_survives_dead_workers(tmp_path, reference):
    """A real LocalCluster (loopback, 2 worker processes): the rows of the in-process run; a worker
    that dies once is rescheduled by Dask (allowed-failures 1 here); a task that always kills its
    worker ends as one ``failed`` row (its batch split, the other tasks of it solved)."""
    distributed = pytest.importorskip("distributed", reason="dask.distributed not installed (pip install -e '.[sweep]')")
    import dask

    with dask.config.set({"distributed.scheduler.allowed-failures": 1}), \
            distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                     dashboard_address=None) as cluster:
        plain = sweep(tmp_path / "plain", scenarios=6, scheduler=cluster.scheduler_address, progress=False)
        lost = sweep(tmp_path / "lost", scenarios=6, scheduler=cluster.scheduler_address, progress=False,
                     runner=functools.partial(crash_once, str(tmp_path / "marker")))
        poison = sweep(tmp_path / "poison", scenarios=2, scheduler=cluster.scheduler_address, progress=False,
                       runner=crash_always)
    assert plain.where.startswith("Dask at tcp://127.0.0.1:")
    assert (tmp_path / "marker").exists()
    assert _strip(plain.rows) == _strip(_first(reference.rows, 6)) == _strip(lost.rows)
    bad = [r for r in poison.rows if r["index"] == "0" and r["formulation"] == "qp"]
    assert len(bad) == 1 and bad[0]["status"] == "failed" and "gave up" in bad[0]["message"]
    ref = [r for r in _first(reference.rows, 2) if not (r["index"] == "0" and r["formulation"] == "qp")]
    assert _strip([r for r in poison.rows if r is not bad[0]]) == _strip(ref)


# ----------------------------------------------------------------------------- the command line
def test_cli_writes_results_summary_and_scenarios(tmp_path, reference, capsys):
    from evaluation.cli import main

    assert main(["sweep", "--scenarios", "2", "--formulations", "lp", "--workers", "0", "--write-scenarios",
                 "--no-progress", "--out", str(tmp_path)]) == 0
    assert "2 rows (2 solved now, 0 already done" in capsys.readouterr().out
    assert load_scenario(tmp_path / "scenarios" / "gen-0-1.toml") == generate(0, 1)
    rows = read_results(tmp_path / "results.csv")
    assert _strip(rows) == _strip([r for r in _first(reference.rows, 2) if r["formulation"] == "lp"])
    assert "## Against the exact NLP" in (tmp_path / "summary.md").read_text()


@pytest.mark.parametrize("args, field", [
    (["--scenarios", "-3"], "--scenarios"),
    (["--formulations", "lp,nope"], "--formulations"),
    (["--solvers", "gurobi9"], "--solvers"),
    (["--formulations", "lp", "--solvers", "ipopt"], "--solvers"),
    (["-o", "w_smooth=2"], "--option"),
    (["-o", "nlp_time.dt_max=2"], "--option"),
])
def test_cli_bad_input_is_one_line(tmp_path, capsys, args, field):
    from evaluation.cli import main

    assert main(["sweep", *args, "--workers", "0", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and field in err, err
    assert not (tmp_path / "x").exists()
