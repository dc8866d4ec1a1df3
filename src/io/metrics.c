/* PSNR and SSIM; see include/nerfcl/metrics.h. */
#include "nerfcl/metrics.h"

#include <math.h>
#include <stdlib.h>

double nc_psnr(const float *a, const float *b, int w, int h, int c)
{
    double e = 0;
    size_t n = (size_t)w * h * c;
    for (size_t i = 0; i < n; i++)
        e += ((double)a[i] - b[i]) * ((double)a[i] - b[i]);
    return -10.0 * log10(e / (double)n);
}

double nc_ssim(const float *a, const float *b, int w, int h, int c)
{
    enum { K = 11 };
    double g[K], gs = 0;
    for (int i = 0; i < K; i++) {
        double d = i - K / 2;
        g[i] = exp(-d * d / (2 * 1.5 * 1.5));
        gs += g[i];
    }
    for (int i = 0; i < K; i++)
        g[i] /= gs;
    if (w < K || h < K)
        return NAN;
    const double C1 = 0.01 * 0.01, C2 = 0.03 * 0.03;
    double total = 0;
    long count = 0;
    for (int ch = 0; ch < c; ch++)
        for (int y = 0; y + K <= h; y++)
            for (int x = 0; x + K <= w; x++) {
                double ma = 0, mb = 0, saa = 0, sbb = 0, sab = 0;
                for (int j = 0; j < K; j++)
                    for (int i = 0; i < K; i++) {
                        double wt = g[j] * g[i];
                        double va = a[((size_t)(y + j) * w + x + i) * c + ch];
                        double vb = b[((size_t)(y + j) * w + x + i) * c + ch];
                        ma += wt * va;
                        mb += wt * vb;
                        saa += wt * va * va;
                        sbb += wt * vb * vb;
                        sab += wt * va * vb;
                    }
                double va = saa - ma * ma, vb = sbb - mb * mb, cov = sab - ma * mb;
                total += ((2 * ma * mb + C1) * (2 * cov + C2)) / ((ma * ma + mb * mb + C1) * (va + vb + C2));
                count++;
            }
    return total / (double)count;
}
