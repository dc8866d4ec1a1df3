/* Presets and the run config's JSON form. */
#include "run_config.h"

#include <cjson/cJSON.h>

#include "nerfcl/env.h"
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void nc_run_defaults(nc_run_config *rc)
{
    memset(rc, 0, sizeof *rc);
    nc_nerf_config_paper(&rc->nerf);
    rc->lr0 = 5e-4f;
    rc->lr1 = 5e-5f;
    rc->downscale = 1;
    rc->holdout = 8;
    rc->log_every = 10;
    rc->iters = 200000;
    rc->eval_every = 5000;
    rc->ckpt_every = 1000;
    rc->nerf.near = rc->nerf.far = 0.0f; /* from the scene (--set near=... to override) */
    rc->nerf.random_bg = 0; /* white, as the paper's Blender runs; --set random_bg=1 for random */
    rc->nerf.hash_init = 1e-4f;
    rc->nerf.occ_every = 16;
    rc->nerf.occ_decay = 0.95f;
    rc->nerf.occ_thickness = 0.01f;
    snprintf(rc->preset, sizeof rc->preset, "paper");
}

const char *nc_preset_dir(void)
{
    const char *d = nc_env_read().presets;
    return d ? d : NERFCL_PRESET_DIR;
}

char *nc_read_text(const char *path)
{
    FILE *f = fopen(path, "rb");
    if (!f)
        return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *t = n >= 0 && n < (1 << 20) ? malloc((size_t)n + 1) : NULL;
    if (t && fread(t, 1, (size_t)n, f) != (size_t)n) {
        free(t);
        t = NULL;
    }
    if (t)
        t[n] = 0;
    fclose(f);
    return t;
}

nc_status nc_run_preset(const char *name, nc_run_config *rc)
{
    nc_run_defaults(rc);
    char path[1400];
    if (strchr(name, '/') || strstr(name, ".json"))
        snprintf(path, sizeof path, "%s", name);
    else
        snprintf(path, sizeof path, "%s/%s.json", nc_preset_dir(), name);
    char *txt = nc_read_text(path);
    if (!txt)
        return nc_set_error(NC_ERR_IO, "%s: cannot read preset '%s' (presets: nerfcl train --help)", path, name);
    nc_status s = nc_run_config_from_json(txt, path, rc);
    free(txt);
    if (s == NC_OK && !strchr(name, '/') && !strstr(name, ".json"))
        snprintf(rc->preset, sizeof rc->preset, "%s", name);
    return s;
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
    cJSON_AddNumberToObject(o, "holdout", rc->holdout);
    cJSON_AddStringToObject(o, "scene_kind", nc_scene_kind_name(rc->scene_kind));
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
    if (isinf(c->far)) /* unbounded scenes; JSON has no infinity */
        cJSON_AddStringToObject(o, "far", "inf");
    else
        cJSON_AddNumberToObject(o, "far", c->far);
    cJSON *bg = cJSON_CreateFloatArray(c->bg, 3);
    cJSON_AddItemToObject(o, "bg", bg);
    cJSON_AddNumberToObject(o, "random_bg", c->random_bg);
    cJSON_AddNumberToObject(o, "deterministic", c->deterministic);
    cJSON_AddNumberToObject(o, "t_eps", c->t_eps);
    cJSON_AddNumberToObject(o, "keep_dead", c->keep_dead);
    cJSON_AddNumberToObject(o, "fwd_all", c->fwd_all);
    cJSON_AddNumberToObject(o, "seed", (double)c->seed);
    cJSON_AddNumberToObject(o, "precrop_iters", c->precrop_iters);
    cJSON_AddNumberToObject(o, "precrop_frac", c->precrop_frac);
    cJSON_AddNumberToObject(o, "feat_dim", c->net.feat_dim);
    cJSON_AddNumberToObject(o, "view_depth", c->net.view_depth);
    cJSON_AddNumberToObject(o, "last_delta", c->last_delta);
    cJSON_AddNumberToObject(o, "beta1", c->beta1);
    cJSON_AddNumberToObject(o, "beta2", c->beta2);
    cJSON_AddNumberToObject(o, "adam_eps", c->adam_eps);
    cJSON_AddStringToObject(o, "pos_enc", c->pos_enc == NC_POS_HASH ? "hash" : "freq");
    cJSON_AddStringToObject(o, "dir_enc", c->dir_enc == NC_ENC_SH ? "sh" : "freq");
    if (c->pos_enc == NC_POS_HASH) {
        cJSON_AddNumberToObject(o, "hash_levels", c->hash_levels);
        cJSON_AddNumberToObject(o, "hash_feats", c->hash_feats);
        cJSON_AddNumberToObject(o, "hash_log2_size", c->hash_log2_size);
        cJSON_AddNumberToObject(o, "hash_base_res", c->hash_base_res);
        cJSON_AddNumberToObject(o, "hash_max_res", c->hash_max_res);
        cJSON_AddNumberToObject(o, "hash_init", c->hash_init);
        cJSON_AddItemToObject(o, "box_min", cJSON_CreateFloatArray(c->box_min, 3));
        cJSON_AddNumberToObject(o, "box_size", c->box_size);
    }
    cJSON_AddNumberToObject(o, "ndc_near", c->ndc_near);
    cJSON_AddNumberToObject(o, "lindisp", c->lindisp);
    cJSON_AddStringToObject(o, "nan_policy", c->nan_skip ? "skip" : "stop");
    cJSON_AddStringToObject(o, "contract", c->contract == 2 ? "ball" : c->contract == 1 ? "cube" : "off");
    cJSON_AddNumberToObject(o, "refine_cams", c->refine_cams);
    if (c->refine_cams) {
        cJSON_AddNumberToObject(o, "cam_start", c->cam_start);
        cJSON_AddNumberToObject(o, "cam_lr_scale", c->cam_lr_scale);
        cJSON_AddNumberToObject(o, "cam_l2", c->cam_l2);
        cJSON_AddNumberToObject(o, "cam_focal_rate", c->cam_focal_rate);
        cJSON_AddNumberToObject(o, "cam_lr_half", c->cam_lr_half);
        cJSON_AddNumberToObject(o, "cam_c2f", c->cam_c2f);
        cJSON_AddNumberToObject(o, "cam_c2f_from", c->cam_c2f_from);
        cJSON_AddNumberToObject(o, "cam_gauge", c->cam_gauge);
        cJSON_AddNumberToObject(o, "cam_dolly", c->cam_dolly);
    }
    cJSON_AddNumberToObject(o, "occ_res", c->occ_res);
    if (c->occ_res > 0) {
        cJSON_AddNumberToObject(o, "occ_every", c->occ_every);
        cJSON_AddNumberToObject(o, "occ_decay", c->occ_decay);
        cJSON_AddNumberToObject(o, "occ_thickness", c->occ_thickness);
        cJSON_AddNumberToObject(o, "march_dt", c->march_dt);
        if (c->contract)
            cJSON_AddNumberToObject(o, "march_cand", c->march_cand);
        if (c->pos_enc != NC_POS_HASH) {
            cJSON_AddItemToObject(o, "box_min", cJSON_CreateFloatArray(c->box_min, 3));
            cJSON_AddNumberToObject(o, "box_size", c->box_size);
        }
    }
    if (rc->description[0])
        cJSON_AddStringToObject(o, "description", rc->description);
    char *s = cJSON_Print(o);
    cJSON_Delete(o);
    return s;
}

/* an array of 3 numbers within +-1e9 into out; 0 (out untouched) otherwise */
static int num3(const cJSON *a, float out[3])
{
    if (!cJSON_IsArray(a) || cJSON_GetArraySize(a) != 3)
        return 0;
    for (int i = 0; i < 3; i++) {
        const cJSON *e = cJSON_GetArrayItem(a, i);
        if (!cJSON_IsNumber(e) || !(fabs(e->valuedouble) <= 1e9))
            return 0;
    }
    for (int i = 0; i < 3; i++)
        out[i] = (float)cJSON_GetArrayItem(a, i)->valuedouble;
    return 1;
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
        if (strcmp(k, "far") == 0 && cJSON_IsString(it) && !strcmp(it->valuestring, "inf")) {
            c->far = INFINITY; /* unbounded scenes */
            continue;
        }
/* a number cast to int must fit one; a float field, a float; the seed, 2^53 */
#define INT(name, dst)                                                                          \
    if (strcmp(k, name) == 0 && !(fabs(v) <= 2e9)) {                                            \
        s = nc_set_error(NC_ERR_PARSE, "%s: \"%s\" is out of range (%g)", what, k, v);          \
        break;                                                                                  \
    }                                                                                           \
    NUM(name, dst)
#define NUM_LIMIT (strcmp(k, "seed") ? 1e30 : 9007199254740992.0)
#define NUM(name, dst)                                                                          \
    if (strcmp(k, name) == 0) {                                                                 \
        if (!isnum) {                                                                           \
            s = nc_set_error(NC_ERR_PARSE, "%s: \"%s\" must be a number", what, k);             \
            break;                                                                              \
        }                                                                                       \
        if (!(fabs(v) <= NUM_LIMIT) || (!strcmp(k, "seed") && v < 0)) {                         \
            s = nc_set_error(NC_ERR_PARSE, "%s: \"%s\" is out of range (%g)", what, k, v);      \
            break;                                                                              \
        }                                                                                       \
        dst;                                                                                    \
        continue;                                                                               \
    }
        INT("iters", rc->iters = (int)v)
        NUM("minutes", rc->minutes = v)
        NUM("lr0", rc->lr0 = (float)v)
        NUM("lr1", rc->lr1 = (float)v)
        INT("downscale", rc->downscale = (int)v)
        INT("holdout", rc->holdout = (int)v)
        INT("eval_every", rc->eval_every = (int)v)
        INT("ckpt_every", rc->ckpt_every = (int)v)
        INT("log_every", rc->log_every = (int)v)
        INT("n_rays", c->n_rays = (int)v)
        INT("chunk", c->chunk = (int)v)
        INT("n_coarse", c->n_coarse = (int)v)
        INT("n_fine", c->n_fine = (int)v)
        INT("pos_freqs", c->pos_freqs = (int)v)
        INT("dir_freqs", c->dir_freqs = (int)v)
        INT("depth", c->net.depth = (int)v)
        INT("width", c->net.width = (int)v)
        INT("skip", c->net.skip = (int)v)
        INT("view_dep", c->net.view_dep = (int)v)
        INT("view_width", c->net.view_width = (int)v)
        NUM("near", c->near = (float)v)
        NUM("far", c->far = (float)v)
        INT("random_bg", c->random_bg = (int)v)
        INT("deterministic", c->deterministic = (int)v)
        NUM("t_eps", c->t_eps = (float)v)
        INT("keep_dead", c->keep_dead = (int)v)
        INT("fwd_all", c->fwd_all = (int)v)
        NUM("seed", c->seed = (uint64_t)v)
        INT("precrop_iters", c->precrop_iters = (int)v)
        NUM("precrop_frac", c->precrop_frac = (float)v)
        INT("feat_dim", c->net.feat_dim = (int)v)
        INT("view_depth", c->net.view_depth = (int)v)
        NUM("last_delta", c->last_delta = (float)v)
        NUM("beta1", c->beta1 = (float)v)
        NUM("beta2", c->beta2 = (float)v)
        NUM("adam_eps", c->adam_eps = (float)v)
        INT("hash_levels", c->hash_levels = (int)v)
        INT("hash_feats", c->hash_feats = (int)v)
        INT("hash_log2_size", c->hash_log2_size = (int)v)
        INT("hash_base_res", c->hash_base_res = (int)v)
        INT("hash_max_res", c->hash_max_res = (int)v)
        NUM("hash_init", c->hash_init = (float)v)
        NUM("box_size", c->box_size = (float)v)
        INT("occ_res", c->occ_res = (int)v)
        NUM("ndc_near", c->ndc_near = (float)v)
        INT("lindisp", c->lindisp = (int)v)
        INT("occ_every", c->occ_every = (int)v)
        NUM("occ_decay", c->occ_decay = (float)v)
        NUM("occ_thickness", c->occ_thickness = (float)v)
        NUM("march_dt", c->march_dt = (float)v)
        INT("march_cand", c->march_cand = (int)v)
        INT("refine_cams", c->refine_cams = (int)v)
        INT("cam_start", c->cam_start = (int)v)
        NUM("cam_lr_scale", c->cam_lr_scale = (float)v)
        NUM("cam_l2", c->cam_l2 = (float)v)
        NUM("cam_focal_rate", c->cam_focal_rate = (float)v)
        NUM("cam_lr_half", c->cam_lr_half = (float)v)
        INT("cam_c2f", c->cam_c2f = (int)v)
        NUM("cam_c2f_from", c->cam_c2f_from = (float)v)
        INT("cam_gauge", c->cam_gauge = (int)v)
        NUM("cam_dolly", c->cam_dolly = (float)v)
#undef NUM
#undef INT
#undef NUM_LIMIT
        if (strcmp(k, "pos_enc") == 0 && cJSON_IsString(it) &&
            (!strcmp(it->valuestring, "hash") || !strcmp(it->valuestring, "freq"))) {
            c->pos_enc = !strcmp(it->valuestring, "hash") ? NC_POS_HASH : NC_ENC_FREQ;
            continue;
        }
        if (strcmp(k, "contract") == 0 && cJSON_IsString(it) &&
            (!strcmp(it->valuestring, "off") || !strcmp(it->valuestring, "ball") || !strcmp(it->valuestring, "cube"))) {
            c->contract = !strcmp(it->valuestring, "ball") ? 2 : !strcmp(it->valuestring, "cube") ? 1 : 0;
            continue;
        }
        if (strcmp(k, "scene_kind") == 0 && cJSON_IsString(it) && nc_scene_kind_from_name(it->valuestring) >= 0) {
            rc->scene_kind = (nc_scene_kind)nc_scene_kind_from_name(it->valuestring);
            continue;
        }
        if (strcmp(k, "nan_policy") == 0 && cJSON_IsString(it) &&
            (!strcmp(it->valuestring, "stop") || !strcmp(it->valuestring, "skip"))) {
            c->nan_skip = !strcmp(it->valuestring, "skip");
            continue;
        }
        if (strcmp(k, "dir_enc") == 0 && cJSON_IsString(it) &&
            (!strcmp(it->valuestring, "sh") || !strcmp(it->valuestring, "freq"))) {
            c->dir_enc = !strcmp(it->valuestring, "sh") ? NC_ENC_SH : NC_ENC_FREQ;
            continue;
        }
        if (strcmp(k, "box_min") == 0 && num3(it, c->box_min))
            continue;
        if (strcmp(k, "description") == 0 && cJSON_IsString(it)) {
            snprintf(rc->description, sizeof rc->description, "%s", it->valuestring);
            continue;
        }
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
        if (strcmp(k, "bg") == 0 && num3(it, c->bg))
            continue;
        s = nc_set_error(NC_ERR_PARSE, "%s: unknown or ill-typed field \"%s\"", what, k);
        break;
    }
    cJSON_Delete(o);
    return s;
}
