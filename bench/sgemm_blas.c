/* OpenBLAS sgemm on the MLP's shapes (bench only): C[m][n] = A[m][k] B[k][n].
 * usage: sgemm_blas M N K [reps] -> prints GFLOP/s and the kernel that ran */
#include <cblas.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

char *openblas_get_corename(void);

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

int main(int argc, char **argv)
{
    int m = argc > 1 ? atoi(argv[1]) : 65536, n = argc > 2 ? atoi(argv[2]) : 256,
        k = argc > 3 ? atoi(argv[3]) : 256, reps = argc > 4 ? atoi(argv[4]) : 5;
    float *a = malloc(sizeof(float) * m * k), *b = malloc(sizeof(float) * k * n), *c = malloc(sizeof(float) * m * n);
    for (long i = 0; i < (long)m * k; i++)
        a[i] = (float)(i % 13) * 0.01f;
    for (long i = 0; i < (long)k * n; i++)
        b[i] = (float)(i % 7) * 0.01f;
    cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, m, n, k, 1.0f, a, k, b, n, 0.0f, c, n);
    double best = 1e30;
    for (int r = 0; r < reps; r++) {
        double t0 = now();
        cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, m, n, k, 1.0f, a, k, b, n, 0.0f, c, n);
        double dt = now() - t0;
        if (dt < best)
            best = dt;
    }
    printf("%.2f %s\n", 2.0 * m * n * k / best * 1e-9, openblas_get_corename());
    free(a);
    free(b);
    free(c);
    return 0;
}
