"""Fig. 2: the forward and the backward pass of the jerk filter (paper Section III.B, Algorithm 2).

Left: the forward pass from the initial state accelerates under ``a_max``/``j_max`` and is
clipped (acceleration reset) where it reaches the speed limit. Right: the backward pass, run
from the end of the path under the same limit with ``a_min``/``j_min``, and the filtered
velocity ``v_f`` (their minimum, met with the initial state). The input limit is the
obstacle-filtered limit of the paper scenario.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from evaluation.plots import FILTERED_STYLE, LIMIT_STYLE, OBSTACLE_STYLE, figure_legend

from ._common import filtered, run, save

SCENARIO = "paper"


def main(out_dir: str | Path | None = None) -> list[Path]:
    problem, v_hat, jf = filtered(SCENARIO)
    s = problem.s
    fig, axes = plt.subplots(2, 2, figsize=(10.0, 5.6), sharex=True, sharey="row", layout="constrained")
    passes = (("forward pass (from $v_0, a_0$; $a_{\\max}, j_{\\max}$)", jf.v_forward, jf.a_forward, "tab:blue"),
              ("backward pass (from the end; $a_{\\min}, j_{\\min}$)", jf.v_backward, jf.a_backward, "tab:red"))
    for col, (name, v, a, color) in enumerate(passes):
        ax_v, ax_a = axes[0, col], axes[1, col]
        ax_v.plot(s, problem.v_limit, label="speed limit $v_{\\max}$", **LIMIT_STYLE)
        ax_v.plot(s, v_hat, label="obstacle-filtered limit $\\hat v_{\\max}$ (input)", **OBSTACLE_STYLE)
        if col == 1:
            ax_v.plot(s, jf.v_forward, color="tab:blue", linewidth=1.0, alpha=0.45, label="forward pass")
            ax_v.plot(s, jf.v_f, label="jerk-filtered $v_f$ (LP ceiling)", **FILTERED_STYLE)
        ax_v.plot(s, v, color=color, linewidth=1.8, label=name.split(" (")[0])
        ax_a.plot(s, a, color=color, linewidth=1.6)
        ax_a.plot(s, problem.a_max, label="acceleration limits", **LIMIT_STYLE)
        ax_a.plot(s, problem.a_min, **LIMIT_STYLE)
        ax_v.set_title(name, fontsize=9)
        ax_a.set_xlabel("arc length $s$ [m]")
        ax_a.set_xlim(s[0], s[-1])
    axes[0, 0].set_ylabel("velocity $v$ [m/s]")
    axes[1, 0].set_ylabel("acceleration $a$ [m/s$^2$]")
    axes[0, 0].set_ylim(0, float(np.max(problem.v_limit)) * 1.12)
    amax = max(float(np.max(problem.a_max)), -float(np.min(problem.a_min)))
    axes[1, 0].set_ylim(-1.25 * amax, 1.25 * amax)
    fig.suptitle(f"Fig. 2 - jerk filter on the {SCENARIO} scenario: forward and backward passes over the speed limit\n"
                 f"(a in [{problem.a_min[0]:g}, {problem.a_max[0]:g}] m/s$^2$, "
                 f"j in [{problem.j_min[0]:g}, {problem.j_max[0]:g}] m/s$^3$, v0 = {problem.v0:g} m/s)", fontsize=10)
    figure_legend(fig, axes, ncol=3)
    return save(fig, out_dir, "fig2_jerk_filter")


if __name__ == "__main__":
    run(main)
