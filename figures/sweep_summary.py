"""A small sweep and its figure: ``sweep_summary.png/.pdf``.

``SCENARIOS`` generated scenarios of seed 0 (``problems.generator``) with ``lp``, ``qp`` and
``nlp`` at their default solvers, run by :func:`evaluation.sweep.sweep` on the local cores into a
temporary folder; the figure (:func:`evaluation.sweep_plots.plot_sweep`) shows no machine
time, so it is the same on every machine. ``jerkplan sweep`` runs the large ones.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from ._common import run, save

SCENARIOS = 48


def main(out_dir: str | Path | None = None, scenarios: int = SCENARIOS, seed: int = 0,
         workers: int | None = None) -> list[Path]:
    """Run the sweep and write the figure; ``workers`` as in :func:`evaluation.sweep.sweep`."""
    from evaluation.sweep import sweep
    from evaluation.sweep_plots import plot_sweep

    with tempfile.TemporaryDirectory(prefix="jerkplan-sweep-") as tmp:
        res = sweep(tmp, scenarios=scenarios, seed=seed, workers=workers, progress=False)
        fig = plot_sweep(res.rows, title=f"sweep: {scenarios} generated scenarios (seed {seed}), lp / qp / nlp")
    return save(fig, out_dir, "sweep_summary")


if __name__ == "__main__":
    run(main)
