"""Issue 13, one name per quantity: the old names of v_hat and v_f still read, warn, and are no fields."""

import dataclasses

import numpy as np
import pytest

from formulations import solve
from formulations.base import obstacle_limit
from formulations.result import Result
from problems import jerk_filter_problem, load_scenario
from problems.jerk_filter import JerkFilterResult
from problems.obstacle_filter import ObstacleFilterResult


def test_old_names_are_warning_read_only_aliases_of_v_hat_and_v_f():
    p = load_scenario("normal")
    r = solve(p, "lp")
    assert r.solved
    of, jf = r.extras["obstacle_limit"], r.extras["jerk_filter"]  # the filters the LP ran
    assert isinstance(of, ObstacleFilterResult) and isinstance(jf, JerkFilterResult)
    assert r.extras["obstacle_passes"] == 1  # so the ceiling is the safe model's first limit
    np.testing.assert_array_equal(of.v_hat, obstacle_limit(p).v_hat)
    np.testing.assert_array_equal(jf.v_f, jerk_filter_problem(p, of.v_hat).v_f)
    # the quantities themselves: v_hat lowers the road limit (obstacle at 8 m), v_f stays below it
    assert np.all(of.v_hat <= p.v_limit) and np.min(of.v_hat - p.v_limit) < -1.0
    assert jf.v_f[0] == p.v0 and np.all(jf.v_f[1:] <= of.v_hat[1:])
    np.testing.assert_array_equal(r.v_hat, of.v_hat)
    np.testing.assert_array_equal(r.v_f, jf.v_f)
    np.testing.assert_array_equal(r.v_ceiling, r.v_f)  # the LP's ceiling is v_f
    for obj, old, new in ((of, "v_limit", "v_hat"), (jf, "v", "v_f"), (r, "v_obstacle", "v_hat"),
                          (r, "v_filtered", "v_f")):
        owner = type(obj).__name__
        with pytest.warns(DeprecationWarning, match=rf"^{owner}\.{old} is deprecated: it is {owner}\.{new}$"):
            value = getattr(obj, old)
        assert value is getattr(obj, new), (owner, old)
        with pytest.raises(AttributeError):  # read-only (and the dataclass is frozen)
            setattr(obj, old, value)
    for cls, old, new in ((ObstacleFilterResult, "v_limit", "v_hat"), (JerkFilterResult, "v", "v_f"),
                          (Result, "v_obstacle", "v_hat"), (Result, "v_filtered", "v_f")):
        names = [f.name for f in dataclasses.fields(cls)]
        assert new in names and old not in names, cls  # the constructor and equality take the new name only
    assert solve(p, "qp").v_f is None  # no jerk filter, no v_f
