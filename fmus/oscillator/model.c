/*
 * Undamped harmonic oscillator per unit mass, driven by an acceleration input:
 *   dx/dt = v,  dv/dt = f - omega^2 x,   x(0) = x0, v(0) = v0.
 * With f held over a step the solution is closed-form (a rotation about x = f / omega^2), which fmu_model_step
 * applies exactly; the Model Exchange build hands the same right-hand side to the host's solver.
 * `crossings` counts the zero crossings of x: in Model Exchange as state events (event indicator x), in
 * Co-Simulation as sign changes between communication points (at most one per step when omega h < pi).
 */
#include <math.h>

#include "fmu_framework.h"

const FmuVariable fmu_model_variables[MODEL_N_VARIABLES] = {
    [VR_F] = {"f", FMU_REAL, FMU_INPUT, 0.0, -INFINITY, INFINITY, 0},
    [VR_X] = {"x", FMU_REAL, FMU_OUTPUT, 0.0, -INFINITY, INFINITY, 0},
    [VR_V] = {"v", FMU_REAL, FMU_OUTPUT, 0.0, -INFINITY, INFINITY, 0},
    [VR_OMEGA] = {"omega", FMU_REAL, FMU_PARAMETER, 6.283185307179586, 0.0, INFINITY, 1},
    [VR_X0] = {"x0", FMU_REAL, FMU_PARAMETER, 1.0, -INFINITY, INFINITY, 0},
    [VR_V0] = {"v0", FMU_REAL, FMU_PARAMETER, 0.0, -INFINITY, INFINITY, 0},
    [VR_CROSSINGS] = {"crossings", FMU_INTEGER, FMU_OUTPUT, 0.0, -INFINITY, INFINITY, 0},
};

fmi2Status fmu_model_check(FmuInstance *inst) {
    (void)inst;
    return fmi2OK;
}

void fmu_model_initialize(FmuInstance *inst) {
    inst->s.values[VR_CROSSINGS] = 0.0;
    inst->s.x[S_X] = inst->s.values[VR_X0];
    inst->s.x[S_V] = inst->s.values[VR_V0];
    inst->s.cache[C_UNUSED] = 0.0;
}

fmi2Status fmu_model_step(FmuInstance *inst, double t_s, double h_s) {
    const double w = inst->s.values[VR_OMEGA], centre = inst->s.values[VR_F] / (w * w);
    const double c = cos(w * h_s), s = sin(w * h_s);
    const double dx = inst->s.x[S_X] - centre, v = inst->s.x[S_V], before = inst->s.x[S_X];
    (void)t_s;
    inst->s.x[S_X] = centre + dx * c + v / w * s;
    if ((before < 0.0) != (inst->s.x[S_X] < 0.0)) inst->s.values[VR_CROSSINGS] += 1.0;
    inst->s.x[S_V] = -dx * w * s + v * c;
    return fmi2OK;
}

void fmu_model_outputs(FmuInstance *inst) {
    inst->s.values[VR_X] = inst->s.x[S_X];
    inst->s.values[VR_V] = inst->s.x[S_V];
}

#ifdef FMU_MODEL_EXCHANGE
void fmu_model_derivatives(FmuInstance *inst, double *dxdt) {
    const double w = inst->s.values[VR_OMEGA];
    dxdt[S_X] = inst->s.x[S_V];
    dxdt[S_V] = inst->s.values[VR_F] - w * w * inst->s.x[S_X];
}

void fmu_model_nominals(const FmuInstance *inst, double *nominal) {
    (void)inst;
    nominal[S_X] = 1.0;
    nominal[S_V] = 1.0;
}

void fmu_model_event_indicators(FmuInstance *inst, double *z) { z[0] = inst->s.x[S_X]; }

void fmu_model_state_event(FmuInstance *inst) { inst->s.values[VR_CROSSINGS] += 1.0; }
#endif
