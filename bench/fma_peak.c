/* The machine's FP32 arithmetic ceiling: independent FMA chains on wide
 * vectors (GCC vector extensions, -O3 -march=native), one thread per core.
 * usage: fma_peak [seconds] -> prints GFLOP/s */
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include <unistd.h>

typedef float v16 __attribute__((vector_size(64)));
#define CHAINS 16

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

typedef struct {
    long iters;
    float sink;
} job;

static void *run(void *arg)
{
    job *j = arg;
    v16 a, b, c0, c1, c2, c3, c4, c5, c6, c7, c8, c9, c10, c11, c12, c13, c14, c15;
    for (int i = 0; i < 16; i++) {
        a[i] = 0.999999f;
        b[i] = 1e-7f;
    }
    c0 = a * (float)0;
    c1 = a * (float)1;
    c2 = a * (float)2;
    c3 = a * (float)3;
    c4 = a * (float)4;
    c5 = a * (float)5;
    c6 = a * (float)6;
    c7 = a * (float)7;
    c8 = a * (float)8;
    c9 = a * (float)9;
    c10 = a * (float)10;
    c11 = a * (float)11;
    c12 = a * (float)12;
    c13 = a * (float)13;
    c14 = a * (float)14;
    c15 = a * (float)15;
    /* 16 independent chains in registers (one FMA each: contracted) */
    for (long it = 0; it < j->iters; it++) {
        c0 = c0 * a + b;
        c1 = c1 * a + b;
        c2 = c2 * a + b;
        c3 = c3 * a + b;
        c4 = c4 * a + b;
        c5 = c5 * a + b;
        c6 = c6 * a + b;
        c7 = c7 * a + b;
        c8 = c8 * a + b;
        c9 = c9 * a + b;
        c10 = c10 * a + b;
        c11 = c11 * a + b;
        c12 = c12 * a + b;
        c13 = c13 * a + b;
        c14 = c14 * a + b;
        c15 = c15 * a + b;
        __asm__ volatile("" : "+v"(c0), "+v"(c1), "+v"(c2), "+v"(c3));
    }
    v16 t = c0 + c1 + c2 + c3 + c4 + c5 + c6 + c7 + c8 + c9 + c10 + c11 + c12 + c13 + c14 + c15;
    float s = 0;
    for (int i = 0; i < 16; i++)
        s += t[i];
    j->sink = s;
    return NULL;
}

int main(int argc, char **argv)
{
    double secs = argc > 1 ? atof(argv[1]) : 1.0;
    int nt = (int)sysconf(_SC_NPROCESSORS_ONLN);
    if (nt < 1)
        nt = 1;
    /* calibrate on one thread */
    job cal = {1000000, 0};
    double t0 = now();
    run(&cal);
    double per = (now() - t0) / cal.iters;
    long iters = (long)(secs / per);
    pthread_t th[64];
    job jobs[64];
    if (nt > 64)
        nt = 64;
    t0 = now();
    for (int i = 0; i < nt; i++) {
        jobs[i].iters = iters;
        pthread_create(&th[i], NULL, run, &jobs[i]);
    }
    float sink = 0;
    for (int i = 0; i < nt; i++) {
        pthread_join(th[i], NULL);
        sink += jobs[i].sink;
    }
    double dt = now() - t0;
    double flops = 2.0 * 16 * CHAINS * (double)iters * nt;
    printf("%.2f\n", flops / dt * 1e-9);
    fprintf(stderr, "fma_peak: %d threads, %.3f s, checksum %g\n", nt, dt, (double)sink);
    return 0;
}
