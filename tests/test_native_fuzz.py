"""A seeded fuzz of jerkplan's C solvers against established ones, on hostile random problems.

The generator (:func:`random_problem`) is independent of the property tests': it aims at the
inputs that broke the native code before, degenerate grids (1 mm segments between 1 m ones, as
in the heap-corruption reproducer of issue 11), speed zones that touch or stop the vehicle,
initial accelerations at their limits, tight jerk with loose acceleration and the reverse.
Every run also starts with the reproducers of issue 11 (:data:`REGRESSIONS`).

Each problem is solved twice over, in two phases that can run in different processes:

* :func:`native_results`: ``banded_simplex`` (cold, and warm from its own basis) and
  ``banded_ipm`` on the LP through the solver adapters directly (so that no pre-check decides
  in their place) and through :func:`formulations.solve`; ``banded_ipm`` on the QP and the
  soft LP. This is the phase ``make sanitize`` runs under AddressSanitizer and UBSan;
* :func:`reference_results`: HiGHS (``highspy``) on the LP, PIQP on the QP and HiGHS through
  CasADi on the soft LP. CasADi loads these plugins with ``RTLD_DEEPBIND``, which
  AddressSanitizer refuses, hence the separate phase.

:func:`compare` then checks status and objective, and :func:`known_issue` names the
disagreements already reported elsewhere (counted apart, never silently): any other one fails
the run. Command line: ``python -m tests.test_native_fuzz --count 300 [--seed 0]`` (both phases
here), ``--native-only FILE`` (the first phase, results to FILE), ``--against FILE`` (the
second phase, compared with FILE).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
import pytest

from problems.model import CrossedBounds
from problems.problem import Problem, piecewise

# Objective tolerances, relative. Two certified LP vertices agree to rounding; the IPM is
# certified to gap_tol = 1e-8. The QP's is relative to the size of its parts (progress and
# penalty, which can nearly cancel: what banded_ipm certifies against); PIQP's own accuracy on
# these grids is ~1e-7 of it. The soft LP adds HiGHS's slack budget (below).
LP_RTOL_SIMPLEX = 1e-9
LP_RTOL_IPM = 1e-8
QP_RTOL = 1e-6

#: The reproducers of issue 11 that reach the native solvers, always run first.
REGRESSIONS = (
    # item 1: the ratio test found no leaving row (heap corruption)
    dict(s=[0, 1, 1.001, 2.003, 3.003, 5.006, 5.007, 9.008, 9.009], v_max=3, a_min=-3, a_max=3, j_min=-3,
         j_max=0.1, v0=1.5, a0=3, v_terminal=0),
    # item 4: banded_ipm's QP objective on a 0.1 mm segment
    dict(s=[0.0, 0.1, 0.3, 0.3001], v_max=30.0, a_min=-0.5, a_max=1.0, j_min=-3.0, j_max=0.1, v0=20.0, a0=0.0),
    # item 5: the LP's vertex on 1 mm segments
    dict(s=[0.0, 1.0, 6.001, 6.002, 6.003, 6.004, 6.009], v_max=[1, 1, 1, 1, 1, 1, 0.5], a_min=-1, a_max=1,
         j_min=-1, j_max=1, v0=1.0, a0=0.0),
    # item 7: a feasible QP PIQP calls infeasible
    dict(s=[0.0, 0.001, 1.002], v_max=0.5, a_min=-1, a_max=1, j_min=-1, j_max=1, v0=0.2, a0=-1.0),
)


def random_problem(rng: np.random.Generator) -> Problem:
    """One random valid problem aimed at the native solvers' edge cases.

    Parameters
    ----------
    rng : numpy.random.Generator
        The source of randomness (seeded by the caller: the same seed, the same problem).

    Returns
    -------
    Problem
        A problem that passes validation: the initial state within its limits.
    """
    n = int(rng.integers(3, 61))
    kind = rng.choice(["uniform", "mixed", "degenerate"])
    if kind == "uniform":
        steps = np.full(n - 1, float(rng.choice([0.01, 0.05, 0.1, 0.5, 1.0, 2.0])))
    elif kind == "mixed":
        steps = rng.uniform(0.05, 2.0, n - 1)
    else:  # long segments and 1 mm (or shorter) ones, as in the reproducer
        steps = np.where(rng.random(n - 1) < 0.4, rng.choice([1e-3, 1e-4, 1e-5], n - 1), rng.uniform(0.5, 4.0, n - 1))
    s = np.concatenate([[0.0], np.cumsum(steps)])
    length = float(s[-1])

    base = float(rng.choice([0.5, 1.0, 3.0, 5.0, 15.0, 30.0]))
    zones = []
    edge = float(rng.uniform(0.0, length))
    for _ in range(int(rng.integers(0, 4))):
        begin = edge if rng.random() < 0.5 else float(rng.uniform(0.0, length))  # touching zones
        end = begin + float(rng.uniform(1e-3, max(length / 3, 2e-3)))
        value = 0.0 if rng.random() < 0.3 else float(rng.uniform(0.01, base))  # 0: a stop
        zones.append((begin, end, value))
        edge = end
    v_max = piecewise(s, base, zones)

    style = rng.choice(["plain", "tight_jerk", "tight_accel", "per_point"])
    if style == "tight_jerk":  # loose acceleration, tiny jerk (the reproducer's j_max = 0.1)
        a_lim, j_lim = (3.0, 10.0), (0.01, 0.2)
    elif style == "tight_accel":
        a_lim, j_lim = (0.05, 0.3), (3.0, 20.0)
    else:
        a_lim, j_lim = (0.2, 3.0), (0.2, 3.0)

    def limit(lo, hi):
        return rng.uniform(lo, hi, n) if style == "per_point" else float(rng.uniform(lo, hi))

    a_min, a_max = -np.asarray(limit(*a_lim)), np.asarray(limit(*a_lim))
    j_min, j_max = -np.asarray(limit(*j_lim)), np.asarray(limit(*j_lim))
    kappa = a_lat = None
    if rng.random() < 0.2:
        kappa = piecewise(s, 0.0, [(float(rng.uniform(0, length)), length, float(rng.uniform(-0.5, 0.5)))],
                          combine=None)
        a_lat = float(rng.uniform(0.3, 3.0))
    terminal = rng.choice(["none", "stop", "slow"])
    probe = Problem(s=s, v_max=v_max, a_min=a_min, a_max=a_max, j_min=j_min, j_max=j_max, v0=0.0,
                    kappa=kappa, a_lat_max=a_lat)
    v_end = float(probe.v_limit[-1])
    v_terminal = None if terminal == "none" else 0.0 if terminal == "stop" else float(rng.uniform(0, 1)) * v_end
    v_start = float(probe.v_limit[0])
    v0 = float(rng.choice([0.0, 0.5, 1.0, rng.uniform()])) * v_start
    a_lo, a_hi = float(a_min.flat[0]), float(a_max.flat[0])
    # mostly gentle starts (the edge cases are in the grid and the limits), sometimes at a limit
    a0 = float(rng.choice([0.0, 0.0, a_lo, a_hi, rng.uniform(0.2 * a_lo, 0.2 * a_hi)]))
    return Problem(s=s, v_max=v_max, a_min=a_min, a_max=a_max, j_min=j_min, j_max=j_max, v0=v0, a0=a0,
                   v_terminal=v_terminal, kappa=kappa, a_lat_max=a_lat, name="native-fuzz")


def problems(count: int, seed: int) -> list[Problem]:
    """The regressions, then ``count`` random problems from ``seed`` (the same for every run)."""
    rng = np.random.default_rng(seed)
    return [Problem(name="issue-11", **kw) for kw in REGRESSIONS] + [random_problem(rng) for _ in range(count)]


def _adapter_status(out) -> str:
    if out.success:
        return "solved"
    return "infeasible" if "infeasible" in out.message.lower() else "failed"


def _record(status: str, objective: float, message: str) -> dict:
    return {"status": status, "objective": None if not math.isfinite(objective) else float(objective),
            "message": message}


def native_results(problem: Problem) -> dict[str, dict]:
    """What jerkplan's C solvers say about ``problem``: status, objective, message per run."""
    from formulations import solve
    from tests.conftest import lp_program

    out = {}
    for solver, warm in (("banded_simplex", False), ("banded_simplex", True), ("banded_ipm", False)):
        try:
            program, numbers = lp_program(problem, solver)
        except CrossedBounds as proof:  # the model's numbers prove it before any solver runs
            out[f"lp adapter {solver}{' warm' if warm else ''}"] = _record("infeasible", math.nan, f"pre-check: {proof}")
            continue
        o = program.solve(*numbers, warm=warm)
        out[f"lp adapter {solver}{' warm' if warm else ''}"] = _record(_adapter_status(o), o.objective,
                                                                       o.message)
    for formulation, solver in (("lp", "banded_simplex"), ("lp", "banded_ipm"), ("qp", "banded_ipm"),
                                ("lp_soft", "banded_ipm")):
        r = solve(problem, formulation, solver=solver)
        out[f"{formulation} {solver}"] = _record(r.status, r.objective, r.message)
    # the objective of the returned profile itself (item 4), and the size of its parts (what the
    # IPM's certificate is relative to: a QP's progress and penalty can nearly cancel)
    if out["qp banded_ipm"]["status"] == "solved":
        r = solve(problem, "qp", solver="banded_ipm")
        progress, penalty = -float(np.sum(r.b)), 500.0 * float(np.sum(np.diff(r.a) ** 2 / problem.ds))
        out["qp banded_ipm"].update(profile_objective=progress + penalty, size=1.0 + abs(progress) + abs(penalty))
    if out["lp_soft banded_ipm"]["status"] == "solved":
        from tests.test_properties import _soft_objective

        r = solve(problem, "lp_soft", solver="banded_ipm")
        out["lp_soft banded_ipm"]["profile_objective"] = _soft_objective(problem, r)
    return out


def reference_results(problem: Problem) -> dict[str, dict]:
    """What the established solvers say about ``problem`` (the keys :func:`compare` pairs)."""
    from formulations import solve
    from tests.conftest import lp_program

    try:
        program, numbers = lp_program(problem, "highspy")
    except CrossedBounds as proof:  # as native_results: proven before any solver runs
        out = {"lp adapter highspy": _record("infeasible", math.nan, f"pre-check: {proof}")}
    else:
        o = program.solve(*numbers)
        out = {"lp adapter highspy": _record(_adapter_status(o), o.objective, o.message)}
    for formulation, solver in (("lp", "highspy"), ("qp", "piqp"), ("lp_soft", "highs")):
        r = solve(problem, formulation, solver=solver)
        out[f"{formulation} {solver}"] = _record(r.status, r.objective, r.message)
    return out


#: (native key, reference key, relative objective tolerance)
PAIRS = (
    ("lp adapter banded_simplex", "lp adapter highspy", LP_RTOL_SIMPLEX),
    ("lp adapter banded_simplex warm", "lp adapter highspy", LP_RTOL_SIMPLEX),
    ("lp adapter banded_ipm", "lp adapter highspy", LP_RTOL_IPM),
    ("lp banded_simplex", "lp highspy", LP_RTOL_SIMPLEX),
    ("lp banded_ipm", "lp highspy", LP_RTOL_IPM),
    ("qp banded_ipm", "qp piqp", QP_RTOL),
    ("lp_soft banded_ipm", "lp_soft highs", LP_RTOL_IPM),
)


#: Below this segment length the LP's rows have coefficients ~1 / ds^2 > 1e8: a bound moved by
#: a solver's feasibility tolerance (1e-9) moves the optimum by up to ~1e-5 relative.
ILL_CONDITIONED_DS = 1e-4


def known_issue(key: str, mine: dict, ref: dict, problem: Problem) -> str:
    """The issue a disagreement is already filed under, or ``""`` (then it fails the run).

    Only *no answer* from jerkplan's solvers is known here (``solve`` then falls back to the
    next solver), and the QP objective of item 4 (a reported objective that its own profile
    does not have): never a wrong verdict, nor a wrong objective of a profile.
    """
    if ref["status"] == "failed":
        return "the reference solver failed"
    if "banded_ipm" in key and mine["status"] == "failed":
        if ref["status"] == "infeasible":
            return "banded_ipm does not prove infeasibility (README)"
        return "issue 11 item 8: banded_ipm fails where the reference solves"
    if "banded_simplex" in key and mine["status"] == "failed":
        return f"banded_simplex gives no verdict where HiGHS says {ref['status']} (solve() falls back)"
    if key in ("qp banded_ipm", "lp_soft banded_ipm") and mine["status"] == ref["status"] == "solved":
        own = mine["profile_objective"]
        if abs(own - mine["objective"]) > QP_RTOL * mine.get("size", 1.0 + abs(own)):
            return f"issue 11 item 4: banded_ipm's {key.split()[0]} objective is not that of its profile"
        if "certified relative gap -" in mine["message"]:  # below its own dual bound: not f(x)
            return f"issue 11 item 4: banded_ipm's {key.split()[0]} objective under a negative certified gap"
    if key == "qp banded_ipm" and ref["status"] == "infeasible" and mine["status"] == "solved":
        return "issue 11 item 7: PIQP calls a feasible QP infeasible"
    if mine["status"] == ref["status"] == "solved" and float(np.min(problem.ds)) < ILL_CONDITIONED_DS:
        return f"objectives differ on a grid with segments < {ILL_CONDITIONED_DS:g} m (ill-conditioned)"
    return ""


@dataclass
class Report:
    """Counts of the comparisons, the known disagreements by issue, and the new ones."""

    counts: Counter = field(default_factory=Counter)
    known: Counter = field(default_factory=Counter)
    errors: list[str] = field(default_factory=list)


def compare(problem: Problem, mine: dict[str, dict], ref: dict[str, dict], report: Report, tag: str = "") -> None:
    """Compare one problem's native results with its references (status, then objective)."""
    for key, ref_key, rtol in PAIRS:
        a, b = mine[key], ref[ref_key]
        agree = a["status"] == b["status"]
        if agree and a["status"] == "solved":
            allowed = rtol * a.get("size", 1.0 + abs(b["objective"]))
            if key.startswith("lp_soft"):  # HiGHS meets each slack's row to 1e-9 at weight 1e5
                # and the objective is the profile's: each slack recomputed from b, whose
                # round-off at 1e5 per unit was 3.9e-8 of it between the two (seed 11)
                allowed += 3 * 1e5 * 1e-9 * problem.n + 1e-7 * (1.0 + abs(b["objective"]))
            agree = abs(a["objective"] - b["objective"]) <= allowed
        if agree:
            report.counts[f"{key}: agrees ({a['status']})"] += 1
        elif why := known_issue(key, a, b, problem):
            report.known[f"{key}: {why}"] += 1
        else:
            report.counts[f"{key}: DISAGREES"] += 1
            report.errors.append(f"{tag} {key}: {a['status']} {a['objective']} ({a['message']}) vs "
                                 f"{ref_key}: {b['status']} {b['objective']} ({b['message']})")


def run(count: int, seed: int, native: list[dict] | None = None, verbose: bool = False) -> Report:
    """Both phases on the problems of ``(count, seed)``, or the reference phase against the
    native results ``native`` recorded by another process.

    Parameters
    ----------
    count, seed : int
        Which problems (:func:`problems`).
    native : list of dict, optional
        :func:`native_results` of each problem, from ``--native-only``.
    verbose : bool
        Print each problem's index as it starts (to find a crashing one).

    Returns
    -------
    Report
    """
    report = Report()
    for k, problem in enumerate(problems(count, seed)):
        if verbose:
            print(f"problem {k}: n = {problem.n}", flush=True)
        mine = native[k] if native is not None else native_results(problem)
        compare(problem, mine, reference_results(problem), report, tag=f"[seed {seed} #{k}]")
    return report


def print_report(report: Report, count: int, seed: int, seconds: float) -> None:
    """The counts, the known disagreements and every new one, one line each."""
    for label, n in sorted(report.counts.items()):
        print(f"{n:6d}  {label}")
    for label, n in sorted(report.known.items()):
        print(f"{n:6d}  known: {label}")
    for line in report.errors:
        print("DISAGREEMENT", line)
    print(f"{count} random problems and {len(REGRESSIONS)} regressions (seed {seed}) in {seconds:.1f} s: "
          f"{sum(report.known.values())} known disagreements, {len(report.errors)} new")


def main(argv: list[str] | None = None) -> int:
    """Command line (module docstring); exit 1 on any new disagreement."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--native-only", metavar="FILE", help="run the native phase only, results to FILE")
    parser.add_argument("--against", metavar="FILE", help="compare the references with native results in FILE")
    parser.add_argument("--verbose", action="store_true")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    if args.native_only:
        results = []
        for k, problem in enumerate(problems(args.count, args.seed)):
            if args.verbose:
                print(f"problem {k}: n = {problem.n}", flush=True)
            results.append(native_results(problem))
        with open(args.native_only, "w") as out:
            json.dump(results, out)
        print(f"native phase: {len(results)} problems in {time.perf_counter() - t0:.1f} s")
        return 0
    native = None
    if args.against:
        with open(args.against) as f:
            native = json.load(f)
    report = run(args.count, args.seed, native, args.verbose)
    print_report(report, args.count, args.seed, time.perf_counter() - t0)
    return 1 if report.errors else 0


def test_the_generator_is_seeded_and_hits_its_edge_cases():
    """The same seed gives the same problems; each edge case is drawn often."""
    assert problems(5, 7) == problems(5, 7)
    kinds = Counter()
    for p in problems(200, 3):
        kinds["degenerate"] += bool(np.min(p.ds) <= 1e-3)
        kinds["stop"] += bool(np.any(p.v_limit == 0.0))
        kinds["tight_jerk"] += bool(np.max(p.j_max) <= 0.2)
        kinds["tight_accel"] += bool(np.max(p.a_max) <= 0.3)
        kinds["at_a_limit"] += bool(p.a0 in (p.a_min[0], p.a_max[0]))
    assert min(kinds.values()) >= 10, kinds


def test_short_fuzz_agrees_with_established_solvers():
    """Both phases in this process on the regressions and 20 random problems (``make
    sanitize``: 300, the native phase under the sanitizers)."""
    from formulations import SOLVERS
    from problems import native

    if not (SOLVERS["banded_simplex"].available() and SOLVERS["banded_ipm"].available()):
        if native.compiler() is None:
            pytest.skip("no C compiler on this machine")
        pytest.fail("a C compiler exists but jerkplan's native solvers do not load")
    report = run(20, 11)
    assert not report.errors, "\n".join(report.errors)
    assert sum(report.counts.values()) >= 20 * len(PAIRS) // 2  # mostly agreements, not known issues


if __name__ == "__main__":
    sys.exit(main())
