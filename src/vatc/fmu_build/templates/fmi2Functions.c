/* vatc FMU: the FMI 2.0 co-simulation layer (after fmi2Functions.c of the Modelica
   Reference-FMUs), over the shared fmuCommon.c. Every call checks the instance, the state
   machine (FMI 2.0.4, 4.2.4) and its arguments; every error is logged through the logger
   callback and returns fmi2Error (the instance then enters the error state, as the standard
   says), never crashes. A step that cannot be done (too long for max_step, non-finite or
   absurd results) is fmi2Discard with the state left at the step's start. The model itself
   lives in model.c; variables are described by the generated config.h (an FMI 2.0 value
   reference is the index in the table of its type). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmuCommon.c"

static void log_fmi2(ModelInstance *S, int status, const char *category, const char *message) {
    fmi2CallbackLogger logger = (fmi2CallbackLogger)S->logger;
    if (logger) logger(S->environment, S->instanceName, (fmi2Status)status, category, "%s", message);
}

/* ---- inquire ------------------------------------------------------------------------- */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

/* ---- creation and destruction -------------------------------------------------------- */
fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    ModelInstance *S = NULL;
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
    if (fmuType != fmi2CoSimulation) why = "this FMU supports co-simulation only";
    else S = new_instance(instanceName, fmuGUID, functions->allocateMemory,
                          functions->freeMemory, &why);
    if (!S) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error,
                              "logStatusError", "fmi2Instantiate: %s", why);
        return NULL;
    }
    S->log = log_fmi2;
    S->logger = (AnyFunction)functions->logger;
    S->environment = functions->componentEnvironment;
    S->loggingOn = loggingOn ? 1 : 0;
    return S;
}

void fmi2FreeInstance(fmi2Component c) { free_instance((ModelInstance *)c, "fmi2FreeInstance"); }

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
    return (fmi2Status)setup_experiment(S, FN, startTime, stopTimeDefined, stopTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    BEGIN(fmi2EnterInitializationMode, Instantiated)
    S->d.state = InitializationMode;
    S->d.dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    BEGIN(fmi2ExitInitializationMode, InitializationMode)
    return (fmi2Status)exit_initialization(S, FN);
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
/* vr must name a variable of T; to be set (set = 1), one that may be set in this state */
static int check_reference(ModelInstance *S, const char *FN, const VariableTable *T,
                           fmi2ValueReference vr, int set) {
    if (vr >= T->n) return fail(S, FN, "unknown %s value reference %u", T->type, vr);
    return set ? check_settable(S, FN, T, vr, vr) : STATUS_OK;
}

static int check_Real(ModelInstance *S, const char *FN, fmi2ValueReference vr, fmi2Real v) {
    return check_real(S, FN, vr, v);
}
static int check_Integer(ModelInstance *S, const char *FN, fmi2ValueReference vr,
                         fmi2Integer v) {
    return check_integer(S, FN, vr, v);
}
static int check_Boolean(ModelInstance *S, const char *FN, fmi2ValueReference vr,
                         fmi2Boolean v) {
    (void)S, (void)FN, (void)vr, (void)v; /* any value is true or false */
    return STATUS_OK;
}

#define AS_IS(x) (x)
#define AS_BOOLEAN(x) ((x) ? fmi2True : fmi2False)

/* The body of fmi2Get<T>: every reference is checked before anything is copied; outputs are
   computed lazily, once per change of inputs or state (field: the ModelData array of T). */
#define GET_VARIABLES(T, TABLE, field, convert)                                          \
    size_t k;                                                                            \
    int outputs = 0;                                                                     \
    BEGIN(fmi2Get##T, MASK_GET)                                                          \
    CHECK_ARRAY(value, nvr)                                                              \
    for (k = 0; k < nvr; k++) {                                                          \
        if (check_reference(S, FN, &TABLE, vr[k], 0) != STATUS_OK) return fmi2Error;     \
        outputs |= TABLE.causality[vr[k]] == CAUS_OUTPUT;                                \
    }                                                                                    \
    if (outputs && refresh(S, FN) != STATUS_OK) return fmi2Error;                        \
    for (k = 0; k < nvr; k++) value[k] = convert(S->d.field[vr[k]]);                     \
    return fmi2OK;

/* The body of fmi2Set<T>: every reference and value is checked, in order, before anything
   is copied. */
#define SET_VARIABLES(T, TABLE, field, convert)                                          \
    size_t k;                                                                            \
    BEGIN(fmi2Set##T, MASK_SET)                                                          \
    CHECK_ARRAY(value, nvr)                                                              \
    for (k = 0; k < nvr; k++) {                                                          \
        if (check_reference(S, FN, &TABLE, vr[k], 1) != STATUS_OK) return fmi2Error;     \
        if (check_##T(S, FN, vr[k], value[k]) != STATUS_OK) return fmi2Error;            \
    }                                                                                    \
    for (k = 0; k < nvr; k++) S->d.field[vr[k]] = convert(value[k]);                     \
    S->d.dirty = 1;                                                                      \
    return fmi2OK;

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    GET_VARIABLES(Real, REAL_TABLE, r, AS_IS)
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    SET_VARIABLES(Real, REAL_TABLE, r, AS_IS)
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    GET_VARIABLES(Integer, INTEGER_TABLE, i, AS_IS)
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    SET_VARIABLES(Integer, INTEGER_TABLE, i, AS_IS)
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    GET_VARIABLES(Boolean, BOOLEAN_TABLE, b, AS_BOOLEAN)
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    SET_VARIABLES(Boolean, BOOLEAN_TABLE, b, AS_BOOLEAN)
}

/* there are no String variables: any reference is unknown */
static int no_strings(ModelInstance *S, const char *FN, const fmi2ValueReference vr[],
                      size_t nvr) {
    if (nvr > 0)
        return fail(S, FN, "unknown String value reference %u (no String variables)", vr[0]);
    return STATUS_OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    BEGIN(fmi2GetString, MASK_GET)
    CHECK_ARRAY(value, nvr)
    return (fmi2Status)no_strings(S, FN, vr, nvr);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    BEGIN(fmi2SetString, MASK_SET)
    CHECK_ARRAY(value, nvr)
    return (fmi2Status)no_strings(S, FN, vr, nvr);
}

/* ---- FMU state (fmuCommon.c) ------------------------------------------------------------ */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    BEGIN(fmi2GetFMUstate, ALL_STATES_BUT_START)
    return (fmi2Status)state_get(S, FN, FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    BEGIN(fmi2SetFMUstate, ALL_STATES_BUT_START)
    return (fmi2Status)state_set(S, FN, FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    BEGIN(fmi2FreeFMUstate, ALL_STATES_BUT_START)
    return (fmi2Status)state_free(S, FN, FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    BEGIN(fmi2SerializedFMUstateSize, ALL_STATES_BUT_START)
    return (fmi2Status)state_size(S, FN, FMUstate, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size) {
    BEGIN(fmi2SerializeFMUstate, ALL_STATES_BUT_START)
    return (fmi2Status)state_serialize(S, FN, FMUstate, (unsigned char *)serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate) {
    BEGIN(fmi2DeSerializeFMUstate, ALL_STATES_BUT_START)
    return (fmi2Status)state_deserialize(S, FN, (const unsigned char *)serializedState, size,
                                         FMUstate);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    BEGIN(fmi2GetDirectionalDerivative, MASK_GET)
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown;
    (void)dvUnknown;
    return (fmi2Status)fail(S, FN, "not provided (providesDirectionalDerivative = false)");
}

/* ---- co-simulation ------------------------------------------------------------------- */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    BEGIN(fmi2SetRealInputDerivatives, MASK_SET)
    (void)vr, (void)nvr, (void)order, (void)value;
    return (fmi2Status)fail(S, FN, "not supported (canInterpolateInputs = false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    BEGIN(fmi2GetRealOutputDerivatives, StepComplete | StepFailed | Terminated | ErrorState)
    (void)vr, (void)nvr, (void)order, (void)value;
    return (fmi2Status)fail(S, FN, "not supported (maxOutputDerivativeOrder = 0)");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    int status;
    BEGIN(fmi2DoStep, StepComplete)
    (void)noSetFMUStatePriorToCurrentPoint;
    status = do_step(S, FN, currentCommunicationPoint, communicationStepSize);
    /* FMI 2.0 (4.2.4): after fmi2Discard the slave is in stepFailed (status, terminate) */
    if (status == STATUS_DISCARD) S->d.state = StepFailed;
    return (fmi2Status)status;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    BEGIN(fmi2CancelStep, 0)
    return fmi2Error; /* unreachable: no asynchronous steps, so no state allows it */
}

/* a status kind this FMU does not provide: fmi2Discard, the instance stays usable (FMI 2.0,
   4.2.3: the status functions may answer fmi2Discard) */
static fmi2Status unavailable(ModelInstance *S, const char *FN, int kind, const char *type) {
    logMessage(S, STATUS_DISCARD, "logStatusDiscard",
               "%s: status kind %d is not provided as a %s status (no asynchronous steps)", FN,
               kind, type);
    return fmi2Discard;
}

#define STATUS_STATES (StepComplete | StepFailed | Terminated)

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    BEGIN(fmi2GetStatus, STATUS_STATES)
    if (!value) return (fmi2Status)fail(S, FN, "NULL value");
    return unavailable(S, FN, (int)s, "fmi2Status");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    BEGIN(fmi2GetRealStatus, STATUS_STATES)
    if (!value) return (fmi2Status)fail(S, FN, "NULL value");
    if (s != fmi2LastSuccessfulTime) return unavailable(S, FN, (int)s, "Real");
    *value = S->d.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    BEGIN(fmi2GetIntegerStatus, STATUS_STATES)
    if (!value) return (fmi2Status)fail(S, FN, "NULL value");
    return unavailable(S, FN, (int)s, "Integer");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    BEGIN(fmi2GetBooleanStatus, STATUS_STATES)
    if (!value) return (fmi2Status)fail(S, FN, "NULL value");
    if (s != fmi2Terminated) return unavailable(S, FN, (int)s, "Boolean");
    *value = fmi2False; /* the FMU never asks to end the simulation */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    BEGIN(fmi2GetStringStatus, STATUS_STATES)
    if (!value) return (fmi2Status)fail(S, FN, "NULL value");
    return unavailable(S, FN, (int)s, "String");
}

/* ---- model exchange: not supported; exported so that every importer finds the symbols -- */
#define ME_ONLY(function)                                                                 \
    BEGIN(function, ALL_STATES_BUT_START)                                                \
    return (fmi2Status)fail(S, FN, "this FMU supports co-simulation only");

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
