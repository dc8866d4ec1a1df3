/* Shared by the COLMAP fuzz targets: the input is one model in three parts,
 * u16 len(cameras) u16 len(images) (little-endian), then cameras, images and
 * points3D (the rest), written as cameras.EXT, images.EXT, points3D.EXT and
 * read back with nc_colmap_read. */
#ifndef NERFCL_FUZZ_COLMAP_H
#define NERFCL_FUZZ_COLMAP_H

#include "fuzz_util.h"
#include "nerfcl/colmap.h"

static inline int fz_colmap(const uint8_t *data, size_t size, const char *ext)
{
    if (size < 4)
        return 0;
    size_t lc = data[0] | (size_t)data[1] << 8, li = data[2] | (size_t)data[3] << 8;
    data += 4;
    size -= 4;
    lc = lc < size ? lc : size;
    li = li < size - lc ? li : size - lc;
    char dir[700], p[800];
    snprintf(dir, sizeof dir, "%s/sparse", fz_dir());
    snprintf(p, sizeof p, "mkdir -p '%s'", dir);
    static int made;
    if (!made++ && system(p) != 0)
        abort();
    const char *names[3] = {"cameras", "images", "points3D"};
    const uint8_t *part[3] = {data, data + lc, data + lc + li};
    size_t len[3] = {lc, li, size - lc - li};
    for (int k = 0; k < 3; k++) {
        snprintf(p, sizeof p, "%s/%s.%s", dir, names[k], ext);
        fz_write(p, part[k], len[k]);
    }
    /* the other format's files must not be there */
    for (int k = 0; k < 3; k++) {
        snprintf(p, sizeof p, "%s/%s.%s", dir, names[k], ext[0] == 'b' ? "txt" : "bin");
        unlink(p);
    }
    nc_colmap_model m;
    nc_status s = nc_colmap_read(dir, &m);
    fz_check_error(s);
    if (s == NC_OK) { /* what a scene load computes from it */
        char note[256], md[700];
        (void)nc_colmap_find(fz_dir(), md, sizeof md, note, sizeof note);
        for (int i = 0; i < m.n_images; i++) {
            double c2w[3][4];
            nc_colmap_c2w(m.images[i].q, m.images[i].t, c2w);
        }
        nc_colmap_free(&m);
    }
    return 0;
}

#endif
