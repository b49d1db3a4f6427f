/* The response of a batch of discrete linear systems from rest, by stepping them:
 *
 *     y_w[k] = C_w x_w[k],   x_w[k+1] = A_w x_w[k] + B_w u[k],   x_w[0] = 0,
 *
 * for w = 0 … W-1 (emcee's walkers) and k = 0 … K-1. This is eq. (10) of Yuen & Beck
 * (2003) driven by the measured excitation and command (the measured-excitation
 * likelihood), or the steady-state Kalman filter driven by the readings and the command
 * (the ambient likelihood's innovations). identification/likelihood.py loads it with
 * ctypes; its numpy route (Markov parameters and an FFT convolution) is the check.
 *
 * Row-major arrays: Aᵀ (W, n, n), Bᵀ (W, ni, n), Cᵀ (W, n, no), u (K, ni), y (W, K, no).
 * Returns 0, or 1 if a state became non-finite (the walker's y is then NaN from there:
 * an unstable system, which the caller refuses anyway).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define EXPORT __attribute__((visibility("default")))

/* out[0 … len) += Σ_j Mt[j][0 … len) v[j], j = 0 … cols-1 in order: a matrix whose
   transpose Mt (cols, len) is given, times v, added column by column (axpy) */
static void add_product(double *out, const double *Mt, const double *v, int cols, int len)
{
    for (int j = 0; j < cols; j++) {
        const double *m = Mt + (size_t)j * len;
        const double vj = v[j];
        for (int i = 0; i < len; i++)
            out[i] += m[i] * vj;
    }
}

EXPORT int rbrc_lti_response(int W, int n, int ni, int no, long K,
                             const double *At, const double *Bt, const double *Ct,
                             const double *u, double *y)
{
    /* At, Bt, Ct are the transposes (W, n, n), (W, ni, n), (W, n, no): the products are
       formed column by column (axpy), which the compiler vectorises without reordering
       any sum: element i still accumulates its terms in the order j = 0, 1, … */
    double *x = calloc((size_t)n, sizeof(double));
    double *xn = calloc((size_t)n, sizeof(double));
    int bad = 0;
    if (x == NULL || xn == NULL) {
        free(x);
        free(xn);
        return 2;
    }
    for (int w = 0; w < W; w++) {
        const double *Aw = At + (size_t)w * n * n;
        const double *Bw = Bt + (size_t)w * ni * n;
        const double *Cw = Ct + (size_t)w * n * no;
        double *yw = y + (size_t)w * K * no;
        memset(x, 0, (size_t)n * sizeof(double));
        for (long k = 0; k < K; k++) {
            const double *uk = u + (size_t)k * ni;
            double *yk = yw + (size_t)k * no;
            memset(yk, 0, (size_t)no * sizeof(double));
            add_product(yk, Cw, x, n, no);
            memset(xn, 0, (size_t)n * sizeof(double));
            add_product(xn, Aw, x, n, n);
            add_product(xn, Bw, uk, ni, n);
            double *t = x;
            x = xn;
            xn = t;
            int finite = 1;
            for (int i = 0; i < n; i++)
                finite &= isfinite(x[i]) != 0;
            if (!finite) {
                bad = 1;
                for (long m = k + 1; m < K; m++)
                    for (int o = 0; o < no; o++)
                        yw[(size_t)m * no + o] = NAN;
                break;
            }
        }
    }
    free(x);
    free(xn);
    return bad;
}

/* The same responses with the walkers interleaved: every array has the walker last, so
 * that the innermost loop runs over the W systems in lock-step (long, contiguous vectors
 * instead of one system's n). Each element accumulates its terms in the same order as
 * rbrc_lti_response (j = 0, 1, … of A, then of B; j of C), so the numbers are the same to
 * the bit; only the memory order differs.
 *
 * A (n, n, W): A[(i n + j) W + w] = A_w[i][j]; B (n, ni, W); C (no, n, W); u (K, ni);
 * y (K, no, W). Returns as rbrc_lti_response. Built for AVX2 where the CPU has it
 * (target_clones: the choice is made when the library loads), the x86-64 baseline
 * otherwise. */
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define CLONES __attribute__((target_clones("avx2", "default")))
#else
#define CLONES
#endif

/* out[w] = Σ_j M[j][w] x[j][w], j = 0, 1, … in order, for every walker w: one row of a
   matrix (M: (cols, W)) times the walkers' states (x: (cols, W)). Inlined into each
   clone of the caller. */
static inline void row_times_state(double *out, const double *M, const double *x, int cols,
                                   int W)
{
    for (int w = 0; w < W; w++)
        out[w] = 0.0;
    for (int j = 0; j < cols; j++) {
        const double *m = M + (size_t)j * W;
        const double *xj = x + (size_t)j * W;
        for (int w = 0; w < W; w++)
            out[w] += m[w] * xj[w];
    }
}

CLONES EXPORT int rbrc_lti_response_interleaved(int W, int n, int ni, int no, long K,
                                                const double *A, const double *B,
                                                const double *C, const double *u, double *y)
{
    double *x = calloc((size_t)n * W, sizeof(double));
    double *xn = calloc((size_t)n * W, sizeof(double));
    long *dead = malloc((size_t)W * sizeof(long));
    if (x == NULL || xn == NULL || dead == NULL) {
        free(x);
        free(xn);
        free(dead);
        return 2;
    }
    for (int w = 0; w < W; w++)
        dead[w] = K;
    int bad = 0;
    for (long k = 0; k < K; k++) {
        const double *uk = u + (size_t)k * ni;
        double *yk = y + (size_t)k * no * W;
        for (int o = 0; o < no; o++)
            row_times_state(yk + (size_t)o * W, C + (size_t)o * n * W, x, n, W);
        for (int i = 0; i < n; i++) {
            double *xi = xn + (size_t)i * W;
            const double *bi = B + (size_t)i * ni * W;
            row_times_state(xi, A + (size_t)i * n * W, x, n, W);
            for (int m = 0; m < ni; m++) {
                const double *b = bi + (size_t)m * W;
                const double um = uk[m];
                for (int w = 0; w < W; w++)
                    xi[w] += b[w] * um;
            }
        }
        double *t = x;
        x = xn;
        xn = t;
        for (int i = 0; i < n; i++) {
            const double *xi = x + (size_t)i * W;
            for (int w = 0; w < W; w++)
                if (!isfinite(xi[w]) && dead[w] == K) {
                    dead[w] = k;
                    bad = 1;
                }
        }
    }
    for (int w = 0; w < W; w++)                 /* after a non-finite state: NaN */
        for (long m = dead[w] + 1; m < K; m++)
            for (int o = 0; o < no; o++)
                y[((size_t)m * no + o) * W + w] = NAN;
    free(x);
    free(xn);
    free(dead);
    return bad;
}
