"""docs/architecture.md is drawn from the code: every module it names exists, every module of
ours is named there, the plant protocol's members and the commands are the code's own."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOC = (ROOT / "docs" / "architecture.md").read_text()
PACKAGES = ("esn_fmu", "plant_models", "analysis")


def _modules() -> list[str]:
    """Every module of ours as a dotted name (packages by their folder; private modules too)."""
    found = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            if "__pycache__" in path.parts or path.parent.name in ("tests",):
                continue
            parts = path.relative_to(ROOT).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            found.append(".".join(parts))
    return found


DIAGRAM = DOC.split("```")[1]


def _named(module: str) -> bool:
    """Whether the doc names ``module``: its dotted name or its path, its file or its name in
    code (`` `name` ``, `` `name.py` ``), or its name as a word in the diagram."""
    path = module.replace(".", "/")
    if module in DOC or f"{path}.py" in DOC or f"{path}/" in DOC:
        return True
    name = module.rsplit(".", 1)[-1]
    if f"`{name}`" in DOC or f"`{name}.py`" in DOC or f"`{name}/`" in DOC:
        return True
    return re.search(rf"(?<![\w.]){re.escape(name)}(?![\w])", DIAGRAM) is not None


@pytest.mark.parametrize("module", _modules())
def test_every_module_of_ours_is_named_in_the_architecture(module):
    assert _named(module), f"docs/architecture.md does not name {module}"


def test_every_module_the_architecture_names_exists():
    modules = set(_modules())
    named = set(re.findall(r"`((?:esn_fmu|plant_models|analysis)(?:\.[a-z_0-9]+)+)", DOC))
    paths = re.findall(r"`((?:esn_fmu|plant_models|analysis)/[\w/]+)\.py`", DOC)
    named |= {p.replace("/", ".") for p in paths}
    missing = sorted(
        name
        for name in named
        if name not in modules and name.rsplit(".", 1)[0] not in modules  # module.attribute
    )
    assert missing == []


def test_the_plant_protocols_members_are_the_ones_the_architecture_lists():
    from esn_fmu.protocol import PLANT_MEMBERS

    (listed,) = re.findall(r"declares every member the core calls on a plant:\s*(.*?);", DOC, re.S)
    assert sorted(re.findall(r"`(\w+)`", listed)) == sorted(PLANT_MEMBERS)


def test_the_commands_are_the_ones_the_architecture_lists():
    from esn_fmu.cli import make_parser

    commands = set(make_parser()._subparsers._group_actions[0].choices)
    (paragraph,) = [p for p in DOC.split("\n\n") if "is a module per command" in p]
    assert commands <= set(re.findall(r"`([\w-]+)`", paragraph)), commands
