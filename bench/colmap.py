#!/usr/bin/env python3
"""bench/run colmap: `nerfcl colmap` live on captures of different kinds,
no option given (the suite replays the garden's recorded matches instead:
COLMAP's matching is most of the stage's time and differs from run to run).

Per capture and run: the stage's wall time and each COLMAP stage's (from
the stage's own "done (N s)" lines), the photos registered and the tries'
outcome ("taking the try with ..."), and the poses against the truth after
a similarity (tests/test_colmap --align: the fraction registered, the worst
centre as a percentage of the cameras' extent, the worst rotation).  Then
min / median / max over the runs.  Default captures: data/forward/images
(48 forward-facing photos, true poses in data/forward/transforms.json) and
data/garden/photos (96 photos all around a table, data/garden/transforms.json)."""
import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

from host import cpu_name

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
NERFCL = os.path.join(ROOT, "build", "nerfcl")
ALIGN = os.path.join(ROOT, "build", "tests", "test_colmap")
CAPTURES = {
    "forward": ("data/forward/images", "data/forward/transforms.json"),
    "garden": ("data/garden/photos", "data/garden/transforms.json"),
}


def colmap_version():
    try:
        out = subprocess.run(["colmap", "help"], capture_output=True, text=True).stdout
        m = re.search(r"COLMAP ([0-9][^\s]*)", out)
        return m.group(1) if m else "unknown"
    except OSError:
        return None


def one_run(name, photos, truth, work):
    out = os.path.join(work, name)
    shutil.rmtree(out, ignore_errors=True)
    shutil.rmtree(out + ".partial", ignore_errors=True)
    t0 = time.time()
    p = subprocess.run([NERFCL, "colmap", os.path.join(ROOT, photos), "--out", out],
                       capture_output=True, text=True)
    wall = time.time() - t0
    log = p.stdout
    stages = {}
    for m in re.finditer(r"^\[\d/4\] ([a-z ]+?)(?: \(.*\))? \.\.\. (?:done|failed) \((\d+) s\)", log, re.M):
        stages[m.group(1)] = stages.get(m.group(1), 0) + int(m.group(2))
    m = re.search(r"^taking the try with (.*): (\d+) photos registered reliably", log, re.M)
    r = {"capture": name, "exit": p.returncode, "wall_s": round(wall, 1), "stages_s": stages,
         "try": m.group(1) if m else None, "reliable": int(m.group(2)) if m else None,
         "error": p.stderr.strip().splitlines()[-1] if p.returncode and p.stderr.strip() else None}
    m = re.search(r"^scene .*: (\d+) registered photos", log, re.M)
    r["registered"] = int(m.group(1)) if m else 0
    m = re.search(r"^left out as unreliable: (.*)$", log, re.M)  # the taken try's, once
    out_list = m.group(1).split("), ") if m else []
    r["left_out"] = len(out_list)
    r["left_out_few_points"] = sum(1 for e in out_list if re.search(r"\(\d+ points\)?$", e))
    if p.returncode == 0:
        m = re.search(r"^nerfcl colmap: (\d+) photos in ", log, re.M)  # the stage's own count
        n = int(m.group(1)) if m else 0
        a = subprocess.run([ALIGN, "--align", os.path.join(out, "sparse"), os.path.join(ROOT, truth), str(n),
                            "0", "100", "180"], capture_output=True, text=True)
        m = re.search(r"registered (\d+) of (\d+) .*worst centre ([0-9.]+)% of the extent, worst rotation ([0-9.]+) deg",
                      a.stdout + a.stderr)
        if m:
            r.update(photos=int(m.group(2)), worst_centre_pct=float(m.group(3)), worst_rot_deg=float(m.group(4)))
    shutil.rmtree(out, ignore_errors=True)
    shutil.rmtree(out + ".partial", ignore_errors=True)
    return r


def spread(vals):
    vals = [v for v in vals if v is not None]
    if not vals:
        return "-"
    return "%g / %g / %g" % (min(vals), statistics.median(vals), max(vals))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1, help="runs per capture (COLMAP differs between runs)")
    ap.add_argument("--captures", default="forward,garden", help="forward, garden, or PHOTOS:TRANSFORMS pairs")
    ap.add_argument("--json", help="write every run's figures here")
    a = ap.parse_args()
    ver = colmap_version()
    if ver is None:
        sys.exit("bench/run colmap: the colmap program is not installed (apt-get install colmap)")
    caps = []
    for c in a.captures.split(","):
        if c in CAPTURES:
            caps.append((c,) + CAPTURES[c])
        elif ":" in c:
            ph, tr = c.split(":", 1)
            caps.append((os.path.basename(os.path.normpath(ph)), ph, tr))
        else:
            sys.exit("bench/run colmap: unknown capture '%s' (forward, garden or PHOTOS:TRANSFORMS)" % c)
    print("bench colmap: %s, %d cores, COLMAP %s, %d run(s) a capture" % (cpu_name(), os.cpu_count(), ver, a.runs))
    runs = []
    with tempfile.TemporaryDirectory(prefix="nerfcl-bench-colmap-") as work:
        for name, photos, truth in caps:
            for i in range(a.runs):
                r = one_run(name, photos, truth, work)
                runs.append(r)
                print("  %s run %d: exit %d, %.0f s (%s), %s, %s registered (%d left out as unreliable, %d of them "
                      "on too few points)%s" % (
                    name, i + 1, r["exit"], r["wall_s"],
                    ", ".join("%s %d" % kv for kv in r["stages_s"].items()), r["try"] or "no try taken",
                    r["registered"], r["left_out"], r["left_out_few_points"], "" if "worst_centre_pct" not in r else
                    ", worst centre %.2f%% / rotation %.2f deg" % (r["worst_centre_pct"], r["worst_rot_deg"])))
                if r["error"]:
                    print("    " + r["error"])
    print("\n| capture | runs | wall s (min / median / max) | matching s | registered | left out (on too few points) "
          "| worst centre % | worst rotation deg |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for name, _, _ in caps:
        rs = [r for r in runs if r["capture"] == name]
        print("| %s | %d | %s | %s | %s | %s (%s) | %s | %s |" % (
            name, len(rs), spread([r["wall_s"] for r in rs]),
            spread([r["stages_s"].get("feature matching") for r in rs]),
            spread([r["registered"] for r in rs]), spread([r["left_out"] for r in rs]),
            spread([r["left_out_few_points"] for r in rs]), spread([r.get("worst_centre_pct") for r in rs]),
            spread([r.get("worst_rot_deg") for r in rs])))
    if a.json:
        tmp = a.json + ".tmp"
        with open(tmp, "w") as f:
            json.dump({"cpu": cpu_name(), "cores": os.cpu_count(), "colmap": ver, "runs": runs}, f, indent=1)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, a.json)


if __name__ == "__main__":
    main()
