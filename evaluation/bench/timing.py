r"""How the benchmark times a configuration: warm-up, adaptive run counts, medians, interleaving.

Each configuration is solved once untimed (which also compiles it: ``build_ms``), warmed up,
then timed ``k`` times with

.. math:: k = \max\bigl(1, \min(\text{runs}, \lfloor \text{budget} / t_1 \rfloor)\bigr),

``t_1`` the first call's wall time, so that a slow configuration stays within ``budget``
seconds. ``median_ms``/``min_ms``/``max_ms`` are over those runs of *filters + solve*
(:attr:`formulations.Result.total_time`), ``call_ms`` is the median wall time of the whole
``solve()`` call (with its metric evaluation) and ``solver_ms`` that of the solver call alone.
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable, Sequence

import numpy as np


def stats(times: Sequence[float]) -> dict[str, float]:
    """``median_ms``, ``min_ms``, ``max_ms`` (of ``times`` in seconds) and ``runs``."""
    t = np.asarray(times) * 1e3
    return {"median_ms": float(np.median(t)), "min_ms": float(t.min()), "max_ms": float(t.max()), "runs": len(t)}


def adaptive_runs(first_s: float, runs: int, budget_s: float) -> int:
    """Timed runs a configuration whose first call took ``first_s`` seconds can afford:
    ``max(1, min(runs, budget_s / first_s))``."""
    return int(max(1, min(runs, budget_s / max(first_s, 1e-6))))


def warm_up(fn: Callable[[], Any], first_s: float) -> None:
    """More untimed calls of a fast configuration: the first timed runs of a sub-millisecond
    call are otherwise ~40 % slower (cold caches and branch predictors, CPU clock ramping up)."""
    if first_s < 0.01:
        t_end = time.perf_counter() + 0.05
        for _ in range(50):
            fn()
            if time.perf_counter() > t_end:
                break


def finite(x) -> float | None:
    """``float(x)``, or ``None`` for a missing or non-finite value (an empty CSV cell)."""
    return float(x) if x is not None and math.isfinite(float(x)) else None


def timed_row(totals, calls, solver_only, build_s: float, r) -> dict[str, Any]:
    """A results row from the timed runs of one configuration and its last result ``r``."""
    m = r.metrics
    return {**stats(totals), "build_ms": build_s * 1e3, "call_ms": float(np.median(calls) * 1e3),
            "solver_ms": float(np.median(solver_only) * 1e3), "objective": finite(r.objective),
            "travel_time_s": finite(m.travel_time_s), "max_jerk_violation": finite(m.max_jerk_violation),
            "status": r.status, "iterations": r.iterations, "note": "" if r.solved else r.message[:120]}


def time_solve(problem, formulation: str, solver: str | None, runs: int, budget_s: float, **opts) -> dict[str, Any]:
    """``formulations.solve(problem, formulation, solver, **opts)`` timed: a results row."""
    from formulations import solve

    t0 = time.perf_counter()
    r = solve(problem, formulation, solver=solver, **opts)  # warm-up (compiles)
    first = time.perf_counter() - t0
    build = r.build_time
    t0 = time.perf_counter()
    solve(problem, formulation, solver=solver, **opts)
    warm_up(lambda: solve(problem, formulation, solver=solver, **opts), time.perf_counter() - t0)
    k = adaptive_runs(first, runs, budget_s)
    totals, calls, solver_only = [], [], []
    for _ in range(k):
        t0 = time.perf_counter()
        r = solve(problem, formulation, solver=solver, **opts)
        calls.append(time.perf_counter() - t0)
        totals.append(r.total_time)
        solver_only.append(r.solve_time)
    return timed_row(totals, calls, solver_only, build, r)


def time_interleaved(problems: dict[int, Any], formulation: str, solver: str, runs: int, budget_s: float,
                     rounds: int = 5) -> dict[int, dict[str, Any]]:
    """:func:`time_solve` for one formulation x solver over several grid sizes, interleaved.

    The timed runs of every size are spread over ``rounds`` rounds that each visit all sizes
    (round ``j`` brings size ``n`` to ``k_n (j + 1) // rounds`` runs), so that the machine's
    speed drifting over the minutes of a run (30-50 % on this VM) moves every size alike
    instead of bending the growth exponent fitted across them.
    """
    from formulations import solve

    plan, last = {}, {}
    for n, problem in problems.items():  # warm-up (compiles), then the runs each size can afford
        r = solve(problem, formulation, solver=solver)
        build = r.build_time
        t0 = time.perf_counter()
        solve(problem, formulation, solver=solver)
        first = time.perf_counter() - t0
        warm_up(lambda: solve(problem, formulation, solver=solver), first)
        plan[n] = {"k": adaptive_runs(first, runs, budget_s), "build": build, "totals": [], "calls": [], "solver": []}
    for rnd in range(rounds):
        for n, problem in problems.items():
            p_ = plan[n]
            todo = p_["k"] * (rnd + 1) // rounds - len(p_["totals"])  # this round's share of the runs
            for _ in range(max(todo, 0)):  # k >= 1: the last round brings every size to its k
                t0 = time.perf_counter()
                r = solve(problem, formulation, solver=solver)
                p_["calls"].append(time.perf_counter() - t0)
                p_["totals"].append(r.total_time)
                p_["solver"].append(r.solve_time)
                last[n] = r
    return {n: timed_row(p_["totals"], p_["calls"], p_["solver"], p_["build"], last[n]) for n, p_ in plan.items()}


def time_fn(fn: Callable[[], tuple], runs: int, budget_s: float) -> tuple[dict[str, Any], tuple]:
    """Time a call that reports its own parts: ``fn() -> (status, objective, x, filter_s, solve_s, ...)``.

    Returns the row's timing columns of ``filter_s + solve_s`` (and ``solver_ms`` of ``solve_s``)
    over the timed runs, and the last call's output.
    """
    t0 = time.perf_counter()
    out = fn()
    first = time.perf_counter() - t0
    warm_up(fn, first)
    k = adaptive_runs(first, runs, budget_s)
    totals, solver_only = [], []
    for _ in range(k):
        out = fn()
        totals.append(out[3] + out[4])
        solver_only.append(out[4])
    return {**stats(totals), "solver_ms": float(np.median(solver_only) * 1e3)}, out
