/* Fuzz target: COLMAP's cameras/images/points3D.bin (record counts and
 * lengths against the file size, ids against each other, models, names). */
#include "fuzz_colmap.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) { return fz_colmap(data, size, "bin"); }
