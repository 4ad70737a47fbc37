"""The pre-check's time is counted: every formulation that rolls out the braking envelope before
it solves (``formulations.base.timed_braking_check``) reports the seconds in
``extras["precheck_time_s"]``, summed over its calls and the obstacle passes, and
``Result.total_time`` is filters + pre-check + solve; the verdicts of the pre-check are unchanged."""

from __future__ import annotations

import time

import pytest

import formulations.base as base
from formulations import solve
from formulations.base import braking_check
from problems.problem import Problem
from problems.scenario import load_scenario

#: Formulations whose _solve runs the pre-check before the solver (module, calls on a feasible problem).
PRECHECKED = {"qp": ("formulations.qp", 2), "qp_linf": ("formulations.generic", 1), "nlp": ("formulations.nlp", 1),
              "nlp_time": ("formulations.nlp_time", 1), "slp": ("formulations.slp", 1)}


def _spy(monkeypatch, module: str) -> list[float]:
    """The seconds of every timed pre-check that ``module`` makes, in order."""
    import importlib

    mod = importlib.import_module(module)
    seconds = []

    def timed(*args, **kwargs):
        out = base.timed_braking_check(*args, **kwargs)
        seconds.append(out[2])
        return out

    monkeypatch.setattr(mod, "timed_braking_check", timed)
    return seconds


def _parts(r) -> float:
    x = r.extras
    return r.solve_time + x.get("filter_time_s", 0.0) + x["precheck_time_s"] + x.get("init_time_s", 0.0)


@pytest.mark.parametrize("name", sorted(PRECHECKED))
def test_every_pre_check_is_timed_and_counted_in_the_total(name, monkeypatch):
    p = load_scenario("normal")
    solve(p, name)  # (compiled: the second call's wall time has no build in it)
    seconds = _spy(monkeypatch, PRECHECKED[name][0])
    t0 = time.perf_counter()
    r = solve(p, name)
    wall = time.perf_counter() - t0
    assert r.status == "solved"
    assert len(seconds) == PRECHECKED[name][1] and all(s > 0.0 for s in seconds)
    assert r.extras["precheck_time_s"] == pytest.approx(sum(seconds), rel=1e-12, abs=0.0)
    assert r.total_time == pytest.approx(_parts(r), rel=1e-12)
    assert r.total_time >= r.extras["precheck_time_s"] + r.solve_time + r.extras.get("filter_time_s", 0.0)
    assert r.total_time <= wall  # counted once: the parts are disjoint pieces of the call
    assert r.summary()["precheck_time_s"] == r.extras["precheck_time_s"]


@pytest.mark.parametrize("name", ["lp", "lp_soft", "autoware_qp"])
def test_formulations_without_a_pre_check_report_none(name):
    """The LP's (and SLP's first) proof is the jerk filter's verdict, timed with the filters; the
    soft formulations have none: 0 s, and the total is filters + solve as before."""
    r = solve(load_scenario("normal"), name)
    assert r.status == "solved" and r.extras["precheck_time_s"] == 0.0
    assert r.total_time == r.solve_time + r.extras["filter_time_s"]


def test_obstacle_passes_sum_their_pre_checks(monkeypatch):
    """"wait" takes the QP two passes of the safe obstacle model: both passes' two pre-checks."""
    p = load_scenario("wait")
    solve(p, "qp")
    seconds = _spy(monkeypatch, "formulations.qp")
    r = solve(p, "qp")
    assert r.extras["obstacle_passes"] == 2 and len(seconds) == 4
    assert r.extras["precheck_time_s"] == pytest.approx(sum(seconds), rel=1e-12, abs=0.0)
    assert r.total_time == pytest.approx(_parts(r), rel=1e-12)


def _stop_too_close():
    return Problem.uniform(0.1, 31, v_max=5.0, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8, v0=4.0, v_terminal=0.0)


def _reverses():
    return Problem.uniform(0.5, 21, v_max=5.0, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8, v0=0.5, a0=-1.0)


def _jerk_only():  # a_min brakes in time, j_min does not
    return Problem.uniform(0.1, 60, v_max=5.0, a_min=-3.0, a_max=1.0, j_min=-0.3, j_max=0.8, v0=4.0, v_terminal=0.0)


@pytest.mark.parametrize("make", [_stop_too_close, _reverses, _jerk_only])
@pytest.mark.parametrize("name", ["qp", "qp_linf", "nlp", "nlp_time"])
def test_infeasible_by_the_pre_check_says_so_as_before_and_counts_it(name, make, monkeypatch):
    """The pre-check's verdict word for word (``pre-check: `` + braking_check's diagnosis), the
    same under the C kernel and the reference loop, no solve, and its time in the total."""
    p = make()
    jerk = name not in ("qp", "qp_linf")  # (no jerk row: the envelope without jerk decides)
    feasible, diagnosis = braking_check(p, p.v_limit, jerk=jerk)
    out = {}
    for backend in ("c", "python"):
        monkeypatch.setenv("JERKPLAN_JERK_KERNEL", backend)
        out[backend] = r = solve(p, name)
        if feasible:  # (the jerk-only case for the QPs: solved, the exact verdict in the message)
            assert r.status == "solved"
            continue
        assert (r.status, r.message) == ("infeasible", f"pre-check: {diagnosis}"), backend
        assert r.solve_time == 0.0 and r.extras["precheck_time_s"] > 0.0
        assert r.total_time == pytest.approx(_parts(r), rel=1e-12) and r.total_time >= r.extras["precheck_time_s"]
    assert (out["c"].status, out["c"].message) == (out["python"].status, out["python"].message)


@pytest.mark.parametrize("make", [_stop_too_close, _reverses, _jerk_only])
def test_the_jerk_filter_verdict_of_lp_and_slp_is_unchanged(make, monkeypatch):
    p = make()
    _, diagnosis = braking_check(p, p.v_limit, jerk=True)
    for name in ("lp", "slp"):
        for backend in ("c", "python"):
            monkeypatch.setenv("JERKPLAN_JERK_KERNEL", backend)
            r = solve(p, name)
            assert (r.status, r.message) == ("infeasible", f"jerk filter: {diagnosis}"), (name, backend)
