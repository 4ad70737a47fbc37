"""Built-in scenarios encode the authors' public test cases (shared/anchors.md, section 2)."""

import numpy as np
import pytest

from problems import load_scenario
from problems.scenario import describe_builtins

from .conftest import BUILTINS


def test_the_six_builtins_exist():
    assert BUILTINS == ["accelerate", "normal", "paper", "stop", "wait", "zero_maximum"]
    assert all(desc and not desc.startswith("BROKEN") for _, desc in describe_builtins())


@pytest.mark.parametrize("name", BUILTINS)
def test_common_setting(name, scenarios):
    p = scenarios[name]
    assert p.n == 300
    np.testing.assert_allclose(p.ds, 0.1, rtol=0, atol=1e-12)
    assert (p.v0, p.a0) == (0.5, 0.0)
    assert np.all(p.a_max == 1.0) and np.all(p.a_min == -1.0)
    assert np.all(p.j_max == 0.8) and np.all(p.j_min == -0.8)
    assert p.v_limit[-1] == 0.0, "the authors' last point has v_max = 0"
    assert len(p.obstacles) == 1


@pytest.mark.parametrize("name, zones", [
    ("normal", (3, 5, 4)), ("paper", (3, 5, 4)), ("accelerate", (3, 5, 7)), ("stop", (3, 5, 7)), ("wait", (3, 5, 7)),
])
def test_speed_zones_by_index(name, zones, scenarios):
    v = scenarios[name].v_limit
    assert np.all(v[:100] == zones[0]) and np.all(v[100:200] == zones[1]) and np.all(v[200:299] == zones[2])


def test_zero_maximum_has_a_single_zero_at_index_150(scenarios):
    v = scenarios["zero_maximum"].v_limit
    assert v[150] == 0.0 and v[149] == 5.0 and v[151] == 5.0
    assert np.count_nonzero(v[:-1] == 0.0) == 1


def test_obstacles_are_the_authors_minus_their_margin(scenarios):
    o = scenarios["normal"].obstacles[0]
    assert (o.s_in, o.t_in, o.t_out, o.v, o.s_out) == (8.0, 2.0, 7.0, 2.0, 18.0)
    assert scenarios["stop"].obstacles[0].v == 0.0
    assert scenarios["wait"].obstacles[0].s_out == pytest.approx(23.0)


def test_curvature_lowers_the_limit(tmp_path):
    text = (tmp_path / "c.toml")
    text.write_text("""
name = "curve"
[path]
ds = 0.5
points = 41
[[path.curvature]]
s_from = 5.0
s_to = 10.0
kappa = 0.2
[limits]
v_max = 8.0
a_max = 1.0
a_min = -1.0
j_max = 1.0
j_min = -1.0
a_lat_max = 0.8
[initial]
v = 1.0
""")
    p = load_scenario(text)
    inside = (p.s >= 5.0) & (p.s < 10.0)
    np.testing.assert_allclose(p.v_limit[inside], np.sqrt(0.8 / 0.2))
    assert np.all(p.v_limit[~inside] == 8.0)
