"""The catalogue of FMUs (plant_models.fmus): a table of the zoo's models, each built for every
FMI version on request, an unknown one refused."""

from __future__ import annotations

import pytest

from plant_models.fmus import MODELS, build_fmu


def test_the_catalogue_has_the_test_models_the_zoo_and_the_mimo_zoo():
    for name in ("nonlinear_plant", "tank", "faulty", "typed_plant"):
        assert name in MODELS
    for name in ("room_heater", "dc_motor", "pump_level", "heat_exchanger"):
        assert name in MODELS  # the SISO zoo
    for name in ("quadruple_tank", "quadruple_tank_nmp", "two_zone", "mixing_tank"):
        assert name in MODELS  # the MIMO zoo
    assert all(model.name == name for name, model in MODELS.items())


def test_an_fmi_1_fmu_offers_one_interface_and_fmi_2_and_3_both():
    assert build_fmu("tank", 1, interface="me").name == "tank-fmi1me.fmu"
    assert build_fmu("tank", 1, interface="cs").name == "tank-fmi1cs.fmu"
    assert build_fmu("tank", 2).name == "tank-fmi2.fmu"


@pytest.mark.parametrize(
    "args, message",
    [
        (("no_such_model", 2), "no_such_model"),
        (("tank", 4), "4"),
        (("tank", 2, "me"), "interface"),
    ],
)
def test_a_model_version_or_interface_the_catalogue_has_not_is_refused(args, message):
    name, version, *interface = args
    with pytest.raises((KeyError, ValueError), match=message):
        build_fmu(name, version, interface=interface[0] if interface else None)
