/*
 * FMI 2.0 Co-Simulation: an N_STOREYS shear building whose storeys follow the Bouc-Wen
 * model, with an active mass driver (AMD) joined to the roof by a linear spring and damper.
 *
 * Storey i joins floor i-1 and floor i (floor 0 = ground); its drift is d_i = x_i - x_{i-1}.
 * Its restoring force (the viscous part c_i d_i' apart) is
 *
 *     f_i = alpha_i k_i d_i + (1 - alpha_i) k_i dy_i z_i,
 *     z_i' = (A_i d_i' - beta_i |d_i'| |z_i|^(n_i - 1) z_i - gamma_i d_i' |z_i|^n_i) / dy_i,
 *
 * and the hysteretic work W_i' = (1 - alpha_i) k_i dy_i z_i d_i' is integrated with the
 * state. The energy it has dissipated is W_i less what the hysteretic spring stores,
 * (1 - alpha_i) k_i dy_i^2 z_i^2 / (2 A_i); over a closed cycle of drift both equal the
 * area of the loop f_i(d_i).
 *
 * States (relative to the ground): x_1..x_N, x_amd, v_1..v_N, v_amd, z_1..z_N, W_1..W_N.
 * Inputs ag (m/s^2) and fc (N, +x on the AMD, -x on the roof) are held over a step. The
 * step is integrated by the Dormand-Prince 5(4) pair with error control: the error of each
 * state relative to rtol |state| + atol * scale (scale: dy for displacements and
 * z, dy / 0.01 s for velocities, k dy^2 for W) kept below one; rtol, atol are parameters
 * (defaults 1e-9, 1e-12). Outputs read at a communication point are exact functions of
 * the state and the inputs (accelerations depend directly on fc).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "config.h"
#include "fmi2_common.h"

#define N N_STOREYS
#define ND (N + 1)
/* parameters: per storey m k c alpha dy A beta gamma n (9 N, grouped by kind), then m_amd
 * k_amd c_amd, rtol, atol; outputs: x_i, v_i, a_i (3N), amd_x, amd_v, amd_a, stroke,
 * stroke_velocity (5), f_i, zeta_i, energy_i (3N: restoring force, z, dissipated
 * hysteretic energy). config.h gives NX, NP, NY from the spec: they must agree. */
#define NPS 9
#if NX != 2 * ND + 2 * N || NP != NPS * N + 5 || NY != 6 * N + 5 || NU != 2
#error "config.h does not match bouc_wen_building.c"
#endif
#define VR_AG (NP)
#define VR_FC (NP + 1)
#define VR_Y0 (NP + 2)
#define N_VR (VR_Y0 + NY)
#define MAX_SUBSTEPS 200000

typedef struct {
    fmi2CallbackFunctions cb;
    char *name;
    double p[NP];
    double ag, fc;
    double x[NX];
    double time;
    long rejected, accepted;
} Building;

enum { P_M, P_K, P_C, P_ALPHA, P_DY, P_A, P_BETA, P_GAMMA, P_N };
#define PS(b, i, what) ((b)->p[(what) * N + (i)])
#define M_AMD(b) ((b)->p[NPS * N])
#define K_AMD(b) ((b)->p[NPS * N + 1])
#define C_AMD(b) ((b)->p[NPS * N + 2])
#define RTOL(b) ((b)->p[NPS * N + 3])
#define ATOL(b) ((b)->p[NPS * N + 4])

static void logmsg(Building *b, fmi2Status st, const char *fmt, double x) {
    log_formatted(&b->cb, b->name, st, "error", fmt, x);
}

static void defaults(Building *b) {
    for (int i = 0; i < N; i++) {
        PS(b, i, P_M) = 1.0; PS(b, i, P_K) = 1000.0; PS(b, i, P_C) = 1.0;
        PS(b, i, P_ALPHA) = 0.1; PS(b, i, P_DY) = 0.01; PS(b, i, P_A) = 1.0;
        PS(b, i, P_BETA) = 0.5; PS(b, i, P_GAMMA) = 0.5; PS(b, i, P_N) = 1.0;
    }
    M_AMD(b) = 0.04; K_AMD(b) = 6.4; C_AMD(b) = 0.08;
    RTOL(b) = 1e-9; ATOL(b) = 1e-12;
}

static double drift(const double *s, int i) { return s[i] - (i > 0 ? s[i - 1] : 0.0); }

/* storey i's restoring force (elastic + hysteretic) and viscous force */
static double restoring(const Building *b, const double *s, int i) {
    double k = PS(b, i, P_K), a = PS(b, i, P_ALPHA), dy = PS(b, i, P_DY);
    return a * k * drift(s, i) + (1.0 - a) * k * dy * s[2 * ND + i];
}

/* accelerations relative to the ground of the N + 1 degrees of freedom */
static void accelerations(const Building *b, const double *s, double ag, double fc,
                          double *acc) {
    const double *v = s + ND;
    double shear[N];   /* force of storey i on floor i (minus on floor i-1) */
    for (int i = 0; i < N; i++)
        shear[i] = restoring(b, s, i) + PS(b, i, P_C) * (v[i] - (i > 0 ? v[i - 1] : 0.0));
    double amd = K_AMD(b) * (s[N] - s[N - 1]) + C_AMD(b) * (v[N] - v[N - 1]);
    for (int i = 0; i < N; i++) {
        double f = -shear[i] + (i + 1 < N ? shear[i + 1] : 0.0);
        if (i == N - 1) f += amd - fc;
        acc[i] = f / PS(b, i, P_M) - ag;
    }
    acc[N] = (-amd + fc) / M_AMD(b) - ag;
}

static void rhs(const Building *b, const double *s, double *ds) {
    const double *v = s + ND;
    memcpy(ds, v, sizeof(double) * ND);
    accelerations(b, s, b->ag, b->fc, ds + ND);
    for (int i = 0; i < N; i++) {
        double dd = v[i] - (i > 0 ? v[i - 1] : 0.0);
        double z = s[2 * ND + i], az = fabs(z), n = PS(b, i, P_N);
        double zn = pow(az, n), zn1 = az > 0.0 ? zn / az : (n == 1.0 ? 1.0 : 0.0);
        double dy = PS(b, i, P_DY);
        ds[2 * ND + i] = (PS(b, i, P_A) * dd - PS(b, i, P_BETA) * fabs(dd) * zn1 * z
                          - PS(b, i, P_GAMMA) * dd * zn) / dy;
        ds[2 * ND + N + i] = (1.0 - PS(b, i, P_ALPHA)) * PS(b, i, P_K) * dy * z * dd;
    }
}

static double scale_of(const Building *b, int j) {
    if (j < 2 * ND) {
        double dy = PS(b, (j % ND) < N ? j % ND : N - 1, P_DY);
        return j < ND ? dy : dy / 0.01;
    }
    if (j < 2 * ND + N) return 1.0;
    int i = j - 2 * ND - N;
    return PS(b, i, P_K) * PS(b, i, P_DY) * PS(b, i, P_DY);
}

/* Dormand-Prince 5(4): advance the state over h with the inputs held */
static int integrate(Building *b, double h) {
    static const double c2 = 1.0 / 5, c3 = 3.0 / 10, c4 = 4.0 / 5, c5 = 8.0 / 9;
    static const double a21 = 1.0 / 5;
    static const double a31 = 3.0 / 40, a32 = 9.0 / 40;
    static const double a41 = 44.0 / 45, a42 = -56.0 / 15, a43 = 32.0 / 9;
    static const double a51 = 19372.0 / 6561, a52 = -25360.0 / 2187, a53 = 64448.0 / 6561,
                        a54 = -212.0 / 729;
    static const double a61 = 9017.0 / 3168, a62 = -355.0 / 33, a63 = 46732.0 / 5247,
                        a64 = 49.0 / 176, a65 = -5103.0 / 18656;
    static const double b1 = 35.0 / 384, b3 = 500.0 / 1113, b4 = 125.0 / 192,
                        b5 = -2187.0 / 6784, b6 = 11.0 / 84;
    static const double e1 = 71.0 / 57600, e3 = -71.0 / 16695, e4 = 71.0 / 1920,
                        e5 = -17253.0 / 339200, e6 = 22.0 / 525, e7 = -1.0 / 40;
    (void)c2; (void)c3; (void)c4; (void)c5;
    double k1[NX], k2[NX], k3[NX], k4[NX], k5[NX], k6[NX], k7[NX], y[NX], yn[NX];
    double done = 0.0, step = h;
    rhs(b, b->x, k1);
    for (int count = 0; done < h; count++) {
        if (count > MAX_SUBSTEPS) return -1;
        if (done + step > h) step = h - done;
        const double *x = b->x;
        for (int j = 0; j < NX; j++) y[j] = x[j] + step * a21 * k1[j];
        rhs(b, y, k2);
        for (int j = 0; j < NX; j++) y[j] = x[j] + step * (a31 * k1[j] + a32 * k2[j]);
        rhs(b, y, k3);
        for (int j = 0; j < NX; j++)
            y[j] = x[j] + step * (a41 * k1[j] + a42 * k2[j] + a43 * k3[j]);
        rhs(b, y, k4);
        for (int j = 0; j < NX; j++)
            y[j] = x[j] + step * (a51 * k1[j] + a52 * k2[j] + a53 * k3[j] + a54 * k4[j]);
        rhs(b, y, k5);
        for (int j = 0; j < NX; j++)
            y[j] = x[j] + step * (a61 * k1[j] + a62 * k2[j] + a63 * k3[j] + a64 * k4[j]
                                  + a65 * k5[j]);
        rhs(b, y, k6);
        for (int j = 0; j < NX; j++)
            yn[j] = x[j] + step * (b1 * k1[j] + b3 * k3[j] + b4 * k4[j] + b5 * k5[j]
                                   + b6 * k6[j]);
        rhs(b, yn, k7);
        double err = 0.0;
        for (int j = 0; j < NX; j++) {
            double e = step * (e1 * k1[j] + e3 * k3[j] + e4 * k4[j] + e5 * k5[j] + e6 * k6[j]
                               + e7 * k7[j]);
            double tol = RTOL(b) * fmax(fabs(x[j]), fabs(yn[j])) + ATOL(b) * scale_of(b, j);
            double r = fabs(e) / tol;
            if (r > err) err = r;
        }
        if (!isfinite(err)) return -1;
        if (err <= 1.0) {
            done += step;
            memcpy(b->x, yn, sizeof yn);
            memcpy(k1, k7, sizeof k7);          /* first same as last */
            b->accepted++;
        } else {
            b->rejected++;
        }
        double grow = err > 0.0 ? 0.9 * pow(err, -0.2) : 5.0;
        step *= grow < 0.2 ? 0.2 : (grow > 5.0 ? 5.0 : grow);
        if (step < 1e-14 * h) return -1;
    }
    return 0;
}

static double output(const Building *b, int o) {
    const double *s = b->x, *v = s + ND;
    if (o < 3 * N) {
        int i = o % N;
        if (o < N) return s[i];
        if (o < 2 * N) return v[i];
        double acc[ND];
        accelerations(b, s, b->ag, b->fc, acc);
        return acc[i] + b->ag;
    }
    o -= 3 * N;
    if (o < 5) {
        double acc[ND];
        switch (o) {
        case 0: return s[N];
        case 1: return v[N];
        case 2: accelerations(b, s, b->ag, b->fc, acc); return acc[N] + b->ag;
        case 3: return s[N] - s[N - 1];
        default: return v[N] - v[N - 1];
        }
    }
    o -= 5;
    int i = o % N;
    if (o < N) return restoring(b, s, i);
    if (o < 2 * N) return s[2 * ND + i];
    double z = s[2 * ND + i], dy = PS(b, i, P_DY);
    double stored = (1.0 - PS(b, i, P_ALPHA)) * PS(b, i, P_K) * dy * dy * z * z
                    / (2.0 * PS(b, i, P_A));
    return s[2 * ND + N + i] - stored;
}

static int valid(Building *b) {
    for (int i = 0; i < N; i++) {
        if (!(PS(b, i, P_M) > 0.0) || !(PS(b, i, P_K) > 0.0) || !(PS(b, i, P_C) >= 0.0) ||
            !(PS(b, i, P_ALPHA) >= 0.0 && PS(b, i, P_ALPHA) <= 1.0) ||
            !(PS(b, i, P_DY) > 0.0) || !(PS(b, i, P_A) > 0.0) || !(PS(b, i, P_N) >= 1.0)) {
            logmsg(b, fmi2Error, "storey %g: need m, k, dy, A > 0, c >= 0, 0 <= alpha <= 1 "
                   "and n >= 1", (double)(i + 1));
            return 0;
        }
        if (!(PS(b, i, P_BETA) + PS(b, i, P_GAMMA) > 0.0)) {
            logmsg(b, fmi2Error, "storey %g: beta + gamma must be > 0 (a bounded "
                   "hysteresis loop)", (double)(i + 1));
            return 0;
        }
    }
    if (!(M_AMD(b) > 0.0) || !(K_AMD(b) >= 0.0) || !(C_AMD(b) >= 0.0) || !(RTOL(b) > 0.0) ||
        !(ATOL(b) > 0.0)) {
        logmsg(b, fmi2Error, "the AMD's mass, rtol and atol must be > 0 (got m_amd %g)",
               M_AMD(b));
        return 0;
    }
    return 1;
}

/* ---- FMI 2.0 ------------------------------------------------------------------------ */

#define INSTANCE Building
#include "fmi2_instance.h"

FMI2_Export fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol,
                                           fmi2Real t0, fmi2Boolean stopDef, fmi2Real t1) {
    (void)stopDef; (void)t1;
    Building *b = (Building *)c;
    if (tolDef && tol > 0.0) RTOL(b) = tol;
    b->time = t0;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }

FMI2_Export fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    return valid((Building *)c) ? fmi2OK : fmi2Error;
}

FMI2_Export fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }

FMI2_Export fmi2Status fmi2Reset(fmi2Component c) {
    Building *b = (Building *)c;
    defaults(b);
    memset(b->x, 0, sizeof b->x);
    b->ag = b->fc = b->time = 0.0;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                   fmi2Real value[]) {
    Building *b = (Building *)c;
    for (size_t i = 0; i < n; i++) {
        fmi2ValueReference r = vr[i];
        if (r < NP) value[i] = b->p[r];
        else if (r == VR_AG) value[i] = b->ag;
        else if (r == VR_FC) value[i] = b->fc;
        else if (r < N_VR) value[i] = output(b, (int)(r - VR_Y0));
        else return fmi2Error;
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                   const fmi2Real value[]) {
    Building *b = (Building *)c;
    for (size_t i = 0; i < n; i++) {
        fmi2ValueReference r = vr[i];
        if (r < NP) b->p[r] = value[i];
        else if (r == VR_AG) b->ag = value[i];
        else if (r == VR_FC) b->fc = value[i];
        else return fmi2Error;
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSet) {
    (void)noSet;
    Building *b = (Building *)c;
    if (!(h > 0.0)) return fmi2Error;
    if (integrate(b, h) != 0) {
        logmsg(b, fmi2Error, "the Runge-Kutta step size collapsed (or the state left every "
               "finite bound) in the step from t = %g s", t);
        return fmi2Error;
    }
    b->time = t + h;
    return fmi2OK;
}

#include "fmi2_unsupported.h"
