/* The ordered gradient reduction across ranks (nerf_dist.h).
 *
 * One process adds its passes' gradients on the device: pass 0 writes,
 * pass p > 0 adds (g = g + P_p, one float add per element, in every
 * kernel's accumulate epilogue), and a pass whose coarse net had no samples
 * adds nothing.  Here each rank renders whole passes with accumulation off,
 * so a pass's buffers hold its own P_p; they travel, and every rank repeats
 * exactly those float adds in pass order on the host.  The result is the
 * one process's, bit for bit, for any rank count and arrival order.
 *
 * A pass record: u32 pass, f32 coarse loss, f32 fine loss, f64 x 3 marching
 * counts (samples, visited cells, rays), then one block per gradient buffer
 * in a fixed order (each parameter set's of the nets, then the cameras'):
 * u8 kind (0 dense: count floats; 1 sparse: u32 nnz, then nnz x (u32
 * index, f32 value); 2 absent: nothing added), u32 count.  A hash grid's
 * block goes sparse when that is smaller: a pass touches a fraction of the
 * table.  Sparse is exact: the fixed-point finish never writes -0, so the
 * skipped zeros are +0 and g + 0 = g. */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "nerf_dist.h"

#define MAX_BLOCKS (NC_NERF_MAX_SETS + 1)

typedef struct {
    unsigned char *send;
    size_t len, cap;
    float *acc[MAX_BLOCKS]; /* the sums, per block */
    size_t acc_n[MAX_BLOCKS];
    float *tmp;             /* one block read back */
    uint32_t *idx;          /* sparse indices */
    size_t tmp_n;
    double st0[3], last[3]; /* marching counts at the step's start; at the last pack */
} dist_state;

typedef struct {
    nc_buf *buf;
    size_t count;
    int net;    /* 0 coarse, 1 fine, -1 the cameras */
    size_t seg; /* a hash grid: each level's slice (T x feats) dense or sparse on its own; else count */
} block;

double nc_nerf_dist_clock(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* the step's gradient buffers, in the fixed order */
static int blocks(const nc_nerf *n, block *b)
{
    int nb = 0;
    for (int k = 0; k < n->n_sets; k++) {
        const nc_nerf_param_set *ps = &n->sets[k];
        for (int j = 0; j < 2; j++) {
            const nc_mlp *m = j ? n->fine : n->coarse;
            int grid = ps->grad == n->net[j].grid.grad && ps->grad;
            if ((m && ps->grad == m->grads) || grid)
                b[nb++] = (block){ps->grad, ps->count, j,
                                  grid ? ((size_t)1 << n->hash.log2_size) * (size_t)n->hash.feats : ps->count};
        }
    }
    if (n->cam_active)
        b[nb++] = (block){n->g_cams, (size_t)n->n_cams * NC_CAM_FLOATS, -1, (size_t)n->n_cams * NC_CAM_FLOATS};
    return nb;
}

static dist_state *state(nc_nerf *n)
{
    if (!n->dist_state)
        n->dist_state = calloc(1, sizeof(dist_state));
    return n->dist_state;
}

static nc_status reserve(dist_state *st, size_t bytes)
{
    if (st->len + bytes <= st->cap)
        return NC_OK;
    size_t cap = st->cap ? st->cap : 1 << 16;
    while (cap < st->len + bytes)
        cap *= 2;
    unsigned char *q = realloc(st->send, cap);
    if (!q)
        return nc_set_error(NC_ERR_NOMEM, "out of host memory");
    st->send = q;
    st->cap = cap;
    return NC_OK;
}

static nc_status put(dist_state *st, const void *p, size_t bytes)
{
    NC_CHECK(reserve(st, bytes));
    memcpy(st->send + st->len, p, bytes);
    st->len += bytes;
    return NC_OK;
}

void nc_nerf_dist_passes(const nc_nerf *n, int rank, int *first, int *end)
{
    int P = n->n_passes, N = n->dist ? n->dist->size : 1;
    *first = (int)((long)rank * P / N);
    *end = (int)((long)(rank + 1) * P / N);
}

nc_status nc_nerf_dist_begin(nc_nerf *n)
{
    dist_state *st = state(n);
    if (!st)
        return nc_set_error(NC_ERR_NOMEM, "out of host memory");
    st->len = 0;
    double s[3] = {n->stat_samples, n->stat_visited, n->stat_rays};
    memcpy(st->st0, s, sizeof s);
    memcpy(st->last, s, sizeof s);
    return NC_OK;
}

static nc_status scratch(dist_state *st, size_t count)
{
    if (count <= st->tmp_n)
        return NC_OK;
    free(st->tmp);
    free(st->idx);
    st->tmp = malloc(4 * count);
    st->idx = malloc(4 * count);
    st->tmp_n = st->tmp && st->idx ? count : 0;
    return st->tmp_n ? NC_OK : nc_set_error(NC_ERR_NOMEM, "out of host memory");
}

nc_status nc_nerf_dist_pack(nc_nerf *n, int pass, int coarse_empty)
{
    dist_state *st = state(n);
    nc_dist *d = n->dist;
    nc_backend *be = n->be;
    uint32_t p32 = (uint32_t)pass;
    float loss[2] = {0, 0};
    NC_CHECK(be->buf_read(n->net[0].loss_slot[pass], 0, 4, &loss[0]));
    if (n->cfg.n_fine)
        NC_CHECK(be->buf_read(n->net[1].loss_slot[pass], 0, 4, &loss[1]));
    double now[3] = {n->stat_samples, n->stat_visited, n->stat_rays}, delta[3];
    for (int i = 0; i < 3; i++)
        delta[i] = now[i] - st->last[i], st->last[i] = now[i];
    NC_CHECK(put(st, &p32, 4));
    NC_CHECK(put(st, loss, 8));
    NC_CHECK(put(st, delta, 24));
    block b[MAX_BLOCKS];
    int nb = blocks(n, b);
    for (int j = 0; j < nb; j++) {
        int absent = pass > 0 && coarse_empty && b[j].net == 0; /* one process adds nothing here */
        if (!absent) {
            NC_CHECK(scratch(st, b[j].count));
            NC_CHECK(be->buf_read(b[j].buf, 0, 4 * b[j].count, st->tmp));
        }
        for (size_t s0 = 0; s0 < b[j].count; s0 += b[j].seg) {
            uint32_t cnt = (uint32_t)(b[j].count - s0 < b[j].seg ? b[j].count - s0 : b[j].seg), nnz = 0;
            uint8_t kind = absent ? 2 : 0;
            const float *v = st->tmp + s0;
            d->bytes_dense += 5.0 + 4.0 * cnt;
            if (!absent && b[j].seg < b[j].count) { /* a hash level: the slots this pass touched */
                for (uint32_t i = 0; i < cnt; i++)
                    if (v[i] != 0.0f || signbit(v[i])) /* a -0 travels: it is not g + 0 */
                        st->idx[nnz++] = i;
                d->blocks++;
                d->slots += cnt, d->touched += nnz;
                if (8.0 * nnz + 4 < 4.0 * cnt)
                    kind = 1, d->blocks_sparse++;
            }
            size_t bytes = 5 + (kind == 0 ? 4 * (size_t)cnt : kind == 1 ? 4 + 8 * (size_t)nnz : 0);
            NC_CHECK(reserve(st, bytes));
            unsigned char *w = st->send + st->len;
            w[0] = kind;
            memcpy(w + 1, &cnt, 4);
            if (kind == 0)
                memcpy(w + 5, v, 4 * (size_t)cnt);
            else if (kind == 1) {
                memcpy(w + 5, &nnz, 4);
                for (uint32_t e = 0; e < nnz; e++) {
                    memcpy(w + 9 + 8 * (size_t)e, &st->idx[e], 4);
                    memcpy(w + 13 + 8 * (size_t)e, &v[st->idx[e]], 4);
                }
            }
            st->len += bytes;
            d->bytes_sent += (double)bytes;
        }
    }
    d->bytes_dense += 36, d->bytes_sent += 36;
    return NC_OK;
}

/* a bounds-checked reader of the gathered bytes */
typedef struct {
    const unsigned char *p, *end;
} reader;
static int take(reader *r, void *dst, size_t bytes)
{
    if ((size_t)(r->end - r->p) < bytes)
        return 0;
    memcpy(dst, r->p, bytes);
    r->p += bytes;
    return 1;
}

/* one segment of pass into g[cnt]: pass 0 writes, the others add */
static nc_status add_segment(reader *r, int pass, int j, float *g, uint32_t cnt)
{
    uint8_t kind;
    uint32_t c, nnz;
    if (!take(r, &kind, 1) || !take(r, &c, 4) || c != cnt || kind > 2 || (kind == 2 && pass == 0))
        return nc_set_error(NC_ERR_PARSE, "MPI: pass %d: gradient block %d malformed", pass, j);
    if (kind == 2)
        return NC_OK;
    if (kind == 0) {
        if ((size_t)(r->end - r->p) < 4 * (size_t)cnt)
            return nc_set_error(NC_ERR_PARSE, "MPI: pass %d: gradient block %d short", pass, j);
        const unsigned char *q = r->p;
        if (pass == 0)
            memcpy(g, q, 4 * (size_t)cnt);
        else
            for (uint32_t i = 0; i < cnt; i++) {
                float v;
                memcpy(&v, q + 4 * (size_t)i, 4);
                g[i] = g[i] + v;
            }
        r->p += 4 * (size_t)cnt;
        return NC_OK;
    }
    if (!take(r, &nnz, 4) || nnz > cnt || (size_t)(r->end - r->p) < 8 * (size_t)nnz)
        return nc_set_error(NC_ERR_PARSE, "MPI: pass %d: sparse block %d malformed", pass, j);
    if (pass == 0)
        memset(g, 0, 4 * (size_t)cnt);
    for (uint32_t e = 0; e < nnz; e++) {
        uint32_t i;
        float v;
        memcpy(&i, r->p, 4);
        memcpy(&v, r->p + 4, 4);
        r->p += 8;
        if (i >= cnt)
            return nc_set_error(NC_ERR_PARSE, "MPI: pass %d: sparse block %d malformed", pass, j);
        g[i] = pass == 0 ? v : g[i] + v;
    }
    return NC_OK;
}

nc_status nc_nerf_dist_reduce(nc_nerf *n)
{
    dist_state *st = state(n);
    nc_dist *d = n->dist;
    nc_backend *be = n->be;
    double t0 = nc_nerf_dist_clock();
    NC_CHECK(d->barrier(d)); /* the time here is waiting for the slowest rank */
    double t1 = nc_nerf_dist_clock();
    block b[MAX_BLOCKS];
    int nb = blocks(n, b);
    for (int j = 0; j < nb; j++) {
        NC_CHECK(scratch(st, b[j].count));
        if (st->acc_n[j] != b[j].count) {
            free(st->acc[j]);
            st->acc_n[j] = 0;
            if (!(st->acc[j] = malloc(4 * b[j].count)))
                return nc_set_error(NC_ERR_NOMEM, "out of host memory");
            st->acc_n[j] = b[j].count;
        }
    }
    void *all = NULL;
    size_t lens[NC_DIST_MAX_RANKS];
    if (d->size > NC_DIST_MAX_RANKS)
        return nc_set_error(NC_ERR_INVALID, "MPI: %d ranks is more than %d", d->size, NC_DIST_MAX_RANKS);
    NC_CHECK(d->allgather(d, st->send, st->len, &all, lens));
    reader r = {all, (const unsigned char *)all};
    for (int k = 0; k < d->size; k++)
        r.end += lens[k];
    nc_status s = NC_OK;
    double stat[3];
    memcpy(stat, st->st0, sizeof stat);
    float *loss = malloc(8 * (size_t)n->n_passes);
    if (!loss)
        s = nc_set_error(NC_ERR_NOMEM, "out of host memory");
    for (int pass = 0; s == NC_OK && pass < n->n_passes; pass++) {
        uint32_t p32;
        double delta[3];
        if (!take(&r, &p32, 4) || p32 != (uint32_t)pass || !take(&r, &loss[2 * pass], 8) || !take(&r, delta, 24)) {
            s = nc_set_error(NC_ERR_PARSE, "MPI: pass %d missing from the ranks' gradients", pass);
            break;
        }
        for (int i = 0; i < 3; i++)
            stat[i] += delta[i];
        for (int j = 0; s == NC_OK && j < nb; j++)
            for (size_t s0 = 0; s == NC_OK && s0 < b[j].count; s0 += b[j].seg)
                s = add_segment(&r, pass, j, st->acc[j] + s0,
                                (uint32_t)(b[j].count - s0 < b[j].seg ? b[j].count - s0 : b[j].seg));
    }
    if (s == NC_OK && r.p != r.end)
        s = nc_set_error(NC_ERR_PARSE, "MPI: %zu bytes past the last pass", (size_t)(r.end - r.p));
    for (int j = 0; s == NC_OK && j < nb; j++)
        s = be->buf_write(b[j].buf, 0, 4 * b[j].count, st->acc[j]);
    for (int pass = 0; s == NC_OK && pass < n->n_passes; pass++) {
        s = be->buf_write(n->net[0].loss_slot[pass], 0, 4, &loss[2 * pass]);
        if (s == NC_OK && n->cfg.n_fine)
            s = be->buf_write(n->net[1].loss_slot[pass], 0, 4, &loss[2 * pass + 1]);
    }
    if (s == NC_OK)
        n->stat_samples = stat[0], n->stat_visited = stat[1], n->stat_rays = stat[2];
    free(loss);
    free(all);
    d->t_wait += t1 - t0;
    d->t_exchange += nc_nerf_dist_clock() - t1;
    d->steps++;
    return s;
}

void nc_nerf_dist_free(nc_nerf *n)
{
    dist_state *st = n->dist_state;
    if (!st)
        return;
    for (int j = 0; j < MAX_BLOCKS; j++)
        free(st->acc[j]);
    free(st->send);
    free(st->tmp);
    free(st->idx);
    free(st);
    n->dist_state = NULL;
}
