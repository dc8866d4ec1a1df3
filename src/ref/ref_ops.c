/* Scalar double-precision reference of every nerfcl op.  See ref_ops.h. */
#include "ref_ops.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "nerfcl/rng.h"

/* ---- activations ------------------------------------------------------ */
double ref_act(nc_act a, double x)
{
    if (isnan(x))
        return x;
    switch (a) {
    case NC_ACT_NONE: return x;
    case NC_ACT_RELU: return x < 0.0 ? 0.0 : x;
    case NC_ACT_SIGMOID: return 1.0 / (1.0 + exp(-x));
    case NC_ACT_SOFTPLUS: return x > 20.0 ? x : log1p(exp(x));
    case NC_ACT_EXP: return exp(x > NC_EXP_CLAMP ? (double)NC_EXP_CLAMP : x);
    }
    return x;
}

double ref_act_grad_from_y(nc_act a, double y)
{
    if (isnan(y))
        return y;
    switch (a) {
    case NC_ACT_NONE: return 1.0;
    case NC_ACT_RELU: return y > 0.0 ? 1.0 : 0.0;
    case NC_ACT_SIGMOID: return y * (1.0 - y);
    case NC_ACT_SOFTPLUS: return -expm1(-y); /* sigmoid(x) = 1 - exp(-softplus(x)) */
    /* clamped where y reached exp(clamp) as a float holds it (y may come
     * from a float buffer: exp(15) rounds down to 3269017.25 there, below
     * the double exp(15), which once let every clamped input through) */
    case NC_ACT_EXP: return y < (double)(float)exp((double)NC_EXP_CLAMP) ? y : 0.0;
    }
    return 1.0;
}

/* ---- frequency encoding ------------------------------------------------- */
/* The pi factor is float32's pi, the constant every float implementation
 * multiplies by; the reference keeps the rest in double. */
static double freq(const nc_encode_params *p, int l)
{
    return ldexp(1.0, l) * (p->use_pi ? (double)3.14159265358979323846f : 1.0);
}

/* Real spherical harmonics from their definition: associated Legendre
 * functions by the standard recurrences (Condon-Shortley phase included),
 * K_l^m = sqrt((2l+1)/(4 pi) (l-|m|)!/(l+|m|)!), sqrt(2) K cos(m phi) P_l^m
 * for m > 0, sqrt(2) K sin(|m| phi) P_l^|m| for m < 0, K P_l^0 for m = 0. */
static void ref_sh(int degree, const double *d, double *o)
{
    double n = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    double x = d[0] / n, y = d[1] / n, z = d[2] / n;
    double phi = atan2(y, x), st = sqrt(fmax(0.0, 1.0 - z * z));
    for (int l = 0; l < degree; l++)
        for (int m = -l; m <= l; m++) {
            int am = abs(m);
            /* P_am^am, then up to P_l^am */
            double pmm = 1.0;
            for (int k = 1; k <= am; k++)
                pmm *= -(2.0 * k - 1.0) * st;
            double plm = pmm;
            if (l > am) {
                double p1 = z * (2.0 * am + 1.0) * pmm, p0 = pmm;
                for (int ll = am + 2; ll <= l; ll++) {
                    double p2 = ((2.0 * ll - 1.0) * z * p1 - (ll + am - 1.0) * p0) / (ll - am);
                    p0 = p1;
                    p1 = p2;
                }
                plm = p1;
            }
            double ratio = 1.0; /* (l-am)!/(l+am)! */
            for (int k = l - am + 1; k <= l + am; k++)
                ratio /= k;
            double K = sqrt((2.0 * l + 1.0) / (4.0 * 3.14159265358979323846) * ratio);
            double v = m == 0 ? K * plm : m > 0 ? sqrt(2.0) * K * cos(m * phi) * plm : sqrt(2.0) * K * sin(am * phi) * plm;
            o[l * l + l + m] = v;
        }
}

void ref_encode_fwd(const nc_encode_params *p, const double *in, double *out)
{
    int od = nc_encode_out_dim(p);
    if (p->kind == NC_ENC_SH) {
        for (int i = 0; i < p->n; i++)
            ref_sh(p->n_freqs, in + (size_t)i * 3, out + (size_t)i * od);
        return;
    }
    for (int i = 0; i < p->n; i++) {
        const double *x = in + (size_t)i * p->dim;
        double *o = out + (size_t)i * od;
        int c = 0;
        if (p->include_input)
            for (int d = 0; d < p->dim; d++)
                o[c++] = x[d];
        for (int l = 0; l < p->n_freqs; l++) {
            for (int d = 0; d < p->dim; d++)
                o[c++] = sin(freq(p, l) * x[d]);
            for (int d = 0; d < p->dim; d++)
                o[c++] = cos(freq(p, l) * x[d]);
        }
    }
}

void ref_encode_bwd(const nc_encode_params *p, const double *in, const double *dout, double *din)
{
    int od = nc_encode_out_dim(p);
    if (p->kind == NC_ENC_SH) { /* central differences of ref_sh (step 1e-6) */
        for (int i = 0; i < p->n; i++)
            for (int d = 0; d < 3; d++) {
                double x[3], op[16], om[16], acc = 0;
                memcpy(x, in + (size_t)i * 3, sizeof x);
                x[d] += 1e-6;
                ref_sh(p->n_freqs, x, op);
                x[d] -= 2e-6;
                ref_sh(p->n_freqs, x, om);
                for (int k = 0; k < od; k++)
                    acc += dout[(size_t)i * od + k] * (op[k] - om[k]) / 2e-6;
                din[(size_t)i * 3 + d] = acc;
            }
        return;
    }
    for (int i = 0; i < p->n; i++) {
        const double *x = in + (size_t)i * p->dim;
        const double *g = dout + (size_t)i * od;
        for (int d = 0; d < p->dim; d++) {
            double acc = 0.0;
            int base = 0;
            if (p->include_input) {
                acc += g[d];
                base = p->dim;
            }
            for (int l = 0; l < p->n_freqs; l++) {
                double f = freq(p, l);
                double gs = g[base + 2 * l * p->dim + d];
                double gc = g[base + (2 * l + 1) * p->dim + d];
                acc += f * (cos(f * x[d]) * gs - sin(f * x[d]) * gc);
            }
            din[(size_t)i * p->dim + d] = acc;
        }
    }
}

/* ---- hash encoding ------------------------------------------------------------ */
/* the table slot of corner (cx, cy, cz) at level l */
static size_t ref_hash_slot(const nc_hash_params *p, int l, long cx, long cy, long cz)
{
    unsigned long long T = 1ull << p->log2_size, s = (unsigned long long)p->res[l] + 1;
    unsigned long long idx;
    if (s * s * s <= T)
        idx = (unsigned long long)cx + s * ((unsigned long long)cy + s * (unsigned long long)cz);
    else /* the primes of instant-ngp, in 32-bit unsigned arithmetic */
        idx = ((uint32_t)cx ^ (uint32_t)((uint32_t)cy * 2654435761u) ^ (uint32_t)((uint32_t)cz * 805459861u)) & (T - 1);
    return ((size_t)l * T + idx) * (size_t)p->feats;
}

/* the 8 corners' slots and trilinear weights of point x at level l */
static void ref_hash_corners(const nc_hash_params *p, int l, const double *x, size_t slot[8], double w[8])
{
    long c[3];
    double f[3];
    for (int k = 0; k < 3; k++) {
        double u = (x[k] - p->box_min[k]) / p->box_size;
        u = u < 0 ? 0 : u > 1 ? 1 : u;
        double pos = u * p->res[l];
        c[k] = (long)floor(pos);
        if (c[k] >= p->res[l]) /* u = 1: the last cell, at its far face */
            c[k] = p->res[l] - 1;
        f[k] = pos - (double)c[k];
    }
    for (int j = 0; j < 8; j++) {
        int bx = j & 1, by = j >> 1 & 1, bz = j >> 2 & 1;
        slot[j] = ref_hash_slot(p, l, c[0] + bx, c[1] + by, c[2] + bz);
        w[j] = (bx ? f[0] : 1 - f[0]) * (by ? f[1] : 1 - f[1]) * (bz ? f[2] : 1 - f[2]);
    }
}

/* level l's coarse-to-fine weight (backend.h, 1b): 1 unless c2f > 0 */
static double ref_level_w(const nc_hash_params *p, int l)
{
    if (!(p->c2f > 0))
        return 1;
    double a = (double)p->c2f - l;
    a = a < 0 ? 0 : a > 1 ? 1 : a;
    return (1 - cos(3.14159265358979323846 * a)) / 2;
}

void ref_hash_fwd(const nc_hash_params *p, const double *x, const double *table, double *out)
{
    int od = p->levels * p->feats;
    for (int i = 0; i < p->n; i++)
        for (int l = 0; l < p->levels; l++) {
            size_t slot[8];
            double w[8];
            ref_hash_corners(p, l, x + 3 * (size_t)i, slot, w);
            for (int f = 0; f < p->feats; f++) {
                double acc = 0;
                for (int j = 0; j < 8; j++)
                    acc += w[j] * table[slot[j] + f];
                out[(size_t)i * od + l * p->feats + f] = ref_level_w(p, l) * acc;
            }
        }
}

/* dx (+)= the derivative of the interpolation: per level, per corner, the
 * corner's features dotted with dout times the weight's derivative in each
 * fraction, times res / box_size; 0 along an axis outside the box */
void ref_hash_dx(const nc_hash_params *p, const double *x, const double *table, const double *dout, double *dx)
{
    int od = p->levels * p->feats;
    for (int i = 0; i < p->n; i++) {
        double g[3] = {0, 0, 0};
        for (int l = 0; l < p->levels; l++) {
            size_t slot[8];
            double w[8], f[3];
            long c[3];
            ref_hash_corners(p, l, x + 3 * (size_t)i, slot, w);
            for (int k = 0; k < 3; k++) { /* the fractions again, as ref_hash_corners makes them */
                double u = (x[3 * (size_t)i + k] - p->box_min[k]) / p->box_size;
                u = u < 0 ? 0 : u > 1 ? 1 : u;
                double pos = u * p->res[l];
                c[k] = (long)floor(pos);
                if (c[k] >= p->res[l])
                    c[k] = p->res[l] - 1;
                f[k] = pos - (double)c[k];
            }
            for (int j = 0; j < 8; j++) {
                int b[3] = {j & 1, j >> 1 & 1, j >> 2 & 1};
                double dot = 0;
                for (int q = 0; q < p->feats; q++)
                    dot += dout[(size_t)i * od + l * p->feats + q] * table[slot[j] + q];
                for (int k = 0; k < 3; k++) {
                    double dw = b[k] ? 1 : -1; /* d/df_k of the product of the three factors */
                    for (int m = 0; m < 3; m++)
                        if (m != k)
                            dw *= b[m] ? f[m] : 1 - f[m];
                    g[k] += ref_level_w(p, l) * dot * dw * p->res[l] / p->box_size;
                }
            }
        }
        for (int k = 0; k < 3; k++) {
            double u = (x[3 * (size_t)i + k] - p->box_min[k]) / p->box_size;
            double v = u >= 0 && u <= 1 ? g[k] : 0;
            dx[3 * (size_t)i + k] = p->accum ? dx[3 * (size_t)i + k] + v : v;
        }
    }
}

/* dtable (+)= the transposed interpolation; any contribution that is not
 * finite or not below 2^22 in magnitude makes all of dtable NaN (the
 * kernels' fixed-point policy) */
void ref_hash_bwd(const nc_hash_params *p, const double *x, const double *dout, double *dtable)
{
    size_t nt = nc_hash_table_floats(p);
    int od = p->levels * p->feats, bad = 0;
    if (!p->accum)
        for (size_t e = 0; e < nt; e++)
            dtable[e] = 0;
    for (int i = 0; i < p->n; i++)
        for (int l = 0; l < p->levels; l++) {
            size_t slot[8];
            double w[8];
            ref_hash_corners(p, l, x + 3 * (size_t)i, slot, w);
            for (int f = 0; f < p->feats; f++)
                for (int j = 0; j < 8; j++) {
                    double v = ref_level_w(p, l) * w[j] * dout[(size_t)i * od + l * p->feats + f];
                    if (!(fabs(v) < 4194304.0))
                        bad = 1;
                    dtable[slot[j] + f] += v;
                }
        }
    if (bad)
        for (size_t e = 0; e < nt; e++)
            dtable[e] = NAN;
}

/* ---- occupancy grid and marching ----------------------------------------------- */
void ref_occ_points(const nc_occ_points_params *p, double *xyz)
{
    double cell = (double)p->box_size / p->G;
    for (int q = 0; q < p->n_cells; q++) {
        long c = (long)p->first_cell + q;
        long idx[3] = {c % p->G, c / p->G % p->G, c / ((long)p->G * p->G)};
        for (int a = 0; a < 3; a++) {
            double u = p->jitter ? nc_rng_uniform(p->seed, (uint32_t)c, (uint32_t)a, NC_RNG_OCC, p->step) - 0.5 : 0.0;
            xyz[3 * (size_t)q + a] = p->box_min[a] + (idx[a] + 0.5 + u) * cell;
        }
    }
}

/* contracted space: a cell whose centre lies at contracted radius rho in
 * (1, 2) is marched in steps (1 / (2 - rho))^2 times longer than inside
 * the ball, so its threshold is that much lower */
void ref_occ_update(const nc_occ_update_params *p, const double *sigma, double *density, int32_t *occ)
{
    for (int q = 0; q < p->n_cells; q++) {
        size_t c = (size_t)p->first_cell + q;
        double d = density[c] < 0 ? sigma[q] : fmax(density[c] * p->decay, sigma[q]), thr = p->threshold;
        if (p->contract) {
            long idx[3] = {(long)(c % p->G), (long)(c / p->G % p->G), (long)(c / ((size_t)p->G * p->G))};
            double rho = 0;
            for (int a = 0; a < 3; a++) {
                double x = p->box_min[a] + (idx[a] + 0.5) * ((double)p->box_size / p->G);
                rho = p->contract == 2 ? rho + x * x : fmax(rho, fabs(x));
            }
            rho = p->contract == 2 ? sqrt(rho) : rho;
            if (rho > 1 && rho < 2)
                thr *= (2 - rho) * (2 - rho);
        }
        density[c] = d;
        occ[c] = d > thr;
    }
}


/* From the definition (backend.h, 9), in double: step k sits at
 * t_k = near + (k + o) dt while t_k < far; it is a sample when the point
 * o + t_k d lies in the box and its cell (floor of (x - box_min) G / size per
 * axis) is occupied; a ray stops at max_samples samples.  In double a point
 * within float rounding of a cell face may take the other cell than the
 * float kernel: the op test keeps its rays clear of faces (op_desc.c).
 * Contracted: candidate k at the stratified depth of s = (k + o) / n_cand
 * (mode 2), its cell that of the contracted point. */
void ref_march(const nc_march_params *p, const float *o, const float *d, const float *near, const float *far,
               const int32_t *occ, const int32_t *start, int32_t *count, int32_t *visited, double *t, double *delta)
{
    for (int r = 0; r < p->n_rays; r++) {
        double off = p->jitter ? (double)nc_rng_uniform(p->seed, (uint32_t)r, 0, NC_RNG_MARCH, p->step) : 0.5;
        int samples = 0, k;
        for (k = 0; samples < p->max_samples && (!p->contract || k < p->n_cand); k++) {
            double tk = p->contract ? ref_depth_at(2, near[r], far[r], (k + off) / p->n_cand)
                                    : (double)near[r] + (k + off) * (double)p->dt;
            if (!(tk < (double)far[r]))
                break;
            long idx[3];
            int in_box = 1;
            double x[3];
            for (int a = 0; a < 3; a++)
                x[a] = (double)o[3 * r + a] + tk * (double)d[3 * r + a];
            if (p->contract) { /* the point as the net sees it */
                nc_contract_params cp = {1, p->contract == 2 ? 2 : 0};
                double y[3];
                ref_contract_fwd(&cp, x, y);
                memcpy(x, y, sizeof y);
            }
            for (int a = 0; a < 3; a++) {
                double u = floor((x[a] - (double)p->box_min[a]) * (double)p->cell_scale);
                if (!(u >= 0 && u < p->G))
                    in_box = 0;
                idx[a] = in_box ? (long)u : 0;
            }
            if (!in_box || !occ[idx[0] + p->G * (idx[1] + (long)p->G * idx[2])])
                continue;
            if (p->write) {
                t[start[r] + samples] = tk;
                delta[start[r] + samples] =
                    !p->contract ? p->dt
                    : k + 1 < p->n_cand ? ref_depth_at(2, near[r], far[r], (k + 1 + off) / p->n_cand) - tk
                                        : p->last_delta;
            }
            samples++;
        }
        if (!p->write) {
            count[r] = samples;
            if (visited)
                visited[r] = k;
        }
    }
}

/* ---- linear --------------------------------------------------------------- */
void ref_linear_fwd(const nc_linear_params *p, const double *x1, const double *x2,
                    const double *w, const double *b, double *y)
{
    int K = p->k1 + p->k2;
    for (int n = 0; n < p->n; n++)
        for (int o = 0; o < p->out; o++) {
            double acc = b ? b[o] : 0.0;
            for (int k = 0; k < p->k1; k++)
                acc += x1[(size_t)n * p->k1 + k] * w[(size_t)o * K + k];
            for (int k = 0; k < p->k2; k++)
                acc += x2[(size_t)n * p->k2 + k] * w[(size_t)o * K + p->k1 + k];
            y[(size_t)n * p->out + o] = ref_act(p->act, acc);
        }
}

void ref_linear_bwd(const nc_linear_params *p, const double *x1, const double *x2,
                    const double *w, const double *y, const double *dy, double *dz, double *dx1,
                    double *dx2, double *dw, double *db, int accum_dx1, int accum_dx2,
                    int accum_dw, const ref_linear_bwd_opts *opt)
{
    int K = p->k1 + p->k2;
    size_t NO = (size_t)p->n * p->out;
    for (size_t i = 0; i < NO; i++)
        dz[i] = opt && opt->dy_is_dz ? dy[i] : dy[i] * ref_act_grad_from_y(p->act, y[i]);
    /* with an epilogue the product is formed apart, then masked and added */
    double *t1 = NULL, *t2 = NULL, *save1 = dx1, *save2 = dx2;
    int acc1 = accum_dx1, acc2 = accum_dx2;
    if (opt && opt->dx_y[0] && dx1) {
        t1 = calloc((size_t)p->n * p->k1 + 1, sizeof *t1);
        dx1 = t1;
        accum_dx1 = 0;
    }
    if (opt && opt->dx_y[1] && dx2) {
        t2 = calloc((size_t)p->n * p->k2 + 1, sizeof *t2);
        dx2 = t2;
        accum_dx2 = 0;
    }
    /* loops ordered n, o, k so every array is walked in memory order */
    if (dx1 && !accum_dx1)
        memset(dx1, 0, (size_t)p->n * p->k1 * sizeof *dx1);
    if (dx2 && !accum_dx2)
        memset(dx2, 0, (size_t)p->n * p->k2 * sizeof *dx2);
    if (!accum_dw) {
        memset(dw, 0, (size_t)p->out * K * sizeof *dw);
        if (db)
            memset(db, 0, (size_t)p->out * sizeof *db);
    }
    for (int n = 0; n < p->n; n++)
        for (int o = 0; o < p->out; o++) {
            double g = dz[(size_t)n * p->out + o];
            const double *wr = w + (size_t)o * K;
            double *dwr = dw + (size_t)o * K;
            for (int k = 0; k < p->k1; k++) {
                if (dx1)
                    dx1[(size_t)n * p->k1 + k] += g * wr[k];
                dwr[k] += g * x1[(size_t)n * p->k1 + k];
            }
            for (int k = 0; k < p->k2; k++) {
                if (dx2)
                    dx2[(size_t)n * p->k2 + k] += g * wr[p->k1 + k];
                dwr[p->k1 + k] += g * x2[(size_t)n * p->k2 + k];
            }
            if (db)
                db[o] += g;
        }
    if (t1) {
        for (size_t i = 0; i < (size_t)p->n * p->k1; i++) {
            double v = t1[i] * ref_act_grad_from_y(opt->dx_act[0], opt->dx_y[0][i]);
            save1[i] = acc1 ? save1[i] + v : v;
        }
        free(t1);
    }
    if (t2) {
        for (size_t i = 0; i < (size_t)p->n * p->k2; i++) {
            double v = t2[i] * ref_act_grad_from_y(opt->dx_act[1], opt->dx_y[1][i]);
            save2[i] = acc2 ? save2[i] + v : v;
        }
        free(t2);
    }
}

/* ---- rays ---------------------------------------------------------------- */
void ref_distort(const double *k, double u, double v, double *ud, double *vd)
{
    double r2 = u * u + v * v;
    double R = (1 + k[0] * r2 + k[1] * r2 * r2 + k[4] * r2 * r2 * r2) /
               (1 + k[5] * r2 + k[6] * r2 * r2 + k[7] * r2 * r2 * r2);
    *ud = u * R + 2 * k[2] * u * v + k[3] * (r2 + 2 * u * u);
    *vd = v * R + 2 * k[3] * u * v + k[2] * (r2 + 2 * v * v);
}

/* as COLMAP's IterativeUndistortion: Newton with a central-difference
 * Jacobian until the step is below 1e-12 (at most 100 steps) */
void ref_undistort(const double *k, double ud, double vd, double *u_out, double *v_out)
{
    double u = ud, v = vd;
    for (int it = 0; it < 100; it++) {
        double hu = 1e-7 * fmax(1.0, fabs(u)), hv = 1e-7 * fmax(1.0, fabs(v));
        double f0u, f0v, a1, a2, b1, b2, c1, c2, d1, d2;
        ref_distort(k, u, v, &f0u, &f0v);
        ref_distort(k, u + hu, v, &a1, &a2);
        ref_distort(k, u - hu, v, &b1, &b2);
        ref_distort(k, u, v + hv, &c1, &c2);
        ref_distort(k, u, v - hv, &d1, &d2);
        double J00 = (a1 - b1) / (2 * hu), J10 = (a2 - b2) / (2 * hu);
        double J01 = (c1 - d1) / (2 * hv), J11 = (c2 - d2) / (2 * hv);
        double fu = f0u - ud, fv = f0v - vd, det = J00 * J11 - J01 * J10;
        if (det == 0)
            break;
        double su = (J11 * fu - J01 * fv) / det, sv = (J00 * fv - J10 * fu) / det;
        u -= su;
        v -= sv;
        if (su * su + sv * sv < 1e-24)
            break;
    }
    *u_out = u;
    *v_out = v;
}

/* one ray through pixel (px, py) of camera c: origin, direction (NDC ones
 * when p->ndc_near > 0) and the unit world view direction */
void ref_ray_one(const nc_rays_params *p, const double *c, uint32_t px, uint32_t py, double o[3], double d[3],
                 double viewdir[3])
{
    double dc[3] = {((double)px + p->pixel_offset - c[2]) / c[0], ((double)py + p->pixel_offset - c[3]) / c[1],
                    -1.0};
    if (c[16] != 0)
        ref_undistort(c + 17, dc[0], dc[1], &dc[0], &dc[1]);
    dc[1] = -dc[1];
    const double *m = c + 4; /* 3x4 row-major */
    for (int i = 0; i < 3; i++) {
        d[i] = m[i * 4 + 0] * dc[0] + m[i * 4 + 1] * dc[1] + m[i * 4 + 2] * dc[2];
        o[i] = m[i * 4 + 3];
    }
    double len = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    for (int i = 0; i < 3; i++)
        viewdir[i] = d[i] / len;
    if (p->ndc_near > 0) { /* the paper's ndc_rays, as written there */
        double n = p->ndc_near, sx = 2.0 * c[0] / p->img_w, sy = 2.0 * c[1] / p->img_h;
        double t = -(n + o[2]) / d[2];
        double oo[3] = {o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]};
        o[0] = -sx * oo[0] / oo[2];
        o[1] = -sy * oo[1] / oo[2];
        o[2] = 1.0 + 2.0 * n / oo[2];
        double d0 = -sx * (d[0] / d[2] - oo[0] / oo[2]), d1 = -sy * (d[1] / d[2] - oo[1] / oo[2]);
        d[2] = -2.0 * n / oo[2];
        d[0] = d0;
        d[1] = d1;
    }
}

void ref_rays(const nc_rays_params *p, const double *cams, const uint32_t *pix_in,
              double *origins, double *dirs, double *near, double *far, uint32_t *pix_out, double *viewdir)
{
    uint32_t per_cam = (uint32_t)p->img_w * (uint32_t)p->img_h;
    for (int r = 0; r < p->n_rays; r++) {
        uint32_t id;
        if (p->mode == NC_PIX_LIST)
            id = pix_in[r];
        else if (p->mode == NC_PIX_RANGE)
            id = p->first + (uint32_t)r;
        else {
            nc_philox_out o = nc_philox4x32_10((uint32_t)r, 0, NC_RNG_PIXEL, p->step, (uint32_t)p->seed,
                                               (uint32_t)(p->seed >> 32));
            /* a window given: its pixels; else a centred crop, or all */
            uint32_t cw = (uint32_t)p->img_w, ch = (uint32_t)p->img_h, x0 = 0, y0 = 0;
            if (p->win[2] > 0) {
                x0 = (uint32_t)p->win[0];
                y0 = (uint32_t)p->win[1];
                cw = (uint32_t)p->win[2];
                ch = (uint32_t)p->win[3];
            } else if (p->crop > 0.0f && p->crop < 1.0f) {
                cw = (uint32_t)(p->img_w * p->crop);
                ch = (uint32_t)(p->img_h * p->crop);
                cw = cw ? cw : 1;
                ch = ch ? ch : 1;
                x0 = ((uint32_t)p->img_w - cw) / 2;
                y0 = ((uint32_t)p->img_h - ch) / 2;
            }
            uint32_t x = x0 + o.v[1] % cw, y = y0 + o.v[2] % ch;
            id = (o.v[0] % (uint32_t)p->n_cams) * per_cam + y * (uint32_t)p->img_w + x;
        }
        uint32_t cam = id / per_cam, rem = id % per_cam;
        uint32_t py = rem / (uint32_t)p->img_w, px = rem % (uint32_t)p->img_w;
        double o[3], d[3], vd[3];
        ref_ray_one(p, cams + (size_t)cam * NC_CAM_FLOATS, px, py, o, d, vd);
        for (int i = 0; i < 3; i++) {
            origins[r * 3 + i] = o[i];
            dirs[r * 3 + i] = d[i];
            if (viewdir)
                viewdir[r * 3 + i] = vd[i];
        }
        near[r] = p->ndc_near > 0 ? 0.0 : p->near;
        far[r] = p->ndc_near > 0 ? 1.0 : p->far;
        pix_out[r] = id;
    }
}

/* the rays' backward: each camera number's derivative by central
 * differences of ref_ray_one (a step of 1e-6 of the number's size, at least
 * 1e-6), the gradients of the rays' outputs dotted with it, summed per
 * camera; an independent route from the kernel's chain rule */
void ref_rays_bwd(const nc_rays_params *p, const double *cams, const uint32_t *pix, const double *g_o,
                  const double *g_d, const double *g_v, double *g_cams)
{
    uint32_t per_cam = (uint32_t)p->img_w * (uint32_t)p->img_h;
    for (size_t i = 0; i < (size_t)p->n_cams * NC_CAM_FLOATS; i++)
        if (!p->accum)
            g_cams[i] = 0;
    for (int r = 0; r < p->n_rays; r++) {
        uint32_t cam = pix[r] / per_cam, rem = pix[r] % per_cam;
        uint32_t py = rem / (uint32_t)p->img_w, px = rem % (uint32_t)p->img_w;
        double c[NC_CAM_FLOATS];
        memcpy(c, cams + (size_t)cam * NC_CAM_FLOATS, sizeof c);
        for (int k = 0; k < 16; k++) {
            double h = 1e-6 * fmax(1.0, fabs(c[k])), keep = c[k];
            double op[3], dp[3], vp[3], om[3], dm[3], vm[3];
            c[k] = keep + h;
            ref_ray_one(p, c, px, py, op, dp, vp);
            c[k] = keep - h;
            ref_ray_one(p, c, px, py, om, dm, vm);
            c[k] = keep;
            double s = 0;
            for (int i = 0; i < 3; i++) {
                s += g_o[3 * r + i] * (op[i] - om[i]) / (2 * h) + g_d[3 * r + i] * (dp[i] - dm[i]) / (2 * h);
                if (g_v)
                    s += g_v[3 * r + i] * (vp[i] - vm[i]) / (2 * h);
            }
            g_cams[(size_t)cam * NC_CAM_FLOATS + k] += s; /* onto 0, or the old values (accum) */
        }
    }
}

/* ---- camera corrections ---------------------------------------------------- */
/* exp(w) as the rotation about w / |w| by |w| (axis-angle, Rodrigues) */
static void ref_rotation(const double *w, double E[3][3])
{
    double t = sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
    double k[3] = {1, 0, 0};
    if (t > 0)
        for (int i = 0; i < 3; i++)
            k[i] = w[i] / t;
    double c = cos(t), s = sin(t);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            E[i][j] = (i == j ? c : 0) + (1 - c) * k[i] * k[j];
    E[0][1] -= s * k[2], E[0][2] += s * k[1];
    E[1][0] += s * k[2], E[1][2] -= s * k[0];
    E[2][0] -= s * k[1], E[2][1] += s * k[0];
}

void ref_cam_correct_fwd(const nc_cam_correct_params *p, const double *base, const double *corr, double *cams)
{
    for (int c = 0; c < p->n_cams; c++) {
        const double *b = base + (size_t)c * NC_CAM_FLOATS, *w = corr + (size_t)c * NC_CORR_FLOATS;
        double *o = cams + (size_t)c * NC_CAM_FLOATS, E[3][3];
        ref_rotation(w, E);
        /* the dolly (camera 0's u, shared focal only): the centre scaled by
         * e^(m u) about the pivot, the focal by the same factor */
        double m = p->shared_focal && p->dolly_rate > 0 ? (double)p->dolly_rate : 0.0;
        double e = exp((double)p->focal_rate * (p->shared_focal ? corr[6] : w[6]) + m * corr[7]), d = exp(m * corr[7]);
        for (int k = 0; k < NC_CAM_FLOATS; k++)
            o[k] = b[k];
        o[0] = b[0] * e;
        o[1] = b[1] * e;
        for (int i = 0; i < 3; i++) { /* rows of E times the 3x3 of the base */
            for (int j = 0; j < 3; j++) {
                o[4 + 4 * i + j] = 0;
                for (int m = 0; m < 3; m++)
                    o[4 + 4 * i + j] += E[i][m] * b[4 + 4 * m + j];
            }
            double ctr = b[4 + 4 * i + 3];
            o[4 + 4 * i + 3] = (m > 0 ? p->pivot[i] + d * (ctr - p->pivot[i]) : ctr) + w[3 + i];
        }
    }
}

/* central differences of the forward in every correction number (step
 * 1e-6), dotted with the corrected cameras' gradients */
void ref_cam_correct_bwd(const nc_cam_correct_params *p, const double *base, const double *corr, const double *g_cams,
                         double *g_corr)
{
    size_t nc = (size_t)p->n_cams * NC_CORR_FLOATS, ncam = (size_t)p->n_cams * NC_CAM_FLOATS;
    double *w = malloc(sizeof(double) * nc), *cp = malloc(sizeof(double) * ncam), *cm = malloc(sizeof(double) * ncam);
    memcpy(w, corr, sizeof(double) * nc);
    for (size_t k = 0; k < nc; k++) {
        g_corr[k] = 0;
        int dolly = p->shared_focal && p->dolly_rate > 0;
        if ((k % NC_CORR_FLOATS == 7 && !(dolly && k == 7)) || (p->shared_focal && k % NC_CORR_FLOATS == 6 && k != 6))
            continue; /* unused; a shared focal and the dolly are camera 0's */
        double h = 1e-6, keep = w[k];
        w[k] = keep + h;
        ref_cam_correct_fwd(p, base, w, cp);
        w[k] = keep - h;
        ref_cam_correct_fwd(p, base, w, cm);
        w[k] = keep;
        for (size_t i = 0; i < ncam; i++)
            g_corr[k] += g_cams[i] * (cp[i] - cm[i]) / (2 * h);
        g_corr[k] += p->l2 * w[k]; /* d/dw of l2/2 |w|^2 */
    }
    free(w);
    free(cp);
    free(cm);
}

/* ---- stratified sampling ------------------------------------------------- */
/* mode 2: s uniform in g(t), g(t) = t/2 for t < 1 and 1 - 1/(2t) beyond (linear in
 * depth up to 1, in disparity after), inverted piece by piece */
double ref_depth_at(int lindisp, double near, double far, double s)
{
    if (lindisp == 2) {
        double gn = near < 1 ? near / 2 : 1 - 1 / (2 * near), gf = far < 1 ? far / 2 : 1 - 1 / (2 * far);
        double g = gn + s * (gf - gn);
        return g < 0.5 ? 2 * g : 1 / (2 * (1 - g));
    }
    if (lindisp)
        return 1.0 / (1.0 / near * (1.0 - s) + 1.0 / far * s);
    return near * (1.0 - s) + far * s;
}

void ref_sample(const nc_sample_params *p, const double *near, const double *far, double *t,
                double *delta, int32_t *start, int32_t *count)
{
    int N = p->n_samples;
    for (int r = 0; r < p->n_rays; r++) {
        for (int i = 0; i < N; i++) {
            double u = p->deterministic
                           ? 0.5
                           : nc_rng_uniform(p->seed, (uint32_t)r, (uint32_t)i, NC_RNG_STRATIFIED,
                                            p->step);
            t[(size_t)r * N + i] = ref_depth_at(p->lindisp, near[r], far[r], (i + u) / N);
        }
        for (int i = 0; i < N; i++)
            delta[(size_t)r * N + i] =
                i + 1 < N ? t[(size_t)r * N + i + 1] - t[(size_t)r * N + i] : p->last_delta;
        start[r] = r * N;
        count[r] = N;
    }
}

void ref_points(const nc_points_params *p, const double *origins, const double *dirs,
                const int32_t *start, const int32_t *count, const double *t, double *xyz,
                double *viewdir, const double *ray_viewdir)
{
    for (int r = 0; r < p->n_rays; r++) {
        const double *o = origins + r * 3, *d = dirs + r * 3;
        double len = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        for (int s = start[r]; s < start[r] + count[r]; s++)
            for (int i = 0; i < 3; i++) {
                xyz[(size_t)s * 3 + i] = o[i] + t[s] * d[i];
                viewdir[(size_t)s * 3 + i] = ray_viewdir ? ray_viewdir[r * 3 + i] : d[i] / len;
            }
    }
}

/* the points' backward: central differences of ref_points in every origin,
 * direction and ray view direction number (step 1e-6), dotted with the
 * samples' gradients */
void ref_points_bwd(const nc_points_bwd_params *p, const double *dirs, const int32_t *start, const int32_t *count,
                    const double *t, const double *g_xyz, const double *g_viewdir, const double *ray_viewdir,
                    double *g_origins, double *g_dirs, double *g_ray_viewdir)
{
    nc_points_params pp = {1};
    for (int r = 0; r < p->n_rays; r++) {
        int n = count[r], s0 = start[r];
        double o[3] = {0, 0, 0}, d[3], rv[3] = {0, 0, 0};
        memcpy(d, dirs + 3 * r, sizeof d);
        if (ray_viewdir)
            memcpy(rv, ray_viewdir + 3 * r, sizeof rv);
        double *xp = malloc(sizeof(double) * 3 * (n + 1)), *vp = malloc(sizeof(double) * 3 * (n + 1));
        double *xm = malloc(sizeof(double) * 3 * (n + 1)), *vm = malloc(sizeof(double) * 3 * (n + 1));
        int32_t st0 = 0, cn = n;
        double *vars[3] = {o, d, rv}, *outs[3] = {g_origins, g_dirs, g_ray_viewdir};
        for (int v = 0; v < 3; v++) {
            if (v == 2 && (!ray_viewdir || !g_ray_viewdir))
                continue;
            for (int i = 0; i < 3; i++) {
                double h = 1e-6, keep = vars[v][i], g = 0;
                vars[v][i] = keep + h;
                ref_points(&pp, o, d, &st0, &cn, t + s0, xp, vp, ray_viewdir ? rv : NULL);
                vars[v][i] = keep - h;
                ref_points(&pp, o, d, &st0, &cn, t + s0, xm, vm, ray_viewdir ? rv : NULL);
                vars[v][i] = keep;
                for (int k = 0; k < 3 * n; k++) {
                    g += g_xyz[3 * (size_t)s0 + k] * (xp[k] - xm[k]) / (2 * h);
                    if (g_viewdir)
                        g += g_viewdir[3 * (size_t)s0 + k] * (vp[k] - vm[k]) / (2 * h);
                }
                outs[v][3 * r + i] = p->accum ? outs[v][3 * r + i] + g : g;
            }
        }
        free(xp);
        free(vp);
        free(xm);
        free(vm);
    }
}

/* ---- compositing ------------------------------------------------------------ */
static double tau_of(double sigma, double delta)
{
    if (isnan(sigma) || isnan(delta))
        return NAN;
    if (sigma == 0.0 || delta == 0.0)
        return 0.0;
    return sigma * delta;
}

static const double *bg_of(const nc_composite_params *p, const double *bg, int r, double tmp[3])
{
    if (bg)
        return bg + (size_t)r * 3;
    for (int i = 0; i < 3; i++)
        tmp[i] = p->bg[i];
    return tmp;
}

/* One ray's weights from the definitions (backend.h, 5): T_i =
 * exp(-(tau_0 + .. + tau_{i-1})), alpha_i = 1 - exp(-tau_i), w_i = T_i alpha_i,
 * and w_i = 0 from the first sample with T_i < t_eps on (dead[i] = 1).
 * T has n + 1 entries (T[n]: after the last sample). */
static void ray_weights(const nc_composite_params *p, const double *sigma, const double *delta, int n, double *T,
                        double *w, int *dead)
{
    double sum = 0.0;
    int ended = 0;
    for (int i = 0; i <= n; i++) {
        T[i] = exp(-sum);
        if (i == n)
            break;
        double tau = tau_of(sigma[i], delta[i]);
        ended |= p->t_eps > 0 && T[i] < p->t_eps;
        dead[i] = ended;
        w[i] = ended ? 0.0 : T[i] * -expm1(-tau);
        sum += tau;
    }
}

static int max_count(const int32_t *count, int n_rays)
{
    int m = 0;
    for (int r = 0; r < n_rays; r++)
        m = count[r] > m ? count[r] : m;
    return m;
}

void ref_composite_fwd(const nc_composite_params *p, const int32_t *start, const int32_t *count,
                       const double *sigma, const double *rgb, const double *delta,
                       const double *t, const double *bg, double *out_rgb, double *out_acc,
                       double *out_depth, double *weights, int32_t *live)
{
    int m = max_count(count, p->n_rays);
    double *T = malloc(sizeof(double) * (m + 1));
    int *dead = malloc(sizeof(int) * (m + 1));
    for (int r = 0; r < p->n_rays; r++) {
        int s0 = start[r], n = count[r];
        ray_weights(p, sigma + s0, delta + s0, n, T, weights + s0, dead);
        if (live) { /* the samples not dead (they come first) */
            live[r] = 0;
            for (int i = 0; i < n; i++)
                live[r] += !dead[i];
        }
        double acc = 0.0, depth = 0.0;
        for (int i = 0; i < n; i++) {
            acc += weights[s0 + i];
            depth += weights[s0 + i] * t[s0 + i];
        }
        double tmp[3];
        const double *b = bg_of(p, bg, r, tmp);
        for (int ch = 0; ch < 3; ch++) {
            double c = 0.0;
            for (int i = 0; i < n; i++)
                c += weights[s0 + i] * rgb[(size_t)(s0 + i) * 3 + ch];
            out_rgb[(size_t)r * 3 + ch] = c + (1.0 - acc) * b[ch];
        }
        out_acc[r] = acc;
        out_depth[r] = depth;
    }
    free(T);
    free(dead);
}

/* The composite continued over one segment of each ray (backend.h, state):
 * the ray so far is state[8 r ..] = {sum of tau, colour (3), acc, depth,
 * alive, live samples}; each of the segment's samples from the definitions
 * (T_i = exp(-sum of the taus before it), dead from the first T_i < t_eps on). */
void ref_composite_fwd_state(const nc_composite_params *p, const int32_t *start, const int32_t *count,
                             const double *sigma, const double *rgb, const double *delta, const double *t,
                             const double *bg, double *out_rgb, double *out_acc, double *out_depth,
                             double *weights, int32_t *live, double *state)
{
    for (int r = 0; r < p->n_rays; r++) {
        double *st = state + (size_t)r * 8;
        double sum = 0.0, col[3] = {0.0, 0.0, 0.0}, acc = 0.0, depth = 0.0, n_live = 0.0;
        int alive = 1;
        if (p->resume) {
            sum = st[0];
            for (int ch = 0; ch < 3; ch++)
                col[ch] = st[1 + ch];
            acc = st[4];
            depth = st[5];
            alive = st[6] != 0.0;
            n_live = st[7];
        }
        for (int i = 0; i < count[r]; i++) {
            size_t s = (size_t)start[r] + (size_t)i;
            double T = exp(-sum), tau = tau_of(sigma[s], delta[s]);
            if (p->t_eps > 0 && T < p->t_eps)
                alive = 0;
            double w = alive ? T * -expm1(-tau) : 0.0;
            weights[s] = w;
            n_live += alive;
            acc += w;
            depth += w * t[s];
            for (int ch = 0; ch < 3; ch++)
                col[ch] += w * rgb[3 * s + ch];
            sum += tau;
        }
        double tmp[3];
        const double *b = bg_of(p, bg, r, tmp);
        for (int ch = 0; ch < 3; ch++)
            out_rgb[(size_t)r * 3 + ch] = col[ch] + (1.0 - acc) * b[ch];
        out_acc[r] = acc;
        out_depth[r] = depth;
        if (live)
            live[r] = (int32_t)n_live;
        st[0] = sum;
        for (int ch = 0; ch < 3; ch++)
            st[1 + ch] = col[ch];
        st[4] = acc;
        st[5] = depth;
        st[6] = alive && !(p->t_eps > 0 && exp(-sum) < p->t_eps);
        st[7] = n_live;
    }
}

void ref_gather_rows(const nc_gather_rows_params *p, const int32_t *rows, const double *src, double *dst)
{
    for (int i = 0; i < p->n_rows; i++)
        for (int c = 0; c < p->width; c++)
            dst[(size_t)i * p->width + c] = src[(size_t)rows[i] * p->width + c];
}

/* The loss through a ray is L = sum_i w_i v_i with v_i = g.c_i + g_acc +
 * g_depth t_i - g.bg (rgb = sum w c + (1 - sum w) bg).  w_i depends on tau_k
 * for k <= i: dw_k/dtau_k = T_k exp(-tau_k) = T_{k+1}, and for i > k
 * dw_i/dtau_k = -w_i (T_i holds exp(-tau_k)), so
 * dL/dtau_k = T_{k+1} v_k - sum_{i>k} w_i v_i, summed here term by term
 * (O(n^2) a ray); dL/dsigma_k = delta_k dL/dtau_k (0 where dL/dtau_k is 0, so
 * an infinite delta that carries no gradient gives 0, not NaN); terminated
 * samples get 0.  dL/dc_i = w_i g. */
void ref_composite_bwd(const nc_composite_params *p, const int32_t *start, const int32_t *count,
                       const double *sigma, const double *rgb, const double *delta,
                       const double *t, const double *bg, const double *g_rgb,
                       const double *g_acc, const double *g_depth, double *d_sigma,
                       double *d_rgb)
{
    int m = max_count(count, p->n_rays);
    double *T = malloc(sizeof(double) * (m + 1)), *w = malloc(sizeof(double) * (m + 1));
    double *v = malloc(sizeof(double) * (m + 1));
    int *dead = malloc(sizeof(int) * (m + 1));
    for (int r = 0; r < p->n_rays; r++) {
        int s0 = start[r], n = count[r];
        ray_weights(p, sigma + s0, delta + s0, n, T, w, dead);
        double tmp[3];
        const double *b = bg_of(p, bg, r, tmp);
        const double *g = g_rgb + (size_t)r * 3;
        for (int i = 0; i < n; i++) {
            const double *c = rgb + (size_t)(s0 + i) * 3;
            v[i] = g[0] * (c[0] - b[0]) + g[1] * (c[1] - b[1]) + g[2] * (c[2] - b[2]) + (g_acc ? g_acc[r] : 0.0) +
                   (g_depth ? g_depth[r] * t[s0 + i] : 0.0);
        }
        for (int k = 0; k < n; k++) {
            for (int ch = 0; ch < 3; ch++)
                d_rgb[(size_t)(s0 + k) * 3 + ch] = w[k] * g[ch];
            if (dead[k]) {
                d_sigma[s0 + k] = 0.0;
                continue;
            }
            double dtau = T[k + 1] * v[k];
            for (int i = k + 1; i < n; i++)
                dtau -= w[i] * v[i];
            d_sigma[s0 + k] = dtau == 0.0 ? 0.0 : dtau * delta[s0 + k];
        }
    }
    free(T);
    free(w);
    free(v);
    free(dead);
}

/* ---- inverse-CDF resampling ------------------------------------------------ */
/* searchsorted(a[0..n-1], x, side='right'): the number of entries <= x
 * (a nondecreasing), by bisection */
static int searchsorted_right(const double *a, int n, double x)
{
    int lo = 0, hi = n;
    while (lo < hi) {
        int mid = lo + (hi - lo) / 2;
        if (a[mid] <= x)
            lo = mid + 1;
        else
            hi = mid;
    }
    return lo;
}

/* The released code's sample_pdf step by step (bins = midpoints of the
 * coarse depths, weights[1:-1] + 1e-5, pdf, cdf = [0, cumsum(pdf)],
 * searchsorted right, below/above clamped, t = (u - cdf_below)/denom,
 * sample = bin_below + t (bin_above - bin_below)), with nerfcl's one change
 * (backend.h, 6: denom < 1e-10 is set to 1, not < 1e-5); merged with the
 * coarse depths by sorting their union.  Not finite weights: NaN depths. */
void ref_resample(const nc_resample_params *p, const double *t_coarse, const double *w_coarse,
                  const double *u_in, double *t_out, double *delta_out)
{
    int Nc = p->n_coarse, Nf = p->n_fine, B = Nc - 2;
    int No = p->merge ? Nc + Nf : Nf;
    double *bins = malloc(sizeof(double) * (Nc + 1)), *pdf = malloc(sizeof(double) * (Nc + 1));
    double *cdf = malloc(sizeof(double) * (Nc + 1)), *all = malloc(sizeof(double) * (No + 1));
    for (int r = 0; r < p->n_rays; r++) {
        const double *tc = t_coarse + (size_t)r * Nc, *wc = w_coarse + (size_t)r * Nc;
        double *to = t_out + (size_t)r * No, *dout = delta_out + (size_t)r * No;
        for (int i = 0; i + 1 < Nc; i++)
            bins[i] = 0.5 * (tc[i + 1] + tc[i]);
        double total = 0.0;
        for (int i = 0; i < B; i++) {
            pdf[i] = wc[1 + i] + 1e-5;
            total += pdf[i];
        }
        for (int i = 0; i < B; i++)
            pdf[i] /= total;
        cdf[0] = 0.0;
        for (int i = 0; i < B; i++)
            cdf[i + 1] = cdf[i] + pdf[i];
        int n = 0;
        if (p->merge)
            for (int i = 0; i < Nc; i++)
                all[n++] = tc[i];
        for (int j = 0; j < Nf; j++) {
            double u = u_in ? u_in[(size_t)r * Nf + j]
                       : p->deterministic ? (j + 0.5) / Nf
                       : (j + (double)nc_rng_uniform(p->seed, (uint32_t)r, (uint32_t)j, NC_RNG_RESAMPLE, p->step)) / Nf;
            int inds = searchsorted_right(cdf, B + 1, u);
            int below = inds - 1 > 0 ? inds - 1 : 0, above = inds < B ? inds : B;
            double denom = cdf[above] - cdf[below];
            if (denom < 1e-10)
                denom = 1.0;
            double tt = (u - cdf[below]) / denom;
            all[n++] = bins[below] + tt * (bins[above] - bins[below]);
        }
        for (int i = 1; i < n; i++) /* insertion sort of the union */
            for (int k = i; k > 0 && all[k - 1] > all[k]; k--) {
                double x = all[k];
                all[k] = all[k - 1];
                all[k - 1] = x;
            }
        int bad = !isfinite(total);
        for (int k = 0; k < No; k++)
            to[k] = bad ? NAN : all[k];
        for (int k = 0; k < No; k++)
            dout[k] = k + 1 < No ? to[k + 1] - to[k] : p->last_delta;
    }
    free(bins);
    free(pdf);
    free(cdf);
    free(all);
}

/* ---- target colours ---------------------------------------------------------- */
void ref_gather(const nc_gather_params *p, const double *images, const uint32_t *pix,
                double *target, double *bg_out)
{
    for (int r = 0; r < p->n_rays; r++) {
        const double *px = images + (size_t)pix[r] * p->channels;
        double a = p->channels == 4 ? px[3] : 1.0;
        for (int c = 0; c < 3; c++) {
            double bg = p->random_bg ? nc_rng_uniform(p->seed, (uint32_t)r, (uint32_t)c, NC_RNG_BKGD, p->step)
                                     : p->bg[c];
            target[r * 3 + c] = p->channels == 4 ? px[c] * a + bg * (1.0 - a) : px[c];
            bg_out[r * 3 + c] = bg;
        }
    }
}

/* ---- loss and optimizer ---------------------------------------------------- */
void ref_mse(const nc_mse_params *p, const double *pred, const double *target, double *loss,
             double *grad)
{
    double acc = 0.0;
    for (int i = 0; i < p->n; i++) {
        double d = pred[i] - target[i];
        acc += d * d;
        double g = p->scale * 2.0 * d / p->n;
        grad[i] = p->accum ? grad[i] + g : g;
    }
    loss[0] = p->scale * acc / p->n;
}

/* row r of layer l's source s: an input's or an earlier layer's output */
static const double *fused_src_row(const nc_mlp_fused_params *p, const nc_fused_layer *l, int s, int r,
                                   const double *const *x, const double *const *y)
{
    int src = l->src[s];
    return src < 2 ? x[src] + (size_t)r * l->k[s] : y[src - 2] + (size_t)r * p->layers[src - 2].out;
}

void ref_mlp_fused_fwd(const nc_mlp_fused_params *p, const double *w, const double *const *x, double **y)
{
    for (int j = 0; j < p->n_layers; j++) {
        const nc_fused_layer *l = &p->layers[j];
        int K = l->k[0] + l->k[1];
        for (int r = 0; r < p->n; r++)
            for (int o = 0; o < l->out; o++) {
                double acc = w[l->b_off + o];
                for (int s = 0, koff = 0; s < 2; koff += l->k[s], s++) {
                    if (l->src[s] < 0)
                        continue;
                    const double *in = fused_src_row(p, l, s, r, x, (const double *const *)y);
                    for (int q = 0; q < l->k[s]; q++)
                        acc += in[q] * w[l->w_off + (size_t)o * K + koff + q];
                }
                y[j][(size_t)r * l->out + o] = ref_act(l->act, acc);
            }
    }
}

void ref_mlp_fused_bwd(const nc_mlp_fused_params *p, const double *w, const double *const *y, double **d,
                       double **gx, int out_mask)
{
    /* g[j]: the gradient arriving at layer j's output, summed over consumers */
    double *g[NC_FUSED_MAX_LAYERS];
    for (int j = 0; j < p->n_layers; j++) {
        size_t m = (size_t)p->n * p->layers[j].out;
        g[j] = calloc(m + 1, sizeof(double));
        if ((out_mask >> j) & 1)
            for (size_t i = 0; i < m; i++)
                g[j][i] = d[j][i];
    }
    for (int j = p->n_layers - 1; j >= 0; j--) {
        const nc_fused_layer *l = &p->layers[j];
        int K = l->k[0] + l->k[1];
        size_t m = (size_t)p->n * l->out;
        for (size_t i = 0; i < m; i++)
            d[j][i] = g[j][i] * ref_act_grad_from_y(l->act, y[j][i]);
        for (int s = 0, koff = 0; s < 2; koff += l->k[s], s++) {
            int src = l->src[s];
            if (src < 0 || (src < 2 && !gx[src]))
                continue;
            double *dst = src < 2 ? gx[src] : g[src - 2];
            for (int r = 0; r < p->n; r++)
                for (int q = 0; q < l->k[s]; q++) {
                    double acc = 0;
                    for (int o = 0; o < l->out; o++)
                        acc += d[j][(size_t)r * l->out + o] * w[l->w_off + (size_t)o * K + koff + q];
                    dst[(size_t)r * l->k[s] + q] += acc;
                }
        }
    }
    for (int j = 0; j < p->n_layers; j++)
        free(g[j]);
}

void ref_mlp_fused_grad(const nc_mlp_fused_params *p, const double *w, const double *const *x,
                        const double *const *dy, double **gx, int out_mask, double *g)
{
    double *y[NC_FUSED_MAX_LAYERS], *dz[NC_FUSED_MAX_LAYERS];
    for (int j = 0; j < p->n_layers; j++) {
        size_t m = (size_t)p->n * p->layers[j].out;
        y[j] = calloc(m + 1, sizeof(double));
        dz[j] = calloc(m + 1, sizeof(double));
        if ((out_mask >> j) & 1)
            for (size_t i = 0; i < m; i++)
                dz[j][i] = dy[j][i];
    }
    ref_mlp_fused_fwd(p, w, x, y);
    ref_mlp_fused_bwd(p, w, (const double *const *)y, dz, gx, out_mask);
    for (int j = 0; j < p->n_layers; j++) {
        const nc_fused_layer *l = &p->layers[j];
        int K = l->k[0] + l->k[1];
        for (int r = 0; r < p->n; r++)
            for (int o = 0; o < l->out; o++) {
                double dzo = dz[j][(size_t)r * l->out + o];
                g[l->b_off + o] += dzo;
                for (int s = 0, koff = 0; s < 2; koff += l->k[s], s++) {
                    if (l->src[s] < 0)
                        continue;
                    const double *in = fused_src_row(p, l, s, r, x, (const double *const *)y);
                    for (int q = 0; q < l->k[s]; q++)
                        g[l->w_off + (size_t)o * K + koff + q] += dzo * in[q];
                }
            }
    }
    for (int j = 0; j < p->n_layers; j++) {
        free(y[j]);
        free(dz[j]);
    }
}

int ref_any_nonfinite(const float *x, int n)
{
    for (int i = 0; i < n; i++)
        if (isnan(x[i]) || isinf(x[i]))
            return 1;
    return 0;
}

void ref_adam(const nc_adam_params *p, double *param, const double *grad, double *m, double *v)
{
    double c1 = 1.0 / (1.0 - pow(p->beta1, p->step));
    double c2 = 1.0 / (1.0 - pow(p->beta2, p->step));
    for (int i = 0; i < p->n; i++) {
        m[i] = p->beta1 * m[i] + (1.0 - p->beta1) * grad[i];
        v[i] = p->beta2 * v[i] + (1.0 - p->beta2) * grad[i] * grad[i];
        param[i] -= p->lr * (m[i] * c1) / (sqrt(v[i] * c2) + p->eps);
    }
}

/* ---- scene contraction ------------------------------------------------------ */
/* the norm of one point: Euclidean or the largest |x_k|; m: the first axis
 * holding the largest |x_k| */
static double contract_norm(int norm, const double *x, int *m)
{
    double r = 0.0;
    *m = 0;
    for (int k = 0; k < 3; k++)
        if (fabs(x[k]) > fabs(x[*m]))
            *m = k;
    if (norm == 2)
        r = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
    else
        r = fabs(x[*m]);
    return r;
}

/* a point with an infinite component: its direction from the infinite
 * components' signs alone (the limit along that ray), on the outer surface */
static void contract_at_infinity(int norm, const double *x, double *y)
{
    double d[3], n = 0.0;
    for (int k = 0; k < 3; k++) {
        d[k] = isinf(x[k]) ? (x[k] > 0 ? 1.0 : -1.0) : 0.0;
        n = norm == 2 ? n + d[k] * d[k] : fmax(n, fabs(d[k]));
    }
    n = norm == 2 ? sqrt(n) : n;
    for (int k = 0; k < 3; k++)
        y[k] = 2.0 * d[k] / n;
}

void ref_contract_fwd(const nc_contract_params *p, const double *x, double *y)
{
    for (int i = 0; i < p->n; i++) {
        const double *xi = x + 3 * (size_t)i;
        double *yi = y + 3 * (size_t)i;
        if (isnan(xi[0]) || isnan(xi[1]) || isnan(xi[2])) {
            yi[0] = yi[1] = yi[2] = NAN;
            continue;
        }
        if (isinf(xi[0]) || isinf(xi[1]) || isinf(xi[2])) {
            contract_at_infinity(p->norm, xi, yi);
            continue;
        }
        int m;
        double r = contract_norm(p->norm, xi, &m);
        for (int k = 0; k < 3; k++)
            yi[k] = r <= 1.0 ? xi[k] : (2.0 - 1.0 / r) * xi[k] / r;
    }
}

void ref_contract_bwd(const nc_contract_params *p, const double *x, const double *dy, double *dx)
{
    for (int i = 0; i < p->n; i++) {
        const double *xi = x + 3 * (size_t)i, *g = dy + 3 * (size_t)i;
        double *o = dx + 3 * (size_t)i;
        if (isnan(xi[0]) || isnan(xi[1]) || isnan(xi[2])) {
            o[0] = o[1] = o[2] = NAN;
            continue;
        }
        if (isinf(xi[0]) || isinf(xi[1]) || isinf(xi[2])) {
            o[0] = o[1] = o[2] = 0.0;
            continue;
        }
        int m;
        double r = contract_norm(p->norm, xi, &m);
        if (r <= 1.0) {
            for (int k = 0; k < 3; k++)
                o[k] = g[k];
            continue;
        }
        /* y_i = s(r) x_i: dy_i/dx_j = s delta_ij + s'(r) x_i dr/dx_j */
        double s = 2.0 / r - 1.0 / (r * r), ds = 2.0 / (r * r * r) - 2.0 / (r * r);
        double xg = xi[0] * g[0] + xi[1] * g[1] + xi[2] * g[2];
        for (int j = 0; j < 3; j++) {
            double drdx = p->norm == 2 ? xi[j] / r : (j == m ? (xi[m] > 0 ? 1.0 : -1.0) : 0.0);
            o[j] = s * g[j] + ds * drdx * xg;
        }
    }
}
