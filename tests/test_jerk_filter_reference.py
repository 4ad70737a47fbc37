"""The compiled jerk filter against the plain Python loop kept in problems/jerk_filter.py."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from problems.obstacle_filter import velocity_limit_filter
from problems.scenario import builtin_scenarios, load_scenario

jf = importlib.import_module("problems.jerk_filter")

# The plain Python loop kept in problems/jerk_filter.py is the readable specification of
# the compiled passes: the reference they must match bit for bit.
_pass_reference = jf._pass


@pytest.mark.parametrize("name", sorted(builtin_scenarios()))
def test_compiled_jerk_filter_matches_reference(name):
    p = load_scenario(name)
    v_lim = velocity_limit_filter(p).v_hat
    ds = p.ds
    v_fw, a_fw = _pass_reference(ds, v_lim, p.v0, p.a0, p.a_max, p.j_max)
    # the backward pass runs under the same limit, from its last point at zero acceleration
    v_bw_r, a_bw_r = _pass_reference(ds[::-1], v_lim[::-1], float(v_lim[-1]), 0.0, -p.a_min[::-1], -p.j_min[::-1])
    r = jf.jerk_filter_problem(p, v_lim)
    np.testing.assert_array_equal(r.v_forward, v_fw)
    np.testing.assert_array_equal(r.a_forward, a_fw)
    np.testing.assert_array_equal(r.v_backward, v_bw_r[::-1])
    np.testing.assert_array_equal(r.a_backward, -a_bw_r[::-1])
    # from v0 = 0.5 at rest acceleration the braking envelope never rises above min(forward,
    # backward) on the built-ins: the merge is the plain minimum
    assert r.feasible, r.diagnosis
    expect = np.minimum(v_fw, v_bw_r[::-1])
    expect[0] = p.v0
    np.testing.assert_array_equal(r.v_f, expect)


def test_compiled_jerk_filter_random_limits():
    rng = np.random.default_rng(0)
    for n in (3, 17, 300):
        s = np.cumsum(rng.uniform(0.05, 0.5, n)) - 0.05
        v_lim = rng.uniform(0.0, 8.0, n)
        a_min, a_max = -rng.uniform(0.3, 2, n), rng.uniform(0.3, 2, n)
        j_min, j_max = -rng.uniform(0.3, 2, n), rng.uniform(0.3, 2, n)
        v0 = float(v_lim[0]) * 0.5
        r = jf.jerk_filter(s, v_lim, v0, 0.0, a_min, a_max, j_min, j_max)
        v_fw, a_fw = _pass_reference(np.diff(s), v_lim, v0, 0.0, a_max, j_max)
        np.testing.assert_allclose(r.v_forward, v_fw, rtol=0, atol=1e-12)
        np.testing.assert_allclose(r.a_forward, a_fw, rtol=0, atol=1e-12)
