/* Fuzz target: the safetensors checkpoint reader (header size and offsets
 * against the file size, JSON header, tensor table). */
#include "fuzz_util.h"
#include "nerfcl/checkpoint.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    char path[600];
    snprintf(path, sizeof path, "%s/ckpt.safetensors", fz_dir());
    fz_write(path, data, size);
    nc_ckpt c;
    nc_status s = nc_ckpt_read(path, &c);
    fz_check_error(s);
    if (s == NC_OK)
        nc_ckpt_free(&c);
    return 0;
}
