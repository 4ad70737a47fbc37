"""Fig. 1: the velocity-limit filter in the s-t plane (paper Section III.A, Algorithm 1).

The ego vehicle's reference trajectory at the original speed limit runs into the obstacle that
cuts in at ``t_in``; the filter lowers the limit to ``v_alpha`` where the gap first drops below
``d_alpha`` (at ``s_alpha``) and to the obstacle's speed ``v_beta`` where it drops below
``d_beta`` (at ``s_beta``). Right: the same limits against arc length.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from evaluation.plots import LIMIT_STYLE, OBSTACLE_STYLE, OBSTACLE_TRACK_STYLE
from problems.obstacle_filter import reference_times, velocity_limit_filter
from problems.scenario import load_scenario

from ._common import run, save

SCENARIO = "paper"


def main(out_dir: str | Path | None = None) -> list[Path]:
    problem = load_scenario(SCENARIO)
    s = problem.s
    filt = velocity_limit_filter(problem)
    t_orig = reference_times(s, problem.v_limit)
    t_low = filt.t_ref
    obs = problem.obstacles[0]
    ev = filt.events[0]

    fig, (ax, ax_v) = plt.subplots(1, 2, figsize=(10.0, 4.4), layout="constrained",
                                   gridspec_kw={"width_ratios": [1.35, 1]})
    ax.plot(t_orig, s, color="tab:gray", linewidth=1.6, label="ego at the original limit $v_{\\max}$")
    ax.plot(t_low, s, color="tab:green", linewidth=1.8, label="ego at the lowered limit $\\hat v_{\\max}$")
    # the paper's caption: the obstacle in red, the ego vehicle at the lowered limit in green
    ax.plot([obs.t_in, obs.t_out], [obs.s_in, obs.s_out], label="obstacle $s_{obs}(t)$",
            **{**OBSTACLE_TRACK_STYLE, "color": "tab:red"})
    if ev.s_alpha is not None:
        ax.plot([ev.t_alpha, obs.t_out], [ev.s_alpha, obs.s_out], color="tab:green", linestyle=":",
                linewidth=1.2, label=f"aim: $v_\\alpha$ = {ev.v_alpha:.2f} m/s reaches $s_{{out}}$ at $t_{{out}}$")
    t_hi = max(obs.t_out, float(t_low[-1])) * 1.04
    for tag, s_at, t_at, d, color in (("alpha", ev.s_alpha, ev.t_alpha, problem.d_alpha, "tab:orange"),
                                      ("beta", ev.s_beta, ev.t_beta, problem.d_beta, "tab:brown")):
        if s_at is None:
            continue
        ax.axhline(s_at, color=color, linewidth=0.9, linestyle="--")
        ax.text(0.2, s_at - 0.3, f"$s_\\{tag}$ = {s_at:.1f} m", color=color, fontsize=8, va="top")
        ax.plot([t_at], [s_at], "o", color=color, markersize=5)
        ax.annotate("", xy=(t_at, s_at + d), xytext=(t_at, s_at),
                    arrowprops=dict(arrowstyle="<->", color=color, linewidth=1.3, shrinkA=0, shrinkB=0))
        if tag == "alpha":
            ax.text(t_at - 0.12, s_at + 0.5 * d, f"$d_\\alpha$ = {d:g} m", color=color, fontsize=8,
                    va="center", ha="right")
        else:  # little room between the two trajectories: a label below, with a leader line
            ax.annotate(f"$d_\\beta$ = {d:g} m", xy=(t_at, s_at + 0.5 * d), xytext=(t_at + 0.5, s_at - 2.2),
                        color=color, fontsize=8, arrowprops=dict(arrowstyle="-", color=color, linewidth=0.8))
    ax.set_xlim(0, t_hi)
    ax.set_ylim(s[0], s[-1] + 1.0)
    ax.set_xlabel("time $t$ [s]")
    ax.set_ylabel("arc length $s$ [m]")
    ax.set_title("s-t plane", fontsize=9)
    ax.legend(loc="lower right", fontsize=7)

    ax_v.plot(s, problem.v_limit, label="original limit $v_{\\max}$", **LIMIT_STYLE)
    ax_v.plot(s, filt.v_hat, label="lowered limit $\\hat v_{\\max}$", **OBSTACLE_STYLE)
    for tag, s_at, color in (("alpha", ev.s_alpha, "tab:orange"), ("beta", ev.s_beta, "tab:brown")):
        if s_at is not None:
            ax_v.axvline(s_at, color=color, linewidth=0.9, linestyle="--", label=f"$s_\\{tag}$")
    ax_v.set_xlim(s[0], s[-1])
    ax_v.set_ylim(0, float(np.max(problem.v_limit)) * 1.25)
    ax_v.set_xlabel("arc length $s$ [m]")
    ax_v.set_ylabel("speed limit [m/s]")
    ax_v.set_title("speed limit along the path", fontsize=9)
    ax_v.legend(loc="upper right", fontsize=7, ncol=2)
    fig.suptitle(
        f"Fig. 1 - velocity-limit filter ({SCENARIO} scenario)\n"
        f"obstacle on the path at s = {obs.s_in:g} m during t = {obs.t_in:g}-{obs.t_out:g} s at v = {obs.v:g} m/s; "
        f"$d_\\alpha$ = {problem.d_alpha:g} m, $d_\\beta$ = {problem.d_beta:g} m", fontsize=10)
    return save(fig, out_dir, "fig1_velocity_limit_filter")


if __name__ == "__main__":
    run(main)
