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

/* Z (r, c) = X (r, m) Y (m, c), or X Yᵀ with Y (c, m) where ``yt``; row-major */
static void product(const double *X, const double *Y, double *Z, int r, int m, int c, int yt)
{
    for (int i = 0; i < r; i++)
        for (int j = 0; j < c; j++) {
            double s = 0.0;
            for (int k = 0; k < m; k++)
                s += X[i * m + k] * (yt ? Y[j * m + k] : Y[k * c + j]);
            Z[i * c + j] = s;
        }
}

/* v ← L⁻¹ v (``back`` = 0) or L⁻ᵀ v (``back`` = 1) in place, L (no, no) lower triangular,
   v's entries ``stride`` apart (a column of a row-major matrix) */
static void triangular(const double *L, int no, double *v, int stride, int back)
{
    for (int t = 0; t < no; t++) {
        int i = back ? no - 1 - t : t;
        double s = v[i * stride];
        if (back)
            for (int m = i + 1; m < no; m++)
                s -= L[m * no + i] * v[m * stride];
        else
            for (int m = 0; m < i; m++)
                s -= L[i * no + m] * v[m * stride];
        v[i * stride] = s / L[i * no + i];
    }
}

/* The Kalman filter's first steps for a batch of systems (the ambient likelihood's start,
 * identification.likelihood.transient_filter, whose numpy form is the check):
 *
 *     S_k = C P_k Cᵀ + R,  e_k = z_k − C x̂_k,  x̂_{k+1} = A x̂_k + A P_k Cᵀ S_k⁻¹ e_k + B_c u_k,
 *     P_{k+1} = A (P_k − P_k Cᵀ S_k⁻¹ C P_k) Aᵀ + Q,
 *
 * from x̂_0 = 0 and P_0, stepped while C P_k Cᵀ differs from ``CPC`` (the steady state's)
 * by more than tol · scale_w in any system w. Row-major (W, ·, ·) arrays A, Bc (n, nu), C
 * (no, n), Q, P0 (updated in place to P_M), R (no, no), CPC (W, no, no); z (K, no), u (K,
 * nu). Accumulates Σ e_kᵀ S_k⁻¹ e_k into q[w] and Σ ln det S_k into logdet[w], leaves x̂_M
 * in x (W, n); returns M, or −1 where S_k is not positive definite or memory fails. */
EXPORT long rbrc_kalman_transient(int W, int n, int no, int nu, long K,
                                  const double *A, const double *Bc, const double *C,
                                  const double *Q, const double *R, const double *CPC,
                                  const double *scale, double tol, const double *z,
                                  const double *u, double *P, double *q, double *logdet,
                                  double *x)
{
    size_t nn = (size_t)n * n, on = (size_t)no * n, oo = (size_t)no * no;
    double *CP = malloc((size_t)W * on * sizeof(double)), *H = malloc(on * sizeof(double));
    double *CPCk = malloc((size_t)W * oo * sizeof(double));
    double *L = malloc(oo * sizeof(double)), *T = malloc(nn * sizeof(double));
    double *AT = malloc(nn * sizeof(double)), *y = malloc((size_t)no * sizeof(double));
    double *g = malloc((size_t)n * sizeof(double));
    long M = -1;
    if (!CP || !CPCk || !H || !L || !T || !AT || !y || !g)
        goto done;
    memset(x, 0, (size_t)W * n * sizeof(double));
    for (long k = 0; k <= K; k++) {
        /* CP = C P and C P Cᵀ of every system, then whether all have settled */
        int settled = 1;
        for (int w = 0; w < W; w++) {
            const double *Cw = C + w * on, *Sw = CPC + w * oo;
            double *CPw = CP + w * on, *CPCw = CPCk + w * oo;
            product(Cw, P + w * nn, CPw, no, n, n, 0);
            product(CPw, Cw, CPCw, no, n, no, 1);
            for (size_t i = 0; i < oo; i++)
                if (fabs(CPCw[i] - Sw[i]) > tol * scale[w])
                    settled = 0;
        }
        if (settled || k == K) {
            M = k;
            goto done;
        }
        for (int w = 0; w < W; w++) {
            const double *Aw = A + w * nn, *Cw = C + w * on, *Qw = Q + w * nn;
            const double *Bw = Bc + (size_t)w * n * nu;
            double *Pw = P + w * nn, *xw = x + (size_t)w * n;
            const double *zk = z + (size_t)k * no, *uk = u + (size_t)k * nu;
            const double *CPw = CP + w * on, *CPCw = CPCk + w * oo;
            /* S = C P Cᵀ + R, factored S = L Lᵀ */
            for (int i = 0; i < no; i++)
                for (int j = 0; j <= i; j++) {
                    double s = R[i * no + j] + CPCw[i * no + j];
                    for (int m = 0; m < j; m++)
                        s -= L[i * no + m] * L[j * no + m];
                    if (i == j) {
                        if (!(s > 0.0)) {
                            M = -1;
                            goto done;
                        }
                        L[i * no + i] = sqrt(s);
                        logdet[w] += 2.0 * log(L[i * no + i]);
                    } else {
                        L[i * no + j] = s / L[j * no + j];
                    }
                }
            /* y = S⁻¹ e, e = z − C x̂, with q += eᵀ S⁻¹ e = |L⁻¹ e|² */
            for (int i = 0; i < no; i++) {
                double s = zk[i];
                for (int a = 0; a < n; a++)
                    s -= Cw[i * n + a] * xw[a];
                y[i] = s;
            }
            triangular(L, no, y, 1, 0);
            for (int i = 0; i < no; i++)
                q[w] += y[i] * y[i];
            triangular(L, no, y, 1, 1);
            /* H = S⁻¹ CP, column by column through the same factors */
            memcpy(H, CPw, on * sizeof(double));
            for (int a = 0; a < n; a++) {
                triangular(L, no, H + a, n, 0);
                triangular(L, no, H + a, n, 1);
            }
            /* x̂ ← A (x̂ + Pᵀ Cᵀ S⁻¹ e) + B_c u  (A P Cᵀ S⁻¹ e = A (CP)ᵀ y) */
            for (int a = 0; a < n; a++) {
                double s = xw[a];
                for (int i = 0; i < no; i++)
                    s += CPw[i * n + a] * y[i];
                g[a] = s;
            }
            for (int a = 0; a < n; a++) {
                double s = 0.0;
                for (int b = 0; b < n; b++)
                    s += Aw[a * n + b] * g[b];
                for (int j = 0; j < nu; j++)
                    s += Bw[a * nu + j] * uk[j];
                xw[a] = s;
            }
            /* T = P − (CP)ᵀ H; P ← A T Aᵀ + Q, symmetrised (the lower half mirrored) */
            for (int a = 0; a < n; a++)
                for (int b = 0; b < n; b++) {
                    double s = Pw[a * n + b];
                    for (int i = 0; i < no; i++)
                        s -= CPw[i * n + a] * H[i * n + b];
                    T[a * n + b] = s;
                }
            product(Aw, T, AT, n, n, n, 0);
            product(AT, Aw, T, n, n, n, 1);
            for (int a = 0; a < n; a++)
                for (int b = 0; b <= a; b++)
                    Pw[a * n + b] = Pw[b * n + a] = T[a * n + b]
                                                    + 0.5 * (Qw[a * n + b] + Qw[b * n + a]);
        }
    }
done:
    free(CP); free(CPCk); free(H); free(L); free(T); free(AT); free(y); free(g);
    return M;
}
