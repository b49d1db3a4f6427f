/*
 * HydraulicActuator: eqs. (6)-(7) of Yuen & Beck (2003),
 *     dfc/dt = A_f fc + B_f xdot_a + B_fu u,
 *     A_f = -2 beta k_a / V,  B_f = -2 beta A^2 / V,  B_fu = 2 beta A k_q / V.
 * Inputs: command u, actuator velocity xdot_a (m/s). Output: force fc (N).
 * Parameters: beta (Pa), k_a, k_q, V (m^3), A (m^2).
 */
#include "config.h"

void model_defaults(double *p) {
    p[0] = 1.0e9; p[1] = 1.0e-10; p[2] = 1.0e-2; p[3] = 1.0e-4; p[4] = 1.0e-3;
}

int model_matrices(const double *p, double *A, double *B, double *C, double *D) {
    double beta = p[0], ka = p[1], kq = p[2], V = p[3], area = p[4];
    if (!(beta > 0.0) || !(V > 0.0) || !(area > 0.0)) return -1;
    A[0] = -2.0 * beta * ka / V;
    B[0] = 2.0 * beta * area * kq / V;
    B[1] = -2.0 * beta * area * area / V;
    C[0] = 1.0;
    D[0] = 0.0; D[1] = 0.0;
    return 0;
}
