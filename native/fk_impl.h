/* What the kernels share inside the library: one table of entry points per instruction set. */
#ifndef FK_IMPL_H
#define FK_IMPL_H

#include "fk.h"

typedef struct fk_kernels {
    const char *name;
    void (*pose)(const fk_model *, double, double, double, double, double, double *);
    void (*batch)(const fk_model *, const double *, size_t, double *);
    size_t (*validate)(const fk_model *, const double *, size_t, double *, uint8_t *);
} fk_kernels;

extern const fk_kernels fk_kernels_scalar;
#if defined(__x86_64__) || (defined(__i386__) && defined(__SSE2__))
#define FK_HAVE_X86 1
extern const fk_kernels fk_kernels_sse2;
extern const fk_kernels fk_kernels_avx2;
extern const fk_kernels fk_kernels_avx512;
#endif
#if defined(__aarch64__)
#define FK_HAVE_NEON64 1
extern const fk_kernels fk_kernels_neon;
#endif

#define FK_DEG 0.017453292519943295 /* pi / 180 */
/* Beyond this the quadrant count no longer fits the rounding trick; such angles give NaN. */
#define FK_MAX_ABS_DEG 1e15

#endif
