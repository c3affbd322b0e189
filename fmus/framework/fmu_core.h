/*
 * The FMI-version-independent core of the framework (fmu_core.c), used by the entry points of FMI 2.0
 * (fmu_framework.c) and FMI 3.0 (fmi3/fmu_framework3.c).  Models do not include this header.
 *
 * Each function takes the name of the FMI function it serves (for log messages), checks the instance's mode,
 * its arguments and every value reference, and on a problem logs a message carrying the numbers and returns
 * fmi2Error without changing anything.
 */
#ifndef FMU_CORE_H
#define FMU_CORE_H

#include <stdbool.h>

#include "fmu_framework.h"

#define FMU_MODES_ANY (FMU_MODE_INSTANTIATED | FMU_MODE_INITIALIZATION | FMU_MODE_STEP_COMPLETE | \
                       FMU_MODE_TERMINATED | FMU_MODE_ERROR)
#define FMU_MODES_GET (FMU_MODE_INITIALIZATION | FMU_MODE_STEP_COMPLETE | FMU_MODE_TERMINATED | FMU_MODE_ERROR)
#define FMU_MODES_SET (FMU_MODE_INSTANTIATED | FMU_MODE_INITIALIZATION | FMU_MODE_STEP_COMPLETE)

/* The C type of the host's value array: fmi2Real/fmi3Float64, fmi2Integer/fmi3Int32, fmi2Boolean (int),
 * fmi3Boolean (bool). */
typedef enum { FMU_C_DOUBLE = 0, FMU_C_INT32 = 1, FMU_C_INT_BOOLEAN = 2, FMU_C_BOOL = 3 } FmuCType;

/* Logs at an explicit status (the fmu_log_* functions of fmu_framework.h choose it themselves). */
void fmu_log(FmuInstance *inst, fmi2Status status, const char *category, const char *format, ...)
    __attribute__((format(printf, 4, 5)));

/* Non-zero when the call is allowed in the current mode; logs otherwise. */
int fmu_allowed(FmuInstance *inst, const char *function, int modes);

/* A new instance named instance_name, with the memory and logging fields of probe, at the start values;
 * NULL (logged through probe) when out of memory. */
FmuInstance *fmu_new_instance(const FmuInstance *probe, const char *instance_name, const char *function);
void fmu_free_instance(FmuInstance *inst);

fmi2Status fmu_set_debug_logging(FmuInstance *inst, const char *function, int logging_on, size_t n,
                                 const char *const categories[]);
fmi2Status fmu_setup_experiment(FmuInstance *inst, const char *function, double start_time_s, int stop_defined,
                                double stop_time_s);
fmi2Status fmu_enter_initialization(FmuInstance *inst, const char *function);
fmi2Status fmu_exit_initialization(FmuInstance *inst, const char *function);
fmi2Status fmu_terminate(FmuInstance *inst, const char *function);
fmi2Status fmu_reset(FmuInstance *inst);

fmi2Status fmu_get_values(FmuInstance *inst, const char *function, const unsigned vr[], size_t nvr, FmuType type,
                          FmuCType ctype, void *values);
fmi2Status fmu_set_values(FmuInstance *inst, const char *function, const unsigned vr[], size_t nvr, FmuType type,
                          FmuCType ctype, const void *values);
/* For a type the model has no variables of (String, Float32, Binary, ...): an error unless nvr is 0. */
fmi2Status fmu_no_values(FmuInstance *inst, const char *function, const unsigned vr[], size_t nvr, int modes,
                         const char *type_name);

/* One communication step from t to t + h (checks, the model's step, the time base, the outputs). */
fmi2Status fmu_do_step(FmuInstance *inst, const char *function, double t, double h);

/* FMU state: a copy of the FmuSnapshot, and its serialised form (a header, then the snapshot). */
fmi2Status fmu_get_state(FmuInstance *inst, const char *function, void **state);
fmi2Status fmu_set_state(FmuInstance *inst, const char *function, const void *state);
fmi2Status fmu_free_state(FmuInstance *inst, void **state);
fmi2Status fmu_serialized_size(FmuInstance *inst, const char *function, size_t *size);
fmi2Status fmu_serialize(FmuInstance *inst, const char *function, const void *state, unsigned char *buffer,
                         size_t size);
fmi2Status fmu_deserialize(FmuInstance *inst, const char *function, const unsigned char *buffer, size_t size,
                           void **state);

#ifdef FMU_MODEL_EXCHANGE
/* fmi2GetReal of a build with Model Exchange: the model's variables, then the states (value references
 * MODEL_N_VARIABLES + i) and their derivatives (MODEL_N_VARIABLES + MODEL_N_STATES + i). */
fmi2Status fmu_me_get_real(FmuInstance *inst, const unsigned vr[], size_t nvr, double value[]);
#endif

/* Logs "<function> is not supported (<why>)" and returns fmi2Error. */
fmi2Status fmu_unsupported(FmuInstance *inst, const char *function, const char *why);

#endif /* FMU_CORE_H */
