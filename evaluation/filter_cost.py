r"""What the velocity-limit filter costs: the filtered formulations against ``nlp_time``.

``nlp_time`` solves the exact NLP with the obstacles as arrival-time windows (every
pass/yield branch); the filtered ``nlp`` solves the same exact NLP under the filter's speed
ceiling, and the filtered ``lp`` the paper's pipeline. On the same problem and objective the
difference is the price of handling obstacles through a ceiling:

.. math::

    \text{cost} = \frac{J_{\text{filtered}} - J_{\text{nlp\_time}}}{|J_{\text{nlp\_time}}|},
    \qquad J = -\sum_i w_i b_i,

with the travel times side by side (``inf`` where the filtered plan rests: it stops for good
behind a static obstacle or waits at a stop line for an unspecified time). Timing: the
median over ``runs`` solves at N = 300 of one Ipopt call of the chosen branch, of the whole
branch set (every Ipopt call) and of the answer (with the initial filtered solve).

Run ``python -m evaluation.filter_cost [--runs 11] [--timing]``: prints the tables as
Markdown (the README's table is its output).
"""

from __future__ import annotations

import argparse
import math
import statistics
from typing import Any, Sequence

from formulations import solve
from problems.problem import Obstacle, Problem
from problems.scenario import builtin_scenarios, load_scenario

from .report import markdown_table

#: The README's Python example (a car cutting in at 8 m, 2-7 s, at 2 m/s).
README_EXAMPLE = dict(ds=0.1, points=300, v_max=5.0, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8, v0=0.5)


def readme_example() -> Problem:
    """The problem of the README's Python API example."""
    kw = dict(README_EXAMPLE)
    return Problem.uniform(kw.pop("ds"), kw.pop("points"), **kw, name="readme example",
                           obstacles=(Obstacle(s_in=8.0, t_in=2.0, t_out=7.0, v=2.0),))


def problems(names: Sequence[str] | None = None) -> list[Problem]:
    """The README example and the built-ins (or ``names`` of them; ``"readme"`` for the example)."""
    names = list(names) if names else ["readme", *sorted(builtin_scenarios())]
    return [readme_example() if n == "readme" else load_scenario(n) for n in names]


def _time(r) -> str:
    t = r.metrics.travel_time_s
    if math.isfinite(t):
        return f"{t:.2f}"
    return f"inf (rests at {r.metrics.stalled_at_s:g} m)" if r.metrics.stalled_at_s is not None else "inf"


def cost_rows(names: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """One row per problem: objective and travel time of ``lp``, ``nlp`` and ``nlp_time``, the
    filter's cost on the exact NLP, ``nlp_time``'s branch."""
    rows = []
    for p in problems(names):
        lp, nlp, exact = (solve(p, f) for f in ("lp", "nlp", "nlp_time"))
        rows.append({
            "scenario": p.name,
            "lp J": lp.objective, "lp T (s)": _time(lp),
            "nlp J": nlp.objective, "nlp T (s)": _time(nlp),
            "nlp_time J": exact.objective, "nlp_time T (s)": _time(exact),
            "filter's cost (nlp)": f"{100 * (nlp.objective - exact.objective) / abs(exact.objective):.1f} %",
            "branch": "/".join(exact.extras["branches"] or ()) + (
                f", rests at {exact.extras['rest_at_s']:g} m" if exact.extras.get("rest_at_s") is not None else "")
                + (f", stops at {exact.extras['stop_at_s']:g} m" if exact.extras.get("stop_at_s") is not None else ""),
            "NLPs": exact.extras["nlps_solved"],
        })
        for r in (lp, nlp, exact):  # a result that is not a solved, safe plan says so in its J
            if r.status != "solved":
                rows[-1][f"{r.formulation} J"] = f"{r.status}: {r.objective:.1f}"
    return rows


def timing_rows(names: Sequence[str] | None = None, runs: int = 11) -> list[dict[str, Any]]:
    """Median times (ms) of ``nlp_time`` per problem: the Ipopt call that gave the answer (one
    branch, one start), the branch set (every Ipopt call), and the answer with its initial
    filtered ``nlp`` solve; the filtered ``nlp`` alone for scale."""
    rows = []
    for p in problems(names):
        solve(p, "nlp_time")  # compile and warm up
        one, branch_set, total, filtered = [], [], [], []
        for _ in range(runs):
            r = solve(p, "nlp_time")
            one.append(r.extras["branch_solve_time_s"])
            branch_set.append(r.solve_time)
            total.append(r.total_time)
            filtered.append(solve(p, "nlp").total_time)
        rows.append({"scenario": p.name, "N": p.n, "NLPs": r.extras["nlps_solved"],
                     "one branch (ms)": 1e3 * statistics.median(one),
                     "branch set (ms)": 1e3 * statistics.median(branch_set),
                     "with initial nlp (ms)": 1e3 * statistics.median(total),
                     "filtered nlp (ms)": 1e3 * statistics.median(filtered)})
    return rows


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="built-in scenarios ('readme': the README example); default all")
    parser.add_argument("--timing", action="store_true", help="also time nlp_time (median of --runs solves)")
    parser.add_argument("--runs", type=int, default=11)
    args = parser.parse_args(argv)
    rows = cost_rows(args.names)
    print(markdown_table(rows, list(rows[0]), floatfmt=".1f"))
    if args.timing:
        rows = timing_rows(args.names, args.runs)
        print()
        print(markdown_table(rows, list(rows[0]), floatfmt=".3g"))


if __name__ == "__main__":
    main()
