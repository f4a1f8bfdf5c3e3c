/* The kernels on AVX2 + FMA. Only this file is compiled for that target, so the library still loads
 * on older x86_64 CPUs; fk_dispatch.c picks it when the CPU has both features. */
#include "fk_impl.h"
#ifdef FK_HAVE_X86
#if defined(__clang__)
#pragma clang attribute push(__attribute__((target("avx2,fma"))), apply_to = function)
#elif defined(__GNUC__)
#pragma GCC target("avx2,fma")
#endif
#define FK_ISA avx2
#include "simd_avx2.h"
#include "fk_kernel.h"
#if defined(__clang__)
#pragma clang attribute pop
#endif
#endif
