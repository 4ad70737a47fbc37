"""The paper's baselines (evaluation/baselines.py) return the one SolverOutput of every adapter:
status from the one classifier, message in the solver's words, iterations, times, extras."""

from __future__ import annotations

import numpy as np
import pytest

from formulations import FORMULATIONS, solve
from formulations.nlp import _ipopt_call
from formulations.program import SolverOutput
from problems.problem import Problem
from problems.scenario import load_scenario

SMALL = Problem.uniform(0.5, 40, v_max=np.r_[np.full(25, 6.0), np.full(15, 3.0)], a_min=-1.0, a_max=1.0,
                        j_min=-0.8, j_max=0.8, v0=2.0, a0=0.0)


def test_gurobi_returns_a_solver_output_on_the_identical_lp():
    pytest.importorskip("gurobipy", reason="gurobipy is not installed: pip install -e '.[baselines]'")
    from evaluation import baselines

    p = load_scenario("normal")
    out = baselines.gurobi_solve(baselines.lp_data(p))
    assert isinstance(out, SolverOutput) and out.status == "solved" and out.message == "optimal", out.message
    ref = solve(p, "lp", solver="highspy")
    assert out.objective == pytest.approx(ref.objective, rel=1e-9)
    assert out.iterations > 0 and out.success and out.limit_hit == ""
    assert 0.0 < out.extras["runtime_s"] <= out.solve_time
    np.testing.assert_allclose(out.x, ref.b, atol=1e-6 * max(1.0, float(np.max(ref.b))))


def test_gurobi_calls_a_boxed_lp_without_a_point_infeasible():
    """a_0 fixed at 50 m/s^2 where b_1 <= v_max^2: no point; every column is boxed, so Gurobi's
    'infeasible or unbounded', if it says that, reads as infeasible too."""
    pytest.importorskip("gurobipy", reason="gurobipy is not installed: pip install -e '.[baselines]'")
    from evaluation import baselines

    d = baselines.lp_data(SMALL)
    d.lba[0] = d.uba[0] = 50.0
    out = baselines.gurobi_solve(d)
    assert out.status == "infeasible" and out.message.startswith("infeasible"), out.message
    assert np.all(np.isnan(out.x)) and np.isnan(out.objective)


def test_nlopt_returns_a_solver_output_at_ipopts_optimum():
    pytest.importorskip("nlopt", reason="nlopt is not installed: pip install -e '.[baselines]'")
    from evaluation.baselines import NloptSLSQP

    out = NloptSLSQP(SMALL.n).solve(SMALL, xtol_rel=1e-8)
    assert isinstance(out, SolverOutput) and out.status == "solved", (out.message, out.extras)
    assert out.message in ("success", "ftol reached", "xtol reached") and out.iterations is None
    ref = solve(SMALL, "nlp")
    assert out.objective == pytest.approx(ref.objective, rel=1e-6)
    n = SMALL.n
    np.testing.assert_array_equal(out.x[:n], out.x[2 * n:] ** 2)  # [b, a, v] with b = v^2
    assert out.extras["evaluations"] > 0 and out.extras["filter_time_s"] >= 0.0
    assert 0.0 <= out.extras["callback_s"] <= out.solve_time


def test_nlopt_past_its_time_limit_is_failed_with_the_limit_named():
    pytest.importorskip("nlopt", reason="nlopt is not installed: pip install -e '.[baselines]'")
    from evaluation.baselines import NloptSLSQP

    out = NloptSLSQP(SMALL.n).solve(SMALL, xtol_rel=1e-14, maxtime=1e-4)
    assert out.status == "failed" and out.limit_hit.startswith("time limit 0.0001 s"), (out.message, out.limit_hit)


def test_ipopt_returns_a_solver_output():
    """formulations/nlp.py's Ipopt call: the same output as the LP/QP adapters, multipliers too;
    its iteration limit is named."""
    nlp = FORMULATIONS["nlp"]
    spec = nlp.spec("ipopt")
    pval, lbx, ubx, lbg, ubg = nlp.numbers(SMALL, SMALL.v_limit)
    x0 = np.concatenate([np.minimum(SMALL.v_limit, 2.0), np.zeros(SMALL.n)])
    x0 = np.clip(x0, lbx, ubx)
    program, _ = nlp.compiled(SMALL.n, spec, None)
    out = _ipopt_call(program, spec, x0, pval, lbx, ubx, lbg, ubg, SMALL.n)
    assert isinstance(out, SolverOutput) and out.status == "solved" and out.message == "Solve_Succeeded"
    assert out.iterations > 0 and out.solve_time > 0 and out.lam_x.shape == (2 * SMALL.n,)
    assert out.lam_g.shape == lbg.shape and out.objective == pytest.approx(solve(SMALL, "nlp").objective, rel=1e-8)
    program, _ = nlp.compiled(SMALL.n, spec, {"max_iter": 2})
    out = _ipopt_call(program, spec, x0, pval, lbx, ubx, lbg, ubg, SMALL.n)
    assert out.status == "failed" and out.limit_hit == "iteration limit 2 reached", (out.message, out.limit_hit)
