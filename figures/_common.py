"""Helpers shared by the figure scripts: where files go, how a script is run from the shell."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Callable, Iterable

# Agg for the command line, only where no backend was chosen: a notebook that imports a figure
# script keeps its inline backend (matplotlib.use("Agg") here hid notebook 01's figures).
if "matplotlib.pyplot" not in sys.modules:
    os.environ.setdefault("MPLBACKEND", "Agg")

from evaluation.plots import save_figure  # noqa: E402

#: The folder the scripts write into by default (this package's folder).
FIGURES_DIR = Path(__file__).resolve().parent
#: The repository root (paths are printed relative to it).
ROOT = FIGURES_DIR.parent
#: The five scenarios of the authors' public code.
PUBLIC_SCENARIOS = ("normal", "accelerate", "stop", "wait", "zero_maximum")


def filtered(scenario: str):
    """``(problem, v_hat, jerk)``: a built-in scenario through both pre-filters of the LP (the
    default, safe obstacle model's first pass)."""
    from formulations.base import obstacle_limit
    from problems.jerk_filter import jerk_filter_problem
    from problems.scenario import load_scenario

    problem = load_scenario(scenario)
    v_hat = obstacle_limit(problem).v_hat
    return problem, v_hat, jerk_filter_problem(problem, v_hat)


def out_path(out_dir: str | Path | None, name: str) -> Path:
    """``out_dir / name`` (``out_dir`` created; the figures folder when ``None``)."""
    folder = Path(FIGURES_DIR if out_dir is None else out_dir)
    folder.mkdir(parents=True, exist_ok=True)
    return folder / name


def save(fig, out_dir: str | Path | None, stem: str) -> list[Path]:
    """Write ``fig`` as ``stem.png`` and ``stem.pdf`` (closes it)."""
    return save_figure(fig, out_path(out_dir, f"{stem}.png"), pdf=True)


def display(path: Path) -> str:
    """``path`` relative to the repository root when inside it."""
    path = Path(path).resolve()
    try:
        return str(path.relative_to(ROOT))
    except ValueError:
        return str(path)


def run(main: Callable[..., Iterable[Path]]) -> None:
    """Entry point of ``python -m figures.<script>``: run ``main`` and list the files."""
    for path in main():
        print(f"wrote {display(path)}")
    sys.stdout.flush()
