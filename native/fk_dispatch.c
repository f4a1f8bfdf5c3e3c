/* The public entry points: each forwards to the best kernel set this CPU runs, chosen once. */
#include <string.h>

#include "fk_impl.h"

static const fk_kernels *const candidates[] = {
#ifdef FK_HAVE_X86
    &fk_kernels_avx512,
    &fk_kernels_avx2,
    &fk_kernels_sse2,
#endif
#ifdef FK_HAVE_NEON64
    &fk_kernels_neon,
#endif
    &fk_kernels_scalar,
};
#define N_CANDIDATES (sizeof candidates / sizeof *candidates)

static int runs_here(const fk_kernels *k) {
#ifdef FK_HAVE_X86
    if (k == &fk_kernels_avx512) {
        __builtin_cpu_init();
        return __builtin_cpu_supports("avx512f");
    }
    if (k == &fk_kernels_avx2) {
        __builtin_cpu_init();
        return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
    }
#endif
    (void)k;
    return 1;
}

static const fk_kernels *active;

static const fk_kernels *kernels(void) {
    if (!active) {
        for (size_t i = 0; i < N_CANDIDATES; i++)
            if (runs_here(candidates[i])) {
                active = candidates[i];
                break;
            }
    }
    return active;
}

void fk_pose(const fk_model *m, double q1, double q2, double q3, double q4, double q5, double *out16) {
    kernels()->pose(m, q1, q2, q3, q4, q5, out16);
}

void fk_pose_into(fk_pose_buffer *b, double q1, double q2, double q3, double q4, double q5) {
    kernels()->pose(b->model, q1, q2, q3, q4, q5, b->pose);
}

void fk_batch(const fk_model *m, const double *q, size_t n, double *out16) {
    kernels()->batch(m, q, n, out16);
}

size_t fk_validate(const fk_model *m, const double *q, size_t n, double *pos3, uint8_t *ok) {
    return kernels()->validate(m, q, n, pos3, ok);
}

const char *fk_isa(void) { return kernels()->name; }

const char *fk_isa_list(void) {
    static char list[64];
    if (!list[0]) {
        char buf[64] = "";
        for (size_t i = 0; i < N_CANDIDATES; i++)
            if (runs_here(candidates[i])) {
                if (buf[0]) strcat(buf, ",");
                strcat(buf, candidates[i]->name);
            }
        memcpy(list, buf, sizeof list);
    }
    return list;
}

int fk_use_isa(const char *name) {
    if (!name) return 0;
    for (size_t i = 0; i < N_CANDIDATES; i++)
        if (strcmp(candidates[i]->name, name) == 0 && runs_here(candidates[i])) {
            active = candidates[i];
            return 1;
        }
    return 0;
}
