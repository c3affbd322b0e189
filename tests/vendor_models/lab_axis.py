"""A configurable linear test axis for the identification tests, built with pythonfmu.

One axis per instance: a driven mass ``m1`` (the motor side, read by ``motor_position``) and, where
``m2 > 0``, a table ``m2`` coupled to it by a spring ``k12`` and damper ``c12`` (read by
``table_position``; with ``m2 = 0`` both outputs read ``m1``). The table (the last mass) has a viscous
damper ``c2`` (``c1`` on ``m1``), a spring to ground ``k_ground`` and Coulomb friction ``F_c``
(``F_c tanh(v / v_eps)``, smooth so that RK4 integrates it). The drive force ``drive_force`` [N] acts
``delay_steps`` communication steps late (a drive's dead time). ``table_position`` carries seeded
Gaussian noise ``noise_std`` and a drift ``drift_m_s`` (a sensor creeping at a constant rate).
Integrated with classical RK4 at ``substeps`` substeps per communication step. SI units throughout.
"""

import math
import random

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real

UNITS = {"N": {"kg": 1, "m": 1, "s": -2}, "m": {"m": 1}}
VARIABLE_UNITS = {"drive_force": "N", "table_position": "m", "start_position": "m"}
PARAMETERS = ("m1", "m2", "k12", "c12", "c1", "c2", "k_ground", "F_c", "v_eps", "noise_std", "drift_m_s",
              "start_position")


class LabAxis(Fmi2Slave):
    description = "Configurable linear test axis: rigid, spring to ground, two-mass, friction, dead time (cosim)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.drive_force = 0.0
        self.table_position = 0.0
        self.motor_position = 0.0
        self.m1, self.m2, self.k12, self.c12 = 20.0, 0.0, 0.0, 0.0
        self.c1, self.c2, self.k_ground, self.F_c, self.v_eps = 100.0, 0.0, 0.0, 0.0, 1e-4
        self.noise_std, self.drift_m_s, self.start_position = 0.0, 0.0, 0.0
        self.delay_steps, self.seed, self.substeps = 0, 1, 8
        self.register_variable(Real("drive_force", causality=Fmi2Causality.input,
                                    variability=Fmi2Variability.continuous))
        for name in ("table_position", "motor_position"):
            self.register_variable(Real(name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous))
        for name in PARAMETERS:
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        for name in ("delay_steps", "seed", "substeps"):
            self.register_variable(Integer(name, causality=Fmi2Causality.parameter,
                                           variability=Fmi2Variability.fixed))

    def to_xml(self, model_options=dict()):
        from _units_xml import add_units

        return add_units(super().to_xml(model_options), UNITS, VARIABLE_UNITS)

    def exit_initialization_mode(self):
        self._state = [self.start_position, 0.0, self.start_position, 0.0]  # s1, v1, s2, v2
        self._queue = [0.0] * int(self.delay_steps)
        self._random = random.Random(int(self.seed))
        self._time = 0.0
        self._publish()

    def _publish(self):
        s1, _, s2, _ = self._state
        table = s2 if self.m2 > 0 else s1
        noise = self._random.gauss(0.0, self.noise_std) if self.noise_std > 0 else 0.0
        self.table_position = table + noise + self.drift_m_s * self._time
        self.motor_position = s1

    def _derivatives(self, x, force):
        s1, v1, s2, v2 = x
        if self.m2 > 0:
            spring = self.k12 * (s1 - s2) + self.c12 * (v1 - v2)
            table = -self.c2 * v2 - self.k_ground * (s2 - self.start_position) - self.F_c * math.tanh(v2 / self.v_eps)
            return (v1, (force - self.c1 * v1 - spring) / self.m1, v2, (spring + table) / self.m2)
        table = -self.k_ground * (s1 - self.start_position) - self.F_c * math.tanh(v1 / self.v_eps)
        return (v1, (force - (self.c1 + self.c2) * v1 + table) / self.m1, 0.0, 0.0)

    def do_step(self, current_time, step_size):
        if self._queue:
            self._queue.append(self.drive_force)
            force = self._queue.pop(0)
        else:
            force = self.drive_force
        n = max(1, int(self.substeps))
        dt = step_size / n
        x = self._state
        for _ in range(n):
            k1 = self._derivatives(x, force)
            k2 = self._derivatives([a + 0.5 * dt * b for a, b in zip(x, k1)], force)
            k3 = self._derivatives([a + 0.5 * dt * b for a, b in zip(x, k2)], force)
            k4 = self._derivatives([a + dt * b for a, b in zip(x, k3)], force)
            x = [a + dt / 6.0 * (b1 + 2 * b2 + 2 * b3 + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)]
        self._state = x
        self._time = current_time + step_size
        self._publish()
        return True
