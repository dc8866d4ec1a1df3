/* imgcmp A B X0: columns [X0, X0 + width of B) of image A must equal image B
 * pixel for pixel (same height and channels).  Exit 0 if equal, 1 if not
 * (with the first differing pixel), 2 on a read error. */
#include <stdio.h>
#include <stdlib.h>

#include "nerfcl/image.h"

int main(int argc, char **argv)
{
    if (argc != 4) {
        fprintf(stderr, "usage: imgcmp A B X0\n");
        return 2;
    }
    nc_image a, b;
    if (nc_image_read(argv[1], &a) != NC_OK || nc_image_read(argv[2], &b) != NC_OK) {
        fprintf(stderr, "imgcmp: %s\n", nc_last_error());
        return 2;
    }
    int x0 = atoi(argv[3]);
    if (a.h != b.h || a.c != b.c || x0 < 0 || x0 + b.w > a.w) {
        fprintf(stderr, "imgcmp: %s is %dx%dx%d, %s is %dx%dx%d, offset %d\n", argv[1], a.w, a.h, a.c, argv[2], b.w,
                b.h, b.c, x0);
        return 1;
    }
    for (int y = 0; y < b.h; y++)
        for (int x = 0; x < b.w; x++)
            for (int c = 0; c < b.c; c++) {
                float u = a.data[((size_t)y * a.w + x0 + x) * a.c + c], v = b.data[((size_t)y * b.w + x) * b.c + c];
                if (u != v) {
                    fprintf(stderr, "imgcmp: pixel (%d, %d) channel %d: %g vs %g\n", x, y, c, u, v);
                    return 1;
                }
            }
    nc_image_free(&a);
    nc_image_free(&b);
    return 0;
}
