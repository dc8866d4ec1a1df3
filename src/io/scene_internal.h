/* Shared by the scene loaders (scene.c, llff.c). */
#ifndef NERFCL_SCENE_INTERNAL_H
#define NERFCL_SCENE_INTERNAL_H

#include "nerfcl/scene.h"

/* Read image ip into view i of n (gray -> RGB, gray+alpha -> RGBA, area
 * downscale); *W and *H (-1: any) must match its size, and receive it. */
nc_status nc_scene_put_image(nc_scene *s, int i, int n, const char *ip, int *W, int *H, int downscale);
#define put_image nc_scene_put_image

#endif
