/* vatc FMU: what the FMI 2.0 and FMI 3.0 layers share (after the common layer of the
   Modelica Reference-FMUs): logging, the state machine check, start values, checked
   values, the bounded step, and FMU states tagged with the FMU's identity. Every function
   returns a STATUS_* code (the values of fmi2Status and fmi3Status); an error is logged
   and moves the instance to its error state. */
#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"

#define ALL_STATES_BUT_START \
    (Instantiated | InitializationMode | StepComplete | StepFailed | Terminated | ErrorState)
#define MASK_GET (InitializationMode | StepComplete | StepFailed | Terminated | ErrorState)
#define MASK_SET (Instantiated | InitializationMode | StepComplete)

static const char *state_name(int state) {
    switch (state) {
    case StartAndEnd: return "startAndEnd";
    case Instantiated: return "instantiated";
    case InitializationMode: return "initializationMode";
    case StepComplete: return "stepComplete";
    case StepFailed: return "stepFailed";
    case Terminated: return "terminated";
    case ErrorState: return "error";
    default: return "unknown";
    }
}

/* errors, discards and warnings are always logged, OK messages only with loggingOn */
static void logMessage(ModelInstance *S, int status, const char *category, const char *format,
                       ...) {
    char buffer[1024];
    va_list args;
    if (!S->log || (status == STATUS_OK && !S->loggingOn)) return;
    va_start(args, format);
    vsnprintf(buffer, sizeof buffer, format, args);
    va_end(args);
    S->log(S, status, category, buffer);
}

/* an error: log it, enter the error state (only reset, free, get and the FMU-state
   functions are allowed afterwards) */
static int fail(ModelInstance *S, const char *function, const char *format, ...) {
    char buffer[900];
    va_list args;
    va_start(args, format);
    vsnprintf(buffer, sizeof buffer, format, args);
    va_end(args);
    logMessage(S, STATUS_ERROR, "logStatusError", "%s: %s", function, buffer);
    S->d.state = ErrorState;
    return STATUS_ERROR;
}

/* the instance (parameter c), or NULL; NULL (no instance to log to) makes the caller
   return an error */
#define BEGIN(function, mask)                                                            \
    ModelInstance *S = (ModelInstance *)c;                                               \
    static const char *const FN = #function;                                             \
    if (!S) return STATUS_ERROR;                                                         \
    if (!(S->d.state & (mask)))                                                          \
        return fail(S, FN, "illegal call sequence: not allowed in state %s",            \
                    state_name(S->d.state));                                             \
    if (S->loggingOn) logMessage(S, STATUS_OK, "logAll", "%s", FN);

#define CHECK_ARRAY(p, n)                                                                 \
    if ((n) > 0 && (!(p) || !vr)) return fail(S, FN, "NULL array for %u values", (unsigned)(n));

/* ---- creation ------------------------------------------------------------------------- */
static void set_start_values(ModelInstance *S) {
    memcpy(S->d.r, REAL_START, sizeof S->d.r);
    memcpy(S->d.i, INTEGER_START, sizeof S->d.i);
    memcpy(S->d.b, BOOLEAN_START, sizeof S->d.b);
    S->d.time = 0.0;
    S->d.dirty = 1;
    S->d.stop_defined = 0;
    S->d.stop_time = 0.0;
    model_initial_state(S);
}

/* An instance and the FMU states it allocated: fmi2FreeInstance and fmi3FreeInstance free
   all memory the FMU allocated, so the states the importer did not free go with it. The
   ModelInstance comes first: the FMI functions and model.c see a ModelInstance. */
typedef struct SavedState SavedState;
typedef struct {
    ModelInstance S;
    SavedState *states; /* doubly linked through SavedState.prev / next */
} Instance;

/* a new instance in state Instantiated, or NULL (why says why, if it is the caller's) */
static ModelInstance *new_instance(const char *name, const char *token,
                                   void *(*allocate)(size_t, size_t), void (*release)(void *),
                                   const char **why) {
    ModelInstance *S;
    if (!name || !*name || !name[strspn(name, " \t\r\n\v\f")]) {
        *why = "missing instance name (NULL, empty or blank)";
        return NULL;
    }
    if (!token || strcmp(token, MODEL_GUID) != 0) {
        *why = "GUID (instantiation token) does not match modelDescription.xml (" MODEL_GUID ")";
        return NULL;
    }
    S = (ModelInstance *)allocate(1, sizeof(Instance));
    if (!S) {
        *why = "out of memory";
        return NULL;
    }
    memset(S, 0, sizeof(Instance));
    S->instanceName = (char *)allocate(strlen(name) + 1, 1);
    if (!S->instanceName) {
        release(S);
        *why = "out of memory";
        return NULL;
    }
    strcpy(S->instanceName, name);
    S->allocateMemory = allocate;
    S->freeMemory = release;
    set_start_values(S);
    S->d.state = Instantiated;
    return S;
}

static void free_states(ModelInstance *S);

static void free_instance(ModelInstance *S, const char *FN) {
    void (*release)(void *);
    if (!S) return;
    if (!(S->d.state & ALL_STATES_BUT_START)) {
        logMessage(S, STATUS_ERROR, "logStatusError",
                   "%s: illegal call sequence: not allowed in state %s", FN,
                   state_name(S->d.state));
        return;
    }
    release = S->freeMemory;
    free_states(S);
    S->d.state = StartAndEnd;
    release(S->instanceName);
    release(S);
}

/* ---- initialization ------------------------------------------------------------------- */
static int setup_experiment(ModelInstance *S, const char *FN, double startTime,
                            int stopTimeDefined, double stopTime) {
    if (!isfinite(startTime)) return fail(S, FN, "startTime %g is not finite", startTime);
    if (stopTimeDefined && !(stopTime >= startTime))
        return fail(S, FN, "stopTime %g is before startTime %g", stopTime, startTime);
    S->d.time = startTime;
    S->d.stop_defined = stopTimeDefined ? 1 : 0;
    S->d.stop_time = stopTimeDefined ? stopTime : 0.0;
    S->d.dirty = 1;
    return STATUS_OK;
}

/* every output finite and within OUTPUT_LIMIT (as they are now); 0 = ok, else 1 and *why */
static int check_outputs(ModelInstance *S, const char **why) {
    size_t k;
    for (k = 0; k < N_REAL; k++) {
        const double x = S->d.r[k];
        if (REAL_CAUSALITY[k] == CAUS_OUTPUT && !(fabs(x) <= OUTPUT_LIMIT)) {
            snprintf(S->why, sizeof S->why, "output %s = %g at t = %.17g is %s", REAL_NAMES[k],
                     x, S->d.time, isfinite(x) ? "beyond 1e12 (absurd)" : "not finite");
            *why = S->why;
            return 1;
        }
    }
    return 0;
}

/* the outputs: model_calculate, then check_outputs */
static int calculate_outputs(ModelInstance *S, const char **why) {
    return model_calculate(S, why) != 0 || check_outputs(S, why);
}

static int exit_initialization(ModelInstance *S, const char *FN) {
    const char *why = NULL;
    model_initial_state(S);
    if (calculate_outputs(S, &why) != 0) return fail(S, FN, "%s", why);
    S->d.dirty = 0;
    S->d.state = StepComplete;
    return STATUS_OK;
}

/* ---- values, by their index in the per-type tables of config.h ------------------------- */
static int refresh(ModelInstance *S, const char *FN) {
    const char *why = NULL;
    if (!S->d.dirty || (S->d.state & ErrorState)) return STATUS_OK;
    if (S->d.state & (Instantiated | InitializationMode)) model_initial_state(S);
    if (calculate_outputs(S, &why) != 0) return fail(S, FN, "%s", why);
    S->d.dirty = 0;
    return STATUS_OK;
}

static int settable(ModelInstance *S, unsigned char causality) {
    if (causality == CAUS_INPUT) return 1; /* MASK_SET already checked */
    if (causality == CAUS_PARAMETER) /* fixed parameters: before initialization ends */
        return (S->d.state & (Instantiated | InitializationMode)) != 0;
    return 0;
}

static const char *causality_name(unsigned char causality) {
    return causality == CAUS_INPUT ? "an input"
           : causality == CAUS_PARAMETER ? "a fixed parameter"
                                         : "an output";
}

/* the config.h tables of one type */
typedef struct {
    const char *type;
    size_t n;
    const char *const *names;
    const unsigned char *causality;
} VariableTable;

static const VariableTable REAL_TABLE = {"Real", N_REAL, REAL_NAMES, REAL_CAUSALITY};
static const VariableTable INTEGER_TABLE = {"Integer", N_INTEGER, INTEGER_NAMES,
                                            INTEGER_CAUSALITY};
static const VariableTable BOOLEAN_TABLE = {"Boolean", N_BOOLEAN, BOOLEAN_NAMES,
                                            BOOLEAN_CAUSALITY};

/* index k of table T may be set (set = 1) in this state; shown = the reference the caller
   used (for the message) */
static int check_settable(ModelInstance *S, const char *FN, const VariableTable *T, size_t k,
                          unsigned shown) {
    if (!settable(S, T->causality[k]))
        return fail(S, FN, "%s (vr %u) is %s and cannot be set in state %s", T->names[k], shown,
                    causality_name(T->causality[k]), state_name(S->d.state));
    return STATUS_OK;
}

/* the values each type refuses: non-finite Reals, Reals and Integers outside [min, max]
   (the physical bounds of modelDescription.xml) */
static int check_real(ModelInstance *S, const char *FN, size_t k, double value) {
    if (!isfinite(value)) return fail(S, FN, "%s: value %g is not finite", REAL_NAMES[k], value);
    if (value < REAL_MIN[k] || value > REAL_MAX[k])
        return fail(S, FN, "%s (vr %u): value %.17g is outside [%g, %g]", REAL_NAMES[k],
                    (unsigned)k, value, REAL_MIN[k], REAL_MAX[k]);
    return STATUS_OK;
}

static int check_integer(ModelInstance *S, const char *FN, size_t k, long long value) {
    if (value < INTEGER_MIN[k] || value > INTEGER_MAX[k])
        return fail(S, FN, "%s: value %lld is outside [%d, %d]", INTEGER_NAMES[k], value,
                    INTEGER_MIN[k], INTEGER_MAX[k]);
    return STATUS_OK;
}

/* ---- the step --------------------------------------------------------------------------- */
/* How far the master's time points around a step from t by h may be off and still mean the
   same instant: a few ulps of t + h and 1e-12 h. A master that keeps its time in integers
   (libcosim: nanoseconds) passes h = t_(k+1) - t_k of two rounded time points, longer than
   its nominal step by up to an ulp of t + h (1.8e-15 s from t = 8 s on: 1.8e-12 of a 1 ms
   step); one that computes t_k = t_0 + k H differs from the FMU's t_(k-1) + H by an ulp.
   The slack does not grow with |t| beyond that: from an epoch start time (1e9 s) it is
   1.8e-6 s, so a step 0.5 s off the FMU's time, or past stopTime, is refused. */
static double time_slack(double t, double h) {
    return 4.0 * DBL_EPSILON * (fabs(t) + fabs(h)) + 1e-12 * fabs(h);
}

/* the RK4 steps of a communication step h from t: max(n_substeps, ceil(h / max_step)); 0 if
   more than the largest n_substeps would be needed (the step is then discarded). h up to
   time_slack over n max_step is still n steps: the count does not depend on how the master
   rounds its time. */
static int substeps(const ModelInstance *S, double t, double h) {
    const double needed = ceil((h - time_slack(t, h)) / S->d.r[VR_max_step]);
    const int least = S->d.i[VR_n_substeps];
    if (!(needed <= (double)INTEGER_MAX[VR_n_substeps])) return 0;
    return (int)needed > least ? (int)needed : least;
}

static int discard(ModelInstance *S, const char *FN, double t, double h, const char *why) {
    /* the state stays at t (nothing committed); the layer decides the state machine's next
       state (FMI 2.0: stepFailed; FMI 3.0: Step Mode, as before the call) */
    logMessage(S, STATUS_DISCARD, "logStatusDiscard", "%s: step from t = %.17g by %g: %s", FN,
               t, h, why);
    return STATUS_DISCARD;
}

/* from t to t + h: OK, DISCARD (the state stays at t) or ERROR (misuse) */
static int do_step(ModelInstance *S, const char *FN, double t, double h) {
    const char *why = NULL;
    ModelData before;
    int n;
    if (!(h > 0.0) || !isfinite(h))
        return fail(S, FN, "communicationStepSize = %g: must be positive and finite", h);
    if (!isfinite(t) || fabs(t - S->d.time) > time_slack(t, h))
        return fail(S, FN, "currentCommunicationPoint = %.17g differs from the FMU time %.17g",
                    t, S->d.time);
    if (S->d.stop_defined && t + h > S->d.stop_time + time_slack(t, h))
        return fail(S, FN, "step from t = %.17g by %g passes stopTime = %.17g", t, h,
                    S->d.stop_time);
    n = substeps(S, t, h);
    if (n == 0) {
        snprintf(S->why, sizeof S->why,
                 "a step of %g s needs more than %d RK4 steps of max_step = %g s", h,
                 INTEGER_MAX[VR_n_substeps], S->d.r[VR_max_step]);
        return discard(S, FN, t, h, S->why);
    }
    before = S->d; /* restored if the step fails */
    /* the state outputs (theta_hat, q, dq) are new; the others are computed when read */
    if (model_do_step(S, t, h, n, &why) != 0 || check_outputs(S, &why) != 0) {
        S->d = before;
        return discard(S, FN, t, h, why);
    }
    S->d.time = t + h;
    S->d.dirty = 1;
    return STATUS_OK;
}

/* ---- FMU state: the ModelData block, tagged with the FMU's identity ----------------------
   An FMU state starts with its marker, the GUID and the size of its ModelData: a state of
   another FMU (another GUID, or another model of the same layout) is refused before its
   data is read. A serialized state also carries a checksum of the whole byte string. */
#define STATE_MAGIC 0x56415443u /* "VATC" */
#define GUID_CAPACITY 40
struct SavedState {
    unsigned magic;
    char guid[GUID_CAPACITY]; /* MODEL_GUID */
    unsigned long long size;  /* sizeof(ModelData) */
    ModelData d;
    Instance *owner; /* the instance whose list holds it (and whose allocator made it) */
    SavedState *prev, *next;
};

typedef struct {
    char tag[8];                 /* "vatcFMU\0" */
    char guid[GUID_CAPACITY];    /* MODEL_GUID */
    unsigned long long size;     /* sizeof(ModelData) */
    unsigned long long checksum; /* FNV-1a 64 of the header (checksum = 0) and the data */
} SerialHeader;

#define SERIALIZED_SIZE (sizeof(SerialHeader) + sizeof(ModelData))

static void tag_identity(char guid[GUID_CAPACITY], unsigned long long *size) {
    memset(guid, 0, GUID_CAPACITY);
    strncpy(guid, MODEL_GUID, GUID_CAPACITY - 1);
    *size = (unsigned long long)sizeof(ModelData);
}

static int same_identity(const char guid[GUID_CAPACITY], unsigned long long size) {
    char mine[GUID_CAPACITY];
    unsigned long long my_size;
    tag_identity(mine, &my_size);
    return memcmp(guid, mine, GUID_CAPACITY) == 0 && size == my_size;
}

static uint64_t fnv1a(uint64_t hash, const unsigned char *p, size_t n) {
    size_t k;
    for (k = 0; k < n; k++) hash = (hash ^ p[k]) * 0x100000001b3ull;
    return hash;
}

static uint64_t serial_checksum(const SerialHeader *header, const ModelData *d) {
    SerialHeader h = *header;
    h.checksum = 0;
    return fnv1a(fnv1a(0xcbf29ce484222325ull, (const unsigned char *)&h, sizeof h),
                 (const unsigned char *)d, sizeof *d);
}

static int valid_state_value(int state) {
    return state == Instantiated || state == InitializationMode || state == StepComplete ||
           state == StepFailed || state == Terminated || state == ErrorState;
}

/* NULL if saved is an FMU state of this FMU, else why not */
static const char *foreign_state(const SavedState *saved) {
    if (!saved) return "NULL";
    if (saved->magic != STATE_MAGIC) return "not an FMU state of a vatc FMU";
    if (!same_identity(saved->guid, saved->size))
        return "an FMU state of another FMU (GUID or size differs from " MODEL_GUID ")";
    return NULL;
}

#define CHECK_STATE(saved)                                                \
    {                                                                     \
        const char *why_ = foreign_state(saved);                          \
        if (why_) return fail(S, FN, "FMU state is %s", why_);            \
    }

/* the FMU state to write into: *FMUstate if given (it must be one of ours), else a new one;
   NULL after a logged error */
static SavedState *writable_state(ModelInstance *S, const char *FN, void **FMUstate) {
    SavedState *saved = (SavedState *)*FMUstate;
    const char *why;
    if (saved) {
        why = foreign_state(saved);
        if (why) {
            fail(S, FN, "*FMUstate is %s", why);
            return NULL;
        }
        return saved;
    }
    saved = (SavedState *)S->allocateMemory(1, sizeof(SavedState));
    if (!saved) {
        fail(S, FN, "out of memory");
        return NULL;
    }
    saved->magic = STATE_MAGIC;
    tag_identity(saved->guid, &saved->size);
    saved->owner = (Instance *)S;
    saved->prev = NULL;
    saved->next = saved->owner->states;
    if (saved->next) saved->next->prev = saved;
    saved->owner->states = saved;
    return saved;
}

/* out of its owner's list, then freed with the owner's allocator */
static void release_state(SavedState *saved) {
    Instance *owner = saved->owner;
    if (saved->prev) saved->prev->next = saved->next;
    else owner->states = saved->next;
    if (saved->next) saved->next->prev = saved->prev;
    saved->magic = 0;
    owner->S.freeMemory(saved);
}

static void free_states(ModelInstance *S) {
    while (((Instance *)S)->states) release_state(((Instance *)S)->states);
}

static int state_get(ModelInstance *S, const char *FN, void **FMUstate) {
    SavedState *saved;
    if (!FMUstate) return fail(S, FN, "NULL FMUstate pointer");
    saved = writable_state(S, FN, FMUstate);
    if (!saved) return STATUS_ERROR;
    saved->d = S->d;
    *FMUstate = saved;
    return STATUS_OK;
}

static int state_set(ModelInstance *S, const char *FN, const void *FMUstate) {
    const SavedState *saved = (const SavedState *)FMUstate;
    CHECK_STATE(saved)
    S->d = saved->d;
    return STATUS_OK;
}

static int state_free(ModelInstance *S, const char *FN, void **FMUstate) {
    SavedState *saved;
    if (!FMUstate) return fail(S, FN, "NULL FMUstate pointer");
    saved = (SavedState *)*FMUstate;
    if (!saved) return STATUS_OK;
    CHECK_STATE(saved)
    release_state(saved);
    *FMUstate = NULL;
    return STATUS_OK;
}

static int state_size(ModelInstance *S, const char *FN, const void *FMUstate, size_t *size) {
    CHECK_STATE((const SavedState *)FMUstate)
    if (!size) return fail(S, FN, "NULL size pointer");
    *size = SERIALIZED_SIZE;
    return STATUS_OK;
}

static int state_serialize(ModelInstance *S, const char *FN, const void *FMUstate,
                           unsigned char *out, size_t size) {
    const SavedState *saved = (const SavedState *)FMUstate;
    SerialHeader header;
    CHECK_STATE(saved)
    if (!out) return fail(S, FN, "NULL buffer");
    if (size < SERIALIZED_SIZE)
        return fail(S, FN, "buffer of %lu bytes is too small (%lu needed)", (unsigned long)size,
                    (unsigned long)SERIALIZED_SIZE);
    memset(&header, 0, sizeof header);
    memcpy(header.tag, "vatcFMU", 8);
    tag_identity(header.guid, &header.size);
    header.checksum = serial_checksum(&header, &saved->d);
    memcpy(out, &header, sizeof header);
    memcpy(out + sizeof header, &saved->d, sizeof(ModelData));
    return STATUS_OK;
}

static int state_deserialize(ModelInstance *S, const char *FN, const unsigned char *in,
                             size_t size, void **FMUstate) {
    SerialHeader header;
    ModelData d;
    SavedState *saved;
    if (!in || !FMUstate) return fail(S, FN, "NULL argument");
    if (size != SERIALIZED_SIZE)
        return fail(S, FN, "serialized state has %lu bytes, expected %lu", (unsigned long)size,
                    (unsigned long)SERIALIZED_SIZE);
    memcpy(&header, in, sizeof header);
    memcpy(&d, in + sizeof header, sizeof d);
    if (memcmp(header.tag, "vatcFMU", 8) != 0 || !same_identity(header.guid, header.size))
        return fail(S, FN, "serialized state does not belong to this FMU (GUID %s)", MODEL_GUID);
    if (header.checksum != serial_checksum(&header, &d))
        return fail(S, FN, "serialized state is corrupt (checksum mismatch)");
    if (!valid_state_value(d.state)) return fail(S, FN, "serialized state is corrupt");
    saved = writable_state(S, FN, FMUstate);
    if (!saved) return STATUS_ERROR;
    saved->d = d;
    *FMUstate = saved;
    return STATUS_OK;
}
