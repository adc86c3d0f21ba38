"""A room heated through a radiator, its thermometer noisy and half a minute late, and the room
warmer than the outside at the start: a building model as a PythonFMU user writes one."""

import random

from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class NoisyRoom(Fmi2Slave):
    author = "esn-fmu (a PythonFMU export for the third-party table)"
    description = "heater power P [W] to room temperature T [K], sensor noise and delay"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=30000.0, step_size=10.0)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.P = 0.0
        self.T_out = 283.15
        self.C_room = 6.0e4  # J/K
        self.UA = 100.0  # W/K: a time constant of 600 s, a gain of 10 mK/W
        self.delay = 30.0  # s, where the thermometer hangs
        self.noise = 0.05  # K, the thermometer's standard deviation
        self.noise_seed = 1.0
        self.T_room = 288.15
        self.T = self.T_room
        self._late = []
        self._rng = None
        self.register_variable(Real("P", causality=Fmi2Causality.input))
        for name in ("T_out", "C_room", "UA", "delay", "noise", "noise_seed"):
            self.register_variable(
                Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable)
            )
        self.register_variable(Real("T", causality=Fmi2Causality.output))

    def exit_initialization_mode(self):
        self._rng = random.Random(int(self.noise_seed))
        self.T = self.T_room + self._rng.gauss(0.0, self.noise)

    def do_step(self, current_time, step_size):
        n = 10
        h = step_size / n
        for _ in range(n):
            self.T_room += h * (self.P - self.UA * (self.T_room - self.T_out)) / self.C_room
        self._late.append(self.T_room)
        lag = int(round(self.delay / step_size))
        measured = self._late.pop(0) if len(self._late) > lag else self._late[0]
        self.T = measured + self._rng.gauss(0.0, self.noise)
        return True
