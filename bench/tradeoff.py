#!/usr/bin/env python3
"""bench/run tradeoff [--presets preview,fast,small] [--budgets 1,3,10] [--downscale 2] [--views 20]
                     [--sweep] [--sweep-minutes 2] [--ablation M,..] [--out DIR]

The measured speed/accuracy trade on data/objects: each preset trains once
for the longest budget, saving snapshots at the shorter ones (train
--snapshots), and each snapshot is evaluated on the test split (PSNR, SSIM).
Writes DIR/tradeoff.csv and DIR/tradeoff.png (PSNR against training time,
one curve per preset), with each preset's render time for a 200x200 frame
and its marching statistics.  --sweep also moves one knob at a time around
`fast` (towards the cheaper side: fewer samples, a coarser march step, a
smaller table, fewer levels, a narrower MLP, fewer rays, no view
dependence) for --sweep-minutes each and writes DIR/sweep.csv.

A snapshot at M minutes is what an M-minute run of the same preset would
end with: the learning rate follows the preset's step schedule (iters), and
a budget only stops the run, so one run per preset (and per ablation
variant) gives every budget.  --ablation 3,10 likewise trains each variant
for the longest and scores its snapshots at the shorter."""
import argparse
import csv
import json
import os
import re
import subprocess
import sys

from plotting import plot_csv

here = os.path.dirname(os.path.abspath(__file__))
root = os.path.dirname(here)
nerfcl = os.path.join(root, 'build', 'nerfcl')
data = os.path.join(root, 'data', 'objects')


def run(cmd):
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.stderr.write('bench: %s failed (exit %d): %s\n' % (' '.join(cmd), p.returncode, p.stderr.strip()))
    return p.stdout + p.stderr


def evaluate(rundir, views):
    run([nerfcl, 'eval', rundir, '--limit', str(views)])
    e = json.load(open(os.path.join(rundir, 'eval.json')))
    return e['step'], e['psnr'], e['ssim']


def run_end(rundir):
    """the training's wall time at its last logged step (metrics.csv), in minutes, and whether that step ended its
    schedule (config.json's iters) rather than its budget"""
    rows = metrics(rundir)
    iters = json.load(open(os.path.join(rundir, 'config.json'))).get('iters', 0)
    if not rows:
        return 0.0, False
    return float(rows[-1]['time_s']) / 60, int(rows[-1]['step']) >= iters > 0


def render_time(rundir):
    """seconds per 200x200 frame (full resolution of data/objects)"""
    log = run([nerfcl, 'render', rundir, '--downscale', '1', '--limit', '2', '--out', os.path.join(rundir, 'r200')])
    m = re.search(r'([0-9.]+) s per 200x200 frame', log)
    return float(m.group(1)) if m else float('nan')


def march_stats(log):
    m = re.search(r'marching: ([0-9.]+) samples per ray on average, ([0-9.]+)% of the steps skipped', log)
    return (float(m.group(1)), float(m.group(2))) if m else (float('nan'), float('nan'))


def rate(log):
    its = re.findall(r'([0-9.]+) it/s', log)
    return float(its[-1]) if its else float('nan')


def metrics(rd):
    with open(os.path.join(rd, 'metrics.csv'), newline='') as f:
        return list(csv.DictReader(f))


def minutes_list(s):
    """'3,10' -> [3.0, 10.0], the longest last"""
    return sorted(float(b) for b in s.split(','))


def train_psnr_window(rows, s0, s1):
    """the mean training-batch PSNR of a run's logged steps s0..s1 (its metrics.csv rows)"""
    v = [float(r['train_psnr']) for r in rows if s0 <= int(r['step']) <= s1]
    return sum(v) / len(v) if v else float('nan')


def train_budgets(rd, preset, sets, budgets, a):
    """one run of PRESET (with --set SETS) for the longest budget, snapshots at the shorter; returns its log and,
    per budget, (minutes, step, psnr, ssim, the minute its schedule ended or None, whether that was before this
    budget: then its last step is what the budget gets)"""
    subprocess.run(['rm', '-rf', rd])
    cmd = [nerfcl, 'train', data, '--out', rd, '--preset', preset, '--downscale', str(a.downscale),
           '--minutes', '%g' % budgets[-1], '--set', 'eval_every=0']
    for v in sets:
        cmd += ['--set', v]
    snaps = ','.join('%g' % b for b in budgets[:-1])
    if snaps:
        cmd += ['--snapshots', snaps]
    log = run(cmd)
    ended, finished = run_end(rd)
    scores = []
    for b in budgets:
        early = finished and ended < b
        d = rd if b == budgets[-1] or early else os.path.join(rd, 'snap_%gmin' % b)
        step, psnr, ssim = evaluate(d, a.views)
        scores.append((b, step, psnr, ssim, ended if finished else None, early))
    return log, scores


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--presets', default='preview,fast,small')
    ap.add_argument('--budgets', default='1,3,10')
    ap.add_argument('--downscale', type=int, default=2)
    ap.add_argument('--views', type=int, default=20)
    ap.add_argument('--sweep', action='store_true')
    ap.add_argument('--sweep-minutes', type=float, default=1)
    ap.add_argument('--ablation', default='', metavar='MIN,..',
                    help="also the paper's ablation: the full `small` model against no positional encoding, no view "
                    "dependence and no hierarchical sampling, at each budget (equal wall time; one run a variant, "
                    "scored at its snapshots)")
    ap.add_argument('--out', default=os.path.join(root, 'bench', 'results'))
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    work = os.path.join(root, 'build', 'bench-tradeoff')
    os.makedirs(work, exist_ok=True)
    # a private copy of the binary and the presets: rebuilding or editing
    # the tree while the bench runs (an hour) must not change it
    global nerfcl
    subprocess.run(['cp', nerfcl, os.path.join(work, 'nerfcl')], check=True)
    nerfcl = os.path.join(work, 'nerfcl')
    subprocess.run(['rm', '-rf', os.path.join(work, 'presets')])
    subprocess.run(['cp', '-r', os.path.join(root, 'data', 'presets'), os.path.join(work, 'presets')], check=True)
    os.environ['NERFCL_PRESETS'] = os.path.join(work, 'presets')
    budgets = minutes_list(a.budgets)
    rows = []
    for preset in [p for p in a.presets.split(',') if p]:  # --presets '': the ablation or sweep alone
        rd = os.path.join(work, preset)
        log, scores = train_budgets(rd, preset, [], budgets, a)
        spr, skip = march_stats(log)
        its = rate(log)
        r200 = render_time(rd)
        for b, step, psnr, ssim, ended, early in scores:
            rows.append(dict(preset=preset, minutes=b, steps=step, test_psnr=round(psnr, 3), test_ssim=round(ssim, 4),
                             it_per_s=its, render_s_200=r200, samples_per_ray=spr, skipped_pct=skip,
                             schedule_ended_min=round(ended, 2) if ended is not None else ''))
            print('%-8s %5.1f min  step %6d  psnr %6.2f dB  ssim %.4f  (%.2f it/s, render %.2f s/200x200, '
                  '%.1f samples/ray, %.1f%% skipped)%s' % (preset, b, step, psnr, ssim, its, r200, spr, skip,
                  '  (its schedule ended at %.2f min)' % ended if early else ''), flush=True)
    if rows:  # the table (and its plot below) only from a run that made it
        with open(os.path.join(a.out, 'tradeoff.csv'), 'w', newline='') as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
            w.writeheader()
            w.writerows(rows)
        print('table: %s' % os.path.join(a.out, 'tradeoff.csv'))
    if a.sweep:
        knobs = [('n_coarse', [64]), ('march_dt', [0.04]), ('hash_log2_size', [14]), ('hash_levels', [8]),
                 ('width', [32]), ('n_rays', [512]), ('view_dep', [0])]
        sw = []
        for knob, values in [('baseline', [None])] + knobs:
            for v in values:
                rd = os.path.join(work, 'sweep_%s_%s' % (knob, v))
                subprocess.run(['rm', '-rf', rd])
                sets = [] if v is None else ['--set', '%s=%s' % (knob, v)]
                if knob == 'width':
                    sets += ['--set', 'view_width=%s' % v]
                if knob == 'n_rays':
                    sets += ['--set', 'chunk=%s' % v]
                log = run([nerfcl, 'train', data, '--out', rd, '--preset', 'fast', '--downscale', str(a.downscale),
                           '--minutes', '%g' % a.sweep_minutes, '--set', 'eval_every=0'] + sets)
                step, psnr, ssim = evaluate(rd, a.views)
                spr, skip = march_stats(log)
                sw.append(dict(knob=knob, value=v, steps=step, it_per_s=rate(log), test_psnr=round(psnr, 3),
                               test_ssim=round(ssim, 4), samples_per_ray=spr))
                print('sweep %-15s %-6s  step %6d  %.2f it/s  psnr %6.2f dB  ssim %.4f  %.1f samples/ray' %
                      (knob, v, step, rate(log), psnr, ssim, spr), flush=True)
        with open(os.path.join(a.out, 'sweep.csv'), 'w', newline='') as f:
            w = csv.DictWriter(f, fieldnames=list(sw[0].keys()))
            w.writeheader()
            w.writerows(sw)
        print('sweep: %s' % os.path.join(a.out, 'sweep.csv'))
    if a.ablation:
        # NeRF's Table 4 rows on the small preset: PE off (pos_freqs 0: xyz only), view dependence off, the fine
        # net off (n_coarse 64: the same 64 samples a ray as 32 + 32)
        variants = [('full (small)', []), ('no positional encoding', ['pos_freqs=0']),
                    ('no view dependence', ['view_dep=0']), ('no hierarchical sampling', ['n_fine=0', 'n_coarse=64'])]
        ab_budgets = minutes_list(a.ablation)
        runs = [os.path.join(work, 'ablation_%d' % i) for i in range(len(variants))]
        per_variant = []  # each variant's rows, one a budget
        for rd, (name, sets) in zip(runs, variants):
            log, scores = train_budgets(rd, 'small', sets, ab_budgets, a)
            its = rate(log)
            per_variant.append([])
            for b, step, psnr, ssim, ended, early in scores:
                per_variant[-1].append(dict(variant=name, sets=' '.join(sets), minutes=b, steps=step, it_per_s=its,
                                            test_psnr=round(psnr, 3), test_ssim=round(ssim, 4)))
                print('ablation %-26s %5.1f min  step %6d  %.2f it/s  psnr %6.2f dB  ssim %.4f' %
                      (name, b, step, its, psnr, ssim), flush=True)
        # the paper compares at equal steps: each variant's training-batch PSNR (metrics.csv) over the last tenth
        # of the steps the slowest variant reached, the same window for all
        logs = [metrics(rd) for rd in runs]
        last = min(int(m[-1]['step']) if m else 0 for m in logs)
        s0 = last - last // 10
        for (name, _), m, rows_v in zip(variants, logs, per_variant):
            eq = train_psnr_window(m, s0, last)
            for row in rows_v:
                row['train_psnr_steps_%d_%d' % (s0, last)] = round(eq, 3)
            print('ablation %-26s training PSNR over steps %d-%d (equal steps): %.2f dB' % (name, s0, last, eq),
                  flush=True)
        ab = [row for rows_v in per_variant for row in rows_v]
        with open(os.path.join(a.out, 'ablation.csv'), 'w', newline='') as f:
            w = csv.DictWriter(f, fieldnames=list(ab[0].keys()))
            w.writeheader()
            w.writerows(ab)
        print('ablation: %s' % os.path.join(a.out, 'ablation.csv'))
    if rows and plot_csv(root, os.path.join(a.out, 'tradeoff.csv'), os.path.join(a.out, 'tradeoff.png'), 'minutes', 'test_psnr',
                group='preset', xlabel='training time (min)', ylabel='mean test PSNR (dB)',
                title='nerfcl presets on data/objects (100x100), 2 CPU cores'):
        print('plot: %s' % os.path.join(a.out, 'tradeoff.png'))


if __name__ == '__main__':
    main()
