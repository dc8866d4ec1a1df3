/* The one list of backend ops that have a descriptor (src/ops/op_desc.c
 * defines op_NAME for each).  It builds nc_op_descs[], and tests/meson.build
 * reads this file to make one `ops-NAME` test per line, so an op added here
 * is tested and an op missing here fails `ops-list` (test_ops --expect
 * compares the descriptors' names with meson's list).  One X(name) a line. */
#ifndef NERFCL_OP_LIST_H
#define NERFCL_OP_LIST_H

#define NC_OP_LIST(X) \
X(encode_fwd) \
X(encode_bwd) \
X(linear_fwd) \
X(linear_bwd) \
X(rays) \
X(rays_bwd) \
X(cam_correct_fwd) \
X(cam_correct_bwd) \
X(sample) \
X(points) \
X(points_bwd) \
X(composite_fwd) \
X(composite_bwd) \
X(gather_rows) \
X(resample) \
X(gather) \
X(mse) \
X(adam) \
X(nonfinite) \
X(contract_fwd) \
X(contract_bwd) \
X(mlp_fused_fwd) \
X(mlp_fused_bwd) \
X(mlp_fused_grad) \
X(hash_fwd) \
X(hash_bwd) \
X(hash_dx) \
X(occ_points) \
X(occ_update) \
X(march)

#endif
