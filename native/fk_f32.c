/* Single-precision kernel: (n,4,4) floats. On 32-bit ARM (armhf) NEON has no float64 lanes, so this
 * is the SIMD path there (four float32 lanes); elsewhere it runs on plain floats. About 1e-4 mm. */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "fk_impl.h"

#define MAGIC_F 12582912.0f /* 1.5 * 2^23: q/90 + MAGIC_F holds round(q/90) in its low bits */
#define MAX_ABS_DEG_F 1e8f
#define DEG_F 0.0174532925199432958f

static void sincos_deg_f(float q, float *s, float *c) {
    float t = q * (1.0f / 90.0f) + MAGIC_F;
    float k = t - MAGIC_F;
    float x = (q - k * 90.0f) * DEG_F;
    if (!(fabsf(q) <= MAX_ABS_DEG_F)) x = NAN;
    float z = x * x;
    float sx = x + x * z * (-1.6666654611e-1f + z * (8.3321608736e-3f + z * -1.9515295891e-4f));
    float cx = 1.0f - 0.5f * z + z * z * (4.166664568298827e-2f + z * (-1.388731625493765e-3f + z * 2.443315711809948e-5f));
    uint32_t b;
    memcpy(&b, &t, 4);
    float sq = (b & 1u) ? cx : sx, cq = (b & 1u) ? sx : cx;
    *s = (b & 2u) ? -sq : sq;
    *c = ((b + 1u) & 2u) ? -cq : cq;
}

/* q - 360 round(q/360), exact: the joint sums q2+q3+q4 then keep float precision at large angles */
static float turn_f(float q) { return q - 360.0f * ((q * (1.0f / 360.0f) + MAGIC_F) - MAGIC_F); }

static void pose_f(const fk_model *m, const float *q, float *o) {
    float s1, c1, s2, c2, s3, c3, sp, cp, s5, c5;
    float a3 = turn_f(q[1]) + turn_f(q[2]), p = a3 + turn_f(q[3]);
    sincos_deg_f(q[0], &s1, &c1);
    sincos_deg_f(q[1], &s2, &c2);
    sincos_deg_f(a3, &s3, &c3);
    sincos_deg_f(p, &sp, &cp);
    sincos_deg_f(q[4], &s5, &c5);
    float l2 = (float)m->upper_arm_mm, l3 = (float)m->forearm_mm, l5 = (float)m->tool_mm;
    float reach = l2 * s2 + l3 * s3 + l5 * cp;
    float z = (float)(m->base_mm + m->shoulder_mm) + l2 * c2 + l3 * c3 - l5 * sp;
    float r[16] = {c1 * cp, c1 * sp * s5 - s1 * c5, c1 * sp * c5 + s1 * s5, c1 * reach,
                   s1 * cp, s1 * sp * s5 + c1 * c5, s1 * sp * c5 - c1 * s5, s1 * reach,
                   -sp, cp * s5, cp * c5, z, 0.0f, 0.0f, 0.0f, 1.0f};
    memcpy(o, r, sizeof r);
}

#if defined(__ARM_NEON) || defined(__ARM_NEON__)
#include <arm_neon.h>

#if defined(__aarch64__) || defined(__ARM_FEATURE_FMA)
#define FMA4(a, b, c) vfmaq_f32(c, a, b) /* a*b + c */
#else
#define FMA4(a, b, c) vmlaq_f32(c, a, b)
#endif

static inline void sincos4(float32x4_t q, float32x4_t *s, float32x4_t *c) {
    float32x4_t magic = vdupq_n_f32(MAGIC_F);
    float32x4_t t = FMA4(q, vdupq_n_f32(1.0f / 90.0f), magic);
    float32x4_t k = vsubq_f32(t, magic);
    float32x4_t x = vmulq_f32(vmlsq_f32(q, k, vdupq_n_f32(90.0f)), vdupq_n_f32(DEG_F));
    x = vbslq_f32(vcagtq_f32(q, vdupq_n_f32(MAX_ABS_DEG_F)), vdupq_n_f32(NAN), x);
    float32x4_t z = vmulq_f32(x, x);
    float32x4_t ps = FMA4(vdupq_n_f32(-1.9515295891e-4f), z, vdupq_n_f32(8.3321608736e-3f));
    ps = FMA4(ps, z, vdupq_n_f32(-1.6666654611e-1f));
    float32x4_t sx = FMA4(vmulq_f32(x, z), ps, x);
    float32x4_t pc = FMA4(vdupq_n_f32(2.443315711809948e-5f), z, vdupq_n_f32(-1.388731625493765e-3f));
    pc = FMA4(pc, z, vdupq_n_f32(4.166664568298827e-2f));
    float32x4_t cx = FMA4(vmulq_f32(z, z), pc, vmlsq_f32(vdupq_n_f32(1.0f), vdupq_n_f32(0.5f), z));
    uint32x4_t b = vreinterpretq_u32_f32(t);
    uint32x4_t odd = vtstq_u32(b, vdupq_n_u32(1));
    uint32x4_t sign_s = vshlq_n_u32(vandq_u32(b, vdupq_n_u32(2)), 30);
    uint32x4_t sign_c = vshlq_n_u32(vandq_u32(vaddq_u32(b, vdupq_n_u32(1)), vdupq_n_u32(2)), 30);
    *s = vreinterpretq_f32_u32(veorq_u32(vreinterpretq_u32_f32(vbslq_f32(odd, cx, sx)), sign_s));
    *c = vreinterpretq_f32_u32(veorq_u32(vreinterpretq_u32_f32(vbslq_f32(odd, sx, cx)), sign_c));
}

static inline float32x4_t turn4(float32x4_t q) {
    float32x4_t magic = vdupq_n_f32(MAGIC_F);
    float32x4_t k = vsubq_f32(FMA4(q, vdupq_n_f32(1.0f / 360.0f), magic), magic);
    return vmlsq_f32(q, k, vdupq_n_f32(360.0f));
}

/* lane i of (a, b, c, d) -> o[16 i .. 16 i + 3] */
static inline void store_row4(float *o, float32x4_t a, float32x4_t b, float32x4_t c, float32x4_t d) {
    float32x4x2_t ab = vzipq_f32(a, b), cd = vzipq_f32(c, d);
    vst1q_f32(o, vcombine_f32(vget_low_f32(ab.val[0]), vget_low_f32(cd.val[0])));
    vst1q_f32(o + 16, vcombine_f32(vget_high_f32(ab.val[0]), vget_high_f32(cd.val[0])));
    vst1q_f32(o + 32, vcombine_f32(vget_low_f32(ab.val[1]), vget_low_f32(cd.val[1])));
    vst1q_f32(o + 48, vcombine_f32(vget_high_f32(ab.val[1]), vget_high_f32(cd.val[1])));
}

static void block4(const fk_model *m, const float *q, float *o) {
    float lanes[5][4];
    for (int l = 0; l < 4; l++)
        for (int j = 0; j < 5; j++) lanes[j][l] = q[5 * l + j];
    float32x4_t q1 = vld1q_f32(lanes[0]), q2 = vld1q_f32(lanes[1]), q3 = vld1q_f32(lanes[2]);
    float32x4_t q4 = vld1q_f32(lanes[3]), q5 = vld1q_f32(lanes[4]);
    float32x4_t a3 = vaddq_f32(turn4(q2), turn4(q3)), p = vaddq_f32(a3, turn4(q4));
    float32x4_t s1, c1, s2, c2, s3, c3, sp, cp, s5, c5;
    sincos4(q1, &s1, &c1);
    sincos4(q2, &s2, &c2);
    sincos4(a3, &s3, &c3);
    sincos4(p, &sp, &cp);
    sincos4(q5, &s5, &c5);
    float32x4_t l2 = vdupq_n_f32((float)m->upper_arm_mm), l3 = vdupq_n_f32((float)m->forearm_mm);
    float32x4_t l5 = vdupq_n_f32((float)m->tool_mm);
    float32x4_t reach = FMA4(l5, cp, FMA4(l3, s3, vmulq_f32(l2, s2)));
    float32x4_t z = vmlsq_f32(FMA4(l3, c3, FMA4(l2, c2, vdupq_n_f32((float)(m->base_mm + m->shoulder_mm)))), l5, sp);
    float32x4_t c1sp = vmulq_f32(c1, sp), s1sp = vmulq_f32(s1, sp), zero = vdupq_n_f32(0.0f);
    store_row4(o, vmulq_f32(c1, cp), vmlsq_f32(vmulq_f32(c1sp, s5), s1, c5),
               FMA4(s1, s5, vmulq_f32(c1sp, c5)), vmulq_f32(c1, reach));
    store_row4(o + 4, vmulq_f32(s1, cp), FMA4(c1, c5, vmulq_f32(s1sp, s5)),
               vmlsq_f32(vmulq_f32(s1sp, c5), c1, s5), vmulq_f32(s1, reach));
    store_row4(o + 8, vnegq_f32(sp), vmulq_f32(cp, s5), vmulq_f32(cp, c5), z);
    store_row4(o + 12, zero, zero, zero, vdupq_n_f32(1.0f));
}
#endif

void fk_batch_f32(const fk_model *m, const float *q, size_t n, float *out16) {
    size_t i = 0;
#if defined(__ARM_NEON) || defined(__ARM_NEON__)
    for (; i + 4 <= n; i += 4) block4(m, q + 5 * i, out16 + 16 * i);
#endif
    for (; i < n; i++) pose_f(m, q + 5 * i, out16 + 16 * i);
}
