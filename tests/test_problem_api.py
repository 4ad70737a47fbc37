"""The Python surface for people who script jerkplan (issue 13): keywords, aliases, segments."""

import numpy as np
import pytest

from problems import Problem
from problems.errors import JerkplanError, ProblemError
from problems.problem import Obstacle
from problems.scenario import load_scenario

LIMITS = dict(a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8)


def test_a_wrong_keyword_names_itself_and_the_valid_ones():
    with pytest.raises(JerkplanError) as e:
        Problem.uniform(0.1, 30, v_max=5.0, v0=0.5, vterminal=0.0, **LIMITS)
    text = str(e.value)
    assert "\n" not in text and "'vterminal'" in text and "v_terminal" in text and "speed_zones" in text
    assert not isinstance(e.value, TypeError)
    with pytest.raises(JerkplanError, match="missing v0"):
        Problem(s=[0.0, 1.0, 2.0], v_max=1.0, **LIMITS)
    with pytest.raises(JerkplanError, match="given twice"):
        Problem(s=[0.0, 1.0, 2.0], v_max=1.0, v0=0.0, initial_v=0.0, **LIMITS)


def test_python_segments_build_the_same_problem_as_the_toml_file():
    # normal.toml: v_max 7 lowered to 3/5/4 m/s by three [[limits.speed_zone]], [terminal] v = 0
    toml = load_scenario("normal")
    py = Problem.uniform(0.1, 300, v_max=7.0, speed_zones=[(0.0, 10.0, 3.0), (10.0, 20.0, 5.0),
                                                            {"s_from": 20.0, "s_to": 30.0, "v_max": 4.0}],
                         terminal_v=0.0, initial_v=0.5, initial_a=0.0,
                         obstacles=(Obstacle(s_in=8.0, t_in=2.0, t_out=7.0, v=2.0),), d_alpha=3.0, d_beta=1.0,
                         name=toml.name, description=toml.description, **LIMITS)
    assert py == toml
    assert py.replace(v0=1.0).v0 == 1.0  # replace() still works (and validates)


def test_curvature_segments_match_the_file_form():
    onroad = load_scenario("onroad_follow")  # a quarter turn of radius 8 m on 60-72.5 m
    s = onroad.s
    py = Problem(s=s, v_max=onroad.v_max, a_min=onroad.a_min, a_max=onroad.a_max, j_min=onroad.j_min,
                 j_max=onroad.j_max, v0=onroad.v0, curvature=[(60.0, 72.5, 0.125)], a_lat_max=0.8)
    np.testing.assert_array_equal(py.kappa, onroad.kappa)
    np.testing.assert_array_equal(py.v_limit, onroad.v_limit)  # sqrt(0.8 / 0.125) = 2.53 m/s on the curve
    assert py.v_limit[np.searchsorted(s, 65.0)] == pytest.approx(np.sqrt(0.8 / 0.125), abs=1e-12)


@pytest.mark.parametrize("kw, field", [
    ({"speed_zones": [(5.0, 2.0, 1.0)]}, "speed_zones[0]"),
    ({"speed_zones": [(0.0, 1.0)]}, "speed_zones[0]"),
    ({"speed_zones": [(0.0, 1.0, -1.0)]}, "speed_zones[0].v_max"),
    ({"speed_zones": [(100.0, 200.0, 1.0)]}, "speed_zones[0]"),
    ({"speed_zones": [(0.0, 100.0, 1.0)]}, "speed_zones[0]"),  # past the road's 3 m, as the file refuses
    ({"curvature": [(-1.0, 1.0, 0.1)], "a_lat_max": 1.0}, "curvature[0]"),
    ({"speed_zones": "fast"}, "speed_zones"),
    ({"curvature": [{"s_from": 0.0, "s_to": 1.0, "k": 0.1}]}, "curvature[0]"),
    ({"curvature": [(0.0, 1.0, 0.1)], "kappa": 0.0, "a_lat_max": 1.0}, "curvature"),
    ({"curvature": [(0.0, float("nan"), 0.1)], "a_lat_max": 1.0}, "curvature[0].s_to"),
])
def test_bad_segments_name_the_segment(kw, field):
    with pytest.raises(ProblemError) as e:
        Problem.uniform(0.1, 30, v_max=5.0, v0=0.5, **LIMITS, **kw)
    assert e.value.field == field and "\n" not in str(e.value)


def test_replace_takes_the_constructors_keywords():
    q = Problem.uniform(0.1, 30, v_max=5.0, v0=0.5, **LIMITS)
    # an alias: dataclasses.replace passed every field, so terminal_v collided with v_terminal
    assert q.replace(terminal_v=0.0).v_terminal == 0.0 and q.replace(terminal_v=0.0).v_limit[-1] == 0.0
    with pytest.raises(JerkplanError, match="'vterminal'") as e:
        q.replace(vterminal=0.0)
    assert not isinstance(e.value, TypeError)
    with pytest.raises(JerkplanError, match="v_limit is derived"):
        q.replace(v_limit=1.0)
    with pytest.raises(JerkplanError, match="given twice"):
        q.replace(v0=1.0, initial_v=1.0)
    # speed zones lower the current v_max; curvature segments replace the current kappa
    z = q.replace(speed_zones=[(0.0, 1.0, 2.0)]).replace(speed_zones=[(0.5, 2.0, 3.0)])
    np.testing.assert_array_equal(z.v_max, [2.0] * 10 + [3.0] * 10 + [5.0] * 10)
    c = q.replace(curvature=[(0.0, 1.0, 0.5)], a_lat_max=0.5).replace(curvature=[(2.0, 3.0, 0.125)])
    np.testing.assert_array_equal(c.kappa, [0.0] * 20 + [0.125] * 10)
    assert c.v_limit[-1] == pytest.approx(2.0, abs=1e-15) and c.v_limit[0] == 5.0  # sqrt(0.5 / 0.125)


def test_uniform_refuses_positional_fields_and_an_s():
    with pytest.raises(JerkplanError, match="keywords only") as e:
        Problem.uniform(0.1, 30, 5.0, v0=0.5, **LIMITS)
    assert not isinstance(e.value, TypeError)
    with pytest.raises(JerkplanError, match="s is built from ds and points"):
        Problem.uniform(0.1, 30, s=[0.0, 1.0, 2.0], v_max=5.0, v0=0.5, **LIMITS)


def test_obstacles_as_the_files_tables_and_wrong_obstacle_keywords():
    toml = load_scenario("normal")  # one obstacle: s_in 8, t_in 2, t_out 7, v 2
    py = Problem(s=toml.s, v_max=toml.v_max, v0=0.5, v_terminal=0.0, name=toml.name, description=toml.description,
                 obstacles=[{"s_in": 8.0, "t_in": 2.0, "t_out": 7.0, "v": 2.0}], **LIMITS)
    assert py == toml and isinstance(py.obstacles, tuple) and isinstance(py.obstacles[0], Obstacle)
    assert Problem.uniform(0.1, 30, v_max=5.0, v0=0.5, obstacles=None, **LIMITS).obstacles == ()
    assert Problem.uniform(0.1, 30, v_max=5.0, v0=0.5, obstacles=[{"s_in": 1, "t_in": 0, "t_out": 2}],
                           **LIMITS).obstacles[0].v == 0.0  # v optional, as in the file
    for obstacles, field in (([{"s_in": 8.0, "t_in": 2.0, "tout": 7.0}], "obstacles[0]"),
                             ([{"s_in": 8.0, "t_in": 2.0}], "obstacles[0]"),
                             ([Obstacle(1.0, 0.0, 2.0), {"s_in": 8.0, "t_in": 2.0, "t_out": 1.0}], "obstacles[1].t_out"),
                             (Obstacle(1.0, 0.0, 2.0), "obstacles"),  # one obstacle, not in a sequence
                             ([3.0], "obstacles[0]")):
        with pytest.raises(ProblemError) as e:
            Problem.uniform(0.1, 30, v_max=5.0, v0=0.5, obstacles=obstacles, **LIMITS)
        assert e.value.field == field and "\n" not in str(e.value)
    for call, needle in ((lambda: Obstacle(s_in=1.0, t_in=0.0, tout=2.0), "'tout'"),
                         (lambda: Obstacle(1.0, 0.0), "missing t_out"),
                         (lambda: Obstacle(1.0, 0.0, 2.0, s_in=1.0), "given twice"),
                         (lambda: Obstacle(1.0, 0.0, 2.0, 1.0, 5.0), "at most 4")):
        with pytest.raises(JerkplanError, match=needle) as e:
            call()
        assert not isinstance(e.value, TypeError)
    assert Obstacle(1.0, 0.0, 2.0, 3.0) == Obstacle(s_in=1.0, t_in=0.0, t_out=2.0, v=3.0)


@pytest.mark.parametrize("zone", [(0.0, 3.0, 1.0), (0.0, 3.05, 1.0), (-0.05, 1.0, 1.0), (2.95, 3.0, 1.0),
                                  (2.91, 2.95, 1.0), (1.0, 1.0, 1.0), (0.0, 1.0, -0.5), (0.0, 1.0, 0.0)])
def test_python_and_file_zones_are_refused_alike(zone, tmp_path):
    from problems.errors import ScenarioError

    s_from, s_to, v = zone
    f = tmp_path / "z.toml"
    f.write_text(f'name = "z"\n[path]\nds = 0.1\npoints = 30\n[limits]\nv_max = 5.0\na_max = 1.0\na_min = -1.0\n'
                 f'j_max = 0.8\nj_min = -0.8\n[[limits.speed_zone]]\ns_from = {s_from}\ns_to = {s_to}\nv_max = {v}\n'
                 f'[initial]\nv = 0.0\n')
    try:
        from_file = load_scenario(f)
    except ScenarioError:
        from_file = None
    try:
        from_python = Problem.uniform(0.1, 30, v_max=5.0, v0=0.0, speed_zones=[zone], name="z", **LIMITS)
    except ProblemError:
        from_python = None
    assert (from_file is None) == (from_python is None), (zone, from_file, from_python)
    if from_file is not None:
        assert from_file == from_python


def test_solve_of_something_that_is_not_a_problem_names_it():
    """``solve("paper")`` (a scenario name where a Problem belongs): one JerkplanError, not a TypeError."""
    from formulations import solve
    from problems.errors import JerkplanError

    with pytest.raises(JerkplanError, match="problem must be a Problem, got str") as e:
        solve("paper")
    assert not isinstance(e.value, TypeError)
