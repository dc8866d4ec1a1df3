/* COLMAP's database (SQLite, read with Debian's libsqlite3): the verified
 * matches of every photo pair, and the view-graph threshold chosen from
 * them for the mapper (nerfcl colmap). */
#ifndef NERFCL_COLMAP_DB_H
#define NERFCL_COLMAP_DB_H

#include <stddef.h>

#include "nerfcl/colmap.h"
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
/* SIFT features per photo in the database on average (0 if unreadable) */
double nc_colmap_db_mean_keypoints(const char *db_path);

/* What a threshold keeps: pairs with >= min_matches verified matches, the
 * photos with fewer than `need` such pairs, and the largest connected part of
 * the graph those pairs make. */
typedef struct {
    int min_matches, pairs_kept, weak_photos, largest_part;
} nc_view_graph_stats;
void nc_view_graph_stats_at(const nc_colmap_view_graph *g, int min_matches, int need, nc_view_graph_stats *s);

/* COLMAP's pair id: image_id1 * NC_COLMAP_PAIR_BASE + image_id2, image_id1 < image_id2 */
#define NC_COLMAP_PAIR_BASE 2147483647LL

/* the thresholds tried, strict first (the usage text prints this list),
 * and what a threshold must keep: this fraction of the photos with this many
 * pairs or more, and connected */
#define NC_COLMAP_MIN_MATCHES_LADDER 100, 70, 50, 35, 25, 15
#define NC_COLMAP_LADDER_KEEP 0.95
#define NC_COLMAP_LADDER_WEAK 0.05 /* 1 - NC_COLMAP_LADDER_KEEP, as a literal: the same comparisons */
#define NC_COLMAP_LADDER_PAIRS 3

/* The view-graph threshold from the data: the largest of the candidates
 * (NC_COLMAP_MIN_MATCHES_LADDER) at which at least NC_COLMAP_LADDER_KEEP of
 * the photos keep NC_COLMAP_LADDER_PAIRS or more pairs and the kept pairs
 * connect at least that fraction of the photos; 15 (COLMAP's own default) when none does.  Strict
 * thresholds drop the wrong pairs that repeated texture makes (bricks,
 * checkers); loose ones keep small or soft-textured photos connected.
 * Writes one line saying why to `why`.  The candidates below the choice
 * are the fallbacks (nc_view_graph_next). */
int nc_view_graph_choose(const nc_colmap_view_graph *g, char *why, size_t why_len);
/* The next candidate below t, or 0 when t is the last. */
int nc_view_graph_next(int t);

/* ---- judging a model by the verified matches ------------------------------
 * Per registered image: the verified matches (two_view_geometries) it has
 * with other registered images, and how many of them lie within max_err
 * pixels (Sampson distance) of the epipolar geometry the model's two poses
 * and intrinsics imply.  An image whose matches mostly (more than half)
 * disagree, or that has no verified match with another registered image, is
 * unreliable: the model put it where its own photo pairs say it is not.
 * The same for transfers: a keypoint matched in two other photos,
 * triangulated from them with the model's poses and projected into this
 * one (the epipolar test cannot see a photo moved along its epipolar
 * lines); more than half landing farther than max_err is unreliable.
 * Found one at a time, the worst first; the others are judged again
 * without the pairs and transfers of the unreliable ones, until no more
 * are found. */
typedef struct {
    int neighbours;      /* registered images it has verified matches with */
    long matches, agree; /* those matches, and those within max_err of the model */
    long transfers, transfer_agree; /* its keypoints triangulated from two other photos, and those landing within max_err */
    int points;          /* the model's 3-d points it sees (in front of it) */
    int unreliable;      /* 0, or why: nc_colmap_verdict */
} nc_colmap_image_judgement;

typedef enum {
    NC_JUDGED_DISAGREES = 1, /* its matches or transfers mostly disagree with the model */
    NC_JUDGED_FEW_POINTS = 2 /* its pose rests on fewer than NC_COLMAP_MIN_POSE_POINTS points */
} nc_colmap_verdict;

/* A photo whose pose rests on fewer of the model's points than COLMAP itself
 * asks of a photo it registers (Mapper.abs_pose_min_num_inliers, 30) is
 * unreliable: the relaxed try lowers that minimum to 15 to let the model
 * grow, and what it let in that way stays unverified. */
#define NC_COLMAP_MIN_POSE_POINTS 30

typedef struct {
    int n_images, n_unreliable, n_few_points; /* n_few_points of the n_unreliable: too few points */
    int pairs, contradicting; /* pairs of reliable images, and those of them whose matches mostly disagree */
    long matches, agree;      /* over those pairs */
    double max_err;
    nc_colmap_image_judgement *im; /* [n_images], in the model's image order */
} nc_colmap_judgement;

/* max_err_px: COLMAP's own two-view verification error (4 px,
 * SiftMatching.max_error) is the natural choice. */
nc_status nc_colmap_judge(const char *db_path, const nc_colmap_model *m, double max_err_px, nc_colmap_judgement *j);
void nc_colmap_judgement_free(nc_colmap_judgement *j);

#ifdef __cplusplus
}
#endif
#endif
