/* Test harness: run an op case on a backend into guarded buffers, compare
 * kernel output with the reference (class check, |a-b| <= atol + rtol|b|,
 * normalized MSE), and count results. */
#ifndef NERFCL_TEST_HARNESS_H
#define NERFCL_TEST_HARNESS_H

#include <stdio.h>

#include "nerfcl/backend.h"
#include "nerfcl/op_desc.h"

#define GUARD_ELEMS 64

typedef struct {
    int passed, failed;
} th_counts;
extern th_counts th_total;

#define CHECK(cond, ...)                                                     \
    do {                                                                     \
        if (cond) {                                                          \
            th_total.passed++;                                               \
        } else {                                                             \
            th_total.failed++;                                               \
            fprintf(stderr, "FAIL %s:%d: %s: ", __FILE__, __LINE__, #cond); \
            fprintf(stderr, __VA_ARGS__);                                    \
            fprintf(stderr, "\n");                                           \
        }                                                                    \
    } while (0)

/* The OpenCL backend for tests: $NERFCL_DEVICE or the default device.  No
 * device is a failure, never a skip.  extra: extra build options or NULL. */
nc_backend *th_open_cl(const char *extra, size_t wg_override);
nc_backend *th_open_ref(void);

/* Run case c on be: outputs pre-filled with `pattern` (guard bytes), GUARD_ELEMS
 * guard elements after every buffer.  out[i] receives tensor i's contents
 * (malloc'd, count elements) for OUT/INOUT tensors.  Returns 0 when the run
 * succeeded and no guard was touched. */
int th_run_case(nc_backend *be, nc_op_case *c, unsigned char pattern, void **out);
void th_free_outputs(nc_op_case *c, void **out);

/* Compare float arrays a (candidate) with b (reference).  Prints the worst
 * elements on failure; returns 1 if equal within tolerance. */
int th_compare_f32(const char *what, const float *a, const float *b, size_t n, double atol,
                   double rtol, double nmse_max);
int th_compare_exact(const char *what, const void *a, const void *b, size_t n);
/* Compare every output tensor of case c: cand vs ref. */
int th_compare_case(const nc_op_case *c, void **cand, void **ref);

/* Print "N passed, N failed" and return the exit code. */
int th_finish(const char *name);

/* helpers for hand-made inputs */
nc_buf *th_upload(nc_backend *be, const void *data, size_t bytes);
void th_download(nc_buf *b, void *dst, size_t bytes);

#endif
