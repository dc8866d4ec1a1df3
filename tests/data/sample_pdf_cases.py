#!/usr/bin/env python3
"""The pinned resampling cases of tests/test_numerics.c, computed with exact
fractions from the released NeRF code's sample_pdf (run_nerf_helpers.py),
line by line, without nerfcl:

    weights = weights + 1e-5
    pdf = weights / sum(weights)
    cdf = concat([0], cumsum(pdf))
    inds = searchsorted(cdf, u, right=True)
    below = max(0, inds - 1); above = min(len(cdf) - 1, inds)
    denom = cdf[above] - cdf[below]; denom = 1 where denom < 1e-5
    t = (u - cdf[below]) / denom
    samples = bins[below] + t * (bins[above] - bins[below])

with bins = midpoints of the coarse depths and weights = w[1:-1], as
render_rays calls it.  Run it to print the C initialisers."""
from fractions import Fraction as F


def sample_pdf(z, w, us):
    bins = [(z[i] + z[i + 1]) / 2 for i in range(len(z) - 1)]
    wts = [x + F(1, 100000) for x in w[1:-1]]
    tot = sum(wts)
    cdf = [F(0)]
    for x in wts:
        cdf.append(cdf[-1] + x / tot)
    out = []
    for u in us:
        inds = sum(1 for c in cdf if c <= u)  # searchsorted right
        below, above = max(0, inds - 1), min(len(cdf) - 1, inds)
        denom = cdf[above] - cdf[below]
        if denom < F(1, 100000):
            denom = F(1)
        t = (u - cdf[below]) / denom
        out.append(bins[below] + t * (bins[above] - bins[below]))
    return out


CASES = [
    # coarse depths, coarse weights, u
    ([2, 3, 4, 5, 6], [0, F(2, 10), F(5, 10), F(3, 10), 0], [F(5, 100), F(3, 10), F(6, 10), F(9, 10)]),
    ([2, F(5, 2), F(37, 10), F(41, 10), F(59, 10), 6], [F(1, 10), 0, F(8, 10), F(1, 10), F(3, 10), F(2, 10)],
     [F(1, 10), F(1, 4), F(1, 2), F(3, 4), F(99, 100)]),
    ([1, 2, 3, 4, 5, 6, 7], [0, 0, 0, 1, 0, 0, 0], [F(1, 100), F(1, 3), F(1, 2), F(2, 3), F(99, 100)]),
]

if __name__ == "__main__":
    for z, w, us in CASES:
        print("z", [float(x) for x in z], "w", [float(x) for x in w], "u", [float(x) for x in us])
        print("  ->", ", ".join("%.9f" % float(s) for s in sample_pdf(z, w, us)))
