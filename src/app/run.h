/* A training run's directory (RUN/config.json, RUN/ckpt.safetensors) as
 * calls the front ends share: checkpoints in and out, the scene's bounds
 * applied to the config (the box said to o), and a finished run opened for rendering or export. */
#ifndef NC_APP_RUN_H
#define NC_APP_RUN_H
#include "nerfcl/nerf.h"
#include "nerfcl/scene.h"
#include "app.h"
#include "run_config.h"

/* every registered parameter set with its Adam moments, then the occupancy
 * density, to RUN/ckpt.safetensors (atomically) / from path */
nc_status nc_run_save_ckpt(const char *run, nc_nerf *n, const nc_run_config *rc, long step);
nc_status nc_run_load_ckpt(const char *path, nc_nerf *n, long *step);
/* near/far (and the box) of the config, or the scene's where the config
 * leaves them 0 (printed); returns where near/far came from */
const char *nc_run_scene_bounds(nc_nerf_config *c, const nc_scene *s, const nc_app_out *o);

typedef struct {
    nc_run_config rc;
    nc_scene scene; /* the run's split `split`, in the training's frame */
    nc_backend *be;
    nc_nerf *n;
    long step;
} nc_run;
/* RUN's config, its scene (data: another copy of it, or NULL; downscale 0:
 * the training's), the device (NULL: the default) and the model at its
 * checkpoint.  Every failure names the file. */
nc_status nc_run_open(const char *run, const char *data, const char *split, int downscale, const char *device,
                      nc_run *out);
void nc_run_close(nc_run *r);
#endif
