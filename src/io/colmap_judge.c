/* Judging a COLMAP model by what it did not fit: the verified matches of
 * database.db.  Two-view verification (RANSAC on each pair's fundamental,
 * essential or homography matrix) runs before the mapper and never sees the
 * model; the mapper registers a photo from its 2-d/3-d correspondences
 * alone.  A photo placed where its own photos-pairs say it cannot be (the
 * wrong models that relaxed registration thresholds make) leaves most of
 * its verified matches far from the epipolar lines of the model's relative
 * pose, while a right one keeps them within the verification's own error. */
#include "nerfcl/colmap_db.h"

#include <math.h>
#include <sqlite3.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../ref/ref_ops.h"

typedef struct {
    long long id; /* database image_id */
    int mi;       /* model image index, -1: not registered */
    int n_kp;
    double *uv; /* [n_kp][2] undistorted normalised coordinates */
} db_image;

typedef struct {
    int a, b;         /* model image indices */
    long used, agree; /* verified matches, and those within max_err of the model */
} pair_result;

typedef struct {
    int img, kp, other, okp; /* keypoint kp of model image img matches okp of other */
} match_edge;

typedef struct {
    int b, a, c, agree; /* b's keypoint transferred from a and c */
} transfer;

static int cmp_edge(const void *x, const void *y)
{
    const match_edge *p = x, *q = y;
    if (p->img != q->img)
        return (p->img > q->img) - (p->img < q->img);
    if (p->kp != q->kp)
        return (p->kp > q->kp) - (p->kp < q->kp);
    return (p->other > q->other) - (p->other < q->other);
}

static int cmp_db_id(const void *a, const void *b)
{
    long long x = ((const db_image *)a)->id, y = ((const db_image *)b)->id;
    return (x > y) - (x < y);
}

static db_image *find_db(db_image *v, int n, long long id)
{
    db_image key = {.id = id};
    return bsearch(&key, v, (size_t)n, sizeof *v, cmp_db_id);
}

static void quat_R(const double q[4], double R[3][3])
{
    double w = q[0], x = q[1], y = q[2], z = q[3];
    double M[3][3] = {{1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)},
                      {2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)},
                      {2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)}};
    memcpy(R, M, sizeof M);
}

/* The distance of the match (xa in a, xb in b; normalised coordinates) from
 * the model's two-view geometry, in normalised units: the Sampson distance
 * to the epipolar constraint of E = [t]x R (x_b = R x_a + t), or, for
 * cameras at one centre, the distance between xb and the rotated xa. */
static double match_distance(double R[3][3], const double t[3], int pure_rotation, const double *xa,
                             const double *xb)
{
    double a[3] = {xa[0], xa[1], 1}, b[3] = {xb[0], xb[1], 1}, Ra[3];
    for (int i = 0; i < 3; i++)
        Ra[i] = R[i][0] * a[0] + R[i][1] * a[1] + R[i][2] * a[2];
    if (pure_rotation) {
        if (!(Ra[2] > 0))
            return INFINITY;
        return hypot(Ra[0] / Ra[2] - b[0], Ra[1] / Ra[2] - b[1]);
    }
    /* E a = t x (R a); E^T b = R^T (b x t)... written out: */
    double Ea[3] = {t[1] * Ra[2] - t[2] * Ra[1], t[2] * Ra[0] - t[0] * Ra[2], t[0] * Ra[1] - t[1] * Ra[0]};
    double bxt[3] = {b[1] * t[2] - b[2] * t[1], b[2] * t[0] - b[0] * t[2], b[0] * t[1] - b[1] * t[0]};
    double Etb[3];
    for (int i = 0; i < 3; i++) /* E^T b = -R^T (t x b) = R^T (b x t) */
        Etb[i] = R[0][i] * bxt[0] + R[1][i] * bxt[1] + R[2][i] * bxt[2];
    double e = b[0] * Ea[0] + b[1] * Ea[1] + b[2] * Ea[2];
    double den = Ea[0] * Ea[0] + Ea[1] * Ea[1] + Etb[0] * Etb[0] + Etb[1] * Etb[1];
    return den > 0 ? fabs(e) / sqrt(den) : INFINITY;
}

/* camera centre and world direction of normalised (u, v) in model image i */
static void world_ray(const nc_colmap_model *m, int i, const double *uv, double C[3], double d[3])
{
    const nc_colmap_image *im = &m->images[i];
    double R[3][3];
    quat_R(im->q, R);
    for (int k = 0; k < 3; k++) {
        C[k] = -(R[0][k] * im->t[0] + R[1][k] * im->t[1] + R[2][k] * im->t[2]);
        d[k] = R[0][k] * uv[0] + R[1][k] * uv[1] + R[2][k];
    }
    double n = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    for (int k = 0; k < 3; k++)
        d[k] /= n;
}

/* The point of a's and c's rays nearest both (midpoint of their common
 * perpendicular) projected into b: its distance from b's keypoint in
 * pixels.  *ok = 0 where the rays meet at under 2 degrees (no depth to
 * speak of) or the point is behind a camera. */
static double transfer_error(const nc_colmap_model *m, int b, const double *xb, int a, const double *xa, int c,
                             const double *xc, int *ok)
{
    *ok = 0;
    double Ca[3], da[3], Cc[3], dc[3], w[3];
    world_ray(m, a, xa, Ca, da);
    world_ray(m, c, xc, Cc, dc);
    double p = da[0] * dc[0] + da[1] * dc[1] + da[2] * dc[2];
    if (p > cos(2.0 * 3.14159265358979323846 / 180.0))
        return 0;
    for (int k = 0; k < 3; k++)
        w[k] = Ca[k] - Cc[k];
    double e1 = da[0] * w[0] + da[1] * w[1] + da[2] * w[2], e2 = dc[0] * w[0] + dc[1] * w[1] + dc[2] * w[2];
    double den = 1 - p * p, sa = (p * e2 - e1) / den, sc = (e2 - p * e1) / den;
    if (!(sa > 0 && sc > 0))
        return 0;
    double X[3], x[3], R[3][3];
    for (int k = 0; k < 3; k++)
        X[k] = 0.5 * (Ca[k] + sa * da[k] + Cc[k] + sc * dc[k]);
    const nc_colmap_image *im = &m->images[b];
    quat_R(im->q, R);
    for (int r = 0; r < 3; r++)
        x[r] = R[r][0] * X[0] + R[r][1] * X[1] + R[r][2] * X[2] + im->t[r];
    if (!(x[2] > 0))
        return 0;
    double f[4], k8[8];
    nc_colmap_intrinsics(&m->cameras[im->cam], f, k8);
    *ok = 1;
    return hypot(f[0] * (x[0] / x[2] - xb[0]), f[1] * (x[1] / x[2] - xb[1]));
}

/* room for one more element in a growing array (*cap doubles from first) */
static int grow(void **arr, size_t n, size_t *cap, size_t elem, size_t first)
{
    if (n < *cap)
        return 1;
    size_t nc = *cap ? 2 * *cap : first;
    void *t = realloc(*arr, elem * nc);
    if (!t)
        return 0;
    *arr = t;
    *cap = nc;
    return 1;
}

static nc_status fail(sqlite3 *db, const char *path, const char *what)
{
    nc_status s = nc_set_error(NC_ERR_PARSE, "%s: %s%s%s", path, what, db ? ": " : "", db ? sqlite3_errmsg(db) : "");
    return s;
}

nc_status nc_colmap_judge(const char *path, const nc_colmap_model *m, double max_err_px, nc_colmap_judgement *j)
{
    memset(j, 0, sizeof *j);
    j->max_err = max_err_px;
    j->n_images = m->n_images;
    j->im = calloc((size_t)m->n_images + 1, sizeof *j->im);
    if (!j->im)
        return nc_set_error(NC_ERR_NOMEM, "out of host memory");
    sqlite3 *db = NULL;
    sqlite3_stmt *st = NULL;
    db_image *di = NULL;
    int n = 0, np = 0;
    size_t cap = 0, pcap = 0;
    pair_result *pr = NULL;
    match_edge *ed = NULL;
    size_t ne = 0, ecap = 0, nt = 0, tcap = 0;
    transfer *tr = NULL;
    const double **uvm = NULL;
    nc_status s = NC_OK;
    if (sqlite3_open_v2(path, &db, SQLITE_OPEN_READONLY, NULL) != SQLITE_OK) {
        s = fail(db, path, "cannot open the COLMAP database");
        goto out;
    }
    /* the database's images, matched to the model's by name */
    if (sqlite3_prepare_v2(db, "SELECT image_id, name FROM images", -1, &st, NULL) != SQLITE_OK) {
        s = fail(db, path, "no images table");
        goto out;
    }
    while (sqlite3_step(st) == SQLITE_ROW) {
        if (!grow((void **)&di, (size_t)n, &cap, sizeof *di, 64)) {
            s = nc_set_error(NC_ERR_NOMEM, "out of host memory");
            goto out;
        }
        const char *name = (const char *)sqlite3_column_text(st, 1);
        di[n] = (db_image){.id = sqlite3_column_int64(st, 0), .mi = -1};
        for (int i = 0; name && i < m->n_images; i++)
            if (!strcmp(m->images[i].name, name))
                di[n].mi = i;
        n++;
    }
    sqlite3_finalize(st);
    st = NULL;
    qsort(di, (size_t)n, sizeof *di, cmp_db_id);
    /* keypoints of the registered images, undistorted and normalised */
    if (sqlite3_prepare_v2(db, "SELECT image_id, rows, cols, data FROM keypoints", -1, &st, NULL) != SQLITE_OK) {
        s = fail(db, path, "no keypoints table");
        goto out;
    }
    while (sqlite3_step(st) == SQLITE_ROW) {
        db_image *d = find_db(di, n, sqlite3_column_int64(st, 0));
        if (!d || d->mi < 0 || d->uv)
            continue;
        long rows = sqlite3_column_int64(st, 1), cols = sqlite3_column_int64(st, 2);
        const float *kp = sqlite3_column_blob(st, 3);
        long bytes = sqlite3_column_bytes(st, 3);
        if (rows < 0 || rows > (1L << 24) || cols < 2 || cols > 16 || bytes != rows * cols * 4 || (rows && !kp)) {
            s = nc_set_error(NC_ERR_PARSE, "%s: keypoints of image %lld: %ld x %ld floats in a blob of %ld bytes",
                             path, d->id, rows, cols, bytes);
            goto out;
        }
        double f[4], k[8];
        nc_colmap_intrinsics(&m->cameras[m->images[d->mi].cam], f, k);
        int distorted = 0;
        for (int c = 0; c < 8; c++)
            distorted |= k[c] != 0;
        d->uv = malloc(sizeof(double) * 2 * (size_t)(rows + 1));
        if (!d->uv) {
            s = nc_set_error(NC_ERR_NOMEM, "out of host memory");
            goto out;
        }
        d->n_kp = (int)rows;
        for (long r = 0; r < rows; r++) {
            float x, y;
            memcpy(&x, (const char *)kp + 4 * (size_t)(r * cols), 4);
            memcpy(&y, (const char *)kp + 4 * (size_t)(r * cols + 1), 4);
            double u = ((double)x - f[2]) / f[0], v = ((double)y - f[3]) / f[1];
            if (distorted)
                ref_undistort(k, u, v, &u, &v);
            d->uv[2 * r] = u;
            d->uv[2 * r + 1] = v;
        }
    }
    sqlite3_finalize(st);
    st = NULL;
    /* every verified pair of two registered images against the model */
    if (sqlite3_prepare_v2(db, "SELECT pair_id, rows, cols, data FROM two_view_geometries WHERE rows > 0", -1, &st,
                           NULL) != SQLITE_OK) {
        s = fail(db, path, "no two_view_geometries table (was matching run?)");
        goto out;
    }
    while (sqlite3_step(st) == SQLITE_ROW) {
        long long pid = sqlite3_column_int64(st, 0);
        db_image *da = find_db(di, n, pid / NC_COLMAP_PAIR_BASE), *dbb = find_db(di, n, pid % NC_COLMAP_PAIR_BASE);
        if (!da || !dbb || da->mi < 0 || dbb->mi < 0 || !da->uv || !dbb->uv)
            continue;
        long rows = sqlite3_column_int64(st, 1), cols = sqlite3_column_int64(st, 2);
        const unsigned char *mt = sqlite3_column_blob(st, 3);
        long bytes = sqlite3_column_bytes(st, 3);
        if (rows < 0 || cols != 2 || bytes != rows * 8 || (rows && !mt)) {
            s = nc_set_error(NC_ERR_PARSE, "%s: verified matches of pair %lld: %ld x %ld in a blob of %ld bytes",
                             path, pid, rows, cols, bytes);
            goto out;
        }
        const nc_colmap_image *A = &m->images[da->mi], *B = &m->images[dbb->mi];
        double Ra[3][3], Rb[3][3], R[3][3], t[3];
        quat_R(A->q, Ra);
        quat_R(B->q, Rb);
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 3; c++)
                R[r][c] = Rb[r][0] * Ra[c][0] + Rb[r][1] * Ra[c][1] + Rb[r][2] * Ra[c][2]; /* Rb Ra^T */
        for (int r = 0; r < 3; r++)
            t[r] = B->t[r] - (R[r][0] * A->t[0] + R[r][1] * A->t[1] + R[r][2] * A->t[2]);
        double tn = sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2]);
        double scale = sqrt(A->t[0] * A->t[0] + A->t[1] * A->t[1] + A->t[2] * A->t[2]) +
                       sqrt(B->t[0] * B->t[0] + B->t[1] * B->t[1] + B->t[2] * B->t[2]);
        int pure = !(tn > 1e-9 * (scale + 1e-300));
        double fa[4], fb[4], kk[8];
        nc_colmap_intrinsics(&m->cameras[A->cam], fa, kk);
        nc_colmap_intrinsics(&m->cameras[B->cam], fb, kk);
        double focal = 0.25 * (fa[0] + fa[1] + fb[0] + fb[1]); /* normalised units to pixels */
        long agree = 0, used = 0;
        for (long r = 0; r < rows; r++) {
            uint32_t ia, ib;
            memcpy(&ia, mt + 8 * r, 4);
            memcpy(&ib, mt + 8 * r + 4, 4);
            if ((long)ia >= da->n_kp || (long)ib >= dbb->n_kp)
                continue; /* names a keypoint the image lacks */
            used++;
            agree += focal * match_distance(R, t, pure, da->uv + 2 * ia, dbb->uv + 2 * ib) <= max_err_px;
            if (!grow((void **)&ed, ne + 1, &ecap, sizeof *ed, 4096)) {
                s = nc_set_error(NC_ERR_NOMEM, "out of host memory");
                goto out;
            }
            ed[ne++] = (match_edge){da->mi, (int)ia, dbb->mi, (int)ib};
            ed[ne++] = (match_edge){dbb->mi, (int)ib, da->mi, (int)ia};
        }
        if (!grow((void **)&pr, (size_t)np, &pcap, sizeof *pr, 256)) {
            s = nc_set_error(NC_ERR_NOMEM, "out of host memory");
            goto out;
        }
        pr[np++] = (pair_result){da->mi, dbb->mi, used, agree};
    }
    /* transfers: a keypoint of b matched in two other photos a and c is
     * triangulated from a and c and projected into b.  The epipolar test
     * cannot see a photo moved along its epipolar lines (turned about the
     * axis through its neighbours' epipoles: a yaw in a capture walked in a
     * circle); the transfer does. */
    qsort(ed, (size_t)ne, sizeof *ed, cmp_edge);
    uvm = calloc((size_t)m->n_images + 1, sizeof *uvm); /* model image -> its keypoints */
    if (!uvm) {
        s = nc_set_error(NC_ERR_NOMEM, "out of host memory");
        goto out;
    }
    for (int i = 0; i < n; i++)
        if (di[i].mi >= 0)
            uvm[di[i].mi] = di[i].uv;
    for (size_t e0 = 0, e1; e0 < ne; e0 = e1) {
        for (e1 = e0 + 1; e1 < ne && ed[e1].img == ed[e0].img && ed[e1].kp == ed[e0].kp;)
            e1++;
        /* the first with the last, the second with the one before it, ...:
         * in a sequential capture the photos farthest apart */
        for (size_t lo = e0, hi = e1 - 1; lo < hi; lo++, hi--) {
            if (ed[lo].other == ed[hi].other)
                continue;
            int ok = 0, agree = 0;
            double err = transfer_error(m, ed[lo].img, uvm[ed[lo].img] + 2 * ed[lo].kp, ed[lo].other,
                                        uvm[ed[lo].other] + 2 * ed[lo].okp, ed[hi].other,
                                        uvm[ed[hi].other] + 2 * ed[hi].okp, &ok);
            if (!ok)
                continue; /* rays too close to parallel for a depth */
            agree = err <= max_err_px;
            if (!grow((void **)&tr, nt, &tcap, sizeof *tr, 4096)) {
                s = nc_set_error(NC_ERR_NOMEM, "out of host memory");
                goto out;
            }
            tr[nt++] = (transfer){ed[lo].img, ed[lo].other, ed[hi].other, agree};
        }
    }
    /* a pose on too few points is not trusted from the start: its pairs
     * and transfers do not vouch for others */
    for (int i = 0; i < m->n_images; i++) {
        j->im[i].points = m->images[i].n_obs + m->images[i].n_weak;
        if (j->im[i].points < NC_COLMAP_MIN_POSE_POINTS)
            j->im[i].unreliable = NC_JUDGED_FEW_POINTS;
    }
    /* an image is judged by its pairs with the images not judged
     * unreliable, until no more are: one whose only neighbours were
     * unreliable is unverified and goes too */
    for (int changed = 1; changed;) {
        changed = 0;
        for (int i = 0; i < m->n_images; i++) /* the unreliable keep the figures they were found with */
            if (!j->im[i].unreliable)
                j->im[i] = (nc_colmap_image_judgement){.points = j->im[i].points};
        j->pairs = j->contradicting = 0;
        j->matches = j->agree = 0;
        for (int k = 0; k < np; k++) {
            nc_colmap_image_judgement *ja = &j->im[pr[k].a], *jb = &j->im[pr[k].b];
            if (ja->unreliable || jb->unreliable)
                continue;
            ja->neighbours++;
            jb->neighbours++;
            ja->matches += pr[k].used;
            jb->matches += pr[k].used;
            ja->agree += pr[k].agree;
            jb->agree += pr[k].agree;
            j->pairs++;
            j->contradicting += 2 * pr[k].agree < pr[k].used;
            j->matches += pr[k].used;
            j->agree += pr[k].agree;
        }
        for (size_t k = 0; k < nt; k++) {
            nc_colmap_image_judgement *e = &j->im[tr[k].b];
            if (e->unreliable || j->im[tr[k].a].unreliable || j->im[tr[k].c].unreliable)
                continue;
            e->transfers++;
            e->transfer_agree += tr[k].agree;
        }
        /* the worst first, one a round: a wrong photo spoils its
         * neighbours' transfers until it is out */
        int worst = -1;
        double worst_frac = 0.5;
        for (int i = 0; i < m->n_images; i++) {
            nc_colmap_image_judgement *e = &j->im[i];
            if (e->unreliable)
                continue;
            double f = e->matches ? (double)e->agree / (double)e->matches : 0;
            if (e->transfers)
                f = fmin(f, (double)e->transfer_agree / (double)e->transfers);
            if (f < worst_frac || (worst < 0 && e->matches == 0))
                worst = i, worst_frac = f;
        }
        if (worst >= 0)
            j->im[worst].unreliable = NC_JUDGED_DISAGREES, changed = 1;
    }
    for (int i = 0; i < m->n_images; i++)
        j->n_unreliable += j->im[i].unreliable != 0, j->n_few_points += j->im[i].unreliable == NC_JUDGED_FEW_POINTS;
out:
    free(pr);
    free(ed);
    free(tr);
    free(uvm);
    if (st)
        sqlite3_finalize(st);
    if (db)
        sqlite3_close(db);
    for (int i = 0; i < n; i++)
        free(di[i].uv);
    free(di);
    if (s != NC_OK)
        nc_colmap_judgement_free(j);
    return s;
}

void nc_colmap_judgement_free(nc_colmap_judgement *j)
{
    free(j->im);
    memset(j, 0, sizeof *j);
}
