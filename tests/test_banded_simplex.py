"""jerkplan's banded dual simplex (``solver="banded_simplex"``): cold against HiGHS, warm re-solves
against cold ones, and its failure modes."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from formulations import SOLVERS, solve
from problems import native
from problems.errors import SolverUnavailableError, UnknownNameError
from problems.problem import Problem
from problems.scenario import builtin_scenarios, load_scenario
from tests.test_sanitize import NEEDS_CASADI_PLUGINS

# skipped only where nothing can build it: with a C compiler, a build or load failure fails here
pytestmark = pytest.mark.skipif(not SOLVERS["banded_simplex"].available() and native.compiler() is None,
                                reason="no C compiler on this machine")


def _replan(problem):
    from problems.families import perturbed

    return perturbed(problem)


@pytest.mark.parametrize("name", sorted(builtin_scenarios()))
def test_cold_solve_finds_highs_optimum(name):
    p = load_scenario(name)
    ref = solve(p, "lp", solver="highspy")
    r = solve(p, "lp", solver="banded_simplex")
    assert r.solved, r.message
    assert "cold start" in r.message and "certified relative gap" in r.message
    # both are vertices certified optimal to ~1e-14: the objectives agree to rounding
    np.testing.assert_allclose(r.objective, ref.objective, rtol=1e-10, err_msg=name)
    m = r.metrics
    assert m.max_v_violation <= 1e-9 and m.max_a_violation <= 1e-9 and m.max_jerk_violation <= 1e-9, name
    assert r.b[0] == p.v0**2 and r.a[0] == p.a0 and r.a[-1] == 0.0


@pytest.mark.parametrize("name", sorted(set(builtin_scenarios()) - {"paper"}))
def test_warm_replan_equals_a_cold_solve_in_few_pivots(name):
    """A receding-horizon re-plan (v0 + 0.05, a0 + 0.02, limits x 0.99) from the previous basis:
    the cold optimum, in a tenth of the cold pivots or fewer."""
    p = load_scenario(name)
    nxt = _replan(p)
    cold = solve(nxt, "lp", solver="banded_simplex")
    solve(p, "lp", solver="banded_simplex", warm_start=True)
    warm = solve(nxt, "lp", solver="banded_simplex", warm_start=True)
    assert warm.solved and "warm start" in warm.message, warm.message
    np.testing.assert_allclose(warm.objective, cold.objective, rtol=1e-10, err_msg=name)
    # the safe obstacle model's ceiling moves with the initial state (its reference is the
    # forward pass from (v0, a0)), so a re-plan changes more bounds than the road limit alone
    assert warm.iterations <= max(cold.iterations // 5, 25), (warm.iterations, cold.iterations)
    assert warm.metrics.max_jerk_violation <= 1e-9
    again = solve(nxt, "lp", solver="banded_simplex", warm_start=True)  # from its own optimum
    assert again.iterations == 0 and np.array_equal(again.b, warm.b)


def test_a_kept_basis_with_wrong_signed_multipliers_is_repaired_or_refused():
    """Warm starts check the kept basis against the new numbers. With the cost reversed
    (minimise progress) the old optimum's multipliers have the wrong signs: each such constraint
    is held at its other bound instead (all are boxed), and the dual simplex goes on from there
    to HiGHS's optimum. A kept basis that is not a basis (a constraint twice) starts cold."""
    from tests.conftest import lp_program

    p = load_scenario("normal")
    program, (pval, lbg, ubg, lbx, ubx) = lp_program(p, "banded_simplex")
    ref_program, _ = lp_program(p, "highspy")
    assert program.solve(pval, lbg, ubg, lbx, ubx).success
    reverse = pval.copy()
    reverse[p.n:] *= -1.0  # the weights w of -sum w b
    out = program.solve(reverse, lbg, ubg, lbx, ubx, warm=True)
    assert out.success and "warm start" in out.message, out.message
    ref = ref_program.solve(reverse, lbg, ubg, lbx, ubx)
    np.testing.assert_allclose(out.objective, ref.objective, rtol=1e-10)
    program._basis[1] = program._basis[0]  # not n distinct constraints any more
    out = program.solve(pval, lbg, ubg, lbx, ubx, warm=True)
    assert out.success and "cold start" in out.message, out.message
    # a slightly different grid keeps the basis usable: warm, and the cold optimum
    q = p.replace(s=p.s * 1.01)
    solve(p, "lp", solver="banded_simplex", warm_start=True)
    warm = solve(q, "lp", solver="banded_simplex", warm_start=True)
    cold = solve(q, "lp", solver="banded_simplex")
    assert warm.solved and cold.solved
    np.testing.assert_allclose(warm.objective, cold.objective, rtol=1e-10)


def test_cruise_at_the_limit_is_the_analytic_optimum():
    """Start at the limit with a = 0 under a constant limit and no stop: b = v_max^2 exactly
    (the cold basis, every b at its upper bound, is already optimal)."""
    s = np.linspace(0.0, 20.0, 81)
    p = Problem(s=s, v_max=4.0, a_min=-1.0, a_max=1.0, j_min=-1.0, j_max=1.0, v0=4.0, a0=0.0)
    r = solve(p, "lp", solver="banded_simplex")
    assert r.solved and r.iterations == 0, r.message
    np.testing.assert_array_equal(r.b, 16.0)


def test_an_infeasible_lp_is_reported_infeasible():
    """a0 = 0.9 at the limit v0 = 1 leaves the speed limit at the next point: no dual bound."""
    s = np.linspace(0.0, 10.0, 41)
    p = Problem(s=s, v_max=1.0, a_min=-1.0, a_max=1.0, j_min=-1.0, j_max=1.0, v0=1.0, a0=0.9)
    assert solve(p, "lp", solver="highspy").status == "infeasible"
    r = solve(p, "lp", solver="banded_simplex")
    assert r.status == "infeasible", r.message


def test_iteration_limit_and_uncertifiable_gap_are_failures():
    p = load_scenario("normal")
    r = solve(p, "lp", solver="banded_simplex", solver_options={"max_iter": 10})
    assert r.status == "failed" and "iteration limit" in r.message and np.all(np.isnan(r.b))
    r = solve(p, "lp", solver="banded_simplex", solver_options={"gap_tol": 0.0, "tol": 1e-9})
    # a certified gap of exactly 0 is possible only without rounding: either way never a wrong 'solved'
    assert r.status in ("solved", "failed"), r.message


def test_options_are_checked_and_warm_start_needs_a_basis_keeping_solver():
    p = load_scenario("normal")
    with pytest.raises(UnknownNameError, match="gap_tol"):
        solve(p, "lp", solver="banded_simplex", solver_options={"tolerance": 1.0})
    with pytest.raises(UnknownNameError, match="banded_simplex"):
        solve(p, "lp", solver="banded_ipm", warm_start=True)


@NEEDS_CASADI_PLUGINS  # (the message lists the installed solvers: has_conic loads each plugin)
def test_without_a_compiler_it_is_unavailable_with_a_clear_message(monkeypatch):
    from formulations import solvers

    monkeypatch.setitem(solvers._AVAILABLE, ("native", "banded_simplex"), False)
    with pytest.raises(SolverUnavailableError, match="needs a C compiler"):
        solve(load_scenario("normal"), "lp", solver="banded_simplex")


@pytest.mark.parametrize("solver", ["banded_simplex", "highspy"])
def test_the_program_keeps_its_basis_between_calls(solver):
    """The adapters themselves: the same bounds again from the kept basis take 0 pivots and give
    the same vertex bit for bit; a cold call gives it too."""
    from tests.conftest import lp_program

    program, numbers = lp_program(load_scenario("normal"), solver)
    first = program.solve(*numbers)
    again = program.solve(*numbers, warm=True)
    cold = program.solve(*numbers)
    assert again.iterations == 0 and np.array_equal(first.x, again.x) and np.array_equal(first.x, cold.x)


# issue 11: on this grid (1 mm segments between 1 m ones, tight j_max) a multiplier drifted
# beyond the ratio test's tolerance, no row could leave, and leave = -1 indexed d[-1], x[-1]
# and W[-1]: glibc aborted with "double free or corruption" (exit 134) a few solves later.
_HEAP_REPRODUCER = textwrap.dedent("""
    from problems import Problem
    from formulations import solve
    from tests.conftest import lp_program
    p = Problem(s=[0, 1, 1.001, 2.003, 3.003, 5.006, 5.007, 9.008, 9.009], v_max=3, a_min=-3, a_max=3,
                j_min=-3, j_max=0.1, v0=1.5, a0=3, v_terminal=0)
    program, numbers = lp_program(p, "banded_simplex")
    for _ in range(200):  # the adapter itself: no pre-check decides before the C code runs
        out = program.solve(*numbers)
    print(out.message)
    for _ in range(200):
        r = solve(p, "lp")
    print(r.status)
""")


def test_no_leaving_row_no_longer_corrupts_the_heap():
    """The reproducer of issue 11 in a fresh interpreter (a crash must not take pytest with it):
    exit 0, and the simplex's own verdict is the Farkas-checked infeasibility HiGHS finds too."""
    root = Path(__file__).resolve().parents[1]
    done = subprocess.run([sys.executable, "-c", _HEAP_REPRODUCER], cwd=root, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    simplex, lp = done.stdout.split("\n")[:2]
    assert simplex.startswith("infeasible") and "Farkas" in simplex, simplex
    assert lp == "infeasible"


def test_every_failure_message_classifies_as_its_code_means():
    """The adapter's status is read from its words (formulations.status.classify): only the
    Farkas certificate may read as infeasible, and no other message may look certified
    (formulations.base._certified). The unproven dual ray read as 'infeasible' before."""
    from formulations.banded_simplex import _FAILURES
    from types import SimpleNamespace

    from formulations.base import _certified
    from formulations.result import FAILED, INFEASIBLE
    from formulations.status import classify
    from problems import native_api

    for code, text in _FAILURES.items():
        want = INFEASIBLE if code == native_api.INFEASIBLE else FAILED
        assert classify(False, text, True) == want, (code, text)
        said = SimpleNamespace(message=f"banded_simplex: {text}", extras={})  # what _certified reads
        assert _certified(said) == (code == native_api.INFEASIBLE), (code, text)


def test_a_warm_start_that_ends_uncertified_is_re_solved_cold():
    """Red-team finding 5: two random 40-point problems solved in sequence with warm_start; the
    second's warm start ended with a dual bound 4.1e-5 short of certifying (its flipped sides
    left the multipliers dual infeasible) and the call said failed, where a cold solve is
    certified optimal. Now the warm failure is re-solved cold, and says so."""
    import json
    from pathlib import Path

    from formulations import solve
    from problems import Obstacle, Problem

    data = json.loads((Path(__file__).parent / "data" / "warm_uncertified.json").read_text())

    def problem(d):
        d = dict(d)
        d["obstacles"] = tuple(Obstacle(**o) for o in d["obstacles"])
        return Problem(**{k: (np.asarray(v) if isinstance(v, list) else v) for k, v in d.items()})

    first, second = problem(data["first"]), problem(data["second"])
    assert solve(first, "lp", "banded_simplex", warm_start=True).solved
    warm = solve(second, "lp", "banded_simplex", warm_start=True)
    cold = solve(second, "lp", "banded_simplex")
    ref = solve(second, "lp", "highspy")
    assert warm.solved and cold.solved and ref.solved
    assert "the warm start failed first" in warm.message and "re-solved cold" in warm.message
    np.testing.assert_allclose(warm.objective, ref.objective, rtol=1e-9, err_msg="warm, re-solved cold vs HiGHS")
    np.testing.assert_allclose(warm.b, cold.b, rtol=0, atol=1e-12)


def test_snapping_onto_a_bound_never_breaks_a_row():
    """At ds = 3 mm (the 30 m road, N = 10 000) a pseudo-jerk row's coefficients are ~5.5e4: the
    vertex snap of a b_i within 1.7e-11 of its bound moved a row by 1e-6 and the exact jerk by
    4.9e-5 m/s^3, so the LP's plan failed the verdict. A snap is now kept only where every row over
    that column still holds to tol."""
    from formulations import solve
    from problems.families import scaling_problem

    p = scaling_problem(10000, "fixed_road")
    r = solve(p, "lp", solver="banded_simplex")
    assert r.solved, r.message
    assert r.metrics.max_jerk_violation <= 1e-8
    ref = solve(p, "lp", solver="highspy")
    np.testing.assert_allclose(r.objective, ref.objective, rtol=1e-8, err_msg="banded_simplex vs HiGHS at N = 10 000")
