/* The reference backend: buffers are host memory, each op converts its float
 * inputs to double, runs the plain-loop reference of ref_ops.c and rounds the
 * results back to float. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "nerfcl/backend.h"
#include "ref_ops.h"

static nc_status rb_alloc(nc_backend *be, size_t bytes, nc_buf **out)
{
    nc_buf *b = calloc(1, sizeof *b);
    if (!b)
        return nc_set_error(NC_ERR_NOMEM, "reference backend: out of host memory");
    b->be = be;
    b->bytes = bytes;
    b->host = malloc(bytes ? bytes : 1);
    if (!b->host) {
        free(b);
        return nc_set_error(NC_ERR_NOMEM, "reference backend: cannot allocate %zu bytes", bytes);
    }
    *out = b;
    return NC_OK;
}

static void rb_free(nc_buf *b)
{
    if (!b)
        return;
    if (!b->is_view)
        free(b->host);
    free(b);
}

static nc_status rb_write(nc_buf *b, size_t off, size_t n, const void *src)
{
    if (off + n > b->bytes)
        return nc_set_error(NC_ERR_INVALID, "buffer write of %zu bytes at %zu past its %zu bytes",
                            n, off, b->bytes);
    memcpy((char *)b->host + off, src, n);
    return NC_OK;
}

static nc_status rb_read(nc_buf *b, size_t off, size_t n, void *dst)
{
    if (off + n > b->bytes)
        return nc_set_error(NC_ERR_INVALID, "buffer read of %zu bytes at %zu past its %zu bytes",
                            n, off, b->bytes);
    memcpy(dst, (char *)b->host + off, n);
    return NC_OK;
}

static nc_status rb_view(nc_buf *parent, size_t off, size_t bytes, nc_buf **out)
{
    if (off + bytes > parent->bytes)
        return nc_set_error(NC_ERR_INVALID, "view [%zu, +%zu) past its buffer's %zu bytes", off,
                            bytes, parent->bytes);
    nc_buf *b = calloc(1, sizeof *b);
    if (!b)
        return nc_set_error(NC_ERR_NOMEM, "out of host memory");
    b->be = parent->be;
    b->bytes = bytes;
    b->is_view = 1;
    b->host = (char *)parent->host + off;
    *out = b;
    return NC_OK;
}

static nc_status rb_fill0(nc_buf *b)
{
    memset(b->host, 0, b->bytes);
    return NC_OK;
}

static nc_status rb_finish(nc_backend *be)
{
    (void)be;
    return NC_OK;
}

static void rb_destroy(nc_backend *be) { free(be); }

/* float buffer <-> double scratch */
static double *din(nc_buf *b, size_t n)
{
    if (!b)
        return NULL;
    double *d = calloc(n ? n : 1, sizeof *d);
    const float *f = b->host;
    for (size_t i = 0; i < n; i++)
        d[i] = f[i];
    return d;
}

static void dout(nc_buf *b, double *d, size_t n)
{
    if (!b) {
        free(d);
        return;
    }
    float *f = b->host;
    for (size_t i = 0; i < n; i++)
        f[i] = (float)d[i];
    free(d);
}

static size_t packed_total(nc_buf *start, nc_buf *count, int n_rays)
{
    const int32_t *s = start->host, *c = count->host;
    size_t total = 0;
    for (int r = 0; r < n_rays; r++)
        if ((size_t)(s[r] + c[r]) > total)
            total = (size_t)(s[r] + c[r]);
    return total;
}

static nc_status rb_encode_fwd(nc_backend *be, const nc_encode_params *p, nc_buf *in, nc_buf *out)
{
    (void)be;
    size_t ni = (size_t)p->n * p->dim, no = (size_t)p->n * nc_encode_out_dim(p);
    double *x = din(in, ni), *y = calloc(no ? no : 1, sizeof *y);
    ref_encode_fwd(p, x, y);
    free(x);
    dout(out, y, no);
    return NC_OK;
}

static nc_status rb_encode_bwd(nc_backend *be, const nc_encode_params *p, nc_buf *in,
                               nc_buf *dy, nc_buf *dx)
{
    (void)be;
    if (p->kind == NC_ENC_SH && (p->dim != 3 || p->n_freqs < 1 || p->n_freqs > 4))
        return nc_set_error(NC_ERR_INVALID, "encode_bwd: SH needs 3-d directions and degree 1..4");
    size_t ni = (size_t)p->n * p->dim, no = (size_t)p->n * nc_encode_out_dim(p);
    double *x = din(in, ni), *g = din(dy, no), *d = calloc(ni ? ni : 1, sizeof *d);
    ref_encode_bwd(p, x, g, d);
    free(x);
    free(g);
    dout(dx, d, ni);
    return NC_OK;
}

static nc_status rb_linear_fwd(nc_backend *be, const nc_linear_params *p,
                               const nc_linear_fwd_args *a)
{
    (void)be;
    size_t K = (size_t)(p->k1 + p->k2);
    double *x1 = din(a->x1, (size_t)p->n * p->k1), *x2 = p->k2 ? din(a->x2, (size_t)p->n * p->k2) : NULL;
    double *w = din(a->w, (size_t)p->out * K), *b = din(a->b, (size_t)p->out);
    size_t ny = (size_t)p->n * p->out;
    double *y = malloc((ny ? ny : 1) * sizeof *y);
    ref_linear_fwd(p, x1, x2, w, b, y);
    free(x1);
    free(x2);
    free(w);
    free(b);
    dout(a->y, y, ny);
    return NC_OK;
}

static nc_status rb_linear_bwd(nc_backend *be, const nc_linear_params *p,
                               const nc_linear_bwd_args *a)
{
    (void)be;
    size_t K = (size_t)(p->k1 + p->k2), ny = (size_t)p->n * p->out;
    size_t n1 = (size_t)p->n * p->k1, n2 = (size_t)p->n * p->k2;
    double *x1 = din(a->x1, n1), *x2 = p->k2 ? din(a->x2, n2) : NULL;
    double *w = din(a->w, (size_t)p->out * K), *y = din(a->y, ny), *dy = din(a->dy, ny);
    double *dz = malloc((ny ? ny : 1) * sizeof *dz);
    double *dx1 = a->dx1 ? (a->accum_dx1 ? din(a->dx1, n1) : calloc(n1 + 1, sizeof(double))) : NULL;
    double *dx2 = a->dx2 && p->k2 ? (a->accum_dx2 ? din(a->dx2, n2) : calloc(n2 + 1, sizeof(double))) : NULL;
    double *dw = a->accum_dw ? din(a->dw, (size_t)p->out * K) : calloc((size_t)p->out * K + 1, sizeof(double));
    double *db = a->db ? (a->accum_dw ? din(a->db, (size_t)p->out) : calloc((size_t)p->out + 1, sizeof(double))) : NULL;
    ref_linear_bwd_opts opt = {a->dy_is_dz, {NULL, NULL}, {a->dx_act[0], a->dx_act[1]}};
    double *ey1 = a->dx_y[0] && dx1 ? din(a->dx_y[0], n1) : NULL;
    double *ey2 = a->dx_y[1] && dx2 ? din(a->dx_y[1], n2) : NULL;
    opt.dx_y[0] = ey1;
    opt.dx_y[1] = ey2;
    ref_linear_bwd(p, x1, x2, w, y, dy, dz, dx1, dx2, dw, db, a->accum_dx1, a->accum_dx2,
                   a->accum_dw, &opt);
    free(ey1);
    free(ey2);
    free(x1);
    free(x2);
    free(w);
    free(y);
    free(dy);
    if (a->dy_is_dz)
        free(dz); /* dz is dy: nothing to write */
    else
        dout(a->dz, dz, ny);
    if (dx1)
        dout(a->dx1, dx1, n1);
    if (dx2)
        dout(a->dx2, dx2, n2);
    dout(a->dw, dw, (size_t)p->out * K);
    if (db)
        dout(a->db, db, (size_t)p->out);
    return NC_OK;
}

static nc_status rb_rays(nc_backend *be, const nc_rays_params *p, const nc_rays_args *a)
{
    (void)be;
    size_t R = (size_t)p->n_rays;
    double *cams = din(a->cams, (size_t)p->n_cams * NC_CAM_FLOATS);
    double *o = malloc((3 * R + 1) * sizeof *o), *d = malloc((3 * R + 1) * sizeof *d);
    double *nr = malloc((R + 1) * sizeof *nr), *fr = malloc((R + 1) * sizeof *fr);
    double *vd = a->viewdir ? malloc((3 * R + 1) * sizeof *vd) : NULL;
    ref_rays(p, cams, a->pix_in ? a->pix_in->host : NULL, o, d, nr, fr, a->pix_out->host, vd);
    free(cams);
    if (vd)
        dout(a->viewdir, vd, 3 * R);
    dout(a->origins, o, 3 * R);
    dout(a->dirs, d, 3 * R);
    dout(a->near, nr, R);
    dout(a->far, fr, R);
    return NC_OK;
}

static nc_status rb_rays_bwd(nc_backend *be, const nc_rays_params *p, const nc_rays_bwd_args *a)
{
    (void)be;
    size_t R = (size_t)p->n_rays, C = (size_t)p->n_cams * NC_CAM_FLOATS;
    double *cams = din(a->cams, C), *go = din(a->g_origins, 3 * R), *gd = din(a->g_dirs, 3 * R);
    double *gv = a->g_viewdir ? din(a->g_viewdir, 3 * R) : NULL;
    double *gc = p->accum ? din(a->g_cams, C) : malloc((C + 1) * sizeof *gc);
    ref_rays_bwd(p, cams, a->pix->host, go, gd, gv, gc);
    free(cams);
    free(go);
    free(gd);
    free(gv);
    dout(a->g_cams, gc, C);
    return NC_OK;
}

static nc_status rb_cam_correct_fwd(nc_backend *be, const nc_cam_correct_params *p, const nc_cam_correct_fwd_args *a)
{
    (void)be;
    size_t C = (size_t)p->n_cams * NC_CAM_FLOATS, K = (size_t)p->n_cams * NC_CORR_FLOATS;
    double *base = din(a->base, C), *corr = din(a->corr, K), *cams = malloc((C + 1) * sizeof *cams);
    ref_cam_correct_fwd(p, base, corr, cams);
    free(base);
    free(corr);
    dout(a->cams, cams, C);
    return NC_OK;
}

static nc_status rb_cam_correct_bwd(nc_backend *be, const nc_cam_correct_params *p, const nc_cam_correct_bwd_args *a)
{
    (void)be;
    size_t C = (size_t)p->n_cams * NC_CAM_FLOATS, K = (size_t)p->n_cams * NC_CORR_FLOATS;
    double *base = din(a->base, C), *corr = din(a->corr, K), *g = din(a->g_cams, C);
    double *gc = malloc((K + 1) * sizeof *gc);
    ref_cam_correct_bwd(p, base, corr, g, gc);
    free(base);
    free(corr);
    free(g);
    dout(a->g_corr, gc, K);
    return NC_OK;
}

static nc_status rb_sample(nc_backend *be, const nc_sample_params *p, const nc_sample_args *a)
{
    (void)be;
    size_t R = (size_t)p->n_rays, S = R * (size_t)p->n_samples;
    double *nr = din(a->near, R), *fr = din(a->far, R);
    double *t = malloc((S + 1) * sizeof *t), *dl = malloc((S + 1) * sizeof *dl);
    ref_sample(p, nr, fr, t, dl, a->ray_start->host, a->ray_count->host);
    free(nr);
    free(fr);
    dout(a->t, t, S);
    dout(a->delta, dl, S);
    return NC_OK;
}

static nc_status rb_points_bwd(nc_backend *be, const nc_points_bwd_params *p, const nc_points_bwd_args *a)
{
    (void)be;
    size_t R = (size_t)p->n_rays, S = packed_total(a->ray_start, a->ray_count, p->n_rays);
    double *d = din(a->dirs, 3 * R), *t = din(a->t, S), *gx = din(a->g_xyz, 3 * S);
    double *gv = a->g_viewdir ? din(a->g_viewdir, 3 * S) : NULL, *rv = a->ray_viewdir ? din(a->ray_viewdir, 3 * R) : NULL;
    double *go = din(a->g_origins, 3 * R), *gd = din(a->g_dirs, 3 * R);
    double *grv = a->g_ray_viewdir ? din(a->g_ray_viewdir, 3 * R) : NULL;
    ref_points_bwd(p, d, a->ray_start->host, a->ray_count->host, t, gx, gv, rv, go, gd, grv);
    free(d);
    free(t);
    free(gx);
    free(gv);
    free(rv);
    dout(a->g_origins, go, 3 * R);
    dout(a->g_dirs, gd, 3 * R);
    if (grv)
        dout(a->g_ray_viewdir, grv, 3 * R);
    return NC_OK;
}

static nc_status rb_points(nc_backend *be, const nc_points_params *p, const nc_points_args *a)
{
    (void)be;
    size_t R = (size_t)p->n_rays, S = packed_total(a->ray_start, a->ray_count, p->n_rays);
    double *o = din(a->origins, 3 * R), *d = din(a->dirs, 3 * R), *t = din(a->t, S);
    double *xyz = malloc((3 * S + 1) * sizeof *xyz), *vd = malloc((3 * S + 1) * sizeof *vd);
    /* samples outside every ray stay as they were */
    const float *fx = a->xyz->host, *fv = a->viewdir->host;
    for (size_t i = 0; i < 3 * S; i++) {
        xyz[i] = fx[i];
        vd[i] = fv[i];
    }
    double *rv = a->ray_viewdir ? din(a->ray_viewdir, 3 * R) : NULL;
    ref_points(p, o, d, a->ray_start->host, a->ray_count->host, t, xyz, vd, rv);
    free(rv);
    free(o);
    free(d);
    free(t);
    dout(a->xyz, xyz, 3 * S);
    dout(a->viewdir, vd, 3 * S);
    return NC_OK;
}

static nc_status rb_composite_fwd(nc_backend *be, const nc_composite_params *p,
                                  const nc_composite_fwd_args *a)
{
    (void)be;
    size_t R = (size_t)p->n_rays, S = packed_total(a->ray_start, a->ray_count, p->n_rays);
    double *sg = din(a->sigma, S), *c = din(a->rgb, 3 * S), *dl = din(a->delta, S);
    double *t = din(a->t, S), *bg = din(a->bg, 3 * R);
    double *orgb = malloc((3 * R + 1) * sizeof(double)), *oacc = malloc((R + 1) * sizeof(double));
    double *odep = malloc((R + 1) * sizeof(double)), *w = din(a->weights, S);
    double *st = a->state ? din(a->state, 8 * R) : NULL;
    if (st) {
        ref_composite_fwd_state(p, a->ray_start->host, a->ray_count->host, sg, c, dl, t, bg, orgb, oacc, odep, w,
                                a->ray_live ? a->ray_live->host : NULL, st);
        dout(a->state, st, 8 * R);
    } else
        ref_composite_fwd(p, a->ray_start->host, a->ray_count->host, sg, c, dl, t, bg, orgb, oacc,
                          odep, w, a->ray_live ? a->ray_live->host : NULL);
    free(sg);
    free(c);
    free(dl);
    free(t);
    free(bg);
    dout(a->out_rgb, orgb, 3 * R);
    dout(a->out_acc, oacc, R);
    dout(a->out_depth, odep, R);
    dout(a->weights, w, S);
    return NC_OK;
}

static nc_status rb_gather_rows(nc_backend *be, const nc_gather_rows_params *p, const nc_gather_rows_args *a)
{
    (void)be;
    const int32_t *rows = a->rows->host;
    size_t ns = 0, nd = (size_t)p->n_rows * (size_t)p->width;
    for (int i = 0; i < p->n_rows; i++)
        ns = (size_t)rows[i] + 1 > ns ? (size_t)rows[i] + 1 : ns;
    double *src = din(a->src, ns * (size_t)p->width), *dst = malloc((nd + 1) * sizeof(double));
    ref_gather_rows(p, rows, src, dst);
    free(src);
    dout(a->dst, dst, nd);
    return NC_OK;
}

static nc_status rb_composite_bwd(nc_backend *be, const nc_composite_params *p,
                                  const nc_composite_bwd_args *a)
{
    (void)be;
    size_t R = (size_t)p->n_rays, S = packed_total(a->ray_start, a->ray_count, p->n_rays);
    double *sg = din(a->sigma, S), *c = din(a->rgb, 3 * S), *dl = din(a->delta, S);
    double *t = din(a->t, S), *bg = din(a->bg, 3 * R);
    double *gr = din(a->g_rgb, 3 * R), *ga = din(a->g_acc, R), *gd = din(a->g_depth, R);
    double *ds = din(a->d_sigma, S), *dc = din(a->d_rgb, 3 * S);
    ref_composite_bwd(p, a->ray_start->host, a->ray_count->host, sg, c, dl, t, bg, gr, ga, gd,
                      ds, dc);
    free(sg);
    free(c);
    free(dl);
    free(t);
    free(bg);
    free(gr);
    free(ga);
    free(gd);
    dout(a->d_sigma, ds, S);
    dout(a->d_rgb, dc, 3 * S);
    return NC_OK;
}

static nc_status rb_resample(nc_backend *be, const nc_resample_params *p,
                             const nc_resample_args *a)
{
    (void)be;
    if (p->n_coarse < 3 || p->n_coarse > 1024 || p->n_fine < 1 || p->n_fine > 1024)
        return nc_set_error(NC_ERR_INVALID, "resample: need 3 <= n_coarse <= 1024 and 1 <= n_fine <= 1024");
    size_t R = (size_t)p->n_rays, No = (size_t)(p->merge ? p->n_coarse + p->n_fine : p->n_fine);
    double *tc = din(a->t_coarse, R * p->n_coarse), *wc = din(a->w_coarse, R * p->n_coarse);
    double *u = din(a->u, R * p->n_fine);
    double *to = malloc((R * No + 1) * sizeof(double)), *dl = malloc((R * No + 1) * sizeof(double));
    ref_resample(p, tc, wc, u, to, dl);
    free(tc);
    free(wc);
    free(u);
    dout(a->t_out, to, R * No);
    dout(a->delta_out, dl, R * No);
    return NC_OK;
}

static size_t max_pix(nc_buf *pix, int n)
{
    const uint32_t *q = pix->host;
    size_t m = 0;
    for (int i = 0; i < n; i++)
        if (q[i] + 1u > m)
            m = q[i] + 1u;
    return m;
}

static nc_status rb_gather(nc_backend *be, const nc_gather_params *p, const nc_gather_args *a)
{
    (void)be;
    size_t R = (size_t)p->n_rays, np = max_pix(a->pix, p->n_rays) * (size_t)p->channels;
    double *img = din(a->images, np);
    double *t = malloc((3 * R + 1) * sizeof(double)), *bg = malloc((3 * R + 1) * sizeof(double));
    ref_gather(p, img, a->pix->host, t, bg);
    free(img);
    dout(a->target, t, 3 * R);
    dout(a->bg_out, bg, 3 * R);
    return NC_OK;
}

static nc_status rb_mse(nc_backend *be, const nc_mse_params *p, const nc_mse_args *a)
{
    (void)be;
    size_t n = (size_t)p->n;
    double *pr = din(a->pred, n), *tg = din(a->target, n);
    double *g = p->accum ? din(a->grad, n) : calloc(n + 1, sizeof(double));
    double loss;
    ref_mse(p, pr, tg, &loss, g);
    free(pr);
    free(tg);
    dout(a->grad, g, n);
    float fl = (float)loss;
    memcpy(a->loss->host, &fl, sizeof fl);
    return NC_OK;
}

static nc_status rb_adam(nc_backend *be, const nc_adam_params *p, const nc_adam_args *a)
{
    (void)be;
    size_t n = (size_t)p->n;
    int32_t skip = 0;
    if (a->skip)
        memcpy(&skip, a->skip->host, sizeof skip);
    if (skip)
        return NC_OK;
    double *x = din(a->param, n), *g = din(a->grad, n), *m = din(a->m, n), *v = din(a->v, n);
    ref_adam(p, x, g, m, v);
    free(g);
    dout(a->param, x, n);
    dout(a->m, m, n);
    dout(a->v, v, n);
    return NC_OK;
}

static nc_status rb_mlp_fused_fwd(nc_backend *be, const nc_mlp_fused_params *p, const nc_mlp_fused_args *a)
{
    (void)be;
    size_t np = a->params->bytes / sizeof(float);
    double *w = din(a->params, np), *x[2] = {NULL, NULL}, *y[NC_FUSED_MAX_LAYERS] = {NULL};
    for (int s = 0; s < 2; s++) /* the inputs' widths: from the layers that read them */
        for (int j = 0; j < p->n_layers && !x[s]; j++)
            for (int q = 0; q < 2; q++)
                if (p->layers[j].src[q] == s && a->inputs[s])
                    x[s] = din(a->inputs[s], (size_t)p->n * p->layers[j].k[q]);
    for (int j = 0; j < p->n_layers; j++)
        y[j] = calloc((size_t)p->n * p->layers[j].out + 1, sizeof(double));
    ref_mlp_fused_fwd(p, w, (const double *const *)x, y);
    for (int j = 0; j < p->n_layers; j++) {
        dout(a->out[j], y[j], (size_t)p->n * p->layers[j].out);
    }
    free(w);
    free(x[0]);
    free(x[1]);
    return NC_OK;
}

static nc_status rb_mlp_fused_bwd(nc_backend *be, const nc_mlp_fused_params *p, const nc_mlp_fused_bwd_args *a)
{
    (void)be;
    size_t np = a->params->bytes / sizeof(float);
    double *w = din(a->params, np), *y[NC_FUSED_MAX_LAYERS] = {NULL}, *d[NC_FUSED_MAX_LAYERS] = {NULL};
    double *gx[2] = {NULL, NULL};
    int kin[2] = {0, 0};
    for (int j = 0; j < p->n_layers; j++) {
        size_t m = (size_t)p->n * p->layers[j].out;
        y[j] = din(a->y[j], m);
        d[j] = din(a->d[j], m);
        for (int q = 0; q < 2; q++)
            if (p->layers[j].src[q] >= 0 && p->layers[j].src[q] < 2)
                kin[p->layers[j].src[q]] = p->layers[j].k[q];
    }
    for (int s = 0; s < 2; s++)
        if (a->gx[s])
            gx[s] = calloc((size_t)p->n * kin[s] + 1, sizeof(double));
    ref_mlp_fused_bwd(p, w, (const double *const *)y, d, gx, a->out_mask);
    for (int j = 0; j < p->n_layers; j++) {
        free(y[j]);
        dout(a->d[j], d[j], (size_t)p->n * p->layers[j].out);
    }
    for (int s = 0; s < 2; s++)
        if (a->gx[s])
            dout(a->gx[s], gx[s], (size_t)p->n * kin[s]);
    free(w);
    return NC_OK;
}

static nc_status rb_mlp_fused_grad(nc_backend *be, const nc_mlp_fused_params *p, const nc_mlp_fused_grad_args *a)
{
    (void)be;
    size_t np = a->params->bytes / sizeof(float), ng = (size_t)a->n_par;
    double *w = din(a->params, np), *x[2] = {NULL, NULL}, *dy[NC_FUSED_MAX_LAYERS] = {NULL}, *gx[2] = {NULL, NULL};
    int kin[2] = {0, 0};
    for (int j = 0; j < p->n_layers; j++) {
        for (int q = 0; q < 2; q++)
            if (p->layers[j].src[q] >= 0 && p->layers[j].src[q] < 2)
                kin[p->layers[j].src[q]] = p->layers[j].k[q];
        if ((a->out_mask >> j) & 1)
            dy[j] = din(a->d[j], (size_t)p->n * p->layers[j].out);
    }
    for (int s = 0; s < 2; s++) {
        if (kin[s])
            x[s] = din(a->inputs[s], (size_t)p->n * kin[s]);
        if (a->gx[s])
            gx[s] = calloc((size_t)p->n * kin[s] + 1, sizeof(double));
    }
    double *g = din(a->grads, ng); /* only the layers' w and b change */
    for (int j = 0; !a->accum && j < p->n_layers; j++) {
        const nc_fused_layer *l = &p->layers[j];
        for (int i = 0; i < l->out * (l->k[0] + l->k[1]); i++)
            g[l->w_off + i] = 0.0;
        for (int i = 0; i < l->out; i++)
            g[l->b_off + i] = 0.0;
    }
    ref_mlp_fused_grad(p, w, (const double *const *)x, (const double *const *)dy, gx, a->out_mask, g);
    dout(a->grads, g, ng);
    for (int s = 0; s < 2; s++) {
        if (a->gx[s])
            dout(a->gx[s], gx[s], (size_t)p->n * kin[s]);
        free(x[s]);
    }
    for (int j = 0; j < p->n_layers; j++)
        free(dy[j]);
    free(w);
    return NC_OK;
}

static nc_status rb_nonfinite(nc_backend *be, const nc_nonfinite_params *p, const nc_nonfinite_args *a)
{
    (void)be;
    if (ref_any_nonfinite((const float *)a->x->host, p->n)) {
        int32_t one = 1;
        memcpy(a->flag->host, &one, sizeof one);
    }
    return NC_OK;
}

static nc_status rb_contract_fwd(nc_backend *be, const nc_contract_params *p, const nc_contract_fwd_args *a)
{
    (void)be;
    size_t n = 3 * (size_t)p->n;
    double *x = din(a->x, n), *y = calloc(n ? n : 1, sizeof *y);
    ref_contract_fwd(p, x, y);
    free(x);
    dout(a->y, y, n);
    return NC_OK;
}

static nc_status rb_contract_bwd(nc_backend *be, const nc_contract_params *p, const nc_contract_bwd_args *a)
{
    (void)be;
    size_t n = 3 * (size_t)p->n;
    double *x = din(a->x, n), *g = din(a->dy, n), *d = calloc(n ? n : 1, sizeof *d);
    ref_contract_bwd(p, x, g, d);
    free(x);
    free(g);
    dout(a->dx, d, n);
    return NC_OK;
}

static nc_status rb_hash_fwd(nc_backend *be, const nc_hash_params *p, const nc_hash_fwd_args *a)
{
    (void)be;
    size_t nt = nc_hash_table_floats(p), no = (size_t)p->n * p->levels * p->feats;
    double *x = din(a->x, 3 * (size_t)p->n), *t = din(a->table, nt), *o = calloc(no ? no : 1, sizeof *o);
    ref_hash_fwd(p, x, t, o);
    free(x);
    free(t);
    dout(a->out, o, no);
    return NC_OK;
}

static nc_status rb_hash_bwd(nc_backend *be, const nc_hash_params *p, const nc_hash_bwd_args *a)
{
    (void)be;
    size_t nt = nc_hash_table_floats(p), no = (size_t)p->n * p->levels * p->feats;
    double *x = din(a->x, 3 * (size_t)p->n), *g = din(a->dout, no), *d = din(a->dtable, nt);
    ref_hash_bwd(p, x, g, d);
    free(x);
    free(g);
    dout(a->dtable, d, nt);
    return NC_OK;
}

static nc_status rb_hash_dx(nc_backend *be, const nc_hash_params *p, const nc_hash_dx_args *a)
{
    (void)be;
    size_t nt = nc_hash_table_floats(p), no = (size_t)p->n * p->levels * p->feats, nx = 3 * (size_t)p->n;
    double *x = din(a->x, nx), *t = din(a->table, nt), *g = din(a->dout, no), *d = din(a->dx, nx);
    ref_hash_dx(p, x, t, g, d);
    free(x);
    free(t);
    free(g);
    dout(a->dx, d, nx);
    return NC_OK;
}

static nc_status rb_occ_points(nc_backend *be, const nc_occ_points_params *p, nc_buf *xyz)
{
    (void)be;
    double *x = calloc(3 * (size_t)p->n_cells + 1, sizeof *x);
    ref_occ_points(p, x);
    dout(xyz, x, 3 * (size_t)p->n_cells);
    return NC_OK;
}

static nc_status rb_occ_update(nc_backend *be, const nc_occ_update_params *p, const nc_occ_update_args *a)
{
    (void)be;
    size_t nc = (size_t)p->G * p->G * p->G;
    double *sg = din(a->sigma, (size_t)p->n_cells), *d = din(a->density, nc);
    ref_occ_update(p, sg, d, a->occ->host);
    free(sg);
    dout(a->density, d, nc);
    return NC_OK;
}

static nc_status rb_march(nc_backend *be, const nc_march_params *p, const nc_march_args *a)
{
    (void)be;
    if (!p->write) {
        ref_march(p, a->origins->host, a->dirs->host, a->near->host, a->far->host, a->occ->host, NULL,
                  a->count->host, a->visited ? a->visited->host : NULL, NULL, NULL);
        return NC_OK;
    }
    size_t total = packed_total(a->start, a->count, p->n_rays);
    double *t = din(a->t, total), *dl = din(a->delta, total);
    ref_march(p, a->origins->host, a->dirs->host, a->near->host, a->far->host, a->occ->host, a->start->host,
              NULL, NULL, t, dl);
    dout(a->t, t, total);
    dout(a->delta, dl, total);
    return NC_OK;
}

nc_status nc_ref_backend_create(nc_backend **out)
{
    nc_backend *be = calloc(1, sizeof *be);
    if (!be)
        return nc_set_error(NC_ERR_NOMEM, "reference backend: out of host memory");
    be->name = "ref";
    be->tunables = "none (the scalar C reference)";
    be->build_id = 0x7265660a; /* one reference: its ops are the C in this build */
    be->buf_alloc = rb_alloc;
    be->buf_free = rb_free;
    be->buf_write = rb_write;
    be->buf_read = rb_read;
    be->buf_fill0 = rb_fill0;
    be->buf_view = rb_view;
    be->view_align = 64;
    be->fused_mlp = 1;
    be->finish = rb_finish;
    be->destroy = rb_destroy;
    be->encode_fwd = rb_encode_fwd;
    be->encode_bwd = rb_encode_bwd;
    be->linear_fwd = rb_linear_fwd;
    be->linear_bwd = rb_linear_bwd;
    be->rays = rb_rays;
    be->rays_bwd = rb_rays_bwd;
    be->points_bwd = rb_points_bwd;
    be->hash_dx = rb_hash_dx;
    be->cam_correct_fwd = rb_cam_correct_fwd;
    be->cam_correct_bwd = rb_cam_correct_bwd;
    be->sample = rb_sample;
    be->points = rb_points;
    be->composite_fwd = rb_composite_fwd;
    be->composite_bwd = rb_composite_bwd;
    be->gather_rows = rb_gather_rows;
    be->resample = rb_resample;
    be->gather = rb_gather;
    be->mse = rb_mse;
    be->adam = rb_adam;
    be->nonfinite = rb_nonfinite;
    be->contract_fwd = rb_contract_fwd;
    be->contract_bwd = rb_contract_bwd;
    be->mlp_fused_fwd = rb_mlp_fused_fwd;
    be->mlp_fused_bwd = rb_mlp_fused_bwd;
    be->mlp_fused_grad = rb_mlp_fused_grad;
    be->hash_fwd = rb_hash_fwd;
    be->hash_bwd = rb_hash_bwd;
    be->occ_points = rb_occ_points;
    be->occ_update = rb_occ_update;
    be->march = rb_march;
    *out = be;
    return NC_OK;
}
