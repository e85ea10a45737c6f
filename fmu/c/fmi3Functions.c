/* FMI 3.0 over the generic layer (fmi2Functions.c): a thin shell.
 *
 * The layer is the one implementation of the instance, the state machine and its table of
 * allowed states per function, the argument checks, the logging, the fixed-step
 * integrator and the FMU state; each FMI 3.0 function here maps its arguments onto the
 * layer's function of the same meaning (an fmi3Instance is the layer's instance), and
 * refuses, logged and with fmi3Error, what this FMU does not have (clocks, event mode in
 * Co-Simulation, configuration mode, adjoint derivatives, types other than Float64 and
 * Boolean). Value references are unique across types: each is the variable's 1-based
 * position in modelDescription.xml (fmu/model_description3.py): a Float64's is the layer's
 * Real vr + 1, a Boolean's N_REAL + its layer vr + 1, then `time`.
 */
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#include "fmi3Functions.h"
#include "layer.h"
#include "model.h"

/* The FMI 3.0 importer's logger, as the layer's componentEnvironment. */
typedef struct {
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback logMessage;
} Importer;

static void forward(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                    fmi2String category, fmi2String message, ...) {
    const Importer *importer = env;
    char buffer[1024];
    va_list args;
    (void)name;
    if (importer == NULL || importer->logMessage == NULL) return;
    va_start(args, message);
    vsnprintf(buffer, sizeof buffer, message, args);
    va_end(args);
    importer->logMessage(importer->environment, (fmi3Status)status, category, buffer);
}

static fmi3Instance instantiate(fmi3String instanceName, fmi2Type type,
                                fmi3String instantiationToken, fmi3Boolean visible,
                                fmi3Boolean loggingOn, fmi3InstanceEnvironment environment,
                                fmi3LogMessageCallback logMessage) {
    Importer *importer = calloc(1, sizeof *importer);
    if (importer == NULL) return NULL;
    importer->environment = environment;
    importer->logMessage = logMessage;
    fmi2CallbackFunctions callbacks = {forward, calloc, free, NULL, importer};
    fmi2Component c = fmi2Instantiate(instanceName, type, instantiationToken, NULL, &callbacks,
                                      visible, loggingOn);
    if (c == NULL) free(importer);
    return c;
}

static void refuse(fmi3InstanceEnvironment environment, fmi3LogMessageCallback logMessage,
                   fmi3String instanceName, const char *message) {
    (void)instanceName;
    if (logMessage) logMessage(environment, fmi3Error, "logStatusError", message);
}

/* fmi3Error, logged, for `nvr` > 0 variables of a type the FMU does not have. */
static fmi3Status none(fmi3Instance instance, const char *fn, size_t nvr, const char *type) {
    char message[128];
    if (layerLive(instance) != fmi2OK) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    snprintf(message, sizeof message, "the FMU has no %s variables", type);
    return (fmi3Status)layerFail(instance, fn, message);
}

static fmi3Status unsupported(fmi3Instance instance, const char *fn, const char *why) {
    return (fmi3Status)layerFail(instance, fn, why);
}

static fmi3Status sizes(fmi3Instance instance, const char *fn, size_t n, size_t expected) {
    if (n == expected) return fmi3OK;
    char message[128];
    snprintf(message, sizeof message, "nValues = %zu for %zu value references (scalars only)",
             n, expected);
    return (fmi3Status)layerFail(instance, fn, message);
}

/* ------------------------------------------------------------- common functions */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    return (fmi3Status)fmi2SetDebugLogging(instance, loggingOn, nCategories, categories);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName,
                                          fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath;
    return instantiate(instanceName, fmi2ModelExchange, instantiationToken, visible,
                       loggingOn, instanceEnvironment, logMessage);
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
    (void)resourcePath; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    if (eventModeUsed) {
        refuse(instanceEnvironment, logMessage, instanceName,
               "fmi3InstantiateCoSimulation: eventModeUsed, but the FMU has no event mode "
               "in Co-Simulation (hasEventMode is false)");
        return NULL;
    }
    if (nRequiredIntermediateVariables > 0) {
        refuse(instanceEnvironment, logMessage, instanceName,
               "fmi3InstantiateCoSimulation: intermediate variables requested, but the FMU "
               "provides none (providesIntermediateUpdate is false)");
        return NULL;
    }
    return instantiate(instanceName, fmi2CoSimulation, instantiationToken, visible, loggingOn,
                       instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    refuse(instanceEnvironment, logMessage, instanceName,
           "fmi3InstantiateScheduledExecution: the FMU has no Scheduled Execution interface");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    void *importer = layerEnvironment(instance);
    if (importer == NULL) return; /* freed already, or not ours */
    fmi2FreeInstance(instance);
    free(importer);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    fmi2Status status = fmi2SetupExperiment(instance, toleranceDefined, tolerance, startTime,
                                            stopTimeDefined, stopTime);
    return (fmi3Status)(status > fmi2Warning ? status : fmi2EnterInitializationMode(instance));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    return (fmi3Status)fmi2ExitInitializationMode(instance);
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    return (fmi3Status)fmi2EnterEventMode(instance);
}

fmi3Status fmi3Terminate(fmi3Instance instance) { return (fmi3Status)fmi2Terminate(instance); }

fmi3Status fmi3Reset(fmi3Instance instance) { return (fmi3Status)fmi2Reset(instance); }

/* ---------------------------------------------------------------- get and set */

/* The independent variable `time`: after every other variable. */
#define TIME_VR (N_REAL + N_BOOLEAN + 1)
/* The layer's Real vr of the Float64 `vr` (0 maps to a vr the layer refuses, logged). */
static fmi2ValueReference realVr(fmi3ValueReference vr) {
    return vr >= 1 && vr <= N_REAL ? (fmi2ValueReference)(vr - 1) : (fmi2ValueReference)-1;
}

/* An array for n value references (and one more), or NULL, logged. */
static fmi2ValueReference *vrArray(fmi3Instance instance, const char *fn, size_t n) {
    fmi2ValueReference *vr = NULL;
    if (n < SIZE_MAX / sizeof *vr - 1) vr = malloc((n + 1) * sizeof *vr);
    if (vr == NULL) layerFail(instance, fn, "too many value references (out of memory)");
    return vr;
}

/* The layer's get (or set) of Reals, in one call of it (a refused set changes nothing),
 * `time` answered here and never set. */
static fmi3Status float64s(fmi3Instance instance, const char *fn,
                           const fmi3ValueReference vr[], size_t nvr, fmi3Float64 *get,
                           const fmi3Float64 *set, size_t nValues) {
    if (sizes(instance, fn, nValues, nvr) != fmi3OK) return fmi3Error;
    if (nvr > 0 && (vr == NULL || (get == NULL && set == NULL)))
        return unsupported(instance, fn, "valueReferences or values = NULL");
    fmi2ValueReference *layerVr = vrArray(instance, fn, nvr);
    double *got = get ? malloc((nvr + 1) * sizeof *got) : NULL;
    if (layerVr == NULL || (get && got == NULL)) {
        free(layerVr);
        free(got);
        return layerVr ? unsupported(instance, fn, "out of memory") : fmi3Error;
    }
    size_t k = 0;
    int time = 0;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == TIME_VR) time = 1;
        else layerVr[k++] = realVr(vr[i]);
    }
    fmi2Status status;
    if (set) {
        status = time ? layerFail(instance, fn, "time is not settable (fmi3SetTime, "
                                  "fmi3DoStep)")
                      : fmi2SetReal(instance, layerVr, k, set);
    } else { /* with k = 0 too: the layer checks the state */
        status = fmi2GetReal(instance, layerVr, k, got);
        for (size_t i = 0, j = 0; status <= fmi2Warning && i < nvr; i++)
            get[i] = vr[i] == TIME_VR ? layerTime(instance) : got[j++];
    }
    free(layerVr);
    free(got);
    return (fmi3Status)status;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    return float64s(instance, "fmi3GetFloat64", valueReferences, nValueReferences, values,
                    NULL, nValues);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    return float64s(instance, "fmi3SetFloat64", valueReferences, nValueReferences, NULL,
                    values, nValues);
}

/* The layer's Boolean value reference of `vr`, or -1 (logged) if it is not a Boolean. */
static long booleanVr(fmi3Instance instance, const char *fn, fmi3ValueReference vr) {
    if (vr > N_REAL && vr <= N_REAL + N_BOOLEAN) return (long)(vr - N_REAL - 1);
    char message[96];
    snprintf(message, sizeof message, "value reference %u is not a Boolean variable",
             (unsigned)vr);
    layerFail(instance, fn, message);
    return -1;
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Boolean values[], size_t nValues) {
    static const char *fn = "fmi3GetBoolean";
    if (sizes(instance, fn, nValues, nValueReferences) != fmi3OK) return fmi3Error;
    if (nValueReferences > 0 && (valueReferences == NULL || values == NULL))
        return unsupported(instance, fn, "valueReferences or values = NULL");
    for (size_t i = 0; i < nValueReferences; i++) {
        long vr = booleanVr(instance, fn, valueReferences[i]);
        fmi2ValueReference layerVr = (fmi2ValueReference)vr;
        fmi2Boolean value;
        if (vr < 0 || fmi2GetBoolean(instance, &layerVr, 1, &value) != fmi2OK) return fmi3Error;
        values[i] = value != fmi2False;
    }
    return none(instance, fn, 0, "");
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Boolean values[], size_t nValues) {
    static const char *fn = "fmi3SetBoolean";
    if (sizes(instance, fn, nValues, nValueReferences) != fmi3OK) return fmi3Error;
    if (nValueReferences > 0 && (valueReferences == NULL || values == NULL))
        return unsupported(instance, fn, "valueReferences or values = NULL");
    for (size_t i = 0; i < nValueReferences; i++) /* all checked first: a refusal sets none */
        if (booleanVr(instance, fn, valueReferences[i]) < 0) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; i++) {
        fmi2ValueReference layerVr = (fmi2ValueReference)booleanVr(instance, fn,
                                                                    valueReferences[i]);
        fmi2Boolean value = values[i] ? fmi2True : fmi2False;
        if (fmi2SetBoolean(instance, &layerVr, 1, &value) != fmi2OK) return fmi3Error;
    }
    return none(instance, fn, 0, "");
}

#define NO_VARIABLES(name, type, ctype)                                                 \
    fmi3Status fmi3Get##name(fmi3Instance instance, const fmi3ValueReference vr[],      \
                             size_t nvr, ctype values[], size_t nValues) {              \
        (void)vr; (void)values; (void)nValues;                                          \
        return none(instance, "fmi3Get" #name, nvr, type);                              \
    }                                                                                   \
    fmi3Status fmi3Set##name(fmi3Instance instance, const fmi3ValueReference vr[],      \
                             size_t nvr, const ctype values[], size_t nValues) {        \
        (void)vr; (void)values; (void)nValues;                                          \
        return none(instance, "fmi3Set" #name, nvr, type);                              \
    }

NO_VARIABLES(Float32, "Float32", fmi3Float32)
NO_VARIABLES(Int8, "Int8", fmi3Int8)
NO_VARIABLES(UInt8, "UInt8", fmi3UInt8)
NO_VARIABLES(Int16, "Int16", fmi3Int16)
NO_VARIABLES(UInt16, "UInt16", fmi3UInt16)
NO_VARIABLES(Int32, "Int32", fmi3Int32)
NO_VARIABLES(UInt32, "UInt32", fmi3UInt32)
NO_VARIABLES(Int64, "Int64", fmi3Int64)
NO_VARIABLES(UInt64, "UInt64", fmi3UInt64)
NO_VARIABLES(String, "String", fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)vr; (void)valueSizes; (void)values; (void)nValues;
    return none(instance, "fmi3GetBinary", nvr, "Binary");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    (void)vr; (void)valueSizes; (void)values; (void)nValues;
    return none(instance, "fmi3SetBinary", nvr, "Binary");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[]) {
    (void)vr; (void)values;
    return none(instance, "fmi3GetClock", nvr, "Clock");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[]) {
    (void)vr; (void)values;
    return none(instance, "fmi3SetClock", nvr, "Clock");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference; (void)nDependencies;
    return unsupported(instance, "fmi3GetNumberOfVariableDependencies",
                       "not provided: modelDescription.xml's ModelStructure lists them");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents;
    (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
    return unsupported(instance, "fmi3GetVariableDependencies",
                       "not provided: modelDescription.xml's ModelStructure lists them");
}

/* ------------------------------------------------------------------ FMU state */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    return (fmi3Status)fmi2GetFMUstate(instance, (fmi2FMUstate *)FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    return (fmi3Status)fmi2SetFMUstate(instance, FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    return (fmi3Status)fmi2FreeFMUstate(instance, (fmi2FMUstate *)FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                      size_t *size) {
    return (fmi3Status)fmi2SerializedFMUstateSize(instance, FMUState, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size) {
    return (fmi3Status)fmi2SerializeFMUstate(instance, FMUState, (fmi2Byte *)serializedState,
                                             size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState) {
    return (fmi3Status)fmi2DeSerializeFMUstate(instance, (const fmi2Byte *)serializedState,
                                               size, (fmi2FMUstate *)FMUState);
}

/* ---------------------------------------------------------------- derivatives */

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance,
                                        const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns,
                                        const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity) {
    static const char *fn = "fmi3GetDirectionalDerivative";
    if (sizes(instance, fn, nSeed, nKnowns) != fmi3OK ||
        sizes(instance, fn, nSensitivity, nUnknowns) != fmi3OK)
        return fmi3Error;
    if ((nUnknowns > 0 && unknowns == NULL) || (nKnowns > 0 && knowns == NULL))
        return unsupported(instance, fn, "unknowns or knowns = NULL");
    if (!(nKnowns < SIZE_MAX / 4 && nUnknowns < SIZE_MAX / 4))
        return (fmi3Status)layerFail(instance, fn, "too many value references");
    fmi2ValueReference *vr = vrArray(instance, fn, nUnknowns + nKnowns);
    if (vr == NULL) return fmi3Error;
    for (size_t i = 0; i < nUnknowns; i++) vr[i] = realVr(unknowns[i]);
    for (size_t j = 0; j < nKnowns; j++) vr[nUnknowns + j] = realVr(knowns[j]);
    fmi2Status status = fmi2GetDirectionalDerivative(instance, vr, nUnknowns, vr + nUnknowns,
                                                     nKnowns, seed, sensitivity);
    free(vr);
    return (fmi3Status)status;
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return unsupported(instance, "fmi3GetAdjointDerivative",
                       "not supported (providesAdjointDerivatives is false)");
}

/* ------------------------------------------------- configuration mode and clocks */

#define NO_CLOCKS "not supported: the FMU has no clocks"

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterConfigurationMode",
                       "not supported: the FMU has no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3ExitConfigurationMode",
                       "not supported: the FMU has no structural parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)nvr; (void)intervals; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                               size_t nvr, fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts;
    return unsupported(instance, "fmi3GetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                size_t nvr, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3GetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, const fmi3Float64 intervals[]) {
    (void)vr; (void)nvr; (void)intervals;
    return unsupported(instance, "fmi3SetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                               size_t nvr, const fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts;
    return unsupported(instance, "fmi3SetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                size_t nvr, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return none(instance, "fmi3EvaluateDiscreteStates", 0, ""); /* there are none */
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    fmi2EventInfo info;
    fmi2Status status = fmi2NewDiscreteStates(instance, &info);
    if (status > fmi2Warning) return (fmi3Status)status;
    if (!discreteStatesNeedUpdate || !terminateSimulation || !nominalsOfContinuousStatesChanged ||
        !valuesOfContinuousStatesChanged || !nextEventTimeDefined || !nextEventTime)
        return unsupported(instance, "fmi3UpdateDiscreteStates", "an output argument is NULL");
    *discreteStatesNeedUpdate = info.newDiscreteStatesNeeded != fmi2False;
    *terminateSimulation = info.terminateSimulation != fmi2False;
    *nominalsOfContinuousStatesChanged = info.nominalsOfContinuousStatesChanged != fmi2False;
    *valuesOfContinuousStatesChanged = info.valuesOfContinuousStatesChanged != fmi2False;
    *nextEventTimeDefined = info.nextEventTimeDefined != fmi2False;
    *nextEventTime = info.nextEventTime;
    return (fmi3Status)status;
}

/* ------------------------------------------------------------- Model Exchange */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    return (fmi3Status)fmi2EnterContinuousTimeMode(instance);
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation) {
    fmi2Boolean event = fmi2False, terminate = fmi2False;
    fmi2Status status = fmi2CompletedIntegratorStep(instance, noSetFMUStatePriorToCurrentPoint,
                                                    &event, &terminate);
    if (status > fmi2Warning) return (fmi3Status)status;
    if (!enterEventMode || !terminateSimulation)
        return unsupported(instance, "fmi3CompletedIntegratorStep", "an output argument is NULL");
    *enterEventMode = event != fmi2False;
    *terminateSimulation = terminate != fmi2False;
    return (fmi3Status)status;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    return (fmi3Status)fmi2SetTime(instance, time);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    return (fmi3Status)fmi2SetContinuousStates(instance, continuousStates, nContinuousStates);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    return (fmi3Status)fmi2GetDerivatives(instance, derivatives, nContinuousStates);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators) {
    return (fmi3Status)fmi2GetEventIndicators(instance, eventIndicators, nEventIndicators);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    return (fmi3Status)fmi2GetContinuousStates(instance, continuousStates, nContinuousStates);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    return (fmi3Status)fmi2GetNominalsOfContinuousStates(instance, nominals, nContinuousStates);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    if (layerLive(instance) != fmi2OK) return fmi3Error;
    if (!nEventIndicators)
        return unsupported(instance, "fmi3GetNumberOfEventIndicators", "nEventIndicators = NULL");
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    if (layerLive(instance) != fmi2OK) return fmi3Error;
    if (!nContinuousStates)
        return unsupported(instance, "fmi3GetNumberOfContinuousStates",
                           "nContinuousStates = NULL");
    *nContinuousStates = NX;
    return fmi3OK;
}

/* ---------------------------------------------------------------- Co-Simulation */

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterStepMode",
                       "not supported: the FMU has no event mode in Co-Simulation "
                       "(hasEventMode is false)");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[],
                                    size_t nvr, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)vr; (void)nvr; (void)orders; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetOutputDerivatives",
                       "not supported (maxOutputDerivativeOrder is 0)");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    if (layerLive(instance) != fmi2OK) return fmi3Error;
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return unsupported(instance, "fmi3DoStep", "an output argument is NULL");
    fmi2Status status = fmi2DoStep(instance, currentCommunicationPoint, communicationStepSize,
                                   noSetFMUStatePriorToCurrentPoint);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = layerTime(instance);
    return (fmi3Status)status;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return unsupported(instance, "fmi3ActivateModelPartition",
                       "not supported: the FMU has no Scheduled Execution interface");
}
