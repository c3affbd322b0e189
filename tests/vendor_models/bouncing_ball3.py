"""An FMI 3.0 Model Exchange bouncing ball for the tests, built with pythonfmu3: a state event per impact.

dh/dt = v, dv/dt = -g; the event indicator is h; at an impact (h falls through 0) v becomes -e v. From rest
at height h0 the impacts come at t_1 = sqrt(2 h0 / g) and t_{k+1} = t_k + 2 e^k sqrt(2 h0 / g) (closed form).
"""

from pythonfmu3 import Fmi3Causality, Fmi3Slave, Fmi3UpdateDiscreteStatesResult, Fmi3Variability, Float64, ModelExchange


class BouncingBall3(Fmi3Slave, ModelExchange):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = "Bouncing ball, Model Exchange only (cosim FMI 3.0 test model)"
        self.time = 0.0
        self.h, self.v, self.der_h, self.der_v = 1.0, 0.0, 0.0, -9.81
        self.g, self.e = 9.81, 0.7
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        self.register_variable(Float64("h", causality=Fmi3Causality.output, start=1.0,
                                       variability=Fmi3Variability.continuous, initial="exact"),
                               has_event_indicator=True)
        self.register_variable(Float64("der_h", causality=Fmi3Causality.local, variability=Fmi3Variability.continuous,
                                       derivative=1))
        self.register_variable(Float64("v", causality=Fmi3Causality.output, start=0.0,
                                       variability=Fmi3Variability.continuous, initial="exact"))
        self.register_variable(Float64("der_v", causality=Fmi3Causality.local, variability=Fmi3Variability.continuous,
                                       derivative=3))
        self.register_variable(Float64("g", causality=Fmi3Causality.parameter, variability=Fmi3Variability.fixed,
                                       start=9.81))
        self.register_variable(Float64("e", causality=Fmi3Causality.parameter, variability=Fmi3Variability.tunable,
                                       start=0.7))

    def get_continuous_state_derivatives(self):
        self.der_h, self.der_v = self.v, -self.g
        return [self.der_h, self.der_v]

    def get_event_indicators(self):
        return [self.h]

    def update_discrete_states(self):
        if self.h <= 0.0 and self.v < 0.0:
            self.h, self.v = 0.0, -self.e * self.v
        return Fmi3UpdateDiscreteStatesResult(valuesOfContinuousStatesChanged=True)
