/* nerfcl view: a trained run in the browser (the server is src/app/viewer.c,
 * the page web/viewer.html). */
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "../app/run.h"
#include "../app/view_model.h"
#include "../app/viewer.h"

int nc_cmd_view(int argc, char **argv);

static volatile sig_atomic_t stop_flag;
static void on_signal(int sig)
{
    (void)sig;
    stop_flag = 1;
}

static void usage_view(FILE *f)
{
    fprintf(f, "usage: nerfcl view RUN [--port P] [--host ADDR] [--device D|ref]\n"
               "serves the run in the browser at http://127.0.0.1:P/ (default 7007; 0: any free port): drag to\n"
               "orbit, shift-drag to pan, wheel to zoom; the training cameras as frustums; colour, depth and\n"
               "opacity views; a resolution slider.  --host 0.0.0.0 makes it reachable from other machines.\n");
}

int nc_cmd_view(int argc, char **argv)
{
    const char *run = NULL, *host = NULL, *device = NULL;
    int port = 7007;
    for (int i = 0; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(a, "--port") && v) {
            if (!nc_cli_port("nerfcl view", argv[++i], &port))
                return 2;
        } else if (!strcmp(a, "--host") && v)
            host = argv[++i];
        else if (!strcmp(a, "--device") && v)
            device = argv[++i];
        else if (!strcmp(a, "--help")) {
            usage_view(stdout);
            return 0;
        } else if (a[0] != '-' && !run)
            run = a;
        else {
            usage_view(stderr);
            return 2;
        }
    }
    if (!run) {
        usage_view(stderr);
        return 2;
    }
    nc_run r;
    nc_status s = nc_run_open(run, NULL, "train", 0, device, &r);
    if (s != NC_OK) {
        nc_run_close(&r);
        return nc_cli_fail("nerfcl", s);
    }
    char *js = nc_view_scene_json(&r.scene, &r.rc.nerf, r.step);
    nc_viewer *v = NULL;
    nc_viewer_opts vo = {host, port, js};
    if (!js || nc_viewer_start(&vo, &v) != NC_OK) {
        fprintf(stderr, "nerfcl: %s\n", js ? nc_last_error() : "view: out of memory");
        free(js);
        nc_run_close(&r);
        return 2;
    }
    free(js);
    if (host && strcmp(host, "127.0.0.1"))
        fprintf(stderr, "nerfcl: WARNING: the viewer listens on %s:%d: anyone who can reach this machine there can "
                "see the scene and make it render\n", host, nc_viewer_port(v));
    printf("viewer: http://%s:%d/ (run %s at step %ld; Ctrl-C to stop)\n", host ? host : "127.0.0.1",
           nc_viewer_port(v), run, r.step);
    fflush(stdout);
    signal(SIGINT, on_signal);
    signal(SIGTERM, on_signal);
    nc_view_model ctx = {r.n, NULL, NULL, NULL, 0};
    long frames = 0;
    while (!stop_flag) {
        double ms;
        if (nc_viewer_serve(v, nc_view_model_render, &ctx, 200, &ms))
            frames++;
    }
    nc_viewer_stop(v);
    printf("viewer: stopped after %ld renders\n", frames);
    nc_view_model_free(&ctx);
    nc_run_close(&r);
    return 0;
}
