/* The kernels on plain doubles: the fallback on any CPU, and the double path on 32-bit ARM. */
#define FK_ISA scalar
#include "simd_scalar.h"
#include "fk_kernel.h"
