/* One whole training step of the paper model (coarse + fine, 64 rays, 64 +
 * 128 samples, Adam) on OpenCL and on the reference backend: the same losses,
 * gradients and updated weights, to tolerance; a second step too.  Then the
 * render path: both backends render the same picture. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "nerfcl/nerf.h"
#include "nerfcl/rng.h"

static void make_data(float *cams, int n_cams, int w, int h, float *img)
{
    memset(cams, 0, sizeof(float) * NC_CAM_FLOATS * (size_t)n_cams); /* pinhole: no distortion */
    for (int i = 0; i < n_cams; i++) {
        float *c = cams + i * NC_CAM_FLOATS;
        double th = 0.7 * i;
        /* on a circle of radius 4 at height 1, looking at the origin */
        double back[3] = {cos(th), sin(th), 0.25}, len = sqrt(back[0] * back[0] + back[1] * back[1] + back[2] * back[2]);
        for (int k = 0; k < 3; k++)
            back[k] /= len;
        double right[3] = {-back[1], back[0], 0}, rl = sqrt(right[0] * right[0] + right[1] * right[1]);
        right[0] /= rl;
        right[1] /= rl;
        double up[3] = {back[1] * right[2] - back[2] * right[1], back[2] * right[0] - back[0] * right[2],
                        back[0] * right[1] - back[1] * right[0]};
        c[0] = c[1] = 1.2f * w;
        c[2] = 0.5f * w;
        c[3] = 0.5f * h;
        for (int k = 0; k < 3; k++) {
            c[4 + 4 * k] = (float)right[k];
            c[5 + 4 * k] = (float)up[k];
            c[6 + 4 * k] = (float)back[k];
            c[7 + 4 * k] = (float)(4.0 * back[k]);
        }
    }
    nc_fill_uniform(img, (size_t)n_cams * w * h * 4, 3, 0, 0.0f, 1.0f);
}

/* the largest |a - b| over the tensor, in units of the reference's RMS */
static double max_err_rms(const float *a, const float *b, size_t n, double *rms_out)
{
    double ss = 0, mx = 0;
    for (size_t i = 0; i < n; i++) {
        ss += (double)b[i] * b[i];
        double d = fabs((double)a[i] - b[i]);
        mx = d > mx ? d : mx;
    }
    double rms = sqrt(ss / (n ? n : 1));
    if (rms_out)
        *rms_out = rms;
    return rms > 0 ? mx / rms : mx;
}

/* Per element |a - b| <= frac * rms(b) + rtol |b|: the tolerance of a
 * gradient tensor in units of its own scale (each caller says why). */
static int cmp_rms(const char *what, const float *a, const float *b, size_t n, double frac, double rtol, double nmse)
{
    double rms;
    max_err_rms(a, b, n, &rms);
    return th_compare_f32(what, a, b, n, frac * rms + 1e-30, rtol, nmse);
}

/* Adam's first step on one backend, from that backend's own gradient:
 * m_hat = g, v_hat = g^2, so p1 = p0 - lr g / (|g| + eps) element by
 * element (float: the update to 1e-5 of lr, p to 2 ulp). */
static int adam_first_step(const char *what, const float *p0, const float *g, const float *p1, size_t n, double lr,
                           double eps)
{
    size_t bad = 0, worst = 0;
    for (size_t i = 0; i < n; i++) {
        double e = p0[i] - lr * g[i] / (fabs((double)g[i]) + eps);
        if (!(fabs(p1[i] - e) <= 2.4e-7 * fabs(e) + 1e-5 * lr + 1e-30) && bad++ == 0)
            worst = i;
    }
    if (bad)
        fprintf(stderr, "  %s: %zu of %zu parameters are not p0 - lr g/(|g| + eps); first [%zu]: p0 %.9g g %.3g p1 %.9g\n",
                what, bad, n, worst, p0[worst], g[worst], p1[worst]);
    return bad == 0;
}

/* After the first step on both backends, from the same p0: the parameters
 * differ by no more than their steps lr g/(|g| + eps) do (each step is
 * checked on its own above), and a step of the other sign only where the
 * reference's gradient is below `noise` (float noise around 0). */
static int adam_across(const char *what, const float *p0_cl, const float *p0_ref, const float *p_cl,
                       const float *p_ref, const float *g_cl, const float *g_ref, size_t n, double lr, double eps,
                       double noise)
{
    size_t flipped = 0, bad = 0;
    for (size_t i = 0; i < n; i++) {
        double s_cl = g_cl[i] / (fabs((double)g_cl[i]) + eps), s_ref = g_ref[i] / (fabs((double)g_ref[i]) + eps);
        int ok = p0_cl[i] == p0_ref[i] && fabs(p_cl[i] - p_ref[i]) <= lr * fabs(s_cl - s_ref) + 2.4e-7 * fabs(p_ref[i]) + 2e-5 * lr;
        if (s_cl * s_ref < 0) {
            flipped++;
            ok &= fabs(g_ref[i]) <= noise;
        }
        bad += !ok;
    }
    if (bad)
        fprintf(stderr, "  %s: %zu of %zu parameters differ beyond their steps, or flip where the gradient is above %.3g (%zu flips)\n",
                what, bad, n, noise, flipped);
    return bad == 0;
}

static float *read_all(nc_buf *b, size_t n)
{
    float *h = malloc(n * 4 + 4);
    th_download(b, h, n * 4);
    return h;
}

/* A variant of the fast model (config c) on the same data: one step, its
 * loss, its grid's (nt) and MLP's (np) gradients; NULL if not created */
static nc_nerf *step_variant(nc_backend *be, const nc_nerf_config *c, const float *cams, int ncam, int w, int h,
                             const float *img, size_t nt, size_t np, double *loss, float **gg, float **gm)
{
    nc_nerf *v = NULL;
    *loss = 0;
    CHECK(nc_nerf_create(be, c, &v) == NC_OK, "%s", nc_last_error());
    if (!v)
        return NULL;
    CHECK(nc_nerf_set_data(v, cams, ncam, w, h, 4, img) == NC_OK, "%s", nc_last_error());
    CHECK(nc_nerf_train_step(v, 0, 1e-2f, NULL, loss) == NC_OK, "%s", nc_last_error());
    *gg = read_all(v->net[0].grid.grad, nt);
    *gm = read_all(v->coarse->grads, np);
    return v;
}

/* The fast model's path (hash grid, SH directions, the tiny MLP with a
 * 2-layer colour branch, trunc-exp density, one net, early termination,
 * Adam eps 1e-15): one step on both backends, then a render */
/* contract 1: the unbounded variant without the occupancy grid: points
 * contracted into the ball of radius 2 before the grid, stratified samples
 * in disparity out to far 1e4 (the rays reach the contracted shell);
 * contract 2: the unbounded model as nerfcl train makes it, the occupancy
 * grid over contracted space marched in 96 candidates at mip-NeRF 360's
 * spacing to far = inf */
/* nc_nerf_render_pixels: a subset of the view's pixels, in another order
 * (every 3rd across and down, last first, then the last pixel) and so in
 * other chunks and ray slots, gives those pixels of the whole render's rgb,
 * depth, opacity and landing point bit for bit; a pixel outside the view is
 * refused */
static void render_subset(nc_nerf *n, const float *cam, int w, int h, const char *tag)
{
    size_t np = (size_t)w * h, m = 0;
    float *full[4], *part[4];
    const size_t dim[4] = {3, 1, 1, 3};
    uint32_t *pix = malloc(4 * np);
    for (int k = 0; k < 4; k++) {
        full[k] = malloc(4 * dim[k] * np);
        part[k] = malloc(4 * dim[k] * np);
    }
    for (int y = h - 1; y >= 0; y--)
        for (int x = w - 1; x >= 0; x--)
            if (x % 3 == 0 && y % 3 == 0)
                pix[m++] = (uint32_t)(y * w + x);
    pix[m++] = (uint32_t)(np - 1);
    CHECK(nc_nerf_render_points(n, cam, w, h, full[0], full[1], full[2], full[3]) == NC_OK, "%s", nc_last_error());
    CHECK(nc_nerf_render_pixels(n, cam, w, h, pix, m, part[0], part[1], part[2], part[3]) == NC_OK, "%s",
          nc_last_error());
    int same = 1;
    for (size_t i = 0; i < m; i++)
        for (int k = 0; k < 4; k++)
            same &= memcmp(part[k] + dim[k] * i, full[k] + dim[k] * pix[i], 4 * dim[k]) == 0;
    CHECK(same, "%s: %zu pixels rendered alone are the whole view's, bit for bit (rgb, depth, opacity, points)", tag, m);
    pix[0] = (uint32_t)np;
    CHECK(nc_nerf_render_pixels(n, cam, w, h, pix, 1, part[0], NULL, NULL, NULL) == NC_ERR_INVALID &&
              strstr(nc_last_error(), "outside the"),
          "%s: a pixel outside the view is refused (%s)", tag, nc_last_error());
    for (int k = 0; k < 4; k++) {
        free(full[k]);
        free(part[k]);
    }
    free(pix);
}

static void test_fast(nc_backend **bes, const float *cams, int ncam, int w, int h, const float *img, int contract)
{
    nc_nerf_config cfg;
    nc_nerf_config_paper(&cfg);
    cfg.n_rays = 48;
    cfg.n_coarse = 24;
    cfg.n_fine = 0;
    cfg.pos_enc = NC_POS_HASH;
    cfg.hash_levels = 6;
    cfg.hash_feats = 2;
    cfg.hash_log2_size = 10;
    cfg.hash_base_res = 4;
    cfg.hash_max_res = 48; /* levels 4..48: dense and hashed */
    for (int k = 0; k < 3; k++)
        cfg.box_min[k] = -1.5f;
    cfg.box_size = 3.0f;
    cfg.hash_init = 0.5f; /* large, so the grid carries signal at step 0 */
    cfg.dir_enc = NC_ENC_SH;
    cfg.dir_freqs = 4;
    cfg.net = (nc_nerf_net_config){1, 16, 0, 0, 0, 1, 16, NC_ACT_EXP, 7, 2};
    cfg.t_eps = 1e-4f;
    cfg.last_delta = 0.05f;
    cfg.beta2 = 0.99f;
    cfg.adam_eps = 1e-15f;
    cfg.seed = 5;
    /* the occupancy grid, as the fast preset: refreshed at step 0 (a slice
     * of 3072 of the 4096 cells probed; about half of them fall below the
     * threshold), then marched through */
    cfg.occ_res = 16;
    cfg.occ_every = 1;
    cfg.occ_decay = 0.95f;
    cfg.occ_thickness = 0.06f; /* threshold sigma 1 = dt: about the median density at init */
    cfg.march_dt = 0.06f;
    cfg.n_coarse = 64; /* the per-ray cap */
    if (contract) {
        cfg.occ_res = contract == 2 ? 16 : 0;
        cfg.contract = 2;
        cfg.lindisp = contract == 2 ? 2 : 1;
        cfg.near = contract == 2 ? 0.05f : 1.0f;
        cfg.far = contract == 2 ? INFINITY : 1e4f;
        cfg.n_coarse = contract == 2 ? 64 : 32;
        cfg.march_cand = 96;
        cfg.occ_thickness = 0.02f; /* the inner step is 2/96: threshold about 1 */
        for (int k = 0; k < 3; k++)
            cfg.box_min[k] = -2.0f;
        cfg.box_size = 4.0f;
    }
    const char *tag = contract == 2 ? "fast, contracted marching" : contract ? "fast, contracted" : "fast";
    int marching = cfg.occ_res > 0;
    float *ucams = NULL; /* contracted marching: the cameras moved inside the unit ball (radius 4 -> 0.8) */
    if (contract == 2 && (ucams = malloc(sizeof(float) * NC_CAM_FLOATS * ncam))) {
        memcpy(ucams, cams, sizeof(float) * NC_CAM_FLOATS * ncam);
        for (int v = 0; v < ncam; v++)
            for (int k = 0; k < 3; k++)
                ucams[v * NC_CAM_FLOATS + 7 + 4 * k] *= 0.2f;
        cams = ucams;
    }
    nc_nerf *n[2];
    double loss[2];
    float *gg[2], *gt[2], *gm[2], *t0[2], *m0p[2], *m1p[2];
    int32_t *occ[2];
    double vis[2], smp[2], live[2];
    size_t nt = 0, np = 0;
    for (int k = 0; k < 2; k++) {
        CHECK(nc_nerf_create(bes[k], &cfg, &n[k]) == NC_OK, "fast: %s", nc_last_error());
        if (!n[k])
            return;
        CHECK(nc_nerf_set_data(n[k], cams, ncam, w, h, 4, img) == NC_OK, "%s", nc_last_error());
        nt = nc_hash_table_floats(&n[k]->hash);
        np = n[k]->coarse->n_params;
        t0[k] = read_all(n[k]->net[0].grid.table, nt);
        m0p[k] = read_all(n[k]->coarse->params, np);
        CHECK(nc_nerf_train_step(n[k], 0, 1e-2f, NULL, &loss[k]) == NC_OK, "fast: %s", nc_last_error());
        m1p[k] = read_all(n[k]->coarse->params, np);
        gg[k] = read_all(n[k]->net[0].grid.grad, nt);
        gt[k] = read_all(n[k]->net[0].grid.table, nt);
        gm[k] = read_all(n[k]->coarse->grads, np);
        if (contract) { /* the last sample points the grid saw (the backward's: the samples before
                         * termination): contracted, all within radius 2, the far ones near it */
            int S = (int)n[k]->stat_live;
            float *xyz = read_all(n[k]->xyz, 3 * (size_t)S);
            double rmax = 0, rmin = 1e30;
            for (int q = 0; q < S; q++) {
                double r = sqrt((double)xyz[3 * q] * xyz[3 * q] + (double)xyz[3 * q + 1] * xyz[3 * q + 1] +
                                (double)xyz[3 * q + 2] * xyz[3 * q + 2]);
                rmax = r > rmax ? r : rmax;
                rmin = r < rmin ? r : rmin;
            }
            CHECK(rmax <= 2.0 + 1e-6 && rmax > 1.8 && rmin < 1.9, "%s: sample points contracted into radius 2 "
                  "(%s: radii %.4f .. %.6f)", tag, bes[k]->name, rmin, rmax);
            free(xyz);
        }
        occ[k] = calloc(4096, 4);
        if (marching)
            th_download(n[k]->occ, occ[k], 4 * 4096);
        vis[k] = n[k]->stat_visited;
        smp[k] = n[k]->stat_samples;
        live[k] = n[k]->stat_live;
    }
    int occupied = 0, same = 1;
    for (int q = 0; q < 4096; q++) {
        occupied += occ[1][q] != 0;
        same &= occ[0][q] == occ[1][q];
    }
    printf("%s: occupancy %d of 4096 cells; steps %.0f, samples %.0f (OpenCL) / %.0f, %.0f (reference); "
           "%.0f / %.0f of them before termination\n", tag, occupied, vis[0], smp[0], vis[1], smp[1], live[0], live[1]);
    if (marching) {
        int cap = cfg.n_coarse * 48;
        CHECK(same, "%s: the occupancy mask after the step-0 refresh is the reference's", tag);
        CHECK(occupied > 1024 + 300 && occupied < 4096 - 300, "%s: the refresh emptied some probed cells (%d occupied)",
              tag, occupied);
        CHECK(smp[0] == smp[1] && smp[0] > 0 && smp[0] < 0.9 * (vis[0] < cap ? vis[0] : cap),
              "%s: marching skipped the empty cells, the same samples on both backends (%.0f vs %.0f of %.0f steps)",
              tag, smp[0], smp[1], vis[0]);
    }
    CHECK(fabs(loss[0] - loss[1]) <= 1e-5 * loss[1] + 1e-7, "%s: loss %.8g vs reference %.8g", tag, loss[0], loss[1]);
    size_t nz = 0;
    for (size_t e = 0; e < nt; e++)
        nz += gg[1][e] != 0.0f;
    CHECK(nz > nt / 20, "fast: the grid gets gradient (%zu of %zu entries)", nz, nt);
    /* per element to 2e-4 of the tensor's rms + 1e-3 relative: measured worst
     * 2.2e-5 (grid: 64-bit fixed-point sums of float products) and 1.1e-5
     * (MLP) of rms at this seed */
    double rg, rm;
    max_err_rms(gg[0], gg[1], nt, &rg);
    max_err_rms(gm[0], gm[1], np, &rm);
    /* contracted marching: 1e-3 of rms (measured worst 4.7e-4: the far
     * points' contraction rounds in float, and their cells' gradients are
     * small sums) */
    CHECK(cmp_rms("grid grad", gg[0], gg[1], nt, contract == 2 ? 1e-3 : 2e-4, 1e-3, 1e-6),
          "%s: hash grid gradient vs reference", tag);
    CHECK(cmp_rms("mlp grad", gm[0], gm[1], np, 2e-4, 1e-3, 1e-6), "%s: MLP gradient vs reference", tag);
    /* Adam (eps 1e-15): each backend's own first step element by element,
     * then across backends with sign flips only within the noise */
    for (int k = 0; k < 2; k++) {
        CHECK(adam_first_step("grid", t0[k], gg[k], gt[k], nt, 1e-2, 1e-15), "fast: %s grid after Adam's first step", bes[k]->name);
        CHECK(adam_first_step("mlp", m0p[k], gm[k], m1p[k], np, 1e-2, 1e-15), "fast: %s MLP after Adam's first step", bes[k]->name);
    }
    CHECK(adam_across("grid", t0[0], t0[1], gt[0], gt[1], gg[0], gg[1], nt, 1e-2, 1e-15, 2e-4 * rg),
          "fast: grid after Adam vs reference");
    CHECK(adam_across("mlp", m0p[0], m0p[1], m1p[0], m1p[1], gm[0], gm[1], np, 1e-2, 1e-15, 2e-4 * rm),
          "fast: MLP after Adam vs reference");
    if (contract == 2) {
        /* most samples lie past their ray's termination here: the backward
         * dropped them (backend.h 5b), on both backends alike; against the
         * backward over every sample (keep_dead) on OpenCL: the same loss,
         * the grid's gradient to the bit (integer sums, the dropped samples
         * added zeros) and the MLP's up to the weight gradients' summation
         * order */
        CHECK(live[0] == live[1] && live[0] > 0 && live[0] < 0.95 * smp[0],
              "%s: the backward ran over the %.0f (reference %.0f) of %.0f samples before termination", tag, live[0],
              live[1], smp[0]);
        nc_nerf_config all = cfg;
        all.keep_dead = 1;
        double lk;
        float *ggk, *gmk;
        nc_nerf *nk = step_variant(bes[0], &all, cams, ncam, w, h, img, nt, np, &lk, &ggk, &gmk);
        if (nk) {
            CHECK(lk == loss[0] && nk->stat_live == 0, "%s: keep_dead: the same loss (%.9g, %.9g), nothing dropped", tag,
                  lk, loss[0]);
            CHECK(memcmp(ggk, gg[0], 4 * nt) == 0, "%s: the grid gradient without the dead samples is the same bits", tag);
            CHECK(cmp_rms("mlp grad (dropped vs kept)", gm[0], gmk, np, 1e-5, 1e-5, 1e-10),
                  "%s: the MLP gradient without the dead samples is the one with them", tag);
            free(ggk);
            free(gmk);
            nc_nerf_destroy(nk);
        }
        /* the forward in rounds (the default) against one round over every
         * sample (fwd_all): fewer samples evaluated, the same bits (loss,
         * gradients, a rendered view) */
        nc_nerf_config one = cfg;
        one.fwd_all = 1;
        CHECK(n[0]->stat_evaluated >= live[0] && n[0]->stat_evaluated < n[0]->stat_marched,
              "%s: the forward in rounds evaluated %.0f of %.0f samples (%.0f before termination)", tag,
              n[0]->stat_evaluated, n[0]->stat_marched, live[0]);
        double lo;
        float *ggo, *gmo;
        nc_nerf *no = step_variant(bes[0], &one, cams, ncam, w, h, img, nt, np, &lo, &ggo, &gmo);
        if (no) {
            CHECK(lo == loss[0] && no->stat_evaluated == 0, "%s: fwd_all: the same loss (%.9g, %.9g), one round", tag,
                  lo, loss[0]);
            CHECK(memcmp(ggo, gg[0], 4 * nt) == 0 && memcmp(gmo, gm[0], 4 * np) == 0,
                  "%s: fwd_all: the same gradients to the bit", tag);
            float *ra = malloc(sizeof(float) * w * h * 3), *rb = malloc(sizeof(float) * w * h * 3);
            CHECK(nc_nerf_render(no, cams, w, h, ra, NULL, NULL) == NC_OK, "%s", nc_last_error());
            CHECK(nc_nerf_render(n[0], cams, w, h, rb, NULL, NULL) == NC_OK, "%s", nc_last_error());
            CHECK(memcmp(ra, rb, sizeof(float) * w * h * 3) == 0, "%s: fwd_all: the same rendered view to the bit",
                  tag);
            free(ra);
            free(rb);
            free(ggo);
            free(gmo);
            nc_nerf_destroy(no);
        }
    }
    float *rgb[2];
    for (int k = 0; k < 2; k++) {
        rgb[k] = malloc(sizeof(float) * w * h * 3);
        CHECK(nc_nerf_render(n[k], cams, w, h, rgb[k], NULL, NULL) == NC_OK, "%s", nc_last_error());
    }
    CHECK(th_compare_f32("fast render", rgb[0], rgb[1], (size_t)w * h * 3, 1e-3, 1e-3, 1e-7), "%s: rendered view vs reference", tag);
    render_subset(n[0], cams, w, h, "fast, OpenCL"); /* the host's path; the reference's LIST rays: ops-rays */
    for (int k = 0; k < 2; k++) {
        free(rgb[k]);
        free(gg[k]);
        free(gt[k]);
        free(gm[k]);
        free(occ[k]);
        free(t0[k]);
        free(m0p[k]);
        free(m1p[k]);
        nc_nerf_destroy(n[k]);
    }
    free(ucams);
}

/* the camera tests' model: small, smooth (frequency encoding, stratified
 * midpoints), deterministic, refining from step 0 */
static void cam_test_config(nc_nerf_config *cfg, uint64_t seed)
{
    nc_nerf_config_paper(cfg);
    cfg->n_rays = 64;
    cfg->n_coarse = 16;
    cfg->n_fine = 0;
    cfg->pos_freqs = 3;
    cfg->dir_freqs = 2;
    cfg->net = (nc_nerf_net_config){2, 24, 0, 0, 0, 1, 16, NC_ACT_RELU, 0, 0};
    cfg->deterministic = 1;
    cfg->precrop_iters = 0;
    cfg->seed = seed;
    cfg->refine_cams = 1;
    cfg->cam_start = 0;
    cfg->cam_gauge = 0; /* test_cam_gauge turns it on */
}

/* The three conditions that say corrections hold no common rigid motion or
 * scale (nerf.h's nc_cam_gauge_fix, written out from its least squares):
 * sum_i tau_i = 0, sum_i c_i . tau_i = 0, sum_i (lam w_i + c_i x tau_i) = 0,
 * lam the centres' mean squared distance from the origin.  The largest of
 * the seven sums, over the largest of the terms summed. */
static double gauge_residual(const float *corr, const double *c, int n, int with_scale)
{
    double lam = 0, t[7] = {0}, big = 0;
    for (int i = 0; i < n; i++)
        lam += (c[3 * i] * c[3 * i] + c[3 * i + 1] * c[3 * i + 1] + c[3 * i + 2] * c[3 * i + 2]) / n;
    for (int i = 0; i < n; i++) {
        const float *w = corr + (size_t)i * NC_CORR_FLOATS;
        const double *p = c + 3 * i;
        double tau[3] = {w[3], w[4], w[5]};
        double cx[3] = {p[1] * tau[2] - p[2] * tau[1], p[2] * tau[0] - p[0] * tau[2], p[0] * tau[1] - p[1] * tau[0]};
        for (int k = 0; k < 3; k++) {
            t[k] += lam * w[k] + cx[k];
            t[3 + k] += tau[k];
            t[6] += p[k] * tau[k];
            big = fmax(big, fmax(fabs(lam * w[k]), fmax(fabs(cx[k]), fabs(p[k] * tau[k]))));
        }
    }
    double worst = 0;
    for (int k = 0; k < (with_scale ? 7 : 6); k++)
        worst = fmax(worst, fabs(t[k]));
    return big > 0 ? worst / big : 0;
}

/* The cameras' gauge: nc_cam_gauge_fix on its own (a pure rig motion goes
 * to zero, a general one keeps what differs between views and meets the
 * conditions, the focal untouched, a second pass changes nothing), then in
 * training steps on both backends: with cam_gauge the corrections meet the
 * conditions after every step, without it they do not. */
static void test_cam_gauge(nc_backend **bes, const float *cams, int ncam, int w, int h, const float *img)
{
    enum { N = 7 };
    double cen[N * 3];
    float corr[N * NC_CORR_FLOATS], rig[N * NC_CORR_FLOATS], two[N * NC_CORR_FLOATS];
    nc_fill_uniform(two, N * 3, 5, 0, -4.0f, 4.0f);
    for (int i = 0; i < N * 3; i++)
        cen[i] = two[i] + (i % 3 == 2 ? 1.5 : 0.0); /* not centred on the origin */
    nc_fill_uniform(corr, N * NC_CORR_FLOATS, 6, 0, -0.03f, 0.03f);
    const double W[3] = {0.02, -0.01, 0.015}, T[3] = {0.1, 0.05, -0.2}, sc = 0.04;
    for (int i = 0; i < N; i++) { /* a rig motion: w = W, tau = W x c + T + s c */
        const double *p = cen + 3 * i;
        double wc[3] = {W[1] * p[2] - W[2] * p[1], W[2] * p[0] - W[0] * p[2], W[0] * p[1] - W[1] * p[0]};
        for (int k = 0; k < 3; k++) {
            rig[i * NC_CORR_FLOATS + k] = (float)W[k];
            rig[i * NC_CORR_FLOATS + 3 + k] = (float)(wc[k] + T[k] + sc * p[k]);
        }
        rig[i * NC_CORR_FLOATS + 6] = i == 0 ? 0.25f : 0.0f;
        rig[i * NC_CORR_FLOATS + 7] = 0.0f;
    }
    CHECK(nc_cam_gauge_fix(rig, cen, N, 1) == 0, "the gauge fit solves for %d cameras", N);
    double left = 0;
    for (int i = 0; i < N; i++)
        for (int k = 0; k < 6; k++)
            left = fmax(left, fabs(rig[i * NC_CORR_FLOATS + k]));
    CHECK(left < 1e-6 && rig[6] == 0.25f, "a rig's common motion and scale are taken away whole (%.3g left; focal %g "
          "kept)", left, (double)rig[6]);
    double before = gauge_residual(corr, cen, N, 1);
    memcpy(two, corr, sizeof corr);
    CHECK(nc_cam_gauge_fix(corr, cen, N, 1) == 0, "the gauge fit solves");
    double after = gauge_residual(corr, cen, N, 1), moved = 0;
    for (int i = 0; i < N * NC_CORR_FLOATS; i++)
        moved = fmax(moved, fabs(corr[i] - two[i]));
    int slots = 1;
    for (int i = 0; i < N; i++)
        slots &= corr[i * NC_CORR_FLOATS + 6] == two[i * NC_CORR_FLOATS + 6] &&
                 corr[i * NC_CORR_FLOATS + 7] == two[i * NC_CORR_FLOATS + 7];
    printf("gauge: random corrections' common part %.3g before, %.3g after (relative); moved by up to %.3g\n", before,
           after, moved);
    CHECK(before > 1e-2 && after < 1e-5 && moved > 1e-3 && slots, "random corrections lose their common part only "
          "(residual %.3g -> %.3g, focal and spare slots kept)", before, after);
    memcpy(two, corr, sizeof corr);
    nc_cam_gauge_fix(two, cen, N, 1);
    double again = 0;
    for (int i = 0; i < N * NC_CORR_FLOATS; i++)
        again = fmax(again, fabs(corr[i] - two[i]));
    CHECK(again < 1e-7, "a second fix changes nothing (%.3g)", again);
    memcpy(two, corr, sizeof corr); /* cam_gauge 1: the rigid motion only, the scale's sum left */
    nc_fill_uniform(two, N * NC_CORR_FLOATS, 7, 0, -0.03f, 0.03f);
    CHECK(nc_cam_gauge_fix(two, cen, N, 0) == 0, "the rigid fit solves");
    double r6 = gauge_residual(two, cen, N, 0), r7 = gauge_residual(two, cen, N, 1);
    CHECK(r6 < 1e-5 && r7 > 1e-3, "the rigid fix takes the common rotation and shift away (%.3g) and leaves the "
          "scale (%.3g)", r6, r7);
    double same[6] = {1, 2, 3, 1, 2, 3};
    CHECK(nc_cam_gauge_fix(corr, same, 2, 1) != 0, "two cameras at one place: the fit is refused (singular)");

    nc_nerf_config cfg;
    cam_test_config(&cfg, 31);
    double *cc = malloc(sizeof(double) * ncam * 3);
    for (int i = 0; i < ncam; i++)
        for (int k = 0; k < 3; k++)
            cc[3 * i + k] = cams[i * NC_CAM_FLOATS + 4 + 4 * k + 3];
    size_t nk = (size_t)ncam * NC_CORR_FLOATS;
    float *got = malloc(sizeof(float) * nk);
    for (int k = 0; k < 2; k++)
        for (int g = 0; g < 2; g++) {
            nc_nerf *n;
            cfg.cam_gauge = 2 * g;
            CHECK(nc_nerf_create(bes[k], &cfg, &n) == NC_OK, "%s", nc_last_error());
            CHECK(nc_nerf_set_data(n, cams, ncam, w, h, 4, img) == NC_OK, "%s", nc_last_error());
            float sb = 0.5f;
            bes[k]->buf_write(n->coarse->b[n->coarse->desc.outputs[0]], 0, 4, &sb);
            double worst = 0, lc, lf;
            for (uint32_t st = 0; st < 6; st++) {
                CHECK(nc_nerf_train_step(n, st, 5e-3f, &lc, &lf) == NC_OK, "%s", nc_last_error());
                bes[k]->buf_read(n->cam_corr, 0, sizeof(float) * nk, got);
                worst = fmax(worst, gauge_residual(got, cc, ncam, 1));
            }
            printf("%s: cam_gauge %d: the corrections' common part after each of 6 steps: worst %.3g\n", bes[k]->name,
                   cfg.cam_gauge, worst);
            if (g)
                CHECK(worst < 1e-5, "%s: with cam_gauge the corrections hold no common motion after a step (%.3g)",
                      bes[k]->name, worst);
            else
                CHECK(worst > 1e-3, "%s: without it they do (%.3g: the check can tell)", bes[k]->name, worst);
            nc_nerf_destroy(n);
        }
    free(got);
    free(cc);
}

/* Camera refinement end to end: the gradient of the whole step's loss with
 * respect to every camera correction (rotation, translation, the shared
 * focal scale) from the step's backward (position encoding's input
 * gradient, points_bwd, rays_bwd, cam_correct_bwd) against central
 * differences of the loss the step reports (learning rate 0: nothing moves),
 * on a smooth model (frequency encoding, stratified midpoints) on both
 * backends; then the same corrections trained: the loss falls. */
static void test_cam_grad(nc_backend **bes, const float *cams, int ncam, int w, int h, const float *img)
{
    nc_nerf_config cfg;
    cam_test_config(&cfg, 23);
    cfg.cam_l2 = 0.0f;
    for (int kd = 0; kd < 4; kd++) { /* each backend without the dolly, then with it */
        int k = kd % 2, dolly = kd / 2;
        cfg.cam_dolly = (float)dolly;
        nc_nerf *n;
        CHECK(nc_nerf_create(bes[k], &cfg, &n) == NC_OK, "%s", nc_last_error());
        CHECK(nc_nerf_set_data(n, cams, ncam, w, h, 4, img) == NC_OK, "%s", nc_last_error());
        if (dolly) /* the test's cameras all look at the origin */
            CHECK(fabs(n->cam_pivot[0]) + fabs(n->cam_pivot[1]) + fabs(n->cam_pivot[2]) < 1e-5,
                  "the dolly's pivot is where the optical axes meet: (%g, %g, %g)", (double)n->cam_pivot[0],
                  (double)n->cam_pivot[1], (double)n->cam_pivot[2]);
        float sb = 0.5f; /* a live density path (see main) */
        bes[k]->buf_write(n->coarse->b[n->coarse->desc.outputs[0]], 0, 4, &sb);
        size_t nk = (size_t)ncam * NC_CORR_FLOATS;
        float *corr = malloc(sizeof(float) * nk), *g = malloc(sizeof(float) * nk);
        nc_fill_uniform(corr, nk, 41, 0, -0.02f, 0.02f); /* off the exponential map's origin */
        for (int c = dolly; c < ncam; c++)
            corr[c * NC_CORR_FLOATS + 7] = 0.0f;
        bes[k]->buf_write(n->cam_corr, 0, sizeof(float) * nk, corr);
        double l0, lp, lm, lf;
        CHECK(nc_nerf_train_step(n, 9, 0.0f, &l0, &lf) == NC_OK, "%s", nc_last_error());
        bes[k]->buf_read(n->cam_grad, 0, sizeof(float) * nk, g);
        int bad = 0, checked = 0;
        double worst = 0, gmax = 0;
        for (size_t e = 0; e < nk; e++) {
            int slot = (int)(e % NC_CORR_FLOATS);
            if ((slot == 7 && !(dolly && e == 7)) || (slot == 6 && e != 6))
                continue; /* unused; the shared focal and the dolly live in camera 0 */
            double hstep = slot < 3 ? 1e-3 : slot < 6 ? 2e-3 : 1e-3, keep = corr[e];
            corr[e] = (float)(keep + hstep);
            bes[k]->buf_write(n->cam_corr, 0, sizeof(float) * nk, corr);
            nc_nerf_train_step(n, 9, 0.0f, &lp, &lf);
            corr[e] = (float)(keep - hstep);
            bes[k]->buf_write(n->cam_corr, 0, sizeof(float) * nk, corr);
            nc_nerf_train_step(n, 9, 0.0f, &lm, &lf);
            corr[e] = (float)keep;
            double fdv = (lp - lm) / (2 * hstep), err = fabs(g[e] - fdv);
            gmax = fmax(gmax, fabs(fdv));
            worst = fmax(worst, err);
            checked++;
            /* the loss is a float: its rounding over the step 2h, four ulps */
            bad += !(err <= 0.05 * fabs(fdv) + 4 * 1.2e-7 * l0 / hstep + 1e-7);
            if (getenv("CAMDBG"))
                printf("  corr[%zu] grad %.6g fd %.6g\n", e, g[e], fdv);
        }
        bes[k]->buf_write(n->cam_corr, 0, sizeof(float) * nk, corr);
        printf("%s%s: camera gradients of %d corrections vs FD of the step's loss: worst |diff| %.3g (largest %.3g)\n",
               bes[k]->name, dolly ? " (dolly)" : "", checked, worst, gmax);
        CHECK(bad == 0 && gmax > 0, "%s%s: every camera correction's gradient within 5%% of FD of the loss (%d bad of %d)",
              bes[k]->name, dolly ? " (dolly)" : "", bad, checked);
        /* trained alone (the nets' learning rate 0 is not available; both
         * train): the loss at a fixed batch falls */
        double la, lb;
        nc_nerf_train_step(n, 9, 0.0f, &la, &lf);
        for (uint32_t st = 10; st < 40; st++)
            nc_nerf_train_step(n, st, 5e-3f, &lb, &lf);
        nc_nerf_train_step(n, 9, 0.0f, &lb, &lf);
        CHECK(lb < la, "%s%s: training with refinement lowers the loss (%.5f -> %.5f)", bes[k]->name,
              dolly ? " (dolly)" : "", la, lb);
        free(corr);
        free(g);
        nc_nerf_destroy(n);
    }
}

/* The dolly needs a pivot where the optical axes meet: cameras that all
 * look the same way (a rig slid sideways, axes parallel) are refused with
 * one line saying so; the same cameras without the dolly are accepted. */
static void test_dolly_refusal(nc_backend *be, const float *cams, int ncam, int w, int h, const float *img)
{
    float *par = malloc(sizeof(float) * (size_t)ncam * NC_CAM_FLOATS);
    memcpy(par, cams, sizeof(float) * (size_t)ncam * NC_CAM_FLOATS);
    for (int i = 0; i < ncam; i++) {
        float *m = par + (size_t)i * NC_CAM_FLOATS + 4; /* camera to world, 3 x 4: identity, slid along x */
        const float row[3][4] = {{1, 0, 0, 0.2f * (float)i - 0.5f}, {0, 1, 0, 0.1f}, {0, 0, 1, 4.0f}};
        memcpy(m, row, sizeof row);
    }
    nc_nerf_config cfg;
    cam_test_config(&cfg, 37);
    for (int dolly = 0; dolly < 2; dolly++) {
        cfg.cam_dolly = (float)dolly;
        nc_nerf *n;
        CHECK(nc_nerf_create(be, &cfg, &n) == NC_OK, "%s", nc_last_error());
        nc_status st = nc_nerf_set_data(n, par, ncam, w, h, 4, img);
        const char *msg = nc_last_error();
        if (dolly)
            CHECK(st != NC_OK && strstr(msg, "cam_dolly") && strstr(msg, "parallel") && !strchr(msg, '\n'),
                  "parallel optical axes with the dolly: refused in one line (%s)", st == NC_OK ? "accepted" : msg);
        else
            CHECK(st == NC_OK, "the same cameras without the dolly are accepted (%s)", st == NC_OK ? "ok" : msg);
        nc_nerf_destroy(n);
    }
    free(par);
}

/* The cameras' rate halved every cam_lr_half steps after cam_start: two
 * models alike but for it (1 step, and none), their first update at step 3
 * from zero corrections: the decayed one moves exactly 2^-3 as far (Adam's
 * step scales with its rate, and a power of two scales without rounding). */
static void test_cam_decay(nc_backend **bes, const float *cams, int ncam, int w, int h, const float *img)
{
    nc_nerf_config cfg;
    cam_test_config(&cfg, 29);
    size_t nk = (size_t)ncam * NC_CORR_FLOATS;
    for (int k = 0; k < 2; k++) {
        float *c[2];
        for (int d = 0; d < 2; d++) {
            nc_nerf *n;
            cfg.cam_lr_half = d ? 1.0f : 0.0f;
            CHECK(nc_nerf_create(bes[k], &cfg, &n) == NC_OK, "%s", nc_last_error());
            CHECK(nc_nerf_set_data(n, cams, ncam, w, h, 4, img) == NC_OK, "%s", nc_last_error());
            float sb = 0.5f;
            bes[k]->buf_write(n->coarse->b[n->coarse->desc.outputs[0]], 0, 4, &sb);
            double lc, lf;
            CHECK(nc_nerf_train_step(n, 3, 5e-3f, &lc, &lf) == NC_OK, "%s", nc_last_error());
            c[d] = malloc(sizeof(float) * nk);
            bes[k]->buf_read(n->cam_corr, 0, sizeof(float) * nk, c[d]);
            nc_nerf_destroy(n);
        }
        int same = 1, moved = 0;
        for (size_t e = 0; e < nk; e++) {
            same &= c[1][e] == 0.125f * c[0][e];
            moved += c[0][e] != 0.0f;
        }
        CHECK(same && moved > 0, "%s: halved every step, the cameras' first update at step 3 is 2^-3 of the undecayed "
              "one (%d corrections moved)", bes[k]->name, moved);
        free(c[0]);
        free(c[1]);
    }
}

int main(void)
{
    nc_backend *bes[2] = {th_open_cl(NULL, 0), th_open_ref()};
    nc_nerf_config cfg;
    nc_nerf_config_paper(&cfg);
    cfg.n_rays = 64;
    cfg.random_bg = 1;
    cfg.seed = 17;
    enum { NCAM = 3, W = 12, H = 9 };
    float cams[NCAM * NC_CAM_FLOATS], *img = malloc(sizeof(float) * NCAM * W * H * 4);
    make_data(cams, NCAM, W, H, img);
    { /* a camera off backend.h's layout is refused, not trained on */
        nc_nerf *nb;
        CHECK(nc_nerf_create(bes[1], &cfg, &nb) == NC_OK, "%s", nc_last_error());
        float bad[NCAM * NC_CAM_FLOATS];
        for (int t = 0; t < 3; t++) {
            memcpy(bad, cams, sizeof bad);
            bad[NC_CAM_FLOATS + (t == 0 ? 16 : t == 1 ? 20 : 1)] = t == 0 ? 0.5f : t == 1 ? NAN : 0.0f;
            CHECK(nc_nerf_set_data(nb, bad, NCAM, W, H, 4, img) != NC_OK && strstr(nc_last_error(), "camera 1"),
                  "a camera with %s is refused: %s", t == 0 ? "distortion flag 0.5" : t == 1 ? "a NaN coefficient" : "fy 0",
                  nc_last_error());
        }
        CHECK(nc_nerf_set_data(nb, cams, NCAM, W, H, 4, img) == NC_OK, "the test's cameras are accepted: %s", nc_last_error());
        nc_nerf_destroy(nb);
    }
    test_cam_grad(bes, cams, NCAM, W, H, img);
    test_dolly_refusal(bes[1], cams, NCAM, W, H, img);
    test_cam_decay(bes, cams, NCAM, W, H, img);
    test_cam_gauge(bes, cams, NCAM, W, H, img);
    nc_nerf *n[2];
    double lc[2][2], lf[2][2];
    float *grad_c[2], *grad_f[2], *par_c[2], *par_f[2], *p0_c[2], *p0_f[2];
    for (int k = 0; k < 2; k++) {
        CHECK(nc_nerf_create(bes[k], &cfg, &n[k]) == NC_OK, "%s", nc_last_error());
        CHECK(nc_nerf_set_data(n[k], cams, NCAM, W, H, 4, img) == NC_OK, "%s", nc_last_error());
        /* torch init leaves the trunk's output small, so sigma is about its bias;
         * a positive bias keeps the density path (and its gradients) alive */
        float sb = 0.5f;
        bes[k]->buf_write(n[k]->coarse->b[n[k]->coarse->desc.outputs[0]], 0, 4, &sb);
        bes[k]->buf_write(n[k]->fine->b[n[k]->fine->desc.outputs[0]], 0, 4, &sb);
        size_t np = n[k]->coarse->n_params;
        p0_c[k] = read_all(n[k]->coarse->params, np);
        p0_f[k] = read_all(n[k]->fine->params, np);
        CHECK(nc_nerf_train_step(n[k], 0, 5e-4f, &lc[k][0], &lf[k][0]) == NC_OK, "%s", nc_last_error());
        grad_c[k] = read_all(n[k]->coarse->grads, np);
        grad_f[k] = read_all(n[k]->fine->grads, np);
        par_c[k] = read_all(n[k]->coarse->params, np);
        par_f[k] = read_all(n[k]->fine->params, np);
        CHECK(nc_nerf_train_step(n[k], 1, 5e-4f, &lc[k][1], &lf[k][1]) == NC_OK, "%s", nc_last_error());
        printf("%s: step 0 mse coarse %.7f fine %.7f, step 1 coarse %.7f fine %.7f\n", bes[k]->name,
               lc[k][0], lf[k][0], lc[k][1], lf[k][1]);
    }
    CHECK(lc[0][0] != lf[0][0] && lc[0][1] < lc[0][0], "coarse and fine differ, and the loss falls");
    for (int s = 0; s < 2; s++) {
        CHECK(fabs(lc[0][s] - lc[1][s]) <= 1e-5 * lc[1][s] + 1e-7, "step %d coarse loss %.8g vs reference %.8g", s, lc[0][s], lc[1][s]);
        CHECK(fabs(lf[0][s] - lf[1][s]) <= 1e-4 * lf[1][s] + 1e-7, "step %d fine loss %.8g vs reference %.8g", s, lf[0][s], lf[1][s]);
    }
    /* the parameter blob has one layout on every backend (1 KiB alignment),
     * so checkpoints move between them */
    CHECK(n[0]->coarse->n_params == n[1]->coarse->n_params, "same parameter layout on both backends");
    const nc_mlp_desc *d = &n[1]->coarse->desc;
    int okg = 1, okp = 1;
    for (int j = 0; j < d->n_layers; j++) {
        size_t wn = (size_t)nc_mlp_layer_in_dim(d, j) * d->layers[j].out, bn = (size_t)d->layers[j].out;
        for (int net = 0; net < 2; net++) {
            float **g = net ? grad_f : grad_c, **p = net ? par_f : par_c, **p0 = net ? p0_f : p0_c;
            nc_mlp *m0 = net ? n[0]->fine : n[0]->coarse, *m1 = net ? n[1]->fine : n[1]->coarse;
            /* Per element, |a - b| <= f rms(b) + 1e-3 |b|, f by how much float
             * noise each part of the net amplifies (measured at this seed, worst
             * element over the tensor, in rms of the tensor; bound = ~3x that):
             * - layers 9-11, the colour branch and output heads: 1e-5 of rms
             *   (f 1e-4): float rounding of short dot products;
             * - layer 8, the first layer after the trunk: 1e-3 (f 1e-2);
             * - the trunk, layers 0-7: 0.02-0.1 of rms, and 0.78 at the fine
             *   net's skip layer 5 (f 2): at torch init the back-propagated
             *   W^T dz cancels strongly (layer 6 -> 5 turns an NMSE of 1e-6 into
             *   5e-4, on both backends consistently with their own inputs,
             *   checked to 1e-14), so float noise is amplified, not a fault.
             * Each layer's backward is held tightly by ops-linear_bwd, grad and
             * mlp; here the bounds are the pipeline's.  NMSE as before. */
            double f = j >= 9 ? 1e-4 : j == 8 ? 1e-2 : 2.0, bound = j >= 8 ? 1e-5 : 3e-3;
            okg &= cmp_rms("dw", g[0] + m0->w_off[j], g[1] + m1->w_off[j], wn, f, 1e-3, bound);
            okg &= cmp_rms("db", g[0] + m0->b_off[j], g[1] + m1->b_off[j], bn, f, 1e-3, bound);
            /* Adam: each backend's first step from its own gradient, element
             * by element (a wrong sign or scale fails here), then across the
             * backends: equal where the gradients' signs agree; a flip only
             * where the reference's gradient is within the tensor's noise */
            double rms_w, rms_b;
            max_err_rms(g[0] + m0->w_off[j], g[1] + m1->w_off[j], wn, &rms_w);
            max_err_rms(g[0] + m0->b_off[j], g[1] + m1->b_off[j], bn, &rms_b);
            for (int k = 0; k < 2; k++) {
                nc_mlp *mk = k ? m1 : m0;
                okp &= adam_first_step("w", p0[k] + mk->w_off[j], g[k] + mk->w_off[j], p[k] + mk->w_off[j], wn, 5e-4, 1e-7);
                okp &= adam_first_step("b", p0[k] + mk->b_off[j], g[k] + mk->b_off[j], p[k] + mk->b_off[j], bn, 5e-4, 1e-7);
            }
            okp &= adam_across("w", p0[0] + m0->w_off[j], p0[1] + m1->w_off[j], p[0] + m0->w_off[j], p[1] + m1->w_off[j],
                               g[0] + m0->w_off[j], g[1] + m1->w_off[j], wn, 5e-4, 1e-7, f * rms_w);
            okp &= adam_across("b", p0[0] + m0->b_off[j], p0[1] + m1->b_off[j], p[0] + m0->b_off[j], p[1] + m1->b_off[j],
                               g[0] + m0->b_off[j], g[1] + m1->b_off[j], bn, 5e-4, 1e-7, f * rms_b);
        }
    }
    CHECK(okg, "gradients of both networks (step 0): OpenCL vs reference");
    CHECK(okp, "weights after the first Adam step: OpenCL vs reference");
    /* render the first camera on both */
    float *rgb[2], *dep[2];
    for (int k = 0; k < 2; k++) {
        rgb[k] = malloc(sizeof(float) * W * H * 3);
        dep[k] = malloc(sizeof(float) * W * H);
        CHECK(nc_nerf_render(n[k], cams, W, H, rgb[k], dep[k], NULL) == NC_OK, "%s", nc_last_error());
    }
    CHECK(th_compare_f32("render rgb", rgb[0], rgb[1], W * H * 3, 1e-4, 1e-3, 1e-8), "rendered view: OpenCL vs reference");
    CHECK(th_compare_f32("render depth", dep[0], dep[1], W * H, 1e-3, 1e-3, 1e-8), "rendered depth: OpenCL vs reference");
    render_subset(n[0], cams, W, H, "two nets, OpenCL");
    test_fast(bes, cams, NCAM, W, H, img, 0);
    test_fast(bes, cams, NCAM, W, H, img, 1);
    test_fast(bes, cams, NCAM, W, H, img, 2);
    for (int k = 0; k < 2; k++) {
        free(rgb[k]); free(dep[k]); free(grad_c[k]); free(grad_f[k]); free(par_c[k]); free(par_f[k]);
        free(p0_c[k]); free(p0_f[k]);
        nc_nerf_destroy(n[k]);
        nc_backend_destroy(bes[k]);
    }
    free(img);
    return th_finish("test_nerf");
}
