/* Image I/O through the OpenImageIO shim: a round trip, and bad files that
 * must give one line naming the file. */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "harness.h"
#include "nerfcl/image.h"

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
    unlink(png);
    unlink(bad);
    return th_finish("test_io");
}
