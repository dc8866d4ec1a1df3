/* OpenCL device layer; see cl_ctx.h. */
#include "cl_ctx.h"

#include <ctype.h>
#include <errno.h>
#include <pthread.h>
#include <fcntl.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cjson/cJSON.h>

#include "nerfcl/env.h"
#include "nerfcl/fnv.h"

#include "cl_sources.h"
#include "../core/quiet.h"

const char *nc_cl_errstr(cl_int e)
{
    switch (e) {
#define C(x) case x: return #x;
        C(CL_SUCCESS) C(CL_DEVICE_NOT_FOUND) C(CL_DEVICE_NOT_AVAILABLE)
        C(CL_COMPILER_NOT_AVAILABLE) C(CL_MEM_OBJECT_ALLOCATION_FAILURE) C(CL_OUT_OF_RESOURCES)
        C(CL_OUT_OF_HOST_MEMORY) C(CL_BUILD_PROGRAM_FAILURE) C(CL_INVALID_VALUE)
        C(CL_INVALID_DEVICE) C(CL_INVALID_CONTEXT) C(CL_INVALID_COMMAND_QUEUE)
        C(CL_INVALID_MEM_OBJECT) C(CL_INVALID_PROGRAM) C(CL_INVALID_PROGRAM_EXECUTABLE)
        C(CL_INVALID_KERNEL_NAME) C(CL_INVALID_KERNEL) C(CL_INVALID_ARG_INDEX)
        C(CL_INVALID_ARG_VALUE) C(CL_INVALID_ARG_SIZE) C(CL_INVALID_KERNEL_ARGS)
        C(CL_INVALID_WORK_DIMENSION) C(CL_INVALID_WORK_GROUP_SIZE) C(CL_INVALID_WORK_ITEM_SIZE)
        C(CL_INVALID_GLOBAL_OFFSET) C(CL_INVALID_BUFFER_SIZE) C(CL_INVALID_OPERATION)
        C(CL_INVALID_BUILD_OPTIONS) C(CL_INVALID_PLATFORM)
#undef C
    default: return "unknown OpenCL error";
    }
}

static int has_substr_ci(const char *hay, const char *needle)
{
    size_t n = strlen(needle);
    for (; *hay; hay++) {
        size_t i = 0;
        while (i < n && hay[i] && tolower((unsigned char)hay[i]) == tolower((unsigned char)needle[i]))
            i++;
        if (i == n)
            return 1;
    }
    return n == 0;
}

#define MAXP 16
#define MAXD 16

static cl_uint get_platforms(cl_platform_id *p)
{
    cl_uint np = 0;
    if (clGetPlatformIDs(MAXP, p, &np) != CL_SUCCESS)
        return 0;
    return np > MAXP ? MAXP : np;
}

static cl_uint get_devices(cl_platform_id p, cl_device_id *d)
{
    cl_uint nd = 0;
    if (clGetDeviceIDs(p, CL_DEVICE_TYPE_ALL, MAXD, d, &nd) != CL_SUCCESS)
        return 0;
    return nd > MAXD ? MAXD : nd;
}

int nc_cl_list_devices(FILE *f)
{
    cl_platform_id plats[MAXP];
    cl_uint np = get_platforms(plats);
    int count = 0;
    for (cl_uint i = 0; i < np; i++) {
        char pname[256] = "", pver[256] = "";
        clGetPlatformInfo(plats[i], CL_PLATFORM_NAME, sizeof pname, pname, NULL);
        clGetPlatformInfo(plats[i], CL_PLATFORM_VERSION, sizeof pver, pver, NULL);
        fprintf(f, "platform %u: %s (%s)\n", i, pname, pver);
        cl_device_id devs[MAXD];
        cl_uint nd = get_devices(plats[i], devs);
        for (cl_uint j = 0; j < nd; j++) {
            char dname[256] = "";
            cl_device_type t = 0;
            cl_uint cu = 0;
            cl_ulong mem = 0;
            clGetDeviceInfo(devs[j], CL_DEVICE_NAME, sizeof dname, dname, NULL);
            clGetDeviceInfo(devs[j], CL_DEVICE_TYPE, sizeof t, &t, NULL);
            clGetDeviceInfo(devs[j], CL_DEVICE_MAX_COMPUTE_UNITS, sizeof cu, &cu, NULL);
            clGetDeviceInfo(devs[j], CL_DEVICE_GLOBAL_MEM_SIZE, sizeof mem, &mem, NULL);
            fprintf(f, "  device %u:%u: %s [%s, %u compute units, %.1f GiB]\n", i, j, dname,
                    (t & CL_DEVICE_TYPE_GPU) ? "GPU" : (t & CL_DEVICE_TYPE_CPU) ? "CPU" : "other",
                    cu, (double)mem / (1024.0 * 1024.0 * 1024.0));
            count++;
        }
    }
    return count;
}

int nc_cl_device_specs(char (*specs)[16], int max)
{
    cl_platform_id plats[MAXP];
    cl_uint np = get_platforms(plats);
    int count = 0;
    for (cl_uint i = 0; i < np; i++) {
        cl_device_id devs[MAXD];
        cl_uint nd = get_devices(plats[i], devs);
        for (cl_uint j = 0; j < nd && count < max; j++)
            snprintf(specs[count++], 16, "%u:%u", i, j);
    }
    return count;
}

static nc_status select_device(const char *spec, cl_platform_id *op, cl_device_id *od)
{
    cl_platform_id plats[MAXP];
    cl_uint np = get_platforms(plats);
    if (np == 0)
        return nc_set_error(NC_ERR_NO_DEVICE,
                            "no OpenCL platform found (is an ICD such as pocl-opencl-icd installed?)");
    if (spec && *spec) {
        /* "P" or "P:D" */
        char *end = NULL;
        long pi = strtol(spec, &end, 10), di = 0;
        int numeric = end != spec && (*end == 0 || *end == ':');
        if (numeric && *end == ':') {
            const char *q = end + 1;
            di = strtol(q, &end, 10);
            numeric = end != q && *end == 0;
        }
        if (numeric) {
            if (pi < 0 || (cl_uint)pi >= np)
                return nc_set_error(NC_ERR_NO_DEVICE, "OpenCL device '%s': no platform %ld (%u found)",
                                    spec, pi, np);
            cl_device_id devs[MAXD];
            cl_uint nd = get_devices(plats[pi], devs);
            if (di < 0 || (cl_uint)di >= nd)
                return nc_set_error(NC_ERR_NO_DEVICE, "OpenCL device '%s': platform %ld has no device %ld",
                                    spec, pi, di);
            *op = plats[pi];
            *od = devs[di];
            return NC_OK;
        }
        for (cl_uint i = 0; i < np; i++) {
            char pname[256] = "";
            clGetPlatformInfo(plats[i], CL_PLATFORM_NAME, sizeof pname, pname, NULL);
            cl_device_id devs[MAXD];
            cl_uint nd = get_devices(plats[i], devs);
            for (cl_uint j = 0; j < nd; j++) {
                char dname[256] = "";
                clGetDeviceInfo(devs[j], CL_DEVICE_NAME, sizeof dname, dname, NULL);
                if (has_substr_ci(dname, spec) || has_substr_ci(pname, spec)) {
                    *op = plats[i];
                    *od = devs[j];
                    return NC_OK;
                }
            }
        }
        return nc_set_error(NC_ERR_NO_DEVICE, "no OpenCL device matches '%s' (see 'nerfcl devices')",
                            spec);
    }
    const cl_device_type order[2] = {CL_DEVICE_TYPE_GPU, CL_DEVICE_TYPE_CPU};
    for (int k = 0; k < 2; k++)
        for (cl_uint i = 0; i < np; i++) {
            cl_device_id d;
            cl_uint nd = 0;
            if (clGetDeviceIDs(plats[i], order[k], 1, &d, &nd) == CL_SUCCESS && nd > 0) {
                *op = plats[i];
                *od = d;
                return NC_OK;
            }
        }
    return nc_set_error(NC_ERR_NO_DEVICE, "no OpenCL GPU or CPU device found on %u platform(s)", np);
}

static void default_tunables(nc_cl_ctx *c)
{
    if (c->type & CL_DEVICE_TYPE_GPU) {
        c->tun.TM = 4;
        c->tun.VW = 8;
        c->tun.VN = 1;
        c->tun.wg1d = 64;
        c->tun.wg2d[0] = 16;
        c->tun.wg2d[1] = 4;
        c->tun.wg_fused = 0; /* 24 KB of private rows per work-item: GEMMs suit a GPU */
        c->tun.hash_run = 16; /* many work-items, atomics */
        c->tun.hash_fwd8 = 0; /* a work-item per point and level: the lanes are work-items */
        c->tun.adam16 = 0;
        c->tun.reduce32 = 0;
    } else {
        /* PoCL: work-items of a group become the vectorized loop.  The
         * register block follows the device's native float vector: 16
         * floats (AVX-512, 32 registers): TM 16 x one vector of 16 (bench/run
         * tune: best of 8..16 on Zen 5 with PoCL 3.1); 8 floats (AVX2, 16
         * registers, where a 16 x 16 block is 32 of them): TM 6 x two
         * vectors of 8, 12 registers (linear_fwd + linear_bwd on 65536 x
         * 256 -> 256, AMD EPYC Zen 3, PoCL 3.1, two sweeps: 227-234 ms
         * against 422-433 ms for 16 x 16, the best of 8 blocks tried) */
        cl_uint nat = 0;
        clGetDeviceInfo(c->device, CL_DEVICE_NATIVE_VECTOR_WIDTH_FLOAT, sizeof nat, &nat, NULL);
        c->tun.TM = nat >= 16 ? 16 : 6;
        c->tun.VW = nat >= 16 ? 16 : 8;
        c->tun.VN = nat >= 16 ? 1 : 2;
        c->tun.wg1d = 256; /* large: PoCL pays a fixed cost per work-group */
        c->tun.wg2d[0] = 16;
        c->tun.wg2d[1] = 1;
        c->tun.wg_fused = 1; /* measured on PoCL 3.1: 1 beats 4, 16 and 256 by 5-20% */
        c->tun.hash_run = 0;  /* a level per work-item, no atomics: hash_bwd_scatter 17.6 s against 30.0 s
                                 (runs of 16) over 300 fast steps at 100x100, PoCL 3.1, 2 cores */
        c->tun.hash_fwd8 = 1; /* PoCL runs a work-item as scalar code: 8 points in its vector lanes */
        c->tun.adam16 = 1;    /* likewise (bench_ops adam, 2.2 M parameters, AMD EPYC Zen 3, PoCL 3.1: median
                                 2.2 ms against 10-12 ms for a parameter a work-item) */
        c->tun.reduce32 = 1;  /* likewise (bench_ops linear_bwd 65536 x 256 -> 256, 64 chunks: 0.44-0.56 ms
                                 against 3.3-3.6 ms a sum, AMD EPYC Zen 3, PoCL 3.1) */
    }
}

void nc_cl_mkdirs(const char *path, int parent)
{
    char dir[1024];
    snprintf(dir, sizeof dir, "%s", path);
    char *slash = parent ? strrchr(dir, '/') : NULL;
    if (parent && (!slash || slash == dir))
        return;
    if (slash)
        *slash = 0;
    for (char *q = dir + 1; *q; q++)
        if (*q == '/') {
            *q = 0;
            mkdir(dir, 0755);
            *q = '/';
        }
    mkdir(dir, 0755);
}

/* Per-device tunables written by bench/run tune or on first use
 * (cl_tune.c): $NERFCL_TUNE_FILE, else ~/.cache/nerfcl/tune.json:
 * {"<device name>": {"TM": 16, "VW": 16, "VN": 1, "wg": [16, 1], "kchunk": 1024}}.
 * A missing file or device keeps the built-in defaults. */
static void tune_path(nc_cl_ctx *c, const nc_env *env)
{
    c->tune_path[0] = 0;
    if (env->tune_file)
        snprintf(c->tune_path, sizeof c->tune_path, "%s", env->tune_file);
    else if (env->home)
        snprintf(c->tune_path, sizeof c->tune_path, "%s/.cache/nerfcl/tune.json", env->home);
}

/* the tuning file parsed (NULL: none; *malformed when it is there but not JSON) */
static cJSON *read_tune_file(const char *path, int *malformed)
{
    *malformed = 0;
    FILE *fp = path[0] ? fopen(path, "rb") : NULL;
    if (!fp)
        return NULL;
    char buf[65536];
    size_t n = fread(buf, 1, sizeof buf - 1, fp);
    fclose(fp);
    buf[n] = 0;
    cJSON *root = cJSON_Parse(buf);
    *malformed = !cJSON_IsObject(root);
    if (*malformed) {
        cJSON_Delete(root);
        root = NULL;
    }
    return root;
}

static int load_tune_entry(nc_cl_ctx *c)
{
    int malformed;
    cJSON *root = read_tune_file(c->tune_path, &malformed);
    c->tune_malformed = malformed; /* said by nc_cl_tune_first_use */
    cJSON *d = root ? cJSON_GetObjectItemCaseSensitive(root, c->device_name) : NULL;
    int found = cJSON_IsObject(d);
    if (found) {
        cJSON *v;
        if (cJSON_IsNumber(v = cJSON_GetObjectItemCaseSensitive(d, "TM")))
            c->tun.TM = v->valueint;
        if (cJSON_IsNumber(v = cJSON_GetObjectItemCaseSensitive(d, "VW")))
            c->tun.VW = v->valueint;
        if (cJSON_IsNumber(v = cJSON_GetObjectItemCaseSensitive(d, "VN")))
            c->tun.VN = v->valueint;
        if (cJSON_IsNumber(v = cJSON_GetObjectItemCaseSensitive(d, "kchunk")))
            c->tun.kchunk = v->valueint;
        v = cJSON_GetObjectItemCaseSensitive(d, "wg");
        if (cJSON_IsArray(v) && cJSON_GetArraySize(v) == 2) {
            c->tun.wg2d[0] = (size_t)cJSON_GetArrayItem(v, 0)->valueint;
            c->tun.wg2d[1] = (size_t)cJSON_GetArrayItem(v, 1)->valueint;
        }
    }
    cJSON_Delete(root);
    return found;
}

/* the GEMM tunables brought into range (a hand-edited file, NERFCL_TUNE) */
static void clamp_tunables(nc_cl_tunables *t)
{
    if (t->VN != 1 && t->VN != 2)
        t->VN = 1;
    if (t->VW != 8 && t->VW != 16)
        t->VW = 16;
    if (t->TM < 1 || t->TM > 16)
        t->TM = 8;
    if (t->wg2d[0] < 1 || t->wg2d[1] < 1 || t->wg2d[0] > 1024 || t->wg2d[1] > 1024)
        t->wg2d[0] = 16, t->wg2d[1] = 1;
    if (t->kchunk < 1)
        t->kchunk = 1024;
}

int nc_cl_tune_reload(nc_cl_ctx *c)
{
    if (!load_tune_entry(c))
        return 0;
    clamp_tunables(&c->tun);
    c->tune_src = NC_TUNE_FILE;
    return 1;
}

nc_status nc_cl_tune_save(nc_cl_ctx *c, double ms, const char *by)
{
    if (!c->tune_path[0])
        return nc_set_error(NC_ERR_IO, "no tuning file: neither NERFCL_TUNE_FILE nor HOME is set");
    int malformed;
    cJSON *root = read_tune_file(c->tune_path, &malformed);
    if (malformed)
        return nc_set_error(NC_ERR_PARSE, "%s: malformed tuning file (left as it is)", c->tune_path);
    if (!root)
        root = cJSON_CreateObject();
    cJSON *d = cJSON_GetObjectItemCaseSensitive(root, c->device_name);
    if (!cJSON_IsObject(d)) {
        cJSON_DeleteItemFromObjectCaseSensitive(root, c->device_name);
        d = cJSON_AddObjectToObject(root, c->device_name);
    }
    const char *keys[] = {"TM", "VW", "VN", "wg", "fwd_bwd_ms", "by"};
    for (size_t i = 0; i < sizeof keys / sizeof *keys; i++)
        cJSON_DeleteItemFromObjectCaseSensitive(d, keys[i]);
    cJSON_AddNumberToObject(d, "TM", c->tun.TM);
    cJSON_AddNumberToObject(d, "VW", c->tun.VW);
    cJSON_AddNumberToObject(d, "VN", c->tun.VN);
    int wg[2] = {(int)c->tun.wg2d[0], (int)c->tun.wg2d[1]};
    cJSON_AddItemToObject(d, "wg", cJSON_CreateIntArray(wg, 2));
    cJSON_AddNumberToObject(d, "fwd_bwd_ms", round(ms * 10) / 10);
    cJSON_AddStringToObject(d, "by", by);
    char *txt = cJSON_Print(root);
    cJSON_Delete(root);
    if (!txt)
        return nc_set_error(NC_ERR_NOMEM, "out of host memory");
    char tmp[1100];
    nc_cl_mkdirs(c->tune_path, 1);
    snprintf(tmp, sizeof tmp, "%s.tmp.%ld", c->tune_path, (long)getpid());
    FILE *fp = fopen(tmp, "wb");
    int ok = fp && fputs(txt, fp) >= 0 && fputc('\n', fp) != EOF && fflush(fp) == 0 && fsync(fileno(fp)) == 0;
    ok = (fp && fclose(fp) == 0) && ok;
    free(txt);
    if (!ok || rename(tmp, c->tune_path) != 0) {
        int e = errno;
        unlink(tmp);
        return nc_set_error(NC_ERR_IO, "%s: cannot write the tuning file (%s)", c->tune_path, strerror(e));
    }
    return NC_OK;
}

void nc_cl_tune_describe(const nc_cl_ctx *c, char *buf, size_t n)
{
    const nc_cl_tunables *t = &c->tun;
    const char *src[] = {"built-in defaults", "tuning file", "NERFCL_TUNE", "tuned now, saved to",
                         "tuned now, not saved"};
    int named = c->tune_src == NC_TUNE_FILE || c->tune_src == NC_TUNE_NOW || c->tune_malformed;
    snprintf(buf, n, "GEMM block %d rows x %d vector%s of %d, work-group %zux%zu (%s%s%s%s)", t->TM, t->VN,
             t->VN > 1 ? "s" : "", t->VW, t->wg2d[0], t->wg2d[1], src[c->tune_src],
             c->tune_malformed ? "; malformed: " : named ? " " : "", named ? c->tune_path : "",
             c->tune_malformed ? " (left as it is)" : "");
}

void nc_cl_ctx_drop_programs(nc_cl_ctx *c)
{
    for (int i = 0; i < c->n_kernels; i++)
        clReleaseKernel(c->kernels[i].kernel);
    for (int i = 0; i < c->n_programs; i++)
        clReleaseProgram(c->programs[i].program);
    c->n_kernels = c->n_programs = 0;
}

static nc_status ctx_create(const char *spec, const char *extra_build, nc_cl_ctx **out);

/* PoCL's kernel cache is $POCL_CACHE_DIR, else $XDG_CACHE_HOME/pocl/kcache,
 * else ~/.cache/pocl/kcache; the lock file is nerfcl.lock in it (made if
 * missing).  -1 (no locking) on other platforms or where it cannot be made.
 * Each context opens its own descriptor: flock's lock belongs to the open
 * file description, so two contexts of one process (dist_threads' ranks)
 * exclude each other as two processes do. */
static int open_cache_lock(const nc_cl_ctx *c, const nc_env *env)
{
    if (!strstr(c->platform_name, "Portable Computing Language"))
        return -1;
    char dir[1024], path[1100];
    if (env->pocl_cache)
        snprintf(dir, sizeof dir, "%s", env->pocl_cache);
    else if (env->xdg_cache)
        snprintf(dir, sizeof dir, "%s/pocl/kcache", env->xdg_cache);
    else if (env->home)
        snprintf(dir, sizeof dir, "%s/.cache/pocl/kcache", env->home);
    else
        return -1;
    nc_cl_mkdirs(dir, 0);
    snprintf(path, sizeof path, "%s/nerfcl.lock", dir);
    return open(path, O_RDWR | O_CREAT | O_CLOEXEC, 0644);
}

static void cache_lock(nc_cl_ctx *c, int on)
{
    if (c->cache_lock >= 0)
        while (flock(c->cache_lock, on ? LOCK_EX : LOCK_UN) != 0 && errno == EINTR) {
        }
}

cl_int nc_cl_launch(nc_cl_ctx *c, cl_kernel k, cl_uint dims, const size_t *global, const size_t *local,
                    cl_event *ev)
{
    int slot = -1;
    uint32_t key = dims;
    if (c->cache_lock >= 0) {
        size_t g = 1;
        for (cl_uint d = 0; d < dims; d++) {
            key = key * 1000003u + (uint32_t)local[d];
            g *= global[d];
        }
        int lg = 0;
        while (g >>= 1)
            lg++;
        key = key * 64u + (uint32_t)lg;
        for (int i = 0; i < c->n_kernels && slot < 0; i++)
            if (c->kernels[i].kernel == k)
                slot = i;
        for (int j = 0; slot >= 0 && j < c->kernels[slot].n_launched; j++)
            if (c->kernels[slot].launched[j] == key)
                slot = -1;
    }
    if (slot < 0)
        return clEnqueueNDRangeKernel(c->queue, k, dims, NULL, global, local, 0, NULL, ev);
    cache_lock(c, 1);
    cl_int e = clEnqueueNDRangeKernel(c->queue, k, dims, NULL, global, local, 0, NULL, ev);
    if (e == CL_SUCCESS)
        e = clFinish(c->queue);
    cache_lock(c, 0);
    if (e == CL_SUCCESS && c->kernels[slot].n_launched < NC_CL_MAX_SHAPES)
        c->kernels[slot].launched[c->kernels[slot].n_launched++] = key;
    return e;
}

/* contexts are made one at a time: an ICD's first platform query is not
 * safe to race (PoCL 3.1 answered one of two threads with no devices) */
nc_status nc_cl_ctx_create(const char *spec, const char *extra_build, nc_cl_ctx **out)
{
    static pthread_mutex_t mu = PTHREAD_MUTEX_INITIALIZER;
    pthread_mutex_lock(&mu);
    nc_status s = ctx_create(spec, extra_build, out);
    pthread_mutex_unlock(&mu);
    return s;
}

static nc_status ctx_create(const char *spec, const char *extra_build, nc_cl_ctx **out)
{
    nc_env env = nc_env_read();
    if (!spec || !*spec)
        spec = env.device;
    nc_cl_ctx *c = calloc(1, sizeof *c);
    if (!c)
        return nc_set_error(NC_ERR_NOMEM, "out of host memory");
    nc_status s = select_device(spec, &c->platform, &c->device);
    if (s != NC_OK) {
        free(c);
        return s;
    }
    clGetDeviceInfo(c->device, CL_DEVICE_NAME, sizeof c->device_name, c->device_name, NULL);
    clGetPlatformInfo(c->platform, CL_PLATFORM_NAME, sizeof c->platform_name, c->platform_name, NULL);
    clGetDeviceInfo(c->device, CL_DEVICE_TYPE, sizeof c->type, &c->type, NULL);
    cl_int err;
    cl_context_properties props[] = {CL_CONTEXT_PLATFORM, (cl_context_properties)c->platform, 0};
    c->context = clCreateContext(props, 1, &c->device, NULL, NULL, &err);
    if (err != CL_SUCCESS) {
        free(c);
        return nc_set_error(NC_ERR_CL, "clCreateContext on '%s': %s", c->device_name, nc_cl_errstr(err));
    }
    c->profile = env.profile;
    c->queue = clCreateCommandQueue(c->context, c->device, c->profile ? CL_QUEUE_PROFILING_ENABLE : 0, &err);
    if (err != CL_SUCCESS) {
        clReleaseContext(c->context);
        free(c);
        return nc_set_error(NC_ERR_CL, "clCreateCommandQueue on '%s': %s", c->device_name,
                            nc_cl_errstr(err));
    }
    c->tun.kchunk = 1024;
    default_tunables(c);
    tune_path(c, &env);
    c->tune_src = load_tune_entry(c) ? NC_TUNE_FILE : NC_TUNE_BUILTIN;
    if (env.kchunk)
        c->tun.kchunk = env.kchunk > 0 ? env.kchunk : 1024;
    if (env.hash_run) /* 1 .. 256: the hash backward's run; -1: a level per work-item (bench, tests) */
        c->tun.hash_run = env.hash_run < 0 ? 0 : env.hash_run;
    if (env.hash_fwd8 >= 0)
        c->tun.hash_fwd8 = env.hash_fwd8;
    if (env.adam16 >= 0)
        c->tun.adam16 = env.adam16;
    if (env.reduce32 >= 0)
        c->tun.reduce32 = env.reduce32;
    if (c->tun.hash_run < 0 || c->tun.hash_run > 256)
        c->tun.hash_run = 16;
    const char *e = env.tune;
    if (e) { /* "TM,VW[,WG0,WG1[,VN]]": override the GEMM tunables (bench/tuning, tests) */
        sscanf(e, "%d,%d,%zu,%zu,%d", &c->tun.TM, &c->tun.VW, &c->tun.wg2d[0], &c->tun.wg2d[1], &c->tun.VN);
        c->tune_src = NC_TUNE_ENV;
    }
    clamp_tunables(&c->tun);
    snprintf(c->extra_build, sizeof c->extra_build, "%s", extra_build ? extra_build : "");
    c->cache_lock = open_cache_lock(c, &env);
    *out = c;
    return NC_OK;
}

void nc_cl_ctx_destroy(nc_cl_ctx *c)
{
    if (!c)
        return;
    if (c->profile)
        for (int i = 0; i < c->n_kernels; i++)
            if (c->kernels[i].calls)
                fprintf(stderr, "profile: %-20s %8ld calls %12.3f ms\n", c->kernels[i].name,
                        c->kernels[i].calls, c->kernels[i].seconds * 1e3);
    for (int i = 0; i < c->n_kernels; i++)
        clReleaseKernel(c->kernels[i].kernel);
    for (int i = 0; i < c->n_programs; i++)
        clReleaseProgram(c->programs[i].program);
    clReleaseCommandQueue(c->queue);
    clReleaseContext(c->context);
    if (c->cache_lock >= 0)
        close(c->cache_lock);
    free(c);
}

/* Source text of kernels/<name>.cl: embedded, or from $NERFCL_KERNEL_DIR. */
static char *load_source(const char *name)
{
    const char *dir = nc_env_read().kernel_dir;
    if (dir && *dir) {
        char path[1024];
        snprintf(path, sizeof path, "%s/%s.cl", dir, name);
        FILE *f = fopen(path, "rb");
        if (!f) {
            nc_set_error(NC_ERR_IO, "%s: cannot open kernel source (NERFCL_KERNEL_DIR)", path);
            return NULL;
        }
        fseek(f, 0, SEEK_END);
        long n = ftell(f);
        fseek(f, 0, SEEK_SET);
        char *txt = malloc((size_t)n + 1);
        if (!txt || fread(txt, 1, (size_t)n, f) != (size_t)n) {
            fclose(f);
            free(txt);
            nc_set_error(NC_ERR_IO, "%s: cannot read kernel source", path);
            return NULL;
        }
        fclose(f);
        txt[n] = 0;
        return txt;
    }
    for (const nc_cl_source *s = nc_cl_sources; s->name; s++)
        if (strcmp(s->name, name) == 0)
            return strdup(s->text);
    nc_set_error(NC_ERR_INVALID, "no embedded kernel source '%s.cl'", name);
    return NULL;
}

uint64_t nc_cl_ctx_build_id(nc_cl_ctx *c)
{
    uint64_t h = NC_FNV_INIT;
    h = nc_fnv1a(h, c->platform_name, strlen(c->platform_name) + 1);
    h = nc_fnv1a(h, c->device_name, strlen(c->device_name) + 1);
    h = nc_fnv1a(h, c->extra_build, strlen(c->extra_build) + 1);
    const nc_cl_tunables *t = &c->tun;
    /* not the GEMM's block (TM, VW, VN) or work-group: every output is the
     * same chain of fmas over k in order whatever the block (kernels/linear.cl),
     * so they do not change a bit (test_determinism checks) and ranks tuned
     * apart still agree; the weight gradient's chunk does (its partial sums) */
    long v[] = {(long)t->wg1d, (long)t->wg_fused, t->kchunk, t->hash_run, t->hash_fwd8, t->adam16, t->reduce32};
    h = nc_fnv1a(h, v, sizeof v);
    for (const nc_cl_source *s = nc_cl_sources; s->name; s++) {
        char *txt = load_source(s->name);
        if (!txt)
            return 0;
        h = nc_fnv1a(h, txt, strlen(txt) + 1);
        free(txt);
    }
    return h;
}

static nc_status get_program(nc_cl_ctx *c, const char *file, cl_program *out)
{
    char opts[512];
    snprintf(opts, sizeof opts, "-cl-std=CL1.2 -cl-kernel-arg-info -DNC_TM=%d -DNC_VW=%d -DNC_VN=%d %s", c->tun.TM, c->tun.VW,
             c->tun.VN, c->extra_build);
    for (int i = 0; i < c->n_programs; i++)
        if (strcmp(c->programs[i].file, file) == 0 && strcmp(c->programs[i].options, opts) == 0) {
            *out = c->programs[i].program;
            return NC_OK;
        }
    if (c->n_programs >= NC_CL_MAX_PROGRAMS)
        return nc_set_error(NC_ERR_INVALID, "program cache full");
    char *common = load_source("common"), *body = common ? load_source(file) : NULL;
    if (!body) {
        free(common);
        return NC_ERR_IO;
    }
    const char *srcs[2] = {common, body};
    cl_int err;
    cl_program p = clCreateProgramWithSource(c->context, 2, srcs, NULL, &err);
    free(common);
    free(body);
    if (err != CL_SUCCESS)
        return nc_set_error(NC_ERR_CL, "clCreateProgramWithSource(%s.cl): %s", file, nc_cl_errstr(err));
    /* the compiler's diagnostics come back in the build log (and into our one
     * error line); some drivers also print them, so stderr is quiet meanwhile */
    nc_quiet_stderr_begin();
    cache_lock(c, 1);
    err = clBuildProgram(p, 1, &c->device, opts, NULL, NULL);
    cache_lock(c, 0);
    nc_quiet_stderr_end();
    if (err != CL_SUCCESS) {
        char log[4096] = "";
        clGetProgramBuildInfo(p, c->device, CL_PROGRAM_BUILD_LOG, sizeof log - 1, log, NULL);
        for (char *q = log; *q; q++)
            if (*q == '\n')
                *q = ' ';
        clReleaseProgram(p);
        return nc_set_error(NC_ERR_BUILD, "kernels/%s.cl failed to build on '%s' (%s): %s", file,
                            c->device_name, opts, log);
    }
    snprintf(c->programs[c->n_programs].file, sizeof c->programs[0].file, "%s", file);
    snprintf(c->programs[c->n_programs].options, sizeof c->programs[0].options, "%s", opts);
    c->programs[c->n_programs++].program = p;
    *out = p;
    return NC_OK;
}

nc_status nc_cl_kernel(nc_cl_ctx *c, const char *file, const char *name, cl_kernel *out)
{
    cl_program p;
    NC_CHECK(get_program(c, file, &p));
    for (int i = 0; i < c->n_kernels; i++)
        if (c->kernels[i].program == p && strcmp(c->kernels[i].name, name) == 0) {
            *out = c->kernels[i].kernel;
            return NC_OK;
        }
    if (c->n_kernels >= NC_CL_MAX_KERNELS)
        return nc_set_error(NC_ERR_INVALID, "kernel cache full");
    cl_int err;
    cache_lock(c, 1);
    cl_kernel k = clCreateKernel(p, name, &err);
    cache_lock(c, 0);
    if (err != CL_SUCCESS)
        return nc_set_error(NC_ERR_CL, "clCreateKernel(%s in %s.cl): %s", name, file, nc_cl_errstr(err));
    c->kernels[c->n_kernels].n_launched = 0;
    c->kernels[c->n_kernels].program = p;
    snprintf(c->kernels[c->n_kernels].name, sizeof c->kernels[0].name, "%s", name);
    c->kernels[c->n_kernels++].kernel = k;
    *out = k;
    return NC_OK;
}

static const char *arg_letter_type(char f)
{
    switch (f) {
    case 'i': return "int";
    case 'u': return "uint";
    case 'f': return "float";
    case 'k': return "uint2";
    case 'R': return "int16";
    case 'b': return "a global pointer";
    default: return "an unknown format letter";
    }
}

nc_status nc_cl_check_args(nc_cl_ctx *c, cl_kernel k, const char *name, const char *fmt)
{
    int slot = -1;
    for (int i = 0; i < c->n_kernels; i++)
        if (c->kernels[i].kernel == k)
            slot = i;
    if (slot >= 0 && strcmp(c->kernels[slot].checked, fmt) == 0)
        return NC_OK;
    cl_uint n = 0;
    if (clGetKernelInfo(k, CL_KERNEL_NUM_ARGS, sizeof n, &n, NULL) != CL_SUCCESS)
        return NC_OK;
    if (strlen(fmt) != n)
        return nc_set_error(NC_ERR_CL, "kernel %s takes %u arguments; its launcher passes %zu (\"%s\")", name, n,
                            strlen(fmt), fmt);
    for (cl_uint i = 0; i < n; i++) {
        char type[64] = "";
        cl_kernel_arg_address_qualifier aq = 0;
        cl_int e = clGetKernelArgInfo(k, i, CL_KERNEL_ARG_TYPE_NAME, sizeof type - 1, type, NULL);
        if (e == CL_KERNEL_ARG_INFO_NOT_AVAILABLE)
            return NC_OK;
        if (e != CL_SUCCESS ||
            clGetKernelArgInfo(k, i, CL_KERNEL_ARG_ADDRESS_QUALIFIER, sizeof aq, &aq, NULL) != CL_SUCCESS)
            return nc_set_error(NC_ERR_CL, "kernel %s: clGetKernelArgInfo(arg %u) failed", name, i);
        size_t len = strlen(type);
        while (len && type[len - 1] == ' ')
            type[--len] = 0;
        int pointer = len && type[len - 1] == '*';
        int ok;
        if (fmt[i] == 'b')
            ok = pointer && (aq == CL_KERNEL_ARG_ADDRESS_GLOBAL || aq == CL_KERNEL_ARG_ADDRESS_CONSTANT);
        else if (fmt[i] == 'u')
            ok = !pointer && (!strcmp(type, "uint") || !strcmp(type, "unsigned int"));
        else
            ok = !pointer && !strcmp(type, arg_letter_type(fmt[i]));
        if (!ok)
            return nc_set_error(NC_ERR_CL, "kernel %s: argument %u is declared '%s'; its launcher passes %s ('%c' in \"%s\")",
                                name, i, type, arg_letter_type(fmt[i]), fmt[i], fmt);
    }
    if (slot >= 0 && strlen(fmt) < sizeof c->kernels[0].checked)
        snprintf(c->kernels[slot].checked, sizeof c->kernels[0].checked, "%s", fmt);
    return NC_OK;
}
