/* Measured floating-point peak of this CPU: independent FMA chains on its widest vectors (512-bit with
 * AVX-512, else 256-bit: a 512-bit vector cannot sit in one AVX2 register), all OpenMP threads.
 *
 * Each thread runs NACC independent accumulators acc = acc * a + b (one FMA, 2 FLOPs per lane),
 * enough to cover the FMA latency on two ports; best of 3 alternating rounds of best-of-5 timings.
 * Printed: f32=<FLOP/s> f64=<FLOP/s> threads=<n>.
 * Built by benchmarks/c_ref.py with gcc -O3 -march=native -fopenmp (FMA contraction is gcc's default).
 */
#include <omp.h>
#include <stdio.h>
#include <stdlib.h>

#define NACC 16
#if defined(__AVX512F__)
#define VBYTES 64
#else
#define VBYTES 32
#endif
typedef float vf __attribute__((vector_size(VBYTES)));
typedef double vd __attribute__((vector_size(VBYTES)));

#define KERNEL(NAME, V, T, LANES)                                                  \
    static double NAME(long iters)                                               \
    {                                                                            \
        double sink = 0;                                                         \
        _Pragma("omp parallel reduction(+:sink)")                                \
        {                                                                        \
            V acc[NACC];                                                         \
            V a, b;                                                              \
            for (int l = 0; l < LANES; l++) { a[l] = (T)0.999999; b[l] = (T)1e-7; } \
            for (int j = 0; j < NACC; j++)                                       \
                for (int l = 0; l < LANES; l++) acc[j][l] = (T)(j + l);          \
            for (long it = 0; it < iters; it++) {                                \
                for (int j = 0; j < NACC; j++) acc[j] = acc[j] * a + b;          \
                __asm__ volatile("" : "+v"(a));                                  \
            }                                                                    \
            for (int j = 0; j < NACC; j++)                                       \
                for (int l = 0; l < LANES; l++) sink += acc[j][l];               \
        }                                                                        \
        return sink;                                                             \
    }

KERNEL(run_f32, vf, float, VBYTES / 4)
KERNEL(run_f64, vd, double, VBYTES / 8)

static double rate(double (*fn)(long), int lanes, double seconds, int threads, double *sink)
{
    long iters = 1 << 16;
    double t, best = 0;
    for (;;) { /* size one timing to `seconds` */
        t = omp_get_wtime();
        *sink += fn(iters);
        t = omp_get_wtime() - t;
        if (t > seconds / 4) break;
        iters *= 2;
    }
    for (int rep = 0; rep < 5; rep++) {
        t = omp_get_wtime();
        *sink += fn(iters);
        t = omp_get_wtime() - t;
        double r = 2.0 * lanes * NACC * (double)iters * threads / t;
        if (r > best) best = r;
    }
    return best;
}

int main(int argc, char **argv)
{
    double seconds = argc > 1 ? atof(argv[1]) : 0.3, sink = 0;
    int threads = omp_get_max_threads();
    double f32 = 0, f64 = 0;
    for (int round = 0; round < 3; round++) { /* alternate: a burst of foreign load hits both alike */
        double a = rate(run_f32, VBYTES / 4, seconds, threads, &sink), b = rate(run_f64, VBYTES / 8, seconds, threads, &sink);
        f32 = a > f32 ? a : f32;
        f64 = b > f64 ? b : f64;
    }
    printf("f32=%.6g f64=%.6g threads=%d\n", f32, f64, threads);
    if (sink == 12345.678) puts("");
    return 0;
}
