#!/usr/bin/env python3
"""bench/run fastpath: a roofline of the fast preset's training step.

Trains `fast` on data/objects (100x100 by default) for a fixed number of
steps with NERFCL_PROFILE=1 (device time per kernel, summed over the run)
and puts each kernel's time next to what it must do per sample and what the
machine can do, all measured in this one run:
  - the machine: FP32 FMA peak (build/bench/fma_peak), streaming bandwidth
    and random 4-byte gathers from an 8 MB table (build/bench/mem_peak; 8 MB
    is the fast preset's hash table: 16 levels x 2^16 slots x 2 floats);
  - the work: flops, bytes and gathers (or atomics) per sample counted from
    each kernel's arithmetic and the run's config (below, `per_sample`), not
    from hardware counters; samples per step from nerfcl's own marching
    count (samples per ray x rays);
  - steady state: rays/s and samples/s between step --warm and the end (the
    occupancy grid prunes during the first steps).
"""
import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
BUILD = os.path.join(ROOT, "build")


def cpu_name():
    for line in open("/proc/cpuinfo"):
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return "unknown CPU"


def machine(secs):
    fma = float(subprocess.run([os.path.join(BUILD, "bench", "fma_peak"), str(secs)], capture_output=True,
                               text=True, check=True).stdout.split()[0])
    out = subprocess.run([os.path.join(BUILD, "bench", "mem_peak"), str(secs)], capture_output=True, text=True,
                         check=True).stdout
    v = {l.split()[0]: float(l.split()[-1]) for l in out.strip().split("\n")}
    return {"fma_gflops": fma, "stream_gbs": v["stream"], "gather8mb_greads": v["gather8MB"],
            "gather256mb_greads": v["gather256MB"]}


def per_sample(cfg, table_floats, samples_per_step):
    """flops, bytes and gathers/atomics per sample of each kernel, from its arithmetic"""
    L, F = cfg["hash_levels"], cfg["hash_feats"]
    corners = L * 8 * F                         # table floats touched per sample
    sh = cfg["dir_freqs"] ** 2 if cfg.get("dir_enc") == "sh" else 3 + 6 * cfg["dir_freqs"]
    W, VW = cfg["width"], cfg["view_width"]
    layers = [(L * F, W)] + [(W, W)] * (cfg["depth"] - 1) + [(W, 1 + cfg["feat_dim"])]
    vin = cfg["feat_dim"] + sh
    layers += [(vin, VW)] + [(VW, VW)] * (cfg["view_depth"] - 1) + [(VW, 3)]
    mac = sum(a * b for a, b in layers)
    acts = sum(b for _, b in layers)             # every layer's output, kept for the backward
    per_step_table = table_floats / samples_per_step
    return {
        # gathers: 8 corners x features per level; 3 weights per corner; writes L x F features
        "hash_fwd": {"flops": L * (8 * F * 2 + 8 * 3), "bytes": 4 * (3 + corners + L * F), "gathers": corners},
        # every corner's feature gradient added in 64-bit fixed point: two 32-bit atomics per add
        "hash_bwd_scatter": {"flops": corners * 2, "bytes": 4 * (3 + L * F) + 16 * corners, "atomics": 2 * corners},
        # per table entry, once a step (read 2 words, write a float; zero 2 words)
        "hash_bwd_finish": {"flops": per_step_table, "bytes": 12 * per_step_table},
        "hash_zero": {"flops": 0, "bytes": 8 * per_step_table},
        "mlp_fused_fwd": {"flops": 2 * mac, "bytes": 4 * (L * F + sh + acts)},
        "mlp_fused_bwd": {"flops": 2 * mac, "bytes": 4 * (2 * acts + L * F)},
        "linear_dw_partial": {"flops": 2 * mac, "bytes": 4 * (2 * acts + L * F + sh)},
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--warm", type=int, default=100, help="steady state from this step")
    ap.add_argument("--downscale", type=int, default=2)
    ap.add_argument("--json", help="write the figures here")
    a = ap.parse_args()
    m = machine(1.0)
    tmp = tempfile.mkdtemp(prefix="nerfcl-fastpath-")
    run = os.path.join(tmp, "run")
    cmd = [os.path.join(BUILD, "nerfcl"), "train", os.path.join(ROOT, "data", "objects"), "--out", run, "--preset",
           "fast", "--downscale", str(a.downscale), "--steps", str(a.steps), "--set", "eval_every=0", "--set",
           "log_every=10"]
    p = subprocess.run(cmd, env=dict(os.environ, NERFCL_PROFILE="1"), capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit("bench fastpath: nerfcl failed:\n" + p.stderr[-2000:])
    cfg = json.load(open(os.path.join(run, "config.json")))
    rows = [l.split(",") for l in open(os.path.join(run, "metrics.csv")).read().split("\n")[1:] if l]
    t = {int(r[0]): float(r[1]) for r in rows}
    steps_w = [s for s in sorted(t) if s >= a.warm]
    ss_time = (t[steps_w[-1]] - t[steps_w[0]]) / (steps_w[-1] - steps_w[0])
    spr = float(re.search(r"marching: ([\d.]+) samples per ray", p.stdout).group(1))
    n_rays = cfg["n_rays"]
    samples_step = spr * n_rays
    prof = {}
    for name, calls, ms in re.findall(r"profile: (\S+)\s+(\d+) calls\s+([\d.]+) ms", p.stderr):
        prof[name] = {"calls": int(calls), "s": float(ms) / 1000}
    total_dev = sum(v["s"] for v in prof.values())
    T = 1 << cfg["hash_log2_size"]
    table_floats = cfg["hash_levels"] * T * cfg["hash_feats"]
    work = per_sample(cfg, table_floats, samples_step)
    samples_all = samples_step * a.steps
    res = {"cpu": cpu_name(), "machine": m, "steps": a.steps, "downscale": a.downscale, "samples_per_ray": spr,
           "steady_ms_per_step": 1000 * ss_time, "steady_rays_per_s": n_rays / ss_time,
           "steady_samples_per_s": samples_step / ss_time, "device_s": total_dev, "kernels": {}}
    print("bench fastpath: %s; fast on data/objects at 1/%d (%dx%d grids: finest %s, 2^%d slots, occupancy %s^3), %d steps"
          % (res["cpu"], a.downscale, 200 // a.downscale, 200 // a.downscale, cfg["hash_max_res"],
             cfg["hash_log2_size"], cfg["occ_res"], a.steps))
    print("machine: FMA peak %.0f GFLOP/s, stream %.1f GB/s, random gathers %.3f G/s from 8 MB (%.3f from 256 MB)"
          % (m["fma_gflops"], m["stream_gbs"], m["gather8mb_greads"], m["gather256mb_greads"]))
    print("steady state (steps %d-%d): %.0f ms a step, %.0f rays/s, %.0f samples/s (%.1f samples a ray)"
          % (steps_w[0], steps_w[-1], 1000 * ss_time, n_rays / ss_time, samples_step / ss_time, spr))
    print("| kernel | time | share | flops / sample | bytes / sample | GFLOP/s (of peak) | GB/s (of stream) | gathers or atomics / s (of the 8 MB gather rate) |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for name in sorted(prof, key=lambda k: -prof[k]["s"]):
        s = prof[name]["s"]
        row = {"s": s, "share": s / total_dev}
        w = work.get(name)
        cells = ["", "", "", "", ""]
        if w and s > 0:
            gf = w["flops"] * samples_all / s / 1e9
            gb = w["bytes"] * samples_all / s / 1e9
            row.update(flops_per_sample=w["flops"], bytes_per_sample=w["bytes"], gflops=gf, gbs=gb)
            cells = ["%.0f" % w["flops"], "%.0f" % w["bytes"], "%.1f (%.0f%%)" % (gf, 100 * gf / m["fma_gflops"]),
                     "%.1f (%.0f%%)" % (gb, 100 * gb / m["stream_gbs"]), ""]
            g = w.get("gathers", w.get("atomics"))
            if g:
                rate = g * samples_all / s / 1e9
                row["g_per_s"] = rate
                cells[4] = "%.3f G (%.0f%%)" % (rate, 100 * rate / m["gather8mb_greads"])
        res["kernels"][name] = row
        if s / total_dev >= 0.005:
            print("| %s | %.2f s | %.0f%% | %s |" % (name, s, 100 * s / total_dev, " | ".join(cells)))
    shutil.rmtree(tmp, ignore_errors=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(res, f, indent=1)


if __name__ == "__main__":
    main()
