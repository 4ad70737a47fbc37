"""Crossed bounds as a proof of infeasibility, found by the model for any formulation (problems/model.py,
Model.crossing / CrossedBounds): the block is named, the place given, and no solver is called."""

import numpy as np
import pytest

from formulations import FORMULATIONS, register, solve
from formulations.banded_simplex import BandedSimplexProgram
from formulations.conic import ConicProgram
from formulations.generic import ModelFormulation
from formulations.highs_direct import HighsDirectProgram
from problems.errors import JerkplanError
from problems.model import CrossedBounds
from problems.problem import Problem


def _no_solver(*args, **kwargs):
    raise AssertionError("a solver was called on a problem its own bounds prove infeasible")


@pytest.fixture
def no_solver(monkeypatch):
    for cls in (ConicProgram, BandedSimplexProgram, HighsDirectProgram):
        monkeypatch.setattr(cls, "solve", _no_solver)


def _grid():
    return np.concatenate([[0.0, 0.25], np.arange(1.25, 33.26, 1.0)])


def _lp_crossed():
    """a0 = -2 towards a_min = -1 at 2 m/s, 0.25 m, jerk 1: the first jerk row allows 0.125 m/s^2
    of change, its bounds (a_1 - a_0)/ds in [4, 0.5] 1/s^2 cross."""
    s = _grid()
    return Problem(s=s, v_max=2.0, a_min=np.r_[-2.0, -np.ones(s.size - 1)], a_max=1.0, j_min=-1.0, j_max=1.0,
                   v0=2.0, a0=-2.0)


class _LinearisedAtTheCeiling(ModelFormulation):
    """The LP's blocks under the obstacle ceiling, linearised at that ceiling (no jerk filter)."""

    name = "lp_at_ceiling"
    description = "the LP's blocks, linearised jerk at the obstacle-filtered ceiling"
    problem_class = "lp"
    solvers = ("highs", "clp")
    model = FORMULATIONS["lp"].model
    hard = model.hard


@pytest.fixture
def at_ceiling():
    register(_LinearisedAtTheCeiling)
    yield FORMULATIONS["lp_at_ceiling"]
    FORMULATIONS.pop("lp_at_ceiling", None)


@pytest.mark.parametrize("solver", ["banded_simplex", "highspy", "highs"])
def test_the_lp_crossed_first_jerk_row_is_infeasible_without_a_solve(no_solver, solver):
    r = solve(_lp_crossed(), "lp", solver=solver)
    assert r.status == "infeasible" and r.iterations is None and r.solve_time == 0.0
    assert r.message.startswith("pre-check: the rows of block 'linearised jerk' cannot hold at s = 0 m: "
                                "the jerk limits [-1, 1] m/s^3 at v_f = 2 m/s cannot take the acceleration"), r.message
    assert "in [4, 0.5] 1/s^2" in r.message


def test_a_model_formulation_gets_the_proof_where_the_exact_pre_check_passes(no_solver, at_ceiling):
    """v0 = 1 m/s, a0 = -1.2 towards a_min = -1, 0.25 m, jerk 1: the exact first row reaches
    -1.2 + 0.25 / 1 = -0.95 (feasible: the braking pre-check passes), the row linearised at the
    2 m/s ceiling only -1.2 + 0.125 = -1.075: its bounds [0.8, 0.5] 1/s^2 cross. Found by the
    model, not by the formulation, which only lists the LP's blocks."""
    s = _grid()
    p = Problem(s=s, v_max=2.0, a_min=np.r_[-2.0, -np.ones(s.size - 1)], a_max=1.0, j_min=-1.0, j_max=1.0,
                v0=1.0, a0=-1.2)
    r = solve(p, "lp_at_ceiling")
    assert r.status == "infeasible", r.message
    assert r.message.startswith("pre-check: the rows of block 'linearised jerk' cannot hold at s = 0 m"), r.message
    assert "needs (a[1] - a[0]) / ds in [0.8, 0.5] 1/s^2" in r.message
    assert np.all(np.isnan(r.v)) and r.iterations is None
    # a start the linearised row can still take has numbers: -1.1 + 0.125 = -0.975 >= -1
    lbg = at_ceiling.numbers(p.replace(a0=-1.1), p.v_limit)[3]
    assert lbg[p.n - 1] == pytest.approx((-1.0 + 1.1) / 0.25, rel=1e-12)


def test_a_bound_of_one_variable_names_its_block_and_point(scenarios):
    """x bounds too: an acceleration bound crossed at point 7 of the QP's [b, a] (a_min above a_max
    there, which no problem allows, so the numbers are set by hand) is named by its block."""
    p = scenarios["normal"]
    qp = FORMULATIONS["qp"]
    ctx = qp.context(p, p.v_limit, {"w_smooth": 500.0})
    pval, lbx, ubx, lbg, ubg = qp.model.numbers(p, ctx)
    lbx[p.n + 7], ubx[p.n + 7] = 0.5, 0.2
    c = qp.model.crossing(p, ctx, lbx, ubx, lbg, ubg)
    assert (c.block, c.kind, c.row, c.s) == ("acceleration", "bounds", 7, float(p.s[7]))
    assert c.describe() == (f"the bounds of block 'acceleration' cannot hold at s = {p.s[7]:g} m: the "
                            f"acceleration bounds at s = {p.s[7]:g} m are empty ([0.5, 0.2] m/s^2)")
    # a row of the NLP without an explanation of its own: the two numbers
    nlp = FORMULATIONS["nlp"]
    ctx = nlp.context(p, p.v_limit, {})
    pval, lbx, ubx, lbg, ubg = nlp.model.numbers(p, ctx)
    k = p.n - 2 + 5  # the exact jerk rows follow the n - 2 dynamics rows: segment 5
    lbg[k], ubg[k] = 0.3, 0.1
    c = nlp.model.crossing(p, ctx, lbx, ubx, lbg, ubg)
    assert c.describe() == f"the rows of block 'exact jerk' cannot hold at s = {p.s[5]:g} m: lower 0.3 > upper 0.1"


def test_a_direct_call_of_numbers_is_a_one_line_error_naming_the_block():
    p = _lp_crossed()
    lp = FORMULATIONS["lp"]
    with pytest.raises(CrossedBounds, match="block 'linearised jerk'") as err:
        lp.numbers(p, np.full(p.n, 2.0))
    assert isinstance(err.value, JerkplanError) and "\n" not in str(err.value)
