"""Files: reading never executes code; every writer is atomic (temp file + rename)."""

import inspect

import numpy as np
import pytest

from problems.files import atomic_write, atomic_write_text
from problems.problem import Obstacle, Problem
from problems.scenario import dump_scenario, load_scenario


class Boom(RuntimeError):
    pass


def _listing(folder):
    return sorted(p.name for p in folder.iterdir())


def test_interrupted_write_leaves_nothing(tmp_path):
    target = tmp_path / "out" / "metrics.csv"

    def writer(tmp):
        tmp.write_text("half a fi")
        raise Boom("interrupted")

    with pytest.raises(Boom):
        atomic_write(target, writer)
    assert not target.exists()
    assert _listing(target.parent) == []  # no temporary file either


def test_interrupted_write_keeps_the_old_file(tmp_path):
    target = tmp_path / "profile.csv"
    atomic_write_text(target, "old\n")

    def writer(tmp):
        tmp.write_text("new but incomp")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(target, writer)
    assert target.read_text() == "old\n"
    assert _listing(tmp_path) == ["profile.csv"]


def test_temp_file_keeps_the_suffix(tmp_path):
    seen = []
    atomic_write(tmp_path / "fig.png", lambda tmp: (seen.append(tmp.suffix), tmp.write_bytes(b"x")))
    assert seen == [".png"] and _listing(tmp_path) == ["fig.png"]


def test_dump_scenario_is_atomic_and_round_trips(tmp_path, monkeypatch):
    p = Problem.uniform(0.5, 11, v_max=np.linspace(5, 3, 11), a_min=-1, a_max=1, j_min=-0.8, j_max=0.8, v0=1.0,
                        obstacles=(Obstacle(2.0, 1.0, 3.0, 0.5),), name="rt")
    path = dump_scenario(p, tmp_path / "rt.toml")
    assert load_scenario(path) == p
    import problems.scenario as scenario

    def broken(obj):
        raise Boom("serialiser failed")

    monkeypatch.setattr(scenario.tomli_w, "dumps", broken)
    with pytest.raises(Boom):
        dump_scenario(p, tmp_path / "other.toml")
    assert _listing(tmp_path) == ["rt.toml"]


def test_every_writer_goes_through_atomic_write():
    import evaluation.plots as plots
    import evaluation.report as report
    import problems.scenario as scenario

    for module in (report, plots, scenario):
        src = inspect.getsource(module)
        assert "atomic_write" in src
        for forbidden in ("open(", ".write_text(", ".write_bytes(", "np.save", "to_csv("):
            if forbidden == "open(" and module is scenario:
                continue
            assert forbidden not in src.replace("tmp.write_text(", ""), (module.__name__, forbidden)
    assert "savefig(tmp" in inspect.getsource(plots.save_figure)


def test_report_writers_interrupted(tmp_path, monkeypatch):
    from evaluation import report
    from formulations import solve

    r = solve(Problem.uniform(0.5, 11, v_max=3.0, a_min=-1, a_max=1, j_min=-0.8, j_max=0.8, v0=1.0), "lp")
    report.write_profile(r, tmp_path / "p.csv")
    report.write_metrics_json(r, tmp_path / "m.json")
    assert _listing(tmp_path) == ["m.json", "p.csv"]

    def broken(*a, **k):
        raise Boom("disk full")

    monkeypatch.setattr(report.json, "dumps", broken)
    with pytest.raises(Boom):
        report.write_metrics_json(r, tmp_path / "m2.json")
    assert _listing(tmp_path) == ["m.json", "p.csv"]


def test_save_figure_interrupted(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from evaluation.plots import save_figure

    fig = plt.figure()
    fig.savefig = lambda *a, **k: (_ for _ in ()).throw(Boom("render failed"))
    with pytest.raises(Boom):
        save_figure(fig, tmp_path / "f.png")
    plt.close(fig)
    assert _listing(tmp_path) == []


def test_no_pickle_or_eval_in_readers():
    import problems.scenario as scenario

    src = inspect.getsource(scenario)
    for forbidden in ("pickle", "eval(", "exec(", "yaml.load", "np.load"):
        assert forbidden not in src
    assert "tomllib.loads" in src


def test_written_files_get_the_users_umask_not_0600(tmp_path):
    """mkstemp makes its files 0600; an output file must get 0666 less the umask like any tool's."""
    import os
    import stat

    from problems.files import atomic_write_text

    old = os.umask(0o022)
    try:
        path = atomic_write_text(tmp_path / "out.csv", "a,b\n")
        assert stat.S_IMODE(path.stat().st_mode) == 0o644
        os.umask(0o002)
        path = atomic_write_text(tmp_path / "out2.csv", "a,b\n")
        assert stat.S_IMODE(path.stat().st_mode) == 0o664
    finally:
        os.umask(old)
