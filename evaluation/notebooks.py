"""Execute the notebooks headless: ``python -m evaluation.notebooks [--out DIR | --in-place] [paths]``.

Runs each notebook top to bottom with nbclient on the ``python3`` kernel, in the notebook's own
folder. With ``--out DIR`` the executed notebook (with outputs) is written to ``DIR`` (``make
notebooks``: ``out/notebooks/``, untracked, so that the tracked notebooks stay output-free and
a clone stays clean); with ``--in-place`` it is written back atomically; otherwise it is only
checked. The first failing notebook ends the run with exit status 1 and one
line on stderr naming the notebook and the failing cell.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Sequence

#: The notebooks folder of the repository.
NOTEBOOKS_DIR = Path(__file__).resolve().parent.parent / "notebooks"
CELL_TIMEOUT_S = 300
KERNEL = "python3"


class NotebookError(RuntimeError):
    """A notebook cell failed: ``notebook``, ``cell`` (0-based index among all cells) and the error text."""

    def __init__(self, notebook: Path, cell: int | None, message: str):
        self.notebook, self.cell = notebook, cell
        where = f"cell {cell}" if cell is not None else "setup"
        super().__init__(f"{notebook}: {where}: {message}")


def find_notebooks(paths: Sequence[str | Path] = ()) -> list[Path]:
    """The ``.ipynb`` files named (folders searched), or all of :data:`NOTEBOOKS_DIR`, sorted."""
    if not paths:
        paths = [NOTEBOOKS_DIR]
    found: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found += sorted(q for q in p.glob("*.ipynb") if not q.name.startswith("."))
        elif p.suffix == ".ipynb" and p.is_file():
            found.append(p)
        else:
            raise FileNotFoundError(f"no notebook at {p}")
    return found


def execute(path: str | Path, *, in_place: bool = False, timeout: int = CELL_TIMEOUT_S, kernel: str = KERNEL,
            out_dir: str | Path | None = None):
    """Run notebook ``path``; return the executed ``NotebookNode``; raise :class:`NotebookError`.

    The executed notebook is written back (``in_place``) or into ``out_dir`` under its own name."""
    import nbformat
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError, CellTimeoutError, DeadKernelError

    path = Path(path).resolve()
    nb = nbformat.read(path, as_version=4)
    os.environ.setdefault("MPLBACKEND", "Agg")  # inherited by the kernel
    client = NotebookClient(nb, timeout=timeout, kernel_name=kernel, allow_errors=False,
                            resources={"metadata": {"path": str(path.parent)}})
    current = {"cell": None, "first_line": ""}

    def on_start(cell, cell_index):
        current["cell"] = cell_index
        current["first_line"] = next((ln.strip() for ln in cell.source.splitlines() if ln.strip()), "")[:60]

    client.on_cell_start = on_start
    try:
        client.execute()
    except CellExecutionError as exc:
        lines = [ln for ln in str(exc).strip().splitlines() if ln.strip()]
        message = f"{exc.ename}: {exc.evalue}" if getattr(exc, "ename", None) else (lines[-1] if lines else "error")
        message = message.strip().splitlines()[0] if message.strip() else "error"
        raise NotebookError(path, current["cell"], f"{message} (cell starts: {current['first_line']!r})") from None
    except (CellTimeoutError, DeadKernelError, TimeoutError) as exc:
        raise NotebookError(path, current["cell"], f"{type(exc).__name__}: {str(exc).strip().splitlines()[0]}") \
            from None
    if in_place or out_dir is not None:
        from problems.files import atomic_write_text

        target = path if out_dir is None else Path(out_dir) / path.name
        atomic_write_text(target, nbformat.writes(nb) + "\n")
    return nb


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m evaluation.notebooks", description=__doc__.splitlines()[0])
    parser.add_argument("paths", nargs="*", help="notebooks or folders (default: notebooks/)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--in-place", action="store_true", help="write the outputs back into the notebooks")
    where.add_argument("--out", type=Path, help="write the executed notebooks (with outputs) into this folder")
    parser.add_argument("--timeout", type=int, default=CELL_TIMEOUT_S, help="seconds per cell (default 300)")
    args = parser.parse_args(argv)
    try:
        notebooks = find_notebooks(args.paths)
    except FileNotFoundError as exc:
        print(f"notebooks: error: {exc}", file=sys.stderr)
        return 2
    for nb in notebooks:
        try:
            execute(nb, in_place=args.in_place, timeout=args.timeout, out_dir=args.out)
        except NotebookError as exc:
            print(f"notebooks: error: {exc}", file=sys.stderr)
            return 1
        done = f"wrote {args.out / nb.name}" if args.out else ("executed" if args.in_place else "ok")
        print(f"{done} {'' if args.out else nb}".rstrip(), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
