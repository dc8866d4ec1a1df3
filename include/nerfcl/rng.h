/* Counter-based random numbers: Philox4x32-10 keyed by the run seed, with the
 * counter (ray, sample, purpose, step).  The same function is written in
 * kernels/common.cl; tests check the two agree bit for bit. */
#ifndef NERFCL_RNG_H
#define NERFCL_RNG_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Purposes keep independent streams apart for the same (ray, sample). */
enum {
    NC_RNG_STRATIFIED = 1, /* jitter of stratified samples along a ray */
    NC_RNG_RESAMPLE = 2,   /* u of inverse-CDF resampling */
    NC_RNG_PIXEL = 3,      /* which pixel a training ray takes */
    NC_RNG_INIT = 4,       /* weight initialisation */
    NC_RNG_BKGD = 5,       /* random background colour per ray */
    NC_RNG_MARCH = 6,      /* offset of a marched ray's first step */
    NC_RNG_OCC = 7,        /* jitter of occupancy-grid probe points */
    NC_RNG_PERTURB = 8,    /* camera perturbation of the controlled refinement test */
    NC_RNG_MESH = 9,       /* points sampled on a mesh (nc_mesh_compare) */
    NC_RNG_TEST = 100      /* test inputs */
};

typedef struct {
    uint32_t v[4];
} nc_philox_out;

static inline nc_philox_out nc_philox4x32_10(uint32_t c0, uint32_t c1, uint32_t c2, uint32_t c3,
                                             uint32_t k0, uint32_t k1)
{
    const uint32_t M0 = 0xD2511F53u, M1 = 0xCD9E8D57u;
    const uint32_t W0 = 0x9E3779B9u, W1 = 0xBB67AE85u;
    for (int r = 0; r < 10; r++) {
        uint64_t p0 = (uint64_t)M0 * c0;
        uint64_t p1 = (uint64_t)M1 * c2;
        uint32_t hi0 = (uint32_t)(p0 >> 32), lo0 = (uint32_t)p0;
        uint32_t hi1 = (uint32_t)(p1 >> 32), lo1 = (uint32_t)p1;
        uint32_t n0 = hi1 ^ c1 ^ k0;
        uint32_t n1 = lo1;
        uint32_t n2 = hi0 ^ c3 ^ k1;
        uint32_t n3 = lo0;
        c0 = n0; c1 = n1; c2 = n2; c3 = n3;
        k0 += W0; k1 += W1;
    }
    nc_philox_out o = {{c0, c1, c2, c3}};
    return o;
}

/* Uniform float in [0, 1): the top 24 bits of the first output word. */
static inline float nc_rng_uniform(uint64_t seed, uint32_t ray, uint32_t sample, uint32_t purpose,
                                   uint32_t step)
{
    nc_philox_out o = nc_philox4x32_10(ray, sample, purpose, step, (uint32_t)seed,
                                       (uint32_t)(seed >> 32));
    return (float)(o.v[0] >> 8) * (1.0f / 16777216.0f);
}

static inline uint32_t nc_rng_u32(uint64_t seed, uint32_t ray, uint32_t sample, uint32_t purpose,
                                  uint32_t step)
{
    return nc_philox4x32_10(ray, sample, purpose, step, (uint32_t)seed, (uint32_t)(seed >> 32)).v[0];
}

#ifdef __cplusplus
}
#endif
#endif
