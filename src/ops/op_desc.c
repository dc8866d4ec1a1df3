/* Op descriptors: one per backend op, shared by tests/ and bench/. */
#include "nerfcl/op_desc.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "nerfcl/op_list.h"
#include "nerfcl/rng.h"
#include "../ref/ref_ops.h"
#include "../core/vec3.h"

void nc_fill_uniform(float *x, size_t n, uint64_t seed, uint32_t stream, float lo, float hi)
{
    for (size_t i = 0; i < n; i++)
        x[i] = lo + (hi - lo) * nc_rng_uniform(seed, (uint32_t)i, (uint32_t)(i >> 32), NC_RNG_TEST,
                                               stream);
}

static void *add(nc_op_case *c, const char *name, nc_dtype type, nc_role role, size_t count)
{
    if (c->n_t >= NC_CASE_MAX_T) { /* a descriptor's bug, not an input's */
        fprintf(stderr, "op case: tensor %s past the %d a case holds\n", name, NC_CASE_MAX_T);
        abort();
    }
    nc_tensor *t = &c->t[c->n_t++];
    t->name = name;
    t->type = type;
    t->role = role;
    t->count = count;
    t->host = calloc(count ? count : 1, 4);
    t->atol = 1e-5;
    t->rtol = 1e-4;
    t->nmse = 1e-8;
    return t->host;
}

static void tol(nc_op_case *c, double atol, double rtol, double nmse)
{
    nc_tensor *t = &c->t[c->n_t - 1];
    t->atol = atol;
    t->rtol = rtol;
    t->nmse = nmse;
}

void nc_op_case_free(nc_op_case *c)
{
    for (int i = 0; i < c->n_t; i++)
        free(c->t[i].host);
    c->n_t = 0;
}

void nc_op_shape_str(const nc_op_case *c, char *buf, size_t n)
{
    const int *d = c->shape.d;
    snprintf(buf, n, "%s(%d,%d,%d,%d,%d,%d,%d) [%s]", c->op->name, d[0], d[1], d[2], d[3], d[4], d[5], d[6],
             c->op->shape_doc);
}

static double *to_double(const float *f, size_t n)
{
    double *d = malloc((n ? n : 1) * sizeof *d);
    for (size_t i = 0; i < n; i++)
        d[i] = f[i];
    return d;
}

/* ---- encoding ------------------------------------------------------------ */
static nc_status enc_setup_common(nc_op_case *c, const nc_shape *s, uint64_t seed, int bwd)
{
    nc_encode_params *p = &c->p.encode;
    *p = (nc_encode_params){s->d[0], s->d[1], s->d[2], s->d[3], s->d[4], (nc_enc_kind)s->d[5]};
    size_t ni = (size_t)p->n * p->dim, no = (size_t)p->n * nc_encode_out_dim(p);
    nc_fill_uniform(add(c, "x", NC_F32, NC_IN, ni), ni, seed, 0, -1.5f, 1.5f);
    if (p->kind == NC_ENC_SH && !bwd) { /* unit-length rounding (rsqrt, 2 ulp) times values up to 1.2 */
        add(c, "out", NC_F32, NC_OUT, no);
        tol(c, 1e-5, 1e-5, 1e-10);
        return NC_OK;
    }
    if (p->kind == NC_ENC_SH) { /* 16 terms of size up to 10 per unit dout, over |d| >= 0.02 or so */
        float *x = c->t[0].host;
        for (size_t i = 0; i < (size_t)p->n; i++) /* not at the origin: |d| >= 0.3 */
            if (fabsf(x[3 * i]) + fabsf(x[3 * i + 1]) + fabsf(x[3 * i + 2]) < 0.3f)
                x[3 * i + 2] += 0.5f;
        nc_fill_uniform(add(c, "dout", NC_F32, NC_IN, no), no, seed, 1, -1.0f, 1.0f);
        add(c, "din", NC_F32, NC_OUT, ni);
        tol(c, 2e-5, 1e-4, 1e-10);
        return NC_OK;
    }
    /* float32 rounding of the argument 2^l*pi*x (|x| < 1.5): half an ulp of
     * about 2^l * 4.7, i.e. 2.8e-7 * 2^l; without pi the argument is exact */
    double fwd_err = 2e-7, bwd_err = 0.0;
    for (int l = 0; l < p->n_freqs; l++) {
        double arg = p->use_pi ? 2.8e-7 * ldexp(1.0, l) : 0.0, f = ldexp(p->use_pi ? 3.2 : 1.0, l);
        if (arg + 2e-7 > fwd_err)
            fwd_err = arg + 2e-7;
        bwd_err += 2.0 * f * (arg + 2e-7);
    }
    double nmse = p->use_pi ? 1e-7 : 1e-10;
    if (!bwd) {
        add(c, "out", NC_F32, NC_OUT, no);
        tol(c, fwd_err, 1e-5, nmse);
    } else {
        nc_fill_uniform(add(c, "dout", NC_F32, NC_IN, no), no, seed, 1, -1.0f, 1.0f);
        add(c, "din", NC_F32, NC_OUT, ni);
        tol(c, bwd_err + 1e-5, 1e-5, nmse);
    }
    return NC_OK;
}
static nc_status enc_fwd_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    return enc_setup_common(c, s, seed, 0);
}
static nc_status enc_bwd_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    return enc_setup_common(c, s, seed, 1);
}
static nc_status enc_fwd_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    return be->encode_fwd(be, &c->p.encode, b[0], b[1]);
}
static nc_status enc_bwd_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    return be->encode_bwd(be, &c->p.encode, b[0], b[1], b[2]);
}
static double enc_flops(const nc_shape *s) { return (double)s->d[0] * s->d[1] * s->d[2] * 2 * 20; }
static double enc_bytes(const nc_shape *s)
{
    return 4.0 * s->d[0] * s->d[1] * (1 + s->d[3] + 2 * s->d[2]);
}

static const nc_op_desc op_encode_fwd = {
    "encode_fwd", "n, dim, n_freqs (SH: degree), include_input, use_pi, kind (0 freq, 1 SH)", 11,
    {{{1, 3, 10, 1, 0}}, {{7, 3, 4, 1, 0}}, {{93, 3, 10, 1, 0}}, {{93, 3, 10, 0, 1}},
     {{93, 2, 1, 1, 0}}, {{65536, 3, 10, 1, 0}}, {{65536, 3, 4, 1, 1}}, {{1, 3, 4, 0, 0, 1}},
     {{7, 3, 1, 0, 0, 1}}, {{93, 3, 2, 0, 0, 1}}, {{65536, 3, 4, 0, 0, 1}}},
    {{262144, 3, 10, 1, 0}}, enc_fwd_setup, enc_fwd_run, enc_flops, enc_bytes};
static const nc_op_desc op_encode_bwd = {
    "encode_bwd", "n, dim, n_freqs (SH: degree), include_input, use_pi, kind (0 freq, 1 SH)", 10,
    {{{1, 3, 10, 1, 0}}, {{7, 3, 4, 1, 0}}, {{93, 3, 10, 1, 0}}, {{93, 3, 10, 0, 1}},
     {{65536, 3, 10, 1, 0}}, {{65536, 3, 4, 1, 1}}, {{1, 3, 4, 0, 0, 1}}, {{7, 3, 1, 0, 0, 1}},
     {{93, 3, 2, 0, 0, 1}}, {{65536, 3, 4, 0, 0, 1}}},
    {{262144, 3, 10, 1, 0}}, enc_bwd_setup, enc_bwd_run, enc_flops, enc_bytes};

/* ---- linear ----------------------------------------------------------------- */
static void linear_inputs(nc_op_case *c, uint64_t seed, float **x1, float **x2, float **w, float **b)
{
    nc_linear_params *p = &c->p.linear;
    int K = p->k1 + p->k2;
    float wb = 1.0f / sqrtf((float)K);
    *x1 = add(c, "x1", NC_F32, NC_IN, (size_t)p->n * p->k1);
    nc_fill_uniform(*x1, (size_t)p->n * p->k1, seed, 0, -1.0f, 1.0f);
    *x2 = add(c, "x2", NC_F32, NC_IN, (size_t)p->n * p->k2);
    nc_fill_uniform(*x2, (size_t)p->n * p->k2, seed, 1, -1.0f, 1.0f);
    *w = add(c, "w", NC_F32, NC_IN, (size_t)p->out * K);
    nc_fill_uniform(*w, (size_t)p->out * K, seed, 2, -wb, wb);
    *b = add(c, "b", NC_F32, NC_IN, (size_t)p->out);
    nc_fill_uniform(*b, (size_t)p->out, seed, 3, -0.5f, 0.5f);
}

static nc_status lin_fwd_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    c->p.linear = (nc_linear_params){s->d[0], s->d[1], s->d[2], s->d[3], (nc_act)s->d[4]};
    float *x1, *x2, *w, *b;
    linear_inputs(c, seed, &x1, &x2, &w, &b);
    add(c, "y", NC_F32, NC_OUT, (size_t)s->d[0] * s->d[3]);
    tol(c, 1e-5, 1e-4, 1e-10);
    return NC_OK;
}

static nc_status lin_bwd_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    nc_linear_params *p = &c->p.linear;
    *p = (nc_linear_params){s->d[0], s->d[1], s->d[2], s->d[3], (nc_act)s->d[4]};
    int accum = s->d[5] & 1;
    int K = p->k1 + p->k2;
    size_t ny = (size_t)p->n * p->out;
    float *x1, *x2, *w, *b;
    linear_inputs(c, seed, &x1, &x2, &w, &b);
    /* y from the reference forward, so activation masks are consistent */
    double *dx1 = to_double(x1, (size_t)p->n * p->k1), *dx2 = to_double(x2, (size_t)p->n * p->k2);
    double *dw = to_double(w, (size_t)p->out * K), *db = to_double(b, (size_t)p->out);
    double *y = malloc((ny + 1) * sizeof *y);
    ref_linear_fwd(p, dx1, dx2, dw, db, y);
    float *yf = add(c, "y", NC_F32, NC_IN, ny);
    for (size_t i = 0; i < ny; i++)
        yf[i] = (float)y[i];
    free(dx1);
    free(dx2);
    free(dw);
    free(db);
    free(y);
    nc_fill_uniform(add(c, "dy", NC_F32, NC_IN, ny), ny, seed, 4, -1.0f, 1.0f);
    /* float sums of n products: absolute error grows with the batch */
    double big = 2e-7 * p->n + 1e-5;
    nc_role r = accum ? NC_INOUT : NC_OUT;
    add(c, "dz", NC_F32, (s->d[5] & 4) ? NC_IN : NC_OUT, ny);
    tol(c, 1e-6, 1e-5, 1e-10);
    nc_fill_uniform(add(c, "dx1", NC_F32, r, (size_t)p->n * p->k1), (size_t)p->n * p->k1, seed, 5, -1, 1);
    tol(c, 1e-5, 1e-4, 1e-9);
    nc_fill_uniform(add(c, "dx2", NC_F32, r, (size_t)p->n * p->k2), (size_t)p->n * p->k2, seed, 6, -1, 1);
    tol(c, 1e-5, 1e-4, 1e-9);
    nc_fill_uniform(add(c, "dw", NC_F32, r, (size_t)p->out * K), (size_t)p->out * K, seed, 7, -1, 1);
    tol(c, big, 1e-4, 1e-9);
    nc_fill_uniform(add(c, "db", NC_F32, r, (size_t)p->out), (size_t)p->out, seed, 8, -1, 1);
    tol(c, big, 1e-4, 1e-9);
    /* fused epilogue inputs: the producers' outputs (relu for x1, sigmoid for x2) */
    float *e1 = add(c, "ey1", NC_F32, NC_IN, (size_t)p->n * p->k1);
    for (size_t i = 0; i < (size_t)p->n * p->k1; i++)
        e1[i] = x1[i] < 0 ? 0.0f : x1[i];
    float *e2 = add(c, "ey2", NC_F32, NC_IN, (size_t)p->n * p->k2);
    for (size_t i = 0; i < (size_t)p->n * p->k2; i++)
        e2[i] = 1.0f / (1.0f + expf(-x2[i]));
    return NC_OK;
}

static nc_status lin_fwd_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    nc_linear_fwd_args a = {b[0], c->p.linear.k2 ? b[1] : NULL, b[2], b[3], b[4]};
    return be->linear_fwd(be, &c->p.linear, &a);
}

static nc_status lin_bwd_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    int acc = c->shape.d[5] & 1, epi = c->shape.d[5] & 2, dyz = c->shape.d[5] & 4;
    int k2 = c->p.linear.k2;
    /* tensors: x1 x2 w b y dy dz dx1 dx2 dw db ey1 ey2 */
    nc_linear_bwd_args a = {b[0], k2 ? b[1] : NULL, b[2], b[4], b[5], b[6], b[7],
                            k2 ? b[8] : NULL, b[9], b[10], acc, acc, acc, dyz ? 1 : 0,
                            {epi ? b[11] : NULL, epi && k2 ? b[12] : NULL},
                            {NC_ACT_RELU, NC_ACT_SIGMOID}};
    if (dyz)
        a.dz = NULL; /* dy is used as dz; nothing is written there */
    return be->linear_bwd(be, &c->p.linear, &a);
}

static double lin_flops(const nc_shape *s) { return 2.0 * s->d[0] * (s->d[1] + s->d[2]) * s->d[3]; }
static double lin_bwd_flops(const nc_shape *s) { return 2.0 * lin_flops(s); }
static double lin_bytes(const nc_shape *s)
{
    return 4.0 * ((double)s->d[0] * (s->d[1] + s->d[2] + s->d[3]) + (double)(s->d[1] + s->d[2]) * s->d[3]);
}

#define LIN_SHAPES                                                                              \
    {{{1, 3, 0, 1, NC_ACT_RELU, 0}}, {{7, 5, 0, 3, NC_ACT_NONE, 0}},                             \
     {{93, 63, 0, 256, NC_ACT_RELU, 0}}, {{93, 63, 256, 256, NC_ACT_RELU, 1}},                    \
     {{93, 256, 27, 128, NC_ACT_RELU, 0}}, {{7, 93, 0, 7, NC_ACT_SIGMOID, 1}},                    \
     {{93, 17, 0, 9, NC_ACT_SOFTPLUS, 2}}, {{93, 17, 0, 9, NC_ACT_EXP, 4}},                       \
     {{1000, 64, 0, 64, NC_ACT_RELU, 0}}, {{65536, 63, 0, 256, NC_ACT_RELU, 0}},                  \
     {{93, 63, 27, 37, NC_ACT_RELU, 3}}, {{7, 40, 24, 16, NC_ACT_SIGMOID, 6}}}

static const nc_op_desc op_linear_fwd = {
    "linear_fwd", "n, k1, k2, out, act, -", 12, LIN_SHAPES,
    {{65536, 256, 0, 256, NC_ACT_RELU, 0}}, lin_fwd_setup, lin_fwd_run, lin_flops, lin_bytes};
static const nc_op_desc op_linear_bwd = {
    "linear_bwd", "n, k1, k2, out, act, flags (1 accum, 2 fused dx epilogue, 4 dy is dz)", 12, LIN_SHAPES,
    {{65536, 256, 0, 256, NC_ACT_RELU, 0}}, lin_bwd_setup, lin_bwd_run, lin_bwd_flops, lin_bytes};

/* ---- rays ------------------------------------------------------------------- */
/* the 3x4 camera-to-world part of c: back axis, an up hint, position */
static void camera_pose(float *c, const double back[3], const double up0[3], const double pos[3])
{
    double right[3], up[3];
    nc_cross3(up0, back, right);
    nc_normalize3(right);
    nc_cross3(back, right, up);
    for (int i = 0; i < 3; i++) {
        c[4 + 4 * i + 0] = (float)right[i];
        c[4 + 4 * i + 1] = (float)up[i];
        c[4 + 4 * i + 2] = (float)back[i];
        c[4 + 4 * i + 3] = (float)pos[i];
    }
}

static void random_camera(float *c, int w, int h, uint64_t seed, uint32_t idx)
{
    float r[6];
    for (int i = 0; i < 6; i++)
        r[i] = nc_rng_uniform(seed, idx, (uint32_t)i, NC_RNG_TEST, 77);
    float f = 0.6f * (float)w + 0.8f * (float)w * r[0];
    c[0] = f;
    c[1] = f * (0.9f + 0.2f * r[1]);
    c[2] = 0.5f * (float)w + 2.0f * (r[2] - 0.5f);
    c[3] = 0.5f * (float)h + 2.0f * (r[3] - 0.5f);
    /* rotation: yaw then pitch; camera on a sphere of radius 4 looking at the origin */
    double th = 6.2831853 * r[4], ph = 1.4 * (r[5] - 0.5);
    double fwd[3] = {cos(ph) * cos(th), cos(ph) * sin(th), sin(ph)}; /* camera -> origin */
    double back[3] = {-fwd[0], -fwd[1], -fwd[2]};
    double up0[3] = {0, 0, 1}, pos[3] = {4.0 * back[0], 4.0 * back[1], 4.0 * back[2]};
    camera_pose(c, back, up0, pos);
}

/* a forward-facing camera (LLFF-like): near the origin, looking down -z
 * within 0.2 rad */
static void forward_camera(float *c, uint64_t seed, uint32_t idx)
{
    float r[5];
    for (int i = 0; i < 5; i++)
        r[i] = nc_rng_uniform(seed, idx, (uint32_t)i, NC_RNG_TEST, 78);
    double yaw = 0.4 * (r[0] - 0.5), pitch = 0.4 * (r[1] - 0.5);
    double back[3] = {sin(yaw) * cos(pitch), sin(pitch), cos(yaw) * cos(pitch)}, up0[3] = {0, 1, 0};
    double pos[3] = {r[2] - 0.5, r[3] - 0.5, r[4] - 0.5};
    camera_pose(c, back, up0, pos);
}

static nc_status rays_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    nc_rays_params *p = &c->p.rays;
    int ndc = s->d[5] < 0; /* -N: NDC rays with near plane N */
    *p = (nc_rays_params){s->d[0], s->d[2], s->d[3], s->d[4], (nc_pix_mode)s->d[1], 3, 7, seed,
                          2.0f, 6.0f, 0.5f, ndc ? 0.0f : (float)s->d[5] / 100.0f, ndc ? (float)-s->d[5] : 0.0f, 0, {0, 0, 0, 0}};
    if (s->d[6] & 4) { /* a window off the centre (the right half's middle third of rows): it overrides the crop */
        p->win[0] = p->img_w / 2, p->win[1] = p->img_h / 3;
        p->win[2] = p->img_w - p->img_w / 2, p->win[3] = p->img_h / 3 > 0 ? p->img_h / 3 : 1;
    }
    uint32_t total = (uint32_t)(p->n_cams * p->img_w * p->img_h);
    if (p->mode == NC_PIX_RANGE && (uint32_t)p->n_rays + p->first > total)
        p->first = 0;
    if (p->mode == NC_PIX_RANGE && (uint32_t)p->n_rays > total)
        return nc_set_error(NC_ERR_INVALID, "rays: more rays than pixels in range mode");
    float *cams = add(c, "cams", NC_F32, NC_IN, (size_t)p->n_cams * NC_CAM_FLOATS);
    for (int i = 0; i < p->n_cams; i++) {
        random_camera(cams + (size_t)i * NC_CAM_FLOATS, p->img_w, p->img_h, seed, (uint32_t)i);
        if (ndc)
            forward_camera(cams + (size_t)i * NC_CAM_FLOATS, seed, (uint32_t)i);
        /* lens distortion (d[6] & 3): 1 OPENCV-like (barrel, tangential), 2 the
         * full rational model, 3 SIMPLE_RADIAL pincushion */
        static const float dist[4][8] = {{0}, {-0.12f, 0.03f, 1e-3f, -6e-4f, 0, 0, 0, 0},
                                         {-0.25f, 0.06f, 8e-4f, 5e-4f, 0.01f, -0.12f, 0.03f, 0.002f},
                                         {0.08f, 0, 0, 0, 0, 0, 0, 0}};
        if (s->d[6] & 3) {
            float *k = cams + (size_t)i * NC_CAM_FLOATS;
            k[16] = 1.0f;
            memcpy(k + 17, dist[s->d[6] & 3], sizeof dist[0]);
        }
    }
    uint32_t *pix = add(c, "pix_in", NC_U32, NC_IN, (size_t)p->n_rays);
    for (int r = 0; r < p->n_rays; r++)
        pix[r] = nc_rng_u32(seed, (uint32_t)r, 1, NC_RNG_TEST, 5) % total;
    add(c, "origins", NC_F32, NC_OUT, 3 * (size_t)p->n_rays);
    tol(c, 1e-6, 1e-6, 1e-12);
    add(c, "dirs", NC_F32, NC_OUT, 3 * (size_t)p->n_rays);
    tol(c, 1e-6, 1e-5, 1e-12);
    add(c, "near", NC_F32, NC_OUT, (size_t)p->n_rays);
    add(c, "far", NC_F32, NC_OUT, (size_t)p->n_rays);
    add(c, "pix_out", NC_U32, NC_OUT, (size_t)p->n_rays);
    add(c, "viewdir", NC_F32, NC_OUT, 3 * (size_t)p->n_rays);
    tol(c, 1e-6, 1e-5, 1e-12);
    if (ndc) /* NDC divides by the shifted origin's z: a few ulps more */
        for (int k = 2; k <= 5; k++)
            c->t[k].atol = 1e-5, c->t[k].rtol = 1e-5;
    return NC_OK;
}
static nc_status rays_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    nc_rays_args a = {b[0], c->p.rays.mode == NC_PIX_LIST ? b[1] : NULL, b[2], b[3], b[4], b[5], b[6], b[7]};
    return be->rays(be, &c->p.rays, &a);
}
static double rays_flops(const nc_shape *s) { return 30.0 * s->d[0]; }
static double rays_bytes(const nc_shape *s) { return 4.0 * 10 * s->d[0]; }
static const nc_op_desc op_rays = {
    "rays", "n_rays, mode(0 list,1 range,2 random), n_cams, w, h, crop percent (random) or -N: NDC near N, "
    "distortion (0 none, 1 opencv, 2 full_opencv, 3 radial; +4: random pixels from a window)", 15,
    {{{1, 0, 1, 37, 29}}, {{7, 1, 2, 37, 29}}, {{93, 2, 3, 37, 29}}, {{93, 0, 5, 37, 29}},
     {{65536, 2, 100, 200, 200}}, {{65536, 1, 1, 256, 256}}, {{4096, 2, 7, 37, 29, 50}},
     {{93, 2, 4, 40, 30, -1}}, {{4096, 2, 8, 256, 192, -1}}, {{93, 1, 2, 37, 29, 0, 1}},
     {{65536, 1, 1, 256, 256, 0, 2}}, {{4096, 2, 7, 200, 150, 0, 3}}, {{4096, 2, 8, 256, 192, -1, 1}},
     {{4096, 2, 3, 37, 29, 0, 4}}, {{4096, 2, 5, 64, 48, 50, 5}}},
    {{65536, 2, 100, 200, 200}}, rays_setup, rays_run, rays_flops, rays_bytes};

/* ---- the rays' backward --------------------------------------------------------
 * The cameras of rays_setup (and forward-facing ones for NDC); d[1] bit 0:
 * view-direction gradients given, bit 1: cameras looking straight down an
 * axis (+-x, +-y, +-z in turn, the extreme of the rotation), bit 2: added
 * to g_cams (accum). */
static nc_status rays_bwd_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    nc_rays_params *p = &c->p.rays;
    int ndc = s->d[5] < 0;
    *p = (nc_rays_params){s->d[0], s->d[2], s->d[3], s->d[4], NC_PIX_LIST, 0, 7, seed,
                          2.0f, 6.0f, 0.5f, 0.0f, ndc ? (float)-s->d[5] : 0.0f, (s->d[1] & 4) != 0, {0, 0, 0, 0}};
    uint32_t total = (uint32_t)(p->n_cams * p->img_w * p->img_h);
    float *cams = add(c, "cams", NC_F32, NC_IN, (size_t)p->n_cams * NC_CAM_FLOATS);
    for (int i = 0; i < p->n_cams; i++) {
        float *k = cams + (size_t)i * NC_CAM_FLOATS;
        random_camera(k, p->img_w, p->img_h, seed, (uint32_t)i);
        if (ndc)
            forward_camera(k, seed, (uint32_t)i);
        if (s->d[1] & 2) { /* down an axis: back = -(axis), up hint not parallel */
            double back[3] = {0, 0, 0}, up0[3] = {0, 0, 0}, pos[3];
            back[(i % 6) / 2] = i % 2 ? -1.0 : 1.0;
            up0[((i % 6) / 2 + 1) % 3] = 1.0;
            for (int j = 0; j < 3; j++)
                pos[j] = ndc ? 0.1 * j : 4.0 * back[j];
            if (ndc) /* forward-facing: down -z only */
                back[0] = back[1] = 0, back[2] = 1, up0[0] = up0[2] = 0, up0[1] = 1;
            camera_pose(k, back, up0, pos);
        }
        static const float dist[4][8] = {{0}, {-0.12f, 0.03f, 1e-3f, -6e-4f, 0, 0, 0, 0},
                                         {-0.25f, 0.06f, 8e-4f, 5e-4f, 0.01f, -0.12f, 0.03f, 0.002f},
                                         {0.08f, 0, 0, 0, 0, 0, 0, 0}};
        if (s->d[6] > 0 && s->d[6] < 4) {
            k[16] = 1.0f;
            memcpy(k + 17, dist[s->d[6]], sizeof dist[0]);
        }
    }
    uint32_t *pix = add(c, "pix", NC_U32, NC_IN, (size_t)p->n_rays);
    for (int r = 0; r < p->n_rays; r++)
        pix[r] = nc_rng_u32(seed, (uint32_t)r, 1, NC_RNG_TEST, 5) % total;
    float *g = add(c, "g_origins", NC_F32, NC_IN, 3 * (size_t)p->n_rays);
    nc_fill_uniform(g, 3 * (size_t)p->n_rays, seed, 11, -1.0f, 1.0f);
    g = add(c, "g_dirs", NC_F32, NC_IN, 3 * (size_t)p->n_rays);
    nc_fill_uniform(g, 3 * (size_t)p->n_rays, seed, 12, -1.0f, 1.0f);
    if (s->d[1] & 1) {
        g = add(c, "g_viewdir", NC_F32, NC_IN, 3 * (size_t)p->n_rays);
        nc_fill_uniform(g, 3 * (size_t)p->n_rays, seed, 13, -1.0f, 1.0f);
    }
    /* per camera a float sum of its rays' parts, against a double sum of
     * central differences: the sums' rounding grows with the rays a camera
     * has, the differences' error is about 1e-9 */
    float *gc = add(c, "g_cams", NC_F32, p->accum ? NC_INOUT : NC_OUT, (size_t)p->n_cams * NC_CAM_FLOATS);
    if (p->accum)
        nc_fill_uniform(gc, (size_t)p->n_cams * NC_CAM_FLOATS, seed, 14, -1.0f, 1.0f);
    tol(c, 2e-6 * sqrt((double)p->n_rays / p->n_cams + 1), 2e-4, 1e-8);
    return NC_OK;
}
static nc_status rays_bwd_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    int v = c->t[4].name[2] == 'v'; /* g_viewdir given */
    nc_rays_bwd_args a = {b[0], b[1], b[2], b[3], v ? b[4] : NULL, b[v ? 5 : 4]};
    return be->rays_bwd(be, &c->p.rays, &a);
}
static double rays_bwd_flops(const nc_shape *s) { return 120.0 * s->d[0] + 16.0 * s->d[0] * s->d[2]; }
static double rays_bwd_bytes(const nc_shape *s) { return 4.0 * (10 + 16) * s->d[0]; }
static const nc_op_desc op_rays_bwd = {
    "rays_bwd", "n_rays, flags (1 viewdir grads, 2 axis-aligned cameras, 4 accum), n_cams, w, h, -N: NDC near N, "
    "distortion (0 none, 1 opencv, 2 full_opencv, 3 radial)", 12,
    {{{1, 0, 1, 37, 29}}, {{7, 1, 2, 37, 29}}, {{93, 3, 6, 37, 29}}, {{4096, 1, 7, 200, 150}},
     {{93, 1, 4, 40, 30, -1}}, {{4096, 3, 8, 256, 192, -1}}, {{93, 1, 2, 37, 29, 0, 1}},
     {{4096, 1, 7, 200, 150, 0, 2}}, {{4096, 0, 5, 200, 150, 0, 3}}, {{4096, 1, 8, 256, 192, -1, 1}},
     {{4096, 7, 6, 256, 192, 0, 2}}, {{65536, 5, 3, 200, 200}}},
    {{65536, 1, 100, 200, 200}}, rays_bwd_setup, rays_bwd_run, rays_bwd_flops, rays_bwd_bytes};

/* ---- camera corrections ----------------------------------------------------------
 * d[0] cameras, d[1] shared focal, d[2] 0: small random corrections (what
 * training makes), 1: the extremes in turn per camera (w exactly 0, 1e-5,
 * 0.45 and 0.55 about a series' switch, 3.1 near pi, tau 0; cameras down
 * an axis every other one); d[3] the L2 in hundredths; d[4] the focal's
 * rate in hundredths (0: 1, -1: 0, the focal frozen); d[5] the dolly's rate
 * in hundredths (0: none; every camera's u random then, only camera 0's
 * counting, and without a shared focal none), about a random pivot. */
static nc_status cam_correct_setup(nc_op_case *c, const nc_shape *s, uint64_t seed, int bwd)
{
    nc_cam_correct_params *p = &c->p.cam_correct;
    float k = s->d[4] == 0 ? 1.0f : s->d[4] < 0 ? 0.0f : 0.01f * (float)s->d[4];
    *p = (nc_cam_correct_params){s->d[0], s->d[1], 0.01f * (float)s->d[3], k, 0.01f * (float)s->d[5], {0, 0, 0}};
    nc_fill_uniform(p->pivot, 3, seed, 23, -1.0f, 1.0f);
    float *base = add(c, "base", NC_F32, NC_IN, (size_t)p->n_cams * NC_CAM_FLOATS);
    float *corr = add(c, "corr", NC_F32, NC_IN, (size_t)p->n_cams * NC_CORR_FLOATS);
    nc_fill_uniform(corr, (size_t)p->n_cams * NC_CORR_FLOATS, seed, 21, -1.0f, 1.0f);
    for (int i = 0; i < p->n_cams; i++) {
        float *b = base + (size_t)i * NC_CAM_FLOATS, *w = corr + (size_t)i * NC_CORR_FLOATS;
        random_camera(b, 200, 150, seed, (uint32_t)i);
        b[16] = 1.0f, b[17] = -0.1f; /* a distortion, carried as it is */
        for (int k = 0; k < 3; k++)
            w[k] *= 0.05f, w[3 + k] *= 0.1f;
        w[6] *= 0.1f;
        w[7] = s->d[5] ? 0.1f * w[7] : 0.0f;
        if (s->d[2]) {
            static const float mag[6] = {0.0f, 1e-5f, 0.45f, 0.55f, 3.1f, 0.01f};
            float n = sqrtf(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
            for (int k = 0; k < 3; k++)
                w[k] = n > 0 ? w[k] / n * mag[i % 6] : 0.0f;
            if (i % 6 == 0)
                w[3] = w[4] = w[5] = 0.0f;
            if (i % 2) {
                double back[3] = {0, 0, 0}, up0[3] = {0, 0, 0}, pos[3] = {0, 0, 0};
                back[(i / 2) % 3] = 1.0, up0[((i / 2) % 3 + 1) % 3] = 1.0;
                camera_pose(b, back, up0, pos);
            }
        }
    }
    if (!bwd) {
        add(c, "cams", NC_F32, NC_OUT, (size_t)p->n_cams * NC_CAM_FLOATS);
        tol(c, 1e-6, 2e-6, 1e-12);
        return NC_OK;
    }
    float *g = add(c, "g_cams", NC_F32, NC_IN, (size_t)p->n_cams * NC_CAM_FLOATS);
    nc_fill_uniform(g, (size_t)p->n_cams * NC_CAM_FLOATS, seed, 22, -1.0f, 1.0f);
    add(c, "g_corr", NC_F32, NC_OUT, (size_t)p->n_cams * NC_CORR_FLOATS);
    tol(c, 3e-6, 1e-5, 1e-11);
    return NC_OK;
}
static nc_status cam_correct_fwd_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    return cam_correct_setup(c, s, seed, 0);
}
static nc_status cam_correct_bwd_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    return cam_correct_setup(c, s, seed, 1);
}
static nc_status cam_correct_fwd_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    nc_cam_correct_fwd_args a = {b[0], b[1], b[2]};
    return be->cam_correct_fwd(be, &c->p.cam_correct, &a);
}
static nc_status cam_correct_bwd_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    nc_cam_correct_bwd_args a = {b[0], b[1], b[2], b[3]};
    return be->cam_correct_bwd(be, &c->p.cam_correct, &a);
}
static double cam_correct_flops(const nc_shape *s) { return 150.0 * s->d[0]; }
static double cam_correct_bytes(const nc_shape *s) { return 4.0 * (2 * NC_CAM_FLOATS + NC_CORR_FLOATS) * s->d[0]; }
#define CAM_CORRECT_SHAPES                                                                                       \
    {{{1, 0, 0}}, {{1, 1, 1}}, {{12, 0, 1}}, {{12, 1, 1, 3}}, {{97, 1, 0, 1}}, {{1000, 0, 0, 2}},                   \
     {{12, 1, 1, 3, 10}}, {{97, 1, 0, 1, -1}}, {{1000, 0, 0, 2, 3}}, {{12, 1, 1, 3, 10, 50}},                     \
     {{97, 1, 0, 1, 0, 100}}, {{1, 1, 0, 0, -1, 100}}, {{12, 0, 0, 0, 0, 100}}}
static const nc_op_desc op_cam_correct_fwd = {
    "cam_correct_fwd", "n cameras, shared focal, extremes, L2 x 100, focal rate x 100, dolly rate x 100", 13,
    CAM_CORRECT_SHAPES,
    {{10000, 1, 0}}, cam_correct_fwd_setup, cam_correct_fwd_run, cam_correct_flops, cam_correct_bytes};
static const nc_op_desc op_cam_correct_bwd = {
    "cam_correct_bwd", "n cameras, shared focal, extremes, L2 x 100, focal rate x 100, dolly rate x 100", 13,
    CAM_CORRECT_SHAPES,
    {{10000, 1, 0}}, cam_correct_bwd_setup, cam_correct_bwd_run, cam_correct_flops, cam_correct_bytes};

/* ---- stratified sampling ------------------------------------------------------ */
/* near in [1, 3), far near + [1, 5); unbounded: near in [0.05, 0.5), far
 * 100 .. 1e4 (log-uniform), so the ray crosses t = 1 */
static void near_far_range(nc_op_case *c, int n, uint64_t seed, int unbounded)
{
    float *nr = add(c, "near", NC_F32, NC_IN, (size_t)n);
    float *fr = add(c, "far", NC_F32, NC_IN, (size_t)n);
    nc_fill_uniform(nr, (size_t)n, seed, 10, unbounded ? 0.05f : 1.0f, unbounded ? 0.5f : 3.0f);
    nc_fill_uniform(fr, (size_t)n, seed, 11, 1.0f, 5.0f);
    for (int i = 0; i < n; i++)
        fr[i] = unbounded ? powf(10.0f, 2.0f + 0.5f * (fr[i] - 1.0f)) : fr[i] + nr[i];
}


static nc_status sample_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    nc_sample_params *p = &c->p.sample;
    *p = (nc_sample_params){s->d[0], s->d[1], s->d[2], s->d[3], seed, 11, 1e10f};
    size_t S = (size_t)p->n_rays * p->n_samples;
    near_far_range(c, p->n_rays, seed, s->d[3] == 2);
    add(c, "t", NC_F32, NC_OUT, S);
    tol(c, 2e-6, 2e-6, 1e-12);
    add(c, "delta", NC_F32, NC_OUT, S);
    tol(c, 4e-6, 1e-5, 1e-10);
    add(c, "ray_start", NC_I32, NC_OUT, (size_t)p->n_rays);
    add(c, "ray_count", NC_I32, NC_OUT, (size_t)p->n_rays);
    return NC_OK;
}
static nc_status sample_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    nc_sample_args a = {b[0], b[1], b[2], b[3], b[4], b[5]};
    return be->sample(be, &c->p.sample, &a);
}
static double sample_flops(const nc_shape *s) { return 20.0 * s->d[0] * s->d[1]; }
static double sample_bytes(const nc_shape *s) { return 8.0 * s->d[0] * s->d[1]; }
static const nc_op_desc op_sample = {
    "sample", "n_rays, n_samples, deterministic, lindisp (2: mip-NeRF 360, near < 1 < far)", 9,
    {{{1, 1, 0, 0}}, {{7, 64, 0, 0}}, {{93, 7, 1, 0}}, {{93, 64, 0, 1}}, {{93, 193, 1, 1}},
     {{65536, 256, 0, 0}}, {{7, 5, 1, 2}}, {{93, 64, 0, 2}}, {{4096, 128, 0, 2}}},
    {{65536, 64, 0, 0}}, sample_setup, sample_run, sample_flops, sample_bytes};

/* ---- packed layouts (points, compositing) ---------------------------------- */
/* counts in [0, max] when variable (some rays empty), else max; consecutive starts */
static size_t packed_layout(nc_op_case *c, int n, int max, int variable, uint64_t seed)
{
    int32_t *st = add(c, "ray_start", NC_I32, NC_IN, (size_t)n);
    int32_t *ct = add(c, "ray_count", NC_I32, NC_IN, (size_t)n);
    size_t total = 0;
    for (int r = 0; r < n; r++) {
        ct[r] = variable ? (int32_t)(nc_rng_u32(seed, (uint32_t)r, 0, NC_RNG_TEST, 20) % (uint32_t)(max + 1)) : max;
        st[r] = (int32_t)total;
        total += (size_t)ct[r];
    }
    return total;
}

static nc_status points_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    c->p.points.n_rays = s->d[0];
    int n = s->d[0];
    float *o = add(c, "origins", NC_F32, NC_IN, 3 * (size_t)n);
    nc_fill_uniform(o, 3 * (size_t)n, seed, 0, -1.0f, 1.0f);
    float *d = add(c, "dirs", NC_F32, NC_IN, 3 * (size_t)n);
    nc_fill_uniform(d, 3 * (size_t)n, seed, 1, 0.2f, 1.0f);
    size_t S = packed_layout(c, n, s->d[1], 1, seed);
    nc_fill_uniform(add(c, "t", NC_F32, NC_IN, S), S, seed, 2, 2.0f, 6.0f);
    add(c, "xyz", NC_F32, NC_OUT, 3 * S);
    tol(c, 2e-6, 2e-6, 1e-12);
    add(c, "viewdir", NC_F32, NC_OUT, 3 * S);
    tol(c, 1e-6, 1e-6, 1e-12);
    if (s->d[2]) /* per-ray view directions given (NDC rays) */
        nc_fill_uniform(add(c, "ray_viewdir", NC_F32, NC_IN, 3 * (size_t)n), 3 * (size_t)n, seed, 3, -1.0f, 1.0f);
    return NC_OK;
}
static nc_status points_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    nc_points_args a = {b[0], b[1], b[2], b[3], b[4], b[5], b[6], c->n_t > 7 ? b[7] : NULL};
    return be->points(be, &c->p.points, &a);
}
static double points_flops(const nc_shape *s) { return 6.0 * s->d[0] * s->d[1] / 2; }
static double points_bytes(const nc_shape *s) { return 28.0 * s->d[0] * s->d[1] / 2; }
static const nc_op_desc op_points = {
    "points", "n_rays, max samples per ray (counts vary in [0, max]), per-ray viewdirs", 5,
    {{{1, 1}}, {{7, 64}}, {{93, 7}}, {{65536, 256}}, {{93, 7, 1}}},
    {{65536, 128}}, points_setup, points_run, points_flops, points_bytes};

/* d[2] per-ray view directions given (their gradient then goes to
 * g_ray_viewdir), d[3] view-direction gradients given, d[4] accumulate */
static nc_status points_bwd_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    c->p.points_bwd = (nc_points_bwd_params){s->d[0], s->d[4]};
    int n = s->d[0];
    float *d = add(c, "dirs", NC_F32, NC_IN, 3 * (size_t)n);
    nc_fill_uniform(d, 3 * (size_t)n, seed, 1, 0.2f, 1.0f);
    size_t S = packed_layout(c, n, s->d[1], 1, seed);
    nc_fill_uniform(add(c, "t", NC_F32, NC_IN, S), S, seed, 2, 2.0f, 6.0f);
    nc_fill_uniform(add(c, "g_xyz", NC_F32, NC_IN, 3 * S), 3 * S, seed, 5, -1.0f, 1.0f);
    float *gv = add(c, "g_viewdir", NC_F32, NC_IN, 3 * S);
    if (s->d[3])
        nc_fill_uniform(gv, 3 * S, seed, 6, -1.0f, 1.0f);
    nc_fill_uniform(add(c, "ray_viewdir", NC_F32, NC_IN, 3 * (size_t)n), 3 * (size_t)n, seed, 3, -1.0f, 1.0f);
    /* sums of up to max samples' parts (t up to 6) */
    double a = 1e-6 * (1 + 6.0 * s->d[1]);
    nc_fill_uniform(add(c, "g_origins", NC_F32, NC_INOUT, 3 * (size_t)n), 3 * (size_t)n, seed, 7, -1.0f, 1.0f);
    tol(c, a, 1e-5, 1e-12);
    nc_fill_uniform(add(c, "g_dirs", NC_F32, NC_INOUT, 3 * (size_t)n), 3 * (size_t)n, seed, 8, -1.0f, 1.0f);
    tol(c, a, 1e-5, 1e-12);
    nc_fill_uniform(add(c, "g_ray_viewdir", NC_F32, NC_INOUT, 3 * (size_t)n), 3 * (size_t)n, seed, 9, -1.0f, 1.0f);
    tol(c, a, 1e-5, 1e-12);
    return NC_OK;
}
static nc_status points_bwd_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    const nc_shape *s = &c->shape;
    nc_points_bwd_args a = {b[0], b[1], b[2], b[3], b[4], s->d[3] ? b[5] : NULL, s->d[2] ? b[6] : NULL,
                            b[7], b[8], s->d[2] ? b[9] : NULL};
    return be->points_bwd(be, &c->p.points_bwd, &a);
}
static const nc_op_desc op_points_bwd = {
    "points_bwd", "n_rays, max samples per ray (counts vary in [0, max]), per-ray viewdirs, viewdir grads, accum", 7,
    {{{1, 1}}, {{7, 64, 0, 1}}, {{93, 7, 1, 1}}, {{93, 7, 0, 1, 1}}, {{4096, 48, 1, 1, 1}}, {{65536, 256, 0, 1}},
     {{1000, 32}}},
    {{65536, 128, 0, 1}}, points_bwd_setup, points_bwd_run, points_flops, points_bytes};

/* compositing inputs: tensors ray_start ray_count sigma rgb delta t bg */
static size_t composite_inputs(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    nc_composite_params *p = &c->p.composite;
    int n = s->d[0], max = s->d[1];
    *p = (nc_composite_params){n, {1.0f, 0.5f, 0.25f}, s->d[3] ? 1e-4f : 0.0f, 0};
    size_t S = packed_layout(c, n, max, s->d[2], seed);
    float *sg = add(c, "sigma", NC_F32, NC_IN, S);
    nc_fill_uniform(sg, S, seed, 1, -5.0f, 30.0f);
    for (size_t i = 0; i < S; i++)
        if (sg[i] < 0.0f)
            sg[i] = 0.0f; /* about one in seven samples is empty */
    nc_fill_uniform(add(c, "rgb", NC_F32, NC_IN, 3 * S), 3 * S, seed, 2, 0.0f, 1.0f);
    float *dl = add(c, "delta", NC_F32, NC_IN, S);
    nc_fill_uniform(dl, S, seed, 3, 0.5f, 1.5f);
    for (size_t i = 0; i < S; i++)
        dl[i] *= 4.0f / (float)max;
    nc_fill_uniform(add(c, "t", NC_F32, NC_IN, S), S, seed, 4, 2.0f, 6.0f);
    nc_fill_uniform(add(c, "bg", NC_F32, NC_IN, 3 * (size_t)n), 3 * (size_t)n, seed, 5, 0.0f, 1.0f);
    return S;
}

static nc_status comp_fwd_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    size_t S = composite_inputs(c, s, seed);
    size_t n = (size_t)s->d[0];
    add(c, "out_rgb", NC_F32, NC_OUT, 3 * n);
    tol(c, 1e-5, 1e-4, 1e-10);
    add(c, "out_acc", NC_F32, NC_OUT, n);
    tol(c, 1e-5, 1e-4, 1e-10);
    add(c, "out_depth", NC_F32, NC_OUT, n);
    tol(c, 1e-4, 1e-4, 1e-10);
    add(c, "weights", NC_F32, NC_OUT, S);
    tol(c, 1e-5, 1e-4, 1e-10);
    add(c, "ray_live", NC_I32, NC_OUT, n);
    if (s->d[5] > 0) { /* in two rounds: each ray's first d5 samples, then the rest (rays dead or not) */
        const int32_t *st = c->t[0].host, *ct = c->t[1].host;
        int32_t *c1 = add(c, "count1", NC_I32, NC_IN, n);
        int32_t *s2 = add(c, "start2", NC_I32, NC_IN, n), *c2 = add(c, "count2", NC_I32, NC_IN, n);
        for (size_t r = 0; r < n; r++) {
            int k = ct[r] < s->d[5] ? ct[r] : s->d[5];
            c1[r] = k;
            s2[r] = st[r] + k;
            c2[r] = ct[r] - k;
        }
        add(c, "state", NC_F32, NC_OUT, 8 * n);
        tol(c, 1e-4, 1e-4, 1e-10);
    }
    return NC_OK;
}
static nc_status comp_fwd_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    nc_composite_fwd_args a = {b[0], b[1], b[2], b[3], b[4], b[5], c->shape.d[4] ? b[6] : NULL,
                               b[7], b[8], b[9], b[10], b[11], NULL};
    if (c->shape.d[5] <= 0)
        return be->composite_fwd(be, &c->p.composite, &a);
    nc_composite_params p = c->p.composite;
    a.state = b[15];
    for (int round = 0; round < 2; round++) { /* round 0: ray_start, count1; round 1: start2, count2 */
        a.ray_start = round ? b[13] : b[0];
        a.ray_count = b[12 + 2 * round];
        p.resume = round;
        NC_CHECK(be->composite_fwd(be, &p, &a));
    }
    return NC_OK;
}
static nc_status comp_bwd_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    size_t S = composite_inputs(c, s, seed);
    size_t n = (size_t)s->d[0];
    nc_fill_uniform(add(c, "g_rgb", NC_F32, NC_IN, 3 * n), 3 * n, seed, 6, -1.0f, 1.0f);
    nc_fill_uniform(add(c, "g_acc", NC_F32, NC_IN, n), n, seed, 7, -1.0f, 1.0f);
    nc_fill_uniform(add(c, "g_depth", NC_F32, NC_IN, n), n, seed, 8, -1.0f, 1.0f);
    add(c, "d_sigma", NC_F32, NC_OUT, S);
    tol(c, 2e-5 * 4.0 / s->d[1] * 10, 2e-4, 1e-9);
    add(c, "d_rgb", NC_F32, NC_OUT, 3 * S);
    tol(c, 1e-5, 1e-4, 1e-10);
    return NC_OK;
}
static nc_status comp_bwd_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    nc_composite_bwd_args a = {b[0], b[1], b[2], b[3], b[4], b[5], c->shape.d[4] ? b[6] : NULL,
                               b[7], c->shape.d[5] ? NULL : b[8], c->shape.d[5] ? NULL : b[9],
                               b[10], b[11]};
    return be->composite_bwd(be, &c->p.composite, &a);
}
static double comp_flops(const nc_shape *s) { return 20.0 * s->d[0] * s->d[1]; }
static double comp_bytes(const nc_shape *s) { return 24.0 * s->d[0] * s->d[1]; }

#define COMP_SHAPES                                                                           \
    {{{1, 1, 0, 0, 0, 0}}, {{7, 64, 1, 0, 1, 0}}, {{93, 7, 0, 1, 0, 1}}, {{93, 64, 1, 1, 1, 0}}, \
     {{93, 192, 0, 1, 0, 0}}, {{5, 1024, 0, 0, 1, 0}}, {{65536, 256, 0, 0, 0, 0}}}
static const nc_op_desc op_composite_fwd = {
    "composite_fwd", "n_rays, max samples, variable counts, early stop, bg buffer, in two rounds split after "
    "this many samples (0: one)", 10,
    {{{1, 1, 0, 0, 0, 0}}, {{7, 64, 1, 0, 1, 0}}, {{93, 7, 0, 1, 0, 0}}, {{93, 64, 1, 1, 1, 0}},
     {{93, 192, 0, 1, 0, 0}}, {{5, 1024, 0, 0, 1, 0}}, {{65536, 256, 0, 0, 0, 0}}, {{93, 64, 1, 1, 1, 9}},
     {{1000, 192, 1, 1, 0, 24}}, {{7, 64, 1, 0, 0, 1}}}, {{65536, 192, 0, 0, 0, 0}}, comp_fwd_setup, comp_fwd_run, comp_flops, comp_bytes};
static const nc_op_desc op_composite_bwd = {
    "composite_bwd", "n_rays, max samples, variable counts, early stop, bg buffer, no acc/depth grads", 7,
    COMP_SHAPES, {{65536, 192, 0, 0, 0, 0}}, comp_bwd_setup, comp_bwd_run, comp_flops, comp_bytes};

/* ---- row gather: rows as the trainer makes them (each ray's live prefix
 * of a packed layout with variable counts), or any rows (repeats, any
 * order); dst prefilled (rows past n_rows must stay) ---- */
static nc_status gather_rows_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    int n = s->d[0], max = s->d[1], W = s->d[2];
    size_t S = 0, L = 0;
    int32_t *rows = calloc((size_t)n * max + 1, 4);
    for (int r = 0; r < n; r++) {
        uint32_t cnt = nc_rng_u32(seed, (uint32_t)r, 0, NC_RNG_TEST, 21) % (uint32_t)(max + 1);
        uint32_t live = nc_rng_u32(seed, (uint32_t)r, 1, NC_RNG_TEST, 21) % (cnt + 1);
        for (uint32_t i = 0; i < live; i++)
            rows[L++] = (int32_t)(S + i);
        S += cnt;
    }
    if (s->d[3] && S > 0) /* any rows */
        for (size_t i = 0; i < L; i++)
            rows[i] = (int32_t)(nc_rng_u32(seed, (uint32_t)i, 2, NC_RNG_TEST, 21) % (uint32_t)S);
    c->p.gather_rows = (nc_gather_rows_params){(int)L, W};
    memcpy(add(c, "rows", NC_I32, NC_IN, L), rows, 4 * L);
    free(rows);
    nc_fill_uniform(add(c, "src", NC_F32, NC_IN, S * W), S * W, seed, 1, -1.0f, 1.0f);
    nc_fill_uniform(add(c, "dst", NC_F32, NC_INOUT, (L + 3) * W), (L + 3) * W, seed, 2, 5.0f, 6.0f);
    tol(c, 0, 0, 0); /* a copy: exact */
    return NC_OK;
}
static nc_status gather_rows_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    nc_gather_rows_args a = {b[0], b[1], b[2]};
    return be->gather_rows(be, &c->p.gather_rows, &a);
}
static double gather_rows_flops(const nc_shape *s) { (void)s; return 0.0; }
static double gather_rows_bytes(const nc_shape *s) { return 4.0 * s->d[0] * s->d[1] * s->d[2]; }
static const nc_op_desc op_gather_rows = {
    "gather_rows", "n_rays, max samples (the rows: live prefixes of counts in [0, max]), width, any rows", 6,
    {{{1, 1, 1, 0}}, {{7, 64, 3, 0}}, {{93, 7, 64, 1}}, {{93, 128, 16, 0}}, {{1024, 128, 1, 0}}, {{5, 1024, 32, 1}}},
    {{1024, 48, 64, 0}}, gather_rows_setup, gather_rows_run, gather_rows_flops, gather_rows_bytes};

/* ---- resampling ----------------------------------------------------------------- */
static nc_status resample_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    nc_resample_params *p = &c->p.resample;
    *p = (nc_resample_params){s->d[0], s->d[1], s->d[2], s->d[3], s->d[4], seed, 3, 1e10f};
    int n = p->n_rays, Nc = p->n_coarse, Nf = p->n_fine;
    size_t No = (size_t)(p->merge ? Nc + Nf : Nf);
    float *tc = add(c, "t_coarse", NC_F32, NC_IN, (size_t)n * Nc);
    for (int r = 0; r < n; r++)
        for (int i = 0; i < Nc; i++)
            tc[(size_t)r * Nc + i] =
                2.0f + 4.0f * ((float)i + nc_rng_uniform(seed, (uint32_t)r, (uint32_t)i, NC_RNG_TEST, 30)) / (float)Nc;
    float *w = add(c, "w_coarse", NC_F32, NC_IN, (size_t)n * Nc);
    nc_fill_uniform(w, (size_t)n * Nc, seed, 31, 0.0f, 1.0f);
    for (size_t i = 0; i < (size_t)n * Nc; i++)
        w[i] = w[i] * w[i] * w[i] * w[i] * 0.2f; /* peaky, like real weights */
    float *u = add(c, "u", NC_F32, NC_IN, (size_t)n * Nf);
    for (int r = 0; r < n; r++)
        for (int j = 0; j < Nf; j++)
            u[(size_t)r * Nf + j] =
                ((float)j + nc_rng_uniform(seed, (uint32_t)r, (uint32_t)j, NC_RNG_TEST, 32)) / (float)Nf;
    /* inverting a float CDF: in a bin of pdf q the position carries an error of
     * about eps / q of the bin width, so the per-element bound is loose where q
     * is tiny and the NMSE bound carries the weight */
    add(c, "t_out", NC_F32, NC_OUT, (size_t)n * No);
    tol(c, 1e-2, 1e-5, 1e-11);
    add(c, "delta_out", NC_F32, NC_OUT, (size_t)n * No);
    tol(c, 2e-2, 1e-5, 1e-8);
    return NC_OK;
}
static nc_status resample_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    nc_resample_args a = {b[0], b[1], c->shape.d[5] ? b[2] : NULL, b[3], b[4]};
    return be->resample(be, &c->p.resample, &a);
}
static double resample_flops(const nc_shape *s) { return 10.0 * s->d[0] * (s->d[1] + s->d[2]); }
static double resample_bytes(const nc_shape *s) { return 4.0 * s->d[0] * (4 * s->d[1] + 2 * s->d[2]); }
static const nc_op_desc op_resample = {
    "resample", "n_rays, n_coarse, n_fine, deterministic, merge, u buffer", 7,
    {{{1, 3, 1, 0, 1, 0}}, {{7, 64, 128, 0, 1, 0}}, {{93, 7, 93, 1, 1, 0}}, {{93, 64, 128, 0, 0, 0}},
     {{93, 64, 128, 0, 1, 1}}, {{4, 256, 1024, 0, 1, 0}}, {{65536, 64, 128, 0, 1, 0}}},
    {{16384, 64, 128, 0, 1, 0}}, resample_setup, resample_run, resample_flops, resample_bytes};

/* ---- target colours ------------------------------------------------------------ */
static nc_status gather_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    c->p.gather = (nc_gather_params){s->d[0], s->d[1], s->d[2], {1.0f, 1.0f, 1.0f}, seed, 9};
    size_t npix = (size_t)s->d[3], R = (size_t)s->d[0];
    nc_fill_uniform(add(c, "images", NC_F32, NC_IN, npix * s->d[1]), npix * s->d[1], seed, 0, 0.0f, 1.0f);
    uint32_t *pix = add(c, "pix", NC_U32, NC_IN, R);
    for (size_t r = 0; r < R; r++)
        pix[r] = nc_rng_u32(seed, (uint32_t)r, 2, NC_RNG_TEST, 3) % (uint32_t)npix;
    add(c, "target", NC_F32, NC_OUT, 3 * R);
    tol(c, 1e-7, 1e-6, 1e-14);
    add(c, "bg_out", NC_F32, NC_OUT, 3 * R);
    tol(c, 0, 0, 0);
    return NC_OK;
}
static nc_status gather_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    nc_gather_args a = {b[0], b[1], b[2], b[3]};
    return be->gather(be, &c->p.gather, &a);
}
static double gather_flops(const nc_shape *s) { return 9.0 * s->d[0]; }
static double gather_bytes(const nc_shape *s) { return 4.0 * s->d[0] * (1 + s->d[1] + 6); }
static const nc_op_desc op_gather = {
    "gather", "n_rays, channels, random bg, pixels", 5,
    {{{1, 3, 0, 10}}, {{7, 4, 1, 100}}, {{93, 4, 0, 1000}}, {{93, 3, 1, 17}}, {{65536, 4, 1, 4000000}}},
    {{4096, 4, 1, 4000000}}, gather_setup, gather_run, gather_flops, gather_bytes};

/* ---- loss and optimizer ----------------------------------------------------- */
static nc_status mse_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    c->p.mse = (nc_mse_params){s->d[0], s->d[1], 1.0f};
    size_t n = (size_t)s->d[0];
    nc_fill_uniform(add(c, "pred", NC_F32, NC_IN, n), n, seed, 0, 0.0f, 1.0f);
    nc_fill_uniform(add(c, "target", NC_F32, NC_IN, n), n, seed, 1, 0.0f, 1.0f);
    add(c, "loss", NC_F32, NC_OUT, 1);
    tol(c, 0.0, 2e-6, 1e-12);
    nc_fill_uniform(add(c, "grad", NC_F32, s->d[1] ? NC_INOUT : NC_OUT, n), n, seed, 2, -1e-3f, 1e-3f);
    tol(c, 1e-10, 1e-5, 1e-12);
    return NC_OK;
}
static nc_status mse_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    nc_mse_args a = {b[0], b[1], b[2], b[3]};
    return be->mse(be, &c->p.mse, &a);
}
static double mse_flops(const nc_shape *s) { return 5.0 * s->d[0]; }
static double mse_bytes(const nc_shape *s) { return 12.0 * s->d[0]; }
static const nc_op_desc op_mse = {
    "mse", "n values, accumulate grad", 6,
    {{{1, 0}}, {{7, 1}}, {{93, 0}}, {{257, 0}}, {{12288, 1}}, {{65536 * 3, 0}}},
    {{4096 * 3, 0}}, mse_setup, mse_run, mse_flops, mse_bytes};

static nc_status adam_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    c->p.adam = (nc_adam_params){s->d[0], 5e-4f, 0.9f, 0.999f, 1e-7f, s->d[1]};
    size_t n = (size_t)s->d[0];
    nc_fill_uniform(add(c, "param", NC_F32, NC_INOUT, n), n, seed, 0, -1.0f, 1.0f);
    tol(c, 1e-7, 1e-6, 1e-12);
    float *g = add(c, "grad", NC_F32, NC_IN, n);
    nc_fill_uniform(g, n, seed, 1, -1e-2f, 1e-2f);
    for (size_t i = 0; i < n; i += 7)
        g[i] = 0.0f;
    nc_fill_uniform(add(c, "m", NC_F32, NC_INOUT, n), n, seed, 2, -1e-2f, 1e-2f);
    tol(c, 1e-9, 1e-6, 1e-12);
    nc_fill_uniform(add(c, "v", NC_F32, NC_INOUT, n), n, seed, 3, 0.0f, 1e-4f);
    tol(c, 1e-11, 1e-6, 1e-12);
    if (s->d[2] >= 0) { /* a skip flag: 1 leaves everything as it was */
        int32_t *f = add(c, "skip", NC_I32, NC_IN, 1);
        f[0] = s->d[2];
    }
    return NC_OK;
}
static nc_status adam_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    nc_adam_args a = {b[0], b[1], b[2], b[3], c->n_t > 4 ? b[4] : NULL};
    return be->adam(be, &c->p.adam, &a);
}
static double adam_flops(const nc_shape *s) { return 12.0 * s->d[0]; }
static double adam_bytes(const nc_shape *s) { return 28.0 * s->d[0]; }
static const nc_op_desc op_adam = {
    "adam", "n params, step, skip flag (-1: none)", 7,
    {{{1, 1, -1}}, {{7, 2, -1}}, {{93, 10, 0}}, {{93, 10, 1}}, {{1000, 1000, -1}}, {{600000, 3, 0}}, {{600000, 3, 1}}},
    {{1200000, 100, -1}}, adam_setup, adam_run, adam_flops, adam_bytes};

/* the one-kernel small MLP: d[1] picks the graph; 0: the fast preset's net
 * (hash features 32 -> 64 relu -> sigma (exp) and 15 features; [features,
 * SH 16] -> 64 -> 64 relu -> 3 sigmoid), 1: odd widths with skips and
 * softplus (a 41-wide layer, in a 64-wide block, that the last layer
 * reads past the two between), 2: the limits (two 64-wide inputs, six 64-wide layers: a
 * 384-float row; outputs that later layers also read) */
static const struct {
    int n_in, in[2], n_layers;
    int src[6][2], out[6];
    nc_act act[6];
    int out_mask; /* the graph's output layers */
} G_FUSED[3] = {
    {2, {32, 16}, 6, {{0, -1}, {2, -1}, {2, -1}, {4, 1}, {5, -1}, {6, -1}}, {64, 1, 15, 64, 64, 3},
     {NC_ACT_RELU, NC_ACT_EXP, NC_ACT_NONE, NC_ACT_RELU, NC_ACT_RELU, NC_ACT_SIGMOID}, 1 << 1 | 1 << 5},
    {1, {7, 0}, 4, {{0, -1}, {0, 2}, {3, -1}, {4, 2}}, {41, 5, 1, 3},
     {NC_ACT_SOFTPLUS, NC_ACT_RELU, NC_ACT_NONE, NC_ACT_SIGMOID}, 1 << 2 | 1 << 3},
    {2, {64, 64}, 6, {{0, 1}, {2, -1}, {3, 0}, {4, -1}, {5, 1}, {6, -1}}, {64, 64, 64, 64, 64, 64},
     {NC_ACT_RELU, NC_ACT_RELU, NC_ACT_SIGMOID, NC_ACT_NONE, NC_ACT_SOFTPLUS, NC_ACT_NONE},
     1 << 1 | 1 << 3 | 1 << 5},
};

/* the layer list and weights of graph g (params tensor added) */
static void fused_graph(nc_op_case *c, int g, int n, uint64_t seed)
{
#define G G_FUSED
    nc_mlp_fused_params *p = &c->p.fused;
    memset(p, 0, sizeof *p);
    p->n = n;
    p->n_layers = G[g].n_layers;
    int off = 0;
    for (int j = 0; j < p->n_layers; j++) {
        nc_fused_layer *l = &p->layers[j];
        for (int q = 0; q < 2; q++) {
            int src = G[g].src[j][q];
            l->src[q] = src;
            l->k[q] = src < 0 ? 0 : src < 2 ? G[g].in[src] : G[g].out[src - 2];
        }
        l->out = G[g].out[j];
        l->act = G[g].act[j];
        l->w_off = off;
        off += l->out * (l->k[0] + l->k[1]);
        l->b_off = off;
        off += l->out;
    }
    float *w = add(c, "params", NC_F32, NC_IN, (size_t)off);
    nc_fill_uniform(w, (size_t)off, seed, 0, -0.3f, 0.3f);
#undef G
}

static nc_status fused_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
#define G G_FUSED
    const int g = s->d[1];
    nc_mlp_fused_params *p = &c->p.fused;
    fused_graph(c, g, s->d[0], seed);
    for (int q = 0; q < 2; q++) {
        size_t n = (size_t)p->n * (q < G[g].n_in ? G[g].in[q] : 0);
        nc_fill_uniform(add(c, q ? "in1" : "in0", NC_F32, NC_IN, n), n, seed, 1 + (uint32_t)q, -1.0f, 1.0f);
    }
    int32_t *tab = add(c, "table", NC_I32, NC_IN, NC_FUSED_MAX_LAYERS * NC_FUSED_TAB);
    nc_mlp_fused_table(p, tab);
    static const char *names[NC_FUSED_MAX_LAYERS] = {"out0", "out1", "out2", "out3", "out4", "out5", "out6", "out7"};
    for (int j = 0; j < p->n_layers; j++) {
        add(c, names[j], NC_F32, NC_OUT, (size_t)p->n * p->layers[j].out);
        tol(c, 1e-5, 1e-4, 1e-10);
    }
    return NC_OK;
#undef G
}
static nc_status fused_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    const nc_mlp_fused_params *p = &c->p.fused;
    nc_mlp_fused_args a = {b[0], {b[1], b[2]}, {NULL}, b[3]};
    if (c->t[2].count == 0)
        a.inputs[1] = NULL;
    for (int j = 0; j < p->n_layers; j++)
        a.out[j] = b[4 + j];
    return be->mlp_fused_fwd(be, p, &a);
}
static double fused_flops(const nc_shape *s)
{
    static const double per_row[3] = {2.0 * (32 * 64 + 64 * 16 + 31 * 64 + 64 * 64 + 64 * 3),
                                      2.0 * (7 * 41 + 48 * 5 + 5 + 42 * 3), 2.0 * (3 * 128 * 64 + 3 * 64 * 64)};
    return per_row[s->d[1]] * s->d[0];
}
static double fused_bytes(const nc_shape *s) { return 4.0 * s->d[0] * (48 + 211); }
static const nc_op_desc op_mlp_fused_fwd = {
    "mlp_fused_fwd", "rows, graph (0 fast net, 1 odd widths + skip, 2 64-wide limits)", 8,
    {{{1, 0}}, {{7, 1}}, {{16, 0}}, {{93, 0}}, {{93, 1}}, {{255, 2}}, {{4099, 2}}, {{65536, 0}}},
    {{65536, 0}}, fused_setup, fused_run, fused_flops, fused_bytes};

/* its backward: outputs y of each layer (in each activation's range, ReLU
 * zeros included), dy on the output layers (garbage in the others' d, which
 * must be overwritten), input gradients for both inputs */
static nc_status fused_bwd_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    const int g = s->d[1];
    nc_mlp_fused_params *p = &c->p.fused;
    fused_graph(c, g, s->d[0], seed);
    int32_t *tab = add(c, "table", NC_I32, NC_IN, NC_FUSED_MAX_LAYERS * NC_FUSED_TAB);
    nc_mlp_fused_table(p, tab);
    static const char *yn[8] = {"y0", "y1", "y2", "y3", "y4", "y5", "y6", "y7"};
    static const char *dn[8] = {"d0", "d1", "d2", "d3", "d4", "d5", "d6", "d7"};
    for (int j = 0; j < p->n_layers; j++) {
        size_t m = (size_t)p->n * p->layers[j].out;
        float *y = add(c, yn[j], NC_F32, NC_IN, m);
        nc_act a = p->layers[j].act;
        nc_fill_uniform(y, m, seed, 10 + (uint32_t)j, a == NC_ACT_RELU ? -0.5f : a == NC_ACT_NONE ? -1.0f : 0.05f,
                        a == NC_ACT_SIGMOID ? 0.95f : 2.0f);
        for (size_t i = 0; a == NC_ACT_RELU && i < m; i++)
            y[i] = y[i] < 0 ? 0.0f : y[i];
    }
    for (int j = 0; j < p->n_layers; j++) {
        size_t m = (size_t)p->n * p->layers[j].out;
        nc_fill_uniform(add(c, dn[j], NC_F32, NC_INOUT, m), m, seed, 20 + (uint32_t)j, -1.0f, 1.0f);
        tol(c, 1e-5, 1e-4, 1e-10);
    }
    for (int q = 0; q < 2; q++) {
        add(c, q ? "gx1" : "gx0", NC_F32, NC_OUT, (size_t)p->n * (q < G_FUSED[g].n_in ? G_FUSED[g].in[q] : 0));
        tol(c, 1e-5, 1e-4, 1e-10);
    }
    return NC_OK;
}
static nc_status fused_bwd_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    const nc_mlp_fused_params *p = &c->p.fused;
    int L = p->n_layers;
    nc_mlp_fused_bwd_args a = {b[0], b[1], {NULL}, {NULL}, {b[2 + 2 * L], b[3 + 2 * L]}, G_FUSED[c->shape.d[1]].out_mask};
    if (c->t[3 + 2 * L].count == 0)
        a.gx[1] = NULL;
    for (int j = 0; j < L; j++) {
        a.y[j] = b[2 + j];
        a.d[j] = b[2 + L + j];
    }
    return be->mlp_fused_bwd(be, p, &a);
}
static double fused_bwd_flops(const nc_shape *s) { return fused_flops(s); }
static const nc_op_desc op_mlp_fused_bwd = {
    "mlp_fused_bwd", "rows, graph (as mlp_fused_fwd)", 8,
    {{{1, 0}}, {{7, 1}}, {{16, 0}}, {{93, 0}}, {{93, 1}}, {{255, 2}}, {{4099, 2}}, {{65536, 0}}},
    {{65536, 0}}, fused_bwd_setup, fused_bwd_run, fused_bwd_flops, fused_bytes};

/* its parameter gradients in one pass (the forward recomputed): inputs as
 * mlp_fused_fwd's, dy on the output layers (garbage in the others' d,
 * which must not be read), the gradients' buffer in params' layout; d[2] 1:
 * it starts from known values and must gain exactly the gradient */
static nc_status fused_grad_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    const int g = s->d[1];
    nc_mlp_fused_params *p = &c->p.fused;
    fused_graph(c, g, s->d[0], seed);
    size_t np = c->t[0].count;
    for (int q = 0; q < 2; q++) {
        size_t n = (size_t)p->n * (q < G_FUSED[g].n_in ? G_FUSED[g].in[q] : 0);
        nc_fill_uniform(add(c, q ? "in1" : "in0", NC_F32, NC_IN, n), n, seed, 1 + (uint32_t)q, -1.0f, 1.0f);
    }
    int32_t *tab = add(c, "table", NC_I32, NC_IN, NC_FUSED_MAX_LAYERS * NC_FUSED_TAB);
    nc_mlp_fused_table(p, tab);
    static const char *dn[8] = {"d0", "d1", "d2", "d3", "d4", "d5", "d6", "d7"};
    for (int j = 0; j < p->n_layers; j++) {
        size_t m = (size_t)p->n * p->layers[j].out;
        float *d = add(c, dn[j], NC_F32, NC_IN, m);
        nc_fill_uniform(d, m, seed, 20 + (uint32_t)j, -1.0f, 1.0f);
        if (!(G_FUSED[g].out_mask >> j & 1))
            for (size_t i = 0; i < m; i++)
                d[i] = i % 3 ? 1e30f : NAN;
    }
    for (int q = 0; q < 2; q++) {
        add(c, q ? "gx1" : "gx0", NC_F32, NC_OUT, (size_t)p->n * (q < G_FUSED[g].n_in ? G_FUSED[g].in[q] : 0));
        tol(c, 1e-5, 1e-4, 1e-10);
    }
    float *gr = add(c, "grads", NC_F32, s->d[2] ? NC_INOUT : NC_OUT, np);
    if (s->d[2])
        nc_fill_uniform(gr, np, seed, 40, -2.0f, 2.0f);
    /* sums over the rows: float's error grows with them */
    tol(c, 1e-5 * sqrt((double)p->n + 1.0), 1e-4, 1e-10);
    return NC_OK;
}
static nc_status fused_grad_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    const nc_mlp_fused_params *p = &c->p.fused;
    int L = p->n_layers;
    nc_mlp_fused_grad_args a = {b[0], b[3], {b[1], b[2]}, {NULL}, {b[4 + L], b[5 + L]}, b[6 + L],
                                (int)c->t[0].count, G_FUSED[c->shape.d[1]].out_mask, c->shape.d[2]};
    if (c->t[2].count == 0)
        a.inputs[1] = a.gx[1] = NULL;
    for (int j = 0; j < L; j++)
        a.d[j] = b[4 + j];
    return be->mlp_fused_grad(be, p, &a);
}
static double fused_grad_flops(const nc_shape *s) { return 3.0 * fused_flops(s); }
static double fused_grad_bytes(const nc_shape *s) { return 4.0 * s->d[0] * (48 + 48 + 4); }
static const nc_op_desc op_mlp_fused_grad = {
    "mlp_fused_grad", "rows, graph (as mlp_fused_fwd), accumulate", 9,
    {{{1, 0, 0}}, {{7, 1, 0}}, {{16, 0, 1}}, {{93, 0, 0}}, {{93, 1, 1}}, {{255, 2, 0}}, {{700, 0, 1}},
     {{4099, 2, 1}}, {{65536, 0, 0}}},
    {{65536, 0, 0}}, fused_grad_setup, fused_grad_run, fused_grad_flops, fused_grad_bytes};

/* the non-finite check: one NaN/inf at position d[1] (-1: none) of kind d[2]
 * (0 NaN, 1 +inf, 2 -inf); the flag starts at d[3] (a set flag stays set) */
static nc_status nonfinite_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    c->p.nonfinite = (nc_nonfinite_params){s->d[0]};
    size_t n = (size_t)s->d[0];
    float *x = add(c, "x", NC_F32, NC_IN, n);
    nc_fill_uniform(x, n, seed, 0, -1e30f, 1e30f);
    if (s->d[1] >= 0)
        x[s->d[1]] = s->d[2] == 0 ? NAN : s->d[2] == 1 ? INFINITY : -INFINITY;
    int32_t *f = add(c, "flag", NC_I32, NC_INOUT, 1);
    f[0] = s->d[3];
    return NC_OK;
}
static nc_status nonfinite_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    nc_nonfinite_args a = {b[0], b[1]};
    return be->nonfinite(be, &c->p.nonfinite, &a);
}
static double nonfinite_flops(const nc_shape *s) { return (double)s->d[0]; }
static double nonfinite_bytes(const nc_shape *s) { return 4.0 * s->d[0]; }
static const nc_op_desc op_nonfinite = {
    "nonfinite", "n, bad index (-1: none), kind (nan/+inf/-inf), flag before", 7,
    {{{1, -1, 0, 0}}, {{1, 0, 0, 0}}, {{7, 6, 1, 0}}, {{93, 50, 2, 0}}, {{93, -1, 0, 1}},
     {{600000, -1, 0, 0}}, {{600000, 599999, 0, 0}}},
    {{2200000, -1, 0, 0}}, nonfinite_setup, nonfinite_run, nonfinite_flops, nonfinite_bytes};

/* ---- scene contraction -------------------------------------------------------- */
/* points at radii spread over 1e-3 .. 1e7 (log-uniform) in random
 * directions; with extremes (d[2] = 1) every 8th point is one of: on the unit
 * sphere or cube surface, along an axis, at 1e6 and 1e30, with an infinite or
 * a NaN component */
static nc_status contract_setup_common(nc_op_case *c, const nc_shape *s, uint64_t seed, int bwd)
{
    c->p.contract = (nc_contract_params){s->d[0], s->d[1]};
    size_t n = (size_t)s->d[0];
    float *x = add(c, "x", NC_F32, NC_IN, 3 * n);
    for (size_t i = 0; i < n; i++) {
        float u[4];
        nc_fill_uniform(u, 4, seed, (uint32_t)(10 + i), -1.0f, 1.0f);
        double d[3] = {u[0], u[1], u[2]}, len = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) + 1e-9;
        double r = pow(10.0, 2.0 + 5.0 * u[3]); /* 1e-3 .. 1e7 */
        for (int k = 0; k < 3; k++)
            x[3 * i + k] = (float)(r * d[k] / len);
        if (s->d[2] && i % 8 == 7) {
            static const float ext[][3] = {{1, 0, 0}, {0, -1, 0}, {0.6f, 0.8f, 0}, {1, 1, 1}, {1e6f, 0, 0},
                                           {0, 0, -1e30f}, {3e30f, -2e30f, 1e30f}, {INFINITY, 0, 0},
                                           {-INFINITY, INFINITY, 5}, {1, NAN, 0}, {0, 0, 0}, {1e-30f, 0, 2}};
            memcpy(x + 3 * i, ext[(i / 8) % (sizeof ext / sizeof *ext)], 12);
        }
    }
    if (bwd) {
        nc_fill_uniform(add(c, "dy", NC_F32, NC_IN, 3 * n), 3 * n, seed, 1, -1.0f, 1.0f);
        add(c, "dx", NC_F32, NC_OUT, 3 * n);
    } else {
        add(c, "y", NC_F32, NC_OUT, 3 * n);
    }
    /* a few ulps of values up to 2 (forward) or of s and s' r times |dy| */
    tol(c, 1e-6, 2e-6, 1e-12);
    return NC_OK;
}
static nc_status contract_fwd_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    return contract_setup_common(c, s, seed, 0);
}
static nc_status contract_bwd_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    return contract_setup_common(c, s, seed, 1);
}
static nc_status contract_fwd_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    nc_contract_fwd_args a = {b[0], b[1]};
    return be->contract_fwd(be, &c->p.contract, &a);
}
static nc_status contract_bwd_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    nc_contract_bwd_args a = {b[0], b[1], b[2]};
    return be->contract_bwd(be, &c->p.contract, &a);
}
static double contract_flops(const nc_shape *s) { return 20.0 * s->d[0]; }
static double contract_bytes(const nc_shape *s) { return 24.0 * s->d[0]; }
#define CONTRACT_SHAPES \
    {{{1, 2, 0}}, {{7, 0, 1}}, {{93, 2, 1}}, {{93, 0, 1}}, {{4096, 2, 1}}, {{65536, 0, 0}}, {{262144, 2, 1}}}
static const nc_op_desc op_contract_fwd = {
    "contract_fwd", "n points, norm (2 ball, 0 cube), extremes", 7, CONTRACT_SHAPES,
    {{1048576, 2, 0}}, contract_fwd_setup, contract_fwd_run, contract_flops, contract_bytes};
static const nc_op_desc op_contract_bwd = {
    "contract_bwd", "n points, norm (2 ball, 0 cube), extremes", 7, CONTRACT_SHAPES,
    {{1048576, 2, 0}}, contract_bwd_setup, contract_bwd_run, contract_flops, contract_bytes};

/* ---- hash encoding -------------------------------------------------------------- */
/* growth 1.5 per level from base_res: the early levels are dense, the later
 * ones hashed (both paths in every multi-level shape) */
static nc_status hash_setup_common(nc_op_case *c, const nc_shape *s, uint64_t seed, int bwd)
{
    nc_hash_params *p = &c->p.hash;
    memset(p, 0, sizeof *p);
    p->n = s->d[0];
    p->levels = s->d[1];
    p->feats = s->d[2];
    p->log2_size = s->d[3];
    nc_hash_init_res(p, s->d[4], 1.5);
    p->box_min[0] = -1.5f;
    p->box_min[1] = -1.0f;
    p->box_min[2] = -1.25f;
    p->box_size = 3.0f;
    p->accum = bwd && s->d[5];
    if (s->d[6] & 2) /* coarse to fine: about half the levels on, one fading in, the rest 0 */
        p->c2f = 0.5f * (float)p->levels + 0.37f;
    size_t nx = 3 * (size_t)p->n, nt = nc_hash_table_floats(p), no = (size_t)p->n * p->levels * p->feats;
    float *x = add(c, "x", NC_F32, NC_IN, nx);
    nc_fill_uniform(x, nx, seed, 0, -1.7f, 1.7f); /* some points outside the box: clamped */
    if (s->d[6] & 1) /* as marching makes them: runs of 48 steps of 0.01 along random rays */
        for (size_t i = 0; i < (size_t)p->n; i++) {
            size_t r = i / 48, k = i % 48;
            float o[6];
            nc_fill_uniform(o, 6, seed, (uint32_t)(50 + r), -1.2f, 1.2f);
            for (int a = 0; a < 3; a++)
                x[3 * i + a] = o[a] + 0.01f * (float)k * o[3 + a];
        }
    for (size_t i = 0; i < nx && i < 6; i++) /* the box's corners exactly */
        x[i] = p->box_min[i % 3] + (i < 3 ? 0.0f : p->box_size);
    /* float rounding of the cell position (about 1.2e-7 relative, times the
     * finest resolution) times the largest corner difference of the table (2) */
    double pos_err = 2.4e-7 * (p->res[p->levels - 1] + 1.0), fwd_atol = 2.0 * pos_err + 2e-6;
    /* NMSE: a half-ulp position error (6e-8 res) on the finest level */
    double nmse = 1e-9 + (6e-8 * p->res[p->levels - 1]) * (6e-8 * p->res[p->levels - 1]);
    if (!bwd) {
        nc_fill_uniform(add(c, "table", NC_F32, NC_IN, nt), nt, seed, 1, -1.0f, 1.0f);
        add(c, "out", NC_F32, NC_OUT, no);
        tol(c, fwd_atol, 1e-5, nmse);
    } else {
        float *dout = add(c, "dout", NC_F32, NC_IN, no);
        nc_fill_uniform(dout, no, seed, 2, -1.0f, 1.0f);
        if (s->d[6] & 4) /* one NaN upstream: the whole table is NaN (the flag) */
            dout[no / 2] = NAN;
        if (s->d[6] & 8) /* one contribution past the fixed point's range (2^22): NaN too */
            dout[no / 3] = 1e9f; /* times the largest corner weight, at least 1/8 */
        nc_fill_uniform(add(c, "dtable", NC_F32, NC_INOUT, nt), nt, seed, 3, -1.0f, 1.0f);
        /* the same position error moves weight between corners, a few
         * points per slot on the fine levels */
        tol(c, 8.0 * pos_err + 1e-5, 1e-5, nmse);
    }
    return NC_OK;
}
static nc_status hash_fwd_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    return hash_setup_common(c, s, seed, 0);
}
static nc_status hash_bwd_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    return hash_setup_common(c, s, seed, 1);
}
static nc_status hash_fwd_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    nc_hash_fwd_args a = {b[0], b[1], b[2]};
    return be->hash_fwd(be, &c->p.hash, &a);
}
static nc_status hash_bwd_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    nc_hash_bwd_args a = {b[0], b[1], b[2]};
    return be->hash_bwd(be, &c->p.hash, &a);
}
/* the input gradient: the hash shapes' points moved off the cell faces (at
 * every level each fraction in [1e-3, 1 - 1e-3]; the derivative jumps at a
 * face, where float and double may pick different cells), the box's corners
 * and the points outside it kept */
static nc_status hash_dx_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    NC_CHECK(hash_setup_common(c, s, seed, 0));
    nc_hash_params *p = &c->p.hash;
    p->accum = s->d[5];
    float *x = c->t[0].host;
    for (int i = 2; i < p->n; i++)
        for (int tries = 0; tries < 200; tries++) {
            int ok = 1;
            for (int l = 0; l < p->levels && ok; l++)
                for (int k = 0; k < 3 && ok; k++) {
                    double u = ((double)x[3 * i + k] - p->box_min[k]) / p->box_size;
                    if (u < 0 || u > 1)
                        continue;
                    double pos = u * p->res[l], fr = pos - floor(pos);
                    ok = fr > 1e-3 && fr < 1 - 1e-3;
                }
            if (ok)
                break;
            float j[3];
            nc_fill_uniform(j, 3, seed, (uint32_t)(1000 + tries), -1e-3f, 1e-3f);
            for (int k = 0; k < 3; k++)
                x[3 * i + k] += j[k] * (float)(i % 7 + 1);
        }
    /* the table, dout and dx (the old out slot) */
    size_t no = (size_t)p->n * p->levels * p->feats;
    free(c->t[2].host); /* x, table (hash_setup_common's) kept; out dropped */
    c->t[2].host = NULL;
    c->n_t = 2;
    nc_fill_uniform(add(c, "dout", NC_F32, NC_IN, no), no, seed, 2, -1.0f, 1.0f);
    nc_fill_uniform(add(c, "dx", NC_F32, NC_INOUT, 3 * (size_t)p->n), 3 * (size_t)p->n, seed, 4, -1.0f, 1.0f);
    /* float fractions (half an ulp of the cell position, 6e-8 res) move the
     * other axes' weights: per level 6e-8 res_l^2 / box_size per unit of
     * dout . table (at most feats); twice that.  NMSE: that relative error
     * on the finest level */
    double e = 0, mag = 0, rmax = p->res[p->levels - 1];
    for (int l = 0; l < p->levels; l++)
        e += 1.2e-7 * (double)p->res[l] * p->res[l] / p->box_size * p->feats,
            mag += (double)p->res[l] / p->box_size * p->feats;
    tol(c, e + 1e-6 * mag + 1e-5, 1e-5, 1e-9 + (1.2e-7 * rmax) * (1.2e-7 * rmax));
    return NC_OK;
}
static nc_status hash_dx_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    nc_hash_dx_args a = {b[0], b[1], b[2], b[3]};
    return be->hash_dx(be, &c->p.hash, &a);
}

static double hash_flops(const nc_shape *s) { return (double)s->d[0] * s->d[1] * (8.0 * 2 * s->d[2] + 40); }
static double hash_bytes(const nc_shape *s) { return 4.0 * s->d[0] * (3 + s->d[1] * s->d[2] * 9.0); }
#define HASH_SHAPE_LIST                                                                                \
    {{1, 1, 2, 10, 4, 0}}, {{7, 4, 2, 12, 8, 1}}, {{93, 8, 4, 14, 16, 1}}, {{93, 2, 8, 8, 3, 0}},       \
    {{1000, 3, 1, 20, 2, 0}}, {{4096, 16, 2, 16, 16, 0}}, {{65536, 16, 2, 18, 16, 1}},                  \
    {{1000, 8, 2, 12, 4, 1, 1}}, {{12288, 16, 2, 16, 16, 0, 1}}, {{93, 8, 4, 14, 16, 1, 2}},           \
    {{1000, 8, 2, 12, 4, 1, 3}}, {{1003, 8, 2, 12, 4, 0, 3}}
#define HASH_SHAPES {HASH_SHAPE_LIST}
static const nc_op_desc op_hash_fwd = {
    "hash_fwd", "n, levels, feats, log2_size, base_res (growth 1.5), -, 1: points along rays + 2: coarse to fine", 12, HASH_SHAPES,
    {{262144, 16, 2, 19, 16, 0}}, hash_fwd_setup, hash_fwd_run, hash_flops, hash_bytes};
static const nc_op_desc op_hash_dx = {
    "hash_dx", "n, levels, feats, log2_size, base_res (growth 1.5), accum, 1: points along rays + 2: coarse to fine", 12, HASH_SHAPES,
    {{262144, 16, 2, 19, 16, 0}}, hash_dx_setup, hash_dx_run, hash_flops, hash_bytes};
/* the backward's also: 4: a NaN in dout, 8: a value past the fixed point's
 * range (both the merged path of 2 features and the per-sample one of 8) */
#define HASH_BWD_SHAPES                                                                                \
    {HASH_SHAPE_LIST, {{1000, 8, 2, 12, 4, 0, 5}}, {{1000, 8, 2, 12, 4, 1, 9}}, {{93, 2, 8, 8, 3, 0, 4}}, \
     {{93, 2, 8, 8, 3, 1, 8}}}
static const nc_op_desc op_hash_bwd = {
    "hash_bwd", "n, levels, feats, log2_size, base_res (growth 1.5), accum, 1: points along rays + 2: coarse to fine + 4: a NaN in dout + 8: one past 2^22", 16, HASH_BWD_SHAPES,
    {{262144, 16, 2, 19, 16, 0}}, hash_bwd_setup, hash_bwd_run, hash_flops, hash_bytes};

/* ---- occupancy grid ----------------------------------------------------------- */
static void occ_box(float *bmin, float *size)
{
    bmin[0] = -1.5f;
    bmin[1] = -1.25f;
    bmin[2] = -1.0f;
    *size = 2.75f;
}
static nc_status occ_points_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    nc_occ_points_params *p = &c->p.occ_points;
    memset(p, 0, sizeof *p);
    p->G = s->d[0];
    p->first_cell = s->d[1];
    p->n_cells = s->d[2];
    p->jitter = s->d[3];
    p->seed = seed;
    p->step = 3;
    occ_box(p->box_min, &p->box_size);
    add(c, "xyz", NC_F32, NC_OUT, 3 * (size_t)p->n_cells);
    tol(c, 1e-6, 1e-6, 1e-13);
    return NC_OK;
}
static nc_status occ_points_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    return be->occ_points(be, &c->p.occ_points, b[0]);
}
static double occ_points_flops(const nc_shape *s) { return 20.0 * s->d[2]; }
static double occ_points_bytes(const nc_shape *s) { return 12.0 * s->d[2]; }
static const nc_op_desc op_occ_points = {
    "occ_points", "G, first_cell, n_cells, jitter", 4,
    {{{4, 0, 64, 0}}, {{16, 100, 1000, 1}}, {{64, 32768, 32768, 1}}, {{128, 0, 262144, 1}}},
    {{128, 0, 262144, 1}}, occ_points_setup, occ_points_run, occ_points_flops, occ_points_bytes};

static nc_status occ_update_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    nc_occ_update_params *p = &c->p.occ_update;
    *p = (nc_occ_update_params){s->d[0], s->d[1], s->d[2], 0.95f, 2.5f, s->d[3], {-2.0f, -2.0f, -2.0f}, 4.0f};
    size_t nc = (size_t)p->G * p->G * p->G;
    nc_fill_uniform(add(c, "sigma", NC_F32, NC_IN, (size_t)p->n_cells), (size_t)p->n_cells, seed, 0, 0.0f, 10.0f);
    float *d = add(c, "density", NC_F32, NC_INOUT, nc);
    nc_fill_uniform(d, nc, seed, 1, 0.0f, 10.0f);
    for (size_t i = 0; i < nc; i += 3)
        d[i] = -1.0f; /* never updated */
    tol(c, 1e-6, 1e-6, 1e-13);
    int32_t *o = add(c, "occ", NC_I32, NC_INOUT, nc);
    for (size_t i = 0; i < nc; i++)
        o[i] = (int32_t)(nc_rng_u32(seed, (uint32_t)i, 0, NC_RNG_TEST, 9) & 1);
    return NC_OK;
}
static nc_status occ_update_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    nc_occ_update_args a = {b[0], b[1], b[2]};
    return be->occ_update(be, &c->p.occ_update, &a);
}
static double occ_update_flops(const nc_shape *s) { return 3.0 * s->d[2]; }
static double occ_update_bytes(const nc_shape *s) { return 16.0 * s->d[2]; }
static const nc_op_desc op_occ_update = {
    "occ_update", "G, first_cell, n_cells, contract (0, 1 cube, 2 ball: box [-2, 2]^3)", 6,
    {{{4, 0, 64}}, {{16, 100, 1000}}, {{64, 32768, 32768}}, {{128, 0, 2097152}}, {{16, 0, 4096, 2}},
     {{32, 1000, 20000, 1}}},
    {{128, 0, 2097152}}, occ_update_setup, occ_update_run, occ_update_flops, occ_update_bytes};

/* Whether ray r's steps all keep clear of cell faces and of its far end by
 * more than float rounding can move them (the kernel computes positions in
 * float, the reference in double: a point within rounding of a face may
 * fall in either cell, which is no defect of either).  The float error of
 * (x - box_min) G/size is a few ulps of |o| + t|d| <= 10, times G/size. */
static int march_ray_clear(const nc_march_params *p, const float *o, const float *d, float nr, float fr, int r)
{
    double off = p->jitter ? (double)nc_rng_uniform(p->seed, (uint32_t)r, 0, NC_RNG_MARCH, p->step) : 0.5;
    double m = (p->contract ? 3e-5 : 8e-6) * p->cell_scale; /* contracted: a division and a root more */
    for (int k = 0;; k++) {
        if (p->contract && k >= p->n_cand)
            return 1;
        double tk = p->contract ? ref_depth_at(2, nr, fr, (k + off) / p->n_cand) : (double)nr + (k + off) * (double)p->dt;
        if (fabs(tk - fr) < 1e-5 * fr)
            return 0;
        if (tk >= fr)
            return 1;
        double x[3], y[3];
        for (int a = 0; a < 3; a++)
            x[a] = (double)o[a] + tk * (double)d[a];
        nc_contract_params cp = {1, p->contract == 2 ? 2 : 0};
        if (p->contract)
            ref_contract_fwd(&cp, x, y);
        for (int a = 0; a < 3; a++) {
            double u = ((p->contract ? y[a] : x[a]) - (double)p->box_min[a]) * (double)p->cell_scale;
            if (fabs(u - floor(u + 0.5)) < m)
                return 0;
        }
    }
}

/* rays from a sphere of radius 3.5-4.5 towards points near the origin,
 * through a grid about 30% occupied, each drawn again (up to 64 times)
 * until it keeps clear of cell faces (march_ray_clear) */
static nc_status march_setup(nc_op_case *c, const nc_shape *s, uint64_t seed)
{
    nc_march_params *p = &c->p.march;
    memset(p, 0, sizeof *p);
    p->n_rays = s->d[0];
    p->G = s->d[1];
    p->max_samples = s->d[2];
    p->jitter = s->d[3];
    p->dt = (float)s->d[4] / 1000.0f;
    p->seed = seed;
    p->step = 11;
    p->contract = s->d[5];
    p->n_cand = s->d[6];
    p->last_delta = 1e10f;
    float size;
    occ_box(p->box_min, &size);
    if (p->contract) { /* contracted space */
        p->box_min[0] = p->box_min[1] = p->box_min[2] = -2.0f;
        size = 4.0f;
    }
    p->cell_scale = (float)p->G / size;
    size_t R = (size_t)p->n_rays, nc = (size_t)p->G * p->G * p->G, cap = R * p->max_samples;
    float *o = add(c, "origins", NC_F32, NC_IN, 3 * R), *d = add(c, "dirs", NC_F32, NC_IN, 3 * R);
    float *nr = add(c, "near", NC_F32, NC_IN, R), *fr = add(c, "far", NC_F32, NC_IN, R);
    for (size_t r = 0; r < R; r++) {
        nr[r] = p->contract ? 0.05f : 2.0f;
        fr[r] = p->contract ? (r % 2 ? INFINITY : 50.0f) : 6.0f; /* contracted: to the sky, or not */
        for (uint32_t try = 0; try < 64; try++) {
            float u[6];
            nc_fill_uniform(u, 6, seed, (uint32_t)(1000 + r + R * try), -1.0f, 1.0f);
            if (p->contract) { /* from inside the unit ball, in any direction */
                double dir[3] = {u[3], u[4], u[5] + 0.01}, n = 0;
                for (int a = 0; a < 3; a++)
                    n += dir[a] * dir[a];
                for (int a = 0; a < 3; a++) {
                    o[3 * r + a] = 0.9f * u[a] * 0.577f;
                    d[3 * r + a] = (float)(dir[a] / sqrt(n));
                }
                if (march_ray_clear(p, o + 3 * r, d + 3 * r, nr[r], fr[r], (int)r))
                    break;
                continue;
            }
            double th = 3.14159265 * u[0], z = u[1], rad = 4.0 + 0.5 * u[2], q = sqrt(1 - z * z);
            double pos[3] = {rad * q * cos(th), rad * q * sin(th), rad * z}, tg[3] = {0.5 * u[3], 0.5 * u[4], 0.5 * u[5]};
            double dir[3], n = 0;
            for (int a = 0; a < 3; a++) {
                dir[a] = tg[a] - pos[a];
                n += dir[a] * dir[a];
            }
            for (int a = 0; a < 3; a++) {
                o[3 * r + a] = (float)pos[a];
                d[3 * r + a] = (float)(dir[a] / sqrt(n));
            }
            if (march_ray_clear(p, o + 3 * r, d + 3 * r, nr[r], fr[r], (int)r))
                break;
        }
    }
    int32_t *occ = add(c, "occ", NC_I32, NC_IN, nc);
    for (size_t i = 0; i < nc; i++)
        occ[i] = nc_rng_uniform(seed, (uint32_t)i, 0, NC_RNG_TEST, 12) < 0.3f;
    add(c, "start", NC_I32, NC_OUT, R);
    add(c, "count", NC_I32, NC_OUT, R);
    add(c, "visited", NC_I32, NC_OUT, R);
    add(c, "t", NC_F32, NC_OUT, cap);
    tol(c, 1e-6, 1e-6, 1e-14);
    add(c, "delta", NC_F32, NC_OUT, cap);
    /* contracted: delta = t_{k+1} - t_k of float depths, each within a few
     * ulps: up to n_cand x 1e-7 of delta (the steps are 2 t^2 / n_cand) */
    if (p->contract)
        tol(c, 1e-6, 2e-7 * p->n_cand, 1e-10);
    return NC_OK;
}
/* both passes with the host scan between, as the pipeline runs them; the
 * sample arrays are zeroed first (their tail past the total is not written) */
static nc_status march_run(nc_backend *be, nc_op_case *c, nc_buf **b)
{
    nc_march_params p = c->p.march;
    nc_march_args a = {b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7], b[8], b[9]};
    size_t cap = c->t[8].count;
    float *z = calloc(cap ? cap : 1, 4);
    nc_status zs = be->buf_write(a.t, 0, cap * 4, z);
    if (zs == NC_OK)
        zs = be->buf_write(a.delta, 0, cap * 4, z);
    free(z);
    NC_CHECK(zs);
    p.write = 0;
    NC_CHECK(be->march(be, &p, &a));
    size_t R = (size_t)p.n_rays;
    int32_t *cnt = malloc(4 * R), *st = malloc(4 * R);
    nc_status s = be->buf_read(a.count, 0, 4 * R, cnt);
    if (s == NC_OK) {
        nc_pack_starts(cnt, p.n_rays, st);
        s = be->buf_write(a.start, 0, 4 * R, st);
    }
    free(cnt);
    free(st);
    NC_CHECK(s);
    p.write = 1;
    return be->march(be, &p, &a);
}
static double march_flops(const nc_shape *s) { return 30.0 * s->d[0] * 4.0 / (s->d[4] / 1000.0); }
static double march_bytes(const nc_shape *s) { return 4.0 * s->d[0] * (10 + 2.0 * s->d[2]); }
static const nc_op_desc op_march = {
    "march", "n_rays, G, max_samples, jitter, dt (1e-3), contract (1 cube, 2 ball), candidates", 9,
    {{{1, 4, 8, 0, 100}}, {{7, 16, 64, 1, 50}}, {{93, 32, 128, 1, 40}}, {{93, 8, 3, 0, 10}},
     {{1024, 64, 256, 1, 20}}, {{4096, 128, 64, 1, 30}}, {{93, 16, 64, 1, 0, 2, 256}}, {{1024, 64, 128, 1, 0, 2, 512}},
     {{256, 32, 512, 0, 0, 1, 300}}},
    {{65536, 64, 128, 1, 20}}, march_setup, march_run, march_flops, march_bytes};

#define NC_OP_PTR(name) &op_##name,
const nc_op_desc *const nc_op_descs[] = {NC_OP_LIST(NC_OP_PTR) NULL};
#undef NC_OP_PTR
