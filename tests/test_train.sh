#!/bin/sh
# nerfcl train / render end to end on a tiny copy of data/objects (and on
# data/garden, the unbounded model):
# an interrupted-and-resumed run equals an uninterrupted one bit for bit,
# render writes its images and metrics, and bad inputs give one line, exit 2.
nerfcl="$1"; data="$2"; tmp="$3/train-test"; imgcmp="$4"
rm -rf "$tmp"; mkdir -p "$tmp"
pass=0; fail=0
check() { if eval "$2"; then pass=$((pass+1)); else fail=$((fail+1)); echo "FAIL: $1"; fi; }
tiny="--preset small --downscale 8 --set n_rays=128 --set n_coarse=16 --set n_fine=16 --set width=32 --set view_width=16 --set eval_every=2"
"$nerfcl" train "$data" --out "$tmp/a" $tiny --iters 4 > "$tmp/a.log" 2>&1; rc=$?
check "train runs (exit $rc)" "[ $rc -eq 0 ] && [ -f $tmp/a/ckpt.safetensors ] && [ -f $tmp/a/config.json ]"
"$nerfcl" train "$data" --out "$tmp/b" $tiny --iters 4 --steps 2 > "$tmp/b.log" 2>&1
"$nerfcl" train --resume "$tmp/b" > "$tmp/b2.log" 2>&1; rc=$?
check "resume runs (exit $rc)" "[ $rc -eq 0 ] && grep -q 'resumed .* at step 2' $tmp/b2.log"
check "interrupted + resumed = uninterrupted, bit for bit" "cmp -s $tmp/a/ckpt.safetensors $tmp/b/ckpt.safetensors"
# the hash-grid presets resume exactly too: the hash tables and their Adam
# moments, the occupancy density and its probe schedule (every 16 steps; 45
# steps stopped at 21 cross two probes on each side)
resume_exact() { # name, scene, steps, stop at, train options...: runs NAME-a and NAME-b
    n=$1; d=$2; it=$3; st=$4; shift 4
    "$nerfcl" train "$d" --out "$tmp/$n-a" "$@" --iters "$it" > "$tmp/$n-a.log" 2>&1
    "$nerfcl" train "$d" --out "$tmp/$n-b" "$@" --iters "$it" --steps "$st" > "$tmp/$n-b.log" 2>&1
    "$nerfcl" train --resume "$tmp/$n-b" > "$tmp/$n-b2.log" 2>&1; rc=$?
    check "$n: interrupted at $st + resumed = uninterrupted $it steps, bit for bit (exit $rc)" "[ $rc -eq 0 ] && grep -q 'resumed .* at step $st' $tmp/$n-b2.log && cmp -s $tmp/$n-a/ckpt.safetensors $tmp/$n-b/ckpt.safetensors"
}
for preset in fast preview; do
    resume_exact "$preset" "$data" 45 21 --preset $preset --downscale 8 --set n_rays=256 --set eval_every=0
done
"$nerfcl" render "$tmp/a" --limit 2 > "$tmp/r.log" 2>&1; rc=$?
check "render writes images and metrics (exit $rc)" "[ $rc -eq 0 ] && [ -f $tmp/a/render_test/r_0.png ] && [ -f $tmp/a/render_test/metrics.json ] && grep -q 'mean psnr' $tmp/r.log"
"$nerfcl" render "$tmp/a" --cameras orbit --frames 2 > "$tmp/o.log" 2>&1; rc=$?
check "orbit render writes its frames (exit $rc)" "[ $rc -eq 0 ] && [ -f $tmp/a/render_orbit/orbit_0001.png ]"
# the video step runs ffmpeg with an argument vector (no shell): a fake
# ffmpeg on PATH records its arguments; a quote in the output path arrives
# intact as one argument
mkdir -p "$tmp/bin"
printf '#!/bin/sh\nfor a in "$@"; do printf "%%s\\n" "$a"; done > "%s/ffmpeg.args"\n' "$tmp" > "$tmp/bin/ffmpeg"; chmod +x "$tmp/bin/ffmpeg"
PATH="$tmp/bin:$PATH" "$nerfcl" render "$tmp/a" --cameras orbit --frames 2 --out "$tmp/it's here" > "$tmp/ff.log" 2>&1; rc=$?
check "ffmpeg gets the frame pattern and the video path as whole arguments (exit $rc)" "[ $rc -eq 0 ] && grep -qx \"$tmp/it's here/orbit_%04d.png\" $tmp/ffmpeg.args && grep -qx \"$tmp/it's here/orbit.mp4\" $tmp/ffmpeg.args && grep -q 'video ' $tmp/ff.log"
"$nerfcl" render "$tmp/a" --cameras spiral --frames 2 --depth --opacity > "$tmp/sp.log" 2>&1; rc=$?
check "spiral render with depth (PNG + EXR) and opacity maps (exit $rc)" "[ $rc -eq 0 ] && [ -s $tmp/a/render_spiral/spiral_0001.png ] && [ -s $tmp/a/render_spiral/spiral_0001_depth.png ] && [ -s $tmp/a/render_spiral/spiral_0001_depth.exr ] && [ -s $tmp/a/render_spiral/spiral_0001_opacity.png ]"
check "the run has its training curve" "[ -s $tmp/a/curve.png ] && [ \$(wc -l < $tmp/a/metrics.csv) -ge 2 ]"
# NaN in training: a NaN gradient (debug switch) poisons the weights; the run
# stops with one line, exit 3, and keeps the last good checkpoint, whether the
# NaN shows first in the loss (step 5) or in a checkpoint's weights (step 6)
for at in 4 5; do
    rm -rf "$tmp/nan$at"
    err=$(NERFCL_DEBUG_NAN_STEP=$at "$nerfcl" train "$data" --out "$tmp/nan$at" $tiny --iters 10 --set ckpt_every=2 2>&1 >/dev/null); rc=$?
    check "NaN at step $at stops training with one line (exit $rc: $err)" "[ $rc -eq 3 ] && [ \$(printf '%s\n' \"\$err\" | wc -l) -eq 1 ] && printf '%s' \"\$err\" | grep -q 'non-finite\\|NaN'"
    "$nerfcl" train --resume "$tmp/nan$at" > "$tmp/nan$at.log" 2>&1; rc=$?
    check "after the NaN stop, the step-4 checkpoint resumes to the end (exit $rc)" "[ $rc -eq 0 ] && grep -q 'resumed .* at step 4' $tmp/nan$at.log && grep -q 'at step 10' $tmp/nan$at.log"
done
# nan_policy skip: the poisoned step changes nothing and training goes on
rm -rf "$tmp/nanskip"
NERFCL_DEBUG_NAN_STEP=4 "$nerfcl" train "$data" --out "$tmp/nanskip" $tiny --iters 8 --set ckpt_every=2 --set nan_policy=skip > "$tmp/nanskip.log" 2> "$tmp/nanskip.err"; rc=$?
check "nan_policy skip: step 5 skipped, the run finishes (exit $rc: $(cat $tmp/nanskip.err))" "[ $rc -eq 0 ] && grep -q 'step 5: a gradient is not finite; step skipped (1 so far)' $tmp/nanskip.err && [ \$(wc -l < $tmp/nanskip.err) -eq 1 ] && grep -q 'at step 8' $tmp/nanskip.log"
"$nerfcl" eval "$tmp/nanskip" --limit 1 > "$tmp/nanskip.eval" 2>&1; rc=$?
check "after a skipped step the weights are finite and render (exit $rc)" "[ $rc -eq 0 ] && grep -q 'psnr [0-9][0-9.]* dB' $tmp/nanskip.eval && ! grep -qi 'psnr -*nan' $tmp/nanskip.eval"
"$nerfcl" eval "$tmp/a" --limit 2 > "$tmp/e.log" 2>&1; rc=$?
check "eval writes RUN/eval.json with psnr and ssim (exit $rc)" "[ $rc -eq 0 ] && grep -q '\"ssim\"' $tmp/a/eval.json && grep -q '\"psnr\"' $tmp/a/eval.json && [ -f $tmp/a/eval_test/r_0.png ]"
"$nerfcl" eval "$tmp/a" --limit 2 --align-steps 3 > "$tmp/ea.log" 2>&1; rc=$?
check "eval --align-steps aligns a run that did not refine its cameras too; plain eval does not (exit $rc)" "[ $rc -eq 0 ] && grep -q 'with the held-out cameras aligned (3 steps each, the scene frozen): psnr' $tmp/ea.log && grep -q 'psnr_aligned' $tmp/a/eval.json && ! grep -q 'aligned' $tmp/e.log"
# before the first held-out evaluation the progress line shows "-", not "nan"
"$nerfcl" train "$data" --out "$tmp/noval" $tiny --set eval_every=1000 --iters 2 > "$tmp/noval.log" 2>&1; rc=$?
check "no held-out PSNR yet reads 'val -' (exit $rc)" "[ $rc -eq 0 ] && grep -q 'val -  ' $tmp/noval.log && ! grep -qi 'nan' $tmp/noval.log"
# eval with depth and opacity maps: the side-by-side's left third is the
# plain render, pixel for pixel (the maps once overwrote it as scratch)
"$nerfcl" eval "$tmp/a" --limit 1 --depth --opacity > "$tmp/ed.log" 2>&1; rc=$?
check "eval --depth --opacity: the side-by-side's render is the plain render (exit $rc)" "[ $rc -eq 0 ] && [ -s $tmp/a/eval_test/r_0_depth.png ] && \"$imgcmp\" $tmp/a/eval_test/r_0.png $tmp/a/render_test/r_0.png 0"
"$nerfcl" train "$data" --out "$tmp/ref" $tiny --set n_rays=16 --iters 1 --device ref > "$tmp/ref.log" 2>&1; rc=$?
check "the reference backend trains too (exit $rc)" "[ $rc -eq 0 ]"
# no collapse to a constant colour: 500 steps of the small preset on the
# default scene (50x50, 256 rays a step: half the preset's, half the time)
# must lift the held-out PSNR well above the flat-image level (9-10 dB;
# measured 14.24; 250 steps of 512 rays reach only 12.2) and render a
# picture that varies (pixel std measured 0.17; a flat render is below 0.08)
"$nerfcl" train "$data" --out "$tmp/learn" --preset small --downscale 4 --iters 500 --set n_rays=256 --set chunk=256 > "$tmp/learn.log" 2>&1; rc=$?
p=$(sed -n 's/^held-out view .*: psnr \([0-9.]*\) dB$/\1/p' "$tmp/learn.log")
check "500 steps learn the scene (held-out psnr ${p:-none} dB, exit $rc)" "[ $rc -eq 0 ] && awk -v p=\"${p:-0}\" 'BEGIN { exit !(p >= 13.0) }'"
"$nerfcl" render "$tmp/learn" --split val --limit 1 > "$tmp/learn_r.log" 2>&1
sd=$(sed -n 's/.*psnr [0-9.]* dB  std \([0-9.]*\)$/\1/p' "$tmp/learn_r.log")
check "the render is not a constant image (pixel std ${sd:-none})" "awk -v s=\"${sd:-0}\" 'BEGIN { exit !(s >= 0.1) }'"
# bad inputs: one line naming the file, exit 2
bad() { # name, expected-substring, command...
    name=$1; want=$2; shift 2
    err=$("$@" 2>&1 >/dev/null); rc=$?
    check "$name (exit $rc: $err)" "[ $rc -eq 2 ] && [ \$(printf '%s\n' \"\$err\" | wc -l) -eq 1 ] && printf '%s' \"\$err\" | grep -q -- \"$want\""
}
bad "eval --align-steps below 0" "--align-steps -3: a whole number, 0..100000" "$nerfcl" eval "$tmp/a" --align-steps -3
# grids sized by the scene: the same scene at 50x50 and 100x100 picks
# different finest levels, tables and occupancy grids (printed, and in
# config.json); at 200x200 it asks for more than the caps (512, 2^16, 64^3)
# and gets them, saying so; an explicit value stays
for ds in 4 2 1; do
    "$nerfcl" train "$data" --out "$tmp/grid$ds" --preset fast --downscale $ds --iters 1 --set eval_every=0 > "$tmp/grid$ds.log" 2>&1
done
gl() { sed -n 's/^hash grid: finest level \([0-9]*\) .*table 2^\([0-9]*\) .*occupancy grid \([0-9]*\)^3.*/\1 \2 \3/p' "$tmp/grid$1.log"; }
g4=$(gl 4); g2=$(gl 2); g1=$(gl 1)
cfg2=$(grep -o '"hash_max_res":[^,]*' "$tmp/grid2/config.json" | tr -dc 0-9)
check "grids sized by the scene: 50x50 picks '${g4:-none}', 100x100 '${g2:-none}' (finest level, log2 table, occupancy; config.json ${cfg2:-none})" "echo '$g4 $g2' | awk '{ exit !(NF == 6 && \$4 > 1.8 * \$1 && \$5 > \$2 && \$6 > \$3) }' && [ '${g2%% *}' = '$cfg2' ]"
check "grids sized by the scene: 200x200 asks for more than a minutes-long run fills and is capped ('${g1:-none}')" "[ '$g1' = '512 16 64' ] && grep -q 'capped at 512' $tmp/grid1.log"
"$nerfcl" train "$data" --out "$tmp/gridset" --preset fast --downscale 2 --iters 1 --set eval_every=0 --set hash_max_res=512 > "$tmp/gridset.log" 2>&1
cfgs=$(grep -o '"hash_max_res":[^,]*' "$tmp/gridset/config.json" | tr -dc 0-9)
check "an explicit hash_max_res stays (${cfgs:-none})" "[ '$cfgs' = 512 ] && grep -q '^hash grid: table 2^' $tmp/gridset.log"
# metrics.csv's samples a ray (7th column) over each row's 10 steps, on a
# run whose occupancy grid prunes within its 100 steps (refreshed every
# step, halved a probe: measured 110.8 in the first row, 30.4 in the last):
# the 10 rows' mean (each the same number of rays) is the run's average
# that the log prints, and the first row's is above twice the last's
"$nerfcl" train "$data" --out "$tmp/spr" --preset fast --downscale 8 --iters 100 --set eval_every=0 --set occ_every=1 --set occ_decay=0.5 > "$tmp/spr.log" 2>&1; rc=$?
sa=$(sed -n 's/^marching: \([0-9.]*\) samples per ray on average.*/\1/p' "$tmp/spr.log")
sm=$(awk -F, 'NR == 2 { f = $7 } NR > 1 && $7 != "" { s += $7; l = $7; n++ } END { if (n) printf "%.2f %d %s %s", s / n, n, f, l }' "$tmp/spr/metrics.csv")
check "metrics.csv: samples a ray per row (mean, rows, first, last: ${sm:-none}; the log's ${sa:-none}; exit $rc)" "[ $rc -eq 0 ] && echo '$sm $sa' | awk '{ exit !(NF == 5 && \$2 == 10 && \$1 - \$5 < 0.05 && \$5 - \$1 < 0.05 && \$3 > 2 * \$4) }'"
# the scene's geometry: 200 steps of fast on 50x50 (true cameras), the
# surface exported at a 96^3 grid and the depth points of every 2nd pixel
# across and down (those alone rendered),
# each against the true mesh (data/objects/gt_mesh.ply, Blender's): measured
# chamfer 0.056 / F-score 0.40 at 1% of the box for the mesh, 0.066 / 0.34
# for the points (0.052 / 0.42 and 0.045 / 0.51 after 300 steps); a mesh
# shifted by 0.1 gives chamfer above 0.1
"$nerfcl" train "$data" --out "$tmp/geo" --preset fast --downscale 4 --iters 200 --set eval_every=0 > "$tmp/geo.log" 2>&1
"$nerfcl" export "$tmp/geo" --mesh "$tmp/geo/mesh.ply" --point-cloud "$tmp/geo/points.ply" --resolution 96 --stride 2 --compare "$data/gt_mesh.ply" > "$tmp/geo-x.log" 2>&1; rc=$?
gm=$(sed -n 's/^.*mesh.ply against .*: chamfer \([0-9.]*\) .* F-score \([0-9.]*\) at .*/\1 \2/p' "$tmp/geo-x.log")
gp=$(sed -n 's/^.*points.ply against .*: chamfer \([0-9.]*\) .* F-score \([0-9.]*\) at .*/\1 \2/p' "$tmp/geo-x.log")
check "export: the mesh near the true surface (chamfer, F-score: ${gm:-none}; exit $rc)" "[ $rc -eq 0 ] && echo '$gm' | awk '{ exit !(NF == 2 && \$1 < 0.08 && \$2 > 0.3) }' && grep -q 'surface at density .* (the median density where' $tmp/geo-x.log"
check "export: the point cloud near the true surface (chamfer, F-score: ${gp:-none})" "echo '$gp' | awk '{ exit !(NF == 2 && \$1 < 0.08 && \$2 > 0.3) }'"
check "export: binary PLY with colours and normals" "head -c 400 $tmp/geo/mesh.ply | grep -aq 'format binary_little_endian' && head -c 400 $tmp/geo/mesh.ply | grep -aq 'property uchar red' && head -c 400 $tmp/geo/mesh.ply | grep -aq 'property float nx'"
bad "export without an output" "--mesh OUT.ply and/or --point-cloud" "$nerfcl" export "$tmp/geo"
bad "export of a missing run" "nothing/config.json" "$nerfcl" export "$tmp/nothing" --mesh "$tmp/x.ply"
printf 'ply\nformat ascii 1.0\nelement vertex 1\nend_header\n' > "$tmp/bad.ply"
bad "export --compare with a bad PLY" "bad.ply: the vertex element has no x, y and z" "$nerfcl" export "$tmp/geo" --mesh "$tmp/x.ply" --compare "$tmp/bad.ply"
bad "export --resolution out of range" "resolution must be" "$nerfcl" export "$tmp/geo" --mesh "$tmp/x.ply" --resolution 3
mkdir -p "$tmp/s1"
bad "missing scene" "transforms_train.json" "$nerfcl" train "$tmp/nothing" --out "$tmp/x"
printf '{"camera_angle_x": 0.7, "frames": [' > "$tmp/s1/transforms_train.json"
bad "malformed JSON" "s1/transforms_train.json: malformed" "$nerfcl" train "$tmp/s1" --out "$tmp/x"
printf '{"camera_angle_x": 0.7, "frames": []}' > "$tmp/s1/transforms_train.json"
bad "empty split" "no frames" "$nerfcl" train "$tmp/s1" --out "$tmp/x"
cp "$data/train/r_0.png" "$tmp/s1/a.png"
m='[[1,0,0,0],[0,1,0,0],[0,0,1,4],[0,0,0,1]]'
printf '{"camera_angle_x": 0.7, "frames": [{"file_path": "./missing", "transform_matrix": %s}]}' "$m" > "$tmp/s1/transforms_train.json"
bad "missing image" "s1/missing" "$nerfcl" train "$tmp/s1" --out "$tmp/x"
printf '{"camera_angle_x": 0.7, "w": 100, "h": 100, "frames": [{"file_path": "./a", "transform_matrix": %s}]}' "$m" > "$tmp/s1/transforms_train.json"
bad "wrong image size" "a.png: image is 200x200 but the camera says 100x100" "$nerfcl" train "$tmp/s1" --out "$tmp/x"
printf '\211PNG\r\n\032\n garbage' > "$tmp/s1/a.png"
printf '{"camera_angle_x": 0.7, "frames": [{"file_path": "./a", "transform_matrix": %s}]}' "$m" > "$tmp/s1/transforms_train.json"
bad "unreadable image" "s1/a.png: cannot open image" "$nerfcl" train "$tmp/s1" --out "$tmp/x"
cp "$data/train/r_0.png" "$tmp/s1/a.png"
printf '{"camera_angle_x": 0.7, "frames": [{"file_path": "./a", "transform_matrix": [[2,0,0,0],[0,1,0,0],[0,0,1,4],[0,0,0,1]]}]}' > "$tmp/s1/transforms_train.json"
bad "non-rigid pose" "not a rigid motion" "$nerfcl" train "$tmp/s1" --out "$tmp/x"
printf '{"camera_angle_x": 0.7, "frames": [{"file_path": "./a", "transform_matrix": [[1,0,0,"x"],[0,1,0,0],[0,0,1,4],[0,0,0,1]]}]}' > "$tmp/s1/transforms_train.json"
bad "non-numeric pose" "not a finite number" "$nerfcl" train "$tmp/s1" --out "$tmp/x"
bad "bad --bkgd" "white, black or random" "$nerfcl" train "$data" --out "$tmp/x" --bkgd green
bad "unknown config field" "ill-typed field" "$nerfcl" train "$data" --out "$tmp/x" --set bogus=1
bad "out-of-range config value" "out of range" "$nerfcl" train "$data" --out "$tmp/x" --set iters=1e12
bad "contraction with NDC rays" "contract and NDC rays exclude each other" "$nerfcl" train "$data" --out "$tmp/x" --preset fast --set contract=ball --ndc on --downscale 8 --iters 1
bad "unknown preset" "cannot read preset 'nosuch'" "$nerfcl" train "$data" --out "$tmp/x" --preset nosuch
# resource limits: a full disk (the checkpoint's temp file is /dev/full)
# keeps the last checkpoint; a batch larger than the device says how much
# it asked, what the device has, and what to lower
"$nerfcl" train "$data" --out "$tmp/full" $tiny --iters 8 --steps 2 > /dev/null 2>&1
cp "$tmp/full/ckpt.safetensors" "$tmp/full.before"
ln -sf /dev/full "$tmp/full/ckpt.safetensors.tmp"
bad "disk full at the checkpoint" "ckpt.safetensors.tmp: write failed (No space left on device)" "$nerfcl" train --resume "$tmp/full" --steps 1
check "the full disk left the last checkpoint intact" "cmp -s $tmp/full.before $tmp/full/ckpt.safetensors"
# a read-only output file system (a tmpfs remounted read-only under the run;
# needs root, as CI has): resuming says so in one line and the checkpoint
# already there stays intact; a new run there cannot start
ro="$tmp/rofs"; mkdir -p "$ro"
if [ "$(id -u)" -eq 0 ] && mount -t tmpfs -o size=64m tmpfs "$ro" 2>/dev/null; then
    "$nerfcl" train "$data" --out "$ro/run" $tiny --iters 8 --steps 2 > /dev/null 2>&1
    cp "$ro/run/ckpt.safetensors" "$tmp/ro.before"
    mount -o remount,ro "$ro"
    err=$("$nerfcl" train --resume "$ro/run" --steps 1 2>&1 >/dev/null); rc=$?
    check "read-only disk at the checkpoint (exit $rc: $err)" "[ $rc -ne 0 ] && [ \$(printf '%s\n' \"\$err\" | wc -l) -eq 1 ] && printf '%s' \"\$err\" | grep -q 'Read-only file system'"
    check "the read-only disk left the checkpoint intact" "cmp -s $tmp/ro.before $ro/run/ckpt.safetensors"
    bad "a new run on a read-only disk" "Read-only\\|cannot create" "$nerfcl" train "$data" --out "$ro/new" $tiny --iters 1
    umount "$ro"
else
    echo "note: not root (or no tmpfs mount): the read-only disk checks did not run"
fi
# an unbounded capture (data/garden): the kind read from its cameras, the
# unbounded model (contraction, marching in contracted space), far = inf
# through config.json, an exact resume, eval, an orbit with its depth map,
# and the kind forced
garden="$(dirname "$data")/garden"
ub="--preset fast --downscale 2 --set n_rays=256 --set eval_every=0"
resume_exact garden "$garden" 40 17 $ub
check "garden: unbounded, marched in contracted space, far inf and the kind in config.json" "grep -q '^scene kind: unbounded (opaque images' $tmp/garden-a.log && grep -q 'occupancy grid [0-9]*^3 over contracted space' $tmp/garden-a.log && grep -q '\"far\":[[:space:]]*\"inf\"' $tmp/garden-a/config.json && grep -q '\"scene_kind\":[[:space:]]*\"unbounded\"' $tmp/garden-a/config.json"
"$nerfcl" eval "$tmp/garden-a" --limit 2 --align-steps 10 > "$tmp/ub-e.log" 2>&1; rc=$?
check "garden: eval of the unbounded run, its refined cameras placed and aligned (exit $rc)" "[ $rc -eq 0 ] && grep -q '2 views of test at step 40: psnr' $tmp/ub-e.log && grep -q '^held-out cameras placed in the refined frame' $tmp/ub-e.log && grep -q '^cross-fitted (each half' $tmp/ub-e.log"
"$nerfcl" render "$tmp/garden-a" --cameras orbit --frames 2 --depth > "$tmp/ub-o.log" 2>&1; rc=$?
check "garden: orbit frames with depth maps (exit $rc)" "[ $rc -eq 0 ] && [ -s $tmp/garden-a/render_orbit/orbit_0001.png ] && [ -s $tmp/garden-a/render_orbit/orbit_0001_depth.png ]"
"$nerfcl" train "$garden" --out "$tmp/ub-f" $ub --iters 1 --scene-kind forward > "$tmp/ub-f.log" 2>&1; rc=$?
check "garden: --scene-kind forward is obeyed (exit $rc)" "[ $rc -eq 0 ] && grep -q '^scene kind: forward (forced' $tmp/ub-f.log && grep -q 'rays: NDC' $tmp/ub-f.log"
"$nerfcl" train "$garden" --out "$tmp/ub-off" $ub --iters 1 --refine-cameras off > "$tmp/ub-off.log" 2>&1
bad "unknown scene kind" "object, forward, unbounded or auto" "$nerfcl" train "$garden" --out "$tmp/x" --scene-kind 360
# camera refinement, asked for (--refine-cameras on; by default on for
# poses from structure from motion, off for a renderer's, as data/forward's
# transforms.json): the corrections and their Adam moments resume bit for bit
# across the delayed start (step 10), the run writes cameras.json and
# prints the corrections' size, eval aligns the held-out cameras and
# reports the PSNR with and without
fwd="$(dirname "$data")/forward"
rf="--preset fast --downscale 4 --set n_rays=256 --set eval_every=0 --set cam_start=10 --refine-cameras on"
resume_exact cams "$fwd" 30 13 $rf
check "forward: cameras refined (--refine-cameras on), cameras.json written, refine_cams in config.json" "grep -q '^cameras: refined while training (--refine-cameras on' $tmp/cams-a.log && grep -q '^cameras refined: rotation mean .* focal x ' $tmp/cams-a.log && grep -q '\"rotation_correction_deg\"' $tmp/cams-a/cameras.json && grep -q '\"refine_cams\":[[:space:]]*1' $tmp/cams-a/config.json"
check "by default the cameras stay as given on objects (a renderer's poses) and are refined on the garden (structure from motion's)" "grep -q \"^cameras: as given (a renderer's exact poses\" $tmp/a.log && grep -q '^cameras: refined while training (posed by structure from motion' $tmp/garden-a.log && [ -f $tmp/garden-a/cameras.json ] && grep -q '^cameras: as given (--refine-cameras off)' $tmp/ub-off.log"
"$nerfcl" eval "$tmp/cams-a" --limit 2 --align-steps 5 > "$tmp/cams-e.log" 2>&1; rc=$?
check "eval aligns the held-out cameras and reports placed, aligned and cross-fitted PSNRs (exit $rc)" "[ $rc -eq 0 ] && grep -q 'with the held-out cameras aligned (5 steps each, the scene frozen): psnr' $tmp/cams-e.log && grep -q '^cross-fitted (each half' $tmp/cams-e.log && grep -q 'psnr_aligned' $tmp/cams-a/eval.json && grep -q 'psnr_cross' $tmp/cams-a/eval.json"
# the mesh of a forward-facing run: extracted in the NDC cube and mapped
# back to the world, so every vertex lies in front of the near plane and
# inside the first camera's frustum, by a projection written apart from
# the exporter (tests/ply_frustum.py; vertices left in NDC: red)
"$nerfcl" export "$tmp/cams-a" --mesh "$tmp/cams-a/mesh.ply" --resolution 48 > "$tmp/cams-x.log" 2>&1; rc=$?
fr=$(python3 "$(dirname "$0")/ply_frustum.py" "$tmp/cams-a/mesh.ply" "$tmp/cams-a" 2>&1); frc=$?
check "export of a forward-facing run: the mesh in the world inside the NDC frustum ($fr; exit $rc)" "[ $rc -eq 0 ] && [ $frc -eq 0 ] && grep -q 'NDC cube' $tmp/cams-x.log"
# the controlled test at the suite's size (objects at 50x50, 400 steps of
# 512 rays, 300 of them refining): every training camera turned 2 degrees,
# moved 5% of its distance, focal +10%; refinement must shrink the rotation
# and centre errors (after a similarity onto the true cameras) and the focal
# error at least 3x (the dolly's work). Measured here: 1.98 -> 1.80 deg,
# 0.193 -> 0.144, +10% -> -1.9% (+7.7% without the dolly: red; 1.68 deg,
# 0.134, -2.3% with the preset's 1024 rays); at 100x100 and 3000 steps the
# focal comes back within 2% (README, camera refinement).
"$nerfcl" train "$data" --out "$tmp/pert" --preset fast --downscale 4 --iters 400 --set n_rays=512 --set eval_every=0 --perturb-cameras 2,0.05,0.1 --refine-cameras on > "$tmp/pert.log" 2>&1; rc=$?
grep '^after a similarity\|^against' "$tmp/pert.log"
check "perturbed cameras: refinement shrinks the rotation and centre errors, the focal's 3x (the dolly) (exit $rc)" "[ $rc -eq 0 ] && sed -n 's/^after a similarity onto the unperturbed cameras: mean rotation error \([0-9.]*\) deg before, \([0-9.]*\) after; mean centre error \([0-9.]*\) before, \([0-9.]*\) after$/\1 \2 \3 \4/p' $tmp/pert.log | awk '{ exit !(NF == 4 && \$2 < \$1 && \$4 < \$3) }' && sed -n 's/.*focal +\([0-9.]*\)% before, \([-+][0-9.]*\)% after$/\1 \2/p' $tmp/pert.log | awk '{ a = \$2 < 0 ? -\$2 : \$2; exit !(NF == 2 && 3 * a < \$1) }'"
# the held-out views (true poses, the capture's lens: its +10% error too)
# placed in the refined frame by the training cameras' similarity and lens:
# nearer the images than as given (at this size, 6 views: 20.59 -> 21.42
# dB; without the refined lens 13.62: red)
"$nerfcl" eval "$tmp/pert" --limit 6 --align-steps 0 > "$tmp/pert-e.log" 2>&1; rc=$?
check "eval places the held-out cameras in the refined frame: 0.2 dB above as given (exit $rc)" "[ $rc -eq 0 ] && grep -q '^held-out cameras placed in the refined frame' $tmp/pert-e.log && grep -q '\"held_out\"' $tmp/pert/cameras.json && python3 -c 'import json,sys; e=json.load(open(sys.argv[1])); sys.exit(not (e[\"held_out_placed\"] is True and e[\"psnr\"] > e[\"psnr_given\"] + 0.2))' $tmp/pert/eval.json"
# aligning the held-out cameras (the scene frozen) converges: more steps
# never score lower (measured here, 6 views: 23.20 dB at 30 steps, 23.19 at
# 100; with the rate held constant, as it was, 22.92 and 22.70: red), and
# aligned beats placed
for st in 30 100; do
    "$nerfcl" eval "$tmp/pert" --limit 6 --align-steps $st > "$tmp/pert-a$st.log" 2>&1; echo "exit $?" >> "$tmp/pert-a$st.log"
    cp "$tmp/pert/eval.json" "$tmp/pert-a$st.json"
done
al=$(python3 -c 'import json,sys; a,b=(json.load(open(f)) for f in sys.argv[1:]); print("%.2f %.2f %.2f" % (a["psnr"], a["psnr_aligned"], b["psnr_aligned"]))' "$tmp/pert-a30.json" "$tmp/pert-a100.json" 2>&1)
check "eval's alignment converges: placed, 30 and 100 steps $al dB" "grep -q '^exit 0' $tmp/pert-a30.log && grep -q '^exit 0' $tmp/pert-a100.log && echo '$al' | awk '{ exit !(NF == 3 && \$2 > \$1 + 0.5 && \$3 >= \$2 - 0.05) }'"
# cross-fitted: each half of a held-out image scored from its camera
# aligned on the other half (no pixel scores the fit it took part in; the
# window's pixels are test_numerics'): above placed too (measured here at
# 100 steps: placed 21.42, aligned 23.19, cross-fitted 23.01 dB; the halves
# scored from the placed cameras: 21.42, red)
xf=$(python3 -c 'import json,sys; b=json.load(open(sys.argv[1])); print("%.2f %.2f %.2f" % (b["psnr"], b["psnr_aligned"], b["psnr_cross"]))' "$tmp/pert-a100.json" 2>&1)
check "eval cross-fits the held-out cameras: placed, aligned, cross-fitted $xf dB" "grep -q '^cross-fitted (each half of an image scored from its camera aligned on the other half, 100 steps each): psnr' $tmp/pert-a100.log && echo '$xf' | awk '{ exit !(NF == 3 && \$3 > \$1 + 0.5) }'"
check "the focal held on a forward-facing capture (it trades with the depth there), refined with the dolly around an object" "grep -q '^cameras: focal held (forward-facing' $tmp/cams-a.log && grep -q '^cameras refined: .* focal x 1.0000;' $tmp/cams-a.log && grep -q '\"cam_focal_rate\":[[:space:]]*0' $tmp/cams-a/config.json && grep -q '^cameras: focal refined at the poses. rate' $tmp/pert.log && grep -q '^cameras: no dolly (the focal held' $tmp/cams-a.log && grep -q '^cameras: the dolly refined' $tmp/pert.log && grep -q '\"dolly_pivot\"' $tmp/pert/cameras.json"
check "the cameras' rate from the capture: decayed with a penalty on opaque photos, faster and coarse to fine around an object" "grep -q '^cameras: rate, penalty, decay and coarse to fine from the capture (opaque photos' $tmp/cams-a.log && grep -q '\"cam_lr_half\":[[:space:]]*300' $tmp/cams-a/config.json && grep -q '\"cam_l2\":[[:space:]]*0.001' $tmp/cams-a/config.json && grep -q '^cameras: rate, penalty, decay and coarse to fine from the capture (an object' $tmp/pert.log && grep -q '\"cam_l2\":[[:space:]]*0,' $tmp/pert/config.json && grep -q '\"cam_c2f\":[[:space:]]*800' $tmp/pert/config.json"
bad "bad --refine-cameras" "on, off or auto" "$nerfcl" train "$fwd" --out "$tmp/x" --refine-cameras maybe
bad "bad --perturb-cameras" "DEGREES,TRANSLATION,FOCAL" "$nerfcl" train "$data" --out "$tmp/x" --perturb-cameras 2,x
bad "bad cam_gauge" "cam_gauge is 0 (free), 1 (rigid) or 2" "$nerfcl" train "$data" --out "$tmp/x" --refine-cameras on --set cam_gauge=3
bad "batch larger than the device" "try a smaller batch" "$nerfcl" train "$data" --out "$tmp/x" $tiny --set n_rays=200000000 --set chunk=200000000 --iters 1
rm -rf "$tmp/kd"; mkdir -p "$tmp/kd"
cp "$(dirname "$0")/../kernels/"*.cl "$tmp/kd/"
echo "this is not OpenCL;" >> "$tmp/kd/encode.cl"
bad "kernel build failure (with the compiler's log)" "encode.cl failed to build.*error:" env NERFCL_KERNEL_DIR="$tmp/kd" "$nerfcl" train "$data" --out "$tmp/x" $tiny --iters 1
"$nerfcl" train --help > "$tmp/help.log" 2>&1
check "every preset in data/presets parses and is listed" "grep -q '^  paper ' $tmp/help.log && grep -q '^  small ' $tmp/help.log && grep -q '^  fast ' $tmp/help.log && grep -q '^  preview ' $tmp/help.log"
printf 'garbage' > "$tmp/a/ckpt.safetensors"
bad "truncated checkpoint" "ckpt.safetensors" "$nerfcl" render "$tmp/a"
bad "no OpenCL device" "no OpenCL" env OCL_ICD_VENDORS=/nonexistent-icd-dir "$nerfcl" train "$data" --out "$tmp/x" --downscale 8
echo "test_train: $pass passed, $fail failed"
[ $fail -eq 0 ]
