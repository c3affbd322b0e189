/*
 * FMI 2.0 Co-Simulation entry points shared by every model in fmus/ (see fmu_framework.h).  The work is done
 * by the version-independent core (fmu_core.c); this file maps the fmi2* functions onto it.
 */
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmu_core.h"

#define INSTANCE_OR_ERROR(c)                        \
    FmuInstance *inst = (FmuInstance *)(c);         \
    if (inst == NULL) return fmi2Error;

/* The host's logger formats the message again (printf style): every '%' is doubled. */
static void emit_fmi2(FmuInstance *inst, int status, const char *category, const char *text) {
    char escaped[2048];
    size_t j = 0;
    if (inst->callbacks.logger == NULL) return;
    for (size_t i = 0; text[i] != '\0' && j + 2 < sizeof escaped; i++) {
        if (text[i] == '%') escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    inst->callbacks.logger(inst->callbacks.componentEnvironment, inst->instance_name, (fmi2Status)status,
                           category, escaped);
}

/* ------------------------------------------------------------------------------------------------ */
/* inquiry, logging, creation */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    INSTANCE_OR_ERROR(c);
    return fmu_set_debug_logging(inst, "fmi2SetDebugLogging", loggingOn, nCategories, categories);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    FmuInstance probe;
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL) return NULL;
    memset(&probe, 0, sizeof probe);
    probe.callbacks = *functions;
    probe.emit = emit_fmi2;
    probe.logging_on = loggingOn ? 1 : 0;
    probe.instance_name = (char *)(instanceName ? instanceName : "(null)");
    if (instanceName == NULL || instanceName[0] == '\0') {
        fmu_log_error(&probe, "fmi2Instantiate: the instance name must be a non-empty string");
        return NULL;
    }
#ifdef FMU_MODEL_EXCHANGE
    if (fmuType != fmi2CoSimulation && fmuType != fmi2ModelExchange) {
        fmu_log_error(&probe, "fmi2Instantiate: fmuType = %d, but this FMU supports Model Exchange (%d) and "
                      "Co-Simulation (%d)", (int)fmuType, (int)fmi2ModelExchange, (int)fmi2CoSimulation);
        return NULL;
    }
#else
    if (fmuType != fmi2CoSimulation) {
        fmu_log_error(&probe, "fmi2Instantiate: fmuType = %d, but this FMU supports only Co-Simulation (%d)",
                      (int)fmuType, (int)fmi2CoSimulation);
        return NULL;
    }
#endif
    if (fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0) {
        fmu_log_error(&probe, "fmi2Instantiate: GUID \"%s\" does not match the FMU's GUID \"%s\"",
                      fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
        return NULL;
    }
    {
        FmuInstance *inst = fmu_new_instance(&probe, instanceName, "fmi2Instantiate");
        if (inst != NULL) inst->model_exchange = fmuType == fmi2ModelExchange;
        return inst;
    }
}

void fmi2FreeInstance(fmi2Component c) { fmu_free_instance((FmuInstance *)c); }

/* ------------------------------------------------------------------------------------------------ */
/* initialisation, termination, reset */

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    INSTANCE_OR_ERROR(c);
    (void)toleranceDefined;
    (void)tolerance;
    return fmu_setup_experiment(inst, "fmi2SetupExperiment", startTime, stopTimeDefined, stopTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    INSTANCE_OR_ERROR(c);
    return fmu_enter_initialization(inst, "fmi2EnterInitializationMode");
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    INSTANCE_OR_ERROR(c);
    return fmu_exit_initialization(inst, "fmi2ExitInitializationMode");
}

fmi2Status fmi2Terminate(fmi2Component c) {
    INSTANCE_OR_ERROR(c);
    return fmu_terminate(inst, "fmi2Terminate");
}

fmi2Status fmi2Reset(fmi2Component c) {
    INSTANCE_OR_ERROR(c);
    return fmu_reset(inst);
}

/* ------------------------------------------------------------------------------------------------ */
/* getters and setters */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    INSTANCE_OR_ERROR(c);
#ifdef FMU_MODEL_EXCHANGE
    return fmu_me_get_real(inst, vr, nvr, value);
#else
    return fmu_get_values(inst, "fmi2GetReal", vr, nvr, FMU_REAL, FMU_C_DOUBLE, value);
#endif
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    INSTANCE_OR_ERROR(c);
    return fmu_get_values(inst, "fmi2GetInteger", vr, nvr, FMU_INTEGER, FMU_C_INT32, value);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    INSTANCE_OR_ERROR(c);
    return fmu_get_values(inst, "fmi2GetBoolean", vr, nvr, FMU_BOOLEAN, FMU_C_INT_BOOLEAN, value);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    INSTANCE_OR_ERROR(c);
    (void)value;
    return fmu_no_values(inst, "fmi2GetString", vr, nvr, FMU_MODES_GET, "String");
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    INSTANCE_OR_ERROR(c);
    return fmu_set_values(inst, "fmi2SetReal", vr, nvr, FMU_REAL, FMU_C_DOUBLE, value);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    INSTANCE_OR_ERROR(c);
    return fmu_set_values(inst, "fmi2SetInteger", vr, nvr, FMU_INTEGER, FMU_C_INT32, value);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    INSTANCE_OR_ERROR(c);
    return fmu_set_values(inst, "fmi2SetBoolean", vr, nvr, FMU_BOOLEAN, FMU_C_INT_BOOLEAN, value);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    INSTANCE_OR_ERROR(c);
    (void)value;
    return fmu_no_values(inst, "fmi2SetString", vr, nvr, FMU_MODES_SET, "String");
}

/* ------------------------------------------------------------------------------------------------ */
/* FMU state */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    INSTANCE_OR_ERROR(c);
    return fmu_get_state(inst, "fmi2GetFMUstate", FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    INSTANCE_OR_ERROR(c);
    return fmu_set_state(inst, "fmi2SetFMUstate", FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    INSTANCE_OR_ERROR(c);
    return fmu_free_state(inst, FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    INSTANCE_OR_ERROR(c);
    (void)FMUstate;
    return fmu_serialized_size(inst, "fmi2SerializedFMUstateSize", size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    INSTANCE_OR_ERROR(c);
    return fmu_serialize(inst, "fmi2SerializeFMUstate", FMUstate, (unsigned char *)serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    INSTANCE_OR_ERROR(c);
    return fmu_deserialize(inst, "fmi2DeSerializeFMUstate", (const unsigned char *)serializedState, size, FMUstate);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    INSTANCE_OR_ERROR(c);
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return fmu_unsupported(inst, "fmi2GetDirectionalDerivative", "providesDirectionalDerivative=false");
}

/* ------------------------------------------------------------------------------------------------ */
/* co-simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    INSTANCE_OR_ERROR(c);
    (void)vr; (void)order; (void)value;
    fmu_log_error(inst, "fmi2SetRealInputDerivatives is not supported (canInterpolateInputs=false), %u values given",
                  (unsigned)nvr);
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    INSTANCE_OR_ERROR(c);
    (void)vr; (void)order; (void)value;
    fmu_log_error(inst, "fmi2GetRealOutputDerivatives is not supported (maxOutputDerivativeOrder=0), %u values asked",
                  (unsigned)nvr);
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    INSTANCE_OR_ERROR(c);
    (void)noSetFMUStatePriorToCurrentPoint;
    return fmu_do_step(inst, "fmi2DoStep", currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    INSTANCE_OR_ERROR(c);
    return fmu_unsupported(inst, "fmi2CancelStep", "fmi2DoStep is synchronous, there is no step to cancel");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    INSTANCE_OR_ERROR(c);
    (void)value;
    fmu_log_error(inst, "fmi2GetStatus: status kind %d is not available (steps are synchronous)", (int)s);
    return fmi2Error;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    INSTANCE_OR_ERROR(c);
    if (s == fmi2LastSuccessfulTime && value != NULL) {
        *value = fmu_time(inst);
        return fmi2OK;
    }
    fmu_log_error(inst, "fmi2GetRealStatus: status kind %d is not available (only fmi2LastSuccessfulTime = %d)",
                  (int)s, (int)fmi2LastSuccessfulTime);
    return fmi2Error;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    INSTANCE_OR_ERROR(c);
    (void)value;
    fmu_log_error(inst, "fmi2GetIntegerStatus: status kind %d is not available", (int)s);
    return fmi2Error;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    INSTANCE_OR_ERROR(c);
    if (s == fmi2Terminated && value != NULL) {
        *value = fmi2False;
        return fmi2OK;
    }
    fmu_log_error(inst, "fmi2GetBooleanStatus: status kind %d is not available (only fmi2Terminated = %d)", (int)s,
                  (int)fmi2Terminated);
    return fmi2Error;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    INSTANCE_OR_ERROR(c);
    (void)value;
    fmu_log_error(inst, "fmi2GetStringStatus: status kind %d is not available", (int)s);
    return fmi2Error;
}
