"""The three formulations on the exact constraints, against each other and known answers."""

import math

import numpy as np
import pytest

from formulations import FORMULATIONS, SOLVERS, solve
from problems import UnknownNameError

from .conftest import BUILTINS, straight_road

TOL = 1e-6  # exact-constraint tolerance: far above solver round-off (1e-9), far below any physical effect


def assert_exactly_feasible(r, what):
    m = r.metrics
    assert r.status == "solved", f"{what}: {r.status} {r.message}"
    assert m.max_v_violation <= TOL, f"{what}: speed limit violated by {m.max_v_violation}"
    assert m.max_a_violation <= TOL, f"{what}: acceleration limit violated by {m.max_a_violation}"
    assert m.max_jerk_violation <= TOL, f"{what}: exact jerk limit violated by {m.max_jerk_violation}"
    assert m.max_dynamics_residual <= TOL, f"{what}: db/ds = 2a violated by {m.max_dynamics_residual}"


@pytest.fixture(scope="module")
def solved(scenarios):
    return {(name, f): solve(scenarios[name], f) for name in BUILTINS for f in ("lp", "qp", "nlp")}


@pytest.mark.parametrize("name", BUILTINS)
def test_lp_and_nlp_satisfy_the_exact_constraints(name, solved):
    assert_exactly_feasible(solved[name, "lp"], f"{name}/lp")
    assert_exactly_feasible(solved[name, "nlp"], f"{name}/nlp")


@pytest.mark.parametrize("name", BUILTINS)
def test_nlp_from_the_lp_is_at_least_as_good_as_the_lp(name, solved):
    lp, nlp = solved[name, "lp"], solved[name, "nlp"]
    assert nlp.extras["init"] == "lp"
    # the LP's feasible set lies inside the NLP's: its optimum can only improve
    assert nlp.objective <= lp.objective + 1e-6 * abs(lp.objective), (nlp.objective, lp.objective)


@pytest.mark.parametrize("name", BUILTINS)
def test_qp_respects_speed_and_acceleration(name, solved):
    r = solved[name, "qp"]
    assert r.status == "solved"
    assert r.metrics.max_v_violation <= TOL and r.metrics.max_a_violation <= TOL


def test_lp_jerk_reaches_the_limits_and_beats_the_qp_on_the_paper_scenario(solved):
    lp, qp = solved["paper", "lp"], solved["paper", "qp"]
    # the paper's observation: the LP uses the jerk limits, the pseudo-jerk QP does not
    assert lp.metrics.max_jerk == pytest.approx(0.8, abs=1e-6)
    assert lp.metrics.min_jerk == pytest.approx(-0.8, abs=1e-6)
    assert qp.metrics.max_jerk < 0.8 and qp.metrics.travel_time_s > lp.metrics.travel_time_s


def test_lp_objective_is_minus_sum_b(solved):
    r = solved["paper", "lp"]
    assert r.objective == pytest.approx(-np.sum(r.b), rel=1e-9)


def test_long_straight_road_reaches_and_holds_the_limit():
    p = straight_road(v_max=5.0, length=120.0, ds=0.25)
    for f in ("lp", "nlp"):
        r = solve(p, f)
        assert_exactly_feasible(r, f)
        reached = np.flatnonzero(r.v >= 5.0 - 1e-6)
        assert reached.size, f"{f} never reaches the limit"
        k = reached[0]
        # a jerk-limited launch from 0.5 m/s to 5 m/s at a <= 1, j <= 0.8 needs about 14 m
        assert 10.0 < p.s[k] < 25.0, p.s[k]
        # then it holds the limit to the end (no terminal condition)
        np.testing.assert_allclose(r.v[k:], 5.0, atol=1e-6, err_msg=f"{f} does not hold the limit")


def test_lp_launch_matches_the_time_optimal_jerk_limited_profile():
    # Independent reference: integrate the time-optimal S-curve (j_max until a_max, coast at
    # a_max, -j_max so that a reaches 0 exactly at v_max) on a fine time grid.
    v0, vmax, amax, j = 0.5, 5.0, 1.0, 0.8
    dt = 1e-4
    s_ref, v_ref = [0.0], [v0]
    v, a, s = v0, 0.0, 0.0
    while v < vmax - 1e-9:
        if v + a * a / (2 * j) >= vmax:  # time to ramp a down to 0
            jj = -j
        elif a < amax:
            jj = j
        else:
            jj = 0.0
        a_new = min(a + jj * dt, amax)
        v += a * dt + 0.5 * jj * dt * dt
        s += v * dt
        a = max(a_new, 0.0)
        s_ref.append(s)
        v_ref.append(min(v, vmax))
    p = straight_road(v_max=vmax, length=40.0, ds=0.05, v0=v0)
    r = solve(p, "lp")
    sel = p.s < s_ref[-1]
    # the discrete jerk row uses the left-point speed: O(ds) slower than the continuous optimum
    np.testing.assert_allclose(r.v[sel], np.interp(p.s[sel], s_ref, v_ref), atol=0.05)


@pytest.mark.parametrize("formulation", ["lp", "qp"])
def test_every_accepted_solver_finds_the_same_optimum(formulation, scenarios):
    p = scenarios["paper"]
    f = FORMULATIONS[formulation]
    results = {s: solve(p, formulation, solver=s) for s in f.solvers if SOLVERS[s].available()}
    ref = results[f.default_solver]
    assert ref.solved, ref.message
    assert sum(r.solved for r in results.values()) >= 3
    for name, r in results.items():
        # OSQP (first order) may stop at "solved inaccurate": an honest failure, never a wrong answer
        if name == "osqp" and r.status == "failed":
            assert "inaccurate" in r.message or "max_iter" in r.message.lower(), r.message
            continue
        assert r.status == "solved", (name, r.message)
        assert r.objective == pytest.approx(ref.objective, rel=1e-5), name
        np.testing.assert_allclose(r.v, ref.v, atol=2e-3, err_msg=f"{formulation}: {name} vs {ref.solver}")


def test_formulations_are_compiled_once_per_grid_size(scenarios):
    p = scenarios["normal"]
    first = solve(p.replace(s=p.s * 1.0 + 0.0, v0=0.6), "lp", solver="clp")
    again = solve(p.replace(v0=0.4), "lp", solver="clp")
    assert again.build_time == 0.0 and again.status == "solved"
    assert first.build_time >= 0.0
    assert again.b[0] == pytest.approx(0.16)


def test_paper_initial_guess_is_an_option(scenarios):
    r = solve(scenarios["paper"], "nlp", init="paper")
    assert r.extras["init"] == "paper"
    assert_exactly_feasible(r, "nlp/paper-init")


def test_normalized_objective_option(scenarios):
    p = scenarios["paper"]
    r = solve(p, "lp", objective="normalized")
    w = 1 / np.maximum(p.v_limit, 0.1) ** 2
    assert r.objective == pytest.approx(-np.dot(w, r.b), rel=1e-9)
    assert_exactly_feasible(r, "lp/normalized")


def test_w_smooth_trades_smoothness_for_speed(scenarios):
    p = scenarios["paper"]
    smooth, sharp = solve(p, "qp", w_smooth=500.0), solve(p, "qp", w_smooth=5.0)
    assert sharp.metrics.travel_time_s < smooth.metrics.travel_time_s
    assert np.nanmax(np.abs(np.diff(sharp.a))) > np.nanmax(np.abs(np.diff(smooth.a)))


def test_unknown_names_are_rejected_with_the_valid_ones(scenarios):
    p = scenarios["paper"]
    with pytest.raises(UnknownNameError, match="choose one of lp, qp, nlp"):
        solve(p, "milp")
    with pytest.raises(UnknownNameError, match="highs"):
        solve(p, "lp", solver="osqp")
    with pytest.raises(UnknownNameError, match="w_smooth"):
        solve(p, "lp", w_smooth=3)


# --------------------------------------------------------------------------- standstill
def test_start_from_rest_with_zero_acceleration_never_reports_a_finite_time():
    # b_1 = b_0 + 2 a_0 ds = 0: the model keeps the vehicle at rest over the first segment.
    p = straight_road(v_max=3.0, length=30.0, ds=0.1, v0=0.0, a0=0.0)
    r = solve(p, "lp")
    assert r.status == "solved"
    assert r.v[1] == 0.0
    assert math.isinf(r.metrics.travel_time_s) and r.metrics.stalled_at_s == 0.0
    # a_1 jumps at rest: the jerk row vanishes there, so the jerk is reported as undefined
    assert r.a[1] > 0 and np.isnan(r.jerk[0]) and r.metrics.standstill_accel_jumps >= 1
    assert r.summary()["travel_time_s"] is None or math.isinf(r.summary()["travel_time_s"])


def test_start_from_rest_with_positive_acceleration_is_finite():
    p = straight_road(v_max=3.0, length=30.0, ds=0.1, v0=0.0, a0=0.5)
    r = solve(p, "lp")
    assert_exactly_feasible(r, "rest start")
    assert math.isfinite(r.metrics.travel_time_s) and r.metrics.stalled_at_s is None
    # first segment from rest at constant acceleration a0: t = sqrt(2 ds / a0)
    assert r.t[1] == pytest.approx(math.sqrt(2 * 0.1 / 0.5), rel=1e-9)


def test_a_stop_at_the_end_takes_finite_time(scenarios):
    r = solve(scenarios["paper"], "lp")
    assert r.v[-1] == 0.0 and math.isfinite(r.metrics.travel_time_s)
    assert np.isnan(r.jerk[-1])  # no segment after the last point


def test_waiting_for_a_static_obstacle_is_an_infinite_time(scenarios):
    r = solve(scenarios["stop"], "lp")
    assert r.status == "solved"
    assert math.isinf(r.metrics.travel_time_s)
    assert r.metrics.stalled_at_s < scenarios["stop"].obstacles[0].s_in
    assert r.metrics.min_obstacle_gap_m[0] > 0


def test_moving_time_excludes_only_the_wait(scenarios):
    paper = solve(scenarios["paper"], "lp").metrics
    assert paper.moving_time_s == pytest.approx(paper.travel_time_s, rel=1e-12)
    r = solve(scenarios["zero_maximum"], "lp")
    m = r.metrics
    assert math.isinf(m.travel_time_s) and m.stalled_at_s == 15.0
    k = int(np.flatnonzero(r.s == 15.0)[0])
    assert r.v[k] == 0.0 and r.v[k + 1] == 0.0  # it rests over [s_150, s_151]
    vsum = r.v[:-1] + r.v[1:]
    rest = vsum == 0  # the stop line, and the final wait for the static obstacle at 18 m
    assert rest[k] and not rest[k + 1]
    seg = np.where(rest, 0.0, 2 * np.diff(r.s) / np.where(rest, 1.0, vsum))
    assert m.moving_time_s == pytest.approx(np.sum(seg), rel=1e-12)
    assert 10.0 < m.moving_time_s < 20.0
