/* nerfcl train / render: fit a scene from its photos, render it from the
 * cameras of a split and measure PSNR. */
#include <errno.h>
#include <cjson/cJSON.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <sys/wait.h>
#include <string.h>
#include <dirent.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "nerfcl/checkpoint.h"
#include "nerfcl/image.h"
#include "nerfcl/plot.h"
#include "nerfcl/metrics.h"
#include "nerfcl/nerf.h"
#include "nerfcl/rng.h"
#include "nerfcl/scene.h"
#include "proc.h"
#include "../app/grid.h"
#include "../app/run.h"
#include "../app/view_model.h"
#include "../app/run_config.h"
#include "core/vec3.h"

int nc_cmd_train(int argc, char **argv);
int nc_cmd_render(int argc, char **argv);
int nc_cmd_eval(int argc, char **argv);

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static int fail(const char *what)
{
    fprintf(stderr, "nerfcl: %s\n", what ? what : nc_last_error());
    return 2;
}

static int mkdir_p(const char *path)
{
    char tmp[4096];
    snprintf(tmp, sizeof tmp, "%s", path);
    for (char *p = tmp + 1; *p; p++)
        if (*p == '/') {
            *p = 0;
            mkdir(tmp, 0755);
            *p = '/';
        }
    return mkdir(tmp, 0755) == 0 || errno == EEXIST ? 0 : -1;
}

static nc_status write_text_atomic(const char *path, const char *text)
{
    return nc_write_atomic(path, text, strlen(text));
}

/* The controlled test of camera refinement (--perturb-cameras R,T,F): every
 * training camera turned by R degrees about a random axis, its centre moved
 * by T times its distance from the origin in a random direction (Philox of
 * the seed, view, PERTURB), the focal length scaled by 1 + F. */
static void perturb_cameras(nc_scene *s, double rot_deg, double trans, double focal, uint64_t seed)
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

/* Mean rotation (degrees) and centre errors of cameras a against truth t
 * after the similarity that best maps a's frame onto t's (the rotation from
 * the mean rotation offset, then scale and shift from the centres, as
 * tests/test_colmap does): a jointly learned scene may sit in a frame turned
 * and moved as a whole, which no view can tell. */
static void aligned_errors(const float *a, const float *t, int n, double *rot, double *centre)
{
    double M[3][3] = {{0}}, ca[3] = {0}, ct[3] = {0}, num = 0, den = 0;
    for (int i = 0; i < n; i++) /* sum Rt Ra^T */
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 3; c++)
                for (int k = 0; k < 3; k++)
                    M[r][c] += (double)t[(size_t)i * NC_CAM_FLOATS + 4 + 4 * r + k] * a[(size_t)i * NC_CAM_FLOATS + 4 + 4 * c + k];
    nearest_rotation(M);
    double *pa = malloc(sizeof(double) * 3 * (size_t)n);
    for (int i = 0; i < n; i++)
        for (int r = 0; r < 3; r++) {
            pa[3 * i + r] = 0;
            for (int k = 0; k < 3; k++)
                pa[3 * i + r] += M[r][k] * a[(size_t)i * NC_CAM_FLOATS + 4 + 4 * k + 3];
            ca[r] += pa[3 * i + r] / n;
            ct[r] += t[(size_t)i * NC_CAM_FLOATS + 4 + 4 * r + 3] / (double)n;
        }
    for (int i = 0; i < n; i++)
        for (int r = 0; r < 3; r++) {
            num += (t[(size_t)i * NC_CAM_FLOATS + 4 + 4 * r + 3] - ct[r]) * (pa[3 * i + r] - ca[r]);
            den += (pa[3 * i + r] - ca[r]) * (pa[3 * i + r] - ca[r]);
        }
    double sc = den > 0 ? num / den : 1;
    *rot = *centre = 0;
    for (int i = 0; i < n; i++) {
        double e2 = 0, tr = 0;
        for (int r = 0; r < 3; r++) {
            double d = sc * (pa[3 * i + r] - ca[r]) + ct[r] - t[(size_t)i * NC_CAM_FLOATS + 4 + 4 * r + 3];
            e2 += d * d;
            for (int c = 0; c < 3; c++) /* trace(Rt^T M Ra) */
                for (int k = 0; k < 3; k++)
                    tr += (double)t[(size_t)i * NC_CAM_FLOATS + 4 + 4 * k + c] * M[k][r] * a[(size_t)i * NC_CAM_FLOATS + 4 + 4 * r + c];
        }
        *rot += acos(fmax(-1.0, fmin(1.0, (tr - 1) / 2))) * 57.29577951308232 / n;
        *centre += sqrt(e2) / n;
    }
    free(pa);
}

/* Camera refinement's result: the size of the corrections (printed) and the
 * refined training cameras as RUN/cameras.json, in the transforms.json
 * layout (intrinsics after the focal scale; camera-to-world 4x4, OpenGL
 * axes) in the run's normalised frame, with each view's correction. */
static nc_status report_cameras(const char *run, nc_nerf *n, const nc_scene *sc, const float *truth)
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
    cJSON_AddNumberToObject(root, "focal_scale", exp(corr[6]));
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
    char *js = cJSON_Print(root), path[2100];
    cJSON_Delete(root);
    snprintf(path, sizeof path, "%s/cameras.json", run);
    s = js ? write_text_atomic(path, js) : nc_set_error(NC_ERR_NOMEM, "out of host memory");
    free(js);
    if (s == NC_OK)
        printf("cameras refined: rotation mean %.3f / worst %.3f deg, translation mean %.2f%% / worst %.2f%% of the "
               "cameras' extent, focal x %.4f; %s\n", rs / nv, rw, 100 * ts / nv, 100 * tw, exp(corr[6]), path);
    if (s == NC_OK && truth) { /* the controlled test: errors against the unperturbed cameras */
        double r0 = 0, r1 = 0, d0 = 0, d1 = 0, dg, ds;
        for (int i = 0; i < nv; i++) {
            camera_error(sc->cams + (size_t)i * NC_CAM_FLOATS, truth + (size_t)i * NC_CAM_FLOATS, &dg, &ds);
            r0 += dg / nv, d0 += ds / nv;
            camera_error(cams + (size_t)i * NC_CAM_FLOATS, truth + (size_t)i * NC_CAM_FLOATS, &dg, &ds);
            r1 += dg / nv, d1 += ds / nv;
        }
        printf("against the unperturbed cameras: mean rotation error %.3f deg before, %.3f after; mean centre error "
               "%.4f before, %.4f after; focal %+.2f%% before, %+.2f%% after\n", r0, r1, d0, d1,
               100.0 * (sc->cams[0] / truth[0] - 1), 100.0 * (cams[0] / truth[0] - 1));
        double ar0, ac0, ar1, ac1;
        aligned_errors(sc->cams, truth, nv, &ar0, &ac0);
        aligned_errors(cams, truth, nv, &ar1, &ac1);
        printf("after a similarity onto the unperturbed cameras: mean rotation error %.3f deg before, %.3f after; "
               "mean centre error %.4f before, %.4f after\n", ar0, ar1, ac0, ac1);
    }
    free(cams);
    free(corr);
    return s;
}






/* ground truth of view i as RGB composited on bg */
static void gt_rgb(const nc_scene *s, int i, const float bg[3], float *out)
{
    size_t np = (size_t)s->w * s->h;
    const float *src = s->images + (size_t)i * np * s->channels;
    for (size_t p = 0; p < np; p++)
        for (int c = 0; c < 3; c++) {
            float a = s->channels == 4 ? src[p * 4 + 3] : 1.0f;
            out[p * 3 + c] = src[p * s->channels + c] * a + bg[c] * (1.0f - a);
        }
}

/* What an unbounded capture needs (mip-NeRF 360): points contracted into
 * radius 2 before the encoding (a cube with contract=cube), samples uniform
 * in g(t) = t/2 below 1 and 1 - 1/(2t) beyond, to far = inf, the last
 * sample taking the sky; a preset's occupancy grid covers contracted space. */
static void unbounded_model(nc_nerf_config *c)
{
    if (!c->contract)
        c->contract = 2;
    c->lindisp = 2;
    c->ndc_near = 0;
    printf("unbounded model: points contracted (%s, |x| > 1 into radius 2), samples spaced as mip-NeRF 360 "
           "(linear to t = 1, then in disparity) to far = inf", c->contract == 2 ? "ball" : "cube");
    if (c->occ_res > 0)
        printf("; occupancy grid %d^3 over contracted space, %d candidates per ray, at most %d samples", c->occ_res,
               c->march_cand > 0 ? c->march_cand : c->n_coarse, c->n_coarse);
    else
        printf("; %d stratified samples per ray", c->n_coarse);
    printf("\n");
}


/* RUN/curve.png from the whole RUN/metrics.csv (resumed runs included):
 * train PSNR per logged step, held-out PSNR as dots */
static void plot_curve(const char *run)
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
        fprintf(stderr, "nerfcl: %s (training is not affected)\n", nc_last_error());
    free(x);
    free(tp);
    free(vp);
}

static void usage_train(FILE *f)
{
    fprintf(f,
            "usage: nerfcl train DATA --out RUN [--preset paper|small] [--config FILE.json]\n"
            "                    [--set KEY=VALUE]... [--iters N | --minutes M] [--downscale N]\n"
            "                    [--holdout N] [--seed S] [--steps N] [--bkgd white|black|random] [--snapshots M,M,...]\n"
            "                    [--ndc on|off|auto] [--scene-kind object|forward|unbounded|auto] [--device D|ref]\n"
            "                    [--view [--port P] [--host ADDR]]\n"
            "       nerfcl train --resume RUN [--minutes M] [--steps N] [--device D|ref]\n"
            "--view serves the viewer's page (nerfcl view) while training, at http://127.0.0.1:P/ (7007;\n"
            "0: any free port): at most one render between two steps, the run bit-identical to one without;\n"
            "--iters sets the schedule's length, --steps how many to run now (then a checkpoint),\n"
            "--minutes a wall-clock budget; --resume continues a run exactly where it stopped;\n"
            "--snapshots 1,3,10 also saves the run as it is at those minutes (RUN/snap_<M>min/);\n"
            "--scene-kind: the capture's kind is read from its cameras and images (printed with the\n"
            "reason): object (transparent backgrounds: a box around it), forward (all cameras within\n"
            "45 degrees of one direction: NDC rays), unbounded (opaque, from around: contraction);\n"
            "--ndc auto uses NDC rays for forward-facing captures;\n"
            "--holdout 8 holds out every 8th image of a capture without split files (0: none).\n"
            "Any config field can be set with --set or a JSON file; RUN/config.json records them.\n"
            "presets (%s/*.json; --preset FILE.json for your own):\n", nc_preset_dir());
    const char *names[] = {"paper", "small", "fast", "preview"};
    for (int i = 0; i < 4; i++) {
        nc_run_config rc;
        if (nc_run_preset(names[i], &rc) == NC_OK)
            fprintf(f, "  %-8s %s\n", names[i], rc.description);
    }
    DIR *d = opendir(nc_preset_dir());
    struct dirent *e;
    while (d && (e = readdir(d))) {
        size_t L = strlen(e->d_name);
        if (L < 6 || strcmp(e->d_name + L - 5, ".json"))
            continue;
        char nm[256];
        snprintf(nm, sizeof nm, "%.*s", (int)(L - 5), e->d_name);
        int known = 0;
        for (int i = 0; i < 4; i++)
            known |= !strcmp(nm, names[i]);
        nc_run_config rc;
        if (!known && nc_run_preset(nm, &rc) == NC_OK)
            fprintf(f, "  %-8s %s\n", nm, rc.description);
    }
    if (d)
        closedir(d);
}

int nc_cmd_train(int argc, char **argv)
{
    const char *data = NULL, *out = NULL, *preset = "small", *config = NULL, *device = NULL, *resume = NULL;
    const char *bkgd = NULL, *snapshots = NULL, *ndc = "auto", *kind = NULL, *refine = "auto", *perturb = NULL;
    const char *sets[64], *view_host = NULL;
    int n_sets = 0, iters = -1, downscale = -1, steps = -1, holdout = -1, view = 0, view_port = 7007;
    double minutes = -1;
    long long seed = -1;
    for (int i = 0; i < argc; i++) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
#define OPT(name) (strcmp(a, name) == 0 && v && (i++, 1))
        if (OPT("--out"))
            out = v;
        else if (OPT("--preset"))
            preset = v;
        else if (OPT("--config"))
            config = v;
        else if (OPT("--set") && n_sets < 64)
            sets[n_sets++] = v;
        else if (OPT("--iters"))
            iters = atoi(v);
        else if (OPT("--steps"))
            steps = atoi(v);
        else if (OPT("--minutes"))
            minutes = atof(v);
        else if (OPT("--downscale"))
            downscale = atoi(v);
        else if (OPT("--holdout"))
            holdout = atoi(v);
        else if (OPT("--seed"))
            seed = atoll(v);
        else if (OPT("--device"))
            device = v;
        else if (OPT("--resume"))
            resume = v;
        else if (OPT("--ndc"))
            ndc = v;
        else if (OPT("--scene-kind"))
            kind = v;
        else if (OPT("--refine-cameras"))
            refine = v;
        else if (OPT("--perturb-cameras"))
            perturb = v;
        else if (OPT("--snapshots"))
            snapshots = v;
        else if (OPT("--bkgd"))
            bkgd = v;
        else if (OPT("--port")) {
            char *e;
            long p = strtol(v, &e, 10);
            if (*e || p < 0 || p > 65535) {
                fprintf(stderr, "nerfcl train: --port must be 0..65535 (got '%s')\n", v);
                return 2;
            }
            view_port = (int)p;
        } else if (OPT("--host"))
            view_host = v;
        else if (!strcmp(a, "--view"))
            view = 1;
        else if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            usage_train(stdout);
            return 0;
        } else if (a[0] != '-' && !data)
            data = a;
        else {
            fprintf(stderr, "nerfcl train: unknown or incomplete option '%s'\n", a);
            usage_train(stderr);
            return 2;
        }
#undef OPT
    }
    nc_run_config rc;
    long step0 = 0;
    char ckpt_path[2048] = "";
    if (resume) {
        out = resume;
        char cpath[2048];
        snprintf(cpath, sizeof cpath, "%s/config.json", resume);
        char *txt = nc_read_text(cpath);
        if (!txt)
            return fail("--resume: cannot read RUN/config.json");
        nc_run_defaults(&rc);
        nc_status s = nc_run_config_from_json(txt, cpath, &rc);
        free(txt);
        if (s != NC_OK)
            return fail(NULL);
        data = rc.data;
        snprintf(ckpt_path, sizeof ckpt_path, "%s/ckpt.safetensors", resume);
    } else {
        if (!data || !out) {
            usage_train(stderr);
            return 2;
        }
        if (nc_run_preset(preset, &rc) != NC_OK)
            return fail(NULL);
        snprintf(rc.data, sizeof rc.data, "%s", data);
        if (config) {
            char *txt = nc_read_text(config);
            if (!txt) {
                fprintf(stderr, "nerfcl: %s: cannot read config file\n", config);
                return 2;
            }
            nc_status s = nc_run_config_from_json(txt, config, &rc);
            free(txt);
            if (s != NC_OK)
                return fail(NULL);
        }
        for (int i = 0; i < n_sets; i++) {
            char js[1200];
            const char *eq = strchr(sets[i], '=');
            if (!eq) {
                fprintf(stderr, "nerfcl train: --set needs KEY=VALUE, got '%s'\n", sets[i]);
                return 2;
            }
            char *end;
            strtod(eq + 1, &end);
            int numeric = *end == 0 && end != eq + 1;
            snprintf(js, sizeof js, numeric ? "{\"%.*s\": %s}" : "{\"%.*s\": \"%s\"}", (int)(eq - sets[i]), sets[i], eq + 1);
            if (nc_run_config_from_json(js, "--set", &rc) != NC_OK)
                return fail(NULL);
        }
        if (iters > 0)
            rc.iters = iters;
        if (downscale > 0)
            rc.downscale = downscale;
        if (holdout >= 0)
            rc.holdout = holdout;
        if (seed >= 0)
            rc.nerf.seed = (uint64_t)seed;
        if (bkgd) {
            if (!strcmp(bkgd, "white") || !strcmp(bkgd, "black")) {
                float v = bkgd[0] == 'w' ? 1.0f : 0.0f;
                rc.nerf.bg[0] = rc.nerf.bg[1] = rc.nerf.bg[2] = v;
                rc.nerf.random_bg = 0;
            } else if (!strcmp(bkgd, "random")) {
                rc.nerf.random_bg = 1;
            } else {
                fprintf(stderr, "nerfcl train: --bkgd must be white, black or random, not '%s'\n", bkgd);
                return 2;
            }
        }
    }
    if (minutes >= 0)
        rc.minutes = minutes;
    if (mkdir_p(out) != 0) {
        fprintf(stderr, "nerfcl: %s: cannot create the run directory: %s\n", out, strerror(errno));
        return 2;
    }
    if (!resume && kind) {
        int k = nc_scene_kind_from_name(kind);
        if (k < 0) {
            fprintf(stderr, "nerfcl train: --scene-kind must be object, forward, unbounded or auto, not '%s'\n", kind);
            return 2;
        }
        rc.scene_kind = (nc_scene_kind)k;
    }
    if (!resume && strcmp(refine, "on") && strcmp(refine, "off") && strcmp(refine, "auto")) {
        fprintf(stderr, "nerfcl train: --refine-cameras must be on, off or auto, not '%s'\n", refine);
        return 2;
    }
    if (!resume && strcmp(ndc, "on") && strcmp(ndc, "off") && strcmp(ndc, "auto")) {
        fprintf(stderr, "nerfcl train: --ndc must be on, off or auto, not '%s'\n", ndc);
        return 2;
    }
    nc_scene train, val;
    nc_llff_options lo;
    nc_llff_defaults(&lo);
    lo.holdout = rc.holdout;
    lo.kind = rc.scene_kind;
    if (nc_scene_load_opts(data, "train", rc.downscale, &lo, &train) != NC_OK)
        return fail(NULL);
    lo.kind = train.kind; /* the held-out views in the training views' frame */
    int have_val = nc_scene_load_opts(data, "val", rc.downscale, &lo, &val) == NC_OK;
    printf("scene kind: %s (%s)\n", nc_scene_kind_name(train.kind), train.kind_why);
    float *truth_cams = NULL; /* --perturb-cameras: the training cameras as loaded */
    if (perturb) {
        double pr = -1, pt = -1, pf = -1;
        if (sscanf(perturb, "%lf,%lf,%lf", &pr, &pt, &pf) != 3 || !(pr >= 0 && pr < 90 && pt >= 0 && pf > -0.5)) {
            fprintf(stderr, "nerfcl train: --perturb-cameras takes DEGREES,TRANSLATION,FOCAL like 2,0.05,0.1 (got '%s')\n",
                    perturb);
            return 2;
        }
        size_t cb = sizeof(float) * NC_CAM_FLOATS * (size_t)train.n_views;
        truth_cams = malloc(cb);
        memcpy(truth_cams, train.cams, cb);
        perturb_cameras(&train, pr, pt, pf, rc.nerf.seed);
        printf("cameras perturbed: %g deg about a random axis, centre moved %g x its distance, focal x %g\n", pr, pt,
               1 + pf);
    }
    if (!resume) {
        rc.scene_kind = train.kind;
        if (!strcmp(ndc, "on") || (!strcmp(ndc, "auto") && train.kind == NC_KIND_FORWARD && rc.nerf.ndc_near <= 0))
            rc.nerf.ndc_near = 1.0f;
        if (!strcmp(ndc, "off"))
            rc.nerf.ndc_near = 0.0f;
        if (rc.nerf.ndc_near <= 0 && train.kind == NC_KIND_FORWARD) /* unbounded in depth without NDC */
            rc.nerf.lindisp = 1;
        char grids[768];
        nc_size_grids(&rc.nerf, &train, grids, sizeof grids); /* before the kind's model: it prints them */
        if (grids[0])
            printf("%s (from the scene; --set hash_max_res / hash_log2_size / occ_res to choose)\n", grids);
        if (train.kind == NC_KIND_UNBOUNDED)
            unbounded_model(&rc.nerf);
        /* camera refinement: the poses of structure from motion are a few
         * tenths of a degree off (the measurements), a renderer's are exact */
        if (!strcmp(refine, "on") || !strcmp(refine, "off"))
            rc.nerf.refine_cams = !strcmp(refine, "on");
        else if (!rc.nerf.refine_cams)
            rc.nerf.refine_cams = train.posed_by_sfm;
        if (rc.nerf.refine_cams) {
            printf("cameras: refined while training (%s; per view a rotation and a translation, one focal scale; "
                   "from step %d at %g x the learning rate, L2 %g)\n",
                   !strcmp(refine, "on") ? "--refine-cameras on" : "poses from structure from motion",
                   rc.nerf.cam_start, (double)rc.nerf.cam_lr_scale, (double)rc.nerf.cam_l2);
            if (rc.nerf.cam_c2f > 0 && rc.nerf.pos_enc == NC_POS_HASH)
                printf("cameras: hash levels coarse to fine while refining: %g of %d on at step 0, all by step %d\n",
                       (double)rc.nerf.cam_c2f_from, rc.nerf.hash_levels, rc.nerf.cam_c2f);
        } else
            printf("cameras: as given (%s)\n", !strcmp(refine, "off") ? "--refine-cameras off"
                                                                       : "not from structure from motion");
        if (rc.nerf.ndc_near > 0)
            printf("rays: NDC with the near plane at %g (forward-facing cameras)\n", (double)rc.nerf.ndc_near);
        else if (rc.nerf.lindisp == 1)
            printf("rays: samples linear in disparity (forward-facing, NDC off)\n");
    }
    const char *bounds = nc_run_scene_bounds(&rc.nerf, &train);
    printf("scene %s: %d training views %dx%d (%s), near %.3g far %.3g (from %s)%s\n", data, train.n_views,
           train.w, train.h, train.channels == 4 ? "RGBA" : "RGB", (double)rc.nerf.near, (double)rc.nerf.far,
           bounds, have_val ? "" : "; no val split");
    if (train.note[0])
        printf("%s\n", train.note);
    if (train.norm_desc[0])
        printf("normalised: %s\n", train.norm_desc);
    nc_backend *be;
    if (nc_backend_open(device, &be) != NC_OK) {
        nc_scene_free(&train);
        return fail(NULL);
    }
    printf("device: %s\n", be->name);
    nc_nerf *n;
    if (nc_nerf_create(be, &rc.nerf, &n) != NC_OK || nc_nerf_set_data(n, train.cams, train.n_views, train.w,
                                                                     train.h, train.channels, train.images) != NC_OK)
        return fail(NULL);
    if (getenv("NERFCL_DEBUG_NAN_STEP"))
        n->debug_nan_step = atol(getenv("NERFCL_DEBUG_NAN_STEP"));
    if (resume) {
        if (nc_run_load_ckpt(ckpt_path, n, &step0) != NC_OK)
            return fail(NULL);
        printf("resumed %s at step %ld\n", ckpt_path, step0);
    } else {
        char cpath[2048], *js = nc_run_config_to_json(&rc);
        snprintf(cpath, sizeof cpath, "%s/config.json", out);
        nc_status s = write_text_atomic(cpath, js);
        free(js);
        if (s != NC_OK)
            return fail(NULL);
    }
    char mpath[2100];
    snprintf(mpath, sizeof mpath, "%s/metrics.csv", out);
    FILE *mcsv = fopen(mpath, resume ? "a" : "w");
    if (!mcsv) {
        fprintf(stderr, "nerfcl: %s: cannot write: %s\n", mpath, strerror(errno));
        return 2;
    }
    if (!resume)
        fprintf(mcsv, "step,time_s,loss,train_psnr,val_psnr,lr\n");
    int tty = isatty(fileno(stdout));
    double t0 = now(), last_log = 0, budget = rc.minutes > 0 ? rc.minutes * 60.0 : 0;
    float *render = have_val ? malloc(sizeof(float) * val.w * val.h * 3) : NULL;
    float *gt = have_val ? malloc(sizeof(float) * val.w * val.h * 3) : NULL;
    if (have_val)
        gt_rgb(&val, 0, rc.nerf.bg, gt);
    double val_psnr = NAN;
    char bar_val[32];
    double snap_min[16];
    int n_snap = 0, snap_at = 0;
    for (const char *p = snapshots; p && *p && n_snap < 16;) {
        char *e;
        double m = strtod(p, &e);
        if (e == p || !(m > 0)) {
            fprintf(stderr, "nerfcl train: --snapshots takes minutes like 1,2,5 (got '%s')\n", snapshots);
            return 2;
        }
        snap_min[n_snap++] = m;
        p = *e == ',' ? e + 1 : e;
    }
    /* --view: the viewer's page while training; its renders are served
     * between steps by this thread (the model is never shared) and change
     * nothing training computes */
    nc_viewer *viewer = NULL;
    nc_view_model vm = {n, NULL, NULL, NULL, 0};
    double view_s = 0;
    long view_frames = 0;
    if (view) {
        char *js = nc_view_scene_json(&train, &rc.nerf, step0);
        nc_viewer_opts vo = {view_host, view_port, js};
        nc_status vs = js ? nc_viewer_start(&vo, &viewer) : nc_set_error(NC_ERR_NOMEM, "view: out of memory");
        free(js);
        if (vs != NC_OK)
            return fail(NULL);
        if (view_host && strcmp(view_host, "127.0.0.1"))
            fprintf(stderr, "WARNING: the viewer listens on %s:%d: anyone who can reach this machine there can see "
                    "the scene and make it render\n", view_host, nc_viewer_port(viewer));
        printf("viewer: http://%s:%d/ (while training)\n", view_host ? view_host : "127.0.0.1", nc_viewer_port(viewer));
        fflush(stdout);
    }
    long step = step0;
    int rc_exit = 0;
    long skipped = 0, skipped_run = 0;
    long stop = steps > 0 && step0 + steps < rc.iters ? step0 + steps : rc.iters;
    for (; step < stop; step++) {
        double el = now() - t0;
        if (budget > 0 && el >= budget)
            break;
        if (n_snap < (int)(sizeof snap_min / sizeof snap_min[0]) && snap_at < n_snap && el >= snap_min[snap_at] * 60.0) {
            /* RUN/snap_<M>min: a run directory of its own (config + checkpoint) */
            char sd[2100], cp[2200], *js = nc_run_config_to_json(&rc);
            snprintf(sd, sizeof sd, "%s/snap_%gmin", out, snap_min[snap_at]);
            snprintf(cp, sizeof cp, "%s/config.json", sd);
            if (mkdir_p(sd) != 0 || write_text_atomic(cp, js) != NC_OK || nc_run_save_ckpt(sd, n, &rc, step) != NC_OK)
                fprintf(stderr, "%snerfcl: snapshot %s: %s\n", tty ? "\n" : "", sd, nc_last_error());
            free(js);
            snap_at++;
        }
        float lr = rc.lr0 * powf(rc.lr1 / rc.lr0, (float)step / (float)rc.iters);
        double mc, mf;
        if (nc_nerf_train_step(n, (uint32_t)step, lr, &mc, &mf) != NC_OK) {
            fprintf(stderr, "%snerfcl: step %ld: %s\n", tty ? "\n" : "", step + 1, nc_last_error());
            rc_exit = 2;
            break;
        }
        if (n->last_skipped) { /* nan_policy skip: nothing changed; a run of them is a stop */
            skipped++;
            skipped_run++;
            fprintf(stderr, "%snerfcl: step %ld: a gradient is not finite; step skipped (%ld so far)\n",
                    tty ? "\n" : "", step + 1, skipped);
            if (skipped_run >= 10) {
                fprintf(stderr, "nerfcl: %ld steps in a row had non-finite gradients; stopping (last checkpoint "
                                "%s/ckpt.safetensors kept)\n", skipped_run, out);
                rc_exit = 3;
                break;
            }
            continue; /* its loss may be NaN: it changed nothing, and logs nothing */
        }
        skipped_run = 0;
        if (!isfinite(mc) || !isfinite(mf)) {
            fprintf(stderr, "%snerfcl: the loss became %s at step %ld; stopping (last checkpoint %s/ckpt.safetensors kept)\n",
                    tty ? "\n" : "", isnan(mf) || isnan(mc) ? "NaN" : "infinite", step + 1, out);
            rc_exit = 3;
            break;
        }
        int done = step + 1;
        int evald = 0;
        if (rc.eval_every > 0 && have_val && done % rc.eval_every == 0) {
            if (nc_nerf_render(n, val.cams, val.w, val.h, render, NULL, NULL) == NC_OK) {
                val_psnr = nc_psnr(render, gt, val.w, val.h, 3);
                evald = 1;
            }
        }
        if (done % (rc.log_every > 0 ? rc.log_every : 10) == 0 || evald)
            fprintf(mcsv, "%d,%.3f,%.6g,%.4f,%s,%.6g\n", done, now() - t0, mf, nc_psnr_from_mse(mf),
                    evald ? (snprintf(bar_val, sizeof bar_val, "%.4f", val_psnr), bar_val) : "", (double)lr);
        if (rc.ckpt_every > 0 && done % rc.ckpt_every == 0) {
            nc_status cs = nc_run_save_ckpt(out, n, &rc, done);
            if (cs == NC_ERR_NUMERIC) {
                fprintf(stderr, "%snerfcl: step %d: %s; stopping (last checkpoint %s/ckpt.safetensors kept)\n", tty ? "\n" : "", done,
                        nc_last_error(), out);
                rc_exit = 3;
                break;
            }
            if (cs != NC_OK)
                fprintf(stderr, "%snerfcl: checkpoint: %s (training goes on)\n", tty ? "\n" : "", nc_last_error());
        }
        double vms;
        if (viewer && nc_viewer_serve(viewer, nc_view_model_render, &vm, 0, &vms)) /* at most one a step */
            view_s += vms / 1000.0, view_frames++;
        el = now() - t0;
        if (el - last_log >= (tty ? 0.5 : 5.0) || done == stop) {
            last_log = el;
            double its = (done - step0) / el;
            double eta = budget > 0 ? budget - el : (rc.iters - done) / (its > 0 ? its : 1);
            char bar[21];
            int fill = (int)(20.0 * (budget > 0 ? el / budget : (double)done / rc.iters));
            for (int b = 0; b < 20; b++)
                bar[b] = b < fill ? '#' : '.';
            bar[20] = 0;
            char vtxt[32] = "-"; /* "-" until the first held-out evaluation, never "nan" */
            if (!isnan(val_psnr))
                snprintf(vtxt, sizeof vtxt, "%.2f dB", val_psnr);
            char vwtxt[64] = "";
            if (viewer)
                snprintf(vwtxt, sizeof vwtxt, "  view %ld frames %.0f%%", view_frames, 100.0 * view_s / el);
            printf("%s[%s] it %d/%d  %.2f it/s  %.0f rays/s  loss %.5f  psnr %.2f  val %s  %.0fs  eta %.0fs%s%s",
                   tty ? "\r" : "", bar, done, rc.iters, its, its * rc.nerf.n_rays, mf, nc_psnr_from_mse(mf),
                   vtxt, el, eta > 0 ? eta : 0, vwtxt, tty ? "   " : "\n");
            fflush(stdout);
        }
    }
    if (tty)
        printf("\n");
    if (viewer) {
        nc_viewer_stop(viewer);
        printf("viewer: %ld frames rendered while training, %.1f s (%.1f%% of the run); 'nerfcl view %s' "
               "keeps looking\n", view_frames, view_s, 100.0 * view_s / (now() - t0), out);
        nc_view_model_free(&vm);
    }
    if (n->stat_rays > 0)
        printf("marching: %.1f samples per ray on average, %.1f%% of the steps skipped as empty\n",
               n->stat_samples / n->stat_rays, 100.0 * (1.0 - n->stat_samples / (n->stat_visited > 0 ? n->stat_visited : 1)));
    fclose(mcsv);
    plot_curve(out);
    if (rc_exit == 0 && have_val && nc_nerf_render(n, val.cams, val.w, val.h, render, NULL, NULL) == NC_OK)
        printf("held-out view %s: psnr %.2f dB\n", val.names[0], nc_psnr(render, gt, val.w, val.h, 3));
    if (rc_exit == 0 && report_cameras(out, n, &train, truth_cams) != NC_OK) {
        fprintf(stderr, "nerfcl: %s\n", nc_last_error());
        rc_exit = 2;
    }
    if (rc_exit != 3) {
        nc_status cs = nc_run_save_ckpt(out, n, &rc, step);
        if (cs == NC_ERR_NUMERIC) {
            fprintf(stderr, "nerfcl: step %ld: %s; stopping (last checkpoint %s/ckpt.safetensors kept)\n", step,
                    nc_last_error(), out);
            rc_exit = 3;
        } else if (cs != NC_OK) {
            fprintf(stderr, "nerfcl: %s\n", nc_last_error());
            rc_exit = 2;
        } else {
            printf("checkpoint %s/ckpt.safetensors at step %ld (%.0f s)\n", out, step, now() - t0);
        }
    }
    free(render);
    free(gt);
    free(truth_cams);
    if (have_val)
        nc_scene_free(&val);
    nc_scene_free(&train);
    nc_nerf_destroy(n);
    nc_backend_destroy(be);
    return rc_exit;
}

int nc_cmd_eval(int argc, char **argv);
static int render_or_eval(int argc, char **argv, int eval);

/* Replace the scene's views by `frames` generated cameras (same intrinsics
 * as the first view), named prefix_NNNN.png. */
static float *replace_views(nc_scene *s, int frames, const char *prefix)
{
    float intr[4];
    memcpy(intr, s->cams, sizeof intr);
    for (int i = 0; i < s->n_views; i++)
        free(s->names[i]);
    free(s->names);
    free(s->cams);
    s->n_views = frames;
    s->cams = calloc((size_t)frames * NC_CAM_FLOATS, sizeof(float));
    s->names = calloc((size_t)frames, sizeof(char *));
    for (int f = 0; f < frames; f++) {
        char nm[64];
        snprintf(nm, sizeof nm, "%s_%04d.png", prefix, f);
        s->names[f] = strdup(nm);
        memcpy(s->cams + (size_t)f * NC_CAM_FLOATS, intr, sizeof intr);
    }
    return s->cams;
}

/* one camera from FILE.json: {"c2w": [12 numbers, row-major 3x4], "fx", "fy",
 * "w", "h"} (what the viewer's page reports as window.viewerState.camera) */
static int make_camera(nc_scene *s, const char *path)
{
    char *txt = nc_read_text(path);
    if (!txt) {
        fprintf(stderr, "nerfcl: %s: cannot read\n", path);
        return -1;
    }
    cJSON *j = cJSON_Parse(txt), *m = cJSON_GetObjectItem(j, "c2w");
    free(txt);
    double v[16];
    const char *names[4] = {"fx", "fy", "w", "h"};
    int ok = j && cJSON_IsArray(m) && cJSON_GetArraySize(m) == 12;
    for (int k = 0; ok && k < 12; k++) {
        cJSON *e = cJSON_GetArrayItem(m, k);
        ok = cJSON_IsNumber(e) && isfinite(v[k] = e->valuedouble) && fabs(v[k]) < 1e6;
    }
    for (int k = 0; ok && k < 4; k++) {
        cJSON *e = cJSON_GetObjectItem(j, names[k]);
        ok = cJSON_IsNumber(e) && isfinite(v[12 + k] = e->valuedouble) && v[12 + k] > 0 && v[12 + k] < 1e6;
    }
    ok = ok && v[14] == floor(v[14]) && v[15] == floor(v[15]) && v[14] >= 1 && v[15] >= 1 && v[14] <= 8192 &&
         v[15] <= 8192;
    cJSON_Delete(j);
    if (!ok) {
        fprintf(stderr, "nerfcl: %s: needs c2w (12 finite numbers), fx, fy > 0 and whole w, h 1..8192\n", path);
        return -1;
    }
    float *c = replace_views(s, 1, "camera");
    c[0] = (float)v[12], c[1] = (float)v[13], c[2] = (float)(0.5 * v[14]), c[3] = (float)(0.5 * v[15]);
    for (int k = 0; k < 12; k++)
        c[4 + k] = (float)v[k];
    s->w = (int)v[14];
    s->h = (int)v[15];
    return 0;
}

/* camera-to-world from its back axis (camera +z), an up hint and position */
static void look_pose(float *c, const double back_in[3], const double up_hint[3], const double pos[3])
{
    double back[3] = {back_in[0], back_in[1], back_in[2]}, right[3], up[3];
    nc_normalize3(back);
    nc_cross3(up_hint, back, right);
    nc_normalize3(right);
    nc_cross3(back, right, up);
    for (int k = 0; k < 3; k++) {
        c[4 + 4 * k] = (float)right[k];
        c[5 + 4 * k] = (float)up[k];
        c[6 + 4 * k] = (float)back[k];
        c[7 + 4 * k] = (float)pos[k];
    }
}

/* An orbit around the origin at the training cameras' mean radius and
 * elevation, up = +z (the Blender convention). */
static int make_orbit(nc_scene *s, int frames)
{
    if (frames < 1)
        return -1;
    double rad = 0, el = 0;
    for (int i = 0; i < s->n_views; i++) {
        const float *c = s->cams + (size_t)i * NC_CAM_FLOATS;
        double x = c[7], y = c[11], z = c[15], r = sqrt(x * x + y * y + z * z);
        rad += r;
        el += asin(z / (r > 0 ? r : 1));
    }
    rad /= s->n_views;
    el /= s->n_views;
    float *cams = replace_views(s, frames, "orbit");
    for (int f = 0; f < frames; f++) {
        double th = 2 * 3.14159265358979323846 * f / frames;
        double back[3] = {cos(el) * cos(th), cos(el) * sin(th), sin(el)}, zup[3] = {0, 0, 1};
        double pos[3] = {rad * back[0], rad * back[1], rad * back[2]};
        look_pose(cams + (size_t)f * NC_CAM_FLOATS, back, zup, pos);
    }
    return 0;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* The LLFF spiral for forward-facing captures: two turns around the average
 * camera, radii the 90th percentile of the cameras' offsets from it (in its
 * frame), looking at the focus depth 1 / (0.25 / (0.9 near) + 0.75 / (5 far))
 * in front of it, as the reference code does. */
static int make_spiral(nc_scene *s, int frames, float near, float far)
{
    if (frames < 1)
        return -1;
    int n = s->n_views;
    double ctr[3] = {0}, back[3] = {0}, up[3] = {0};
    for (int i = 0; i < n; i++) {
        const float *m = s->cams + (size_t)i * NC_CAM_FLOATS + 4;
        for (int k = 0; k < 3; k++) {
            ctr[k] += m[4 * k + 3] / n;
            back[k] += m[4 * k + 2];
            up[k] += m[4 * k + 1];
        }
    }
    float avg[NC_CAM_FLOATS];
    look_pose(avg, back, up, ctr);
    double *off = malloc(sizeof(double) * 3 * (size_t)n), rads[3];
    for (int a = 0; a < 3; a++) {
        for (int i = 0; i < n; i++) {
            const float *m = s->cams + (size_t)i * NC_CAM_FLOATS + 4;
            double o = 0;
            for (int k = 0; k < 3; k++)
                o += (m[4 * k + 3] - ctr[k]) * avg[4 + 4 * k + a];
            off[i] = fabs(o);
        }
        qsort(off, (size_t)n, sizeof(double), cmp_double);
        rads[a] = off[(int)(0.9 * (n - 1) + 0.5)];
    }
    free(off);
    double focal = 1.0 / (0.25 / (0.9 * near) + 0.75 / (5.0 * far));
    double target[3];
    for (int k = 0; k < 3; k++)
        target[k] = ctr[k] - focal * avg[6 + 4 * k];
    float *cams = replace_views(s, frames, "spiral");
    for (int f = 0; f < frames; f++) {
        double th = 2 * 2 * 3.14159265358979323846 * f / frames;
        double loc[3] = {cos(th) * rads[0], -sin(th) * rads[1], -sin(0.5 * th) * rads[2]}, pos[3], bk[3];
        for (int k = 0; k < 3; k++) {
            pos[k] = ctr[k] + loc[0] * avg[4 + 4 * k] + loc[1] * avg[5 + 4 * k] + loc[2] * avg[6 + 4 * k];
            bk[k] = pos[k] - target[k];
        }
        look_pose(cams + (size_t)f * NC_CAM_FLOATS, bk, up, pos);
    }
    return 0;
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

int nc_cmd_render(int argc, char **argv) { return render_or_eval(argc, argv, 0); }
int nc_cmd_eval(int argc, char **argv) { return render_or_eval(argc, argv, 1); }

static void usage_render(FILE *f)
{
    fprintf(f, "usage: nerfcl render|eval RUN [--data DIR] [--cameras test|val|train|orbit|spiral] [--frames N]\n"
               "                          [--depth] [--opacity] [--downscale N] [--out DIR] [--limit N] [--device D]\n"
               "                          [--align-steps N] [--camera FILE.json]\n"
               "--camera: one view from {\"c2w\": [3x4 row-major], \"fx\", \"fy\", \"w\", \"h\"} (the viewer's camera).\n"
               "eval of a run that refined its cameras also fits each held-out camera's correction with the\n"
               "scene frozen (N steps, 100; 0: off) and reports the PSNR with and without that alignment.\n");
}

/* Evaluation of a run that refined its cameras: the held-out cameras were
 * never trained, so their poses carry the capture's own errors.  Each one's
 * correction is fitted with the scene frozen (a second model from the same
 * checkpoint whose only trained set is the cameras', cam_start 0, no
 * occupancy updates), from the training's focal scale, for `steps` steps at
 * ten times the training's last camera learning rate (BARF's evaluation).
 * Writes the aligned cameras into cams. */
static nc_status align_views(nc_backend *be, const nc_run_config *rc, const char *kpath, nc_scene *sc, int nv,
                             int steps, float *cams)
{
    nc_nerf_config c = rc->nerf;
    c.refine_cams = 1;
    c.cam_start = 0;
    c.cam_lr_scale = 1.0f;
    c.cam_l2 = 0.0f;
    c.cam_c2f = 0; /* the trained scene, every level */
    c.occ_every = 0x7fffffff; /* the checkpoint's occupancy, not refreshed */
    nc_nerf *a = NULL;
    long step;
    nc_ckpt ck;
    NC_CHECK(nc_ckpt_read(kpath, &ck));
    const nc_ckpt_tensor *tc = nc_ckpt_find(&ck, "cams.corr");
    float fs = tc && tc->count > 6 ? expf(tc->data[6]) : 1.0f; /* the training's focal scale */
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
    float lr = 10.0f * rc->lr1 * rc->nerf.cam_lr_scale;
    for (int t = 1; s == NC_OK && t <= steps; t++) { /* from 1: step 0 would probe the occupancy */
        double mc, mf;
        s = nc_nerf_train_step(a, (uint32_t)t, lr, &mc, &mf);
    }
    if (s == NC_OK)
        s = nc_nerf_cameras(a, cams, NULL);
    nc_nerf_destroy(a);
    return s;
}

/* render: the split's views as PNGs with PSNR; eval: also SSIM, RUN/eval.json
 * and render | ground truth | error side by side for a look */
static int render_or_eval(int argc, char **argv, int eval)
{
    const char *run = NULL, *data = NULL, *split = "test", *out = NULL, *device = NULL, *camera = NULL;
    int limit = 0, frames = 60, want_depth = 0, want_acc = 0, downscale = 0, align_steps = 100;
    for (int i = 0; i < argc; i++) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
#define OPT(name) (strcmp(a, name) == 0 && v && (i++, 1))
        if (OPT("--data"))
            data = v;
        else if (OPT("--split"))
            split = v;
        else if (OPT("--out"))
            out = v;
        else if (OPT("--device"))
            device = v;
        else if (OPT("--limit"))
            limit = atoi(v);
        else if (OPT("--cameras"))
            split = v;
        else if (OPT("--camera"))
            camera = v, split = "camera";
        else if (OPT("--frames"))
            frames = atoi(v);
        else if (OPT("--downscale"))
            downscale = atoi(v);
        else if (OPT("--align-steps"))
            align_steps = atoi(v);
        else if (!strcmp(a, "--depth"))
            want_depth = 1;
        else if (!strcmp(a, "--opacity"))
            want_acc = 1;
        else if (a[0] != '-' && !run)
            run = a;
        else {
            usage_render(stderr);
            return 2;
        }
#undef OPT
    }
    if (!run) {
        usage_render(stderr);
        return 2;
    }
    char cpath[2048], kpath[2048], odir[2048];
    snprintf(cpath, sizeof cpath, "%s/config.json", run);
    snprintf(kpath, sizeof kpath, "%s/ckpt.safetensors", run);
    snprintf(odir, sizeof odir, "%s", out ? out : "");
    if (!out)
        snprintf(odir, sizeof odir, "%s/%s_%s", run, eval ? "eval" : "render", split);
    char *txt = nc_read_text(cpath);
    if (!txt) {
        fprintf(stderr, "nerfcl: %s: cannot read (is %s a training run?)\n", cpath, run);
        return 2;
    }
    nc_run_config rc;
    nc_run_defaults(&rc);
    nc_status s = nc_run_config_from_json(txt, cpath, &rc);
    free(txt);
    if (s != NC_OK)
        return fail(NULL);
    nc_scene sc;
    int orbit = !strcmp(split, "orbit") || !strcmp(split, "spiral") || camera; /* a generated path, or one camera */
    if (orbit && eval) {
        fprintf(stderr, "nerfcl eval: the %s path has no ground truth; use --split test|val|train\n", split);
        return 2;
    }
    nc_llff_options lo;
    nc_llff_defaults(&lo);
    lo.holdout = rc.holdout;
    lo.kind = rc.scene_kind; /* the training run's frame */
    if (nc_scene_load_opts(data ? data : rc.data, orbit ? "train" : split, downscale > 0 ? downscale : rc.downscale,
                           &lo, &sc) != NC_OK)
        return fail(NULL);
    nc_run_scene_bounds(&rc.nerf, &sc);
    if (camera ? make_camera(&sc, camera) != 0 : 0)
        return 2;
    if (orbit && !camera &&
        (split[0] == 'o' ? make_orbit(&sc, frames) : make_spiral(&sc, frames, rc.nerf.near, rc.nerf.far)) != 0)
        return fail("--frames must be >= 1");
    nc_backend *be;
    if (nc_backend_open(device, &be) != NC_OK)
        return fail(NULL);
    nc_nerf *n;
    long step;
    if (nc_nerf_create(be, &rc.nerf, &n) != NC_OK || nc_run_load_ckpt(kpath, n, &step) != NC_OK)
        return fail(NULL);
    if (mkdir_p(odir) != 0) {
        fprintf(stderr, "nerfcl: %s: cannot create\n", odir);
        return 2;
    }
    size_t np = (size_t)sc.w * sc.h;
    float *img = malloc(np * 3 * 4), *gt = malloc(np * 3 * 4), *side = malloc(np * 9 * 4);
    float *dep = malloc(np * 4), *acc = malloc(np * 4), *aux = malloc(np * 3 * 4); /* depth/opacity scratch */
    int nv = limit > 0 && limit < sc.n_views ? limit : sc.n_views;
    double sum = 0, ssum = 0, t0 = now(), trender = 0, asum = 0, assum = 0;
    /* a run that refined its cameras: the held-out ones aligned too */
    float *acams = NULL;
    int align = eval && rc.nerf.refine_cams && align_steps > 0 && strcmp(split, "train");
    if (align) {
        acams = malloc(sizeof(float) * NC_CAM_FLOATS * (size_t)nv);
        if (!acams || align_views(be, &rc, kpath, &sc, nv, align_steps, acams) != NC_OK)
            return fail(NULL);
    }
    char metrics[65536];
    int mlen = snprintf(metrics, sizeof metrics, "{\"step\": %ld, \"split\": \"%s\", \"%s\": [", step, split,
                        eval ? "images" : "views");
    for (int i = 0; i < nv; i++) {
        double tr = now();
        if (nc_nerf_render(n, sc.cams + (size_t)i * NC_CAM_FLOATS, sc.w, sc.h, img, dep, acc) != NC_OK)
            return fail(NULL);
        trender += now() - tr;
        if (orbit) /* no ground truth: PSNR against itself is meaningless */
            memcpy(gt, img, np * 3 * 4);
        else
            gt_rgb(&sc, i, rc.nerf.bg, gt);
        double p = nc_psnr(img, gt, sc.w, sc.h, 3), ss = eval ? nc_ssim(img, gt, sc.w, sc.h, 3) : 0, pa = 0, sa = 0;
        sum += p;
        ssum += ss;
        if (align) { /* the same view from its aligned camera (the images below stay the unaligned ones) */
            if (nc_nerf_render(n, acams + (size_t)i * NC_CAM_FLOATS, sc.w, sc.h, aux, NULL, NULL) != NC_OK)
                return fail(NULL);
            pa = nc_psnr(aux, gt, sc.w, sc.h, 3);
            sa = nc_ssim(aux, gt, sc.w, sc.h, 3);
            asum += pa;
            assum += sa;
        }
        const char *base = strrchr(sc.names[i], '/');
        base = base ? base + 1 : sc.names[i];
        char path[2300], tmp[2400];
        snprintf(path, sizeof path, "%s/%s", odir, base);
        if (!strstr(base, ".png"))
            strncat(path, ".png", sizeof path - strlen(path) - 1);
        snprintf(tmp, sizeof tmp, "%s.partial", path);
        if (eval) { /* render | ground truth | 4x absolute error */
            for (int y = 0; y < sc.h; y++)
                for (int x = 0; x < sc.w; x++)
                    for (int c = 0; c < 3; c++) {
                        size_t q = ((size_t)y * sc.w + x) * 3 + c, r = ((size_t)y * sc.w * 3 + x) * 3 + c;
                        side[r] = img[q];
                        side[r + (size_t)sc.w * 3] = gt[q];
                        side[r + (size_t)sc.w * 6] = 4.0f * fabsf(img[q] - gt[q]);
                    }
        }
        if ((want_depth || want_acc) &&
            write_depth_acc(path, sc.w, sc.h, dep, acc, rc.nerf.near, rc.nerf.far, want_depth, want_acc, aux) != NC_OK)
            return fail(NULL);
        if (nc_image_write(tmp, eval ? 3 * sc.w : sc.w, sc.h, 3, eval ? side : img) != NC_OK || rename(tmp, path) != 0)
            return fail(NULL);
        double mean = 0, var = 0;
        for (size_t q = 0; q < np * 3; q++)
            mean += img[q];
        mean /= (double)(np * 3);
        for (size_t q = 0; q < np * 3; q++)
            var += (img[q] - mean) * (img[q] - mean);
        if (orbit)
            printf("%s\n", path);
        else if (eval && align)
            printf("%s  psnr %.2f dB  ssim %.4f  (aligned camera: %.2f dB, %.4f)\n", path, p, ss, pa, sa);
        else if (eval)
            printf("%s  psnr %.2f dB  ssim %.4f\n", path, p, ss);
        else
            printf("%s  psnr %.2f dB  std %.4f\n", path, p, sqrt(var / (double)(np * 3)));
        if (mlen < (int)sizeof metrics - 200)
            mlen += eval ? snprintf(metrics + mlen, sizeof metrics - mlen, "%s{\"file\": \"%s\", \"psnr\": %.4f, \"ssim\": %.5f}",
                                    i ? ", " : "", base, p, ss)
                         : snprintf(metrics + mlen, sizeof metrics - mlen, "%s{\"file\": \"%s\", \"psnr\": %.4f}",
                                    i ? ", " : "", base, p);
    }
    double secs = now() - t0;
    (void)secs;
    double rays_s = (double)np * nv / trender;
    char mpath[2100];
    if (eval && align) {
        snprintf(metrics + mlen, sizeof metrics - mlen,
                 "], \"psnr\": %.4f, \"ssim\": %.5f, \"psnr_aligned\": %.4f, \"ssim_aligned\": %.5f, "
                 "\"align_steps\": %d, \"seconds_per_frame\": %.4f, \"rays_per_second\": %.1f}\n",
                 sum / nv, ssum / nv, asum / nv, assum / nv, align_steps, trender / nv, rays_s);
        snprintf(mpath, sizeof mpath, "%s/eval.json", run);
    } else if (eval) {
        snprintf(metrics + mlen, sizeof metrics - mlen,
                 "], \"psnr\": %.4f, \"ssim\": %.5f, \"seconds_per_frame\": %.4f, \"rays_per_second\": %.1f}\n",
                 sum / nv, ssum / nv, trender / nv, rays_s);
        snprintf(mpath, sizeof mpath, "%s/eval.json", run);
    } else {
        snprintf(metrics + mlen, sizeof metrics - mlen,
                 "], \"mean_psnr\": %.4f, \"seconds_per_frame\": %.4f, \"rays_per_second\": %.1f}\n",
                 sum / nv, trender / nv, rays_s);
        snprintf(mpath, sizeof mpath, "%s/metrics.json", odir);
    }
    if (!orbit && write_text_atomic(mpath, metrics) != NC_OK)
        return fail(NULL);
    if (orbit) {
        printf("%d %s frames at step %ld: %.2f s per %dx%d frame, %.0f rays/s\n", nv, split, step, trender / nv, sc.w, sc.h, rays_s);
        char ff[4200], in[4600], mp4[4600];
        snprintf(in, sizeof in, "%s/%s_%%04d.png", odir, split);
        snprintf(mp4, sizeof mp4, "%s/%s.mp4", odir, split);
        char *argv_ff[] = {"ffmpeg", "-y", "-loglevel", "error", "-framerate", "30", "-i", in,
                           "-pix_fmt", "yuv420p", mp4, NULL};
        if (camera)
            ; /* one still: no video */
        else if (nc_find_program("ffmpeg", ff, sizeof ff)) { /* an argument vector: no shell quoting of the paths */
            int st = nc_run_program(ff, argv_ff, NULL);
            if (st >= 0 && WIFEXITED(st) && WEXITSTATUS(st) == 0)
                printf("video %s\n", mp4);
            else
                fprintf(stderr, "nerfcl: ffmpeg could not make %s from the frames; they are in %s\n", mp4, odir);
        }
    } else if (eval) {
        printf("%d views of %s at step %ld: psnr %.2f dB, ssim %.4f (%s); %.2f s per %dx%d frame, %.0f rays/s\n", nv, split,
               step, sum / nv, ssum / nv, mpath, trender / nv, sc.w, sc.h, rays_s);
        if (align)
            printf("with the held-out cameras aligned (%d steps each, the scene frozen): psnr %.2f dB, ssim %.4f; "
                   "without: %.2f dB (the first line)\n", align_steps, asum / nv, assum / nv, sum / nv);
    }
    else
        printf("%d views of %s at step %ld: mean psnr %.2f dB, %.2f s per %dx%d frame, %.0f rays/s\n", nv, split, step,
               sum / nv, trender / nv, sc.w, sc.h, rays_s);
    free(acams);
    free(img);
    free(gt);
    free(side);
    free(aux);
    free(dep);
    free(acc);
    nc_scene_free(&sc);
    nc_nerf_destroy(n);
    nc_backend_destroy(be);
    return 0;
}
