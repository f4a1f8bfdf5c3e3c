/* The kernels on AVX-512F: eight poses per vector. Only this file is compiled for that target;
 * fk_dispatch.c picks it when the CPU has avx512f. */
#include "fk_impl.h"
#ifdef FK_HAVE_X86
#if defined(__clang__)
#pragma clang attribute push(__attribute__((target("avx512f,avx2,fma"))), apply_to = function)
#elif defined(__GNUC__)
#pragma GCC target("avx512f,avx2,fma")
#endif
#define FK_ISA avx512
#include "simd_avx512.h"
#include "fk_kernel.h"
#if defined(__clang__)
#pragma clang attribute pop
#endif
#endif
