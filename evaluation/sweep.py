r"""Thousands of generated scenarios x formulations x solvers, locally or on a Dask cluster.

``jerkplan sweep --scenarios 1000 --seed 0 --out DIR`` (Python: :func:`sweep`) solves every
combination of the scenarios ``gen-<seed>-0 .. gen-<seed>-<count-1>`` of
:mod:`problems.generator` with each formulation and solver, and writes

* ``DIR/results.csv``: one row per scenario x formulation x solver (:data:`COLUMNS`), appended
  and flushed as each task finishes, so an interrupted run keeps every finished row and a rerun
  solves only what is missing (a row cut short by the interruption is dropped and solved again);
* ``DIR/summary.md``: per formulation and solver, the success rate, median and worst solve time,
  the optimality gap to the exact NLP, the exact-jerk violations, the travel time against the
  NLP's (and against the oracles when :mod:`evaluation.oracles` is present), the share of unsafe
  plans (:func:`summarize`);
* ``DIR/sweep.json``: the generator version and the formulation options; a rerun with others
  into the same folder is refused (its rows would not be comparable).

Where it runs: ``workers=0`` in the calling process; otherwise a
:class:`concurrent.futures.ProcessPoolExecutor` over the local cores (the default, no Dask
needed); with ``scheduler="tcp://host:8786"`` (or a ``distributed.Client``) on a Dask cluster,
whose workers must have jerkplan installed. A task is ``(seed, index, formulation, solver)``:
the worker regenerates the scenario from its seed, so nothing but four values travels. The
rows do not depend on where a task ran: only the timing columns (:data:`TIMING_COLUMNS`)
differ between runs.

Lost workers: a worker process that dies takes only its unfinished tasks with it. Locally the
pool is restarted and those tasks run again, one at a time; a task that crashes its worker
:data:`MAX_ATTEMPTS` times alone gets the status ``failed`` with the reason, so that one
poisonous scenario cannot stop a sweep. On Dask the scheduler reschedules them itself
(``distributed.scheduler.allowed-failures``); a task it gives up on (``KilledWorker``) is
``failed`` the same way. Dask runs :data:`DASK_BATCH` tasks per Dask task (its overhead per task
is about that of a solve), so a lost worker costs the unfinished rows of its batches, which
run again; the rows are still appended as they reach the client.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from problems.errors import JerkplanError
from problems.generator import GENERATOR_VERSION, feature_tag, features, generate, generate_with_features

#: The columns of ``results.csv``, in order.
COLUMNS = ("seed", "index", "scenario", "formulation", "solver", "solver_used", "status", "safe", "solve_ms",
           "build_ms", "objective", "sum_b", "travel_time_s", "max_jerk_violation", "max_a_violation",
           "max_v_violation", "min_gap_m", "iterations", "features", "message")
#: Columns measured in time on the machine that ran the task (everything else is reproducible).
TIMING_COLUMNS = ("solve_ms", "build_ms")
#: The identity of a row: a rerun skips the tasks whose key is already in results.csv.
KEY = ("seed", "index", "formulation", "solver")
#: A task that crashes its worker this many times, alone, is recorded as ``failed``.
MAX_ATTEMPTS = 2
#: Tasks per Dask task: Dask's overhead per task is of the order of a whole LP solve.
DASK_BATCH = 8
#: The default formulations.
DEFAULT_FORMULATIONS = ("lp", "qp", "nlp")
#: Exact-jerk violation counted as a violation, m/s^3: the solvers meet their rows to ~1e-8
#: (Ipopt's tol, HiGHS's 1e-9); a jerk row is a product of such values with v / ds <= ~1e3.
JERK_TOL = 1e-6
#: The optional oracle hook: when ``evaluation.oracles`` exists and has this function,
#: ``travel_times(problem) -> {oracle_name: seconds}``, the summary gets one column per oracle.
ORACLE_HOOK = "travel_times"


class SweepError(JerkplanError):
    """Bad sweep input (counts, names, the output folder): the message names it."""


@dataclass(frozen=True)
class Task:
    """One scenario x formulation x solver; ``solver`` is the solver's registry name."""

    seed: int
    index: int
    formulation: str
    solver: str
    options: tuple[tuple[str, Any], ...] = ()
    default: bool = True  # the formulation's default solver: solve(solver=None), with its fallback

    @property
    def key(self) -> tuple[str, str, str, str]:
        return (str(self.seed), str(self.index), self.formulation, self.solver)


# ----------------------------------------------------------------------------- one task
def _cell(x: Any) -> str:
    """CSV text of a value: ``repr`` of a float (it round-trips exactly), '' for None/NaN."""
    if x is None:
        return ""
    if isinstance(x, (bool, np.bool_)):
        return "true" if x else "false"
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return "" if math.isnan(x) else repr(x)
    return str(x)


def run_task(task: Task) -> dict[str, str]:
    """Solve one task; the row of ``results.csv`` as strings (runs in the worker).

    Never raises for what a solver does: infeasible, failed and unsafe plans are statuses, and an
    exception inside the solve (a bug) is recorded as ``failed`` with its type and text.
    """
    from formulations import solve

    problem, drawn = generate_with_features(task.seed, task.index)
    row = {"seed": task.seed, "index": task.index, "scenario": problem.name, "formulation": task.formulation,
           "solver": task.solver, "features": feature_tag(drawn)}
    try:
        r = solve(problem, task.formulation, solver=None if task.default else task.solver, **dict(task.options))
    except Exception as exc:  # noqa: BLE001 - one bad task must not end a sweep of thousands
        row.update(status="failed", message=f"exception: {type(exc).__name__}: {exc}")
        return _finish(row)
    m = r.metrics
    planned = r.status in ("solved", "unsafe")
    row.update(solver_used=r.solver, status=r.status, solve_ms=r.total_time * 1e3, build_ms=r.build_time * 1e3,
               iterations=r.iterations, message=r.message)
    if planned:
        row.update(safe=m.safe, objective=r.objective, sum_b=float(np.sum(r.b)), travel_time_s=m.travel_time_s,
                   max_jerk_violation=m.max_jerk_violation, max_a_violation=m.max_a_violation,
                   max_v_violation=m.max_v_violation, min_gap_m=m.min_gap_m)
    return _finish(row)


def _finish(row: Mapping[str, Any]) -> dict[str, str]:
    out = {c: _cell(row.get(c)) for c in COLUMNS}
    out["message"] = " ".join(out["message"].split())  # one line
    return out


def _crashed_row(task: Task, why: str) -> dict[str, str]:
    return _finish({"seed": task.seed, "index": task.index, "scenario": f"gen-{task.seed}-{task.index}",
                    "formulation": task.formulation, "solver": task.solver, "status": "failed",
                    "features": feature_tag(features(task.seed, task.index)), "message": why})


# ----------------------------------------------------------------------------- planning
def parse_options(pairs: Mapping[str, Any] | None, formulations: Sequence[str]) -> dict[str, dict[str, Any]]:
    """``{"w_smooth": 20}`` for every formulation, ``{"qp.w_smooth": 20}`` for one; checked per formulation."""
    from formulations import FORMULATIONS

    out: dict[str, dict[str, Any]] = {f: {} for f in formulations}
    for key, value in (pairs or {}).items():
        head, dot, name = key.partition(".")
        targets = [head] if dot else list(formulations)
        if dot and head not in out:
            raise SweepError(f"--option {key}: {head!r} is not among the formulations of this sweep")
        for f in targets:
            out[f][name if dot else key] = value
    for f, opts in out.items():
        try:
            FORMULATIONS[f].check_options(opts)
        except JerkplanError as exc:
            raise SweepError(f"--option: {exc} (KEY=VALUE sets it for every formulation, {f}.KEY=VALUE for one)") \
                from None
    return out


def plan_tasks(scenarios: int, seed: int = 0, formulations: Sequence[str] = DEFAULT_FORMULATIONS,
               solvers: Sequence[str] | None = None, options: Mapping[str, Any] | None = None) -> list[Task]:
    """Every task of a sweep, scenario-major (each scenario's formulations together).

    Parameters
    ----------
    scenarios, seed : int
        Scenarios ``0 .. scenarios-1`` of ``seed``.
    formulations : sequence of str
        Registry names.
    solvers : sequence of str, optional
        Each formulation with each of these that it accepts and that is installed; default: each
        formulation's default solver (solved with ``solver=None``, so its fallback applies).
    options : mapping, optional
        Formulation options (see :func:`parse_options`).
    """
    from formulations import FORMULATIONS, SOLVERS

    for field_, value in (("--scenarios", scenarios), ("--seed", seed)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise SweepError(f"{field_}: must be an integer >= 0, got {value!r}")
    formulations = list(dict.fromkeys(formulations))
    if not formulations:
        raise SweepError("--formulations: give at least one")
    for f in formulations:
        if f not in FORMULATIONS:
            raise SweepError(f"--formulations: unknown formulation {f!r} (known: {', '.join(FORMULATIONS)})")
    per = parse_options(options, formulations)
    combos: list[tuple[str, str, bool]] = []
    if solvers is None:
        combos = [(f, FORMULATIONS[f].default_solver, True) for f in formulations]
    else:
        solvers = list(dict.fromkeys(solvers))
        for s in solvers:
            if s not in SOLVERS:
                raise SweepError(f"--solvers: unknown solver {s!r} (known: {', '.join(SOLVERS)})")
        for f in formulations:
            combos += [(f, s, False) for s in solvers if s in FORMULATIONS[f].solvers and SOLVERS[s].available()]
        if not combos:
            raise SweepError(f"--solvers: none of {', '.join(solvers)} is installed and accepted by "
                             f"{', '.join(formulations)} (see `jerkplan solvers`)")
    return [Task(int(seed), i, f, s, tuple(sorted(per[f].items())), default)
            for i in range(int(scenarios)) for f, s, default in combos]


# ----------------------------------------------------------------------------- results.csv
def read_results(path: str | Path) -> list[dict[str, str]]:
    """The complete rows of a ``results.csv`` (a last line cut short by an interruption is left out)."""
    path = Path(path)
    if not path.exists():
        return []
    text = path.read_text(encoding="utf-8")
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    reader = csv.DictReader(io.StringIO(text))
    if reader.fieldnames is not None and tuple(reader.fieldnames) != COLUMNS:
        raise SweepError(f"{path}: its header is not this version's ({', '.join(COLUMNS)}); use another --out")
    return [row for row in reader if None not in row and all(v is not None for v in row.values())]


class _Writer:
    """Appends rows to results.csv, one flush per row (a killed process keeps what was written)."""

    def __init__(self, path: Path):
        self.path = path
        if path.exists():
            data = path.read_bytes()
            if data and not data.endswith(b"\n"):  # a row cut short: drop it, it runs again
                with open(path, "r+b") as f:
                    f.truncate(data.rfind(b"\n") + 1)
        new = not path.exists() or path.stat().st_size == 0
        self.file = open(path, "a", encoding="utf-8", newline="")
        self.csv = csv.DictWriter(self.file, fieldnames=COLUMNS, lineterminator="\n")
        if new:
            self.csv.writeheader()
            self.file.flush()
        self.synced = time.monotonic()

    def write(self, row: Mapping[str, str]) -> None:
        self.csv.writerow(row)
        self.file.flush()
        if time.monotonic() - self.synced > 1.0:  # against a machine crash too, at most once a second
            os.fsync(self.file.fileno())
            self.synced = time.monotonic()

    def close(self) -> None:
        self.file.flush()
        os.fsync(self.file.fileno())
        self.file.close()


def _check_manifest(folder: Path, options: Mapping[str, Any]) -> None:
    manifest = {"generator_version": GENERATOR_VERSION, "options": {k: repr(v) for k, v in sorted(options.items())}}
    path = folder / "sweep.json"
    if path.exists():
        try:
            old = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            raise SweepError(f"--out {folder}: sweep.json is not readable; use another folder") from None
        if old != manifest:
            raise SweepError(f"--out {folder}: holds a sweep with {old} (this one: {manifest}); use another folder")
        return
    from problems.files import atomic_write_text

    atomic_write_text(path, json.dumps(manifest, indent=1) + "\n")


# ----------------------------------------------------------------------------- running
@dataclass
class SweepResult:
    """What :func:`sweep` did: the folder, this sweep's rows (old and new, in task order) and the counts."""

    out: Path
    rows: list[dict[str, str]]
    ran: int
    skipped: int
    where: str
    paths: list[Path] = field(default_factory=list)


def sweep(out: str | Path, scenarios: int = 1000, seed: int = 0,
          formulations: Sequence[str] = DEFAULT_FORMULATIONS, solvers: Sequence[str] | None = None,
          options: Mapping[str, Any] | None = None, workers: int | None = None, scheduler: Any = None,
          progress: bool | None = None, write_scenarios: bool = False,
          runner: Callable[[Task], dict[str, str]] = run_task) -> SweepResult:
    """Run (or resume) a sweep into ``out``; see the module docstring.

    Parameters
    ----------
    out : path
        Output folder (created): ``results.csv``, ``summary.md``, ``sweep.json``, and with
        ``write_scenarios`` every scenario as ``scenarios/gen-<seed>-<index>.toml``.
    scenarios, seed, formulations, solvers, options
        See :func:`plan_tasks`.
    workers : int, optional
        Local processes (default: the number of cores); 0 runs in this process.
    scheduler : str or distributed.Client, optional
        A Dask scheduler address (``tcp://host:8786``) or client: run there instead.
    progress : bool, optional
        A progress bar on stderr (default: when stderr is a terminal).
    runner : callable
        What a worker runs per task (:func:`run_task`; tests pass a wrapper that crashes).

    Returns
    -------
    SweepResult
    """
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 0):
        raise SweepError(f"--workers: must be an integer >= 0 (0: in this process), got {workers!r}")
    tasks = plan_tasks(scenarios, seed, formulations, solvers, options)
    folder = Path(out)
    if folder.exists() and not folder.is_dir():
        raise SweepError(f"--out {folder}: exists and is not a folder")
    folder.mkdir(parents=True, exist_ok=True)
    _check_manifest(folder, dict(options or {}))
    if write_scenarios:
        from problems.scenario import dump_scenario

        for i in range(int(scenarios)):
            target = folder / "scenarios" / f"gen-{seed}-{i}.toml"
            if not target.exists():
                dump_scenario(generate(seed, i), target)
    csv_path = folder / "results.csv"
    done = {tuple(r[k] for k in KEY) for r in read_results(csv_path)}
    todo = [t for t in tasks if t.key not in done]
    show = sys.stderr.isatty() if progress is None else bool(progress)
    bar = None
    if show:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks), initial=len(tasks) - len(todo), desc="sweep", unit="task", file=sys.stderr)
    writer = _Writer(csv_path)
    ran = 0

    stop = _Interrupt()

    def record(row: Mapping[str, str]) -> None:
        nonlocal ran
        if stop.count > 1:  # forced: this row may be a solver's reaction to the interrupt
            raise KeyboardInterrupt
        writer.write(row)
        ran += 1
        if bar is not None:
            bar.update(1)
        if stop.count:
            raise KeyboardInterrupt

    try:
        stop.__enter__()
        if not todo:
            where = "nothing to do"
        elif scheduler is not None:
            where = _run_dask(todo, scheduler, runner, record)
        elif workers == 0:
            for t in todo:
                record(runner(t))
            where = "in process"
        else:
            where = _run_local(todo, workers or os.cpu_count() or 1, runner, record)
    finally:
        stop.__exit__()
        writer.close()
        if bar is not None:
            bar.close()
    # this sweep's rows in the order of its tasks (the file has them in the order they finished)
    found = {tuple(r[k] for k in KEY): r for r in read_results(csv_path)}
    rows = [found[t.key] for t in tasks if t.key in found]
    summary = folder / "summary.md"
    from problems.files import atomic_write_text

    atomic_write_text(summary, summarize(rows, formulations=[t.formulation for t in tasks]))
    return SweepResult(out=folder, rows=rows, ran=ran, skipped=len(tasks) - len(todo), where=where,
                       paths=[csv_path, summary])


class _Interrupt:
    """Ctrl-C during a sweep: the first lets the task in progress finish and stops after its row,
    the second stops at once without writing another row.

    Raising ``KeyboardInterrupt`` inside a solve is not safe: CasADi turns it into the solver's
    failure (Ipopt: ``NonIpopt_Exception_Thrown``), which would be written as that task's row and
    never solved again. Installed only in the main thread, and not where SIGINT is ignored.
    """

    def __init__(self) -> None:
        self.count = 0
        self.old: Any = None

    def __enter__(self) -> "_Interrupt":
        import signal
        import threading

        if threading.current_thread() is threading.main_thread() and signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
            self.old = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum, frame) -> None:
        self.count += 1
        if self.count > 1:
            raise KeyboardInterrupt

    def __exit__(self, *exc: Any) -> None:
        import signal

        if self.old is not None:
            signal.signal(signal.SIGINT, self.old)
            self.old = None


def _worker_init() -> None:
    """Pool workers ignore Ctrl-C (the terminal sends it to them too): the parent decides, and a
    ``KeyboardInterrupt`` inside a solve would come back as a failed row."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_local(todo: list[Task], workers: int, runner, record) -> str:
    """A process pool over ``workers`` cores; a dead worker's tasks are submitted again.

    After a crash the tasks that were in flight are *suspects*: each runs alone in the next
    pool, so a second crash names its task exactly; a task that crashes its worker
    :data:`MAX_ATTEMPTS` times alone is recorded as ``failed`` and the sweep goes on.
    """
    import multiprocessing
    from collections import deque

    # one BLAS thread per worker: the workers already fill the cores
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    context = multiprocessing.get_context("spawn")  # no fork of a process that holds solver threads
    pending = deque(todo)
    suspects: deque[Task] = deque()
    attempts: dict[Task, int] = {}
    window = 4 * workers  # tasks in flight: few, so that a crash implicates few
    while pending or suspects:
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_worker_init)
        in_flight: dict[Any, Task] = {}
        try:
            while suspects:
                row = pool.submit(runner, suspects[0]).result()
                record(row)
                suspects.popleft()
            while pending or in_flight:
                while pending and len(in_flight) < window:
                    t = pending.popleft()
                    in_flight[pool.submit(runner, t)] = t
                finished, _ = wait(in_flight, return_when=FIRST_COMPLETED)
                for fut in finished:
                    row = fut.result()  # BrokenProcessPool: the handler below
                    in_flight.pop(fut)
                    record(row)
        except BrokenProcessPool:
            if in_flight:  # crashed in the windowed phase: every task in flight is a suspect
                suspects.extend(in_flight.values())
            else:  # crashed alone: that task did it
                t = suspects[0]
                attempts[t] = attempts.get(t, 0) + 1
                if attempts[t] >= MAX_ATTEMPTS:
                    record(_crashed_row(t, f"its worker process died each of the {MAX_ATTEMPTS} times it ran"))
                    suspects.popleft()
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
    return f"{workers} local process{'es' if workers != 1 else ''}"


def run_batch(runner: Callable[[Task], dict[str, str]], tasks: Sequence[Task]) -> list[dict[str, str]]:
    """The rows of several tasks (one Dask task: its overhead, ~10 ms, is that of a whole LP sweep row)."""
    return [runner(t) for t in tasks]


def _run_dask(todo: list[Task], scheduler: Any, runner, record, batch: int = DASK_BATCH) -> str:
    """On a Dask cluster: batches of ``batch`` tasks, rows recorded as each batch completes.

    A batch whose worker the scheduler gave up on (``KilledWorker``) is split into single tasks;
    a single task that kills its workers so is recorded as ``failed``.
    """
    try:
        from distributed import Client, as_completed
        from distributed.scheduler import KilledWorker
    except ImportError:
        raise SweepError("--scheduler: needs dask.distributed (pip install -e '.[sweep]')") from None
    own = not isinstance(scheduler, Client)
    try:
        client = Client(scheduler, timeout=30) if own else scheduler
    except (OSError, TimeoutError, ValueError) as exc:
        raise SweepError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
    try:
        batches = [todo[k:k + batch] for k in range(0, len(todo), batch)]
        futures = {client.submit(run_batch, runner, b, pure=False): b for b in batches}
        queue = as_completed(list(futures))
        for fut in queue:
            b = futures.pop(fut)
            try:
                rows = fut.result()
            except KilledWorker as exc:
                if len(b) > 1:
                    for t in b:
                        single = client.submit(run_batch, runner, [t], pure=False)
                        futures[single] = [t]
                        queue.add(single)
                    rows = []
                else:
                    rows = [_crashed_row(b[0], f"the Dask scheduler gave up on it: {exc}")]
            for row in rows:
                record(row)
            fut.release()
        return f"Dask at {client.scheduler.address}"
    finally:
        if own:
            client.close()


# ----------------------------------------------------------------------------- summary
def _f(x: str) -> float:
    return float(x) if x not in ("", None) else math.nan


def _q(values: Sequence[float], q: float) -> float:
    return float(np.quantile(values, q)) if len(values) else math.nan


def _fmt(x: float, spec: str = ".3g") -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return format(x, spec)


def _pct(num: int, den: int) -> str:
    return f"{100.0 * num / den:.1f} %" if den else "-"


def gaps_to(rows: Sequence[Mapping[str, str]], reference: tuple[str, str]) -> dict[tuple[str, str], list[tuple]]:
    """Per (formulation, solver): ``(scenario, gap, T / T_ref)`` where it and ``reference`` both solved.

    ``gap = (J - J_ref) / |J_ref|`` on the paper's objective ``J = -sum b`` (the same for every
    formulation, whatever each minimises): 0 at the NLP's optimum, > 0 worse.
    """
    ref = {(r["seed"], r["index"]): r for r in rows
           if (r["formulation"], r["solver"]) == reference and r["status"] == "solved"}
    out: dict[tuple[str, str], list[tuple]] = {}
    for r in rows:
        other = ref.get((r["seed"], r["index"]))
        if other is None or r["status"] != "solved":
            continue
        j_ref, j = -_f(other["sum_b"]), -_f(r["sum_b"])
        gap = (j - j_ref) / abs(j_ref) if j_ref != 0 else math.nan
        t_ref, t = _f(other["travel_time_s"]), _f(r["travel_time_s"])
        ratio = t / t_ref if math.isfinite(t) and math.isfinite(t_ref) and t_ref > 0 else math.nan
        out.setdefault((r["formulation"], r["solver"]), []).append((r["scenario"], gap, ratio))
    return out


def _oracle_times(rows: Sequence[Mapping[str, str]]) -> dict[tuple[str, str], dict[str, float]] | None:
    """``{(seed, index): {oracle: T}}`` through the optional hook, or None without it."""
    try:
        from evaluation import oracles  # noqa: F401 - another branch adds it
    except ImportError:
        return None
    hook = getattr(oracles, ORACLE_HOOK, None)
    if hook is None:
        return None
    out = {}
    for key in {(r["seed"], r["index"]) for r in rows}:
        out[key] = dict(hook(generate(int(key[0]), int(key[1]))))
    return out


def summarize(rows: Sequence[Mapping[str, str]], formulations: Sequence[str] | None = None) -> str:
    """``summary.md``: one table per question, one row per formulation x solver (see the module docstring)."""
    groups: dict[tuple[str, str], list[Mapping[str, str]]] = {}
    order = list(dict.fromkeys(formulations or [r["formulation"] for r in rows]))
    for r in sorted(rows, key=lambda r: (order.index(r["formulation"]) if r["formulation"] in order else 99,
                                         r["solver"])):
        groups.setdefault((r["formulation"], r["solver"]), []).append(r)
    scenarios = len({(r["seed"], r["index"]) for r in rows})
    lines = ["# Sweep summary", "",
             f"{scenarios} generated scenarios (problems.generator v{GENERATOR_VERSION}), {len(rows)} solves. "
             "Solve time: filters + solve (+ the NLP's LP start), compilation excluded, on the machine that ran it.",
             ""]
    lines += ["## Status", "",
              "| formulation | solver | tasks | solved | infeasible | failed | unsafe | unsafe share of plans | "
              "not solved where nlp solved | median solve (ms) | worst solve (ms) |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    nlp_ok = {(r["seed"], r["index"]) for r in rows if r["formulation"] == "nlp" and r["status"] == "solved"}
    for (f, s), rs in groups.items():
        count = {k: sum(r["status"] == k for r in rs) for k in ("solved", "infeasible", "failed", "unsafe")}
        times = [_f(r["solve_ms"]) for r in rs if r["solve_ms"]]
        missed = sum(1 for r in rs if r["status"] != "solved" and (r["seed"], r["index"]) in nlp_ok)
        lines.append(f"| {f} | {s} | {len(rs)} | {_pct(count['solved'], len(rs))} | {count['infeasible']} | "
                     f"{count['failed']} | {count['unsafe']} | {_pct(count['unsafe'], count['solved'] + count['unsafe'])} | "
                     f"{missed if nlp_ok else '-'} | {_fmt(_q(times, 0.5))} | {_fmt(max(times) if times else math.nan)} |")

    lines += ["", "## Exact-model violations of the solved plans", "",
              f"Exact jerk `(a_(i+1) - a_i) v_i / ds_i` against its limits; a violation counts above "
              f"{JERK_TOL:g} m/s^3 (solver tolerances are ~1e-8 on the rows).", "",
              "| formulation | solver | plans | jerk > tol | jerk median | jerk p95 | jerk worst | a worst (m/s^2) | "
              "v worst (m/s) |", "|---|---|---|---|---|---|---|---|---|"]
    for (f, s), rs in groups.items():
        ok = [r for r in rs if r["status"] == "solved"]
        j = [_f(r["max_jerk_violation"]) for r in ok]
        a = [_f(r["max_a_violation"]) for r in ok]
        v = [_f(r["max_v_violation"]) for r in ok]
        lines.append(f"| {f} | {s} | {len(ok)} | {_pct(sum(x > JERK_TOL for x in j), len(ok))} | {_fmt(_q(j, 0.5))} | "
                     f"{_fmt(_q(j, 0.95))} | {_fmt(max(j) if j else math.nan)} | {_fmt(max(a) if a else math.nan)} | "
                     f"{_fmt(max(v) if v else math.nan)} |")

    ref = next(((f, s) for (f, s) in groups if f == "nlp"), None)
    lines += ["", "## Against the exact NLP", ""]
    if ref is None:
        lines.append("The NLP is not in this sweep: no gap to compute (add `--formulations ...,nlp`).")
    else:
        lines += [f"Where both solved: gap `(J - J_nlp) / |J_nlp|` on the paper's objective `J = -sum b` "
                  f"(reference `{ref[0]}` [{ref[1]}]; > 0: worse than the NLP; < 0 only for a formulation that "
                  "drops a constraint, e.g. the QP's jerk), and the travel time over the NLP's (both finite).", "",
                  "| formulation | solver | both solved | gap median | gap p95 | gap worst | gap < -1e-6 | "
                  "T / T_nlp median | T / T_nlp worst |", "|---|---|---|---|---|---|---|---|---|"]
        per = gaps_to(rows, ref)
        for (f, s) in groups:
            g = per.get((f, s), [])
            gaps = [x[1] for x in g if math.isfinite(x[1])]
            ratios = [x[2] for x in g if math.isfinite(x[2])]
            lines.append(f"| {f} | {s} | {len(g)} | {_fmt(_q(gaps, 0.5), '.2e')} | {_fmt(_q(gaps, 0.95), '.2e')} | "
                         f"{_fmt(max(gaps) if gaps else math.nan, '.2e')} | {sum(x < -1e-6 for x in gaps)} | "
                         f"{_fmt(_q(ratios, 0.5), '.4f')} | {_fmt(max(ratios) if ratios else math.nan, '.4f')} |")

    oracle = _oracle_times(rows)
    lines += ["", "## Against the oracles", ""]
    if oracle is None:
        lines.append(f"Oracle columns appear when `evaluation.oracles` is present (it provides "
                     f"`{ORACLE_HOOK}(problem) -> {{oracle: seconds}}`); it is not installed here.")
    else:
        names = sorted({k for v in oracle.values() for k in v})
        lines += ["Travel time of the solved plans over each oracle's (median, both finite).", "",
                  "| formulation | solver | " + " | ".join(f"T / T_{n}" for n in names) + " |",
                  "|---|---|" + "---|" * len(names)]
        for (f, s), rs in groups.items():
            cells = []
            for n in names:
                rat = [(_f(r["travel_time_s"]) / oracle[(r["seed"], r["index"])][n]) for r in rs
                       if r["status"] == "solved" and math.isfinite(_f(r["travel_time_s"]))
                       and math.isfinite(oracle[(r["seed"], r["index"])].get(n, math.nan))
                       and oracle[(r["seed"], r["index"])][n] > 0]
                cells.append(_fmt(_q(rat, 0.5), ".4f"))
            lines.append(f"| {f} | {s} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def load_table(rows: Iterable[Mapping[str, str]]) -> dict[str, np.ndarray]:
    """Columns of ``rows`` as arrays: numbers as floats (NaN where empty), the rest as strings."""
    rows = list(rows)
    text = {"scenario", "formulation", "solver", "solver_used", "status", "safe", "features", "message"}
    return {c: np.array([r[c] for r in rows]) if c in text else np.array([_f(r[c]) for r in rows], dtype=float)
            for c in COLUMNS}
