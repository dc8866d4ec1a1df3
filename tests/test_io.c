/* Image I/O through the OpenImageIO shim: a round trip, and bad files that
 * must give one line naming the file. */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "harness.h"
#include "nerfcl/image.h"
#include "nerfcl/plot.h"
#include "nerfcl/scene.h"

int main(int argc, char **argv)
{
    const char *dir = argc > 1 ? argv[1] : ".";
    char png[1024], bad[1024];
    snprintf(png, sizeof png, "%s/io_roundtrip.png", dir);
    snprintf(bad, sizeof bad, "%s/io_bad.png", dir);
    enum { W = 13, H = 7, C = 4 };
    float px[W * H * C];
    for (int i = 0; i < W * H * C; i++)
        px[i] = (float)((i * 37) % 256) / 255.0f;
    CHECK(nc_image_write(png, W, H, C, px) == NC_OK, "%s", nc_last_error());
    nc_image img;
    CHECK(nc_image_read(png, &img) == NC_OK, "%s", nc_last_error());
    int ok = img.w == W && img.h == H && img.c == C;
    for (int i = 0; ok && i < W * H * C; i++)
        ok &= fabsf(img.data[i] - px[i]) < 0.5f / 255.0f + 1e-6f;
    CHECK(ok, "8-bit RGBA PNG round trip (%dx%dx%d)", img.w, img.h, img.c);
    nc_image_free(&img);
    CHECK(nc_image_read("/nonexistent/r_0.png", &img) != NC_OK && strstr(nc_last_error(), "/nonexistent/r_0.png"),
          "missing file names the file: %s", nc_last_error());
    FILE *f = fopen(bad, "wb");
    fputs("\x89PNG\r\n\x1a\n garbage", f);
    fclose(f);
    CHECK(nc_image_read(bad, &img) != NC_OK && strstr(nc_last_error(), bad) && !strchr(nc_last_error(), '\n'),
          "truncated PNG gives one line naming the file: %s", nc_last_error());
    /* a header claiming 16384 x 16384 RGBA (4 GiB as floats) is refused
     * from the header, before anything is allocated (the fuzzer found the
     * allocation: tests/fuzz/regress/image) */
    static const unsigned char big[] =
        "\x89\x50\x4e\x47\x0d\x0a\x1a\x0a\x00\x00\x00\x0d\x49\x48\x44\x52\x00\x00\x40\x00\x00\x00\x40\x00"
        "\x08\x06\x00\x00\x00\xa9\xc8\x10\x84\x00\x00\x00\x0c\x49\x44\x41\x54\x78\x9c\x63\x60\xa0\x3d\x00"
        "\x00\x00\x64\x00\x01\x86\x64\x3c\x35\x00\x00\x00\x00\x49\x45\x4e\x44\xae\x42\x60\x82";
    f = fopen(bad, "wb");
    fwrite(big, 1, sizeof big - 1, f);
    fclose(f);
    CHECK(nc_image_read(bad, &img) != NC_OK && strstr(nc_last_error(), bad) &&
              strstr(nc_last_error(), "16384x16384, 4 channels; at most"),
          "a 16384x16384 header is refused by its size: %s", nc_last_error());
    /* 16-bit: a gray ramp keeps 16-bit precision */
    enum { W2 = 8, H2 = 6 };
    float g[W2 * H2 * 2];
    for (int i = 0; i < W2 * H2; i++) {
        g[2 * i] = (float)(i * 1001 % 65536) / 65535.0f;
        g[2 * i + 1] = (float)(i % 5) / 4.0f;
    }
    char sdir[1024], p16[1100], js[1100];
    snprintf(sdir, sizeof sdir, "%s/io_scene", dir);
    mkdir(sdir, 0755);
    snprintf(p16, sizeof p16, "%s/g16.png", sdir);
    CHECK(nc_image_write_typed(p16, W2, H2, 1, g, NC_PIX_U16) == NC_OK, "%s", nc_last_error());
    float g1[W2 * H2];
    for (int i = 0; i < W2 * H2; i++)
        g1[i] = g[2 * i];
    CHECK(nc_image_write_typed(p16, W2, H2, 1, g1, NC_PIX_U16) == NC_OK, "%s", nc_last_error());
    CHECK(nc_image_read(p16, &img) == NC_OK, "%s", nc_last_error());
    ok = img.w == W2 && img.h == H2 && img.c == 1;
    for (int i = 0; ok && i < W2 * H2; i++)
        ok &= fabsf(img.data[i] - g1[i]) < 0.5f / 65535.0f + 1e-7f;
    CHECK(ok, "16-bit gray PNG round trip within half a 16-bit step");
    nc_image_free(&img);
    /* a transforms.json scene of 16-bit gray images: RGB with the gray
     * replicated; bounds from three cameras at radius 4 facing the origin */
    snprintf(js, sizeof js, "%s/transforms.json", sdir);
    f = fopen(js, "w");
    fputs("{\"camera_angle_x\": 0.69, \"frames\": ["
          "{\"file_path\": \"g16\", \"transform_matrix\": [[1,0,0,0],[0,1,0,0],[0,0,1,4],[0,0,0,1]]},"
          "{\"file_path\": \"g16.png\", \"transform_matrix\": [[0,0,1,4],[1,0,0,0],[0,1,0,0],[0,0,0,1]]},"
          "{\"file_path\": \"./g16\", \"transform_matrix\": [[0,1,0,0],[0,0,1,4],[1,0,0,0],[0,0,0,1]]}]}",
          f);
    fclose(f);
    nc_scene sc;
    nc_llff_options obj; /* an object scene, all three views (its kind: test_scene_kind) */
    nc_llff_defaults(&obj);
    obj.holdout = 0;
    obj.kind = NC_KIND_OBJECT;
    CHECK(nc_scene_load_opts(sdir, "train", 1, &obj, &sc) == NC_OK, "%s", nc_last_error());
    if (sc.images) {
        ok = sc.channels == 3 && sc.n_views == 3 && sc.w == W2;
        for (int i = 0; ok && i < W2 * H2; i++)
            ok &= sc.images[3 * i] == g1[i] && sc.images[3 * i + 1] == g1[i] && sc.images[3 * i + 2] == g1[i];
        CHECK(ok, "gray images load as RGB, values replicated");
        CHECK(fabsf(sc.near - 2.0f) < 1e-5f && fabsf(sc.far - 6.0f) < 1e-5f && strstr(sc.bounds_from, "camera"),
              "bounds from the cameras: near %g far %g (want 2, 6) from %s", (double)sc.near, (double)sc.far,
              sc.bounds_from);
        CHECK(fabsf(sc.box_min[0] + 2) < 1e-5f && fabsf(sc.box_min[1] + 2) < 1e-5f && fabsf(sc.box_min[2] + 2) < 1e-5f &&
                  fabsf(sc.box_size - 4) < 1e-5f,
              "scene box from the cameras: [%g %g %g] + %g (want [-2 -2 -2] + 4)", (double)sc.box_min[0],
              (double)sc.box_min[1], (double)sc.box_min[2], (double)sc.box_size);
        nc_scene_free(&sc);
    }
    /* gray + alpha becomes RGBA */
    CHECK(nc_image_write_typed(p16, W2, H2, 2, g, NC_PIX_U16) == NC_OK, "%s", nc_last_error());
    CHECK(nc_scene_load_opts(sdir, "train", 2, &obj, &sc) == NC_OK, "%s", nc_last_error());
    if (sc.images) {
        double want = (g[0] + g[2] + g[2 * W2] + g[2 * W2 + 2]) / 4.0, wa = (g[1] + g[3] + g[2 * W2 + 1] + g[2 * W2 + 3]) / 4.0;
        CHECK(sc.channels == 4 && sc.w == W2 / 2 && fabs(sc.images[0] - want) < 1e-4 && fabs(sc.images[2] - want) < 1e-4 &&
                  fabs(sc.images[3] - wa) < 1e-4,
              "gray+alpha loads as RGBA, area-downscaled (%d channels, %g vs %g, alpha %g vs %g)", sc.channels,
              (double)sc.images[0], want, (double)sc.images[3], wa);
        nc_scene_free(&sc);
    }
    /* plot: the series is drawn where its points map, gaps stay empty */
    {
        double xs[4] = {0, 1, 2, 3}, ys[4] = {0, 1, NAN, 3};
        nc_plot_series ser = {xs, ys, 4, {1, 0, 0}, 1, "test"};
        nc_plot_params pp = {200, 150, "step", "psnr"};
        char pp_path[1100];
        snprintf(pp_path, sizeof pp_path, "%s/io_plot.png", dir);
        CHECK(nc_plot_png(pp_path, &pp, &ser, 1) == NC_OK, "%s", nc_last_error());
        CHECK(nc_image_read(pp_path, &img) == NC_OK && img.w == 200 && img.h == 150 && img.c == 3, "plot is 200x150 RGB");
        int red = 0;
        for (int q = 0; img.data && q < img.w * img.h; q++)
            red += img.data[3 * q] > 0.9f && img.data[3 * q + 1] < 0.1f && img.data[3 * q + 2] < 0.1f;
        /* three 5x5 markers plus the legend swatch (19x3) */
        CHECK(red == 3 * 25 + 19 * 3, "plot draws 3 markers and a legend swatch: %d red pixels", red);
        nc_image_free(&img);
        CHECK(nc_plot_png(pp_path, &(nc_plot_params){10, 10, 0, 0}, &ser, 1) != NC_OK, "tiny plot refused");
        unlink(pp_path);
    }
    /* LLFF: data/forward's poses_bounds.npy without rescale and recentring
     * gives transforms.json's cameras (both written from the true poses) */
    if (argc > 2) {
        char fdir[1024];
        snprintf(fdir, sizeof fdir, "%s/forward", argv[2]);
        nc_scene a, b;
        nc_llff_options o = {0, 0, 0.0, NC_KIND_AUTO};
        CHECK(nc_scene_load_llff(fdir, "train", 1, &o, &a) == NC_OK, "%s", nc_last_error());
        /* transforms.json alone (a directory without poses_bounds.npy) */
        char tdir[1100], cmd[8000];
        snprintf(tdir, sizeof tdir, "%s/io_fwd_json", dir);
        snprintf(cmd, sizeof cmd, "rm -rf '%s' && mkdir -p '%s' && cp '%s/transforms.json' '%s/' && ln -s '%s/images' '%s/images'",
                 tdir, tdir, fdir, tdir, fdir, tdir);
        CHECK(system(cmd) == 0, "%s", cmd);
        CHECK(nc_scene_load_opts(tdir, "train", 1, &o, &b) == NC_OK, "%s", nc_last_error());
        if (a.cams && b.cams) {
            double worst = 0;
            for (int v = 0; v < a.n_views && v < b.n_views; v++)
                for (int k = 0; k < NC_CAM_FLOATS; k++) {
                    double d = fabs(a.cams[v * NC_CAM_FLOATS + k] - b.cams[v * NC_CAM_FLOATS + k]);
                    double tol = k < 4 ? 1e-3 * fabs(b.cams[v * NC_CAM_FLOATS + k]) : 1e-4;
                    if (d > tol && d > worst)
                        worst = d;
                }
            CHECK(a.n_views == 48 && b.n_views == 48 && worst == 0,
                  "LLFF poses (axes [down right back] -> [right up back]) equal transforms.json's (%d, %d views, "
                  "worst excess %g)", a.n_views, b.n_views, worst);
        }
        nc_scene_free(&a);
        nc_scene_free(&b);
        snprintf(cmd, sizeof cmd, "rm -rf '%s'", tdir);
        CHECK(system(cmd) == 0, "%s", cmd);
        /* the reference loader's defaults: holdout 8, rescale, recentring */
        nc_llff_defaults(&o);
        CHECK(nc_scene_load_llff(fdir, "train", 2, &o, &a) == NC_OK, "%s", nc_last_error());
        CHECK(nc_scene_load_llff(fdir, "test", 2, &o, &b) == NC_OK, "%s", nc_last_error());
        if (a.cams && b.cams) {
            CHECK(a.n_views == 42 && b.n_views == 6 && a.w == 128 && a.h == 96,
                  "holdout 8: 42 train and 6 test views of 128x96 (%d, %d, %dx%d)", a.n_views, b.n_views, a.w, a.h);
            CHECK(fabsf(a.near - 0.9f / 0.75f) < 1e-5f, "bd_factor: the smallest bound becomes 1/0.75, near 0.9 of it (%g)",
                  (double)a.near);
            /* recentred: the mean centre of all 48 is the origin, the mean
             * back axis +z */
            double c[3] = {0}, z[3] = {0};
            for (int v = 0; v < 48; v++) {
                const float *m = (v % 8 ? a.cams + (size_t)(v - v / 8 - 1) * NC_CAM_FLOATS
                                        : b.cams + (size_t)(v / 8) * NC_CAM_FLOATS) + 4;
                for (int k = 0; k < 3; k++) {
                    c[k] += m[4 * k + 3] / 48;
                    z[k] += m[4 * k + 2] / 48;
                }
            }
            CHECK(fabs(c[0]) + fabs(c[1]) + fabs(c[2]) < 1e-5 && fabs(z[0]) + fabs(z[1]) < 1e-5 && z[2] > 0.99,
                  "recentred on the average pose: centre (%g %g %g), back axis (%g %g %g)", c[0], c[1], c[2], z[0], z[1], z[2]);
        }
        nc_scene_free(&a);
        nc_scene_free(&b);
        /* bad LLFF files: one line naming the file */
        char bdir[1100], bnp[1200];
        snprintf(bdir, sizeof bdir, "%s/io_llff", dir);
        mkdir(bdir, 0755);
        snprintf(bnp, sizeof bnp, "%s/poses_bounds.npy", bdir);
        const char *bads[3] = {"\x93NUMPY\x01\x00\x76\x00{'descr': '<f8', 'fortran_order': False, 'shape': (48, 17), }",
                               "not numpy at all", "\x93NUMPY\x01\x00\x40\x00{'descr': '<i4', 'fortran_order': False, 'shape': (2, 17), }"};
        for (int k = 0; k < 3; k++) {
            f = fopen(bnp, "wb");
            fputs(bads[k], f);
            fclose(f);
            CHECK(nc_scene_load(bdir, "train", 1, &a) != NC_OK && strstr(nc_last_error(), "poses_bounds.npy") &&
                      !strchr(nc_last_error(), '\n'),
                  "bad poses_bounds.npy %d: %s", k, nc_last_error());
        }
        unlink(bnp);
        rmdir(bdir);
    }
    unlink(p16);
    unlink(js);
    rmdir(sdir);
    unlink(png);
    unlink(bad);
    return th_finish("test_io");
}
