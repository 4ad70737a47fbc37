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


# ------------------------------------------------------------------ outputs never overwrite inputs (issue 11 item 11)
def _rc(argv):
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


@pytest.mark.parametrize("flag", ["--out", "--metrics", "--plot"])
def test_an_output_naming_the_input_is_refused(tmp_path, flag, capsys):
    from problems.scenario import builtin_scenarios

    src = tmp_path / "in.toml"
    text = builtin_scenarios()["normal"].read_text()
    src.write_text(text)
    (tmp_path / "sub").mkdir()
    link = tmp_path / "link.toml"
    link.symlink_to(src)
    for target in (src, tmp_path / "sub" / ".." / "in.toml", link):  # the same file, spelled three ways
        assert _rc(["solve", str(src), flag, str(target)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "refusing to overwrite" in err and flag in err
    assert src.read_text() == text  # untouched


def test_two_outputs_on_one_path_and_outputs_over_a_builtin_are_refused(tmp_path, capsys):
    from problems.scenario import builtin_scenarios

    out = tmp_path / "x.csv"
    assert _rc(["solve", "normal", "--out", str(out), "--metrics", str(out)]) == 2
    assert "is also the --out output" in capsys.readouterr().err and not out.exists()
    builtin = builtin_scenarios()["paper"]
    before = builtin.read_bytes()
    assert _rc(["solve", "paper", "--metrics", str(builtin)]) == 2
    assert builtin.read_bytes() == before
    # compare and simulate write fixed names into a folder: the input cannot be one of them
    src = tmp_path / "metrics.csv"
    src.write_text(builtin.read_text())
    assert _rc(["compare", str(src), "--out", str(tmp_path)]) == 2
    assert "refusing to overwrite" in capsys.readouterr().err and src.read_text() == builtin.read_text()
    src2 = tmp_path / "summary.json"
    src2.write_text(builtin.read_text())
    assert _rc(["simulate", str(src2), "--out", str(tmp_path), "--duration", "1"]) == 2
    assert src2.read_text() == builtin.read_text()


# ------------------------------------------------------------------ the scripting surface (issue 13)
def test_dump_round_trips_every_builtin(tmp_path, capsys):
    from problems.scenario import builtin_scenarios, load_scenario

    for name in builtin_scenarios():
        path = tmp_path / f"{name}.toml"
        assert _rc(["scenarios", "--dump", name, "--out", str(path)]) == 0
        assert load_scenario(path) == load_scenario(name)
    capsys.readouterr()
    assert _rc(["scenarios", "--dump", "normal"]) == 0  # to stdout
    out = capsys.readouterr().out
    (tmp_path / "stdout.toml").write_text(out)
    assert load_scenario(tmp_path / "stdout.toml") == load_scenario("normal")
    assert _rc(["scenarios", "--dump", "normal", "--out", str(tmp_path / "normal.toml")]) == 2  # exists
    assert _rc(["scenarios", "--dump", "nope"]) == 2
    assert "not a built-in" in capsys.readouterr().err


def test_solvers_lists_installed_and_how_to_get_the_rest(capsys, monkeypatch):
    from formulations import SOLVERS, solvers as solvers_module

    assert _rc(["solvers"]) == 0
    out = capsys.readouterr().out
    for name, spec in SOLVERS.items():
        line = next(ln for ln in out.splitlines() if ln.split()[:1] == [name])
        assert ("installed" in line) == spec.available()
    assert "pip install -e '.[baselines]'" in out or "gurobipy" in out
    monkeypatch.setitem(solvers_module._AVAILABLE, ("python", "highspy"), False)  # as if it were missing
    assert _rc(["solvers"]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.split()[:1] == ["highspy"])
    assert "MISSING: pip install highspy" in line


def test_compare_takes_solvers_and_options_per_formulation(tmp_path, capsys):
    rc = _rc(["compare", "stop", "--out", str(tmp_path), "--formulations", "qp,lp", "--solver", "lp=highspy",
              "-o", "qp:w_smooth=20", "-o", "lp:simplex_iteration_limit=100000"])
    assert rc == 0
    # unscoped: w_smooth is the QP's only, so it goes to the QP alone (not to the LP's solver)
    assert _rc(["compare", "stop", "--out", str(tmp_path / "u"), "--formulations", "qp,lp", "-o", "w_smooth=20"]) == 0
    assert _rc(["compare", "stop", "--out", str(tmp_path / "u"), "--formulations", "qp,lp", "-o", "max_iter=2"]) == 1
    rows = list(csv.DictReader((tmp_path / "metrics.csv").open()))
    assert {r["formulation"]: r["solver"] for r in rows} == {"qp": "piqp", "lp": "highspy"}
    out = capsys.readouterr().out
    assert "inf s" not in out and "stops at s = " in out  # the stop scenario rests behind its obstacle
    # a solver option the solver rejects: one line that names it and the formulation's own options
    assert _rc(["compare", "normal", "--out", str(tmp_path), "-o", "lp:tool=1e-6"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "'tool'" in err and "warm_start" in err
    assert _rc(["compare", "normal", "--out", str(tmp_path), "--solver", "milp=highs"]) == 2
    assert _rc(["compare", "normal", "--out", str(tmp_path), "-o", "nlpx:tol=1"]) == 2


def test_solve_passes_solver_options_and_limits(tmp_path, capsys):
    assert _rc(["solve", "normal", "-f", "lp", "-o", "tol=1e-7", "-o", "gap_tol=1e-9"]) == 0
    assert _rc(["solve", "normal", "-f", "nlp", "--max-iter", "2"]) == 1
    assert "iteration limit 2 reached" in capsys.readouterr().out
    assert _rc(["solve", "normal", "--time-limit", "0"]) == 2
    assert "time_limit must be a positive" in capsys.readouterr().err


def test_every_positional_argument_has_help():
    from evaluation.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert sub.help and sub.metavar == "COMMAND"  # `jerkplan --help` said only {solve,compare,...}
    for name, p in sub.choices.items():
        for action in p._actions:
            if not action.option_strings:
                assert action.help, f"{name}: positional {action.dest} has no help"


def test_simulate_takes_a_time_limit_per_cycle(tmp_path, capsys):
    # 1 us per solver call: every cycle fails with the limit named, the vehicle brakes (exit 1)
    assert _rc(["simulate", "onroad_stop", "-o", "time_limit=1e-6", "--duration", "0.3", "--no-progress",
                "--out", str(tmp_path)]) == 1
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["statuses"] == {"failed": summary["cycles"]} and summary["cycles"] >= 3
    assert "time limit 1e-06 s reached" in summary["failures"][0]["message"]
    assert _rc(["simulate", "onroad_stop", "-o", "max_iter=0"]) == 2
    assert "max_iter must be a positive integer" in capsys.readouterr().err


def _one_line_exit_2(argv, capsys, *needles):
    rc = _rc(argv)
    err = capsys.readouterr().err
    assert rc == 2, (argv, err)
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for needle in needles:
        assert needle in err, (needle, err)
    return err


def _installed(*names):
    from formulations import SOLVERS

    missing = [n for n in names if not SOLVERS[n].available()]
    if missing:
        pytest.skip(f"{', '.join(missing)} not installed")


@pytest.mark.parametrize("argv, needles", [
    (["-o", "="], ["KEY=VALUE"]),
    (["-o", "tol="], ["'tol='", "no value"]),
    (["-o", "tol=nan"], ["NaN"]),
    (["-f", "nlp", "-o", "ipopt.tol=nan"], ["ipopt.tol", "NaN"]),  # Ipopt took it and 'failed' (exit 1)
    (["-o", "tol=1e-6", "-o", "tol=1e-7"], ["tol", "given twice"]),
    (["-o", "foo=1"], ["'foo'", "warm_start"]),
    (["-f", "nlp", "-o", "tol=1e-6"], ["Unknown option: tol", "ipopt.tol="]),  # the nested spelling named
    (["-f", "nlp", "-o", "ipopt.=1"], ["ipopt.", "both sides of every dot"]),
    (["-f", "nlp", "-o", "ipopt.tol=1e-8", "-o", "ipopt=1"], ["ipopt", "nested options"]),  # was: ipopt=1 won
    (["-f", "nlp", "-o", "ipopt=1", "-o", "ipopt.tol=1e-8"], ["ipopt.tol", "also given a value"]),
])
def test_solver_options_are_validated_with_one_line(argv, needles, capsys):
    _one_line_exit_2(["solve", "normal", *argv], capsys, *needles)


@pytest.mark.parametrize("solver, formulation, option, was", [
    ("highs", "lp", "highs.foo=1", "a failed solve, exit 1: CasADi's HiGHS reads its options in the call"),
    ("clp", "lp", "clp.foo=1", "a failed solve, exit 1"),
    ("fatrop", "qp", "fatrop.foo=1", "a failed solve, exit 1"),
    ("hpipm", "qp", "hpipm.foo=1", "a RuntimeError traceback"),
    ("proxqp", "qp", "foo=1", "an AttributeError traceback"),
])
def test_an_option_the_solver_rejects_only_when_called_is_bad_input(solver, formulation, option, was, capsys):
    _installed(solver)
    # named twice where the solver's words do (HPIPM's "Unknown option." does not): as given, and its cause
    _one_line_exit_2(["solve", "normal", "-f", formulation, "-s", solver, "-o", option], capsys,
                     f"solver {solver!r}", f"(--option {option}:", "option")


def test_valid_solver_options_and_jerkplans_limits_still_solve_or_fail(capsys):
    _installed("highs")
    assert _rc(["solve", "normal", "-s", "highs", "-o", "highs.primal_feasibility_tolerance=1e-8"]) == 0
    # a limit hit is a failed solve (exit 1), not an option the solver rejects
    assert _rc(["solve", "normal", "-o", "time_limit=1e-9"]) == 1
    assert "time limit 1e-09 s reached" in capsys.readouterr().out


@pytest.mark.parametrize("argv, needles", [
    (["--solver", "lp="], ["'lp='", "FORMULATION=SOLVER"]),
    (["--solver", "x=highs"], ["'x=highs'"]),
    (["--solver", ""], ["--solver ''", "empty"]),
    (["--solver", "lp=highs", "--solver", "lp=clp"], ["'lp' given two solvers"]),
    (["-o", "lp:"], ["'lp:'", "F:KEY=VALUE"]),
    (["-o", "lp:=3"], ["'lp:=3'"]),
    (["-o", "lp:tol=nan"], ["NaN"]),
    (["--formulations", "lp,lp"], ["lp given twice"]),
    (["--formulations", " , "], ["at least one"]),
])
def test_compare_refuses_hostile_solvers_and_options(argv, needles, tmp_path, capsys):
    _one_line_exit_2(["compare", "normal", "--out", str(tmp_path), "--formulations", "qp,lp", *argv], capsys,
                     *needles)
    assert not (tmp_path / "metrics.csv").exists()  # refused before anything was solved or written


@pytest.mark.parametrize("argv", [
    ["compare", "normal", "--out", ""],
    ["solve", "normal", "--metrics", " "],
    ["simulate", "normal", "--out", ""],
    ["sweep", "--out", "", "--scenarios", "1"],
    ["scenarios", "--dump", "normal", "--out", ""],
])
def test_an_empty_output_path_is_refused(argv, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # Path("") is the working folder: compare wrote compare.png there
    _one_line_exit_2(argv, capsys, "empty path")
    assert list(tmp_path.iterdir()) == []


def test_sweep_refuses_an_empty_solver_list(tmp_path, capsys):
    _one_line_exit_2(["sweep", "--out", str(tmp_path / "w"), "--scenarios", "1", "--solvers", ","], capsys,
                     "--solvers", "at least one")


def test_solvers_names_the_extra_that_installs_a_missing_package(capsys, monkeypatch):
    from evaluation.oracles import ORACLES
    from formulations import solvers as solvers_module

    monkeypatch.setitem(solvers_module._AVAILABLE, ("python", "proxsuite"), False)  # as if it were missing
    assert _rc(["solvers"]) == 0
    lines = capsys.readouterr().out.splitlines()
    line = next(ln for ln in lines if ln.split()[:1] == ["proxqp"])
    assert "MISSING: pip install -e '.[peers]'" in line  # it said "a dependency of jerkplan", which it is not
    for name in ORACLES:  # the oracles are listed with their state
        assert any(ln.split()[:1] == [name] and ("installed" in ln or "[oracles]" in ln) for ln in lines), name
    assert any(ln.startswith("sweep on a Dask cluster") for ln in lines)


def test_simulate_says_where_the_vehicle_stops(tmp_path, capsys):
    # the stop scenario: the vehicle comes to rest behind the static obstacle, short of the
    # path's end at 29.9 m; the line says where, as summary.json does
    assert _rc(["simulate", "stop", "--duration", "30", "--no-progress", "--out", str(tmp_path)]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["end"] == "stopped" and summary["arrival_time_s"] is None and summary["final_s_m"] < 20.0
    assert f"stops at s = {summary['final_s_m']:.3g} m, before the end of the path (29.9 m)" in first
    assert "inf s" not in first
    assert _rc(["simulate", "normal", "--duration", "2", "--no-progress"]) == 0
    assert "did not arrive within 2 s" in capsys.readouterr().out


@pytest.mark.parametrize("order", [("lp:obstacle_model=authors", "obstacle_model=safe"),
                                   ("obstacle_model=safe", "lp:obstacle_model=authors")])
def test_a_scoped_option_overrides_an_unscoped_one_in_any_order(order, tmp_path):
    from formulations import solve
    from problems.scenario import load_scenario

    # the later pair won before: -o lp:X -o X ran the LP with the unscoped value
    assert _rc(["compare", "stop", "--out", str(tmp_path), "--formulations", "qp,lp",
                "-o", order[0], "-o", order[1]]) == 0
    rows = {r["formulation"]: float(r["objective"]) for r in csv.DictReader((tmp_path / "metrics.csv").open())}
    p = load_scenario("stop")
    authors, safe = solve(p, "lp", obstacle_model="authors").objective, solve(p, "lp").objective
    assert abs(authors - safe) > 0.5  # -584.3 vs -583.1: the two models differ here, so the test can tell
    assert rows["lp"] == pytest.approx(authors, rel=1e-9)
    assert rows["qp"] == pytest.approx(solve(p, "qp").objective, rel=1e-9)


def test_a_limit_given_as_flag_and_option_is_refused(capsys):
    _one_line_exit_2(["solve", "normal", "--time-limit", "3", "-o", "time_limit=2"], capsys,
                     "--time-limit and --option time_limit")


def test_a_plot_format_matplotlib_cannot_write_is_refused_before_solving(tmp_path, capsys):
    # it was refused after the solve, with the solve's lines already printed
    assert _rc(["solve", "normal", "--plot", str(tmp_path / "fig.txt")]) == 2
    out, err = capsys.readouterr()
    assert out == "" and "fig.txt: .txt is not a figure format" in err and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


def test_an_unwritable_output_is_named_as_given_not_as_its_temporary_file(tmp_path, capsys, monkeypatch):
    import tempfile

    def refuse(dir=None, prefix="", suffix=""):  # as an unwritable folder does (we may run as root)
        raise PermissionError(13, "Permission denied", f"{dir}/{prefix}k3j2{suffix}")

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    target = tmp_path / "n.toml"
    err = _one_line_exit_2(["scenarios", "--dump", "normal", "--out", str(target)], capsys)
    assert f"Permission denied: '{target}'" in err and ".tmp" not in err
