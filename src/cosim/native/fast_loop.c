/* The compiled closed loop: for every row of a chunk, read the plant's outputs, run the preset
 * controller, write the plant's inputs and step the FMU, with the FMU's functions called through
 * their pointers and everything recorded into the master's block.
 *
 * The controllers are the Python presets (controllers/presets.py, controllers/_blocks.py)
 * transcribed operation for operation, in the same order, so that IEEE double arithmetic gives the
 * same bits (built with -ffp-contract=off: no fused multiply-add). tests/test_fast_loop.py runs
 * both on every option combination that cosim.controllers.compiled accepts and compares them. */
#include <math.h>
#include <string.h>

#include "cosim_native.h"

#define NATIVE_ABI 4

long cosim_native_abi(void) { return NATIVE_ABI; }

static double clamp(double u, double lim)
{
    return u > lim ? lim : (u < -lim ? -lim : u);
}

/* DobAxis.step: returns d_hat, writes the applied command to *u_out. */
static double dob_step(cosim_dob *d, double y_m, double u_c, double u_max, double u_known, double *u_out)
{
    const double *f = d->f, *q = d->q, *a = d->a;
    double *s = d->s;
    if (d->origin != d->origin)
        d->origin = y_m;
    double y = y_m - d->origin;
    double base = f[0] * y + s[0];
    double d_hat = (base - q[0] * u_c) * d->gain;
    double v = u_c - d_hat;
    double u = v + u_known;
    if (u > u_max || u < -u_max) {
        u = u > 0.0 ? u_max : -u_max;
        v = u - u_known;
        d_hat = base - q[0] * v;
    }
    for (long i = 0; i < d->order; i++)
        s[i] = f[i + 1] * y - q[i + 1] * v - a[i + 1] * d_hat + s[i + 1];
    *u_out = u;
    return d_hat;
}

/* presets.circular_contour_error */
static void circular_contour_error(double ex, double ey, double tx, double ty, double vx, double vy,
                                   double ax, double ay, double *eps, double *nx_out, double *ny_out)
{
    double nx = -ty;
    double ny = tx;
    double eps_lin = nx * ex + ny * ey;
    double speed2 = vx * vx + vy * vy;
    *eps = eps_lin;
    *nx_out = nx;
    *ny_out = ny;
    if (speed2 <= 0.0)
        return;
    double kappa = (vx * ay - vy * ax) / (speed2 * sqrt(speed2));
    double e2 = ex * ex + ey * ey;
    double w = sqrt(1.0 + 2.0 * kappa * eps_lin + kappa * kappa * e2);
    if (w < 1e-12)
        return;
    *eps = (2.0 * eps_lin + kappa * e2) / (1.0 + w);
    *nx_out = (nx + kappa * ex) / w;
    *ny_out = (ny + kappa * ey) / w;
}

/* _blocks.friction_feedforward's step */
static double friction_step(cosim_friction *f, double s_ref_m, double v_ref_m_s)
{
    if (!f->on)
        return 0.0;
    if (f->previous != f->previous)
        f->previous = s_ref_m;
    double ds = s_ref_m - f->previous;
    f->previous = s_ref_m;
    if (ds != 0.0) {
        double g = f->coulomb + f->excess / (1.0 + v_ref_m_s * v_ref_m_s * f->inv_vs2);
        double target = ds > 0.0 ? g : -g;
        if (g > 0.0 && f->sigma0 != INFINITY)
            f->z = target + (f->z - target) * exp(-(ds > 0.0 ? ds : -ds) * f->sigma0 / g);
        else
            f->z = target;
    }
    return f->z + f->viscous * v_ref_m_s;
}

/* _blocks.AxisCompensation.deflection_m (compliance on) */
static double deflection_m(const cosim_two_dof_axis *a, double accel_m_s2, double friction_N)
{
    double force = a->mass * accel_m_s2 + friction_N;
    return (force / a->stiffness + 0.5 * a->backlash * force / sqrt(force * force + a->backlash_force2));
}

/* _blocks.deflection_feedforward's step; returns delta, writes the command to *u_out. */
static double deflection_step(const cosim_controller *c, cosim_two_dof_axis *a, double s_ref_m, double v_ref_m_s,
                              double a_ref_m_s2, double friction_N, double *u_out)
{
    if (!a->compliance_on) {
        *u_out = 0.0;
        return 0.0;
    }
    const double T = c->T;
    double now = deflection_m(a, a_ref_m_s2, friction_N);
    if (a->defl_previous != a->defl_previous) {
        a->defl_previous = now;
        a->defl_a_previous = a_ref_m_s2;
        friction_step(&a->ahead, s_ref_m, v_ref_m_s);
    }
    double a_next = 2.0 * a_ref_m_s2 - a->defl_a_previous;
    double following = deflection_m(a, a_next, friction_step(&a->ahead, s_ref_m + v_ref_m_s * T + a_ref_m_s2 * c->half_T2,
                                                             v_ref_m_s + a_ref_m_s2 * T));
    double previous = a->defl_previous;
    *u_out = a->defl_acc * (following - 2.0 * now + previous) * c->inv_T2
             + a->defl_vel * (following - previous) * c->inv_2T;
    a->defl_previous = now;
    a->defl_a_previous = a_ref_m_s2;
    return now;
}

/* presets.TwoDof.update after _feedback (sensor chosen). */
static int two_dof_update(cosim_controller *c, const double ref[8], double mx, double my, double theta_x,
                          double theta_y, double ucx, double ucy, double cx, double cy, double eps, double *out)
{
    cosim_two_dof_axis *X = &c->two_x, *Y = &c->two_y;
    double ax = ref[4], ay = ref[5];
    double vx = ref[2], vy = ref[3];
    double fx, fy;
    if (c->friction_on) {
        fx = friction_step(&X->friction, ref[0], vx);
        fy = friction_step(&Y->friction, ref[1], vy);
    } else {
        fx = fy = 0.0;
    }
    double steps = c->ff_advance_steps;
    if (steps != 0.0) {
        if (X->ax_prev != X->ax_prev) {
            X->ax_prev = ax;
            Y->ax_prev = ay;
        }
        double adv = c->advance_s;
        vx += ax * adv;
        vy += ay * adv;
        double ax_new = ax + (ax - X->ax_prev) * steps;
        double ay_new = ay + (ay - Y->ax_prev) * steps;
        X->ax_prev = ax;
        Y->ax_prev = ay;
        ax = ax_new;
        ay = ay_new;
    }
    double ffx = X->ff_acc * ax + X->ff_vel * vx;
    double ffy = Y->ff_acc * ay + Y->ff_vel * vy;
    double ufx = X->fric_gain * fx;
    double ufy = Y->fric_gain * fy;
    double deflection_x = 0.0, deflection_y = 0.0;
    if (c->compliance_on) {
        double u;
        deflection_x = deflection_step(c, X, ref[0], ref[2], ref[4], fx, &u);
        ufx += u;
        deflection_y = deflection_step(c, Y, ref[1], ref[3], ref[5], fy, &u);
        ufy += u;
    }
    double yx, yy;
    if (c->uses_motor) {
        yx = c->lead_x * theta_x;
        yy = c->lead_y * theta_y;
        if (c->compliance_on) {
            yx -= deflection_x;
            yy -= deflection_y;
        }
        double alpha = c->blend_alpha;
        if (alpha != 0.0) {
            double bx = X->blend, by = Y->blend;
            if (bx != bx) {
                bx = mx - yx;
                by = my - yy;
            }
            bx += alpha * (mx - yx - bx);
            by += alpha * (my - yy - by);
            X->blend = bx;
            Y->blend = by;
            yx += bx;
            yy += by;
        }
    } else {
        yx = mx;
        yy = my;
    }
    double ux, uy, dx, dy;
    if (c->uses_motor) {
        dx = dob_step(&c->motor_x, yx, ucx + ffx, c->u_max_x, ufx, &ux);
        dy = dob_step(&c->motor_y, yy, ucy + ffy, c->u_max_y, ufy, &uy);
    } else {
        dx = dob_step(&c->table_x, yx, ucx + ffx, c->u_max_x, ufx, &ux);
        dy = dob_step(&c->table_y, yy, ucy + ffy, c->u_max_y, ufy, &uy);
    }
    out[0] = ux;
    out[1] = uy;
    out[2] = ffx + ufx;
    out[3] = ffy + ufy;
    out[4] = dx;
    out[5] = dy;
    out[6] = cx;
    out[7] = cy;
    out[8] = eps;
    return 0;
}

/* One sample of the preset; out[] receives (u_x, u_y, *signals) as the Python update returns them. */
static int controller_update(cosim_controller *c, const double ref[8], double mx, double my,
                             double theta_x, double theta_y, double *out)
{
    double ex = ref[0] - mx;
    double ey = ref[1] - my;
    if (c->kind == COSIM_P) {
        out[0] = clamp(c->kp_x * ex, c->u_max_x);
        out[1] = clamp(c->kp_y * ey, c->u_max_y);
        return 0;
    }
    double eps, nx, ny;
    if (c->circular) {
        circular_contour_error(ex, ey, ref[6], ref[7], ref[2], ref[3], ref[4], ref[5], &eps, &nx, &ny);
    } else {
        nx = -ref[7];
        ny = ref[6];
        eps = nx * ex + ny * ey;
    }
    double cx = c->gp_x * eps * nx;
    double cy = c->gp_y * eps * ny;
    double ucx = c->kp_x * ex + cx;
    double ucy = c->kp_y * ey + cy;
    if (c->kind == COSIM_CCC) {
        out[0] = clamp(ucx, c->u_max_x);
        out[1] = clamp(ucy, c->u_max_y);
        out[2] = cx;
        out[3] = cy;
        out[4] = eps;
        return 0;
    }
    if (c->uses_motor < 0) {
        int has_motor = isfinite(theta_x) && isfinite(theta_y);
        if (c->dob_sensor == COSIM_SENSOR_MOTOR && !has_motor)
            return COSIM_CONTROLLER_REFUSED;
        c->uses_motor = c->dob_sensor == COSIM_SENSOR_MOTOR || (c->dob_sensor == COSIM_SENSOR_AUTO && has_motor);
    }
    if (c->kind == COSIM_TWO_DOF)
        return two_dof_update(c, ref, mx, my, theta_x, theta_y, ucx, ucy, cx, cy, eps, out);
    double ux, uy, dx, dy;
    if (c->uses_motor) {
        dx = dob_step(&c->motor_x, c->lead_x * theta_x, ucx, c->u_max_x, 0.0, &ux);
        dy = dob_step(&c->motor_y, c->lead_y * theta_y, ucy, c->u_max_y, 0.0, &uy);
    } else {
        dx = dob_step(&c->table_x, mx, ucx, c->u_max_x, 0.0, &ux);
        dy = dob_step(&c->table_y, my, ucy, c->u_max_y, 0.0, &uy);
    }
    out[0] = ux;
    out[1] = uy;
    out[2] = dx;
    out[3] = dy;
    out[4] = cx;
    out[5] = cy;
    out[6] = eps;
    return 0;
}

static void mark(cosim_loop *L, long row, long phase)
{
    if (L->progress != NULL) {
        L->progress[0] = row;
        L->progress[1] = phase;
    }
}

/* The calls of a phase are numbered from 0; a call that does not return fmi2OK stops the loop with
 * L->unit and L->call saying which, and the caller resumes after a warning from L->resume = call + 1. */
static int stopped(cosim_loop *L, long unit, long call, int status)
{
    L->unit = unit;
    L->call = call;
    return status;
}

/* MappedPlant.read_outputs: every instance not read since its step, then the outputs' conversions. */
static int mapped_read_outputs(cosim_loop *L, cosim_mapped *M, double *b, long row, long from)
{
    for (long k = from; k < M->n_units; k++) {
        cosim_unit *u = &M->units[k];
        if (u->fresh) {
            u->fresh = 0;
            continue;
        }
        mark(L, row, COSIM_PHASE_GET);
        int status = u->get_real(u->component, u->vr_out, (size_t)u->n_out, u->local + u->n_in);
        if (status)
            return stopped(L, k, k, status);
    }
    for (long j = 0; j < M->n_outputs; j++) {
        const cosim_route *r = &M->outputs[j];
        b[r->column] = r->gain * M->units[r->unit].local[r->slot] + r->offset;
    }
    return 0;
}

/* MappedPlant.write_inputs and _write_sums: the controller's inputs into the instances' rows. */
static void mapped_write_inputs(cosim_mapped *M, const double *b)
{
    for (long j = 0; j < M->n_inputs; j++) {
        const cosim_route *r = &M->inputs[j];
        cosim_unit *u = &M->units[r->unit];
        double value = r->gain * b[r->column] + r->offset;
        switch (r->kind) {
        case COSIM_ROUTE_ASSIGN:
            u->local[r->slot] = value;
            break;
        case COSIM_ROUTE_ADD:
            u->local[r->slot] += value;
            break;
        case COSIM_ROUTE_PENDING_ASSIGN:
            u->pending[r->slot] = value;
            break;
        default:
            u->pending[r->slot] += value;
        }
    }
}

/* MappedPlant.do_step: per instance in order (calls 3k, 3k + 1, 3k + 2) its connected inputs and fmi2SetReal,
 * fmi2DoStep, and for a source of connections fmi2GetReal of the outputs at t + h. */
static int mapped_do_step(cosim_loop *L, cosim_mapped *M, double t, long row, long from)
{
    for (long k = from / 3; k < M->n_units; k++) {
        cosim_unit *u = &M->units[k];
        int status;
        long first = k == from / 3 ? from % 3 : 0;
        if (first <= 0) {
            for (long g = u->first_group; g < u->first_group + u->n_groups; g++) {
                const cosim_group *G = &M->groups[g];
                double value = u->pending[G->slot];
                for (long j = G->first_term; j < G->first_term + G->n_terms; j++) {
                    const cosim_term *T = &M->terms[j];
                    value += T->gain * M->units[T->unit].local[T->slot] + T->offset;
                }
                u->local[G->slot] = value;
            }
            mark(L, row, COSIM_PHASE_STEP);
            status = u->set_real(u->component, u->vr_in, (size_t)u->n_in, u->local);
            if (status)
                return stopped(L, k, 3 * k, status);
        }
        if (first <= 1) {
            mark(L, row, COSIM_PHASE_STEP);
            status = u->do_step(u->component, t, L->h, 1);
            if (status)
                return stopped(L, k, 3 * k + 1, status);
        }
        if (u->is_source) {
            u->fresh = 1;
            mark(L, row, COSIM_PHASE_STEP);
            status = u->get_real(u->component, u->vr_out, (size_t)u->n_out, u->local + u->n_in);
            if (status)
                return stopped(L, k, 3 * k + 2, status);
        }
    }
    return 0;
}

/* Rows [row, rows) of the chunk, the first from `phase` on, and in that phase from call L->resume on. Returns
 * 0 when all are done, otherwise the FMI status of the call that did not return fmi2OK (or
 * COSIM_CONTROLLER_REFUSED), with loop->row, loop->phase, loop->unit and loop->call saying where. After an
 * fmi2Warning the caller continues with the next call. */
int cosim_loop_rows(cosim_loop *L, long row, long rows, long phase)
{
    const long nc = L->columns;
    cosim_mapped *M = L->mapped;
    long from = L->resume;
    L->resume = 0;
    for (; row < rows; row++, phase = COSIM_PHASE_GET, from = 0) {
        const long n = L->n0 + row;
        const double t = L->t0 + (double)n * L->h;
        double *b = L->block + row * nc;
        int status;
        L->row = row;
        switch (phase) {
        case COSIM_PHASE_GET:
            if (M != NULL) {
                status = mapped_read_outputs(L, M, b, row, from);
            } else if (from == 0) {
                mark(L, row, COSIM_PHASE_GET);
                status = stopped(L, 0, 0, L->get_real(L->component, L->vr_out, (size_t)L->n_out, b + L->output_column));
            } else {
                status = 0;
            }
            if (status) {
                L->phase = COSIM_PHASE_GET;
                return status;
            }
            from = 0;
            /* fall through */
        case COSIM_PHASE_CONTROL:
            if (L->controller != NULL) {
                if (n % L->period == 0) {
                    double ref[8];
                    for (int k = 0; k < 8; k++)
                        ref[k] = L->ref[k][row];
                    double theta_x = L->jtx >= 0 ? b[L->jtx] : NAN;
                    double theta_y = L->jtx >= 0 ? b[L->jty] : NAN;
                    status = controller_update(L->controller, ref, b[L->jx], b[L->jy], theta_x, theta_y, L->held);
                    if (status) {
                        L->phase = COSIM_PHASE_CONTROL;
                        return stopped(L, 0, 0, status);
                    }
                }
                memcpy(b + L->command_column, L->held, (size_t)L->n_values * sizeof(double));
            }
            /* fall through */
        case COSIM_PHASE_SET:
            if (n < L->last_n && from == 0) {
                if (M != NULL) {
                    mapped_write_inputs(M, b);
                } else {
                    mark(L, row, COSIM_PHASE_SET);
                    status = L->set_real(L->component, L->vr_in, (size_t)L->n_in, b + L->input_column);
                    if (status) {
                        L->phase = COSIM_PHASE_SET;
                        return stopped(L, 0, 0, status);
                    }
                }
            }
            from = 0;
            /* fall through */
        case COSIM_PHASE_STEP:
            if (n < L->last_n) {
                if (M != NULL) {
                    status = mapped_do_step(L, M, t, row, from);
                } else if (from == 0) {
                    mark(L, row, COSIM_PHASE_STEP);
                    status = stopped(L, 0, 0, L->do_step(L->component, t, L->h, 1));
                } else {
                    status = 0;
                }
                if (status) {
                    L->phase = COSIM_PHASE_STEP;
                    return status;
                }
            }
        }
    }
    L->row = rows;
    mark(L, rows, COSIM_PHASE_GET);
    return 0;
}
