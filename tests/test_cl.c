/* The OpenCL layer's own checks: every launcher's argument format is
 * checked against the kernel's declaration (clGetKernelArgInfo), so a
 * missing, extra, swapped or mistyped argument fails with one line instead
 * of running with garbage.  Each wrong format below must be refused. */
#include <string.h>

#include "harness.h"
#include "cl/cl_ctx.h"

int main(void)
{
    nc_cl_ctx *c = NULL;
    if (nc_cl_ctx_create(NULL, "", &c) != NC_OK) {
        fprintf(stderr, "FATAL: the tests need a real OpenCL device: %s\n", nc_last_error());
        return 1;
    }
    /* occ_update(int first_cell, int n_cells, float decay, float threshold, int contract, int G,
     *            float bx, float by, float bz, float bsize,
     *            global const float *sigma, global float *density, global int *occ) */
    cl_kernel k;
    CHECK(nc_cl_kernel(c, "occ", "occ_update", &k) == NC_OK, "%s", nc_last_error());
    CHECK(nc_cl_check_args(c, k, "occ_update", "iiffiiffffbbb") == NC_OK, "the right format passes: %s", nc_last_error());
    const char *wrong[] = {"iiffiiffffbb",  "iiffiiffffbbbb", "iiffiifffbfbb", "iuffiiffffbbb",
                           "iiifiiffffbbb", "iiffiiffffbbi",  "fiffiiffffbbb", "iiffiiffffkbb"};
    for (size_t i = 0; i < sizeof wrong / sizeof *wrong; i++) {
        nc_status s = nc_cl_check_args(c, k, "occ_update", wrong[i]);
        CHECK(s != NC_OK, "format %s for occ_update is refused", wrong[i]);
        if (s != NC_OK)
            printf("refused %-9s: %s\n", wrong[i], nc_last_error());
    }
    /* vector and key arguments: hash_fwd(int x4, int16 res, float x5, 3 buffers),
     * march(..., uint2 key, uint step, ...) */
    CHECK(nc_cl_kernel(c, "hash", "hash_fwd", &k) == NC_OK, "%s", nc_last_error());
    CHECK(nc_cl_check_args(c, k, "hash_fwd", "iiiiRfffffbbb") == NC_OK, "hash_fwd's format passes: %s", nc_last_error());
    CHECK(nc_cl_check_args(c, k, "hash_fwd", "iiiiifffffbbb") != NC_OK, "an int where hash_fwd takes int16 is refused");
    CHECK(nc_cl_kernel(c, "occ", "march", &k) == NC_OK, "%s", nc_last_error());
    CHECK(nc_cl_check_args(c, k, "march", "iiiiifffffiifkubbbbbbbbbb") == NC_OK, "march's format passes: %s",
          nc_last_error());
    CHECK(nc_cl_check_args(c, k, "march", "iiiiifffffiifukbbbbbbbbbb") != NC_OK, "key and step swapped are refused");
    nc_cl_ctx_destroy(c);
    return th_finish("test_cl");
}
