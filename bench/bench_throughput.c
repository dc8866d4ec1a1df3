/* Throughput: the batched MLP forward and forward+backward (paper network and
 * a narrow one) and one full paper-config training iteration, on the OpenCL
 * device.  Prints one JSON object on stdout (bench/run throughput makes the
 * table).  usage: bench_throughput [--reps N] [--rays R] */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "nerfcl/nerf.h"
#include "nerfcl/op_desc.h"
#include "bench_util.h"


static void die(void)
{
    fprintf(stderr, "bench_throughput: %s\n", nc_last_error());
    exit(2);
}

/* flops actually executed by backward: dW (and db) of every layer, dX for
 * sources that are layers (external inputs need no gradient here) */
static double mlp_bwd_flops(const nc_mlp_desc *d, int n)
{
    double f = 0;
    for (int j = 0; j < d->n_layers; j++) {
        int in = nc_mlp_layer_in_dim(d, j), out = d->layers[j].out, internal = 0;
        for (int k = 0; k < 2; k++) {
            int s = d->layers[j].src[k];
            if (s >= d->n_inputs)
                internal += d->layers[s - d->n_inputs].out;
        }
        f += 2.0 * n * in * out + 2.0 * n * internal * out;
    }
    return f;
}

static void bench_mlp(nc_backend *be, const char *key, const nc_nerf_net_config *c, int n, int reps, int first)
{
    nc_mlp_desc d;
    if (nc_mlp_desc_nerf(c, &d) != NC_OK)
        die();
    nc_mlp *m;
    if (nc_mlp_create(be, &d, n, 1, 0, &m) != NC_OK)
        die();
    nc_buf *in[2] = {NULL, NULL};
    for (int i = 0; i < d.n_inputs; i++) {
        size_t cnt = (size_t)n * d.input_dims[i];
        float *h = malloc(cnt * 4);
        nc_fill_uniform(h, cnt, 1, (uint32_t)i, -1, 1);
        if (be->buf_alloc(be, cnt * 4, &in[i]) != NC_OK || be->buf_write(in[i], 0, cnt * 4, h) != NC_OK)
            die();
        free(h);
    }
    for (int k = 0; k < d.n_outputs; k++)
        be->buf_fill0(nc_mlp_output_grad(m, k));
    double *tf = malloc(sizeof(double) * reps), *tb = malloc(sizeof(double) * reps);
    for (int r = -1; r < reps; r++) {
        double t0 = bench_now();
        if (nc_mlp_forward(m, in, n) != NC_OK || be->finish(be) != NC_OK)
            die();
        double t1 = bench_now();
        if (nc_mlp_backward(m, in, n, 0) != NC_OK || be->finish(be) != NC_OK)
            die();
        double t2 = bench_now();
        if (r >= 0) {
            tf[r] = t1 - t0;
            tb[r] = t2 - t0;
        }
    }
    qsort(tf, (size_t)reps, sizeof(double), bench_cmpd);
    qsort(tb, (size_t)reps, sizeof(double), bench_cmpd);
    double ff = nc_mlp_flops_fwd(&d, n), fb = ff + mlp_bwd_flops(&d, n);
    printf("%s  \"%s_fwd_gflops\": %.2f, \"%s_fwdbwd_gflops\": %.2f, \"%s_fwd_s\": %.5f, \"%s_fwdbwd_s\": %.5f",
           first ? "" : ",\n", key, ff / tf[reps / 2] * 1e-9, key, fb / tb[reps / 2] * 1e-9, key, tf[reps / 2], key,
           tb[reps / 2]);
    /* the spread: min and max of the runs (the rates above are of the median) */
    printf(",\n  \"%s_fwd_s_min\": %.5f, \"%s_fwd_s_max\": %.5f, \"%s_fwdbwd_s_min\": %.5f, \"%s_fwdbwd_s_max\": %.5f", key,
           tf[0], key, tf[reps - 1], key, tb[0], key, tb[reps - 1]);
    free(tf);
    free(tb);
    for (int i = 0; i < d.n_inputs; i++)
        nc_buf_release(in[i]);
    nc_mlp_destroy(m);
}

int main(int argc, char **argv)
{
    int reps = 5, rays = 1024;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--reps") && i + 1 < argc)
            reps = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--rays") && i + 1 < argc)
            rays = atoi(argv[++i]);
        else {
            fprintf(stderr, "usage: bench_throughput [--reps N] [--rays R]\n");
            return 2;
        }
    }
    if (reps < 1)
        reps = 1;
    nc_backend *be;
    if (nc_backend_open(NULL, &be) != NC_OK)
        die();
    printf("{\n  \"device\": \"%s\",\n  \"tunables\": \"%s\",\n", be->name, be->tunables);
    nc_nerf_net_config paper = {8, 256, 5, 63, 27, 1, 128, NC_ACT_RELU, 0, 0};
    nc_nerf_net_config narrow = {3, 64, 0, 63, 27, 1, 64, NC_ACT_RELU, 0, 0};
    bench_mlp(be, "mlp256", &paper, 65536, reps, 1);
    bench_mlp(be, "mlp64", &narrow, 65536, reps, 0);
    /* one paper-config iteration: 100 views of 64x64 RGBA */
    nc_nerf_config c;
    nc_nerf_config_paper(&c);
    c.n_rays = rays;
    c.random_bg = 1;
    nc_nerf *n;
    if (nc_nerf_create(be, &c, &n) != NC_OK)
        die();
    enum { NV = 100, W = 64, H = 64 };
    float *cams = calloc(NV * NC_CAM_FLOATS, 4), *img = malloc(sizeof(float) * NV * W * H * 4);
    for (int v = 0; v < NV; v++) {
        float *cm = cams + v * NC_CAM_FLOATS;
        cm[0] = cm[1] = 70.0f;
        cm[2] = cm[3] = 32.0f;
        cm[4] = 1; cm[9] = 1; cm[14] = 1; /* identity rotation */
        cm[15] = 4.0f;                    /* at z = 4 looking down -z */
    }
    nc_fill_uniform(img, (size_t)NV * W * H * 4, 2, 0, 0, 1);
    if (nc_nerf_set_data(n, cams, NV, W, H, 4, img) != NC_OK)
        die();
    double *ti = malloc(sizeof(double) * reps);
    for (int r = -1; r < reps; r++) {
        double lc, lf, t0 = bench_now();
        if (nc_nerf_train_step(n, (uint32_t)(r + 1), 5e-4f, &lc, &lf) != NC_OK)
            die();
        if (r >= 0)
            ti[r] = bench_now() - t0;
    }
    qsort(ti, (size_t)reps, sizeof(double), bench_cmpd);
    printf(",\n  \"paper_iter_rays\": %d,\n  \"paper_iter_s\": %.5f,\n  \"paper_iter_s_min\": %.5f,\n"
           "  \"paper_iter_s_max\": %.5f\n}\n",
           rays, ti[reps / 2], ti[0], ti[reps - 1]);
    free(ti);
    free(cams);
    free(img);
    nc_nerf_destroy(n);
    nc_backend_destroy(be);
    return 0;
}
