"""The exported controller (esn_fmu.export): an FMU that any importer runs, equal to esn-fmu's own
closed loop.

The oracles are FMPy's, not ours: its container FMU (``fmpy.container_fmu``) connecting the
exported controller and the plant FMU, simulated by ``fmpy.simulate_fmu``, against ``esn_fmu.run``
continuing the same seed from the same saved state; FMPy's FMI 2 and 3 slave classes for the
single-step checks; ``fmpy.validation`` and ``fmpy.build`` for what the FMU declares and ships.
"""

from __future__ import annotations

import json
from dataclasses import replace
import shutil
import tempfile
import types
import zipfile
from pathlib import Path

import attrs
import numpy as np
import pytest
import fmpy.container_fmu
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.container_fmu import Configuration
from fmpy.container_fmu.cli import create_container_fmu
from fmpy.container_fmu.config import Component, Connection
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.model_description import (
    CoSimulation,
    DefaultExperiment,
    ModelDescription,
    ModelVariable,
    Unknown,
)
from fmpy.validation import validate_fmu

from esn_fmu import (
    ControllerConfig,
    FmuPlantConfig,
    RunConfig,
    Step,
    export_controller,
    read_log,
    run,
)
from esn_fmu.cli import main
from plant_models.fmu_build import FmuModel, FmuVariable, build_model
from plant_models.fmus import build_fmu

DELTA = 5
PLANTS = {  # plant -> (its step level in its own units, the FMU variables), all at rest at t = 0
    "nonlinear_plant": 1.0,  # the paper's plant (not scaled: its output declares nothing)
    "room_heater": 298.15,  # a unipolar, scaled input: P in [0, 2000] W
    "dc_motor": -40.0,  # a bipolar, scaled input: V in [-24, 24]
}


def _config(plant: str, method: str, steps: int, noise: float | None = None) -> RunConfig:
    controller = ControllerConfig() if noise is None else ControllerConfig(noise_std=noise)
    return RunConfig(
        method=method,
        steps=steps,
        reference=Step(level=PLANTS[plant]),
        controller=controller,
        plant=FmuPlantConfig(path=build_fmu(plant, 2), inputs="u", outputs="y"),
    )


def _trained(tmp: Path, plant: str, method: str, seed: int = 4) -> Path:
    """A run of 200 steps (with sensor noise): the saved controller to export."""
    out = tmp / f"trained-{plant}-{method}"
    if not out.exists():
        run(_config(plant, method, 200), [seed], out, executor="inprocess")
    return out


def _continued(tmp: Path, plant: str, method: str, steps: int, seed: int = 4) -> np.ndarray:
    """``u`` (the plant's units) of esn-fmu continuing the trained controller on the plant at
    rest, without sensor noise (the exported controller is given the plant's output as is)."""
    out = tmp / f"continued-{plant}-{method}"
    if not out.exists():
        run(
            _config(plant, method, steps, noise=0.0),
            [seed],
            out,
            init_from=_trained(tmp, plant, method, seed),
            executor="inprocess",
        )
    log = read_log(out).sort_values("k")
    return log["u_bar"].to_numpy()


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Path:
    """Where the container tests keep the runs they share (FMI 2 and 3 export the same one)."""
    return tmp_path_factory.mktemp("runs")


def _reference_source(level: float, fmi_version: int, out: Path) -> Path:
    """An FMU whose outputs ``y_ref`` and ``preview`` (``DELTA`` values) hold ``level`` (built
    once per level and version)."""
    target = out / f"reference-{level}-fmi{fmi_version}.fmu"
    if not target.is_file():
        _build_reference_source(level, fmi_version, target)
    return target


def _build_reference_source(level: float, fmi_version: int, target: Path) -> None:
    model = FmuModel(
        name="constant_reference",
        description="a constant reference and its preview",
        source="constant_reference.c",
        folder=Path(__file__).parent / "fmu_sources",
        variables=(
            FmuVariable("level", "parameter", level, variability="fixed"),
            FmuVariable("y_ref", "output", level, initial="calculated"),
            FmuVariable("preview", "output", (level,) * DELTA, initial="calculated"),
        ),
    )
    build_model(
        model,
        fmi_version,
        target,
        guid="{00000000-0000-0000-0000-00000000beef}",
        headers={"reference_size.h": f"#define PREVIEW {DELTA}\n"},
    )


def _closed_loop(
    controller: Path, plant: Path, level: float, fmi_version: int, out: Path, cache: Path
) -> Path:
    """FMPy's container FMU: the reference source (built in ``cache``), the exported controller
    and the plant, the controller's ``u`` into the plant's ``u`` and the plant's ``y`` into the
    controller's ``y``."""
    reference = _reference_source(level, fmi_version, cache)
    parts = {}
    for name, path in (("reference", reference), ("controller", controller), ("plant", plant)):
        md = read_model_description(path)
        parts[name] = (Component(name, Path(path), md), {v.name: v for v in md.modelVariables})

    def port(name: str, *variables: str) -> tuple[Component, list[ModelVariable]]:
        component, by_name = parts[name]
        # FMPy's container names FMI 2 Reals by their FMI 3 type (it refuses "Real")
        return component, [
            attrs.evolve(by_name[v], type="Float64") if by_name[v].type == "Real" else by_name[v]
            for v in variables
        ]

    preview = (
        ["preview"] if fmi_version == 3 else [f"preview[{i}]" for i in range(DELTA)],
        ["y_ref_preview"] if fmi_version == 3 else [f"y_ref_preview[{i}]" for i in range(DELTA)],
    )
    wires = [
        (port("reference", "y_ref"), port("controller", "y_ref")),
        (port("reference", *preview[0]), port("controller", *preview[1])),
        (port("plant", "y"), port("controller", "y")),
        (port("controller", "u"), port("plant", "u")),
    ]
    real = "Float64" if fmi_version == 3 else "Real"
    time = ModelVariable(name="time", type=real, causality="independent", variability="continuous")
    u = ModelVariable(name="u", type=real, causality="output", variability="continuous")
    u.initial = "calculated"
    step = float(read_model_description(controller).defaultExperiment.stepSize)
    md = ModelDescription(
        fmiVersion=f"{fmi_version}.0",
        modelName="closed_loop",
        instantiationToken="{00000000-0000-0000-0000-0000000000aa}",
        defaultExperiment=DefaultExperiment(stepSize=str(step)),
        coSimulation=CoSimulation(fixedInternalStepSize=step),
        modelVariables=[time, u],
    )
    md.guid = md.instantiationToken
    md.outputs.append(Unknown(variable=u))
    md.initialUnknowns.append(Unknown(variable=u))
    configuration = Configuration(
        parallelDoStep=False,
        modelDescription=md,
        components=[c for c, _ in parts.values()],
        connections=[Connection(a, va, b, vb) for (a, va), (b, vb) in wires],
        variableMappings={u: [(parts["plant"][0], parts["plant"][1]["u"])]},
    )
    target = out / f"loop-fmi{fmi_version}.fmu"
    # FMPy writes an array connection's size as a numpy integer, which its json.dump refuses
    as_json = types.SimpleNamespace(
        dump=lambda data, f, **kw: json.dump(data, f, default=int, **kw)
    )
    saved, fmpy.container_fmu.json = fmpy.container_fmu.json, as_json
    try:
        with tempfile.TemporaryDirectory() as build:
            create_container_fmu(configuration, Path(build), target)
    finally:
        fmpy.container_fmu.json = saved
    return target


def _container_u(loop: Path, steps: int) -> np.ndarray:
    """The plant's input over ``steps`` communication steps of the container (FMPy's container
    propagates its connections after each step, so the value read at ``t_k`` is ``u_k``)."""
    h = float(read_model_description(loop).defaultExperiment.stepSize)
    result = simulate_fmu(loop, stop_time=steps * h, output_interval=h, output=["u"])
    return result["u"][:steps]


@pytest.mark.slow
@pytest.mark.parametrize("fmi_version", [2, 3])
@pytest.mark.parametrize(
    "plant, method",
    [
        ("nonlinear_plant", "esn+fb"),
        ("room_heater", "esn+fb"),
        ("dc_motor", "esn+fb"),
        ("dc_motor", "esn"),
        ("dc_motor", "fb"),
        ("dc_motor", "tesn"),
    ],
)
def test_the_exported_controller_in_fmpys_container_is_esn_fmus_closed_loop(
    runs, tmp_path, plant, method, fmi_version
):
    """3,000 steps, learning on, of the controller esn-fmu saved, connected to the plant FMU by
    FMPy's own co-simulation master: max |du| / max |u| <= 1e-9 against esn-fmu's loop."""
    tmp = tmp_path
    steps = 3000
    expected = _continued(runs, plant, method, steps)
    controller = export_controller(
        tmp / "controller.fmu", run=_trained(runs, plant, method), seed=4, fmi_version=fmi_version
    )
    got = _container_u(
        _closed_loop(
            controller, build_fmu(plant, fmi_version), PLANTS[plant], fmi_version, tmp, runs
        ),
        steps,
    )
    assert np.isfinite(expected).all()
    assert np.max(np.abs(got - expected)) / np.max(np.abs(expected)) <= 1e-9


class _Slave:
    """One instance of an FMU through FMPy's own FMI 2 / FMI 3 slave classes, by variable name
    (FMI 2 arrays as their elements ``a[0]``, ``a[1]`` ...)."""

    def __init__(self, fmu: Path, logger=None) -> None:
        self.md = read_model_description(fmu)
        self.fmi3 = self.md.fmiVersion.startswith("3")
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.dir = extract(fmu)
        cls = FMU3Slave if self.fmi3 else FMU2Slave
        self.slave = cls(
            guid=self.md.guid,
            unzipDirectory=self.dir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName="controller",
        )
        kwargs = {"logMessage": logger} if self.fmi3 and logger else {}
        if not self.fmi3 and logger:
            from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

            callbacks = fmi2CallbackFunctions()
            callbacks.logger = fmi2CallbackLoggerTYPE(logger)
            kwargs = {"callbacks": callbacks}
        self.slave.instantiate(**kwargs)
        self.h = float(self.md.defaultExperiment.stepSize)
        self.t = 0.0

    def start(self, **parameters: float) -> "_Slave":
        for name, value in parameters.items():
            if isinstance(value, bool):
                (self.slave.setBoolean)([self.vr[name]], [value])
            else:
                self.set(**{name: value})
        if self.fmi3:
            self.slave.enterInitializationMode(startTime=0.0)
        else:
            self.slave.setupExperiment(startTime=0.0)
            self.slave.enterInitializationMode()
        self.slave.exitInitializationMode()
        return self

    def set(self, **values) -> None:
        for name, value in values.items():
            if np.ndim(value) == 0:
                refs, data = [self.vr[name]], [float(value)]
            elif self.fmi3:
                refs, data = [self.vr[name]], [float(x) for x in value]
            else:
                refs, data = [self.vr[f"{name}[{i}]"] for i in range(len(value))], list(value)
            (self.slave.setFloat64 if self.fmi3 else self.slave.setReal)(refs, data)

    def get(self, *names: str) -> list[float]:
        refs = [self.vr[n] for n in names]
        return list((self.slave.getFloat64 if self.fmi3 else self.slave.getReal)(refs))

    def step(self, h: float | None = None) -> None:
        self.slave.doStep(currentCommunicationPoint=self.t, communicationStepSize=h or self.h)
        self.t += h or self.h

    def close(self) -> None:
        self.slave.terminate()
        self.slave.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


def _builtin_run(tmp: Path, method: str, steps: int, init_from: Path | None = None) -> Path:
    """The paper's plant (built in), its tracking reference, sensor noise on."""
    out = tmp / ("continued" if init_from else "trained") / method
    run(RunConfig(method=method, steps=steps), [2], out, init_from=init_from, executor="inprocess")
    return out


def _replay(slave: _Slave, log, steps: int) -> np.ndarray:
    """Feed the logged measurements and references to the controller FMU; its ``u``, ``u_f``
    and ``u_b`` per step, ``(3, steps)``."""
    y_meas, y_ref = log["y_meas"].to_numpy(), log["y_ref"].to_numpy()
    out = np.empty((3, steps))
    for k in range(steps):
        slave.set(y=y_meas[k], y_ref=y_ref[k], y_ref_preview=y_ref[k + 1 : k + 1 + DELTA])
        out[:, k] = slave.get("u", "u_f", "u_b")
        slave.step()
    return out


@pytest.mark.slow
@pytest.mark.parametrize(
    "method, fmi_version",
    [("esn+fb", 3), ("esn+fb", 2), ("esn", 3), ("tesn", 3), ("fb", 3), ("tesn+fb", 2)],
)
def test_the_exported_controller_continues_the_saved_one_exactly_with_sensor_noise(
    tmp_path, method, fmi_version
):
    """start_at_rest=false: the histories continue the saved ones, so the FMU given esn-fmu's
    own (noisy) measurements of the paper's plant, which esn-fmu continues from its saved state,
    applies the same inputs, learning on."""
    steps = 1000
    trained = _builtin_run(tmp_path, method, 300)
    continued = read_log(_builtin_run(tmp_path, method, steps + DELTA, init_from=trained))
    fmu = export_controller(tmp_path / "c.fmu", run=trained, seed=2, fmi_version=fmi_version)
    slave = _Slave(fmu).start(start_at_rest=False)
    try:
        got = _replay(slave, continued.sort_values("k"), steps)
    finally:
        slave.close()
    log = continued.sort_values("k")
    for got_signal, name in zip(got, ("u_bar", "u_f", "u_b")):
        expected = log[name].to_numpy()[:steps]
        assert np.max(np.abs(got_signal - expected)) <= 1e-9 * np.max(np.abs(expected)), name
    assert np.ptp(got[1 if method in ("esn", "tesn") else 0]) > 0  # the controller acts


@pytest.mark.parametrize("method", ["esn+fb", "tesn", "fb"])
def test_the_exported_controller_warm_starts_as_esn_fmu_does_with_the_default_sensor_noise(
    tmp_path, method
):
    """start_at_rest=true (the default): a trained controller meets a plant at rest, its
    histories restarted from the first (noisy) measurement, as esn-fmu's warm start restarts
    them (``init_seed``: new seeds start from a trained one, the plant at rest); the FMU given
    esn-fmu's measurements applies esn-fmu's inputs, with the default noise_std."""
    steps = 500
    trained = _builtin_run(tmp_path, method, 300)
    out = tmp_path / "warm"
    run(RunConfig(method=method, steps=steps + DELTA), [2], out, init_from=trained, init_seed=2)
    log = read_log(out).sort_values("k")
    assert RunConfig().controller.noise_std > 0 and (log["y_meas"] != log["y"]).all()
    _assert_replays(export_controller(tmp_path / "c.fmu", run=trained, seed=2), log, steps)


def _assert_replays(fmu: Path, log, steps: int) -> None:
    """Given ``log``'s measurements and references, the FMU applies the logged u, u^f, u^b
    (within 1e-9 of each one's largest)."""
    slave = _Slave(fmu).start()
    try:
        got = _replay(slave, log, steps)
    finally:
        slave.close()
    for got_signal, name in zip(got, ("u_bar", "u_f", "u_b")):
        expected = log[name].to_numpy()[:steps]
        assert np.max(np.abs(got_signal - expected)) <= 1e-9 * np.max(np.abs(expected)), name


MIMO_EXPORTS = {  # plant -> (the controller's P-D settings), the plant's default tracking
    "quadruple_tank": {},
    "quadruple_tank.fmu": {},  # the zoo's FMU: its scaling from run.json, its declared units
    "mixing_tank": {"gain_p": ((1.0, 1.0), (1.0, -1.0)), "k_p": 1e-2, "k_d": 1e-4},
}


@pytest.mark.slow
@pytest.mark.parametrize(
    "plant, method, fmi_version",
    [
        ("quadruple_tank", "esn+fb", 3),
        ("quadruple_tank", "esn+fb", 2),
        ("quadruple_tank", "tesn", 3),
        ("mixing_tank", "esn+fb", 3),
        ("mixing_tank", "fb", 2),
        ("quadruple_tank.fmu", "esn+fb", 2),
    ],
)
def test_an_exported_mimo_controller_continues_the_saved_one_exactly(
    tmp_path, plant, method, fmi_version
):
    """Two inputs, two outputs: a variable per element named after the plant's (``y_h1``,
    ``u_v2``), in its units; given esn-fmu's own measurements of the built-in plant and the
    references with their previews, the FMU applies the inputs esn-fmu's continued run applies,
    every element, learning on (with a pairing, and with a full gain matrix)."""
    from esn_fmu import MimoPlantConfig
    from esn_fmu.export import signal_names, from_run

    name = plant.removesuffix(".fmu")
    config = RunConfig(
        method=method,
        plant=MimoPlantConfig(name)
        if name == plant
        else FmuPlantConfig(
            path=build_fmu(name, 3),
            inputs=("v1", "v2"),
            outputs=("h1", "h2"),
            commissioning="off",  # the gains of MIMO_EXPORTS, as the built-in plant's
        ),
        controller=ControllerConfig(**MIMO_EXPORTS[plant]),
        steps=300,
    )
    trained, continued = tmp_path / "trained", tmp_path / "continued"
    run(config, [2], trained, executor="inprocess")
    steps = 600
    run(replace(config, steps=steps + DELTA), [2], continued, init_from=trained)
    log = read_log(continued).sort_values("k")
    fmu = export_controller(tmp_path / "c.fmu", run=trained, seed=2, fmi_version=fmi_version)
    export = from_run(trained, 2)
    names = signal_names(export)
    md = read_model_description(fmu)
    declared = {v.name.split("[")[0]: v for v in md.modelVariables}
    assert [names["y"][j] for j in range(export.layout.p)] == [
        f"y_{o}" for o in export.layout.outputs
    ]
    assert [names["u"][i] for i in range(export.layout.m)] == [
        f"u_{n}" for n in export.layout.inputs
    ]
    assert {name for role in names.values() for name in role} <= set(declared)
    units = [declared[f"y_{o}"].declaredType or declared[f"y_{o}"] for o in export.layout.outputs]
    assert [getattr(u, "unit", None) for u in units] == list(export.output_units)
    slave = _Slave(fmu).start(start_at_rest=False)
    got = np.empty((3, export.layout.m, steps))
    try:
        for k in range(steps):
            values = {}
            for j, out in enumerate(export.layout.outputs):
                y_ref = log[f"y_ref[{out}]"].to_numpy()
                values[names["y"][j]] = log[f"y_meas[{out}]"].to_numpy()[k]
                values[names["y_ref"][j]] = y_ref[k]
                values[names["y_ref_preview"][j]] = y_ref[k + 1 : k + 1 + DELTA]
            slave.set(**values)
            for role_index, role in enumerate(("u", "u_f", "u_b")):
                got[role_index, :, k] = slave.get(*names[role])
            slave.step()
    finally:
        slave.close()
    for role_index, name in enumerate(("u_bar", "u_f", "u_b")):
        for i, element in enumerate(export.layout.inputs):
            expected = log[f"{name}[{element}]"].to_numpy()[:steps]
            scale = np.max(np.abs(expected)) or 1.0
            assert np.max(np.abs(got[role_index, i] - expected)) <= 1e-9 * scale, (name, element)
    assert all(np.ptp(got[0, i]) > 0 for i in range(export.layout.m))  # both inputs act


@pytest.fixture(scope="module")
def paper_controller(tmp_path_factory) -> tuple[Path, Path]:
    """An ESN+FB controller trained 300 steps on the paper's plant, exported as FMI 2 and 3."""
    tmp = tmp_path_factory.mktemp("paper")
    trained = _builtin_run(tmp, "esn+fb", 300)
    return tuple(  # type: ignore[return-value]
        export_controller(tmp / f"c{v}.fmu", run=trained, seed=2, fmi_version=v) for v in (2, 3)
    )


def _drive(slave: _Slave, steps: int, k0: int = 0) -> np.ndarray:
    """A fixed input sequence (a plant output and a reference that vary); ``u`` per step."""
    u = np.empty(steps)
    for j in range(steps):
        k = k0 + j
        ref = 3.0 + np.sin(0.05 * np.arange(k, k + DELTA + 1))
        slave.set(y=2.0 + 0.5 * np.cos(0.07 * k), y_ref=ref[0], y_ref_preview=ref[1:])
        u[j] = slave.get("u")[0]
        slave.step()
    return u


@pytest.mark.slow
@pytest.mark.parametrize("which", [0, 1], ids=["fmi2", "fmi3"])
def test_a_rollback_by_get_and_set_fmu_state_gives_the_same_next_steps(paper_controller, which):
    slave = _Slave(paper_controller[which]).start()
    s = slave.slave
    get_state = s.getFMUState if slave.fmi3 else s.getFMUstate
    set_state = s.setFMUState if slave.fmi3 else s.setFMUstate
    serialize = s.serializeFMUState if slave.fmi3 else s.serializeFMUstate
    deserialize = s.deserializeFMUState if slave.fmi3 else s.deSerializeFMUstate
    try:
        _drive(slave, 50)
        state, t = get_state(), slave.t
        first = _drive(slave, 30, k0=50)
        set_state(state)
        slave.t = t
        again = _drive(slave, 30, k0=50)
        bytes_ = serialize(state)
        set_state(deserialize(bytes_))
        slave.t = t
        thrice = _drive(slave, 30, k0=50)
    finally:
        slave.close()
    assert np.array_equal(first, again) and np.array_equal(first, thrice)
    assert np.ptp(first) > 0  # the controller moved: the rollback undid real learning


@pytest.mark.parametrize("which", [0, 1], ids=["fmi2", "fmi3"])
def test_a_serialized_state_of_another_export_or_damaged_is_refused(
    paper_controller, tmp_path, which
):
    fmi = 3 if which else 2
    trained = _builtin_run(tmp_path, "esn+fb", 250)  # the same shapes, another controller
    other = export_controller(tmp_path / f"other{fmi}.fmu", run=trained, seed=2, fmi_version=fmi)

    def calls(slave):
        s = slave.slave
        if slave.fmi3:
            return s.getFMUState, s.serializeFMUState, s.deserializeFMUState
        return s.getFMUstate, s.serializeFMUstate, s.deSerializeFMUstate

    messages: list[str] = []

    def log(*args):  # FMI 2's logger is given the instance's name too; the message is last
        messages.append(args[-1].decode())

    mine, theirs = _Slave(paper_controller[which]).start(), _Slave(other, logger=log).start()
    try:
        _drive(mine, 20)
        get_state, serialize, _ = calls(mine)
        state = bytes(serialize(get_state()))
        deserialize = calls(theirs)[2]
        with pytest.raises(Exception):
            deserialize(state)  # another export's controller: refused, never taken on
        flipped = bytearray(state)
        flipped[len(state) // 2] ^= 0x10
        with pytest.raises(Exception):
            calls(mine)[2](bytes(flipped))  # a byte flipped mid-payload: refused
        calls(mine)[2](state)  # the state itself goes back
    finally:
        mine.close(), theirs.close()
    assert any("of another FMU" in m for m in messages), messages


def test_a_damaged_state_resource_fails_instantiation_with_a_message_not_a_crash(
    paper_controller, tmp_path
):
    damaged = tmp_path / "damaged.fmu"
    with zipfile.ZipFile(paper_controller[1]) as src, zipfile.ZipFile(damaged, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "resources/controller.bin":
                data = data[:100] + bytes([data[100] ^ 1]) + data[101:]
            dst.writestr(item, data)
    messages = []

    def logger(env, status, category, message):
        messages.append(message.decode())

    with pytest.raises(Exception, match="instantiate"):
        _Slave(damaged, logger=logger)
    assert any("is damaged" in m and "sha256" in m for m in messages), messages


def test_a_communication_step_other_than_the_sample_period_is_an_error_with_a_message(
    paper_controller,
):
    messages = []
    slave = _Slave(
        paper_controller[1], logger=lambda env, status, cat, msg: messages.append(msg.decode())
    ).start()
    try:
        with pytest.raises(Exception, match="DoStep"):
            slave.step(h=slave.h * 0.5)
    finally:
        slave.close()
    assert any("this controller steps once per sample period" in m for m in messages)


@pytest.mark.parametrize("which", [0, 1], ids=["fmi2", "fmi3"])
def test_the_exported_fmu_validates_and_declares_units_ranges_and_descriptions(
    paper_controller, which
):
    fmu = paper_controller[which]
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(fmu)
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert not md.coSimulation.canHandleVariableCommunicationStepSize
    variables = [v for v in md.modelVariables if v.causality != "independent"]
    assert all(v.description for v in variables)
    by_name = {v.name: v for v in variables}
    assert by_name["u"].min == "0.0"  # the paper's f_sat: u >= 0, no upper limit
    assert by_name["sample_period"].unit == "s"
    names = set(by_name)
    preview = {"y_ref_preview"} if which else {f"y_ref_preview[{i}]" for i in range(DELTA)}
    assert {"y", "y_ref", "u", "u_f", "u_b", "learning", "k_p", "k_d"} | preview <= names
    with zipfile.ZipFile(fmu) as z:
        assert "resources/controller.bin" in z.namelist()
        assert "sources/esn_controller.c" in z.namelist()


@pytest.mark.slow
@pytest.mark.parametrize("which", [0, 1], ids=["fmi2", "fmi3"])
def test_fmpy_rebuilds_the_binary_from_the_shipped_sources_and_it_steps_the_same(
    paper_controller, which, tmp_path
):
    from fmpy.build import build_platform_binary

    fmu = paper_controller[which]
    unzipped = tmp_path / "unzipped"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(unzipped)
    binary = next((unzipped / "binaries").rglob("*.so"))
    binary.unlink()
    (tmp_path / "build").mkdir()
    build_platform_binary(unzipped, tmp_path / "build")
    assert binary.is_file()
    rebuilt = tmp_path / "rebuilt.fmu"
    shutil.make_archive(str(rebuilt.with_suffix("")), "zip", unzipped)
    rebuilt.with_suffix(".zip").rename(rebuilt)
    runs = []
    for path in (fmu, rebuilt):
        slave = _Slave(path).start()
        try:
            runs.append(_drive(slave, 200))
        finally:
            slave.close()
    assert np.array_equal(runs[0], runs[1])


def test_learning_off_freezes_the_readout(paper_controller):
    """With learning false the readout keeps its saved weights: u^f_k = w x^C_k, the ESN-C driven
    by the preview (esn-fmu's own equations as the check); with learning on it moves."""
    from esn_fmu.equations import readout, reservoir_update
    from esn_fmu.export import from_run

    fmu = paper_controller[1]
    run_dir = fmu.parent / "trained" / "esn+fb"
    saved = from_run(run_dir, 2).arrays
    frozen = _Slave(fmu).start(learning=False, start_at_rest=False)
    learning = _Slave(fmu).start(start_at_rest=False)
    x_c = saved["x_c"].copy()
    r = x_c.shape[0]
    h, em1, bits = np.zeros(r), np.zeros(r), np.zeros(r, dtype=np.int64)
    try:
        for k in range(100):
            ref = 3.0 + np.sin(0.05 * np.arange(k, k + DELTA + 1))
            inputs = dict(y=3.0, y_ref=ref[0], y_ref_preview=ref[1:])
            frozen.set(**inputs)
            learning.set(**inputs)
            u_f = frozen.get("u_f")[0]
            assert u_f == readout(saved["w_out"], x_c)
            moving = learning.get("u_f")[0]
            frozen.step()
            learning.step()
            reservoir_update(x_c, saved["W_rT"], saved["W_inT"], ref[None, 1:], 0.8, h, em1, bits)
    finally:
        frozen.close()
        learning.close()
    assert moving != u_f


@pytest.mark.slow
def test_a_fresh_controller_exported_from_a_config_is_a_fresh_run_of_that_seed(tmp_path):
    """--config FILE --seed S: the controller seed S of that study draws before its first step,
    on the plant FMU at rest, equal to esn-fmu's run of that seed (no sensor noise)."""
    fmu_path = build_fmu("dc_motor", 3)
    study = tmp_path / "study.toml"
    study.write_text(
        f'method = "esn+fb"\nsteps = 1500\n[reference]\nkind = "step"\nlevel = -40.0\n'
        f'[controller]\nnoise_std = 0.0\n[fmu]\npath = "{fmu_path}"\ninput = "u"\n'
        'output = "y"\n'
    )
    assert (
        main(
            [
                "export-controller",
                "--config",
                str(study),
                "--seed",
                "9",
                "--out",
                str(tmp_path / "fresh.fmu"),
                "--fmi",
                "3",
            ]
        )
        == 0
    )
    expected_run = tmp_path / "run"
    assert (
        main(
            [
                "run",
                "--config",
                str(study),
                *"--seeds 1 --seed-start 9 --out".split(),
                str(expected_run),
                "--quiet",
            ]
        )
        == 0
    )
    expected = read_log(expected_run).sort_values("k")["u_bar"].to_numpy()
    got = _container_u(
        _closed_loop(tmp_path / "fresh.fmu", fmu_path, -40.0, 3, tmp_path, tmp_path), 1500
    )
    assert np.max(np.abs(got - expected)) / np.max(np.abs(expected)) <= 1e-9


@pytest.mark.slow
def test_the_command_line_exports_a_mimo_controller_from_a_run_and_from_a_study_file(
    tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    run_argv = [*"run --plant two_zone --steps 60 --seeds 1 --quiet".split()]
    assert main([*run_argv, "--out", "r"]) == 0
    assert main([*"export-controller --from r --seed 0 --out a.fmu".split()]) == 0
    (tmp_path / "study.toml").write_text('method = "esn+fb"\n[plant]\nname = "two_zone"\n')
    assert main([*"export-controller --config study.toml --seed 0 --out b.fmu".split()]) == 0
    for fmu in ("a.fmu", "b.fmu"):
        md = read_model_description(tmp_path / fmu)
        names = {v.name.split("[")[0] for v in md.modelVariables}
        zone = read_log(tmp_path / "r").filter(like="y[").columns
        outputs = [c[2:-1] for c in zone]
        assert {f"y_{o}" for o in outputs} | {f"y_ref_preview_{o}" for o in outputs} <= names
        assert validate_fmu(str(tmp_path / fmu)) == []


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--seed", "99"], "seed 99 is not in the run"),
        ([*"--seed 2 --step 301".split()], "the run took 300 steps"),
        ([*"--seed 2 --step 150".split()], "saved no controller"),
        ([*"--seed 2 --out c.txt".split()], "ends in .fmu"),
        ([*"--seed 2 --fmi 1".split()], "invalid choice"),
        # a controller is co-simulation only: model exchange's options make no sense for it
        ([*"--seed 2 --interface me".split()], "unrecognized arguments: --interface me"),
    ],
)
def test_bad_input_to_the_exporter_is_exit_2_with_a_message_and_nothing_written(
    paper_controller, tmp_path, monkeypatch, capsys, argv, message
):
    run_dir = paper_controller[1].parent / "trained" / "esn+fb"
    monkeypatch.chdir(tmp_path)
    try:
        code = main(["export-controller", "--from", str(run_dir), *argv])
    except SystemExit as exc:  # argparse's own refusals
        code = exc.code
    assert code == 2
    assert message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("compiler", ["/nonexistent/cc", "writes-nothing"])
def test_a_c_compiler_that_cannot_build_is_exit_1_with_a_message_and_nothing_written(
    paper_controller, tmp_path, monkeypatch, capsys, compiler
):
    if compiler == "writes-nothing":  # a CC that exits 0 and writes no library
        fake = tmp_path / "bin" / "cc"
        fake.parent.mkdir()
        fake.write_text("#!/bin/sh\nexit 0\n")
        fake.chmod(0o755)
        compiler = str(fake)
    monkeypatch.setenv("CC", compiler)
    out = tmp_path / "out"
    out.mkdir()
    monkeypatch.chdir(out)
    run_dir = paper_controller[1].parent / "trained" / "esn+fb"
    code = main(["export-controller", "--from", str(run_dir), *"--seed 2 --out c.fmu".split()])
    err = capsys.readouterr().err
    assert code == 1 and "export-controller failed: the C compiler" in err, err
    assert "Traceback" not in err and list(out.iterdir()) == []


def test_a_controller_of_an_fmi2_plant_with_vector_element_names_exports(
    tmp_path, monkeypatch, capsys
):
    """MapleSim and other FMI 2 tools name a vector's elements ``outputs[1]``: one variable
    each, not an element of an FMI 3 array."""
    config = RunConfig(
        method="esn+fb",
        steps=50,
        plant=FmuPlantConfig(path=build_fmu("faulty", 2), inputs="u[1]", outputs="y"),
    )
    run(config, [0], tmp_path / "r", executor="inprocess")
    monkeypatch.chdir(tmp_path)
    code = main([*"export-controller --from r --seed 0 --out c.fmu".split()])
    assert code == 0, capsys.readouterr().err
    assert validate_fmu(str(tmp_path / "c.fmu")) == []


def test_a_run_without_a_saved_state_is_refused(tmp_path, capsys):
    assert (
        main(
            [
                "export-controller",
                "--from",
                str(tmp_path),
                "--seed",
                "0",
                "--out",
                str(tmp_path / "c.fmu"),
            ]
        )
        == 2
    )
    assert "run" in capsys.readouterr().err
    assert not (tmp_path / "c.fmu").exists()


@pytest.mark.slow
def test_the_fmpy_example_in_docs_export_runs_as_written(tmp_path):
    import re
    import subprocess
    import sys

    text = (Path(__file__).resolve().parents[2] / "docs" / "export.md").read_text()
    (code,) = [c for c in re.findall(r"```python\n(.*?)```", text, re.S) if "instantiate_fmu" in c]
    (tmp_path / "fmus").mkdir()
    heater = tmp_path / "fmus" / "room_heater-fmi3.fmu"  # where build-fmus --out fmus puts it
    shutil.copy(build_fmu("room_heater", 3), heater)
    config = replace(
        _config("room_heater", "esn+fb", 300),
        plant=FmuPlantConfig(path=heater, inputs="u", outputs="y"),
    )
    run(config, [0], tmp_path / "runs" / "heater", executor="inprocess")
    (tmp_path / "example.py").write_text(code)
    result = subprocess.run(
        [sys.executable, "example.py"], cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 0, result.stderr[-2000:]
    temperature = float(result.stdout.split(":")[-1])
    assert abs(temperature - 298.15) < 0.5  # the exported controller holds the step


def test_u_f_and_u_b_come_out_in_the_plant_units_esn_fmu_logs_them(runs):
    """On the DC motor (u = 48 u_bar - 24 V): u and u^f are inputs (scale and offset), u^b an
    increment (scale only), each equal to esn-fmu's log of the same steps."""
    steps = 300
    _continued(runs, "dc_motor", "esn+fb", 3000)
    log = read_log(runs / "continued-dc_motor-esn+fb").sort_values("k")
    fmu = export_controller(
        runs / "uf.fmu", run=_trained(runs, "dc_motor", "esn+fb"), seed=4, overwrite=True
    )
    _assert_replays(fmu, log, steps)


def _messages_of(fmu: Path) -> tuple["_Slave", list[str]]:
    """An instance of ``fmu`` and the messages it logs."""
    messages: list[str] = []
    slave = _Slave(fmu, logger=lambda *args: messages.append(args[-1].decode()))
    return slave, messages


@pytest.mark.parametrize("which", [0, 1], ids=["fmi2", "fmi3"])
@pytest.mark.parametrize(
    "name, value",
    [("forgetting_factor", 1.5), ("forgetting_factor", 0.0), ("k_p", -1.0), ("k_d", -1.0)],
)
def test_a_parameter_outside_its_declared_range_is_refused_when_set(
    paper_controller, which, name, value
):
    """What the FMU declares (k_p, k_d >= 0; 0 < forgetting_factor <= 1, its min the smallest
    normal double) is what it takes, as esn-fmu's ControllerConfig takes it."""
    md = read_model_description(paper_controller[which])
    declared = {v.name: v for v in md.modelVariables}[name]
    assert float(declared.min) > 0 if name == "forgetting_factor" else float(declared.min) == 0
    slave, messages = _messages_of(paper_controller[which])
    try:
        with pytest.raises(Exception):
            slave.set(**{name: value})
        slave.start()
        assert np.isfinite(slave.get("u")[0])  # the value kept is the saved one
    finally:
        slave.close()
    assert any("outside the parameter's declared range" in m for m in messages), messages


@pytest.mark.parametrize("which", [0, 1], ids=["fmi2", "fmi3"])
def test_the_exported_fmu_keeps_fmis_state_machine(paper_controller, which):
    """FMI's rules as the standard states them: no doStep before initialisation, after
    terminate, or at a time that is no number, a negative step or a time gone backwards; a fixed
    parameter set only before initialisation ends; a measurement that is no number refused (an
    error, not u = NaN with status OK)."""
    slave, messages = _messages_of(paper_controller[which])
    try:
        with pytest.raises(Exception):
            slave.step()  # before initialisation
        slave.start()
        _drive(slave, 3)
        for t, h in (
            (float("nan"), slave.h),
            (slave.t, -slave.h),
            (slave.t - 2 * slave.h, slave.h),
        ):
            with pytest.raises(Exception):
                slave.slave.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        with pytest.raises(Exception):
            (slave.slave.setBoolean)([slave.vr["start_at_rest"]], [False])  # fixed, after init
        with pytest.raises(Exception):
            slave.set(y=float("nan"))
        _drive(slave, 2, k0=3)  # refused calls changed nothing: it goes on
        slave.slave.terminate()
        with pytest.raises(Exception):
            slave.step()  # after terminate
    finally:
        slave.slave.freeInstance()
        shutil.rmtree(slave.dir, ignore_errors=True)
    for expected in (
        "before initialisation has ended",
        "finite, the step >= 0",
        "before the instance's time",
        "a fixed parameter cannot be set after initialisation",
        "not a finite number",
        "after terminate",
    ):
        assert any(expected in m for m in messages), (expected, messages)
