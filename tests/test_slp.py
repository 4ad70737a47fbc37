"""``slp``: the exact NLP by sequential conservative LPs (tangent rows of 1/sqrt(b))."""

from __future__ import annotations

import numpy as np
import pytest

from formulations import solve
from formulations.lp import accel_of_b
from formulations.slp import exact_jerk_excess
from problems.metrics import measure
from problems.errors import ProblemError
from problems.problem import Obstacle, Problem, piecewise
from problems.scenario import builtin_scenarios, load_scenario

#: Exact-model feasibility of every iterate (m/s^3, m/s^2, m/s): the LP solvers' row tolerance is
#: 1e-9 on the pseudo-jerk and the tangent rows hold with slack, so the vertices land within ~1e-10
#: (measured: at most 9e-11 m/s^3 on the built-ins); 1e-9 is the issue's bar.
EXACT = 1e-9
#: Objective gap to Ipopt's optimum: the issue's target is 0.1 %; measured ~3e-10 relative, so 1e-6
#: still fails loudly on a real regression (one missing Newton step leaves ~3e-6 on `normal`).
GAP = 1e-6
BUILTINS = sorted(builtin_scenarios())


def _iterates_feasible(problem, result):
    """Every accepted iterate, measured on the exact model by problems.metrics."""
    worst = 0.0
    for b in result.extras["iterates_b"]:
        a = accel_of_b(problem, b, "zero")
        a[0] = problem.a0
        _, m = measure(problem, b, a)
        worst = max(worst, m.max_jerk_violation, m.max_a_violation, m.max_v_violation)
        assert m.max_dynamics_residual <= 1e-9
        # the formulation's own check agrees with the metrics
        assert exact_jerk_excess(problem, b, a) == pytest.approx(m.max_jerk_violation, abs=1e-15)
    return worst


@pytest.mark.parametrize("name", BUILTINS)
def test_builtins_every_iterate_exact_feasible_and_ipopts_optimum(name):
    p = load_scenario(name)
    r = solve(p, "slp")
    assert r.status == "solved", r.message
    assert _iterates_feasible(p, r) <= EXACT
    # ceiling: the NLP's obstacle-filtered limit, met exactly
    assert np.all(r.v <= r.v_ceiling + 1e-12)
    lp, nlp = solve(p, "lp"), solve(p, "nlp")
    assert lp.solved and nlp.solved
    objs = r.extras["objectives"]
    # monotone (each iterate is feasible for the next LP) and never worse than the filtered LP
    assert all(b <= a + 1e-9 * abs(a) for a, b in zip(objs, objs[1:]))
    assert r.objective <= lp.objective + 1e-9 * abs(lp.objective)
    assert objs[0] == pytest.approx(lp.objective, rel=1e-9)  # LP 0 is the filtered LP
    assert abs(r.objective - nlp.objective) <= GAP * abs(nlp.objective)
    assert r.extras["converged"] and r.extras["iterations"] >= 1


def test_strictly_better_than_the_filtered_lp_where_its_ceiling_binds():
    """On `normal` the jerk filter's ceiling costs the LP 6 %: the sequence recovers it."""
    r = solve(load_scenario("normal"), "slp")
    assert r.extras["improvement"] > 0.05


def _random_problem(rng: np.random.Generator) -> Problem:
    n = int(rng.integers(20, 90))
    steps = rng.uniform(0.05, 1.0, n - 1) if rng.random() < 0.5 else np.full(n - 1, rng.choice([0.1, 0.25, 0.5]))
    s = np.concatenate([[0.0], np.cumsum(steps)])
    base = float(rng.uniform(1.0, 15.0))
    zones = []
    for _ in range(int(rng.integers(0, 3))):
        begin = float(rng.uniform(0.0, s[-1]))
        end = begin + float(rng.uniform(0.5, max(s[-1] / 3, 1.0)))
        zones.append((begin, end, 0.0 if rng.random() < 0.25 else float(rng.uniform(0.3, base))))
    v_max = piecewise(s, base, zones)
    a_lim, j_lim = rng.uniform(0.3, 2.0, 2), rng.uniform(0.3, 2.0, 2)
    v0 = float(rng.uniform(0.0, v_max[0]))
    a0 = float(rng.uniform(-0.5, 0.5) * min(a_lim))
    obstacles = ()
    if rng.random() < 0.3:
        obstacles = (Obstacle(s_in=float(rng.uniform(0.3, 0.8) * s[-1]), t_in=float(rng.uniform(0.5, 4.0)),
                              t_out=float(rng.uniform(5.0, 12.0)), v=float(rng.uniform(0.0, 3.0))),)
    return Problem(s=s, v_max=v_max, a_min=-a_lim[0], a_max=a_lim[1], j_min=-j_lim[0], j_max=j_lim[1], v0=v0,
                   a0=a0, obstacles=obstacles, d_alpha=2.0, d_beta=1.0)


def test_random_problems_iterates_exact_feasible_never_worse_than_lp():
    rng = np.random.default_rng(14)
    solved = 0
    for _ in range(40):
        p = _random_problem(rng)
        r, lp = solve(p, "slp"), solve(p, "lp")
        if lp.status == "solved":
            # the filtered LP's point is LP 0's: whenever it exists the sequence has a start
            assert r.status == "solved", r.message
        if r.status != "solved":
            assert r.status in ("infeasible", "failed", "unsafe"), r.status
            continue
        solved += 1
        assert _iterates_feasible(p, r) <= EXACT
        if lp.status == "solved":
            assert r.objective <= lp.objective + 1e-9 * abs(lp.objective)
    assert solved >= 20  # the generator mostly makes feasible problems: the loop tests something


def test_random_problems_reach_ipopts_objective():
    """Where Ipopt solves from the LP start, the sequence ends at its objective or better (Ipopt
    is local too) within 0.1 %."""
    rng = np.random.default_rng(7)
    compared = 0
    for _ in range(15):
        p = _random_problem(rng)
        r, nlp = solve(p, "slp"), solve(p, "nlp")
        if r.solved and nlp.solved:
            compared += 1
            assert r.objective <= nlp.objective + 1e-3 * abs(nlp.objective)
    assert compared >= 8


def test_infeasible_problem_is_infeasible():
    """From 5 m/s with the path ending at rest 3 m ahead no braking within |a| <= 1 can stop
    (v0^2 / (2 |a_min|) = 12.5 m): the braking envelope proves it, whatever the linearisation."""
    p = Problem.uniform(0.1, 31, v_max=[5.0] * 30 + [0.0], a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8, v0=5.0)
    r = solve(p, "slp")
    assert r.status == "infeasible", r.message
    assert solve(p, "nlp").status == "infeasible"


def test_highspy_gives_the_same_optimum():
    p = load_scenario("normal")
    a, b = solve(p, "slp", solver="banded_simplex"), solve(p, "slp", solver="highspy")
    assert a.solved and b.solved
    assert b.objective == pytest.approx(a.objective, rel=1e-9)
    assert b.metrics.max_jerk_violation <= EXACT


def test_options_are_validated():
    p = load_scenario("normal")
    for key, bad in (("max_lps", -1), ("max_lps", 1.5), ("rtol", float("nan")), ("b_floor", 0.0),
                     ("trust_region", -1.0), ("stop", "fast")):
        with pytest.raises(ProblemError, match=key):
            solve(p, "slp", **{key: bad})


def test_max_lps_zero_is_the_filtered_lp_and_a_trust_region_keeps_feasibility():
    p = load_scenario("stop")
    lp = solve(p, "lp")
    r0 = solve(p, "slp", max_lps=0)
    assert r0.solved and r0.objective == pytest.approx(lp.objective, rel=1e-9)
    rt = solve(p, "slp", trust_region=0.5, max_lps=60)
    assert rt.solved and _iterates_feasible(p, rt) <= EXACT
    # each step moves b by at most the radius (m^2/s^2)
    bs = rt.extras["iterates_b"]
    assert max(np.max(np.abs(y - x)) for x, y in zip(bs, bs[1:])) <= 0.5 + 1e-12
    assert rt.objective <= lp.objective


@pytest.mark.parametrize("name", ["normal", "stop", "onroad_cutin"])
def test_tangent_rows_imply_the_exact_rows_for_every_speed(name):
    """The inner approximation itself: for any b in [0, ub] the largest (smallest) pseudo-jerk the
    upper (lower) tangent row allows times sqrt(b) stays within j_max (j_min), at expansion points
    from the start, from a vehicle at rest (b = 0: the raised floor) and random ones; and the iterate
    the rows were made at satisfies them (so the next LP is feasible and the objective monotone)."""
    from formulations.base import state_bounds
    from formulations.slp import Linearisation

    p = load_scenario(name)
    r = solve(p, "slp")
    lb_b, ub_b, lb_a, ub_a = state_bounds(p, r.v_ceiling)
    lin = Linearisation(p, lb_b, ub_b, lb_a, ub_a, "zero", 0.01)
    rng = np.random.default_rng(3)
    at_rest = r.extras["iterates_b"][0].copy()
    at_rest[1:-1] *= rng.random(p.n - 2) < 0.7  # some interior points at rest
    for it in (r.extras["iterates_b"][0], r.b, at_rest):
        c_up, lo_up, hi_up, c_lo, lo_lo, hi_lo = lin.rows(it)
        free = lb_b[:-1] != ub_b[:-1]
        for _ in range(50):
            b = rng.random(p.n - 1) * ub_b[:-1]
            b[rng.random(p.n - 1) < 0.1] = 0.0
            v = np.sqrt(b)
            # relative 1e-12: the product of a rounded coefficient and b
            assert np.all(((hi_up - c_up * b) * v)[free] <= p.j_max[:-1][free] * (1 + 1e-12))
            assert np.all(((lo_lo - c_lo * b) * v)[free] >= p.j_min[:-1][free] * (1 + 1e-12))
        pj = np.diff(np.concatenate([np.diff(it) / (2 * p.ds), [0.0]])) / p.ds
        row_up, row_lo = pj + c_up * it[:-1], pj + c_lo * it[:-1]
        tol = 1e-9 * (1 + np.abs(hi_up))
        if it is not at_rest:  # at_rest is no iterate: its jerk is not within the limits
            assert np.all(row_up <= hi_up + tol) and np.all(row_lo >= lo_lo - 1e-9 * (1 + np.abs(lo_lo)))


@pytest.mark.parametrize("a_end", ["zero", "free"])
def test_cached_grid_arithmetic_is_the_models_bit_for_bit(a_end):
    """The sequence judges each iterate with the Linearisation's cached grid: the same numbers as
    problems.model.accel_of_b and exact_jerk_excess (which problems.metrics agrees with), exactly."""
    from formulations.base import state_bounds
    from formulations.slp import Linearisation

    p = load_scenario("stop")
    r = solve(p, "slp", a_end=a_end)
    lb_b, ub_b, lb_a, ub_a = state_bounds(p, r.v_ceiling)
    lin = Linearisation(p, lb_b, ub_b, lb_a, ub_a, a_end, 0.01)
    for b in r.extras["iterates_b"]:
        a = accel_of_b(p, b, a_end)
        a[0] = p.a0
        assert np.array_equal(lin.accel(b), a)
        assert lin.exact_excess(b, a) == exact_jerk_excess(p, b, a)


@pytest.mark.parametrize("name", ["normal", "stop", "zero_maximum"])
def test_newton_stop_saves_only_the_confirming_lp(name):
    """stop="gain" ends with an LP that improves by less than rtol; stop="newton" (the default) may
    stop one LP before it, where two LPs kept the basis and the gains square, and then loses at most
    what that LP would have brought: measured 5.7e-11 (relative) on `normal`, 1e-10 is the bar (the
    rule's own promise is a tenth of rtol = 1e-10 on its prediction, which is 3.4x low on `normal`;
    one Newton step more would be 3e-6)."""
    p = load_scenario(name)
    g, nt = solve(p, "slp", stop="gain"), solve(p, "slp")
    assert g.solved and nt.solved and g.extras["converged"] and nt.extras["converged"]
    og, on = g.extras["objectives"], nt.extras["objectives"]
    assert og[-2] - og[-1] <= 1e-9 * max(1.0, abs(og[-1]))  # the confirming LP
    assert on == og[:len(on)]  # the same sequence, cut short or not
    assert len(og) - len(on) in (0, 1)
    if len(on) < len(og):
        assert "extrapolated" in nt.message and nt.extras["pivots"][-2:] == [0, 0]
    assert 0.0 <= (nt.objective - g.objective) / abs(g.objective) <= 1e-10
    assert nt.metrics.max_jerk_violation <= EXACT
    if name in ("normal", "stop"):  # measured: the rule applies here (and not on zero_maximum, by a hair)
        assert len(on) == len(og) - 1


@pytest.mark.parametrize("a_end", ["zero", "free"])
def test_lp0_is_the_filtered_lps_numbers(a_end):
    """LP 0's bounds come from problems.model's functions called directly (Linearisation.filtered_lp):
    exactly what the lp formulation's model assembles, on every built-in and a few random problems."""
    from formulations import FORMULATIONS
    from formulations.base import state_bounds
    from formulations.slp import Linearisation

    rng = np.random.default_rng(5)
    problems = [load_scenario(name) for name in BUILTINS] + [_random_problem(rng) for _ in range(10)]
    compared = 0
    for p in problems:
        lp = solve(p, "lp", a_end=a_end)
        if lp.v_f is None or not np.all(np.isfinite(lp.v_f)):
            continue
        v_f = np.asarray(lp.v_f, dtype=float)
        _, lbx, ubx, lbg, ubg = FORMULATIONS["lp"].numbers(p, v_f, objective="sum_b", a_end=a_end)
        lb_b, ub_b, lb_a, ub_a = state_bounds(p, lp.v_hat)
        got = Linearisation(p, lb_b, ub_b, lb_a, ub_a, a_end, 0.01).filtered_lp(v_f)
        for x, y in zip(got, (lbx, ubx, lbg[p.n - 1:], ubg[p.n - 1:])):
            assert np.array_equal(x, y)
        assert np.array_equal(lbg[:p.n - 1], lb_a[:-1]) and np.array_equal(ubg[:p.n - 1], ub_a[:-1])
        compared += 1
    assert compared >= len(BUILTINS)
