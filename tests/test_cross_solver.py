"""Every installed solver of a formulation against every other, on degenerate random problems.

A solver's answer is worth something only if another solver, asked the same question, gives
the same one. For each formulation this property solves one random problem with *every*
installed solver it accepts, each chosen explicitly (no fallback), and asserts:

* no two solvers disagree on feasibility: one ``solved`` and another ``infeasible`` means one
  of them is wrong (``failed`` is allowed: an honest failure, never a wrong answer);
* every ``solved`` profile meets the formulation's hard limits in m/s, m/s^2 and m/s^3
  (measured here by :func:`problems.metrics.measure`, independently of the verdict);
* the objectives of the solved ones agree (the reported objective is that of the profile).

The generator is its own (not the one of ``tests/test_properties.py``), aimed at what broke
solvers before (issue 11): segments down to 1e-5 m beside metre-long ones, speed zones that
touch, zero limits and stops, a tight jerk with a loose acceleration and the reverse, a large
initial acceleration, grids of 3 points. Grid sizes come from a short list so that each
solver's compiled program is reused.

``JERKPLAN_FUZZ_EXAMPLES`` sets the number of examples per formulation (200 in ``make test``,
5000 in ``make fuzz``).
"""

from __future__ import annotations

import os
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from formulations import FORMULATIONS, SOLVERS, solve
from formulations.result import FAILED, INFEASIBLE, SOLVED, UNSAFE
from formulations.verdict import A_TOL, J_TOL, V_TOL
from problems.problem import Problem

EXAMPLES = int(os.environ.get("JERKPLAN_FUZZ_EXAMPLES", "200"))
PROPS = settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None, print_blob=True,
                 phases=(Phase.explicit, Phase.reuse, Phase.generate) if os.environ.get("JERKPLAN_NO_SHRINK") else tuple(Phase),
                 suppress_health_check=list(HealthCheck))
SIZES = (3, 4, 5, 8, 13, 21)
#: Solvers held to the hard limits but not to the others' feasibility verdict, and whose objective
#: is compared at 1e-3 relative only: FATROP (an NLP interior point on the stage-wise form) stops
#: 1e-8 outside active rows (within the verdict's 1e-6 tolerances), which on grids with
#: sub-millimetre segments bought up to 3.5e-4 relative on the LP; after other problems it
#: "solved" an LP with a Farkas certificate of infeasibility (which it fails when asked fresh) by a
#: dynamics residual of 3.7e-8 m/s^2 that is 6.1e-5 m/s of speed next to a standstill.
LOOSE = ("fatrop",)
#: Iterations allowed to any solver on these N <= 21 problems (each needs tens to hundreds).
MAX_ITER = 5000
#: The formulations whose solvers are compared (the NLP has one solver: tests/test_properties.py
#: compares it with the LP instead).
COMPARED = ("lp", "qp", "lp_soft", "qp_linf", "autoware_qp")

finite = dict(allow_nan=False, allow_infinity=False, allow_subnormal=False)


def _log_uniform(draw, lo: float, hi: float) -> float:
    return float(10.0 ** draw(st.floats(np.log10(lo), np.log10(hi), **finite)))


@st.composite
def degenerate_problems(draw) -> Problem:
    """A valid problem with the features that broke solvers (module docstring)."""
    n = draw(st.sampled_from(SIZES))
    steps = []
    for _ in range(n - 1):
        kind = draw(st.sampled_from(("normal", "normal", "normal", "short", "tiny")))
        steps.append({"normal": lambda: draw(st.floats(0.05, 3.0, **finite)),
                      "short": lambda: draw(st.sampled_from((1e-3, 2e-3, 5e-3))),
                      "tiny": lambda: draw(st.sampled_from((1e-5, 1e-4)))}[kind]())
    s = np.concatenate([[0.0], np.cumsum(steps)])
    base = draw(st.floats(0.3, 30.0, **finite))
    v_max = np.full(n, base)
    for _ in range(draw(st.integers(0, 2))):  # zones on whole points: they may touch or overlap
        i = draw(st.integers(0, n - 1))
        k = draw(st.integers(i, n - 1))
        v_max[i:k + 1] = np.minimum(v_max[i:k + 1], draw(st.one_of(st.just(0.0), st.floats(0.05, base, **finite))))
    # tight jerk with loose acceleration, and the reverse: both drawn over 2.5 decades
    a_lo, a_hi = -_log_uniform(draw, 0.05, 5.0), _log_uniform(draw, 0.05, 5.0)
    j_lo, j_hi = -_log_uniform(draw, 0.05, 10.0), _log_uniform(draw, 0.05, 10.0)
    v_terminal = draw(st.one_of(st.none(), st.just(0.0), st.floats(0.0, float(v_max[-1]), **finite)))
    v0 = draw(st.floats(0.0, 1.0, **finite)) * float(v_max[0])
    a0 = draw(st.one_of(st.just(0.0), st.just(a_lo), st.just(a_hi), st.floats(a_lo, a_hi, **finite)))
    return Problem(s=s, v_max=v_max, a_min=a_lo, a_max=a_hi, j_min=j_lo, j_max=j_hi, v0=v0, a0=a0,
                   v_terminal=v_terminal, name="cross")


def _installed(formulation: str) -> list[str]:
    return [s for s in FORMULATIONS[formulation].solvers if SOLVERS[s].available()]


def _objective_tolerance(formulation: str, problem: Problem, ref) -> float:
    """How far two solvers' objectives may be apart, absolute, around the profile ``ref``.

    1e-6 relative (the solvers' optimality tolerances are 1e-8 .. 1e-10; 1e-4 on sub-millimetre
    segments, see the code), plus what the
    verdict's own tolerances allow: two profiles that each meet the rows to ``V_TOL`` and
    ``A_TOL`` may differ in objective by its gradient times those tolerances. That is
    ``sum_i w_i 2 v_i V_TOL`` through the ceiling and, for the QP's smoothness term
    ``w_smooth sum (a_{i+1}-a_i)^2/ds_i``, ``sum 2 w_smooth |a_{i+1}-a_i|/ds_i 2 A_TOL`` (on a
    5 mm segment with w_smooth = 500 FATROP's dynamics, 1e-6 m/s^2 from exact, bought 6e-6
    relative). The soft formulations charge their weights on the round-off of every row.
    """
    v = np.maximum(ref.v, 0.0)
    through_b = float(np.sum(2.0 * v * V_TOL * np.maximum(1.0, v)))
    extra = {"lp_soft": 1e5 * 3 * problem.n * 1e-9, "autoware_qp": 1e-6 * problem.n}.get(formulation, 0.0)
    if formulation == "qp":
        extra += float(np.sum(2.0 * 500.0 * np.abs(np.diff(ref.a)) / problem.ds * 2.0 * A_TOL))
    # below 1 mm the rows of a(b) carry eps b / ds^2 of round-off (9e-6 /s^2 on 1e-5 m beside
    # b ~ 4): optima of the same LP then differ by up to 8e-6 relative (CLP against HiGHS,
    # HPIPM and FATROP on one such grid); 1e-4 relative there, 1e-6 elsewhere
    rtol = 1e-4 if float(np.min(problem.ds)) < 1e-3 else 1e-6
    return rtol * (1.0 + abs(ref.objective)) + through_b + extra


def _hard_limits_met(formulation: str, r) -> str:
    """Empty when ``r``'s profile meets ``formulation``'s hard limits in user units (measured
    here, not by the verdict); else what is broken."""
    p, m, hard = r.problem, r.metrics, FORMULATIONS[formulation].hard
    v_tol = V_TOL * np.maximum(1.0, r.v_ceiling)
    if "ceiling" in hard and np.any(r.v - r.v_ceiling > v_tol):
        return f"speed over the ceiling by {np.max(r.v - r.v_ceiling):.3g} m/s"
    if "a" in hard and m.max_a_violation > A_TOL * max(1.0, float(np.max(-p.a_min)), float(np.max(p.a_max))):
        return f"acceleration by {m.max_a_violation:.3g} m/s^2"
    if "j" in hard and m.max_jerk_violation > J_TOL * max(1.0, float(np.max(-p.j_min)), float(np.max(p.j_max))):
        return f"exact jerk by {m.max_jerk_violation:.3g} m/s^3"
    if abs(r.v[0] - p.v0) > V_TOL or abs(r.a[0] - p.a0) > A_TOL:
        return "initial state"
    return ""


def _feasible_within_tolerance(problem: Problem) -> bool:
    """Whether ``problem`` with every limit loosened by the verdict's tolerances (speed by
    ``V_TOL``, acceleration by ``A_TOL``, jerk by ``J_TOL``, each times max(1, |limit|)) is
    feasible, by HiGHS on the filtered LP: then "solved" within tolerance and "infeasible"
    are both true answers."""
    loose = lambda x, tol: np.asarray(x, float) + np.sign(np.asarray(x, float)) * tol * np.maximum(1.0, np.abs(x))
    relaxed = Problem(s=problem.s, v_max=problem.v_max + V_TOL * np.maximum(1.0, problem.v_max),
                      a_min=loose(problem.a_min, A_TOL), a_max=loose(problem.a_max, A_TOL),
                      j_min=loose(problem.j_min, J_TOL), j_max=loose(problem.j_max, J_TOL),
                      v0=problem.v0, a0=problem.a0, v_terminal=problem.v_terminal, name="relaxed")
    return solve(relaxed, "lp", solver="highs").status == SOLVED


@pytest.mark.parametrize("formulation", COMPARED)
def test_every_solver_agrees(formulation):
    solvers = _installed(formulation)
    if len(solvers) < 2:
        pytest.skip(f"fewer than two solvers of {formulation} installed: {solvers}")

    @PROPS
    @given(degenerate_problems())
    def check(problem):
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # a RuntimeWarning (sqrt of negative, 0/0) is a bug too
            # max_iter bounds every solver (nWSR, ADMM steps, pivots): qpOASES on Autoware's QP
            # otherwise cycles through its 100000 working sets for minutes; failed is allowed
            results = {s: solve(problem, formulation, solver=s, max_iter=MAX_ITER) for s in solvers}
        for s, r in results.items():
            assert r.status in (SOLVED, INFEASIBLE, FAILED, UNSAFE), (s, r.status)
            assert r.message and "\n" not in r.message, (s, r.message)
        solved = {s: r for s, r in results.items() if r.status in (SOLVED, UNSAFE)}
        for s, r in solved.items():  # every solved profile, FATROP's too, meets the hard limits
            broken = _hard_limits_met(formulation, r)
            assert not broken, (s, broken, r.message)
        loose = {s: r for s, r in solved.items() if s in LOOSE}
        solved = {s: r for s, r in solved.items() if s not in LOOSE}
        infeasible = [s for s, r in results.items() if r.status == INFEASIBLE and s not in LOOSE]
        if solved and infeasible:
            # allowed only where the problem is infeasible by less than the verdict's tolerance
            # (a0 = 1e-8 m/s^2 into a zero ceiling 1e-5 m ahead: 4.5e-7 m/s over it, no more)
            assert _feasible_within_tolerance(problem), {s: (r.status, r.message) for s, r in results.items()}
        if len(solved) >= 2:
            ref = min(solved.values(), key=lambda r: r.objective)
            objectives = {s: r.objective for s, r in solved.items()}
            best = min(objectives.values())
            tol = _objective_tolerance(formulation, problem, ref)
            for s, r in loose.items():  # compared on their own, loosely (see LOOSE)
                assert r.objective >= best - 1e-3 * (1.0 + abs(best)), (s, r.objective, objectives)
            assert max(objectives.values()) - best <= tol, {s: (r.objective, r.message) for s, r in solved.items()}

    check()


def test_the_generator_reaches_its_degenerate_cases():
    """The generator is no test if it never draws what it is for: over 300 draws, tiny segments,
    zero limits, touching zones, 3-point grids and a0 at a limit all occur."""
    seen = {"tiny": 0, "zero": 0, "three": 0, "a0_at_limit": 0, "tight_jerk": 0}

    @settings(max_examples=300, derandomize=True, database=None, deadline=None,
              suppress_health_check=list(HealthCheck))
    @given(degenerate_problems())
    def count(p):
        seen["tiny"] += bool(np.min(p.ds) <= 1e-4)
        seen["zero"] += bool(np.any(p.v_max == 0.0))
        seen["three"] += p.n == 3
        seen["a0_at_limit"] += p.a0 in (float(p.a_min[0]), float(p.a_max[0]))
        seen["tight_jerk"] += float(p.j_max[0]) < 0.2 * float(p.a_max[0])

    count()
    assert all(v >= 10 for v in seen.values()), seen
