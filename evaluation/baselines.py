"""The paper's baselines on the *identical* problems, plus a direct HiGHS path with warm start.

* :func:`lp_data` / :func:`qp_data` assemble the filtered LP / pseudo-jerk QP exactly as
  :mod:`formulations.lp` / :mod:`formulations.qp` do (same filters, same compiled
  :class:`formulations.conic.ConicProgram` data function ``p -> (H, h, A, g0)``, same bounds),
  so every solver sees the same matrices.
* :func:`gurobi_solve`: Gurobi (``gurobipy``) on those matrices.
* :class:`NloptSLSQP`: NLOPT ``LD_SLSQP`` on the exact NLP of :mod:`formulations.nlp` (same
  variables ``[b, a, v]``, rows, bounds and initial guess), with exact gradients and dense
  Jacobians from CasADi, as the authors' code does.
* :class:`HighsDirectLP`: the filtered LP through ``highspy`` directly, keeping the simplex
  basis between calls (the receding-horizon warm start).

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
from formulations.base import objective_weights, state_bounds
from formulations.solvers import solver_spec
from problems.jerk_filter import jerk_filter_problem
from problems.obstacle_filter import velocity_limit_filter
from problems.problem import Problem
from problems.symbolic import SymbolicGrid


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
    form = FORMULATIONS[formulation]
    program, _ = form.compiled(n, solver_spec(form.default_solver, form.klass), None)
    return program


def _csc(m: ca.DM):
    import scipy.sparse as sp

    return sp.csc_matrix(m.sparse())


def lp_data(problem: Problem, objective: str = "sum_b", sparse: bool = True) -> ConicData:
    """The filtered LP of ``problem`` (filters included, timed in ``filter_time``)."""
    n = problem.n
    t0 = time.perf_counter()
    obstacle = velocity_limit_filter(problem)
    jerk = jerk_filter_problem(problem, obstacle.v_limit)
    filter_time = time.perf_counter() - t0
    v_f = np.asarray(jerk.v)
    pval = np.concatenate([problem.ds, v_f, objective_weights(problem, objective)])
    lb_b, ub_b, lb_a, ub_a = state_bounds(problem, v_f)
    ds = problem.ds
    lbg = np.concatenate([np.zeros(n - 1), problem.j_min[:-1] * ds])
    ubg = np.concatenate([np.zeros(n - 1), problem.j_max[:-1] * ds])
    return _assemble(_program("lp", n), pval, lbg, ubg, np.concatenate([lb_b, lb_a]), np.concatenate([ub_b, ub_a]),
                     filter_time, n, sparse)


def qp_data(problem: Problem, objective: str = "sum_b", w_smooth: float = 500.0, sparse: bool = True) -> ConicData:
    """The pseudo-jerk QP of ``problem`` (obstacle filter included)."""
    n = problem.n
    t0 = time.perf_counter()
    obstacle = velocity_limit_filter(problem)
    filter_time = time.perf_counter() - t0
    pval = np.concatenate([problem.ds, objective_weights(problem, objective), [float(w_smooth)]])
    lb_b, ub_b, lb_a, ub_a = state_bounds(problem, obstacle.v_limit)
    zeros = np.zeros(n - 1)
    return _assemble(_program("qp", n), pval, zeros, zeros, np.concatenate([lb_b, lb_a]),
                     np.concatenate([ub_b, ub_a]), filter_time, n, sparse)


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


def gurobi_solve(data: ConicData) -> tuple[str, float, np.ndarray, float]:
    """Build a Gurobi model from ``data`` and optimise it: ``(status, objective, x, solver_s)``.

    ``solver_s`` is the time of model construction + ``optimize()`` (the caller adds the
    filters and the matrix assembly).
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
        return f"failed: {exc}", float("nan"), np.full(len(data.h), np.nan), time.perf_counter() - t0
    elapsed = time.perf_counter() - t0
    if m.Status == GRB.OPTIMAL:
        return "solved", float(m.ObjVal), np.asarray(x.X), elapsed
    status = "infeasible" if m.Status in (GRB.INFEASIBLE, GRB.INF_OR_UNBD) else "failed"
    return status, float("nan"), np.full(len(data.h), np.nan), elapsed


# ------------------------------------------------------------------------------------ HiGHS
class HighsDirectLP:
    """The filtered LP for one grid size through ``highspy``; optional simplex warm start.

    ``solve(problem, warm=True)`` re-uses the basis of the previous call (a receding-horizon
    re-solve after a small change); ``warm=False`` starts from scratch.
    """

    def __init__(self, presolve: str = "off"):
        import highspy

        from formulations.solvers import quiet_output

        self._hs = highspy
        with quiet_output():  # the constructor prints a banner
            self.h = highspy.Highs()
        self.h.setOptionValue("output_flag", False)
        self.h.setOptionValue("presolve", presolve)
        self.h.setOptionValue("primal_feasibility_tolerance", 1e-9)
        self.h.setOptionValue("dual_feasibility_tolerance", 1e-9)
        self.basis = None

    def solve(self, problem: Problem, warm: bool = False) -> tuple[str, float, np.ndarray, float, float]:
        """``(status, objective, x, filter_s, solve_s)``."""
        data = lp_data(problem)
        t0 = time.perf_counter()
        hs = self._hs
        lp = hs.HighsLp()
        lp.num_col_ = len(data.h)
        lp.num_row_ = data.A.shape[0]
        lp.col_cost_ = data.h
        lp.col_lower_ = data.lbx
        lp.col_upper_ = data.ubx
        lp.row_lower_ = data.lba
        lp.row_upper_ = data.uba
        lp.a_matrix_.format_ = hs.MatrixFormat.kColwise
        lp.a_matrix_.start_ = data.A.indptr
        lp.a_matrix_.index_ = data.A.indices
        lp.a_matrix_.value_ = data.A.data
        self.h.passModel(lp)
        if warm and self.basis is not None:
            self.h.setBasis(self.basis)
        self.h.run()
        ok = self.h.getModelStatus() == hs.HighsModelStatus.kOptimal
        if ok:
            x = np.asarray(self.h.getSolution().col_value)
            obj = float(self.h.getInfo().objective_function_value)
            self.basis = self.h.getBasis()
        else:
            x, obj = np.full(len(data.h), np.nan), float("nan")
        elapsed = time.perf_counter() - t0
        status = "solved" if ok else ("infeasible" if "nfeasible" in self.h.modelStatusToString(
            self.h.getModelStatus()) else "failed")
        return status, obj, x, data.filter_time, elapsed


# ------------------------------------------------------------------------------------ NLOPT
def nlopt_version() -> str:
    import nlopt

    return f"{nlopt.version_major()}.{nlopt.version_minor()}.{nlopt.version_bugfix()}"


class NloptSLSQP:
    """NLOPT ``LD_SLSQP`` on the exact NLP of :mod:`formulations.nlp` for ``n`` points."""

    def __init__(self, n: int):
        import nlopt  # noqa: F401  (fail early when missing)

        G = SymbolicGrid(n)
        self.n = n
        x = ca.vertcat(G.b, G.a, G.v)
        p = ca.vertcat(G.ds, G.w)
        f = G.progress()
        eq = ca.vertcat(G.dynamics(), G.velocity_link())
        jerk = G.jerk_exact_rows()
        self.f = ca.Function("f", [x, p], [f, ca.gradient(f, x)])
        self.eq = ca.Function("eq", [x, p], [eq, ca.densify(ca.jacobian(eq, x))])
        self.jerk = ca.Function("jerk", [x, p], [jerk, ca.densify(ca.jacobian(jerk, x))])

    def solve(self, problem: Problem, xtol_rel: float = 1e-5, maxtime: float = 300.0,
              objective: str = "sum_b") -> tuple[str, float, np.ndarray, float, float, dict]:
        """``(status, objective, x, filter_s, solve_s, info)``; same guess as Ipopt (LP solution)."""
        import nlopt

        n = problem.n
        t0 = time.perf_counter()
        obstacle = velocity_limit_filter(problem)
        filter_time = time.perf_counter() - t0
        v_hat = np.asarray(obstacle.v_limit)
        nlp = FORMULATIONS["nlp"]
        x0, _ = nlp.initial_guess(problem, v_hat, {**nlp.defaults, "objective": objective})
        lb_b, ub_b, lb_a, ub_a = state_bounds(problem, v_hat)
        lb_v, ub_v = np.sqrt(lb_b), v_hat.copy()
        ub_v[0] = problem.v0
        lbx = np.concatenate([lb_b, lb_a, lb_v])
        ubx = np.concatenate([ub_b, ub_a, ub_v])
        ds = problem.ds
        pval = np.concatenate([ds, objective_weights(problem, objective)])
        jl, ju = problem.j_min[:-1] * ds, problem.j_max[:-1] * ds

        def fobj(x, grad):
            fv, gv = self.f(x, pval)
            if grad.size:
                grad[:] = np.asarray(gv).ravel()
            return float(fv)

        def feq(result, x, grad):
            gv, J = self.eq(x, pval)
            result[:] = np.asarray(gv).ravel()
            if grad.size:
                grad[:] = np.asarray(J)

        def fineq(result, x, grad):
            gv, J = self.jerk(x, pval)
            gv, J = np.asarray(gv).ravel(), np.asarray(J)
            m = len(gv)
            result[:m] = gv - ju
            result[m:] = jl - gv
            if grad.size:
                grad[:m] = J
                grad[m:] = -J

        opt = nlopt.opt(nlopt.LD_SLSQP, 3 * n)
        opt.set_lower_bounds(lbx)
        opt.set_upper_bounds(ubx)
        opt.set_min_objective(fobj)
        opt.add_equality_mconstraint(feq, np.full(2 * n - 1, 1e-8))
        opt.add_inequality_mconstraint(fineq, np.full(2 * (n - 1), 1e-8))
        opt.set_xtol_rel(xtol_rel)
        opt.set_maxtime(maxtime)
        t1 = time.perf_counter()
        try:
            x = opt.optimize(np.clip(x0, lbx, ubx))
            code = opt.last_optimize_result()
            status = "solved" if code > 0 and code != nlopt.MAXTIME_REACHED else "failed"
            obj = float(opt.last_optimum_value())
        except Exception as exc:  # nlopt raises RoundoffLimited etc.
            x, obj, status, code = np.full(3 * n, np.nan), float("nan"), "failed", str(exc)
        solve_time = time.perf_counter() - t1
        return status, obj, np.asarray(x), filter_time, solve_time, {"nlopt_result": code,
                                                                     "evaluations": opt.get_numevals()}
