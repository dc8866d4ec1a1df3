/* nerfcl: every environment variable the library and the front ends read,
 * in one place (src/core/env.c is the only caller of getenv).  Read afresh
 * on each call, so a test that sets one before creating a context sees it. */
#ifndef NERFCL_ENV_H
#define NERFCL_ENV_H

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    const char *device;     /* NERFCL_DEVICE: the OpenCL device when none is given ("ref", "0:1", a name) */
    const char *kernel_dir; /* NERFCL_KERNEL_DIR: kernels/<name>.cl read from here, not the embedded copies */
    const char *tune_file;  /* NERFCL_TUNE_FILE: the per-device tunables (else ~/.cache/nerfcl/tune.json) */
    const char *tune;       /* NERFCL_TUNE: "TM,VW[,WG0,WG1[,VN]]", the GEMM tunables (bench, tests) */
    const char *home;       /* HOME */
    const char *xdg_cache;  /* XDG_CACHE_HOME */
    const char *pocl_cache; /* POCL_CACHE_DIR: PoCL's kernel cache (nerfcl's lock on it lives there) */
    const char *path;       /* PATH: where other programs (colmap, ffmpeg) are looked for */
    const char *presets;    /* NERFCL_PRESETS: the presets' directory */
    const char *colmap;     /* NERFCL_COLMAP: the colmap program (else "colmap" on PATH) */
    int autotune;           /* NERFCL_AUTOTUNE=0: no GEMM tuning on a device's first use (tests; 1 otherwise) */
    int profile;            /* NERFCL_PROFILE=1: per-kernel times at exit */
    int kchunk;             /* NERFCL_KCHUNK: the ray chunk of fused kernels (0: unset) */
    int hash_run;           /* NERFCL_HASH_RUN: the hash backward's run length (0: unset) */
    int hash_fwd8;          /* NERFCL_HASH_FWD8: 1 / 0 the hash forward as hash_fwd8 / hash_fwd (-1: unset; tests) */
    int adam16;             /* NERFCL_ADAM16: 1 / 0 Adam as adam_step16 / adam_step (-1: unset; tests) */
    int reduce32;           /* NERFCL_REDUCE32: 1 / 0 the weight gradients' chunk sums as linear_reduce32 /
                               linear_reduce (-1: unset; tests) */
    int no_fused;           /* NERFCL_NO_FUSED=1: the fused MLP forward off (tests) */
    int no_recompute;       /* NERFCL_NO_RECOMPUTE=1: the fused MLP's backward from saved activations
                               (mlp_fused_bwd + the GEMMs) instead of mlp_fused_grad (tests, benches) */
    int debug_ckpt_pause_ms; /* NERFCL_DEBUG_CKPT_PAUSE_MS: a pause mid-write of a checkpoint (tests: kills) */
    long debug_nan_step;    /* NERFCL_DEBUG_NAN_STEP: a NaN planted in that step's gradient (tests; -1: none) */
    int mpi_rank;           /* OMPI_COMM_WORLD_RANK / PMIX_RANK / PMI_RANK: set by an MPI launcher (-1: none) */
} nc_env;

/* the environment as it is now (pointers into environ: valid until it changes) */
nc_env nc_env_read(void);

#ifdef __cplusplus
}
#endif
#endif
