/* Data-parallel training across processes (src/dist/): the few collective
 * operations the trainer needs, behind a table so the model and the
 * application layer never see MPI.  A plain run has no nc_dist (NULL); a run
 * under mpirun gets one from nc_dist_open (src/dist/dist_mpi.c, built when
 * meson finds MPI).
 *
 * The reduction is ordered, not MPI_Allreduce: every rank renders whole
 * passes of the global batch (nc_nerf_config.chunk rays each), sends each
 * pass's gradients, and every rank adds them in pass order, as one process
 * adds its passes; so any rank count gives a plain run's bits. */
#ifndef NERFCL_DIST_H
#define NERFCL_DIST_H

#include <stddef.h>
#include <stdint.h>

#include "nerfcl/status.h"

#ifdef __cplusplus
extern "C" {
#endif

/* the most ranks a run takes (callers keep lens[] of this size) */
#define NC_DIST_MAX_RANKS 1024

typedef struct nc_dist nc_dist;
struct nc_dist {
    int rank, size;
    const char *what; /* "mpi" (processes) or "devices" (threads, one per OpenCL device) */
    /* every rank's bytes, concatenated in rank order, to every rank:
     * *recv (malloc'd, the caller frees) and each rank's length in
     * lens[size] */
    nc_status (*allgather)(nc_dist *d, const void *send, size_t bytes, void **recv, size_t *lens);
    /* root's bytes to every rank */
    nc_status (*bcast)(nc_dist *d, void *buf, size_t bytes, int root);
    nc_status (*barrier)(nc_dist *d);
    /* ends every rank (a failure one rank alone saw) */
    void (*abort)(nc_dist *d, int code);
    void (*close)(nc_dist *d);
    void *impl;
    /* what the reduction spent, totals since the start (nerf.c adds) */
    double t_compute, t_wait, t_exchange; /* seconds: passes; the barrier; gather + sums */
    double bytes_sent, bytes_dense;       /* this rank's: sent; had every block gone dense */
    double blocks, blocks_sparse;         /* hash-grid blocks sent, of them sparse */
    double slots, touched;                /* hash-table slots in those blocks, of them nonzero */
    long steps;
};

/* 1 when this process was started by an MPI launcher (mpirun / srun: its
 * environment says so); a plain run never initialises MPI */
int nc_dist_launched(void);
/* MPI_Init and the world communicator; NC_ERR_INVALID when nerfcl was
 * built without MPI */
nc_status nc_dist_open(int *argc, char ***argv, nc_dist **out);
/* available in this build */
int nc_dist_built(void);
/* n ranks that are threads of this process (one per OpenCL device):
 * ranks[n], each closed by its own thread (src/dist/dist_threads.c).
 * serialize: the ranks share a device and take turns on it: each thread
 * calls nc_dist_threads_enter before its first OpenCL call and _leave after
 * its last (collectives hand the turn on) */
nc_status nc_dist_threads(int n, int serialize, nc_dist **ranks);
void nc_dist_threads_enter(nc_dist *d);
void nc_dist_threads_leave(nc_dist *d);

#ifdef __cplusplus
}
#endif
#endif
