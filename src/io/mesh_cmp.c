/* A reconstructed surface against the true one (include/nerfcl/mesh.h):
 * points sampled on both, nearest-neighbour distances through a k-d tree,
 * Chamfer distance and F-score. */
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

/* A k-d tree over the points: idx reordered so that each node's range
 * [lo, hi) splits at mid = (lo + hi) / 2 on the axis of its widest extent,
 * [lo, mid) at or below the node's split and [mid, hi) at or above (a
 * median selection; the split is kept per node because the children's own
 * selections then move idx[mid]); the nodes are numbered as a heap (root 1).
 * A query costs about log n whatever its distance to the points (a uniform
 * grid with surface-sized cells cost the cube of that distance in cells:
 * minutes for a mesh with floaters). */
enum { KD_LEAF = 8 };
typedef struct {
    const float *p;
    int n;
    int *idx;
    unsigned char *axis; /* per node */
    float *split;        /* per node */
} kd_tree;

static float kd_key(const kd_tree *t, int i, int ax) { return t->p[3 * (size_t)t->idx[i] + ax]; }

static void kd_swap(int *a, int *b)
{
    int v = *a;
    *a = *b;
    *b = v;
}

/* idx[lo, hi) reordered so that idx[k] holds the k-th smallest key on ax,
 * with no larger key before it and no smaller one after (Hoare's select) */
static void kd_select(kd_tree *t, int lo, int hi, int k, int ax)
{
    hi--;
    while (lo < hi) {
        int m = lo + (hi - lo) / 2; /* median of three as the pivot */
        if (kd_key(t, m, ax) < kd_key(t, lo, ax))
            kd_swap(&t->idx[m], &t->idx[lo]);
        if (kd_key(t, hi, ax) < kd_key(t, lo, ax))
            kd_swap(&t->idx[hi], &t->idx[lo]);
        if (kd_key(t, hi, ax) < kd_key(t, m, ax))
            kd_swap(&t->idx[hi], &t->idx[m]);
        float pv = kd_key(t, m, ax);
        int i = lo, j = hi;
        while (i <= j) {
            while (kd_key(t, i, ax) < pv)
                i++;
            while (kd_key(t, j, ax) > pv)
                j--;
            if (i <= j) {
                kd_swap(&t->idx[i], &t->idx[j]);
                i++;
                j--;
            }
        }
        if (k <= j)
            hi = j;
        else if (k >= i)
            lo = i;
        else
            return;
    }
}

static void kd_split(kd_tree *t, int lo, int hi, size_t node)
{
    if (hi - lo <= KD_LEAF)
        return;
    float mn[3], mx[3];
    for (int k = 0; k < 3; k++)
        mn[k] = mx[k] = kd_key(t, lo, k);
    for (int i = lo + 1; i < hi; i++)
        for (int k = 0; k < 3; k++) {
            float v = kd_key(t, i, k);
            mn[k] = v < mn[k] ? v : mn[k];
            mx[k] = v > mx[k] ? v : mx[k];
        }
    int ax = 0;
    for (int k = 1; k < 3; k++)
        if (mx[k] - mn[k] > mx[ax] - mn[ax])
            ax = k;
    int mid = lo + (hi - lo) / 2;
    kd_select(t, lo, hi, mid, ax);
    t->axis[node] = (unsigned char)ax;
    t->split[node] = kd_key(t, mid, ax);
    kd_split(t, lo, mid, 2 * node);
    kd_split(t, mid, hi, 2 * node + 1);
}

static int kd_build(kd_tree *t, const float *p, int n)
{
    memset(t, 0, sizeof *t);
    t->p = p;
    t->n = n;
    size_t nodes = 2;
    while (nodes < 2 * ((size_t)n / KD_LEAF + 1))
        nodes *= 2;
    t->idx = malloc(sizeof(int) * (size_t)n);
    t->axis = calloc(2 * nodes, 1);
    t->split = calloc(2 * nodes, sizeof(float));
    if (!t->idx || !t->axis || !t->split)
        return -1;
    for (int i = 0; i < n; i++)
        t->idx[i] = i;
    kd_split(t, 0, n, 1);
    return 0;
}

static void kd_search(const kd_tree *t, const double *x, int lo, int hi, size_t node, double *best)
{
    if (hi - lo <= KD_LEAF) {
        for (int i = lo; i < hi; i++) {
            const float *q = t->p + 3 * (size_t)t->idx[i];
            double d = 0;
            for (int k = 0; k < 3; k++)
                d += (x[k] - q[k]) * (x[k] - q[k]);
            *best = d < *best ? d : *best;
        }
        return;
    }
    int ax = t->axis[node], mid = lo + (hi - lo) / 2;
    double diff = x[ax] - t->split[node];
    if (diff < 0) {
        kd_search(t, x, lo, mid, 2 * node, best);
        if (diff * diff < *best)
            kd_search(t, x, mid, hi, 2 * node + 1, best);
    } else {
        kd_search(t, x, mid, hi, 2 * node + 1, best);
        if (diff * diff < *best)
            kd_search(t, x, lo, mid, 2 * node, best);
    }
}

/* the distance from x to the nearest point */
static double kd_nearest(const kd_tree *t, const float *xf)
{
    double x[3] = {xf[0], xf[1], xf[2]}, best = INFINITY;
    kd_search(t, x, 0, t->n, 1, &best);
    return sqrt(best);
}

static void kd_free(kd_tree *t)
{
    free(t->idx);
    free(t->axis);
    free(t->split);
}

/* mean distance of a's points to b's and the fraction within tau */
static void one_way(const float *a, const kd_tree *gb, int n, double tau, double *mean, double *frac)
{
    double sum = 0;
    long in = 0;
    for (int i = 0; i < n; i++) {
        double d = kd_nearest(gb, a + 3 * (size_t)i);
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
    kd_tree ga, gb;
    if (s == NC_OK) {
        int ea = kd_build(&ga, pa, n), eb = kd_build(&gb, pb, n);
        if (ea || eb)
            s = nc_set_error(NC_ERR_NOMEM, "mesh: out of memory for the search trees");
        else {
            one_way(pa, &gb, n, tau, &out->accuracy, &out->precision);
            one_way(pb, &ga, n, tau, &out->completeness, &out->recall);
            out->chamfer = 0.5 * (out->accuracy + out->completeness);
            double pr = out->precision + out->recall;
            out->fscore = pr > 0 ? 2 * out->precision * out->recall / pr : 0;
        }
        kd_free(&ga);
        kd_free(&gb);
    }
    free(pa);
    free(pb);
    return s;
}
