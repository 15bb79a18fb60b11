/* vatc FMU: the FMI 3.0 co-simulation layer (after fmi3Functions.c of the Modelica
   Reference-FMUs), over the shared fmuCommon.c, with the same discipline as the FMI 2.0
   layer: every call checks the instance, the state machine (FMI 3.0, 4.2: no event mode, so
   Initialization Mode leads to Step Mode) and its arguments; every error is logged and
   returns fmi3Error; a step that cannot be done is fmi3Discard with the state left at the
   step's start and the instance in Step Mode (fmi3Discard: "the FMU is in the same state as
   before the call"), so the importer may retry with a smaller step. An FMI 3.0 value
   reference names a whole variable (an array where the block fits one): the generated
   FMI3_* tables of config.h map it to its elements. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmuCommon.c"

/* FMI 3.0 (fmi3Status): an error is logged whatever the logging settings; a discard or a
   warning "respecting the current logging settings", so only with loggingOn */
static void log_fmi3(ModelInstance *S, int status, const char *category, const char *message) {
    fmi3LogMessageCallback logger = (fmi3LogMessageCallback)S->logger;
    if (status < STATUS_ERROR && !S->loggingOn) return;
    if (logger) logger(S->environment, (fmi3Status)status, category, message);
}

static void *allocate3(size_t n, size_t size) { return calloc(n, size); }
static void release3(void *p) { free(p); }

/* ---- inquire, logging, creation ------------------------------------------------------- */
const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    BEGIN(fmi3SetDebugLogging, ALL_STATES_BUT_START)
    if (nCategories > 0 && !categories) return fail(S, FN, "NULL categories");
    S->loggingOn = loggingOn ? 1 : 0;
    return fmi3OK;
}

static void refuse_instance(fmi3InstanceEnvironment env, fmi3LogMessageCallback logger,
                            const char *function, const char *why) {
    char buffer[600];
    if (!logger) return;
    snprintf(buffer, sizeof buffer, "%s: %s", function, why);
    logger(env, fmi3Error, "logStatusError", buffer);
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    ModelInstance *S;
    const char *why = NULL;
    (void)resourcePath, (void)visible, (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables, (void)intermediateUpdate;
    if (eventModeUsed) { /* FMI 3.0: true "only if hasEventMode", which is not declared */
        refuse_instance(instanceEnvironment, logMessage, "fmi3InstantiateCoSimulation",
                        "eventModeUsed = true, but this FMU has no event mode (hasEventMode "
                        "is not declared)");
        return NULL;
    }
    if (nRequiredIntermediateVariables > 0) {
        refuse_instance(instanceEnvironment, logMessage, "fmi3InstantiateCoSimulation",
                        "no intermediate variables are provided");
        return NULL;
    }
    S = new_instance(instanceName, instantiationToken, allocate3, release3, &why);
    if (!S) {
        refuse_instance(instanceEnvironment, logMessage, "fmi3InstantiateCoSimulation", why);
        return NULL;
    }
    S->log = log_fmi3;
    S->logger = (AnyFunction)logMessage;
    S->environment = instanceEnvironment;
    S->loggingOn = loggingOn ? 1 : 0;
    return S;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName,
                                          fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible;
    (void)loggingOn;
    refuse_instance(instanceEnvironment, logMessage, "fmi3InstantiateModelExchange",
                    "this FMU supports co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible;
    (void)loggingOn, (void)clockUpdate, (void)lockPreemption, (void)unlockPreemption;
    refuse_instance(instanceEnvironment, logMessage, "fmi3InstantiateScheduledExecution",
                    "this FMU supports co-simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance c) { free_instance((ModelInstance *)c, "fmi3FreeInstance"); }

/* ---- initialization, termination, reset ------------------------------------------------ */
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    BEGIN(fmi3EnterInitializationMode, Instantiated)
    (void)toleranceDefined, (void)tolerance;
    if (setup_experiment(S, FN, startTime, stopTimeDefined, stopTime) != STATUS_OK)
        return fmi3Error;
    S->d.state = InitializationMode;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    BEGIN(fmi3ExitInitializationMode, InitializationMode)
    return (fmi3Status)exit_initialization(S, FN); /* to Step Mode: no event mode */
}

fmi3Status fmi3Terminate(fmi3Instance c) {
    BEGIN(fmi3Terminate, StepComplete | StepFailed)
    S->d.state = Terminated;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance c) {
    BEGIN(fmi3Reset, ALL_STATES_BUT_START)
    set_start_values(S);
    S->d.state = Instantiated;
    return fmi3OK;
}

/* ---- getting and setting values --------------------------------------------------------- */
/* the values of valueReferences[] of kind `kind` (KIND_TIME too when getting Float64) are
   nValues elements: check each reference (and, to set, that it may be set) */
static int check_references3(ModelInstance *S, const char *FN, const fmi3ValueReference vr[],
                             size_t nvr, size_t nValues, int kind, const char *type, int set,
                             int *outputs) {
    size_t k, total = 0;
    for (k = 0; k < nvr; k++) {
        const fmi3ValueReference r = vr[k];
        int got;
        if (r >= FMI3_N_VARIABLES) return fail(S, FN, "unknown value reference %u", r);
        got = FMI3_KIND[r];
        if (got == KIND_TIME && kind == KIND_FLOAT64 && !set) {
            total += 1;
            continue;
        }
        if (got == KIND_TIME) return fail(S, FN, "time (vr %u) cannot be set", r);
        if (got != kind) return fail(S, FN, "value reference %u is not a %s variable", r, type);
        if (set) {
            const VariableTable *T = kind == KIND_FLOAT64   ? &REAL_TABLE
                                     : kind == KIND_BOOLEAN ? &BOOLEAN_TABLE
                                                            : &INTEGER_TABLE;
            if (check_settable(S, FN, T, FMI3_FIRST[r], r) != STATUS_OK) return STATUS_ERROR;
        } else if (outputs) {
            const unsigned char *caus = kind == KIND_FLOAT64   ? REAL_CAUSALITY
                                        : kind == KIND_BOOLEAN ? BOOLEAN_CAUSALITY
                                                               : INTEGER_CAUSALITY;
            *outputs |= caus[FMI3_FIRST[r]] == CAUS_OUTPUT;
        }
        total += FMI3_SIZE[r];
    }
    if (total != nValues)
        return fail(S, FN, "nValues = %lu, but the %lu value references have %lu elements",
                    (unsigned long)nValues, (unsigned long)nvr, (unsigned long)total);
    return STATUS_OK;
}

#define AS_IS(x) (x)
#define AS_BOOLEAN(x) ((x) ? true : false)

/* FMI 3.0 (2.3, Instantiated): fmi3Get{VariableType} is allowed from Instantiated on ("returns
   the current start values"), unlike FMI 2.0's getters; Terminated is entered after an error */
#define MASK_GET3 (Instantiated | MASK_GET)

/* The body of fmi3Get<T>: every reference is checked before anything is copied; outputs are
   computed lazily, once per change of inputs or state. */
#define GET3(T, KIND, field, convert)                                                     \
    size_t k, j, m = 0;                                                                   \
    int outputs = 0;                                                                      \
    BEGIN(fmi3Get##T, MASK_GET3)                                                          \
    if ((nValueReferences > 0 && !valueReferences) || (nValues > 0 && !values))           \
        return fail(S, FN, "NULL array");                                                \
    if (check_references3(S, FN, valueReferences, nValueReferences, nValues, KIND, #T, 0, \
                          &outputs) != STATUS_OK)                                         \
        return fmi3Error;                                                                 \
    if (outputs && refresh(S, FN) != STATUS_OK) return fmi3Error;                         \
    for (k = 0; k < nValueReferences; k++) {                                              \
        const fmi3ValueReference r = valueReferences[k];                                  \
        if (FMI3_KIND[r] == KIND_TIME) {                                                  \
            values[m++] = (fmi3##T)S->d.time;                                             \
            continue;                                                                     \
        }                                                                                 \
        for (j = 0; j < FMI3_SIZE[r]; j++) values[m++] = convert(S->d.field[FMI3_FIRST[r] + j]); \
    }                                                                                     \
    return fmi3OK;

/* The body of fmi3Set<T>: every reference and value is checked, in order, before anything
   is copied. */
#define SET3(T, KIND, field, check)                                                       \
    size_t k, j, m = 0;                                                                   \
    BEGIN(fmi3Set##T, MASK_SET)                                                           \
    if ((nValueReferences > 0 && !valueReferences) || (nValues > 0 && !values))           \
        return fail(S, FN, "NULL array");                                                \
    if (check_references3(S, FN, valueReferences, nValueReferences, nValues, KIND, #T, 1, \
                          NULL) != STATUS_OK)                                             \
        return fmi3Error;                                                                 \
    for (k = 0; k < nValueReferences; k++)                                                \
        for (j = 0; j < FMI3_SIZE[valueReferences[k]]; j++, m++)                          \
            if (check(S, FN, FMI3_FIRST[valueReferences[k]] + j, values[m]) != STATUS_OK) \
                return fmi3Error;                                                         \
    for (k = 0, m = 0; k < nValueReferences; k++)                                         \
        for (j = 0; j < FMI3_SIZE[valueReferences[k]]; j++)                               \
            S->d.field[FMI3_FIRST[valueReferences[k]] + j] = values[m++];                  \
    S->d.dirty = 1;                                                                       \
    return fmi3OK;

static int any_boolean(ModelInstance *S, const char *FN, size_t k, fmi3Boolean value) {
    (void)S, (void)FN, (void)k, (void)value; /* any value is true or false */
    return STATUS_OK;
}
static int check_int(ModelInstance *S, const char *FN, size_t k, long long value) {
    return check_integer(S, FN, k, value);
}

#define VALUE_ARGS(T)                                                                     \
    fmi3Instance c, const fmi3ValueReference valueReferences[], size_t nValueReferences,  \
        T values[], size_t nValues

fmi3Status fmi3GetFloat64(VALUE_ARGS(fmi3Float64)) { GET3(Float64, KIND_FLOAT64, r, AS_IS) }
fmi3Status fmi3GetInt32(VALUE_ARGS(fmi3Int32)) { GET3(Int32, KIND_INT32, i, AS_IS) }
fmi3Status fmi3GetInt64(VALUE_ARGS(fmi3Int64)) { GET3(Int64, KIND_ENUMERATION, i, AS_IS) }
fmi3Status fmi3GetBoolean(VALUE_ARGS(fmi3Boolean)) { GET3(Boolean, KIND_BOOLEAN, b, AS_BOOLEAN) }
fmi3Status fmi3SetFloat64(VALUE_ARGS(const fmi3Float64)) {
    SET3(Float64, KIND_FLOAT64, r, check_real)
}
fmi3Status fmi3SetInt32(VALUE_ARGS(const fmi3Int32)) { SET3(Int32, KIND_INT32, i, check_int) }
fmi3Status fmi3SetInt64(VALUE_ARGS(const fmi3Int64)) {
    SET3(Int64, KIND_ENUMERATION, i, check_int)
}
fmi3Status fmi3SetBoolean(VALUE_ARGS(const fmi3Boolean)) {
    SET3(Boolean, KIND_BOOLEAN, b, any_boolean)
}

/* the types this FMU has no variables of: any reference is unknown */
static int none_of(ModelInstance *S, const char *FN, const fmi3ValueReference vr[], size_t nvr,
                   const char *type) {
    if (nvr > 0)
        return fail(S, FN, "unknown value reference %u (no %s variables)", vr ? vr[0] : 0, type);
    return STATUS_OK;
}

#define NO_VARIABLES(T, mask)                                                              \
    BEGIN(fmi3##T, mask)                                                                   \
    (void)values, (void)nValues;                                                           \
    return (fmi3Status)none_of(S, FN, valueReferences, nValueReferences, #T);

fmi3Status fmi3GetFloat32(VALUE_ARGS(fmi3Float32)) { NO_VARIABLES(GetFloat32, MASK_GET3) }
fmi3Status fmi3GetInt8(VALUE_ARGS(fmi3Int8)) { NO_VARIABLES(GetInt8, MASK_GET3) }
fmi3Status fmi3GetUInt8(VALUE_ARGS(fmi3UInt8)) { NO_VARIABLES(GetUInt8, MASK_GET3) }
fmi3Status fmi3GetInt16(VALUE_ARGS(fmi3Int16)) { NO_VARIABLES(GetInt16, MASK_GET3) }
fmi3Status fmi3GetUInt16(VALUE_ARGS(fmi3UInt16)) { NO_VARIABLES(GetUInt16, MASK_GET3) }
fmi3Status fmi3GetUInt32(VALUE_ARGS(fmi3UInt32)) { NO_VARIABLES(GetUInt32, MASK_GET3) }
fmi3Status fmi3GetUInt64(VALUE_ARGS(fmi3UInt64)) { NO_VARIABLES(GetUInt64, MASK_GET3) }
fmi3Status fmi3GetString(VALUE_ARGS(fmi3String)) { NO_VARIABLES(GetString, MASK_GET3) }
fmi3Status fmi3SetFloat32(VALUE_ARGS(const fmi3Float32)) { NO_VARIABLES(SetFloat32, MASK_SET) }
fmi3Status fmi3SetInt8(VALUE_ARGS(const fmi3Int8)) { NO_VARIABLES(SetInt8, MASK_SET) }
fmi3Status fmi3SetUInt8(VALUE_ARGS(const fmi3UInt8)) { NO_VARIABLES(SetUInt8, MASK_SET) }
fmi3Status fmi3SetInt16(VALUE_ARGS(const fmi3Int16)) { NO_VARIABLES(SetInt16, MASK_SET) }
fmi3Status fmi3SetUInt16(VALUE_ARGS(const fmi3UInt16)) { NO_VARIABLES(SetUInt16, MASK_SET) }
fmi3Status fmi3SetUInt32(VALUE_ARGS(const fmi3UInt32)) { NO_VARIABLES(SetUInt32, MASK_SET) }
fmi3Status fmi3SetUInt64(VALUE_ARGS(const fmi3UInt64)) { NO_VARIABLES(SetUInt64, MASK_SET) }
fmi3Status fmi3SetString(VALUE_ARGS(const fmi3String)) { NO_VARIABLES(SetString, MASK_SET) }

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[],
                         size_t nValues) {
    (void)valueSizes;
    NO_VARIABLES(GetBinary, MASK_GET3)
}

fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    (void)valueSizes;
    NO_VARIABLES(SetBinary, MASK_SET)
}

/* ---- FMU state (fmuCommon.c) ------------------------------------------------------------ */
fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *FMUState) {
    BEGIN(fmi3GetFMUState, ALL_STATES_BUT_START)
    return (fmi3Status)state_get(S, FN, FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState FMUState) {
    BEGIN(fmi3SetFMUState, ALL_STATES_BUT_START)
    return (fmi3Status)state_set(S, FN, FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *FMUState) {
    BEGIN(fmi3FreeFMUState, ALL_STATES_BUT_START)
    return (fmi3Status)state_free(S, FN, FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState FMUState, size_t *size) {
    BEGIN(fmi3SerializedFMUStateSize, ALL_STATES_BUT_START)
    return (fmi3Status)state_size(S, FN, FMUState, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size) {
    BEGIN(fmi3SerializeFMUState, ALL_STATES_BUT_START)
    return (fmi3Status)state_serialize(S, FN, FMUState, serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState) {
    BEGIN(fmi3DeserializeFMUState, ALL_STATES_BUT_START)
    return (fmi3Status)state_deserialize(S, FN, serializedState, size, FMUState);
}

/* ---- co-simulation ---------------------------------------------------------------------- */
fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    int status;
    BEGIN(fmi3DoStep, StepComplete)
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return fail(S, FN, "NULL output argument");
    status = do_step(S, FN, currentCommunicationPoint, communicationStepSize);
    *eventHandlingNeeded = false;
    *terminateSimulation = false;
    *earlyReturn = false;
    *lastSuccessfulTime = S->d.time;
    return (fmi3Status)status;
}

/* ---- what this FMU does not provide: fmi3Error with a message, as every misuse ----------- */
#define NOT_PROVIDED(function, mask, what)                                                 \
    BEGIN(function, mask)                                                                  \
    return (fmi3Status)fail(S, FN, "not provided (%s)", what);

#define UNUSED2(a, b) (void)(a), (void)(b)
#define UNUSED4(a, b, c_, d) UNUSED2(a, b), UNUSED2(c_, d)

fmi3Status fmi3EnterEventMode(fmi3Instance c) {
    NOT_PROVIDED(fmi3EnterEventMode, ALL_STATES_BUT_START, "no event mode")
}
fmi3Status fmi3EnterStepMode(fmi3Instance c) {
    NOT_PROVIDED(fmi3EnterStepMode, ALL_STATES_BUT_START, "no event mode")
}
fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) {
    NOT_PROVIDED(fmi3EnterConfigurationMode, ALL_STATES_BUT_START, "no structural parameters")
}
fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) {
    NOT_PROVIDED(fmi3ExitConfigurationMode, ALL_STATES_BUT_START, "no structural parameters")
}
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) {
    NOT_PROVIDED(fmi3EvaluateDiscreteStates, ALL_STATES_BUT_START, "no event mode")
}
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *a, fmi3Boolean *b,
                                    fmi3Boolean *c2, fmi3Boolean *d, fmi3Boolean *e,
                                    fmi3Float64 *f) {
    UNUSED4(a, b, c2, d), UNUSED2(e, f);
    NOT_PROVIDED(fmi3UpdateDiscreteStates, ALL_STATES_BUT_START, "no event mode")
}
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference vr,
                                               size_t *n) {
    UNUSED2(vr, n);
    NOT_PROVIDED(fmi3GetNumberOfVariableDependencies, ALL_STATES_BUT_START,
                 "no per-element dependencies")
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent,
                                       size_t a[], fmi3ValueReference b[], size_t d[],
                                       fmi3DependencyKind e[], size_t n) {
    UNUSED4(dependent, a, b, d), UNUSED2(e, n);
    NOT_PROVIDED(fmi3GetVariableDependencies, ALL_STATES_BUT_START,
                 "no per-element dependencies")
}
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference u[], size_t nu,
                                        const fmi3ValueReference k[], size_t nk,
                                        const fmi3Float64 seed[], size_t ns,
                                        fmi3Float64 sens[], size_t nsens) {
    UNUSED4(u, nu, k, nk), UNUSED4(seed, ns, sens, nsens);
    NOT_PROVIDED(fmi3GetDirectionalDerivative, MASK_GET, "providesDirectionalDerivatives")
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference u[], size_t nu,
                                    const fmi3ValueReference k[], size_t nk,
                                    const fmi3Float64 seed[], size_t ns, fmi3Float64 sens[],
                                    size_t nsens) {
    UNUSED4(u, nu, k, nk), UNUSED4(seed, ns, sens, nsens);
    NOT_PROVIDED(fmi3GetAdjointDerivative, MASK_GET, "providesAdjointDerivatives")
}
fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    UNUSED4(vr, nvr, orders, values), (void)nValues;
    NOT_PROVIDED(fmi3GetOutputDerivatives, MASK_GET, "maxOutputDerivativeOrder = 0")
}
fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[]) {
    UNUSED2(vr, nvr), (void)values;
    NOT_PROVIDED(fmi3GetClock, ALL_STATES_BUT_START, "no clocks")
}
fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[]) {
    UNUSED2(vr, nvr), (void)values;
    NOT_PROVIDED(fmi3SetClock, ALL_STATES_BUT_START, "no clocks")
}
fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 a[], fmi3IntervalQualifier q[]) {
    UNUSED4(vr, nvr, a, q);
    NOT_PROVIDED(fmi3GetIntervalDecimal, ALL_STATES_BUT_START, "no clocks")
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                   fmi3UInt64 a[], fmi3UInt64 b[], fmi3IntervalQualifier q[]) {
    UNUSED4(vr, nvr, a, b), (void)q;
    NOT_PROVIDED(fmi3GetIntervalFraction, ALL_STATES_BUT_START, "no clocks")
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Float64 a[]) {
    UNUSED2(vr, nvr), (void)a;
    NOT_PROVIDED(fmi3GetShiftDecimal, ALL_STATES_BUT_START, "no clocks")
}
fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 a[], fmi3UInt64 b[]) {
    UNUSED4(vr, nvr, a, b);
    NOT_PROVIDED(fmi3GetShiftFraction, ALL_STATES_BUT_START, "no clocks")
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 a[]) {
    UNUSED2(vr, nvr), (void)a;
    NOT_PROVIDED(fmi3SetIntervalDecimal, ALL_STATES_BUT_START, "no clocks")
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 a[], const fmi3UInt64 b[]) {
    UNUSED4(vr, nvr, a, b);
    NOT_PROVIDED(fmi3SetIntervalFraction, ALL_STATES_BUT_START, "no clocks")
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 a[]) {
    UNUSED2(vr, nvr), (void)a;
    NOT_PROVIDED(fmi3SetShiftDecimal, ALL_STATES_BUT_START, "no clocks")
}
fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 a[], const fmi3UInt64 b[]) {
    UNUSED4(vr, nvr, a, b);
    NOT_PROVIDED(fmi3SetShiftFraction, ALL_STATES_BUT_START, "no clocks")
}
fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    UNUSED2(clockReference, activationTime);
    NOT_PROVIDED(fmi3ActivateModelPartition, ALL_STATES_BUT_START, "co-simulation only")
}

/* model exchange: not supported; exported so that every importer finds the symbols */
#define ME3(function) NOT_PROVIDED(function, ALL_STATES_BUT_START, "co-simulation only")
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) { ME3(fmi3EnterContinuousTimeMode) }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSet, fmi3Boolean *a,
                                       fmi3Boolean *b) {
    UNUSED2(noSet, a), (void)b;
    ME3(fmi3CompletedIntegratorStep)
}
fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time) {
    (void)time;
    ME3(fmi3SetTime)
}
fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t n) {
    UNUSED2(x, n);
    ME3(fmi3SetContinuousStates)
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 d[], size_t n) {
    UNUSED2(d, n);
    ME3(fmi3GetContinuousStateDerivatives)
}
fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 e[], size_t n) {
    UNUSED2(e, n);
    ME3(fmi3GetEventIndicators)
}
fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) {
    UNUSED2(x, n);
    ME3(fmi3GetContinuousStates)
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) {
    UNUSED2(x, n);
    ME3(fmi3GetNominalsOfContinuousStates)
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) {
    (void)n;
    ME3(fmi3GetNumberOfEventIndicators)
}
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) {
    (void)n;
    ME3(fmi3GetNumberOfContinuousStates)
}
