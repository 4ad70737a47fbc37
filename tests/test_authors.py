"""The authors' committed result for `normal` reproduced, and the authors' obstacle-filter variant.

The data are the authors' ``result/optimization_result.csv`` (pflab-ut/jerk_optimal_velocity_planning,
commit e920383), kept in ``../shared/authors/`` beside the clone (see its README). Their values are
printed with 6 significant digits, so a value x is known to half a unit in its 6th digit,
``|x - printed| <= 5e-6 |x|``: columns that the code computes directly are compared with
``rtol=5e-6`` (``atol=5e-6`` for the zeros); times rebuilt from their *printed* velocities carry
that rounding twice (once in each velocity, once in the printed time): ``rtol=1e-5``.
"""

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from evaluation.authors import authors_arrival_times, authors_travel_time
from problems import Obstacle, Problem, jerk_filter_problem, load_scenario
from problems.obstacle_authors import authors_velocity_limit_filter

AUTHORS = Path(__file__).resolve().parents[1].parent / "shared" / "authors"
RESULT = AUTHORS / "normal_optimization_result.csv"
PRINTED = dict(rtol=5e-6, atol=5e-6)  # half a unit in the 6th significant digit
REBUILT = dict(rtol=1e-5, atol=0.0)  # from printed velocities, then printed itself


@pytest.fixture(scope="module")
def theirs():
    if not RESULT.is_file():
        pytest.skip(f"the authors' committed result is not there: {RESULT} (the shared/ folder beside the clone)")
    with RESULT.open(newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0] if k}


@pytest.fixture(scope="module")
def normal():
    return load_scenario("normal")


def road(n=300, v_max=3.0, obstacles=(), **kw):
    """A 0.1 m grid with the authors' limits."""
    return Problem.uniform(0.1, n, v_max=v_max, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8,
                           v0=kw.pop("v0", 0.5), obstacles=obstacles, **kw)


# ------------------------------------------------------------------ their committed run


def test_normal_is_their_problem(theirs, normal):
    np.testing.assert_array_equal(normal.v_limit, theirs["max_velocity"])
    np.testing.assert_allclose(normal.s, theirs["position"], **PRINTED)
    obs = np.loadtxt(AUTHORS / "normal_obs.csv", delimiter=",", skiprows=1)  # (t, s) at entry and exit
    (o,) = normal.obstacles
    assert (o.t_in, o.s_in, o.t_out, o.s_out) == (obs[0, 0], obs[0, 1], obs[1, 0], obs[1, 1])


def test_reference_times_along_the_road_limit_are_theirs(theirs, normal):
    """Without obstacles the variant's times are their max_time: t_{i+1} = t_i + ds / v_max,i."""
    r = authors_velocity_limit_filter(normal.replace(obstacles=()))
    np.testing.assert_allclose(r.t_ref, theirs["max_time"], **PRINTED)
    np.testing.assert_array_equal(r.v_hat, normal.v_limit)


def test_authors_obstacle_filter_reproduces_their_obs_filtered_limit_and_times(theirs, normal):
    r = authors_velocity_limit_filter(normal)
    np.testing.assert_allclose(r.v_hat, theirs["obs_filtered_velocity"], **PRINTED)
    assert np.isfinite(r.t_ref).all()  # defined everywhere on normal (their last point is the stop)
    np.testing.assert_allclose(r.t_ref, theirs["obs_filtered_time"], **PRINTED)
    (ev,) = r.events
    # positive intercept (y0 = 8 - 2 * 2 = 4 m): the extended line meets the reference at
    # t = 3.56 s > t_in, so the obstacle is taken as standing at s_in = 8 m before t_in = 2 s;
    # 5.1 m is the first point within d_alpha = 3 m of it, and v_alpha = (18 - 5) / (7 - 5/3)
    assert not ev.ignored and ev.stop_at is None
    assert ev.s_alpha == pytest.approx(5.0) and ev.t_alpha == pytest.approx(5.0 / 3.0)
    assert ev.v_alpha == pytest.approx(13.0 / (7.0 - 5.0 / 3.0))
    assert ev.v_beta == 2.0 and ev.s_beta == pytest.approx(12.4)


def test_jerk_filter_reproduces_their_jerk_filtered_limit(theirs, normal):
    """jerkplan's jerk filter, fed their obstacle-filtered limit or the variant's, gives theirs."""
    from_their_limit = jerk_filter_problem(normal, theirs["obs_filtered_velocity"])
    from_the_variant = jerk_filter_problem(normal, authors_velocity_limit_filter(normal).v_hat)
    for jf in (from_their_limit, from_the_variant):
        assert jf.feasible
        np.testing.assert_allclose(jf.v_f, theirs["jerk_filtered_velocity"], **PRINTED)
    # their jerk_filtered_time is the arrival-time convention applied to it
    np.testing.assert_allclose(authors_arrival_times(normal.s, from_the_variant.v_f), theirs["jerk_filtered_time"],
                               **PRINTED)


@pytest.mark.parametrize("method, travel", [("lp", 15.51), ("qp", 18.90), ("nc", 21.71)])
def test_their_arrival_times_follow_their_convention(theirs, method, travel):
    t = authors_arrival_times(theirs["position"], theirs[f"{method}_velocity"])
    np.testing.assert_allclose(t, theirs[f"{method}_time"], **REBUILT)
    assert round(authors_travel_time(theirs["position"], theirs[f"{method}_velocity"]), 2) == travel


def test_their_convention_is_not_the_exact_time(theirs):
    """The same LP profile takes 16.16 s with the exact segment times 2 ds / (v_i + v_i+1)."""
    s, v = theirs["position"], theirs["lp_velocity"]
    exact = float(np.sum(2.0 * np.diff(s) / (v[:-1] + v[1:])))
    assert round(exact, 2) == 16.16 and authors_travel_time(s, v) < exact - 0.6


# ------------------------------------------------------------------ their three methods, posed as their code does
# Tolerances on their LP and QP columns. Their values were solved by Gurobi with tolerances 1e-4
# and printed with 6 digits (<= 2.5e-5 m/s at 5 m/s). Measured on this LP (Gurobi 14 in their
# [b, a] form, test_gurobi_with_their_tolerances_lands_as_far_as_their_column): at 1e-6 Gurobi
# returns jerkplan's optimum (to 1e-13 m/s); at 1e-4 it returns points 2.7e-5 to 2.15e-4 m/s from
# it, and 4.9e-5 to 4.2e-4 m/s from their column, depending on the algorithm and on the order of
# the rows (so two answers at their tolerance differ by up to 4.2e-4 m/s). Their column is
# 2.09e-4 m/s from jerkplan's LP optimum (s = 12.5 m, the end of the braking ramp to v_obs = 2):
# as far as Gurobi's own answers at their tolerance. So speeds are known to about 2.2e-4 + 2.5e-5:
V_TOL = 3e-4  # m/s
# The acceleration a_i = (b_{i+1} - b_i) / (2 ds) turns a speed difference at one end of a segment
# into (2 v dv) / (2 ds) = 20 v dv: at s = 12.5 m (v = 2, next point on its ceiling) 2.09e-4 m/s
# becomes 4.18e-3 m/s^2, and Gurobi's answers at 1e-4 differ from the optimum by up to 4.3e-3 there.
A_TOL = 5e-3  # m/s^2, every point of the LP
A_TOL_SMOOTH = 1e-3  # m/s^2: the QP (its a is smoothed; measured 2.2e-4) and the LP except at s = 12.5 m


@pytest.fixture(scope="module")
def as_authors(normal):
    from evaluation.authors import solve_as_authors

    return {f: solve_as_authors(normal, f) for f in ("lp", "qp", "nlp")}


def test_the_preset_is_their_options():
    from evaluation.authors import AUTHORS_OPTIONS, authors_options

    for f, opts in AUTHORS_OPTIONS.items():
        assert opts["obstacle_model"] == "authors" and opts["objective"] == "normalized_ref" and opts["a_end"] == "zero"
    assert AUTHORS_OPTIONS["qp"]["w_smooth"] == 20.0 and AUTHORS_OPTIONS["nlp"]["init"] == "paper"
    o = authors_options("qp")
    o["w_smooth"] = 1.0  # a copy
    assert AUTHORS_OPTIONS["qp"]["w_smooth"] == 20.0
    with pytest.raises(ValueError, match="lp, qp, nlp"):
        authors_options("lp_soft")


def test_normalized_ref_divides_by_each_formulations_own_ceiling(normal, as_authors):
    """LP: the jerk-filtered limit; QP and NLP: the obstacle-filtered one; not the road limit."""
    from formulations import solve

    def w(v):
        return 1.0 / np.maximum(v, 0.1) ** 2

    lp, qp, nlp = as_authors["lp"], as_authors["qp"], as_authors["nlp"]
    assert lp.objective == pytest.approx(-np.dot(w(lp.v_f), lp.b), rel=1e-9)
    smooth = 20.0 * np.sum(np.diff(qp.a) ** 2 / normal.ds)
    assert qp.objective == pytest.approx(-np.dot(w(qp.v_hat), qp.b) + smooth, rel=1e-7)
    assert nlp.objective == pytest.approx(-np.dot(w(nlp.v_hat), nlp.b), rel=1e-9)
    soft = solve(normal, "lp_soft", obstacle_model="authors", objective="normalized_ref")
    slacks = soft.objective + np.dot(w(soft.v_f), soft.b)  # the rest is the slack penalty, 0 here
    assert abs(slacks) <= 1e-6 * abs(soft.objective)
    # "normalized" still divides by the road limit: another problem, another optimum
    road = solve(normal, "qp", obstacle_model="authors", objective="normalized", w_smooth=20.0)
    road_smooth = 20.0 * np.sum(np.diff(road.a) ** 2 / normal.ds)
    assert road.objective == pytest.approx(-np.dot(w(normal.v_limit), road.b) + road_smooth, rel=1e-7)
    assert np.abs(road.v - qp.v).max() > 0.1
    with pytest.raises(ValueError, match="v_ref"):
        from formulations.base import objective_weights

        objective_weights(normal, "normalized_ref")


def test_nlp_from_the_lp_compares_on_its_own_objective(normal, as_authors):
    """With normalized_ref the LP start's objective (weights 1/v_f^2) is not the NLP's: the NLP is
    not re-solved for being "worse than its start" when it is not, and ends at the same optimum."""
    from evaluation.authors import solve_as_authors

    r = solve_as_authors(normal, "nlp", init="lp")
    assert r.status == "solved" and "re-solved" not in r.message
    assert r.objective == pytest.approx(as_authors["nlp"].objective, rel=1e-9)
    start = -np.dot(1.0 / np.maximum(r.v_hat, 0.1) ** 2, as_authors["lp"].b)
    assert r.objective < start < r.extras["init_objective"] + 100.0  # the LP's own value is another number
    assert r.extras["init_objective"] == pytest.approx(as_authors["lp"].objective)


def test_lp_reproduces_their_lp_profile(theirs, as_authors):
    from evaluation.authors import solve_as_authors

    r = as_authors["lp"]
    assert r.status == "solved", r.message
    np.testing.assert_allclose(r.v_f, theirs["jerk_filtered_velocity"], **PRINTED)  # the same ceiling
    dv = np.abs(r.v - theirs["lp_velocity"])
    da = np.abs(r.a - theirs["lp_acceleration"])
    assert dv.max() <= V_TOL, (dv.max(), int(dv.argmax()))
    assert da.max() <= A_TOL, (da.max(), int(da.argmax()))
    assert np.flatnonzero(da > A_TOL_SMOOTH).tolist() == [125]  # s = 12.5 m (see A_TOL)
    # The LP's optimum is pinned by its ceiling v_f except on two ramps (to v_obs at 12.5 m, the
    # limit's step at 17 m), so the other objectives' optima are as close (sum_b 2.7e-4, normalized
    # 3.8e-4 m/s): the profile cannot tell them apart, the objective does. On theirs their point
    # scores within Gurobi's 1e-4 of the optimum (5.8e-5 better: 8e-5 m^2/s^2 over the ceiling);
    # it is 5.4e-4 worse than the optimum of -sum b / v_max^2 and 4.6e-3 worse than that of -sum b.
    b = theirs["lp_velocity"] ** 2
    weights = {"normalized_ref": 1.0 / np.maximum(r.v_f, 0.1) ** 2, "sum_b": np.ones(b.size),
               "normalized": 1.0 / np.maximum(r.problem.v_limit, 0.1) ** 2}
    assert abs(-weights["normalized_ref"] @ b - r.objective) <= 1e-4
    for other in ("normalized", "sum_b"):
        best = solve_as_authors(r.problem, "lp", objective=other).objective
        assert -weights[other] @ b - best > 5e-4, other
    # their exact jerk reaches +-0.8 and so does ours, within the limits (the LP's guarantee)
    assert r.metrics.max_jerk_violation <= 1e-9
    assert r.metrics.max_jerk == pytest.approx(0.8, abs=1e-6) and r.metrics.min_jerk == pytest.approx(-0.8, abs=1e-6)
    assert theirs["lp_jerk"].max() == pytest.approx(0.8, abs=1e-5)
    assert theirs["lp_jerk"].min() == pytest.approx(-0.8, abs=1e-5)


def test_qp_reproduces_their_qp_profile(theirs, as_authors):
    r = as_authors["qp"]
    assert r.status == "solved", r.message
    np.testing.assert_allclose(r.v_ceiling, theirs["obs_filtered_velocity"], **PRINTED)
    dv = np.abs(r.v - theirs["qp_velocity"])
    da = np.abs(r.a - theirs["qp_acceleration"])
    assert dv.max() <= V_TOL, (dv.max(), int(dv.argmax()))
    assert da.max() <= A_TOL_SMOOTH, (da.max(), int(da.argmax()))
    # no jerk constraint: their exact jerk stays within +0.57 / -0.63, and so does ours
    assert round(r.metrics.max_jerk, 2) == round(float(theirs["qp_jerk"].max()), 2) == 0.57
    assert round(r.metrics.min_jerk, 2) == round(float(theirs["qp_jerk"].min()), 2) == -0.63


@pytest.mark.parametrize("method, their_time, exact", [("lp", 15.51, 16.16), ("qp", 18.90, 20.29)])
def test_travel_times_in_their_convention_beside_the_exact_ones(theirs, as_authors, method, their_time, exact):
    r = as_authors[method]
    ours = authors_travel_time(r.s, r.v)
    assert round(ours, 2) == their_time
    assert abs(ours - theirs[f"{method}_time"][-1]) <= 1e-3  # their printed last time (15.514 / 18.9047)
    assert round(r.metrics.travel_time_s, 2) == exact  # the same profile, each segment timed exactly
    v = theirs[f"{method}_velocity"]
    assert round(float(np.sum(2.0 * np.diff(theirs["position"]) / (v[:-1] + v[1:]))), 2) == exact


def _nlp_point_objective(theirs, v_hat):
    from evaluation.authors import authors_objective

    return authors_objective(theirs["nc_velocity"] ** 2, v_hat)


def test_their_nlp_is_a_poor_point_17_percent_from_the_exact_optimum(theirs, normal, as_authors):
    """Their nc_* column is feasible, but on their own objective 16.7 % worse than the optimum Ipopt
    reaches from their start (b = obstacle-filtered limit squared, a = 0), from the LP's start, and
    from their point itself: a local solver does not stay there."""
    from formulations import FORMULATIONS
    from formulations.nlp import _ipopt_call

    opt = as_authors["nlp"]
    assert opt.status == "solved" and opt.extras["init"] == "paper", opt.message
    assert opt.metrics.max_jerk_violation <= 1e-6 and opt.metrics.max_v_violation <= 1e-9
    v_hat = opt.v_hat
    np.testing.assert_allclose(v_hat, theirs["obs_filtered_velocity"], **PRINTED)
    # their point is feasible for the same problem, to their printed digits
    v, a = theirs["nc_velocity"], theirs["nc_acceleration"]
    assert (v <= v_hat + 5e-6 * v_hat).all() and (np.abs(a) <= 1.0).all() and a[-1] == 0.0
    assert np.abs(np.diff(v**2) - 2.0 * a[:-1] * normal.ds).max() <= 1e-4
    assert np.abs(np.diff(a) * v[:-1] / normal.ds).max() <= 0.8 + 1e-5
    f_theirs = _nlp_point_objective(theirs, v_hat)
    gap = (f_theirs - opt.objective) / abs(opt.objective)
    assert 0.165 < gap < 0.169, (f_theirs, opt.objective, gap)  # 16.7 %
    # their travel time 21.71 s against the optimum's 14.98 s (their convention; exactly 23.95 / 15.54 s)
    assert round(authors_travel_time(theirs["position"], v), 2) == 21.71
    assert round(authors_travel_time(opt.s, opt.v), 2) == 14.98 and round(opt.metrics.travel_time_s, 2) == 15.54
    # Ipopt from their point itself moves to the same optimum
    nlp = FORMULATIONS["nlp"]
    spec = nlp.spec("ipopt")
    program, _ = nlp.compiled(normal.n, spec, None)
    pval, lbx, ubx, lbg, ubg = FORMULATIONS["nlp"].numbers(normal, v_hat, objective="normalized_ref")
    x0 = np.clip(np.concatenate([v, a]), lbx, ubx)
    out = _ipopt_call(program, spec, x0, pval, lbx, ubx, lbg, ubg, normal.n)
    assert out.status == "solved" and out.objective == pytest.approx(opt.objective, rel=1e-9), out.message
    np.testing.assert_allclose(out.x[:normal.n], opt.v, atol=1e-6)


@pytest.mark.slow
def test_slsqp_from_their_start_reaches_the_optimum(theirs, normal, as_authors):
    """NLOPT LD_SLSQP with their settings (xtol_rel 1e-5, constraint tolerance 1e-5, their start)
    on the correctly posed NLP (jerkplan's rows and CasADi's exact gradients) ends at Ipopt's
    optimum in about 10 evaluations, not at their point. About a minute here: NLOPT's dense SLSQP."""
    pytest.importorskip("nlopt", reason="nlopt is not installed: pip install -e '.[baselines]' (or pip install nlopt)")
    from evaluation.baselines import NloptSLSQP

    out = NloptSLSQP(normal.n).solve(
        normal, xtol_rel=1e-5, objective="normalized_ref", obstacle_model="authors", init="paper", constraint_tol=1e-5)
    status, objective, x, info = out.status, out.objective, out.x, out.extras
    assert status == "solved", (out.message, info)
    opt = as_authors["nlp"]
    assert abs(objective - opt.objective) <= 1e-6 * abs(opt.objective), (objective, opt.objective)
    n = normal.n
    np.testing.assert_allclose(x[2 * n:], opt.v, atol=1e-5)
    assert info["evaluations"] <= 25, info
    assert objective < _nlp_point_objective(theirs, opt.v_hat) - 0.15 * abs(opt.objective)


def test_gurobi_with_their_tolerances_lands_as_far_as_their_column(theirs, normal, as_authors):
    """The measurement behind V_TOL and A_TOL: their LP in their form ([b, a], the dynamics as rows)
    solved by Gurobi at their tolerances 1e-4 lands as far from the exact optimum as their column;
    at 1e-6 on it. Skipped without gurobipy (its size-limited licence holds this LP)."""
    gp = pytest.importorskip("gurobipy", reason="gurobipy is not installed: pip install -e '.[baselines]'")
    lp = as_authors["lp"]
    n, ds, vf = normal.n, normal.ds, np.asarray(lp.v_f)
    w = 1.0 / np.maximum(vf, 0.1) ** 2

    def gurobi(method, tol):
        env = gp.Env(empty=True)
        env.setParam("OutputFlag", 0)
        env.start()
        m = gp.Model(env=env)
        b = m.addMVar(n, lb=0.0, ub=vf**2)
        a = m.addMVar(n, lb=normal.a_min, ub=normal.a_max)
        m.setObjective(-(w @ b), gp.GRB.MINIMIZE)
        m.addConstr(b[0] == normal.v0**2)
        m.addConstr(a[0] == normal.a0)
        m.addConstr(a[n - 1] == 0.0)
        m.addConstr(b[1:] - b[:-1] - 2.0 * ds * a[:-1] == 0.0)
        jerk = (a[1:] - a[:-1]) * vf[:-1]  # their linearised jerk row, times ds
        m.addConstr(jerk <= normal.j_max[:-1] * ds)
        m.addConstr(jerk >= normal.j_min[:-1] * ds)
        for name in ("FeasibilityTol", "OptimalityTol"):
            m.setParam(name, tol)
        m.setParam("Method", method)
        try:
            m.optimize()
        except gp.GurobiError as exc:
            pytest.skip(f"Gurobi cannot solve it here: {exc}")
        assert m.Status == gp.GRB.OPTIMAL
        return np.sqrt(np.maximum(b.X, 0.0)), a.X

    spread = []
    for method in (0, 1, 2):  # primal simplex, dual simplex, barrier (deterministic, unlike concurrent)
        v, a = gurobi(method, 1e-6)
        assert np.abs(v - lp.v).max() <= 1e-9 and np.abs(a - lp.a).max() <= 1e-8
        v, a = gurobi(method, 1e-4)
        dv = np.abs(v - lp.v).max()
        assert dv <= V_TOL - 2.5e-5 and np.abs(a - lp.a).max() <= A_TOL  # printing aside, within V_TOL
        spread.append(dv)
    assert max(spread) > 2e-4  # measured 2.7e-5, 2.09e-4, 2.15e-4: as far as their column (2.09e-4)


# ------------------------------------------------------------------ the arrival-time convention


def test_arrival_times_by_hand():
    t = authors_arrival_times([0.0, 0.1, 0.3, 0.4, 0.5], [1.0, 0.5, 2.0, 0.0, 5e-7])
    np.testing.assert_allclose(t, [0.0, 0.2, 0.3, 0.4, 0.5])  # ds / v at the segment's end, 0.1 s at rest
    assert authors_arrival_times([0.0], [1.0]).tolist() == [0.0]
    with pytest.raises(ValueError):
        authors_arrival_times([0.0, 0.1], [1.0])


# ------------------------------------------------------------------ the variant on other input


def _check_result(p, r):
    n = p.n
    assert r.v_hat.shape == (n,) and r.t_ref.shape == (n,)
    assert len(r.events) == len(p.obstacles)
    assert not r.v_hat.flags.writeable and not r.t_ref.flags.writeable
    assert (r.v_hat >= 0).all() and (r.v_hat[1:] <= p.v_limit[1:] + 1e-12).all()
    assert r.v_hat[0] >= p.v0
    assert r.t_ref[0] == 0.0 and not np.isnan(r.t_ref).any()
    finite = np.isfinite(r.t_ref)
    assert (np.diff(r.t_ref[finite]) > 0).all()
    if not finite.all():  # inf only as a tail, after a stop for good
        first_inf = int(np.argmin(finite))
        assert not finite[first_inf:].any()
        assert r.v_hat[first_inf - 1] == 0.0 or first_inf == 1  # (the first point keeps v0)


def test_no_obstacle_keeps_the_road_limit_with_zeros_from_the_first_on():
    v_max = np.full(300, 3.0)
    v_max[150] = 0.0  # a stop line: their code stops there for good
    p = road(v_max=v_max)
    r = authors_velocity_limit_filter(p)
    _check_result(p, r)
    assert r.events == ()
    np.testing.assert_array_equal(r.v_hat[:150], 3.0)
    np.testing.assert_array_equal(r.v_hat[150:], 0.0)
    assert math.isfinite(r.t_ref[150]) and np.isinf(r.t_ref[151:]).all()
    np.testing.assert_allclose(r.t_ref[150], 15.0 / 3.0)


def test_zero_limits_everywhere_and_at_the_end():
    p = road(v_max=0.0, v0=0.0, obstacles=(Obstacle(8.0, 2.0, 7.0, 2.0),))
    r = authors_velocity_limit_filter(p)
    _check_result(p, r)
    assert (r.v_hat == 0).all() and r.events[0].ignored
    p = road(v_terminal=0.0, obstacles=(Obstacle(8.0, 2.0, 7.0, 2.0),))  # only the last point at 0
    r = authors_velocity_limit_filter(p)
    _check_result(p, r)
    assert r.v_hat[-1] == 0.0 and np.isfinite(r.t_ref).all()


def test_last_point_keeps_the_problems_own_limit():
    """Their code writes 0 at the last point always; the variant keeps the problem's limit there."""
    r = authors_velocity_limit_filter(road())
    assert r.v_hat[-1] == 3.0


def test_static_obstacle_stops_the_plan_for_good(scenarios):
    p = scenarios["stop"]  # static at 15 m (17 m less the margin) during 3-13 s
    r = authors_velocity_limit_filter(p)
    _check_result(p, r)
    (ev,) = r.events
    # the first point whose successor is within d_beta = 1 m of 15 m, and from there 0
    assert ev.stop_at == pytest.approx(14.0) and ev.v_beta == 0.0
    i = int(np.flatnonzero(np.isclose(p.s, 14.0))[0])
    assert (r.v_hat[i:] == 0).all() and (r.v_hat[:i] > 0).all()
    assert math.isfinite(r.t_ref[i]) and np.isinf(r.t_ref[i + 1:]).all()
    # a static obstacle counts from t = 0 (its line is extended back): the same at t_in = 8 s,
    # though the vehicle at the road limit would have passed 15 m by then
    late = p.replace(obstacles=(Obstacle(15.0, 8.0, 13.0, 0.0),))
    np.testing.assert_array_equal(authors_velocity_limit_filter(late).v_hat, r.v_hat)


@pytest.mark.parametrize("v", [0.0, 1.0])
def test_obstacle_at_the_start(v):
    p = road(obstacles=(Obstacle(0.5, 0.0, 5.0, v),))
    r = authors_velocity_limit_filter(p)
    _check_result(p, r)
    if v == 0.0:  # a stop from the first point, which keeps v0: the vehicle is already there
        assert r.v_hat[0] == p.v0 and (r.v_hat[1:] == 0).all()
    else:
        assert r.v_hat[0] == r.v_hat[1] == 1.0 and r.v_hat.max() == 3.0  # follow it, then the road


def test_obstacle_that_the_reference_never_reaches_is_ignored():
    p = road(obstacles=(Obstacle(25.0, 0.0, 1.0, 1.0), Obstacle(100.0, 0.0, 1.0, 1.0)))
    r = authors_velocity_limit_filter(p)
    _check_result(p, r)
    assert all(ev.ignored for ev in r.events)
    np.testing.assert_array_equal(r.v_hat, p.v_limit)


def test_obstacle_behind_the_reference_is_not_ignored():
    """Their rule: only an obstacle wholly ahead of the reference is ignored; one that enters at
    1 m at t = 5 s (the vehicle at 15 m) is taken as waiting at 1 m from t = 0 and slows the start."""
    p = road(obstacles=(Obstacle(1.0, 5.0, 8.0, 1.0),))
    r = authors_velocity_limit_filter(p)
    _check_result(p, r)
    assert not r.events[0].ignored
    assert r.v_hat[1] == 1.0


def test_two_obstacles_take_the_minimum_of_each_rule():
    a, b = Obstacle(8.0, 2.0, 7.0, 2.0), Obstacle(22.0, 0.0, 30.0, 0.0)
    p = road(v_max=np.r_[np.full(100, 3.0), np.full(100, 5.0), np.full(100, 4.0)], v_terminal=0.0,
             obstacles=(a, b))
    r = authors_velocity_limit_filter(p)
    _check_result(p, r)
    alone = [authors_velocity_limit_filter(p.replace(obstacles=(o,))) for o in (a, b)]
    np.testing.assert_array_equal(r.v_hat, np.minimum(alone[0].v_hat, alone[1].v_hat))
    assert r.events == (alone[0].events[0], alone[1].events[0])
    for one in alone:  # each segment is timed by the slowest rule
        assert (r.t_ref >= one.t_ref - 1e-12).all()
    assert r.events[1].stop_at == pytest.approx(21.0)
    # order does not matter; an obstacle that does not act changes nothing
    swapped = authors_velocity_limit_filter(p.replace(obstacles=(b, a)))
    np.testing.assert_array_equal(swapped.v_hat, r.v_hat)
    np.testing.assert_array_equal(swapped.t_ref, r.t_ref)
    extra = authors_velocity_limit_filter(p.replace(obstacles=(a, Obstacle(100.0, 0.0, 1.0, 1.0))))
    np.testing.assert_array_equal(extra.v_hat, alone[0].v_hat)
    np.testing.assert_array_equal(extra.t_ref, alone[0].t_ref)


@pytest.mark.parametrize("name", ["accelerate", "normal", "paper", "stop", "wait", "zero_maximum"])
def test_every_builtin_runs(name, scenarios):
    p = scenarios[name]
    _check_result(p, authors_velocity_limit_filter(p))
