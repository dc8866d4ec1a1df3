/* Tune on first use (cl_ctx.h), as FFTW's planner and CLBlast's tuner do:
 * the GEMM's register block and work-group size are the one tunable whose
 * best value moved between CPUs of one class (bench/run tune picked 8 x 2
 * vectors of 16 on a Skylake Xeon where the AVX-512 default is 16 x 1), and a
 * fresh machine has no tuning file.  So the first process to compute on a
 * CPU device with no entry times a few blocks on two training shapes (the
 * paper trunk's 256 -> 256 and the small nets' 64 -> 64, forward plus
 * backward), keeps the fastest and writes it to the tuning file; others
 * wait on the file's lock and read it.  No block changes a bit of the
 * results (cl_ctx.c's build id says why), so tuning changes only speed. */
#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/file.h>
#include <time.h>
#include <unistd.h>

#include "cl_ctx.h"
#include "nerfcl/backend.h"
#include "nerfcl/env.h"

typedef struct {
    int TM, VW, VN;
    size_t wg[2];
} tune_cand;

/* the blocks bench/run tune found best on the CPUs measured (AVX-512: 16 x 1
 * x 16 on Zen 5, 8 x 2 x 16 on a Skylake Xeon; AVX2: 6 x 2 x 8 on Zen 3) and
 * their neighbours; at most 16 accumulator vectors */
static const tune_cand cands[] = {
    {16, 16, 1, {16, 1}}, {8, 16, 2, {16, 1}}, {12, 16, 1, {16, 1}}, {8, 16, 1, {16, 1}},
    {4, 16, 2, {16, 1}},  {6, 8, 2, {16, 1}},  {8, 8, 2, {16, 1}},   {12, 8, 1, {16, 1}},
};
#define N_CANDS (int)(sizeof cands / sizeof *cands)

typedef struct {
    nc_linear_params p;
    nc_buf *x, *w, *b, *y, *dy, *dz, *dx, *dw, *db;
} tune_shape;

static double now_s(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static nc_status alloc_filled(nc_backend *be, size_t n, float scale, nc_buf **out)
{
    float *h = malloc(n * sizeof *h);
    if (!h)
        return nc_set_error(NC_ERR_NOMEM, "out of host memory");
    uint32_t s = 12345u;
    for (size_t i = 0; i < n; i++) { /* any values: only the time is kept */
        s = s * 1664525u + 1013904223u;
        h[i] = scale * ((float)(s >> 8) / 16777216.0f - 0.5f);
    }
    nc_status st = be->buf_alloc(be, n * sizeof *h, out);
    if (st == NC_OK)
        st = be->buf_write(*out, 0, n * sizeof *h, h);
    free(h);
    return st;
}

static nc_status shape_init(nc_backend *be, tune_shape *s, int n, int k, int out)
{
    memset(s, 0, sizeof *s);
    s->p = (nc_linear_params){n, k, 0, out, NC_ACT_RELU};
    size_t nk = (size_t)n * k, no = (size_t)n * out;
    NC_CHECK(alloc_filled(be, nk, 2.0f, &s->x));
    NC_CHECK(alloc_filled(be, (size_t)out * k, 0.2f, &s->w));
    NC_CHECK(alloc_filled(be, (size_t)out, 0.2f, &s->b));
    NC_CHECK(alloc_filled(be, no, 1.0f, &s->y));
    NC_CHECK(alloc_filled(be, no, 1.0f, &s->dy));
    NC_CHECK(alloc_filled(be, no, 1.0f, &s->dz));
    NC_CHECK(alloc_filled(be, nk, 1.0f, &s->dx));
    NC_CHECK(alloc_filled(be, (size_t)out * k, 1.0f, &s->dw));
    return alloc_filled(be, (size_t)out, 1.0f, &s->db);
}

static void shape_free(nc_backend *be, tune_shape *s)
{
    nc_buf *b[] = {s->x, s->w, s->b, s->y, s->dy, s->dz, s->dx, s->dw, s->db};
    for (size_t i = 0; i < sizeof b / sizeof *b; i++)
        if (b[i])
            be->buf_free(b[i]);
}

static nc_status shape_run(nc_backend *be, tune_shape *s)
{
    nc_linear_fwd_args f = {s->x, NULL, s->w, s->b, s->y};
    NC_CHECK(be->linear_fwd(be, &s->p, &f));
    nc_linear_bwd_args a = {0};
    a.x1 = s->x, a.w = s->w, a.y = s->y, a.dy = s->dy, a.dz = s->dz, a.dx1 = s->dx, a.dw = s->dw, a.db = s->db;
    return be->linear_bwd(be, &s->p, &a);
}

/* fastest of 5 timed passes over both shapes after one that builds and warms up */
static nc_status time_cand(nc_backend *be, tune_shape *sh, int n_sh, double *ms)
{
    double best = 1e30;
    for (int rep = 0; rep < 6; rep++) {
        double t0 = now_s();
        for (int i = 0; i < n_sh; i++)
            NC_CHECK(shape_run(be, &sh[i]));
        NC_CHECK(be->finish(be));
        double t = (now_s() - t0) * 1e3;
        if (rep > 0 && t < best)
            best = t;
    }
    *ms = best;
    return NC_OK;
}

static void set_cand(nc_cl_ctx *c, const tune_cand *k)
{
    c->tun.TM = k->TM, c->tun.VW = k->VW, c->tun.VN = k->VN;
    c->tun.wg2d[0] = k->wg[0], c->tun.wg2d[1] = k->wg[1];
}

static int open_lock(const char *path)
{
    char lock[1100];
    nc_cl_mkdirs(path, 1);
    snprintf(lock, sizeof lock, "%s.lock", path);
    int fd = open(lock, O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    while (fd >= 0 && flock(fd, LOCK_EX) != 0 && errno == EINTR) {
    }
    return fd;
}

/* two rounds over the candidates (the fastest time of each kept), so that a
 * slow spell of a shared machine does not fall on one candidate alone; the
 * second round's builds come from PoCL's kernel cache */
static nc_status sweep(nc_backend *be, nc_cl_ctx *c, const tune_cand *dflt, tune_cand *best, double *best_ms,
                       double *dflt_ms)
{
    tune_shape sh[2];
    memset(sh, 0, sizeof sh);
    nc_status st = shape_init(be, &sh[0], 16384, 256, 256);
    if (st == NC_OK)
        st = shape_init(be, &sh[1], 32768, 64, 64);
    tune_cand k[N_CANDS + 1];
    double ms[N_CANDS + 1];
    memcpy(k, cands, sizeof cands);
    for (int i = 0; i <= N_CANDS; i++)
        ms[i] = 1e30;
    int bi = 0;
    for (int round = 0; round < 2 && st == NC_OK; round++)
        for (int i = 0; i <= N_CANDS && st == NC_OK; i++) {
            if (i == N_CANDS && round == 0) { /* the fastest so far with 8 x 1 work-groups */
                k[i] = k[bi];
                k[i].wg[0] = 8;
            }
            set_cand(c, &k[i]);
            double t = 0;
            st = time_cand(be, sh, 2, &t);
            nc_cl_ctx_drop_programs(c);
            if (st == NC_OK && t < ms[i])
                ms[i] = t;
            if (ms[i] < ms[bi])
                bi = i;
        }
    *best = k[bi], *best_ms = ms[bi], *dflt_ms = 1e30;
    for (int i = 0; i <= N_CANDS; i++)
        if (k[i].TM == dflt->TM && k[i].VW == dflt->VW && k[i].VN == dflt->VN && k[i].wg[0] == dflt->wg[0] &&
            k[i].wg[1] == dflt->wg[1] && ms[i] < *dflt_ms)
            *dflt_ms = ms[i];
    shape_free(be, &sh[0]);
    shape_free(be, &sh[1]);
    return st;
}

nc_status nc_cl_tune_first_use(nc_backend *be, nc_cl_ctx *c, int force)
{
    nc_env env = nc_env_read();
    if (force && !(c->type & CL_DEVICE_TYPE_CPU))
        return nc_set_error(NC_ERR_INVALID, "%s: tuning is for CPU devices (a GPU keeps its built-in block)",
                            c->device_name);
    if (force && !c->tune_path[0])
        return nc_set_error(NC_ERR_IO, "no tuning file: neither NERFCL_TUNE_FILE nor HOME is set");
    if (c->tune_malformed) { /* once a process (the threads' ranks open a device each) */
        static int warned;
        if (force)
            return nc_set_error(NC_ERR_PARSE, "%s: malformed tuning file (left as it is)", c->tune_path);
        if (!warned++)
            fprintf(stderr, "nerfcl: %s: malformed tuning file, using built-in defaults\n", c->tune_path);
        return NC_OK;
    }
    if (!force && (!(c->type & CL_DEVICE_TYPE_CPU) || c->tune_src != NC_TUNE_BUILTIN || !env.autotune ||
                   !c->tune_path[0]))
        return NC_OK;
    int fd = open_lock(c->tune_path);
    if (!force && nc_cl_tune_reload(c)) { /* another process tuned while this one waited */
        if (fd >= 0)
            close(fd);
        return NC_OK;
    }
    tune_cand dflt = {c->tun.TM, c->tun.VW, c->tun.VN, {c->tun.wg2d[0], c->tun.wg2d[1]}}, best = dflt;
    fprintf(stderr, "nerfcl: tuning: %s %s %s: timing %d GEMM blocks, about 20 s the first time "
           "(NERFCL_AUTOTUNE=0 skips; the results do not depend on the block)\n", c->device_name,
           force ? "asked for (--tune); saving to" : "has no entry in", c->tune_path, N_CANDS + 1);
    double best_ms, dflt_ms;
    nc_status st = sweep(be, c, &dflt, &best, &best_ms, &dflt_ms);
    if (st != NC_OK) { /* keep the built-in block; the error shows again where it matters */
        fprintf(stderr, "nerfcl: tuning: stopped (%s); the built-in block kept\n", nc_last_error());
        set_cand(c, &dflt);
        if (fd >= 0)
            close(fd);
        return NC_OK;
    }
    set_cand(c, &best);
    st = nc_cl_tune_save(c, best_ms, force ? "nerfcl devices --tune" : "nerfcl, first use");
    c->tune_src = st == NC_OK ? NC_TUNE_NOW : NC_TUNE_UNSAVED;
    char d[1400];
    nc_cl_tune_describe(c, d, sizeof d);
    fprintf(stderr, "nerfcl: tuning: %s: %.1f ms for both shapes, the built-in block %.1f ms%s%s\n", d, best_ms,
            dflt_ms, st == NC_OK ? "" : ": ", st == NC_OK ? "" : nc_last_error());
    if (fd >= 0)
        close(fd);
    return NC_OK;
}
