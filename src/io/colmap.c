/* COLMAP sparse models (.bin and .txt) and COLMAP scenes; see
 * include/nerfcl/colmap.h.  The binary layout (little-endian):
 *   cameras.bin   u64 n; n x { i32 id, i32 model, u64 w, u64 h, f64 params[model] }
 *   images.bin    u64 n; n x { i32 id, f64 qw qx qy qz, f64 tx ty tz, i32 camera,
 *                              name NUL, u64 n2d, n2d x { f64 x, f64 y, i64 point3D } }
 *   points3D.bin  u64 n; n x { u64 id, f64 xyz[3], u8 rgb[3], f64 error,
 *                              u64 len, len x { i32 image, i32 point2D } }
 * and the text files hold the same fields, one record per line (images:
 * two lines, the second the 2-d points), '#' comments. */
#include "nerfcl/colmap.h"

#include <ctype.h>
#include <dirent.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "scene_internal.h"

static const struct {
    const char *name;
    int n;
} MODELS[NC_CM_COUNT] = {
    {"SIMPLE_PINHOLE", 3}, {"PINHOLE", 4},  {"SIMPLE_RADIAL", 4},         {"RADIAL", 5},
    {"OPENCV", 8},         {"OPENCV_FISHEYE", 8}, {"FULL_OPENCV", 12},   {"FOV", 5},
    {"SIMPLE_RADIAL_FISHEYE", 4}, {"RADIAL_FISHEYE", 5}, {"THIN_PRISM_FISHEYE", 12},
};

const char *nc_camera_model_name(int m) { return m >= 0 && m < NC_CM_COUNT ? MODELS[m].name : "unknown"; }
int nc_camera_model_params(int m) { return m >= 0 && m < NC_CM_COUNT ? MODELS[m].n : 0; }
int nc_camera_model_from_name(const char *n)
{
    for (int m = 0; m < NC_CM_COUNT; m++)
        if (!strcmp(n, MODELS[m].name))
            return m;
    return -1;
}

void nc_colmap_free(nc_colmap_model *m)
{
    for (int i = 0; m->images && i < m->n_images; i++) {
        free(m->images[i].depth);
        free(m->images[i].weak_depth);
    }
    free(m->cameras);
    free(m->images);
    free(m->xyz);
    memset(m, 0, sizeof *m);
}

int nc_colmap_intrinsics(const nc_colmap_camera *k, double f[4], double dist[8])
{
    int simple = k->model != NC_CM_PINHOLE && k->model != NC_CM_OPENCV && k->model != NC_CM_FULL_OPENCV &&
                 k->model != NC_CM_OPENCV_FISHEYE;
    f[0] = k->p[0];
    f[1] = simple ? k->p[0] : k->p[1];
    f[2] = simple ? k->p[1] : k->p[2];
    f[3] = simple ? k->p[2] : k->p[3];
    /* SIMPLE_RADIAL (k), RADIAL (k1 k2), OPENCV (k1 k2 p1 p2) and
     * FULL_OPENCV as the one rational model of the rays op */
    memset(dist, 0, sizeof(double) * 8);
    if (k->model == NC_CM_SIMPLE_RADIAL)
        dist[0] = k->p[3];
    else if (k->model == NC_CM_RADIAL)
        dist[0] = k->p[3], dist[1] = k->p[4];
    else if (k->model == NC_CM_OPENCV || k->model == NC_CM_FULL_OPENCV)
        memcpy(dist, k->p + 4, sizeof(double) * (k->model == NC_CM_OPENCV ? 4 : 8));
    return k->model <= NC_CM_FULL_OPENCV && k->model != NC_CM_OPENCV_FISHEYE;
}

void nc_colmap_c2w(const double q[4], const double t[3], double c2w[3][4])
{
    double w = q[0], x = q[1], y = q[2], z = q[3];
    double R[3][3] = {{1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)},
                      {2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)},
                      {2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)}};
    /* camera-to-world rotation R^T, centre -R^T t; OpenCV axes (x right,
     * y down, z forward) to OpenGL (x right, y up, z back): negate y, z */
    for (int r = 0; r < 3; r++) {
        c2w[r][0] = R[0][r];
        c2w[r][1] = -R[1][r];
        c2w[r][2] = -R[2][r];
        c2w[r][3] = -(R[0][r] * t[0] + R[1][r] * t[1] + R[2][r] * t[2]);
    }
}

/* ---- id lookups ---------------------------------------------------------- */

typedef struct {
    long id;
    int idx;
} id_ent;
static int cmp_id(const void *a, const void *b)
{
    long x = ((const id_ent *)a)->id, y = ((const id_ent *)b)->id;
    return (x > y) - (x < y);
}
static int find_id(const id_ent *v, int n, long id)
{
    id_ent k = {id, 0};
    const id_ent *e = bsearch(&k, v, (size_t)n, sizeof *v, cmp_id);
    return e ? e->idx : -1;
}
/* sorted (id, index) table; the index of a duplicate id in *dup, else -1 */
static id_ent *id_table(int n, long (*get)(const void *, int), const void *arr, int *dup)
{
    id_ent *v = malloc(sizeof *v * (size_t)(n > 0 ? n : 1));
    *dup = -1;
    if (!v)
        return NULL;
    for (int i = 0; i < n; i++)
        v[i] = (id_ent){get(arr, i), i};
    qsort(v, (size_t)n, sizeof *v, cmp_id);
    for (int i = 1; i < n; i++)
        if (v[i].id == v[i - 1].id)
            *dup = v[i].idx;
    return v;
}
static long cam_id(const void *a, int i) { return ((const nc_colmap_camera *)a)[i].id; }
static long img_id(const void *a, int i) { return ((const nc_colmap_image *)a)[i].id; }

/* the images' (id, index) table for the tracks of points3D; a duplicate
 * image id is an error (images_path names the file) */
static nc_status image_ids(const nc_colmap_model *m, const char *images_path, id_ent **ids)
{
    int dup;
    if (!(*ids = id_table(m->n_images, img_id, m->images, &dup)))
        return nc_set_error(NC_ERR_NOMEM, "%s: out of memory", images_path);
    if (dup >= 0) {
        free(*ids);
        *ids = NULL;
        return nc_set_error(NC_ERR_PARSE, "%s: image id %d appears twice", images_path, m->images[dup].id);
    }
    return NC_OK;
}

/* ---- record checks shared by both formats -------------------------------- */

static nc_status check_camera(const char *path, nc_colmap_camera *c, long w, long h, int np)
{
    if (c->model < 0 || c->model >= NC_CM_COUNT)
        return nc_set_error(NC_ERR_PARSE, "%s: camera %d: unknown camera model %d", path, c->id, c->model);
    if (np != MODELS[c->model].n)
        return nc_set_error(NC_ERR_PARSE, "%s: camera %d: %s takes %d parameters, not %d", path, c->id,
                            MODELS[c->model].name, MODELS[c->model].n, np);
    if (w < 1 || h < 1 || w > 65536 || h > 65536)
        return nc_set_error(NC_ERR_PARSE, "%s: camera %d: image size %ldx%ld out of range", path, c->id, w, h);
    c->w = (int)w;
    c->h = (int)h;
    for (int k = 0; k < np; k++)
        if (!isfinite(c->p[k]))
            return nc_set_error(NC_ERR_PARSE, "%s: camera %d: parameter %d is not finite", path, c->id, k);
    return NC_OK;
}

static nc_status check_image(const char *path, nc_colmap_image *im)
{
    double n = 0;
    for (int k = 0; k < 4; k++)
        n += im->q[k] * im->q[k];
    n = sqrt(n);
    if (!(n > 1e-6 && n < 1e6) || !isfinite(im->t[0] + im->t[1] + im->t[2]))
        return nc_set_error(NC_ERR_PARSE, "%s: image %d: pose is not a finite rotation and translation", path,
                            im->id);
    for (int k = 0; k < 4; k++)
        im->q[k] /= n;
    if (!im->name[0])
        return nc_set_error(NC_ERR_PARSE, "%s: image %d: empty name", path, im->id);
    return NC_OK;
}

static nc_status push(double **v, int *n, double z)
{
    if ((*n & (*n - 1)) == 0) { /* grow at powers of two */
        double *d = realloc(*v, sizeof(double) * (size_t)(*n ? 2 * *n : 16));
        if (!d)
            return nc_set_error(NC_ERR_NOMEM, "points3D: out of memory");
        *v = d;
    }
    (*v)[(*n)++] = z;
    return NC_OK;
}

/* one observation: point p seen by image ii -> its depth there, kept apart
 * for points seen by fewer than 3 images (two-view points include the
 * badly triangulated ones: on the forward photos some land at a tenth of
 * the nearest true depth) */
static nc_status add_depth(nc_colmap_model *m, int ii, const double p[3], uint64_t track_len)
{
    nc_colmap_image *im = &m->images[ii];
    double c2w[3][4], z = 0;
    nc_colmap_c2w(im->q, im->t, c2w);
    for (int k = 0; k < 3; k++) /* depth along the viewing axis (-back) */
        z -= c2w[k][2] * (p[k] - c2w[k][3]);
    if (!(z > 0) || !isfinite(z))
        return NC_OK;
    return track_len >= 3 ? push(&im->depth, &im->n_obs, z) : push(&im->weak_depth, &im->n_weak, z);
}

/* ---- binary ---------------------------------------------------------------- */

typedef struct {
    const unsigned char *p, *end, *base;
    const char *path;
} rd;

static int need(rd *r, size_t n) { return (size_t)(r->end - r->p) >= n; }
static uint64_t u64(rd *r)
{
    uint64_t v = 0;
    for (int k = 7; k >= 0; k--)
        v = v << 8 | r->p[k];
    r->p += 8;
    return v;
}
static int32_t i32(rd *r)
{
    uint32_t v = (uint32_t)r->p[0] | (uint32_t)r->p[1] << 8 | (uint32_t)r->p[2] << 16 | (uint32_t)r->p[3] << 24;
    r->p += 4;
    return (int32_t)v;
}
static double f64(rd *r)
{
    uint64_t v = u64(r);
    double d;
    memcpy(&d, &v, 8);
    return d;
}
#define TRUNC(what, i)                                                                                             \
    nc_set_error(NC_ERR_PARSE, "%s: truncated at byte %ld (%s %ld)", r.path, (long)(r.p - r.base), what, (long)(i))

/* count u64 at the start, checked against the bytes left at min_rec each */
static nc_status read_count(rd *r, size_t min_rec, long max, long *n)
{
    if (!need(r, 8))
        return nc_set_error(NC_ERR_PARSE, "%s: shorter than its 8-byte record count", r->path);
    uint64_t c = u64(r);
    if (c > (uint64_t)max || c * min_rec > (uint64_t)(r->end - r->p))
        return nc_set_error(NC_ERR_PARSE, "%s: %llu records cannot fit in its %ld bytes", r->path,
                            (unsigned long long)c, (long)(r->end - r->base));
    *n = (long)c;
    return NC_OK;
}

static nc_status open_rd(const char *path, unsigned char **buf, rd *r)
{
    nc_status st = NC_OK;
    size_t n = 0;
    *buf = nc_read_file(path, (size_t)4 << 30, &n, &st);
    if (!*buf)
        return st;
    *r = (rd){*buf, *buf + n, *buf, path};
    return NC_OK;
}

/* dir/name opened, its record count read (min_rec bytes each, at most max)
 * and an array of that many elem-byte records allocated (zeroed) */
static nc_status open_file(const char *dir, const char *name, size_t min_rec, long max, size_t elem, void **arr,
                           char *path, size_t plen, unsigned char **buf, rd *r, long *n)
{
    snprintf(path, plen, "%s/%s", dir, name);
    NC_CHECK(open_rd(path, buf, r));
    NC_CHECK(read_count(r, min_rec, max, n));
    if (!(*arr = calloc((size_t)(*n ? *n : 1), elem)))
        return nc_set_error(NC_ERR_NOMEM, "%s: out of memory for %ld records", path, *n);
    return NC_OK;
}

static nc_status read_bin(const char *dir, nc_colmap_model *m)
{
    char path[2600];
    unsigned char *buf = NULL;
    rd r = {0};
    long n = 0;
    nc_status st;
    if ((st = open_file(dir, "cameras.bin", 24, 1 << 20, sizeof *m->cameras, (void **)&m->cameras, path,
                        sizeof path, &buf, &r, &n)) != NC_OK)
        goto done;
    for (long i = 0; i < n; i++) {
        nc_colmap_camera *c = &m->cameras[i];
        if (!need(&r, 24)) {
            st = TRUNC("camera", i);
            goto done;
        }
        c->id = i32(&r);
        c->model = i32(&r);
        uint64_t w = u64(&r), h = u64(&r);
        int np = nc_camera_model_params(c->model);
        if (np && !need(&r, 8 * (size_t)np)) {
            st = TRUNC("camera", i);
            goto done;
        }
        for (int k = 0; k < np; k++)
            c->p[k] = f64(&r);
        if ((st = check_camera(path, c, w > 65536 ? -1 : (long)w, h > 65536 ? -1 : (long)h, np)) != NC_OK)
            goto done;
        m->n_cameras++;
    }
    free(buf);
    buf = NULL;
    if ((st = open_file(dir, "images.bin", 73, 1 << 24, sizeof *m->images, (void **)&m->images, path, sizeof path,
                        &buf, &r, &n)) != NC_OK)
        goto done;
    for (long i = 0; i < n; i++) {
        nc_colmap_image *im = &m->images[i];
        if (!need(&r, 64)) {
            st = TRUNC("image", i);
            goto done;
        }
        im->id = i32(&r);
        for (int k = 0; k < 4; k++)
            im->q[k] = f64(&r);
        for (int k = 0; k < 3; k++)
            im->t[k] = f64(&r);
        im->cam = i32(&r); /* the id for now */
        size_t len = 0;
        while (r.p + len < r.end && r.p[len])
            len++;
        if (r.p + len >= r.end) {
            st = TRUNC("image", i);
            goto done;
        }
        if (len >= sizeof im->name) {
            st = nc_set_error(NC_ERR_PARSE, "%s: image %d: name longer than %zu bytes", path, im->id,
                              sizeof im->name - 1);
            goto done;
        }
        memcpy(im->name, r.p, len);
        r.p += len + 1;
        if (!need(&r, 8)) {
            st = TRUNC("image", i);
            goto done;
        }
        uint64_t n2 = u64(&r);
        if (n2 > (uint64_t)(r.end - r.p) / 24) {
            st = nc_set_error(NC_ERR_PARSE, "%s: image %d: %llu 2-d points cannot fit in the file", path, im->id,
                              (unsigned long long)n2);
            goto done;
        }
        r.p += 24 * n2;
        m->n_images++;
        if ((st = check_image(path, im)) != NC_OK)
            goto done;
    }
    free(buf);
    buf = NULL;
    id_ent *ids = NULL;
    if ((st = image_ids(m, path, &ids)) != NC_OK)
        goto done;
    if ((st = open_file(dir, "points3D.bin", 51, 1l << 31, 3 * sizeof(double), (void **)&m->xyz, path, sizeof path,
                        &buf, &r, &n)) != NC_OK) {
        free(ids);
        goto done;
    }
    for (long i = 0; i < n; i++) {
        if (!need(&r, 51)) {
            st = TRUNC("point", i);
            break;
        }
        uint64_t pid = u64(&r);
        double *p = m->xyz + 3 * i;
        for (int k = 0; k < 3; k++)
            p[k] = f64(&r);
        r.p += 3; /* rgb */
        double err = f64(&r);
        if (isfinite(err) && err >= 0) {
            m->mean_error += err;
            m->n_error++;
        }
        uint64_t len = u64(&r);
        if (len > (uint64_t)(r.end - r.p) / 8) {
            st = nc_set_error(NC_ERR_PARSE, "%s: point %llu: a track of %llu cannot fit in the file", path,
                              (unsigned long long)pid, (unsigned long long)len);
            break;
        }
        if (!isfinite(p[0] + p[1] + p[2])) {
            st = nc_set_error(NC_ERR_PARSE, "%s: point %llu: position is not finite", path, (unsigned long long)pid);
            break;
        }
        for (uint64_t k = 0; k < len && st == NC_OK; k++) {
            int iid = i32(&r);
            (void)i32(&r);
            int ii = find_id(ids, m->n_images, iid);
            if (ii < 0)
                st = nc_set_error(NC_ERR_PARSE, "%s: point %llu: its track names image %d, which images.bin lacks",
                                  path, (unsigned long long)pid, iid);
            else
                st = add_depth(m, ii, p, len);
        }
        m->mean_track += (double)len;
        m->n_points++;
    }
    free(ids);
done:
    free(buf);
    return st;
}

/* ---- text ---------------------------------------------------------------- */

typedef struct {
    char *p;
    const char *path;
    long line;
} tx;

/* next line (NUL-terminated in place); comments skipped unless keep_blank
 * (images.txt's 2-d point lines may be empty); NULL at the end */
static char *next_line(tx *t, int skip_blank)
{
    while (t->p && *t->p) {
        char *s = t->p, *e = strchr(s, '\n');
        t->p = e ? e + 1 : NULL;
        if (e)
            *e = 0;
        t->line++;
        size_t n = strlen(s);
        if (n && s[n - 1] == '\r')
            s[n - 1] = 0;
        while (isspace((unsigned char)*s))
            s++;
        if (*s == '#' || (skip_blank && !*s))
            continue;
        return s;
    }
    return NULL;
}

static int num_tok(char **s, double *v)
{
    char *e;
    errno = 0;
    *v = strtod(*s, &e);
    if (e == *s || errno == ERANGE)
        return 0;
    *s = e;
    return 1;
}
static int long_tok(char **s, long *v)
{
    double d;
    if (!num_tok(s, &d) || d != floor(d) || fabs(d) > 9e15)
        return 0;
    *v = (long)d;
    return 1;
}
#define BADLINE(what) nc_set_error(NC_ERR_PARSE, "%s:%ld: malformed %s", t.path, t.line, what)

/* room for record n in *arr (doubling, at most max records) */
static nc_status grow(void **arr, int n, int *cap, size_t elem, int max, const char *path, const char *what)
{
    if (n < *cap)
        return NC_OK;
    void *nv = *cap < max ? realloc(*arr, elem * (size_t)(*cap ? 2 * *cap : 8)) : NULL;
    if (!nv)
        return nc_set_error(NC_ERR_PARSE, "%s: too many %s (or out of memory)", path, what);
    *cap = *cap ? 2 * *cap : 8;
    *arr = nv;
    return NC_OK;
}

static nc_status read_txt(const char *dir, nc_colmap_model *m)
{
    char path[2600];
    unsigned char *buf = NULL;
    size_t size;
    nc_status st = NC_OK;
    snprintf(path, sizeof path, "%s/cameras.txt", dir);
    if (!(buf = nc_read_file(path, (size_t)1 << 30, &size, &st)))
        return st;
    tx t = {(char *)buf, path, 0};
    int cap = 0;
    char *s;
    while ((s = next_line(&t, 1))) {
        if ((st = grow((void **)&m->cameras, m->n_cameras, &cap, sizeof *m->cameras, 1 << 20, path, "cameras")))
            goto done;
        nc_colmap_camera *c = &m->cameras[m->n_cameras];
        memset(c, 0, sizeof *c);
        long id, w, h;
        char name[64];
        int used = 0;
        if (!long_tok(&s, &id) || sscanf(s, " %63s%n", name, &used) != 1 || (s += used, 0) || !long_tok(&s, &w) ||
            !long_tok(&s, &h)) {
            st = BADLINE("camera line (ID MODEL WIDTH HEIGHT PARAMS...)");
            goto done;
        }
        c->id = (int)id;
        c->model = nc_camera_model_from_name(name);
        if (c->model < 0) {
            st = nc_set_error(NC_ERR_PARSE, "%s:%ld: camera %ld: unknown camera model '%s'", path, t.line, id, name);
            goto done;
        }
        int np = 0;
        double v;
        while (np < 13 && num_tok(&s, &v))
            c->p[np < 12 ? np : 11] = v, np++;
        while (isspace((unsigned char)*s))
            s++;
        if (*s) {
            st = BADLINE("camera parameter");
            goto done;
        }
        if ((st = check_camera(path, c, w, h, np)) != NC_OK)
            goto done;
        m->n_cameras++;
    }
    free(buf);

    snprintf(path, sizeof path, "%s/images.txt", dir);
    if (!(buf = nc_read_file(path, (size_t)4 << 30, &size, &st)))
        return st;
    t = (tx){(char *)buf, path, 0};
    cap = 0;
    while ((s = next_line(&t, 1))) {
        if ((st = grow((void **)&m->images, m->n_images, &cap, sizeof *m->images, 1 << 24, path, "images")))
            goto done;
        nc_colmap_image *im = &m->images[m->n_images];
        memset(im, 0, sizeof *im);
        long id, cid;
        int ok = long_tok(&s, &id);
        for (int k = 0; k < 4 && ok; k++)
            ok = num_tok(&s, &im->q[k]);
        for (int k = 0; k < 3 && ok; k++)
            ok = num_tok(&s, &im->t[k]);
        ok = ok && long_tok(&s, &cid);
        while (ok && isspace((unsigned char)*s))
            s++;
        if (!ok || !*s || id < -2147483647 || id > 2147483647) {
            st = BADLINE("image line (IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME)");
            goto done;
        }
        im->id = (int)id;
        im->cam = cid < -2147483647 || cid > 2147483647 ? -1 : (int)cid;
        size_t len = strlen(s);
        while (len && isspace((unsigned char)s[len - 1]))
            len--;
        if (len >= sizeof im->name) {
            st = nc_set_error(NC_ERR_PARSE, "%s:%ld: image name longer than %zu bytes", path, t.line,
                              sizeof im->name - 1);
            goto done;
        }
        memcpy(im->name, s, len);
        im->name[len] = 0;
        m->n_images++;
        if ((st = check_image(path, im)) != NC_OK)
            goto done;
        next_line(&t, 0); /* its 2-d points (the depths come from points3D's tracks) */
    }
    free(buf);
    buf = NULL;
    id_ent *ids = NULL;
    if ((st = image_ids(m, path, &ids)) != NC_OK)
        return st;

    snprintf(path, sizeof path, "%s/points3D.txt", dir);
    if (!(buf = nc_read_file(path, (size_t)4 << 30, &size, &st))) {
        free(ids);
        return st;
    }
    t = (tx){(char *)buf, path, 0};
    long pcap = 0;
    while (st == NC_OK && (s = next_line(&t, 1))) {
        if (m->n_points == pcap) {
            double *nv = realloc(m->xyz, sizeof(double) * 3 * (size_t)(pcap = pcap ? 2 * pcap : 1024));
            if (!nv) {
                st = nc_set_error(NC_ERR_NOMEM, "%s: out of memory", path);
                break;
            }
            m->xyz = nv;
        }
        double *p = m->xyz + 3 * m->n_points, rgb, err;
        long pid;
        int ok = long_tok(&s, &pid);
        for (int k = 0; k < 3 && ok; k++)
            ok = num_tok(&s, &p[k]);
        for (int k = 0; k < 3 && ok; k++)
            ok = num_tok(&s, &rgb);
        ok = ok && num_tok(&s, &err) && isfinite(p[0] + p[1] + p[2]);
        if (!ok) {
            st = BADLINE("point line (POINT3D_ID X Y Z R G B ERROR TRACK...)");
            break;
        }
        if (isfinite(err) && err >= 0) {
            m->mean_error += err;
            m->n_error++;
        }
        uint64_t len = 0; /* the track's length: half its tokens */
        for (const char *q = s; *q;) {
            while (isspace((unsigned char)*q))
                q++;
            if (*q)
                len++;
            while (*q && !isspace((unsigned char)*q))
                q++;
        }
        len /= 2;
        long iid, p2;
        while (st == NC_OK && long_tok(&s, &iid)) {
            if (!long_tok(&s, &p2)) {
                st = BADLINE("track (pairs of IMAGE_ID POINT2D_IDX)");
                break;
            }
            int ii = find_id(ids, m->n_images, iid);
            if (ii < 0)
                st = nc_set_error(NC_ERR_PARSE, "%s:%ld: point %ld: its track names image %ld, which images.txt lacks",
                                  path, t.line, pid, iid);
            else
                st = add_depth(m, ii, p, len);
        }
        while (isspace((unsigned char)*s))
            s++;
        if (st == NC_OK && *s)
            st = BADLINE("track (pairs of IMAGE_ID POINT2D_IDX)");
        m->mean_track += (double)len;
        m->n_points++;
    }
    free(ids);
done:
    free(buf);
    return st;
}

static int exists(const char *p)
{
    struct stat sb;
    return stat(p, &sb) == 0;
}

nc_status nc_colmap_read(const char *dir, nc_colmap_model *m)
{
    memset(m, 0, sizeof *m);
    snprintf(m->dir, sizeof m->dir, "%s", dir);
    char p[2600];
    snprintf(p, sizeof p, "%s/cameras.bin", dir);
    m->binary = exists(p);
    snprintf(p, sizeof p, "%s/cameras.txt", dir);
    if (!m->binary && !exists(p))
        return nc_set_error(NC_ERR_IO, "%s: no COLMAP model here (no cameras.bin or cameras.txt)", dir);
    nc_status st = m->binary ? read_bin(dir, m) : read_txt(dir, m);
    m->mean_error = m->n_error ? m->mean_error / m->n_error : 0;
    m->mean_track = m->n_points ? m->mean_track / (double)m->n_points : 0;
    const char *ext = m->binary ? "bin" : "txt";
    int dup = -1;
    if (st == NC_OK) { /* camera ids unique (image ids: checked by the readers); image cameras exist (cam: id -> index) */
        id_ent *cams = id_table(m->n_cameras, cam_id, m->cameras, &dup);
        if (!cams)
            st = nc_set_error(NC_ERR_NOMEM, "%s: out of memory", dir);
        else if (dup >= 0)
            st = nc_set_error(NC_ERR_PARSE, "%s/cameras.%s: camera id %d appears twice", dir, ext,
                              m->cameras[dup].id);
        for (int i = 0; st == NC_OK && i < m->n_images; i++) {
            int ci = find_id(cams, m->n_cameras, m->images[i].cam);
            if (ci < 0)
                st = nc_set_error(NC_ERR_PARSE, "%s/images.%s: image %d (%s) uses camera %d, which cameras.%s lacks",
                                  dir, ext, m->images[i].id, m->images[i].name, m->images[i].cam, ext);
            m->images[i].cam = ci;
        }
        free(cams);
    }
    if (st != NC_OK)
        nc_colmap_free(m);
    return st;
}

/* registered images of the model in dir without reading it all: -1 if none */
static long count_images(const char *dir)
{
    char p[2600];
    snprintf(p, sizeof p, "%s/images.bin", dir);
    FILE *f = fopen(p, "rb");
    if (f) {
        unsigned char b[8];
        long n = -1;
        if (fread(b, 1, 8, f) == 8) {
            rd r = {b, b + 8, b, p};
            uint64_t v = u64(&r);
            n = v < (1u << 24) ? (long)v : -1;
        }
        fclose(f);
        return n;
    }
    nc_colmap_model m;
    if (nc_colmap_read(dir, &m) != NC_OK)
        return -1;
    long n = m.n_images;
    nc_colmap_free(&m);
    return n;
}

static int has_model(const char *d)
{
    char p[2600];
    snprintf(p, sizeof p, "%s/cameras.bin", d);
    if (exists(p))
        return 1;
    snprintf(p, sizeof p, "%s/cameras.txt", d);
    return exists(p);
}

nc_status nc_colmap_find(const char *dir, char *out, size_t len, char *note, size_t nlen)
{
    char sp[2100];
    snprintf(sp, sizeof sp, "%s/sparse", dir);
    note[0] = 0;
    if (has_model(sp)) {
        snprintf(out, len, "%s", sp);
        return NC_OK;
    }
    DIR *d = opendir(sp);
    if (!d)
        return nc_set_error(NC_ERR_IO, "%s: no COLMAP model (no sparse/ directory)", dir);
    long best = -1, best_k = -1;
    int n_models = 0;
    struct dirent *e;
    while ((e = readdir(d))) {
        char *end;
        long k = strtol(e->d_name, &end, 10);
        if (!isdigit((unsigned char)e->d_name[0]) || *end)
            continue;
        char md[2400];
        snprintf(md, sizeof md, "%s/%s", sp, e->d_name);
        if (!has_model(md))
            continue;
        n_models++;
        long n = count_images(md);
        if (n > best || (n == best && k < best_k)) {
            best = n;
            best_k = k;
        }
    }
    closedir(d);
    if (best_k < 0 || best < 0)
        return nc_set_error(NC_ERR_IO, "%s: no readable COLMAP model in sparse/ (sparse/0 ...)", dir);
    snprintf(out, len, "%s/%ld", sp, best_k);
    if (n_models > 1)
        snprintf(note, nlen, "%d models in %s: taking sparse/%ld, the one with the most registered images (%ld)",
                 n_models, sp, best_k, best);
    return NC_OK;
}

static int cmp_dbl(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}
/* numpy's default (linear) percentile of sorted v */
static double percentile(const double *v, int n, double q)
{
    double pos = q / 100.0 * (n - 1);
    int i = (int)floor(pos);
    if (i >= n - 1)
        return v[n - 1];
    return v[i] + (pos - i) * (v[i + 1] - v[i]);
}

static int cmp_name(const void *a, const void *b)
{
    return strcmp((*(nc_colmap_image *const *)a)->name, (*(nc_colmap_image *const *)b)->name);
}

nc_status nc_scene_load_colmap(const char *dir, const char *split, int downscale, const nc_llff_options *o,
                               nc_scene *s)
{
    memset(s, 0, sizeof *s);
    if (downscale < 1)
        return nc_set_error(NC_ERR_INVALID, "--downscale must be >= 1");
    char md[2200], note[512];
    NC_CHECK(nc_colmap_find(dir, md, sizeof md, note, sizeof note));
    nc_colmap_model m;
    NC_CHECK(nc_colmap_read(md, &m));
    const char *ext = m.binary ? "bin" : "txt";
    nc_status st = NC_OK;
    nc_pose_in *P = NULL;
    nc_colmap_image **order = NULL;
    if (m.n_images == 0) {
        st = nc_set_error(NC_ERR_PARSE, "%s/images.%s: no registered images", md, ext);
        goto out;
    }
    for (int c = 0; c < m.n_cameras; c++) { /* fisheyes: the rays op has no model for them */
        const nc_colmap_camera *k = &m.cameras[c];
        if (k->model == NC_CM_OPENCV_FISHEYE || k->model >= NC_CM_FOV) { /* not pinhole even at k = 0 */
            st = nc_set_error(NC_ERR_UNSUPPORTED,
                              "%s/cameras.%s: camera %d is %s, a fisheye model nerfcl does not trace: undistort "
                              "the images first (colmap image_undistorter --output_type COLMAP)",
                              md, ext, k->id, MODELS[k->model].name);
            goto out;
        }
    }
    P = calloc((size_t)m.n_images, sizeof *P);
    order = malloc(sizeof *order * (size_t)m.n_images);
    if (!P || !order) {
        st = nc_set_error(NC_ERR_NOMEM, "%s: out of memory", md);
        goto out;
    }
    for (int i = 0; i < m.n_images; i++)
        order[i] = &m.images[i];
    qsort(order, (size_t)m.n_images, sizeof *order, cmp_name);
    /* images without points get the bounds of all the others */
    double gmin = INFINITY, gmax = 0;
    for (int i = 0; i < m.n_images; i++) {
        nc_colmap_image *im = order[i];
        if (i > 0 && !strcmp(im->name, order[i - 1]->name)) {
            st = nc_set_error(NC_ERR_PARSE, "%s/images.%s: image name %s appears twice", md, ext, im->name);
            goto out;
        }
        double *d = im->n_obs ? im->depth : im->weak_depth; /* points of 3+ views if any */
        int nd = im->n_obs ? im->n_obs : im->n_weak;
        if (nd) {
            qsort(d, (size_t)nd, sizeof(double), cmp_dbl);
            P[i].bounds[0] = percentile(d, nd, 0.1);
            P[i].bounds[1] = percentile(d, nd, 99.9);
            gmin = fmin(gmin, P[i].bounds[0]);
            gmax = fmax(gmax, P[i].bounds[1]);
        }
        const nc_colmap_camera *k = &m.cameras[im->cam];
        double f[4], *dd = P[i].dist;
        nc_colmap_intrinsics(k, f, dd);
        P[i].fx = f[0];
        P[i].fy = f[1];
        P[i].cx = f[2];
        P[i].cy = f[3];
        P[i].iw = k->w;
        P[i].ih = k->h;
        for (int j = 0; j < 8; j++)
            P[i].distorted |= dd[j] != 0;
        nc_colmap_c2w(im->q, im->t, P[i].c2w);
        snprintf(P[i].path, sizeof P[i].path, "%s/images/%s", dir, im->name);
    }
    if (!(gmin > 0 && gmax > 0)) {
        st = nc_set_error(NC_ERR_PARSE, "%s/points3D.%s: no 3-d point in front of any camera, so no near/far bounds "
                          "(%ld points)", md, ext, m.n_points);
        goto out;
    }
    for (int i = 0; i < m.n_images; i++)
        if (!order[i]->n_obs && !order[i]->n_weak) {
            P[i].bounds[0] = gmin;
            P[i].bounds[1] = gmax;
        }
    char src[2300];
    snprintf(src, sizeof src, "%s/images.%s", md, ext);
    st = nc_scene_from_poses(P, m.n_images, src, "points3D depths", split, downscale, o, s);
    if (st == NC_OK)
        snprintf(s->note, sizeof s->note, "%s", note);
out:
    free(P);
    free(order);
    nc_colmap_free(&m);
    return st;
}
