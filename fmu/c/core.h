/* The version-neutral core of the FMI layer (core.c), after the Reference-FMUs'
 * cosimulation.c: the instance, the state machine with one table of allowed states per
 * function, the argument checks, the logging, the fixed-step RK4 integrator, the FMU state,
 * and the registry of live instances and FMU states with its lock.
 *
 * fmi2Functions.c and fmi3Functions.c are its two API files, equally thin: each maps its
 * API's arguments onto the core (its value references, its types, its pointer arguments,
 * checked by their own names) and describes itself in an `Api`, whose names the core's
 * messages use, so that a message names the function as its caller called it. A binary
 * compiles the core and one API file, and exports that API only (-fvisibility=hidden: no
 * name here is exported).
 *
 * Every refused call is logged (where a logger can be known to be alive) and answered
 * with Error; the instance then enters the error state, from which setting an FMU state,
 * a reset and freeing recover. An instance records the API that made it: a call through
 * the other one is refused, logged, and changes nothing (not even the machine state).
 */
#ifndef CORE_H
#define CORE_H

#include <stddef.h>

/* The status of a call: FMI 2.0's and FMI 3.0's numbering. */
typedef enum { OK = 0, Warning = 1, Discard = 2, Error = 3, Fatal = 4 } Status;

/* The interface type of an instance: fmi2Type's numbering (and FMI 3.0's order). */
typedef enum { ModelExchange = 0, CoSimulation = 1 } InterfaceType;

/* What the core calls through to the importer, set by the API file from its callbacks. */
typedef struct {
    void *(*allocate)(size_t n, size_t size); /* calloc-like */
    void (*release)(void *p);
    void *environment; /* the importer's (componentEnvironment, instanceEnvironment) */
    void (*logger)(void); /* the importer's logger, of its API's type (see Api.log); or NULL */
} Host;

/* An API as the core sees it; each API file has one. */
typedef struct {
    const char *version; /* "FMI 2.0" */
    /* Its functions and arguments that messages name. */
    const char *exitInitializationMode, *getFMUState, *deserializeFMUState;
    const char *fmuState; /* the name of the FMU state argument */
    const char *token;    /* what the instantiation token is called */
    const char *typeNames[2]; /* of the values ModelExchange and CoSimulation */
    const char *stateNames[8]; /* of the machine states, by bit (core.c's ModelState) */
    const char *realType;      /* of model.h's Real variables: "Real", "Float64" */
    /* Value references: of the first Real and the first Boolean variable, each type's
     * numbered consecutively; all variables' from firstVr to lastVr if they are unique
     * across types (firstVr > lastVr: each type numbers its own); the independent
     * variable's, if it is a variable. */
    unsigned firstReal, firstBoolean, firstVr, lastVr;
    int hasTime;
    unsigned timeVr;
    /* Whether the states may be set before initialization: FMI 3.0 declares them initial
     * exact, FMI 2.0 initial calculated (from their start parameters q0[i], qd0[i]). */
    int statesSettable;
    /* Passes one message to the importer's logger (host->logger, cast back to its type). */
    void (*log)(const Host *host, const char *instanceName, Status status,
                const char *category, const char *message);
} Api;

/* The functions of the state machine: one entry each of the table of allowed states and
 * interface types in core.c. Named after FMI 2.0's; an FMI 3.0 function has the entry of
 * the FMI 2.0 function of the same meaning (its ENTER in fmi3Functions.c). */
typedef enum {
    OP_SetDebugLogging,
    OP_SetupExperiment,
    OP_EnterInitializationMode,
    OP_ExitInitializationMode,
    OP_Terminate,
    OP_Reset,
    OP_GetReal,
    OP_GetInteger,
    OP_GetBoolean,
    OP_GetString,
    OP_SetReal,
    OP_SetInteger,
    OP_SetBoolean,
    OP_SetString,
    OP_GetFMUState,
    OP_SetFMUState,
    OP_FreeFMUState,
    OP_SerializedFMUStateSize,
    OP_SerializeFMUState,
    OP_DeserializeFMUState,
    OP_GetDirectionalDerivative,
    OP_EnterEventMode,
    OP_NewDiscreteStates,
    OP_EnterContinuousTimeMode,
    OP_CompletedIntegratorStep,
    OP_SetTime,
    OP_SetContinuousStates,
    OP_GetDerivatives,
    OP_GetEventIndicators,
    OP_GetContinuousStates,
    OP_GetNominalsOfContinuousStates,
    OP_SetRealInputDerivatives,
    OP_GetRealOutputDerivatives,
    OP_DoStep,
    OP_CancelStep,
    OP_GetStatus,
    OP_AnyState,    /* FMI 3.0's that need a live instance only (the numbers of states and
                     * event indicators, clocks of which the FMU has none, ...) */
    OP_Unsupported, /* what the FMU does not have: refused, logged, in any state */
    N_OPERATIONS
} Operation;

typedef struct Instance Instance;

#if defined(__GNUC__)
#define PRINTF_LIKE(f, a) __attribute__((format(printf, f, a)))
#else
#define PRINTF_LIKE(f, a)
#endif

/* ------------------------------------------------------------ instances and calls */

/* A new instance, or NULL (the refusal logged through host, named fn). Checks the name,
 * the type, that the FMU has it, and the token; the host must have allocate and release. */
Instance *coreInstantiate(const Api *api, const char *fn, const Host *host,
                          const char *instanceName, int type, const char *token,
                          int loggingOn);

/* Frees a live instance of this API; ignores one that is not live (freed already, or not
 * this library's), refuses, logged, one of the other API. */
void coreFreeInstance(void *c, const Api *api, const char *fn);

/* The instance `c` if the call fn (function op of the table) is allowed now, the call
 * logged; NULL if not: then the call answers Error. Refused, logged, with the error state
 * entered: a call of the other interface type or in a state the table does not allow.
 * Refused, not logged: a pointer that is not a live instance (its logger may be gone). */
Instance *coreEnter(void *c, const Api *api, Operation op, const char *fn);

/* Logs `fn: message` as an error, enters the error state; returns Error. */
Status coreFail(Instance *m, const char *fn, const char *format, ...) PRINTF_LIKE(3, 4);

/* Logs `fn: message` as an error of a call that has no instance (instantiation). */
void coreRefuse(const Api *api, const Host *host, const char *instanceName, const char *fn,
                const char *format, ...) PRINTF_LIKE(5, 6);

/* The library's lock (of its registry), for a model's own process-wide state; not to be
 * held across a call of the core. */
void coreLock(void);
void coreUnlock(void);

/* ------------------------------------------------------------------- operations */
/* Each takes an instance that coreEnter let in, and the API's name of the call for its
 * messages. Pointer arguments are not NULL where they are read or written: the API file
 * has checked them, by its own parameter names. Value references are the API's. */

Status coreSetDebugLogging(Instance *m, const char *fn, int loggingOn, size_t nCategories,
                           const char *const categories[]);
Status coreSetupExperiment(Instance *m, const char *fn, double startTime, int stopTimeDefined,
                           double stopTime);
Status coreEnterInitializationMode(Instance *m);
Status coreExitInitializationMode(Instance *m, const char *fn);
Status coreTerminate(Instance *m);
Status coreReset(Instance *m);

/* Real (Float64) variables, and the independent variable where it is one (get only). */
Status coreGetReals(Instance *m, const char *fn, const unsigned vr[], size_t nvr,
                    double value[]);
/* All checked first: a refused call sets none. */
Status coreSetReals(Instance *m, const char *fn, const unsigned vr[], size_t nvr,
                    const double value[]);
/* Boolean variables, in an array of the API's Boolean type: put and get write and read
 * its element i (0 or 1). */
Status coreGetBooleans(Instance *m, const char *fn, const unsigned vr[], size_t nvr,
                       void *value, void (*put)(void *value, size_t i, int b));
Status coreSetBooleans(Instance *m, const char *fn, const unsigned vr[], size_t nvr,
                       const void *value, int (*get)(const void *value, size_t i));
/* Variables of a type the FMU has none of: Error, logged, for any value reference. */
Status coreNone(Instance *m, const char *fn, const unsigned vr[], size_t nvr,
                const char *type);

Status coreGetFMUState(Instance *m, const char *fn, void **state);
Status coreSetFMUState(Instance *m, const char *fn, void *state);
Status coreFreeFMUState(Instance *m, const char *fn, void **state);
Status coreSerializedFMUStateSize(Instance *m, const char *fn, void *state, size_t *size);
Status coreSerializeFMUState(Instance *m, const char *fn, void *state, void *data,
                             size_t size);
Status coreDeserializeFMUState(Instance *m, const char *fn, const void *data, size_t size,
                               void **state);

/* dvUnknown = d unknowns / d knowns · dvKnown (unknowns: states, derivatives, outputs;
 * knowns: states, inputs). */
Status coreGetDirectionalDerivative(Instance *m, const char *fn, const unsigned unknowns[],
                                    size_t nUnknown, const unsigned knowns[], size_t nKnown,
                                    const double dvKnown[], double dvUnknown[]);

Status coreEnterEventMode(Instance *m);
Status coreEnterContinuousTimeMode(Instance *m);
Status coreSetTime(Instance *m, const char *fn, double time);
Status coreSetContinuousStates(Instance *m, const char *fn, const double x[], size_t nx);
Status coreGetDerivatives(Instance *m, const char *fn, double derivatives[], size_t nx);
Status coreGetEventIndicators(Instance *m, const char *fn, size_t ni);
Status coreGetContinuousStates(Instance *m, const char *fn, double x[], size_t nx);
Status coreGetNominalsOfContinuousStates(Instance *m, const char *fn, double nominals[],
                                         size_t nx);

/* One communication step, by RK4 sub-steps of internal_step. */
Status coreDoStep(Instance *m, const char *fn, double currentCommunicationPoint,
                  double communicationStepSize);

/* The instance's time. */
double coreTime(const Instance *m);

#endif
