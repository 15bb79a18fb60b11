/* A minimal FMI 2.0 co-simulation master in C: dlopen an FMU binary and call the fmi2
   functions as an FMI toolchain does (vatc, benchmarks and memory check).

   cc -O2 -I<fmpy>/c-code benchmarks/fmu_step_harness.c -o fmu_step_harness -ldl -lm

   bench MODEL.so GUID FIRST_IN N_IN FIRST_OUT N_OUT STEPS [RESOURCES_URI]
       per communication step: fmi2SetReal of N_IN inputs (vr FIRST_IN...), fmi2GetReal of
       N_OUT outputs, fmi2DoStep(h = 1 ms); prints the best of 5 runs in ns per step.
   loop CONTROLLER.so CGUID PLANT.so PGUID STEPS N CQ CDQ CTAU CTHETA PTAU PQ PDQ
       the closed loop controller <-> plant for N joints, wired by the first value reference
       of each block (controller q, dq, tau, theta_hat; plant tau, q, dq) as
       benchmarks/harness_wiring.py reads them from the modelDescription.xml files; with an
       FMU state saved, serialized, restored and replayed, and misuse calls (a foreign FMU
       state, a corrupted serialized state, NaN, a negative step); prints q, theta_hat at the
       end and exits 1 on any unexpected status. Used under valgrind by
       scripts/valgrind_fmu.sh.
   loop3 CONTROLLER.so CTOKEN PLANT.so PTOKEN STEPS N CQ CDQ CTAU CTHETA PTAU PQ PDQ
       the same for the FMI 3.0 units (fmi3 calls; the value references name whole arrays,
       as benchmarks/harness_wiring.py --fmi3 reads them).
   Built with -DHARNESS_STATIC -DCTRL_PREFIX=<c>_ -DPLANT_PREFIX=<p>_ and linked with the
   two FMUs' sources compiled with -DFMI2_FUNCTION_PREFIX=<c>_ and <p>_ (one program, no
   dlopen), `loop` runs the same closed loop on the statically linked FMUs (the .so and
   GUID arguments are then only the GUIDs' carriers: pass "-" for the paths).
   $HARNESS_PRELOAD: a library to dlopen first with RTLD_GLOBAL (libpython, for FMUs such as
   pythonfmu's that expect the host process to provide it). */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <math.h>

#include "fmi2Functions.h"
#include "fmi3Functions.h"

typedef struct {
    void *dll;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *freeInstance;
    fmi2SetupExperimentTYPE *setupExperiment;
    fmi2EnterInitializationModeTYPE *enterInit;
    fmi2ExitInitializationModeTYPE *exitInit;
    fmi2TerminateTYPE *terminate;
    fmi2SetRealTYPE *setReal;
    fmi2GetRealTYPE *getReal;
    fmi2DoStepTYPE *doStep;
    fmi2GetFMUstateTYPE *getState;
    fmi2SetFMUstateTYPE *setState;
    fmi2FreeFMUstateTYPE *freeState;
    fmi2SerializedFMUstateSizeTYPE *stateSize;
    fmi2SerializeFMUstateTYPE *serialize;
    fmi2DeSerializeFMUstateTYPE *deserialize;
    fmi2Component c;
} Fmu;

static int quiet = 0;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    va_list args;
    (void)env;
    if (quiet) return;
    fprintf(stderr, "[%s] %d %s: ", name, (int)status, category);
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fputc('\n', stderr);
}

static void *sym(void *dll, const char *name) {
    void *f = dlsym(dll, name);
    if (!f) {
        fprintf(stderr, "missing symbol %s\n", name);
        exit(2);
    }
    return f;
}

/* the fmi2 functions the harness calls: (field of Fmu, FMI name) */
#define FMI_CALLS(X)                                                                      \
    X(instantiate, fmi2Instantiate) X(freeInstance, fmi2FreeInstance)                     \
    X(setupExperiment, fmi2SetupExperiment) X(enterInit, fmi2EnterInitializationMode)     \
    X(exitInit, fmi2ExitInitializationMode) X(terminate, fmi2Terminate)                   \
    X(setReal, fmi2SetReal) X(getReal, fmi2GetReal) X(doStep, fmi2DoStep)                 \
    X(getState, fmi2GetFMUstate) X(setState, fmi2SetFMUstate)                             \
    X(freeState, fmi2FreeFMUstate) X(stateSize, fmi2SerializedFMUstateSize)               \
    X(serialize, fmi2SerializeFMUstate) X(deserialize, fmi2DeSerializeFMUstate)

#define BIND_DL(field, name) f->field = (name##TYPE *)sym(f->dll, #name);

#ifdef HARNESS_STATIC
#define PASTE_(a, b) a##b
#define PASTE(a, b) PASTE_(a, b)
#define DECLARE_CTRL(field, name) extern name##TYPE PASTE(CTRL_PREFIX, name);
#define DECLARE_PLANT(field, name) extern name##TYPE PASTE(PLANT_PREFIX, name);
#define BIND_CTRL(field, name) f->field = PASTE(CTRL_PREFIX, name);
#define BIND_PLANT(field, name) f->field = PASTE(PLANT_PREFIX, name);
FMI_CALLS(DECLARE_CTRL)
FMI_CALLS(DECLARE_PLANT)
#endif

static fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
static const char *resources = "file:///tmp";

/* role: 0 controller, 1 plant (which statically linked FMU, in a HARNESS_STATIC build) */
static void load(Fmu *f, const char *path, const char *guid, const char *name, int role) {
    const char *preload = getenv("HARNESS_PRELOAD");
    const char *global = getenv("HARNESS_RTLD_GLOBAL"); /* load the FMUs with RTLD_GLOBAL */
    f->dll = NULL;
#ifdef HARNESS_STATIC
    (void)preload, (void)global;
    if (role == 0) {
        FMI_CALLS(BIND_CTRL)
    } else {
        FMI_CALLS(BIND_PLANT)
    }
#else
    (void)role;
    if (preload && *preload && !dlopen(preload, RTLD_NOW | RTLD_GLOBAL)) {
        fprintf(stderr, "dlopen %s: %s\n", preload, dlerror());
        exit(2);
    }
    f->dll = dlopen(path, RTLD_NOW | (global && *global ? RTLD_GLOBAL : RTLD_LOCAL));
    if (!f->dll) {
        fprintf(stderr, "dlopen %s: %s\n", path, dlerror());
        exit(2);
    }
    FMI_CALLS(BIND_DL)
#endif
    f->c = f->instantiate(name, fmi2CoSimulation, guid, resources, &callbacks, fmi2False,
                          fmi2False);
    if (!f->c) {
        fprintf(stderr, "fmi2Instantiate of %s failed\n", path);
        exit(2);
    }
}

#define CHECK(call, expected)                                                     \
    do {                                                                          \
        int st_ = (int)(call); /* fmi2Status or fmi3Status: the same values */    \
        if (st_ != (int)(expected)) {                                             \
            fprintf(stderr, "%s:%d: %s returned %d\n", __FILE__, __LINE__, #call, \
                    (int)st_);                                                    \
            return 1;                                                             \
        }                                                                         \
    } while (0)

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static int bench(int argc, char **argv) {
    Fmu f;
    unsigned first_in, n_in, first_out, n_out, k;
    long steps, i;
    fmi2ValueReference vin[64], vout[64];
    double in[64], out[64], best = 1e300, sink = 0.0, h = 1e-3;
    int run;
    if (argc != 9 && argc != 10) return 2;
    if (argc == 10) resources = argv[9];
    first_in = (unsigned)atoi(argv[4]);
    n_in = (unsigned)atoi(argv[5]);
    first_out = (unsigned)atoi(argv[6]);
    n_out = (unsigned)atoi(argv[7]);
    steps = atol(argv[8]);
    if (n_in > 64 || n_out > 64) return 2;
    for (k = 0; k < n_in; k++) vin[k] = first_in + k;
    for (k = 0; k < n_out; k++) vout[k] = first_out + k;
    load(&f, argv[2], argv[3], "bench", 0);
    for (run = 0; run < 5; run++) {
        double t0, t = 0.0, dt;
        if (run > 0) f.freeInstance(f.c);
        if (run > 0) f.c = f.instantiate("bench", fmi2CoSimulation, argv[3], resources,
                                         &callbacks, fmi2False, fmi2False);
        CHECK(f.setupExperiment(f.c, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK);
        CHECK(f.enterInit(f.c), fmi2OK);
        CHECK(f.exitInit(f.c), fmi2OK);
        t0 = now();
        for (i = 0; i < steps; i++) {
            for (k = 0; k < n_in; k++) in[k] = 0.1 * sin(t + k); /* fresh inputs every step */
            CHECK(f.setReal(f.c, vin, n_in, in), fmi2OK);
            CHECK(f.getReal(f.c, vout, n_out, out), fmi2OK);
            sink += out[0];
            CHECK(f.doStep(f.c, t, h, fmi2True), fmi2OK);
            t += h;
        }
        dt = (now() - t0) / steps;
        if (dt < best) best = dt;
    }
    f.freeInstance(f.c);
    printf("{\"ns_per_step\": %.2f, \"steps\": %ld, \"check\": %.6g}\n", best * 1e9, steps, sink);
    fflush(stdout); /* before any library destructor runs at exit */
    return 0;
}

/* the value references that connect the controller and the plant (n joints) */
typedef struct {
    int n;
    fmi2ValueReference vq[32], vtau_c[16], vtau_p[16], vx_p[32];
} Wiring;

/* communication steps first .. last - 1 of the closed loop, step i at t = i h: the plant's
   q, dq into the controller, the controller's tau into the plant, then both step */
static int closed_loop(Fmu *ctrl, Fmu *plant, const Wiring *w, long first, long last,
                       double h) {
    double x[32], tau[16];
    long i;
    for (i = first; i < last; i++) {
        CHECK(plant->getReal(plant->c, w->vx_p, 2 * w->n, x), fmi2OK);
        CHECK(ctrl->setReal(ctrl->c, w->vq, 2 * w->n, x), fmi2OK);
        CHECK(ctrl->getReal(ctrl->c, w->vtau_c, w->n, tau), fmi2OK);
        CHECK(plant->setReal(plant->c, w->vtau_p, w->n, tau), fmi2OK);
        CHECK(ctrl->doStep(ctrl->c, i * h, h, fmi2True), fmi2OK);
        CHECK(plant->doStep(plant->c, i * h, h, fmi2True), fmi2OK);
    }
    return 0;
}

static int loop(int argc, char **argv) {
    Fmu ctrl, plant;
    Wiring w;
    int n, k;
    long steps;
    double h = 1e-3, t, q[16], theta, theta_replay, x_after[32], x_replay[32];
    fmi2ValueReference vth, cq, cdq, ctau, ptau, pq, pdq;
    fmi2FMUstate saved = NULL, copy = NULL;
    size_t size;
    fmi2Byte *blob;
    if (argc != 15) return 2;
    steps = atol(argv[6]);
    n = atoi(argv[7]);
    if (n < 1 || n > 16) return 2;
    cq = (fmi2ValueReference)atol(argv[8]);
    cdq = (fmi2ValueReference)atol(argv[9]);
    ctau = (fmi2ValueReference)atol(argv[10]);
    vth = (fmi2ValueReference)atol(argv[11]);
    ptau = (fmi2ValueReference)atol(argv[12]);
    pq = (fmi2ValueReference)atol(argv[13]);
    pdq = (fmi2ValueReference)atol(argv[14]);
    w.n = n;
    for (k = 0; k < n; k++) {
        w.vq[k] = cq + k; /* controller: q[1..n], then dq[1..n] */
        w.vq[n + k] = cdq + k;
        w.vx_p[k] = pq + k; /* plant: q[1..n], then dq[1..n] */
        w.vx_p[n + k] = pdq + k;
        w.vtau_c[k] = ctau + k;
        w.vtau_p[k] = ptau + k;
    }
    load(&ctrl, argv[2], argv[3], "controller", 0);
    load(&plant, argv[4], argv[5], "plant", 1);
    CHECK(ctrl.setupExperiment(ctrl.c, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK);
    CHECK(plant.setupExperiment(plant.c, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK);
    CHECK(ctrl.enterInit(ctrl.c), fmi2OK);
    CHECK(plant.enterInit(plant.c), fmi2OK);
    CHECK(ctrl.exitInit(ctrl.c), fmi2OK);
    CHECK(plant.exitInit(plant.c), fmi2OK);
    /* the first half, then both FMU states are saved to replay the second half */
    if (closed_loop(&ctrl, &plant, &w, 0, steps / 2, h)) return 1;
    CHECK(ctrl.getState(ctrl.c, &saved), fmi2OK);
    CHECK(plant.getState(plant.c, &copy), fmi2OK);
    if (closed_loop(&ctrl, &plant, &w, steps / 2, steps, h)) return 1;
    CHECK(plant.getReal(plant.c, w.vx_p, 2 * n, x_after), fmi2OK);
    CHECK(ctrl.getReal(ctrl.c, &vth, 1, &theta), fmi2OK);
    /* replay the second half from the saved states, the controller's through serialization */
    CHECK(ctrl.stateSize(ctrl.c, saved, &size), fmi2OK);
    blob = (fmi2Byte *)malloc(size);
    CHECK(ctrl.serialize(ctrl.c, saved, blob, size), fmi2OK);
    CHECK(ctrl.freeState(ctrl.c, &saved), fmi2OK);
    CHECK(ctrl.deserialize(ctrl.c, blob, size, &saved), fmi2OK);
    free(blob);
    CHECK(ctrl.setState(ctrl.c, saved), fmi2OK);
    CHECK(plant.setState(plant.c, copy), fmi2OK);
    if (closed_loop(&ctrl, &plant, &w, steps / 2, steps, h)) return 1;
    t = steps * h;
    CHECK(plant.getReal(plant.c, w.vx_p, 2 * n, x_replay), fmi2OK);
    CHECK(ctrl.getReal(ctrl.c, &vth, 1, &theta_replay), fmi2OK);
    if (memcmp(x_after, x_replay, 2 * n * sizeof(double)) != 0 || theta != theta_replay) {
        fprintf(stderr, "replay from the saved FMU state differs\n");
        return 1;
    }
    /* misuse: each returns fmi2Error, nothing crashes or leaks */
    quiet = 1;
    {
        fmi2ValueReference bad = 100000;
        double nan_value = NAN, h_bad = -1.0;
        fmi2FMUstate foreign = NULL;
        CHECK(plant.getReal(plant.c, &bad, 1, q), fmi2Error);
        CHECK(plant.setState(plant.c, copy), fmi2OK); /* restore from the error state */
        CHECK(ctrl.setReal(ctrl.c, w.vq, 1, &nan_value), fmi2Error);
        CHECK(ctrl.setState(ctrl.c, saved), fmi2OK); /* restore from the error state */
        CHECK(ctrl.doStep(ctrl.c, (steps / 2) * h, h_bad, fmi2True), fmi2Error);
        /* a state of the other FMU, either way round (the controller's block is the larger) */
        CHECK(plant.setState(plant.c, saved), fmi2Error);
        CHECK(ctrl.setState(ctrl.c, copy), fmi2Error);
        CHECK(ctrl.stateSize(ctrl.c, copy, &size), fmi2Error);
        CHECK(plant.getState(plant.c, &saved), fmi2Error); /* not overwritten */
        CHECK(plant.setState(plant.c, copy), fmi2OK);
        CHECK(ctrl.setState(ctrl.c, saved), fmi2OK);
        /* a serialized state with one payload byte flipped */
        CHECK(ctrl.stateSize(ctrl.c, saved, &size), fmi2OK);
        blob = (fmi2Byte *)malloc(size);
        CHECK(ctrl.serialize(ctrl.c, saved, blob, size), fmi2OK);
        blob[size - 9] ^= 0x10;
        CHECK(ctrl.deserialize(ctrl.c, blob, size, &foreign), fmi2Error);
        CHECK(ctrl.deserialize(ctrl.c, blob, size - 1, &foreign), fmi2Error);
        free(blob);
        if (foreign) return 1;
    }
    quiet = 0;
    CHECK(ctrl.freeState(ctrl.c, &saved), fmi2OK);
    CHECK(plant.freeState(plant.c, &copy), fmi2OK);
    CHECK(plant.terminate(plant.c), fmi2OK);
    ctrl.freeInstance(ctrl.c);
    plant.freeInstance(plant.c);
    if (ctrl.dll) dlclose(ctrl.dll);
    if (plant.dll) dlclose(plant.dll);
    printf("{\"t\": %.6f, \"q\": [", t);
    for (k = 0; k < n; k++) printf("%s%.17g", k ? ", " : "", x_after[k]);
    printf("], \"theta_hat\": %.17g}\n", theta);
    return 0;
}

/* ---- FMI 3.0 ---------------------------------------------------------------------------- */
#define FMI3_CALLS(X)                                                                     \
    X(instantiate, fmi3InstantiateCoSimulation) X(freeInstance, fmi3FreeInstance)         \
    X(enterInit, fmi3EnterInitializationMode) X(exitInit, fmi3ExitInitializationMode)     \
    X(terminate, fmi3Terminate) X(setFloat64, fmi3SetFloat64) X(getFloat64, fmi3GetFloat64) \
    X(doStep, fmi3DoStep) X(getState, fmi3GetFMUState) X(setState, fmi3SetFMUState)       \
    X(freeState, fmi3FreeFMUState) X(stateSize, fmi3SerializedFMUStateSize)               \
    X(serialize, fmi3SerializeFMUState) X(deserialize, fmi3DeserializeFMUState)

typedef struct {
    void *dll;
#define FIELD3(field, name) name##TYPE *field;
    FMI3_CALLS(FIELD3)
    fmi3Instance c;
} Fmu3;

static void logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                    fmi3String message) {
    (void)env;
    if (!quiet) fprintf(stderr, "[fmi3] %d %s: %s\n", (int)status, category, message);
}

static void load3(Fmu3 *f, const char *path, const char *token, const char *name) {
    f->dll = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!f->dll) {
        fprintf(stderr, "dlopen %s: %s\n", path, dlerror());
        exit(2);
    }
#define BIND3(field, name) f->field = (name##TYPE *)sym(f->dll, #name);
    FMI3_CALLS(BIND3)
    f->c = f->instantiate(name, token, "/tmp/", fmi3False, fmi3False, fmi3False, fmi3False, NULL,
                          0, NULL, logger3, NULL);
    if (!f->c) {
        fprintf(stderr, "fmi3InstantiateCoSimulation of %s failed\n", path);
        exit(2);
    }
}

typedef struct {
    int n;
    fmi3ValueReference cx[2], ctau, cth, ptau, px[2];
} Wiring3;

static int step3(Fmu3 *f, double t, double h) {
    fmi3Boolean event, stop, early;
    fmi3Float64 last;
    return f->doStep(f->c, t, h, fmi3True, &event, &stop, &early, &last);
}

static int closed_loop3(Fmu3 *ctrl, Fmu3 *plant, const Wiring3 *w, long first, long last,
                        double h) {
    double x[32], tau[16];
    long i;
    for (i = first; i < last; i++) {
        CHECK(plant->getFloat64(plant->c, w->px, 2, x, 2 * w->n), fmi3OK);
        CHECK(ctrl->setFloat64(ctrl->c, w->cx, 2, x, 2 * w->n), fmi3OK);
        CHECK(ctrl->getFloat64(ctrl->c, &w->ctau, 1, tau, w->n), fmi3OK);
        CHECK(plant->setFloat64(plant->c, &w->ptau, 1, tau, w->n), fmi3OK);
        CHECK(step3(ctrl, i * h, h), fmi3OK);
        CHECK(step3(plant, i * h, h), fmi3OK);
    }
    return 0;
}

static int loop3(int argc, char **argv) {
    Fmu3 ctrl, plant;
    Wiring3 w;
    long steps;
    int k;
    double h = 1e-3, x_after[32], x_replay[32], theta, theta_replay, nan_value = NAN;
    fmi3FMUState saved = NULL, copy = NULL, foreign = NULL;
    size_t size;
    fmi3Byte *blob;
    if (argc != 15) return 2;
    steps = atol(argv[6]);
    w.n = atoi(argv[7]);
    if (w.n < 1 || w.n > 16) return 2;
    w.cx[0] = (fmi3ValueReference)atol(argv[8]);
    w.cx[1] = (fmi3ValueReference)atol(argv[9]);
    w.ctau = (fmi3ValueReference)atol(argv[10]);
    w.cth = (fmi3ValueReference)atol(argv[11]);
    w.ptau = (fmi3ValueReference)atol(argv[12]);
    w.px[0] = (fmi3ValueReference)atol(argv[13]);
    w.px[1] = (fmi3ValueReference)atol(argv[14]);
    load3(&ctrl, argv[2], argv[3], "controller");
    load3(&plant, argv[4], argv[5], "plant");
    CHECK(ctrl.enterInit(ctrl.c, fmi3False, 0.0, 0.0, fmi3False, 0.0), fmi3OK);
    CHECK(plant.enterInit(plant.c, fmi3False, 0.0, 0.0, fmi3False, 0.0), fmi3OK);
    CHECK(ctrl.exitInit(ctrl.c), fmi3OK);
    CHECK(plant.exitInit(plant.c), fmi3OK);
    if (closed_loop3(&ctrl, &plant, &w, 0, steps / 2, h)) return 1;
    CHECK(ctrl.getState(ctrl.c, &saved), fmi3OK);
    CHECK(plant.getState(plant.c, &copy), fmi3OK);
    if (closed_loop3(&ctrl, &plant, &w, steps / 2, steps, h)) return 1;
    CHECK(plant.getFloat64(plant.c, w.px, 2, x_after, 2 * w.n), fmi3OK);
    CHECK(ctrl.getFloat64(ctrl.c, &w.cth, 1, &theta, 1), fmi3OK);
    /* replay the second half, the controller's state through serialization */
    CHECK(ctrl.stateSize(ctrl.c, saved, &size), fmi3OK);
    blob = (fmi3Byte *)malloc(size);
    CHECK(ctrl.serialize(ctrl.c, saved, blob, size), fmi3OK);
    CHECK(ctrl.freeState(ctrl.c, &saved), fmi3OK);
    CHECK(ctrl.deserialize(ctrl.c, blob, size, &saved), fmi3OK);
    CHECK(ctrl.setState(ctrl.c, saved), fmi3OK);
    CHECK(plant.setState(plant.c, copy), fmi3OK);
    if (closed_loop3(&ctrl, &plant, &w, steps / 2, steps, h)) return 1;
    CHECK(plant.getFloat64(plant.c, w.px, 2, x_replay, 2 * w.n), fmi3OK);
    CHECK(ctrl.getFloat64(ctrl.c, &w.cth, 1, &theta_replay, 1), fmi3OK);
    if (memcmp(x_after, x_replay, 2 * w.n * sizeof(double)) != 0 || theta != theta_replay) {
        fprintf(stderr, "FMI 3.0 replay from the saved FMU state differs\n");
        return 1;
    }
    /* misuse: each returns fmi3Error, nothing crashes or leaks */
    quiet = 1;
    CHECK(ctrl.setFloat64(ctrl.c, &w.ctau, 1, &nan_value, 1), fmi3Error); /* output, 1 of n */
    CHECK(ctrl.setState(ctrl.c, saved), fmi3OK);
    CHECK(plant.setState(plant.c, saved), fmi3Error); /* the controller's state */
    CHECK(ctrl.setState(ctrl.c, copy), fmi3Error);    /* the plant's state */
    CHECK(plant.setState(plant.c, copy), fmi3OK);
    CHECK(ctrl.setState(ctrl.c, saved), fmi3OK);
    blob[size - 9] ^= 0x10;
    CHECK(ctrl.deserialize(ctrl.c, blob, size, &foreign), fmi3Error);
    CHECK(plant.deserialize(plant.c, blob, size, &foreign), fmi3Error);
    free(blob);
    if (foreign) return 1;
    quiet = 0;
    CHECK(ctrl.setState(ctrl.c, saved), fmi3OK); /* both out of the error state */
    CHECK(plant.setState(plant.c, copy), fmi3OK);
    CHECK(ctrl.freeState(ctrl.c, &saved), fmi3OK);
    CHECK(plant.freeState(plant.c, &copy), fmi3OK);
    CHECK(ctrl.terminate(ctrl.c), fmi3OK);
    CHECK(plant.terminate(plant.c), fmi3OK);
    ctrl.freeInstance(ctrl.c);
    plant.freeInstance(plant.c);
    dlclose(ctrl.dll);
    dlclose(plant.dll);
    printf("{\"t\": %.6f, \"q\": [", steps * h);
    for (k = 0; k < w.n; k++) printf("%s%.17g", k ? ", " : "", x_after[k]);
    printf("], \"theta_hat\": %.17g}\n", theta);
    return 0;
}

int main(int argc, char **argv) {
    if (argc >= 2 && strcmp(argv[1], "bench") == 0) return bench(argc, argv);
    if (argc >= 2 && strcmp(argv[1], "loop") == 0) return loop(argc, argv);
    if (argc >= 2 && strcmp(argv[1], "loop3") == 0) return loop3(argc, argv);
    fprintf(stderr,
            "usage: %s bench MODEL.so GUID FIRST_IN N_IN FIRST_OUT N_OUT STEPS [RESOURCES_URI]\n"
            "       %s loop CONTROLLER.so CGUID PLANT.so PGUID STEPS N CQ CDQ CTAU CTHETA PTAU PQ "
            "PDQ\n"
            "       %s loop3 (the same arguments, FMI 3.0 units)\n",
            argv[0], argv[0], argv[0]);
    return 2;
}
