/* Test harness for the kernels: every instruction set this CPU runs, against the iterative chain
 * (libm sin/cos, the textbook product) and an independent frame-point reference for the validation
 * flags. Built natively and for aarch64/armhf under qemu (see Makefile).
 *
 * usage: test_fk BASE SHOULDER UPPER FORE TOOL TABLE_Z LO1..LO5 HI1..HI5   (mm, degrees)
 * The numbers come from the robot description (native/model_args.py); a second, made-up geometry is
 * checked as well so that no constant can hide in the kernels. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fk.h"

#define DEG 0.017453292519943295
#if defined(__ARM_NEON) || defined(__ARM_NEON__)
#define F32_ISA "(neon)"
#else
#define F32_ISA "(scalar)"
#endif

static int failures;
static uint64_t rng = 0x9E3779B97F4A7C15u;

#define CHECK(cond, ...)                                                   \
    do {                                                                   \
        if (!(cond)) {                                                     \
            if (failures++ < 20) {                                         \
                printf("FAIL %s:%d: ", __FILE__, __LINE__);                \
                printf(__VA_ARGS__);                                       \
                printf("\n");                                              \
            }                                                              \
        }                                                                  \
    } while (0)

static double uniform(double lo, double hi) {
    rng ^= rng << 13; rng ^= rng >> 7; rng ^= rng << 17;
    return lo + (hi - lo) * (double)(rng >> 11) / 9007199254740992.0;
}

static double max_diff(const double *a, const double *b, int n) {
    double d = 0.0;
    for (int i = 0; i < n; i++) {
        double e = fabs(a[i] - b[i]);
        if (!(e <= d)) d = e; /* NaN wins */
    }
    return d;
}

/* Angles that stress the range reduction: quadrant edges, signed zeros, large turns. */
static const double EDGES[] = {0.0, -0.0, 45.0, -45.0, 90.0, -90.0, 135.0, 180.0, -180.0, 270.0,
                               360.0, -360.0, 1e-300, 44.999999999999, 45.000000000001, 89.9999999999,
                               720.0, 1e4, -1e4, 1e4 + 45.0, -1e4 - 90.0, 9999.999, 12345.678, -54321.5};
#define N_EDGES (sizeof EDGES / sizeof *EDGES)

static void make_angles(double *q, size_t n, double range) {
    for (size_t i = 0; i < 5 * n; i++)
        q[i] = i < 5 * N_EDGES ? EDGES[(i * 7 + i / 5) % N_EDGES] : uniform(-range, range);
}

static void check_against_chain(const fk_model *m, const char *isa, double range) {
    enum { N = 2000 };
    static double q[5 * N], out[16 * (N + 1)], ref[16];
    make_angles(q, N, range);
    out[16 * N] = 12345.0; /* canary */
    fk_batch(m, q, N, out);
    CHECK(out[16 * N] == 12345.0, "%s: fk_batch wrote past its output", isa);
    double worst = 0.0, worst_rot = 0.0;
    for (int i = 0; i < N; i++) {
        fk_chain_iterative(m, q + 5 * i, ref);
        double d = max_diff(out + 16 * i, ref, 16);
        if (!(d <= worst)) worst = d;
        double one[16];
        const double *p = q + 5 * i;
        fk_pose(m, p[0], p[1], p[2], p[3], p[4], one);
        double e = max_diff(one, out + 16 * i, 16);
        CHECK(e <= 1e-12, "%s: fk_pose differs from fk_batch by %g at pose %d", isa, e, i);
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 3; c++) {
                double f = fabs(out[16 * i + 4 * r + c] - ref[4 * r + c]);
                if (f > worst_rot) worst_rot = f;
            }
    }
    CHECK(worst <= 1e-9, "%s: fk_batch vs iterative chain: %g mm (|q| <= %g deg)", isa, worst, range);
    CHECK(worst_rot <= 1e-13, "%s: rotation vs iterative chain: %g", isa, worst_rot);
    printf("  %-6s |q|<=%-6g batch/pose vs chain: %.2e mm\n", isa, range, worst);
}

/* Every batch length up to a few blocks: the partial last block must be right and stay in bounds. */
static void check_tails(const fk_model *m, const char *isa) {
    double q[5 * 19], out[16 * 20], pos[3 * 20], ref[16];
    uint8_t ok[20];
    make_angles(q, 19, 200.0);
    for (size_t n = 0; n <= 19; n++) {
        for (int i = 0; i < 16 * 20; i++) out[i] = -7.0;
        for (int i = 0; i < 3 * 20; i++) pos[i] = -7.0;
        memset(ok, 7, sizeof ok);
        fk_batch(m, q, n, out);
        size_t good = fk_validate(m, q, n, pos, ok);
        size_t counted = 0;
        for (size_t i = 0; i < n; i++) {
            fk_chain_iterative(m, q + 5 * i, ref);
            CHECK(max_diff(out + 16 * i, ref, 16) <= 1e-9, "%s: n=%zu pose %zu", isa, n, i);
            CHECK(fabs(pos[3 * i] - ref[3]) + fabs(pos[3 * i + 1] - ref[7]) + fabs(pos[3 * i + 2] - ref[11]) <= 1e-9,
                  "%s: validate position n=%zu pose %zu", isa, n, i);
            CHECK(ok[i] <= 1, "%s: flag not 0/1", isa);
            counted += ok[i];
        }
        CHECK(good == counted, "%s: validate returned %zu, flags say %zu", isa, good, counted);
        CHECK(out[16 * n] == -7.0 && pos[3 * n] == -7.0 && ok[n] == 7, "%s: n=%zu wrote past the end", isa, n);
        CHECK(fk_validate(m, q, n, pos, NULL) == good, "%s: validate without flags", isa);
    }
}

/* A large output, 64-byte aligned and not: the same poses whatever the alignment. */
static void check_large_output(const fk_model *m, const char *isa) {
    const size_t n = 70001;
    double *q = malloc(n * 5 * sizeof(double));
    double *aligned = aligned_alloc(64, (n * 16 + 8) * sizeof(double));
    double *shifted = malloc((n * 16 + 1) * sizeof(double));
    double ref[16];
    make_angles(q, n, 720.0);
    fk_batch(m, q, n, aligned);
    fk_batch(m, q, n, shifted + 1); /* 8-byte aligned only */
    CHECK(memcmp(aligned, shifted + 1, n * 16 * sizeof(double)) == 0, "%s: poses depend on output alignment", isa);
    for (size_t i = 0; i < n; i += 997) {
        fk_chain_iterative(m, q + 5 * i, ref);
        CHECK(max_diff(aligned + 16 * i, ref, 16) <= 1e-9, "%s: large output pose %zu", isa, i);
    }
    free(q); free(aligned); free(shifted);
}

/* Large angles with exact sums (multiples of 2^-6 plus whole turns): must equal the small ones. */
static void check_large(const fk_model *m, const char *isa) {
    double small[5], big[5], a[16], b[16], worst = 0.0;
    for (int t = 0; t < 500; t++) {
        for (int j = 0; j < 5; j++) {
            small[j] = floor(uniform(-180.0, 180.0) * 64.0) / 64.0;
            double turns = floor(uniform(-1e9, 1e9));
            big[j] = small[j] + 360.0 * (t % 3 == 0 ? floor(turns / 1e5) : turns);
        }
        fk_chain_iterative(m, small, a);
        fk_batch(m, big, 1, b);
        double d = max_diff(a, b, 16);
        if (!(d <= worst)) worst = d;
    }
    CHECK(worst <= 1e-9, "%s: whole turns up to 3.6e11 deg change the pose by %g mm", isa, worst);
    double huge[5] = {1e16, 0, 0, 0, 0}, nan5[5] = {0, NAN, 0, 0, 0}, pos[3];
    uint8_t ok = 1;
    fk_batch(m, huge, 1, a);
    CHECK(isnan(a[0]) && isnan(a[3]), "%s: |q| beyond 1e15 deg must give NaN", isa);
    fk_batch(m, nan5, 1, a);
    CHECK(isnan(a[3]) && isnan(a[11]), "%s: NaN in, NaN out", isa);
    CHECK(fk_validate(m, nan5, 1, pos, &ok) == 0 && ok == 0, "%s: NaN pose must not be ok", isa);
    printf("  %-6s whole turns to 3.6e11 deg: %.2e mm\n", isa, worst);
}

/* The flag from an independent computation: limits, then frame points from the chain's partial products. */
static int reference_ok(const fk_model *m, const double *q, double *margin) {
    int ok = 1;
    double near = INFINITY;
    for (int j = 0; j < 5; j++) {
        double lo = q[j] - (m->lower_deg[j] - m->limit_tol_deg), hi = (m->upper_deg[j] + m->limit_tol_deg) - q[j];
        if (!(lo >= 0 && hi >= 0)) ok = 0;
        near = fmin(near, fmin(fabs(lo), fabs(hi)));
    }
    /* z of J2..J5: shoulder height, then each link along its accumulated pitch */
    double z = m->base_mm + m->shoulder_mm, a = 0.0;
    double lengths[3] = {m->upper_arm_mm, m->forearm_mm, 0.0};
    double points[4];
    points[0] = z;
    for (int k = 0; k < 2; k++) {
        a += q[1 + k] * DEG;
        z += lengths[k] * cos(a);
        points[k + 1] = z;
    }
    a += q[3] * DEG;
    points[3] = z - m->tool_mm * sin(a);
    for (int k = 0; k < 4; k++) {
        double d = points[k] - (m->table_z_mm - m->table_tol_mm);
        if (!(d >= 0)) ok = 0;
        near = fmin(near, fabs(d));
    }
    *margin = near;
    return ok;
}

static void check_validate(const fk_model *m, const char *isa) {
    enum { N = 3000 };
    static double q[5 * N], pos[3 * N], out[16];
    static uint8_t ok[N];
    for (int i = 0; i < N; i++)
        for (int j = 0; j < 5; j++) q[5 * i + j] = uniform(m->lower_deg[j] - 15.0, m->upper_deg[j] + 15.0);
    q[0] = m->lower_deg[0]; q[1] = m->upper_deg[1]; /* a pose on the limits is ok */
    size_t good = fk_validate(m, q, N, pos, ok);
    int agree = 1, counted_ok = 0, counted_bad = 0;
    for (int i = 0; i < N; i++) {
        double margin;
        int want = reference_ok(m, q + 5 * i, &margin);
        if (margin > 1e-7 && ok[i] != want) {
            if (agree) printf("  pose %d: flag %d, reference %d\n", i, ok[i], want);
            agree = 0;
        }
        counted_ok += ok[i];
        counted_bad += !ok[i];
        fk_chain_iterative(m, q + 5 * i, out);
        CHECK(fabs(pos[3 * i] - out[3]) <= 1e-9 && fabs(pos[3 * i + 1] - out[7]) <= 1e-9 &&
              fabs(pos[3 * i + 2] - out[11]) <= 1e-9, "%s: validate position %d", isa, i);
    }
    CHECK(agree, "%s: validation flags differ from the reference", isa);
    CHECK(good == (size_t)counted_ok, "%s: count", isa);
    CHECK(counted_ok > N / 20 && counted_bad > N / 20, "%s: both outcomes must occur (%d ok, %d not)", isa,
          counted_ok, counted_bad);
    CHECK(ok[0] == 1 || reference_ok(m, q, &(double){0}) == 0, "%s: a pose on the limits", isa);
    double outside[5] = {m->upper_deg[0] + 2e-9, 0, 0, 0, 0}, p3[3];
    uint8_t flag = 1;
    fk_validate(m, outside, 1, p3, &flag);
    CHECK(flag == 0, "%s: 2e-9 deg beyond a limit must be refused", isa);
}

static void check_f32(const fk_model *m) {
    enum { N = 1001 };
    static float q[5 * N], out[16 * N];
    double worst_pos = 0.0, worst_rot = 0.0, ref[16], qd[5];
    for (int i = 0; i < 5 * N; i++) q[i] = (float)uniform(-1e4, 1e4);
    fk_batch_f32(m, q, N, out);
    for (int i = 0; i < N; i++) {
        for (int j = 0; j < 5; j++) qd[j] = (double)q[5 * i + j];
        fk_chain_iterative(m, qd, ref);
        for (int k = 0; k < 16; k++) {
            double d = fabs((double)out[16 * i + k] - ref[k]);
            if (k == 3 || k == 7 || k == 11) worst_pos = fmax(worst_pos, d);
            else worst_rot = fmax(worst_rot, d);
        }
    }
    CHECK(worst_pos <= 1e-3 && worst_rot <= 3e-6, "f32: %g mm, %g rotation", worst_pos, worst_rot);
    printf("  f32 %s |q|<=1e4 vs chain: %.2e mm, %.2e rotation\n", F32_ISA, worst_pos, worst_rot);
}

static void check_model(const fk_model *m) {
    char list[64];
    snprintf(list, sizeof list, "%s", fk_isa_list());
    for (char *isa = strtok(list, ","); isa; isa = strtok(NULL, ",")) {
        CHECK(fk_use_isa(isa) && strcmp(fk_isa(), isa) == 0, "cannot select %s", isa);
        check_against_chain(m, isa, 720.0);
        check_against_chain(m, isa, 1e4);
        check_tails(m, isa);
        check_large_output(m, isa);
        check_large(m, isa);
        check_validate(m, isa);
    }
    CHECK(!fk_use_isa("no-such-isa"), "unknown instruction set accepted");
    check_f32(m);
}

int main(int argc, char **argv) {
    if (argc != 17) {
        fprintf(stderr, "usage: %s BASE SHOULDER UPPER FORE TOOL TABLE_Z LO1..LO5 HI1..HI5\n", argv[0]);
        return 2;
    }
    double v[16];
    for (int i = 0; i < 16; i++) v[i] = strtod(argv[i + 1], NULL);
    fk_model m = {v[0], v[1], v[2], v[3], v[4], v[5], 1e-9, {0}, {0}, 1e-9};
    memcpy(m.lower_deg, v + 6, sizeof m.lower_deg);
    memcpy(m.upper_deg, v + 11, sizeof m.upper_deg);
    printf("kernels available: %s\nrobot description geometry\n", fk_isa_list());
    check_model(&m);
    fk_model other = {50.0, 41.0, 120.0, 95.5, 33.25, 80.0, 1e-9, {-170, -100, -135, -120, -180},
                      {170, 100, 135, 120, 180}, 1e-9};
    printf("made-up geometry\n");
    check_model(&other);
    if (failures) {
        printf("%d check(s) failed\n", failures);
        return 1;
    }
    printf("all native kernel checks passed\n");
    return 0;
}
