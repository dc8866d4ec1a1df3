/* COLMAP models and scenes: the .bin and .txt readers on a model written by
 * the real COLMAP (tests/data/colmap: the mapper's model of 8 of the forward
 * photos, and COLMAP's own text conversion of it), the quaternion
 * convention against an independent rotation and against the true
 * Blender-format poses, normalisation at the scale extremes, and bad inputs.
 *
 *   test_colmap SCRATCH DATA FIXTURES
 *   test_colmap --align MODEL_DIR TRANSFORMS.json N_PHOTOS
 *       (the integration check of tests/test_colmap.sh: registered fraction,
 *        worst centre error in % of the cameras' extent, worst rotation) */
#define _DEFAULT_SOURCE
#include <cjson/cJSON.h>
#include <math.h>
#include <sqlite3.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "harness.h"
#include "nerfcl/backend.h"
#include "nerfcl/colmap.h"
#include "nerfcl/colmap_db.h"
#include "nerfcl/image.h"
#include "nerfcl/scene.h"

/* ---- the true poses (transforms.json: OpenGL camera-to-world) ------------ */

#define TC_MAX 256 /* photos the alignment handles */

typedef struct {
    int n;
    char name[TC_MAX][128];
    double m[TC_MAX][3][4];
} true_poses;

static int load_true(const char *path, true_poses *tp)
{
    FILE *f = fopen(path, "rb");
    if (!f)
        return 0;
    static char buf[1 << 20];
    size_t n = fread(buf, 1, sizeof buf - 1, f);
    fclose(f);
    buf[n] = 0;
    cJSON *root = cJSON_Parse(buf), *fr, *it;
    tp->n = 0;
    if (!root || !(fr = cJSON_GetObjectItem(root, "frames")))
        return 0;
    cJSON_ArrayForEach(it, fr)
    {
        if (tp->n == TC_MAX)
            break;
        const char *fp = cJSON_GetStringValue(cJSON_GetObjectItem(it, "file_path"));
        cJSON *tm = cJSON_GetObjectItem(it, "transform_matrix");
        if (!fp || !tm)
            continue;
        const char *b = strrchr(fp, '/');
        snprintf(tp->name[tp->n], sizeof tp->name[0], "%s", b ? b + 1 : fp);
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 4; c++)
                tp->m[tp->n][r][c] = cJSON_GetArrayItem(cJSON_GetArrayItem(tm, r), c)->valuedouble;
        tp->n++;
    }
    cJSON_Delete(root);
    return tp->n > 0;
}

/* ---- similarity alignment ------------------------------------------------- */

static double det3(const double a[3][3])
{
    return a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0]) +
           a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]);
}

/* the rotation nearest M (orthogonal polar factor, Newton: R = (R + R^-T) / 2) */
static void nearest_rotation(const double M[3][3], double R[3][3])
{
    memcpy(R, M, sizeof(double) * 9);
    for (int it = 0; it < 60; it++) {
        double d = det3((const double(*)[3])R), inv_t[3][3];
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 3; c++) { /* (R^-1)^T = cofactor / det */
                int r1 = (r + 1) % 3, r2 = (r + 2) % 3, c1 = (c + 1) % 3, c2 = (c + 2) % 3;
                inv_t[r][c] = (R[r1][c1] * R[r2][c2] - R[r1][c2] * R[r2][c1]) / d;
            }
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 3; c++)
                R[r][c] = 0.5 * (R[r][c] + inv_t[r][c]);
    }
}

/* the check: rotation from the mean of the per-camera rotation
 * offsets, then scale and translation from the centres; worst centre error
 * in % of the true centres' extent (bounding-box diagonal), worst angle in
 * degrees, over the n matched cameras */
static void align(const double (*Re)[3][4], const double (*Rt)[3][4], int n, double *worst_c, double *worst_r,
                  double *err_c, double *err_r)
{
    double M[3][3] = {{0}}, Ra[3][3];
    for (int i = 0; i < n; i++) /* sum Rt Re^T */
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 3; c++)
                for (int k = 0; k < 3; k++)
                    M[r][c] += Rt[i][r][k] * Re[i][c][k];
    nearest_rotation((const double(*)[3])M, Ra);
    double *ce = malloc(sizeof(double) * 3 * n), me[3] = {0}, mt[3] = {0}, lo[3], hi[3];
    for (int k = 0; k < 3; k++)
        lo[k] = INFINITY, hi[k] = -INFINITY;
    for (int i = 0; i < n; i++)
        for (int r = 0; r < 3; r++) {
            ce[3 * i + r] = Ra[r][0] * Re[i][0][3] + Ra[r][1] * Re[i][1][3] + Ra[r][2] * Re[i][2][3];
            me[r] += ce[3 * i + r] / n;
            mt[r] += Rt[i][r][3] / n;
            lo[r] = fmin(lo[r], Rt[i][r][3]);
            hi[r] = fmax(hi[r], Rt[i][r][3]);
        }
    double num = 0, den = 0;
    for (int i = 0; i < n; i++)
        for (int r = 0; r < 3; r++) {
            num += (Rt[i][r][3] - mt[r]) * (ce[3 * i + r] - me[r]);
            den += (ce[3 * i + r] - me[r]) * (ce[3 * i + r] - me[r]);
        }
    double s = num / den, ext = sqrt((hi[0] - lo[0]) * (hi[0] - lo[0]) + (hi[1] - lo[1]) * (hi[1] - lo[1]) +
                                     (hi[2] - lo[2]) * (hi[2] - lo[2]));
    *worst_c = *worst_r = 0;
    for (int i = 0; i < n; i++) {
        double e2 = 0, tr = 0;
        for (int r = 0; r < 3; r++) {
            double d = s * (ce[3 * i + r] - me[r]) + mt[r] - Rt[i][r][3];
            e2 += d * d;
        }
        for (int r = 0; r < 3; r++) /* trace(Rt^T Ra Re) */
            for (int c = 0; c < 3; c++)
                for (int k = 0; k < 3; k++)
                    tr += Rt[i][k][c] * Ra[k][r] * Re[i][r][c];
        double ang = acos(fmax(-1.0, fmin(1.0, (tr - 1) / 2))) * 57.29577951308232;
        *worst_c = fmax(*worst_c, 100.0 * sqrt(e2) / ext);
        *worst_r = fmax(*worst_r, ang);
        if (err_c)
            err_c[i] = 100.0 * sqrt(e2) / ext, err_r[i] = ang;
    }
    free(ce);
}

/* a and b name the same photo: equal up to the extension (the garden's
 * photos are JPEG copies of the PNGs transforms.json names) */
static int same_photo(const char *a, const char *b)
{
    const char *ea = strrchr(a, '.'), *eb = strrchr(b, '.');
    size_t la = ea ? (size_t)(ea - a) : strlen(a), lb = eb ? (size_t)(eb - b) : strlen(b);
    return la == lb && !strncmp(a, b, la);
}

/* model poses matched by name to the true ones */
static int match_poses(const nc_colmap_model *m, const true_poses *tp, double (*Re)[3][4], double (*Rt)[3][4],
                       const char **names)
{
    int n = 0;
    for (int i = 0; i < m->n_images && n < TC_MAX; i++)
        for (int j = 0; j < tp->n; j++)
            if (same_photo(m->images[i].name, tp->name[j])) {
                nc_colmap_c2w(m->images[i].q, m->images[i].t, Re[n]);
                memcpy(Rt[n], tp->m[j], sizeof Rt[n]);
                if (names)
                    names[n] = m->images[i].name;
                n++;
            }
    return n;
}

/* bounds: at least min_frac of the photos registered, and of those at least
 * min_frac with the centre within centre_pct % of the cameras' extent and
 * the rotation within rot_deg (within_frac of them when given).  Not every
 * camera: COLMAP's mapper is not deterministic here (two runs of the same
 * photos differ in images.bin), and among 8 runs on data/forward one put a
 * single camera 16.6% / 2.6 degrees off while the other 47 stayed within
 * 3.1% / 0.7 degrees (a camera that far off now meets the model judge;
 * cameras that drift together, each agreeing with its neighbours, do not). */
static int cmd_align(const char *model_dir, const char *transforms, int n_photos, double min_frac, double centre_pct,
                     double rot_deg, double within_frac)
{
    nc_colmap_model m;
    true_poses tp;
    if (nc_colmap_read(model_dir, &m) != NC_OK) {
        fprintf(stderr, "%s\n", nc_last_error());
        return 1;
    }
    if (!load_true(transforms, &tp)) {
        fprintf(stderr, "%s: cannot read the true poses\n", transforms);
        return 1;
    }
    double Re[TC_MAX][3][4], Rt[TC_MAX][3][4], wc, wr, ec[TC_MAX], er[TC_MAX];
    const char *names[TC_MAX];
    int n = match_poses(&m, &tp, Re, Rt, names);
    align((const double(*)[3][4])Re, (const double(*)[3][4])Rt, n, &wc, &wr, ec, er);
    printf("registered %d of %d (%.1f%%); worst centre %.2f%% of the extent, worst rotation %.3f deg\n", n, n_photos,
           100.0 * n / n_photos, wc, wr);
    for (int i = 0; i < n; i++) /* the cameras past half the bounds, for the log */
        if (ec[i] > 1.5 || er[i] > 0.5)
            printf("  %s: centre %.2f%%, rotation %.3f deg\n", names[i], ec[i], er[i]);
    int good = 0;
    for (int i = 0; i < n; i++)
        good += ec[i] <= centre_pct && er[i] <= rot_deg;
    CHECK(n >= min_frac * n_photos, "at least %.0f%% registered (%d of %d)", 100 * min_frac, n, n_photos);
    CHECK(good >= within_frac * n && n > 0,
          "at least %.0f%% of them within %g%% of the extent and %g degree (%d of %d; worst %.2f%%, %.3f deg)",
          100 * within_frac, centre_pct, rot_deg, good, n, wc, wr);
    nc_colmap_free(&m);
    return th_finish("colmap-align");
}

/* ---- text-model rewriting (scale and translate the world) ---------------- */

/* a copy of the text model src in dst with every world position x -> s x + T:
 * centres C -> s C + T, so t = -R C -> s t - R T; points X -> s X + T */
static int transform_txt(const char *src, const char *dst, double s, const double T[3])
{
    char a[2048], b[2048], line[1 << 16];
    mkdir(dst, 0755);
    const char *files[] = {"cameras.txt", "images.txt", "points3D.txt"};
    for (int f = 0; f < 3; f++) {
        snprintf(a, sizeof a, "%s/%s", src, files[f]);
        snprintf(b, sizeof b, "%s/%s", dst, files[f]);
        FILE *in = fopen(a, "r"), *out = fopen(b, "w");
        if (!in || !out)
            return 0;
        int k = 0;
        while (fgets(line, sizeof line, in)) {
            if (line[0] == '#' || f == 0) {
                fputs(line, out);
                continue;
            }
            if (f == 1 && k++ % 2 == 1) { /* the 2-d points line */
                fputs(line, out);
                continue;
            }
            long id;
            double v[7];
            int used = 0;
            if (f == 1 && sscanf(line, "%ld %lf %lf %lf %lf %lf %lf %lf%n", &id, &v[0], &v[1], &v[2], &v[3], &v[4],
                                 &v[5], &v[6], &used) == 8) {
                double w = v[0], x = v[1], y = v[2], z = v[3];
                double R[3][3] = {{1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)},
                                  {2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)},
                                  {2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)}};
                double t[3];
                for (int r = 0; r < 3; r++)
                    t[r] = s * v[4 + r] - (R[r][0] * T[0] + R[r][1] * T[1] + R[r][2] * T[2]);
                fprintf(out, "%ld %.17g %.17g %.17g %.17g %.17g %.17g %.17g%s", id, v[0], v[1], v[2], v[3], t[0], t[1],
                        t[2], line + used);
            } else if (f == 2 && sscanf(line, "%ld %lf %lf %lf%n", &id, &v[0], &v[1], &v[2], &used) == 4) {
                fprintf(out, "%ld %.17g %.17g %.17g%s", id, s * v[0] + T[0], s * v[1] + T[1], s * v[2] + T[2],
                        line + used);
            } else {
                fputs(line, out);
            }
        }
        fclose(in);
        fclose(out);
    }
    return 1;
}

static void write_file(const char *path, const char *text)
{
    FILE *f = fopen(path, "w");
    if (f) {
        fputs(text, f);
        fclose(f);
    }
}

/* a scene directory: images -> the photos, sparse -> model (symlinks) */
static void make_scene(const char *dir, const char *photos, const char *model)
{
    char p[4096];
    mkdir(dir, 0755);
    snprintf(p, sizeof p, "%s/images", dir);
    unlink(p);
    if (symlink(photos, p) != 0)
        perror(p);
    snprintf(p, sizeof p, "%s/sparse", dir);
    unlink(p);
    if (model && symlink(model, p) != 0)
        perror(p);
}

static void copy_file(const char *from, const char *to, long max_bytes)
{
    FILE *a = fopen(from, "rb"), *b = fopen(to, "wb");
    char buf[4096];
    size_t n;
    long done = 0;
    while (a && b && (max_bytes < 0 || done < max_bytes) && (n = fread(buf, 1, sizeof buf, a)) > 0) {
        if (max_bytes >= 0 && done + (long)n > max_bytes)
            n = (size_t)(max_bytes - done);
        fwrite(buf, 1, n, b);
        done += (long)n;
    }
    if (a)
        fclose(a);
    if (b)
        fclose(b);
}

static int cmp_xyz(const void *a, const void *b)
{
    const double *x = a, *y = b;
    for (int k = 0; k < 3; k++)
        if (x[k] != y[k])
            return x[k] < y[k] ? -1 : 1;
    return 0;
}

static int rel_close(double a, double b, double rtol) { return fabs(a - b) <= rtol * fmax(1.0, fabs(b)); }

/* ---- the view-graph threshold chosen from the matches ---------------------- */
static void view_graph_choice(void)
{
    enum { N = 40 };
    nc_colmap_pair pairs[N * N];
    nc_colmap_view_graph g = {N, 0, pairs};
    char why[512];
    /* a well-textured capture: every pair of neighbours 4 apart has 150+ matches */
    for (int a = 0; a < N; a++)
        for (int b = a + 1; b < N && b <= a + 4; b++)
            pairs[g.n_pairs++] = (nc_colmap_pair){a, b, 150 + a};
    CHECK(nc_view_graph_choose(&g, why, sizeof why) == 100, "strong pairs keep the strictest threshold: %s", why);
    /* soft texture: 40-60 matches a pair: 100 and 70 leave every photo without pairs */
    for (int k = 0; k < g.n_pairs; k++)
        pairs[k].inliers = 40 + k % 20;
    int t = nc_view_graph_choose(&g, why, sizeof why);
    CHECK(t == 35, "40-60 matches a pair relax it to 35 (chose %d): %s", t, why);
    /* 30% of the photos with strong pairs only among themselves, the rest weak: the connected part decides */
    for (int k = 0; k < g.n_pairs; k++)
        pairs[k].inliers = pairs[k].a < 12 && pairs[k].b < 12 ? 300 : 27;
    t = nc_view_graph_choose(&g, why, sizeof why);
    CHECK(t == 25, "a strong corner does not hold the threshold up for the rest (chose %d): %s", t, why);
    /* two halves with no pair between them: nothing connects 95%: COLMAP's 15, and it says so */
    g.n_pairs = 0;
    for (int a = 0; a < N; a++)
        for (int b = a + 1; b < N && b <= a + 4; b++)
            if ((a < N / 2) == (b < N / 2))
                pairs[g.n_pairs++] = (nc_colmap_pair){a, b, 500};
    t = nc_view_graph_choose(&g, why, sizeof why);
    CHECK(t == 15 && strstr(why, "no candidate") && strstr(why, "largest connected part 20 of 40"),
          "a split capture falls back to 15 and names the largest part (chose %d): %s", t, why);
    nc_view_graph_stats vs;
    nc_view_graph_stats_at(&g, 15, 3, &vs);
    CHECK(vs.largest_part == 20 && vs.weak_photos == 0 && vs.pairs_kept == g.n_pairs, "stats of the split graph");
    int seq[8], n = 0;
    for (int c = 100; c && n < 8; c = nc_view_graph_next(c))
        seq[n++] = c;
    CHECK(n == 6 && seq[0] == 100 && seq[5] == 15, "the fallbacks run 100 .. 15 (%d steps)", n);
}

/* rotate the world-to-camera pose of image i by deg about an axis of its own */
static void perturb_image(nc_colmap_image *im, double deg, int i)
{
    double ax[3] = {0.6, -0.8, 0.0};
    if (i % 2)
        ax[0] = 0, ax[1] = 0.6, ax[2] = 0.8;
    double h = 0.5 * deg / 57.29577951308232, s = sin(h);
    double d[4] = {cos(h), s * ax[0], s * ax[1], s * ax[2]}, q[4], *p = im->q;
    q[0] = d[0] * p[0] - d[1] * p[1] - d[2] * p[2] - d[3] * p[3];
    q[1] = d[0] * p[1] + d[1] * p[0] + d[2] * p[3] - d[3] * p[2];
    q[2] = d[0] * p[2] - d[1] * p[3] + d[2] * p[0] + d[3] * p[1];
    q[3] = d[0] * p[3] + d[1] * p[2] - d[2] * p[1] + d[3] * p[0];
    memcpy(p, q, sizeof q);
}

/* test_colmap --judge DB MODEL TRANSFORMS [DEG]: the judgement of every
 * image next to its true error (every 7th image turned by DEG first) */
static int cmd_judge(const char *db, const char *model_dir, const char *transforms, double deg)
{
    nc_colmap_model m;
    true_poses tp;
    if (nc_colmap_read(model_dir, &m) != NC_OK || !load_true(transforms, &tp)) {
        fprintf(stderr, "%s\n", nc_last_error());
        return 1;
    }
    for (int i = 0; deg != 0 && i < m.n_images; i += 7)
        perturb_image(&m.images[i], deg, i);
    nc_colmap_judgement j;
    if (nc_colmap_judge(db, &m, 4.0, &j) != NC_OK) {
        fprintf(stderr, "%s\n", nc_last_error());
        return 1;
    }
    double Re[TC_MAX][3][4], Rt[TC_MAX][3][4], wc, wr, ec[TC_MAX], er[TC_MAX];
    const char *names[TC_MAX];
    int n = match_poses(&m, &tp, Re, Rt, names);
    align((const double(*)[3][4])Re, (const double(*)[3][4])Rt, n, &wc, &wr, ec, er);
    printf("%d images, %d pairs (%d contradicting), %ld matches, %.1f%% agree, %d unreliable, mean track %.2f; worst %.2f%% %.2f deg\n",
           m.n_images, j.pairs, j.contradicting, j.matches, 100.0 * j.agree / (j.matches + !j.matches), j.n_unreliable,
           m.mean_track, wc, wr);
    for (int i = 0; i < m.n_images; i++) {
        int k = -1;
        for (int t = 0; t < n; t++)
            if (names[t] == m.images[i].name)
                k = t;
        printf("  %s%s nb %2d matches %5ld agree %5.1f%% transfers %5ld agree %5.1f%% obs3 %4d | centre %.2f%% rot %.2f deg%s\n",
               m.images[i].name, i % 7 == 0 && deg != 0 ? "*" : " ", j.im[i].neighbours, j.im[i].matches,
               100.0 * j.im[i].agree / (j.im[i].matches + !j.im[i].matches), j.im[i].transfers,
               100.0 * j.im[i].transfer_agree / (j.im[i].transfers + !j.im[i].transfers), m.images[i].n_obs,
               k >= 0 ? ec[k] : -1, k >= 0 ? er[k] : -1, j.im[i].unreliable ? "  UNRELIABLE" : "");
    }
    nc_colmap_judgement_free(&j);
    nc_colmap_free(&m);
    return 0;
}

/* ---- the model judge on a synthetic capture ------------------------------
 * 12 cameras on a circle of radius 4 around 400 points in [-2, 2]^3, f 300
 * px, 256 x 192, SIMPLE_RADIAL k 0.2 (distorted keypoints), 0.5 px of noise; every pair seeing 30 points
 * together is a verified pair.  Written as COLMAP's database.db (the tables
 * the judge reads) with the model built in memory. */
#define JC 12
#define JP 400

static uint64_t j_seed = 12345;
static double j_rand(void) /* uniform [0, 1) */
{
    j_seed = j_seed * 6364136223846793005ull + 1442695040888963407ull;
    return (double)(j_seed >> 11) / 9007199254740992.0;
}

static void rot_to_quat(const double R[3][3], double q[4])
{
    double tr = R[0][0] + R[1][1] + R[2][2];
    if (tr > 0) {
        double s = 2 * sqrt(tr + 1);
        q[0] = 0.25 * s, q[1] = (R[2][1] - R[1][2]) / s, q[2] = (R[0][2] - R[2][0]) / s, q[3] = (R[1][0] - R[0][1]) / s;
    } else if (R[0][0] > R[1][1] && R[0][0] > R[2][2]) {
        double s = 2 * sqrt(1 + R[0][0] - R[1][1] - R[2][2]);
        q[0] = (R[2][1] - R[1][2]) / s, q[1] = 0.25 * s, q[2] = (R[0][1] + R[1][0]) / s, q[3] = (R[0][2] + R[2][0]) / s;
    } else if (R[1][1] > R[2][2]) {
        double s = 2 * sqrt(1 + R[1][1] - R[0][0] - R[2][2]);
        q[0] = (R[0][2] - R[2][0]) / s, q[1] = (R[0][1] + R[1][0]) / s, q[2] = 0.25 * s, q[3] = (R[1][2] + R[2][1]) / s;
    } else {
        double s = 2 * sqrt(1 + R[2][2] - R[0][0] - R[1][1]);
        q[0] = (R[1][0] - R[0][1]) / s, q[1] = (R[0][2] + R[2][0]) / s, q[2] = (R[1][2] + R[2][1]) / s, q[3] = 0.25 * s;
    }
}

static int judge_fixture(const char *dbp, nc_colmap_model *m, nc_colmap_camera *cam, nc_colmap_image *ims,
                         int bad_blob)
{
    static double X[JP][3];
    for (int p = 0; p < JP; p++)
        for (int k = 0; k < 3; k++)
            X[p][k] = 4 * j_rand() - 2;
    memset(m, 0, sizeof *m);
    *cam = (nc_colmap_camera){.id = 1, .model = NC_CM_SIMPLE_RADIAL, .w = 256, .h = 192, .p = {300, 128, 96, 0.2}};
    static float kp[JC][JP][2];
    static int vis[JC][JP];
    for (int c = 0; c < JC; c++) {
        double a = 2 * M_PI * c / JC, C[3] = {4 * cos(a), 4 * sin(a), 0.8 * sin(3 * a)};
        double fwd[3] = {-C[0], -C[1], -C[2]}, n = sqrt(fwd[0] * fwd[0] + fwd[1] * fwd[1] + fwd[2] * fwd[2]);
        for (int k = 0; k < 3; k++)
            fwd[k] /= n;
        double up[3] = {0, 0, 1}, right[3] = {fwd[1] * up[2] - fwd[2] * up[1], fwd[2] * up[0] - fwd[0] * up[2],
                                               fwd[0] * up[1] - fwd[1] * up[0]};
        n = sqrt(right[0] * right[0] + right[1] * right[1] + right[2] * right[2]);
        for (int k = 0; k < 3; k++)
            right[k] /= n;
        double down[3] = {fwd[1] * right[2] - fwd[2] * right[1], fwd[2] * right[0] - fwd[0] * right[2],
                          fwd[0] * right[1] - fwd[1] * right[0]};
        double R[3][3];
        for (int k = 0; k < 3; k++)
            R[0][k] = right[k], R[1][k] = down[k], R[2][k] = fwd[k];
        nc_colmap_image *im = &ims[c];
        memset(im, 0, sizeof *im);
        im->id = c + 1;
        im->cam = 0;
        snprintf(im->name, sizeof im->name, "j_%02d.png", c);
        rot_to_quat((const double(*)[3])R, im->q);
        for (int r = 0; r < 3; r++)
            im->t[r] = -(R[r][0] * C[0] + R[r][1] * C[1] + R[r][2] * C[2]);
        for (int p = 0; p < JP; p++) {
            double x[3];
            for (int r = 0; r < 3; r++)
                x[r] = R[r][0] * X[p][0] + R[r][1] * X[p][1] + R[r][2] * X[p][2] + im->t[r];
            double u = x[0] / x[2], v = x[1] / x[2], r2 = u * u + v * v, d = 1 + 0.2 * r2;
            double px = 300 * u * d + 128 + (j_rand() - 0.5), py = 300 * v * d + 96 + (j_rand() - 0.5);
            kp[c][p][0] = (float)px;
            kp[c][p][1] = (float)py;
            vis[c][p] = x[2] > 0 && px >= 0 && px < 256 && py >= 0 && py < 192;
            im->n_obs += vis[c][p]; /* the points its pose rests on */
        }
    }
    m->n_cameras = 1;
    m->n_images = JC;
    m->cameras = cam;
    m->images = ims;
    unlink(dbp);
    sqlite3 *db;
    if (sqlite3_open(dbp, &db) != SQLITE_OK)
        return 0;
    int ok = sqlite3_exec(db,
                          "CREATE TABLE images (image_id INTEGER PRIMARY KEY, name TEXT, camera_id INTEGER);"
                          "CREATE TABLE keypoints (image_id INTEGER, rows INTEGER, cols INTEGER, data BLOB);"
                          "CREATE TABLE two_view_geometries (pair_id INTEGER PRIMARY KEY, rows INTEGER, cols INTEGER,"
                          " data BLOB, config INTEGER);",
                          NULL, NULL, NULL) == SQLITE_OK;
    sqlite3_stmt *st;
    for (int c = 0; ok && c < JC; c++) {
        char q[256];
        snprintf(q, sizeof q, "INSERT INTO images VALUES (%d, 'j_%02d.png', 1)", c + 1, c);
        ok = sqlite3_exec(db, q, NULL, NULL, NULL) == SQLITE_OK &&
             sqlite3_prepare_v2(db, "INSERT INTO keypoints VALUES (?, ?, 2, ?)", -1, &st, NULL) == SQLITE_OK;
        if (!ok)
            break;
        sqlite3_bind_int(st, 1, c + 1);
        sqlite3_bind_int(st, 2, JP);
        sqlite3_bind_blob(st, 3, kp[c], (int)sizeof kp[c] - (bad_blob && c == 3 ? 4 : 0), SQLITE_STATIC);
        ok = sqlite3_step(st) == SQLITE_DONE;
        sqlite3_finalize(st);
    }
    static uint32_t mt[JP][2];
    for (int a = 0; ok && a < JC; a++)
        for (int b = a + 1; ok && b < JC; b++) {
            int n = 0;
            for (int p = 0; p < JP; p++)
                if (vis[a][p] && vis[b][p])
                    mt[n][0] = mt[n][1] = (uint32_t)p, n++;
            if (n < 30 || (b - a > 2 && JC - (b - a) > 2)) /* neighbours along the circle only */
                continue;
            ok = sqlite3_prepare_v2(db, "INSERT INTO two_view_geometries VALUES (?, ?, 2, ?, 3)", -1, &st, NULL) ==
                 SQLITE_OK;
            if (!ok)
                break;
            sqlite3_bind_int64(st, 1, (long long)(a + 1) * 2147483647LL + (b + 1));
            sqlite3_bind_int(st, 2, n);
            sqlite3_bind_blob(st, 3, mt, n * 8, SQLITE_TRANSIENT);
            ok = sqlite3_step(st) == SQLITE_DONE;
            sqlite3_finalize(st);
        }
    sqlite3_close(db);
    return ok;
}

static void model_judge(const char *scratch)
{
    char dbp[1100];
    snprintf(dbp, sizeof dbp, "%s/judge.db", scratch);
    nc_colmap_model m;
    nc_colmap_camera cam;
    nc_colmap_image ims[JC];
    CHECK(judge_fixture(dbp, &m, &cam, ims, 0), "judge fixture written: %s", dbp);
    nc_colmap_judgement j;
    nc_status s = nc_colmap_judge(dbp, &m, 4.0, &j);
    CHECK(s == NC_OK, "%s", nc_last_error());
    if (s != NC_OK)
        return;
    int minagree = 100;
    for (int i = 0; i < JC; i++)
        minagree = (int)fmin(minagree, 100.0 * j.im[i].agree / (double)(j.im[i].matches + !j.im[i].matches));
    CHECK(j.n_unreliable == 0 && j.pairs == 2 * JC && j.contradicting == 0 && minagree >= 99,
          "the true model: every photo reliable, %d pairs, worst agreement %d%% (%d unreliable, %d contradicting)",
          j.pairs, minagree, j.n_unreliable, j.contradicting);
    nc_colmap_judgement_free(&j);
    /* one photo turned by 0.3 degree stays (0.3 deg is 1.6 px at f 300);
     * one turned by 5 degrees (26 px) is found, and only it */
    perturb_image(&ims[4], 0.3, 4);
    perturb_image(&ims[7], 5.0, 7);
    s = nc_colmap_judge(dbp, &m, 4.0, &j);
    CHECK(s == NC_OK && j.n_unreliable == 1 && j.im[7].unreliable && !j.im[4].unreliable,
          "a photo turned by 5 degrees is unreliable, one turned by 0.3 is not (%d unreliable; agreement %ld of "
          "%ld and %ld of %ld)", j.n_unreliable, j.im[7].agree, j.im[7].matches, j.im[4].agree, j.im[4].matches);
    CHECK(s == NC_OK && j.pairs == 2 * JC - 4, "its 4 pairs leave the others' judgement (%d pairs)", j.pairs);
    nc_colmap_judgement_free(&j);
    /* a photo moved along its neighbours' epipolar constraint is not a turn:
     * a wrong centre (10% of the circle's radius sideways) is found too */
    ims[9].t[0] += 0.4;
    s = nc_colmap_judge(dbp, &m, 4.0, &j);
    CHECK(s == NC_OK && j.n_unreliable == 2 && j.im[9].unreliable, "a photo shifted by 0.4 is unreliable (%d)",
          j.n_unreliable);
    nc_colmap_judgement_free(&j);
    /* a right pose on fewer points than COLMAP asks of a photo it registers
     * (30) is unverified: out, and only it (removing the rule: red) */
    int keep_obs = ims[2].n_obs;
    ims[2].n_obs = NC_COLMAP_MIN_POSE_POINTS - 1;
    s = nc_colmap_judge(dbp, &m, 4.0, &j);
    CHECK(s == NC_OK && j.n_unreliable == 3 && j.n_few_points == 1 && j.im[2].unreliable == NC_JUDGED_FEW_POINTS && j.im[2].points == 29,
          "a photo on 29 points is unreliable, for that (%d unreliable, %d for too few points)", j.n_unreliable,
          j.n_few_points);
    nc_colmap_judgement_free(&j);
    ims[2].n_obs = NC_COLMAP_MIN_POSE_POINTS;
    s = nc_colmap_judge(dbp, &m, 4.0, &j);
    CHECK(s == NC_OK && j.n_unreliable == 2 && j.n_few_points == 0 && !j.im[2].unreliable,
          "a photo on 30 points is not (%d unreliable)", j.n_unreliable);
    nc_colmap_judgement_free(&j);
    ims[2].n_obs = keep_obs;
    /* a photo whose neighbours are all unreliable has nothing to agree with */
    for (int c = 0; c < JC; c++)
        if (c != 1) {
            memcpy(ims[c].q, ims[1].q, sizeof ims[c].q); /* every other photo turned to photo 1's view */
        }
    s = nc_colmap_judge(dbp, &m, 4.0, &j);
    CHECK(s == NC_OK && j.n_unreliable >= JC - 1, "a model of wrong photos: %d of %d unreliable", j.n_unreliable, JC);
    nc_colmap_judgement_free(&j);
    /* the database's blobs are checked */
    CHECK(judge_fixture(dbp, &m, &cam, ims, 1), "judge fixture with a short blob");
    s = nc_colmap_judge(dbp, &m, 4.0, &j);
    CHECK(s != NC_OK && strstr(nc_last_error(), dbp) && strstr(nc_last_error(), "keypoints of image 4") &&
              !strchr(nc_last_error(), '\n'),
          "a keypoint blob of the wrong size: one line naming the database: %s", nc_last_error());
}

int main(int argc, char **argv)
{
    if ((argc == 5 || argc == 6) && !strcmp(argv[1], "--judge"))
        return cmd_judge(argv[2], argv[3], argv[4], argc == 6 ? atof(argv[5]) : 0);
    if (argc == 4 && !strcmp(argv[1], "--make-noise")) { /* photos nothing can match */
        mkdir(argv[2], 0755);
        float *px = malloc(sizeof(float) * 256 * 192 * 3);
        uint64_t seed = 99;
        for (int i = 0; i < atoi(argv[3]); i++) {
            for (int k = 0; k < 256 * 192 * 3; k++) {
                seed = seed * 6364136223846793005ull + 1442695040888963407ull;
                px[k] = (float)(seed >> 40) / 16777216.0f;
            }
            char p[2048];
            snprintf(p, sizeof p, "%s/noise_%d.png", argv[2], i);
            if (nc_image_write(p, 256, 192, 3, px) != NC_OK)
                return 1;
        }
        free(px);
        return 0;
    }
    if (argc == 5 && !strcmp(argv[1], "--align"))
        return cmd_align(argv[2], argv[3], atoi(argv[4]), 0.95, 3.0, 1.0, 0.95);
    if ((argc == 8 || argc == 9) && !strcmp(argv[1], "--align"))
        return cmd_align(argv[2], argv[3], atoi(argv[4]), atof(argv[5]), atof(argv[6]), atof(argv[7]),
                         argc == 9 ? atof(argv[8]) : atof(argv[5]));
    if (argc < 4) {
        fprintf(stderr, "usage: test_colmap SCRATCH DATA FIXTURES | --align MODEL TRANSFORMS N [MIN_FRAC CENTRE_PCT ROT_DEG [WITHIN_FRAC]]"
                        " | --judge DB MODEL TRANSFORMS [DEG]\n");
        return 2;
    }
    view_graph_choice();
    model_judge(argv[1]);
    const char *data = argv[2];
    char fix[1024], scratch[1024];
    if (!realpath(argv[1], scratch))
        snprintf(scratch, sizeof scratch, "%s", argv[1]);
    if (!realpath(argv[3], fix))
        snprintf(fix, sizeof fix, "%s", argv[3]);
    char bin[1100], txt[1100], photos[4096], tpath[2048], w[2048], p[4096];
    snprintf(bin, sizeof bin, "%s/bin", fix);
    snprintf(txt, sizeof txt, "%s/txt", fix);
    snprintf(photos, sizeof photos, "%s/forward/images", data);
    snprintf(tpath, sizeof tpath, "%s/forward/transforms.json", data);
    snprintf(w, sizeof w, "%s/colmap_t", scratch);
    mkdir(w, 0755);
    if (realpath(photos, p)) /* symlinks need absolute targets */
        snprintf(photos, sizeof photos, "%s", p);

    /* 1. quaternion convention: X_cam = R X + t with R from q v q* (an
     * independent rotation), and c2w maps the OpenGL camera point back */
    {
        int ok = 1;
        uint64_t seed = 7;
        for (int trial = 0; trial < 100; trial++) {
            double q[4], t[3], X[3], n = 0;
            for (int k = 0; k < 4; k++) {
                seed = seed * 6364136223846793005ull + 1442695040888963407ull;
                q[k] = (double)(seed >> 11) / 9007199254740992.0 - 0.5;
                n += q[k] * q[k];
            }
            for (int k = 0; k < 4; k++)
                q[k] /= sqrt(n);
            for (int k = 0; k < 3; k++) {
                t[k] = 3.0 * (k + 1) - trial * 0.1;
                X[k] = 0.7 * k - 1.0 + 0.01 * trial;
            }
            /* q X q*: v' = v + 2 w (u x v) + 2 u x (u x v), u = (qx, qy, qz) */
            double u[3] = {q[1], q[2], q[3]}, uv[3], uuv[3], Xc[3];
            uv[0] = u[1] * X[2] - u[2] * X[1], uv[1] = u[2] * X[0] - u[0] * X[2], uv[2] = u[0] * X[1] - u[1] * X[0];
            uuv[0] = u[1] * uv[2] - u[2] * uv[1], uuv[1] = u[2] * uv[0] - u[0] * uv[2],
            uuv[2] = u[0] * uv[1] - u[1] * uv[0];
            for (int k = 0; k < 3; k++)
                Xc[k] = X[k] + 2 * q[0] * uv[k] + 2 * uuv[k] + t[k];
            double M[3][4], gl[3] = {Xc[0], -Xc[1], -Xc[2]}; /* OpenCV -> OpenGL camera axes */
            nc_colmap_c2w(q, t, M);
            for (int r = 0; r < 3; r++)
                ok &= fabs(M[r][0] * gl[0] + M[r][1] * gl[1] + M[r][2] * gl[2] + M[r][3] - X[r]) < 1e-12;
        }
        CHECK(ok, "camera-to-world from COLMAP's world-to-camera quaternion (100 random poses)");
    }

    /* 2. binary and text readers agree on the real COLMAP model */
    nc_colmap_model mb, mt;
    CHECK(nc_colmap_read(bin, &mb) == NC_OK, "%s", nc_last_error());
    CHECK(nc_colmap_read(txt, &mt) == NC_OK, "%s", nc_last_error());
    CHECK(mb.binary && !mt.binary && mb.n_images >= 6 && mb.n_points > 100, "fixture: %d images, %ld points",
          mb.n_images, mb.n_points);
    {
        int ok = mb.n_cameras == mt.n_cameras && mb.n_images == mt.n_images && mb.n_points == mt.n_points;
        if (!ok)
            fprintf(stderr, "  counts: %d %d, %d %d, %ld %ld\n", mb.n_cameras, mt.n_cameras, mb.n_images, mt.n_images,
                    mb.n_points, mt.n_points);
        for (int c = 0; ok && c < mb.n_cameras; c++) {
            ok &= mb.cameras[c].id == mt.cameras[c].id && mb.cameras[c].model == mt.cameras[c].model &&
                  mb.cameras[c].w == mt.cameras[c].w && mb.cameras[c].h == mt.cameras[c].h;
            for (int k = 0; k < nc_camera_model_params(mb.cameras[c].model); k++)
                ok &= rel_close(mb.cameras[c].p[k], mt.cameras[c].p[k], 1e-12);
        }
        for (int i = 0; ok && i < mb.n_images; i++) {
            const nc_colmap_image *a = &mb.images[i];
            const nc_colmap_image *b = NULL;
            for (int j = 0; j < mt.n_images; j++)
                if (mt.images[j].id == a->id)
                    b = &mt.images[j];
            ok &= b && !strcmp(a->name, b->name) && a->cam == b->cam && a->n_obs == b->n_obs;
            if (!ok)
                fprintf(stderr, "  image %d: %s vs %s, cam %d %d, obs %d %d\n", a->id, a->name, b ? b->name : "-",
                        a->cam, b ? b->cam : -1, a->n_obs, b ? b->n_obs : -1);
            for (int k = 0; ok && k < 4; k++)
                ok &= rel_close(a->q[k], b->q[k], 1e-12);
            for (int k = 0; ok && k < 3; k++)
                ok &= rel_close(a->t[k], b->t[k], 1e-12);
            double sa = 0, sb = 0; /* the same depths (order may differ) */
            for (int k = 0; ok && k < a->n_obs; k++)
                sa += a->depth[k], sb += b->depth[k];
            ok &= rel_close(sa, sb, 1e-9);
        }
        if (!ok)
            fprintf(stderr, "  cameras or images differ\n");
        /* the same points (COLMAP's converter may write them in another order) */
        qsort(mb.xyz, (size_t)mb.n_points, 3 * sizeof(double), cmp_xyz);
        qsort(mt.xyz, (size_t)mt.n_points, 3 * sizeof(double), cmp_xyz);
        for (long i = 0; ok && i < 3 * mb.n_points; i++)
            ok &= rel_close(mb.xyz[i], mt.xyz[i], 1e-12);
        if (!ok)
            fprintf(stderr, "  models differ before the error\n");
        ok &= rel_close(mb.mean_error, mt.mean_error, 1e-9) && mb.mean_error > 0 && mb.mean_error < 2;
        if (!ok)
            fprintf(stderr, "  mean error %.17g vs %.17g\n", mb.mean_error, mt.mean_error);
        CHECK(ok, "cameras.bin/images.bin/points3D.bin == COLMAP's .txt conversion (cameras, poses, names, points, "
                  "depths, error %.3f px)", mb.mean_error);
    }

    /* 3. the COLMAP poses against the true (Blender-format) ones */
    {
        true_poses tp;
        CHECK(load_true(tpath, &tp), "%s", tpath);
        double Re[TC_MAX][3][4], Rt[TC_MAX][3][4], wc, wr;
        int n = match_poses(&mb, &tp, Re, Rt, NULL);
        align((const double(*)[3][4])Re, (const double(*)[3][4])Rt, n, &wc, &wr, NULL, NULL);
        printf("fixture vs true poses: %d cameras, worst centre %.2f%% of the extent, worst rotation %.3f deg\n", n, wc,
               wr);
        CHECK(n == mb.n_images && wc < 3.0 && wr < 1.0,
              "fixture poses vs transforms.json after a similarity: %d matched, worst centre %.2f%%, rotation %.3f deg",
              n, wc, wr);
    }

    /* 4. the scene: sorted names, hold-out, intrinsics, bounds */
    nc_llff_options o;
    nc_llff_defaults(&o);
    char sdir[2300];
    snprintf(sdir, sizeof sdir, "%s/scene_bin", w);
    make_scene(sdir, photos, bin);
    nc_scene base, held;
    CHECK(nc_scene_load_colmap(sdir, "train", 1, &o, &base) == NC_OK, "%s", nc_last_error());
    CHECK(nc_scene_load_colmap(sdir, "test", 1, &o, &held) == NC_OK, "%s", nc_last_error());
    {
        int n = mb.n_images, ok = base.n_views + held.n_views == n && held.n_views == (n + 7) / 8;
        for (int v = 1; ok && v < base.n_views; v++)
            ok &= strcmp(base.names[v - 1], base.names[v]) < 0;
        ok &= base.w == 256 && base.h == 192 && base.near > 0 && base.far > base.near;
        const nc_colmap_camera *c = &mb.cameras[0];
        ok &= fabsf(base.cams[0] - (float)c->p[0]) < 1e-3f && fabsf(base.cams[2] - (float)c->p[1]) < 1e-3f;
        /* normalised: the nearest bound is 1/0.75 (bd_factor), the mean camera at the origin */
        ok &= fabsf(base.near - 0.9f / 0.75f) < 1e-4f;
        CHECK(ok, "scene: %d + %d held out of %d, sorted, %dx%d, f %g, near %g far %g", base.n_views, held.n_views, n,
              base.w, base.h, (double)base.cams[0], (double)base.near, (double)base.far);
        CHECK(base.kind == NC_KIND_FORWARD && held.kind == NC_KIND_FORWARD,
              "the COLMAP loader decides the kind too: forward (%s)", base.kind_why);
        nc_scene d2;
        CHECK(nc_scene_load_colmap(sdir, "train", 2, &o, &d2) == NC_OK && d2.w == 128 &&
                  fabsf(d2.cams[0] - base.cams[0] / 2) < 1e-3f && fabsf(d2.cams[3] - base.cams[3] / 2) < 1e-3f,
              "--downscale 2 halves the intrinsics");
        nc_scene_free(&d2);
        nc_scene any;
        CHECK(nc_scene_load(sdir, "train", 1, &any) == NC_OK && any.n_views == base.n_views &&
                  !strcmp(any.bounds_from, "points3D depths"),
              "nc_scene_load picks the COLMAP scene (%s)", nc_last_error());
        nc_scene_free(&any);
    }

    /* 5. scale is arbitrary: x1e-3, x1e3 and +1e4 give the same normalised cameras */
    {
        const double cases[3][4] = {{1e-3, 0, 0, 0}, {1e3, 0, 0, 0}, {1, 1e4, -1e4, 1e4}};
        for (int c = 0; c < 3; c++) {
            char md[2400], sd[2400];
            snprintf(md, sizeof md, "%s/model_%d", w, c);
            snprintf(sd, sizeof sd, "%s/scene_%d", w, c);
            CHECK(transform_txt(txt, md, cases[c][0], cases[c] + 1), "write %s", md);
            make_scene(sd, photos, md);
            nc_scene s;
            CHECK(nc_scene_load_colmap(sd, "train", 1, &o, &s) == NC_OK, "%s", nc_last_error());
            double worst = 0;
            for (int i = 0; s.n_views == base.n_views && i < s.n_views * NC_CAM_FLOATS; i++)
                worst = fmax(worst, fabs(s.cams[i] - base.cams[i]) / fmax(1.0, fabs(base.cams[i])));
            CHECK(s.n_views == base.n_views && worst < 2e-5 && fabsf(s.near - base.near) < 1e-5f * base.near &&
                      fabsf(s.far - base.far) < 1e-5f * base.far,
                  "scale %g, shift %g: normalised cameras differ by %.2g (near %g vs %g)", cases[c][0], cases[c][1],
                  worst, (double)s.near, (double)base.near);
            nc_scene_free(&s);
        }
    }

    /* 6. bad inputs: one line naming the file, never a crash */
    {
        const char *files[] = {"cameras.bin", "images.bin", "points3D.bin"};
        int cut_ok = 1, n_cuts = 0;
        for (int f = 0; f < 3; f++) {
            char src[2400];
            snprintf(src, sizeof src, "%s/%s", bin, files[f]);
            struct stat sb;
            long size = stat(src, &sb) == 0 ? (long)sb.st_size : 0;
            for (long cut = 0; cut < size; cut += cut < 200 ? 1 : size / 37 + 1) {
                char md[2400], dst[2600];
                snprintf(md, sizeof md, "%s/trunc", w);
                mkdir(md, 0755);
                for (int g = 0; g < 3; g++) {
                    char a[2400], b[2600];
                    snprintf(a, sizeof a, "%s/%s", bin, files[g]);
                    snprintf(b, sizeof b, "%s/%s", md, files[g]);
                    copy_file(a, b, g == f ? cut : -1);
                }
                snprintf(dst, sizeof dst, "%s", files[f]);
                nc_colmap_model m;
                nc_status st = nc_colmap_read(md, &m);
                n_cuts++;
                if (st == NC_OK) {
                    cut_ok = 0;
                    fprintf(stderr, "  %s cut at %ld bytes was accepted\n", files[f], cut);
                    nc_colmap_free(&m);
                } else if (!strstr(nc_last_error(), dst) || strchr(nc_last_error(), '\n')) {
                    cut_ok = 0;
                    fprintf(stderr, "  %s cut at %ld: '%s'\n", files[f], cut, nc_last_error());
                }
            }
        }
        printf("%d truncated .bin files tried\n", n_cuts);
        CHECK(cut_ok, "%d truncated .bin files each refused with one line naming the file", n_cuts);
    }
    {
        /* text models edited by hand */
        char md[2400], sd[2400], f[2600];
        snprintf(md, sizeof md, "%s/edit", w);
        snprintf(sd, sizeof sd, "%s/scene_edit", w);
        double zero[3] = {0, 0, 0};
        struct {
            const char *what, *cameras, *image_line, *expect;
        } cases[] = {
            {"a camera id that does not exist", NULL, "7", "uses camera 7"},
            {"zero registered images", NULL, "", "no registered images"},
            {"an unknown camera model", "1 WEIRD_MODEL 256 192 300 128 96\n", NULL, "unknown camera model 'WEIRD_MODEL'"},
            {"too few parameters", "1 PINHOLE 256 192 300 128 96\n", NULL, "PINHOLE takes 4 parameters, not 3"},
            {"a fisheye camera", "1 OPENCV_FISHEYE 256 192 350 350 128 96 0 0 0 0\n", NULL, "fisheye"},
            {"a duplicate camera id", "1 PINHOLE 256 192 300 300 128 96\n1 PINHOLE 256 192 300 300 128 96\n", NULL,
             "camera id 1 appears twice"},
        };
        for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
            CHECK(transform_txt(txt, md, 1.0, zero), "copy");
            if (cases[c].cameras) {
                snprintf(f, sizeof f, "%s/cameras.txt", md);
                write_file(f, cases[c].cameras);
            }
            if (cases[c].image_line) { /* rewrite images.txt: one image only */
                snprintf(f, sizeof f, "%s/images.txt", md);
                char line[512] = "";
                if (!strcmp(cases[c].image_line, "7"))
                    snprintf(line, sizeof line, "1 1 0 0 0 0 0 0 7 IMG_0001.png\n\n");
                write_file(f, line);
                snprintf(f, sizeof f, "%s/points3D.txt", md); /* tracks would name the removed images */
                write_file(f, "# no points\n");
            }
            make_scene(sd, photos, md);
            nc_scene s;
            nc_status st = nc_scene_load_colmap(sd, "train", 1, &o, &s);
            if (st == NC_OK)
                nc_scene_free(&s);
            CHECK(st != NC_OK && strstr(nc_last_error(), cases[c].expect) && !strchr(nc_last_error(), '\n'),
                  "%s: refused with '%s' (got '%s')", cases[c].what, cases[c].expect, st ? nc_last_error() : "OK");
        }
        /* an image listed but missing needs points for the bounds: keep them */
        CHECK(transform_txt(txt, md, 1.0, zero), "copy");
        snprintf(f, sizeof f, "%s/images.txt", md);
        FILE *in = fopen(f, "r");
        static char all[1 << 22];
        size_t n = in ? fread(all, 1, sizeof all - 1, in) : 0;
        if (in)
            fclose(in);
        all[n] = 0;
        char *at = strstr(all, mt.images[0].name);
        if (at)
            memcpy(at, "IMG_9999", 8);
        write_file(f, all);
        make_scene(sd, photos, md);
        nc_scene s;
        nc_status st = nc_scene_load_colmap(sd, "train", 1, &o, &s);
        if (st == NC_OK)
            nc_scene_free(&s);
        CHECK(st != NC_OK && strstr(nc_last_error(), "IMG_9999.png") && strstr(nc_last_error(), "cannot open"),
              "an image in the model whose file is missing: '%s'", st ? nc_last_error() : "OK");
        /* distorted cameras: every pixel's ray, projected through COLMAP's
         * distortion (written here from its camera_models.h), lands on the
         * pixel; on the reference and the OpenCL backend */
        {
            const char *models[] = {"SIMPLE_RADIAL 256 192 300 127 97 0.08",
                                    "RADIAL 256 192 300 127 97 -0.15 0.04",
                                    "OPENCV 256 192 300 310 127 97 -0.12 0.03 0.001 -0.0006",
                                    "FULL_OPENCV 256 192 300 310 127 97 -0.25 0.06 0.0008 0.0005 0.01 -0.12 0.03 0.002"};
            nc_backend *bes[2] = {th_open_ref(), th_open_cl(NULL, 0)};
            for (int mi = 0; mi < 4; mi++) {
                CHECK(transform_txt(txt, md, 1.0, zero), "copy");
                snprintf(f, sizeof f, "%s/cameras.txt", md);
                char cl[256];
                snprintf(cl, sizeof cl, "1 %s\n", models[mi]);
                write_file(f, cl);
                make_scene(sd, photos, md);
                nc_scene s;
                nc_status st = nc_scene_load_colmap(sd, "train", 1, &o, &s);
                CHECK(st == NC_OK && s.cams[16] == 1.0f, "%s loads with its distortion: %s", models[mi],
                      st ? nc_last_error() : "ok");
                if (st != NC_OK)
                    continue;
                double k[8] = {0};
                for (int j = 0; j < 8; j++)
                    k[j] = s.cams[17 + j];
                for (int b = 0; b < 2; b++) {
                    if (!bes[b])
                        continue;
                    int R = s.w * s.h;
                    nc_rays_params rp = {R, 1, s.w, s.h, NC_PIX_RANGE, 0, 0, 1, 1.0f, 2.0f, 0.5f, 0, 0, 0, {0, 0, 0, 0}};
                    nc_buf *cams = th_upload(bes[b], s.cams, sizeof(float) * NC_CAM_FLOATS), *bo, *bd, *bn, *bf, *bp;
                    bes[b]->buf_alloc(bes[b], 12 * (size_t)R, &bo);
                    bes[b]->buf_alloc(bes[b], 12 * (size_t)R, &bd);
                    bes[b]->buf_alloc(bes[b], 4 * (size_t)R, &bn);
                    bes[b]->buf_alloc(bes[b], 4 * (size_t)R, &bf);
                    bes[b]->buf_alloc(bes[b], 4 * (size_t)R, &bp);
                    nc_rays_args ra = {cams, NULL, bo, bd, bn, bf, bp, NULL};
                    CHECK(bes[b]->rays(bes[b], &rp, &ra) == NC_OK, "%s", nc_last_error());
                    float *dirs = malloc(12 * (size_t)R);
                    th_download(bd, dirs, 12 * (size_t)R);
                    double worst = 0;
                    const float *M = s.cams + 4;
                    for (int r = 0; r < R; r++) {
                        double dc[3]; /* world direction -> camera (R^T d), OpenGL -> OpenCV */
                        for (int a = 0; a < 3; a++)
                            dc[a] = M[0 + a] * dirs[3 * r] + M[4 + a] * dirs[3 * r + 1] + M[8 + a] * dirs[3 * r + 2];
                        double u = dc[0] / -dc[2], v = -dc[1] / -dc[2]; /* x right, y down, z forward */
                        double u2 = u * u, v2 = v * v, uv = u * v, r2 = u2 + v2, du, dv;
                        /* COLMAP: x_d = x + distortion(x) */
                        double radial = (1 + k[0] * r2 + k[1] * r2 * r2 + k[4] * r2 * r2 * r2) /
                                        (1 + k[5] * r2 + k[6] * r2 * r2 + k[7] * r2 * r2 * r2);
                        du = u * radial + 2 * k[2] * uv + k[3] * (r2 + 2 * u2) - u;
                        dv = v * radial + 2 * k[3] * uv + k[2] * (r2 + 2 * v2) - v;
                        double px = s.cams[0] * (u + du) + s.cams[2], py = s.cams[1] * (v + dv) + s.cams[3];
                        double ex = px - (r % s.w + 0.5), ey = py - (r / s.w + 0.5);
                        worst = fmax(worst, sqrt(ex * ex + ey * ey));
                    }
                    printf("%-12.12s %-9s: worst reprojection of %d pixel rays %.2g px\n", models[mi],
                           b ? "OpenCL" : "reference", R, worst);
                    /* float32 directions carry about 2e-5 px here (measured worst
                     * 5.1e-5 px over the four models and both backends) */
                    CHECK(worst < 1e-4, "%s (%s): rays reproject onto their pixels, worst %.2g px (bound 1e-4)", models[mi],
                          b ? "OpenCL" : "reference", worst);
                    free(dirs);
                    nc_buf *all[] = {cams, bo, bd, bn, bf, bp};
                    for (int j = 0; j < 6; j++)
                        nc_buf_release(all[j]);
                }
                nc_scene_free(&s);
            }
            for (int b = 0; b < 2; b++)
                if (bes[b])
                    nc_backend_destroy(bes[b]);
        }
        /* a distortion model with zero coefficients is a pinhole, exactly */
        CHECK(transform_txt(txt, md, 1.0, zero), "copy");
        snprintf(f, sizeof f, "%s/cameras.txt", md);
        char cl[256];
        snprintf(cl, sizeof cl, "1 OPENCV 256 192 %.17g %.17g %.17g %.17g 0 0 0 0\n", mt.cameras[0].p[0],
                 mt.cameras[0].p[0], mt.cameras[0].p[1], mt.cameras[0].p[2]);
        write_file(f, cl);
        make_scene(sd, photos, md);
        st = nc_scene_load_colmap(sd, "train", 1, &o, &s);
        CHECK(st == NC_OK && fabsf(s.cams[0] - base.cams[0]) < 1e-4f, "OPENCV with zero distortion loads as pinhole: %s",
              st ? nc_last_error() : "ok");
        if (st == NC_OK)
            nc_scene_free(&s);
    }

    /* 7. several models: the one with the most registered images, said so */
    {
        char sd[2400], sp[2600], m0[2700], m1[2700], md[2700], note[512];
        snprintf(sd, sizeof sd, "%s/multi", w);
        mkdir(sd, 0755);
        snprintf(sp, sizeof sp, "%s/sparse", sd);
        mkdir(sp, 0755);
        snprintf(m0, sizeof m0, "%s/0", sp);
        snprintf(m1, sizeof m1, "%s/1", sp);
        double zero[3] = {0, 0, 0};
        transform_txt(txt, m1, 1.0, zero);
        transform_txt(txt, m0, 1.0, zero);
        char f[2800];
        snprintf(f, sizeof f, "%s/images.txt", m0);
        write_file(f, "1 1 0 0 0 0 0 0 1 IMG_0001.png\n\n");
        snprintf(f, sizeof f, "%s/points3D.txt", m0);
        write_file(f, "");
        CHECK(nc_colmap_find(sd, md, sizeof md, note, sizeof note) == NC_OK && strstr(md, "sparse/1") &&
                  strstr(note, "2 models") && strstr(note, "sparse/1"),
              "two models: took %s (%s)", md, note);
        rmdir(sp);
    }
    nc_scene_free(&base);
    nc_scene_free(&held);
    nc_colmap_free(&mb);
    nc_colmap_free(&mt);
    return th_finish("colmap");
}
