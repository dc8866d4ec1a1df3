/* Geometry out of a trained scene (export.h). */
#include "export.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "grid.h"
#include "isosurface.h"

#define EXPORT_MAX_RES 512

/* the region the model holds, in its own space */
static void model_region(const nc_nerf_config *c, float lo[3], float *size, const char **what)
{
    if (c->ndc_near > 0 || c->contract) { /* the NDC cube, or contraction's identity region */
        lo[0] = lo[1] = lo[2] = -1.0f;
        *size = 2.0f;
        *what = c->ndc_near > 0 ? "the NDC cube [-1, 1]^3 (mapped back to the world)"
                                : "the inner region [-1, 1]^3 (outside it the scene is contracted)";
    } else {
        memcpy(lo, c->box_min, sizeof(float) * 3);
        *size = c->box_size;
        *what = "the scene box";
    }
}

/* NDC (backend.h, 3; sx = 2 fx / w, sy = 2 fy / h of the first camera) back
 * to the world: oz = 2 n / (Z - 1), ox = -X oz / sx, oy = -Y oz / sy */
static void ndc_to_world(const nc_nerf_config *c, const float *cam, int w, int h, float *p)
{
    double sx = 2.0 * cam[0] / w, sy = 2.0 * cam[1] / h, Z = p[2] < 0.999 ? p[2] : 0.999;
    double oz = 2.0 * c->ndc_near / (Z - 1.0);
    p[0] = (float)(-p[0] * oz / sx);
    p[1] = (float)(-p[1] * oz / sy);
    p[2] = (float)oz;
}

/* area-weighted vertex normals from the (counter-clockwise) triangles */
static int vertex_normals(nc_mesh *m)
{
    m->normal = calloc(3 * (size_t)(m->n_verts ? m->n_verts : 1), sizeof(float));
    if (!m->normal)
        return -1;
    for (int t = 0; t < m->n_tris; t++) {
        const int *v = m->tris + 3 * (size_t)t;
        const float *a = m->xyz + 3 * (size_t)v[0], *b = m->xyz + 3 * (size_t)v[1], *c = m->xyz + 3 * (size_t)v[2];
        float e1[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, e2[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
        float nn[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
        for (int j = 0; j < 3; j++)
            for (int k = 0; k < 3; k++)
                m->normal[3 * (size_t)v[j] + k] += nn[k];
    }
    for (int i = 0; i < m->n_verts; i++) {
        float *q = m->normal + 3 * (size_t)i, l = sqrtf(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]);
        for (int k = 0; k < 3; k++)
            q[k] = l > 0 ? q[k] / l : (k == 2 ? 1.0f : 0.0f);
    }
    return 0;
}

static unsigned char to_u8(float v)
{
    v = v < 0 ? 0 : v > 1 ? 1 : v;
    return (unsigned char)lrintf(v * 255.0f);
}

/* a point of the model's space in the occupancy grid (contracted models:
 * the grid is over contracted space; the point is contracted first) */
static int occupied(const nc_nerf_config *c, const int32_t *occ, const float *p)
{
    float x[3] = {p[0], p[1], p[2]};
    if (c->contract) {
        double r = 0;
        for (int k = 0; k < 3; k++)
            r = c->contract == 2 ? r + (double)x[k] * x[k] : fmax(r, fabs(x[k]));
        r = c->contract == 2 ? sqrt(r) : r;
        if (r > 1)
            for (int k = 0; k < 3; k++)
                x[k] = (float)((2 - 1 / r) * x[k] / r);
    }
    int G = c->occ_res, q[3];
    for (int k = 0; k < 3; k++) {
        int v = (int)floor((x[k] - c->box_min[k]) / c->box_size * G);
        if (v < 0 || v >= G)
            return 0;
        q[k] = v;
    }
    return occ[((size_t)q[2] * G + q[1]) * G + q[0]] != 0;
}

static int cmp_float(const void *a, const void *b)
{
    float x = *(const float *)a, y = *(const float *)b;
    return x < y ? -1 : x > y;
}

/* The ids (y w + x) of every stride-th pixel in x and in y of a w x h view,
 * [*count]; NULL when out of memory. */
static uint32_t *grid_pixels(int w, int h, int stride, size_t *count)
{
    size_t nx = (size_t)(w + stride - 1) / stride, ny = (size_t)(h + stride - 1) / stride, i = 0;
    uint32_t *pix = malloc(4 * (nx * ny > 0 ? nx * ny : 1));
    for (int y = 0; pix && y < h; y += stride)
        for (int x = 0; x < w; x += stride)
            pix[i++] = (uint32_t)y * (uint32_t)w + (uint32_t)x;
    *count = pix ? i : 0;
    return pix;
}

/* The density the model gives its surfaces: the median of the density at
 * the points where the expected depth of training pixels lands (opacity
 * >= 0.5; up to 16 views spread over the set, about 4096 pixels each). */
static nc_status surface_density(nc_nerf *n, const float *cams, int n_views, int w, int h, float *thr, long *used)
{
    int views = n_views < 16 ? n_views : 16, stride = (int)ceil(sqrt((double)w * h / 4096.0));
    size_t np = 0;
    uint32_t *pix = grid_pixels(w, h, stride, &np);
    float *rgb = malloc(12 * np), *acc = malloc(4 * np), *xyz = malloc(12 * np);
    float *pts = malloc(12 * np * (size_t)views), *sig = malloc(4 * np * (size_t)views);
    nc_status s = pix && rgb && acc && xyz && pts && sig ? NC_OK : nc_set_error(NC_ERR_NOMEM, "export: out of memory");
    long m = 0;
    for (int k = 0; s == NC_OK && k < views; k++) {
        int v = (int)((long)k * n_views / views);
        s = nc_nerf_render_pixels(n, cams + (size_t)v * NC_CAM_FLOATS, w, h, pix, np, rgb, NULL, acc, xyz);
        for (size_t p = 0; s == NC_OK && p < np; p++)
            if (acc[p] >= 0.5f && isfinite(xyz[3 * p]) && isfinite(xyz[3 * p + 1]) && isfinite(xyz[3 * p + 2]))
                memcpy(pts + 3 * m++, xyz + 3 * p, 12);
    }
    if (s == NC_OK && m < 16)
        s = nc_set_error(NC_ERR_INVALID, "export: only %ld training pixels are opaque (>= 0.5): no surface to find "
                         "(is the run trained?); give --threshold", m);
    if (s == NC_OK)
        s = nc_nerf_query(n, pts, NULL, m, sig, NULL);
    if (s == NC_OK) {
        qsort(sig, (size_t)m, sizeof(float), cmp_float);
        *thr = sig[m / 2];
        *used = m;
        if (!(*thr > 0))
            s = nc_set_error(NC_ERR_INVALID, "export: the density where the views' depth lands is %g; give "
                             "--threshold", (double)*thr);
    }
    free(pix);
    free(rgb);
    free(acc);
    free(xyz);
    free(pts);
    free(sig);
    return s;
}

nc_status nc_export_mesh(nc_nerf *n, const float *cams, int n_views, int w, int h, const nc_export_opts *o,
                         nc_mesh *out, char *why, size_t why_len)
{
    memset(out, 0, sizeof *out);
    const nc_nerf_config *c = &n->cfg;
    float lo[3], size;
    const char *region;
    model_region(c, lo, &size, &region);
    /* the resolution: a cell about the size of a pixel seen from the
     * nearest camera (its distance to the region's nearest point), or the
     * image's pixels across the NDC cube */
    int res = o->res;
    char res_why[160];
    if (res <= 0) {
        double foot;
        if (c->ndc_near > 0) {
            foot = size / (w > h ? w : h);
            snprintf(res_why, sizeof res_why, "one cell per pixel of the %dx%d views", w, h);
        } else if (c->contract) { /* cameras inside the region: at their median distance from the centre */
            double med = nc_median_camera_distance(cams, n_views);
            foot = med / cams[0];
            snprintf(res_why, sizeof res_why, "a pixel at the cameras' median distance from the centre, %.3g, is "
                     "%.3g wide", med, foot);
        } else {
            double dmin;
            foot = nc_pixel_footprint(cams, n_views, lo, size, &dmin);
            snprintf(res_why, sizeof res_why, "a pixel seen from the nearest camera, %.3g away, is %.3g wide", dmin,
                     foot);
        }
        res = (int)ceil(size / foot);
        if (res < 32)
            res = 32;
        if (res > EXPORT_MAX_RES)
            res = EXPORT_MAX_RES;
    } else
        snprintf(res_why, sizeof res_why, "given");
    if (res < 4 || res > 2048)
        return nc_set_error(NC_ERR_INVALID, "export: --resolution must be 4..2048 (got %d)", res);
    double cell = size / res;
    float thr = o->threshold;
    char thr_why[160] = "given";
    if (!(thr > 0)) {
        long used = 0;
        NC_CHECK(surface_density(n, cams, n_views, w, h, &thr, &used));
        snprintf(thr_why, sizeof thr_why, "the median density where %ld rendered training pixels' depth lands", used);
    }
    /* the density at the cell centres (4 bytes a cell, what the surface
     * extraction reads), queried a slab of z-planes at a time (at most 2^20
     * cells); empty occupancy cells skipped */
    size_t N = (size_t)res * res * res, plane = (size_t)res * res;
    size_t slab = plane * (size_t)((1u << 20) / plane > 0 ? (1u << 20) / plane : 1);
    float *f = calloc(N, sizeof(float)), *pts = malloc(12 * slab), *sig = malloc(4 * slab);
    size_t *where = malloc(sizeof(size_t) * slab);
    int32_t *occ = c->occ_res > 0 ? malloc(4 * (size_t)c->occ_res * c->occ_res * c->occ_res) : NULL;
    nc_status s = f && pts && sig && where && (occ || c->occ_res <= 0)
                      ? NC_OK
                      : nc_set_error(NC_ERR_NOMEM, "export: out of memory for a %d^3 grid", res);
    if (s == NC_OK && occ)
        s = nc_nerf_occupancy(n, occ);
    size_t m = 0; /* cells probed */
    for (size_t q0 = 0; s == NC_OK && q0 < N; q0 += slab) {
        size_t k = 0, q1 = q0 + slab < N ? q0 + slab : N;
        for (size_t q = q0; q < q1; q++) {
            size_t ix = q % res, iy = q / res % res, iz = q / plane;
            float p[3] = {(float)(lo[0] + (ix + 0.5) * cell), (float)(lo[1] + (iy + 0.5) * cell),
                          (float)(lo[2] + (iz + 0.5) * cell)};
            if (occ && !occupied(c, occ, p))
                continue;
            memcpy(pts + 3 * k, p, 12);
            where[k++] = q;
        }
        if (k)
            s = nc_nerf_query(n, pts, NULL, (long)k, sig, NULL);
        for (size_t i = 0; s == NC_OK && i < k; i++)
            f[where[i]] = isfinite(sig[i]) ? sig[i] : 0.0f;
        m += k;
    }
    free(where);
    free(sig);
    free(occ);
    free(pts);
    nc_iso_mesh iso = {0};
    int dims[3] = {res, res, res};
    if (s == NC_OK)
        s = nc_isosurface(f, dims, thr, 0.0f, &iso);
    free(f);
    if (s == NC_OK && iso.n_tris == 0) {
        s = nc_set_error(NC_ERR_INVALID, "export: no surface at density %g in %s (%zu of %zu cells probed); try "
                         "a lower --threshold", (double)thr, region, m, N);
    }
    if (s != NC_OK) {
        free(iso.xyz);
        free(iso.tris);
        return s;
    }
    out->n_verts = iso.n_verts;
    out->n_tris = iso.n_tris;
    out->xyz = iso.xyz;
    out->tris = iso.tris;
    for (int i = 0; i < out->n_verts; i++)
        for (int k = 0; k < 3; k++) /* index units (sample i at i) to the model's space */
            out->xyz[3 * (size_t)i + k] = (float)(lo[k] + (out->xyz[3 * (size_t)i + k] + 0.5) * cell);
    /* the model-space positions kept for the colour queries */
    float *mp = malloc(12 * (size_t)(out->n_verts ? out->n_verts : 1));
    if (!mp) {
        nc_mesh_free(out);
        return nc_set_error(NC_ERR_NOMEM, "export: out of memory");
    }
    memcpy(mp, out->xyz, 12 * (size_t)out->n_verts);
    if (c->ndc_near > 0)
        for (int i = 0; i < out->n_verts; i++)
            ndc_to_world(c, cams, w, h, out->xyz + 3 * (size_t)i);
    if (vertex_normals(out) != 0)
        s = nc_set_error(NC_ERR_NOMEM, "export: out of memory");
    if (s == NC_OK && o->colors) {
        /* the colour a ray sees arriving along the normal: 8 samples half a
         * cell apart from two steps outside the vertex inwards, composited
         * (the colour network at the threshold's density alone is what the
         * renders weigh least); NDC models: the vertex's own colour (their
         * space is not the normals') */
        int K = c->ndc_near > 0 ? 1 : 8;
        size_t nv = (size_t)out->n_verts, nq = nv * (size_t)K;
        float *pts = malloc(12 * nq), *dir = malloc(12 * nq), *rgb = malloc(12 * nq), *sg = malloc(4 * nq);
        out->rgb = malloc(3 * nv);
        s = pts && dir && rgb && sg && out->rgb ? NC_OK : nc_set_error(NC_ERR_NOMEM, "export: out of memory");
        double hstep = 0.5 * cell;
        for (size_t i = 0; s == NC_OK && i < nv; i++)
            for (int k = 0; k < K; k++)
                for (int a = 0; a < 3; a++) {
                    size_t q = (i * (size_t)K + (size_t)k) * 3 + (size_t)a;
                    double off = K > 1 ? (2 - k) * hstep : 0;
                    pts[q] = (float)(mp[3 * i + (size_t)a] + off * out->normal[3 * i + (size_t)a]);
                    dir[q] = -out->normal[3 * i + (size_t)a];
                }
        if (s == NC_OK)
            s = nc_nerf_query(n, pts, dir, (long)nq, sg, rgb);
        for (size_t i = 0; s == NC_OK && i < nv; i++) {
            double T = 1, C[3] = {0, 0, 0};
            for (int k = 0; k < K; k++) {
                size_t q = i * (size_t)K + (size_t)k;
                double al = 1 - exp(-(isfinite(sg[q]) && sg[q] > 0 ? sg[q] : 0) * hstep);
                for (int a = 0; a < 3; a++)
                    C[a] += T * al * rgb[3 * q + (size_t)a];
                T *= 1 - al;
            }
            for (int a = 0; a < 3; a++) /* normalised by the opacity met; none: the vertex's colour */
                out->rgb[3 * i + (size_t)a] = to_u8(1 - T > 1e-4 ? (float)(C[a] / (1 - T))
                                                              : rgb[3 * (i * (size_t)K + (size_t)(K > 1 ? 2 : 0)) + (size_t)a]);
        }
        free(pts);
        free(dir);
        free(rgb);
        free(sg);
    }
    free(mp);
    if (s != NC_OK) {
        nc_mesh_free(out);
        return s;
    }
    if (why)
        snprintf(why, why_len, "grid %d^3 over %s (%s), %zu of %zu cells probed (the rest empty in the occupancy "
                 "grid); surface at density %g (%s)", res, region, res_why, m, N, (double)thr,
                 thr_why);
    return NC_OK;
}

nc_status nc_export_points(nc_nerf *n, const float *cams, int n_views, int w, int h, int stride, float min_acc,
                           nc_mesh *out)
{
    memset(out, 0, sizeof *out);
    const nc_nerf_config *c = &n->cfg;
    size_t np = 0, cap = 0;
    uint32_t *pix = grid_pixels(w, h, stride < 1 ? 1 : stride, &np);
    float *rgb = malloc(12 * np), *acc = malloc(4 * np), *xyz = malloc(12 * np);
    nc_status s = pix && rgb && acc && xyz ? NC_OK : nc_set_error(NC_ERR_NOMEM, "export: out of memory");
    for (int v = 0; s == NC_OK && v < n_views; v++) {
        const float *cm = cams + (size_t)v * NC_CAM_FLOATS;
        if ((s = nc_nerf_render_pixels(n, cm, w, h, pix, np, rgb, NULL, acc, xyz)) != NC_OK)
            break;
        for (size_t p = 0; s == NC_OK && p < np; p++) {
            if (!(acc[p] >= min_acc) || !isfinite(xyz[3 * p]) || !isfinite(xyz[3 * p + 1]) ||
                !isfinite(xyz[3 * p + 2]))
                continue;
            if ((size_t)out->n_verts == cap) {
                cap = cap ? 2 * cap : 65536;
                float *nx = realloc(out->xyz, 12 * cap);
                if (nx)
                    out->xyz = nx;
                unsigned char *nr = realloc(out->rgb, 3 * cap);
                if (nr)
                    out->rgb = nr;
                if (!nx || !nr || cap > (1u << 27)) {
                    s = nc_set_error(NC_ERR_NOMEM, "export: too many points (%zu); raise --stride", cap);
                    break;
                }
            }
            float *q = out->xyz + 3 * (size_t)out->n_verts;
            memcpy(q, xyz + 3 * p, 12);
            if (c->ndc_near > 0)
                ndc_to_world(c, cams, w, h, q);
            for (int k = 0; k < 3; k++)
                out->rgb[3 * (size_t)out->n_verts + k] = to_u8(rgb[3 * p + k]);
            out->n_verts++;
        }
    }
    free(pix);
    free(rgb);
    free(acc);
    free(xyz);
    if (s == NC_OK && out->n_verts == 0)
        s = nc_set_error(NC_ERR_INVALID, "export: no pixel of the %d views reaches opacity %g", n_views,
                         (double)min_acc);
    if (s != NC_OK)
        nc_mesh_free(out);
    return s;
}
