/* The kind of a capture (object, forward-facing, unbounded) read from its
 * cameras and images, and the normalisation each kind gets; every loader
 * ends in nc_scene_finish.  See include/nerfcl/scene.h. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "nerfcl/backend.h"
#include "nerfcl/scene.h"
#include "scene_internal.h"
#include "../core/vec3.h"

#define DEG (180.0 / 3.14159265358979323846)

const char *nc_scene_kind_name(nc_scene_kind k)
{
    return k == NC_KIND_OBJECT ? "object" : k == NC_KIND_FORWARD ? "forward" : k == NC_KIND_UNBOUNDED ? "unbounded" : "auto";
}

int nc_scene_kind_from_name(const char *s)
{
    for (int k = NC_KIND_AUTO; k <= NC_KIND_UNBOUNDED; k++)
        if (s && !strcmp(s, nc_scene_kind_name((nc_scene_kind)k)))
            return k;
    return -1;
}

/* camera i's viewing direction (-back) */
static void view_dir(const double *m, double d[3]) { d[0] = -m[2], d[1] = -m[6], d[2] = -m[10]; }

nc_scene_kind nc_scene_classify(const double *c2w, int n, double transparent, char *why, size_t len)
{
    if (transparent >= 0.01) {
        snprintf(why, len, "%.1f%% of the pixels are transparent (alpha < 0.5; object scenes from 1%%)",
                 100 * transparent);
        return NC_KIND_OBJECT;
    }
    double mean[3] = {0};
    for (int i = 0; i < n; i++) {
        double d[3];
        view_dir(c2w + 12 * (size_t)i, d);
        nc_normalize3(d);
        for (int k = 0; k < 3; k++)
            mean[k] += d[k];
    }
    double mn = sqrt(mean[0] * mean[0] + mean[1] * mean[1] + mean[2] * mean[2]), worst = 180;
    if (mn > 1e-9 * n) {
        worst = 0;
        for (int i = 0; i < n; i++) {
            double d[3];
            view_dir(c2w + 12 * (size_t)i, d);
            nc_normalize3(d);
            double c = (d[0] * mean[0] + d[1] * mean[1] + d[2] * mean[2]) / mn;
            worst = fmax(worst, acos(fmax(-1.0, fmin(1.0, c))) * DEG);
        }
    }
    if (n >= 1 && worst <= 45) {
        snprintf(why, len, "opaque images; all %d cameras look within %.1f degrees of their mean direction "
                 "(forward-facing up to 45)", n, worst);
        return NC_KIND_FORWARD;
    }
    snprintf(why, len, "opaque images; the %d cameras' directions reach %.1f degrees from their mean (over 45: "
             "they look from around the scene, which extends to every distance)", n, worst);
    return NC_KIND_UNBOUNDED;
}

/* Bounds from camera positions alone (12 doubles per camera): around the
 * point nearest the optical axes (foc), the object fills at most half the
 * distance to the nearest camera; far = 1.5x the farthest's.  The Blender
 * scenes (cameras at 4.03) give 2.0 and 6.0, their format's values. */
static void camera_bounds(const double *c2w, int n, double *lo, double *hi, double foc[3])
{
    foc[0] = foc[1] = foc[2] = 0;
    nc_axes_focus(c2w, n, foc);
    double dmin = INFINITY, dmax = 0;
    for (int i = 0; i < n; i++) {
        double d = 0;
        for (int k = 0; k < 3; k++)
            d += pow(c2w[12 * (size_t)i + 4 * k + 3] - foc[k], 2);
        dmin = fmin(dmin, sqrt(d));
        dmax = fmax(dmax, sqrt(d));
    }
    if (!(dmax > 0))
        dmin = dmax = 1;
    *lo = 0.5 * dmin;
    *hi = 1.5 * dmax;
}

void nc_scene_bounds_from_cameras(const float *cams, int n, float *near, float *far, float center[3])
{
    double *m = calloc(12 * (size_t)(n > 0 ? n : 1), sizeof(double)), x[3] = {0, 0, 0}, lo = 1, hi = 1;
    for (int i = 0; m && i < n; i++)
        for (int k = 0; k < 12; k++)
            m[12 * (size_t)i + k] = cams[(size_t)i * NC_CAM_FLOATS + 4 + k];
    if (m)
        camera_bounds(m, n, &lo, &hi, x);
    free(m);
    *near = (float)lo;
    *far = (float)hi;
    for (int k = 0; k < 3; k++)
        center[k] = (float)x[k];
}

/* The rotation taking unit vector u onto +z (the smallest one) */
static void rot_to_z(const double u[3], double R[3][3])
{
    double v[3] = {u[1], -u[0], 0}, c = u[2], s2 = u[0] * u[0] + u[1] * u[1]; /* v = u x z */
    double K[3][3] = {{0, -v[2], v[1]}, {v[2], 0, -v[0]}, {-v[1], v[0], 0}};
    for (int r = 0; r < 3; r++)
        for (int k = 0; k < 3; k++) {
            double K2 = 0;
            for (int j = 0; j < 3; j++)
                K2 += K[r][j] * K[j][k];
            R[r][k] = (r == k) + K[r][k] + (s2 > 1e-24 ? K2 * (1 - c) / s2 : 0);
        }
    if (s2 <= 1e-24 && c < 0) /* u = -z: half a turn about x */
        for (int r = 0; r < 3; r++)
            for (int k = 0; k < 3; k++)
                R[r][k] = (r == k) * (r == 0 ? 1 : -1);
}

/* the fraction of loaded pixels with alpha < 0.5 */
static double transparent_fraction(const nc_scene *s)
{
    if (s->channels != 4 || !s->images)
        return 0;
    size_t np = (size_t)s->n_views * s->w * s->h, t = 0;
    for (size_t p = 0; p < np; p++)
        t += s->images[4 * p + 3] < 0.5f;
    return np ? (double)t / (double)np : 0;
}

nc_status nc_scene_finish(nc_scene *s, const nc_scene_frames *f, const nc_llff_options *o)
{
    int N = f->n_ref;
    s->transparent = transparent_fraction(s);
    if (o->kind != NC_KIND_AUTO) {
        s->kind = o->kind;
        snprintf(s->kind_why, sizeof s->kind_why, "%s", "forced (--scene-kind)");
    } else {
        s->kind = nc_scene_classify(f->ref, N, s->transparent, s->kind_why, sizeof s->kind_why);
    }
    double bmin = INFINITY, bmax = 0;
    for (int i = 0; f->bounds && i < N; i++) {
        bmin = fmin(bmin, fmin(f->bounds[2 * i], f->bounds[2 * i + 1]));
        bmax = fmax(bmax, fmax(f->bounds[2 * i], f->bounds[2 * i + 1]));
    }
    if (f->bounds && !(bmin > 0 && bmax >= bmin && bmax < 1e30))
        return nc_set_error(NC_ERR_PARSE, "%s: depth bounds must be positive and finite (min %g, max %g)", f->src,
                            bmin, bmax);
    /* world = sc x R (source - ctr) */
    double R[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}, ctr[3] = {0}, sc = 1;
    const char *bounds_from = f->bounds ? f->bounds_from : "the camera positions";
    double near, far;
    s->norm_desc[0] = 0;
    if (s->kind == NC_KIND_UNBOUNDED) {
        double up[3] = {0}, foc[3];
        for (int i = 0; i < N; i++)
            for (int k = 0; k < 3; k++)
                up[k] += f->ref[12 * (size_t)i + 4 * k + 1];
        double un = sqrt(up[0] * up[0] + up[1] * up[1] + up[2] * up[2]);
        int have_up = un > 0.1 * N; /* the cameras roughly agree on up */
        int axes = nc_axes_focus(f->ref, N, foc);
        double spread = 0, cen[3] = {0};
        for (int i = 0; i < N; i++)
            for (int k = 0; k < 3; k++)
                cen[k] += f->ref[12 * (size_t)i + 4 * k + 3] / N;
        for (int i = 0; i < N; i++) {
            double d = 0;
            for (int k = 0; k < 3; k++)
                d += pow(f->ref[12 * (size_t)i + 4 * k + 3] - cen[k], 2);
            spread = fmax(spread, sqrt(d));
        }
        /* axes that meet far outside the cameras (near-parallel) do not centre the scene */
        double off = sqrt(pow(foc[0] - cen[0], 2) + pow(foc[1] - cen[1], 2) + pow(foc[2] - cen[2], 2));
        if (axes && off > 2 * spread)
            axes = 0, memcpy(foc, cen, sizeof foc);
        if (o->recenter) {
            memcpy(ctr, foc, sizeof ctr);
            if (have_up) {
                for (int k = 0; k < 3; k++)
                    up[k] /= un;
                rot_to_z(up, R);
            }
        }
        double rmax = 0;
        for (int i = 0; i < N; i++) {
            double d = 0;
            for (int k = 0; k < 3; k++)
                d += pow(f->ref[12 * (size_t)i + 4 * k + 3] - ctr[k], 2);
            rmax = fmax(rmax, sqrt(d));
        }
        if (o->bd_factor > 0 && rmax > 0)
            sc = 1.0 / rmax;
        near = f->bounds ? f->near_factor * bmin * sc : 0.05 * sc * (rmax > 0 ? rmax : 1);
        far = INFINITY;
        snprintf(s->norm_desc, sizeof s->norm_desc,
                 "centred on %s (%.4g %.4g %.4g), %s, scaled by %.4g (the farthest camera at radius 1)",
                 o->recenter ? (axes ? "the point nearest the optical axes" : "the cameras' centroid") : "nothing",
                 ctr[0], ctr[1], ctr[2], o->recenter && have_up ? "the cameras' mean up as +z" : "axes kept", sc);
        snprintf(s->bounds_from, sizeof s->bounds_from, "%s; far: unbounded",
                 f->bounds ? f->bounds_from : "near 5% of the camera radius (no depth bounds)");
        bounds_from = s->bounds_from;
        for (int k = 0; k < 3; k++)
            s->box_min[k] = -2.0f;
        s->box_size = 4.0f;
        snprintf(s->box_from, sizeof s->box_from, "%s", "contracted space");
    } else if (f->blender && s->kind == NC_KIND_OBJECT) {
        near = f->bounds ? bmin : 2.0;
        far = f->bounds ? bmax : 6.0;
        bounds_from = f->bounds ? f->bounds_from : "the Blender format";
        for (int k = 0; k < 3; k++)
            s->box_min[k] = -1.5f; /* the NeRF-synthetic scenes' object box (instant-ngp's aabb for them) */
        s->box_size = 3.0f;
        snprintf(s->box_from, sizeof s->box_from, "%s", "the Blender format");
    } else {
        /* forward-facing, or an object outside the Blender format: bounds from
         * the cameras where the file has none (near = half the nearest camera's
         * distance to the axes' point, far = 1.5x the farthest's) */
        double lo = bmin, hi = bmax;
        if (!f->bounds) {
            double foc[3];
            camera_bounds(f->ref, N, &lo, &hi, foc);
        }
        int llff = s->kind == NC_KIND_FORWARD || f->depth_bounds; /* the LLFF reference's normalisation */
        if (llff && o->bd_factor > 0)
            sc = 1.0 / (lo * o->bd_factor);
        if (llff && o->recenter) { /* poses = inverse(average pose) @ poses */
            double z[3] = {0}, y0[3] = {0}, x[3], y[3];
            for (int i = 0; i < N; i++)
                for (int k = 0; k < 3; k++) {
                    ctr[k] += f->ref[12 * (size_t)i + 4 * k + 3] / N;
                    z[k] += f->ref[12 * (size_t)i + 4 * k + 2];
                    y0[k] += f->ref[12 * (size_t)i + 4 * k + 1];
                }
            nc_normalize3(z);
            nc_cross3(y0, z, x);
            nc_normalize3(x);
            nc_cross3(z, x, y);
            nc_normalize3(y);
            for (int k = 0; k < 3; k++)
                R[0][k] = x[k], R[1][k] = y[k], R[2][k] = z[k];
        }
        if (llff)
            snprintf(s->norm_desc, sizeof s->norm_desc,
                     "centred on the mean camera (%.4g %.4g %.4g), scaled by %.4g (1 / (%.2g x nearest depth)), axes "
                     "of the average pose", ctr[0], ctr[1], ctr[2], sc, o->bd_factor);
        near = f->bounds ? f->near_factor * bmin * sc : lo * sc;
        far = hi * sc;
    }
    for (int k = 0; k < 3; k++)
        s->norm_center[k] = ctr[k];
    s->norm_scale = s->norm_desc[0] ? sc : 0;
    for (int v = 0; v < s->n_views; v++) {
        const double *m = f->view + 12 * (size_t)v;
        float *cm = s->cams + (size_t)v * NC_CAM_FLOATS + 4;
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 4; c++) {
                double a = 0;
                for (int k = 0; k < 3; k++)
                    a += R[r][k] * (c < 3 ? m[4 * k + c] : sc * (m[4 * k + 3] - ctr[k]));
                cm[4 * r + c] = (float)a;
            }
    }
    s->near = (float)near;
    s->far = (float)far;
    if (bounds_from != s->bounds_from)
        snprintf(s->bounds_from, sizeof s->bounds_from, "%s", bounds_from);
    if (s->kind != NC_KIND_UNBOUNDED && !(f->blender && s->kind == NC_KIND_OBJECT)) {
        float fc[3], cn, cf;
        nc_scene_bounds_from_cameras(s->cams, s->n_views, &cn, &cf, fc);
        if (f->depth_bounds || s->kind == NC_KIND_FORWARD) { /* the LLFF box: far around the cameras' focus */
            for (int k = 0; k < 3; k++)
                s->box_min[k] = fc[k] - s->far;
            s->box_size = 2.0f * s->far;
            snprintf(s->box_from, sizeof s->box_from, "%s", "the cameras and bounds");
        } else { /* a cube of half-size near around the point the cameras look at */
            for (int k = 0; k < 3; k++)
                s->box_min[k] = fc[k] - cn;
            s->box_size = 2.0f * cn;
            snprintf(s->box_from, sizeof s->box_from, "%s", "the camera positions");
        }
    }
    if (!(s->near > 0 && s->far > s->near))
        return nc_set_error(NC_ERR_PARSE, "%s: unusable scene bounds near %g far %g", f->src, (double)s->near,
                            (double)s->far);
    return NC_OK;
}
