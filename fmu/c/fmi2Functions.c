/* Generic FMI 2.0 layer: state machine, argument checks, logging, RK4 in fmi2DoStep,
 * FMU state, directional derivatives. Model Exchange and Co-Simulation.
 *
 * Everything model-specific comes through model.h. Every call that fails is logged
 * and answered with fmi2Error; the instance then enters the FMI "error" state, from
 * which fmi2SetFMUstate, fmi2Reset and fmi2FreeInstance recover.
 *
 * A registry of live instances and live FMU states (lists of the pointers this library
 * handed out) is searched before a pointer from the caller is dereferenced, so that a
 * freed instance or FMU state is refused without reading freed memory (docs/fmu.md).
 * Nothing can be logged for a freed instance: its logger and environment may be gone.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#if defined(_WIN32)
#include <windows.h>
static SRWLOCK registryLock = SRWLOCK_INIT;
#define LOCK() AcquireSRWLockExclusive(&registryLock)
#define UNLOCK() ReleaseSRWLockExclusive(&registryLock)
#else
#include <pthread.h>
static pthread_mutex_t registryLock = PTHREAD_MUTEX_INITIALIZER;
#define LOCK() pthread_mutex_lock(&registryLock)
#define UNLOCK() pthread_mutex_unlock(&registryLock)
#endif

#include "fmi2Functions.h"
#include "layer.h"
#include "model.h"

#define INSTANCE_MAGIC 0x534d4649u /* "SMFI" */
#define SNAPSHOT_MAGIC 0x33464d53u /* "SMF3": the layout of Snapshot below */

/* MAX_SUBSTEPS (config.h, from fmu/variables.py): most RK4 sub-steps one fmi2DoStep may
 * take; a step that needs more (h / internal_step above it) is refused before any work. */

typedef enum {
    Instantiated = 1 << 0,
    InitializationMode = 1 << 1,
    EventMode = 1 << 2,
    ContinuousTimeMode = 1 << 3,
    StepComplete = 1 << 4,
    StepFailed = 1 << 5,
    Terminated = 1 << 6,
    Error = 1 << 7
} ModelState;

#define ANY_STATE (Instantiated | InitializationMode | EventMode | ContinuousTimeMode | \
                   StepComplete | StepFailed | Terminated | Error)
#define INITIALIZED (InitializationMode | EventMode | ContinuousTimeMode | StepComplete | \
                     StepFailed | Terminated | Error)
#define SETTABLE (Instantiated | InitializationMode | EventMode | ContinuousTimeMode | StepComplete)
#define SETTABLE_DISCRETE (Instantiated | InitializationMode | EventMode | StepComplete)
#define BEFORE_INIT_DONE (Instantiated | InitializationMode)

/* The machine states an instance of each type can be in (fmi2Type is the index); a saved
 * state must be one of them. StepFailed is never entered: a failed step is fmi2Error. */
static const int reachableStates[2] = {
    Instantiated | InitializationMode | EventMode | ContinuousTimeMode | Terminated | Error,
    Instantiated | InitializationMode | StepComplete | Terminated | Error,
};

/* Interface types a function belongs to (bit 1 << fmi2Type). */
#define ME (1 << fmi2ModelExchange)
#define CS (1 << fmi2CoSimulation)
#define BOTH (ME | CS)

enum { LOG_EVENTS, LOG_CALLS, LOG_ERROR, N_CATEGORIES };
static const char *categoryNames[N_CATEGORIES] = {"logEvents", "logCalls", "logStatusError"};

/* Everything fmi2GetFMUstate saves and fmi2SetFMUstate restores; the serialized form is
 * these bytes (no padding: four ints, then doubles). */
typedef struct {
    unsigned magic;
    int state;
    int type;
    int stopTimeDefined;
    double time;
    double stopTime;
    double internalStep;
    /* When the inputs were last set. A model without state (a controller) is evaluated at
     * this time: its outputs are a sample of its inputs, held until they are set again
     * (a step alone does not re-evaluate it: an importer that reads the outputs between a
     * step and the next inputs gets the held sample, not a solve of stale inputs). */
    double sampleTime;
    double x[ARRAY_SIZE(NX)]; /* one unused entry where the model has none */
    double u[ARRAY_SIZE(NU)];
    double p[ARRAY_SIZE(NP)];
} Snapshot;

/* The first member of what a registry lists: its links in the registry's list. */
typedef struct Link {
    struct Link *prev, *next;
} Link;

/* An FMU state handed out as fmi2FMUstate: a node of the registry's list. */
typedef struct StateNode {
    Link link;
    fmi2CallbackFreeMemory release; /* of the instance that allocated it */
    Snapshot s;
} StateNode;

typedef struct Instance {
    Link link; /* the registry's list of live instances */
    unsigned magic;
    Snapshot s;
    fmi2Type type;
    char *instanceName;
    fmi2CallbackFunctions cb;
    fmi2Boolean loggingOn;
    fmi2Boolean category[N_CATEGORIES];
    int valuesDirty; /* xdot and y need recomputing */
    double xdot[ARRAY_SIZE(NX)];
    double y[ARRAY_SIZE(NY)];
    double stage[5][ARRAY_SIZE(NX)]; /* RK4 scratch: k1..k4 and the stage state */
    double seed[NX + NU];
    double dz[N_DIRECTIONAL];
    ModelWork work;
} Instance;

/* ------------------------------------------------------------------ the registry */

/* A list of the live instances or states, to tell a live handle from a freed or foreign
 * one without dereferencing it. */
typedef struct {
    Link *head;
} Registry;

static Registry liveInstances = {NULL};
static Registry liveStates = {NULL};

/* With the lock held. Only the list's own nodes are dereferenced, never `p`. */
static int isListed(const Registry *r, const void *p) {
    for (const Link *l = r->head; l; l = l->next)
        if ((const void *)l == p) return 1;
    return 0;
}

static int isLiveInstance(const void *p) { return isListed(&liveInstances, p); }
static int isLiveState(const void *p) { return isListed(&liveStates, p); }

static void enlist(Registry *r, Link *l) {
    LOCK();
    l->prev = NULL;
    l->next = r->head;
    if (r->head) r->head->prev = l;
    r->head = l;
    UNLOCK();
}

/* Unlinks a listed node; 0 if `p` was not listed. */
static int delist(Registry *r, const void *p) {
    LOCK();
    if (!isListed(r, p)) {
        UNLOCK();
        return 0;
    }
    Link *l = (Link *)p;
    if (l->prev) l->prev->next = l->next; else r->head = l->next;
    if (l->next) l->next->prev = l->prev;
    UNLOCK();
    return 1;
}

static int liveState(const void *p) {
    LOCK();
    int live = p != NULL && isLiveState(p);
    UNLOCK();
    return live;
}

/* --------------------------------------------------------------------- helpers */

static const char *stateName(int state) {
    switch (state) {
    case Instantiated: return "instantiated";
    case InitializationMode: return "initializationMode";
    case EventMode: return "eventMode";
    case ContinuousTimeMode: return "continuousTimeMode";
    case StepComplete: return "stepComplete";
    case StepFailed: return "stepFailed";
    case Terminated: return "terminated";
    case Error: return "error";
    default: return "unknown";
    }
}

static const char *typeName(int type) {
    return type == fmi2CoSimulation ? "Co-Simulation" : "Model Exchange";
}

static void logMessage(Instance *m, fmi2Status status, int category, const char *fmt,
                       va_list args) {
    char buffer[1024];
    int always = (category == LOG_ERROR);
    if (!m->cb.logger || !(always || (m->loggingOn && m->category[category]))) return;
    vsnprintf(buffer, sizeof buffer, fmt, args);
    m->cb.logger(m->cb.componentEnvironment, m->instanceName, status, categoryNames[category],
                 "%s", buffer);
}

static void logAt(Instance *m, int category, const char *fmt, ...) {
    va_list args;
    va_start(args, fmt);
    logMessage(m, fmi2OK, category, fmt, args);
    va_end(args);
}

/* Logs an error, moves the instance to the error state and returns fmi2Error. */
static fmi2Status fail(Instance *m, const char *fn, const char *fmt, ...) {
    char buffer[900];
    va_list args;
    va_start(args, fmt);
    vsnprintf(buffer, sizeof buffer, fmt, args);
    va_end(args);
    if (m->cb.logger)
        m->cb.logger(m->cb.componentEnvironment, m->instanceName, fmi2Error,
                     categoryNames[LOG_ERROR], "%s: %s", fn, buffer);
    m->s.state = Error;
    return fmi2Error;
}

/* Checks the instance pointer (against the registry), the instance's type and the
 * state; logs the call. */
static fmi2Status enter(fmi2Component c, const char *fn, int types, int allowed) {
    if (c == NULL) return fmi2Error;
    LOCK();
    int live = isLiveInstance(c);
    UNLOCK();
    if (!live) return fmi2Error; /* freed or never ours: no logger known to be alive */
    Instance *m = (Instance *)c;
    if (m->magic != INSTANCE_MAGIC) return fmi2Error;
    if (!(types & (1 << m->type)))
        return fail(m, fn, "not a %s instance", typeName(types == ME ? fmi2ModelExchange
                                                                      : fmi2CoSimulation));
    if (!(m->s.state & allowed))
        return fail(m, fn, "illegal call in state %s", stateName(m->s.state));
    logAt(m, LOG_CALLS, "%s", fn);
    return fmi2OK;
}

#define ENTER_FOR(fn, types, allowed)                                                \
    Instance *m = (Instance *)c;                                                     \
    do {                                                                             \
        fmi2Status st_ = enter(c, fn, types, allowed);                               \
        if (st_ != fmi2OK) return st_;                                               \
    } while (0)
#define ENTER(fn, allowed) ENTER_FOR(fn, BOTH, allowed)
#define ENTER_ME(fn, allowed) ENTER_FOR(fn, ME, allowed)
#define ENTER_CS(fn, allowed) ENTER_FOR(fn, CS, allowed)

#define REQUIRE_ARRAY(fn, ptr, n)                                                    \
    do {                                                                             \
        if ((n) > 0 && (ptr) == NULL) return fail(m, fn, "%s = NULL", #ptr);         \
    } while (0)

static void setStartValues(Instance *m) {
    memset(&m->s, 0, sizeof m->s);
    m->s.magic = SNAPSHOT_MAGIC;
    m->s.state = Instantiated;
    m->s.type = m->type;
    for (int i = 0; i < N_REAL; i++) {
        const VariableInfo *v = &modelRealVariables[i];
        switch (v->kind) {
        case KIND_STATE: m->s.x[v->index] = v->start; break;
        case KIND_INPUT: m->s.u[v->index] = v->start; break;
        case KIND_PARAMETER: m->s.p[v->index] = v->start; break;
        case KIND_INTERNAL_STEP: m->s.internalStep = v->start; break;
        default: break;
        }
    }
    for (int i = 0; i < N_BOOLEAN; i++)
        m->s.p[modelBooleanVariables[i].index] = modelBooleanVariables[i].start;
    m->valuesDirty = 1;
    model_reset(&m->work);
}

static int allFinite(const double *v, int n) {
    for (int i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* Slack for comparisons with the stop time (round-off of t accumulated by the master). */
static double timeSlack(double t) { return 1e-9 * fmax(1.0, fabs(t)); }

/* The time the model is evaluated at: the sample's for a model without state. */
static double evaluationTime(const Instance *m) {
    return NX == 0 ? m->s.sampleTime : m->s.time;
}

/* Recomputes xdot and y if a state, input or parameter changed; 0 on success. */
static int updateValues(Instance *m) {
    if (!m->valuesDirty) return 0;
    double t = evaluationTime(m);
    if (model_derivatives(&m->work, t, m->s.x, m->s.u, m->s.p, m->xdot) ||
        model_outputs(&m->work, t, m->s.x, m->s.u, m->s.p, m->y))
        return 1;
    if (!allFinite(m->xdot, NX) || !allFinite(m->y, NY)) return 1;
    m->valuesDirty = 0;
    return 0;
}

/* The value a Real variable of the state, input, parameter or internal-step kind has in s;
 * NULL for the calculated kinds. */
static const double *snapshotValue(const Snapshot *s, const VariableInfo *v) {
    switch (v->kind) {
    case KIND_STATE: return &s->x[v->index];
    case KIND_INPUT: return &s->u[v->index];
    case KIND_PARAMETER: return &s->p[v->index];
    case KIND_INTERNAL_STEP: return &s->internalStep;
    default: return NULL;
    }
}

static const char *fieldName(const VariableInfo *v, char *buffer, size_t size) {
    static const char *arrays[] = {"x", "", "", "u", "p", "", ""};
    if (v->kind == KIND_INTERNAL_STEP) snprintf(buffer, size, "internalStep (%s)", v->name);
    else snprintf(buffer, size, "%s[%d] (%s)", arrays[v->kind], v->index, v->name);
    return buffer;
}

/* Checks a saved state field by field before anything of it is used: the machine state
 * and the type fit this instance, the time and stop time are finite and consistent, and
 * every value is finite and within its variable's min/max (the table modelDescription.xml
 * is written from). Logs the first field that is wrong and returns fmi2Error. */
static fmi2Status validateSnapshot(Instance *m, const char *fn, const Snapshot *s) {
    char field[64];
    if (s->magic != SNAPSHOT_MAGIC)
        return fail(m, fn, "the bytes are not a state of this FMU (magic 0x%08x, expected 0x%08x)",
                    s->magic, SNAPSHOT_MAGIC);
    if (s->type != fmi2ModelExchange && s->type != fmi2CoSimulation)
        return fail(m, fn, "state field type = %d is not fmi2ModelExchange (0) or "
                    "fmi2CoSimulation (1)", s->type);
    if (s->type != (int)m->type)
        return fail(m, fn, "state field type = %d: a state of a %s instance, this is a %s "
                    "instance", s->type, typeName(s->type), typeName(m->type));
    if (strcmp(stateName(s->state), "unknown") == 0)
        return fail(m, fn, "state field state = %d is not a machine state", s->state);
    if (!(s->state & reachableStates[m->type]))
        return fail(m, fn, "state field state = %s is not a state of a %s instance",
                    stateName(s->state), typeName(m->type));
    if (s->stopTimeDefined != 0 && s->stopTimeDefined != 1)
        return fail(m, fn, "state field stopTimeDefined = %d is not 0 or 1", s->stopTimeDefined);
    if (!isfinite(s->time))
        return fail(m, fn, "state field time = %g is not finite", s->time);
    if (!isfinite(s->stopTime))
        return fail(m, fn, "state field stopTime = %g is not finite", s->stopTime);
    if (!isfinite(s->sampleTime))
        return fail(m, fn, "state field sampleTime = %g is not finite", s->sampleTime);
    if (NX == 0 && s->sampleTime > s->time + timeSlack(s->time))
        return fail(m, fn, "state field sampleTime = %.17g is after time = %.17g",
                    s->sampleTime, s->time);
    /* Co-Simulation never steps past stopTime; Model Exchange may be set past it. */
    if (s->type == fmi2CoSimulation && s->stopTimeDefined &&
        s->time > s->stopTime + timeSlack(s->stopTime))
        return fail(m, fn, "state field time = %.17g is past stopTime = %.17g", s->time,
                    s->stopTime);
    for (int i = 0; i < N_REAL; i++) {
        const VariableInfo *v = &modelRealVariables[i];
        const double *value = snapshotValue(s, v);
        if (value == NULL) continue;
        if (!isfinite(*value))
            return fail(m, fn, "state field %s = %g is not finite",
                        fieldName(v, field, sizeof field), *value);
        if (*value < v->min || *value > v->max)
            return fail(m, fn, "state field %s = %g is outside [%g, %g]",
                        fieldName(v, field, sizeof field), *value, v->min, v->max);
    }
    for (int i = 0; i < N_BOOLEAN; i++) {
        const VariableInfo *v = &modelBooleanVariables[i];
        double value = s->p[v->index];
        if (value != 0.0 && value != 1.0)
            return fail(m, fn, "state field p[%d] (%s) = %g is not a Boolean (0 or 1)",
                        v->index, v->name, value);
    }
    return fmi2OK;
}

/* ---------------------------------------------------------------- common functions */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    ENTER("fmi2SetDebugLogging", ANY_STATE);
    REQUIRE_ARRAY("fmi2SetDebugLogging", categories, nCategories);
    for (size_t i = 0; i < nCategories; i++) {
        int known = 0;
        for (int k = 0; k < N_CATEGORIES; k++)
            if (categories[i] && strcmp(categories[i], categoryNames[k]) == 0) known = 1;
        if (!known)
            return fail(m, "fmi2SetDebugLogging", "unknown log category \"%s\"",
                        categories[i] ? categories[i] : "(null)");
    }
    m->loggingOn = loggingOn;
    for (int k = 0; k < N_CATEGORIES; k++) {
        if (nCategories == 0) m->category[k] = loggingOn;
        for (size_t i = 0; i < nCategories; i++)
            if (strcmp(categories[i], categoryNames[k]) == 0) m->category[k] = loggingOn;
    }
    return fmi2OK;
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
    const char *name = instanceName ? instanceName : "(null)";
#define REFUSE(...)                                                                    \
    do {                                                                               \
        if (functions->logger)                                                         \
            functions->logger(functions->componentEnvironment, name, fmi2Error,        \
                              "logStatusError", __VA_ARGS__);                          \
        return NULL;                                                                   \
    } while (0)
    if (instanceName == NULL || instanceName[0] == '\0')
        REFUSE("fmi2Instantiate: instanceName must be a non-empty string");
    if (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation)
        REFUSE("fmi2Instantiate: unknown fmuType %d", (int)fmuType);
    if (fmuType == fmi2ModelExchange && !HAS_MODEL_EXCHANGE)
        REFUSE("fmi2Instantiate: %s is a Co-Simulation FMU only (no Model Exchange)",
               MODEL_IDENTIFIER);
    if (fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0)
        REFUSE("fmi2Instantiate: GUID \"%s\" does not match this FMU's \"%s\"",
               fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
    Instance *m = functions->allocateMemory(1, sizeof(Instance));
    if (m == NULL) REFUSE("fmi2Instantiate: out of memory");
    memset(m, 0, sizeof *m); /* allocateMemory is calloc-like, but do not rely on it */
    m->cb = *functions;
    m->instanceName = functions->allocateMemory(strlen(instanceName) + 1, 1);
    const char *why = "out of memory";
    if (m->instanceName == NULL || model_work_alloc(&m->work, functions->allocateMemory, &why)) {
        model_work_free(&m->work, functions->freeMemory);
        functions->freeMemory(m->instanceName);
        functions->freeMemory(m);
        REFUSE("fmi2Instantiate: %s", why);
    }
#undef REFUSE
    strcpy(m->instanceName, instanceName);
    m->magic = INSTANCE_MAGIC;
    m->type = fmuType;
    m->loggingOn = loggingOn;
    for (int k = 0; k < N_CATEGORIES; k++) m->category[k] = loggingOn;
    setStartValues(m);
    enlist(&liveInstances, &m->link);
    logAt(m, LOG_EVENTS, "instantiated %s as %s", MODEL_IDENTIFIER,
          fmuType == fmi2CoSimulation ? "CoSimulation" : "ModelExchange");
    return m;
}

/* FMU states outlive the instance that made them (another instance may set, serialize or
 * free them); they are freed by fmi2FreeFMUstate only. */
void fmi2FreeInstance(fmi2Component c) {
    if (c == NULL || !delist(&liveInstances, c)) return; /* freed already, or not ours */
    Instance *m = (Instance *)c;
    logAt(m, LOG_CALLS, "fmi2FreeInstance");
    fmi2CallbackFreeMemory release = m->cb.freeMemory;
    model_work_free(&m->work, release);
    release(m->instanceName);
    m->magic = 0;
    release(m);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    ENTER("fmi2SetupExperiment", Instantiated);
    (void)toleranceDefined;
    (void)tolerance;
    if (!isfinite(startTime))
        return fail(m, "fmi2SetupExperiment", "startTime = %g is not finite", startTime);
    if (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime))
        return fail(m, "fmi2SetupExperiment", "stopTime = %g must be finite and >= startTime = %g",
                    stopTime, startTime);
    m->s.time = m->s.sampleTime = startTime;
    m->valuesDirty = 1;
    m->s.stopTimeDefined = stopTimeDefined ? 1 : 0;
    m->s.stopTime = stopTimeDefined ? stopTime : 0.0; /* unused then; kept finite */
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    ENTER("fmi2EnterInitializationMode", Instantiated);
    m->s.state = InitializationMode;
    logAt(m, LOG_EVENTS, "entered initialization mode at t = %g", m->s.time);
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    ENTER("fmi2ExitInitializationMode", InitializationMode);
    /* A model with memory is evaluated only when asked: an evaluation here, of inputs
     * perhaps not yet set, would be remembered (the QP's solver set up on it); what it
     * gave in initialization mode stands. */
    if (!MODEL_HAS_MEMORY) m->valuesDirty = 1;
    if (!MODEL_HAS_MEMORY && updateValues(m))
        return fail(m, "fmi2ExitInitializationMode",
                    "the equations give non-finite values at the initial state");
    m->s.state = m->type == fmi2CoSimulation ? StepComplete : EventMode;
    logAt(m, LOG_EVENTS, "initialized, now in %s", stateName(m->s.state));
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    ENTER("fmi2Terminate", EventMode | ContinuousTimeMode | StepComplete | StepFailed);
    m->s.state = Terminated;
    logAt(m, LOG_EVENTS, "terminated at t = %g", m->s.time);
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    ENTER("fmi2Reset", ANY_STATE);
    setStartValues(m);
    logAt(m, LOG_EVENTS, "reset to the start values");
    return fmi2OK;
}

/* ------------------------------------------------------------------ get and set */

static fmi2Status checkVrs(Instance *m, const char *fn, const fmi2ValueReference vr[],
                           size_t nvr, unsigned count) {
    for (size_t i = 0; i < nvr; i++)
        if (vr[i] >= count)
            return fail(m, fn, "unknown value reference %u", (unsigned)vr[i]);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    ENTER("fmi2GetReal", INITIALIZED);
    REQUIRE_ARRAY("fmi2GetReal", vr, nvr);
    REQUIRE_ARRAY("fmi2GetReal", value, nvr);
    if (checkVrs(m, "fmi2GetReal", vr, nvr, N_REAL) != fmi2OK) return fmi2Error;
    int needValues = 0;
    for (size_t i = 0; i < nvr; i++) {
        VariableKind k = modelRealVariables[vr[i]].kind;
        needValues |= (k == KIND_DERIVATIVE || k == KIND_OUTPUT);
    }
    if (needValues && updateValues(m))
        return fail(m, "fmi2GetReal", "the equations give non-finite values at t = %g",
                    m->s.time);
    for (size_t i = 0; i < nvr; i++) {
        const VariableInfo *v = &modelRealVariables[vr[i]];
        switch (v->kind) {
        case KIND_STATE: value[i] = m->s.x[v->index]; break;
        case KIND_DERIVATIVE: value[i] = m->xdot[v->index]; break;
        case KIND_OUTPUT: value[i] = m->y[v->index]; break;
        case KIND_INPUT: value[i] = m->s.u[v->index]; break;
        case KIND_PARAMETER: value[i] = m->s.p[v->index]; break;
        case KIND_INTERNAL_STEP: value[i] = m->s.internalStep; break;
        case KIND_CONSTANT: value[i] = v->start; break;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    ENTER("fmi2GetInteger", INITIALIZED);
    REQUIRE_ARRAY("fmi2GetInteger", vr, nvr);
    REQUIRE_ARRAY("fmi2GetInteger", value, nvr);
    return checkVrs(m, "fmi2GetInteger", vr, nvr, 0);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    ENTER("fmi2GetBoolean", INITIALIZED);
    REQUIRE_ARRAY("fmi2GetBoolean", vr, nvr);
    REQUIRE_ARRAY("fmi2GetBoolean", value, nvr);
    if (checkVrs(m, "fmi2GetBoolean", vr, nvr, N_BOOLEAN) != fmi2OK) return fmi2Error;
    for (size_t i = 0; i < nvr; i++)
        value[i] = m->s.p[modelBooleanVariables[vr[i]].index] != 0.0 ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    ENTER("fmi2GetString", INITIALIZED);
    REQUIRE_ARRAY("fmi2GetString", vr, nvr);
    REQUIRE_ARRAY("fmi2GetString", value, nvr);
    return checkVrs(m, "fmi2GetString", vr, nvr, 0);
}

/* May variable v be set now? Returns NULL if so, else the reason. */
static const char *settableReason(const Instance *m, const VariableInfo *v) {
    switch (v->kind) {
    case KIND_DERIVATIVE:
    case KIND_OUTPUT: return "is calculated by the FMU and cannot be set";
    case KIND_CONSTANT: return "is a constant compiled into the FMU and cannot be set";
    case KIND_INPUT: return NULL;
    default:
        return (m->s.state & BEFORE_INIT_DONE)
                   ? NULL
                   : "can only be set before fmi2ExitInitializationMode";
    }
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    ENTER("fmi2SetReal", SETTABLE);
    REQUIRE_ARRAY("fmi2SetReal", vr, nvr);
    REQUIRE_ARRAY("fmi2SetReal", value, nvr);
    if (checkVrs(m, "fmi2SetReal", vr, nvr, N_REAL) != fmi2OK) return fmi2Error;
    /* Check everything first, so that a refused call changes nothing. */
    for (size_t i = 0; i < nvr; i++) {
        const VariableInfo *v = &modelRealVariables[vr[i]];
        const char *reason = settableReason(m, v);
        if (reason) return fail(m, "fmi2SetReal", "%s (vr %u) %s", v->name, vr[i], reason);
        if (!isfinite(value[i]))
            return fail(m, "fmi2SetReal", "%s (vr %u) = %g is not finite", v->name, vr[i],
                        value[i]);
        if (value[i] < v->min || value[i] > v->max)
            return fail(m, "fmi2SetReal", "%s (vr %u) = %g is outside [%g, %g]", v->name, vr[i],
                        value[i], v->min, v->max);
    }
    for (size_t i = 0; i < nvr; i++) {
        const VariableInfo *v = &modelRealVariables[vr[i]];
        switch (v->kind) {
        case KIND_STATE: m->s.x[v->index] = value[i]; break;
        case KIND_INPUT: /* the same value at the same time changes nothing */
            if (m->s.u[v->index] != value[i] || m->s.sampleTime != m->s.time)
                m->valuesDirty = 1;
            m->s.u[v->index] = value[i];
            m->s.sampleTime = m->s.time;
            continue;
        case KIND_PARAMETER: m->s.p[v->index] = value[i]; break;
        case KIND_INTERNAL_STEP: m->s.internalStep = value[i]; break;
        default: break;
        }
        m->valuesDirty = 1;
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    ENTER("fmi2SetInteger", SETTABLE_DISCRETE);
    REQUIRE_ARRAY("fmi2SetInteger", vr, nvr);
    REQUIRE_ARRAY("fmi2SetInteger", value, nvr);
    return checkVrs(m, "fmi2SetInteger", vr, nvr, 0);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    ENTER("fmi2SetBoolean", SETTABLE_DISCRETE);
    REQUIRE_ARRAY("fmi2SetBoolean", vr, nvr);
    REQUIRE_ARRAY("fmi2SetBoolean", value, nvr);
    if (checkVrs(m, "fmi2SetBoolean", vr, nvr, N_BOOLEAN) != fmi2OK) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        const char *reason = settableReason(m, &modelBooleanVariables[vr[i]]);
        if (reason)
            return fail(m, "fmi2SetBoolean", "%s (vr %u) %s", modelBooleanVariables[vr[i]].name,
                        vr[i], reason);
    }
    for (size_t i = 0; i < nvr; i++)
        m->s.p[modelBooleanVariables[vr[i]].index] = value[i] ? 1.0 : 0.0;
    m->valuesDirty = 1;
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    ENTER("fmi2SetString", SETTABLE_DISCRETE);
    REQUIRE_ARRAY("fmi2SetString", vr, nvr);
    REQUIRE_ARRAY("fmi2SetString", value, nvr);
    return checkVrs(m, "fmi2SetString", vr, nvr, 0);
}

/* ------------------------------------------------------------------- FMU state */

/* A new FMU state (allocated with this instance's allocator and registered), or NULL. */
static StateNode *newState(Instance *m) {
    StateNode *s = m->cb.allocateMemory(1, sizeof(StateNode));
    if (s == NULL) return NULL;
    memset(s, 0, sizeof *s);
    s->release = m->cb.freeMemory;
    enlist(&liveStates, &s->link);
    return s;
}

#define NO_FMU_STATE "not supported (canGetAndSetFMUstate is false): the outputs depend on " \
                     "earlier evaluations (the solver's warm start), which a state does not hold"
#define NOT_LIVE "is not a live FMU state of this FMU (already freed, or not made by " \
                 "fmi2GetFMUstate or fmi2DeSerializeFMUstate)"

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    ENTER("fmi2GetFMUstate", ANY_STATE);
    REQUIRE_ARRAY("fmi2GetFMUstate", FMUstate, 1);
    if (MODEL_HAS_MEMORY) return fail(m, "fmi2GetFMUstate", NO_FMU_STATE);
    StateNode *s = *FMUstate;
    if (s == NULL) {
        s = newState(m);
        if (s == NULL) return fail(m, "fmi2GetFMUstate", "out of memory");
        *FMUstate = s;
    } else if (!liveState(s)) {
        return fail(m, "fmi2GetFMUstate", "*FMUstate = %p " NOT_LIVE, (void *)s);
    }
    s->s = m->s;
    logAt(m, LOG_EVENTS, "saved the FMU state at t = %g", m->s.time);
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    ENTER("fmi2SetFMUstate", ANY_STATE);
    if (FMUstate == NULL) return fail(m, "fmi2SetFMUstate", "FMUstate = NULL");
    if (!liveState(FMUstate))
        return fail(m, "fmi2SetFMUstate", "FMUstate = %p " NOT_LIVE, FMUstate);
    const Snapshot *s = &((const StateNode *)FMUstate)->s;
    if (validateSnapshot(m, "fmi2SetFMUstate", s) != fmi2OK) return fmi2Error;
    m->s = *s;
    m->valuesDirty = 1;
    logAt(m, LOG_EVENTS, "restored the FMU state of t = %g (%s)", m->s.time,
          stateName(m->s.state));
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    ENTER("fmi2FreeFMUstate", ANY_STATE);
    REQUIRE_ARRAY("fmi2FreeFMUstate", FMUstate, 1);
    StateNode *s = *FMUstate;
    if (s == NULL) return fmi2OK;
    if (!delist(&liveStates, s))
        return fail(m, "fmi2FreeFMUstate", "*FMUstate = %p " NOT_LIVE, (void *)s);
    s->s.magic = 0;
    s->release(s);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    ENTER("fmi2SerializedFMUstateSize", ANY_STATE);
    REQUIRE_ARRAY("fmi2SerializedFMUstateSize", size, 1);
    if (!liveState(FMUstate))
        return fail(m, "fmi2SerializedFMUstateSize", "FMUstate = %p " NOT_LIVE, FMUstate);
    *size = sizeof(Snapshot);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte data[],
                                 size_t size) {
    ENTER("fmi2SerializeFMUstate", ANY_STATE);
    REQUIRE_ARRAY("fmi2SerializeFMUstate", data, 1);
    if (!liveState(FMUstate))
        return fail(m, "fmi2SerializeFMUstate", "FMUstate = %p " NOT_LIVE, FMUstate);
    if (size < sizeof(Snapshot))
        return fail(m, "fmi2SerializeFMUstate", "size = %zu, needs %zu", size, sizeof(Snapshot));
    memcpy(data, &((const StateNode *)FMUstate)->s, sizeof(Snapshot));
    return fmi2OK;
}

/* The bytes are checked field by field (validateSnapshot) for this instance before they
 * become an FMU state: a state that fmi2SetFMUstate would refuse is not made. */
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate) {
    static const char *fn = "fmi2DeSerializeFMUstate";
    ENTER(fn, ANY_STATE);
    if (MODEL_HAS_MEMORY) return fail(m, fn, NO_FMU_STATE);
    REQUIRE_ARRAY(fn, serializedState, 1);
    REQUIRE_ARRAY(fn, FMUstate, 1);
    Snapshot incoming;
    if (size != sizeof(Snapshot))
        return fail(m, fn, "size = %zu, a state of this FMU has %zu", size, sizeof(Snapshot));
    memcpy(&incoming, serializedState, sizeof incoming);
    if (validateSnapshot(m, fn, &incoming) != fmi2OK) return fmi2Error;
    StateNode *s = *FMUstate;
    if (s == NULL) {
        s = newState(m);
        if (s == NULL) return fail(m, fn, "out of memory");
        *FMUstate = s;
    } else if (!liveState(s)) {
        return fail(m, fn, "*FMUstate = %p " NOT_LIVE, (void *)s);
    }
    s->s = incoming;
    return fmi2OK;
}

/* ----------------------------------------------------------- directional derivative */

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    static const char *fn = "fmi2GetDirectionalDerivative";
    ENTER(fn, INITIALIZED);
    if (!PROVIDES_DIRECTIONAL_DERIVATIVE)
        return fail(m, fn, "not supported (providesDirectionalDerivative is false)");
    REQUIRE_ARRAY(fn, vUnknown_ref, nUnknown);
    REQUIRE_ARRAY(fn, dvUnknown, nUnknown);
    REQUIRE_ARRAY(fn, vKnown_ref, nKnown);
    REQUIRE_ARRAY(fn, dvKnown, nKnown);
    if (checkVrs(m, fn, vUnknown_ref, nUnknown, N_REAL) != fmi2OK ||
        checkVrs(m, fn, vKnown_ref, nKnown, N_REAL) != fmi2OK)
        return fmi2Error;
    int rowOffset[] = {0, NX, 2 * NX, -1, -1, -1, -1};
    int colOffset[] = {0, -1, -1, NX, -1, -1, -1};
    memset(m->seed, 0, sizeof m->seed);
    for (size_t i = 0; i < nUnknown; i++)
        if (rowOffset[modelRealVariables[vUnknown_ref[i]].kind] < 0)
            return fail(m, fn, "unknown %s must be a state, derivative or output",
                        modelRealVariables[vUnknown_ref[i]].name);
    for (size_t j = 0; j < nKnown; j++) {
        const VariableInfo *k = &modelRealVariables[vKnown_ref[j]];
        if (colOffset[k->kind] < 0)
            return fail(m, fn, "known %s must be a state or an input", k->name);
        if (!isfinite(dvKnown[j]))
            return fail(m, fn, "dvKnown[%zu] = %g is not finite", j, dvKnown[j]);
        m->seed[colOffset[k->kind] + k->index] += dvKnown[j];
    }
    if (model_directional(&m->work, evaluationTime(m), m->s.x, m->s.u, m->s.p, m->seed, m->seed + NX, m->dz) ||
        !allFinite(m->dz, N_DIRECTIONAL))
        return fail(m, fn, "the derivative is not finite at t = %g", m->s.time);
    for (size_t i = 0; i < nUnknown; i++) {
        const VariableInfo *u = &modelRealVariables[vUnknown_ref[i]];
        dvUnknown[i] = m->dz[rowOffset[u->kind] + u->index];
    }
    return fmi2OK;
}

/* ------------------------------------------------------------- Model Exchange */
/* The allowed states follow the FMI 2.0 state tables (sections 3.2.3 and 4.2.4), as the
 * Reference FMUs encode them; each of these is refused on a Co-Simulation instance. */

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    ENTER_ME("fmi2EnterEventMode", EventMode | ContinuousTimeMode);
    m->s.state = EventMode;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo) {
    ENTER_ME("fmi2NewDiscreteStates", EventMode);
    REQUIRE_ARRAY("fmi2NewDiscreteStates", eventInfo, 1);
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = fmi2False;
    eventInfo->nextEventTimeDefined = fmi2False;
    eventInfo->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    ENTER_ME("fmi2EnterContinuousTimeMode", EventMode);
    m->s.state = ContinuousTimeMode;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c,
                                       fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation) {
    ENTER_ME("fmi2CompletedIntegratorStep", ContinuousTimeMode);
    (void)noSetFMUStatePriorToCurrentPoint;
    REQUIRE_ARRAY("fmi2CompletedIntegratorStep", enterEventMode, 1);
    REQUIRE_ARRAY("fmi2CompletedIntegratorStep", terminateSimulation, 1);
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    ENTER_ME("fmi2SetTime", EventMode | ContinuousTimeMode);
    /* Not checked against stopTime: integrators (CVODE) evaluate past the end. */
    if (!isfinite(time)) return fail(m, "fmi2SetTime", "time = %g is not finite", time);
    m->s.time = time;
    m->valuesDirty = 1; /* outputs may depend on t */
    return fmi2OK;
}

static fmi2Status checkSize(Instance *m, const char *fn, size_t n, size_t expected) {
    if (n != expected) return fail(m, fn, "size %zu, the FMU has %zu", n, expected);
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    ENTER_ME("fmi2SetContinuousStates", ContinuousTimeMode);
    REQUIRE_ARRAY("fmi2SetContinuousStates", x, nx);
    if (checkSize(m, "fmi2SetContinuousStates", nx, NX) != fmi2OK) return fmi2Error;
    for (size_t i = 0; i < nx; i++)
        if (!isfinite(x[i]))
            return fail(m, "fmi2SetContinuousStates", "x[%zu] = %g is not finite", i, x[i]);
    memcpy(m->s.x, x, NX * sizeof(double));
    m->valuesDirty = 1;
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    ENTER_ME("fmi2GetDerivatives", EventMode | ContinuousTimeMode | Terminated | Error);
    REQUIRE_ARRAY("fmi2GetDerivatives", derivatives, nx);
    if (checkSize(m, "fmi2GetDerivatives", nx, NX) != fmi2OK) return fmi2Error;
    if (updateValues(m))
        return fail(m, "fmi2GetDerivatives", "the derivatives are not finite at t = %g",
                    m->s.time);
    memcpy(derivatives, m->xdot, NX * sizeof(double));
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    ENTER_ME("fmi2GetEventIndicators",
             InitializationMode | EventMode | ContinuousTimeMode | Terminated | Error);
    (void)eventIndicators;
    return checkSize(m, "fmi2GetEventIndicators", ni, 0);
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    ENTER_ME("fmi2GetContinuousStates",
             InitializationMode | EventMode | ContinuousTimeMode | Terminated | Error);
    REQUIRE_ARRAY("fmi2GetContinuousStates", x, nx);
    if (checkSize(m, "fmi2GetContinuousStates", nx, NX) != fmi2OK) return fmi2Error;
    memcpy(x, m->s.x, NX * sizeof(double));
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    ENTER_ME("fmi2GetNominalsOfContinuousStates",
             Instantiated | EventMode | ContinuousTimeMode | Terminated | Error);
    REQUIRE_ARRAY("fmi2GetNominalsOfContinuousStates", x_nominal, nx);
    if (checkSize(m, "fmi2GetNominalsOfContinuousStates", nx, NX) != fmi2OK) return fmi2Error;
    for (size_t i = 0; i < nx; i++) x_nominal[i] = 1.0;
    return fmi2OK;
}

/* --------------------------------------------------------------- Co-Simulation */
/* Each of these is refused on a Model Exchange instance. */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    ENTER_CS("fmi2SetRealInputDerivatives", Instantiated | InitializationMode | StepComplete);
    (void)vr; (void)nvr; (void)order; (void)value;
    return fail(m, "fmi2SetRealInputDerivatives",
                "not supported (canInterpolateInputs is false): inputs are held over a step");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    ENTER_CS("fmi2GetRealOutputDerivatives", StepComplete | StepFailed | Terminated | Error);
    (void)vr; (void)nvr; (void)order; (void)value;
    return fail(m, "fmi2GetRealOutputDerivatives",
                "not supported (maxOutputDerivativeOrder is 0)");
}

/* One RK4 step of length dt from m->s.x at time t, the inputs held; 0 on success. */
static int rk4(Instance *m, double t, double dt) {
    double (*k)[ARRAY_SIZE(NX)] = m->stage;
    double *xs = m->stage[4];
    static const double weight[3] = {0.5, 0.5, 1.0};
    if (model_derivatives(&m->work, t, m->s.x, m->s.u, m->s.p, k[0])) return 1;
    for (int s = 0; s < 3; s++) {
        for (int i = 0; i < NX; i++) xs[i] = m->s.x[i] + weight[s] * dt * k[s][i];
        if (model_derivatives(&m->work, t + weight[s] * dt, xs, m->s.u, m->s.p,
                              k[s + 1]))
            return 1;
    }
    for (int i = 0; i < NX; i++)
        xs[i] = m->s.x[i] + dt / 6.0 * (k[0][i] + 2.0 * k[1][i] + 2.0 * k[2][i] + k[3][i]);
    if (!allFinite(xs, NX)) return 1;
    memcpy(m->s.x, xs, sizeof m->s.x);
    return 0;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentCommunicationPoint) {
    static const char *fn = "fmi2DoStep";
    ENTER_CS(fn, StepComplete);
    (void)noSetFMUStatePriorToCurrentCommunicationPoint;
    double t = currentCommunicationPoint, h = communicationStepSize;
    if (!(isfinite(h) && h > 0.0))
        return fail(m, fn, "communicationStepSize = %g must be finite and > 0", h);
    if (!isfinite(t) || fabs(t - m->s.time) > timeSlack(m->s.time))
        return fail(m, fn, "currentCommunicationPoint = %.17g does not match the FMU's time %.17g",
                    t, m->s.time);
    if (!isfinite(t + h))
        return fail(m, fn, "the step to t + h = %g would make the time non-finite", t + h);
    if (m->s.stopTimeDefined && t + h > m->s.stopTime + timeSlack(m->s.stopTime))
        return fail(m, fn, "the step to %g passes stopTime = %g", t + h, m->s.stopTime);
    if (NX == 0) { /* no state to integrate: the step only advances the time */
        m->s.time = t + h;
        return fmi2OK;
    }
    /* The sub-step count is compared with the bound as a double, before it is converted:
     * h / internal_step may exceed any integer type (or be inf for h near DBL_MAX). */
    double substeps = ceil(h / m->s.internalStep * (1.0 - 1e-12));
    if (!(substeps <= (double)MAX_SUBSTEPS))
        return fail(m, fn, "communicationStepSize = %g needs %.3g RK4 sub-steps of internal_step "
                    "= %g, more than the %ld allowed in one step (MAX_SUBSTEPS): take shorter "
                    "steps or a larger internal_step", h, substeps, m->s.internalStep,
                    MAX_SUBSTEPS);
    long n = substeps < 1.0 ? 1 : (long)substeps;
    double x0[ARRAY_SIZE(NX)];
    memcpy(x0, m->s.x, sizeof x0);
    for (long i = 0; i < n; i++) {
        if (rk4(m, t + (double)i * (h / (double)n), h / (double)n)) {
            memcpy(m->s.x, x0, sizeof x0);
            return fail(m, fn, "the state became non-finite in the step from t = %g; "
                        "the step was not taken", t);
        }
    }
    m->s.time = t + h;
    m->valuesDirty = 1;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    ENTER_CS("fmi2CancelStep", ANY_STATE);
    return fail(m, "fmi2CancelStep", "no step is in progress: fmi2DoStep never returns "
                "fmi2Pending (FMI 2.0 allows fmi2CancelStep only in stepInProgress)");
}

#define STATUS_STATES (StepComplete | StepFailed | Terminated)

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    ENTER_CS("fmi2GetStatus", STATUS_STATES);
    (void)value;
    return fail(m, "fmi2GetStatus", "status kind %d is not provided (no asynchronous steps)",
                (int)s);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    ENTER_CS("fmi2GetRealStatus", STATUS_STATES);
    REQUIRE_ARRAY("fmi2GetRealStatus", value, 1);
    if (s != fmi2LastSuccessfulTime)
        return fail(m, "fmi2GetRealStatus", "status kind %d is not a Real status", (int)s);
    *value = m->s.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    ENTER_CS("fmi2GetIntegerStatus", STATUS_STATES);
    (void)value;
    return fail(m, "fmi2GetIntegerStatus", "status kind %d is not an Integer status", (int)s);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    ENTER_CS("fmi2GetBooleanStatus", STATUS_STATES);
    REQUIRE_ARRAY("fmi2GetBooleanStatus", value, 1);
    if (s != fmi2Terminated)
        return fail(m, "fmi2GetBooleanStatus", "status kind %d is not a Boolean status", (int)s);
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    ENTER_CS("fmi2GetStringStatus", STATUS_STATES);
    (void)value;
    return fail(m, "fmi2GetStringStatus", "status kind %d is not provided", (int)s);
}

/* ------------------------------------------------- for the FMI 3.0 shell (layer.h) */

static Instance *liveInstance(fmi2Component c) {
    LOCK();
    int live = c != NULL && isLiveInstance(c);
    UNLOCK();
    return live && ((Instance *)c)->magic == INSTANCE_MAGIC ? (Instance *)c : NULL;
}

void *layerEnvironment(fmi2Component c) {
    Instance *m = liveInstance(c);
    return m ? m->cb.componentEnvironment : NULL;
}

fmi2Status layerFail(fmi2Component c, const char *fn, const char *message) {
    Instance *m = liveInstance(c);
    return m ? fail(m, fn, "%s", message) : fmi2Error;
}

fmi2Status layerLive(fmi2Component c) { return liveInstance(c) ? fmi2OK : fmi2Error; }

void layerLock(void) { LOCK(); }

void layerUnlock(void) { UNLOCK(); }

double layerTime(fmi2Component c) {
    Instance *m = liveInstance(c);
    return m ? m->s.time : 0.0;
}
