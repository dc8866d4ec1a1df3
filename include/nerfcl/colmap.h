/* COLMAP sparse models (cameras, images, points3D as .bin or .txt, the
 * layouts of COLMAP's read_write_model.py) and COLMAP scenes: a directory
 * with images/ and sparse/ (the model directly, as image_undistorter
 * writes it, or sparse/0, sparse/1, ... as the mapper does; the model with
 * the most registered images is taken). */
#ifndef NERFCL_COLMAP_H
#define NERFCL_COLMAP_H

#include <stddef.h>
#include <stdint.h>

#include "nerfcl/scene.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef enum {
    NC_CM_SIMPLE_PINHOLE = 0, /* f cx cy */
    NC_CM_PINHOLE = 1,        /* fx fy cx cy */
    NC_CM_SIMPLE_RADIAL = 2,  /* f cx cy k */
    NC_CM_RADIAL = 3,         /* f cx cy k1 k2 */
    NC_CM_OPENCV = 4,         /* fx fy cx cy k1 k2 p1 p2 */
    NC_CM_OPENCV_FISHEYE = 5, /* fx fy cx cy k1 k2 k3 k4 */
    NC_CM_FULL_OPENCV = 6,    /* fx fy cx cy k1 k2 p1 p2 k3 k4 k5 k6 */
    NC_CM_FOV = 7,
    NC_CM_SIMPLE_RADIAL_FISHEYE = 8,
    NC_CM_RADIAL_FISHEYE = 9,
    NC_CM_THIN_PRISM_FISHEYE = 10,
    NC_CM_COUNT = 11
} nc_camera_model;

const char *nc_camera_model_name(int model);
int nc_camera_model_params(int model);       /* parameter count, 0 if unknown */
int nc_camera_model_from_name(const char *n); /* -1 if unknown */

typedef struct {
    int id, model, w, h;
    double p[12];
} nc_colmap_camera;

typedef struct {
    int id, cam; /* cam: index into cameras */
    double q[4], t[3]; /* world-to-camera: qw qx qy qz (normalised), t */
    char name[512];
    int n_obs, n_weak; /* depths of the 3-d points it sees: of points seen by 3+ images, by 2 */
    double *depth, *weak_depth; /* camera-space z */
} nc_colmap_image;

typedef struct {
    int n_cameras, n_images;
    long n_points;
    nc_colmap_camera *cameras;
    nc_colmap_image *images; /* in file order */
    double *xyz;             /* [n_points][3] */
    double mean_error;       /* mean of the points' reprojection errors (px), as COLMAP reports it */
    long n_error;
    double mean_track;       /* mean track length (images per point) */
    char dir[2048];
    int binary;
} nc_colmap_model;

/* Read the model in dir: cameras/images/points3D .bin if cameras.bin is
 * there, else .txt.  Every size is checked against the file, ids against
 * each other; errors name the file and the record. */
nc_status nc_colmap_read(const char *dir, nc_colmap_model *m);
void nc_colmap_free(nc_colmap_model *m);

/* A camera's pinhole intrinsics (fx fy cx cy) and its distortion as the
 * rays op's rational model (backend.h, 3: k1 k2 p1 p2 k3 k4 k5 k6; zero for
 * the pinhole models); 0 for the fisheye models, which have no such form. */
int nc_colmap_intrinsics(const nc_colmap_camera *k, double f[4], double dist[8]);

/* World-to-camera quaternion and translation -> OpenGL camera-to-world
 * [right, up, back | centre] (COLMAP's camera looks down +Z with +Y down). */
void nc_colmap_c2w(const double q[4], const double t[3], double c2w[3][4]);

/* The model directory of a COLMAP scene: dir/sparse if it holds a model,
 * else the dir/sparse/<k> with the most registered images (ties: the
 * lowest k); note receives a line saying which and why. */
nc_status nc_colmap_find(const char *dir, char *model_dir, size_t len, char *note, size_t note_len);

/* A COLMAP scene (images from dir/images) through the LLFF normalisation:
 * images sorted by name, every o->holdout-th held out, per-image bounds =
 * the 0.1 and 99.9 percentiles of its points' depths (points seen by 3 or
 * more images; the two-view ones only where there are no others), scale 1 /
 * (bd_factor x smallest), recentred on the average pose.  SIMPLE_RADIAL,
 * RADIAL, OPENCV and FULL_OPENCV keep their distortion (the rays op traces
 * through it); fisheye models are refused with a pointer to the undistorter. */
nc_status nc_scene_load_colmap(const char *dir, const char *split, int downscale, const nc_llff_options *o,
                               nc_scene *out);

#ifdef __cplusplus
}
#endif
#endif
