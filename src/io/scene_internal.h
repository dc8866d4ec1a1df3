/* Shared by the scene loaders (scene.c, llff.c). */
#ifndef NERFCL_SCENE_INTERNAL_H
#define NERFCL_SCENE_INTERNAL_H

#include "nerfcl/scene.h"

/* Read image ip into view i of n (gray -> RGB, gray+alpha -> RGBA, area
 * downscale); *W and *H (-1: any) must match its size, and receive it. */
nc_status nc_scene_put_image(nc_scene *s, int i, int n, const char *ip, int *W, int *H, int downscale);
#define put_image nc_scene_put_image

/* One posed image of an LLFF or COLMAP scene, in the source's units. */
typedef struct {
    double c2w[3][4];      /* camera-to-world, OpenGL axes [right, up, back | centre] */
    double bounds[2];      /* near and far depth of the image's content */
    double fx, fy, cx, cy; /* pinhole intrinsics at iw x ih (pixel centres at +0.5) */
    int iw, ih;
    int distorted;         /* 1: dist holds k1 k2 p1 p2 k3 k4 k5 k6 (backend.h, 3) */
    double dist[8];
    char path[4608];
} nc_pose_in;

/* The LLFF normalisation (scale 1 / (bd_factor x smallest bound), recentre
 * on the average pose), every holdout-th image as the test split, images
 * read with an area downscale, intrinsics scaled to the loaded size, near
 * 0.9 x smallest bound, far the largest, box and forward-facing test.
 * src names the pose file in errors; bounds_from goes to the log. */
nc_status nc_scene_from_poses(const nc_pose_in *p, int n, const char *src, const char *bounds_from, const char *split,
                              int area, const nc_llff_options *o, nc_scene *s);

/* What nc_scene_finish needs besides the loaded views (names, images,
 * intrinsics in cams[0..3] and any distortion already in s). */
typedef struct {
    const double *ref;  /* n_ref camera-to-world 3x4 (12 doubles, source frame): all the
                           capture's cameras, which decide the kind and normalisation */
    int n_ref;
    const double *bounds; /* n_ref x (near, far) in source units, or NULL (none known) */
    double near_factor;   /* near = near_factor x smallest bound (0.9 for depth percentiles) */
    int depth_bounds;     /* bounds are LLFF/COLMAP depth percentiles: forward and object
                             scenes get the LLFF normalisation */
    const char *bounds_from;
    const double *view; /* s->n_views camera-to-world 3x4 of the loaded views (source frame) */
    int blender;        /* Blender split files: object scenes keep their frame, [-1.5, 1.5]^3, 2..6 */
    const char *src;    /* the file, for errors */
} nc_scene_frames;
/* Kind (o->kind or nc_scene_classify), normalisation, cameras, near/far and
 * box of the loaded views (include/nerfcl/scene.h says what each kind gets). */
nc_status nc_scene_finish(nc_scene *s, const nc_scene_frames *f, const nc_llff_options *o);


/* A whole file (at most max bytes), malloc'd with a NUL after it. */
unsigned char *nc_read_file(const char *path, size_t max, size_t *size, nc_status *st);

#endif
