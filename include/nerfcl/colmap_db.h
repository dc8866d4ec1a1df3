/* COLMAP's database (SQLite, read with Debian's libsqlite3): the verified
 * matches of every photo pair, and the view-graph threshold chosen from
 * them for the mapper (nerfcl colmap). */
#ifndef NERFCL_COLMAP_DB_H
#define NERFCL_COLMAP_DB_H

#include <stddef.h>

#include "nerfcl/status.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    int a, b;    /* image indices 0..n_images-1 (by image_id order) */
    int inliers; /* verified matches (two_view_geometries.rows) */
} nc_colmap_pair;

typedef struct {
    int n_images;
    int n_pairs;
    nc_colmap_pair *pairs;
} nc_colmap_view_graph;

/* Read images and two_view_geometries of COLMAP's database.db: one line
 * naming the file on any failure. */
nc_status nc_colmap_db_read(const char *db_path, nc_colmap_view_graph *g);
void nc_colmap_view_graph_free(nc_colmap_view_graph *g);

/* What a threshold keeps: pairs with >= min_matches verified matches, the
 * photos with fewer than `need` such pairs, and the largest connected part of
 * the graph those pairs make. */
typedef struct {
    int min_matches, pairs_kept, weak_photos, largest_part;
} nc_view_graph_stats;
void nc_view_graph_stats_at(const nc_colmap_view_graph *g, int min_matches, int need, nc_view_graph_stats *s);

/* The view-graph threshold from the data: the largest of the candidates
 * (strict first: 100, 70, 50, 35, 25, 15) at which at least 95% of the
 * photos keep `need` (3) or more pairs and the kept pairs connect at least
 * 95% of the photos; 15 (COLMAP's own default) when none does.  Strict
 * thresholds drop the wrong pairs that repeated texture makes (bricks,
 * checkers); loose ones keep small or soft-textured photos connected.
 * Writes one line saying why to `why`.  The candidates below the choice
 * are the fallbacks (nc_view_graph_next). */
int nc_view_graph_choose(const nc_colmap_view_graph *g, char *why, size_t why_len);
/* The next candidate below t, or 0 when t is the last. */
int nc_view_graph_next(int t);

#ifdef __cplusplus
}
#endif
#endif
