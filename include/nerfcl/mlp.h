/* A batched MLP as a small graph of fused linear layers.  Each layer reads
 * one or two sources (an external input or an earlier layer's output) and
 * concatenates them, so skip connections and the paper's direction branch
 * are configurations, not code.  Runs on any nc_backend. */
#ifndef NERFCL_MLP_H
#define NERFCL_MLP_H

#include "nerfcl/backend.h"

#ifdef __cplusplus
extern "C" {
#endif

#define NC_MLP_MAX_LAYERS 32
#define NC_MLP_MAX_INPUTS 4
#define NC_MLP_MAX_OUTPUTS 4

/* Source ids: 0..n_inputs-1 are the external inputs, n_inputs + j is layer j's
 * output, -1 is none. */
typedef struct {
    int src[2];
    int out;
    nc_act act;
} nc_mlp_layer;

typedef enum { NC_INIT_TORCH = 0, NC_INIT_GLOROT = 1 } nc_mlp_init;

typedef struct {
    int n_inputs, input_dims[NC_MLP_MAX_INPUTS];
    int n_layers;
    nc_mlp_layer layers[NC_MLP_MAX_LAYERS];
    int n_outputs, outputs[NC_MLP_MAX_OUTPUTS]; /* layer indices */
    nc_mlp_init init;
} nc_mlp_desc;

/* The NeRF network: depth x width ReLU trunk, input re-concatenated before
 * layer skip (paper: depth 8, width 256, skip 5; skip <= 0 for none), then
 * sigma (1, sigma_act) and, with view dependence, a width feature layer,
 * [feature, dir] into one view_width ReLU layer and sigmoid rgb; without it
 * rgb comes from the trunk.  Inputs: 0 = encoded position, 1 = encoded
 * direction (only with view dependence).  Outputs: 0 = sigma, 1 = rgb. */
typedef struct {
    int depth, width, skip, pos_dim, dir_dim, view_dep, view_width;
    nc_act sigma_act;
    int feat_dim;   /* the feature layer's width (0: width, the paper) */
    int view_depth; /* ReLU layers of view_width in the colour branch (0: 1, the paper) */
} nc_nerf_net_config;
nc_status nc_mlp_desc_nerf(const nc_nerf_net_config *c, nc_mlp_desc *out);
/* Validate (sources exist and come earlier, sizes positive). */
nc_status nc_mlp_desc_check(const nc_mlp_desc *d);
/* From JSON text: {"inputs": [63, 27], "layers": [{"in": [0], "out": 256,
 * "act": "relu"}, ...], "outputs": [8, 11], "init": "torch"|"glorot"}; `what`
 * names the source in errors. */
nc_status nc_mlp_desc_from_json(const char *json, const char *what, nc_mlp_desc *out);
int nc_mlp_layer_in_dim(const nc_mlp_desc *d, int layer);
double nc_mlp_flops_fwd(const nc_mlp_desc *d, int n); /* 2 * MACs per batch of n */

typedef struct nc_mlp {
    nc_mlp_desc desc;
    nc_backend *be;
    int max_batch;
    size_t n_params;                       /* floats in the parameter blob */
    size_t w_off[NC_MLP_MAX_LAYERS], b_off[NC_MLP_MAX_LAYERS]; /* float offsets */
    nc_buf *params, *grads;                /* the blobs (Adam runs on them whole) */
    nc_buf *w[NC_MLP_MAX_LAYERS], *b[NC_MLP_MAX_LAYERS];   /* views into params */
    nc_buf *dw[NC_MLP_MAX_LAYERS], *db[NC_MLP_MAX_LAYERS]; /* views into grads */
    nc_buf *act[NC_MLP_MAX_LAYERS];  /* saved layer outputs [max_batch][out] */
    nc_buf *dact[NC_MLP_MAX_LAYERS]; /* gradients of layer outputs (then dz) */
    nc_buf *dinput[NC_MLP_MAX_INPUTS];
    int want_input_grads;
    /* which of dinput[] backward writes (bit s: input s; a bit for a
     * buffer not allocated at create is ignored), all of them after create
     * when wanted; the caller may clear bits between calls for the inputs
     * whose gradient it will not read (the view encoding's, when no camera
     * is refined), so their dx is not computed */
    unsigned input_grads;
    /* the one-kernel forward (backend.h, 4b) when every width is <= 64 and
     * the backend has it ($NERFCL_NO_FUSED=1: layer by layer) */
    int fused;
    /* fused and the backend has mlp_fused_grad ($NERFCL_NO_RECOMPUTE=1: not
     * used): the forward stores only the output layers, and the backward
     * recomputes the rest (one kernel: dz, input and parameter gradients) */
    int recompute;
    nc_mlp_fused_params fused_p;
    nc_buf *fused_tab;
} nc_mlp;

/* Allocate parameters (initialized from seed) and activations for batches up
 * to max_batch rows.  want_input_grads: backward also writes dinput[]. */
nc_status nc_mlp_create(nc_backend *be, const nc_mlp_desc *d, int max_batch, uint64_t seed,
                        int want_input_grads, nc_mlp **out);
void nc_mlp_destroy(nc_mlp *m);
/* Forward on n rows of inputs[i] ([n][input_dims[i]]); outputs in
 * nc_mlp_output(m, k). */
nc_status nc_mlp_forward(nc_mlp *m, nc_buf *const *inputs, int n);
/* the same into rows [row0, row0 + n) of the saved outputs (row0 * 4 * a
 * layer's width a multiple of the backend's view_align) */
nc_status nc_mlp_forward_at(nc_mlp *m, nc_buf *const *inputs, int n, long row0);
nc_buf *nc_mlp_output(nc_mlp *m, int k);
/* The caller writes the gradient of output k here before backward. */
nc_buf *nc_mlp_output_grad(nc_mlp *m, int k);
/* Backward after forward on the same inputs: grads (+)= dL/dparams (accum),
 * and dinput[s] for the bits s of m->input_grads. */
nc_status nc_mlp_backward(nc_mlp *m, nc_buf *const *inputs, int n, int accum);
/* After a forward: keep rows[0..n_rows) of every saved activation, in that
 * order (backend.h, 5b), for a backward over those rows.  The gradient
 * buffers take the gathered rows and the two swap (no extra memory). */
nc_status nc_mlp_keep_rows(nc_mlp *m, nc_buf *rows, int n_rows);
/* Initial parameters on the host (used by create; exposed for tests). */
void nc_mlp_init_params(const nc_mlp *m, uint64_t seed, float *host);

#ifdef __cplusplus
}
#endif
#endif
