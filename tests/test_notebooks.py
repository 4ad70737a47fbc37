"""Every notebook in notebooks/ runs top to bottom on a real Jupyter kernel (nbclient)."""

from __future__ import annotations

import pytest

pytest.importorskip("nbclient")
pytest.importorskip("nbformat")

from evaluation.notebooks import NOTEBOOKS_DIR, NotebookError, execute, find_notebooks  # noqa: E402

NOTEBOOKS = find_notebooks([NOTEBOOKS_DIR])


def test_there_are_notebooks():
    assert {p.name for p in NOTEBOOKS} >= {"01_reproduce_paper.ipynb", "02_scenarios.ipynb", "03_extend.ipynb",
                                           "04_closed_loop.ipynb", "05_sweep.ipynb"}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs(path):
    import nbformat

    committed = nbformat.read(path, as_version=4)
    assert all(not c.get("outputs") for c in committed.cells if c.cell_type == "code"), \
        f"{path.name} is committed with outputs: strip them (python notebooks/make_notebooks.py)"
    try:
        nb = execute(path, in_place=False)
    except NotebookError as exc:
        pytest.fail(str(exc))
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.output_type == "error"]
    # its figures are shown inline (no cell switched matplotlib to a file-only backend): every
    # cell that draws shows an image
    assert any("image/png" in o.get("data", {}) for o in outputs), f"{path.name} shows no figure inline"
    import re

    draws = re.compile(r"\bplot_\w+\(|\bplt\.(subplots|figure|plot)\(|\.plot\(")
    for k, cell in enumerate(nb.cells):
        if cell.cell_type == "code" and draws.search(cell.source):
            images = [o for o in cell.get("outputs", []) if "image/png" in o.get("data", {})]
            assert images, f"{path.name}: cell {k} draws a figure but shows none inline: {cell.source[:80]!r}"


def test_failing_cell_is_named(tmp_path):
    import nbformat
    from nbformat.v4 import new_code_cell, new_notebook

    path = tmp_path / "broken.ipynb"
    nb = new_notebook(cells=[new_code_cell("x = 1"), new_code_cell("raise ValueError('boom')")])
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nbformat.write(nb, path)
    with pytest.raises(NotebookError) as info:
        execute(path)
    assert info.value.cell == 1
    assert "broken.ipynb" in str(info.value) and "ValueError: boom" in str(info.value)
