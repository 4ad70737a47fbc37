"""The sweep figure: statuses, gap to the exact NLP, exact-jerk violations, travel time.

Four panels from the rows of ``results.csv`` (:func:`evaluation.sweep.read_results`), one
colour per formulation x solver: the share of each status; the empirical distribution (CDF) of
the optimality gap to the NLP on ``-sum b``; that of the exact-jerk violation of the solved
plans; that of the travel time over the NLP's. No panel shows a time measured on the machine,
so the same rows give the same figure anywhere (solve times are in ``summary.md``).

Like :mod:`evaluation.simulate_plots`, this module selects no matplotlib backend.
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np

from .simulate_plots import COLORS
from .sweep import JERK_TOL, gaps_to

_EXTRA = ("tab:orange", "tab:brown", "tab:olive", "tab:cyan", "tab:gray", "tab:pink")
#: Status colours: greys and yellow, none of which a formulation's line uses (the line panels'
#: green is the QP and red the NLP), so a bar never reads as a formulation.
STATUS_COLORS = {"solved": "0.78", "unsafe": "gold", "infeasible": "0.5", "failed": "black"}
_STATUS_TEXT = {"solved": "black", "unsafe": "black", "infeasible": "white", "failed": "white"}
#: Jerk violations below this are drawn at it (a log axis has no zero).
JERK_FLOOR = 1e-12


def _groups(rows: Sequence[Mapping[str, str]]) -> list[tuple[str, str]]:
    return list(dict.fromkeys((r["formulation"], r["solver"]) for r in rows))


def _cdf(ax, values: Sequence[float], label: str, color: str) -> None:
    x = np.sort(np.asarray(values, dtype=float))
    if x.size:
        ax.step(x, np.arange(1, x.size + 1) / x.size, where="post", label=label, color=color)


def plot_sweep(rows: Sequence[Mapping[str, str]], *, title: str | None = None):
    """The figure of a sweep's rows (see the module docstring); returns the matplotlib figure."""
    import matplotlib.pyplot as plt

    groups = _groups(rows)
    colors = {}
    for k, (f, s) in enumerate(groups):
        same = [g for g in groups if g[0] == f]
        colors[(f, s)] = COLORS.get(f, _EXTRA[k % len(_EXTRA)]) if same[0] == (f, s) else _EXTRA[k % len(_EXTRA)]
    label = {g: f"{g[0]} [{g[1]}]" for g in groups}
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    scenarios = len({(r["seed"], r["index"]) for r in rows})
    fig.suptitle(title or f"sweep: {scenarios} generated scenarios, {len(rows)} solves")

    ax = axes[0, 0]
    for y, g in enumerate(groups):
        rs = [r for r in rows if (r["formulation"], r["solver"]) == g]
        left = 0.0
        for status, color in STATUS_COLORS.items():
            share = sum(r["status"] == status for r in rs) / max(len(rs), 1)
            ax.barh(y, share, left=left, color=color, label=status if y == 0 else None)
            if share >= 0.06:
                ax.text(left + share / 2, y, f"{100 * share:.0f}%", ha="center", va="center",
                        color=_STATUS_TEXT[status], fontsize=8)
            left += share
    ax.set_yticks(range(len(groups)), [label[g] for g in groups])
    ax.invert_yaxis()
    ax.set_xlim(0, 1)
    ax.set_xlabel("share of the scenarios")
    ax.set_title("status")
    ax.legend(loc="lower center", bbox_to_anchor=(0.5, -0.42), ncol=4, fontsize=8, frameon=False)

    ref = next((g for g in groups if g[0] == "nlp"), None)
    per = gaps_to(rows, ref) if ref is not None else {}
    ax = axes[0, 1]
    for g in groups:
        if g != ref:
            _cdf(ax, [x[1] for x in per.get(g, []) if math.isfinite(x[1])], label[g], colors[g])
    ax.set_xscale("symlog", linthresh=1e-4)
    ax.axvline(0.0, **dict(color="black", linewidth=0.8))
    ax.set_xlabel("gap to the NLP, (J - J_nlp) / |J_nlp|, J = -sum b")
    ax.set_ylabel("share of the scenarios both solved")
    ax.set_title("optimality gap" if ref else "optimality gap (no nlp in this sweep)")
    below = [label[g] for g in groups if g != ref and any(x[1] < -1e-6 for x in per.get(g, []))]
    if below:  # below the exact optimum: only a plan that breaks an exact limit can be there
        ax.text(0.02, 0.97, f"gap < 0 ({', '.join(below)}): better than the exact NLP\nonly by breaking "
                "an exact limit (see 'exact jerk')", transform=ax.transAxes, va="top", fontsize=7.5)

    ax = axes[1, 0]
    for g in groups:
        j = [max(float(r["max_jerk_violation"]), JERK_FLOOR) for r in rows
             if (r["formulation"], r["solver"]) == g and r["status"] == "solved" and r["max_jerk_violation"]]
        _cdf(ax, j, label[g], colors[g])
    ax.set_xscale("log")
    ax.axvline(JERK_TOL, color="black", linestyle="--", linewidth=0.9)
    ax.set_xlabel(f"largest exact-jerk violation, m/s^3 (below {JERK_FLOOR:g} drawn at it; dashed: {JERK_TOL:g})")
    ax.set_ylabel("share of the solved plans")
    ax.set_title("exact jerk")

    ax = axes[1, 1]
    for g in groups:
        if g != ref:
            _cdf(ax, [x[2] for x in per.get(g, []) if math.isfinite(x[2])], label[g], colors[g])
    ax.axvline(1.0, color="black", linewidth=0.8)
    ax.set_xlabel("travel time / the NLP's (both finite)")
    ax.set_ylabel("share of the scenarios both solved")
    ax.set_title("travel time")
    handles, labels = axes[1, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=max(len(groups), 1), frameon=False)
    fig.tight_layout(rect=(0, 0.05, 1, 0.97))
    return fig
