/* The trainer (trainer.h). */
#define _POSIX_C_SOURCE 200809L
#include "trainer.h"

#include <cjson/cJSON.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "nerfcl/checkpoint.h"
#include "nerfcl/env.h"
#include "nerfcl/fnv.h"
#include "nerfcl/metrics.h"
#include "nerfcl/nerf.h"
#include "nerfcl/plot.h"
#include "nerfcl/scene.h"
#include "cameras.h"
#include "grid.h"
#include "render.h"
#include "run.h"
#include "run_config.h"
#include "view_model.h"

struct nc_trainer {
    nc_train_opts o;
    const nc_app_out *out;
    void (*progress)(void *, const nc_train_progress *);
    void *user;
    char run[2048];
    nc_run_config rc;
    nc_scene train, val;
    int have_val;
    float *truth_cams; /* the controlled test: the training cameras as loaded */
    double lens;       /* and its focal error (1 + F), which the held-out views share */
    nc_backend *be;
    nc_nerf *n;
    FILE *mcsv;
    float *render, *gt;
    double t0, budget, val_psnr, view_s;
    double iv_samples, iv_rays; /* the training steps' marched samples and rays since the last metrics row */
    long step0, step, stop, skipped, skipped_run, view_frames;
    int snap_at;
    nc_viewer *viewer;
    nc_view_model vm;
    nc_dist *dist;
    int writer; /* rank 0 (or one process): writes the run directory, evaluates, reports */
};

void nc_train_defaults(nc_train_opts *o)
{
    memset(o, 0, sizeof *o);
    o->preset = "small";
    o->iters = o->steps = o->downscale = o->holdout = -1;
    o->minutes = -1;
    o->seed = -1;
    o->bkgd = o->ndc = o->refine = o->kind = -1;
    o->view_port = 7007;
}

/* What an unbounded capture needs (mip-NeRF 360): points contracted into
 * radius 2 before the encoding (a cube with contract=cube), samples uniform
 * in g(t) = t/2 below 1 and 1 - 1/(2t) beyond, to far = inf, the last
 * sample taking the sky; a preset's occupancy grid covers contracted space. */
/* The camera refinement's rate, penalty, decay and coarse to fine, each
 * left unset (negative) chosen from the kind of capture and printed.  An
 * object on a transparent background: its silhouettes pin every view, so
 * the corrections move at 0.3 x the learning rate with no penalty while the
 * hash levels fade in over 800 steps (data/objects, cameras perturbed 2 deg /
 * 5% / +10%: rotation error 1.98 -> 0.59 deg in 1500 steps; at the other
 * kinds' settings 1.63).  Opaque photos (forward-facing, a walk-around): the
 * scene can bend to follow a drifting camera, and at those settings
 * data/forward's exact poses diverged (0.39 x: 0.76 deg mean, 8.7 worst,
 * 5.2 dB lost), so 0.1 x with an L2 of 1e-3, halved every 300 steps so the
 * corrections' random walk settles (data/forward's exact poses: 0.07 deg
 * mean, 0.40 dB lost; not decayed 0.12 deg, 0.73 dB). */
static void choose_camera_rate(nc_nerf_config *c, nc_scene_kind kind, const nc_app_out *out)
{
    static const struct {
        float lr, l2, half;
        int c2f;
        const char *why;
    } rule[2] = {{0.1f, 1e-3f, 300.0f, 0, "opaque photos: the scene can follow a drifting camera"},
                 {0.3f, 0.0f, 0.0f, 800, "an object on a transparent background: its silhouettes pin the views"}};
    int r = kind == NC_KIND_OBJECT;
    if (c->cam_lr_scale >= 0 && c->cam_l2 >= 0 && c->cam_lr_half >= 0 && c->cam_c2f >= 0)
        return; /* all given (or a resumed run's) */
    if (c->cam_lr_scale < 0)
        c->cam_lr_scale = rule[r].lr;
    if (c->cam_l2 < 0)
        c->cam_l2 = rule[r].l2;
    if (c->cam_lr_half < 0)
        c->cam_lr_half = rule[r].half;
    if (c->cam_c2f < 0)
        c->cam_c2f = c->pos_enc == NC_POS_HASH ? rule[r].c2f : 0;
    nc_say(out, "cameras: rate, penalty, decay and coarse to fine from the capture (%s; --set cam_lr_scale / "
           "cam_l2 / cam_lr_half / cam_c2f to choose)\n", rule[r].why);
}

static void unbounded_model(nc_nerf_config *c, const nc_app_out *out)
{
    if (!c->contract)
        c->contract = 2;
    c->lindisp = 2;
    c->ndc_near = 0;
    char occ[256];
    if (c->occ_res > 0)
        snprintf(occ, sizeof occ, "; occupancy grid %d^3 over contracted space, %d candidates per ray, at most %d samples",
                 c->occ_res, c->march_cand > 0 ? c->march_cand : c->n_coarse, c->n_coarse);
    else
        snprintf(occ, sizeof occ, "; %d stratified samples per ray", c->n_coarse);
    nc_say(out, "unbounded model: points contracted (%s, |x| > 1 into radius 2), samples spaced as mip-NeRF 360 "
           "(linear to t = 1, then in disparity) to far = inf%s\n", c->contract == 2 ? "ball" : "cube", occ);
}

/* RUN/curve.png from the whole RUN/metrics.csv (resumed runs included):
 * train PSNR per logged step, held-out PSNR as dots */
static void plot_curve(const char *run, const nc_app_out *out)
{
    char path[2100];
    snprintf(path, sizeof path, "%s/metrics.csv", run);
    FILE *f = fopen(path, "r");
    if (!f)
        return;
    size_t cap = 0, n = 0;
    double *x = NULL, *tp = NULL, *vp = NULL;
    char line[512];
    while (fgets(line, sizeof line, f)) {
        long st;
        double t, loss, p;
        char vbuf[64] = "";
        if (sscanf(line, "%ld,%lf,%lf,%lf,%63[^,],", &st, &t, &loss, &p, vbuf) < 4)
            continue;
        if (n == cap) {
            cap = cap ? 2 * cap : 1024;
            double *nx = realloc(x, sizeof(double) * cap), *nt = realloc(tp, sizeof(double) * cap),
                   *nv = realloc(vp, sizeof(double) * cap);
            x = nx ? nx : x;
            tp = nt ? nt : tp;
            vp = nv ? nv : vp;
            if (!nx || !nt || !nv)
                break;
        }
        x[n] = (double)st;
        tp[n] = p;
        vp[n] = vbuf[0] ? atof(vbuf) : NAN;
        n++;
    }
    fclose(f);
    nc_plot_series s[2] = {{x, tp, (int)n, {0.12f, 0.47f, 0.71f}, 0, "train PSNR"},
                           {x, vp, (int)n, {1.0f, 0.5f, 0.05f}, 1, "held-out PSNR"}};
    nc_plot_params pp = {640, 400, "step", "PSNR (dB)"};
    snprintf(path, sizeof path, "%s/curve.png", run);
    if (nc_plot_png(path, &pp, s, 2) != NC_OK)
        nc_warn(out, "%s (training is not affected)", nc_last_error());
    free(x);
    free(tp);
    free(vp);
}

static nc_status write_json(const char *path, char *js)
{
    nc_status s = js ? nc_write_atomic(path, js, strlen(js)) : nc_set_error(NC_ERR_NOMEM, "out of host memory");
    free(js);
    return s;
}

/* the run's config: from RUN/config.json when resuming, else the preset,
 * the config file, the settings and the options, in that order */
static nc_status merge_config(const nc_train_opts *o, nc_run_config *rc)
{
    if (o->resume) {
        char cpath[2100];
        snprintf(cpath, sizeof cpath, "%s/config.json", o->resume);
        char *txt = nc_read_text(cpath);
        if (!txt)
            return nc_set_error(NC_ERR_IO, "--resume: %s: cannot read", cpath);
        nc_run_defaults(rc);
        nc_status s = nc_run_config_from_json(txt, cpath, rc);
        free(txt);
        return s;
    }
    NC_CHECK(nc_run_preset(o->preset, rc));
    snprintf(rc->data, sizeof rc->data, "%s", o->data);
    if (o->config) {
        char *txt = nc_read_text(o->config);
        if (!txt)
            return nc_set_error(NC_ERR_IO, "%s: cannot read config file", o->config);
        nc_status s = nc_run_config_from_json(txt, o->config, rc);
        free(txt);
        NC_CHECK(s);
    }
    for (int i = 0; i < o->n_sets; i++) {
        const char *eq = strchr(o->sets[i], '=');
        if (!eq || eq == o->sets[i] || eq - o->sets[i] > 255)
            return nc_set_error(NC_ERR_INVALID, "--set needs KEY=VALUE, got '%s'", o->sets[i]);
        char key[256], *end;
        snprintf(key, sizeof key, "%.*s", (int)(eq - o->sets[i]), o->sets[i]);
        double v = strtod(eq + 1, &end);
        cJSON *one = cJSON_CreateObject(); /* a number where it reads as one, else a string */
        if (*end == 0 && end != eq + 1)
            cJSON_AddNumberToObject(one, key, v);
        else
            cJSON_AddStringToObject(one, key, eq + 1);
        char *js = cJSON_PrintUnformatted(one);
        cJSON_Delete(one);
        nc_status s = js ? nc_run_config_from_json(js, "--set", rc) : nc_set_error(NC_ERR_NOMEM, "out of host memory");
        free(js);
        NC_CHECK(s);
    }
    if (o->iters > 0)
        rc->iters = o->iters;
    if (o->downscale > 0)
        rc->downscale = o->downscale;
    if (o->holdout >= 0)
        rc->holdout = o->holdout;
    if (o->seed >= 0)
        rc->nerf.seed = (uint64_t)o->seed;
    if (o->bkgd == 0 || o->bkgd == 1) {
        rc->nerf.bg[0] = rc->nerf.bg[1] = rc->nerf.bg[2] = (float)o->bkgd;
        rc->nerf.random_bg = 0;
    } else if (o->bkgd == 2)
        rc->nerf.random_bg = 1;
    if (o->kind >= 0)
        rc->scene_kind = (nc_scene_kind)o->kind;
    return NC_OK;
}

/* the model the capture needs, from the data (each choice said) */
static void choose_model(nc_trainer *t)
{
    const nc_train_opts *o = &t->o;
    nc_run_config *rc = &t->rc;
    const nc_scene *tr = &t->train;
    rc->scene_kind = tr->kind;
    if (o->ndc == 1 || (o->ndc < 0 && tr->kind == NC_KIND_FORWARD && rc->nerf.ndc_near <= 0))
        rc->nerf.ndc_near = 1.0f;
    if (o->ndc == 0)
        rc->nerf.ndc_near = 0.0f;
    if (rc->nerf.ndc_near <= 0 && tr->kind == NC_KIND_FORWARD) /* unbounded in depth without NDC */
        rc->nerf.lindisp = 1;
    char grids[768];
    nc_size_grids(&rc->nerf, tr, grids, sizeof grids); /* before the kind's model: it prints them */
    if (grids[0])
        nc_say(t->out, "%s (from the scene; --set hash_max_res / hash_log2_size / occ_res to choose)\n", grids);
    if (tr->kind == NC_KIND_UNBOUNDED)
        unbounded_model(&rc->nerf, t->out);
    /* camera refinement (auto): on for poses from structure from motion,
     * off for a renderer's exact ones.  Scored cross-fitted (each half of a
     * held-out image from its camera aligned on the other half: no held-out
     * pixel scores a fit it took part in), refining COLMAP's garden poses
     * made the better scene on every seed measured and its forward poses
     * one as good (README, camera refinement); placed without the held-out
     * images the figure is lower, since a held-out camera never gets the
     * corrections its neighbours got */
    if (o->refine >= 0)
        rc->nerf.refine_cams = o->refine;
    else if (tr->posed_by_sfm)
        rc->nerf.refine_cams = 1;
    if (rc->nerf.refine_cams && rc->nerf.cam_focal_rate < 0) {
        /* a forward-facing capture (cameras translating about one view
         * direction) cannot tell a longer focal from a deeper scene: with
         * every depth and the focal scaled alike the images are the same,
         * so refining the focal there only lets it drift (data/forward's
         * exact poses: x 0.92 in 1500 steps, 1.2 of the 1.9 dB refinement
         * cost); around an object or a walk-around the views pin it */
        static const struct {
            float rate;
            const char *what, *why;
        } rule[2] = {{1.0f, "refined at the poses' rate", "views from around the scene fix the focal"},
                     {0.0f, "held", "forward-facing: the focal and the scene's depth trade off"}};
        int f = tr->kind == NC_KIND_FORWARD;
        rc->nerf.cam_focal_rate = rule[f].rate;
        nc_say(t->out, "cameras: focal %s (%s; --set cam_focal_rate=R to choose)\n", rule[f].what, rule[f].why);
    }
    if (rc->nerf.refine_cams && rc->nerf.cam_dolly < 0) {
        /* a longer lens with the rig farther from what it looks at gives
         * the same images but for perspective: the weakest direction the
         * corrections have, which per-view translations follow only
         * together (their penalty and decay hold them back), so one number
         * for it.  Measured (README, camera refinement): around an object
         * it brought a +10% focal back to +0.2% in 3000 steps (+4.3%
         * without); on the garden's exact poses it wandered (focal x 1.023,
         * held-out -0.8 dB placed): a weakly pinned number that Adam moves
         * at full rate; forward-facing captures hold the focal */
        static const struct {
            float rate;
            const char *what, *why;
        } rule[3] = {{1.0f, "the dolly refined (the rig's distance to where its axes meet, the focal with it) at the "
                            "poses' rate", "an object: a wrong lens shows only in perspective"},
                     {0.0f, "no dolly", "the focal held"},
                     {0.0f, "no dolly", "a walk-around: it wanders on exact poses"}};
        int r = nc_nerf_focal_rate(&rc->nerf) == 0 ? 1 : tr->kind == NC_KIND_OBJECT ? 0 : 2;
        rc->nerf.cam_dolly = rule[r].rate;
        nc_say(t->out, "cameras: %s (%s; --set cam_dolly=R to choose)\n", rule[r].what, rule[r].why);
    }
    if (rc->nerf.refine_cams)
        choose_camera_rate(&rc->nerf, tr->kind, t->out);
    if (rc->nerf.refine_cams) {
        char focal[64] = "the focal held", half[64] = "";
        if (rc->nerf.cam_lr_half > 0)
            snprintf(half, sizeof half, ", halved every %g steps", (double)rc->nerf.cam_lr_half);
        if (nc_nerf_focal_rate(&rc->nerf) != 0)
            snprintf(focal, sizeof focal, "one focal scale at %g x their rate", (double)nc_nerf_focal_rate(&rc->nerf));
        nc_say(t->out, "cameras: refined while training (%s; per view a rotation and a translation, %s; "
               "from step %d at %g x the learning rate%s, L2 %g)\n",
               o->refine == 1 ? "--refine-cameras on"
               : o->refine < 0 && tr->posed_by_sfm ? "posed by structure from motion; --refine-cameras off to keep them"
                                                  : "refine_cams in the config",
               focal, rc->nerf.cam_start,
               (double)rc->nerf.cam_lr_scale, half, (double)rc->nerf.cam_l2);
        if (rc->nerf.cam_c2f > 0 && rc->nerf.pos_enc == NC_POS_HASH)
            nc_say(t->out, "cameras: hash levels coarse to fine while refining: %g of %d on at step 0, all by step %d\n",
                   (double)rc->nerf.cam_c2f_from, rc->nerf.hash_levels, rc->nerf.cam_c2f);
    } else if (o->refine == 0)
        nc_say(t->out, "cameras: as given (--refine-cameras off)\n");
    else
        nc_say(t->out, "cameras: as given (a renderer's exact poses; --refine-cameras on refines them)\n");
    if (rc->nerf.ndc_near > 0)
        nc_say(t->out, "rays: NDC with the near plane at %g (forward-facing cameras)\n", (double)rc->nerf.ndc_near);
    else if (rc->nerf.lindisp == 1)
        nc_say(t->out, "rays: samples linear in disparity (forward-facing, NDC off)\n");
}

static nc_status open_local(nc_trainer *t, const nc_train_opts *o, const nc_app_out *out)
{
    NC_CHECK(merge_config(o, &t->rc));
    nc_run_config *rc = &t->rc;
    const char *data = o->resume ? rc->data : o->data;
    snprintf(t->run, sizeof t->run, "%s", o->resume ? o->resume : o->out);
    if (o->minutes >= 0)
        rc->minutes = o->minutes;
    if (t->writer && nc_mkdir_p(t->run) != 0)
        return nc_set_error(NC_ERR_IO, "%s: cannot create the run directory: %s", t->run, strerror(errno));
    nc_llff_options lo;
    nc_llff_defaults(&lo);
    lo.holdout = rc->holdout;
    lo.kind = rc->scene_kind;
    NC_CHECK(nc_scene_load_opts(data, "train", rc->downscale, &lo, &t->train));
    lo.kind = t->train.kind; /* the held-out views in the training views' frame */
    t->have_val = nc_scene_load_opts(data, "val", rc->downscale, &lo, &t->val) == NC_OK;
    nc_say(out, "scene kind: %s (%s)\n", nc_scene_kind_name(t->train.kind), t->train.kind_why);
    if (o->perturb) {
        size_t cb = sizeof(float) * NC_CAM_FLOATS * (size_t)t->train.n_views;
        if (!(t->truth_cams = malloc(cb)))
            return nc_set_error(NC_ERR_NOMEM, "out of host memory");
        memcpy(t->truth_cams, t->train.cams, cb);
        t->lens = 1 + o->perturb_focal;
        nc_cameras_perturb(&t->train, o->perturb_deg, o->perturb_trans, o->perturb_focal, rc->nerf.seed);
        nc_say(out, "cameras perturbed: %g deg about a random axis, centre moved %g x its distance, focal x %g\n",
               o->perturb_deg, o->perturb_trans, 1 + o->perturb_focal);
    }
    if (!o->resume)
        choose_model(t);
    const char *bounds = nc_run_scene_bounds(&rc->nerf, &t->train, out);
    nc_say(out, "scene %s: %d training views %dx%d (%s), near %.3g far %.3g (from %s)%s\n", data, t->train.n_views,
           t->train.w, t->train.h, t->train.channels == 4 ? "RGBA" : "RGB", (double)rc->nerf.near, (double)rc->nerf.far,
           bounds, t->have_val ? "" : "; no val split");
    if (t->train.note[0])
        nc_say(out, "%s\n", t->train.note);
    if (t->train.norm_desc[0])
        nc_say(out, "normalised: %s\n", t->train.norm_desc);
    NC_CHECK(nc_backend_open(o->device, &t->be));
    nc_say(out, "device: %s\n", t->be->name);
    NC_CHECK(nc_nerf_create(t->be, &rc->nerf, &t->n));
    NC_CHECK(nc_nerf_set_data(t->n, t->train.cams, t->train.n_views, t->train.w, t->train.h, t->train.channels,
                              t->train.images));
    t->n->debug_nan_step = nc_env_read().debug_nan_step;
    if (o->resume) {
        char kpath[2100];
        snprintf(kpath, sizeof kpath, "%s/ckpt.safetensors", o->resume);
        NC_CHECK(nc_run_load_ckpt(kpath, t->n, &t->step0));
        nc_say(out, "resumed %s at step %ld\n", kpath, t->step0);
    } else if (t->writer) {
        char cpath[2100];
        snprintf(cpath, sizeof cpath, "%s/config.json", t->run);
        NC_CHECK(write_json(cpath, nc_run_config_to_json(rc)));
    }
    if (!t->writer)
        return NC_OK; /* the other ranks train only */
    char mpath[2100];
    snprintf(mpath, sizeof mpath, "%s/metrics.csv", t->run);
    if (!(t->mcsv = fopen(mpath, o->resume ? "a" : "w")))
        return nc_set_error(NC_ERR_IO, "%s: cannot write: %s", mpath, strerror(errno));
    if (!o->resume)
        fprintf(t->mcsv, "step,time_s,loss,train_psnr,val_psnr,lr,samples_per_ray\n");
    if (t->have_val) {
        t->render = malloc(sizeof(float) * t->val.w * t->val.h * 3);
        t->gt = malloc(sizeof(float) * t->val.w * t->val.h * 3);
        if (!t->render || !t->gt)
            return nc_set_error(NC_ERR_NOMEM, "out of host memory");
        nc_scene_gt_rgb(&t->val, 0, rc->nerf.bg, t->gt);
    }
    /* --view: the viewer's page while training; its renders are served
     * between steps by this thread (the model is never shared) and change
     * nothing training computes */
    t->vm.n = t->n;
    if (o->view) { /* rank 0's (the others have returned) */
        char *js = nc_view_scene_json(&t->train, &rc->nerf, t->step0);
        nc_viewer_opts vo = {o->view_host, o->view_port, js};
        nc_status vs = js ? nc_viewer_start(&vo, &t->viewer) : nc_set_error(NC_ERR_NOMEM, "view: out of memory");
        free(js);
        NC_CHECK(vs);
        if (o->view_host && strcmp(o->view_host, "127.0.0.1"))
            nc_warn(out, "WARNING: the viewer listens on %s:%d: anyone who can reach this machine there can see "
                    "the scene and make it render", o->view_host, nc_viewer_port(t->viewer));
        nc_say(out, "viewer: http://%s:%d/ (while training)\n", o->view_host ? o->view_host : "127.0.0.1",
               nc_viewer_port(t->viewer));
    }
    return NC_OK;
}

/* what the ranks of one run must share, and whether each opened */
typedef struct {
    int32_t status, passes;
    uint64_t build, scene, config, model;
    char msg[464];
} rank_card;

static void card_of(nc_trainer *t, nc_status s, rank_card *c)
{
    memset(c, 0, sizeof *c);
    c->status = (int32_t)s;
    if (s != NC_OK) {
        snprintf(c->msg, sizeof c->msg, "%s", nc_last_error());
        return;
    }
    c->build = t->be->build_id;
    uint64_t h = NC_FNV_INIT;
    const nc_scene *sc = &t->train;
    int dims[4] = {sc->n_views, sc->w, sc->h, sc->channels};
    h = nc_fnv1a(h, dims, sizeof dims);
    h = nc_fnv1a(h, sc->cams, sizeof(float) * NC_CAM_FLOATS * (size_t)sc->n_views);
    c->scene = nc_fnv1a(h, sc->images, sizeof(float) * (size_t)sc->n_views * sc->w * sc->h * sc->channels);
    /* the settings, but not where each rank found the data */
    cJSON *js = NULL;
    char *txt = nc_run_config_to_json(&t->rc), *flat = NULL;
    if (txt && (js = cJSON_Parse(txt))) {
        cJSON_DeleteItemFromObject(js, "data");
        flat = cJSON_PrintUnformatted(js);
    }
    c->config = flat ? nc_fnv1a(NC_FNV_INIT, flat, strlen(flat)) : 0;
    free(txt);
    free(flat);
    cJSON_Delete(js);
    /* the model as it starts (initialised from the seed, or a checkpoint) */
    h = nc_fnv1a(NC_FNV_INIT, &t->step0, sizeof t->step0);
    for (int k = 0; k < t->n->n_sets; k++) {
        const nc_nerf_param_set *ps = &t->n->sets[k];
        float *buf = malloc(4 * ps->count);
        nc_buf *b3[3] = {ps->param, ps->m, ps->v};
        for (int j = 0; j < 3 && buf; j++)
            if (t->be->buf_read(b3[j], 0, 4 * ps->count, buf) == NC_OK)
                h = nc_fnv1a(h, buf, 4 * ps->count);
        free(buf);
    }
    c->model = h;
    c->passes = t->n->n_passes;
}

/* every rank's card to every rank: one failure or difference fails all
 * ranks alike (each returns it, rank 0 reports it), so none waits forever */
static nc_status agree(nc_trainer *t, nc_status s, const nc_app_out *out)
{
    nc_dist *d = t->dist;
    const char *who = strcmp(d->what, "mpi") ? d->what : "MPI"; /* the refusals' prefix */
    rank_card mine, *all = NULL;
    card_of(t, s, &mine);
    size_t lens[NC_DIST_MAX_RANKS];
    if (d->size > NC_DIST_MAX_RANKS)
        return nc_set_error(NC_ERR_INVALID, "%d ranks is more than %d", d->size, NC_DIST_MAX_RANKS);
    NC_CHECK(d->allgather(d, &mine, sizeof mine, (void **)&all, lens));
    nc_status r = NC_OK;
    for (int k = 0; k < d->size && r == NC_OK; k++)
        if (all[k].status != NC_OK)
            r = k == 0 ? nc_set_error((nc_status)all[k].status, "%s", all[0].msg)
                       : nc_set_error((nc_status)all[k].status, "rank %d: %s", k, all[k].msg);
    for (int k = 1; k < d->size && r == NC_OK; k++) {
        const char *what =
            all[k].build != all[0].build    ? "computes with different kernels than rank 0 (device, kernel sources, "
                                              "build options or tuning differ): the same build and device on every rank"
            : all[k].scene != all[0].scene  ? "loaded a different scene than rank 0 (its images or cameras differ)"
            : all[k].config != all[0].config ? "has different settings than rank 0 (preset, config file, --set or options)"
            : all[k].model != all[0].model   ? "starts from a different model than rank 0 (its checkpoint differs)"
                                             : NULL;
        if (what)
            r = nc_set_error(NC_ERR_INVALID, "%s: rank %d %s", who, k, what);
    }
    if (r == NC_OK && d->size > all[0].passes) {
        const nc_nerf_config *c = &t->rc.nerf;
        int ch = c->n_rays / d->size;
        r = nc_set_error(NC_ERR_INVALID, "%s: %d rays in passes of %d is %d pass%s for %d ranks; each rank renders "
                         "whole passes: --set chunk=%d (or less) gives each rank work, and a plain run with the same "
                         "chunk the same result", who, c->n_rays, c->chunk > 0 ? c->chunk : c->n_rays, all[0].passes,
                         all[0].passes == 1 ? "" : "es", d->size, ch > 0 ? ch : 1);
    }
    free(all);
    if (r == NC_OK) {
        int f, e;
        t->n->dist = d;
        nc_nerf_dist_passes(t->n, 0, &f, &e);
        nc_say(out, "%s: %d ranks; the batch's %d passes of %d rays shared out (rank 0: %d), gradients added in pass "
               "order: the same result as one process\n", d->what, d->size, t->n->n_passes,
               t->rc.nerf.chunk > 0 ? t->rc.nerf.chunk : t->rc.nerf.n_rays, e - f);
    }
    return r;
}

nc_status nc_trainer_open(const nc_train_opts *o, const nc_app_out *out,
                          void (*progress)(void *user, const nc_train_progress *p), void *user, nc_trainer **tp)
{
    *tp = NULL;
    nc_trainer *t = calloc(1, sizeof *t);
    if (!t)
        return nc_set_error(NC_ERR_NOMEM, "out of host memory");
    *tp = t;
    t->o = *o;
    t->out = out;
    t->progress = progress;
    t->user = user;
    t->val_psnr = NAN;
    t->dist = o->dist; /* one rank too reduces through the ranks' path (what the tests compare) */
    t->writer = !o->dist || o->dist->rank == 0;
    nc_status s = open_local(t, o, out);
    if (t->dist)
        s = agree(t, s, out);
    NC_CHECK(s);
    const nc_run_config *rc = &t->rc;
    t->step = t->step0;
    t->stop = o->steps > 0 && t->step0 + o->steps < rc->iters ? t->step0 + o->steps : rc->iters;
    t->budget = rc->minutes > 0 ? rc->minutes * 60.0 : 0;
    t->t0 = nc_now();
    return NC_OK;
}

/* RUN/snap_<M>min: a run directory of its own (config + checkpoint) */
static void snapshot(nc_trainer *t, double minutes)
{
    char sd[2100], cp[2200];
    snprintf(sd, sizeof sd, "%s/snap_%gmin", t->run, minutes);
    snprintf(cp, sizeof cp, "%s/config.json", sd);
    nc_status s = nc_mkdir_p(sd) != 0 ? nc_set_error(NC_ERR_IO, "cannot create the directory: %s", strerror(errno)) : NC_OK;
    if (s == NC_OK)
        s = write_json(cp, nc_run_config_to_json(&t->rc));
    if (s == NC_OK)
        s = nc_run_save_ckpt(sd, t->n, &t->rc, t->step);
    if (s != NC_OK)
        nc_warn(t->out, "snapshot %s: %s", sd, nc_last_error());
}

nc_status nc_trainer_step(nc_trainer *t, int *more)
{
    nc_run_config *rc = &t->rc;
    double el = nc_now() - t->t0;
    *more = 0;
    int32_t go = !(t->step >= t->stop || (t->budget > 0 && el >= t->budget));
    if (t->dist) /* rank 0's clock decides for all */
        NC_CHECK(t->dist->bcast(t->dist, &go, sizeof go, 0));
    if (!go)
        return NC_OK;
    if (t->writer && t->snap_at < t->o.n_snap && el >= t->o.snap_min[t->snap_at] * 60.0)
        snapshot(t, t->o.snap_min[t->snap_at++]);
    long step = t->step;
    float lr = rc->lr0 * powf(rc->lr1 / rc->lr0, (float)step / (float)rc->iters);
    double mc, mf, s0 = t->n->stat_samples, r0 = t->n->stat_rays;
    if (nc_nerf_train_step(t->n, (uint32_t)step, lr, &mc, &mf) != NC_OK)
        return nc_set_error(NC_ERR_CL, "step %ld: %s", step + 1, nc_last_error());
    t->iv_samples += t->n->stat_samples - s0;
    t->iv_rays += t->n->stat_rays - r0;
    if (t->n->last_skipped) { /* nan_policy skip: nothing changed; a run of them is a stop */
        t->skipped++;
        t->skipped_run++;
        nc_warn(t->out, "step %ld: a gradient is not finite; step skipped (%ld so far)", step + 1, t->skipped);
        if (t->skipped_run >= 10)
            return nc_set_error(NC_ERR_NUMERIC, "%ld steps in a row had non-finite gradients; stopping (last "
                                "checkpoint %s/ckpt.safetensors kept)", t->skipped_run, t->run);
        t->step++;
        *more = 1;
        return NC_OK; /* its loss may be NaN: it changed nothing, and logs nothing */
    }
    t->skipped_run = 0;
    if (!isfinite(mc) || !isfinite(mf))
        return nc_set_error(NC_ERR_NUMERIC, "the loss became %s at step %ld; stopping (last checkpoint "
                            "%s/ckpt.safetensors kept)", isnan(mf) || isnan(mc) ? "NaN" : "infinite", step + 1, t->run);
    long done = step + 1;
    t->step = done;
    int evald = 0;
    if (t->writer && rc->eval_every > 0 && t->have_val && done % rc->eval_every == 0 &&
        nc_nerf_render(t->n, t->val.cams, t->val.w, t->val.h, t->render, NULL, NULL) == NC_OK) {
        t->val_psnr = nc_psnr(t->render, t->gt, t->val.w, t->val.h, 3);
        evald = 1;
    }
    if (t->mcsv && (done % (rc->log_every > 0 ? rc->log_every : 10) == 0 || evald)) {
        char vb[32] = "";
        if (evald)
            snprintf(vb, sizeof vb, "%.4f", t->val_psnr);
        char sb[32] = ""; /* samples a ray marched over the steps since the last row (none without marching) */
        if (t->iv_rays > 0)
            snprintf(sb, sizeof sb, "%.2f", t->iv_samples / t->iv_rays);
        t->iv_samples = t->iv_rays = 0;
        fprintf(t->mcsv, "%ld,%.3f,%.6g,%.4f,%s,%.6g,%s\n", done, nc_now() - t->t0, mf, nc_psnr_from_mse(mf), vb,
                (double)lr, sb);
    }
    if (rc->ckpt_every > 0 && done % rc->ckpt_every == 0) {
        int32_t cs = t->writer ? (int32_t)nc_run_save_ckpt(t->run, t->n, rc, done) : NC_OK;
        if (t->dist) /* rank 0's verdict (weights gone non-finite stop every rank alike) */
            NC_CHECK(t->dist->bcast(t->dist, &cs, sizeof cs, 0));
        if (cs == NC_ERR_NUMERIC && !t->writer)
            return nc_set_error(NC_ERR_NUMERIC, "step %ld: the weights are not finite", done);
        if (cs == NC_ERR_NUMERIC)
            return nc_set_error(NC_ERR_NUMERIC, "step %ld: %s; stopping (last checkpoint %s/ckpt.safetensors kept)",
                                done, nc_last_error(), t->run);
        if (cs != NC_OK)
            nc_warn(t->out, "checkpoint: %s (training goes on)", nc_last_error());
    }
    double vms;
    if (t->viewer && nc_viewer_serve(t->viewer, nc_view_model_render, &t->vm, 0, &vms)) /* at most one a step */
        t->view_s += vms / 1000.0, t->view_frames++;
    if (t->progress && t->writer) {
        nc_train_progress p;
        p.done = done, p.stop = t->stop, p.iters = rc->iters;
        p.elapsed = nc_now() - t->t0, p.budget = t->budget;
        p.its = (done - t->step0) / p.elapsed;
        p.rays_per_s = p.its * rc->nerf.n_rays;
        p.loss = mf, p.psnr = nc_psnr_from_mse(mf), p.val_psnr = t->val_psnr;
        p.eta = t->budget > 0 ? t->budget - p.elapsed : (rc->iters - done) / (p.its > 0 ? p.its : 1);
        p.viewer = t->viewer != NULL, p.view_frames = t->view_frames, p.view_frac = t->view_s / p.elapsed;
        t->progress(t->user, &p);
    }
    *more = 1;
    return NC_OK;
}

nc_status nc_trainer_finish(nc_trainer *t, nc_status why)
{
    const nc_app_out *out = t->out;
    double el = nc_now() - t->t0;
    if (t->viewer) {
        nc_viewer_stop(t->viewer);
        t->viewer = NULL;
        nc_say(out, "viewer: %ld frames rendered while training, %.1f s (%.1f%% of the run); 'nerfcl view %s' "
               "keeps looking\n", t->view_frames, t->view_s, 100.0 * t->view_s / el, t->run);
    }
    nc_nerf *n = t->n;
    if (!t->writer)
        return NC_OK; /* rank 0 reports and writes */
    if (t->dist && t->dist->steps > 0) {
        const nc_dist *d = t->dist;
        double k = 1000.0 / (double)d->steps;
        nc_say(out, "%s: %d ranks, rank 0 per step: passes %.1f ms, waiting %.1f ms, exchange %.1f ms; sent %.1f KB a "
               "step (dense %.1f KB; %.0f%% of the hash-grid blocks sparse; a pass touched %.0f%% of a level's slots)\n",
               d->what, d->size, d->t_compute * k, d->t_wait * k, d->t_exchange * k,
               d->bytes_sent / 1024.0 / (double)d->steps, d->bytes_dense / 1024.0 / (double)d->steps,
               d->blocks > 0 ? 100.0 * d->blocks_sparse / d->blocks : 0.0,
               d->slots > 0 ? 100.0 * d->touched / d->slots : 0.0);
    }
    if (n->stat_rays > 0)
        nc_say(out, "marching: %.1f samples per ray on average, %.1f%% of the steps skipped as empty\n",
               n->stat_samples / n->stat_rays,
               100.0 * (1.0 - n->stat_samples / (n->stat_visited > 0 ? n->stat_visited : 1)));
    if (n->stat_marched > 0) /* the forward in rounds */
        nc_say(out, "forward: in rounds, over %.1f%% of the samples (each ray's next samples only while it lives)\n",
               100.0 * n->stat_evaluated / n->stat_marched);
    if (n->stat_backward > 0) /* this process's passes */
        nc_say(out, "backward: over %.1f%% of the samples (the rest lie past their ray's termination)\n",
               100.0 * n->stat_live / n->stat_backward);
    fclose(t->mcsv);
    t->mcsv = NULL;
    plot_curve(t->run, out);
    nc_status s = NC_OK;
    if (why == NC_OK && t->have_val && nc_nerf_render(n, t->val.cams, t->val.w, t->val.h, t->render, NULL, NULL) == NC_OK)
        nc_say(out, "held-out view %s: psnr %.2f dB\n", t->val.names[0], nc_psnr(t->render, t->gt, t->val.w, t->val.h, 3));
    if (why == NC_OK)
        s = nc_cameras_report(t->run, n, &t->train, t->truth_cams, t->truth_cams ? t->lens : 1.0, out);
    if (why == NC_ERR_NUMERIC) /* the last good checkpoint stays */
        return s;
    char keep[4096];
    snprintf(keep, sizeof keep, "%s", nc_last_error()); /* the report's failure stays the one reported */
    nc_status cs = nc_run_save_ckpt(t->run, n, &t->rc, t->step);
    if (cs == NC_ERR_NUMERIC)
        return nc_set_error(NC_ERR_NUMERIC, "step %ld: %s; stopping (last checkpoint %s/ckpt.safetensors kept)",
                            t->step, nc_last_error(), t->run);
    if (cs != NC_OK)
        return cs;
    nc_say(out, "checkpoint %s/ckpt.safetensors at step %ld (%.0f s)\n", t->run, t->step, nc_now() - t->t0);
    if (s != NC_OK)
        nc_set_error(s, "%s", keep);
    return s;
}

void nc_trainer_close(nc_trainer *t)
{
    if (!t)
        return;
    if (t->viewer)
        nc_viewer_stop(t->viewer);
    nc_view_model_free(&t->vm);
    if (t->mcsv)
        fclose(t->mcsv);
    free(t->render);
    free(t->gt);
    free(t->truth_cams);
    if (t->have_val)
        nc_scene_free(&t->val);
    nc_scene_free(&t->train);
    if (t->n)
        nc_nerf_destroy(t->n);
    if (t->be)
        nc_backend_destroy(t->be);
    free(t);
}
