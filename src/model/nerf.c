/* The NeRF pipeline; see include/nerfcl/nerf.h. */
#include "../core/vec3.h"
#include "nerfcl/nerf.h"

#include <limits.h>
#include <math.h>

#include "nerfcl/rng.h"
#include "nerf_dist.h"

#include <stdlib.h>
#include <string.h>

void nc_nerf_config_paper(nc_nerf_config *c)
{
    memset(c, 0, sizeof *c);
    c->n_rays = 4096;
    c->chunk = 1024; /* passes of 1024 rays keep the fine net in about 5 GB */
    c->n_coarse = 64;
    c->n_fine = 128;
    c->pos_freqs = 10;
    c->dir_freqs = 4;
    c->include_input = 1;
    c->net = (nc_nerf_net_config){8, 256, 5, 0, 0, 1, 128, NC_ACT_RELU, 0, 0};
    c->near = 2.0f;
    c->far = 6.0f;
    c->bg[0] = c->bg[1] = c->bg[2] = 1.0f;
    c->last_delta = 1e10f;
    c->pixel_offset = 0.5f;
    c->beta1 = 0.9f;
    c->beta2 = 0.999f;
    c->adam_eps = 1e-7f;
    c->seed = 0;
    c->precrop_iters = 500; /* the released code's Blender setting */
    c->precrop_frac = 0.5f;
    /* camera refinement when asked (off here): from step 100; the rate,
     * penalty, decay, coarse to fine and the focal's rate from the capture
     * (trainer.c), else nerf.h's nc_nerf_cam_* */
    c->cam_start = 100;
    c->cam_lr_scale = -1.0f;
    c->cam_l2 = -1.0f;
    c->cam_lr_half = -1.0f;
    c->cam_focal_rate = -1.0f;
    c->cam_c2f = -1;
    c->cam_c2f_from = 2.0f;
    c->cam_gauge = 0;
    c->cam_dolly = -1.0f;
}

static nc_encode_params enc_pos(const nc_nerf *n, int rows)
{
    nc_encode_params p = {rows, 3, n->cfg.pos_freqs, n->cfg.include_input, 0, NC_ENC_FREQ};
    return p;
}
static nc_encode_params enc_dir(const nc_nerf *n, int rows)
{
    nc_encode_params p = {rows, 3, n->cfg.dir_freqs, n->cfg.include_input, 0, (nc_enc_kind)n->cfg.dir_enc};
    return p;
}
static int pos_dim(const nc_nerf_config *c)
{
    if (c->pos_enc == NC_POS_HASH)
        return c->hash_levels * c->hash_feats;
    return nc_encode_out_dim(&(nc_encode_params){1, 3, c->pos_freqs, c->include_input, 0, NC_ENC_FREQ});
}

static void grid_release(struct nc_nerf_grid *g)
{
    nc_buf_release(g->table);
    nc_buf_release(g->grad);
    nc_buf_release(g->m);
    nc_buf_release(g->v);
}

/* a hash grid's table (uniform in +-init from Philox(seed, entry)), gradient and moments */
static nc_status grid_create(nc_backend *be, const nc_hash_params *hp, uint64_t seed, float init,
                             struct nc_nerf_grid *g)
{
    size_t nt = nc_hash_table_floats(hp);
    NC_CHECK(be->buf_alloc(be, nt * 4, &g->table));
    NC_CHECK(be->buf_alloc(be, nt * 4, &g->grad));
    NC_CHECK(be->buf_alloc(be, nt * 4, &g->m));
    NC_CHECK(be->buf_alloc(be, nt * 4, &g->v));
    NC_CHECK(be->buf_fill0(g->m));
    NC_CHECK(be->buf_fill0(g->v));
    float *h = malloc(nt * 4);
    if (!h)
        return nc_set_error(NC_ERR_NOMEM, "hash grid: out of host memory");
    for (size_t e = 0; e < nt; e++)
        h[e] = init * (2.0f * nc_rng_uniform(seed, (uint32_t)e, (uint32_t)(e >> 32), NC_RNG_INIT, 7) - 1.0f);
    nc_status s = be->buf_write(g->table, 0, nt * 4, h);
    free(h);
    return s;
}

static void net_release(struct nc_nerf_net *t)
{
    grid_release(&t->grid);
    for (int i = 0; i < NC_NERF_MAX_PASSES; i++)
        nc_buf_release(t->loss_slot[i]);
    nc_buf *all[] = {t->m, t->v, t->t, t->delta, t->start, t->count, t->enc_pos, t->enc_dir,
                     t->rgb, t->acc, t->depth, t->w, t->g_rgb, t->loss, t->live, t->cstart, t->rows,
                     t->spare[0], t->spare[1], t->spare[2], t->spare[3], t->seg_start, t->seg_rel,
                     t->seg_count, t->state};
    for (size_t i = 0; i < sizeof all / sizeof all[0]; i++)
        nc_buf_release(all[i]);
    free(t->h_seg);
    free(t->h_segn);
    free(t->h_count);
    free(t->h_rel);
    free(t->h_state);
}

/* a round's first row: a multiple of this, so that every per-sample buffer's
 * view from it starts on the device's view alignment */
static size_t round_align(const nc_backend *be) { return be->view_align / 4 > 1 ? be->view_align / 4 : 1; }

/* a net's Adam moments (zeroed, params floats each) and its buffers for R
 * rays of up to S samples, with one loss slot per pass; rounds: its forward
 * runs in rounds (S holds their alignment's slack) */
static nc_status net_alloc(nc_nerf *n, struct nc_nerf_net *t, size_t params, size_t R, size_t S, int rounds)
{
    nc_backend *be = n->be;
    const nc_nerf_net_config *net = &n->cfg.net;
    struct {
        nc_buf **b;
        size_t bytes;
    } want[] = {{&t->m, 4 * params}, {&t->v, 4 * params}, {&t->t, 4 * S}, {&t->delta, 4 * S},
                {&t->start, 4 * R}, {&t->count, 4 * R}, {&t->enc_pos, 4 * S * net->pos_dim},
                {&t->enc_dir, 4 * S * net->dir_dim}, {&t->rgb, 12 * R}, {&t->acc, 4 * R},
                {&t->depth, 4 * R}, {&t->w, 4 * S}, {&t->g_rgb, 12 * R},
                {&t->loss, be->view_align * n->n_passes}};
    for (size_t i = 0; i < sizeof want / sizeof want[0]; i++)
        NC_CHECK(be->buf_alloc(be, want[i].bytes, want[i].b));
    NC_CHECK(be->buf_fill0(t->m));
    NC_CHECK(be->buf_fill0(t->v));
    for (int i = 0; i < n->n_passes; i++)
        NC_CHECK(be->buf_view(t->loss, be->view_align * i, 4, &t->loss_slot[i]));
    if (n->cfg.t_eps > 0 && !n->cfg.keep_dead) { /* the backward's compaction (compact_live) */
        size_t spare[4] = {4 * S, 4 * S, 4 * S * net->pos_dim, net->view_dep ? 4 * S * net->dir_dim : 0};
        NC_CHECK(be->buf_alloc(be, 4 * R, &t->live));
        NC_CHECK(be->buf_alloc(be, 4 * R, &t->cstart));
        NC_CHECK(be->buf_alloc(be, 4 * S, &t->rows));
        for (int i = 0; i < 4; i++)
            if (spare[i])
                NC_CHECK(be->buf_alloc(be, spare[i], &t->spare[i]));
        if (!n->h_live) { /* sized for the larger net (the fine one comes second) */
            n->h_live = malloc(4 * R);
            n->h_cstart = malloc(4 * R);
            n->h_ostart = malloc(4 * R);
        }
        free(n->h_rows);
        n->h_rows = malloc(4 * S);
        if (!n->h_live || !n->h_cstart || !n->h_ostart || !n->h_rows)
            return nc_set_error(NC_ERR_NOMEM, "nerf: out of host memory");
    }
    t->cap = (long)S;
    if (rounds) { /* the forward in rounds (net_forward_rounds) */
        nc_buf **seg[3] = {&t->seg_start, &t->seg_rel, &t->seg_count};
        for (int i = 0; i < 3; i++)
            NC_CHECK(be->buf_alloc(be, 4 * R, seg[i]));
        NC_CHECK(be->buf_alloc(be, 32 * R, &t->state));
        t->h_seg = malloc(4 * R * NC_NERF_MAX_ROUNDS);
        t->h_segn = malloc(4 * R * NC_NERF_MAX_ROUNDS);
        t->h_count = malloc(4 * R);
        t->h_rel = malloc(4 * R);
        t->h_state = malloc(32 * R);
        if (!t->h_seg || !t->h_segn || !t->h_count || !t->h_rel || !t->h_state)
            return nc_set_error(NC_ERR_NOMEM, "nerf: out of host memory");
    }
    return NC_OK;
}

void nc_nerf_destroy(nc_nerf *n)
{
    if (!n)
        return;
    nc_mlp_destroy(n->coarse);
    nc_mlp_destroy(n->fine);
    for (int k = 0; k < 2; k++)
        net_release(&n->net[k]);
    nc_buf_release(n->occ_density);
    nc_buf_release(n->occ);
    nc_buf_release(n->visited);
    nc_buf_release(n->probe_dir);
    nc_buf_release(n->ray_viewdir);
    nc_buf_release(n->grad_bad);
    nc_nerf_dist_free(n);
    free(n->h_count);
    free(n->cam_centre);
    free(n->h_corr);
    free(n->h_start);
    free(n->h_visited);
    free(n->h_live);
    free(n->h_cstart);
    free(n->h_ostart);
    free(n->h_rows);
    nc_buf *all[] = {n->cams, n->images, n->origins, n->dirs, n->near, n->far, n->pix, n->target,
                     n->bg, n->xyz, n->viewdir, n->render_cam, n->cams_base, n->cam_corr, n->cam_grad,
                     n->cam_m, n->cam_v, n->g_cams, n->g_xyz, n->g_xyz2, n->g_origins, n->g_dirs,
                     n->g_vd, n->g_ray_viewdir};
    for (size_t i = 0; i < sizeof all / sizeof all[0]; i++)
        nc_buf_release(all[i]);
    free(n);
}

static void choose_modules(nc_nerf *n);

nc_status nc_nerf_create(nc_backend *be, const nc_nerf_config *c, nc_nerf **out)
{
    if (c->n_rays < 1 || c->n_coarse < 3 || c->n_fine < 0)
        return nc_set_error(NC_ERR_INVALID, "nerf: need n_rays >= 1, n_coarse >= 3, n_fine >= 0");
    if (c->cam_gauge < 0 || c->cam_gauge > 2)
        return nc_set_error(NC_ERR_INVALID, "nerf: cam_gauge is 0 (free), 1 (rigid) or 2 (rigid and scale), not %d",
                            c->cam_gauge);
    if (!isfinite(c->cam_dolly))
        return nc_set_error(NC_ERR_INVALID, "nerf: cam_dolly is a rate (0: no dolly), not %g", (double)c->cam_dolly);
    int chunk = c->chunk > 0 && c->chunk < c->n_rays ? c->chunk : c->n_rays;
    if ((c->n_rays + chunk - 1) / chunk > NC_NERF_MAX_PASSES)
        return nc_set_error(NC_ERR_INVALID, "nerf: %d rays in chunks of %d is more than %d passes",
                            c->n_rays, chunk, NC_NERF_MAX_PASSES);
    nc_nerf *n = calloc(1, sizeof *n);
    if (!n)
        return nc_set_error(NC_ERR_NOMEM, "out of host memory");
    n->cfg = *c;
    n->cfg.chunk = chunk;
    choose_modules(n);
    n->n_passes = (c->n_rays + chunk - 1) / chunk;
    n->debug_nan_step = -1;
    n->be = be;
    nc_nerf_net_config net = c->net;
    int hashed = c->pos_enc == NC_POS_HASH;
    if (hashed) {
        if (c->hash_levels < 1 || c->hash_levels > NC_HASH_MAX_LEVELS || c->hash_feats < 1 || c->hash_feats > 8 ||
            c->hash_log2_size < 4 || c->hash_log2_size > 24 || c->hash_base_res < 1 ||
            c->hash_max_res < c->hash_base_res || !(c->box_size > 0)) {
            free(n);
            return nc_set_error(NC_ERR_INVALID, "nerf: hash grid needs 1..%d levels, 1..8 features, log2 size "
                                "4..24, 1 <= base_res <= max_res and box_size > 0", NC_HASH_MAX_LEVELS);
        }
        nc_hash_params *hp = &n->hash;
        hp->levels = c->hash_levels;
        hp->feats = c->hash_feats;
        hp->log2_size = c->hash_log2_size;
        double growth = c->hash_levels > 1 ? exp((log((double)c->hash_max_res) - log((double)c->hash_base_res)) /
                                                 (c->hash_levels - 1)) : 1.0;
        nc_hash_init_res(hp, c->hash_base_res, growth);
        memcpy(hp->box_min, c->box_min, sizeof hp->box_min);
        hp->box_size = c->box_size;
    }
    if (c->dir_enc == NC_ENC_SH && (c->dir_freqs < 1 || c->dir_freqs > 4)) {
        free(n);
        return nc_set_error(NC_ERR_INVALID, "nerf: the SH direction encoding takes degree (dir_freqs) 1..4");
    }
    net.pos_dim = pos_dim(c);
    net.dir_dim = nc_encode_out_dim(&(nc_encode_params){1, 3, c->dir_freqs, c->include_input, 0, (nc_enc_kind)c->dir_enc});
    n->cfg.net = net;
    nc_mlp_desc d;
    nc_status s;
    size_t R = (size_t)chunk, Sc = R * c->n_coarse, Sf = R * (c->n_coarse + c->n_fine);
    size_t Smax = c->n_fine ? Sf : Sc;
    /* the last net's forward in rounds: each round's rows start aligned for
     * views, so its per-sample buffers hold that much slack */
    int rounds = c->t_eps > 0 && !c->keep_dead && !c->fwd_all;
    size_t slack = rounds ? NC_NERF_MAX_ROUNDS * round_align(be) : 0;
#define TRY(x) do { if ((s = (x)) != NC_OK) goto fail; } while (0)
#define BUF(field, bytes) TRY(be->buf_alloc(be, (bytes), &n->field))
    TRY(nc_mlp_desc_nerf(&net, &d));
    TRY(nc_mlp_create(be, &d, (int)(Sc + (c->n_fine ? 0 : slack)), c->seed, hashed || c->refine_cams, &n->coarse));
    if (c->n_fine)
        TRY(nc_mlp_create(be, &d, (int)(Sf + slack), c->seed + 1, hashed || c->refine_cams, &n->fine));
    if (hashed) {
        TRY(grid_create(be, &n->hash, c->seed + 2, c->hash_init, &n->net[0].grid));
        if (c->n_fine)
            TRY(grid_create(be, &n->hash, c->seed + 3, c->hash_init, &n->net[1].grid));
    }
    TRY(net_alloc(n, &n->net[0], n->coarse->n_params, R, Sc + (c->n_fine ? 0 : slack), rounds && !c->n_fine));
    if (c->n_fine)
        TRY(net_alloc(n, &n->net[1], n->fine->n_params, R, Sf + slack, rounds));
    BUF(origins, 12 * R);
    BUF(dirs, 12 * R);
    BUF(near, 4 * R);
    BUF(far, 4 * R);
    BUF(pix, 4 * R);
    BUF(target, 12 * R);
    BUF(bg, 12 * R);
    BUF(xyz, 12 * Smax);
    BUF(viewdir, 12 * Smax);
    BUF(render_cam, 4 * NC_CAM_FLOATS);
    if (c->nan_skip)
        BUF(grad_bad, 4);
    if (c->refine_cams) { /* the cameras' backward: sample and ray gradients */
        BUF(g_xyz, 12 * Smax);
        BUF(g_xyz2, 12 * Smax);
        BUF(g_origins, 12 * R);
        BUF(g_dirs, 12 * R);
        BUF(g_vd, 12 * Smax);
        if (c->ndc_near > 0)
            BUF(g_ray_viewdir, 12 * R);
    }
    if (c->ndc_near > 0)
        BUF(ray_viewdir, 12 * R);
    if (c->contract && c->ndc_near > 0) {
        s = nc_set_error(NC_ERR_INVALID, "nerf: contract and NDC rays exclude each other (NDC space is bounded)");
        goto fail;
    }
    if (c->occ_res > 0) {
        if (c->n_fine || c->occ_res > 256 || !(c->box_size > 0) || c->occ_every < 1 || !(c->occ_decay > 0)) {
            s = nc_set_error(NC_ERR_INVALID, "nerf: the occupancy grid needs n_fine = 0, occ_res <= 256, "
                                             "box_size > 0, occ_every >= 1 and occ_decay > 0");
            goto fail;
        }
        size_t G3 = (size_t)c->occ_res * c->occ_res * c->occ_res;
        n->march_dt = c->march_dt > 0 ? c->march_dt : c->box_size * 1.7320508f / 256.0f;
        /* contracted: march_cand candidates (0: n_coarse, so that the cap never cuts a ray short of
         * the background) at mip-NeRF 360's
         * spacing; the inner ball's step, 2 / candidates, sets the threshold */
        n->march_cand = c->march_cand > 0 ? c->march_cand : c->n_coarse;
        if (c->contract)
            n->march_dt = 2.0f / (float)n->march_cand;
        BUF(occ_density, 4 * G3);
        BUF(occ, 4 * G3);
        BUF(visited, 4 * R);
        n->h_count = malloc(4 * R);
        n->h_start = malloc(4 * R);
        n->h_visited = malloc(4 * R);
        /* never probed: density -1, occupied */
        float *dh = malloc(4 * G3);
        int32_t *oh = malloc(4 * G3);
        if (!dh || !oh || !n->h_count || !n->h_start || !n->h_visited) {
            free(dh);
            free(oh);
            s = nc_set_error(NC_ERR_NOMEM, "nerf: out of host memory");
            goto fail;
        }
        for (size_t q = 0; q < G3; q++) {
            dh[q] = -1.0f;
            oh[q] = 1;
        }
        s = be->buf_write(n->occ_density, 0, 4 * G3, dh);
        if (s == NC_OK)
            s = be->buf_write(n->occ, 0, 4 * G3, oh);
        free(dh);
        free(oh);
        if (s != NC_OK)
            goto fail;
        /* probes per update: at most 32768 and what the coarse net holds */
        n->occ_probe = (int)(G3 < 32768 ? G3 : 32768);
        if ((size_t)n->occ_probe > Sc)
            n->occ_probe = (int)Sc;
        n->occ_slices = (int)((G3 + n->occ_probe - 1) / n->occ_probe);
        BUF(probe_dir, 12 * (size_t)n->occ_probe);
        float *pd = malloc(12 * (size_t)n->occ_probe);
        for (int q = 0; pd && q < n->occ_probe; q++) {
            pd[3 * q] = pd[3 * q + 1] = 0.0f;
            pd[3 * q + 2] = -1.0f; /* density does not depend on it */
        }
        s = pd ? be->buf_write(n->probe_dir, 0, 12 * (size_t)n->occ_probe, pd) : NC_ERR_NOMEM;
        free(pd);
        if (s != NC_OK)
            goto fail;
    }
    if (c->n_fine) {
        /* the fine layout is fixed: every ray n_coarse + n_fine samples */
        int32_t *st = malloc(4 * R), *ct = malloc(4 * R);
        int per = c->n_coarse + c->n_fine;
        for (size_t r = 0; r < R; r++) {
            st[r] = (int32_t)(r * per);
            ct[r] = per;
        }
        s = be->buf_write(n->net[1].start, 0, 4 * R, st);
        if (s == NC_OK)
            s = be->buf_write(n->net[1].count, 0, 4 * R, ct);
        free(st);
        free(ct);
        if (s != NC_OK)
            goto fail;
    }
#undef BUF
#undef TRY
    /* the registry of trainable sets, in checkpoint order */
    static const char *tn[2][2][3] = {{{"coarse.params", "coarse.adam_m", "coarse.adam_v"},
                                       {"coarse.grid", "coarse.grid_adam_m", "coarse.grid_adam_v"}},
                                      {{"fine.params", "fine.adam_m", "fine.adam_v"},
                                       {"fine.grid", "fine.grid_adam_m", "fine.grid_adam_v"}}};
    static const char *sn[2][2] = {{"coarse.mlp", "coarse.grid"}, {"fine.mlp", "fine.grid"}};
    nc_mlp *nets[2] = {n->coarse, n->fine};
    for (int k = 0; k < 2; k++) {
        if (!nets[k])
            continue;
        struct nc_nerf_grid *g = &n->net[k].grid;
        nc_nerf_param_set mlp = {sn[k][0], {tn[k][0][0], tn[k][0][1], tn[k][0][2]}, nets[k]->params,
                                 nets[k]->grads, n->net[k].m, n->net[k].v, nets[k]->n_params, 1.0f, 0, 0};
        n->sets[n->n_sets++] = mlp;
        if (g->table) {
            nc_nerf_param_set gs = {sn[k][1], {tn[k][1][0], tn[k][1][1], tn[k][1][2]}, g->table, g->grad, g->m, g->v,
                                    nc_hash_table_floats(&n->hash), 1.0f, 0, 0};
            n->sets[n->n_sets++] = gs;
        }
    }
    *out = n;
    return NC_OK;
fail:
    nc_nerf_destroy(n);
    return s;
}

/* The dolly's pivot: the point nearest every camera's optical axis
 * (nc_axes_focus, double).  Axes nc_axes_focus finds parallel are refused;
 * a forward-facing capture's usually pass (they meet far ahead), but the
 * trainer never chooses the dolly there (the focal is held). */
static nc_status cam_pivot(const float *cams, int n_cams, float *pivot)
{
    double *m = malloc(sizeof(double) * 12 * (size_t)(n_cams > 0 ? n_cams : 1)), x[3];
    if (!m)
        return nc_set_error(NC_ERR_NOMEM, "nerf: out of memory for %d cameras", n_cams);
    for (int i = 0; i < n_cams; i++)
        for (int k = 0; k < 12; k++)
            m[12 * (size_t)i + k] = cams[(size_t)i * NC_CAM_FLOATS + 4 + k];
    int met = nc_axes_focus(m, n_cams, x);
    free(m);
    if (!met)
        return nc_set_error(NC_ERR_INVALID, "nerf: cam_dolly needs cameras whose optical axes meet (an inward-facing "
                            "capture); these %d are nearly parallel", n_cams);
    for (int k = 0; k < 3; k++)
        pivot[k] = (float)x[k];
    return NC_OK;
}

double nc_nerf_focal_scale(const nc_nerf_config *c, const float *corr)
{
    return exp((double)nc_nerf_focal_rate(c) * corr[6] + (double)nc_nerf_cam_dolly(c) * corr[7]);
}

double nc_nerf_dolly_scale(const nc_nerf_config *c, const float *corr)
{
    return exp((double)nc_nerf_cam_dolly(c) * corr[7]);
}

/* the camera corrections' parameters as this model applies them */
static nc_cam_correct_params cam_params(const nc_nerf *n)
{
    const nc_nerf_config *c = &n->cfg;
    nc_cam_correct_params p = {n->n_cams, 1, nc_nerf_cam_l2(c), nc_nerf_focal_rate(c), nc_nerf_cam_dolly(c),
                               {n->cam_pivot[0], n->cam_pivot[1], n->cam_pivot[2]}};
    return p;
}

nc_status nc_nerf_set_window(nc_nerf *n, int x0, int y0, int w, int h)
{
    if (w == 0) {
        memset(n->pix_win, 0, sizeof n->pix_win);
        return NC_OK;
    }
    if (x0 < 0 || y0 < 0 || w < 1 || h < 1 || x0 + w > n->img_w || y0 + h > n->img_h)
        return nc_set_error(NC_ERR_INVALID, "nerf: the window %dx%d at (%d, %d) is not inside the %dx%d views", w, h,
                            x0, y0, n->img_w, n->img_h);
    int v[4] = {x0, y0, w, h};
    memcpy(n->pix_win, v, sizeof v);
    return NC_OK;
}

nc_status nc_nerf_set_data(nc_nerf *n, const float *cams, int n_cams, int w, int h, int channels,
                           const float *images)
{
    nc_backend *be = n->be;
    if (channels != 3 && channels != 4)
        return nc_set_error(NC_ERR_INVALID, "nerf: images need 3 or 4 channels, not %d", channels);
    if (n->cams_base)
        return nc_set_error(NC_ERR_INVALID, "nerf: the training views of a model refining its cameras are set once");
    for (int i = 0; i < n_cams; i++) { /* a camera as backend.h lays it out, or an error */
        const float *c = cams + (size_t)i * NC_CAM_FLOATS;
        for (int k = 0; k < NC_CAM_FLOATS; k++)
            if (!isfinite(c[k]))
                return nc_set_error(NC_ERR_INVALID, "nerf: camera %d: float %d is not finite", i, k);
        if (!(c[0] > 0 && c[1] > 0) || (c[16] != 0.0f && c[16] != 1.0f))
            return nc_set_error(NC_ERR_INVALID, "nerf: camera %d: focal lengths %g, %g (must be > 0) and distortion "
                                "flag %g (0 or 1)", i, (double)c[0], (double)c[1], (double)c[16]);
    }
    nc_buf_release(n->cams);
    nc_buf_release(n->images);
    n->cams = n->images = NULL;
    size_t ib = (size_t)n_cams * w * h * channels * sizeof(float), cb = (size_t)n_cams * NC_CAM_FLOATS * sizeof(float);
    NC_CHECK(be->buf_alloc(be, cb, &n->cams));
    NC_CHECK(be->buf_write(n->cams, 0, cb, cams));
    if (n->cfg.refine_cams) { /* the corrections start at 0: cams = base until the first step */
        if (n->n_sets >= NC_NERF_MAX_SETS)
            return nc_set_error(NC_ERR_INVALID, "nerf: no room for the cameras' parameter set");
        size_t kb = (size_t)n_cams * NC_CORR_FLOATS * sizeof(float);
        NC_CHECK(be->buf_alloc(be, cb, &n->cams_base));
        NC_CHECK(be->buf_write(n->cams_base, 0, cb, cams));
        NC_CHECK(be->buf_alloc(be, cb, &n->g_cams));
        nc_buf **kbufs[4] = {&n->cam_corr, &n->cam_grad, &n->cam_m, &n->cam_v};
        for (int k = 0; k < 4; k++) {
            NC_CHECK(be->buf_alloc(be, kb, kbufs[k]));
            NC_CHECK(be->buf_fill0(*kbufs[k]));
        }
        nc_nerf_param_set cs = {"cams.corr", {"cams.corr", "cams.adam_m", "cams.adam_v"}, n->cam_corr, n->cam_grad,
                                n->cam_m, n->cam_v, (size_t)n_cams * NC_CORR_FLOATS, nc_nerf_cam_lr(&n->cfg),
                                (uint32_t)(n->cfg.cam_start > 0 ? n->cfg.cam_start : 0), nc_nerf_cam_half(&n->cfg)};
        n->sets[n->n_sets++] = cs;
        if (nc_nerf_cam_dolly(&n->cfg) > 0)
            NC_CHECK(cam_pivot(cams, n_cams, n->cam_pivot));
        if (n->cfg.cam_gauge) {
            n->cam_centre = malloc((size_t)n_cams * 3 * sizeof(double));
            n->h_corr = malloc(kb);
            if (!n->cam_centre || !n->h_corr)
                return nc_set_error(NC_ERR_NOMEM, "nerf: out of memory for %d cameras", n_cams);
            for (int i = 0; i < n_cams; i++)
                for (int k = 0; k < 3; k++)
                    n->cam_centre[3 * i + k] = cams[(size_t)i * NC_CAM_FLOATS + 4 + 4 * k + 3];
        }
    }
    NC_CHECK(be->buf_alloc(be, ib, &n->images));
    NC_CHECK(be->buf_write(n->images, 0, ib, images));
    n->n_cams = n_cams;
    n->img_w = w;
    n->img_h = h;
    n->channels = channels;
    return NC_OK;
}

/* ---- position encodings: a net's sample points (n->xyz) to its input ----
 * map: world points to the encoding's space in place (NULL: the identity);
 * forward: the points of net k (0 coarse, 1 fine) to out; backward: the
 * gradient of net k's input into the encoding's parameters (NULL: none). */
struct nc_pos_encoding {
    const char *name;
    nc_status (*map)(nc_nerf *n, int S);
    nc_status (*forward)(nc_nerf *n, int k, int S, nc_buf *out);
    nc_status (*backward)(nc_nerf *n, int k, int S, nc_buf *dinput, int accum);
    /* camera refinement: the gradient with respect to the (mapped) points
     * into g, and map's backward (world points in n->xyz, dy -> dx) */
    nc_status (*dx)(nc_nerf *n, int k, int S, nc_buf *dinput, nc_buf *g);
    nc_status (*map_bwd)(nc_nerf *n, int S, nc_buf *dy, nc_buf *dx);
};

/* unbounded scenes: the S sample points contracted in place (the op reads a
 * point before it writes it) */
static nc_status contract_points(nc_nerf *n, int S)
{
    nc_contract_params cp = {S, n->cfg.contract == 2 ? 2 : 0};
    nc_contract_fwd_args ca = {n->xyz, n->xyz};
    return n->be->contract_fwd(n->be, &cp, &ca);
}
static nc_status freq_forward(nc_nerf *n, int k, int S, nc_buf *out)
{
    (void)k;
    nc_encode_params e = enc_pos(n, S);
    return n->be->encode_fwd(n->be, &e, n->xyz, out);
}
static nc_status hash_forward(nc_nerf *n, int k, int S, nc_buf *out)
{
    nc_hash_params hp = n->hash;
    hp.n = S;
    nc_hash_fwd_args ha = {n->xyz, n->net[k].grid.table, out};
    return n->be->hash_fwd(n->be, &hp, &ha);
}
static nc_status hash_backward(nc_nerf *n, int k, int S, nc_buf *dinput, int accum)
{
    nc_hash_params hp = n->hash;
    hp.n = S;
    hp.accum = accum;
    nc_hash_bwd_args ha = {n->xyz, dinput, n->net[k].grid.grad};
    return n->be->hash_bwd(n->be, &hp, &ha);
}
static nc_status freq_dx(nc_nerf *n, int k, int S, nc_buf *dinput, nc_buf *g)
{
    (void)k;
    nc_encode_params e = enc_pos(n, S);
    return n->be->encode_bwd(n->be, &e, n->xyz, dinput, g);
}
static nc_status hash_dx(nc_nerf *n, int k, int S, nc_buf *dinput, nc_buf *g)
{
    nc_hash_params hp = n->hash;
    hp.n = S;
    hp.accum = 0;
    nc_hash_dx_args ha = {n->xyz, n->net[k].grid.table, dinput, g};
    return n->be->hash_dx(n->be, &hp, &ha);
}
static nc_status contract_bwd(nc_nerf *n, int S, nc_buf *dy, nc_buf *dx)
{
    nc_contract_params cp = {S, n->cfg.contract == 2 ? 2 : 0};
    nc_contract_bwd_args ca = {n->xyz, dy, dx};
    return n->be->contract_bwd(n->be, &cp, &ca);
}
static const struct nc_pos_encoding
    ENC_FREQ = {"frequency", NULL, freq_forward, NULL, freq_dx, NULL},
    ENC_HASH = {"hash grid", NULL, hash_forward, hash_backward, hash_dx, NULL},
    ENC_CFREQ = {"contracted frequency", contract_points, freq_forward, NULL, freq_dx, contract_bwd},
    ENC_CHASH = {"contracted hash grid", contract_points, hash_forward, hash_backward, hash_dx, contract_bwd};

/* Net k's forward over its packed samples (t, layout) of the current rays;
 * composites into its rgb/acc/depth/w (and live: the samples before each
 * ray's termination) with background bg (per ray buffer or cfg). */
static nc_status net_forward_rounds(nc_nerf *n, int k, int rays, int S, nc_buf *bg);

/* Net k over N samples of the rays (start, count into t): their points, the
 * encodings into pos and dir, the MLP's outputs from row row0 on */
static nc_status eval_samples(nc_nerf *n, int k, int rays, nc_buf *start, nc_buf *count, nc_buf *t, int N,
                              nc_buf *pos, nc_buf *dir, long row0)
{
    nc_backend *be = n->be;
    nc_points_params pp = {rays};
    nc_points_args pa = {n->origins, n->dirs, start, count, t, n->xyz, n->viewdir, n->ray_viewdir};
    NC_CHECK(be->points(be, &pp, &pa));
    if (n->enc->map)
        NC_CHECK(n->enc->map(n, N));
    NC_CHECK(n->enc->forward(n, k, N, pos));
    nc_encode_params e2 = enc_dir(n, N);
    if (n->cfg.net.view_dep)
        NC_CHECK(be->encode_fwd(be, &e2, n->viewdir, dir));
    nc_buf *in[2] = {pos, dir};
    return nc_mlp_forward_at(k ? n->fine : n->coarse, in, N, row0);
}

static nc_status net_forward(nc_nerf *n, int k, int rays, int S, nc_buf *bg)
{
    nc_backend *be = n->be;
    struct nc_nerf_net *t = &n->net[k];
    nc_mlp *m = k ? n->fine : n->coarse;
    t->rounds = 0;
    if (S > 0 && t->state)
        return net_forward_rounds(n, k, rays, S, bg);
    nc_composite_params cp = {rays, {n->cfg.bg[0], n->cfg.bg[1], n->cfg.bg[2]}, n->cfg.t_eps, 0};
    nc_composite_fwd_args ca = {t->start, t->count, nc_mlp_output(m, 0), nc_mlp_output(m, 1), t->delta, t->t, bg,
                                t->rgb, t->acc, t->depth, t->w, t->live, NULL};
    if (S == 0) /* every ray marched through empty space: background only */
        return be->composite_fwd(be, &cp, &ca);
    NC_CHECK(eval_samples(n, k, rays, t->start, t->count, t->t, S, t->enc_pos, t->enc_dir, 0));
    return be->composite_fwd(be, &cp, &ca);
}

static void swap_buf(nc_buf **a, nc_buf **b)
{
    nc_buf *x = *a;
    *a = *b;
    *b = x;
}

/* The rounds' boundaries: the first from the last forward's live samples a
 * ray (half this batch's marched samples a ray before there is one), each
 * next one and a half times the one before; the last round takes the rest.
 * No bit depends on them (a sample's values do not depend on its round). */
static void round_schedule(struct nc_nerf_net *t, double marched)
{
    double k1 = t->last_live > 0 ? t->last_live : 0.5 * marched;
    t->round_k[0] = 0;
    for (int p = 1; p < NC_NERF_MAX_ROUNDS; p++) {
        int k = (int)ceil(p == 1 ? k1 : 1.5 * t->round_k[p - 1]);
        t->round_k[p] = k > t->round_k[p - 1] ? k : t->round_k[p - 1] + 1;
    }
    t->round_k[NC_NERF_MAX_ROUNDS] = INT_MAX;
}

/* The last net's forward in rounds (fwd_all = 0): the samples past a ray's
 * termination get no weight (backend.h, 5), so round p evaluates samples
 * [round_k[p], round_k[p + 1]) of the rays still alive after the round
 * before (the composite's state says which), and stops when none is.  Each
 * round's rows (t and delta gathered from the packed layout, the points, the
 * encodings, the MLP's activations) start after the round before's, on the
 * views' alignment, in the net's buffers; the composite reads them through
 * the segments' absolute starts, and compact_live maps the live samples from
 * them.  The result is the one
 * round's bit for bit: every sample's values depend on it alone, and the
 * composite continues each ray in order. */
static nc_status net_forward_rounds(nc_nerf *n, int k, int rays, int S, nc_buf *bg)
{
    nc_backend *be = n->be;
    struct nc_nerf_net *t = &n->net[k];
    nc_mlp *m = k ? n->fine : n->coarse;
    const long align = (long)round_align(be);
    NC_CHECK(be->buf_read(t->start, 0, 4 * (size_t)rays, n->h_ostart));
    NC_CHECK(be->buf_read(t->count, 0, 4 * (size_t)rays, t->h_count));
    int with = 0;
    for (int r = 0; r < rays; r++)
        with += t->h_count[r] > 0;
    round_schedule(t, with ? (double)S / with : 0.0);
    nc_composite_params cp = {rays, {n->cfg.bg[0], n->cfg.bg[1], n->cfg.bg[2]}, n->cfg.t_eps, 0};
    long base = 0, evaluated = 0;
    int p = 0;
    nc_status st = NC_OK;
    for (; p < NC_NERF_MAX_ROUNDS; p++) {
        int k0 = t->round_k[p], k1 = t->round_k[p + 1];
        int32_t *seg = t->h_seg + (size_t)p * rays, *segn = t->h_segn + (size_t)p * rays;
        long N = 0;
        for (int r = 0; r < rays; r++) {
            int more = t->h_count[r] > k0 && (p == 0 || t->h_state[8 * r + 6] != 0.0f);
            int c = more ? (t->h_count[r] < k1 ? t->h_count[r] : k1) - k0 : 0;
            seg[r] = (int32_t)(base + N);
            segn[r] = c;
            t->h_rel[r] = (int32_t)N;
            for (int i = 0; i < c; i++)
                n->h_rows[N + i] = n->h_ostart[r] + k0 + i;
            N += c;
        }
        if (N == 0)
            break;
        if (base + N > t->cap)
            return nc_set_error(NC_ERR_INVALID, "nerf: the forward's round %d needs rows to %ld of %ld", p,
                                base + N, t->cap);
        evaluated += N;
        NC_CHECK(be->buf_write(t->seg_start, 0, 4 * (size_t)rays, seg));
        NC_CHECK(be->buf_write(t->seg_rel, 0, 4 * (size_t)rays, t->h_rel));
        NC_CHECK(be->buf_write(t->seg_count, 0, 4 * (size_t)rays, segn));
        NC_CHECK(be->buf_write(t->rows, 0, 4 * (size_t)N, n->h_rows));
        /* this round's rows of t, delta (gathered into the spares) and the encodings */
        nc_buf *src[4] = {t->t, t->delta, NULL, NULL}, *dst[4] = {t->spare[0], t->spare[1], t->enc_pos, t->enc_dir};
        int width[4] = {1, 1, n->cfg.net.pos_dim, n->cfg.net.view_dep ? n->cfg.net.dir_dim : 0};
        nc_buf *v[4] = {NULL, NULL, NULL, NULL};
        for (int i = 0; i < 4 && st == NC_OK; i++)
            if (width[i])
                st = be->buf_view(dst[i], 4 * (size_t)base * width[i], 4 * (size_t)N * width[i], &v[i]);
        for (int i = 0; i < 2 && st == NC_OK; i++) {
            nc_gather_rows_params gp = {(int)N, 1};
            nc_gather_rows_args ga = {t->rows, src[i], v[i]};
            st = be->gather_rows(be, &gp, &ga);
        }
        if (st == NC_OK)
            st = eval_samples(n, k, rays, t->seg_rel, t->seg_count, v[0], (int)N, v[2], v[3], base);
        for (int i = 0; i < 4; i++)
            nc_buf_release(v[i]);
        NC_CHECK(st);
        cp.resume = p > 0;
        nc_composite_fwd_args ca = {t->seg_start, t->seg_count, nc_mlp_output(m, 0), nc_mlp_output(m, 1),
                                    t->spare[1], t->spare[0], bg, t->rgb, t->acc, t->depth, t->w, t->live, t->state};
        NC_CHECK(be->composite_fwd(be, &cp, &ca));
        base += (N + align - 1) / align * align;
        if (p + 1 < NC_NERF_MAX_ROUNDS)
            NC_CHECK(be->buf_read(t->state, 0, 32 * (size_t)rays, t->h_state));
    }
    t->rounds = p; /* >= 1: some ray has samples (S > 0) */
    swap_buf(&t->t, &t->spare[0]);
    swap_buf(&t->delta, &t->spare[1]);
    NC_CHECK(be->buf_read(t->live, 0, 4 * (size_t)rays, n->h_live));
    double live = 0.0;
    for (int r = 0; r < rays; r++)
        live += n->h_live[r];
    t->last_live = with ? live / with : 0.0;
    n->stat_evaluated += (double)evaluated;
    n->stat_marched += (double)S;
    return NC_OK;
}

/* Net k's samples past their ray's termination carry no gradient (backend.h,
 * 5): drop them before the backward.  The forward's live counts give the
 * new layout (host scan; small blocking reads of the counts and starts);
 * the per-sample buffers the backward reads (t, delta, the encodings, the
 * MLP's activations) are gathered into spares that take their place.  On
 * return *S is the live total and the net's cstart/live its layout
 * (*compacted = 1), or nothing changed because no sample was dead. */
static nc_status compact_live(nc_nerf *n, int k, int rays, int *S, int *compacted)
{
    nc_backend *be = n->be;
    struct nc_nerf_net *t = &n->net[k];
    *compacted = 0;
    NC_CHECK(be->buf_read(t->live, 0, 4 * (size_t)rays, n->h_live));
    long L = nc_pack_starts(n->h_live, rays, n->h_cstart);
    n->stat_live += (double)L;
    n->stat_backward += (double)*S;
    if (L == *S && !t->rounds)
        return NC_OK;
    if (t->rounds) /* the live samples' rows among the forward's rounds */
        for (int r = 0; r < rays; r++)
            for (int p = 0, i = 0; p < t->rounds && i < n->h_live[r]; p++)
                for (int j = 0; j < t->h_segn[(size_t)p * rays + r] && i < n->h_live[r]; j++, i++)
                    n->h_rows[n->h_cstart[r] + i] = t->h_seg[(size_t)p * rays + r] + j;
    else {
        NC_CHECK(be->buf_read(t->start, 0, 4 * (size_t)rays, n->h_ostart));
        for (int r = 0; r < rays; r++)
            for (int i = 0; i < n->h_live[r]; i++)
                n->h_rows[n->h_cstart[r] + i] = n->h_ostart[r] + i;
    }
    NC_CHECK(be->buf_write(t->cstart, 0, 4 * (size_t)rays, n->h_cstart));
    NC_CHECK(be->buf_write(t->rows, 0, 4 * (size_t)L, n->h_rows));
    nc_buf **what[4] = {&t->t, &t->delta, &t->enc_pos, &t->enc_dir};
    int width[4] = {1, 1, n->cfg.net.pos_dim, n->cfg.net.view_dep ? n->cfg.net.dir_dim : 0};
    for (int i = 0; i < 4; i++) {
        if (!width[i])
            continue;
        nc_gather_rows_params gp = {(int)L, width[i]};
        nc_gather_rows_args ga = {t->rows, *what[i], t->spare[i]};
        NC_CHECK(be->gather_rows(be, &gp, &ga));
        swap_buf(what[i], &t->spare[i]);
    }
    NC_CHECK(nc_mlp_keep_rows(k ? n->fine : n->coarse, t->rows, (int)L));
    *S = (int)L;
    *compacted = 1;
    return NC_OK;
}

static nc_status net_backward(nc_nerf *n, int k, int rays, int S, nc_buf *bg, int accum)
{
    nc_backend *be = n->be;
    struct nc_nerf_net *t = &n->net[k];
    nc_mlp *m = k ? n->fine : n->coarse;
    struct nc_nerf_grid *grid = &t->grid;
    int compacted = 0;
    if (S > 0 && t->live && !n->cfg.keep_dead)
        NC_CHECK(compact_live(n, k, rays, &S, &compacted));
    nc_buf *start = compacted ? t->cstart : t->start, *count = compacted ? t->live : t->count;
    if (S == 0) { /* no samples: nothing to add */
        if (!accum) {
            NC_CHECK(be->buf_fill0(m->grads));
            if (grid->grad)
                NC_CHECK(be->buf_fill0(grid->grad));
        }
        return NC_OK;
    }
    nc_composite_params cp = {rays, {n->cfg.bg[0], n->cfg.bg[1], n->cfg.bg[2]}, n->cfg.t_eps, 0};
    nc_composite_bwd_args ca = {start, count, nc_mlp_output(m, 0), nc_mlp_output(m, 1), t->delta, t->t, bg,
                                t->g_rgb, NULL, NULL, nc_mlp_output_grad(m, 0), nc_mlp_output_grad(m, 1)};
    NC_CHECK(be->composite_bwd(be, &cp, &ca));
    nc_buf *in[2] = {t->enc_pos, t->enc_dir};
    /* the position encoding's gradient for a trained encoding or the
     * cameras, the direction encoding's for the cameras only */
    m->input_grads = (n->enc->backward || n->cam_active ? 1u : 0u) | (n->cam_active ? 2u : 0u);
    NC_CHECK(nc_mlp_backward(m, in, S, accum));
    if (!n->enc->backward && !n->cam_active)
        return NC_OK;
    /* the encoding's backward needs this net's sample points again (the
     * other net's forward has reused the buffer since) */
    nc_points_params pp = {rays};
    nc_points_args pa = {n->origins, n->dirs, start, count, t->t, n->xyz, n->viewdir, n->ray_viewdir};
    NC_CHECK(be->points(be, &pp, &pa));
    if (n->enc->map)
        NC_CHECK(n->enc->map(n, S));
    if (n->enc->backward)
        NC_CHECK(n->enc->backward(n, k, S, m->dinput[0], accum));
    if (!n->cam_active)
        return NC_OK;
    /* camera refinement: the sample points' gradient (through the map, from
     * the world points again), added to the rays' (zeroed at each pass) */
    nc_buf *g = n->g_xyz;
    NC_CHECK(n->enc->dx(n, k, S, m->dinput[0], g));
    if (n->enc->map_bwd) {
        NC_CHECK(be->points(be, &pp, &pa));
        NC_CHECK(n->enc->map_bwd(n, S, g, n->g_xyz2));
        g = n->g_xyz2;
    }
    nc_buf *gv = NULL; /* the view directions' gradient through the direction encoding */
    if (n->cfg.net.view_dep) {
        nc_encode_params e2 = enc_dir(n, S);
        NC_CHECK(be->encode_bwd(be, &e2, n->viewdir, m->dinput[1], n->g_vd));
        gv = n->g_vd;
    }
    nc_points_bwd_params bp = {rays, 1};
    nc_points_bwd_args ba = {n->dirs, start, count, t->t, g, gv, n->ray_viewdir, n->g_origins, n->g_dirs,
                             n->g_ray_viewdir};
    return be->points_bwd(be, &bp, &ba);
}

/* rays and samples of the current batch up to the coarse composite */
/* marching through the occupancy grid: counts, the host's scan (one small
 * blocking read per pass), then the samples; n->coarse_S is the total */
static nc_status march_pass(nc_nerf *n, int rays, uint32_t step, int det)
{
    nc_backend *be = n->be;
    const nc_nerf_config *c = &n->cfg;
    nc_march_params mp = {rays, c->n_coarse, c->occ_res, 0, !det, {c->box_min[0], c->box_min[1], c->box_min[2]},
                          (float)c->occ_res / c->box_size, n->march_dt, c->seed, step, c->contract,
                          n->march_cand, c->last_delta};
    nc_march_args ma = {n->origins, n->dirs, n->near, n->far, n->occ, n->net[0].start, n->net[0].count, n->visited,
                        n->net[0].t, n->net[0].delta};
    NC_CHECK(be->march(be, &mp, &ma));
    NC_CHECK(be->buf_read(n->net[0].count, 0, 4 * (size_t)rays, n->h_count));
    NC_CHECK(be->buf_read(n->visited, 0, 4 * (size_t)rays, n->h_visited));
    n->coarse_S = (int)nc_pack_starts(n->h_count, rays, n->h_start);
    for (int r = 0; r < rays; r++)
        n->stat_visited += n->h_visited[r];
    n->stat_samples += n->coarse_S;
    n->stat_rays += rays;
    NC_CHECK(be->buf_write(n->net[0].start, 0, 4 * (size_t)rays, n->h_start));
    mp.write = 1;
    return be->march(be, &mp, &ma);
}

/* stratified samples (linear, in disparity, or mip-NeRF 360's spacing) */
static nc_status stratified_pass(nc_nerf *n, int rays, uint32_t step, int det)
{
    nc_sample_params sp = {rays, n->cfg.n_coarse, det, n->cfg.lindisp, n->cfg.seed, step, n->cfg.last_delta};
    nc_sample_args sa = {n->near, n->far, n->net[0].t, n->net[0].delta, n->net[0].start, n->net[0].count};
    NC_CHECK(n->be->sample(n->be, &sp, &sa));
    n->coarse_S = rays * n->cfg.n_coarse;
    return NC_OK;
}

/* ---- coarse samplers: the current rays' samples into net[0]'s t, delta,
 * start, count and n->coarse_S (the fine net resamples by inverse CDF) ---- */
struct nc_sampler {
    const char *name;
    nc_status (*coarse)(nc_nerf *n, int rays, uint32_t step, int det);
};
static const struct nc_sampler SAMPLE_STRATIFIED = {"stratified", stratified_pass},
                               SAMPLE_MARCH = {"occupancy marching", march_pass};

/* the encoding and sampler, once from the config */
static void choose_modules(nc_nerf *n)
{
    const nc_nerf_config *c = &n->cfg;
    n->enc = c->pos_enc == NC_POS_HASH ? (c->contract ? &ENC_CHASH : &ENC_HASH) : (c->contract ? &ENC_CFREQ : &ENC_FREQ);
    n->sampler = c->occ_res > 0 ? &SAMPLE_MARCH : &SAMPLE_STRATIFIED;
}

static nc_status coarse_pass(nc_nerf *n, int rays, uint32_t step, int det, nc_buf *bg)
{
    NC_CHECK(n->sampler->coarse(n, rays, step, det));
    return net_forward(n, 0, rays, n->coarse_S, bg);
}

static nc_status fine_pass(nc_nerf *n, int rays, uint32_t step, int det, nc_buf *bg)
{
    nc_backend *be = n->be;
    nc_resample_params rp = {rays, n->cfg.n_coarse, n->cfg.n_fine, det, 1, n->cfg.seed, step,
                             n->cfg.last_delta};
    nc_resample_args ra = {n->net[0].t, n->net[0].w, NULL, n->net[1].t, n->net[1].delta};
    NC_CHECK(be->resample(be, &rp, &ra));
    return net_forward(n, 1, rays, rays * (n->cfg.n_coarse + n->cfg.n_fine), bg);
}

/* probe one slice of the occupancy grid with the coarse net (its density
 * output; the direction is a constant) and update density and mask */
static nc_status occ_refresh(nc_nerf *n, uint32_t step)
{
    nc_backend *be = n->be;
    const nc_nerf_config *c = &n->cfg;
    int G = c->occ_res;
    long G3 = (long)G * G * G, slice = (long)(step / (uint32_t)c->occ_every) % n->occ_slices;
    long first = slice * n->occ_probe;
    int cells = (int)(first + n->occ_probe <= G3 ? n->occ_probe : G3 - first);
    nc_occ_points_params op = {G, (int)first, cells, 1, {c->box_min[0], c->box_min[1], c->box_min[2]},
                               c->box_size, c->seed, step};
    NC_CHECK(be->occ_points(be, &op, n->xyz)); /* in the grid's space: no map */
    NC_CHECK(n->enc->forward(n, 0, cells, n->net[0].enc_pos));
    if (c->net.view_dep) {
        nc_encode_params e2 = enc_dir(n, cells);
        NC_CHECK(be->encode_fwd(be, &e2, n->probe_dir, n->net[0].enc_dir));
    }
    nc_buf *in[2] = {n->net[0].enc_pos, n->net[0].enc_dir};
    NC_CHECK(nc_mlp_forward(n->coarse, in, cells));
    nc_occ_update_params up = {G, (int)first, cells, c->occ_decay, c->occ_thickness / n->march_dt, c->contract,
                               {c->box_min[0], c->box_min[1], c->box_min[2]}, c->box_size};
    nc_occ_update_args ua = {nc_mlp_output(n->coarse, 0), n->occ_density, n->occ};
    return be->occ_update(be, &up, &ua);
}

nc_status nc_nerf_occ_reload(nc_nerf *n)
{
    if (!n->occ)
        return NC_OK;
    int G = n->cfg.occ_res;
    size_t G3 = (size_t)G * G * G;
    const nc_nerf_config *c = &n->cfg;
    float *d = malloc(4 * G3), thr = c->occ_thickness / n->march_dt;
    int32_t *o = malloc(4 * G3);
    nc_status s = d && o ? n->be->buf_read(n->occ_density, 0, 4 * G3, d) : NC_ERR_NOMEM;
    for (size_t q = 0; s == NC_OK && q < G3; q++) {
        float tq = thr; /* as occ_update decides (backend.h, 9), never-probed cells occupied */
        if (c->contract) {
            float x[3], rho = 0;
            size_t idx[3] = {q % (size_t)G, q / (size_t)G % (size_t)G, q / ((size_t)G * G)};
            for (int a = 0; a < 3; a++) {
                x[a] = c->box_min[a] + ((float)idx[a] + 0.5f) * (c->box_size / (float)G);
                rho = c->contract == 2 ? rho + x[a] * x[a] : fmaxf(rho, fabsf(x[a]));
            }
            rho = c->contract == 2 ? sqrtf(rho) : rho;
            if (rho > 1.0f && rho < 2.0f)
                tq = thr * (2.0f - rho) * (2.0f - rho);
        }
        o[q] = d[q] < 0.0f || d[q] > tq;
    }
    if (s == NC_OK)
        s = n->be->buf_write(n->occ, 0, 4 * G3, o);
    free(d);
    free(o);
    return s;
}

nc_status nc_nerf_train_step(nc_nerf *n, uint32_t step, float lr, double *mse_c, double *mse_f)
{
    nc_backend *be = n->be;
    const nc_nerf_config *c = &n->cfg;
    if (!n->images)
        return nc_set_error(NC_ERR_INVALID, "nerf: no training data");
    /* camera refinement: this step's cameras from the corrections (the
     * occupancy probes do not use them) */
    n->cam_active = c->refine_cams && n->cams_base && step >= (uint32_t)(c->cam_start > 0 ? c->cam_start : 0);
    nc_cam_correct_params ccp = cam_params(n);
    if (n->cams_base) {
        nc_cam_correct_fwd_args cfa = {n->cams_base, n->cam_corr, n->cams};
        NC_CHECK(be->cam_correct_fwd(be, &ccp, &cfa));
    }
    if (c->pos_enc == NC_POS_HASH) { /* this step's coarse-to-fine levels (every hash call sees them) */
        double lv = n->hash.levels, a = lv;
        if (c->refine_cams && nc_nerf_cam_c2f(c) > 0)
            a = c->cam_c2f_from + (lv - c->cam_c2f_from) * (double)step / nc_nerf_cam_c2f(c);
        n->hash.c2f = a < lv ? (float)(a > 0 ? a : 1e-30) : 0.0f;
    }
    if (c->occ_res > 0 && step % (uint32_t)c->occ_every == 0)
        NC_CHECK(occ_refresh(n, step));
    /* each pass draws its own rays: the generator's step counter is
     * step * passes + pass (a given config replays exactly).  Across ranks
     * each renders its passes with accumulation off and the gradients are
     * added in pass order (nerf_dist.c): the same floats as here */
    int p_first = 0, p_end = n->n_passes;
    double t_passes = 0;
    if (n->dist) {
        nc_nerf_dist_passes(n, n->dist->rank, &p_first, &p_end);
        NC_CHECK(nc_nerf_dist_begin(n));
        t_passes = nc_nerf_dist_clock();
    }
    for (int pass = p_first; pass < p_end; pass++) {
        int acc = n->dist ? 0 : pass > 0;
        int R = c->n_rays - pass * c->chunk < c->chunk ? c->n_rays - pass * c->chunk : c->chunk;
        uint32_t rs = step * (uint32_t)n->n_passes + (uint32_t)pass;
        float crop = step < (uint32_t)c->precrop_iters ? c->precrop_frac : 0.0f;
        nc_rays_params rp = {R, n->n_cams, n->img_w, n->img_h, NC_PIX_RANDOM, 0, rs, c->seed,
                             c->near, c->far, c->pixel_offset, crop, c->ndc_near, 0,
                             {n->pix_win[0], n->pix_win[1], n->pix_win[2], n->pix_win[3]}};
        nc_rays_args ra = {n->cams, NULL, n->origins, n->dirs, n->near, n->far, n->pix, n->ray_viewdir};
        NC_CHECK(be->rays(be, &rp, &ra));
        nc_gather_params gp = {R, n->channels, c->random_bg && n->channels == 4,
                               {c->bg[0], c->bg[1], c->bg[2]}, c->seed, rs};
        nc_gather_args ga = {n->images, n->pix, n->target, n->bg};
        NC_CHECK(be->gather(be, &gp, &ga));
        if (n->cam_active) {
            NC_CHECK(be->buf_fill0(n->g_origins));
            NC_CHECK(be->buf_fill0(n->g_dirs));
            if (n->g_ray_viewdir)
                NC_CHECK(be->buf_fill0(n->g_ray_viewdir));
        }
        NC_CHECK(coarse_pass(n, R, rs, c->deterministic, n->bg));
        if (c->n_fine)
            NC_CHECK(fine_pass(n, R, rs, c->deterministic, n->bg));
        /* the batch's mean: each pass weighs R / n_rays */
        nc_mse_params mp = {3 * R, 0, (float)R / (float)c->n_rays};
        nc_mse_args mc = {n->net[0].rgb, n->target, n->net[0].loss_slot[pass], n->net[0].g_rgb};
        NC_CHECK(be->mse(be, &mp, &mc));
        if (c->n_fine) {
            nc_mse_args mf = {n->net[1].rgb, n->target, n->net[1].loss_slot[pass], n->net[1].g_rgb};
            NC_CHECK(be->mse(be, &mp, &mf));
            NC_CHECK(net_backward(n, 1, R, R * (c->n_coarse + c->n_fine), n->bg, acc));
        }
        NC_CHECK(net_backward(n, 0, R, n->coarse_S, n->bg, acc));
        if (n->cam_active) { /* the pass's rays to their cameras (passes add) */
            rp.accum = acc;
            nc_rays_bwd_args rb = {n->cams, n->pix, n->g_origins, n->g_dirs, n->g_ray_viewdir, n->g_cams};
            NC_CHECK(be->rays_bwd(be, &rp, &rb));
        }
        if (n->dist)
            NC_CHECK(nc_nerf_dist_pack(n, pass, n->coarse_S == 0));
    }
    if (n->dist) {
        n->dist->t_compute += nc_nerf_dist_clock() - t_passes;
        NC_CHECK(nc_nerf_dist_reduce(n));
    }
    if (n->cam_active) {
        nc_cam_correct_bwd_args cba = {n->cams_base, n->cam_corr, n->g_cams, n->cam_grad};
        NC_CHECK(be->cam_correct_bwd(be, &ccp, &cba));
    }
    if ((long)step == n->debug_nan_step) {
        const float nan = NAN;
        NC_CHECK(be->buf_write(n->coarse->grads, 0, sizeof nan, &nan));
    }
    /* every registered set; with nan_skip all gradients are checked first
     * and Adam reads the flag on the device (each set's update depends on
     * its own buffers only, so the order does not matter) */
    if (c->nan_skip) {
        const int32_t zero = 0;
        NC_CHECK(be->buf_write(n->grad_bad, 0, sizeof zero, &zero));
        for (int k = 0; k < n->n_sets; k++) {
            nc_nonfinite_params np = {(int)n->sets[k].count};
            nc_nonfinite_args na = {n->sets[k].grad, n->grad_bad};
            NC_CHECK(be->nonfinite(be, &np, &na));
        }
    }
    for (int k = 0; k < n->n_sets; k++) {
        const nc_nerf_param_set *ps = &n->sets[k];
        if (step < ps->first_step)
            continue; /* not trained yet (its gradient is not computed either) */
        float lk = ps->lr_scale > 0 ? lr * ps->lr_scale : lr;
        if (ps->half_life > 0)
            lk *= (float)exp2(-(double)(step - ps->first_step) / ps->half_life);
        nc_adam_params ap = {(int)ps->count, lk, c->beta1, c->beta2, c->adam_eps, (int)step + 1};
        nc_adam_args aa = {ps->param, ps->grad, ps->m, ps->v, n->grad_bad};
        NC_CHECK(be->adam(be, &ap, &aa));
    }
    n->last_skipped = 0;
    if (c->nan_skip) {
        int32_t bad = 0;
        NC_CHECK(be->buf_read(n->grad_bad, 0, sizeof bad, &bad));
        n->last_skipped = bad != 0;
    }
    if (n->cam_active && n->cam_centre && !n->last_skipped) { /* the corrections' common part away */
        size_t kb = (size_t)n->n_cams * NC_CORR_FLOATS * sizeof(float);
        NC_CHECK(be->buf_read(n->cam_corr, 0, kb, n->h_corr));
        if (nc_cam_gauge_fix(n->h_corr, n->cam_centre, n->n_cams, c->cam_gauge == 2) == 0)
            NC_CHECK(be->buf_write(n->cam_corr, 0, kb, n->h_corr));
    }
    /* the step's blocking reads: the losses */
    double lc = 0.0, lf = 0.0;
    for (int pass = 0; pass < n->n_passes; pass++) {
        float v = 0.0f;
        NC_CHECK(be->buf_read(n->net[0].loss_slot[pass], 0, 4, &v));
        lc += v;
        if (c->n_fine) {
            NC_CHECK(be->buf_read(n->net[1].loss_slot[pass], 0, 4, &v));
            lf += v;
        }
    }
    if (mse_c)
        *mse_c = lc;
    if (mse_f)
        *mse_f = c->n_fine ? lf : lc;
    return NC_OK;
}

nc_status nc_nerf_render(nc_nerf *n, const float *cam, int w, int h, float *rgb, float *depth,
                         float *acc)
{
    return nc_nerf_render_points(n, cam, w, h, rgb, depth, acc, NULL);
}

/* the view's pixels pix [count] (NULL: all w x h in raster order), chunk by
 * chunk: the LIST mode of the rays op reads each chunk's ids from pix_in */
static nc_status render_pixels(nc_nerf *n, const float *cam, int w, int h, const uint32_t *pix, size_t count,
                               float *rgb, float *depth, float *acc, float *xyz)
{
    nc_backend *be = n->be;
    const nc_nerf_config *c = &n->cfg;
    NC_CHECK(be->buf_write(n->render_cam, 0, 4 * NC_CAM_FLOATS, cam));
    size_t total = pix ? count : (size_t)w * h, ch = (size_t)c->chunk;
    float *h_o = NULL, *h_d = NULL, *h_t = NULL, *h_a = NULL; /* xyz: one chunk's rays, read back */
    if (xyz) {
        h_o = malloc(12 * ch), h_d = malloc(12 * ch), h_t = malloc(4 * ch), h_a = malloc(4 * ch);
    }
    nc_buf *pix_in = NULL;
    nc_status s = !xyz || (h_o && h_d && h_t && h_a) ? NC_OK : nc_set_error(NC_ERR_NOMEM, "nerf: out of host memory");
    if (s == NC_OK && pix)
        s = be->buf_alloc(be, 4 * ch, &pix_in);
    for (size_t first = 0; s == NC_OK && first < total; first += ch) {
        int rays = (int)(total - first < ch ? total - first : ch);
        nc_rays_params rp = {rays, 1, w, h, pix ? NC_PIX_LIST : NC_PIX_RANGE, (uint32_t)first, 0, c->seed, c->near,
                             c->far, c->pixel_offset, 0.0f, c->ndc_near, 0, {0, 0, 0, 0}};
        nc_rays_args ra = {n->render_cam, pix_in, n->origins, n->dirs, n->near, n->far, n->pix, n->ray_viewdir};
        if (pix)
            s = be->buf_write(pix_in, 0, 4 * (size_t)rays, pix + first);
        if (s == NC_OK)
            s = be->rays(be, &rp, &ra);
        if (s == NC_OK)
            s = coarse_pass(n, rays, 0, 1, NULL);
        nc_buf *o_rgb = n->net[0].rgb, *o_depth = n->net[0].depth, *o_acc = n->net[0].acc;
        if (s == NC_OK && c->n_fine) {
            s = fine_pass(n, rays, 0, 1, NULL);
            o_rgb = n->net[1].rgb;
            o_depth = n->net[1].depth;
            o_acc = n->net[1].acc;
        }
        if (s == NC_OK)
            s = be->buf_read(o_rgb, 0, 12 * (size_t)rays, rgb + 3 * first);
        if (s == NC_OK && depth)
            s = be->buf_read(o_depth, 0, 4 * (size_t)rays, depth + first);
        if (s == NC_OK && acc)
            s = be->buf_read(o_acc, 0, 4 * (size_t)rays, acc + first);
        if (xyz) { /* o + (depth / acc) d, in the model's space */
            if (s == NC_OK)
                s = be->buf_read(n->origins, 0, 12 * (size_t)rays, h_o);
            if (s == NC_OK)
                s = be->buf_read(n->dirs, 0, 12 * (size_t)rays, h_d);
            if (s == NC_OK)
                s = be->buf_read(o_depth, 0, 4 * (size_t)rays, h_t);
            if (s == NC_OK)
                s = be->buf_read(o_acc, 0, 4 * (size_t)rays, h_a);
            for (int r = 0; s == NC_OK && r < rays; r++) {
                float t = h_a[r] > 0 ? h_t[r] / h_a[r] : 0.0f;
                for (int k = 0; k < 3; k++)
                    xyz[3 * (first + (size_t)r) + k] = h_o[3 * r + k] + t * h_d[3 * r + k];
            }
        }
    }
    if (pix_in)
        be->buf_free(pix_in);
    free(h_o);
    free(h_d);
    free(h_t);
    free(h_a);
    return s;
}

nc_status nc_nerf_render_points(nc_nerf *n, const float *cam, int w, int h, float *rgb, float *depth, float *acc,
                                float *xyz)
{
    return render_pixels(n, cam, w, h, NULL, 0, rgb, depth, acc, xyz);
}

nc_status nc_nerf_render_pixels(nc_nerf *n, const float *cam, int w, int h, const uint32_t *pix, size_t count,
                                float *rgb, float *depth, float *acc, float *xyz)
{
    for (size_t i = 0; i < count; i++)
        if (pix[i] >= (uint32_t)w * (uint32_t)h)
            return nc_set_error(NC_ERR_INVALID, "nerf: pixel %u outside the %dx%d view", pix[i], w, h);
    return count ? render_pixels(n, cam, w, h, pix, count, rgb, depth, acc, xyz) : NC_OK;
}

nc_status nc_nerf_query(nc_nerf *n, const float *xyz, const float *dirs, long count, float *sigma, float *rgb)
{
    nc_backend *be = n->be;
    const nc_nerf_config *c = &n->cfg;
    int k = c->n_fine > 0;
    nc_mlp *m = k ? n->fine : n->coarse;
    long batch = (long)c->chunk * (k ? c->n_coarse + c->n_fine : c->n_coarse);
    float *d = dirs ? NULL : malloc(12 * (size_t)batch);
    if (!dirs && !d)
        return nc_set_error(NC_ERR_NOMEM, "nerf: out of host memory");
    for (long q = 0; !dirs && q < batch; q++)
        d[3 * q] = 0.0f, d[3 * q + 1] = 0.0f, d[3 * q + 2] = 1.0f;
    nc_status s = NC_OK;
    for (long first = 0; first < count && s == NC_OK; first += batch) {
        int S = (int)(count - first < batch ? count - first : batch);
        if ((s = be->buf_write(n->xyz, 0, 12 * (size_t)S, xyz + 3 * first)) != NC_OK)
            break;
        if (n->enc->map && (s = n->enc->map(n, S)) != NC_OK)
            break;
        if ((s = n->enc->forward(n, k, S, n->net[k].enc_pos)) != NC_OK)
            break;
        if (c->net.view_dep) {
            nc_encode_params e2 = enc_dir(n, S);
            if ((s = be->buf_write(n->viewdir, 0, 12 * (size_t)S, dirs ? dirs + 3 * first : d)) != NC_OK ||
                (s = be->encode_fwd(be, &e2, n->viewdir, n->net[k].enc_dir)) != NC_OK)
                break;
        }
        nc_buf *in[2] = {n->net[k].enc_pos, n->net[k].enc_dir};
        if ((s = nc_mlp_forward(m, in, S)) != NC_OK)
            break;
        if (sigma && (s = be->buf_read(nc_mlp_output(m, 0), 0, 4 * (size_t)S, sigma + first)) != NC_OK)
            break;
        if (rgb)
            s = be->buf_read(nc_mlp_output(m, 1), 0, 12 * (size_t)S, rgb + 3 * first);
    }
    free(d);
    return s;
}

nc_status nc_nerf_occupancy(nc_nerf *n, int32_t *mask)
{
    if (!n->occ)
        return NC_OK;
    size_t G = (size_t)n->cfg.occ_res;
    return n->be->buf_read(n->occ, 0, 4 * G * G * G, mask);
}

/* nerf.h: the 7 gauge numbers g = (W, T, s) by the normal equations
 * sum_i J_i^T J_i g = sum_i J_i^T r_i, r_i = (sqrt(lam) w_i, tau_i),
 * J_i = [sqrt(lam) I, 0, 0; -[c_i]x, I, c_i], solved by Gaussian
 * elimination with partial pivoting */
int nc_cam_gauge_fix(float *corr, const double *centre, int n_cams, int with_scale)
{
    const int np = with_scale ? 7 : 6;
    if (n_cams < 2)
        return -1;
    double lam = 0.0;
    for (int i = 0; i < n_cams; i++)
        for (int k = 0; k < 3; k++)
            lam += centre[3 * i + k] * centre[3 * i + k] / n_cams;
    if (!(lam > 0.0))
        return -1;
    double A[7][8] = {{0}};
    for (int i = 0; i < n_cams; i++) {
        const double *c = centre + 3 * i;
        const float *w = corr + (size_t)i * NC_CORR_FLOATS;
        double J[6][7] = {{0}}, r[6];
        for (int k = 0; k < 3; k++) {
            J[k][k] = sqrt(lam);
            r[k] = sqrt(lam) * w[k];
            J[3 + k][3 + k] = 1.0;
            J[3 + k][6] = c[k];
            r[3 + k] = w[3 + k];
        }
        /* W x c = -[c]x W: row k of -[c]x */
        J[3][1] = c[2];
        J[3][2] = -c[1];
        J[4][0] = -c[2];
        J[4][2] = c[0];
        J[5][0] = c[1];
        J[5][1] = -c[0];
        for (int a = 0; a < 7; a++)
            for (int row = 0; row < 6; row++) {
                for (int b = 0; b < 7; b++)
                    A[a][b] += J[row][a] * J[row][b];
                A[a][7] += J[row][a] * r[row];
            }
    }
    if (!with_scale) /* the scale's column and row out: the rigid motion's 6 x 6 system */
        for (int a = 0; a < 6; a++)
            A[a][6] = A[a][7];
    double scale = 0.0;
    for (int a = 0; a < np; a++)
        scale = fmax(scale, fabs(A[a][a]));
    for (int col = 0; col < np; col++) {
        int piv = col;
        for (int row = col + 1; row < np; row++)
            if (fabs(A[row][col]) > fabs(A[piv][col]))
                piv = row;
        if (!(fabs(A[piv][col]) > 1e-12 * scale))
            return -1;
        for (int b = 0; b <= np; b++) {
            double t = A[col][b];
            A[col][b] = A[piv][b];
            A[piv][b] = t;
        }
        for (int row = 0; row < np; row++)
            if (row != col) {
                double f = A[row][col] / A[col][col];
                for (int b = col; b <= np; b++)
                    A[row][b] -= f * A[col][b];
            }
    }
    double g[7] = {0};
    for (int a = 0; a < np; a++)
        g[a] = A[a][np] / A[a][a];
    for (int i = 0; i < n_cams; i++) {
        const double *c = centre + 3 * i;
        float *w = corr + (size_t)i * NC_CORR_FLOATS;
        double wc[3] = {g[1] * c[2] - g[2] * c[1], g[2] * c[0] - g[0] * c[2], g[0] * c[1] - g[1] * c[0]};
        for (int k = 0; k < 3; k++) {
            w[k] = (float)(w[k] - g[k]);
            w[3 + k] = (float)(w[3 + k] - (wc[k] + g[3 + k] + g[6] * c[k]));
        }
    }
    return 0;
}

nc_status nc_nerf_cameras(nc_nerf *n, float *cams, float *corr)
{
    nc_backend *be = n->be;
    if (!n->cams)
        return nc_set_error(NC_ERR_INVALID, "nerf: no training views");
    if (n->cams_base) { /* as the next step will see them */
        nc_cam_correct_params ccp = cam_params(n);
        nc_cam_correct_fwd_args cfa = {n->cams_base, n->cam_corr, n->cams};
        NC_CHECK(be->cam_correct_fwd(be, &ccp, &cfa));
    }
    if (cams)
        NC_CHECK(be->buf_read(n->cams, 0, (size_t)n->n_cams * NC_CAM_FLOATS * sizeof(float), cams));
    if (corr) {
        if (n->cam_corr)
            NC_CHECK(be->buf_read(n->cam_corr, 0, (size_t)n->n_cams * NC_CORR_FLOATS * sizeof(float), corr));
        else
            memset(corr, 0, (size_t)n->n_cams * NC_CORR_FLOATS * sizeof(float));
    }
    return NC_OK;
}
