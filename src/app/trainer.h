/* The trainer the front ends drive step by step: the run's config merged
 * (preset, config file, KEY=VALUE settings, options), the scene loaded and
 * its model chosen from the data (each choice said with its reason), the
 * schedule, the NaN policy, held-out evaluation, metrics.csv, checkpoints
 * and snapshots, the viewer's renders between steps; progress reported to
 * a callback. */
#ifndef NC_APP_TRAINER_H
#define NC_APP_TRAINER_H
#include "nerfcl/dist.h"
#include "nerfcl/status.h"
#include "app.h"

typedef struct {
    const char *data, *out; /* the capture; the run directory */
    const char *resume;     /* a run to continue (its config; data and out from it) */
    const char *preset;     /* paper, small, fast, preview or FILE.json */
    const char *config;     /* a JSON file over the preset (NULL: none) */
    const char *const *sets; /* KEY=VALUE over both */
    int n_sets;
    const char *device;
    int iters, steps, downscale, holdout; /* -1: the config's (steps: to the schedule's end) */
    double minutes;                       /* -1: the config's */
    long long seed;                       /* -1: the config's */
    int bkgd;           /* -1: the config's; 0 black, 1 white, 2 random */
    int ndc;            /* -1 auto (forward-facing captures), 0 off, 1 on */
    int refine;         /* -1 auto (poses from structure from motion), 0 off, 1 on */
    int kind;           /* -1: from the data, else an nc_scene_kind */
    int perturb;        /* the controlled test: perturb_deg/trans/focal applied to the training cameras */
    double perturb_deg, perturb_trans, perturb_focal;
    double snap_min[16]; /* a snapshot (RUN/snap_<M>min) at these minutes */
    int n_snap;
    int view, view_port; /* serve the viewer's page while training */
    const char *view_host;
    nc_dist *dist;       /* data-parallel (mpirun): the ranks of this run (NULL: one process);
                            rank 0 alone writes the run directory and reports */
} nc_train_opts;

void nc_train_defaults(nc_train_opts *o);

typedef struct {
    long done, stop, iters; /* steps done; where this run stops; the schedule's length */
    double elapsed, budget; /* seconds; the wall-clock budget (0: none) */
    double its, rays_per_s, loss, psnr;
    double val_psnr;        /* NAN until the first held-out evaluation */
    double eta;             /* seconds */
    int viewer;             /* serving: */
    long view_frames;       /* frames rendered for it */
    double view_frac;       /* of the run's time */
} nc_train_progress;

typedef struct nc_trainer nc_trainer;

/* everything up to the first step: choices said to out; the progress
 * callback is called after every step */
nc_status nc_trainer_open(const nc_train_opts *o, const nc_app_out *out,
                          void (*progress)(void *user, const nc_train_progress *p), void *user, nc_trainer **t);
/* one step; *more = 0 at the run's end (steps, schedule or minutes).  A
 * failure stops the run: NC_ERR_NUMERIC for a loss or weights gone
 * non-finite (the last checkpoint kept), another status otherwise */
nc_status nc_trainer_step(nc_trainer *t, int *more);
/* the run's end: the held-out view and the refined cameras (when the steps
 * ended well: why == NC_OK), the last checkpoint (unless why is
 * NC_ERR_NUMERIC: the last good one stays); returns its own failures only */
nc_status nc_trainer_finish(nc_trainer *t, nc_status why);
void nc_trainer_close(nc_trainer *t);
#endif
