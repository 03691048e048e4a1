/* daqp_split.c: times DAQP's two halves of a hot-started QP separately, in C.
 *
 * Why: DAQP's Python `Model.update(f, bupper, blower)` forms the LDP of the new QP
 * (v = R^-T f, d = b + M v: n^2/2 + m n multiply-adds) *outside* the timer that
 * `Model.solve()` reports (`info["solve_time"]` times only `daqp_ldp` and the recovery of
 * x). The shared harness takes that solve time as DAQP's time per QP, while our active set
 * times the whole QP (including its H^-1 g and the constraint check). This shim replays the
 * same QP sequence through the C API the binding uses (setup_daqp, daqp_update_ldp,
 * daqp_solve) with a monotonic clock around each half, so both can be reported.
 *
 * Benchmark-only: built against the DAQP sources of the pip sdist with the binding's flags
 * (see daqp_split.py); never a dependency of the project. */
#include <stdlib.h>
#include <time.h>
#include "api.h"
#include "utils.h"
#include "types.h"
#include "constants.h"

static double now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* Replays nqp QPs (n variables, ms = n simple bounds, mg general rows; H n x n and A mg x n
 * row-major; f, bu, bl one row per QP of length n, n + mg, n + mg) reps times from a fresh
 * workspace. Per replay and QP: t_upd (daqp_update_ldp of f and the bounds; 0 for QP 0, set
 * up instead), t_sol (daqp_solve); on the first replay x, iterations and exit flags.
 * Returns 0, or the negative setup flag. */
int run_sequence(int n, int mg, int nqp, int reps, const double *H, const double *A,
                 const double *f, const double *bu, const double *bl, double *t_upd,
                 double *t_sol, double *x_out, int *iters, int *flags)
{
    int m = n + mg, rep, k, i;
    int *sense = calloc((size_t)m, sizeof(int));
    double *x = malloc((size_t)n * sizeof(double));
    double *lam = malloc((size_t)m * sizeof(double));
    for (rep = 0; rep < reps; ++rep) {
        DAQPWorkspace work = {0};
        DAQPProblem qp = {n, m, n, (double *)H, (double *)f, (double *)A, (double *)bu,
                          (double *)bl, sense, NULL, 0, 0};
        double t0 = now(), t1;
        int flag;
        for (i = 0; i < m; ++i) sense[i] = 0;
        flag = setup_daqp(&qp, &work, NULL);
        t1 = now();
        if (flag < 0) {
            free(sense); free(x); free(lam);
            return flag;
        }
        for (k = 0; k < nqp; ++k) {
            DAQPResult res = {x, lam, 0, 0, 0, 0, 0, 0, 0};
            double ta, tb, tc;
            if (k > 0) {
                qp.f = (double *)f + (size_t)k * n;
                qp.bupper = (double *)bu + (size_t)k * m;
                qp.blower = (double *)bl + (size_t)k * m;
                ta = now();
                daqp_update_ldp(DAQP_UPDATE_v + DAQP_UPDATE_d, &work, &qp);
                tb = now();
            } else {
                ta = t0;
                tb = t1;
            }
            daqp_solve(&res, &work);
            tc = now();
            t_upd[(size_t)rep * nqp + k] = tb - ta;
            t_sol[(size_t)rep * nqp + k] = tc - tb;
            if (rep == 0) {
                for (i = 0; i < n; ++i) x_out[(size_t)k * n + i] = x[i];
                iters[k] = res.iter;
                flags[k] = res.exitflag;
            }
        }
        free_daqp_workspace(&work);
        free_daqp_ldp(&work);
    }
    free(sense); free(x); free(lam);
    return 0;
}
