/* Scenes in the Blender / NeRF-synthetic format: transforms_{split}.json (or
 * a single transforms.json) with camera_angle_x or fl_x/fl_y/cx/cy/w/h,
 * frames with file_path (extension optional) and a camera-to-world
 * transform_matrix (OpenGL convention).  Images through OpenImageIO. */
#ifndef NERFCL_SCENE_H
#define NERFCL_SCENE_H

#include "nerfcl/status.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    int n_views, w, h, channels; /* channels 3 or 4 (alpha kept: composited per ray) */
    float *cams;                 /* [n_views][NC_CAM_FLOATS] */
    float *images;               /* [n_views][h][w][channels] in [0,1] */
    char **names;                /* file path of each view */
    float near, far;             /* from the file's "near"/"far", the Blender format
                                    (2, 6) for transforms_{split}.json, else the cameras */
    char bounds_from[32];        /* which of those, for the log */
    float box_min[3], box_size;  /* the scene's cube: [-1.5, 1.5]^3 for the Blender split
                                    files, else half-size near around the cameras' focus */
    char box_from[32];
    char note[512];              /* a line for the log from the loader (e.g. which COLMAP model), or "" */
    double norm_center[3], norm_scale; /* LLFF/COLMAP: world = (source - centre) x scale, then
                                          rotated to the average pose; scale 0: none */
    int forward_facing;          /* LLFF scenes whose cameras all face within 45 degrees of
                                    their mean: NDC suits them (train --ndc auto) */
} nc_scene;

/* Bounds from camera positions alone: around the point nearest to all
 * optical axes (center), near = half the nearest camera's distance, far =
 * 1.5x the farthest's (2 and 6 on the Blender scenes). */
void nc_scene_bounds_from_cameras(const float *cams, int n, float *near, float *far, float center[3]);

/* Load split ("train", "val", "test") of the scene in dir; downscale >= 1
 * averages downscale x downscale pixel blocks (area filter).  Errors name
 * the file and the problem. */
nc_status nc_scene_load(const char *dir, const char *split, int downscale, nc_scene *out);
/* The same with the hold-out of LLFF and COLMAP scenes (every holdout-th
 * image is the test/val split; 0: none, all in every split; default 8).
 * Scenes: transforms_{split}.json, else poses_bounds.npy (LLFF), else
 * transforms.json, else sparse/ (COLMAP, see colmap.h). */
nc_status nc_scene_load_ex(const char *dir, const char *split, int downscale, int holdout, nc_scene *out);
void nc_scene_free(nc_scene *s);

/* LLFF scenes (nc_scene_load takes them when a directory has
 * poses_bounds.npy and no transforms*.json): the reference loader's axis
 * change, bd_factor rescale and recentring; every holdout-th image (0:
 * none) is the test/val split, the rest train.  near = 0.9 x the smallest
 * bound, far = the largest (after the rescale). */
typedef struct {
    int holdout;      /* 8 as the peers */
    int recenter;     /* 1 */
    double bd_factor; /* 0.75; 0: no rescale */
} nc_llff_options;
void nc_llff_defaults(nc_llff_options *o);
nc_status nc_scene_load_llff(const char *dir, const char *split, int downscale, const nc_llff_options *o,
                             nc_scene *out);
/* The image files (.png .jpg .jpeg .tif .tiff) in dir, sorted by name,
 * malloc'd (free each and the array); NULL and 0 if dir cannot be read. */
char **nc_list_images(const char *dir, int *count);
/* A 2-d little-endian float64/float32 C-order .npy (sizes checked against the file). */
nc_status nc_npy_read(const char *path, int *rows, int *cols, double **data);

#ifdef __cplusplus
}
#endif
#endif
