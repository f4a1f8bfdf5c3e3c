/* The vector layer, two float64 lanes of aarch64 NEON (Raspberry Pi 3/4/5 on a 64-bit OS). */
#include <arm_neon.h>

#define FK_W 2
typedef float64x2_t vd;
typedef uint64x2_t vm;

static inline vd vset1(double a) { return vdupq_n_f64(a); }
static inline vd vadd(vd a, vd b) { return vaddq_f64(a, b); }
static inline vd vsub(vd a, vd b) { return vsubq_f64(a, b); }
static inline vd vmul(vd a, vd b) { return vmulq_f64(a, b); }
static inline vd vfma(vd a, vd b, vd c) { return vfmaq_f64(c, a, b); }
static inline vd vfnma(vd a, vd b, vd c) { return vfmsq_f64(c, a, b); }
static inline vd vxor(vd a, vd b) {
    return vreinterpretq_f64_u64(veorq_u64(vreinterpretq_u64_f64(a), vreinterpretq_u64_f64(b)));
}
static inline vd vsel(vm m, vd a, vd b) { return vbslq_f64(m, a, b); }
static inline vm vbit0(vd t) { return vtstq_u64(vreinterpretq_u64_f64(t), vdupq_n_u64(1)); }
static inline vd vbit1sign(vd t) {
    return vreinterpretq_f64_u64(vshlq_n_u64(vandq_u64(vreinterpretq_u64_f64(t), vdupq_n_u64(2)), 62));
}
static inline vm vge(vd a, vd b) { return vcgeq_f64(a, b); }
static inline vm vle(vd a, vd b) { return vcleq_f64(a, b); }
static inline vm vgt_abs(vd a, vd b) { return vcagtq_f64(a, b); }
static inline vm mand(vm a, vm b) { return vandq_u64(a, b); }
static inline unsigned mbits(vm m) {
    return (unsigned)((vgetq_lane_u64(m, 0) & 1u) | (vgetq_lane_u64(m, 1) & 2u));
}
static inline vd vgather5(const double *p) { return vcombine_f64(vld1_f64(p), vld1_f64(p + 5)); }
static inline void vstore(double *p, vd a) { vst1q_f64(p, a); }
static inline void vstore_row(double *out, vd a, vd b, vd c, vd d) {
    vst1q_f64(out, vzip1q_f64(a, b));
    vst1q_f64(out + 2, vzip1q_f64(c, d));
    vst1q_f64(out + 16, vzip2q_f64(a, b));
    vst1q_f64(out + 18, vzip2q_f64(c, d));
}
