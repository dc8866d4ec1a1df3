/* Ray marching by its properties, on OpenCL and on the reference backend:
 * every sample lies in the box and in an occupied cell, on the step lattice
 * near + (k + o) dt with delta = dt, in increasing order, at most
 * max_samples a ray; a ray that misses the box, or an empty grid, gets no
 * sample; a full grid gives every step inside the box, and the cap keeps
 * the first ones.  Checked from the outputs alone, in double. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "nerfcl/rng.h"


typedef struct {
    int R;
    float *o, *d, *nr, *fr;
    int32_t *occ;
} rays_t;

typedef struct {
    int32_t *count, *start, *visited;
    float *t, *delta;
    long total;
} march_out;

static march_out run_march(nc_backend *be, nc_march_params p, const rays_t *r)
{
    size_t R = (size_t)r->R, G3 = (size_t)p.G * p.G * p.G;
    march_out m = {calloc(R, 4), calloc(R, 4), calloc(R, 4), NULL, NULL, 0};
    nc_buf *bo = th_upload(be, r->o, 12 * R), *bd = th_upload(be, r->d, 12 * R), *bn = th_upload(be, r->nr, 4 * R);
    nc_buf *bf = th_upload(be, r->fr, 4 * R), *bocc = th_upload(be, r->occ, 4 * G3);
    nc_buf *bs = th_upload(be, NULL, 4 * R), *bc = th_upload(be, NULL, 4 * R), *bv = th_upload(be, NULL, 4 * R);
    size_t cap = R * (size_t)(p.max_samples > 0 ? p.max_samples : 1);
    nc_buf *bt = th_upload(be, NULL, 4 * cap), *bdl = th_upload(be, NULL, 4 * cap);
    nc_march_args a = {bo, bd, bn, bf, bocc, bs, bc, bv, bt, bdl};
    p.write = 0;
    CHECK(be->march(be, &p, &a) == NC_OK, "%s: march counts: %s", be->name, nc_last_error());
    th_download(bc, m.count, 4 * R);
    th_download(bv, m.visited, 4 * R);
    m.total = nc_pack_starts(m.count, r->R, m.start);
    be->buf_write(bs, 0, 4 * R, m.start);
    p.write = 1;
    CHECK(be->march(be, &p, &a) == NC_OK, "%s: march samples: %s", be->name, nc_last_error());
    m.t = malloc(4 * cap);
    m.delta = malloc(4 * cap);
    th_download(bt, m.t, 4 * cap);
    th_download(bdl, m.delta, 4 * cap);
    nc_buf *all[] = {bo, bd, bn, bf, bocc, bs, bc, bv, bt, bdl};
    for (int i = 0; i < 10; i++)
        nc_buf_release(all[i]);
    return m;
}

static void free_out(march_out *m)
{
    free(m->count); free(m->start); free(m->visited); free(m->t); free(m->delta);
}

/* the cells a point may be in: its own, and across any face within `tol` cells */
static int occupied_near(const nc_march_params *p, const int32_t *occ, const double *u, double tol)
{
    int lo[3], hi[3];
    for (int a = 0; a < 3; a++) {
        lo[a] = (int)floor(u[a] - tol);
        hi[a] = (int)floor(u[a] + tol);
        if (lo[a] < 0) lo[a] = 0;
        if (hi[a] > p->G - 1) hi[a] = p->G - 1;
    }
    for (int z = lo[2]; z <= hi[2]; z++)
        for (int y = lo[1]; y <= hi[1]; y++)
            for (int x = lo[0]; x <= hi[0]; x++)
                if (occ[x + p->G * (y + p->G * z)])
                    return 1;
    return 0;
}

/* the properties every output must have; returns the number of violations */
static int check_props(const char *what, const nc_march_params *p, const rays_t *r, const march_out *m)
{
    int bad = 0;
    double size = p->G / (double)p->cell_scale, tol = 1e-3;
    for (int i = 0; i < r->R; i++) {
        double off = p->jitter ? (double)nc_rng_uniform(p->seed, (uint32_t)i, 0, NC_RNG_MARCH, p->step) : 0.5;
        if (m->count[i] < 0 || m->count[i] > p->max_samples) {
            if (bad++ < 5)
                fprintf(stderr, "  %s: ray %d has %d samples (cap %d)\n", what, i, m->count[i], p->max_samples);
            continue;
        }
        for (int j = 0; j < m->count[i]; j++) {
            long s = m->start[i] + j;
            double t = m->t[s], k = (t - r->nr[i]) / p->dt - off, u[3];
            int in_box = 1;
            for (int a = 0; a < 3; a++) {
                double x = (double)r->o[3 * i + a] + t * r->d[3 * i + a];
                u[a] = (x - p->box_min[a]) * p->cell_scale;
                in_box &= x >= p->box_min[a] - 1e-5 * size && x <= p->box_min[a] + size * (1 + 1e-5);
            }
            const char *why = NULL;
            if (!(t >= r->nr[i] && t < r->fr[i] + 1e-5))
                why = "outside [near, far)";
            else if (fabs(k - floor(k + 0.5)) > 1e-3 || k < -1e-3)
                why = "off the step lattice near + (k + o) dt";
            else if (m->delta[s] != p->dt)
                why = "delta is not dt";
            else if (j > 0 && !(t > m->t[s - 1] + 0.5 * p->dt))
                why = "not after the previous sample by a step";
            else if (!in_box)
                why = "outside the box";
            else if (!occupied_near(p, r->occ, u, tol))
                why = "in an empty cell";
            if (why && bad++ < 5)
                fprintf(stderr, "  %s: ray %d sample %d at t = %.7g: %s\n", what, i, j, t, why);
        }
    }
    return bad;
}

/* mip-NeRF 360's g(t) and its inverse (backend.h, 4) */
static double g360(double t) { return t < 1 ? t / 2 : 1 - 1 / (2 * t); }
static double g360_inv(double g) { return g < 0.5 ? 2 * g : 1 / (2 * (1 - g)); }

/* contracted marching's properties: every sample on the candidate lattice
 * g(t) = g(near) + (k + o)/n (g(far) - g(near)), delta the next candidate's
 * t minus t (last_delta for the last), increasing, its contracted point in
 * an occupied cell of the [-2, 2]^3 grid */
static int check_props_contracted(const char *what, const nc_march_params *p, const rays_t *r, const march_out *m)
{
    int bad = 0;
    for (int i = 0; i < r->R; i++) {
        double off = p->jitter ? (double)nc_rng_uniform(p->seed, (uint32_t)i, 0, NC_RNG_MARCH, p->step) : 0.5;
        double gn = g360(r->nr[i]), gf = g360(r->fr[i]);
        if (m->count[i] < 0 || m->count[i] > p->max_samples || m->count[i] > p->n_cand) {
            if (bad++ < 5)
                fprintf(stderr, "  %s: ray %d has %d samples\n", what, i, m->count[i]);
            continue;
        }
        for (int j = 0; j < m->count[i]; j++) {
            long s = m->start[i] + j;
            double t = m->t[s], k = (g360(t) - gn) / (gf - gn) * p->n_cand - off, x[3], rho = 0, u[3];
            long kk = lround(k);
            double next = kk + 1 < p->n_cand ? g360_inv(gn + (kk + 1 + off) / p->n_cand * (gf - gn)) - t : p->last_delta;
            for (int a = 0; a < 3; a++) {
                x[a] = (double)r->o[3 * i + a] + t * r->d[3 * i + a];
                rho = p->contract == 2 ? rho + x[a] * x[a] : fmax(rho, fabs(x[a]));
            }
            rho = p->contract == 2 ? sqrt(rho) : rho;
            for (int a = 0; a < 3; a++) /* contract(x) by its definition */
                u[a] = ((rho <= 1 ? x[a] : (2 - 1 / rho) * x[a] / rho) + 2.0) * p->cell_scale;
            const char *why = NULL;
            if (!(t >= r->nr[i] && t < r->fr[i]))
                why = "outside [near, far)";
            else if (fabs(k - kk) > 1e-3 || kk < 0 || kk >= p->n_cand)
                why = "off the candidate lattice";
            else if (!(fabs(m->delta[s] - next) <= 1e-4 * next + 1e-6))
                why = "delta is not the next candidate's t - t";
            else if (j > 0 && !(t > m->t[s - 1]))
                why = "not after the previous sample";
            else if (!occupied_near(p, r->occ, u, 1e-3))
                why = "its contracted point is in an empty cell";
            if (why && bad++ < 5)
                fprintf(stderr, "  %s: ray %d sample %d at t = %.7g: %s\n", what, i, j, t, why);
        }
    }
    return bad;
}

static void ray(rays_t *r, int i, double ox, double oy, double oz, double dx, double dy, double dz, float nr, float fr)
{
    double n = sqrt(dx * dx + dy * dy + dz * dz);
    float v[6] = {(float)ox, (float)oy, (float)oz, (float)(dx / n), (float)(dy / n), (float)(dz / n)};
    memcpy(r->o + 3 * i, v, 12);
    memcpy(r->d + 3 * i, v + 3, 12);
    r->nr[i] = nr;
    r->fr[i] = fr;
}

static rays_t alloc_rays(int R, int G)
{
    rays_t r = {R, malloc(12 * (size_t)R), malloc(12 * (size_t)R), malloc(4 * (size_t)R), malloc(4 * (size_t)R),
                calloc((size_t)G * G * G, 4)};
    return r;
}
static void free_rays(rays_t *r) { free(r->o); free(r->d); free(r->nr); free(r->fr); free(r->occ); }

static void test_backend(nc_backend *be)
{
    const char *bn = be->name;
    /* 1. random rays into a random 30% grid, jittered, three caps */
    {
        enum { R = 512, G = 32 };
        rays_t r = alloc_rays(R, G);
        for (int i = 0; i < R; i++) {
            float u[6];
            nc_fill_uniform(u, 6, 77, (uint32_t)i, -1.0f, 1.0f);
            double th = 3.14159265 * u[0], z = u[1], rad = 3.0 + u[2], q = sqrt(1 - z * z);
            double pos[3] = {rad * q * cos(th), rad * q * sin(th), rad * z};
            ray(&r, i, pos[0], pos[1], pos[2], 0.6 * u[3] - pos[0], 0.6 * u[4] - pos[1], 0.6 * u[5] - pos[2], 1.0f, 6.0f);
        }
        for (int c = 0; c < G * G * G; c++)
            r.occ[c] = nc_rng_uniform(78, (uint32_t)c, 0, NC_RNG_TEST, 1) < 0.3f;
        int caps[3] = {1000, 40, 3};
        for (int ci = 0; ci < 3; ci++) {
            nc_march_params p = {R, caps[ci], G, 0, 1, {-1.0f, -1.0f, -1.0f}, G / 2.0f, 0.013f, 99, 4, 0, 0, 0.0f};
            march_out m = run_march(be, p, &r);
            char what[96];
            snprintf(what, sizeof what, "%s: random rays, cap %d", bn, caps[ci]);
            int bad = check_props(what, &p, &r, &m);
            long capped = 0;
            for (int i = 0; i < R; i++)
                capped += m.count[i] == caps[ci];
            CHECK(bad == 0, "%s: %d samples break a property", what, bad);
            CHECK(m.total > R, "%s: samples are made (%ld)", what, m.total);
            if (ci == 2)
                CHECK(capped > R / 2, "%s: the cap is reached by most rays (%ld of %d)", what, capped, R);
            free_out(&m);
        }
        free_rays(&r);
    }
    /* 2. rays that miss the box, an empty grid, a full grid along an axis */
    {
        enum { R = 4, G = 8 };
        rays_t r = alloc_rays(R, G);
        ray(&r, 0, -5, 3, 0, 1, 0, 0, 0.0f, 10.0f);       /* passes above the box */
        ray(&r, 1, -5.02, 0.55, 0.55, -1, 0, 0, 0.0f, 10.0f);  /* points away from it */
        ray(&r, 2, -5.02, 0.55, 0.55, 1, 0, 0, 0.0f, 10.0f);   /* through it along +x */
        ray(&r, 3, -5.02, 0.55, 0.55, 1, 0, 0, 0.0f, 3.9f);    /* stops before it */
        nc_march_params p = {R, 1000, G, 0, 0, {-1.0f, -1.0f, -1.0f}, G / 2.0f, 0.1f, 1, 1, 0, 0, 0.0f};
        march_out m = run_march(be, p, &r); /* empty grid */
        CHECK(m.total == 0, "%s: an empty grid gives no sample (%ld)", bn, m.total);
        CHECK(m.visited[0] == 100 && m.visited[2] == 100 && m.visited[3] == 39,
              "%s: steps visited until far (%d %d %d, expected 100 100 39)", bn, m.visited[0], m.visited[2], m.visited[3]);
        free_out(&m);
        for (int c = 0; c < G * G * G; c++)
            r.occ[c] = 1;
        m = run_march(be, p, &r); /* full grid */
        CHECK(m.count[0] == 0 && m.count[1] == 0 && m.count[3] == 0,
              "%s: rays that miss the box or stop before it get no sample (%d %d %d)", bn, m.count[0], m.count[1],
              m.count[3]);
        /* along +x from -5.02 the box [-1, 1] is t in [3.98, 6.02]: steps (k + 0.5) 0.1, k = 40..59 */
        CHECK(m.count[2] == 20, "%s: a full grid samples every step inside the box (%d, expected 20)", bn, m.count[2]);
        CHECK(check_props("full grid", &p, &r, &m) == 0, "%s: full grid properties", bn);
        if (m.count[2] == 20)
            CHECK(fabs(m.t[m.start[2]] - 4.05) < 1e-5 && fabs(m.t[m.start[2] + 19] - 5.95) < 1e-5,
                  "%s: the first and last samples at 4.05 and 5.95 (%.7g, %.7g)", bn, m.t[m.start[2]],
                  m.t[m.start[2] + 19]);
        free_out(&m);
        p.max_samples = 5;
        m = run_march(be, p, &r); /* the cap keeps the first steps */
        CHECK(m.count[2] == 5 && fabs(m.t[m.start[2]] - 4.05) < 1e-5 && fabs(m.t[m.start[2] + 4] - 4.45) < 1e-5,
              "%s: cap 5 keeps the first five steps inside the box (%d)", bn, m.count[2]);
        free_out(&m);
        /* one occupied cell: (4, 6, 6) spans x in [0, 0.25], t in [5.02, 5.27]: steps 5.05 .. 5.25 */
        memset(r.occ, 0, 4 * G * G * G);
        r.occ[4 + G * (6 + G * 6)] = 1;
        p.max_samples = 1000;
        m = run_march(be, p, &r);
        CHECK(m.count[2] == 3 && fabs(m.t[m.start[2]] - 5.05) < 1e-5 && fabs(m.t[m.start[2] + 2] - 5.25) < 1e-5,
              "%s: one occupied cell gets exactly its three steps (%d)", bn, m.count[2]);
        free_out(&m);
        free_rays(&r);
    }
    /* 3. contracted space: rays from inside the unit ball to far = inf (or
     * 30), a random 30% grid over [-2, 2]^3, ball and cube */
    for (int norm = 1; norm <= 2; norm++) {
        enum { R = 256, G = 32 };
        rays_t r = alloc_rays(R, G);
        for (int i = 0; i < R; i++) {
            float u[6];
            nc_fill_uniform(u, 6, 91, (uint32_t)i, -1.0f, 1.0f);
            ray(&r, i, 0.5 * u[0], 0.5 * u[1], 0.5 * u[2], u[3], u[4], u[5] + 0.01, 0.05f, i % 3 ? INFINITY : 30.0f);
        }
        for (int c = 0; c < G * G * G; c++)
            r.occ[c] = nc_rng_uniform(92, (uint32_t)c, 0, NC_RNG_TEST, 1) < 0.3f;
        int caps[2] = {1000, 20};
        for (int ci = 0; ci < 2; ci++) {
            nc_march_params p = {R, caps[ci], G, 0, 1, {-2.0f, -2.0f, -2.0f}, G / 4.0f, 0.0f, 5, 6, norm, 200, 1e10f};
            march_out m = run_march(be, p, &r);
            char what[128];
            snprintf(what, sizeof what, "%s: contracted (%s) marching, cap %d", bn, norm == 2 ? "ball" : "cube", caps[ci]);
            long far_samples = 0;
            for (int i = 0; i < R; i++)
                for (int j = 0; j < m.count[i]; j++)
                    far_samples += m.t[m.start[i] + j] > 10;
            CHECK(check_props_contracted(what, &p, &r, &m) == 0, "%s: every sample keeps the properties", what);
            CHECK(m.total > 10 * R, "%s: samples are made (%ld)", what, m.total);
            if (ci == 0)
                CHECK(far_samples > R, "%s: samples beyond t = 10 too (%ld: the background is sampled)", what, far_samples);
            free_out(&m);
        }
        /* empty grid: none, every candidate visited; full grid: every candidate, the last delta last_delta */
        memset(r.occ, 0, 4 * G * G * G);
        nc_march_params p = {R, 1000, G, 0, 0, {-2.0f, -2.0f, -2.0f}, G / 4.0f, 0.0f, 5, 6, norm, 64, 1e10f};
        march_out m = run_march(be, p, &r);
        int all_visited = 1;
        for (int i = 0; i < R; i++)
            all_visited &= m.visited[i] == 64;
        CHECK(m.total == 0 && all_visited, "%s: contracted, empty grid: no sample, 64 candidates visited (%ld)", bn,
              m.total);
        free_out(&m);
        for (int c = 0; c < G * G * G; c++)
            r.occ[c] = 1;
        m = run_march(be, p, &r);
        int full = 1;
        for (int i = 0; i < R; i++)
            full &= m.count[i] == 64 && m.delta[m.start[i] + 63] == 1e10f &&
                    fabs(m.t[m.start[i]] - g360_inv(g360(0.05) + 0.5 / 64 * (g360(r.fr[i]) - g360(0.05)))) < 1e-6;
        CHECK(full && check_props_contracted("full", &p, &r, &m) == 0,
              "%s: contracted, full grid: all 64 candidates from the first at s = 0.5/64, the last delta 1e10", bn);
        free_out(&m);
        free_rays(&r);
    }
}

int main(void)
{
    nc_backend *cl = th_open_cl(NULL, 0), *ref = th_open_ref();
    test_backend(cl);
    test_backend(ref);
    nc_backend_destroy(cl);
    nc_backend_destroy(ref);
    return th_finish("test_march");
}
