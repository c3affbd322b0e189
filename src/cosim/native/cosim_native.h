/* The native helpers of cosim: the compiled closed loop and the CSV formatter.
 *
 * The structures below are mirrored field by field by ctypes structures in cosim.fmi.fastloop;
 * change both together (NATIVE_ABI names the layout in the cache key). */
#ifndef COSIM_NATIVE_H
#define COSIM_NATIVE_H

#include <stddef.h>

#define COSIM_EXPORT __attribute__((visibility("default")))

/* One axis of the disturbance observer (controllers/_blocks.py, DobAxis), transposed direct form II. */
typedef struct {
    long order;          /* N */
    const double *f;     /* Q Pn^-1 numerator, N + 1 coefficients in powers of 1/z */
    const double *q;     /* Q numerator, N + 1 */
    const double *a;     /* common denominator, N + 1, a[0] = 1 */
    double gain;         /* 1 / (1 - q[0]) */
    double *s;           /* N + 1 states, s[N] stays 0 */
    double origin;       /* first position seen (NaN until then) */
} cosim_dob;

enum { COSIM_OPEN_LOOP = 0, COSIM_P = 1, COSIM_CCC = 2, COSIM_CCC_DOB = 3, COSIM_TWO_DOF = 4 };

/* controllers/_blocks.py, friction_feedforward: the constants it derives and its state. */
typedef struct {
    long on;             /* 0: the axis's friction model returns 0 */
    double coulomb, excess, inv_vs2, sigma0, viscous;
    double z, previous;  /* bristle force [N], last reference position (NaN until the first call) */
} cosim_friction;

/* One axis of the 2dof preset's feedforward and compensation (controllers/presets.py, TwoDof). */
typedef struct {
    double ff_acc, ff_vel, fric_gain;        /* Pn^-1 gains [V s^2/m], [V s/m]; lead / K */
    double ax_prev;                          /* acceleration of the previous sample (advance) */
    double blend;                            /* complementary blend state (NaN until the first sample) */
    cosim_friction friction, ahead;          /* the friction model and the one run a sample ahead */
    long compliance_on;
    double mass, stiffness, backlash, backlash_force2;  /* deflection_m; backlash_force2 = F_b ** 2 */
    double defl_acc, defl_vel;               /* deflection_feedforward's accel_gain, velocity_gain */
    double defl_previous, defl_a_previous;   /* its state (NaN until the first sample) */
} cosim_two_dof_axis;
enum { COSIM_SENSOR_TABLE = 0, COSIM_SENSOR_MOTOR = 1, COSIM_SENSOR_AUTO = 2 };

typedef struct {
    long kind;           /* COSIM_P, COSIM_CCC, COSIM_CCC_DOB */
    long circular;       /* contour estimate: 0 eq. 12, 1 osculating circle */
    long dob_sensor;     /* COSIM_SENSOR_* */
    long uses_motor;     /* -1 until the first sample, then 0 or 1 */
    double kp_x, kp_y, gp_x, gp_y, u_max_x, u_max_y, lead_x, lead_y;
    cosim_dob table_x, table_y, motor_x, motor_y;
    /* 2dof only */
    long friction_on, compliance_on;         /* either axis */
    double ff_advance_steps, advance_s, blend_alpha, T, half_T2, inv_T2, inv_2T;
    cosim_two_dof_axis two_x, two_y;
} cosim_controller;

typedef int (*cosim_get_real)(void *, const unsigned int *, size_t, double *);
typedef int (*cosim_set_real)(void *, const unsigned int *, size_t, const double *);
typedef int (*cosim_do_step)(void *, double, double, int);

#define COSIM_MAX_OUTPUTS 16

/* A plant file's FMU instances behind the controller's signals (cosim.plants.mapped.MappedPlant), stepped one
 * after the other in the plant's order (Gauss-Seidel). */
typedef struct {
    void *component;
    cosim_get_real get_real;
    cosim_set_real set_real;
    cosim_do_step do_step;
    const unsigned int *vr_in;
    const unsigned int *vr_out;
    long n_in, n_out;
    double *local;                 /* the instance's own row: n_in inputs, then n_out outputs (FMU units) */
    double *pending;               /* n_in: the signals' part of inputs that connections also feed */
    long is_source;                /* later instances read its outputs: read them right after its step */
    long fresh;                    /* its outputs were read after its last step */
    long first_group, n_groups;    /* its connected inputs in cosim_mapped.groups */
} cosim_unit;

/* A signal between the record block and an instance: local[slot] = gain * block[column] + offset (inputs, by
 * kind) or block[column] = gain * local[slot] + offset (outputs). */
enum { COSIM_ROUTE_ASSIGN = 0, COSIM_ROUTE_ADD = 1, COSIM_ROUTE_PENDING_ASSIGN = 2, COSIM_ROUTE_PENDING_ADD = 3 };
typedef struct {
    long column, unit, slot, kind;
    double gain, offset;
} cosim_route;

/* One connected input of an instance: pending[slot] + the sum of its terms. */
typedef struct {
    long slot, first_term, n_terms;
} cosim_group;

/* One connection into a group: gain * (the source instance's local[slot]) + offset. */
typedef struct {
    long unit, slot;
    double gain, offset;
} cosim_term;

typedef struct {
    long n_units;
    cosim_unit *units;             /* in stepping order */
    long n_inputs, n_outputs;
    const cosim_route *inputs;     /* in the order MappedPlant.write_inputs applies them */
    const cosim_route *outputs;
    const cosim_group *groups;
    const cosim_term *terms;
} cosim_mapped;

typedef struct {
    void *component;
    cosim_get_real get_real;
    cosim_set_real set_real;
    cosim_do_step do_step;
    const unsigned int *vr_in;
    const unsigned int *vr_out;
    long n_in, n_out;
    double *block;                 /* the record block, rows x columns */
    long columns, input_column, output_column, command_column;
    long jx, jy, jtx, jty;         /* block columns of x, y, theta_x, theta_y (-1: none) */
    const double *ref[8];          /* x, y, vx, vy, ax, ay, tx, ty of the chunk's rows */
    double t0, h;
    long n0, last_n, period;       /* first step of the chunk, last step of the run, controller period */
    long n_values;                 /* values the controller returns: 2 commands + signals */
    double held[COSIM_MAX_OUTPUTS];
    cosim_controller *controller;  /* NULL: open loop */
    long row, phase;               /* where the last call stopped */
    volatile long *progress;       /* NULL, or (row, phase) written before every FMU call, for a watcher in
                                      another process that must know where a crash or a hang happened */
    cosim_mapped *mapped;          /* NULL: the one FMU above; else the instances of a plant file */
    long unit, call;               /* the instance and the index of the call in its phase that stopped the loop */
    long resume;                   /* the first call of the first phase to make (after a warning: call + 1) */
} cosim_loop;

/* Phases of a row, in order. */
enum { COSIM_PHASE_GET = 0, COSIM_PHASE_CONTROL = 1, COSIM_PHASE_SET = 2, COSIM_PHASE_STEP = 3 };
/* Returned when the controller cannot go on (dob_sensor = motor without motor angles). */
#define COSIM_CONTROLLER_REFUSED (-1)

COSIM_EXPORT int cosim_loop_rows(cosim_loop *loop, long row, long rows, long phase);
COSIM_EXPORT long cosim_format_csv(const double *values, long rows, long columns, char *buffer, long size);
/* How many of the finite, non-zero values the formatter leaves to snprintf (for tests of its fast path). */
COSIM_EXPORT long cosim_csv_slow_values(const double *values, long count);
COSIM_EXPORT long cosim_native_abi(void);

#endif
