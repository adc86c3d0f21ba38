"""The layers hold (docs/architecture.md): import-linter's contracts, and no module imports its own package."""

from __future__ import annotations

from pathlib import Path

import grimp

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("esn_fmu", "plant_models", "analysis")


def test_the_import_contracts_are_kept(capsys, monkeypatch):
    from importlinter.cli import lint_imports

    monkeypatch.chdir(ROOT)
    code = lint_imports(config_filename=str(ROOT / "pyproject.toml"), no_cache=True)
    out = capsys.readouterr().out
    assert code == 0, out
    assert "3 kept, 0 broken" in out


def test_no_module_imports_a_package_that_contains_it():
    """``from . import __version__`` in a submodule is a cycle through the package's ``__init__``."""
    graph = grimp.build_graph(*PACKAGES)
    offenders = []
    for module in graph.modules:
        ancestors = {".".join(module.split(".")[:i]) for i in range(1, module.count(".") + 1)}
        offenders += [(module, imported) for imported in graph.find_modules_directly_imported_by(module)
                      if imported in ancestors]
    assert offenders == []


def test_the_core_reads_no_analysis_and_plant_models_reads_nothing_of_ours():
    graph = grimp.build_graph(*PACKAGES)
    core_to_analysis = graph.find_shortest_chains(importer="esn_fmu", imported="analysis")
    assert {chain[0] for chain in core_to_analysis} <= {"esn_fmu.cli"}  # the command line sits above both
    for other in ("esn_fmu", "analysis"):
        assert not graph.find_shortest_chains(importer="plant_models", imported=other)
