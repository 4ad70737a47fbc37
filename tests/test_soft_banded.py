"""lp_soft's b-only form with soft rows, derived from its model (``banded_ipm.slacks_eliminated``),
against the form it replaced, which stated its rows and bounds by hand (kept here as the reference)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from formulations import FORMULATIONS, SOLVERS
from formulations.banded_ipm import BandedIPMProgram, slacks_eliminated
from formulations.lp import prefilter
from formulations.soft_lp import MODEL
from problems import native
from problems.model import (INITIAL_ACCELERATION, NONNEGATIVE_SPEED, SLACK_BOUNDS, TERMINAL_ACCELERATION, Block,
                            Model, Numbers, dynamics, initial_speed)
from problems.problem import Problem
from problems.scenario import builtin_scenarios, load_scenario
from problems.symbolic import SymbolicGrid

pytestmark = pytest.mark.skipif(not SOLVERS["banded_ipm"].available() and native.compiler() is None,
                                reason="no C compiler on this machine")


# ------------------------------------------------------------------ the hand-written form it replaced
def _old_rows(n: int, a_end: str):
    """``x, p, f, g, soft`` as ``SoftLP._compile_banded`` wrote them: rows ``[a_0, a, jerk, b]``."""
    G = SymbolicGrid(n)
    wv, wa, wj = ca.SX.sym("wv"), ca.SX.sym("wa"), ca.SX.sym("wj")
    p = ca.vertcat(G.ds, G.v_f, G.w, wv, wa, wj)
    a = G.accel_of_b()
    if a_end == "free":
        a = ca.vertcat(a[:-1], a[-2])
    g = ca.vertcat(a[0], a, (a[1:] - a[:-1]) * G.v_f[:-1] / G.ds, G.b)
    soft = ca.vertcat(0, ca.repmat(wa, n, 1), ca.repmat(wj, n - 1, 1), ca.repmat(wv, n, 1))
    return G.b, p, G.progress(), g, soft


def _old_bounds(problem: Problem, v_c: np.ndarray):
    """``lbg, ubg, lbx, ubx`` as ``soft_lp._banded_bounds`` wrote them."""
    n = problem.n
    lbx, ubx = np.zeros(n), np.full(n, np.inf)
    lbx[0] = ubx[0] = problem.v0**2
    lbg = np.concatenate([[problem.a0], problem.a_min, problem.j_min[:-1], np.full(n, -np.inf)])
    ubg = np.concatenate([[problem.a0], problem.a_max, problem.j_max[:-1], v_c**2])
    return lbg, ubg, lbx, ubx


def _to_new(n: int) -> np.ndarray:
    """The old rows' indices in the derived order ``[a_0, jerk, a, b]``."""
    return np.concatenate([[0], 1 + n + np.arange(n - 1), 1 + np.arange(n), 2 * n + np.arange(n)])


def _random_problem(rng, n: int) -> tuple[Problem, Numbers]:
    s = np.concatenate([[0.0], np.cumsum(rng.uniform(1e-3, 2.0, n - 1))])
    v_max = rng.uniform(0.0, 20.0, n)
    p = Problem(s=s, v_max=v_max, a_min=rng.uniform(-3.0, -0.1, n),
                a_max=rng.uniform(0.1, 2.0, n), j_min=rng.uniform(-2.0, -0.1, n), j_max=rng.uniform(0.1, 2.0, n),
                v0=float(rng.uniform(0.0, v_max[0])), a0=float(rng.uniform(-0.1, 0.1)))
    ctx = Numbers(ceiling=rng.uniform(0.0, 20.0, n), weights=rng.uniform(0.0, 2.0, n),
                  v_f=rng.uniform(0.0, 20.0, n), w_slack=tuple(rng.uniform(1.0, 1e5, 3)))
    return p, ctx


def _rel(x, y) -> float:
    scale = np.maximum(np.abs(x), np.abs(y))
    with np.errstate(invalid="ignore"):  # inf - inf: equal where both_inf says so
        d = np.abs(x - y)
    both_inf = np.isinf(x) & np.isinf(y) & (np.sign(x) == np.sign(y))
    return float(np.max(np.where(both_inf | (d == 0), 0.0, d / np.where(scale > 0, scale, 1.0)), initial=0.0))


@pytest.mark.parametrize("a_end", ["zero", "free"])
@pytest.mark.parametrize("n", [3, 4, 50, 300])
def test_derived_rows_and_bounds_are_the_hand_written_ones(n, a_end):
    """On random numbers: the same rows (values and coefficients in b), soft weights, objective
    and bounds as the hand-written form, to 1e-15 relative (the jerk bounds are j ds / ds)."""
    rng = np.random.default_rng(n + (a_end == "free"))
    new = slacks_eliminated(MODEL.transcribe(n), a_end)
    x, p, f, g, soft = _old_rows(n, a_end)
    old_fn = ca.Function("old", [x, p], [g, ca.jacobian(g, x), soft, ca.gradient(f, x)])
    new_fn = ca.Function("new", [new.x, new.p], [new.g, ca.jacobian(new.g, new.x), new.soft, ca.gradient(new.f, new.x)])
    perm = _to_new(n)
    assert new.g.shape[0] == perm.size
    for _ in range(5):
        prob, ctx = _random_problem(rng, n)
        ctx = Numbers(**{**ctx.__dict__, "a_end": a_end})
        pval, lbx, ubx, lbg, ubg = MODEL.numbers(prob, ctx)
        b = rng.uniform(0.0, 400.0, n)
        go, jo, so, fo = (np.asarray(ca.DM(v)) for v in old_fn(b, pval))
        gn, jn, sn, fn = (np.asarray(ca.DM(v)) for v in new_fn(b, pval))
        assert _rel(gn.ravel(), go.ravel()[perm]) <= 1e-15
        assert _rel(jn, jo[perm]) <= 1e-15
        np.testing.assert_array_equal(sn.ravel(), so.ravel()[perm])
        np.testing.assert_array_equal(fn, fo)
        lg_new, ug_new, lx_new, ux_new = new.bounds(pval, lbx, ubx, lbg, ubg)
        lg_old, ug_old, lx_old, ux_old = _old_bounds(prob, ctx.ceiling)
        assert _rel(lg_new, lg_old[perm]) <= 1e-15 and _rel(ug_new, ug_old[perm]) <= 1e-15
        np.testing.assert_array_equal(lx_new, lx_old)
        np.testing.assert_array_equal(ux_new, ux_old)


def _one_slack_model(rows, lo_hi):
    """A soft-acceleration model whose two rows of ``sa`` are ``rows(G)`` with bounds ``lo_hi``."""
    block = Block("soft acceleration", rows=rows, bounds=lambda p, c: lo_hi(p),
                  cost=lambda G: G.w_slack_a * ca.sum1(G.sa))
    return Model(unknowns=("b", "a", "sa"), params=("ds", "w", "w_slack_a"),
                 blocks=(dynamics(), NONNEGATIVE_SPEED, initial_speed("b"), INITIAL_ACCELERATION,
                         TERMINAL_ACCELERATION, block, SLACK_BOUNDS[1]))


def test_a_model_that_is_not_l1_soft_is_refused():
    """No slacks (the QP), two different rows for one slack, or a slack that would loosen both
    sides of a row: each is refused, not turned into a wrong soft row."""
    from formulations.qp import MODEL as QP_MODEL

    with pytest.raises(ValueError, match="slacks"):
        slacks_eliminated(QP_MODEL.transcribe(5))
    both = lambda p: (np.concatenate([np.full(p.n, -np.inf), p.a_min]), np.concatenate([p.a_max, np.full(p.n, np.inf)]))
    differ = _one_slack_model(lambda G: ca.vertcat(G.a - G.sa, 2 * G.a + G.sa), both)
    with pytest.raises(ValueError, match="same expression"):
        slacks_eliminated(differ.transcribe(5))
    # a_min on the row a - sa too: sa >= 0 loosens only its upper side
    lower_too = lambda p: (np.concatenate([p.a_min, p.a_min]), np.concatenate([p.a_max, np.full(p.n, np.inf)]))
    two_sided = _one_slack_model(lambda G: ca.vertcat(G.a - G.sa, G.a + G.sa), lower_too)
    prob = Problem.uniform(1.0, 5, v_max=5.0, v0=1.0, a_min=-1.0, a_max=1.0, j_min=-1.0, j_max=1.0)
    ctx = Numbers(ceiling=prob.v_limit, weights=np.ones(5), w_slack=(1.0, 1.0, 1.0))
    form = slacks_eliminated(two_sided.transcribe(5))
    with pytest.raises(ValueError, match="one side"):
        form.bounds(*two_sided.numbers(prob, ctx))
    good = _one_slack_model(lambda G: ca.vertcat(G.a - G.sa, G.a + G.sa), both)
    lbg, ubg, _, _ = slacks_eliminated(good.transcribe(5)).bounds(*good.numbers(prob, ctx))
    np.testing.assert_array_equal(lbg, [0.0, *prob.a_min])  # [a_0 hard (a0 = 0), a soft]
    np.testing.assert_array_equal(ubg, [0.0, *prob.a_max])


@pytest.mark.parametrize("a_end", ["zero", "free"])
@pytest.mark.parametrize("name", sorted(builtin_scenarios()))
def test_solves_are_those_of_the_hand_written_form(name, a_end):
    """Every built-in, both terminal conditions: the derived program's objective and b are the
    hand-written one's to 1e-9 relative, in as many iterations."""
    prob = load_scenario(name)
    n, spec, lp_soft = prob.n, SOLVERS["banded_ipm"], FORMULATIONS["lp_soft"]
    obstacle, jerk, _ = prefilter(prob)
    v_ref = np.asarray(jerk.v_f, dtype=float)
    v_c = np.minimum(v_ref, obstacle.v_hat)
    options = {**lp_soft.defaults, "a_end": a_end}
    pval, lbx, ubx, lbg, ubg = MODEL.numbers(prob, lp_soft.context(prob, v_c, options, v_ref))
    x, p, f, g, soft = _old_rows(n, a_end)
    old = BandedIPMProgram(x, p, f, g, spec, "lp", soft=soft)
    program, _ = lp_soft.compiled(n, spec, None, a_end)
    ref = old.solve(pval, *_old_bounds(prob, v_c), loose=not jerk.feasible)
    out = program.solve(pval, *program.form.bounds(pval, lbx, ubx, lbg, ubg), loose=not jerk.feasible)
    assert ref.success and out.success, (ref.message, out.message)
    assert abs(out.objective - ref.objective) <= 1e-9 * abs(ref.objective)
    np.testing.assert_allclose(out.x, ref.x, rtol=1e-9, atol=1e-9 * np.max(np.abs(ref.x)))
    assert out.iterations == ref.iterations
