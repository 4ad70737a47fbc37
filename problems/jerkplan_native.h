/* jerkplan's C API: every function the Python side calls, its status codes and its workspace
 * sizes, in one place.
 *
 * problems/native_api.py mirrors this file for ctypes (tests/test_native_api.py parses it and
 * checks every constant and prototype against the mirror), and problems/native.py builds each
 * source with this directory on the include path, at install time (setup.py) or, when the
 * installed library is missing or stale, at run time into a verified cache.
 *
 * Conventions: sizes and indices are `long`; arrays are caller-allocated and contiguous; no
 * function keeps state between calls or allocates memory it does not free before returning.
 */
#ifndef JERKPLAN_NATIVE_H
#define JERKPLAN_NATIVE_H

#include <math.h>

/* Bumped whenever a prototype, a status code or a workspace size changes. */
#define JP_API_VERSION 6

/* Status codes of the solvers: a return value >= 0 is the iteration count of a success. */
#define JP_ITERATION_LIMIT (-1)  /* both: the iteration limit was reached */
#define JP_INFEASIBLE (-2)       /* simplex: a dual ray that passes the Farkas check */
#define JP_SINGULAR (-3)         /* simplex: a numerically singular basis, or no pivot */
#define JP_INVALID_INPUT (-4)    /* both: a row outside the columns, n < 1 or m < 0 */
#define JP_NO_COLD_START (-5)    /* simplex: a cost pushes a column to an infinite bound */
#define JP_GAP_NOT_CERTIFIED (-6) /* simplex: the dual bound does not certify the gap */
#define JP_RAY_NOT_PROVEN (-7)   /* simplex: an unbounded ray the Farkas check refutes */
#define JP_NO_DIRECTION (-8)     /* ipm: the iterates diverge or no Newton direction is left */
#define JP_TIME_LIMIT (-9)       /* both: the wall-clock limit (time_limit > 0, seconds) was reached */

/* Sides of a simplex constraint (the `side` array): not in the basis, at its lower bound, at
 * its upper bound, or fixed (equal bounds). */
#define JP_SIDE_NONE 0
#define JP_SIDE_L 1
#define JP_SIDE_U (-1)
#define JP_SIDE_E 2

/* The problem's dimensions: n columns, m rows of at most three consecutive columns each (row
 * k: columns start[k] .. start[k] + 2, coefficients coef[3k .. 3k + 2], zero past column
 * n - 1). Both solvers lay their workspace out from it. */
typedef struct {
    long n, m;
} jp_dims;

/* Is every row inside the columns (0 <= start[k], start[k] + t < n wherever coef[3k + t] != 0,
 * start[k] < n for an empty row), n >= 1 and m >= 0? The solvers' indexing relies on it. */
static inline int jp_rows_valid(long n, long m, const long *start, const double *coef)
{
    if (n < 1 || m < 0) return 0;
    for (long k = 0; k < m; ++k) {
        if (start[k] < 0 || start[k] >= n) return 0;
        for (int t = 1; t < 3; ++t)
            if (coef[3 * k + t] != 0.0 && start[k] + t >= n) return 0;
    }
    return 1;
}

/* The kernels' min and max, which must give the bits of their Python and numpy references:
 * Python's min(x, y) is x unless y < x, max(x, y) is x unless y > x (so which operand a NaN or
 * a signed zero gives follows Python); np.minimum of two numbers propagates a NaN, the first
 * one if both are. */
#define PY_MIN(x, y) ((y) < (x) ? (y) : (x))
#define PY_MAX(x, y) ((y) > (x) ? (y) : (x))

static inline double np_minimum(double x, double y)
{
    if (isnan(x)) return x;
    if (isnan(y)) return y;
    return y < x ? y : x;
}

/* ---- banded_simplex.c: a dual simplex for  min c'x  s.t.  lr <= M x <= ur, lx <= x <= ux ---- */

/* Sizes of the work arrays: doubles and longs. */
long banded_dual_simplex_work(long n, long m);
long banded_dual_simplex_iwork(long n, long m);

/* Returns the iterations (>= 0) when optimal, else a JP_* code; see banded_simplex.c. */
long banded_dual_simplex(long n, long m, const long *start, const double *coef, const double *cost,
                         const double *lr, const double *ur, const double *lx, const double *ux, long max_iter,
                         double tol, double gap_tol, double time_limit, long *basis, signed char *side, double *x_out,
                         double *cert_out, double *work, long *iwork, long *flags);

/* Test entry points of its routines (tests/test_banded_simplex_routines.py). */
long jp_simplex_ratio_test(long rlo, long rhi, const long *W, const signed char *side, const double *rho,
                           const double *y, long s, double dtol, double *step);
long jp_simplex_factor_solve(long n, long m, const long *start, const double *coef, const long *W1,
                             const long *W2, double *v, long vlo, long vhi, double *w, long wlo, long whi,
                             double *work, long *iwork);
long jp_simplex_farkas(long n, long m, const long *start, const double *coef, const double *lr, const double *ur,
                       const double *lx, const double *ux, const long *W, long q, long s, double tol,
                       double *work, long *iwork);

/* For slp's sequence of LPs (formulations/slp.py): one problem's grid (9 rows of n - 1 doubles)
 * and row bounds, its tangent jerk rows at the iterate b, written into the simplex's coefficient
 * and row-bound tables in place, and an LP's point x moved onto its bounds (b), its
 * accelerations (a) and its exact jerk's excess (returned); see banded_simplex.c. */
void jp_slp_setup(long n, const double *s, const double *j_max, const double *j_min, const double *lb_a,
                  const double *ub_a, const double *lb_b, const double *ub_b, const double *v_f, long free_end,
                  double *grid, double *ubx0, double *lbg0, double *ubg0, double *lbg, double *ubg);
void jp_slp_tangents(long n, const double *grid, const double *b, double b_floor, long free_end, double end_hi,
                     double end_lo, const long *pos, const double *base, double *coef, const double *g_up,
                     double *ur_up, const double *g_lo, double *lr_lo);
double jp_slp_iterate(long n, const double *grid, const double *x, const double *lx, const double *ux, double tol,
                      double a0, long free_end, double a_lo_end, double a_hi_end, double *b, double *a);

/* ---- banded_ipm.c: an interior point for LPs and convex QPs of the same structure ---- */

/* Sizes of the work arrays: doubles and flag bytes. */
long banded_lp_ipm_work(long n, long m);
long banded_lp_ipm_flags(long n, long m);

/* Returns the iterations (>= 0) on convergence, else a JP_* code; see banded_ipm.c. */
long banded_lp_ipm(long n, long m, const long *start, const double *coef, const double *border, const double *c,
                   const double *h0, const double *h1, const double *h2, const double *wsoft, long loose,
                   const double *lr, const double *ur, const double *lx, const double *ux,
                   long max_iter, double tol, double gap_tol, double time_limit, double *x, double *y, double *cert_out,
                   double *work, unsigned char *flags);

/* Test entry point of its banded Cholesky: solves (H + diag(sx) + M' diag(ss) M) x = r in place
 * (fixed columns: identity rows), in double or (extended != 0) the solver's extended precision;
 * 0, or JP_INVALID_INPUT / JP_NO_DIRECTION (out of memory). border (may be NULL): each row's
 * coefficient on the last column, the band then within the columns 0 .. n - 2 (banded_ipm.c). */
long jp_ipm_normal_solve(long n, long m, const long *start, const double *coef, const double *border,
                         const double *sx, const double *ss, const unsigned char *fixed, const double *h0,
                         const double *h1, const double *h2, double *r, long extended);

/* ---- problems/jerk_kernel.c: the jerk filter's forward and backward passes, and its merge's
 * rollout (the first point after start where it ends above v, or -1; settle: n of workspace) ---- */
void jerk_passes(long n, const double *ds, const double *v_lim, double v0, double a0, const double *a_min,
                 const double *a_max, const double *j_min, const double *j_max, const double *rest_fw,
                 const double *rest_bw, double *v_fw, double *a_fw, double *v_bw, double *a_bw);
long jerk_overrun(long n, const double *ds, const double *v, const double *a_min, const double *j_min,
                  long start, double b, double a, double tol_b, double *settle);
/* the braking envelope (b, a) of n points from b[0] = b0, a[0] = a0 (the jerk term where jerk != 0) */
void jerk_braking_envelope(long n, const double *ds, double b0, double a0, const double *a_min,
                           const double *j_min, long jerk, double *b, double *a);
/* and the safe obstacle model's earliest arrival times t (n): the forward pass met with v_lim */
void jerk_earliest_times(long n, const double *ds, const double *v_lim, double v0, double a0,
                         const double *a_max, const double *j_max, const double *rest_fw, double *t);

/* ---- problems/obstacle_kernel.c: the velocity-limit filter's reference loop, the arrival times
 * of a profile and the filter's rule along given times (the safe obstacle model) ---- */
void obstacle_filter(long n, const double *s, const double *v_road, long m, const double *s_in,
                     const double *t_in, const double *t_out, const double *s_out, const double *vo,
                     double d_alpha, double d_beta, double *v_hat, double *t, long *relevant, double *ev);
void plan_times(long n, const double *s, const double *v, double *t);
void obstacle_along(long n, const double *s, const double *t, long m, const double *s_in,
                    const double *t_in, const double *t_out, const double *s_out, const double *vo,
                    const double *relevant, double d_alpha, double d_beta, double *v_hat, double *ev);

#endif
