/* vatc controller FMU model file: the control law (11) and the update law (12)/(28).

   The equations are the CasADi-generated functions of casadi_functions.c:
     vatc_ctrl_out  (t, q, dq, q_ref, dq_ref, ddq_ref, builtin, amplitude, omega, theta_hat,
                     theta0, kp, kv, alpha, lambda_abp) -> (tau, e, s, lambda: the outputs
                     of the I/O table but theta_hat, in its order)
     vatc_theta_rk4 (t0, tau0, h, extrapolate, q, dq, q_ref, dq_ref, ddq_ref, builtin,
                     amplitude, omega, theta_hat, theta_anchor, theta0, alpha, gamma,
                     lambda_abp) -> theta_hat_next
   Vectors are passed in place: the variables of one block have consecutive value
   references (config.h), and the argument positions are config.h's CTRL_*_ARG_* indices.
   Blocks are addressed by name (VR_tau, N_tau; the whole outputs as VR_outputs,
   N_outputs), never by their neighbours: the order is the layout table's
   (vatc.fmu_build.variables.CONTROLLER_IO). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "model.h"

/* lambda(t) = a exp(-b t) (t+1)^-p for every kind; kind "none" forces a = 0, as
   vatc.control.LambdaSchedule.coefficients() does (the codes: config.h, from KIND_CODES) */
static void lambda_coefficients(const ModelInstance *S, double abp[3]) {
    abp[0] = S->d.i[VR_lambda_kind] == LAMBDA_KIND_none ? 0.0 : S->d.r[VR_lambda_a];
    abp[1] = S->d.r[VR_lambda_b];
    abp[2] = S->d.r[VR_lambda_p];
}

static void model_initial_state(ModelInstance *S) {
    memcpy(&S->d.r[VR_theta_hat], &S->d.r[VR_theta_hat0], N_theta_hat * sizeof(double));
}

/* the inputs and the built-in reference, which both Functions take (codegen._INPUTS); their
   indices in each Function's argument list are generated into config.h (CTRL_OUT_ARG_q,
   CTRL_STEP_ARG_q, ...). *builtin (the caller's, alive while the Function runs) gets the
   switch as 1.0 or 0.0. */
#define PASS_INPUTS(F, S, arg, builtin)                                 \
    do {                                                                \
        double *r_ = (S)->d.r;                                          \
        *(builtin) = (S)->d.b[VR_builtin_reference] ? 1.0 : 0.0;        \
        (arg)[F##_ARG_q] = &r_[VR_q];                                   \
        (arg)[F##_ARG_dq] = &r_[VR_dq];                                 \
        (arg)[F##_ARG_q_ref] = &r_[VR_q_ref];                           \
        (arg)[F##_ARG_dq_ref] = &r_[VR_dq_ref];                         \
        (arg)[F##_ARG_ddq_ref] = &r_[VR_ddq_ref];                       \
        (arg)[F##_ARG_builtin] = (builtin);                             \
        (arg)[F##_ARG_amplitude] = &r_[VR_reference_amplitude];         \
        (arg)[F##_ARG_omega] = &r_[VR_reference_omega];                 \
    } while (0)

static int model_calculate(ModelInstance *S, const char **why) {
    double *r = S->d.r;
    double t = S->d.time, builtin, abp[3];
    const double **arg = S->arg;
    double **res = S->res;
    int k;
    lambda_coefficients(S, abp);
    arg[CTRL_OUT_ARG_t] = &t;
    PASS_INPUTS(CTRL_OUT, S, arg, &builtin);
    arg[CTRL_OUT_ARG_theta_hat] = &r[VR_theta_hat];
    arg[CTRL_OUT_ARG_theta0] = &r[VR_theta0];
    arg[CTRL_OUT_ARG_kp] = &r[VR_kp];
    arg[CTRL_OUT_ARG_kv] = &r[VR_kv];
    arg[CTRL_OUT_ARG_alpha] = &r[VR_alpha];
    arg[CTRL_OUT_ARG_lambda_abp] = abp;
    CTRL_OUT_RESULTS(res, r); /* each output block in place (config.h) */
    if (vatc_ctrl_out(arg, res, S->iw, S->w, 0) != 0) {
        *why = "evaluation of the control law failed";
        return 1;
    }
    /* every output (config.h's group: the layout table's outputs, whatever their order) */
    k = first_nonfinite(&r[VR_outputs], N_outputs);
    if (k >= 0) {
        snprintf(S->why, sizeof S->why, "output %s = %g at t = %.17g is not finite",
                 REAL_NAMES[VR_outputs + k], r[VR_outputs + k], t);
        *why = S->why;
        return 1;
    }
    return 0;
}

/* theta_hat from t to t + h: n RK4 steps of (28) with the inputs of t extrapolated
   (extrapolate_inputs) or held; the step is committed only if every sub-step is finite */
static int model_do_step(ModelInstance *S, double t, double h, int n, const char **why) {
    double *r = S->d.r;
    double *theta = S->scratch, *next = S->scratch + N_theta_hat;
    double *anchor = S->scratch + 2 * N_theta_hat; /* SZ_SCRATCH >= 3 N_theta_hat */
    double hs = h / n, tau0, abp[3];
    double builtin;
    double extrapolate = S->d.b[VR_extrapolate_inputs] ? 1.0 : 0.0;
    const double **arg = S->arg;
    int k, j;
    lambda_coefficients(S, abp);
    for (j = 0; j < N_theta_hat; j++) {
        theta[j] = r[VR_theta_hat + j];
        anchor[j] = S->d.b[VR_lambda_anchor_initial] ? r[VR_theta_hat0 + j] : 0.0;
    }
    arg[CTRL_STEP_ARG_t0] = &t;
    arg[CTRL_STEP_ARG_tau0] = &tau0;
    arg[CTRL_STEP_ARG_h] = &hs;
    arg[CTRL_STEP_ARG_extrapolate] = &extrapolate;
    PASS_INPUTS(CTRL_STEP, S, arg, &builtin);
    arg[CTRL_STEP_ARG_theta_hat] = theta;
    arg[CTRL_STEP_ARG_theta_anchor] = anchor;
    arg[CTRL_STEP_ARG_theta0] = &r[VR_theta0];
    arg[CTRL_STEP_ARG_alpha] = &r[VR_alpha];
    arg[CTRL_STEP_ARG_gamma] = &r[VR_gamma];
    arg[CTRL_STEP_ARG_lambda_abp] = abp;
    S->res[CTRL_STEP_RES_theta_hat_next] = next;
    for (k = 0; k < n; k++) {
        tau0 = k * hs;
        if (vatc_theta_rk4(arg, S->res, S->iw, S->w, 0) != 0) {
            *why = "evaluation of the update law failed";
            return 1;
        }
        j = first_nonfinite(next, N_theta_hat);
        if (j >= 0) {
            snprintf(S->why, sizeof S->why,
                     "theta_hat[%d] became %g in RK4 sub-step %d of %d (inputs out of range?)",
                     j + 1, next[j], k + 1, n);
            *why = S->why;
            return 1;
        }
        memcpy(theta, next, N_theta_hat * sizeof(double));
    }
    memcpy(&r[VR_theta_hat], theta, N_theta_hat * sizeof(double));
    return 0;
}
