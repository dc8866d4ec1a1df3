#!/usr/bin/env python3
"""bench/run train [--minutes M] [--downscale N] [--out DIR]

Training benchmark on data/objects: iterations/s and rays/s of the paper and
small presets (measured in this run), and the small preset's held-out PSNR
against wall-clock time: DIR/train_curve.csv (from RUN/metrics.csv) and
DIR/train_curve.png (matplotlib, installed into build/bench-venv if missing)."""
import argparse
import csv
import os
import re
import subprocess
import sys

here = os.path.dirname(os.path.abspath(__file__))
root = os.path.dirname(here)
nerfcl = os.path.join(root, 'build', 'nerfcl')
data = os.path.join(root, 'data', 'objects')


def last_rate(log):
    its = re.findall(r'([0-9.]+) it/s\s+([0-9]+) rays/s', log)
    return (float(its[-1][0]), float(its[-1][1])) if its else (float('nan'), float('nan'))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--minutes', type=float, default=5)
    ap.add_argument('--downscale', type=int, default=2)
    ap.add_argument('--out', default=os.path.join(root, 'build', 'bench-train'))
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    rows = []
    # paper preset: two steps are enough for its speed
    run = os.path.join(a.out, 'paper')
    log = subprocess.run([nerfcl, 'train', data, '--out', run, '--preset', 'paper', '--steps', '2',
                          '--downscale', str(a.downscale)], capture_output=True, text=True).stdout
    rows.append(('paper', *last_rate(log)))
    run = os.path.join(a.out, 'small')
    log = subprocess.run([nerfcl, 'train', data, '--out', run, '--preset', 'small', '--minutes', str(a.minutes),
                          '--downscale', str(a.downscale), '--set', 'eval_every=100'],
                         capture_output=True, text=True).stdout
    rows.append(('small', *last_rate(log)))
    print('%-8s %10s %10s' % ('preset', 'it/s', 'rays/s'))
    for r in rows:
        print('%-8s %10.3f %10.0f' % r)
    curve = [(float(r['time_s']), float(r['val_psnr']), int(r['step']))
             for r in csv.DictReader(open(os.path.join(run, 'metrics.csv'))) if r['val_psnr']]
    with open(os.path.join(a.out, 'train_curve.csv'), 'w') as f:
        f.write('time_s,step,val_psnr\n')
        for t, p, s in curve:
            f.write('%.2f,%d,%.4f\n' % (t, s, p))
    print('curve: %s (%d points; last %.2f dB at %.0f s)' % (os.path.join(a.out, 'train_curve.csv'), len(curve),
                                                             curve[-1][1] if curve else float('nan'),
                                                             curve[-1][0] if curve else 0))
    py = os.path.join(root, 'build', 'bench-venv', 'bin', 'python')
    if not os.path.exists(py):
        subprocess.run([sys.executable, '-m', 'venv', os.path.join(root, 'build', 'bench-venv')])
    if subprocess.run([py, '-c', 'import matplotlib'], capture_output=True).returncode != 0:
        subprocess.run([py, '-m', 'pip', 'install', '-q', 'matplotlib'])
    plot = ("import csv, matplotlib; matplotlib.use('Agg'); import matplotlib.pyplot as plt\n"
            "r = list(csv.DictReader(open('%s')))\n"
            "plt.plot([float(x['time_s']) / 60 for x in r], [float(x['val_psnr']) for x in r], label='small')\n"
            "plt.xlabel('training time (min)'); plt.ylabel('held-out PSNR (dB)'); plt.grid(True); plt.legend()\n"
            "plt.title('nerfcl on data/objects (100x100), 2 CPU cores'); plt.savefig('%s', dpi=100)\n"
            % (os.path.join(a.out, 'train_curve.csv'), os.path.join(a.out, 'train_curve.png')))
    if subprocess.run([py, '-c', plot]).returncode == 0:
        print('plot: %s' % os.path.join(a.out, 'train_curve.png'))


if __name__ == '__main__':
    main()
