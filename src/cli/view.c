/* nerfcl view: a trained run in the browser (the server is src/app/viewer.c,
 * the page web/viewer.html). */
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../app/run.h"
#include "../app/viewer.h"

int nc_cmd_view(int argc, char **argv);

static volatile sig_atomic_t stop_flag;
static void on_signal(int sig)
{
    (void)sig;
    stop_flag = 1;
}

typedef struct {
    nc_nerf *n;
    float *rgb, *depth, *acc;
    size_t cap;
} view_ctx;

static unsigned char u8(float v)
{
    v = v < 0 ? 0 : v > 1 ? 1 : v;
    return (unsigned char)lrintf(v * 255.0f);
}

static nc_status render_cb(void *user, const nc_view_req *rq, unsigned char *out)
{
    view_ctx *c = user;
    size_t np = (size_t)rq->w * rq->h;
    if (np > c->cap) {
        free(c->rgb), free(c->depth), free(c->acc);
        c->rgb = malloc(12 * np), c->depth = malloc(4 * np), c->acc = malloc(4 * np);
        c->cap = c->rgb && c->depth && c->acc ? np : 0;
        if (!c->cap)
            return nc_set_error(NC_ERR_NOMEM, "view: out of memory for %zu pixels", np);
    }
    NC_CHECK(nc_nerf_render(c->n, rq->cam, rq->w, rq->h, c->rgb, c->depth, c->acc));
    if (rq->mode == NC_VIEW_RGB) {
        for (size_t q = 0; q < 3 * np; q++)
            out[q] = u8(c->rgb[q]);
        return NC_OK;
    }
    float lo = INFINITY, hi = -INFINITY; /* depth: the hits' range, near white .. far black */
    for (size_t q = 0; q < np; q++)
        if (c->acc[q] > 0.5f) {
            float d = c->depth[q] / c->acc[q];
            lo = d < lo ? d : lo;
            hi = d > hi ? d : hi;
        }
    for (size_t q = 0; q < np; q++) {
        float v = c->acc[q];
        if (rq->mode == NC_VIEW_DEPTH)
            v = c->acc[q] > 0.5f && hi > lo ? 1.0f - (c->depth[q] / c->acc[q] - lo) / (hi - lo) : 0.0f;
        out[3 * q] = out[3 * q + 1] = out[3 * q + 2] = u8(v);
    }
    return NC_OK;
}

/* the scene for the page: image size, a pivot, the up direction, the training cameras */
static char *scene_json(const nc_run *r)
{
    const nc_scene *sc = &r->scene;
    double up[3] = {0, 0, 0}, ctr[3] = {0, 0, 0}, fwd[3] = {0, 0, 0}, tgt[3] = {0, 0, 0};
    for (int v = 0; v < sc->n_views; v++) {
        const float *c = sc->cams + (size_t)v * NC_CAM_FLOATS;
        for (int k = 0; k < 3; k++) {
            up[k] += c[5 + 4 * k];
            ctr[k] += c[7 + 4 * k] / sc->n_views;
            fwd[k] -= c[6 + 4 * k] / sc->n_views;
        }
    }
    const nc_nerf_config *cf = &r->rc.nerf;
    if (cf->ndc_near > 0) /* forward-facing: in front of the cameras, at twice the near plane */
        for (int k = 0; k < 3; k++)
            tgt[k] = ctr[k] + fwd[k] * 2.0 * (cf->near > 0 ? cf->near : 1.0);
    else if (!cf->contract && cf->box_size > 0) /* an object: the box's centre */
        for (int k = 0; k < 3; k++)
            tgt[k] = cf->box_min[k] + 0.5 * cf->box_size;
    size_t cap = 256 + (size_t)sc->n_views * 400;
    char *s = malloc(cap);
    if (!s)
        return NULL;
    size_t o = (size_t)snprintf(s, cap, "{\"w\": %d, \"h\": %d, \"step\": %ld, \"target\": [%.9g, %.9g, %.9g], "
                                "\"up\": [%.9g, %.9g, %.9g], \"cameras\": [", sc->w, sc->h, r->step, tgt[0], tgt[1],
                                tgt[2], up[0], up[1], up[2]);
    for (int v = 0; v < sc->n_views && o < cap; v++) {
        const float *c = sc->cams + (size_t)v * NC_CAM_FLOATS;
        o += (size_t)snprintf(s + o, cap - o, "%s{\"fx\": %.9g, \"fy\": %.9g, \"c2w\": [", v ? ", " : "",
                              (double)c[0], (double)c[1]);
        for (int i = 0; i < 12 && o < cap; i++)
            o += (size_t)snprintf(s + o, cap - o, "%s%.9g", i ? ", " : "", (double)c[4 + i]);
        if (o < cap)
            o += (size_t)snprintf(s + o, cap - o, "]}");
    }
    if (o < cap)
        snprintf(s + o, cap - o, "]}");
    return s;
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
            char *e;
            long p = strtol(v, &e, 10);
            if (*e || p < 0 || p > 65535) {
                fprintf(stderr, "nerfcl view: --port must be 0..65535 (got '%s')\n", v);
                return 2;
            }
            port = (int)p;
            i++;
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
    if (nc_run_open(run, NULL, "train", 0, device, &r) != NC_OK) {
        fprintf(stderr, "nerfcl: %s\n", nc_last_error());
        return 2;
    }
    char *js = scene_json(&r);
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
        fprintf(stderr, "WARNING: the viewer listens on %s:%d: anyone who can reach this machine there can "
                "see the scene and make it render\n", host, nc_viewer_port(v));
    printf("viewer: http://%s:%d/ (run %s at step %ld; Ctrl-C to stop)\n", host ? host : "127.0.0.1",
           nc_viewer_port(v), run, r.step);
    fflush(stdout);
    signal(SIGINT, on_signal);
    signal(SIGTERM, on_signal);
    view_ctx ctx = {r.n, NULL, NULL, NULL, 0};
    long frames = 0;
    while (!stop_flag) {
        double ms;
        if (nc_viewer_serve(v, render_cb, &ctx, 200, &ms))
            frames++;
    }
    nc_viewer_stop(v);
    printf("viewer: stopped after %ld renders\n", frames);
    free(ctx.rgb), free(ctx.depth), free(ctx.acc);
    nc_run_close(&r);
    return 0;
}
