/* Forward kinematics of the 5-axis arm (equation (1)), native kernels.
 *
 * Every angle is in DEGREES: a degree angle reduces to its quadrant exactly (q - 90k has no rounding),
 * so large angles keep full precision. Lengths are in mm. The geometry, limits and table plane come
 * from the robot description through fk_model; nothing about the arm is hard-coded here.
 * Poses are row-major 4x4 (16 doubles each); joint vectors are 5 doubles each, poses back to back.
 */
#ifndef FK_H
#define FK_H

#include <stddef.h>
#include <stdint.h>

/* cdef-begin (native/build_fk.py hands the text between these markers to cffi) */
typedef struct fk_model {
    double base_mm;        /* table to J1 */
    double shoulder_mm;    /* J1 to J2 */
    double upper_arm_mm;   /* J2 to J3 */
    double forearm_mm;     /* J3 to J4 */
    double tool_mm;        /* J4 to the tool point, along x of J5 */
    double table_z_mm;     /* every frame point must stay at or above this plane */
    double table_tol_mm;
    double lower_deg[5];
    double upper_deg[5];
    double limit_tol_deg;
} fk_model;

/* One pose: SIMD across the five angles. */
void fk_pose(const fk_model *m, double q1, double q2, double q3, double q4, double q5, double *out16);
/* The same, for callers that keep one buffer per evaluator (the Python binding): six arguments
 * instead of seven is a measurable part of a ~300 ns call from Python. */
typedef struct fk_pose_buffer {
    const fk_model *model;
    double pose[16];
} fk_pose_buffer;
void fk_pose_into(fk_pose_buffer *b, double q1, double q2, double q3, double q4, double q5);
/* n poses: q is (n,5), out is (n,4,4). */
void fk_batch(const fk_model *m, const double *q, size_t n, double *out16);
/* Trajectory validation: tool points (n,3) and ok[i] = 1 when pose i is within the joint limits and
 * the shoulder, elbow, wrist, J5 and tool points are all at or above the table plane. ok may be NULL
 * (positions only). Returns the number of poses that are ok. No 4x4 matrix is written. */
size_t fk_validate(const fk_model *m, const double *q, size_t n, double *pos3, uint8_t *ok);
/* The paper's baseline: five 4x4 matrices from libm sin/cos, multiplied by the triple loop. */
void fk_chain_iterative(const fk_model *m, const double *q5, double *out16);
/* Single precision, (n,4,4) floats: float32 NEON where only that exists (32-bit ARM). */
void fk_batch_f32(const fk_model *m, const float *q, size_t n, float *out16);

/* The instruction set in use ("avx2", "sse2", "neon", "scalar"), every one this CPU can run
 * (comma-separated), and a switch between them (returns 0 when the name is not available). */
const char *fk_isa(void);
const char *fk_isa_list(void);
int fk_use_isa(const char *name);

/* Median ns per pose over `repeats` timed passes over n poses. kernel: 0 iterative chain, 1 fk_pose,
 * 2 fk_batch, 3 fk_validate (positions and flags). out holds n*16 doubles. */
double fk_bench_ns(int kernel, const fk_model *m, const double *q, size_t n, double *out, int repeats);
/* cdef-end */

#endif
