/* Loads the FMU's shared library with dlopen and runs it without Python, for any number of
 * joints: the value references come from the command line (the test reads them from
 * modelDescription.xml).
 *
 * usage: run_fmu LIBRARY GUID STEPS N Q0_VR[1..N] Q_VR[1..N] TAU_VR[1..N] DER_QD1_VR
 * Co-Simulation: STEPS steps of 1 ms with a torque profile, a rollback through a
 * serialized FMU state, a refused NaN input and a reset; Model Exchange: derivatives
 * and a directional derivative; then a freed FMU state and a freed instance used again.
 * Prints the final joint angles; exit status 0 if every call returned what it should.
 * The start angles and the torques repeat with period 3 in the joint (tests/test_fmu_accuracy.py
 * has the same profile).
 */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static int failures = 0;

#define CHECK(expr, expected)                                                          \
    do {                                                                               \
        fmi2Status s_ = (expr);                                                        \
        if (s_ != (expected)) {                                                        \
            fprintf(stderr, "%s:%d: %s returned %d, expected %d\n", __FILE__, __LINE__, \
                    #expr, (int)s_, (int)(expected));                                  \
            failures++;                                                                \
        }                                                                              \
    } while (0)

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env;
    char text[1024];
    va_list args;
    va_start(args, message);
    vsnprintf(text, sizeof text, message, args);
    va_end(args);
    fprintf(stderr, "[%s] %s (%d): %s\n", name, category, (int)status, text);
}

#define LOAD(name)                                                                     \
    name##TYPE *name = (name##TYPE *)dlsym(lib, #name);                                \
    if (!name) {                                                                       \
        fprintf(stderr, "missing symbol %s\n", #name);                                 \
        return 2;                                                                      \
    }

/* Start angle of joint i (0-based), rad. */
static double start_angle(int i) {
    static const double q0[3] = {0.4, -0.6, 0.3};
    return q0[i % 3];
}

/* Torque of joint i (0-based) at time t, N.m. */
static double torque(int i, double t) {
    switch (i % 3) {
    case 0: return 30 * sin(3 * t) - 20;
    case 1: return 10 * cos(5 * t);
    default: return 1.5 * sin(7 * t);
    }
}

int main(int argc, char **argv) {
    int n = argc > 4 ? atoi(argv[4]) : 0;
    if (n < 1 || argc != 6 + 3 * n) {
        fprintf(stderr, "usage: %s LIBRARY GUID STEPS N Q0_VR[1..N] Q_VR[1..N] TAU_VR[1..N] DER_QD1_VR\n",
                argv[0]);
        return 2;
    }
    const char *guid = argv[2];
    int steps = atoi(argv[3]);
    fmi2ValueReference *q0_vr = calloc((size_t)n, sizeof *q0_vr);
    fmi2ValueReference *q_vr = calloc((size_t)n, sizeof *q_vr);
    fmi2ValueReference *tau_vr = calloc((size_t)n, sizeof *tau_vr);
    double *q0 = calloc((size_t)n, sizeof *q0), *q = calloc((size_t)n, sizeof *q);
    double *tau = calloc((size_t)n, sizeof *tau);
    double *x = calloc(2 * (size_t)n, sizeof *x), *xdot = calloc(2 * (size_t)n, sizeof *xdot);
    if (!q0_vr || !q_vr || !tau_vr || !q0 || !q || !tau || !x || !xdot) {
        fprintf(stderr, "out of memory\n");
        return 2;
    }
    for (int i = 0; i < n; i++) {
        q0_vr[i] = (fmi2ValueReference)strtoul(argv[5 + i], NULL, 10);
        q_vr[i] = (fmi2ValueReference)strtoul(argv[5 + n + i], NULL, 10);
        tau_vr[i] = (fmi2ValueReference)strtoul(argv[5 + 2 * n + i], NULL, 10);
        q0[i] = x[i] = start_angle(i);
    }
    const fmi2ValueReference der_qd1_vr = (fmi2ValueReference)strtoul(argv[5 + 3 * n], NULL, 10);
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "dlopen: %s\n", dlerror());
        return 2;
    }
    LOAD(fmi2Instantiate) LOAD(fmi2FreeInstance) LOAD(fmi2SetupExperiment)
    LOAD(fmi2EnterInitializationMode) LOAD(fmi2ExitInitializationMode) LOAD(fmi2SetReal)
    LOAD(fmi2GetReal) LOAD(fmi2DoStep) LOAD(fmi2Reset) LOAD(fmi2Terminate)
    LOAD(fmi2GetFMUstate) LOAD(fmi2SetFMUstate) LOAD(fmi2FreeFMUstate)
    LOAD(fmi2SerializedFMUstateSize) LOAD(fmi2SerializeFMUstate) LOAD(fmi2DeSerializeFMUstate)
    LOAD(fmi2GetDerivatives) LOAD(fmi2GetDirectionalDerivative)
    LOAD(fmi2EnterContinuousTimeMode) LOAD(fmi2SetContinuousStates)

    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component cs = fmi2Instantiate("cs", fmi2CoSimulation, guid, "", &cb, fmi2False,
                                       fmi2False);
    fmi2Component me = fmi2Instantiate("me", fmi2ModelExchange, guid, "", &cb, fmi2False,
                                       fmi2False);
    if (!cs || !me || fmi2Instantiate("bad", fmi2CoSimulation, "{nope}", "", &cb, 0, 0)) {
        fprintf(stderr, "instantiation did not behave\n");
        return 1;
    }

    for (int pass = 0; pass < 2; pass++) { /* the second pass runs after fmi2Reset */
        CHECK(fmi2SetupExperiment(cs, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK);
        CHECK(fmi2SetReal(cs, q0_vr, (size_t)n, q0), fmi2OK);
        CHECK(fmi2EnterInitializationMode(cs), fmi2OK);
        CHECK(fmi2ExitInitializationMode(cs), fmi2OK);
        fmi2FMUstate saved = NULL;
        for (int k = 0; k < steps; k++) {
            double t = k * 1e-3;
            for (int i = 0; i < n; i++) tau[i] = torque(i, t);
            CHECK(fmi2SetReal(cs, tau_vr, (size_t)n, tau), fmi2OK);
            if (k == steps / 2) CHECK(fmi2GetFMUstate(cs, &saved), fmi2OK);
            CHECK(fmi2DoStep(cs, t, 1e-3, fmi2True), fmi2OK);
        }
        CHECK(fmi2GetReal(cs, q_vr, (size_t)n, q), fmi2OK);
        if (pass == 0) {
            /* Round trip of the saved state through bytes, then a refused NaN input. */
            size_t size = 0;
            CHECK(fmi2SerializedFMUstateSize(cs, saved, &size), fmi2OK);
            fmi2Byte *bytes = malloc(size);
            fmi2FMUstate copy = NULL;
            CHECK(fmi2SerializeFMUstate(cs, saved, bytes, size), fmi2OK);
            CHECK(fmi2DeSerializeFMUstate(cs, bytes, size, &copy), fmi2OK);
            CHECK(fmi2SetFMUstate(cs, copy), fmi2OK);
            free(bytes);
            CHECK(fmi2FreeFMUstate(cs, &copy), fmi2OK);
            const double nan_value = NAN;
            CHECK(fmi2SetReal(cs, tau_vr, 1, &nan_value), fmi2Error);
            CHECK(fmi2DoStep(cs, 0.0, 1e-3, fmi2True), fmi2Error);
            CHECK(fmi2Reset(cs), fmi2OK);
        }
        CHECK(fmi2FreeFMUstate(cs, &saved), fmi2OK);
    }
    CHECK(fmi2Terminate(cs), fmi2OK);
    printf("q =");
    for (int i = 0; i < n; i++) printf(" %.17g", q[i]);
    printf("\n");

    /* Model Exchange: derivatives and one directional derivative. */
    double dqdd;
    CHECK(fmi2SetupExperiment(me, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK);
    CHECK(fmi2EnterInitializationMode(me), fmi2OK);
    CHECK(fmi2ExitInitializationMode(me), fmi2OK);
    CHECK(fmi2EnterContinuousTimeMode(me), fmi2OK);
    CHECK(fmi2SetContinuousStates(me, x, 2 * (size_t)n), fmi2OK);
    CHECK(fmi2GetDerivatives(me, xdot, 2 * (size_t)n), fmi2OK);
    const double seed = 1.0;
    CHECK(fmi2GetDirectionalDerivative(me, &der_qd1_vr, 1, tau_vr, 1, &seed, &dqdd), fmi2OK);
    printf("qdd =");
    for (int i = 0; i < n; i++) printf(" %.17g", xdot[n + i]);
    printf(", dqdd1/dtau1 = %.17g\n", dqdd);

    /* Caller errors the registry catches without reading freed memory (valgrind and
     * ASan would see it): a freed FMU state set and freed again, a second
     * fmi2FreeInstance, a call on a freed instance. */
    fmi2FMUstate gone = NULL;
    CHECK(fmi2GetFMUstate(me, &gone), fmi2OK);
    fmi2FMUstate stale = gone;
    CHECK(fmi2FreeFMUstate(me, &gone), fmi2OK);
    CHECK(fmi2SetFMUstate(me, stale), fmi2Error);
    CHECK(fmi2FreeFMUstate(me, &stale), fmi2Error);

    fmi2FreeInstance(cs);
    fmi2FreeInstance(me);
    fmi2FreeInstance(cs);
    CHECK(fmi2Reset(me), fmi2Error);
    dlclose(lib);
    free(q0_vr);
    free(q_vr);
    free(tau_vr);
    free(q0);
    free(q);
    free(tau);
    free(x);
    free(xdot);
    return failures ? 1 : 0;
}
