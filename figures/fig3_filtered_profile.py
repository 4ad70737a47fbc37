"""Fig. 3: result of velocity-limit filtering and jerk filtering (the paper's filter figure).

The original speed limit, the obstacle-filtered limit (Algorithm 1) and the jerk-filtered
velocity (Algorithm 2, ``min`` of the forward and backward passes), which the filtered LP uses
as both its ceiling and the reference velocity of its linearised jerk constraint.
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
    fig, ax = plt.subplots(figsize=(7.5, 4.0), layout="constrained")
    ax.plot(s, problem.v_limit, label="original limit $v_{\\max}$", **LIMIT_STYLE)
    ax.plot(s, v_hat, label="obstacle-filtered limit $\\hat v_{\\max}$", **{**OBSTACLE_STYLE, "linewidth": 1.6})
    ax.plot(s, jf.v_f, label="jerk-filtered limit $v_f$ = min(forward, backward)",
            **{**FILTERED_STYLE, "linestyle": "-", "linewidth": 2.0})
    ax.set_xlim(s[0], s[-1])
    ax.set_ylim(0, float(np.max(problem.v_limit)) * 1.12)
    ax.set_xlabel("arc length $s$ [m]")
    ax.set_ylabel("velocity [m/s]")
    fig.suptitle(f"Fig. 3 - velocity-limit filtering and jerk filtering ({SCENARIO} scenario)", fontsize=10)
    figure_legend(fig, [ax], ncol=3)
    return save(fig, out_dir, "fig3_filtered_profile")


if __name__ == "__main__":
    run(main)
