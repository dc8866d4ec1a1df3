/* The OpenCL backend: fills the nc_backend table with launchers of the
 * kernels of the kernels/ directory.  One in-order queue; no blocking transfers inside
 * an op (except the ones the caller asks for with buf_read). */
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>

#include "cl_ctx.h"
#include "nerfcl/backend.h"

typedef struct {
    nc_cl_ctx *cl;
    size_t wg_override;
    nc_buf *scratch; /* partial sums of the loss */
    nc_buf *wt;      /* the packed B panels of the last linear_fwd / linear_dx */
    nc_buf *part;    /* per-chunk partial weight gradients */
    nc_buf *partb;   /* per-chunk partial bias gradients (made by linear_dw_partial) */
    nc_buf *fx;      /* the hash backward's fixed-point accumulator + its NaN flag */
    int fx_zero;     /* fx is all zero but for the NaN flag word fx_flag (hash_bwd_finish clears the rest) */
    int fx_flag;     /* the word of the last finished call's NaN flag (read only when fx_zero is set) */
    nc_buf *raysg;   /* the rays' backward: per-ray camera gradients [n_rays][16] */
    nc_buf *fpk;     /* the fused MLP's packed weights (mlp_fused_pack), remade each call */
    size_t in_use;   /* bytes of live buffers (views excluded) */
    char tunables[1400]; /* nc_backend.tunables */
} clb;

#define CLB(be) ((clb *)(be)->impl)
#define MEM(b) ((cl_mem)(b)->handle)

static nc_status clerr(cl_int e, const char *what)
{
    return nc_set_error(NC_ERR_CL, "%s: %s", what, nc_cl_errstr(e));
}

static nc_status cb_alloc(nc_backend *be, size_t bytes, nc_buf **out)
{
    nc_buf *b = calloc(1, sizeof *b);
    if (!b)
        return nc_set_error(NC_ERR_NOMEM, "out of host memory");
    cl_int err;
    b->be = be;
    b->bytes = bytes;
    cl_ulong max_alloc = 0, global = 0;
    clGetDeviceInfo(CLB(be)->cl->device, CL_DEVICE_MAX_MEM_ALLOC_SIZE, sizeof max_alloc, &max_alloc, NULL);
    clGetDeviceInfo(CLB(be)->cl->device, CL_DEVICE_GLOBAL_MEM_SIZE, sizeof global, &global, NULL);
    err = bytes > max_alloc || CLB(be)->in_use + bytes > global ? CL_MEM_OBJECT_ALLOCATION_FAILURE : CL_SUCCESS;
    if (err == CL_SUCCESS)
        b->handle = clCreateBuffer(CLB(be)->cl->context, CL_MEM_READ_WRITE, bytes ? bytes : 4, NULL, &err);
    if (err != CL_SUCCESS) {
        free(b);
        return nc_set_error(NC_ERR_NOMEM,
                            "device '%s': cannot allocate %.1f MiB (%s); it allows %.1f MiB per buffer and has "
                            "%.1f MiB, %.1f MiB in use; try a smaller batch (--set chunk=N, n_rays=N)",
                            CLB(be)->cl->device_name, bytes / 1048576.0, nc_cl_errstr(err), max_alloc / 1048576.0,
                            global / 1048576.0, CLB(be)->in_use / 1048576.0);
    }
    CLB(be)->in_use += bytes;
    *out = b;
    return NC_OK;
}

static void cb_free(nc_buf *b)
{
    if (!b)
        return;
    if (!b->is_view)
        CLB(b->be)->in_use -= b->bytes;
    clReleaseMemObject(MEM(b));
    free(b);
}

static nc_status cb_write(nc_buf *b, size_t off, size_t n, const void *src)
{
    if (off + n > b->bytes)
        return nc_set_error(NC_ERR_INVALID, "buffer write of %zu bytes at %zu past its %zu bytes", n,
                            off, b->bytes);
    if (!n)
        return NC_OK;
    cl_int e = clEnqueueWriteBuffer(CLB(b->be)->cl->queue, MEM(b), CL_TRUE, off, n, src, 0, NULL, NULL);
    return e == CL_SUCCESS ? NC_OK : clerr(e, "clEnqueueWriteBuffer");
}

static nc_status cb_read(nc_buf *b, size_t off, size_t n, void *dst)
{
    if (off + n > b->bytes)
        return nc_set_error(NC_ERR_INVALID, "buffer read of %zu bytes at %zu past its %zu bytes", n,
                            off, b->bytes);
    if (!n)
        return NC_OK;
    cl_int e = clEnqueueReadBuffer(CLB(b->be)->cl->queue, MEM(b), CL_TRUE, off, n, dst, 0, NULL, NULL);
    return e == CL_SUCCESS ? NC_OK : clerr(e, "clEnqueueReadBuffer (a kernel before it may have failed)");
}

static nc_status cb_view(nc_buf *parent, size_t off, size_t bytes, nc_buf **out)
{
    if (off + bytes > parent->bytes)
        return nc_set_error(NC_ERR_INVALID, "view [%zu, +%zu) past its buffer's %zu bytes", off,
                            bytes, parent->bytes);
    if (off % parent->be->view_align)
        return nc_set_error(NC_ERR_INVALID, "view offset %zu is not a multiple of %zu", off,
                            parent->be->view_align);
    nc_buf *b = calloc(1, sizeof *b);
    if (!b)
        return nc_set_error(NC_ERR_NOMEM, "out of host memory");
    cl_buffer_region reg = {off, bytes ? bytes : 4};
    cl_int err;
    b->handle = clCreateSubBuffer(MEM(parent), CL_MEM_READ_WRITE, CL_BUFFER_CREATE_TYPE_REGION,
                                  &reg, &err);
    if (err != CL_SUCCESS) {
        free(b);
        return clerr(err, "clCreateSubBuffer");
    }
    b->be = parent->be;
    b->bytes = bytes;
    b->is_view = 1;
    *out = b;
    return NC_OK;
}

static nc_status cb_fill0(nc_buf *b)
{
    /* clEnqueueFillBuffer is OpenCL 1.2; a host copy keeps 1.1 devices working too */
    void *z = calloc(1, b->bytes ? b->bytes : 1);
    if (!z)
        return nc_set_error(NC_ERR_NOMEM, "out of host memory");
    nc_status s = cb_write(b, 0, b->bytes, z);
    free(z);
    return s;
}

static nc_status cb_finish(nc_backend *be)
{
    cl_int e = clFinish(CLB(be)->cl->queue);
    return e == CL_SUCCESS ? NC_OK : clerr(e, "clFinish");
}

static void cb_destroy(nc_backend *be)
{
    clb *b = CLB(be);
    if (b->scratch)
        cb_free(b->scratch);
    if (b->wt)
        cb_free(b->wt);
    if (b->part)
        cb_free(b->part);
    if (b->partb)
        cb_free(b->partb);
    if (b->fx)
        cb_free(b->fx);
    if (b->raysg)
        cb_free(b->raysg);
    if (b->fpk)
        cb_free(b->fpk);
    nc_cl_ctx_destroy(b->cl);
    free(b);
    free(be);
}

/* Set kernel args from a format: i int, u uint, f float, k uint2 key (from a
 * uint64_t), R int16 (from a const int[16]), b nc_buf* (NULL allowed: a NULL
 * pointer in the kernel).  The format is checked against the kernel's own
 * declaration (nc_cl_check_args) the first time it is used with that kernel,
 * so a missing, extra, swapped or mistyped argument is an error, not
 * undefined behaviour. */
static nc_status kargs(nc_backend *be, cl_kernel k, const char *name, const char *fmt, ...)
{
    NC_CHECK(nc_cl_check_args(CLB(be)->cl, k, name, fmt));
    va_list ap;
    va_start(ap, fmt);
    cl_int e = CL_SUCCESS;
    for (cl_uint i = 0; fmt[i] && e == CL_SUCCESS; i++) {
        switch (fmt[i]) {
        case 'i': {
            cl_int v = va_arg(ap, int);
            e = clSetKernelArg(k, i, sizeof v, &v);
            break;
        }
        case 'u': {
            cl_uint v = va_arg(ap, unsigned);
            e = clSetKernelArg(k, i, sizeof v, &v);
            break;
        }
        case 'f': {
            cl_float v = (cl_float)va_arg(ap, double);
            e = clSetKernelArg(k, i, sizeof v, &v);
            break;
        }
        case 'k': {
            uint64_t s = va_arg(ap, uint64_t);
            cl_uint2 v;
            v.s[0] = (cl_uint)s;
            v.s[1] = (cl_uint)(s >> 32);
            e = clSetKernelArg(k, i, sizeof v, &v);
            break;
        }
        case 'R': {
            const int *src = va_arg(ap, const int *);
            cl_int16 v;
            for (int l = 0; l < 16; l++)
                v.s[l] = src[l];
            e = clSetKernelArg(k, i, sizeof v, &v);
            break;
        }
        case 'b': {
            nc_buf *b = va_arg(ap, nc_buf *);
            cl_mem m = b ? MEM(b) : NULL;
            e = clSetKernelArg(k, i, sizeof m, b ? &m : NULL);
            break;
        }
        default: e = CL_INVALID_VALUE;
        }
        if (e != CL_SUCCESS) {
            va_end(ap);
            return nc_set_error(NC_ERR_CL, "clSetKernelArg(%s, arg %u): %s", name, i, nc_cl_errstr(e));
        }
    }
    va_end(ap);
    return NC_OK;
}

/* launch k over items (rounded up to whole work-groups of local), timed
 * into the kernel's profile when profiling */
static nc_status launch_local(nc_backend *be, cl_kernel k, const char *name, cl_uint dims,
                              const size_t *items, const size_t *local)
{
    clb *b = CLB(be);
    size_t global[3];
    for (cl_uint d = 0; d < dims; d++) {
        if (items[d] == 0)
            return NC_OK;
        global[d] = (items[d] + local[d] - 1) / local[d] * local[d];
    }
    cl_event ev = NULL;
    cl_int e = nc_cl_launch(b->cl, k, dims, global, local, b->cl->profile ? &ev : NULL);
    if (e != CL_SUCCESS)
        return nc_set_error(NC_ERR_CL, "kernel %s: clEnqueueNDRangeKernel: %s", name, nc_cl_errstr(e));
    if (ev) {
        cl_ulong t0 = 0, t1 = 0;
        clWaitForEvents(1, &ev);
        clGetEventProfilingInfo(ev, CL_PROFILING_COMMAND_START, sizeof t0, &t0, NULL);
        clGetEventProfilingInfo(ev, CL_PROFILING_COMMAND_END, sizeof t1, &t1, NULL);
        clReleaseEvent(ev);
        for (int i = 0; i < b->cl->n_kernels; i++)
            if (b->cl->kernels[i].kernel == k) {
                b->cl->kernels[i].calls++;
                b->cl->kernels[i].seconds += (double)(t1 - t0) * 1e-9;
            }
    }
    return NC_OK;
}

/* local[0..1] halved (the second first) until k allows that many work-items (queried) */
static void cap_local(nc_backend *be, cl_kernel k, size_t *local)
{
    size_t kmax = 0;
    clGetKernelWorkGroupInfo(k, CLB(be)->cl->device, CL_KERNEL_WORK_GROUP_SIZE, sizeof kmax, &kmax, NULL);
    while (kmax && local[0] * local[1] > kmax) {
        if (local[1] > 1)
            local[1] /= 2;
        else
            local[0] /= 2;
    }
}

/* Work-group size: the tunable, capped by what the kernel allows.
 * wg1d: a 1D kernel's work-group size when the tests do not override it
 * (0: the device's tunable) */
static nc_status run_kernel_wg(nc_backend *be, cl_kernel k, const char *name, cl_uint dims,
                               const size_t *items, size_t wg1d)
{
    clb *b = CLB(be);
    size_t local[3] = {1, 1, 1};
    if (dims == 1) {
        local[0] = b->wg_override ? b->wg_override : wg1d ? wg1d : b->cl->tun.wg1d;
    } else {
        local[0] = b->wg_override ? b->wg_override : b->cl->tun.wg2d[0];
        local[1] = b->wg_override ? 1 : b->cl->tun.wg2d[1];
    }
    cap_local(be, k, local);
    return launch_local(be, k, name, dims, items, local);
}

static nc_status run_kernel(nc_backend *be, cl_kernel k, const char *name, cl_uint dims,
                            const size_t *items)
{
    return run_kernel_wg(be, k, name, dims, items, 0);
}

#define KERNEL(file, name)                                   \
    cl_kernel k;                                             \
    NC_CHECK(nc_cl_kernel(CLB(be)->cl, file, name, &k));     \
    const char *kname_ = name

#define RUN1(n)                                              \
    do {                                                     \
        size_t it_[1] = {(size_t)(n)};                       \
        NC_CHECK(run_kernel(be, k, kname_, 1, it_));         \
    } while (0)

static size_t cdiv(size_t a, size_t b) { return (a + b - 1) / b; }

static nc_status cb_encode_fwd(nc_backend *be, const nc_encode_params *p, nc_buf *in, nc_buf *out)
{
    if (p->kind == NC_ENC_SH) {
        if (p->dim != 3 || p->n_freqs < 1 || p->n_freqs > 4)
            return nc_set_error(NC_ERR_INVALID, "encode_fwd: SH needs 3-d directions and degree 1..4");
        KERNEL("encode", "encode_sh");
        NC_CHECK(kargs(be, k, kname_, "iibb", p->n, p->n_freqs, in, out));
        RUN1((size_t)p->n);
        return NC_OK;
    }
    KERNEL("encode", "encode_fwd");
    NC_CHECK(kargs(be, k, kname_, "iiiiibb", p->n, p->dim, p->n_freqs, p->include_input, p->use_pi,
                   in, out));
    RUN1((size_t)p->n * p->dim);
    return NC_OK;
}

static nc_status cb_encode_bwd(nc_backend *be, const nc_encode_params *p, nc_buf *in,
                               nc_buf *dy, nc_buf *dx)
{
    if (p->kind == NC_ENC_SH) {
        if (p->dim != 3 || p->n_freqs < 1 || p->n_freqs > 4)
            return nc_set_error(NC_ERR_INVALID, "encode_bwd: SH needs 3-d directions and degree 1..4");
        KERNEL("encode", "encode_sh_bwd");
        NC_CHECK(kargs(be, k, kname_, "iibbb", p->n, p->n_freqs, in, dy, dx));
        RUN1((size_t)p->n);
        return NC_OK;
    }
    KERNEL("encode", "encode_bwd");
    NC_CHECK(kargs(be, k, kname_, "iiiiibbb", p->n, p->dim, p->n_freqs, p->include_input, p->use_pi,
                   in, dy, dx));
    RUN1((size_t)p->n * p->dim);
    return NC_OK;
}

static nc_status hash_check(const nc_hash_params *p)
{
    if (p->levels < 1 || p->levels > NC_HASH_MAX_LEVELS || p->feats < 1 || p->feats > 8 || p->log2_size < 1 ||
        p->log2_size > 24 || !(p->box_size > 0))
        return nc_set_error(NC_ERR_INVALID, "hash encoding: levels 1..%d, feats 1..8, log2_size 1..24, box_size > 0",
                            NC_HASH_MAX_LEVELS);
    for (int l = 0; l < p->levels; l++)
        if (p->res[l] < 1)
            return nc_set_error(NC_ERR_INVALID, "hash encoding: level %d has resolution %d", l, p->res[l]);
    return NC_OK;
}

/* the hash kernels' leading arguments (n, levels, feats, log2_size, res, box) */
static void hash_res(const nc_hash_params *p, int r[16])
{
    for (int l = 0; l < 16; l++)
        r[l] = l < p->levels ? p->res[l] : 0;
}
#define HASH_ARGS(p, r) (p)->n, (p)->levels, (p)->feats, (p)->log2_size, (r), (double)(p)->box_min[0], \
                        (double)(p)->box_min[1], (double)(p)->box_min[2], (double)(p)->box_size, \
                        (double)(p)->c2f

static nc_status cb_hash_fwd(nc_backend *be, const nc_hash_params *p, const nc_hash_fwd_args *a)
{
    NC_CHECK(hash_check(p));
    int r[16];
    hash_res(p, r);
    if (p->feats == 2 && CLB(be)->cl->tun.hash_fwd8) { /* 8 points a work-item (kernels/hash.cl) */
        KERNEL("hash", "hash_fwd8");
        NC_CHECK(kargs(be, k, kname_, "iiiRfffffbbb", p->n, p->levels, p->log2_size, r, (double)p->box_min[0],
                       (double)p->box_min[1], (double)p->box_min[2], (double)p->box_size, (double)p->c2f, a->x,
                       a->table, a->out));
        RUN1(cdiv((size_t)p->n, 8) * p->levels);
        return NC_OK;
    }
    KERNEL("hash", "hash_fwd");
    NC_CHECK(kargs(be, k, kname_, "iiiiRfffffbbb", HASH_ARGS(p, r), a->x, a->table, a->out));
    RUN1((size_t)p->n * p->levels);
    return NC_OK;
}

static nc_status scratch(nc_backend *be, nc_buf **slot, size_t bytes);

static nc_status cb_hash_dx(nc_backend *be, const nc_hash_params *p, const nc_hash_dx_args *a)
{
    NC_CHECK(hash_check(p));
    KERNEL("hash", "hash_dx");
    int r[16];
    hash_res(p, r);
    NC_CHECK(kargs(be, k, kname_, "iiiiRfffffibbbb", HASH_ARGS(p, r), p->accum, a->x, a->table, a->dout, a->dx));
    RUN1(p->n);
    return NC_OK;
}

static nc_status cb_hash_bwd(nc_backend *be, const nc_hash_params *p, const nc_hash_bwd_args *a)
{
    NC_CHECK(hash_check(p));
    size_t nt = nc_hash_table_floats(p);
    if (nt > (size_t)INT32_MAX / 2 - 1)
        return nc_set_error(NC_ERR_INVALID, "hash encoding: table of %zu floats is too large", nt);
    /* 2 words per table float, then the NaN flag (word 2 nt) */
    clb *b = CLB(be);
    nc_buf *old = b->fx;
    NC_CHECK(scratch(be, &b->fx, (2 * nt + 1) * sizeof(cl_uint)));
    nc_buf *fx = b->fx;
    int flag_at = (int)(2 * nt);
    if (fx != old || !b->fx_zero) { /* new, or a call failed between its scatter and its finish: a pass */
        KERNEL("hash", "hash_zero");
        int words = (int)(fx->bytes / sizeof(cl_uint));
        NC_CHECK(kargs(be, k, kname_, "ib", words, fx));
        RUN1((size_t)words);
    } else { /* zero since the last finish, but for its flag (which may lie among this call's slots) */
        KERNEL("hash", "hash_flag_clear");
        NC_CHECK(kargs(be, k, kname_, "iib", flag_at, b->fx_flag != flag_at ? b->fx_flag : -1, fx));
        RUN1(1);
    }
    b->fx_zero = 0;
    {
        int r[16];
        hash_res(p, r);
        int run = CLB(be)->cl->tun.hash_run;
        KERNEL("hash", "hash_bwd_scatter");
        NC_CHECK(kargs(be, k, kname_, "iiiiRfffffbbbii", HASH_ARGS(p, r), a->x, a->dout, fx, flag_at, run));
        if (run == 0) { /* a work-item per level, one a work-group: the levels spread over the cores */
            size_t it[1] = {(size_t)p->levels};
            NC_CHECK(run_kernel_wg(be, k, kname_, 1, it, 1));
        } else
            RUN1(cdiv((size_t)p->n, (size_t)run) * p->levels);
    }
    KERNEL("hash", "hash_bwd_finish");
    NC_CHECK(kargs(be, k, kname_, "iibib", (int)nt, p->accum, fx, flag_at, a->dtable));
    RUN1(nt);
    b->fx_zero = 1;
    b->fx_flag = flag_at;
    return NC_OK;
}

static nc_status cb_occ_points(nc_backend *be, const nc_occ_points_params *p, nc_buf *xyz)
{
    KERNEL("occ", "occ_points");
    NC_CHECK(kargs(be, k, kname_, "iiiiffffkub", p->G, p->first_cell, p->n_cells, p->jitter, (double)p->box_min[0],
                   (double)p->box_min[1], (double)p->box_min[2], (double)p->box_size, p->seed, p->step, xyz));
    RUN1((size_t)p->n_cells);
    return NC_OK;
}

static nc_status cb_occ_update(nc_backend *be, const nc_occ_update_params *p, const nc_occ_update_args *a)
{
    KERNEL("occ", "occ_update");
    NC_CHECK(kargs(be, k, kname_, "iiffiiffffbbb", p->first_cell, p->n_cells, (double)p->decay, (double)p->threshold,
                   p->contract, p->G, (double)p->box_min[0], (double)p->box_min[1], (double)p->box_min[2],
                   (double)p->box_size, a->sigma, a->density, a->occ));
    RUN1((size_t)p->n_cells);
    return NC_OK;
}

static nc_status cb_march(nc_backend *be, const nc_march_params *p, const nc_march_args *a)
{
    KERNEL("occ", "march");
    NC_CHECK(kargs(be, k, kname_, "iiiiifffffiifkubbbbbbbbbb", p->n_rays, p->max_samples, p->G, p->write, p->jitter,
                   (double)p->box_min[0], (double)p->box_min[1], (double)p->box_min[2], (double)p->cell_scale,
                   (double)p->dt, p->contract, p->n_cand, (double)p->last_delta, p->seed, p->step, a->origins, a->dirs, a->near, a->far, a->occ,
                   p->write ? a->start : NULL, p->write ? NULL : a->count, p->write ? NULL : a->visited,
                   p->write ? a->t : NULL, p->write ? a->delta : NULL));
    RUN1((size_t)p->n_rays);
    return NC_OK;
}

/* grow-only scratch buffer (the in-order queue makes reuse safe) */
static nc_status scratch(nc_backend *be, nc_buf **slot, size_t bytes)
{
    if (*slot && (*slot)->bytes >= bytes)
        return NC_OK;
    nc_buf *nb = NULL;
    NC_CHECK(cb_alloc(be, bytes, &nb));
    if (*slot)
        cb_free(*slot);
    *slot = nb;
    return NC_OK;
}

/* B's column panels (linear_pack): B(r, c) = trans ? src[c * ld + off + r]
 * : src[r * ld + off + c], rows x cols, into the grow-only scratch *slot */
static nc_status pack_panels(nc_backend *be, nc_buf **slot, int rows, int cols, int ld, int off, int trans,
                             nc_buf *src)
{
    nc_cl_tunables *t = &CLB(be)->cl->tun;
    size_t bw = (size_t)(t->VW * t->VN), floats = cdiv((size_t)cols, bw) * bw * (size_t)rows;
    NC_CHECK(scratch(be, slot, floats * sizeof(float)));
    KERNEL("linear", "linear_pack");
    NC_CHECK(kargs(be, k, kname_, "iiiiibb", rows, cols, ld, off, trans, src, *slot));
    RUN1(floats);
    return NC_OK;
}

static nc_status cb_linear_fwd(nc_backend *be, const nc_linear_params *p,
                               const nc_linear_fwd_args *a)
{
    nc_cl_tunables *t = &CLB(be)->cl->tun;
    int K = p->k1 + p->k2;
    NC_CHECK(pack_panels(be, &CLB(be)->wt, K, p->out, K, 0, 1, a->w)); /* B = w^T */
    KERNEL("linear", "linear_fwd");
    NC_CHECK(kargs(be, k, kname_, "iiiiibbbbb", p->n, p->k1, p->k2, p->out, (int)p->act, a->x1,
                   p->k2 ? a->x2 : NULL, CLB(be)->wt, a->b, a->y));
    size_t it[2] = {cdiv((size_t)p->out, (size_t)(t->VW * t->VN)), cdiv((size_t)p->n, (size_t)t->TM)};
    return run_kernel(be, k, kname_, 2, it);
}

static nc_status gemm_dx(nc_backend *be, const nc_linear_params *p, nc_buf *dz, nc_buf *w,
                         nc_buf *dx, int ks, int koff, int accum, nc_buf *ey, nc_act eact)
{
    nc_cl_tunables *t = &CLB(be)->cl->tun;
    NC_CHECK(pack_panels(be, &CLB(be)->wt, p->out, ks, p->k1 + p->k2, koff, 0, w)); /* B = w[:, koff:] */
    KERNEL("linear", "linear_dx");
    NC_CHECK(kargs(be, k, kname_, "iiiiibbbb", p->n, ks, p->out, accum, (int)eact, dz, CLB(be)->wt, ey, dx));
    size_t it[2] = {cdiv((size_t)ks, (size_t)(t->VW * t->VN)), cdiv((size_t)p->n, (size_t)t->TM)};
    return run_kernel(be, k, kname_, 2, it);
}

static nc_status reduce_into(nc_backend *be, int count, int cols, int ld, int off, int n_chunks,
                             int accum, nc_buf *part, nc_buf *dst)
{
    int r32 = CLB(be)->cl->tun.reduce32; /* CPUs: 32 outputs a work-item, in vector lanes (kernels/linear.cl) */
    KERNEL("linear", r32 ? "linear_reduce32" : "linear_reduce");
    NC_CHECK(kargs(be, k, kname_, "iiiiiibb", count, cols, ld, off, n_chunks, accum, part, dst));
    RUN1(r32 ? cdiv((size_t)count, 32) : (size_t)count);
    return NC_OK;
}

/* The batch rows of a weight gradient's partial sum: the tunable kchunk,
 * halved (down to 64) while a chunk's rows of dz and x (4 (ks + out) bytes
 * a row) would fill more than NC_DW_CHUNK_BYTES, so that they stay in a
 * core's L2 while every block of the gradient reads them.  A rule of the
 * layer's shape alone: every device with the same kchunk sums the same
 * chunks.  (bench_throughput, AMD EPYC Zen 3, 512 KB L2 a core, the paper
 * iteration: 6.90 / 7.11 s at 256 rows for its 256-wide layers against
 * 8.14 / 8.03 s at 1024, two alternations; the fast preset's layers, 64 wide
 * at most, keep 1024.) */
#define NC_DW_CHUNK_BYTES (512 * 1024)
/* The rows of a chunk that all its blocks read before any reads the next
 * (linear_dw_partial's panels; no bit depends on it): a block's walk over a
 * panel touches a cache line of x and one of dz a row, 16 KB for 128 rows,
 * half of a 32 KB L1d.  (bench_ops linear_bwd 17000,64,0,64,1,4, AMD EPYC
 * Zen 3, perf's split of the weight gradient's time against dx's: 0.93-0.98
 * against 1.35-1.36 without panels, three alternations; 64 and 256 rows
 * about the same as 128, the whole chunk of 1024 as without; the paper's
 * 256-wide layers, 256-row chunks, the same with and without.) */
#define NC_DW_PANEL_ROWS 128
static int dw_chunk(int kchunk, int ks, int out)
{
    int chunk = kchunk;
    while (chunk >= 128 && (size_t)chunk * 4 * (size_t)(ks + out) > NC_DW_CHUNK_BYTES)
        chunk /= 2;
    return chunk;
}

/* dw (+)= dz^T x over the chunks; db != NULL: the bias gradient too, from
 * the same pass over dz (the first column block's work-items sum it) */
static nc_status gemm_dw(nc_backend *be, const nc_linear_params *p, nc_buf *dz, nc_buf *x,
                         nc_buf *dw, int ks, int koff, int accum, nc_buf *db)
{
    nc_cl_tunables *t = &CLB(be)->cl->tun;
    int chunk = dw_chunk(t->kchunk, ks, p->out), n_chunks = (int)cdiv((size_t)p->n, (size_t)chunk);
    NC_CHECK(scratch(be, &CLB(be)->part, (size_t)n_chunks * p->out * ks * sizeof(float)));
    if (db)
        NC_CHECK(scratch(be, &CLB(be)->partb, (size_t)n_chunks * p->out * sizeof(float)));
    {
        KERNEL("linear", "linear_dw_partial");
        NC_CHECK(kargs(be, k, kname_, "iiiiibbbb", p->n, ks, p->out, chunk, NC_DW_PANEL_ROWS, dz, x,
                       CLB(be)->part, db ? CLB(be)->partb : NULL));
        /* a work-group: the chunk's blocks, or as many rows of them as the device takes */
        size_t it[3] = {cdiv((size_t)ks, (size_t)(t->VW * t->VN)), cdiv((size_t)p->out, (size_t)t->TM), (size_t)n_chunks};
        size_t local[3] = {it[0], it[1], 1};
        cap_local(be, k, local);
        NC_CHECK(launch_local(be, k, kname_, 3, it, local));
    }
    NC_CHECK(reduce_into(be, p->out * ks, ks, p->k1 + p->k2, koff, n_chunks, accum, CLB(be)->part, dw));
    return db ? reduce_into(be, p->out, p->out, p->out, 0, n_chunks, accum, CLB(be)->partb, db) : NC_OK;
}

static nc_status cb_linear_bwd(nc_backend *be, const nc_linear_params *p,
                               const nc_linear_bwd_args *a)
{
    nc_buf *dz = a->dy;
    if (!a->dy_is_dz) {
        KERNEL("linear", "linear_dz");
        NC_CHECK(kargs(be, k, kname_, "iibbb", p->n * p->out, (int)p->act, a->y, a->dy, a->dz));
        RUN1((size_t)p->n * p->out);
        dz = a->dz;
    }
    if (a->dx1 && p->k1)
        NC_CHECK(gemm_dx(be, p, dz, a->w, a->dx1, p->k1, 0, a->accum_dx1, a->dx_y[0], a->dx_act[0]));
    if (a->dx2 && p->k2)
        NC_CHECK(gemm_dx(be, p, dz, a->w, a->dx2, p->k2, p->k1, a->accum_dx2, a->dx_y[1], a->dx_act[1]));
    NC_CHECK(gemm_dw(be, p, dz, a->x1, a->dw, p->k1, 0, a->accum_dw, a->db)); /* k1 >= 1: nc_mlp's rule */
    if (p->k2)
        NC_CHECK(gemm_dw(be, p, dz, a->x2, a->dw, p->k2, p->k1, a->accum_dw, NULL));
    return NC_OK;
}

static nc_status cb_rays(nc_backend *be, const nc_rays_params *p, const nc_rays_args *a)
{
    KERNEL("rays", "rays_gen");
    NC_CHECK(kargs(be, k, kname_, "iiiiiuukfffffiiiibbbbbbbb", p->n_rays, p->n_cams, p->img_w, p->img_h,
                   (int)p->mode, p->first, p->step, p->seed, (double)p->near, (double)p->far,
                   (double)p->pixel_offset, (double)p->crop, (double)p->ndc_near, p->win[0], p->win[1], p->win[2],
                   p->win[3], a->cams, a->pix_in, a->origins,
                   a->dirs, a->near, a->far, a->pix_out, a->viewdir));
    RUN1(p->n_rays);
    return NC_OK;
}

static nc_status cb_rays_bwd(nc_backend *be, const nc_rays_params *p, const nc_rays_bwd_args *a)
{
    NC_CHECK(scratch(be, &CLB(be)->raysg, ((size_t)p->n_rays * 16 + 1) * sizeof(float)));
    {
        KERNEL("rays", "rays_bwd_ray");
        NC_CHECK(kargs(be, k, kname_, "iiiffbbbbbb", p->n_rays, p->img_w, p->img_h, (double)p->pixel_offset,
                       (double)p->ndc_near, a->cams, a->pix, a->g_origins, a->g_dirs, a->g_viewdir,
                       CLB(be)->raysg));
        RUN1(p->n_rays);
    }
    KERNEL("rays", "rays_bwd_reduce");
    NC_CHECK(kargs(be, k, kname_, "iiiiibbb", p->n_rays, p->n_cams, p->img_w, p->img_h, p->accum, a->pix,
                   CLB(be)->raysg, a->g_cams));
    RUN1(p->n_cams * NC_CAM_FLOATS);
    return NC_OK;
}

static nc_status cb_points_bwd(nc_backend *be, const nc_points_bwd_params *p, const nc_points_bwd_args *a)
{
    KERNEL("rays", "points_bwd");
    NC_CHECK(kargs(be, k, kname_, "iibbbbbbbbbb", p->n_rays, p->accum, a->dirs, a->ray_start, a->ray_count, a->t,
                   a->g_xyz, a->g_viewdir, a->ray_viewdir, a->g_origins, a->g_dirs, a->g_ray_viewdir));
    RUN1(p->n_rays);
    return NC_OK;
}

static nc_status cb_cam_correct_fwd(nc_backend *be, const nc_cam_correct_params *p, const nc_cam_correct_fwd_args *a)
{
    KERNEL("rays", "cam_correct_fwd");
    NC_CHECK(kargs(be, k, kname_, "iifffffbbb", p->n_cams, p->shared_focal, (double)p->focal_rate,
                   (double)p->dolly_rate, (double)p->pivot[0], (double)p->pivot[1], (double)p->pivot[2], a->base,
                   a->corr, a->cams));
    RUN1(p->n_cams);
    return NC_OK;
}

static nc_status cb_cam_correct_bwd(nc_backend *be, const nc_cam_correct_params *p, const nc_cam_correct_bwd_args *a)
{
    {
        KERNEL("rays", "cam_correct_bwd");
        NC_CHECK(kargs(be, k, kname_, "iiffffffbbbb", p->n_cams, p->shared_focal, (double)p->l2,
                       (double)p->focal_rate, (double)p->dolly_rate, (double)p->pivot[0], (double)p->pivot[1],
                       (double)p->pivot[2], a->base, a->corr, a->g_cams, a->g_corr));
        RUN1(p->n_cams);
    }
    if (!p->shared_focal)
        return NC_OK;
    KERNEL("rays", "cam_correct_focal");
    NC_CHECK(kargs(be, k, kname_, "ifibb", p->n_cams, (double)p->l2, p->dolly_rate > 0, a->corr, a->g_corr));
    RUN1(1);
    return NC_OK;
}

static nc_status cb_sample(nc_backend *be, const nc_sample_params *p, const nc_sample_args *a)
{
    KERNEL("rays", "sample_stratified");
    NC_CHECK(kargs(be, k, kname_, "iiiikufbbbbbb", p->n_rays, p->n_samples, p->deterministic,
                   p->lindisp, p->seed, p->step, (double)p->last_delta, a->near, a->far, a->t,
                   a->delta, a->ray_start, a->ray_count));
    RUN1((size_t)p->n_rays * p->n_samples);
    return NC_OK;
}

static nc_status cb_points(nc_backend *be, const nc_points_params *p, const nc_points_args *a)
{
    KERNEL("rays", "sample_points");
    NC_CHECK(kargs(be, k, kname_, "ibbbbbbbb", p->n_rays, a->origins, a->dirs, a->ray_start,
                   a->ray_count, a->t, a->xyz, a->viewdir, a->ray_viewdir));
    RUN1(p->n_rays);
    return NC_OK;
}

static nc_status cb_composite_fwd(nc_backend *be, const nc_composite_params *p,
                                  const nc_composite_fwd_args *a)
{
    KERNEL("composite", "composite_fwd");
    NC_CHECK(kargs(be, k, kname_, "iffffibbbbbbbbbbbbb", p->n_rays, (double)p->bg[0], (double)p->bg[1],
                   (double)p->bg[2], (double)p->t_eps, p->resume, a->ray_start, a->ray_count, a->sigma,
                   a->rgb, a->delta, a->t, a->bg, a->out_rgb, a->out_acc, a->out_depth,
                   a->weights, a->ray_live, a->state));
    RUN1(p->n_rays);
    return NC_OK;
}

static nc_status cb_gather_rows(nc_backend *be, const nc_gather_rows_params *p, const nc_gather_rows_args *a)
{
    if (a->src == a->dst)
        return nc_set_error(NC_ERR_INVALID, "gather_rows: src and dst must differ");
    KERNEL("composite", "gather_rows");
    NC_CHECK(kargs(be, k, kname_, "iibbb", p->n_rows, p->width, a->rows, a->src, a->dst));
    RUN1(p->n_rows);
    return NC_OK;
}

static nc_status cb_composite_bwd(nc_backend *be, const nc_composite_params *p,
                                  const nc_composite_bwd_args *a)
{
    KERNEL("composite", "composite_bwd");
    NC_CHECK(kargs(be, k, kname_, "iffffbbbbbbbbbbbb", p->n_rays, (double)p->bg[0], (double)p->bg[1],
                   (double)p->bg[2], (double)p->t_eps, a->ray_start, a->ray_count, a->sigma,
                   a->rgb, a->delta, a->t, a->bg, a->g_rgb, a->g_acc, a->g_depth, a->d_sigma,
                   a->d_rgb));
    RUN1(p->n_rays);
    return NC_OK;
}

static nc_status cb_resample(nc_backend *be, const nc_resample_params *p,
                             const nc_resample_args *a)
{
    if (p->n_coarse < 3 || p->n_fine < 1)
        return nc_set_error(NC_ERR_INVALID, "resample: need n_coarse >= 3 and n_fine >= 1");
    KERNEL("resample", "resample");
    NC_CHECK(kargs(be, k, kname_, "iiiiikufbbbbb", p->n_rays, p->n_coarse, p->n_fine,
                   p->deterministic, p->merge, p->seed, p->step, (double)p->last_delta,
                   a->t_coarse, a->w_coarse, a->u, a->t_out, a->delta_out));
    RUN1(p->n_rays);
    return NC_OK;
}

static nc_status cb_gather(nc_backend *be, const nc_gather_params *p, const nc_gather_args *a)
{
    KERNEL("rays", "gather_target");
    NC_CHECK(kargs(be, k, kname_, "iiifffkubbbb", p->n_rays, p->channels, p->random_bg,
                   (double)p->bg[0], (double)p->bg[1], (double)p->bg[2], p->seed, p->step,
                   a->images, a->pix, a->target, a->bg_out));
    RUN1(p->n_rays);
    return NC_OK;
}

#define MSE_CHUNK 256

static nc_status cb_mse(nc_backend *be, const nc_mse_params *p, const nc_mse_args *a)
{
    clb *b = CLB(be);
    size_t np = cdiv((size_t)p->n, MSE_CHUNK);
    NC_CHECK(scratch(be, &b->scratch, np * sizeof(float)));
    {
        KERNEL("optim", "mse_partial");
        NC_CHECK(kargs(be, k, kname_, "iifbbbb", p->n, p->accum, (double)(p->scale * 2.0f / (float)p->n),
                       a->pred, a->target, a->grad, b->scratch));
        RUN1(np);
    }
    {
        KERNEL("optim", "mse_final");
        NC_CHECK(kargs(be, k, kname_, "iifbb", (int)np, p->n, (double)p->scale, b->scratch, a->loss));
        RUN1(1);
    }
    return NC_OK;
}

static nc_status cb_adam(nc_backend *be, const nc_adam_params *p, const nc_adam_args *a)
{
    int vec = CLB(be)->cl->tun.adam16; /* 16 parameters a work-item (kernels/optim.cl) */
    cl_kernel k;
    const char *kname_ = vec ? "adam_step16" : "adam_step";
    NC_CHECK(nc_cl_kernel(CLB(be)->cl, "optim", kname_, &k));
    double c1 = 1.0 / (1.0 - pow((double)p->beta1, p->step));
    double c2 = 1.0 / (1.0 - pow((double)p->beta2, p->step));
    NC_CHECK(kargs(be, k, kname_, "iffffffbbbbib", p->n, (double)p->lr, (double)p->beta1, (double)p->beta2,
                   (double)p->eps, c1, c2, a->param, a->grad, a->m, a->v, a->skip != NULL,
                   a->skip ? a->skip : a->param));
    RUN1(vec ? cdiv((size_t)p->n, 16) : (size_t)p->n);
    return NC_OK;
}

/* 16 rows per work-item, in groups of the device's wg_fused (unless a test
 * overrides the work-group size) */
static nc_status run_fused_items(nc_backend *be, cl_kernel k, const char *name, size_t items)
{
    clb *b = CLB(be);
    size_t save = b->wg_override;
    if (!save)
        b->wg_override = b->cl->tun.wg_fused > 0 ? b->cl->tun.wg_fused : 1;
    size_t it[1] = {items};
    nc_status s = run_kernel(be, k, name, 1, it);
    b->wg_override = save;
    return s;
}
static nc_status run_fused(nc_backend *be, cl_kernel k, const char *name, int n)
{
    return run_fused_items(be, k, name, (size_t)(n + 15) / 16);
}

/* the weights of p's layers packed for the fused kernels (w^T and w, padded;
 * nc_mlp_fused_table's layout) into the grow-only fpk */
static nc_status fused_pack(nc_backend *be, const nc_mlp_fused_params *p, nc_buf *table, nc_buf *params)
{
    int32_t tab[NC_FUSED_MAX_LAYERS * NC_FUSED_TAB];
    size_t floats = nc_mlp_fused_table(p, tab);
    int cols = 0; /* the widest padded row (Kp > K: every column of w^T and the bias row too) */
    for (int j = 0; j < p->n_layers; j++)
        cols = tab[NC_FUSED_TAB * j + NC_FT_KP] > cols ? tab[NC_FUSED_TAB * j + NC_FT_KP] : cols;
    NC_CHECK(scratch(be, &CLB(be)->fpk, floats * sizeof(float)));
    KERNEL("linear", "mlp_fused_pack");
    NC_CHECK(kargs(be, k, kname_, "iibbb", p->n_layers, cols, table, params, CLB(be)->fpk));
    RUN1((size_t)p->n_layers * (size_t)cols);
    return NC_OK;
}

static nc_status cb_mlp_fused_fwd(nc_backend *be, const nc_mlp_fused_params *p, const nc_mlp_fused_args *a)
{
    if (p->n <= 0)
        return NC_OK;
    NC_CHECK(fused_pack(be, p, a->table, a->params));
    KERNEL("linear", "mlp_fused_fwd");
    nc_buf *y[NC_FUSED_MAX_LAYERS];
    for (int j = 0; j < NC_FUSED_MAX_LAYERS; j++)
        y[j] = j < p->n_layers ? a->out[j] : a->out[0]; /* unused slots: any valid buffer */
    nc_buf *pk = CLB(be)->fpk;
    NC_CHECK(kargs(be, k, kname_, "iibbbbbbbbbbbb", p->n, p->n_layers, a->table, pk,
                   a->inputs[0] ? a->inputs[0] : pk, a->inputs[1] ? a->inputs[1] : pk, y[0], y[1], y[2], y[3],
                   y[4], y[5], y[6], y[7]));
    NC_CHECK(run_fused(be, k, kname_, p->n));
    return NC_OK;
}

static nc_status cb_mlp_fused_bwd(nc_backend *be, const nc_mlp_fused_params *p, const nc_mlp_fused_bwd_args *a)
{
    if (p->n <= 0)
        return NC_OK;
    NC_CHECK(fused_pack(be, p, a->table, a->params));
    KERNEL("linear", "mlp_fused_bwd");
    nc_buf *y[NC_FUSED_MAX_LAYERS], *d[NC_FUSED_MAX_LAYERS];
    for (int j = 0; j < NC_FUSED_MAX_LAYERS; j++) {
        y[j] = j < p->n_layers ? a->y[j] : a->y[0];
        d[j] = j < p->n_layers ? a->d[j] : a->d[0];
    }
    NC_CHECK(kargs(be, k, kname_, "iiibbbbbbbbbbbbbbbbbbbb", p->n, p->n_layers, a->out_mask, a->table,
                   CLB(be)->fpk, a->gx[0], a->gx[1], y[0], y[1], y[2], y[3], y[4], y[5], y[6], y[7], d[0], d[1],
                   d[2], d[3], d[4], d[5], d[6], d[7]));
    NC_CHECK(run_fused(be, k, kname_, p->n));
    return NC_OK;
}

/* one work-item a chunk of NC_FUSED_GRAD_CHUNK rows, its partial sums
 * (nc_mlp_fused_grad_layout) then added in order into grads */
static nc_status grad_sum(nc_backend *be, const nc_mlp_fused_params *p, nc_buf *table, int n_part, int n_chunks,
                          int accum, nc_buf *part, nc_buf *grads)
{
    KERNEL("linear", "mlp_fused_grad_sum");
    NC_CHECK(kargs(be, k, kname_, "ibiiibb", p->n_layers, table, n_part, n_chunks, accum, part, grads));
    RUN1((size_t)n_part / 16);
    return NC_OK;
}

static nc_status cb_mlp_fused_grad(nc_backend *be, const nc_mlp_fused_params *p, const nc_mlp_fused_grad_args *a)
{
    int n_part = (int)nc_mlp_fused_grad_layout(p, NULL);
    if (p->n <= 0) /* no rows: zero gradients, or nothing to add */
        return a->accum ? NC_OK : grad_sum(be, p, a->table, n_part, 0, 0, a->grads, a->grads);
    NC_CHECK(fused_pack(be, p, a->table, a->params));
    int n_chunks = (int)cdiv((size_t)p->n, NC_FUSED_GRAD_CHUNK);
    NC_CHECK(scratch(be, &CLB(be)->part, (size_t)n_chunks * n_part * sizeof(float)));
    KERNEL("linear", "mlp_fused_grad");
    nc_buf *d[NC_FUSED_MAX_LAYERS], *pk = CLB(be)->fpk;
    for (int j = 0; j < NC_FUSED_MAX_LAYERS; j++)
        d[j] = j < p->n_layers && (a->out_mask >> j & 1) ? a->d[j] : pk; /* unread slots: any valid buffer */
    NC_CHECK(kargs(be, k, kname_, "iiiiibbbbbbbbbbbbbbb", p->n, p->n_layers, a->out_mask, NC_FUSED_GRAD_CHUNK,
                   n_part, a->table, pk, a->inputs[0] ? a->inputs[0] : pk, a->inputs[1] ? a->inputs[1] : pk,
                   a->gx[0], a->gx[1], d[0], d[1], d[2], d[3], d[4], d[5], d[6], d[7], CLB(be)->part));
    NC_CHECK(run_fused_items(be, k, kname_, (size_t)n_chunks));
    return grad_sum(be, p, a->table, n_part, n_chunks, a->accum, CLB(be)->part, a->grads);
}

static nc_status cb_contract_fwd(nc_backend *be, const nc_contract_params *p, const nc_contract_fwd_args *a)
{
    KERNEL("contract", "contract_fwd");
    NC_CHECK(kargs(be, k, kname_, "iibb", p->n, p->norm, a->x, a->y));
    RUN1(p->n);
    return NC_OK;
}

static nc_status cb_contract_bwd(nc_backend *be, const nc_contract_params *p, const nc_contract_bwd_args *a)
{
    KERNEL("contract", "contract_bwd");
    NC_CHECK(kargs(be, k, kname_, "iibbb", p->n, p->norm, a->x, a->dy, a->dx));
    RUN1(p->n);
    return NC_OK;
}

static nc_status cb_nonfinite(nc_backend *be, const nc_nonfinite_params *p, const nc_nonfinite_args *a)
{
    if (p->n <= 0)
        return NC_OK;
    KERNEL("optim", "nonfinite_flag");
    NC_CHECK(kargs(be, k, kname_, "ibb", p->n, a->x, a->flag));
    RUN1(p->n);
    return NC_OK;
}

nc_status nc_cl_backend_create(const nc_cl_options *opt, nc_backend **out)
{
    nc_cl_options def = {0};
    if (!opt)
        opt = &def;
    nc_cl_ctx *cl;
    NC_CHECK(nc_cl_ctx_create(opt->device, opt->extra_build, &cl));
    nc_backend *be = calloc(1, sizeof *be);
    clb *b = calloc(1, sizeof *b);
    if (!be || !b) {
        free(be);
        free(b);
        nc_cl_ctx_destroy(cl);
        return nc_set_error(NC_ERR_NOMEM, "out of host memory");
    }
    b->cl = cl;
    b->wg_override = opt->wg_override;
    be->name = cl->device_name;
    be->impl = b;
    be->build_id = 0; /* below, once the tunables are settled */
    be->buf_alloc = cb_alloc;
    be->buf_free = cb_free;
    be->buf_write = cb_write;
    be->buf_read = cb_read;
    be->buf_fill0 = cb_fill0;
    be->buf_view = cb_view;
    {
        cl_uint bits = 0; /* sub-buffer offsets must be aligned to this (queried) */
        clGetDeviceInfo(cl->device, CL_DEVICE_MEM_BASE_ADDR_ALIGN, sizeof bits, &bits, NULL);
        be->view_align = bits >= 8 ? bits / 8 : 128;
        if (be->view_align < 64)
            be->view_align = 64;
    }
    be->finish = cb_finish;
    be->destroy = cb_destroy;
    be->encode_fwd = cb_encode_fwd;
    be->encode_bwd = cb_encode_bwd;
    be->linear_fwd = cb_linear_fwd;
    be->linear_bwd = cb_linear_bwd;
    be->rays = cb_rays;
    be->rays_bwd = cb_rays_bwd;
    be->points_bwd = cb_points_bwd;
    be->hash_dx = cb_hash_dx;
    be->cam_correct_fwd = cb_cam_correct_fwd;
    be->cam_correct_bwd = cb_cam_correct_bwd;
    be->sample = cb_sample;
    be->points = cb_points;
    be->composite_fwd = cb_composite_fwd;
    be->composite_bwd = cb_composite_bwd;
    be->gather_rows = cb_gather_rows;
    be->resample = cb_resample;
    be->gather = cb_gather;
    be->mse = cb_mse;
    be->adam = cb_adam;
    be->nonfinite = cb_nonfinite;
    be->contract_fwd = cb_contract_fwd;
    be->contract_bwd = cb_contract_bwd;
    be->mlp_fused_fwd = cb_mlp_fused_fwd;
    be->fused_mlp = cl->tun.wg_fused > 0;
    be->mlp_fused_bwd = cb_mlp_fused_bwd;
    be->mlp_fused_grad = cb_mlp_fused_grad;
    be->hash_fwd = cb_hash_fwd;
    be->hash_bwd = cb_hash_bwd;
    be->occ_points = cb_occ_points;
    be->occ_update = cb_occ_update;
    be->march = cb_march;
    nc_status ts = nc_cl_tune_first_use(be, cl, opt->retune);
    if (ts != NC_OK) {
        be->destroy(be);
        return ts;
    }
    be->build_id = nc_cl_ctx_build_id(cl);
    nc_cl_tune_describe(cl, b->tunables, sizeof b->tunables);
    be->tunables = b->tunables;
    *out = be;
    return NC_OK;
}
