bench_ops = executable('bench_ops', 'bench_ops.c', dependencies : nerfcl_dep)
benchmark('ops', bench_ops, args : ['--reps', '3'], timeout : 1800)

bench_throughput = executable('bench_throughput', 'bench_throughput.c', dependencies : nerfcl_dep)

# the machine's FP32 ceiling: needs contraction into FMA and the native vector width
fma_args = ['-O3', '-ffp-contract=fast']
if cc.has_argument('-march=native')
  fma_args += '-march=native'
endif
executable('fma_peak', 'fma_peak.c', c_args : fma_args, dependencies : [thread_dep])
# the memory ceilings the fast path's roofline uses: streaming bandwidth, random gathers
executable('mem_peak', 'mem_peak.c', c_args : fma_args, dependencies : [thread_dep])

openblas_dep = dependency('openblas', required : false)
if openblas_dep.found()
  executable('sgemm_blas', 'sgemm_blas.c', dependencies : [openblas_dep])
endif
