/*
 * A small FMI Co-Simulation layer shared by every model in fmus/, for FMI 2.0 and FMI 3.0.
 *
 * The framework implements the instance state machine, logging, get/set by value reference, FMU state
 * get/set/free and serialisation, reset and parameter checks once (fmu_core.c), and the entry points of each
 * FMI version on top of it: fmu_framework.c (fmi2*) and fmi3/fmu_framework3.c (fmi3*).  A model supplies only its
 * physics, through the header "model.h" (found on the include path) and the hooks declared at the end of this
 * file:
 *
 *   model.h defines   MODEL_GUID          the GUID of its modelDescription.xml (string literal)
 *                     MODEL_N_VARIABLES   number of variables; value references are 0 .. MODEL_N_VARIABLES-1
 *                     MODEL_N_STATES      length of the continuous state vector (>= 1)
 *                     MODEL_N_CACHE       number of doubles the model derives from its parameters (>= 1)
 *   model.c defines   fmu_model_variables[]   name, type, causality, start value and valid range of every
 *                                             variable, indexed by value reference
 *                     fmu_model_check()        cross-parameter checks (called at fmi2ExitInitializationMode)
 *                     fmu_model_initialize()   initial state and cache from the parameters
 *                     fmu_model_step()         advance the state over one communication step
 *                     fmu_model_outputs()      outputs from the state
 *
 * Every variable's value lives in FmuSnapshot.values[vr] as a double (Integer and Boolean values are stored
 * exactly).  The whole FmuSnapshot is what fmi2GetFMUstate saves, so a model must keep all its state there.
 * The hooks return an fmi2Status; its values (OK, Warning, Discard, Error, Fatal) are those of fmi3Status too,
 * so the same model.c builds for both versions.
 */
#ifndef FMU_FRAMEWORK_H
#define FMU_FRAMEWORK_H

#include <math.h>
#include <stddef.h>
#include <stdint.h>

#include "fmi2Functions.h"
#include "model.h"

typedef enum { FMU_REAL = 0, FMU_INTEGER = 1, FMU_BOOLEAN = 2 } FmuType;

typedef enum { FMU_PARAMETER = 0, FMU_INPUT = 1, FMU_OUTPUT = 2, FMU_LOCAL = 3 } FmuCausality;

/* One model variable.  Inputs and parameters are checked against [min, max] when set (min excluded when
 * min_exclusive is non-zero); use -INFINITY / INFINITY for "no bound".  Non-finite Real values are always
 * rejected. */
typedef struct {
    const char *name;
    FmuType type;
    FmuCausality causality;
    double start;
    double min;
    double max;
    int min_exclusive;
} FmuVariable;

typedef enum {
    FMU_MODE_INSTANTIATED = 1,
    FMU_MODE_INITIALIZATION = 2,
    FMU_MODE_STEP_COMPLETE = 4,
    FMU_MODE_TERMINATED = 8,
    FMU_MODE_ERROR = 16
} FmuMode;

/* Everything that defines the instance's behaviour from now on; fmi2GetFMUstate copies exactly this. */
typedef struct {
    double values[MODEL_N_VARIABLES]; /* every variable, indexed by value reference */
    double x[MODEL_N_STATES];         /* continuous state of the model */
    double cache[MODEL_N_CACHE];      /* constants the model derives from its parameters */
    double start_time_s;              /* from fmi2SetupExperiment */
    double stop_time_s;               /* valid when stop_time_defined */
    int stop_time_defined;
    double time_base_s;               /* the time is time_base_s + steps_since_base * step_size_s */
    double step_size_s;               /* the communication step of the current run of equal steps */
    uint64_t steps_since_base;
    uint64_t step_count;              /* doSteps since initialisation; keys the seeded noise */
    int mode;                         /* an FmuMode */
} FmuSnapshot;

typedef struct FmuInstance FmuInstance;

/* Passes one formatted log message to the host, in the way of the instance's FMI version. */
typedef void (*FmuEmit)(FmuInstance *inst, int status, const char *category, const char *text);

struct FmuInstance {
    FmuSnapshot s;
    char *instance_name;
    fmi2CallbackFunctions callbacks; /* FMI 2.0: the host's callbacks; FMI 3.0: zero (calloc/free are used) */
    int logging_on;
    unsigned log_categories; /* bit mask of enabled categories, see fmu_core.c */
    double work[9 * MODEL_N_STATES]; /* scratch space of the integrator (fmu_lawson_rk4_step) */
    FmuEmit emit;                    /* set by the FMI version's entry points */
    void *host_logger;               /* FMI 3.0: the host's fmi3LogMessageCallback */
    void *host_environment;          /* FMI 3.0: the host's instanceEnvironment */
    int model_exchange;              /* instantiated as Model Exchange (builds with FMU_MODEL_EXCHANGE) */
    double me_time_s;                /* Model Exchange: the time of fmi2SetTime */
    int me_event_pending;            /* Model Exchange: Event Mode entered from continuous time */
};

/* The current communication time [s]: start + n * h, never accumulated. */
double fmu_time(const FmuInstance *inst);

/* Logging.  The message is formatted here (printf style) and passed to the host's logger with every '%'
 * doubled, so a host that formats the message again prints it verbatim.  Errors and warnings are always
 * logged; events only when logging is on and the category "logEvents" is enabled. */
void fmu_log_error(FmuInstance *inst, const char *format, ...) __attribute__((format(printf, 2, 3)));
void fmu_log_warning(FmuInstance *inst, const char *format, ...) __attribute__((format(printf, 2, 3)));
void fmu_log_event(FmuInstance *inst, const char *format, ...) __attribute__((format(printf, 2, 3)));

/*
 * Right-hand side dx/dt = f(x) of a model's ODE (n states) with the inputs held over the step.  The last
 * n_decaying states may have a stiff self-decay dx_i/dt ~ -r_i x_i that the model wants integrated exactly; the
 * function writes dxdt (n entries) and those rates r_i >= 0 into decay (n_decaying entries, decay[j] belongs to
 * state n - n_decaying + j).  context points to whatever constants the model prepared for the step.
 */
typedef void (*FmuDerivatives)(const void *context, const double *restrict x, double *restrict dxdt,
                               double *restrict decay);

/*
 * One step of the classical fourth-order Runge-Kutta method in its integrating-factor (Lawson) form.
 * The decay rates r of the last n_decaying states are taken at the start of the step; the part -r x is
 * integrated exactly (factors exp(-r h/2)) and RK4 handles the residual f(x) + r x, which keeps stiff
 * self-decaying states (e.g. friction bristles) stable.  The other states, and states with r = 0, get plain
 * RK4.  x is advanced in place by h; work needs 5 n + 3 n_decaying doubles.  Defined here (inline) so that the
 * compiler can specialise it for the model's n and derivative function.
 */
static inline __attribute__((always_inline)) void fmu_lawson_rk4_step(FmuDerivatives f, const void *context, int n,
                                                                      int n_decaying, double *restrict x, double h,
                                                                      double *restrict work) {
    const int m = n - n_decaying; /* states without decay: 0 .. m-1 */
    double *restrict k = work, *restrict acc = work + n, *restrict xs = work + 2 * n, *restrict x0 = work + 3 * n,
           *restrict unused_rate = work + 4 * n, *restrict rate = work + 5 * n,
           *restrict E = rate + n_decaying, *restrict E2 = E + n_decaying;
    const double half_h = 0.5 * h, sixth_h = h / 6.0;
    int i, j;
    for (i = 0; i < n; i++) x0[i] = x[i];
    f(context, x0, k, rate);
    for (j = 0; j < n_decaying; j++) E[j] = rate[j] > 0.0 ? exp(-half_h * rate[j]) : 1.0;
    for (i = 0; i < m; i++) {
        acc[i] = k[i];
        xs[i] = x0[i] + half_h * k[i];
    }
    /* for the decaying states k is the residual f + r x, the part left after the exact decay */
    for (j = 0, i = m; j < n_decaying; j++, i++) {
        k[i] += rate[j] * x0[i];
        E2[j] = E[j] * E[j];
        acc[i] = E2[j] * k[i];
        xs[i] = E[j] * (x0[i] + half_h * k[i]);
    }
    f(context, xs, k, unused_rate);
    for (i = 0; i < m; i++) {
        acc[i] += 2.0 * k[i];
        xs[i] = x0[i] + half_h * k[i];
    }
    for (j = 0, i = m; j < n_decaying; j++, i++) {
        k[i] += rate[j] * xs[i];
        acc[i] += 2.0 * E[j] * k[i];
        xs[i] = E[j] * x0[i] + half_h * k[i];
    }
    f(context, xs, k, unused_rate);
    for (i = 0; i < m; i++) {
        acc[i] += 2.0 * k[i];
        xs[i] = x0[i] + h * k[i];
    }
    for (j = 0, i = m; j < n_decaying; j++, i++) {
        k[i] += rate[j] * xs[i];
        acc[i] += 2.0 * E[j] * k[i];
        xs[i] = E2[j] * x0[i] + h * E[j] * k[i];
    }
    f(context, xs, k, unused_rate);
    for (i = 0; i < m; i++) x[i] = x0[i] + sixth_h * (acc[i] + k[i]);
    for (j = 0, i = m; j < n_decaying; j++, i++) {
        k[i] += rate[j] * xs[i];
        x[i] = E2[j] * x0[i] + sixth_h * (acc[i] + k[i]);
    }
}

/* Number of equal substeps of at most max_substep_s that make up a step of h_s (at least 1). */
uint64_t fmu_substeps(double h_s, double max_substep_s);

/* A standard normal number that depends only on (seed, counter, stream): counter-based, so it is reproduced
 * after fmi2SetFMUstate or fmi2Reset. */
double fmu_normal(uint32_t seed, uint64_t counter, uint32_t stream);

/* ---- hooks every model implements (model.c) ---- */

extern const FmuVariable fmu_model_variables[MODEL_N_VARIABLES];

/* Checks that need several parameters together; logs with fmu_log_error and returns fmi2Error on failure. */
fmi2Status fmu_model_check(FmuInstance *inst);

/* Sets s.x and s.cache from the parameters (the state at the start time). */
void fmu_model_initialize(FmuInstance *inst);

/* Advances s.x from t_s by h_s > 0 with the inputs held constant. */
fmi2Status fmu_model_step(FmuInstance *inst, double t_s, double h_s);

/* Computes the output variables in s.values from s.x (s.step_count is the index of the sample). */
void fmu_model_outputs(FmuInstance *inst);

#ifdef FMU_MODEL_EXCHANGE
/* ---- hooks of a model built with Model Exchange too (cosim build-fmu --model-exchange) ---- */

/* dx/dt of s.x (MODEL_N_STATES entries) at the held inputs: the same equations fmu_model_step integrates. */
void fmu_model_derivatives(FmuInstance *inst, double *dxdt);

/* The order of magnitude of each state (the solver's absolute tolerance is its relative one times this). */
void fmu_model_nominals(const FmuInstance *inst, double *nominal);

#ifndef MODEL_N_EVENT_INDICATORS
#define MODEL_N_EVENT_INDICATORS 0
#endif
#if MODEL_N_EVENT_INDICATORS > 0
/* The event indicators (MODEL_N_EVENT_INDICATORS entries): a state event where one changes sign. */
void fmu_model_event_indicators(FmuInstance *inst, double *z);

/* A state event: update the discrete variables in s.values (called once per event). */
void fmu_model_state_event(FmuInstance *inst);
#endif
#endif

#endif /* FMU_FRAMEWORK_H */
