/* Image quality metrics for evaluation (host side, double precision). */
#ifndef NERFCL_METRICS_H
#define NERFCL_METRICS_H

#ifdef __cplusplus
extern "C" {
#endif

/* PSNR of a against b (same size, values in [0,1]). */
double nc_psnr(const float *a, const float *b, int w, int h, int c);
/* SSIM as in Wang et al. 2004 and the NeRF papers' evaluation: 11x11
 * Gaussian window (sigma 1.5) over the valid region, C1 = 0.01^2,
 * C2 = 0.03^2, each channel separately, then the mean. */
double nc_ssim(const float *a, const float *b, int w, int h, int c);

#ifdef __cplusplus
}
#endif
#endif
