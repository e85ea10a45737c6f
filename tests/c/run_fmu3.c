/* The FMI 3.0 twin of run_fmu.c: loads the FMU's FMI 3.0 binary with dlopen and runs the
 * same calls through FMI 3.0's API, so that it prints the same joint angles to the bit.
 *
 * usage: run_fmu3 LIBRARY TOKEN STEPS N Q0_VR[1..N] Q_VR[1..N] TAU_VR[1..N] DER_QD1_VR
 * (FMI 3.0's value references, from modelDescription.xml.) Co-Simulation: STEPS steps of
 * 1 ms with run_fmu.c's torque profile, a rollback through a serialized FMU state, a
 * refused NaN input and a reset; Model Exchange: derivatives and a directional derivative;
 * then a freed FMU state and a freed instance used again. Exit status 0 if every call
 * returned what it should and no message named an FMI 2.0 function.
 */
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

static int failures = 0;

#define CHECK(expr, expected)                                                          \
    do {                                                                               \
        fmi3Status s_ = (expr);                                                        \
        if (s_ != (expected)) {                                                        \
            fprintf(stderr, "%s:%d: %s returned %d, expected %d\n", __FILE__, __LINE__, \
                    #expr, (int)s_, (int)(expected));                                  \
            failures++;                                                                \
        }                                                                              \
    } while (0)

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                   fmi3String message) {
    fprintf(stderr, "[%s] %s (%d): %s\n", (const char *)env, category, (int)status, message);
    if (strstr(message, "fmi2")) {
        fprintf(stderr, "an FMI 3.0 message names FMI 2.0\n");
        failures++;
    }
}

#define LOAD(name)                                                                     \
    name##TYPE *name = (name##TYPE *)dlsym(lib, #name);                                \
    if (!name) {                                                                       \
        fprintf(stderr, "missing symbol %s\n", #name);                                 \
        return 2;                                                                      \
    }

/* run_fmu.c's start angle of joint i (0-based), rad. */
static double start_angle(int i) {
    static const double q0[3] = {0.4, -0.6, 0.3};
    return q0[i % 3];
}

/* run_fmu.c's torque of joint i (0-based) at time t, N.m. */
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
        fprintf(stderr, "usage: %s LIBRARY TOKEN STEPS N Q0_VR[1..N] Q_VR[1..N] TAU_VR[1..N] DER_QD1_VR\n",
                argv[0]);
        return 2;
    }
    const char *token = argv[2];
    int steps = atoi(argv[3]);
    size_t nn = (size_t)n;
    fmi3ValueReference *q0_vr = calloc(nn, sizeof *q0_vr);
    fmi3ValueReference *q_vr = calloc(nn, sizeof *q_vr);
    fmi3ValueReference *tau_vr = calloc(nn, sizeof *tau_vr);
    double *q0 = calloc(nn, sizeof *q0), *q = calloc(nn, sizeof *q);
    double *tau = calloc(nn, sizeof *tau);
    double *x = calloc(2 * nn, sizeof *x), *xdot = calloc(2 * nn, sizeof *xdot);
    if (!q0_vr || !q_vr || !tau_vr || !q0 || !q || !tau || !x || !xdot) {
        fprintf(stderr, "out of memory\n");
        return 2;
    }
    for (int i = 0; i < n; i++) {
        q0_vr[i] = (fmi3ValueReference)strtoul(argv[5 + i], NULL, 10);
        q_vr[i] = (fmi3ValueReference)strtoul(argv[5 + n + i], NULL, 10);
        tau_vr[i] = (fmi3ValueReference)strtoul(argv[5 + 2 * n + i], NULL, 10);
        q0[i] = x[i] = start_angle(i);
    }
    const fmi3ValueReference der_qd1_vr = (fmi3ValueReference)strtoul(argv[5 + 3 * n], NULL, 10);
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "dlopen: %s\n", dlerror());
        return 2;
    }
    if (dlsym(lib, "fmi2Instantiate")) {
        fprintf(stderr, "the FMI 3.0 binary exports FMI 2.0's fmi2Instantiate\n");
        failures++;
    }
    LOAD(fmi3InstantiateCoSimulation) LOAD(fmi3InstantiateModelExchange) LOAD(fmi3FreeInstance)
    LOAD(fmi3EnterInitializationMode) LOAD(fmi3ExitInitializationMode) LOAD(fmi3SetFloat64)
    LOAD(fmi3GetFloat64) LOAD(fmi3DoStep) LOAD(fmi3Reset) LOAD(fmi3Terminate)
    LOAD(fmi3GetFMUState) LOAD(fmi3SetFMUState) LOAD(fmi3FreeFMUState)
    LOAD(fmi3SerializedFMUStateSize) LOAD(fmi3SerializeFMUState) LOAD(fmi3DeserializeFMUState)
    LOAD(fmi3GetContinuousStateDerivatives) LOAD(fmi3GetDirectionalDerivative)
    LOAD(fmi3EnterContinuousTimeMode) LOAD(fmi3SetContinuousStates)

    fmi3Instance cs = fmi3InstantiateCoSimulation("cs", token, NULL, fmi3False, fmi3False,
                                                  fmi3False, fmi3False, NULL, 0, "cs", logger,
                                                  NULL);
    fmi3Instance me = fmi3InstantiateModelExchange("me", token, NULL, fmi3False, fmi3False,
                                                   "me", logger);
    if (!cs || !me || fmi3InstantiateCoSimulation("bad", "{nope}", NULL, fmi3False, fmi3False,
                                                  fmi3False, fmi3False, NULL, 0, "bad", logger,
                                                  NULL)) {
        fprintf(stderr, "instantiation did not behave\n");
        return 1;
    }

    fmi3Boolean event, terminate, early;
    fmi3Float64 last;
    for (int pass = 0; pass < 2; pass++) { /* the second pass runs after fmi3Reset */
        CHECK(fmi3SetFloat64(cs, q0_vr, nn, q0, nn), fmi3OK);
        CHECK(fmi3EnterInitializationMode(cs, fmi3False, 0.0, 0.0, fmi3False, 0.0), fmi3OK);
        CHECK(fmi3ExitInitializationMode(cs), fmi3OK);
        fmi3FMUState saved = NULL;
        for (int k = 0; k < steps; k++) {
            double t = k * 1e-3;
            for (int i = 0; i < n; i++) tau[i] = torque(i, t);
            CHECK(fmi3SetFloat64(cs, tau_vr, nn, tau, nn), fmi3OK);
            if (k == steps / 2) CHECK(fmi3GetFMUState(cs, &saved), fmi3OK);
            CHECK(fmi3DoStep(cs, t, 1e-3, fmi3True, &event, &terminate, &early, &last), fmi3OK);
            if (last != t + 1e-3 || event || terminate || early) {
                fprintf(stderr, "fmi3DoStep's outputs at step %d\n", k);
                failures++;
            }
        }
        CHECK(fmi3GetFloat64(cs, q_vr, nn, q, nn), fmi3OK);
        if (pass == 0) {
            /* Round trip of the saved state through bytes, then a refused NaN input. */
            size_t size = 0;
            CHECK(fmi3SerializedFMUStateSize(cs, saved, &size), fmi3OK);
            fmi3Byte *bytes = malloc(size);
            fmi3FMUState copy = NULL;
            CHECK(fmi3SerializeFMUState(cs, saved, bytes, size), fmi3OK);
            CHECK(fmi3DeserializeFMUState(cs, bytes, size, &copy), fmi3OK);
            CHECK(fmi3SetFMUState(cs, copy), fmi3OK);
            free(bytes);
            CHECK(fmi3FreeFMUState(cs, &copy), fmi3OK);
            const double nan_value = NAN;
            CHECK(fmi3SetFloat64(cs, tau_vr, 1, &nan_value, 1), fmi3Error);
            CHECK(fmi3DoStep(cs, 0.0, 1e-3, fmi3True, &event, &terminate, &early, &last),
                  fmi3Error);
            CHECK(fmi3Reset(cs), fmi3OK);
        }
        CHECK(fmi3FreeFMUState(cs, &saved), fmi3OK);
    }
    CHECK(fmi3Terminate(cs), fmi3OK);
    printf("q =");
    for (int i = 0; i < n; i++) printf(" %.17g", q[i]);
    printf("\n");

    /* Model Exchange: derivatives and one directional derivative. */
    double dqdd;
    CHECK(fmi3EnterInitializationMode(me, fmi3False, 0.0, 0.0, fmi3False, 0.0), fmi3OK);
    CHECK(fmi3ExitInitializationMode(me), fmi3OK);
    CHECK(fmi3EnterContinuousTimeMode(me), fmi3OK);
    CHECK(fmi3SetContinuousStates(me, x, 2 * nn), fmi3OK);
    CHECK(fmi3GetContinuousStateDerivatives(me, xdot, 2 * nn), fmi3OK);
    const double seed = 1.0;
    CHECK(fmi3GetDirectionalDerivative(me, &der_qd1_vr, 1, tau_vr, 1, &seed, 1, &dqdd, 1),
          fmi3OK);
    printf("qdd =");
    for (int i = 0; i < n; i++) printf(" %.17g", xdot[n + i]);
    printf(", dqdd1/dtau1 = %.17g\n", dqdd);

    /* Caller errors the registry catches without reading freed memory (valgrind would see
     * it): a freed FMU state set and freed again, a second fmi3FreeInstance, a call on a
     * freed instance. */
    fmi3FMUState gone = NULL;
    CHECK(fmi3GetFMUState(me, &gone), fmi3OK);
    fmi3FMUState stale = gone;
    CHECK(fmi3FreeFMUState(me, &gone), fmi3OK);
    CHECK(fmi3SetFMUState(me, stale), fmi3Error);
    CHECK(fmi3FreeFMUState(me, &stale), fmi3Error);

    fmi3FreeInstance(cs);
    fmi3FreeInstance(me);
    fmi3FreeInstance(cs);
    CHECK(fmi3Reset(me), fmi3Error);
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
