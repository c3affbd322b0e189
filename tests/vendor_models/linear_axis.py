"""A vendor-style single linear axis FMU for the tests, built with pythonfmu: a mass driven by a force.

``m dv/dt + c v + k s = F + F_load``, ``ds/dt = v`` (``k``: an optional spring to ground, 0 by default),
integrated with classical Runge-Kutta (RK4) at
``substeps`` fixed substeps per communication step (a different integrator from xytable.fmu's exact
solution). Position in m, velocity in m/s, forces in N. One instance per axis, each with its own
``mass``, ``damping`` and ``stiffness``.
"""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real

UNITS = {
    "N": {"kg": 1, "m": 1, "s": -2},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "kg": {"kg": 1},
    "N.s/m": {"kg": 1, "s": -1},
    "N/m": {"kg": 1, "s": -2},
}
VARIABLE_UNITS = {"drive_force": "N", "load_force": "N", "carriage_position": "m", "carriage_velocity": "m/s",
                  "mass": "kg", "damping": "N.s/m", "stiffness": "N/m", "start_position": "m"}


class LinearAxis(Fmi2Slave):
    description = "Linear axis: moving mass with viscous damping driven by a force (cosim test model)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.drive_force = 0.0
        self.load_force = 0.0
        self.mass = 10.0
        self.damping = 100.0
        self.stiffness = 0.0
        self.start_position = 0.0
        self.substeps = 10
        self.carriage_position = 0.0
        self.carriage_velocity = 0.0
        for name in ("drive_force", "load_force"):
            self.register_variable(Real(name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous))
        for name in ("carriage_position", "carriage_velocity"):
            self.register_variable(Real(name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous))
        for name in ("mass", "damping", "stiffness", "start_position"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Integer("substeps", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed))

    def to_xml(self, model_options=dict()):
        from _units_xml import add_units

        return add_units(super().to_xml(model_options), UNITS, VARIABLE_UNITS)

    def exit_initialization_mode(self):
        self.carriage_position = self.start_position
        self.carriage_velocity = 0.0

    def do_step(self, current_time, step_size):
        force = self.drive_force + self.load_force
        m, c, k = self.mass, self.damping, self.stiffness

        def accel(s, v):
            return (force - c * v - k * s) / m

        s, v = self.carriage_position, self.carriage_velocity
        n = max(1, int(self.substeps))
        dt = step_size / n
        for _ in range(n):
            k1s, k1v = v, accel(s, v)
            k2s, k2v = v + 0.5 * dt * k1v, accel(s + 0.5 * dt * k1s, v + 0.5 * dt * k1v)
            k3s, k3v = v + 0.5 * dt * k2v, accel(s + 0.5 * dt * k2s, v + 0.5 * dt * k2v)
            k4s, k4v = v + dt * k3v, accel(s + dt * k3s, v + dt * k3v)
            s += dt / 6.0 * (k1s + 2.0 * k2s + 2.0 * k3s + k4s)
            v += dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        self.carriage_position, self.carriage_velocity = s, v
        return True
