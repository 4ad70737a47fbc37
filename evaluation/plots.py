"""Plots a paper could print: profiles of several formulations side by side, limits dashed.

Colours follow the paper's comparison figure: LP blue, QP green, NLP red; the obstacle-filtered
limit purple and the jerk-filtered limit orange, both dashed; limits black dashed.

Figures made here put one shared legend below the axes (never on top of the data) and a
wrapped title above them, so long scenario descriptions are not clipped. NaN jerks (undefined at
a standstill jump) leave gaps; a plan that stops before the end of the path (infinite travel
time) is drawn in the s-t plane up to the stop and then as a dotted "standing" line.
"""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Sequence

# No matplotlib.use() here: it would switch a notebook's inline backend to Agg on import (and
# hide its figures); scripts get Agg from MPLBACKEND (the Makefile) or matplotlib's headless default.
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from problems.files import atomic_write  # noqa: E402

COLORS = {"lp": "tab:blue", "qp": "tab:green", "nlp": "tab:red"}
LABELS = {"lp": "LP (filtered, eq. 16)", "qp": "QP (pseudo-jerk, eq. 9)", "nlp": "NLP (exact, eq. 5)"}
LIMIT_STYLE = dict(color="black", linestyle="--", linewidth=1.0)
OBSTACLE_STYLE = dict(color="tab:purple", linestyle="--", linewidth=1.3)
FILTERED_STYLE = dict(color="tab:orange", linestyle="--", linewidth=1.3)
OBSTACLE_TRACK_STYLE = dict(color="black", linewidth=3.0, alpha=0.7)

#: Characters per line of a wrapped title.
TITLE_WIDTH = 78

plt.rcParams.update({"figure.dpi": 110, "savefig.dpi": 160, "font.size": 9, "axes.grid": True,
                     "grid.alpha": 0.3, "legend.fontsize": 8, "legend.framealpha": 0.9,
                     "svg.hashsalt": "jerkplan", "pdf.compression": 6})

_EXTRA_COLORS = ("tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:gray")


def color_of(result) -> str:
    """The formulation's colour; other registered formulations get a stable extra colour."""
    if result.formulation in COLORS:
        return COLORS[result.formulation]
    return _EXTRA_COLORS[sum(map(ord, result.formulation)) % len(_EXTRA_COLORS)]


def label_of(result) -> str:
    base = LABELS.get(result.formulation, result.formulation)
    tag = f"{base} [{result.solver}]"
    return tag if result.solved else f"{tag} - {result.status.upper()}"


def wrap_title(title: str | None, width: int = TITLE_WIDTH) -> str | None:
    """``title`` wrapped to lines of at most ``width`` characters (existing newlines kept)."""
    if not title:
        return title
    return "\n".join(textwrap.fill(part, width) for part in str(title).split("\n"))


def unique_handles(axes) -> tuple[list, list]:
    """Legend handles and labels of ``axes``, each label once, in drawing order."""
    handles, labels, seen = [], [], set()
    for ax in np.ravel(axes):
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab and not lab.startswith("_") and lab not in seen:
                seen.add(lab)
                handles.append(h)
                labels.append(lab)
    return handles, labels


def figure_legend(fig, axes, *, ncol: int = 3):
    """One legend for the whole figure, below the axes (constrained layout makes room for it)."""
    handles, labels = unique_handles(axes)
    if handles:
        return fig.legend(handles, labels, loc="outside lower center", ncol=min(ncol, len(handles)))
    return None


def finish_figure(fig, axes, title: str | None, *, ncol: int = 3) -> None:
    """A wrapped title above the axes and one shared legend below them."""
    if title:
        fig.suptitle(wrap_title(title), fontsize=10)
    figure_legend(fig, axes, ncol=ncol)


def plot_profiles(results: Sequence, axes=None, *, title: str | None = None, show_filters: bool = True,
                  legend: str | None = "auto"):
    """Velocity, acceleration and exact jerk against arc length in three rows.

    Parameters
    ----------
    results : sequence of Result
        Solved on the same problem (the first one's problem gives the limits).
    axes : sequence of 3 Axes, optional
        Where to draw; a new figure otherwise.
    title : str, optional
        Figure title (wrapped) for a new figure; the top axes' title when ``axes`` are given.
    show_filters : bool
        Draw the obstacle-filtered and jerk-filtered limits (from the results that carry them).
    legend : {"auto", "figure", "axes", None}
        ``"figure"``: one legend below the axes; ``"axes"``: in the velocity axes; ``None``:
        none (the caller assembles it, see :func:`finish_figure`). ``"auto"`` is ``"figure"``
        for a new figure and ``"axes"`` otherwise.

    Returns
    -------
    (Figure, ndarray of Axes)
    """
    new_figure = axes is None
    if new_figure:
        fig, axes = plt.subplots(3, 1, figsize=(7.0, 7.6), sharex=True, layout="constrained")
    else:
        fig = axes[0].figure
    if legend == "auto":
        legend = "figure" if new_figure else "axes"
    problem = results[0].problem
    s = problem.s
    ax_v, ax_a, ax_j = axes
    ax_v.plot(s, problem.v_limit, label="speed limit $v_{\\max}$", **LIMIT_STYLE)
    if show_filters:
        # the safe obstacle model's passes can end at a different ceiling for each formulation
        drawn: list = []
        for r in results:
            v_hat = r.v_hat
            if v_hat is None or np.array_equal(v_hat, problem.v_limit) or any(np.array_equal(v_hat, d) for d in drawn):
                continue
            style = dict(OBSTACLE_STYLE)
            if drawn:  # a second ceiling: in the colour of the formulation it belongs to
                style["color"] = color_of(r)
            label = "obstacle-filtered limit $\\hat v_{\\max}$" + ("" if not drawn else f" ({r.formulation})")
            ax_v.plot(s, v_hat, label=label, **style)
            drawn.append(v_hat)
        v_f = next((r.v_f for r in results if r.v_f is not None), None)
        if v_f is not None:
            ax_v.plot(s, v_f, label="jerk-filtered velocity $v_f$", **FILTERED_STYLE)
    for r in results:
        kw = dict(color=color_of(r), linewidth=1.6, label=label_of(r))
        ax_v.plot(s, r.v, **kw)
        ax_a.plot(s, r.a, **kw)
        ax_j.plot(s, r.jerk, **kw)
    ax_a.plot(s, problem.a_max, label="limits $a_{\\min}, a_{\\max}, j_{\\min}, j_{\\max}$", **LIMIT_STYLE)
    ax_a.plot(s, problem.a_min, **LIMIT_STYLE)
    ax_j.plot(s, problem.j_max, **LIMIT_STYLE)
    ax_j.plot(s, problem.j_min, **LIMIT_STYLE)
    ax_v.set_ylabel("velocity $v$ [m/s]")
    ax_a.set_ylabel("acceleration $a$ [m/s$^2$]")
    ax_j.set_ylabel("exact jerk $\\frac{da}{ds}\\sqrt{b}$ [m/s$^3$]")
    ax_j.set_xlabel("arc length $s$ [m]")
    finite_v = [r.v[np.isfinite(r.v)] for r in results]
    v_top = max([float(np.max(problem.v_limit))] + [float(np.max(v)) for v in finite_v if v.size])
    ax_v.set_ylim(bottom=0, top=max(1.0, v_top * 1.08))
    amax = max(float(np.max(problem.a_max)), -float(np.min(problem.a_min)))
    finite_a = np.concatenate([r.a[np.isfinite(r.a)] for r in results] + [np.zeros(1)])
    aspan = max(1.2 * amax, 1.05 * float(np.max(np.abs(finite_a))))
    ax_a.set_ylim(-aspan, aspan)
    jmax = max(float(np.max(problem.j_max)), -float(np.min(problem.j_min)))
    finite_j = np.concatenate([r.jerk[np.isfinite(r.jerk)] for r in results] + [np.zeros(1)])
    jspan = max(1.2 * jmax, 1.05 * float(np.max(np.abs(finite_j))))
    ax_j.set_ylim(-jspan, jspan)
    ax_j.set_xlim(s[0], s[-1])
    for ax in (ax_v, ax_a):
        ax.tick_params(labelbottom=True)
    if legend == "figure":
        finish_figure(fig, axes, title)
    else:
        if legend == "axes":
            handles, labels = unique_handles(axes)
            ax_v.legend(handles, labels, loc="best", fontsize=7)
        if title:
            if new_figure:
                fig.suptitle(wrap_title(title), fontsize=10)
            else:
                ax_v.set_title(wrap_title(title))
    return fig, np.asarray(axes)


def plot_st(results: Sequence, ax=None, *, title: str | None = None, legend: str | None = "auto"):
    """The s-t plane: each profile's trajectory and every obstacle's segment.

    A plan that stops for good (infinite arrival time) is drawn up to the stop, then as a
    dotted horizontal line at the position where it stands. ``legend``: ``"auto"``/``"axes"``
    draws one in the axes, ``None`` none.
    """
    if ax is None:
        fig, ax = plt.subplots(figsize=(7.0, 3.2), layout="constrained")
    problem = results[0].problem
    t_max = 0.0
    for o in problem.obstacles:
        t_max = max(t_max, o.t_out)
    stalled = []
    overlaps = []
    for r in results:
        finite = np.isfinite(r.t)
        if r.status in ("solved", "unsafe") and finite.any():
            ax.plot(r.t[finite], r.s[finite], color=color_of(r), linewidth=1.6, label=label_of(r))
            t_max = max(t_max, float(r.t[finite][-1]))
            if not finite.all():
                stalled.append((r, float(r.t[finite][-1]), float(r.s[finite][-1])))
            overlaps += [(r, c) for c in r.metrics.clearances if not c.safe and np.isfinite(c.t_min_gap_s)]
    t_end = 1.08 * t_max if t_max > 0 else 1.0
    for r, t_stop, s_stop in stalled:
        ax.plot([t_stop, t_end], [s_stop, s_stop], color=color_of(r), linewidth=1.2, linestyle=":")
    if stalled:  # one generic legend entry for all "standing" lines
        ax.plot([], [], color="gray", linewidth=1.2, linestyle=":", label="standing still (arrival time $\\infty$)")
    for k, o in enumerate(problem.obstacles):
        ax.plot([o.t_in, o.t_out], [o.s_in, o.s_out], label="obstacle $s_{obs}(t)$" if k == 0 else None,
                **OBSTACLE_TRACK_STYLE)
    for k, (r, c) in enumerate(overlaps):  # the safety verdict: where a plan is deepest into an obstacle
        ax.plot([c.t_min_gap_s] * 2, [c.s_ego_m, c.s_ego_m + c.min_gap_m], color=color_of(r), linewidth=1.0,
                linestyle="--")  # from the vehicle down to the obstacle: the overlap
        ax.plot([c.t_min_gap_s], [c.s_ego_m], marker="X", markersize=9, color=color_of(r), markeredgecolor="black",
                linestyle="none", label="collision (largest overlap)" if k == 0 else None)
    ax.set_xlabel("time $t$ [s]")
    ax.set_ylabel("arc length $s$ [m]")
    ax.set_xlim(0, t_end)
    ax.set_ylim(problem.s[0], problem.s[-1] + 0.03 * problem.length)
    if legend in ("auto", "axes"):
        handles, labels = unique_handles([ax])
        if handles:
            ax.legend(handles, labels, loc="lower right", fontsize=7)
    if title:
        ax.set_title(wrap_title(title))
    return ax.figure, ax


def plot_comparison(results: Sequence, *, title: str | None = None, st_panel: bool = False):
    """:func:`plot_profiles`, plus an s-t panel below when ``st_panel`` (the paper's Fig. 4 + s-t).

    One legend below all panels, the title wrapped above them.
    """
    if not st_panel:
        return plot_profiles(results, title=title, legend="figure")[0]
    fig = plt.figure(figsize=(7.0, 10.0), layout="constrained")
    gs = fig.add_gridspec(4, 1, height_ratios=[1, 1, 1, 0.95])
    ax0 = fig.add_subplot(gs[0])
    axes = [ax0, fig.add_subplot(gs[1], sharex=ax0), fig.add_subplot(gs[2], sharex=ax0)]
    plot_profiles(results, axes=axes, legend=None)
    _, ax_st = plot_st(results, ax=fig.add_subplot(gs[3]), legend=None)
    finish_figure(fig, [*axes, ax_st], title)
    return fig


def save_figure(fig, path: str | Path, *, pdf: bool = False) -> list[Path]:
    """Save ``fig`` as PNG at ``path`` (and a PDF beside it); atomic; closes the figure.

    Metadata that changes between runs (creation date) is left out, so the files are
    reproducible.
    """
    path = Path(path)
    fmt = path.suffix.lstrip(".") or "png"
    meta = {"Software": None} if fmt == "png" else None
    written = [atomic_write(path, lambda tmp: fig.savefig(tmp, format=fmt, metadata=meta))]
    if pdf:
        pdf_path = path.with_suffix(".pdf")
        written.append(atomic_write(pdf_path, lambda tmp: fig.savefig(tmp, format="pdf",
                                                                      metadata={"CreationDate": None})))
    plt.close(fig)
    return written
