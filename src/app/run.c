/* A training run's directory (run.h). */
#include "run.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "nerfcl/checkpoint.h"

/* The checkpoint's tensors: every registered parameter set with its Adam
 * moments (nerf.h), then the occupancy density. */
typedef struct {
    int n;
    char name[3 * NC_NERF_MAX_SETS + 1][64];
    nc_buf *buf[3 * NC_NERF_MAX_SETS + 1];
    size_t count[3 * NC_NERF_MAX_SETS + 1];
} ckpt_slots;

static void slots_of(nc_nerf *n, ckpt_slots *s)
{
    s->n = 0;
    for (int k = 0; k < n->n_sets; k++) {
        const nc_nerf_param_set *ps = &n->sets[k];
        nc_buf *src[3] = {ps->param, ps->m, ps->v};
        for (int p = 0; p < 3; p++) {
            snprintf(s->name[s->n], sizeof s->name[0], "%s", ps->tensor[p]);
            s->buf[s->n] = src[p];
            s->count[s->n++] = ps->count;
        }
    }
    if (n->occ_density) {
        snprintf(s->name[s->n], sizeof s->name[0], "occ.density");
        s->buf[s->n] = n->occ_density;
        s->count[s->n++] = (size_t)n->cfg.occ_res * n->cfg.occ_res * n->cfg.occ_res;
    }
}

nc_status nc_run_save_ckpt(const char *run, nc_nerf *n, const nc_run_config *rc, long step)
{
    ckpt_slots sl;
    slots_of(n, &sl);
    nc_ckpt c = {0};
    nc_status s = NC_OK;
    for (int i = 0; i < sl.n && s == NC_OK; i++) {
        nc_ckpt_tensor *t = &c.t[c.n++];
        snprintf(t->name, sizeof t->name, "%s", sl.name[i]);
        t->count = sl.count[i];
        t->data = malloc(t->count * 4);
        s = n->be->buf_read(sl.buf[i], 0, t->count * 4, t->data);
        for (size_t q = 0; s == NC_OK && q < t->count; q++)
            if (!isfinite(t->data[q]))
                s = nc_set_error(NC_ERR_NUMERIC, "%s became non-finite (element %zu is %g)", t->name, q,
                                 (double)t->data[q]);
    }
    c.step = step;
    c.config_json = nc_run_config_to_json(rc);
    char path[2048];
    snprintf(path, sizeof path, "%s/ckpt.safetensors", run);
    if (s == NC_OK)
        s = nc_ckpt_write(path, &c);
    nc_ckpt_free(&c);
    return s;
}

nc_status nc_run_load_ckpt(const char *path, nc_nerf *n, long *step)
{
    nc_ckpt c;
    NC_CHECK(nc_ckpt_read(path, &c));
    ckpt_slots sl;
    slots_of(n, &sl);
    nc_status s = NC_OK;
    for (int i = 0; i < sl.n && s == NC_OK; i++) {
        const nc_ckpt_tensor *t = nc_ckpt_find(&c, sl.name[i]);
        if (!t || t->count != sl.count[i])
            s = nc_set_error(NC_ERR_PARSE, "%s: tensor %s missing or of the wrong size for this model", path,
                             sl.name[i]);
        else
            s = n->be->buf_write(sl.buf[i], 0, t->count * 4, t->data);
    }
    *step = c.step;
    nc_ckpt_free(&c);
    if (s == NC_OK)
        s = nc_nerf_occ_reload(n);
    return s;
}

/* near/far of the config, or the scene's where the config leaves them 0 */
const char *nc_run_scene_bounds(nc_nerf_config *c, const nc_scene *s, const nc_app_out *o)
{
    const char *from = "the config";
    if (c->contract && c->box_size <= 0) { /* contracted space is the ball or cube of radius 2 */
        c->box_min[0] = c->box_min[1] = c->box_min[2] = -2.0f;
        c->box_size = 4.0f;
        nc_say(o, "scene box [-2 -2 -2] + 4 (contracted space: |x| > 1 is mapped into radius 2)\n");
    }
    if (c->ndc_near > 0 && c->box_size <= 0) { /* NDC space is the cube [-1, 1]^3 */
        c->box_min[0] = c->box_min[1] = c->box_min[2] = -1.0f;
        c->box_size = 2.0f;
    }
    if (c->box_size <= 0 && (c->pos_enc == NC_POS_HASH || c->occ_res > 0)) {
        memcpy(c->box_min, s->box_min, sizeof c->box_min);
        c->box_size = s->box_size;
        nc_say(o, "scene box [%.3g %.3g %.3g] + %.3g (from %s)\n", (double)c->box_min[0], (double)c->box_min[1],
               (double)c->box_min[2], (double)c->box_size, s->box_from);
    }
    if (c->near <= 0) {
        c->near = s->near;
        from = s->bounds_from;
    }
    if (c->far <= 0) {
        c->far = s->far;
        from = s->bounds_from;
    }
    return from;
}

nc_status nc_run_open(const char *run, const char *data, const char *split, int downscale, const char *device,
                      nc_run *out)
{
    memset(out, 0, sizeof *out);
    char cpath[2048], kpath[2048];
    snprintf(cpath, sizeof cpath, "%s/config.json", run);
    snprintf(kpath, sizeof kpath, "%s/ckpt.safetensors", run);
    char *txt = nc_read_text(cpath);
    if (!txt)
        return nc_set_error(NC_ERR_IO, "%s: cannot read (is %s a training run?)", cpath, run);
    nc_run_defaults(&out->rc);
    nc_status s = nc_run_config_from_json(txt, cpath, &out->rc);
    free(txt);
    NC_CHECK(s);
    nc_llff_options lo;
    nc_llff_defaults(&lo);
    lo.holdout = out->rc.holdout;
    lo.kind = out->rc.scene_kind; /* the training run's frame */
    NC_CHECK(nc_scene_load_opts(data ? data : out->rc.data, split, downscale > 0 ? downscale : out->rc.downscale,
                                &lo, &out->scene));
    nc_run_scene_bounds(&out->rc.nerf, &out->scene, NULL);
    NC_CHECK(nc_backend_open(device, &out->be));
    NC_CHECK(nc_nerf_create(out->be, &out->rc.nerf, &out->n));
    return nc_run_load_ckpt(kpath, out->n, &out->step);
}

void nc_run_close(nc_run *r)
{
    if (r->n)
        nc_nerf_destroy(r->n);
    if (r->be)
        nc_backend_destroy(r->be);
    nc_scene_free(&r->scene);
    memset(r, 0, sizeof *r);
}
