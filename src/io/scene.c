/* Blender / NeRF-synthetic scene loader; see include/nerfcl/scene.h. */
#include "nerfcl/scene.h"

#include <cjson/cJSON.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "nerfcl/backend.h"
#include "nerfcl/colmap.h"
#include "nerfcl/image.h"
#include "scene_internal.h"

unsigned char *nc_read_file(const char *path, size_t max, size_t *size, nc_status *st)
{
    FILE *f = fopen(path, "rb");
    if (!f) {
        *st = nc_set_error(NC_ERR_IO, "%s: cannot open", path);
        return NULL;
    }
    long n = -1;
    if (fseek(f, 0, SEEK_END) == 0)
        n = ftell(f);
    if (n < 0 || (unsigned long)n > max || fseek(f, 0, SEEK_SET) != 0) {
        fclose(f);
        *st = n < 0 ? nc_set_error(NC_ERR_IO, "%s: cannot read (not a regular file?)", path)
                    : nc_set_error(NC_ERR_PARSE, "%s: unreasonable size (%ld bytes, at most %zu)", path, n, max);
        return NULL;
    }
    unsigned char *t = malloc((size_t)n + 1);
    if (!t || fread(t, 1, (size_t)n, f) != (size_t)n) {
        fclose(f);
        free(t);
        *st = t ? nc_set_error(NC_ERR_IO, "%s: cannot read", path) : nc_set_error(NC_ERR_NOMEM, "%s: out of memory", path);
        return NULL;
    }
    fclose(f);
    t[n] = 0;
    *size = (size_t)n;
    return t;
}

static char *read_text(const char *path, nc_status *st)
{
    size_t n;
    return (char *)nc_read_file(path, 64u << 20, &n, st);
}

static int exists(const char *p)
{
    struct stat sb;
    return stat(p, &sb) == 0;
}

void nc_scene_free(nc_scene *s)
{
    if (s->names)
        for (int i = 0; i < s->n_views; i++)
            free(s->names[i]);
    free(s->names);
    free(s->cams);
    free(s->images);
    memset(s, 0, sizeof *s);
}

static double num(cJSON *o, const char *k, double def)
{
    cJSON *v = cJSON_GetObjectItemCaseSensitive(o, k);
    /* out-of-range numbers count as absent (their casts would be undefined) */
    return cJSON_IsNumber(v) && fabs(v->valuedouble) <= 1e9 ? v->valuedouble : def;
}

/* Read image ip into view i of n: gray and gray+alpha become RGB and RGBA,
 * downscale x downscale blocks are averaged; *W and *H (-1: any) must match its
 * size, and receive it. */
nc_status nc_scene_put_image(nc_scene *s, int i, int n, const char *ip, int *W, int *H, int downscale)
{
    nc_image img;
    NC_CHECK(nc_image_read(ip, &img));
    int cout = img.c == 1 || img.c == 3 ? 3 : 4;
    nc_status st = NC_OK;
    if ((*W >= 0 && *W != img.w) || (*H >= 0 && *H != img.h))
        st = nc_set_error(NC_ERR_PARSE, "%s: image is %dx%d but the camera says %dx%d", ip, img.w, img.h, *W, *H);
    else if (img.w < downscale || img.h < downscale)
        st = nc_set_error(NC_ERR_INVALID, "%s: %dx%d is smaller than --downscale %d", ip, img.w, img.h, downscale);
    /* a remainder of columns/rows that fills no block is dropped on the right
     * and bottom, which leaves the intrinsics (scaled by 1/downscale) exact */
    int w = img.w / downscale, h = img.h / downscale;
    if (st == NC_OK && i == 0) {
        s->w = w;
        s->h = h;
        s->channels = cout;
        s->images = malloc(sizeof(float) * (size_t)n * w * h * cout);
        if (!s->images)
            st = nc_set_error(NC_ERR_NOMEM, "%s: no memory for %d views of %dx%d", ip, n, w, h);
    } else if (st == NC_OK && (w != s->w || h != s->h || cout != s->channels)) {
        st = nc_set_error(NC_ERR_PARSE, "%s: %dx%dx%d differs from the split's first image (%dx%dx%d)", ip, img.w,
                          img.h, cout, s->w * downscale, s->h * downscale, s->channels);
    }
    if (st != NC_OK) {
        nc_image_free(&img);
        return st;
    }
    float *dst = s->images + (size_t)i * w * h * cout;
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++)
            for (int c = 0; c < cout; c++) {
                int src = img.c >= 3 ? c : (c < 3 ? 0 : 1); /* gray replicated, its alpha kept */
                double acc = 0;
                for (int dy = 0; dy < downscale; dy++)
                    for (int dx = 0; dx < downscale; dx++)
                        acc += img.data[((size_t)(y * downscale + dy) * img.w + x * downscale + dx) * img.c + src];
                dst[((size_t)y * w + x) * cout + c] = (float)(acc / (downscale * downscale));
            }
    *W = img.w;
    *H = img.h;
    nc_image_free(&img);
    return NC_OK;
}

/* frame i's transform_matrix: finite, rigid (R^T R = I within 1e-3), into m (3x4) */
static nc_status frame_matrix(cJSON *fr, int i, const char *jpath, double m[12])
{
    cJSON *fp = cJSON_GetObjectItemCaseSensitive(fr, "file_path");
    cJSON *tm = cJSON_GetObjectItemCaseSensitive(fr, "transform_matrix");
    if (!cJSON_IsString(fp) || !cJSON_IsArray(tm) || cJSON_GetArraySize(tm) < 3)
        return nc_set_error(NC_ERR_PARSE, "%s: frame %d needs file_path and a 4x4 transform_matrix", jpath, i);
    for (int r = 0; r < 3; r++) {
        cJSON *row = cJSON_GetArrayItem(tm, r);
        for (int c = 0; c < 4; c++) {
            cJSON *v = cJSON_IsArray(row) ? cJSON_GetArrayItem(row, c) : NULL;
            if (!cJSON_IsNumber(v) || !(fabs(v->valuedouble) <= 1e9))
                return nc_set_error(NC_ERR_PARSE, "%s: frame %d (%s): transform_matrix[%d][%d] is not a finite number",
                                    jpath, i, fp->valuestring, r, c);
            m[4 * r + c] = v->valuedouble;
        }
    }
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++) {
            double d = m[a] * m[b] + m[4 + a] * m[4 + b] + m[8 + a] * m[8 + b] - (a == b);
            if (fabs(d) > 1e-3)
                return nc_set_error(NC_ERR_PARSE, "%s: frame %d (%s): transform_matrix is not a rigid motion", jpath,
                                    i, fp->valuestring);
        }
    return NC_OK;
}

/* A JSON file's root object; errors name the file */
static cJSON *read_json(const char *jpath, nc_status *st)
{
    char *txt = read_text(jpath, st);
    if (!txt)
        return NULL;
    cJSON *root = cJSON_Parse(txt);
    if (!root) /* the error pointer points into txt */
        *st = nc_set_error(NC_ERR_PARSE, "%s: malformed JSON near '%.24s'", jpath,
                           cJSON_GetErrorPtr() ? cJSON_GetErrorPtr() : "");
    free(txt);
    return root;
}

/* every frame's matrix of a transforms file (n x 12 doubles, malloc'd) */
static nc_status frame_matrices(cJSON *frames, const char *jpath, double **out)
{
    int n = cJSON_GetArraySize(frames);
    double *m = malloc(sizeof(double) * 12 * (size_t)(n > 0 ? n : 1));
    if (!m)
        return nc_set_error(NC_ERR_NOMEM, "%s: out of memory", jpath);
    for (int i = 0; i < n; i++) {
        nc_status st = frame_matrix(cJSON_GetArrayItem(frames, i), i, jpath, m + 12 * (size_t)i);
        if (st != NC_OK) {
            free(m);
            return st;
        }
    }
    *out = m;
    return NC_OK;
}

nc_status nc_scene_load(const char *dir, const char *split, int downscale, nc_scene *s)
{
    return nc_scene_load_ex(dir, split, downscale, 8, s);
}

nc_status nc_scene_load_ex(const char *dir, const char *split, int downscale, int holdout, nc_scene *s)
{
    nc_llff_options o;
    nc_llff_defaults(&o);
    o.holdout = holdout;
    return nc_scene_load_opts(dir, split, downscale, &o, s);
}

nc_status nc_scene_load_opts(const char *dir, const char *split, int downscale, const nc_llff_options *o, nc_scene *s)
{
    memset(s, 0, sizeof *s);
    if (downscale < 1)
        return nc_set_error(NC_ERR_INVALID, "--downscale must be >= 1");
    char jpath[2048];
    snprintf(jpath, sizeof jpath, "%s/transforms_%s.json", dir, split);
    char np[2100];
    snprintf(np, sizeof np, "%s/poses_bounds.npy", dir);
    if (!exists(jpath) && exists(np)) /* an LLFF scene (preferred over a single transforms.json) */
        return nc_scene_load_llff(dir, split, downscale, o, s);
    if (!exists(jpath))
        snprintf(jpath, sizeof jpath, "%s/transforms.json", dir);
    snprintf(np, sizeof np, "%s/sparse", dir);
    if (!exists(jpath) && exists(np)) /* a COLMAP scene */
        return nc_scene_load_colmap(dir, split, downscale, o, s);
    if (!exists(jpath))
        return nc_set_error(NC_ERR_IO,
                            "%s/transforms_%s.json: missing (and no transforms.json, poses_bounds.npy or COLMAP sparse/)",
                            dir, split);
    nc_status st = NC_OK;
    cJSON *root = read_json(jpath, &st), *troot = NULL;
    if (!root)
        return st;
    cJSON *frames = cJSON_GetObjectItemCaseSensitive(root, "frames");
    int N = cJSON_IsArray(frames) ? cJSON_GetArraySize(frames) : 0;
    if (N == 0) {
        cJSON_Delete(root);
        return nc_set_error(NC_ERR_PARSE, "%s: no frames (empty split)", jpath);
    }
    double cam_x = num(root, "camera_angle_x", NAN);
    /* the split files are split already; a single transforms.json holds out every holdout-th frame */
    int blender = strstr(jpath, "/transforms.json") == NULL, test = strcmp(split, "train") != 0, n = 0;
#define IN_SPLIT(i) (blender || o->holdout <= 0 || (((i) % o->holdout == 0) == test))
    for (int i = 0; i < N; i++)
        n += IN_SPLIT(i);
    double *all = NULL, *ref = NULL, *view = NULL, *bounds = NULL;
    int n_ref = N;
    if (n == 0) {
        st = nc_set_error(NC_ERR_PARSE, "%s: the %s split is empty (holdout %d of %d frames)", jpath, split,
                          o->holdout, N);
        goto fail;
    }
    if ((st = frame_matrices(frames, jpath, &all)) != NC_OK)
        goto fail;
    ref = all;
    if (blender && test) { /* the kind and frame come from the training split's cameras, as in training */
        char tp[2100];
        snprintf(tp, sizeof tp, "%s/transforms_train.json", dir);
        cJSON *tf = exists(tp) && (troot = read_json(tp, &st)) ? cJSON_GetObjectItemCaseSensitive(troot, "frames") : NULL;
        if (troot && (!cJSON_IsArray(tf) || cJSON_GetArraySize(tf) == 0)) {
            st = nc_set_error(NC_ERR_PARSE, "%s: no frames (empty split)", tp);
            goto fail;
        }
        if (st != NC_OK || (tf && (st = frame_matrices(tf, tp, &ref)) != NC_OK))
            goto fail;
        if (tf)
            n_ref = cJSON_GetArraySize(tf);
        else
            ref = all; /* no training split: this one */
    }
    s->n_views = n;
    s->cams = calloc((size_t)n * NC_CAM_FLOATS, sizeof(float));
    s->names = calloc((size_t)n, sizeof(char *));
    view = malloc(sizeof(double) * 12 * (size_t)n);
    if (!s->cams || !s->names || !view) {
        st = nc_set_error(NC_ERR_NOMEM, "%s: out of memory", jpath);
        goto fail;
    }
    for (int i = 0, v = 0; i < N; i++) {
        if (!IN_SPLIT(i))
            continue;
        cJSON *fr = cJSON_GetArrayItem(frames, i);
        cJSON *fp = cJSON_GetObjectItemCaseSensitive(fr, "file_path");
        /* image path: relative to dir, extension optional */
        char ip[2200];
        const char *rel = fp->valuestring;
        if (rel[0] == '.' && rel[1] == '/')
            rel += 2;
        snprintf(ip, sizeof ip, "%s/%s", dir, rel);
        if (!exists(ip) && strlen(ip) + 5 < sizeof ip) {
            size_t L = strlen(ip);
            memcpy(ip + L, ".png", 5); /* file_path without its extension */
            if (!exists(ip))
                ip[L] = 0;
        }
        s->names[v] = strdup(ip);
        int W = (int)num(fr, "w", num(root, "w", -1)), H = (int)num(fr, "h", num(root, "h", -1));
        if ((st = put_image(s, v, n, ip, &W, &H, downscale)) != NC_OK)
            goto fail;
        /* intrinsics */
        double fx = num(fr, "fl_x", num(root, "fl_x", NAN)), fy = num(fr, "fl_y", num(root, "fl_y", NAN));
        if (isnan(fx)) {
            double ax = num(fr, "camera_angle_x", cam_x);
            if (isnan(ax) || !(ax > 0 && ax < 3.1)) {
                st = nc_set_error(NC_ERR_PARSE, "%s: no usable camera_angle_x or fl_x", jpath);
                goto fail;
            }
            fx = 0.5 * W / tan(0.5 * ax);
        }
        if (isnan(fy))
            fy = fx;
        double cx = num(fr, "cx", num(root, "cx", 0.5 * W)), cy = num(fr, "cy", num(root, "cy", 0.5 * H));
        float *cm = s->cams + (size_t)v * NC_CAM_FLOATS;
        cm[0] = (float)(fx / downscale);
        cm[1] = (float)(fy / downscale);
        cm[2] = (float)(cx / downscale);
        cm[3] = (float)(cy / downscale);
        memcpy(view + 12 * (size_t)v, all + 12 * (size_t)i, sizeof(double) * 12);
        v++;
    }
#undef IN_SPLIT
    double fnear = num(root, "near", NAN), ffar = num(root, "far", NAN);
    if (isfinite(fnear) && isfinite(ffar)) { /* the file's near/far for every camera */
        bounds = malloc(sizeof(double) * 2 * (size_t)n_ref);
        if (!bounds) {
            st = nc_set_error(NC_ERR_NOMEM, "%s: out of memory", jpath);
            goto fail;
        }
        for (int i = 0; i < n_ref; i++)
            bounds[2 * i] = fnear, bounds[2 * i + 1] = ffar;
    }
    nc_scene_frames f = {ref, n_ref, bounds, 1.0, 0, "the file's near/far", view, blender, jpath};
    st = nc_scene_finish(s, &f, o);
fail:
    if (ref != all)
        free(ref);
    free(all);
    free(view);
    free(bounds);
    cJSON_Delete(root);
    cJSON_Delete(troot);
    if (st != NC_OK)
        nc_scene_free(s);
    return st;
}
