/* Golden values worked by hand and the extremes, on every backend (the
 * reference, OpenCL, and OpenCL with -cl-denorms-are-zero).  Each extreme has
 * its expected behaviour stated next to it. */
#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "nerfcl/rng.h"

#define NB 3
static nc_backend *bes[NB];
static const char *be_label[NB] = {"ref", "opencl", "opencl-daz"};

static int near_f(float a, double b, double atol)
{
    if (isnan(b))
        return isnan(a);
    if (isinf(b))
        return isinf(a) && (a > 0) == (b > 0);
    return !isnan(a) && !isinf(a) && fabs(a - b) <= atol + 1e-6 * fabs(b);
}

/* ---- compositing on host arrays -------------------------------------------------- */
typedef struct {
    float rgb[3], acc, depth, w[1024], d_sigma[1024], d_rgb[3 * 1024];
} comp_out;

static void composite_host(nc_backend *be, int n_rays, const int32_t *start, const int32_t *count,
                           int S, const float *sigma, const float *rgb, const float *delta, const float *t,
                           float t_eps, comp_out *out /* n_rays entries */)
{
    nc_composite_params p = {n_rays, {0.25f, 0.5f, 0.75f}, t_eps, 0};
    nc_buf *st = th_upload(be, start, 4 * n_rays), *ct = th_upload(be, count, 4 * n_rays);
    nc_buf *sg = th_upload(be, sigma, 4 * S), *c = th_upload(be, rgb, 12 * S);
    nc_buf *dl = th_upload(be, delta, 4 * S), *tt = th_upload(be, t, 4 * S);
    nc_buf *orgb = th_upload(be, NULL, 12 * n_rays), *oacc = th_upload(be, NULL, 4 * n_rays);
    nc_buf *odep = th_upload(be, NULL, 4 * n_rays), *w = th_upload(be, NULL, 4 * S);
    float *g = malloc(12 * n_rays);
    for (int i = 0; i < 3 * n_rays; i++)
        g[i] = 1.0f;
    nc_buf *gr = th_upload(be, g, 12 * n_rays), *ds = th_upload(be, NULL, 4 * S), *dc = th_upload(be, NULL, 12 * S);
    free(g);
    nc_composite_fwd_args fa = {st, ct, sg, c, dl, tt, NULL, orgb, oacc, odep, w, NULL, NULL};
    nc_composite_bwd_args ba = {st, ct, sg, c, dl, tt, NULL, gr, NULL, NULL, ds, dc};
    if (be->composite_fwd(be, &p, &fa) != NC_OK || be->composite_bwd(be, &p, &ba) != NC_OK) {
        fprintf(stderr, "FATAL: %s\n", nc_last_error());
        exit(1);
    }
    float *hr = malloc(12 * n_rays), *ha = malloc(4 * n_rays), *hd = malloc(4 * n_rays);
    float *hw = malloc(4 * S), *hs = malloc(4 * S), *hc = malloc(12 * S);
    th_download(orgb, hr, 12 * n_rays);
    th_download(oacc, ha, 4 * n_rays);
    th_download(odep, hd, 4 * n_rays);
    th_download(w, hw, 4 * S);
    th_download(ds, hs, 4 * S);
    th_download(dc, hc, 12 * S);
    for (int r = 0; r < n_rays; r++) {
        memcpy(out[r].rgb, hr + 3 * r, 12);
        out[r].acc = ha[r];
        out[r].depth = hd[r];
        for (int k = 0; k < count[r] && k < 1024; k++) {
            out[r].w[k] = hw[start[r] + k];
            out[r].d_sigma[k] = hs[start[r] + k];
            memcpy(out[r].d_rgb + 3 * k, hc + 3 * (start[r] + k), 12);
        }
    }
    free(hr); free(ha); free(hd); free(hw); free(hs); free(hc);
    nc_buf *all[] = {st, ct, sg, c, dl, tt, orgb, oacc, odep, w, gr, ds, dc};
    for (int i = 0; i < 13; i++)
        nc_buf_release(all[i]);
}

static void golden_composite(int k)
{
    /* alphas 0.4, 0.8, 0.1 -> T 1, 0.6, 0.12; weights 0.4, 0.48, 0.012 */
    float sigma[3] = {(float)-log(0.6), (float)-log(0.2), (float)-log(0.9)}, delta[3] = {1, 1, 1};
    float rgb[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1}, t[3] = {2, 3, 4};
    int32_t st = 0, ct = 3;
    comp_out *o = calloc(1, sizeof *o);
    composite_host(bes[k], 1, &st, &ct, 3, sigma, rgb, delta, t, 0.0f, o);
    const double w[3] = {0.4, 0.48, 0.012}, T[3] = {1.0, 0.6, 0.12}, a[3] = {0.4, 0.8, 0.1};
    for (int i = 0; i < 3; i++) {
        CHECK(near_f(o->w[i], w[i], 1e-6), "%s: weight %d = %g, expected %g", be_label[k], i, o->w[i], w[i]);
        CHECK(near_f(o->w[i] / (float)a[i], T[i], 1e-6), "%s: T_%d = %g, expected %g", be_label[k], i, o->w[i] / a[i], T[i]);
    }
    CHECK(near_f(o->acc, 0.892, 1e-6), "%s: acc %g", be_label[k], o->acc);
    CHECK(near_f(o->depth, 0.4 * 2 + 0.48 * 3 + 0.012 * 4, 1e-5), "%s: depth %g", be_label[k], o->depth);
    CHECK(near_f(o->rgb[0], 0.4 + 0.108 * 0.25, 1e-6) && near_f(o->rgb[1], 0.48 + 0.108 * 0.5, 1e-6) &&
              near_f(o->rgb[2], 0.012 + 0.108 * 0.75, 1e-6),
          "%s: rgb with background %g %g %g", be_label[k], o->rgb[0], o->rgb[1], o->rgb[2]);
    /* one-sample ray: weight = alpha */
    float s1 = 0.7f, d1 = 0.5f, c1[3] = {0.2f, 0.4f, 0.6f}, t1 = 3.0f;
    ct = 1;
    composite_host(bes[k], 1, &st, &ct, 1, &s1, c1, &d1, &t1, 0.0f, o);
    CHECK(near_f(o->w[0], 1.0 - exp(-0.35), 1e-7), "%s: one-sample weight %g", be_label[k], o->w[0]);
    /* an opaque first sample hides everything behind it */
    float so[3] = {INFINITY, 5.0f, 7.0f};
    ct = 3;
    composite_host(bes[k], 1, &st, &ct, 3, so, rgb, delta, t, 0.0f, o);
    CHECK(o->w[0] == 1.0f && o->w[1] == 0.0f && o->w[2] == 0.0f && o->acc == 1.0f && o->rgb[0] == 1.0f &&
              o->rgb[1] == 0.0f && o->rgb[2] == 0.0f && o->depth == 2.0f,
          "%s: opaque first sample: w %g %g %g rgb %g %g %g", be_label[k], o->w[0], o->w[1], o->w[2], o->rgb[0], o->rgb[1], o->rgb[2]);
    CHECK(o->d_sigma[1] == 0.0f && o->d_sigma[2] == 0.0f && o->d_sigma[0] == 0.0f && o->d_rgb[3] == 0.0f,
          "%s: samples behind an opaque one get zero gradient (%g %g %g)", be_label[k], o->d_sigma[0], o->d_sigma[1], o->d_sigma[2]);
    /* empty ray: background only */
    ct = 0;
    composite_host(bes[k], 1, &st, &ct, 1, so, rgb, delta, t, 0.0f, o);
    CHECK(o->acc == 0.0f && o->rgb[0] == 0.25f && o->rgb[1] == 0.5f && o->rgb[2] == 0.75f,
          "%s: an empty ray is its background", be_label[k]);
    free(o);
}

/* sigma x delta table on one-sample rays: alpha = 0 when either is 0 (an
 * empty interval or empty space, even against inf), 1 when tau overflows,
 * else -expm1(-tau); all forward values finite.  Backward: finite, except
 * d sigma = +-inf where sigma = 0 and delta = +inf (d tau/d sigma = delta). */
static void extremes_sigma_delta(int k)
{
    const float sv[4] = {0.0f, 1e-30f, 1e30f, INFINITY}, dv[4] = {0.0f, 1e-12f, 1e10f, INFINITY};
    float sigma[16], delta[16], rgb[48], t[16];
    int32_t st[16], ct[16];
    for (int i = 0; i < 16; i++) {
        sigma[i] = sv[i / 4];
        delta[i] = dv[i % 4];
        rgb[3 * i] = rgb[3 * i + 1] = rgb[3 * i + 2] = 0.9f; /* v = g.(c - bg) != 0 */
        t[i] = 3.0f;
        st[i] = i;
        ct[i] = 1;
    }
    comp_out *o = calloc(16, sizeof *o);
    composite_host(bes[k], 16, st, ct, 16, sigma, rgb, delta, t, 0.0f, o);
    for (int i = 0; i < 16; i++) {
        double s = sv[i / 4], d = dv[i % 4];
        double tau = (s == 0 || d == 0) ? 0.0 : s * d;
        double alpha = -expm1(-tau);
        CHECK(near_f(o[i].w[0], alpha, 2e-38) && isfinite(o[i].rgb[0]) && isfinite(o[i].acc) && isfinite(o[i].depth),
              "%s: sigma %g delta %g: weight %g, expected %g", be_label[k], s, d, o[i].w[0], alpha);
        int expect_inf = s == 0 && isinf(d);
        CHECK(expect_inf ? isinf(o[i].d_sigma[0]) : isfinite(o[i].d_sigma[0]),
              "%s: sigma %g delta %g: d_sigma %g", be_label[k], s, d, o[i].d_sigma[0]);
    }
    free(o);
}

/* 1024-sample ray: acc = 1 - exp(-sum tau); early termination stops it where T < 1e-4 */
static void extremes_long_ray(int k)
{
    int S = 1024;
    float *sigma = malloc(4 * S), *delta = malloc(4 * S), *rgb = malloc(12 * S), *t = malloc(4 * S);
    double sum = 0;
    for (int i = 0; i < S; i++) {
        sigma[i] = 0.5f;
        delta[i] = 0.01f;
        t[i] = 2.0f + 0.004f * i;
        rgb[3 * i] = rgb[3 * i + 1] = rgb[3 * i + 2] = 1.0f;
        sum += (double)sigma[i] * delta[i];
    }
    int32_t st = 0, ct = S;
    comp_out *o = calloc(1, sizeof *o);
    composite_host(bes[k], 1, &st, &ct, S, sigma, rgb, delta, t, 0.0f, o);
    CHECK(near_f(o->acc, 1.0 - exp(-sum), 2e-6), "%s: 1024-sample acc %g vs %g", be_label[k], o->acc, 1 - exp(-sum));
    for (int i = 0; i < S; i++)
        sigma[i] = 20.0f; /* T falls below 1e-4 after ~46 samples */
    composite_host(bes[k], 1, &st, &ct, S, sigma, rgb, delta, t, 1e-4f, o);
    int first_dead = -1;
    for (int i = 0; i < S; i++)
        if (o->w[i] == 0.0f && first_dead < 0)
            first_dead = i;
    int dead_ok = first_dead > 0;
    for (int i = first_dead; i >= 0 && i < S; i++)
        dead_ok &= o->w[i] == 0.0f && o->d_sigma[i] == 0.0f && o->d_rgb[3 * i] == 0.0f;
    /* exp(-0.2 * i) < 1e-4  <=>  i > 46.05 */
    CHECK(dead_ok && first_dead == 47, "%s: early termination from sample %d (expected 47), zero weight and gradient after", be_label[k], first_dead);
    free(sigma); free(delta); free(rgb); free(t); free(o);
}

/* NaN policy: a NaN density or colour makes its ray's colour NaN (never a
 * silent wrong pixel); other rays are untouched. */
static void extremes_nan(int k)
{
    float sigma[6] = {1, NAN, 1, 1, 1, 1}, delta[6] = {0.1f, 0.1f, 0.1f, 0.1f, 0.1f, 0.1f};
    float rgb[18], t[6] = {2, 3, 4, 2, 3, 4};
    for (int i = 0; i < 18; i++)
        rgb[i] = 0.5f;
    rgb[3 * 4 + 1] = NAN; /* ray 1, sample 1: a NaN colour */
    int32_t st[3] = {0, 3, 6}, ct[3] = {3, 3, 0};
    comp_out *o = calloc(3, sizeof *o);
    composite_host(bes[k], 3, st, ct, 6, sigma, rgb, delta, t, 1e-4f, o);
    CHECK(isnan(o[0].rgb[0]) && isnan(o[0].acc), "%s: NaN sigma gives a NaN pixel (%g)", be_label[k], o[0].rgb[0]);
    CHECK(isnan(o[1].rgb[1]) && !isnan(o[1].rgb[0]) && isfinite(o[1].acc), "%s: NaN colour gives a NaN channel", be_label[k]);
    CHECK(o[2].rgb[0] == 0.25f, "%s: the other rays are untouched", be_label[k]);
    free(o);
}

/* ---- resampling extremes ---------------------------------------------------------- */
static void resample_host_m(nc_backend *be, int n_rays, int Nc, int Nf, const float *tc, const float *wc,
                            const float *u, float *out, int merge)
{
    nc_resample_params p = {n_rays, Nc, Nf, 1, merge, 5, 0, 1e10f};
    size_t No = (size_t)n_rays * (merge ? Nc + Nf : Nf);
    nc_buf *bt = th_upload(be, tc, 4 * (size_t)n_rays * Nc), *bw = th_upload(be, wc, 4 * (size_t)n_rays * Nc);
    nc_buf *bu = u ? th_upload(be, u, 4 * (size_t)n_rays * Nf) : NULL;
    nc_buf *bo = th_upload(be, NULL, 4 * No), *bd = th_upload(be, NULL, 4 * No);
    nc_resample_args a = {bt, bw, bu, bo, bd};
    if (be->resample(be, &p, &a) != NC_OK) {
        fprintf(stderr, "FATAL: %s\n", nc_last_error());
        exit(1);
    }
    th_download(bo, out, 4 * No);
    nc_buf_release(bt); nc_buf_release(bw); nc_buf_release(bu); nc_buf_release(bo); nc_buf_release(bd);
}

static void resample_host(nc_backend *be, int n_rays, int Nc, int Nf, const float *tc, const float *wc,
                          const float *u, float *out)
{
    resample_host_m(be, n_rays, Nc, Nf, tc, wc, u, out, 1);
}

/* Pinned to the released code's sample_pdf: the expected depths were
 * computed with exact fractions by tests/data/sample_pdf_cases.py, a line by
 * line transcription of sample_pdf that uses nothing of nerfcl (none of
 * these cases meets the one guard nerfcl changes). */
static void pinned_sample_pdf(int k)
{
    static const float z1[] = {2, 3, 4, 5, 6}, w1[] = {0, 0.2f, 0.5f, 0.3f, 0}, u1[] = {0.05f, 0.3f, 0.6f, 0.9f};
    static const double e1[] = {2.749995000, 3.699994000, 4.300000000, 5.166667778};
    static const float z2[] = {2, 2.5f, 3.7f, 4.1f, 5.9f, 6}, w2[] = {0.1f, 0, 0.8f, 0.1f, 0.3f, 0.2f};
    static const float u2[] = {0.1f, 0.25f, 0.5f, 0.75f, 0.99f};
    static const double e2[] = {3.219992500, 3.399996250, 3.700002500, 5.000000000, 5.912000000};
    static const float z3[] = {1, 2, 3, 4, 5, 6, 7}, w3[] = {0, 0, 0, 1, 0, 0, 0};
    static const float u3[] = {0.01f, 1.0f / 3, 0.5f, 2.0f / 3, 0.99f};
    static const double e3[] = {3.509980400, 3.833326667, 4.000000000, 4.166673333, 4.490019600};
    const struct { const float *z, *w, *u; const double *e; int nc, nf; } cs[3] = {
        {z1, w1, u1, e1, 5, 4}, {z2, w2, u2, e2, 6, 5}, {z3, w3, u3, e3, 7, 5}};
    for (int c = 0; c < 3; c++) {
        float out[8];
        resample_host_m(bes[k], 1, cs[c].nc, cs[c].nf, cs[c].z, cs[c].w, cs[c].u, out, 0);
        for (int j = 0; j < cs[c].nf; j++)
            CHECK(fabs(out[j] - cs[c].e[j]) <= 2e-6, "%s: sample_pdf case %d, u = %g: %.9g, the released code gives %.9g",
                  be_label[k], c + 1, cs[c].u[j], out[j], cs[c].e[j]);
    }
}

static int sorted_in(const float *x, int n, float lo, float hi)
{
    for (int i = 0; i < n; i++)
        if (!isfinite(x[i]) || x[i] < lo || x[i] > hi || (i && x[i] < x[i - 1]))
            return 0;
    return 1;
}

static void extremes_resample(int k)
{
    enum { R = 4, NC = 16, NF = 32, NO = NC + NF };
    float tc[R * NC], wc[R * NC], out[R * NO], u[R * NF];
    for (int r = 0; r < R; r++)
        for (int i = 0; i < NC; i++) {
            tc[r * NC + i] = 2.0f + 4.0f * (i + 0.5f) / NC;
            wc[r * NC + i] = 0.0f;
        }
    wc[1 * NC + 7] = 1.0f;            /* ray 1: one-hot */
    wc[2 * NC + 3] = NAN;             /* ray 2: NaN weight */
    for (int i = 0; i < NC; i++)      /* ray 3: weights whose float CDF ends below 1 */
        wc[3 * NC + i] = 0.1f / 3.0f;
    resample_host(bes[k], R, NC, NF, tc, wc, NULL, out);
    /* all-zero weights (+1e-5): uniform over the bins, finite, sorted, inside [near, far] */
    CHECK(sorted_in(out, NO, 2.0f, 6.0f), "%s: all-zero weights give sorted finite samples in [near, far]", be_label[k]);
    /* one-hot: every fine sample inside the bin [mid(6,7), mid(7,8)] but the few the eps moves */
    int inside = 0;
    float lo = 0.5f * (tc[NC + 6] + tc[NC + 7]), hi = 0.5f * (tc[NC + 7] + tc[NC + 8]);
    for (int j = 0; j < NO; j++)
        inside += out[NO + j] >= lo && out[NO + j] <= hi;
    CHECK(sorted_in(out + NO, NO, 2, 6) && inside >= NF, "%s: one-hot weights put the fine samples in their bin (%d)", be_label[k], inside);
    int n_nan = 0;
    for (int j = 0; j < NO; j++)
        n_nan += isnan(out[2 * NO + j]);
    CHECK(n_nan == NO, "%s: NaN weights make every depth of the ray NaN (%d of %d), so its pixel turns NaN", be_label[k], n_nan, NO);
    CHECK(sorted_in(out + 3 * NO, NO, 2, 6), "%s: a CDF ending below 1 still gives samples in range", be_label[k]);
    /* u at 0 and 1 - ulp through the u buffer */
    for (int r = 0; r < R; r++)
        for (int j = 0; j < NF; j++)
            u[r * NF + j] = j < NF / 2 ? 0.0f : nextafterf(1.0f, 0.0f);
    for (int i = 0; i < R * NC; i++)
        if (isnan(wc[i]))
            wc[i] = 0.0f;
    resample_host(bes[k], R, NC, NF, tc, wc, u, out);
    float first = 0.5f * (tc[0] + tc[1]), last = 0.5f * (tc[NC - 2] + tc[NC - 1]);
    int ok = 1;
    for (int r = 0; r < R; r++)
        ok &= sorted_in(out + r * NO, NO, 2.0f, 6.0f);
    /* in ray 0, u = 0 lands on the first bin edge, u = 1-ulp on (within float) the last */
    float mn = 1e9f, mx = -1e9f;
    for (int j = 0; j < NO; j++) {
        int coarse = 0;
        for (int i = 0; i < NC; i++)
            coarse |= out[j] == tc[i];
        if (!coarse) {
            mn = fminf(mn, out[j]);
            mx = fmaxf(mx, out[j]);
        }
    }
    CHECK(ok && fabsf(mn - first) < 1e-5f && fabsf(mx - last) < 1e-3f,
          "%s: u at 0 and 1-ulp stay in [first edge, last edge] (%g..%g vs %g..%g)", be_label[k], mn, mx, first, last);
}

/* ---- activations at the edges of float ------------------------------------------- */
static void extremes_activations(int k)
{
    const float xs[10] = {88.7f, -88.7f, -103.97f, INFINITY, -INFINITY, NAN, 0.0f, 20.0f, 15.0f, 16.0f};
    enum { N = 10 };
    for (int a = 0; a < NC_ACT_COUNT; a++) {
        nc_linear_params p = {N, 1, 0, 1, (nc_act)a};
        float w = 1.0f, b = 0.0f, y[N], dy[N], dz[N];
        for (int i = 0; i < N; i++)
            dy[i] = 1.0f;
        nc_backend *be = bes[k];
        nc_buf *bx = th_upload(be, xs, sizeof xs), *bw = th_upload(be, &w, 4), *bb = th_upload(be, &b, 4);
        nc_buf *by = th_upload(be, NULL, 4 * N), *bdy = th_upload(be, dy, 4 * N), *bdz = th_upload(be, NULL, 4 * N);
        nc_buf *bdx = th_upload(be, NULL, 4 * N), *bdw = th_upload(be, NULL, 4), *bdb = th_upload(be, NULL, 4);
        nc_linear_fwd_args fa = {bx, NULL, bw, bb, by};
        be->linear_fwd(be, &p, &fa);
        nc_linear_bwd_args ba = {.x1 = bx, .w = bw, .y = by, .dy = bdy, .dz = bdz, .dx1 = bdx, .dw = bdw, .db = bdb};
        be->linear_bwd(be, &p, &ba);
        th_download(by, y, 4 * N);
        th_download(bdz, dz, 4 * N);
        for (int i = 0; i < N; i++) {
            double x = xs[i], e;
            switch (a) {
            case NC_ACT_RELU: e = isnan(x) ? NAN : x < 0 ? 0 : x; break;
            case NC_ACT_SIGMOID: e = isnan(x) ? NAN : 1.0 / (1.0 + exp(-x)); break;
            case NC_ACT_SOFTPLUS: e = isnan(x) ? NAN : x > 20 ? x : log1p(exp(x)); break;
            case NC_ACT_EXP: e = isnan(x) ? NAN : exp(x > 15 ? 15 : x); break;
            default: e = x;
            }
            /* denormal results may flush to zero on a DAZ device: atol just above FLT_MIN */
            CHECK(near_f(y[i], e, 1.2e-38) , "%s: %s(%g) = %g, expected %g", be_label[k], nc_act_name((nc_act)a), x, y[i], e);
            /* gradients (dy = 1): the derivative's true value, also at +-inf
             * (relu 1/0, sigmoid and the clamped exp 0, softplus 1/0), NaN
             * for NaN; values below FLT_MIN may be 0 (atol) */
            double g;
            switch (a) {
            case NC_ACT_RELU: g = isnan(x) ? NAN : x > 0 ? 1 : 0; break;
            case NC_ACT_SIGMOID: g = isnan(x) ? NAN : isinf(x) ? 0 : exp(-fabs(x)) / ((1 + exp(-fabs(x))) * (1 + exp(-fabs(x)))); break;
            case NC_ACT_SOFTPLUS: g = isnan(x) ? NAN : x > 20 ? 1 : 1.0 / (1.0 + exp(-x)); break;
            case NC_ACT_EXP: g = isnan(x) ? NAN : x > 15 ? 0 : exp(x); break;
            default: g = isnan(x) ? NAN : 1;
            }
            /* the clamp's own point x = 15 may take either side's derivative */
            int edge = a == NC_ACT_EXP && x == 15.0 && dz[i] == 0.0f;
            /* sigmoid's y (1 - y) carries y's rounding: half an ulp of 1 */
            double gatol = a == NC_ACT_SIGMOID ? 6e-8 : 1.2e-38;
            CHECK(edge || near_f(dz[i], g, gatol), "%s: %s'(%g) = %g, expected %g", be_label[k],
                  nc_act_name((nc_act)a), x, dz[i], g);
        }
        nc_buf *all[] = {bx, bw, bb, by, bdy, bdz, bdx, bdw, bdb};
        for (int i = 0; i < 9; i++)
            nc_buf_release(all[i]);
    }
}

/* ---- scene contraction: worked values and the extremes ------------------------- */
static void golden_contract(int k)
{
    nc_backend *be = bes[k];
    enum { N = 10 };
    const float x[N][3] = {{2, 0, 0}, {0.5f, 0.5f, 0.5f}, {3, 4, 0}, {1e6f, 0, 0}, {INFINITY, 0, 0},
                           {-INFINITY, INFINITY, 5}, {NAN, 0, 0}, {0.6f, 0.8f, 0}, {0, 0, -1e30f}, {0, 0, 0}};
    /* by hand: (2 - 1/r) x / r; ball then cube */
    const double e[2][N][3] = {
        {{1.5, 0, 0}, {0.5, 0.5, 0.5}, {1.08, 1.44, 0}, {2 - 1e-6, 0, 0}, {2, 0, 0}, {-1.4142135623730951, 1.4142135623730951, 0},
         {NAN, NAN, NAN}, {0.6, 0.8, 0}, {0, 0, -2}, {0, 0, 0}},
        {{1.5, 0, 0}, {0.5, 0.5, 0.5}, {1.3125, 1.75, 0}, {2 - 1e-6, 0, 0}, {2, 0, 0}, {-2, 2, 0},
         {NAN, NAN, NAN}, {0.6, 0.8, 0}, {0, 0, -2}, {0, 0, 0}}};
    float dy[N][3];
    for (int i = 0; i < N; i++)
        for (int a = 0; a < 3; a++)
            dy[i][a] = 0.25f * (a + 1);
    for (int v = 0; v < 2; v++) {
        nc_contract_params p = {N, v == 0 ? 2 : 0};
        float y[N][3], dx[N][3];
        nc_buf *bx = th_upload(be, x, sizeof x), *by = th_upload(be, NULL, sizeof y), *bg = th_upload(be, dy, sizeof dy);
        nc_buf *bd = th_upload(be, NULL, sizeof dx);
        nc_contract_fwd_args fa = {bx, by};
        nc_contract_bwd_args ba = {bx, bg, bd};
        CHECK(be->contract_fwd(be, &p, &fa) == NC_OK && be->contract_bwd(be, &p, &ba) == NC_OK, "%s", nc_last_error());
        th_download(by, y, sizeof y);
        th_download(bd, dx, sizeof dx);
        const char *vn = v ? "cube" : "ball";
        for (int i = 0; i < N; i++)
            for (int a = 0; a < 3; a++)
                CHECK(near_f(y[i][a], e[v][i][a], 2e-7), "%s: contract (%s) of (%g, %g, %g)[%d] = %.9g, expected %.9g",
                      be_label[k], vn, x[i][0], x[i][1], x[i][2], a, y[i][a], e[v][i][a]);
        /* inside the unit ball or cube, and on its surface, the map is the
         * identity: dx = dy; at infinity nothing moves: 0; NaN: NaN */
        int inside[] = {1, 7, 9};
        for (int q = 0; q < 3; q++)
            for (int a = 0; a < 3; a++)
                /* (0.6, 0.8, 0) is on the sphere to float: within rounding of it, J = I + O(r - 1) */
                CHECK(near_f(dx[inside[q]][a], dy[inside[q]][a], 1e-6), "%s: contract' (%s) inside/on the surface is 1 (%g)",
                      be_label[k], vn, dx[inside[q]][a]);
        for (int a = 0; a < 3; a++) {
            CHECK(dx[4][a] == 0.0f && dx[5][a] == 0.0f, "%s: contract' (%s) at infinity is 0 (%g, %g)", be_label[k], vn,
                  dx[4][a], dx[5][a]);
            CHECK(isnan(dx[6][a]), "%s: contract' (%s) of NaN is NaN", be_label[k], vn);
            CHECK(fabsf(dx[8][a]) <= 1e-30f, "%s: contract' (%s) at 1e30 is 0 to float (%g)", be_label[k], vn, dx[8][a]);
        }
        /* (2, 0, 0): y = (2 - 1/x, 0, 0): dy/dx = 1/x^2 = 0.25 along x, (2 - 1/r)/r = 0.75 across */
        CHECK(near_f(dx[0][0], 0.25 * dy[0][0], 1e-7) && near_f(dx[0][1], 0.75 * dy[0][1], 1e-7) &&
                  near_f(dx[0][2], 0.75 * dy[0][2], 1e-7),
              "%s: contract' (%s) at (2, 0, 0): %g %g %g", be_label[k], vn, dx[0][0], dx[0][1], dx[0][2]);
        nc_buf_release(bx); nc_buf_release(by); nc_buf_release(bg); nc_buf_release(bd);
    }
}

/* ---- other golden values ------------------------------------------------------------ */
/* mip-NeRF 360's spacing (lindisp 2), 4 deterministic samples: by hand from
 * g(t) = t/2 below 1 and 1 - 1/(2t) above: near 0.5, far 1e3, and far = inf */
static void golden_piecewise(int k)
{
    nc_backend *be = bes[k];
    float nr[2] = {0.5f, 0.2f}, fr[2] = {1000.0f, INFINITY}, t[8], d[8];
    int32_t st[2], ct[2];
    const double e[8] = {0.687375000, 1.066240171, 1.775804661, 5.308560053,
                         0.425, 0.875, 1.481481481, 4.444444444};
    nc_sample_params p = {2, 4, 1, 2, 0, 0, 1e10f};
    nc_buf *bn = th_upload(be, nr, 8), *bf = th_upload(be, fr, 8), *bt = th_upload(be, NULL, 32);
    nc_buf *bd = th_upload(be, NULL, 32), *bs = th_upload(be, NULL, 8), *bc = th_upload(be, NULL, 8);
    nc_sample_args a = {bn, bf, bt, bd, bs, bc};
    CHECK(be->sample(be, &p, &a) == NC_OK, "%s", nc_last_error());
    th_download(bt, t, 32);
    th_download(bd, d, 32);
    th_download(bs, st, 8);
    th_download(bc, ct, 8);
    for (int i = 0; i < 8; i++)
        CHECK(near_f(t[i], e[i], 2e-7 * e[i]), "%s: piecewise spacing sample %d = %.9g, expected %.9g", be_label[k], i,
              t[i], e[i]);
    CHECK(d[3] == 1e10f && d[7] == 1e10f && near_f(d[0], e[1] - e[0], 1e-6), "%s: piecewise deltas", be_label[k]);
    nc_buf *all[] = {bn, bf, bt, bd, bs, bc};
    for (int i = 0; i < 6; i++)
        nc_buf_release(all[i]);
    (void)st;
    (void)ct;
}

static void golden_misc(int k)
{
    nc_backend *be = bes[k];
    /* encoding of x = 0.5 with 2 bands: [x, sin x, cos x, sin 2x, cos 2x] */
    nc_encode_params ep = {1, 1, 2, 1, 0, NC_ENC_FREQ};
    float x = 0.5f, e[5];
    nc_buf *bx = th_upload(be, &x, 4), *be5 = th_upload(be, NULL, 20);
    be->encode_fwd(be, &ep, bx, be5);
    th_download(be5, e, 20);
    CHECK(near_f(e[0], 0.5, 0) && near_f(e[1], sin(0.5), 1e-7) && near_f(e[2], cos(0.5), 1e-7) &&
              near_f(e[3], sin(1.0), 1e-7) && near_f(e[4], cos(1.0), 1e-7),
          "%s: encoding of 0.5: %g %g %g %g %g", be_label[k], e[0], e[1], e[2], e[3], e[4]);
    nc_buf_release(bx);
    nc_buf_release(be5);
    /* MSE of [1, 0] against [0, 0] is 0.5, PSNR 3.0103 dB; grad = (1, 0) */
    float pr[2] = {1, 0}, tg[2] = {0, 0}, loss, g[2];
    nc_buf *bp = th_upload(be, pr, 8), *bt = th_upload(be, tg, 8), *bl = th_upload(be, NULL, 4), *bg = th_upload(be, NULL, 8);
    nc_mse_params mp = {2, 0, 1.0f};
    nc_mse_args ma = {bp, bt, bl, bg};
    be->mse(be, &mp, &ma);
    th_download(bl, &loss, 4);
    th_download(bg, g, 8);
    CHECK(loss == 0.5f && g[0] == 1.0f && g[1] == 0.0f && fabs(nc_psnr_from_mse(loss) - 3.0103) < 1e-4,
          "%s: mse %g grad %g %g", be_label[k], loss, g[0], g[1]);
    nc_buf_release(bp); nc_buf_release(bt); nc_buf_release(bl); nc_buf_release(bg);
    /* Adam's first step moves each parameter by lr * sign(g) (|g| >> eps) */
    float prm[3] = {1, 1, 1}, gr[3] = {0.5f, -2.0f, 0.0f}, z[3] = {0, 0, 0};
    nc_buf *pp = th_upload(be, prm, 12), *pg = th_upload(be, gr, 12), *pm = th_upload(be, z, 12), *pv = th_upload(be, z, 12);
    nc_adam_params ap = {3, 1e-2f, 0.9f, 0.999f, 1e-8f, 1};
    nc_adam_args aa = {pp, pg, pm, pv, NULL};
    be->adam(be, &ap, &aa);
    th_download(pp, prm, 12);
    CHECK(near_f(prm[0], 0.99, 1e-6) && near_f(prm[1], 1.01, 1e-6) && prm[2] == 1.0f,
          "%s: adam first step %g %g %g", be_label[k], prm[0], prm[1], prm[2]);
    nc_buf_release(pp); nc_buf_release(pg); nc_buf_release(pm); nc_buf_release(pv);
    /* rays: identity camera-to-world, the pixel at the principal point looks down -Z */
    float cam[NC_CAM_FLOATS] = {100, 100, 2.5f, 1.5f, 1, 0, 0, 0.5f, 0, 1, 0, -1, 0, 0, 1, 3};
    uint32_t pix[2] = {1 * 5 + 2, 0}; /* (x=2, y=1): centre (2.5, 1.5); (0, 0) */
    nc_rays_params rp = {2, 1, 5, 3, NC_PIX_LIST, 0, 0, 0, 2.0f, 6.0f, 0.5f, 0.0f, 0.0f, 0, {0, 0, 0, 0}};
    nc_buf *bc = th_upload(be, cam, sizeof cam), *bpx = th_upload(be, pix, 8);
    nc_buf *bo = th_upload(be, NULL, 24), *bd = th_upload(be, NULL, 24), *bn = th_upload(be, NULL, 8);
    nc_buf *bf = th_upload(be, NULL, 8), *bpo = th_upload(be, NULL, 8);
    nc_rays_args ra = {bc, bpx, bo, bd, bn, bf, bpo, NULL};
    be->rays(be, &rp, &ra);
    float o[6], d[6], nr[2];
    th_download(bo, o, 24);
    th_download(bd, d, 24);
    th_download(bn, nr, 8);
    CHECK(o[0] == 0.5f && o[1] == -1.0f && o[2] == 3.0f && d[0] == 0.0f && d[1] == 0.0f && d[2] == -1.0f &&
              near_f(d[3], -0.02, 1e-7) && near_f(d[4], 0.01, 1e-7) && nr[0] == 2.0f,
          "%s: pinhole rays: o (%g %g %g) d (%g %g %g) (%g %g)", be_label[k], o[0], o[1], o[2], d[0], d[1], d[2], d[3], d[4]);
    /* NDC (near plane 1), worked by hand from the formula: the camera at
     * (0.5, -1, 3) looking down -z; the centre ray moves to z = -1, i.e.
     * o = (0.5, -1, -1), so o' = (-sx 0.5/-1, -sy -1/-1, 1 + 2/-1) with
     * sx = 2*100/5 = 40, sy = 2*100/3, d' = (-sx (0 - 0.5/-1), -sy (0 - -1/-1), 2) */
    rp.ndc_near = 1.0f;
    float wv[6];
    nc_buf *bv = th_upload(be, NULL, 24);
    ra.viewdir = bv;
    cam[15] = 0.0f; /* camera at z = 0: the near plane is one unit ahead */
    be->buf_write(bc, 0, sizeof cam, cam);
    be->rays(be, &rp, &ra);
    th_download(bo, o, 24);
    th_download(bd, d, 24);
    th_download(bn, nr, 8);
    th_download(bv, wv, 24);
    double sx = 40.0, sy = 200.0 / 3.0;
    CHECK(near_f(o[0], sx * 0.5, 1e-6) && near_f(o[1], -sy, 1e-6) && near_f(o[2], -1.0, 1e-7) &&
              near_f(d[0], -sx * 0.5, 1e-6) && near_f(d[1], sy, 1e-6) && near_f(d[2], 2.0, 1e-7) && nr[0] == 0.0f &&
              wv[0] == 0.0f && wv[1] == 0.0f && wv[2] == -1.0f,
          "%s: NDC rays: o (%g %g %g) d (%g %g %g) near %g, world viewdir (%g %g %g)", be_label[k], o[0], o[1], o[2],
          d[0], d[1], d[2], nr[0], wv[0], wv[1], wv[2]);
    nc_buf_release(bv);
    /* random pixels from a window (eval's cross-fitted alignment draws from
     * one half of the image): every ray's pixel inside it, its corners hit */
    enum { WR = 256 };
    nc_rays_params wp = {WR, 1, 5, 3, NC_PIX_RANDOM, 0, 3, 9, 2.0f, 6.0f, 0.5f, 0.5f, 0.0f, 0, {3, 1, 2, 2}};
    nc_buf *wo = th_upload(be, NULL, WR * 12), *wd = th_upload(be, NULL, WR * 12), *wn = th_upload(be, NULL, WR * 4);
    nc_buf *wf = th_upload(be, NULL, WR * 4), *wpx = th_upload(be, NULL, WR * 4);
    nc_rays_args wa = {bc, NULL, wo, wd, wn, wf, wpx, NULL};
    be->rays(be, &wp, &wa);
    uint32_t wpix[WR];
    th_download(wpx, wpix, sizeof wpix);
    int inside = 1, hit[4] = {0, 0, 0, 0};
    for (int r = 0; r < WR; r++) {
        uint32_t x = wpix[r] % 5, y = wpix[r] / 5;
        inside = inside && wpix[r] < 15 && x >= 3 && x < 5 && y >= 1 && y < 3;
        hit[(x == 4) + 2 * (y == 2)] = 1;
    }
    CHECK(inside && hit[0] && hit[1] && hit[2] && hit[3], "%s: random pixels from the window x 3..4, y 1..2",
          be_label[k]);
    nc_buf *wall[] = {wo, wd, wn, wf, wpx};
    for (int i = 0; i < 5; i++)
        nc_buf_release(wall[i]);
    nc_buf *all[] = {bc, bpx, bo, bd, bn, bf, bpo};
    for (int i = 0; i < 7; i++)
        nc_buf_release(all[i]);
}

int main(void)
{
    bes[0] = th_open_ref();
    bes[1] = th_open_cl(NULL, 0);
    bes[2] = th_open_cl("-cl-denorms-are-zero", 0);
    for (int k = 0; k < NB; k++) {
        golden_composite(k);
        golden_misc(k);
        extremes_sigma_delta(k);
        extremes_long_ray(k);
        extremes_nan(k);
        extremes_resample(k);
        pinned_sample_pdf(k);
        golden_contract(k);
        golden_piecewise(k);
        extremes_activations(k);
    }
    for (int k = 0; k < NB; k++)
        nc_backend_destroy(bes[k]);
    return th_finish("test_numerics");
}
