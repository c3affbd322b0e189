"""An FMI 3.0 Model Exchange model with a time event, built with pythonfmu3.

dx/dt = a, with a = +1 until the time event at t_switch (a parameter, off the communication grid) and -1 after
it: x(t) = t before t_switch and 2 t_switch - t after (closed form).
"""

from pythonfmu3 import Fmi3Causality, Fmi3Slave, Fmi3UpdateDiscreteStatesResult, Fmi3Variability, Float64, ModelExchange


class SwitchedRamp3(Fmi3Slave, ModelExchange):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = "Ramp that turns round at a time event (cosim FMI 3.0 test model)"
        self.time = 0.0
        self.x, self.der_x, self.a, self.t_switch = 0.0, 1.0, 1.0, 0.2345
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        self.register_variable(Float64("x", causality=Fmi3Causality.output, start=0.0,
                                       variability=Fmi3Variability.continuous, initial="exact"))
        self.register_variable(Float64("der_x", causality=Fmi3Causality.local, variability=Fmi3Variability.continuous,
                                       derivative=1))
        self.register_variable(Float64("a", causality=Fmi3Causality.output, variability=Fmi3Variability.discrete,
                                       initial="exact", start=1.0))
        self.register_variable(Float64("t_switch", causality=Fmi3Causality.parameter,
                                       variability=Fmi3Variability.fixed, start=0.2345))

    def get_continuous_state_derivatives(self):
        self.der_x = self.a
        return [self.der_x]

    def update_discrete_states(self):
        if self.time >= self.t_switch:
            self.a = -1.0
            return Fmi3UpdateDiscreteStatesResult()
        return Fmi3UpdateDiscreteStatesResult(nextEventTimeDefined=True, nextEventTime=self.t_switch)
