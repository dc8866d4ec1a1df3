/* nerfcl export: a trained run's geometry as PLY (the work is in src/app/export.c). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "../app/export.h"
#include "../app/run.h"
#include "nerfcl/mesh.h"

int nc_cmd_export(int argc, char **argv);

static void usage_export(FILE *f)
{
    fprintf(f, "usage: nerfcl export RUN [--mesh OUT.ply] [--point-cloud OUT.ply] [--resolution N] [--threshold D]\n"
               "                     [--no-colors] [--stride S] [--min-opacity A] [--compare TRUE.ply [--tau T]]\n"
               "                     [--data DIR] [--device D|ref]\n"
               "--mesh: the density's surface by OpenVDB's volumeToMesh on an N^3 grid (default: a cell the size\n"
               "  of a pixel seen from the nearest camera) at density D (default: the median density where the\n"
               "  training views' rendered depth lands), vertex colours as a ray arriving along the normal sees\n"
               "  them; binary PLY.\n"
               "--point-cloud: where the rendered depth lands in each training view, at every S-th pixel across and\n"
               "  down (those alone rendered), whose opacity reaches A (default 0.5), with its rendered colour.\n"
               "--compare: the exported surface against a true one: Chamfer distance and F-score within T\n"
               "  (default 1%% of the scene box).\n");
}

static int fail(void) { return nc_cli_fail("nerfcl", NC_ERR_IO); }

int nc_cmd_export(int argc, char **argv)
{
    const char *run = NULL, *mesh = NULL, *cloud = NULL, *device = NULL, *data = NULL, *truth = NULL;
    nc_export_opts eo = {0, 0.0f, 1};
    int stride = 1;
    double min_acc = 0.5, tau = 0;
    for (int i = 0; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        char *end = NULL;
#define OPT(name) (strcmp(a, name) == 0 && v && (i++, 1))
#define NUM(dst) ((dst) = strtod(v, &end), *v && !*end)
        if (OPT("--mesh"))
            mesh = v;
        else if (OPT("--point-cloud"))
            cloud = v;
        else if (OPT("--device"))
            device = v;
        else if (OPT("--data"))
            data = v;
        else if (OPT("--compare"))
            truth = v;
        else if (OPT("--resolution")) {
            double r;
            if (!NUM(r) || r < 4 || r > 2048 || r != (int)r) {
                fprintf(stderr, "nerfcl export: --resolution must be an integer 4..2048 (got '%s')\n", v);
                return 2;
            }
            eo.res = (int)r;
        } else if (OPT("--threshold")) {
            double t;
            if (!NUM(t) || !(t > 0) || t > 1e30) {
                fprintf(stderr, "nerfcl export: --threshold must be a density > 0 (got '%s')\n", v);
                return 2;
            }
            eo.threshold = (float)t;
        } else if (OPT("--stride")) {
            double t;
            if (!NUM(t) || t < 1 || t > 1e6 || t != (int)t) {
                fprintf(stderr, "nerfcl export: --stride must be an integer >= 1 (got '%s')\n", v);
                return 2;
            }
            stride = (int)t;
        } else if (OPT("--min-opacity")) {
            if (!NUM(min_acc) || !(min_acc >= 0 && min_acc <= 1)) {
                fprintf(stderr, "nerfcl export: --min-opacity must be in [0, 1] (got '%s')\n", v);
                return 2;
            }
        } else if (OPT("--tau")) {
            if (!NUM(tau) || !(tau > 0)) {
                fprintf(stderr, "nerfcl export: --tau must be a distance > 0 (got '%s')\n", v);
                return 2;
            }
        } else if (!strcmp(a, "--no-colors"))
            eo.colors = 0;
        else if (!strcmp(a, "--help")) {
            usage_export(stdout);
            return 0;
        } else if (a[0] != '-' && !run)
            run = a;
        else {
            usage_export(stderr);
            return 2;
        }
#undef OPT
#undef NUM
    }
    if (!run || (!mesh && !cloud)) {
        if (run)
            fprintf(stderr, "nerfcl export: say what to write: --mesh OUT.ply and/or --point-cloud OUT.ply\n");
        else
            usage_export(stderr);
        return 2;
    }
    nc_mesh truth_m = {0};
    if (truth && nc_ply_read(truth, &truth_m) != NC_OK) /* before the work: a bad file fails at once */
        return fail();
    nc_run r;
    if (nc_run_open(run, data, "train", 0, device, &r) != NC_OK)
        return fail();
    const nc_scene *sc = &r.scene;
    int rc = 0;
    nc_mesh got[2] = {{0}};
    const char *outs[2] = {mesh, cloud};
    for (int k = 0; k < 2 && rc == 0; k++) {
        if (!outs[k])
            continue;
        char why[512] = "";
        nc_status s = k == 0 ? nc_export_mesh(r.n, sc->cams, sc->n_views, sc->w, sc->h, &eo, &got[k], why, sizeof why)
                             : nc_export_points(r.n, sc->cams, sc->n_views, sc->w, sc->h, stride, (float)min_acc,
                                                &got[k]);
        if (s == NC_OK)
            s = nc_ply_write(outs[k], &got[k]);
        if (s != NC_OK) {
            rc = fail();
            break;
        }
        if (k == 0)
            printf("mesh: %s\n", why);
        printf("%s: %d vertices, %d triangles (step %ld)\n", outs[k], got[k].n_verts, got[k].n_tris, r.step);
    }
    if (rc == 0 && truth) {
        double t = tau > 0 ? tau : 0.01 * r.rc.nerf.box_size;
        for (int k = 0; k < 2; k++) {
            if (!outs[k])
                continue;
            nc_mesh_cmp cmp;
            if (nc_mesh_compare(&got[k], &truth_m, 200000, t, 1, &cmp) != NC_OK) {
                rc = fail();
                break;
            }
            printf("%s against %s: chamfer %.5f (accuracy %.5f, completeness %.5f), F-score %.4f at %.4g "
                   "(precision %.4f, recall %.4f)\n", outs[k], truth, cmp.chamfer, cmp.accuracy, cmp.completeness,
                   cmp.fscore, t, cmp.precision, cmp.recall);
        }
    }
    nc_mesh_free(&got[0]);
    nc_mesh_free(&got[1]);
    nc_mesh_free(&truth_m);
    nc_run_close(&r);
    return rc;
}
