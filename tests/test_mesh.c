/* Meshes: PLY written and read back, the reader's refusals, surface
 * extraction of a sphere (closed, outward, on the radius, the right
 * volume), and Chamfer distance / F-score against worked values. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app/isosurface.h"
#include "harness.h"
#include "nerfcl/rng.h"
#include "nerfcl/mesh.h"

/* the sphere of radius R around c, as OpenVDB extracts it from the field
 * R - |x - c| sampled on a D^3 grid of cell h (sample i at (i + 0.5) h) */
static int sphere(double R, const double c[3], int D, double h, nc_mesh *m)
{
    float *f = malloc(sizeof(float) * (size_t)D * D * D);
    for (int z = 0; z < D; z++)
        for (int y = 0; y < D; y++)
            for (int x = 0; x < D; x++) {
                double p[3] = {(x + 0.5) * h - c[0], (y + 0.5) * h - c[1], (z + 0.5) * h - c[2]};
                f[((size_t)z * D + y) * D + x] = (float)(R - sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]));
            }
    nc_iso_mesh iso;
    int dims[3] = {D, D, D};
    nc_status s = nc_isosurface(f, dims, 0.0f, (float)(R - 10 * D * h), &iso);
    free(f);
    memset(m, 0, sizeof *m);
    if (s != NC_OK)
        return -1;
    m->n_verts = iso.n_verts, m->n_tris = iso.n_tris, m->xyz = iso.xyz, m->tris = iso.tris;
    for (int i = 0; i < m->n_verts; i++)
        for (int k = 0; k < 3; k++)
            m->xyz[3 * i + k] = (float)((m->xyz[3 * i + k] + 0.5) * h);
    return 0;
}

static int cmp_edge(const void *a, const void *b)
{
    const long *x = a, *y = b;
    return x[0] != y[0] ? (x[0] < y[0] ? -1 : 1) : x[1] != y[1] ? (x[1] < y[1] ? -1 : 1) : 0;
}

/* every directed edge appears once and its reverse once: closed, consistently wound */
static int closed_and_oriented(const nc_mesh *m)
{
    size_t ne = 3 * (size_t)m->n_tris;
    long *e = malloc(sizeof(long) * 2 * ne);
    for (int t = 0; t < m->n_tris; t++)
        for (int j = 0; j < 3; j++) {
            e[2 * (3 * (size_t)t + j)] = m->tris[3 * t + j];
            e[2 * (3 * (size_t)t + j) + 1] = m->tris[3 * t + (j + 1) % 3];
        }
    qsort(e, ne, 2 * sizeof(long), cmp_edge);
    int ok = 1;
    for (size_t i = 0; i < ne && ok; i++) {
        if (i + 1 < ne && !cmp_edge(e + 2 * i, e + 2 * (i + 1)))
            ok = 0; /* a directed edge twice */
        long rev[2] = {e[2 * i + 1], e[2 * i]};
        ok = ok && bsearch(rev, e, ne, 2 * sizeof(long), cmp_edge) != NULL;
    }
    free(e);
    return ok;
}

static double signed_volume(const nc_mesh *m)
{
    double v = 0;
    for (int t = 0; t < m->n_tris; t++) {
        const float *a = m->xyz + 3 * m->tris[3 * t], *b = m->xyz + 3 * m->tris[3 * t + 1],
                    *c = m->xyz + 3 * m->tris[3 * t + 2];
        v += (a[0] * ((double)b[1] * c[2] - (double)b[2] * c[1]) - a[1] * ((double)b[0] * c[2] - (double)b[2] * c[0]) +
              a[2] * ((double)b[0] * c[1] - (double)b[1] * c[0])) / 6.0;
    }
    return v;
}

static void write_file(const char *path, const void *data, size_t len)
{
    FILE *f = fopen(path, "wb");
    fwrite(data, 1, len, f);
    fclose(f);
}

static void expect_refusal(const char *name, const char *text, const char *want)
{
    nc_mesh m;
    nc_status s = nc_ply_parse((const unsigned char *)text, strlen(text), "x.ply", &m);
    CHECK(s != NC_OK && strstr(nc_last_error(), want) && strstr(nc_last_error(), "x.ply"),
          "%s refused (%s)", name, s == NC_OK ? "accepted" : nc_last_error());
}

int main(int argc, char **argv)
{
    const char *tmp = argc > 1 ? argv[1] : ".";
    char path[1024];
    /* ---- PLY round trip, with normals and colours */
    nc_mesh a = {0}, b;
    a.n_verts = 4, a.n_tris = 2;
    float xyz[12] = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, -1.5e-7f}, nrm[12] = {0, 0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1};
    unsigned char rgb[12] = {255, 0, 0, 0, 255, 0, 0, 0, 255, 7, 8, 9};
    int tris[6] = {0, 1, 2, 0, 2, 3};
    a.xyz = xyz, a.normal = nrm, a.rgb = rgb, a.tris = tris;
    snprintf(path, sizeof path, "%s/mesh-rt.ply", tmp);
    CHECK(nc_ply_write(path, &a) == NC_OK, "write %s: %s", path, nc_last_error());
    CHECK(nc_ply_read(path, &b) == NC_OK, "read back: %s", nc_last_error());
    CHECK(b.n_verts == 4 && b.n_tris == 2 && !memcmp(b.xyz, xyz, sizeof xyz) && b.rgb && !memcmp(b.rgb, rgb, 12) &&
              !memcmp(b.tris, tris, sizeof tris), "PLY round trip keeps vertices, colours and faces");
    nc_mesh_free(&b);
    /* ASCII, a quad split into a fan, unknown properties and elements skipped */
    const char *ascii = "ply\nformat ascii 1.0\ncomment hi\nelement vertex 4\nproperty double x\nproperty float "
                        "confidence\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int "
                        "vertex_indices\nelement edge 1\nproperty int a\nproperty int b\nend_header\n0 9 0 0\n1 9 0 "
                        "0\n1 9 1 0\n0 9 1 0\n4 0 1 2 3\n0 1\n";
    CHECK(nc_ply_parse((const unsigned char *)ascii, strlen(ascii), "a.ply", &b) == NC_OK, "ascii PLY: %s",
          nc_last_error());
    CHECK(b.n_verts == 4 && b.n_tris == 2 && b.tris[3] == 0 && b.tris[4] == 2 && b.tris[5] == 3 && b.xyz[3] == 1 &&
              b.xyz[4] == 0 && b.xyz[7] == 1, "a quad becomes the fan (0 1 2), (0 2 3); other properties skipped");
    nc_mesh_free(&b);
    expect_refusal("not PLY", "PNG\n", "not a PLY file");
    expect_refusal("big endian", "ply\nformat binary_big_endian 1.0\nelement vertex 0\nend_header\n",
                   "binary_big_endian");
    expect_refusal("no end_header", "ply\nformat ascii 1.0\nelement vertex 1\n", "end_header");
    expect_refusal("no coordinates", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n",
                   "no x, y and z");
    expect_refusal("face index out of range", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty "
                   "float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 "
                   "0 0\n1 0 0\n0 1 0\n3 0 1 3\n", "names vertex 3 of 3");
    expect_refusal("truncated ascii", "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float "
                   "y\nproperty float z\nend_header\n0 0 0\n1 0\n", "the file ends");
    expect_refusal("a count beyond the file", "ply\nformat binary_little_endian 1.0\nelement vertex 40000\nproperty "
                   "float x\nproperty float y\nproperty float z\nend_header\nabc", "truncated");
    expect_refusal("a huge count", "ply\nformat ascii 1.0\nelement vertex 99999999999\nend_header\n", "count");
    expect_refusal("infinite coordinate", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float "
                   "y\nproperty float z\nend_header\ninf 0 0\n", "not finite");
    snprintf(path, sizeof path, "%s/mesh-missing/none.ply", tmp);
    CHECK(nc_ply_read(path, &b) != NC_OK && strstr(nc_last_error(), "none.ply"), "a missing file is named (%s)",
          nc_last_error());
    /* a truncated binary file written to disk */
    snprintf(path, sizeof path, "%s/mesh-rt.ply", tmp);
    nc_ply_write(path, &a);
    FILE *f = fopen(path, "rb");
    char buf[4096];
    size_t len = fread(buf, 1, sizeof buf, f);
    fclose(f);
    snprintf(path, sizeof path, "%s/mesh-trunc.ply", tmp);
    write_file(path, buf, len - 5);
    CHECK(nc_ply_read(path, &b) != NC_OK && strstr(nc_last_error(), "truncated"), "a truncated binary PLY (%s)",
          nc_last_error());

    /* ---- surface extraction: a sphere of radius 0.7 in a 1.6 box, 64^3 */
    double c[3] = {0.8, 0.8, 0.8}, R = 0.7, h = 1.6 / 64;
    nc_mesh s1;
    CHECK(sphere(R, c, 64, h, &s1) == 0 && s1.n_tris > 1000, "sphere extracted (%d triangles): %s", s1.n_tris,
          nc_last_error());
    double worst = 0;
    for (int i = 0; i < s1.n_verts; i++) {
        double d = 0;
        for (int k = 0; k < 3; k++)
            d += (s1.xyz[3 * i + k] - c[k]) * (s1.xyz[3 * i + k] - c[k]);
        worst = fmax(worst, fabs(sqrt(d) - R));
    }
    /* linear interpolation of R - |x| along a cell edge: the chord's sag, a small fraction of a cell */
    CHECK(worst < 0.05 * h, "every vertex on the sphere (worst %.3g cells off)", worst / h);
    CHECK(closed_and_oriented(&s1), "the sphere is closed and consistently wound");
    double vol = signed_volume(&s1), truth = 4.0 / 3.0 * 3.14159265358979 * R * R * R;
    CHECK(fabs(vol / truth - 1) < 0.01, "outward (positive) volume %.5f of the sphere's %.5f", vol, truth);

    /* ---- comparison: a sphere against itself and against one 0.05 larger */
    nc_mesh_cmp cm;
    CHECK(nc_mesh_compare(&s1, &s1, 40000, 0.03, 7, &cm) == NC_OK, "%s", nc_last_error());
    /* two independent samplings of one surface: distances below the sample
     * spacing sqrt(area / n), all within 0.03 (2.4 spacings) */
    double spacing = sqrt(4 * 3.14159265 * R * R / 40000);
    CHECK(cm.chamfer < spacing && cm.fscore > 0.99, "itself: chamfer %.5f (spacing %.5f), F %.4f", cm.chamfer,
          spacing, cm.fscore);
    nc_mesh s2;
    CHECK(sphere(R + 0.05, c, 64, h, &s2) == 0, "larger sphere");
    CHECK(nc_mesh_compare(&s1, &s2, 40000, 0.01, 7, &cm) == NC_OK, "%s", nc_last_error());
    CHECK(fabs(cm.accuracy - 0.05) < 0.004 && fabs(cm.completeness - 0.05) < 0.004 && fabs(cm.chamfer - 0.05) < 0.004,
          "0.05 apart: accuracy %.5f, completeness %.5f, chamfer %.5f", cm.accuracy, cm.completeness, cm.chamfer);
    CHECK(cm.fscore == 0 && cm.precision == 0, "0.05 apart: nothing within 0.01 (F %.4f)", cm.fscore);
    CHECK(nc_mesh_compare(&s1, &s2, 40000, 0.06, 7, &cm) == NC_OK && cm.fscore > 0.99,
          "0.05 apart: all within 0.06 (F %.4f)", cm.fscore);
    /* a point cloud: its vertices, against the surface they lie on */
    nc_mesh pc = s1;
    pc.n_tris = 0;
    CHECK(nc_mesh_compare(&pc, &s1, 40000, 0.03, 7, &cm) == NC_OK && cm.accuracy < spacing && cm.precision > 0.99,
          "a point cloud of the mesh's vertices lies on it (accuracy %.3g, precision %.4f)", cm.accuracy,
          cm.precision);
    /* the nearest-neighbour search against brute force, exactly: the
     * sphere against a cloud of its vertices plus floaters up to 3 away
     * (points far from the other set are where a search can go wrong or slow) */
    {
        enum { NQ = 3000 };
        nc_mesh fl = pc;
        fl.n_verts = s1.n_verts + 300;
        fl.xyz = malloc(sizeof(float) * 3 * (size_t)fl.n_verts);
        memcpy(fl.xyz, s1.xyz, sizeof(float) * 3 * (size_t)s1.n_verts);
        nc_fill_uniform(fl.xyz + 3 * (size_t)s1.n_verts, 900, 11, 0, -2.2f, 3.8f);
        CHECK(nc_mesh_compare(&fl, &s1, NQ, 0.02, 5, &cm) == NC_OK, "%s", nc_last_error());
        float *qa = malloc(sizeof(float) * 3 * NQ), *qb = malloc(sizeof(float) * 3 * NQ);
        nc_mesh_sample(&fl, NQ, 5, qa);
        nc_mesh_sample(&s1, NQ, 6, qb);
        double sum[2] = {0, 0};
        long in[2] = {0, 0};
        for (int w = 0; w < 2; w++)
            for (int i = 0; i < NQ; i++) {
                const float *x = (w ? qb : qa) + 3 * i, *set = w ? qa : qb;
                double best = INFINITY;
                for (int j = 0; j < NQ; j++) {
                    double d = 0;
                    for (int k = 0; k < 3; k++)
                        d += ((double)x[k] - set[3 * j + k]) * ((double)x[k] - set[3 * j + k]);
                    best = d < best ? d : best;
                }
                sum[w] += sqrt(best);
                in[w] += sqrt(best) <= 0.02;
            }
        CHECK(cm.accuracy == sum[0] / NQ && cm.completeness == sum[1] / NQ && cm.precision == (double)in[0] / NQ &&
                  cm.recall == (double)in[1] / NQ,
              "with floaters: accuracy %.6f, completeness %.6f, precision %.4f, recall %.4f; brute force %.6f, %.6f, "
              "%.4f, %.4f", cm.accuracy, cm.completeness, cm.precision, cm.recall, sum[0] / NQ, sum[1] / NQ,
              (double)in[0] / NQ, (double)in[1] / NQ);
        free(qa);
        free(qb);
        free(fl.xyz);
    }
    nc_mesh_free(&s1);
    nc_mesh_free(&s2);
    return th_finish("test_mesh");
}
