"""The FMI 3.0 entry points of the framework (``fmus/framework/fmi3/fmu_framework3.c``) on the XY table's FMI 3.0
build, through fmpy's ``FMU3Slave`` and the raw ``fmi3*`` functions: instantiation's refusals with their messages,
the time read among the model's variables, empty requests."""

from __future__ import annotations

import ctypes

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi3 import FMU3Slave, fmi3LogMessageCallback

from cosim.fmi.build import build_fmu
from test_fmu_support import MODEL_DIR


@pytest.fixture(scope="module")
def fmi3_build(tmp_path_factory):
    path = build_fmu(MODEL_DIR, tmp_path_factory.mktemp("fmi3") / "xytable-fmi3.fmu", fmi_version="3.0")
    return extract(str(path)), read_model_description(str(path))


def _slave(fmi3_build, name: str = "table", token: str | None = None):
    unzip_dir, md = fmi3_build
    messages: list[str] = []

    def log(env, status, category, message):  # noqa: ANN001 - ctypes callback
        messages.append(message.decode())

    callback = fmi3LogMessageCallback(log)
    fmu = FMU3Slave(guid=token or md.guid, unzipDirectory=unzip_dir,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    fmu._keep_callback = callback  # the callback must outlive the instance
    return fmu, callback, messages, {v.name: v.valueReference for v in md.modelVariables}


def test_an_empty_instance_name_and_a_wrong_token_are_refused_with_their_messages(fmi3_build):
    fmu, callback, messages, _ = _slave(fmi3_build, name="")
    with pytest.raises(Exception):
        fmu.instantiate(logMessage=callback)
    assert messages == ["fmi3InstantiateCoSimulation: the instance name must be a non-empty string"]
    fmu, callback, messages, _ = _slave(fmi3_build, token="{not-this-fmu}")
    with pytest.raises(Exception):
        fmu.instantiate(logMessage=callback)
    assert len(messages) == 1 and 'instantiationToken "{not-this-fmu}" does not match' in messages[0]


def test_the_time_is_read_among_the_models_variables_in_the_order_asked(fmi3_build):
    fmu, callback, messages, vr = _slave(fmi3_build)
    fmu.instantiate(logMessage=callback)
    fmu.enterInitializationMode(startTime=0.25)
    fmu.exitInitializationMode()
    for n in range(3):
        fmu.doStep(0.25 + n * 1e-3, 1e-3)
    time_vr = vr["time"]
    got = fmu.getFloat64([vr["x_true"], time_vr, vr["u_x"], time_vr], 4)
    assert got[1] == got[3] == 0.25 + 3 * 1e-3
    assert got[0] == fmu.getFloat64([vr["x_true"]])[0] and got[2] == 0.0
    # the raw call with arrays one longer than asked: nothing read or written past nvr
    refs = (ctypes.c_uint32 * 3)(time_vr, vr["x_true"], time_vr)
    values = (ctypes.c_double * 3)(-1.0, -1.0, -7.0)
    assert fmu.fmi3GetFloat64(fmu.component, refs, 2, values, 2) == 0
    assert list(values) == [0.25 + 3 * 1e-3, got[0], -7.0]
    assert fmu.fmi3GetFloat64(fmu.component, None, 0, None, 0) == 0
    with pytest.raises(Exception):  # one value asked without its reference
        fmu.fmi3GetFloat64(fmu.component, None, 1, values, 1)
    assert messages[-1] == "fmi3GetFloat64: NULL array for 1 values"
    fmu.terminate()
    fmu.freeInstance()
