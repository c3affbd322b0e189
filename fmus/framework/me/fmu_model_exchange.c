/*
 * FMI 2.0 Model Exchange entry points of the framework, compiled into builds with FMU_MODEL_EXCHANGE (cosim
 * build-fmu --model-exchange), which then export both interfaces.  The model's fmu_model_derivatives gives
 * dx/dt of the state s.x; the host integrates it.  A model may declare MODEL_N_EVENT_INDICATORS (default 0): the
 * host then locates their sign changes (state events) and the model's fmu_model_state_event updates its
 * discrete variables at fmi2NewDiscreteStates of such an event.  There are no time events.  Outputs follow
 * the state set by the host.
 */
#include <string.h>

#include "fmu_core.h"

#define ME_INSTANCE(c, function)                                                                      \
    FmuInstance *inst = (FmuInstance *)(c);                                                           \
    if (inst == NULL) return fmi2Error;                                                               \
    if (!inst->model_exchange) {                                                                      \
        fmu_log_error(inst, "%s: the instance was instantiated for Co-Simulation", function);         \
        return fmi2Error;                                                                             \
    }

static int count_ok(FmuInstance *inst, const char *function, size_t n, size_t expected, const void *array) {
    if (n != expected) {
        fmu_log_error(inst, "%s: %u values asked, the model has %u", function, (unsigned)n, (unsigned)expected);
        return 0;
    }
    if (n > 0 && array == NULL) {
        fmu_log_error(inst, "%s: NULL array for %u values", function, (unsigned)n);
        return 0;
    }
    return 1;
}

fmi2Status fmu_me_get_real(FmuInstance *inst, const unsigned vr[], size_t nvr, double value[]) {
    double dxdt[MODEL_N_STATES];
    int have_derivatives = 0;
    for (size_t i = 0; i < nvr; i++) {
        const unsigned k = vr ? vr[i] : 0u;
        if (k < MODEL_N_VARIABLES) {
            /* outputs follow the state the host set (initialisation mode computes its own, in fmu_get_values) */
            if (inst->model_exchange && inst->s.mode != FMU_MODE_INITIALIZATION) fmu_model_outputs(inst);
            if (fmu_get_values(inst, "fmi2GetReal", &vr[i], 1, FMU_REAL, FMU_C_DOUBLE, &value[i]) != fmi2OK)
                return fmi2Error;
        } else if (k < MODEL_N_VARIABLES + MODEL_N_STATES) {
            if (!fmu_allowed(inst, "fmi2GetReal", FMU_MODES_GET)) return fmi2Error;
            value[i] = inst->s.x[k - MODEL_N_VARIABLES];
        } else if (k < MODEL_N_VARIABLES + 2 * MODEL_N_STATES) {
            if (!fmu_allowed(inst, "fmi2GetReal", FMU_MODES_GET)) return fmi2Error;
            if (!have_derivatives) fmu_model_derivatives(inst, dxdt);
            have_derivatives = 1;
            value[i] = dxdt[k - MODEL_N_VARIABLES - MODEL_N_STATES];
        } else {
            fmu_log_error(inst, "fmi2GetReal: unknown value reference %u (this FMU has value references 0 to %d)", k,
                          MODEL_N_VARIABLES + 2 * MODEL_N_STATES - 1);
            return fmi2Error;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    ME_INSTANCE(c, "fmi2SetTime");
    if (!fmu_allowed(inst, "fmi2SetTime", FMU_MODE_STEP_COMPLETE)) return fmi2Error;
    inst->me_time_s = time;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    ME_INSTANCE(c, "fmi2SetContinuousStates");
    if (!fmu_allowed(inst, "fmi2SetContinuousStates", FMU_MODE_STEP_COMPLETE)) return fmi2Error;
    if (!count_ok(inst, "fmi2SetContinuousStates", nx, MODEL_N_STATES, x)) return fmi2Error;
    for (size_t i = 0; i < nx; i++) {
        if (!isfinite(x[i])) {
            fmu_log_error(inst, "fmi2SetContinuousStates: state %u is %g", (unsigned)i, x[i]);
            return fmi2Error;
        }
    }
    memcpy(inst->s.x, x, nx * sizeof x[0]);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    ME_INSTANCE(c, "fmi2GetDerivatives");
    if (!fmu_allowed(inst, "fmi2GetDerivatives", FMU_MODES_GET)) return fmi2Error;
    if (!count_ok(inst, "fmi2GetDerivatives", nx, MODEL_N_STATES, derivatives)) return fmi2Error;
    fmu_model_derivatives(inst, derivatives);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    ME_INSTANCE(c, "fmi2GetEventIndicators");
    if (!fmu_allowed(inst, "fmi2GetEventIndicators", FMU_MODES_GET)) return fmi2Error;
    if (!count_ok(inst, "fmi2GetEventIndicators", ni, MODEL_N_EVENT_INDICATORS, eventIndicators)) return fmi2Error;
#if MODEL_N_EVENT_INDICATORS > 0
    fmu_model_event_indicators(inst, eventIndicators);
#endif
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    ME_INSTANCE(c, "fmi2GetContinuousStates");
    if (!fmu_allowed(inst, "fmi2GetContinuousStates", FMU_MODES_GET)) return fmi2Error;
    if (!count_ok(inst, "fmi2GetContinuousStates", nx, MODEL_N_STATES, x)) return fmi2Error;
    memcpy(x, inst->s.x, nx * sizeof x[0]);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    ME_INSTANCE(c, "fmi2GetNominalsOfContinuousStates");
    if (!count_ok(inst, "fmi2GetNominalsOfContinuousStates", nx, MODEL_N_STATES, x_nominal)) return fmi2Error;
    fmu_model_nominals(inst, x_nominal);
    return fmi2OK;
}

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    ME_INSTANCE(c, "fmi2EnterEventMode");
    if (!fmu_allowed(inst, "fmi2EnterEventMode", FMU_MODE_STEP_COMPLETE)) return fmi2Error;
    inst->me_event_pending = 1; /* the host entered Event Mode from continuous time: a state event */
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo) {
    ME_INSTANCE(c, "fmi2NewDiscreteStates");
    if (!fmu_allowed(inst, "fmi2NewDiscreteStates", FMU_MODE_STEP_COMPLETE)) return fmi2Error;
    if (eventInfo == NULL) {
        fmu_log_error(inst, "fmi2NewDiscreteStates: NULL eventInfo");
        return fmi2Error;
    }
    memset(eventInfo, 0, sizeof *eventInfo); /* settled at once, no time event */
#if MODEL_N_EVENT_INDICATORS > 0
    if (inst->me_event_pending) fmu_model_state_event(inst);
#endif
    inst->me_event_pending = 0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    ME_INSTANCE(c, "fmi2EnterContinuousTimeMode");
    return fmu_allowed(inst, "fmi2EnterContinuousTimeMode", FMU_MODE_STEP_COMPLETE) ? fmi2OK : fmi2Error;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    ME_INSTANCE(c, "fmi2CompletedIntegratorStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!fmu_allowed(inst, "fmi2CompletedIntegratorStep", FMU_MODE_STEP_COMPLETE)) return fmi2Error;
    if (enterEventMode) *enterEventMode = fmi2False;
    if (terminateSimulation) *terminateSimulation = fmi2False;
    return fmi2OK;
}
