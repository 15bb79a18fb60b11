/* vatc plant FMU model file: the manipulator M(q) ddq + C(q, dq) dq + g(q) = tau + d(t).

   The equations are the CasADi-generated function of casadi_functions.c:
     vatc_plant_rk4 (t, h, x, tau, params, dist_amplitude, dist_omega) -> x_next
   one RK4 step of x = (q, dq) with tau held and d(t) = amplitude .* sin(omega t). The
   outputs q, dq are the state itself (consecutive value references: the group x). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "model.h"

static void model_initial_state(ModelInstance *S) {
    memcpy(&S->d.r[VR_q], &S->d.r[VR_q0], N_q * sizeof(double));
    memcpy(&S->d.r[VR_dq], &S->d.r[VR_dq0], N_dq * sizeof(double));
}

static int model_calculate(ModelInstance *S, const char **why) {
    (void)S, (void)why; /* the outputs are the state: nothing to compute */
    return 0;
}

static int model_do_step(ModelInstance *S, double t, double h, const char **why) {
    double *r = S->d.r;
    double *x = S->scratch, *next = S->scratch + N_x;
    const int n = S->d.i[VR_n_substeps];
    double hs = h / n, tk;
    const double **arg = S->arg;
    int k, j;
    memcpy(x, &r[VR_x], N_x * sizeof(double));
    arg[0] = &tk;
    arg[1] = &hs;
    arg[2] = x;
    arg[3] = &r[VR_tau];
    arg[4] = &r[VR_params];
    arg[5] = &r[VR_disturbance_amplitude];
    arg[6] = &r[VR_disturbance_omega];
    S->res[0] = next;
    for (k = 0; k < n; k++) {
        tk = t + k * hs;
        if (vatc_plant_rk4(arg, S->res, S->iw, S->w, 0) != 0) {
            *why = "evaluation of the dynamics failed";
            return 1;
        }
        j = first_nonfinite(next, N_x);
        if (j >= 0) {
            snprintf(S->why, sizeof S->why,
                     "%s became %g in RK4 sub-step %d of %d (singular M(q) or torque "
                     "out of range?)",
                     REAL_NAMES[VR_x + j], next[j], k + 1, n);
            *why = S->why;
            return 1;
        }
        memcpy(x, next, N_x * sizeof(double));
    }
    memcpy(&r[VR_x], x, N_x * sizeof(double));
    return 0;
}
