harness = static_library('harness', 'harness.c', dependencies : nerfcl_dep)
harness_dep = declare_dependency(link_with : harness, dependencies : nerfcl_dep)

test_env = environment()
test_env.set('POCL_CACHE_DIR', meson.project_build_root() / 'pocl-cache')
# the built-in GEMM block, not one tuned on first use (the timing would land
# in a test's output, and tests/test_tune.sh checks tuning on its own), nor
# one from the machine's tuning file (a file that is never written)
no_tune_file = meson.project_build_root() / 'tests-no-tune.json'
test_env.set('NERFCL_AUTOTUNE', '0')
test_env.set('NERFCL_TUNE_FILE', no_tune_file)
# the host-side tests (io suite, also run under ASan): no tuning and no tuning
# file either, but PoCL's cache where it is (a fresh cache makes PoCL's LLVM
# compile, whose allocations LeakSanitizer reports)
host_env = environment()
host_env.set('NERFCL_AUTOTUNE', '0')
host_env.set('NERFCL_TUNE_FILE', no_tune_file)

test_ops = executable('test_ops', 'test_ops.c', dependencies : harness_dep)
# one test per op, from the op list that also builds nc_op_descs[]
fs = import('fs')
all_ops = []
foreach line : fs.read(meson.project_source_root() / 'include' / 'nerfcl' / 'op_list.h').split('\n')
  l = line.strip()
  if l.startswith('X(')
    all_ops += l.substring(2).split(')')[0]
  endif
endforeach
test('march-props', executable('test_march', 'test_march.c', dependencies : harness_dep), env : test_env, suite : 'ops')
test('cl-args', executable('test_cl', 'test_cl.c', dependencies : harness_dep), env : test_env, suite : 'ops')
executable('oclgrind_repro', 'oclgrind_repro.c', dependencies : opencl_dep)
test('ops-list', test_ops, args : ['--expect'] + all_ops, env : test_env, suite : 'ops')
foreach op : all_ops
  test('ops-' + op, test_ops, args : [op], env : test_env, suite : 'ops', timeout : 900)
endforeach
# a second, strict OpenCL implementation: every op's small shapes under
# Oclgrind (out-of-bounds, races, uninitialised values; tests/oclgrind.sh),
# and PoCL's single-threaded `basic` device (another work-group scheduler)
oclgrind_sh = find_program('oclgrind.sh')
foreach op : all_ops
  test('oclgrind-' + op, oclgrind_sh, args : [test_ops, op], env : test_env, suite : 'oclgrind', timeout : 900)
endforeach
basic_env = environment()
basic_env.set('POCL_CACHE_DIR', meson.project_build_root() / 'pocl-cache')
basic_env.set('POCL_DEVICES', 'basic')
basic_env.set('NERFCL_AUTOTUNE', '0')
basic_env.set('NERFCL_TUNE_FILE', no_tune_file)
basic_env.set('NERFCL_TEST_DEVICE_IS', 'basic')
test('pocl-basic-ops', test_ops, env : basic_env, suite : 'pocl-basic', timeout : 900)
# the GEMM kernels under other register blocks (NERFCL_TUNE=TM,VW,WG0,WG1,VN):
# odd row counts, 8-wide vectors, two vectors per block, other work-groups,
# so every tile path and its tails meets the reference (the fused MLP
# blocks its outputs by the same vector width)
foreach tile : [['tm5-vw8', '5,8,16,1,1'], ['tm7-vn2', '7,16,16,1,2'], ['tm3-vw8-vn2', '3,8,4,4,2']]
  tile_env = environment()
  tile_env.set('POCL_CACHE_DIR', meson.project_build_root() / 'pocl-cache')
  tile_env.set('NERFCL_TUNE', tile[1])
  tile_env.set('NERFCL_AUTOTUNE', '0')
  tile_env.set('NERFCL_TUNE_FILE', no_tune_file)
  foreach op : ['linear_fwd', 'linear_bwd', 'mlp_fused_fwd', 'mlp_fused_bwd', 'mlp_fused_grad']
    test('ops-' + op + '-' + tile[0], test_ops, args : [op], env : tile_env, suite : 'ops', timeout : 900)
  endforeach
endforeach

# the GPUs' forms of three ops that CPUs run in vector lanes: the hash
# forward (a work-item per point and level; CPUs take hash_fwd8 for 2
# features), Adam (a parameter a work-item; CPUs take adam_step16) and the
# weight gradients' chunk sums (an output a work-item; CPUs take
# linear_reduce32)
foreach form : [['hash_fwd', 'per-point', 'NERFCL_HASH_FWD8'], ['adam', 'per-param', 'NERFCL_ADAM16'],
                ['linear_bwd', 'reduce-per-output', 'NERFCL_REDUCE32']]
  form_env = environment()
  form_env.set('NERFCL_AUTOTUNE', '0')
  form_env.set('NERFCL_TUNE_FILE', no_tune_file)
  form_env.set('POCL_CACHE_DIR', meson.project_build_root() / 'pocl-cache')
  form_env.set(form[2], '0')
  test('ops-' + form[0] + '-' + form[1], test_ops, args : [form[0]], env : form_env, suite : 'ops', timeout : 900)
  test('oclgrind-' + form[0] + '-' + form[1], oclgrind_sh, args : [test_ops, form[0]], env : form_env,
       suite : 'oclgrind', timeout : 900)
endforeach

test('grad', executable('test_grad', 'test_grad.c', dependencies : harness_dep),
     env : test_env, suite : 'grad', timeout : 600)
test('numerics', executable('test_numerics', 'test_numerics.c', dependencies : harness_dep),
     env : test_env, suite : 'numerics', timeout : 300)
test('determinism', executable('test_determinism', 'test_determinism.c', dependencies : harness_dep),
     env : test_env, suite : 'determinism', timeout : 600)
test('mlp', executable('test_mlp', 'test_mlp.c', dependencies : harness_dep),
     env : test_env, suite : 'mlp', timeout : 300)
test('io', executable('test_io', 'test_io.c', dependencies : harness_dep),
     args : [meson.current_build_dir(), meson.project_source_root() / 'data'], env : host_env, suite : 'io', timeout : 300)
test('cli', find_program('test_cli.sh'), args : [nerfcl_exe], env : test_env, suite : 'cli')
# (priority: it times GEMM blocks for 3-4 minutes in the suite; without one it
# ran last, alone, as the suite's tail)
test('tune', find_program('test_tune.sh'), args : [nerfcl_exe, meson.project_source_root() / 'data' / 'objects',
     meson.current_build_dir()], env : test_env, suite : 'cli', timeout : 600, priority : 5)
test('nerf-step', executable('test_nerf', 'test_nerf.c', dependencies : harness_dep),
     env : test_env, suite : 'nerf', timeout : 900)
imgcmp = executable('imgcmp', 'imgcmp.c', dependencies : nerfcl_dep)
imgdown = executable('imgdown', 'imgdown.c', dependencies : nerfcl_dep)
imgpsnr = executable('imgpsnr', 'imgpsnr.c', dependencies : nerfcl_dep)
# the five longest tests start first, so the short ones fill in around
# them rather than one long test running alone at the end (priority):
# train and mpi together, then colmap-cli in mpi's place (alone on 2 cores
# of a Zen 3: colmap-cli 9 min, train 5, mpi 4; in the suite, beside
# another test, half as long again to twice that: colmap-cli 17 min, train
# 14 and mpi 11 when colmap-cli and train started together), then kill and
# the viewer
# the viewer in headless Chromium (skipped, saying so, where it is not installed)
test('viewer', find_program('python3'),
     args : [meson.current_source_dir() / 'viewer_test.py', nerfcl_exe, imgpsnr,
             meson.project_source_root() / 'data' / 'objects', meson.current_build_dir()],
     env : test_env, suite : 'viewer', timeout : 900, priority : 6)
test('train', find_program('test_train.sh'),
     args : [nerfcl_exe, meson.project_source_root() / 'data' / 'objects', meson.current_build_dir(), imgcmp],
     env : test_env, suite : 'train', timeout : 3600, priority : 10)
test('metrics', executable('test_metrics', 'test_metrics.c', dependencies : harness_dep), env : host_env, suite : 'io')
test('mesh', executable('test_mesh', 'test_mesh.c', dependencies : harness_dep), args : [meson.current_build_dir()], env : host_env,
     suite : 'io')

# Fuzz targets (tests/fuzz): each parser's entry point runs on its seeds and
# on every crash input once found and fixed (regress/) in every build; with
# -Dfuzz=true (clang) the libFuzzer binaries are built too (.ci/run runs
# them for a bounded number of executions).
fuzz_targets = {
  'transforms' : [],
  'ckpt' : [],
  'config' : [],
  'image' : [],
  'npy' : [],
  'colmap_bin' : [],
  'colmap_txt' : [],
  'ply' : [],
  'view' : [],
}
foreach name, extra : fuzz_targets
  src = ['fuzz' / 'fuzz_' + name + '.c'] + extra
  test('fuzz-regress-' + name,
       executable('fuzz_regress_' + name, src + ['fuzz' / 'regress_main.c'], dependencies : nerfcl_dep),
       args : [meson.current_source_dir() / 'fuzz' / 'seeds' / name,
               meson.current_source_dir() / 'fuzz' / 'regress' / name],
       suite : 'fuzz')
  if get_option('fuzz')
    executable('fuzz_' + name, src, dependencies : nerfcl_dep,
               c_args : ['-fsanitize=fuzzer'], link_args : ['-fsanitize=fuzzer'])
  endif
endforeach
# data parallelism under mpirun: bit-identical to one process for 1, 2 and 3
# ranks, a killed rank, ranks that differ (skipped without MPI)
test('mpi', find_program('test_mpi.sh'),
     args : [nerfcl_exe, meson.project_source_root() / 'data' / 'objects', meson.project_source_root() / 'data' / 'garden',
             meson.current_build_dir(), meson.project_source_root() / 'kernels'],
     env : test_env, suite : 'mpi', timeout : 3000, priority : 9)
test('kill', find_program('test_kill.sh'),
     args : [nerfcl_exe, meson.project_source_root() / 'data' / 'objects', meson.current_build_dir()],
     env : test_env, suite : 'reliability', timeout : 600, priority : 7)
test_colmap = executable('test_colmap', 'test_colmap.c', dependencies : [harness_dep, dependency('libcjson'), dependency('sqlite3')])
test('colmap', test_colmap,
     args : [meson.current_build_dir(), meson.project_source_root() / 'data', meson.current_source_dir() / 'data' / 'colmap'],
     env : host_env, suite : 'io', timeout : 300)
test('colmap-cli', find_program('test_colmap.sh'),
     args : [nerfcl_exe, test_colmap, meson.project_source_root() / 'data', meson.current_source_dir() / 'data' / 'colmap',
             meson.current_build_dir(), imgdown],
     env : test_env, suite : 'colmap', timeout : 1500, priority : 8)
test('scene-kind', executable('test_scene_kind', 'test_scene_kind.c', dependencies : harness_dep),
     args : [meson.current_build_dir(), meson.project_source_root() / 'data'], env : host_env, suite : 'io', timeout : 300)
