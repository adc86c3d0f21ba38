"""The layers hold (docs/architecture.md): import-linter's contracts, and no module imports its
own package."""

from __future__ import annotations

from pathlib import Path

import grimp

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("esn_fmu", "plant_models", "analysis")


def test_the_import_contracts_are_kept(capsys, monkeypatch):
    from importlinter.cli import lint_imports

    monkeypatch.chdir(ROOT)
    code = lint_imports(config_filename=str(ROOT / "pyproject.toml"), no_cache=True)
    out = capsys.readouterr().out
    assert code == 0, out
    assert "4 kept, 0 broken" in out


def test_the_method_registry_imports_no_module_of_ours_and_only_the_standard_library():
    import ast
    import sys

    graph = grimp.build_graph(*PACKAGES)
    assert graph.find_modules_directly_imported_by("esn_fmu.methods") == set()
    tree = ast.parse((ROOT / "esn_fmu" / "methods.py").read_text())
    imported = {
        alias.name.split(".")[0]
        for node in ast.walk(tree)
        if isinstance(node, ast.Import)
        for alias in node.names
    }
    imported |= {
        node.module.split(".")[0]
        for node in ast.walk(tree)
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0
    }
    assert imported - {"__future__"} <= set(sys.stdlib_module_names) | {"numpy"}


def test_no_module_imports_a_package_that_contains_it():
    """``from . import __version__`` in a submodule is a cycle through the package's
    ``__init__``."""
    graph = grimp.build_graph(*PACKAGES)
    offenders = []
    for module in graph.modules:
        ancestors = {".".join(module.split(".")[:i]) for i in range(1, module.count(".") + 1)}
        offenders += [
            (module, imported)
            for imported in graph.find_modules_directly_imported_by(module)
            if imported in ancestors
        ]
    assert offenders == []


def test_the_core_reads_no_analysis_and_plant_models_reads_nothing_of_ours():
    graph = grimp.build_graph(*PACKAGES)
    assert not graph.find_shortest_chains(importer="esn_fmu", imported="analysis")
    for other in ("esn_fmu", "analysis"):
        assert not graph.find_shortest_chains(importer="plant_models", imported=other)


def test_the_hyperparameter_names_have_one_owner():
    """Draws, validation, the seed table and its Parquet schema all follow ``HYPER_NAMES``."""
    from dataclasses import fields

    from esn_fmu import RunConfig, simulate
    from esn_fmu.controller import HyperDraws
    from esn_fmu.hyper import HYPER_NAMES, HYPER_RANGES
    from esn_fmu.logs import SEED_SCHEMA

    assert tuple(f.name for f in fields(HyperDraws)) == HYPER_NAMES == tuple(HYPER_RANGES)
    assert tuple(SEED_SCHEMA.names[1 : 1 + len(HYPER_NAMES)]) == HYPER_NAMES
    table = simulate(RunConfig(method="fb", steps=10), [0]).seed_table
    assert tuple(table.columns) == tuple(SEED_SCHEMA.names)


def test_the_controller_state_reaches_the_kernels_as_four_named_groups():
    import inspect

    from esn_fmu import kernel
    from esn_fmu.controller import init_controller
    from esn_fmu.config import ControllerConfig
    from esn_fmu.state import Fixed, Histories, Learned, Scratch

    state, _ = init_controller(ControllerConfig(reservoir_size=5, tap_size=2), [0, 1, 2])
    assert [type(g) for g in state.groups()] == [Fixed, Learned, Histories, Scratch]
    for group in state.groups():  # batch axis first in every array
        assert all(a.shape[0] == 3 for a in group), type(group).__name__
    for fn in (kernel.controller_step_batch, kernel.fused_block):
        params = list(inspect.signature(fn.py_func).parameters)
        assert params[params.index("fixed") : params.index("fixed") + 4] == [
            *"fixed learned hist scratch".split(),
        ]
        assert len(params) <= 17, fn.__name__


def test_a_run_is_planned_once_and_its_body_stays_short():
    """esn_fmu.run resolves its keywords into a RunPlan (RunOptions has a field for each of its
    execution keywords, by name) and executes it in named steps: its own body is at most 40
    lines."""
    import ast
    import inspect
    from dataclasses import fields

    from esn_fmu import runner
    from esn_fmu.plan import RunOptions

    parameters = inspect.signature(runner.run).parameters
    for f in fields(RunOptions):
        assert f.name in parameters and parameters[f.name].default == f.default, f.name
    (node,) = [
        n
        for n in ast.parse(inspect.getsource(runner)).body
        if isinstance(n, ast.FunctionDef) and n.name == "run"
    ]
    first = node.body[1] if isinstance(node.body[0], ast.Expr) else node.body[0]
    assert node.end_lineno - first.lineno + 1 <= 40
    assert "locals()" not in inspect.getsource(runner)  # every keyword named, none read by name


def test_no_import_inside_a_function_repeats_a_module_its_file_imports_at_the_top():
    """An import inside a function is for a module its file does not import at the top (an
    optional dependency, a cycle): one that repeats a top-level import is a second place to keep."""
    import ast

    repeated = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            tree = ast.parse(path.read_text())
            top = {(n.module, n.level) for n in tree.body if isinstance(n, ast.ImportFrom)}
            top |= {(a.name, 0) for n in tree.body if isinstance(n, ast.Import) for a in n.names}
            for function in ast.walk(tree):
                if not isinstance(function, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    continue
                for node in ast.walk(function):
                    if isinstance(node, ast.ImportFrom) and (node.module, node.level) in top:
                        repeated.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.module}")
                    if isinstance(node, ast.Import):
                        repeated += [
                            f"{path.relative_to(ROOT)}:{node.lineno} {a.name}"
                            for a in node.names
                            if (a.name, 0) in top
                        ]
    assert repeated == []


def _mirrors(module_path: Path) -> tuple[str, Path]:
    """A module's dotted name and the test file of its name (``tests/<its folder>/test_<name>.py``;
    a package's is named after its folder)."""
    parts = module_path.relative_to(ROOT).with_suffix("").parts
    if parts[-1] == "__init__":
        parts, folder = parts[:-1], parts[:-2]
    else:
        folder = parts[:-1]
    return ".".join(parts), ROOT / "tests" / Path(*folder) / f"test_{parts[-1].lstrip('_')}.py"


def _imports(test_file: Path, module: str) -> bool:
    """Whether ``test_file`` imports ``module`` (or a name from it) anywhere in it."""
    import ast

    package, _, name = module.rpartition(".")
    for node in ast.walk(ast.parse(test_file.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module is not None:
            if node.module == module or (
                node.module == package and any(a.name == name for a in node.names)
            ):
                return True
        if isinstance(node, ast.Import) and any(a.name == module for a in node.names):
            return True
    return False


def test_most_modules_have_a_test_file_of_their_name_that_imports_them():
    """Tests mirror the packages by content: at least 80 % of the modules over 60 lines have a
    test file of their name that imports the module it is named after."""
    modules = [
        path
        for package in PACKAGES
        for path in sorted((ROOT / package).rglob("*.py"))
        if "__pycache__" not in path.parts
        and sum(1 for line in path.read_text().splitlines() if line.strip()) > 60
    ]
    mirrored = [p for p in modules if (lambda m, t: t.is_file() and _imports(t, m))(*_mirrors(p))]
    missing = sorted(_mirrors(p)[0] for p in modules if p not in mirrored)
    assert len(mirrored) >= 0.8 * len(modules), f"{len(mirrored)} of {len(modules)}: {missing}"


def test_no_two_test_files_share_a_name():
    """The tests are imported by their file's name (no packages): two test_x.py in two folders
    stop the whole collection."""
    tests = Path(__file__).resolve().parents[1]
    names = [p.name for p in tests.rglob("test_*.py")]
    assert sorted({n for n in names if names.count(n) > 1}) == []
