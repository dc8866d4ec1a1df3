/* Camera paths (campath.h). */
#define _POSIX_C_SOURCE 200809L
#include "campath.h"

#include <cjson/cJSON.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../core/vec3.h"
#include "run_config.h"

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
nc_status nc_campath_camera_file(nc_scene *s, const char *path)
{
    char *txt = nc_read_text(path);
    if (!txt)
        return nc_set_error(NC_ERR_IO, "%s: cannot read", path);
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
    if (!ok)
        return nc_set_error(NC_ERR_PARSE, "%s: needs c2w (12 finite numbers), fx, fy > 0 and whole w, h 1..8192", path);
    float *c = replace_views(s, 1, "camera");
    c[0] = (float)v[12], c[1] = (float)v[13], c[2] = (float)(0.5 * v[14]), c[3] = (float)(0.5 * v[15]);
    for (int k = 0; k < 12; k++)
        c[4 + k] = (float)v[k];
    s->w = (int)v[14];
    s->h = (int)v[15];
    return NC_OK;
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
nc_status nc_campath_orbit(nc_scene *s, int frames)
{
    if (frames < 1)
        return nc_set_error(NC_ERR_INVALID, "--frames must be >= 1 (got %d)", frames);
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
    return NC_OK;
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
nc_status nc_campath_spiral(nc_scene *s, int frames, float near, float far)
{
    if (frames < 1)
        return nc_set_error(NC_ERR_INVALID, "--frames must be >= 1 (got %d)", frames);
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
    return NC_OK;
}

