/* Per-op bench: every op descriptor (the same ones the tests use) at its
 * training-sized shape, on the OpenCL device and on the scalar reference
 * (the MLP as a whole is in bench_throughput.c), or at --shape (with --only).
 * Min, median and max of --reps runs after a warm-up (the rates are of the
 * median); ratios are measured in this one run.
 * usage: bench_ops [--reps N] [--no-ref] [--json FILE] [--only OP [--shape D0,D1,...]] */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "nerfcl/op_desc.h"
#include "bench_util.h"


/* min, median and max seconds of reps runs of op on be (after one warm-up) */
typedef struct {
    double min, med, max;
} op_time;

static op_time time_op(nc_backend *be, nc_op_case *c, int reps)
{
    nc_buf *bufs[NC_CASE_MAX_T];
    for (int i = 0; i < c->n_t; i++) {
        nc_tensor *t = &c->t[i];
        if (be->buf_alloc(be, t->count * 4 + 4, &bufs[i]) != NC_OK ||
            be->buf_write(bufs[i], 0, t->count * 4, t->host) != NC_OK) {
            fprintf(stderr, "bench: %s\n", nc_last_error());
            exit(1);
        }
    }
    double *ts = malloc(sizeof(double) * (reps + 1));
    for (int r = -1; r < reps; r++) {
        /* INOUT tensors are refreshed by rewriting inputs only when they matter for timing: they do not */
        double t0 = bench_now();
        if (c->op->run(be, c, bufs) != NC_OK || be->finish(be) != NC_OK) {
            fprintf(stderr, "bench: %s: %s\n", c->op->name, nc_last_error());
            exit(1);
        }
        if (r >= 0)
            ts[r] = bench_now() - t0;
    }
    qsort(ts, (size_t)reps, sizeof(double), bench_cmpd);
    op_time t = {ts[0], ts[reps / 2], ts[reps - 1]};
    free(ts);
    for (int i = 0; i < c->n_t; i++)
        be->buf_free(bufs[i]);
    return t;
}

int main(int argc, char **argv)
{
    int reps = 5, no_ref = 0;
    const char *json = NULL, *only = NULL, *shape = NULL;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--reps") && i + 1 < argc)
            reps = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--no-ref"))
            no_ref = 1;
        else if (!strcmp(argv[i], "--json") && i + 1 < argc)
            json = argv[++i];
        else if (!strcmp(argv[i], "--only") && i + 1 < argc)
            only = argv[++i];
        else if (!strcmp(argv[i], "--shape") && i + 1 < argc)
            shape = argv[++i];
        else {
            fprintf(stderr, "usage: bench_ops [--reps N] [--no-ref] [--json FILE] [--only OP [--shape D0,D1,...]]\n");
            return 2;
        }
    }
    nc_shape user = {{0}};
    if (shape) { /* up to 7 integers, the op's own meaning (its descriptor's legend) */
        const char *p = shape;
        int k = 0;
        for (; k < 7 && *p; k++) {
            char *end;
            long v = strtol(p, &end, 10);
            if (end == p || v < -1 || v > 1 << 28 || (*end && *end != ',')) {
                fprintf(stderr, "bench_ops: --shape %s: expected up to 7 comma-separated integers\n", shape);
                return 2;
            }
            user.d[k] = (int)v;
            p = *end ? end + 1 : end;
        }
        if (!only || *p) {
            fprintf(stderr, "bench_ops: --shape %s: %s\n", shape, !only ? "needs --only OP" : "more than 7 integers");
            return 2;
        }
    }
    if (reps < 1)
        reps = 1;
    nc_backend *cl, *rf;
    if (nc_backend_open(NULL, &cl) != NC_OK) {
        fprintf(stderr, "bench: %s\n", nc_last_error());
        return 2;
    }
    nc_ref_backend_create(&rf);
    FILE *jf = json ? fopen(json, "w") : NULL;
    if (json && !jf) {
        fprintf(stderr, "bench: %s: cannot write\n", json);
        return 2;
    }
    if (jf)
        fprintf(jf, "{\"device\": \"%s\", \"tunables\": \"%s\", \"ops\": [\n", cl->name, cl->tunables);
    printf("device: %s; min / median / max of %d runs after a warm-up (the rates of the median)\n", cl->name, reps);
    printf("tunables: %s\n", cl->tunables);
    printf("%-14s %-24s %28s %9s %9s %10s %8s\n", "op", "shape", "opencl ms (min/med/max)", "GFLOP/s", "GB/s", "ref ms",
           "speedup");
    int first = 1;
    for (int i = 0; nc_op_descs[i]; i++) {
        const nc_op_desc *op = nc_op_descs[i];
        if (only && strcmp(only, op->name))
            continue;
        nc_op_case c = {0};
        c.op = op;
        c.shape = shape ? user : op->bench_shape;
        if (op->setup(&c, &c.shape, 7) != NC_OK) {
            fprintf(stderr, "bench_ops: %s: %s\n", op->name, nc_last_error());
            return 2;
        }
        op_time t = time_op(cl, &c, reps);
        double tc = t.med, tr = no_ref ? NAN : time_op(rf, &c, 1).med;
        char sh[96], ms[64];
        const int *d = c.shape.d;
        snprintf(sh, sizeof sh, "%d,%d,%d,%d,%d,%d,%d", d[0], d[1], d[2], d[3], d[4], d[5], d[6]);
        snprintf(ms, sizeof ms, "%.3f / %.3f / %.3f", t.min * 1e3, t.med * 1e3, t.max * 1e3);
        double gf = op->flops(&c.shape) / tc * 1e-9, gb = op->bytes(&c.shape) / tc * 1e-9;
        printf("%-14s %-24s %28s %9.2f %9.2f %10.1f %8.1f\n", op->name, sh, ms, gf, gb, tr * 1e3, tr / tc);
        if (jf) {
            fprintf(jf, "%s  {\"op\": \"%s\", \"shape\": [%s], \"opencl_s\": %.6g, \"opencl_min_s\": %.6g, "
                        "\"opencl_max_s\": %.6g, \"gflops\": %.4g, \"gbps\": %.4g, \"ref_s\": %.6g}",
                    first ? "" : ",\n", op->name, sh, tc, t.min, t.max, gf, gb, no_ref ? -1.0 : tr);
            first = 0;
        }
        nc_op_case_free(&c);
    }
    if (jf) {
        fprintf(jf, "\n]}\n");
        fclose(jf);
    }
    nc_backend_destroy(cl);
    nc_backend_destroy(rf);
    return 0;
}
