/* nerfcl command line. */
#include <signal.h>
#include <stdio.h>
#include <string.h>

#include "../cl/cl_ctx.h"
#include "nerfcl/backend.h"
#include "nerfcl/dist.h"
#include "cli.h"

#define NERFCL_VERSION "0.1.0"

int nc_cmd_train(int argc, char **argv);
int nc_cmd_render(int argc, char **argv);
int nc_cmd_eval(int argc, char **argv);
int nc_cmd_colmap(int argc, char **argv);
int nc_cmd_export(int argc, char **argv);
int nc_cmd_view(int argc, char **argv);

static void usage(FILE *f)
{
    fprintf(f,
            "usage: nerfcl <command> [options]\n"
            "commands:\n"
            "  train DATA --out RUN      fit a scene (Blender, LLFF or COLMAP); see 'nerfcl train --help'\n"
            "  render RUN [--split test] render a split's cameras from a run, with PSNR\n"
            "  eval RUN [--split test]   PSNR and SSIM per view and mean -> RUN/eval.json\n"
            "  view RUN [--port P]       the run in the browser (http://127.0.0.1:P/); see 'nerfcl view --help'\n"
            "  export RUN --mesh OUT.ply the scene's surface as a coloured mesh (or --point-cloud);\n"
            "                            see 'nerfcl export --help'\n"
            "  colmap PHOTOS --out SCENE camera poses from photos with COLMAP, undistorted to a\n"
            "                            scene train takes; see 'nerfcl colmap --help'\n"
            "  devices [--device SPEC]   list OpenCL platforms and devices; with --device, show\n"
            "          [--tune]          which one SPEC selects (index P[:D] or a name substring);\n"
            "                            the GEMM tunables and where they come from; --tune times\n"
            "                            them again and saves the fastest (a CPU device tunes on\n"
            "                            first use where the tuning file has no entry)\n"
            "  version                   print the version\n"
            "Device selection everywhere: --device SPEC or $NERFCL_DEVICE; default first GPU,\n"
            "else first CPU.  'ref' selects the scalar C reference backend.\n");
}

static int cmd_devices(int argc, char **argv)
{
    const char *spec = NULL;
    int tune = 0;
    for (int i = 0; i < argc; i++) {
        if (strcmp(argv[i], "--device") == 0 && i + 1 < argc)
            spec = argv[++i];
        else if (strcmp(argv[i], "--tune") == 0)
            tune = 1;
        else {
            fprintf(stderr, "nerfcl devices: unknown option '%s'\n", argv[i]);
            return 2;
        }
    }
    int n = nc_cl_list_devices(stdout);
    if (n == 0) {
        fprintf(stderr, "nerfcl: no OpenCL device found (install an ICD, e.g. pocl-opencl-icd)\n");
        return 2;
    }
    nc_cl_ctx *c;
    if (tune) { /* the backend times the blocks as it opens */
        nc_cl_options o = {0};
        o.device = spec;
        o.retune = 1;
        nc_backend *be;
        if (nc_cl_backend_create(&o, &be) != NC_OK) {
            fprintf(stderr, "nerfcl devices: %s\n", nc_last_error());
            return 2;
        }
        nc_backend_destroy(be);
        return 0;
    }
    if (nc_cl_ctx_create(spec, NULL, &c) != NC_OK) {
        fprintf(stderr, "nerfcl: %s\n", nc_last_error());
        return 2;
    }
    printf("selected: %s / %s\n", c->platform_name, c->device_name);
    char d[1400];
    nc_cl_tune_describe(c, d, sizeof d);
    printf("tunables: %s\n", d);
    nc_cl_ctx_destroy(c);
    return 0;
}

int main(int argc, char **argv)
{
    /* a full disk or a file-size limit must be an error message, not a
     * signal that kills the run mid-write */
    signal(SIGXFSZ, SIG_IGN);
    signal(SIGPIPE, SIG_IGN);
    if (argc < 2) {
        usage(stderr);
        return 2;
    }
    /* under mpirun (or srun): train's ranks; a plain run never starts MPI */
    if (nc_dist_launched()) {
        nc_dist *d;
        if (nc_dist_open(&argc, &argv, &d) != NC_OK) {
            fprintf(stderr, "nerfcl: %s\n", nc_last_error());
            return 2;
        }
        int code = 2;
        if (strcmp(argv[1], "train") == 0) {
            nc_cli_set_dist(d);
            code = nc_cmd_train(argc - 2, argv + 2);
        } else if (d->rank == 0)
            fprintf(stderr, "nerfcl %s: runs as one process; only 'nerfcl train' runs under mpirun\n", argv[1]);
        d->close(d);
        return code;
    }
    const char *cmd = argv[1];
    if (strcmp(cmd, "train") == 0)
        return nc_cmd_train(argc - 2, argv + 2);
    if (strcmp(cmd, "render") == 0)
        return nc_cmd_render(argc - 2, argv + 2);
    if (strcmp(cmd, "eval") == 0)
        return nc_cmd_eval(argc - 2, argv + 2);
    if (strcmp(cmd, "colmap") == 0)
        return nc_cmd_colmap(argc - 2, argv + 2);
    if (strcmp(cmd, "export") == 0)
        return nc_cmd_export(argc - 2, argv + 2);
    if (strcmp(cmd, "view") == 0)
        return nc_cmd_view(argc - 2, argv + 2);
    if (strcmp(cmd, "devices") == 0)
        return cmd_devices(argc - 2, argv + 2);
    if (strcmp(cmd, "version") == 0 || strcmp(cmd, "--version") == 0) {
        printf("nerfcl %s\n", NERFCL_VERSION);
        return 0;
    }
    if (strcmp(cmd, "help") == 0 || strcmp(cmd, "--help") == 0 || strcmp(cmd, "-h") == 0) {
        usage(stdout);
        return 0;
    }
    fprintf(stderr, "nerfcl: unknown command '%s' (see 'nerfcl --help')\n", cmd);
    return 2;
}
