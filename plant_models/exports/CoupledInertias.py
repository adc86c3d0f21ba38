"""Two inertias coupled by a lightly damped shaft, the second with viscous friction to ground:
a drive line as a PythonFMU user writes one (no units, no ranges, vector-style names)."""

from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class CoupledInertias(Fmi2Slave):
    author = "esn-fmu (a PythonFMU export for the third-party table)"
    description = "torque on inertia 1, shaft to inertia 2, friction on 2; outputs the speeds"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=60.0, step_size=0.01)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.tau = 0.0
        self.J1 = 1.0
        self.J2 = 2.0
        self.k = 50.0
        self.d = 0.5
        self.b = 0.2
        self.phi = 0.0  # shaft twist
        self.w1 = 0.0
        self.w2 = 0.0
        self.register_variable(Real("tau", causality=Fmi2Causality.input))
        for name in ("J1", "J2", "k", "d", "b"):
            self.register_variable(
                Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable)
            )
        self.register_variable(Real("w[1]", causality=Fmi2Causality.output, getter=lambda: self.w1))
        self.register_variable(Real("w[2]", causality=Fmi2Causality.output, getter=lambda: self.w2))

    def do_step(self, current_time, step_size):
        n = 10
        h = step_size / n
        for _ in range(n):  # semi-implicit Euler, ten substeps
            torque = self.k * self.phi + self.d * (self.w1 - self.w2)
            self.w1 += h * (self.tau - torque) / self.J1
            self.w2 += h * (torque - self.b * self.w2) / self.J2
            self.phi += h * (self.w1 - self.w2)
        return True
