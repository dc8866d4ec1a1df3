/* Every backward pass against central finite differences of the
 * double-precision reference: encoding, each activation through a linear
 * layer (two input segments), an MLP with a skip connection, compositing and
 * the loss.  Kinks (ReLU at 0, the exp clamp) are kept away from by
 * construction.  The reference backward must match FD tightly; the OpenCL
 * and float reference backends must match it to float tolerance. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "nerfcl/mlp.h"
#include "nerfcl/rng.h"
#include "ref/ref_ops.h"

static nc_backend *cl, *rf;

typedef double (*loss_fn)(void *ctx);

/* central differences of loss w.r.t. x[0..n) (x is perturbed in place) */
static void fd(loss_fn f, void *ctx, double *x, size_t n, double h, double *g)
{
    for (size_t i = 0; i < n; i++) {
        double x0 = x[i];
        x[i] = x0 + h;
        double lp = f(ctx);
        x[i] = x0 - h;
        double lm = f(ctx);
        x[i] = x0;
        g[i] = (lp - lm) / (2 * h);
    }
}

static int cmp_d(const char *what, const double *a, const double *b, size_t n, double atol, double rtol)
{
    size_t bad = 0, worst = 0;
    double wr = 0;
    for (size_t i = 0; i < n; i++) {
        double d = fabs(a[i] - b[i]), lim = atol + rtol * fabs(b[i]);
        if (!(d <= lim)) {
            bad++;
            if (d / lim > wr || isnan(d)) {
                wr = d / lim;
                worst = i;
            }
        }
    }
    if (bad)
        fprintf(stderr, "  %s: %zu of %zu differ from FD; worst [%zu] %.10g vs FD %.10g\n", what, bad, n,
                worst, a[worst], b[worst]);
    return bad == 0;
}

static int cmp_f(const char *what, const float *a, const double *b, size_t n, double atol, double rtol)
{
    double *ad = malloc((n + 1) * sizeof *ad);
    for (size_t i = 0; i < n; i++)
        ad[i] = a[i];
    int ok = cmp_d(what, ad, b, n, atol, rtol);
    free(ad);
    return ok;
}

static void rand_f(double *x, size_t n, uint32_t stream, double lo, double hi)
{
    for (size_t i = 0; i < n; i++) /* float-representable, so every backend sees the same inputs */
        x[i] = (float)(lo + (hi - lo) * nc_rng_uniform(99, (uint32_t)i, 0, NC_RNG_TEST, stream));
}

static float *to_f(const double *x, size_t n)
{
    float *f = malloc((n + 1) * sizeof *f);
    for (size_t i = 0; i < n; i++)
        f[i] = (float)x[i];
    return f;
}

static nc_buf *up(nc_backend *be, const double *x, size_t n)
{
    float *f = to_f(x, n);
    nc_buf *b = th_upload(be, f, (n ? n : 1) * sizeof(float));
    free(f);
    return b;
}

static float *down(nc_buf *b, size_t n)
{
    float *f = malloc((n + 1) * sizeof *f);
    th_download(b, f, n * sizeof(float));
    return f;
}

/* ---- encoding --------------------------------------------------------------- */
typedef struct {
    nc_encode_params p;
    double *x, *g;
} enc_ctx;
static double enc_loss(void *v)
{
    enc_ctx *c = v;
    int od = nc_encode_out_dim(&c->p);
    double *y = malloc((size_t)c->p.n * od * sizeof *y), L = 0;
    ref_encode_fwd(&c->p, c->x, y);
    for (size_t i = 0; i < (size_t)c->p.n * od; i++)
        L += c->g[i] * y[i];
    free(y);
    return L;
}

/* ---- hash encoding: dL/dtable of L = sum g . out (linear in the table) ---- */
typedef struct {
    nc_hash_params p;
    double *x, *t, *g;
} hash_ctx;
static double hash_loss(void *v)
{
    hash_ctx *c = v;
    size_t no = (size_t)c->p.n * c->p.levels * c->p.feats;
    double *y = malloc(no * sizeof *y), L = 0;
    ref_hash_fwd(&c->p, c->x, c->t, y);
    for (size_t i = 0; i < no; i++)
        L += c->g[i] * y[i];
    free(y);
    return L;
}

/* c2f > 0: the coarse-to-fine weights (the fading level's and the 0 ones) */
static void test_hash(float c2f)
{
    hash_ctx c;
    memset(&c, 0, sizeof c);
    c.p = (nc_hash_params){.n = 5, .levels = 3, .feats = 2, .log2_size = 6, .box_min = {-1, -1, -1}, .box_size = 2,
                           .c2f = c2f};
    nc_hash_init_res(&c.p, 2, 1.5); /* 2, 3, 4: dense, dense, hashed (125 > 64) */
    size_t nx = 15, nt = nc_hash_table_floats(&c.p), no = (size_t)c.p.n * c.p.levels * c.p.feats;
    c.x = malloc(nx * sizeof(double));
    c.t = malloc(nt * sizeof(double));
    c.g = malloc(no * sizeof(double));
    rand_f(c.x, nx, 11, -1.1, 1.1);
    rand_f(c.t, nt, 12, -1, 1);
    rand_f(c.g, no, 13, -1, 1);
    double *gfd = malloc(nt * sizeof(double)), *gref = malloc(nt * sizeof(double));
    fd(hash_loss, &c, c.t, nt, 1e-3, gfd);
    ref_hash_bwd(&c.p, c.x, c.g, gref);
    CHECK(cmp_d("hash ref", gref, gfd, nt, 1e-9, 1e-7), "hash encoding reference backward vs FD (c2f %g)", c2f);
    nc_backend *bes[2] = {cl, rf};
    for (int k = 0; k < 2; k++) {
        nc_buf *x = up(bes[k], c.x, nx), *g = up(bes[k], c.g, no), *d = th_upload(bes[k], NULL, nt * 4);
        nc_hash_bwd_args a = {x, g, d};
        bes[k]->hash_bwd(bes[k], &c.p, &a);
        float *r = down(d, nt);
        CHECK(cmp_f("hash", r, gfd, nt, 2e-6, 1e-5), "%s hash encoding backward vs FD (c2f %g)", bes[k]->name, c2f);
        free(r);
        nc_buf_release(x);
        nc_buf_release(g);
        nc_buf_release(d);
    }
    free(c.x);
    free(c.t);
    free(c.g);
    free(gfd);
    free(gref);
}

/* dL/dx of L = sum g . out: points inside the box (away from the cell
 * faces, where the derivative jumps: every fraction in [0.02, 0.98]) and
 * points outside it on one axis (0 there), FD step 1e-6 */
static void test_hash_dx(float c2f)
{
    hash_ctx c;
    memset(&c, 0, sizeof c);
    c.p = (nc_hash_params){.n = 12, .levels = 4, .feats = 2, .log2_size = 6, .box_min = {-1, -1, -1}, .box_size = 2,
                           .c2f = c2f};
    nc_hash_init_res(&c.p, 2, 1.6);
    size_t nx = 36, nt = nc_hash_table_floats(&c.p), no = (size_t)c.p.n * c.p.levels * c.p.feats;
    c.x = malloc(nx * sizeof(double));
    c.t = malloc(nt * sizeof(double));
    c.g = malloc(no * sizeof(double));
    for (int i = 0; i < c.p.n; i++)
        for (uint32_t s = 0;; s++) { /* a point whose fractions keep off the faces */
            rand_f(c.x + 3 * i, 3, 30 + 97 * (uint32_t)i + s, -0.95, 0.95);
            int ok = 1;
            for (int l = 0; l < c.p.levels; l++)
                for (int k = 0; k < 3; k++) {
                    double pos = (c.x[3 * i + k] + 1) / 2 * c.p.res[l], fr = pos - floor(pos);
                    ok &= fr > 0.02 && fr < 0.98;
                }
            if (ok)
                break;
        }
    c.x[3 * 10 + 0] = 1.3;  /* outside the box along x */
    c.x[3 * 11 + 2] = -1.2; /* and along z */
    rand_f(c.t, nt, 32, -1, 1);
    rand_f(c.g, no, 33, -1, 1);
    double gfd[36], gref[36];
    fd(hash_loss, &c, c.x, nx, 1e-6, gfd);
    ref_hash_dx(&c.p, c.x, c.t, c.g, gref);
    CHECK(cmp_d("hash dx ref", gref, gfd, nx, 1e-7, 1e-6), "hash encoding reference input gradient vs FD (c2f %g)",
          c2f);
    CHECK(gref[30] == 0 && gref[35] == 0 && gref[31] != 0, "no gradient along an axis outside the box");
    nc_backend *bes[2] = {cl, rf};
    for (int k = 0; k < 2; k++) {
        nc_buf *x = up(bes[k], c.x, nx), *t = up(bes[k], c.t, nt), *g = up(bes[k], c.g, no);
        nc_buf *d = th_upload(bes[k], NULL, nx * 4);
        nc_hash_dx_args a = {x, t, g, d};
        CHECK(bes[k]->hash_dx(bes[k], &c.p, &a) == NC_OK, "%s", nc_last_error());
        float *r = down(d, nx);
        CHECK(cmp_f("hash dx", r, gfd, nx, 1e-4, 1e-5), "%s hash encoding input gradient vs FD (c2f %g)",
              bes[k]->name, c2f);
        free(r);
        nc_buf_release(x);
        nc_buf_release(t);
        nc_buf_release(g);
        nc_buf_release(d);
    }
    free(c.x);
    free(c.t);
    free(c.g);
}

/* the OpenCL hash backward is bit-identical run to run (integer sums), on a
 * batch where thousands of points share each coarse slot; a NaN anywhere
 * makes the whole gradient NaN */
static void test_hash_deterministic(void)
{
    nc_hash_params p = {.n = 65536, .levels = 16, .feats = 2, .log2_size = 16, .box_min = {-1, -1, -1}, .box_size = 2};
    nc_hash_init_res(&p, 16, 1.4);
    size_t nx = 3 * (size_t)p.n, nt = nc_hash_table_floats(&p), no = (size_t)p.n * 32;
    float *x = malloc(nx * 4), *g = malloc(no * 4), *r1 = malloc(nt * 4), *r2 = malloc(nt * 4);
    nc_fill_uniform(x, nx, 5, 0, -1, 1);
    nc_fill_uniform(g, no, 5, 1, -1e-3f, 1e-3f);
    nc_buf *bx = th_upload(cl, x, nx * 4), *bg = th_upload(cl, g, no * 4), *bd = th_upload(cl, NULL, nt * 4);
    nc_hash_bwd_args a = {bx, bg, bd};
    CHECK(cl->hash_bwd(cl, &p, &a) == NC_OK && cl->buf_read(bd, 0, nt * 4, r1) == NC_OK, "%s", nc_last_error());
    CHECK(cl->hash_bwd(cl, &p, &a) == NC_OK && cl->buf_read(bd, 0, nt * 4, r2) == NC_OK, "%s", nc_last_error());
    CHECK(memcmp(r1, r2, nt * 4) == 0, "hash backward: two runs are bit-identical");
    g[12345] = NAN;
    cl->buf_write(bg, 0, no * 4, g);
    cl->hash_bwd(cl, &p, &a);
    cl->buf_read(bd, 0, nt * 4, r1);
    size_t nans = 0;
    for (size_t e = 0; e < nt; e++)
        nans += isnan(r1[e]) != 0;
    CHECK(nans == nt, "hash backward: one NaN gradient makes all %zu entries NaN (%zu are)", nt, nans);
    nc_buf_release(bx);
    nc_buf_release(bg);
    nc_buf_release(bd);
    free(x);
    free(g);
    free(r1);
    free(r2);
}

static void test_encoding(int use_pi, int include_input)
{
    enc_ctx c = {{5, 3, 6, include_input, use_pi, NC_ENC_FREQ}, NULL, NULL};
    int od = nc_encode_out_dim(&c.p);
    size_t ni = 15, no = (size_t)5 * od;
    c.x = malloc(ni * sizeof(double));
    c.g = malloc(no * sizeof(double));
    rand_f(c.x, ni, 1, -1, 1);
    rand_f(c.g, no, 2, -1, 1);
    double *gfd = malloc(ni * sizeof(double)), *gref = malloc(ni * sizeof(double));
    fd(enc_loss, &c, c.x, ni, 1e-6, gfd);
    ref_encode_bwd(&c.p, c.x, c.g, gref);
    CHECK(cmp_d("encode ref", gref, gfd, ni, 1e-6, 1e-6), "encoding reference backward vs FD (pi %d)", use_pi);
    nc_backend *bes[2] = {cl, rf};
    for (int k = 0; k < 2; k++) {
        nc_buf *x = up(bes[k], c.x, ni), *g = up(bes[k], c.g, no), *d = th_upload(bes[k], NULL, ni * 4);
        bes[k]->encode_bwd(bes[k], &c.p, x, g, d);
        float *r = down(d, ni);
        CHECK(cmp_f("encode", r, gfd, ni, 2e-4, 1e-4), "%s encoding backward vs FD (pi %d)", bes[k]->name, use_pi);
        free(r);
        nc_buf_release(x);
        nc_buf_release(g);
        nc_buf_release(d);
    }
    free(c.x);
    free(c.g);
    free(gfd);
    free(gref);
}

/* ---- linear layer with each activation -------------------------------------------- */
typedef struct {
    nc_linear_params p;
    double *x1, *x2, *w, *b, *g;
} lin_ctx;
static double lin_loss(void *v)
{
    lin_ctx *c = v;
    size_t ny = (size_t)c->p.n * c->p.out;
    double *y = malloc(ny * sizeof *y), L = 0;
    ref_linear_fwd(&c->p, c->x1, c->x2, c->w, c->b, y);
    for (size_t i = 0; i < ny; i++)
        L += c->g[i] * y[i];
    free(y);
    return L;
}

/* the linear loss as a function of x1's pre-activation (x1 = sigmoid(pre)) */
typedef struct {
    lin_ctx *c;
    double *pre;
    size_t n;
} pre_ctx;
static double pre_loss(void *v)
{
    pre_ctx *pc = v;
    for (size_t i = 0; i < pc->n; i++)
        pc->c->x1[i] = 1.0 / (1.0 + exp(-pc->pre[i]));
    return lin_loss(pc->c);
}

static void test_linear(nc_act act)
{
    lin_ctx c = {{6, 4, 3, 5, act}, 0, 0, 0, 0, 0};
    size_t n1 = 24, n2 = 18, nw = 35, ny = 30;
    c.x1 = malloc(n1 * 8);
    c.x2 = malloc(n2 * 8);
    c.w = malloc(nw * 8);
    c.b = malloc(5 * 8);
    c.g = malloc(ny * 8);
    rand_f(c.x1, n1, 3, -1, 1);
    rand_f(c.x2, n2, 4, -1, 1);
    rand_f(c.w, nw, 5, -0.6, 0.6);
    rand_f(c.b, 5, 6, -0.5, 0.5);
    rand_f(c.g, ny, 7, -1, 1);
    /* keep pre-activations away from the ReLU kink: |z| >= 0.05 by moving the input */
    double *z = malloc(ny * 8);
    nc_linear_params lp = c.p;
    lp.act = NC_ACT_NONE;
    for (int it = 0; it < 50; it++) {
        ref_linear_fwd(&lp, c.x1, c.x2, c.w, c.b, z);
        int moved = 0;
        for (int n = 0; n < 6; n++)
            for (int o = 0; o < 5; o++)
                if (fabs(z[n * 5 + o]) < 0.05) {
                    c.x1[n * 4 + (o % 4)] = (float)(c.x1[n * 4 + (o % 4)] + 0.13);
                    moved = 1;
                }
        if (!moved)
            break;
    }
    free(z);
    double *y = malloc(ny * 8);
    ref_linear_fwd(&c.p, c.x1, c.x2, c.w, c.b, y);
    double *f1 = malloc(n1 * 8), *f2 = malloc(n2 * 8), *fw = malloc(nw * 8), *fb = malloc(5 * 8);
    fd(lin_loss, &c, c.x1, n1, 1e-6, f1);
    fd(lin_loss, &c, c.x2, n2, 1e-6, f2);
    fd(lin_loss, &c, c.w, nw, 1e-6, fw);
    fd(lin_loss, &c, c.b, 5, 1e-6, fb);
    double *dz = malloc(ny * 8), *d1 = malloc(n1 * 8), *d2 = malloc(n2 * 8), *dw = malloc(nw * 8), *db = malloc(5 * 8);
    ref_linear_bwd(&c.p, c.x1, c.x2, c.w, y, c.g, dz, d1, d2, dw, db, 0, 0, 0, NULL);
    const char *an = nc_act_name(act);
    CHECK(cmp_d("dx1", d1, f1, n1, 1e-7, 1e-6) && cmp_d("dx2", d2, f2, n2, 1e-7, 1e-6) &&
              cmp_d("dw", dw, fw, nw, 1e-7, 1e-6) && cmp_d("db", db, fb, 5, 1e-7, 1e-6),
          "reference linear backward (%s) vs FD", an);
    nc_backend *bes[2] = {cl, rf};
    for (int k = 0; k < 2; k++) {
        nc_backend *be = bes[k];
        nc_buf *bx1 = up(be, c.x1, n1), *bx2 = up(be, c.x2, n2), *bw = up(be, c.w, nw);
        nc_buf *by = up(be, y, ny), *bg = up(be, c.g, ny), *bdz = th_upload(be, NULL, ny * 4);
        nc_buf *bd1 = th_upload(be, NULL, n1 * 4), *bd2 = th_upload(be, NULL, n2 * 4);
        nc_buf *bdw = th_upload(be, NULL, nw * 4), *bdb = th_upload(be, NULL, 5 * 4);
        nc_linear_bwd_args a = {.x1 = bx1, .x2 = bx2, .w = bw, .y = by, .dy = bg, .dz = bdz, .dx1 = bd1, .dx2 = bd2, .dw = bdw, .db = bdb};
        CHECK(be->linear_bwd(be, &c.p, &a) == NC_OK, "%s", nc_last_error());
        float *r1 = down(bd1, n1), *r2 = down(bd2, n2), *rw = down(bdw, nw), *rb = down(bdb, 5);
        CHECK(cmp_f("dx1", r1, f1, n1, 1e-5, 1e-4) && cmp_f("dx2", r2, f2, n2, 1e-5, 1e-4) &&
                  cmp_f("dw", rw, fw, nw, 1e-5, 1e-4) && cmp_f("db", rb, fb, 5, 1e-5, 1e-4),
              "%s linear backward (%s) vs FD", be->name, an);
        free(r1);
        free(r2);
        free(rw);
        free(rb);
        nc_buf *all[] = {bx1, bx2, bw, by, bg, bdz, bd1, bd2, bdw, bdb};
        for (int i = 0; i < 10; i++)
            nc_buf_release(all[i]);
    }
    /* the option flags, each against the same FD gradients:
     * accum: dx1, dx2, dw, db start from known values and must gain exactly
     * the gradient; dy_is_dz: dy is given as dz = dy act'(y) already;
     * fused epilogue: x1 is a producer's output sigmoid(x1pre), and dx1 must
     * come out as the producer's dz, the FD gradient w.r.t. x1pre */
    double *pre = malloc(n1 * 8), *fpre = malloc(n1 * 8);
    for (size_t i = 0; i < n1; i++)
        pre[i] = c.x1[i];
    lin_ctx ce = c;
    ce.x1 = malloc(n1 * 8);
    for (size_t i = 0; i < n1; i++)
        ce.x1[i] = 1.0 / (1.0 + exp(-pre[i]));
    pre_ctx pc = {&ce, pre, n1};
    fd(pre_loss, &pc, pre, n1, 1e-6, fpre);
    for (size_t i = 0; i < n1; i++) /* fd left the last element perturbed */
        ce.x1[i] = 1.0 / (1.0 + exp(-pre[i]));
    double *ye = malloc(ny * 8);
    ref_linear_fwd(&ce.p, ce.x1, ce.x2, ce.w, ce.b, ye);
    for (int k = 0; k < 2; k++) {
        nc_backend *be = bes[k];
        for (int mode = 0; mode < 3; mode++) {
            double *acc0 = malloc((n1 + n2 + nw + 5) * 8);
            rand_f(acc0, n1 + n2 + nw + 5, 70 + mode, -2, 2);
            const double *x1 = mode == 2 ? ce.x1 : c.x1, *yy = mode == 2 ? ye : y;
            double *dyin = malloc(ny * 8);
            for (size_t i = 0; i < ny; i++) /* dy_is_dz: hand in dz = g act'(y) */
                dyin[i] = mode == 1 ? c.g[i] * ref_act_grad_from_y(act, y[i]) : c.g[i];
            nc_buf *bx1 = up(be, x1, n1), *bx2 = up(be, c.x2, n2), *bw = up(be, c.w, nw), *by = up(be, yy, ny);
            nc_buf *bg = up(be, dyin, ny), *bdz = th_upload(be, NULL, ny * 4);
            nc_buf *bd1 = mode == 0 ? up(be, acc0, n1) : th_upload(be, NULL, n1 * 4);
            nc_buf *bd2 = mode == 0 ? up(be, acc0 + n1, n2) : th_upload(be, NULL, n2 * 4);
            nc_buf *bdw = mode == 0 ? up(be, acc0 + n1 + n2, nw) : th_upload(be, NULL, nw * 4);
            nc_buf *bdb = mode == 0 ? up(be, acc0 + n1 + n2 + nw, 5) : th_upload(be, NULL, 5 * 4);
            nc_linear_bwd_args a = {.x1 = bx1, .x2 = bx2, .w = bw, .y = by, .dy = bg, .dz = bdz, .dx1 = bd1,
                                    .dx2 = bd2, .dw = bdw, .db = bdb};
            const char *mname[3] = {"accum", "dy_is_dz", "fused dx epilogue"};
            if (mode == 0)
                a.accum_dx1 = a.accum_dx2 = a.accum_dw = 1;
            if (mode == 1)
                a.dy_is_dz = 1;
            if (mode == 2) {
                a.dx_y[0] = bx1;
                a.dx_act[0] = NC_ACT_SIGMOID;
            }
            CHECK(be->linear_bwd(be, &c.p, &a) == NC_OK, "%s", nc_last_error());
            float *r1 = down(bd1, n1), *r2 = down(bd2, n2), *rw = down(bdw, nw), *rb = down(bdb, 5);
            if (mode == 0) {
                for (size_t i = 0; i < n1; i++) r1[i] -= (float)acc0[i];
                for (size_t i = 0; i < n2; i++) r2[i] -= (float)acc0[n1 + i];
                for (size_t i = 0; i < nw; i++) rw[i] -= (float)acc0[n1 + n2 + i];
                for (size_t i = 0; i < 5; i++) rb[i] -= (float)acc0[n1 + n2 + nw + i];
            }
            if (mode == 2)
                CHECK(cmp_f("dx1pre", r1, fpre, n1, 1e-5, 1e-4), "%s linear backward (%s, %s): dx1 is the producer's dz", be->name, an, mname[mode]);
            else
                CHECK(cmp_f("dx1", r1, f1, n1, 1e-5, 1e-4) && cmp_f("dx2", r2, f2, n2, 1e-5, 1e-4) &&
                          cmp_f("dw", rw, fw, nw, 1e-5, 1e-4) && cmp_f("db", rb, fb, 5, 1e-5, 1e-4),
                      "%s linear backward (%s, %s) vs FD", be->name, an, mname[mode]);
            free(r1); free(r2); free(rw); free(rb); free(acc0); free(dyin);
            nc_buf *all[] = {bx1, bx2, bw, by, bg, bdz, bd1, bd2, bdw, bdb};
            for (int i = 0; i < 10; i++)
                nc_buf_release(all[i]);
        }
    }
    free(pre); free(fpre); free(ce.x1); free(ye);
    free(c.x1); free(c.x2); free(c.w); free(c.b); free(c.g); free(y);
    free(f1); free(f2); free(fw); free(fb); free(dz); free(d1); free(d2); free(dw); free(db);
}

/* ---- MLP with a skip connection and the direction branch ----------------------- */
typedef struct {
    const nc_mlp *m; /* layout only */
    double *params;  /* n_params */
    double *in[2];
    double *gout[2];
    int n;
} mlp_ctx;

static double mlp_loss(void *v)
{
    mlp_ctx *c = v;
    const nc_mlp_desc *d = &c->m->desc;
    double *act[NC_MLP_MAX_LAYERS];
    double L = 0;
    for (int j = 0; j < d->n_layers; j++) {
        const nc_mlp_layer *l = &d->layers[j];
        double *src[2] = {NULL, NULL};
        int dims[2] = {0, 0};
        for (int k = 0; k < 2; k++) {
            int s = l->src[k];
            if (s < 0)
                continue;
            src[k] = s < d->n_inputs ? c->in[s] : act[s - d->n_inputs];
            dims[k] = s < d->n_inputs ? d->input_dims[s] : d->layers[s - d->n_inputs].out;
        }
        nc_linear_params p = {c->n, dims[0], dims[1], l->out, l->act};
        act[j] = malloc((size_t)c->n * l->out * sizeof(double));
        ref_linear_fwd(&p, src[0], src[1], c->params + c->m->w_off[j], c->params + c->m->b_off[j], act[j]);
    }
    for (int k = 0; k < d->n_outputs; k++) {
        int j = d->outputs[k];
        for (size_t i = 0; i < (size_t)c->n * d->layers[j].out; i++)
            L += c->gout[k][i] * act[j][i];
    }
    for (int j = 0; j < d->n_layers; j++)
        free(act[j]);
    return L;
}

/* path 1 (layered): NERFCL_NO_FUSED=1, so OpenCL takes the layer-by-layer
 * GEMM path of src/model/mlp.c (shared by both backends: only FD can see
 * its mistakes); width 80 is past the fused kernels' limit of 64 anyway.
 * Path 0: fused, the backward recomputing the forward (mlp_fused_grad);
 * path 2: fused, the backward from the saved activations
 * (NERFCL_NO_RECOMPUTE=1: mlp_fused_bwd and the GEMMs).  21 rows: two
 * of the fused kernels' 16-row tiles, the last one short.  accum: the
 * parameter gradients start from known values and must gain exactly the
 * gradient. */
static void test_mlp_skip(int width, int mode, int accum)
{
    int layered = mode == 1;
    nc_nerf_net_config nc = {4, width, 2, 9, 5, 1, 7, NC_ACT_SOFTPLUS, 0, 0};
    nc_mlp_desc d;
    CHECK(nc_mlp_desc_nerf(&nc, &d) == NC_OK, "%s", nc_last_error());
    int n = 21;
    nc_mlp *m[2];
    nc_backend *bes[2] = {cl, rf};
    if (layered)
        setenv("NERFCL_NO_FUSED", "1", 1);
    if (mode == 2)
        setenv("NERFCL_NO_RECOMPUTE", "1", 1);
    for (int k = 0; k < 2; k++)
        CHECK(nc_mlp_create(bes[k], &d, n, 7, 1, &m[k]) == NC_OK, "%s", nc_last_error());
    unsetenv("NERFCL_NO_FUSED");
    unsetenv("NERFCL_NO_RECOMPUTE");
    const char *path = layered || width > 64 ? "layered" : mode == 2 ? "fused, saved activations" : "fused, recomputed";
    CHECK(m[0]->fused == !(layered || width > 64) && m[0]->recompute == (m[0]->fused && mode == 0),
          "width %d: OpenCL takes the %s path", width, path);
    size_t np = m[1]->n_params;
    /* the double context uses the ref backend's layout */
    mlp_ctx c = {m[1], malloc(np * 8), {0}, {0}, n};
    float *pf = malloc(m[1]->n_params * 4);
    nc_mlp_init_params(m[1], 7, pf);
    for (size_t i = 0; i < m[1]->n_params; i++)
        c.params[i] = pf[i];
    free(pf);
    size_t nin[2] = {(size_t)n * 9, (size_t)n * 5}, nout[2] = {(size_t)n, (size_t)n * 3};
    for (int i = 0; i < 2; i++) {
        c.in[i] = malloc(nin[i] * 8);
        rand_f(c.in[i], nin[i], 10 + i, -1, 1);
        c.gout[i] = malloc(nout[i] * 8);
        rand_f(c.gout[i], nout[i], 20 + i, -1, 1);
    }
    double *gfd = malloc(np * 8), *gin[2];
    fd(mlp_loss, &c, c.params, np, 1e-6, gfd);
    for (int i = 0; i < 2; i++) {
        gin[i] = malloc(nin[i] * 8);
        fd(mlp_loss, &c, c.in[i], nin[i], 1e-6, gin[i]);
    }
    for (int k = 0; k < 2; k++) {
        nc_backend *be = bes[k];
        nc_buf *inb[2] = {up(be, c.in[0], nin[0]), up(be, c.in[1], nin[1])};
        CHECK(nc_mlp_forward(m[k], inb, n) == NC_OK, "%s", nc_last_error());
        for (int o = 0; o < 2; o++) {
            float *g = to_f(c.gout[o], nout[o]);
            be->buf_write(nc_mlp_output_grad(m[k], o), 0, nout[o] * 4, g);
            free(g);
        }
        size_t ng = m[k]->n_params;
        float *g0 = malloc(ng * 4 + 4);
        for (size_t i = 0; i < ng; i++)
            g0[i] = accum ? (float)(0.25 * sin(0.37 * (double)i)) : 0.0f;
        if (accum)
            be->buf_write(m[k]->grads, 0, ng * 4, g0);
        CHECK(nc_mlp_backward(m[k], inb, n, accum) == NC_OK, "%s", nc_last_error());
        /* compare layer by layer (layouts can differ by the view alignment) */
        int ok = 1;
        for (int j = 0; j < d.n_layers; j++) {
            size_t wn = (size_t)nc_mlp_layer_in_dim(&d, j) * d.layers[j].out, bn = (size_t)d.layers[j].out;
            float *w = down(m[k]->dw[j], wn), *b = down(m[k]->db[j], bn);
            for (size_t i = 0; i < wn; i++)
                w[i] -= g0[m[k]->w_off[j] + i];
            for (size_t i = 0; i < bn; i++)
                b[i] -= g0[m[k]->b_off[j] + i];
            ok &= cmp_f("dw", w, gfd + m[1]->w_off[j], wn, 1e-5, 1e-3);
            ok &= cmp_f("db", b, gfd + m[1]->b_off[j], bn, 1e-5, 1e-3);
            free(w);
            free(b);
        }
        free(g0);
        CHECK(ok, "%s MLP (skip + direction branch, width %d, %s%s) parameter grads vs FD", be->name, width, path,
              accum ? ", accumulating" : "");
        for (int i = 0; i < 2; i++) {
            float *di = down(m[k]->dinput[i], nin[i]);
            CHECK(cmp_f("dinput", di, gin[i], nin[i], 1e-5, 1e-3), "%s MLP input %d grads vs FD (the skip adds two paths; %s)", be->name, i, path);
            free(di);
            nc_buf_release(inb[i]);
        }
        nc_mlp_destroy(m[k]);
    }
    for (int i = 0; i < 2; i++) {
        free(c.in[i]);
        free(c.gout[i]);
        free(gin[i]);
    }
    free(c.params);
    free(gfd);
}

/* ---- compositing ------------------------------------------------------------ */
typedef struct {
    nc_composite_params p;
    int32_t start[4], count[4];
    double *sigma, *rgb, *delta, *t, *bg, *grgb, *gacc, *gdep;
    int S;
} comp_ctx;
static double comp_loss(void *v)
{
    comp_ctx *c = v;
    double rgb[12], acc[4], dep[4], *w = malloc((size_t)c->S * 8), L = 0;
    ref_composite_fwd(&c->p, c->start, c->count, c->sigma, c->rgb, c->delta, c->t, c->bg, rgb, acc, dep, w, NULL);
    for (int r = 0; r < c->p.n_rays; r++) {
        L += c->grgb[3 * r] * rgb[3 * r] + c->grgb[3 * r + 1] * rgb[3 * r + 1] + c->grgb[3 * r + 2] * rgb[3 * r + 2];
        L += c->gacc[r] * acc[r] + c->gdep[r] * dep[r];
    }
    free(w);
    return L;
}

static void test_composite(float t_eps, double sigma_hi)
{
    comp_ctx c = {{4, {0.3f, 0.6f, 0.9f}, t_eps, 0}, {0, 1, 9, 29}, {1, 8, 20, 11}, 0, 0, 0, 0, 0, 0, 0, 0, 40};
    size_t S = 40;
    c.sigma = malloc(S * 8); c.rgb = malloc(3 * S * 8); c.delta = malloc(S * 8); c.t = malloc(S * 8);
    c.bg = malloc(12 * 8); c.grgb = malloc(12 * 8); c.gacc = malloc(4 * 8); c.gdep = malloc(4 * 8);
    rand_f(c.sigma, S, 30, 0, sigma_hi);
    rand_f(c.rgb, 3 * S, 31, 0, 1);
    rand_f(c.delta, S, 32, 0.05, 0.3);
    rand_f(c.t, S, 33, 2, 6);
    rand_f(c.bg, 12, 34, 0, 1);
    rand_f(c.grgb, 12, 35, -1, 1);
    rand_f(c.gacc, 4, 36, -1, 1);
    rand_f(c.gdep, 4, 37, -1, 1);
    double *fs = malloc(S * 8), *fc = malloc(3 * S * 8), *ds = malloc(S * 8), *dc = malloc(3 * S * 8);
    fd(comp_loss, &c, c.sigma, S, 1e-7, fs);
    fd(comp_loss, &c, c.rgb, 3 * S, 1e-7, fc);
    ref_composite_bwd(&c.p, c.start, c.count, c.sigma, c.rgb, c.delta, c.t, NULL, c.grgb, c.gacc, c.gdep, ds, dc);
    /* bg = NULL above uses params.bg; the FD context must agree */
    double *bgsave = c.bg;
    c.bg = NULL;
    fd(comp_loss, &c, c.sigma, S, 1e-7, fs);
    fd(comp_loss, &c, c.rgb, 3 * S, 1e-7, fc);
    CHECK(cmp_d("d_sigma", ds, fs, S, 1e-7, 1e-5) && cmp_d("d_rgb", dc, fc, 3 * S, 1e-7, 1e-5),
          "reference compositing backward vs FD (t_eps %g)", (double)t_eps);
    c.bg = bgsave;
    ref_composite_bwd(&c.p, c.start, c.count, c.sigma, c.rgb, c.delta, c.t, c.bg, c.grgb, c.gacc, c.gdep, ds, dc);
    fd(comp_loss, &c, c.sigma, S, 1e-7, fs);
    fd(comp_loss, &c, c.rgb, 3 * S, 1e-7, fc);
    CHECK(cmp_d("d_sigma", ds, fs, S, 1e-7, 1e-5) && cmp_d("d_rgb", dc, fc, 3 * S, 1e-7, 1e-5),
          "reference compositing backward with a bg buffer vs FD (t_eps %g)", (double)t_eps);
    nc_backend *bes[2] = {cl, rf};
    for (int k = 0; k < 2; k++) {
        nc_backend *be = bes[k];
        nc_buf *st = th_upload(be, c.start, 16), *ct = th_upload(be, c.count, 16);
        nc_buf *sg = up(be, c.sigma, S), *rgb = up(be, c.rgb, 3 * S), *dl = up(be, c.delta, S), *t = up(be, c.t, S);
        nc_buf *bg = up(be, c.bg, 12), *gr = up(be, c.grgb, 12), *ga = up(be, c.gacc, 4), *gd = up(be, c.gdep, 4);
        nc_buf *bds = th_upload(be, NULL, S * 4), *bdc = th_upload(be, NULL, 3 * S * 4);
        nc_composite_bwd_args a = {st, ct, sg, rgb, dl, t, bg, gr, ga, gd, bds, bdc};
        CHECK(be->composite_bwd(be, &c.p, &a) == NC_OK, "%s", nc_last_error());
        float *rs = down(bds, S), *rc = down(bdc, 3 * S);
        CHECK(cmp_f("d_sigma", rs, fs, S, 2e-5, 1e-4) && cmp_f("d_rgb", rc, fc, 3 * S, 2e-6, 1e-4),
              "%s compositing backward vs FD (t_eps %g, sigma up to %g)", be->name, (double)t_eps, sigma_hi);
        free(rs);
        free(rc);
        nc_buf *all[] = {st, ct, sg, rgb, dl, t, bg, gr, ga, gd, bds, bdc};
        for (int i = 0; i < 12; i++)
            nc_buf_release(all[i]);
    }
    free(c.sigma); free(c.rgb); free(c.delta); free(c.t); free(c.bg); free(c.grgb); free(c.gacc); free(c.gdep);
    free(fs); free(fc); free(ds); free(dc);
}

/* ---- scene contraction ----------------------------------------------------------- */
typedef struct {
    nc_contract_params p;
    double *x, *g;
} contract_ctx;
static double contract_loss(void *v)
{
    contract_ctx *c = v;
    size_t n = 3 * (size_t)c->p.n;
    double *y = malloc(n * 8), L = 0;
    ref_contract_fwd(&c->p, c->x, y);
    for (size_t i = 0; i < n; i++)
        L += c->g[i] * y[i];
    free(y);
    return L;
}
/* points inside, just outside (|x| = 1.01 .. 1.5), far (10 .. 1e4), in
 * random directions, for the ball and the cube (the cube's largest axis kept
 * unique by construction: no ties) */
static void test_contract(int norm)
{
    enum { N = 24 };
    contract_ctx c = {{N, norm}, malloc(3 * N * 8), malloc(3 * N * 8)};
    for (int i = 0; i < N; i++) {
        double d[3], r = i < 6 ? 0.3 + 0.1 * i : i < 14 ? 1.01 + 0.06 * (i - 6) : pow(10.0, 1 + (i - 14) * 0.3);
        rand_f(d, 3, 80 + i, -1, 1);
        d[i % 3] += d[i % 3] >= 0 ? 1.0 : -1.0; /* one clearly largest axis */
        double len = norm == 2 ? sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
                               : fmax(fabs(d[0]), fmax(fabs(d[1]), fabs(d[2])));
        for (int a = 0; a < 3; a++)
            c.x[3 * i + a] = (float)(r * d[a] / len);
    }
    rand_f(c.g, 3 * N, 90, -1, 1);
    double fdg[3 * N], g[3 * N];
    fd(contract_loss, &c, c.x, 3 * N, 1e-6, fdg);
    ref_contract_bwd(&c.p, c.x, c.g, g);
    const char *nn = norm == 2 ? "ball" : "cube";
    CHECK(cmp_d("dx", g, fdg, 3 * N, 1e-8, 1e-6), "reference contraction backward (%s) vs FD", nn);
    nc_backend *bes[2] = {cl, rf};
    for (int k = 0; k < 2; k++) {
        nc_backend *be = bes[k];
        nc_buf *bx = up(be, c.x, 3 * N), *bg = up(be, c.g, 3 * N), *bd = th_upload(be, NULL, 3 * N * 4);
        nc_contract_bwd_args a = {bx, bg, bd};
        CHECK(be->contract_bwd(be, &c.p, &a) == NC_OK, "%s", nc_last_error());
        float *r = down(bd, 3 * N);
        CHECK(cmp_f("dx", r, fdg, 3 * N, 1e-6, 1e-5), "%s contraction backward (%s) vs FD", be->name, nn);
        free(r);
        nc_buf_release(bx); nc_buf_release(bg); nc_buf_release(bd);
    }
    free(c.x);
    free(c.g);
}

/* ---- loss ------------------------------------------------------------------------ */
typedef struct {
    nc_mse_params p;
    double *pred, *target;
} mse_ctx;
static double mse_loss(void *v)
{
    mse_ctx *c = v;
    double L, *g = calloc((size_t)c->p.n, 8);
    ref_mse(&c->p, c->pred, c->target, &L, g);
    free(g);
    return L;
}
static void test_mse(void)
{
    mse_ctx c = {{37, 0, 2.0f}, malloc(37 * 8), malloc(37 * 8)};
    rand_f(c.pred, 37, 40, 0, 1);
    rand_f(c.target, 37, 41, 0, 1);
    double fdg[37], g[37], L;
    fd(mse_loss, &c, c.pred, 37, 1e-6, fdg);
    ref_mse(&c.p, c.pred, c.target, &L, g);
    CHECK(cmp_d("grad", g, fdg, 37, 1e-8, 1e-6), "reference MSE gradient vs FD");
    nc_backend *bes[2] = {cl, rf};
    for (int k = 0; k < 2; k++) {
        nc_backend *be = bes[k];
        nc_buf *p = up(be, c.pred, 37), *t = up(be, c.target, 37), *l = th_upload(be, NULL, 4);
        nc_buf *gb = th_upload(be, NULL, 37 * 4);
        nc_mse_args a = {p, t, l, gb};
        CHECK(be->mse(be, &c.p, &a) == NC_OK, "%s", nc_last_error());
        float *r = down(gb, 37);
        CHECK(cmp_f("grad", r, fdg, 37, 1e-7, 1e-5), "%s MSE gradient vs FD", k ? "reference backend" : "OpenCL");
        free(r);
        nc_buf_release(p); nc_buf_release(t); nc_buf_release(l); nc_buf_release(gb);
    }
    free(c.pred);
    free(c.target);
}

int main(void)
{
    cl = th_open_cl(NULL, 0);
    rf = th_open_ref();
    test_encoding(0, 1);
    test_encoding(1, 0);
    test_hash(0);
    test_hash(2.3f); /* levels 0, 1 on, 2 at 0.35 */
    test_hash_dx(0);
    test_hash_dx(1.6f); /* level 0 on, 1 at 0.65, 2 and 3 off */
    test_hash_deterministic();
    for (int a = 0; a < NC_ACT_COUNT; a++)
        test_linear((nc_act)a);
    test_mlp_skip(12, 0, 0); /* fused on OpenCL, the forward recomputed */
    test_mlp_skip(12, 0, 1);
    test_mlp_skip(12, 2, 0); /* fused from the saved activations */
    test_mlp_skip(12, 1, 0); /* the same graph layer by layer */
    test_mlp_skip(12, 1, 1);
    test_mlp_skip(80, 0, 0); /* too wide to fuse */
    test_composite(0.0f, 3.0);
    test_composite(1e-4f, 40.0); /* most rays terminate early */
    test_mse();
    test_contract(2);
    test_contract(0);
    nc_backend_destroy(cl);
    nc_backend_destroy(rf);
    return th_finish("test_grad");
}
