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
    ({"speed_zones": "fast"}, "speed_zones"),
    ({"curvature": [{"s_from": 0.0, "s_to": 1.0, "k": 0.1}]}, "curvature[0]"),
    ({"curvature": [(0.0, 1.0, 0.1)], "kappa": 0.0, "a_lat_max": 1.0}, "curvature"),
    ({"curvature": [(0.0, float("nan"), 0.1)], "a_lat_max": 1.0}, "curvature[0].s_to"),
])
def test_bad_segments_name_the_segment(kw, field):
    with pytest.raises(ProblemError) as e:
        Problem.uniform(0.1, 30, v_max=5.0, v0=0.5, **LIMITS, **kw)
    assert e.value.field == field and "\n" not in str(e.value)
