harness = static_library('harness', 'harness.c', dependencies : nerfcl_dep)
harness_dep = declare_dependency(link_with : harness, dependencies : nerfcl_dep)

test_env = environment()
test_env.set('POCL_CACHE_DIR', meson.project_build_root() / 'pocl-cache')

test_ops = executable('test_ops', 'test_ops.c', dependencies : harness_dep)
foreach op : ['encode_fwd', 'encode_bwd', 'linear_fwd', 'linear_bwd', 'rays', 'sample',
              'points', 'composite_fwd', 'composite_bwd', 'resample', 'mse', 'adam']
  test('ops-' + op, test_ops, args : [op], env : test_env, suite : 'ops', timeout : 900)
endforeach
