/* PLY meshes and point clouds (include/nerfcl/mesh.h): a reader for ASCII
 * and binary little-endian files that checks every count and index against
 * the file, and a binary writer. */
#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "nerfcl/checkpoint.h"
#include "nerfcl/mesh.h"

#define PLY_MAX_ELEMS 16
#define PLY_MAX_PROPS 32
#define PLY_MAX_COUNT (1 << 27) /* vertices or faces: 128 M */

typedef enum { T_NONE, T_I8, T_U8, T_I16, T_U16, T_I32, T_U32, T_F32, T_F64 } ply_type;

typedef struct {
    char name[64];
    ply_type type, count_type; /* count_type != T_NONE: a list */
} ply_prop;

typedef struct {
    char name[64];
    long count;
    int n_props;
    ply_prop props[PLY_MAX_PROPS];
} ply_elem;

static const struct {
    const char *name;
    ply_type t;
} TYPES[] = {{"char", T_I8},    {"int8", T_I8},     {"uchar", T_U8},    {"uint8", T_U8},    {"short", T_I16},
             {"int16", T_I16},  {"ushort", T_U16},  {"uint16", T_U16},  {"int", T_I32},     {"int32", T_I32},
             {"uint", T_U32},   {"uint32", T_U32},  {"float", T_F32},   {"float32", T_F32}, {"double", T_F64},
             {"float64", T_F64}};

static ply_type type_of(const char *s)
{
    for (size_t i = 0; i < sizeof TYPES / sizeof TYPES[0]; i++)
        if (!strcmp(s, TYPES[i].name))
            return TYPES[i].t;
    return T_NONE;
}
static int type_size(ply_type t)
{
    static const int sz[] = {0, 1, 1, 2, 2, 4, 4, 4, 8};
    return sz[t];
}

typedef struct {
    const unsigned char *p, *end;
    int ascii;
    const char *what;
} ply_in;

/* one value of type t */
static nc_status read_value(ply_in *in, ply_type t, double *v)
{
    if (in->ascii) {
        while (in->p < in->end && isspace(*in->p))
            in->p++;
        char buf[64];
        int k = 0;
        while (in->p < in->end && !isspace(*in->p) && k < 63)
            buf[k++] = (char)*in->p++;
        buf[k] = 0;
        char *e;
        errno = 0;
        *v = k ? strtod(buf, &e) : 0;
        if (!k || *e || errno)
            return nc_set_error(NC_ERR_PARSE, "%s: %s where a number was expected", in->what,
                                k ? "a malformed value" : "the file ends");
        return NC_OK;
    }
    int sz = type_size(t);
    if (in->end - in->p < sz)
        return nc_set_error(NC_ERR_PARSE, "%s: truncated (the data ends before the header's counts)", in->what);
    const unsigned char *b = in->p;
    in->p += sz;
    uint64_t u = 0;
    for (int i = sz - 1; i >= 0; i--)
        u = u << 8 | b[i];
    switch (t) {
    case T_I8: *v = (int8_t)u; break;
    case T_U8: *v = (uint8_t)u; break;
    case T_I16: *v = (int16_t)u; break;
    case T_U16: *v = (uint16_t)u; break;
    case T_I32: *v = (int32_t)u; break;
    case T_U32: *v = (uint32_t)u; break;
    case T_F32: {
        uint32_t w = (uint32_t)u;
        float f;
        memcpy(&f, &w, 4);
        *v = f;
        break;
    }
    default: {
        double d;
        memcpy(&d, &u, 8);
        *v = d;
    }
    }
    return NC_OK;
}

void nc_mesh_free(nc_mesh *m)
{
    free(m->xyz);
    free(m->normal);
    free(m->rgb);
    free(m->tris);
    memset(m, 0, sizeof *m);
}

/* the header's next line (without its end), or NULL past the data */
static const char *header_line(ply_in *in, char *buf, size_t cap)
{
    size_t k = 0;
    if (in->p >= in->end)
        return NULL;
    while (in->p < in->end && *in->p != '\n') {
        if (k + 1 < cap)
            buf[k++] = (char)*in->p;
        in->p++;
    }
    if (in->p < in->end)
        in->p++;
    if (k && buf[k - 1] == '\r')
        k--;
    buf[k] = 0;
    return buf;
}

static nc_status parse_header(ply_in *in, ply_elem *el, int *n_el)
{
    char line[512];
    const char *l = header_line(in, line, sizeof line);
    if (!l || strcmp(l, "ply"))
        return nc_set_error(NC_ERR_PARSE, "%s: not a PLY file (no 'ply' line first)", in->what);
    *n_el = 0;
    int have_format = 0;
    for (;;) {
        if (!(l = header_line(in, line, sizeof line)))
            return nc_set_error(NC_ERR_PARSE, "%s: the header has no end_header", in->what);
        char w0[64] = "", w1[64] = "", w2[64] = "", w3[64] = "", w4[64] = "";
        int nw = sscanf(l, "%63s %63s %63s %63s %63s", w0, w1, w2, w3, w4);
        if (nw <= 0 || !strcmp(w0, "comment") || !strcmp(w0, "obj_info"))
            continue;
        if (!strcmp(w0, "end_header"))
            break;
        if (!strcmp(w0, "format")) {
            if (!strcmp(w1, "ascii"))
                in->ascii = 1;
            else if (strcmp(w1, "binary_little_endian"))
                return nc_set_error(NC_ERR_PARSE, "%s: format '%s' is not supported (ascii or binary_little_endian)",
                                    in->what, w1);
            have_format = 1;
        } else if (!strcmp(w0, "element")) {
            char *e;
            long c = nw == 3 ? strtol(w2, &e, 10) : -1;
            if (nw != 3 || *e || c < 0 || c > PLY_MAX_COUNT)
                return nc_set_error(NC_ERR_PARSE, "%s: element line '%s' needs a name and a count 0..%d", in->what,
                                    l, PLY_MAX_COUNT);
            if (*n_el == PLY_MAX_ELEMS)
                return nc_set_error(NC_ERR_PARSE, "%s: more than %d elements", in->what, PLY_MAX_ELEMS);
            ply_elem *x = &el[(*n_el)++];
            memset(x, 0, sizeof *x);
            snprintf(x->name, sizeof x->name, "%s", w1);
            x->count = c;
        } else if (!strcmp(w0, "property")) {
            if (!*n_el)
                return nc_set_error(NC_ERR_PARSE, "%s: a property before any element", in->what);
            ply_elem *x = &el[*n_el - 1];
            if (x->n_props == PLY_MAX_PROPS)
                return nc_set_error(NC_ERR_PARSE, "%s: element %s has more than %d properties", in->what, x->name,
                                    PLY_MAX_PROPS);
            ply_prop *p = &x->props[x->n_props++];
            if (!strcmp(w1, "list")) {
                p->count_type = type_of(w2);
                p->type = type_of(w3);
                snprintf(p->name, sizeof p->name, "%s", w4);
                if (nw != 5 || p->count_type == T_NONE || p->type == T_NONE || p->count_type == T_F32 ||
                    p->count_type == T_F64)
                    return nc_set_error(NC_ERR_PARSE, "%s: property line '%s' is not a valid list", in->what, l);
            } else {
                p->type = type_of(w1);
                snprintf(p->name, sizeof p->name, "%s", w2);
                if (nw != 3 || p->type == T_NONE)
                    return nc_set_error(NC_ERR_PARSE, "%s: property line '%s' has an unknown type", in->what, l);
            }
        } else
            return nc_set_error(NC_ERR_PARSE, "%s: unknown header line '%s'", in->what, l);
    }
    if (!have_format)
        return nc_set_error(NC_ERR_PARSE, "%s: the header has no format line", in->what);
    return NC_OK;
}

nc_status nc_ply_parse(const unsigned char *data, size_t len, const char *what, nc_mesh *m)
{
    memset(m, 0, sizeof *m);
    ply_in in = {data, data + len, 0, what};
    ply_elem el[PLY_MAX_ELEMS];
    int n_el = 0;
    NC_CHECK(parse_header(&in, el, &n_el));
    nc_status s = NC_OK;
    size_t cap_tris = 0;
    int have_vertex = 0;
    for (int e = 0; e < n_el && s == NC_OK; e++) {
        ply_elem *x = &el[e];
        int is_v = !strcmp(x->name, "vertex"), is_f = !strcmp(x->name, "face");
        int ix[3] = {-1, -1, -1}, ic[3] = {-1, -1, -1}, iface = -1;
        if (is_v) {
            if (have_vertex) {
                s = nc_set_error(NC_ERR_PARSE, "%s: two vertex elements", what);
                break;
            }
            have_vertex = 1;
            static const char *xyz[3] = {"x", "y", "z"}, *rgb[3] = {"red", "green", "blue"};
            for (int p = 0; p < x->n_props; p++)
                for (int k = 0; k < 3; k++) {
                    if (!strcmp(x->props[p].name, xyz[k]) && x->props[p].count_type == T_NONE)
                        ix[k] = p;
                    if (!strcmp(x->props[p].name, rgb[k]) && x->props[p].count_type == T_NONE)
                        ic[k] = p;
                }
            if (ix[0] < 0 || ix[1] < 0 || ix[2] < 0) {
                s = nc_set_error(NC_ERR_PARSE, "%s: the vertex element has no x, y and z", what);
                break;
            }
            if (!in.ascii && x->count > (in.end - in.p) / 3) { /* each vertex takes at least 3 bytes */
                s = nc_set_error(NC_ERR_PARSE, "%s: truncated (%ld vertices do not fit in the file)", what,
                                 x->count);
                break;
            }
            m->n_verts = (int)x->count;
            m->xyz = malloc(12 * (size_t)(x->count ? x->count : 1));
            if (ic[0] >= 0 && ic[1] >= 0 && ic[2] >= 0)
                m->rgb = malloc(3 * (size_t)(x->count ? x->count : 1));
            if (!m->xyz || (ic[0] >= 0 && ic[1] >= 0 && ic[2] >= 0 && !m->rgb))
                s = nc_set_error(NC_ERR_NOMEM, "%s: out of memory for %ld vertices", what, x->count);
        }
        if (is_f) {
            for (int p = 0; p < x->n_props; p++)
                if ((!strcmp(x->props[p].name, "vertex_indices") || !strcmp(x->props[p].name, "vertex_index")) &&
                    x->props[p].count_type != T_NONE)
                    iface = p;
            if (iface < 0) {
                s = nc_set_error(NC_ERR_PARSE, "%s: the face element has no vertex_indices list", what);
                break;
            }
            if (!have_vertex) {
                s = nc_set_error(NC_ERR_PARSE, "%s: faces before the vertices", what);
                break;
            }
        }
        for (long i = 0; i < x->count && s == NC_OK; i++)
            for (int p = 0; p < x->n_props && s == NC_OK; p++) {
                const ply_prop *pp = &x->props[p];
                double v;
                if (pp->count_type == T_NONE) {
                    if ((s = read_value(&in, pp->type, &v)) != NC_OK)
                        break;
                    if (is_v) {
                        for (int k = 0; k < 3; k++) {
                            if (p == ix[k]) {
                                if (!isfinite(v))
                                    s = nc_set_error(NC_ERR_PARSE, "%s: vertex %ld has a coordinate that is not "
                                                     "finite", what, i);
                                m->xyz[3 * i + k] = (float)v;
                            }
                            if (p == ic[k] && m->rgb)
                                m->rgb[3 * i + k] = (unsigned char)(v < 0 ? 0 : v > 255 ? 255 : v);
                        }
                    }
                    continue;
                }
                double cnt;
                if ((s = read_value(&in, pp->count_type, &cnt)) != NC_OK)
                    break;
                if (!(cnt >= 0 && cnt <= 1024) || cnt != floor(cnt)) {
                    s = nc_set_error(NC_ERR_PARSE, "%s: %s %ld has a list of %g entries (0..1024)", what, x->name,
                                     i, cnt);
                    break;
                }
                int c = (int)cnt;
                int first = -1, prev = -1;
                for (int q = 0; q < c && s == NC_OK; q++) {
                    if ((s = read_value(&in, pp->type, &v)) != NC_OK)
                        break;
                    if (!(is_f && p == iface))
                        continue;
                    if (!(v >= 0 && v < m->n_verts) || v != floor(v)) {
                        s = nc_set_error(NC_ERR_PARSE, "%s: face %ld names vertex %g of %d", what, i, v, m->n_verts);
                        break;
                    }
                    int vi = (int)v;
                    if (q == 0)
                        first = vi;
                    else if (q >= 2) { /* a fan: (first, prev, vi) */
                        if ((size_t)m->n_tris == cap_tris) {
                            if (m->n_tris >= PLY_MAX_COUNT) {
                                s = nc_set_error(NC_ERR_PARSE, "%s: more than %d triangles", what, PLY_MAX_COUNT);
                                break;
                            }
                            cap_tris = cap_tris ? 2 * cap_tris : 1024;
                            int *t = realloc(m->tris, 12 * cap_tris);
                            if (!t) {
                                s = nc_set_error(NC_ERR_NOMEM, "%s: out of memory for the faces", what);
                                break;
                            }
                            m->tris = t;
                        }
                        int *t = m->tris + 3 * (size_t)m->n_tris++;
                        t[0] = first, t[1] = prev, t[2] = vi;
                    }
                    prev = vi;
                }
            }
    }
    if (s == NC_OK && !have_vertex)
        s = nc_set_error(NC_ERR_PARSE, "%s: no vertex element", what);
    if (s != NC_OK)
        nc_mesh_free(m);
    return s;
}

nc_status nc_ply_read(const char *path, nc_mesh *m)
{
    memset(m, 0, sizeof *m);
    FILE *f = fopen(path, "rb");
    if (!f)
        return nc_set_error(NC_ERR_IO, "%s: cannot open (%s)", path, strerror(errno));
    size_t cap = 1 << 16, len = 0;
    unsigned char *buf = malloc(cap);
    for (size_t r; buf && (r = fread(buf + len, 1, cap - len, f)) > 0;) {
        len += r;
        if (len == cap) {
            if (cap >= ((size_t)1 << 32)) {
                free(buf);
                fclose(f);
                return nc_set_error(NC_ERR_PARSE, "%s: larger than 4 GiB", path);
            }
            unsigned char *b = realloc(buf, cap * 2);
            if (!b)
                free(buf);
            buf = b;
            cap *= 2;
        }
    }
    int err = ferror(f);
    fclose(f);
    if (!buf)
        return nc_set_error(NC_ERR_NOMEM, "%s: out of memory", path);
    if (err) {
        free(buf);
        return nc_set_error(NC_ERR_IO, "%s: read failed", path);
    }
    nc_status s = nc_ply_parse(buf, len, path, m);
    free(buf);
    return s;
}

static void put32(unsigned char **p, const void *v)
{
    memcpy(*p, v, 4); /* little-endian hosts (x86, arm64) */
    *p += 4;
}

nc_status nc_ply_write(const char *path, const nc_mesh *m)
{
    char head[512];
    int hl = snprintf(head, sizeof head,
                      "ply\nformat binary_little_endian 1.0\ncomment written by nerfcl\nelement vertex %d\n"
                      "property float x\nproperty float y\nproperty float z\n%s%s"
                      "element face %d\nproperty list uchar int vertex_indices\nend_header\n",
                      m->n_verts,
                      m->normal ? "property float nx\nproperty float ny\nproperty float nz\n" : "",
                      m->rgb ? "property uchar red\nproperty uchar green\nproperty uchar blue\n" : "", m->n_tris);
    size_t per_v = 12 + (m->normal ? 12 : 0) + (m->rgb ? 3 : 0);
    size_t len = (size_t)hl + per_v * (size_t)m->n_verts + 13 * (size_t)m->n_tris;
    unsigned char *buf = malloc(len), *p = buf;
    if (!buf)
        return nc_set_error(NC_ERR_NOMEM, "%s: out of memory for %zu bytes", path, len);
    memcpy(p, head, (size_t)hl);
    p += hl;
    for (int i = 0; i < m->n_verts; i++) {
        for (int k = 0; k < 3; k++)
            put32(&p, m->xyz + 3 * (size_t)i + k);
        if (m->normal)
            for (int k = 0; k < 3; k++)
                put32(&p, m->normal + 3 * (size_t)i + k);
        if (m->rgb)
            for (int k = 0; k < 3; k++)
                *p++ = m->rgb[3 * (size_t)i + k];
    }
    for (int t = 0; t < m->n_tris; t++) {
        *p++ = 3;
        for (int k = 0; k < 3; k++)
            put32(&p, m->tris + 3 * (size_t)t + k);
    }
    nc_status s = nc_write_atomic(path, buf, len);
    free(buf);
    return s;
}
