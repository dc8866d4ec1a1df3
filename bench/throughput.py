#!/usr/bin/env python3
"""bench/run throughput [--json FILE] [--reps N] [--no-torch]

Measures in one run: the FP32 FMA peak (bench/fma_peak.c), OpenBLAS sgemm on
the MLP's layer shape (with and without OPENBLAS_CORETYPE, and which kernel
ran), nerfcl's MLP forward and forward+backward (paper 8x256 and narrow 3x64,
65536 samples), one paper-config training iteration (1024 rays, 64 + 128
samples, both nets, Adam) in nerfcl and the same math in PyTorch on the CPU
with the same thread count; prints the table with ratios."""
import argparse
import json
import os
import subprocess
import sys

here = os.path.dirname(os.path.abspath(__file__))
root = os.path.dirname(here)
build = os.path.join(root, 'build')


def run(cmd, env=None, check=True):
    r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    if check and r.returncode != 0:
        sys.exit('bench: %s failed:\n%s' % (' '.join(cmd), r.stderr[-2000:]))
    return r.stdout


def torch_python():
    """A venv with torch from PyPI (bench only), made once under build/."""
    venv = os.path.join(build, 'bench-venv')
    py = os.path.join(venv, 'bin', 'python')
    if os.path.exists(py) and subprocess.run([py, '-c', 'import torch'], capture_output=True).returncode == 0:
        return py
    print('bench: installing torch into %s (once, about 5 GB)' % venv, flush=True)
    if subprocess.run([sys.executable, '-m', 'venv', venv]).returncode != 0:
        return None
    if subprocess.run([py, '-m', 'pip', 'install', '-q', 'torch', 'numpy']).returncode != 0:
        return None
    return py


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--json')
    ap.add_argument('--reps', type=int, default=3)
    ap.add_argument('--no-torch', action='store_true')
    a = ap.parse_args()
    nproc = os.cpu_count()
    fig = {}
    fig['fma_peak_gflops'] = float(run([os.path.join(build, 'bench', 'fma_peak'), '2']).split()[0])
    sg = os.path.join(build, 'bench', 'sgemm_blas')
    shape = ['65536', '256', '256', '5']
    if os.path.exists(sg):
        out = run([sg] + shape).split()
        fig['sgemm_gflops'] = float(out[0])
        fig['sgemm_kernel'] = out[1]
        env = dict(os.environ)
        env.pop('OPENBLAS_CORETYPE', None)
        env.pop('OPENBLAS_L2_SIZE', None)
        out2 = run([sg] + shape, env=env).split()
        fig['sgemm_unpinned_gflops'] = float(out2[0])
        fig['sgemm_unpinned_kernel'] = out2[1]
        fig['openblas_coretype_env'] = os.environ.get('OPENBLAS_CORETYPE', '')
    else:
        print('bench: OpenBLAS not found (apt-get install libopenblas-dev); sgemm skipped')
    nc = json.loads(run([os.path.join(build, 'bench', 'bench_throughput'), '--reps', str(a.reps)]))
    fig.update(nc)
    if not a.no_torch:
        py = torch_python()
        if py:
            t = json.loads(run([py, os.path.join(here, 'torch_step.py'), '--reps', str(a.reps),
                                '--threads', str(nproc)]).strip().splitlines()[-1])
            fig.update(t)
        else:
            print('bench: torch could not be installed; PyTorch step skipped')
    peak = fig['fma_peak_gflops']
    # the % sgemm column against the faster of the two OpenBLAS runs: an
    # environment's OPENBLAS_CORETYPE can pin a kernel half as fast (Haswell's
    # on an AVX-512 Zen 5: 145 against 318 GFLOP/s unpinned)
    sgemm = max(fig.get('sgemm_gflops') or 0, fig.get('sgemm_unpinned_gflops') or 0) or None
    print('\ndevice: %s; %d cores; tunables: %s; each figure is the median of %d runs after a warm-up (the MLP\n'
          'rows: the rates at the slowest and fastest run beside it)\n' % (fig['device'], nproc, fig['tunables'], a.reps))
    print('%-40s %12s %10s %10s %16s' % ('what', 'GFLOP/s', '% peak', '% sgemm', 'min - max'))
    def row(name, g, key=None):
        spread = ''
        if key and key + '_s_min' in fig: # GFLOP/s at the slowest and the fastest run
            spread = '%.1f - %.1f' % (g * fig[key + '_s'] / fig[key + '_s_max'], g * fig[key + '_s'] / fig[key + '_s_min'])
        print('%-40s %12.1f %9.0f%% %9s %16s' % (name, g, 100 * g / peak, ('%.0f%%' % (100 * g / sgemm)) if sgemm else '-',
                                                spread))
    row('FMA peak (fma_peak, all cores)', peak)
    if sgemm:
        row('OpenBLAS sgemm 65536x256x256 (%s)' % fig['sgemm_kernel'], fig['sgemm_gflops'])
        row('  without OPENBLAS_CORETYPE (%s)' % fig['sgemm_unpinned_kernel'], fig['sgemm_unpinned_gflops'])
    row('nerfcl MLP 8x256 skip5 forward', fig['mlp256_fwd_gflops'], 'mlp256_fwd')
    row('nerfcl MLP 8x256 skip5 forward+backward', fig['mlp256_fwdbwd_gflops'], 'mlp256_fwdbwd')
    row('nerfcl MLP 3x64 forward', fig['mlp64_fwd_gflops'], 'mlp64_fwd')
    row('nerfcl MLP 3x64 forward+backward', fig['mlp64_fwdbwd_gflops'], 'mlp64_fwdbwd')
    def spread(key): # min / median / max seconds
        return '%8.3f s (min %.3f, max %.3f)' % (fig[key], fig.get(key + '_min', fig[key]), fig.get(key + '_max', fig[key]))
    print('\npaper-config iteration (%d rays, 64+128 samples, 2 nets, Adam):' % fig['paper_iter_rays'])
    print('  nerfcl  %s' % spread('paper_iter_s'))
    if 'torch_paper_iter_s' in fig:
        print('  PyTorch %s  (torch %s, %d threads)' % (spread('torch_paper_iter_s'), fig['torch_version'], fig['torch_threads']))
        print('  ratio   %8.2fx faster than PyTorch (medians; %.2fx - %.2fx from the extremes)' % (
            fig['torch_paper_iter_s'] / fig['paper_iter_s'],
            fig.get('torch_paper_iter_s_min', fig['torch_paper_iter_s']) / fig.get('paper_iter_s_max', fig['paper_iter_s']),
            fig.get('torch_paper_iter_s_max', fig['torch_paper_iter_s']) / fig.get('paper_iter_s_min', fig['paper_iter_s'])))
    if a.json:
        with open(a.json, 'w') as f:
            json.dump(fig, f, indent=1)
            f.write('\n')


if __name__ == '__main__':
    main()
