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
  - steady state: rays/s and samples/s between step --warm (three quarters
    of the steps by default) and the end (the occupancy grid prunes during the first
    steps), and the whole run's rays/s (what a user waits for); the held-out
    PSNR at the end (20 test views);
  - --baseline COMMIT: the same training with a release build of COMMIT
    (a worktree, build-base-COMMIT/) in the same bench run, so the speed
    ratios and the PSNR difference at a fixed step count come from one run;
    with it (or --rerun) this build trains twice, timed without profiling
    (as the baseline) and then profiled for the kernel table: checkpoints
    compared byte for byte.
"""
import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile

from host import cpu_name

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
BUILD = os.path.join(ROOT, "build")


def tunables(nbin):
    out = subprocess.run([nbin, "devices"], capture_output=True, text=True).stdout
    return next((l.split(": ", 1)[1] for l in out.splitlines() if l.startswith("tunables: ")), "unknown")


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
    work = {
        # gathers: 8 corners x features per level; 3 weights per corner; writes L x F features
        "hash_fwd": {"flops": L * (8 * F * 2 + 8 * 3), "bytes": 4 * (3 + corners + L * F), "gathers": corners},
        # every corner's feature gradient added in 64-bit fixed point: on a CPU one read-modify-write of the
        # pair (a level a work-item, no atomics), on a GPU two 32-bit atomics
        "hash_bwd_scatter": {"flops": corners * 2, "bytes": 4 * (3 + L * F) + 16 * corners, "gathers": corners},
        # per table entry, once a step (read 2 words, write a float; zero 2 words)
        "hash_bwd_finish": {"flops": per_step_table, "bytes": 12 * per_step_table},
        "hash_zero": {"flops": 0, "bytes": 8 * per_step_table},
        "mlp_fused_fwd": {"flops": 2 * mac, "bytes": 4 * (L * F + sh + acts)},
        "mlp_fused_bwd": {"flops": 2 * mac, "bytes": 4 * (2 * acts + L * F)},
        "linear_dw_partial": {"flops": 2 * mac, "bytes": 4 * (2 * acts + L * F + sh)},
        # the backward's compaction: every saved activation, the encodings, t and delta, read and written
        "gather_rows": {"flops": 0, "bytes": 8 * (acts + L * F + sh + 2)},
    }
    work["hash_fwd8"] = work["hash_fwd"]  # the CPU's form of the same forward (8 points a work-item)
    return work


# kernels that run over the samples before each ray's termination only (the rest are dropped first)
LIVE_ONLY = ("hash_bwd_scatter", "mlp_fused_bwd", "linear_dw_partial", "gather_rows")


def train(binary, out, steps, downscale, profile=True, sets=()):
    cmd = [binary, "train", os.path.join(ROOT, "data", "objects"), "--out", out, "--preset", "fast", "--downscale",
           str(downscale), "--steps", str(steps), "--set", "eval_every=0", "--set", "log_every=10"]
    for kv in sets:
        cmd += ["--set", kv]
    env = dict(os.environ, NERFCL_PROFILE="1") if profile else dict(os.environ)
    p = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit("bench fastpath: %s failed:\n%s" % (binary, p.stderr[-2000:]))
    rows = [l.split(",") for l in open(os.path.join(out, "metrics.csv")).read().split("\n")[1:] if l]
    t = {int(r[0]): float(r[1]) for r in rows}
    spr = float(re.search(r"marching: ([\d.]+) samples per ray", p.stdout).group(1))
    m = re.search(r"backward: over ([\d.]+)% of the samples", p.stdout)
    live = float(m.group(1)) / 100 if m else 1.0
    return p, t, spr, live


def window(t, first, last):
    """seconds a step between the logged steps nearest first and last"""
    s = [k for k in sorted(t) if first <= k <= last]
    return s[0], s[-1], (t[s[-1]] - t[s[0]]) / (s[-1] - s[0])


def held_out(binary, run):
    p = subprocess.run([binary, "eval", run, "--limit", "20"], capture_output=True, text=True)
    m = re.search(r"psnr ([\d.]+) dB, ssim ([\d.]+)", p.stdout)
    if p.returncode != 0 or not m:
        sys.exit("bench fastpath: eval of %s failed:\n%s" % (run, (p.stdout + p.stderr)[-2000:]))
    return float(m.group(1)), float(m.group(2))


def baseline_build(commit):
    """a release build of `commit` in a worktree of this clone (bench/run fastpath --baseline)"""
    rev = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", commit], capture_output=True, text=True,
                         check=True).stdout.strip()
    tree = os.path.join(ROOT, "build-base-" + rev)
    if not os.path.isdir(tree):
        subprocess.run(["git", "-C", ROOT, "worktree", "add", "-f", "--detach", tree, rev], check=True,
                       capture_output=True)
    b = os.path.join(tree, "build")
    if not os.path.isfile(os.path.join(b, "build.ninja")):
        setup = ["meson", "setup", b, tree, "--buildtype=release"]
        if subprocess.run(setup + ["-Dmpi=disabled"], capture_output=True).returncode != 0:
            shutil.rmtree(b, ignore_errors=True)  # a tree older than the mpi option
            subprocess.run(setup, check=True, capture_output=True)
    # nerfcl alone: an older tree's benches need not build on this CPU (its
    # fma_peak's AVX-512 asm does not assemble without AVX-512)
    subprocess.run(["ninja", "-C", b, "nerfcl"], check=True, capture_output=True)
    return rev, os.path.join(b, "nerfcl")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--warm", type=int, help="steady state from this step (default: three quarters of the steps; "
                    "at 100x100 the occupancy grid prunes at about step 650)")
    ap.add_argument("--downscale", type=int, default=2)
    ap.add_argument("--baseline", metavar="COMMIT", help="also train a release build of COMMIT first, in the same "
                    "run: speed ratios and held-out PSNR at the same steps")
    ap.add_argument("--rerun", action="store_true", help="train the current build twice (timed, then profiled): "
                    "checkpoints bit-identical?")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=V",
                    help="a setting for this build's runs only (not the baseline's), e.g. the baseline's grids: "
                    "--set hash_max_res=512 --set occ_res=64")
    ap.add_argument("--json", help="write the figures here")
    a = ap.parse_args()
    if a.warm is None:
        a.warm = a.steps * 3 // 4
    m = machine(1.0)
    tmp = tempfile.mkdtemp(prefix="nerfcl-fastpath-")
    base = None
    if a.baseline:
        rev, bbin = baseline_build(a.baseline)
        brun = os.path.join(tmp, "base")
        _, bt, bspr, _ = train(bbin, brun, a.steps, a.downscale, profile=False)
        base = {"commit": rev, "t": bt, "spr": bspr, "psnr": held_out(bbin, brun)}
    run = os.path.join(tmp, "run")
    nbin = os.path.join(BUILD, "nerfcl")
    timed = None
    if base or a.rerun:
        # timed as the baseline, without profiling (its events cost time); the profiled run below must give
        # the same checkpoint bytes
        timed = os.path.join(tmp, "timed")
        _, tt, _, _ = train(nbin, timed, a.steps, a.downscale, profile=False, sets=a.set)
    p, t, spr, live = train(nbin, run, a.steps, a.downscale, sets=a.set)
    prof_t = t
    if timed:
        t = tt
    cfg = json.load(open(os.path.join(run, "config.json")))
    w0, w1, ss_time = window(t, a.warm, a.steps)
    psnr = held_out(nbin, run)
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
    whole = t[max(t)] / max(t)
    res = {"cpu": cpu_name(), "tunables": tunables(nbin), "machine": m, "steps": a.steps, "downscale": a.downscale, "sets": a.set, "samples_per_ray": spr,
           "steady_from": w0, "steady_ms_per_step": 1000 * ss_time, "steady_rays_per_s": n_rays / ss_time,
           "steady_samples_per_s": samples_step / ss_time, "whole_rays_per_s": n_rays / whole,
           "psnr": psnr[0], "ssim": psnr[1], "device_s": total_dev, "backward_fraction": live, "kernels": {}}
    print("bench fastpath: %s; fast on data/objects at 1/%d (%dx%d grids: finest %s, 2^%d slots, occupancy %s^3), %d steps"
          % (res["cpu"], a.downscale, 200 // a.downscale, 200 // a.downscale, cfg["hash_max_res"],
             cfg["hash_log2_size"], cfg["occ_res"], a.steps))
    print("tunables: %s" % res["tunables"])
    print("machine: FMA peak %.0f GFLOP/s, stream %.1f GB/s, random gathers %.3f G/s from 8 MB (%.3f from 256 MB)"
          % (m["fma_gflops"], m["stream_gbs"], m["gather8mb_greads"], m["gather256mb_greads"]))
    print("steady state (steps %d-%d): %.0f ms a step, %.0f rays/s, %.0f samples/s (%.1f samples a ray over the "
          "run); whole run %.0f rays/s; held-out %.2f dB / %.4f (20 test views)"
          % (w0, w1, 1000 * ss_time, n_rays / ss_time, samples_step / ss_time, spr, n_rays / whole, psnr[0],
             psnr[1]))
    print("backward over %.1f%% of the samples (the rest past their ray's termination, dropped first): the rows "
          "of %s below count those" % (100 * live, ", ".join(LIVE_ONLY)))
    if base:
        bw0, bw1, bss = window(base["t"], a.warm, a.steps)
        bwhole = base["t"][max(base["t"])] / max(base["t"])
        res["baseline"] = {"commit": base["commit"], "steady_rays_per_s": n_rays / bss,
                           "whole_rays_per_s": n_rays / bwhole, "samples_per_ray": base["spr"],
                           "psnr": base["psnr"][0], "ssim": base["psnr"][1]}
        res["ratio_steady"], res["ratio_whole"] = bss / ss_time, bwhole / whole
        print("baseline %s, same run: steady %.0f rays/s, whole run %.0f rays/s (%.1f samples a ray), held-out "
              "%.2f dB / %.4f; this build %.2fx steady, %.2fx whole run, %+.2f dB"
              % (base["commit"], n_rays / bss, n_rays / bwhole, base["spr"], base["psnr"][0], base["psnr"][1],
                 res["ratio_steady"], res["ratio_whole"], psnr[0] - base["psnr"][0]))
    if timed:
        same = open(os.path.join(run, "ckpt.safetensors"), "rb").read() == open(
            os.path.join(timed, "ckpt.safetensors"), "rb").read()
        res["rerun_identical"] = same
        pw0, pw1, pss = window(prof_t, a.warm, a.steps)
        res["profiled_steady_ms_per_step"] = 1000 * pss
        print("rerun (the profiled run below against the timed one): checkpoint %s; profiling costs %.0f%% a step"
              % ("bit-identical" if same else "DIFFERS", 100 * (pss / ss_time - 1)))
    print("| kernel | time | share | flops / sample | bytes / sample | GFLOP/s (of peak) | GB/s (of stream) | gathers or read-modify-writes / s (of the 8 MB gather rate) |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for name in sorted(prof, key=lambda k: -prof[k]["s"]):
        s = prof[name]["s"]
        row = {"s": s, "share": s / total_dev}
        w = work.get(name)
        cells = ["", "", "", "", ""]
        if w and s > 0:
            ns = samples_all * (live if name in LIVE_ONLY else 1.0)
            gf = w["flops"] * ns / s / 1e9
            gb = w["bytes"] * ns / s / 1e9
            row.update(flops_per_sample=w["flops"], bytes_per_sample=w["bytes"], gflops=gf, gbs=gb)
            cells = ["%.0f" % w["flops"], "%.0f" % w["bytes"], "%.1f (%.0f%%)" % (gf, 100 * gf / m["fma_gflops"]),
                     "%.1f (%.0f%%)" % (gb, 100 * gb / m["stream_gbs"]), ""]
            g = w.get("gathers", w.get("atomics"))
            if g:
                rate = g * ns / s / 1e9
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
