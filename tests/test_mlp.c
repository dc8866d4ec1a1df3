/* The MLP graph: the paper network as one configuration (595,844
 * parameters, skip at layer 5, direction branch), forward and backward on
 * OpenCL against the reference backend, JSON descriptions and their errors,
 * and the documented initialization bounds. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "nerfcl/mlp.h"

static size_t raw_params(const nc_mlp_desc *d)
{
    size_t n = 0;
    for (int j = 0; j < d->n_layers; j++)
        n += (size_t)(nc_mlp_layer_in_dim(d, j) + 1) * d->layers[j].out;
    return n;
}

static void paper_structure(void)
{
    nc_nerf_net_config c = {8, 256, 5, 63, 27, 1, 128, NC_ACT_RELU, 0, 0};
    nc_mlp_desc d;
    CHECK(nc_mlp_desc_nerf(&c, &d) == NC_OK, "%s", nc_last_error());
    CHECK(d.n_layers == 12, "paper net has 8 trunk + sigma + feature + view + rgb layers (%d)", d.n_layers);
    CHECK(nc_mlp_layer_in_dim(&d, 5) == 63 + 256 && d.layers[5].src[0] == 0,
          "layer 5 reads [input, h] (%d)", nc_mlp_layer_in_dim(&d, 5));
    CHECK(nc_mlp_layer_in_dim(&d, 10) == 256 + 27 && d.layers[10].out == 128, "view layer reads [feature, dir]");
    CHECK(d.layers[8].out == 1 && d.layers[11].out == 3 && d.layers[11].act == NC_ACT_SIGMOID, "sigma and rgb heads");
    CHECK(raw_params(&d) == 595844, "paper network has 595844 parameters (%zu)", raw_params(&d));
    nc_nerf_net_config nv = {4, 64, 0, 39, 0, 0, 0, NC_ACT_SOFTPLUS, 0, 0};
    CHECK(nc_mlp_desc_nerf(&nv, &d) == NC_OK && d.n_inputs == 1 && d.n_layers == 6,
          "a narrow network without view dependence is a configuration too");
}

static void compare_paper(nc_backend *cl, nc_backend *rf)
{
    nc_nerf_net_config c = {8, 256, 5, 63, 27, 1, 128, NC_ACT_RELU, 0, 0};
    nc_mlp_desc d;
    nc_mlp_desc_nerf(&c, &d);
    int n = 93;
    nc_mlp *m[2];
    nc_backend *bes[2] = {cl, rf};
    float *in0 = malloc(4 * 93 * 63), *in1 = malloc(4 * 93 * 27), *g0 = malloc(4 * 93), *g1 = malloc(4 * 93 * 3);
    nc_fill_uniform(in0, 93 * 63, 5, 0, -1, 1);
    nc_fill_uniform(in1, 93 * 27, 5, 1, -1, 1);
    nc_fill_uniform(g0, 93, 5, 2, -1, 1);
    nc_fill_uniform(g1, 93 * 3, 5, 3, -1, 1);
    float *sig[2], *rgb[2], *dw[2][12], *db[2][12];
    for (int k = 0; k < 2; k++) {
        CHECK(nc_mlp_create(bes[k], &d, 128, 11, 0, &m[k]) == NC_OK, "%s", nc_last_error());
        nc_buf *in[2] = {th_upload(bes[k], in0, 4 * 93 * 63), th_upload(bes[k], in1, 4 * 93 * 27)};
        CHECK(nc_mlp_forward(m[k], in, n) == NC_OK, "%s", nc_last_error());
        sig[k] = malloc(4 * 93);
        rgb[k] = malloc(4 * 93 * 3);
        th_download(nc_mlp_output(m[k], 0), sig[k], 4 * 93);
        th_download(nc_mlp_output(m[k], 1), rgb[k], 4 * 93 * 3);
        bes[k]->buf_write(nc_mlp_output_grad(m[k], 0), 0, 4 * 93, g0);
        bes[k]->buf_write(nc_mlp_output_grad(m[k], 1), 0, 4 * 93 * 3, g1);
        CHECK(nc_mlp_backward(m[k], in, n, 0) == NC_OK, "%s", nc_last_error());
        for (int j = 0; j < d.n_layers; j++) {
            size_t wn = (size_t)nc_mlp_layer_in_dim(&d, j) * d.layers[j].out;
            dw[k][j] = malloc(4 * wn);
            db[k][j] = malloc(4 * d.layers[j].out);
            th_download(m[k]->dw[j], dw[k][j], 4 * wn);
            th_download(m[k]->db[j], db[k][j], 4 * d.layers[j].out);
        }
        nc_buf_release(in[0]);
        nc_buf_release(in[1]);
        nc_mlp_destroy(m[k]);
    }
    CHECK(th_compare_f32("sigma", sig[0], sig[1], 93, 1e-5, 1e-4, 1e-9), "paper net sigma: OpenCL vs reference");
    CHECK(th_compare_f32("rgb", rgb[0], rgb[1], 93 * 3, 1e-5, 1e-4, 1e-9), "paper net rgb: OpenCL vs reference");
    int ok = 1;
    for (int j = 0; j < d.n_layers; j++) {
        size_t wn = (size_t)nc_mlp_layer_in_dim(&d, j) * d.layers[j].out;
        ok &= th_compare_f32("dw", dw[0][j], dw[1][j], wn, 1e-5, 1e-3, 1e-8);
        ok &= th_compare_f32("db", db[0][j], db[1][j], d.layers[j].out, 1e-5, 1e-3, 1e-8);
        free(dw[0][j]); free(dw[1][j]); free(db[0][j]); free(db[1][j]);
    }
    CHECK(ok, "paper net parameter gradients (all 12 layers): OpenCL vs reference");
    for (int k = 0; k < 2; k++) {
        free(sig[k]);
        free(rgb[k]);
    }
    free(in0); free(in1); free(g0); free(g1);
}

static void init_bounds(nc_backend *rf)
{
    nc_nerf_net_config c = {3, 32, 0, 10, 0, 0, 0, NC_ACT_RELU, 0, 0};
    nc_mlp_desc d;
    nc_mlp_desc_nerf(&c, &d);
    for (int scheme = 0; scheme < 2; scheme++) {
        d.init = (nc_mlp_init)scheme;
        nc_mlp *m;
        nc_mlp_create(rf, &d, 4, 3, 0, &m);
        int ok = 1;
        double sumsq = 0;
        size_t cnt = 0;
        for (int j = 0; j < d.n_layers; j++) {
            int fin = nc_mlp_layer_in_dim(&d, j), fout = d.layers[j].out;
            double bw = scheme ? sqrt(6.0 / (fin + fout)) : 1.0 / sqrt((double)fin);
            const float *w = (const float *)m->params->host + m->w_off[j];
            const float *b = (const float *)m->params->host + m->b_off[j];
            for (int i = 0; i < fin * fout; i++) {
                ok &= fabs(w[i]) <= bw;
                sumsq += (w[i] / bw) * (w[i] / bw);
                cnt++;
            }
            for (int i = 0; i < fout; i++)
                ok &= scheme ? b[i] == 0.0f : fabs(b[i]) <= 1.0 / sqrt((double)fin);
        }
        /* U(-1, 1) has variance 1/3 */
        CHECK(ok && fabs(sumsq / cnt - 1.0 / 3.0) < 0.03, "%s init: bounds and variance (%g)",
              scheme ? "glorot" : "torch", sumsq / cnt);
        nc_mlp_destroy(m);
    }
}

static void json_descs(void)
{
    nc_mlp_desc d;
    const char *ok = "{\"inputs\": [4], \"layers\": [{\"in\": [0], \"out\": 8, \"act\": \"relu\"},"
                     " {\"in\": [0, 1], \"out\": 2, \"act\": \"softplus\"}], \"outputs\": [1], \"init\": \"glorot\"}";
    CHECK(nc_mlp_desc_from_json(ok, "net.json", &d) == NC_OK && d.n_layers == 2 && nc_mlp_layer_in_dim(&d, 1) == 12 &&
              d.layers[1].act == NC_ACT_SOFTPLUS && d.init == NC_INIT_GLOROT,
          "JSON network: %s", nc_last_error());
    struct {
        const char *txt, *needle;
    } bad[] = {
        {"{\"inputs\": [4], \"layers\": [", "malformed"},
        {"{\"inputs\": [4], \"layers\": [{\"in\": [3], \"out\": 8}], \"outputs\": [0]}", "source 3"},
        {"{\"inputs\": [4], \"layers\": [{\"in\": [0], \"out\": 8, \"act\": \"gelu\"}], \"outputs\": [0]}", "act"},
        {"{\"inputs\": [4], \"layers\": [{\"in\": [0], \"out\": 8}, {\"in\": [0], \"out\": 2}], \"outputs\": [1]}", "feeds nothing"},
        {"{\"inputs\": [4]}", "needs arrays"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        nc_status s = nc_mlp_desc_from_json(bad[i].txt, "net.json", &d);
        CHECK(s != NC_OK && strstr(nc_last_error(), "net.json") && strstr(nc_last_error(), bad[i].needle),
              "bad JSON %zu gives one line naming the file and the problem: '%s'", i, nc_last_error());
    }
}

int main(void)
{
    nc_backend *cl = th_open_cl(NULL, 0), *rf = th_open_ref();
    paper_structure();
    compare_paper(cl, rf);
    init_bounds(rf);
    json_descs();
    nc_backend_destroy(cl);
    nc_backend_destroy(rf);
    return th_finish("test_mlp");
}
