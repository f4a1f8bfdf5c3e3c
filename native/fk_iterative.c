/* The paper's baseline: build the five joint matrices of equation (1) and multiply them with the
 * textbook triple loop. Kept for comparison and as an independent reference in the tests. */
#include <math.h>
#include <string.h>

#include "fk_impl.h"

static void joint_matrix(double out[4][4], char axis, double q_deg, double tx, double tz) {
    double c = cos(q_deg * FK_DEG), s = sin(q_deg * FK_DEG);
    memset(out, 0, 16 * sizeof(double));
    out[3][3] = 1.0;
    out[0][3] = tx;
    out[2][3] = tz;
    if (axis == 'z') {
        out[0][0] = c; out[0][1] = -s; out[1][0] = s; out[1][1] = c; out[2][2] = 1.0;
    } else if (axis == 'y') {
        out[0][0] = c; out[0][2] = s; out[1][1] = 1.0; out[2][0] = -s; out[2][2] = c;
    } else {
        out[0][0] = 1.0; out[1][1] = c; out[1][2] = -s; out[2][1] = s; out[2][2] = c;
    }
}

void fk_chain_iterative(const fk_model *m, const double *q, double *out16) {
    double a[5][4][4];
    joint_matrix(a[0], 'z', q[0], 0.0, m->base_mm);
    joint_matrix(a[1], 'y', q[1], 0.0, m->shoulder_mm);
    joint_matrix(a[2], 'y', q[2], 0.0, m->upper_arm_mm);
    joint_matrix(a[3], 'y', q[3], 0.0, m->forearm_mm);
    joint_matrix(a[4], 'x', q[4], m->tool_mm, 0.0);
    double t[4][4], next[4][4];
    memcpy(t, a[0], sizeof t);
    for (int j = 1; j < 5; j++) {
        for (int r = 0; r < 4; r++)
            for (int c = 0; c < 4; c++) {
                double sum = 0.0;
                for (int k = 0; k < 4; k++) sum += t[r][k] * a[j][k][c];
                next[r][c] = sum;
            }
        memcpy(t, next, sizeof t);
    }
    memcpy(out16, t, sizeof t);
}
