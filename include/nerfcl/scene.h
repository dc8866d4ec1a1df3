/* Scenes in the Blender / NeRF-synthetic format: transforms_{split}.json (or
 * a single transforms.json) with camera_angle_x or fl_x/fl_y/cx/cy/w/h,
 * frames with file_path (extension optional) and a camera-to-world
 * transform_matrix (OpenGL convention).  Images through OpenImageIO. */
#ifndef NERFCL_SCENE_H
#define NERFCL_SCENE_H

#include <stddef.h>

#include "nerfcl/status.h"

#ifdef __cplusplus
extern "C" {
#endif

/* What kind of capture a scene is, read from its cameras and images
 * (nc_scene_classify) or forced (--scene-kind); it picks the normalisation
 * and, in nerfcl train, the model: */
typedef enum {
    NC_KIND_AUTO = 0,  /* decide from the data */
    NC_KIND_OBJECT,    /* an object on a transparent background: a box around it */
    NC_KIND_FORWARD,   /* forward-facing photos: NDC rays */
    NC_KIND_UNBOUNDED  /* cameras around the scene, opaque images: contraction, far = inf */
} nc_scene_kind;
const char *nc_scene_kind_name(nc_scene_kind k);
/* "object", "forward", "unbounded" or "auto"; -1 for anything else */
int nc_scene_kind_from_name(const char *name);
/* The kind of a capture from all its cameras (n camera-to-world 3x4,
 * OpenGL axes, row-major, 12 doubles each) and the fraction of its pixels
 * with alpha < 0.5 (0 for opaque images):
 *  - object when at least 1% of the pixels are transparent;
 *  - forward when every camera looks within 45 degrees of the cameras'
 *    mean viewing direction (one camera included);
 *  - unbounded otherwise (opaque, looking from around the scene).
 * why receives the measured reason in one line. */
nc_scene_kind nc_scene_classify(const double *c2w, int n, double transparent, char *why, size_t why_len);

typedef struct {
    int n_views, w, h, channels; /* channels 3 or 4 (alpha kept: composited per ray) */
    float *cams;                 /* [n_views][NC_CAM_FLOATS] */
    float *images;               /* [n_views][h][w][channels] in [0,1] */
    char **names;                /* file path of each view */
    float near, far;             /* from the file's "near"/"far", the Blender format
                                    (2, 6) for transforms_{split}.json, else the cameras */
    char bounds_from[64];        /* which of those, for the log */
    float box_min[3], box_size;  /* the scene's cube: [-1.5, 1.5]^3 for the Blender split
                                    files, else half-size near around the cameras' focus */
    char box_from[64];
    char note[512];              /* a line for the log from the loader (e.g. which COLMAP model), or "" */
    double norm_center[3], norm_scale; /* LLFF/COLMAP: world = (source - centre) x scale, then
                                          rotated to the average pose; scale 0: none */
    char norm_desc[200];         /* how the cameras were normalised, for the log ("" none) */
    nc_scene_kind kind;          /* never AUTO once loaded */
    int posed_by_sfm;            /* the poses came from structure from motion (poses_bounds.npy, a
                                    COLMAP model), not from a renderer's exact cameras */
    char kind_why[256];          /* the measured reason (or "forced") */
    double transparent;          /* fraction of the loaded pixels with alpha < 0.5 */
} nc_scene;

/* Bounds from camera positions alone: around the point nearest to all
 * optical axes (center), near = half the nearest camera's distance, far =
 * 1.5x the farthest's (2 and 6 on the Blender scenes). */
void nc_scene_bounds_from_cameras(const float *cams, int n, float *near, float *far, float center[3]);

/* Load split ("train", "val", "test") of the scene in dir; downscale >= 1
 * averages downscale x downscale pixel blocks (area filter).  Errors name
 * the file and the problem.  The kind is decided from the data. */
nc_status nc_scene_load(const char *dir, const char *split, int downscale, nc_scene *out);
/* The same with the hold-out of LLFF and COLMAP scenes (every holdout-th
 * image is the test/val split; 0: none, all in every split; default 8).
 * Scenes: transforms_{split}.json, else poses_bounds.npy (LLFF), else
 * transforms.json, else sparse/ (COLMAP, see colmap.h). */
nc_status nc_scene_load_ex(const char *dir, const char *split, int downscale, int holdout, nc_scene *out);
void nc_scene_free(nc_scene *s);

/* Options of every loader.  The kind (auto: nc_scene_classify on all the
 * capture's cameras) picks the normalisation:
 *  - forward (and object scenes of LLFF/COLMAP/transforms.json): the LLFF
 *    reference loader's bd_factor rescale (1 / (bd_factor x smallest depth
 *    bound)) and recentring on the average pose; near = 0.9 x the smallest
 *    bound, far the largest; object scenes of the Blender split files keep
 *    their frame, the box [-1.5, 1.5]^3 and near/far 2 and 6;
 *  - unbounded: centred on the point nearest all optical axes, rotated so
 *    the cameras' mean up is +z, scaled so the farthest camera is at
 *    radius 1 (inside contraction's inner ball); near = 0.9 x the smallest
 *    depth bound after the scale (0.05 without bounds), far = inf, the box
 *    [-2, 2]^3 (contracted space).
 * recenter 0 / bd_factor 0 leave out the rotation-and-centring / the scale.
 * Every holdout-th image (0: none) of a capture without split files is
 * the test/val split, the rest train. */
typedef struct {
    int holdout;        /* 8 as the peers */
    int recenter;       /* 1 */
    double bd_factor;   /* 0.75; 0: no rescale */
    nc_scene_kind kind; /* NC_KIND_AUTO */
} nc_llff_options;
/* nc_scene_load_ex with every option */
nc_status nc_scene_load_opts(const char *dir, const char *split, int downscale, const nc_llff_options *o,
                             nc_scene *out);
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
