/* LLFF scenes: poses_bounds.npy (N x 17: a row-major 3x5 [down, right,
 * back | centre | H W focal] per image, then near and far depth bounds) with
 * images/ or images_<downscale>/, read as the reference loader
 * (load_llff.py) does: axes to [right, up, back], positions and bounds
 * scaled by 1 / (bd_factor * min bound), poses recentred on their average;
 * every holdout-th image is held out as the test/val split. */
#include <ctype.h>
#include <dirent.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "nerfcl/backend.h"
#include "nerfcl/scene.h"
#include "scene_internal.h"

void nc_llff_defaults(nc_llff_options *o)
{
    o->holdout = 8;
    o->recenter = 1;
    o->bd_factor = 0.75;
    o->kind = NC_KIND_AUTO;
}

/* .npy of float64/float32, C order, 2-d; every size checked against the file */
nc_status nc_npy_read(const char *path, int *rows, int *cols, double **out)
{
    *out = NULL;
    nc_status st = NC_OK;
    size_t usize = 0;
    unsigned char *b = nc_read_file(path, 256u << 20, &usize, &st);
    if (!b)
        return st;
    long size = (long)usize;
    if (size < 10) {
        free(b);
        return nc_set_error(NC_ERR_PARSE, "%s: not a .npy file (%ld bytes)", path, size);
    }
    size_t hl = 0, ho = 0;
    if (memcmp(b, "\x93NUMPY", 6) != 0) {
        st = nc_set_error(NC_ERR_PARSE, "%s: not a .npy file (no \\x93NUMPY magic)", path);
        goto done;
    }
    if (b[6] == 1) {
        hl = b[8] | (size_t)b[9] << 8;
        ho = 10;
    } else if ((b[6] == 2 || b[6] == 3) && size >= 12) {
        hl = b[8] | (size_t)b[9] << 8 | (size_t)b[10] << 16 | (size_t)b[11] << 24;
        ho = 12;
    } else {
        st = nc_set_error(NC_ERR_PARSE, "%s: unsupported .npy version %d", path, b[6]);
        goto done;
    }
    if (ho + hl > (size_t)size) {
        st = nc_set_error(NC_ERR_PARSE, "%s: .npy header runs past the end of the file", path);
        goto done;
    }
    char hdr[1024];
    size_t n = hl < sizeof hdr - 1 ? hl : sizeof hdr - 1;
    memcpy(hdr, b + ho, n);
    hdr[n] = 0;
    for (size_t i = 0; i < n; i++)
        if (!hdr[i])
            hdr[i] = ' ';
    int elem = strstr(hdr, "'<f8'") ? 8 : strstr(hdr, "'<f4'") ? 4 : 0;
    const char *sh = strstr(hdr, "'shape':");
    long r = -1, c = -1;
    if (!elem || !strstr(hdr, "'fortran_order': False") || !sh ||
        sscanf(sh, "'shape': (%ld, %ld)", &r, &c) != 2 || r < 1 || c < 1 || r > (1 << 20) || c > (1 << 20)) {
        st = nc_set_error(NC_ERR_PARSE, "%s: need a 2-d little-endian float64/float32 array in C order (header %.80s)",
                          path, hdr);
        goto done;
    }
    if ((size_t)r * (size_t)c * (size_t)elem > (size_t)size - ho - hl) {
        st = nc_set_error(NC_ERR_PARSE, "%s: %ld x %ld values do not fit in the file (%ld bytes)", path, r, c, size);
        goto done;
    }
    double *d = malloc(sizeof(double) * (size_t)r * (size_t)c);
    if (!d) {
        st = nc_set_error(NC_ERR_NOMEM, "%s: out of memory", path);
        goto done;
    }
    const unsigned char *p = b + ho + hl;
    for (size_t i = 0; i < (size_t)r * (size_t)c; i++) {
        if (elem == 8) {
            memcpy(&d[i], p + 8 * i, 8);
        } else {
            float v;
            memcpy(&v, p + 4 * i, 4);
            d[i] = v;
        }
    }
    *rows = (int)r;
    *cols = (int)c;
    *out = d;
done:
    free(b);
    return st;
}

static int is_image_name(const char *n)
{
    const char *e = strrchr(n, '.');
    if (!e || n[0] == '.')
        return 0;
    char x[8] = {0};
    for (int i = 0; i < 7 && e[i + 1]; i++)
        x[i] = (char)tolower((unsigned char)e[i + 1]);
    return !strcmp(x, "png") || !strcmp(x, "jpg") || !strcmp(x, "jpeg") || !strcmp(x, "tif") || !strcmp(x, "tiff");
}

static int cmp_str(const void *a, const void *b) { return strcmp(*(char *const *)a, *(char *const *)b); }

char **nc_list_images(const char *dir, int *count)
{
    *count = 0;
    DIR *d = opendir(dir);
    if (!d)
        return NULL;
    int cap = 64;
    char **v = malloc(sizeof(char *) * cap);
    struct dirent *e;
    while (v && (e = readdir(d))) {
        if (!is_image_name(e->d_name))
            continue;
        if (*count == cap) {
            char **nv = realloc(v, sizeof(char *) * (cap *= 2));
            if (!nv)
                break;
            v = nv;
        }
        v[(*count)++] = strdup(e->d_name);
    }
    closedir(d);
    if (v)
        qsort(v, (size_t)*count, sizeof(char *), cmp_str);
    return v;
}

nc_status nc_scene_load_llff(const char *dir, const char *split, int downscale, const nc_llff_options *o,
                             nc_scene *s)
{
    memset(s, 0, sizeof *s);
    if (downscale < 1)
        return nc_set_error(NC_ERR_INVALID, "--downscale must be >= 1");
    char path[2200];
    snprintf(path, sizeof path, "%s/poses_bounds.npy", dir);
    int N, C;
    double *pb;
    NC_CHECK(nc_npy_read(path, &N, &C, &pb));
    if (C != 17) {
        free(pb);
        return nc_set_error(NC_ERR_PARSE, "%s: %d columns, LLFF's layout has 17 (3x5 pose, near, far)", path, C);
    }
    /* images_<downscale>/ holds pre-shrunk copies; else shrink images/ */
    char idir[2200];
    int area = downscale, n_img = 0;
    snprintf(idir, sizeof idir, "%s/images_%d", dir, downscale);
    char **names = downscale > 1 ? nc_list_images(idir, &n_img) : NULL;
    if (names && n_img == N) {
        area = 1;
    } else {
        for (int i = 0; i < n_img; i++)
            free(names[i]);
        free(names);
        snprintf(idir, sizeof idir, "%s/images", dir);
        names = nc_list_images(idir, &n_img);
    }
    nc_status st = NC_OK;
    nc_pose_in *P = NULL;
    if (!names || n_img != N) {
        st = nc_set_error(NC_ERR_PARSE, "%s: %d poses but %d images in %s", path, N, n_img, idir);
        goto out;
    }
    for (int i = 0; i < N * 17; i++)
        if (!(fabs(pb[i]) <= 1e9)) {
            st = nc_set_error(NC_ERR_PARSE, "%s: row %d: value %g is not a finite number", path, i / 17, pb[i]);
            goto out;
        }
    P = calloc((size_t)N, sizeof *P);
    for (int i = 0; P && i < N; i++) {
        const double *p = pb + 17 * (size_t)i;
        /* camera-to-world [right, up, back, centre] (OpenGL) from [down, right, back, centre] */
        for (int r = 0; r < 3; r++) {
            P[i].c2w[r][0] = p[r * 5 + 1];
            P[i].c2w[r][1] = -p[r * 5 + 0];
            P[i].c2w[r][2] = p[r * 5 + 2];
            P[i].c2w[r][3] = p[r * 5 + 3];
        }
        P[i].bounds[0] = p[15];
        P[i].bounds[1] = p[16];
        P[i].iw = p[9] >= 1 && p[9] < 1e6 ? (int)p[9] : 0; /* the file's H W focal */
        P[i].ih = p[4] >= 1 && p[4] < 1e6 ? (int)p[4] : 0;
        P[i].fx = P[i].fy = p[14];
        P[i].cx = 0.5 * p[9];
        P[i].cy = 0.5 * p[4];
        snprintf(P[i].path, sizeof P[i].path, "%s/%s", idir, names[i]);
    }
    if (!P)
        st = nc_set_error(NC_ERR_NOMEM, "%s: out of memory", path);
    else
        st = nc_scene_from_poses(P, N, path, "poses_bounds.npy", split, area, o, s);
out:
    for (int i = 0; names && i < n_img; i++)
        free(names[i]);
    free(names);
    free(pb);
    free(P);
    return st;
}

/* Shared by LLFF and COLMAP scenes: hold-out, images, intrinsics to the
 * loaded size, then the kind and its normalisation (nc_scene_finish). */
nc_status nc_scene_from_poses(const nc_pose_in *P, int N, const char *src, const char *bounds_from, const char *split,
                              int area, const nc_llff_options *o, nc_scene *s)
{
    memset(s, 0, sizeof *s);
    nc_status st = NC_OK;
    for (int i = 0; i < N; i++)
        if (!(P[i].iw >= 1 && P[i].ih >= 1 && P[i].fx > 0 && P[i].fy > 0 && isfinite(P[i].cx) && isfinite(P[i].cy)))
            return nc_set_error(NC_ERR_PARSE, "%s: image %d: bad intrinsics (%dx%d, focal %g %g)", src, i, P[i].iw,
                                P[i].ih, P[i].fx, P[i].fy);
    int test = strcmp(split, "train") != 0, n = 0;
    for (int i = 0; i < N; i++)
        n += o->holdout <= 0 || ((i % o->holdout == 0) == test);
    if (n == 0)
        return nc_set_error(NC_ERR_PARSE, "%s: the %s split is empty (holdout %d of %d images)", src, split,
                            o->holdout, N);
    double *ref = malloc(sizeof(double) * 12 * (size_t)N), *bounds = malloc(sizeof(double) * 2 * (size_t)N);
    double *view = malloc(sizeof(double) * 12 * (size_t)n);
    s->n_views = n;
    s->cams = calloc((size_t)n * NC_CAM_FLOATS, sizeof(float));
    s->names = calloc((size_t)n, sizeof(char *));
    if (!s->cams || !s->names || !ref || !bounds || !view)
        st = nc_set_error(NC_ERR_NOMEM, "%s: out of memory", src);
    for (int i = 0; st == NC_OK && i < N; i++) {
        memcpy(ref + 12 * (size_t)i, P[i].c2w, sizeof P[i].c2w);
        memcpy(bounds + 2 * (size_t)i, P[i].bounds, sizeof P[i].bounds);
    }
    for (int i = 0, v = 0; i < N && st == NC_OK; i++) {
        if (!(o->holdout <= 0 || ((i % o->holdout == 0) == test)))
            continue;
        s->names[v] = strdup(P[i].path);
        int W = -1, H = -1;
        if ((st = put_image(s, v, n, P[i].path, &W, &H, area)) != NC_OK)
            break;
        double kx = (double)W / P[i].iw / area, ky = (double)H / P[i].ih / area; /* intrinsics to this image */
        float *cm = s->cams + (size_t)v * NC_CAM_FLOATS;
        cm[0] = (float)(P[i].fx * kx);
        cm[1] = (float)(P[i].fy * ky);
        cm[2] = (float)(P[i].cx * kx);
        cm[3] = (float)(P[i].cy * ky);
        if (P[i].distorted) { /* on normalised coordinates: unchanged by the downscale */
            cm[16] = 1.0f;
            for (int k = 0; k < 8; k++)
                cm[17 + k] = (float)P[i].dist[k];
        }
        memcpy(view + 12 * (size_t)v, P[i].c2w, sizeof P[i].c2w);
        v++;
    }
    if (st == NC_OK) {
        nc_scene_frames f = {ref, N, bounds, 0.9, 1, bounds_from, view, 0, src};
        st = nc_scene_finish(s, &f, o);
        s->posed_by_sfm = 1;
    }
    free(ref);
    free(bounds);
    free(view);
    if (st != NC_OK)
        nc_scene_free(s);
    return st;
}
