"""Bad input: every case gives a one-line error naming the field; the CLI exits 2 without a traceback."""

import numpy as np
import pytest

from evaluation.cli import main
from formulations import FORMULATIONS, solve
from problems import Problem
from problems.errors import JerkplanError, ProblemError, ScenarioError, UnknownNameError
from problems.problem import Obstacle
from problems.scenario import load_scenario

BASE = dict(v_max=5.0, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8, v0=1.0)
S = np.arange(11) * 0.5


def make(**changes):
    kw = {"s": S, **BASE, **changes}
    return Problem(**kw)


def one_line(exc):
    text = str(exc)
    assert text and "\n" not in text
    return text


# ------------------------------------------------------------------ Problem
@pytest.mark.parametrize("s, needle", [
    ([0.0, 1.0, 1.0, 2.0], "strictly increasing"),      # duplicate
    ([0.0, 2.0, 1.0, 3.0], "strictly increasing"),      # decreasing
    ([0.0, 1.0], "at least 3 points"),
    ([0.0, 1.0, float("nan")], "finite"),
    ([0.0, 1.0, float("inf")], "finite"),
])
def test_bad_grid(s, needle):
    with pytest.raises(ProblemError) as e:
        make(s=s)
    assert e.value.field == "s" and needle in one_line(e.value)


@pytest.mark.parametrize("field", ["v_max", "a_min", "a_max", "j_min", "j_max", "kappa"])
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_arrays(field, bad):
    value = np.full(S.size, BASE.get(field, 0.01))
    value[3] = bad
    extra = {"a_lat_max": 1.0} if field == "kappa" else {}
    with pytest.raises(ProblemError) as e:
        make(**{field: value}, **extra)
    assert e.value.field == field and "finite" in one_line(e.value) and "index 3" in str(e.value)


@pytest.mark.parametrize("field", ["v0", "a0", "v_terminal", "a_lat_max", "d_alpha", "d_beta"])
@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_scalars(field, bad):
    with pytest.raises(ProblemError) as e:
        make(**{field: bad})
    assert e.value.field == field and "finite" in one_line(e.value)


@pytest.mark.parametrize("field", ["s_in", "t_in", "t_out", "v"])
def test_non_finite_obstacle(field):
    kw = dict(s_in=3.0, t_in=1.0, t_out=4.0, v=1.0)
    kw[field] = float("nan")
    with pytest.raises(ProblemError) as e:
        Obstacle(**kw)
    assert e.value.field == f"obstacle.{field}" and "finite" in one_line(e.value)


@pytest.mark.parametrize("field, value, needle", [
    ("v_max", -1.0, ">= 0"),
    ("a_min", 0.0, "< 0"), ("a_min", 0.5, "< 0"),
    ("a_max", 0.0, "> 0"), ("a_max", -0.5, "> 0"),
    ("j_min", 0.3, "< 0"),
    ("j_max", -0.3, "> 0"),
])
def test_limit_signs(field, value, needle):
    arr = np.full(S.size, BASE[field])
    arr[4] = value
    with pytest.raises(ProblemError) as e:
        make(**{field: arr})
    assert e.value.field == field and needle in one_line(e.value) and "s = 2 m" in str(e.value)


def test_initial_state():
    with pytest.raises(ProblemError) as e:
        make(v0=6.0)
    assert e.value.field == "v0" and "exceeds the speed limit" in one_line(e.value)
    with pytest.raises(ProblemError) as e:  # the curvature limit counts too
        make(v0=2.0, kappa=1.0, a_lat_max=1.0)
    assert e.value.field == "v0"
    with pytest.raises(ProblemError) as e:
        make(v0=-0.1)
    assert e.value.field == "v0"
    for a0 in (1.5, -1.5):
        with pytest.raises(ProblemError) as e:
            make(a0=a0)
        assert e.value.field == "a0" and "outside the acceleration limits" in one_line(e.value)
    with pytest.raises(ProblemError) as e:
        make(v_terminal=6.0)
    assert e.value.field == "v_terminal"


@pytest.mark.parametrize("field", ["v_max", "a_min", "a_max", "j_min", "j_max", "kappa"])
def test_wrong_length(field):
    extra = {"a_lat_max": 1.0} if field == "kappa" else {}
    with pytest.raises(ProblemError) as e:
        make(**{field: np.full(S.size - 1, BASE.get(field, 0.0))}, **extra)
    assert e.value.field == field and "shape (11,)" in one_line(e.value)


def test_obstacle_times():
    for t_out in (2.0, 1.0):
        with pytest.raises(ProblemError) as e:
            Obstacle(s_in=3.0, t_in=2.0, t_out=t_out)
        assert e.value.field == "obstacle.t_out" and "must be > t_in" in one_line(e.value)
    with pytest.raises(ProblemError) as e:
        make(obstacles=[(3.0, 1.0, 2.0)])
    assert e.value.field == "obstacles[0]"


# ------------------------------------------------------------------ names
def test_unknown_formulation():
    with pytest.raises(UnknownNameError) as e:
        solve(make(), "milp")
    text = one_line(e.value)
    assert "'milp'" in text and all(name in text for name in FORMULATIONS)


def test_unknown_solver():
    with pytest.raises(UnknownNameError) as e:
        solve(make(), "lp", solver="gurobi")
    text = one_line(e.value)
    assert "'gurobi'" in text and "highs" in text and "install" in text
    with pytest.raises(UnknownNameError) as e:  # known solver, wrong problem class
        solve(make(), "nlp", solver="highs")
    assert "ipopt" in one_line(e.value)


def test_unknown_option():
    with pytest.raises(UnknownNameError) as e:
        solve(make(), "qp", w_smoth=3)
    assert "w_smoth" in one_line(e.value) and "w_smooth" in str(e.value)
    with pytest.raises(ProblemError) as e:
        solve(make(), "qp", w_smooth=float("nan"))
    assert e.value.field == "w_smooth"
    with pytest.raises(ProblemError) as e:
        solve(make(), "lp_soft", w_slack_v=-1)
    assert e.value.field == "w_slack_v"


# ------------------------------------------------------------------ scenario files
GOOD = """
name = "t"
[path]
ds = 0.5
points = 11
[limits]
v_max = 5.0
a_max = 1.0
a_min = -1.0
j_max = 0.8
j_min = -0.8
[initial]
v = 1.0
"""


def write(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


BAD_FILES = {
    "not_toml": ("name = \n[[[", "not valid TOML"),
    "binary": (None, "not a UTF-8"),
    "unknown_top": (GOOD + "colour = 'red'\n", "colour: unknown key"),
    "unknown_nested": (GOOD.replace("j_min = -0.8", "j_min = -0.8\nj_mni = -0.8"), "limits.j_mni: unknown key"),
    "unknown_obstacle": (GOOD + "[[obstacles]]\ns_in = 3.0\nt_in = 1.0\nt_out = 2.0\nspeed = 1.0\n",
                         "obstacles[0].speed: unknown key"),
    "wrong_type": (GOOD.replace("v_max = 5.0", "v_max = 'fast'"), "limits.v_max: must be a number or a list"),
    "wrong_type_int": (GOOD.replace("points = 11", "points = 11.5"), "path.points: must be an integer"),
    "wrong_type_table": ("initial = 3\n" + GOOD.replace("[initial]\nv = 1.0", ""), "initial: must be a table"),
    "bool": (GOOD.replace("v = 1.0", "v = true"), "initial.v: must be a number"),
    "list_of_str": (GOOD.replace("a_max = 1.0", "a_max = ['a']"), "limits.a_max: must be a list of numbers"),
    "missing": (GOOD.replace("[initial]\nv = 1.0", ""), "initial: required key is missing"),
    "zone_outside": (GOOD + "[[limits.speed_zone]]\ns_from = 2.0\ns_to = 40.0\nv_max = 1.0\n",
                     "limits.speed_zone[0]: [2.0, 40.0) lies outside the road"),
    "zone_negative": (GOOD + "[[limits.speed_zone]]\ns_from = -2.0\ns_to = 1.0\nv_max = 1.0\n",
                      "limits.speed_zone[0]"),
    "zone_reversed": (GOOD + "[[limits.speed_zone]]\ns_from = 3.0\ns_to = 1.0\nv_max = 1.0\n",
                      "limits.speed_zone[0]: s_to = 1.0 must be > s_from"),
    "curve_outside": (GOOD.replace("[limits]", "[[path.curvature]]\ns_from = 0.0\ns_to = 99.0\nkappa = 0.1\n"
                                               "[limits]"), "path.curvature[0]"),
    "obstacle_times": (GOOD + "[[obstacles]]\ns_in = 3.0\nt_in = 4.0\nt_out = 4.0\n",
                       "obstacles[0].t_out: must be > t_in"),
    "nan": (GOOD.replace("a_max = 1.0", "a_max = nan"), "limits.a_max: must be finite"),
    "inf_list": (GOOD.replace("v_max = 5.0", "v_max = [5.0, 5.0, 5.0, 5.0, inf, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0]"),
                 "limits.v_max: must be finite"),
    "wrong_length": (GOOD.replace("v_max = 5.0", "v_max = [5.0, 5.0]"), "limits.v_max: must be a scalar or have"),
    "duplicate_s": (GOOD.replace("ds = 0.5\npoints = 11", "s = [0.0, 1.0, 1.0, 2.0]"),
                    "path.s: must be strictly increasing"),
    "v0_over": (GOOD.replace("v = 1.0", "v = 9.0"), "initial.v: = 9.0 exceeds the speed limit"),
    "a0_out": (GOOD.replace("v = 1.0", "v = 1.0\na = 3.0"), "initial.a: = 3.0 is outside"),
    "a_min_pos": (GOOD.replace("a_min = -1.0", "a_min = 0.0"), "limits.a_min: must be < 0"),
    "j_max_neg": (GOOD.replace("j_max = 0.8", "j_max = -0.1"), "limits.j_max: must be > 0"),
    "negative_speed": (GOOD.replace("v_max = 5.0", "v_max = -5.0"), "limits.v_max: must be >= 0"),
    # issue 11 item 11: a hostile user's files
    "deep_array": (GOOD + "x = " + "[" * 500 + "]" * 500 + "\n", "nested too deeply"),
    "deep_table": (GOOD + "x = " + "{a = " * 500 + "1" + "}" * 500 + "\n", "nested too deeply"),
    "huge_points": (GOOD.replace("points = 11", "points = 1000000000000"),
                    "path.points: 1000000000000 points is more than"),
    "huger_points": (GOOD.replace("points = 11", "points = 99999999999999999999999"), "path.points"),
    "latin1": (b"name = \"caf\xe9\"\n", "not a UTF-8 text file (byte 11 is 0xe9)"),
    "junk": (bytes(np.random.default_rng(11).integers(0, 256, 4096, dtype=np.uint8)), "not a UTF-8 text file"),
    "nul_bytes": (b"name = \"t\"\n\x00\x00\x00", "not valid TOML"),
    "empty": ("", "name: required key is missing"),
    "nested_list": (GOOD.replace("v_max = 5.0", "v_max = [[5.0]]"), "limits.v_max: must be a list of numbers"),
    "points_float": (GOOD.replace("points = 11", "points = 1e12"), "path.points: must be an integer"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_scenario_file(tmp_path, case, capsys):
    text, needle = BAD_FILES[case]
    path = tmp_path / "s.toml"
    if text is None:
        path.write_bytes(b"\xff\xfe\x00name")
    elif isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    with pytest.raises(ScenarioError) as e:
        load_scenario(path)
    assert needle in one_line(e.value), str(e.value)
    # The CLI: exit 2, one line on stderr, no traceback.
    assert main(["solve", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("jerkplan: error:") and needle in err
    assert "Traceback" not in err


@pytest.mark.parametrize("kind, needle", [("directory", "is a directory"), ("missing", "no such file"),
                                          ("fifo", "not a regular file")])
def test_scenario_path_that_is_not_a_file(tmp_path, kind, needle, capsys):
    import os

    path = tmp_path / "s.toml"
    if kind == "directory":
        path.mkdir()
    elif kind == "fifo":
        os.mkfifo(path)  # reading it would block forever: refused before opening
    with pytest.raises(JerkplanError) as e:
        load_scenario(path)
    assert needle in one_line(e.value) and str(path) in str(e.value)
    assert main(["solve", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err and str(path) in err


def test_oversized_file_is_refused_before_reading(tmp_path, monkeypatch, capsys):
    import problems.scenario as scenario

    path = write(tmp_path, GOOD)
    monkeypatch.setattr(scenario, "MAX_FILE_BYTES", 100)  # GOOD is ~150 bytes
    with pytest.raises(ScenarioError, match="bytes is larger than a scenario file can be"):
        load_scenario(path)


def test_good_file_is_accepted(tmp_path):
    assert load_scenario(write(tmp_path, GOOD)).n == 11


def test_reading_never_executes_code(tmp_path):
    # A pickle or Python payload is just invalid TOML: it is rejected, never run.
    path = tmp_path / "evil.toml"
    path.write_text("__import__('os').system('touch pwned')\n")
    with pytest.raises(ScenarioError):
        load_scenario(path)
    assert not (tmp_path / "pwned").exists()


# ------------------------------------------------------------------ CLI
@pytest.mark.parametrize("argv, needle", [
    (["solve", "paper", "-f", "milp"], "unknown formulation 'milp'"),
    (["solve", "paper", "-f", "lp", "-s", "gurobi"], "'gurobi'"),
    (["solve", "paper", "-f", "qp", "-o", "w_smoth=3"], "w_smoth"),
    (["solve", "paper", "-f", "qp", "-o", "w_smooth=nan"], "w_smooth"),
    (["solve", "paper", "-o", "novalue"], "KEY=VALUE"),
    (["solve", "no_such_scenario"], "unknown scenario"),
    (["solve", "paper", "-f", "nlp", "-o", "init=magic"], "init 'magic'"),
    (["solve", "paper", "--frobnicate"], "unrecognized arguments"),
])
def test_cli_bad_arguments(argv, needle, capsys):
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse errors exit through parser.exit
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err and "Traceback" not in err


def test_cli_infeasible_exit_1(tmp_path, capsys):
    path = write(tmp_path, GOOD.replace("points = 11", "points = 5").replace("v = 1.0", "v = 3.0")
                 + "[terminal]\nv = 0.0\n")
    assert main(["solve", str(path)]) == 1
    out = capsys.readouterr().out
    assert "infeasible" in out and "cannot slow down" in out


def test_errors_are_one_hierarchy(tmp_path):
    """A bad problem, a bad scenario file and an unknown name each raise their own class, all
    caught by one ``except JerkplanError``, with a one-line message naming what was wrong."""
    bad_file = write(tmp_path, GOOD.replace("points = 11", "points = -3"))
    cases = [(lambda: Problem.uniform(0.5, 11, v_max=3.0, a_min=-1, a_max=1, j_min=-0.8, j_max=0.8, v0=-1.0),
              ProblemError, "v0"),
             (lambda: load_scenario(bad_file), ScenarioError, "points"),
             (lambda: solve(load_scenario("paper"), "no_such_formulation"), UnknownNameError, "no_such_formulation")]
    for call, cls, field in cases:
        try:
            call()
        except JerkplanError as exc:
            assert isinstance(exc, cls), (cls, type(exc))
            assert field in str(exc) and "\n" not in str(exc), str(exc)
        else:
            raise AssertionError(f"no {cls.__name__} for a bad {field}")


@pytest.mark.parametrize("formulation, key", [("qp", "w_smooth"), ("qp_linf", "w_smooth"), ("autoware_qp", "w_jerk"),
                                              ("lp_soft", "w_slack_v")])
def test_a_weight_too_large_for_a_float_is_a_named_error(formulation, key):
    """10**400 made isfinite raise (TypeError from numpy for qp, OverflowError for the others):
    a traceback from deep inside instead of the field's name (formulations.base.check_weight)."""
    with pytest.raises(ProblemError, match=key):
        solve(load_scenario("normal"), formulation, **{key: 10**400})


def test_red_team_messages(tmp_path, capsys):
    """Red-team finding 6: each of these named the wrong field, or none."""
    from evaluation.sweep import SweepError, sweep
    from problems.jerk_filter import jerk_filter

    one = np.ones(3)
    with pytest.raises(ProblemError, match=r"^s: must be finite and strictly increasing, got s\[2\] = 1 after s\[1\] = 2"):
        jerk_filter(np.array([0.0, 2.0, 1.0]), one, 0.5, 0.0, -one, one, -one, one)
    with pytest.raises(SweepError, match=r"--workers: must be an integer >= 0"):
        sweep(tmp_path / "sw", scenarios=2, workers=-3, progress=False)
    from problems.scenario import builtin_scenarios

    path = tmp_path / "dsinf.toml"
    text = builtin_scenarios()["normal"].read_text()  # a uniform grid: ds + points
    assert "\nds = " in text
    path.write_text("\n".join("ds = inf" if line.startswith("ds = ") else line for line in text.splitlines()))
    assert main(["solve", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "path.ds: must be a finite number > 0, got inf" in err[0], err
    # a proof about the obstacle-filtered ceiling says so, and which limit the road has
    p = load_scenario("normal").replace(obstacles=(Obstacle(s_in=1.0, t_in=0.0, t_out=20.0, v=0.3),))
    r = solve(p, "nlp")
    assert r.status == "infeasible"
    assert "the obstacle filter's limit is 0.3 m/s (the road's is 3 m/s" in r.message
