/* Presets and the run config's JSON form. */
#include "run_config.h"

#include <cjson/cJSON.h>
#include <stdio.h>
#include <string.h>

int nc_run_preset(const char *name, nc_run_config *rc)
{
    memset(rc, 0, sizeof *rc);
    nc_nerf_config_paper(&rc->nerf);
    rc->lr0 = 5e-4f;
    rc->lr1 = 5e-5f;
    rc->downscale = 1;
    rc->log_every = 10;
    rc->nerf.near = rc->nerf.far = 0.0f; /* from the scene (--set near=... to override) */
    if (strcmp(name, "paper") == 0) {
        /* the paper's model and defaults; 200k+ steps to converge */
        rc->iters = 200000;
        rc->eval_every = 5000;
        rc->ckpt_every = 1000;
    } else if (strcmp(name, "small") == 0) {
        /* the paper model scaled down to fit a 2-core CPU: same structure
         * (skip, direction branch, coarse + fine), 4x64, 32 + 32 samples,
         * 512 rays, lr 1e-3 -> 1e-4.  Measured on data/objects at 100x100:
         * about 4.5 it/s and 19-20 dB held-out after 3 minutes, where a 6x128
         * net with 32 + 64 samples was still at 10 dB. */
        rc->nerf.n_rays = 512;
        rc->nerf.chunk = 512;
        rc->nerf.n_coarse = 32;
        rc->nerf.n_fine = 32;
        /* softplus density: never dead at init, where relu(sigma) is 0 for
         * every sample whenever the head's bias starts negative */
        rc->nerf.net = (nc_nerf_net_config){4, 64, 2, 0, 0, 1, 32, NC_ACT_SOFTPLUS};
        rc->nerf.precrop_iters = 100;
        rc->lr0 = 1e-3f;
        rc->lr1 = 1e-4f;
        rc->iters = 20000;
        rc->eval_every = 500;
        rc->ckpt_every = 500;
    } else {
        return -1;
    }
    snprintf(rc->preset, sizeof rc->preset, "%s", name);
    rc->nerf.random_bg = 0; /* white, as the paper's Blender runs; --set random_bg=1 for random */
    return 0;
}

char *nc_run_config_to_json(const nc_run_config *rc)
{
    const nc_nerf_config *c = &rc->nerf;
    cJSON *o = cJSON_CreateObject();
    cJSON_AddStringToObject(o, "preset", rc->preset);
    cJSON_AddStringToObject(o, "data", rc->data);
    cJSON_AddNumberToObject(o, "iters", rc->iters);
    cJSON_AddNumberToObject(o, "minutes", rc->minutes);
    cJSON_AddNumberToObject(o, "lr0", rc->lr0);
    cJSON_AddNumberToObject(o, "lr1", rc->lr1);
    cJSON_AddNumberToObject(o, "downscale", rc->downscale);
    cJSON_AddNumberToObject(o, "eval_every", rc->eval_every);
    cJSON_AddNumberToObject(o, "ckpt_every", rc->ckpt_every);
    cJSON_AddNumberToObject(o, "log_every", rc->log_every);
    cJSON_AddNumberToObject(o, "n_rays", c->n_rays);
    cJSON_AddNumberToObject(o, "chunk", c->chunk);
    cJSON_AddNumberToObject(o, "n_coarse", c->n_coarse);
    cJSON_AddNumberToObject(o, "n_fine", c->n_fine);
    cJSON_AddNumberToObject(o, "pos_freqs", c->pos_freqs);
    cJSON_AddNumberToObject(o, "dir_freqs", c->dir_freqs);
    cJSON_AddNumberToObject(o, "depth", c->net.depth);
    cJSON_AddNumberToObject(o, "width", c->net.width);
    cJSON_AddNumberToObject(o, "skip", c->net.skip);
    cJSON_AddNumberToObject(o, "view_dep", c->net.view_dep);
    cJSON_AddNumberToObject(o, "view_width", c->net.view_width);
    cJSON_AddStringToObject(o, "sigma_act", nc_act_name(c->net.sigma_act));
    cJSON_AddNumberToObject(o, "near", c->near);
    cJSON_AddNumberToObject(o, "far", c->far);
    cJSON *bg = cJSON_CreateFloatArray(c->bg, 3);
    cJSON_AddItemToObject(o, "bg", bg);
    cJSON_AddNumberToObject(o, "random_bg", c->random_bg);
    cJSON_AddNumberToObject(o, "deterministic", c->deterministic);
    cJSON_AddNumberToObject(o, "t_eps", c->t_eps);
    cJSON_AddNumberToObject(o, "seed", (double)c->seed);
    cJSON_AddNumberToObject(o, "precrop_iters", c->precrop_iters);
    cJSON_AddNumberToObject(o, "precrop_frac", c->precrop_frac);
    char *s = cJSON_Print(o);
    cJSON_Delete(o);
    return s;
}

nc_status nc_run_config_from_json(const char *json, const char *what, nc_run_config *rc)
{
    cJSON *o = cJSON_Parse(json);
    if (!cJSON_IsObject(o)) {
        cJSON_Delete(o);
        return nc_set_error(NC_ERR_PARSE, "%s: malformed JSON (expected an object of config fields)", what);
    }
    nc_status s = NC_OK;
    nc_nerf_config *c = &rc->nerf;
    cJSON *it;
    cJSON_ArrayForEach(it, o)
    {
        const char *k = it->string;
        double v = cJSON_IsNumber(it) ? it->valuedouble : 0;
        int isnum = cJSON_IsNumber(it);
#define NUM(name, dst)                                                                          \
    if (strcmp(k, name) == 0) {                                                                 \
        if (!isnum) {                                                                           \
            s = nc_set_error(NC_ERR_PARSE, "%s: \"%s\" must be a number", what, k);             \
            break;                                                                              \
        }                                                                                       \
        dst;                                                                                    \
        continue;                                                                               \
    }
        NUM("iters", rc->iters = (int)v)
        NUM("minutes", rc->minutes = v)
        NUM("lr0", rc->lr0 = (float)v)
        NUM("lr1", rc->lr1 = (float)v)
        NUM("downscale", rc->downscale = (int)v)
        NUM("eval_every", rc->eval_every = (int)v)
        NUM("ckpt_every", rc->ckpt_every = (int)v)
        NUM("log_every", rc->log_every = (int)v)
        NUM("n_rays", c->n_rays = (int)v)
        NUM("chunk", c->chunk = (int)v)
        NUM("n_coarse", c->n_coarse = (int)v)
        NUM("n_fine", c->n_fine = (int)v)
        NUM("pos_freqs", c->pos_freqs = (int)v)
        NUM("dir_freqs", c->dir_freqs = (int)v)
        NUM("depth", c->net.depth = (int)v)
        NUM("width", c->net.width = (int)v)
        NUM("skip", c->net.skip = (int)v)
        NUM("view_dep", c->net.view_dep = (int)v)
        NUM("view_width", c->net.view_width = (int)v)
        NUM("near", c->near = (float)v)
        NUM("far", c->far = (float)v)
        NUM("random_bg", c->random_bg = (int)v)
        NUM("deterministic", c->deterministic = (int)v)
        NUM("t_eps", c->t_eps = (float)v)
        NUM("seed", c->seed = (uint64_t)v)
        NUM("precrop_iters", c->precrop_iters = (int)v)
        NUM("precrop_frac", c->precrop_frac = (float)v)
#undef NUM
        if (strcmp(k, "preset") == 0 && cJSON_IsString(it)) {
            snprintf(rc->preset, sizeof rc->preset, "%s", it->valuestring);
            continue;
        }
        if (strcmp(k, "data") == 0 && cJSON_IsString(it)) {
            snprintf(rc->data, sizeof rc->data, "%s", it->valuestring);
            continue;
        }
        if (strcmp(k, "sigma_act") == 0 && cJSON_IsString(it) && nc_act_from_name(it->valuestring) >= 0) {
            c->net.sigma_act = (nc_act)nc_act_from_name(it->valuestring);
            continue;
        }
        if (strcmp(k, "bg") == 0 && cJSON_IsArray(it) && cJSON_GetArraySize(it) == 3) {
            for (int i = 0; i < 3; i++)
                c->bg[i] = (float)cJSON_GetArrayItem(it, i)->valuedouble;
            continue;
        }
        s = nc_set_error(NC_ERR_PARSE, "%s: unknown or ill-typed field \"%s\"", what, k);
        break;
    }
    cJSON_Delete(o);
    return s;
}
