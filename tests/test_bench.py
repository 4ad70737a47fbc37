"""The benchmark's quick mode end to end, and the compiled jerk filter against a plain reference."""

from __future__ import annotations

import csv
import importlib

import numpy as np
import pytest

from problems.obstacle_filter import velocity_limit_filter
from problems.scenario import builtin_scenarios, load_scenario

jf = importlib.import_module("problems.jerk_filter")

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
    allowed = {"solved", "infeasible", "failed", "not installed", "skipped"}
    assert {r["status"] for r in rows} <= allowed
    assert {r["mode"] for r in rows} <= {"cold", "warm"}
    names = {(r["formulation"], r["solver"]) for r in rows}
    assert ("filters", "obstacle+jerk") in names
    assert ("lp", "gurobi") in names and ("nlp", "nlopt_slsqp") in names
    for r in rows:
        if r["status"] == "solved":
            assert float(r["median_ms"]) > 0 and float(r["min_ms"]) <= float(r["median_ms"]) <= float(r["max_ms"])
            assert int(r["runs"]) >= 1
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


# ------------------------------------------------------------------ reference jerk filter
# The plain Python loop kept in problems/jerk_filter.py is the readable specification of
# the compiled passes: the reference they must match bit for bit.
_pass_reference = jf._pass


@pytest.mark.parametrize("name", sorted(builtin_scenarios()))
def test_compiled_jerk_filter_matches_reference(name):
    p = load_scenario(name)
    v_lim = velocity_limit_filter(p).v_limit
    ds = p.ds
    v_fw, a_fw = _pass_reference(ds, v_lim, p.v0, p.a0, p.a_max, p.j_max)
    # the backward pass runs under the same limit, from its last point at zero acceleration
    v_bw_r, a_bw_r = _pass_reference(ds[::-1], v_lim[::-1], float(v_lim[-1]), 0.0, -p.a_min[::-1], -p.j_min[::-1])
    r = jf.jerk_filter_problem(p, v_lim)
    np.testing.assert_array_equal(r.v_forward, v_fw)
    np.testing.assert_array_equal(r.a_forward, a_fw)
    np.testing.assert_array_equal(r.v_backward, v_bw_r[::-1])
    np.testing.assert_array_equal(r.a_backward, -a_bw_r[::-1])
    # from v0 = 0.5 at rest acceleration the braking envelope never rises above min(forward,
    # backward) on the built-ins: the merge is the plain minimum
    assert r.feasible, r.diagnosis
    expect = np.minimum(v_fw, v_bw_r[::-1])
    expect[0] = p.v0
    np.testing.assert_array_equal(r.v, expect)


def test_compiled_jerk_filter_random_limits():
    rng = np.random.default_rng(0)
    for n in (3, 17, 300):
        s = np.cumsum(rng.uniform(0.05, 0.5, n)) - 0.05
        v_lim = rng.uniform(0.0, 8.0, n)
        a_min, a_max = -rng.uniform(0.3, 2, n), rng.uniform(0.3, 2, n)
        j_min, j_max = -rng.uniform(0.3, 2, n), rng.uniform(0.3, 2, n)
        v0 = float(v_lim[0]) * 0.5
        r = jf.jerk_filter(s, v_lim, v0, 0.0, a_min, a_max, j_min, j_max)
        v_fw, a_fw = _pass_reference(np.diff(s), v_lim, v0, 0.0, a_max, j_max)
        np.testing.assert_allclose(r.v_forward, v_fw, rtol=0, atol=1e-12)
        np.testing.assert_allclose(r.a_forward, a_fw, rtol=0, atol=1e-12)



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

