/* Determinism: the same op twice gives bit-identical results, and so do
 * work-group sizes 8, 32 and the default (by construction: every output is
 * summed by one work-item in a fixed order, the loss in fixed chunks, the
 * hash gradient in integers).  Also: Philox known answers, and the
 * kernel's generator equals the host's bit for bit. */
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "nerfcl/rng.h"

static void philox_kat(void)
{
    /* Random123 known-answer vectors for philox4x32_10 */
    nc_philox_out a = nc_philox4x32_10(0, 0, 0, 0, 0, 0);
    CHECK(a.v[0] == 0x6627e8d5u && a.v[1] == 0xe169c58du && a.v[2] == 0xbc57ac4cu && a.v[3] == 0x9b00dbd8u,
          "philox(0; 0) = %08x %08x %08x %08x", a.v[0], a.v[1], a.v[2], a.v[3]);
    nc_philox_out b = nc_philox4x32_10(~0u, ~0u, ~0u, ~0u, ~0u, ~0u);
    CHECK(b.v[0] == 0x408f276du && b.v[1] == 0x41c83b0eu && b.v[2] == 0xa20bc7c6u && b.v[3] == 0x6d5451fdu,
          "philox(ff; ff) = %08x %08x %08x %08x", b.v[0], b.v[1], b.v[2], b.v[3]);
    nc_philox_out c = nc_philox4x32_10(0x243f6a88u, 0x85a308d3u, 0x13198a2eu, 0x03707344u, 0xa4093822u, 0x299f31d0u);
    CHECK(c.v[0] == 0xd16cfe09u && c.v[1] == 0x94fdccebu && c.v[2] == 0x5001e420u && c.v[3] == 0x24126ea1u,
          "philox(pi; pi) = %08x %08x %08x %08x", c.v[0], c.v[1], c.v[2], c.v[3]);
}

/* near 0, far 1, one sample per ray: the kernel writes t = u exactly */
static void kernel_rng_matches_host(nc_backend *cl)
{
    enum { R = 4096 };
    float *nr = calloc(R, 4), *fr = malloc(4 * R), *t = malloc(4 * R);
    for (int i = 0; i < R; i++)
        fr[i] = 1.0f;
    nc_sample_params p = {R, 1, 0, 0, 0x123456789abcdefull, 42, 1e10f};
    nc_buf *bn = th_upload(cl, nr, 4 * R), *bf = th_upload(cl, fr, 4 * R), *bt = th_upload(cl, NULL, 4 * R);
    nc_buf *bd = th_upload(cl, NULL, 4 * R), *bs = th_upload(cl, NULL, 4 * R), *bc = th_upload(cl, NULL, 4 * R);
    nc_sample_args a = {bn, bf, bt, bd, bs, bc};
    CHECK(cl->sample(cl, &p, &a) == NC_OK, "%s", nc_last_error());
    th_download(bt, t, 4 * R);
    int same = 0;
    for (int r = 0; r < R; r++)
        same += t[r] == nc_rng_uniform(p.seed, (uint32_t)r, 0, NC_RNG_STRATIFIED, p.step);
    CHECK(same == R, "kernel Philox uniform equals the host's bit for bit (%d of %d)", same, R);
    nc_buf *all[] = {bn, bf, bt, bd, bs, bc};
    for (int i = 0; i < 6; i++)
        nc_buf_release(all[i]);
    free(nr); free(fr); free(t);
}

/* every test shape of op_name on the backends be[0..nb) (at most 8, each
 * destroyed after): the outputs must be the same bits as be[0]'s */
static void same_bits_on_backends(const char *op_name, nc_backend **be, int nb, uint64_t seed, const char *what)
{
    const nc_op_desc *op = NULL;
    for (int i = 0; nc_op_descs[i]; i++)
        if (!strcmp(nc_op_descs[i]->name, op_name))
            op = nc_op_descs[i];
    for (int s = 0; s < op->n_test_shapes; s++) {
        nc_op_case c = {0};
        c.op = op;
        c.shape = op->test_shapes[s];
        op->setup(&c, &c.shape, seed);
        void *o[8][NC_CASE_MAX_T] = {{0}};
        int ok = 1;
        for (int k = 0; k < nb; k++) /* the first with one NaN fill, the rest with another */
            ok &= th_run_case(be[k], &c, k ? TH_FILL_CL_B : TH_FILL_CL_A, o[k]) == 0;
        for (int k = 1; k < nb && ok; k++)
            for (int t = 0; t < c.n_t; t++)
                if (c.t[t].role != NC_IN)
                    ok &= memcmp(o[0][t], o[k][t], c.t[t].count * 4) == 0;
        char name[256];
        nc_op_shape_str(&c, name, sizeof name);
        CHECK(ok, "%s: %s give the same bits", name, what);
        for (int k = 0; k < nb; k++)
            th_free_outputs(&c, o[k]);
        nc_op_case_free(&c);
    }
    for (int k = 0; k < nb; k++)
        nc_backend_destroy(be[k]);
}

/* The hash backward sums a run of samples that share a cell privately
 * (NERFCL_HASH_RUN, 16 on GPUs) before its atomic adds, or a work-item owns
 * a level and adds without atomics (-1, CPUs' default): integer sums, so the
 * same bits as one add per sample, for any run length and any forced
 * work-group size (7, 128). */
static void hash_runs_identical(void)
{
    const char *runs[4] = {"1", "7", "64", "-1"};
    nc_backend *be[7];
    be[0] = th_open_cl(NULL, 0);
    for (int k = 0; k < 4; k++) {
        setenv("NERFCL_HASH_RUN", runs[k], 1);
        be[k + 1] = th_open_cl(NULL, 0);
    }
    unsetenv("NERFCL_HASH_RUN");
    be[5] = th_open_cl(NULL, 7);
    be[6] = th_open_cl(NULL, 128);
    same_bits_on_backends("hash_bwd", be, 7, 5,
                          "the device's default, runs of 1, 7 and 64 samples, a level a work-item, and work-groups of "
                          "7 and 128");
}

/* The hash backward's accumulator persists between calls (hash_bwd_finish
 * sets each word back to 0, the next call clears the last NaN flag): every
 * test shape after a call whose NaN flag lies among its slots (a smaller
 * table's, raised) must give the bits a fresh backend gives. */
static void hash_bwd_after_nan_identical(void)
{
    const nc_op_desc *op = NULL;
    for (int i = 0; nc_op_descs[i]; i++)
        if (!strcmp(nc_op_descs[i]->name, "hash_bwd"))
            op = nc_op_descs[i];
    nc_backend *used = th_open_cl(NULL, 0);
    for (int s = 0; s < op->n_test_shapes; s++) {
        nc_op_case nan_c = {0}, c = {0};
        nan_c.op = c.op = op;
        nan_c.shape = (nc_shape){{93, 2, 8, 8, 3, 0, 4}};
        c.shape = op->test_shapes[s];
        op->setup(&nan_c, &nan_c.shape, 5);
        op->setup(&c, &c.shape, 5);
        void *o_nan[NC_CASE_MAX_T] = {0}, *o_used[NC_CASE_MAX_T] = {0}, *o_fresh[NC_CASE_MAX_T] = {0};
        nc_backend *fresh = th_open_cl(NULL, 0);
        int ok = th_run_case(used, &nan_c, TH_FILL_CL_A, o_nan) == 0 && th_run_case(used, &c, TH_FILL_CL_A, o_used) == 0 &&
                 th_run_case(fresh, &c, TH_FILL_CL_A, o_fresh) == 0;
        for (int t = 0; t < c.n_t && ok; t++)
            if (c.t[t].role != NC_IN)
                ok &= memcmp(o_used[t], o_fresh[t], c.t[t].count * 4) == 0;
        char name[256];
        nc_op_shape_str(&c, name, sizeof name);
        CHECK(ok, "%s after a raised NaN flag: the bits of a fresh backend", name);
        th_free_outputs(&nan_c, o_nan);
        th_free_outputs(&c, o_used);
        th_free_outputs(&c, o_fresh);
        nc_op_case_free(&nan_c);
        nc_op_case_free(&c);
        nc_backend_destroy(fresh);
    }
    nc_backend_destroy(used);
}

/* An op's two forms, picked by the 0/1 environment switch env: the same
 * bits on every test shape of op_name.  The hash forward for 2 features
 * (kernels/hash.cl): a work-item per point and level (GPUs), 8 points a
 * work-item in vector lanes (CPUs), the same operations per point.  Adam
 * (kernels/optim.cl): a parameter a work-item (GPUs), 16 in vector lanes
 * (CPUs), each lane the same operations, with and without the skip flag and
 * with a tail past the last 16.  The weight gradients' chunk sums
 * (kernels/linear.cl): an output a work-item (GPUs), 32 in vector lanes
 * (CPUs), each over the chunks in order. */
static void forms_identical(const char *op_name, const char *env, uint64_t seed, const char *what)
{
    nc_backend *be[2];
    for (int k = 0; k < 2; k++) {
        setenv(env, k ? "1" : "0", 1);
        be[k] = th_open_cl(NULL, 0);
    }
    unsetenv(env);
    same_bits_on_backends(op_name, be, 2, seed, what);
}

/* The GEMM's register block and work-group size (the tunables tuned on
 * first use, cl_tune.c) leave every output the same chain of fmas over k in
 * order, so the same bits: the built-in block against the ops tests' 5 x 1
 * x 8, 7 x 2 x 16 and 3 x 2 x 8 with 4 x 4 work-groups (their kernels
 * shared through PoCL's cache), on every linear and fused-MLP shape (the
 * fused backward's weight gradients are GEMMs; mlp_fused_grad's sums run
 * over its fixed chunks' rows in order whatever the vector width).  This is why the build id
 * leaves them out and ranks tuned apart agree. */
static void gemm_blocks_identical(void)
{
    static const char *const ops[] = {"linear_fwd", "linear_bwd", "mlp_fused_bwd", "mlp_fused_grad"};
    static const char *const blocks[] = {"5,8,16,1,1", "7,16,16,1,2", "3,8,4,4,2"};
    for (int o = 0; o < 4; o++) {
        nc_backend *be[4];
        unsetenv("NERFCL_TUNE");
        be[0] = th_open_cl(NULL, 0);
        for (int k = 0; k < 3; k++) {
            setenv("NERFCL_TUNE", blocks[k], 1);
            be[k + 1] = th_open_cl(NULL, 0);
        }
        unsetenv("NERFCL_TUNE");
        same_bits_on_backends(ops[o], be, 4, 7, "the built-in GEMM block and 5x1x8, 7x2x16, 3x2x8 (4x4 groups)");
    }
}

int main(void)
{
    philox_kat();
    gemm_blocks_identical();
    nc_backend *cl = th_open_cl(NULL, 0);
    nc_backend *wg8 = th_open_cl(NULL, 8), *wg32 = th_open_cl(NULL, 32);
    kernel_rng_matches_host(cl);
    hash_runs_identical();
    forms_identical("hash_fwd", "NERFCL_HASH_FWD8", 6, "hash_fwd and hash_fwd8");
    hash_bwd_after_nan_identical();
    forms_identical("adam", "NERFCL_ADAM16", 0, "adam_step and adam_step16");
    forms_identical("linear_bwd", "NERFCL_REDUCE32", 4, "linear_reduce and linear_reduce32");
    for (int i = 0; nc_op_descs[i]; i++) {
        const nc_op_desc *op = nc_op_descs[i];
        /* a mid-sized shape with tails: the third test shape */
        nc_op_case c = {0};
        c.op = op;
        c.shape = op->test_shapes[op->n_test_shapes > 3 ? 3 : op->n_test_shapes - 1];
        char name[256];
        nc_op_shape_str(&c, name, sizeof name);
        op->setup(&c, &c.shape, 99);
        void *a[NC_CASE_MAX_T] = {0}, *b[NC_CASE_MAX_T] = {0}, *w8[NC_CASE_MAX_T] = {0}, *w32[NC_CASE_MAX_T] = {0};
        int ok = th_run_case(cl, &c, TH_FILL_CL_A, a) == 0 && th_run_case(cl, &c, TH_FILL_CL_B, b) == 0 &&
                 th_run_case(wg8, &c, TH_FILL_CL_B, w8) == 0 && th_run_case(wg32, &c, TH_FILL_CL_A, w32) == 0;
        CHECK(ok, "%s: runs", name);
        if (ok) {
            int ident = 1, wg_ident = 1;
            for (int t = 0; t < c.n_t; t++)
                if (c.t[t].role != NC_IN) {
                    ident &= memcmp(a[t], b[t], c.t[t].count * 4) == 0;
                    wg_ident &= memcmp(a[t], w8[t], c.t[t].count * 4) == 0 && memcmp(a[t], w32[t], c.t[t].count * 4) == 0;
                }
            CHECK(ident, "%s: two runs are bit-identical", name);
            CHECK(wg_ident, "%s: work-group sizes 8, 32 and the default give bit-identical outputs", name);
        }
        th_free_outputs(&c, a);
        th_free_outputs(&c, b);
        th_free_outputs(&c, w8);
        th_free_outputs(&c, w32);
        nc_op_case_free(&c);
    }
    nc_backend_destroy(cl);
    nc_backend_destroy(wg8);
    nc_backend_destroy(wg32);
    return th_finish("test_determinism");
}
