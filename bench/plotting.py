"""Shared by the bench scripts: matplotlib in build/bench-venv (installed
from PyPI the first time), and one line plot of a CSV's columns."""
import os
import subprocess
import sys


def plot_csv(root, csv_path, png_path, x, y, group=None, xscale=1.0, xlabel='', ylabel='', title=''):
    """Plot column y against column x (divided by xscale), one curve per
    value of column group (or one curve named y); returns True on success."""
    venv = os.path.join(root, 'build', 'bench-venv')
    py = os.path.join(venv, 'bin', 'python')
    if not os.path.exists(py):
        subprocess.run([sys.executable, '-m', 'venv', venv])
    if subprocess.run([py, '-c', 'import matplotlib'], capture_output=True).returncode != 0:
        subprocess.run([py, '-m', 'pip', 'install', '-q', 'matplotlib'])
    script = ("import csv, matplotlib; matplotlib.use('Agg'); import matplotlib.pyplot as plt\n"
              "r = list(csv.DictReader(open(%r)))\n"
              "groups = list(dict.fromkeys(x[%r] for x in r)) if %r else [None]\n"
              "for g in groups:\n"
              "    q = [x for x in r if g is None or x[%r] == g]\n"
              "    plt.plot([float(x[%r]) / %r for x in q], [float(x[%r]) for x in q], 'o-' if g else '-',\n"
              "             label=g or %r)\n"
              "plt.xlabel(%r); plt.ylabel(%r); plt.grid(True); plt.legend(); plt.title(%r)\n"
              "plt.savefig(%r, dpi=100)\n"
              % (csv_path, group or '', group, group or '', x, xscale, y, y, xlabel, ylabel, title, png_path))
    return subprocess.run([py, '-c', script]).returncode == 0
