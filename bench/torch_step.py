#!/usr/bin/env python3
"""The paper-config NeRF training iteration written with PyTorch on the CPU,
the same math and shapes as nerfcl's (bench/bench_throughput.c): 1024 random
rays, 64 stratified + 128 inverse-CDF samples, PE 10/4 with the input, two
8x256 networks with the skip at layer 5 and the direction branch, MSE of
both renders, Adam.  Prints {"torch_paper_iter_s": ..., "torch_threads": ...}.
usage: torch_step.py [--reps N] [--rays R] [--threads T]"""
import argparse
import json
import os
import time

import torch
import torch.nn as nn


def encode(x, n_freqs):
    out = [x]
    for l in range(n_freqs):
        out += [torch.sin(x * 2.0 ** l), torch.cos(x * 2.0 ** l)]
    return torch.cat(out, -1)


class NeRF(nn.Module):
    def __init__(self, D=8, W=256, in_ch=63, in_dir=27, skip=4):
        super().__init__()
        self.skip = skip
        layers = [nn.Linear(in_ch, W)]
        for i in range(D - 1):
            layers.append(nn.Linear(W + in_ch if i == skip else W, W))
        self.pts = nn.ModuleList(layers)
        self.alpha = nn.Linear(W, 1)
        self.feature = nn.Linear(W, W)
        self.views = nn.Linear(W + in_dir, W // 2)
        self.rgb = nn.Linear(W // 2, 3)

    def forward(self, x, d):
        h = x
        for i, l in enumerate(self.pts):
            h = torch.relu(l(h))
            if i == self.skip:
                h = torch.cat([x, h], -1)
        sigma = torch.relu(self.alpha(h))
        h = torch.relu(self.views(torch.cat([self.feature(h), d], -1)))
        return sigma, torch.sigmoid(self.rgb(h))


def composite(sigma, rgb, z, bg):
    delta = torch.cat([z[:, 1:] - z[:, :-1], torch.full_like(z[:, :1], 1e10)], -1)
    tau = sigma[..., 0] * delta
    alpha = -torch.expm1(-tau)
    T = torch.exp(-torch.cumsum(torch.cat([torch.zeros_like(tau[:, :1]), tau[:, :-1]], -1), -1))
    w = T * alpha
    c = (w[..., None] * rgb).sum(1)
    return c + (1 - w.sum(1, keepdim=True)) * bg, w


def sample_pdf(bins, weights, n):
    weights = weights + 1e-5
    pdf = weights / weights.sum(-1, keepdim=True)
    cdf = torch.cat([torch.zeros_like(pdf[:, :1]), torch.cumsum(pdf, -1)], -1)
    u = (torch.arange(n, dtype=torch.float32) + torch.rand(cdf.shape[0], n)) / n
    inds = torch.searchsorted(cdf, u.contiguous(), right=True)
    below = torch.clamp(inds - 1, min=0)
    above = torch.clamp(inds, max=cdf.shape[-1] - 1)
    cb, ca = torch.gather(cdf, 1, below), torch.gather(cdf, 1, above)
    bb, ba = torch.gather(bins, 1, below), torch.gather(bins, 1, above)
    denom = torch.where(ca - cb < 1e-10, torch.ones_like(ca), ca - cb)
    t = ((u - cb) / denom).clamp(0, 1)
    return bb + t * (ba - bb)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--reps', type=int, default=5)
    ap.add_argument('--rays', type=int, default=1024)
    ap.add_argument('--threads', type=int, default=os.cpu_count())
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    R, Nc, Nf = a.rays, 64, 128
    coarse, fine = NeRF(), NeRF()
    opt = torch.optim.Adam(list(coarse.parameters()) + list(fine.parameters()), lr=5e-4, betas=(0.9, 0.999), eps=1e-7)
    near, far = 2.0, 6.0
    times = []
    for it in range(a.reps + 1):
        t0 = time.perf_counter()
        # random rays of random pinhole views and their targets
        o = torch.randn(R, 3) * 0.1 + torch.tensor([0.0, 0.0, 4.0])
        d = torch.cat([torch.rand(R, 2) - 0.5, -torch.ones(R, 1)], -1)
        target = torch.rand(R, 3)
        bg = torch.rand(R, 3)
        vd = d / d.norm(dim=-1, keepdim=True)
        z = near + (far - near) * (torch.arange(Nc) + torch.rand(R, Nc)) / Nc
        x = o[:, None] + z[..., None] * d[:, None]
        ed = encode(vd, 4)
        s, c = coarse(encode(x.reshape(-1, 3), 10), ed.repeat_interleave(Nc, 0))
        rgb_c, w = composite(s.reshape(R, Nc, 1), c.reshape(R, Nc, 3), z, bg)
        mids = 0.5 * (z[:, 1:] + z[:, :-1])
        zf = sample_pdf(mids, w[:, 1:-1].detach(), Nf).detach()
        zs, _ = torch.sort(torch.cat([z, zf], -1), -1)
        x = o[:, None] + zs[..., None] * d[:, None]
        s, c = fine(encode(x.reshape(-1, 3), 10), ed.repeat_interleave(Nc + Nf, 0))
        rgb_f, _ = composite(s.reshape(R, Nc + Nf, 1), c.reshape(R, Nc + Nf, 3), zs, bg)
        loss = ((rgb_c - target) ** 2).mean() + ((rgb_f - target) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        float(loss.detach())
        if it > 0:
            times.append(time.perf_counter() - t0)
    times.sort()
    print(json.dumps({"torch_paper_iter_s": times[len(times) // 2], "torch_paper_iter_s_min": times[0],
                      "torch_paper_iter_s_max": times[-1], "torch_threads": a.threads,
                      "torch_version": torch.__version__}))


if __name__ == '__main__':
    main()
