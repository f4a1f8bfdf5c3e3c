/* The vector layer, two lanes of SSE2 (every x86_64). No FMA: a*b + c is two roundings. */
#include <emmintrin.h>

#define FK_W 2
typedef __m128d vd;
typedef __m128d vm;

static inline vd vset1(double a) { return _mm_set1_pd(a); }
static inline vd vadd(vd a, vd b) { return _mm_add_pd(a, b); }
static inline vd vsub(vd a, vd b) { return _mm_sub_pd(a, b); }
static inline vd vmul(vd a, vd b) { return _mm_mul_pd(a, b); }
static inline vd vfma(vd a, vd b, vd c) { return _mm_add_pd(_mm_mul_pd(a, b), c); }
static inline vd vfnma(vd a, vd b, vd c) { return _mm_sub_pd(c, _mm_mul_pd(a, b)); }
static inline vd vxor(vd a, vd b) { return _mm_xor_pd(a, b); }
static inline vd vsel(vm m, vd a, vd b) { return _mm_or_pd(_mm_and_pd(m, a), _mm_andnot_pd(m, b)); }
static inline vm vbit0(vd t) {
    __m128i one = _mm_set1_epi64x(1);
    /* 32-bit compare: the low word of each lane is right; copy it over the high word */
    __m128i eq = _mm_cmpeq_epi32(_mm_and_si128(_mm_castpd_si128(t), one), one);
    return _mm_castsi128_pd(_mm_shuffle_epi32(eq, _MM_SHUFFLE(2, 2, 0, 0)));
}
static inline vd vbit1sign(vd t) {
    return _mm_castsi128_pd(_mm_slli_epi64(_mm_and_si128(_mm_castpd_si128(t), _mm_set1_epi64x(2)), 62));
}
static inline vm vge(vd a, vd b) { return _mm_cmpge_pd(a, b); }
static inline vm vle(vd a, vd b) { return _mm_cmple_pd(a, b); }
static inline vm vgt_abs(vd a, vd b) {
    return _mm_cmpgt_pd(_mm_andnot_pd(_mm_set1_pd(-0.0), a), b);
}
static inline vm mand(vm a, vm b) { return _mm_and_pd(a, b); }
static inline unsigned mbits(vm m) { return (unsigned)_mm_movemask_pd(m); }
static inline vd vgather5(const double *p) { return _mm_loadh_pd(_mm_load_sd(p), p + 5); }
static inline void vstore(double *p, vd a) { _mm_storeu_pd(p, a); }
static inline void vstore_row(double *out, vd a, vd b, vd c, vd d) {
    _mm_storeu_pd(out, _mm_unpacklo_pd(a, b));
    _mm_storeu_pd(out + 2, _mm_unpacklo_pd(c, d));
    _mm_storeu_pd(out + 16, _mm_unpackhi_pd(a, b));
    _mm_storeu_pd(out + 18, _mm_unpackhi_pd(c, d));
}
