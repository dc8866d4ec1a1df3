/* Fuzz target: the PLY reader behind `nerfcl export --compare` (header,
 * element counts against the data, list counts, face indices). */
#include "fuzz_util.h"
#include "nerfcl/mesh.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    nc_mesh m;
    nc_status s = nc_ply_parse(data, size, "fuzz.ply", &m);
    fz_check_error(s);
    if (s == NC_OK) {
        for (size_t i = 0; i < 3 * (size_t)m.n_tris; i++) /* every index it hands out is valid */
            if (m.tris[i] < 0 || m.tris[i] >= m.n_verts)
                abort();
        nc_mesh_free(&m);
    }
    return 0;
}
