/* vatc plant FMU model file: the manipulator M(q) ddq + C(q, dq) dq + g(q) = tau + d(t).

   The equations are the CasADi-generated function of casadi_functions.c:
     vatc_plant_dynamics (t, x, tau, params, dist_amplitude, dist_omega) -> (M, rhs)
   with x = (q, dq), M = M(q) (column-major) and rhs = tau + d(t) - C(q, dq) dq - g(q),
   d(t) = amplitude .* sin(omega t). Here M ddq = rhs is solved by a Cholesky factorisation
   (M is symmetric positive definite), so no symbolic inverse of M is generated whatever the
   number of joints, and x is integrated by classical RK4 with tau held. The outputs q, dq
   are the state itself; x is gathered from and scattered to the blocks VR_q and VR_dq by
   name, so their order in the layout table (vatc.fmu_build.variables.PLANT_IO) is free. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "model.h"

#define NQ N_q        /* joints */
#define NX (2 * N_q)  /* state (q, dq) */

/* x = (q, dq) from the variables, and back */
static void get_state(const ModelInstance *S, double *x) {
    memcpy(x, &S->d.r[VR_q], NQ * sizeof(double));
    memcpy(x + NQ, &S->d.r[VR_dq], NQ * sizeof(double));
}

static void set_state(ModelInstance *S, const double *x) {
    memcpy(&S->d.r[VR_q], x, NQ * sizeof(double));
    memcpy(&S->d.r[VR_dq], x + NQ, NQ * sizeof(double));
}

/* the name of element j of x */
static const char *x_name(int j) {
    return REAL_NAMES[j < NQ ? VR_q + j : VR_dq + (j - NQ)];
}

static void model_initial_state(ModelInstance *S) {
    memcpy(&S->d.r[VR_q], &S->d.r[VR_q0], N_q * sizeof(double));
    memcpy(&S->d.r[VR_dq], &S->d.r[VR_dq0], N_dq * sizeof(double));
}

static int model_calculate(ModelInstance *S, const char **why) {
    (void)S, (void)why; /* the outputs are the state: nothing to compute */
    return 0;
}

/* A x = b in place (b := x) for symmetric positive definite A (n x n, column-major; its
   lower triangle is overwritten by the Cholesky factor L); 1 if A is not positive definite */
static int cholesky_solve(double *A, double *b, int n) {
    int i, j, k;
    for (j = 0; j < n; j++) {
        double d = A[j + j * n];
        for (k = 0; k < j; k++) d -= A[j + k * n] * A[j + k * n];
        if (!(d > 0.0)) return 1;
        d = sqrt(d);
        A[j + j * n] = d;
        for (i = j + 1; i < n; i++) {
            double s = A[i + j * n];
            for (k = 0; k < j; k++) s -= A[i + k * n] * A[j + k * n];
            A[i + j * n] = s / d;
        }
    }
    for (i = 0; i < n; i++) { /* L y = b */
        double s = b[i];
        for (k = 0; k < i; k++) s -= A[i + k * n] * b[k];
        b[i] = s / A[i + i * n];
    }
    for (i = n - 1; i >= 0; i--) { /* L' x = y */
        double s = b[i];
        for (k = i + 1; k < n; k++) s -= A[k + i * n] * b[k];
        b[i] = s / A[i + i * n];
    }
    return 0;
}

/* dx = (dq, M^-1 rhs) at (t, x); 1 (with *why) if CasADi fails or M is not positive definite */
static int derivative(ModelInstance *S, double t, const double *x, double *dx, double *M,
                      const char **why) {
    const double **arg = S->arg;
    double **res = S->res;
    arg[PLANT_ARG_t] = &t;
    arg[PLANT_ARG_x] = x;
    arg[PLANT_ARG_tau] = &S->d.r[VR_tau];
    arg[PLANT_ARG_params] = &S->d.r[VR_params];
    arg[PLANT_ARG_dist_amplitude] = &S->d.r[VR_disturbance_amplitude];
    arg[PLANT_ARG_dist_omega] = &S->d.r[VR_disturbance_omega];
    res[PLANT_RES_M] = M;
    res[PLANT_RES_rhs] = dx + NQ;
    if (vatc_plant_dynamics(arg, res, S->iw, S->w, 0) != 0) {
        *why = "evaluation of the dynamics failed";
        return 1;
    }
    if (cholesky_solve(M, dx + NQ, NQ) != 0) {
        snprintf(S->why, sizeof S->why,
                 "the mass matrix M(q) is not positive definite at t = %.17g (parameters "
                 "out of range?)", t);
        *why = S->why;
        return 1;
    }
    memcpy(dx, x + NQ, NQ * sizeof(double));
    return 0;
}

static int model_do_step(ModelInstance *S, double t, double h, int n, const char **why) {
    double *x = S->scratch, *xs = x + NX, *k1 = xs + NX, *k2 = k1 + NX, *k3 = k2 + NX;
    double *k4 = k3 + NX, *M = k4 + NX; /* SZ_SCRATCH >= 6 NX + NQ^2 */
    const double hs = h / n;
    int step, j;
    const char *stage = NULL; /* why a stage failed */
    get_state(S, x);
    for (step = 0; step < n; step++) {
        const double tk = t + step * hs;
        if (derivative(S, tk, x, k1, M, &stage)) break;
        for (j = 0; j < NX; j++) xs[j] = x[j] + hs / 2 * k1[j];
        if (derivative(S, tk + hs / 2, xs, k2, M, &stage)) break;
        for (j = 0; j < NX; j++) xs[j] = x[j] + hs / 2 * k2[j];
        if (derivative(S, tk + hs / 2, xs, k3, M, &stage)) break;
        for (j = 0; j < NX; j++) xs[j] = x[j] + hs * k3[j];
        if (derivative(S, tk + hs, xs, k4, M, &stage)) break;
        for (j = 0; j < NX; j++) x[j] += hs / 6 * (k1[j] + 2 * k2[j] + 2 * k3[j] + k4[j]);
        j = first_nonfinite(x, NX);
        if (j >= 0) {
            snprintf(S->why, sizeof S->why,
                     "%s became %g in RK4 sub-step %d of %d (torque out of range?)",
                     x_name(j), x[j], step + 1, n);
            *why = S->why;
            return 1;
        }
    }
    if (step < n) { /* a stage failed: say which sub-step */
        char stage_why[sizeof S->why];
        strncpy(stage_why, stage ? stage : "", sizeof stage_why - 1);
        stage_why[sizeof stage_why - 1] = 0;
        snprintf(S->why, sizeof S->why, "RK4 sub-step %d of %d: %s", step + 1, n, stage_why);
        *why = S->why;
        return 1;
    }
    set_state(S, x);
    return 0;
}
