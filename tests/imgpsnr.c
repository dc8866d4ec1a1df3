/* imgpsnr A B: the PSNR of image A's RGB against image B's (same size; an
 * alpha channel ignored), printed in dB.  Exit 0, or 2 on a read error or
 * a size mismatch. */
#include <math.h>
#include <stdio.h>

#include "nerfcl/image.h"

int main(int argc, char **argv)
{
    if (argc != 3) {
        fprintf(stderr, "usage: imgpsnr A B\n");
        return 2;
    }
    nc_image a, b;
    if (nc_image_read(argv[1], &a) != NC_OK || nc_image_read(argv[2], &b) != NC_OK) {
        fprintf(stderr, "imgpsnr: %s\n", nc_last_error());
        return 2;
    }
    if (a.w != b.w || a.h != b.h || a.c < 3 || b.c < 3) {
        fprintf(stderr, "imgpsnr: %s is %dx%dx%d, %s is %dx%dx%d\n", argv[1], a.w, a.h, a.c, argv[2], b.w, b.h, b.c);
        return 2;
    }
    double se = 0;
    for (size_t p = 0; p < (size_t)a.w * a.h; p++)
        for (int c = 0; c < 3; c++) {
            double d = (double)a.data[p * a.c + c] - b.data[p * b.c + c];
            se += d * d;
        }
    double mse = se / (3.0 * a.w * a.h);
    printf("%.3f\n", mse > 0 ? -10 * log10(mse) : 99.0);
    return 0;
}
