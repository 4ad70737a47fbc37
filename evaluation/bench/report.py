"""The benchmark's outputs beside the CSV: the Markdown report, the scaling figure, machine and versions."""

from __future__ import annotations

import os
import platform
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..report import markdown_table
from .targets import baseline_ratios, baselines_left_out, peer_rows, slp_vs_ipopt, targets

NOT_INSTALLED = "not installed"
#: How to get the paper's baselines (Gurobi with its size-limited pip licence, NLOPT); make bench runs it.
BASELINES_HINT = "pip install -e '.[baselines]' (gurobipy, nlopt; make bench installs them)"


# ----------------------------------------------------------------------------- scaling
def fit_exponent(ns, ts) -> float:
    r"""The least-squares slope ``k`` of ``log t = k log N + c`` over the finite positive times
    (``nan`` with fewer than two)."""
    ns, ts = np.asarray(ns, float), np.asarray(ts, float)
    ok = np.isfinite(ts) & (ts > 0)
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(ns[ok]), np.log(ts[ok]), 1)[0])


def scaling_figure(rows, path: Path) -> dict[tuple[str, str, str], float]:
    """Draw the two scaling families' medians against N (log-log) into ``path``.

    Returns ``(family, formulation, solver) -> k`` (:func:`fit_exponent`) for every series
    solved at all its sizes; a series that failed at some N is drawn dashed, with those N
    in its label, and gets no exponent (one over the sizes it solved would flatter it).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from problems.files import atomic_write

    exps: dict[tuple[str, str, str], float] = {}
    fig, axes = plt.subplots(1, 2, figsize=(12, 6.2), sharey=True)
    # one colour and marker per formulation x solver, the same in both panels (tab10 alone
    # repeated its colours past ten series: lp [piqp] and qp_linf [highs] looked alike)
    pairs = list(dict.fromkeys((r["formulation"], r["solver"]) for r in rows if r["scenario"].startswith("scaling_")))
    colour = {pair: plt.cm.tab20(i % 20) for i, pair in enumerate(pairs)}
    marker = {pair: "osD^vP<X>*"[i % 10] for i, pair in enumerate(pairs)}
    for ax, family in zip(axes, ("fixed_road", "fixed_ds")):
        sc = [r for r in rows if r["scenario"] == f"scaling_{family}"]
        for fname, sname in dict.fromkeys((r["formulation"], r["solver"]) for r in sc):
            series = [r for r in sc if r["formulation"] == fname and r["solver"] == sname]
            rs = sorted((r for r in series if r["status"] == "solved"), key=lambda r: r["n"])
            if not rs:
                continue
            ns, ts = [r["n"] for r in rs], [r["median_ms"] for r in rs]
            k = fit_exponent(ns, ts)
            failed: dict[str, list[int]] = {}
            for r in sorted(series, key=lambda r: r["n"]):
                if r["status"] != "solved":
                    failed.setdefault(r["status"], []).append(r["n"])
            style = dict(color=colour[(fname, sname)], marker=marker[(fname, sname)], markersize=5)
            if failed:
                ax.loglog(ns, ts, "--", alpha=0.6, **style, label=f"{fname} [{sname}]: " + "; ".join(
                    f"{st} at N = {', '.join(map(str, n))}" for st, n in failed.items()))
                continue
            exps[(family, fname, sname)] = k
            ax.loglog(ns, ts, "-", **style, label=f"{fname} [{sname}]: N^{k:.2f}")
        ax.set_title("fixed 30 m road, ds shrinking" if family == "fixed_road" else "fixed ds = 0.1 m, road growing")
        ax.set_xlabel("grid points N")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2, fontsize=7.5, frameon=False)
    axes[0].set_ylabel("filters + solve, median ms")
    fig.tight_layout(w_pad=3.0)
    # bbox "tight": the legends below the panels are part of the image, never cut at its edge
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=120, format="png", bbox_inches="tight"))
    plt.close(fig)
    return exps


# ----------------------------------------------------------------------------- machine
def versions(has: dict[str, bool]) -> dict[str, str]:
    """Python, CasADi, NumPy, SciPy and the installed versions of highspy, gurobipy, nlopt, jerkplan."""
    import casadi
    import scipy
    from importlib.metadata import PackageNotFoundError, version

    v = {"python": platform.python_version(), "casadi": casadi.__version__, "numpy": np.__version__,
         "scipy": scipy.__version__}
    for pkg in ("highspy", "gurobipy", "nlopt", "jerkplan"):
        try:
            v[pkg] = version(pkg)
        except PackageNotFoundError:
            v[pkg] = NOT_INSTALLED
    return v


def machine() -> str:
    """CPU model, logical cores, OS and kernel."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} logical cores, {platform.system()} {platform.release()}"


# ----------------------------------------------------------------------------- Markdown
def _not_replan_n300(rows):
    return [r for r in rows if r["n"] == 300 and r["mode"] == "cold" and not r["scenario"].startswith("scaling")
            and "re-plan" not in (r["note"] or "")]


def _oracle_section(oracle_rows, excess_rows) -> list[str]:
    lines = ["## Oracles (`evaluation/oracles.py`): time-optimal references, obstacles ignored", "",
             "Ruckig (jerk-limited, constant limits) and TOPP-RA (no jerk limits) are lower bounds on every "
             "plan's travel time (Ruckig on the jerk-limited ones); COPP's TOPP3-LP is a peer.", "",
             markdown_table(list(oracle_rows), ["scenario", "oracle", "kind", "status", "travel_time_s",
                                                "solve_ms", "note"]), "",
             "Each formulation's travel time (default solver, one untimed solve) over each oracle's, "
             "relative (empty: the plan rests for good, was not solved, or, for Ruckig, leaves the exact "
             "jerk limit: the QPs have no jerk row):", ""]
    onames = list(dict.fromkeys(o["oracle"] for o in oracle_rows))
    return lines + [markdown_table(list(excess_rows), ["scenario", "formulation", "status", "travel_time_s",
                                                       "max_jerk_violation", *[f"vs {o}" for o in onames]]), ""]


def _load(x) -> str:
    return "unknown" if not x else " / ".join(f"{v:.2f}" for v in x)


def timed_out(rows) -> list[dict[str, Any]]:
    """The rows whose single call was killed at the hard limit."""
    return [r for r in rows if r["status"] == "timeout"]


def capped(rows) -> list[dict[str, Any]]:
    """The rows the case budget left with fewer timed runs than planned (their note says so)."""
    return [r for r in rows if any(x.startswith("capped") for x in (r["note"] or "").split("; "))]


def run_lines(info: dict[str, Any] | None, rows=()) -> list[str]:
    """The run's own conditions: wall time, the machine's load (1 / 5 / 15 min averages at the
    start and the end, the 1-min range after each task), the caps and how many rows they cut."""
    if not info:
        return []
    fmt = lambda v: "none" if v is None else f"{v:g} s"  # noqa: E731
    wall = info.get("wall_s")
    lr = info.get("load_1min_range")
    cores = info.get("cores")
    lines = [f"- Wall time of the run: {wall / 60:.1f} min ({wall:.0f} s)" if wall is not None else
             "- Wall time of the run: not measured",
             f"- Machine load (1 / 5 / 15 min averages; {cores} logical cores): start {_load(info.get('load_start'))}, "
             f"end {_load(info.get('load_end'))}"
             + (f"; 1-min average after each task {lr[0]:.2f}-{lr[1]:.2f}" if lr else "")
             + (" (a load above the core count means other processes shared the cores: times are inflated)"
                if lr and cores and lr[1] > cores else ""),
             f"- Caps: case budget {fmt(info.get('case_budget_s'))} per configuration (`--case-budget`), hard limit "
             f"{fmt(info.get('solve_limit_s'))} per call (`--solve-limit`"
             + (f"; the scaling families {fmt(info['scaling_limit_s'])}" if "scaling_limit_s" in info else "")
             + f"; the first call of each configuration runs "
             f"in a child process killed there); {len(timed_out(rows))} rows timed out, {len(capped(rows))} rows have "
             f"fewer timed runs than planned (their `runs` and `note` say so; section \"Rows cut by the caps\")"]
    slow = info.get("slowest_tasks") or []
    if slow:
        lines.append("- Slowest tasks: " + ", ".join(f"{label} {t:.0f} s" for label, t in slow))
    return lines


def _cut_rows(rows) -> list[str]:
    cut = [*timed_out(rows), *capped(rows)]
    if not cut:
        return []
    return ["## Rows cut by the caps (timeouts: no time; capped: fewer runs, `runs` says how many)", "",
            markdown_table(cut, ["scenario", "n", "formulation", "solver", "mode", "status", "median_ms", "runs",
                                 "note"]), ""]


def report_markdown(rows, exponents, has, quick: bool, runs: int, breakdown: Sequence[dict[str, Any]] = (),
                    oracle_rows: Sequence[dict[str, Any]] = (), excess_rows: Sequence[dict[str, Any]] = (),
                    run_info: dict[str, Any] | None = None) -> str:
    """The report's text: machine, load, wall time and caps, versions, targets, where the time
    goes, SLP beside Ipopt, ratios to the baselines, peers, oracles, all configurations at
    N = 300, re-plans, scaling, and the rows the caps cut."""
    lines = ["# jerkplan benchmark", ""]
    if quick:
        lines += ["**Quick run** (`--quick`): one scenario, few runs, N <= 1000; not the full benchmark.", ""]
    lines += [f"- Machine: {machine()}", f"- Timed runs per configuration: up to {runs} after one warm-up "
              "(fewer for slow configurations, within a time budget); medians in ms of filters + solve.",
              *run_lines(run_info, rows), ""]
    lines += ["## Versions", "", markdown_table([{"package": k, "version": v} for k, v in versions(has).items()],
                                                 ["package", "version"]), ""]
    lines += ["## Targets (medians, N = 300, scenario `normal` unless noted)", "",
              markdown_table(targets(rows, exponents), ["target", "measured", "limit", "result", "detail"]), ""]
    if breakdown:
        lines += ["## Where the time goes (scenario `normal`, N = 300, medians of this run)", "",
                  markdown_table(list(breakdown), ["formulation", "part", "median_ms", "note"]), ""]
    rounds = [r for r in rows if r["mode"] == "rounds"]
    if rounds:
        lines += ["## Issue 14's configurations side by side (interleaved rounds; the targets read these rows)", "",
                  "The filters, the SLP and Ipopt on every built-in, timed together: each round runs every "
                  "configuration once (`timing.time_rounds`), so the machine's noise, which comes in bursts of "
                  "seconds on this VM, falls on all of them alike, and the SLP and Ipopt on one scenario are timed "
                  "under the same conditions. The same configurations timed each on its own are in the table of "
                  "all configurations below (mode `cold`).", "",
                  markdown_table(rounds, ["scenario", "formulation", "solver", "status", "median_ms", "min_ms",
                                          "max_ms", "runs", "objective", "max_jerk_violation", "note"]), ""]
    cmp = slp_vs_ipopt(rows)
    if cmp:
        lines += ["## SLP beside Ipopt (issue 14: the exact problem by sequential conservative LPs; same run)", "",
                  markdown_table(cmp, ["scenario", "slp_ms", "ipopt_ms", "speed-up", "iterations", "gap",
                                       "max_jerk_violation"]), "",
                  "`gap`: (SLP - Ipopt) / |Ipopt| of the objective; `iterations`: LPs after the filtered LP; "
                  + ("times from the interleaved rounds above." if rounds else "each timed on its own."), ""]
    ratio_rows = baseline_ratios(rows)
    lines += ["## Ratios to the paper's baselines (same run)", "",
              markdown_table(ratio_rows, ["scenario", "formulation", "solver", "median_ms", "baseline", "baseline_ms",
                                          "speed-up", "objective rel. diff"]) if ratio_rows
              else f"No baseline measured (not installed, or failed): {BASELINES_HINT}.\n", ""]
    left = baselines_left_out(rows)
    if left:  # a ratio that is missing says why, here rather than by its absence
        lines += ["No ratio where the baseline did not solve:", "",
                  markdown_table(left, ["formulation", "baseline", "status", "scenarios", "why"]), ""]
    peers = peer_rows(rows)
    lines += ["## Solver peers: banded_ipm against HPIPM, FATROP, ProxQP, PIQP, HiGHS, OSQP (N = 300, same run)", "",
              "Medians of filters + solve; `peer / banded_ipm` > 1 means banded_ipm is faster. HPIPM and FATROP "
              "solve the stage-wise form (`formulations/stagewise.py`), ProxQP and the rest the formulation's own.", "",
              markdown_table(peers, ["scenario", "formulation", "peer", "status", "peer_ms", "banded_ipm_ms",
                                     "peer / banded_ipm", "objective rel. diff"]) if peers
              else "No peer measured (banded_ipm or the peers unavailable).\n", ""]
    if oracle_rows:
        lines += _oracle_section(oracle_rows, excess_rows)
    cols = ["scenario", "formulation", "solver", "status", "median_ms", "min_ms", "max_ms", "runs", "build_ms",
            "call_ms", "objective", "travel_time_s", "max_v_violation", "max_a_violation", "max_jerk_violation",
            "min_gap_m", "note"]
    lines += ["## All formulations x solvers at N = 300", "",
              "Every plan measured on the exact model (speed over the problem's own limit in m/s, acceleration in "
              "m/s^2, jerk in m/s^3, smallest obstacle gap in m); `solved` has passed jerkplan's verdict on the "
              "limits its formulation imposes (the QPs impose no jerk limit), the baselines' `solved` the same "
              "checks (`runner.baseline_verdict`). `runs`: the timed runs the medians are of.", "",
              markdown_table(_not_replan_n300(rows), cols), ""]
    rh = [r for r in rows if "re-plan" in (r["note"] or "") or r["mode"] == "warm"]
    lines += ["## Receding horizon: re-solve after a small change of v0, a0 and the limits", "",
              markdown_table(rh, ["scenario", "formulation", "solver", "mode", "status", "median_ms", "min_ms",
                                  "iterations", "objective", "note"]), ""]
    sc = [r for r in rows if r["scenario"].startswith("scaling")]
    lines += ["## Scaling (figure: `bench_scaling.png`)", "",
              markdown_table(sc, ["scenario", "n", "formulation", "solver", "status", "median_ms", "runs",
                                  "iterations", "build_ms", "max_v_violation", "max_a_violation",
                                  "max_jerk_violation", "note"]), "",
              markdown_table([{"family": f, "formulation": k, "solver": s, "exponent": e}
                              for (f, k, s), e in sorted(exponents.items())],
                             ["family", "formulation", "solver", "exponent"]), ""]
    lines += _cut_rows(rows)
    return "\n".join(lines) + "\n"


def write_report(rows, path: Path, exponents, has, quick: bool, runs: int, **sections) -> Path:
    """:func:`report_markdown` written (atomically) to ``path``."""
    from problems.files import atomic_write_text

    return atomic_write_text(path, report_markdown(rows, exponents, has, quick, runs, **sections))

