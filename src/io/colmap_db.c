/* COLMAP's database.db: photo pairs and their verified matches, and the
 * view-graph threshold chosen from their distribution. */
#include "nerfcl/colmap_db.h"

#include <sqlite3.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static nc_status db_fail(sqlite3 *db, const char *path, const char *what)
{
    nc_status s = nc_set_error(NC_ERR_IO, "%s: %s: %s", path, what, db ? sqlite3_errmsg(db) : "cannot open");
    if (db)
        sqlite3_close(db);
    return s;
}

/* the index of id in the sorted ids[0..n), or -1 */
static int id_index(const long long *ids, int n, long long id)
{
    int lo = 0, hi = n;
    while (lo < hi) {
        int mid = lo + (hi - lo) / 2;
        if (ids[mid] < id)
            lo = mid + 1;
        else
            hi = mid;
    }
    return lo < n && ids[lo] == id ? lo : -1;
}

nc_status nc_colmap_db_read(const char *path, nc_colmap_view_graph *g)
{
    memset(g, 0, sizeof *g);
    sqlite3 *db = NULL;
    if (sqlite3_open_v2(path, &db, SQLITE_OPEN_READONLY, NULL) != SQLITE_OK)
        return db_fail(db, path, "cannot open the COLMAP database");
    sqlite3_stmt *st = NULL;
    /* image ids in order: index i is the i-th smallest id */
    long long *ids = NULL;
    int n = 0, cap = 0;
    if (sqlite3_prepare_v2(db, "SELECT image_id FROM images ORDER BY image_id", -1, &st, NULL) != SQLITE_OK)
        return db_fail(db, path, "no images table");
    while (sqlite3_step(st) == SQLITE_ROW) {
        if (n == cap) {
            cap = cap ? 2 * cap : 64;
            long long *t = realloc(ids, sizeof *ids * (size_t)cap);
            if (!t) {
                free(ids);
                sqlite3_finalize(st);
                sqlite3_close(db);
                return nc_set_error(NC_ERR_NOMEM, "out of host memory");
            }
            ids = t;
        }
        ids[n++] = sqlite3_column_int64(st, 0);
    }
    sqlite3_finalize(st);
    g->n_images = n;
    if (sqlite3_prepare_v2(db, "SELECT pair_id, rows FROM two_view_geometries WHERE rows > 0", -1, &st, NULL) !=
        SQLITE_OK) {
        free(ids);
        return db_fail(db, path, "no two_view_geometries table (was matching run?)");
    }
    int pc = 0;
    while (sqlite3_step(st) == SQLITE_ROW) {
        long long pid = sqlite3_column_int64(st, 0), i1 = pid / NC_COLMAP_PAIR_BASE, i2 = pid % NC_COLMAP_PAIR_BASE;
        int a = id_index(ids, n, i1), b = id_index(ids, n, i2);
        if (a < 0 || b < 0)
            continue; /* a pair of an image that is not in the images table */
        if (g->n_pairs == pc) {
            pc = pc ? 2 * pc : 256;
            nc_colmap_pair *t = realloc(g->pairs, sizeof *t * (size_t)pc);
            if (!t) {
                free(ids);
                sqlite3_finalize(st);
                sqlite3_close(db);
                nc_colmap_view_graph_free(g);
                return nc_set_error(NC_ERR_NOMEM, "out of host memory");
            }
            g->pairs = t;
        }
        g->pairs[g->n_pairs++] = (nc_colmap_pair){a, b, sqlite3_column_int(st, 1)};
    }
    sqlite3_finalize(st);
    sqlite3_close(db);
    free(ids);
    return NC_OK;
}

void nc_colmap_view_graph_free(nc_colmap_view_graph *g)
{
    free(g->pairs);
    memset(g, 0, sizeof *g);
}

static int find_root(int *parent, int x)
{
    while (parent[x] != x)
        x = parent[x] = parent[parent[x]];
    return x;
}

void nc_view_graph_stats_at(const nc_colmap_view_graph *g, int min_matches, int need, nc_view_graph_stats *s)
{
    int n = g->n_images;
    int *deg = calloc((size_t)n + 1, sizeof *deg), *parent = malloc(sizeof *parent * ((size_t)n + 1));
    int *size = calloc((size_t)n + 1, sizeof *size);
    memset(s, 0, sizeof *s);
    s->min_matches = min_matches;
    if (!deg || !parent || !size) {
        free(deg);
        free(parent);
        free(size);
        return;
    }
    for (int i = 0; i < n; i++)
        parent[i] = i;
    for (int k = 0; k < g->n_pairs; k++) {
        const nc_colmap_pair *p = &g->pairs[k];
        if (p->inliers < min_matches)
            continue;
        s->pairs_kept++;
        deg[p->a]++;
        deg[p->b]++;
        int ra = find_root(parent, p->a), rb = find_root(parent, p->b);
        if (ra != rb)
            parent[ra] = rb;
    }
    for (int i = 0; i < n; i++) {
        s->weak_photos += deg[i] < need;
        int r = find_root(parent, i);
        if (++size[r] > s->largest_part)
            s->largest_part = size[r];
    }
    free(deg);
    free(parent);
    free(size);
}

static const int candidates[] = {NC_COLMAP_MIN_MATCHES_LADDER};
#define N_CAND (int)(sizeof candidates / sizeof *candidates)

int nc_view_graph_next(int t)
{
    for (int i = 0; i + 1 < N_CAND; i++)
        if (candidates[i] == t)
            return candidates[i + 1];
    return 0;
}

int nc_view_graph_choose(const nc_colmap_view_graph *g, char *why, size_t why_len)
{
    const int need = NC_COLMAP_LADDER_PAIRS;
    const double keep = NC_COLMAP_LADDER_KEEP;
    int n = g->n_images;
    nc_view_graph_stats s;
    for (int i = 0; i < N_CAND; i++) {
        nc_view_graph_stats_at(g, candidates[i], need, &s);
        int ok = n > 0 && s.weak_photos <= NC_COLMAP_LADDER_WEAK * n && s.largest_part >= keep * n;
        if (ok || i == N_CAND - 1) {
            char rule[96];
            snprintf(rule, sizeof rule, "%.0f%% of the photos with %d+ pairs and connected", 100.0 * keep, need);
            snprintf(why, why_len,
                     "view graph: %d verified pairs of %d photos; --min-matches %d keeps %d pairs, %d photo(s) with "
                     "fewer than %d, the largest connected part %d of %d (%s%s%s)",
                     g->n_pairs, n, candidates[i], s.pairs_kept, s.weak_photos, need, s.largest_part, n,
                     !ok ? "no candidate keeps " : i ? "the strictest threshold that keeps " : "",
                     ok && !i ? "the strictest candidate: fewest wrong pairs from repeated texture" : rule,
                     ok ? "" : ": COLMAP's own default");
            return candidates[i];
        }
    }
    return candidates[N_CAND - 1]; /* not reached: the last candidate returns */
}

double nc_colmap_db_mean_keypoints(const char *path)
{
    sqlite3 *db = NULL;
    sqlite3_stmt *st = NULL;
    double v = 0;
    if (sqlite3_open_v2(path, &db, SQLITE_OPEN_READONLY, NULL) == SQLITE_OK &&
        sqlite3_prepare_v2(db, "SELECT AVG(rows) FROM keypoints", -1, &st, NULL) == SQLITE_OK &&
        sqlite3_step(st) == SQLITE_ROW)
        v = sqlite3_column_double(st, 0);
    if (st)
        sqlite3_finalize(st);
    if (db)
        sqlite3_close(db);
    return v;
}
