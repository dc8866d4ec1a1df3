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
echo "test_cli: $pass passed, $fail failed"
[ $fail -eq 0 ]
