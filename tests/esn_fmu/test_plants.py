"""Every plant follows the plant protocol; the built-in plants are the paper's equations."""

from __future__ import annotations

import numpy as np
import pytest

from esn_fmu import (
    BuiltinPlant,
    PlantBase,
    RunConfig,
    builtin_plant_spec,
    check_plant,
    read_manifest,
    run,
    simulate,
)
from esn_fmu.errors import ConfigError
from esn_fmu.plants import PlantCheckError
from esn_fmu.protocol import PLANT_MEMBERS, Plant
from plant_models import NONLINEAR_1, NONLINEAR_2, builtin_plant_names, nonlinear_transition


@pytest.mark.parametrize("name", builtin_plant_names())
def test_check_plant_passes_for_every_built_in_plant(name):
    check_plant(
        BuiltinPlant(
            builtin_plant_spec(name, **({"switch_step": 5} if name == "switching" else {}))
        )
    )


def test_the_switching_plant_is_nonlinear_1_before_the_switch_and_nonlinear_2_from_it():
    plant = BuiltinPlant(builtin_plant_spec("switching", switch_step=3))
    plant.reset(seeds=np.arange(1))
    u = np.array([[0.2]])  # (n_seeds, m)
    ys, y, y_prev = [], 0.0, 0.0
    for k in range(6):
        ys.append(plant.step(u)[0, 0])
        coeffs = NONLINEAR_1 if k < 3 else NONLINEAR_2
        y, y_prev = nonlinear_transition(y, y_prev, 0.2, coeffs.as_array()), y
        assert ys[-1] == y


class _LeakyPlant(PlantBase):
    """A plant whose seeds are coupled: seed 0 sees the mean input."""

    def reset(self, *, seeds):
        self.n = len(seeds)
        return np.zeros((self.n, 1))

    def step(self, u_bar):
        return np.full((self.n, 1), float(np.mean(u_bar)))

    def close(self):
        pass


class _WrongShapePlant(_LeakyPlant):
    """Returns one value per seed, not one column per output."""

    def step(self, u_bar):
        return np.zeros(self.n)


@pytest.mark.parametrize(
    ("plant", "message"), [(_LeakyPlant(), "other seeds"), (_WrongShapePlant(), "shape")]
)
def test_check_plant_catches_plants_that_break_the_protocol(plant, message):
    with pytest.raises(PlantCheckError, match=message):
        check_plant(plant)


class _BarePlant:
    """Only reset, step and close: not the whole protocol."""

    def reset(self, *, seeds):
        self.n = len(seeds)
        return np.zeros(self.n)

    def step(self, u_bar):
        return np.asarray(u_bar, dtype=float) * 0.5

    def close(self):
        pass


class _RecordingPlant(PlantBase):
    """A first-order plant that records its input, and describes itself with its gain."""

    def __init__(self, gain=0.5, lie=False):
        self.gain, self.lie = gain, lie

    def reset(self, *, seeds):
        self.y = np.zeros((len(seeds), 1))
        self.u = np.zeros(len(seeds))
        return self.y.copy()

    def step(self, u_bar):
        self.u = np.asarray(u_bar, dtype=float)[:, 0].copy()
        self.y = 0.9 * self.y + self.gain * self.u[:, None]
        return self.y.copy()

    def close(self):
        pass

    @property
    def record_schema(self):
        return {"u_applied": np.dtype(np.float64)}

    def recorded(self):
        return {"u_applied": self.u.astype(np.float32) if self.lie else self.u.copy()}

    def describe(self):
        return {"name": "first-order", "gain": self.gain}


def test_a_run_refuses_a_plant_that_returns_one_value_per_seed_instead_of_a_column_per_output():
    """The protocol has one shape, ``(n_seeds, p)``, for one output too: a plant of the old
    spelling is refused at its first call, with the shape it returned and the one expected."""
    with pytest.raises(
        ConfigError, match=r"step\(\) returned y of shape \(2,\), expected \(2, 1\)"
    ):
        simulate(RunConfig(method="fb", steps=20), range(2), plant=_WrongShapePlant())


def test_the_protocol_lists_every_member_the_core_uses():
    declared = {name for name in dir(Plant) if not name.startswith("_")} | set(
        Plant.__annotations__
    )
    assert declared == set(PLANT_MEMBERS)


def test_check_plant_names_the_protocol_members_a_plant_lacks():
    with pytest.raises(
        PlantCheckError,
        match="lacks describe, record_schema, recorded, seed_columns, "
        "check_batch_size, actuator_range, scaling, compiled_step, step_counter, "
        "state, restore, signals of the plant protocol",
    ):
        check_plant(_BarePlant())


def test_check_plant_refuses_signals_that_are_not_a_layout():
    class Unnamed(_RecordingPlant):
        def signals(self):
            return ("u", "y")

    with pytest.raises(PlantCheckError, match=r"signals\(\) = \('u', 'y'\): expected"):
        check_plant(Unnamed())


def test_check_plant_passes_a_plant_with_recorded_variables_and_catches_a_wrong_dtype():
    check_plant(_RecordingPlant())
    with pytest.raises(PlantCheckError, match="recorded 'u_applied' is float32"):
        check_plant(_RecordingPlant(lie=True))


def test_the_core_refuses_a_plant_that_lacks_part_of_the_protocol_before_a_step():
    with pytest.raises(
        ConfigError, match="is not a plant: it lacks describe.*subclass esn_fmu.PlantBase"
    ):
        simulate(RunConfig(method="fb", steps=20), [0], plant=_BarePlant(), engine="stepper")


def test_a_plant_factory_run_records_the_plant_that_ran_and_resume_checks_it(tmp_path):
    config = RunConfig(method="fb", steps=30)
    out = tmp_path / "r"
    run(config, range(3), out, plant_factory=_RecordingPlant)
    manifest = read_manifest(out)
    assert manifest["config"]["plant"] == {"object": {"name": "first-order", "gain": 0.5}}
    import pyarrow.parquet as pq
    import json

    meta = pq.read_schema(next((out / "log").glob("*.parquet"))).metadata
    assert json.loads(meta[b"esn_fmu.config"])["plant"] == manifest["config"]["plant"]
    with pytest.raises(ConfigError, match="ran another plant"):
        run(config, range(3), out, resume=True, plant_factory=lambda: _RecordingPlant(gain=0.7))
    with pytest.raises(ConfigError, match="ran another plant"):
        run(config, range(3), out, resume=True)  # the built-in plant is not the one that ran
    run(config, range(3), out, resume=True, plant_factory=_RecordingPlant)  # the same plant resumes


def test_a_plant_factory_whose_plant_is_not_a_whole_plant_is_refused_before_anything_is_written(
    tmp_path,
):
    with pytest.raises(ConfigError, match="is not a plant"):
        run(RunConfig(method="fb", steps=30), range(2), tmp_path / "r", plant_factory=_BarePlant)
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize(
    "name", [*"quadruple_tank quadruple_tank_nmp two_zone mixing_tank".split()]
)
def test_every_mimo_plant_follows_the_protocol_with_its_dimensions(name):
    from esn_fmu import MimoPlant
    from plant_models.mimo import mimo_model

    plant = MimoPlant(name)
    check_plant(plant)
    model = mimo_model(name)
    layout = plant.signals()
    assert (layout.m, layout.p) == (model.m, model.p) == (2, 2)
    low, high = plant.actuator_range()
    assert np.allclose(low, 0.0) and np.allclose(high, 1.0)  # each declared range onto [0, 1]


def test_a_mimo_plant_works_in_the_controllers_units_and_logs_in_its_own():
    """The quadruple tank's levels: the plant returns them mapped as its scaling() says, and the
    scaling takes them back to centimetres (what the log holds)."""
    from esn_fmu import MimoPlant

    plant = MimoPlant("quadruple_tank", reference=(14.0, 11.0))
    y = plant.reset(seeds=np.arange(1))
    maps = plant.scaling().output_maps(2)
    levels = [(y[0, j] - offset) / scale for j, (scale, offset) in enumerate(maps)]
    assert levels == pytest.approx([12.4, 12.7], abs=1e-12)
    # the region each output visits (rest to its level) fills a quarter of [0, 7]
    (s1, _), (s2, _) = maps
    assert s1 * abs(14.0 - 12.4) == pytest.approx(7 / 4) and s2 * abs(11.0 - 12.7) == pytest.approx(
        7 / 4
    )
    with pytest.raises(ConfigError, match="has 2 outputs"):
        MimoPlant("quadruple_tank", reference=(14.0,))
    with pytest.raises(ConfigError, match="unknown MIMO plant"):
        MimoPlant("triple_tank")


def test_check_plant_refuses_an_output_of_the_wrong_width():
    from esn_fmu import MimoPlant

    class OneColumn(MimoPlant):
        def reset(self, *, seeds):
            return super().reset(seeds=seeds)[:, 0]

    with pytest.raises(PlantCheckError, match=r"returned shape \(3,\), expected \(3, 2\)"):
        check_plant(OneColumn("two_zone"))


def test_a_mimo_plant_scales_each_output_by_the_region_its_reference_visits():
    """A step's level is the region ``(level, level)``; a varying reference's region widens the
    map to cover it, from the rest level; a reference on the normalised range (no region) takes
    the declared ranges."""
    from esn_fmu import MimoPlant

    step = MimoPlant("quadruple_tank", reference=(14.0, 11.0)).scaling()
    same = MimoPlant("quadruple_tank", region=((14.0, 14.0), (11.0, 11.0))).scaling()
    assert step.output_maps(2) == same.output_maps(2)
    wide = MimoPlant("quadruple_tank", region=((13.0, 16.0), (9.0, 11.0))).scaling()
    for (scale, offset), (low, high) in zip(wide.output_maps(2), ((12.4, 16.0), (9.0, 12.7))):
        # the region visited (from rest, 12.4 and 12.7 cm) lies inside the controller's [0, 7]
        assert 0.0 <= scale * low + offset < scale * high + offset <= 7.0
    declared = MimoPlant("quadruple_tank").scaling().output_maps(2)
    assert declared != wide.output_maps(2)
    with pytest.raises(ConfigError, match="and no reference with it"):
        MimoPlant("quadruple_tank", reference=(14.0, 11.0), region=((1, 2), (1, 2)))
