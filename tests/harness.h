/* Test harness: run an op case on a backend into guarded buffers, compare
 * kernel output with the reference (class check, |a-b| <= atol + rtol|b|,
 * normalized MSE), and count results. */
#ifndef NERFCL_TEST_HARNESS_H
#define NERFCL_TEST_HARNESS_H

#include <stdint.h>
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

/* Fill words for outputs and guards: NaNs with a payload of their own per
 * backend and per run, so an element a backend did not write is NaN where
 * the other backend's is a number (the class check fails), and differs
 * between that backend's two runs (th_run_twice fails). */
#define TH_FILL_CL_A 0x7fc0c1a1u
#define TH_FILL_CL_B 0xffa0c1b2u /* negative, signalling: another class of NaN */
#define TH_FILL_REF_A 0x7fc0fe01u
#define TH_FILL_REF_B 0xff90fe02u

/* Run case c on be: every element of the OUT tensors and GUARD_ELEMS guard
 * elements after every buffer pre-filled with the 32-bit word `fill`.
 * out[i] receives tensor i's contents (malloc'd, count elements) for
 * OUT/INOUT tensors.  Returns 0 when the run succeeded, no guard was touched
 * and no input changed. */
int th_run_case(nc_backend *be, nc_op_case *c, uint32_t fill, void **out);
/* Run case c twice on be, outputs pre-filled with fill_a, then fill_b; the
 * two runs' outputs must be bit-identical (an unwritten element is not).
 * out receives the first run's outputs.  Returns 0 when both runs succeeded
 * and agree. */
int th_run_twice(nc_backend *be, nc_op_case *c, uint32_t fill_a, uint32_t fill_b, void **out);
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
