"""The plants with several inputs and outputs: the quadruple tank as Johansson (2000) publishes it,
the coupling each plant is for, and their FMUs against FMPy's simulate_fmu (the oracle), open loop.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from plant_models.fmus import MIMO_ZOO, build_fmu
from plant_models.mimo import MIMO_MODELS, mimo_model


def _linearised(name):
    """``(A, B)`` of the model at its start (its operating point), by central differences."""
    model = mimo_model(name)
    p = model.parameter_values()
    x0, u0 = model.start_states(1), model.rest_inputs()[None]
    n, m, eps = x0.shape[1], u0.shape[1], 1e-6
    A, B = np.zeros((n, n)), np.zeros((n, m))
    for j in range(n):
        d = np.zeros((1, n))
        d[0, j] = eps
        A[:, j] = (model.derivatives(x0 + d, u0, p) - model.derivatives(x0 - d, u0, p))[0] / 2 / eps
    for j in range(m):
        d = np.zeros((1, m))
        d[0, j] = eps
        B[:, j] = (model.derivatives(x0, u0 + d, p) - model.derivatives(x0, u0 - d, p))[0] / 2 / eps
    return A, B


def _transmission_zeros(name):
    """The finite zeros of ``C (sI - A)^-1 B``, the lower levels from the pumps."""
    A, B = _linearised(name)
    C = np.eye(2, 4)
    system = np.block([[A, B], [C, np.zeros((2, 2))]])
    shift = np.block([[np.eye(4), np.zeros((4, 2))], [np.zeros((2, 6))]])
    zeros = scipy.linalg.eigvals(system, shift)
    return np.sort(zeros[np.isfinite(zeros)].real)


@pytest.mark.parametrize(
    "name, time_constants, zeros",
    [
        # Johansson 2000, section IV: T_i = (A_i / a_i) sqrt(2 h_i0 / g) and the zeros of P-, P+
        ("quadruple_tank", (62, 90, 23, 30), (-0.060, -0.018)),
        ("quadruple_tank_nmp", (63, 91, 39, 56), (-0.057, 0.013)),
    ],
)
def test_the_quadruple_tank_has_the_published_time_constants_and_zeros(name, time_constants, zeros):
    A, _ = _linearised(name)
    # published rounded down to whole seconds (T3 = 23.9 s of P- is "23")
    assert np.allclose(-1 / np.diag(A), time_constants, rtol=0.04)
    assert np.allclose(_transmission_zeros(name), zeros, atol=0.002)


def test_the_valve_ratios_decide_the_zero_minimum_phase_below_one_and_not_above():
    p_minus = mimo_model("quadruple_tank").parameter_values()
    p_plus = mimo_model("quadruple_tank_nmp").parameter_values()
    assert (
        p_minus["gamma1"] + p_minus["gamma2"] > 1 and max(_transmission_zeros("quadruple_tank")) < 0
    )
    assert (
        p_plus["gamma1"] + p_plus["gamma2"] < 1
        and max(_transmission_zeros("quadruple_tank_nmp")) > 0
    )


def test_the_published_operating_point_is_at_rest_to_its_published_precision():
    for name in ("quadruple_tank", "quadruple_tank_nmp"):
        model = mimo_model(name)
        dx = model.derivatives(
            model.start_states(1), model.rest_inputs()[None], model.parameter_values()
        )
        # levels published to 0.1 cm: the drift they leave is under 0.01 cm/s
        assert np.abs(dx).max() < 0.01, (name, dx)


def _held(name, u, steps):
    """The outputs after ``steps`` samples with the inputs ``u`` held, from rest."""
    model = mimo_model(name)
    p = model.parameter_values()
    x = model.start_states(1)
    for _ in range(steps):
        x = model.advance(x, np.asarray(u, dtype=float)[None], p)
    return model.output(x, p)[0]


def test_each_input_moves_both_outputs_the_coupling_the_plants_are_for():
    rest = {name: _held(name, mimo_model(name).rest_inputs(), 60) for name in MIMO_MODELS}
    # one zone heated: the other warms through the wall
    t1, t2 = _held("two_zone", [2000.0, 0.0], 60) - rest["two_zone"]
    assert t1 > 10 and 0.5 < t2 < t1
    # the hot valve opened: the level rises and the water warms; the cold one: it cools
    h, T = _held("mixing_tank", [80.0, 50.0], 60) - rest["mixing_tank"]
    assert h > 0.02 and T > 2
    h, T = _held("mixing_tank", [50.0, 80.0], 60) - rest["mixing_tank"]
    assert h > 0.02 and T < -2
    # pump 1 alone fills tank 1 directly and tank 2 through tank 4
    h1, h2 = _held("quadruple_tank", [4.0, 3.0], 300) - rest["quadruple_tank"]
    assert h1 > 1 and h2 > 0.1


def test_a_batch_of_seeds_steps_each_seed_as_alone():
    model = mimo_model("mixing_tank")
    p = model.parameter_values()
    u = np.array([[10.0, 90.0], [50.0, 50.0], [100.0, 0.0]])
    together = model.advance(model.start_states(3), u, p)
    for i in range(3):
        alone = model.advance(model.start_states(1), u[i : i + 1], p)
        np.testing.assert_array_equal(together[i : i + 1], alone)


def _excitation(name):
    """Rest, then each input moved a fifth of its range (one up, the other down), then across."""
    model = mimo_model(name)
    rest = model.rest_inputs()
    low = np.array([s.min for s in model.inputs])
    high = np.array([s.max for s in model.inputs])
    span = high - low
    parts = [rest, rest + [0.2, -0.2] * span, rest + [-0.2, 0.3] * span]
    return np.concatenate([np.tile(np.clip(u, low, high), (40, 1)) for u in parts])


def _reference(name, u):
    model = mimo_model(name)
    p = model.parameter_values()
    x = model.start_states(1)
    out = [model.output(x, p)[0]]
    for row in u:
        x = model.advance(x, row[None], p)
        out.append(model.output(x, p)[0])
    return np.array(out)


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", sorted(MIMO_ZOO))
def test_the_fmu_steps_as_the_model_in_fmpys_co_simulation_and_model_exchange(name, version):
    """FMPy's simulate_fmu, open loop: co-simulation to the last bit (the same RK4 steps), model
    exchange (FMPy's CVode at rtol 1e-9, inputs held between samples) within 1e-7."""
    from fmpy import simulate_fmu
    from fmpy.validation import validate_fmu

    model = mimo_model(name)
    path = str(build_fmu(name, version))
    assert validate_fmu(path) == []
    u = _excitation(name)
    ours = _reference(name, u)
    h = model.step_size
    dtype = [("time", float)] + [(s.name, float) for s in model.inputs]
    held = np.array([(k * h, *row) for k, row in enumerate(u)], dtype=dtype)
    outputs = [s.name for s in model.outputs]
    common = dict(stop_time=len(u) * h, output_interval=h, output=outputs)
    cs = simulate_fmu(path, input=held, step_size=h, fmi_type="CoSimulation", **common)
    np.testing.assert_array_equal(np.stack([cs[n] for n in outputs], 1)[: len(ours)], ours)
    # a step of the inputs as FMPy takes one: the sample time twice, the old values then the new
    steps = []
    for k, row in enumerate(u):
        if k and (row != u[k - 1]).any():
            steps.append((k * h, *u[k - 1]))
        steps.append((k * h, *row))
    me = simulate_fmu(
        path,
        input=np.array(steps, dtype=dtype),
        fmi_type="ModelExchange",
        relative_tolerance=1e-9,
        **common,
    )
    at = [np.flatnonzero(np.isclose(me["time"], k * h))[-1] for k in range(len(ours))]
    theirs = np.stack([me[n] for n in outputs], 1)[at]
    assert np.abs(theirs - ours).max() <= 1e-7 * np.abs(ours).max()


def test_the_fmus_declare_each_signal_as_the_model_does():
    from fmpy import read_model_description

    for name, model in MIMO_MODELS.items():
        md = read_model_description(str(build_fmu(name, 3)))
        variables = {v.name: v for v in md.modelVariables}
        assert [v.name for v in md.modelVariables if v.causality == "input"] == [
            s.name for s in model.inputs
        ]
        assert [v.name for v in md.modelVariables if v.causality == "output"] == [
            s.name for s in model.outputs
        ]
        for s in (*model.inputs, *model.outputs):
            v = variables[s.name]
            declared = tuple(None if x is None else float(x) for x in (v.min, v.max, v.nominal))
            assert (v.unit, *declared) == (s.unit, s.min, s.max, s.nominal), (name, s.name)
        assert float(md.defaultExperiment.stepSize) == model.step_size
        assert md.modelExchange is not None and md.coSimulation is not None
        assert len(md.derivatives) == len(model.states)


def test_an_unknown_plant_or_parameter_is_named():
    with pytest.raises(KeyError, match="choose one of quadruple_tank"):
        mimo_model("triple_tank")
    with pytest.raises(KeyError, match="no parameter"):
        mimo_model("two_zone").parameter_values(R_3=1.0)
