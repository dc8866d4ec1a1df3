#!/bin/sh
# Data parallelism under mpirun (include/nerfcl/dist.h): the checkpoint of a
# run with 1, 2 and 3 ranks is byte for byte the plain run's (one process,
# no MPI) for the same settings: the fast model (hash grid, occupancy
# marching), the two-net small model, the contracted garden, and refined
# cameras; a rank killed mid-run ends the job naming the rank, the
# checkpoint written stays intact and resumes with another rank count to
# the plain run's bits; ranks whose scene, settings or kernels differ are
# refused at start with one line, as is a batch with fewer passes than
# ranks.  First the same reduction across threads of one process, one per
# OpenCL device (--device A,B,...: here PoCL's CPU device twice and three
# times), which needs no MPI; the MPI part is skipped (77) where nerfcl was
# built without MPI or mpirun is missing.
nerfcl="$1"; objects="$2"; garden="$3"; tmp="$4/mpi-test"; kernels="$5"
rm -rf "$tmp"; mkdir -p "$tmp"
pass=0; fail=0
check() { if eval "$2"; then pass=$((pass+1)); else fail=$((fail+1)); echo "FAIL: $1"; fi; }

# several devices in one process: one rank (a thread) per device
# (the plain run is also same_bits' for "fast" below: the same settings)
# (512 rays in passes of 128: 4 passes, uneven over 3 ranks; bit-equality
# needs no more rays than that)
fast="--preset fast --downscale 4 --steps 40 --set n_rays=512 --set chunk=128 --set eval_every=20"
dev="$objects $fast"
"$nerfcl" train $dev --out "$tmp/fast-plain" > "$tmp/fast-plain.log" 2>&1
for list in 0:0,0:0 0:0,0:0,0:0; do
    "$nerfcl" train $dev --out "$tmp/dev-$list" --device $list > "$tmp/dev-$list.log" 2>&1
    check "--device $list: ran (exit 0)" "[ $? -eq 0 ]"
    check "--device $list: checkpoint identical to the plain run's" \
        "cmp -s $tmp/fast-plain/ckpt.safetensors $tmp/dev-$list/ckpt.safetensors"
    check "--device $list: reported once" "[ \$(grep -c '^checkpoint .* at step' $tmp/dev-$list.log) -eq 1 ]"
done
"$nerfcl" train $dev --out "$tmp/dev-mixed" --device ref,0:0 > "$tmp/dev-mixed.log" 2>&1
code=$?
check "--device ref,0:0: refused (the reference computes other bits)" "[ $code -eq 2 ]"
check "--device ref,0:0: one line" "[ \$(grep -c '^nerfcl: devices: rank 1 computes with different kernels than rank 0' $tmp/dev-mixed.log) -eq 1 ]"
check "--device ref,0:0: nothing trained" "! grep -q '^checkpoint' $tmp/dev-mixed.log"
"$nerfcl" train $dev --out "$tmp/dev-bad" --device 0:0,0:9 > "$tmp/dev-bad.log" 2>&1
code=$?
check "--device 0:0,0:9: a missing device is one line, exit 2" \
    "[ $code -eq 2 ] && [ \$(grep -c '^nerfcl: rank 1: OpenCL device .0:9.' $tmp/dev-bad.log) -eq 1 ]"

# a NaN planted in step 6's gradient (nan_policy skip): every rank skips the
# step, rank 0 warns once (its stderr intact after the ranks' image loads and
# kernel builds overlapped), and the run still ends as the plain one
nan="$objects --preset fast --downscale 4 --steps 20 --set n_rays=512 --set chunk=128 --set eval_every=0 --set nan_policy=skip"
NERFCL_DEBUG_NAN_STEP=5 "$nerfcl" train $nan --out "$tmp/nan-plain" > "$tmp/nan-plain.log" 2>&1
NERFCL_DEBUG_NAN_STEP=5 "$nerfcl" train $nan --out "$tmp/nan-2" --device 0:0,0:0 > "$tmp/nan-2.log" 2>&1
check "NaN skip on 2 devices: one warning" "[ \$(grep -c 'step 6: a gradient is not finite; step skipped' $tmp/nan-2.log) -eq 1 ]"
check "NaN skip on 2 devices: the plain run's checkpoint" "cmp -s $tmp/nan-plain/ckpt.safetensors $tmp/nan-2/ckpt.safetensors"

if ! command -v mpirun >/dev/null 2>&1; then
    echo "mpi: $pass passed, $fail failed (the MPI part skipped: no mpirun; apt-get install openmpi-bin libopenmpi-dev)"
    [ $fail -eq 0 ] || exit 1
    exit 77
fi
# ranks outnumber the 2 cores (--oversubscribe); CI runs as root; no core
# binding, so each rank's OpenCL threads are not pinned to one core
mpi="mpirun --allow-run-as-root --oversubscribe --bind-to none"

# a build without MPI says so under mpirun and stops
$mpi -n 1 "$nerfcl" version > "$tmp/ver.log" 2>&1
if grep -q "built without MPI" "$tmp/ver.log"; then
    echo "mpi: $pass passed, $fail failed (the MPI part skipped: nerfcl built without MPI)"
    [ $fail -eq 0 ] || exit 1
    exit 77
fi

# same_bits NAME RANKS ARGS...: the plain run's checkpoint (unless already
# made, with the same settings), then the same settings under mpirun -n R
# for each R, compared byte for byte
same_bits() {
    name=$1; ranks=$2; shift 2
    [ -f "$tmp/$name-plain/ckpt.safetensors" ] || "$nerfcl" train "$@" --out "$tmp/$name-plain" > "$tmp/$name-plain.log" 2>&1
    check "$name: plain run" "[ -f $tmp/$name-plain/ckpt.safetensors ]"
    check "$name: a plain run says nothing of MPI" "! grep -q '^mpi:' $tmp/$name-plain.log"
    for r in $ranks; do
        $mpi -n $r "$nerfcl" train "$@" --out "$tmp/$name-$r" > "$tmp/$name-$r.log" 2>&1
        check "$name: mpirun -n $r ran (exit 0)" "[ $? -eq 0 ]"
        check "$name: -n $r checkpoint identical to the plain run's" \
            "cmp -s $tmp/$name-plain/ckpt.safetensors $tmp/$name-$r/ckpt.safetensors"
        check "$name: -n $r reported once (rank 0 alone speaks)" \
            "[ \$(grep -c '^checkpoint .* at step' $tmp/$name-$r.log) -eq 1 ]"
        check "$name: -n $r says its ranks and the reduction's cost" \
            "grep -q '^mpi: $r ranks;' $tmp/$name-$r.log && grep -q '^mpi: $r ranks, rank 0 per step: passes' $tmp/$name-$r.log"
    done
}

same_bits fast "1 2 3" "$objects" $fast
check "fast: the 2 ranks' metrics as the plain run's (steps, losses)" \
    "[ \"\$(cut -d, -f1,3,4 $tmp/fast-plain/metrics.csv)\" = \"\$(cut -d, -f1,3,4 $tmp/fast-2/metrics.csv)\" ]"
check "fast: some hash levels went sparse" "grep -q 'blocks sparse' $tmp/fast-2.log && ! grep -q ' 0% of the hash-grid blocks sparse' $tmp/fast-2.log"
same_bits small "3" "$objects" --preset small --downscale 8 --steps 8 --set chunk=128
same_bits garden "2" "$garden" --preset fast --downscale 2 --steps 20 --set n_rays=512 --set chunk=128
same_bits cams "2" "$objects" $fast --refine-cameras on --set cam_start=10

# a rank killed mid-run: the job ends (non-zero) with one line naming the
# rank; the checkpoint it had written loads, and resuming it with 3 ranks
# ends as the uninterrupted plain run
kill_iters=40 # also the pattern that finds the job and the step it must not reach
kill_args="$objects --preset fast --downscale 2 --iters $kill_iters --set n_rays=512 --set chunk=128 --set ckpt_every=10 --set eval_every=0"
"$nerfcl" train $kill_args --out "$tmp/kill-plain" > "$tmp/kill-plain.log" 2>&1
$mpi -n 2 "$nerfcl" train $kill_args --out "$tmp/kill" > "$tmp/kill.log" 2>&1 &
job=$!
n=0
while [ ! -f "$tmp/kill/ckpt.safetensors" ] && [ $n -lt 1200 ]; do sleep 0.1; n=$((n+1)); done
victim=""
for p in $(pgrep -f "train $objects --preset fast --downscale 2 --iters $kill_iters"); do
    if tr '\0' '\n' < /proc/$p/environ 2>/dev/null | grep -qx "OMPI_COMM_WORLD_RANK=1"; then victim=$p; fi
done
check "kill: rank 1 found running after the first checkpoint" "[ -n '$victim' ]"
[ -n "$victim" ] && kill -9 "$victim"
wait $job
code=$?
check "kill: the job failed (exit $code)" "[ $code -ne 0 ]"
check "kill: one line names the killed rank" "[ \$(grep -c 'rank 1 .*signal 9' $tmp/kill.log) -eq 1 ]"
check "kill: it did not run to its end" "! grep -q 'at step $kill_iters' $tmp/kill.log"
$mpi -n 3 "$nerfcl" train --resume "$tmp/kill" > "$tmp/kill-resume.log" 2>&1
check "kill: resumed with 3 ranks" "grep -q 'resumed .* at step [1-9]' $tmp/kill-resume.log"
check "kill: resumed run identical to the uninterrupted plain run" \
    "cmp -s $tmp/kill-plain/ckpt.safetensors $tmp/kill/ckpt.safetensors"

# ranks that differ are refused at start, with one line naming the rank
mm="--preset fast --steps 3 --set chunk=256"
refused() { # NAME PATTERN: exit non-zero, the line once, nothing trained
    check "$1: refused (non-zero exit)" "[ $code -ne 0 ]"
    check "$1: one line: $2" "[ \$(grep -c '$2' $tmp/$1.log) -eq 1 ]"
    check "$1: no step trained" "! grep -q '^checkpoint' $tmp/$1.log"
}
$mpi -n 1 "$nerfcl" train "$objects" --out "$tmp/mm" --downscale 4 $mm : -n 1 "$nerfcl" train "$objects" --out "$tmp/mm" --downscale 8 $mm > "$tmp/scene.log" 2>&1
code=$?; refused scene "^nerfcl: MPI: rank 1 loaded a different scene than rank 0"
$mpi -n 1 "$nerfcl" train "$objects" --out "$tmp/mm" --downscale 4 $mm : -n 1 "$nerfcl" train "$objects" --out "$tmp/mm" --downscale 4 $mm --seed 9 > "$tmp/settings.log" 2>&1
code=$?; refused settings "^nerfcl: MPI: rank 1 has different settings than rank 0"
kd="$tmp/kernels"; mkdir -p "$kd"; cp "$kernels"/*.cl "$kd"/ 2>/dev/null || true
if [ -f "$kd/hash.cl" ]; then
    echo "/* one rank's kernels edited */" >> "$kd/hash.cl"
    $mpi -n 1 "$nerfcl" train "$objects" --out "$tmp/mm" --downscale 4 $mm : -n 1 -x NERFCL_KERNEL_DIR="$kd" "$nerfcl" train "$objects" --out "$tmp/mm" --downscale 4 $mm > "$tmp/kernels.log" 2>&1
    code=$?; refused kernels "^nerfcl: MPI: rank 1 computes with different kernels than rank 0"
fi
$mpi -n 2 "$nerfcl" train "$objects" --out "$tmp/mm" --downscale 4 --preset fast --steps 3 > "$tmp/passes.log" 2>&1
code=$?; refused passes "^nerfcl: MPI: 1024 rays in passes of 1024 is 1 pass for 2 ranks.*--set chunk=512"
$mpi -n 2 "$nerfcl" render "$tmp/fast-plain" > "$tmp/render.log" 2>&1
code=$?
check "render under mpirun: refused" "[ $code -ne 0 ] && [ \$(grep -c 'runs as one process' $tmp/render.log) -eq 1 ]"

echo "mpi: $pass passed, $fail failed"
[ $fail -eq 0 ]
