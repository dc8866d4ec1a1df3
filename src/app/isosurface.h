/* Surface extraction from a sampled scalar field (isosurface_vdb.cpp). */
#ifndef NC_ISOSURFACE_H
#define NC_ISOSURFACE_H
#include "nerfcl/status.h"

typedef struct {
    int n_verts, n_tris;
    float *xyz; /* [n_verts][3], in grid index units (sample (x, y, z) at x, y, z) */
    int *tris;  /* [n_tris][3], counter-clockwise seen from outside (where f < iso) */
} nc_iso_mesh;

/* The surface f = iso of f [dims[2]][dims[1]][dims[0]] (x fastest), inside
 * where f > iso; `outside` is the value of the field far from everything
 * (samples equal to it are not stored). */
nc_status nc_isosurface(const float *f, const int dims[3], float iso, float outside, nc_iso_mesh *out);
#endif
