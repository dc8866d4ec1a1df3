/* FNV-1a, 64 bits: the fingerprints ranks compare (build, scene, settings,
 * model).  Not cryptographic: it tells honest mistakes apart. */
#ifndef NERFCL_FNV_H
#define NERFCL_FNV_H
#include <stddef.h>
#include <stdint.h>

#define NC_FNV_INIT 1469598103934665603ull
static inline uint64_t nc_fnv1a(uint64_t h, const void *p, size_t bytes)
{
    const unsigned char *c = (const unsigned char *)p;
    for (size_t i = 0; i < bytes; i++)
        h = (h ^ c[i]) * 1099511628211ull;
    return h;
}
#endif
