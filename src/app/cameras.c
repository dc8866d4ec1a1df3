/* Cameras as training and evaluation judge them (cameras.h). */
#include "cameras.h"

#include <cjson/cJSON.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "nerfcl/checkpoint.h"
#include "nerfcl/rng.h"
#include "run.h"
#include <stdio.h>

/* The controlled test of camera refinement (--perturb-cameras R,T,F): every
 * training camera turned by R degrees about a random axis, its centre moved
 * by T times its distance from the origin in a random direction (Philox of
 * the seed, view, PERTURB), the focal length scaled by 1 + F. */
void nc_cameras_perturb(nc_scene *s, double rot_deg, double trans, double focal, uint64_t seed)
{
    for (int i = 0; i < s->n_views; i++) {
        float *c = s->cams + (size_t)i * NC_CAM_FLOATS;
        double u[6];
        for (int k = 0; k < 6; k++)
            u[k] = nc_rng_uniform(seed, (uint32_t)i, (uint32_t)k, NC_RNG_PERTURB, 0);
        double ax[3], dir[3];
        for (int pass = 0; pass < 2; pass++) { /* uniform directions on the sphere */
            double z = 2 * u[3 * pass] - 1, ph = 6.283185307179586 * u[3 * pass + 1], r = sqrt(fmax(0, 1 - z * z));
            double *v = pass ? dir : ax;
            v[0] = r * cos(ph), v[1] = r * sin(ph), v[2] = z;
        }
        double t = rot_deg * 0.017453292519943295, cs = cos(t), sn = sin(t), E[3][3], R[3][3];
        for (int a = 0; a < 3; a++)
            for (int b = 0; b < 3; b++)
                E[a][b] = (a == b ? cs : 0) + (1 - cs) * ax[a] * ax[b];
        E[0][1] -= sn * ax[2], E[0][2] += sn * ax[1], E[1][0] += sn * ax[2];
        E[1][2] -= sn * ax[0], E[2][0] -= sn * ax[1], E[2][1] += sn * ax[0];
        for (int a = 0; a < 3; a++)
            for (int b = 0; b < 3; b++)
                R[a][b] = E[a][0] * c[4 + b] + E[a][1] * c[8 + b] + E[a][2] * c[12 + b];
        double dist = sqrt((double)c[7] * c[7] + (double)c[11] * c[11] + (double)c[15] * c[15]);
        for (int a = 0; a < 3; a++) {
            for (int b = 0; b < 3; b++)
                c[4 + 4 * a + b] = (float)R[a][b];
            c[4 + 4 * a + 3] += (float)(trans * dist * dir[a]);
        }
        c[0] *= (float)(1 + focal);
        c[1] *= (float)(1 + focal);
    }
}

/* rotation angle (degrees) between the 3x3 parts of two cameras, and the
 * distance between their centres */
static void camera_error(const float *a, const float *b, double *deg, double *dist)
{
    double tr = 0, d2 = 0;
    for (int r = 0; r < 3; r++) {
        for (int k = 0; k < 3; k++)
            tr += (double)a[4 + 4 * r + k] * b[4 + 4 * r + k];
        d2 += ((double)a[4 + 4 * r + 3] - b[4 + 4 * r + 3]) * ((double)a[4 + 4 * r + 3] - b[4 + 4 * r + 3]);
    }
    *deg = acos(fmax(-1.0, fmin(1.0, (tr - 1) / 2))) * 57.29577951308232;
    *dist = sqrt(d2);
}

/* the rotation nearest M (its orthogonal polar factor: R = (R + R^-T) / 2) */
static void nearest_rotation(double R[3][3])
{
    for (int it = 0; it < 60; it++) {
        double d = R[0][0] * (R[1][1] * R[2][2] - R[1][2] * R[2][1]) - R[0][1] * (R[1][0] * R[2][2] - R[1][2] * R[2][0]) +
                   R[0][2] * (R[1][0] * R[2][1] - R[1][1] * R[2][0]);
        double it_[3][3];
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 3; c++) { /* (R^-1)^T = cofactor / det */
                int r1 = (r + 1) % 3, r2 = (r + 2) % 3, c1 = (c + 1) % 3, c2 = (c + 2) % 3;
                it_[r][c] = (R[r1][c1] * R[r2][c2] - R[r1][c2] * R[r2][c1]) / d;
            }
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 3; c++)
                R[r][c] = 0.5 * (R[r][c] + it_[r][c]);
    }
}

/* The similarity that best maps cameras a's frame onto t's: the rotation Q
 * nearest sum_i Rt_i Ra_i^T (the mean rotation offset), then the scale sc
 * and shift off from the centres turned by Q (least squares, as
 * tests/test_colmap does): x_t ~ sc Q x_a + off, R_t ~ Q R_a. */
static void similarity_fit(const float *a, const float *t, int n, double Q[3][3], double *scale, double off[3])
{
    double ca[3] = {0}, ct[3] = {0}, num = 0, den = 0;
    memset(Q, 0, sizeof(double) * 9);
    for (int i = 0; i < n; i++) /* sum Rt Ra^T */
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 3; c++)
                for (int k = 0; k < 3; k++)
                    Q[r][c] += (double)t[(size_t)i * NC_CAM_FLOATS + 4 + 4 * r + k] * a[(size_t)i * NC_CAM_FLOATS + 4 + 4 * c + k];
    nearest_rotation(Q);
    double *pa = malloc(sizeof(double) * 3 * (size_t)n);
    for (int i = 0; pa && i < n; i++)
        for (int r = 0; r < 3; r++) {
            pa[3 * i + r] = 0;
            for (int k = 0; k < 3; k++)
                pa[3 * i + r] += Q[r][k] * a[(size_t)i * NC_CAM_FLOATS + 4 + 4 * k + 3];
            ca[r] += pa[3 * i + r] / n;
            ct[r] += t[(size_t)i * NC_CAM_FLOATS + 4 + 4 * r + 3] / (double)n;
        }
    for (int i = 0; pa && i < n; i++)
        for (int r = 0; r < 3; r++) {
            num += (t[(size_t)i * NC_CAM_FLOATS + 4 + 4 * r + 3] - ct[r]) * (pa[3 * i + r] - ca[r]);
            den += (pa[3 * i + r] - ca[r]) * (pa[3 * i + r] - ca[r]);
        }
    free(pa);
    *scale = den > 0 ? num / den : 1;
    for (int r = 0; r < 3; r++)
        off[r] = ct[r] - *scale * ca[r];
}

/* camera c (NC_CAM_FLOATS) moved by the similarity: R' = Q R, centre' =
 * sc Q centre + off, the focal lengths times fs */
static void similarity_apply(float *c, double Q[3][3], double scale, const double off[3], double fs)
{
    double R[3][3], p[3];
    for (int r = 0; r < 3; r++) {
        p[r] = off[r];
        for (int k = 0; k < 3; k++) {
            R[r][k] = Q[r][0] * c[4 + k] + Q[r][1] * c[8 + k] + Q[r][2] * c[12 + k];
            p[r] += scale * Q[r][k] * c[4 + 4 * k + 3];
        }
    }
    for (int r = 0; r < 3; r++) {
        for (int k = 0; k < 3; k++)
            c[4 + 4 * r + k] = (float)R[r][k];
        c[4 + 4 * r + 3] = (float)p[r];
    }
    c[0] = (float)(c[0] * fs);
    c[1] = (float)(c[1] * fs);
}

/* Mean rotation (degrees) and centre errors of cameras a against truth t
 * after the similarity that best maps a's frame onto t's: a jointly
 * learned scene may sit in a frame turned and moved as a whole, which no
 * view can tell. */
static void aligned_errors(const float *a, const float *t, int n, double *rot, double *centre)
{
    double Q[3][3], sc, off[3];
    similarity_fit(a, t, n, Q, &sc, off);
    float *m = malloc(sizeof(float) * NC_CAM_FLOATS * (size_t)n);
    *rot = *centre = 0;
    for (int i = 0; m && i < n; i++) {
        double dg, ds;
        memcpy(m + (size_t)i * NC_CAM_FLOATS, a + (size_t)i * NC_CAM_FLOATS, sizeof(float) * NC_CAM_FLOATS);
        similarity_apply(m + (size_t)i * NC_CAM_FLOATS, Q, sc, off, 1.0);
        camera_error(m + (size_t)i * NC_CAM_FLOATS, t + (size_t)i * NC_CAM_FLOATS, &dg, &ds);
        *rot += dg / n;
        *centre += ds / n;
    }
    free(m);
}

/* Camera refinement's result: the size of the corrections (printed) and the
 * refined training cameras as RUN/cameras.json, in the transforms.json
 * layout (intrinsics after the focal scale; camera-to-world 4x4, OpenGL
 * axes) in the run's normalised frame, with each view's correction. */
nc_status nc_cameras_report(const char *run, nc_nerf *n, const nc_scene *sc, const float *truth, double lens,
                            const nc_app_out *o)
{
    if (!n->cams_base)
        return NC_OK;
    int nv = n->n_cams;
    float *cams = malloc(sizeof(float) * NC_CAM_FLOATS * (size_t)nv), *corr = malloc(sizeof(float) * NC_CORR_FLOATS * (size_t)nv);
    nc_status s = cams && corr ? nc_nerf_cameras(n, cams, corr) : nc_set_error(NC_ERR_NOMEM, "out of host memory");
    if (s != NC_OK) {
        free(cams);
        free(corr);
        return s;
    }
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (int i = 0; i < nv; i++)
        for (int k = 0; k < 3; k++) {
            double c = sc->cams[(size_t)i * NC_CAM_FLOATS + 4 + 4 * k + 3];
            lo[k] = fmin(lo[k], c);
            hi[k] = fmax(hi[k], c);
        }
    double ext = sqrt((hi[0] - lo[0]) * (hi[0] - lo[0]) + (hi[1] - lo[1]) * (hi[1] - lo[1]) +
                      (hi[2] - lo[2]) * (hi[2] - lo[2]));
    double rs = 0, rw = 0, ts = 0, tw = 0;
    cJSON *root = cJSON_CreateObject(), *frames = cJSON_CreateArray();
    const float *c0 = cams;
    cJSON_AddStringToObject(root, "frame", "the run's normalised training frame (config.json, renders)");
    cJSON_AddNumberToObject(root, "w", sc->w);
    cJSON_AddNumberToObject(root, "h", sc->h);
    cJSON_AddNumberToObject(root, "fl_x", c0[0]);
    cJSON_AddNumberToObject(root, "fl_y", c0[1]);
    cJSON_AddNumberToObject(root, "cx", c0[2]);
    cJSON_AddNumberToObject(root, "cy", c0[3]);
    cJSON_AddNumberToObject(root, "camera_angle_x", 2.0 * atan(0.5 * sc->w / c0[0]));
    double fsl = nc_nerf_focal_scale(&n->cfg, corr), dsl = nc_nerf_dolly_scale(&n->cfg, corr);
    int dolly_on = nc_nerf_cam_dolly(&n->cfg) > 0;
    cJSON_AddNumberToObject(root, "focal_scale", fsl);
    if (dolly_on) { /* the rig's distances to the pivot scaled, the focal with them */
        cJSON_AddNumberToObject(root, "dolly_scale", dsl);
        cJSON_AddItemToObject(root, "dolly_pivot", cJSON_CreateFloatArray(n->cam_pivot, 3));
    }
    for (int i = 0; i < nv; i++) {
        const float *w = corr + (size_t)i * NC_CORR_FLOATS, *c = cams + (size_t)i * NC_CAM_FLOATS;
        double ang = sqrt((double)w[0] * w[0] + (double)w[1] * w[1] + (double)w[2] * w[2]) * 57.29577951308232;
        double tr = sqrt((double)w[3] * w[3] + (double)w[4] * w[4] + (double)w[5] * w[5]) / (ext > 0 ? ext : 1);
        rs += ang, ts += tr, rw = fmax(rw, ang), tw = fmax(tw, tr);
        cJSON *f = cJSON_CreateObject(), *m = cJSON_CreateArray();
        cJSON_AddStringToObject(f, "file_path", sc->names[i]);
        for (int r = 0; r < 4; r++) {
            float row[4] = {0, 0, 0, 1};
            if (r < 3)
                memcpy(row, c + 4 + 4 * r, sizeof row);
            cJSON_AddItemToArray(m, cJSON_CreateFloatArray(row, 4));
        }
        cJSON_AddItemToObject(f, "transform_matrix", m);
        cJSON_AddNumberToObject(f, "rotation_correction_deg", ang);
        cJSON_AddItemToObject(f, "translation_correction", cJSON_CreateFloatArray(w + 3, 3));
        cJSON_AddItemToArray(frames, f);
    }
    cJSON_AddItemToObject(root, "frames", frames);
    /* where a camera given in the capture's frame, never trained (a
     * held-out view), sits in the refined one: the similarity of the given
     * training cameras onto the refined, and the refined lens */
    double Q[3][3], scl, off[3];
    similarity_fit(sc->cams, cams, nv, Q, &scl, off);
    cJSON *ho = cJSON_CreateObject(), *qa = cJSON_CreateArray();
    for (int r = 0; r < 3; r++)
        cJSON_AddItemToArray(qa, cJSON_CreateDoubleArray(Q[r], 3));
    cJSON_AddNumberToObject(ho, "scale", scl);
    cJSON_AddItemToObject(ho, "rotation", qa);
    cJSON_AddItemToObject(ho, "translation", cJSON_CreateDoubleArray(off, 3));
    cJSON_AddNumberToObject(ho, "focal_scale", fsl);
    cJSON_AddNumberToObject(ho, "lens", lens); /* the controlled test's focal error, 1 else */
    cJSON_AddItemToObject(root, "held_out", ho);
    char *js = cJSON_Print(root), path[2100], dolly[96] = "";
    if (dolly_on)
        snprintf(dolly, sizeof dolly, " (of it x %.4f with the rig's distances to the pivot, the dolly)", dsl);
    cJSON_Delete(root);
    snprintf(path, sizeof path, "%s/cameras.json", run);
    s = js ? nc_write_atomic(path, js, strlen(js)) : nc_set_error(NC_ERR_NOMEM, "out of host memory");
    free(js);
    if (s == NC_OK)
        nc_say(o, "cameras refined: rotation mean %.3f / worst %.3f deg, translation mean %.2f%% / worst %.2f%% of the "
               "cameras' extent, focal x %.4f%s; %s\n", rs / nv, rw, 100 * ts / nv, 100 * tw, fsl, dolly, path);
    if (s == NC_OK)
        nc_say(o, "held-out cameras go into the refined frame by the training cameras' similarity (scale %.4f, turned "
               "%.3f deg, shifted %.4f) and lens (focal x %.4f): eval and render of a held-out split\n", scl,
               acos(fmax(-1.0, fmin(1.0, (Q[0][0] + Q[1][1] + Q[2][2] - 1) / 2))) * 57.29577951308232,
               sqrt(off[0] * off[0] + off[1] * off[1] + off[2] * off[2]), lens * fsl);
    if (s == NC_OK && truth) { /* the controlled test: errors against the unperturbed cameras */
        double r0 = 0, r1 = 0, d0 = 0, d1 = 0, dg, ds;
        for (int i = 0; i < nv; i++) {
            camera_error(sc->cams + (size_t)i * NC_CAM_FLOATS, truth + (size_t)i * NC_CAM_FLOATS, &dg, &ds);
            r0 += dg / nv, d0 += ds / nv;
            camera_error(cams + (size_t)i * NC_CAM_FLOATS, truth + (size_t)i * NC_CAM_FLOATS, &dg, &ds);
            r1 += dg / nv, d1 += ds / nv;
        }
        nc_say(o, "against the unperturbed cameras: mean rotation error %.3f deg before, %.3f after; mean centre error "
               "%.4f before, %.4f after; focal %+.2f%% before, %+.2f%% after\n", r0, r1, d0, d1,
               100.0 * (sc->cams[0] / truth[0] - 1), 100.0 * (cams[0] / truth[0] - 1));
        double ar0, ac0, ar1, ac1;
        aligned_errors(sc->cams, truth, nv, &ar0, &ac0);
        aligned_errors(cams, truth, nv, &ar1, &ac1);
        nc_say(o, "after a similarity onto the unperturbed cameras: mean rotation error %.3f deg before, %.3f after; "
               "mean centre error %.4f before, %.4f after\n", ar0, ar1, ac0, ac1);
    }
    free(cams);
    free(corr);
    return s;
}
/* Evaluation of a run that refined its cameras: the held-out cameras were
 * never trained, so their poses carry the capture's own errors.  Each one's
 * correction is fitted with the scene frozen (a second model from the same
 * checkpoint whose only trained set is the cameras', cam_start 0, no
 * occupancy updates), from sc's cameras (placed: nc_cameras_place; else
 * with the training's focal scale), for `steps` steps of NC_ALIGN_RAYS rays
 * a view (the batch grows with the views, drawn from all their pixels, or
 * those of the window win: each view the same budget on average, however
 * many are evaluated, whatever the window; no centre crop), the rate
 * from ten times the training's last learning rate x its camera rate down to
 * one time it, exponentially (BARF's evaluation fits the test poses with the
 * scene frozen; a rate held constant leaves Adam's iterate wandering at its
 * noise floor: on the controlled test's seed 3 it scored 30.62 dB at 100
 * steps and 30.24 at 1000, decayed 32.73 and 33.62, and it took a run on
 * exact cameras from 34.95 to 32.92 dB, decayed 34.96).
 * Writes the aligned cameras into cams. */
nc_status nc_cameras_align(nc_backend *be, const nc_run_config *rc, const char *kpath, nc_scene *sc, int nv,
                             int steps, int placed, const int *win, float *cams)
{
    nc_nerf_config c = rc->nerf;
    c.precrop_iters = 0; /* the paper's first steps on the image centre: not for a camera's fit */
    c.refine_cams = 1;
    c.cam_start = 0;
    c.cam_lr_scale = 1.0f;
    c.cam_l2 = 0.0f;
    c.cam_lr_half = 0.0f;
    c.cam_c2f = 0; /* the trained scene, every level */
    c.cam_gauge = 0; /* each held-out camera on its own */
    c.cam_dolly = 0.0f;
    c.occ_every = 0x7fffffff; /* the checkpoint's occupancy, not refreshed */
    int chunk = c.chunk > 0 && c.chunk < c.n_rays ? c.chunk : c.n_rays;
    long rays = (long)NC_ALIGN_RAYS * nv, most = (long)chunk * NC_NERF_MAX_PASSES;
    c.n_rays = (int)(rays < most ? rays : most); /* nc_nerf_create caps chunk at it */
    nc_nerf *a = NULL;
    long step;
    nc_ckpt ck;
    NC_CHECK(nc_ckpt_read(kpath, &ck));
    const nc_ckpt_tensor *tc = nc_ckpt_find(&ck, "cams.corr");
    /* the training's focal scale, unless placing them applied its lens */
    float fs = !placed && tc && tc->count > 7 ? (float)nc_nerf_focal_scale(&rc->nerf, tc->data) : 1.0f;
    nc_ckpt_free(&ck);
    size_t cb = sizeof(float) * NC_CAM_FLOATS * (size_t)nv;
    memcpy(cams, sc->cams, cb);
    for (int i = 0; i < nv; i++)
        cams[(size_t)i * NC_CAM_FLOATS] *= fs, cams[(size_t)i * NC_CAM_FLOATS + 1] *= fs;
    nc_status s = nc_nerf_create(be, &c, &a);
    if (s == NC_OK)
        s = nc_run_load_ckpt(kpath, a, &step);
    for (int k = 0; s == NC_OK && k < a->n_sets; k++)
        a->sets[k].first_step = 0xffffffffu; /* the scene frozen */
    if (s == NC_OK)
        s = nc_nerf_set_data(a, cams, nv, sc->w, sc->h, sc->channels, sc->images);
    if (s == NC_OK && win)
        s = nc_nerf_set_window(a, win[0], win[1], win[2], win[3]);
    double lr = 10.0 * rc->lr1 * nc_nerf_cam_lr(&rc->nerf);
    for (int t = 1; s == NC_OK && t <= steps; t++) { /* from 1: step 0 would probe the occupancy */
        double mc, mf, f = steps > 1 ? (t - 1.0) / (steps - 1.0) : 0.0;
        s = nc_nerf_train_step(a, (uint32_t)t, (float)(lr * pow(0.1, f)), &mc, &mf);
    }
    if (s == NC_OK)
        s = nc_nerf_cameras(a, cams, NULL);
    nc_nerf_destroy(a);
    return s;
}


/* A run that refined its cameras: the first nv cameras of sc (given in the
 * capture's frame, never trained) into the refined frame, from
 * RUN/cameras.json's held_out (nc_cameras_report); given (a copy of them)
 * gets the capture's lens (the controlled test's focal error) only.  1
 * placed, 0 no such record (a run stopped before its end: both stay). */
int nc_cameras_place(const char *run, nc_scene *sc, float *given, int nv, const nc_app_out *o)
{
    char path[2100];
    snprintf(path, sizeof path, "%s/cameras.json", run);
    char *buf = nc_read_text(path);
    if (!buf) {
        nc_say(o, "held-out cameras as given (no %s: the run did not finish)\n", path);
        return 0;
    }
    cJSON *root = cJSON_Parse(buf), *ho = cJSON_GetObjectItemCaseSensitive(root, "held_out");
    free(buf);
    double Q[3][3], off[3], scl = 0, fs = 0, lens = 1;
    int ok = cJSON_IsObject(ho);
    cJSON *v = ok ? cJSON_GetObjectItemCaseSensitive(ho, "scale") : NULL;
    ok = ok && cJSON_IsNumber(v) && (scl = v->valuedouble) > 0;
    v = ok ? cJSON_GetObjectItemCaseSensitive(ho, "focal_scale") : NULL;
    ok = ok && cJSON_IsNumber(v) && (fs = v->valuedouble) > 0;
    v = ok ? cJSON_GetObjectItemCaseSensitive(ho, "lens") : NULL;
    ok = ok && (!v || (cJSON_IsNumber(v) && (lens = v->valuedouble) > 0));
    cJSON *qa = ok ? cJSON_GetObjectItemCaseSensitive(ho, "rotation") : NULL,
          *ta = ok ? cJSON_GetObjectItemCaseSensitive(ho, "translation") : NULL;
    ok = ok && cJSON_GetArraySize(qa) == 3 && cJSON_GetArraySize(ta) == 3;
    for (int r = 0; ok && r < 3; r++) {
        cJSON *row = cJSON_GetArrayItem(qa, r), *tv = cJSON_GetArrayItem(ta, r);
        ok = cJSON_GetArraySize(row) == 3 && cJSON_IsNumber(tv) && isfinite(off[r] = tv->valuedouble);
        for (int k = 0; ok && k < 3; k++) {
            cJSON *q = cJSON_GetArrayItem(row, k);
            ok = cJSON_IsNumber(q) && isfinite(Q[r][k] = q->valuedouble);
        }
    }
    cJSON_Delete(root);
    if (!ok || !isfinite(scl) || !isfinite(fs) || !isfinite(lens)) {
        nc_say(o, "held-out cameras as given (%s: no valid held_out record)\n", path);
        return 0;
    }
    double I[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}, zero[3] = {0, 0, 0};
    for (int i = 0; i < nv; i++) { /* the capture's lens on both; the refined frame and lens on the placed */
        similarity_apply(given + (size_t)i * NC_CAM_FLOATS, I, 1.0, zero, lens);
        similarity_apply(sc->cams + (size_t)i * NC_CAM_FLOATS, Q, scl, off, lens * fs);
    }
    if (lens != 1)
        nc_say(o, "held-out cameras with the capture's lens (the controlled test's focal x %.4f, as the training's)\n",
               lens);
    nc_say(o, "held-out cameras placed in the refined frame (%s: scale %.4f, focal x %.4f)\n", path, scl, fs);
    return 1;
}
