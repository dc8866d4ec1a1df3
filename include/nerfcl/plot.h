/* Line plots as PNG without a plotting library: axes, grid, tick labels in a
 * built-in 3x5 font, one colour per series (the training curve of a run). */
#ifndef NERFCL_PLOT_H
#define NERFCL_PLOT_H

#include "nerfcl/status.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    const double *x, *y; /* n points; non-finite ones are skipped (a gap) */
    int n;
    float rgb[3];
    int dots;            /* 1: markers only, 0: a polyline */
    const char *label;   /* legend entry (upper-case letters, digits, " .-()/") */
} nc_plot_series;

typedef struct {
    int w, h;            /* pixels, at least 160 x 120 */
    const char *xlabel, *ylabel;
} nc_plot_params;

/* Write the plot to path (through a temp file and a rename). */
nc_status nc_plot_png(const char *path, const nc_plot_params *p, const nc_plot_series *s, int n_series);

#ifdef __cplusplus
}
#endif
#endif
