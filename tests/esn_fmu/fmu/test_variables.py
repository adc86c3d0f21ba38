"""Names to variables (esn_fmu.fmu.variables): a name, or an element of an FMI 3 array, resolved
to its value reference; the wrong name answered with close matches; values typed from the model
description."""

from __future__ import annotations

import numpy as np
import pytest

from esn_fmu.errors import FmuConfigError
from esn_fmu.fmu.variables import (
    coerce_values,
    numpy_dtype,
    require_settable,
    require_signal,
    resolve,
)
from fmu_files import archive_fixture


faulty = archive_fixture("faulty", 3, fixture="faulty")


typed = archive_fixture("typed_plant", 3, fixture="typed")


def test_a_name_and_an_array_element_resolve_to_the_variables_value_reference(faulty):
    whole = resolve(faulty, "u", "input")
    assert (whole.size, whole.element, whole.kind) == (2, None, "Float64")
    second = resolve(faulty, "u[1]", "input")
    assert (second.value_reference, second.size, second.element) == (whole.value_reference, 2, 1)


@pytest.mark.parametrize(
    "name, message",
    [
        ("U", "no variable 'U' for the input; close matches: u"),
        ("u[2]", "index 2 is out of range \\(array of 2, indices are 0-based\\)"),
        ("y[0]", "'y' is not an array"),
    ],
)
def test_a_name_that_is_no_variable_is_refused_helpfully(faulty, name, message):
    with pytest.raises(FmuConfigError, match=message):
        resolve(faulty, name, "input")


def test_a_missing_signal_names_what_the_fmu_offers_for_its_role(faulty):
    # a tool's export names its signals its own way (PythonFMU's tau, w[2]): the refusal of
    # the default 'u' / 'y' lists the FMU's inputs or outputs and the flag that names one
    with pytest.raises(FmuConfigError, match=r"its inputs: u \(name one with --input NAME\)"):
        resolve(faulty, "torque", "input")
    with pytest.raises(FmuConfigError, match=r"its outputs: y \(name one with --output NAME\)"):
        resolve(faulty, "speed", "output")
    with pytest.raises(FmuConfigError, match=r"for the parameter$"):
        resolve(faulty, "gain", "parameter")


def test_a_signal_must_be_a_float_of_its_role_and_an_element_of_an_array(faulty, typed):
    with pytest.raises(
        FmuConfigError, match="is an array of 2; name its element, u\\[0\\] ... u\\[1\\]"
    ):
        require_signal(faulty, resolve(faulty, "u", "input"), "input", ("input",))
    with pytest.raises(FmuConfigError, match="causality 'parameter'; it must be input"):
        require_signal(faulty, resolve(faulty, "a", "input"), "input", ("input",))
    with pytest.raises(FmuConfigError, match="has type Int32"):
        require_signal(typed, resolve(typed, "repeat", "input"), "input", ("input",))
    require_signal(faulty, resolve(faulty, "u[0]", "input"), "input", ("input",))


def test_only_what_can_be_set_is_settable(typed):
    require_settable(typed, resolve(typed, "gain", "parameter"))
    with pytest.raises(FmuConfigError, match="cannot be set"):
        require_settable(typed, resolve(typed, "time", "parameter"))  # the independent variable


@pytest.mark.parametrize(
    "name, given, expected",
    [
        ("gain", 2, [2.0]),
        ("repeat", 3.0, [3]),
        ("enabled", "false", [False]),
        ("label", "hot", ["hot"]),
    ],
)
def test_values_are_typed_from_the_model_description(typed, name, given, expected):
    values = coerce_values(typed, resolve(typed, name, "parameter"), given)
    assert values == expected and type(values[0]) is type(expected[0])


def test_a_value_of_the_wrong_type_is_refused_naming_the_variable(typed):
    with pytest.raises(FmuConfigError, match="repeat"):
        coerce_values(typed, resolve(typed, "repeat", "parameter"), 1.5)


def test_each_type_has_its_numpy_dtype():
    assert numpy_dtype("Float32") == np.float32 and numpy_dtype("Int32") == np.int32
    assert numpy_dtype("String") is object
