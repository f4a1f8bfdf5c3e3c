/* The vector layer, eight lanes of AVX-512F (FMA included). Compiled for that target only inside
 * fk_avx512.c, and called only when the CPU reports avx512f. Only AVX-512F instructions are used. */
#include <immintrin.h>

#define FK_W 8
typedef __m512d vd;
typedef __mmask8 vm;

static inline __m512i ibits_(vd a) { return _mm512_castpd_si512(a); }
static inline vd vset1(double a) { return _mm512_set1_pd(a); }
static inline vd vadd(vd a, vd b) { return _mm512_add_pd(a, b); }
static inline vd vsub(vd a, vd b) { return _mm512_sub_pd(a, b); }
static inline vd vmul(vd a, vd b) { return _mm512_mul_pd(a, b); }
static inline vd vfma(vd a, vd b, vd c) { return _mm512_fmadd_pd(a, b, c); }
static inline vd vfnma(vd a, vd b, vd c) { return _mm512_fnmadd_pd(a, b, c); }
static inline vd vxor(vd a, vd b) { return _mm512_castsi512_pd(_mm512_xor_si512(ibits_(a), ibits_(b))); }
static inline vd vsel(vm m, vd a, vd b) { return _mm512_mask_blend_pd(m, b, a); }
static inline vm vbit0(vd t) { return _mm512_test_epi64_mask(ibits_(t), _mm512_set1_epi64(1)); }
static inline vd vbit1sign(vd t) {
    return _mm512_castsi512_pd(_mm512_slli_epi64(_mm512_and_si512(ibits_(t), _mm512_set1_epi64(2)), 62));
}
static inline vm vge(vd a, vd b) { return _mm512_cmp_pd_mask(a, b, _CMP_GE_OQ); }
static inline vm vle(vd a, vd b) { return _mm512_cmp_pd_mask(a, b, _CMP_LE_OQ); }
static inline vm vgt_abs(vd a, vd b) { return _mm512_cmp_pd_mask(_mm512_abs_pd(a), b, _CMP_GT_OQ); }
static inline vm mand(vm a, vm b) { return (vm)(a & b); }
static inline unsigned mbits(vm m) { return (unsigned)m; }
static inline vd vgather5(const double *p) {
    return _mm512_i64gather_pd(_mm512_setr_epi64(0, 5, 10, 15, 20, 25, 30, 35), p, 8);
}
static inline void vstore(double *p, vd a) { _mm512_storeu_pd(p, a); }
/* lane i of (a, b, c, d) -> out[16 i .. 16 i + 3]: pairs within 128-bit lanes, then whole rows */
static inline void vstore_row(double *out, vd a, vd b, vd c, vd d) {
    vd ab0 = _mm512_unpacklo_pd(a, b), ab1 = _mm512_unpackhi_pd(a, b); /* [a0 b0][a2 b2].. / [a1 b1].. */
    vd cd0 = _mm512_unpacklo_pd(c, d), cd1 = _mm512_unpackhi_pd(c, d);
    const __m512i first = _mm512_setr_epi64(0, 1, 8, 9, 2, 3, 10, 11);
    const __m512i second = _mm512_setr_epi64(4, 5, 12, 13, 6, 7, 14, 15);
    vd r02 = _mm512_permutex2var_pd(ab0, first, cd0), r46 = _mm512_permutex2var_pd(ab0, second, cd0);
    vd r13 = _mm512_permutex2var_pd(ab1, first, cd1), r57 = _mm512_permutex2var_pd(ab1, second, cd1);
    _mm256_storeu_pd(out, _mm512_castpd512_pd256(r02));
    _mm256_storeu_pd(out + 32, _mm512_extractf64x4_pd(r02, 1));
    _mm256_storeu_pd(out + 16, _mm512_castpd512_pd256(r13));
    _mm256_storeu_pd(out + 48, _mm512_extractf64x4_pd(r13, 1));
    _mm256_storeu_pd(out + 64, _mm512_castpd512_pd256(r46));
    _mm256_storeu_pd(out + 96, _mm512_extractf64x4_pd(r46, 1));
    _mm256_storeu_pd(out + 80, _mm512_castpd512_pd256(r57));
    _mm256_storeu_pd(out + 112, _mm512_extractf64x4_pd(r57, 1));
}
