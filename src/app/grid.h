/* Grids sized by the scene: what one pixel of the training views covers
 * at the scene, and the hash grid, its table and the occupancy grid chosen
 * from it ("model only what a scene requires"). */
#ifndef NC_APP_GRID_H
#define NC_APP_GRID_H
#include <stddef.h>

#include "nerfcl/nerf.h"
#include "nerfcl/scene.h"

/* The width of a pixel of camera cams[0]'s focal length at the distance
 * `dist` from the nearest camera to the cube lo + [0, size]^3's inscribed
 * ball (the nearest the content can be; not below a twentieth of the
 * size).  *dist receives that distance. */
double nc_pixel_footprint(const float *cams, int n_views, const float lo[3], float size, double *dist);

/* the cameras' median distance from the origin (not below 0.05) */
double nc_median_camera_distance(const float *cams, int n_views);

/* For a hash model, where the config leaves them open (hash_max_res 0,
 * hash_log2_size 0, occ_res -1): the finest level at two cells per pixel
 * footprint (over the scene box; over contracted space from the cameras'
 * median distance to the centre; the NDC cube at two cells per image
 * pixel), the table 2^ceil(log2(res^2 / 2)) slots (a surface crosses about
 * res^2 cells of the finest level), 2^14..2^19, the occupancy grid at an
 * eighth of the finest resolution (16..128).  why: one line, or "" when
 * nothing was open. */
void nc_size_grids(nc_nerf_config *c, const nc_scene *s, char *why, size_t why_len);
#endif
