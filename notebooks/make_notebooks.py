"""Write the notebooks of this folder from the cell lists below (without outputs).

Run ``python notebooks/make_notebooks.py`` after editing a cell here; ``make notebooks``
executes them in place for a reader who wants the outputs.
"""

from __future__ import annotations

from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

HERE = Path(__file__).resolve().parent


def _path_and_plots(comment: str = "") -> str:
    """What every notebook's first cell does after its stdlib imports: the repository on the path
    (``comment``: why, where the notebook needs more than the package) and inline figures."""
    return (f"ROOT = Path.cwd().parent          # the notebooks run in notebooks/; the repository is one level up\n"
            f"if str(ROOT) not in sys.path:\n"
            f"    sys.path.insert(0, str(ROOT)){comment}\n"
            f"\n"
            f"%matplotlib inline\n"
            f"import matplotlib.pyplot as plt\n"
            f"import numpy as np\n")


SETUP = '''\
import sys
import tempfile
from pathlib import Path

''' + _path_and_plots("  # for the figure scripts in figures/") + '''from IPython.display import Image, Markdown, display

from problems import Obstacle, Problem, load_scenario, velocity_limit_filter, jerk_filter_problem
from formulations import FORMULATIONS, register, solve
from evaluation.compare import compare
from evaluation.plots import plot_comparison, plot_profiles, plot_st
from evaluation.tables import SUMMARY_COLUMNS, TIMING_COLUMNS, machine_info, markdown, summary_row, timing_table

OUT = Path(tempfile.mkdtemp(prefix="jerkplan-nb-"))  # figure files of this session go here'''

NB01 = [
    ("md", "# 01 - Reproducing the paper\n\n"
           "*Jerk-constrained velocity planning for an autonomous vehicle: linear programming approach* "
           "solves the jerk-limited speed planning problem on an arc-length grid three ways: the exact "
           "non-convex NLP (eq. 5), the pseudo-jerk QP (eq. 9) and the filtered LP (eq. 16). This notebook "
           "walks through the paper with the package: the problem, the two filters, the three formulations, "
           "the comparison figure and the timing table. Every cell calls the package; no algorithm is "
           "re-implemented here."),
    ("code", SETUP),
    ("md", "## The problem\n\nThe paper's Section IV setup (the authors' *Normal* scenario): N = 300 points, "
           "ds = 0.1 m, speed zones 3 / 5 / 4 m/s, a in [-1, 1] m/s^2, j in [-0.8, 0.8] m/s^3, v0 = 0.5 m/s, "
           "and an obstacle cutting in ahead at 2 m/s."),
    ("code", 'problem = load_scenario("paper")\n'
             'print(problem.description)\n'
             'print(f"N = {problem.n}, length = {problem.length:g} m, obstacles: {problem.obstacles}")'),
    ("md", "## Velocity-limit filter (Section III.A, Fig. 1)\n\nThe obstacle becomes a lower speed limit: "
           "`v_alpha` from `s_alpha` (gap below `d_alpha`), the obstacle's speed from `s_beta` (gap below "
           "`d_beta`)."),
    ("code", 'obstacle_filter = velocity_limit_filter(problem)\n'
             'event = obstacle_filter.events[0]\n'
             'print(f"s_alpha = {event.s_alpha:.2f} m at t = {event.t_alpha:.2f} s -> v_alpha = {event.v_alpha:.3f} m/s")\n'
             'print(f"s_beta  = {event.s_beta:.2f} m at t = {event.t_beta:.2f} s -> v_beta  = {event.v_beta:.3f} m/s")\n'
             'from figures import fig1_velocity_limit_filter\n'
             'display(Image(filename=str(fig1_velocity_limit_filter.main(out_dir=OUT)[0])))'),
    ("md", "## Jerk filter (Section III.B, Figs. 2 and 3)\n\nA forward pass under `a_max`, `j_max` and a "
           "backward pass under `a_min`, `j_min`; their minimum `v_f` is the LP's ceiling and the reference "
           "velocity of its linearised jerk constraint."),
    ("code", 'jf = jerk_filter_problem(problem, obstacle_filter.v_hat)\n'
             'print("feasible:", jf.feasible, "| max v_f =", round(float(jf.v_f.max()), 3), "m/s")\n'
             'from figures import fig2_jerk_filter, fig3_filtered_profile\n'
             'display(Image(filename=str(fig2_jerk_filter.main(out_dir=OUT)[0])))\n'
             'display(Image(filename=str(fig3_filtered_profile.main(out_dir=OUT)[0])))'),
    ("md", "## The three formulations\n\n`solve(problem, name)` with the registry names `nlp`, `qp`, `lp`; "
           "every result is measured on the *exact* constraints."),
    ("code", 'for name, f in FORMULATIONS.items():\n'
             '    print(f"{name:4s} {f.description} (default solver {f.default_solver})")\n'
             'results = compare(problem, ("nlp", "qp", "lp"))\n'
             'display(Markdown(markdown([summary_row(r) for r in results], SUMMARY_COLUMNS)))'),
    ("md", "## The comparison figure (Fig. 4)\n\nThe LP's exact jerk stays within +-0.8 m/s^3 by construction; "
           "the QP only discourages the pseudo-jerk and is much slower; the NLP (Ipopt, started from the LP) "
           "is a little faster than the LP."),
    ("code", 'fig = plot_comparison(results, title="paper scenario: NLP vs QP vs LP", st_panel=True)\n'
             'plt.show()'),
    ("md", "## Timing\n\nMedian of repeated solves after a warm-up (CasADi build excluded). `make figures` "
           "writes the full table (20 runs) to `figures/table_timing.md`; here a short run keeps the notebook "
           "fast."),
    ("code", 'rows = timing_table(problem, ("lp", "qp", "nlp"), runs=5, warmup=1)\n'
             'display(Markdown(markdown(rows, TIMING_COLUMNS)))\n'
             'info = machine_info()\n'
             'print({k: info[k] for k in ("platform", "cpu_count", "python", "numpy", "casadi")})'),
    ("md", "## What the paper claims, and what we measured\n\nOne row per claim: the paper's number, jerkplan's on "
           "the same scenarios and grid, the command that measures it again, and a verdict. The cell below computes "
           "every number now, with `figures/table_claims.py`'s own function in its quick mode (speed medians of 3 "
           "runs, the closed loop at 5 Hz over a 30 m horizon); `make figures` writes the full table to "
           "`figures/table_claims.md` (10 Hz over the whole scenario), which the README summarises. Timings on a "
           "loaded machine can reorder LP and QP in a 3-run median: the verdict then says so."),
    ("code", 'from figures.table_claims import claims, table_markdown\n'
             'claim_rows = claims(quick=True)\n'
             'display(Markdown(table_markdown(claim_rows)))'),
]

NB02 = [
    ("md", "# 02 - The five public scenarios\n\nThe authors' public code ships five scenarios: *Normal*, "
           "*Accelerate*, *Stop*, *Wait* and *ZeroMaximum*. Each is solved by the three formulations; a "
           "travel time of `inf` means the plan stops before the end of the path (a static obstacle "
           "ahead), drawn dotted in the s-t plane."),
    ("code", SETUP),
    # not figures._common's constant: importing it selects the Agg backend, and the figures
    # below would no longer show inline
    ("code", 'PUBLIC_SCENARIOS = ("normal", "accelerate", "stop", "wait", "zero_maximum")  # the authors\' five\n'
             'problems = {name: load_scenario(name) for name in PUBLIC_SCENARIOS}\n'
             'for name, p in problems.items():\n'
             '    print(f"{name:13s} {p.description}")'),
    ("code", 'results = {name: compare(p, ("nlp", "qp", "lp")) for name, p in problems.items()}\n'
             'rows = [summary_row(r) for rs in results.values() for r in rs]\n'
             'display(Markdown(markdown(rows, SUMMARY_COLUMNS)))'),
    ("md", "## Velocity profiles side by side"),
    ("code", 'fig, axes = plt.subplots(3, 5, figsize=(18, 8), sharex=True, sharey="row", layout="constrained")\n'
             'for col, (name, rs) in enumerate(results.items()):\n'
             '    plot_profiles(rs, axes=axes[:, col], legend=None)\n'
             '    axes[0, col].set_title(name)\n'
             'handles, labels = axes[0, 0].get_legend_handles_labels()\n'
             'fig.legend(handles, labels, loc="outside lower center", ncol=6)\n'
             'plt.show()'),
    ("md", "## s-t planes"),
    ("code", 'fig, axes = plt.subplots(1, 5, figsize=(18, 3.6), layout="constrained")\n'
             'for ax, (name, rs) in zip(axes, results.items()):\n'
             '    plot_st(rs, ax=ax, title=name, legend=None)\n'
             'plt.show()'),
    ("md", "Observations: in *Stop* and *ZeroMaximum* every formulation ends at a standstill in front of the "
           "static obstacle. In *Wait* the velocity-limit filter ignores the obstacle (it cuts in behind the "
           "reference trajectory at the limit); the LP and NLP are indeed ahead of it, but the slower QP is "
           "not and overlaps it (negative `min_obstacle_gap_m`): the filter's decision is only valid for a "
           "plan that follows the limit closely."),
]

NB03 = [
    ("md", "# 03 - Changing one thing\n\nHow a researcher changes the problem and compares: a new speed zone, "
           "a curve, a second obstacle, another solver, another `w_smooth`, and a new formulation in the "
           "registry. `Problem` is immutable; `Problem.replace(...)` returns a validated copy."),
    ("code", SETUP),
    ("code", 'base = load_scenario("paper")\n'
             's = base.s\n'
             'def table(results):\n'
             '    display(Markdown(markdown([summary_row(r) for r in results], SUMMARY_COLUMNS)))'),
    ("md", "## A new speed zone\n\nA 2.5 m/s zone on 21-26 m (e.g. a crossing)."),
    ("code", 'v_max = np.array(base.v_max)\n'
             'v_max[(s >= 21.0) & (s < 26.0)] = 2.5\n'
             'zone = base.replace(v_max=v_max, name="zone", description="paper + a 2.5 m/s zone on 21-26 m")\n'
             'results = compare(zone)\n'
             'table(results)\n'
             'plot_comparison(results, title=zone.description, st_panel=True); plt.show()'),
    ("md", "## A curve\n\nCurvature `kappa` (1/m) with a lateral-acceleration limit lowers the limit to "
           "`sqrt(a_lat_max / |kappa|)` (the paper's Section V)."),
    ("code", 'kappa = 0.25 * np.exp(-((s - 24.0) / 1.5) ** 2)\n'
             'curve = base.replace(kappa=kappa, a_lat_max=1.0, name="curve",\n'
             '                     description="paper + a curve at 24 m (kappa up to 0.25 1/m, a_lat <= 1 m/s^2)")\n'
             'print("lowest limit in the curve:", round(float(curve.v_limit[(s > 20) & (s < 28)].min()), 3), "m/s")\n'
             'results = compare(curve)\n'
             'table(results)\n'
             'plot_comparison(results, title=curve.description, st_panel=True); plt.show()'),
    ("md", "## A second obstacle\n\nThe velocity-limit filter handles every obstacle (the authors' code "
           "handles one): the new limit is the minimum over all of them."),
    ("code", 'second = Obstacle(s_in=24.0, t_in=6.0, t_out=14.0, v=0.5)\n'
             'two = base.replace(obstacles=base.obstacles + (second,), name="two_obstacles",\n'
             '                   description="paper + a second, slower obstacle at 24 m from t = 6 s")\n'
             'for ev in velocity_limit_filter(two).events:\n'
             '    print(ev.obstacle, "ignored" if ev.ignored else f"s_alpha = {ev.s_alpha}, s_beta = {ev.s_beta}")\n'
             'results = compare(two)\n'
             'table(results)\n'
             'plot_comparison(results, title=two.description, st_panel=True); plt.show()'),
    ("md", "## Another solver\n\nThe filtered LP with each LP solver bundled with CasADi (same optimum, "
           "different times)."),
    ("code", 'from formulations import SOLVERS\n'
             'rows = []\n'
             'for name in FORMULATIONS["lp"].solvers:\n'
             '    if SOLVERS[name].available():\n'
             '        r = solve(base, "lp", solver=name)\n'
             '        rows.append(dict(solver=name, status=r.status, objective=r.objective,\n'
             '                         travel_time_s=r.metrics.travel_time_s, total_ms=1e3 * r.total_time))\n'
             'display(Markdown(markdown(rows, ["solver", "status", "objective", "travel_time_s", "total_ms"])))'),
    ("md", "## Another `w_smooth`\n\nThe pseudo-jerk weight of the QP: 500 in the paper, 1.0 and 20 in the "
           "authors' later code. Smaller weights drive faster but violate the exact jerk limit."),
    ("code", 'qps = [solve(base, "qp", w_smooth=w) for w in (500.0, 20.0, 1.0)]\n'
             'rows = [dict(w_smooth=r.extras["w_smooth"], travel_time_s=r.metrics.travel_time_s,\n'
             '             max_jerk=r.metrics.max_jerk, min_jerk=r.metrics.min_jerk,\n'
             '             jerk_violation=r.metrics.max_jerk_violation) for r in qps]\n'
             'display(Markdown(markdown(rows, list(rows[0]))))'),
    ("md", "## A new formulation in the registry\n\nSubclass a formulation (or `formulations.Formulation` for a "
           "new one: implement `_compile` and `_solve`) and decorate it with `register`. Here: the filtered "
           "LP with the authors' later objective `-sum b / max(v_max, 0.1)^2` as its default."),
    ("code", 'from formulations.lp import FilteredLP\n'
             '\n'
             '@register\n'
             'class NormalizedLP(FilteredLP):\n'
             '    name = "lp_normalized"\n'
             '    description = "filtered LP with the objective -sum b / max(v_max, 0.1)^2 (authors\' later code)"\n'
             '    defaults = {**FilteredLP.defaults, "objective": "normalized"}  # keep the other options\n'
             '\n'
             'print(list(FORMULATIONS))\n'
             'results = compare(base, ("lp", "lp_normalized"))\n'
             'table(results)\n'
             'plot_comparison(results, title="filtered LP: -sum b vs normalized objective", st_panel=True); plt.show()'),
]


# Notebook 04 imports neither evaluation.plots nor the figure scripts: both select matplotlib's
# Agg backend, and its figures must show inline.
SETUP04 = """\
import sys
from pathlib import Path

""" + _path_and_plots() + """from IPython.display import Markdown, display

from problems import Obstacle, load_scenario
from formulations import solve
from evaluation.report import markdown_table
from evaluation.simulate import simulate
from evaluation.simulate_plots import plot_closed_loop

ONROAD = ("onroad_stop", "onroad_follow", "onroad_cutin")
# 5 Hz and a 30 m horizon keep this notebook quick; `jerkplan simulate` and `make figures` use
# 10 Hz over the whole scenario (figures/closed_loop_*.png)
FAST = dict(rate=5.0, horizon=30.0)"""

NB04 = [
    ("md", "# 04 - The closed loop on the paper's on-road scenarios\n\n"
           "Section V of the paper drives the filtered LP on a test vehicle in three scenarios: stopping behind a "
           "static obstacle, following a lead vehicle through a curve, and a cut-in. The paper gives the limits "
           "(`j` in [-0.5, 1.0] m/s^3, `a` in [-0.5, 1.0] m/s^2), the following distance "
           "`d_beta = min(v_obs t_safe, d_min) + d_margin` (2 s, 3 m, 2 m; `d_alpha = d_beta`) and the speeds of "
           "the following test; the built-ins `onroad_stop`, `onroad_follow` and `onroad_cutin` choose the rest "
           "(their descriptions say what). Here each is solved open loop, then driven in closed loop: every cycle "
           "the planner re-plans from the measured state over a horizon that moves with the vehicle, and a "
           "vehicle with a first-order actuator lag follows the plan (`evaluation.simulate`)."),
    ("code", SETUP04),
    ("code", 'problems = {name: load_scenario(name) for name in ONROAD}\n'
             'for name, p in problems.items():\n'
             '    print(f"{name}: {p.description}\\n    N = {p.n}, ds = {p.ds[0]:g} m, d_beta = {p.d_beta:g} m, "\n'
             '          f"obstacles {p.obstacles}\\n")'),
    ("md", "## Open loop: the default plans are safe\n\nEvery plan is judged against the obstacles themselves "
           "(`min_gap_m`, exact between grid points). The paper's Algorithm 1 as written (`obstacle_model=\"paper\"`) "
           "decides along the times of driving at the limit; in the cut-in, those pass `s = 12 m` before the "
           "vehicle cuts in, so it is ignored, while the ego vehicle, starting at 5 km/h, is still behind it."),
    ("code", 'rows = []\n'
             'for name, p in problems.items():\n'
             '    for f in ("lp", "qp", "nlp"):\n'
             '        for model in ("safe", "paper"):\n'
             '            r = solve(p, f, obstacle_model=model)\n'
             '            rows.append(dict(scenario=name, formulation=f, obstacle_model=model, status=r.status,\n'
             '                             min_gap_m=r.metrics.min_gap_m, travel_time_s=r.metrics.travel_time_s))\n'
             'display(Markdown(markdown_table(rows, list(rows[0]))))'),
    ("md", "## Closed loop, LP and NLP\n\nDefaults: actuator lag 0.2 s, speed feedback 1 /s (the plan's speed "
           "minus the vehicle's, added to the plan's acceleration, taken one lag ahead), the command's rate within "
           "the jerk limits, no noise. Each re-plan starts from the last plan's own state where the vehicle is "
           "(`initial_state=\"plan\"`). A cycle whose plan is not `solved` leaves the vehicle on its last solved "
           "plan (crosses on the solve-time panel)."),
    ("code", 'sims = {name: [simulate(p, f, **FAST) for f in ("lp", "nlp")] for name, p in problems.items()}\n'
             'for name, pair in sims.items():\n'
             '    plot_closed_loop(pair)\n'
             '    plt.show()'),
    ("code", 'keys = ["collisions", "min_gap_m", "final_gap_m", "min_jerk", "max_jerk", "max_v_violation",\n'
             '        "planner_failures", "cycles", "end", "median_solve_ms", "max_solve_ms"]\n'
             'rows = [dict(scenario=name, formulation=sim.formulation, **{k: sim.summary[k] for k in keys})\n'
             '        for name, pair in sims.items() for sim in pair]\n'
             'display(Markdown(markdown_table(rows, ["scenario", "formulation"] + keys)))'),
    ("md", "## What the actuator lag does\n\nThe LP on the stop and the following test, lag from 0 to 0.5 s. "
           "The jerk stays within its limits (the command's rate is limited); the lag flattens its peaks and, "
           "beyond what the command's look-ahead compensates, leaves the stop short of `d_beta`."),
    ("code", 'rows = []\n'
             'for name in ("onroad_stop", "onroad_follow"):\n'
             '    for lag in (0.0, 0.1, 0.2, 0.5):\n'
             '        s = simulate(problems[name], "lp", lag=lag, **FAST).summary\n'
             '        rows.append(dict(scenario=name, lag_s=lag, min_jerk=s["min_jerk"], max_jerk=s["max_jerk"],\n'
             '                         min_gap_m=s["min_gap_m"], final_gap_m=s["final_gap_m"],\n'
             '                         collisions=s["collisions"], planner_failures=s["planner_failures"]))\n'
             'display(Markdown(markdown_table(rows, list(rows[0]))))'),
    ("md", "## Noisy obstacle speeds, several obstacles\n\nThe planner is told the obstacles' speeds with a "
           "Gaussian error (seeded: the same seed gives the same run). Below, the cut-in with a second, slower "
           "vehicle 30 m ahead, with and without noise."),
    ("code", 'cutin = problems["onroad_cutin"]\n'
             'two = cutin.replace(obstacles=cutin.obstacles + (Obstacle(s_in=30.0, t_in=0.0, t_out=60.0, v=1.0),),\n'
             '                    name="cutin_and_lead")\n'
             'rows = []\n'
             'for noise, seed in ((0.0, 0), (0.3, 0), (0.3, 0), (0.3, 1)):\n'
             '    s = simulate(two, "lp", noise=noise, seed=seed, duration=30.0, **FAST).summary\n'
             '    rows.append(dict(noise=noise, seed=seed, collisions=s["collisions"],\n'
             '                     gaps_m=", ".join(f"{g:.3f}" for g in s["obstacle_min_gaps_m"]),\n'
             '                     planner_failures=s["planner_failures"]))\n'
             'display(Markdown(markdown_table(rows, list(rows[0]))))'),
    ("md", "## Algorithm 1 as written, in the loop\n\nWith `obstacle_model=\"paper\"` every plan of the cut-in runs "
           "into the vehicle: the verdict calls it `unsafe`, the loop does not follow it and, with no solved plan "
           "to fall back on, brakes at `a_min`. The vehicle stops before the cut-in vehicle arrives, but the "
           "planner never recovers: `jerkplan simulate` exits 1."),
    ("code", 'sim = simulate(cutin, "lp", options={"obstacle_model": "paper"}, **FAST)\n'
             'print({k: sim.summary[k] for k in ("statuses", "fallbacks", "collisions", "end", "final_s_m")})\n'
             'print(sim.summary["failures"][0]["message"])\n'
             'print("exit code:", sim.exit_code)'),
]


SETUP05 = '''\
import sys
import tempfile
from pathlib import Path

''' + _path_and_plots() + '''from IPython.display import Markdown, display

from problems.generator import features, generate
from problems.scenario import dump_scenario, load_scenario
from evaluation.sweep import load_table, read_results, sweep
from evaluation.sweep_plots import plot_sweep

OUT = Path(tempfile.mkdtemp(prefix="jerkplan-nb-"))  # the sweep of this session goes here'''

NB05 = [
    ("md", "# 05 - Sweeps over generated scenarios\n\n"
           "`problems.generator` draws scenarios from a seed: road length and grid (uniform or not), speed zones "
           "(some of them stops), curves, obstacles (static, a slower lead, a cut-in ahead, one entering behind), "
           "the initial state, the terminal condition and a limit set. `evaluation.sweep` solves every scenario "
           "with every formulation (and solver), on the local cores or a Dask cluster, and writes `results.csv` "
           "and `summary.md`. This notebook runs a small sweep; `jerkplan sweep --scenarios 1000 --out DIR` runs "
           "a large one."),
    ("code", SETUP05),
    ("md", "## One generated scenario\n\nScenario `index` of `seed` depends on those two numbers only; written as "
           "TOML it reads back as the same problem."),
    ("code", 'p = generate(0, 3)\n'
             'print(p.name, "-", p.description)\n'
             'print(features(0, 3))\n'
             'path = dump_scenario(p, OUT / f"{p.name}.toml")\n'
             'print("round trip equal:", load_scenario(path) == p == generate(0, 3))\n'
             'lines = path.read_text().splitlines()\n'
             'lists = [line.split(" =")[0] for line in lines if line.endswith("= [")]\n'
             'print("\\n".join(line for line in lines if not line.startswith(" ") and line != "]" and not line.endswith("= [")))\n'
             'print("(per-point lists left out:", ", ".join(lists) + ")")'),
    ("md", "## A small sweep\n\n12 scenarios x `lp`, `qp`, `nlp` on the local cores. A second call into the same "
           "folder finds every row done and solves nothing: an interrupted sweep resumes the same way."),
    ("code", 'res = sweep(OUT / "sweep", scenarios=12, seed=0, progress=False)\n'
             'print(f"{len(res.rows)} rows, {res.ran} solved now ({res.where})")\n'
             'again = sweep(OUT / "sweep", scenarios=12, seed=0, progress=False)\n'
             'print(f"again: {again.ran} solved, {again.skipped} already done")\n'
             'display(Markdown((OUT / "sweep" / "summary.md").read_text()))'),
    ("md", "## The figure, from the CSV\n\nStatuses, the gap to the exact NLP on `-sum b`, the exact-jerk "
           "violation of the solved plans (the QP has no jerk constraint) and the travel time over the NLP's."),
    ("code", 'rows = read_results(OUT / "sweep" / "results.csv")\n'
             'fig = plot_sweep(rows)\n'
             'plt.show()'),
    ("md", "## Reading the rows\n\n`load_table` turns the rows into columns; here the scenario where the LP is "
           "furthest from the NLP on `-sum b`."),
    ("code", 'table = load_table(rows)\n'
             'lp, nlp = (table["formulation"] == "lp"), (table["formulation"] == "nlp")\n'
             'both = [i for i in sorted(set(table["index"][lp & (table["status"] == "solved")]) '
             '& set(table["index"][nlp & (table["status"] == "solved")]))]\n'
             'sum_b = lambda mask, i: float(table["sum_b"][mask & (table["index"] == i)][0])\n'
             'gaps = {int(i): (sum_b(nlp, i) - sum_b(lp, i)) / sum_b(nlp, i) for i in both}\n'
             'worst = max(gaps, key=gaps.get)\n'
             'print(f"gen-0-{worst}: LP {100 * gaps[worst]:.2f} % below the NLP on sum b; "\n'
             '      f"{features(0, worst)}")'),
]


def build(cells) -> nbformat.NotebookNode:
    nb = new_notebook(cells=[new_markdown_cell(src) if kind == "md" else new_code_cell(src) for kind, src in cells])
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nb.metadata["language_info"] = {"name": "python"}
    for i, cell in enumerate(nb.cells):  # stable ids: regenerating gives the same files
        cell["id"] = f"cell-{i:02d}"
    return nb


NOTEBOOKS = {"01_reproduce_paper.ipynb": NB01, "02_scenarios.ipynb": NB02, "03_extend.ipynb": NB03,
             "04_closed_loop.ipynb": NB04, "05_sweep.ipynb": NB05}


def main() -> list[Path]:
    written = []
    for name, cells in NOTEBOOKS.items():
        path = HERE / name
        nbformat.validate(nb := build(cells))
        path.write_text(nbformat.writes(nb) + "\n", encoding="utf-8")
        written.append(path)
    return written


if __name__ == "__main__":
    for p in main():
        print(f"wrote {p}")
