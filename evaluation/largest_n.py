"""The largest grid each installed solver solves within a time budget on this machine.

``python -m evaluation.largest_n [--budget 10] [--out table.md]`` (not part of ``make test``):
for every formulation x solver pair, the ``normal``-like scaling problem
(:func:`problems.families.scaling_problem`, ``fixed_ds``: 3/5/4 m/s speed zones in thirds,
``ds = 0.1`` m, ``v0 = 0.5``, stop at the end, no obstacle) is solved at growing N (about x2
per step) until a solve is not ``solved`` within ``budget`` seconds of wall clock (build,
filters and solve: what a user waits for), or the memory guard refuses the grid. Every trial
runs in a child process with ``time_limit = budget`` on the solver call and is killed at
``3 x budget`` (PIQP, OSQP and qpOASES cannot be interrupted), so the script takes a few
minutes whatever the solvers do. The table gives, per pair, the largest N solved with its
time and peak memory, and the next N with what stopped it.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Any, Sequence

#: The grid sizes tried, in order (each pair stops at its first failure).
SIZES = (500, 1_000, 2_000, 5_000, 10_000, 20_000, 50_000, 100_000, 200_000, 500_000, 1_000_000, 2_000_000)
#: (formulation, solver) pairs: every solver on each class it accepts.
PAIRS = (("lp", "banded_simplex"), ("lp", "highspy"), ("lp", "banded_ipm"), ("lp", "highs"), ("lp", "piqp"),
         ("lp", "clp"), ("lp", "qpoases"), ("qp", "banded_ipm"), ("qp", "piqp"), ("qp", "osqp"),
         ("qp", "qpoases"), ("lp_soft", "banded_ipm"), ("nlp", "ipopt"))


def trial(formulation: str, solver: str, n: int, budget: float) -> dict[str, Any]:
    """One solve at N = ``n`` in this process: status, times, peak memory (MB above the start)."""
    import resource
    import time

    from problems.families import scaling_problem
    from formulations import solve
    from problems.errors import JerkplanError

    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    try:
        p = scaling_problem(n, "fixed_ds")
        r = solve(p, formulation, solver=solver, time_limit=budget)
    except JerkplanError as exc:  # the memory guard
        return {"status": "refused", "message": str(exc), "total_s": time.perf_counter() - t0}
    total = time.perf_counter() - t0
    peak = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - base) / 1024.0
    return {"status": r.status, "message": r.message, "total_s": total, "build_s": r.build_time,
            "solve_s": r.solve_time, "peak_mb": peak}


def _run_child(formulation: str, solver: str, n: int, budget: float) -> dict[str, Any]:
    code = (f"import json, sys; from evaluation.largest_n import trial; "
            f"print(json.dumps(trial({formulation!r}, {solver!r}, {n}, {budget})))")
    try:
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=3 * budget + 30,
                             cwd=Path(__file__).resolve().parent.parent)
    except subprocess.TimeoutExpired:
        return {"status": "killed", "message": f"still running after {3 * budget + 30:g} s (not interruptible)",
                "total_s": 3 * budget + 30}
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("{")]
    if not lines:
        tail = (out.stderr.strip().splitlines() or [f"exit {out.returncode}"])[-1]
        return {"status": "crashed", "message": tail[:200], "total_s": float("nan")}
    return json.loads(lines[-1])


def largest(formulation: str, solver: str, budget: float, sizes: Sequence[int] = SIZES,
            log=print) -> dict[str, Any]:
    """The largest N of ``sizes`` solved within ``budget`` s, and the first that was not."""
    best: dict[str, Any] | None = None
    for n in sizes:
        r = _run_child(formulation, solver, n, budget)
        ok = r["status"] == "solved" and r["total_s"] <= budget
        log(f"  {formulation}/{solver} N = {n}: {r['status']} in {r['total_s']:.2f} s"
            + ("" if ok else f" ({r['message'][:120]})"))
        if not ok:
            why = r["message"] if r["status"] != "solved" else f"solved, but in {r['total_s']:.1f} s"
            return {"formulation": formulation, "solver": solver, "best": best, "next_n": n, "why": why}
        best = {"n": n, **r}
    return {"formulation": formulation, "solver": solver, "best": best, "next_n": None, "why": "every size solved"}


def table(rows: Sequence[dict[str, Any]], budget: float) -> str:
    """The markdown table of :func:`largest`'s rows."""
    out = [f"| formulation | solver | largest N solved in {budget:g} s | its time (s): total / solve | peak memory (MB) "
           f"| next N: what stopped it |", "|---|---|---|---|---|---|"]
    for r in rows:
        b = r["best"]
        got = ("-", "-", "-") if b is None else (f"{b['n']:,}", f"{b['total_s']:.2f} / {b['solve_s']:.2f}",
                                               f"{b['peak_mb']:.0f}")
        nxt = "-" if r["next_n"] is None else f"{r['next_n']:,}: {_short(r['why'])}"
        out.append(f"| `{r['formulation']}` | `{r['solver']}` | {got[0]} | {got[1]} | {got[2]} | {nxt} |")
    return "\n".join(out) + "\n"


def _short(text: str) -> str:
    text = text.replace("|", "/")
    return text if len(text) <= 110 else text[:107] + "..."


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m evaluation.largest_n", description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=float, default=10.0, help="seconds allowed per solve (default 10)")
    ap.add_argument("--pairs", default=None, help="comma-separated formulation/solver pairs (default: all installed)")
    ap.add_argument("--out", type=Path, default=None, help="also write the markdown table here")
    args = ap.parse_args(argv)
    from formulations import SOLVERS

    pairs = PAIRS if args.pairs is None else tuple(tuple(p.split("/", 1)) for p in args.pairs.split(","))
    rows = []
    for f, s in pairs:
        if not SOLVERS[s].available():
            print(f"  {f}/{s}: not installed", file=sys.stderr)
            continue
        rows.append(largest(f, s, args.budget, log=lambda m: print(m, file=sys.stderr, flush=True)))
    text = table(rows, args.budget)
    print(text, end="")
    if args.out:
        from problems.files import atomic_write_text

        atomic_write_text(args.out, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
