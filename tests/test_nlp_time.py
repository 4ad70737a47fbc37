"""``nlp_time``: the exact NLP with arrival-time windows, against the obstacles and the filtered NLP."""

import math

import numpy as np
import pytest

from formulations import FORMULATIONS, solve
from formulations import nlp_time as nt
from problems import Problem
from problems.errors import ProblemError, UnknownNameError
from problems.problem import Obstacle

from .conftest import BUILTINS

TOL = 1e-6  # exact-constraint tolerance, as in test_formulations
GAP_TOL = 1e-6  # m: a yielded obstacle keeps d_beta up to this


def road(*obstacles, v0=0.5, ds=0.1, points=300, **kw):
    """The README's road: 30 m at up to 5 m/s."""
    return Problem.uniform(ds, points, v_max=5.0, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8, v0=v0,
                           obstacles=obstacles, name="road", **kw)


README = road(Obstacle(s_in=8.0, t_in=2.0, t_out=7.0, v=2.0))
# moving at 3 m/s: a slow car cutting in at 6 m (passed: yielding means crawling behind it to
# t = 20 s, and the vehicle cannot even stop behind it in time) and a blocked lane at 25 m until
# t = 12 s (it cannot be passed: it is there from t = 0)
PASS_A = Obstacle(s_in=6.0, t_in=2.5, t_out=20.0, v=0.5)
BLOCK_B = Obstacle(s_in=25.0, t_in=0.0, t_out=12.0, v=0.0)
# a car cutting in at 14 m at t = 4.5 s: the plan can pass it (that branch solves) but waiting
# for the block at 25 m anyway makes yielding to it cheaper
CUT_C = Obstacle(s_in=14.0, t_in=4.5, t_out=8.0, v=2.0)


def scenario(name, scenarios):
    return README if name == "readme" else scenarios[name]


@pytest.fixture(scope="module")
def results(scenarios):
    names = ["readme", *BUILTINS]
    return {name: (solve(scenario(name, scenarios), "nlp_time"), solve(scenario(name, scenarios), "nlp"))
            for name in names}


def assert_safe_and_exact(r):
    m = r.metrics
    assert r.status == "solved", r.message
    assert m.max_v_violation <= TOL and m.max_a_violation <= TOL and m.max_jerk_violation <= TOL, r.message
    assert m.max_dynamics_residual <= TOL
    d_beta = r.problem.d_beta
    assert r.extras["yield_margin_m"] == d_beta  # (the fallback to a smaller gap has its own test)
    for c, decision in zip(m.clearances, r.extras["branches"]):
        assert c.safe
        if c.ahead:
            assert c.min_gap_m >= 0.0
        if decision == "yield" and c.ahead:
            # the exact gap, minimised between grid points too, keeps the following distance
            assert c.min_gap_m >= d_beta - GAP_TOL, (c, d_beta)
        if decision == "pass":
            assert not c.ahead  # it entered behind the vehicle


# ------------------------------------------------------------------ the built-ins and the README example
@pytest.mark.parametrize("name", ["readme", *BUILTINS])
def test_solved_safe_and_within_the_exact_limits(name, results):
    r, _ = results[name]
    assert r.formulation == "nlp_time" and r.extras["nlps_solved"] >= 1
    assert len(r.extras["branches"]) == len(r.problem.obstacles)
    np.testing.assert_array_equal(r.v_ceiling, r.problem.v_limit)  # no velocity-limit filter
    assert_safe_and_exact(r)


@pytest.mark.parametrize("name", ["readme", *BUILTINS])
def test_the_filtered_nlp_plan_is_a_feasible_point_of_a_branch_and_never_better(name, results):
    r, filtered = results[name]
    p = r.problem
    assert filtered.status == "solved"
    # the branch the filtered plan fits: its own pass/yield pattern, in the variant that rests
    # where it rests (stop: it stops behind the static obstacle for good; zero_maximum: it
    # rests at the stop line)
    decisions = nt.decisions_of(p, filtered)
    statics = frozenset(k for k, (o, d) in enumerate(zip(p.obstacles, decisions)) if d == "yield" and o.v == 0)
    line = nt.first_stop_line(p)
    variants = {"moving": nt.branch_windows(p, decisions)}
    if line is not None:
        variants["rest at the stop line"] = nt.branch_windows(p, decisions, rest_at=line)
    if statics:
        variants["stop behind the obstacle"] = nt.branch_windows(p, decisions, statics)
    fits = [k for k, w in variants.items()
            if nt.window_violation(p, w, filtered.v, filtered.t, r.extras["dt_max"]) <= 1e-9]
    expected = {"stop": "stop behind the obstacle", "zero_maximum": "rest at the stop line"}.get(name, "moving")
    assert fits == [expected], {k: nt.window_violation(p, w, filtered.v, filtered.t, 10.0) for k, w in variants.items()}
    m = filtered.metrics  # and the limits, which the windows leave to the rows of both problems
    assert m.max_v_violation <= TOL and m.max_a_violation <= TOL and m.max_jerk_violation <= TOL
    # so the branch set's optimum is at least as good (up to the solvers' tolerance)
    assert r.objective <= filtered.objective + 1e-8 * abs(filtered.objective), (r.objective, filtered.objective)


def test_the_readme_example_yields_and_beats_the_filter(results):
    r, filtered = results["readme"]
    assert r.extras["branches"] == ("yield",)
    # passing is impossible: the obstacle enters at 8 m at t = 2 s, the vehicle starts at 0.5 m/s
    dropped = [e for e in r.extras["branch_log"] if e["branch"] == ("pass",)]
    assert dropped and all(e["status"] == "dropped" for e in dropped) and "no plan can be" in dropped[0]["reason"]
    assert r.objective < filtered.objective - 1000 and r.metrics.travel_time_s < filtered.metrics.travel_time_s


def test_a_static_obstacle_is_waited_for_and_then_passed(results):
    r, filtered = results["stop"]
    # the filter can only stop for good behind it; the time windows let the plan arrive after it left
    assert math.isinf(filtered.metrics.travel_time_s)
    assert math.isfinite(r.metrics.travel_time_s) and r.extras["stop_at_s"] is None
    obstacle = r.problem.obstacles[0]
    i = int(np.searchsorted(r.s, obstacle.s_in - r.problem.d_beta + 1e-9, side="right")) - 1
    assert r.t[i] >= obstacle.t_out - 1e-7 and r.s[-1] > obstacle.s_in


def test_wait_passes_the_obstacle_that_enters_behind(results):
    r, filtered = results["wait"]
    assert r.extras["branches"] == ("pass",)
    yielded = [e for e in r.extras["branch_log"] if e["branch"] == ("yield",) and e["status"] == "solved"]
    assert yielded and min(e["objective"] for e in yielded) > r.objective  # yielding was solved, and is worse


# ------------------------------------------------------------------ several obstacles, pass or yield
def test_passing_better_than_yielding():
    r = solve(road(Obstacle(s_in=5.0, t_in=4.0, t_out=12.0, v=1.0)), "nlp_time")
    assert_safe_and_exact(r)
    assert r.extras["branches"] == ("pass",)
    yielded = [e["objective"] for e in r.extras["branch_log"] if e["branch"] == ("yield",) and e["status"] == "solved"]
    assert yielded and min(yielded) > r.objective + 50  # a safe plan that yields exists, and is clearly worse


def test_two_obstacles_one_passed_one_yielded():
    r = solve(road(PASS_A, BLOCK_B, v0=3.0), "nlp_time")
    assert_safe_and_exact(r)
    assert r.extras["branches"] == ("pass", "yield")
    a, b = r.metrics.clearances
    assert not a.ahead and b.ahead and b.min_gap_m >= r.problem.d_beta - GAP_TOL
    # the branches that pass the block or yield to the slow car are dropped without a solve
    statuses = {e["branch"]: e["status"] for e in r.extras["branch_log"]}
    assert statuses[("pass", "pass")] == statuses[("yield", "yield")] == "dropped"
    filtered = solve(r.problem, "nlp")
    assert filtered.status == "solved" and r.objective < filtered.objective


def test_three_obstacles_passing_one_is_possible_but_not_better():
    r = solve(road(PASS_A, BLOCK_B, CUT_C, v0=3.0), "nlp_time")
    assert_safe_and_exact(r)
    assert r.extras["branches"] == ("pass", "yield", "yield")
    solved = {e["branch"]: e["objective"] for e in r.extras["branch_log"] if e["status"] == "solved"}
    # passing C is feasible (the vehicle can be at 14 m by t = 4.5 s), but then it must wait for
    # the block mid-road instead of before C: worse by the objective
    assert ("pass", "yield", "pass") in solved and solved[("pass", "yield", "pass")] > r.objective
    assert r.extras["nlps_solved"] == sum(e["ipopt"] for e in r.extras["branch_log"])


def test_beyond_max_branching_the_initial_plan_decides():
    p = road(PASS_A, BLOCK_B, CUT_C, v0=3.0)
    r = solve(p, "nlp_time", max_branching=2)
    assert_safe_and_exact(r)
    assert "max_branching = 2" in r.extras["heuristic"]
    filtered = solve(p, "nlp")
    assert r.extras["branches"] == nt.decisions_of(p, filtered)
    assert {e["branch"] for e in r.extras["branch_log"]} == {r.extras["branches"]}  # one branch, no search


def random_road(*obstacles, ds, points, v_max, v0, a0, v_terminal=None):
    return Problem.uniform(ds, points, v_max=v_max, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8, v0=v0, a0=a0,
                           obstacles=obstacles, v_terminal=v_terminal, name="random")


def test_a_window_that_ends_inside_a_segment_ends_there_exactly():
    # (from a random sweep) a slow car whose window ends at s_out - d_beta = 7.54 m, inside
    # [7.488, 7.68]: extending its line to 7.68 m asked the filtered plan, which keeps d_beta,
    # for 0.2 s more there; ended exactly, that plan is a feasible point of its branch again
    p = random_road(Obstacle(7.9, 0.95, 2.75, 0.356), Obstacle(32.1, 1.2, 6.47, 1.58), ds=0.192, points=190,
                    v_max=5.93, v0=2.03, a0=-0.3)
    r, filtered = solve(p, "nlp_time"), solve(p, "nlp")
    assert_safe_and_exact(r)
    decisions = nt.decisions_of(p, filtered)
    assert decisions == ("yield", "yield") and min(c.min_gap_m for c in filtered.metrics.clearances) >= p.d_beta
    w = nt.branch_windows(p, decisions)
    e = int(np.flatnonzero(np.isfinite(w.pass_l))[0])
    assert p.s[e] < 7.5408 < p.s[e + 1] and w.lb_t[e + 1] == pytest.approx(2.75)
    assert nt.window_violation(p, w, filtered.v, filtered.t, 10.0) <= 1e-9
    assert r.objective <= filtered.objective + 1e-8 * abs(filtered.objective)


def test_a_static_block_appearing_just_ahead_is_kept_d_beta_away_by_both():
    # (from a random sweep) a block appears at 8.76 m at 3.65 s as the vehicle nears it. The
    # safe model once let the filtered plan end 0.15 m from it (legal, gap >= 0, but closer than
    # d_beta, so no branch of nlp_time and possibly better); since it takes an obstacle ahead as
    # standing at s_in before t_in, it stops 2.33 m away, and nlp_time is better again
    p = random_road(Obstacle(8.76, 3.65, 6.51, 0.0), ds=0.109, points=102, v_max=2.9, v0=1.61, a0=0.08,
                    v_terminal=0.0)
    r, filtered = solve(p, "nlp_time"), solve(p, "nlp")
    assert_safe_and_exact(r)
    assert filtered.status == "solved" and filtered.metrics.clearances[0].min_gap_m >= p.d_beta
    assert r.objective <= filtered.objective


def test_when_no_branch_can_keep_d_beta_the_yields_keep_the_verdicts_gap():
    # (from a random sweep) two cars cut in 0.8 and 1.15 m ahead within 0.8 s: no plan stays
    # d_beta = 1 m behind them, nor passes them; the filtered plan is safe (gap >= 0) anyway
    p = random_road(Obstacle(0.8, 0.075, 7.06, 1.42), Obstacle(1.15, 0.72, 5.25, 2.44), ds=0.065, points=60,
                    v_max=3.95, v0=0.57, a0=-0.27, v_terminal=0.0)
    r, filtered = solve(p, "nlp_time"), solve(p, "nlp")
    assert r.extras["yield_margin_m"] == nt.MIN_YIELD_GAP
    assert r.status == "solved" and r.metrics.safe and "no branch keeps d_beta" in r.message
    assert all(e["status"] == "dropped" for e in r.extras["branch_log"] if e["margin_m"] == p.d_beta)
    assert min(c.min_gap_m for c in r.metrics.clearances) >= nt.MIN_YIELD_GAP - GAP_TOL
    assert r.objective <= filtered.objective + 1e-8 * abs(filtered.objective)


def test_a_wait_too_long_to_creep_ends_in_a_stop_behind_a_static_obstacle(scenarios):
    p = scenarios["stop"].replace(obstacles=(Obstacle(s_in=15.0, t_in=3.0, t_out=5000.0, v=0.0),))
    r = solve(p, "nlp_time")
    assert_safe_and_exact(r)
    # 140 segments of at most dt_max = 10 s cannot reach 14 m after 5000 s: the filter's stop
    assert r.extras["stop_at_s"] == pytest.approx(14.0)
    assert np.all(r.v[r.s >= 14.0 - 1e-9] == 0.0) and math.isinf(r.metrics.travel_time_s)
    late = [e for e in r.extras["branch_log"] if e["branch"] == ("yield",) and e["stop_at_s"] is None]
    assert late and late[0]["status"] == "dropped"


def test_yield_keeps_the_following_distance_on_a_coarse_grid_too():
    # ds = 0.5 m: the gap is measured exactly between grid points, where segments are long
    p = road(Obstacle(s_in=8.0, t_in=2.0, t_out=9.0, v=1.0), ds=0.5, points=61)
    r = solve(p, "nlp_time")
    assert_safe_and_exact(r)
    assert r.extras["branches"] == ("yield",)


# ------------------------------------------------------------------ the windows' mathematics
def test_a_segment_covers_its_first_theta_of_length_in_sqrt_bounded_time():
    def fraction(theta, v0, v1):  # time to theta * ds over the segment's time, constant acceleration
        v_mid = np.sqrt((1 - theta) * v0**2 + theta * v1**2)  # v^2 is linear in s
        return theta * (v0 + v1) / (v0 + v_mid)

    rng = np.random.default_rng(7)
    theta = rng.uniform(0.0, 1.0, 20000)
    v0, v1 = rng.uniform(0.0, 5.0, (2, 20000))
    f = fraction(theta, v0, v1)
    assert np.all(f <= np.sqrt(theta) + 1e-12)  # the pass row
    assert np.all(f >= 1 - np.sqrt(1 - theta) - 1e-12)  # the end of a yield window
    # both bounds are attained: from rest, and braking to rest
    from_rest, to_rest = fraction(theta, 0.0, v1 + 0.1), fraction(theta, v0 + 0.1, 0.0)
    np.testing.assert_allclose(from_rest, np.sqrt(theta), rtol=1e-12)
    np.testing.assert_allclose(to_rest, 1 - np.sqrt(1 - theta), rtol=1e-9, atol=1e-15)


def test_grid_bounds_and_the_tangent_row_keep_a_yield_window_between_grid_points():
    # one segment [0, ds] of constant acceleration from v_k to v_k1, entered at T_k, against the
    # window T(s) >= Lam(s) = t_a + s / v_obs; T(s) exactly at 400 points inside
    rng = np.random.default_rng(11)
    m = 40000
    ds = rng.uniform(0.05, 1.0, m)
    v_k, v_k1, v_obs = rng.uniform(0.05, 5.0, (3, m))
    t_k = rng.uniform(0.0, 10.0, m)
    dt = 2 * ds / (v_k + v_k1)
    # the latest obstacle line the end points allow, pushed up to 30 % of a segment further
    t_a = np.minimum(t_k, t_k + dt - ds / v_obs) + rng.uniform(-0.3, 0.0, m) * dt
    frac = np.linspace(0.0, 1.0, 400)[:, None]
    s = frac * ds
    v = np.sqrt(v_k**2 + (v_k1**2 - v_k**2) * frac)
    slack = t_k + 2 * s / (v_k + v) - (t_a + s / v_obs)  # T(s) - Lam(s)
    ends = (slack[0] >= 0) & (slack[-1] >= 0)
    tangent = v_k * (t_a + ds / v_obs - t_k) <= ds
    inside = slack.min(axis=0) >= -1e-12
    assert np.all(inside[ends & tangent])  # the rows of nlp_time suffice
    dips = ends & ~inside
    assert dips.sum() > 100 and np.all(~tangent[dips])  # the end points alone do not; the row catches every dip
    assert np.all(v_k1[dips] < v_k[dips])  # and they happen where the vehicle brakes (T convex)


def test_arrival_envelopes_bound_every_plan(results):
    for name, (r, filtered) in results.items():
        earliest, latest = nt.arrival_envelopes(r.problem, r.extras["dt_max"])
        for plan in (r, filtered):
            t = plan.t
            finite = np.isfinite(t)
            assert np.all(t[finite] >= earliest[finite] - 1e-9), name
        t = r.t
        finite = np.isfinite(t)  # nlp_time's segments are bounded by dt_max: its latest times hold
        assert np.all(t[finite] <= latest[finite] + 1e-9), name


def test_without_obstacles_it_is_the_exact_nlp_and_solves_nothing_more():
    p = road(v_terminal=0.0)
    r, filtered = solve(p, "nlp_time"), solve(p, "nlp")
    assert r.status == "solved" and r.extras["branches"] == () and r.extras["nlps_solved"] == 0
    assert r.objective == filtered.objective and np.array_equal(r.v, filtered.v)
    # solved again from the same plan, the branch gives the same optimum: nothing was skipped
    again = solve(p, "nlp_time", init="wait")
    assert again.extras["nlps_solved"] == 1
    assert again.objective == pytest.approx(r.objective, rel=1e-8)


# ------------------------------------------------------------------ options and failures
def test_registered_without_the_filter():
    f = FORMULATIONS["nlp_time"]
    assert f.uses_obstacle_filter is False and f.default_solver == "ipopt"


@pytest.mark.parametrize("options, error, needle", [
    ({"init": "paper"}, UnknownNameError, "init 'paper' is unknown"),
    ({"dt_max": 0.0}, ProblemError, "dt_max"),
    ({"dt_max": "10"}, ProblemError, "dt_max"),
    ({"max_branching": 2.5}, ProblemError, "max_branching"),
    ({"max_branching": True}, ProblemError, "max_branching"),
    ({"max_branching": 9}, ProblemError, "max_branching"),
    ({"w_smooth": 1.0}, UnknownNameError, "has no option 'w_smooth'"),
])
def test_bad_options_are_one_line_errors(options, error, needle):
    with pytest.raises(error) as e:
        solve(README, "nlp_time", **options)
    assert needle in str(e.value) and "\n" not in str(e.value)


def test_init_options_start_from_the_lp_or_from_nothing():
    lp_start = solve(README, "nlp_time", init="lp")
    no_start = solve(README, "nlp_time", init="wait")
    for r in (lp_start, no_start):
        assert_safe_and_exact(r)
    assert lp_start.extras["init_plan"] == "lp" and "init_plan" not in no_start.extras
    assert {e["start"] for e in lp_start.extras["branch_log"] if e["ipopt"]} == {"lp", "wait"}
    assert lp_start.total_time > lp_start.solve_time  # the LP's time is part of the answer


def test_solver_failure_is_a_status_not_an_exception():
    r = solve(README, "nlp_time", init="wait", solver_options={"ipopt": {"max_iter": 2}})
    assert r.status == "failed" and "no safe plan" in r.message and "Maximum_Iterations" in r.message
    assert r.extras["branches"] is None and r.extras["nlps_solved"] >= 1
    # with the filtered plan, a feasible point of its branch, that plan is the answer
    kept = solve(README, "nlp_time", solver_options={"ipopt": {"max_iter": 2}})
    filtered = solve(README, "nlp")
    assert kept.status == "solved" and kept.extras["start"] == "nlp (as it is)"
    assert kept.objective == filtered.objective and np.array_equal(kept.v, filtered.v)


def test_a_problem_that_cannot_brake_in_time_is_infeasible_without_a_solve():
    p = road(v0=3.0).replace(v_max=np.where(np.arange(300) * 0.1 < 1.0, 5.0, 0.5))
    r = solve(p, "nlp_time")
    assert r.status == "infeasible" and r.message.startswith("pre-check") and r.extras["nlps_solved"] == 0


# ------------------------------------------------------------------ the README's table
def test_the_filter_cost_table(capsys):
    from evaluation.filter_cost import main

    main(["wait", "readme"])
    lines = capsys.readouterr().out.strip().splitlines()
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    rows = {r[0]: dict(zip(header, r)) for r in ([c.strip() for c in line.strip("|").split("|")] for line in lines[2:])}
    assert set(rows) == {"wait", "readme example"}
    assert rows["wait"]["filter's cost (nlp)"] == "0.0 %" and rows["wait"]["branch"] == "pass"
    cost = float(rows["readme example"]["filter's cost (nlp)"].rstrip(" %"))
    assert cost > 10 and rows["readme example"]["branch"] == "yield"
