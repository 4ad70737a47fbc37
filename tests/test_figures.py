"""The figure scripts write non-empty PNG/PDF files and tables with real numbers."""

from __future__ import annotations

import csv
import math
import sys
from pathlib import Path


ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _check_png(path: Path) -> None:
    assert path.is_file() and path.stat().st_size > 1000, path
    assert path.read_bytes()[:8] == PNG_SIGNATURE, f"{path} is not a PNG"


def test_fig1_writes_png_and_pdf(tmp_path):
    from figures import fig1_velocity_limit_filter

    written = fig1_velocity_limit_filter.main(out_dir=tmp_path)
    assert {p.name for p in written} == {"fig1_velocity_limit_filter.png", "fig1_velocity_limit_filter.pdf"}
    assert all(p.parent == tmp_path for p in written)
    _check_png(tmp_path / "fig1_velocity_limit_filter.png")
    assert (tmp_path / "fig1_velocity_limit_filter.pdf").read_bytes()[:5] == b"%PDF-"


def test_fig4_writes_the_comparison_once(tmp_path):
    from figures import fig4_compare

    names = {p.name for p in fig4_compare.main(out_dir=tmp_path)}
    assert names == {"fig4_compare.png", "fig4_compare.pdf"}  # (no duplicate compare_paper.png)
    _check_png(tmp_path / "fig4_compare.png")


def test_timing_table(tmp_path):
    from figures import table_timing

    written = table_timing.main(out_dir=tmp_path, runs=3)
    rows = list(csv.DictReader((tmp_path / "table_timing.csv").open()))
    from formulations import SOLVERS

    native = SOLVERS["banded_ipm"].available()  # jerkplan's C solvers compile here (or none does)
    lp = ["banded_simplex", "highspy", "banded_ipm"] if native else ["highspy"]
    qp = ["piqp", "banded_ipm"] if native else ["piqp"]
    assert [(r["formulation"], r["solver"]) for r in rows] == \
        [("lp", s) for s in lp] + [("qp", s) for s in qp] + [("nlp", "ipopt")]
    for r in rows:
        assert r["status"] == "solved"
        assert float(r["median_total_ms"]) > 0
        assert 0 < float(r["filter_share_pct"]) < 100
        assert int(r["cpu_count"]) >= 1 and r["casadi"]
    text = (tmp_path / "table_timing.md").read_text()
    assert "| lp |" in text and "| qp |" in text and "| nlp |" in text
    assert "casadi:" in text and "cpu_count:" in text
    assert {p.name for p in written} == {"table_timing.md", "table_timing.csv"}


def test_scenario_tables_handle_a_stop(tmp_path):
    from figures import scenarios

    scenarios.main(out_dir=tmp_path, scenarios=("stop",))
    _check_png(tmp_path / "scenario_stop.png")
    rows = list(csv.DictReader((tmp_path / "table_scenario_stop.csv").open()))
    assert {r["formulation"] for r in rows} == {"nlp", "qp", "lp"}
    for r in rows:
        assert math.isinf(float(r["travel_time_s"]))  # the plan stops in front of the static obstacle
        assert float(r["stops_at_s"]) > 0
        assert "solve_time_ms" not in r  # machine-dependent: in the untracked timing table only
        assert r["safe"] == "yes"
    lp = next(r for r in rows if r["formulation"] == "lp")
    assert float(lp["max_abs_jerk"]) <= 0.8 + 1e-6
    assert "inf (stops)" in (tmp_path / "table_scenario_stop.md").read_text()


def test_make_all_lists_every_script():
    """Every script of the figures package (a public module beside make_all) is run by ``make figures``."""
    import pkgutil

    import figures
    from figures import make_all

    scripts = {m.name for m in pkgutil.iter_modules(figures.__path__) if not m.name.startswith("_")} - {"make_all"}
    assert set(make_all.SCRIPTS) == scripts
    assert len(make_all.SCRIPTS) == len(scripts)  # each once


def test_make_all_runs_a_script_into_a_folder(tmp_path, capsys):
    from figures import make_all

    written = make_all.make_all(out_dir=tmp_path, scripts=("fig1_velocity_limit_filter",))
    assert sorted(p.name for p in written) == ["fig1_velocity_limit_filter.pdf", "fig1_velocity_limit_filter.png"]
    _check_png(tmp_path / "fig1_velocity_limit_filter.png")
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 2 and all(line.startswith("wrote ") for line in out), out


def test_make_all_stops_at_a_failing_script(monkeypatch, capsys):
    """A script that raises: exit status 1, the script named, and the scripts after it not run."""
    from figures import fig1_velocity_limit_filter, fig2_jerk_filter, make_all

    ran = []

    def boom(out_dir=None):
        raise RuntimeError("no display")

    monkeypatch.setattr(fig1_velocity_limit_filter, "main", boom)
    monkeypatch.setattr(fig2_jerk_filter, "main", lambda out_dir=None: ran.append("fig2") or [])
    monkeypatch.setattr(make_all, "SCRIPTS", ("fig1_velocity_limit_filter", "fig2_jerk_filter"))
    assert make_all.main([]) == 1
    assert ran == []
    err = capsys.readouterr().err
    assert "figures: error: fig1_velocity_limit_filter failed: RuntimeError: no display" in err


def test_closed_loop_figure(tmp_path):
    from figures import closed_loop

    written = closed_loop.main(out_dir=tmp_path, scenarios={"stop": "onroad_stop"}, rate=5.0, horizon=30.0)
    assert {p.name for p in written} == {"closed_loop_stop.png", "closed_loop_stop.pdf"}
    _check_png(tmp_path / "closed_loop_stop.png")


def test_sweep_figure(tmp_path):
    from figures import sweep_summary

    written = sweep_summary.main(out_dir=tmp_path, scenarios=4, workers=0)
    assert {p.name for p in written} == {"sweep_summary.png", "sweep_summary.pdf"}
    _check_png(tmp_path / "sweep_summary.png")


def test_claims_table_has_a_verdict_per_claim(tmp_path):
    """The claims table is computed, not typed: each claim has a measured number and a verdict,
    and the safety and exact-jerk claims come out as measured elsewhere in the suite."""
    from figures import table_claims

    (path,) = table_claims.main(out_dir=tmp_path)
    rows = [line for line in path.read_text().splitlines() if line.startswith("| (") or line.startswith("| Fig")]
    assert len(rows) >= 7
    text = path.read_text()
    assert "| (a) the filtered LP satisfies the exact jerk limit (eq. 17) | yes, by construction |" in text
    assert "| confirmed |" in rows[0]
    assert "the safe model in 0" in text and "refuted for Algorithm 1 as written" in text
    assert "0 collisions" in text
