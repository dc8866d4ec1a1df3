#!/bin/sh
# Tuning on first use (src/cl/cl_tune.c): a CPU device with no entry in the
# tuning file times the GEMM blocks once and saves the fastest (another
# device's entry kept); the next run reads it and does not tune; two
# processes starting together tune once between them; the tuned run's
# checkpoint equals the built-in block's bit for bit; a malformed file is
# left alone; nerfcl devices says where the tunables come from.
nerfcl="$1"; data="$2"; tmp="$3/tune-test"
rm -rf "$tmp"; mkdir -p "$tmp"
pass=0; fail=0
check() { if eval "$2"; then pass=$((pass+1)); else fail=$((fail+1)); echo "FAIL: $1"; fi; }
unset NERFCL_AUTOTUNE NERFCL_TUNE
run="--preset fast --downscale 8 --iters 6 --set n_rays=256 --set eval_every=0"
f="$tmp/tune.json"
printf '{"some other device": {"TM": 4, "VW": 8, "VN": 1, "wg": [8, 1]}}\n' > "$f"
NERFCL_TUNE_FILE="$f" "$nerfcl" train "$data" --out "$tmp/a" $run > "$tmp/a.log" 2>&1; rc=$?
grep '^nerfcl: tuning' "$tmp/a.log"
check "first use: no entry, so the GEMM blocks are timed and the fastest saved (exit $rc)" "[ $rc -eq 0 ] && grep -q '^nerfcl: tuning: .* has no entry in $f: timing 9 GEMM blocks' $tmp/a.log && grep -q '^nerfcl: tuning: GEMM block .* (tuned now, saved to $f): ' $tmp/a.log"
dev=$(NERFCL_AUTOTUNE=0 "$nerfcl" devices | sed -n 's/^selected: .* \/ //p')
check "the file holds this device's block (sane values) and keeps the other device's entry" "python3 -c '
import json, sys
t = json.load(open(sys.argv[1])); d = t[sys.argv[2]]
sys.exit(not (t[\"some other device\"][\"TM\"] == 4 and 1 <= d[\"TM\"] <= 16 and d[\"VW\"] in (8, 16) and d[\"VN\"] in (1, 2) and d[\"TM\"] * d[\"VN\"] <= 16 and len(d[\"wg\"]) == 2 and d[\"fwd_bwd_ms\"] > 0 and \"kchunk\" not in d))
' $f \"$dev\""
NERFCL_TUNE_FILE="$f" "$nerfcl" train "$data" --out "$tmp/b" $run > "$tmp/b.log" 2>&1; rc=$?
check "the second run reads the entry and does not tune (exit $rc)" "[ $rc -eq 0 ] && ! grep -q '^nerfcl: tuning' $tmp/b.log"
out=$(NERFCL_TUNE_FILE="$f" "$nerfcl" devices 2>&1)
check "devices names the tuned block and its file" "echo \"\$out\" | grep -q '^tunables: GEMM block .* (tuning file $f)$'"
out=$(NERFCL_TUNE_FILE="$tmp/none.json" NERFCL_AUTOTUNE=0 "$nerfcl" devices 2>&1)
check "devices names the built-in block where there is no entry" "echo \"\$out\" | grep -q '^tunables: GEMM block .* (built-in defaults)$'"
NERFCL_TUNE_FILE="$tmp/none.json" NERFCL_AUTOTUNE=0 "$nerfcl" train "$data" --out "$tmp/c" $run > "$tmp/c.log" 2>&1; rc=$?
check "NERFCL_AUTOTUNE=0 keeps the built-in block and writes no file (exit $rc)" "[ $rc -eq 0 ] && ! grep -q '^nerfcl: tuning' $tmp/c.log && ! [ -e $tmp/none.json ]"
check "the tuned block's checkpoint is the built-in block's, bit for bit" "cmp -s $tmp/a/ckpt.safetensors $tmp/c/ckpt.safetensors"
# two processes at once on a fresh file: one tunes, the other waits on the
# file's lock and reads what it saved
f2="$tmp/tune2.json"
NERFCL_TUNE_FILE="$f2" "$nerfcl" train "$data" --out "$tmp/p1" $run > "$tmp/p1.log" 2>&1 &
j1=$!
NERFCL_TUNE_FILE="$f2" "$nerfcl" train "$data" --out "$tmp/p2" $run > "$tmp/p2.log" 2>&1 &
j2=$!
wait $j1; r1=$?; wait $j2; r2=$?
n=$(cat "$tmp/p1.log" "$tmp/p2.log" | grep -c '^nerfcl: tuning: .* has no entry')
check "two processes at once tune once between them ($n; exit $r1 $r2)" "[ $r1 -eq 0 ] && [ $r2 -eq 0 ] && [ $n -eq 1 ] && cmp -s $tmp/p1/ckpt.safetensors $tmp/a/ckpt.safetensors && cmp -s $tmp/p2/ckpt.safetensors $tmp/a/ckpt.safetensors"
# a malformed file: one warning, no tuning, the file as it was
printf 'not json' > "$tmp/bad.json"
NERFCL_TUNE_FILE="$tmp/bad.json" "$nerfcl" train "$data" --out "$tmp/m" $run > "$tmp/m.log" 2> "$tmp/m.err"; rc=$?
check "a malformed tuning file: one warning, the built-in block, the file untouched (exit $rc)" "[ $rc -eq 0 ] && [ \$(wc -l < $tmp/m.err) -eq 1 ] && grep -q 'bad.json: malformed tuning file, using built-in defaults' $tmp/m.err && ! grep -q '^nerfcl: tuning' $tmp/m.log && [ \"\$(cat $tmp/bad.json)\" = 'not json' ]"
err=$(NERFCL_TUNE_FILE="$tmp/bad.json" "$nerfcl" devices --tune 2>&1 >/dev/null); rc=$?
check "devices --tune refuses to overwrite a malformed file, in one line (exit $rc: $err)" "[ $rc -eq 2 ] && [ \$(printf '%s\n' \"\$err\" | wc -l) -eq 1 ] && printf '%s\n' \"\$err\" | grep -q 'bad.json: malformed tuning file (left as it is)' && [ \"\$(cat $tmp/bad.json)\" = 'not json' ]"
out=$(NERFCL_TUNE_FILE="$f" "$nerfcl" devices --tune 2>&1); rc=$?
check "devices --tune times the blocks again where there is an entry, keeping the other device's (exit $rc)" "[ $rc -eq 0 ] && echo \"\$out\" | grep -q '^nerfcl: tuning: .* asked for (--tune); saving to $f' && echo \"\$out\" | grep -q '(tuned now, saved to $f)' && grep -q 'some other device' $f"
echo "test_tune: $pass passed, $fail failed"
[ $fail -eq 0 ]
