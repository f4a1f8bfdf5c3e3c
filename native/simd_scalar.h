/* The vector layer, one lane: plain C doubles. Masks are all-ones/all-zeros 64-bit words. */
#include <stdint.h>
#include <string.h>

#define FK_W 1
typedef double vd;
typedef uint64_t vm;

static inline uint64_t bits_(double x) { uint64_t u; memcpy(&u, &x, 8); return u; }
static inline double from_bits_(uint64_t u) { double x; memcpy(&x, &u, 8); return x; }

static inline vd vset1(double a) { return a; }
static inline vd vadd(vd a, vd b) { return a + b; }
static inline vd vsub(vd a, vd b) { return a - b; }
static inline vd vmul(vd a, vd b) { return a * b; }
static inline vd vfma(vd a, vd b, vd c) { return a * b + c; }  /* a*b + c */
static inline vd vfnma(vd a, vd b, vd c) { return c - a * b; } /* c - a*b */
static inline vd vxor(vd a, vd b) { return from_bits_(bits_(a) ^ bits_(b)); }
static inline vd vsel(vm m, vd a, vd b) { return from_bits_((bits_(a) & m) | (bits_(b) & ~m)); }
static inline vm vbit0(vd t) { return (uint64_t)0 - (bits_(t) & 1u); }
static inline vd vbit1sign(vd t) { return from_bits_((bits_(t) & 2u) << 62); }
static inline vm vge(vd a, vd b) { return a >= b ? ~(uint64_t)0 : 0; }
static inline vm vle(vd a, vd b) { return a <= b ? ~(uint64_t)0 : 0; }
static inline vm vgt_abs(vd a, vd b) { return (a > b || a < -b) ? ~(uint64_t)0 : 0; }
static inline vm mand(vm a, vm b) { return a & b; }
static inline unsigned mbits(vm m) { return (unsigned)(m & 1u); }
static inline vd vgather5(const double *p) { return p[0]; }
static inline void vstore(double *p, vd a) { p[0] = a; }
/* lane i of (a, b, c, d) -> out[16 i .. 16 i + 3] */
static inline void vstore_row(double *out, vd a, vd b, vd c, vd d) {
    out[0] = a; out[1] = b; out[2] = c; out[3] = d;
}
