"""The speed targets (PASS/MISS with the measured figure) and the comparisons drawn from one run's rows.

Every function here reads the rows :func:`evaluation.bench.run` measured (dicts with the
columns :data:`evaluation.bench.runner.COLUMNS`) and measures nothing itself: the targets, the
SLP beside Ipopt, the ratios to the paper's baselines and banded_ipm beside its peers all
compare configurations *of the same run*.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from .cases import PEER_SOLVERS

#: The scenario the targets are measured on (unless a target says otherwise).
TARGET_SCENARIO = "normal"


def find(rows, **kw) -> dict[str, Any] | None:
    """The first row whose columns equal ``kw``."""
    for r in rows:
        if all(r.get(k) == v for k, v in kw.items()):
            return r
    return None


def _replan(r) -> bool:
    return "re-plan" in (r["note"] or "")


def best(rows, scenario, formulation, mode="cold", exclude=("gurobi", "nlopt_slsqp")) -> dict[str, Any] | None:
    """The fastest solved N = 300 row of ``formulation`` on ``scenario`` (baselines and re-plans excluded)."""
    cands = [r for r in rows if r["scenario"] == scenario and r["formulation"] == formulation and r["mode"] == mode
             and r["status"] == "solved" and not _replan(r) and r["solver"] not in exclude
             and r["median_ms"] is not None and r["n"] == 300]
    return min(cands, key=lambda r: r["median_ms"]) if cands else None


def rel(a, b) -> float | None:
    """``|a - b| / max(|b|, 1e-12)``, or ``None`` if either is missing."""
    if a is None or b is None:
        return None
    return abs(a - b) / max(abs(b), 1e-12)


def target_mode(rows) -> str:
    """The mode of the rows issue 14's targets read: ``"rounds"`` (the SLP, Ipopt and the filters
    timed together in interleaved rounds, :func:`evaluation.bench.runner.time_head_to_head`) where
    the run has them, else ``"cold"`` (each configuration timed on its own)."""
    return "rounds" if any(r["mode"] == "rounds" for r in rows) else "cold"


def _slp_pairs(rows):
    """``(slp_row, ipopt_row or None)`` per N = 300 built-in scenario with an SLP row (default
    solver), both of :func:`target_mode`."""
    from formulations import FORMULATIONS

    if "slp" not in FORMULATIONS:
        return []
    sname, mode = FORMULATIONS["slp"].default_solver, target_mode(rows)
    out = []
    for r in rows:
        if r["formulation"] != "slp" or r["solver"] != sname or r["n"] != 300 or r["mode"] != mode \
                or _replan(r) or r["scenario"].startswith("scaling"):
            continue
        ip = next((q for q in rows if q["scenario"] == r["scenario"] and q["formulation"] == "nlp"
                   and q["solver"] == "ipopt" and q["n"] == 300 and q["mode"] == mode and not _replan(q)), None)
        out.append((r, ip))
    return out


def slp_left_out(rows) -> list[str]:
    """The scenarios :func:`slp_vs_ipopt` leaves out, each with why (SLP or Ipopt not solved)."""
    out = []
    for r, ip in _slp_pairs(rows):
        if r["status"] != "solved" or r["objective"] is None:
            out.append(f"{r['scenario']} (slp {r['status']})")
        elif not ip or ip["status"] != "solved" or not ip["median_ms"]:
            out.append(f"{r['scenario']} (ipopt {ip['status'] if ip else 'no row'})")
    return out


def slp_vs_ipopt(rows) -> list[dict[str, Any]]:
    """Per N = 300 built-in scenario where both solved: the SLP (its default solver) beside Ipopt,
    from the same run: medians, speed-up, relative objective gap ``(slp - ipopt) / |ipopt|``
    (negative: the SLP is better), iterations and the SLP's exact jerk violation."""
    out = []
    for r, ip in _slp_pairs(rows):
        if r["status"] != "solved" or r["objective"] is None or not ip or ip["status"] != "solved" \
                or not ip["median_ms"]:
            continue
        out.append({"scenario": r["scenario"], "slp_ms": r["median_ms"], "ipopt_ms": ip["median_ms"],
                    "speed-up": ip["median_ms"] / r["median_ms"], "iterations": r["iterations"],
                    "gap": (r["objective"] - ip["objective"]) / max(abs(ip["objective"]), 1e-12),
                    "max_jerk_violation": r["max_jerk_violation"] or 0.0})
    return out


def _how(mode: str, row) -> str:
    """How a target's rows were timed, for its detail."""
    runs = row.get("runs")
    if mode == "rounds":
        return f"{runs} interleaved rounds" if runs else "interleaved rounds"
    return f"timed alone, {runs} runs" if runs else "timed alone"


def check(name: str, value: float | None, limit: float, unit: str = "ms", cmp: str = "<=",
          detail: str = "") -> dict[str, Any]:
    """One target's row: ``value cmp limit`` (``cmp`` one of ``<=``, ``<``, ``>=``) is PASS, else
    MISS; a missing or non-finite ``value`` is ``not measured`` and MISS."""
    if value is None or not math.isfinite(value):
        return {"target": name, "measured": "not measured", "limit": f"{cmp} {limit:g} {unit}",
                "result": "MISS", "detail": detail or "no measurement"}
    ok = value <= limit if cmp == "<=" else (value < limit if cmp == "<" else value >= limit)
    return {"target": name, "measured": f"{value:.4g} {unit}", "limit": f"{cmp} {limit:g} {unit}",
            "result": "PASS" if ok else "MISS", "detail": detail}


def _speed_targets(rows, sc: str) -> list[dict[str, Any]]:
    """LP, LP / Gurobi, QP, Ipopt and SLSQP / Ipopt on ``sc``."""
    out = []
    lp = best(rows, sc, "lp")
    out.append(check("LP filters + solve (best solver)", lp and lp["median_ms"], 1.0,
                     detail=lp and f"{lp['solver']}" or ""))
    g = find(rows, scenario=sc, formulation="lp", solver="gurobi", mode="cold")
    if lp and g and g["status"] == "solved":
        out.append(check("LP / Gurobi on the identical LP", lp["median_ms"] / g["median_ms"], 1 / 3, unit="x",
                         detail=f"{lp['median_ms']:.3g} ms vs Gurobi {g['median_ms']:.3g} ms"))
    else:
        out.append(check("LP / Gurobi on the identical LP", None, 1 / 3, unit="x",
                         detail=f"Gurobi: {g['status'] if g else 'no row'} {g and g.get('note') or ''}"))
    qp = best(rows, sc, "qp")
    out.append(check("QP filters + solve (best solver)", qp and qp["median_ms"], 1.5, detail=qp and qp["solver"] or ""))
    # Ipopt as issue 14's targets time it (interleaved rounds, where the run has them: the same
    # configuration, timed with the SLP it is compared with)
    ip = find(rows, scenario=sc, formulation="nlp", solver="ipopt", mode=target_mode(rows))
    ok_ip = bool(ip and ip["status"] == "solved")
    # Ipopt not solved: "not measured", a MISS (never a PASS at a measured 0 ms)
    out.append(check("NLP Ipopt", ip["median_ms"] if ok_ip else None, 30.0,
                     detail=_how(target_mode(rows), ip) if ok_ip else ""))
    sl = find(rows, scenario=sc, formulation="nlp", solver="nlopt_slsqp")
    # a ratio only of two solved runs: a failed or killed SLSQP run's time is not SLSQP's time to solve
    if ok_ip and sl and sl["status"] == "solved" and sl["median_ms"] is not None:
        out.append(check("NLOPT SLSQP / Ipopt", sl["median_ms"] / ip["median_ms"], 100, unit="x", cmp=">=",
                         detail=f"SLSQP {sl['median_ms']:.4g} ms ({sl['status']}) vs Ipopt {ip['median_ms']:.3g} ms"))
    else:
        out.append(check("NLOPT SLSQP / Ipopt", None, 100, unit="x", cmp=">=",
                         detail=f"SLSQP: {sl['status'] if sl else 'no row'} {sl and sl.get('note') or ''}".strip()
                         if ok_ip else f"Ipopt: {ip['status'] if ip else 'no row'}"))
    return out


def _slp_targets(rows) -> list[dict[str, Any]]:
    """Issue 14: the exact problem at LP speed, measured beside Ipopt in this run."""
    cmp = slp_vs_ipopt(rows)
    left = slp_left_out(rows)
    # a scenario the SLP did not solve is no speed figure, but it is named: a median over the
    # rest must not read as a median over all
    note = f"; left out: {', '.join(left)}" if left else ""
    if not cmp:
        return [check("SLP filters + solve, median over the N = 300 built-ins", None, 2.0,
                      detail="slp or ipopt not solved" + note)]
    med = float(np.median([c["slp_ms"] for c in cmp]))
    note = f" ({_how(target_mode(rows), _slp_pairs(rows)[0][0])})" + note
    slow = min(cmp, key=lambda c: c["speed-up"])
    far = max(cmp, key=lambda c: c["gap"])
    bad = max(cmp, key=lambda c: c["max_jerk_violation"])
    return [
        check("SLP filters + solve, median over the N = 300 built-ins", med, 2.0,
              detail=", ".join(f"{c['scenario']} {c['slp_ms']:.3g}" for c in cmp) + note),
        check("Ipopt / SLP on the same problem (smallest)", slow["speed-up"], 10.0, unit="x", cmp=">=",
              detail=f"{slow['scenario']}: Ipopt {slow['ipopt_ms']:.3g} ms vs SLP {slow['slp_ms']:.3g} ms; median "
                     f"{float(np.median([c['speed-up'] for c in cmp])):.3g}x"),
        check("SLP objective above Ipopt's (largest)", 100 * far["gap"], 0.1, unit="%",
              detail=f"on {far['scenario']} (negative: SLP better)"),
        check("SLP exact jerk violation (largest)", bad["max_jerk_violation"], 1e-9, unit="m/s^3",
              detail=f"on {bad['scenario']}"),
    ]


def _growth_targets(exponents: dict[tuple[str, str, str], float], rows=()) -> list[dict[str, Any]]:
    """Per family x formulation: met with the solver that grows slowest; all are listed, and so
    are the series that have no exponent (not solved at some N: which status at which N).
    A formulation timed on a family with no complete series is ``not measured``, a MISS."""
    out = []
    timed = {(r["scenario"][len("scaling_"):], r["formulation"]) for r in rows if r["scenario"].startswith("scaling_")}
    for family, fname in sorted(timed | {(f, n) for f, n, _ in exponents}):
        per_solver = {s: k for (f, n, s), k in exponents.items() if (f, n) == (family, fname)}
        broken = {}
        for r in rows:
            if r["scenario"] == f"scaling_{family}" and r["formulation"] == fname and r["status"] != "solved":
                broken.setdefault(r["solver"], []).append(f"{r['status']} at N = {r['n']}")
        detail = ", ".join([f"{s} {k:.2f}" for s, k in sorted(per_solver.items())]
                           + [f"{s} none ({'; '.join(w)})" for s, w in sorted(broken.items()) if s not in per_solver])
        k = min(per_solver.values()) if per_solver else None
        out.append(check(f"growth exponent {fname}, {family}", k, 1.2, unit="", detail=detail))
    return out


def _warm_target(rows) -> dict[str, Any]:
    """Per warm-starting solver its worst scenario; the target is met with the best solver."""
    worst_warm: dict[str, dict] = {}
    unsolved: dict[str, list[str]] = {}
    for r in rows:
        if r["mode"] == "warm" and r["formulation"] == "lp" and r["status"] != "solved":
            unsolved.setdefault(r["solver"], []).append(f"{r['scenario']} {r['status']}")
    for r in rows:
        # a solver's "worst scenario" only counts if it solved them all: the worst is then a bound
        if r["mode"] == "warm" and r["formulation"] == "lp" and r["status"] == "solved" and r["solver"] not in unsolved:
            if r["solver"] not in worst_warm or r["median_ms"] > worst_warm[r["solver"]]["median_ms"]:
                worst_warm[r["solver"]] = r
    wr = min(worst_warm.values(), key=lambda r: r["median_ms"]) if worst_warm else None
    others = ", ".join([f"{s} {r['median_ms']:.3g} ms on {r['scenario']}" for s, r in sorted(worst_warm.items())]
                       + [f"{s} not solved on {', '.join(w)}" for s, w in sorted(unsolved.items())])
    return check("warm LP re-solve (worst scenario)", wr and wr["median_ms"], 0.3,
                 detail=f"{wr['solver']} on {wr['scenario']} (worst per solver: {others})" if wr else others)


def targets(rows, exponents: dict[tuple[str, str, str], float]) -> list[dict[str, Any]]:
    """Every target's row (:func:`check`), in the report's order.

    Parameters
    ----------
    rows : list of dict
        The run's results rows.
    exponents : dict
        ``(family, formulation, solver) -> k`` of ``median_ms ~ N^k`` fitted on the scaling
        rows (:func:`evaluation.bench.report.scaling_figure`).
    """
    out = _speed_targets(rows, TARGET_SCENARIO) + _slp_targets(rows)
    mode = target_mode(rows)
    fl = [r for r in rows if r["formulation"] == "filters" and r["n"] == 300 and r["mode"] == mode
          and r["median_ms"] is not None]
    worst = max(fl, key=lambda r: r["median_ms"]) if fl else None
    out.append(check("filters (obstacle + jerk), worst scenario", worst and worst["median_ms"], 0.1,
                     detail=worst and f"on {worst['scenario']} ({_how(mode, worst)})" or ""))
    out += _growth_targets(exponents, rows)
    out.append(_warm_target(rows))
    builds = [r for r in rows if r["n"] == 300 and r["build_ms"] is not None and r["status"] == "solved"
              and not r["scenario"].startswith("scaling")]  # compiled once: the first scenario pays
    wb = max(builds, key=lambda r: r["build_ms"]) if builds else None
    out.append(check("first build at N = 300 (worst formulation x solver)", wb and wb["build_ms"] / 1e3, 0.5,
                     unit="s", cmp="<", detail=wb and f"{wb['formulation']} [{wb['solver']}]" or ""))
    return out


def baseline_ratios(rows) -> list[dict[str, Any]]:
    """Each solved N = 300 cold row beside the paper's baseline on the same problem (Gurobi for
    the LP and QP, NLOPT SLSQP for the NLP): both medians, speed-up, relative objective difference."""
    out = []
    for r in rows:
        if r["n"] != 300 or r["mode"] != "cold" or r["status"] != "solved" or r["median_ms"] is None or _replan(r):
            continue
        ref = "gurobi" if r["formulation"] in ("lp", "qp") else ("nlopt_slsqp" if r["formulation"] == "nlp" else None)
        if not ref or r["solver"] == ref:
            continue
        b = find(rows, scenario=r["scenario"], n=300, formulation=r["formulation"], solver=ref, mode="cold")
        if b and b["status"] == "solved" and b["median_ms"]:
            out.append({"scenario": r["scenario"], "formulation": r["formulation"], "solver": r["solver"],
                        "median_ms": r["median_ms"], "baseline": ref, "baseline_ms": b["median_ms"],
                        "speed-up": b["median_ms"] / r["median_ms"],
                        "objective rel. diff": rel(r["objective"], b["objective"])})
    return out


def baselines_left_out(rows) -> list[dict[str, Any]]:
    """Why the ratio table has no row for a formulation on a scenario: the baseline's row is
    not ``solved`` (not installed, skipped, failed, timed out), grouped by what it said."""
    groups: dict[tuple, list[str]] = {}
    for b in rows:
        if b["solver"] in ("gurobi", "nlopt_slsqp") and b["n"] == 300 and b["status"] != "solved":
            why = b["note"] or ""
            groups.setdefault((b["formulation"], b["solver"], b["status"], why), []).append(b["scenario"])
    return [{"formulation": f, "baseline": s, "status": st, "scenarios": ", ".join(sc), "why": why}
            for (f, s, st, why), sc in groups.items()]


def peer_rows(rows, peers: Sequence[str] = PEER_SOLVERS) -> list[dict[str, Any]]:
    """banded_ipm against the peers, LP and QP, N = 300, same run: medians, ratio, objective."""
    out = []
    for r in rows:
        if r["n"] != 300 or r["mode"] != "cold" or r["formulation"] not in ("lp", "qp") \
                or r["solver"] not in peers or _replan(r) or r["scenario"].startswith("scaling_"):
            continue
        ref = find(rows, scenario=r["scenario"], n=300, formulation=r["formulation"], solver="banded_ipm", mode="cold")
        if ref is None or ref["status"] != "solved" or ref["median_ms"] is None:
            continue
        ok = r["status"] == "solved" and r["median_ms"] is not None
        out.append({"scenario": r["scenario"], "formulation": r["formulation"], "peer": r["solver"],
                    "status": r["status"], "peer_ms": r["median_ms"] if ok else None,
                    "banded_ipm_ms": ref["median_ms"],
                    "peer / banded_ipm": r["median_ms"] / ref["median_ms"] if ok else None,
                    "objective rel. diff": rel(r["objective"], ref["objective"]) if ok else None})
    return out
