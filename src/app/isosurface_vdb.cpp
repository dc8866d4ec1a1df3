/* Surface extraction through OpenVDB (Debian's libopenvdb-dev): the density
 * grid as a level set (negative inside), OpenVDB's volumeToMesh at
 * adaptivity 0 (every cell, no decimation), its quads split into triangles.
 * A C interface, so the rest of nerfcl stays C. */
#include <openvdb/openvdb.h>
#include <openvdb/tools/VolumeToMesh.h>

#include <cstdlib>
#include <cstring>
#include <exception>
#include <new>
#include <vector>

extern "C" {
#include "isosurface.h"
#include "nerfcl/status.h"
}

extern "C" nc_status nc_isosurface(const float *f, const int dims[3], float iso, float outside, nc_iso_mesh *out)
{
    std::memset(out, 0, sizeof *out);
    try {
        openvdb::initialize();
        /* iso - f: the surface at 0, negative inside (a level set's sign);
         * values equal to the background (the outside's) stay out of the tree */
        float bg = iso - outside;
        openvdb::FloatGrid::Ptr grid = openvdb::FloatGrid::create(bg);
        grid->setGridClass(openvdb::GRID_LEVEL_SET);
        openvdb::FloatGrid::Accessor acc = grid->getAccessor();
        for (int z = 0; z < dims[2]; z++)
            for (int y = 0; y < dims[1]; y++)
                for (int x = 0; x < dims[0]; x++) {
                    float v = iso - f[((size_t)z * dims[1] + y) * dims[0] + x];
                    if (v != bg)
                        acc.setValue(openvdb::Coord(x, y, z), v);
                }
        std::vector<openvdb::Vec3s> pts;
        std::vector<openvdb::Vec3I> tris;
        std::vector<openvdb::Vec4I> quads;
        openvdb::tools::volumeToMesh(*grid, pts, tris, quads, 0.0, 0.0);
        size_t nt = tris.size() + 2 * quads.size();
        out->xyz = (float *)std::malloc(3 * sizeof(float) * (pts.size() ? pts.size() : 1));
        out->tris = (int *)std::malloc(3 * sizeof(int) * (nt ? nt : 1));
        if (!out->xyz || !out->tris) {
            std::free(out->xyz);
            std::free(out->tris);
            std::memset(out, 0, sizeof *out);
            return nc_set_error(NC_ERR_NOMEM, "isosurface: out of memory for %zu vertices", pts.size());
        }
        for (size_t i = 0; i < pts.size(); i++)
            for (int k = 0; k < 3; k++)
                out->xyz[3 * i + k] = pts[i][k];
        size_t t = 0;
        /* OpenVDB winds its polygons clockwise seen from outside a level
         * set (negative inside): reversed here, so the normals point out */
        for (const openvdb::Vec3I &q : tris) {
            out->tris[3 * t] = (int)q[0], out->tris[3 * t + 1] = (int)q[2], out->tris[3 * t + 2] = (int)q[1];
            t++;
        }
        for (const openvdb::Vec4I &q : quads) {
            out->tris[3 * t] = (int)q[0], out->tris[3 * t + 1] = (int)q[2], out->tris[3 * t + 2] = (int)q[1];
            t++;
            out->tris[3 * t] = (int)q[0], out->tris[3 * t + 1] = (int)q[3], out->tris[3 * t + 2] = (int)q[2];
            t++;
        }
        out->n_verts = (int)pts.size();
        out->n_tris = (int)nt;
        return NC_OK;
    } catch (const std::bad_alloc &) {
        return nc_set_error(NC_ERR_NOMEM, "isosurface: out of memory (grid %dx%dx%d)", dims[0], dims[1], dims[2]);
    } catch (const std::exception &e) {
        return nc_set_error(NC_ERR_INVALID, "isosurface: OpenVDB: %s", e.what());
    }
}
