"""Large and hostile input: time and iteration limits on every solver, solver exceptions as a
status, the memory guard and absurd grid sizes (issue 11 items 10-11)."""

import time

import numpy as np
import pytest

from problems.families import scaling_problem
from formulations import FORMULATIONS, SOLVERS, solve
from formulations.memory import estimate_bytes
from formulations.solvers import Limits, check_limits
from problems import Problem
from problems import memory as problem_memory
from problems.errors import JerkplanError, ProblemError

#: A small problem of every class (N = 120 on the 3/5/4 m/s road): every solver solves it.
SMALL = scaling_problem(120, "fixed_ds")

#: (formulation, solver) for every installed solver, on the class it is fastest at here.
PAIRS = [(f, s) for f, s in (("lp", "banded_simplex"), ("lp", "highspy"), ("lp", "banded_ipm"), ("lp", "highs"),
                             ("lp", "piqp"), ("lp", "clp"), ("qp", "qpoases"), ("qp", "osqp"), ("nlp", "ipopt"),
                             ("lp_soft", "banded_ipm"))
         if SOLVERS[s].available()]


def _one_line(text):
    assert text and "\n" not in text
    return text


@pytest.mark.parametrize("formulation, solver", PAIRS)
def test_max_iter_is_failed_and_named_by_every_solver(formulation, solver):
    free = solve(SMALL, formulation, solver=solver)
    assert free.status == "solved", free.message  # so that it is the limit that stops it below
    capped = solve(SMALL, formulation, solver=solver, max_iter=2)
    assert capped.status == "failed"
    assert "iteration limit 2 reached" in _one_line(capped.message), capped.message


@pytest.mark.parametrize("formulation, solver", PAIRS)
def test_a_time_limit_below_the_call_is_failed_by_every_solver(formulation, solver):
    # 1 us is below any call's own overhead (>= 30 us), so every solver must report the limit
    r = solve(SMALL, formulation, solver=solver, solver_options={"time_limit": 1e-6})
    assert r.status == "failed"
    assert "time limit 1e-06 s reached" in _one_line(r.message), r.message


@pytest.mark.parametrize("formulation, solver, n, family, limit", [
    ("lp", "banded_simplex", 10_000, "fixed_road", 0.05),  # 0.8 s unlimited here (N^1.7 pivots)
    ("lp", "highspy", 10_000, "fixed_road", 0.05),         # 0.8 s
    ("lp_soft", "banded_ipm", 20_000, "fixed_ds", 0.01),   # 0.24 s
    ("nlp", "ipopt", 3_000, "fixed_road", 0.1),            # 0.5 s
])
def test_interruptible_solvers_stop_near_the_limit(formulation, solver, n, family, limit):
    p = scaling_problem(n, family)
    r = solve(p, formulation, solver=solver, time_limit=limit)
    assert r.status == "failed" and "time limit" in r.message, r.message
    # the solver stops at its next check: one pivot / iteration (< 40 ms here, an Ipopt
    # iteration at N = 3000 is the largest) plus the call's own overhead, under load
    assert r.solve_time < limit + 0.25, r.solve_time


def test_limit_words_and_elapsed_decide_the_verdict():
    lim = Limits(time_limit=1.0, max_iter=10)
    assert lim.verdict(True, "optimal", 0.5) == ""
    assert lim.verdict(True, "optimal", 1.5).startswith("time limit 1 s")  # came back late: failed
    assert lim.verdict(False, "Maximum_Iterations_Exceeded", 0.1) == "iteration limit 10 reached"
    assert lim.verdict(False, "Maximum_WallTime_Exceeded", 0.99).startswith("time limit")
    assert Limits(max_iter=10).verdict(False, "infeasible", 0.1) == ""
    assert Limits().verdict(False, "Iteration limit reached", 5.0) == ""  # no limit given: the solver's own text


@pytest.mark.parametrize("kw, field", [
    ({"time_limit": 0}, "time_limit"), ({"time_limit": -1.0}, "time_limit"), ({"time_limit": float("nan")}, "time_limit"),
    ({"time_limit": float("inf")}, "time_limit"), ({"time_limit": "2"}, "time_limit"), ({"time_limit": True}, "time_limit"),
    ({"max_iter": 0}, "max_iter"), ({"max_iter": 2.5}, "max_iter"), ({"max_iter": "10"}, "max_iter"),
    ({"max_iter": 2**40}, "max_iter"),
])
def test_bad_limits_are_one_line_errors(kw, field):
    with pytest.raises(JerkplanError) as e:
        solve(SMALL, "lp", **kw)
    assert _one_line(str(e.value)).startswith(field)
    with pytest.raises(JerkplanError) as e:  # the same through solver_options
        solve(SMALL, "qp", solver_options=kw)
    assert str(e.value).startswith(field)
    assert check_limits(2, 3) == Limits(2.0, 3)


def test_solver_options_not_a_mapping():
    with pytest.raises(JerkplanError, match="solver_options must be a mapping"):
        solve(SMALL, "lp", solver_options=[("tol", 1e-6)])


# ------------------------------------------------------------------ exceptions out of a solver call
class _Raises:
    def __init__(self, exc):
        self.exc = exc

    def __call__(self, *a, **k):
        raise self.exc

    def stats(self):
        return {}


@pytest.mark.parametrize("exc, needle", [
    (RuntimeError(".../qpoases_interface.cpp:300: std::bad_alloc"), "std::bad_alloc"),
    (MemoryError(), "MemoryError"),
    (ValueError("something odd\nsecond line"), "ValueError: second line"),
])
def test_an_exception_from_a_conic_solver_is_failed(exc, needle):
    f = FORMULATIONS["qp"]
    spec = f.spec("piqp")
    program, _ = f.compiled(SMALL.n, spec, None)
    saved = program.solver
    program.solver = _Raises(exc)
    try:
        r = solve(SMALL, "qp", solver="piqp")
    finally:
        program.solver = saved
    assert r.status == "failed" and needle in _one_line(r.message), r.message
    assert solve(SMALL, "qp", solver="piqp").status == "solved"  # the compiled program is intact


def test_an_exception_from_ipopt_or_highspy_is_failed(monkeypatch):
    nlp = FORMULATIONS["nlp"]
    program, _ = nlp.compiled(SMALL.n, nlp.spec("ipopt"), None)
    monkeypatch.setattr(program, "solver", _Raises(MemoryError()))
    r = solve(SMALL, "nlp")
    assert r.status == "failed" and "MemoryError" in _one_line(r.message)
    monkeypatch.undo()
    lp = FORMULATIONS["lp"]
    hp, _ = lp.compiled(SMALL.n, lp.spec("highspy"), None)
    monkeypatch.setattr(hp.highs, "run", _Raises(RuntimeError("std::bad_alloc")))
    r = solve(SMALL, "lp", solver="highspy")
    assert r.status == "failed" and "bad_alloc" in _one_line(r.message)


# ------------------------------------------------------------------ the memory guard
def test_grids_that_cannot_fit_are_refused_before_building(monkeypatch):
    monkeypatch.setattr(problem_memory, "available_bytes", lambda: 50e6)
    monkeypatch.setattr("formulations.memory.available_bytes", lambda: 50e6)
    p = scaling_problem(20_000, "fixed_ds")
    t0 = time.perf_counter()
    with pytest.raises(JerkplanError) as e:
        solve(p, "nlp")
    msg = _one_line(str(e.value))
    assert "N = 20000" in msg and "GB" in msg and "0.05 GB is available" in msg
    assert time.perf_counter() - t0 < 0.5  # refused, not built (the build alone takes seconds)
    # qpOASES's dense factors: quadratic, refused at a size the others solve
    need = estimate_bytes(20_000, "qp", "qpoases")
    assert need > 48 * 20_000**2 and estimate_bytes(20_000, "qp", "piqp") < 0.2e9  # 19 GB against 90 MB
    monkeypatch.setattr("formulations.memory.available_bytes", lambda: 8e9)
    with pytest.raises(JerkplanError, match="qpOASES grows with N"):
        solve(p, "qp", solver="qpoases")


@pytest.mark.parametrize("points", [10**12, 10**9])
def test_absurd_grids_are_refused_cheaply(points):
    t0 = time.perf_counter()
    with pytest.raises(ProblemError) as e:
        Problem.uniform(0.1, points, v_max=5.0, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8, v0=0.5)
    assert e.value.field == "points" and str(points) in _one_line(str(e.value))
    assert time.perf_counter() - t0 < 0.1  # no array of that size was allocated


def test_available_memory_is_read_from_meminfo():
    avail = problem_memory.available_bytes()
    with open("/proc/meminfo") as fh:
        kb = next(float(line.split()[1]) for line in fh if line.startswith("MemAvailable:"))
    # both reads are moments apart; other processes move MemAvailable by far less than 50 %
    assert 0.5 * kb * 1024 < avail < 1.5 * kb * 1024


def test_problem_arrays_alone_decide_the_problem_guard(monkeypatch):
    monkeypatch.setattr(problem_memory, "available_bytes", lambda: 1e6)
    with pytest.raises(ProblemError) as e:  # 10 000 points x 128 bytes = 1.3 MB > 1 MB
        Problem(s=np.arange(10_000) * 0.1, v_max=5.0, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8, v0=0.5)
    assert e.value.field == "s" and "10000 points" in str(e.value)


def test_largest_n_trial_and_table():
    from evaluation.largest_n import table, trial

    r = trial("lp", "banded_simplex", 300, 5.0)
    assert r["status"] == "solved" and 0 < r["solve_s"] <= r["total_s"] < 5.0 and r["peak_mb"] >= 0
    stopped = {"formulation": "qp", "solver": "osqp", "best": {"n": 500, **r}, "next_n": 1000,
               "why": "osqp: time limit 10 s reached (the call took 45.7 s) (solved inaccurate)"}
    text = table([stopped], 10.0)
    row = text.splitlines()[2]
    assert row.startswith("| `qp` | `osqp` | 500 |") and "1,000: osqp: time limit 10 s" in row
