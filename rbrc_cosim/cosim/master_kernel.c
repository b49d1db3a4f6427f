/* The general master's hot loop (rbrc_cosim/cosim/master.py has the algorithm in words;
 * this file does the same steps in the same order, with the same floating-point
 * operations, so that a system's run does not depend on which language steps it).
 *
 * Python plans the system, instantiates and initialises the FMUs, and hands this loop
 * the FMUs' fmi2SetReal / fmi2GetReal / fmi2DoStep, their value references, buffers at
 * fixed addresses, the control law's gains and converters, the ground motion and the
 * sensor noise. The loop runs every control step and returns: the run's rows, the
 * measured readings, the commands, where the response diverged, and the first FMU call
 * whose status was worse than fmi2Warning (fmi2Warning is counted and the run goes on).
 *
 * Built with -ffp-contract=off: no fused multiply-add, every product rounded as Python
 * rounds it. Rounding to a converter's step uses nearbyint (round half to even, as
 * Python's round()).
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

typedef int (*set_real_f)(void *, const unsigned int *, size_t, const double *);
typedef int (*get_real_f)(void *, const unsigned int *, size_t, double *);
typedef int (*do_step_f)(void *, double, double, int);

enum { CALL_SET = 0, CALL_GET = 1, CALL_STEP = 2 };

/* Where the loop is, for a watchdog in another process (an isolated run of FMUs that are
 * not ours, rbrc_cosim/cosim/isolation.py): seq is odd while an FMU call is under way,
 * and unit, call and t name it. NULL in-process: nothing is written. */
typedef struct {
    volatile int64_t seq;
    volatile int32_t unit, call;
    volatile double t;
} trace_t;

typedef struct {
    int32_t input;      /* index into the unit's inputs */
    int32_t source;     /* index of the unit whose output feeds it */
    int32_t output;     /* index into the source's outputs */
    int32_t before;     /* the source is stepped before this unit in a communication step */
    double factor;
    double offset;
} link_t;

typedef struct {
    void *component;
    set_real_f set_real;
    get_real_f get_real;
    do_step_f do_step;
    const unsigned int *in_vr;
    const unsigned int *out_vr;
    double *iv;               /* n_in input values */
    double *buf[2];           /* n_out output values at t and at t + h, by parity */
    const int32_t *ground;    /* inputs fed a ground acceleration */
    const int32_t *ground_of; /* … and which direction's */
    const int32_t *command;   /* inputs fed a command */
    const int32_t *command_of; /* which actuator's command each of them is fed */
    const link_t *links;
    double *record;           /* K x n_out, row-major; NULL without outputs */
    int32_t n_in, n_out, n_ground, n_command, n_links;
    int32_t inputs_set;       /* evaluated at t in step a, and fed by no unit stepped
                                 before it: its inputs stay those of step a */
    int32_t late;             /* instant, only recorded: its row read once its inputs are set */
    int32_t reeval;           /* instant, feeding others, fed by units stepped before it */
    int32_t warnings;         /* fmi2Warning returns counted */
    int32_t warn_call;        /* the first warning's call and time */
    double warn_t;
} unit_t;

typedef struct {
    unit_t *units;
    const int32_t *eval_order;    /* the units of step a, in evaluation order */
    const int32_t *step_order;    /* Gauss-Seidel order */
    const double *G;              /* n_lags x n_u x n_o gains */
    double *hist;                 /* n_lags x n_o readings, newest first */
    double *z;                    /* n_o scratch */
    const int32_t *sensor_unit, *sensor_out;
    const int32_t *floor_unit, *floor_out;
    const double *ag;             /* K x n_g ground accelerations (a column per direction) */
    const double *noise;          /* K x n_o sensor noise */
    double *measured;             /* K x n_o readings (left limit, before the noise) */
    double *cmd;                  /* K x n_u commands */
    double *u;                    /* n_u scratch: this step's commands */
    int64_t K;
    double dt;
    double seg_h[2];
    int32_t seg_lag[2];
    int32_t n_segments, d_whole, substeps;
    int32_t n_units, n_eval, n_step;
    int32_t n_o, n_lags, n_floors, n_u, n_g;
    int32_t zq_on, uq_on, limit_on;
    double zq_lsb, zq_range, uq_lsb, uq_range, limit, divergence_limit;
    /* results */
    int64_t done;                 /* rows computed */
    int64_t diverged_at;          /* first row out of bounds, -1 if none */
    int32_t err_status, err_unit, err_call;
    double err_t;
    trace_t *trace;               /* NULL, or where an isolated run reports its calls */
    /* a state-space controller (dynamic = 1): x_c[k+1] = A x_c + B z, u = C x_c + D z */
    const double *Ac, *Bc, *Cc, *Dc;   /* n_c x n_c, n_c x n_o, n_u x n_c, n_u x n_o */
    double *xc, *xn;                   /* n_c: the state, and scratch */
    int32_t n_c, dynamic;
} run_t;

static double quantise(double x, double lsb, double range)
{
    double y = nearbyint(x / lsb) * lsb;
    if (y < -range) y = -range;
    if (y > range) y = range;
    return y;
}

enum { MAX_U = 16 };                 /* actuators (MAX_ACTUATORS of the problem schema) */
static const double ZERO[MAX_U];     /* the commands before the first one is applied */

/* a state-space controller's u[k] = C x_c[k] + D z[k], then x_c[k+1] = A x_c[k] + B z[k] */
static void state_space_law(run_t *r)
{
    int n_o = r->n_o, n_c = r->n_c;
    for (int j = 0; j < n_o; j++)
        r->hist[j] = r->zq_on ? quantise(r->z[j], r->zq_lsb, r->zq_range) : r->z[j];
    for (int a = 0; a < r->n_u; a++) {
        double u = 0.0;
        for (int i = 0; i < n_c; i++) u += r->Cc[a * n_c + i] * r->xc[i];
        for (int j = 0; j < n_o; j++) u += r->Dc[a * n_o + j] * r->hist[j];
        r->u[a] = u;
    }
    for (int i = 0; i < n_c; i++) {
        double x = 0.0;
        for (int l = 0; l < n_c; l++) x += r->Ac[i * n_c + l] * r->xc[l];
        for (int j = 0; j < n_o; j++) x += r->Bc[i * n_o + j] * r->hist[j];
        r->xn[i] = x;
    }
    if (n_c) memcpy(r->xc, r->xn, sizeof(double) * (size_t)n_c);
}

/* u[k] = sum_p G_p z[k-p] (eq. 12), or a state-space controller's, into r->u; each
   command saturated and D/A quantised */
static void control_law(run_t *r)
{
    int n_u = r->n_u;
    for (int a = 0; a < n_u; a++) r->u[a] = 0.0;
    if (r->dynamic) {
        state_space_law(r);
    } else if (r->n_o) {
        int n_o = r->n_o;
        memmove(r->hist + n_o, r->hist, sizeof(double) * (size_t)(n_o * (r->n_lags - 1)));
        for (int j = 0; j < n_o; j++)
            r->hist[j] = r->zq_on ? quantise(r->z[j], r->zq_lsb, r->zq_range) : r->z[j];
        for (int a = 0; a < n_u; a++) {
            double u = 0.0;
            for (int p = 0; p < r->n_lags; p++)
                for (int j = 0; j < n_o; j++)
                    u += r->G[(p * n_u + a) * n_o + j] * r->hist[p * n_o + j];
            r->u[a] = u;
        }
    }
    for (int a = 0; a < n_u; a++) {
        double u = r->u[a];
        if (r->limit_on) {
            if (u < -r->limit) u = -r->limit;
            if (u > r->limit) u = r->limit;
        }
        if (r->uq_on) u = quantise(u, r->uq_lsb, r->uq_range);
        r->u[a] = u;
    }
}

static void enter(run_t *r, int unit, int call, double t)
{
    trace_t *tr = r->trace;
    if (tr) {
        tr->unit = unit; tr->call = call; tr->t = t;
        __atomic_store_n(&tr->seq, tr->seq + 1, __ATOMIC_RELEASE);
    }
}

/* a status worse than fmi2Warning ends the run; a warning is counted */
static int check(run_t *r, int unit, int call, double t, int st)
{
    if (r->trace) __atomic_store_n(&r->trace->seq, r->trace->seq + 1, __ATOMIC_RELEASE);
    if (st == 0) return 0;
    unit_t *u = &r->units[unit];
    if (st == 1) {
        if (u->warnings++ == 0) { u->warn_call = call; u->warn_t = t; }
        return 0;
    }
    r->err_status = st; r->err_unit = unit; r->err_call = call; r->err_t = t;
    return 1;
}

/* one FMU call: traced (isolated runs), then its status checked */
#define FMI(r, unit, call, t, expr) (enter((r), (unit), (call), (t)), \
                                     check((r), (unit), (call), (t), (expr)))

static int row_bad(const run_t *r, int64_t k)
{
    for (int i = 0; i < r->n_units; i++) {
        const unit_t *u = &r->units[i];
        for (int o = 0; o < u->n_out; o++)
            if (!isfinite(u->record[k * u->n_out + o])) return 1;
    }
    for (int f = 0; f < r->n_floors; f++) {
        const unit_t *u = &r->units[r->floor_unit[f]];
        if (fabs(u->record[k * u->n_out + r->floor_out[f]]) > r->divergence_limit) return 1;
    }
    return 0;
}

/* A unit's inputs at t into its iv: the ground accelerations, the commands, and each link's
 * factor * (its source's output) + offset from the outputs at t (buf[p]). For a step
 * (``averaged``), a link from a unit stepped before this one ("before": its outputs at
 * t + h are in buf[1 - p]) takes the mean of the two, the input over [t, t + h]. */
static void gather(const run_t *r, unit_t *u, const double *g, const double *u_now, int p,
                   int averaged)
{
    for (int j = 0; j < u->n_ground; j++)
        u->iv[u->ground[j]] = g[u->ground_of[j]];
    for (int j = 0; j < u->n_command; j++)
        u->iv[u->command[j]] = u_now[u->command_of[j]];
    for (int j = 0; j < u->n_links; j++) {
        const link_t *l = &u->links[j];
        const unit_t *src = &r->units[l->source];
        double y = averaged && l->before
            ? 0.5 * (src->buf[p][l->output] + src->buf[1 - p][l->output])
            : src->buf[p][l->output];
        u->iv[l->input] = l->factor * y + l->offset;
    }
}

__attribute__((visibility("default")))
int rbrc_master_run(run_t *r)
{
    int p = 0;                       /* buffers at t: buf[p]; at t + h: buf[1 - p] */
    r->done = 0;
    r->diverged_at = -1;
    r->err_status = 0;
    if (r->n_u < 1 || r->n_u > MAX_U || r->n_g < 1) return 2;
    for (int64_t k = 0; k < r->K; k++) {
        /* 1-2: measure (left limit) and command */
        for (int j = 0; j < r->n_o; j++) {
            double x = r->units[r->sensor_unit[j]].buf[p][r->sensor_out[j]];
            r->measured[k * r->n_o + j] = x;
            r->z[j] = x + r->noise[k * r->n_o + j];
        }
        control_law(r);
        memcpy(r->cmd + k * r->n_u, r->u, sizeof(double) * (size_t)r->n_u);
        const double *g = r->ag + k * r->n_g;
        double t_seg = (double)k * r->dt;
        int first = 1;
        for (int s = 0; s < r->n_segments; s++) {
            int64_t lagged = k - r->d_whole - r->seg_lag[s];
            const double *u_now = lagged >= 0 ? r->cmd + lagged * r->n_u : ZERO;
            double h = r->seg_h[s] / r->substeps;
            for (int i_sub = 0; i_sub < r->substeps; i_sub++) {
                double t = t_seg + i_sub * h;
                int q = 1 - p;
                /* a: the outputs at t that feel the inputs at t */
                for (int e = 0; e < r->n_eval; e++) {
                    int i = r->eval_order[e];
                    unit_t *u = &r->units[i];
                    gather(r, u, g, u_now, p, 0);
                    if (FMI(r, i, CALL_SET, t,
                              u->set_real(u->component, u->in_vr, (size_t)u->n_in, u->iv)))
                        return 1;
                    if (u->n_out && FMI(r, i, CALL_GET, t,
                                          u->get_real(u->component, u->out_vr,
                                                      (size_t)u->n_out, u->buf[p])))
                        return 1;
                }
                if (first)
                    for (int i = 0; i < r->n_units; i++) {
                        unit_t *u = &r->units[i];
                        if (u->n_out)
                            memcpy(u->record + k * u->n_out, u->buf[p],
                                   sizeof(double) * (size_t)u->n_out);
                    }
                /* b: Gauss-Seidel steps */
                for (int o = 0; o < r->n_step; o++) {
                    int i = r->step_order[o];
                    unit_t *u = &r->units[i];
                    if (!u->inputs_set) {
                        gather(r, u, g, u_now, p, 1);
                        if (u->n_in && FMI(r, i, CALL_SET, t,
                                             u->set_real(u->component, u->in_vr,
                                                         (size_t)u->n_in, u->iv)))
                            return 1;
                        if (first && u->late && FMI(r, i, CALL_GET, t,
                                u->get_real(u->component, u->out_vr, (size_t)u->n_out,
                                            u->record + k * u->n_out)))
                            return 1;
                    }
                    if (FMI(r, i, CALL_STEP, t, u->do_step(u->component, t, h, 1)))
                        return 1;
                    if (u->reeval) {
                        for (int j = 0; j < u->n_links; j++) {
                            const link_t *l = &u->links[j];
                            if (l->before)
                                u->iv[l->input] = l->factor
                                    * r->units[l->source].buf[q][l->output] + l->offset;
                        }
                        if (FMI(r, i, CALL_SET, t + h,
                                  u->set_real(u->component, u->in_vr, (size_t)u->n_in, u->iv)))
                            return 1;
                    }
                    if (u->n_out && FMI(r, i, CALL_GET, t + h,
                                          u->get_real(u->component, u->out_vr,
                                                      (size_t)u->n_out, u->buf[q])))
                        return 1;
                }
                p = q;
                first = 0;
            }
            t_seg += r->seg_h[s];
        }
        r->done = k + 1;
        if (row_bad(r, k)) {
            r->diverged_at = k;
            return 0;
        }
    }
    return 0;
}
