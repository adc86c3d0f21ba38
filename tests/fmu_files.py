"""FMU files the tests make from the zoo's: a variable's declarations changed as a tool export
would have them."""

from __future__ import annotations

import contextlib
import zipfile

from plant_models.fmus import build_fmu


def tank_declaring(tmp_path, variable: str, attributes: str, name: str = "declared.fmu"):
    """The tank FMU whose ``variable`` declares ``attributes`` (unit, min, max, nominal) on its
    Real element."""
    with zipfile.ZipFile(build_fmu("tank", 2)) as z:
        items = {n: z.read(n) for n in z.namelist()}
    md = items["modelDescription.xml"].decode()
    at = md.index("<Real", md.index(f'name="{variable}"'))
    items["modelDescription.xml"] = (md[:at] + f"<Real {attributes}" + md[at + 5 :]).encode()
    out = tmp_path / name
    with zipfile.ZipFile(out, "w") as z:
        for n, data in items.items():
            z.writestr(n, data)
    return out


FAIL_ERROR, FAIL_DISCARD, FAIL_NAN, FAIL_SEGFAULT = 1, 2, 3, 4
"""The faulty FMU's ``fail_mode``: doStep returns error, discard, the output turns NaN, or the
instance dereferences a null pointer."""


def failing(version: int = 2, *, step_size: float | None = None, **parameters):
    """The faulty FMU driven through ``u[0]``, failing as ``parameters`` say (``fail_step``,
    ``fail_mode``, ``fail_seed``: the seed whose instance fails, all if not given)."""
    from esn_fmu.fmu import FmuPlantConfig

    return FmuPlantConfig(
        path=build_fmu("faulty", version), inputs="u[0]", step_size=step_size, parameters=parameters
    )


@contextlib.contextmanager
def opened(name: str, version: int, *, binding: bool = False):
    """The catalogue's FMU ``name`` of FMI ``version`` opened (extracted); with ``binding``, its
    co-simulation library loaded too: ``(archive, binding)``, unloaded after."""
    from esn_fmu.fmu import open_fmu
    from esn_fmu.fmu.bindings import load_binding

    with open_fmu(build_fmu(name, version)) as archive:
        if not binding:
            yield archive
            return
        loaded = load_binding(
            archive, False, archive.model_description.coSimulation.modelIdentifier
        )
        try:
            yield archive, loaded
        finally:
            loaded.unload()


def archive_fixture(name: str, version: int, *, fixture: str):
    """A module-scoped pytest fixture named ``fixture``: the catalogue's FMU ``name`` of FMI
    ``version`` opened for the module's tests."""
    import pytest

    @pytest.fixture(scope="module", name=fixture)
    def _archive():
        with opened(name, version) as archive:
            yield archive

    return _archive
