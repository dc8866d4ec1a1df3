#include "harness.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

th_counts th_total;

nc_backend *th_open_cl(const char *extra, size_t wg_override)
{
    nc_cl_options o = {NULL, extra, wg_override, 0};
    nc_backend *be = NULL;
    if (nc_cl_backend_create(&o, &be) != NC_OK) {
        fprintf(stderr, "FATAL: the tests need a real OpenCL device: %s\n", nc_last_error());
        exit(1);
    }
    return be;
}

nc_backend *th_open_ref(void)
{
    nc_backend *be = NULL;
    if (nc_ref_backend_create(&be) != NC_OK) {
        fprintf(stderr, "FATAL: %s\n", nc_last_error());
        exit(1);
    }
    return be;
}

static void fill_words(unsigned char *h, size_t bytes, uint32_t w)
{
    for (size_t k = 0; k + 4 <= bytes; k += 4)
        memcpy(h + k, &w, 4);
}

int th_run_case(nc_backend *be, nc_op_case *c, uint32_t fill, void **out)
{
    nc_buf *bufs[NC_CASE_MAX_T] = {0};
    int ok = 1;
    for (int i = 0; i < c->n_t; i++) {
        const nc_tensor *t = &c->t[i];
        size_t bytes = (t->count + GUARD_ELEMS) * 4;
        unsigned char *h = malloc(bytes);
        fill_words(h, bytes, fill);
        if (t->role != NC_OUT)
            memcpy(h, t->host, t->count * 4);
        if (be->buf_alloc(be, bytes, &bufs[i]) != NC_OK || be->buf_write(bufs[i], 0, bytes, h) != NC_OK) {
            fprintf(stderr, "FAIL %s: buffer %s: %s\n", c->op->name, t->name, nc_last_error());
            free(h);
            ok = 0;
            goto done;
        }
        free(h);
    }
    if (c->op->run(be, c, bufs) != NC_OK || be->finish(be) != NC_OK) {
        fprintf(stderr, "FAIL %s on %s: %s\n", c->op->name, be->name, nc_last_error());
        ok = 0;
        goto done;
    }
    for (int i = 0; i < c->n_t; i++) {
        const nc_tensor *t = &c->t[i];
        size_t bytes = (t->count + GUARD_ELEMS) * 4;
        unsigned char *h = malloc(bytes);
        be->buf_read(bufs[i], 0, bytes, h);
        for (size_t k = t->count; k < t->count + GUARD_ELEMS; k++) {
            uint32_t w;
            memcpy(&w, h + 4 * k, 4);
            if (w != fill) {
                fprintf(stderr, "FAIL %s on %s: write past the end of %s (element %zu)\n",
                        c->op->name, be->name, t->name, k);
                ok = 0;
                break;
            }
        }
        if (t->role == NC_IN && memcmp(h, t->host, t->count * 4) != 0) {
            fprintf(stderr, "FAIL %s on %s: input %s was modified\n", c->op->name, be->name, t->name);
            ok = 0;
        }
        if (t->role != NC_IN && out)
            out[i] = h;
        else
            free(h);
    }
done:
    for (int i = 0; i < c->n_t; i++)
        if (bufs[i])
            be->buf_free(bufs[i]);
    return ok ? 0 : -1;
}

int th_run_twice(nc_backend *be, nc_op_case *c, uint32_t fill_a, uint32_t fill_b, void **out)
{
    void *second[NC_CASE_MAX_T] = {0};
    int ok = th_run_case(be, c, fill_a, out) == 0;
    ok &= th_run_case(be, c, fill_b, second) == 0;
    for (int i = 0; ok && i < c->n_t; i++) {
        const nc_tensor *t = &c->t[i];
        if (t->role == NC_IN)
            continue;
        const uint32_t *x = out[i], *y = second[i];
        for (size_t k = 0; k < t->count; k++)
            if (x[k] != y[k]) {
                fprintf(stderr,
                        "FAIL %s on %s: %s[%zu] differs between two runs with different fills (%08x vs %08x): "
                        "not written, or not deterministic\n",
                        c->op->name, be->name, t->name, k, x[k], y[k]);
                ok = 0;
                break;
            }
    }
    th_free_outputs(c, second);
    return ok ? 0 : -1;
}

void th_free_outputs(nc_op_case *c, void **out)
{
    for (int i = 0; i < c->n_t; i++) {
        free(out[i]);
        out[i] = NULL;
    }
}

static int fclass(float x) { return isnan(x) ? 2 : isinf(x) ? (x > 0 ? 3 : 4) : 0; }

int th_compare_f32(const char *what, const float *a, const float *b, size_t n, double atol,
                   double rtol, double nmse_max)
{
    size_t bad = 0, cls = 0, worst = 0;
    double worst_ratio = 0, num = 0, den = 0;
    for (size_t i = 0; i < n; i++) {
        int ca = fclass(a[i]), cb = fclass(b[i]);
        if (ca != cb) {
            if (cls++ < 5)
                fprintf(stderr, "  %s[%zu]: class mismatch: %.9g vs reference %.9g\n", what, i, a[i], b[i]);
            continue;
        }
        if (ca != 0)
            continue;
        double d = fabs((double)a[i] - b[i]), lim = atol + rtol * fabs((double)b[i]);
        num += d * d;
        den += (double)b[i] * b[i];
        if (d > lim) {
            bad++;
            if (d / (lim > 0 ? lim : 1e-300) > worst_ratio) {
                worst_ratio = d / (lim > 0 ? lim : 1e-300);
                worst = i;
            }
        }
    }
    double nmse = den > 0 ? num / den : num;
    int ok = cls == 0 && bad == 0 && nmse <= nmse_max;
    if (!ok) {
        fprintf(stderr, "  %s: %zu class mismatches, %zu elements out of tolerance (atol %g rtol %g), nmse %.3g (max %.3g)\n",
                what, cls, bad, atol, rtol, nmse, nmse_max);
        if (bad)
            fprintf(stderr, "  worst %s[%zu] = %.9g, reference %.9g\n", what, worst, a[worst], b[worst]);
    }
    return ok;
}

int th_compare_exact(const char *what, const void *a, const void *b, size_t n)
{
    const uint32_t *x = a, *y = b;
    for (size_t i = 0; i < n; i++)
        if (x[i] != y[i]) {
            fprintf(stderr, "  %s[%zu]: %u vs reference %u\n", what, i, x[i], y[i]);
            return 0;
        }
    return 1;
}

int th_compare_case(const nc_op_case *c, void **cand, void **ref)
{
    int ok = 1;
    for (int i = 0; i < c->n_t; i++) {
        const nc_tensor *t = &c->t[i];
        if (t->role == NC_IN)
            continue;
        if (t->type == NC_F32)
            ok &= th_compare_f32(t->name, cand[i], ref[i], t->count, t->atol, t->rtol, t->nmse);
        else
            ok &= th_compare_exact(t->name, cand[i], ref[i], t->count);
    }
    return ok;
}

int th_finish(const char *name)
{
    printf("%s: %d passed, %d failed\n", name, th_total.passed, th_total.failed);
    return th_total.failed ? 1 : 0;
}

nc_buf *th_upload(nc_backend *be, const void *data, size_t bytes)
{
    nc_buf *b = NULL;
    if (be->buf_alloc(be, bytes, &b) != NC_OK || (data && be->buf_write(b, 0, bytes, data) != NC_OK)) {
        fprintf(stderr, "FATAL: upload: %s\n", nc_last_error());
        exit(1);
    }
    if (!data)
        be->buf_fill0(b);
    return b;
}

void th_download(nc_buf *b, void *dst, size_t bytes)
{
    if (b->be->buf_read(b, 0, bytes, dst) != NC_OK) {
        fprintf(stderr, "FATAL: download: %s\n", nc_last_error());
        exit(1);
    }
}
