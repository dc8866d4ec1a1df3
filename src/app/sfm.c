/* COLMAP as the application runs it (sfm.h): feature extraction,
 * matching, the mapper, the judge, the undistorter to PINHOLE images.
 * Everything is built in SCENE.partial/ (COLMAP's output streamed to
 * SCENE.partial/colmap.log) and renamed to SCENE only when every stage
 * succeeded and enough photos were registered reliably, so a failed or
 * killed run never leaves something that looks like a scene. */
#define _POSIX_C_SOURCE 200809L
#include "sfm.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "nerfcl/colmap.h"
#include "nerfcl/colmap_db.h"
#include "nerfcl/env.h"
#include "nerfcl/image.h"
#include "proc.h"

void nc_sfm_defaults(nc_sfm_opts *o)
{
    memset(o, 0, sizeof *o);
    o->model = "SIMPLE_RADIAL";
    o->matcher = "auto";
    o->min_reg = NC_SFM_MIN_REG;
    o->threads = -1;
    o->single = 1;
}

typedef struct {
    char *exe;
    const char *log;
    const nc_app_out *out;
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
    nc_say(r->out, "[%d/%d] %s ...", stage, n_stages, what);
    double t0 = nc_now();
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
        nc_say(r->out, " failed\n");
        nc_set_error(NC_ERR_IO, "%s failed: %s could not be started", what, r->exe);
        return -1;
    }
    int ok = WIFEXITED(status) && WEXITSTATUS(status) == 0;
    nc_say(r->out, ok ? " done (%.0f s)\n" : " failed (%.0f s)\n", nc_now() - t0);
    if (!ok && !quiet) {
        char last[400];
        last_log_line(r->log, last, sizeof last);
        if (WIFSIGNALED(status))
            nc_set_error(NC_ERR_IO, "%s failed: colmap was killed by signal %d; see %s (last line: %s)", what,
                    WTERMSIG(status), r->log, last);
        else
            nc_set_error(NC_ERR_IO, "%s failed: colmap exited with %d; see %s (last line: %s)", what,
                    WEXITSTATUS(status), r->log, last);
    }
    return ok ? 0 : -1;
}

/* one mapper run at a threshold into sparse (reset first), its largest
 * model read and judged by the verified matches */
typedef struct {
    const runner *r;
    const char *db, *photos, *path, *sparse, *thr;
    int min_matches;
    int min_model; /* models of fewer photos are discarded (0: COLMAP's 10) */
    int fix_focal, relaxed;
} map_job;
typedef struct {
    nc_colmap_model *m;
    nc_colmap_judgement *jd;
    char *model_dir;
    size_t dir_len;
    char *note;
    size_t note_len;
    int mapped, have, reliable;
} map_result;

static nc_status map_once(const map_job *j, map_result *o)
{
    char mm[32], ms[32], stage[160];
    snprintf(mm, sizeof mm, "%d", j->min_matches);
    snprintf(ms, sizeof ms, "%d", j->min_model);
    snprintf(stage, sizeof stage, "mapping (incremental SfM, --min-matches %d%s%s%s)", j->min_matches,
             j->min_model ? ", discarding models under " : "", j->min_model ? ms : "", j->min_model ? " photos" : "");
    if (nc_remove_tree(j->sparse) != 0 || mkdir(j->sparse, 0755) != 0)
        return nc_set_error(NC_ERR_IO, "%s: cannot reset: %s", j->sparse, strerror(errno));
    char *b[32] = {j->r->exe, "mapper", "--database_path", (char *)j->db, "--image_path", (char *)j->photos,
                   "--output_path", (char *)j->sparse, "--Mapper.num_threads", (char *)j->thr,
                   "--Mapper.min_num_matches", mm};
    int kb = 12;
    if (j->fix_focal)
        b[kb++] = "--Mapper.ba_refine_focal_length", b[kb++] = "0";
    if (j->relaxed) /* a photo registers from fewer inliers, the first pair too (sfm.h) */
        b[kb++] = "--Mapper.abs_pose_min_num_inliers", b[kb++] = NC_STR(NC_SFM_RELAXED_INLIERS),
        b[kb++] = "--Mapper.init_min_num_inliers", b[kb++] = NC_STR(NC_SFM_RELAXED_INIT);
    if (j->min_model)
        b[kb++] = "--Mapper.min_model_size", b[kb++] = ms;
    b[kb] = NULL;
    o->mapped = run_stage(j->r, 3, 4, stage, b, 1) == 0;
    /* the model with the most registered images (the mapper fails when
     * it could not make any: that is "registered no photos") */
    o->have = nc_colmap_find(j->path, o->model_dir, o->dir_len, o->note, o->note_len) == NC_OK;
    nc_colmap_free(o->m);
    nc_colmap_judgement_free(o->jd);
    if (o->have && nc_colmap_read(o->model_dir, o->m) != NC_OK)
        return NC_ERR_IO; /* the message is set */
    /* judged by the verified matches: only the reliable photos count */
    if (o->have && nc_colmap_judge(j->db, o->m, NC_SFM_JUDGE_PX, o->jd) != NC_OK)
        return NC_ERR_IO;
    o->reliable = o->have ? o->m->n_images - o->jd->n_unreliable : 0;
    return NC_OK;
}

nc_status nc_sfm_run(const nc_sfm_opts *o, const nc_app_out *ao)
{
    const char *photos = o->photos, *out = o->out, *model = o->model, *matcher = o->matcher, *vocab = o->vocab;
    nc_env env = nc_env_read();
    const char *prog = o->colmap ? o->colmap : env.colmap ? env.colmap : "colmap";
    double focal = o->focal, min_reg = o->min_reg;
    int threads = o->threads, single = o->single, fix_focal = o->fix_focal, min_matches = o->min_matches;
    int cm = nc_camera_model_from_name(model);
    if (cm < 0)
        return nc_set_error(NC_ERR_INVALID, "--camera-model: unknown camera model '%s' (SIMPLE_PINHOLE, PINHOLE, "
                            "SIMPLE_RADIAL, RADIAL, OPENCV, FULL_OPENCV, ...)", model);
    if (!strcmp(matcher, "vocab_tree") && (!vocab || access(vocab, R_OK) != 0))
        return nc_set_error(NC_ERR_INVALID, "--matcher vocab_tree needs --vocab-tree FILE (a COLMAP vocabulary tree%s%s)",
                            vocab ? "; cannot read " : "", vocab ? vocab : "");
    if (strcmp(matcher, "auto") && strcmp(matcher, "exhaustive") && strcmp(matcher, "sequential") &&
        strcmp(matcher, "vocab_tree"))
        return nc_set_error(NC_ERR_INVALID, "--matcher must be auto, exhaustive, sequential or vocab_tree, not '%s'",
                            matcher);
    if (!(min_reg > 0 && min_reg <= 1) || focal < 0 || min_matches < 0)
        return nc_set_error(NC_ERR_INVALID, "--min-registered must be in (0, 1], --focal and --min-matches positive");
    char exe[4200];
    if (!nc_find_program(prog, exe, sizeof exe))
        return nc_set_error(NC_ERR_IO, "the COLMAP program '%s' is not installed or not executable (Debian: apt-get "
                        "install colmap; or --colmap PATH)", prog);
    int n_photos = 0;
    char **names = nc_list_images(photos, &n_photos);
    if (!names)
        return nc_set_error(NC_ERR_IO, "%s: cannot open the photo directory", photos);
    nc_status st = NC_ERR_IO;
    char work[4200], log[4300], db[4500], sparse[4500], undist[4300], path[4400], model_dir[4600], note[512];
    nc_colmap_model m;
    memset(&m, 0, sizeof m);
    nc_colmap_view_graph vg = {0}; /* freed at done */
    nc_view_graph_stats vs = {0};  /* of the view graph at the threshold last mapped */
    nc_colmap_judgement jd = {0};  /* of the model last mapped */
    if (n_photos < 2) {
        st = nc_set_error(NC_ERR_IO, "%s: %d photos (.png/.jpg/.tif) found; COLMAP needs at least 2, better 20+",
                photos, n_photos);
        goto done;
    }
    if (nc_is_dir(out)) {
        st = nc_set_error(NC_ERR_IO, "%s already exists; remove it or choose another --out", out);
        goto done;
    }
    snprintf(work, sizeof work, "%s.partial", out);
    if (nc_remove_tree(work) != 0 || mkdir(work, 0755) != 0) {
        st = nc_set_error(NC_ERR_IO, "%s: cannot create the work directory: %s", work, strerror(errno));
        goto done;
    }
    snprintf(log, sizeof log, "%s/colmap.log", work);
    snprintf(undist, sizeof undist, "%s/undistorted", work);
    if (!strcmp(matcher, "auto"))
        matcher = n_photos <= NC_SFM_EXHAUSTIVE_MAX ? "exhaustive" : "sequential";
    nc_say(ao, "nerfcl colmap: %d photos in %s, camera model %s (%s), %s matching; log %s\n", n_photos, photos, model,
           single ? "one shared camera" : "one per photo", matcher, log);
    runner r = {exe, log, ao};
    int chosen = min_matches > 0 ? 0 : 1; /* the view-graph threshold chosen from the matches */
    int mapped = 0, have = 0, reliable = 0, best_level = -1, best_reliable = -1, best_mm = 0;
    char thr[32], fl[4400], best_dir[4600] = "", best_db[4500] = "";
    char second[160] = "", best_second[160] = ""; /* what mapping again gave, when the first was kept */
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
            st = nc_set_error(NC_ERR_IO, "%s: cannot create directories: %s", path, strerror(errno));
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
                a[k++] = "--SiftExtraction.peak_threshold", a[k++] = NC_STR(NC_SFM_MORE_PEAK),
                a[k++] = "--SiftExtraction.max_num_features", a[k++] = NC_STR(NC_SFM_MORE_MAX);
            if (focal > 0) { /* COLMAP's prior for photos without EXIF: focal = factor x max(w, h) */
                nc_image img;
                snprintf(fl, sizeof fl, "%s/%s", photos, names[0]);
                if (nc_image_read(fl, &img) != NC_OK) {
                    st = NC_ERR_IO; /* the message is set */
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
            st = NC_ERR_IO; /* the message is set */
            goto done;
        }
        char why[512];
        if (chosen) {
            min_matches = nc_view_graph_choose(&vg, why, sizeof why);
            nc_say(ao, "%s\n", why);
        }
        for (;;) {
            nc_view_graph_stats_at(&vg, min_matches, 3, &vs);
            map_job job = {&r, db, photos, path, sparse, thr, min_matches, 0, fix_focal, level == 2};
            map_result res = {&m, &jd, model_dir, sizeof model_dir, note, sizeof note, 0, 0, 0};
            if (map_once(&job, &res) != NC_OK)
                goto done; /* the message is set */
            /* COLMAP keeps the first model of 10+ photos, and no photo of it
             * starts another: on data/forward's matches of one run (COLMAP's
             * matching is not deterministic) the mapper stopped at 10 of 48
             * connected photos at every threshold, where told to discard
             * models of 10 or fewer it went on to register all 48 (worst
             * camera 1.6% of the extent off); likewise garden 17 -> 50 and
             * 37 -> 51 of 96.  So while a model falls short and the view
             * graph connects more photos than it holds, the mapper runs once
             * more discarding models of that size, and the better is kept. */
            second[0] = 0;
            if (res.have && res.reliable < min_reg * n_photos && m.n_images < vs.largest_part) {
                char first[4600];
                snprintf(first, sizeof first, "%s-first", sparse);
                nc_colmap_model m1 = m;
                nc_colmap_judgement jd1 = jd;
                map_result r1 = res;
                char dir1[4600], note1[512];
                snprintf(dir1, sizeof dir1, "%s", model_dir);
                snprintf(note1, sizeof note1, "%s", note);
                memset(&m, 0, sizeof m);
                memset(&jd, 0, sizeof jd);
                nc_say(ao, "registered %d of %d photos at --min-matches %d (%d reliable) where the view graph connects "
                       "%d: COLMAP keeps the first model of 10 or more photos; mapping again discarding models of %d "
                       "or fewer\n", m1.n_images, n_photos, min_matches, r1.reliable, vs.largest_part, m1.n_images);
                if (rename(sparse, first) != 0) {
                    nc_colmap_free(&m1);
                    nc_colmap_judgement_free(&jd1);
                    st = nc_set_error(NC_ERR_IO, "%s: cannot rename: %s", sparse, strerror(errno));
                    goto done;
                }
                job.min_model = m1.n_images + 1;
                nc_status rs = map_once(&job, &res);
                int better = rs == NC_OK && res.have && res.reliable > r1.reliable;
                if (rs == NC_OK)
                    nc_say(ao, "the second mapping registered %d (%d reliable): keeping the %s\n",
                           res.have ? m.n_images : 0, res.reliable, better ? "second" : "first");
                if (better) {
                    nc_colmap_free(&m1);
                    nc_colmap_judgement_free(&jd1);
                    rs = nc_remove_tree(first) == 0 ? NC_OK : nc_set_error(NC_ERR_IO, "%s: cannot remove", first);
                } else {
                    snprintf(second, sizeof second, "; mapping again discarding models of %d photos or fewer "
                             "registered %d", m1.n_images, res.have ? m.n_images : 0);
                    nc_colmap_free(&m);
                    nc_colmap_judgement_free(&jd);
                    m = m1, jd = jd1, res = r1;
                    snprintf(model_dir, sizeof model_dir, "%s", dir1);
                    snprintf(note, sizeof note, "%s", note1);
                    if (rs == NC_OK && (nc_remove_tree(sparse) != 0 || rename(first, sparse) != 0))
                        rs = nc_set_error(NC_ERR_IO, "%s: cannot restore the first mapping: %s", first, strerror(errno));
                }
                if (rs != NC_OK)
                    goto done; /* the message is set */
            }
            mapped = res.mapped, have = res.have, reliable = res.reliable;
            int enough = have && reliable >= 2 && reliable >= min_reg * n_photos;
            int next = chosen ? nc_view_graph_next(min_matches) : 0;
            if (enough || !next)
                break;
            nc_say(ao, "registered %d of %d photos at --min-matches %d (%d reliable: below --min-registered %g); "
                   "relaxing to %d\n", have ? m.n_images : 0, n_photos, min_matches, reliable, min_reg, next);
            min_matches = next;
        }
        if (reliable > best_reliable) {
            best_level = level, best_reliable = reliable, best_mm = min_matches;
            snprintf(best_dir, sizeof best_dir, "%s", have ? model_dir : "");
            snprintf(best_db, sizeof best_db, "%s", db);
            snprintf(best_second, sizeof best_second, "%s", second);
        }
        /* more features are tried while fewer than NC_SFM_KEEP_FRAC of the
         * photos are registered reliably (the fewer, the better kept) */
        if (reliable >= 2 && reliable >= NC_SFM_KEEP_FRAC * n_photos)
            break;
        if (level == 0) {
            double kp = nc_colmap_db_mean_keypoints(db);
            nc_say(ao, "%d of %d photos registered reliably (below %.0f%%); the photos have %.0f SIFT features each on "
                   "average: extracting more (peak threshold %g instead of 0.0067, up to %d a photo) and "
                   "mapping again\n", reliable, n_photos, 100.0 * NC_SFM_KEEP_FRAC, kp, NC_SFM_MORE_PEAK,
                   NC_SFM_MORE_MAX);
        } else if (level == 1)
            nc_say(ao, "%d of %d photos registered reliably with more features (best so far %d); mapping again with "
                   "relaxed registration (%d inliers a photo instead of 30, %d for the first pair instead of 100), "
                   "the judge removing what it misplaces\n", reliable, n_photos, best_reliable, NC_SFM_RELAXED_INLIERS,
                   NC_SFM_RELAXED_INIT);
    }
    static const char *level_name[3] = {"COLMAP's features", "more features", "more features and relaxed registration"};
    nc_say(ao, "taking the try with %s: %d photos registered reliably\n", level_name[best_level < 0 ? 0 : best_level],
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
        if (nc_colmap_read(model_dir, &m) != NC_OK || nc_colmap_judge(db, &m, NC_SFM_JUDGE_PX, &jd) != NC_OK ||
            nc_colmap_db_read(db, &vg) != NC_OK) {
            st = NC_ERR_IO; /* the message is set */
            goto done;
        }
        nc_view_graph_stats_at(&vg, min_matches, 3, &vs);
    }
    if (!have) {
        char last[400];
        last_log_line(log, last, sizeof last);
        st = nc_set_error(NC_ERR_IO,
                "mapping registered none of the %d photos (%s; see %s, last line: %s), with COLMAP's "
                "features and with more (%.0f a photo): at --min-matches %d the view graph kept %d of %d verified "
                "pairs, %d photo(s) had fewer than 3, the largest connected part %d photos%s%s",
                n_photos, mapped ? "no model" : "colmap mapper failed", log, last, nc_colmap_db_mean_keypoints(db),
                min_matches, vs.pairs_kept, vg.n_pairs, vs.weak_photos, vs.largest_part,
                vg.n_pairs < n_photos ? "; too few matching pairs: the photos overlap too little or have "
                                        "too little texture"
                                      : "",
                focal > 0 ? "" : "; --focal PX may help photos without EXIF");
        goto done;
    }
    if (note[0])
        nc_say(ao, "%s\n", note);
    {
        int missing = 0;
        for (int i = 0; i < n_photos; i++) {
            int found = 0;
            for (int j = 0; j < m.n_images && !found; j++)
                found = !strcmp(m.images[j].name, names[i]);
            if (!found)
                nc_say(ao, "%s %s", missing++ ? "," : "not registered:", names[i]);
        }
        if (missing)
            nc_say(ao, "\n");
        nc_say(ao, "registered %d of %d photos at --min-matches %d, %ld points (mean track %.2f images), mean "
               "reprojection error %.3f px\n",
               m.n_images, n_photos, min_matches, m.n_points, m.mean_track, m.mean_error);
        nc_say(ao, "judged by the verified matches: %.1f%% of %ld (%d pairs of reliable photos) lie within %.0f px of "
               "the model's epipolar geometry; %d photo(s) unreliable (%d whose matches or transfers mostly disagree "
               "with where the model put them, %d whose pose rests on fewer than %d of the model's points, COLMAP's "
               "own minimum to register a photo)\n",
               100.0 * (double)jd.agree / (double)(jd.matches ? jd.matches : 1), jd.matches, jd.pairs, jd.max_err,
               jd.n_unreliable, jd.n_unreliable - jd.n_few_points, jd.n_few_points, NC_COLMAP_MIN_POSE_POINTS);
        reliable = m.n_images - jd.n_unreliable;
        if (reliable < 2 || reliable < min_reg * n_photos) {
            if (jd.n_unreliable)
                st = nc_set_error(NC_ERR_IO,
                        "only %d of %d photos registered reliably (--min-registered %g) at "
                        "--min-matches %d%s: of the %d registered, %d disagree with their own verified matches "
                        "and %d rest on fewer than %d points%s; see %s; the work is in %s",
                        reliable, n_photos, min_reg, min_matches, chosen ? " (the loosest tried)" : " (given)",
                        m.n_images, jd.n_unreliable - jd.n_few_points, jd.n_few_points, NC_COLMAP_MIN_POSE_POINTS,
                        best_second, log, work);
            else
                st = nc_set_error(NC_ERR_IO,
                        "only %d of %d photos registered (--min-registered %g) at --min-matches %d%s: "
                        "the view graph kept %d of %d verified pairs, %d photo(s) with fewer than 3, the largest "
                        "connected part %d photos%s; see %s; the work is in %s",
                        m.n_images, n_photos, min_reg, min_matches, chosen ? " (the loosest tried)" : " (given)",
                        vs.pairs_kept, vg.n_pairs, vs.weak_photos, vs.largest_part, best_second, log, work);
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
            st = nc_set_error(NC_ERR_IO, "%s: cannot write: %s", f ? judged : list, strerror(errno));
            if (f)
                fclose(f);
            goto done;
        }
        nc_say(ao, "left out as unreliable:");
        for (int i = 0, k = 0; i < m.n_images; i++)
            if (jd.im[i].unreliable) {
                fprintf(f, "%s\n", m.images[i].name);
                if (jd.im[i].unreliable == NC_JUDGED_FEW_POINTS)
                    nc_say(ao, "%s %s (%d points)", k++ ? "," : "", m.images[i].name, jd.im[i].points);
                else
                    nc_say(ao, "%s %s (%ld of %ld matches, %ld of %ld transfers agree)", k++ ? "," : "",
                           m.images[i].name, jd.im[i].agree, jd.im[i].matches, jd.im[i].transfer_agree,
                           jd.im[i].transfers);
            }
        nc_say(ao, "\n");
        fclose(f);
        char *a[] = {exe, "image_deleter", "--input_path", model_dir, "--output_path", judged, "--image_names_path",
                     list, NULL};
        if (run_stage(&r, 3, 4, "leaving the unreliable photos out of the model", a, 0) != 0)
            goto done;
        snprintf(model_dir, sizeof model_dir, "%s", judged);
        nc_colmap_free(&m);
        if (nc_colmap_read(model_dir, &m) != NC_OK) {
            st = NC_ERR_IO; /* the message is set */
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
        ok = ok && nc_remove_tree(undist) == 0;
        /* the scene must load before it is presented as one */
        nc_scene s;
        nc_llff_options o;
        nc_llff_defaults(&o);
        o.holdout = 0;
        if (!ok || nc_scene_load_colmap(work, "train", 1, &o, &s) != NC_OK) {
            st = nc_set_error(NC_ERR_IO, "%s: the undistorted scene does not load: %s", work,
                    ok ? nc_last_error() : strerror(errno));
            goto done;
        }
        nc_scene_free(&s);
        if (rename(work, out) != 0) {
            st = nc_set_error(NC_ERR_IO, "cannot rename %s to %s: %s", work, out, strerror(errno));
            goto done;
        }
    }
    nc_say(ao, "scene %s: %d registered photos (undistorted, PINHOLE); train it with 'nerfcl train %s --out RUN'\n", out,
           m.n_images, out);
    st = NC_OK;
done:
    nc_colmap_free(&m);
    nc_colmap_view_graph_free(&vg);
    nc_colmap_judgement_free(&jd);
    for (int i = 0; names && i < n_photos; i++)
        free(names[i]);
    free(names);
    return st;
}
