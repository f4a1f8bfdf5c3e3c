/* The vector layer, four lanes of AVX2 with FMA. Compiled for that target only inside fk_avx2.c,
 * and called only when the CPU reports both features. */
#include <immintrin.h>

#define FK_W 4
typedef __m256d vd;
typedef __m256d vm;

static inline vd vset1(double a) { return _mm256_set1_pd(a); }
static inline vd vadd(vd a, vd b) { return _mm256_add_pd(a, b); }
static inline vd vsub(vd a, vd b) { return _mm256_sub_pd(a, b); }
static inline vd vmul(vd a, vd b) { return _mm256_mul_pd(a, b); }
static inline vd vfma(vd a, vd b, vd c) { return _mm256_fmadd_pd(a, b, c); }
static inline vd vfnma(vd a, vd b, vd c) { return _mm256_fnmadd_pd(a, b, c); }
static inline vd vxor(vd a, vd b) { return _mm256_xor_pd(a, b); }
static inline vd vsel(vm m, vd a, vd b) { return _mm256_blendv_pd(b, a, m); }
static inline vm vbit0(vd t) {
    __m256i one = _mm256_set1_epi64x(1);
    return _mm256_castsi256_pd(_mm256_cmpeq_epi64(_mm256_and_si256(_mm256_castpd_si256(t), one), one));
}
static inline vd vbit1sign(vd t) {
    return _mm256_castsi256_pd(
        _mm256_slli_epi64(_mm256_and_si256(_mm256_castpd_si256(t), _mm256_set1_epi64x(2)), 62));
}
static inline vm vge(vd a, vd b) { return _mm256_cmp_pd(a, b, _CMP_GE_OQ); }
static inline vm vle(vd a, vd b) { return _mm256_cmp_pd(a, b, _CMP_LE_OQ); }
static inline vm vgt_abs(vd a, vd b) {
    return _mm256_cmp_pd(_mm256_andnot_pd(_mm256_set1_pd(-0.0), a), b, _CMP_GT_OQ);
}
static inline vm mand(vm a, vm b) { return _mm256_and_pd(a, b); }
static inline unsigned mbits(vm m) { return (unsigned)_mm256_movemask_pd(m); }
static inline vd vgather5(const double *p) {
    __m128d lo = _mm_loadh_pd(_mm_load_sd(p), p + 5);
    __m128d hi = _mm_loadh_pd(_mm_load_sd(p + 10), p + 15);
    return _mm256_insertf128_pd(_mm256_castpd128_pd256(lo), hi, 1);
}
static inline void vstore(double *p, vd a) { _mm256_storeu_pd(p, a); }
/* a 4x4 transpose: lane i of (a, b, c, d) becomes the row at out + 16 i */
static inline void vstore_row(double *out, vd a, vd b, vd c, vd d) {
    __m256d t0 = _mm256_unpacklo_pd(a, b), t1 = _mm256_unpackhi_pd(a, b);
    __m256d t2 = _mm256_unpacklo_pd(c, d), t3 = _mm256_unpackhi_pd(c, d);
    _mm256_storeu_pd(out, _mm256_permute2f128_pd(t0, t2, 0x20));
    _mm256_storeu_pd(out + 16, _mm256_permute2f128_pd(t1, t3, 0x20));
    _mm256_storeu_pd(out + 32, _mm256_permute2f128_pd(t0, t2, 0x31));
    _mm256_storeu_pd(out + 48, _mm256_permute2f128_pd(t1, t3, 0x31));
}
