#!/bin/sh
# Kill safety: SIGKILL a training run at many moments (8 during training,
# 4 inside checkpoint writes: NERFCL_DEBUG_CKPT_PAUSE_MS holds a write half
# done), each shown to have landed; every time, the run directory must still
# hold a complete checkpoint that --resume loads and continues from, and the
# run, killed 12 times and resumed, ends bit-identical to an uninterrupted one.  Then a render killed mid-way: every
# file with a final name is complete (a PNG ends with its IEND chunk),
# unfinished ones are *.partial.
nerfcl="$1"; data="$2"; tmp="$3/kill-test"
rm -rf "$tmp"; mkdir -p "$tmp"
pass=0; fail=0
check() { if eval "$2"; then pass=$((pass+1)); else fail=$((fail+1)); echo "FAIL: $1"; fi; }
tiny="--preset small --downscale 8 --set n_rays=64 --set chunk=64 --set n_coarse=8 --set n_fine=8 --set width=16 --set view_width=8 --set eval_every=0 --set ckpt_every=1"
run="$tmp/run"
"$nerfcl" train "$data" --out "$run" $tiny --iters 1000000 --steps 3 > "$tmp/first.log" 2>&1
check "first checkpoint" "[ -f $run/ckpt.safetensors ]"
# resume one step: proves the checkpoint is complete and loadable
verify() {
    "$nerfcl" train --resume "$run" --steps 1 > "$tmp/verify.log" 2>&1 && grep -q "resumed .* at step" "$tmp/verify.log"
}
# the step a checkpoint holds (its JSON header's metadata)
ckpt_step() { head -c 8192 "$run/ckpt.safetensors" 2>/dev/null | grep -ao '"step": *"[0-9]*"' | grep -o '[0-9][0-9]*' | head -1; }
kills=0
landed=0
# timed kills: each waits until training has advanced the checkpoint by 1-4
# steps, then a further 0-0.35 s into the next step, so kills fall at
# different points of a step (8 kills: every one of the 8 delays, each of
# the 4 step counts twice); a kill counts as landed only when the process
# was still running when the signal was sent and the checkpoint had advanced
for i in 1 2 3 4 5 6 7 8; do
    s0=$(ckpt_step)
    "$nerfcl" train --resume "$run" > "$tmp/k$i.log" 2>&1 &
    pid=$!
    want=$((s0 + 1 + i % 4)); n=0
    while [ "$(ckpt_step)" -lt "$want" ] 2>/dev/null && [ $n -lt 600 ]; do sleep 0.05; n=$((n+1)); done
    sleep "$(awk -v i=$i 'BEGIN { print (i % 8) * 0.05 }')"
    alive=0
    kill -9 $pid 2>/dev/null && alive=1
    wait $pid 2>/dev/null
    kills=$((kills+1))
    s1=$(ckpt_step)
    check "kill $i landed during training (process alive: $alive; checkpoint step $s0 -> ${s1:-none}, wanted >= $want)" "[ $alive -eq 1 ] && [ \"${s1:-0}\" -ge $want ]"
    [ $alive -eq 1 ] && landed=$((landed+1))
    check "kill $i: the checkpoint loads and resumes" verify
done
for i in 1 2 3 4; do
    NERFCL_DEBUG_CKPT_PAUSE_MS=5000 "$nerfcl" train --resume "$run" > "$tmp/p$i.log" 2>&1 &
    pid=$!
    n=0
    while ! grep -q "paused mid-write" "$tmp/p$i.log" 2>/dev/null && [ $n -lt 300 ]; do sleep 0.1; n=$((n+1)); done
    alive=0
    kill -9 $pid 2>/dev/null && alive=1
    wait $pid 2>/dev/null
    kills=$((kills+1))
    [ $alive -eq 1 ] && landed=$((landed+1))
    check "kill $i landed inside a checkpoint write: a partial temp file, the last checkpoint intact" "[ $alive -eq 1 ] && grep -q 'paused mid-write' $tmp/p$i.log && [ -f $run/ckpt.safetensors.tmp ] && verify"
done
# the killed-and-resumed run, brought to step N, equals an uninterrupted
# run of N steps bit for bit (same config, same --iters: the same schedule)
N=$(( $(ckpt_step) + 1 ))
"$nerfcl" train --resume "$run" --steps 1 > "$tmp/last.log" 2>&1
"$nerfcl" train "$data" --out "$tmp/straight" $tiny --iters 1000000 --steps "$N" > "$tmp/straight.log" 2>&1
check "killed $kills times and resumed to step $N = uninterrupted to step $N, bit for bit" "[ \"$(ckpt_step)\" = $N ] && cmp -s $run/ckpt.safetensors $tmp/straight/ckpt.safetensors"
# a render killed mid-way
"$nerfcl" render "$run" --split train --limit 100 --downscale 2 --out "$tmp/r" > "$tmp/r.log" 2>&1 &
pid=$!
n=0
while [ "$(ls "$tmp/r" 2>/dev/null | grep -c '\.png$')" -lt 3 ] && [ $n -lt 600 ]; do sleep 0.05; n=$((n+1)); done
alive=0
kill -9 $pid 2>/dev/null && alive=1
wait $pid 2>/dev/null
kills=$((kills+1))
[ $alive -eq 1 ] && landed=$((landed+1))
bad=0; total=0
for f in "$tmp"/r/*.png; do
    [ -f "$f" ] || continue
    total=$((total+1))
    tail -c 8 "$f" | grep -q IEND || bad=$((bad+1))
done
# (a device fast enough to finish first leaves 100 complete frames and its metrics)
check "killed render (kill landed: $alive): $total finished PNGs, all complete, no metrics.json" "[ $alive -eq 1 ] && [ $total -ge 3 ] && [ $total -lt 100 ] && [ $bad -eq 0 ] && [ ! -f $tmp/r/metrics.json ]"
echo "test_kill: $landed of $kills kills landed; $pass passed, $fail failed"
[ $fail -eq 0 ]
