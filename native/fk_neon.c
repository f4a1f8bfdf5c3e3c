/* The kernels on aarch64 NEON (two float64 lanes): Raspberry Pi 3/4/5 on a 64-bit OS. */
#include "fk_impl.h"
#ifdef FK_HAVE_NEON64
#define FK_ISA neon
#include "simd_neon.h"
#include "fk_kernel.h"
#endif
