"""SSP systems (esn_fmu.fmu.ssp, esn_fmu.fmu.system): read and checked as SSP 1.0 says, their
components stepped by a fixed-step master; FMPy's simulate_ssp the oracle of its Jacobi master,
the components stepped alone the oracle of the Gauss-Seidel one; bad systems refused in one
line."""

from __future__ import annotations

import zipfile
from dataclasses import replace

import numpy as np
import pytest

from esn_fmu import FmuPlant, FmuPlantConfig
from esn_fmu.errors import FmuConfigError
from esn_fmu.fmu.ssp import open_ssp
from esn_fmu.fmu.system import SystemPlant
from plant_models.fmus import build_fmu
from plant_models.ssp import SYSTEMS, Component, Connection, System, build_ssp, write_ssp

H = 0.1
STEPS = 60


def signal(k):
    """The open-loop input: a ramp and a sine inside the paper's plant's range."""
    return 0.1 + 0.05 * np.sin(0.3 * k) + 0.001 * k


def _open_loop(path, steps=STEPS, u=signal, **config):
    plant = SystemPlant(
        FmuPlantConfig(path=path, step_size=H, scaling="none", commissioning="off", **config)
    )
    try:
        rest = plant.reset(seeds=np.arange(2))
        rows = [plant.step(np.full((2, 1), u(k))) for k in range(steps)]
    finally:
        plant.close()
    assert np.array_equal(rows[0][0], rows[0][1])  # every seed's instances alike
    return rest[0], np.array([r[0] for r in rows])


@pytest.mark.parametrize("name", ["chain2", "chain3"])
def test_the_jacobi_master_equals_fmpys_simulate_ssp(name):
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssv

    path = build_ssp(name)
    system = SYSTEMS[name]
    _, ours = _open_loop(path, outputs=system.outputs, master="jacobi")
    # FMPy's master reads its input at t_k (the connector then carries it into step k + 1) and
    # applies no parameter binding of its own: the binding's file is given to it
    parameters = read_ssv(str(path), "resources/parameters.ssv") if system.parameters else None
    theirs = simulate_ssp(
        str(path),
        stop_time=STEPS * H - H / 2,
        step_size=H,
        parameter_set=parameters,
        input={"u": lambda t: signal(round(t / H))},
    )
    assert len(theirs) == STEPS
    for j, name_j in enumerate(system.outputs):
        np.testing.assert_allclose(ours[:, j], theirs[name_j], rtol=1e-9, atol=1e-12)
    assert np.ptp(ours[:, 0]) > 0.01  # the output moved


def test_a_parameter_binding_reaches_its_component_and_a_users_value_comes_after_it():
    # chain3 binds tank.area = 2 (the FMU's default is 1)
    path = build_ssp("chain3")
    _, bound = _open_loop(path, outputs=("level",))
    _, two = _open_loop(path, outputs=("level",), parameters={"tank.area": 2.0})
    _, one = _open_loop(path, outputs=("level",), parameters={"tank.area": 1.0})
    np.testing.assert_array_equal(bound, two)
    assert (one[1:] > bound[1:]).all()  # a smaller tank fills faster


def _alone(path, version, u, interface=None, **config):
    """An FMU stepped alone as a plant in its own units."""
    plant = FmuPlant(FmuPlantConfig(path=path, step_size=H, scaling="none", **config))
    try:
        plant.reset(seeds=np.arange(1))
        return np.array([plant.step(np.array([[x]]))[0, 0] for x in u])
    finally:
        plant.close()


@pytest.mark.parametrize("name", ["chain2", "chain_me", "overflow"])
def test_the_gauss_seidel_master_equals_its_components_stepped_one_after_the_other(name):
    """Gauss-Seidel: each component takes the output its upstream component reached in the same
    step, so the system is its components stepped alone in turn, bit for bit (FMI 2 and 3
    co-simulation, FMI 1 model-exchange tanks, one with state events)."""
    system = SYSTEMS[name]
    _, ours = _open_loop(build_ssp(name))
    u = signal(np.arange(STEPS))
    for component in system.components:
        u = _alone(component.fmu(), component.fmi_version, u)
    np.testing.assert_array_equal(ours[:, 0], u)


def test_a_connections_transformation_converts_the_flow_into_the_tanks_units():
    """valve_tank: the valve's m3/h into the tank's L/s (x 1000/3600); its area bound to 0.5."""
    valve = _alone(build_fmu("valve_flow", 2), 2, np.full(STEPS, 60.0))
    flow = (1000.0 / 3600.0) * valve + 0.0  # as the connection maps it
    level = _alone(build_fmu("tank_level", 2), 2, flow, parameters={"area": 0.5})
    _, ours = _open_loop(
        build_ssp("valve_tank"), u=lambda k: 60.0, inputs=("command",), outputs=("level",)
    )
    np.testing.assert_array_equal(ours[:, 0], level)


def test_the_systems_inputs_take_their_range_and_unit_from_the_connector_they_feed():
    plant = SystemPlant(
        FmuPlantConfig(path=build_ssp("valve_tank"), inputs="command", outputs="level")
    )
    try:
        low, high = plant.actuator_range()  # the valve's u: 0..100 %, in normalised units
        assert plant.config.input_min == (0.0,) and plant.config.input_max == (100.0,)
        assert plant.resolution.output_unit(0) == "m"
        assert plant.config.step_size == 0.5  # the components' steps 0.5 and 20: the smallest
    finally:
        plant.close()


def test_a_loop_is_cut_at_the_connection_into_its_first_component_one_step_late(tmp_path):
    """plant -> tank -> plant: the tank's level enters the plant one step late; the order is
    plant then tank."""
    path = write_ssp(
        System(
            "loop",
            (Component("plant", "nonlinear_plant"), Component("tank", "tank")),
            (
                Connection("plant.y", "tank.u", factor=0.01),
                Connection("tank.y", "plant.u", factor=0.5),
                Connection("tank.y", "y"),
            ),
            outputs=("y",),
        ),
        tmp_path / "loop.ssp",
    )
    with open_ssp(path) as archive:
        assert [c.name for c in archive.components] == ["plant", "tank"]
        assert [(c.start.dotted, c.end.dotted) for c in archive.cut] == [("tank.y", "plant.u")]


def _system(tmp_path, **changes):
    base = System(
        "bad",
        (Component("plant", "nonlinear_plant"), Component("tank", "tank")),
        (Connection("u", "plant.u"), Connection("plant.y", "tank.u"), Connection("tank.y", "y")),
        inputs=("u",),
        outputs=("y",),
    )
    return write_ssp(replace(base, **changes), tmp_path / "bad.ssp")


def _rewritten(tmp_path, path, edit, extra=()):
    """``path`` with its SSD edited by ``edit`` and ``extra`` entries added."""
    out = tmp_path / "edited.ssp"
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(out, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "SystemStructure.ssd":
                data = edit(data.decode()).encode()
            dst.writestr(item.filename, data)
        for name, data in extra:
            dst.writestr(name, data)
    return out


def _links(*pairs):
    return tuple(Connection(a, b) for a, b in pairs)


def _edited(old, new, extra=()):
    return lambda t: _rewritten(t, _system(t), lambda s: s.replace(old, new), extra)


PLANT_Y = 'name="y" kind="output"><ssc:Real/></ssd:Connector></ssd:Connectors></ssd:Component>'
BAD = {
    "missing-fmu": (
        _edited("resources/tank.fmu", "resources/gone.fmu"),
        "component 'tank' names the FMU 'resources/gone.fmu', which is not in the archive",
    ),
    "unknown-element": (
        lambda t: _system(t, connections=_links(("u", "plant.u"), ("plant.y", "tnk.u"))),
        "names the element 'tnk', which the system does not have (plant, tank)",
    ),
    "unknown-connector": (
        lambda t: _system(t, connections=_links(("u", "plant.v"), ("tank.y", "y"))),
        "names plant.v, which is no input or output connector of 'plant' (u, y)",
    ),
    "fed-twice": (
        lambda t: _system(t, connections=_links(("u", "plant.u"), *[("u", "tank.u")] * 2)),
        "tank.u is fed by two connections",
    ),
    "units": (
        lambda t: _system(
            t,
            components=(Component("valve", "valve_flow"), Component("tank", "tank_level")),
            connections=_links(("u", "valve.u"), ("valve.y", "tank.u"), ("tank.y", "y")),
        ),
        "joins a 'm3/h' to a 'L/s' with no transformation: give a ssc:LinearTransformation",
    ),
    "nested": (
        _edited(
            "</ssd:Elements>",
            '<ssd:System name="inner"><ssd:Elements><ssd:Component name="x" '
            'source="resources/plant.fmu"/></ssd:Elements></ssd:System></ssd:Elements>',
        ),
        "nested systems are not supported",
    ),
    "traversal": (
        _edited("", "", extra=[("../escape.txt", b"x")]),
        "entry '../escape.txt' would be extracted outside the SSP directory",
    ),
    "doctype": (
        _edited('encoding="UTF-8"?>', '?><!DOCTYPE x [<!ENTITY e "e">]>'),
        "SystemStructure.ssd declares a DOCTYPE or entities",
    ),
    "schema": (
        _edited('kind="input"', 'kind="sideways"'),
        "SystemStructure.ssd is not a valid SSP 1.0 system structure",
    ),
    "causality": (
        _edited(PLANT_Y, PLANT_Y.replace('kind="output"', 'kind="input"')),
        "connector plant.y is an input in the system but has causality 'output' in its FMU",
    ),
}  # fmt: skip
"""Systems SSP or esn-fmu refuses, each with (the start of) what the refusal says."""


@pytest.mark.parametrize("make, says", list(BAD.values()), ids=list(BAD))
def test_a_bad_system_is_refused_in_one_line(tmp_path, make, says):
    path = make(tmp_path)
    with pytest.raises(FmuConfigError) as info:
        open_ssp(path).close()
    message = str(info.value)
    assert says in message and "\n" not in message, message


def test_a_zip_bomb_is_refused_before_anything_is_extracted(tmp_path, monkeypatch):
    from esn_fmu.fmu import archive

    path = _system(tmp_path)
    monkeypatch.setitem(archive.ARCHIVE_LIMITS, "bytes", 1000)
    with pytest.raises(FmuConfigError, match="SSP bad.ssp: .* bytes uncompressed.*zip bomb"):
        open_ssp(path)


def test_a_system_connector_it_does_not_have_is_refused_with_what_it_offers():
    with pytest.raises(
        FmuConfigError,
        match=r"valve_tank.ssp has no variable 'u' for the input; its inputs: command",
    ):
        SystemPlant(FmuPlantConfig(path=build_ssp("valve_tank"), outputs="level"))


@pytest.mark.slow
@pytest.mark.parametrize("master", ["gauss-seidel", "jacobi"])
def test_the_compiled_loop_steps_a_system_as_the_python_master_does_bit_for_bit(
    master, monkeypatch
):
    from esn_fmu import RunConfig, Step, simulate

    plant = FmuPlantConfig(
        path=build_ssp("valve_tank"),
        inputs="command",
        outputs="level",
        commissioning="off",
        master=master,
    )
    config = RunConfig(method="esn+fb", plant=plant, reference=Step(level=1.0), steps=300)
    compiled = simulate(config, range(3))
    monkeypatch.setattr(SystemPlant, "compiled_step", lambda self: None)
    python = simulate(config, range(3))
    for name, values in compiled.signals.items():
        np.testing.assert_array_equal(values, python.signals[name], err_msg=name)
    assert np.ptp(compiled.signals["y"]) > 0.1


def test_a_model_exchange_component_handles_its_events_and_the_system_counts_them():
    plant = SystemPlant(FmuPlantConfig(path=build_ssp("overflow"), step_size=H, scaling="none"))
    try:
        plant.reset(seeds=np.arange(2))
        for _ in range(STEPS):
            plant.step(np.full((2, 1), 0.25))  # enough inflow to reach the weir
        assert plant.model_exchange and (plant.seed_columns()["events"] > 0).all()
        assert plant.compiled_step() is None  # model exchange is stepped from Python
    finally:
        plant.close()


def test_inline_parameter_values_with_a_prefix_bind_as_a_file_does(tmp_path):
    """A system-level binding written inline (ssd:ParameterValues) with prefix="tank." gives the
    tank the value its parameter file would."""
    inline = (
        '<ssd:ParameterBindings><ssd:ParameterBinding prefix="tank."><ssd:ParameterValues>'
        '<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"'
        ' version="1.0" name="inline"><ssv:Parameters><ssv:Parameter name="area">'
        '<ssv:Real value="2.0"/></ssv:Parameter></ssv:Parameters></ssv:ParameterSet>'
        "</ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings><ssd:Elements>"
    )
    path = _rewritten(tmp_path, _system(tmp_path), lambda s: s.replace("<ssd:Elements>", inline, 1))
    with open_ssp(path) as archive:
        assert archive.component("tank").parameters == (("area", "2.0"),)
    _, bound = _open_loop(path)
    _, given = _open_loop(_system(tmp_path), parameters={"tank.area": 2.0})
    np.testing.assert_array_equal(bound, given)


def test_tune_multiplies_the_systems_own_step():
    """``tune``'s ``step_factor`` multiplies the sample period a run of the system would use
    (the components' smallest DefaultExperiment step), read from the .ssp as for an FMU."""
    from esn_fmu import RunConfig, Step
    from esn_fmu.search_space import own_step

    plant = FmuPlantConfig(path=build_ssp("valve_tank"), inputs="command", outputs="level")
    assert own_step(RunConfig(plant=plant, reference=Step(level=1.0))) == 0.5
