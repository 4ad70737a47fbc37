"""The paper's baselines (Gurobi, NLOPT SLSQP) on the *identical* problems.

* :func:`lp_data` / :func:`qp_data` assemble the filtered LP / pseudo-jerk QP exactly as
  :mod:`formulations.lp` / :mod:`formulations.qp` do (same filters, same compiled
  :class:`formulations.conic.ConicProgram` data function ``p -> (H, h, A, g0)``, the same
  bounds from the formulation's blocks), so every solver sees the same matrices.
* :func:`gurobi_solve`: Gurobi (``gurobipy``) on those matrices.
* :class:`NloptSLSQP`: NLOPT ``LD_SLSQP`` on the exact NLP of :mod:`formulations.nlp` (same
  variables ``[v, a]``, blocks, bounds and initial guess), with exact gradients and dense
  Jacobians from CasADi, as the authors' code does.

Optional packages: each entry point raises :class:`ImportError` when its package is missing;
the benchmark reports such solvers as "not installed".
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from formulations import FORMULATIONS
from formulations.nlp import MODEL as NLP_MODEL
from formulations.solvers import SOLVERS, solver_spec
from problems.jerk_filter import jerk_filter_problem
from formulations.base import obstacle_limit
from problems.problem import Problem


@dataclass
class ConicData:
    """``min 1/2 x'Hx + h'x  s.t.  lba <= A x <= uba, lbx <= x <= ubx`` as numpy/scipy data."""

    H: Any  # scipy.sparse.csc_matrix
    h: np.ndarray
    A: Any  # scipy.sparse.csc_matrix
    lba: np.ndarray
    uba: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    filter_time: float
    n: int


def _program(formulation: str, n: int):
    """The formulation's compiled program on a CasADi conic solver (its data function is the model)."""
    form = FORMULATIONS[formulation]
    name = next(s for s in form.solvers if SOLVERS[s].interface == "conic" and SOLVERS[s].available())
    program, _ = form.compiled(n, solver_spec(name, form.problem_class), None)
    return program


def _csc(m: ca.DM):
    import scipy.sparse as sp

    return sp.csc_matrix(m.sparse())


def lp_data(problem: Problem, objective: str = "sum_b", sparse: bool = True) -> ConicData:
    """The filtered LP of ``problem`` (filters included, timed in ``filter_time``), under the first
    obstacle-filtered limit of the default (safe) obstacle model, as jerkplan's LP starts."""
    t0 = time.perf_counter()
    obstacle = obstacle_limit(problem)
    jerk = jerk_filter_problem(problem, obstacle.v_limit)
    filter_time = time.perf_counter() - t0
    pval, lbx, ubx, lbg, ubg = FORMULATIONS["lp"].numbers(problem, np.asarray(jerk.v), objective=objective)
    return _assemble(_program("lp", problem.n), pval, lbg, ubg, lbx, ubx, filter_time, problem.n, sparse)


def qp_data(problem: Problem, objective: str = "sum_b", w_smooth: float = 500.0, sparse: bool = True) -> ConicData:
    """The pseudo-jerk QP of ``problem`` (obstacle filter included, as in :func:`lp_data`)."""
    t0 = time.perf_counter()
    obstacle = obstacle_limit(problem)
    filter_time = time.perf_counter() - t0
    pval, lbx, ubx, lbg, ubg = FORMULATIONS["qp"].numbers(problem, obstacle.v_limit, objective=objective,
                                                          w_smooth=w_smooth)
    return _assemble(_program("qp", problem.n), pval, lbg, ubg, lbx, ubx, filter_time, problem.n, sparse)


def _assemble(program, pval, lbg, ubg, lbx, ubx, filter_time, n, sparse) -> ConicData:
    H, h, A, g0 = program.data(pval)
    g0 = np.asarray(g0).ravel()
    return ConicData(_csc(H) if sparse else H, np.asarray(h).ravel(), _csc(A) if sparse else A,
                     lbg - g0, ubg - g0, lbx, ubx, filter_time, n)


# ------------------------------------------------------------------------------------ Gurobi
_GRB_ENV = None


def gurobi_version() -> str:
    import gurobipy as gp

    return ".".join(map(str, gp.gurobi.version()))


def _gurobi_env():
    global _GRB_ENV
    if _GRB_ENV is None:
        import gurobipy as gp

        env = gp.Env(empty=True)
        env.setParam("OutputFlag", 0)
        env.start()
        _GRB_ENV = env
    return _GRB_ENV


def gurobi_solve(data: ConicData) -> tuple[str, float, np.ndarray, float, float]:
    """Build a Gurobi model from ``data`` and optimise it.

    Returns ``(status, objective, x, solver_s, runtime_s)``: ``solver_s`` is model construction
    + ``optimize()`` (the caller adds the filters and the matrix assembly), ``runtime_s``
    Gurobi's own ``Runtime`` of ``optimize()`` alone.
    """
    import gurobipy as gp
    from gurobipy import GRB

    t0 = time.perf_counter()
    m = gp.Model(env=_gurobi_env())
    x = m.addMVar(len(data.h), lb=data.lbx, ub=data.ubx)
    Q = 0.5 * data.H if data.H.nnz else None
    m.setMObjective(Q, data.h, 0.0, sense=GRB.MINIMIZE)
    A = data.A.tocsr()
    eq = data.lba == data.uba
    if eq.any():
        m.addMConstr(A[eq], x, "=", data.lba[eq])
    if (~eq).any():
        m.addMConstr(A[~eq], x, ">", data.lba[~eq])
        m.addMConstr(A[~eq], x, "<", data.uba[~eq])
    try:
        m.optimize()
    except gp.GurobiError as exc:  # e.g. the size-limited licence
        return f"failed: {exc}", float("nan"), np.full(len(data.h), np.nan), time.perf_counter() - t0, float("nan")
    elapsed = time.perf_counter() - t0
    if m.Status == GRB.OPTIMAL:
        return "solved", float(m.ObjVal), np.asarray(x.X), elapsed, float(m.Runtime)
    status = "infeasible" if m.Status in (GRB.INFEASIBLE, GRB.INF_OR_UNBD) else "failed"
    return status, float("nan"), np.full(len(data.h), np.nan), elapsed, float(m.Runtime)


# ------------------------------------------------------------------------------------ NLOPT
def nlopt_version() -> str:
    import nlopt

    return f"{nlopt.version_major()}.{nlopt.version_minor()}.{nlopt.version_bugfix()}"


class NloptSLSQP:
    """NLOPT ``LD_SLSQP`` on the exact NLP of :mod:`formulations.nlp` for ``n`` points.

    The variables, objective, rows and bounds are those of the NLP's blocks
    (:data:`formulations.nlp.MODEL`): the dynamics block's rows are the equalities, the exact
    jerk block's the inequalities.
    """

    def __init__(self, n: int):
        import nlopt  # noqa: F401  (fail early when missing)

        t = NLP_MODEL.transcribe(n)
        self.n = n
        x, p, f, g = t.x, t.p, t.f, t.g
        self.eq_rows, self.jerk_rows = t.rows_of("dynamics"), t.rows_of("exact jerk")
        if self.eq_rows.size + self.jerk_rows.size != g.shape[0]:
            raise ValueError("the NLP has rows that are neither dynamics nor exact jerk: NLOPT's split needs them")
        m_eq = self.eq_rows.size
        eq, jerk = g[self.eq_rows.tolist()], g[self.jerk_rows.tolist()]
        self.n_x = x.shape[0]
        self.f = ca.Function("f", [x, p], [f, ca.gradient(f, x)])
        self.eq = ca.Function("eq", [x, p], [eq, ca.densify(ca.jacobian(eq, x))])
        self.jerk = ca.Function("jerk", [x, p], [jerk, ca.densify(ca.jacobian(jerk, x))])
        self.m_eq = m_eq

    def solve(self, problem: Problem, xtol_rel: float = 1e-5, maxtime: float = 300.0,
              objective: str = "sum_b", obstacle_model: str = "safe", init: str = "lp",
              constraint_tol: float = 1e-8) -> tuple[str, float, np.ndarray, float, float, dict]:
        """``(status, objective, x, filter_s, solve_s, info)``.

        By default the same problem and guess as jerkplan's NLP (the first obstacle-filtered
        limit of the safe model, the LP's solution as start). ``obstacle_model``, ``init``
        (``"lp"`` or ``"paper"``: ``v = `` the obstacle-filtered limit, ``a = 0``) and
        ``objective`` are the NLP's options of the same names; ``constraint_tol`` is NLOPT's
        tolerance on every row (the authors' code: 1e-5, with ``xtol_rel = 1e-5``).

        ``x`` is ``[b, a, v]``, ``b = v^2`` rebuilt from the solver's ``[v, a]``; ``info`` has the
        NLOPT result code, the number of objective evaluations and the time in the callbacks.
        """
        import nlopt

        n = problem.n
        t0 = time.perf_counter()
        obstacle = obstacle_limit(problem, obstacle_model)
        filter_time = time.perf_counter() - t0
        v_hat = np.asarray(obstacle.v_limit)
        nlp = FORMULATIONS["nlp"]
        options = nlp.check_options({"objective": objective, "obstacle_model": obstacle_model, "init": init})
        x0, _ = nlp.initial_guess(problem, v_hat, options, obstacle)
        pval, lbx, ubx, lbg, ubg = nlp.numbers(problem, v_hat, objective=objective)
        jl, ju = lbg[self.jerk_rows], ubg[self.jerk_rows]
        callback_s = [0.0]  # time in the callbacks (CasADi's values and dense Jacobians), not in NLOPT

        def fobj(x, grad):
            tc = time.perf_counter()
            fv, gv = self.f(x, pval)
            if grad.size:
                grad[:] = np.asarray(gv).ravel()
            callback_s[0] += time.perf_counter() - tc
            return float(fv)

        def feq(result, x, grad):
            tc = time.perf_counter()
            gv, J = self.eq(x, pval)
            result[:] = np.asarray(gv).ravel()
            if grad.size:
                grad[:] = np.asarray(J)
            callback_s[0] += time.perf_counter() - tc

        def fineq(result, x, grad):
            tc = time.perf_counter()
            gv, J = self.jerk(x, pval)
            gv, J = np.asarray(gv).ravel(), np.asarray(J)
            m = len(gv)
            result[:m] = gv - ju
            result[m:] = jl - gv
            if grad.size:
                grad[:m] = J
                grad[m:] = -J
            callback_s[0] += time.perf_counter() - tc

        opt = nlopt.opt(nlopt.LD_SLSQP, self.n_x)
        opt.set_lower_bounds(lbx)
        opt.set_upper_bounds(ubx)
        opt.set_min_objective(fobj)
        opt.add_equality_mconstraint(feq, np.full(self.m_eq, constraint_tol))
        opt.add_inequality_mconstraint(fineq, np.full(2 * (n - 1), constraint_tol))
        opt.set_xtol_rel(xtol_rel)
        opt.set_maxtime(maxtime)
        t1 = time.perf_counter()
        try:
            x = opt.optimize(np.clip(x0, lbx, ubx))
            code = opt.last_optimize_result()
            status = "solved" if code > 0 and code != nlopt.MAXTIME_REACHED else "failed"
            obj = float(opt.last_optimum_value())
        except Exception as exc:  # nlopt raises RoundoffLimited etc.
            x, obj, status, code = np.full(self.n_x, np.nan), float("nan"), "failed", str(exc)
        solve_time = time.perf_counter() - t1
        x = np.asarray(x)
        x = np.concatenate([x[:n] ** 2, x[n:], x[:n]])
        return status, obj, x, filter_time, solve_time, {"nlopt_result": code, "evaluations": opt.get_numevals(),
                                                         "callback_s": callback_s[0]}
