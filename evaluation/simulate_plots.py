"""The closed-loop figure: speed, acceleration, experienced jerk, gap and solve time over time.

One column of five panels sharing the time axis, one colour per run (LP blue, NLP red, as in
:mod:`evaluation.plots`), limits black dashed, the following distance ``d_beta`` dashed on the
gap panel; cycles whose plan was not ``solved`` (the vehicle then follows its last plan, or
``lp_soft``'s with ``on_failure="lp_soft"``) are crosses on the solve-time panel. One legend below the axes.

This module does not select a matplotlib backend (so that a notebook keeps its inline one):
it imports :mod:`matplotlib.pyplot` only when a figure is made.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

#: The formulations' colours (those of :mod:`evaluation.plots`, which is not imported here: it
#: selects the Agg backend).
COLORS = {"lp": "tab:blue", "qp": "tab:green", "nlp": "tab:red", "lp_soft": "tab:purple"}
_EXTRA = ("tab:brown", "tab:olive", "tab:cyan", "tab:gray")
LIMIT = dict(color="black", linestyle="--", linewidth=0.9)
#: Plot every n-th integration step (1 ms steps: 10 ms is finer than any feature here).
STRIDE = 10


def _color(sim, k: int) -> str:
    return COLORS.get(sim.formulation, _EXTRA[k % len(_EXTRA)])


def plot_closed_loop(sims: Sequence, *, title: str | None = None):
    """The figure of one or more closed-loop runs of the same scenario.

    Parameters
    ----------
    sims : sequence of evaluation.simulate.Simulation
        Runs to overlay (e.g. ``lp`` and ``nlp``).
    title : str, optional
        Figure title (default: the scenario and the loop's settings).

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    if not sims:
        raise ValueError("plot_closed_loop needs at least one run")
    first = sims[0]
    s0 = first.summary
    fig, axes = plt.subplots(5, 1, figsize=(7.5, 10.5), sharex=True, layout="constrained",
                             gridspec_kw={"height_ratios": [1.2, 1, 1, 1, 0.9]})
    ax_v, ax_a, ax_j, ax_g, ax_t = axes
    t_end = 0.0
    for k, sim in enumerate(sims):
        f, s, c = sim.fine, sim.summary, _color(sim, k)
        t = f["t"][::STRIDE]
        t_end = max(t_end, float(f["t"][-1]))
        name = sim.formulation.upper()
        label = f"{name} [{sim.solver}]"
        ax_v.plot(t, f["v"][::STRIDE], color=c, linewidth=1.6, label=label)
        ax_v.plot(t, f["v_limit"][::STRIDE], color=c, linestyle=":", linewidth=1.0,
                  label=f"speed limit where the {name} vehicle is")
        ax_a.plot(t, f["a"][::STRIDE], color=c, linewidth=1.4)
        ax_a.plot(t, f["a_cmd"][::STRIDE], color=c, linewidth=0.8, alpha=0.5, linestyle="-.",
                  label=f"{name} commanded acceleration")
        ax_j.plot(f["t"], f["jerk"], color=c, linewidth=1.0)
        ax_g.plot(t, f["gap"][::STRIDE], color=c, linewidth=1.4)
        ct, ms = sim.column("t"), sim.column("solve_ms")
        called = np.isfinite(ms)  # "stopping" cycles (the last half metre of a stop) call no planner
        ok = np.array([r["status"] == "solved" for r in sim.rows]) & called
        bad = called & ~ok
        ax_t.plot(ct[ok], ms[ok], ".", color=c, markersize=3)
        then = "lp_soft's plan or its last plan" if s.get("on_failure") == "lp_soft" else "its last plan"
        ax_t.plot(ct[bad], ms[bad], "x", color=c, markersize=4, linewidth=0.8,
                  label=f"{name}: not solved, follows {then} ({int(np.count_nonzero(bad))} of "
                        f"{int(np.count_nonzero(called))} cycles)")
    for o in first.problem.obstacles:  # what the vehicle follows
        if o.v > 0:
            ax_v.hlines(o.v, o.t_in, min(o.t_out, t_end), color="0.45", linewidth=1.0, linestyle=(0, (1, 2)),
                        label="obstacle speeds")
    p = first.problem
    ax_v.set_ylabel("speed v (m/s)")
    ax_a.axhline(float(np.min(p.a_min)), **LIMIT, label="limits")
    ax_a.axhline(float(np.max(p.a_max)), **LIMIT)
    ax_a.set_ylabel("acceleration (m/s$^2$)")
    ax_j.axhline(s0["j_min"], **LIMIT)
    ax_j.axhline(s0["j_max"], **LIMIT)
    ax_j.set_ylabel("experienced jerk (m/s$^3$)")
    lo, hi = s0["j_min"], s0["j_max"]
    peak = max(max(abs(sim.summary["min_jerk"]), abs(sim.summary["max_jerk"])) for sim in sims)
    span = max(hi - lo, 0.1)
    ax_j.set_ylim(min(lo, -peak) - 0.15 * span, max(hi, peak) + 0.15 * span)
    ax_g.axhline(p.d_beta, color="tab:orange", linestyle="--", linewidth=1.1, label=f"d_beta = {p.d_beta:g} m")
    ax_g.axhline(0.0, color="black", linewidth=0.8)
    top = max(4.0 * p.d_beta, 10.0)  # the following distance matters, not the approach from afar
    gaps = np.concatenate([sim.fine["gap"][np.isfinite(sim.fine["gap"])] for sim in sims] + [np.zeros(1)])
    ax_g.set_ylim(min(-0.05 * top, float(np.min(gaps)) - 0.05 * top), top)
    clipped = float(np.max(gaps)) > top
    ax_g.set_ylabel("gap to the obstacle\nahead (m)" + (f", axis to {top:g} m" if clipped else ""))
    ax_t.set_yscale("log")
    ax_t.set_ylabel("solve time per cycle (ms)")
    ax_t.set_xlabel("time t (s)")
    ax_t.set_xlim(0.0, t_end)
    if title is None:
        title = (f"{p.name}: closed loop at {s0['rate_hz']:g} Hz, lag {s0['lag_s']:g} s, speed feedback "
                 f"{s0['speed_gain']:g} 1/s, horizon {s0['horizon_m']:g} m, {s0.get('initial_state', 'measured')}-state start")
        title += "\n" + "; ".join(
            f"{sim.formulation.upper()}: min gap {_fmt(sim.summary['min_gap_m'])} m, jerk "
            f"[{sim.summary['min_jerk']:.2f}, {sim.summary['max_jerk']:.2f}], collisions {sim.summary['collisions']}"
            for sim in sims)
    fig.suptitle(title, fontsize=9)
    handles, labels = [], []
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, labels, loc="outside lower center", ncol=2, fontsize=7.5)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return fig


def _fmt(x) -> str:
    return "-" if x is None else f"{x:.2f}"
