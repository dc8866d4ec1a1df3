/* Fuzz target: the Blender / transforms.json scene loader (the JSON and
 * every check on frames, poses and intrinsics; frames may name a.png, a
 * valid 4x3 RGBA image in the same directory). */
#include "fuzz_util.h"
#include "nerfcl/image.h"
#include "nerfcl/scene.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    char path[600];
    static int init;
    if (!init) {
        float px[4 * 3 * 4];
        for (int i = 0; i < 48; i++)
            px[i] = (float)(i % 7) / 6.0f;
        snprintf(path, sizeof path, "%s/a.png", fz_dir());
        if (nc_image_write(path, 4, 3, 4, px) != NC_OK)
            abort();
        init = 1;
    }
    snprintf(path, sizeof path, "%s/transforms_train.json", fz_dir());
    fz_write(path, data, size);
    nc_scene s;
    nc_status st = nc_scene_load(fz_dir(), "train", 1, &s);
    fz_check_error(st);
    if (st == NC_OK)
        nc_scene_free(&s);
    return 0;
}
