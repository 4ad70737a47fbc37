"""Audit of the jerk filter's infeasibility verdicts against the exact NLP.

Generates random problems (the property tests' sampler :func:`problems.generator.property_problem`,
drawn here from seeded numpy streams, :func:`problems.generator.property_problems`; the tests
draw it through hypothesis), plus a numpy generator of straight roads with speed zones whose initial
acceleration is drawn over the whole ``[a_min, a_max]``), solves each with ``lp`` and ``nlp``
and counts how often the LP says ``infeasible`` while the NLP solves, split by who said it
(the jerk filter, or the LP solver under the filter's ceiling) and checked against the shared
rigorous pre-check :func:`formulations.base.braking_check` on the obstacle-filtered limit.

    python -m evaluation.filter_audit --property 2000 --random 2000 [--seed 0] [--out audit.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from collections import Counter

import numpy as np

from formulations import solve
from formulations.base import braking_check
from problems.generator import property_problems
from problems.problem import Problem, piecewise


def random_problems(count: int, seed: int = 0) -> list[Problem]:
    """Straight roads (uniform grids of 20..80 points) with up to three speed zones, a stop or
    not at the end, per-problem limits, and ``v0``, ``a0`` drawn over their whole valid range."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        n = int(rng.integers(20, 81))
        ds = float(rng.uniform(0.05, 0.5))
        s = np.arange(n) * ds
        base = float(rng.uniform(0.5, 8.0))
        zones = []
        for _ in range(int(rng.integers(0, 4))):
            lo = float(rng.uniform(0, s[-1]))
            zones.append((lo, lo + float(rng.uniform(0.2, s[-1])), float(rng.choice([0.0, rng.uniform(0.1, base)]))))
        v_max = piecewise(s, base, zones)
        a_min, a_max = -float(rng.uniform(0.2, 3.0)), float(rng.uniform(0.2, 3.0))
        j_min, j_max = -float(rng.uniform(0.2, 3.0)), float(rng.uniform(0.2, 3.0))
        v0 = float(rng.uniform(0.0, 1.0)) * float(v_max[0])
        a0 = float(rng.uniform(a_min, a_max))
        if v0**2 + 2 * a0 * ds < 0:  # a0 held over the first segment must not reverse the vehicle
            a0 = max(a0, -v0**2 / (2 * ds))
        v_terminal = None if rng.random() < 0.4 else 0.0
        out.append(Problem(s=s, v_max=v_max, a_min=a_min, a_max=a_max, j_min=j_min, j_max=j_max, v0=v0, a0=a0,
                           v_terminal=v_terminal, name="audit"))
    return out


def audit(problems: list[Problem], verbose: bool = False) -> dict:
    """Solve each problem with lp and nlp; the counts and the problems where they disagree."""
    counts: Counter = Counter()
    cases = []
    t0 = time.perf_counter()
    for k, p in enumerate(problems):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            lp = solve(p, "lp")
            nlp = solve(p, "nlp")
        by_filter = lp.status == "infeasible" and lp.message.startswith("jerk filter:")
        counts[f"lp {lp.status}"] += 1
        counts[f"nlp {nlp.status}"] += 1
        if lp.status == "infeasible":
            counts["lp infeasible by the jerk filter" if by_filter else "lp infeasible by the LP solver"] += 1
            if nlp.status == "solved":
                counts["LP infeasible, NLP solved"] += 1
                counts["LP infeasible, NLP solved (filter)" if by_filter else "LP infeasible, NLP solved (LP solver)"] += 1
                m = nlp.metrics  # the NLP's plan checked against the exact constraints
                exact = max(m.max_v_violation, m.max_a_violation, m.max_jerk_violation) <= 1e-6
                counts["LP infeasible, NLP solved, NLP plan exact to 1e-6"] += int(exact)
                cases.append({"index": k, "v0": p.v0, "a0": p.a0, "n": p.n, "by_filter": by_filter,
                              "lp": lp.message, "nlp_objective": nlp.objective, "nlp_exact": exact})
            if by_filter:
                limit = lp.extras.get("obstacle_limit")
                ceiling = p.v_limit if limit is None else limit.v_hat
                proven, _ = braking_check(p, ceiling, jerk=True)
                counts["filter infeasible, braking_check proves it" if not proven
                       else "filter infeasible, braking_check does not prove it"] += 1
        if lp.status == "solved":
            counts["lp solved, exact jerk violation > 1e-6"] += int(lp.metrics.max_jerk_violation > 1e-6)
            counts["lp solved, v violation > 1e-6"] += int(lp.metrics.max_v_violation > 1e-6)
        if verbose and (k + 1) % 200 == 0:
            print(f"{k + 1}/{len(problems)} {time.perf_counter() - t0:.0f}s {dict(counts)}", file=sys.stderr, flush=True)
    return {"problems": len(problems), "counts": dict(sorted(counts.items())), "disagreements": cases}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--property", "--hypothesis", dest="property", type=int, default=2000,
                    help="problems of the property tests' sampler (problems.generator.property_problems)")
    ap.add_argument("--random", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out")
    ap.add_argument("-v", "--verbose", action="store_true")
    args = ap.parse_args(argv)
    report = {}
    if args.property:
        report["property"] = audit(property_problems(args.property, args.seed), args.verbose)
    if args.random:
        report["random"] = audit(random_problems(args.random, args.seed), args.verbose)
    text = json.dumps(report, indent=1)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text)
    for name, r in report.items():
        print(name, r["problems"], json.dumps(r["counts"], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
