#!/usr/bin/env python3
"""bench/run mpi: data-parallel training on this machine, measured, and a
scaling model from the measurements.

Measured (same settings, same steps): one process with 2 OpenCL threads;
mpirun -n 2 with one thread per rank (each rank bound to a core); mpirun
-n 1 with 2 threads (the ranks' path alone: read back, pack, add on the
host).  Time per step from RUN/metrics.csv after a warm-up, the split of
rank 0's step (its passes, waiting at the barrier for the slowest rank,
the exchange: gather + the ordered sums + write back) and the bytes rank 0
sent per step (as sent: hash levels sparse where smaller; and had every
block gone dense), from nerfcl's own 'mpi:' line.  The 2-rank checkpoint
is compared with the plain one (the bits must be the same).

The model (on paper, printed after): the global batch fixed, P = max(P0, N)
passes for N ranks, each rank's compute C1 / N (C1: the whole batch on one
thread, measured), an allgather over a ring ((N - 1) / N of all P pass
records through each link, plus (N - 1) hops of latency), and the host's
ordered sums of all P records at the measured rate.  Pass records are taken
at their measured size (fast: sparse hash levels at the measured touched
fraction, an upper bound for smaller passes; paper: its dense MLPs)."""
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
NERFCL = os.path.join(ROOT, "build", "nerfcl")
MPI = ["mpirun", "--allow-run-as-root", "--oversubscribe"]


def run(cmd, threads, out):
    env = dict(os.environ, POCL_MAX_PTHREAD_COUNT=str(threads))
    p = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit("bench mpi: %s failed:\n%s" % (" ".join(cmd), p.stderr[-2000:]))
    text = p.stdout
    rows = [l.split(",") for l in open(os.path.join(out, "metrics.csv")).read().split("\n")[1:] if l]
    steps = [(int(r[0]), float(r[1])) for r in rows]
    return text, steps


def per_step(steps, warm):
    s = [x for x in steps if x[0] >= warm]
    return (s[-1][1] - s[0][1]) / (s[-1][0] - s[0][0])


def mpi_line(text):
    m = re.search(r"mpi: (\d+) ranks, rank 0 per step: passes ([\d.]+) ms, waiting ([\d.]+) ms, exchange ([\d.]+) ms; "
                  r"sent ([\d.]+) KB a step \(dense ([\d.]+) KB; (\d+)% of the hash-grid blocks sparse; a pass touched "
                  r"(\d+)% of a level's slots\)", text)
    if not m:
        sys.exit("bench mpi: no 'mpi:' line in nerfcl's output")
    k = ["ranks", "passes_ms", "wait_ms", "exchange_ms", "sent_kb", "dense_kb", "sparse_pct", "touched_pct"]
    return dict(zip(k, [float(v) for v in m.groups()]))


def model(c1_s, p0, rec_bytes, sum_rate, link_gbit, n, latency=5e-6):
    """seconds per step for n ranks"""
    P = max(p0, n)
    v = P * rec_bytes
    net = 0.0 if n == 1 else (n - 1) / n * v * 8 / (link_gbit * 1e9) + (n - 1) * latency
    return c1_s / n + net + v / sum_rate


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=120)
    ap.add_argument("--downscale", type=int, default=2)
    ap.add_argument("--chunk", type=int, default=256, help="rays per pass (fast's 1024-ray batch: 4 passes)")
    ap.add_argument("--json", help="write the figures here")
    a = ap.parse_args()
    if not shutil.which("mpirun"):
        sys.exit("bench mpi: no mpirun (apt-get install openmpi-bin libopenmpi-dev)")
    tmp = tempfile.mkdtemp(prefix="nerfcl-mpi-")
    data = os.path.join(ROOT, "data", "objects")
    base = ["train", data, "--preset", "fast", "--downscale", str(a.downscale), "--steps", str(a.steps),
            "--set", "chunk=%d" % a.chunk, "--set", "eval_every=0", "--set", "log_every=10"]
    warm = 20
    res = {"cpu": cpu_name(), "steps": a.steps, "downscale": a.downscale, "chunk": a.chunk}
    o = os.path.join(tmp, "plain")
    _, st = run([NERFCL] + base + ["--out", o], 2, o)
    res["plain_2threads_ms"] = 1000 * per_step(st, warm)
    o2 = os.path.join(tmp, "n2")
    txt, st = run(MPI + ["-n", "2", "--bind-to", "core", NERFCL] + base + ["--out", o2], 1, o2)
    res["mpi2_1thread_ms"] = 1000 * per_step(st, warm)
    res["mpi2"] = mpi_line(txt)
    same = open(os.path.join(o, "ckpt.safetensors"), "rb").read() == open(os.path.join(o2, "ckpt.safetensors"), "rb").read()
    res["mpi2_bit_identical"] = same
    o1 = os.path.join(tmp, "n1")
    txt, st = run(MPI + ["-n", "1", "--bind-to", "none", NERFCL] + base + ["--out", o1], 2, o1)
    res["mpi1_2threads_ms"] = 1000 * per_step(st, warm)
    res["mpi1"] = mpi_line(txt)
    # the paper preset's pass record and one-thread compute: 2 steps, one rank
    op = os.path.join(tmp, "paper")
    txt, st = run(MPI + ["-n", "1", "--bind-to", "core", NERFCL, "train", data, "--preset", "paper", "--downscale",
                         str(a.downscale), "--steps", "2", "--set", "eval_every=0", "--set", "log_every=1",
                         "--out", op], 1, op)
    res["paper1"] = mpi_line(txt)
    shutil.rmtree(tmp, ignore_errors=True)

    m2, m1 = res["mpi2"], res["mpi1"]
    print("bench mpi: %s; objects at 1/%d, fast preset, %d steps, passes of %d rays (time per step after step %d)"
          % (res["cpu"], a.downscale, a.steps, a.chunk, warm))
    print("| run | time per step | rank 0: passes | waiting | exchange | sent per step (dense) |")
    print("| --- | --- | --- | --- | --- | --- |")
    print("| one process, 2 threads | %.0f ms | | | | |" % res["plain_2threads_ms"])
    for name, key, mm in (("mpirun -n 2, 1 thread each", "mpi2_1thread_ms", m2),
                          ("mpirun -n 1, 2 threads (the ranks' path alone)", "mpi1_2threads_ms", m1)):
        print("| %s | %.0f ms | %.0f ms | %.0f ms | %.0f ms | %.0f KB (%.0f KB; %.0f%% of hash levels sparse) |"
              % (name, res[key], mm["passes_ms"], mm["wait_ms"], mm["exchange_ms"], mm["sent_kb"], mm["dense_kb"],
                 mm["sparse_pct"]))
    print("ratio one process / 2 ranks (same run): %.2f; 2-rank checkpoint bit-identical to the plain one: %s"
          % (res["plain_2threads_ms"] / res["mpi2_1thread_ms"], "yes" if same else "NO"))

    # the model's inputs, measured above
    P0_fast = max(1, -(-1024 // a.chunk))
    rec_fast = m1["sent_kb"] * 1024 / P0_fast          # one pass record as sent (sparse levels)
    sum_rate = m1["sent_kb"] * 1024 / (m1["exchange_ms"] / 1000)  # host: gather + ordered sums, bytes/s
    c1_fast = 2 * m2["passes_ms"] / 1000               # the whole batch on one thread (2 ranks x 1 thread)
    p = res["paper1"]
    rec_paper = p["dense_kb"] * 1024 / 4               # paper: 4 passes of 1024 rays, all dense
    c1_paper = p["passes_ms"] / 1000
    res["model_inputs"] = {"fast": {"c1_s": c1_fast, "passes": P0_fast, "record_bytes": rec_fast},
                           "paper": {"c1_s": c1_paper, "passes": 4, "record_bytes": rec_paper},
                           "host_sum_bytes_per_s": sum_rate}
    print("\nscaling model (on paper, from the figures above): seconds per step for N ranks, the batch fixed")
    print("fast: C1 %.2f s, pass record %.0f KB, >= %d passes; paper: C1 %.1f s, pass record %.0f KB, >= 4 passes; "
          "host sums %.2f GB/s" % (c1_fast, rec_fast / 1024, P0_fast, c1_paper, rec_paper / 1024, sum_rate / 1e9))
    ns = [1, 2, 4, 8, 16, 32, 64]
    print("| preset, link | " + " | ".join("N=%d" % n for n in ns) + " | best N |")
    print("| --- |" + " --- |" * (len(ns) + 1))
    res["model"] = {}
    for preset, c1, p0, rec in (("fast", c1_fast, P0_fast, rec_fast), ("paper", c1_paper, 4, rec_paper)):
        for link in (10, 100):
            t = [model(c1, p0, rec, sum_rate, link, n) for n in ns]
            best = ns[t.index(min(t))]
            res["model"]["%s_%dG" % (preset, link)] = dict(zip(map(str, ns), t))
            print("| %s, %d Gbit/s | %s | %d |" % (preset, link, " | ".join("%.3f" % x for x in t), best))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(res, f, indent=1)


if __name__ == "__main__":
    main()
