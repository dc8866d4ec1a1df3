/* Every op on the OpenCL device against the scalar reference, on each of its
 * descriptor's test shapes.  usage: test_ops [OP_NAME...] (default: all). */
#include <stdlib.h>
#include <string.h>

#include "harness.h"

static void run_op(nc_backend *cl, nc_backend *ref, const nc_op_desc *op)
{
    for (int s = 0; s < op->n_test_shapes; s++) {
        nc_op_case c = {0};
        c.op = op;
        c.shape = op->test_shapes[s];
        char name[256];
        nc_op_shape_str(&c, name, sizeof name);
        if (op->setup(&c, &c.shape, 1234 + (uint64_t)s) != NC_OK) {
            CHECK(0, "%s: setup: %s", name, nc_last_error());
            continue;
        }
        void *a[NC_CASE_MAX_T] = {0}, *b[NC_CASE_MAX_T] = {0};
        int ra = th_run_case(cl, &c, 0x88, a);
        int rb = th_run_case(ref, &c, 0x77, b);
        CHECK(ra == 0 && rb == 0, "%s: run or guard failure", name);
        if (ra == 0 && rb == 0)
            CHECK(th_compare_case(&c, a, b), "%s: OpenCL differs from the reference", name);
        th_free_outputs(&c, a);
        th_free_outputs(&c, b);
        nc_op_case_free(&c);
        fprintf(stderr, "  done %s\n", name);
    }
}

int main(int argc, char **argv)
{
    nc_backend *cl = th_open_cl(getenv("NERFCL_TEST_BUILD_OPTIONS"), 0);
    nc_backend *ref = th_open_ref();
    printf("device: %s\n", cl->name);
    for (int i = 0; nc_op_descs[i]; i++) {
        int want = argc < 2;
        for (int k = 1; k < argc; k++)
            want |= strcmp(argv[k], nc_op_descs[i]->name) == 0;
        if (want)
            run_op(cl, ref, nc_op_descs[i]);
    }
    nc_backend_destroy(cl);
    nc_backend_destroy(ref);
    return th_finish("test_ops");
}
