"""One solver interface: the matrices extracted once (formulations/program.py) are those of the
CasADi description, and every LP/QP adapter returns the same SolverOutput, its fields filled."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from formulations import FORMULATIONS
from formulations.base import obstacle_limit
from formulations.conic import ConicProgram
from formulations.lp import prefilter
from formulations.program import ProgramData, SolverOutput, extract
from formulations.proxsuite_direct import ProxsuiteProgram
from formulations.solvers import SOLVERS
from formulations.status import conic_status
from problems.problem import Problem
from problems.scenario import load_scenario
from problems.symbolic import SymbolicGrid

NORMAL = load_scenario("normal")


def _need(name):
    if not SOLVERS[name].available():
        pytest.skip(f"{name} is not installed here")


def _lp(problem, solver):
    lp = FORMULATIONS["lp"]
    program, _ = lp.compiled(problem.n, lp.spec(solver), None)
    _, jf, _ = prefilter(problem)
    pval, lbx, ubx, lbg, ubg = FORMULATIONS["lp"].numbers(problem, np.asarray(jf.v_f))
    return program, (pval, lbg, ubg, lbx, ubx)


def _qp(problem, solver):
    qp = FORMULATIONS["qp"]
    program, _ = qp.compiled(problem.n, qp.spec(solver), None)
    pval, lbx, ubx, lbg, ubg = FORMULATIONS["qp"].numbers(problem, obstacle_limit(problem).v_hat, objective="sum_b",
                                                            w_smooth=500.0)
    return program, (pval, lbg, ubg, lbx, ubx)


# ------------------------------------------------------------------ the one extraction
@pytest.mark.parametrize("make", [_lp, _qp], ids=["lp", "qp"])
def test_the_matrices_are_the_finite_differences_of_the_description(make):
    """On normal's LP and QP (N = 300, through a CasADi conic adapter): central differences of
    f and g (exact for a quadratic, up to round-off) give A's columns and the gradient H x + h;
    g(x) = A x + g0 and f(x) - f(0) = x'Hx/2 + h'x at a random point."""
    _need("piqp")
    program, (pval, *_) = make(NORMAL, "piqp")
    data = program.data
    assert isinstance(data, ProgramData)
    H, h, A, g0 = data(pval)
    H, A = np.asarray(ca.DM(H)), np.asarray(ca.DM(A))  # dense: 600 x 600 at most
    fg = data.expressions()
    rng = np.random.default_rng(7)
    x = rng.uniform(0.0, 20.0, data.n_x)  # b in m^2/s^2 (and a in m/s^2 for the QP)
    f_at = lambda z: float(fg(z, pval)[0])  # noqa: E731
    g_at = lambda z: np.asarray(fg(z, pval)[1]).ravel()  # noqa: E731
    np.testing.assert_allclose(g_at(x), A @ x + g0, rtol=1e-12, atol=1e-9)
    assert f_at(x) - f_at(np.zeros(data.n_x)) == pytest.approx(0.5 * x @ H @ x + h @ x, rel=1e-12, abs=1e-9)
    # a central difference is exact for a quadratic at any step: a step of 1 keeps the round-off
    # of f (~1e9 here: w_smooth times squared second differences) to a few ulps of it over 2
    eps, ulp = 1.0, np.finfo(float).eps
    for j in rng.choice(data.n_x, 12, replace=False):
        e = np.zeros(data.n_x)
        e[j] = eps
        gp, gm = g_at(x + e), g_at(x - e)
        np.testing.assert_allclose((gp - gm) / (2 * eps), A[:, j], rtol=0,
                                   atol=8 * ulp * np.max(np.abs(np.concatenate([gp, gm]))), err_msg=f"column {j}")
        fp, fm = f_at(x + e), f_at(x - e)
        assert (fp - fm) / (2 * eps) == pytest.approx((H @ x + h)[j], rel=0, abs=8 * ulp * max(abs(fp), abs(fm)))
    assert data.linear == (make is _lp) and data.H_sparsity.nnz() == (0 if make is _lp else np.count_nonzero(H))


def test_every_lp_adapter_gets_the_same_matrices():
    """The matrices of normal's LP are the same numbers whichever adapter compiled it (one
    extraction, not one per adapter)."""
    names = [s for s in ("highs", "highspy", "banded_simplex", "banded_ipm", "proxqp") if SOLVERS[s].available()]
    if len(names) < 2:
        pytest.skip("fewer than two LP adapters here")
    ref = None
    for name in names:
        program, (pval, *_) = _lp(NORMAL, name)
        H, h, A, g0 = program.data(pval)
        got = (np.asarray(ca.DM(A)), h, g0, H.nnz())
        if ref is None:
            ref = got
            continue
        for a, b in zip(got[:3], ref[:3]):
            np.testing.assert_array_equal(a, b, err_msg=name)
        assert got[3] == ref[3] == 0, name


def test_the_matrices_are_evaluated_only_when_the_parameters_change():
    G = SymbolicGrid(5)
    data = extract(G.b, G.w, G.progress(), G.b[1:] - G.b[:-1], "test", linear=True)
    w = np.ones(5)
    first = data(w)
    assert data(w.copy()) is first  # same numbers: the kept matrices
    second = data(2 * w)
    assert second is not first and np.array_equal(second.h, 2 * first.h)
    np.testing.assert_array_equal(second.a_values, first.a_values)  # A does not depend on w


def test_extract_refuses_what_the_solver_cannot_take():
    G = SymbolicGrid(5)
    rows = G.b[1:] - G.b[:-1]
    with pytest.raises(ValueError, match="solverX solves linear programs only"):
        extract(G.b, G.w, G.progress() + ca.sumsqr(G.b), rows, "solverX", linear=True)
    with pytest.raises(ValueError, match="at most quadratic"):
        extract(G.b, G.w, ca.sum1(G.b ** 3), rows, "solverX")
    with pytest.raises(ValueError, match="rows linear"):
        extract(G.b, G.w, G.progress(), G.b[1:] * G.b[:-1], "solverX")


# ------------------------------------------------------------------ one output type
LP_SOLVERS = FORMULATIONS["lp"].solvers
QP_SOLVERS = FORMULATIONS["qp"].solvers


def _check_output(out, program, spec, n_x, ref_objective, solved=True):
    assert type(out) is SolverOutput
    assert isinstance(out.message, str) and out.message
    assert out.x.shape == (n_x,) and np.all(np.isfinite(out.x))
    assert out.iterations is None or (isinstance(out.iterations, int) and out.iterations >= 0)
    assert 0.0 < out.solve_time < 60.0 and out.build_time == program.build_time > 0.0
    assert conic_status(spec, out) == (out.status, f"{spec.name}: {out.message}")
    if not solved:  # the solver's own "not quite" is a failure, with its point still returned
        assert out.status == "failed" and not out.success, out.message
        return
    assert out.status == "solved" and out.success and not out.limit_hit, out.message
    assert out.objective == pytest.approx(ref_objective, rel=1e-6)
    # multipliers in the caller's layout from CasADi's plugins and ProxQP, none from the others
    duals = isinstance(program, (ConicProgram, ProxsuiteProgram))
    for lam, size in ((out.lam_x, n_x), (out.lam_g, program.n_g)):
        assert (lam is not None) == duals, spec.name
        assert lam is None or (isinstance(lam, np.ndarray) and lam.shape == (size,) and np.all(np.isfinite(lam)))


def _stationarity(program, pval, out):
    """The KKT stationarity residual H x + h + A' lam_g + lam_x (CasADi's sign convention),
    relative to the size of h (the objective's weights)."""
    H, h, A, _ = program.data(pval)
    H, A = np.asarray(ca.DM(H)), np.asarray(ca.DM(A))
    r = H @ out.x + h + A.T @ out.lam_g + out.lam_x
    return float(np.max(np.abs(r)) / max(1.0, np.max(np.abs(h))))


@pytest.mark.parametrize("name", LP_SOLVERS)
def test_every_lp_adapter_returns_a_solver_output(name):
    """normal's LP through each adapter directly: the same type, every field filled, the same
    objective (highspy's, to 1e-6 relative: the interior points stop at a certified 1e-8 gap);
    where multipliers come back they satisfy stationarity."""
    _need(name)
    _need("highspy")
    ref_program, numbers = _lp(NORMAL, "highspy")
    ref = ref_program.solve(*numbers)
    program, numbers = _lp(NORMAL, name)
    out = program.solve(*numbers)
    _check_output(out, program, SOLVERS[name], NORMAL.n, ref.objective)
    assert out.iterations is not None or name in ("piqp", "clp"), "the solver reports its iterations"
    if out.status == "solved" and out.lam_x is not None and out.lam_g is not None:
        assert _stationarity(program, numbers[0], out) < 1e-6, name


@pytest.mark.parametrize("name", QP_SOLVERS)
def test_every_qp_adapter_returns_a_solver_output(name):
    _need(name)
    _need("piqp")
    ref_program, numbers = _qp(NORMAL, "piqp")
    ref = ref_program.solve(*numbers)
    program, numbers = _qp(NORMAL, name)
    if name == "banded_ipm":  # its QP is in b alone (rows a_0 .. a_{N-2}), as formulations.qp calls it
        n = NORMAL.n
        pval, lbg, ubg, lbx, ubx = numbers
        numbers = (pval, lbx[n:2 * n - 1], ubx[n:2 * n - 1], lbx[:n], ubx[:n])
        n_x = n
    else:
        n_x = 2 * NORMAL.n
    out = program.solve(*numbers)
    # OSQP stops "solved inaccurate" on normal's QP (as solve(NORMAL, "qp", solver="osqp") does)
    _check_output(out, program, SOLVERS[name], n_x, ref.objective, solved=name != "osqp")
    if out.status == "solved" and out.lam_x is not None and out.lam_g is not None:
        assert _stationarity(program, numbers[0], out) < 1e-6, name


@pytest.mark.parametrize("name", ["highs", "highspy", "banded_simplex", "banded_ipm", "piqp", "proxqp", "hpipm"])
def test_an_infeasible_lp_is_a_status_in_the_same_output(name):
    """0.5 m to stop from 3 m/s with |a| <= 1 (it needs 4.5 m), handed to the adapter directly
    (the formulations' pre-check would refuse it first): never 'solved', the same type."""
    _need(name)
    p = Problem.uniform(0.05, 11, v_max=3.0, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8, v0=3.0)
    v_f = np.full(p.n, 3.0)
    v_f[-1] = 0.0
    lp = FORMULATIONS["lp"]
    program, _ = lp.compiled(p.n, lp.spec(name), None)
    pval, lbx, ubx, lbg, ubg = FORMULATIONS["lp"].numbers(p, v_f)
    out = program.solve(pval, lbg, ubg, lbx, ubx)
    assert type(out) is SolverOutput and out.x.shape == (p.n,)
    assert out.status in ("infeasible", "failed") and out.message, out.message
    assert out.solve_time > 0.0 and out.build_time == program.build_time
