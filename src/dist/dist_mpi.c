/* nc_dist on MPI (include/nerfcl/dist.h).  Built with MPI when meson finds
 * it (NERFCL_MPI); without it nc_dist_open refuses and nerfcl runs as one
 * process.  Only byte collectives are used: the sums themselves are the
 * caller's, in a fixed order. */
#include <stdlib.h>
#include <string.h>

#include "nerfcl/dist.h"
#include "nerfcl/env.h"

int nc_dist_launched(void) { return nc_env_read().mpi_rank >= 0; }

#ifdef NERFCL_MPI
#include <mpi.h>

int nc_dist_built(void) { return 1; }

static nc_status mpi_fail(int rc, const char *what)
{
    char msg[MPI_MAX_ERROR_STRING] = "";
    int len = 0;
    MPI_Error_string(rc, msg, &len);
    return nc_set_error(NC_ERR_IO, "MPI %s: %s", what, msg);
}

static nc_status d_allgather(nc_dist *d, const void *send, size_t bytes, void **recv, size_t *lens)
{
    *recv = NULL;
    if (bytes > (size_t)1 << 30)
        return nc_set_error(NC_ERR_INVALID, "MPI allgather: %zu bytes from one rank is more than 1 GiB", bytes);
    unsigned long long mine = bytes, *all = malloc(sizeof *all * (size_t)d->size);
    int *cnt = malloc(sizeof *cnt * (size_t)d->size), *off = malloc(sizeof *off * (size_t)d->size);
    nc_status s = all && cnt && off ? NC_OK : nc_set_error(NC_ERR_NOMEM, "out of host memory");
    int rc = MPI_SUCCESS;
    if (s == NC_OK && (rc = MPI_Allgather(&mine, 1, MPI_UNSIGNED_LONG_LONG, all, 1, MPI_UNSIGNED_LONG_LONG,
                                          MPI_COMM_WORLD)) != MPI_SUCCESS)
        s = mpi_fail(rc, "allgather");
    size_t total = 0;
    for (int r = 0; s == NC_OK && r < d->size; r++) {
        if (total + all[r] > (size_t)INT32_MAX) {
            s = nc_set_error(NC_ERR_INVALID, "MPI allgather: more than 2 GiB in all");
            break;
        }
        lens[r] = (size_t)all[r];
        off[r] = (int)total;
        cnt[r] = (int)all[r];
        total += all[r];
    }
    if (s == NC_OK && !(*recv = malloc(total ? total : 1)))
        s = nc_set_error(NC_ERR_NOMEM, "out of host memory");
    if (s == NC_OK && (rc = MPI_Allgatherv(send, (int)bytes, MPI_BYTE, *recv, cnt, off, MPI_BYTE, MPI_COMM_WORLD)) !=
                          MPI_SUCCESS)
        s = mpi_fail(rc, "allgatherv");
    if (s != NC_OK) {
        free(*recv);
        *recv = NULL;
    }
    free(all);
    free(cnt);
    free(off);
    return s;
}

static nc_status d_bcast(nc_dist *d, void *buf, size_t bytes, int root)
{
    (void)d;
    int rc = MPI_Bcast(buf, (int)bytes, MPI_BYTE, root, MPI_COMM_WORLD);
    return rc == MPI_SUCCESS ? NC_OK : mpi_fail(rc, "bcast");
}

static nc_status d_barrier(nc_dist *d)
{
    (void)d;
    int rc = MPI_Barrier(MPI_COMM_WORLD);
    return rc == MPI_SUCCESS ? NC_OK : mpi_fail(rc, "barrier");
}

static void d_abort(nc_dist *d, int code)
{
    (void)d;
    MPI_Abort(MPI_COMM_WORLD, code);
}

static void d_close(nc_dist *d)
{
    MPI_Finalize();
    free(d);
}

nc_status nc_dist_open(int *argc, char ***argv, nc_dist **out)
{
    *out = NULL;
    int rc = MPI_Init(argc, argv);
    if (rc != MPI_SUCCESS)
        return mpi_fail(rc, "init");
    /* errors come back as codes (each one a message), not an abort from inside MPI */
    MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
    nc_dist *d = calloc(1, sizeof *d);
    if (!d) {
        MPI_Finalize();
        return nc_set_error(NC_ERR_NOMEM, "out of host memory");
    }
    MPI_Comm_rank(MPI_COMM_WORLD, &d->rank);
    MPI_Comm_size(MPI_COMM_WORLD, &d->size);
    d->what = "mpi";
    d->allgather = d_allgather;
    d->bcast = d_bcast;
    d->barrier = d_barrier;
    d->abort = d_abort;
    d->close = d_close;
    *out = d;
    return NC_OK;
}
#else
int nc_dist_built(void) { return 0; }

nc_status nc_dist_open(int *argc, char ***argv, nc_dist **out)
{
    (void)argc, (void)argv;
    *out = NULL;
    return nc_set_error(NC_ERR_INVALID, "started by an MPI launcher, but this nerfcl was built without MPI "
                        "(apt-get install libopenmpi-dev, then meson setup --reconfigure)");
}
#endif
