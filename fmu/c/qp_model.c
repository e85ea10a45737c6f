/* The QP controller (controllers/qp.py) as a model of model.h: no state, outputs
 * y = [tau; qp_solve_us; qp_iterations; qp_violation; qp_soft; qp_fallback] of the
 * inputs u = [q; qd] at time t.
 *
 * Each evaluation is `QPController.torque`: the hard QP's matrices from the generated
 * qp_hard(t, q, qd), solved by OSQP (set up at the first call, then updated and
 * warm-started); if it has no solution, the soft QP (qp_soft, slacks with a heavy
 * penalty); if that fails too, the last good qdd, tau clipped to its limits. OSQP is its
 * own code generation with matrix updates (embedded mode 2: hard_workspace.c and
 * soft_workspace.c, set up on the programs at the exported start, and OSQP's sources;
 * Apache 2.0). The warm start and the last good qdd are the instance's memory:
 * model_reset forgets them.
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <string.h>
#include <time.h>

#include "equations.h"
#include "hard_workspace.h"
#include "core.h"
#include "model.h"
#include "osqp.h"
#include "qp_config.h"
#include "soft_workspace.h"

/* One program: its generated function, its OSQP workspace, its buffers. */
typedef struct {
    OSQPSolver *solver;
    int cold; /* the next solve starts as a new solver's: no warm start, the first rho */
    int nz, m, nP, nA;
    double *out[QP_OUTPUTS]; /* P_x, c, A_x, l, u, vec(M), Q */
    double *l, *u;           /* l, u clipped to +-OSQP_INFTY */
    int (*data)(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int);
} Problem;

typedef struct {
    Problem hard, soft;
    double last_qdd[QP_NJ];
    int counted; /* in `instances` */
} QPState;

static const double tauMax[QP_NJ] = QP_TAU_MAX;
/* The workspaces are OSQP's code generation: static, so one instance at a time. */
static int instances = 0;

static int problemAlloc(Problem *pr, AllocateFn allocate, OSQPSolver *solver, int nz, int m,
                        int nP, int nA) {
    int sizes[QP_OUTPUTS] = {nP, nz, nA, m, m, QP_NJ * QP_NJ, QP_NJ};
    pr->solver = solver;
    pr->cold = 1;
    pr->nz = nz;
    pr->m = m;
    pr->nP = nP;
    pr->nA = nA;
    for (int k = 0; k < QP_OUTPUTS; k++) {
        pr->out[k] = allocate((size_t)(sizes[k] > 0 ? sizes[k] : 1), sizeof(double));
        if (!pr->out[k]) return 1;
    }
    pr->l = allocate((size_t)m, sizeof(double));
    pr->u = allocate((size_t)m, sizeof(double));
    return (pr->l && pr->u) ? 0 : 1;
}

static void problemFree(Problem *pr, FreeFn release) {
    for (int k = 0; k < QP_OUTPUTS; k++) release(pr->out[k]);
    release(pr->l);
    release(pr->u);
}

/* Takes the one instance allowed (under the library's lock, coreLock: two threads
 * instantiating at once must not both have it); 0 if another instance has it. */
static int claim(void) {
    coreLock();
    int available = instances == 0;
    if (available) instances = 1;
    coreUnlock();
    return available;
}

int model_work_alloc(ModelWork *work, AllocateFn allocate, const char **why) {
    casadi_int n_arg = 0, n_res = 0, n_iw = 1, n_w = 1;
    memset(work, 0, sizeof *work);
    if (!claim()) {
        *why = "one instance at a time: its OSQP workspaces (OSQP's code generation) are "
               "static; free the other first";
        return 1;
    }
    *why = "out of memory";
    QPState *s = allocate(1, sizeof(QPState));
    work->state = s;
    if (s == NULL) {
        coreLock();
        instances = 0;
        coreUnlock();
        return 1;
    }
    memset(s, 0, sizeof *s); /* before anything can fail: model_work_free reads it */
    s->counted = 1;
    s->hard.data = qp_hard;
    s->soft.data = qp_soft;
    WORK_SIZES(qp_hard, n_arg, n_res, n_iw, n_w);
    WORK_SIZES(qp_soft, n_arg, n_res, n_iw, n_w);
    work->arg = allocate((size_t)n_arg, sizeof(double *));
    work->res = allocate((size_t)n_res, sizeof(double *));
    work->iw = allocate((size_t)n_iw, sizeof(casadi_int));
    work->w = allocate((size_t)n_w, sizeof(double));
    if (!(work->arg && work->res && work->iw && work->w)) return 1;
    return problemAlloc(&s->hard, allocate, &hard_solver, QP_HARD_N, QP_HARD_M, QP_HARD_NNZ_P,
                        QP_HARD_NNZ_A) ||
           problemAlloc(&s->soft, allocate, &soft_solver, QP_SOFT_N, QP_SOFT_M, QP_SOFT_NNZ_P,
                        QP_SOFT_NNZ_A);
}

void model_work_free(ModelWork *work, FreeFn release) {
    QPState *s = work->state;
    if (s) {
        problemFree(&s->hard, release);
        problemFree(&s->soft, release);
        if (s->counted) {
            coreLock();
            instances = 0;
            coreUnlock();
        }
    }
    release(s);
    release((void *)work->arg);
    release(work->res);
    release(work->iw);
    release(work->w);
}

void model_reset(ModelWork *work) {
    QPState *s = work->state;
    s->hard.cold = s->soft.cold = 1;
    memset(s->last_qdd, 0, sizeof s->last_qdd);
}

static int evaluate(ModelWork *work, Problem *pr, double t, const double *u,
                    const double *p) {
    double time = t;
    work->arg[0] = &time;
    work->arg[1] = u;
    work->arg[2] = u + QP_NJ;
#if QP_PLANNED
    work->arg[3] = &time; /* the planned self-motion's time */
#endif
    work->arg[3 + QP_PLANNED] = p; /* the FMU's parameters: the task */
    for (int k = 0; k < QP_OUTPUTS; k++) work->res[k] = pr->out[k];
    return pr->data(work->arg, work->res, work->iw, work->w, 0);
}

/* Solves the problem's last evaluation; its solution in *x (NULL if none) and the
 * iterations taken. 0 unless OSQP refused the data. A cold problem starts as a new
 * solver would (`QPController.reset`): no warm start, the first rho. */
static int solve(Problem *pr, const double **x, long *iterations) {
    double *l = pr->out[3], *u = pr->out[4];
    *x = NULL;
    *iterations = 0;
    for (int k = 0; k < pr->m; k++)
        if (l[k] > u[k]) return 0; /* crossed bounds: no solution */
    for (int k = 0; k < pr->m; k++) {
        pr->l[k] = fmax(l[k], -OSQP_INFTY);
        pr->u[k] = fmin(u[k], OSQP_INFTY);
    }
    if (pr->cold) {
        osqp_cold_start(pr->solver);
        if (osqp_update_rho(pr->solver, QP_RHO)) return 1;
        pr->cold = 0;
    }
    if (osqp_update_data_vec(pr->solver, pr->out[1], pr->l, pr->u) ||
        osqp_update_data_mat(pr->solver, pr->out[0], OSQP_NULL, pr->nP, pr->out[2],
                             OSQP_NULL, pr->nA))
        return 1;
    osqp_solve(pr->solver);
    OSQPInfo *info = pr->solver->info;
    *iterations = (long)info->iter;
    const double *z = pr->solver->solution->x;
    for (int k = 0; k < pr->nz; k++)
        if (!isfinite(z[k])) { /* poisoned (an enormous input): the next solve starts cold */
            pr->cold = 1;
            return 0;
        }
    if (info->status_val != OSQP_SOLVED && info->status_val != OSQP_SOLVED_INACCURATE)
        return 0;
    *x = z;
    return 0;
}

static double seconds(void) {
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    return (double)now.tv_sec + 1e-9 * (double)now.tv_nsec;
}

int model_derivatives(ModelWork *work, double t, const double *x, const double *u,
                      const double *p, double *xdot) {
    (void)work; (void)t; (void)x; (void)u; (void)p; (void)xdot;
    return 0; /* no state */
}

int model_outputs(ModelWork *work, double t, const double *x, const double *u,
                  const double *p, double *y) {
    (void)x;
    QPState *s = work->state;
    double start = seconds();
    const double *z;
    long iterations, more;
    Problem *pr = &s->hard;
    int soft = 0;
    if (evaluate(work, pr, t, u, p) || solve(pr, &z, &iterations)) return 1;
    if (z == NULL) {
        pr = &s->soft;
        soft = 1;
        if (evaluate(work, pr, t, u, p) || solve(pr, &z, &more)) return 1;
        iterations += more;
    }
    const double *M = pr->out[5], *Q = pr->out[6];
    const double *qdd = z ? z : s->last_qdd;
    double violation = 0.0;
    for (int i = 0; i < QP_NJ; i++) {
        double tau = Q[i];
        for (int j = 0; j < QP_NJ; j++) tau += M[i + QP_NJ * j] * qdd[j];
        y[i] = tau;
    }
    if (z == NULL) { /* the violation: the N.m clipped off */
        for (int i = 0; i < QP_NJ; i++) {
            violation = fmax(violation, fabs(y[i]) - tauMax[i]);
            y[i] = fmin(tauMax[i], fmax(-tauMax[i], y[i]));
        }
    } else {
        memcpy(s->last_qdd, z, sizeof s->last_qdd);
        for (int k = QP_NJ; soft && k < pr->nz; k++) violation = fmax(violation, z[k]);
        for (int i = 0; i < QP_NJ; i++) violation = fmax(violation, fabs(y[i]) - tauMax[i]);
    }
    y[QP_NJ] = (seconds() - start) * 1e6;
    y[QP_NJ + 1] = (double)iterations;
    y[QP_NJ + 2] = violation;
    y[QP_NJ + 3] = soft;
    y[QP_NJ + 4] = z == NULL;
    return 0;
}

int model_directional(ModelWork *work, double t, const double *x, const double *u,
                      const double *p, const double *dx, const double *du, double *dz) {
    (void)work; (void)t; (void)x; (void)u; (void)p; (void)dx; (void)du; (void)dz;
    return 1; /* not provided: providesDirectionalDerivative is false */
}
