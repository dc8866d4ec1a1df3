/* Small double-precision 3-vector helpers shared by the host code (camera
 * paths, pose conversions, test cameras). */
#ifndef NERFCL_VEC3_H
#define NERFCL_VEC3_H

#include <math.h>

static inline void nc_normalize3(double v[3])
{
    double n = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    for (int k = 0; k < 3; k++)
        v[k] /= n > 0 ? n : 1;
}

static inline void nc_cross3(const double a[3], const double b[3], double o[3])
{
    o[0] = a[1] * b[2] - a[2] * b[1];
    o[1] = a[2] * b[0] - a[0] * b[2];
    o[2] = a[0] * b[1] - a[1] * b[0];
}

/* The point nearest every optical axis of n cameras (3x4 camera-to-world,
 * 12 doubles each), least squares; the cameras' centroid (returning 0) when
 * the axes are near parallel or n < 2 (geom.c). */
int nc_axes_focus(const double *c2w, int n, double x[3]);

#endif
