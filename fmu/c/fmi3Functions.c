/* FMI 3.0 over the core (core.h): Model Exchange and Co-Simulation.
 *
 * Each function checks its pointer arguments (by their FMI 3.0 names) and its arrays'
 * sizes, and maps its arguments onto the core, which has the instance, the state machine
 * and its table of allowed states (core.c: the entry of each function is its ENTER's: the
 * FMI 2.0 function of the same meaning), the checks of the values, the logging, the RK4
 * integrator and the FMU state. What the FMU does not have is refused, logged, with
 * fmi3Error: clocks, event mode in Co-Simulation, configuration mode, adjoint
 * derivatives, Scheduled Execution, variables of types other than Float64 and Boolean.
 *
 * Value references are unique across types: each is the variable's 1-based position in
 * modelDescription.xml (fmu/model_description3.py): the Float64 variables (model.h's
 * modelRealVariables) from 1, the Booleans from N_REAL + 1, then the independent variable
 * `time`. The instance's memory comes from calloc and free (FMI 3.0 has no allocator).
 */
#include <stdlib.h>

#include "fmi3Functions.h"
#include "core.h"
#include "model.h"

static void logMessage(const Host *host, const char *instanceName, Status status,
                       const char *category, const char *message) {
    fmi3LogMessageCallback callback = (fmi3LogMessageCallback)host->logger;
    (void)instanceName;
    if (callback) callback(host->environment, (fmi3Status)status, category, message);
}

#define TIME_VR (N_REAL + N_BOOLEAN + 1)

static const Api fmi3 = {
    .version = "FMI 3.0",
    .exitInitializationMode = "fmi3ExitInitializationMode",
    .getFMUState = "fmi3GetFMUState",
    .deserializeFMUState = "fmi3DeserializeFMUState",
    .fmuState = "FMUState",
    .token = "instantiationToken",
    .typeNames = {"Model Exchange", "Co-Simulation"},
    .stateNames = {"instantiated", "initializationMode", "eventMode", "continuousTimeMode",
                   "stepMode", "stepFailed", "terminated", "error"},
    .realType = "Float64",
    .firstReal = 1,
    .firstBoolean = N_REAL + 1,
    .firstVr = 1,
    .lastVr = TIME_VR,
    .hasTime = 1,
    .timeVr = TIME_VR,
    .statesSettable = 1,
    .log = logMessage,
};

/* The instance m of this call, allowed by the entry F of the core's table; or fmi3Error. */
#define ENTER(F)                                                                       \
    Instance *m = coreEnter(instance, &fmi3, OP_##F, __func__);                        \
    if (m == NULL) return fmi3Error
#define REQUIRE(ptr, n)                                                                \
    do {                                                                               \
        if ((n) > 0 && (ptr) == NULL)                                                  \
            return (fmi3Status)coreFail(m, __func__, "%s = NULL", #ptr);               \
    } while (0)
/* An array argument `values` of `nValues` for `n` value references (scalars only). */
#define SIZES(nValues, n)                                                              \
    do {                                                                               \
        if ((nValues) != (n))                                                          \
            return (fmi3Status)coreFail(m, __func__, "%s = %zu for %zu value references " \
                                        "(scalars only)", #nValues, (size_t)(nValues), \
                                        (size_t)(n));                                  \
    } while (0)
#define FAIL(...) return (fmi3Status)coreFail(m, __func__, __VA_ARGS__)
#define RETURN(status) return (fmi3Status)(status)
/* A function of what the FMU does not have: refused, logged, in any state. */
#define UNSUPPORTED(why)                                                               \
    ENTER(Unsupported);                                                                \
    FAIL("%s", why)

static void putBoolean(void *value, size_t i, int b) { ((fmi3Boolean *)value)[i] = b != 0; }

static int getBoolean(const void *value, size_t i) { return ((const fmi3Boolean *)value)[i]; }

/* ------------------------------------------------------------- common functions */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    ENTER(SetDebugLogging);
    REQUIRE(categories, nCategories);
    RETURN(coreSetDebugLogging(m, __func__, loggingOn, nCategories, categories));
}

static Host host(fmi3InstanceEnvironment environment, fmi3LogMessageCallback logMessage) {
    Host h = {calloc, free, environment, (void (*)(void))logMessage};
    return h;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName,
                                          fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath; (void)visible;
    Host h = host(instanceEnvironment, logMessage);
    return coreInstantiate(&fmi3, __func__, &h, instanceName, ModelExchange,
                           instantiationToken, loggingOn);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName,
                                         fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables; (void)intermediateUpdate;
    Host h = host(instanceEnvironment, logMessage);
    const char *name = instanceName ? instanceName : "(null)";
    if (eventModeUsed) {
        coreRefuse(&fmi3, &h, name, __func__, "eventModeUsed, but the FMU has no event mode "
                   "in Co-Simulation (hasEventMode is false)");
        return NULL;
    }
    if (nRequiredIntermediateVariables > 0) {
        coreRefuse(&fmi3, &h, name, __func__, "intermediate variables requested, but the FMU "
                   "provides none (providesIntermediateUpdate is false)");
        return NULL;
    }
    return coreInstantiate(&fmi3, __func__, &h, instanceName, CoSimulation,
                           instantiationToken, loggingOn);
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    Host h = host(instanceEnvironment, logMessage);
    coreRefuse(&fmi3, &h, instanceName ? instanceName : "(null)", __func__,
               "the FMU has no Scheduled Execution interface");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { coreFreeInstance(instance, &fmi3, __func__); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    ENTER(EnterInitializationMode);
    (void)toleranceDefined;
    (void)tolerance;
    Status status = coreSetupExperiment(m, __func__, startTime, stopTimeDefined, stopTime);
    RETURN(status != OK ? status : coreEnterInitializationMode(m));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    ENTER(ExitInitializationMode);
    RETURN(coreExitInitializationMode(m, __func__));
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    ENTER(EnterEventMode);
    RETURN(coreEnterEventMode(m));
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    ENTER(Terminate);
    RETURN(coreTerminate(m));
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    ENTER(Reset);
    RETURN(coreReset(m));
}

/* ---------------------------------------------------------------- get and set */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    ENTER(GetReal);
    SIZES(nValues, nValueReferences);
    REQUIRE(valueReferences, nValueReferences);
    REQUIRE(values, nValueReferences);
    RETURN(coreGetReals(m, __func__, valueReferences, nValueReferences, values));
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    ENTER(SetReal);
    SIZES(nValues, nValueReferences);
    REQUIRE(valueReferences, nValueReferences);
    REQUIRE(values, nValueReferences);
    RETURN(coreSetReals(m, __func__, valueReferences, nValueReferences, values));
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Boolean values[], size_t nValues) {
    ENTER(GetBoolean);
    SIZES(nValues, nValueReferences);
    REQUIRE(valueReferences, nValueReferences);
    REQUIRE(values, nValueReferences);
    RETURN(coreGetBooleans(m, __func__, valueReferences, nValueReferences, values,
                           putBoolean));
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Boolean values[], size_t nValues) {
    ENTER(SetBoolean);
    SIZES(nValues, nValueReferences);
    REQUIRE(valueReferences, nValueReferences);
    REQUIRE(values, nValueReferences);
    RETURN(coreSetBooleans(m, __func__, valueReferences, nValueReferences, values,
                           getBoolean));
}

/* Get and set of a type the FMU has no variables of, with the table's entries of the
 * FMI 2.0 type of that kind. */
#define NO_VARIABLES(name, ctype, kind)                                                 \
    fmi3Status fmi3Get##name(fmi3Instance instance, const fmi3ValueReference vr[],      \
                             size_t nvr, ctype values[], size_t nValues) {              \
        ENTER(Get##kind);                                                               \
        (void)values; (void)nValues;                                                    \
        REQUIRE(vr, nvr);                                                               \
        RETURN(coreNone(m, __func__, vr, nvr, #name));                                  \
    }                                                                                   \
    fmi3Status fmi3Set##name(fmi3Instance instance, const fmi3ValueReference vr[],      \
                             size_t nvr, const ctype values[], size_t nValues) {        \
        ENTER(Set##kind);                                                               \
        (void)values; (void)nValues;                                                    \
        REQUIRE(vr, nvr);                                                               \
        RETURN(coreNone(m, __func__, vr, nvr, #name));                                  \
    }

NO_VARIABLES(Float32, fmi3Float32, Real)
NO_VARIABLES(Int8, fmi3Int8, Integer)
NO_VARIABLES(UInt8, fmi3UInt8, Integer)
NO_VARIABLES(Int16, fmi3Int16, Integer)
NO_VARIABLES(UInt16, fmi3UInt16, Integer)
NO_VARIABLES(Int32, fmi3Int32, Integer)
NO_VARIABLES(UInt32, fmi3UInt32, Integer)
NO_VARIABLES(Int64, fmi3Int64, Integer)
NO_VARIABLES(UInt64, fmi3UInt64, Integer)
NO_VARIABLES(String, fmi3String, String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    ENTER(GetString);
    (void)valueSizes; (void)values; (void)nValues;
    REQUIRE(vr, nvr);
    RETURN(coreNone(m, __func__, vr, nvr, "Binary"));
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    ENTER(SetString);
    (void)valueSizes; (void)values; (void)nValues;
    REQUIRE(vr, nvr);
    RETURN(coreNone(m, __func__, vr, nvr, "Binary"));
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[]) {
    ENTER(AnyState);
    (void)values;
    REQUIRE(vr, nvr);
    RETURN(coreNone(m, __func__, vr, nvr, "Clock"));
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[]) {
    ENTER(AnyState);
    (void)values;
    REQUIRE(vr, nvr);
    RETURN(coreNone(m, __func__, vr, nvr, "Clock"));
}

#define NO_DEPENDENCIES "not provided: modelDescription.xml's ModelStructure lists them"

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference; (void)nDependencies;
    UNSUPPORTED(NO_DEPENDENCIES);
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents;
    (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
    UNSUPPORTED(NO_DEPENDENCIES);
}

/* ------------------------------------------------------------------ FMU state */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    ENTER(GetFMUState);
    REQUIRE(FMUState, 1);
    RETURN(coreGetFMUState(m, __func__, FMUState));
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    ENTER(SetFMUState);
    REQUIRE(FMUState, 1);
    RETURN(coreSetFMUState(m, __func__, FMUState));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    ENTER(FreeFMUState);
    REQUIRE(FMUState, 1);
    RETURN(coreFreeFMUState(m, __func__, FMUState));
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                      size_t *size) {
    ENTER(SerializedFMUStateSize);
    REQUIRE(size, 1);
    RETURN(coreSerializedFMUStateSize(m, __func__, FMUState, size));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size) {
    ENTER(SerializeFMUState);
    REQUIRE(serializedState, 1);
    RETURN(coreSerializeFMUState(m, __func__, FMUState, serializedState, size));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState) {
    ENTER(DeserializeFMUState);
    REQUIRE(serializedState, 1);
    REQUIRE(FMUState, 1);
    RETURN(coreDeserializeFMUState(m, __func__, serializedState, size, FMUState));
}

/* ---------------------------------------------------------------- derivatives */

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance,
                                        const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns,
                                        const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity) {
    ENTER(GetDirectionalDerivative);
    SIZES(nSeed, nKnowns);
    SIZES(nSensitivity, nUnknowns);
    REQUIRE(unknowns, nUnknowns);
    REQUIRE(sensitivity, nUnknowns);
    REQUIRE(knowns, nKnowns);
    REQUIRE(seed, nKnowns);
    RETURN(coreGetDirectionalDerivative(m, __func__, unknowns, nUnknowns, knowns, nKnowns,
                                        seed, sensitivity));
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    UNSUPPORTED("not supported (providesAdjointDerivatives is false)");
}

/* ------------------------------------------------- configuration mode and clocks */

#define NO_STRUCTURAL_PARAMETERS "not supported: the FMU has no structural parameters"
#define NO_CLOCKS "not supported: the FMU has no clocks"

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    UNSUPPORTED(NO_STRUCTURAL_PARAMETERS);
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    UNSUPPORTED(NO_STRUCTURAL_PARAMETERS);
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)nvr; (void)intervals; (void)qualifiers;
    UNSUPPORTED(NO_CLOCKS);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions; (void)qualifiers;
    UNSUPPORTED(NO_CLOCKS);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                               size_t nvr, fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts;
    UNSUPPORTED(NO_CLOCKS);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                size_t nvr, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    UNSUPPORTED(NO_CLOCKS);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, const fmi3Float64 intervals[]) {
    (void)vr; (void)nvr; (void)intervals;
    UNSUPPORTED(NO_CLOCKS);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    UNSUPPORTED(NO_CLOCKS);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                               size_t nvr, const fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts;
    UNSUPPORTED(NO_CLOCKS);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                size_t nvr, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    UNSUPPORTED(NO_CLOCKS);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    ENTER(AnyState);
    (void)m;
    return fmi3OK; /* there are none */
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    ENTER(NewDiscreteStates);
    REQUIRE(discreteStatesNeedUpdate, 1);
    REQUIRE(terminateSimulation, 1);
    REQUIRE(nominalsOfContinuousStatesChanged, 1);
    REQUIRE(valuesOfContinuousStatesChanged, 1);
    REQUIRE(nextEventTimeDefined, 1);
    REQUIRE(nextEventTime, 1);
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = fmi3False;
    *nextEventTime = 0.0;
    return fmi3OK;
}

/* ------------------------------------------------------------- Model Exchange */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    ENTER(EnterContinuousTimeMode);
    RETURN(coreEnterContinuousTimeMode(m));
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation) {
    ENTER(CompletedIntegratorStep);
    (void)noSetFMUStatePriorToCurrentPoint;
    REQUIRE(enterEventMode, 1);
    REQUIRE(terminateSimulation, 1);
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    ENTER(SetTime);
    RETURN(coreSetTime(m, __func__, time));
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    ENTER(SetContinuousStates);
    REQUIRE(continuousStates, nContinuousStates);
    RETURN(coreSetContinuousStates(m, __func__, continuousStates, nContinuousStates));
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    ENTER(GetDerivatives);
    REQUIRE(derivatives, nContinuousStates);
    RETURN(coreGetDerivatives(m, __func__, derivatives, nContinuousStates));
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators) {
    ENTER(GetEventIndicators);
    (void)eventIndicators;
    RETURN(coreGetEventIndicators(m, __func__, nEventIndicators));
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    ENTER(GetContinuousStates);
    REQUIRE(continuousStates, nContinuousStates);
    RETURN(coreGetContinuousStates(m, __func__, continuousStates, nContinuousStates));
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    ENTER(GetNominalsOfContinuousStates);
    REQUIRE(nominals, nContinuousStates);
    RETURN(coreGetNominalsOfContinuousStates(m, __func__, nominals, nContinuousStates));
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    ENTER(AnyState);
    REQUIRE(nEventIndicators, 1);
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    ENTER(AnyState);
    REQUIRE(nContinuousStates, 1);
    *nContinuousStates = NX;
    return fmi3OK;
}

/* ---------------------------------------------------------------- Co-Simulation */

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    UNSUPPORTED("not supported: the FMU has no event mode in Co-Simulation (hasEventMode "
                "is false)");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[],
                                    size_t nvr, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)vr; (void)nvr; (void)orders; (void)values; (void)nValues;
    UNSUPPORTED("not supported (maxOutputDerivativeOrder is 0)");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    ENTER(DoStep);
    (void)noSetFMUStatePriorToCurrentPoint;
    REQUIRE(eventHandlingNeeded, 1);
    REQUIRE(terminateSimulation, 1);
    REQUIRE(earlyReturn, 1);
    REQUIRE(lastSuccessfulTime, 1);
    Status status = coreDoStep(m, __func__, currentCommunicationPoint, communicationStepSize);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = coreTime(m);
    RETURN(status);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    UNSUPPORTED("not supported: the FMU has no Scheduled Execution interface");
}
