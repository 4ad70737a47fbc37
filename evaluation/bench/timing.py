r"""How the benchmark times a configuration: warm-up, adaptive run counts, medians, interleaving.

Each configuration is solved once untimed (which also compiles it: ``build_ms``), warmed up,
then timed ``k`` times with

.. math:: k = \max\bigl(1, \min(\text{runs}, \lfloor \text{budget} / t_1 \rfloor)\bigr),

``t_1`` the first call's wall time, so that a slow configuration stays within ``budget``
seconds. ``median_ms``/``min_ms``/``max_ms`` are over those runs of *filters + solve*
(:attr:`formulations.Result.total_time`), ``call_ms`` is the median wall time of the whole
``solve()`` call (with its metric evaluation) and ``solver_ms`` that of the solver call alone.

Two caps keep the whole run bounded (:class:`Caps`), whatever a solver does:

* a **hard limit** ``limit_s`` on one call: the first call of every configuration runs in a
  forked child (:func:`call_limited`) that is killed after ``limit_s`` seconds, since qpOASES,
  PIQP, OSQP, HPIPM, FATROP and ProxQP cannot be interrupted (CasADi's sparse qpOASES took 136 s
  on ``normal``'s Autoware QP given ``CPUtime`` = 2 s). Such a row is ``timeout`` with no time;
* a **case budget** ``case_s`` on a configuration's wall time, probe included: a configuration
  whose first call cannot be repeated three times in it (the in-process compile, one untimed and
  one timed run) is reported from that first call alone (``runs`` = 1, cold); otherwise the timed
  runs stop when the next one would end past the budget. ``runs`` is always the number of timed
  runs the medians are of, and a capped row's ``note`` says so.
"""

from __future__ import annotations

import math
import os
import pickle
import select
import signal
import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np


#: Status of a configuration whose single call was killed at the hard limit.
TIMEOUT = "timeout"


@dataclass(frozen=True)
class Caps:
    """The per-configuration caps: ``case_s`` s of wall time for a whole configuration (probe,
    untimed and timed calls), ``limit_s`` s for any single call. ``None``: no cap."""

    case_s: float | None = None
    limit_s: float | None = None


NO_CAPS = Caps()


def call_limited(fn: Callable[[], Any], limit_s: float | None) -> tuple[str, Any, float]:
    """``fn()`` in a forked child process, killed after ``limit_s`` seconds of wall time.

    Returns ``("ok", value, elapsed_s)`` (``value`` pickled back through a pipe, ``elapsed_s``
    the call's own wall time in the child), ``("timeout", None, limit_s)`` or ``("error",
    text, elapsed_s)`` for an exception or a child that died (a solver's crash then costs
    the row, not the run). The child shares the parent's memory at the fork (compiled programs,
    caches) and changes nothing of it. Without ``fork`` (Windows) or without a limit, ``fn``
    runs in this process, unbounded.
    """
    if limit_s is None or not hasattr(os, "fork"):
        t0 = time.perf_counter()
        try:
            out = fn()
        except Exception as e:  # noqa: BLE001 -- a failed call is a row, as in the child
            return "error", f"{type(e).__name__}: {e}"[:200], time.perf_counter() - t0
        return "ok", out, time.perf_counter() - t0
    rfd, wfd = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: no atexit handlers, no flushing of the parent's buffers (os._exit)
        code = 0
        try:
            os.close(rfd)
            t0 = time.perf_counter()
            try:
                data = pickle.dumps(("ok", fn(), time.perf_counter() - t0))
            except BaseException as e:  # noqa: BLE001
                data = pickle.dumps(("error", f"{type(e).__name__}: {e}"[:200], time.perf_counter() - t0))
            with os.fdopen(wfd, "wb") as fh:
                fh.write(data)
        except BaseException:  # noqa: BLE001
            code = 1
        finally:
            os._exit(code)
    os.close(wfd)
    deadline, chunks = time.monotonic() + limit_s, []
    try:
        while True:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([rfd], [], [], left)[0]:
                os.kill(pid, signal.SIGKILL)
                return TIMEOUT, None, limit_s
            chunk = os.read(rfd, 1 << 20)
            if not chunk:
                break
            chunks.append(chunk)
    finally:
        os.close(rfd)
        os.waitpid(pid, 0)  # reaped whatever happened: no zombie, no orphan
    try:
        return pickle.loads(b"".join(chunks))
    except Exception:  # noqa: BLE001 -- the child died before it wrote its answer
        return "error", "the child process died without an answer", 0.0


def timeout_row(limit_s: float, solver: str | None = None) -> dict[str, Any]:
    """The row of a configuration whose first call did not end within ``limit_s``: no times."""
    who = f"{solver} " if solver else ""
    return {"runs": 0, "status": TIMEOUT, "note": f"timeout after {limit_s:g} s: one {who}call, killed at the hard "
                                                  f"limit (--solve-limit); not timed"}


def error_row(text: str) -> dict[str, Any]:
    """The row of a configuration whose first call raised or crashed."""
    return {"runs": 0, "status": "failed", "note": f"the call raised: {text}"[:160]}


def affordable(spent_s: float, first_s: float, caps: Caps, build_s: float = 0.0) -> bool:
    """Whether this process's three calls fit the case budget after ``spent_s``: the first
    (which compiles again, ``first_s``), one untimed and one timed (``first_s - build_s`` each:
    at N = 10 000 the build is seconds of a first call, not of the repeats)."""
    repeat = max(first_s - build_s, 0.0)
    return caps.case_s is None or spent_s + first_s + 2 * repeat <= caps.case_s


def cap_note(k_planned: int, k_done: int, caps: Caps) -> str:
    """What a row's note says when the case budget cut its timed runs short ("" if not)."""
    if k_done >= k_planned:
        return ""
    return f"capped: {k_done} of {k_planned} timed runs within the case budget {caps.case_s:g} s"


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
            "max_v_violation": finite(m.max_v_violation), "max_a_violation": finite(m.max_a_violation),
            "min_gap_m": finite(m.min_gap_m) if m.min_gap_m is not None else None,
            "status": r.status, "iterations": r.iterations,
            # a solved plan whose method stopped short of its own convergence test (slp: an LP whose
            # point missed the exact jerk, or max_lps) says so; solved and converged rows say nothing
            "note": "" if r.solved and r.extras.get("converged", True) else r.message[:120]}


def probe_row(r, first_s: float, caps: Caps) -> dict[str, Any]:
    """The row of a configuration too slow for its case budget: its first (cold) call alone."""
    row = timed_row([r.total_time], [first_s], [r.solve_time], r.build_time, r)
    return {**row, "note": _join(f"capped: one cold run (the first call took {first_s:.3g} s, {r.build_time:.3g} s of "
                                 f"it the build; three more do not fit the case budget {caps.case_s:g} s)",
                                 row["note"])}


def _join(*notes: str) -> str:
    return "; ".join(x for x in notes if x)


def probe(call: Callable[[], Any], caps: Caps, row_of: Callable[[Any, float], dict[str, Any]],
          solver: str | None = None) -> tuple[dict[str, Any] | None, float]:
    """The first call of a configuration under the caps: ``(row, spent_s)``.

    ``row`` is final (``timeout``, ``failed`` by an exception, or ``row_of(value, first_s)``
    when three more calls do not fit the case budget) or ``None``: time it in this process.
    ``spent_s`` is the probe's wall time, charged to the case budget. Without caps: no probe.
    """
    if caps == NO_CAPS:
        return None, 0.0
    t0 = time.perf_counter()
    kind, value, first_s = call_limited(call, caps.limit_s)
    spent = time.perf_counter() - t0
    if kind == TIMEOUT:
        return timeout_row(caps.limit_s, solver), spent
    if kind != "ok":
        return error_row(value), spent
    if not affordable(spent, first_s, caps, getattr(value, "build_time", 0.0) or 0.0):
        return row_of(value, first_s), spent
    return None, spent


def time_solve(problem, formulation: str, solver: str | None, runs: int, budget_s: float,
               caps: Caps = NO_CAPS, **opts) -> dict[str, Any]:
    """``formulations.solve(problem, formulation, solver, **opts)`` timed: a results row.

    The first call is :func:`probe` d under ``caps``; if it leaves the configuration to this
    process, that is timed as the module says, the timed runs stopped once the next one would
    end past the case budget (the row's ``runs`` and ``note`` say so).
    """
    from formulations import solve

    call = lambda: solve(problem, formulation, solver=solver, **opts)  # noqa: E731
    row, spent = probe(call, caps, lambda r, t: probe_row(r, t, caps), solver)
    if row is not None:
        return row
    case_t0 = time.perf_counter() - spent
    t0 = time.perf_counter()
    r = call()  # warm-up (compiles)
    first = time.perf_counter() - t0
    build = r.build_time
    t0 = time.perf_counter()
    call()
    warm_up(call, time.perf_counter() - t0)
    k = adaptive_runs(first, runs, budget_s)
    totals, calls, solver_only = [], [], []
    for _ in range(k):
        if calls and caps.case_s is not None and time.perf_counter() - case_t0 + calls[-1] > caps.case_s:
            break  # the next run would end past the case budget
        t0 = time.perf_counter()
        r = call()
        calls.append(time.perf_counter() - t0)
        totals.append(r.total_time)
        solver_only.append(r.solve_time)
    row = timed_row(totals, calls, solver_only, build, r)
    return {**row, "note": _join(cap_note(k, len(totals), caps), row["note"])}


def _prepared(call: Callable[[], Any], caps: Caps, runs: int, budget_s: float, row_of: Callable[[Any, float], dict],
              solver: str | None = None, per_run: int = 1) -> tuple[dict[str, Any] | None, dict[str, Any] | None]:
    """A configuration of the interleaved timings made ready: ``(final row, None)`` when its
    :func:`probe` decides it, else ``(None, plan)`` after the compiling call, one more and the
    warm-up: ``plan`` holds its planned runs ``k`` (``adaptive_runs`` of ``per_run`` calls a
    run), the build time, the last result and the lists :func:`_timed_run` fills."""
    row, spent = probe(call, caps, row_of, solver)
    if row is not None:
        return row, None
    t0 = time.perf_counter()
    r = call()  # compiles
    t1 = time.perf_counter()
    call()
    first = time.perf_counter() - t1
    warm_up(call, first)
    return None, {"k": adaptive_runs(per_run * first, runs, budget_s), "build": r.build_time, "totals": [],
                  "calls": [], "solver": [], "last": r, "spent": spent + time.perf_counter() - t0}


def _timed_run(plan: dict[str, Any], call: Callable[[], Any]) -> None:
    """One timed call of a :func:`_prepared` configuration, recorded in its plan."""
    t0 = time.perf_counter()
    r = call()
    plan["calls"].append(time.perf_counter() - t0)
    plan["spent"] += plan["calls"][-1]
    plan["totals"].append(r.total_time)
    plan["solver"].append(r.solve_time)
    plan["last"] = r


def time_interleaved(problems: dict[int, Any], formulation: str, solver: str, runs: int, budget_s: float,
                     rounds: int = 5, caps: Caps = NO_CAPS) -> dict[int, dict[str, Any]]:
    """:func:`time_solve` for one formulation x solver over several grid sizes, interleaved.

    The timed runs of every size are spread over ``rounds`` rounds that each visit all sizes
    (round ``j`` brings size ``n`` to ``k_n (j + 1) // rounds`` runs), so that the machine's
    speed drifting over the minutes of a run (30-50 % on this VM) moves every size alike
    instead of bending the growth exponent fitted across them. Each size is a case of its own
    under ``caps`` (:func:`probe` first; its timed runs stop once its calls' wall time would
    pass the case budget).
    """
    from formulations import solve

    plan, calls, done = {}, {}, {}
    for n, problem in problems.items():  # warm-up (compiles), then the runs each size can afford
        calls[n] = lambda problem=problem: solve(problem, formulation, solver=solver)  # noqa: E731
        done[n], p_ = _prepared(calls[n], caps, runs, budget_s, lambda r, t: probe_row(r, t, caps), solver)
        if p_ is not None:
            plan[n] = p_
    for rnd in range(rounds):
        for n, p_ in plan.items():
            todo = p_["k"] * (rnd + 1) // rounds - len(p_["totals"])  # this round's share of the runs
            for _ in range(max(todo, 0)):  # k >= 1: the last round brings every size to its k
                if p_["calls"] and caps.case_s is not None and p_["spent"] + p_["calls"][-1] > caps.case_s:
                    break
                _timed_run(p_, calls[n])
    for n, p_ in plan.items():
        done[n] = rounds_row(p_, caps)
    return done


def time_fn(fn: Callable[[], tuple], runs: int, budget_s: float,
            caps: Caps = NO_CAPS) -> tuple[dict[str, Any], tuple | None]:
    """Time a call that reports its own parts: ``fn() -> (status, objective, x, filter_s, solve_s, ...)``.

    Returns the row's timing columns of ``filter_s + solve_s`` (and ``solver_ms`` of ``solve_s``)
    over the timed runs, and the last call's output; under ``caps`` as :func:`time_solve`
    (a ``timeout`` or ``failed`` first call: its columns and ``None``).
    """
    def one_run(out, first_s):
        return {**stats([out[3] + out[4]]), "solver_ms": out[4] * 1e3,
                "note": f"capped: one cold run (the first call took {first_s:.3g} s; three more do not fit the "
                        f"case budget {caps.case_s:g} s)", "_out": out}

    row, spent = probe(fn, caps, one_run)
    if row is not None:
        return row, row.pop("_out", None)
    case_t0 = time.perf_counter() - spent
    t0 = time.perf_counter()
    out = fn()
    first = time.perf_counter() - t0
    warm_up(fn, first)
    k = adaptive_runs(first, runs, budget_s)
    totals, solver_only, calls = [], [], []
    for _ in range(k):
        if calls and caps.case_s is not None and time.perf_counter() - case_t0 + calls[-1] > caps.case_s:
            break
        t0 = time.perf_counter()
        out = fn()
        calls.append(time.perf_counter() - t0)
        totals.append(out[3] + out[4])
        solver_only.append(out[4])
    note = cap_note(k, len(totals), caps)
    return {**stats(totals), "solver_ms": float(np.median(solver_only) * 1e3), **({"note": note} if note else {})}, out


def time_rounds(calls: dict[Any, Callable[[], Any]], rounds: int, budget_s: float,
                caps: Caps = NO_CAPS, hot: bool = True) -> dict[Any, dict[str, Any]]:
    """Several short configurations timed side by side, in interleaved rounds.

    ``calls`` maps a key to a call returning a result with ``total_time``, ``solve_time`` and
    ``build_time`` (a :class:`formulations.Result`, or what a filter call returns). Each call is
    :func:`probe` d under ``caps`` and warmed up; then every round runs each configuration once,
    starting one key later than the round before. So a burst of the machine's noise, which
    lasts seconds on this VM (one full run timed ``stop``'s SLP at 3.4 ms, the same function
    alone at 1.7 ms), falls on all of them alike instead of on whichever was timed then, and
    configurations compared with each other (the SLP and Ipopt on one scenario) are measured
    under the same conditions. A configuration runs in at most ``adaptive_runs(2 first, rounds,
    budget_s)`` rounds (two calls a visit, below), and stops once its calls' wall time would pass
    the case budget.

    Each visit makes one untimed call of the configuration before its timed one (``hot``), so
    that every timed call finds the caches as the configuration's own previous call left them,
    as in :func:`time_solve`'s consecutive runs: without it the filters, timed right after an
    Ipopt call, take 0.17 ms instead of 0.07 ms, the cost of Ipopt's cache traffic rather than of
    the filters (``hot=False`` measures that instead).

    Returns per key either a final row (the probe's: ``timeout``, ``failed``, or one cold run
    that the budget allows no more of) under ``"row"``, or its :func:`_prepared` plan
    (``totals``, ``calls``, ``solver``, ``build``, ``last``, ``k``, ``spent``): the timed runs'
    total and solve times, the calls' wall times, the build time, the last result, the planned
    number of runs and the wall time spent on it.
    """
    out: dict[Any, dict[str, Any]] = {}
    plan: dict[Any, dict[str, Any]] = {}
    visit = 2 if hot else 1  # calls per visit
    for key, call in calls.items():
        row, p_ = _prepared(call, caps, rounds, budget_s, lambda r, t: _probe_row_any(r, t, caps), per_run=visit)
        if p_ is None:
            out[key] = {"row": row}
        else:
            plan[key] = p_
    keys = list(plan)
    for rnd in range(rounds if keys else 0):
        shift = rnd % len(keys)
        for key in keys[shift:] + keys[:shift]:
            p_ = plan[key]
            if len(p_["totals"]) >= p_["k"] or (caps.case_s is not None and p_["calls"]
                                                and p_["spent"] + visit * p_["calls"][-1] > caps.case_s):
                continue
            if hot:
                t0 = time.perf_counter()
                calls[key]()
                p_["spent"] += time.perf_counter() - t0
            _timed_run(p_, calls[key])
    out.update(plan)
    return {key: out[key] for key in calls}


def _probe_row_any(r, first_s: float, caps: Caps) -> dict[str, Any]:
    """:func:`probe_row` of a ``Result``; of another result (a filter call's) its times alone."""
    if hasattr(r, "metrics"):
        return probe_row(r, first_s, caps)
    return {**stats([r.total_time]), "solver_ms": r.solve_time * 1e3, "status": "solved",
            "note": f"capped: one cold run (the first call took {first_s:.3g} s; three more do not fit the case "
                    f"budget {caps.case_s:g} s)"}


def rounds_row(timed: dict[str, Any], caps: Caps = NO_CAPS) -> dict[str, Any]:
    """The results row of one configuration of :func:`time_rounds` (a ``Result``'s columns)."""
    if "row" in timed:
        return timed["row"]
    row = timed_row(timed["totals"], timed["calls"], timed["solver"], timed["build"], timed["last"])
    return {**row, "note": _join(cap_note(timed["k"], len(timed["totals"]), caps), row["note"])}
