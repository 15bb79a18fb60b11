/* vatc FMU: the interface between the FMI layers (fmuCommon.c shared by fmi2Functions.c
   and fmi3Functions.c) and one model file (model.c), after the structure of the Modelica
   Reference-FMUs. Nothing here depends on the FMI version.

   Template shipped with vatc (src/vatc/fmu_build/templates). config.h is generated from
   the same variable list as modelDescription.xml; the equations are CasADi-generated
   (casadi_functions.c). Nothing here is edited per model. */
#ifndef VATC_MODEL_H
#define VATC_MODEL_H

#include <math.h>
#include <stddef.h>

/* outputs of larger magnitude are refused as absurd (Discard after a step, Error when
   read): no physical torque, angle, speed or estimate of this model comes near */
#define OUTPUT_LIMIT 1e12

/* config.h: identifiers, sizes, value references, variable tables, causality codes */
#include "config.h"

/* status codes: the values of fmi2Status and fmi3Status alike */
#define STATUS_OK 0
#define STATUS_WARNING 1
#define STATUS_DISCARD 2
#define STATUS_ERROR 3

/* co-simulation states (FMI 2.0.4 section 4.2.4; FMI 3.0 section 4.2: StepComplete is
   Step Mode), as bit masks so that each function can list the states it is allowed in */
typedef enum {
    StartAndEnd = 1 << 0,
    Instantiated = 1 << 1,
    InitializationMode = 1 << 2,
    StepComplete = 1 << 3,
    StepFailed = 1 << 4,
    Terminated = 1 << 5,
    ErrorState = 1 << 6
} ModelState;

/* Everything an FMU state holds: plain data, copied with memcpy and serialized byte for
   byte. */
typedef struct {
    int state;          /* ModelState */
    double time;        /* current communication point */
    int dirty;          /* outputs must be recomputed before they are read */
    int stop_defined;   /* the importer gave a stopTime */
    double stop_time;
    double r[N_REAL];   /* Real variables, indexed by FMI 2.0 value reference */
    /* at least one element each: ISO C (and MSVC) forbid zero-size arrays */
    int i[N_INTEGER > 0 ? N_INTEGER : 1];   /* Integer and Enumeration variables */
    int b[N_BOOLEAN > 0 ? N_BOOLEAN : 1];   /* Boolean variables */
} ModelData;

struct ModelInstance;
/* the FMI layer's adapter to the importer's logger callback */
typedef void (*LogFunction)(struct ModelInstance *S, int status, const char *category,
                            const char *message);
typedef void (*AnyFunction)(void);

typedef struct ModelInstance {
    ModelData d;
    LogFunction log;
    AnyFunction logger;     /* the importer's logger (type of the FMI version) */
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void *environment;
    char *instanceName;
    int loggingOn;
    /* work space of the CasADi functions: allocated once, no allocation while stepping */
    const double *arg[SZ_ARG];
    double *res[SZ_RES];
    int iw[SZ_IW];
    double w[SZ_W];
    double scratch[SZ_SCRATCH]; /* the model file's work arrays (config.h sizes them) */
    char why[512];          /* the reason of the last failed step */
} ModelInstance;

/* the index of the first non-finite entry of x[0 .. n-1], or -1: both model files refuse
   a step or an output that is not finite */
static int first_nonfinite(const double *x, int n) {
    int k;
    for (k = 0; k < n; k++)
        if (!isfinite(x[k])) return k;
    return -1;
}

/* implemented by model.c */
static void model_initial_state(ModelInstance *S);  /* state := its start parameters */
static int model_calculate(ModelInstance *S, const char **why);  /* outputs; 0 = ok */
/* from t to t + h in n RK4 steps (the FMI layer bounds h / n by max_step); commits the new
   state only on success, else sets *why and returns 1 */
static int model_do_step(ModelInstance *S, double t, double h, int n, const char **why);

#endif
