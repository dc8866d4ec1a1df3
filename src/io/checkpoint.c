/* safetensors checkpoints; see include/nerfcl/checkpoint.h. */
#include "nerfcl/checkpoint.h"

#include <cjson/cJSON.h>

#include "nerfcl/env.h"
#include <errno.h>
#include <fcntl.h>
#include <libgen.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#define NC_CKPT_VERSION "nerfcl-ckpt-1"

static nc_status write_all(int fd, const void *p, size_t n, const char *path)
{
    const char *c = p;
    while (n) {
        ssize_t w = write(fd, c, n);
        if (w <= 0)
            return nc_set_error(NC_ERR_IO, "%s: write failed (%s)", path, w < 0 ? strerror(errno) : "no space left");
        c += w;
        n -= (size_t)w;
    }
    return NC_OK;
}

/* the temp file written (status s so far): fsync, close, rename over path,
 * fsync of the directory; on any failure the temp file goes and path stays */
static nc_status commit_tmp(int fd, const char *tmp, const char *path, nc_status s)
{
    if (s == NC_OK && fsync(fd) != 0)
        s = nc_set_error(NC_ERR_IO, "%s: fsync failed", tmp);
    if (close(fd) != 0 && s == NC_OK)
        s = nc_set_error(NC_ERR_IO, "%s: close failed", tmp);
    if (s != NC_OK) {
        unlink(tmp);
        return s;
    }
    if (rename(tmp, path) != 0) {
        unlink(tmp);
        return nc_set_error(NC_ERR_IO, "%s: cannot rename the finished file into place", path);
    }
    char dirbuf[4096];
    snprintf(dirbuf, sizeof dirbuf, "%s", path);
    int dfd = open(dirname(dirbuf), O_RDONLY);
    if (dfd >= 0) {
        fsync(dfd);
        close(dfd);
    }
    return NC_OK;
}

nc_status nc_ckpt_write(const char *path, const nc_ckpt *c)
{
    cJSON *h = cJSON_CreateObject(), *meta = cJSON_CreateObject();
    char step[32];
    snprintf(step, sizeof step, "%ld", c->step);
    cJSON_AddStringToObject(meta, "format", NC_CKPT_VERSION);
    cJSON_AddStringToObject(meta, "step", step);
    cJSON_AddStringToObject(meta, "config", c->config_json ? c->config_json : "{}");
    cJSON_AddItemToObject(h, "__metadata__", meta);
    size_t off = 0;
    for (int i = 0; i < c->n; i++) {
        cJSON *t = cJSON_CreateObject();
        cJSON_AddStringToObject(t, "dtype", "F32");
        cJSON *shape = cJSON_CreateArray();
        cJSON_AddItemToArray(shape, cJSON_CreateNumber((double)c->t[i].count));
        cJSON_AddItemToObject(t, "shape", shape);
        cJSON *o = cJSON_CreateArray();
        cJSON_AddItemToArray(o, cJSON_CreateNumber((double)off));
        off += c->t[i].count * 4;
        cJSON_AddItemToArray(o, cJSON_CreateNumber((double)off));
        cJSON_AddItemToObject(t, "data_offsets", o);
        cJSON_AddItemToObject(h, c->t[i].name, t);
    }
    char *hs = cJSON_PrintUnformatted(h);
    cJSON_Delete(h);
    size_t hl = strlen(hs), pad = (8 - hl % 8) % 8;
    char tmp[4096];
    snprintf(tmp, sizeof tmp, "%s.tmp", path);
    int fd = open(tmp, O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd < 0) {
        free(hs);
        return nc_set_error(NC_ERR_IO, "%s: cannot create", tmp);
    }
    uint64_t n = hl + pad;
    unsigned char len[8];
    for (int i = 0; i < 8; i++)
        len[i] = (unsigned char)(n >> (8 * i));
    nc_status s = write_all(fd, len, 8, tmp);
    if (s == NC_OK)
        s = write_all(fd, hs, hl, tmp);
    if (s == NC_OK)
        s = write_all(fd, "        ", pad, tmp);
    int pause = nc_env_read().debug_ckpt_pause_ms; /* testing: kills mid-write */
    for (int i = 0; s == NC_OK && i < c->n; i++) {
        s = write_all(fd, c->t[i].data, c->t[i].count * 4, tmp);
        if (i == 0 && pause > 0) {
            fprintf(stderr, "checkpoint: paused mid-write of %s\n", tmp);
            struct timespec ts = {pause / 1000, (long)(pause % 1000) * 1000000L};
            nanosleep(&ts, NULL);
        }
    }
    free(hs);
    return commit_tmp(fd, tmp, path, s);
}

nc_status nc_write_atomic(const char *path, const void *data, size_t len)
{
    char tmp[4096];
    snprintf(tmp, sizeof tmp, "%s.tmp", path);
    int fd = open(tmp, O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd < 0)
        return nc_set_error(NC_ERR_IO, "%s: cannot create (%s)", tmp, strerror(errno));
    return commit_tmp(fd, tmp, path, write_all(fd, data, len, tmp));
}

void nc_ckpt_free(nc_ckpt *c)
{
    for (int i = 0; i < c->n; i++)
        free(c->t[i].data);
    free(c->config_json);
    memset(c, 0, sizeof *c);
}

const nc_ckpt_tensor *nc_ckpt_find(const nc_ckpt *c, const char *name)
{
    for (int i = 0; i < c->n; i++)
        if (strcmp(c->t[i].name, name) == 0)
            return &c->t[i];
    return NULL;
}

nc_status nc_ckpt_read(const char *path, nc_ckpt *c)
{
    memset(c, 0, sizeof *c);
    FILE *f = fopen(path, "rb");
    if (!f)
        return nc_set_error(NC_ERR_IO, "%s: cannot open checkpoint", path);
    fseek(f, 0, SEEK_END);
    long fsize = ftell(f);
    fseek(f, 0, SEEK_SET);
    unsigned char len[8];
    nc_status s = NC_OK;
    char *hs = NULL;
    cJSON *h = NULL;
    if (fsize < 8 || fread(len, 1, 8, f) != 8) {
        s = nc_set_error(NC_ERR_PARSE, "%s: truncated checkpoint (no header)", path);
        goto done;
    }
    uint64_t hl = 0;
    for (int i = 0; i < 8; i++)
        hl |= (uint64_t)len[i] << (8 * i);
    if (hl > (uint64_t)fsize - 8 || hl > (16u << 20)) {
        s = nc_set_error(NC_ERR_PARSE, "%s: header length %llu exceeds the file", path, (unsigned long long)hl);
        goto done;
    }
    hs = malloc(hl + 1);
    if (fread(hs, 1, hl, f) != hl) {
        s = nc_set_error(NC_ERR_PARSE, "%s: truncated header", path);
        goto done;
    }
    hs[hl] = 0;
    h = cJSON_Parse(hs);
    if (!h) {
        s = nc_set_error(NC_ERR_PARSE, "%s: malformed header JSON", path);
        goto done;
    }
    cJSON *meta = cJSON_GetObjectItemCaseSensitive(h, "__metadata__");
    cJSON *fmt = cJSON_GetObjectItemCaseSensitive(meta, "format");
    if (!cJSON_IsString(fmt) || strcmp(fmt->valuestring, NC_CKPT_VERSION) != 0) {
        s = nc_set_error(NC_ERR_PARSE, "%s: not a %s checkpoint", path, NC_CKPT_VERSION);
        goto done;
    }
    cJSON *st = cJSON_GetObjectItemCaseSensitive(meta, "step");
    cJSON *cf = cJSON_GetObjectItemCaseSensitive(meta, "config");
    c->step = cJSON_IsString(st) ? atol(st->valuestring) : 0;
    c->config_json = strdup(cJSON_IsString(cf) ? cf->valuestring : "{}");
    size_t data0 = 8 + (size_t)hl, avail = (size_t)fsize - data0;
    cJSON *it;
    cJSON_ArrayForEach(it, h)
    {
        if (strcmp(it->string, "__metadata__") == 0)
            continue;
        if (c->n >= NC_CKPT_MAX_TENSORS) {
            s = nc_set_error(NC_ERR_PARSE, "%s: too many tensors", path);
            goto done;
        }
        cJSON *dt = cJSON_GetObjectItemCaseSensitive(it, "dtype");
        cJSON *of = cJSON_GetObjectItemCaseSensitive(it, "data_offsets");
        if (!cJSON_IsString(dt) || strcmp(dt->valuestring, "F32") || !cJSON_IsArray(of) || cJSON_GetArraySize(of) != 2) {
            s = nc_set_error(NC_ERR_PARSE, "%s: tensor '%s' is not F32 with data_offsets", path, it->string);
            goto done;
        }
        double b = cJSON_GetArrayItem(of, 0)->valuedouble, e = cJSON_GetArrayItem(of, 1)->valuedouble;
        if (!(b >= 0 && e >= b && e <= (double)avail) || ((size_t)(e - b)) % 4) {
            s = nc_set_error(NC_ERR_PARSE, "%s: tensor '%s' lies outside the file", path, it->string);
            goto done;
        }
        nc_ckpt_tensor *t = &c->t[c->n++];
        snprintf(t->name, sizeof t->name, "%s", it->string);
        t->count = (size_t)(e - b) / 4;
        t->data = malloc(t->count * 4 + 4);
        fseek(f, (long)(data0 + (size_t)b), SEEK_SET);
        if (fread(t->data, 4, t->count, f) != t->count) {
            s = nc_set_error(NC_ERR_PARSE, "%s: truncated tensor '%s'", path, it->string);
            goto done;
        }
    }
done:
    cJSON_Delete(h);
    free(hs);
    fclose(f);
    if (s != NC_OK)
        nc_ckpt_free(c);
    return s;
}
