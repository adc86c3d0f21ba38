"""Executed copies of the notebooks, with their figures and tables, for readers who do not run them.

``esn-fmu publish-notebooks --out docs/notebooks`` runs every notebook of ``notebooks/`` from a
fresh kernel at its default size (the ``parameters`` cell as committed), in a temporary working
directory, and writes the executed notebook (outputs kept) to ``--out`` with a first cell that
says when, with which version and in how many seconds it ran, plus an index ``README.md`` with
the run times. The ``.py`` sources stay the truth; a test checks the published copies have the
same cells as the sources, so a stale copy fails the suite.
"""

from __future__ import annotations

import datetime
import shutil
import tempfile
import time
from pathlib import Path

from esn_fmu import __version__
from esn_fmu.errors import ConfigError, OutputError
from esn_fmu.tempfiles import owned_prefix

__all__ = [
    "NOTEBOOKS",
    "PUBLISHED_NOTEBOOKS",
    "notebook_sources",
    "publish_notebooks",
    "executed_note",
]

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
"""The notebooks' sources (a checkout of the repository): ``*.py`` (jupytext) paired with
``*.ipynb``."""
PUBLISHED_NOTEBOOKS = Path(__file__).resolve().parents[1] / "docs" / "notebooks"
"""Where their executed copies are committed."""
NOTE_MARK = "<!-- executed-by-esn-fmu -->"


def notebook_sources(source: Path = NOTEBOOKS) -> list[Path]:
    notebooks = sorted(Path(source).glob("*.ipynb"))
    if not notebooks:
        raise OutputError(
            f"no notebooks in {str(source)!r} (they come with a checkout of the repository)"
        )
    return notebooks


def executed_note(name: str, seconds: float, when: str) -> str:
    """The first cell of an executed copy: what ran, when, how long."""
    return (
        f"{NOTE_MARK}\n*Executed by `esn-fmu publish-notebooks` on {when} with esn-fmu "
        f"{__version__}, at its "
        f"default size, from a fresh kernel: **{seconds:.0f} s**. The source is "
        f"[`notebooks/{Path(name).with_suffix('.py').name}`](../../notebooks/{Path(name).with_suffix('.py').name});"
        " this copy keeps its outputs.*"
    )


def publish_notebooks(
    out: str | Path = PUBLISHED_NOTEBOOKS, *, source: str | Path = NOTEBOOKS, timeout: float = 3600
) -> dict[str, float]:
    """Execute every notebook at its default size and write the executed copies to ``out``;
    returns the run time of each, in seconds."""
    try:
        import nbformat
        from nbclient import NotebookClient
    except ImportError as exc:
        raise ConfigError(
            "publish-notebooks needs nbclient and ipykernel: pip install -e '.[test]'"
        ) from exc
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    when = datetime.date.today().isoformat()
    times: dict[str, float] = {}
    for path in notebook_sources(Path(source)):
        notebook = nbformat.read(path, as_version=4)
        workdir = Path(tempfile.mkdtemp(prefix=owned_prefix(f"notebook-{path.stem}")))
        try:
            started = time.perf_counter()
            NotebookClient(
                notebook,
                timeout=timeout,
                kernel_name="python3",
                resources={"metadata": {"path": str(workdir)}},
            ).execute()
            times[path.name] = time.perf_counter() - started
        finally:
            shutil.rmtree(workdir, ignore_errors=True)
        notebook.cells.insert(
            0, nbformat.v4.new_markdown_cell(executed_note(path.name, times[path.name], when))
        )
        nbformat.write(notebook, out / path.name)
    lines = [
        "# The notebooks, executed",
        "",
        f"Made by `esn-fmu publish-notebooks --out docs/notebooks` on {when} (esn-fmu "
        f"{__version__}): each "
        "notebook run from a fresh kernel at its default size (its `parameters` cell as "
        "committed), outputs "
        "kept. Where a notebook shows results, the paper-strength ones come from the committed "
        "1,000-seed "
        "reproduction ([`docs/results`](../results/report.md)). The sources are `notebooks/*.py`.",
        "",
        "| notebook | run time at its default size |",
        "| --- | --- |",
    ]
    lines += [f"| [{name}]({name}) | {seconds:.0f} s |" for name, seconds in times.items()]
    (out / "README.md").write_text("\n".join(lines) + "\n")
    return times
