/* imgdown IN_DIR OUT_DIR N: every image of IN_DIR averaged over NxN blocks
 * into OUT_DIR (same names, PNG), a remainder row/column dropped: a smaller
 * capture, with fewer features, for the COLMAP tests. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "nerfcl/image.h"
#include "nerfcl/scene.h"

int main(int argc, char **argv)
{
    if (argc != 4 || atoi(argv[3]) < 1) {
        fprintf(stderr, "usage: imgdown IN_DIR OUT_DIR N\n");
        return 2;
    }
    int n = 0, f = atoi(argv[3]);
    char **names = nc_list_images(argv[1], &n);
    if (!names || n == 0) {
        fprintf(stderr, "imgdown: %s: no images\n", argv[1]);
        return 2;
    }
    for (int i = 0; i < n; i++) {
        char in[4096], out[4096];
        snprintf(in, sizeof in, "%s/%s", argv[1], names[i]);
        snprintf(out, sizeof out, "%s/%s", argv[2], names[i]);
        nc_image im;
        if (nc_image_read(in, &im) != NC_OK) {
            fprintf(stderr, "imgdown: %s\n", nc_last_error());
            return 2;
        }
        int w = im.w / f, h = im.h / f;
        float *d = calloc((size_t)w * h * im.c, sizeof *d);
        for (int y = 0; y < h; y++)
            for (int x = 0; x < w; x++)
                for (int c = 0; c < im.c; c++) {
                    double s = 0;
                    for (int dy = 0; dy < f; dy++)
                        for (int dx = 0; dx < f; dx++)
                            s += im.data[(((size_t)y * f + dy) * im.w + (size_t)x * f + dx) * im.c + c];
                    d[((size_t)y * w + x) * im.c + c] = (float)(s / (f * f));
                }
        if (nc_image_write(out, w, h, im.c, d) != NC_OK) {
            fprintf(stderr, "imgdown: %s\n", nc_last_error());
            return 2;
        }
        free(d);
        nc_image_free(&im);
        free(names[i]);
    }
    free(names);
    return 0;
}
