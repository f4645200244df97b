/*
 * evaluate.c - evaluate particles through a running prfit-server with the C client (prfit.h).
 *
 *   evaluate [-s SERVICE] [-t TASK] [-d DEADLINE_S] STRUCTURE [PARTICLE ...]
 *   evaluate [-s SERVICE] [-t TASK] [-d DEADLINE_S] -r N [-S SEED] STRUCTURE
 *
 *   -s SERVICE     service-name prefix (default: $PRFIT_SERVICE, else "prfit")
 *   -t TASK        "hrc" (default) or the path of a task TOML file
 *   -d DEADLINE_S  per-call deadline in seconds (default 60)
 *   -r N           random search: evaluate N particles drawn uniformly inside the model's bounds
 *                  (prfit_model_bounds), in batches of up to 64, and print the best
 *   -S SEED        seed of the random search (default 1); the same seed gives the same output
 *   STRUCTURE      e.g. 6-RUS:G6P4 or null:3
 *   PARTICLE       comma-separated normalized parameters, as many as the model dimension.
 *                  Without PARTICLE arguments, particles are read from standard input, one per
 *                  line (numbers separated by commas and/or blanks; empty lines and lines
 *                  starting with '#' are skipped).
 *
 * Prints one line per particle (doubles with 17 significant digits, so they read back exactly):
 *
 *   <i> fval=<v> stage=<code>:<name> mode=<v> obj_norm=<v,...> obj_phys=<v,...> g=<v,...>
 *
 * With -r, the layout it read, then the best particle (lowest fval, the first on ties):
 *
 *   parameter <j> name=<name> lower=<v> upper=<v> unit=<unit>
 *   objective <k> name=<name> unit=<unit>
 *   constraint <k> name=<name> unit=<unit>
 *   best <i> fval=<v> stage=<code>:<name> x=<v,...>
 *   searched <N> particles in <b> batches
 *
 * Particle i of the search is x[j] = lower[j] + u * (upper[j] - lower[j]) with u the next
 * 53-bit uniform in [0, 1) of splitmix64 started at SEED, drawn in particle-major order.
 *
 * Exit status: 0 success, 1 connection or evaluation failure, 2 usage or input error.
 *
 * Build (see prfit.h): cc -std=c11 evaluate.c -Iclient/c/include -Ltarget/release -lprfit
 */
#include <errno.h>
#include <inttypes.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "prfit.h"

#define EXIT_FAILED 1
#define EXIT_USAGE 2

/* Growable row-major particle matrix. */
typedef struct {
    double *x;
    size_t len, cap;  /* doubles */
    uint32_t n, d;    /* particles, parameters per particle (0 = not known yet) */
} particles;

static void usage(void) {
    fprintf(stderr, "usage: evaluate [-s SERVICE] [-t TASK] [-d DEADLINE_S] STRUCTURE [PARTICLE ...]\n"
                    "       evaluate [-s SERVICE] [-t TASK] [-d DEADLINE_S] -r N [-S SEED] STRUCTURE\n");
}

/* Prints the last library error with a context and returns EXIT_FAILED. */
static int report(const char *what, int status) {
    char msg[1024];
    prfit_last_error(msg, sizeof msg);
    fprintf(stderr, "evaluate: %s failed: %s (%d): %s\n", what, prfit_status_name(status), status, msg);
    return EXIT_FAILED;
}

static int push(particles *p, double v) {
    if (p->len == p->cap) {
        size_t cap = p->cap ? 2 * p->cap : 64;
        double *x = realloc(p->x, cap * sizeof *x);
        if (!x) {
            return -1;
        }
        p->x = x;
        p->cap = cap;
    }
    p->x[p->len++] = v;
    return 0;
}

/* Appends one particle parsed from text (numbers separated by commas and/or blanks). Returns 0,
 * or EXIT_USAGE after printing a message. A line without numbers is skipped (returns 0). */
static int parse_particle(particles *p, const char *text, const char *where) {
    size_t start = p->len;
    const char *s = text;
    for (;;) {
        while (*s == ' ' || *s == '\t' || *s == ',' || *s == '\r' || *s == '\n') {
            s++;
        }
        if (*s == '\0') {
            break;
        }
        char *end;
        errno = 0;
        double v = strtod(s, &end);
        if (end == s || errno == ERANGE) {
            fprintf(stderr, "evaluate: %s: invalid number at \"%.20s\"\n", where, s);
            return EXIT_USAGE;
        }
        if (push(p, v) != 0) {
            fprintf(stderr, "evaluate: out of memory\n");
            return EXIT_USAGE;
        }
        s = end;
    }
    size_t count = p->len - start;
    if (count == 0) {
        return 0;
    }
    if (p->d == 0) {
        p->d = (uint32_t)count;
    } else if (count != p->d) {
        fprintf(stderr, "evaluate: %s: %zu values, the previous particles have %" PRIu32 "\n", where, count, p->d);
        return EXIT_USAGE;
    }
    p->n++;
    return 0;
}

static int read_stdin(particles *p) {
    char line[65536];
    unsigned long lineno = 0;
    while (fgets(line, sizeof line, stdin)) {
        lineno++;
        if (!strchr(line, '\n') && !feof(stdin)) {
            fprintf(stderr, "evaluate: stdin line %lu is too long\n", lineno);
            return EXIT_USAGE;
        }
        if (line[0] == '#') {
            continue;
        }
        char where[64];
        snprintf(where, sizeof where, "stdin line %lu", lineno);
        int rc = parse_particle(p, line, where);
        if (rc != 0) {
            return rc;
        }
    }
    return 0;
}

/* Reads a whole file into a NUL-terminated buffer (caller frees); NULL on failure. */
static char *read_file(const char *path) {
    FILE *f = fopen(path, "rb");
    if (!f) {
        return NULL;
    }
    size_t len = 0, cap = 4096;
    char *buf = malloc(cap);
    while (buf) {
        len += fread(buf + len, 1, cap - 1 - len, f);
        if (len < cap - 1) {
            break;
        }
        char *bigger = realloc(buf, 2 * cap);
        if (!bigger) {
            free(buf);
            buf = NULL;
            break;
        }
        buf = bigger;
        cap *= 2;
    }
    int failed = ferror(f);
    fclose(f);
    if (buf && failed) {
        free(buf);
        return NULL;
    }
    if (buf) {
        buf[len] = '\0';
    }
    return buf;
}

static void print_list(const char *name, const double *v, uint32_t count) {
    printf(" %s=", name);
    for (uint32_t k = 0; k < count; k++) {
        printf(k ? ",%.17g" : "%.17g", v[k]);
    }
}

/* Name of a stage code of a record, or "?". */
static const char *stage_of(double code) {
    const char *stage = (code >= 0.0 && code <= 1e6 && code == floor(code)) ? prfit_stage_name((uint32_t)code) : NULL;
    return stage ? stage : "?";
}

/* splitmix64: the next 64-bit output of the generator with state *s. */
static uint64_t splitmix64(uint64_t *s) {
    uint64_t z = (*s += UINT64_C(0x9E3779B97F4A7C15));
    z = (z ^ (z >> 30)) * UINT64_C(0xBF58476D1CE4E5B9);
    z = (z ^ (z >> 27)) * UINT64_C(0x94D049BB133111EB);
    return z ^ (z >> 31);
}

/* Prints a layout text of the model (prfit_model_name), "?" if it cannot be read. */
static void print_name(prfit_client *c, uint64_t id, int kind, uint32_t index, const char *key) {
    const char *text = NULL;
    printf(" %s=%s", key, prfit_model_name(c, id, kind, index, &text) == PRFIT_STATUS_OK ? text : "?");
}

/* Prints the layout of the model, then searches n_search particles drawn inside its bounds. */
static int search(prfit_client *c, uint64_t id, uint32_t dim, uint32_t width, uint32_t n_obj, uint32_t n_con,
                  unsigned long n_search, uint64_t seed) {
    enum { BATCH = 64 };
    int rc = EXIT_FAILED;
    double *lower = malloc(dim * sizeof *lower), *upper = malloc(dim * sizeof *upper);
    double *x = malloc((size_t)BATCH * dim * sizeof *x), *best_x = malloc(dim * sizeof *best_x);
    double *out = malloc((size_t)BATCH * width * sizeof *out);
    if (!lower || !upper || !x || !best_x || !out) {
        fprintf(stderr, "evaluate: out of memory\n");
        goto done;
    }
    int s = prfit_model_bounds(c, id, lower, upper, dim);
    if (s != PRFIT_STATUS_OK) {
        rc = report("model_bounds", s);
        goto done;
    }
    for (uint32_t j = 0; j < dim; j++) {
        printf("parameter %" PRIu32, j);
        print_name(c, id, PRFIT_NAME_PARAMETER, j, "name");
        printf(" lower=%.17g upper=%.17g", lower[j], upper[j]);
        print_name(c, id, PRFIT_NAME_PARAMETER_UNIT, j, "unit");
        printf("\n");
    }
    for (uint32_t k = 0; k < n_obj; k++) {
        printf("objective %" PRIu32, k);
        print_name(c, id, PRFIT_NAME_OBJECTIVE, k, "name");
        print_name(c, id, PRFIT_NAME_OBJECTIVE_UNIT, k, "unit");
        printf("\n");
    }
    for (uint32_t k = 0; k < n_con; k++) {
        printf("constraint %" PRIu32, k);
        print_name(c, id, PRFIT_NAME_CONSTRAINT, k, "name");
        print_name(c, id, PRFIT_NAME_CONSTRAINT_UNIT, k, "unit");
        printf("\n");
    }
    uint64_t state = seed;
    unsigned long done_n = 0, batches = 0, best_i = 0;
    double best_fval = INFINITY, best_stage = NAN;
    while (done_n < n_search) {
        uint32_t n = (uint32_t)(n_search - done_n < BATCH ? n_search - done_n : BATCH);
        for (size_t i = 0; i < (size_t)n * dim; i++) {
            double u = (double)(splitmix64(&state) >> 11) * 0x1p-53;
            uint32_t j = (uint32_t)(i % dim);
            x[i] = lower[j] + u * (upper[j] - lower[j]);
        }
        s = prfit_evaluate(c, id, x, n, dim, out, (size_t)n * width);
        if (s != PRFIT_STATUS_OK) {
            rc = report("evaluate", s);
            goto done;
        }
        for (uint32_t i = 0; i < n; i++) {
            const double *r = out + (size_t)i * width;
            if (r[PRFIT_RECORD_FVAL] < best_fval) {
                best_fval = r[PRFIT_RECORD_FVAL];
                best_stage = r[PRFIT_RECORD_STAGE_CODE];
                best_i = done_n + i;
                memcpy(best_x, x + (size_t)i * dim, dim * sizeof *x);
            }
        }
        done_n += n;
        batches++;
    }
    printf("best %lu fval=%.17g stage=%.17g:%s", best_i, best_fval, best_stage, stage_of(best_stage));
    print_list("x", best_x, dim);
    printf("\nsearched %lu particles in %lu batches\n", done_n, batches);
    rc = fflush(stdout) == 0 ? 0 : EXIT_FAILED;
done:
    free(lower);
    free(upper);
    free(x);
    free(best_x);
    free(out);
    return rc;
}

static int run(const char *service, const char *task, double deadline_s, const char *structure,
               const particles *p, unsigned long n_search, uint64_t seed) {
    prfit_client *client = prfit_client_new(service, deadline_s);
    if (!client) {
        return report("connect", prfit_last_status());
    }
    int rc = EXIT_FAILED;
    double *out = NULL;
    size_t out_len = 0;
    uint64_t model_id;
    uint32_t dim, width, n_obj, n_con;
    int s = prfit_load_model(client, structure, task, &model_id, &dim, &width, &n_obj, &n_con);
    if (s != PRFIT_STATUS_OK) {
        rc = report("load_model", s);
        goto done;
    }
    if (n_search > 0) {
        rc = search(client, model_id, dim, width, n_obj, n_con, n_search, seed);
        goto done;
    }
    if (p->d != dim) {
        fprintf(stderr, "evaluate: particles have %" PRIu32 " values, %s has dimension %" PRIu32 "\n", p->d, structure, dim);
        rc = EXIT_USAGE;
        goto done;
    }
    out_len = (size_t)p->n * width;
    out = malloc(out_len * sizeof *out);
    if (!out) {
        fprintf(stderr, "evaluate: out of memory\n");
        goto done;
    }
    s = prfit_evaluate(client, model_id, p->x, p->n, p->d, out, out_len);
    if (s != PRFIT_STATUS_OK) {
        rc = report("evaluate", s);
        goto done;
    }
    for (uint32_t i = 0; i < p->n; i++) {
        const double *r = out + (size_t)i * width;  /* always step by the record width */
        double code = r[PRFIT_RECORD_STAGE_CODE];
        printf("%" PRIu32 " fval=%.17g stage=%.17g:%s mode=%.17g", i, r[PRFIT_RECORD_FVAL], code, stage_of(code),
               r[PRFIT_RECORD_ASSEMBLY_MODE]);
        print_list("obj_norm", r + PRFIT_RECORD_OBJ_NORM, n_obj);
        print_list("obj_phys", r + PRFIT_RECORD_OBJ_NORM + n_obj, n_obj);
        print_list("g", r + PRFIT_RECORD_OBJ_NORM + 2 * n_obj, n_con);
        printf("\n");
    }
    rc = fflush(stdout) == 0 ? 0 : EXIT_FAILED;
done:
    free(out);
    prfit_client_free(client);
    return rc;
}

int main(int argc, char **argv) {
    const char *service = NULL, *task_arg = "hrc";
    double deadline_s = 60.0;
    unsigned long n_search = 0;
    uint64_t seed = 1;
    int i = 1;
    for (; i < argc && argv[i][0] == '-' && argv[i][1] != '\0'; i += 2) {
        if (i + 1 >= argc) {
            usage();
            return EXIT_USAGE;
        }
        if (strcmp(argv[i], "-s") == 0) {
            service = argv[i + 1];
        } else if (strcmp(argv[i], "-t") == 0) {
            task_arg = argv[i + 1];
        } else if (strcmp(argv[i], "-d") == 0) {
            char *end;
            deadline_s = strtod(argv[i + 1], &end);
            if (*end != '\0' || !(deadline_s > 0.0)) {
                fprintf(stderr, "evaluate: invalid deadline \"%s\"\n", argv[i + 1]);
                return EXIT_USAGE;
            }
        } else if (strcmp(argv[i], "-r") == 0 || strcmp(argv[i], "-S") == 0) {
            char *end;
            errno = 0;
            unsigned long long v = strtoull(argv[i + 1], &end, 10);
            if (*end != '\0' || end == argv[i + 1] || argv[i + 1][0] == '-' || errno == ERANGE ||
                (argv[i][1] == 'r' && (v == 0 || v > 100000000ULL))) {
                fprintf(stderr, "evaluate: invalid %s \"%s\"\n", argv[i], argv[i + 1]);
                return EXIT_USAGE;
            }
            if (argv[i][1] == 'r') {
                n_search = (unsigned long)v;
            } else {
                seed = (uint64_t)v;
            }
        } else {
            usage();
            return EXIT_USAGE;
        }
    }
    if (i >= argc) {
        usage();
        return EXIT_USAGE;
    }
    const char *structure = argv[i++];

    particles p = {0};
    int rc = 0;
    if (n_search > 0) {
        if (i < argc) {
            fprintf(stderr, "evaluate: -r takes no particles\n");
            rc = EXIT_USAGE;
        }
    } else if (i < argc) {
        for (; i < argc && rc == 0; i++) {
            char where[64];
            snprintf(where, sizeof where, "argument %d", i);
            rc = parse_particle(&p, argv[i], where);
        }
    } else {
        rc = read_stdin(&p);
    }
    if (rc == 0 && n_search == 0 && p.n == 0) {
        fprintf(stderr, "evaluate: no particles given\n");
        rc = EXIT_USAGE;
    }

    char *task_text = NULL;
    const char *task = task_arg;
    if (rc == 0 && strcmp(task_arg, "hrc") != 0) {
        task_text = read_file(task_arg);
        if (!task_text) {
            fprintf(stderr, "evaluate: cannot read task file \"%s\": %s\n", task_arg, strerror(errno));
            rc = EXIT_USAGE;
        }
        task = task_text;
    }
    if (rc == 0) {
        rc = run(service, task, deadline_s, structure, &p, n_search, seed);
    }
    free(task_text);
    free(p.x);
    return rc;
}
