/* What the viewer needs of a model, shared by nerfcl view and nerfcl train
 * --view: the scene for the page and a render of a request. */
#ifndef NC_APP_VIEW_MODEL_H
#define NC_APP_VIEW_MODEL_H
#include "nerfcl/nerf.h"
#include "nerfcl/scene.h"
#include "viewer.h"

typedef struct {
    nc_nerf *n;
    float *rgb, *depth, *acc; /* scratch, grown as requests need */
    size_t cap;
} nc_view_model;
/* rq rendered by the model (deterministic sampling: nothing of training's
 * state changes) into 8-bit RGB; depth and opacity as grey */
nc_status nc_view_model_render(void *user, const nc_view_req *rq, unsigned char *out);
void nc_view_model_free(nc_view_model *c);
/* GET /api/scene: image size, step, a pivot, the up direction, the cameras */
char *nc_view_scene_json(const nc_scene *sc, const nc_nerf_config *cf, long step);
#endif
