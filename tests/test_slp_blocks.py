"""``slp`` as a list of blocks: its program is the hand-written one to the bit, the tangent jerk
block's numbers are the loop's (``Linearisation.rows``) to the bit, and its verdict comes from
its blocks with the same checks as before."""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from formulations import FORMULATIONS, solve
from formulations.base import objective_weights, state_bounds
from formulations.program import extract
from formulations.slp import MODEL, Linearisation
from formulations.verdict import judge_profile, profile_breaches
from problems.metrics import profile_from
from problems.model import TANGENT_JERK, accel_of_b, tangent_jerk_rows
from problems.scenario import builtin_scenarios, load_scenario
from problems.symbolic import SymbolicGrid
from tests.conftest import assert_same_bits

BUILTINS = sorted(builtin_scenarios())
SLP = FORMULATIONS["slp"]


def _hand_written_program(n: int):
    """``(x, p, f, g)`` as ``SequentialLP._compile`` stated them by hand before the blocks."""
    G = SymbolicGrid(n)
    c_up, c_lo = ca.SX.sym("c_up", n - 1), ca.SX.sym("c_lo", n - 1)
    a = G.accel_of_b()
    pj = (a[1:] - a[:-1]) / G.ds
    b = G.b[:-1]
    return G.b, ca.vertcat(G.ds, G.w, c_up, c_lo), G.progress(), ca.vertcat(a[:-1], pj + c_up * b, pj + c_lo * b)


@pytest.mark.parametrize("n", [3, 4, 50, 300])
def test_blocks_transcribe_to_the_hand_written_program(n):
    t = MODEL.transcribe(n)
    x, p, f, g = _hand_written_program(n)
    # same unknowns and parameters in the same order (the loop writes p by slices: ds, w, c_up, c_lo)
    assert [str(s) for s in ca.vertsplit(t.x)] == [str(s) for s in ca.vertsplit(x)]
    assert [str(s) for s in ca.vertsplit(t.p)] == [str(s) for s in ca.vertsplit(p)]
    assert t.g.shape == g.shape == (3 * (n - 1), 1)
    # the rows the in-place paths (_TangentSimplex.set_layout) rewrite: N-1 .. 3(N-1)
    np.testing.assert_array_equal(t.rows_of("tangent jerk"), np.arange(n - 1, 3 * (n - 1)))
    mine_data, ref_data = extract(t.x, t.p, t.f, t.g, "test"), extract(x, p, f, g, "test")
    assert mine_data.A_sparsity == ref_data.A_sparsity and mine_data.H_sparsity == ref_data.H_sparsity
    assert mine_data.linear and ref_data.linear
    mine_fn = ca.Function("m", [t.x, t.p], [t.f, t.g, ca.jacobian(t.g, t.x), ca.gradient(t.f, t.x)])
    ref_fn = ca.Function("r", [x, p], [f, g, ca.jacobian(g, x), ca.gradient(f, x)])
    rng = np.random.default_rng(n)
    for _ in range(5):
        pv = np.concatenate([rng.uniform(1e-4, 2.0, n - 1), rng.uniform(0.0, 3.0, n),
                             rng.normal(size=2 * (n - 1)) * 10.0 ** rng.uniform(-3, 3, 2 * (n - 1))])
        xv = rng.uniform(0.0, 400.0, n)
        m, r = mine_data(pv), ref_data(pv)
        assert_same_bits((m.a_values, m.h, m.g0, m.h_values), (r.a_values, r.h, r.g0, r.h_values), "matrices")
        assert_same_bits([ca.DM(v).full() for v in mine_fn(xv, pv)], [ca.DM(v).full() for v in ref_fn(xv, pv)], "f, g")


def _solved(name, **options):
    problem = load_scenario(name)
    result = solve(problem, "slp", **options)
    assert result.status == "solved", result.message
    return problem, result


def _loop_numbers(problem, result, b, options):
    """LP k+1's ``(p, lbx, ubx, lbg, ubg)`` at the iterate ``b`` as ``SequentialLP._solve`` assembles them."""
    v_hat = np.asarray(result.v_ceiling, dtype=float)
    lb_b, ub_b, lb_a, ub_a = state_bounds(problem, v_hat)
    lin = Linearisation(problem, lb_b, ub_b, lb_a, ub_a, options["a_end"], options["b_floor"])
    c_up, lo_up, hi_up, c_lo, lo_lo, hi_lo = lin.rows(b)
    w = objective_weights(problem, options["objective"], v_hat)
    return (np.concatenate([problem.ds, w, c_up, c_lo]), lb_b, ub_b,
            np.concatenate([lb_a[:-1], lo_up, lo_lo]), np.concatenate([ub_a[:-1], hi_up, hi_lo])), lin


@pytest.mark.parametrize("name", BUILTINS)
@pytest.mark.parametrize("a_end", ["zero", "free"])
def test_tangent_block_is_the_loops_linearisation(name, a_end):
    """At LP 0's point and at the final iterate (and at LP 0's point with a floor high enough to
    raise every expansion point near it), the block's coefficients and bounds are ``Linearisation.rows``
    bit for bit, and the whole model's numbers are the loop's program; without an expansion point
    they are LP 0's (the filtered LP's rows twice, each copy bounded on one side)."""
    objective = "normalized_ref" if name in ("normal", "stop") else "sum_b"  # weights on v_hat, not v_f
    problem, result = _solved(name, a_end=a_end, objective=objective)
    options = SLP.check_options({"a_end": a_end, "objective": objective})
    ctx = SLP.result_context(result, options)  # ceiling v_hat, v_ref v_f: the verdict's numbers
    iterates = result.extras["iterates_b"]
    assert len(iterates) >= 2
    for b, floor in ((iterates[0], options["b_floor"]), (iterates[-1], options["b_floor"]), (iterates[0], 4.0)):
        at = replace(ctx, expansion=b, b_floor=floor)
        ref, lin = _loop_numbers(problem, result, b, {**options, "b_floor": floor})
        assert_same_bits(tangent_jerk_rows(problem, at), lin.rows(b), (name, "rows"))
        lo, hi = TANGENT_JERK.bounds(problem, at)
        m = problem.n - 1
        assert_same_bits((lo, hi), (ref[3][m:], ref[4][m:]), (name, "block bounds"))
        assert_same_bits(MODEL.numbers(problem, at), ref, (name, "numbers"))
    # LP 0: ceiling and reference v_f, weights still the NLP's (v_hat's)
    n = problem.n
    v_f = np.asarray(result.v_f, dtype=float)
    _, lbx0, ubx0, lbg_lp, ubg_lp = FORMULATIONS["lp"].numbers(problem, v_f, objective=objective, a_end=a_end)
    ref_p, _ = _loop_numbers(problem, result, iterates[0], {**options, "b_floor": options["b_floor"]})
    lb_b, ub_b, lb_a, ub_a = state_bounds(problem, result.v_ceiling)
    widest_lo, widest_hi = (lb_a[1:] - ub_a[:-1]) / problem.ds, (ub_a[1:] - lb_a[:-1]) / problem.ds
    lo_pj, hi_pj = lbg_lp[n - 1:], ubg_lp[n - 1:]
    zero = np.zeros(n - 1)
    lp0 = (np.concatenate([ref_p[0][:2 * n - 1], zero, zero]), lbx0, ubx0,
           np.concatenate([lb_a[:-1], np.minimum(widest_lo, lo_pj), lo_pj]),
           np.concatenate([ub_a[:-1], hi_pj, np.maximum(widest_hi, hi_pj)]))
    assert_same_bits(MODEL.numbers(problem, replace(ctx, ceiling=v_f)), lp0, (name, "LP 0"))


def test_the_block_raises_the_expansion_point_near_rest():
    """Not only equal to the loop: at a vehicle at rest the expansion point is the floor (coefficient
    j_max / (2 floor^1.5)) unless the pseudo-jerk there caps it, at (j_max / p)^2."""
    problem, result = _solved("stop")
    ctx = replace(SLP.result_context(result, SLP.check_options({})), b_floor=0.01)
    b = result.b.copy()
    b[1:-1] *= np.arange(1, problem.n - 1) % 3 == 2  # two of three interior points at rest
    c_up, _, hi_up, c_lo, lo_lo, _ = tangent_jerk_rows(problem, replace(ctx, expansion=b))
    p = np.diff(accel_of_b(problem, b)) / problem.ds
    free = np.asarray(ctx.ceiling[:-1]) > 0
    free[0] = False
    rest = free & (b[:-1] == 0.0)
    assert rest.sum() > 20
    e_up = np.where(p > 0, np.minimum(0.01, (problem.j_max[:-1] / np.where(p > 0, p, 1.0)) ** 2), 0.01)
    np.testing.assert_allclose(c_up[rest], 0.5 * problem.j_max[:-1][rest] / e_up[rest] ** 1.5, rtol=1e-14)
    capped = rest & (p > 10.0)  # (j_max / p)^2 < 0.01: the cap binds
    assert capped.any()
    # the iterate satisfies the raised row (what keeps the next LP feasible)
    row = p + c_up * b[:-1]
    assert np.all(row[rest] <= hi_up[rest] * (1 + 1e-12))
    assert np.all(c_up[~free] == 0.0) and np.all(c_lo[~free] == 0.0)
    assert np.all(c_lo[free] < 0.0) and np.all(lo_lo[free] < 0.0)


@pytest.mark.parametrize("name", ["normal", "stop", "onroad_cutin"])
def test_the_verdict_is_the_blocks_with_the_checks_of_before(name):
    """slp's verdict comes from its blocks: the same breaches as the standard checks it had before
    (ceiling, acceleration, exact jerk), on its plan and on broken copies of it."""
    problem, result = _solved(name)
    options = SLP.check_options({})
    ctx = SLP.result_context(result, options)
    assert SLP.model is MODEL and MODEL.hard == frozenset({"ceiling", "a", "j"})
    before = lambda prof: profile_breaches(problem, prof, result.v_ceiling, frozenset({"ceiling", "a", "j"}), "zero")
    plan = profile_from(problem, result.b, result.a)
    assert MODEL.breaches(problem, plan, ctx) == before(plan) == []
    k = int(np.argmin((result.v_ceiling - result.v)[1:-1])) + 1  # where the plan rides its ceiling
    jerky, fast = result.a.copy(), result.b.copy()
    jerky[k] += 0.05  # the exact jerk around k breaks its limits (and the dynamics)
    fast[k] *= 1.01  # above the ceiling where the plan rides it
    for b, a in ((result.b, jerky), (fast, accel_of_b(problem, fast))):
        prof = profile_from(problem, b, a)
        found = MODEL.breaches(problem, prof, ctx)
        assert found and found == before(prof)
    whats = {x.what for x in MODEL.breaches(problem, profile_from(problem, result.b, jerky), ctx)}
    assert "exact jerk limit" in whats
    # and through judge_profile: a broken plan is failed, naming the block's check
    broken = replace(result, profile=profile_from(problem, result.b, jerky))
    judged = judge_profile(SLP, broken, options)
    assert judged.status == "failed" and "not solved: the returned profile breaks" in judged.message
