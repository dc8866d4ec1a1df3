/* Double-precision camera geometry shared by the layers (the scene's
 * normalisation, the camera refinement's dolly). */
#include <string.h>

#include "vec3.h"

/* The point nearest every optical axis (least squares); the centroid of the
 * cameras when the axes are (near) parallel.  Returns 1 for the axes' point. */
int nc_axes_focus(const double *c2w, int n, double x[3])
{
    double A[3][3] = {{0}}, b[3] = {0}, c[3] = {0};
    for (int i = 0; i < n; i++) {
        double o[3], d[3];
        const double *m = c2w + 12 * (size_t)i;
        o[0] = m[3], o[1] = m[7], o[2] = m[11];     /* the centre */
        d[0] = -m[2], d[1] = -m[6], d[2] = -m[10]; /* the viewing direction (-back) */
        nc_normalize3(d);
        for (int r = 0; r < 3; r++) {
            c[r] += o[r] / n;
            for (int k = 0; k < 3; k++) {
                double P = (r == k) - d[r] * d[k];
                A[r][k] += P;
                b[r] += P * o[k];
            }
        }
    }
    memcpy(x, c, sizeof c);
    /* Cramer's rule, refused when A is near singular */
    double det = A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1]) - A[0][1] * (A[1][0] * A[2][2] - A[1][2] * A[2][0]) +
                 A[0][2] * (A[1][0] * A[2][1] - A[1][1] * A[2][0]);
    double tr = A[0][0] + A[1][1] + A[2][2];
    if (n < 2 || !(fabs(det) > 1e-6 * tr * tr * tr))
        return 0;
    for (int k = 0; k < 3; k++) {
        double M[3][3];
        memcpy(M, A, sizeof M);
        for (int r = 0; r < 3; r++)
            M[r][k] = b[r];
        x[k] = (M[0][0] * (M[1][1] * M[2][2] - M[1][2] * M[2][1]) - M[0][1] * (M[1][0] * M[2][2] - M[1][2] * M[2][0]) +
                M[0][2] * (M[1][0] * M[2][1] - M[1][1] * M[2][0])) / det;
    }
    return 1;
}
