/* The scalar reference of every op, in double precision, as the plainest
 * loops.  Written independently of the kernels (kernels/ directory).  The reference backend wraps
 * these (float buffers in, float buffers out); the gradient tests call them
 * directly for central finite differences. */
#ifndef NERFCL_REF_OPS_H
#define NERFCL_REF_OPS_H

#include "nerfcl/backend.h"

double ref_act(nc_act a, double x);
double ref_act_grad_from_y(nc_act a, double y); /* d act / dx, from the output */

void ref_encode_fwd(const nc_encode_params *p, const double *in, double *out);
void ref_encode_bwd(const nc_encode_params *p, const double *in, const double *dout, double *din);
void ref_hash_fwd(const nc_hash_params *p, const double *x, const double *table, double *out);
void ref_occ_points(const nc_occ_points_params *p, double *xyz);
void ref_occ_update(const nc_occ_update_params *p, const double *sigma, double *density, int32_t *occ);
void ref_march(const nc_march_params *p, const float *o, const float *d, const float *near, const float *far,
               const int32_t *occ, const int32_t *start, int32_t *count, int32_t *visited, double *t, double *delta);
void ref_hash_dx(const nc_hash_params *p, const double *x, const double *table, const double *dout, double *dx);
void ref_hash_bwd(const nc_hash_params *p, const double *x, const double *dout, double *dtable);

void ref_linear_fwd(const nc_linear_params *p, const double *x1, const double *x2,
                    const double *w, const double *b, double *y);
typedef struct {
    int dy_is_dz;
    const double *dx_y[2]; /* NULL: no epilogue */
    nc_act dx_act[2];
} ref_linear_bwd_opts;
void ref_linear_bwd(const nc_linear_params *p, const double *x1, const double *x2,
                    const double *w, const double *y, const double *dy, double *dz, double *dx1,
                    double *dx2, double *dw, double *db, int accum_dx1, int accum_dx2,
                    int accum_dw, const ref_linear_bwd_opts *opt /* may be NULL */);

void ref_ray_one(const nc_rays_params *p, const double *c, uint32_t px, uint32_t py, double o[3], double d[3],
                 double viewdir[3]);
void ref_rays_bwd(const nc_rays_params *p, const double *cams, const uint32_t *pix, const double *g_o,
                  const double *g_d, const double *g_v, double *g_cams);
void ref_cam_correct_fwd(const nc_cam_correct_params *p, const double *base, const double *corr, double *cams);
void ref_cam_correct_bwd(const nc_cam_correct_params *p, const double *base, const double *corr, const double *g_cams,
                         double *g_corr);
void ref_rays(const nc_rays_params *p, const double *cams, const uint32_t *pix_in,
              double *origins, double *dirs, double *near, double *far, uint32_t *pix_out, double *viewdir);
void ref_sample(const nc_sample_params *p, const double *near, const double *far, double *t,
                double *delta, int32_t *start, int32_t *count);
void ref_points_bwd(const nc_points_bwd_params *p, const double *dirs, const int32_t *start, const int32_t *count,
                    const double *t, const double *g_xyz, const double *g_viewdir, const double *ray_viewdir,
                    double *g_origins, double *g_dirs, double *g_ray_viewdir);
void ref_points(const nc_points_params *p, const double *origins, const double *dirs,
                const int32_t *start, const int32_t *count, const double *t, double *xyz,
                double *viewdir, const double *ray_viewdir);
void ref_composite_fwd(const nc_composite_params *p, const int32_t *start, const int32_t *count,
                       const double *sigma, const double *rgb, const double *delta,
                       const double *t, const double *bg, double *out_rgb, double *out_acc,
                       double *out_depth, double *weights, int32_t *live);
void ref_composite_fwd_state(const nc_composite_params *p, const int32_t *start, const int32_t *count,
                             const double *sigma, const double *rgb, const double *delta, const double *t,
                             const double *bg, double *out_rgb, double *out_acc, double *out_depth,
                             double *weights, int32_t *live, double *state);
/* backend.h, 5b */
void ref_gather_rows(const nc_gather_rows_params *p, const int32_t *rows, const double *src, double *dst);
void ref_composite_bwd(const nc_composite_params *p, const int32_t *start, const int32_t *count,
                       const double *sigma, const double *rgb, const double *delta,
                       const double *t, const double *bg, const double *g_rgb,
                       const double *g_acc, const double *g_depth, double *d_sigma,
                       double *d_rgb);
void ref_resample(const nc_resample_params *p, const double *t_coarse, const double *w_coarse,
                  const double *u, double *t_out, double *delta_out);
void ref_gather(const nc_gather_params *p, const double *images, const uint32_t *pix,
                double *target, double *bg_out);
void ref_mse(const nc_mse_params *p, const double *pred, const double *target, double *loss,
             double *grad);
/* COLMAP's FULL_OPENCV distortion (k: k1 k2 p1 p2 k3 k4 k5 k6) and its inverse */
void ref_distort(const double *k, double u, double v, double *ud, double *vd);
void ref_undistort(const double *k, double ud, double vd, double *u, double *v);
/* the small MLP, layer by layer (backend.h, 4b): x the inputs, y[j] layer j's output */
void ref_mlp_fused_fwd(const nc_mlp_fused_params *p, const double *w, const double *const *x, double **y);
void ref_mlp_fused_bwd(const nc_mlp_fused_params *p, const double *w, const double *const *y, double **d,
                       double **gx, int out_mask);
/* its parameter gradients (backend.h, mlp_fused_grad): the forward, the
 * backward from dy[j] (the output layers'), and every layer's
 * dW = sum_r dz^T x, db = sum_r dz added into g (params' layout) */
void ref_mlp_fused_grad(const nc_mlp_fused_params *p, const double *w, const double *const *x,
                        const double *const *dy, double **gx, int out_mask, double *g);
int ref_any_nonfinite(const float *x, int n);
void ref_contract_fwd(const nc_contract_params *p, const double *x, double *y);
/* the stratified depth at s in [0, 1) of a ray from near to far (linear; lindisp 1:
 * in disparity; 2: mip-NeRF 360's g(t)), in double */
double ref_depth_at(int lindisp, double near, double far, double s);
void ref_contract_bwd(const nc_contract_params *p, const double *x, const double *dy, double *dx);
void ref_adam(const nc_adam_params *p, double *param, const double *grad, double *m, double *v);

#endif
