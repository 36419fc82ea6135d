/* The compiled flight loop. The control law is not written here: slungload/flight/kernel.py
 * generates it with CasADi from slungload/control/law.py (the same code the Python loop runs)
 * as slungload_law(), places that C above this text and compiles both into the model cache.
 * This file only sequences: sensors (the plant's kinematics), the sensors' delay line (a ring
 * buffer, delay() below mirrors DelayLine.advance of slungload/control/environment.py), the law,
 * the plant's RK4 one step at a time, and after every step the tension and stretch extremes of
 * slungload/flight/peaks.py (track_peaks below mirrors PeakTracker.update; tests/test_peaks.py
 * checks the two agree).
 * Inputs of slungload_law: t, x, pos, vel, table row, memory, parameters;
 * outputs: u, next memory, log row. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

typedef int (*slungload_rk4_fn)(const double *, const double *, const double *, double, int,
                                double *);
typedef int (*slungload_kin_fn)(const double *, const double *, double *, double *);
typedef int (*slungload_force_fn)(const double *, const double *, const double *, double *);

/* One flight's buffers and sizes; mirrored field for field by FlightBuffers in kernel.py.
 * bad_step: the first plant step whose state is not finite. The peak fields are those of
 * PeakTracker (peaks.py): per cable end its joint, quaternion slot, slider (-1: rigid) and sign;
 * per slider its stretch and rate slots, k and c; the extremes and the plant step of each.
 * latency, n_delay, delay_slots, ring: the delay line (latency rows of n_delay measurements,
 * whose memory slots are delay_slots); latency 0 for none. */
typedef struct {
    int n_steps, output_every, substeps, nx, n_row, n_memory, n_log, bad_step;
    int n_ends, n_springs, needs_forces, latency, n_delay;
    double control_period, plant_dt;
    const double *table, *plant_params, *law_params;
    double *x, *u, *memory, *pos, *vel, *states, *log;
    const int *end_joint, *end_quat, *end_slider, *spring_s, *spring_r;
    const double *end_sign, *spring_k, *spring_c;
    double *forces, *t_min, *t_max, *s_min, *s_max;
    int *t_min_step, *t_max_step, *s_min_step, *s_max_step;
    const int *delay_slots;
    double *ring;
    slungload_rk4_fn rk4;
    slungload_kin_fn kinematics;
    slungload_force_fn joint_forces;
} slungload_flight;

static int finite(const double *x, int n) {
    for (int j = 0; j < n; ++j) {
        if (!isfinite(x[j])) return 0;
    }
    return 1;
}

static double spring(const slungload_flight *f, int i) {
    const double s = f->x[f->spring_s[i]];
    const double pull = f->spring_k[i] * s + f->spring_c[i] * f->x[f->spring_r[i]];
    return (s > 0 && pull > 0) ? pull : 0.0;
}

/* The extremes after plant step `step` (0: the initial state). Returns 1 if joint_forces failed. */
static int track_peaks(slungload_flight *f, int step) {
    if (f->needs_forces && f->joint_forces(f->x, f->u, f->plant_params, f->forces)) return 1;
    for (int e = 0; e < f->n_ends; ++e) {
        double t;
        if (f->end_slider[e] >= 0) {
            t = spring(f, f->end_slider[e]);
        } else { /* sign * force . (third column of the body-to-world matrix of q) */
            const double *q = f->x + f->end_quat[e], *F = f->forces + 3 * f->end_joint[e];
            const double n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
            const double w = q[0], a = q[1], b = q[2], c = q[3];
            const double z0 = 2 * (a * c + w * b) / n2, z1 = 2 * (b * c - w * a) / n2;
            const double z2 = 1 - 2 * (a * a + b * b) / n2;
            t = f->end_sign[e] * (F[0] * z0 + F[1] * z1 + F[2] * z2);
        }
        if (t < f->t_min[e]) { f->t_min[e] = t; f->t_min_step[e] = step; }
        if (t > f->t_max[e]) { f->t_max[e] = t; f->t_max_step[e] = step; }
    }
    for (int i = 0; i < f->n_springs; ++i) {
        const double s = f->x[f->spring_s[i]];
        if (s < f->s_min[i]) { f->s_min[i] = s; f->s_min_step[i] = step; }
        if (s > f->s_max[i]) { f->s_max[i] = s; f->s_max_step[i] = step; }
    }
    return 0;
}

/* Before step k: keep step k - 1's measurement (in memory) in the ring and put there the one of
 * step k - latency (row k % latency): one row each way, whatever the latency. */
static void delay(slungload_flight *f, int k) {
    const int d = f->latency;
    if (k > 0) {
        double *in = f->ring + (size_t)((k - 1) % d) * (size_t)f->n_delay;
        for (int j = 0; j < f->n_delay; ++j) in[j] = f->memory[f->delay_slots[j]];
    }
    const double *out = f->ring + (size_t)(k % d) * (size_t)f->n_delay;
    for (int j = 0; j < f->n_delay; ++j) f->memory[f->delay_slots[j]] = out[j];
}

/* Control steps k0..k1 (inclusive). Returns 0, 1 (a generated function failed), 2 (the state is
 * not finite after plant step f->bad_step) or 3 (out of memory). */
int slungload_fly(slungload_flight *f, int k0, int k1) {
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    slungload_law_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    const casadi_real **arg = malloc(sizeof(*arg) * (size_t)(sz_arg > 7 ? sz_arg : 7));
    casadi_real **res = malloc(sizeof(*res) * (size_t)(sz_res > 3 ? sz_res : 3));
    casadi_int *iw = malloc(sizeof(*iw) * (size_t)(sz_iw > 0 ? sz_iw : 1));
    casadi_real *w = malloc(sizeof(*w) * (size_t)(sz_w > 0 ? sz_w : 1));
    double *next = malloc(sizeof(*next) * (size_t)(f->n_memory > 0 ? f->n_memory : 1));
    int status = (arg && res && iw && w && next) ? 0 : 3;
    for (int k = k0; k <= k1 && status == 0; ++k) {
        if (k % f->output_every == 0) {
            memcpy(f->states + (size_t)(k / f->output_every) * (size_t)f->nx, f->x,
                   sizeof(double) * (size_t)f->nx);
        }
        if (f->kinematics(f->x, f->plant_params, f->pos, f->vel)) {
            status = 1;
            break;
        }
        if (f->latency > 0) delay(f, k);
        const double t = k * f->control_period;
        arg[0] = &t;
        arg[1] = f->x;
        arg[2] = f->pos;
        arg[3] = f->vel;
        arg[4] = f->table + (size_t)k * (size_t)f->n_row;
        arg[5] = f->memory;
        arg[6] = f->law_params;
        res[0] = f->u;
        res[1] = next;
        res[2] = f->log + (size_t)k * (size_t)f->n_log;
        if (slungload_law(arg, res, iw, w, 0)) {
            status = 1;
            break;
        }
        memcpy(f->memory, next, sizeof(double) * (size_t)f->n_memory);
        /* Every plant step's state once, with the input applied from it on (as the samples):
         * a period's last state is taken at the next control step, with the new input. */
        if (track_peaks(f, k * f->substeps)) status = 1;
        for (int j = 1; k < f->n_steps && j <= f->substeps && status == 0; ++j) {
            const int step = k * f->substeps + j;
            if (f->rk4(f->x, f->u, f->plant_params, f->plant_dt, 1, f->x)) {
                status = 1;
            } else if (!finite(f->x, f->nx)) {
                f->bad_step = step;
                status = 2;
            } else if (j < f->substeps && track_peaks(f, step)) {
                status = 1;
            }
        }
    }
    free(arg);
    free(res);
    free(iw);
    free(w);
    free(next);
    return status;
}
