/* nerfcl colmap PHOTOS --out SCENE: the options parsed, the application
 * layer's COLMAP stage (src/app/sfm.c) run, what it says printed. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "../app/sfm.h"
#include "nerfcl/colmap_db.h"

int nc_cmd_colmap(int argc, char **argv);

static void usage(FILE *f)
{
    fprintf(f,
            "usage: nerfcl colmap PHOTOS_DIR --out SCENE_DIR [--camera-model M] [--separate-cameras]\n"
            "                     [--matcher auto|exhaustive|sequential|vocab_tree] [--vocab-tree FILE]\n"
            "                     [--focal PX [--fix-focal]] [--min-matches N] [--min-registered F] [--threads N]\n"
            "                     [--colmap PROGRAM]\n"
            "Runs COLMAP (CPU SIFT, headless) on the photos: feature extraction (one shared camera\n"
            "unless --separate-cameras; model SIMPLE_RADIAL unless --camera-model), matching (auto:\n"
            "exhaustive up to " NC_STR(NC_SFM_EXHAUSTIVE_MAX) " photos, else sequential), the mapper, and the undistorter to\n"
            "PINHOLE images, into SCENE_DIR (images/, sparse/, colmap.log, colmap/): train it with\n"
            "'nerfcl train SCENE_DIR --out RUN'.  --focal PX: the camera's focal length in pixels as\n"
            "a prior (refined unless --fix-focal); without it COLMAP starts from EXIF or 1.2 x the\n"
            "larger side, from which a forward-facing capture can settle on a wrong focal.  --min-matches N:\n"
            "photo pairs with fewer verified matches are left out of the mapper's view graph; by default\n"
            "it is chosen from the matches (printed): the strictest of " NC_STR(NC_COLMAP_MIN_MATCHES_LADDER) " that keeps\n"
            "%.0f%% of the photos with " NC_STR(NC_COLMAP_LADDER_PAIRS) "+ pairs and connected (strict drops the wrong pairs repeated texture\n"
            "such as bricks makes; loose keeps small or soft-textured photos), relaxed step by step while\n"
            "fewer than F of the photos register; a given N is used as it is.  Matching is guided (matches\n"
            "searched again along each pair's verified geometry).  Every model is judged by the verified\n"
            "matches it did not fit: a photo most of whose matches lie more than " NC_STR(NC_SFM_JUDGE_PX) " px from the model's\n"
            "epipolar lines, or whose keypoints triangulated from two other photos land more than " NC_STR(NC_SFM_JUDGE_PX) " px off,\n"
            "is unreliable and left out of the scene (listed in colmap*/unreliable.txt), and so is one whose\n"
            "pose rests on fewer than " NC_STR(NC_COLMAP_MIN_POSE_POINTS) " of the model's points (COLMAP's own minimum).  While fewer than\n"
            "%.0f%% of the photos register reliably, more features are extracted (SIFT peak threshold " NC_STR(NC_SFM_MORE_PEAK) ",\n"
            NC_STR(NC_SFM_MORE_MAX) " a photo) and then registration relaxed (" NC_STR(NC_SFM_RELAXED_INLIERS) " inliers a photo, "
            NC_STR(NC_SFM_RELAXED_INIT) " for the first pair); the\n"
            "try with the most reliable photos is kept.  Fails, keeping the work in SCENE_DIR.partial/, when\n"
            "a stage fails or fewer than F (" NC_STR(NC_SFM_MIN_REG) ") of the photos register reliably.\n",
            100.0 * NC_COLMAP_LADDER_KEEP, 100.0 * NC_SFM_KEEP_FRAC);
}

int nc_cmd_colmap(int argc, char **argv)
{
    nc_sfm_opts o;
    nc_sfm_defaults(&o);
    const char *cmd = "nerfcl colmap";
    int ok = 1;
    for (int i = 0; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
#define OPT(name) (!strcmp(a, name) && v && (i++, 1))
        if (OPT("--out"))
            o.out = v;
        else if (OPT("--camera-model"))
            o.model = v;
        else if (OPT("--matcher"))
            o.matcher = v;
        else if (OPT("--vocab-tree"))
            o.vocab = v;
        else if (OPT("--focal"))
            ok = nc_cli_real(cmd, a, v, 0, 1e7, &o.focal);
        else if (OPT("--min-matches"))
            ok = nc_cli_int(cmd, a, v, 0, 1000000, &o.min_matches);
        else if (OPT("--min-registered"))
            ok = nc_cli_real(cmd, a, v, 1e-6, 1, &o.min_reg);
        else if (OPT("--threads"))
            ok = nc_cli_int(cmd, a, v, -1, 4096, &o.threads);
        else if (OPT("--colmap"))
            o.colmap = v;
        else if (!strcmp(a, "--separate-cameras"))
            o.single = 0;
        else if (!strcmp(a, "--fix-focal"))
            o.fix_focal = 1;
        else if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            usage(stdout);
            return 0;
        } else if (a[0] != '-' && !o.photos)
            o.photos = a;
        else {
            fprintf(stderr, "nerfcl colmap: unknown or incomplete option '%s'\n", a);
            usage(stderr);
            return 2;
        }
        if (!ok)
            return 2;
#undef OPT
    }
    if (!o.photos || !o.out) {
        usage(stderr);
        return 2;
    }
    if (strcmp(o.matcher, "auto") && strcmp(o.matcher, "exhaustive") && strcmp(o.matcher, "sequential") &&
        strcmp(o.matcher, "vocab_tree")) {
        fprintf(stderr, "nerfcl colmap: --matcher must be auto, exhaustive, sequential or vocab_tree, not '%s'\n",
                o.matcher);
        return 2;
    }
    if (!(o.min_reg > 0 && o.min_reg <= 1) || o.focal < 0 || o.min_matches < 0) {
        fprintf(stderr, "nerfcl colmap: --min-registered must be in (0, 1], --focal and --min-matches positive\n");
        return 2;
    }
    nc_app_out out = nc_cli_out("nerfcl colmap");
    nc_status s = nc_sfm_run(&o, &out);
    return s == NC_OK ? 0 : nc_cli_fail("nerfcl colmap", s);
}
