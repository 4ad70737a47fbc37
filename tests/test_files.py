"""Files: reading never executes code; every writer is atomic (temp file + rename)."""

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


class _NoRename:
    """``os`` for problems.files, except that the final rename of a temporary file fails."""

    def __getattr__(self, name):
        import os

        return getattr(os, name)

    def replace(self, src, dst):
        raise Boom(f"rename {src} -> {dst} refused")


def test_every_writer_goes_through_atomic_write(tmp_path, monkeypatch):
    """With the atomic rename refused, every writer of results, figures, scenarios and the
    benchmark's report fails and leaves nothing behind: none writes its file directly."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import problems.files as files
    from evaluation import report
    from evaluation.bench.report import write_report
    from evaluation.compare import write_comparison
    from evaluation.plots import save_figure
    from formulations import solve

    p = Problem.uniform(0.5, 11, v_max=3.0, a_min=-1, a_max=1, j_min=-0.8, j_max=0.8, v0=1.0, name="w")
    r = solve(p, "lp")
    assert r.solved
    writers = {
        "write_profile": lambda d: report.write_profile(r, d / "p.csv"),
        "write_metrics_json": lambda d: report.write_metrics_json(r, d / "m.json"),
        "write_csv": lambda d: report.write_csv(report.metrics_rows([r]), d / "metrics.csv", report.METRIC_COLUMNS),
        "save_figure": lambda d: save_figure(plt.figure(), d / "f.png", pdf=True),
        "write_comparison": lambda d: write_comparison([r], d),
        "dump_scenario": lambda d: dump_scenario(p, d / "s.toml"),
        "bench write_report": lambda d: write_report([], d / "report.md", {}, {}, True, 1),
    }
    for name, write in writers.items():  # each writes normally ...
        d = tmp_path / "ok" / name
        d.mkdir(parents=True)
        write(d)
        assert _listing(d) and all(f.stat().st_size > 0 for f in d.iterdir()), name
    monkeypatch.setattr(files, "os", _NoRename())
    for name, write in writers.items():  # ... and with the rename refused, writes nothing
        d = tmp_path / "refused" / name
        d.mkdir(parents=True)
        with pytest.raises(Boom):
            write(d)
        assert _listing(d) == [], (name, _listing(d))
    plt.close("all")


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


def test_reading_a_scenario_executes_nothing(tmp_path, monkeypatch):
    """Every built-in scenario loads with eval, exec, pickle and numpy's loaders made to fail,
    and a field holding an expression or a pickle file is refused, never run."""
    import builtins
    import pickle

    from problems.errors import ScenarioError
    from problems.scenario import builtin_scenarios

    def forbidden(*a, **k):
        raise Boom("a reader executed or unpickled something")

    for module, name in ((builtins, "eval"), (builtins, "exec"), (pickle, "load"), (pickle, "loads"),
                         (np, "load"), (np, "fromfile")):
        monkeypatch.setattr(module, name, forbidden)
    loaded = {name: load_scenario(path) for name, path in builtin_scenarios().items()}
    assert len(loaded) >= 9 and all(p.n >= 2 for p in loaded.values())
    monkeypatch.undo()

    marker = tmp_path / "ran"
    expr = f"__import__('pathlib').Path('{marker}').touch() or 0.5"  # a number, if it were evaluated
    text = builtin_scenarios()["normal"].read_text()
    assert "[initial]\nv = 0.5\n" in text
    bad = tmp_path / "expr.toml"
    bad.write_text(text.replace("[initial]\nv = 0.5\n", f'[initial]\nv = "{expr}"\n'))
    with pytest.raises(ScenarioError):
        load_scenario(bad)
    pickled = tmp_path / "p.toml"
    pickled.write_bytes(pickle.dumps(loaded["normal"]))
    with pytest.raises(ScenarioError):
        load_scenario(pickled)
    assert not marker.exists()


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
