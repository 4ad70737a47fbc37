/* A dual simplex method (active-set form) for linear programs
 *
 *     min c'x   s.t.   lr <= M x <= ur,   lx <= x <= ux,
 *
 * whose rows each touch at most three consecutive columns (row k: columns start[k] ..
 * start[k] + 2, coefficients coef[3k .. 3k+2]), as the filtered LP in b alone.
 *
 * Constraints are numbered q = 0 .. n-1 for the bounds of x_q and q = n + k for row k. A basis
 * is a set W of n constraints held with equality, each at its lower side (L, multiplier
 * lambda >= 0), its upper side (U, lambda <= 0) or fixed (E, lr == ur or lx == ux: free sign),
 * whose rows a_q form a nonsingular matrix B. Then x = B^-1 beta (beta the bounds held) and
 * c = B' lambda. The dual simplex keeps lambda of the right signs (dual feasible) and moves one
 * violated constraint into W per iteration, the one that first drives a multiplier to zero
 * leaving (Harris's two-pass ratio test), until x violates nothing: then x is optimal.
 *
 * Why it is fast here: sorted by their first nonzero column f, the rows of a nonsingular B
 * satisfy r - 2 <= f(W[r]) <= r (Hall's condition: k rows within k - 1 columns are dependent),
 * so B is banded with two diagonals on each side and its LU factorisation with partial
 * pivoting (LAPACK's dgbtrf scheme) costs O(n). And it is sparse in a useful way: where the
 * plan runs at a limit, B's rows are bounds and the factors decouple, so B^-1 e_r and
 * B^-T a_q have short supports (~35 of 300 entries on the built-in scenarios). An iteration
 * therefore solves only over those supports (the sweeps stop where the values are exactly 0, and
 * the dual ray's also where they fall below RAY_DROP of its largest; the pricing rescans only the
 * blocks of constraints whose activities moved, see BLOCK),
 * updates x and the row activities there, and refactorises from just before the changed
 * rows until the elimination's state is again the old one (exact comparison of snapshots).
 * x and the activities are recomputed from scratch every REFRESH iterations and before
 * optimality is declared, so update rounding never decides the answer.
 *
 * Why it exists: a receding-horizon planner re-solves the LP after a small change of the
 * initial state and limits. The cost and the matrix do not change, so the previous optimal
 * basis stays dual feasible and only a few dual simplex iterations restore primal feasibility.
 * A cold start uses the basis of the bounds (each x_j at the bound its cost pushes it to).
 *
 * Optimal means: every constraint holds to tol (absolute, as HiGHS's primal feasibility
 * tolerance) and the Lagrangian dual bound of the multipliers (clamped to their signs;
 * rounding residuals charged over the box of x) certifies c'x within gap_tol (1 + |c'x|) of
 * the optimum.
 *
 * Returns the iteration count (>= 0) when optimal, else a status code of jerkplan_native.h:
 * JP_ITERATION_LIMIT (max_iter pivots), JP_TIME_LIMIT (time_limit > 0 wall-clock seconds passed,
 * checked before every pivot), JP_INFEASIBLE (no multiplier bounds the dual ray of a violated
 * constraint, and the ray's Farkas certificate checks out in interval sums), JP_SINGULAR (a
 * numerically singular basis), JP_INVALID_INPUT (a row outside the columns), JP_NO_COLD_START
 * (a cost pushes a column towards an infinite bound), JP_GAP_NOT_CERTIFIED, or
 * JP_RAY_NOT_PROVEN (a ray that the ratio test found unbounded does not prove infeasibility in
 * interval sums).
 * basis[0 .. n-1] and side[0 .. n+m-1] are the starting basis on entry (basis[0] < 0: cold)
 * and the final basis on return; flags[0] is set to 1 when a warm start was used.
 * cert_out[0..2]: certified gap, its scale 1 + |c'x|, c'x.
 */
#define _POSIX_C_SOURCE 200809L /* clock_gettime under -std=c99 */
#include <time.h>
#include <math.h>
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

#define SIDE_L JP_SIDE_L
#define SIDE_U JP_SIDE_U
#define SIDE_E JP_SIDE_E
#define REFRESH 50 /* iterations between recomputations of x and the activities */
/* Pricing keeps every constraint's violation score and, per block of BLOCK consecutive
 * constraints, the largest one: a pivot changes the activities of only the ~100 constraints
 * over B^-1 e_r's support, so it rescans the few blocks they fall in and then the block maxima
 * (~40 at N = 300) instead of all n + m constraints (which was a third of the solver's time);
 * most of those scores stay 0, and a block is rescanned only when its largest fell. */
#define BLOCK 32
/* The dual ray's relative drop tolerance (solve_t): 1000 times below the ratio test's pivot
 * tolerance (1e-9 of the ray's largest entry), so no entry it drops could have left the basis;
 * the multipliers it moves by at most 1e-12 of the step are solved afresh for the certificate,
 * and the Farkas check charges the ray's residual, so neither verdict rests on the dropped tails. */
#define RAY_DROP 1e-12

/* Every constraint q as a window of three coefficients w[3q..3q+2] on the columns f[q] ..
 * f[q] + 2 starting at its first nonzero (zeros past column n-1: arrays are padded), with its
 * bounds lo[q], hi[q]. Vectors over columns have n + PAD entries, the padding zero. */
#define PAD 4

typedef struct {
    long n, m, nc;
    const long *f;
    const double *w, *lo, *hi;
    double big; /* the largest coefficient: the scale of a negligible pivot */
} LP;

typedef struct {
    long n;
    double *U;    /* (n + PAD) x 7: row r holds columns r-2 .. r+4 at index c - r + 2 */
    double *L;    /* (n + PAD) x 2: multipliers of step j for rows j+1, j+2 */
    double *inv;  /* 1 / U's diagonal */
    double *S;    /* n x 8: rows j and j+1 (columns j .. j+3) at the start of step j */
    double *ring; /* 3 x 7: the last replaced final rows of U, by position mod 3 */
    long *piv;    /* row swapped with j at step j */
} Factor;

/* The work arrays, laid out by layout() from the dimensions alone: the size queries and the
 * solver take the same pointers, so the two cannot disagree. */
typedef struct {
    double *x, *rho, *d, *y, *res, *beta; /* over columns: n + PAD each, the padding zero */
    double *wv;                           /* 3 (n + m): the constraints' windows */
    double *lo, *hi, *nrm, *lo_t, *hi_t, *act; /* n + m each: bounds, norms, thresholds, activities */
    double *score, *bmax;                 /* n + m: violation per unit norm; per block: its largest */
    long *W, *key, *fc, *byf, *fptr;      /* basis, sort keys, first columns, by first column */
    long *barg, *dirty;                   /* per block: where its largest is (-1: none), blocks to rescan */
    Factor F;
} Work;

/* Points w's arrays into work and iwork (either may be NULL: then only counts) and returns the
 * number of doubles (*nd) and longs (*ni) they take. */
static void layout(const jp_dims *dims, double *work, long *iwork, Work *w, long *nd, long *ni)
{
    const long n = dims->n, np = n + PAD, nc = n + dims->m, nb = (nc + BLOCK - 1) / BLOCK;
    long od = 0, oi = 0;
#define TAKE_D(field, len) (w->field = work != NULL ? work + od : NULL, od += (len))
#define TAKE_L(field, len) (w->field = iwork != NULL ? iwork + oi : NULL, oi += (len))
    TAKE_D(x, np), TAKE_D(rho, np), TAKE_D(d, np), TAKE_D(y, np), TAKE_D(res, np), TAKE_D(beta, np);
    TAKE_D(wv, 3 * nc);
    TAKE_D(lo, nc), TAKE_D(hi, nc), TAKE_D(nrm, nc), TAKE_D(lo_t, nc), TAKE_D(hi_t, nc), TAKE_D(act, nc);
    TAKE_D(F.U, 7 * np), TAKE_D(F.L, 2 * np), TAKE_D(F.inv, np), TAKE_D(F.S, 8 * np), TAKE_D(F.ring, 21);
    TAKE_D(score, nc), TAKE_D(bmax, nb);
    TAKE_L(F.piv, np), TAKE_L(W, np), TAKE_L(key, np), TAKE_L(fc, nc), TAKE_L(byf, nc), TAKE_L(fptr, n + 1);
    TAKE_L(barg, nb), TAKE_L(dirty, nb);
#undef TAKE_D
#undef TAKE_L
    w->F.n = n;
    *nd = od;
    *ni = oi;
}

/* U's row r := the row of constraint W[r] (identity rows past n); the old row into the ring */
static int load_row(const LP *P, const long *W, Factor *F, long r)
{
    double *u = F->U + 7 * r;
    memcpy(F->ring + 7 * (r % 3), u, 7 * sizeof(double));
    memset(u, 0, 7 * sizeof(double));
    if (r >= F->n) {
        u[2] = 1.0;
        return 0;
    }
    const long q = W[r], idx = P->f[q] - r + 2;
    if (idx < 0 || idx > 2) return JP_SINGULAR; /* outside the band: B is singular (Hall) */
    const double *w = P->w + 3 * q;
    u[idx] = w[0];
    u[idx + 1] = w[1];
    u[idx + 2] = w[2];
    return 0;
}

/* LU of B (rows of the constraints W[r], sorted by first column) with partial pivoting, from
 * step j0 on: the steps before j0 and the snapshot S[j0] are those of rows W[0 .. j0+1],
 * unchanged since the last factorisation. From step `same_from` on, W's later rows are also
 * unchanged, so once the state of rows j, j+1 equals the old snapshot the old factors hold for
 * the rest. 0 on success, -3 when B is singular. */
static int factorise(const LP *P, const long *W, Factor *F, long j0, long same_from)
{
    const long n = F->n;
    double *U = F->U;
    if (j0 == 0) {
        if (load_row(P, W, F, 0) || load_row(P, W, F, 1)) return JP_SINGULAR;
    } else { /* rows j0, j0+1 as they were at the start of step j0 */
        for (long r = j0; r <= j0 + 1; ++r) {
            memcpy(F->ring + 7 * (r % 3), U + 7 * r, 7 * sizeof(double));
            memset(U + 7 * r, 0, 7 * sizeof(double));
        }
        memcpy(U + 7 * j0 + 2, F->S + 8 * j0, 4 * sizeof(double));
        memcpy(U + 7 * (j0 + 1) + 1, F->S + 8 * j0 + 4, 4 * sizeof(double));
    }
    for (long j = j0; j < n; ++j) {
        double *uj = U + 7 * j;
        double *u1 = uj + 7, *u2 = uj + 14; /* rows j+1, j+2: column j at index 1 and 0 */
        double *s = F->S + 8 * j;
        if (j >= same_from && memcmp(s, uj + 2, 4 * sizeof(double)) == 0 &&
            memcmp(s + 4, u1 + 1, 4 * sizeof(double)) == 0) { /* the old elimination from here on */
            memcpy(uj, F->ring + 7 * (j % 3), 7 * sizeof(double));
            memcpy(u1, F->ring + 7 * ((j + 1) % 3), 7 * sizeof(double));
            return 0;
        }
        memcpy(s, uj + 2, 4 * sizeof(double));
        memcpy(s + 4, u1 + 1, 4 * sizeof(double));
        if (load_row(P, W, F, j + 2)) return JP_SINGULAR;
        long p = j;
        double best = fabs(uj[2]);
        if (fabs(u1[1]) > best) {
            best = fabs(u1[1]);
            p = j + 1;
        }
        if (fabs(u2[0]) > best) {
            best = fabs(u2[0]);
            p = j + 2;
        }
        if (!(best > 1e-14 * P->big)) return JP_SINGULAR;
        F->piv[j] = p;
        if (p != j) { /* columns j .. j+4 of rows j and p */
            double *up = U + 7 * p + (j - p + 2);
            for (int c = 0; c < 5; ++c) {
                const double t = uj[2 + c];
                uj[2 + c] = up[c];
                up[c] = t;
            }
        }
        const double inv = 1.0 / uj[2];
        F->inv[j] = inv;
        const double l1 = u1[1] * inv, l2 = u2[0] * inv;
        F->L[2 * j] = l1;
        F->L[2 * j + 1] = l2;
        u1[1] = 0.0;
        u2[0] = 0.0;
        if (l1 != 0.0)
            for (int c = 1; c < 5; ++c) u1[1 + c] -= l1 * uj[2 + c];
        if (l2 != 0.0)
            for (int c = 1; c < 5; ++c) u2[c] -= l2 * uj[2 + c];
    }
    return 0;
}

/* B v = rhs in place, rhs zero outside [lo, hi]; returns the support of the result in
 * [*lo, *hi] (v exactly zero outside it). v has n + PAD entries, the padding zero. */
static void solve(const Factor *F, double *v, long *lo, long *hi)
{
    const long n = F->n;
    long top = *hi;
    for (long j = *lo > 2 ? *lo - 2 : 0; j <= top && j < n; ++j) { /* L, from two rows up: swaps */
        const long p = F->piv[j];
        const double t = v[p];
        v[p] = v[j];
        v[j] = t;
        if (p > top && v[p] != 0.0) top = p; /* a swap can carry a value below the support */
        if (t != 0.0) {
            const double l1 = F->L[2 * j], l2 = F->L[2 * j + 1];
            v[j + 1] -= l1 * t;
            v[j + 2] -= l2 * t;
            if (l2 != 0.0 && j + 2 > top) top = j + 2;
            else if (l1 != 0.0 && j + 1 > top) top = j + 1;
        }
    }
    if (top > n - 1) top = n - 1;
    long low = top, zeros = 0;
    for (long j = top; j >= 0; --j) { /* U: stops after four exact zeros below the rhs */
        const double *u = F->U + 7 * j + 3;
        /* v[j+1], just computed, enters last: the chain from row to row is one multiply-subtract */
        const double t = (v[j] - u[3] * v[j + 4] - u[2] * v[j + 3] - u[1] * v[j + 2] - u[0] * v[j + 1]) * F->inv[j];
        v[j] = t;
        if (t != 0.0) {
            low = j;
            zeros = 0;
        } else if (j < *lo - 2 && ++zeros == 4) break;
    }
    *lo = low;
    *hi = top;
}

/* B' v = rhs in place, rhs zero outside [lo, hi]; the support of the result in [*lo, *hi].
 * drop > 0: values below drop times the largest so far are set to 0 instead of carried on. Where
 * the basis rows couple the plan over long stretches, B^-T a_q decays only slowly away from a_q
 * (measured on `wait`: entries above 1e-12 of the largest span 57 of 200; on `normal` 28 of 103),
 * and those tails cost every sweep, ratio test and multiplier update their full length. */
static void solve_t(const Factor *F, double *v, long *lo, long *hi, double drop)
{
    const long n = F->n;
    long top = *hi;
    double vmax = 0.0;
    for (long j = *lo; j <= top && j < n; ++j) { /* U' w = rhs, by columns of U' */
        double t = v[j] * F->inv[j];
        if (drop > 0.0) {
            const double at = fabs(t);
            if (at > vmax) vmax = at;
            else if (at < drop * vmax) t = 0.0;
        }
        v[j] = t;
        if (t != 0.0) {
            const double *u = F->U + 7 * j + 3;
            v[j + 1] -= u[0] * t;
            v[j + 2] -= u[1] * t;
            v[j + 3] -= u[2] * t;
            v[j + 4] -= u[3] * t;
            for (int c = 4; c >= 1; --c)
                if (u[c - 1] != 0.0) {
                    if (j + c > top) top = j + c;
                    break;
                }
        }
    }
    if (top > n - 1) top = n - 1;
    for (long j = n; j < n + PAD; ++j) v[j] = 0.0; /* U's padding columns are zero: rounding only */
    long low = top, high = top;
    for (long j = top; j >= 0; --j) { /* L', then the row swaps, backwards */
        if (j < *lo && v[j] == 0.0 && v[j + 1] == 0.0 && v[j + 2] == 0.0) break; /* zero from here down */
        double t = v[j] - F->L[2 * j + 1] * v[j + 2] - F->L[2 * j] * v[j + 1];
        if (drop > 0.0) {
            const double at = fabs(t);
            if (at > vmax) vmax = at;
            else if (at < drop * vmax) t = 0.0;
        }
        const long p = F->piv[j];
        v[j] = v[p];
        v[p] = t;
        if (p > high && t != 0.0) high = p; /* a swap can carry a value past the support */
        low = j;
    }
    *lo = low;
    *hi = high;
}

/* Does the basic constraint at side sd limit the ray (entering side s, rho_r)? Its multiplier
 * keeps its sign while dd - t alpha >= 0: alpha the rate, dd the multiplier's distance from 0 */
static int binding(int sd, int s, double rho_r, double y_r, double ptol, double *alpha, double *dd)
{
    if (sd == SIDE_E) return 0;
    *alpha = sd == SIDE_L ? s * rho_r : -s * rho_r;
    *dd = sd == SIDE_L ? y_r : -y_r;
    return *alpha > ptol;
}

/* the sort key of constraint q: its first column (ties: by number, see after()) */
static long key_of(const LP *P, long q) { return P->f[q]; }

/* Does constraint qa (key ka) sort after qb (key kb)? (Compared as a pair: a composite key
 * f * (n + m) + q would overflow a 32-bit long from n ~ 27 000 on.) */
static int after(long ka, long qa, long kb, long qb) { return ka > kb || (ka == kb && qa > qb); }

/* sort W by key: insertion sort, W is nearly sorted */
static void sort_basis(const LP *P, long *W, long *key)
{
    const long n = P->n;
    for (long r = 0; r < n; ++r) key[r] = key_of(P, W[r]);
    for (long r = 1; r < n; ++r) {
        const long w = W[r], k = key[r];
        long i = r - 1;
        while (i >= 0 && after(key[i], W[i], k, w)) {
            W[i + 1] = W[i];
            key[i + 1] = key[i];
            --i;
        }
        W[i + 1] = w;
        key[i + 1] = k;
    }
}

static double activity(const LP *P, long q, const double *x)
{
    const double *w = P->w + 3 * q, *v = x + P->f[q];
    return w[0] * v[0] + w[1] * v[1] + w[2] * v[2];
}

/* The violation of constraint q beyond tol per unit of its row's norm: 0 when it is within tol
 * (or NaN), and for a basic constraint (held with equality: its residual is rounding only). */
static inline double score_of(const Work *w, const signed char *side, long q)
{
    if (side[q] != 0) return 0.0;
    const double a = w->act[q];
    if (a < w->lo_t[q]) return (w->lo[q] - a) / w->nrm[q];
    if (a > w->hi_t[q]) return (a - w->hi[q]) / w->nrm[q];
    return 0.0;
}

/* block b's largest score and where it is (the first on ties; -1 when every score is 0) */
static void rescan(Work *w, long nc, long b)
{
    const long q1 = (b + 1) * BLOCK < nc ? (b + 1) * BLOCK : nc;
    double best = 0.0;
    long arg = -1;
    for (long q = b * BLOCK; q < q1; ++q)
        if (w->score[q] > best) {
            best = w->score[q];
            arg = q;
        }
    w->bmax[b] = best;
    w->barg[b] = arg;
}

/* every score and block from scratch (after x and the activities were) */
static void score_all(Work *w, const signed char *side, long nc)
{
    for (long q = 0; q < nc; ++q) w->score[q] = score_of(w, side, q);
    for (long b = 0; b * BLOCK < nc; ++b) rescan(w, nc, b);
}

/* q's activity or side changed: its score anew, and its block's largest where that can tell
 * (a larger score, or an equal one further forward); only when the block's largest itself
 * fell is the block listed, once, for rescan() (barg -2 marks it) */
static inline void set_score(Work *w, long q, double s, long *ndirty)
{
    w->score[q] = s;
    const long b = q / BLOCK, arg = w->barg[b];
    if (arg == -2) return; /* rescanned anyway */
    if (s > w->bmax[b] || (s == w->bmax[b] && s > 0.0 && q < arg)) {
        w->bmax[b] = s;
        w->barg[b] = q;
    } else if (q == arg && s < w->bmax[b]) {
        w->barg[b] = -2;
        w->dirty[(*ndirty)++] = b;
    }
}

static inline void rescore(Work *w, const signed char *side, long q, long *ndirty)
{
    set_score(w, q, score_of(w, side, q), ndirty);
}

/* x = B^-1 beta and every constraint's activity, from scratch */
static void primal(const LP *P, const long *W, const signed char *side, const Factor *F, double *beta, double *x,
                   double *act)
{
    const long n = P->n;
    for (long r = 0; r < n; ++r) {
        const long q = W[r];
        beta[r] = side[q] == SIDE_U ? P->hi[q] : P->lo[q];
    }
    memcpy(x, beta, sizeof(double) * (size_t)n);
    memset(x + n, 0, sizeof(double) * PAD);
    long lo = 0, hi = n - 1;
    solve(F, x, &lo, &hi);
    for (long q = 0; q < P->nc; ++q) act[q] = activity(P, q, x);
}

/* the multipliers c = B' y, from scratch */
static void multipliers(const Factor *F, const double *cost, double *y)
{
    const long n = F->n;
    memcpy(y, cost, sizeof(double) * (size_t)n);
    memset(y + n, 0, sizeof(double) * PAD);
    long lo = 0, hi = n - 1;
    solve_t(F, y, &lo, &hi, 0.0);
}

/* Does rho (a_q = B' rho, the ray of the violated constraint q entering at side s) prove
 * infeasibility? For every x in the box, a_q'x = sum_r rho_r a_{W[r]}'x + (a_q - B' rho)'x, and
 * each a_{W[r]}'x lies within that constraint's bounds: if the range of the right side over
 * those bounds misses q's bounds (widened by tol), no x meets all of them. This checks the
 * ratio test's verdict with interval sums instead of trusting its pivot tolerance. */
static int farkas(const LP *P, const long *W, const Factor *F, const double *rho, long rlo, long rhi, long q,
                  int s, const double *lx, const double *ux, double *res, double tol)
{
    double lo_sum = 0.0, hi_sum = 0.0;
    const long f = P->f[q];
    long c0 = f, c1 = f + 2;
    for (long r = rlo; r <= rhi; ++r) {
        const double p = rho[r];
        if (p == 0.0) continue;
        const long k = W[r];
        const double a = p * P->lo[k], b = p * P->hi[k];
        lo_sum += a < b ? a : b;
        hi_sum += a < b ? b : a;
        if (P->f[k] < c0) c0 = P->f[k];
        if (P->f[k] + 2 > c1) c1 = P->f[k] + 2;
    }
    if (!isfinite(lo_sum) || !isfinite(hi_sum)) return 0;
    /* the residual a_q - B' rho over the columns involved, charged at the box's extremes */
    if (c1 > F->n - 1) c1 = F->n - 1;
    for (long j = c0; j <= c1; ++j) res[j] = 0.0;
    for (int t = 0; t < 3; ++t)
        if (f + t <= c1) res[f + t] += P->w[3 * q + t];
    for (long r = rlo; r <= rhi; ++r) {
        if (rho[r] == 0.0) continue;
        const long k = W[r];
        for (int t = 0; t < 3; ++t)
            if (P->f[k] + t <= c1) res[P->f[k] + t] -= rho[r] * P->w[3 * k + t];
    }
    double slack = 0.0;
    for (long j = c0; j <= c1; ++j) {
        const double xm = fabs(lx[j]) > fabs(ux[j]) ? fabs(lx[j]) : fabs(ux[j]);
        slack += fabs(res[j]) * xm;
        res[j] = 0.0;
    }
    if (!isfinite(slack)) return 0;
    return s == SIDE_L ? hi_sum + slack < P->lo[q] - tol : lo_sum - slack > P->hi[q] + tol;
}

/* Every constraint q as a window from its first nonzero column (bounds q < n, rows q - n),
 * with its bounds, its norm and its violation thresholds, and the constraints grouped by first
 * column (counting sort): those touching columns lo .. hi are byf[fptr[lo-2] .. fptr[hi+1]).
 * Needs rows inside the columns (jp_rows_valid): then every window starts at fc[q] <= n - 1.
 * Bounds given as NULL are 0 (the factorisation's tests need none). */
static LP setup(const jp_dims *dims, const long *start, const double *coef, const double *lr, const double *ur,
                const double *lx, const double *ux, double tol, Work *w)
{
    const long n = dims->n, m = dims->m, nc = n + m;
    double big = n > 0 ? 1.0 : 0.0;
    for (long q = 0; q < n; ++q) { /* the bounds: window (1, 0, 0), norm 1 */
        double *wq = w->wv + 3 * q;
        w->fc[q] = q;
        wq[0] = 1.0;
        wq[1] = wq[2] = 0.0;
        w->nrm[q] = 1.0;
        w->lo[q] = lx != NULL ? lx[q] : 0.0;
        w->hi[q] = ux != NULL ? ux[q] : 0.0;
    }
    for (long q = n; q < nc; ++q) {
        double *wq = w->wv + 3 * q;
        const long k = q - n;
        const double *c = coef + 3 * k;
        const int o = c[0] != 0.0 ? 0 : c[1] != 0.0 ? 1 : c[2] != 0.0 ? 2 : 0;
        w->fc[q] = start[k] + o;
        for (int t = 0; t < 3; ++t) wq[t] = t + o < 3 ? c[t + o] : 0.0;
        w->lo[q] = lr != NULL ? lr[k] : 0.0;
        w->hi[q] = ur != NULL ? ur[k] : 0.0;
        const double nrm = sqrt(wq[0] * wq[0] + wq[1] * wq[1] + wq[2] * wq[2]);
        w->nrm[q] = nrm != 0.0 ? nrm : 1.0; /* an empty row: never violated by x */
        for (int t = 0; t < 3; ++t)
            if (fabs(wq[t]) > big) big = fabs(wq[t]);
    }
    for (long q = 0; q < nc; ++q) { /* the thresholds of a violation */
        w->lo_t[q] = w->lo[q] - tol;
        w->hi_t[q] = w->hi[q] + tol;
    }
    long *fptr = w->fptr;
    memset(fptr, 0, sizeof(long) * (size_t)(n + 1));
    for (long q = 0; q < nc; ++q) ++fptr[w->fc[q] + 1];
    for (long j = 0; j < n; ++j) fptr[j + 1] += fptr[j];
    for (long q = 0; q < nc; ++q) w->byf[fptr[w->fc[q]]++] = q;
    for (long j = n; j > 0; --j) fptr[j] = fptr[j - 1];
    fptr[0] = 0;
    const LP P = {n, m, nc, w->fc, w->wv, w->lo, w->hi, big > 0.0 ? big : 1.0};
    return P;
}

/* Clears what must start at zero: the column vectors (their padding is read) and U. */
static void clear(const jp_dims *dims, Work *w)
{
    const long np = dims->n + PAD;
    memset(w->x, 0, sizeof(double) * 6 * (size_t)np); /* x, rho, d, y, res, beta: adjacent */
    memset(w->F.U, 0, sizeof(double) * 7 * (size_t)np);
}

/* The ratio test (Harris's two passes) for the constraint entering at side s with dual ray rho
 * over the basic rows rlo .. rhi: the row whose multiplier y reaches zero first leaves. Returns
 * it, or -1 when no multiplier bounds the ray (the dual is unbounded); *step: the dual step.
 *
 * Pass 1 relaxes each sign by dtol from max(dd, -dtol): a multiplier that rounding has already
 * pushed beyond -dtol allows a step of 0 (as one at -dtol), never a negative one. Unclamped,
 * such a row made tmax < 0, pass 2 found no row with t <= tmax, and leave = -1 indexed d[-1],
 * x[-1] and W[-1] (issue 11). Clamped, the row r that attains a finite tmax has t_r =
 * max(dd_r, 0) / alpha_r <= tmax (fl(max(dd, -dtol) + dtol) >= 0 and >= dd) and alpha_r >
 * ptol > 0 = best, so pass 2 always finds a leaving row in rlo .. rhi. */
static long ratio_test(const long *W, const signed char *side, const double *rho, const double *y, long rlo,
                       long rhi, int s, double dtol, double *step)
{
    double rmax = 0.0;
    for (long r = rlo; r <= rhi; ++r)
        if (fabs(rho[r]) > rmax) rmax = fabs(rho[r]);
    const double ptol = 1e-9 * (rmax > 1.0 ? rmax : 1.0);
    double tmax = INFINITY, alpha, dd;
    for (long r = rlo; r <= rhi; ++r)
        if (binding(side[W[r]], s, rho[r], y[r], ptol, &alpha, &dd)) {
            const double t = ((dd > -dtol ? dd : -dtol) + dtol) / alpha;
            if (t < tmax) tmax = t; /* pass 1: the step the relaxed signs allow */
        }
    *step = 0.0;
    if (!isfinite(tmax)) return -1;
    long leave = -1;
    double best = 0.0;
    for (long r = rlo; r <= rhi; ++r) { /* pass 2: within it, the largest pivot */
        if (!binding(side[W[r]], s, rho[r], y[r], ptol, &alpha, &dd)) continue;
        const double t = (dd > 0.0 ? dd : 0.0) / alpha;
        if (t <= tmax && alpha > best) {
            best = alpha;
            leave = r;
            *step = t;
        }
    }
    return leave;
}

long banded_dual_simplex_work(long n, long m)
{
    const jp_dims dims = {n, m};
    Work w;
    long nd, ni;
    layout(&dims, NULL, NULL, &w, &nd, &ni);
    return nd;
}

long banded_dual_simplex_iwork(long n, long m)
{
    const jp_dims dims = {n, m};
    Work w;
    long nd, ni;
    layout(&dims, NULL, NULL, &w, &nd, &ni);
    return ni;
}

long banded_dual_simplex(long n, long m, const long *start, const double *coef, const double *cost,
                         const double *lr, const double *ur, const double *lx, const double *ux, long max_iter,
                         double tol, double gap_tol, double time_limit, long *basis, signed char *side, double *x_out,
                         double *cert_out, double *work, long *iwork, long *flags)
{
    /* time_limit > 0: give up with JP_TIME_LIMIT once that many wall-clock seconds have passed */
    const double deadline = time_limit > 0.0 ? jp_wall_seconds() + time_limit : HUGE_VAL;
    cert_out[0] = cert_out[1] = cert_out[2] = NAN;
    flags[0] = 0;
    if (!jp_rows_valid(n, m, start, coef)) return JP_INVALID_INPUT;
    const jp_dims dims = {n, m};
    const long nc = n + m;
    Work ws;
    long nd, ni;
    layout(&dims, work, iwork, &ws, &nd, &ni);
    double *x = ws.x, *rho = ws.rho, *d = ws.d, *y = ws.y, *res = ws.res, *beta = ws.beta;
    double *wv = ws.wv, *lo = ws.lo, *hi = ws.hi, *lo_t = ws.lo_t, *act = ws.act;
    long *W = ws.W, *key = ws.key, *fc = ws.fc, *byf = ws.byf, *fptr = ws.fptr;
    Factor F = ws.F;
    clear(&dims, &ws);
    const LP P = setup(&dims, start, coef, lr, ur, lx, ux, tol, &ws);
    double cmax = 0.0;
    for (long j = 0; j < n; ++j)
        if (fabs(cost[j]) > cmax) cmax = fabs(cost[j]);
    const double dtol = 1e-9 * (1.0 + cmax); /* multipliers this far on the wrong side count as zero */

    /* the warm start: the given basis, if nonsingular, its sides adapted to the new bounds and to
     * the signs of its multipliers (a wrong sign: the other bound of that boxed constraint) */
    int warm = basis[0] >= 0;
    if (warm) {
        for (long r = 0; r < n && warm; ++r) {
            const long q = basis[r];
            if (q < 0 || q >= nc || side[q] == 0) warm = 0;
        }
        long count = 0;
        for (long q = 0; q < nc; ++q) count += side[q] != 0;
        if (count != n) warm = 0;
    }
    if (warm) {
        memcpy(W, basis, sizeof(long) * (size_t)n);
        sort_basis(&P, W, key);
        for (long r = 1; r < n && warm; ++r) /* sorted: a constraint given twice is adjacent */
            if (W[r] == W[r - 1]) warm = 0;
        if (warm && factorise(&P, W, &F, 0, n + 1) != 0) warm = 0;
    }
    if (warm) {
        multipliers(&F, cost, y);
        for (long r = 0; r < n && warm; ++r) {
            const long q = W[r];
            if (lo[q] == hi[q]) side[q] = SIDE_E;
            else if (side[q] == SIDE_E) side[q] = y[r] >= 0.0 ? SIDE_L : SIDE_U;
            if ((side[q] == SIDE_L && !isfinite(lo[q])) || (side[q] == SIDE_U && !isfinite(hi[q]))) warm = 0;
            /* a multiplier of the wrong sign: hold the constraint at its other bound instead (the
             * dual simplex then repairs the primal side), as a dual simplex puts each boxed
             * nonbasic variable at the bound its reduced cost asks for */
            if (side[q] == SIDE_L && y[r] < -dtol) side[q] = isfinite(hi[q]) ? SIDE_U : 0;
            else if (side[q] == SIDE_U && y[r] > dtol) side[q] = isfinite(lo[q]) ? SIDE_L : 0;
            if (side[q] == 0) warm = 0;
        }
    }
    if (!warm) { /* cold: every column at the bound its cost pushes it to */
        memset(side, 0, sizeof(signed char) * (size_t)nc);
        for (long j = 0; j < n; ++j) {
            W[j] = j;
            if (lx[j] == ux[j]) side[j] = SIDE_E;
            else if (cost[j] < 0.0 || (cost[j] == 0.0 && isfinite(ux[j]))) side[j] = SIDE_U;
            else side[j] = SIDE_L;
            if ((side[j] == SIDE_U && !isfinite(ux[j])) || (side[j] == SIDE_L && !isfinite(lx[j])))
                return JP_NO_COLD_START;
            y[j] = cost[j]; /* B = I */
        }
        if (factorise(&P, W, &F, 0, n + 1) != 0) return JP_SINGULAR;
    }
    flags[0] = warm;
    for (long r = 0; r < n; ++r) key[r] = key_of(&P, W[r]);
    primal(&P, W, side, &F, beta, x, act);
    score_all(&ws, side, nc);
    const long nb = (nc + BLOCK - 1) / BLOCK;

    long it = 0, stale = 0; /* stale: iterations since x and the activities were recomputed */
    for (;;) {
        /* pricing: the most violated constraint outside the basis, per unit of its row's norm
         * (the first of equal ones), from the block maxima */
        long enter = -1;
        double worst = 0.0;
        for (long b = 0; b < nb; ++b)
            if (ws.bmax[b] > worst) {
                worst = ws.bmax[b];
                enter = ws.barg[b];
            }
        if (enter < 0 || stale >= REFRESH) {
            if (stale == 0) break; /* primal feasible, judged on a fresh x: optimal */
            primal(&P, W, side, &F, beta, x, act);
            score_all(&ws, side, nc);
            stale = 0;
            continue;
        }
        const int s = act[enter] < lo_t[enter] ? SIDE_L : SIDE_U;
        if (it >= max_iter) {
            it = JP_ITERATION_LIMIT;
            goto out;
        }
        if (deadline != HUGE_VAL && jp_wall_seconds() > deadline) {
            it = JP_TIME_LIMIT;
            goto out;
        }

        /* the dual ray of the entering constraint: a_q = B' rho */
        long rlo = fc[enter], rhi = fc[enter] + 2;
        {
            const double *w = wv + 3 * enter;
            rho[rlo] = w[0];
            rho[rlo + 1] = w[1];
            rho[rlo + 2] = w[2];
        }
        solve_t(&F, rho, &rlo, &rhi, RAY_DROP);
        /* ratio test (Harris): lambda_r(t) = lambda_r - t s rho_r keeps its sign for t <= t_r */
        double step;
        const long leave = ratio_test(W, side, rho, y, rlo, rhi, s, dtol, &step);
        if (leave == -1) { /* nothing bounds the ray: the dual is unbounded, the primal infeasible */
            it = farkas(&P, W, &F, rho, rlo, rhi, enter, s, lx, ux, res, tol) ? JP_INFEASIBLE : JP_RAY_NOT_PROVEN;
            goto out;
        }
        if (leave < rlo || leave > rhi) { /* unreachable (ratio_test); a guard, not a pivot */
            it = JP_SINGULAR;
            goto out;
        }

        /* the primal step: x + theta B^-1 e_leave keeps the other rows of W and meets the
         * entering constraint's bound (a_q' B^-1 e_leave = rho[leave]) */
        long dlo = leave, dhi = leave;
        d[leave] = 1.0;
        solve(&F, d, &dlo, &dhi);
        const double theta = ((s == SIDE_L ? lo[enter] : hi[enter]) - act[enter]) / rho[leave];
        for (long j = dlo; j <= dhi; ++j) x[j] += theta * d[j];
        long ndirty = 0;
        for (long i = fptr[dlo > 2 ? dlo - 2 : 0]; i < fptr[dhi + 1]; ++i) {
            const long q = byf[i];
            act[q] += theta * activity(&P, q, d);
            const double sc = score_of(&ws, side, q);
            if (sc != 0.0 || ws.score[q] != 0.0) set_score(&ws, q, sc, &ndirty); /* most stay 0 */
        }
        for (long j = dlo; j <= dhi; ++j) d[j] = 0.0;
        /* the multipliers move along the ray; the entering one is t s */
        for (long r = rlo; r <= rhi; ++r) {
            y[r] -= step * s * rho[r];
            rho[r] = 0.0;
        }

        /* the basis change: W[leave] out, the entering constraint in, sorted in place */
        const long gone = W[leave];
        side[gone] = 0;
        side[enter] = (signed char)s;
        rescore(&ws, side, gone, &ndirty);
        rescore(&ws, side, enter, &ndirty);
        for (long k = 0; k < ndirty; ++k) rescan(&ws, nc, ws.dirty[k]);
        long r = leave;
        {
            const long ke = key_of(&P, enter);
            while (r > 0 && after(key[r - 1], W[r - 1], ke, enter)) {
                W[r] = W[r - 1];
                key[r] = key[r - 1];
                y[r] = y[r - 1];
                --r;
            }
            while (r < n - 1 && after(ke, enter, key[r + 1], W[r + 1])) {
                W[r] = W[r + 1];
                key[r] = key[r + 1];
                y[r] = y[r + 1];
                ++r;
            }
            W[r] = enter;
            key[r] = ke;
            y[r] = step * s;
        }
        const long first = r < leave ? r : leave, last = r < leave ? leave : r;
        if (factorise(&P, W, &F, first >= 2 ? first - 2 : 0, last - 1) != 0) {
            it = JP_SINGULAR;
            goto out;
        }
        ++it;
        ++stale;
    }

    /* certificate: D = sum lambda^ beta + min over the box of (c - B' lambda^)' x, lambda^ the
     * multipliers (solved afresh: the updates drift) clamped to their signs: any such lambda
     * bounds the optimum from below */
    {
        if (it > 0) multipliers(&F, cost, y); /* no pivot: y is still the fresh solve (B = I cold: cost) */
        memcpy(res, cost, sizeof(double) * (size_t)n);
        memset(res + n, 0, sizeof(double) * PAD);
        double dual = 0.0;
        for (long r = 0; r < n; ++r) {
            const long q = W[r];
            double l = y[r];
            if (side[q] == SIDE_L && l < 0.0) l = 0.0;
            if (side[q] == SIDE_U && l > 0.0) l = 0.0;
            dual += l * beta[r];
            const double *w = wv + 3 * q;
            double *rr = res + fc[q];
            rr[0] -= l * w[0];
            rr[1] -= l * w[1];
            rr[2] -= l * w[2];
        }
        double pobj = 0.0;
        for (long j = 0; j < n; ++j) {
            pobj += cost[j] * x[j];
            if (res[j] > 0.0) dual += isfinite(lx[j]) ? res[j] * lx[j] : -INFINITY;
            else if (res[j] < 0.0) dual += isfinite(ux[j]) ? res[j] * ux[j] : -INFINITY;
        }
        const double gap = pobj - dual;
        cert_out[0] = gap > 0.0 ? gap : 0.0;
        cert_out[1] = 1.0 + fabs(pobj);
        cert_out[2] = pobj;
        if (!(gap <= gap_tol * cert_out[1])) it = JP_GAP_NOT_CERTIFIED;
        /* a vertex coordinate that rounding left a hair inside its bound goes onto it: b = 2e-13
         * at a start from rest would read as v = 4e-7 m/s (the rounding of the solve scales with
         * the largest coordinate; the rows move by ~1e-12, far within tol) */
        double xmax = 0.0;
        for (long j = 0; j < n; ++j)
            if (fabs(x[j]) > xmax) xmax = fabs(x[j]);
        const double snap = 1e-12 * (1.0 + xmax);
        for (long j = 0; j < n; ++j) {
            const double old = x[j];
            if (fabs(x[j] - lx[j]) <= snap) x[j] = lx[j];
            else if (fabs(x[j] - ux[j]) <= snap) x[j] = ux[j];
            if (x[j] == old) continue;
            /* kept only where every row over column j still holds to tol: a row's coefficients
             * grow like 1/ds^2 (5.5e4 at ds = 3 mm), so a snap of 1.7e-11 moved a pseudo-jerk row
             * by 1e-6 and the exact jerk by 4.9e-5 m/s^3 on the 30 m road at N = 10 000 */
            for (long i = fptr[j > 2 ? j - 2 : 0]; i < fptr[j + 1]; ++i) {
                const long q = byf[i];
                const double r = activity(&P, q, x);
                if (r < lo_t[q] || r > ws.hi_t[q]) {
                    x[j] = old;
                    break;
                }
            }
        }
    }

out:
    memcpy(basis, W, sizeof(long) * (size_t)n);
    memcpy(x_out, x, sizeof(double) * (size_t)n);
    return it;
}

/* ---- test entry points (jerkplan_native.h): the routines above, one at a time ---- */

long jp_simplex_ratio_test(long rlo, long rhi, const long *W, const signed char *side, const double *rho,
                           const double *y, long s, double dtol, double *step)
{
    return ratio_test(W, side, rho, y, rlo, rhi, (int)s, dtol, step);
}

/* B of the constraints W1, factorised from scratch; then, if W2 is given, B of W2
 * refactorised as a basis change does: from two steps before the first sorted position where
 * W1 and W2 differ, the old factors trusted again from the step before the last. Then B v = rhs
 * (rhs zero outside vlo .. vhi) and B' w = rhs (zero outside wlo .. whi), in place (n + 4
 * entries each, the padding zero); vlo > vhi or wlo > whi skips that solve. */
long jp_simplex_factor_solve(long n, long m, const long *start, const double *coef, const long *W1,
                             const long *W2, double *v, long vlo, long vhi, double *w, long wlo, long whi,
                             double *work, long *iwork)
{
    if (!jp_rows_valid(n, m, start, coef)) return JP_INVALID_INPUT;
    for (long r = 0; r < n; ++r)
        if (W1[r] < 0 || W1[r] >= n + m || (W2 != NULL && (W2[r] < 0 || W2[r] >= n + m))) return JP_INVALID_INPUT;
    const jp_dims dims = {n, m};
    Work ws;
    long nd, ni;
    layout(&dims, work, iwork, &ws, &nd, &ni);
    clear(&dims, &ws);
    const LP P = setup(&dims, start, coef, NULL, NULL, NULL, NULL, 0.0, &ws);
    long *sorted = ws.byf; /* (free here: the row groups are not used) */
    memcpy(ws.W, W1, sizeof(long) * (size_t)n);
    sort_basis(&P, ws.W, ws.key);
    if (factorise(&P, ws.W, &ws.F, 0, n + 1) != 0) return JP_SINGULAR;
    if (W2 != NULL) {
        memcpy(sorted, W2, sizeof(long) * (size_t)n);
        sort_basis(&P, sorted, ws.key);
        long first = -1, last = -1;
        for (long r = 0; r < n; ++r)
            if (sorted[r] != ws.W[r]) {
                if (first < 0) first = r;
                last = r;
            }
        memcpy(ws.W, sorted, sizeof(long) * (size_t)n);
        if (first >= 0 && factorise(&P, ws.W, &ws.F, first >= 2 ? first - 2 : 0, last - 1) != 0) return JP_SINGULAR;
    }
    if (vlo >= 0 && vlo <= vhi && vhi < n) solve(&ws.F, v, &vlo, &vhi);
    if (wlo >= 0 && wlo <= whi && whi < n) solve_t(&ws.F, w, &wlo, &whi, 0.0);
    return 0;
}

/* Does the ray of constraint q entering at side s (rho = B^-T a_q for the basis W) prove the
 * LP infeasible (1) or not (0)? */
long jp_simplex_farkas(long n, long m, const long *start, const double *coef, const double *lr, const double *ur,
                       const double *lx, const double *ux, const long *W, long q, long s, double tol,
                       double *work, long *iwork)
{
    if (!jp_rows_valid(n, m, start, coef) || q < 0 || q >= n + m || (s != SIDE_L && s != SIDE_U))
        return JP_INVALID_INPUT;
    const jp_dims dims = {n, m};
    Work ws;
    long nd, ni;
    layout(&dims, work, iwork, &ws, &nd, &ni);
    clear(&dims, &ws);
    const LP P = setup(&dims, start, coef, lr, ur, lx, ux, tol, &ws);
    for (long r = 0; r < n; ++r)
        if (W[r] < 0 || W[r] >= n + m) return JP_INVALID_INPUT;
    memcpy(ws.W, W, sizeof(long) * (size_t)n);
    sort_basis(&P, ws.W, ws.key);
    if (factorise(&P, ws.W, &ws.F, 0, n + 1) != 0) return JP_SINGULAR;
    long rlo = ws.fc[q], rhi = ws.fc[q] + 2;
    for (int t = 0; t < 3; ++t) ws.rho[rlo + t] = ws.wv[3 * q + t];
    solve_t(&ws.F, ws.rho, &rlo, &rhi, 0.0);
    return farkas(&P, ws.W, &ws.F, ws.rho, rlo, rhi, q, (int)s, lx, ux, ws.res, tol);
}

/* ---- slp's sequence (formulations/slp.py): its tangent jerk rows, written where the simplex
 * reads them, and each iterate's checks. The Python reference of both is slp.Linearisation
 * (tangents, accel, exact_excess); tests/test_slp_kernel.py holds them equal to the bit, so
 * every operation below is numpy's, in numpy's order. ---- */

/* np.maximum and np.minimum over float64 arrays as numpy 2 computes them (its SIMD loops, measured):
 * a NaN wins, and of two equal values (0.0 and -0.0) the second; jerkplan_native.h's np_minimum
 * gives the first, which its kernels' references (two numbers, Python's order) need. */
static inline double slp_maximum(double a, double b) { return (a != a || a > b) ? a : b; }
static inline double slp_minimum(double a, double b) { return (a != a || a < b) ? a : b; }

/* The grid of a sequence: 9 rows of m = n - 1 doubles, by segment i: ds, j_max, j_min, the
 * pseudo-jerk the acceleration bounds allow at most and at least (widest_hi, widest_lo), b's
 * ceiling ub, fixed (1.0: b_i is fixed, its row is the exact linear one), and that row's
 * bounds fixed_up, fixed_lo. */
enum { G_DS, G_JMAX, G_JMIN, G_WHI, G_WLO, G_UB, G_FIXED, G_FUP, G_FLO };

/* One problem's numbers of the sequence (slp.Linearisation, its filtered_lp and the loop's row
 * bounds), from the grid s, the jerk limits, the bounds of a and b (formulations.base.state_bounds
 * under the NLP's ceiling) and the jerk-filtered speed v_f (n entries each): the grid (9 x m, as
 * above); ubx0, LP 0's upper bounds on b (v_f^2, b_0 fixed as in lb_b); lbg0, ubg0 (3m): LP 0's
 * row bounds (the a rows, then the pseudo-jerk row's two copies: the filtered LP's bounds
 * max(j_min / v_f, widest_lo) and min(j_max / v_f, widest_hi) on one side each, the other side
 * what the acceleration bounds allow, widened to them); lbg, ubg (3m): the later LPs' (the a rows,
 * then widest_lo and widest_hi on the sides no tangent sets; 0 on the tangent sides). free_end: the
 * last segment's pseudo-jerk row is (0 - a_{N-2}) / ds, bounded by a_{N-2}'s bounds alone. */
void jp_slp_setup(long n, const double *s, const double *j_max, const double *j_min, const double *lb_a,
                  const double *ub_a, const double *lb_b, const double *ub_b, const double *v_f, long free_end,
                  double *grid, double *ubx0, double *lbg0, double *ubg0, double *lbg, double *ubg)
{
    const long m = n - 1;
    double *ds = grid + G_DS * m, *jmax = grid + G_JMAX * m, *jmin = grid + G_JMIN * m;
    double *whi = grid + G_WHI * m, *wlo = grid + G_WLO * m, *ub = grid + G_UB * m;
    double *fixed = grid + G_FIXED * m, *fup = grid + G_FUP * m, *flo = grid + G_FLO * m;
    for (long i = 0; i < m; ++i) {
        ds[i] = s[i + 1] - s[i];
        jmax[i] = j_max[i];
        jmin[i] = j_min[i];
        whi[i] = (ub_a[i + 1] - lb_a[i]) / ds[i];
        wlo[i] = (lb_a[i + 1] - ub_a[i]) / ds[i];
        ub[i] = ub_b[i];
        fixed[i] = fup[i] = flo[i] = 0.0;
        if (lb_b[i] == ub_b[i]) { /* b_i = beta: the exact row j / sqrt(beta), none where beta = 0 */
            const double beta = slp_maximum(lb_b[i], 0.0);
            const int pos = beta > 0;
            const double root = sqrt(pos ? beta : 1.0);
            fixed[i] = 1.0;
            fup[i] = pos ? jmax[i] / root : INFINITY;
            flo[i] = pos ? jmin[i] / root : -INFINITY;
        }
    }
    double end_lo = 0.0, end_hi = 0.0;
    if (free_end) {
        end_lo = -ub_a[m - 1] / ds[m - 1];
        end_hi = -lb_a[m - 1] / ds[m - 1];
    }
    for (long i = 0; i < n; ++i) ubx0[i] = v_f[i] * v_f[i];
    ubx0[0] = lb_b[0];
    for (long i = 0; i < m; ++i) {
        const double v = v_f[i];
        double lo = slp_maximum(v > 0 ? jmin[i] / v : -INFINITY, wlo[i]);
        double hi = slp_minimum(v > 0 ? jmax[i] / v : INFINITY, whi[i]);
        double lo_up = wlo[i], hi_lo = whi[i];
        if (free_end && i == m - 1) {
            lo = lo_up = end_lo;
            hi = hi_lo = end_hi;
        }
        lbg0[i] = lbg[i] = lb_a[i];
        ubg0[i] = ubg[i] = ub_a[i];
        lbg0[m + i] = slp_minimum(wlo[i], lo);
        ubg0[m + i] = hi;
        lbg0[2 * m + i] = lo;
        ubg0[2 * m + i] = slp_maximum(whi[i], hi);
        lbg[m + i] = lo_up;
        ubg[m + i] = 0.0;
        lbg[2 * m + i] = 0.0;
        ubg[2 * m + i] = hi_lo;
    }
}

/* The tangent rows at the iterate b (n entries): for segment i, with e = max(b_i, 0) raised
 * where below b_floor to max(e, min(b_floor, (j/p_i)^2)) (p_i the iterate's pseudo-jerk, from
 * the rows' own a: a_{N-1} = 0), coefficients c = j e^-1.5 / 2 and bounds
 * min(1.5 j_max e^-1/2, widest_hi + c_up ub), max(1.5 j_min e^-1/2, widest_lo + c_lo ub); a
 * fixed b_i: c = 0 and the given bounds; free_end: the last row c = 0, bounds end_hi, end_lo.
 * Written in place: coef[pos[i]] = base[i] + c_up_i, coef[pos[m + i]] = base[m + i] + c_lo_i,
 * ur_up[i] = hi_up_i - g_up[i], lr_lo[i] = lo_lo_i - g_lo[i] (what the simplex's tables of
 * coefficients and row bounds hold: the program's constant coefficients and offsets given). */
void jp_slp_tangents(long n, const double *grid, const double *b, double b_floor, long free_end, double end_hi,
                     double end_lo, const long *pos, const double *base, double *coef, const double *g_up,
                     double *ur_up, const double *g_lo, double *lr_lo)
{
    const long m = n - 1;
    const double *ds = grid + G_DS * m, *jmax = grid + G_JMAX * m, *jmin = grid + G_JMIN * m;
    const double *whi = grid + G_WHI * m, *wlo = grid + G_WLO * m, *ub = grid + G_UB * m;
    const double *fixed = grid + G_FIXED * m, *fup = grid + G_FUP * m, *flo = grid + G_FLO * m;
    for (long i = 0; i < m; ++i) {
        double c_up, c_lo, r_up, r_lo;
        if (fixed[i] != 0.0) {
            c_up = c_lo = 0.0;
            r_up = fup[i];
            r_lo = flo[i];
        } else {
            const double e = slp_maximum(b[i], 0.0);
            double e_up = e, e_lo = e;
            if (e < b_floor) { /* raised, but not beyond what keeps the iterate feasible */
                const double a_i = (b[i + 1] - b[i]) / (2.0 * ds[i]);
                const double a_next = i + 1 < m ? (b[i + 2] - b[i + 1]) / (2.0 * ds[i + 1]) : 0.0;
                const double p = (a_next - a_i) / ds[i];
                double cap_up = INFINITY, cap_lo = INFINITY;
                if (p > 0) {
                    const double q = jmax[i] / p;
                    cap_up = q * q;
                }
                if (p < 0) {
                    const double q = jmin[i] / p;
                    cap_lo = q * q;
                }
                e_up = slp_maximum(e, slp_minimum(b_floor, cap_up));
                e_lo = slp_maximum(e, slp_minimum(b_floor, cap_lo));
            }
            /* pow, as numpy's ** 3 (a product of three would differ by an ulp): two thirds of
             * the time here, so once where both sides share the expansion point */
            const double inv_up = 1.0 / sqrt(e_up), cube_up = pow(inv_up, 3.0);
            double inv_lo = inv_up, cube_lo = cube_up;
            if (e_lo != e_up) {
                inv_lo = 1.0 / sqrt(e_lo);
                cube_lo = pow(inv_lo, 3.0);
            }
            c_up = (0.5 * jmax[i]) * cube_up;
            c_lo = (0.5 * jmin[i]) * cube_lo;
            r_up = (1.5 * jmax[i]) * inv_up;
            r_lo = (1.5 * jmin[i]) * inv_lo;
        }
        double hi = slp_minimum(r_up, whi[i] + c_up * ub[i]);
        double lo = slp_maximum(r_lo, wlo[i] + c_lo * ub[i]);
        if (free_end && i == m - 1) {
            c_up = c_lo = 0.0;
            hi = end_hi;
            lo = end_lo;
        }
        coef[pos[i]] = base[i] + c_up;
        coef[pos[m + i]] = base[m + i] + c_lo;
        ur_up[i] = hi - g_up[i];
        lr_lo[i] = lo - g_lo[i];
    }
}

/* An LP's point x (n) as an iterate: b = x moved onto [lx, ux] where it lies outside by at most
 * tol (formulations.base.clip_to_bounds), a = its accelerations ((b_{i+1} - b_i) / (2 ds_i), a_0
 * = a0, a_{N-1} = 0 or, free_end, a_{N-2} clamped to [a_lo_end, a_hi_end]); returns the exact
 * jerk's largest excess over its limits, max(0, max_i(j_i - j_max,i), max_i(j_min,i - j_i)) with
 * j_i = (a_{i+1} - a_i) sqrt(max(b_i, 0)) / ds_i (a NaN hides its side, as in Python's max). */
double jp_slp_iterate(long n, const double *grid, const double *x, const double *lx, const double *ux, double tol,
                      double a0, long free_end, double a_lo_end, double a_hi_end, double *b, double *a)
{
    const long m = n - 1;
    const double *ds = grid + G_DS * m, *jmax = grid + G_JMAX * m, *jmin = grid + G_JMIN * m;
    for (long i = 0; i < n; ++i) {
        const double v = x[i];
        double w = v;
        if (v < lx[i] && v >= lx[i] - tol) w = lx[i];
        if (v > ux[i] && v <= ux[i] + tol) w = ux[i];
        b[i] = w;
    }
    for (long i = 0; i < m; ++i) a[i] = (b[i + 1] - b[i]) / (2.0 * ds[i]);
    if (free_end) {
        double v = a[m - 1];
        if (a_lo_end > v) v = a_lo_end;
        if (a_hi_end < v) v = a_hi_end;
        a[m] = v;
    } else {
        a[m] = 0.0;
    }
    a[0] = a0;
    double up = -INFINITY, lo = -INFINITY;
    int up_nan = 0, lo_nan = 0;
    for (long i = 0; i < m; ++i) {
        const double j = (a[i + 1] - a[i]) * sqrt(slp_maximum(b[i], 0.0)) / ds[i];
        const double du = j - jmax[i], dl = jmin[i] - j;
        if (du != du) up_nan = 1;
        else if (du > up) up = du;
        if (dl != dl) lo_nan = 1;
        else if (dl > lo) lo = dl;
    }
    double worst = 0.0; /* a side with a NaN is numpy's NaN, which Python's max passes over */
    if (!up_nan && up > worst) worst = up;
    if (!lo_nan && lo > worst) worst = lo;
    return worst;
}
