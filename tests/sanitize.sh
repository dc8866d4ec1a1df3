#!/bin/sh
# The host side under AddressSanitizer + UndefinedBehaviorSanitizer (clang,
# no recovery: the first report fails) and the fuzz targets for a bounded
# number of executions each.
#   tests/sanitize.sh BUILD_DIR [RUNS]     (.ci/run: build-san, 20000)
#   FUZZ_SECONDS=S FUZZ_ONLY="colmap_bin npy" tests/sanitize.sh BUILD_DIR -1
#       (bench/run fuzz: each target for S seconds instead of a run count)
# Excluded from the sanitized run: the tests that drive the OpenCL device
# (PoCL JIT-compiles kernels with its own LLVM inside the process; ASan
# reports there are about PoCL, not nerfcl).  They run unsanitized in the
# main suite.  Last line: "sanitize: N passed, N failed".
set -u
root=$(cd "$(dirname "$0")/.." && pwd)
b=$1
runs=${2:-20000}
pass=0
fail=0
ok() { pass=$((pass+1)); }
ko() { fail=$((fail+1)); echo "FAIL: $1"; }
export LSAN_OPTIONS="suppressions=$root/tests/fuzz/lsan.supp"
export ASAN_OPTIONS="fast_unwind_on_malloc=0:detect_leaks=1"
export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1"
if [ ! -f "$b/build.ninja" ]; then
    # -Dmpi=disabled: nothing here runs under mpirun, and Open MPI's own
    # start-up allocations are not ours to judge
    CC=clang CXX=clang++ meson setup "$b" "$root" -Dfuzz=true -Dmpi=disabled -Db_sanitize=address,undefined -Db_lundef=false \
        -Dc_args=-fno-sanitize-recover=all -Dcpp_args=-fno-sanitize-recover=all --buildtype=debugoptimized \
        > "$b.setup.log" 2>&1 || { cat "$b.setup.log"; echo "sanitize: 0 passed, 1 failed"; exit 1; }
fi
targets=${FUZZ_ONLY:-"transforms ckpt config image npy colmap_bin colmap_txt ply view"}
limit=""
[ -n "${FUZZ_SECONDS:-}" ] && limit="-max_total_time=$FUZZ_SECONDS"
want="nerfcl tests/test_io tests/test_metrics tests/test_mesh tests/test_colmap tests/test_scene_kind"
for t in $targets; do want="$want tests/fuzz_$t tests/fuzz_regress_$t"; done
if ! ninja -C "$b" $want > "$b.build.log" 2>&1; then
    tail -30 "$b.build.log"
    echo "sanitize: 0 passed, 1 failed"
    exit 1
fi
# host-side tests (images, scenes, plots, metrics) and the fuzz regressions
meson test -C "$b" --no-rebuild --suite io --suite fuzz --print-errorlogs > "$b.test.log" 2>&1
log="$b/meson-logs/testlog.json"
p=$(grep -c '"result": "OK"' "$log" 2>/dev/null || true)
t=$(grep -c '"result": ' "$log" 2>/dev/null || true)
p=${p:-0}; t=${t:-0} # no log (meson refused to start): counted as none ran
pass=$((pass + p))
fail=$((fail + t - p))
[ "$t" -gt 0 ] || { tail -3 "$b.test.log"; ko "no sanitized tests ran"; }
grep -E "^ *[0-9]+/[0-9]+ " "$b.test.log"
# a short train, render and eval of the default scene: no leak, no UB
# (the reference backend: the host code of the whole pipeline, no PoCL)
r="$b/san-run"
rm -rf "$r"
if "$b/nerfcl" train "$root/data/objects" --out "$r" --device ref --preset small --downscale 8 --iters 2 \
    --set n_rays=16 --set chunk=16 --set n_coarse=8 --set n_fine=8 --set width=8 --set view_width=4 --set eval_every=1 \
    > "$r.log" 2>&1 &&
    "$b/nerfcl" render "$r" --device ref --limit 1 --depth --opacity >> "$r.log" 2>&1 &&
    "$b/nerfcl" eval "$r" --device ref --limit 1 >> "$r.log" 2>&1; then
    ok
    echo "sanitized train/render/eval (reference backend): no leak, no undefined behaviour"
else
    tail -20 "$r.log"
    ko "sanitized train/render/eval"
fi
# each target in a subshell writing $b/fuzz-$t.result (ok, or its report);
# two lanes on the two cores: the slowest target (image: OpenImageIO under
# ASan) alone in one, the rest in turn in the other
fuzz_one() {
    t=$1
    c="$b/fuzz-corpus/$t"
    rm -rf "$c" "$b/fuzz-$t.result" "$b/fuzz-$t-leaks.log"
    mkdir -p "$c"
    cp "$root/tests/fuzz/seeds/$t/"* "$c/"
    # the inputs of crashes found and fixed start the corpus too, so a
    # regression is found under the fuzzer's limits in its first runs
    find "$root/tests/fuzz/regress/$t" -type f -exec cp {} "$c/" \;
    # limits: 1.5 GiB a malloc (the largest image read is 1 GiB as floats).
    # Two passes: the fuzzing with ASan's fast unwinder and no leak check,
    # then every input of the corpus it grew once more with the full
    # unwinder and the leak check.  The full unwinder on every malloc is what
    # the leak suppressions need (a stack through Debian's libraries, built
    # without frame pointers, ends at their first frame: OpenImageIO's
    # suppressed leak then showed as one in libstdc++), and it made the
    # image target about 3x slower (20000 runs: 220 s in CI, 190 s idle,
    # against 69-91 s with the fast one), most of this script's time; a
    # leak's path is coverage, so the corpus keeps an input that takes it.
    lim="-max_len=4096 -timeout=10 -rss_limit_mb=3072 -malloc_limit_mb=1536 -artifact_prefix=$b/fuzz-crash-$t-"
    if ASAN_OPTIONS="fast_unwind_on_malloc=1:detect_leaks=0" "$b/tests/fuzz_$t" -runs="$runs" $limit -detect_leaks=0 $lim \
        "$c" > "$b/fuzz-$t.log" 2>&1 &&
        "$b/tests/fuzz_$t" -runs=0 $lim "$c" > "$b/fuzz-$t-leaks.log" 2>&1; then
        echo "ok fuzz_$t: $(grep -o 'Done [0-9]* runs in [0-9]* second(s)' "$b/fuzz-$t.log"), the $(ls "$c" | wc -l) inputs of its corpus checked for leaks" > "$b/fuzz-$t.result"
    else
        cat "$b/fuzz-$t-leaks.log" >> "$b/fuzz-$t.log" 2>/dev/null
        {
            echo "failed"
            # -a: a decoder's message can make the log look binary to grep
            grep -a -E "ERROR|SUMMARY|runtime error|Test unit written" "$b/fuzz-$t.log" | head -5
            tail -c 1500 "$b/fuzz-$t.log" | grep -a -v -E "^(Suppressions used:|  count|-----| +[0-9]+ +[0-9]+ )" | tail -8
            # the input itself, so a CI log alone reproduces it (xxd -r -p)
            for x in "$b/fuzz-crash-$t-"*; do
                [ -f "$x" ] && echo "crash input $(basename "$x") ($(wc -c < "$x") bytes, hex):" && od -An -v -tx1 "$x" | tr -d ' \n' | head -c 4096 && echo
            done
        } > "$b/fuzz-$t.result"
    fi
}
slow=""
rest=""
for t in $targets; do
    if [ "$t" = image ]; then slow=image; else rest="$rest $t"; fi
done
[ -n "$slow" ] && { fuzz_one "$slow" & }
for t in $rest; do fuzz_one "$t"; done
wait
for t in $targets; do
    r="$b/fuzz-$t.result"
    if [ -f "$r" ] && head -1 "$r" | grep -q '^ok '; then
        ok
        sed 's/^ok //' "$r"
    else
        [ -f "$r" ] && tail -n +2 "$r"
        ko "fuzz_$t (crash input: $b/fuzz-crash-$t-*)"
    fi
done
echo "sanitize: $pass passed, $fail failed"
[ "$fail" -eq 0 ]
