"""An FMI 3.0 Model Exchange model of a first-order lag with time events, state events and faults (pythonfmu3).

dx/dt = u - k x with the input u held over a step: x(t + h) = u / k + (x(t) - u / k) exp(-k h) (closed form).

* Time events every ``period`` s (none when ``period`` is 0): x jumps by ``jump`` at t = period, 2 period, ...
  and ``time_events`` counts them.
* A state event where x crosses ``level`` (event indicator x - level): ``crossings`` counts them.
* ``fault`` (at t >= ``fault_time``): 1 the derivative is NaN; 3 a time event at ``fault_time`` asks to end
  the simulation (terminateSimulation, after logging why); 4 the event iteration at a time event at
  ``fault_time`` never settles (discreteStatesNeedUpdate always true); 5 the event iteration that ends the
  initialisation asks to end the simulation. (An exception in a method would be an
  fmi3Error, but pythonfmu3 0.3.4 then ends the process with a segmentation fault.)
"""

import math
from types import SimpleNamespace

from pythonfmu3 import Fmi3Causality, Fmi3Slave, Fmi3Status, Fmi3Variability, Float64, Int32, ModelExchange


def _result(needs_update=False, terminate=False, values_changed=False, next_s=None) -> SimpleNamespace:
    """What fmi3UpdateDiscreteStates returns, under the names pythonfmu3's C++ side reads (its own result class
    spells ``discreteStatesNeedUpdate`` and ``nominalContinuousStatesChanged`` otherwise, so they never arrive)."""
    return SimpleNamespace(discreteStatesNeedUpdate=needs_update, terminateSimulation=terminate,
                           nominalContinuousStatesChanged=False, valuesOfContinuousStatesChanged=values_changed,
                           nextEventTimeDefined=next_s is not None, nextEventTime=0.0 if next_s is None else next_s)


class Decay3(Fmi3Slave, ModelExchange):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = "First-order lag with time and state events and faults (cosim FMI 3.0 test model)"
        self.time = 0.0
        self.x, self.der_x, self.z, self.u = 1.0, 0.0, 0.0, 0.0
        self.k, self.period, self.jump, self.level = 2.0, 0.0, 0.0, -1e300
        self.time_events, self.crossings = 0.0, 0.0
        self.fault, self.fault_time = 0, 1e300
        self._next_s = None
        self._started = False
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        self.register_variable(Float64("x", causality=Fmi3Causality.output, start=1.0,
                                       variability=Fmi3Variability.continuous, initial="exact"))
        self.register_variable(Float64("der_x", causality=Fmi3Causality.local, variability=Fmi3Variability.continuous,
                                       derivative=1))
        self.register_variable(Float64("z", causality=Fmi3Causality.local, variability=Fmi3Variability.continuous),
                               has_event_indicator=True)
        self.register_variable(Float64("u", causality=Fmi3Causality.input, start=0.0,
                                       variability=Fmi3Variability.continuous))
        for name, start in (("k", 2.0), ("period", 0.0), ("jump", 0.0), ("level", -1e300), ("fault_time", 1e300)):
            self.register_variable(Float64(name, causality=Fmi3Causality.parameter, variability=Fmi3Variability.fixed,
                                           start=start))
        self.register_variable(Int32("fault", causality=Fmi3Causality.parameter, variability=Fmi3Variability.fixed,
                                     start=0))
        for name in ("time_events", "crossings"):
            self.register_variable(Float64(name, causality=Fmi3Causality.output, variability=Fmi3Variability.discrete,
                                           initial="exact", start=0.0))

    def get_continuous_state_derivatives(self):
        if self.time >= self.fault_time and self.fault == 1:
            self.der_x = math.nan
        else:
            self.der_x = self.u - self.k * self.x
        return [self.der_x]

    def get_event_indicators(self):
        self.z = self.x - self.level
        return [self.z]

    def _time_events(self) -> list:
        """The time events still to come after the current one."""
        times = []
        if self.period > 0.0:
            times.append(self.period * (math.floor(self.time / self.period + 1e-9) + 1 if self._started else 1))
        if self.fault in (3, 4) and (not self._started or self.time < self.fault_time):
            times.append(self.fault_time)
        return times

    def update_discrete_states(self):
        if not self._started and self.fault == 5:
            return _result(terminate=True)
        at_time_event = self._next_s is not None and self.time >= self._next_s - 1e-12
        if self._started and at_time_event:
            if self.fault in (3, 4) and abs(self.time - self.fault_time) <= 1e-12:
                if self.fault == 3:
                    self.log(f"fault injected: the simulation ends at t = {self.time}", Fmi3Status.error)
                    return _result(terminate=True)
                return _result(needs_update=True)
            self.time_events += 1.0
            self.x += self.jump
        elif self._started:
            self.crossings += 1.0
        self._started = True
        times = self._time_events()
        self._next_s = min(times) if times else None
        return _result(values_changed=at_time_event and self.jump != 0.0, next_s=self._next_s)
