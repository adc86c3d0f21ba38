"""An FMU config resolved against its FMU (esn_fmu.fmu.resolution): the default experiment, the
declared ranges, every map by its mode, and the maps and limits as the controller takes them.

The room heater of the zoo declares what a Modelica export declares: the heater power ``u`` in
W with ``min=0 max=2000 nominal=1000``, the temperature ``y`` in K with ``min=0 nominal=300``;
the DefaultExperiment's step is 60 s."""

from __future__ import annotations

import math

import numpy as np
import pytest

from esn_fmu import FmuPlantConfig
from esn_fmu.errors import FmuConfigError
from esn_fmu.fmu import open_fmu
from esn_fmu.fmu.resolution import (
    Experiment,
    Resolution,
    actuator_range,
    declared_bounds,
    element_maps,
    resolve,
    signal_variables,
    with_declared_range,
    with_experiment,
    with_scaling,
)
from esn_fmu.scaling import NORMALISED_INPUT, NORMALISED_OUTPUT
from fmu_files import archive_fixture


heater = archive_fixture("room_heater", 2, fixture="heater")


def _signals(archive, config):
    return (
        signal_variables(archive, config.inputs, "input"),
        signal_variables(archive, config.outputs, "output"),
    )


def test_the_step_and_start_come_from_the_default_experiment_unless_given(heater):
    cfg = FmuPlantConfig(path=heater.path)
    assert (with_experiment(cfg, heater).step_size, with_experiment(cfg, heater).start_time) == (
        60.0,
        0.0,
    )
    given = FmuPlantConfig(path=heater.path, step_size=30.0, start_time=5.0)
    assert with_experiment(given, heater) == given


def test_the_actuators_range_is_the_declared_one_where_none_is_given(heater):
    cfg = FmuPlantConfig(path=heater.path)
    inputs, outputs = _signals(heater, cfg)
    assert declared_bounds(heater.name, inputs[0], "input") == (0.0, 2000.0)
    assert declared_bounds(heater.name, outputs[0], "output") == (0.0, None)
    assert with_declared_range(cfg, heater.name, inputs).input_max == (2000.0,)
    given = FmuPlantConfig(path=heater.path, input_max=1500.0)
    assert with_declared_range(given, heater.name, inputs).input_max == (1500.0,)
    with pytest.raises(FmuConfigError, match="input_min=2500.0 must be below input_max=2000.0"):
        with_declared_range(FmuPlantConfig(path=heater.path, input_min=2500.0), heater.name, inputs)


def test_the_declared_modes_maps_are_the_ranges_onto_the_normalised_ones(heater):
    """``declared``: [0, 2000] W onto ū's [0, 1] (u = 2000 ū); the temperature declares only its
    min and a nominal, so [0, 300] K onto y's [0, 7] (y = 7/300 T)."""
    cfg = with_declared_range(
        FmuPlantConfig(path=heater.path, scaling="declared"),
        heater.name,
        _signals(heater, FmuPlantConfig(path=heater.path))[0],
    )
    inputs, outputs = _signals(heater, cfg)
    resolved = resolve(with_experiment(cfg, heater), heater.name, inputs, outputs)
    c = resolved.config
    assert (c.input_scale, c.input_offset) == ((2000.0,), (0.0,))
    assert NORMALISED_INPUT == (0.0, 1.0) and NORMALISED_OUTPUT == (0.0, 7.0)
    assert c.output_scale[0] == pytest.approx(7.0 / 300.0) and c.output_offset == (0.0,)
    assert resolved.basis == {} and resolved.identification is None
    assert actuator_range(c) == (0.0, 1.0)


def test_a_given_map_is_kept_element_by_element_and_the_rest_filled_in():
    cfg = FmuPlantConfig(
        path="p.fmu",
        inputs=("a", "b"),
        outputs=("c",),
        input_min=(0.0, 0.0),
        input_max=(10.0, 4.0),
        input_scale=(None, 3.0),
    )
    filled = with_scaling(cfg, [(0.0, 70.0, None)])
    assert filled.input_scale == (10.0, 3.0)  # a's from its range, b's as given
    assert filled.input_offset == (0.0, 0.0)
    assert filled.output_scale == (0.1,) and filled.output_offset == (0.0,)
    assert filled.is_scaled and not cfg.is_scaled
    scale, offset = element_maps(filled)["input"]
    np.testing.assert_array_equal(scale, [10.0, 3.0])
    one = element_maps(with_scaling(FmuPlantConfig(path="p.fmu", scaling="none")))["output"]
    assert [m.tolist() for m in one] == [[1.0], [0.0]]  # one element: arrays of one, the same shape


class _Plant:
    """An experiment's open loop on a made-up plant: y = 300 - 0.01 u (a cooler), at rest 300."""

    def __init__(self):
        self.runs = []

    def __call__(self, u):
        """``u`` ``(steps, m)`` -> the rest ``(p,)`` and the outputs ``(steps, p)``."""
        self.runs.append(len(u))
        return np.array([300.0]), 300.0 - 0.01 * np.asarray(u, dtype=float)


def test_identify_runs_the_experiment_once_and_finds_a_negative_gain(heater):
    plant = _Plant()
    cfg = with_experiment(
        FmuPlantConfig(path=heater.path, scaling="identify", identify_steps=20), heater
    )
    inputs, outputs = _signals(heater, cfg)
    cfg = with_declared_range(cfg, heater.name, inputs)
    resolved = resolve(cfg, heater.name, inputs, outputs, experiment=Experiment(heater.name, plant))
    assert plant.runs == [20]
    assert resolved.basis["sign"] == -1.0 and resolved.basis["reached"] == [280.0, 300.0]
    assert resolved.config.output_scale[0] < 0  # the output turned around: more u, larger y
    assert resolved.identification["u"].shape == (20,)


def test_visited_maps_the_region_the_reference_visits_from_the_plants_rest(heater):
    plant = _Plant()
    cfg = with_experiment(FmuPlantConfig(path=heater.path), heater)
    inputs, outputs = _signals(heater, cfg)
    cfg = with_declared_range(cfg, heater.name, inputs)
    resolution = Resolution(heater.name, inputs, outputs, Experiment(heater.name, plant))
    resolved = resolution.resolve(cfg, ((300.0, 310.0),))  # one (lowest, highest) per output
    assert plant.runs == [0]  # only the rest output was asked for
    assert resolution.basis["source"] == "visited" and resolution.basis["rest_output"] == 300.0
    low, high = resolution.basis["mapped"]
    assert low <= 300.0 and high >= 310.0 and low >= 0.0  # inside the declared min
    assert resolution.rest_output() == 300.0 and resolution.output_unit() == "K"
    assert resolution.output_range() == (0.0, math.inf)
    np.testing.assert_array_equal(resolution.rest_inputs(resolved), [0.0])  # the start, 0 W


def test_an_experiment_that_fails_is_a_config_error_saying_what_failed():
    from esn_fmu import FMUError

    def failing(u):
        raise FMUError("doStep returned error")

    with pytest.raises(FmuConfigError, match="FMU x.fmu: the excitation failed: doStep returned"):
        Experiment("x.fmu", failing).excite(np.zeros(3), "the excitation")


@pytest.mark.parametrize(
    ("kwargs", "expected"),
    [
        (
            {"input_min": -24.0, "input_max": 24.0, "scaling": "none"},
            (-24.0, 24.0),
        ),  # a bipolar motor voltage
        (
            {"input_min": -24.0, "input_max": 24.0},
            (0.0, 1.0),
        ),  # declared scaling: the range onto [0, 1]
        (
            {"input_min": -24.0, "input_max": 24.0, "input_scale": 96.0},
            (0.0, 0.5),
        ),  # the offset still from the range
        (
            {"input_min": 0.0, "input_max": 2000.0, "input_scale": 1000.0},
            (0.0, 2.0),
        ),  # watts, ū in kW
        (
            {"input_min": 0.0, "input_max": 10.0, "input_scale": -2.0, "input_offset": 10.0},
            (0.0, 5.0),
        ),
        ({"input_max": 2000.0}, (-float("inf"), 2000.0)),
    ],
)
def test_the_range_of_u_bar_is_the_actuators_range_in_the_controllers_units(kwargs, expected):
    from esn_fmu import FmuPlantConfig
    from esn_fmu.fmu.resolution import actuator_range

    assert actuator_range(FmuPlantConfig(path="p.fmu", **kwargs)) == expected


def test_an_output_declaring_an_empty_range_is_refused_unless_its_map_is_given(tmp_path):
    from fmu_files import tank_declaring

    from esn_fmu.fmu.resolution import declared_output

    path = tank_declaring(tmp_path, "y", 'unit="m" min="2" max="2"')
    with open_fmu(path) as archive:
        (out,) = signal_variables(archive, ("y",), "output")
        with pytest.raises(FmuConfigError, match="declares min=2 and max=2, an empty range"):
            declared_output(FmuPlantConfig(path=path), archive.name, out)
        given = FmuPlantConfig(path=path, output_scale=1.0, output_offset=0.0)
        assert declared_output(given, archive.name, out) == (2.0, 2.0, None)
        assert declared_output(FmuPlantConfig(path=path, scaling="none"), archive.name, out)
