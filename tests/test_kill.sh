#!/bin/sh
# Kill safety: SIGKILL a training run at many moments, including inside
# checkpoint writes (NERFCL_DEBUG_CKPT_PAUSE_MS holds a write half done);
# every time, the run directory must still hold a complete checkpoint that
# --resume loads and continues from.  Then a render killed mid-way: every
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
kills=0
for i in 1 2 3 4 5 6 7 8 9 10 11 12; do
    "$nerfcl" train --resume "$run" > "$tmp/k$i.log" 2>&1 &
    pid=$!
    sleep "$(awk -v i=$i 'BEGIN { print 0.2 + (i % 6) * 0.3 }')"
    kill -9 $pid 2>/dev/null
    wait $pid 2>/dev/null
    kills=$((kills+1))
    check "kill $i at $(awk -v i=$i 'BEGIN { print 0.2 + (i % 6) * 0.3 }') s: the checkpoint loads and resumes" verify
done
for i in 1 2 3 4; do
    NERFCL_DEBUG_CKPT_PAUSE_MS=5000 "$nerfcl" train --resume "$run" > "$tmp/p$i.log" 2>&1 &
    pid=$!
    n=0
    while ! grep -q "paused mid-write" "$tmp/p$i.log" 2>/dev/null && [ $n -lt 300 ]; do sleep 0.1; n=$((n+1)); done
    kill -9 $pid 2>/dev/null
    wait $pid 2>/dev/null
    kills=$((kills+1))
    check "kill $i inside a checkpoint write: a partial temp file, the last checkpoint intact" "grep -q 'paused mid-write' $tmp/p$i.log && [ -f $run/ckpt.safetensors.tmp ] && verify"
done
# a render killed mid-way
"$nerfcl" render "$run" --split train --limit 100 --downscale 2 --out "$tmp/r" > "$tmp/r.log" 2>&1 &
pid=$!
n=0
while [ "$(ls "$tmp/r" 2>/dev/null | grep -c '\.png$')" -lt 3 ] && [ $n -lt 600 ]; do sleep 0.05; n=$((n+1)); done
kill -9 $pid 2>/dev/null
wait $pid 2>/dev/null
kills=$((kills+1))
bad=0; total=0
for f in "$tmp"/r/*.png; do
    [ -f "$f" ] || continue
    total=$((total+1))
    tail -c 8 "$f" | grep -q IEND || bad=$((bad+1))
done
# (a device fast enough to finish first leaves 100 complete frames and its metrics)
check "killed render: $total finished PNGs, all complete, metrics.json only for a finished split" "[ $total -ge 3 ] && [ $bad -eq 0 ] && { [ ! -f $tmp/r/metrics.json ] || [ $total -eq 100 ]; }"
echo "test_kill: $kills kills survived; $pass passed, $fail failed"
[ $fail -eq 0 ]
