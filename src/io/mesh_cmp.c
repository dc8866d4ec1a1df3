/* A reconstructed surface against the true one (include/nerfcl/mesh.h):
 * points sampled on both, nearest-neighbour distances through a uniform
 * grid of cells, Chamfer distance and F-score. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "nerfcl/mesh.h"
#include "nerfcl/rng.h"

static double tri_area(const nc_mesh *m, int t)
{
    const int *v = m->tris + 3 * (size_t)t;
    const float *a = m->xyz + 3 * (size_t)v[0], *b = m->xyz + 3 * (size_t)v[1], *c = m->xyz + 3 * (size_t)v[2];
    double e1[3], e2[3];
    for (int k = 0; k < 3; k++)
        e1[k] = (double)b[k] - a[k], e2[k] = (double)c[k] - a[k];
    double x = e1[1] * e2[2] - e1[2] * e2[1], y = e1[2] * e2[0] - e1[0] * e2[2], z = e1[0] * e2[1] - e1[1] * e2[0];
    return 0.5 * sqrt(x * x + y * y + z * z);
}

nc_status nc_mesh_sample(const nc_mesh *m, int n, uint64_t seed, float *xyz)
{
    if (m->n_verts < 1 || n < 1)
        return nc_set_error(NC_ERR_INVALID, "mesh: nothing to sample (%d vertices)", m->n_verts);
    if (m->n_tris < 1) { /* a point cloud: its points, drawn uniformly */
        for (int i = 0; i < n; i++) {
            int v = (int)(nc_rng_u32(seed, (uint32_t)i, 0, NC_RNG_MESH, 0) % (uint32_t)m->n_verts);
            memcpy(xyz + 3 * (size_t)i, m->xyz + 3 * (size_t)v, 12);
        }
        return NC_OK;
    }
    double *cdf = malloc(sizeof(double) * (size_t)m->n_tris);
    if (!cdf)
        return nc_set_error(NC_ERR_NOMEM, "mesh: out of memory for %d triangles", m->n_tris);
    double total = 0;
    for (int t = 0; t < m->n_tris; t++)
        cdf[t] = total += tri_area(m, t);
    if (!(total > 0)) {
        free(cdf);
        return nc_set_error(NC_ERR_INVALID, "mesh: every triangle has zero area");
    }
    for (int i = 0; i < n; i++) {
        double u = nc_rng_uniform(seed, (uint32_t)i, 0, NC_RNG_MESH, 0) * total;
        int lo = 0, hi = m->n_tris - 1; /* the first triangle whose running area exceeds u */
        while (lo < hi) {
            int mid = (lo + hi) / 2;
            if (cdf[mid] > u)
                hi = mid;
            else
                lo = mid + 1;
        }
        double r1 = sqrt((double)nc_rng_uniform(seed, (uint32_t)i, 1, NC_RNG_MESH, 0));
        double r2 = nc_rng_uniform(seed, (uint32_t)i, 2, NC_RNG_MESH, 0);
        const int *v = m->tris + 3 * (size_t)lo; /* uniform on the triangle: (1 - r1, r1 (1 - r2), r1 r2) */
        for (int k = 0; k < 3; k++)
            xyz[3 * (size_t)i + k] = (float)((1 - r1) * m->xyz[3 * (size_t)v[0] + k] +
                                             r1 * (1 - r2) * m->xyz[3 * (size_t)v[1] + k] +
                                             r1 * r2 * m->xyz[3 * (size_t)v[2] + k]);
    }
    free(cdf);
    return NC_OK;
}

/* points binned in a uniform grid (counting sort by cell) */
typedef struct {
    const float *p;
    int n, dims[3];
    double lo[3], h;
    int *start, *idx; /* cell c's points: idx[start[c] .. start[c + 1]) */
} nn_grid;

static long cell_of(const nn_grid *g, const double *x, int *c)
{
    for (int k = 0; k < 3; k++) {
        long v = (long)floor((x[k] - g->lo[k]) / g->h);
        c[k] = (int)(v < 0 ? 0 : v >= g->dims[k] ? g->dims[k] - 1 : v);
    }
    return ((long)c[2] * g->dims[1] + c[1]) * g->dims[0] + c[0];
}

static int grid_build(nn_grid *g, const float *p, int n)
{
    memset(g, 0, sizeof *g);
    g->p = p;
    g->n = n;
    double hi[3];
    for (int k = 0; k < 3; k++)
        g->lo[k] = hi[k] = p[k];
    for (int i = 0; i < n; i++)
        for (int k = 0; k < 3; k++) {
            double v = p[3 * (size_t)i + k];
            g->lo[k] = v < g->lo[k] ? v : g->lo[k];
            hi[k] = v > hi[k] ? v : hi[k];
        }
    double ext = 0;
    for (int k = 0; k < 3; k++)
        ext = hi[k] - g->lo[k] > ext ? hi[k] - g->lo[k] : ext;
    /* about 2 points a cell on a surface: cells of ext / sqrt(n / 2) */
    g->h = ext > 0 ? ext / sqrt(n / 2.0 + 1) : 1;
    long cells = 1;
    for (int k = 0; k < 3; k++) {
        g->dims[k] = (int)((hi[k] - g->lo[k]) / g->h) + 1;
        cells *= g->dims[k];
    }
    g->start = calloc((size_t)cells + 1, sizeof(int));
    g->idx = malloc(sizeof(int) * (size_t)n);
    int *cell = malloc(sizeof(int) * (size_t)n);
    if (!g->start || !g->idx || !cell) {
        free(cell);
        return -1;
    }
    for (int i = 0; i < n; i++) {
        double x[3] = {p[3 * (size_t)i], p[3 * (size_t)i + 1], p[3 * (size_t)i + 2]};
        int c[3];
        cell[i] = (int)cell_of(g, x, c);
        g->start[cell[i] + 1]++;
    }
    for (long c = 0; c < cells; c++)
        g->start[c + 1] += g->start[c];
    int *fill = malloc(sizeof(int) * (size_t)cells);
    if (!fill) {
        free(cell);
        return -1;
    }
    memcpy(fill, g->start, sizeof(int) * (size_t)cells);
    for (int i = 0; i < n; i++)
        g->idx[fill[cell[i]]++] = i;
    free(fill);
    free(cell);
    return 0;
}

/* the distance from x to the nearest point: shells of cells around x's
 * cell until the best distance is within the shell's reach */
static double grid_nearest(const nn_grid *g, const float *xf)
{
    double x[3] = {xf[0], xf[1], xf[2]}, best = INFINITY;
    int c[3];
    cell_of(g, x, c);
    int maxr = g->dims[0] + g->dims[1] + g->dims[2];
    for (int r = 0; r <= maxr; r++) {
        for (int dz = -r; dz <= r; dz++)
            for (int dy = -r; dy <= r; dy++)
                for (int dx = -r; dx <= r; dx++) {
                    if (abs(dx) != r && abs(dy) != r && abs(dz) != r)
                        continue; /* the shell only */
                    int q[3] = {c[0] + dx, c[1] + dy, c[2] + dz};
                    if (q[0] < 0 || q[1] < 0 || q[2] < 0 || q[0] >= g->dims[0] || q[1] >= g->dims[1] ||
                        q[2] >= g->dims[2])
                        continue;
                    long cc = ((long)q[2] * g->dims[1] + q[1]) * g->dims[0] + q[0];
                    for (int j = g->start[cc]; j < g->start[cc + 1]; j++) {
                        const float *p = g->p + 3 * (size_t)g->idx[j];
                        double d = 0;
                        for (int k = 0; k < 3; k++)
                            d += (x[k] - p[k]) * (x[k] - p[k]);
                        best = d < best ? d : best;
                    }
                }
        /* a point outside shells 0..r is more than r cells from x's cell,
         * so at least r h away (x may lie outside the grid: the clamped
         * cell only makes that bound smaller than true) */
        if (best < INFINITY && sqrt(best) <= r * g->h)
            break;
    }
    return sqrt(best);
}

static void grid_free(nn_grid *g)
{
    free(g->start);
    free(g->idx);
}

/* mean distance of a's points to b's and the fraction within tau */
static void one_way(const float *a, const nn_grid *gb, int n, double tau, double *mean, double *frac)
{
    double sum = 0;
    long in = 0;
    for (int i = 0; i < n; i++) {
        double d = grid_nearest(gb, a + 3 * (size_t)i);
        sum += d;
        in += d <= tau;
    }
    *mean = sum / n;
    *frac = (double)in / n;
}

nc_status nc_mesh_compare(const nc_mesh *a, const nc_mesh *b, int n, double tau, uint64_t seed, nc_mesh_cmp *out)
{
    memset(out, 0, sizeof *out);
    float *pa = malloc(12 * (size_t)n), *pb = malloc(12 * (size_t)n);
    nc_status s = pa && pb ? NC_OK : nc_set_error(NC_ERR_NOMEM, "mesh: out of memory for %d samples", n);
    if (s == NC_OK)
        s = nc_mesh_sample(a, n, seed, pa);
    if (s == NC_OK)
        s = nc_mesh_sample(b, n, seed + 1, pb);
    nn_grid ga, gb;
    if (s == NC_OK) {
        int ea = grid_build(&ga, pa, n), eb = grid_build(&gb, pb, n);
        if (ea || eb)
            s = nc_set_error(NC_ERR_NOMEM, "mesh: out of memory for the search grids");
        else {
            one_way(pa, &gb, n, tau, &out->accuracy, &out->precision);
            one_way(pb, &ga, n, tau, &out->completeness, &out->recall);
            out->chamfer = 0.5 * (out->accuracy + out->completeness);
            double pr = out->precision + out->recall;
            out->fscore = pr > 0 ? 2 * out->precision * out->recall / pr : 0;
        }
        grid_free(&ga);
        grid_free(&gb);
    }
    free(pa);
    free(pb);
    return s;
}
