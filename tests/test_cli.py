"""The jerkplan command line: outputs, file formats and exit codes."""

import csv
import json

import numpy as np
import pytest

from evaluation.cli import main

REQUIRED_METRICS = {"formulation", "solver", "status", "objective", "build_time_s", "solve_time_s", "iterations",
                    "travel_time_s", "max_v_violation", "max_a_violation", "max_jerk_violation"}


def test_solve_writes_profile_metrics_and_plot(tmp_path, capsys):
    out, met, fig = tmp_path / "p.csv", tmp_path / "m.json", tmp_path / "f.png"
    rc = main(["solve", "paper", "--formulation", "lp", "--solver", "highs", "--out", str(out),
               "--metrics", str(met), "--plot", str(fig)])
    assert rc == 0
    rows = list(csv.reader(out.open()))
    assert rows[0] == ["s", "v", "a", "jerk", "t"] and len(rows) == 301
    data = np.array([[float(x) for x in r] for r in rows[1:]])
    assert data[0, 1] == 0.5 and np.all(np.diff(data[:, 4]) > 0)
    m = json.loads(met.read_text())
    assert REQUIRED_METRICS <= set(m)
    assert m["status"] == "solved" and m["formulation"] == "lp" and m["solver"] == "highs"
    assert m["max_jerk_violation"] <= 1e-6 and m["travel_time_s"] == pytest.approx(data[-1, 4])
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "solved" in capsys.readouterr().out


def test_compare_writes_figure_and_one_metrics_row_per_formulation(tmp_path):
    assert main(["compare", "normal", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "compare.png").stat().st_size > 10_000
    rows = list(csv.DictReader((tmp_path / "metrics.csv").open()))
    assert [r["formulation"] for r in rows] == ["nlp", "qp", "lp"]
    assert all(r["status"] == "solved" for r in rows)
    t = {r["formulation"]: float(r["travel_time_s"]) for r in rows}
    assert t["nlp"] <= t["lp"] < t["qp"]


def test_scenarios_lists_the_builtins(capsys):
    assert main(["scenarios"]) == 0
    names = [line.split()[0] for line in capsys.readouterr().out.splitlines()]
    assert names == ["accelerate", "normal", "onroad_cutin", "onroad_follow", "onroad_stop", "paper", "stop", "wait",
                     "zero_maximum"]


def test_infeasible_problem_exits_1(tmp_path, capsys):
    f = tmp_path / "short.toml"
    f.write_text('name = "short"\n[path]\nds = 0.1\npoints = 30\n[limits]\nv_max = 5.0\na_max = 1.0\n'
                 'a_min = -1.0\nj_max = 0.8\nj_min = -0.8\n[initial]\nv = 4.0\n[terminal]\nv = 0.0\n')
    assert main(["solve", str(f)]) == 1
    assert "infeasible" in capsys.readouterr().out


@pytest.mark.parametrize("argv, needle", [
    (["solve", "no_such_scenario"], "unknown scenario"),
    (["solve", "paper", "--formulation", "milp"], "unknown formulation"),
    (["solve", "paper", "--solver", "nope"], "does not accept solver"),
    (["solve", "paper", "--option", "w_smooth"], "KEY=VALUE"),
    (["frobnicate"], "invalid choice"),
])
def test_bad_input_exits_2_with_one_line(argv, needle, capsys):
    with pytest.raises(SystemExit) if argv == ["frobnicate"] else _nullcontext() as exc:
        rc = main(argv)
    if argv == ["frobnicate"]:
        rc = exc.value.code
    err = capsys.readouterr().err
    assert rc == 2
    assert needle in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


class _nullcontext:
    def __enter__(self):
        return None

    def __exit__(self, *a):
        return False
