"""Properties over random valid problems (hypothesis).

The number of examples per property comes from ``JERKPLAN_FUZZ_EXAMPLES`` (default 200;
``make fuzz`` runs 5000). Runs are derandomized, so CI is reproducible; grids are kept small
(10..60 points) so that every property runs in seconds.
"""

import math
import os
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from formulations import SOLVERS, solve
from formulations.result import FAILED, INFEASIBLE, SOLVED, UNSAFE
from problems import native
from formulations.base import b_tolerance
from problems.jerk_filter import braking_envelope, braking_violation, jerk_filter_problem
from problems.obstacle_filter import GAP_TOL, velocity_limit_filter
from formulations.soft_lp import SLACK_TOL
from problems.model import dynamics_speed_residual
from problems.problem import Problem
from problems.scenario import problem_from_dict, problem_to_dict
from tests import strategies

EXAMPLES = int(os.environ.get("JERKPLAN_FUZZ_EXAMPLES", "200"))
PROPS = settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None, print_blob=True,
                 suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much])
TOL = 1e-6
FORMULATIONS = ("lp", "qp", "nlp", "lp_soft")
# jerkplan's C solvers are skipped only where nothing can build them; a build or load failure
# on a machine with a compiler fails the tests that need them (and tests/test_native.py)
NATIVE = pytest.mark.skipif(not (SOLVERS["banded_simplex"].available() and SOLVERS["banded_ipm"].available())
                            and native.compiler() is None, reason="no C compiler on this machine")

finite = dict(allow_nan=False, allow_infinity=False, allow_subnormal=False)


# the problems every property draws: problems.generator.property_problem through hypothesis
# (tests/strategies.py), the sampler evaluation/filter_audit.py draws from numpy
problems = strategies.problems


def _solve(problem, formulation, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a RuntimeWarning (sqrt of negative, 0/0) is a bug too
        return solve(problem, formulation, **kw)


@PROPS
@given(problems())
def test_every_formulation_solves_or_proves_infeasible(problem):
    results = {f: _solve(problem, f) for f in FORMULATIONS}
    for f, r in results.items():
        allowed = (SOLVED, INFEASIBLE)
        if f == "nlp" and not results["lp"].solved:
            # Ipopt is a local method: on a problem whose infeasibility the shared pre-check cannot
            # prove (e.g. per-point a_min that braking cannot follow under j_max), it may hit its
            # iteration limit instead of proving infeasibility. That is reported as "failed" with
            # Ipopt's message, never as solved; where the LP is solved, the NLP must solve (below).
            allowed = (SOLVED, INFEASIBLE, FAILED)
        if f == "lp_soft":  # the closest profile, when no safe one exists, may overlap an obstacle
            allowed = (SOLVED, INFEASIBLE, UNSAFE)
        assert r.status in allowed, (f, r.status, r.message)
        assert r.message and "\n" not in r.message
        if r.solved:
            assert np.all(np.isfinite(r.b)) and np.all(np.isfinite(r.a)), f
            # the safety verdict: no solved plan overlaps an obstacle that entered ahead of it
            assert r.metrics.safe, (f, r.metrics.clearances)
            assert all(c.min_gap_m >= -GAP_TOL for c in r.metrics.clearances if c.ahead), f
    # "LP infeasible => NLP not solved" holds where the jerk filter says it: its verdict is the
    # exact model's braking proof on the same limit (the LP's first obstacle pass is the NLP's).
    # Where the LP's solver says it, it may not: the LP's jerk rows use the filter's profile as
    # their reference, which near stops and low zones lies above any feasible speed. Measured by
    # evaluation/filter_audit.py (3000 examples of this strategy): 6 LP-solver verdicts where the
    # NLP solved, none from the filter (before the filter ran its backward pass on the limit and
    # met the initial state through the braking envelope: 50, 24 of them from the filter).
    lp = results["lp"]
    if lp.status == INFEASIBLE and lp.message.startswith("jerk filter:") and lp.extras["obstacle_passes"] == 1:
        assert results["nlp"].status == INFEASIBLE, (lp.message, results["nlp"].message)
    # the soft LP always finds the closest profile, unless the first segment alone is impossible
    soft = results["lp_soft"]
    assert soft.status in (SOLVED, UNSAFE) or problem.v0**2 + 2 * problem.a0 * problem.ds[0] < 0, soft.message
    if soft.status == UNSAFE:  # only where the hard problem has no safe plan
        assert results["lp"].status == INFEASIBLE, results["lp"].message


@PROPS
@given(problems())
def test_no_obstacle_model_reports_an_overlap_as_solved(problem):
    """Whatever ceiling the obstacles give (the paper's Algorithm 1 too), a plan that runs into
    an obstacle ahead of it is 'unsafe', with the overlap in the message, never 'solved'."""
    for f in ("lp", "qp"):
        r = _solve(problem, f, obstacle_model="paper")
        assert r.status in (SOLVED, INFEASIBLE, UNSAFE), (f, r.status, r.message)
        if r.status in (SOLVED, UNSAFE):
            assert r.metrics.safe == (r.status == SOLVED), (f, r.metrics.clearances)
        if r.status == UNSAFE:
            c = r.metrics.first_unsafe
            assert c.min_gap_m < -GAP_TOL and f"overlap {-c.min_gap_m:.3g} m" in r.message, r.message


def _tiny_start_before_a_zero_ceiling() -> Problem:
    """Found by a full-suite run: v0 = 4e-6 m/s, a0 = 0 held over the first 0.5 m, ceiling 0 after."""
    one = np.ones(10)
    v_max = np.zeros(10)
    v_max[0] = v_max[-1] = 4.0
    return Problem(s=np.arange(10) * 0.5, v_max=v_max, a_min=-one, a_max=one, j_min=-one, j_max=one, v0=4e-6,
                   a0=0.0, name="fuzz")


@PROPS
@given(problems())
@example(_tiny_start_before_a_zero_ceiling())
def test_lp_solution_satisfies_the_exact_constraints(problem):
    r = _solve(problem, "lp")
    if not r.solved:
        return
    v, a, b = r.v, r.a, r.b
    assert np.all(b >= -TOL)
    assert np.all(v <= problem.v_limit + TOL)
    assert np.all(a <= problem.a_max + TOL) and np.all(a >= problem.a_min - TOL)
    jerk = np.diff(a) * v[:-1] / problem.ds
    assert np.all(jerk <= problem.j_max[:-1] + TOL) and np.all(jerk >= problem.j_min[:-1] - TOL)
    assert np.max(np.abs(np.diff(b) - 2.0 * a[:-1] * problem.ds)) <= TOL * max(1.0, float(np.max(b)))
    assert b[0] == problem.v0**2 and a[0] == problem.a0 and a[-1] == 0.0
    m = r.metrics
    assert m.max_v_violation <= TOL and m.max_a_violation <= TOL and m.max_jerk_violation <= TOL
    # The soft LP needs no slack where the hard LP is feasible, and finds a profile at least as
    # good as the hard LP's in its own objective. That objective charges what the hard LP's
    # tolerance lets pass: v0 = 5e-6 forces b_1 = 2.5e-11 under a zero ceiling, which the hard
    # LP clips to 0 and the soft LP charges 1e5 * 2.5e-11 (found by a 5000-example run); so the
    # comparison is at the hard profile with b_1 as the dynamics fix it.
    # The hard LP's verdict lets its dynamics miss by round-off in m/s (B_ROUNDOFF); the soft LP,
    # which has no such tolerance on its speed slack, reports that same amount as softened (v0 =
    # 4e-6, a0 = 0 before a zero ceiling: b_1 = 1.6e-11 is 4e-6 m/s, which the hard LP clips to 0):
    # so the soft LP may exceed the ceiling only at the points, and by no more than, the hard LP's
    # dynamics miss there.
    soft = _solve(problem, "lp_soft")
    assert soft.solved, soft.message
    if soft.extras["softened"]:
        miss = np.concatenate([[0.0], dynamics_speed_residual(problem, r.b, r.a)])
        assert set(soft.extras["violations"]) == {"v"}, soft.message
        slack = soft.extras["slack_v"]
        counted = slack > SLACK_TOL  # what "softened" counts (below it: the interior point's residue)
        assert np.all(slack[counted] <= miss[counted] + 1e-12), (soft.message, slack, miss)
    b_h = r.b.copy()
    b_h[1] = problem.v0**2 + 2.0 * problem.a0 * problem.ds[0]
    a_h = np.concatenate([np.diff(b_h) / (2.0 * problem.ds), [0.0]])
    hard_in_soft = _soft_objective(problem, soft, b_h, a_h)
    assert soft.objective <= hard_in_soft + 1e-6 * (1 + abs(r.objective)), (soft.objective, hard_in_soft)


@NATIVE
@PROPS
@given(problems())
def test_banded_ipm_finds_the_simplex_optimum(problem):
    """jerkplan's interior point agrees with HiGHS's simplex wherever the LP is feasible, and
    its profile meets the exact constraints; it never calls an infeasible LP solved."""
    ref = _solve(problem, "lp", solver="highspy")
    r = _solve(problem, "lp", solver="banded_ipm")
    if not ref.solved:
        assert not r.solved, r.message
        return
    assert r.solved, r.message
    assert abs(r.objective - ref.objective) <= 1e-8 * (1 + abs(ref.objective)), (r.objective, ref.objective)
    m = r.metrics
    assert m.max_v_violation <= TOL and m.max_a_violation <= TOL and m.max_jerk_violation <= TOL
    assert r.b[0] == problem.v0**2 and r.a[0] == problem.a0 and r.a[-1] == 0.0


@NATIVE
@PROPS
@given(problems(), st.floats(-0.3, 0.3, **finite), st.floats(0.9, 1.05, **finite))
def test_banded_simplex_finds_the_simplex_optimum_cold_and_warm(problem, dv0, scale):
    """jerkplan's dual simplex agrees with HiGHS wherever the LP is feasible, calls no infeasible
    LP solved, and a warm re-plan from its last basis (v0 and the limits changed) finds the
    optimum a cold solve finds."""
    ref = _solve(problem, "lp", solver="highspy")
    r = _solve(problem, "lp", solver="banded_simplex", warm_start=True)
    if not ref.solved:  # infeasible: and its dual ray's Farkas certificate checks out
        assert r.status == ref.status == INFEASIBLE, (r.message, ref.message)
    else:
        assert r.solved, r.message
        assert abs(r.objective - ref.objective) <= 1e-9 * (1 + abs(ref.objective)), (r.objective, ref.objective)
        m = r.metrics
        assert m.max_v_violation <= TOL and m.max_a_violation <= TOL and m.max_jerk_violation <= TOL
        assert r.b[0] == problem.v0**2 and r.a[0] == problem.a0 and r.a[-1] == 0.0
    limits = problem.replace(v0=0.0, v_max=problem.v_max * scale, v_terminal=None)
    nxt = limits.replace(v0=min(max(problem.v0 + dv0, 0.0), float(limits.v_limit[0])),
                         v_terminal=None if problem.v_terminal is None else problem.v_terminal * min(scale, 1.0))
    cold = _solve(nxt, "lp", solver="highspy")
    warm = _solve(nxt, "lp", solver="banded_simplex", warm_start=True)
    assert warm.solved == cold.solved, (warm.message, cold.message)
    if cold.solved:
        assert abs(warm.objective - cold.objective) <= 1e-9 * (1 + abs(cold.objective)), (warm.objective, cold.objective)
        assert warm.metrics.max_jerk_violation <= TOL


@NATIVE
@PROPS
@given(problems())
def test_banded_ipm_qp_finds_piqps_optimum(problem):
    """The pseudo-jerk QP through banded_ipm: PIQP's optimum whenever it says solved. On about
    one random QP in 1000 its dual bound stalls just above gap_tol (rounding in the normal
    equations); it then says failed, with the gap it could certify, and never a wrong answer."""
    ref = _solve(problem, "qp", solver="piqp")
    r = _solve(problem, "qp", solver="banded_ipm")
    if r.status == INFEASIBLE or ref.status == INFEASIBLE:  # the shared pre-check decides both
        assert r.status == ref.status, (r.message, ref.message)
        return
    if not ref.solved:  # PIQP stalls on some degenerate QPs (why solve() falls back)
        return
    if not r.solved:
        assert r.status == FAILED and "certifies a relative gap of" in r.message, r.message
        return
    assert abs(r.objective - ref.objective) <= 1e-7 * (1 + abs(ref.objective)), (r.objective, ref.objective)
    m = r.metrics
    assert m.max_v_violation <= TOL and m.max_a_violation <= TOL


def _soft_objective(problem, r, b=None, a=None):
    """lp_soft's objective (that of its result ``r``: weights, ceilings) at the profile of ``r``,
    or at ``b, a``: -sum b plus the weighted violations."""
    wv, wa, wj = r.extras["w_slack"]
    b, a, ds = (r.b, r.a, problem.ds) if b is None else (b, a, problem.ds)
    dist = lambda x, lo, hi: np.maximum(np.maximum(lo - x, x - hi), 0.0)  # noqa: E731
    jerk = np.diff(a) * r.v_f[:-1] / ds
    return float(-b.sum() + wv * np.maximum(b - r.v_ceiling**2, 0.0).sum()
                 + wa * dist(a, problem.a_min, problem.a_max).sum()
                 + wj * dist(jerk, problem.j_min[:-1], problem.j_max[:-1]).sum())


@NATIVE
@PROPS
@given(problems())
def test_banded_ipm_soft_lp_finds_highs_optimum(problem):
    """The soft LP through banded_ipm (b alone, soft rows): solved when HiGHS solves it (always,
    unless the first segment alone is impossible; or an honest 'failed' without proof on a
    problem that needs softening), with HiGHS's objective and slack verdict; never a wrong
    "solved"."""
    ref = _solve(problem, "lp_soft", solver="highs")
    if ref.status == FAILED and "not that of its profile" in ref.message:
        # HiGHS left a 1e5-weighted slack at its feasibility tolerance (2e-10 of b over a zero
        # ceiling: -2e-10 claimed, 2e-5 its profile's): the verdict refuses it, so CLP is the reference
        ref = _solve(problem, "lp_soft", solver="clp")
    r = _solve(problem, "lp_soft", solver="banded_ipm")
    if r.status == FAILED and "no proof either way" in r.message and ref.status in (SOLVED, UNSAFE):
        # an honest non-answer (solve() then falls back to HiGHS), seen only where the softening
        # is extreme: 8.1 m/s over the ceiling, 41 m/s^2 and 5.4e3 m/s^3 over the limits; a wrong
        # answer (solved off the optimum, or infeasible) is what this test forbids
        assert np.max(ref.v - ref.v_ceiling) > 1.0 or ref.extras["softened"], (r.message, ref.message)
        return
    # both solve (an overlap with an obstacle that no safe plan avoids is 'unsafe', profile kept)
    assert (r.status in (SOLVED, UNSAFE)) == (ref.status in (SOLVED, UNSAFE)), (r.message, ref.message)
    if ref.status not in (SOLVED, UNSAFE):
        assert r.status == ref.status == INFEASIBLE, (r.message, ref.message)
        return
    assert "certified relative gap" in r.message
    # banded_ipm's objective is that of its own profile (hard rows to 1e-10), certified within
    # gap_tol = 1e-8 of the optimum. HiGHS's is not exact at the slack weights (1e5): a slack at
    # -1e-10 (its feasibility tolerance; v_terminal = 1e-5) reported 1e-5 below what its
    # profile achieves, and a profile off the dynamics by 9e-14 (b_1 = 0 against v0 = 3e-7)
    # dodged a 9e-9 penalty. So HiGHS's objective bounds it from below, and from above the
    # objective of HiGHS's profile plus what mending its dynamics residual could cost
    # (the solvers' own objectives: Result.objective is now that of the profile, checked below)
    r_obj, ref_obj = r.extras["solver_objective"], ref.extras["solver_objective"]
    tol = 1e-8 * (1 + abs(ref_obj)) + 1e-10  # (+ the rounding of the certificate's sums)
    w_sum, ds_min = sum(ref.extras["w_slack"]), min(1.0, float(problem.ds.min()))
    mend = w_sum * problem.n * ref.metrics.max_dynamics_residual / ds_min
    assert ref_obj - tol <= r_obj <= _soft_objective(problem, ref) + mend + tol, (r_obj, ref_obj)
    # the reported objective is the profile's, computed here independently
    for res in (r, ref):
        assert res.objective == pytest.approx(_soft_objective(problem, res), rel=1e-12, abs=1e-9), res.solver
    assert r.extras["softened"] == ref.extras["softened"], (r.message, ref.message)
    assert r.b[0] == problem.v0**2 and r.a[0] == problem.a0 and r.a[-1] == 0.0
    assert r.metrics.max_dynamics_residual <= TOL * max(1.0, float(np.max(r.b)))


def test_soft_lp_slack_at_highs_tolerance_is_not_solved():
    """Found by the property above: a start at rest with a0 = 1e-10 under a zero ceiling must
    exceed it (b_1 = 2e-10, 1.41e-5 m/s). HiGHS puts that on a slack within its feasibility
    tolerance and claims -2e-10; the profile's objective with the 1e5 weight is 2e-5, so the
    verdict refuses HiGHS's "Optimal", while banded_ipm and CLP agree on the penalised optimum."""
    problem = Problem(s=[0.0, 1.0, 2.0], v_max=0.0, a_min=-1, a_max=1, j_min=-1, j_max=1, v0=0.0, a0=1e-10)
    highs = _solve(problem, "lp_soft", solver="highs")
    assert highs.status == FAILED and "not that of its profile" in highs.message, highs.message
    ipm, clp = _solve(problem, "lp_soft", solver="banded_ipm"), _solve(problem, "lp_soft", solver="clp")
    assert ipm.status == clp.status == SOLVED, (ipm.message, clp.message)
    assert np.max(ipm.v - ipm.v_ceiling) == pytest.approx(np.sqrt(2e-10), rel=1e-3)
    # the penalty of 1.41e-5 m/s at weight 1e5 on b's slack (2e-10 x 1e5 = 2e-5), both solvers
    assert ipm.objective == pytest.approx(2e-5, rel=1e-2) and clp.objective == pytest.approx(2e-5, rel=1e-2)


@PROPS
@given(problems(max_points=40))
def test_nlp_from_lp_is_at_least_as_good(problem):
    """Under the same obstacle-filtered limit (the LP's final one: each formulation's safe
    passes may end at different ceilings), the LP's plan is feasible for the NLP."""
    from formulations import FORMULATIONS as REGISTRY

    lp = _solve(problem, "lp")
    if not lp.solved:
        return
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        nlp = REGISTRY["nlp"].solve_with_limit(problem, lp.extras["obstacle_limit"])
    # (one pass under a given ceiling: a faster plan than the LP's may meet an obstacle, 'unsafe')
    assert nlp.status in (SOLVED, UNSAFE), f"the LP solution is feasible for the NLP, yet: {nlp.message}"
    assert nlp.objective <= lp.objective + 1e-6 * (1 + abs(lp.objective))


@PROPS
@given(problems())
def test_filters_respect_their_contract(problem):
    obstacle = velocity_limit_filter(problem)
    limit = obstacle.v_hat
    assert np.all(limit <= problem.v_limit) and np.all(limit >= 0)
    jf = jerk_filter_problem(problem, limit)
    for arr in (jf.v_f, jf.v_forward, jf.v_backward):
        assert np.all(np.isfinite(arr)) and np.all(arr >= 0)
    assert np.all(jf.a_forward <= problem.a_max + 1e-9)
    assert np.all(jf.a_backward >= problem.a_min - 1e-9)
    # index 0 is the initial state v0, which an obstacle at the start may put above the limit
    assert np.all(jf.v_forward[1:] <= limit[1:])
    assert np.all(jf.v_backward <= limit)  # the backward pass runs on the limit itself
    assert jf.v_f[0] == problem.v0
    assert np.all(jf.v_f[1:] <= limit[1:])  # never above the limit, feasible or not
    # the verdict is the exact model's braking proof on the same limit (braking_check's)
    b_env, _ = braking_envelope(problem.ds, problem.v0, problem.a0, problem.a_min, problem.j_min)
    proof = braking_violation(problem.s, b_env, limit, problem.v0, problem.a0, problem.a_min, problem.j_min)
    assert jf.feasible == (proof == "") and jf.diagnosis == proof
    if not jf.feasible:
        assert "cannot slow down" in jf.diagnosis or "before s = " in jf.diagnosis
        return
    # v_f is min(forward, backward), except on a prefix where it is the hardest braking
    plain = np.minimum(jf.v_forward, jf.v_backward)
    plain[0] = problem.v0
    changed = np.flatnonzero(jf.v_f != plain)
    if changed.size:
        assert changed[0] >= 1
        np.testing.assert_array_equal(jf.v_f[changed], np.minimum(np.sqrt(b_env), limit)[changed])
    # ... so that the LP's hardest braking, with v_f as its ceiling and jerk reference, stays
    # below v_f: the ceiling never cuts off the motion the initial state forces on the LP
    tol_b = 10 * b_tolerance(problem)
    b, a = problem.v0**2, problem.a0
    v, ds, a_min, j_min = jf.v_f.tolist(), problem.ds.tolist(), problem.a_min.tolist(), problem.j_min.tolist()
    for i in range(problem.n - 1):
        b_next = max(b + 2.0 * a * ds[i], 0.0)
        a = max(a_min[i + 1], a + j_min[i] * ds[i] / v[i]) if v[i] > 0 else a_min[i + 1]
        b = b_next
        assert b <= v[i + 1] ** 2 * (1 + 1e-8) + tol_b, (i + 1, math.sqrt(b), v[i + 1])


@PROPS
@given(problems())
def test_results_are_deterministic(problem):
    for f in ("lp", "qp", "lp_soft"):
        r1, r2 = _solve(problem, f), _solve(problem, f)
        assert r1.status == r2.status and r1.message == r2.message
        assert np.array_equal(r1.b, r2.b, equal_nan=True) and np.array_equal(r1.a, r2.a, equal_nan=True), f


@settings(PROPS, max_examples=max(10, EXAMPLES // 10))
@given(problems(max_points=30))
def test_nlp_is_deterministic(problem):
    r1, r2 = _solve(problem, "nlp"), _solve(problem, "nlp")
    assert r1.status == r2.status
    assert np.array_equal(r1.b, r2.b, equal_nan=True) and np.array_equal(r1.a, r2.a, equal_nan=True)


@PROPS
@given(problem=problems())
def test_toml_round_trip(tmp_path_factory, problem):
    from problems.scenario import dump_scenario, load_scenario

    assert problem_from_dict(problem_to_dict(problem)) == problem
    path = tmp_path_factory.mktemp("rt") / "p.toml"
    assert load_scenario(dump_scenario(problem, path)) == problem


def test_examples_setting():
    assert EXAMPLES >= 1 and math.isfinite(EXAMPLES)


def test_the_numpy_sampler_is_seeded_and_evaluation_needs_no_tests():
    """evaluation/filter_audit.py draws the properties' problems from problems.generator (each
    problem from its own stream: the same whatever the count), and imports nothing of tests/."""
    import subprocess
    import sys

    from problems.generator import property_problems

    few, many = property_problems(5, seed=3), property_problems(12, seed=3)
    assert [problem_to_dict(p) for p in few] == [problem_to_dict(p) for p in many[:5]]
    assert problem_to_dict(property_problems(1, seed=4)[0]) != problem_to_dict(few[0])
    assert all(10 <= p.n <= 60 and 0.0 <= p.v0 <= p.v_limit[0] for p in many)
    code = ("import sys, evaluation.filter_audit as a; a.audit(a.property_problems(2)); "
            "sys.exit(any(m == 'tests' or m.startswith('tests.') for m in sys.modules))")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True).returncode == 0
