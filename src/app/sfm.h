/* Camera poses from photos: COLMAP run as its own program, with the
 * view-graph threshold chosen from the matches, fallbacks while too few
 * photos register reliably, and every model judged by the verified matches
 * it did not fit (src/io/colmap_judge.c) before it becomes a scene. */
#ifndef NC_APP_SFM_H
#define NC_APP_SFM_H
#include "app.h"
#include "nerfcl/status.h"

typedef struct {
    const char *photos, *out; /* the photo directory; the scene directory made */
    const char *model;        /* COLMAP camera model (SIMPLE_RADIAL) */
    const char *matcher;      /* auto, exhaustive, sequential, vocab_tree */
    const char *vocab;        /* the vocabulary tree for vocab_tree */
    const char *colmap;       /* the program (NULL: $NERFCL_COLMAP, else colmap on PATH) */
    double focal;             /* a focal prior in pixels (0: none) */
    double min_reg;           /* the fraction of photos that must register reliably (0.5) */
    int threads;              /* -1: all */
    int single;               /* one camera shared by all photos (1) */
    int fix_focal;            /* keep the prior's focal */
    int min_matches;          /* view-graph threshold (0: chosen from the matches) */
} nc_sfm_opts;

/* the stage's fixed settings, used by the stage and printed by its usage
 * text and messages (COLMAP's own value in brackets) */
#define NC_SFM_EXHAUSTIVE_MAX 300   /* --matcher auto: exhaustive up to this many photos */
#define NC_SFM_MIN_REG 0.5          /* --min-registered's default */
#define NC_SFM_KEEP_FRAC 0.95       /* a try with this fraction registered reliably is kept */
#define NC_SFM_MORE_PEAK 0.002      /* more features: SIFT's peak threshold (0.0067) */
#define NC_SFM_MORE_MAX 8192        /* and features a photo */
#define NC_SFM_RELAXED_INLIERS 15   /* relaxed registration: inliers a photo (30) */
#define NC_SFM_RELAXED_INIT 50      /* and for the first pair (100) */
#define NC_SFM_JUDGE_PX 4           /* the judge's epipolar and transfer distance */

void nc_sfm_defaults(nc_sfm_opts *o);
/* the stages said to ao as they run; a failure names its measured cause */
nc_status nc_sfm_run(const nc_sfm_opts *o, const nc_app_out *ao);
#endif
