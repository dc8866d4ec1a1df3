project('nerfcl', ['c', 'cpp'],
  version : '0.1.0',
  license : 'MIT',
  meson_version : '>=1.0',
  default_options : ['c_std=c11', 'cpp_std=c++17', 'warning_level=3', 'buildtype=release',
                     'b_ndebug=false'])

cc = meson.get_compiler('c')
m_dep = cc.find_library('m', required : false)
opencl_dep = dependency('OpenCL')
oiio_dep = dependency('OpenImageIO')
cjson_dep = dependency('libcjson')
sqlite_dep = dependency('sqlite3')
thread_dep = dependency('threads')
# surface extraction for `nerfcl export --mesh` (OpenVDB's volumeToMesh;
# Debian's libopenvdb-dev: its headers use TBB, no pkg-config file)
cxx = meson.get_compiler('cpp')
mhd_dep = dependency('libmicrohttpd') # nerfcl view: the viewer's HTTP server
# data-parallel training under mpirun (src/dist/): optional; without it
# nerfcl is one process and says so when started by mpirun
mpi_dep = dependency('mpi', language : 'c', required : get_option('mpi'))
mpi_args = mpi_dep.found() ? ['-DNERFCL_MPI'] : []
openvdb_dep = declare_dependency(dependencies : [cxx.find_library('openvdb'), dependency('tbb'), dependency('Imath')])
if not cxx.has_header('openvdb/tools/VolumeToMesh.h')
  error('OpenVDB headers not found: apt-get install libopenvdb-dev')
endif

# Kernels are compiled by the OpenCL driver without -cl-fast-relaxed-math;
# the host reference must not use fast math either.
add_project_arguments('-D_POSIX_C_SOURCE=200809L', '-fno-fast-math', language : 'c')
add_project_arguments('-DNERFCL_PRESET_DIR="' + (meson.project_source_root() / 'data' / 'presets') + '"', language : 'c')

# a fuzzing build keeps the image decoders' stderr (src/io/image_oiio.cpp)
if get_option('fuzz')
  add_project_arguments('-DNERFCL_FUZZ_BUILD', language : ['c', 'cpp'])
endif

inc = include_directories('include')
subdir('kernels')
subdir('web')

core_src = files(
  'src/core/status.c',
  'src/core/env.c',
  'src/core/quiet.c',
  'src/core/geom.c',
  'src/ops/backend.c',
  'src/ops/op_desc.c',
  'src/ref/ref_ops.c',
  'src/ref/ref_backend.c',
  'src/cl/cl_ctx.c',
  'src/cl/cl_backend.c',
  'src/cl/cl_tune.c',
  'src/model/mlp.c',
  'src/model/nerf.c',
  'src/model/nerf_dist.c',
  'src/dist/dist_threads.c',
  'src/io/image_oiio.cpp',
  'src/io/scene.c',
  'src/io/scene_kind.c',
  'src/io/llff.c',
  'src/io/colmap.c',
  'src/io/colmap_db.c',
  'src/io/colmap_judge.c',
  'src/io/checkpoint.c',
  'src/io/metrics.c',
  'src/io/plot.c',
  'src/io/ply.c',
  'src/io/mesh_cmp.c',
  'src/app/run_config.c',
  'src/app/run.c',
  'src/app/export.c',
  'src/app/grid.c',
  'src/app/viewer.c',
  'src/app/view_model.c',
  'src/app/app.c',
  'src/app/proc.c',
  'src/app/campath.c',
  'src/app/cameras.c',
  'src/app/render.c',
  'src/app/trainer.c',
  'src/app/sfm.c',
)

# OpenVDB's and TBB's headers are compiled into the shim: the sanitized
# build leaves that one file uninstrumented (UBSan reports misaligned
# downcasts inside TBB's concurrent_hash_map, not nerfcl's code)
iso_args = get_option('b_sanitize') != 'none' ? ['-fno-sanitize=all'] : []
dist_lib = static_library('nerfcl_dist', 'src/dist/dist_mpi.c', include_directories : inc,
  dependencies : mpi_dep, c_args : mpi_args)
isovdb_lib = static_library('nerfcl_isovdb', 'src/app/isosurface_vdb.cpp', include_directories : inc,
  dependencies : openvdb_dep, cpp_args : iso_args)
nerfcl_lib = static_library('nerfcl', core_src, kernels_c, web_c, link_whole : [isovdb_lib, dist_lib],
  include_directories : [inc, include_directories('src/cl')],
  dependencies : [opencl_dep, oiio_dep, cjson_dep, sqlite_dep, openvdb_dep, mhd_dep, m_dep, thread_dep])
nerfcl_dep = declare_dependency(link_with : nerfcl_lib,
  include_directories : [inc, include_directories('src')],
  dependencies : [opencl_dep, oiio_dep, cjson_dep, sqlite_dep, openvdb_dep, mhd_dep, m_dep, thread_dep, mpi_dep])

nerfcl_exe = executable('nerfcl', 'src/cli/main.c', 'src/cli/train.c', 'src/cli/export.c', 'src/cli/view.c', 'src/cli/colmap_cmd.c', 'src/cli/cli.c',
  dependencies : nerfcl_dep, install : true)

subdir('tests')
subdir('bench')
