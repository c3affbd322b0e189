"""The FMI framework of ``fmus/framework/fmu_core.c`` at its edges, through the raw fmi2 functions where fmpy's
wrappers would not pass the argument: the host's memory callbacks, NULL arrays, log categories, the stop time and
the communication point at their bounds, the time after a change of step, the serialised state's header."""

from __future__ import annotations

import ctypes
import math
import struct

import pytest
from fmpy import calloc, free
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

from test_fmu_closed_form import _normal
from test_fmu_support import Plant, unpacked

QUIET = {"encoder_resolution": 0.0, "noise_std": 0.0}
LAST_SUCCESSFUL_TIME = 2  # fmi2StatusKind fmi2LastSuccessfulTime


def tolerance_s(t_s: float, h_s: float) -> float:
    """The communication point's tolerance as the framework documents it: 1e-9 max(1, |t|) + 1e-6 h."""
    return 1e-9 * max(1.0, abs(t_s)) + 1e-6 * h_s


def status_of(call) -> int:
    """0 if ``call()`` returns, 3 if fmpy raises on fmi2Error."""
    try:
        call()
    except FMICallException:
        return 3
    return 0


# ---------------------------------------------------------------------------------------------- the host's memory

class Host:
    """An FMU instantiated with memory callbacks that record every request (and may refuse one) and a logger that
    records the instance name it is given."""

    def __init__(self, name: str, refuse_call: int | None = None) -> None:
        unzip_dir, md = unpacked()
        self.requests: list[tuple[int, int]] = []
        self.allocated: set[int] = set()
        self.freed: list[int] = []
        self.names: list[str] = []
        self.messages: list[str] = []

        def allocate(nobj, size):  # noqa: ANN001 - ctypes callback
            self.requests.append((nobj, size))
            if refuse_call is not None and len(self.requests) == refuse_call:
                return None
            address = calloc(nobj, size)
            self.allocated.add(address)
            return address

        def release(address):  # noqa: ANN001 - ctypes callback
            self.freed.append(address)
            free(address)

        def logger(env, instance_name, status, category, message):  # noqa: ANN001 - ctypes callback
            self.names.append(instance_name.decode())
            self.messages.append(message.decode())

        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(allocate)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(release)
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip_dir, modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=name)


def test_the_instance_name_is_copied_whole_into_memory_of_its_length_plus_one():
    name = "axis-table-7"
    host = Host(name)
    host.fmu.instantiate(callbacks=host.callbacks)
    assert (1, len(name) + 1) in host.requests
    host.fmu.setDebugLogging(True, ["logEvents"])
    host.fmu.reset()  # logs an event under the instance's own copy of the name
    host.fmu.setupExperiment(startTime=0.0)
    host.fmu.enterInitializationMode()
    host.fmu.exitInitializationMode()
    assert host.names and set(host.names) == {name}
    host.fmu.freeInstance()


def test_a_refused_allocation_of_the_name_is_reported_with_its_size():
    name = "spindle"
    host = Host(name, refuse_call=2)  # the instance first, then its name
    with pytest.raises(Exception):
        host.fmu.instantiate(callbacks=host.callbacks)
    assert host.requests[1] == (1, len(name) + 1)
    assert any(f"out of memory ({len(name) + 1} bytes)" in m for m in host.messages)


@pytest.mark.parametrize("compliance", [False, True])
def test_the_hosts_logger_and_memory_serve_the_instance_after_steps_of_either_screw_model(compliance):
    """Every block the FMU took from the host's allocator goes back through the host's freeMemory, and an error
    after a few steps reaches the host's logger."""
    host = Host("table")
    host.fmu.instantiate(callbacks=host.callbacks)
    host.fmu.setupExperiment(startTime=0.0)
    vr = {v.name: v.valueReference for v in unpacked()[1].modelVariables}
    host.fmu.setBoolean([vr["compliance"]], [compliance])
    host.fmu.setReal([vr["encoder_resolution"]], [0.0])
    host.fmu.enterInitializationMode()
    host.fmu.exitInitializationMode()
    for n in range(5):
        host.fmu.setReal([vr["u_x"], vr["u_y"]], [1.0, -1.0])
        host.fmu.doStep(n * 1e-3, 1e-3)
    with pytest.raises(FMICallException):
        host.fmu.doStep(1.0, 1e-3)
    assert any("currentCommunicationPoint = 1 s" in m for m in host.messages)
    state = host.fmu.getFMUstate()
    host.fmu.freeFMUstate(state)
    host.fmu.freeInstance()
    assert len(host.allocated) == 3  # the instance, its name, one state
    assert sorted(host.freed) == sorted(host.allocated)


# ---------------------------------------------------------------------------------------------- logging

def _event_messages(plant: Plant) -> list[str]:
    return [m for _, category, m in plant.messages if category == "logEvents"]


def test_events_are_not_logged_while_logging_is_off():
    plant = Plant(dict(QUIET))  # fmpy instantiates with loggingOn = false
    plant.step(1e-3)
    assert _event_messages(plant) == []


@pytest.mark.parametrize("categories, logged", [(["logStatusError"], False), (["logStatusWarning"], False),
                                                (["logEvents"], True), ([], True)])
def test_events_are_logged_only_in_their_category(categories, logged):
    plant = Plant(dict(QUIET), initialize=False)
    plant.fmu.setDebugLogging(True, categories)
    plant.initialize()
    assert bool(_event_messages(plant)) is logged
    if logged:
        assert "initialised at t = 0 s" in _event_messages(plant)


def test_no_categories_may_come_as_a_null_array():
    plant = Plant(dict(QUIET), initialize=False)
    assert plant.fmu.fmi2SetDebugLogging(plant.fmu.component, 1, 0, None) == 0
    plant.initialize()
    assert _event_messages(plant)  # no categories: all of them


def test_an_unknown_category_is_reported_with_its_place_in_the_list():
    plant = Plant(dict(QUIET), initialize=False)
    with pytest.raises(FMICallException):
        plant.fmu.setDebugLogging(True, ["logEvents", "logNoSuchThing", "logStatusError"])
    assert '"logNoSuchThing" (category 2 of 3)' in plant.errors()[-1]


def test_an_empty_instance_name_is_refused_with_a_message():
    unzip_dir, md = unpacked()
    messages: list[str] = []

    def logger(env, instance_name, status, category, message):  # noqa: ANN001 - ctypes callback
        messages.append(message.decode())

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip_dir, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="")
    with pytest.raises(Exception):
        fmu.instantiate(callbacks=callbacks)
    assert messages == ["fmi2Instantiate: the instance name must be a non-empty string"]


def test_a_percent_sign_in_a_message_reaches_a_printf_style_host_doubled():
    """The host's logger formats the message again: the FMU doubles every '%' so that it prints verbatim."""
    plant = Plant(dict(QUIET), initialize=False)
    with pytest.raises(FMICallException):
        plant.fmu.setDebugLogging(True, ["log%d%%"])
    assert plant.errors()[-1] == ('fmi2SetDebugLogging: unknown log category "log%%d%%%%" (category 1 of 1); known: '
                                  "logEvents, logStatusWarning, logStatusError")


@pytest.mark.parametrize("kind", [0, 1, 3])  # fmi2DoStepStatus, fmi2PendingStatus, fmi2Terminated
def test_only_the_last_successful_time_is_a_real_status(kind):
    plant = Plant(dict(QUIET))
    with pytest.raises(FMICallException):
        plant.fmu.getRealStatus(kind)
    assert plant.errors()[-1] == (f"fmi2GetRealStatus: status kind {kind} is not available (only "
                                  "fmi2LastSuccessfulTime = 2)")


@pytest.mark.parametrize("kind", [0, 1, 2])
def test_only_terminated_is_a_boolean_status(kind):
    plant = Plant(dict(QUIET))
    assert not plant.fmu.getBooleanStatus(3)  # fmi2Terminated: the FMU never asks to stop
    with pytest.raises(FMICallException):
        plant.fmu.getBooleanStatus(kind)


# ---------------------------------------------------------------------------------------------- experiment

def test_the_stop_time_may_equal_the_start_time_but_not_be_infinite():
    plant = Plant(dict(QUIET), initialize=False)
    plant.fmu.setupExperiment(startTime=0.5, stopTime=0.5)
    with pytest.raises(FMICallException):
        plant.fmu.setupExperiment(startTime=0.5, stopTime=math.inf)
    assert "stopTime = inf s must be finite" in plant.errors()[-1]


@pytest.mark.parametrize("get", [True, False])
def test_no_values_may_come_as_null_arrays_but_some_values_may_not(get):
    plant = Plant(dict(QUIET))
    call = plant.fmu.fmi2GetReal if get else plant.fmu.fmi2SetReal
    assert call(plant.fmu.component, None, 0, None) == 0
    vr = (ctypes.c_uint * 1)(plant.vr("u_x" if not get else "x"))
    with pytest.raises(FMICallException):
        call(plant.fmu.component, vr, 1, None)
    assert "NULL array for 1 values" in plant.errors()[-1]


# ---------------------------------------------------------------------------------------------- communication point

@pytest.mark.parametrize("start_s", [100.0, -100.0])
@pytest.mark.parametrize("side", [1.0, -1.0])
def test_the_tolerance_of_the_communication_point_grows_with_the_time_on_both_sides(start_s, side):
    h = 1e-3
    for fraction, accepted in ((0.95, True), (1.05, False)):
        plant = Plant(dict(QUIET), start_time=start_s)
        offset = side * fraction * tolerance_s(start_s, h)
        assert (status_of(lambda: plant.fmu.doStep(start_s + offset, h)) == 0) is accepted
        if not accepted:
            difference = (start_s + offset) - start_s
            assert f"(difference {difference:.3g} s, tolerance {tolerance_s(start_s, h):.3g} s)" in plant.errors()[-1]


def test_a_communication_point_exactly_at_the_tolerance_is_taken():
    h = 2.0 ** -10
    point = tolerance_s(0.0, h)
    assert abs(point - 0.0) == tolerance_s(0.0, h)
    plant = Plant(dict(QUIET))
    plant.fmu.doStep(point, h)


def test_a_step_ending_exactly_at_the_stop_time_plus_its_tolerance_is_taken():
    h = 2.0 ** -10
    stop = h - tolerance_s(0.0, h)
    while stop + tolerance_s(0.0, h) < h:  # make t + h equal stop + tolerance in doubles, as the FMU computes it
        stop = math.nextafter(stop, math.inf)
    while stop + tolerance_s(0.0, h) > h:
        stop = math.nextafter(stop, -math.inf)
    assert 0.0 + h == stop + tolerance_s(0.0, h)
    plant = Plant(dict(QUIET), initialize=False)
    plant.fmu.setupExperiment(startTime=0.0, stopTime=stop)
    plant.initialize()
    plant.fmu.doStep(0.0, h)


def test_a_state_that_stops_being_finite_is_reported_with_the_steps_interval():
    h = 1e-3
    plant = Plant(dict(QUIET))
    plant.step(h)
    plant.step(h)
    t = 2 * h
    with pytest.raises(FMICallException):
        plant.step(h, d_x=1e308, d_y=-1e308)
    assert f"in the step from t = {t:.17g} s to {t + h:.17g} s" in plant.errors()[-1]


# ---------------------------------------------------------------------------------------------- time

def _time_after(steps_s: list[float]) -> float:
    plant = Plant(dict(QUIET))
    for h in steps_s:
        plant.fmu.doStep(plant.fmu.getRealStatus(LAST_SUCCESSFUL_TIME), h)
    return plant.fmu.getRealStatus(LAST_SUCCESSFUL_TIME)


@pytest.mark.parametrize("relative_change", [1e-9, -1e-9, 1e-10])
def test_a_changed_step_starts_a_new_run_of_steps(relative_change):
    """t = t_base + n h over a run of equal steps; a step that differs by more than 1e-12 of h starts a new run
    at the time reached."""
    h = 1e-3
    changed = h * (1.0 + relative_change)
    expected = (0.0 + 3 * h) + 1 * changed  # a new base at 3 h, one step of the new size
    assert _time_after([h, h, h, changed]) == expected
    expected_two = ((0.0 + 3 * h) + 2 * changed)
    assert _time_after([h, h, h, changed, changed]) == expected_two


def _step_with_an_exact_change(bound: float) -> tuple[float, float]:
    """A step h in [2^-10, 2^-9) s whose ``bound * h`` is a whole number j of h's last place, and h + j 2^-62: the
    two steps differ by exactly ``bound * h`` in doubles."""
    for j in range(4504, 9008):  # j 2^-62 / bound lies in [2^-10, 2^-9)
        h = j * 2.0 ** -62 / bound
        for _ in range(4):
            if bound * h == j * 2.0 ** -62 and 2.0 ** -10 <= h < 2.0 ** -9:
                return h, h + j * 2.0 ** -62
            h = math.nextafter(h, math.inf)
    raise AssertionError("no step found")


def test_a_step_within_1e_12_of_the_run_continues_it_up_to_the_bound():
    h = 2.0 ** -10
    assert _time_after([h, h, h * (1.0 + 5e-13)]) == 0.0 + 3 * h
    h, edge = _step_with_an_exact_change(1e-12)
    assert abs(edge - h) == 1e-12 * h  # exactly at the bound: still the same run
    assert _time_after([h, h, edge]) == 0.0 + 3 * h
    assert _time_after([h, h, edge]) != (0.0 + 2 * h) + edge


@pytest.mark.parametrize("seed", [0, 11])
def test_the_seeded_noise_is_the_generator_to_the_last_bit(seed):
    """At rest at the origin with unit noise the scales read exactly N(seed, steps taken, stream 0 or 1)."""
    plant = Plant({"encoder_resolution": 0.0, "noise_std": 1.0, "seed": seed, "x0": 0.0, "y0": 0.0,
                   "nonlinear": False})
    for n in range(1, 41):
        plant.step(1e-3, u_x=0.0, u_y=0.0, d_x=0.0, d_y=0.0)
        x, y = plant.get("x", "y")
        assert (x, y) == (_normal(seed, n, 0), _normal(seed, n, 1))


# ---------------------------------------------------------------------------------------------- serialised state

def _fnv1a_64(text: str) -> int:
    value = 1469598103934665603
    for byte in text.encode():
        value = ((value ^ byte) * 1099511628211) & ((1 << 64) - 1)
    return value


def test_the_serialised_state_starts_with_magic_size_and_the_guids_fnv1a_hash():
    plant = Plant(dict(QUIET))
    data = plant.fmu.serializeFMUstate(plant.fmu.getFMUstate())
    size, guid_hash = struct.unpack_from("<QQ", data, 8)
    assert size == len(data) - 24
    assert guid_hash == _fnv1a_64(unpacked()[1].guid)


@pytest.mark.parametrize("field_offset", [0, 8, 16])
def test_a_state_with_any_one_header_field_wrong_is_refused(field_offset):
    plant = Plant(dict(QUIET))
    good = bytearray(plant.fmu.serializeFMUstate(plant.fmu.getFMUstate()))
    good[field_offset] ^= 0x01
    with pytest.raises(FMICallException):
        plant.fmu.deSerializeFMUstate(bytes(good))
    assert "not a state of this FMU" in plant.errors()[-1]


def test_serialising_needs_a_state_and_a_buffer_of_the_stated_size():
    plant = Plant(dict(QUIET))
    fmu = plant.fmu
    state = fmu.getFMUstate()
    size = ctypes.c_size_t()
    fmu.fmi2SerializedFMUstateSize(fmu.component, state, ctypes.byref(size))
    buffer = (ctypes.c_char * size.value)()
    for args in ((None, buffer), (state, None)):
        with pytest.raises(FMICallException):
            fmu.fmi2SerializeFMUstate(fmu.component, args[0], args[1], size.value)
        assert "NULL state or buffer" in plant.errors()[-1]
    with pytest.raises(FMICallException):
        fmu.fmi2SerializeFMUstate(fmu.component, state, buffer, size.value - 1)
    assert f"{size.value - 1} bytes is too small, {size.value} bytes are needed" in plant.errors()[-1]
    with pytest.raises(FMICallException):
        fmu.deSerializeFMUstate(bytes(size.value + 8))
    assert f"{size.value + 8} bytes given, a state of this FMU has {size.value} bytes" in plant.errors()[-1]
    out = ctypes.c_void_p()
    for args in ((None, ctypes.byref(out)), (buffer, None)):
        with pytest.raises(FMICallException):
            fmu.fmi2DeSerializeFMUstate(fmu.component, args[0], size.value, args[1])
        assert "NULL buffer or state pointer" in plant.errors()[-1]
