#!/usr/bin/env python3
"""bench/run tune [--out FILE] [--reps N]

Sweeps the GEMM tunables (register block TM x VN vectors of VW, work-group
size, weight-gradient chunk) on the linear layer's training shape (65536 x 256 -> 256),
forward plus backward, and writes the fastest per device into the tuning file
nerfcl reads at start ($NERFCL_TUNE_FILE, default ~/.cache/nerfcl/tune.json).
Every variant stays under the kernel-vs-reference tests: run them with
NERFCL_TUNE=TM,VW,WG0,WG1,VN to check a setting."""
import argparse
import json
import os
import subprocess

here = os.path.dirname(os.path.abspath(__file__))
bench = os.path.join(os.path.dirname(here), 'build', 'bench', 'bench_ops')


def measure(env_extra, reps):
    env = dict(os.environ)
    env.update(env_extra)
    total = 0.0
    for op in ('linear_fwd', 'linear_bwd'):
        out = subprocess.run([bench, '--only', op, '--reps', str(reps), '--no-ref'], env=env,
                             capture_output=True, text=True, check=True).stdout
        line = [l for l in out.splitlines() if l.startswith(op)][-1]
        total += float(line.split()[2])
    return total


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--out', default=os.environ.get('NERFCL_TUNE_FILE') or
                    os.path.expanduser('~/.cache/nerfcl/tune.json'))
    ap.add_argument('--reps', type=int, default=3)
    a = ap.parse_args()
    dev = subprocess.run([bench, '--only', 'none', '--no-ref'], capture_output=True, text=True,
                         env=dict(os.environ, NERFCL_AUTOTUNE='0')).stdout
    device = dev.splitlines()[0].split('device: ')[1].split(';')[0]
    best = None
    for tm in (4, 8, 12, 16):
        for vw in (8, 16):
            for vn in (1, 2):
                if tm * vn > 16:  # more accumulators than vector registers
                    continue
                for wg in ((16, 1), (8, 1), (16, 4)):
                    tune = '%d,%d,%d,%d,%d' % (tm, vw, wg[0], wg[1], vn)
                    ms = measure({'NERFCL_TUNE': tune}, a.reps)
                    print('TM %2d VW %2d VN %d wg %2dx%d: fwd+bwd %8.1f ms' % (tm, vw, vn, wg[0], wg[1], ms),
                          flush=True)
                    if best is None or ms < best[0]:
                        best = (ms, tm, vw, vn, wg)
    ms, tm, vw, vn, wg = best
    tune = '%d,%d,%d,%d,%d' % (tm, vw, wg[0], wg[1], vn)
    bestk = None
    for kc in (256, 512, 1024, 2048):
        t = measure({'NERFCL_TUNE': tune, 'NERFCL_KCHUNK': str(kc)}, a.reps)
        print('kchunk %5d: fwd+bwd %8.1f ms' % (kc, t), flush=True)
        if bestk is None or t < bestk[0]:
            bestk = (t, kc)
    table = {}
    if os.path.exists(a.out):
        try:
            table = json.load(open(a.out))
        except ValueError:
            table = {}
    table[device] = {'TM': tm, 'VW': vw, 'VN': vn, 'wg': list(wg), 'kchunk': bestk[1],
                     'fwd_bwd_ms': round(bestk[0], 1)}
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    tmp = a.out + '.tmp.%d' % os.getpid()  # temp file, fsync, rename: nerfcl may read it meanwhile
    with open(tmp, 'w') as f:
        json.dump(table, f, indent=1)
        f.write('\n')
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, a.out)
    print('%s: TM %d VW %d VN %d wg %dx%d kchunk %d -> %s' % (device, tm, vw, vn, wg[0], wg[1], bestk[1], a.out))


if __name__ == '__main__':
    main()
