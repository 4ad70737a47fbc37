"""slp's C routines against their Python references, bit for bit, routine by routine.

``jp_slp_setup`` (banded_simplex.c) is :class:`formulations.slp.Linearisation`'s grid, its
``filtered_lp`` and the loop's row bounds; ``jp_slp_tangents`` is
:meth:`~formulations.slp.Linearisation.tangents` written into the simplex's tables;
``jp_slp_iterate`` is :func:`formulations.slp._onto_bounds`, then
:meth:`~formulations.slp.Linearisation.accel` and :meth:`~formulations.slp.Linearisation.exact_excess`.
All must give the same bits (signed zeros and infinities included), so that the sequence through
them (``_SimplexSteps``) makes the same iterates, objectives and pivots as the sequence in Python,
which the last tests check end to end. No CasADi solver plugin is used: ``make sanitize`` runs this
file under AddressSanitizer and UBSan (``tests/test_sanitize.py``).
"""

from __future__ import annotations

import ctypes

import numpy as np
import pytest

from formulations import FORMULATIONS, slp, solve
from formulations.banded_simplex import library
from formulations.base import state_bounds
from formulations.solvers import solver_spec
from problems.scenario import builtin_scenarios, load_scenario
from tests.conftest import assert_same_bits, bits
from tests.test_slp import _random_problem

LIB = library()
pytestmark = pytest.mark.skipif(LIB is None, reason="no C compiler here: banded_simplex is not built")
BUILTINS = sorted(builtin_scenarios())
_LONG = np.dtype(f"i{ctypes.sizeof(ctypes.c_long)}")


def _linearisation(problem, v_ceiling, a_end, b_floor=0.01):
    lb_b, ub_b, lb_a, ub_a = state_bounds(problem, np.asarray(v_ceiling, dtype=float))
    return slp.Linearisation(problem, lb_b, ub_b, lb_a, ub_a, a_end, b_floor), lb_b, ub_b


def _c_tangents(lin, b, rng):
    """``jp_slp_tangents`` into scattered positions of a table over random constants and offsets:
    ``(c_up, hi_up, c_lo, lo_lo)`` as written, and what Python's tangents give for the same tables."""
    m = lin.ds.size
    n = m + 1
    b = np.ascontiguousarray(b, dtype=float)
    grid = lin.kernel_grid()
    pos = np.ascontiguousarray(rng.permutation(3 * 2 * m)[:2 * m], dtype=_LONG)  # distinct slots of a 3x table
    base = rng.normal(size=2 * m) * 10.0 ** rng.integers(-3, 3, 2 * m)
    base[rng.random(2 * m) < 0.3] = 0.0  # (the usual case: the program's pseudo-jerk coefficient is its own)
    g_up, g_lo = rng.normal(size=m), rng.normal(size=m)
    g_up[rng.random(m) < 0.5] = 0.0
    g_lo[rng.random(m) < 0.5] = 0.0
    coef, ur, lr = np.full(3 * 2 * m, np.nan), np.full(m, np.nan), np.full(m, np.nan)
    at = lambda x: x.ctypes.data  # noqa: E731
    LIB["jp_slp_tangents"](n, at(grid), at(b), lin.b_floor, int(lin.a_end == "free"), lin.end_hi, lin.end_lo,
                           at(pos), at(base), at(coef), at(g_up), at(ur), at(g_lo), at(lr))
    untouched = np.ones(coef.size, dtype=bool)
    untouched[pos] = False
    assert np.isnan(coef[untouched]).all()  # nothing written elsewhere
    c_up, hi_up, c_lo, lo_lo = lin.tangents(b)
    mine = (coef[pos[:m]], ur, coef[pos[m:]], lr)
    ref = (base[:m] + c_up, hi_up - g_up, base[m:] + c_lo, lo_lo - g_lo)
    return mine, ref


def _points(problem, lin, ub_b, iterates, rng):
    """Expansion points: the sequence's own iterates, some at rest, and random ones in and a little
    outside [0, ub] (zeros of both signs, values around the floor)."""
    out = [np.asarray(b, dtype=float) for b in iterates]
    n = problem.n
    for b in iterates[:1] + iterates[-1:]:
        rest = np.array(b, dtype=float)
        rest[1:-1] *= rng.random(n - 2) < 0.6
        out.append(rest)
    for _ in range(4):
        b = rng.random(n) * ub_b
        pick = rng.random(n)
        b[pick < 0.15] = 0.0
        b[(pick >= 0.15) & (pick < 0.2)] = -0.0
        near = (pick >= 0.2) & (pick < 0.35)
        b[near] = lin.b_floor * 10.0 ** rng.uniform(-6, 0.5, near.sum())
        b[(pick >= 0.35) & (pick < 0.4)] = -1e-9  # solver round-off below the bound
        b[0] = problem.v0**2
        out.append(b)
    return out


def _problems():
    rng = np.random.default_rng(20261222)
    yield from ((name, load_scenario(name)) for name in BUILTINS)
    for k in range(12):
        yield f"random {k}", _random_problem(rng)


def _solved(a_end):
    """``(name, problem, slp's result)`` of the :func:`_problems` it solves."""
    for name, problem in _problems():
        r = solve(problem, "slp", a_end=a_end)
        if r.status == "solved":
            yield name, problem, r


@pytest.mark.parametrize("a_end", ["zero", "free"])
def test_tangents_are_the_linearisations_bit_for_bit(a_end):
    rng = np.random.default_rng(1)
    checked = 0
    for name, problem, r in _solved(a_end):
        for floor in (0.01, 4.0, 1e-12):  # the default; one that raises every slow point; the smallest allowed
            lin, _, ub_b = _linearisation(problem, r.v_ceiling, a_end, floor)
            for b in _points(problem, lin, ub_b, r.extras["iterates_b"], rng):
                mine, ref = _c_tangents(lin, b, rng)
                assert_same_bits(mine, ref, (name, a_end, floor))
                checked += 1
    assert checked >= 200


def test_tangents_with_fixed_points_and_a_short_grid():
    """Fixed b_i (a zero ceiling: no row; b_0 = v0^2 > 0: the exact linear row), n = 3 (one
    segment has no next a but the rows' a_{N-1} = 0), and a vehicle at rest everywhere."""
    rng = np.random.default_rng(2)
    p = load_scenario("stop")
    ceiling = np.array(load_scenario("stop").v_limit, dtype=float)
    ceiling[p.n // 3: p.n // 3 + 5] = 0.0
    for a_end in ("zero", "free"):
        lin, _, ub_b = _linearisation(p, ceiling, a_end)
        assert lin.fixed.size >= 6
        for b in (np.zeros(p.n), rng.random(p.n) * ub_b, np.where(rng.random(p.n) < 0.5, 0.0, ub_b)):
            b[0] = p.v0**2
            assert_same_bits(*_c_tangents(lin, b, rng), (a_end, "fixed"))
    from problems.problem import Problem

    short = Problem.uniform(0.5, 3, v_max=[3.0, 3.0, 3.0], a_min=-1.0, a_max=1.0, j_min=-0.5, j_max=0.5, v0=1.0)
    for a_end in ("zero", "free"):
        lin, _, ub_b = _linearisation(short, short.v_limit, a_end)
        for b in (np.array([1.0, 0.0, 0.0]), np.array([1.0, 0.004, 9.0]), np.array([1.0, 2.0, 0.001])):
            assert_same_bits(*_c_tangents(lin, b, rng), (a_end, "n = 3"))


def _c_setup(problem, bounds, v_f, a_end):
    n, m = problem.n, problem.n - 1
    lb_b, ub_b, lb_a, ub_a = (np.ascontiguousarray(x, dtype=float) for x in bounds)
    s, jmax, jmin, v_f = (np.array(x, dtype=float) for x in (problem.s, problem.j_max, problem.j_min, v_f))
    grid, ubx0 = np.full((9, m), np.nan), np.full(n, np.nan)
    rows = [np.full(3 * m, np.nan) for _ in range(4)]
    at = lambda v: v.ctypes.data  # noqa: E731
    LIB["jp_slp_setup"](n, at(s), at(jmax), at(jmin), at(lb_a), at(ub_a), at(lb_b), at(ub_b), at(v_f),
                        int(a_end == "free"), at(grid), at(ubx0), *(at(r) for r in rows))
    return grid, ubx0, rows


def _python_setup(problem, bounds, v_f, a_end):
    """What the loop's Python path makes of one problem: the Linearisation's grid, LP 0's bounds on
    b and rows, and the later LPs' rows (zero on the tangent sides)."""
    lb_b, ub_b, lb_a, ub_a = bounds
    lin = slp.Linearisation(problem, lb_b, ub_b, lb_a, ub_a, a_end, 0.01)
    lbx0, ubx0, lo_pj, hi_pj = lin.filtered_lp(v_f)
    assert np.array_equal(bits(lbx0), bits(lb_b))  # (what the C path takes for it)
    zero = np.zeros(problem.n - 1)
    rows = [np.concatenate([lb_a[:-1], np.minimum(lin.widest_lo, lo_pj), lo_pj]),
            np.concatenate([ub_a[:-1], hi_pj, np.maximum(lin.widest_hi, hi_pj)]),
            np.concatenate([lb_a[:-1], lin.lo_up, zero]), np.concatenate([ub_a[:-1], zero, lin.hi_lo])]
    return lin.kernel_grid(), ubx0, rows


@pytest.mark.parametrize("a_end", ["zero", "free"])
def test_setup_is_the_linearisation_and_the_loops_rows_bit_for_bit(a_end):
    """On the built-ins and random problems, with their own ceilings and v_f, with stretches of zero
    ceiling (fixed b_i = 0), and with a v_f that is zero, subnormal or above the ceiling in places."""
    rng = np.random.default_rng(4)
    checked = 0
    for name, problem in _problems():
        r = solve(problem, "slp", a_end=a_end)
        if r.v_f is None or not np.all(np.isfinite(r.v_f)):
            continue
        ceiling, v_f = np.array(r.v_ceiling, dtype=float), np.array(r.v_f, dtype=float)
        odd_ceiling = ceiling.copy()
        k = int(rng.integers(1, problem.n - 3))
        odd_ceiling[k:k + 3] = 0.0
        odd_v = v_f.copy()
        pick = rng.random(problem.n)
        odd_v[pick < 0.1] = 0.0
        odd_v[(pick >= 0.1) & (pick < 0.15)] = 1e-309
        odd_v[(pick >= 0.15) & (pick < 0.2)] *= 1.5
        for c, v in ((ceiling, v_f), (odd_ceiling, v_f), (ceiling, odd_v)):
            bounds = state_bounds(problem, c)
            mine, ref = _c_setup(problem, bounds, v, a_end), _python_setup(problem, bounds, v, a_end)
            assert_same_bits(mine[0], ref[0], (name, "grid"))
            assert_same_bits([mine[1]], [ref[1]], (name, "ubx0"))
            assert_same_bits(mine[2], ref[2], (name, "rows"))
            checked += 1
    assert checked >= 45


def _c_iterate(lin, x, lbx, ubx):
    n = x.size
    x, lbx, ubx = (np.ascontiguousarray(v, dtype=float) for v in (x, lbx, ubx))
    b, a = np.full(n, np.nan), np.full(n, np.nan)
    grid = lin.kernel_grid()
    at = lambda v: v.ctypes.data  # noqa: E731
    excess = LIB["jp_slp_iterate"](n, at(grid), at(x), at(lbx), at(ubx), slp._CLIP_TOL, lin.a0,
                                   int(lin.a_end == "free"), lin.a_lo_end, lin.a_hi_end, at(b), at(a))
    return b, a, excess


def _python_iterate(lin, x, lbx, ubx):
    b = slp._onto_bounds(x, lbx, ubx)
    a = lin.accel(b)
    return b, a, lin.exact_excess(b, a)


@pytest.mark.parametrize("a_end", ["zero", "free"])
def test_iterate_checks_are_pythons_bit_for_bit(a_end):
    """Points inside, a hair outside (moved onto the bound), well outside (left there), with jerk
    excess of either sign, and NaNs (Python's max passes over the NaN of a side's numpy max)."""
    rng = np.random.default_rng(3)
    checked = 0
    for name, problem, r in _solved(a_end):
        lin, lb_b, ub_b = _linearisation(problem, r.v_ceiling, a_end)
        n = problem.n
        for b in r.extras["iterates_b"] + [rng.random(n) * ub_b for _ in range(3)]:
            for kind in range(5):
                x = np.array(b, dtype=float)
                pick = rng.random(n)
                if kind >= 1:  # outside by less than the tolerance
                    x[pick < 0.2] = lb_b[pick < 0.2] - 1e-7 * rng.random((pick < 0.2).sum())
                    up = pick > 0.8
                    x[up] = ub_b[up] + 1e-7 * rng.random(up.sum())
                if kind >= 2:  # and by more (a point the metrics then report)
                    x[(pick > 0.4) & (pick < 0.45)] = -3e-7
                    x[(pick > 0.5) & (pick < 0.55)] += 1.0
                if kind == 3:
                    x[int(rng.integers(1, n))] = np.nan
                if kind == 4:
                    x[(pick > 0.6) & (pick < 0.7)] = -0.0
                mine, ref = _c_iterate(lin, x, lb_b, ub_b), _python_iterate(lin, x, lb_b, ub_b)
                assert_same_bits(mine[:2], ref[:2], (name, kind))
                assert bits(mine[2]) == bits(ref[2]), (name, kind, mine[2], ref[2])
                checked += 1
    assert checked >= 300


def _runs(problem, **options):
    """The sequence through the C routines and through Python (the same code with the Python path)."""
    fast = solve(problem, "slp", **options)
    slp.C_STEPS = False
    try:
        python = solve(problem, "slp", **options)
    finally:
        slp.C_STEPS = True
    return fast, python


def _identical(fast, python, what):
    assert fast.status == python.status and fast.message == python.message, what
    if fast.status != "solved":
        return
    for key in ("objectives", "pivots", "iterations", "converged"):
        assert fast.extras[key] == python.extras[key], (what, key)
    assert len(fast.extras["iterates_b"]) == len(python.extras["iterates_b"])
    assert_same_bits(fast.extras["iterates_b"], python.extras["iterates_b"], (what, "iterates"))
    assert_same_bits((fast.b, fast.a), (python.b, python.a), (what, "plan"))
    assert bits(fast.objective) == bits(python.objective)


@pytest.mark.parametrize("a_end", ["zero", "free"])
def test_the_sequence_through_c_is_the_sequence_in_python(a_end):
    """Same iterates, objectives, pivots and messages on the built-ins and random problems, with the
    default options, the confirming-LP stop rule, a trust region and a high floor; run in both
    orders on the one cached program (each path leaves its workspace right for the other)."""
    solved = 0
    for name, problem in _problems():
        for options in ({}, {"stop": "gain"}, {"trust_region": 2.0, "max_lps": 12}, {"b_floor": 4.0}):
            fast, python = _runs(problem, a_end=a_end, **options)
            _identical(fast, python, (name, options))
            solved += fast.status == "solved"
    assert solved >= 60


@pytest.mark.parametrize("n, retries", [(1000, None), (3000, None), (3000, 0)])
def test_where_a_point_misses_the_c_path_hands_over_to_python(n, retries, monkeypatch):
    """On the 30 m road with 1-3 cm segments LP 1's point misses the exact jerk where the ceiling
    steps: the C path's attempt is judged, re-solved with tightened rows and continued by the Python
    path, and the result is the Python path's throughout (the same retries, tightened rows, iterates,
    objectives, pivots and message), also where no re-solve is allowed and the LP is rejected."""
    from problems.families import scaling_problem

    if retries is not None:
        monkeypatch.setattr(slp, "MAX_RETRIES", retries)
    p = scaling_problem(n, "fixed_road")
    fast, python = _runs(p)
    _identical(fast, python, (n, retries))
    for key in ("retried", "tightened_rows", "stopped"):
        assert fast.extras[key] == python.extras[key], key
    if n == 3000:  # (measured: the miss is there; at N = 1000 it is within the floor, or tightened)
        assert fast.extras["retried"] or fast.extras["stopped"] == "rejected"


def test_a_failing_lp_of_the_sequence_is_the_python_paths_failure():
    """Where the simplex fails inside the sequence (crossed bounds on b), the steps report what
    BandedSimplexProgram.solve reports, keep no basis, and the next solve is as before."""
    p = load_scenario("normal")
    ref = solve(p, "slp")
    program, _ = FORMULATIONS["slp"].compiled(p.n, solver_spec("banded_simplex", "lp"), None)
    lin, lb_b, ub_b = _linearisation(p, ref.v_ceiling, "zero")
    m = p.n - 1
    zero = np.zeros(m)
    lbg = np.concatenate([lin.lb_a[:-1], lin.lo_up, zero])
    ubg = np.concatenate([lin.ub_a[:-1], zero, lin.hi_lo])
    steps = program.steps(p, state_bounds(p, ref.v_ceiling), np.asarray(ref.v_f, dtype=float), np.ones(p.n), "zero",
                          0.01)
    steps.rows()
    ok, pivots, why, point, excess = steps.solve(ref.b, lb_b, ub_b)
    # at the optimum the basis stays and the point moves by the (skipped) confirming LP's step
    assert ok and pivots == 0 and excess <= slp.EXACT_TOL and np.max(np.abs(point - ref.b)) < 1e-6
    crossed = lb_b.copy()
    crossed[p.n // 2] = ub_b[p.n // 2] + 1.0
    ok, pivots, why, point, excess = steps.solve(ref.b, crossed, ub_b)
    assert not ok and pivots is None and point is None and program._basis is None
    assert why.startswith("infeasible"), why
    pv = np.concatenate([p.ds, np.ones(p.n), *lin.tangents(ref.b)[::2]])
    lbg[2 * m:], ubg[m:2 * m] = lin.tangents(ref.b)[3], lin.tangents(ref.b)[1]
    out = program.solve(pv, lbg, ubg, crossed, ub_b, warm=True)
    assert not out.success and out.message == why
    again = solve(p, "slp")
    _identical(again, ref, "after a failure")
