"""The numbers a run gives, held to the bit: each digest below is the sha256 of every logged
signal, the seed table's numbers and every recorded variable of one closed loop, as 22ae18d
gave them (the FMU runs with ``commissioning="off"``: the paper's settings; the commissioned
run as commissioning first gave it).  A refactoring that moves any of them moves a digest; a
change that is meant to move numbers updates the digest here and says so in its commit (and
regenerates docs/results).

The runs use the zoo's C models and the kernel's own arithmetic; the FMUs are built here by the
machine's C compiler, as CI builds them."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from esn_fmu import FmuPlantConfig, RunConfig, simulate
from esn_fmu.references import TRACKING, Step
from plant_models.fmus import build_fmu


def _digest(config: RunConfig, seeds=range(3)) -> str:
    traj = simulate(config, seeds)
    digest = hashlib.sha256()
    for name in sorted(traj.signals):
        digest.update(name.encode())
        digest.update(np.ascontiguousarray(traj.signals[name], dtype=np.float64).tobytes())
    digest.update(np.ascontiguousarray(traj.y_ref).tobytes())
    numbers = traj.seed_table.select_dtypes("number")
    for name in sorted(numbers.columns):
        digest.update(name.encode())
        digest.update(numbers[name].to_numpy(dtype=np.float64).tobytes())
    return digest.hexdigest()


def _paper(model: str, version: int, **options) -> FmuPlantConfig:
    """The catalogue's FMU with the paper's settings (commissioning off)."""
    return FmuPlantConfig(path=build_fmu(model, version), commissioning="off", **options)


CASES = {
    "paper plant, ESN+FB, tracking": (
        lambda: RunConfig(method="esn+fb", reference=TRACKING, steps=400),
        "f7b9bd9449c3fbf2c2eec4fa2ca5581625d094449c022a063c6e3d87c7bcd82b",
    ),
    "paper plant, TESN, step": (
        lambda: RunConfig(method="tesn", steps=300),
        "5c54b9aabf0efa207562022026f8511deb9581d11dc41c3dee396346fb3ecb38",
    ),
    "FMI 2 co-simulation, compiled, recorded variables": (
        lambda: RunConfig(
            method="esn+fb",
            steps=300,
            plant=_paper("typed_plant", 2, interface="cs", record=("count", "positive")),
        ),
        "37b5cb2ee0d943b0f0c8c9dd3029d35e77942f8829734cf05922e87f27b3079d",
    ),
    "FMI 3 model exchange, state events": (
        lambda: RunConfig(
            method="esn+fb",
            steps=200,
            plant=_paper("overflow_tank", 3, interface="me"),
        ),
        "5646e280168093d93100b8be412266668465331709bb7cd1c6b1eab05c70c758",
    ),
    "FMI 2 co-simulation, --scaling identify": (
        lambda: RunConfig(
            method="fb",
            steps=200,
            plant=_paper("room_heater", 2, scaling="identify", interface="cs"),
        ),
        "400586bc5cbbfb7d000e19bbbef94537ec3758ddb8b977aa07cbd19c74f95688",
    ),
    "FMI 2 co-simulation, commissioned": (
        lambda: RunConfig(
            method="esn+fb",
            steps=300,
            reference=Step(level=298.15),
            plant=FmuPlantConfig(path=build_fmu("room_heater", 2), commissioning="on"),
        ),
        "bf2ffcb3c644c7de09c53364fec53642e27eddfe6fcb73e29462522d2feb2db8",
    ),
    "2 x 2 FMU, visited scaling": (
        lambda: RunConfig(
            method="esn+fb",
            steps=300,
            reference=Step(level=(14.0, 11.0)),
            plant=_paper("quadruple_tank", 2, inputs=("v1", "v2"), outputs=("h1", "h2")),
        ),
        "7462e241cc41549fe9b33e4ece05cb6f994a39bb4e9da300c0b27332e86d4471",
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_runs_numbers_are_those_it_gave_before(case):
    make, expected = CASES[case]
    assert _digest(make()) == expected
