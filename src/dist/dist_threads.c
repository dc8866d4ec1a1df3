/* nc_dist across threads of one process (include/nerfcl/dist.h): one rank
 * per OpenCL device (`nerfcl train --device A,B,...`), the same ordered
 * reduction as across MPI ranks.  Collectives meet at a generation barrier:
 * each rank posts its bytes, all wait, each copies what it needs, all wait
 * again before the slots are reused.  Ranks that share one device take
 * turns (serialize): a rank runs only while it holds the device's turn,
 * which it gives up while it waits in a collective; PoCL 3.1 asserted in its
 * kernel cache (pocl_release_dlhandle_cache) with three contexts on its CPU
 * device running at once, and ranks sharing a device gain nothing from
 * overlapping anyway. */
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "nerfcl/dist.h"

typedef struct {
    pthread_mutex_t mu;
    pthread_cond_t cv;
    pthread_mutex_t turn; /* serialize: the device's turn, released while a rank waits in a collective */
    int serialize;
    int n, arrived;
    unsigned long gen;
    const void **ptr; /* each rank's posted bytes */
    size_t *len;
    int refs;
} shared;

typedef struct {
    shared *sh;
} rank_impl;

static void wait_all(shared *sh)
{
    if (sh->serialize)
        pthread_mutex_unlock(&sh->turn);
    pthread_mutex_lock(&sh->mu);
    unsigned long g = sh->gen;
    if (++sh->arrived == sh->n) {
        sh->arrived = 0;
        sh->gen++;
        pthread_cond_broadcast(&sh->cv);
    } else
        while (g == sh->gen)
            pthread_cond_wait(&sh->cv, &sh->mu);
    pthread_mutex_unlock(&sh->mu);
    if (sh->serialize)
        pthread_mutex_lock(&sh->turn);
}

void nc_dist_threads_enter(nc_dist *d)
{
    shared *sh = ((rank_impl *)d->impl)->sh;
    if (sh->serialize)
        pthread_mutex_lock(&sh->turn);
}

void nc_dist_threads_leave(nc_dist *d)
{
    shared *sh = ((rank_impl *)d->impl)->sh;
    if (sh->serialize)
        pthread_mutex_unlock(&sh->turn);
}

static shared *sh_of(nc_dist *d) { return ((rank_impl *)d->impl)->sh; }

static nc_status t_allgather(nc_dist *d, const void *send, size_t bytes, void **recv, size_t *lens)
{
    shared *sh = sh_of(d);
    sh->ptr[d->rank] = send;
    sh->len[d->rank] = bytes;
    wait_all(sh);
    size_t total = 0;
    for (int r = 0; r < sh->n; r++)
        total += lens[r] = sh->len[r];
    unsigned char *out = malloc(total ? total : 1);
    if (out)
        for (int r = 0, o = 0; r < sh->n; o += (int)sh->len[r], r++)
            memcpy(out + o, sh->ptr[r], sh->len[r]);
    wait_all(sh); /* every rank has copied before any reuses its buffer */
    *recv = out;
    return out ? NC_OK : nc_set_error(NC_ERR_NOMEM, "out of host memory");
}

static nc_status t_bcast(nc_dist *d, void *buf, size_t bytes, int root)
{
    shared *sh = sh_of(d);
    if (d->rank == root)
        sh->ptr[root] = buf;
    wait_all(sh);
    if (d->rank != root)
        memcpy(buf, sh->ptr[root], bytes);
    wait_all(sh);
    return NC_OK;
}

static nc_status t_barrier(nc_dist *d)
{
    wait_all(sh_of(d));
    return NC_OK;
}

static void t_abort(nc_dist *d, int code)
{
    (void)d;
    fflush(stdout);
    fflush(stderr);
    _exit(code); /* the other devices' threads wait in a collective: the process ends */
}

static void t_close(nc_dist *d)
{
    shared *sh = sh_of(d);
    pthread_mutex_lock(&sh->mu);
    int last = --sh->refs == 0;
    pthread_mutex_unlock(&sh->mu);
    if (last) {
        pthread_mutex_destroy(&sh->mu);
        pthread_mutex_destroy(&sh->turn);
        pthread_cond_destroy(&sh->cv);
        free(sh->ptr);
        free(sh->len);
        free(sh);
    }
    free(d->impl);
    free(d);
}

nc_status nc_dist_threads(int n, int serialize, nc_dist **ranks)
{
    shared *sh = calloc(1, sizeof *sh);
    if (!sh || !(sh->ptr = calloc((size_t)n, sizeof *sh->ptr)) || !(sh->len = calloc((size_t)n, sizeof *sh->len))) {
        if (sh)
            free(sh->ptr);
        free(sh);
        return nc_set_error(NC_ERR_NOMEM, "out of host memory");
    }
    pthread_mutex_init(&sh->mu, NULL);
    pthread_mutex_init(&sh->turn, NULL);
    pthread_cond_init(&sh->cv, NULL);
    sh->n = n;
    sh->serialize = serialize;
    for (int r = 0; r < n; r++) {
        nc_dist *d = calloc(1, sizeof *d);
        rank_impl *im = calloc(1, sizeof *im);
        if (!d || !im) { /* (a few bytes at start: the ranks made so far leak with the process's end) */
            free(d);
            free(im);
            return nc_set_error(NC_ERR_NOMEM, "out of host memory");
        }
        im->sh = sh;
        d->rank = r;
        d->size = n;
        d->impl = im;
        d->what = "devices";
        d->allgather = t_allgather;
        d->bcast = t_bcast;
        d->barrier = t_barrier;
        d->abort = t_abort;
        d->close = t_close;
        sh->refs++;
        ranks[r] = d;
    }
    return NC_OK;
}
