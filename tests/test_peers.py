"""Solver peers (issue 14): HPIPM, FATROP and ProxQP on the LP and the QP agree with HiGHS / PIQP.

HPIPM and FATROP see the problem in its stage-wise OCP form (formulations/stagewise.py), ProxQP
in the formulation's own form; all must reach the optimum that HiGHS (LP, a simplex: a vertex,
exact to 1e-9) and PIQP (QP, its optimum is unique) reach.
"""

from __future__ import annotations

import numpy as np
import pytest

from formulations import SOLVERS, solve
from problems.problem import Problem
from problems.scenario import load_scenario

PEERS = ("hpipm", "fatrop", "proxqp")
REFERENCE = {"lp": "highs", "qp": "piqp"}
#: relative objective tolerance per peer, measured on the built-ins with margin: HPIPM stops at
#: residuals 1e-8 (objective within 8e-10 of HiGHS on the LP), ProxQP at eps_abs 1e-9 (4e-13);
#: FATROP, an NLP interior point at tol 1e-10, ends 1.3e-8 *below* the LP's optimum: its gap
#: rows hold to its constraint tolerance, and the objective sums 300 speeds squared
RTOL = {"hpipm": 1e-8, "fatrop": 1e-7, "proxqp": 1e-9}


def _need(solver: str) -> None:
    if not SOLVERS[solver].available():
        pytest.skip(f"{solver} is not installed here ({SOLVERS[solver].note})")


@pytest.mark.parametrize("solver", PEERS)
@pytest.mark.parametrize("formulation", ["lp", "qp"])
def test_peer_matches_the_reference_on_normal(formulation, solver):
    _need(solver)
    p = load_scenario("normal")
    ref = solve(p, formulation, solver=REFERENCE[formulation])
    r = solve(p, formulation, solver=solver)
    assert ref.solved and r.status == "solved", r.message
    np.testing.assert_allclose(r.objective, ref.objective, rtol=RTOL[solver],
                               err_msg=f"{formulation}: {solver} vs {ref.solver}")
    # the LP's optimum is not unique in general, but on normal it is pinned by its ceiling
    # except on two ramps; 1e-6 m/s covers the interior points' distance to the vertex
    np.testing.assert_allclose(r.v, ref.v, atol=1e-6, err_msg=f"{formulation}: {solver} speeds vs {ref.solver}")
    # exactly feasible in the exact model (the LP's guarantee; the QP has no jerk row): speed to
    # 1e-6 m/s; FATROP's gaps hold to its tolerance, which the LP's recomputed acceleration
    # differences magnify by 1/ds (1.4e-5 m/s^3 measured): 1e-4 m/s^3
    assert r.metrics.max_v_violation <= 1e-6
    assert r.metrics.max_a_violation <= 1e-6
    if formulation == "lp":
        assert r.metrics.max_jerk_violation <= 1e-4


@pytest.mark.parametrize("solver", PEERS)
def test_peer_with_a_free_last_acceleration(solver):
    """a_end="free" reaches the stage-wise form through the bounds only: the same optimum."""
    _need(solver)
    p = load_scenario("stop")
    for formulation in ("lp", "qp"):
        ref = solve(p, formulation, solver=REFERENCE[formulation], a_end="free")
        r = solve(p, formulation, solver=solver, a_end="free")
        assert r.status == "solved", r.message
        np.testing.assert_allclose(r.objective, ref.objective, rtol=RTOL[solver],
                                   err_msg=f"{formulation} a_end=free: {solver} vs {ref.solver}")


def test_peers_are_in_the_registry_with_their_classes():
    for name in PEERS:
        assert SOLVERS[name].classes == frozenset({"lp", "qp"})
    from formulations import FORMULATIONS

    assert set(PEERS) <= set(FORMULATIONS["lp"].solvers) and set(PEERS) <= set(FORMULATIONS["qp"].solvers)


def test_proxqp_does_not_call_an_infeasible_problem_solved():
    """With its infeasibility test tightened (the default calls normal's feasible LP infeasible),
    an infeasible LP must still not come back solved. The formulations' pre-check would catch
    this one first, so the compiled program is called directly."""
    _need("proxqp")
    from formulations import FORMULATIONS
    from formulations.status import conic_status

    # 0.5 m to stop from 3 m/s with |a| <= 1: impossible (it needs 4.5 m)
    p = Problem.uniform(0.05, 11, v_max=3.0, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8, v0=3.0)
    v_f = np.full(p.n, 3.0)
    v_f[-1] = 0.0
    lp = FORMULATIONS["lp"]
    program, _ = lp.compiled(p.n, lp.spec("proxqp"), None)
    pval, lbx, ubx, lbg, ubg = FORMULATIONS["lp"].numbers(p, v_f)
    status, message = conic_status(SOLVERS["proxqp"], program.solve(pval, lbg, ubg, lbx, ubx))
    assert status in ("infeasible", "failed"), message


def test_the_stagewise_lp_takes_its_rows_where_the_lps_blocks_put_them():
    """The stage-wise form finds the LP's a_k and pseudo-jerk rows by block name; the bounds it
    gives z are bit for bit those of the layout it assumed before (rows a_0 .. a_{N-2}, then the
    jerk rows), on grids of 3, 8 and 300 points."""
    _need("hpipm")
    from formulations.solvers import solver_spec
    from formulations.stagewise import StagewiseProgram

    rng = np.random.default_rng(3)
    for n in (3, 8, 300):
        prog = StagewiseProgram(n, solver_spec("hpipm", "lp"), "lp")
        lbg, ubg = -rng.random(2 * (n - 1)), rng.random(2 * (n - 1))
        lbx, ubx = -rng.random(n), rng.random(n)
        lbz, ubz = prog._bounds(lbg, ubg, lbx, ubx)
        np.testing.assert_array_equal(lbz[1:3 * n - 3:3], lbg[:n - 1])
        np.testing.assert_array_equal(ubz[2::3], ubg[n - 1:])
        np.testing.assert_array_equal(lbz[0::3], lbx)
        assert lbz[3 * n - 2] == ubz[3 * n - 2] == 0.0
