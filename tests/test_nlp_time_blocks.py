"""``nlp_time`` as a list of blocks: its NLP and the numbers of every branch are those of the
hand-written form it replaced, to the last bit."""

import itertools

import casadi as ca
import numpy as np
import pytest

from formulations import FORMULATIONS
from formulations import nlp_time as nt
from problems.model import CrossedBounds
from problems.problem import Obstacle
from problems.symbolic import SymbolicGrid

from .test_nlp_time import BLOCK_B, CUT_C, PASS_A, README, road


def _hand_written_program(n: int):
    """``(x, p, f, g)`` as ``CompiledTimeNLP`` stated them by hand before the blocks."""
    G = SymbolicGrid(n)
    t = ca.SX.sym("t", n)
    r, sigma, c, mu = (ca.SX.sym(name, n - 1) for name in ("r", "sigma", "c", "mu"))
    x = ca.vertcat(G.v, G.a, t)
    p = ca.vertcat(G.ds, G.w, r, sigma, c, mu)
    dt = t[1:] - t[:-1]
    rows = [G.in_velocity(G.dynamics())[1:], G.jerk_exact_rows(), dt * (G.v[:-1] + G.v[1:] + sigma) - r, dt,
            G.v[:-1] * (c - t[:-1]), t[:-1] + mu * dt]
    return x, p, G.in_velocity(G.progress()), ca.vertcat(*rows)


def _hand_written_numbers(problem, w, options, dt_max):
    """``(p, lbx, ubx, lbg, ubg)`` of one branch as ``_solve_branch`` assembled them by hand."""
    n = problem.n
    pval, lbx, ubx, lbg, ubg = FORMULATIONS["nlp"].numbers(problem, problem.v_limit, objective=options["objective"],
                                                           a_end=options["a_end"])
    lbx[w.zero_v] = ubx[w.zero_v] = 0.0
    frozen = w.frozen
    r = np.where(frozen, 0.0, 2.0 * problem.ds)
    c = np.where(np.isfinite(w.tangent), w.tangent, 0.0)
    pval = np.concatenate([pval, r, frozen.astype(float), c, w.pass_mu])
    lbx = np.concatenate([lbx, w.lb_t])
    ubx = np.concatenate([ubx, w.ub_t])
    m = n - 1
    free = np.full(m, -np.inf)
    lbg = np.concatenate([lbg, np.zeros(m), np.zeros(m), free, w.pass_l])
    ubg = np.concatenate([ubg, np.zeros(m), np.full(m, dt_max), np.where(np.isfinite(w.tangent), w.tangent_len, np.inf),
                          w.pass_u])
    return pval, lbx, ubx, lbg, ubg


def _bits(a):
    return np.asarray(a, dtype=float).view(np.uint64)


@pytest.mark.parametrize("n", [5, 40])
def test_blocks_transcribe_to_the_hand_written_nlp(n):
    """Same unknowns, parameters and rows in the same order; objective, rows, their Jacobian and
    the Hessian of the Lagrangian equal to the last bit at random points."""
    t = nt.MODEL.transcribe(n)
    x, p, f, g = _hand_written_program(n)
    assert [str(s) for s in ca.vertsplit(t.x)] == [str(s) for s in ca.vertsplit(x)]
    assert [str(s) for s in ca.vertsplit(t.p)] == [str(s) for s in ca.vertsplit(p)]
    lam_m, lam_r = ca.SX.sym("lam", t.g.shape[0]), ca.SX.sym("lam", g.shape[0])
    mine = ca.Function("m", [t.x, t.p, lam_m], [t.f, t.g, ca.jacobian(t.g, t.x),
                                                ca.hessian(t.f + ca.dot(lam_m, t.g), t.x)[0]])
    ref = ca.Function("r", [x, p, lam_r], [f, g, ca.jacobian(g, x), ca.hessian(f + ca.dot(lam_r, g), x)[0]])
    rng = np.random.default_rng(5)
    for _ in range(3):
        xv, pv, lv = rng.uniform(-2, 2, x.shape[0]), rng.uniform(0.1, 2, p.shape[0]), rng.normal(size=g.shape[0])
        for a, b in zip(mine(xv, pv, lv), ref(xv, pv, lv)):
            a, b = ca.DM(a), ca.DM(b)
            assert a.sparsity() == b.sparsity()
            np.testing.assert_array_equal(_bits(a.nonzeros()), _bits(b.nonzeros()))


def _problems(scenarios):
    yield "readme", README
    yield "pass/block", road(PASS_A, BLOCK_B, v0=3.0)
    yield "pass/block/cut", road(PASS_A, BLOCK_B, CUT_C, v0=3.0)
    yield "static at the start", road(Obstacle(s_in=0.5, t_in=0.0, t_out=3.0, v=0.0))
    for name, p in scenarios.items():
        if p.obstacles:
            yield name, p
    s_line = road(Obstacle(s_in=20.0, t_in=1.0, t_out=9.0, v=1.0))  # a stop line at 10 m
    v = s_line.v_limit.copy()
    v[100] = 0.0
    yield "stop line", s_line.replace(v_max=v)


def test_every_branch_has_the_hand_written_numbers(scenarios):
    """Every pass/yield combination, with and without its static stops and its stop-line rest,
    both margins, both a_end and two objectives: the same numbers bit for bit, or a crossing that
    the hand-written numbers had too (lower above upper, which Ipopt was then handed)."""
    form = FORMULATIONS["nlp_time"]
    compared = crossed = 0
    for label, problem in _problems(scenarios):
        k = len(problem.obstacles)
        line = nt.first_stop_line(problem)
        for decisions in itertools.product((nt.PASS, nt.YIELD), repeat=k):
            statics = frozenset(j for j, (o, d) in enumerate(zip(problem.obstacles, decisions))
                                if d == nt.YIELD and o.v == 0)
            for stops, rest_at, margin in itertools.product({frozenset(), statics}, {None, line},
                                                            (problem.d_beta, nt.MIN_YIELD_GAP)):
                w = nt.branch_windows(problem, decisions, stops, rest_at, margin)
                for a_end, objective in (("zero", "sum_b"), ("free", "normalized_ref")):
                    options = form.check_options({"a_end": a_end, "objective": objective})
                    ref = _hand_written_numbers(problem, w, options, 10.0)
                    try:
                        mine = form.branch_numbers(problem, w, options, 10.0)
                    except CrossedBounds:
                        assert np.any(ref[1] > ref[2]) or np.any(ref[3] > ref[4]), (label, decisions)
                        crossed += 1
                        continue
                    for m, r in zip(mine, ref):
                        np.testing.assert_array_equal(_bits(m), _bits(r), err_msg=f"{label} {decisions} {a_end}")
                    compared += 1
    assert compared > 100, compared
