/* The co-simulation loop in C (cosim/loop/compiled_loop.py; docs/performance.md).
 *
 * One step is what cosim/run/master.py `loop` does in Python, in the same order on the same
 * buffers: the controller's compiled law, the recorder's compiled row and watch (both
 * CasADi-generated C, called through their generated entry points), then the plant FMU's
 * set-inputs, doStep and get-outputs (FMI 2.0 or 3.0, resolved once from its binary).
 * `loop_run` runs steps until something needs Python (a full block of rows, an event of the
 * law, the watch, an FMI error, the end) and says which; it resumes where it stopped. */

#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <string.h>
#include <time.h>

typedef long long casadi_int; /* CasADi's generated code's default */
typedef int (*casadi_function)(const double **arg, double **res, casadi_int *iw, double *w,
                               int mem);

typedef int (*fmi2_set_real)(void *, const unsigned int *, size_t, const double *);
typedef int (*fmi2_get_real)(void *, const unsigned int *, size_t, double *);
typedef int (*fmi2_do_step)(void *, double, double, int);
typedef int (*fmi3_set_float64)(void *, const unsigned int *, size_t, const double *, size_t);
typedef int (*fmi3_get_float64)(void *, const unsigned int *, size_t, double *, size_t);
typedef int (*fmi3_do_step)(void *, double, double, bool, bool *, bool *, bool *, double *);

/* A CasADi function with its argument, result and work arrays. */
typedef struct {
    casadi_function eval;
    const double **arg;
    double **res;
    casadi_int *iw;
    double *w;
} Call;

enum { STEP_START, STEP_RECORD, STEP_PLANT };           /* where a step resumes */
enum { BLOCK_FULL = 1, EVENT, WATCH, FMI_ERROR, COMPLETED }; /* why loop_run returned */
enum { SET_INPUTS, DO_STEP, GET_OUTPUTS };              /* the FMI call that failed */

typedef struct {
    /* the plant FMU */
    int fmi_version; /* 2 or 3 */
    void *component;
    void *set_inputs, *do_step, *get_outputs;
    const unsigned int *input_vr, *output_vr;
    size_t n_inputs, n_outputs;
    double *u, *y; /* its input and output buffers */
    /* the controller: reads law_time and law_inputs (q, q̇), writes tau and diagnostics */
    Call law;
    double *law_time, *law_inputs;
    size_t n_law_inputs;
    double *tau, *diagnostics;
    long event_index; /* the diagnostic whose sign is the law's event, -1: none */
    int in_event;
    /* the recorder: reads now, y, tau, diagnostics; writes row and check */
    Call recorder;
    double *now, *row, *check;
    size_t columns;
    double *block; /* block_rows × columns, the rows not yet handed to Python */
    long block_rows, filled;
    double *controller_time; /* s per step of the law's call */
    double h;
    long steps;
    int jacobi;
    /* the loop's position and what stopped it */
    long k;
    int phase;
    long taken;
    int code;        /* the watch's code (WATCH) */
    int failed_call; /* FMI_ERROR: which call */
    int fmi_status;
} Loop;

/* sizeof(Loop), which cosim/loop/compiled_loop.py checks its layout against. */
size_t loop_size(void) { return sizeof(Loop); }

static double seconds(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int plant_step(Loop *L, double t) {
    memcpy(L->u, L->tau, L->n_inputs * sizeof(double));
    int status;
    if (L->fmi_version == 2) {
        status = ((fmi2_set_real)L->set_inputs)(L->component, L->input_vr, L->n_inputs, L->u);
        if (status > 1) return L->failed_call = SET_INPUTS, status;
        status = ((fmi2_do_step)L->do_step)(L->component, t, L->h, 1);
        if (status > 1) return L->failed_call = DO_STEP, status;
        status = ((fmi2_get_real)L->get_outputs)(L->component, L->output_vr, L->n_outputs,
                                                 L->y);
        if (status > 1) return L->failed_call = GET_OUTPUTS, status;
        return 0;
    }
    status = ((fmi3_set_float64)L->set_inputs)(L->component, L->input_vr, L->n_inputs, L->u,
                                               L->n_inputs);
    if (status > 1) return L->failed_call = SET_INPUTS, status;
    bool event = false, terminate = false, early = false;
    double last = 0.0;
    status = ((fmi3_do_step)L->do_step)(L->component, t, L->h, true, &event, &terminate,
                                        &early, &last);
    if (status > 1) return L->failed_call = DO_STEP, status;
    status = ((fmi3_get_float64)L->get_outputs)(L->component, L->output_vr, L->n_outputs,
                                                L->y, L->n_outputs);
    if (status > 1) return L->failed_call = GET_OUTPUTS, status;
    return 0;
}

static void sample(Loop *L, double t) {
    memcpy(L->law_inputs, L->y, L->n_law_inputs * sizeof(double));
    L->law_time[0] = t;
}

/* Steps from (k, phase) on; returns BLOCK_FULL, EVENT, WATCH, FMI_ERROR or COMPLETED. */
int loop_run(Loop *L) {
    for (;;) {
        const long k = L->k;
        const double t = (double)k * L->h;
        if (L->phase == STEP_START) {
            L->now[0] = t;
            if (!L->jacobi) sample(L, t);
            const double start = seconds();
            L->law.eval(L->law.arg, L->law.res, L->law.iw, L->law.w, 0);
            L->controller_time[k] = seconds() - start;
            if (L->jacobi) sample(L, t); /* the sample for the next step */
            L->phase = STEP_RECORD;
            if (L->event_index >= 0 && (L->diagnostics[L->event_index] > 0) != L->in_event) {
                L->in_event = !L->in_event;
                return EVENT;
            }
        }
        if (L->phase == STEP_RECORD) {
            L->recorder.eval(L->recorder.arg, L->recorder.res, L->recorder.iw, L->recorder.w,
                             0);
            memcpy(L->block + (size_t)L->filled * L->columns, L->row,
                   L->columns * sizeof(double));
            L->filled++;
            L->phase = STEP_PLANT;
            int code = (int)L->check[0];
            if (code == 0 && isnan(L->check[1])) code = 1;
            if (code) return L->code = code, WATCH;
            if (L->filled == L->block_rows) return BLOCK_FULL;
        }
        if (k == L->steps) return COMPLETED;
        const int status = plant_step(L, t);
        if (status) return L->fmi_status = status, FMI_ERROR;
        L->taken = k + 1;
        L->k = k + 1;
        L->phase = STEP_START;
    }
}
