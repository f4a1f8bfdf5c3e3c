/* The closed form of equation (1), written once against the vector layer (vd: FK_W doubles).
 *
 * Include after one simd_*.h with FK_ISA defined; this defines fk_kernels_<FK_ISA>.
 * T = Rz(q1) Ry(q2+q3+q4) Rx(q5) with the tool point in the vertical plane at yaw q1:
 *   reach = L2 sin(q2) + L3 sin(q2+q3) + L5 cos(p),  z = H + L2 cos(q2) + L3 cos(q2+q3) - L5 sin(p)
 * with p = q2+q3+q4 and H = base + shoulder. Poses are processed FK_W at a time, one per lane
 * (structure of arrays in registers); the stores transpose lanes back into row-major 4x4.
 */
#include <string.h>

#include "fk_impl.h"

#define FK_CAT2(a, b) a##b
#define FK_CAT(a, b) FK_CAT2(a, b)
#define FK_FN(name) FK_CAT(FK_CAT(name, _), FK_ISA)

/* sin and cos of an angle in degrees, branch-free. q = 90 k + r exactly (|r| <= 45), then fdlibm's
 * kernel polynomials on x = r pi/180 (|x| <= pi/4, error below one ulp) and a quadrant swap.
 * k comes from the low bits of q/90 + 1.5*2^52, whose mantissa holds the rounded quotient. */
static inline void FK_FN(sincos_deg)(vd q, vd *s, vd *c) {
    const vd magic = vset1(6755399441055744.0);
    vd t = vfma(q, vset1(1.0 / 90.0), magic);
    vd k = vsub(t, magic);
    vd r = vfnma(k, vset1(90.0), q); /* exact: 90 k is an integer below 2^53 and |r| <= 45 */
    vd x = vmul(r, vset1(FK_DEG));
    x = vsel(vgt_abs(q, vset1(FK_MAX_ABS_DEG)), vset1(__builtin_nan("")), x);
    vd z = vmul(x, x);
    vd ps = vfma(vset1(1.58969099521155010221e-10), z, vset1(-2.50507602534068634195e-08));
    ps = vfma(ps, z, vset1(2.75573137070700676789e-06));
    ps = vfma(ps, z, vset1(-1.98412698298579493134e-04));
    ps = vfma(ps, z, vset1(8.33333333332248946124e-03));
    vd sx = vfma(vmul(z, x), vfma(z, ps, vset1(-1.66666666666666324348e-01)), x);
    vd pc = vfma(vset1(-1.13596475577881948265e-11), z, vset1(2.08757232129817482790e-09));
    pc = vfma(pc, z, vset1(-2.75573143513906633035e-07));
    pc = vfma(pc, z, vset1(2.48015872894767294178e-05));
    pc = vfma(pc, z, vset1(-1.38888888888741095749e-03));
    pc = vfma(pc, z, vset1(4.16666666666666019037e-02));
    vd hz = vmul(vset1(0.5), z);
    vd w = vsub(vset1(1.0), hz);
    /* cos x = w + ((1 - w) - hz + z^2 pc): the bracket recovers what rounding 1 - hz lost */
    vd cx = vadd(w, vfma(vmul(z, z), pc, vsub(vsub(vset1(1.0), w), hz)));
    vm odd = vbit0(t);
    *s = vxor(vsel(odd, cx, sx), vbit1sign(t));
    *c = vxor(vsel(odd, sx, cx), vbit1sign(vadd(t, vset1(1.0))));
}

/* reach (in the arm's plane) and height of the tool point from the planar angles' sines/cosines */
static inline void FK_FN(planar)(const fk_model *m, vd s2, vd c2, vd s3, vd c3, vd sp, vd cp,
                                 vd *reach, vd *z) {
    vd l2 = vset1(m->upper_arm_mm), l3 = vset1(m->forearm_mm), l5 = vset1(m->tool_mm);
    *reach = vfma(l5, cp, vfma(l3, s3, vmul(l2, s2)));
    *z = vfnma(l5, sp, vfma(l3, c3, vfma(l2, c2, vset1(m->base_mm + m->shoulder_mm))));
}

/* FK_W poses from q (stride 5) into out (stride 16). Plain stores: streaming ones were measured
 * slower here, even for outputs of 128 MB (a large last-level cache takes them). */
static inline void FK_FN(block)(const fk_model *m, const double *q, double *out) {
    vd q1 = vgather5(q), q2 = vgather5(q + 1), q3 = vgather5(q + 2);
    vd q4 = vgather5(q + 3), q5 = vgather5(q + 4);
    vd a3 = vadd(q2, q3), p = vadd(a3, q4);
    vd s1, c1, s2, c2, s3, c3, sp, cp, s5, c5, reach, z;
    FK_FN(sincos_deg)(q1, &s1, &c1);
    FK_FN(sincos_deg)(q2, &s2, &c2);
    FK_FN(sincos_deg)(a3, &s3, &c3);
    FK_FN(sincos_deg)(p, &sp, &cp);
    FK_FN(sincos_deg)(q5, &s5, &c5);
    FK_FN(planar)(m, s2, c2, s3, c3, sp, cp, &reach, &z);
    vd c1sp = vmul(c1, sp), s1sp = vmul(s1, sp);
    vstore_row(out, vmul(c1, cp), vfnma(s1, c5, vmul(c1sp, s5)), vfma(s1, s5, vmul(c1sp, c5)),
               vmul(c1, reach));
    vstore_row(out + 4, vmul(s1, cp), vfma(c1, c5, vmul(s1sp, s5)), vfnma(c1, s5, vmul(s1sp, c5)),
               vmul(s1, reach));
    vstore_row(out + 8, vxor(sp, vset1(-0.0)), vmul(cp, s5), vmul(cp, c5), z);
    static const double last_row[4] = {0.0, 0.0, 0.0, 1.0}; /* constant: no shuffles */
    for (int l = 0; l < FK_W; l++) memcpy(out + 16 * l + 12, last_row, sizeof last_row);
}

static void FK_FN(batch)(const fk_model *m, const double *q, size_t n, double *out) {
    size_t i = 0;
    for (; i + FK_W <= n; i += FK_W)
        FK_FN(block)(m, q + 5 * i, out + 16 * i);
    if (i < n) { /* the last partial block goes through padded copies */
        double qpad[5 * FK_W] = {0}, opad[16 * FK_W];
        memcpy(qpad, q + 5 * i, (n - i) * 5 * sizeof(double));
        FK_FN(block)(m, qpad, opad);
        memcpy(out + 16 * i, opad, (n - i) * 16 * sizeof(double));
    }
}

/* FK_W poses: tool points and the ok flags as lane bits */
static inline unsigned FK_FN(check_block)(const fk_model *m, const double *q, double *pos) {
    vd qs[5];
    for (int j = 0; j < 5; j++) qs[j] = vgather5(q + j);
    vm ok = mand(vge(qs[0], vset1(m->lower_deg[0] - m->limit_tol_deg)),
                 vle(qs[0], vset1(m->upper_deg[0] + m->limit_tol_deg)));
    for (int j = 1; j < 5; j++) {
        ok = mand(ok, vge(qs[j], vset1(m->lower_deg[j] - m->limit_tol_deg)));
        ok = mand(ok, vle(qs[j], vset1(m->upper_deg[j] + m->limit_tol_deg)));
    }
    vd a3 = vadd(qs[1], qs[2]), p = vadd(a3, qs[3]);
    vd s1, c1, s2, c2, s3, c3, sp, cp;
    FK_FN(sincos_deg)(qs[0], &s1, &c1);
    FK_FN(sincos_deg)(qs[1], &s2, &c2);
    FK_FN(sincos_deg)(a3, &s3, &c3);
    FK_FN(sincos_deg)(p, &sp, &cp);
    vd l2 = vset1(m->upper_arm_mm), l3 = vset1(m->forearm_mm), l5 = vset1(m->tool_mm);
    vd shoulder = vset1(m->base_mm + m->shoulder_mm);
    vd table = vset1(m->table_z_mm - m->table_tol_mm);
    vd elbow = vfma(l2, c2, shoulder);
    vd wrist = vfma(l3, c3, elbow);
    vd tool = vfnma(l5, sp, wrist); /* J5's origin is the tool point */
    vd reach = vfma(l5, cp, vfma(l3, s3, vmul(l2, s2)));
    ok = mand(ok, mand(vge(shoulder, table), vge(elbow, table)));
    ok = mand(ok, mand(vge(wrist, table), vge(tool, table)));
    double x[FK_W], y[FK_W], zz[FK_W];
    vstore(x, vmul(c1, reach));
    vstore(y, vmul(s1, reach));
    vstore(zz, tool);
    for (int l = 0; l < FK_W; l++) {
        pos[3 * l] = x[l];
        pos[3 * l + 1] = y[l];
        pos[3 * l + 2] = zz[l];
    }
    return mbits(ok);
}

static size_t FK_FN(validate)(const fk_model *m, const double *q, size_t n, double *pos, uint8_t *ok) {
    size_t i = 0, good = 0;
    for (; i + FK_W <= n; i += FK_W) {
        unsigned bits = FK_FN(check_block)(m, q + 5 * i, pos + 3 * i);
        if (ok)
            for (int l = 0; l < FK_W; l++) ok[i + l] = (bits >> l) & 1u;
        good += (size_t)__builtin_popcount(bits);
    }
    if (i < n) {
        double qpad[5 * FK_W] = {0}, ppad[3 * FK_W];
        memcpy(qpad, q + 5 * i, (n - i) * 5 * sizeof(double));
        unsigned bits = FK_FN(check_block)(m, qpad, ppad) & ((1u << (n - i)) - 1u);
        memcpy(pos + 3 * i, ppad, (n - i) * 3 * sizeof(double));
        if (ok)
            for (size_t l = 0; l < n - i; l++) ok[i + l] = (bits >> l) & 1u;
        good += (size_t)__builtin_popcount(bits);
    }
    return good;
}

/* One pose: the five angles q1, q2, q2+q3, p, q5 share the vector lanes; the 4x4 is assembled
 * from scalars (writing it lane-wise would cost more in shuffles than it saves). */
static void FK_FN(pose)(const fk_model *m, double q1, double q2, double q3, double q4, double q5,
                        double *out) {
    double a3 = q2 + q3, p = a3 + q4;
    double s[8], c[8];
#if FK_W == 8
    vd va = _mm512_setr_pd(q1, q2, a3, p, q5, q5, q5, q5), vs, vc;
    FK_FN(sincos_deg)(va, &vs, &vc);
    vstore(s, vs); vstore(c, vc);
#elif FK_W == 4
    vd va = _mm256_setr_pd(q1, q2, a3, p), vs, vc;
    FK_FN(sincos_deg)(va, &vs, &vc);
    vstore(s, vs); vstore(c, vc);
    vd vb = vset1(q5);
    FK_FN(sincos_deg)(vb, &vs, &vc);
    vstore(s + 4, vs); vstore(c + 4, vc);
#elif FK_W == 2
    vd angles[3], vs, vc;
#if defined(__aarch64__)
    angles[0] = vcombine_f64(vdup_n_f64(q1), vdup_n_f64(q2));
    angles[1] = vcombine_f64(vdup_n_f64(a3), vdup_n_f64(p));
#else
    angles[0] = _mm_setr_pd(q1, q2);
    angles[1] = _mm_setr_pd(a3, p);
#endif
    angles[2] = vset1(q5);
    for (int k = 0; k < 3; k++) {
        FK_FN(sincos_deg)(angles[k], &vs, &vc);
        vstore(s + 2 * k, vs); vstore(c + 2 * k, vc);
    }
#else
    double angles[5] = {q1, q2, a3, p, q5};
    for (int k = 0; k < 5; k++) FK_FN(sincos_deg)(angles[k], &s[k], &c[k]);
#endif
    double s1 = s[0], c1 = c[0], s2 = s[1], c2 = c[1], s3 = s[2], c3 = c[2];
    double sp = s[3], cp = c[3], s5 = s[4], c5 = c[4];
    double l2 = m->upper_arm_mm, l3 = m->forearm_mm, l5 = m->tool_mm;
    double reach = l2 * s2 + l3 * s3 + l5 * cp;
    double c1sp = c1 * sp, s1sp = s1 * sp;
    out[0] = c1 * cp; out[1] = c1sp * s5 - s1 * c5; out[2] = c1sp * c5 + s1 * s5; out[3] = c1 * reach;
    out[4] = s1 * cp; out[5] = s1sp * s5 + c1 * c5; out[6] = s1sp * c5 - c1 * s5; out[7] = s1 * reach;
    out[8] = -sp; out[9] = cp * s5; out[10] = cp * c5;
    out[11] = m->base_mm + m->shoulder_mm + l2 * c2 + l3 * c3 - l5 * sp;
    out[12] = 0.0; out[13] = 0.0; out[14] = 0.0; out[15] = 1.0;
}

#define FK_STR2(a) #a
#define FK_STR(a) FK_STR2(a)
const fk_kernels FK_CAT(fk_kernels_, FK_ISA) = {
    FK_STR(FK_ISA), FK_FN(pose), FK_FN(batch), FK_FN(validate),
};
