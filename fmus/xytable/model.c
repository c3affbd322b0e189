/*
 * Physics of the XY table (the equations are stated in XYTable.mo, the numbers' sources in README.md).
 *
 * Per axis i in {x, y}, with p = lead / (2 pi) the table travel per motor radian:
 *   command      u'  = clamp(u, -u_max, u_max)                                     (saturation)
 *   motor        J_m dw/dt = K u' + d - B w - p F_screw,   dtheta/dt = w
 *   screw        F_screw = k_screw dz(p theta - s, backlash/2) + c_screw (p w - v)    (compliance, backlash)
 *   friction     g = F_c + (F_s - F_c) / (1 + (v/v_s)^2)
 *                dz/dt = v - sigma0 |v| z / g,  F_f = sigma0 z + sigma1 / (1 + (v/v_s)^2) dz/dt     (LuGre)
 *   tables       M [dv_x/dt, dv_y/dt]' = [F_screw_x - F_f_x, F_screw_y - F_f_y]',  ds/dt = v
 *                M = [[m_x, m_y sin(gamma)], [m_y sin(gamma), m_y]]                 (inertial coupling)
 *   scales       x = quantise(s_x) + noise,  y = quantise(s_y) + noise             (linear scales, along the axes)
 *   tool point   x_true = s_x + s_y sin(gamma),  y_true = s_y cos(gamma)          (squareness)
 * with J_m = J - m p^2, so that a rigid screw gives back J dw/dt + B w = K u + d (eq. 3).  Without compliance
 * the axes are rigid, s = p theta, and the coupled inertia matrix is [[J_x, c], [c, J_y]], c = m_y sin(gamma) p^2.
 * With nonlinear = false every effect is off and the state is advanced by the exact solution of eq. 3.
 */
#include <math.h>
#include <string.h>

#include "fmu_framework.h"

const FmuVariable fmu_model_variables[MODEL_N_VARIABLES] = {
    [VR_U_X] = {"u_x", FMU_REAL, FMU_INPUT, 0.0, -INFINITY, INFINITY, 0},
    [VR_U_Y] = {"u_y", FMU_REAL, FMU_INPUT, 0.0, -INFINITY, INFINITY, 0},
    [VR_D_X] = {"d_x", FMU_REAL, FMU_INPUT, 0.0, -INFINITY, INFINITY, 0},
    [VR_D_Y] = {"d_y", FMU_REAL, FMU_INPUT, 0.0, -INFINITY, INFINITY, 0},
    [VR_X] = {"x", FMU_REAL, FMU_OUTPUT, 0.0, -INFINITY, INFINITY, 0},
    [VR_Y] = {"y", FMU_REAL, FMU_OUTPUT, 0.0, -INFINITY, INFINITY, 0},
    [VR_THETA_X] = {"theta_x", FMU_REAL, FMU_OUTPUT, 0.0, -INFINITY, INFINITY, 0},
    [VR_THETA_Y] = {"theta_y", FMU_REAL, FMU_OUTPUT, 0.0, -INFINITY, INFINITY, 0},
    [VR_OMEGA_X] = {"omega_x", FMU_REAL, FMU_OUTPUT, 0.0, -INFINITY, INFINITY, 0},
    [VR_OMEGA_Y] = {"omega_y", FMU_REAL, FMU_OUTPUT, 0.0, -INFINITY, INFINITY, 0},
    [VR_X_TRUE] = {"x_true", FMU_REAL, FMU_OUTPUT, 0.0, -INFINITY, INFINITY, 0},
    [VR_Y_TRUE] = {"y_true", FMU_REAL, FMU_OUTPUT, 0.0, -INFINITY, INFINITY, 0},
    [VR_X0] = {"x0", FMU_REAL, FMU_PARAMETER, 0.0, -INFINITY, INFINITY, 0},
    [VR_Y0] = {"y0", FMU_REAL, FMU_PARAMETER, 0.0, -INFINITY, INFINITY, 0},
    [VR_J_X] = {"J_x", FMU_REAL, FMU_PARAMETER, 0.000436, 0.0, INFINITY, 1},
    [VR_J_Y] = {"J_y", FMU_REAL, FMU_PARAMETER, 0.0003, 0.0, INFINITY, 1},
    [VR_B_X] = {"B_x", FMU_REAL, FMU_PARAMETER, 0.0094, 0.0, INFINITY, 0},
    [VR_B_Y] = {"B_y", FMU_REAL, FMU_PARAMETER, 0.0091, 0.0, INFINITY, 0},
    [VR_K_X] = {"K_x", FMU_REAL, FMU_PARAMETER, 0.49, -INFINITY, INFINITY, 0},
    [VR_K_Y] = {"K_y", FMU_REAL, FMU_PARAMETER, 0.49, -INFINITY, INFINITY, 0},
    [VR_LEAD] = {"lead", FMU_REAL, FMU_PARAMETER, 0.01, 0.0, INFINITY, 1},
    [VR_NONLINEAR] = {"nonlinear", FMU_BOOLEAN, FMU_PARAMETER, 1.0, 0.0, 1.0, 0},
    [VR_SATURATION] = {"saturation", FMU_BOOLEAN, FMU_PARAMETER, 1.0, 0.0, 1.0, 0},
    [VR_U_MAX] = {"u_max", FMU_REAL, FMU_PARAMETER, 10.0, 0.0, INFINITY, 1},
    [VR_FRICTION] = {"friction", FMU_BOOLEAN, FMU_PARAMETER, 1.0, 0.0, 1.0, 0},
    [VR_F_C_X] = {"F_c_x", FMU_REAL, FMU_PARAMETER, 40.0, 0.0, INFINITY, 0},
    [VR_F_C_Y] = {"F_c_y", FMU_REAL, FMU_PARAMETER, 25.0, 0.0, INFINITY, 0},
    [VR_F_S_X] = {"F_s_x", FMU_REAL, FMU_PARAMETER, 60.0, 0.0, INFINITY, 0},
    [VR_F_S_Y] = {"F_s_y", FMU_REAL, FMU_PARAMETER, 37.5, 0.0, INFINITY, 0},
    [VR_V_S_X] = {"v_s_x", FMU_REAL, FMU_PARAMETER, 0.001, 0.0, INFINITY, 1},
    [VR_V_S_Y] = {"v_s_y", FMU_REAL, FMU_PARAMETER, 0.001, 0.0, INFINITY, 1},
    [VR_SIGMA0_X] = {"sigma0_x", FMU_REAL, FMU_PARAMETER, 4000000.0, 0.0, INFINITY, 1},
    [VR_SIGMA0_Y] = {"sigma0_y", FMU_REAL, FMU_PARAMETER, 2500000.0, 0.0, INFINITY, 1},
    [VR_SIGMA1_X] = {"sigma1_x", FMU_REAL, FMU_PARAMETER, 8900.0, 0.0, INFINITY, 0},
    [VR_SIGMA1_Y] = {"sigma1_y", FMU_REAL, FMU_PARAMETER, 4500.0, 0.0, INFINITY, 0},
    [VR_COMPLIANCE] = {"compliance", FMU_BOOLEAN, FMU_PARAMETER, 1.0, 0.0, 1.0, 0},
    [VR_M_X] = {"m_x", FMU_REAL, FMU_PARAMETER, 20.0, 0.0, INFINITY, 0},
    [VR_M_Y] = {"m_y", FMU_REAL, FMU_PARAMETER, 8.0, 0.0, INFINITY, 0},
    [VR_K_SCREW_X] = {"k_screw_x", FMU_REAL, FMU_PARAMETER, 7000000.0, 0.0, INFINITY, 1},
    [VR_K_SCREW_Y] = {"k_screw_y", FMU_REAL, FMU_PARAMETER, 3000000.0, 0.0, INFINITY, 1},
    [VR_C_SCREW_X] = {"c_screw_x", FMU_REAL, FMU_PARAMETER, 1100.0, 0.0, INFINITY, 0},
    [VR_C_SCREW_Y] = {"c_screw_y", FMU_REAL, FMU_PARAMETER, 470.0, 0.0, INFINITY, 0},
    [VR_BACKLASH] = {"backlash", FMU_BOOLEAN, FMU_PARAMETER, 1.0, 0.0, 1.0, 0},
    [VR_BACKLASH_X] = {"backlash_x", FMU_REAL, FMU_PARAMETER, 2e-06, 0.0, INFINITY, 0},
    [VR_BACKLASH_Y] = {"backlash_y", FMU_REAL, FMU_PARAMETER, 2e-06, 0.0, INFINITY, 0},
    [VR_INERTIAL_COUPLING] = {"inertial_coupling", FMU_BOOLEAN, FMU_PARAMETER, 1.0, 0.0, 1.0, 0},
    [VR_SQUARENESS] = {"squareness", FMU_BOOLEAN, FMU_PARAMETER, 1.0, 0.0, 1.0, 0},
    [VR_SQUARENESS_ANGLE] = {"squareness_angle", FMU_REAL, FMU_PARAMETER, 4.85e-05, -0.1, 0.1, 0},
    [VR_ENCODER_RESOLUTION] = {"encoder_resolution", FMU_REAL, FMU_PARAMETER, 1e-06, 0.0, INFINITY, 0},
    [VR_NOISE_STD] = {"noise_std", FMU_REAL, FMU_PARAMETER, 0.0, 0.0, INFINITY, 0},
    [VR_SEED] = {"seed", FMU_INTEGER, FMU_PARAMETER, 0.0, -2147483648.0, 2147483647.0, 0},
    [VR_INTERNAL_STEP] = {"internal_step", FMU_REAL, FMU_PARAMETER, 0.0001, 0.0, 0.01, 1},
};

static const double TWO_PI = 6.283185307179586;

static double clamp(double u, double limit) { return u > limit ? limit : (u < -limit ? -limit : u); }

/* The right-hand side works on (X, Y) pairs, so the compiler can do both axes in one packed instruction
 * (GCC/Clang vector extensions; plain code on targets without vector registers). */
typedef double Pair __attribute__((vector_size(2 * sizeof(double))));
typedef int64_t PairMask __attribute__((vector_size(2 * sizeof(double)))); /* lanes all ones where true */

/* Two 8-byte loads, not one 16-byte load: the integrator writes the state entry by entry, and a wide load of
 * two narrow stores cannot be store-forwarded (measured a few % slower). */
static inline Pair load_pair(const double *from) { return (Pair){from[0], from[1]}; }

static inline void store_pair(double *to, Pair value) { memcpy(to, &value, sizeof value); }

static inline Pair select_pair(PairMask where, Pair if_true, Pair if_false) {
    return (Pair)((where & (PairMask)if_true) | (~where & (PairMask)if_false));
}

static inline Pair abs_pair(Pair value) { return (Pair)((PairMask)value & (PairMask){INT64_MAX, INT64_MAX}); }

/* Spring deflection beyond a gap of +-half_gap (the dead zone of backlash): the deflection minus its clamp to
 * [-half_gap, half_gap]. */
static inline Pair dead_zone(Pair deflection, Pair half_gap) {
    const Pair clamped = select_pair(deflection > half_gap, half_gap,
                                     select_pair(deflection < -half_gap, -half_gap, deflection));
    return deflection - clamped;
}

/* Constants of one communication step (parameters and held inputs) as (X, Y) pairs, gathered once per
 * fmi2DoStep. */
typedef struct {
    double p;             /* lead / (2 pi) [m/rad] */
    Pair drive;           /* K u' + d [N m] */
    Pair B;               /* viscous friction [N m s/rad] */
    Pair inv_jm;          /* 1 / motor-side inertia [1/(kg m^2)] */
    Pair k_screw;         /* screw stiffness [N/m] */
    Pair c_screw;         /* screw damping [N s/m] */
    Pair half_gap;        /* half the backlash [m] */
    Pair minv_column[2];  /* columns of the inverse coupled mass matrix (see C_MINV_XX) */
    /* LuGre; an axis without friction gets harmless values (force, dz/dt and rate come out exactly 0) */
    Pair friction_on;     /* 1 with friction, else 0 */
    Pair inv_v_s;         /* 1 / Stribeck velocity [s/m] */
    Pair F_c;             /* Coulomb force [N] */
    Pair F_s_minus_c;     /* F_s - F_c [N] */
    Pair sigma0;          /* bristle stiffness [N/m] */
    Pair sigma1;          /* bristle damping [N s/m] */
} StepConstants;

static void step_constants(const FmuInstance *inst, StepConstants *k) {
    const double *v = inst->s.values, *c = inst->s.cache;
    k->p = c[C_LEAD_M_PER_RAD];
    for (int axis = 0; axis < 2; axis++) {
        const int friction = c[C_FRICTION_X + axis] != 0.0;
        k->drive[axis] = v[VR_K_X + axis] * clamp(v[VR_U_X + axis], c[C_U_LIMIT]) + v[VR_D_X + axis];
        k->B[axis] = v[VR_B_X + axis];
        k->inv_jm[axis] = c[C_INV_JM_X + axis];
        k->k_screw[axis] = v[VR_K_SCREW_X + axis];
        k->c_screw[axis] = v[VR_C_SCREW_X + axis];
        k->half_gap[axis] = c[C_HALF_GAP_X + axis];
        k->friction_on[axis] = friction ? 1.0 : 0.0;
        k->inv_v_s[axis] = friction ? c[C_INV_V_S_X + axis] : 0.0;
        k->F_c[axis] = friction ? v[VR_F_C_X + axis] : 1.0;
        k->F_s_minus_c[axis] = friction ? v[VR_F_S_X + axis] - v[VR_F_C_X + axis] : 0.0;
        k->sigma0[axis] = friction ? v[VR_SIGMA0_X + axis] : 0.0;
        k->sigma1[axis] = friction ? v[VR_SIGMA1_X + axis] : 0.0;
    }
    k->minv_column[0] = (Pair){c[C_MINV_XX], c[C_MINV_XY]};
    k->minv_column[1] = (Pair){c[C_MINV_XY], c[C_MINV_YY]};
}

/* Accelerations M^-1 load of the coupled axes. */
static inline Pair coupled(const StepConstants *k, Pair load) {
    return k->minv_column[0] * load[0] + k->minv_column[1] * load[1];
}

/* LuGre friction at table velocity `velocity` [m/s] and bristle state z [m]: the friction force [N], dz/dt
 * [m/s] and the bristle relaxation rate sigma0 |v| / g(v) [1/s].  With q = 1 + (v/v_s)^2 the Stribeck shape
 * is 1/q and g = F_c + (F_s - F_c)/q = n/q, n = F_c q + F_s - F_c; one division gives both. */
static inline Pair lugre(const StepConstants *k, Pair velocity, Pair z, Pair *dzdt, Pair *decay) {
    const Pair r = velocity * k->inv_v_s;
    const Pair q = 1.0 + r * r;
    const Pair n = k->F_c * q + k->F_s_minus_c;
    const Pair inverse = 1.0 / (q * n);
    const Pair rate = k->sigma0 * abs_pair(velocity) * q * q * inverse;
    *decay = rate;
    *dzdt = (velocity - rate * z) * k->friction_on;
    return k->sigma0 * z + k->sigma1 * n * inverse * *dzdt;
}

/* Friction force of both axes [N] at table velocity `velocity`, with dz/dt and the bristle decay rates; all
 * exactly 0 when `with_friction` (a constant after inlining) is 0, which skips the LuGre arithmetic. */
static inline Pair friction_force(const StepConstants *k, int with_friction, Pair velocity, const double *x,
                                  double *restrict dxdt, double *restrict decay) {
    Pair dzdt = {0.0, 0.0}, rate = {0.0, 0.0}, force = {0.0, 0.0};
    if (with_friction) force = lugre(k, velocity, load_pair(x + STATE(S_Z, 0)), &dzdt, &rate);
    store_pair(dxdt + STATE(S_Z, 0), dzdt);
    store_pair(decay, rate);
    return force;
}

/* Two-mass model per axis (compliant screw, backlash). */
static inline __attribute__((always_inline)) void compliant_axes(const StepConstants *k, int with_friction,
                                                                const double *restrict x, double *restrict dxdt,
                                                                double *restrict decay) {
    const double p = k->p;
    const Pair theta = load_pair(x + STATE(S_THETA, 0)), omega = load_pair(x + STATE(S_OMEGA, 0));
    const Pair position = load_pair(x + STATE(S_POS, 0)), velocity = load_pair(x + STATE(S_VEL, 0));
    const Pair friction = friction_force(k, with_friction, velocity, x, dxdt, decay);
    const Pair screw_force = k->k_screw * dead_zone(p * theta - position, k->half_gap) +
                             k->c_screw * (p * omega - velocity);
    store_pair(dxdt + STATE(S_THETA, 0), omega);
    store_pair(dxdt + STATE(S_OMEGA, 0), (k->drive - k->B * omega - p * screw_force) * k->inv_jm);
    store_pair(dxdt + STATE(S_POS, 0), velocity);
    store_pair(dxdt + STATE(S_VEL, 0), coupled(k, screw_force - friction));
}

/* Rigid axes (s = p theta; the table entries of the state stay 0). */
static inline __attribute__((always_inline)) void rigid_axes(const StepConstants *k, int with_friction,
                                                            const double *restrict x, double *restrict dxdt,
                                                            double *restrict decay) {
    const double p = k->p;
    const Pair omega = load_pair(x + STATE(S_OMEGA, 0));
    const Pair friction = friction_force(k, with_friction, p * omega, x, dxdt, decay);
    store_pair(dxdt + STATE(S_THETA, 0), omega);
    store_pair(dxdt + STATE(S_OMEGA, 0), coupled(k, k->drive - k->B * omega - p * friction));
    store_pair(dxdt + STATE(S_POS, 0), (Pair){0.0, 0.0});
    store_pair(dxdt + STATE(S_VEL, 0), (Pair){0.0, 0.0});
}

/* The right-hand sides for fmu_lawson_rk4_step, one per combination of screw model and friction. */
static inline __attribute__((always_inline)) void compliant_with_friction(const void *k, const double *restrict x,
                                                                         double *restrict dxdt,
                                                                         double *restrict decay) {
    compliant_axes(k, 1, x, dxdt, decay);
}

static inline __attribute__((always_inline)) void compliant_frictionless(const void *k, const double *restrict x,
                                                                        double *restrict dxdt,
                                                                        double *restrict decay) {
    compliant_axes(k, 0, x, dxdt, decay);
}

static inline __attribute__((always_inline)) void rigid_with_friction(const void *k, const double *restrict x,
                                                                     double *restrict dxdt, double *restrict decay) {
    rigid_axes(k, 1, x, dxdt, decay);
}

static inline __attribute__((always_inline)) void rigid_frictionless(const void *k, const double *restrict x,
                                                                    double *restrict dxdt, double *restrict decay) {
    rigid_axes(k, 0, x, dxdt, decay);
}

/* Exact zero-order-hold solution of J dw/dt + B w = T over h: the linear plant of eq. 3. */
static void exact_linear_step(double *theta, double *omega, double J, double B, double T, double h) {
    double a = B / J, ah = a * h, phi1, phi2;
    /* phi1 = int_0^h exp(-a s) ds, phi2 = int_0^h phi1(s) ds */
    if (ah < 1e-3) {
        phi1 = h * (1.0 - ah / 2.0 * (1.0 - ah / 3.0 * (1.0 - ah / 4.0 * (1.0 - ah / 5.0))));
        phi2 = h * h * (0.5 - ah / 6.0 * (1.0 - ah / 4.0 * (1.0 - ah / 5.0 * (1.0 - ah / 6.0))));
    } else {
        phi1 = -expm1(-ah) / a;
        phi2 = (h - phi1) / a;
    }
    *theta += *omega * phi1 + T / J * phi2;
    *omega += (T / J - a * *omega) * phi1;
}

/* ---- framework hooks ---- */

fmi2Status fmu_model_check(FmuInstance *inst) {
    const double *v = inst->s.values;
    const int nonlinear = v[VR_NONLINEAR] != 0.0;
    const double p = v[VR_LEAD] / TWO_PI;
    const char *axis_name[2] = {"x", "y"};
    if (!nonlinear) return fmi2OK;
    for (int axis = 0; axis < 2; axis++) {
        const double J = v[VR_J_X + axis], m = v[VR_M_X + axis], table_inertia = m * p * p;
        if (v[VR_FRICTION] != 0.0 && v[VR_F_S_X + axis] < v[VR_F_C_X + axis]) {
            fmu_log_error(inst, "F_s_%s = %g N is below F_c_%s = %g N: the static friction must be at least the "
                          "Coulomb friction", axis_name[axis], v[VR_F_S_X + axis], axis_name[axis],
                          v[VR_F_C_X + axis]);
            return fmi2Error;
        }
        if ((v[VR_COMPLIANCE] != 0.0 || v[VR_INERTIAL_COUPLING] != 0.0) && !(table_inertia < J)) {
            fmu_log_error(inst, "m_%s (lead/2pi)^2 = %g kg m^2 (m_%s = %g kg, lead = %g m/rev) must be less than "
                          "J_%s = %g kg m^2: the table is part of the axis inertia", axis_name[axis], table_inertia,
                          axis_name[axis], m, v[VR_LEAD], axis_name[axis], J);
            return fmi2Error;
        }
        if (v[VR_COMPLIANCE] != 0.0 && !(m > 0.0)) {
            fmu_log_error(inst, "m_%s = %g kg: the table mass must be > 0 with compliance on", axis_name[axis], m);
            return fmi2Error;
        }
    }
    if (v[VR_INERTIAL_COUPLING] != 0.0 && v[VR_M_X] < v[VR_M_Y]) {
        fmu_log_error(inst, "m_x = %g kg is less than m_y = %g kg, but the X axis carries the Y stage", v[VR_M_X],
                      v[VR_M_Y]);
        return fmi2Error;
    }
    if (v[VR_BACKLASH] != 0.0 && v[VR_COMPLIANCE] == 0.0)
        fmu_log_warning(inst, "backlash acts in the compliant screw; with compliance = false it is ignored");
    if (v[VR_COMPLIANCE] != 0.0) {
        for (int axis = 0; axis < 2; axis++) {
            const double m = v[VR_M_X + axis], k = v[VR_K_SCREW_X + axis];
            const double motor_inertia = v[VR_J_X + axis] - m * p * p;
            double rate2 = k * (p * p / motor_inertia + 1.0 / m); /* screw mode [rad^2/s^2] */
            if (v[VR_FRICTION] != 0.0) rate2 = fmax(rate2, (k + v[VR_SIGMA0_X + axis]) / m);
            if (sqrt(rate2) * v[VR_INTERNAL_STEP] > 0.5)
                fmu_log_warning(inst, "internal_step = %g s is coarse for the fastest %s mode (%g rad/s): results "
                                "lose accuracy above omega h = 0.5", v[VR_INTERNAL_STEP], axis_name[axis], sqrt(rate2));
        }
    }
    return fmi2OK;
}

void fmu_model_initialize(FmuInstance *inst) {
    const double *v = inst->s.values;
    double *c = inst->s.cache, *x = inst->s.x;
    const int nonlinear = v[VR_NONLINEAR] != 0.0;
    const int compliant = nonlinear && v[VR_COMPLIANCE] != 0.0;
    const double p = v[VR_LEAD] / TWO_PI;
    const double coupling = nonlinear && v[VR_INERTIAL_COUPLING] != 0.0 ? sin(v[VR_SQUARENESS_ANGLE]) : 0.0;
    const double gamma = nonlinear && v[VR_SQUARENESS] != 0.0 ? v[VR_SQUARENESS_ANGLE] : 0.0;
    double mxx, mxy, myy, det, s_x, s_y;
    memset(c, 0, sizeof inst->s.cache);
    memset(x, 0, sizeof inst->s.x);
    c[C_LEAD_M_PER_RAD] = p;
    c[C_LINEAR] = nonlinear ? 0.0 : 1.0;
    c[C_U_LIMIT] = nonlinear && v[VR_SATURATION] != 0.0 ? v[VR_U_MAX] : INFINITY;
    c[C_COMPLIANT] = compliant ? 1.0 : 0.0;
    for (int axis = 0; axis < 2; axis++) {
        c[C_FRICTION_X + axis] = nonlinear && v[VR_FRICTION] != 0.0 && v[VR_F_S_X + axis] > 0.0 ? 1.0 : 0.0;
        c[C_HALF_GAP_X + axis] = compliant && v[VR_BACKLASH] != 0.0 ? 0.5 * v[VR_BACKLASH_X + axis] : 0.0;
        c[C_INV_JM_X + axis] = 1.0 / (v[VR_J_X + axis] - v[VR_M_X + axis] * p * p);
        c[C_INV_V_S_X + axis] = 1.0 / v[VR_V_S_X + axis];
    }
    if (compliant) {
        mxx = v[VR_M_X];
        mxy = v[VR_M_Y] * coupling;
        myy = v[VR_M_Y];
    } else {
        mxx = v[VR_J_X];
        mxy = v[VR_M_Y] * coupling * p * p;
        myy = v[VR_J_Y];
    }
    det = mxx * myy - mxy * mxy;
    c[C_MINV_XX] = myy / det;
    c[C_MINV_XY] = -mxy / det;
    c[C_MINV_YY] = mxx / det;
    c[C_SIN_GAMMA] = sin(gamma);
    c[C_COS_GAMMA] = cos(gamma);
    /* at rest with the scales reading (x0, y0); springs relaxed, backlash centred, bristles unloaded */
    s_x = v[VR_X0];
    s_y = v[VR_Y0];
    x[STATE(S_POS, 0)] = s_x;
    x[STATE(S_THETA, 0)] = s_x / p;
    x[STATE(S_POS, 1)] = s_y;
    x[STATE(S_THETA, 1)] = s_y / p;
}

fmi2Status fmu_model_step(FmuInstance *inst, double t_s, double h_s) {
    const double *v = inst->s.values, *c = inst->s.cache;
    double *x = inst->s.x;
    StepConstants constants;
    int with_friction;
    uint64_t n, k;
    double dt;
    (void)t_s; /* the model is autonomous with its inputs held over the step */
    if (c[C_LINEAR] != 0.0) {
        for (int axis = 0; axis < 2; axis++) {
            double torque = v[VR_K_X + axis] * v[VR_U_X + axis] + v[VR_D_X + axis];
            exact_linear_step(&x[STATE(S_THETA, axis)], &x[STATE(S_OMEGA, axis)], v[VR_J_X + axis],
                              v[VR_B_X + axis], torque, h_s);
        }
        return fmi2OK;
    }
    step_constants(inst, &constants);
    n = fmu_substeps(h_s, v[VR_INTERNAL_STEP]);
    dt = h_s / (double)n;
    /* one loop per right-hand side, so that the compiler specialises the integrator for each */
    with_friction = c[C_FRICTION_X] != 0.0 || c[C_FRICTION_Y] != 0.0;
    if (c[C_COMPLIANT] != 0.0 && with_friction)
        for (k = 0; k < n; k++) fmu_lawson_rk4_step(compliant_with_friction, &constants, MODEL_N_STATES,
                                                    MODEL_N_DECAYING, x, dt, inst->work);
    else if (c[C_COMPLIANT] != 0.0)
        for (k = 0; k < n; k++) fmu_lawson_rk4_step(compliant_frictionless, &constants, MODEL_N_STATES,
                                                    MODEL_N_DECAYING, x, dt, inst->work);
    else if (with_friction)
        for (k = 0; k < n; k++) fmu_lawson_rk4_step(rigid_with_friction, &constants, MODEL_N_STATES,
                                                    MODEL_N_DECAYING, x, dt, inst->work);
    else
        for (k = 0; k < n; k++) fmu_lawson_rk4_step(rigid_frictionless, &constants, MODEL_N_STATES,
                                                    MODEL_N_DECAYING, x, dt, inst->work);
    return fmi2OK;
}

static double measure(const FmuInstance *inst, double position, uint32_t stream) {
    const double *v = inst->s.values;
    const double resolution = v[VR_ENCODER_RESOLUTION], noise_std = v[VR_NOISE_STD];
    /* round to the nearest count (ties upwards), as XYTable.mo states it */
    double measured = resolution > 0.0 ? resolution * floor(position / resolution + 0.5) : position;
    if (noise_std > 0.0)
        measured += noise_std * fmu_normal((uint32_t)(int32_t)v[VR_SEED], inst->s.step_count, stream);
    return measured;
}

void fmu_model_outputs(FmuInstance *inst) {
    double *v = inst->s.values;
    const double *c = inst->s.cache, *x = inst->s.x;
    const double p = c[C_LEAD_M_PER_RAD];
    const int compliant = c[C_COMPLIANT] != 0.0;
    const double s_x = compliant ? x[STATE(S_POS, 0)] : p * x[STATE(S_THETA, 0)];
    const double s_y = compliant ? x[STATE(S_POS, 1)] : p * x[STATE(S_THETA, 1)];
    v[VR_X_TRUE] = s_x + s_y * c[C_SIN_GAMMA];
    v[VR_Y_TRUE] = s_y * c[C_COS_GAMMA];
    /* the linear scales read each axis along itself; only the tool point sees the squareness */
    v[VR_X] = measure(inst, s_x, 0);
    v[VR_Y] = measure(inst, s_y, 1);
    v[VR_THETA_X] = x[STATE(S_THETA, 0)];
    v[VR_THETA_Y] = x[STATE(S_THETA, 1)];
    v[VR_OMEGA_X] = x[STATE(S_OMEGA, 0)];
    v[VR_OMEGA_Y] = x[STATE(S_OMEGA, 1)];
}

#ifdef FMU_MODEL_EXCHANGE
/* Model Exchange: the right-hand side that fmu_model_step integrates, for the host's solver. */
void fmu_model_derivatives(FmuInstance *inst, double *dxdt) {
    const double *v = inst->s.values, *c = inst->s.cache, *x = inst->s.x;
    StepConstants constants;
    double decay[MODEL_N_DECAYING];
    int with_friction;
    if (c[C_LINEAR] != 0.0) {
        memset(dxdt, 0, MODEL_N_STATES * sizeof dxdt[0]);
        for (int axis = 0; axis < 2; axis++) {
            const double omega = x[STATE(S_OMEGA, axis)];
            const double torque = v[VR_K_X + axis] * v[VR_U_X + axis] + v[VR_D_X + axis];
            dxdt[STATE(S_THETA, axis)] = omega;
            dxdt[STATE(S_OMEGA, axis)] = (torque - v[VR_B_X + axis] * omega) / v[VR_J_X + axis];
        }
        return;
    }
    step_constants(inst, &constants);
    with_friction = c[C_FRICTION_X] != 0.0 || c[C_FRICTION_Y] != 0.0;
    if (c[C_COMPLIANT] != 0.0) compliant_axes(&constants, with_friction, x, dxdt, decay);
    else rigid_axes(&constants, with_friction, x, dxdt, decay);
}

void fmu_model_nominals(const FmuInstance *inst, double *nominal) {
    const double p = inst->s.cache[C_LEAD_M_PER_RAD];
    for (int axis = 0; axis < 2; axis++) {
        nominal[STATE(S_THETA, axis)] = 1.0;     /* rad */
        nominal[STATE(S_OMEGA, axis)] = 10.0;    /* rad/s */
        nominal[STATE(S_POS, axis)] = 1e-3;      /* m */
        nominal[STATE(S_VEL, axis)] = 10.0 * p;  /* m/s at 10 rad/s */
        nominal[STATE(S_Z, axis)] = 1e-6;        /* m: a bristle deflection of F_c / sigma0 ~ 1e-5 m */
    }
}
#endif
