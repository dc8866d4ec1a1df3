/* The OpenCL device layer: device selection, one context and in-order queue,
 * programs built once per (source, options) and cached, kernels cached per
 * program.  Tunables are -D macros with per-device defaults. */
#ifndef NERFCL_CL_CTX_H
#define NERFCL_CL_CTX_H

#define CL_TARGET_OPENCL_VERSION 120
#include <CL/cl.h>
#include <stdint.h>
#include <stdio.h>

#include "nerfcl/status.h"

#define NC_CL_MAX_PROGRAMS 32
#define NC_CL_MAX_KERNELS 64
#define NC_CL_MAX_SHAPES 64

typedef struct {
    int TM, VW, VN; /* GEMM register block: TM rows x VN vectors of VW columns (VW = 8 or 16, VN = 1 or 2) */
    size_t wg1d;    /* work-group size of 1D kernels */
    size_t wg_fused; /* of the fused small-MLP kernels (16 rows per work-item); 0: the
                        device takes the layer-by-layer GEMMs instead */
    size_t wg2d[2]; /* work-group size of the GEMM kernels */
    int kchunk;     /* batch rows per weight-gradient partial sum, at most (wide layers take fewer:
                       dw_chunk, cl_backend.c) */
    int hash_run;   /* consecutive samples per work-item of the hash backward (summed privately
                       while they share a cell; 1: one work-item per sample) */
    int hash_fwd8;  /* 1: the hash forward for 2 features as hash_fwd8 (8 points a work-item, in
                       vector lanes), 0: hash_fwd (a work-item per point and level); same bits */
    int adam16;     /* 1: Adam as adam_step16 (16 parameters a work-item, in vector lanes), 0: adam_step
                       (one a work-item); same bits */
    int reduce32;   /* 1: the weight gradients' chunks added by linear_reduce32 (32 outputs a work-item,
                       in vector lanes), 0: linear_reduce (one a work-item); same bits */
} nc_cl_tunables;

typedef struct {
    cl_platform_id platform;
    cl_device_id device;
    cl_context context;
    cl_command_queue queue;
    char device_name[256], platform_name[256];
    cl_device_type type;
    nc_cl_tunables tun;
    char extra_build[256];
    struct {
        char file[32];
        char options[512];
        cl_program program;
    } programs[NC_CL_MAX_PROGRAMS];
    int n_programs;
    struct {
        cl_program program;
        char name[64];
        cl_kernel kernel;
        char checked[64]; /* the argument format last checked against the kernel's declaration */
        long calls;     /* NERFCL_PROFILE=1: per-kernel device time */
        double seconds;
        uint32_t launched[NC_CL_MAX_SHAPES]; /* launch classes run once (nc_cl_launch) */
        int n_launched;
    } kernels[NC_CL_MAX_KERNELS];
    int profile;
    int n_kernels;
    int cache_lock; /* PoCL: a file lock beside its kernel cache, -1 elsewhere */
    int tune_malformed; /* the tuning file is there but not JSON (left alone, not tuned) */
    int tune_src;   /* where the GEMM tunables came from: NC_TUNE_BUILTIN, _FILE, _ENV, _NOW, _UNSAVED */
    char tune_path[1024]; /* the tuning file ("" where there is none: no $HOME) */
} nc_cl_ctx;

enum { NC_TUNE_BUILTIN = 0, NC_TUNE_FILE = 1, NC_TUNE_ENV = 2, NC_TUNE_NOW = 3, NC_TUNE_UNSAVED = 4 };

const char *nc_cl_errstr(cl_int err);
/* spec: NULL or "" = $NERFCL_DEVICE, else the default (first GPU, else first CPU);
 * "P" or "P:D" indices, or a case-insensitive substring of platform or device name. */
nc_status nc_cl_ctx_create(const char *spec, const char *extra_build, nc_cl_ctx **out);
/* nc_backend.build_id of this context (0 when a kernel source cannot be read) */
uint64_t nc_cl_ctx_build_id(nc_cl_ctx *c);
void nc_cl_ctx_destroy(nc_cl_ctx *c);
/* mkdir -p path (parent: the directory that holds path) */
void nc_cl_mkdirs(const char *path, int parent);
/* Release every cached program and kernel (a tuning sweep's candidates). */
void nc_cl_ctx_drop_programs(nc_cl_ctx *c);
/* The tunables as one line: "TM 8 x 2 vectors of 16, work-group 16x1 (tuning file PATH)". */
void nc_cl_tune_describe(const nc_cl_ctx *c, char *buf, size_t n);
/* Re-read this device's entry from the tuning file: 1 when it has one (the
 * GEMM block and work-group applied), else 0. */
int nc_cl_tune_reload(nc_cl_ctx *c);
/* Write the GEMM block and work-group as this device's entry in the tuning
 * file (other devices' entries and this one's other keys kept; temp file,
 * fsync, rename) with `ms` the sweep's time and `by` who chose it. */
nc_status nc_cl_tune_save(nc_cl_ctx *c, double ms, const char *by);
/* Tune on first use (src/cl/cl_tune.c): where this CPU device has no entry
 * in the tuning file and nothing overrides it (or always, with force), time
 * the GEMM register blocks on two training shapes, keep the fastest and
 * save it; other processes wait on the file's lock and read the result. */
struct nc_backend;
nc_status nc_cl_tune_first_use(struct nc_backend *be, nc_cl_ctx *c, int force);
/* Kernel `name` from kernels/<file>.cl (common.cl prepended), built with the
 * device's tunables plus extra options; cached. */
nc_status nc_cl_kernel(nc_cl_ctx *c, const char *file, const char *name, cl_kernel *out);
/* Check an argument format (see kargs in cl_backend.c: i int, u uint, f
 * float, k uint2, R int16, b a global or constant pointer) against kernel
 * k's declaration, read with clGetKernelArgInfo (programs are built with
 * -cl-kernel-arg-info): the count and each argument's type must match.  The
 * result is remembered per kernel, so each (kernel, format) is queried once.
 * A driver that keeps no argument info is not checked. */
nc_status nc_cl_check_args(nc_cl_ctx *c, cl_kernel k, const char *name, const char *fmt);
/* Enqueue k.  PoCL compiles a kernel for each work-group size (and grid
 * class) at its first launch and shares the result through its on-disk
 * cache, which is not safe against another process filling the same entry
 * at the same time (PoCL 3.1: two processes building the same kernels
 * concurrently from a cold cache computed wrong results, NaN among them;
 * MPI ranks on one machine do exactly that).  So on PoCL, a program's build
 * and the first launch of each (kernel, work-group size, power of two of
 * the grid) hold an exclusive lock on a file beside the cache (flock(2)),
 * that launch waited for; later launches go straight to the queue. */
cl_int nc_cl_launch(nc_cl_ctx *c, cl_kernel k, cl_uint dims, const size_t *global, const size_t *local,
                    cl_event *ev);
/* Print every platform and device the ICD loader sees; returns the count. */
int nc_cl_list_devices(FILE *f);
/* every device's spec "P:D" (at most max); returns the count */
int nc_cl_device_specs(char (*specs)[16], int max);

#endif
