/* Grids sized by the scene (grid.h). */
#include "grid.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

double nc_pixel_footprint(const float *cams, int n_views, const float lo[3], float size, double *dist)
{
    double dmin = INFINITY;
    for (int v = 0; v < n_views; v++) {
        const float *cm = cams + (size_t)v * NC_CAM_FLOATS;
        double d2 = 0;
        for (int k = 0; k < 3; k++) {
            double e = cm[7 + 4 * k] - (lo[k] + 0.5 * size); /* the centre is column 3 of the 3x4 pose */
            d2 += e * e;
        }
        dmin = fmin(dmin, sqrt(d2) - 0.5 * size);
    }
    if (!(dmin > 0.05 * size))
        dmin = 0.05 * size;
    if (dist)
        *dist = dmin;
    return dmin / cams[0];
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

double nc_median_camera_distance(const float *cams, int n_views)
{
    double *d = malloc(sizeof(double) * (size_t)n_views), med = 1.0;
    if (!d || n_views < 1) {
        free(d);
        return med;
    }
    for (int v = 0; v < n_views; v++) {
        const float *cm = cams + (size_t)v * NC_CAM_FLOATS;
        d[v] = sqrt((double)cm[7] * cm[7] + (double)cm[11] * cm[11] + (double)cm[15] * cm[15]);
    }
    qsort(d, (size_t)n_views, sizeof(double), cmp_double);
    med = d[n_views / 2] > 0.05 ? d[n_views / 2] : 0.05;
    free(d);
    return med;
}

void nc_size_grids(nc_nerf_config *c, const nc_scene *s, char *why, size_t why_len)
{
    why[0] = 0;
    if (c->pos_enc != NC_POS_HASH || (c->hash_max_res > 0 && c->hash_log2_size > 0 && c->occ_res >= 0))
        return;
    double cells; /* the finest level's resolution over the hash box */
    char from[200];
    if (s->kind == NC_KIND_FORWARD && c->ndc_near > 0) {
        int px = s->w > s->h ? s->w : s->h;
        cells = 2.0 * px;
        snprintf(from, sizeof from, "two cells per pixel of the %dx%d views across the NDC cube", s->w, s->h);
    } else if (s->kind == NC_KIND_UNBOUNDED) {
        /* the inner region [-1, 1]^3 is a quarter of contracted space's
         * width; the cameras stand inside it, at about their median
         * distance from what they look at */
        double med = nc_median_camera_distance(s->cams, s->n_views);
        double foot = med / s->cams[0];
        cells = 2.0 * 4.0 / foot;
        snprintf(from, sizeof from, "two cells per pixel at the cameras' median distance %.3g from the centre "
                 "(%.3g wide), over contracted space [-2, 2]^3", med, foot);
    } else {
        const float *lo = c->box_size > 0 ? c->box_min : s->box_min;
        float size = c->box_size > 0 ? c->box_size : s->box_size;
        double dist, foot = nc_pixel_footprint(s->cams, s->n_views, lo, size, &dist);
        cells = 2.0 * size / foot;
        snprintf(from, sizeof from, "two cells per pixel seen from the nearest camera, %.3g from the box's content "
                 "(%.3g wide), over the box of %.3g", dist, foot, (double)size);
    }
    /* What the scene asks for, up to what a minutes-long run can fill: on
     * this project's 2-core CPU, grids above 512 / 2^16 / 64^3 trained
     * worse in 10 minutes on both captures that asked for more (objects at
     * 200x200: 658 / 2^18 / 82^3, 0.7 dB; the 360 garden at 5 minutes:
     * 3158 / 2^16 / 128^3 23.34 dB, 3158 / 2^16 / 64^3 24.72, 512 / 2^16 /
     * 64^3 25.25), while the 100x100 objects' smaller grids
     * (329 / 2^16 / 41^3) trained better than the fixed 512 / 2^16 / 64^3
     * (README, Measured).  An explicit value is taken as it is. */
    const int max_res = 512, max_log2 = 16, max_occ = 64;
    int res = (int)lround(cells);
    res = res < 64 ? 64 : res > 4096 ? 4096 : res;
    int n = 0;
    size_t off = 0;
    if (c->hash_max_res <= 0) {
        int want = res < c->hash_base_res ? c->hash_base_res : res;
        c->hash_max_res = want > max_res ? max_res : want;
        char cap[96] = "";
        if (want > max_res)
            snprintf(cap, sizeof cap, ": %d, capped at %d, the most a minutes-long run filled", want, max_res);
        off += (size_t)snprintf(why + off, why_len - off, "hash grid: finest level %d (%s%s)", c->hash_max_res, from, cap);
        n++;
    }
    if (c->hash_log2_size <= 0 && off < why_len) {
        double want = (double)c->hash_max_res * c->hash_max_res / 2.0;
        int l = (int)ceil(log2(want));
        c->hash_log2_size = l < 14 ? 14 : l > max_log2 ? max_log2 : l;
        off += (size_t)snprintf(why + off, why_len - off, "%stable 2^%d slots a level (a surface crosses about "
                                "%d^2 / 2 of the finest cells%s)", n++ ? "; " : "hash grid: ", c->hash_log2_size,
                                c->hash_max_res, l > max_log2 ? "; at most 2^16" : "");
    }
    if (c->occ_res < 0 && off < why_len) {
        int g = (int)lround(c->hash_max_res / 8.0);
        c->occ_res = g < 16 ? 16 : g > max_occ ? max_occ : g;
        snprintf(why + off, why_len - off, "%soccupancy grid %d^3 (an eighth of the finest level)",
                 n++ ? "; " : "", c->occ_res);
    }
}
