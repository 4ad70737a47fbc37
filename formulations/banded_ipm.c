/* A primal-dual interior-point method (Mehrotra predictor-corrector) for linear programs and
 * convex quadratic programs
 *
 *     min c'x + x'Hx / 2 + sum_k ws_k dist((M x)_k, [lr_k, ur_k])   s.t.   lx <= x <= ux,
 *
 * whose rows each touch at most three consecutive columns (row k: columns start[k] ..
 * start[k] + 2, coefficients coef[3k .. 3k+2]). Rows with ws_k = 0 (or ws == NULL) are hard,
 * lr_k <= (M x)_k <= ur_k; rows with ws_k > 0 are soft: their violation costs ws_k per unit (an
 * L1 penalty: lp_soft's elastic rows). The filtered LP in b alone is of this form (first and
 * second differences of b), and H, when given, is pentadiagonal too (the QP's pseudo-jerk
 * penalty in b), so the normal equations (H + Sx + M' Ss M) dx = r are pentadiagonal and each
 * iteration is a banded Cholesky factorisation: O(n) work.
 *
 * Row activities s are variables tied by M x - s = 0 (allowed to be violated until
 * convergence: an infeasible-start method), so x and s only need to be strictly inside their
 * bounds. A soft row has two slack columns of its own, M x - s - p + q = 0 with p, q >= 0 at
 * cost ws_k (p where ur_k is finite, q where lr_k is finite); they touch that one row only, so
 * eliminating them per iteration just puts them in series with s in that row's barrier weight,
 * 1 / Ss_k = 1 / Ss_s + p / z_p + q / z_q, and the band is that of the hard problem. Infinite
 * bounds are given as +-HUGE_VAL; columns with lx == ux are fixed (no barrier, dx = 0); rows
 * with lr == ur are not supported (the caller eliminates them).
 *
 * border (may be NULL): one more coefficient per row, border[k], on the last column n - 1,
 * every row's other columns then within 0 .. n - 2. qp_linf's bound psi >= |pseudo-jerk_i| is
 * such a column: it couples every row, so the normal equations are an arrowhead (pentadiagonal
 * plus a dense last row and column), factored with the border last: still O(n) per iteration
 * (see BANDED_CHOLESKY).
 *
 * Converged means: the hard rows and bounds hold to tol (relative to the size of the bounds)
 * and a dual bound certifies the objective (with the soft rows' penalty at x itself, free
 * below the rounding of a row's value: 8 ulps of its terms) within
 * gap_tol (relative to 1 + |objective|) of the optimum; see the loop. Returns the iteration
 * count (>= 0) on convergence, else a status code of jerkplan_native.h: JP_ITERATION_LIMIT,
 * JP_TIME_LIMIT (time_limit > 0 wall-clock seconds passed, checked before every iteration),
 * JP_NO_DIRECTION when the iterates diverge or no direction is left (infeasible or unbounded
 * problems, or a gap the rounding errors do not let the dual bound close), JP_INVALID_INPUT
 * for a row outside the columns. On return x holds the last iterate, y the row
 * multipliers and cert_out[0..2] the certified gap (objective - D), the size of the
 * objective's terms it is relative to, and the objective itself (of the last point judged).
 * loose: start the soft rows' slacks at 1 instead of 1 / ws_k (rows expected to be violated).
 *
 * Layout: layout() points every array of the workspace (struct Ipm) into work and flags from
 * the dimensions alone; an iteration is measure() (residuals, objective), lagrangian_bound()
 * (the certificate), weights_and_factor() (barrier weights, banded Cholesky), then for the
 * predictor and the corrector direction() and step_lengths(), and take_step().
 */
#define _POSIX_C_SOURCE 200809L /* clock_gettime under -std=c99 */
#include <time.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "jerkplan_native.h"

/* Wall-clock seconds since an arbitrary origin (CLOCK_MONOTONIC) for time_limit: read once per
 * iteration, ~20 ns against an iteration's microseconds. */
static double jp_wall_seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

#define ETA 0.995 /* fraction of the step to the boundary */

/* Near the optimum the normal equations are solved in extended precision where the C compiler
 * has it (x87's 64-bit mantissa): there the barrier weights of active rows reach ~1e12 and the
 * rows are second differences of b with coefficients ~v / ds^2, so the step of the row
 * multipliers, dy = Ss (-rp - M dx), magnifies the rounding of dx in double precision into a
 * dual residual (~1e-6 at N = 3000 on a 30 m road) that keeps the dual bound from closing the
 * gap; 11 more bits push that wall to N = 10 000 .. 12 000 there (and take the LP's N = 3000
 * and 10 000 from "failed" to certified). It costs ~30 % per iteration, so it is switched on only once
 * the dual residual stalls near the optimum. Elsewhere (long double == double, or a slow
 * software quad) this is plain double. */
#include <float.h>
#if LDBL_MANT_DIG == 64
typedef long double real;
#define SQRT sqrtl
#else
typedef double real;
#define SQRT sqrt
#endif

/* Rows of at most three consecutive columns and, where border != NULL, one more coefficient
 * each on the last column n - 1, the border column (qp_linf's bound psi, in every row); the
 * band then lies in the columns 0 .. n - 2. */
typedef struct {
    long n, m;
    const long *start;
    const double *coef;
    const double *border;
} Rows;

/* out = M v, for vectors in the precision T: double (mul) and the solve's (mul_r) */
#define ROW_PRODUCT(NAME, T)                                   \
    static void NAME(const Rows *R, const T *v, T *out)        \
    {                                                          \
        for (long k = 0; k < R->m; ++k) {                      \
            const long j = R->start[k];                        \
            const double *c = R->coef + 3 * k;                 \
            T acc = c[0] * v[j];                               \
            if (c[1] != 0.0) acc += c[1] * v[j + 1];           \
            if (c[2] != 0.0) acc += c[2] * v[j + 2];           \
            if (R->border != NULL) acc += R->border[k] * v[R->n - 1]; \
            out[k] = acc;                                      \
        }                                                      \
    }
ROW_PRODUCT(mul, double)
ROW_PRODUCT(mul_r, real)

/* out = M' v */
static void mul_t(const Rows *R, const double *v, double *out)
{
    memset(out, 0, sizeof(double) * (size_t)R->n);
    for (long k = 0; k < R->m; ++k) {
        const long j = R->start[k];
        const double *c = R->coef + 3 * k;
        out[j] += c[0] * v[k];
        if (c[1] != 0.0) out[j + 1] += c[1] * v[k];
        if (c[2] != 0.0) out[j + 2] += c[2] * v[k];
        if (R->border != NULL) out[R->n - 1] += R->border[k] * v[k];
    }
}

/* Banded Cholesky of N = H + diag(sx) + M' diag(ss) M, stored as d (diagonal), e1 (j, j-1), e2 (j, j-2),
 * overwritten by the factor L (d: its diagonal). Fixed columns become identity rows. And the solve
 * L L' x = r. Both in the precision T: extended near the optimum, double far from it (one body).
 *
 * With a border column (R->border, column n - 1 in every row) N is an arrowhead,
 *     N = [B u; u' delta],  B pentadiagonal (the band, columns 0 .. n - 2),
 * and so is its Cholesky factor, ordered with the border last:
 *     L = [L_B 0; l' lambda],  L_B L_B' = B,  L_B l = u,  lambda^2 = delta - l'l,
 * one forward solve more per factorisation and a dot product and an axpy more per solve, O(n)
 * like the band itself (l is used only then; NULL otherwise). H may couple the border column
 * with its two neighbours (h1[n-1], h2[n-1]): they are entries of u. */
#define BANDED_CHOLESKY(FACTOR, BACK, T, SQRT_T)                                                   \
static void FACTOR(const Rows *R, const double *sx, const double *ss, const unsigned char *fixed,  \
                   const double *h0, const double *h1, const double *h2, T *d, T *e1, T *e2, T *l) \
{                                                                                                  \
    const long n = R->n, nb = R->border != NULL ? n - 1 : n; /* nb: the band's columns */          \
    for (long j = 0; j < n; ++j) { /* H + Sx, then + M' Ss M */                                    \
        d[j] = sx[j] + h0[j];                                                                      \
        e1[j] = h1[j];                                                                             \
        e2[j] = h2[j];                                                                             \
    }                                                                                              \
    if (nb < n) { /* u in l: H's coupling of the border column, then the rows' */                  \
        for (long j = 0; j < n; ++j) l[j] = 0.0;                                                   \
        if (nb >= 1) l[nb - 1] = e1[nb];                                                           \
        if (nb >= 2) l[nb - 2] = e2[nb];                                                           \
        e1[nb] = e2[nb] = 0.0;                                                                     \
    }                                                                                              \
    for (long k = 0; k < R->m; ++k) {                                                              \
        const long j = R->start[k];                                                                \
        const double *c = R->coef + 3 * k;                                                         \
        const T w = ss[k];                                                                         \
        d[j] += w * c[0] * c[0];                                                                   \
        if (c[1] != 0.0) {                                                                         \
            d[j + 1] += w * c[1] * c[1];                                                           \
            e1[j + 1] += w * c[1] * c[0];                                                          \
        }                                                                                          \
        if (c[2] != 0.0) {                                                                         \
            d[j + 2] += w * c[2] * c[2];                                                           \
            e1[j + 2] += w * c[2] * c[1];                                                          \
            e2[j + 2] += w * c[2] * c[0];                                                          \
        }                                                                                          \
        if (nb < n && R->border[k] != 0.0) {                                                       \
            const T wb = w * R->border[k];                                                         \
            d[nb] += wb * R->border[k];                                                            \
            l[j] += wb * c[0];                                                                     \
            if (c[1] != 0.0) l[j + 1] += wb * c[1];                                                \
            if (c[2] != 0.0) l[j + 2] += wb * c[2];                                                \
        }                                                                                          \
    }                                                                                              \
    for (long j = 0; j < n; ++j)                                                                   \
        if (fixed[j]) {                                                                            \
            d[j] = 1.0;                                                                            \
            e1[j] = 0.0;                                                                           \
            e2[j] = 0.0;                                                                           \
            if (j + 1 < nb) e1[j + 1] = 0.0;                                                       \
            if (j + 2 < nb) e2[j + 2] = 0.0;                                                       \
            if (nb < n) {                                                                          \
                if (j < nb) l[j] = 0.0;                                                            \
                else for (long i = 0; i < n; ++i) l[i] = 0.0;                                      \
            }                                                                                      \
        }                                                                                          \
    T dmax = 0.0;                                                                                  \
    for (long j = 0; j < n; ++j)                                                                   \
        if (d[j] > dmax) dmax = d[j];                                                              \
    const T tiny = 1e-30 * (dmax > 1.0 ? dmax : 1.0);                                              \
    /* d becomes the inverse of L's diagonal: one division per column, the rest multiplies */      \
    for (long j = 0; j < nb; ++j) {                                                                \
        T l2 = 0.0, l1 = 0.0;                                                                      \
        if (j >= 2) l2 = e2[j] * d[j - 2];                                                         \
        if (j >= 1) l1 = (e1[j] - (j >= 2 ? l2 * e1[j - 1] : 0.0)) * d[j - 1];                     \
        T piv = d[j] - l1 * l1 - l2 * l2;                                                          \
        /* a tiny pivot (a direction with no curvature left): skip it, as LP interior-point        \
         * codes do, instead of dividing by almost nothing */                                      \
        d[j] = piv > tiny ? 1.0 / SQRT_T(piv) : 1e-64;                                             \
        e1[j] = l1;                                                                                \
        e2[j] = l2;                                                                                \
        if (nb < n) { /* L_B l = u, one entry per column as soon as its row of L_B is known */     \
            T v = l[j];                                                                            \
            if (j >= 1) v -= l1 * l[j - 1];                                                        \
            if (j >= 2) v -= l2 * l[j - 2];                                                        \
            l[j] = v * d[j];                                                                       \
        }                                                                                          \
    }                                                                                              \
    if (nb < n) {                                                                                  \
        T piv = d[nb];                                                                             \
        for (long j = 0; j < nb; ++j) piv -= l[j] * l[j];                                          \
        d[nb] = piv > tiny ? 1.0 / SQRT_T(piv) : 1e-64;                                            \
    }                                                                                              \
}                                                                                                  \
                                                                                                   \
/* Solve L L' x = r in place (d holds the inverse of L's diagonal; nb < n: the border's l). */    \
static void BACK(long n, long nb, const T *d, const T *e1, const T *e2, const T *l, T *r)          \
{                                                                                                  \
    for (long j = 0; j < nb; ++j) {                                                                \
        T v = r[j];                                                                                \
        if (j >= 1) v -= e1[j] * r[j - 1];                                                         \
        if (j >= 2) v -= e2[j] * r[j - 2];                                                         \
        r[j] = v * d[j];                                                                           \
    }                                                                                              \
    T xb = 0.0; /* the border's entry of x */                                                      \
    if (nb < n) {                                                                                  \
        T v = r[nb];                                                                               \
        for (long j = 0; j < nb; ++j) v -= l[j] * r[j];                                            \
        xb = v * d[nb] * d[nb];                                                                    \
        r[nb] = xb;                                                                                \
    }                                                                                              \
    for (long j = nb - 1; j >= 0; --j) {                                                           \
        T v = r[j];                                                                                \
        if (j + 1 < nb) v -= e1[j + 1] * r[j + 1];                                                 \
        if (j + 2 < nb) v -= e2[j + 2] * r[j + 2];                                                 \
        if (nb < n) v -= l[j] * xb;                                                                \
        r[j] = v * d[j];                                                                           \
    }                                                                                              \
}                                                                                                 

BANDED_CHOLESKY(factor, back, real, SQRT)
BANDED_CHOLESKY(factor_d, back_d, double, sqrt)

/* Largest step in [0, 1] keeping v + a dv >= 0 where mask, for the entries of v. */
static double max_step(long len, const double *v, const double *dv, const unsigned char *mask, double a)
{
    for (long i = 0; i < len; ++i)
        if (mask[i] && dv[i] * a < -v[i]) /* divide only where the bound is binding */
            a = -v[i] / dv[i];
    return a;
}

/* grad = c + H x for the banded symmetric H (h0 diagonal, h1[j] = H[j][j-1], h2[j] = H[j][j-2]) */
static void hess_mul(long n, const double *h0, const double *h1, const double *h2, const double *x, double *out)
{
    for (long j = 0; j < n; ++j) {
        double v = h0[j] * x[j];
        if (j >= 1) v += h1[j] * x[j - 1];
        if (j >= 2) v += h2[j] * x[j - 2];
        if (j + 1 < n) v += h1[j + 1] * x[j + 1];
        if (j + 2 < n) v += h2[j + 2] * x[j + 2];
        out[j] = v;
    }
}

/* min of u x + w dist(a x, [lo, hi]) over lx <= x <= ux (a != 0; -HUGE_VAL if unbounded): the
 * Lagrangian term of a column together with the one soft row on it that is kept, not relaxed.
 * Convex and piecewise linear, so the minimum is at a box end or a kink, unless a slope towards
 * an infinite end of the box descends. */
static double soft_column_min(double u, double lx, double ux, double a, double lo, double hi, double w)
{
    const double aa = fabs(a);
    /* slopes towards +inf and -inf in x: the penalty grows where the row's bound on that side is finite */
    const int up_finite = a > 0.0 ? isfinite(hi) : isfinite(lo), down_finite = a > 0.0 ? isfinite(lo) : isfinite(hi);
    if (!isfinite(ux) && u + (up_finite ? w * aa : 0.0) < 0.0) return -HUGE_VAL;
    if (!isfinite(lx) && u - (down_finite ? w * aa : 0.0) > 0.0) return -HUGE_VAL;
    double cand[4];
    int nc = 0;
    if (isfinite(lx)) cand[nc++] = lx;
    if (isfinite(ux)) cand[nc++] = ux;
    if (isfinite(lo)) cand[nc++] = lo / a;
    if (isfinite(hi)) cand[nc++] = hi / a;
    if (nc == 0) return u == 0.0 ? 0.0 : -HUGE_VAL;
    double best = HUGE_VAL;
    for (int i = 0; i < nc; ++i) {
        double v = cand[i];
        v = v < lx ? lx : (v > ux ? ux : v);
        const double r = a * v;
        const double dist = r < lo ? lo - r : (r > hi ? r - hi : 0.0);
        const double f = u * v + w * dist;
        if (f < best) best = f;
    }
    return best;
}

/* jp_rows_valid, and with a border column a band that ends before it (n >= 2, rows within
 * the columns 0 .. n - 2): the factor's band and its border row must not overlap. */
static int rows_valid(long n, long m, const long *start, const double *coef, const double *border)
{
    return border != NULL ? n >= 2 && jp_rows_valid(n - 1, m, start, coef) : jp_rows_valid(n, m, start, coef);
}

/* The problem as the caller gave it (read only). */
typedef struct {
    Rows R;
    const double *c, *h0, *h1, *h2, *wsoft, *lr, *ur, *lx, *ux;
} Qp;

/* Everything the iterations keep besides x and y, laid out by layout() from the dimensions
 * alone (the size queries and the solver share it, so they cannot disagree). */
typedef struct {
    double *s, *zl, *zu, *wl, *wu;               /* row activities; multipliers of the bounds */
    double *xl, *xu, *sl, *su;                   /* slacks to the bounds, then their reciprocals */
    double *dx, *ds, *dy, *dzl, *dzu, *dwl, *dwu; /* the Newton step */
    double *ax, *axd, *rdx, *rds, *rp;           /* M x and M dx; dual and primal residuals */
    double *sx, *ss, *rhs, *tmp;                 /* barrier weights, right-hand side, scratch */
    double *dxa, *dsa, *dzla, *dzua, *dwla, *dwua; /* the predictor's step */
    double *rhos, *rhox, *iss, *mty, *grad;      /* reduced residuals, 1 / Ss, M'y, c + Hx */
    /* the soft rows' slack columns p (over ur), q (under lr), their multipliers and steps */
    double *p, *q, *zp, *zq, *dp, *dq, *dzp, *dzq, *dpa, *dqa, *dzpa, *dzqa;
    double *rdp, *rdq, *rhop, *rhoq, *rhoe;
    double *absorb;                              /* absorb[j]: the soft row kept on column j, or -1 */
    double *fd, *fe1, *fe2, *fl;                 /* the factor in double (fl: its border row) */
    double *ip, *iq, *cpz, *cqz;                 /* 1/p, 1/q, p/zp, q/zq */
    unsigned char *hxl, *hxu, *fixed, *hsl, *hsu, *hp, *hq, *kept; /* which bounds exist, ... */
    /* the extended-precision solve's arrays: L (d, e1, e2), the right-hand side and M dx
     * (allocated when it is switched on) */
    real *rbuf, *d, *e1, *e2, *l, *rr, *axr;
    int ext;                                     /* the normal equations in extended precision */
    long npairs, nsoft;                          /* complementarity pairs; soft rows */
    long nb;                                     /* the band's columns: n, or n - 1 with a border */
    double scale_b;                              /* the size of the bounds */
} Ipm;

/* Points w's arrays into work and flags (either may be NULL: then only counts) and returns the
 * number of doubles (*nd) and flag bytes (*nf) they take. */
static void layout(const jp_dims *dims, double *work, unsigned char *flags, Ipm *w, long *nd, long *nf)
{
    const long n = dims->n, m = dims->m;
    long od = 0, of = 0;
#define TAKE_D(field, len) (w->field = work != NULL ? work + od : NULL, od += (len))
#define TAKE_F(field, len) (w->field = flags != NULL ? flags + of : NULL, of += (len))
    TAKE_D(s, m), TAKE_D(zl, n), TAKE_D(zu, n), TAKE_D(wl, m), TAKE_D(wu, m);
    TAKE_D(xl, n), TAKE_D(xu, n), TAKE_D(sl, m), TAKE_D(su, m);
    TAKE_D(dx, n), TAKE_D(ds, m), TAKE_D(dy, m), TAKE_D(dzl, n), TAKE_D(dzu, n), TAKE_D(dwl, m), TAKE_D(dwu, m);
    TAKE_D(ax, m), TAKE_D(axd, m), TAKE_D(rdx, n), TAKE_D(rds, m), TAKE_D(rp, m);
    TAKE_D(sx, n), TAKE_D(ss, m), TAKE_D(rhs, n), TAKE_D(tmp, m);
    TAKE_D(dxa, n), TAKE_D(dsa, m), TAKE_D(dzla, n), TAKE_D(dzua, n), TAKE_D(dwla, m), TAKE_D(dwua, m);
    TAKE_D(rhos, m), TAKE_D(rhox, n), TAKE_D(iss, m), TAKE_D(mty, n), TAKE_D(grad, n);
    TAKE_D(p, m), TAKE_D(q, m), TAKE_D(zp, m), TAKE_D(zq, m), TAKE_D(dp, m), TAKE_D(dq, m);
    TAKE_D(dzp, m), TAKE_D(dzq, m), TAKE_D(dpa, m), TAKE_D(dqa, m), TAKE_D(dzpa, m), TAKE_D(dzqa, m);
    TAKE_D(rdp, m), TAKE_D(rdq, m), TAKE_D(rhop, m), TAKE_D(rhoq, m), TAKE_D(rhoe, m);
    TAKE_D(absorb, n), TAKE_D(fd, n), TAKE_D(fe1, n), TAKE_D(fe2, n), TAKE_D(fl, n);
    TAKE_D(ip, m), TAKE_D(iq, m), TAKE_D(cpz, m), TAKE_D(cqz, m);
    TAKE_F(hxl, n), TAKE_F(hxu, n), TAKE_F(fixed, n), TAKE_F(hsl, m), TAKE_F(hsu, m);
    TAKE_F(hp, m), TAKE_F(hq, m), TAKE_F(kept, m);
#undef TAKE_D
#undef TAKE_F
    w->rbuf = w->d = w->e1 = w->e2 = w->l = w->rr = w->axr = NULL;
    w->nb = n;
    w->ext = 0;
    w->npairs = w->nsoft = 0;
    w->scale_b = 1.0;
    *nd = od;
    *nf = of;
}

/* Which bounds exist (fixed columns have none), the complementarity pairs, the size of the
 * bounds, the soft rows, and the soft rows on a single column kept in the dual bound. */
static void classify(const Qp *P, Ipm *w)
{
    const long n = P->R.n, m = P->R.m;
    const long *start = P->R.start;
    const double *coef = P->R.coef, *wsoft = P->wsoft, *lr = P->lr, *ur = P->ur, *lx = P->lx, *ux = P->ux;
    unsigned char *hxl = w->hxl, *hxu = w->hxu, *fixed = w->fixed, *hsl = w->hsl, *hsu = w->hsu;
    unsigned char *hp = w->hp, *hq = w->hq, *kept = w->kept;
    double *absorb = w->absorb;
    long npairs = 0;
    double scale_b = 1.0;
    for (long j = 0; j < n; ++j) {
        fixed[j] = (lx[j] == ux[j]);
        hxl[j] = !fixed[j] && isfinite(lx[j]);
        hxu[j] = !fixed[j] && isfinite(ux[j]);
        npairs += hxl[j] + hxu[j];
        if (isfinite(lx[j]) && fabs(lx[j]) > scale_b) scale_b = fabs(lx[j]);
        if (isfinite(ux[j]) && fabs(ux[j]) > scale_b) scale_b = fabs(ux[j]);
        absorb[j] = -1.0;
    }
    for (long k = 0; k < m; ++k) {
        const int soft = wsoft != NULL && wsoft[k] > 0.0;
        hsl[k] = isfinite(lr[k]);
        hsu[k] = isfinite(ur[k]);
        hp[k] = soft && hsu[k];
        hq[k] = soft && hsl[k];
        npairs += hsl[k] + hsu[k] + hp[k] + hq[k];
        if (hsl[k] && fabs(lr[k]) > scale_b) scale_b = fabs(lr[k]);
        if (hsu[k] && fabs(ur[k]) > scale_b) scale_b = fabs(ur[k]);
        /* a soft row on one column (a soft bound, as lp_soft's b_i <= v_c^2) is kept in the dual
         * bound with its column: relaxed, its multiplier would have to make the column's
         * reduced cost >= 0 exactly, since the column has no upper bound of its own */
        kept[k] = 0;
        const double *ck = coef + 3 * k;
        const int on_border = P->R.border != NULL && P->R.border[k] != 0.0;
        const int nnz = (ck[0] != 0.0) + (ck[1] != 0.0) + (ck[2] != 0.0) + on_border;
        if (soft && nnz == 1) {
            const long j = on_border ? n - 1 : start[k] + (ck[0] != 0.0 ? 0 : (ck[1] != 0.0 ? 1 : 2));
            if (absorb[j] < 0.0) {
                absorb[j] = (double)k; /* exact: k < 2^53 */
                kept[k] = 1;
            }
        }
    }
    if (npairs == 0) npairs = 1;
    long nsoft = 0; /* no soft rows: their loops are skipped (the hard LP's and QP's cost stays as it was) */
    for (long k = 0; k < m; ++k) nsoft += hp[k] || hq[k];
    w->npairs = npairs;
    w->nsoft = nsoft;
    w->scale_b = scale_b;
}

/* The starting point: x in the middle of its bounds (or 1 from a finite one), s = M x pushed
 * inside, y = 0, the bounds' multipliers at 1. */
static void start_point(const Qp *P, Ipm *w, double *x, double *y, long loose)
{
    const long n = P->R.n, m = P->R.m;
    const double *wsoft = P->wsoft, *lr = P->lr, *ur = P->ur, *lx = P->lx, *ux = P->ux;
    const unsigned char *hxl = w->hxl, *hxu = w->hxu, *fixed = w->fixed, *hsl = w->hsl, *hsu = w->hsu;
    const unsigned char *hp = w->hp, *hq = w->hq;
    for (long j = 0; j < n; ++j) {
        if (fixed[j]) x[j] = lx[j];
        else if (hxl[j] && hxu[j]) x[j] = 0.5 * (lx[j] + ux[j]);
        else if (hxl[j]) x[j] = lx[j] + 1.0;
        else if (hxu[j]) x[j] = ux[j] - 1.0;
        else x[j] = 0.0;
    }
    mul(&P->R, x, w->ax);
    for (long k = 0; k < m; ++k) {
        double v = w->ax[k];
        if (hsl[k] && hsu[k]) {
            double lo = lr[k] + 0.25 * (ur[k] - lr[k]), hi = ur[k] - 0.25 * (ur[k] - lr[k]);
            v = v < lo ? lo : (v > hi ? hi : v);
        } else if (hsl[k] && v < lr[k] + 1.0) v = lr[k] + 1.0;
        else if (hsu[k] && v > ur[k] - 1.0) v = ur[k] - 1.0;
        w->s[k] = v;
        y[k] = 0.0;
        w->wl[k] = hsl[k] ? 1.0 : 0.0;
        w->wu[k] = hsu[k] ? 1.0 : 0.0;
        /* a soft row's slacks: multipliers at the weight (y = 0 is dual feasible for them);
         * the slacks at 1 / weight (a row expected to hold: it starts as a hard row would, and
         * the path to an optimum with p = q = 0 is short) or at 1 (``loose``: rows expected to
         * be violated, whose multipliers must travel to -+weight; from 1 / weight that takes
         * 30-40 iterations instead of ~12) */
        w->rdp[k] = w->rdq[k] = w->dp[k] = w->dq[k] = w->dzp[k] = w->dzq[k] = 0.0;
        w->dpa[k] = w->dqa[k] = w->dzpa[k] = w->dzqa[k] = 0.0;
        w->ip[k] = w->iq[k] = w->cpz[k] = w->cqz[k] = 0.0; /* (hard rows keep these at 0) */
        w->p[k] = hp[k] ? (loose ? 1.0 : 1.0 / wsoft[k]) : 0.0;
        w->q[k] = hq[k] ? (loose ? 1.0 : 1.0 / wsoft[k]) : 0.0;
        w->zp[k] = hp[k] ? wsoft[k] : 0.0;
        w->zq[k] = hq[k] ? wsoft[k] : 0.0;
    }
    for (long j = 0; j < n; ++j) {
        w->zl[j] = hxl[j] ? 1.0 : 0.0;
        w->zu[j] = hxu[j] ? 1.0 : 0.0;
    }
}

/* The rounding of row k's value (M x)_k: 8 ulps of its terms, 8 eps sum_t |c_kt x_(j+t)|. Below
 * it a row's residual or violation is no information: a jerk row on a 1e-4 m segment has
 * coefficients ~v / ds^2 ~ 5e7, terms ~2.5e9 with b ~ 25 and so ~5e-7 of rounding (in its
 * own unit, m/s^3), which no step can reduce; asked to hold to tol * scale_b ~ 3e-8, such a
 * row kept the LP from converging although its value was exact to the last bit. */
static double row_rounding(const Rows *R, const double *x, long k)
{
    const long j = R->start[k];
    const double *ck = R->coef + 3 * k;
    double terms = fabs(ck[0] * x[j]);
    if (ck[1] != 0.0) terms += fabs(ck[1] * x[j + 1]);
    if (ck[2] != 0.0) terms += fabs(ck[2] * x[j + 2]);
    if (R->border != NULL) terms += fabs(R->border[k] * x[R->n - 1]);
    return 8.0 * DBL_EPSILON * terms;
}

/* What an iterate is judged by. */
typedef struct {
    double mu;       /* the mean complementarity */
    double res_p;    /* the largest violation of a hard row (M x - s) */
    double res_d;    /* the largest dual residual */
    double pobj;     /* the objective: c'x + x'Hx/2 + the soft rows' penalty at x */
    double pobj_lin; /* its smooth part c'x + x'Hx/2 */
    double gx;       /* grad'x, grad = c + Hx */
    double quad;     /* x'Hx/2 */
} Measures;

/* The slacks, the residuals and the objective of the iterate (x, y, s, ...). */
static Measures measure(const Qp *P, Ipm *w, const double *x, const double *y)
{
    const long n = P->R.n, m = P->R.m, nsoft = w->nsoft;
    const double *c = P->c, *wsoft = P->wsoft, *lr = P->lr, *ur = P->ur, *lx = P->lx, *ux = P->ux;
    const unsigned char *hxl = w->hxl, *hxu = w->hxu, *fixed = w->fixed, *hsl = w->hsl, *hsu = w->hsu;
    const unsigned char *hp = w->hp, *hq = w->hq;
    double *xl = w->xl, *xu = w->xu, *sl = w->sl, *su = w->su, *grad = w->grad, *rdx = w->rdx, *rds = w->rds;
    double *rp = w->rp, *rdp = w->rdp, *rdq = w->rdq, *ax = w->ax, *mty = w->mty;
    const double *s = w->s, *zl = w->zl, *zu = w->zu, *wl = w->wl, *wu = w->wu;
    const double *p = w->p, *q = w->q, *zp = w->zp, *zq = w->zq;
    double mu = 0.0;
    for (long j = 0; j < n; ++j) {
        xl[j] = hxl[j] ? x[j] - lx[j] : 1.0;
        xu[j] = hxu[j] ? ux[j] - x[j] : 1.0;
        mu += (hxl[j] ? xl[j] * zl[j] : 0.0) + (hxu[j] ? xu[j] * zu[j] : 0.0);
    }
    for (long k = 0; k < m; ++k) {
        sl[k] = hsl[k] ? s[k] - lr[k] : 1.0;
        su[k] = hsu[k] ? ur[k] - s[k] : 1.0;
        mu += (hsl[k] ? sl[k] * wl[k] : 0.0) + (hsu[k] ? su[k] * wu[k] : 0.0);
    }
    for (long k = 0; k < m && nsoft; ++k) mu += p[k] * zp[k] + q[k] * zq[k]; /* 0 for hard rows */
    mu /= (double)w->npairs;
    mul(&P->R, x, ax);
    mul_t(&P->R, y, mty);
    double res_p = 0.0, res_d = 0.0, pobj = 0.0, gx = 0.0, quad = 0.0, pen = 0.0;
    hess_mul(n, P->h0, P->h1, P->h2, x, grad);
    for (long j = 0; j < n; ++j) {
        quad += 0.5 * grad[j] * x[j];
        pobj += 0.5 * grad[j] * x[j]; /* + c'x below: c'x + x'Hx / 2 */
        grad[j] += c[j];
        gx += grad[j] * x[j];
        rdx[j] = fixed[j] ? 0.0 : grad[j] - mty[j] - zl[j] + zu[j];
        if (fabs(rdx[j]) > res_d) res_d = fabs(rdx[j]);
        pobj += c[j] * x[j];
    }
    for (long k = 0; k < m; ++k) {
        rds[k] = y[k] - wl[k] + wu[k];
        rp[k] = ax[k] - s[k];
        if (fabs(rds[k]) > res_d) res_d = fabs(rds[k]);
        /* hard rows must hold, up to the rounding of their value (see row_rounding) */
        if (!(nsoft && (hp[k] || hq[k])) && fabs(rp[k]) > res_p) {
            const double excess = fabs(rp[k]) - row_rounding(&P->R, x, k);
            if (excess > res_p) res_p = excess;
        }
    }
    for (long k = 0; k < m && nsoft; ++k) {
        if (!(hp[k] || hq[k])) continue;
        rdp[k] = hp[k] ? wsoft[k] + y[k] - zp[k] : 0.0;
        rdq[k] = hq[k] ? wsoft[k] - y[k] - zq[k] : 0.0;
        rp[k] += q[k] - p[k];
        if (fabs(rdp[k]) > res_d) res_d = fabs(rdp[k]);
        if (fabs(rdq[k]) > res_d) res_d = fabs(rdq[k]);
        /* a soft row's penalty is that of x itself (not of the slack iterates, which may
         * exceed it): an upper bound on the objective for any x meeting the hard part. A
         * violation within the rounding of the row's value (8 ulps of its terms) costs
         * nothing: on fine grids that rounding moves a jerk row (terms ~v b / ds^2 ~ 1e7) by
         * ~1e-9, which at weight 1e5 would otherwise add noise of ~1e-4 per row to the
         * objective and keep the bound from certifying it (N = 10 000 on a 30 m road) */
        const double r = ax[k];
        const double viol = hq[k] && r < lr[k] ? lr[k] - r : (hp[k] && r > ur[k] ? r - ur[k] : 0.0);
        if (viol > row_rounding(&P->R, x, k)) pen += wsoft[k] * viol;
    }
    const Measures out = {mu, res_p, res_d, pobj + pen, pobj, gx, quad};
    return out;
}

/* The Lagrangian dual bound of the better of two candidate row multipliers: the iterate y,
 * and w_l - w_u from the rows' bound multipliers (they differ by the dual residual of s);
 * either gives a valid bound (see the loop in banded_lp_ipm). The second is tried only when
 * the first does not already prove the gap. Without the constant pobj_lin - gx (the caller
 * adds it); -HUGE_VAL when neither is finite. */
static double lagrangian_bound(const Qp *P, Ipm *w, const double *y, double pobj, double best_dual, double gap_tol)
{
    const long n = P->R.n, m = P->R.m;
    const long *start = P->R.start;
    const double *coef = P->R.coef, *wsoft = P->wsoft, *lr = P->lr, *ur = P->ur, *lx = P->lx, *ux = P->ux;
    const unsigned char *hxl = w->hxl, *hxu = w->hxu, *fixed = w->fixed, *hsl = w->hsl, *hsu = w->hsu;
    const unsigned char *hp = w->hp, *hq = w->hq, *kept = w->kept;
    const double *wl = w->wl, *wu = w->wu, *grad = w->grad, *mty = w->mty, *absorb = w->absorb;
    double *tmp = w->tmp, *rhs = w->rhs;
    double dual = -HUGE_VAL;
    for (int cand = 0; cand < 2; ++cand) {
        if (cand == 1 && pobj - (dual > best_dual ? dual : best_dual) <= gap_tol * (1.0 + fabs(pobj)))
            break; /* the first candidate proves it already */
        double dv = 0.0;
        int moved = cand; /* the candidate differs from the iterate y: M'y is recomputed */
        for (long k = 0; k < m; ++k) {
            const double v0 = cand ? wl[k] - wu[k] : y[k];
            const double lo = hsu[k] ? (hp[k] ? -wsoft[k] : -HUGE_VAL) : 0.0;
            const double hi = hsl[k] ? (hq[k] ? wsoft[k] : HUGE_VAL) : 0.0;
            const double v = kept[k] ? 0.0 : (v0 < lo ? lo : (v0 > hi ? hi : v0));
            moved |= v != v0;
            tmp[k] = v;
            if (v > 0.0) dv += v * lr[k];
            else if (v < 0.0) dv += v * ur[k];
        }
        if (moved) mul_t(&P->R, tmp, rhs);
        const double *my = moved ? rhs : mty;
        for (long j = 0; j < n && isfinite(dv); ++j) {
            const double u = grad[j] - my[j];
            if (absorb[j] >= 0.0) {
                const long k = (long)absorb[j];
                const double *ck = coef + 3 * k;
                /* (with a border the band ends before it: column n - 1 is the border's) */
                const double a = P->R.border != NULL && j == n - 1 ? P->R.border[k] : ck[j - start[k]];
                dv += soft_column_min(u, lx[j], ux[j], a, lr[k], ur[k], wsoft[k]);
            } else if (fixed[j]) dv += u * lx[j];
            else if (u > 0.0) dv += hxl[j] ? u * lx[j] : -HUGE_VAL;
            else if (u < 0.0) dv += hxu[j] ? u * ux[j] : -HUGE_VAL;
        }
        if (dv > dual) dual = dv;
    }
    return dual;
}

/* From here on the normal equations in extended precision, if the memory is there. */
static void switch_to_extended(Ipm *w, long n, long m)
{
    w->rbuf = malloc(sizeof(real) * (size_t)(5 * n + m + 1));
    if (w->rbuf != NULL) {
        w->ext = 1;
        w->d = w->rbuf, w->e1 = w->d + n, w->e2 = w->e1 + n, w->l = w->e2 + n, w->rr = w->l + n, w->axr = w->rr + n;
    }
}

/* The barrier weights and the factorisation of the normal equations, shared by both
 * directions. From here on the slacks are used through their reciprocals: divisions are the
 * slowest operation of the loops. */
static void weights_and_factor(const Qp *P, Ipm *w)
{
    const long n = P->R.n, m = P->R.m, nsoft = w->nsoft;
    const unsigned char *hxl = w->hxl, *hxu = w->hxu, *hsl = w->hsl, *hsu = w->hsu, *hp = w->hp, *hq = w->hq;
    double *xl = w->xl, *xu = w->xu, *sl = w->sl, *su = w->su, *sx = w->sx, *ss = w->ss, *iss = w->iss;
    double *ip = w->ip, *iq = w->iq, *cpz = w->cpz, *cqz = w->cqz;
    const double *zl = w->zl, *zu = w->zu, *wl = w->wl, *wu = w->wu, *p = w->p, *q = w->q, *zp = w->zp, *zq = w->zq;
    for (long j = 0; j < n; ++j) {
        xl[j] = 1.0 / xl[j];
        xu[j] = 1.0 / xu[j];
        sx[j] = (hxl[j] ? zl[j] * xl[j] : 0.0) + (hxu[j] ? zu[j] * xu[j] : 0.0) + 1e-14;
    }
    for (long k = 0; k < m; ++k) {
        sl[k] = 1.0 / sl[k];
        su[k] = 1.0 / su[k];
        const double ssr = (hsl[k] ? wl[k] * sl[k] : 0.0) + (hsu[k] ? wu[k] * su[k] : 0.0) + 1e-14;
        iss[k] = 1.0 / ssr;
        /* a soft row: s, p and q in series (M x = s + p - q), so their compliances add */
        if (nsoft && (hp[k] || hq[k])) {
            ip[k] = hp[k] ? 1.0 / p[k] : 0.0;
            iq[k] = hq[k] ? 1.0 / q[k] : 0.0;
            cpz[k] = hp[k] ? p[k] / zp[k] : 0.0;
            cqz[k] = hq[k] ? q[k] / zq[k] : 0.0;
            ss[k] = 1.0 / (iss[k] + cpz[k] + cqz[k]);
        } else ss[k] = ssr;
    }
    if (w->ext) factor(&P->R, sx, ss, w->fixed, P->h0, P->h1, P->h2, w->d, w->e1, w->e2, w->l);
    else factor_d(&P->R, sx, ss, w->fixed, P->h0, P->h1, P->h2, w->fd, w->fe1, w->fe2, w->fl);
}

/* The Newton direction of the predictor (pass 0) or of the corrector (pass 1: centred by
 * sigma_mu, with the predictor's second-order terms) into dx, ds, dy, dzl, dzu, dwl, dwu and,
 * for soft rows, dp, dq, dzp, dzq. */
static void direction(const Qp *P, Ipm *w, int pass, double sigma_mu)
{
    const long n = P->R.n, m = P->R.m, nsoft = w->nsoft;
    const unsigned char *hxl = w->hxl, *hxu = w->hxu, *fixed = w->fixed, *hsl = w->hsl, *hsu = w->hsu;
    const unsigned char *hp = w->hp, *hq = w->hq;
    const double *xl = w->xl, *xu = w->xu, *sl = w->sl, *su = w->su, *ss = w->ss, *iss = w->iss;
    const double *zl = w->zl, *zu = w->zu, *wl = w->wl, *wu = w->wu, *zp = w->zp, *zq = w->zq;
    const double *ip = w->ip, *iq = w->iq, *cpz = w->cpz, *cqz = w->cqz, *rdx = w->rdx, *rds = w->rds;
    const double *rdp = w->rdp, *rdq = w->rdq, *rp = w->rp;
    const double *dxa = w->dxa, *dsa = w->dsa, *dzla = w->dzla, *dzua = w->dzua, *dwla = w->dwla, *dwua = w->dwua;
    const double *dpa = w->dpa, *dqa = w->dqa, *dzpa = w->dzpa, *dzqa = w->dzqa;
    double *rhox = w->rhox, *rhos = w->rhos, *rhoe = w->rhoe, *rhop = w->rhop, *rhoq = w->rhoq;
    double *dx = w->dx, *ds = w->ds, *dy = w->dy, *dzl = w->dzl, *dzu = w->dzu, *dwl = w->dwl, *dwu = w->dwu;
    double *dp = w->dp, *dq = w->dq, *dzp = w->dzp, *dzq = w->dzq, *tmp = w->tmp, *rhs = w->rhs;
    /* complementarity residuals rc = slack * mult (+ second-order term) - sigma mu */
    /* rho_x = rdx + rc_xl / xl - rc_xu / xu, rho_s = rds + rc_sl / sl - rc_su / su */
    /* with xl etc. the reciprocals of the slacks, rl / xl_slack = zl - sigma_mu * ixl (+ ...) */
    for (long j = 0; j < n; ++j) {
        double ql = 0.0, qu = 0.0; /* rc / slack */
        if (hxl[j]) ql = zl[j] + (pass ? dxa[j] * dzla[j] - sigma_mu : 0.0) * xl[j];
        if (hxu[j]) qu = zu[j] + (pass ? -dxa[j] * dzua[j] - sigma_mu : 0.0) * xu[j];
        rhox[j] = fixed[j] ? 0.0 : rdx[j] + ql - qu;
        dzl[j] = ql; /* kept for the multiplier steps */
        dzu[j] = qu;
    }
    for (long k = 0; k < m; ++k) {
        double ql = 0.0, qu = 0.0;
        if (hsl[k]) ql = wl[k] + (pass ? dsa[k] * dwla[k] - sigma_mu : 0.0) * sl[k];
        if (hsu[k]) qu = wu[k] + (pass ? -dsa[k] * dwua[k] - sigma_mu : 0.0) * su[k];
        rhos[k] = rds[k] + ql - qu;
        dwl[k] = ql;
        dwu[k] = qu;
        if (!nsoft) continue;
        rhoe[k] = rhos[k];
        if (hp[k] || hq[k]) {
            /* p, q: Dp dp + dy = -rho_p, Dq dq - dy = -rho_q (D = mult / slack); with
             * Ss ds + dy = -rho_s and M dx - ds - dp + dq = -rp this leaves
             * dy = ss (-rp - M dx) - rhoe, ss = 1 / (1/Ss + 1/Dp + 1/Dq) */
            double g = rhos[k] * iss[k];
            if (hp[k]) {
                const double qp = zp[k] + (pass ? dpa[k] * dzpa[k] - sigma_mu : 0.0) * ip[k];
                rhop[k] = rdp[k] + qp;
                dzp[k] = qp;
                g += rhop[k] * cpz[k];
            }
            if (hq[k]) {
                const double qq = zq[k] + (pass ? dqa[k] * dzqa[k] - sigma_mu : 0.0) * iq[k];
                rhoq[k] = rdq[k] + qq;
                dzq[k] = qq;
                g -= rhoq[k] * cqz[k];
            }
            rhoe[k] = ss[k] * g;
        }
    }
    /* (Sx + M' Ss M) dx = -rho_x - M'(Ss rp + rho_s) */
    const double *rho_row = nsoft ? rhoe : rhos; /* rhoe = rhos in hard rows */
    for (long k = 0; k < m; ++k) tmp[k] = ss[k] * rp[k] + rho_row[k];
    mul_t(&P->R, tmp, rhs);
    for (long j = 0; j < n; ++j) rhs[j] = fixed[j] ? 0.0 : -rhox[j] - rhs[j];
    if (w->ext) {
        real *rr = w->rr, *axr = w->axr;
        for (long j = 0; j < n; ++j) rr[j] = rhs[j];
        back(n, w->nb, w->d, w->e1, w->e2, w->l, rr);
        for (long j = 0; j < n; ++j) dx[j] = (double)rr[j];
        mul_r(&P->R, rr, axr); /* M dx before dx is rounded to double */
        for (long k = 0; k < m; ++k) dy[k] = (double)((real)ss[k] * (-rp[k] - axr[k]) - rho_row[k]);
    } else {
        back_d(n, w->nb, w->fd, w->fe1, w->fe2, w->fl, rhs);
        memcpy(dx, rhs, sizeof(double) * (size_t)n);
        mul(&P->R, dx, w->axd);
        for (long k = 0; k < m; ++k) dy[k] = ss[k] * (-rp[k] - w->axd[k]) - rho_row[k];
    }
    /* dy = Ss (-rp - M dx) - rho_s (above),  ds = (-rho_s - dy) / Ss */
    for (long k = 0; k < m; ++k) ds[k] = (-rhos[k] - dy[k]) * iss[k];
    for (long k = 0; k < m && nsoft; ++k) {
        if (hp[k]) {
            dp[k] = -(rhop[k] + dy[k]) * cpz[k];
            dzp[k] = -dzp[k] - zp[k] * dp[k] * ip[k];
        }
        if (hq[k]) {
            dq[k] = (dy[k] - rhoq[k]) * cqz[k];
            dzq[k] = -dzq[k] - zq[k] * dq[k] * iq[k];
        }
    }
    /* multiplier steps from the complementarity rows: dz = (-rc - z dx) / slack */
    for (long j = 0; j < n; ++j) {
        dzl[j] = hxl[j] ? -dzl[j] - zl[j] * dx[j] * xl[j] : 0.0;
        dzu[j] = hxu[j] ? -dzu[j] + zu[j] * dx[j] * xu[j] : 0.0;
    }
    for (long k = 0; k < m; ++k) {
        dwl[k] = hsl[k] ? -dwl[k] - wl[k] * ds[k] * sl[k] : 0.0;
        dwu[k] = hsu[k] ? -dwu[k] + wu[k] * ds[k] * su[k] : 0.0;
    }
}

/* The primal (*ap) and dual (*ad) step lengths in [0, 1] to the boundary: slack + a d(slack)
 * >= 0 (slack = 1 / reciprocal) and mult + a d(mult) >= 0. */
static void step_lengths(const Qp *P, const Ipm *w, double *ap_out, double *ad_out)
{
    const long n = P->R.n, m = P->R.m;
    const unsigned char *hxl = w->hxl, *hxu = w->hxu, *hsl = w->hsl, *hsu = w->hsu;
    const double *dx = w->dx, *ds = w->ds, *xl = w->xl, *xu = w->xu, *sl = w->sl, *su = w->su;
    double ap = 1.0, ad = 1.0;
    for (long j = 0; j < n; ++j) {
        if (hxl[j] && dx[j] * xl[j] * ap < -1.0) ap = -1.0 / (dx[j] * xl[j]);
        if (hxu[j] && dx[j] * xu[j] * ap > 1.0) ap = 1.0 / (dx[j] * xu[j]);
    }
    for (long k = 0; k < m; ++k) {
        if (hsl[k] && ds[k] * sl[k] * ap < -1.0) ap = -1.0 / (ds[k] * sl[k]);
        if (hsu[k] && ds[k] * su[k] * ap > 1.0) ap = 1.0 / (ds[k] * su[k]);
    }
    if (w->nsoft) {
        ap = max_step(m, w->p, w->dp, w->hp, ap);
        ap = max_step(m, w->q, w->dq, w->hq, ap);
        ad = max_step(m, w->zp, w->dzp, w->hp, ad);
        ad = max_step(m, w->zq, w->dzq, w->hq, ad);
    }
    ad = max_step(n, w->zl, w->dzl, hxl, ad);
    ad = max_step(n, w->zu, w->dzu, hxu, ad);
    ad = max_step(m, w->wl, w->dwl, hsl, ad);
    ad = max_step(m, w->wu, w->dwu, hsu, ad);
    *ap_out = ap;
    *ad_out = ad;
}

/* The mean complementarity the predictor's step (ap, ad) would reach (Mehrotra's sigma). */
static double affine_mu(const Qp *P, const Ipm *w, const double *x, double ap, double ad)
{
    const long n = P->R.n, m = P->R.m, nsoft = w->nsoft;
    const double *lr = P->lr, *ur = P->ur, *lx = P->lx, *ux = P->ux;
    const unsigned char *hxl = w->hxl, *hxu = w->hxu, *hsl = w->hsl, *hsu = w->hsu, *hp = w->hp, *hq = w->hq;
    const double *dx = w->dx, *ds = w->ds, *zl = w->zl, *zu = w->zu, *dzl = w->dzl, *dzu = w->dzu;
    const double *s = w->s, *wl = w->wl, *wu = w->wu, *dwl = w->dwl, *dwu = w->dwu;
    double mu_aff = 0.0;
    for (long j = 0; j < n; ++j) {
        if (hxl[j]) mu_aff += (x[j] - lx[j] + ap * dx[j]) * (zl[j] + ad * dzl[j]);
        if (hxu[j]) mu_aff += (ux[j] - x[j] - ap * dx[j]) * (zu[j] + ad * dzu[j]);
    }
    for (long k = 0; k < m; ++k) {
        if (hsl[k]) mu_aff += (s[k] - lr[k] + ap * ds[k]) * (wl[k] + ad * dwl[k]);
        if (hsu[k]) mu_aff += (ur[k] - s[k] - ap * ds[k]) * (wu[k] + ad * dwu[k]);
    }
    for (long k = 0; k < m && nsoft; ++k) {
        if (hp[k]) mu_aff += (w->p[k] + ap * w->dp[k]) * (w->zp[k] + ad * w->dzp[k]);
        if (hq[k]) mu_aff += (w->q[k] + ap * w->dq[k]) * (w->zq[k] + ad * w->dzq[k]);
    }
    mu_aff /= (double)w->npairs;
    return mu_aff;
}

/* The predictor's step, kept for the corrector's second-order terms. */
static void keep_predictor(Ipm *w, long n, long m)
{
    memcpy(w->dxa, w->dx, sizeof(double) * (size_t)n);
    memcpy(w->dsa, w->ds, sizeof(double) * (size_t)m);
    memcpy(w->dzla, w->dzl, sizeof(double) * (size_t)n);
    memcpy(w->dzua, w->dzu, sizeof(double) * (size_t)n);
    memcpy(w->dwla, w->dwl, sizeof(double) * (size_t)m);
    memcpy(w->dwua, w->dwu, sizeof(double) * (size_t)m);
    if (w->nsoft) {
        memcpy(w->dpa, w->dp, sizeof(double) * (size_t)m);
        memcpy(w->dqa, w->dq, sizeof(double) * (size_t)m);
        memcpy(w->dzpa, w->dzp, sizeof(double) * (size_t)m);
        memcpy(w->dzqa, w->dzq, sizeof(double) * (size_t)m);
    }
}

/* Is the step usable: finite everywhere (the sum of all its entries, in this order), ap > 0? */
static int usable(const Ipm *w, long n, long m, double ap, double ad)
{
    double check = ap + ad;
    for (long j = 0; j < n; ++j) check += w->dx[j];
    for (long k = 0; k < m; ++k) check += w->ds[k] + w->dy[k];
    for (long k = 0; k < m && w->nsoft; ++k) check += w->dp[k] + w->dq[k];
    return isfinite(check) && ap > 0.0;
}

/* The corrector's step, staying a little inside the boundary. */
static void take_step(Ipm *w, long n, long m, double *x, double *y, double ap, double ad)
{
    ap = ap * ETA < 1.0 ? ap * ETA : 1.0;
    ad = ad * ETA < 1.0 ? ad * ETA : 1.0;
    for (long j = 0; j < n; ++j) {
        x[j] += ap * w->dx[j];
        w->zl[j] += ad * w->dzl[j];
        w->zu[j] += ad * w->dzu[j];
    }
    for (long k = 0; k < m; ++k) {
        w->s[k] += ap * w->ds[k];
        y[k] += ad * w->dy[k];
        w->wl[k] += ad * w->dwl[k];
        w->wu[k] += ad * w->dwu[k];
    }
    for (long k = 0; k < m && w->nsoft; ++k) {
        w->p[k] += ap * w->dp[k];
        w->q[k] += ap * w->dq[k];
        w->zp[k] += ad * w->dzp[k];
        w->zq[k] += ad * w->dzq[k];
    }
}

long banded_lp_ipm(long n, long m, const long *start, const double *coef, const double *border, const double *c,
                   const double *h0, const double *h1, const double *h2, const double *wsoft, long loose,
                   const double *lr, const double *ur, const double *lx, const double *ux,
                   long max_iter, double tol, double gap_tol, double time_limit, double *x, double *y, double *cert_out,
                   double *work, unsigned char *flags)
{
    /* time_limit > 0: give up with JP_TIME_LIMIT once that many wall-clock seconds have passed */
    const double deadline = time_limit > 0.0 ? jp_wall_seconds() + time_limit : HUGE_VAL;
    cert_out[0] = cert_out[1] = cert_out[2] = NAN;
    if (!rows_valid(n, m, start, coef, border)) return JP_INVALID_INPUT;
    const jp_dims dims = {n, m};
    const Qp P = {{n, m, start, coef, border}, c, h0, h1, h2, wsoft, lr, ur, lx, ux};
    Ipm w;
    long nd, nf;
    layout(&dims, work, flags, &w, &nd, &nf);
    w.nb = border != NULL ? n - 1 : n;
    classify(&P, &w);
    start_point(&P, &w, x, y, loose);

    long ret = JP_ITERATION_LIMIT;
    int last_ok = 0;
    double res_d_prev = HUGE_VAL;
    double best_dual = -HUGE_VAL;
    for (long it = 1; it <= max_iter; ++it) {
        if (deadline != HUGE_VAL && jp_wall_seconds() > deadline) {
            ret = JP_TIME_LIMIT;
            goto done;
        }
        const Measures M = measure(&P, &w, x, y);
#ifdef IPM_DEBUG
        fprintf(stderr, "it %ld mu %.3e res_p %.3e res_d %.3e pobj %.9e\n", it, M.mu, M.res_p, M.res_d, M.pobj);
#endif
        if (!isfinite(M.mu) || !isfinite(M.res_p) || !isfinite(M.res_d) || M.mu > 1e30) {
            ret = JP_NO_DIRECTION;
            goto done;
        }
        /* Converged when a dual bound proves it. For any row multipliers y, relaxing
         * M x = s + p - q gives the lower bound
         *     D(y) = sum_j min(u_j lx_j, u_j ux_j) + sum_k min(y_k lr_k, y_k ur_k),
         * u = c - M'y, minimised over the boxes (weak duality; -inf where a needed bound is
         * infinite), finite in the slacks p, q of a soft row as long as -ws_k <= y_k <= ws_k
         * (their cost is ws_k + y_k and ws_k - y_k), so y is clipped to the range where each
         * row's term is finite (any y gives a valid bound). A soft row on a single column is
         * not relaxed but minimised with its column (soft_column_min). So c'x - D(y) <= tol
         * (1 + |c'x|) with x feasible to tol is a certificate of optimality that does not trust
         * the dual residual, which rounding leaves at 1e-9 .. 1e-4 of the multipliers' size on
         * fine grids once the barrier weights reach ~1e12. */
        /* (only near convergence: far from it the bound is useless and costs a product) */
        const int near = M.res_p <= 1e-6 * w.scale_b && M.mu * (double)w.npairs <= 1e-3 * (1.0 + fabs(M.pobj));
        if (near && M.res_d > 0.5 * res_d_prev && !w.ext) switch_to_extended(&w, n, m); /* the dual residual stalls: rounding */
        res_d_prev = M.res_d;
        double dual = near ? lagrangian_bound(&P, &w, y, M.pobj, best_dual, gap_tol) : -HUGE_VAL;
        /* convexity: f* >= f(x) + min over the feasible set of grad'(x* - x) + penalty(x*), and
         * the LP bound with cost grad bounds that minimum from below (for an LP, grad = c and
         * this is D) */
        if (isfinite(dual)) dual += M.pobj_lin - M.gx;
        if (dual > best_dual) best_dual = dual; /* a bound from any iteration stays valid */
        const double cert = M.pobj - best_dual;
        cert_out[0] = cert;
#ifdef IPM_DEBUG
        fprintf(stderr, "   cert %.3e rel %.3e\n", cert, cert / (1.0 + fabs(M.pobj)));
#endif
        /* the gap relative to the size of the objective's parts (a QP's progress and penalty
         * terms can nearly cancel: relative to their sum it would ask for more digits than
         * either term has) */
        const double size = 1.0 + fabs(M.pobj - M.quad) + fabs(M.quad);
        cert_out[1] = size;
        cert_out[2] = M.pobj;
        if (M.res_p <= tol * w.scale_b && cert <= gap_tol * size) {
            ret = it - 1;
            goto done;
        }
        last_ok = M.res_p <= 10.0 * tol * w.scale_b && cert <= gap_tol * size;

        weights_and_factor(&P, &w);
        double sigma_mu = 0.0;
        for (int pass = 0; pass < 2; ++pass) {
            direction(&P, &w, pass, sigma_mu);
            double ap, ad;
            step_lengths(&P, &w, &ap, &ad);
            if (pass == 0) {
                /* predictor: sigma from the complementarity it would reach (Mehrotra) */
                const double mu_aff = affine_mu(&P, &w, x, ap, ad);
                double ratio = M.mu > 0.0 ? mu_aff / M.mu : 0.0;
                sigma_mu = ratio * ratio * ratio * M.mu;
                keep_predictor(&w, n, m);
                continue;
            }
            if (!usable(&w, n, m, ap, ad)) {
                /* no usable direction left (the barrier weights overflow): stop at the current
                 * point, and say converged only if it nearly meets the criteria */
                ret = last_ok ? it - 1 : JP_NO_DIRECTION;
                goto done;
            }
            take_step(&w, n, m, x, y, ap, ad);
        }
    }
done:
    free(w.rbuf);
    return ret;
}

long banded_lp_ipm_work(long n, long m)
{
    const jp_dims dims = {n, m};
    Ipm w;
    long nd, nf;
    layout(&dims, NULL, NULL, &w, &nd, &nf);
    return nd;
}

long banded_lp_ipm_flags(long n, long m)
{
    const jp_dims dims = {n, m};
    Ipm w;
    long nd, nf;
    layout(&dims, NULL, NULL, &w, &nd, &nf);
    return nf;
}

/* ---- test entry point (jerkplan_native.h): the banded Cholesky alone ---- */
long jp_ipm_normal_solve(long n, long m, const long *start, const double *coef, const double *border,
                         const double *sx, const double *ss, const unsigned char *fixed, const double *h0,
                         const double *h1, const double *h2, double *r, long extended)
{
    if (!rows_valid(n, m, start, coef, border)) return JP_INVALID_INPUT;
    const Rows R = {n, m, start, coef, border};
    const long nb = border != NULL ? n - 1 : n;
    if (extended) {
        real *buf = malloc(sizeof(real) * 5 * (size_t)n);
        if (buf == NULL) return JP_NO_DIRECTION;
        real *d = buf, *e1 = d + n, *e2 = e1 + n, *l = e2 + n, *rr = l + n;
        factor(&R, sx, ss, fixed, h0, h1, h2, d, e1, e2, l);
        for (long j = 0; j < n; ++j) rr[j] = r[j];
        back(n, nb, d, e1, e2, l, rr);
        for (long j = 0; j < n; ++j) r[j] = (double)rr[j];
        free(buf);
    } else {
        double *buf = malloc(sizeof(double) * 4 * (size_t)n);
        if (buf == NULL) return JP_NO_DIRECTION;
        double *d = buf, *e1 = d + n, *e2 = e1 + n, *l = e2 + n;
        factor_d(&R, sx, ss, fixed, h0, h1, h2, d, e1, e2, l);
        back_d(n, nb, d, e1, e2, l, r);
        free(buf);
    }
    return 0;
}
