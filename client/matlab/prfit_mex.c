/*
 * prfit_mex.c - MATLAB/Octave MEX gateway to the prfit C client (client/c/include/prfit.h).
 *
 * Called through the wrapper prfit.m; the commands (first argument, a string):
 *
 *   h = prfit_mex('connect', service, deadline_s)   service '' = $PRFIT_SERVICE, else "prfit";
 *                                                   deadline_s <= 0 = the library default
 *   m = prfit_mex('load', h, structure, task)       task '' = "hrc", else task TOML text
 *   m = prfit_mex('layout', h, model_id)            the same struct for a model h loaded
 *   r = prfit_mex('evaluate', h, model_id, X)       X: n-by-dim double, one particle per row
 *   prfit_mex('close', h)                           h is invalid afterwards (closing twice is an error)
 *
 * h is a positive integer (a slot of this MEX file's handle table), model_id a uint64 scalar.
 * The model struct m has the fields
 *   id (uint64), dim, record_width, n_objectives, n_constraints (doubles),
 *   lower, upper (1-by-dim, the bounds of the normalized parameters, docs/model.md §1.7),
 *   names, units (1-by-dim cellstr), objectives, objective_units (1-by-n_objectives cellstr),
 *   constraints, constraint_units (1-by-n_constraints cellstr).
 * The result struct r has, for the n rows of X in order (docs/model.md §9.3),
 *   fval, stage (stage code), assembly_mode (NaN = none), eval_us (n-by-1),
 *   stage_name (n-by-1 cellstr), objectives (normalized, n-by-n_objectives),
 *   physical (SI units, n-by-n_objectives), constraints (raw g, <= 0 feasible, n-by-n_constraints).
 *
 * Failures raise an error with identifier "prfit:<status name>" (e.g. "prfit:no_server",
 * "prfit:dimension_mismatch", "prfit:invalid_argument") and the library's message.
 *
 * Lifetimes: each handle owns one prfit_client. 'close' frees it; clearing the MEX file
 * (clear prfit_mex, clear all) or leaving MATLAB/Octave frees every open handle (mexAtExit).
 *
 * Build (Octave):  mkoctfile --mex -Iclient/c/include client/matlab/prfit_mex.c \
 *                      -Ltarget/release -lprfit -Wl,-rpath,$PWD/target/release
 * Build (MATLAB):  see client/matlab/README.md.
 *
 * SPDX-License-Identifier: MIT OR Apache-2.0
 */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "mex.h"
#include "prfit.h"

/* Open handles at most (slots 1 .. MAX_HANDLES). */
#define MAX_HANDLES 64

static prfit_client *handles[MAX_HANDLES];
static int at_exit_registered = 0;

/* Frees every open handle (mexAtExit: the MEX file is cleared or the interpreter exits). */
static void close_all(void) {
    for (int i = 0; i < MAX_HANDLES; i++) {
        prfit_client_free(handles[i]);
        handles[i] = NULL;
    }
}

/* Raises the error of a failed library call (does not return). */
static void fail(const char *what, int status) {
    char msg[1024], id[64];
    prfit_last_error(msg, sizeof msg);
    snprintf(id, sizeof id, "prfit:%s", prfit_status_name(status));
    mexErrMsgIdAndTxt(id, "prfit: %s failed: %s (%d): %s", what, prfit_status_name(status), status, msg);
}

/* Raises a usage error (does not return). */
static void usage(const char *msg) {
    mexErrMsgIdAndTxt("prfit:usage", "prfit_mex: %s", msg);
}

/* A string argument (freed with the MEX call's memory); NULL for '' when empty_is_null. */
static char *string_arg(const mxArray *a, const char *what, int empty_is_null) {
    if (!mxIsChar(a)) {
        mexErrMsgIdAndTxt("prfit:usage", "prfit_mex: %s must be a string", what);
    }
    char *s = mxArrayToString(a);
    if (!s) {
        mexErrMsgIdAndTxt("prfit:usage", "prfit_mex: %s is not a valid string", what);
    }
    if (empty_is_null && s[0] == '\0') {
        mxFree(s);
        return NULL;
    }
    return s;
}

/* A real scalar double argument. */
static double scalar_arg(const mxArray *a, const char *what) {
    if (!mxIsDouble(a) || mxIsComplex(a) || mxGetNumberOfElements(a) != 1) {
        mexErrMsgIdAndTxt("prfit:usage", "prfit_mex: %s must be a real scalar double", what);
    }
    return mxGetScalar(a);
}

/* The slot index of a handle argument that is open. */
static int handle_arg(const mxArray *a) {
    double h = scalar_arg(a, "the handle");
    if (!(h >= 1 && h <= MAX_HANDLES) || h != (double)(int)h || !handles[(int)h - 1]) {
        usage("the handle is not an open prfit connection (prfit('connect', ...))");
    }
    return (int)h - 1;
}

/* A uint64 scalar model id argument. */
static uint64_t model_arg(const mxArray *a) {
    if (!mxIsUint64(a) || mxGetNumberOfElements(a) != 1) {
        usage("the model id must be a uint64 scalar (the id field of prfit('load', ...))");
    }
    return *(const uint64_t *)mxGetData(a);
}

/* 1-by-count cellstr of the layout texts of kind. */
static mxArray *names(prfit_client *c, uint64_t id, int kind, uint32_t count) {
    mxArray *cell = mxCreateCellMatrix(1, count);
    for (uint32_t i = 0; i < count; i++) {
        const char *text;
        int s = prfit_model_name(c, id, kind, i, &text);
        if (s != PRFIT_STATUS_OK) {
            fail("model_name", s);
        }
        mxSetCell(cell, i, mxCreateString(text));
    }
    return cell;
}

/* The model struct of model id (see the header comment). */
static mxArray *layout(prfit_client *c, uint64_t id) {
    static const char *fields[] = {"id", "dim", "record_width", "n_objectives", "n_constraints",
                                   "lower", "upper", "names", "units", "objectives", "objective_units",
                                   "constraints", "constraint_units"};
    uint32_t dim, width, n_obj, n_con;
    int s = prfit_model_shape(c, id, &dim, &width, &n_obj, &n_con);
    if (s != PRFIT_STATUS_OK) {
        fail("model_shape", s);
    }
    mxArray *lower = mxCreateDoubleMatrix(1, dim, mxREAL), *upper = mxCreateDoubleMatrix(1, dim, mxREAL);
    s = prfit_model_bounds(c, id, mxGetPr(lower), mxGetPr(upper), dim);
    if (s != PRFIT_STATUS_OK) {
        fail("model_bounds", s);
    }
    mxArray *m = mxCreateStructMatrix(1, 1, sizeof fields / sizeof fields[0], fields);
    mxArray *id_array = mxCreateNumericMatrix(1, 1, mxUINT64_CLASS, mxREAL);
    *(uint64_t *)mxGetData(id_array) = id;
    mxSetField(m, 0, "id", id_array);
    mxSetField(m, 0, "dim", mxCreateDoubleScalar(dim));
    mxSetField(m, 0, "record_width", mxCreateDoubleScalar(width));
    mxSetField(m, 0, "n_objectives", mxCreateDoubleScalar(n_obj));
    mxSetField(m, 0, "n_constraints", mxCreateDoubleScalar(n_con));
    mxSetField(m, 0, "lower", lower);
    mxSetField(m, 0, "upper", upper);
    mxSetField(m, 0, "names", names(c, id, PRFIT_NAME_PARAMETER, dim));
    mxSetField(m, 0, "units", names(c, id, PRFIT_NAME_PARAMETER_UNIT, dim));
    mxSetField(m, 0, "objectives", names(c, id, PRFIT_NAME_OBJECTIVE, n_obj));
    mxSetField(m, 0, "objective_units", names(c, id, PRFIT_NAME_OBJECTIVE_UNIT, n_obj));
    mxSetField(m, 0, "constraints", names(c, id, PRFIT_NAME_CONSTRAINT, n_con));
    mxSetField(m, 0, "constraint_units", names(c, id, PRFIT_NAME_CONSTRAINT_UNIT, n_con));
    return m;
}

/* n-by-count double matrix of the record entries first .. first + count - 1. */
static mxArray *columns(const double *rec, uint32_t n, uint32_t width, uint32_t first, uint32_t count) {
    mxArray *a = mxCreateDoubleMatrix(n, count, mxREAL);
    double *dst = mxGetPr(a);
    for (uint32_t k = 0; k < count; k++) {
        for (uint32_t i = 0; i < n; i++) {
            dst[(size_t)k * n + i] = rec[(size_t)i * width + first + k];
        }
    }
    return a;
}

/* The result struct of evaluating the rows of x (see the header comment). */
static mxArray *evaluate(prfit_client *c, uint64_t id, const mxArray *x) {
    static const char *fields[] = {"fval", "stage", "stage_name", "assembly_mode", "eval_us",
                                   "objectives", "physical", "constraints"};
    if (!mxIsDouble(x) || mxIsComplex(x) || mxIsSparse(x) || mxGetNumberOfDimensions(x) != 2) {
        usage("X must be a real, full n-by-dim double matrix");
    }
    uint32_t dim, width, n_obj, n_con;
    int s = prfit_model_shape(c, id, &dim, &width, &n_obj, &n_con);
    if (s != PRFIT_STATUS_OK) {
        fail("model_shape", s);
    }
    size_t n = mxGetM(x);
    if (mxGetN(x) != dim) {
        mexErrMsgIdAndTxt("prfit:dimension_mismatch", "prfit_mex: X has %zu columns, the model has dimension %u",
                          (size_t)mxGetN(x), (unsigned)dim);
    }
    if (n == 0 || n > UINT32_MAX) {
        usage("X must have between 1 and 2^32 - 1 rows");
    }
    /* MATLAB stores X column-major; the library reads one particle per row (row-major). */
    const double *xs = mxGetPr(x);
    double *rows = mxMalloc(n * dim * sizeof *rows);
    for (size_t i = 0; i < n; i++) {
        for (size_t j = 0; j < dim; j++) {
            rows[i * dim + j] = xs[j * n + i];
        }
    }
    double *rec = mxMalloc(n * width * sizeof *rec);
    s = prfit_evaluate(c, id, rows, (uint32_t)n, dim, rec, n * width);
    if (s != PRFIT_STATUS_OK) {
        fail("evaluate", s);
    }
    uint32_t n32 = (uint32_t)n;
    mxArray *r = mxCreateStructMatrix(1, 1, sizeof fields / sizeof fields[0], fields);
    mxSetField(r, 0, "fval", columns(rec, n32, width, PRFIT_RECORD_FVAL, 1));
    mxSetField(r, 0, "stage", columns(rec, n32, width, PRFIT_RECORD_STAGE_CODE, 1));
    mxSetField(r, 0, "assembly_mode", columns(rec, n32, width, PRFIT_RECORD_ASSEMBLY_MODE, 1));
    mxSetField(r, 0, "eval_us", columns(rec, n32, width, PRFIT_RECORD_EVAL_US, 1));
    mxSetField(r, 0, "objectives", columns(rec, n32, width, PRFIT_RECORD_OBJ_NORM, n_obj));
    mxSetField(r, 0, "physical", columns(rec, n32, width, PRFIT_RECORD_OBJ_NORM + n_obj, n_obj));
    mxSetField(r, 0, "constraints", columns(rec, n32, width, PRFIT_RECORD_OBJ_NORM + 2 * n_obj, n_con));
    mxArray *stage_names = mxCreateCellMatrix(n, 1);
    for (size_t i = 0; i < n; i++) {
        double code = rec[i * width + PRFIT_RECORD_STAGE_CODE];
        const char *name = (code >= 0 && code <= 1e6 && code == (double)(uint32_t)code)
                               ? prfit_stage_name((uint32_t)code)
                               : NULL;
        mxSetCell(stage_names, i, mxCreateString(name ? name : "?"));
    }
    mxSetField(r, 0, "stage_name", stage_names);
    mxFree(rows);
    mxFree(rec);
    return r;
}

static void cmd_connect(int nlhs, mxArray *plhs[], int nrhs, const mxArray *prhs[]) {
    if (nrhs != 3 || nlhs > 1) {
        usage("h = prfit_mex('connect', service, deadline_s)");
    }
    char *service = string_arg(prhs[1], "service", 1);
    double deadline_s = scalar_arg(prhs[2], "deadline_s");
    int slot = 0;
    while (slot < MAX_HANDLES && handles[slot]) {
        slot++;
    }
    if (slot == MAX_HANDLES) {
        usage("too many open connections (close some with prfit('close', p))");
    }
    prfit_client *c = prfit_client_new(service, deadline_s);
    mxFree(service);
    if (!c) {
        fail("connect", prfit_last_status());
    }
    if (!at_exit_registered) {
        mexAtExit(close_all);
        at_exit_registered = 1;
    }
    handles[slot] = c;
    plhs[0] = mxCreateDoubleScalar(slot + 1);
}

static void cmd_load(int nlhs, mxArray *plhs[], int nrhs, const mxArray *prhs[]) {
    if (nrhs != 4 || nlhs > 1) {
        usage("m = prfit_mex('load', h, structure, task)");
    }
    prfit_client *c = handles[handle_arg(prhs[1])];
    char *structure = string_arg(prhs[2], "structure", 0);
    char *task = string_arg(prhs[3], "task", 1);
    uint64_t id;
    int s = prfit_load_model(c, structure, task, &id, NULL, NULL, NULL, NULL);
    mxFree(structure);
    mxFree(task);
    if (s != PRFIT_STATUS_OK) {
        fail("load_model", s);
    }
    plhs[0] = layout(c, id);
}

static void cmd_layout(int nlhs, mxArray *plhs[], int nrhs, const mxArray *prhs[]) {
    if (nrhs != 3 || nlhs > 1) {
        usage("m = prfit_mex('layout', h, model_id)");
    }
    plhs[0] = layout(handles[handle_arg(prhs[1])], model_arg(prhs[2]));
}

static void cmd_evaluate(int nlhs, mxArray *plhs[], int nrhs, const mxArray *prhs[]) {
    if (nrhs != 4 || nlhs > 1) {
        usage("r = prfit_mex('evaluate', h, model_id, X)");
    }
    plhs[0] = evaluate(handles[handle_arg(prhs[1])], model_arg(prhs[2]), prhs[3]);
}

static void cmd_close(int nlhs, mxArray *plhs[], int nrhs, const mxArray *prhs[]) {
    (void)plhs;
    if (nrhs != 2 || nlhs > 0) {
        usage("prfit_mex('close', h)");
    }
    int slot = handle_arg(prhs[1]);
    prfit_client_free(handles[slot]);
    handles[slot] = NULL;
}

void mexFunction(int nlhs, mxArray *plhs[], int nrhs, const mxArray *prhs[]) {
    static const struct {
        const char *name;
        void (*run)(int, mxArray *[], int, const mxArray *[]);
    } commands[] = {{"connect", cmd_connect}, {"load", cmd_load},   {"layout", cmd_layout},
                    {"evaluate", cmd_evaluate}, {"close", cmd_close}};
    if (nrhs < 1) {
        usage("the first argument is a command: 'connect', 'load', 'layout', 'evaluate' or 'close'");
    }
    char *cmd = string_arg(prhs[0], "the command", 0);
    for (size_t i = 0; i < sizeof commands / sizeof commands[0]; i++) {
        if (strcmp(cmd, commands[i].name) == 0) {
            mxFree(cmd);
            commands[i].run(nlhs, plhs, nrhs, prhs);
            return;
        }
    }
    mexErrMsgIdAndTxt("prfit:usage", "prfit_mex: unknown command '%s'", cmd);
}
