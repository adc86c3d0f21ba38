"""A first-order state-space model as the Reference FMUs' StateSpace defines one,
``x' = A x + B u``, ``y = C x + D u``, with its default ``A = 1``: unstable until a user sets
``A`` (``--parameter A=-1``)."""

import math

from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class StateSpace(Fmi2Slave):
    author = "esn-fmu (a PythonFMU export for the third-party table)"
    description = "x' = A x + B u, y = C x + D u"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=0.1)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.A = 1.0
        self.B = 1.0
        self.C = 1.0
        self.D = 0.0
        self.x = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        for name in ("A", "B", "C", "D"):
            self.register_variable(
                Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable)
            )
        self.register_variable(
            Real(
                "y",
                causality=Fmi2Causality.output,
                getter=lambda: self.C * self.x + self.D * self.u,
            )
        )

    def do_step(self, current_time, step_size):
        if self.A == 0.0:
            self.x += step_size * self.B * self.u
        else:  # exact for a held input
            e = math.exp(self.A * step_size)
            self.x = e * self.x + (e - 1.0) / self.A * self.B * self.u
        return True
