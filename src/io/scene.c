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

/* Solve the 3x3 system A x = b (Cramer); 0 when A is near singular. */
static int solve3(double A[3][3], const double b[3], double x[3])
{
    double d = A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1]) - A[0][1] * (A[1][0] * A[2][2] - A[1][2] * A[2][0]) +
               A[0][2] * (A[1][0] * A[2][1] - A[1][1] * A[2][0]);
    double scale = A[0][0] + A[1][1] + A[2][2];
    if (!(fabs(d) > 1e-6 * scale * scale * scale))
        return 0;
    for (int k = 0; k < 3; k++) {
        double M[3][3];
        memcpy(M, A, sizeof M);
        for (int r = 0; r < 3; r++)
            M[r][k] = b[r];
        x[k] = (M[0][0] * (M[1][1] * M[2][2] - M[1][2] * M[2][1]) - M[0][1] * (M[1][0] * M[2][2] - M[1][2] * M[2][0]) +
                M[0][2] * (M[1][0] * M[2][1] - M[1][1] * M[2][0])) / d;
    }
    return 1;
}

void nc_scene_bounds_from_cameras(const float *cams, int n, float *near, float *far, float center[3])
{
    /* the point nearest to every optical axis (least squares), or the cameras'
     * centroid when the axes are parallel */
    double A[3][3] = {{0}}, b[3] = {0}, c[3] = {0};
    for (int i = 0; i < n; i++) {
        const float *m = cams + (size_t)i * NC_CAM_FLOATS + 4;
        double o[3] = {m[3], m[7], m[11]}, d[3] = {-m[2], -m[6], -m[10]};
        double dn = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        for (int r = 0; r < 3; r++) {
            c[r] += o[r] / n;
            d[r] /= dn > 0 ? dn : 1;
        }
        for (int r = 0; r < 3; r++)
            for (int k = 0; k < 3; k++) {
                double P = (r == k) - d[r] * d[k];
                A[r][k] += P;
                b[r] += P * o[k];
            }
    }
    double x[3];
    if (!solve3(A, b, x))
        memcpy(x, c, sizeof x);
    double dmin = INFINITY, dmax = 0;
    for (int i = 0; i < n; i++) {
        const float *m = cams + (size_t)i * NC_CAM_FLOATS + 4;
        double dx = m[3] - x[0], dy = m[7] - x[1], dz = m[11] - x[2], dd = sqrt(dx * dx + dy * dy + dz * dz);
        dmin = dd < dmin ? dd : dmin;
        dmax = dd > dmax ? dd : dmax;
    }
    if (!(dmax > 0))
        dmin = dmax = 1;
    /* the object fills at most half the distance to the nearest camera; the
     * Blender scenes (cameras at 4.03) give 2.0 and 6.0, their format's values */
    *near = (float)(0.5 * dmin);
    *far = (float)(1.5 * dmax);
    for (int k = 0; k < 3; k++)
        center[k] = (float)x[k];
}

nc_status nc_scene_load(const char *dir, const char *split, int downscale, nc_scene *s)
{
    return nc_scene_load_ex(dir, split, downscale, 8, s);
}

nc_status nc_scene_load_ex(const char *dir, const char *split, int downscale, int holdout, nc_scene *s)
{
    memset(s, 0, sizeof *s);
    if (downscale < 1)
        return nc_set_error(NC_ERR_INVALID, "--downscale must be >= 1");
    char jpath[2048];
    snprintf(jpath, sizeof jpath, "%s/transforms_%s.json", dir, split);
    char np[2100];
    snprintf(np, sizeof np, "%s/poses_bounds.npy", dir);
    if (!exists(jpath) && exists(np)) { /* an LLFF scene (preferred over a single transforms.json) */
        nc_llff_options o;
        nc_llff_defaults(&o);
        o.holdout = holdout;
        return nc_scene_load_llff(dir, split, downscale, &o, s);
    }
    if (!exists(jpath))
        snprintf(jpath, sizeof jpath, "%s/transforms.json", dir);
    snprintf(np, sizeof np, "%s/sparse", dir);
    if (!exists(jpath) && exists(np)) { /* a COLMAP scene */
        nc_llff_options o;
        nc_llff_defaults(&o);
        o.holdout = holdout;
        return nc_scene_load_colmap(dir, split, downscale, &o, s);
    }
    if (!exists(jpath))
        return nc_set_error(NC_ERR_IO,
                            "%s/transforms_%s.json: missing (and no transforms.json, poses_bounds.npy or COLMAP sparse/)",
                            dir, split);
    nc_status st = NC_OK;
    char *txt = read_text(jpath, &st);
    if (!txt)
        return st;
    cJSON *root = cJSON_Parse(txt);
    if (!root) { /* the error pointer points into txt */
        st = nc_set_error(NC_ERR_PARSE, "%s: malformed JSON near '%.24s'", jpath,
                          cJSON_GetErrorPtr() ? cJSON_GetErrorPtr() : "");
        free(txt);
        return st;
    }
    free(txt);
    cJSON *frames = cJSON_GetObjectItemCaseSensitive(root, "frames");
    int n = cJSON_IsArray(frames) ? cJSON_GetArraySize(frames) : 0;
    if (n == 0) {
        cJSON_Delete(root);
        return nc_set_error(NC_ERR_PARSE, "%s: no frames (empty split)", jpath);
    }
    double cam_x = num(root, "camera_angle_x", NAN);
    s->n_views = n;
    s->cams = calloc((size_t)n * NC_CAM_FLOATS, sizeof(float));
    s->names = calloc((size_t)n, sizeof(char *));
    int blender = strstr(jpath, "/transforms.json") == NULL; /* the split files: Blender's bounds */
    for (int i = 0; i < n; i++) {
        cJSON *fr = cJSON_GetArrayItem(frames, i);
        cJSON *fp = cJSON_GetObjectItemCaseSensitive(fr, "file_path");
        cJSON *tm = cJSON_GetObjectItemCaseSensitive(fr, "transform_matrix");
        if (!cJSON_IsString(fp) || !cJSON_IsArray(tm) || cJSON_GetArraySize(tm) < 3) {
            st = nc_set_error(NC_ERR_PARSE, "%s: frame %d needs file_path and a 4x4 transform_matrix", jpath, i);
            goto fail;
        }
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
        s->names[i] = strdup(ip);
        int W = (int)num(fr, "w", num(root, "w", -1)), H = (int)num(fr, "h", num(root, "h", -1));
        if ((st = put_image(s, i, n, ip, &W, &H, downscale)) != NC_OK)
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
        float *cm = s->cams + (size_t)i * NC_CAM_FLOATS;
        cm[0] = (float)(fx / downscale);
        cm[1] = (float)(fy / downscale);
        cm[2] = (float)(cx / downscale);
        cm[3] = (float)(cy / downscale);
        double R[3][3];
        for (int r = 0; r < 3; r++) {
            cJSON *row = cJSON_GetArrayItem(tm, r);
            for (int c = 0; c < 4; c++) {
                cJSON *v = cJSON_IsArray(row) ? cJSON_GetArrayItem(row, c) : NULL;
                if (!cJSON_IsNumber(v) || !(fabs(v->valuedouble) <= 1e9)) {
                    st = nc_set_error(NC_ERR_PARSE, "%s: frame %d (%s): transform_matrix[%d][%d] is not a finite number",
                                      jpath, i, fp->valuestring, r, c);
                    goto fail;
                }
                cm[4 + 4 * r + c] = (float)v->valuedouble;
                if (c < 3)
                    R[r][c] = v->valuedouble;
            }
        }
        /* rigid: R^T R = I within 1e-3 */
        for (int a = 0; a < 3; a++)
            for (int b = 0; b < 3; b++) {
                double d = R[0][a] * R[0][b] + R[1][a] * R[1][b] + R[2][a] * R[2][b] - (a == b);
                if (fabs(d) > 1e-3) {
                    st = nc_set_error(NC_ERR_PARSE, "%s: frame %d (%s): transform_matrix is not a rigid motion",
                                      jpath, i, fp->valuestring);
                    goto fail;
                }
            }
    }
    float ctr[3], cn, cf;
    nc_scene_bounds_from_cameras(s->cams, s->n_views, &cn, &cf, ctr);
    if (blender) { /* the NeRF-synthetic scenes' object box (instant-ngp's aabb for them) */
        for (int k = 0; k < 3; k++)
            s->box_min[k] = -1.5f;
        s->box_size = 3.0f;
        snprintf(s->box_from, sizeof s->box_from, "%s", "the Blender format");
    } else { /* a cube of half-size near around the point the cameras look at */
        for (int k = 0; k < 3; k++)
            s->box_min[k] = ctr[k] - cn;
        s->box_size = 2.0f * cn;
        snprintf(s->box_from, sizeof s->box_from, "%s", "the camera positions");
    }
    if (isfinite(num(root, "near", NAN)) && isfinite(num(root, "far", NAN))) {
        s->near = (float)num(root, "near", 0);
        s->far = (float)num(root, "far", 0);
        snprintf(s->bounds_from, sizeof s->bounds_from, "%s", "the file's near/far");
    } else if (blender) {
        s->near = 2.0f;
        s->far = 6.0f;
        snprintf(s->bounds_from, sizeof s->bounds_from, "%s", "the Blender format");
    } else {
        s->near = cn;
        s->far = cf;
        snprintf(s->bounds_from, sizeof s->bounds_from, "%s", "the camera positions");
    }
    if (!(s->near > 0 && s->far > s->near && isfinite(s->far))) {
        st = nc_set_error(NC_ERR_PARSE, "%s: unusable scene bounds near %g far %g", jpath, (double)s->near,
                          (double)s->far);
        goto fail;
    }
    cJSON_Delete(root);
    return NC_OK;
fail:
    cJSON_Delete(root);
    nc_scene_free(s);
    return st;
}
