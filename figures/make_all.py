"""Run every figure and table script: ``python -m figures.make_all`` (``make figures``).

Prints one line per file written and stops at the first failure with a non-zero exit status.
"""

from __future__ import annotations

import importlib
import sys
import time
import traceback
from pathlib import Path
from typing import Sequence

from ._common import display

#: The scripts, in order (modules of this package with a ``main(out_dir=None)``).
SCRIPTS = (
    "fig1_velocity_limit_filter",
    "fig2_jerk_filter",
    "fig3_filtered_profile",
    "fig4_compare",
    "table_timing",
    "scenarios",
    "closed_loop",
    "sweep_summary",
    "table_claims",
)


def make_all(out_dir: str | Path | None = None, scripts: Sequence[str] = SCRIPTS) -> list[Path]:
    """Run ``scripts`` in order; raise on the first failure."""
    written: list[Path] = []
    for name in scripts:
        module = importlib.import_module(f"figures.{name}")
        for path in module.main(out_dir=out_dir):
            print(f"wrote {display(path)}", flush=True)
            written.append(Path(path))
    return written


def main(argv: Sequence[str] | None = None) -> int:
    t0 = time.perf_counter()
    for name in SCRIPTS:
        try:
            make_all(scripts=(name,))
        except Exception as exc:  # noqa: BLE001 - report which script failed, then stop
            traceback.print_exc()
            print(f"figures: error: {name} failed: {type(exc).__name__}: {exc}", file=sys.stderr)
            return 1
    print(f"figures: done in {time.perf_counter() - t0:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
