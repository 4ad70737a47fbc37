"""The paper's on-road scenarios (Section V) open and closed loop (``jerkplan simulate``).

Closed-loop runs here use 5 Hz and a 30 m horizon (longer than the 22 m the ego needs to stop
from 15 km/h at a_min = -0.5, j_min = -0.5, plus d_beta) to stay fast; the defaults are 10 Hz
and the whole scenario.
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from evaluation.cli import main
from evaluation.simulate import (SUMMARY_KEYS, TRACE_COLUMNS, SimulationError, _Plan, _Road,
                                 moving_frame_obstacles, simulate)
from formulations import solve
from problems import Obstacle, load_scenario

from .conftest import ONROAD

FAST = dict(rate=5.0, horizon=30.0)
#: Tolerance on the experienced jerk, m/s^3: the command's rate is limited to [j_min, j_max] and
#: the exact first-order lag of such a command changes at most as fast (each 1 ms step's change
#: is a convex combination of the last one and the command's), so only rounding is left.
JERK_TOL = 1e-6
#: How far short of d_beta the vehicle may stop, m: measured 2.8 cm (lp) and 5.2 cm (nlp) here at
#: the default lag of 0.2 s (3.4 and 6.5 cm at 10 Hz), 1.5 and 2.4 cm without lag (the plan's own
#: state does not absorb the vehicle's tracking error; see the README's closed-loop section).
STOP_TOL = 0.07
STOP_TOL_NO_LAG = 0.03

_RUNS: dict = {}


def run(name, formulation, **kw):
    """One closed-loop run, cached over the module (the runs are the expensive part)."""
    key = (name if isinstance(name, str) else name.name, formulation, tuple(sorted(kw.items())))
    if key not in _RUNS:
        problem = load_scenario(name) if isinstance(name, str) else name
        _RUNS[key] = simulate(problem, formulation, **{**FAST, **kw})
    return _RUNS[key]


# --------------------------------------------------------------------------- open loop
@pytest.mark.parametrize("name", ONROAD)
@pytest.mark.parametrize("formulation", ["lp", "qp", "nlp"])
def test_onroad_default_plans_are_solved_and_safe(name, formulation, scenarios):
    r = solve(scenarios[name], formulation)
    assert r.status == "solved", r.message
    assert r.metrics.safe and r.metrics.clearances
    assert all(c.ahead and c.min_gap_m >= 0 for c in r.metrics.clearances)
    assert r.metrics.min_gap_m >= 0


def test_the_papers_algorithm_1_runs_into_the_cut_in_vehicle(scenarios):
    """Driving at the limit, the reference passes s_in = 12 m before t_in = 3 s: Algorithm 1 as
    written ignores the vehicle ("cuts in behind") while the plan, starting at 5 km/h, is still
    behind it. Stop and follow have their obstacle on the path from t = 0: no such case there."""
    for formulation in ("lp", "qp", "nlp"):
        r = solve(scenarios["onroad_cutin"], formulation, obstacle_model="paper")
        assert r.status == "unsafe", (formulation, r.status)
        assert r.metrics.min_gap_m < -30 and "runs into obstacle 0" in r.message
        for name in ("onroad_stop", "onroad_follow"):
            assert solve(scenarios[name], formulation, obstacle_model="paper").status == "solved"


# --------------------------------------------------------------------------- the moving frame
def test_obstacles_in_the_moving_frame():
    ahead_later = Obstacle(s_in=20.0, t_in=5.0, t_out=9.0, v=1.0)
    on_path = Obstacle(s_in=10.0, t_in=0.0, t_out=30.0, v=2.0)
    behind = Obstacle(s_in=4.0, t_in=6.0, t_out=9.0, v=3.0)  # enters behind the vehicle at 8 m
    gone = Obstacle(s_in=30.0, t_in=0.0, t_out=1.0, v=0.0)
    seen = moving_frame_obstacles((ahead_later, on_path, behind, gone), t=2.0, s_ego=8.0, speeds=(1.5, 2.0, 3.0, 0.0))
    assert seen == (Obstacle(s_in=12.0, t_in=3.0, t_out=7.0, v=1.5),  # shifted; the measured speed
                    Obstacle(s_in=6.0, t_in=0.0, t_out=28.0, v=2.0))  # at 10 + 2 * 2 = 14 m now
    assert moving_frame_obstacles((on_path,), t=4.0, s_ego=19.0) == ()  # it is behind (18 m) now


def test_the_horizon_is_on_the_scenarios_grid_and_runs_past_the_end():
    road = _Road(load_scenario("onroad_stop"))  # 0 .. 50 m, ds = 0.25
    x = road.grid(10.1, 5)
    np.testing.assert_allclose(x, [10.1, 10.25, 10.5, 10.75, 11.0])
    np.testing.assert_allclose(road.grid(10.23, 3), [10.23, 10.5, 10.75])  # 0.02 m: too close, skipped
    np.testing.assert_allclose(road.grid(49.6, 4), [49.6, 49.75, 50.0, 50.25])
    np.testing.assert_allclose(road.grid(51.0, 3), [51.0, 51.25, 51.5])
    follow = _Road(load_scenario("onroad_follow"))
    lim = follow.horizon(np.array([59.9, 60.0, 72.25, 72.5, 150.0]))["v_max"]
    np.testing.assert_allclose(lim, [15 / 3.6, math.sqrt(0.8 / 0.125), math.sqrt(0.8 / 0.125), 15 / 3.6, 15 / 3.6])


# --------------------------------------------------------------------------- closed loop
@pytest.mark.parametrize("name", ONROAD)
@pytest.mark.parametrize("formulation", ["lp", "nlp"])
def test_no_collision_on_the_onroad_scenarios(name, formulation):
    sim = run(name, formulation)
    s = sim.summary
    assert s["collisions"] == 0 and s["min_gap_m"] > 0, s
    assert s["unrecovered_failures"] == 0 or s["end"] == "arrived", s
    assert s["end"] == ("stopped" if name == "onroad_stop" else "arrived")
    if name != "onroad_stop":  # following: the gap never falls much below d_beta (measured d_beta + 0.001)
        assert s["min_gap_m"] >= sim.problem.d_beta - 0.05, s["min_gap_m"]


@pytest.mark.parametrize("name", ONROAD)
def test_lp_experienced_jerk_within_its_limits(name):
    for lag in (0.2, 0.0):
        s = run(name, "lp", lag=lag).summary
        assert s["min_jerk"] >= s["j_min"] - JERK_TOL and s["max_jerk"] <= s["j_max"] + JERK_TOL, (lag, s)
        assert s["max_abs_a"] <= 1.0 + 1e-9 and s["max_a_violation"] <= 1e-9


def test_without_the_jerk_limiter_the_command_jumps():
    """What the limiter holds back: without lag, the command's jumps (at re-plans where the speed
    is low, and to a_min where a plan rests) are the vehicle's; the lag smooths them to 0.4 m/s^3
    beyond j_min (measured -0.878 on the stop at 0.2 s)."""
    raw = run("onroad_stop", "lp", lag=0.0, jerk_limit=False).summary
    assert raw["min_jerk"] < raw["j_min"] - 1.0 or raw["max_jerk"] > raw["j_max"] + 1.0, raw
    lagged = run("onroad_stop", "lp", jerk_limit=False).summary
    assert 0.2 < lagged["j_min"] - lagged["min_jerk"] < 0.6, lagged["min_jerk"]


def test_the_static_obstacle_stop_ends_at_d_beta():
    """The vehicle stops behind the static obstacle at the following distance d_beta = 2 m, a few
    centimetres short of it (the lag: the vehicle that brakes behind a plan at a_min cannot catch
    up); before the plan-state start, the lag-aware command and the limiter it stopped 0.40 (lp)
    and 0.52 m (nlp) short."""
    for formulation in ("lp", "nlp"):
        sim = run("onroad_stop", formulation)
        s, p = sim.summary, sim.problem
        assert s["end"] == "stopped" and s["final_v"] == 0.0
        assert p.d_beta - STOP_TOL <= s["final_gap_m"] <= p.d_beta + 0.01, (formulation, s["final_gap_m"])
        ideal = run("onroad_stop", formulation, lag=0.0).summary
        assert p.d_beta - STOP_TOL_NO_LAG <= ideal["final_gap_m"] <= p.d_beta + 0.01, (formulation, ideal["final_gap_m"])


def test_re_planning_from_the_plans_state_keeps_the_planner_feasible():
    """From the measured state, the lag puts the vehicle where the braking proofs refuse it (the
    NLP's plans brake at exactly a_min and j_min); from the last plan's own state the LP solves
    every cycle, and the NLP's stop fails in 12 of 68 cycles instead of 40."""
    for name in ONROAD:
        s = run(name, "lp").summary
        assert s["initial_state"] == "plan" and s["planner_failures"] == 0, (name, s["statuses"])
        assert s["plan_state_cycles"] >= s["cycles"] - 5  # the first cycle, and the last half metre
    plan = run("onroad_stop", "nlp").summary["planner_failures"]
    measured = run("onroad_stop", "nlp", initial_state="measured").summary["planner_failures"]
    assert plan <= 15 and measured >= 2 * plan, (plan, measured)
    # a vehicle further than replan_deviation from the plan is planned from where it is: with 0,
    # only while it cruises exactly at the plan's speed (21 of 70 cycles; 66 at 0.5 m/s)
    exact = run("onroad_stop", "lp", replan_deviation=0.0).summary["plan_state_cycles"]
    assert exact < run("onroad_stop", "lp").summary["plan_state_cycles"] - 30, exact


def test_plan_state_continues_the_plan():
    s = np.arange(0.0, 3.01, 0.25)
    a = np.minimum(0.0, -0.1 * (s - 0.5))  # braking harder along the plan
    v = np.sqrt(np.maximum(16.0 + 2.0 * np.concatenate([[0.0], np.cumsum(a[:-1] * 0.25)]), 0.0))
    plan = _Plan(10.0, s, v, a, 2.75, -0.5, 1.0, 1.0)
    assert plan.state_at(11.0) == pytest.approx((v[4], a[4]))  # on a grid point: the plan's own
    v_x, a_x = plan.state_at(11.1)
    assert a_x == pytest.approx(a[4] + 0.4 * (a[5] - a[4]))
    assert v_x**2 + 2.0 * a_x * 0.15 == pytest.approx(v[5] ** 2)  # held to the next point, it meets the plan
    assert plan.state_at(12.75) is None and plan.state_at(13.5) is None  # at its stop, past its end
    assert plan.feed_forward(10.125) == a[0] and plan.feed_forward(11.125) == pytest.approx(a[4])


def test_an_infeasible_cycle_can_fall_back_to_lp_soft():
    """on_failure="lp_soft": the closest profile is followed, its violations are in the trace."""
    sim = simulate(load_scenario("onroad_stop"), "nlp", initial_state="measured", on_failure="lp_soft",
                   duration=8.0, **FAST)
    s = sim.summary
    soft = [r for r in sim.rows if r["fallback"] == "lp_soft"]
    assert s["fallbacks"]["lp_soft"] == len(soft) > 0 and s["fallbacks"]["last_plan"] == 0
    assert all(r["status"] == "infeasible" and r["soft_v"] is not None for r in soft)
    assert max(r["soft_v"] for r in soft) == s["max_soft_violation"]["v"] > 0.01  # it had to exceed a limit
    assert all(r["soft_v"] is None for r in sim.rows if r["fallback"] != "lp_soft")
    assert s["collisions"] == 0 and s["on_failure"] == "lp_soft"


def test_several_obstacles_at_once():
    """The cut-in vehicle and a slower lead vehicle further ahead: both constrain the plan."""
    base = load_scenario("onroad_cutin")
    lead = Obstacle(s_in=30.0, t_in=0.0, t_out=60.0, v=1.0)
    two = base.replace(obstacles=base.obstacles + (lead,), name="cutin_and_lead")
    s = run(two, "lp", duration=30.0).summary
    assert s["collisions"] == 0
    gaps = s["obstacle_min_gaps_m"]
    assert len(gaps) == 2 and all(g is not None and g > 0 for g in gaps), gaps
    assert gaps[1] < base.d_beta + 0.5  # it closed up to the slow one: that one mattered too
    rows = run(two, "lp", duration=30.0).rows
    assert max(r["obstacles_seen"] for r in rows) == 2


def test_speed_noise_is_reproducible_from_the_seed():
    p = load_scenario("onroad_follow")
    kw = dict(FAST, duration=12.0, noise=0.3)
    a, b = simulate(p, "lp", seed=7, **kw), simulate(p, "lp", seed=7, **kw)
    assert [r["s"] for r in a.rows] == [r["s"] for r in b.rows] and a.summary["min_gap_m"] == b.summary["min_gap_m"]
    c = simulate(p, "lp", seed=8, **kw)
    exact = simulate(p, "lp", **{**kw, "noise": 0.0})
    assert [r["s"] for r in c.rows] != [r["s"] for r in a.rows]
    assert [r["s"] for r in exact.rows] != [r["s"] for r in a.rows]


def test_a_last_plan_that_runs_into_an_obstacle_as_seen_now_is_not_followed():
    s = np.arange(0.0, 30.25, 0.25)
    plan = _Plan(100.0, s, np.full(s.size, 4.0), np.zeros(s.size), None, -0.5, 1.0, 1.0)  # cruise at 4 m/s
    assert plan.keeps_clear(105.0, 4.0, (), 2.0)
    assert not plan.keeps_clear(105.0, 4.0, (Obstacle(s_in=10.0, t_in=0.0, t_out=60.0, v=0.0),), 2.0)
    assert plan.keeps_clear(105.0, 4.0, (Obstacle(s_in=10.0, t_in=0.0, t_out=60.0, v=5.0),), 2.0)
    assert not plan.keeps_clear(129.9, 4.0, (), 2.0)  # too little of it is left
    # with noisy speeds the plans trust wrong predictions; a stale one is dropped for braking
    s = run("onroad_follow", "lp", noise=0.3, seed=0).summary
    assert s["collisions"] == 0 and s["fallbacks"]["brake"] > 0, s["fallbacks"]
    # a lead that now looks slower than the last plan assumed: its state is not plannable, the
    # measured one sometimes is
    assert s["measured_retries"] > s["planner_failures"] > 0, s


def test_lp_re_plans_warm_where_its_solver_keeps_a_basis():
    assert run("onroad_cutin", "lp").summary["warm_start"] is True
    s = simulate(load_scenario("onroad_cutin"), "lp", solver="highs", duration=2.0, **FAST).summary
    assert s["warm_start"] is False and s["solver"] == "highs"


def test_trace_and_summary_files(tmp_path):
    sim = run("onroad_cutin", "lp")
    paths = sim.write(tmp_path / "out")
    with open(tmp_path / "out" / "trace.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert set(rows[0]) >= {"t", "s", "v", "a", "jerk", "gap", "solve_ms", "status"}
    assert list(rows[0]) == list(TRACE_COLUMNS) and len(rows) == sim.summary["cycles"]
    assert rows[0]["gap"] == "" and rows[-1]["gap"] != ""  # the vehicle cuts in at t = 3 s
    assert float(rows[1]["t"]) == pytest.approx(0.2)
    assert rows[0]["initial_state"] == "measured" and rows[1]["initial_state"] == "plan"  # no plan yet, then its own
    assert rows[1]["soft_v"] == ""  # no lp_soft fallback
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert set(summary) == set(SUMMARY_KEYS) and paths[1].name == "summary.json"
    assert {"collisions", "min_gap_m", "max_abs_jerk", "max_abs_a", "max_v_violation", "median_solve_ms",
            "max_solve_ms", "arrival_time_s", "scenario", "formulation", "solver", "cycles", "statuses"} <= set(summary)
    assert summary["statuses"] == sim.summary["statuses"] and summary["arrival_time_s"] > 0


# --------------------------------------------------------------------------- the command line
def test_cli_simulate_writes_its_files_and_exits_0(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "onroad_cutin", "--rate", "5", "--horizon", "30", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "collisions 0" in text and "trace.csv" in text and "\r" not in text  # no progress bar off a terminal
    assert (out / "trace.csv").is_file() and (out / "summary.json").is_file()


def test_cli_simulate_exits_3_on_a_collision_and_1_on_planner_failures(tmp_path, capsys):
    # a static obstacle 3 m ahead of a vehicle at 15 km/h: nothing can stop it in time
    text = (tmp_path / "wall.toml")
    text.write_text('name = "wall"\n[path]\nds = 0.25\npoints = 81\n[limits]\nv_max = 4.2\na_max = 1.0\n'
                    'a_min = -0.5\nj_max = 1.0\nj_min = -0.5\n[initial]\nv = 4.0\n'
                    '[[obstacles]]\ns_in = 3.0\nt_in = 0.0\nt_out = 100.0\nv = 0.0\n')
    assert main(["simulate", str(text), "--rate", "5", "--horizon", "15", "--out", str(tmp_path / "w")]) == 3
    summary = json.loads((tmp_path / "w" / "summary.json").read_text())
    assert summary["collisions"] == 1 and summary["min_gap_m"] < 0 and summary["fallbacks"]["no_plan"] > 0
    # Algorithm 1 as written: every plan runs into the cut-in vehicle (unsafe), so the vehicle
    # brakes at a_min from the first cycle; it stops in time, but the planner never recovered
    assert main(["simulate", "onroad_cutin", "--rate", "5", "--horizon", "30", "-o", "obstacle_model=paper"]) == 1
    assert "not recovered" in capsys.readouterr().out


@pytest.mark.parametrize("args, message", [
    (["--rate", "0"], "rate: must be"), (["--lag", "-0.1"], "lag: must be"), (["--seed", "-1"], "seed: must be"),
    (["--noise", "nan"], "noise: must be"), (["--horizon", "0.1"], "horizon: must be"),
    (["-o", "a_end=zero"], "a_end is always 'free'"), (["-f", "nope"], "unknown formulation"),
    (["--replan-deviation", "-1"], "replan_deviation: must be"), (["--preview", "inf"], "preview: must be"),
])
def test_cli_simulate_bad_input_is_one_line_and_exit_2(args, message, capsys):
    assert main(["simulate", "onroad_stop", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err


def test_simulate_rejects_bad_settings():
    p = load_scenario("onroad_stop")
    for kw in (dict(rate=float("inf")), dict(duration=-1.0), dict(dt=0.0), dict(seed=1.5), dict(speed_gain=-1.0),
               dict(initial_state="now"), dict(on_failure="lp"), dict(replan_deviation=-0.1), dict(preview=math.nan),
               dict(jerk_limit="yes")):
        with pytest.raises(SimulationError, match=next(iter(kw))):
            simulate(p, "lp", **kw)


def test_a_progress_bar_on_request(capsys):
    simulate(load_scenario("onroad_stop"), "lp", rate=5.0, horizon=30.0, duration=5.0, progress=True)
    assert "cycle" in capsys.readouterr().err
