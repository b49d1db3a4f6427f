/*
 * ShearBuildingAMD (WITH_AMD = 1) / ShearBuilding (WITH_AMD = 0): eq. (1) of Yuen & Beck
 * (2003) for N_STOREYS storeys, storey i joining floor i-1 and floor i (floor 0 = ground),
 * optionally with an active mass driver joined to the roof by k_amd, c_amd.
 *
 * States: displacements and velocities relative to the ground, floors then AMD.
 * Inputs: ground acceleration ag (m/s^2) and, with the AMD, the control force fc (N),
 * acting +x on the AMD and -x on the roof.
 * Parameters: m_i, k_i, c_i per storey; m_amd, k_amd, c_amd.
 * Outputs: x_i, v_i, a_i (absolute acceleration) per floor; with the AMD also amd_x, amd_v,
 * amd_a (absolute), stroke = amd_x - x_N, stroke_velocity.
 */
#include "config.h"

#define ND (N_STOREYS + WITH_AMD)

void model_defaults(double *p) {
    for (int i = 0; i < N_STOREYS; i++) {
        p[i] = 1.0;                      /* m_i */
        p[N_STOREYS + i] = 1000.0;       /* k_i */
        p[2 * N_STOREYS + i] = 1.0;      /* c_i */
    }
#if WITH_AMD
    p[3 * N_STOREYS] = 0.04;
    p[3 * N_STOREYS + 1] = 6.4;
    p[3 * N_STOREYS + 2] = 0.08;
#endif
}

int model_matrices(const double *p, double *A, double *B, double *C, double *D) {
    double m[ND], K[ND * ND] = {0}, Cd[ND * ND] = {0};
    for (int i = 0; i < N_STOREYS; i++) {
        m[i] = p[i];
        double k = p[N_STOREYS + i], c = p[2 * N_STOREYS + i];
        if (!(m[i] > 0.0) || !(k >= 0.0) || !(c >= 0.0)) return -1;
        K[i * ND + i] += k; Cd[i * ND + i] += c;
        if (i > 0) {
            K[(i - 1) * ND + i - 1] += k; K[i * ND + i - 1] -= k; K[(i - 1) * ND + i] -= k;
            Cd[(i - 1) * ND + i - 1] += c; Cd[i * ND + i - 1] -= c; Cd[(i - 1) * ND + i] -= c;
        }
    }
#if WITH_AMD
    {
        int s = N_STOREYS, r = N_STOREYS - 1;
        m[s] = p[3 * N_STOREYS];
        double k = p[3 * N_STOREYS + 1], c = p[3 * N_STOREYS + 2];
        if (!(m[s] > 0.0) || !(k >= 0.0) || !(c >= 0.0)) return -1;
        K[r * ND + r] += k; K[s * ND + s] += k; K[s * ND + r] -= k; K[r * ND + s] -= k;
        Cd[r * ND + r] += c; Cd[s * ND + s] += c; Cd[s * ND + r] -= c; Cd[r * ND + s] -= c;
    }
#endif
    for (int i = 0; i < NX * NX; i++) A[i] = 0.0;
    for (int i = 0; i < NX * NU; i++) B[i] = 0.0;
    for (int i = 0; i < NY * NX; i++) C[i] = 0.0;
    for (int i = 0; i < NY * NU; i++) D[i] = 0.0;
    /* acceleration of DOF i relative to ground: -(K x + C v)/m_i - ag + Tc_i fc / m_i */
    for (int i = 0; i < ND; i++) {
        A[i * NX + ND + i] = 1.0;
        for (int j = 0; j < ND; j++) {
            A[(ND + i) * NX + j] = -K[i * ND + j] / m[i];
            A[(ND + i) * NX + ND + j] = -Cd[i * ND + j] / m[i];
        }
        B[(ND + i) * NU + 0] = -1.0;
    }
#if WITH_AMD
    B[(ND + N_STOREYS - 1) * NU + 1] = -1.0 / m[N_STOREYS - 1];
    B[(ND + N_STOREYS) * NU + 1] = 1.0 / m[N_STOREYS];
#endif
    /* outputs */
    for (int i = 0; i < N_STOREYS; i++) {
        C[i * NX + i] = 1.0;                                  /* x_i */
        C[(N_STOREYS + i) * NX + ND + i] = 1.0;               /* v_i */
        int r = 2 * N_STOREYS + i;                            /* a_i absolute */
        for (int j = 0; j < NX; j++) C[r * NX + j] = A[(ND + i) * NX + j];
        for (int j = 1; j < NU; j++) D[r * NU + j] = B[(ND + i) * NU + j];
    }
#if WITH_AMD
    {
        int s = N_STOREYS, o = 3 * N_STOREYS;
        C[o * NX + s] = 1.0;                                  /* amd_x */
        C[(o + 1) * NX + ND + s] = 1.0;                       /* amd_v */
        for (int j = 0; j < NX; j++) C[(o + 2) * NX + j] = A[(ND + s) * NX + j];
        D[(o + 2) * NU + 1] = B[(ND + s) * NU + 1];           /* amd_a absolute */
        C[(o + 3) * NX + s] = 1.0; C[(o + 3) * NX + s - 1] = -1.0;            /* stroke */
        C[(o + 4) * NX + ND + s] = 1.0; C[(o + 4) * NX + ND + s - 1] = -1.0;  /* its rate */
    }
#endif
    return 0;
}
