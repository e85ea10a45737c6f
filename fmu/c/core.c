/* The version-neutral core of the FMI layer (core.h): instance, state machine, argument
 * checks, logging, RK4, FMU state, registry. Model Exchange and Co-Simulation.
 *
 * Everything model-specific comes through model.h, everything API-specific through the
 * Api of the calling API file (fmi2Functions.c, fmi3Functions.c).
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

#include "core.h"
#include "model.h"

#define INSTANCE_MAGIC 0x534d4649u /* "SMFI" */
#define SNAPSHOT_MAGIC 0x33464d53u /* "SMF3": the layout of Snapshot below */

/* MAX_SUBSTEPS (config.h, from fmu/variables.py): most RK4 sub-steps one step may take; a
 * step that needs more (h / internal_step above it) is refused before any work. */

/* The machine states (FMI 2.0's, which FMI 3.0's calls map onto; Api.stateNames names
 * them by bit). */
typedef enum {
    Instantiated = 1 << 0,
    InitializationMode = 1 << 1,
    EventMode = 1 << 2,
    ContinuousTimeMode = 1 << 3,
    StepComplete = 1 << 4,
    StepFailed = 1 << 5,
    Terminated = 1 << 6,
    ErrorState = 1 << 7
} ModelState;

#define ANY_STATE (Instantiated | InitializationMode | EventMode | ContinuousTimeMode | \
                   StepComplete | StepFailed | Terminated | ErrorState)
#define INITIALIZED (InitializationMode | EventMode | ContinuousTimeMode | StepComplete | \
                     StepFailed | Terminated | ErrorState)
#define SETTABLE (Instantiated | InitializationMode | EventMode | ContinuousTimeMode | StepComplete)
#define SETTABLE_DISCRETE (Instantiated | InitializationMode | EventMode | StepComplete)
#define BEFORE_INIT_DONE (Instantiated | InitializationMode)
#define STATUS_STATES (StepComplete | StepFailed | Terminated)

/* The machine states an instance of each type can be in (InterfaceType is the index); a
 * saved state must be one of them. StepFailed is never entered: a failed step is Error. */
static const int reachableStates[2] = {
    Instantiated | InitializationMode | EventMode | ContinuousTimeMode | Terminated | ErrorState,
    Instantiated | InitializationMode | StepComplete | Terminated | ErrorState,
};

/* Interface types a function belongs to (bit 1 << InterfaceType). */
#define ME (1 << ModelExchange)
#define CS (1 << CoSimulation)
#define BOTH (ME | CS)

/* The table: for each function, the interface types it belongs to and the machine states
 * it is allowed in. The states follow the FMI 2.0 state tables (sections 3.2.3 and 4.2.4),
 * as the Reference-FMUs encode them; FMI 3.0's functions are those of the same meaning
 * (fmi3Functions.c names the entry each uses). */
static const struct {
    int types;
    int states;
} allowed[N_OPERATIONS] = {
    [OP_SetDebugLogging] = {BOTH, ANY_STATE},
    [OP_SetupExperiment] = {BOTH, Instantiated},
    [OP_EnterInitializationMode] = {BOTH, Instantiated},
    [OP_ExitInitializationMode] = {BOTH, InitializationMode},
    [OP_Terminate] = {BOTH, EventMode | ContinuousTimeMode | StepComplete | StepFailed},
    [OP_Reset] = {BOTH, ANY_STATE},
    [OP_GetReal] = {BOTH, INITIALIZED},
    [OP_GetInteger] = {BOTH, INITIALIZED},
    [OP_GetBoolean] = {BOTH, INITIALIZED},
    [OP_GetString] = {BOTH, INITIALIZED},
    [OP_SetReal] = {BOTH, SETTABLE},
    [OP_SetInteger] = {BOTH, SETTABLE_DISCRETE},
    [OP_SetBoolean] = {BOTH, SETTABLE_DISCRETE},
    [OP_SetString] = {BOTH, SETTABLE_DISCRETE},
    [OP_GetFMUState] = {BOTH, ANY_STATE},
    [OP_SetFMUState] = {BOTH, ANY_STATE},
    [OP_FreeFMUState] = {BOTH, ANY_STATE},
    [OP_SerializedFMUStateSize] = {BOTH, ANY_STATE},
    [OP_SerializeFMUState] = {BOTH, ANY_STATE},
    [OP_DeserializeFMUState] = {BOTH, ANY_STATE},
    [OP_GetDirectionalDerivative] = {BOTH, INITIALIZED},
    [OP_EnterEventMode] = {ME, EventMode | ContinuousTimeMode},
    [OP_NewDiscreteStates] = {ME, EventMode},
    [OP_EnterContinuousTimeMode] = {ME, EventMode},
    [OP_CompletedIntegratorStep] = {ME, ContinuousTimeMode},
    [OP_SetTime] = {ME, EventMode | ContinuousTimeMode},
    [OP_SetContinuousStates] = {ME, ContinuousTimeMode},
    [OP_GetDerivatives] = {ME, EventMode | ContinuousTimeMode | Terminated | ErrorState},
    [OP_GetEventIndicators] = {ME, InitializationMode | EventMode | ContinuousTimeMode |
                                   Terminated | ErrorState},
    [OP_GetContinuousStates] = {ME, InitializationMode | EventMode | ContinuousTimeMode |
                                    Terminated | ErrorState},
    [OP_GetNominalsOfContinuousStates] = {ME, Instantiated | EventMode | ContinuousTimeMode |
                                              Terminated | ErrorState},
    [OP_SetRealInputDerivatives] = {CS, Instantiated | InitializationMode | StepComplete},
    [OP_GetRealOutputDerivatives] = {CS, StepComplete | StepFailed | Terminated | ErrorState},
    [OP_DoStep] = {CS, StepComplete},
    [OP_CancelStep] = {CS, ANY_STATE}, /* refused (no step is ever in progress), logged */
    [OP_GetStatus] = {CS, STATUS_STATES},
    [OP_AnyState] = {BOTH, ANY_STATE},
    [OP_Unsupported] = {BOTH, ANY_STATE},
};

enum { LOG_EVENTS, LOG_CALLS, LOG_ERROR, N_CATEGORIES };
static const char *categoryNames[N_CATEGORIES] = {"logEvents", "logCalls", "logStatusError"};

/* Everything an FMU state saves and setting it restores; the serialized form is these
 * bytes (no padding: four ints, then doubles). */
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

/* An FMU state handed out to the importer: a node of the registry's list. */
typedef struct StateNode {
    Link link;
    void (*release)(void *); /* of the instance that allocated it */
    Snapshot s;
} StateNode;

struct Instance {
    Link link; /* the registry's list of live instances */
    unsigned magic;
    const Api *api; /* the API that made it: the only one it answers */
    Snapshot s;
    InterfaceType type;
    char *instanceName;
    Host host;
    int loggingOn;
    int category[N_CATEGORIES];
    int valuesDirty; /* xdot and y need recomputing */
    double xdot[ARRAY_SIZE(NX)];
    double y[ARRAY_SIZE(NY)];
    double stage[5][ARRAY_SIZE(NX)]; /* RK4 scratch: k1..k4 and the stage state */
    double seed[NX + NU];
    double dz[N_DIRECTIONAL];
    ModelWork work;
};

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

/* With the lock held: unlinks a listed node. */
static void unlinkNode(Registry *r, Link *l) {
    if (l->prev) l->prev->next = l->next; else r->head = l->next;
    if (l->next) l->next->prev = l->prev;
}

/* Unlinks a listed node; 0 if `p` was not listed. */
static int delist(Registry *r, const void *p) {
    LOCK();
    if (!isListed(r, p)) {
        UNLOCK();
        return 0;
    }
    unlinkNode(r, (Link *)p);
    UNLOCK();
    return 1;
}

static int liveState(const void *p) {
    LOCK();
    int live = p != NULL && isLiveState(p);
    UNLOCK();
    return live;
}

void coreLock(void) { LOCK(); }

void coreUnlock(void) { UNLOCK(); }

/* --------------------------------------------------------------------- logging */

/* The name the API gives the machine state, or "unknown" for a value that is none. */
static const char *stateName(const Api *api, int state) {
    for (int k = 0; k < 8; k++)
        if (state == 1 << k) return api->stateNames[k];
    return "unknown";
}

static const char *typeName(int type) {
    return type == CoSimulation ? "Co-Simulation" : "Model Exchange";
}

static void logMessage(Instance *m, int category, const char *fmt, va_list args) {
    char buffer[1024];
    int always = (category == LOG_ERROR);
    if (!m->host.logger || !(always || (m->loggingOn && m->category[category]))) return;
    vsnprintf(buffer, sizeof buffer, fmt, args);
    m->api->log(&m->host, m->instanceName, OK, categoryNames[category], buffer);
}

static void logAt(Instance *m, int category, const char *fmt, ...) PRINTF_LIKE(3, 4);
static void logAt(Instance *m, int category, const char *fmt, ...) {
    va_list args;
    va_start(args, fmt);
    logMessage(m, category, fmt, args);
    va_end(args);
}

/* `fn: message` as an error through the host's logger of the API. */
static void logError(const Api *api, const Host *host, const char *instanceName,
                     const char *fn, const char *fmt, va_list args) {
    char buffer[900], message[1024];
    if (!host->logger) return;
    vsnprintf(buffer, sizeof buffer, fmt, args);
    snprintf(message, sizeof message, "%s: %s", fn, buffer);
    api->log(host, instanceName, Error, categoryNames[LOG_ERROR], message);
}

void coreRefuse(const Api *api, const Host *host, const char *instanceName, const char *fn,
                const char *format, ...) {
    va_list args;
    va_start(args, format);
    logError(api, host, instanceName, fn, format, args);
    va_end(args);
}

/* Logs an error, moves the instance to the error state and returns Error. */
static Status failWith(Instance *m, const char *fn, const char *format, va_list args) {
    logError(m->api, &m->host, m->instanceName, fn, format, args);
    m->s.state = ErrorState;
    return Error;
}

static Status fail(Instance *m, const char *fn, const char *format, ...) PRINTF_LIKE(3, 4);
static Status fail(Instance *m, const char *fn, const char *format, ...) {
    va_list args;
    va_start(args, format);
    Status status = failWith(m, fn, format, args);
    va_end(args);
    return status;
}

Status coreFail(Instance *m, const char *fn, const char *format, ...) {
    va_list args;
    va_start(args, format);
    Status status = failWith(m, fn, format, args);
    va_end(args);
    return status;
}

/* A call through the API that did not make the instance: logged through the instance's
 * own logger (of its API), nothing changed. */
static void wrongApi(Instance *m, const char *fn, const Api *api) {
    char message[256];
    if (!m->host.logger) return;
    snprintf(message, sizeof message, "%s: refused: the instance was made through %s, not %s",
             fn, m->api->version, api->version);
    m->api->log(&m->host, m->instanceName, Error, categoryNames[LOG_ERROR], message);
}

/* ------------------------------------------------------------ instances and calls */

/* With the lock held: `c` as a live instance, or NULL. */
static Instance *listedInstance(void *c) {
    if (c == NULL || !isLiveInstance(c)) return NULL;
    Instance *m = (Instance *)c;
    return m->magic == INSTANCE_MAGIC ? m : NULL;
}

Instance *coreEnter(void *c, const Api *api, Operation op, const char *fn) {
    if (c == NULL) return NULL;
    LOCK();
    int live = isLiveInstance(c);
    UNLOCK();
    if (!live) return NULL; /* freed or never ours: no logger known to be alive */
    Instance *m = (Instance *)c;
    if (m->magic != INSTANCE_MAGIC) return NULL;
    if (m->api != api) {
        wrongApi(m, fn, api);
        return NULL;
    }
    int types = allowed[op].types;
    if (!(types & (1 << m->type))) {
        fail(m, fn, "not a %s instance", typeName(types == ME ? ModelExchange : CoSimulation));
        return NULL;
    }
    if (!(m->s.state & allowed[op].states)) {
        fail(m, fn, "illegal call in state %s", stateName(api, m->s.state));
        return NULL;
    }
    logAt(m, LOG_CALLS, "%s", fn);
    return m;
}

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
        case KIND_PARAMETER:
            m->s.p[v->index] = v->start;
            if (v->starts >= 0) m->s.x[v->starts] = v->start;
            break;
        case KIND_INTERNAL_STEP: m->s.internalStep = v->start; break;
        default: break;
        }
    }
    for (int i = 0; i < N_BOOLEAN; i++)
        m->s.p[modelBooleanVariables[i].index] = modelBooleanVariables[i].start;
    m->valuesDirty = 1;
    model_reset(&m->work);
}

Instance *coreInstantiate(const Api *api, const char *fn, const Host *host,
                          const char *instanceName, int type, const char *token,
                          int loggingOn) {
    const char *name = instanceName ? instanceName : "(null)";
#define REFUSE(...)                                                                    \
    do {                                                                               \
        coreRefuse(api, host, name, fn, __VA_ARGS__);                                  \
        return NULL;                                                                   \
    } while (0)
    if (instanceName == NULL || instanceName[0] == '\0')
        REFUSE("instanceName must be a non-empty string");
    if (type != ModelExchange && type != CoSimulation) REFUSE("unknown fmuType %d", type);
    if (type == ModelExchange && !HAS_MODEL_EXCHANGE)
        REFUSE("%s is a Co-Simulation FMU only (no Model Exchange)", MODEL_IDENTIFIER);
    if (token == NULL || strcmp(token, MODEL_GUID) != 0)
        REFUSE("%s \"%s\" does not match this FMU's \"%s\"", api->token,
               token ? token : "(null)", MODEL_GUID);
    Instance *m = host->allocate(1, sizeof(Instance));
    if (m == NULL) REFUSE("out of memory");
    memset(m, 0, sizeof *m); /* allocate is calloc-like, but do not rely on it */
    m->host = *host;
    m->instanceName = host->allocate(strlen(instanceName) + 1, 1);
    const char *why = "out of memory";
    if (m->instanceName == NULL || model_work_alloc(&m->work, host->allocate, &why)) {
        model_work_free(&m->work, host->release);
        host->release(m->instanceName);
        host->release(m);
        REFUSE("%s", why);
    }
#undef REFUSE
    strcpy(m->instanceName, instanceName);
    m->magic = INSTANCE_MAGIC;
    m->api = api;
    m->type = (InterfaceType)type;
    m->loggingOn = loggingOn;
    for (int k = 0; k < N_CATEGORIES; k++) m->category[k] = loggingOn;
    setStartValues(m);
    enlist(&liveInstances, &m->link);
    logAt(m, LOG_EVENTS, "instantiated %s as %s", MODEL_IDENTIFIER,
          type == CoSimulation ? "CoSimulation" : "ModelExchange");
    return m;
}

/* FMU states outlive the instance that made them (another instance may set, serialize or
 * free them); they are freed by freeing them only. */
void coreFreeInstance(void *c, const Api *api, const char *fn) {
    LOCK();
    Instance *m = listedInstance(c);
    int ours = m != NULL && m->api == api;
    if (ours) unlinkNode(&liveInstances, &m->link);
    UNLOCK();
    if (m == NULL) return; /* freed already, or not ours */
    if (!ours) {
        wrongApi(m, fn, api);
        return;
    }
    logAt(m, LOG_CALLS, "%s", fn);
    void (*release)(void *) = m->host.release;
    model_work_free(&m->work, release);
    release(m->instanceName);
    m->magic = 0;
    release(m);
}

/* --------------------------------------------------------------------- helpers */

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

double coreTime(const Instance *m) { return m->s.time; }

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
 * is written from). Logs the first field that is wrong and returns Error. */
static Status validateSnapshot(Instance *m, const char *fn, const Snapshot *s) {
    const Api *api = m->api;
    char field[64];
    if (s->magic != SNAPSHOT_MAGIC)
        return fail(m, fn, "the bytes are not a state of this FMU (magic 0x%08x, expected 0x%08x)",
                    s->magic, SNAPSHOT_MAGIC);
    if (s->type != ModelExchange && s->type != CoSimulation)
        return fail(m, fn, "state field type = %d is not %s (0) or %s (1)", s->type,
                    api->typeNames[ModelExchange], api->typeNames[CoSimulation]);
    if (s->type != (int)m->type)
        return fail(m, fn, "state field type = %d: a state of a %s instance, this is a %s "
                    "instance", s->type, typeName(s->type), typeName(m->type));
    if (strcmp(stateName(api, s->state), "unknown") == 0)
        return fail(m, fn, "state field state = %d is not a machine state", s->state);
    if (!(s->state & reachableStates[m->type]))
        return fail(m, fn, "state field state = %s is not a state of a %s instance",
                    stateName(api, s->state), typeName(m->type));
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
    if (s->type == CoSimulation && s->stopTimeDefined &&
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
    return OK;
}

/* ---------------------------------------------------------------- common functions */

Status coreSetDebugLogging(Instance *m, const char *fn, int loggingOn, size_t nCategories,
                           const char *const categories[]) {
    for (size_t i = 0; i < nCategories; i++) {
        int known = 0;
        for (int k = 0; k < N_CATEGORIES; k++)
            if (categories[i] && strcmp(categories[i], categoryNames[k]) == 0) known = 1;
        if (!known)
            return fail(m, fn, "unknown log category \"%s\"",
                        categories[i] ? categories[i] : "(null)");
    }
    m->loggingOn = loggingOn;
    for (int k = 0; k < N_CATEGORIES; k++) {
        if (nCategories == 0) m->category[k] = loggingOn;
        for (size_t i = 0; i < nCategories; i++)
            if (strcmp(categories[i], categoryNames[k]) == 0) m->category[k] = loggingOn;
    }
    return OK;
}

Status coreSetupExperiment(Instance *m, const char *fn, double startTime, int stopTimeDefined,
                           double stopTime) {
    if (!isfinite(startTime))
        return fail(m, fn, "startTime = %g is not finite", startTime);
    if (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime))
        return fail(m, fn, "stopTime = %g must be finite and >= startTime = %g",
                    stopTime, startTime);
    m->s.time = m->s.sampleTime = startTime;
    m->valuesDirty = 1;
    m->s.stopTimeDefined = stopTimeDefined ? 1 : 0;
    m->s.stopTime = stopTimeDefined ? stopTime : 0.0; /* unused then; kept finite */
    return OK;
}

Status coreEnterInitializationMode(Instance *m) {
    m->s.state = InitializationMode;
    logAt(m, LOG_EVENTS, "entered initialization mode at t = %g", m->s.time);
    return OK;
}

Status coreExitInitializationMode(Instance *m, const char *fn) {
    /* A model with memory is evaluated only when asked: an evaluation here, of inputs
     * perhaps not yet set, would be remembered (the QP's solver set up on it); what it
     * gave in initialization mode stands. */
    if (!MODEL_HAS_MEMORY) m->valuesDirty = 1;
    if (!MODEL_HAS_MEMORY && updateValues(m))
        return fail(m, fn, "the equations give non-finite values at the initial state");
    /* ... nor does what it remembers of evaluations asked for there (inputs a master may
     * not have connected yet): the run starts as a new model's. */
    if (MODEL_HAS_MEMORY) model_reset(&m->work);
    m->s.state = m->type == CoSimulation ? StepComplete : EventMode;
    logAt(m, LOG_EVENTS, "initialized, now in %s", stateName(m->api, m->s.state));
    return OK;
}

Status coreTerminate(Instance *m) {
    m->s.state = Terminated;
    logAt(m, LOG_EVENTS, "terminated at t = %g", m->s.time);
    return OK;
}

Status coreReset(Instance *m) {
    setStartValues(m);
    logAt(m, LOG_EVENTS, "reset to the start values");
    return OK;
}

/* ------------------------------------------------------------------ get and set */

static int isTime(const Instance *m, unsigned vr) {
    return m->api->hasTime && vr == m->api->timeVr;
}

/* Checks that each vr is one of the `count` variables of `type` numbered from `first`
 * (or the independent variable, if `timeToo`). */
static Status checkVrs(Instance *m, const char *fn, const unsigned vr[], size_t nvr,
                       unsigned first, unsigned count, const char *type, int timeToo) {
    const Api *api = m->api;
    for (size_t i = 0; i < nvr; i++) {
        if ((vr[i] >= first && vr[i] - first < count) || (timeToo && isTime(m, vr[i])))
            continue;
        if (vr[i] < api->firstVr || vr[i] > api->lastVr)
            return fail(m, fn, "unknown value reference %u", vr[i]);
        if (count == 0)
            return fail(m, fn, "value reference %u is not of type %s: the FMU has no %s "
                        "variables", vr[i], type, type);
        return fail(m, fn, "value reference %u is not of type %s", vr[i], type);
    }
    return OK;
}

/* The Real variable of a checked value reference; NULL for the independent variable. */
static const VariableInfo *realVariable(const Instance *m, unsigned vr) {
    return isTime(m, vr) ? NULL : &modelRealVariables[vr - m->api->firstReal];
}

static const VariableInfo *booleanVariable(const Instance *m, unsigned vr) {
    return &modelBooleanVariables[vr - m->api->firstBoolean];
}

Status coreGetReals(Instance *m, const char *fn, const unsigned vr[], size_t nvr,
                    double value[]) {
    if (checkVrs(m, fn, vr, nvr, m->api->firstReal, N_REAL, m->api->realType, 1) != OK)
        return Error;
    int needValues = 0;
    for (size_t i = 0; i < nvr; i++) {
        const VariableInfo *v = realVariable(m, vr[i]);
        needValues |= v && (v->kind == KIND_DERIVATIVE || v->kind == KIND_OUTPUT);
    }
    if (needValues && updateValues(m))
        return fail(m, fn, "the equations give non-finite values at t = %g", m->s.time);
    for (size_t i = 0; i < nvr; i++) {
        const VariableInfo *v = realVariable(m, vr[i]);
        if (v == NULL) {
            value[i] = m->s.time;
            continue;
        }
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
    return OK;
}

Status coreGetBooleans(Instance *m, const char *fn, const unsigned vr[], size_t nvr,
                       void *value, void (*put)(void *value, size_t i, int b)) {
    if (checkVrs(m, fn, vr, nvr, m->api->firstBoolean, N_BOOLEAN, "Boolean", 0) != OK)
        return Error;
    for (size_t i = 0; i < nvr; i++)
        put(value, i, m->s.p[booleanVariable(m, vr[i])->index] != 0.0);
    return OK;
}

Status coreNone(Instance *m, const char *fn, const unsigned vr[], size_t nvr,
                const char *type) {
    return checkVrs(m, fn, vr, nvr, 0, 0, type, 0);
}

/* May variable v be set now? Returns NULL if so, else the reason. */
static const char *settableReason(const Instance *m, const VariableInfo *v, char *buffer,
                                  size_t size) {
    switch (v->kind) {
    case KIND_DERIVATIVE:
    case KIND_OUTPUT: return "is calculated by the FMU and cannot be set";
    case KIND_CONSTANT: return "is a constant compiled into the FMU and cannot be set";
    case KIND_INPUT: return NULL;
    case KIND_STATE:
        if (!m->api->statesSettable)
            return "is a state calculated from its start parameter (initial = calculated): "
                   "set that instead";
        /* fall through */
    default:
        if (m->s.state & BEFORE_INIT_DONE) return NULL;
        if (v->tunable && (m->s.state & (StepComplete | EventMode))) return NULL;
        snprintf(buffer, size, "can only be set before %s%s", m->api->exitInitializationMode,
                 v->tunable ? " or between steps" : "");
        return buffer;
    }
}

Status coreSetReals(Instance *m, const char *fn, const unsigned vr[], size_t nvr,
                    const double value[]) {
    char why[96];
    if (checkVrs(m, fn, vr, nvr, m->api->firstReal, N_REAL, m->api->realType, 1) != OK)
        return Error;
    /* Check everything first, so that a refused call changes nothing. */
    for (size_t i = 0; i < nvr; i++) {
        const VariableInfo *v = realVariable(m, vr[i]);
        if (v == NULL)
            return fail(m, fn, "time (vr %u) is the independent variable and cannot be set",
                        vr[i]);
        const char *reason = settableReason(m, v, why, sizeof why);
        if (reason) return fail(m, fn, "%s (vr %u) %s", v->name, vr[i], reason);
        if (!isfinite(value[i]))
            return fail(m, fn, "%s (vr %u) = %g is not finite", v->name, vr[i], value[i]);
        if (value[i] < v->min || value[i] > v->max)
            return fail(m, fn, "%s (vr %u) = %g is outside [%g, %g]", v->name, vr[i],
                        value[i], v->min, v->max);
    }
    for (size_t i = 0; i < nvr; i++) {
        const VariableInfo *v = realVariable(m, vr[i]);
        switch (v->kind) {
        case KIND_STATE: m->s.x[v->index] = value[i]; break;
        case KIND_INPUT: /* the same value at the same time changes nothing */
            if (m->s.u[v->index] != value[i] || m->s.sampleTime != m->s.time)
                m->valuesDirty = 1;
            m->s.u[v->index] = value[i];
            m->s.sampleTime = m->s.time;
            continue;
        case KIND_PARAMETER:
            m->s.p[v->index] = value[i];
            if (v->starts >= 0) m->s.x[v->starts] = value[i]; /* (before initialization) */
            break;
        case KIND_INTERNAL_STEP: m->s.internalStep = value[i]; break;
        default: break;
        }
        m->valuesDirty = 1;
    }
    return OK;
}

Status coreSetBooleans(Instance *m, const char *fn, const unsigned vr[], size_t nvr,
                       const void *value, int (*get)(const void *value, size_t i)) {
    char why[96];
    if (checkVrs(m, fn, vr, nvr, m->api->firstBoolean, N_BOOLEAN, "Boolean", 0) != OK)
        return Error;
    for (size_t i = 0; i < nvr; i++) {
        const VariableInfo *v = booleanVariable(m, vr[i]);
        const char *reason = settableReason(m, v, why, sizeof why);
        if (reason) return fail(m, fn, "%s (vr %u) %s", v->name, vr[i], reason);
    }
    for (size_t i = 0; i < nvr; i++)
        m->s.p[booleanVariable(m, vr[i])->index] = get(value, i) ? 1.0 : 0.0;
    m->valuesDirty = 1;
    return OK;
}

/* ------------------------------------------------------------------- FMU state */

/* A new FMU state (allocated with this instance's allocator and registered), or NULL. */
static StateNode *newState(Instance *m) {
    StateNode *s = m->host.allocate(1, sizeof(StateNode));
    if (s == NULL) return NULL;
    memset(s, 0, sizeof *s);
    s->release = m->host.release;
    enlist(&liveStates, &s->link);
    return s;
}

#define NO_FMU_STATE "not supported (canGetAndSetFMUstate is false): the outputs depend on " \
                     "earlier evaluations (the solver's warm start), which a state does not hold"

/* Refuses a pointer that is not a live FMU state: `*FMUstate = 0x...` if `indirect`. */
static Status notLive(Instance *m, const char *fn, int indirect, const void *state) {
    return fail(m, fn, "%s%s = %p is not a live FMU state of this FMU (already freed, or not "
                "made by %s or %s)", indirect ? "*" : "", m->api->fmuState, state,
                m->api->getFMUState, m->api->deserializeFMUState);
}

Status coreGetFMUState(Instance *m, const char *fn, void **state) {
    if (MODEL_HAS_MEMORY) return fail(m, fn, NO_FMU_STATE);
    StateNode *s = *state;
    if (s == NULL) {
        s = newState(m);
        if (s == NULL) return fail(m, fn, "out of memory");
        *state = s;
    } else if (!liveState(s)) {
        return notLive(m, fn, 1, s);
    }
    s->s = m->s;
    logAt(m, LOG_EVENTS, "saved the FMU state at t = %g", m->s.time);
    return OK;
}

Status coreSetFMUState(Instance *m, const char *fn, void *state) {
    if (!liveState(state)) return notLive(m, fn, 0, state);
    const Snapshot *s = &((const StateNode *)state)->s;
    if (validateSnapshot(m, fn, s) != OK) return Error;
    m->s = *s;
    m->valuesDirty = 1;
    logAt(m, LOG_EVENTS, "restored the FMU state of t = %g (%s)", m->s.time,
          stateName(m->api, m->s.state));
    return OK;
}

Status coreFreeFMUState(Instance *m, const char *fn, void **state) {
    StateNode *s = *state;
    if (s == NULL) return OK;
    if (!delist(&liveStates, s)) return notLive(m, fn, 1, s);
    s->s.magic = 0;
    s->release(s);
    *state = NULL;
    return OK;
}

Status coreSerializedFMUStateSize(Instance *m, const char *fn, void *state, size_t *size) {
    if (!liveState(state)) return notLive(m, fn, 0, state);
    *size = sizeof(Snapshot);
    return OK;
}

Status coreSerializeFMUState(Instance *m, const char *fn, void *state, void *data,
                             size_t size) {
    if (!liveState(state)) return notLive(m, fn, 0, state);
    if (size < sizeof(Snapshot))
        return fail(m, fn, "size = %zu, needs %zu", size, sizeof(Snapshot));
    memcpy(data, &((const StateNode *)state)->s, sizeof(Snapshot));
    return OK;
}

/* The bytes are checked field by field (validateSnapshot) for this instance before they
 * become an FMU state: a state that setting would refuse is not made. */
Status coreDeserializeFMUState(Instance *m, const char *fn, const void *data, size_t size,
                               void **state) {
    if (MODEL_HAS_MEMORY) return fail(m, fn, NO_FMU_STATE);
    Snapshot incoming;
    if (size != sizeof(Snapshot))
        return fail(m, fn, "size = %zu, a state of this FMU has %zu", size, sizeof(Snapshot));
    memcpy(&incoming, data, sizeof incoming);
    if (validateSnapshot(m, fn, &incoming) != OK) return Error;
    StateNode *s = *state;
    if (s == NULL) {
        s = newState(m);
        if (s == NULL) return fail(m, fn, "out of memory");
        *state = s;
    } else if (!liveState(s)) {
        return notLive(m, fn, 1, s);
    }
    s->s = incoming;
    return OK;
}

/* ----------------------------------------------------------- directional derivative */

Status coreGetDirectionalDerivative(Instance *m, const char *fn, const unsigned unknowns[],
                                    size_t nUnknown, const unsigned knowns[], size_t nKnown,
                                    const double dvKnown[], double dvUnknown[]) {
    const Api *api = m->api;
    if (!PROVIDES_DIRECTIONAL_DERIVATIVE)
        return fail(m, fn, "not supported (providesDirectionalDerivative is false)");
    if (checkVrs(m, fn, unknowns, nUnknown, api->firstReal, N_REAL, api->realType, 1) != OK ||
        checkVrs(m, fn, knowns, nKnown, api->firstReal, N_REAL, api->realType, 1) != OK)
        return Error;
    int rowOffset[] = {0, NX, 2 * NX, -1, -1, -1, -1};
    int colOffset[] = {0, -1, -1, NX, -1, -1, -1};
    memset(m->seed, 0, sizeof m->seed);
    for (size_t i = 0; i < nUnknown; i++) {
        const VariableInfo *u = realVariable(m, unknowns[i]);
        if (u == NULL || rowOffset[u->kind] < 0)
            return fail(m, fn, "unknown %s must be a state, derivative or output",
                        u ? u->name : "time");
    }
    for (size_t j = 0; j < nKnown; j++) {
        const VariableInfo *k = realVariable(m, knowns[j]);
        if (k == NULL || colOffset[k->kind] < 0)
            return fail(m, fn, "known %s must be a state or an input", k ? k->name : "time");
        if (!isfinite(dvKnown[j]))
            return fail(m, fn, "dvKnown[%zu] = %g is not finite", j, dvKnown[j]);
        m->seed[colOffset[k->kind] + k->index] += dvKnown[j];
    }
    if (model_directional(&m->work, evaluationTime(m), m->s.x, m->s.u, m->s.p, m->seed,
                          m->seed + NX, m->dz) ||
        !allFinite(m->dz, N_DIRECTIONAL))
        return fail(m, fn, "the derivative is not finite at t = %g", m->s.time);
    for (size_t i = 0; i < nUnknown; i++) {
        const VariableInfo *u = realVariable(m, unknowns[i]);
        dvUnknown[i] = m->dz[rowOffset[u->kind] + u->index];
    }
    return OK;
}

/* ------------------------------------------------------------- Model Exchange */

Status coreEnterEventMode(Instance *m) {
    m->s.state = EventMode;
    return OK;
}

Status coreEnterContinuousTimeMode(Instance *m) {
    m->s.state = ContinuousTimeMode;
    return OK;
}

Status coreSetTime(Instance *m, const char *fn, double time) {
    /* Not checked against stopTime: integrators (CVODE) evaluate past the end. */
    if (!isfinite(time)) return fail(m, fn, "time = %g is not finite", time);
    m->s.time = time;
    m->valuesDirty = 1; /* outputs may depend on t */
    return OK;
}

static Status checkSize(Instance *m, const char *fn, size_t n, size_t expected) {
    if (n != expected) return fail(m, fn, "size %zu, the FMU has %zu", n, expected);
    return OK;
}

Status coreSetContinuousStates(Instance *m, const char *fn, const double x[], size_t nx) {
    if (checkSize(m, fn, nx, NX) != OK) return Error;
    for (size_t i = 0; i < nx; i++)
        if (!isfinite(x[i])) return fail(m, fn, "x[%zu] = %g is not finite", i, x[i]);
    memcpy(m->s.x, x, NX * sizeof(double));
    m->valuesDirty = 1;
    return OK;
}

Status coreGetDerivatives(Instance *m, const char *fn, double derivatives[], size_t nx) {
    if (checkSize(m, fn, nx, NX) != OK) return Error;
    if (updateValues(m))
        return fail(m, fn, "the derivatives are not finite at t = %g", m->s.time);
    memcpy(derivatives, m->xdot, NX * sizeof(double));
    return OK;
}

Status coreGetEventIndicators(Instance *m, const char *fn, size_t ni) {
    return checkSize(m, fn, ni, 0);
}

Status coreGetContinuousStates(Instance *m, const char *fn, double x[], size_t nx) {
    if (checkSize(m, fn, nx, NX) != OK) return Error;
    memcpy(x, m->s.x, NX * sizeof(double));
    return OK;
}

Status coreGetNominalsOfContinuousStates(Instance *m, const char *fn, double nominals[],
                                         size_t nx) {
    if (checkSize(m, fn, nx, NX) != OK) return Error;
    for (size_t i = 0; i < nx; i++) nominals[i] = 1.0;
    return OK;
}

/* --------------------------------------------------------------- Co-Simulation */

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

Status coreDoStep(Instance *m, const char *fn, double currentCommunicationPoint,
                  double communicationStepSize) {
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
        return OK;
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
    return OK;
}
