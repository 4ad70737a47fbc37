"""What the paper claims, and what we measured: ``table_claims.md`` (``make figures``).

One row per claim of Shimizu et al. (ICRA 2022): the paper's number, jerkplan's number on the
same scenarios and grid (N = 300 unless the row says), the command that measures it again and a
verdict. Every number is computed here, in this run; none is typed. The table is tracked, so it
holds no machine-dependent figure: the speed claim is stated as the order of the solvers in
the same run and the order of magnitude of their ratio (the medians themselves go to the
untracked ``table_timing.md``).
"""

from __future__ import annotations

import math
import statistics
from pathlib import Path

from evaluation.authors import authors_objective, authors_travel_time, solve_as_authors
from formulations import solve
from problems.files import atomic_write_text
from problems.problem import Obstacle, Problem
from problems.scenario import builtin_scenarios, load_scenario

from ._common import out_path, run

#: The built-ins with the paper's N = 300 grid (the on-road scenarios are longer).
PAPER_GRID = ("normal", "accelerate", "stop", "wait", "zero_maximum", "paper")
ONROAD = ("onroad_stop", "onroad_follow", "onroad_cutin")
PAPER_MS = {"lp": 5.10, "qp": 7.21, "nlp": 3463.0}


def _readme_example() -> Problem:
    return Problem.uniform(0.1, 300, v_max=5.0, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8, v0=0.5,
                           obstacles=(Obstacle(s_in=8.0, t_in=2.0, t_out=7.0, v=2.0),))


def _their_nlp(problem):
    """Their committed NLP profile ``(b, a)`` from ``../shared/authors`` (beside the repository)."""
    import csv

    path = Path(__file__).resolve().parents[2] / "shared" / "authors" / "normal_optimization_result.csv"
    rows = list(csv.DictReader(path.open()))
    v = [float(r["nc_velocity"]) for r in rows]
    return [x * x for x in v], [float(r["nc_acceleration"]) for r in rows]


def _pct(x: float) -> str:
    return f"{100.0 * x:.1f} %"


def _median_ms(problem, formulation, runs=5) -> float:
    solve(problem, formulation)  # warm: compiled once per grid size
    return 1e3 * statistics.median(solve(problem, formulation).total_time for _ in range(runs))


#: The closed loop of the quick table (a notebook): notebook 04's 5 Hz over a 30 m horizon
QUICK_LOOP = {"rate": 5.0, "horizon": 30.0}


def claims(quick: bool = False) -> list[dict[str, str]]:
    """The rows of the table: claim, paper, measured, how, verdict.

    ``quick=True`` (for the notebooks, about a minute less): the speed claim from the median of
    3 runs instead of 5, and the closed loop at 5 Hz over a 30 m horizon instead of 10 Hz over
    the whole scenario (the row says so); every other row is the full table's.
    """
    rows: list[dict[str, str]] = []
    names = [n for n in sorted(builtin_scenarios()) if n in PAPER_GRID + ONROAD]
    res = {n: {f: solve(load_scenario(n), f) for f in ("lp", "qp", "nlp")} for n in names}

    # (a) the LP's plan satisfies the exact jerk limit
    viol = max(res[n]["lp"].metrics.max_jerk_violation for n in names)
    solved = sum(res[n]["lp"].solved for n in names)
    rows.append(dict(
        claim="(a) the filtered LP satisfies the exact jerk limit (eq. 17)",
        paper="yes, by construction",
        measured=f"largest exact-jerk violation {viol:.1e} m/s^3 over {len(names)} built-ins ({solved} solved)",
        how="`jerkplan compare NAME --out DIR` (max_jerk_violation); tests/test_properties.py",
        verdict="confirmed" if viol <= 1e-6 else "refuted"))

    # (b) the LP is close to the exact optimum (the filtered NLP: the same obstacle handling)
    gaps, dts = [], []
    for n in names:
        lp, nlp = res[n]["lp"], res[n]["nlp"]
        if lp.solved and nlp.solved:
            gaps.append((lp.objective - nlp.objective) / abs(nlp.objective))
            if math.isfinite(lp.metrics.travel_time_s) and math.isfinite(nlp.metrics.travel_time_s):
                dts.append(lp.metrics.travel_time_s / nlp.metrics.travel_time_s - 1.0)
    rows.append(dict(
        claim="(b) the LP's plan is close to the exact NLP's optimum",
        paper="near-optimal (Fig. 4)",
        measured=(f"objective (-sum b) {_pct(min(gaps))} to {_pct(max(gaps))} above the NLP's on {len(gaps)} "
                  f"built-ins; travel time {_pct(min(dts))} to {_pct(max(dts))} longer ({len(dts)} that arrive)"),
        how="`jerkplan compare NAME --out DIR` (objective, travel_time_s)",
        verdict=f"holds within {_pct(max(gaps))} of the objective"))

    # (b') ... but the filter's obstacle handling costs more than the LP's linearisation
    ex = _readme_example()
    nlp_f, nlp_t = solve(ex, "nlp"), solve(ex, "nlp_time")
    if nlp_f.solved and nlp_t.solved:
        rows.append(dict(
            claim="(b') the velocity-limit filter keeps the plan close to optimal around obstacles",
            paper="not measured",
            measured=(f"README example (a cut-in at 8 m, 2-7 s): filtered NLP {nlp_f.metrics.travel_time_s:.2f} s, "
                      f"objective {nlp_f.objective:.0f}; exact time windows (`nlp_time`, branch "
                      f"{'/'.join(nlp_t.extras.get('branches', ()))}) {nlp_t.metrics.travel_time_s:.2f} s, "
                      f"{nlp_t.objective:.0f}"),
            how="`jerkplan solve SCENARIO -f nlp_time` against `-f nlp`",
            verdict=("refuted here: the filter gives up "
                     f"{_pct((nlp_f.objective - nlp_t.objective) / abs(nlp_t.objective))} of the objective")))

    # (c) LP faster than QP faster than NLP
    runs = 3 if quick else 5
    times = {n: {f: _median_ms(load_scenario(n), f, runs) for f in ("lp", "qp", "nlp")} for n in PAPER_GRID}
    lp_qp = sum(t["lp"] < t["qp"] for t in times.values())
    qp_nlp = sum(t["qp"] < t["nlp"] for t in times.values())
    ratio = statistics.median(t["nlp"] / t["lp"] for t in times.values())
    rows.append(dict(
        claim="(c) LP faster than QP faster than NLP (Table I)",
        paper=f"LP {PAPER_MS['lp']} ms, QP {PAPER_MS['qp']} ms, NLP {PAPER_MS['nlp']:.0f} ms (NLP/LP = 679)",
        measured=(f"LP < QP on {lp_qp}/{len(times)}, QP < NLP on {qp_nlp}/{len(times)} scenarios (same run, default "
                  f"solvers); NLP/LP of order 10^{math.floor(math.log10(ratio))} with Ipopt and exact derivatives"),
        how="`make figures` (table_timing.md, untracked), `make bench` (report.md)",
        verdict=("order confirmed; the NLP's cost refuted: Ipopt solves the exact problem in tens of ms, not seconds"
                 if lp_qp == qp_nlp == len(times) and ratio < 100 else "see table_timing.md")))

    # (e) the premise: the exact problem is too slow, so approximate it (issue 14: `slp`)
    slp = {n: solve(load_scenario(n), "slp") for n in names}
    pairs = [(n, slp[n], res[n]["nlp"]) for n in names if slp[n].solved and res[n]["nlp"].solved]
    if pairs:
        from problems.metrics import measure
        from formulations.lp import accel_of_b

        sgaps = [(s.objective - q.objective) / abs(q.objective) for _, s, q in pairs]
        worst_it = 0.0  # every iterate of the sequence, measured on the exact model
        for n, s, _ in pairs:
            p = load_scenario(n)
            for b in s.extras["iterates_b"]:
                a = accel_of_b(p, b)
                a[0] = p.a0
                worst_it = max(worst_it, measure(p, b, a)[1].max_jerk_violation)
        lps = [s.extras["iterations"] for _, s, _ in pairs]
        grid = [n for n in PAPER_GRID if n in slp and slp[n].solved and res[n]["nlp"].solved]
        faster = sum(_median_ms(load_scenario(n), "slp") < times[n]["nlp"] for n in grid)
        exact = max(abs(g) for g in sgaps) <= 1e-3 and worst_it <= 1e-9
        rows.append(dict(
            claim="(e) the premise: the exact problem (eq. 5) is too slow to solve, so approximate it",
            paper="the NLP takes 3463 ms, the LP 5.1 ms",
            measured=(f"sequential conservative LPs (`slp`: tangent rows of 1/sqrt(b), from the filtered LP) reach "
                      f"Ipopt's objective within {max(abs(g) for g in sgaps):.1e} (relative) on {len(pairs)} "
                      f"built-ins in {min(lps)}-{max(lps)} LPs after the filtered LP; every iterate exact-feasible "
                      f"(largest exact-jerk violation {worst_it:.1e} m/s^3); faster than Ipopt on {faster}/{len(grid)} "
                      f"N = 300 scenarios in the same run (ratios: README, `make bench`)"),
            how="`jerkplan solve NAME -f slp`; `make bench` (report.md: SLP beside Ipopt); tests/test_slp.py",
            verdict=("refuted: the exact optimum at LP-like cost; the approximation is not needed for speed"
                     if exact and faster == len(grid) else "holds: see the measured column")))

    # (d) collisions are avoided, open loop
    paper_unsafe = [(n, f) for n in names for f in ("lp", "qp", "nlp")
                    if solve(load_scenario(n), f, obstacle_model="paper").status == "unsafe"]
    paper_unsafe += [("README example", f) for f in ("lp", "qp", "nlp")
                     if solve(ex, f, obstacle_model="paper").status == "unsafe"]
    safe_bad = [(n, f) for n in names for f in ("lp", "qp", "nlp") if res[n][f].status == "unsafe"]
    safe_bad += [("README example", f) for f in ("lp", "qp", "nlp") if solve(ex, f).status == "unsafe"]
    rows.append(dict(
        claim="(d) obstacles are avoided (open loop)",
        paper="yes",
        measured=(f"Algorithm 1 as written runs into the obstacle in {len(paper_unsafe)} of {3 * (len(names) + 1)} "
                  f"plans ({', '.join(f'{n}/{f}' for n, f in paper_unsafe)}); the safe model in {len(safe_bad)}"),
        how="`jerkplan solve NAME -f F -o obstacle_model=paper` (exit 3 = unsafe)",
        verdict="refuted for Algorithm 1 as written; holds with the safe obstacle model" if paper_unsafe and
                not safe_bad else ("confirmed" if not paper_unsafe else "refuted")))

    # (d) ... and in closed loop on the paper's on-road scenarios (Section V)
    from evaluation.simulate import simulate

    parts, collisions = [], 0
    for n in ONROAD:
        for f in ("lp", "nlp"):
            s = simulate(load_scenario(n), f, progress=False, **(QUICK_LOOP if quick else {})).summary
            collisions += s["collisions"]
            parts.append(f"{n.removeprefix('onroad_')}/{f} {s['min_gap_m']:.2f} m")
    rows.append(dict(
        claim="(d) Section V: stopping, following and cut-in on the road, no collision",
        paper="yes (real vehicle)",
        measured=(f"closed loop at {'5 Hz, 30 m horizon' if quick else '10 Hz'}, actuator lag 0.2 s: {collisions} "
                  f"collisions; smallest gaps " + ", ".join(parts)),
        how="`jerkplan simulate onroad_stop -f lp --out DIR`",
        verdict="confirmed in simulation" if collisions == 0 else "refuted"))

    # Fig. 4 / Section IV and the authors' committed run, posed as their code poses it
    p = load_scenario("normal")
    auth = {f: solve_as_authors(p, f) for f in ("lp", "qp", "nlp")}
    mine = {f: authors_travel_time(p.s, r.v) for f, r in auth.items()}
    theirs = {"lp": 15.51, "qp": 18.90, "nlp": 21.71}
    ours = ", ".join(f"{f.upper()} {t:.2f} s" for f, t in mine.items())
    exact = ", ".join(f"{f.upper()} {r.metrics.travel_time_s:.2f} s" for f, r in auth.items())
    try:
        b_nc, _ = _their_nlp(p)
        nc_gap = (authors_objective(b_nc, auth["nlp"].v_hat) - auth["nlp"].objective) / abs(auth["nlp"].objective)
        nc_text = f"; their NLP point is {_pct(nc_gap)} worse than Ipopt's optimum on their own objective"
    except OSError:  # a clone without ../shared/authors
        nc_text = " (their committed NLP column is not here: ../shared/authors is missing)"
    rows.append(dict(
        claim="Fig. 4 / Section IV: arrival times on Normal (the authors' committed run, their filter and weights)",
        paper="LP 15.51 s, QP 18.90 s, NLP 21.71 s (their convention, `../shared/authors/`)",
        measured=f"{ours} in their convention (exact segment times: {exact}){nc_text}",
        how="`evaluation.authors.solve_as_authors(load_scenario('normal'), F)`; tests/test_authors.py",
        verdict=("LP and QP reproduced to 0.01 s; the NLP's 21.71 s refuted: their point is not the optimum"
                 if all(abs(mine[f] - theirs[f]) < 0.01 for f in ("lp", "qp")) else "LP/QP differ from theirs")))
    return rows


COLUMNS = ("claim", "paper", "measured", "how", "verdict")


def table_markdown(rows: list[dict[str, str]]) -> str:
    """The rows as the Markdown table of ``table_claims.md`` (also shown by notebook 01)."""
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "|".join("---" for _ in COLUMNS) + "|"]
    lines += ["| " + " | ".join(str(r[c]).replace("|", "\\|") for c in COLUMNS) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def main(out_dir: str | Path | None = None) -> list[Path]:
    rows = claims()
    lines = ["# What the paper claims, and what we measured", "",
             "Generated by `make figures` (figures/table_claims.py); every number is measured in that run.", "", ""]
    return [atomic_write_text(out_path(out_dir, "table_claims.md"), "\n".join(lines) + table_markdown(rows))]


if __name__ == "__main__":
    run(main)

