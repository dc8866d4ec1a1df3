/* The only reader of the environment (include/nerfcl/env.h lists what is read). */
#include <stdlib.h>

#include "nerfcl/env.h"

static const char *str(const char *name)
{
    const char *v = getenv(name);
    return v && *v ? v : NULL;
}

nc_env nc_env_read(void)
{
    nc_env e;
    e.device = str("NERFCL_DEVICE");
    e.kernel_dir = str("NERFCL_KERNEL_DIR");
    e.tune_file = str("NERFCL_TUNE_FILE");
    e.tune = str("NERFCL_TUNE");
    e.home = str("HOME");
    e.xdg_cache = str("XDG_CACHE_HOME");
    e.pocl_cache = str("POCL_CACHE_DIR");
    e.path = str("PATH");
    e.presets = str("NERFCL_PRESETS");
    e.colmap = str("NERFCL_COLMAP");
    const char *v;
    e.profile = (v = str("NERFCL_PROFILE")) && *v == '1';
    e.autotune = !((v = str("NERFCL_AUTOTUNE")) && *v == '0');
    e.kchunk = (v = str("NERFCL_KCHUNK")) ? atoi(v) : 0;
    e.hash_run = (v = str("NERFCL_HASH_RUN")) ? atoi(v) : 0;
    e.hash_fwd8 = (v = str("NERFCL_HASH_FWD8")) ? (*v == '1' ? 1 : 0) : -1;
    e.adam16 = (v = str("NERFCL_ADAM16")) ? (*v == '1' ? 1 : 0) : -1;
    e.reduce32 = (v = str("NERFCL_REDUCE32")) ? (*v == '1' ? 1 : 0) : -1;
    e.no_fused = (v = str("NERFCL_NO_FUSED")) && *v == '1';
    e.no_recompute = (v = str("NERFCL_NO_RECOMPUTE")) && *v == '1';
    e.debug_ckpt_pause_ms = (v = str("NERFCL_DEBUG_CKPT_PAUSE_MS")) ? atoi(v) : 0;
    e.debug_nan_step = (v = str("NERFCL_DEBUG_NAN_STEP")) ? atol(v) : -1;
    e.mpi_rank = (v = str("OMPI_COMM_WORLD_RANK")) || (v = str("PMIX_RANK")) || (v = str("PMI_RANK")) ? atoi(v) : -1;
    return e;
}
