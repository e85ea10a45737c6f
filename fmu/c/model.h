/* What the generic FMI layer's core (core.c, under fmi2Functions.c or fmi3Functions.c)
 * needs from a model.
 *
 * A model is x' = f(t, x, u, p), y = g(t, x, u, p): the plant (NX = 2n states, outputs of
 * x only) or a controller (no state, NX = 0; outputs of t and u: direct feedthrough).
 * The build writes config.h (sizes, identifier, GUID, HAS_MODEL_EXCHANGE) and variables.c
 * (the variable table) from fmu/variables.py or fmu/controller.py, and equations.c/.h with
 * CasADi; model.c adapts the CasADi calling convention. Nothing here is specific to the robot.
 */
#ifndef MODEL_H
#define MODEL_H

#include <stddef.h>
#include "config.h"

/* The length of an array of n entries: C has no arrays of 0 (a controller has no states). */
#define ARRAY_SIZE(n) ((n) > 0 ? (n) : 1)

typedef enum {
    KIND_STATE = 0,         /* x[index]: continuous state, exact start value */
    KIND_DERIVATIVE = 1,    /* xdot[index] */
    KIND_OUTPUT = 2,        /* y[index]: calculated output */
    KIND_INPUT = 3,         /* u[index] */
    KIND_PARAMETER = 4,     /* p[index]: model parameter, fixed after initialization */
    KIND_INTERNAL_STEP = 5, /* the RK4 sub-step bound, fixed after initialization */
    KIND_CONSTANT = 6       /* a value compiled into the equations: start, never set */
} VariableKind;

typedef struct {
    const char *name;
    VariableKind kind;
    int index;
    double start;
    double min; /* -INFINITY if none */
    double max; /* +INFINITY if none */
    int tunable; /* a parameter that may also be set between steps (variability tunable) */
    int starts;  /* a parameter that is the start of state x[starts], else -1 */
} VariableInfo;

extern const VariableInfo modelRealVariables[ARRAY_SIZE(N_REAL)];
extern const VariableInfo modelBooleanVariables[ARRAY_SIZE(N_BOOLEAN)];

/* Entries of a directional derivative: d[x; xdot; y]. */
#define N_DIRECTIONAL (2 * NX + NY)

typedef struct {
    const double **arg;
    double **res;
    void *iw;
    double *w;
    void *state; /* a model's own memory (the QP's solvers), or NULL */
} ModelWork;

/* Grows n_arg ... n_w to what the CasADi function f needs (f_work, its sizes). */
#define WORK_SIZES(f, n_arg, n_res, n_iw, n_w)                                   \
    do {                                                                          \
        casadi_int a_, r_, i_, w_;                                                \
        f##_work(&a_, &r_, &i_, &w_);                                             \
        if (a_ > n_arg) n_arg = a_;                                               \
        if (r_ > n_res) n_res = r_;                                               \
        if (i_ > n_iw) n_iw = i_;                                                 \
        if (w_ > n_w) n_w = w_;                                                   \
    } while (0)

typedef void *(*AllocateFn)(size_t, size_t);
typedef void (*FreeFn)(void *);

/* Work arrays for the CasADi functions (and the model's memory); 0 on success, else
 * *why says what failed. */
int model_work_alloc(ModelWork *work, AllocateFn allocate, const char **why);
void model_work_free(ModelWork *work, FreeFn release);
/* Forgets what earlier evaluations left in the model's memory (MODEL_HAS_MEMORY in
 * config.h: outputs that depend on earlier evaluations, as the QP's warm start does). */
void model_reset(ModelWork *work);

/* Equations; each returns 0 on success. */
int model_derivatives(ModelWork *work, double t, const double *x, const double *u,
                      const double *p, double *xdot);
int model_outputs(ModelWork *work, double t, const double *x, const double *u,
                  const double *p, double *y);
/* dz = d[x; xdot; y]/d[x; u] · [dx; du], by forward-mode AD. */
int model_directional(ModelWork *work, double t, const double *x, const double *u,
                      const double *p, const double *dx, const double *du, double *dz);

#endif
