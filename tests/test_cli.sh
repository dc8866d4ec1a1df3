#!/bin/sh
# nerfcl devices lists the PoCL device; no device or no match: one line, exit 2.
nerfcl="$1"
pass=0; fail=0
check() { if eval "$2"; then pass=$((pass+1)); else fail=$((fail+1)); echo "FAIL: $1"; fi; }
out=$("$nerfcl" devices 2>&1); rc=$?
echo "$out"
check "devices exits 0" "[ $rc -eq 0 ]"
check "devices lists PoCL" "echo \"\$out\" | grep -q 'Portable Computing Language'"
check "devices names the selected device" "echo \"\$out\" | grep -q '^selected: '"
err=$(OCL_ICD_VENDORS=/nonexistent-icd-dir "$nerfcl" devices 2>&1 >/dev/null); rc=$?
echo "no device: $err (exit $rc)"
check "no OpenCL device exits 2" "[ $rc -eq 2 ]"
check "no OpenCL device is one line" "[ \$(echo \"\$err\" | wc -l) -eq 1 ] && echo \"\$err\" | grep -q 'no OpenCL'"
err=$("$nerfcl" devices --device no-such-device 2>&1 >/dev/null); rc=$?
check "unmatched --device exits 2 naming it" "[ $rc -eq 2 ] && echo \"\$err\" | grep -q no-such-device"
err=$(NERFCL_DEVICE=7:3 "$nerfcl" devices 2>&1 >/dev/null); rc=$?
check "bad NERFCL_DEVICE index exits 2" "[ $rc -eq 2 ] && echo \"\$err\" | grep -q 'platform 7'"
out=$("$nerfcl" devices --device 0:0 2>&1); rc=$?
check "--device 0:0 selects" "[ $rc -eq 0 ]"
"$nerfcl" frobnicate >/dev/null 2>&1; rc=$?
check "unknown command exits 2" "[ $rc -eq 2 ]"
# a number option that is not one (or out of range): one line naming the
# option and the value, exit 2, before any work
badnum() { # expected line, command...
    want=$1; shift
    err=$("$nerfcl" "$@" 2>&1 >/dev/null); rc=$?
    check "$* refused (exit $rc: $err)" "[ $rc -eq 2 ] && [ \$(printf '%s\n' \"\$err\" | wc -l) -eq 1 ] && [ \"\$err\" = \"$want\" ]"
}
badnum "nerfcl train: --downscale abc: a whole number, 1..64" train data --out /nonexistent/run --downscale abc
badnum "nerfcl train: --iters 5x: a whole number, 1..100000000" train data --out /nonexistent/run --iters 5x
badnum "nerfcl train: --minutes -2: a number, 0..1e+06" train data --out /nonexistent/run --minutes -2
badnum "nerfcl train: --seed 1.5: a whole number, 0..2^63-2" train data --out /nonexistent/run --seed 1.5
badnum "nerfcl train: --port 70000: a whole number, 0..65535" train data --out /nonexistent/run --port 70000
badnum "nerfcl render: --limit -1: a whole number, 0..1000000" render /nonexistent/run --limit -1
badnum "nerfcl render: --frames 99999999999999999999: a whole number, 1..100000" render /nonexistent/run --frames 99999999999999999999
badnum "nerfcl eval: --downscale 0: a whole number, 1..64" eval /nonexistent/run --downscale 0
badnum "nerfcl colmap: --min-matches q: a whole number, 0..1000000" colmap /nonexistent/photos --min-matches q
badnum "nerfcl colmap: --focal nan: a number, 0..1e+07" colmap /nonexistent/photos --focal nan
badnum "nerfcl colmap: --min-registered 0: a number, 1e-06..1" colmap /nonexistent/photos --min-registered 0
echo "test_cli: $pass passed, $fail failed"
[ $fail -eq 0 ]
