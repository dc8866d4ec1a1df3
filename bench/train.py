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

from plotting import plot_csv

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
    if plot_csv(root, os.path.join(a.out, 'train_curve.csv'), os.path.join(a.out, 'train_curve.png'), 'time_s',
                'val_psnr', xscale=60.0, xlabel='training time (min)', ylabel='held-out PSNR (dB)',
                title='nerfcl small preset on data/objects (100x100), 2 CPU cores'):
        print('plot: %s' % os.path.join(a.out, 'train_curve.png'))


if __name__ == '__main__':
    main()
