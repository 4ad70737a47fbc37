"""Plots a paper could print: profiles of several formulations side by side, limits dashed.

Colours follow the paper's comparison figure: LP blue, QP green, NLP red; the obstacle-filtered
limit purple and the jerk-filtered limit orange, both dashed; limits black dashed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg", force=False)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from problems.files import atomic_write  # noqa: E402

COLORS = {"lp": "tab:blue", "qp": "tab:green", "nlp": "tab:red"}
LABELS = {"lp": "LP (filtered, eq. 16)", "qp": "QP (pseudo-jerk, eq. 9)", "nlp": "NLP (exact, eq. 5)"}
LIMIT_STYLE = dict(color="black", linestyle="--", linewidth=1.0)
OBSTACLE_STYLE = dict(color="tab:purple", linestyle="--", linewidth=1.3)
FILTERED_STYLE = dict(color="tab:orange", linestyle="--", linewidth=1.3)

plt.rcParams.update({"figure.dpi": 110, "savefig.dpi": 160, "font.size": 9, "axes.grid": True,
                     "grid.alpha": 0.3, "legend.fontsize": 8, "legend.framealpha": 0.9})


def color_of(result) -> str:
    return COLORS.get(result.formulation, None) or f"C{hash(result.formulation) % 10}"


def label_of(result) -> str:
    base = LABELS.get(result.formulation, result.formulation)
    tag = f"{base} [{result.solver}]"
    return tag if result.solved else f"{tag} - {result.status.upper()}"


def plot_profiles(results: Sequence, axes=None, *, title: str | None = None, show_filters: bool = True):
    """Velocity, acceleration and exact jerk against arc length in three rows.

    Parameters
    ----------
    results : sequence of Result
        Solved on the same problem (the first one's problem gives the limits).
    axes : sequence of 3 Axes, optional
        Where to draw; a new figure otherwise.
    title : str, optional
    show_filters : bool
        Draw the obstacle-filtered and jerk-filtered limits (from the results that carry them).

    Returns
    -------
    (Figure, ndarray of Axes)
    """
    if axes is None:
        fig, axes = plt.subplots(3, 1, figsize=(7.0, 7.2), sharex=True, constrained_layout=True)
    else:
        fig = axes[0].figure
    problem = results[0].problem
    s = problem.s
    ax_v, ax_a, ax_j = axes
    ax_v.plot(s, problem.v_limit, label="speed limit $v_{\\max}$", **LIMIT_STYLE)
    if show_filters:
        v_obs = next((r.v_obstacle for r in results if r.v_obstacle is not None), None)
        if v_obs is not None and not np.array_equal(v_obs, problem.v_limit):
            ax_v.plot(s, v_obs, label="obstacle-filtered limit $\\hat v_{\\max}$", **OBSTACLE_STYLE)
        v_f = next((r.v_filtered for r in results if r.v_filtered is not None), None)
        if v_f is not None:
            ax_v.plot(s, v_f, label="jerk-filtered velocity $v_f$", **FILTERED_STYLE)
    for r in results:
        kw = dict(color=color_of(r), linewidth=1.6, label=label_of(r))
        ax_v.plot(s, r.v, **kw)
        ax_a.plot(s, r.a, **kw)
        ax_j.plot(s, r.jerk, **kw)
    ax_a.plot(s, problem.a_max, label="limits", **LIMIT_STYLE)
    ax_a.plot(s, problem.a_min, **LIMIT_STYLE)
    ax_j.plot(s, problem.j_max, label="limits", **LIMIT_STYLE)
    ax_j.plot(s, problem.j_min, **LIMIT_STYLE)
    ax_v.set_ylabel("velocity $v$ [m/s]")
    ax_a.set_ylabel("acceleration $a$ [m/s$^2$]")
    ax_j.set_ylabel("exact jerk $\\frac{da}{ds}\\sqrt{b}$ [m/s$^3$]")
    ax_j.set_xlabel("arc length $s$ [m]")
    ax_v.set_ylim(bottom=0, top=max(1.0, float(np.max(problem.v_limit)) * 1.18))
    amax = max(float(np.max(problem.a_max)), -float(np.min(problem.a_min)))
    ax_a.set_ylim(-1.35 * amax, 1.35 * amax)
    jmax = max(float(np.max(problem.j_max)), -float(np.min(problem.j_min)))
    finite_j = np.concatenate([r.jerk[np.isfinite(r.jerk)] for r in results] or [np.zeros(1)])
    jspan = max(1.35 * jmax, 1.1 * float(np.max(np.abs(finite_j))) if finite_j.size else 0.0)
    ax_j.set_ylim(-jspan, jspan)
    ax_v.legend(loc="upper left", ncol=2)
    ax_a.legend(loc="lower left", ncol=2)
    ax_j.legend(loc="lower left", ncol=2)
    ax_j.set_xlim(s[0], s[-1])
    if title:
        ax_v.set_title(title)
    return fig, np.asarray(axes)


def plot_st(results: Sequence, ax=None, *, title: str | None = None):
    """The s-t plane: each profile's trajectory and every obstacle's segment."""
    if ax is None:
        fig, ax = plt.subplots(figsize=(7.0, 3.0), constrained_layout=True)
    problem = results[0].problem
    t_max = 0.0
    for r in results:
        finite = np.isfinite(r.t)
        if r.solved and finite.any():
            ax.plot(r.t[finite], r.s[finite], color=color_of(r), linewidth=1.6, label=label_of(r))
            t_max = max(t_max, float(r.t[finite][-1]))
    for k, o in enumerate(problem.obstacles):
        ax.plot([o.t_in, o.t_out], [o.s_in, o.s_out], color="black", linewidth=3.0, alpha=0.7,
                label="obstacle" if k == 0 else None)
        t_max = max(t_max, o.t_out)
    ax.set_xlabel("time $t$ [s]")
    ax.set_ylabel("arc length $s$ [m]")
    ax.set_xlim(0, t_max * 1.05 if t_max > 0 else 1.0)
    ax.set_ylim(problem.s[0], problem.s[-1] * 1.02)
    ax.legend(loc="lower right")
    if title:
        ax.set_title(title)
    return ax.figure, ax


def plot_comparison(results: Sequence, *, title: str | None = None, st_panel: bool = False):
    """:func:`plot_profiles`, plus an s-t panel below when ``st_panel`` (the paper's Fig. 4 + s-t)."""
    if not st_panel:
        return plot_profiles(results, title=title)[0]
    fig = plt.figure(figsize=(7.0, 9.4), constrained_layout=True)
    gs = fig.add_gridspec(4, 1, height_ratios=[1, 1, 1, 0.9])
    ax0 = fig.add_subplot(gs[0])
    axes = [ax0, fig.add_subplot(gs[1], sharex=ax0), fig.add_subplot(gs[2], sharex=ax0)]
    plot_profiles(results, axes=axes, title=title)
    plot_st(results, ax=fig.add_subplot(gs[3]))
    return fig


def save_figure(fig, path: str | Path, *, pdf: bool = False) -> list[Path]:
    """Save ``fig`` as PNG at ``path`` (and a PDF beside it); atomic; closes the figure."""
    path = Path(path)
    written = [atomic_write(path, lambda tmp: fig.savefig(tmp, format=path.suffix.lstrip(".") or "png"))]
    if pdf:
        pdf_path = path.with_suffix(".pdf")
        written.append(atomic_write(pdf_path, lambda tmp: fig.savefig(tmp, format="pdf",
                                                                      metadata={"CreationDate": None})))
    plt.close(fig)
    return written
