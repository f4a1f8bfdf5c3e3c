/* Timing inside C, so that benchmarks/fk.py can set the kernels side by side without a compiler. */
#define _POSIX_C_SOURCE 199309L
#include <stdlib.h>
#include <time.h>

#include "fk_impl.h"

static double now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static int by_value(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static void run(int kernel, const fk_model *m, const double *q, size_t n, double *out) {
    switch (kernel) {
    case 0:
        for (size_t i = 0; i < n; i++) fk_chain_iterative(m, q + 5 * i, out + 16 * i);
        break;
    case 1:
        for (size_t i = 0; i < n; i++) {
            const double *p = q + 5 * i;
            fk_pose(m, p[0], p[1], p[2], p[3], p[4], out + 16 * i);
        }
        break;
    case 2:
        fk_batch(m, q, n, out);
        break;
    default:
        fk_validate(m, q, n, out, (uint8_t *)(out + 3 * n));
        break;
    }
}

double fk_bench_ns(int kernel, const fk_model *m, const double *q, size_t n, double *out, int repeats) {
    if (n == 0 || repeats < 1) return 0.0;
    double *times = malloc((size_t)repeats * sizeof(double));
    if (!times) return -1.0;
    run(kernel, m, q, n, out); /* warm caches and the branch predictor */
    for (int r = 0; r < repeats; r++) {
        double t0 = now_ns();
        run(kernel, m, q, n, out);
        times[r] = (now_ns() - t0) / (double)n;
    }
    qsort(times, (size_t)repeats, sizeof(double), by_value);
    double median = times[repeats / 2];
    free(times);
    return median;
}
