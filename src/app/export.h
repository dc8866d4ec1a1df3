/* Geometry out of a trained scene: a mesh by surface extraction from the
 * density on a grid, or a point cloud where the training views' depth lands. */
#ifndef NC_APP_EXPORT_H
#define NC_APP_EXPORT_H
#include <stddef.h>

#include "nerfcl/mesh.h"
#include "nerfcl/nerf.h"

typedef struct {
    int res;         /* grid cells along the region's side (0: from the cameras' pixel footprint) */
    float threshold; /* density of the surface (0: the median density where training pixels' depth lands) */
    int colors;      /* vertex colours: what a ray arriving along the normal sees */
} nc_export_opts;

/* The grid over what the model holds: the scene box (objects), the inner
 * region [-1, 1]^3 of a contracted scene, the NDC cube (vertices mapped
 * back to the world).  why (if not NULL) receives the choices made and
 * their reasons, one line. */
nc_status nc_export_mesh(nc_nerf *n, const float *cams, int n_views, int w, int h, const nc_export_opts *o,
                         nc_mesh *out, char *why, size_t why_len);

/* Every `stride`-th pixel in x and in y of each view (those pixels alone
 * rendered) whose opacity reaches min_acc: the point where its depth lands
 * (world), its rendered colour. */
nc_status nc_export_points(nc_nerf *n, const float *cams, int n_views, int w, int h, int stride, float min_acc,
                           nc_mesh *out);
#endif
