"""Every notebook runs clean from a fresh kernel (with few seeds), and is committed reviewable."""

from __future__ import annotations

from pathlib import Path

import jupytext
import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).resolve().parents[2] / "notebooks").glob("*.ipynb"))
SMALL = {"SEEDS": 3, "SWEEP_SEEDS": 2, "SWEEP_STEPS": 1500, "STEPS": 600}


def test_there_are_four_notebooks():
    assert [p.stem for p in NOTEBOOKS] == [
        *"01_reproduce_figures 02_training_data_distributions 03_fmu_plant 04_mimo".split(),
    ]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_the_notebook_is_committed_without_outputs_and_paired_with_its_text_version(path):
    nb = nbformat.read(path, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None, f"{path.name} has outputs"
    text = jupytext.read(path.with_suffix(".py"))
    assert [c.source for c in text.cells] == [c.source for c in nb.cells], (
        f"{path.name} and its .py differ"
    )


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_the_notebook_runs_from_a_fresh_kernel(path, tmp_path):
    nb = nbformat.read(path, as_version=4)
    params = [c for c in nb.cells if "parameters" in c.metadata.get("tags", [])]
    assert len(params) == 1, "one cell tagged 'parameters' sets the number of seeds"
    lines = []
    for line in params[0].source.splitlines():
        name = line.split("=")[0].strip()
        lines.append(f"{name} = {SMALL[name]!r}" if name in SMALL else line)
    params[0].source = "\n".join(lines) + f"\nOUT = {str(tmp_path / 'out')!r}\n"
    NotebookClient(
        nb, timeout=900, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    ).execute()
    errors = [
        o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"
    ]
    assert not errors


PUBLISHED = Path(__file__).resolve().parents[2] / "docs" / "notebooks"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_the_published_copy_is_the_notebook_executed_with_its_figures(path):
    """docs/notebooks holds each notebook executed at its default size (esn-fmu
    publish-notebooks): the same cells as its source (a stale copy fails here), every output
    kept, no error, its figures inline."""
    from analysis.notebooks import NOTE_MARK

    source = nbformat.read(path, as_version=4)
    published = nbformat.read(PUBLISHED / path.name, as_version=4)
    note, *cells = published.cells
    assert note.cell_type == "markdown" and NOTE_MARK in note.source and " s**" in note.source
    assert [c.source for c in cells] == [c.source for c in source.cells]
    outputs = [o for c in cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    assert any("image/png" in o.get("data", {}) for o in outputs), "no figure in the published copy"
    assert all(
        c.execution_count is not None for c in cells if c.cell_type == "code" and c.source.strip()
    )
    index = (PUBLISHED / "README.md").read_text()
    assert f"[{path.name}]({path.name})" in index
