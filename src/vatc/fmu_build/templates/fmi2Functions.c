/* vatc FMU: the shared FMI 2.0 co-simulation layer (after fmi2Functions.c of the Modelica
   Reference-FMUs). Every call checks the instance, the state machine (FMI 2.0.4, 4.2.4)
   and its arguments; every error is logged through the logger callback and returns
   fmi2Error (the instance then enters the error state, as the standard says), never crashes.
   A step that cannot be done (too long for max_step, non-finite or absurd results) is
   fmi2Discard with the state left at the step's start.
   The model itself lives in model.c; variables are described by the generated config.h. */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "model.h"

static int calculate_outputs(ModelInstance *S, const char **why);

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

static void logMessage(ModelInstance *S, fmi2Status status, const char *category,
                       const char *format, ...) {
    char buffer[1024];
    va_list args;
    if (!S->logger || (status == fmi2OK && !S->loggingOn)) return;
    va_start(args, format);
    vsnprintf(buffer, sizeof buffer, format, args);
    va_end(args);
    S->logger(S->environment, S->instanceName, status, category, "%s", buffer);
}

/* an error: log it, enter the error state (FMI 2.0: only reset, free, get and the FMU-state
   functions are allowed afterwards) */
static fmi2Status fail(ModelInstance *S, const char *function, const char *format, ...) {
    char buffer[900];
    va_list args;
    va_start(args, format);
    vsnprintf(buffer, sizeof buffer, format, args);
    va_end(args);
    logMessage(S, fmi2Error, "logStatusError", "%s: %s", function, buffer);
    S->d.state = ErrorState;
    return fmi2Error;
}

/* the instance, or NULL; NULL (no instance to log to) makes the caller return fmi2Error */
#define BEGIN(function, mask)                                                            \
    ModelInstance *S = (ModelInstance *)c;                                               \
    static const char *const FN = #function;                                             \
    if (!S) return fmi2Error;                                                            \
    if (!(S->d.state & (mask)))                                                          \
        return fail(S, FN, "illegal call sequence: not allowed in state %s",            \
                    state_name(S->d.state));                                             \
    if (S->loggingOn) logMessage(S, fmi2OK, "logAll", "%s", FN);

#define CHECK_ARRAY(p, nvr)                                                               \
    if ((nvr) > 0 && (!(p) || !vr))                                                      \
        return fail(S, FN, "NULL array for %u values", (unsigned)(nvr));

/* ---- inquire ------------------------------------------------------------------------- */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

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

/* ---- creation and destruction -------------------------------------------------------- */
fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    ModelInstance *S;
    const char *why = NULL;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->allocateMemory || !functions->freeMemory) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error,
                              "logStatusError", "%s",
                              "fmi2Instantiate: allocateMemory and freeMemory are required");
        return NULL;
    }
    if (!instanceName || !*instanceName) why = "missing instance name";
    else if (fmuType != fmi2CoSimulation) why = "this FMU supports co-simulation only";
    else if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0)
        why = "GUID does not match modelDescription.xml (" MODEL_GUID ")";
    if (why) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error,
                              "logStatusError", "fmi2Instantiate: %s", why);
        return NULL;
    }
    S = (ModelInstance *)functions->allocateMemory(1, sizeof(ModelInstance));
    if (!S) return NULL;
    memset(S, 0, sizeof *S);
    S->instanceName = (char *)functions->allocateMemory(strlen(instanceName) + 1, 1);
    if (!S->instanceName) {
        functions->freeMemory(S);
        return NULL;
    }
    strcpy(S->instanceName, instanceName);
    S->logger = functions->logger;
    S->allocateMemory = functions->allocateMemory;
    S->freeMemory = functions->freeMemory;
    S->environment = functions->componentEnvironment;
    S->loggingOn = loggingOn ? 1 : 0;
    set_start_values(S);
    S->d.state = Instantiated;
    return S;
}

void fmi2FreeInstance(fmi2Component c) {
    ModelInstance *S = (ModelInstance *)c;
    fmi2CallbackFreeMemory release;
    if (!S) return;
    if (!(S->d.state & ALL_STATES_BUT_START)) {
        logMessage(S, fmi2Error, "logStatusError",
                   "fmi2FreeInstance: illegal call sequence: not allowed in state %s",
                   state_name(S->d.state));
        return;
    }
    release = S->freeMemory;
    S->d.state = StartAndEnd;
    release(S->instanceName);
    release(S);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    BEGIN(fmi2SetDebugLogging, ALL_STATES_BUT_START)
    if (nCategories > 0 && !categories) return fail(S, FN, "NULL categories");
    S->loggingOn = loggingOn ? 1 : 0;
    return fmi2OK;
}

/* ---- initialization, termination, reset ---------------------------------------------- */
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    BEGIN(fmi2SetupExperiment, Instantiated)
    (void)toleranceDefined;
    (void)tolerance;
    if (!isfinite(startTime)) return fail(S, FN, "startTime %g is not finite", startTime);
    if (stopTimeDefined && !(stopTime >= startTime))
        return fail(S, FN, "stopTime %g is before startTime %g", stopTime, startTime);
    S->d.time = startTime;
    S->d.stop_defined = stopTimeDefined ? 1 : 0;
    S->d.stop_time = stopTimeDefined ? stopTime : 0.0;
    S->d.dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    BEGIN(fmi2EnterInitializationMode, Instantiated)
    S->d.state = InitializationMode;
    S->d.dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    const char *why = NULL;
    BEGIN(fmi2ExitInitializationMode, InitializationMode)
    model_initial_state(S);
    if (calculate_outputs(S, &why) != 0) return fail(S, FN, "%s", why);
    S->d.dirty = 0;
    S->d.state = StepComplete;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    BEGIN(fmi2Terminate, StepComplete | StepFailed)
    S->d.state = Terminated;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    BEGIN(fmi2Reset, ALL_STATES_BUT_START)
    set_start_values(S);
    S->d.state = Instantiated;
    return fmi2OK;
}

/* ---- getting and setting values ------------------------------------------------------ */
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

static fmi2Status refresh(ModelInstance *S, const char *FN) {
    const char *why = NULL;
    if (!S->d.dirty) return fmi2OK;
    if (S->d.state & (Instantiated | InitializationMode)) model_initial_state(S);
    if (calculate_outputs(S, &why) != 0) return fail(S, FN, "%s", why);
    S->d.dirty = 0;
    return fmi2OK;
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

/* the config.h tables of one fmi2Get/Set type */
typedef struct {
    const char *type;
    size_t n;
    const char *const *names;
    const unsigned char *causality;
} VariableTable;

static const VariableTable Real_VARIABLES = {"Real", N_REAL, REAL_NAMES, REAL_CAUSALITY};
static const VariableTable Integer_VARIABLES = {"Integer", N_INTEGER, INTEGER_NAMES,
                                                INTEGER_CAUSALITY};
static const VariableTable Boolean_VARIABLES = {"Boolean", N_BOOLEAN, BOOLEAN_NAMES,
                                                BOOLEAN_CAUSALITY};

/* vr must name a variable of T; to be set (set = 1), one that may be set in this state */
static fmi2Status check_reference(ModelInstance *S, const char *FN, const VariableTable *T,
                                  fmi2ValueReference vr, int set) {
    if (vr >= T->n) return fail(S, FN, "unknown %s value reference %u", T->type, vr);
    if (set && !settable(S, T->causality[vr]))
        return fail(S, FN, "%s (vr %u) is %s and cannot be set in state %s", T->names[vr], vr,
                    causality_name(T->causality[vr]), state_name(S->d.state));
    return fmi2OK;
}

/* the values each type refuses: non-finite Reals, Reals and Integers outside [min, max]
   (the physical bounds of modelDescription.xml) */
static fmi2Status check_Real(ModelInstance *S, const char *FN, fmi2ValueReference vr,
                             fmi2Real value) {
    if (!isfinite(value))
        return fail(S, FN, "%s (vr %u): value %g is not finite", REAL_NAMES[vr], vr, value);
    if (value < REAL_MIN[vr] || value > REAL_MAX[vr])
        return fail(S, FN, "%s (vr %u): value %.17g is outside [%g, %g]", REAL_NAMES[vr], vr,
                    value, REAL_MIN[vr], REAL_MAX[vr]);
    return fmi2OK;
}

static fmi2Status check_Integer(ModelInstance *S, const char *FN, fmi2ValueReference vr,
                                fmi2Integer value) {
    if (value < INTEGER_MIN[vr] || value > INTEGER_MAX[vr])
        return fail(S, FN, "%s (vr %u): value %d is outside [%d, %d]", INTEGER_NAMES[vr], vr,
                    (int)value, INTEGER_MIN[vr], INTEGER_MAX[vr]);
    return fmi2OK;
}

static fmi2Status check_Boolean(ModelInstance *S, const char *FN, fmi2ValueReference vr,
                                fmi2Boolean value) {
    (void)S, (void)FN, (void)vr, (void)value; /* any value is true or false */
    return fmi2OK;
}

#define AS_IS(x) (x)
#define AS_BOOLEAN(x) ((x) ? fmi2True : fmi2False)

/* The body of fmi2Get<T>: every reference is checked before anything is copied; outputs are
   computed lazily, once per change of inputs or state (field: the ModelData array of T). */
#define GET_VARIABLES(T, field, convert)                                                 \
    size_t k;                                                                            \
    int outputs = 0;                                                                     \
    BEGIN(fmi2Get##T, MASK_GET)                                                          \
    CHECK_ARRAY(value, nvr)                                                              \
    for (k = 0; k < nvr; k++) {                                                          \
        if (check_reference(S, FN, &T##_VARIABLES, vr[k], 0) != fmi2OK) return fmi2Error; \
        outputs |= T##_VARIABLES.causality[vr[k]] == CAUS_OUTPUT;                        \
    }                                                                                    \
    if (outputs && !(S->d.state & ErrorState) && refresh(S, FN) != fmi2OK) return fmi2Error; \
    for (k = 0; k < nvr; k++) value[k] = convert(S->d.field[vr[k]]);                     \
    return fmi2OK;

/* The body of fmi2Set<T>: every reference and value is checked, in order, before anything
   is copied. */
#define SET_VARIABLES(T, field, convert)                                                 \
    size_t k;                                                                            \
    BEGIN(fmi2Set##T, MASK_SET)                                                          \
    CHECK_ARRAY(value, nvr)                                                              \
    for (k = 0; k < nvr; k++) {                                                          \
        if (check_reference(S, FN, &T##_VARIABLES, vr[k], 1) != fmi2OK) return fmi2Error; \
        if (check_##T(S, FN, vr[k], value[k]) != fmi2OK) return fmi2Error;               \
    }                                                                                    \
    for (k = 0; k < nvr; k++) S->d.field[vr[k]] = convert(value[k]);                     \
    S->d.dirty = 1;                                                                      \
    return fmi2OK;

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    GET_VARIABLES(Real, r, AS_IS)
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    SET_VARIABLES(Real, r, AS_IS)
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    GET_VARIABLES(Integer, i, AS_IS)
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    SET_VARIABLES(Integer, i, AS_IS)
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    GET_VARIABLES(Boolean, b, AS_BOOLEAN)
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    SET_VARIABLES(Boolean, b, AS_BOOLEAN)
}

/* there are no String variables: any reference is unknown */
static fmi2Status no_strings(ModelInstance *S, const char *FN, const fmi2ValueReference vr[],
                             size_t nvr) {
    if (nvr > 0)
        return fail(S, FN, "unknown String value reference %u (no String variables)", vr[0]);
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    BEGIN(fmi2GetString, MASK_GET)
    CHECK_ARRAY(value, nvr)
    return no_strings(S, FN, vr, nvr);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    BEGIN(fmi2SetString, MASK_SET)
    CHECK_ARRAY(value, nvr)
    return no_strings(S, FN, vr, nvr);
}

/* ---- FMU state: the ModelData block, tagged with the FMU's identity ------------------------
   An FMU state starts with its marker, the GUID and the size of its ModelData: a state of
   another FMU (another GUID, or another model of the same layout) is refused before its
   data is read. A serialized state also carries a checksum of the whole byte string. */
#define STATE_MAGIC 0x56415443u /* "VATC" */
#define GUID_CAPACITY 40
typedef struct {
    unsigned magic;
    char guid[GUID_CAPACITY]; /* MODEL_GUID */
    unsigned long long size;  /* sizeof(ModelData) */
    ModelData d;
} SavedState;

typedef struct {
    char tag[8];              /* "vatcFMU\0" */
    char guid[GUID_CAPACITY]; /* MODEL_GUID */
    unsigned long long size;  /* sizeof(ModelData) */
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
    if (!saved) return "NULL FMU state";
    if (saved->magic != STATE_MAGIC) return "not an FMU state of a vatc FMU";
    if (!same_identity(saved->guid, saved->size))
        return "an FMU state of another FMU (GUID or size differs from " MODEL_GUID ")";
    return NULL;
}

/* the FMU state to write into: *FMUstate if given (it must be one of ours), else a new one;
   NULL after a logged error */
static SavedState *writable_state(ModelInstance *S, const char *FN, fmi2FMUstate *FMUstate) {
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
    return saved;
}

#define CHECK_STATE(saved)                                                \
    {                                                                     \
        const char *why_ = foreign_state(saved);                          \
        if (why_) return fail(S, FN, "FMUstate is %s", why_);             \
    }

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    SavedState *saved;
    BEGIN(fmi2GetFMUstate, ALL_STATES_BUT_START)
    if (!FMUstate) return fail(S, FN, "NULL FMUstate pointer");
    saved = writable_state(S, FN, FMUstate);
    if (!saved) return fmi2Error;
    saved->d = S->d;
    *FMUstate = saved;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    const SavedState *saved = (const SavedState *)FMUstate;
    BEGIN(fmi2SetFMUstate, ALL_STATES_BUT_START)
    CHECK_STATE(saved)
    S->d = saved->d;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    SavedState *saved;
    BEGIN(fmi2FreeFMUstate, ALL_STATES_BUT_START)
    if (!FMUstate) return fail(S, FN, "NULL FMUstate pointer");
    saved = (SavedState *)*FMUstate;
    if (!saved) return fmi2OK;
    CHECK_STATE(saved)
    saved->magic = 0;
    S->freeMemory(saved);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    const SavedState *saved = (const SavedState *)FMUstate;
    BEGIN(fmi2SerializedFMUstateSize, ALL_STATES_BUT_START)
    CHECK_STATE(saved)
    if (!size) return fail(S, FN, "NULL size pointer");
    *size = SERIALIZED_SIZE;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size) {
    const SavedState *saved = (const SavedState *)FMUstate;
    SerialHeader header;
    BEGIN(fmi2SerializeFMUstate, ALL_STATES_BUT_START)
    CHECK_STATE(saved)
    if (!serializedState) return fail(S, FN, "NULL buffer");
    if (size < SERIALIZED_SIZE)
        return fail(S, FN, "buffer of %lu bytes is too small (%lu needed)", (unsigned long)size,
                    (unsigned long)SERIALIZED_SIZE);
    memset(&header, 0, sizeof header);
    memcpy(header.tag, "vatcFMU", 8);
    tag_identity(header.guid, &header.size);
    header.checksum = serial_checksum(&header, &saved->d);
    memcpy(serializedState, &header, sizeof header);
    memcpy(serializedState + sizeof header, &saved->d, sizeof(ModelData));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate) {
    SerialHeader header;
    ModelData d;
    SavedState *saved;
    BEGIN(fmi2DeSerializeFMUstate, ALL_STATES_BUT_START)
    if (!serializedState || !FMUstate) return fail(S, FN, "NULL argument");
    if (size != SERIALIZED_SIZE)
        return fail(S, FN, "serialized state has %lu bytes, expected %lu", (unsigned long)size,
                    (unsigned long)SERIALIZED_SIZE);
    memcpy(&header, serializedState, sizeof header);
    memcpy(&d, serializedState + sizeof header, sizeof d);
    if (memcmp(header.tag, "vatcFMU", 8) != 0 || !same_identity(header.guid, header.size))
        return fail(S, FN, "serialized state does not belong to this FMU (GUID %s)", MODEL_GUID);
    if (header.checksum != serial_checksum(&header, &d))
        return fail(S, FN, "serialized state is corrupt (checksum mismatch)");
    if (!valid_state_value(d.state)) return fail(S, FN, "serialized state is corrupt");
    saved = writable_state(S, FN, FMUstate);
    if (!saved) return fmi2Error;
    saved->d = d;
    *FMUstate = saved;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    BEGIN(fmi2GetDirectionalDerivative, MASK_GET)
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown;
    (void)dvUnknown;
    return fail(S, FN, "not provided (providesDirectionalDerivative = false)");
}

/* ---- co-simulation ------------------------------------------------------------------- */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    BEGIN(fmi2SetRealInputDerivatives, MASK_SET)
    (void)vr, (void)nvr, (void)order, (void)value;
    return fail(S, FN, "not supported (canInterpolateInputs = false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    BEGIN(fmi2GetRealOutputDerivatives, StepComplete | StepFailed | Terminated | ErrorState)
    (void)vr, (void)nvr, (void)order, (void)value;
    return fail(S, FN, "not supported (maxOutputDerivativeOrder = 0)");
}

/* the RK4 steps of a communication step h: max(n_substeps, ceil(h / max_step)); 0 if more
   than MAX_SUBSTEPS would be needed (the step is then discarded) */
static int substeps(const ModelInstance *S, double h) {
    const double needed = ceil(h / S->d.r[VR_max_step] * (1.0 - 1e-12));
    const int least = S->d.i[VR_n_substeps];
    if (!(needed <= (double)INTEGER_MAX[VR_n_substeps])) return 0;
    return (int)needed > least ? (int)needed : least;
}

static fmi2Status discard(ModelInstance *S, const char *FN, double t, double h, const char *why) {
    /* the state stays at t (nothing committed); the master may read it and terminate */
    logMessage(S, fmi2Discard, "logStatusDiscard", "%s: step from t = %.17g by %g: %s", FN, t,
               h, why);
    S->d.state = StepFailed;
    return fmi2Discard;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    const char *why = NULL;
    const double t = currentCommunicationPoint, h = communicationStepSize;
    int n;
    BEGIN(fmi2DoStep, StepComplete)
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!(h > 0.0) || !isfinite(h))
        return fail(S, FN, "communicationStepSize = %g: must be positive and finite", h);
    if (!isfinite(t) || fabs(t - S->d.time) > 1e-9 * fmax(1.0, fabs(t)))
        return fail(S, FN, "currentCommunicationPoint = %.17g differs from the FMU time %.17g",
                    t, S->d.time);
    if (S->d.stop_defined && t + h > S->d.stop_time + 1e-9 * fmax(1.0, fabs(S->d.stop_time)))
        return fail(S, FN, "step from t = %.17g by %g passes stopTime = %.17g", t, h,
                    S->d.stop_time);
    n = substeps(S, h);
    if (n == 0) {
        snprintf(S->why, sizeof S->why,
                 "a step of %g s needs more than %d RK4 steps of max_step = %g s", h,
                 INTEGER_MAX[VR_n_substeps], S->d.r[VR_max_step]);
        return discard(S, FN, t, h, S->why);
    }
    {
        ModelData before = S->d; /* restored if the step fails */
        if (model_do_step(S, t, h, n, &why) != 0) {
            S->d = before;
            return discard(S, FN, t, h, why);
        }
        /* the state outputs (theta_hat, q, dq) are new; the others are computed when read */
        if (check_outputs(S, &why) != 0) {
            S->d = before;
            return discard(S, FN, t, h, why);
        }
        S->d.time = t + h;
        S->d.dirty = 1;
    }
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    BEGIN(fmi2CancelStep, 0)
    return fmi2Error; /* unreachable: no asynchronous steps, so no state allows it */
}

/* a status kind this FMU does not provide: fmi2Discard, the instance stays usable (FMI 2.0,
   4.2.3: the status functions may answer fmi2Discard) */
static fmi2Status unavailable(ModelInstance *S, const char *FN, int kind, const char *type) {
    logMessage(S, fmi2Discard, "logStatusDiscard",
               "%s: status kind %d is not provided as a %s status (no asynchronous steps)", FN,
               kind, type);
    return fmi2Discard;
}

#define STATUS_STATES (StepComplete | StepFailed | Terminated)

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    BEGIN(fmi2GetStatus, STATUS_STATES)
    if (!value) return fail(S, FN, "NULL value");
    return unavailable(S, FN, (int)s, "fmi2Status");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    BEGIN(fmi2GetRealStatus, STATUS_STATES)
    if (!value) return fail(S, FN, "NULL value");
    if (s != fmi2LastSuccessfulTime) return unavailable(S, FN, (int)s, "Real");
    *value = S->d.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    BEGIN(fmi2GetIntegerStatus, STATUS_STATES)
    if (!value) return fail(S, FN, "NULL value");
    return unavailable(S, FN, (int)s, "Integer");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    BEGIN(fmi2GetBooleanStatus, STATUS_STATES)
    if (!value) return fail(S, FN, "NULL value");
    if (s != fmi2Terminated) return unavailable(S, FN, (int)s, "Boolean");
    *value = fmi2False; /* the FMU never asks to end the simulation */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    BEGIN(fmi2GetStringStatus, STATUS_STATES)
    if (!value) return fail(S, FN, "NULL value");
    return unavailable(S, FN, (int)s, "String");
}

/* ---- model exchange: not supported; exported so that every importer finds the symbols -- */
#define ME_ONLY(function)                                                                 \
    BEGIN(function, ALL_STATES_BUT_START)                                                \
    return fail(S, FN, "this FMU supports co-simulation only");

fmi2Status fmi2EnterEventMode(fmi2Component c) { ME_ONLY(fmi2EnterEventMode) }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo) {
    (void)eventInfo;
    ME_ONLY(fmi2NewDiscreteStates)
}
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { ME_ONLY(fmi2EnterContinuousTimeMode) }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c,
                                       fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint, (void)enterEventMode, (void)terminateSimulation;
    ME_ONLY(fmi2CompletedIntegratorStep)
}
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    (void)time;
    ME_ONLY(fmi2SetTime)
}
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    (void)x, (void)nx;
    ME_ONLY(fmi2SetContinuousStates)
}
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    (void)derivatives, (void)nx;
    ME_ONLY(fmi2GetDerivatives)
}
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    (void)eventIndicators, (void)ni;
    ME_ONLY(fmi2GetEventIndicators)
}
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    (void)x, (void)nx;
    ME_ONLY(fmi2GetContinuousStates)
}
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    (void)x_nominal, (void)nx;
    ME_ONLY(fmi2GetNominalsOfContinuousStates)
}
