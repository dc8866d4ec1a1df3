/* The renderer the front ends share: a trained run's views of a split, an
 * orbit or spiral, or one camera, as PNGs (depth as EXR and colormapped,
 * opacity), with PSNR; an evaluation adds SSIM, RUN/eval.json and render |
 * truth | error side by side, and aligns the held-out cameras of a run that
 * refined its own; a path becomes a video with ffmpeg when it is there. */
#ifndef NC_APP_RENDER_H
#define NC_APP_RENDER_H
#include "nerfcl/scene.h"
#include "nerfcl/status.h"
#include "app.h"

typedef struct {
    const char *run;
    const char *data;   /* another copy of the run's data (NULL: the run's) */
    const char *split;  /* test, val, train; orbit, spiral (generated paths) */
    const char *camera; /* one view from this FILE.json (the viewer's camera) instead */
    const char *out;    /* NULL: RUN/<render|eval>_<split> */
    const char *device;
    int eval;           /* an evaluation (SSIM, eval.json, side by side) */
    int limit;          /* the first N views (0: all) */
    int frames;         /* of a generated path */
    int depth, opacity; /* also write these */
    int downscale;      /* 0: the training's */
    int align_steps;    /* eval: steps per held-out camera's alignment (0: off; -1: NC_ALIGN_STEPS for a run that
                           refined its cameras, else off) */
} nc_render_opts;

void nc_render_defaults(nc_render_opts *o);
/* one line said per view, one summary; every failure names the file */
nc_status nc_render_run(const nc_render_opts *o, const nc_app_out *out);
/* ground truth of view i as RGB composited on bg (out: w h 3) */
void nc_scene_gt_rgb(const nc_scene *s, int i, const float bg[3], float *out);
#endif
