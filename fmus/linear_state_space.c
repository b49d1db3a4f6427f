/*
 * LinearStateSpace: x' = A x + B u, y = C x + D u with every entry of A, B, C, D a
 * parameter (row-major: A[1,1], A[1,2], ...), for plants given as matrices and for static
 * gains (an ideal actuator: A = B = C = 0, D = gain).
 */
#include "config.h"

void model_defaults(double *p) {
    for (int i = 0; i < NP; i++) p[i] = 0.0;
}

int model_matrices(const double *p, double *A, double *B, double *C, double *D) {
    int k = 0;
    for (int i = 0; i < NX * NX; i++) A[i] = p[k++];
    for (int i = 0; i < NX * NU; i++) B[i] = p[k++];
    for (int i = 0; i < NY * NX; i++) C[i] = p[k++];
    for (int i = 0; i < NY * NU; i++) D[i] = p[k++];
    for (int i = 0; i < NP; i++)
        if (p[i] != p[i]) return -1;   /* NaN */
    return 0;
}
