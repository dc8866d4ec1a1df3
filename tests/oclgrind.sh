#!/bin/sh
# The ops tests on Oclgrind's simulated OpenCL 1.2 device, which reports
# out-of-bounds accesses (also inside an allocation's slack), data races
# between work-items and uses of uninitialised memory that PoCL's CPU device
# runs through silently; any report fails the test.  The shapes are the
# small subset (test_ops --max-work: flops + bytes <= 2e5, and each op's
# cheapest); --fresh gives each shape its own backend (see test_ops.c on an
# Oclgrind false positive).  Kernels are built with -cl-opt-disable here:
# Oclgrind 21.10's uninitialised-value plugin aborts on the `freeze`
# instruction that clang's optimiser emits ("Unsupported instruction").
# usage: oclgrind.sh TEST_OPS [OP...]
test_ops="$1"; shift
if ! command -v oclgrind >/dev/null 2>&1; then
    echo "FAIL: oclgrind is not installed (Debian package oclgrind; .ci/run installs it)"
    exit 1
fi
log=$(mktemp)
trap 'rm -f "$log"' EXIT
# Oclgrind writes its reports to stderr (its --log file is reopened for
# every context, so with --fresh it keeps only the last one's); every
# report names its kernel on a line "<tab>Kernel: NAME", API errors and
# fatal errors start with "Oclgrind"/"OCLGRIND"
NERFCL_TEST_DEVICE_IS=Oclgrind oclgrind --check-api --data-races --uninitialized --max-errors 20 \
    --build-options -cl-opt-disable "$test_ops" --fresh --max-work 2e5 "$@" 2> "$log"
rc=$?
grep -v '^  done ' "$log" | grep -v '^FAIL' >&2
n=$(grep -c '^	Kernel: \|^Oclgrind\|^OCLGRIND' "$log")
if [ "$n" -gt 0 ]; then
    echo "FAIL: Oclgrind reported $n problem(s); the first:"
    grep -B1 -A5 -m3 '^	Kernel: \|^Oclgrind\|^OCLGRIND' "$log"
    exit 1
fi
grep '^FAIL' "$log"
[ $rc -eq 0 ] || { echo "FAIL: test_ops under Oclgrind exited $rc"; exit 1; }
echo "oclgrind: no reports"
