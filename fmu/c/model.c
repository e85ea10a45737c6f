/* Adapts CasADi's generated calling convention (equations.h) to model.h. */
#include "model.h"
#include "equations.h"

int model_work_alloc(ModelWork *work, AllocateFn allocate, const char **why) {
    *why = "out of memory";
    casadi_int n_arg = 0, n_res = 0, n_iw = 1, n_w = 1;
    WORK_SIZES(eq_ode, n_arg, n_res, n_iw, n_w);
    WORK_SIZES(eq_outputs, n_arg, n_res, n_iw, n_w);
    WORK_SIZES(eq_directional, n_arg, n_res, n_iw, n_w);
    work->arg = allocate((size_t)n_arg, sizeof(double *));
    work->res = allocate((size_t)n_res, sizeof(double *));
    work->iw = allocate((size_t)n_iw, sizeof(casadi_int));
    work->w = allocate((size_t)n_w, sizeof(double));
    work->state = NULL;
    return (work->arg && work->res && work->iw && work->w) ? 0 : 1;
}

void model_reset(ModelWork *work) { (void)work; /* no memory */ }

void model_work_free(ModelWork *work, FreeFn release) {
    release((void *)work->arg);
    release(work->res);
    release(work->iw);
    release(work->w);
}

int model_derivatives(ModelWork *work, double t, const double *x, const double *u,
                      const double *p, double *xdot) {
    work->arg[0] = &t;
    work->arg[1] = x;
    work->arg[2] = u;
    work->arg[3] = p;
    work->res[0] = xdot;
    return eq_ode(work->arg, work->res, work->iw, work->w, 0);
}

int model_outputs(ModelWork *work, double t, const double *x, const double *u,
                  const double *p, double *y) {
    work->arg[0] = &t;
    work->arg[1] = x;
    work->arg[2] = u;
    work->arg[3] = p;
    work->res[0] = y;
    return eq_outputs(work->arg, work->res, work->iw, work->w, 0);
}

int model_directional(ModelWork *work, double t, const double *x, const double *u,
                      const double *p, const double *dx, const double *du, double *dz) {
    work->arg[0] = &t;
    work->arg[1] = x;
    work->arg[2] = u;
    work->arg[3] = p;
    work->arg[4] = dx;
    work->arg[5] = du;
    work->res[0] = dz;
    return eq_directional(work->arg, work->res, work->iw, work->w, 0);
}
