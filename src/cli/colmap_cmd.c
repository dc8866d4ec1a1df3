/* nerfcl colmap PHOTOS --out SCENE: camera poses from photos with the
 * colmap program (CPU SIFT, headless): feature extraction, matching, the
 * mapper, the undistorter to PINHOLE images.  Everything is built in
 * SCENE.partial/ (COLMAP's output streamed to SCENE.partial/colmap.log) and
 * renamed to SCENE only when every stage succeeded and enough photos were
 * registered, so a failed or killed run never leaves something that looks
 * like a scene. */
#define _POSIX_C_SOURCE 200809L
#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "nerfcl/colmap.h"
#include "nerfcl/colmap_db.h"
#include "proc.h"
#include "nerfcl/image.h"

static double now_s(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static int is_dir(const char *p)
{
    struct stat sb;
    return stat(p, &sb) == 0 && S_ISDIR(sb.st_mode);
}

/* rm -rf, for the work directory only */
static int remove_tree(const char *p)
{
    struct stat sb;
    if (lstat(p, &sb) != 0)
        return errno == ENOENT ? 0 : -1;
    if (S_ISDIR(sb.st_mode)) {
        DIR *d = opendir(p);
        if (!d)
            return -1;
        struct dirent *e;
        int rc = 0;
        while ((e = readdir(d))) {
            if (!strcmp(e->d_name, ".") || !strcmp(e->d_name, ".."))
                continue;
            char c[4200];
            snprintf(c, sizeof c, "%s/%s", p, e->d_name);
            rc |= remove_tree(c);
        }
        closedir(d);
        return rc | rmdir(p);
    }
    return unlink(p);
}

typedef struct {
    char *exe;
    const char *log;
} runner;

/* the last non-empty line of the log, for the error message */
static void last_log_line(const char *log, char *out, size_t len)
{
    out[0] = 0;
    FILE *f = fopen(log, "rb");
    if (!f)
        return;
    char line[512];
    while (fgets(line, sizeof line, f)) {
        size_t n = strlen(line);
        while (n && (line[n - 1] == '\n' || line[n - 1] == '\r' || line[n - 1] == ' '))
            line[--n] = 0;
        for (size_t i = 0; i < n; i++)
            if ((unsigned char)line[i] < 32)
                line[i] = ' ';
        if (n)
            snprintf(out, len, "%s", line);
    }
    fclose(f);
}

/* run exe with args (NULL-terminated), output appended to the log;
 * 0 on a zero exit */
static int run_stage(const runner *r, int stage, int n_stages, const char *what, char **args, int quiet)
{
    printf("[%d/%d] %s ...", stage, n_stages, what);
    fflush(stdout);
    double t0 = now_s();
    FILE *lf = fopen(r->log, "ab");
    if (lf) {
        fprintf(lf, "\n==== nerfcl colmap: %s:", what);
        for (char **a = args; *a; a++)
            fprintf(lf, " %s", *a);
        fprintf(lf, "\n");
        fclose(lf);
    }
    int status = nc_run_program(r->exe, args, r->log);
    if (status < 0) {
        printf(" failed\n");
        return -1;
    }
    int ok = WIFEXITED(status) && WEXITSTATUS(status) == 0;
    fflush(stdout);
    printf(ok ? " done (%.0f s)\n" : " failed (%.0f s)\n", now_s() - t0);
    if (!ok && !quiet) {
        char last[400];
        last_log_line(r->log, last, sizeof last);
        if (WIFSIGNALED(status))
            fprintf(stderr, "nerfcl colmap: %s failed: colmap was killed by signal %d; see %s (last line: %s)\n", what,
                    WTERMSIG(status), r->log, last);
        else
            fprintf(stderr, "nerfcl colmap: %s failed: colmap exited with %d; see %s (last line: %s)\n", what,
                    WEXITSTATUS(status), r->log, last);
    }
    return ok ? 0 : -1;
}

static void usage(FILE *f)
{
    fprintf(f,
            "usage: nerfcl colmap PHOTOS_DIR --out SCENE_DIR [--camera-model M] [--separate-cameras]\n"
            "                     [--matcher auto|exhaustive|sequential|vocab_tree] [--vocab-tree FILE]\n"
            "                     [--focal PX [--fix-focal]] [--min-matches N] [--min-registered F] [--threads N]\n"
            "                     [--colmap PROGRAM]\n"
            "Runs COLMAP (CPU SIFT, headless) on the photos: feature extraction (one shared camera\n"
            "unless --separate-cameras; model SIMPLE_RADIAL unless --camera-model), matching (auto:\n"
            "exhaustive up to 300 photos, else sequential), the mapper, and the undistorter to\n"
            "PINHOLE images, into SCENE_DIR (images/, sparse/, colmap.log, colmap/): train it with\n"
            "'nerfcl train SCENE_DIR --out RUN'.  --focal PX: the camera's focal length in pixels as\n"
            "a prior (refined unless --fix-focal); without it COLMAP starts from EXIF or 1.2 x the\n"
            "larger side, from which a forward-facing capture can settle on a wrong focal.  --min-matches N:\n"
            "photo pairs with fewer verified matches are left out of the mapper's view graph; by default\n"
            "it is chosen from the matches (printed): the strictest of 100, 70, 50, 35, 25, 15 that keeps\n"
            "95%% of the photos with 3+ pairs and connected (strict drops the wrong pairs repeated texture\n"
            "such as bricks makes; loose keeps small or soft-textured photos), relaxed step by step while\n"
            "fewer than F of the photos register; a given N is used as it is.  Matching is guided (matches\n"
            "searched again along each pair's verified geometry).  Every model is judged by the verified\n"
            "matches it did not fit: a photo most of whose matches lie more than 4 px from the model's\n"
            "epipolar lines, or whose keypoints triangulated from two other photos land more than 4 px off,\n"
            "is unreliable and left out of the scene (listed in colmap*/unreliable.txt).  While fewer than\n"
            "95%% of the photos register reliably, more features are extracted (SIFT peak threshold 0.002,\n"
            "8192 a photo) and then registration relaxed (15 inliers a photo, 50 for the first pair); the\n"
            "try with the most reliable photos is kept.  Fails, keeping the work in SCENE_DIR.partial/, when\n"
            "a stage fails or fewer than F (0.5) of the photos register reliably.\n");
}

int nc_cmd_colmap(int argc, char **argv)
{
    const char *photos = NULL, *out = NULL, *model = "SIMPLE_RADIAL", *matcher = "auto", *vocab = NULL;
    const char *prog = getenv("NERFCL_COLMAP") ? getenv("NERFCL_COLMAP") : "colmap";
    double focal = 0, min_reg = 0.5;
    int threads = -1, single = 1, fix_focal = 0, min_matches = 0; /* 0: chosen from the view graph */
    for (int i = 0; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
#define OPT(name) (!strcmp(a, name) && v && (i++, 1))
        if (OPT("--out"))
            out = v;
        else if (OPT("--camera-model"))
            model = v;
        else if (OPT("--matcher"))
            matcher = v;
        else if (OPT("--vocab-tree"))
            vocab = v;
        else if (OPT("--focal"))
            focal = atof(v);
        else if (OPT("--min-matches"))
            min_matches = atoi(v);
        else if (OPT("--min-registered"))
            min_reg = atof(v);
        else if (OPT("--threads"))
            threads = atoi(v);
        else if (OPT("--colmap"))
            prog = v;
        else if (!strcmp(a, "--separate-cameras"))
            single = 0;
        else if (!strcmp(a, "--fix-focal"))
            fix_focal = 1;
        else if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            usage(stdout);
            return 0;
        } else if (a[0] != '-' && !photos)
            photos = a;
        else {
            fprintf(stderr, "nerfcl colmap: unknown or incomplete option '%s'\n", a);
            usage(stderr);
            return 2;
        }
#undef OPT
    }
    if (!photos || !out) {
        usage(stderr);
        return 2;
    }
    int cm = nc_camera_model_from_name(model);
    if (cm < 0) {
        fprintf(stderr, "nerfcl colmap: --camera-model: unknown camera model '%s' (SIMPLE_PINHOLE, PINHOLE, "
                        "SIMPLE_RADIAL, RADIAL, OPENCV, FULL_OPENCV, ...)\n", model);
        return 2;
    }
    if (strcmp(matcher, "auto") && strcmp(matcher, "exhaustive") && strcmp(matcher, "sequential") &&
        strcmp(matcher, "vocab_tree")) {
        fprintf(stderr, "nerfcl colmap: --matcher must be auto, exhaustive, sequential or vocab_tree, not '%s'\n",
                matcher);
        return 2;
    }
    if (!strcmp(matcher, "vocab_tree") && (!vocab || access(vocab, R_OK) != 0)) {
        fprintf(stderr, "nerfcl colmap: --matcher vocab_tree needs --vocab-tree FILE (a COLMAP vocabulary tree%s%s)\n",
                vocab ? "; cannot read " : "", vocab ? vocab : "");
        return 2;
    }
    if (!(min_reg > 0 && min_reg <= 1) || focal < 0 || min_matches < 0) {
        fprintf(stderr, "nerfcl colmap: --min-registered must be in (0, 1], --focal and --min-matches positive\n");
        return 2;
    }
    char exe[4200];
    if (!nc_find_program(prog, exe, sizeof exe)) {
        fprintf(stderr, "nerfcl colmap: the COLMAP program '%s' is not installed or not executable (Debian: apt-get "
                        "install colmap; or --colmap PATH)\n", prog);
        return 2;
    }
    int n_photos = 0;
    char **names = nc_list_images(photos, &n_photos);
    if (!names) {
        fprintf(stderr, "nerfcl colmap: %s: cannot open the photo directory\n", photos);
        return 2;
    }
    int rc = 2;
    char work[4200], log[4300], db[4500], sparse[4500], undist[4300], path[4400], model_dir[4600], note[512];
    nc_colmap_model m;
    memset(&m, 0, sizeof m);
    nc_colmap_view_graph vg = {0}; /* freed at done */
    nc_view_graph_stats vs = {0};  /* of the view graph at the threshold last mapped */
    nc_colmap_judgement jd = {0};  /* of the model last mapped */
    if (n_photos < 2) {
        fprintf(stderr, "nerfcl colmap: %s: %d photos (.png/.jpg/.tif) found; COLMAP needs at least 2, better 20+\n",
                photos, n_photos);
        goto done;
    }
    if (is_dir(out)) {
        fprintf(stderr, "nerfcl colmap: %s already exists; remove it or choose another --out\n", out);
        goto done;
    }
    snprintf(work, sizeof work, "%s.partial", out);
    if (remove_tree(work) != 0 || mkdir(work, 0755) != 0) {
        fprintf(stderr, "nerfcl colmap: %s: cannot create the work directory: %s\n", work, strerror(errno));
        goto done;
    }
    snprintf(log, sizeof log, "%s/colmap.log", work);
    snprintf(undist, sizeof undist, "%s/undistorted", work);
    if (!strcmp(matcher, "auto"))
        matcher = n_photos <= 300 ? "exhaustive" : "sequential";
    printf("nerfcl colmap: %d photos in %s, camera model %s (%s), %s matching; log %s\n", n_photos, photos, model,
           single ? "one shared camera" : "one per photo", matcher, log);
    runner r = {exe, log};
    int chosen = min_matches > 0 ? 0 : 1; /* the view-graph threshold chosen from the matches */
    int mapped = 0, have = 0, reliable = 0, best_level = -1, best_reliable = -1, best_mm = 0;
    char thr[32], fl[4400], best_dir[4600] = "", best_db[4500] = "";
    snprintf(thr, sizeof thr, "%d", threads);
    /* level 0: COLMAP's SIFT defaults; level 1, when level 0 registers
     * too few photos reliably: more features (a third of the default peak
     * threshold, up to 8192 a photo), for small or soft-textured photos */
    static const char *level_dir[3] = {"colmap", "colmap-more", "colmap-relaxed"};
    for (int level = 0; level < 3; level++) {
        snprintf(path, sizeof path, "%s/%s", work, level_dir[level]);
        snprintf(db, sizeof db, "%s/%s/database.db", work, level_dir[level < 2 ? level : 1]);
        snprintf(sparse, sizeof sparse, "%s/sparse", path);
        if (mkdir(path, 0755) != 0 || mkdir(sparse, 0755) != 0) {
            fprintf(stderr, "nerfcl colmap: %s: cannot create directories: %s\n", path, strerror(errno));
            goto done;
        }
        char *a[40];
        int k = 0;
        if (level < 2) { /* level 2 maps level 1's matches again */
            a[k++] = exe, a[k++] = "feature_extractor", a[k++] = "--database_path", a[k++] = db;
            a[k++] = "--image_path", a[k++] = (char *)photos, a[k++] = "--ImageReader.camera_model", a[k++] = (char *)model;
            a[k++] = "--ImageReader.single_camera", a[k++] = single ? "1" : "0";
            a[k++] = "--SiftExtraction.use_gpu", a[k++] = "0", a[k++] = "--SiftExtraction.num_threads", a[k++] = thr;
            if (level)
                a[k++] = "--SiftExtraction.peak_threshold", a[k++] = "0.002", a[k++] = "--SiftExtraction.max_num_features",
                a[k++] = "8192";
            if (focal > 0) { /* COLMAP's prior for photos without EXIF: focal = factor x max(w, h) */
                nc_image img;
                snprintf(fl, sizeof fl, "%s/%s", photos, names[0]);
                if (nc_image_read(fl, &img) != NC_OK) {
                    fprintf(stderr, "nerfcl colmap: %s\n", nc_last_error());
                    goto done;
                }
                /* a prior COLMAP keeps as the starting point (and the mapper refines
                 * unless --fix-focal): f, cx, cy at the centre, distortion 0 */
                int simple = cm == NC_CM_SIMPLE_PINHOLE || cm == NC_CM_SIMPLE_RADIAL || cm == NC_CM_RADIAL ||
                             cm == NC_CM_SIMPLE_RADIAL_FISHEYE || cm == NC_CM_RADIAL_FISHEYE;
                int n = snprintf(fl, sizeof fl, simple ? "%.9g,%.9g,%.9g" : "%.9g,%.9g,%.9g,%.9g", focal,
                                 simple ? 0.5 * img.w : focal, simple ? 0.5 * img.h : 0.5 * img.w, 0.5 * img.h);
                for (int j = simple ? 3 : 4; j < nc_camera_model_params(cm) && n < (int)sizeof fl - 3; j++)
                    n += snprintf(fl + n, sizeof fl - (size_t)n, ",0");
                nc_image_free(&img);
                a[k++] = "--ImageReader.camera_params";
                a[k++] = fl;
            }
            a[k] = NULL;
            if (run_stage(&r, 1, 4, level ? "feature extraction (more features)" : "feature extraction", a, 0) != 0)
                goto done;
            /* guided matching (matches re-searched along each pair's verified
             * geometry): on the half-resolution forward photos the worst camera
             * came from 5-12% of the extent to 3.9%, on the 360 garden 36 to 50
             * photos registered, at about the same matching time */
            char mt[64];
            snprintf(mt, sizeof mt, "%s_matcher", matcher);
            k = 0;
            a[k++] = exe, a[k++] = mt, a[k++] = "--database_path", a[k++] = db;
            a[k++] = "--SiftMatching.use_gpu", a[k++] = "0", a[k++] = "--SiftMatching.num_threads", a[k++] = thr;
            a[k++] = "--SiftMatching.guided_matching", a[k++] = "1";
            if (!strcmp(matcher, "vocab_tree"))
                a[k++] = "--VocabTreeMatching.vocab_tree_path", a[k++] = (char *)vocab;
            a[k] = NULL;
            if (run_stage(&r, 2, 4, "feature matching (guided)", a, 0) != 0)
                goto done;
        }
        /* the view-graph threshold from the verified matches, unless given */
        nc_colmap_view_graph_free(&vg);
        if (nc_colmap_db_read(db, &vg) != NC_OK) {
            fprintf(stderr, "nerfcl colmap: %s\n", nc_last_error());
            goto done;
        }
        char why[512];
        if (chosen) {
            min_matches = nc_view_graph_choose(&vg, why, sizeof why);
            printf("%s\n", why);
        }
        for (;;) {
            nc_view_graph_stats_at(&vg, min_matches, 3, &vs);
            char mm[32], stage[96];
            snprintf(mm, sizeof mm, "%d", min_matches);
            snprintf(stage, sizeof stage, "mapping (incremental SfM, --min-matches %d)", min_matches);
            if (remove_tree(sparse) != 0 || mkdir(sparse, 0755) != 0) {
                fprintf(stderr, "nerfcl colmap: %s: cannot reset: %s\n", sparse, strerror(errno));
                goto done;
            }
            char *b[32] = {exe, "mapper", "--database_path", db, "--image_path", (char *)photos, "--output_path",
                           sparse, "--Mapper.num_threads", thr, "--Mapper.min_num_matches", mm};
            int kb = 12;
            if (fix_focal)
                b[kb++] = "--Mapper.ba_refine_focal_length", b[kb++] = "0";
            if (level == 2) /* a photo registers from 15 inliers (COLMAP: 30), the first pair from 50 (100) */
                b[kb++] = "--Mapper.abs_pose_min_num_inliers", b[kb++] = "15", b[kb++] = "--Mapper.init_min_num_inliers",
                b[kb++] = "50";
            b[kb] = NULL;
            mapped = run_stage(&r, 3, 4, stage, b, 1) == 0;
            /* the model with the most registered images (the mapper fails when
             * it could not make any: that is "registered no photos") */
            have = nc_colmap_find(path, model_dir, sizeof model_dir, note, sizeof note) == NC_OK;
            nc_colmap_free(&m);
            if (have && nc_colmap_read(model_dir, &m) != NC_OK) {
                fprintf(stderr, "nerfcl colmap: %s\n", nc_last_error());
                goto done;
            }
            /* judged by the verified matches: only the reliable photos count */
            nc_colmap_judgement_free(&jd);
            if (have && nc_colmap_judge(db, &m, 4.0, &jd) != NC_OK) {
                fprintf(stderr, "nerfcl colmap: %s\n", nc_last_error());
                goto done;
            }
            reliable = have ? m.n_images - jd.n_unreliable : 0;
            int enough = have && reliable >= 2 && reliable >= min_reg * n_photos;
            int next = chosen ? nc_view_graph_next(min_matches) : 0;
            if (enough || !next)
                break;
            printf("registered %d of %d photos at --min-matches %d (%d reliable: below --min-registered %g); "
                   "relaxing to %d\n", have ? m.n_images : 0, n_photos, min_matches, reliable, min_reg, next);
            min_matches = next;
        }
        if (reliable > best_reliable) {
            best_level = level, best_reliable = reliable, best_mm = min_matches;
            snprintf(best_dir, sizeof best_dir, "%s", have ? model_dir : "");
            snprintf(best_db, sizeof best_db, "%s", db);
        }
        /* more features are tried while fewer than 95% of the photos are
         * registered reliably (the fewer, the better kept) */
        if (reliable >= 2 && reliable >= 0.95 * n_photos)
            break;
        if (level == 0) {
            double kp = nc_colmap_db_mean_keypoints(db);
            printf("%d of %d photos registered reliably (below 95%%); the photos have %.0f SIFT features each on "
                   "average: extracting more (peak threshold 0.002 instead of 0.0067, up to 8192 a photo) and "
                   "mapping again\n", reliable, n_photos, kp);
        } else if (level == 1)
            printf("%d of %d photos registered reliably with more features (best so far %d); mapping again with "
                   "relaxed registration (15 inliers a photo instead of 30, 50 for the first pair instead of 100), "
                   "the judge removing what it misplaces\n", reliable, n_photos, best_reliable);
    }
    static const char *level_name[3] = {"COLMAP's features", "more features", "more features and relaxed registration"};
    printf("taking the try with %s: %d photos registered reliably\n", level_name[best_level < 0 ? 0 : best_level],
           best_reliable < 0 ? 0 : best_reliable);
    /* the best try, read and judged again when it was not the last */
    snprintf(db, sizeof db, "%s", best_db);
    min_matches = best_mm;
    have = best_dir[0] != 0;
    if (have && strcmp(best_dir, model_dir)) {
        snprintf(model_dir, sizeof model_dir, "%s", best_dir);
        nc_colmap_free(&m);
        nc_colmap_judgement_free(&jd);
        nc_colmap_view_graph_free(&vg);
        if (nc_colmap_read(model_dir, &m) != NC_OK || nc_colmap_judge(db, &m, 4.0, &jd) != NC_OK ||
            nc_colmap_db_read(db, &vg) != NC_OK) {
            fprintf(stderr, "nerfcl colmap: %s\n", nc_last_error());
            goto done;
        }
        nc_view_graph_stats_at(&vg, min_matches, 3, &vs);
    }
    if (!have) {
        char last[400];
        last_log_line(log, last, sizeof last);
        fprintf(stderr,
                "nerfcl colmap: mapping registered none of the %d photos (%s; see %s, last line: %s), with COLMAP's "
                "features and with more (%.0f a photo): at --min-matches %d the view graph kept %d of %d verified "
                "pairs, %d photo(s) had fewer than 3, the largest connected part %d photos%s%s\n",
                n_photos, mapped ? "no model" : "colmap mapper failed", log, last, nc_colmap_db_mean_keypoints(db),
                min_matches, vs.pairs_kept, vg.n_pairs, vs.weak_photos, vs.largest_part,
                vg.n_pairs < n_photos ? "; too few matching pairs: the photos overlap too little or have "
                                        "too little texture"
                                      : "",
                focal > 0 ? "" : "; --focal PX may help photos without EXIF");
        goto done;
    }
    if (note[0])
        printf("%s\n", note);
    {
        int missing = 0;
        for (int i = 0; i < n_photos; i++) {
            int found = 0;
            for (int j = 0; j < m.n_images && !found; j++)
                found = !strcmp(m.images[j].name, names[i]);
            if (!found)
                printf("%s %s", missing++ ? "," : "not registered:", names[i]);
        }
        if (missing)
            printf("\n");
        printf("registered %d of %d photos at --min-matches %d, %ld points (mean track %.2f images), mean "
               "reprojection error %.3f px\n",
               m.n_images, n_photos, min_matches, m.n_points, m.mean_track, m.mean_error);
        printf("judged by the verified matches: %.1f%% of %ld (%d pairs of reliable photos) lie within %.0f px of "
               "the model's epipolar geometry; %d photo(s) unreliable (most of their matches or transfers disagree with "
               "where the model put them)\n",
               100.0 * (double)jd.agree / (double)(jd.matches ? jd.matches : 1), jd.matches, jd.pairs, jd.max_err,
               jd.n_unreliable);
        fflush(stdout);
        reliable = m.n_images - jd.n_unreliable;
        if (reliable < 2 || reliable < min_reg * n_photos) {
            if (jd.n_unreliable)
                fprintf(stderr,
                        "nerfcl colmap: only %d of %d photos registered reliably (--min-registered %g) at "
                        "--min-matches %d%s: %d of the %d registered disagree with their own verified matches; see "
                        "%s; the work is in %s\n",
                        reliable, n_photos, min_reg, min_matches, chosen ? " (the loosest tried)" : " (given)",
                        jd.n_unreliable, m.n_images, log, work);
            else
                fprintf(stderr,
                        "nerfcl colmap: only %d of %d photos registered (--min-registered %g) at --min-matches %d%s: "
                        "the view graph kept %d of %d verified pairs, %d photo(s) with fewer than 3, the largest "
                        "connected part %d photos; see %s; the work is in %s\n",
                        m.n_images, n_photos, min_reg, min_matches, chosen ? " (the loosest tried)" : " (given)",
                        vs.pairs_kept, vg.n_pairs, vs.weak_photos, vs.largest_part, log, work);
            goto done;
        }
    }
    if (jd.n_unreliable) { /* the unreliable photos leave the model before it becomes a scene */
        char list[4600], judged[4600];
        size_t dl = strlen(db) - strlen("/database.db"); /* the try's directory */
        snprintf(list, sizeof list, "%.*s/unreliable.txt", (int)dl, db);
        snprintf(judged, sizeof judged, "%.*s/judged", (int)dl, db);
        FILE *f = fopen(list, "w");
        if (!f || mkdir(judged, 0755) != 0) {
            fprintf(stderr, "nerfcl colmap: %s: cannot write: %s\n", f ? judged : list, strerror(errno));
            if (f)
                fclose(f);
            goto done;
        }
        printf("left out as unreliable:");
        for (int i = 0, k = 0; i < m.n_images; i++)
            if (jd.im[i].unreliable) {
                fprintf(f, "%s\n", m.images[i].name);
                printf("%s %s (%ld of %ld matches, %ld of %ld transfers agree)", k++ ? "," : "", m.images[i].name,
                       jd.im[i].agree, jd.im[i].matches, jd.im[i].transfer_agree, jd.im[i].transfers);
            }
        printf("\n");
        fclose(f);
        char *a[] = {exe, "image_deleter", "--input_path", model_dir, "--output_path", judged, "--image_names_path",
                     list, NULL};
        if (run_stage(&r, 3, 4, "leaving the unreliable photos out of the model", a, 0) != 0)
            goto done;
        snprintf(model_dir, sizeof model_dir, "%s", judged);
        nc_colmap_free(&m);
        if (nc_colmap_read(model_dir, &m) != NC_OK) {
            fprintf(stderr, "nerfcl colmap: %s\n", nc_last_error());
            goto done;
        }
    }
    {
        char *a[] = {exe, "image_undistorter", "--image_path", (char *)photos, "--input_path", model_dir,
                     "--output_path", undist, "--output_type", "COLMAP", NULL};
        if (run_stage(&r, 4, 4, "undistortion to PINHOLE", a, 0) != 0)
            goto done;
    }
    {
        char from[4500], to[4500];
        int ok = 1;
        const char *moves[] = {"images", "sparse"};
        for (int i = 0; i < 2 && ok; i++) {
            snprintf(from, sizeof from, "%s/%s", undist, moves[i]);
            snprintf(to, sizeof to, "%s/%s", work, moves[i]);
            ok = rename(from, to) == 0;
        }
        ok = ok && remove_tree(undist) == 0;
        /* the scene must load before it is presented as one */
        nc_scene s;
        nc_llff_options o;
        nc_llff_defaults(&o);
        o.holdout = 0;
        if (!ok || nc_scene_load_colmap(work, "train", 1, &o, &s) != NC_OK) {
            fprintf(stderr, "nerfcl colmap: %s: the undistorted scene does not load: %s\n", work,
                    ok ? nc_last_error() : strerror(errno));
            goto done;
        }
        nc_scene_free(&s);
        if (rename(work, out) != 0) {
            fprintf(stderr, "nerfcl colmap: cannot rename %s to %s: %s\n", work, out, strerror(errno));
            goto done;
        }
    }
    printf("scene %s: %d registered photos (undistorted, PINHOLE); train it with 'nerfcl train %s --out RUN'\n", out,
           m.n_images, out);
    rc = 0;
done:
    nc_colmap_free(&m);
    nc_colmap_view_graph_free(&vg);
    nc_colmap_judgement_free(&jd);
    for (int i = 0; names && i < n_photos; i++)
        free(names[i]);
    free(names);
    return rc;
}
