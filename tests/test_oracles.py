"""Oracles (issue 14, part 3): the mappings checked on closed forms, then no formulation beats them.

Ruckig bounds every jerk-limited plan (lp, nlp, nlp_time) on a straight road with constant
limits; TOPP-RA bounds every plan (the QP too: it has no jerk row, and TOPP-RA none either),
with per-point speed limits. The allowances are evaluation.oracles.discretisation_tolerance's
(one segment time at the top speed for Ruckig, round-off for TOPP-RA: it solves jerkplan's own
discrete model without the jerk rows).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from evaluation import oracles as O
from formulations import solve
from problems.errors import JerkplanError
from problems.problem import Problem
from problems.scenario import load_scenario

needs_ruckig = pytest.mark.skipif(not O.available("ruckig"), reason="ruckig is not installed (pip install ruckig)")
needs_toppra = pytest.mark.skipif(not O.available("toppra"), reason="toppra is not installed (pip install toppra)")


def _speed_change_time(v0: float, V: float, a: float, j: float) -> float:
    """Closed form: the shortest time from (v0, 0) to (V, 0) with |a| <= a, |jerk| <= j: a
    trapezoidal acceleration (j up, hold a, j down) when the change reaches a, else a triangle."""
    dv = V - v0
    return dv / a + a / j if dv >= a * a / j else 2.0 * math.sqrt(dv / j)


@needs_ruckig
@pytest.mark.parametrize("v0, a_max, j", [(0.5, 1.0, 0.8), (2.5, 1.0, 0.8), (0.3, 1.5, 0.5)])
def test_ruckig_speed_change_and_cruise_has_its_closed_form(v0, a_max, j):
    """Free end on a 30 m road: the speed change to V, then cruising. Both acceleration shapes
    are symmetric in time, so the distance covered during the change is its mean speed
    (v0 + V) / 2 times its duration."""
    V, L = 3.0, 30.0
    p = Problem.uniform(0.1, 301, v_max=V, a_min=-1.0, a_max=a_max, j_min=-j, j_max=j, v0=v0)
    o = O.ruckig_oracle(p)
    assert o.solved, o.reason
    tc = _speed_change_time(v0, V, a_max, j)
    T = tc + (L - 0.5 * (v0 + V) * tc) / V
    # Ruckig's profile is analytic (1e-12 here); the arrival is bisected to 1e-13
    assert o.extras["profile_duration_s"] == pytest.approx(tc, abs=1e-9)
    assert o.travel_time_s == pytest.approx(T, abs=1e-9)


@needs_toppra
def test_toppra_bang_cruise_bang_has_its_closed_form():
    """Without jerk limits the time-optimal profile accelerates at a_max, cruises, brakes at
    a_min: from 1 to 3 m/s in 4 m, braking in 4.5 m, both ends on grid points, so the grid's
    constant-acceleration segments make it exact: 2 + 21.5 / 3 + 3 s."""
    p = Problem.uniform(0.1, 301, v_max=3.0, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8, v0=1.0, v_terminal=0.0)
    o = O.toppra_oracle(p)
    assert o.solved, o.reason
    # TOPP-RA's greedy pass trims each step by ~1e-8 (m/s)^2 inside its sets: 1e-6 s over 300 steps
    assert o.travel_time_s == pytest.approx(2.0 + 21.5 / 3.0 + 3.0, abs=1e-6)
    np.testing.assert_allclose(o.extras["v"][p.s <= 4.0], np.sqrt(1.0 + 2.0 * p.s[p.s <= 4.0]), atol=1e-6,
                               err_msg="TOPP-RA: the acceleration phase v^2 = v0^2 + 2 a s")


def _problems():
    # constant limits, straight road: free end, stop, the on-road limits (asymmetric jerk)
    return {
        "free": Problem.uniform(0.1, 301, v_max=3.0, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8, v0=0.5),
        "stop": Problem.uniform(0.1, 301, v_max=3.0, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8, v0=0.5,
                                v_terminal=0.0),
        "stop_onroad_limits": Problem.uniform(0.25, 201, v_max=4.17, a_min=-0.5, a_max=1.0, j_min=-0.5, j_max=1.0,
                                              v0=2.0, v_terminal=0.0),
    }


#: formulations whose plans keep the exact jerk limits (the QP has no jerk row)
JERK_LIMITED = ("lp", "nlp")


@needs_ruckig
@needs_toppra
@pytest.mark.parametrize("case", list(_problems()))
def test_no_formulation_beats_the_oracles(case):
    p = _problems()[case]
    ors = O.oracles(p, ["ruckig", "toppra"])
    assert all(o.solved for o in ors.values()), {k: o.reason for k, o in ors.items()}
    for f in ("lp", "qp", "nlp"):
        r = solve(p, f)
        assert r.solved, r.message
        T = r.metrics.travel_time_s
        assert T >= ors["toppra"].travel_time_s - O.discretisation_tolerance(p, "toppra", T), (case, f)
        if f in JERK_LIMITED:
            assert r.metrics.max_jerk_violation <= 1e-6
            assert T >= ors["ruckig"].travel_time_s - O.discretisation_tolerance(p, "ruckig"), (case, f)
    # the bounds are not vacuous: the exact NLP's excess over Ruckig, measured 0.47 % (free),
    # 6.2 % (stop: the bound lets the arrival at rest keep a = a_min, a 1.25 s ramp at
    # j = 0.8 that the grid's model half skips) and 0.37 % (on-road limits, ramp 0.5 s)
    nlp = solve(p, "nlp").metrics.travel_time_s
    assert O.excess(nlp, ors["ruckig"]) < {"free": 0.01, "stop": 0.08, "stop_onroad_limits": 0.01}[case]


@needs_ruckig
@needs_toppra
def test_nlp_time_on_the_cut_in_does_not_beat_them():
    """With an obstacle (the on-road cut-in: straight road, constant limits), the exact
    time-window NLP too stays above both bounds, which ignore the obstacle."""
    p = load_scenario("onroad_cutin")
    ors = O.oracles(p, ["ruckig", "toppra"])
    r = solve(p, "nlp_time")
    assert r.solved, r.message
    T = r.metrics.travel_time_s
    assert T >= ors["ruckig"].travel_time_s - O.discretisation_tolerance(p, "ruckig")
    assert T >= ors["toppra"].travel_time_s - O.discretisation_tolerance(p, "toppra", T)


@needs_toppra
def test_toppra_bounds_speed_zones_and_every_speed():
    """normal has speed zones (Ruckig does not apply, and says why); TOPP-RA's speed is a
    pointwise upper bound on every plan's (it is the largest v^2 reachable at each point)."""
    p = load_scenario("normal")
    assert O.ruckig_oracle(p).status in (O.NOT_APPLICABLE, O.SKIPPED)
    o = O.toppra_oracle(p)
    assert o.solved, o.reason
    for f in ("lp", "qp", "nlp"):
        r = solve(p, f)
        assert r.metrics.travel_time_s >= o.travel_time_s
        assert np.all(r.v <= o.extras["v"] + 1e-6), f  # 1e-6 m/s: TOPP-RA's trimmed steps


def test_missing_package_is_skipped_with_a_reason(monkeypatch):
    monkeypatch.setattr(O, "available", lambda name: False)
    for name, fn in (("ruckig", O.ruckig_oracle), ("toppra", O.toppra_oracle), ("copp", O.copp_oracle)):
        o = fn(load_scenario("normal"))
        assert o.status == O.SKIPPED and O.ORACLES[name][0] in o.reason and math.isnan(o.travel_time_s)
        assert math.isnan(O.excess(10.0, o))


def test_unknown_oracle_is_one_line_error():
    with pytest.raises(JerkplanError, match="unknown name 'gurobi'"):
        O.oracles(load_scenario("normal"), ["gurobi"])


@pytest.mark.skipif(not (O.available("copp") and O.available("ruckig")), reason="copp-py or ruckig is not installed")
def test_copp_is_a_peer_between_the_bound_and_the_nlp():
    """COPP's TOPP3-LP (jerk rows linearised at its TOPP2 profile) on the free straight road:
    above Ruckig's bound (its jerk limits are an inner approximation) and within 1 % of the
    exact NLP (measured 11.647 s against the NLP's 11.616 s and Ruckig's 11.5625 s)."""
    p = _problems()["free"]
    o = O.copp_oracle(p)
    assert o.solved and not o.lower_bound, o.reason
    T_ruckig = O.ruckig_oracle(p).travel_time_s
    assert o.travel_time_s >= T_ruckig - O.discretisation_tolerance(p, "ruckig")
    nlp = solve(p, "nlp").metrics.travel_time_s
    assert abs(o.travel_time_s - nlp) / nlp < 0.01
    # measured in jerkplan's model: within the limits here (its own discretisation of the
    # dynamics differs: a residual of ~0.014 (m/s)^2 in b_{i+1} - b_i - 2 a_i ds)
    assert o.extras["max_v_violation"] <= 1e-6 and o.extras["max_jerk_violation"] <= 1e-6
