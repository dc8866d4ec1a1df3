#!/bin/sh
# From photos to a trained scene with the real colmap program (CI installs
# it): `nerfcl colmap` on the 48 forward photos registers >= 95% and, after
# a similarity alignment, >= 95% of the camera centres are within 3% of the
# cameras' extent and rotations within 1 degree of the true poses (not all:
# COLMAP is not deterministic, and one run in 8 put one camera 16.6% off;
# the worst is printed); the scene
# trains; COLMAP missing, failing, or registering nothing gives one clear
# line, a non-zero exit and no scene directory.  Also: the same model scaled
# by 1e-3 / 1e3 and shifted by 1e4 trains to the same PSNR (0.5 dB).
# The view-graph threshold is chosen from the matches (printed); a copy of
# the forward photos at half resolution (128x96: fewer features) goes from
# photos to a trained scene with no option given; every model is judged by
# its verified matches, a recorded run whose mapper stopped at 10 photos is
# mapped again to all 48, and the 360 garden (its matches replayed from one
# run) registers without a wrong camera.
#   test_colmap.sh NERFCL TEST_COLMAP DATA FIXTURES BUILD IMGDOWN
nerfcl="$1"; tc="$2"; data="$3"; fix="$4"; tmp="$5/colmap-test"; imgdown="$6"
rm -rf "$tmp"; mkdir -p "$tmp"
pass=0; fail=0
check() { if eval "$2"; then pass=$((pass+1)); else fail=$((fail+1)); echo "FAIL: $1"; fi; }
one_line() { [ "$(printf '%s\n' "$1" | wc -l)" -eq 1 ]; }

command -v colmap >/dev/null 2>&1 || echo "colmap is not installed (apt-get install colmap): the next checks fail"

# photos -> scene: the camera's focal length (355.56 px, data/forward's
# README) as the prior, COLMAP's default camera model
"$nerfcl" colmap "$data/forward/images" --out "$tmp/fwd" --focal 355.56 > "$tmp/fwd.log" 2>&1; rc=$?
cat "$tmp/fwd.log"
check "nerfcl colmap on the forward photos (exit $rc)" "[ $rc -eq 0 ] && [ -f $tmp/fwd/sparse/images.bin ] && [ -d $tmp/fwd/images ] && [ ! -e $tmp/fwd.partial ]"
check "it reports the registration and the reprojection error" "grep -q 'registered 4[0-9] of 48 photos.*reprojection error' $tmp/fwd.log"
check "it says which view-graph threshold it chose and why" "grep -q '^view graph: [0-9]* verified pairs of 48 photos; --min-matches [0-9]* keeps' $tmp/fwd.log"
"$tc" --align "$tmp/fwd/sparse" "$data/forward/transforms.json" 48 > "$tmp/align.log" 2>&1; rc=$?
cat "$tmp/align.log"
check "poses agree with the true ones after a similarity (exit $rc)" "[ $rc -eq 0 ]"
"$nerfcl" train "$tmp/fwd" --out "$tmp/run" --preset preview --iters 30 > "$tmp/run.log" 2>&1; rc=$?
check "the COLMAP scene trains, NDC chosen, every 8th photo held out (exit $rc)" "[ $rc -eq 0 ] && grep -q 'NDC' $tmp/run.log && grep -q '42 training views' $tmp/run.log && grep -q 'normalised:' $tmp/run.log"

# half resolution, no option at all: at the old fixed --min-matches 100 no
# photo registered; the threshold chosen from the matches registers >= 95%
# and the scene trains.  Its poses are printed against the truth, not
# bounded: 4 runs here put the worst camera 5.0-11.9% of the extent and
# 0.8-1.9 degrees off (the README's table), outside what the full-resolution
# photos hold.  A failure must be one line naming the cause.
mkdir -p "$tmp/half"
"$imgdown" "$data/forward/images" "$tmp/half" 2
"$nerfcl" colmap "$tmp/half" --out "$tmp/fwd_half" > "$tmp/half.log" 2> "$tmp/half.err"; rc=$?
cat "$tmp/half.log" "$tmp/half.err"
check "half resolution, no option: a scene (exit $rc), or one line naming the cause" "[ $rc -eq 0 ] || { one_line \"\$(cat $tmp/half.err)\" && grep -q 'view graph kept' $tmp/half.err; }"
check "half resolution: at least 95% of the 48 photos registered, below the old fixed 100" "grep -q 'registered 4[6-8] of 48 photos at --min-matches \(70\|50\|35\|25\|15\),' $tmp/half.log"
"$tc" --align "$tmp/fwd_half/sparse" "$data/forward/transforms.json" 48 0.95 100 180 > "$tmp/align_half.log" 2>&1
head -1 "$tmp/align_half.log"
"$nerfcl" train "$tmp/fwd_half" --out "$tmp/run_half" --preset preview --iters 30 > "$tmp/run_half.log" 2>&1; rc=$?
check "the half-resolution scene trains (exit $rc)" "[ $rc -eq 0 ] && grep -q 'NDC' $tmp/run_half.log"

check "the model is judged by its verified matches" "grep -q '^judged by the verified matches: .* within 4 px' $tmp/fwd.log"

# COLMAP's matching is not deterministic (more than one thread): one CI run's
# matches of the forward photos (fixtures: forward-mapper-stops.db.gz, its
# keypoints and verified matches) make the real mapper keep a first model of
# 10 photos and stop, at every threshold, though the view graph connects all
# 48.  Replayed (a colmap whose extraction copies that database and whose
# matching does nothing; the mapper and the rest are the real program), the
# stage must map again discarding models that small and register the 48
# within 3% / 1 degree.  With the second mapping failing, it keeps the first.
cat > "$tmp/replay_colmap" <<EOF
#!/bin/sh
db=""; prev=""; mms=""
for a in "\$@"; do
    [ "\$prev" = --database_path ] && db="\$a"
    [ "\$prev" = --Mapper.min_model_size ] && mms="\$a"
    prev="\$a"
done
case "\$1" in
feature_extractor) f="\${REPLAY_DB:-$fix/forward-mapper-stops.db.gz}"
    case " \$* " in *" --SiftExtraction.peak_threshold "*) f="\${REPLAY_DB_MORE:-\$f}" ;; esac
    gzip -dc "\$f" > "\$db" ;;
*_matcher) ;;
mapper) if [ -n "\$mms" ] && [ -n "\$REPLAY_SECOND_FAILS" ]; then echo "fake: no model" >&2; exit 1; fi
        exec colmap "\$@" ;;
*) exec colmap "\$@" ;;
esac
EOF
chmod +x "$tmp/replay_colmap"
"$nerfcl" colmap "$data/forward/images" --out "$tmp/replay" --focal 355.56 --colmap "$tmp/replay_colmap" > "$tmp/replay.log" 2>&1; rc=$?
grep -v '^not registered' "$tmp/replay.log"
check "replayed matches: the mapper stopped at 10 photos and the stage mapped again (exit $rc)" "[ $rc -eq 0 ] && grep -q '^registered 10 of 48 photos at --min-matches 100 (10 reliable) where the view graph connects 48: .*mapping again discarding models of 10 or fewer' $tmp/replay.log && grep -q 'second mapping registered 48 (48 reliable): keeping the second' $tmp/replay.log"
"$tc" --align "$tmp/replay/sparse" "$data/forward/transforms.json" 48 > "$tmp/align_replay.log" 2>&1; rc=$?
head -1 "$tmp/align_replay.log"
check "replayed matches: 48 registered, poses within 3% / 1 degree (exit $rc)" "[ $rc -eq 0 ] && grep -q '^registered 48 of 48 photos at --min-matches 100,' $tmp/replay.log"
REPLAY_SECOND_FAILS=1 "$nerfcl" colmap "$data/forward/images" --out "$tmp/replay1" --focal 355.56 --min-matches 100 --colmap "$tmp/replay_colmap" > "$tmp/replay1.log" 2> "$tmp/replay1.err"; rc=$?
grep -v '^not registered' "$tmp/replay1.log"; cat "$tmp/replay1.err"
r1="$tmp/replay1"; [ $rc -eq 0 ] || r1="$tmp/replay1.partial"
check "the second mapping failing, the first is kept (exit $rc)" "grep -q 'keeping the first' $tmp/replay1.log && [ -d $r1/colmap/sparse/0 ] && [ ! -e $r1/colmap/sparse-first ] && { [ $rc -eq 0 ] || one_line \"\$(cat $tmp/replay1.err)\"; }"

# the 360 garden as a user brings it (96 JPEG photos 256x192 all around a
# table; true poses in data/garden/transforms.json), no option given, its
# features and verified matches replayed from one run of COLMAP 3.8 on them
# (fixtures: garden-matches.db.gz with COLMAP's SIFT defaults, 209 features a
# photo, and garden-matches-more.db.gz with the more features the stage asks
# for: keypoints and verified matches only; the mapper, the judge and the
# undistorter are the real programs).  COLMAP's matching of these photos takes
# 3 of the stage's 5 minutes and differs from run to run; live, the stage
# registered 45-50 photos with SIFT's defaults, 24-75 with more features,
# 71-93 with relaxed registration, with wrong cameras among them (one run put
# a photo 18.6% of the extent and 36 degrees off); the live path itself is
# what the forward photos above test.  On the recorded matches: defaults 50
# photos reliable, more features 51 registered (41 reliable, mapping again
# discarding models of 51 or fewer registers none), relaxed 70 registered, of
# which the judge leaves out 4: the two whose poses rest on fewer than the
# 30 points COLMAP asks of a photo it registers (IMG_0005 on 24, 11.9% / 20
# degrees off the truth; IMG_0006 on 25, 0.9% / 4.9 degrees), and two false
# alarms (within 0.9% / 1.6 degrees, with 37% and 44% of their transfers
# agreeing where the model's photos have 70%).  The 66 kept are within 2.4% /
# 5.9 degrees.  What must hold: a scene (or one line naming the cause), every
# camera of it within 6% of the extent and 12 degrees of the truth after a
# similarity (without the points rule IMG_0005 stays: red).  Live runs put a chain of cameras off
# together (worst 10.2% / 15.7 and 11.5% / 18.6 deg, 68 of 69 and of 68
# within 6.2% / 11.6), each agreeing with its neighbours, as COLMAP's focal
# settles 10% long; single misplaced photos are also tested on a synthetic
# capture in test_colmap.
REPLAY_DB="$fix/garden-matches.db.gz" REPLAY_DB_MORE="$fix/garden-matches-more.db.gz" "$nerfcl" colmap "$data/garden/photos" --out "$tmp/garden" --colmap "$tmp/replay_colmap" > "$tmp/garden.log" 2> "$tmp/garden.err"; rc=$?
grep -v '^not registered' "$tmp/garden.log"; cat "$tmp/garden.err"
check "garden, no option: a scene (exit $rc), or one line naming the cause" "[ $rc -eq 0 ] || { one_line \"\$(cat $tmp/garden.err)\" && grep -q 'registered' $tmp/garden.err; }"
check "garden: every try judged, the best kept" "grep -q '^judged by the verified matches' $tmp/garden.log && grep -q '^taking the try with' $tmp/garden.log"
if [ $rc -eq 0 ]; then
    "$tc" --align "$tmp/garden/sparse" "$data/garden/transforms.json" 96 0.5 6 12 1.0 > "$tmp/align_garden.log" 2>&1; rc=$?
    grep -v '^  IMG' "$tmp/align_garden.log"
    check "garden: every camera of the scene within 6% / 12 deg of the truth" "[ $rc -eq 0 ]"
fi

# failures: one line on stderr, exit != 0, no scene presented
err=$("$nerfcl" colmap "$data/forward/images" --out "$tmp/none" --colmap /nonexistent/colmap 2>&1 >/dev/null); rc=$?
check "colmap missing: '$err' (exit $rc)" "[ $rc -ne 0 ] && one_line \"\$err\" && printf '%s' \"\$err\" | grep -q 'not installed' && [ ! -e $tmp/none ]"
printf '#!/bin/sh\necho "F1212 feature_extractor.cc: fake failure" >&2\nexit 3\n' > "$tmp/fake_colmap"; chmod +x "$tmp/fake_colmap"
err=$("$nerfcl" colmap "$data/forward/images" --out "$tmp/fails" --colmap "$tmp/fake_colmap" 2>&1 >/dev/null); rc=$?
check "colmap failing names the stage and the log: '$err' (exit $rc)" "[ $rc -ne 0 ] && one_line \"\$err\" && printf '%s' \"\$err\" | grep -q 'feature extraction failed.*colmap.log.*fake failure' && [ ! -e $tmp/fails ] && [ -d $tmp/fails.partial ]"
"$tc" --make-noise "$tmp/noisy" 3 > /dev/null 2>&1  # three unrelated noise photos
err=$("$nerfcl" colmap "$tmp/noisy" --out "$tmp/few" 2>&1 >/dev/null); rc=$?
check "photos that do not register: '$err' (exit $rc)" "[ $rc -ne 0 ] && one_line \"\$err\" && printf '%s' \"\$err\" | grep -q 'registered none of the 3 photos' && [ ! -e $tmp/few ]"
"$nerfcl" colmap "$data/forward/images" --out "$tmp/fwd" > /dev/null 2>"$tmp/exists.err"; rc=$?
check "an existing scene is never overwritten (exit $rc)" "[ $rc -ne 0 ] && grep -q 'already exists' $tmp/exists.err && [ -f $tmp/fwd/sparse/images.bin ]"

# scale is arbitrary: the same model at x1e-3, x1e3, +1e4 (written by test_colmap) trains alike
"$tc" "$tmp" "$data" "$fix" > "$tmp/tc.log" 2>&1
check "test_colmap wrote the scaled scenes" "[ -d $tmp/colmap_t/scene_0 ]"
for s in bin 0 1 2; do
    "$nerfcl" train "$tmp/colmap_t/scene_$s" --out "$tmp/s$s" --preset preview --downscale 2 --iters 150 > "$tmp/s$s.log" 2>&1
    sed -n 's/^held-out view .*: psnr \([0-9.]*\) dB.*/\1/p' "$tmp/s$s.log" | head -1 > "$tmp/s$s.psnr"
done
echo "held-out PSNR after 150 steps: base $(cat $tmp/sbin.psnr), x1e-3 $(cat $tmp/s0.psnr), x1e3 $(cat $tmp/s1.psnr), +1e4 $(cat $tmp/s2.psnr) dB"
for s in 0 1 2; do
    check "scaled model $s trains to the base PSNR within 0.5 dB" "awk -v a=\$(cat $tmp/sbin.psnr) -v b=\$(cat $tmp/s$s.psnr) 'BEGIN { d = a - b; exit !(a > 10 && (d < 0 ? -d : d) <= 0.5) }'"
done
echo "colmap-cli: $pass passed, $fail failed"
[ "$fail" -eq 0 ]
