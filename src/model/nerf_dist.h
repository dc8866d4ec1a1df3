/* The ordered gradient reduction across ranks (include/nerfcl/dist.h):
 * nerf.c's training step renders this rank's passes, packs each pass's
 * gradients right after its backward, and reduces once all are packed. */
#ifndef NC_MODEL_NERF_DIST_H
#define NC_MODEL_NERF_DIST_H
#include "nerfcl/dist.h"
#include "nerfcl/nerf.h"

/* start of a step: the send buffer emptied, the stats' values kept */
nc_status nc_nerf_dist_begin(nc_nerf *n);
/* after pass's backward (run with accum 0): its gradients, losses and
 * marching counts appended to the send buffer; coarse_empty: the coarse
 * net had no samples (its backward added nothing) */
nc_status nc_nerf_dist_pack(nc_nerf *n, int pass, int coarse_empty);
/* every rank's passes to every rank, added in pass order into the
 * gradient buffers, the loss slots and the marching counts */
nc_status nc_nerf_dist_reduce(nc_nerf *n);
void nc_nerf_dist_free(nc_nerf *n);
/* seconds, monotonic (the reduction's timings) */
double nc_nerf_dist_clock(void);
#endif
