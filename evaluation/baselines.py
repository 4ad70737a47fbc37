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
from formulations.program import SolverOutput, failed, finish, first_line
from formulations.solvers import SOLVERS, Limits, solver_spec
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
    jerk = jerk_filter_problem(problem, obstacle.v_hat)
    filter_time = time.perf_counter() - t0
    pval, lbx, ubx, lbg, ubg = FORMULATIONS["lp"].numbers(problem, np.asarray(jerk.v_f), objective=objective)
    return _assemble(_program("lp", problem.n), pval, lbg, ubg, lbx, ubx, filter_time, problem.n, sparse)


def qp_data(problem: Problem, objective: str = "sum_b", w_smooth: float = 500.0, sparse: bool = True) -> ConicData:
    """The pseudo-jerk QP of ``problem`` (obstacle filter included, as in :func:`lp_data`)."""
    t0 = time.perf_counter()
    obstacle = obstacle_limit(problem)
    filter_time = time.perf_counter() - t0
    pval, lbx, ubx, lbg, ubg = FORMULATIONS["qp"].numbers(problem, obstacle.v_hat, objective=objective,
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


#: Gurobi's status codes (``GRB.Status``) in words, for the one classifier
#: (:func:`formulations.program.finish`): only OPTIMAL is success.
_GUROBI_STATUS = {1: "loaded", 2: "optimal", 3: "infeasible", 4: "infeasible or unbounded", 5: "unbounded",
                  6: "cutoff", 7: "iteration limit", 8: "node limit", 9: "time limit", 10: "solution limit",
                  11: "interrupted", 12: "numeric trouble", 13: "suboptimal", 14: "in progress",
                  15: "user objective limit", 16: "work limit", 17: "memory limit"}


def gurobi_solve(data: ConicData) -> SolverOutput:
    """Build a Gurobi model from ``data`` and optimise it.

    Returns the :class:`~formulations.program.SolverOutput` every adapter returns: the status
    from the one classifier on Gurobi's status in words (``INF_OR_UNBD`` reads as infeasible
    where every column is boxed, since such a model cannot be unbounded), ``x``, the objective,
    simplex plus barrier iterations, ``solve_time`` = model construction + ``optimize()`` (the
    caller adds the filters and the matrix assembly) and ``extras["runtime_s"]``, Gurobi's own
    ``Runtime`` of ``optimize()`` alone. A Gurobi error (e.g. the size-limited licence) is
    ``failed`` with its text.
    """
    import gurobipy as gp
    from gurobipy import GRB

    t0 = time.perf_counter()
    n_x, none = len(data.h), Limits()
    m = gp.Model(env=_gurobi_env())
    x = m.addMVar(n_x, lb=data.lbx, ub=data.ubx)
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
    except gp.GurobiError as exc:
        return failed(n_x, f"solver error: {exc}", t0, none, 0.0, extras={"runtime_s": float("nan")})
    text = _GUROBI_STATUS.get(int(m.Status), f"status {int(m.Status)}")
    if m.Status == GRB.INF_OR_UNBD and np.all(np.isfinite(data.lbx)) and np.all(np.isfinite(data.ubx)):
        text = "infeasible (Gurobi: infeasible or unbounded; every column is boxed)"
    optimal = m.Status == GRB.OPTIMAL
    iterations = int(m.IterCount) + int(m.BarIterCount)
    return finish(np.asarray(x.X) if optimal else np.full(n_x, np.nan), float(m.ObjVal) if optimal else float("nan"),
                  optimal, text, iterations, t0, none, 0.0, extras={"runtime_s": float(m.Runtime)})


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
              constraint_tol: float = 1e-8) -> SolverOutput:
        """The :class:`~formulations.program.SolverOutput` of one SLSQP run.

        By default the same problem and guess as jerkplan's NLP (the first obstacle-filtered
        limit of the safe model, the LP's solution as start). ``obstacle_model``, ``init``
        (``"lp"`` or ``"paper"``: ``v = `` the obstacle-filtered limit, ``a = 0``) and
        ``objective`` are the NLP's options of the same names; ``constraint_tol`` is NLOPT's
        tolerance on every row (the authors' code: 1e-5, with ``xtol_rel = 1e-5``).

        ``x`` is ``[b, a, v]``, ``b = v^2`` rebuilt from the solver's ``[v, a]``. The status comes
        from the one classifier on NLOPT's result in words (:data:`_NLOPT_RESULTS`: success only
        for SUCCESS, STOPVAL, FTOL and XTOL; MAXTIME is the time limit ``maxtime`` hit); an NLOPT
        exception (RoundoffLimited, ...) is ``failed`` with its text. ``solve_time`` is NLOPT's
        call, ``iterations`` ``None`` (NLOPT counts evaluations, not SLSQP iterations);
        ``extras`` holds ``nlopt_result`` (the code, or the exception's text), ``evaluations``,
        ``callback_s`` (the time in the callbacks) and ``filter_time_s`` (the obstacle filter's).
        """
        import nlopt

        n = problem.n
        t0 = time.perf_counter()
        obstacle = obstacle_limit(problem, obstacle_model)
        filter_time = time.perf_counter() - t0
        v_hat = np.asarray(obstacle.v_hat)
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
        limits = Limits(time_limit=float(maxtime))
        t1 = time.perf_counter()
        try:
            x = np.asarray(opt.optimize(np.clip(x0, lbx, ubx)))
            code = int(opt.last_optimize_result())
            obj = float(opt.last_optimum_value())
        except Exception as exc:  # nlopt raises RoundoffLimited etc.: a status, not a traceback
            out = failed(3 * n, f"solver error: {first_line(exc)}", t1, limits, 0.0)
            out.extras.update(nlopt_result=str(exc), evaluations=opt.get_numevals(), callback_s=callback_s[0],
                              filter_time_s=filter_time)
            return out
        x = np.concatenate([x[:n] ** 2, x[n:], x[:n]])
        return finish(x, obj, code in _NLOPT_SUCCESS, _NLOPT_RESULTS.get(code, f"result {code}"), None, t1, limits,
                      0.0, extras={"nlopt_result": code, "evaluations": opt.get_numevals(),
                                   "callback_s": callback_s[0], "filter_time_s": filter_time})


#: NLOPT's result codes in words (nlopt.h); the MAXTIME one names the time limit, which
#: :class:`formulations.solvers.Limits` reads.
_NLOPT_RESULTS = {1: "success", 2: "stopval reached", 3: "ftol reached", 4: "xtol reached",
                  5: "maxeval reached (evaluation limit)", 6: "time limit reached (nlopt maxtime)",
                  -1: "failure", -2: "invalid arguments", -3: "out of memory", -4: "roundoff limited",
                  -5: "forced stop"}
#: The codes that mean a converged point.
_NLOPT_SUCCESS = (1, 2, 3, 4)
