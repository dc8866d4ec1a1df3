/* The viewer's side of a model (view_model.h). */
#include "view_model.h"

#include <cjson/cJSON.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>


static unsigned char u8(float v)
{
    v = v < 0 ? 0 : v > 1 ? 1 : v;
    return (unsigned char)lrintf(v * 255.0f);
}

nc_status nc_view_model_render(void *user, const nc_view_req *rq, unsigned char *out)
{
    nc_view_model *c = user;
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

char *nc_view_scene_json(const nc_scene *sc, const nc_nerf_config *cf, long step)
{
    double up[3] = {0, 0, 0}, ctr[3] = {0, 0, 0}, fwd[3] = {0, 0, 0}, tgt[3] = {0, 0, 0};
    for (int v = 0; v < sc->n_views; v++) {
        const float *c = sc->cams + (size_t)v * NC_CAM_FLOATS;
        for (int k = 0; k < 3; k++) {
            up[k] += c[5 + 4 * k];
            ctr[k] += c[7 + 4 * k] / sc->n_views;
            fwd[k] -= c[6 + 4 * k] / sc->n_views;
        }
    }
    if (cf->ndc_near > 0) /* forward-facing: in front of the cameras, at twice the near plane */
        for (int k = 0; k < 3; k++)
            tgt[k] = ctr[k] + fwd[k] * 2.0 * (cf->near > 0 ? cf->near : 1.0);
    else if (!cf->contract && cf->box_size > 0) /* an object: the box's centre */
        for (int k = 0; k < 3; k++)
            tgt[k] = cf->box_min[k] + 0.5 * cf->box_size;
    cJSON *root = cJSON_CreateObject(), *cams = cJSON_CreateArray();
    cJSON_AddNumberToObject(root, "w", sc->w);
    cJSON_AddNumberToObject(root, "h", sc->h);
    cJSON_AddNumberToObject(root, "step", (double)step);
    cJSON_AddItemToObject(root, "target", cJSON_CreateDoubleArray(tgt, 3));
    cJSON_AddItemToObject(root, "up", cJSON_CreateDoubleArray(up, 3));
    for (int v = 0; v < sc->n_views; v++) {
        const float *c = sc->cams + (size_t)v * NC_CAM_FLOATS;
        cJSON *e = cJSON_CreateObject();
        cJSON_AddNumberToObject(e, "fx", c[0]);
        cJSON_AddNumberToObject(e, "fy", c[1]);
        cJSON_AddItemToObject(e, "c2w", cJSON_CreateFloatArray(c + 4, 12));
        cJSON_AddItemToArray(cams, e);
    }
    cJSON_AddItemToObject(root, "cameras", cams);
    char *js = cJSON_PrintUnformatted(root);
    cJSON_Delete(root);
    return js;
}

void nc_view_model_free(nc_view_model *c)
{
    free(c->rgb);
    free(c->depth);
    free(c->acc);
    memset(c, 0, sizeof *c);
}
