/* Oclgrind 21.10 (Debian 12) false positive, with nothing of nerfcl: a
 * buffer created larger where released ones had been is reported as read
 * uninitialised by a kernel although another kernel wrote every element
 * first; the sums printed are right.  `oclgrind --uninitialized
 * build/tests/oclgrind_repro` prints "Uninitialized value written to global
 * memory" on the third size.  Why test_ops --fresh (a new backend per shape)
 * is what the oclgrind suite runs. */
#define CL_TARGET_OPENCL_VERSION 120
#include <CL/cl.h>
#include <stdio.h>
static const char *src =
"__kernel void fill(__global float *a, int n) { int i = get_global_id(0); if (i < n) a[i] = (float)i; }\n"
"__kernel void sum(__global const float *a, int n, __global float *out) {\n"
"  if (get_global_id(0) != 0) return; float s = 0; for (int i = 0; i < n; i++) { if (a[i] > 1e30f) s += 1; s += a[i]; } out[0] = s; }\n";
int main(void) {
    cl_platform_id p; cl_device_id d; cl_int e;
    clGetPlatformIDs(1, &p, NULL); clGetDeviceIDs(p, CL_DEVICE_TYPE_ALL, 1, &d, NULL);
    cl_context c = clCreateContext(NULL, 1, &d, NULL, NULL, &e);
    cl_command_queue q = clCreateCommandQueue(c, d, 0, &e);
    cl_program pr = clCreateProgramWithSource(c, 1, &src, NULL, &e);
    clBuildProgram(pr, 1, &d, "", NULL, NULL);
    cl_kernel kf = clCreateKernel(pr, "fill", &e), ks = clCreateKernel(pr, "sum", &e);
    cl_mem out = clCreateBuffer(c, CL_MEM_READ_WRITE, 4, NULL, &e);
    int sizes[3] = {24, 40, 744};
    cl_mem prev = NULL;
    for (int t = 0; t < 3; t++) {
        int n = sizes[t];
        cl_mem b = clCreateBuffer(c, CL_MEM_READ_WRITE, 4 * n, NULL, &e);
        if (prev) clReleaseMemObject(prev);
        prev = b;
        size_t g = (size_t)n;
        clSetKernelArg(kf, 0, sizeof b, &b); clSetKernelArg(kf, 1, sizeof n, &n);
        clEnqueueNDRangeKernel(q, kf, 1, NULL, &g, NULL, 0, NULL, NULL);
        size_t one = 1;
        clSetKernelArg(ks, 0, sizeof b, &b); clSetKernelArg(ks, 1, sizeof n, &n); clSetKernelArg(ks, 2, sizeof out, &out);
        clEnqueueNDRangeKernel(q, ks, 1, NULL, &one, NULL, 0, NULL, NULL);
        float r; clEnqueueReadBuffer(q, out, CL_TRUE, 0, 4, &r, 0, NULL, NULL);
        printf("n=%d sum %g (expected %g)\n", n, r, (double)n * (n - 1) / 2);
    }
    return 0;
}
