/* Batched MLP graph on an nc_backend; see include/nerfcl/mlp.h. */
#include "nerfcl/mlp.h"

#include <cjson/cJSON.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "nerfcl/env.h"
#include "nerfcl/rng.h"

static int src_dim(const nc_mlp_desc *d, int s)
{
    if (s < 0)
        return 0;
    if (s < d->n_inputs)
        return d->input_dims[s];
    return d->layers[s - d->n_inputs].out;
}

int nc_mlp_layer_in_dim(const nc_mlp_desc *d, int j)
{
    return src_dim(d, d->layers[j].src[0]) + src_dim(d, d->layers[j].src[1]);
}

double nc_mlp_flops_fwd(const nc_mlp_desc *d, int n)
{
    double f = 0;
    for (int j = 0; j < d->n_layers; j++)
        f += 2.0 * n * nc_mlp_layer_in_dim(d, j) * d->layers[j].out;
    return f;
}

nc_status nc_mlp_desc_check(const nc_mlp_desc *d)
{
    if (d->n_inputs < 1 || d->n_inputs > NC_MLP_MAX_INPUTS)
        return nc_set_error(NC_ERR_INVALID, "mlp: %d inputs (1..%d allowed)", d->n_inputs,
                            NC_MLP_MAX_INPUTS);
    if (d->n_layers < 1 || d->n_layers > NC_MLP_MAX_LAYERS)
        return nc_set_error(NC_ERR_INVALID, "mlp: %d layers (1..%d allowed)", d->n_layers,
                            NC_MLP_MAX_LAYERS);
    if (d->n_outputs < 1 || d->n_outputs > NC_MLP_MAX_OUTPUTS)
        return nc_set_error(NC_ERR_INVALID, "mlp: %d outputs (1..%d allowed)", d->n_outputs,
                            NC_MLP_MAX_OUTPUTS);
    for (int i = 0; i < d->n_inputs; i++)
        if (d->input_dims[i] < 1)
            return nc_set_error(NC_ERR_INVALID, "mlp: input %d has dimension %d", i, d->input_dims[i]);
    int used[NC_MLP_MAX_LAYERS] = {0};
    for (int j = 0; j < d->n_layers; j++) {
        const nc_mlp_layer *L = &d->layers[j];
        if (L->out < 1)
            return nc_set_error(NC_ERR_INVALID, "mlp: layer %d has %d outputs", j, L->out);
        if ((unsigned)L->act >= NC_ACT_COUNT)
            return nc_set_error(NC_ERR_INVALID, "mlp: layer %d has an unknown activation", j);
        if (L->src[0] < 0)
            return nc_set_error(NC_ERR_INVALID, "mlp: layer %d has no input", j);
        for (int k = 0; k < 2; k++) {
            int s = L->src[k];
            if (s < -1 || s >= d->n_inputs + j)
                return nc_set_error(NC_ERR_INVALID,
                                    "mlp: layer %d reads source %d, which is not an input or an earlier layer",
                                    j, s);
            if (s >= d->n_inputs)
                used[s - d->n_inputs] = 1;
        }
    }
    for (int k = 0; k < d->n_outputs; k++) {
        if (d->outputs[k] < 0 || d->outputs[k] >= d->n_layers)
            return nc_set_error(NC_ERR_INVALID, "mlp: output %d names layer %d of %d", k,
                                d->outputs[k], d->n_layers);
        used[d->outputs[k]] = 1;
    }
    for (int j = 0; j < d->n_layers; j++)
        if (!used[j])
            return nc_set_error(NC_ERR_INVALID, "mlp: layer %d feeds nothing (neither a layer nor an output)", j);
    return NC_OK;
}

nc_status nc_mlp_desc_nerf(const nc_nerf_net_config *c, nc_mlp_desc *d)
{
    memset(d, 0, sizeof *d);
    if (c->depth < 1 || c->width < 1 || c->pos_dim < 1 || (c->view_dep && (c->dir_dim < 1 || c->view_width < 1)))
        return nc_set_error(NC_ERR_INVALID, "nerf net: depth, width and input sizes must be positive");
    if (c->depth + 4 + (c->view_depth > 1 ? c->view_depth - 1 : 0) > NC_MLP_MAX_LAYERS)
        return nc_set_error(NC_ERR_INVALID, "nerf net: depth %d too large", c->depth);
    d->n_inputs = c->view_dep ? 2 : 1;
    d->input_dims[0] = c->pos_dim;
    d->input_dims[1] = c->view_dep ? c->dir_dim : 0;
    int L = 0, ni = d->n_inputs;
    for (int i = 0; i < c->depth; i++) {
        nc_mlp_layer *l = &d->layers[L];
        if (i == 0) {
            l->src[0] = 0;
            l->src[1] = -1;
        } else if (c->skip > 0 && i == c->skip) {
            l->src[0] = 0; /* cat([input, h]) as the released code */
            l->src[1] = ni + L - 1;
        } else {
            l->src[0] = ni + L - 1;
            l->src[1] = -1;
        }
        l->out = c->width;
        l->act = NC_ACT_RELU;
        L++;
    }
    int trunk = ni + L - 1;
    d->layers[L] = (nc_mlp_layer){{trunk, -1}, 1, c->sigma_act};
    d->outputs[0] = L++;
    if (c->view_dep) {
        d->layers[L] = (nc_mlp_layer){{trunk, -1}, c->feat_dim > 0 ? c->feat_dim : c->width, NC_ACT_NONE};
        int feat = ni + L++;
        d->layers[L] = (nc_mlp_layer){{feat, 1}, c->view_width, NC_ACT_RELU};
        int view = ni + L++;
        for (int k = 1; k < c->view_depth; k++) {
            d->layers[L] = (nc_mlp_layer){{view, -1}, c->view_width, NC_ACT_RELU};
            view = ni + L++;
        }
        d->layers[L] = (nc_mlp_layer){{view, -1}, 3, NC_ACT_SIGMOID};
    } else {
        d->layers[L] = (nc_mlp_layer){{trunk, -1}, 3, NC_ACT_SIGMOID};
    }
    d->outputs[1] = L++;
    d->n_layers = L;
    d->n_outputs = 2;
    d->init = NC_INIT_TORCH;
    return nc_mlp_desc_check(d);
}

nc_status nc_mlp_desc_from_json(const char *json, const char *what, nc_mlp_desc *d)
{
    memset(d, 0, sizeof *d);
    cJSON *root = cJSON_Parse(json);
    if (!root)
        return nc_set_error(NC_ERR_PARSE, "%s: malformed JSON near '%.20s'", what,
                            cJSON_GetErrorPtr() ? cJSON_GetErrorPtr() : "");
    nc_status s = NC_OK;
    cJSON *in = cJSON_GetObjectItemCaseSensitive(root, "inputs");
    cJSON *layers = cJSON_GetObjectItemCaseSensitive(root, "layers");
    cJSON *outs = cJSON_GetObjectItemCaseSensitive(root, "outputs");
    cJSON *init = cJSON_GetObjectItemCaseSensitive(root, "init");
    if (!cJSON_IsArray(in) || !cJSON_IsArray(layers) || !cJSON_IsArray(outs)) {
        s = nc_set_error(NC_ERR_PARSE, "%s: needs arrays \"inputs\", \"layers\" and \"outputs\"", what);
        goto done;
    }
    d->n_inputs = cJSON_GetArraySize(in);
    d->n_layers = cJSON_GetArraySize(layers);
    d->n_outputs = cJSON_GetArraySize(outs);
    if (d->n_inputs > NC_MLP_MAX_INPUTS || d->n_layers > NC_MLP_MAX_LAYERS ||
        d->n_outputs > NC_MLP_MAX_OUTPUTS) {
        s = nc_set_error(NC_ERR_PARSE, "%s: too many inputs, layers or outputs", what);
        goto done;
    }
    for (int i = 0; i < d->n_inputs; i++) {
        cJSON *v = cJSON_GetArrayItem(in, i);
        if (!cJSON_IsNumber(v)) {
            s = nc_set_error(NC_ERR_PARSE, "%s: inputs[%d] is not a number", what, i);
            goto done;
        }
        d->input_dims[i] = v->valueint;
    }
    for (int j = 0; j < d->n_layers; j++) {
        cJSON *l = cJSON_GetArrayItem(layers, j);
        cJSON *src = cJSON_GetObjectItemCaseSensitive(l, "in");
        cJSON *out = cJSON_GetObjectItemCaseSensitive(l, "out");
        cJSON *act = cJSON_GetObjectItemCaseSensitive(l, "act");
        int ns = cJSON_IsArray(src) ? cJSON_GetArraySize(src) : 0;
        if (ns < 1 || ns > 2 || !cJSON_IsNumber(out)) {
            s = nc_set_error(NC_ERR_PARSE, "%s: layers[%d] needs \"in\" (1 or 2 sources) and \"out\"", what, j);
            goto done;
        }
        d->layers[j].src[0] = cJSON_GetArrayItem(src, 0)->valueint;
        d->layers[j].src[1] = ns > 1 ? cJSON_GetArrayItem(src, 1)->valueint : -1;
        d->layers[j].out = out->valueint;
        int a = cJSON_IsString(act) ? nc_act_from_name(act->valuestring) : (act ? -1 : NC_ACT_NONE);
        if (a < 0) {
            s = nc_set_error(NC_ERR_PARSE, "%s: layers[%d] has an unknown \"act\"", what, j);
            goto done;
        }
        d->layers[j].act = (nc_act)a;
    }
    for (int k = 0; k < d->n_outputs; k++)
        d->outputs[k] = cJSON_GetArrayItem(outs, k)->valueint;
    d->init = NC_INIT_TORCH;
    if (cJSON_IsString(init)) {
        if (strcmp(init->valuestring, "glorot") == 0)
            d->init = NC_INIT_GLOROT;
        else if (strcmp(init->valuestring, "torch") != 0) {
            s = nc_set_error(NC_ERR_PARSE, "%s: \"init\" must be \"torch\" or \"glorot\"", what);
            goto done;
        }
    }
    s = nc_mlp_desc_check(d);
    if (s != NC_OK) {
        char msg[512];
        snprintf(msg, sizeof msg, "%s", nc_last_error());
        s = nc_set_error(s, "%s: %s", what, msg);
    }
done:
    cJSON_Delete(root);
    return s;
}

/* Initialization as the common implementations do:
 *  torch  (nn.Linear default, used by the PyTorch ports of NeRF): w and b ~ U(-1/sqrt(fan_in), +)
 *  glorot (the original TF code): w ~ U(-sqrt(6/(fan_in+fan_out)), +), b = 0.
 * Draws are Philox(seed, layer, element, INIT). */
void nc_mlp_init_params(const nc_mlp *m, uint64_t seed, float *host)
{
    const nc_mlp_desc *d = &m->desc;
    memset(host, 0, m->n_params * sizeof(float));
    for (int j = 0; j < d->n_layers; j++) {
        int fin = nc_mlp_layer_in_dim(d, j), fout = d->layers[j].out;
        double wb = d->init == NC_INIT_GLOROT ? sqrt(6.0 / (fin + fout)) : 1.0 / sqrt((double)fin);
        double bb = d->init == NC_INIT_GLOROT ? 0.0 : 1.0 / sqrt((double)fin);
        for (int i = 0; i < fin * fout; i++)
            host[m->w_off[j] + i] =
                (float)((2.0 * nc_rng_uniform(seed, (uint32_t)j, (uint32_t)i, NC_RNG_INIT, 0) - 1.0) * wb);
        for (int i = 0; i < fout; i++)
            host[m->b_off[j] + i] =
                (float)((2.0 * nc_rng_uniform(seed, (uint32_t)j, (uint32_t)(fin * fout + i), NC_RNG_INIT, 0) - 1.0) * bb);
    }
}

static int is_output(const nc_mlp_desc *d, int j)
{
    for (int k = 0; k < d->n_outputs; k++)
        if (d->outputs[k] == j)
            return 1;
    return 0;
}

static size_t align_up(size_t x, size_t a) { return (x + a - 1) / a * a; }

/* the fused forward's layer list, if the graph fits it (fills m->fused_p) */
static int fused_eligible(nc_mlp *m)
{
    const nc_mlp_desc *d = &m->desc;
    if (!m->be->mlp_fused_fwd || !m->be->fused_mlp || nc_env_read().no_fused || d->n_inputs > 2 || d->n_layers > NC_FUSED_MAX_LAYERS)
        return 0;
    int row = 0;
    nc_mlp_fused_params *p = &m->fused_p;
    p->n_layers = d->n_layers;
    for (int j = 0; j < d->n_layers; j++) {
        nc_fused_layer *l = &p->layers[j];
        for (int s = 0; s < 2; s++) {
            int src = d->layers[j].src[s];
            l->src[s] = src < 0 ? -1 : src < d->n_inputs ? src : 2 + (src - d->n_inputs);
            l->k[s] = src < 0 ? 0 : src_dim(d, src);
            if (l->k[s] > NC_FUSED_MAX_W)
                return 0;
        }
        l->out = d->layers[j].out;
        l->act = d->layers[j].act;
        l->w_off = (int)m->w_off[j];
        l->b_off = (int)m->b_off[j];
        row += NC_FUSED_ROW_W(l->out);
        if (l->out > NC_FUSED_MAX_W || row > NC_FUSED_ROW || m->n_params > (size_t)1 << 30)
            return 0;
    }
    return 1;
}

nc_status nc_mlp_create(nc_backend *be, const nc_mlp_desc *d, int max_batch, uint64_t seed,
                        int want_input_grads, nc_mlp **out)
{
    NC_CHECK(nc_mlp_desc_check(d));
    nc_mlp *m = calloc(1, sizeof *m);
    if (!m)
        return nc_set_error(NC_ERR_NOMEM, "out of host memory");
    m->desc = *d;
    m->be = be;
    m->max_batch = max_batch;
    m->want_input_grads = want_input_grads;
    m->input_grads = want_input_grads ? (1u << d->n_inputs) - 1u : 0u;
    /* a fixed 1 KiB alignment keeps the blob layout (and so checkpoints) the
     * same on every backend; a device that needs more gets its own layout */
    size_t al = (be->view_align > 1024 ? be->view_align : 1024) / sizeof(float), off = 0;
    for (int j = 0; j < d->n_layers; j++) {
        m->w_off[j] = off;
        off = align_up(off + (size_t)nc_mlp_layer_in_dim(d, j) * d->layers[j].out, al);
        m->b_off[j] = off;
        off = align_up(off + (size_t)d->layers[j].out, al);
    }
    m->n_params = off;
    nc_status s = NC_OK;
    float *host = malloc(off * sizeof(float));
    if (!host) {
        free(m);
        return nc_set_error(NC_ERR_NOMEM, "out of host memory");
    }
    nc_mlp_init_params(m, seed, host);
#define TRY(x) do { if ((s = (x)) != NC_OK) goto fail; } while (0)
    TRY(be->buf_alloc(be, off * sizeof(float), &m->params));
    TRY(be->buf_alloc(be, off * sizeof(float), &m->grads));
    TRY(be->buf_write(m->params, 0, off * sizeof(float), host));
    TRY(be->buf_fill0(m->grads));
    for (int j = 0; j < d->n_layers; j++) {
        size_t wn = (size_t)nc_mlp_layer_in_dim(d, j) * d->layers[j].out * sizeof(float);
        size_t bn = (size_t)d->layers[j].out * sizeof(float);
        TRY(be->buf_view(m->params, m->w_off[j] * sizeof(float), wn, &m->w[j]));
        TRY(be->buf_view(m->params, m->b_off[j] * sizeof(float), bn, &m->b[j]));
        TRY(be->buf_view(m->grads, m->w_off[j] * sizeof(float), wn, &m->dw[j]));
        TRY(be->buf_view(m->grads, m->b_off[j] * sizeof(float), bn, &m->db[j]));
        size_t an = (size_t)max_batch * d->layers[j].out * sizeof(float);
        TRY(be->buf_alloc(be, an, &m->act[j]));
        TRY(be->buf_alloc(be, an, &m->dact[j]));
    }
    if (want_input_grads)
        for (int i = 0; i < d->n_inputs; i++)
            TRY(be->buf_alloc(be, (size_t)max_batch * d->input_dims[i] * sizeof(float), &m->dinput[i]));
    if (fused_eligible(m)) {
        int32_t tab[NC_FUSED_MAX_LAYERS * NC_FUSED_TAB];
        nc_mlp_fused_table(&m->fused_p, tab);
        TRY(be->buf_alloc(be, sizeof tab, &m->fused_tab));
        TRY(be->buf_write(m->fused_tab, 0, sizeof tab, tab));
        m->fused = 1;
        m->recompute = be->mlp_fused_grad && !nc_env_read().no_recompute;
    }
#undef TRY
    free(host);
    *out = m;
    return NC_OK;
fail:
    free(host);
    nc_mlp_destroy(m);
    return s;
}

void nc_mlp_destroy(nc_mlp *m)
{
    if (!m)
        return;
    for (int j = 0; j < m->desc.n_layers; j++) {
        nc_buf_release(m->w[j]);
        nc_buf_release(m->b[j]);
        nc_buf_release(m->dw[j]);
        nc_buf_release(m->db[j]);
        nc_buf_release(m->act[j]);
        nc_buf_release(m->dact[j]);
    }
    for (int i = 0; i < NC_MLP_MAX_INPUTS; i++)
        nc_buf_release(m->dinput[i]);
    nc_buf_release(m->params);
    nc_buf_release(m->grads);
    nc_buf_release(m->fused_tab);
    free(m);
}

static nc_buf *src_buf(nc_mlp *m, nc_buf *const *inputs, int s)
{
    if (s < 0)
        return NULL;
    return s < m->desc.n_inputs ? inputs[s] : m->act[s - m->desc.n_inputs];
}

static nc_linear_params layer_params(const nc_mlp *m, int j, int n)
{
    const nc_mlp_desc *d = &m->desc;
    nc_linear_params p = {n, src_dim(d, d->layers[j].src[0]), src_dim(d, d->layers[j].src[1]),
                          d->layers[j].out, d->layers[j].act};
    return p;
}

nc_status nc_mlp_forward(nc_mlp *m, nc_buf *const *inputs, int n)
{
    if (n > m->max_batch)
        return nc_set_error(NC_ERR_INVALID, "mlp forward: batch %d exceeds the %d it was sized for",
                            n, m->max_batch);
    if (m->fused) {
        nc_mlp_fused_params p = m->fused_p;
        p.n = n;
        nc_mlp_fused_args a = {m->params, {inputs[0], m->desc.n_inputs > 1 ? inputs[1] : NULL}, {NULL}, m->fused_tab};
        for (int j = 0; j < m->desc.n_layers; j++)
            a.out[j] = !m->recompute || is_output(&m->desc, j) ? m->act[j] : NULL;
        return m->be->mlp_fused_fwd(m->be, &p, &a);
    }
    for (int j = 0; j < m->desc.n_layers; j++) {
        nc_linear_params p = layer_params(m, j, n);
        nc_linear_fwd_args a = {src_buf(m, inputs, m->desc.layers[j].src[0]),
                                src_buf(m, inputs, m->desc.layers[j].src[1]), m->w[j], m->b[j],
                                m->act[j]};
        NC_CHECK(m->be->linear_fwd(m->be, &p, &a));
    }
    return NC_OK;
}

nc_status nc_mlp_forward_at(nc_mlp *m, nc_buf *const *inputs, int n, long row0)
{
    if (row0 == 0)
        return nc_mlp_forward(m, inputs, n);
    if (row0 < 0 || row0 + n > m->max_batch)
        return nc_set_error(NC_ERR_INVALID, "mlp forward: rows [%ld, %ld) outside the %d it was sized for", row0,
                            row0 + n, m->max_batch);
    const nc_mlp_desc *d = &m->desc;
    nc_buf *whole[NC_MLP_MAX_LAYERS];
    nc_status s = NC_OK;
    int j = 0;
    for (; j < d->n_layers && s == NC_OK; j++) {
        whole[j] = m->act[j];
        size_t w = 4 * (size_t)d->layers[j].out;
        s = m->be->buf_view(whole[j], w * (size_t)row0, w * (size_t)n, &m->act[j]);
        if (s != NC_OK)
            m->act[j] = whole[j];
    }
    if (s == NC_OK)
        s = nc_mlp_forward(m, inputs, n);
    while (j-- > 0) {
        if (m->act[j] != whole[j])
            nc_buf_release(m->act[j]);
        m->act[j] = whole[j];
    }
    return s;
}

nc_status nc_mlp_keep_rows(nc_mlp *m, nc_buf *rows, int n_rows)
{
    for (int j = 0; j < m->desc.n_layers; j++) {
        if (m->recompute && !is_output(&m->desc, j))
            continue; /* not stored, not read */
        nc_gather_rows_params p = {n_rows, m->desc.layers[j].out};
        nc_gather_rows_args a = {rows, m->act[j], m->dact[j]};
        NC_CHECK(m->be->gather_rows(m->be, &p, &a));
        nc_buf *x = m->act[j];
        m->act[j] = m->dact[j];
        m->dact[j] = x;
    }
    return NC_OK;
}

nc_buf *nc_mlp_output(nc_mlp *m, int k) { return m->act[m->desc.outputs[k]]; }
nc_buf *nc_mlp_output_grad(nc_mlp *m, int k) { return m->dact[m->desc.outputs[k]]; }

/* fused: dz of every layer and the input gradients in one kernel, then the
 * weight and bias gradients of each layer from its dz (GEMMs) */
static nc_status backward_fused(nc_mlp *m, nc_buf *const *inputs, int n, int accum)
{
    const nc_mlp_desc *d = &m->desc;
    nc_mlp_fused_params p = m->fused_p;
    p.n = n;
    nc_mlp_fused_bwd_args a = {m->params, m->fused_tab, {NULL}, {NULL}, {NULL, NULL}, 0};
    for (int j = 0; j < d->n_layers; j++) {
        a.y[j] = m->act[j];
        a.d[j] = m->dact[j];
    }
    for (int k = 0; k < d->n_outputs; k++)
        a.out_mask |= 1 << d->outputs[k];
    for (int s = 0; s < d->n_inputs; s++)
        if (m->input_grads >> s & 1u)
            a.gx[s] = m->dinput[s]; /* NULL unless wanted at create */
    NC_CHECK(m->be->mlp_fused_bwd(m->be, &p, &a));
    for (int j = 0; j < d->n_layers; j++) {
        nc_linear_params lp = layer_params(m, j, n);
        nc_linear_bwd_args b = {src_buf(m, inputs, d->layers[j].src[0]), src_buf(m, inputs, d->layers[j].src[1]),
                                m->w[j], m->act[j], m->dact[j], m->dact[j], NULL, NULL, m->dw[j], m->db[j],
                                0, 0, accum, 1, {NULL, NULL}, {NC_ACT_NONE, NC_ACT_NONE}};
        NC_CHECK(m->be->linear_bwd(m->be, &lp, &b));
    }
    return NC_OK;
}

/* recompute: the whole backward in mlp_fused_grad (the forward again,
 * nothing of it saved but the outputs, which composite read) */
static nc_status backward_recompute(nc_mlp *m, nc_buf *const *inputs, int n, int accum)
{
    const nc_mlp_desc *d = &m->desc;
    nc_mlp_fused_params p = m->fused_p;
    p.n = n;
    nc_mlp_fused_grad_args a = {m->params, m->fused_tab, {inputs[0], d->n_inputs > 1 ? inputs[1] : NULL},
                                {NULL}, {NULL, NULL}, m->grads, (int)m->n_params, 0, accum};
    for (int k = 0; k < d->n_outputs; k++) {
        a.out_mask |= 1 << d->outputs[k];
        a.d[d->outputs[k]] = m->dact[d->outputs[k]];
    }
    for (int s = 0; s < d->n_inputs; s++)
        if (m->input_grads >> s & 1u)
            a.gx[s] = m->dinput[s];
    return m->be->mlp_fused_grad(m->be, &p, &a);
}

nc_status nc_mlp_backward(nc_mlp *m, nc_buf *const *inputs, int n, int accum)
{
    const nc_mlp_desc *d = &m->desc;
    if (m->recompute)
        return backward_recompute(m, inputs, n, accum);
    if (m->fused && m->be->mlp_fused_bwd)
        return backward_fused(m, inputs, n, accum);
    int written[NC_MLP_MAX_INPUTS + NC_MLP_MAX_LAYERS] = {0}; /* by source id */
    int is_out[NC_MLP_MAX_LAYERS] = {0};
    for (int k = 0; k < d->n_outputs; k++) {
        written[d->n_inputs + d->outputs[k]] = 1;
        is_out[d->outputs[k]] = 1;
    }
    for (int j = d->n_layers - 1; j >= 0; j--) {
        nc_linear_params p = layer_params(m, j, n);
        int s0 = d->layers[j].src[0], s1 = d->layers[j].src[1];
        nc_buf *dx[2] = {NULL, NULL};
        int acc[2] = {0, 0};
        for (int k = 0; k < 2; k++) {
            int s = d->layers[j].src[k];
            if (s < 0)
                continue;
            if (s >= d->n_inputs)
                dx[k] = m->dact[s - d->n_inputs];
            else if (m->input_grads >> s & 1u)
                dx[k] = m->dinput[s];
            if (dx[k]) {
                acc[k] = written[s];
                written[s] = 1;
            }
        }
        if (s1 >= 0 && s1 == s0 && dx[1])
            acc[1] = 1; /* both halves into one buffer: the second adds */
        /* A hidden layer's gradient arrives already multiplied by its
         * activation's derivative (the consumers' fused dx epilogue), so its
         * own backward skips the elementwise pass; an output layer's comes
         * from the caller and is masked here. */
        nc_linear_bwd_args a = {src_buf(m, inputs, s0), src_buf(m, inputs, s1), m->w[j],
                                m->act[j], m->dact[j], m->dact[j], dx[0], dx[1],
                                m->dw[j], m->db[j], acc[0], acc[1], accum,
                                !is_out[j], {NULL, NULL}, {NC_ACT_NONE, NC_ACT_NONE}};
        for (int k = 0; k < 2; k++) {
            int s = d->layers[j].src[k];
            if (dx[k] && s >= d->n_inputs && !is_out[s - d->n_inputs] &&
                d->layers[s - d->n_inputs].act != NC_ACT_NONE) {
                a.dx_y[k] = m->act[s - d->n_inputs];
                a.dx_act[k] = d->layers[s - d->n_inputs].act;
            }
        }
        NC_CHECK(m->be->linear_bwd(m->be, &p, &a));
    }
    return NC_OK;
}
