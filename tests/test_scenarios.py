"""Built-in scenarios encode the authors' public test cases (shared/anchors.md, section 2)."""

import numpy as np
import pytest

from problems import load_scenario
from problems.errors import ScenarioError
from problems.scenario import describe_builtins

from .conftest import BUILTINS, ONROAD


def test_the_nine_builtins_exist():
    assert BUILTINS == ["accelerate", "normal", "paper", "stop", "wait", "zero_maximum"]
    assert ONROAD == ["onroad_cutin", "onroad_follow", "onroad_stop"]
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


# --------------------------------------------------------------------------- the paper's Section V
KMH = 1 / 3.6


def _d_beta(v_obs, t_safe=2.0, d_min=3.0, d_margin=2.0):
    """The paper's eq. 23: d_beta = min(v_obs t_safe, d_min) + d_margin."""
    return min(v_obs * t_safe, d_min) + d_margin


@pytest.mark.parametrize("name", ONROAD)
def test_onroad_limits_and_following_distance(name, scenarios):
    p = scenarios[name]
    assert np.all(p.j_max == 1.0) and np.all(p.j_min == -0.5)
    assert np.all(p.a_max == 1.0) and np.all(p.a_min == -0.5)
    assert len(p.obstacles) == 1 and "chosen here" in p.description
    assert p.d_alpha == p.d_beta == pytest.approx(_d_beta(p.obstacles[0].v), abs=1e-12)
    assert np.max(p.v_limit) == pytest.approx(15 * KMH)  # the ego's cap


def test_onroad_scenarios_as_the_paper_describes_them(scenarios):
    stop, follow, cutin = scenarios["onroad_stop"], scenarios["onroad_follow"], scenarios["onroad_cutin"]
    # Stopping: a static obstacle ahead, on the path from the start
    o = stop.obstacles[0]
    assert o.v == 0.0 and o.t_in == 0.0 and o.s_in > stop.s[0] and stop.d_beta == 2.0
    # Vehicle Following: a lead vehicle at 10 km/h ahead; v_max = min(v_road, sqrt(a_lat / kappa)) with
    # the road at 30 km/h, the ego capped at 15 km/h and a_lat = 0.8 m/s^2
    lead = follow.obstacles[0]
    assert lead.v == pytest.approx(10 * KMH) and lead.t_in == 0.0 and lead.s_in > 0 and follow.d_beta == 5.0
    assert follow.a_lat_max == 0.8 and np.max(follow.kappa) > 0
    expected = np.minimum(min(30 * KMH, 15 * KMH), np.sqrt(0.8 / np.maximum(follow.kappa, 1e-12)))
    np.testing.assert_allclose(follow.v_limit, expected, rtol=1e-12)
    curve = follow.v_limit[follow.kappa > 0]
    assert np.all(curve < lead.v), "the curve is slower than the lead: the ego slows down before it"
    # Cut-in: a vehicle enters the ego path ahead of the ego a few seconds in
    c = cutin.obstacles[0]
    assert c.t_in > 0 and c.v > 0 and cutin.v0 < np.max(cutin.v_limit)


def test_every_builtin_round_trips_through_problem_to_dict(tmp_path):
    from problems.scenario import builtin_scenarios, dump_scenario

    for name in builtin_scenarios():
        p = load_scenario(name)
        back = load_scenario(dump_scenario(p, tmp_path / f"{name}.toml"))
        assert back == p and back.obstacles == p.obstacles and len(p.obstacles) >= 1, name


@pytest.mark.parametrize("text", ["", "   "])
def test_an_empty_scenario_name_says_so(text):
    # Path("") is ".", which said "is a directory": the name is what is wrong
    with pytest.raises(ScenarioError, match="empty name"):
        load_scenario(text)


_BASE = ('name = "x"\n[path]\nds = 0.1\npoints = 30\n[limits]\nv_max = 5.0\na_max = 1.0\na_min = -1.0\n'
         'j_max = 0.8\nj_min = -0.8\n[initial]\nv = 0.5\n')


@pytest.mark.parametrize("text, needles", [
    ('v0 = 0.5\n' + _BASE, ["v0: unknown key (known here: description, initial, limits, name, obstacle_filter, "
                            "obstacles, path, terminal; in a scenario file v0 is [initial] v)"]),
    (_BASE.replace("[initial]", "v_terminal = 0.0\n[initial]"),
     ["limits.v_terminal: unknown key", "in a scenario file v_terminal is [terminal] v"]),
    (_BASE.replace("[initial]", "[[limits.speed_zones]]\ns_from = 0.0\ns_to = 1.0\nv_max = 1.0\n[initial]"),
     ["limits.speed_zones: unknown key", "in a scenario file speed_zones is [[limits.speed_zone]]"]),
])
def test_a_python_name_in_a_file_says_where_it_goes(text, needles, tmp_path):
    f = tmp_path / "x.toml"
    f.write_text(text)
    with pytest.raises(ScenarioError) as e:
        load_scenario(f)
    assert "\n" not in str(e.value)
    for needle in needles:
        assert needle in str(e.value)
