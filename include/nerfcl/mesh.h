/* Triangle meshes and point clouds: PLY in and out, and the comparison of a
 * reconstruction with a true surface (Chamfer distance and F-score). */
#ifndef NERFCL_MESH_H
#define NERFCL_MESH_H
#include <stdint.h>

#include "nerfcl/status.h"

typedef struct {
    int n_verts, n_tris;
    float *xyz;         /* [n_verts][3] */
    float *normal;      /* [n_verts][3] or NULL */
    unsigned char *rgb; /* [n_verts][3] or NULL */
    int *tris;          /* [n_tris][3] (polygons read are split into fans); none: a point cloud */
} nc_mesh;

void nc_mesh_free(nc_mesh *m);

/* Reads ASCII or binary little-endian PLY: the vertex element's x, y, z
 * (any scalar type), red/green/blue if present, and the face element's
 * vertex_indices lists; other elements and properties are skipped.  Every
 * defect gives one error naming the file and what is wrong. */
nc_status nc_ply_read(const char *path, nc_mesh *m);
/* ... the same from memory (`what` names it in errors; the fuzz target) */
nc_status nc_ply_parse(const unsigned char *data, size_t len, const char *what, nc_mesh *m);
/* Binary little-endian PLY (x y z [nx ny nz] [red green blue], faces as
 * uchar count + int indices), written atomically (temp file, fsync, rename). */
nc_status nc_ply_write(const char *path, const nc_mesh *m);

/* A surface against the truth, both sampled at n points (area-weighted on
 * triangles, the vertices of a point cloud; Philox of seed), distances to
 * the nearest sample of the other: accuracy = mean distance of a's samples
 * to b, completeness = of b's to a, chamfer = their mean; precision and
 * recall the fractions within tau, fscore their harmonic mean. */
typedef struct {
    double accuracy, completeness, chamfer, precision, recall, fscore;
} nc_mesh_cmp;
nc_status nc_mesh_compare(const nc_mesh *a, const nc_mesh *b, int n, double tau, uint64_t seed, nc_mesh_cmp *out);
/* n points on m (as nc_mesh_compare samples it) into xyz [n][3] */
nc_status nc_mesh_sample(const nc_mesh *m, int n, uint64_t seed, float *xyz);
#endif
