"""jerkplan's banded interior point (``solver="banded_ipm"``) against HiGHS and analytic cases."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from formulations import FORMULATIONS, SOLVERS, solve
from formulations.banded_ipm import BandedIPMProgram
from problems import native
from problems.errors import SolverUnavailableError, UnknownNameError
from problems.problem import Problem
from problems.scenario import builtin_scenarios, load_scenario
from problems.symbolic import SymbolicGrid
from tests.test_sanitize import NEEDS_CASADI_PLUGINS

# skipped only where nothing can build it: with a C compiler, a build or load failure fails here
pytestmark = pytest.mark.skipif(not SOLVERS["banded_ipm"].available() and native.compiler() is None,
                                reason="no C compiler on this machine")


@pytest.mark.parametrize("name", sorted(builtin_scenarios()))
@pytest.mark.parametrize("formulation, reference", [("lp", "highspy"),
                                                     pytest.param("qp", "piqp", marks=NEEDS_CASADI_PLUGINS)])
def test_same_optimum_as_an_established_solver(formulation, reference, name):
    """The LP against HiGHS's simplex; the QP (in b alone, penalty pentadiagonal in b) against PIQP."""
    p = load_scenario(name)
    ref = solve(p, formulation, solver=reference)
    r = solve(p, formulation, solver="banded_ipm")
    assert r.solved, r.message
    assert "certified relative gap" in r.message
    # certified to gap_tol = 1e-8; it lands ~1e-10 (LP) and ~2e-9 (QP) from the reference
    np.testing.assert_allclose(r.objective, ref.objective, rtol=1e-8, err_msg=name)
    m = r.metrics
    assert m.max_v_violation <= 1e-9 and m.max_a_violation <= 1e-9, name
    if formulation == "lp":  # the LP's linearised jerk bounds the exact jerk
        assert m.max_jerk_violation <= 1e-9, name
    else:  # the penalty makes the QP's optimum unique: the profiles agree to the solvers' tolerances
        # (in b: near rest v = sqrt(b) magnifies them, 4e-7 in b is 1.5e-4 m/s at v = 1.4e-3)
        np.testing.assert_allclose(r.b, ref.b, atol=1e-6, err_msg=name)
        np.testing.assert_allclose(r.v, ref.v, atol=2e-4, err_msg=name)
    assert r.b[0] == p.v0**2 and r.a[0] == p.a0 and r.a[-1] == 0.0


def test_cruise_at_the_limit_is_the_analytic_optimum():
    """Start at the limit with a = 0 under a constant limit and no stop: b = v_max^2 everywhere."""
    s = np.linspace(0.0, 20.0, 81)
    p = Problem(s=s, v_max=4.0, a_min=-1.0, a_max=1.0, j_min=-1.0, j_max=1.0, v0=4.0, a0=0.0)
    r = solve(p, "lp", solver="banded_ipm")
    assert r.solved, r.message
    # certified within gap_tol = 1e-8 of sum b = 81 * 16, so b is within ~1e-8 of 16 and
    # a = db / (2 ds) within ~2e-8 (ds = 0.25)
    np.testing.assert_allclose(r.b, 16.0, atol=1e-8)
    np.testing.assert_allclose(r.a, 0.0, atol=5e-8)


def test_an_uncertifiable_gap_is_a_failure_not_a_solution():
    """With a gap tolerance below what rounding lets the dual bound reach, the answer is
    'failed' with the certified gap in the message, never 'solved'."""
    p = load_scenario("normal")
    r = solve(p, "lp", solver="banded_ipm", solver_options={"gap_tol": 1e-16})
    assert r.status == "failed", r.message
    assert "certifies a relative gap of" in r.message
    assert np.all(np.isnan(r.b))


def test_an_initial_state_that_leaves_the_bounds_is_infeasible():
    s = np.linspace(0.0, 10.0, 41)
    p = Problem(s=s, v_max=1.0, a_min=-1.0, a_max=1.0, j_min=-1.0, j_max=1.0, v0=1.0, a0=0.9)
    r = solve(p, "lp", solver="banded_ipm")
    assert r.status == "infeasible", r.message


def test_rows_must_be_banded_and_options_known():
    G = SymbolicGrid(5)
    far = ca.vertcat(G.b[0] - G.b[4])  # a row over five columns
    with pytest.raises(ValueError, match="three consecutive columns"):
        BandedIPMProgram(G.b, G.w, G.progress(), far, SOLVERS["banded_ipm"], "lp")
    with pytest.raises(UnknownNameError, match="gap_tol"):
        solve(load_scenario("normal"), "lp", solver="banded_ipm", solver_options={"tolerance": 1.0})


@NEEDS_CASADI_PLUGINS  # (the message lists the installed solvers: has_conic loads each plugin)
def test_without_a_compiler_it_is_unavailable_with_a_clear_message(monkeypatch):
    from formulations import solvers

    monkeypatch.setitem(solvers._AVAILABLE, ("native", "banded_ipm"), False)
    with pytest.raises(SolverUnavailableError, match="needs a C compiler"):
        solve(load_scenario("normal"), "lp", solver="banded_ipm")


def test_hessian_must_be_banded():
    G = SymbolicGrid(6)
    f = G.progress() + (G.b[0] - G.b[5]) ** 2  # couples columns five apart
    with pytest.raises(ValueError, match="two diagonals"):
        BandedIPMProgram(G.b, G.w, f, G.b[1:] - G.b[:-1], SOLVERS["banded_ipm"], "qp")


# ------------------------------------------------------------------ the soft LP (soft rows)
def _softened_cases():
    from tests.test_robustness import jerk_only_stop, short_stop, zero_limit_ahead

    return {f.__name__: f for f in (short_stop, zero_limit_ahead, jerk_only_stop)}


@NEEDS_CASADI_PLUGINS
@pytest.mark.parametrize("name", sorted(builtin_scenarios()) + sorted(_softened_cases()))
def test_soft_lp_same_optimum_as_highs(name, request):
    """lp_soft in b alone with soft rows against HiGHS on the [b, a, slacks] form: the same
    objective, the same slack verdict; where limits are broken (the last three, infeasible for
    the hard LP) the optimum is unique and the profiles and violations agree too."""
    p = load_scenario(name) if name in builtin_scenarios() else _softened_cases()[name]()
    ref = solve(p, "lp_soft", solver="highs")
    r = solve(p, "lp_soft", solver="banded_ipm")
    assert r.solved and ref.solved, (r.message, ref.message)
    assert "certified relative gap" in r.message
    # certified to gap_tol = 1e-8 of the objective's size; it lands 5e-11 .. 5e-9 from HiGHS
    assert abs(r.objective - ref.objective) <= 1e-8 * (1 + abs(ref.objective)), (r.objective, ref.objective)
    assert r.extras["softened"] == ref.extras["softened"], (r.message, ref.message)
    assert r.extras["violations"].keys() == ref.extras["violations"].keys()
    if ref.extras["softened"]:
        np.testing.assert_allclose(r.v, ref.v, atol=1e-6, err_msg=name)
        for key, viol in ref.extras["violations"].items():
            assert r.extras["violations"][key]["max"] == pytest.approx(viol["max"], rel=1e-6, abs=1e-7), key
    else:  # (an interior point ends a hair above a zero ceiling: b = 1e-13 reads as 4e-7 m/s)
        m = r.metrics
        assert m.max_v_violation <= 1e-6 and m.max_a_violation <= 1e-9 and m.max_jerk_violation <= 1e-9, name
    assert r.b[0] == p.v0**2 and r.a[0] == p.a0 and r.a[-1] == 0.0
    assert r.metrics.max_dynamics_residual < 1e-9


def test_soft_lp_is_the_default_and_cruises_at_the_limit():
    """Start at the limit with a = 0 under a constant limit: b = v_max^2 everywhere, no slack."""
    s = np.linspace(0.0, 20.0, 81)
    p = Problem(s=s, v_max=4.0, a_min=-1.0, a_max=1.0, j_min=-1.0, j_max=1.0, v0=4.0, a0=0.0)
    r = solve(p, "lp_soft")
    assert r.solver == "banded_ipm" and r.solved and not r.extras["softened"], r.message
    np.testing.assert_allclose(r.b, 16.0, atol=1e-8)
    assert r.objective == pytest.approx(-81 * 16.0, rel=1e-8)


@NEEDS_CASADI_PLUGINS
def test_soft_lp_weights_trade_off_as_with_highs():
    """Cheap slacks are bought (the same trade-off as HiGHS's, to the same objective)."""
    p = _softened_cases()["short_stop"]()
    for weights in ({"w_slack_v": 1.0, "w_slack_a": 1e5, "w_slack_j": 1e5},
                    {"w_slack_v": 1e5, "w_slack_a": 1.0, "w_slack_j": 1.0}):
        r = solve(p, "lp_soft", solver="banded_ipm", **weights)
        ref = solve(p, "lp_soft", solver="highs", **weights)
        assert r.solved, r.message
        assert abs(r.objective - ref.objective) <= 1e-8 * (1 + abs(ref.objective)), weights


def test_soft_lp_first_segment_stop_is_infeasible():
    p = Problem.uniform(1.0, 10, v_max=5.0, v0=0.5, a0=-0.5, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8)
    assert solve(p, "lp_soft", solver="banded_ipm").status == "infeasible"


def test_soft_lp_start_hint_does_not_change_the_answer():
    """``loose`` (slacks start at 1, not 1 / weight) only moves the starting point."""
    from formulations import FORMULATIONS
    from formulations.lp import prefilter
    from formulations.soft_lp import MODEL

    lp_soft = FORMULATIONS["lp_soft"]
    for p in (load_scenario("stop"), _softened_cases()["zero_limit_ahead"]()):
        obstacle, jerk, _ = prefilter(p)
        v_c = np.minimum(jerk.v_f, obstacle.v_hat)
        program, _ = lp_soft.compiled(p.n, SOLVERS["banded_ipm"], None)
        pval, lbx, ubx, lbg, ubg = MODEL.numbers(p, lp_soft.context(p, v_c, lp_soft.defaults, jerk.v_f))
        bounds = program.form.bounds(pval, lbx, ubx, lbg, ubg)
        tight, loose = (program.solve(pval, *bounds, loose=flag) for flag in (False, True))
        assert tight.success and loose.success, (tight.message, loose.message)
        assert abs(tight.objective - loose.objective) <= 2e-8 * (1 + abs(tight.objective))


@NEEDS_CASADI_PLUGINS
@pytest.mark.parametrize("family", ["fixed_road", "fixed_ds"])
def test_soft_lp_and_lp_certify_on_fine_grids(family):
    """N = 3000 against HiGHS; N = 10 000 certified (extended precision near the optimum: in
    double the dual bound stalled at ~1e-7 on the 30 m road), the soft LP equal to the hard LP,
    which needs no slack here."""
    from problems.families import scaling_problem

    p = scaling_problem(3000, family)
    ref = solve(p, "lp_soft", solver="highs")
    r = solve(p, "lp_soft", solver="banded_ipm")
    assert r.solved, r.message
    assert abs(r.objective - ref.objective) <= 1e-8 * (1 + abs(ref.objective))
    hard = solve(p, "lp", solver="banded_ipm")
    assert hard.solved, hard.message
    assert abs(hard.objective - ref.objective) <= 1e-8 * (1 + abs(ref.objective))
    p = scaling_problem(10_000, family)
    r, hard = solve(p, "lp_soft", solver="banded_ipm"), solve(p, "lp", solver="banded_ipm")
    assert r.solved and hard.solved and not r.extras["softened"], (r.message, hard.message)
    r_obj = r.extras["solver_objective"]  # the solver's: the profile's adds its round-off below
    assert abs(r_obj - hard.objective) <= 2e-8 * (1 + abs(hard.objective))
    # The objective of lp_soft's profile charges 1e5 per m/s^3 of its rows' round-off (on the
    # 30 m road 1.4e-9 at most, 4.2e-8 summed over 10 000 jerk rows: 4.2e-3 above the solver's;
    # at fixed ds 4e-6 below it): within the weight times N rows at 1e-9, while the slack
    # verdict still says no limit was violated.
    excess = r.objective - r_obj
    assert abs(excess) <= 1e5 * p.n * 1e-9, excess


def test_soft_rows_must_have_one_weight_per_row():
    G = SymbolicGrid(5)
    with pytest.raises(ValueError, match="one per row"):
        BandedIPMProgram(G.b, G.w, G.progress(), G.b[1:] - G.b[:-1], SOLVERS["banded_ipm"], "lp", soft=G.w)


@pytest.mark.parametrize("a_end", ["zero", "free"])
def test_the_qps_b_only_form_from_its_model_is_bit_identical(a_end):
    """banded_ipm's QP in b alone is now derived from the QP's blocks
    (banded_ipm.acceleration_eliminated); its matrices and answers are bit for bit those of the
    expressions qp.py stated itself before (restated here)."""
    import casadi as ca

    from formulations.banded_ipm import BandedIPMProgram, acceleration_eliminated
    from formulations.program import extract
    from formulations.qp import MODEL as QP_MODEL
    from problems.symbolic import SymbolicGrid

    rng = np.random.default_rng(5)
    for n in (3, 8, 300):
        G = SymbolicGrid(n)
        p, f = ca.vertcat(G.ds, G.w, G.w_smooth), G.progress() + G.smoothness()
        a = G.accel_of_b()
        if a_end == "free":
            a = ca.vertcat(a[:-1], a[-2])
        old = extract(G.b, p, ca.substitute(f, G.a, a), a[:-1], "old")
        new = extract(*acceleration_eliminated(QP_MODEL.transcribe(n), a_end), "new")
        assert old.H_sparsity == new.H_sparsity and old.A_sparsity == new.A_sparsity
        for _ in range(5):
            pv = np.concatenate([rng.uniform(1e-5, 2.0, n - 1), rng.uniform(0.0, 3.0, n), [rng.uniform(0, 1e3)]])
            mo, mn = old(pv), new(pv)
            for x, y in ((mo.h_values, mn.h_values), (mo.h, mn.h), (mo.a_values, mn.a_values), (mo.g0, mn.g0)):
                np.testing.assert_array_equal(x, y)
    qp = FORMULATIONS["qp"]
    for name in ("normal", "stop"):
        prob = load_scenario(name)
        spec = qp.spec("banded_ipm")
        G = SymbolicGrid(prob.n)
        p, f = ca.vertcat(G.ds, G.w, G.w_smooth), G.progress() + G.smoothness()
        a = G.accel_of_b()
        if a_end == "free":
            a = ca.vertcat(a[:-1], a[-2])
        before = BandedIPMProgram(G.b, p, ca.substitute(f, G.a, a), a[:-1], spec, "qp")
        now, _ = qp.compiled(prob.n, spec, None, a_end)
        pv, lbx, ubx, lbg, ubg = qp.numbers(prob, prob.v_limit, a_end=a_end)
        n = prob.n
        args = (pv, lbx[n:2 * n - 1], ubx[n:2 * n - 1], lbx[:n], ubx[:n])
        o1, o2 = before.solve(*args), now.solve(*args)
        assert o1.status == o2.status == "solved", (o1.message, o2.message)
        np.testing.assert_array_equal(o1.x, o2.x)
        assert o1.objective == o2.objective and o1.iterations == o2.iterations and o1.message == o2.message


def test_qp_linf_border_column_cruise_is_the_analytic_optimum():
    """qp_linf with psi as the border column: at the limit with a = 0 under a constant limit the
    optimum is b = v_max^2, psi = 0 (objective -sum b), certified. Also run under the sanitizers
    (no CasADi plugin needed), as the next one."""
    s = np.linspace(0.0, 20.0, 81)
    p = Problem(s=s, v_max=4.0, a_min=-1.0, a_max=1.0, j_min=-1.0, j_max=1.0, v0=4.0, a0=0.0)
    r = solve(p, "qp_linf", solver="banded_ipm")
    assert r.solved and "certified relative gap" in r.message, r.message
    np.testing.assert_allclose(r.b, 16.0, atol=1e-8)
    assert 0.0 <= r.extras["psi"] <= 1e-8
    np.testing.assert_allclose(r.objective, -16.0 * 81, rtol=1e-8)  # the certified gap_tol


@pytest.mark.parametrize("name", ["normal", "stop", "wait"])
def test_qp_linf_border_column_psi_is_the_largest_pseudo_jerk(name):
    """psi, one column in every pseudo-jerk row, sits on the plan's largest |da/ds| (any larger
    one costs w_smooth more), with the gap certified and the limits met to the verdict's 1e-9."""
    p = load_scenario(name)
    r = solve(p, "qp_linf", solver="banded_ipm")
    assert r.solved and "certified relative gap" in r.message, r.message
    pj = np.abs(np.diff(r.a) / p.ds)
    assert r.extras["psi"] == pytest.approx(pj.max(), rel=1e-6, abs=1e-9)
    assert r.metrics.max_v_violation <= 1e-9 and r.metrics.max_a_violation <= 1e-9
