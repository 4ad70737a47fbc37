"""The problem families of problems/families.py: the scaling problems and the re-plan's change."""

from __future__ import annotations

import numpy as np
import pytest

from problems.errors import JerkplanError
from problems.families import perturbed, scaling_problem
from problems.jerk_filter import jerk_filter_problem
from problems.obstacle_filter import velocity_limit_filter
from problems.scenario import builtin_scenarios, load_scenario


@pytest.mark.parametrize("n", [31, 301, 1000])
def test_scaling_families_grid_and_zones(n):
    road, ds = scaling_problem(n, "fixed_road"), scaling_problem(n, "fixed_ds")
    assert road.n == ds.n == n
    assert road.s[-1] == pytest.approx(30.0) and np.allclose(road.ds, 30.0 / (n - 1))
    assert np.allclose(ds.ds, 0.1) and ds.s[-1] == pytest.approx(0.1 * (n - 1))
    for p in (road, ds):
        third = p.s[-1] / 3
        assert set(p.v_max[p.s < third]) == {3.0}
        assert set(p.v_max[(p.s >= third) & (p.s < 2 * third)]) <= {5.0}
        assert set(p.v_max[p.s >= 2 * third]) == {4.0}
        assert (p.v0, p.a0, p.v_terminal, p.obstacles) == (0.5, 0.0, 0.0, ())
        assert np.all(p.a_min == -1.0) and np.all(p.j_max == 0.8)
        assert jerk_filter_problem(p, velocity_limit_filter(p).v_hat).feasible


def test_scaling_problem_bad_input_names_the_field():
    with pytest.raises(JerkplanError, match="^family: 'fixed'"):
        scaling_problem(100, "fixed")
    for n in (1, 2.5, True):
        with pytest.raises(JerkplanError, match="^n: "):
            scaling_problem(n, "fixed_ds")


@pytest.mark.parametrize("name", sorted(builtin_scenarios()))
def test_perturbed_is_a_small_feasible_change(name):
    p = load_scenario(name)
    q = perturbed(p)
    np.testing.assert_array_equal(q.s, p.s)
    np.testing.assert_allclose(q.v_max, 0.99 * p.v_max)
    assert q.v0 == pytest.approx(min(p.v0 + 0.05, 0.99 * float(q.v_limit[0])))
    assert q.v0 <= p.v0 + 0.05 + 1e-12 and q.v0 < q.v_limit[0]  # (lower where v0 was at the limit)
    assert q.a0 == pytest.approx(min(p.a0 + 0.02, float(p.a_max[0])))
    assert (q.v_terminal is None) == (p.v_terminal is None)
    assert q.obstacles == p.obstacles
    feasible = lambda x: jerk_filter_problem(x, velocity_limit_filter(x).v_hat).feasible  # noqa: E731
    assert feasible(q) == feasible(p)
