/* The browser viewer's server (viewer.h). */
#include "viewer.h"
#include "app.h"

#include <arpa/inet.h>
#include <errno.h>
#include <math.h>
#include <microhttpd.h>
#include <netinet/in.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>

extern const char nc_web_viewer_html[]; /* web/viewer.html, embedded (web/meson.build) */

struct nc_viewer {
    struct MHD_Daemon *d;
    int port;
    char *scene_json;
    pthread_mutex_t mu;
    pthread_cond_t cv;
    int pending, done, stopping; /* the one slot: a request waits, is served, its result taken */
    unsigned long ticket, served;
    nc_view_req req;
    unsigned char *result;
    nc_status result_status;
    char result_err[256];
};

/* a decimal number with nothing after it, finite and below 1e6 in magnitude */
static int parse_num(const char *s, double *v)
{
    if (!s || !*s || strlen(s) > 64)
        return 0;
    char *e;
    errno = 0;
    *v = strtod(s, &e);
    return !*e && !errno && isfinite(*v) && fabs(*v) < 1e6;
}

nc_status nc_view_parse(const char *c2w, const char *fx, const char *fy, const char *w, const char *h,
                        const char *mode, nc_view_req *out)
{
    memset(out, 0, sizeof *out);
    double m[12], f[2], wh[2];
    if (!c2w || strlen(c2w) > 1024)
        return nc_set_error(NC_ERR_PARSE, "c2w: 12 comma-separated numbers are required");
    char buf[1100];
    snprintf(buf, sizeof buf, "%s", c2w);
    int k = 0;
    for (char *p = buf;;) {
        char *q = strchr(p, ',');
        if (q)
            *q = 0;
        if (k >= 12 || !parse_num(p, &m[k]))
            return nc_set_error(NC_ERR_PARSE, "c2w: number %d is missing, extra or not a finite number below 1e6",
                                k + 1);
        k++;
        if (!q)
            break;
        p = q + 1;
    }
    if (k != 12)
        return nc_set_error(NC_ERR_PARSE, "c2w: %d numbers, not 12", k);
    for (int i = 0; i < 3; i++) /* the rotation part orthonormal */
        for (int j = 0; j < 3; j++) {
            double d = 0;
            for (int r = 0; r < 3; r++)
                d += m[4 * r + i] * m[4 * r + j];
            if (fabs(d - (i == j)) > 1e-3)
                return nc_set_error(NC_ERR_PARSE, "c2w: the 3x3 part is not a rotation");
        }
    if (!parse_num(fx, &f[0]) || !parse_num(fy, &f[1]) || !(f[0] >= 0.01) || !(f[1] >= 0.01))
        return nc_set_error(NC_ERR_PARSE, "fx, fy: focal lengths of 0.01 pixels or more are required");
    if (!parse_num(w, &wh[0]) || !parse_num(h, &wh[1]) || wh[0] != floor(wh[0]) || wh[1] != floor(wh[1]) ||
        wh[0] < 8 || wh[1] < 8 || wh[0] > NC_VIEW_MAX_SIDE || wh[1] > NC_VIEW_MAX_SIDE)
        return nc_set_error(NC_ERR_PARSE, "w, h: whole numbers of pixels 8..%d are required", NC_VIEW_MAX_SIDE);
    out->w = (int)wh[0], out->h = (int)wh[1];
    if (!mode || !strcmp(mode, "rgb"))
        out->mode = NC_VIEW_RGB;
    else if (!strcmp(mode, "depth"))
        out->mode = NC_VIEW_DEPTH;
    else if (!strcmp(mode, "opacity"))
        out->mode = NC_VIEW_OPACITY;
    else
        return nc_set_error(NC_ERR_PARSE, "mode: rgb, depth or opacity");
    out->cam[0] = (float)f[0], out->cam[1] = (float)f[1];
    out->cam[2] = 0.5f * out->w, out->cam[3] = 0.5f * out->h;
    for (int i = 0; i < 12; i++)
        out->cam[4 + i] = (float)m[i];
    return NC_OK;
}

/* mode: MHD_RESPMEM_PERSISTENT (static text), _MUST_COPY, or _MUST_FREE
 * (a malloc'd frame handed over: freed by the library, or here on failure) */
static enum MHD_Result reply(struct MHD_Connection *c, unsigned code, const char *type, const void *data, size_t len,
                             enum MHD_ResponseMemoryMode mode)
{
    struct MHD_Response *r = MHD_create_response_from_buffer(len, (void *)data, mode);
    if (!r) {
        if (mode == MHD_RESPMEM_MUST_FREE)
            free((void *)data);
        return MHD_NO;
    }
    MHD_add_response_header(r, "Content-Type", type);
    MHD_add_response_header(r, "Cache-Control", "no-store");
    MHD_add_response_header(r, "X-Content-Type-Options", "nosniff");
    enum MHD_Result ok = MHD_queue_response(c, code, r);
    MHD_destroy_response(r);
    return ok;
}

static enum MHD_Result text(struct MHD_Connection *c, unsigned code, const char *msg)
{
    return reply(c, code, "text/plain; charset=utf-8", msg, strlen(msg), MHD_RESPMEM_MUST_COPY);
}

/* a render through the slot: wait for it to be free, queue, wait for the result */
static enum MHD_Result render(nc_viewer *v, struct MHD_Connection *c, const nc_view_req *rq)
{
    struct timespec until;
    clock_gettime(CLOCK_REALTIME, &until);
    until.tv_sec += 30;
    pthread_mutex_lock(&v->mu);
    while ((v->pending || v->done) && !v->stopping)
        if (pthread_cond_timedwait(&v->cv, &v->mu, &until) == ETIMEDOUT)
            break;
    if (v->pending || v->done || v->stopping) {
        pthread_mutex_unlock(&v->mu);
        return text(c, MHD_HTTP_SERVICE_UNAVAILABLE, "busy: another render is queued\n");
    }
    v->req = *rq;
    v->pending = 1;
    unsigned long mine = ++v->ticket;
    pthread_cond_broadcast(&v->cv);
    while (!(v->done && v->served == mine) && !v->stopping)
        pthread_cond_wait(&v->cv, &v->mu);
    if (v->stopping && !(v->done && v->served == mine)) {
        pthread_mutex_unlock(&v->mu);
        return text(c, MHD_HTTP_SERVICE_UNAVAILABLE, "stopping\n");
    }
    unsigned char *img = v->result;
    nc_status s = v->result_status;
    char err[300];
    snprintf(err, sizeof err, "render failed: %s\n", v->result_err);
    v->result = NULL;
    v->done = 0;
    pthread_cond_broadcast(&v->cv);
    pthread_mutex_unlock(&v->mu);
    if (s != NC_OK || !img) {
        free(img);
        return text(c, MHD_HTTP_INTERNAL_SERVER_ERROR, err);
    }
    return reply(c, MHD_HTTP_OK, "application/octet-stream", img, (size_t)rq->w * rq->h * 3, MHD_RESPMEM_MUST_FREE);
}

static enum MHD_Result handle(void *cls, struct MHD_Connection *c, const char *url, const char *method,
                              const char *version, const char *upload, size_t *upload_size, void **state)
{
    (void)version;
    (void)upload;
    nc_viewer *v = cls;
    if (!*state) { /* the first call per request carries only the headers */
        *state = (void *)1;
        return MHD_YES;
    }
    if (*upload_size) { /* a body: not taken */
        *upload_size = 0;
        return MHD_YES;
    }
    if (strcmp(method, "GET") && strcmp(method, "HEAD"))
        return text(c, MHD_HTTP_METHOD_NOT_ALLOWED, "only GET\n");
    if (!strcmp(url, "/") || !strcmp(url, "/index.html"))
        return reply(c, MHD_HTTP_OK, "text/html; charset=utf-8", nc_web_viewer_html, strlen(nc_web_viewer_html),
                     MHD_RESPMEM_PERSISTENT);
    if (!strcmp(url, "/api/scene"))
        return reply(c, MHD_HTTP_OK, "application/json", v->scene_json, strlen(v->scene_json), MHD_RESPMEM_PERSISTENT);
    if (!strcmp(url, "/api/render")) {
#define ARG(name) MHD_lookup_connection_value(c, MHD_GET_ARGUMENT_KIND, name)
        nc_view_req rq;
        if (nc_view_parse(ARG("c2w"), ARG("fx"), ARG("fy"), ARG("w"), ARG("h"), ARG("mode"), &rq) != NC_OK) {
            char msg[300];
            snprintf(msg, sizeof msg, "bad request: %s\n", nc_last_error());
            return text(c, MHD_HTTP_BAD_REQUEST, msg);
        }
#undef ARG
        return render(v, c, &rq);
    }
    return text(c, MHD_HTTP_NOT_FOUND, "not found\n");
}

nc_status nc_viewer_start(const nc_viewer_opts *o, nc_viewer **out)
{
    *out = NULL;
    struct sockaddr_in addr;
    memset(&addr, 0, sizeof addr);
    addr.sin_family = AF_INET;
    addr.sin_port = htons((unsigned short)o->port);
    const char *host = o->host ? o->host : "127.0.0.1";
    if (o->port < 0 || o->port > 65535 || inet_pton(AF_INET, host, &addr.sin_addr) != 1)
        return nc_set_error(NC_ERR_INVALID, "viewer: --host must be an IPv4 address and --port 0..65535 (got %s:%d)",
                            host, o->port);
    nc_viewer *v = calloc(1, sizeof *v);
    if (!v || !(v->scene_json = strdup(o->scene_json ? o->scene_json : "{}"))) {
        free(v);
        return nc_set_error(NC_ERR_NOMEM, "viewer: out of memory");
    }
    pthread_mutex_init(&v->mu, NULL);
    pthread_cond_init(&v->cv, NULL);
    /* a thread per connection (a render waits for the model's owner), at
     * most 16 at once, 10 s idle timeout, 32 KiB of request headers */
    v->d = MHD_start_daemon(MHD_USE_THREAD_PER_CONNECTION | MHD_USE_INTERNAL_POLLING_THREAD | MHD_USE_ERROR_LOG, 0,
                            NULL, NULL, handle, v, MHD_OPTION_SOCK_ADDR, (struct sockaddr *)&addr,
                            MHD_OPTION_CONNECTION_LIMIT, (unsigned)16, MHD_OPTION_CONNECTION_TIMEOUT, (unsigned)10,
                            MHD_OPTION_CONNECTION_MEMORY_LIMIT, (size_t)32768, MHD_OPTION_END);
    if (!v->d) {
        free(v->scene_json);
        free(v);
        return nc_set_error(NC_ERR_IO, "viewer: cannot listen on %s:%d (%s)", host, o->port, strerror(errno));
    }
    const union MHD_DaemonInfo *info = MHD_get_daemon_info(v->d, MHD_DAEMON_INFO_BIND_PORT);
    v->port = info ? info->port : o->port;
    *out = v;
    return NC_OK;
}

int nc_viewer_port(const nc_viewer *v) { return v->port; }

int nc_viewer_serve(nc_viewer *v, nc_view_render_fn fn, void *user, int timeout_ms, double *ms)
{
    pthread_mutex_lock(&v->mu);
    if (!v->pending && timeout_ms > 0) {
        struct timespec until;
        clock_gettime(CLOCK_REALTIME, &until);
        until.tv_sec += timeout_ms / 1000;
        until.tv_nsec += (long)(timeout_ms % 1000) * 1000000L;
        if (until.tv_nsec >= 1000000000L)
            until.tv_sec++, until.tv_nsec -= 1000000000L;
        while (!v->pending && !v->stopping)
            if (pthread_cond_timedwait(&v->cv, &v->mu, &until) == ETIMEDOUT)
                break;
    }
    if (!v->pending) {
        pthread_mutex_unlock(&v->mu);
        return 0;
    }
    nc_view_req rq = v->req;
    unsigned long t = v->ticket;
    pthread_mutex_unlock(&v->mu);
    double t0 = nc_now();
    unsigned char *img = malloc((size_t)rq.w * rq.h * 3);
    nc_status s = img ? fn(user, &rq, img) : nc_set_error(NC_ERR_NOMEM, "out of memory");
    if (ms)
        *ms = (nc_now() - t0) * 1e3;
    pthread_mutex_lock(&v->mu);
    v->result = s == NC_OK ? img : NULL;
    if (s != NC_OK)
        free(img);
    v->result_status = s;
    snprintf(v->result_err, sizeof v->result_err, "%s", s == NC_OK ? "" : nc_last_error());
    v->pending = 0;
    v->done = 1;
    v->served = t;
    pthread_cond_broadcast(&v->cv);
    pthread_mutex_unlock(&v->mu);
    return 1;
}

void nc_viewer_stop(nc_viewer *v)
{
    if (!v)
        return;
    pthread_mutex_lock(&v->mu);
    v->stopping = 1;
    pthread_cond_broadcast(&v->cv);
    pthread_mutex_unlock(&v->mu);
    MHD_stop_daemon(v->d);
    free(v->result);
    free(v->scene_json);
    pthread_mutex_destroy(&v->mu);
    pthread_cond_destroy(&v->cv);
    free(v);
}
