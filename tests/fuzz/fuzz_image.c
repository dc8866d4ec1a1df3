/* Fuzz target: image headers and decoding through the OpenImageIO shim
 * (as .png; sizes and channel counts are checked before allocating). */
#include "fuzz_util.h"
#include "nerfcl/image.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    char path[600];
    snprintf(path, sizeof path, "%s/img.png", fz_dir());
    fz_write(path, data, size);
    nc_image img;
    nc_status s = nc_image_read(path, &img);
    fz_check_error(s);
    if (s == NC_OK)
        nc_image_free(&img);
    return 0;
}
