/* A training run's effective configuration: the model/pipeline config plus
 * the schedule, saved as RUN/config.json and in every checkpoint. */
#ifndef NERFCL_RUN_CONFIG_H
#define NERFCL_RUN_CONFIG_H

#include "nerfcl/nerf.h"
#include "nerfcl/scene.h"

typedef struct {
    char preset[32];
    char data[1024];
    nc_nerf_config nerf;
    int iters;        /* total steps (the lr schedule spans them) */
    double minutes;   /* wall-clock budget; 0: none */
    float lr0, lr1;   /* exponential decay from lr0 to lr1 over iters */
    int downscale;
    int holdout;      /* LLFF/COLMAP scenes: every holdout-th image is held out (0: none) */
    nc_scene_kind scene_kind; /* as trained (the loader normalises the cameras by it); AUTO: decide */
    int eval_every, ckpt_every, log_every;
    char description[160]; /* a preset's one line on what it trades */
} nc_run_config;

/* The built-in base (the paper's model and schedule, bounds from the scene). */
void nc_run_defaults(nc_run_config *rc);
/* The base overridden by the preset file data/presets/NAME.json (directory:
 * $NERFCL_PRESETS, else the source tree's), or by NAME itself when it is a
 * path to a .json file. */
nc_status nc_run_preset(const char *name, nc_run_config *rc);
const char *nc_preset_dir(void);
/* A whole text file (up to 1 MiB), NUL-terminated, malloc'd; NULL if unreadable. */
char *nc_read_text(const char *path);
char *nc_run_config_to_json(const nc_run_config *rc);
/* Fields present in json override rc; `what` names the source in errors. */
nc_status nc_run_config_from_json(const char *json, const char *what, nc_run_config *rc);

#endif
