/* Per-op bench: every op descriptor (the same ones the tests use) at its
 * training-sized shape, on the OpenCL device and on the scalar reference
 * (the MLP as a whole is in bench_throughput.c).  Median of --reps runs after a
 * warm-up; ratios are measured in this one run.
 * usage: bench_ops [--reps N] [--no-ref] [--json FILE] [--only OP] */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "nerfcl/op_desc.h"
#include "bench_util.h"


/* median seconds of reps runs of op on be (after one warm-up) */
static double time_op(nc_backend *be, nc_op_case *c, int reps)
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
    double med = ts[reps / 2];
    free(ts);
    for (int i = 0; i < c->n_t; i++)
        be->buf_free(bufs[i]);
    return med;
}

int main(int argc, char **argv)
{
    int reps = 5, no_ref = 0;
    const char *json = NULL, *only = NULL;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--reps") && i + 1 < argc)
            reps = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--no-ref"))
            no_ref = 1;
        else if (!strcmp(argv[i], "--json") && i + 1 < argc)
            json = argv[++i];
        else if (!strcmp(argv[i], "--only") && i + 1 < argc)
            only = argv[++i];
        else {
            fprintf(stderr, "usage: bench_ops [--reps N] [--no-ref] [--json FILE] [--only OP]\n");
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
        fprintf(jf, "{\"device\": \"%s\", \"ops\": [\n", cl->name);
    printf("device: %s; median of %d runs after a warm-up\n", cl->name, reps);
    printf("%-14s %-34s %10s %9s %9s %10s %8s\n", "op", "shape", "opencl ms", "GFLOP/s", "GB/s", "ref ms", "speedup");
    int first = 1;
    for (int i = 0; nc_op_descs[i]; i++) {
        const nc_op_desc *op = nc_op_descs[i];
        if (only && strcmp(only, op->name))
            continue;
        nc_op_case c = {0};
        c.op = op;
        c.shape = op->bench_shape;
        op->setup(&c, &c.shape, 7);
        double tc = time_op(cl, &c, reps);
        double tr = no_ref ? NAN : time_op(rf, &c, 1);
        char sh[64];
        const int *d = c.shape.d;
        snprintf(sh, sizeof sh, "%d,%d,%d,%d,%d,%d", d[0], d[1], d[2], d[3], d[4], d[5]);
        double gf = op->flops(&c.shape) / tc * 1e-9, gb = op->bytes(&c.shape) / tc * 1e-9;
        printf("%-14s %-34s %10.3f %9.2f %9.2f %10.1f %8.1f\n", op->name, sh, tc * 1e3, gf, gb, tr * 1e3, tr / tc);
        if (jf) {
            fprintf(jf, "%s  {\"op\": \"%s\", \"shape\": [%s], \"opencl_s\": %.6g, \"gflops\": %.4g, \"gbps\": %.4g, \"ref_s\": %.6g}",
                    first ? "" : ",\n", op->name, sh, tc, gf, gb, no_ref ? -1.0 : tr);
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
