"""``autoware_qp`` as a list of blocks: its program and numbers are those of the hand-written form
it replaced, to the last bit, on every built-in scenario and both weight sets."""

import casadi as ca
import numpy as np
import pytest

from formulations import FORMULATIONS
from formulations.lp import prefilter
from formulations.program import extract
from problems.scenario import builtin_scenarios, load_scenario
from problems.symbolic import SymbolicGrid
from tests.conftest import assert_same_bits

STOP_V = 1e-3


def _hand_written_program(n: int):
    """``(x, p, f, g)`` as formulations/autoware_qp.py stated them by hand before the blocks."""
    G = SymbolicGrid(n)
    sv, sa, sj = ca.SX.sym("sv", n), ca.SX.sym("sa", n), ca.SX.sym("sj", n - 1)
    vr = ca.SX.sym("v_ref_mid", n - 1)
    wj, wv, wa, wjk = (ca.SX.sym(k) for k in ("w_jerk", "w_over_v", "w_over_a", "w_over_j"))
    x = ca.vertcat(G.b, G.a, sv, sa, sj)
    p = ca.vertcat(G.ds, G.w, vr, wj, wv, wa, wjk)
    da = G.a[1:] - G.a[:-1]
    f = (G.progress() + wj * ca.sum1((da * vr) ** 2 / G.ds)
         + wv * ca.sumsqr(sv) + wa * ca.sumsqr(sa) + wjk * ca.sumsqr(sj))
    g = ca.vertcat(G.dynamics(), G.b - sv, G.a - sa, da * vr - sj * G.ds)
    return x, p, f, g


def _hand_written_numbers(problem, v_hat, v_f, w, a_end):
    """``(p, lbx, ubx, lbg, ubg)`` as the hand-written ``_solve`` assembled them."""
    n, ds = problem.n, problem.ds
    w_b = np.concatenate([ds, ds[-1:]]) / np.maximum(v_hat, 0.1) ** 2
    v_ref_mid = 0.5 * (v_f[:-1] + v_f[1:])
    pval = np.concatenate([ds, w_b, v_ref_mid, w])
    inf_n, inf_m = np.full(n, np.inf), np.full(n - 1, np.inf)
    lb_b, ub_b = -inf_n.copy(), inf_n.copy()
    lb_b[0] = ub_b[0] = problem.v0**2
    lb_a, ub_a = -inf_n.copy(), inf_n.copy()
    stop = v_hat < STOP_V
    lb_a[stop] = ub_a[stop] = 0.0
    lb_a[0] = ub_a[0] = problem.a0
    if a_end == "zero":
        lb_a[-1] = ub_a[-1] = 0.0
    free = np.concatenate([inf_n, inf_n, inf_m])
    lbx = np.concatenate([lb_b, lb_a, -free])
    ubx = np.concatenate([ub_b, ub_a, free])
    lbg = np.concatenate([np.zeros(n - 1), np.zeros(n), problem.a_min, problem.j_min[:-1] * ds])
    ubg = np.concatenate([np.zeros(n - 1), v_hat**2, problem.a_max, problem.j_max[:-1] * ds])
    return pval, lbx, ubx, lbg, ubg


@pytest.mark.parametrize("name", sorted(builtin_scenarios()))
def test_blocks_give_the_hand_written_program_and_numbers(name):
    problem = load_scenario(name)
    form = FORMULATIONS["autoware_qp"]
    n = problem.n
    t = form.model.transcribe(n)
    x, p, f, g = _hand_written_program(n)
    assert [str(s) for s in ca.vertsplit(t.x)] == [str(s) for s in ca.vertsplit(x)]
    assert t.p.shape == p.shape and t.g.shape == g.shape
    mine_data, ref_data = extract(t.x, t.p, t.f, t.g, "test"), extract(x, p, f, g, "test")
    assert mine_data.H_sparsity == ref_data.H_sparsity and mine_data.A_sparsity == ref_data.A_sparsity
    obstacle, jerk, _ = prefilter(problem)
    v_hat, v_f = np.asarray(obstacle.v_hat, dtype=float), np.asarray(jerk.v_f, dtype=float)
    for weights in ("default", "launch"):
        for a_end in ("zero", "free"):
            options = form.check_options({"weights": weights, "a_end": a_end})
            mine = form.model.numbers(problem, form.context(problem, v_hat, options, v_f))
            ref = _hand_written_numbers(problem, v_hat, v_f, form.weights(options), a_end)
            assert_same_bits(mine, ref, (weights, a_end, "numbers"))
            m, r = mine_data(mine[0]), ref_data(ref[0])
            assert_same_bits((m.h_values, m.h, m.a_values, m.g0), (r.h_values, r.h, r.a_values, r.g0), (weights, a_end, "matrices"))


def _hand_written_objective(result, w):
    """Autoware's objective of a profile, as the hand-written ``profile_objective`` computed it."""
    p, b, a = result.problem, result.b, result.a
    ds = p.ds
    wjk, wv, wa, wj = w
    v_hat, v_f = np.asarray(result.v_hat, dtype=float), np.asarray(result.v_f, dtype=float)
    w_b = np.concatenate([ds, ds[-1:]]) / np.maximum(v_hat, 0.1) ** 2
    jr = np.diff(a) * 0.5 * (v_f[:-1] + v_f[1:])
    sv, sa = b - np.clip(b, 0.0, v_hat**2), a - np.clip(a, p.a_min, p.a_max)
    sj = (jr - np.clip(jr, p.j_min[:-1] * ds, p.j_max[:-1] * ds)) / ds
    return float(-w_b @ b + wjk * np.sum(jr**2 / ds) + wv * np.sum(sv**2) + wa * np.sum(sa**2) + wj * np.sum(sj**2))


@pytest.mark.parametrize("weights", ["default", "launch"])
def test_the_profile_objective_is_the_hand_written_one(weights):
    """The blocks' objective of the returned profile (each slack at the smallest value its row
    needs: the launch weights break the jerk limit by 0.7 m/s^3, so the slacks are not 0) is the
    hand-written one to round-off (the terms are summed in another order)."""
    form = FORMULATIONS["autoware_qp"]
    r = form.solve(load_scenario("normal"), weights=weights)
    assert r.status == "solved", r.message
    assert r.objective == pytest.approx(_hand_written_objective(r, form.weights(form.check_options(
        {"weights": weights}))), rel=1e-12)
    assert r.objective == pytest.approx(r.extras["solver_objective"], rel=1e-6)  # the verdict's check
