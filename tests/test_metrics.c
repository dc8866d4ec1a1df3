/* PSNR and SSIM against values worked by hand. */
#include <math.h>
#include <stdlib.h>

#include "harness.h"
#include "nerfcl/metrics.h"

int main(void)
{
    enum { W = 11, H = 11, C = 3, N = W * H * C };
    float a[N], b[N], r[2 * N];
    for (int i = 0; i < N; i++) {
        a[i] = 0.5f;
        b[i] = 0.25f;
    }
    /* constants: mse 0.0625 -> 12.0412 dB; one window, no variance:
     * ssim = (2 mu_a mu_b + C1) / (mu_a^2 + mu_b^2 + C1) = 0.2501 / 0.3126 */
    CHECK(fabs(nc_psnr(a, b, W, H, C) - 12.041199826559248) < 1e-9, "psnr %g", nc_psnr(a, b, W, H, C));
    CHECK(fabs(nc_ssim(a, b, W, H, C) - 0.2501 / 0.3126) < 1e-9, "ssim of constants %.12g", nc_ssim(a, b, W, H, C));
    nc_fill_uniform(r, 2 * N, 5, 0, 0.0f, 1.0f);
    CHECK(fabs(nc_ssim(r, r, W, H, C) - 1.0) < 1e-12, "ssim(x, x) = 1");
    CHECK(fabs(nc_ssim(r, r + N, W, H, C) - nc_ssim(r + N, r, W, H, C)) < 1e-12, "ssim is symmetric");
    CHECK(nc_ssim(r, r + N, W, H, C) < 0.2, "independent noise has low ssim (%g)", nc_ssim(r, r + N, W, H, C));
    /* an affine change b = 0.5 a + 0.25 of a varying image keeps structure: ssim
     * drops only through luminance and contrast */
    float *big = malloc(sizeof(float) * 40 * 30 * 3), *big2 = malloc(sizeof(float) * 40 * 30 * 3);
    nc_fill_uniform(big, 40 * 30 * 3, 6, 0, 0.0f, 1.0f);
    for (int i = 0; i < 40 * 30 * 3; i++)
        big2[i] = 0.5f * big[i] + 0.25f;
    double s = nc_ssim(big, big2, 40, 30, 3);
    CHECK(s > 0.7 && s < 1.0, "affine change: ssim %g", s);
    CHECK(isnan(nc_ssim(a, b, 10, 10, 3)), "images smaller than the window have no ssim");
    free(big);
    free(big2);
    return th_finish("test_metrics");
}
