"""CVode set up as fmpy sets it up, its right-hand side and root function compiled
(esn_fmu.fmu.cvode): fmpy's steps exactly, a failing FMU call recorded once."""

from __future__ import annotations

import pytest


class _FakeModel:
    """A one-state model given to both solvers as C functions (ctypes callbacks): dx/dt = -x, z =
    x - 0.5, ``get_dx`` failing with ``fail_status`` from its ``fail_at``-th call on."""

    def __init__(self, fail_at=None, fail_status=3):
        import ctypes

        self.x, self.t, self.calls, self.fail_at, self.fail_status = (
            1.0,
            0.0,
            0,
            fail_at,
            fail_status,
        )
        real_p, size = ctypes.POINTER(ctypes.c_double), ctypes.c_size_t
        status = ctypes.c_int

        def set_time(comp, t):
            self.t = t
            return 0

        def set_x(comp, x, n):
            self.x = x[0]
            return 0

        def get_x(comp, x, n):
            x[0] = self.x
            return 0

        def get_dx(comp, dx, n):
            self.calls += 1
            if self.fail_at is not None and self.calls >= self.fail_at:
                return self.fail_status
            dx[0] = -self.x
            return 0

        def get_z(comp, z, n):
            z[0] = self.x - 0.5
            return 0

        def get_nominals(comp, x, n):
            x[0] = 1.0
            return 0

        kinds = {"set_time": ctypes.CFUNCTYPE(status, ctypes.c_void_p, ctypes.c_double)}
        vector = ctypes.CFUNCTYPE(status, ctypes.c_void_p, real_p, size)
        self.c = {"set_time": kinds["set_time"](set_time)}
        for key, fn in (
            ("set_x", set_x),
            ("get_x", get_x),
            ("get_dx", get_dx),
            ("get_z", get_z),
            ("get_nominals", get_nominals),
        ):
            self.c[key] = vector(fn)

    def functions(self):
        return {key: (f"fake_{key}", fn) for key, fn in self.c.items()}


def _integrate(solver, until=3.0, h=0.1):
    times, roots, t = [], [], 0.0
    while t < until - 1e-12:
        root, _, t = solver.step(t, min(t + h, until))
        times.append(t)
        roots.append(root)
    return times, roots


OPTIONS = dict(startTime=0.0, maxStep=0.1, relativeTolerance=1e-8, maxNumSteps=100_000)


def _compiled(model: _FakeModel, record) -> "CompiledCVode":  # noqa: F821
    """Our CVode on ``model``'s callbacks, failures given to ``record``."""
    from esn_fmu.fmu.cvode import CompiledCVode

    guard = lambda name, fn: lambda *a: fn(None, *a)  # noqa: E731
    return CompiledCVode(
        nx=1, nz=1, comp=0, functions=model.functions(), guard=guard, record=record, **OPTIONS
    )


def test_cvode_with_compiled_callbacks_takes_fmpys_steps_exactly():
    from fmpy.sundials import CVodeSolver

    class NoInput:
        def apply(self, t):
            pass

    theirs_model, ours_model = _FakeModel(), _FakeModel()
    theirs = CVodeSolver(
        nx=1,
        nz=1,
        input=NoInput(),
        **OPTIONS,
        **{k: (lambda fn: lambda *a: fn(None, *a))(fn) for k, fn in theirs_model.c.items()},
    )
    ours = _compiled(ours_model, pytest.fail)
    times, roots = _integrate(ours)
    assert (times, roots) == _integrate(theirs)  # the same times, bit for bit
    assert any(roots) and ours_model.x == theirs_model.x  # the root at x = 0.5 found by both
    assert ours_model.calls == theirs_model.calls > 30  # and the same number of right-hand sides


def test_a_failing_fmu_call_inside_a_compiled_callback_is_recorded_once_and_stops_the_callbacks():
    model, recorded = _FakeModel(fail_at=5), []
    solver = _compiled(model, recorded.append)
    solver.step(0.0, 0.1)
    assert [str(e) for e in recorded] == ["fake_get_dx returned error"]
    assert model.calls == 5  # after the failure no callback calls the FMU again
