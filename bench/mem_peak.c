/* The machine's memory ceilings, measured as fma_peak measures its FP32
 * one (one thread per core, -O3 -march=native):
 *   stream: bytes a second read and written by a[i] = b[i] * s + c[i] over
 *           arrays far larger than the caches (3 x 64 MB);
 *   gather: random 4-byte reads a second from a table of T bytes (8 MB:
 *           the fast preset's 16 hash levels x 2^16 slots x 2 floats; and
 *           256 MB, out of cache), indices from a xorshift generator, 8
 *           independent reads in flight per thread.
 * usage: mem_peak [seconds] -> three lines "stream GB/s X", "gather8MB
 * Gread/s X", "gather256MB Gread/s X" */
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

typedef struct {
    float *a, *b, *c;
    size_t n;
    const float *table;
    uint32_t mask; /* table floats - 1 (a power of two) */
    double secs, work; /* out: bytes moved or reads done */
    float sink;
    uint32_t seed;
} job;

static void *stream(void *arg)
{
    job *j = arg;
    double t0 = now(), moved = 0;
    while (now() - t0 < j->secs) {
        for (size_t i = 0; i < j->n; i++)
            j->a[i] = j->b[i] * 1.0001f + j->c[i];
        moved += 12.0 * (double)j->n;
    }
    j->work = moved;
    j->sink = j->a[j->n / 2];
    return NULL;
}

static void *gather(void *arg)
{
    job *j = arg;
    uint32_t x[8];
    for (int k = 0; k < 8; k++)
        x[k] = j->seed * 2654435761u + (uint32_t)k * 40503u + 1u;
    float acc = 0;
    double t0 = now(), reads = 0;
    while (now() - t0 < j->secs) {
        for (int r = 0; r < 65536; r++)
            for (int k = 0; k < 8; k++) {
                x[k] ^= x[k] << 13, x[k] ^= x[k] >> 17, x[k] ^= x[k] << 5;
                acc += j->table[x[k] & j->mask];
            }
        reads += 65536.0 * 8;
    }
    j->work = reads;
    j->sink = acc;
    return NULL;
}

static double run(void *(*fn)(void *), job *proto, int nt)
{
    pthread_t th[64];
    job jobs[64];
    double t0 = now(), total = 0;
    for (int i = 0; i < nt; i++) {
        jobs[i] = *proto;
        jobs[i].seed = (uint32_t)i + 1;
        if (fn == stream) { /* each thread its own slice */
            size_t per = proto->n / (size_t)nt;
            jobs[i].a = proto->a + per * i, jobs[i].b = proto->b + per * i, jobs[i].c = proto->c + per * i;
            jobs[i].n = per;
        }
        pthread_create(&th[i], NULL, fn, &jobs[i]);
    }
    float sink = 0;
    for (int i = 0; i < nt; i++) {
        pthread_join(th[i], NULL);
        total += jobs[i].work;
        sink += jobs[i].sink;
    }
    double el = now() - t0;
    if (sink == 12345.678f)
        fprintf(stderr, "(sink)\n");
    return total / el;
}

int main(int argc, char **argv)
{
    double secs = argc > 1 ? atof(argv[1]) : 1.0;
    int nt = (int)sysconf(_SC_NPROCESSORS_ONLN);
    nt = nt < 1 ? 1 : nt > 64 ? 64 : nt;
    size_t n = (size_t)16 << 20; /* 64 MB a float array */
    float *a = malloc(4 * n), *b = malloc(4 * n), *c = malloc(4 * n);
    size_t big = (size_t)64 << 20; /* 256 MB of floats */
    float *t = malloc(4 * big);
    if (!a || !b || !c || !t) {
        fprintf(stderr, "mem_peak: out of memory\n");
        return 1;
    }
    for (size_t i = 0; i < n; i++)
        a[i] = 0, b[i] = (float)(i & 1023), c[i] = 1;
    for (size_t i = 0; i < big; i++)
        t[i] = (float)(i & 255);
    job j;
    memset(&j, 0, sizeof j);
    j.a = a, j.b = b, j.c = c, j.n = n, j.secs = secs, j.table = t;
    printf("stream GB/s %.2f\n", run(stream, &j, nt) / 1e9);
    j.mask = (uint32_t)((8u << 20) / 4 - 1);
    printf("gather8MB Gread/s %.3f\n", run(gather, &j, nt) / 1e9);
    j.mask = (uint32_t)(big - 1);
    printf("gather256MB Gread/s %.3f\n", run(gather, &j, nt) / 1e9);
    free(a), free(b), free(c), free(t);
    return 0;
}
