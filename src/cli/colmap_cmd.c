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
            "fewer than F of the photos register; a given N is used as it is.  Fails, keeping the work in\n"
            "SCENE_DIR.partial/, when a stage fails or fewer than F (0.5) of the photos register.\n");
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
    char work[4200], log[4300], db[4300], sparse[4300], undist[4300], path[4400], model_dir[4400], note[512];
    nc_colmap_model m;
    memset(&m, 0, sizeof m);
    nc_colmap_view_graph vg = {0}; /* freed at done */
    nc_view_graph_stats vs = {0};  /* of the view graph at the threshold last mapped */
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
    snprintf(path, sizeof path, "%s/colmap", work);
    snprintf(db, sizeof db, "%s/colmap/database.db", work);
    snprintf(sparse, sizeof sparse, "%s/colmap/sparse", work);
    snprintf(undist, sizeof undist, "%s/undistorted", work);
    if (mkdir(path, 0755) != 0 || mkdir(sparse, 0755) != 0) {
        fprintf(stderr, "nerfcl colmap: %s: cannot create directories: %s\n", path, strerror(errno));
        goto done;
    }
    if (!strcmp(matcher, "auto"))
        matcher = n_photos <= 300 ? "exhaustive" : "sequential";
    printf("nerfcl colmap: %d photos in %s, camera model %s (%s), %s matching; log %s\n", n_photos, photos, model,
           single ? "one shared camera" : "one per photo", matcher, log);
    runner r = {exe, log};
    int mapped = 0;
    char thr[32], fl[256];
    snprintf(thr, sizeof thr, "%d", threads);
    {
        char *a[32];
        int k = 0;
        a[k++] = exe, a[k++] = "feature_extractor", a[k++] = "--database_path", a[k++] = db;
        a[k++] = "--image_path", a[k++] = (char *)photos, a[k++] = "--ImageReader.camera_model", a[k++] = (char *)model;
        a[k++] = "--ImageReader.single_camera", a[k++] = single ? "1" : "0";
        a[k++] = "--SiftExtraction.use_gpu", a[k++] = "0", a[k++] = "--SiftExtraction.num_threads", a[k++] = thr;
        if (focal > 0) { /* COLMAP's prior for photos without EXIF: focal = factor x max(w, h) */
            nc_image img;
            snprintf(path, sizeof path, "%s/%s", photos, names[0]);
            if (nc_image_read(path, &img) != NC_OK) {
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
        if (run_stage(&r, 1, 4, "feature extraction", a, 0) != 0)
            goto done;
    }
    {
        char *a[32];
        int k = 0;
        char mt[64];
        snprintf(mt, sizeof mt, "%s_matcher", matcher);
        a[k++] = exe, a[k++] = mt, a[k++] = "--database_path", a[k++] = db;
        a[k++] = "--SiftMatching.use_gpu", a[k++] = "0", a[k++] = "--SiftMatching.num_threads", a[k++] = thr;
        if (!strcmp(matcher, "vocab_tree"))
            a[k++] = "--VocabTreeMatching.vocab_tree_path", a[k++] = (char *)vocab;
        a[k] = NULL;
        if (run_stage(&r, 2, 4, "feature matching", a, 0) != 0)
            goto done;
    }
    /* the view-graph threshold from the verified matches, unless given */
    int chosen = min_matches > 0 ? 0 : 1;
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
        char *a[] = {exe, "mapper", "--database_path", db, "--image_path", (char *)photos, "--output_path", sparse,
                     "--Mapper.num_threads", thr, "--Mapper.min_num_matches", mm,
                     fix_focal ? "--Mapper.ba_refine_focal_length" : NULL, "0", NULL};
        mapped = run_stage(&r, 3, 4, stage, a, 1) == 0;
        /* the model with the most registered images (the mapper fails when
         * it could not make any: that is "registered no photos") */
        snprintf(path, sizeof path, "%s/colmap", work);
        int have = nc_colmap_find(path, model_dir, sizeof model_dir, note, sizeof note) == NC_OK;
        nc_colmap_free(&m);
        if (have && nc_colmap_read(model_dir, &m) != NC_OK) {
            fprintf(stderr, "nerfcl colmap: %s\n", nc_last_error());
            goto done;
        }
        int enough = have && m.n_images >= 2 && m.n_images >= min_reg * n_photos;
        int next = chosen ? nc_view_graph_next(min_matches) : 0;
        if (enough || !next) {
            if (!have) {
                char last[400];
                last_log_line(log, last, sizeof last);
                fprintf(stderr,
                        "nerfcl colmap: mapping registered none of the %d photos (%s; see %s, last line: %s): "
                        "at --min-matches %d the view graph kept %d of %d verified pairs, %d photo(s) had fewer "
                        "than 3, the largest connected part %d photos%s%s\n",
                        n_photos, mapped ? "no model" : "colmap mapper failed", log, last, min_matches,
                        vs.pairs_kept, vg.n_pairs, vs.weak_photos, vs.largest_part,
                        vg.n_pairs < n_photos ? "; too few matching pairs: the photos overlap too little or have "
                                                "too little texture"
                                              : "",
                        focal > 0 ? "" : "; --focal PX may help photos without EXIF");
                goto done;
            }
            break;
        }
        printf("registered %d of %d photos at --min-matches %d (below --min-registered %g); relaxing to %d\n",
               have ? m.n_images : 0, n_photos, min_matches, min_reg, next);
        min_matches = next;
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
        printf("registered %d of %d photos at --min-matches %d, %ld points, mean reprojection error %.3f px\n",
               m.n_images, n_photos, min_matches, m.n_points, m.mean_error);
        fflush(stdout);
        if (m.n_images < 2 || m.n_images < min_reg * n_photos) {
            fprintf(stderr,
                    "nerfcl colmap: only %d of %d photos registered (--min-registered %g) at --min-matches %d%s: "
                    "the view graph kept %d of %d verified pairs, %d photo(s) with fewer than 3, the largest "
                    "connected part %d photos; see %s; the work is in %s\n",
                    m.n_images, n_photos, min_reg, min_matches, chosen ? " (the loosest tried)" : " (given)",
                    vs.pairs_kept, vg.n_pairs, vs.weak_photos, vs.largest_part, log, work);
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
    for (int i = 0; names && i < n_photos; i++)
        free(names[i]);
    free(names);
    return rc;
}
