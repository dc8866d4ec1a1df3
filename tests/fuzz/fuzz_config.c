/* Fuzz target: run configs / presets and network descriptions (JSON). */
#include "fuzz_util.h"
#include "app/run_config.h"
#include "nerfcl/mlp.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    char *t = malloc(size + 1);
    memcpy(t, data, size);
    t[size] = 0;
    nc_run_config rc;
    nc_run_defaults(&rc);
    fz_check_error(nc_run_config_from_json(t, "fuzz.json", &rc));
    nc_mlp_desc d;
    fz_check_error(nc_mlp_desc_from_json(t, "fuzz.json", &d));
    free(t);
    return 0;
}
