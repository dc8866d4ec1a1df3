/* nerfcl: the backend interface.  The scalar C reference and the OpenCL
 * backend fill the same table of function pointers (ggml/dav1d style); the
 * model, trainer, tests and bench only ever talk to an nc_backend.
 *
 * Layouts (all row-major float32 unless noted):
 *   samples are packed: ray r owns samples [ray_start[r], ray_start[r] + ray_count[r])
 *   of the flat per-sample arrays (int32 start/count), so rays can have
 *   different sample counts (the fast model's empty-space skipping needs it). */
#ifndef NERFCL_BACKEND_H
#define NERFCL_BACKEND_H

#include <stddef.h>
#include <stdint.h>

#include "nerfcl/status.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct nc_backend nc_backend;

/* A device buffer: host memory on the reference backend, a cl_mem on OpenCL. */
typedef struct nc_buf {
    nc_backend *be;
    size_t bytes;
    int is_view;
    void *host;   /* reference backend */
    void *handle; /* cl_mem on the OpenCL backend */
} nc_buf;

/* ---- activations ---------------------------------------------------------
 * NaN policy everywhere: NaN in gives NaN out (relu/clamps never turn NaN into
 * a number), so a bad value reaches the loss and the trainer's check. */
typedef enum {
    NC_ACT_NONE = 0,
    NC_ACT_RELU = 1,
    NC_ACT_SIGMOID = 2,
    NC_ACT_SOFTPLUS = 3, /* log(1+exp(x)), x for x > 20 */
    NC_ACT_EXP = 4       /* exp(min(x, NC_EXP_CLAMP)); zero gradient above the clamp */
} nc_act;
#define NC_EXP_CLAMP 15.0f
#define NC_ACT_COUNT 5
const char *nc_act_name(nc_act a);
int nc_act_from_name(const char *name); /* -1 if unknown */

/* ---- 1. frequency / spherical-harmonics encoding ---------------------------
 * NC_ENC_FREQ: in [n][dim] -> out [n][out_dim], out = [x?, sin(f0 x), cos(f0 x),
 * sin(f1 x), ...] with f_l = 2^l (times pi when use_pi), each block dim wide
 * (released-code order).
 * NC_ENC_SH: directions in [n][3] (normalized here) -> the real spherical
 * harmonics of degrees 0..n_freqs-1 (n_freqs^2 values, 1 <= n_freqs <= 4), with
 * the Condon-Shortley phase, index l*l + l + m (tiny-cuda-nn's values and
 * order).  Directions are inputs, so SH has no backward (encode_bwd refuses). */
typedef enum { NC_ENC_FREQ = 0, NC_ENC_SH = 1 } nc_enc_kind;
typedef struct {
    int n, dim, n_freqs, include_input, use_pi;
    nc_enc_kind kind;
} nc_encode_params;
int nc_encode_out_dim(const nc_encode_params *p);

/* ---- 1b. multiresolution hash encoding (instant-ngp) --------------------------
 * x [n][3] world -> u = clamp((x - box_min) / box_size, 0, 1); level l has
 * resolution N_l = res[l] (nc_hash_init_res: floor(base_res * growth^l)) and
 * trilinearly interpolates the feats features of the 8 corners of u's cell
 * at N_l: corner c in [0, N_l]^3 is dense (c.x + s c.y + s^2 c.z, s = N_l + 1)
 * where s^3 <= T, else hashed ((c.x ^ c.y * 2654435761 ^ c.z * 805459861) mod T),
 * T = 2^log2_size.  table [levels][T][feats]; out [n][levels * feats], level
 * major.  Backward: dtable (+)= the transposed interpolation, summed in 64-bit
 * fixed point (2^-40 units, two 32-bit integer atomics per add): integer sums
 * do not depend on order, so the result is deterministic on any device.  A
 * non-finite (or out of fixed-point range, |v| >= 2^22) contribution makes the
 * whole dtable NaN, so the trainer's check sees it. */
#define NC_HASH_MAX_LEVELS 16
typedef struct {
    int n, levels, feats, log2_size;
    int res[NC_HASH_MAX_LEVELS];
    float box_min[3], box_size;
    int accum;
    float c2f; /* coarse to fine: > 0 weighs level l's features (and their
                * gradients) by (1 - cos(pi clamp(c2f - l, 0, 1))) / 2; <= 0: all 1 */
} nc_hash_params;
void nc_hash_init_res(nc_hash_params *p, int base_res, double growth);
size_t nc_hash_table_floats(const nc_hash_params *p);
typedef struct {
    nc_buf *x, *table, *out;
} nc_hash_fwd_args;
typedef struct {
    nc_buf *x, *dout, *dtable;
} nc_hash_bwd_args;
/* The input gradient: dx[n][3] (+)= the derivative of the interpolation in
 * x (piecewise linear per axis within a cell, res_l / box_size per unit
 * fraction), 0 along an axis where x is outside the box (the clamp); at a
 * cell face the cell the forward used (the lower one, the last at u = 1).
 * Camera refinement sends the loss through it to the sample points. */
typedef struct {
    nc_buf *x, *table, *dout, *dx;
} nc_hash_dx_args;

/* ---- 2. linear layer fused with bias and activation -----------------------
 * y[n][out] = act(x1[n][:k1] . w[o][:k1] + x2[n][:k2] . w[o][k1:] + b[o]).
 * Two input segments express a skip connection by concatenation without a copy. */
typedef struct {
    int n, k1, k2, out;
    nc_act act;
} nc_linear_params;
typedef struct {
    nc_buf *x1, *x2, *w, *b, *y;
} nc_linear_fwd_args;
/* dz = dy * act'(y) (dz may alias dy; with dy_is_dz the caller's dy already is
 * dz and is used as it is); dx1/dx2 (either may be NULL) and dw/db are
 * written, or added to when the matching accum flag is set.
 * Fused epilogue: when dx_y[k] is given, dx_k receives (dz . w) * act'(dx_y[k])
 * with activation dx_act[k], i.e. the producer's dz, so the producer's own
 * backward can take it with dy_is_dz (no separate elementwise pass). */
typedef struct {
    nc_buf *x1, *x2, *w, *y, *dy, *dz, *dx1, *dx2, *dw, *db;
    int accum_dx1, accum_dx2, accum_dw;
    int dy_is_dz;
    nc_buf *dx_y[2];
    nc_act dx_act[2];
} nc_linear_bwd_args;

/* ---- 3. rays from pinhole cameras ------------------------------------------
 * A camera is NC_CAM_FLOATS floats: fx fy cx cy, then the 3x4 camera-to-world
 * matrix (row-major, OpenGL convention: camera looks down -Z, +Y up), then
 * lens distortion: [16] 0 (pinhole) or 1, [17..24] k1 k2 p1 p2 k3 k4 k5 k6,
 * COLMAP's FULL_OPENCV model (SIMPLE_RADIAL, RADIAL and OPENCV are its
 * special cases) on normalised image coordinates (u, v), y down:
 *   R = (1 + k1 r2 + k2 r2^2 + k3 r2^3) / (1 + k4 r2 + k5 r2^2 + k6 r2^3),
 *   ud = u R + 2 p1 u v + p2 (r2 + 2 u^2),  vd = v R + 2 p2 u v + p1 (r2 + 2 v^2);
 * a pixel's ray goes through the (u, v) that distorts to it (the inverse,
 * by Newton's method).
 * Pixel id = cam * w * h + y * w + x.  Ray r's pixel: pix[r] (LIST), first + r
 * (RANGE), or a Philox draw (RANDOM: the words of Philox(seed, r, 0, PIXEL,
 * step) pick the camera, x and y, within the centred crop of fraction crop
 * of each side when 0 < crop < 1, the released code's precrop warm-up).
 * dirs are unnormalized (z = -1 in camera).  viewdir (optional) receives the
 * normalized world direction.  ndc_near > 0: forward-facing NDC (the paper's
 * ndc_rays): the origin moves to the plane z = -ndc_near, then with
 * sx = 2 fx / w, sy = 2 fy / h:  o' = (-sx ox/oz, -sy oy/oz, 1 + 2 n/oz),
 * d' = (-sx (dx/dz - ox/oz), -sy (dy/dz - oy/oz), -2 n/oz), near 0, far 1. */
#define NC_CAM_FLOATS 28 /* kernels/rays.cl has the same */
typedef enum { NC_PIX_LIST = 0, NC_PIX_RANGE = 1, NC_PIX_RANDOM = 2 } nc_pix_mode;
typedef struct {
    int n_rays, n_cams, img_w, img_h;
    nc_pix_mode mode;
    uint32_t first, step;
    uint64_t seed;
    float near, far, pixel_offset; /* 0.5 = through pixel centres */
    float crop;                    /* RANDOM mode: centred crop fraction (0: whole image) */
    float ndc_near;                /* > 0: NDC rays with this near plane (forward-facing scenes) */
    int accum;                     /* rays_bwd: add to g_cams (a batch's passes) */
    int win[4];                    /* RANDOM mode: x0 y0 w h, the pixels drawn from (w 0: the whole image, or
                                    * crop's); eval's cross-fitted alignment fits on one half, scores the other */
} nc_rays_params;
typedef struct {
    nc_buf *cams, *pix_in, *origins, *dirs, *near, *far, *pix_out;
    nc_buf *viewdir; /* optional [n_rays][3] */
} nc_rays_args;

/* ---- 3b. the rays' backward ------------------------------------------------
 * For the rays the forward made (pix: its pix_out, the same params), the
 * gradients of the loss with respect to each camera's numbers from those of
 * the rays' origins, directions (NDC-space ones when ndc_near > 0) and,
 * when given, view directions: g_cams[cam][0..3] fx fy cx cy, [4..15] the
 * 3x4 camera-to-world entries, [16..27] (the distortion) 0 (as they were
 * with accum, which adds to g_cams).  Through the
 * distortion's inverse and NDC; each camera's sum runs over the rays in ray
 * order (no atomics: the same bits on every run).  The pose and focal
 * corrections of camera refinement reach their parameters through it. */
typedef struct {
    nc_buf *cams, *pix;         /* [n_cams][NC_CAM_FLOATS], [n_rays] */
    nc_buf *g_origins, *g_dirs; /* [n_rays][3] */
    nc_buf *g_viewdir;          /* optional [n_rays][3] */
    nc_buf *g_cams;             /* out [n_cams][NC_CAM_FLOATS] */
} nc_rays_bwd_args;

/* ---- 3c. camera corrections (camera refinement) -------------------------------
 * Per camera NC_CORR_FLOATS numbers: a rotation vector w (3), a translation
 * tau (3), a log focal scale s, and a dolly u (camera 0's only): the
 * corrected camera is
 *   R' = exp(w) R (turned about its own centre),
 *   centre' = centre + tau, or with a dolly (m = dolly_rate > 0, shared
 *     focal only) p + e^(m u) (centre - p) + tau, p the pivot,
 *   fx' = fx e^(k s + m u), fy' = fy e^(k s + m u) (cx, cy, the distortion
 *   as they were; k = focal_rate: Adam moves s about as fast as a pose
 *   number, so k is the focal's rate relative to the poses', 0 freezing it),
 * exp by Rodrigues' formula.  shared_focal: camera 0's s is every camera's
 * (one lens).  The dolly moves every camera towards or away from the pivot
 * and the focal with it, so that what lies at the pivot keeps its size in
 * the images: the one direction (a longer lens and a farther rig) that the
 * images tell apart only by perspective, given its own number.  The backward
 * maps the gradients of the corrected cameras' numbers (rays_bwd's g_cams)
 * to those of the corrections, with the left Jacobian of SO(3) at w:
 * dL/dw = J_l(w)^T sum_j R'_j x G_j  (R'_j, G_j the columns of R' and of
 * dL/dR'), dL/dtau = dL/dcentre', dL/ds = k (fx' dL/dfx' + fy' dL/dfy'),
 * dL/du = m (e^(m u) (centre - p) . dL/dcentre' + fx' dL/dfx' + fy' dL/dfy')
 * (s and u summed over the cameras into camera 0's slots, in camera order,
 * when shared_focal; the others' are 0). */
#define NC_CORR_FLOATS 8
typedef struct {
    int n_cams, shared_focal;
    float l2;         /* the backward adds l2 x corr (the gradient of l2/2 |corr|^2) */
    float focal_rate; /* k above */
    float dolly_rate; /* m above (0: no dolly, the cameras as without it, bit for bit) */
    float pivot[3];   /* p above */
} nc_cam_correct_params;
typedef struct {
    nc_buf *base, *corr, *cams; /* [n_cams][NC_CAM_FLOATS], [n_cams][NC_CORR_FLOATS], out cams */
} nc_cam_correct_fwd_args;
typedef struct {
    nc_buf *base, *corr, *g_cams, *g_corr; /* g_cams [n_cams][NC_CAM_FLOATS] in, g_corr out */
} nc_cam_correct_bwd_args;

/* ---- 4. stratified sampling ----------------------------------------------
 * n_samples bins between near and far per ray, one sample per bin at
 * (i + u)/N with u Philox(seed, ray, i, STRATIFIED, step), or 0.5 when
 * deterministic; lindisp 1 spaces bins linearly in disparity; lindisp 2
 * as mip-NeRF 360 does for unbounded scenes: uniform in g(t) = t/2 below
 * t = 1 and 1 - 1/(2t) beyond (linear in depth inside the unit region,
 * in disparity outside; far may be inf).  delta_i =
 * t_{i+1} - t_i, the last one last_delta (1e10 in the paper).  Writes the
 * packed layout too (start = r*N, count = N). */
typedef struct {
    int n_rays, n_samples, deterministic, lindisp;
    uint64_t seed;
    uint32_t step;
    float last_delta;
} nc_sample_params;
typedef struct {
    nc_buf *near, *far, *t, *delta, *ray_start, *ray_count;
} nc_sample_args;

/* Sample points: xyz = o + t d and the unit view direction, per packed sample. */
typedef struct {
    int n_rays;
} nc_points_params;
typedef struct {
    nc_buf *origins, *dirs, *ray_start, *ray_count, *t, *xyz, *viewdir;
    nc_buf *ray_viewdir; /* optional [n_rays][3]: each sample's viewdir (NDC rays), else normalize(d) */
} nc_points_args;
/* The points' backward, per ray over its samples in order: g_origins (+)=
 * sum g_xyz, g_dirs (+)= sum t g_xyz (+ the view directions' through
 * normalize(d) when no ray_viewdir was given; with ray_viewdir, their sum
 * goes to g_ray_viewdir instead, which the rays' backward takes).  g_viewdir
 * may be NULL (view directions not differentiated). */
typedef struct {
    int n_rays, accum;
} nc_points_bwd_params;
typedef struct {
    nc_buf *dirs, *ray_start, *ray_count, *t, *g_xyz, *g_viewdir;
    nc_buf *ray_viewdir;                          /* as in the forward (NULL: normalize(d)) */
    nc_buf *g_origins, *g_dirs, *g_ray_viewdir;   /* out [n_rays][3]; g_ray_viewdir with ray_viewdir only */
} nc_points_bwd_args;

/* ---- 5. volume compositing -------------------------------------------------
 * tau_i = sigma_i delta_i (0 where either is 0, NaN where either is NaN),
 * alpha_i = -expm1(-tau_i), T_i = exp(-sum_{j<i} tau_j), w_i = T_i alpha_i,
 * rgb = sum w c + (1 - acc) bg, acc = sum w, depth = sum w t.
 * t_eps > 0: samples from the first with T < t_eps on get w = 0 and zero grad.
 * bg: per-ray buffer [n_rays][3] when given, else params.bg.
 * ray_live (int32 [n_rays], may be NULL): the number of samples before the
 * first with T < t_eps (ray_count when none is), i.e. those with a gradient. */
typedef struct {
    int n_rays;
    float bg[3];
    float t_eps;
    int resume; /* forward with state: 1 continues the rays' composite in state, 0 starts afresh */
} nc_composite_params;
/* state (float [n_rays][8], may be NULL): a composite in rounds, each ray's
 * samples split into segments that follow one another (the trainer's
 * forward evaluates a segment only while its ray lives).  It holds the sum
 * of tau, the colour (3), acc, depth, alive (1 while T >= t_eps after the
 * samples so far) and the live samples so far; each round reads it (resume)
 * and writes it, and the outputs are the composite so far (ray_live
 * counting every round's live samples), as if the segments were one ray. */
typedef struct {
    nc_buf *ray_start, *ray_count, *sigma, *rgb, *delta, *t, *bg;
    nc_buf *out_rgb, *out_acc, *out_depth, *weights;
    nc_buf *ray_live;
    nc_buf *state;
} nc_composite_fwd_args;
/* Gradients of the outputs in, of sigma and the sample colours out.  The
 * backward never divides by (1 - alpha): dL/dtau_k = T_{k+1} v_k - sum_{i>k} w_i v_i. */
typedef struct {
    nc_buf *ray_start, *ray_count, *sigma, *rgb, *delta, *t, *bg;
    nc_buf *g_rgb, *g_acc, *g_depth; /* g_acc and g_depth may be NULL */
    nc_buf *d_sigma, *d_rgb;
} nc_composite_bwd_args;

/* ---- 5b. row gather ---------------------------------------------------------
 * dst[i][c] = src[rows[i]][c] for i < n_rows, c < width (rows of width
 * floats, rows int32); dst's other rows are left as they are.  The trainer
 * drops the samples past each ray's termination (zero gradient) before the
 * backward this way (rows: each ray's live prefix).  src and dst must not
 * overlap. */
typedef struct {
    int n_rows, width;
} nc_gather_rows_params;
typedef struct {
    nc_buf *rows, *src, *dst;
} nc_gather_rows_args;

/* ---- 6. inverse-CDF resampling (the released code's sample_pdf) ------------
 * Per ray, from n_coarse sorted depths t_c and their weights w_c: bins are
 * the midpoints of t_c (n_coarse - 1 edges), pdf = (w_c[1:-1] + 1e-5)
 * normalized, n_fine draws with u_j = (j + r)/N (r Philox) or (j + 0.5)/N
 * (deterministic), or u from the optional buffer.  merge: output the sorted
 * union [n_rays][n_coarse + n_fine], else [n_rays][n_fine]; deltas as in
 * sampling.  A ray whose weights are not finite gets NaN for every depth
 * (coarse ones too when merged).
 * Differs from the released code in one guard: it replaces a CDF step below
 * 1e-5 by 1, but an empty bin's step is 1e-5/sum(w), right at that threshold,
 * so float rounding decided the branch; nerfcl guards true degeneracy only
 * (step < 1e-10).  u must be nondecreasing per ray. */
typedef struct {
    int n_rays, n_coarse, n_fine, deterministic, merge;
    uint64_t seed;
    uint32_t step;
    float last_delta;
} nc_resample_params;
typedef struct {
    nc_buf *t_coarse, *w_coarse, *u, *t_out, *delta_out;
} nc_resample_args;

/* ---- target colours ---------------------------------------------------------
 * target[r] = rgb of pixel pix[r] of images ([pixels][channels], 3 or 4
 * channels), alpha-composited onto the ray's background when there is alpha:
 * rgb * a + bg * (1 - a).  bg is params.bg, or per ray and channel
 * Philox(seed, ray, c, BKGD, step) when random_bg; bg_out gets the one used
 * (composite it under the prediction too). */
typedef struct {
    int n_rays, channels, random_bg;
    float bg[3];
    uint64_t seed;
    uint32_t step;
} nc_gather_params;
typedef struct {
    nc_buf *images, *pix, *target, *bg_out;
} nc_gather_args;

/* ---- 7. photometric loss ---------------------------------------------------
 * loss[0] = scale * mean((pred - target)^2) over n values;
 * grad = scale * 2 (pred - target) / n (accumulated into grad when accum).
 * Summed in fixed chunks with compensation: deterministic for any work-group size. */
typedef struct {
    int n, accum;
    float scale;
} nc_mse_params;
typedef struct {
    nc_buf *pred, *target, *loss, *grad;
} nc_mse_args;
double nc_psnr_from_mse(double mse);

/* ---- 8. Adam -----------------------------------------------------------------
 * m = b1 m + (1-b1) g; v = b2 v + (1-b2) g^2;
 * p -= lr * (m * c1) / (sqrt(v * c2) + eps), c1 = 1/(1-b1^t), c2 = 1/(1-b2^t)
 * (the caller picks lr, e.g. its exponential decay, and the step t). */
typedef struct {
    int n;
    float lr, beta1, beta2, eps;
    int step; /* 1-based */
} nc_adam_params;
typedef struct {
    nc_buf *param, *grad, *m, *v;
    nc_buf *skip; /* optional int flag: when its first element is non-zero the step
                     leaves param, m and v unchanged (the skip-step NaN policy) */
} nc_adam_args;

/* ---- 4b. the whole small MLP forward in one pass ------------------------------
 * Layers j = 0 .. n_layers-1 (<= 8) in order; layer j reads up to two
 * sources (src -1: none, 0/1: inputs[0/1], 2 + l: layer l's output) of
 * widths k0, k1, has out outputs and activation act, weights at w_off
 * ([out][k0 + k1]) and bias at b_off in params (floats); every width <= 64
 * and all outputs together, each rounded up to 16, <= 384 floats (a
 * layer's place in a kernel's private row is a whole number of 64-byte
 * vectors).  out[j] receives layer j's output
 * [n][out].  table is the same layer list on the device (NC_FUSED_TAB ints
 * per layer: src0 src1 k0 k1 out act w_off b_off row_off, then the layout
 * of a device's packed copy of the weights: wt_off wp_off outp Kp, then
 * gp_off, the layer's place in mlp_fused_grad's partial sums), made by
 * nc_mlp_fused_table. */
#define NC_FUSED_MAX_LAYERS 8
#define NC_FUSED_MAX_W 64
#define NC_FUSED_ROW 384
#define NC_FUSED_ROW_W(out) (((out) + 15) / 16 * 16) /* a layer's floats in the private row */
/* a layer's fields in the table (kernels/linear.cl defines the same names) */
enum {
    NC_FT_SRC0, NC_FT_SRC1, NC_FT_K0, NC_FT_K1, NC_FT_OUT, NC_FT_ACT, NC_FT_W_OFF, NC_FT_B_OFF, NC_FT_ROW,
    NC_FT_WT_OFF, NC_FT_WP_OFF, NC_FT_OUTP, NC_FT_KP, NC_FT_GP_OFF
};
#define NC_FUSED_TAB 14 /* ints per layer: the fields above */
typedef struct {
    int src[2], k[2], out;
    nc_act act;
    int w_off, b_off;
} nc_fused_layer;
typedef struct {
    int n, n_layers;
    nc_fused_layer layers[NC_FUSED_MAX_LAYERS];
} nc_mlp_fused_params;
typedef struct {
    nc_buf *params, *inputs[2], *out[NC_FUSED_MAX_LAYERS], *table;
} nc_mlp_fused_args;
/* Its backward through the layers: d[j] holds dy of the output layers (bit
 * j of out_mask) and receives every layer's dz = (dy + what its consumers
 * send back) act'(y[j]) (y[j]: the forward's outputs); gx[s] (optional)
 * receives the gradient of input s.  The weight gradients are left to the
 * linear backward on dz. */
typedef struct {
    nc_buf *params, *table, *y[NC_FUSED_MAX_LAYERS], *d[NC_FUSED_MAX_LAYERS], *gx[2];
    int out_mask;
} nc_mlp_fused_bwd_args;
/* Its parameter gradients in one pass that recomputes the forward (none of
 * the forward's outputs needed): inputs as mlp_fused_fwd's; d[j] holds dy of
 * the output layers (bit j of out_mask; the others are not read); grads
 * (params' layout, its whole size) receives (accum: gains) every layer's
 * dW = sum over rows of dz^T x and db = sum of dz at the layers' w_off
 * and b_off (its other floats, of the n_par, left as they are); gx[s]
 * (optional) receives the gradient of input s.  The rows are summed in
 * chunks of NC_FUSED_GRAD_CHUNK, each over its rows in order, then the
 * chunks in order: the same bits on every device. */
#define NC_FUSED_GRAD_CHUNK 256
typedef struct {
    nc_buf *params, *table, *inputs[2], *d[NC_FUSED_MAX_LAYERS], *gx[2], *grads;
    int n_par, out_mask, accum;
} nc_mlp_fused_grad_args;
/* The device table of p's layers (NC_FUSED_TAB ints each) into tab; returns
 * the floats of the packed copy it lays out (per layer w^T [K][outp] and the
 * bias [outp], outp the outputs rounded up to 16, 32 or 64, then w [out][Kp],
 * Kp >= K + 31 a multiple of 16: every 16-wide read of a row stays in it). */
size_t nc_mlp_fused_table(const nc_mlp_fused_params *p, int32_t *tab);
/* mlp_fused_grad's partial sums of one chunk on a device: per layer (at
 * gp_off floats, NC_FT_GP_OFF in tab when tab != NULL) its weights' rows,
 * the outputs rounded up to 16, each of [each source's columns rounded up
 * to 16, 32 or 64], then the bias likewise; returns the floats a chunk */
size_t nc_mlp_fused_grad_layout(const nc_mlp_fused_params *p, int32_t *tab);

/* ---- 8b. non-finite check ------------------------------------------------------
 * flag[0] = 1 if any of x[0..n) is NaN or infinite; otherwise flag is left
 * as it is (so one flag gathers several buffers; the caller zeroes it). */
typedef struct {
    int n;
} nc_nonfinite_params;
typedef struct {
    nc_buf *x, *flag;
} nc_nonfinite_args;

/* ---- 8c. scene contraction (mip-NeRF 360) ----------------------------------
 * Unbounded space into a ball of radius 2: y = x for |x| <= 1, else
 * y = (2 - 1/|x|) x/|x|, with |x| the Euclidean norm (norm = 2, mip-NeRF
 * 360) or the largest |x_k| (norm = 0, nerfacto's cube).  Points at
 * infinity land on the outer surface along their direction (the signs of
 * their infinite components); NaN anywhere in a point makes all of it NaN.
 * Backward: dx = J^T dy, with J = s I + s'(r) x (dr/dx)^T outside, s(r) =
 * 2/r - 1/r^2, s'(r) = 2/r^3 - 2/r^2; dr/dx = x/r (Euclidean) or sign(x_m)
 * e_m for the first axis m holding the largest |x_k| (cube); inside J = I;
 * a point at infinity gets 0, NaN gets NaN. */
typedef struct {
    int n;    /* points */
    int norm; /* 2: Euclidean ball, 0: L-infinity cube */
} nc_contract_params;
typedef struct {
    nc_buf *x, *y;
} nc_contract_fwd_args;
typedef struct {
    nc_buf *x, *dy, *dx;
} nc_contract_bwd_args;

/* ---- 9. occupancy grid and ray marching --------------------------------------
 * A G^3 grid over the cube box_min + [0, box_size]^3; cell (i, j, k) has
 * index i + G (j + G k) and covers box_min + box_size/G ([i, i+1] x ...).
 * occ_points: probe points for cells first_cell .. first_cell + n_cells - 1,
 *   each at its cell's corner + (u + 0.5) box_size/G per axis, u = Philox
 *   (seed, cell, axis, OCC, step) - 0.5 when jitter, else 0 (the centre).
 * occ_update: density[c] = max(density[c] * decay, sigma[c - first_cell])
 *   (a never-updated cell holds -1 and takes sigma), occ[c] = density[c] >
 *   threshold (int32 0/1; per cell in contracted space, see the params);
 *   cells outside the range are untouched.
 * march: per ray, steps t_k = near + (k + o) dt for t_k < far, o = Philox
 *   (seed, ray, 0, MARCH, step) when jitter, else 0.5; the point o + t_k d in
 *   an occupied cell (outside the box: empty) is a sample, up to max_samples
 *   per ray.  count pass (write = 0): count[r] = samples, visited[r] (may be
 *   NULL) = steps taken; write pass: t and delta (= dt) at start[r] ..  The
 *   caller scans the counts into starts in between (nc_pack_starts).
 *   Positions use only +, * (no division, no contraction), so every device
 *   picks the same cells (the double reference may take the other cell
 *   within float rounding of a face).
 *   Unbounded scenes (contract 1 cube, 2 ball): the grid is over contracted
 *   space (box [-2, 2]^3) and the steps are n_cand candidates k = 0 ..
 *   n_cand - 1 at t_k = the stratified depth of mode lindisp 2 (4) at
 *   s = (k + o) / n_cand, looked up at contract(o + t_k d) (8c); a sample's
 *   delta is t_{k+1} - t_k (last_delta for the last candidate).  The
 *   contraction's division and square root may round differently on
 *   another device (a cell face apart, as above). */
typedef struct {
    int G, first_cell, n_cells, jitter;
    float box_min[3], box_size;
    uint64_t seed;
    uint32_t step;
} nc_occ_points_params;
typedef struct {
    int G, first_cell, n_cells;
    float decay, threshold;
    /* contracted space (1 cube, 2 ball; 0: none): cell c's threshold is
     * threshold x (2 - rho)^2 where its centre lies at contracted radius
     * 1 < rho < 2 (norm of the contraction), the step of marching there
     * being (1 / (2 - rho))^2 as long (4: dt = 2 t^2 ds beyond t = 1) */
    int contract;
    float box_min[3], box_size;
} nc_occ_update_params;
typedef struct {
    nc_buf *sigma, *density, *occ;
} nc_occ_update_args;
typedef struct {
    int n_rays, max_samples, G, write, jitter;
    float box_min[3], cell_scale; /* cell_scale = G / box_size */
    float dt;
    uint64_t seed;
    uint32_t step;
    int contract, n_cand; /* 0: none; 1 cube, 2 ball: n_cand candidates in contracted space */
    float last_delta;
} nc_march_params;
typedef struct {
    nc_buf *origins, *dirs, *near, *far, *occ, *start, *count, *visited, *t, *delta;
} nc_march_args;
/* Exclusive scan of count[n] into start[n]; returns the total. */
long nc_pack_starts(const int32_t *count, int n, int32_t *start);

/* ---- the table ---------------------------------------------------------- */
struct nc_backend {
    const char *name;
    void *impl;
    /* what it computes with, hashed: the device, every kernel's source as
     * built (embedded or from NERFCL_KERNEL_DIR), the build options and
     * tunables; two backends with the same id give the same bits (the
     * ranks of one run must agree on it) */
    uint64_t build_id;
    /* the tunables it runs with and where they came from, one line (benches
     * print it): "GEMM block 8 rows x 2 vectors of 16, ... (tuning file F)" */
    const char *tunables;
    nc_status (*buf_alloc)(nc_backend *be, size_t bytes, nc_buf **out);
    void (*buf_free)(nc_buf *b);
    nc_status (*buf_write)(nc_buf *b, size_t offset, size_t bytes, const void *src);
    nc_status (*buf_read)(nc_buf *b, size_t offset, size_t bytes, void *dst);
    nc_status (*buf_fill0)(nc_buf *b);
    /* A view of bytes [offset, offset + bytes) of parent; offset must be a
     * multiple of view_align.  Free it with buf_free before the parent. */
    nc_status (*buf_view)(nc_buf *parent, size_t offset, size_t bytes, nc_buf **out);
    size_t view_align;
    int fused_mlp; /* nc_mlp runs small graphs through mlp_fused_fwd/bwd (the device's choice) */
    nc_status (*finish)(nc_backend *be);
    void (*destroy)(nc_backend *be);

    nc_status (*encode_fwd)(nc_backend *, const nc_encode_params *, nc_buf *in, nc_buf *out);
    nc_status (*encode_bwd)(nc_backend *, const nc_encode_params *, nc_buf *in, nc_buf *dout,
                            nc_buf *din);
    nc_status (*linear_fwd)(nc_backend *, const nc_linear_params *, const nc_linear_fwd_args *);
    nc_status (*linear_bwd)(nc_backend *, const nc_linear_params *, const nc_linear_bwd_args *);
    nc_status (*rays)(nc_backend *, const nc_rays_params *, const nc_rays_args *);
    nc_status (*rays_bwd)(nc_backend *, const nc_rays_params *, const nc_rays_bwd_args *);
    nc_status (*cam_correct_fwd)(nc_backend *, const nc_cam_correct_params *, const nc_cam_correct_fwd_args *);
    nc_status (*cam_correct_bwd)(nc_backend *, const nc_cam_correct_params *, const nc_cam_correct_bwd_args *);
    nc_status (*sample)(nc_backend *, const nc_sample_params *, const nc_sample_args *);
    nc_status (*points)(nc_backend *, const nc_points_params *, const nc_points_args *);
    nc_status (*points_bwd)(nc_backend *, const nc_points_bwd_params *, const nc_points_bwd_args *);
    nc_status (*composite_fwd)(nc_backend *, const nc_composite_params *,
                               const nc_composite_fwd_args *);
    nc_status (*composite_bwd)(nc_backend *, const nc_composite_params *,
                               const nc_composite_bwd_args *);
    nc_status (*gather_rows)(nc_backend *, const nc_gather_rows_params *, const nc_gather_rows_args *);
    nc_status (*resample)(nc_backend *, const nc_resample_params *, const nc_resample_args *);
    nc_status (*gather)(nc_backend *, const nc_gather_params *, const nc_gather_args *);
    nc_status (*mse)(nc_backend *, const nc_mse_params *, const nc_mse_args *);
    nc_status (*adam)(nc_backend *, const nc_adam_params *, const nc_adam_args *);
    nc_status (*nonfinite)(nc_backend *, const nc_nonfinite_params *, const nc_nonfinite_args *);
    nc_status (*contract_fwd)(nc_backend *, const nc_contract_params *, const nc_contract_fwd_args *);
    nc_status (*contract_bwd)(nc_backend *, const nc_contract_params *, const nc_contract_bwd_args *);
    nc_status (*mlp_fused_fwd)(nc_backend *, const nc_mlp_fused_params *, const nc_mlp_fused_args *);
    nc_status (*mlp_fused_bwd)(nc_backend *, const nc_mlp_fused_params *, const nc_mlp_fused_bwd_args *);
    nc_status (*mlp_fused_grad)(nc_backend *, const nc_mlp_fused_params *, const nc_mlp_fused_grad_args *);
    nc_status (*hash_fwd)(nc_backend *, const nc_hash_params *, const nc_hash_fwd_args *);
    nc_status (*hash_bwd)(nc_backend *, const nc_hash_params *, const nc_hash_bwd_args *);
    nc_status (*hash_dx)(nc_backend *, const nc_hash_params *, const nc_hash_dx_args *);
    nc_status (*occ_points)(nc_backend *, const nc_occ_points_params *, nc_buf *xyz);
    nc_status (*occ_update)(nc_backend *, const nc_occ_update_params *, const nc_occ_update_args *);
    nc_status (*march)(nc_backend *, const nc_march_params *, const nc_march_args *);
};

/* Buffer helpers that dispatch to the buffer's backend. */
void nc_buf_release(nc_buf *b);

/* Backends. */
nc_status nc_ref_backend_create(nc_backend **out);
typedef struct nc_cl_options {
    const char *device;         /* NULL: $NERFCL_DEVICE, else first GPU, else first CPU */
    const char *extra_build;    /* extra OpenCL build options, e.g. -cl-denorms-are-zero */
    size_t wg_override;         /* 0: per-device default; else the 1D work-group size */
    int retune;                 /* 1: time the GEMM blocks now and save the fastest, even where the
                                   tuning file has an entry (nerfcl devices --tune; CPU devices) */
} nc_cl_options;
nc_status nc_cl_backend_create(const nc_cl_options *opt, nc_backend **out);
/* Open the backend named by spec: "ref" or an OpenCL device spec. */
nc_status nc_backend_open(const char *spec, nc_backend **out);
void nc_backend_destroy(nc_backend *be);

#ifdef __cplusplus
}
#endif
#endif
