"""What every FMI binding shares (esn_fmu.fmu._binding and esn_fmu.fmu.bindings): the library found
and loaded for the FMU's version, statuses named, an FMU state serialized and put back."""

from __future__ import annotations

import numpy as np
import pytest

from esn_fmu.errors import FmuConfigError
from esn_fmu.fmu import open_fmu
from esn_fmu.fmu._binding import STATUS, library_path, status_name
from esn_fmu.fmu.bindings import BINDINGS, load_binding
from plant_models.fmus import build_fmu
from fmu_files import opened


def test_statuses_are_named_as_the_standard_names_them():
    assert STATUS == ("ok", "warning", "discard", "error", "fatal", "pending")
    assert [status_name(s) for s in (0, 3, 4)] == ["ok", "error", "fatal"]
    assert status_name(9) == "status 9" and status_name(-1) == "status -1"


def test_the_library_is_the_platforms_binary_of_the_model_identifier(tmp_path):
    folder = tmp_path / "binaries" / "linux64"
    folder.mkdir(parents=True)
    assert library_path(tmp_path, "linux64", "m") == folder / "m.so"  # named even if missing
    (folder / "m.dylib").write_bytes(b"")
    assert library_path(tmp_path, "linux64", "m") == folder / "m.dylib"


@pytest.mark.parametrize("version", [1, 2, 3])
def test_each_version_has_its_binding(version):
    path = (
        build_fmu("tank", version, interface="cs") if version == 1 else build_fmu("tank", version)
    )
    with open_fmu(path) as archive:
        ident = archive.model_description.coSimulation.modelIdentifier
        binding = load_binding(archive, False, ident)
        try:
            assert type(binding) is BINDINGS[version] and binding.version == version
        finally:
            binding.unload()


def test_a_binary_that_cannot_be_loaded_is_refused_naming_the_fmu(tmp_path):
    with opened("tank", 2) as archive:
        library = library_path(
            archive.directory, "linux64", archive.model_description.coSimulation.modelIdentifier
        )
        library.write_bytes(b"not a shared object")
        with pytest.raises(FmuConfigError, match="tank-fmi2.fmu: its binary cannot be loaded"):
            load_binding(archive, False, archive.model_description.coSimulation.modelIdentifier)


def test_a_serialized_state_put_back_continues_the_instance_exactly():
    with opened("tank", 2, binding=True) as (archive, binding):
        comp = binding.instantiate("probe", archive.token, archive.directory / "resources")
        vr_u, vr_y = archive.variables["u"].valueReference, archive.variables["y"].valueReference
        try:
            binding.enter_initialization(comp, 0.0, None)
            binding.exit_initialization(comp)
            assert binding.set_values(comp, "Real", [vr_u], [0.7]) == 0

            def steps(t0, n):
                out = []
                for k in range(n):
                    binding.do_step(comp, t0 + k * 0.1, 0.1)
                    out.append(binding.get_values(comp, "Real", [vr_y], 1)[1][0])
                return out

            steps(0.0, 5)
            status, saved = binding.serialize_state(comp)
            assert status == 0 and len(saved) > 0
            ahead = steps(0.5, 5)
            assert binding.deserialize_state(comp, saved) == 0
            np.testing.assert_array_equal(steps(0.5, 5), ahead)  # the same bits again
            assert binding.deserialize_state(comp, saved[:-1] + bytes([saved[-1] ^ 1])) > 1
        finally:
            binding.terminate(comp)
            binding.free_instance(comp)
            binding.unload()
