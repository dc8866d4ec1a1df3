#!/usr/bin/env python3
"""bench/run fastpath: a roofline of the fast preset's training step.

Trains `fast` on data/objects (100x100 by default) for a fixed number of
steps with NERFCL_PROFILE=1 (device time per kernel, summed over the run)
and puts each kernel's time next to what it must do per sample and what the
machine can do, all measured in this one run:
  - the machine: FP32 FMA peak (build/bench/fma_peak), streaming bandwidth
    and random 4-byte gathers from an 8 MB table (build/bench/mem_peak; 8 MB
    is the fast preset's hash table: 16 levels x 2^16 slots x 2 floats),
    probed before and after the runs, each limit the better of the two;
  - the work: flops, bytes and gathers (or atomics) per sample counted from
    each kernel's arithmetic and the run's config (below, `per_sample`), not
    from hardware counters; samples per step from nerfcl's own marching
    count (samples per ray x rays);
  - steady state: rays/s and samples/s between step --warm (three quarters
    of the steps by default) and the end (the occupancy grid prunes during the first
    steps; samples/s from the samples a ray marched in that window, logged in
    RUN/metrics.csv), and the whole run's rays/s (what a user waits for); the
    held-out PSNR at the end (20 test views);
  - --baseline COMMIT: the same training with a release build of COMMIT
    (a worktree, build-base-COMMIT/) in the same bench run, so the speed
    ratios and the PSNR difference at a fixed step count come from one run;
    with it (or --rerun) this build trains twice, timed without profiling
    (as the baseline) and then profiled for the kernel table: checkpoints
    compared byte for byte;
  - --repeat N: the timed runs N times, alternating baseline and this build
    (this machine's speed drifts by 10-20% between runs): rays/s and the
    ratios as min / median / max over the N pairs, the median the headline.
"""
import argparse
import hashlib
import json
import os
import re
import shutil
import statistics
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


def per_sample(cfg, table_floats, samples_per_step, recompute):
    """flops, bytes and gathers/atomics per sample of each kernel, from its arithmetic (recompute: the MLP's
    backward is mlp_fused_grad, and the forward stores only the output layers)"""
    L, F = cfg["hash_levels"], cfg["hash_feats"]
    corners = L * 8 * F                         # table floats touched per sample
    sh = cfg["dir_freqs"] ** 2 if cfg.get("dir_enc") == "sh" else 3 + 6 * cfg["dir_freqs"]
    W, VW = cfg["width"], cfg["view_width"]
    layers = [(L * F, W)] + [(W, W)] * (cfg["depth"] - 1) + [(W, 1 + cfg["feat_dim"])]
    vin = cfg["feat_dim"] + sh
    layers += [(vin, VW)] + [(VW, VW)] * (cfg["view_depth"] - 1) + [(VW, 3)]
    mac = sum(a * b for a, b in layers)
    # the backward's input gradients: the hash features' always, the view encoding's only when cameras are
    # refined (the first colour layer's sh x VW products are skipped otherwise)
    mac_bwd = mac - (0 if cfg.get("refine_cams") else sh * VW)
    acts = sum(b for _, b in layers)             # every layer's output, kept for the backward
    saved = 4 if recompute else acts             # what the forward stores: sigma and rgb, or every layer's output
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
        "mlp_fused_fwd": {"flops": 2 * mac, "bytes": 4 * (L * F + sh + saved)},
        # the forward again, the backward and the weight gradients; reads the encodings and dy, writes the hash
        # features' gradient (the chunks' partial sums stay in cache: one write a chunk of 256 rows)
        "mlp_fused_grad": {"flops": 2 * (2 * mac + mac_bwd), "bytes": 4 * (2 * L * F + sh + 4)},
        "mlp_fused_bwd": {"flops": 2 * mac_bwd, "bytes": 4 * (2 * acts + L * F)},
        "linear_dw_partial": {"flops": 2 * mac, "bytes": 4 * (2 * acts + L * F + sh)},
        # the backward's compaction: every saved activation, the encodings, t and delta, read and written
        "gather_rows": {"flops": 0, "bytes": 8 * (saved + L * F + sh + 2)},
    }
    work["hash_fwd8"] = work["hash_fwd"]  # the CPU's form of the same forward (8 points a work-item)
    return work


# kernels that run over the samples before each ray's termination only (the rest are dropped first)
LIVE_ONLY = ("hash_bwd_scatter", "mlp_fused_bwd", "mlp_fused_grad", "linear_dw_partial", "gather_rows")
# kernels that run over the samples the forward evaluates: in rounds, each ray's next samples only while it lives
FORWARD = ("hash_fwd", "hash_fwd8", "mlp_fused_fwd")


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
    # samples a ray over each row's steps (metrics.csv's 7th column; a baseline older than it has none)
    spr_at = {int(r[0]): float(r[6]) for r in rows if len(r) > 6 and r[6]}
    spr = float(re.search(r"marching: ([\d.]+) samples per ray", p.stdout).group(1))
    m = re.search(r"backward: over ([\d.]+)% of the samples", p.stdout)
    live = float(m.group(1)) / 100 if m else 1.0
    m = re.search(r"forward: in rounds, over ([\d.]+)% of the samples", p.stdout)
    evaluated = float(m.group(1)) / 100 if m else 1.0
    return p, {"t": t, "spr_at": spr_at, "spr": spr, "evaluated": evaluated}, live


def window(t, first, last):
    """seconds a step between the logged steps nearest first and last"""
    s = [k for k in sorted(t) if first <= k <= last]
    return s[0], s[-1], (t[s[-1]] - t[s[0]]) / (s[-1] - s[0])


def window_spr(spr_at, first, last):
    """samples a ray over the steps after `first` up to `last` (None: not logged)"""
    v = [spr_at[k] for k in sorted(spr_at) if first < k <= last]
    return sum(v) / len(v) if v else None


def spread(v):
    """min / median / max"""
    return {"min": min(v), "median": statistics.median(v), "max": max(v)}


def ckpt_digest(run):
    """the SHA-256 of RUN's checkpoint (runs compared byte for byte without keeping their bytes)"""
    with open(os.path.join(run, "ckpt.safetensors"), "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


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
    ap.add_argument("--repeat", type=int, default=1, metavar="N",
                    help="time the baseline and this build N times each, alternating (the machine's speed drifts "
                    "between runs): rays/s and ratios as min / median / max over the N pairs")
    ap.add_argument("--json", help="write the figures here")
    a = ap.parse_args()
    if a.warm is None:
        a.warm = a.steps * 3 // 4
    if a.repeat < 1:
        sys.exit("bench fastpath: --repeat must be at least 1")
    m = machine(1.0)
    tmp = tempfile.mkdtemp(prefix="nerfcl-fastpath-")
    nbin = os.path.join(BUILD, "nerfcl")
    bbin = rev = None
    if a.baseline:
        rev, bbin = baseline_build(a.baseline)
    # timed runs, without profiling (its events cost time), alternating baseline / this build; the profiled
    # run below must give the same checkpoint bytes as each timed run of this build
    base_runs, timed_runs, base_psnr = [], [], None
    for i in range(a.repeat if (a.baseline or a.rerun) else 0):
        if bbin:
            brun = os.path.join(tmp, "base%d" % i)
            base_runs.append(train(bbin, brun, a.steps, a.downscale, profile=False)[1])
            if i == 0:
                base_psnr = held_out(bbin, brun)
            shutil.rmtree(brun, ignore_errors=True)
        timed = os.path.join(tmp, "timed%d" % i)
        timed_runs.append(train(nbin, timed, a.steps, a.downscale, profile=False, sets=a.set)[1])
        timed_runs[-1]["ckpt"] = ckpt_digest(timed)
        shutil.rmtree(timed, ignore_errors=True)
    run = os.path.join(tmp, "run")
    p, prof, live = train(nbin, run, a.steps, a.downscale, sets=a.set)
    cfg = json.load(open(os.path.join(run, "config.json")))
    n_rays = cfg["n_rays"]
    spr = prof["spr"]

    def speeds(r):
        """steady and whole-run figures of one run's log"""
        w0, w1, ss = window(r["t"], a.warm, a.steps)
        wspr = window_spr(r["spr_at"], w0, w1)
        return {"w0": w0, "w1": w1, "ss": ss, "steady": n_rays / ss, "whole": n_rays / (r["t"][max(r["t"])] / max(r["t"])),
                "spr": wspr}

    mine = [speeds(r) for r in (timed_runs or [prof])]
    theirs = [speeds(r) for r in base_runs]
    med = lambda k, rs: spread([x[k] for x in rs])["median"]
    w0, w1 = mine[0]["w0"], mine[0]["w1"]
    ss_time = n_rays / med("steady", mine)
    whole = n_rays / med("whole", mine)
    steady_spr = mine[0]["spr"]  # the same in every run of this build (bit-identical training)
    psnr = held_out(nbin, run)
    samples_step = spr * n_rays
    # the machine probed again after the runs: one probe can land on a slow moment of a shared host (a kernel
    # then "exceeds" the peak), so each limit is the better of the two, and both are recorded
    probes = [m, machine(1.0)]
    m = {k: max(pr[k] for pr in probes) for k in m}
    prof_dev = {}
    for name, calls, ms in re.findall(r"profile: (\S+)\s+(\d+) calls\s+([\d.]+) ms", p.stderr):
        prof_dev[name] = {"calls": int(calls), "s": float(ms) / 1000}
    total_dev = sum(v["s"] for v in prof_dev.values())
    T = 1 << cfg["hash_log2_size"]
    table_floats = cfg["hash_levels"] * T * cfg["hash_feats"]
    work = per_sample(cfg, table_floats, samples_step, "mlp_fused_grad" in prof_dev)
    samples_all = samples_step * a.steps
    res = {"cpu": cpu_name(), "tunables": tunables(nbin), "machine": m, "machine_probes": probes, "steps": a.steps, "downscale": a.downscale,
           "sets": a.set, "repeat": len(mine), "samples_per_ray": spr, "steady_from": w0,
           "steady_samples_per_ray": steady_spr, "steady_ms_per_step": 1000 * ss_time,
           "steady_rays_per_s": n_rays / ss_time, "whole_rays_per_s": n_rays / whole,
           "steady_rays_per_s_spread": spread([x["steady"] for x in mine]),
           "whole_rays_per_s_spread": spread([x["whole"] for x in mine]),
           "psnr": psnr[0], "ssim": psnr[1], "device_s": total_dev, "backward_fraction": live,
           "forward_fraction": prof["evaluated"], "kernels": {}}
    if steady_spr is not None:
        res["steady_samples_per_s"] = steady_spr * n_rays / ss_time
    print("bench fastpath: %s; fast on data/objects at 1/%d (%dx%d grids: finest %s, 2^%d slots, occupancy %s^3), %d steps"
          % (res["cpu"], a.downscale, 200 // a.downscale, 200 // a.downscale, cfg["hash_max_res"],
             cfg["hash_log2_size"], cfg["occ_res"], a.steps))
    print("tunables: %s" % res["tunables"])
    print("machine (the better of probes before and after the runs): FMA peak %.0f GFLOP/s (%s), stream %.1f GB/s "
          "(%s), random gathers %.3f G/s from 8 MB (%s; %.3f from 256 MB)"
          % (m["fma_gflops"], " / ".join("%.0f" % pr["fma_gflops"] for pr in probes), m["stream_gbs"],
             " / ".join("%.1f" % pr["stream_gbs"] for pr in probes), m["gather8mb_greads"],
             " / ".join("%.3f" % pr["gather8mb_greads"] for pr in probes), m["gather256mb_greads"]))
    rng = lambda k: ("" if len(mine) < 2 else " (%.0f-%.0f over %d runs)" % (
        res[k + "_spread"]["min"], res[k + "_spread"]["max"], len(mine)))
    print("steady state (steps %d-%d): %.0f ms a step, %.0f rays/s%s, %s samples a ray there%s; whole run %.0f "
          "rays/s%s (%.1f samples a ray); held-out %.2f dB / %.4f (20 test views)"
          % (w0, w1, 1000 * ss_time, n_rays / ss_time, rng("steady_rays_per_s"),
             "%.1f" % steady_spr if steady_spr is not None else "?",
             ", %.0f samples/s" % res["steady_samples_per_s"] if steady_spr is not None else "",
             n_rays / whole, rng("whole_rays_per_s"), spr, psnr[0], psnr[1]))
    print("forward over %.1f%% of the samples (in rounds: each ray's next samples only while it lives): the rows "
          "of %s below count those" % (100 * prof["evaluated"], ", ".join(FORWARD)))
    print("backward over %.1f%% of the samples (the rest past their ray's termination, dropped first): the rows "
          "of %s below count those" % (100 * live, ", ".join(LIVE_ONLY)))
    if theirs:
        bspr = base_runs[0]["spr"]
        rs = spread([b["ss"] / x["ss"] for b, x in zip(theirs, mine)])
        rw = spread([x["whole"] / b["whole"] for b, x in zip(theirs, mine)])
        res["baseline"] = {"commit": rev, "steady_rays_per_s": med("steady", theirs),
                           "whole_rays_per_s": med("whole", theirs), "samples_per_ray": bspr,
                           "steady_samples_per_ray": theirs[0]["spr"],
                           "steady_rays_per_s_spread": spread([x["steady"] for x in theirs]),
                           "whole_rays_per_s_spread": spread([x["whole"] for x in theirs]),
                           "psnr": base_psnr[0], "ssim": base_psnr[1]}
        res["ratio_steady"], res["ratio_whole"] = rs["median"], rw["median"]
        res["ratio_steady_spread"], res["ratio_whole_spread"] = rs, rw
        pair = lambda r: "%.2fx" % r["median"] + ("" if len(mine) < 2 else " (%.2f-%.2f)" % (r["min"], r["max"]))
        print("baseline %s, same run%s: steady %.0f rays/s (%s samples a ray there), whole run %.0f rays/s (%.1f "
              "samples a ray), held-out %.2f dB / %.4f; this build %s steady, %s whole run, %+.2f dB"
              % (rev, "" if len(mine) < 2 else ", medians of %d alternating runs each" % len(mine),
                 med("steady", theirs), "%.1f" % theirs[0]["spr"] if theirs[0]["spr"] is not None else "?",
                 med("whole", theirs), bspr, base_psnr[0], base_psnr[1], pair(rs), pair(rw),
                 psnr[0] - base_psnr[0]))
    if timed_runs:
        prof_ck = ckpt_digest(run)
        same = all(r["ckpt"] == prof_ck for r in timed_runs)
        res["rerun_identical"] = same
        pss = speeds(prof)["ss"]
        res["profiled_steady_ms_per_step"] = 1000 * pss
        print("rerun (the profiled run below against the %s): checkpoint%s %s; profiling costs %.0f%% a step"
              % ("timed one" if len(timed_runs) == 1 else "%d timed ones" % len(timed_runs),
                 "" if len(timed_runs) == 1 else "s", "bit-identical" if same else "DIFFER",
                 100 * (pss / ss_time - 1)))
    print("| kernel | time | share | flops / sample | bytes / sample | GFLOP/s (of peak) | GB/s (of stream) | gathers or read-modify-writes / s (of the 8 MB gather rate) |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for name in sorted(prof_dev, key=lambda k: -prof_dev[k]["s"]):
        s = prof_dev[name]["s"]
        row = {"s": s, "share": s / total_dev}
        w = work.get(name)
        cells = ["", "", "", "", ""]
        if w and s > 0:
            ns = samples_all * (live if name in LIVE_ONLY else prof["evaluated"] if name in FORWARD else 1.0)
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
