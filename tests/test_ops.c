/* Every op on the OpenCL device against the scalar reference, on each of its
 * descriptor's test shapes, each backend run twice with different NaN fills.
 * usage: test_ops [--max-work W] [OP_NAME...]  (default: all ops; a name that
 *        is no descriptor's fails)
 *        --max-work W: only the shapes whose flops + bytes are at most W, and
 *        always the cheapest one of each op (the subset for slow devices such
 *        as Oclgrind's simulator)
 *        --shape I[,J...]: only these test shapes of each op named
 *        --fresh: a new OpenCL backend (context, queue, scratch buffers) for
 *        every shape: Oclgrind 21.10 reports reads of a buffer as
 *        uninitialised when it was created, larger, where a released one had
 *        been, although a kernel wrote it first (tests/oclgrind_repro.c shows
 *        it with nothing of nerfcl), and the scratch buffers grow that way
 *        from shape to shape
 *        test_ops --expect NAME...: the descriptors' names must be exactly
 *        these (meson's list, read from include/nerfcl/op_list.h) */
#include <stdlib.h>
#include <string.h>

#include "harness.h"

static double work(const nc_op_desc *op, int s)
{
    return op->flops(&op->test_shapes[s]) + op->bytes(&op->test_shapes[s]);
}

static int fresh; /* --fresh: a new OpenCL backend for every shape (see main) */
static unsigned only_shapes; /* --shape I[,J..]: only these test shapes (debugging); 0: all */

static nc_backend *cl;

static void run_op(nc_backend *ref, const nc_op_desc *op, double max_work)
{
    int cheapest = 0;
    for (int s = 1; s < op->n_test_shapes; s++)
        if (work(op, s) < work(op, cheapest))
            cheapest = s;
    for (int s = 0; s < op->n_test_shapes; s++) {
        if ((max_work > 0 && s != cheapest && work(op, s) > max_work) || (only_shapes && !(only_shapes >> s & 1)))
            continue;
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
        if (fresh) {
            nc_backend_destroy(cl);
            cl = th_open_cl(getenv("NERFCL_TEST_BUILD_OPTIONS"), 0);
        }
        int ra = th_run_twice(cl, &c, TH_FILL_CL_A, TH_FILL_CL_B, a);
        int rb = th_run_twice(ref, &c, TH_FILL_REF_A, TH_FILL_REF_B, b);
        CHECK(ra == 0 && rb == 0, "%s: run, guard, input or second-run failure", name);
        if (ra == 0 && rb == 0)
            CHECK(th_compare_case(&c, a, b), "%s: OpenCL differs from the reference", name);
        th_free_outputs(&c, a);
        th_free_outputs(&c, b);
        nc_op_case_free(&c);
        fprintf(stderr, "  done %s\n", name);
    }
}

static int expect(int n, char **names)
{
    int ok = 1, count = 0;
    for (int i = 0; nc_op_descs[i]; i++, count++) {
        int found = 0;
        for (int k = 0; k < n; k++)
            found |= strcmp(names[k], nc_op_descs[i]->name) == 0;
        if (!found)
            fprintf(stderr, "FAIL: descriptor %s has no test in meson's list\n", nc_op_descs[i]->name);
        ok &= found;
    }
    for (int k = 0; k < n; k++) {
        int found = 0;
        for (int i = 0; nc_op_descs[i]; i++)
            found |= strcmp(names[k], nc_op_descs[i]->name) == 0;
        if (!found)
            fprintf(stderr, "FAIL: meson's list names %s, which is no descriptor\n", names[k]);
        ok &= found;
    }
    CHECK(ok && n == count, "the %d descriptors are exactly meson's %d test names", count, n);
    return th_finish("test_ops --expect");
}

int main(int argc, char **argv)
{
    if (argc > 1 && strcmp(argv[1], "--expect") == 0)
        return expect(argc - 2, argv + 2);
    double max_work = 0;
    int first = 1;
    for (;;) {
        if (argc > first + 1 && strcmp(argv[first], "--max-work") == 0)
            max_work = atof(argv[first + 1]);
        else if (argc > first && strcmp(argv[first], "--fresh") == 0) {
            fresh = 1;
            first--;
        } else if (argc > first + 1 && strcmp(argv[first], "--shape") == 0)
            for (const char *q = argv[first + 1]; *q; q += strcspn(q, ","), q += *q == ',')
                only_shapes |= 1u << (atoi(q) & 31);
        else
            break;
        first += 2;
    }
    for (int k = first; k < argc; k++) {
        int known = 0;
        for (int i = 0; nc_op_descs[i]; i++)
            known |= strcmp(argv[k], nc_op_descs[i]->name) == 0;
        if (!known) {
            fprintf(stderr, "test_ops: no op is named '%s'\n", argv[k]);
            return 1;
        }
    }
    cl = th_open_cl(getenv("NERFCL_TEST_BUILD_OPTIONS"), 0);
    nc_backend *ref = th_open_ref();
    printf("device: %s\n", cl->name);
    const char *want_dev = getenv("NERFCL_TEST_DEVICE_IS"); /* the suite's device, or a failure */
    if (want_dev && !strstr(cl->name, want_dev)) {
        fprintf(stderr, "FAIL: the device is '%s', not the '%s' this suite is for\n", cl->name, want_dev);
        return 1;
    }
    for (int i = 0; nc_op_descs[i]; i++) {
        int want = argc <= first;
        for (int k = first; k < argc; k++)
            want |= strcmp(argv[k], nc_op_descs[i]->name) == 0;
        if (want)
            run_op(ref, nc_op_descs[i], max_work);
    }
    nc_backend_destroy(cl);
    nc_backend_destroy(ref);
    return th_finish("test_ops");
}
