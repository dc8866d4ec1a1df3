bench_ops = executable('bench_ops', 'bench_ops.c', dependencies : nerfcl_dep)
benchmark('ops', bench_ops, args : ['--reps', '3'], timeout : 1800)
