/* The renderer (render.h). */
#define _POSIX_C_SOURCE 200809L
#include "render.h"

#include <cjson/cJSON.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>

#include "nerfcl/checkpoint.h"
#include "nerfcl/image.h"
#include "nerfcl/metrics.h"
#include "campath.h"
#include "cameras.h"
#include "proc.h"
#include "run.h"

void nc_render_defaults(nc_render_opts *o)
{
    memset(o, 0, sizeof *o);
    o->split = "test";
    o->frames = 60;
    o->align_steps = -1; /* NC_ALIGN_STEPS for a run that refined its cameras, else off */
}

/* ground truth of view i as RGB composited on bg */
void nc_scene_gt_rgb(const nc_scene *s, int i, const float bg[3], float *out)
{
    size_t np = (size_t)s->w * s->h;
    const float *src = s->images + (size_t)i * np * s->channels;
    for (size_t p = 0; p < np; p++)
        for (int c = 0; c < 3; c++) {
            float a = s->channels == 4 ? src[p * 4 + 3] : 1.0f;
            out[p * 3 + c] = src[p * s->channels + c] * a + bg[c] * (1.0f - a);
        }
}

/* Google's polynomial fit of the Turbo colormap, x in [0,1] */
static void turbo(double x, float *rgb)
{
    x = x < 0 ? 0 : x > 1 ? 1 : x;
    rgb[0] = (float)(0.13572138 + x * (4.61539260 + x * (-42.66032258 + x * (132.13108234 + x * (-152.94239396 + x * 59.28637943)))));
    rgb[1] = (float)(0.09140261 + x * (2.19418839 + x * (4.84296658 + x * (-14.18503333 + x * (4.27729857 + x * 2.82956604)))));
    rgb[2] = (float)(0.10667330 + x * (12.64194608 + x * (-60.58204836 + x * (110.36276771 + x * (-89.90310912 + x * 27.34824973)))));
}

/* path.png -> path_SUFFIX.EXT, written through a temp file and a rename */
static nc_status write_aux(const char *path, const char *suffix, const char *ext, int w, int h, int c,
                           const float *px, nc_pix_type type)
{
    char p[2400], tmp[2500];
    snprintf(p, sizeof p, "%s", path);
    char *dot = strrchr(p, '.');
    if (dot)
        *dot = 0;
    size_t L = strlen(p);
    snprintf(p + L, sizeof p - L, "_%s.%s", suffix, ext);
    snprintf(tmp, sizeof tmp, "%s.partial", p);
    nc_status s = nc_image_write_typed(tmp, w, h, c, px, type);
    if (s == NC_OK && rename(tmp, p) != 0)
        s = nc_set_error(NC_ERR_IO, "%s: cannot rename into place", p);
    return s;
}

/* depth: expected termination depth of the rays that hit (sum w t / sum w)
 * as float EXR, and colormapped PNG (near red .. far blue, in disparity when
 * far > 20 near, faded by the opacity); opacity: the accumulated alpha as a
 * gray PNG */
static nc_status write_depth_acc(const char *path, int w, int h, const float *depth, const float *acc,
                                 float near, float far, int want_depth, int want_acc, float *scratch)
{
    size_t np = (size_t)w * h;
    if (want_depth) {
        for (size_t q = 0; q < np; q++)
            scratch[q] = acc[q] > 1e-6f ? depth[q] / acc[q] : 0.0f;
        NC_CHECK(write_aux(path, "depth", "exr", w, h, 1, scratch, NC_PIX_F32));
        int wide = near > 0 && !(far < 20.0f * near);
        for (size_t q = np; q-- > 0;) {
            float rgb[3], a = acc[q] < 0 ? 0 : acc[q] > 1 ? 1 : acc[q];
            /* in disparity where the depth range is wide (unbounded: far = inf), so
             * that the background reads; linear in depth otherwise */
            double x = wide ? (near / fmax(scratch[q], near) - near / far) / (1.0 - near / far)
                            : 1.0 - (scratch[q] - near) / (far - near);
            turbo(x, rgb);
            for (int k = 0; k < 3; k++)
                scratch[3 * q + k] = rgb[k] * a;
        }
        NC_CHECK(write_aux(path, "depth", "png", w, h, 3, scratch, NC_PIX_U8));
    }
    if (want_acc)
        NC_CHECK(write_aux(path, "opacity", "png", w, h, 1, acc, NC_PIX_U8));
    return NC_OK;
}


/* the video of a path's frames, through ffmpeg if it is installed (an
 * argument vector: no shell quoting of the paths) */
static void make_video(const char *odir, const char *split, const nc_app_out *out)
{
    char ff[4200], in[4600], mp4[4600];
    snprintf(in, sizeof in, "%s/%s_%%04d.png", odir, split);
    snprintf(mp4, sizeof mp4, "%s/%s.mp4", odir, split);
    char *argv_ff[] = {"ffmpeg", "-y", "-loglevel", "error", "-framerate", "30", "-i", in,
                       "-pix_fmt", "yuv420p", mp4, NULL};
    if (!nc_find_program("ffmpeg", ff, sizeof ff))
        return;
    int st = nc_run_program(ff, argv_ff, NULL);
    if (st >= 0 && WIFEXITED(st) && WEXITSTATUS(st) == 0)
        nc_say(out, "video %s\n", mp4);
    else
        nc_warn(out, "ffmpeg could not make %s from the frames; they are in %s", mp4, odir);
}

typedef struct { /* what one render needs, freed in one place */
    nc_run r;
    float *img, *gt, *side, *dep, *acc, *aux, *acams, *given;
    float *xcams, *hrgb;   /* cross-fitted: [2][nv] cameras (fitted on the left half, the right), a half's colours */
    uint32_t *half[2];     /* the left half's pixel ids (x < w/2), the right's */
    size_t n_half[2];
    cJSON *root;
} render_job;

static nc_status job_free(render_job *j, nc_status s)
{
    free(j->img), free(j->gt), free(j->side), free(j->dep), free(j->acc), free(j->aux), free(j->acams), free(j->given);
    free(j->xcams), free(j->hrgb), free(j->half[0]), free(j->half[1]);
    cJSON_Delete(j->root);
    nc_run_close(&j->r);
    return s;
}

/* the PSNR and SSIM of j->aux against j->gt, added to the sums */
static void score_aux(render_job *j, const nc_scene *sc, double *p, double *ss, double *psum, double *ssum)
{
    *p = nc_psnr(j->aux, j->gt, sc->w, sc->h, 3);
    *ss = nc_ssim(j->aux, j->gt, sc->w, sc->h, 3);
    *psum += *p;
    *ssum += *ss;
}

/* one more render of view gt from camera cam into j->aux: its PSNR and
 * SSIM, added to the sums */
static nc_status score_view(render_job *j, const nc_scene *sc, const float *cam, double *p, double *ss, double *psum,
                            double *ssum)
{
    nc_status s = nc_nerf_render(j->r.n, cam, sc->w, sc->h, j->aux, NULL, NULL);
    if (s == NC_OK)
        score_aux(j, sc, p, ss, psum, ssum);
    return s;
}

/* Cross-fitted: each half of view i (left x < w/2, right) rendered from
 * the camera fitted on the other half, into j->aux; PSNR and SSIM of the
 * whole, added to the sums (no pixel scored by a camera fitted on it) */
static nc_status score_cross(render_job *j, const nc_scene *sc, int i, int nv, double *p, double *ss, double *psum,
                             double *ssum)
{
    for (int h = 0; h < 2; h++) {
        const float *cam = j->xcams + ((size_t)(1 - h) * nv + i) * NC_CAM_FLOATS;
        nc_status s = nc_nerf_render_pixels(j->r.n, cam, sc->w, sc->h, j->half[h], j->n_half[h], j->hrgb, NULL,
                                            NULL, NULL);
        if (s != NC_OK)
            return s;
        for (size_t q = 0; q < j->n_half[h]; q++)
            memcpy(j->aux + 3 * (size_t)j->half[h][q], j->hrgb + 3 * q, 12);
    }
    score_aux(j, sc, p, ss, psum, ssum);
    return NC_OK;
}

/* eval's cross-fitted alignment: each held-out camera fitted twice, on the
 * left half of its image and on the right, for j->xcams */
static nc_status cross_fit(render_job *j, const nc_run_config *rc, const char *kpath, nc_scene *sc, int nv,
                           int steps, int placed)
{
    int l = sc->w / 2, win[2][4] = {{0, 0, l, sc->h}, {l, 0, sc->w - l, sc->h}};
    j->xcams = malloc(2 * sizeof(float) * NC_CAM_FLOATS * (size_t)nv);
    j->hrgb = malloc(12 * (size_t)(sc->w - l) * sc->h); /* the larger half's colours */
    for (int h = 0; h < 2; h++)
        j->half[h] = malloc(4 * (size_t)win[h][2] * sc->h);
    if (!j->xcams || !j->hrgb || !j->half[0] || !j->half[1])
        return nc_set_error(NC_ERR_NOMEM, "out of host memory");
    for (int y = 0; y < sc->h; y++)
        for (int x = 0; x < sc->w; x++) {
            int h = x >= l;
            j->half[h][j->n_half[h]++] = (uint32_t)(y * sc->w + x);
        }
    nc_status s = NC_OK;
    for (int h = 0; s == NC_OK && h < 2; h++) /* each from sc's cameras */
        s = nc_cameras_align(j->r.be, rc, kpath, sc, nv, steps, placed, win[h], j->xcams + (size_t)h * nv * NC_CAM_FLOATS);
    return s;
}

nc_status nc_render_run(const nc_render_opts *o, const nc_app_out *out)
{
    const char *split = o->camera ? "camera" : o->split;
    int path = !strcmp(split, "orbit") || !strcmp(split, "spiral") || o->camera; /* a generated path, or one camera */
    if (path && o->eval)
        return nc_set_error(NC_ERR_INVALID, "eval: the %s path has no ground truth; use --split test|val|train", split);
    render_job j;
    memset(&j, 0, sizeof j);
    nc_status s = nc_run_open(o->run, o->data, path ? "train" : split, o->downscale, o->device, &j.r);
    if (s != NC_OK)
        return job_free(&j, s);
    nc_scene *sc = &j.r.scene;
    const nc_run_config *rc = &j.r.rc;
    if (o->camera)
        s = nc_campath_camera_file(sc, o->camera);
    else if (path)
        s = split[0] == 'o' ? nc_campath_orbit(sc, o->frames) : nc_campath_spiral(sc, o->frames, rc->nerf.near, rc->nerf.far);
    if (s != NC_OK)
        return job_free(&j, s);
    char odir[2048], kpath[2100];
    snprintf(odir, sizeof odir, "%s", o->out ? o->out : "");
    if (!o->out)
        snprintf(odir, sizeof odir, "%s/%s_%s", o->run, o->eval ? "eval" : "render", split);
    snprintf(kpath, sizeof kpath, "%s/ckpt.safetensors", o->run);
    if (nc_mkdir_p(odir) != 0)
        return job_free(&j, nc_set_error(NC_ERR_IO, "%s: cannot create: %s", odir, strerror(errno)));
    size_t np = (size_t)sc->w * sc->h;
    j.img = malloc(np * 3 * 4), j.gt = malloc(np * 3 * 4), j.side = malloc(np * 9 * 4);
    j.dep = malloc(np * 4), j.acc = malloc(np * 4), j.aux = malloc(np * 3 * 4); /* depth/opacity scratch */
    if (!j.img || !j.gt || !j.side || !j.dep || !j.acc || !j.aux)
        return job_free(&j, nc_set_error(NC_ERR_NOMEM, "render: out of host memory for %dx%d frames", sc->w, sc->h));
    int nv = o->limit > 0 && o->limit < sc->n_views ? o->limit : sc->n_views;
    double sum = 0, ssum = 0, trender = 0, asum = 0, assum = 0, gsum = 0, gssum = 0, xsum = 0, xssum = 0;
    /* a run that refined its cameras: the held-out views, given in the
     * capture's frame, moved into the refined one (eval keeps the given
     * cameras' PSNR too), and in eval each aligned */
    int held_out = rc->nerf.refine_cams && !path && strcmp(split, "train"), placed = 0;
    if (held_out) {
        j.given = malloc(sizeof(float) * NC_CAM_FLOATS * (size_t)nv);
        if (!j.given)
            return job_free(&j, nc_set_error(NC_ERR_NOMEM, "out of host memory"));
        memcpy(j.given, sc->cams, sizeof(float) * NC_CAM_FLOATS * (size_t)nv);
        placed = nc_cameras_place(o->run, sc, j.given, nv, out);
    }
    /* aligned: by default a run that refined its cameras (its held-out ones
     * were never trained); asked for, any run's (like against like: the
     * capture's held-out poses carry its errors with or without refinement) */
    int steps = o->align_steps >= 0 ? o->align_steps : rc->nerf.refine_cams ? NC_ALIGN_STEPS : 0;
    int align = o->eval && !path && strcmp(split, "train") && steps > 0;
    if (align) {
        j.acams = malloc(sizeof(float) * NC_CAM_FLOATS * (size_t)nv);
        s = j.acams ? nc_cameras_align(j.r.be, rc, kpath, sc, nv, steps, placed, NULL, j.acams)
                    : nc_set_error(NC_ERR_NOMEM, "out of host memory");
        if (s == NC_OK)
            s = cross_fit(&j, rc, kpath, sc, nv, steps, placed);
        if (s != NC_OK)
            return job_free(&j, s);
    }
    j.root = cJSON_CreateObject();
    cJSON_AddNumberToObject(j.root, "step", (double)j.r.step);
    cJSON_AddStringToObject(j.root, "split", split);
    cJSON *views = cJSON_AddArrayToObject(j.root, o->eval ? "images" : "views");
    for (int i = 0; i < nv; i++) {
        double tr = nc_now();
        if ((s = nc_nerf_render(j.r.n, sc->cams + (size_t)i * NC_CAM_FLOATS, sc->w, sc->h, j.img, j.dep, j.acc)) != NC_OK)
            return job_free(&j, s);
        trender += nc_now() - tr;
        if (path) /* no ground truth: PSNR against itself is meaningless */
            memcpy(j.gt, j.img, np * 3 * 4);
        else
            nc_scene_gt_rgb(sc, i, rc->nerf.bg, j.gt);
        double p = nc_psnr(j.img, j.gt, sc->w, sc->h, 3), ss = o->eval ? nc_ssim(j.img, j.gt, sc->w, sc->h, 3) : 0;
        double pa = 0, sa = 0, pg = 0, sg = 0, px = 0, sx = 0;
        sum += p;
        ssum += ss;
        /* the same view from its camera as given, and from its aligned one
         * (the images below stay those of the first) */
        if (placed && o->eval && (s = score_view(&j, sc, j.given + (size_t)i * NC_CAM_FLOATS, &pg, &sg, &gsum, &gssum)))
            return job_free(&j, s);
        if (align && (s = score_view(&j, sc, j.acams + (size_t)i * NC_CAM_FLOATS, &pa, &sa, &asum, &assum)))
            return job_free(&j, s);
        if (align && (s = score_cross(&j, sc, i, nv, &px, &sx, &xsum, &xssum)))
            return job_free(&j, s);
        const char *base = strrchr(sc->names[i], '/');
        base = base ? base + 1 : sc->names[i];
        char file[2300], tmp[2400];
        snprintf(file, sizeof file, "%s/%s", odir, base);
        if (!strstr(base, ".png"))
            strncat(file, ".png", sizeof file - strlen(file) - 1);
        snprintf(tmp, sizeof tmp, "%s.partial", file);
        if (o->eval) /* render | ground truth | 4x absolute error */
            for (int y = 0; y < sc->h; y++)
                for (int x = 0; x < sc->w; x++)
                    for (int c = 0; c < 3; c++) {
                        size_t q = ((size_t)y * sc->w + x) * 3 + c, r = ((size_t)y * sc->w * 3 + x) * 3 + c;
                        j.side[r] = j.img[q];
                        j.side[r + (size_t)sc->w * 3] = j.gt[q];
                        j.side[r + (size_t)sc->w * 6] = 4.0f * fabsf(j.img[q] - j.gt[q]);
                    }
        if ((o->depth || o->opacity) &&
            (s = write_depth_acc(file, sc->w, sc->h, j.dep, j.acc, rc->nerf.near, rc->nerf.far, o->depth, o->opacity,
                                 j.aux)) != NC_OK)
            return job_free(&j, s);
        if ((s = nc_image_write(tmp, o->eval ? 3 * sc->w : sc->w, sc->h, 3, o->eval ? j.side : j.img)) != NC_OK)
            return job_free(&j, s);
        if (rename(tmp, file) != 0)
            return job_free(&j, nc_set_error(NC_ERR_IO, "%s: cannot rename into place", file));
        double mean = 0, var = 0;
        for (size_t q = 0; q < np * 3; q++)
            mean += j.img[q];
        mean /= (double)(np * 3);
        for (size_t q = 0; q < np * 3; q++)
            var += (j.img[q] - mean) * (j.img[q] - mean);
        if (path)
            nc_say(out, "%s\n", file);
        else if (o->eval && align && placed)
            nc_say(out, "%s  psnr %.2f dB  ssim %.4f  (camera as given: %.2f dB, %.4f; aligned camera: %.2f dB, %.4f; "
                   "cross-fitted: %.2f dB, %.4f)\n", file, p, ss, pg, sg, pa, sa, px, sx);
        else if (o->eval && align)
            nc_say(out, "%s  psnr %.2f dB  ssim %.4f  (aligned camera: %.2f dB, %.4f; cross-fitted: %.2f dB, %.4f)\n",
                   file, p, ss, pa, sa, px, sx);
        else if (o->eval)
            nc_say(out, "%s  psnr %.2f dB  ssim %.4f\n", file, p, ss);
        else
            nc_say(out, "%s  psnr %.2f dB  std %.4f\n", file, p, sqrt(var / (double)(np * 3)));
        cJSON *v = cJSON_CreateObject();
        cJSON_AddStringToObject(v, "file", base);
        cJSON_AddNumberToObject(v, "psnr", p);
        if (o->eval)
            cJSON_AddNumberToObject(v, "ssim", ss);
        if (placed && o->eval) {
            cJSON_AddNumberToObject(v, "psnr_given", pg);
            cJSON_AddNumberToObject(v, "ssim_given", sg);
        }
        if (align) {
            cJSON_AddNumberToObject(v, "psnr_aligned", pa);
            cJSON_AddNumberToObject(v, "ssim_aligned", sa);
            cJSON_AddNumberToObject(v, "psnr_cross", px);
            cJSON_AddNumberToObject(v, "ssim_cross", sx);
        }
        cJSON_AddItemToArray(views, v);
    }
    double rays_s = (double)np * nv / trender;
    char mpath[2100];
    cJSON_AddNumberToObject(j.root, o->eval ? "psnr" : "mean_psnr", sum / nv);
    if (o->eval)
        cJSON_AddNumberToObject(j.root, "ssim", ssum / nv);
    if (held_out)
        cJSON_AddBoolToObject(j.root, "held_out_placed", placed);
    if (placed && o->eval) {
        cJSON_AddNumberToObject(j.root, "psnr_given", gsum / nv);
        cJSON_AddNumberToObject(j.root, "ssim_given", gssum / nv);
    }
    if (align) {
        cJSON_AddNumberToObject(j.root, "psnr_aligned", asum / nv);
        cJSON_AddNumberToObject(j.root, "ssim_aligned", assum / nv);
        cJSON_AddNumberToObject(j.root, "psnr_cross", xsum / nv);
        cJSON_AddNumberToObject(j.root, "ssim_cross", xssum / nv);
        cJSON_AddNumberToObject(j.root, "align_steps", steps);
    }
    cJSON_AddNumberToObject(j.root, "seconds_per_frame", trender / nv);
    cJSON_AddNumberToObject(j.root, "rays_per_second", rays_s);
    if (o->eval)
        snprintf(mpath, sizeof mpath, "%s/eval.json", o->run);
    else
        snprintf(mpath, sizeof mpath, "%s/metrics.json", odir);
    if (!path) {
        char *js = cJSON_Print(j.root);
        s = js ? nc_write_atomic(mpath, js, strlen(js)) : nc_set_error(NC_ERR_NOMEM, "out of host memory");
        free(js);
        if (s != NC_OK)
            return job_free(&j, s);
    }
    if (path) {
        nc_say(out, "%d %s frames at step %ld: %.2f s per %dx%d frame, %.0f rays/s\n", nv, split, j.r.step, trender / nv,
               sc->w, sc->h, rays_s);
        if (!o->camera) /* one still: no video */
            make_video(odir, split, out);
    } else if (o->eval) {
        nc_say(out, "%d views of %s at step %ld: psnr %.2f dB, ssim %.4f (%s); %.2f s per %dx%d frame, %.0f rays/s\n",
               nv, split, j.r.step, sum / nv, ssum / nv, mpath, trender / nv, sc->w, sc->h, rays_s);
        if (placed)
            nc_say(out, "the first line has the held-out cameras placed in the refined frame (the training cameras' "
                   "similarity and lens; no held-out image used); as given: psnr %.2f dB, ssim %.4f\n", gsum / nv,
                   gssum / nv);
        if (align) {
            nc_say(out, "with the held-out cameras aligned (%d steps each, the scene frozen): psnr %.2f dB, ssim %.4f; "
                   "without: %.2f dB (the first line)\n", steps, asum / nv, assum / nv, sum / nv);
            nc_say(out, "cross-fitted (each half of an image scored from its camera aligned on the other half, %d steps "
                   "each): psnr %.2f dB, ssim %.4f\n", steps, xsum / nv, xssum / nv);
        }
    } else
        nc_say(out, "%d views of %s at step %ld: mean psnr %.2f dB, %.2f s per %dx%d frame, %.0f rays/s\n", nv, split,
               j.r.step, sum / nv, trender / nv, sc->w, sc->h, rays_s);
    return job_free(&j, NC_OK);
}
