"""Infeasible and hard problems, the soft LP, and solver failures: never a crash, never a lie."""

import numpy as np
import pytest

from formulations import FORMULATIONS, solve
from formulations.base import braking_check
from formulations.result import FAILED, INFEASIBLE, SOLVED
from problems import Problem, load_scenario
from problems.errors import JerkplanError

LIMITS = dict(a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8)


def short_stop():
    """v0 = 3 m/s and a stop at the end of a 2 m road: braking at -1 m/s^2 needs 4.5 m."""
    return Problem.uniform(0.1, 21, v_max=5.0, v0=3.0, v_terminal=0.0, **LIMITS)


def zero_limit_ahead():
    """A speed limit of 0 half a metre ahead of a vehicle at 3 m/s."""
    v_max = np.full(40, 5.0)
    v_max[5] = 0.0
    return Problem.uniform(0.1, 40, v_max=v_max, v0=3.0, **LIMITS)


def jerk_only_stop():
    """Feasible with infinite jerk (b: 4 - 2*1*2.4 < 0) but not with j_min = -0.2 from a0 = 0."""
    return Problem.uniform(0.1, 25, v_max=5.0, v0=2.0, v_terminal=0.0, a_min=-1.0, a_max=1.0, j_min=-0.2,
                           j_max=0.2)


@pytest.mark.parametrize("make", [short_stop, zero_limit_ahead])
@pytest.mark.parametrize("formulation", ["lp", "qp", "nlp"])
def test_infeasible_with_diagnosis(make, formulation):
    r = solve(make(), formulation)
    assert r.status == INFEASIBLE
    assert "cannot slow down" in r.message and "s = " in r.message and "limit" in r.message
    assert "\n" not in r.message
    assert not r.solved


def test_jerk_only_infeasible():
    p = jerk_only_stop()
    assert braking_check(p, p.v_limit, jerk=False)[0]
    ok, why = braking_check(p, p.v_limit, jerk=True)
    assert not ok and "j_min = -0.2" in why
    assert solve(p, "lp").status == INFEASIBLE
    assert solve(p, "nlp").status == INFEASIBLE
    qp = solve(p, "qp")  # the QP has no jerk row: it solves, and says the exact problem cannot be
    assert qp.status == SOLVED and qp.extras["exact_feasible"] is False and "no jerk constraint" in qp.message
    assert qp.metrics.max_jerk_violation > 0


def test_start_decelerating_to_a_stop_in_the_first_segment():
    p = Problem.uniform(1.0, 10, v_max=5.0, v0=0.5, a0=-0.5, **LIMITS)  # b1 = 0.25 - 1 < 0
    for f in ("lp", "qp", "nlp", "lp_soft"):
        r = solve(p, f)
        assert r.status == INFEASIBLE, (f, r.message)


def test_braking_check_is_silent_on_feasible_builtins():
    for name in ("paper", "normal", "stop", "wait", "zero_maximum", "accelerate"):
        p = load_scenario(name)
        assert braking_check(p, p.v_limit)[0], name


@pytest.mark.parametrize("make", [short_stop, zero_limit_ahead, jerk_only_stop])
def test_soft_lp_returns_the_closest_profile(make):
    p = make()
    r = solve(p, "lp_soft")
    assert r.status == SOLVED and r.extras["softened"]
    assert "softened: exceeds" in r.message
    viol = r.extras["violations"]
    assert viol and all(v["max"] > 0 and "s" in v for v in viol.values())
    # the metrics see the same violations on the exact constraints
    m = r.metrics
    assert m.max_v_violation > 0 or m.max_a_violation > 0 or m.max_jerk_violation > 0
    assert m.max_dynamics_residual < 1e-6
    assert r.b[0] == p.v0**2 and r.a[0] == p.a0 and r.a[-1] == 0.0


@pytest.mark.parametrize("name", ["paper", "stop", "zero_maximum"])
def test_soft_lp_equals_hard_lp_when_feasible(name):
    p = load_scenario(name)
    hard, soft = solve(p, "lp", solver="highs"), solve(p, "lp_soft", solver="highs")
    assert hard.solved and soft.solved and not soft.extras["softened"]
    assert "no limit violated" in soft.message
    # the same optimum; not necessarily the same vertex (the LP's optimal face is not a point,
    # and the soft LP is posed in [b, a, slacks], the hard one in b alone)
    assert soft.objective == pytest.approx(hard.objective, rel=1e-9, abs=1e-9)
    assert soft.metrics.max_v_violation <= 1e-6 and soft.metrics.max_jerk_violation <= 1e-6


def test_soft_weights_trade_off():
    p = short_stop()
    cheap_v = solve(p, "lp_soft", w_slack_v=1.0, w_slack_a=1e5, w_slack_j=1e5)
    cheap_a = solve(p, "lp_soft", w_slack_v=1e5, w_slack_a=1.0, w_slack_j=1.0)
    assert cheap_v.solved and cheap_a.solved
    assert cheap_a.metrics.max_v_violation < cheap_v.metrics.max_v_violation


# ------------------------------------------------------------------ solver failures
def test_ipopt_iteration_limit_is_failed_not_solved():
    r = solve(load_scenario("paper"), "nlp", solver_options={"ipopt": {"max_iter": 1}})
    assert r.status == FAILED and not r.solved
    assert "Maximum_Iterations_Exceeded" in r.message


@pytest.mark.parametrize("formulation", ["lp", "qp"])
def test_qpoases_working_set_limit_is_failed_not_solved(formulation):
    r = solve(load_scenario("paper"), formulation, solver="qpoases", solver_options={"nWSR": 2})
    assert r.status == FAILED and not r.solved
    assert "qpoases" in r.message and "working set" in r.message


def test_highs_iteration_limit_is_not_solved():
    r = solve(load_scenario("paper"), "lp", solver="highs",
              solver_options={"highs": {"simplex_iteration_limit": 1}})
    assert r.status != SOLVED and r.message.startswith("highs:")


def test_warm_start_fallback_starts_cold(monkeypatch):
    """Found by the closed loop: with ``warm_start=True`` and the default solver, a failed
    banded_simplex call fell back to banded_ipm, which has no basis, and the LP raised
    ``warm_start needs the solver ...`` out of solve(). The fallback now runs cold."""
    form = FORMULATIONS["lp"]
    p = load_scenario("paper")
    real = form._solve_safely

    def simplex_fails(problem, spec, solver_options, opts, limit):
        return real(problem, spec, {"max_iter": 1} if spec.name == "banded_simplex" else solver_options, opts, limit)

    monkeypatch.setattr(form, "_solve_safely", simplex_fails)
    r = solve(p, "lp", warm_start=True)
    assert r.solved and r.solver != "banded_simplex", r.message
    assert "banded_simplex" in r.extras["fallback_from"]
    cold = solve(p, "lp", solver=r.solver)
    assert abs(r.objective - cold.objective) <= 1e-9 * (1 + abs(cold.objective))
    with pytest.raises(JerkplanError, match="warm_start needs"):  # an explicit choice is still refused
        solve(p, "lp", solver="banded_ipm", warm_start=True)


def test_piqp_iteration_limit_is_not_solved():
    r = solve(load_scenario("paper"), "qp", solver="piqp", solver_options={"piqp": {"max_iter": 1}})
    assert r.status != SOLVED and "piqp" in r.message



@pytest.mark.parametrize("formulation", ["lp", "qp"])
def test_default_solver_failure_falls_back_and_says_so(formulation, monkeypatch):
    """The default solver is made to fail (an iteration cap of 1 on its calls only): solve()
    answers with the next installed solver, the same optimum, and says which one failed first;
    an explicit choice of that solver is never replaced."""
    form = FORMULATIONS[formulation]
    default = form.default_solver
    p = load_scenario("paper")
    failed = solve(p, formulation, solver=default, max_iter=1)
    assert failed.status == FAILED and failed.message.startswith(f"{default}:")

    real = form._solve_safely

    def default_fails(problem, spec, solver_options, opts, limit):
        return real(problem, spec, {"max_iter": 1} if spec.name == default else solver_options, opts, limit)

    monkeypatch.setattr(form, "_solve_safely", default_fails)
    r = solve(p, formulation)
    assert r.solved and r.solver != default, (r.solver, r.message)
    assert r.extras["fallback_from"] == failed.message
    assert r.message.endswith(f"(after {failed.message})")
    ref = solve(p, formulation, solver=r.solver)  # the fallback's answer is that solver's own
    assert abs(r.objective - ref.objective) <= 1e-9 * (1 + abs(ref.objective))
    assert solve(p, formulation, solver=default).status == FAILED  # explicit: never replaced


def test_degenerate_stop_zone_qp_is_solved():
    """b fixed at 0 over a long stop zone: PIQP has stalled at its tolerance here; the default
    path (PIQP or its fallback) solves it, and an explicit PIQP never says solved wrongly."""
    s = np.array([0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 25.5,
                  26, 26.5, 27, 27.5, 28, 28.5, 29, 29.5, 30, 30.5, 31, 31.5, 31.75, 32, 32.25, 33.25, 33.75, 34.25,
                  34.5, 34.75, 35, 35.25, 35.5, 35.75, 35.875, 36, 37, 38, 38.125, 38.1875, 38.6875, 39.1875])
    v_max = np.full(59, 10.0)
    v_max[0], v_max[8:41] = 7.0, 0.0
    a_min = np.full(59, -1.0)
    a_min[5:11], a_min[51:53], a_min[55] = -2.0, -2.0, -3.0
    p = Problem(s=s, v_max=v_max, a_min=a_min, a_max=1.0, j_min=-1.0, j_max=1.0, v0=7e-6)
    r = solve(p, "qp")
    assert r.solved, r.message
    explicit = solve(p, "qp", solver="piqp")
    assert explicit.status in (SOLVED, FAILED)
    if explicit.solved:
        assert abs(explicit.objective - r.objective) <= 1e-6 * (1 + abs(r.objective))


def test_nlp_solves_a_start_from_rest():
    """Found by the properties: v0 = 0 with a low a_max at the second point (the LP solves it)."""
    s = np.array([0.0, 1.0, 1.5] + [2.5 + i for i in range(18)] + [21.0, 21.5])
    a_max = np.ones(s.size)
    a_max[1] = 0.21875
    p = Problem(s=s, v_max=0.5, a_min=-1.0, a_max=a_max, j_min=-1.0, j_max=1.0, v0=0.0)
    lp, nlp = solve(p, "lp"), solve(p, "nlp")
    assert lp.solved
    assert nlp.solved, nlp.message
    assert nlp.objective <= lp.objective + 1e-6 * (1 + abs(lp.objective))


@pytest.mark.parametrize("family", ["fixed_road", "fixed_ds"])
@pytest.mark.parametrize("solver, rtol", [("banded_simplex", 1e-10), ("banded_ipm", 1e-8)])
def test_jerkplans_lp_solvers_on_a_thousand_points(solver, rtol, family):
    """jerkplan's own LP solvers at N = 1000 on both scaling families, against HiGHS: a vertex
    certified to rounding (the simplex), an interior point certified to gap_tol = 1e-8."""
    from problems.families import scaling_problem
    from formulations import SOLVERS

    from problems import native

    if not SOLVERS[solver].available() and native.compiler() is None:  # (with one: a failure below)
        pytest.skip("no C compiler on this machine")
    p = scaling_problem(1000, family)
    ref = solve(p, "lp", solver="highspy")
    r = solve(p, "lp", solver=solver)
    assert r.solved, r.message
    np.testing.assert_allclose(r.objective, ref.objective, rtol=rtol, err_msg=f"{solver} {family}")
    assert r.metrics.max_jerk_violation <= 1e-9


def _first_segment_infeasible():
    """a0 = -2 m/s^2 beyond the next point's a_min = -1 at v0 = 2 m/s, 0.25 m ahead: the exact
    jerk row (v_0 = v0 fixed) allows a change of 1 x 0.25 / 2 = 0.125 m/s^2 only."""
    s = np.concatenate([[0.0, 0.25], np.arange(1.25, 33.26, 1.0)])
    return Problem(s=s, v_max=2.0, a_min=np.r_[-2.0, -np.ones(s.size - 1)], a_max=1.0, j_min=-1.0, j_max=1.0,
                   v0=2.0, a0=-2.0)


def test_a_first_segment_no_jerk_can_cross_is_proven_infeasible():
    """Found by the simplex property (a clean clone's run): the LP's first jerk row had bounds
    [4, 0.5] 1/s^2, which CasADi's solvers refused as ill-posed ('failed'), banded_simplex called
    an unproven ray, and only highspy said infeasible, unconfirmed. The crossing is a proof: every
    LP solver now says infeasible before it is called, and the exact formulations say so by their
    own pre-check (the first exact jerk row has v_0 = v0 fixed), while the QP, without a jerk row,
    solves it and says the exact problem is infeasible."""
    p = _first_segment_infeasible()
    for name in FORMULATIONS["lp"].solvers:
        try:
            r = solve(p, "lp", solver=name)
        except JerkplanError:  # not installed here
            continue
        assert r.status == INFEASIBLE and r.message.startswith(
            "pre-check: the rows of block 'linearised jerk' cannot hold at s = 0 m: the jerk limits"), (name, r.message)
        assert "[4, 0.5] 1/s^2" in r.message, r.message
    for f in ("nlp", "slp", "nlp_time"):
        r = solve(p, f)
        assert r.status == INFEASIBLE and "at most to [-2.125, -1.875] m/s^2 at s = 0.25 m" in r.message, (f, r.message)
    qp = solve(p, "qp")
    assert qp.solved and "the exact problem is infeasible" in qp.message
    still = p.replace(a0=-1.9)  # -1.9 + 0.125 = -1.775: still below a_min = -1
    assert solve(still, "lp").status == INFEASIBLE
    near = p.replace(a0=-1.125)  # exactly reachable: a_1 = -1.125 + 0.125 = -1
    r = solve(near, "lp")
    assert r.status != INFEASIBLE or "block 'linearised jerk'" not in r.message, r.message


def test_crossing_within_round_off_is_closed_not_refused():
    """1e-12 relative is the blocks' round-off: both sides set to their mean, in place (CasADi's
    solvers refuse any lbg > ubg); 10 CROSSING_RTOL is a proof."""
    from problems.model import CROSSING_RTOL, Numbers

    p = load_scenario("normal")
    model = FORMULATIONS["lp"].model
    ctx = Numbers(ceiling=p.v_limit, weights=np.ones(p.n), v_f=p.v_limit)
    lbx, ubx = np.zeros(p.n), np.ones(p.n)
    lbg, ubg = np.zeros(2 * (p.n - 1)), np.zeros(2 * (p.n - 1))
    lbg[p.n + 3], ubg[p.n + 3] = 2.0 + 1e-12, 2.0
    assert model.crossing(p, ctx, lbx, ubx, lbg, ubg) is None
    assert lbg[p.n + 3] == ubg[p.n + 3] == 2.0 + 5e-13
    lbg[p.n + 3] = 2.0 + 10 * CROSSING_RTOL * 2.0
    c = model.crossing(p, ctx, lbx, ubx, lbg, ubg)
    assert c.block == "linearised jerk" and c.row == 4 and c.s == float(p.s[4])
    assert "cannot take the acceleration" in c.why


def test_a_qp_solver_calling_a_prechecked_qp_infeasible_is_refuted():
    """Found by the 1000-example cross-solver run: qpOASES said infeasible and PIQP 'confirmed'
    it, on a QP that banded_ipm solves (a 1e-5 m first segment). Without a jerk row the braking
    pre-check decides feasibility exactly, so neither claim stands: each explicit solver's
    'infeasible' is 'failed', and the default path falls back to a solver that solves it."""
    p = Problem(s=[0.0, 1e-5, 1.00001, 2.00001], v_max=0.5, a_min=-1, a_max=3.1622776601683795, j_min=-1,
                j_max=1, v0=0.25, a0=3.1622776601683795)
    assert braking_check(p, p.v_limit, jerk=False)[0]
    for name in ("qpoases", "piqp"):
        r = solve(p, "qp", solver=name)
        assert r.status == FAILED and "refuted: without a jerk row" in r.message, (name, r.status, r.message)
    r = solve(p, "qp")
    assert r.solved, r.message
    assert r.metrics.max_v_violation <= 1e-6 and r.metrics.max_a_violation <= 1e-6
