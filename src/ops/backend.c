/* Backend-independent helpers of the op interface. */
#include <math.h>
#include <string.h>

#include "nerfcl/backend.h"

static const char *const act_names[NC_ACT_COUNT] = {"none", "relu", "sigmoid", "softplus", "exp"};

const char *nc_act_name(nc_act a)
{
    return (unsigned)a < NC_ACT_COUNT ? act_names[a] : "?";
}

int nc_act_from_name(const char *name)
{
    for (int i = 0; i < NC_ACT_COUNT; i++)
        if (strcmp(name, act_names[i]) == 0)
            return i;
    return -1;
}

int nc_encode_out_dim(const nc_encode_params *p)
{
    if (p->kind == NC_ENC_SH)
        return p->n_freqs * p->n_freqs;
    return p->dim * (p->include_input ? 1 : 0) + 2 * p->dim * p->n_freqs;
}

void nc_hash_init_res(nc_hash_params *p, int base_res, double growth)
{
    for (int l = 0; l < NC_HASH_MAX_LEVELS; l++)
        p->res[l] = l < p->levels ? (int)floor(base_res * pow(growth, l)) : 0;
}

size_t nc_hash_table_floats(const nc_hash_params *p)
{
    return (size_t)p->levels * ((size_t)1 << p->log2_size) * (size_t)p->feats;
}

long nc_pack_starts(const int32_t *count, int n, int32_t *start)
{
    long total = 0;
    for (int r = 0; r < n; r++) {
        start[r] = (int32_t)total;
        total += count[r];
    }
    return total;
}

double nc_psnr_from_mse(double mse) { return -10.0 * log10(mse); }

void nc_buf_release(nc_buf *b)
{
    if (b)
        b->be->buf_free(b);
}

nc_status nc_backend_open(const char *spec, nc_backend **out)
{
    if (spec && strcmp(spec, "ref") == 0)
        return nc_ref_backend_create(out);
    nc_cl_options o = {0};
    o.device = spec;
    return nc_cl_backend_create(&o, out);
}

void nc_backend_destroy(nc_backend *be)
{
    if (be)
        be->destroy(be);
}

size_t nc_mlp_fused_table(const nc_mlp_fused_params *p, int32_t *tab)
{
    int row = 0;
    size_t pk = 0;
    for (int j = 0; j < p->n_layers; j++) {
        const nc_fused_layer *l = &p->layers[j];
        int32_t *t = tab + NC_FUSED_TAB * j;
        t[NC_FT_SRC0] = l->src[0];
        t[NC_FT_SRC1] = l->src[1];
        t[NC_FT_K0] = l->k[0];
        t[NC_FT_K1] = l->k[1];
        t[NC_FT_OUT] = l->out;
        t[NC_FT_ACT] = (int32_t)l->act;
        t[NC_FT_W_OFF] = l->w_off;
        t[NC_FT_B_OFF] = l->b_off;
        t[NC_FT_ROW] = row;
        row += NC_FUSED_ROW_W(l->out);
        int K = l->k[0] + l->k[1], outp = l->out <= 16 ? 16 : l->out <= 32 ? 32 : 64, Kp = (K + 31 + 15) / 16 * 16;
        t[NC_FT_WT_OFF] = (int32_t)pk;
        pk += (size_t)(K + 1) * (size_t)outp;
        t[NC_FT_WP_OFF] = (int32_t)pk;
        pk += (size_t)l->out * (size_t)Kp;
        t[NC_FT_OUTP] = outp;
        t[NC_FT_KP] = Kp;
    }
    nc_mlp_fused_grad_layout(p, tab);
    return pk;
}

/* a source's columns in mlp_fused_grad's partial sums: its width rounded
 * up to the kernel's column block (16, 32 or 64) */
static int grad_cols(int k) { return k <= 0 ? 0 : k <= 16 ? 16 : k <= 32 ? 32 : 64; }

size_t nc_mlp_fused_grad_layout(const nc_mlp_fused_params *p, int32_t *tab)
{
    size_t gp = 0;
    for (int j = 0; j < p->n_layers; j++) {
        const nc_fused_layer *l = &p->layers[j];
        int op = (l->out + 15) / 16 * 16, ka = grad_cols(l->k[0]) + grad_cols(l->k[1]);
        if (tab)
            tab[NC_FUSED_TAB * j + NC_FT_GP_OFF] = (int32_t)gp;
        gp += (size_t)op * (size_t)(ka + 1);
    }
    return gp;
}

