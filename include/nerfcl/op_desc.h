/* One descriptor per op, shared by the kernel-vs-reference tests and the
 * bench (CLBlast/ggml style): how to build an input case for a shape, how to
 * run the op on a backend, its flops and bytes, and each output's tolerance. */
#ifndef NERFCL_OP_DESC_H
#define NERFCL_OP_DESC_H

#include "nerfcl/backend.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef enum { NC_F32 = 0, NC_I32 = 1, NC_U32 = 2 } nc_dtype;
typedef enum { NC_IN = 0, NC_OUT = 1, NC_INOUT = 2 } nc_role;

typedef struct {
    const char *name;
    nc_dtype type;
    nc_role role;
    size_t count;  /* elements */
    void *host;    /* IN/INOUT: the input values; 4-byte elements */
    double atol, rtol, nmse; /* for OUT/INOUT: |a-b| <= atol + rtol|b|, NMSE bound */
} nc_tensor;

/* Generic shape: meaning of d[] per op (see each descriptor's shape_doc). */
typedef struct {
    int d[7];
} nc_shape;

#define NC_CASE_MAX_T 16
#define NC_OP_MAX_SHAPES 16

struct nc_op_desc;
typedef struct nc_op_case {
    const struct nc_op_desc *op;
    nc_shape shape;
    int n_t;
    nc_tensor t[NC_CASE_MAX_T];
    union {
        nc_encode_params encode;
        nc_linear_params linear;
        nc_rays_params rays;
        nc_cam_correct_params cam_correct;
        nc_sample_params sample;
        nc_points_params points;
        nc_points_bwd_params points_bwd;
        nc_composite_params composite;
        nc_gather_rows_params gather_rows;
        nc_resample_params resample;
        nc_gather_params gather;
        nc_mse_params mse;
        nc_adam_params adam;
        nc_nonfinite_params nonfinite;
        nc_contract_params contract;
        nc_mlp_fused_params fused;
        nc_hash_params hash;
        nc_occ_points_params occ_points;
        nc_occ_update_params occ_update;
        nc_march_params march;
    } p;
} nc_op_case;

typedef struct nc_op_desc {
    const char *name;
    const char *shape_doc;
    int n_test_shapes;
    nc_shape test_shapes[NC_OP_MAX_SHAPES];
    nc_shape bench_shape;
    nc_status (*setup)(nc_op_case *c, const nc_shape *s, uint64_t seed);
    /* bufs[i] holds tensor i on the backend */
    nc_status (*run)(nc_backend *be, nc_op_case *c, nc_buf **bufs);
    double (*flops)(const nc_shape *s);
    double (*bytes)(const nc_shape *s);
} nc_op_desc;

extern const nc_op_desc *const nc_op_descs[]; /* NULL-terminated */
void nc_op_case_free(nc_op_case *c);
/* Human-readable shape, e.g. "n=93 k1=63 k2=0 out=256 act=relu". */
void nc_op_shape_str(const nc_op_case *c, char *buf, size_t n);

/* Test-input helper: uniform in [lo, hi) from Philox(seed, tensor, index). */
void nc_fill_uniform(float *x, size_t n, uint64_t seed, uint32_t stream, float lo, float hi);

#ifdef __cplusplus
}
#endif
#endif
