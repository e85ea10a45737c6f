/* FMI 2.0 over the core (core.h): Model Exchange and Co-Simulation.
 *
 * Each function checks its pointer arguments (by their FMI 2.0 names) and maps its
 * arguments onto the core, which has the instance, the state machine and its table of
 * allowed states (core.c: the entry of each function is its ENTER's), the checks of the
 * values, the logging, the RK4 integrator and the FMU state. Value references are the
 * core's own numbering: each type's from 0. The importer's logger is variadic: the core's
 * messages come to it as ("%s", message).
 */
#include "fmi2Functions.h"
#include "core.h"
#include "model.h"

static void logMessage(const Host *host, const char *instanceName, Status status,
                       const char *category, const char *message) {
    fmi2CallbackLogger logger = (fmi2CallbackLogger)host->logger;
    if (logger)
        logger(host->environment, instanceName, (fmi2Status)status, category, "%s", message);
}

static const Api fmi2 = {
    .version = "FMI 2.0",
    .exitInitializationMode = "fmi2ExitInitializationMode",
    .getFMUState = "fmi2GetFMUstate",
    .deserializeFMUState = "fmi2DeSerializeFMUstate",
    .fmuState = "FMUstate",
    .token = "GUID",
    .typeNames = {"fmi2ModelExchange", "fmi2CoSimulation"},
    .stateNames = {"instantiated", "initializationMode", "eventMode", "continuousTimeMode",
                   "stepComplete", "stepFailed", "terminated", "error"},
    .realType = "Real",
    .firstReal = 0,
    .firstBoolean = 0,
    .firstVr = 1, /* > lastVr: each type numbers its own */
    .lastVr = 0,
    .hasTime = 0,
    .statesSettable = 0,
    .log = logMessage,
};

/* The instance m of this call of fmi2<F>, allowed by the entry F of the core's table; or
 * fmi2Error. */
#define ENTER(F)                                                                       \
    Instance *m = coreEnter(c, &fmi2, OP_##F, __func__);                               \
    if (m == NULL) return fmi2Error
#define REQUIRE(ptr, n)                                                                \
    do {                                                                               \
        if ((n) > 0 && (ptr) == NULL)                                                  \
            return (fmi2Status)coreFail(m, __func__, "%s = NULL", #ptr);               \
    } while (0)
#define FAIL(...) return (fmi2Status)coreFail(m, __func__, __VA_ARGS__)
#define RETURN(status) return (fmi2Status)(status)

static void putBoolean(void *value, size_t i, int b) {
    ((fmi2Boolean *)value)[i] = b ? fmi2True : fmi2False;
}

static int getBoolean(const void *value, size_t i) {
    return ((const fmi2Boolean *)value)[i] != fmi2False;
}

/* ---------------------------------------------------------------- common functions */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    ENTER(SetDebugLogging);
    REQUIRE(categories, nCategories);
    RETURN(coreSetDebugLogging(m, __func__, loggingOn, nCategories, categories));
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL || functions->allocateMemory == NULL ||
        functions->freeMemory == NULL)
        return NULL;
    Host host = {functions->allocateMemory, functions->freeMemory,
                 functions->componentEnvironment, (void (*)(void))functions->logger};
    return coreInstantiate(&fmi2, __func__, &host, instanceName, (int)fmuType, fmuGUID,
                           loggingOn);
}

void fmi2FreeInstance(fmi2Component c) { coreFreeInstance(c, &fmi2, __func__); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    ENTER(SetupExperiment);
    (void)toleranceDefined;
    (void)tolerance;
    RETURN(coreSetupExperiment(m, __func__, startTime, stopTimeDefined, stopTime));
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    ENTER(EnterInitializationMode);
    RETURN(coreEnterInitializationMode(m));
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    ENTER(ExitInitializationMode);
    RETURN(coreExitInitializationMode(m, __func__));
}

fmi2Status fmi2Terminate(fmi2Component c) {
    ENTER(Terminate);
    RETURN(coreTerminate(m));
}

fmi2Status fmi2Reset(fmi2Component c) {
    ENTER(Reset);
    RETURN(coreReset(m));
}

/* ------------------------------------------------------------------ get and set */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    ENTER(GetReal);
    REQUIRE(vr, nvr);
    REQUIRE(value, nvr);
    RETURN(coreGetReals(m, __func__, vr, nvr, value));
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    ENTER(GetInteger);
    REQUIRE(vr, nvr);
    REQUIRE(value, nvr);
    RETURN(coreNone(m, __func__, vr, nvr, "Integer"));
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    ENTER(GetBoolean);
    REQUIRE(vr, nvr);
    REQUIRE(value, nvr);
    RETURN(coreGetBooleans(m, __func__, vr, nvr, value, putBoolean));
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    ENTER(GetString);
    REQUIRE(vr, nvr);
    REQUIRE(value, nvr);
    RETURN(coreNone(m, __func__, vr, nvr, "String"));
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    ENTER(SetReal);
    REQUIRE(vr, nvr);
    REQUIRE(value, nvr);
    RETURN(coreSetReals(m, __func__, vr, nvr, value));
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    ENTER(SetInteger);
    REQUIRE(vr, nvr);
    REQUIRE(value, nvr);
    RETURN(coreNone(m, __func__, vr, nvr, "Integer"));
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    ENTER(SetBoolean);
    REQUIRE(vr, nvr);
    REQUIRE(value, nvr);
    RETURN(coreSetBooleans(m, __func__, vr, nvr, value, getBoolean));
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    ENTER(SetString);
    REQUIRE(vr, nvr);
    REQUIRE(value, nvr);
    RETURN(coreNone(m, __func__, vr, nvr, "String"));
}

/* ------------------------------------------------------------------- FMU state */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    ENTER(GetFMUState);
    REQUIRE(FMUstate, 1);
    RETURN(coreGetFMUState(m, __func__, FMUstate));
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    ENTER(SetFMUState);
    REQUIRE(FMUstate, 1);
    RETURN(coreSetFMUState(m, __func__, FMUstate));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    ENTER(FreeFMUState);
    REQUIRE(FMUstate, 1);
    RETURN(coreFreeFMUState(m, __func__, FMUstate));
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    ENTER(SerializedFMUStateSize);
    REQUIRE(size, 1);
    RETURN(coreSerializedFMUStateSize(m, __func__, FMUstate, size));
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte data[],
                                 size_t size) {
    ENTER(SerializeFMUState);
    REQUIRE(data, 1);
    RETURN(coreSerializeFMUState(m, __func__, FMUstate, data, size));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate) {
    ENTER(DeserializeFMUState);
    REQUIRE(serializedState, 1);
    REQUIRE(FMUstate, 1);
    RETURN(coreDeserializeFMUState(m, __func__, serializedState, size, FMUstate));
}

/* ----------------------------------------------------------- directional derivative */

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    ENTER(GetDirectionalDerivative);
    REQUIRE(vUnknown_ref, nUnknown);
    REQUIRE(dvUnknown, nUnknown);
    REQUIRE(vKnown_ref, nKnown);
    REQUIRE(dvKnown, nKnown);
    RETURN(coreGetDirectionalDerivative(m, __func__, vUnknown_ref, nUnknown, vKnown_ref,
                                        nKnown, dvKnown, dvUnknown));
}

/* ------------------------------------------------------------- Model Exchange */

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    ENTER(EnterEventMode);
    RETURN(coreEnterEventMode(m));
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo) {
    ENTER(NewDiscreteStates);
    REQUIRE(eventInfo, 1);
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = fmi2False;
    eventInfo->nextEventTimeDefined = fmi2False;
    eventInfo->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    ENTER(EnterContinuousTimeMode);
    RETURN(coreEnterContinuousTimeMode(m));
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c,
                                       fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation) {
    ENTER(CompletedIntegratorStep);
    (void)noSetFMUStatePriorToCurrentPoint;
    REQUIRE(enterEventMode, 1);
    REQUIRE(terminateSimulation, 1);
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    ENTER(SetTime);
    RETURN(coreSetTime(m, __func__, time));
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    ENTER(SetContinuousStates);
    REQUIRE(x, nx);
    RETURN(coreSetContinuousStates(m, __func__, x, nx));
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    ENTER(GetDerivatives);
    REQUIRE(derivatives, nx);
    RETURN(coreGetDerivatives(m, __func__, derivatives, nx));
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    ENTER(GetEventIndicators);
    (void)eventIndicators;
    RETURN(coreGetEventIndicators(m, __func__, ni));
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    ENTER(GetContinuousStates);
    REQUIRE(x, nx);
    RETURN(coreGetContinuousStates(m, __func__, x, nx));
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    ENTER(GetNominalsOfContinuousStates);
    REQUIRE(x_nominal, nx);
    RETURN(coreGetNominalsOfContinuousStates(m, __func__, x_nominal, nx));
}

/* --------------------------------------------------------------- Co-Simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    ENTER(SetRealInputDerivatives);
    (void)vr; (void)nvr; (void)order; (void)value;
    FAIL("not supported (canInterpolateInputs is false): inputs are held over a step");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    ENTER(GetRealOutputDerivatives);
    (void)vr; (void)nvr; (void)order; (void)value;
    FAIL("not supported (maxOutputDerivativeOrder is 0)");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentCommunicationPoint) {
    ENTER(DoStep);
    (void)noSetFMUStatePriorToCurrentCommunicationPoint;
    RETURN(coreDoStep(m, __func__, currentCommunicationPoint, communicationStepSize));
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    ENTER(CancelStep);
    FAIL("no step is in progress: fmi2DoStep never returns fmi2Pending (FMI 2.0 allows "
         "fmi2CancelStep only in stepInProgress)");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    ENTER(GetStatus);
    (void)value;
    FAIL("status kind %d is not provided (no asynchronous steps)", (int)s);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    ENTER(GetStatus);
    REQUIRE(value, 1);
    if (s != fmi2LastSuccessfulTime) FAIL("status kind %d is not a Real status", (int)s);
    *value = coreTime(m);
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    ENTER(GetStatus);
    (void)value;
    FAIL("status kind %d is not an Integer status", (int)s);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    ENTER(GetStatus);
    REQUIRE(value, 1);
    if (s != fmi2Terminated) FAIL("status kind %d is not a Boolean status", (int)s);
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    ENTER(GetStatus);
    (void)value;
    FAIL("status kind %d is not provided", (int)s);
}
