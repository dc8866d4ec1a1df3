/* Checkpoints as safetensors files: each network's parameter blob and Adam
 * moments as F32 tensors, the run's config (JSON), step and version in the
 * metadata.  Written atomically: temp file, fsync, rename, fsync of the dir. */
#ifndef NERFCL_CHECKPOINT_H
#define NERFCL_CHECKPOINT_H

#include <stddef.h>

#include "nerfcl/status.h"

#ifdef __cplusplus
extern "C" {
#endif

#define NC_CKPT_MAX_TENSORS 16

typedef struct {
    char name[64];
    size_t count; /* floats */
    float *data;
} nc_ckpt_tensor;

typedef struct {
    int n;
    nc_ckpt_tensor t[NC_CKPT_MAX_TENSORS];
    long step;
    char *config_json; /* malloc'd */
} nc_ckpt;

nc_status nc_ckpt_write(const char *path, const nc_ckpt *c);
/* Any file written the same way: PATH.tmp, fsync, rename, fsync of the
 * directory; on failure PATH is left as it was. */
nc_status nc_write_atomic(const char *path, const void *data, size_t len);
/* Reads and validates (header size and every offset against the file). */
nc_status nc_ckpt_read(const char *path, nc_ckpt *c);
const nc_ckpt_tensor *nc_ckpt_find(const nc_ckpt *c, const char *name);
void nc_ckpt_free(nc_ckpt *c);

#ifdef __cplusplus
}
#endif
#endif
