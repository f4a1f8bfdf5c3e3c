/* The kernels on SSE2, which every x86_64 CPU has. */
#include "fk_impl.h"
#ifdef FK_HAVE_X86
#define FK_ISA sse2
#include "simd_sse2.h"
#include "fk_kernel.h"
#endif
