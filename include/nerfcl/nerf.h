/* The NeRF pipeline on a backend: rays -> stratified samples -> coarse net ->
 * compositing -> inverse-CDF resampling -> fine net -> compositing -> loss ->
 * backward -> Adam, all enqueued on the backend with one blocking read (the
 * loss) per step.  Runs on the reference backend too, for whole-pipeline
 * comparisons. */
#ifndef NERFCL_NERF_H
#define NERFCL_NERF_H

#include "nerfcl/backend.h"
#include "nerfcl/mlp.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    int n_rays;              /* rays per training batch */
    int chunk;               /* rays per pass through the nets (0: n_rays); a batch is
                                split into passes whose gradients add up, and renders
                                go chunk rays at a time */
    int n_coarse, n_fine;    /* samples per ray: stratified, inverse-CDF (0: no fine net) */
    int pos_freqs, dir_freqs;/* frequency bands (10 and 4 in the paper) */
    int include_input;       /* raw input prepended (released code: 1) */
    nc_nerf_net_config net;  /* pos_dim/dir_dim are derived */
    float near, far;
    float bg[3];
    int random_bg;           /* random background per ray in training (images with alpha) */
    int deterministic;       /* no jitter: stratified midpoints, resampling midpoints */
    float t_eps;             /* early termination in compositing (0: off, as the paper) */
    int keep_dead;           /* 1: the backward also runs over the samples past termination
                                (0: they are dropped first, backend.h 5b; the same gradients
                                up to the weight gradients' summation order) */
    int fwd_all;             /* 1: the last net's forward evaluates every sample in one round (0: in
                                rounds, each ray's next samples only while it lives; the same bits) */
    float last_delta;        /* 1e10 in the paper */
    float pixel_offset;      /* 0.5 = pixel centres */
    float beta1, beta2, adam_eps;
    uint64_t seed;
    int precrop_iters;       /* the first steps draw rays from the centred crop only */
    float precrop_frac;
    /* position encoding: NC_ENC_FREQ (pos_freqs bands) or the hash grid
     * (pos_enc = 2): hash_levels x hash_feats features, 2^hash_log2_size
     * slots per level, resolutions from hash_base_res to hash_max_res
     * (geometric) over the cube box_min + [0, box_size]^3 */
    int pos_enc;
    int hash_levels, hash_feats, hash_log2_size, hash_base_res, hash_max_res;
    float box_min[3], box_size;
    float hash_init;         /* table entries start uniform in +-hash_init */
    /* direction encoding: NC_ENC_FREQ (dir_freqs bands) or NC_ENC_SH (degree dir_freqs) */
    int dir_enc;
    /* occupancy grid (occ_res^3 over the box; 0: off, then stratified
     * sampling): marching with step march_dt (0: box diagonal / 256) keeps
     * at most n_coarse samples per ray, in occupied cells only; every
     * occ_every steps a slice of the cells is probed with the coarse net,
     * density = max(density * occ_decay, sigma), occupied where density >
     * occ_thickness / march_dt (the optical thickness of one step).  Needs
     * n_fine = 0. */
    int occ_res, occ_every;
    float occ_decay, occ_thickness, march_dt;
    /* > 0: NDC rays with this near plane (forward-facing scenes; the network
     * then sees NDC positions and the world view directions) */
    float ndc_near;
    int lindisp;             /* stratified samples linear in disparity (unbounded depth without NDC) */
    int contract;            /* unbounded scenes: sample points contracted before the encoding
                                (0 off, 2 ball, 1 cube; the box is then [-2, 2]^3, the
                                occupancy grid over contracted space, marched in march_cand
                                candidates at mip-NeRF 360's spacing: backend.h, 9) */
    int march_cand;          /* contracted marching's candidates per ray (0: n_coarse) */
    int nan_skip;            /* 1: a step whose gradients hold a NaN/inf is skipped (checked on the
                                device, read with the loss); 0: applied (the trainer then stops) */
    /* camera refinement: per training camera a rotation vector and a
     * translation, and one log focal scale for all (backend.h, 3c), learned
     * by Adam at cam_lr_scale x the step's learning rate from step cam_start
     * on, halved every cam_lr_half steps after it (0: not decayed), with the
     * L2 penalty cam_l2, the focal at cam_focal_rate x the poses' rate (0:
     * frozen).  Negative cam_lr_scale, cam_l2, cam_lr_half, cam_c2f and
     * cam_focal_rate: the trainer chooses from the capture (trainer.c); where
     * nothing chose, the nc_nerf_cam_* values below; the loss reaches them through the
     * sample points and view directions (the encodings' input gradients,
     * the points' and the rays' backward) */
    int refine_cams, cam_start;
    float cam_lr_scale, cam_l2, cam_focal_rate, cam_lr_half;
    /* coarse to fine while refining (BARF, on the hash levels): at step s
     * the first cam_c2f_from + (levels - cam_c2f_from) s / cam_c2f levels
     * are on, the next fades in (backend.h, 1b); 0 steps: off.  A training
     * step sets it for the steps and renders that follow; a model loaded
     * from a checkpoint renders every level */
    int cam_c2f;
    float cam_c2f_from;
    /* after each update the corrections' common part taken away
     * (nc_cam_gauge_fix): 1 their rigid motion, 2 that and their scale;
     * 0 (the default) left free.  Measured (README, camera refinement):
     * on the perturbed objects 1 gave a sharper scene (aligned held-out
     * PSNR +1.4 dB at 3000 steps) but worse poses and focal */
    int cam_gauge;
    /* the dolly (backend.h, 3c): every camera towards or away from the
     * point nearest their optical axes and the focal with it, one number at
     * cam_dolly x the poses' rate (0: none; needs the focal shared and
     * axes that meet: an inward-facing capture).  Negative: the trainer
     * chooses */
    float cam_dolly;
} nc_nerf_config;
#define NC_POS_HASH 2
/* the camera refinement's settings as the model uses them: a negative
 * (unchosen) field takes the value below (backend.h, 3c) */
static inline float nc_nerf_focal_rate(const nc_nerf_config *c)
{
    return c->cam_focal_rate < 0 ? 1.0f : c->cam_focal_rate;
}
static inline float nc_nerf_cam_lr(const nc_nerf_config *c) { return c->cam_lr_scale < 0 ? 0.1f : c->cam_lr_scale; }
static inline float nc_nerf_cam_l2(const nc_nerf_config *c) { return c->cam_l2 < 0 ? 1e-3f : c->cam_l2; }
static inline float nc_nerf_cam_half(const nc_nerf_config *c) { return c->cam_lr_half < 0 ? 0.0f : c->cam_lr_half; }
static inline int nc_nerf_cam_c2f(const nc_nerf_config *c) { return c->cam_c2f < 0 ? 0 : c->cam_c2f; }
static inline float nc_nerf_cam_dolly(const nc_nerf_config *c) { return c->cam_dolly < 0 ? 0.0f : c->cam_dolly; }
/* the refined cameras' focal scale from the corrections (camera 0's s and
 * the dolly u), and the dolly's scale of their distances to the pivot */
double nc_nerf_focal_scale(const nc_nerf_config *c, const float *corr);
double nc_nerf_dolly_scale(const nc_nerf_config *c, const float *corr);

/* The paper's defaults (Blender scenes): 4096 rays, 64 + 128 samples, PE 10/4,
 * 8x256 skip at 5, view dependence, near 2, far 6, white background. */
void nc_nerf_config_paper(nc_nerf_config *c);

/* One set of trainable parameters with its gradient and Adam moments (all
 * count floats), under the checkpoint's tensor names.  The model registers
 * its sets once (nc_nerf_create: each net's MLP, then its hash grid); Adam,
 * the non-finite check and the checkpoint iterate them, as camera
 * refinement and a gradient reduction across processes will. */
typedef struct {
    const char *name;        /* "coarse.mlp", "fine.grid", ... */
    const char *tensor[3];   /* checkpoint names of param, m, v */
    nc_buf *param, *grad, *m, *v;
    size_t count;
    float lr_scale;          /* its learning rate: lr_scale x the step's (0: 1) */
    uint32_t first_step;     /* trained from this step on (the cameras' delayed start) */
    float half_life;         /* its rate halved every half_life steps after first_step (0: not) */
} nc_nerf_param_set;
#define NC_NERF_MAX_SETS 8

/* The modules chosen once from the config (src/model/nerf.c): the
 * position encoding (frequency, hash, contracted frequency, contracted
 * hash) and the coarse sampler (stratified, occupancy marching: bounded
 * or in contracted space). */
struct nc_pos_encoding;
struct nc_sampler;

typedef struct nc_nerf {
    nc_nerf_config cfg;
    const struct nc_pos_encoding *enc;
    const struct nc_sampler *sampler;
    nc_nerf_param_set sets[NC_NERF_MAX_SETS];
    int n_sets;
    nc_backend *be;
    nc_mlp *coarse, *fine;
    /* training data (with refine_cams: cams = cam_correct(cams_base, cam_corr) each step) */
    nc_buf *cams, *images, *cams_base;
    nc_buf *cam_corr, *cam_grad, *cam_m, *cam_v; /* [n_cams][NC_CORR_FLOATS] */
    nc_buf *g_cams, *g_xyz, *g_xyz2, *g_origins, *g_dirs; /* the cameras' backward */
    nc_buf *g_vd, *g_ray_viewdir;
    int cam_active;          /* this step differentiates the cameras */
    double *cam_centre;      /* cam_gauge: the base cameras' centres [n_cams][3] */
    float cam_pivot[3];      /* the dolly's pivot: the point nearest the base cameras' optical axes */
    float *h_corr;           /* cam_gauge: the corrections read back [n_cams][NC_CORR_FLOATS] */
    int n_cams, img_w, img_h, channels;
    int pix_win[4];          /* the training rays' pixels: x0 y0 w h of every view (w 0: all; nc_nerf_set_window) */
    /* per batch */
    nc_buf *origins, *dirs, *near, *far, *pix, *target, *bg, *xyz, *viewdir;
#define NC_NERF_MAX_PASSES 64
#define NC_NERF_MAX_ROUNDS 4 /* the forward's rounds (fwd_all = 0), the last taking the rest */
    /* each net's Adam moments, hash grid and per-batch buffers (0: coarse, 1: fine) */
    struct nc_nerf_net {
        nc_buf *m, *v;
        struct nc_nerf_grid {
            nc_buf *table, *grad, *m, *v; /* pos_enc = NC_POS_HASH */
        } grid;
        nc_buf *t, *delta, *start, *count; /* packed samples */
        nc_buf *enc_pos, *enc_dir, *rgb, *acc, *depth, *w, *g_rgb;
        /* t_eps > 0: each ray's samples before termination (the forward's),
         * their packed starts, and spares for t, delta, enc_pos, enc_dir
         * (the backward's compaction swaps them in) */
        nc_buf *live, *cstart, *rows, *spare[4]; /* rows: the live samples' old indices */
        /* the forward in rounds (fwd_all = 0; its last net): round p evaluates
         * samples [round_k[p], round_k[p + 1]) of the rays still alive, into
         * rows after the round before's (aligned for views) of t, delta, the
         * encodings and the MLP's activations; seg: the rays' absolute starts,
         * their starts within the round's rows and their counts; state: the
         * composite so far */
        nc_buf *seg_start, *seg_rel, *seg_count, *state;
        int rounds; /* of the last forward (0: one round over the packed layout) */
        int round_k[NC_NERF_MAX_ROUNDS + 1];
        int32_t *h_seg;      /* [round][ray]: the ray's first row in that round (count: h_segn) */
        int32_t *h_segn, *h_count, *h_rel;
        float *h_state;
        long cap;            /* rows of the per-sample buffers */
        double last_live;    /* mean live samples a ray (with samples) in the last forward in rounds */
        nc_buf *loss, *loss_slot[NC_NERF_MAX_PASSES]; /* one loss slot per pass */
    } net[2];
    int n_passes;
    nc_buf *render_cam;
    nc_buf *grad_bad;        /* nan_skip: int flag, set by the non-finite check of every gradient */
    int last_skipped;        /* the last train step was skipped (nan_skip) */
    nc_buf *ray_viewdir;     /* world view directions of NDC rays */
    nc_hash_params hash;     /* the grids' shape (n set per call) */
    /* occupancy (occ_res > 0) */
    nc_buf *occ_density, *occ, *visited, *probe_dir;
    int32_t *h_count, *h_start, *h_visited;
    int coarse_S;            /* samples of the current coarse pass */
    int occ_probe, occ_slices;
    float march_dt;
    int march_cand;
    double stat_samples, stat_visited, stat_rays; /* marching totals since the last reset */
    double stat_live, stat_backward;  /* this process's samples before termination, of those
                                         the forward composited (t_eps > 0) */
    double stat_evaluated, stat_marched; /* the forward in rounds: the samples it evaluated, of
                                            those its net was given */
    int32_t *h_live, *h_cstart, *h_ostart, *h_rows;
    struct nc_dist *dist;          /* data-parallel: this rank renders its passes and the
                                      gradients are reduced in pass order (NULL: one process) */
    void *dist_state;              /* src/model/nerf_dist.c */
    long debug_nan_step;           /* testing: a NaN gradient at this step (-1: never;
                                      nerfcl train reads NERFCL_DEBUG_NAN_STEP) */
} nc_nerf;

nc_status nc_nerf_create(nc_backend *be, const nc_nerf_config *c, nc_nerf **out);
void nc_nerf_destroy(nc_nerf *n);
/* Upload the training views: cams [n_cams][NC_CAM_FLOATS], images
 * [n_cams][h][w][channels] in [0,1] (3 or 4 channels). */
nc_status nc_nerf_set_data(nc_nerf *n, const float *cams, int n_cams, int w, int h, int channels,
                           const float *images);
/* Draw the training rays from the window x0 .. x0+w-1, y0 .. y0+h-1 of
 * every view (eval's cross-fitted alignment: fit on one half, score the
 * other); w = 0: the whole image (the default).  After nc_nerf_set_data. */
nc_status nc_nerf_set_window(nc_nerf *n, int x0, int y0, int w, int h);
/* One iteration: a batch of random rays over all views (Philox, step), both
 * nets, the loss of each, Adam with learning rate lr (Adam step = step + 1).
 * mse_c/mse_f receive the losses (the one blocking read).  With nan_skip a
 * non-finite gradient anywhere leaves every parameter and moment as it was
 * and sets n->last_skipped. */
nc_status nc_nerf_train_step(nc_nerf *n, uint32_t step, float lr, double *mse_c, double *mse_f);
/* Render a w x h view of camera cam (NC_CAM_FLOATS) in chunks of n_rays:
 * rgb [h][w][3], and depth/acc [h][w] when not NULL; deterministic sampling. */
nc_status nc_nerf_render(nc_nerf *n, const float *cam, int w, int h, float *rgb, float *depth,
                         float *acc);
/* ... and where each pixel's expected depth lands, xyz [h][w][3] (origin +
 * depth / opacity x the ray's direction, in the model's space: NDC for NDC
 * rays) when not NULL */
nc_status nc_nerf_render_points(nc_nerf *n, const float *cam, int w, int h, float *rgb, float *depth, float *acc,
                                float *xyz);
/* ... of the view's pixels pix [count] (ids y * w + x) alone: rgb [count][3],
 * depth/acc [count], xyz [count][3], each where given; the same numbers as
 * those pixels of the whole view's render */
nc_status nc_nerf_render_pixels(nc_nerf *n, const float *cam, int w, int h, const uint32_t *pix, size_t count,
                                float *rgb, float *depth, float *acc, float *xyz);
/* The scene at count points xyz [count][3] (the model's space: world, or
 * NDC for NDC rays; a contracted model maps them itself), seen along dirs
 * [count][3] (NULL: the direction (0, 0, 1)): density sigma [count] and
 * colour rgb [count][3] (either NULL to skip); the fine net where there is
 * one.  In batches of the model's sample buffers. */
nc_status nc_nerf_query(nc_nerf *n, const float *xyz, const float *dirs, long count, float *sigma, float *rgb);
/* The occupancy mask [occ_res^3] (x fastest) as the marcher sees it; 0 when
 * the model has none. */
nc_status nc_nerf_occupancy(nc_nerf *n, int32_t *mask);
/* The training cameras as corrected now (refine_cams; else as given):
 * cams [n_cams][NC_CAM_FLOATS], and the corrections [n_cams][NC_CORR_FLOATS]
 * when corr is not NULL (zeros without refinement). */
nc_status nc_nerf_cameras(nc_nerf *n, float *cams, float *corr);
/* Camera refinement's gauge.  Moving every camera by one rigid motion and
 * one scale, the scene with them, changes no image: nothing in the loss
 * holds the corrections' common part, and left free it drifts, taking the
 * scene away from where the held-out cameras (never corrected) look.
 * corr [n_cams][NC_CORR_FLOATS] (backend.h, 3c) loses its least-squares
 * fit by such a motion, linearised at the base cameras' centres centre
 * [n_cams][3]: w_i = W, tau_i = W x c_i + T + s c_i, the rotation rows
 * weighted by the centres' mean squared distance from the origin (both
 * then in scene units).  The focal and the unused slot are not touched.
 * In double; 0, or -1 when the 7 x 7 system is singular (corr unchanged). */
int nc_cam_gauge_fix(float *corr, const double *centre, int n_cams, int with_scale);
/* Data-parallel (n->dist): the passes [*first, *end) of the batch's
 * n_passes that rank renders (contiguous, as even as they divide) */
void nc_nerf_dist_passes(const nc_nerf *n, int rank, int *first, int *end);
/* After loading occ_density (a checkpoint): the occupancy mask from it. */
nc_status nc_nerf_occ_reload(nc_nerf *n);

#ifdef __cplusplus
}
#endif
#endif
