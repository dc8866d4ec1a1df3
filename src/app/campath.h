/* Camera paths to render along: a generated orbit or spiral, or one camera
 * from a file (the viewer's).  Each replaces the scene's views (intrinsics
 * of its first view) with views named PATH_NNNN.png. */
#ifndef NC_APP_CAMPATH_H
#define NC_APP_CAMPATH_H
#include "nerfcl/scene.h"

/* an orbit around the origin at the views' mean radius and elevation, up +z */
nc_status nc_campath_orbit(nc_scene *s, int frames);
/* the LLFF spiral around the mean camera, for forward-facing captures */
nc_status nc_campath_spiral(nc_scene *s, int frames, float near, float far);
/* one view from FILE.json: {"c2w": [3x4 row-major], "fx", "fy", "w", "h"} */
nc_status nc_campath_camera_file(nc_scene *s, const char *path);
#endif
