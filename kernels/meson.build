# Embed every kernels/*.cl into the binary as a const char[] (embed.py);
# NERFCL_KERNEL_DIR=kernels loads them from disk instead while developing.
kernel_files = files('common.cl', 'encode.cl', 'linear.cl', 'rays.cl', 'composite.cl',
                     'resample.cl', 'optim.cl', 'hash.cl', 'occ.cl', 'contract.cl')
python = find_program('python3')
kernels_c = custom_target('kernels_embedded',
  input : ['embed.py'] + kernel_files,
  output : 'kernels_embedded.c',
  command : [python, '@INPUT0@', '@OUTPUT@', kernel_files])
