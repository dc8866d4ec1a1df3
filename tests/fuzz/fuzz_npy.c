/* Fuzz target: the .npy reader behind LLFF's poses_bounds.npy (magic,
 * version, header length, dtype, order and shape against the file size). */
#include "fuzz_util.h"
#include "nerfcl/scene.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    char path[600];
    snprintf(path, sizeof path, "%s/poses_bounds.npy", fz_dir());
    fz_write(path, data, size);
    int r, c;
    double *d = NULL;
    nc_status s = nc_npy_read(path, &r, &c, &d);
    fz_check_error(s);
    free(d);
    return 0;
}
