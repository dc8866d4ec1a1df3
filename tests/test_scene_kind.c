#define _DEFAULT_SOURCE /* realpath */
/* The scene kind read from the data (nc_scene_classify) and what each kind
 * does to the cameras, through every loader: synthetic rigs (a ring looking
 * in, a forward-facing patch, two cameras, all cameras on one side, one
 * camera, transparent images), written as Blender split files, a single
 * transforms.json and an LLFF poses_bounds.npy, then the scenes in data/.
 * argv: a scratch directory, the data/ directory. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "harness.h"
#include "nerfcl/backend.h"
#include "nerfcl/image.h"
#include "nerfcl/scene.h"

#define PI 3.14159265358979323846

/* camera-to-world (OpenGL: looks down -back) at pos looking at target, up hint +z */
static void look_at(double *m, const double pos[3], const double target[3])
{
    double b[3], r[3], u[3], z[3] = {0, 0, 1};
    for (int k = 0; k < 3; k++)
        b[k] = pos[k] - target[k];
    double n = sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]);
    for (int k = 0; k < 3; k++)
        b[k] /= n;
    if (fabs(b[2]) > 0.999) /* looking straight down: another hint */
        z[0] = 1, z[2] = 0;
    r[0] = z[1] * b[2] - z[2] * b[1], r[1] = z[2] * b[0] - z[0] * b[2], r[2] = z[0] * b[1] - z[1] * b[0];
    n = sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
    for (int k = 0; k < 3; k++)
        r[k] /= n;
    u[0] = b[1] * r[2] - b[2] * r[1], u[1] = b[2] * r[0] - b[0] * r[2], u[2] = b[0] * r[1] - b[1] * r[0];
    for (int k = 0; k < 3; k++) {
        m[4 * k + 0] = r[k];
        m[4 * k + 1] = u[k];
        m[4 * k + 2] = b[k];
        m[4 * k + 3] = pos[k];
    }
}

/* n cameras on an arc of `arc` degrees at radius rad and height h around
 * target, looking at it */
static void arc_rig(double *m, int n, double arc, double rad, double h, const double target[3])
{
    for (int i = 0; i < n; i++) {
        double a = (n > 1 ? arc * i / (arc >= 360 ? n : n - 1) : 0) * PI / 180;
        double p[3] = {target[0] + rad * cos(a), target[1] + rad * sin(a), target[2] + h};
        look_at(m + 12 * i, p, target);
    }
}

/* n cameras on a 2 x 1 patch in the plane y = 0, each looking along +y
 * turned by up to jitter degrees */
static void forward_rig(double *m, int n, double jitter)
{
    for (int i = 0; i < n; i++) {
        double p[3] = {(i % 5) * 0.5 - 1, 0, (i / 5) * 0.25}, a = jitter * sin(1.7 * i + 0.3) * PI / 180;
        double t[3] = {p[0] + 10 * sin(a), 10 * cos(a), p[2] + 10 * sin(0.5 * a)};
        look_at(m + 12 * i, p, t);
    }
}

static nc_scene_kind kind_of(const double *m, int n, double transparent, char *why)
{
    return nc_scene_classify(m, n, transparent, why, 256);
}

/* a 6x4 image per view (alpha 0 on a border when transparent) */
static int write_img(const char *path, int transparent)
{
    float px[6 * 4 * 4];
    for (int i = 0; i < 24; i++) {
        px[4 * i] = (float)(i % 6) / 5, px[4 * i + 1] = (float)(i / 6) / 3, px[4 * i + 2] = 0.5f;
        px[4 * i + 3] = transparent && (i % 6 == 0 || i % 6 == 5) ? 0.0f : 1.0f;
    }
    return nc_image_write(path, 6, 4, 4, px) == NC_OK;
}

/* frames as transforms JSON (file names img_<first + i>.png) */
static int write_json(const char *path, const double *m, int n, int first)
{
    FILE *f = fopen(path, "w");
    if (!f)
        return 0;
    fprintf(f, "{\"camera_angle_x\": 0.7, \"frames\": [");
    for (int i = 0; i < n; i++) {
        const double *c = m + 12 * i;
        fprintf(f, "%s{\"file_path\": \"img_%d\", \"transform_matrix\": [", i ? "," : "", first + i);
        for (int r = 0; r < 3; r++)
            fprintf(f, "[%.17g,%.17g,%.17g,%.17g],", c[4 * r], c[4 * r + 1], c[4 * r + 2], c[4 * r + 3]);
        fprintf(f, "[0,0,0,1]]}");
    }
    fprintf(f, "]}\n");
    return fclose(f) == 0;
}

/* LLFF poses_bounds.npy: rows [down right back | centre | H W focal], near, far */
static int write_npy(const char *path, const double *m, int n, double near, double far)
{
    FILE *f = fopen(path, "wb");
    if (!f)
        return 0;
    char hdr[128];
    int L = snprintf(hdr, sizeof hdr, "{'descr': '<f8', 'fortran_order': False, 'shape': (%d, 17), }", n);
    while ((10 + L + 1) % 64)
        hdr[L++] = ' ';
    hdr[L++] = '\n';
    unsigned char pre[10] = {0x93, 'N', 'U', 'M', 'P', 'Y', 1, 0, (unsigned char)(L & 255), (unsigned char)(L >> 8)};
    fwrite(pre, 1, 10, f);
    fwrite(hdr, 1, (size_t)L, f);
    for (int i = 0; i < n; i++) {
        const double *c = m + 12 * i;
        double row[17];
        for (int r = 0; r < 3; r++) {
            row[5 * r + 0] = -c[4 * r + 1]; /* down = -up */
            row[5 * r + 1] = c[4 * r + 0];
            row[5 * r + 2] = c[4 * r + 2];
            row[5 * r + 3] = c[4 * r + 3];
        }
        row[4] = 4, row[9] = 6, row[14] = 5; /* H W focal */
        row[15] = near, row[16] = far;
        fwrite(row, sizeof row, 1, f);
    }
    return fclose(f) == 0;
}

static void run(const char *cmd)
{
    if (system(cmd) != 0)
        fprintf(stderr, "(%s failed)\n", cmd);
}

/* the scene directory d with n images img_0.. (transparent or not) */
static void make_dir(const char *d, int n, int transparent, const char *sub)
{
    char cmd[8000], p[2400];
    snprintf(cmd, sizeof cmd, "rm -rf '%s' && mkdir -p '%s/%s'", d, d, sub);
    run(cmd);
    for (int i = 0; i < n; i++) {
        snprintf(p, sizeof p, "%s/%s/img_%d.png", d, sub, i);
        write_img(p, transparent);
    }
}

/* camera centre v of a loaded scene, and its radius / height */
static double radius(const nc_scene *s, int v)
{
    const float *c = s->cams + (size_t)v * NC_CAM_FLOATS + 4;
    return sqrt((double)c[3] * c[3] + (double)c[7] * c[7] + (double)c[11] * c[11]);
}

int main(int argc, char **argv)
{
    const char *dir = argc > 1 ? argv[1] : ".", *data = argc > 2 ? argv[2] : "data";
    char why[256];
    static double m[64 * 12];
    const double origin[3] = {0, 0, 0};

    /* 1. the decision on camera rigs */
    arc_rig(m, 24, 360, 4, 1, origin);
    CHECK(kind_of(m, 24, 0, why) == NC_KIND_UNBOUNDED, "a ring of 24 looking in, opaque: unbounded (%s)", why);
    CHECK(kind_of(m, 24, 0.2, why) == NC_KIND_OBJECT && strstr(why, "20.0%"),
          "the same ring with 20%% transparent pixels: object (%s)", why);
    CHECK(kind_of(m, 24, 0.005, why) == NC_KIND_UNBOUNDED, "0.5%% transparent pixels (antialiased edges) stay opaque: %s",
          why);
    forward_rig(m, 20, 20);
    CHECK(kind_of(m, 20, 0, why) == NC_KIND_FORWARD, "20 cameras on a patch, turned up to 20 degrees: forward (%s)", why);
    forward_rig(m, 20, 60);
    CHECK(kind_of(m, 20, 0, why) == NC_KIND_UNBOUNDED, "the patch turned up to 60 degrees: unbounded (%s)", why);
    arc_rig(m, 2, 60, 4, 0, origin);
    CHECK(kind_of(m, 2, 0, why) == NC_KIND_FORWARD, "two cameras 60 degrees apart (30 from their mean): forward (%s)",
          why);
    arc_rig(m, 2, 180, 4, 0, origin);
    CHECK(kind_of(m, 2, 0, why) == NC_KIND_UNBOUNDED && strstr(why, "180.0"),
          "two cameras facing each other (no mean direction): unbounded (%s)", why);
    arc_rig(m, 2, 100, 4, 0, origin);
    CHECK(kind_of(m, 2, 0, why) == NC_KIND_UNBOUNDED, "two cameras 100 degrees apart: unbounded (%s)", why);
    arc_rig(m, 12, 180, 4, 1, origin);
    CHECK(kind_of(m, 12, 0, why) == NC_KIND_UNBOUNDED, "all cameras on one side (a half ring looking in): unbounded (%s)",
          why);
    arc_rig(m, 12, 88, 4, 0, origin);
    CHECK(kind_of(m, 12, 0, why) == NC_KIND_FORWARD, "an 88-degree arc (44 from the mean): forward (%s)", why);
    arc_rig(m, 12, 92, 4, 0, origin);
    CHECK(kind_of(m, 12, 0, why) == NC_KIND_UNBOUNDED, "a 92-degree arc (46 from the mean): unbounded (%s)", why);
    arc_rig(m, 1, 0, 4, 1, origin);
    CHECK(kind_of(m, 1, 0, why) == NC_KIND_FORWARD, "one camera: forward (%s)", why);
    {
        double out[12 * 16];
        for (int i = 0; i < 16; i++) { /* a panorama: one spot, looking out */
            double p[3] = {0.01 * cos(i), 0.01 * sin(i), 1}, t[3] = {5 * cos(2 * PI * i / 16), 5 * sin(2 * PI * i / 16), 1};
            look_at(out + 12 * i, p, t);
        }
        CHECK(kind_of(out, 16, 0, why) == NC_KIND_UNBOUNDED, "cameras at one spot looking out: unbounded (%s)", why);
    }
    CHECK(nc_scene_kind_from_name("unbounded") == NC_KIND_UNBOUNDED && nc_scene_kind_from_name("auto") == NC_KIND_AUTO &&
              nc_scene_kind_from_name("360") == -1 && nc_scene_kind_from_name(NULL) == -1,
          "kind names");

    /* 2. every loader: a ring of 16 around (1, 2, 0.5) at radius 8 (or a
     * forward patch), as a single transforms.json, LLFF and Blender split files */
    char d[2100], p[2300];
    const double tgt[3] = {1, 2, 0.5};
    arc_rig(m, 16, 360, 8, 3, tgt);
    nc_llff_options o;
    nc_llff_defaults(&o);
    nc_scene s, t;
    snprintf(d, sizeof d, "%s/kind_json", dir);
    make_dir(d, 16, 0, ".");
    snprintf(p, sizeof p, "%s/transforms.json", d);
    CHECK(write_json(p, m, 16, 0), "write %s", p);
    CHECK(nc_scene_load_opts(d, "train", 1, &o, &s) == NC_OK, "%s", nc_last_error());
    CHECK(nc_scene_load_opts(d, "test", 1, &o, &t) == NC_OK, "%s", nc_last_error());
    if (s.cams && t.cams) {
        CHECK(s.kind == NC_KIND_UNBOUNDED && t.kind == NC_KIND_UNBOUNDED, "transforms.json ring: unbounded (%s)",
              s.kind_why);
        CHECK(s.n_views == 14 && t.n_views == 2, "transforms.json holds out every 8th frame: %d + %d", s.n_views,
              t.n_views);
        double rmax = 0, hmin = 1e9, hmax = -1e9, upz = 1;
        for (int v = 0; v < s.n_views; v++) {
            rmax = fmax(rmax, radius(&s, v));
            hmin = fmin(hmin, s.cams[v * NC_CAM_FLOATS + 15]);
            hmax = fmax(hmax, s.cams[v * NC_CAM_FLOATS + 15]);
            /* the camera's up has the world up (+z) component of the rig: cos(elevation) */
            upz = fmin(upz, s.cams[v * NC_CAM_FLOATS + 13]);
        }
        double h = 3 / sqrt(64 + 9); /* the rig's height over the target, scaled to radius 1 */
        CHECK(fabs(rmax - 1) < 1e-5 && fabs(hmin - h) < 1e-5 && fabs(hmax - h) < 1e-5 && upz > 0.9,
              "unbounded normalisation: cameras at radius 1 (%g), the target at the origin (heights %g..%g, want %g), "
              "up +z (%g)", rmax, hmin, hmax, h, upz);
        CHECK(isinf(s.far) && fabsf(s.near - 0.05f) < 1e-6f && s.box_size == 4 && s.box_min[0] == -2,
              "no depth bounds: near 0.05, far inf, box [-2, 2]^3 (%g %g %g)", (double)s.near, (double)s.far,
              (double)s.box_size);
        /* the held-out views in the same frame: view 0 of test is frame 0 */
        nc_llff_options all = o;
        all.holdout = 0;
        nc_scene a;
        CHECK(nc_scene_load_opts(d, "train", 1, &all, &a) == NC_OK && a.n_views == 16, "holdout 0: all 16");
        double worst = 0;
        for (int k = 4; a.cams && k < 16; k++)
            worst = fmax(worst, fabs(a.cams[k] - t.cams[k]) + fabs(a.cams[8 * NC_CAM_FLOATS + k] - t.cams[NC_CAM_FLOATS + k]));
        CHECK(worst < 1e-6, "test views normalised as in the whole capture (%g)", worst);
        nc_scene_free(&a);
        /* forced */
        nc_llff_options fo = o;
        fo.kind = NC_KIND_FORWARD;
        CHECK(nc_scene_load_opts(d, "train", 1, &fo, &a) == NC_OK && a.kind == NC_KIND_FORWARD &&
                  strstr(a.kind_why, "forced") && isfinite(a.far),
              "--scene-kind forward is obeyed (%s, far %g)", a.kind_why, (double)a.far);
        nc_scene_free(&a);
    }
    nc_scene_free(&s);
    nc_scene_free(&t);
    /* the same ring x 1000, elsewhere: the same normalised rig (radii and heights) */
    {
        static double big[16 * 12];
        memcpy(big, m, sizeof(double) * 16 * 12);
        for (int i = 0; i < 16; i++)
            for (int k = 0; k < 3; k++)
                big[12 * i + 4 * k + 3] = 1000 * big[12 * i + 4 * k + 3] + 5e4 * (k + 1);
        snprintf(p, sizeof p, "%s/transforms.json", d);
        CHECK(write_json(p, big, 16, 0), "write %s", p);
        nc_llff_options all = o;
        all.holdout = 0;
        nc_scene a;
        CHECK(nc_scene_load_opts(d, "train", 1, &all, &a) == NC_OK, "%s", nc_last_error());
        double worst = 0, h = 3 / sqrt(64 + 9);
        for (int v = 0; a.cams && v < a.n_views; v++)
            worst = fmax(worst, fabs(radius(&a, v) - 1) + fabs(a.cams[v * NC_CAM_FLOATS + 15] - h));
        CHECK(a.cams && worst < 1e-4, "scale and position do not matter: worst %g", worst);
        nc_scene_free(&a);
    }
    /* LLFF: the same ring with depth bounds; a forward patch */
    snprintf(d, sizeof d, "%s/kind_llff", dir);
    make_dir(d, 16, 0, "images");
    snprintf(p, sizeof p, "%s/poses_bounds.npy", d);
    CHECK(write_npy(p, m, 16, 6, 40), "write %s", p);
    CHECK(nc_scene_load_opts(d, "train", 1, &o, &s) == NC_OK, "%s", nc_last_error());
    if (s.cams) {
        double sc = 1 / sqrt(64 + 9);
        CHECK(s.kind == NC_KIND_UNBOUNDED && fabs(s.near - 0.9 * 6 * sc) < 1e-5 && isinf(s.far) &&
                  fabs(radius(&s, 0) - 1) < 1e-5,
              "LLFF ring: unbounded, near 0.9 x the smallest bound scaled (%g, want %g), far inf, radius 1 (%s)",
              (double)s.near, 0.9 * 6 * sc, s.kind_why);
    }
    nc_scene_free(&s);
    forward_rig(m, 16, 10);
    CHECK(write_npy(p, m, 16, 6, 40), "write %s", p);
    CHECK(nc_scene_load_opts(d, "train", 1, &o, &s) == NC_OK, "%s", nc_last_error());
    CHECK(s.cams && s.kind == NC_KIND_FORWARD && fabsf(s.near - 0.9f / 0.75f) < 1e-5f && s.far > s.near && isfinite(s.far),
          "LLFF patch: forward, the LLFF normalisation (near %g)", (double)s.near);
    nc_scene_free(&s);
    /* Blender split files: transparent -> object with the format's box; opaque -> unbounded */
    for (int tr = 1; tr >= 0; tr--) {
        snprintf(d, sizeof d, "%s/kind_blender", dir);
        make_dir(d, 20, tr, ".");
        arc_rig(m, 20, 360, 4, 1, origin);
        snprintf(p, sizeof p, "%s/transforms_train.json", d);
        CHECK(write_json(p, m, 16, 0), "write %s", p);
        snprintf(p, sizeof p, "%s/transforms_test.json", d);
        CHECK(write_json(p, m + 16 * 12, 4, 16), "write %s", p);
        CHECK(nc_scene_load_opts(d, "train", 1, &o, &s) == NC_OK, "%s", nc_last_error());
        CHECK(nc_scene_load_opts(d, "test", 1, &o, &t) == NC_OK, "%s", nc_last_error());
        if (s.cams && t.cams) {
            if (tr)
                CHECK(s.kind == NC_KIND_OBJECT && t.kind == NC_KIND_OBJECT && s.near == 2 && s.far == 6 &&
                          s.box_min[0] == -1.5f && s.box_size == 3 && s.n_views == 16 && t.n_views == 4,
                      "Blender files, transparent: object, near 2 far 6, [-1.5, 1.5]^3 (%s)", s.kind_why);
            else
                CHECK(s.kind == NC_KIND_UNBOUNDED && t.kind == NC_KIND_UNBOUNDED && fabs(radius(&t, 0) - 1) < 1e-5,
                      "Blender files, opaque: unbounded, the test split in the training split's frame (radius %g; %s)",
                      radius(&t, 0), s.kind_why);
        }
        nc_scene_free(&s);
        nc_scene_free(&t);
    }

    /* 3. the scenes in data/: each kind, and each loader on the same capture */
    struct {
        const char *sub;
        nc_scene_kind want;
    } real[] = {{"objects", NC_KIND_OBJECT}, {"forward", NC_KIND_FORWARD}, {"garden", NC_KIND_UNBOUNDED}};
    for (int i = 0; i < 3; i++) {
        snprintf(d, sizeof d, "%s/%s", data, real[i].sub);
        CHECK(nc_scene_load_opts(d, "train", 1, &o, &s) == NC_OK, "%s", nc_last_error());
        CHECK(s.kind == real[i].want, "data/%s: %s (%s)", real[i].sub, nc_scene_kind_name(s.kind), s.kind_why);
        nc_scene_free(&s);
        if (i == 0)
            continue;
        /* transforms.json alone (the directory without poses_bounds.npy) */
        char cmd[24000], td[2300], ad[4096];
        if (!realpath(d, ad)) /* the link must hold wherever the test runs */
            snprintf(ad, sizeof ad, "%s", d);
        snprintf(td, sizeof td, "%s/kind_%s_json", dir, real[i].sub);
        snprintf(cmd, sizeof cmd, "rm -rf '%s' && mkdir -p '%s' && cp '%s/transforms.json' '%s/' && ln -s '%s/images' '%s/images'",
                 td, td, ad, td, ad, td);
        run(cmd);
        CHECK(nc_scene_load_opts(td, "train", 1, &o, &s) == NC_OK, "%s", nc_last_error());
        CHECK(s.kind == real[i].want, "data/%s/transforms.json: %s (%s)", real[i].sub, nc_scene_kind_name(s.kind),
              s.kind_why);
        nc_scene_free(&s);
        snprintf(cmd, sizeof cmd, "rm -rf '%s'", td);
        run(cmd);
    }
    return th_finish("test_scene_kind");
}
