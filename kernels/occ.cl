/* Occupancy grid and ray marching (include/nerfcl/backend.h, 9).  Cell
 * lookups use only + and * without contraction, so every device picks the
 * same cells (the double reference may take the other cell within float
 * rounding of a face: the op test's rays keep clear of faces). */
#pragma OPENCL FP_CONTRACT OFF

#define NC_RNG_MARCH 6u
#define NC_RNG_OCC 7u

__kernel void occ_points(int G, int first_cell, int n_cells, int jitter, float bx, float by, float bz, float bsize,
                         uint2 key, uint step, __global float *xyz)
{
    int q = get_global_id(0);
    if (q >= n_cells)
        return;
    uint c = (uint)first_cell + (uint)q;
    uint idx[3] = {c % (uint)G, c / (uint)G % (uint)G, c / ((uint)G * (uint)G)};
    float bm[3] = {bx, by, bz}, cell = bsize / (float)G;
    for (int a = 0; a < 3; a++) {
        float u = jitter ? nc_rng_uniform(key, c, (uint)a, NC_RNG_OCC, step) - 0.5f : 0.0f;
        xyz[3 * (size_t)q + a] = bm[a] + ((float)idx[a] + 0.5f + u) * cell;
    }
}

__kernel void occ_update(int first_cell, int n_cells, float decay, float threshold, int contract, int G, float bx,
                         float by, float bz, float bsize, __global const float *sigma, __global float *density,
                         __global int *occ)
{
    int q = get_global_id(0);
    if (q >= n_cells)
        return;
    size_t c = (size_t)first_cell + q;
    float old = density[c], s = sigma[q];
    float d = old < 0.0f ? s : fmax(old * decay, s), thr = threshold;
    if (contract) { /* the cell centre's contracted radius: longer steps beyond 1 */
        uint ci = (uint)c, idx[3] = {ci % (uint)G, ci / (uint)G % (uint)G, ci / ((uint)G * (uint)G)};
        float bm[3] = {bx, by, bz}, x[3];
        for (int a = 0; a < 3; a++)
            x[a] = bm[a] + ((float)idx[a] + 0.5f) * (bsize / (float)G);
        int m;
        float rho = nc_contract_norm(contract == 2 ? 2 : 0, x, &m);
        if (rho > 1.0f && rho < 2.0f)
            thr = threshold * (2.0f - rho) * (2.0f - rho);
    }
    density[c] = d;
    occ[c] = d > thr ? 1 : 0;
}

/* one work-item per ray; write = 0: counts, else samples at start[r].
 * contract 0: steps of dt from near; 1 (cube) or 2 (ball): n_cand candidates
 * at mip-NeRF 360's spacing, each looked up at its contracted point */
__kernel void march(int n_rays, int max_samples, int G, int write, int jitter, float bx, float by, float bz,
                    float cell_scale, float dt, int contract, int n_cand, float last_delta, uint2 key, uint step,
                    __global const float *orig, __global const float *dirs, __global const float *near,
                    __global const float *far, __global const int *occ, __global const int *start,
                    __global int *count, __global int *visited, __global float *t_out, __global float *delta_out)
{
    int r = get_global_id(0);
    if (r >= n_rays)
        return;
    float off = jitter ? nc_rng_uniform(key, (uint)r, 0u, NC_RNG_MARCH, step) : 0.5f;
    float o[3] = {orig[3 * r], orig[3 * r + 1], orig[3 * r + 2]};
    float d[3] = {dirs[3 * r], dirs[3 * r + 1], dirs[3 * r + 2]}, bm[3] = {bx, by, bz};
    float tn = near[r], tf = far[r], fc = (float)n_cand;
    int n = 0, k = 0, base = write ? start[r] : 0;
    for (;; k++) {
        if (contract && k >= n_cand)
            break;
        float tk = contract ? nc_depth_at(2, tn, tf, ((float)k + off) / fc, ((float)(n_cand - k) - off) / fc)
                            : tn + ((float)k + off) * dt;
        if (!(tk < tf) || n >= max_samples)
            break;
        float x[3], c[3];
        for (int a = 0; a < 3; a++)
            x[a] = o[a] + tk * d[a];
        if (contract)
            nc_contract_point(contract == 2 ? 2 : 0, x, c);
        int inside = 1, cell = 0, mul = 1;
        for (int a = 0; a < 3; a++) {
            float u = ((contract ? c[a] : x[a]) - bm[a]) * cell_scale;
            if (!(u >= 0.0f && u < (float)G)) {
                inside = 0;
                break;
            }
            cell += (int)u * mul;
            mul *= G;
        }
        if (!inside || !occ[cell])
            continue;
        if (write) {
            t_out[base + n] = tk;
            delta_out[base + n] =
                !contract ? dt
                : k + 1 < n_cand ? nc_depth_at(2, tn, tf, ((float)k + 1.0f + off) / fc, ((float)(n_cand - k - 1) - off) / fc) - tk
                                 : last_delta;
        }
        n++;
    }
    if (!write) {
        count[r] = n;
        if (visited)
            visited[r] = k;
    }
}
