"""The variables the hot loop writes and reads (esn_fmu.fmu.ports): each role set or got with one
call, an FMI 3 array element in place, start values and parameters set before initialisation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from esn_fmu.errors import FmuConfigError
from esn_fmu.fmu import FmuPlant, FmuPlantConfig
from esn_fmu.fmu.ports import make_port, output_problem, parameters, start_values
from esn_fmu.fmu.variables import resolve
from plant_models.fmus import build_fmu
from fmu_files import opened


@pytest.fixture
def faulty():
    with opened("faulty", 3, binding=True) as (archive, binding):
        yield archive, binding


def test_two_elements_of_one_array_share_one_variable_and_one_call(faulty):
    archive, binding = faulty
    elements = [resolve(archive, "u[1]", "input"), resolve(archive, "u[0]", "input")]
    port = make_port(archive.name, elements, "input", binding)
    assert list(port.vr) == [elements[0].value_reference]  # the array once
    assert port.n_values == 2 and port.index == (1, 0)  # each element's place in the array
    assert port.kind == "Float64"


def test_a_value_written_is_the_value_read_back(faulty):
    archive, binding = faulty
    comp = binding.instantiate("probe", archive.token, archive.directory / "resources")
    try:
        binding.enter_initialization(comp, 0.0, None)
        binding.exit_initialization(comp)
        u = make_port(archive.name, [resolve(archive, "u[0]", "input")], "input", binding)
        y = make_port(archive.name, [resolve(archive, "y", "output")], "output", binding)
        assert u.write(comp, [1.5]) == 0
        assert binding.do_step(comp, 0.0, 0.1) == 0
        got = np.zeros(1)
        assert y.read(comp, got) == 0 and got[0] == 1.5  # y = 0.5 * 0 + u[0] + u[1]
    finally:
        binding.terminate(comp)
        binding.free_instance(comp)


def test_roles_of_different_types_are_refused(tmp_path):
    with opened("typed_plant", 3, binding=True) as (archive, binding):
        mixed = [resolve(archive, "u", "input"), resolve(archive, "gain", "input")]
        with pytest.raises(FmuConfigError, match="of different types"):
            make_port(archive.name, mixed, "input", binding)


def test_an_inputs_start_value_is_what_it_rests_at(faulty):
    archive, _ = faulty
    assert start_values(archive.name, resolve(archive, "u", "input")) == [0.0, 0.0]
    with opened("room_heater", 2) as heater:
        assert start_values(heater.name, resolve(heater, "u", "input")) == [0.0]


def test_parameters_are_typed_and_must_be_settable():
    with opened("typed_plant", 3) as archive:
        given = parameters(archive, (("gain", 2), ("enabled", "false")))
        assert [(m.name, v) for m, v in given] == [("gain", [2.0]), ("enabled", [False])]
        with pytest.raises(FmuConfigError, match="cannot be set"):
            parameters(archive, (("time", 1.0),))


def test_an_array_element_parameter_changes_that_element_only():
    plant = FmuPlant(
        FmuPlantConfig(path=build_fmu("faulty", 3), inputs="u[0]", parameters={"a": 0.0})
    )
    try:
        plant.reset(seeds=np.arange(1))
        assert plant.step(np.array([[2.0]]))[0, 0] == 2.0
    finally:
        plant.close()


def test_an_output_beyond_the_largest_value_or_not_a_number_says_so():
    assert output_problem("y", 1e101) == (
        "the output 'y' is 1e+101, beyond +-1e+100 (errors, their squares and sums must stay "
        "finite)"
    )
    assert output_problem("y", math.nan) == "the output 'y' is nan"
