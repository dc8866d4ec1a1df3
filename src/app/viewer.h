/* The browser viewer's server: libmicrohttpd on loopback by default,
 * serving the page (web/viewer.html, embedded), the scene's cameras as JSON
 * and renders of any camera.  The HTTP threads never touch the model: a
 * render request waits in a one-slot queue until the owner of the model
 * (nerfcl view's loop, or the trainer between steps) serves it. */
#ifndef NC_APP_VIEWER_H
#define NC_APP_VIEWER_H
#include <stddef.h>

#include "nerfcl/backend.h"

enum { NC_VIEW_RGB = 0, NC_VIEW_DEPTH = 1, NC_VIEW_OPACITY = 2 };
#define NC_VIEW_MAX_SIDE 1024

typedef struct {
    float cam[NC_CAM_FLOATS]; /* pinhole, cx = w / 2, cy = h / 2 */
    int w, h, mode;
} nc_view_req;

/* A render request's query fields (each NULL when absent): c2w (12 numbers,
 * comma-separated, row-major 3x4, a rotation within 1e-3), fx, fy (>= 0.01),
 * w, h (8..NC_VIEW_MAX_SIDE), mode (rgb|depth|opacity, default rgb).
 * Anything else fills err with the reason and returns NC_ERR_PARSE. */
nc_status nc_view_parse(const char *c2w, const char *fx, const char *fy, const char *w, const char *h,
                        const char *mode, nc_view_req *out);

/* renders rq into rgb [h][w][3] bytes */
typedef nc_status (*nc_view_render_fn)(void *user, const nc_view_req *rq, unsigned char *rgb);

typedef struct nc_viewer nc_viewer;
typedef struct {
    const char *host; /* NULL: 127.0.0.1 */
    int port;         /* 0: any free port */
    const char *scene_json; /* GET /api/scene */
} nc_viewer_opts;
nc_status nc_viewer_start(const nc_viewer_opts *o, nc_viewer **out);
int nc_viewer_port(const nc_viewer *v);
/* Serves the queued render request, waiting up to timeout_ms for one (0:
 * only one already queued).  Returns 1 if it rendered, 0 if none came;
 * *ms (if not NULL) receives the render's time. */
int nc_viewer_serve(nc_viewer *v, nc_view_render_fn fn, void *user, int timeout_ms, double *ms);
void nc_viewer_stop(nc_viewer *v);
#endif
