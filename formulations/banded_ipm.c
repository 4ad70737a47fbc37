/* A primal-dual interior-point method (Mehrotra predictor-corrector) for linear programs and
 * convex quadratic programs
 *
 *     min c'x + x'Hx / 2   s.t.   lr <= M x <= ur,   lx <= x <= ux,
 *
 * whose rows each touch at most three consecutive columns (row k: columns start[k] ..
 * start[k] + 2, coefficients coef[3k .. 3k+2]). The filtered LP in b alone is of this form
 * (first and second differences of b), and H, when given, is pentadiagonal too (the QP's
 * pseudo-jerk penalty in b), so the normal equations (H + Sx + M' Ss M) dx = r are
 * pentadiagonal and each iteration is a banded Cholesky factorisation: O(n) work.
 *
 * Row activities s are variables tied by M x - s = 0 (allowed to be violated until
 * convergence: an infeasible-start method), so x and s only need to be strictly inside their
 * bounds. Infinite bounds are given as +-HUGE_VAL; columns with lx == ux are fixed (no barrier,
 * dx = 0); rows with lr == ur are not supported (the caller eliminates them).
 *
 * Converged means: rows and bounds hold to tol (relative to the size of the bounds) and a dual
 * bound certifies c'x within gap_tol (relative to 1 + |c'x|) of the optimum; see the loop.
 * Returns the iteration count (>= 0) on convergence, -1 when the iteration limit is reached,
 * -2 when the iterates diverge or no direction is left (infeasible or unbounded problems, or
 * a gap the rounding errors do not let the dual bound close). On return x holds the last
 * iterate, y the row multipliers and cert_out[0..2] the certified gap c'x + x'Hx/2 - D, the size
 * of the objective's terms it is relative to, and the objective itself (of the last point judged).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define ETA 0.995 /* fraction of the step to the boundary */

typedef struct {
    long n, m;
    const long *start;
    const double *coef;
} Rows;

/* out = M v */
static void mul(const Rows *R, const double *v, double *out)
{
    for (long k = 0; k < R->m; ++k) {
        const long j = R->start[k];
        const double *c = R->coef + 3 * k;
        double acc = c[0] * v[j];
        if (c[1] != 0.0) acc += c[1] * v[j + 1];
        if (c[2] != 0.0) acc += c[2] * v[j + 2];
        out[k] = acc;
    }
}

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
    }
}

/* Banded Cholesky of N = H + diag(sx) + M' diag(ss) M, stored as d (diagonal), e1 (j, j-1), e2 (j, j-2),
 * overwritten by the factor L (d: its diagonal). Fixed columns become identity rows. */
static void factor(const Rows *R, const double *sx, const double *ss, const unsigned char *fixed,
                   const double *h0, const double *h1, const double *h2, double *d, double *e1, double *e2)
{
    const long n = R->n;
    for (long j = 0; j < n; ++j) { /* H + Sx, then + M' Ss M */
        d[j] = sx[j] + h0[j];
        e1[j] = h1[j];
        e2[j] = h2[j];
    }
    for (long k = 0; k < R->m; ++k) {
        const long j = R->start[k];
        const double *c = R->coef + 3 * k;
        const double w = ss[k];
        d[j] += w * c[0] * c[0];
        if (c[1] != 0.0) {
            d[j + 1] += w * c[1] * c[1];
            e1[j + 1] += w * c[1] * c[0];
        }
        if (c[2] != 0.0) {
            d[j + 2] += w * c[2] * c[2];
            e1[j + 2] += w * c[2] * c[1];
            e2[j + 2] += w * c[2] * c[0];
        }
    }
    for (long j = 0; j < n; ++j)
        if (fixed[j]) {
            d[j] = 1.0;
            e1[j] = 0.0;
            e2[j] = 0.0;
            if (j + 1 < n) e1[j + 1] = 0.0;
            if (j + 2 < n) e2[j + 2] = 0.0;
        }
    double dmax = 0.0;
    for (long j = 0; j < n; ++j)
        if (d[j] > dmax) dmax = d[j];
    const double tiny = 1e-30 * (dmax > 1.0 ? dmax : 1.0);
    /* d becomes the inverse of L's diagonal: one division per column, the rest multiplies */
    for (long j = 0; j < n; ++j) {
        double l2 = 0.0, l1 = 0.0;
        if (j >= 2) l2 = e2[j] * d[j - 2];
        if (j >= 1) l1 = (e1[j] - (j >= 2 ? l2 * e1[j - 1] : 0.0)) * d[j - 1];
        double piv = d[j] - l1 * l1 - l2 * l2;
        /* a tiny pivot (a direction with no curvature left): skip it, as LP interior-point
         * codes do, instead of dividing by almost nothing */
        d[j] = piv > tiny ? 1.0 / sqrt(piv) : 1e-64;
        e1[j] = l1;
        e2[j] = l2;
    }
}

/* Solve L L' x = r in place (d holds the inverse of L's diagonal). */
static void back(long n, const double *d, const double *e1, const double *e2, double *r)
{
    for (long j = 0; j < n; ++j) {
        double v = r[j];
        if (j >= 1) v -= e1[j] * r[j - 1];
        if (j >= 2) v -= e2[j] * r[j - 2];
        r[j] = v * d[j];
    }
    for (long j = n - 1; j >= 0; --j) {
        double v = r[j];
        if (j + 1 < n) v -= e1[j + 1] * r[j + 1];
        if (j + 2 < n) v -= e2[j + 2] * r[j + 2];
        r[j] = v * d[j];
    }
}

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

long banded_lp_ipm(long n, long m, const long *start, const double *coef, const double *c,
                   const double *h0, const double *h1, const double *h2,
                   const double *lr, const double *ur, const double *lx, const double *ux,
                   long max_iter, double tol, double gap_tol, double *x, double *y, double *cert_out,
                   double *work, unsigned char *flags)
{
    Rows R = {n, m, start, coef};
    /* work layout (doubles): see the offsets below; flags: 5 masks */
    double *s = work, *zl = s + m, *zu = zl + n, *wl = zu + n, *wu = wl + m;
    double *xl = wu + m, *xu = xl + n, *sl = xu + n, *su = sl + m; /* slacks to the bounds */
    double *dx = su + m, *ds = dx + n, *dy = ds + m, *dzl = dy + m, *dzu = dzl + n, *dwl = dzu + n, *dwu = dwl + m;
    double *ax = dwu + m, *axd = ax + m, *rdx = axd + m, *rds = rdx + n, *rp = rds + m;
    double *sx = rp + m, *ss = sx + n, *rhs = ss + m, *tmp = rhs + n, *d = tmp + m, *e1 = d + n, *e2 = e1 + n;
    double *dxa = e2 + n, *dsa = dxa + n, *dzla = dsa + m, *dzua = dzla + n, *dwla = dzua + n, *dwua = dwla + m;
    double *rhos = dwua + m, *rhox = rhos + m, *iss = rhox + n, *mty = iss + m, *grad = mty + n;
    unsigned char *hxl = flags, *hxu = hxl + n, *fixed = hxu + n, *hsl = fixed + n, *hsu = hsl + m;

    long npairs = 0;
    int last_ok = 0;
    double best_dual = -HUGE_VAL;
    double scale_c = 1.0, scale_b = 1.0;
    for (long j = 0; j < n; ++j) {
        fixed[j] = (lx[j] == ux[j]);
        hxl[j] = !fixed[j] && isfinite(lx[j]);
        hxu[j] = !fixed[j] && isfinite(ux[j]);
        npairs += hxl[j] + hxu[j];
        if (fabs(c[j]) > scale_c) scale_c = fabs(c[j]);
        if (isfinite(lx[j]) && fabs(lx[j]) > scale_b) scale_b = fabs(lx[j]);
        if (isfinite(ux[j]) && fabs(ux[j]) > scale_b) scale_b = fabs(ux[j]);
    }
    for (long k = 0; k < m; ++k) {
        hsl[k] = isfinite(lr[k]);
        hsu[k] = isfinite(ur[k]);
        npairs += hsl[k] + hsu[k];
        if (hsl[k] && fabs(lr[k]) > scale_b) scale_b = fabs(lr[k]);
        if (hsu[k] && fabs(ur[k]) > scale_b) scale_b = fabs(ur[k]);
    }
    if (npairs == 0) npairs = 1;

    /* start: x in the middle of its bounds (or 1 from a finite one), s = M x pushed inside */
    for (long j = 0; j < n; ++j) {
        if (fixed[j]) x[j] = lx[j];
        else if (hxl[j] && hxu[j]) x[j] = 0.5 * (lx[j] + ux[j]);
        else if (hxl[j]) x[j] = lx[j] + 1.0;
        else if (hxu[j]) x[j] = ux[j] - 1.0;
        else x[j] = 0.0;
    }
    mul(&R, x, ax);
    for (long k = 0; k < m; ++k) {
        double v = ax[k];
        if (hsl[k] && hsu[k]) {
            double lo = lr[k] + 0.25 * (ur[k] - lr[k]), hi = ur[k] - 0.25 * (ur[k] - lr[k]);
            v = v < lo ? lo : (v > hi ? hi : v);
        } else if (hsl[k] && v < lr[k] + 1.0) v = lr[k] + 1.0;
        else if (hsu[k] && v > ur[k] - 1.0) v = ur[k] - 1.0;
        s[k] = v;
        y[k] = 0.0;
        wl[k] = hsl[k] ? 1.0 : 0.0;
        wu[k] = hsu[k] ? 1.0 : 0.0;
    }
    for (long j = 0; j < n; ++j) {
        zl[j] = hxl[j] ? 1.0 : 0.0;
        zu[j] = hxu[j] ? 1.0 : 0.0;
    }

    for (long it = 1; it <= max_iter; ++it) {
        /* slacks and residuals */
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
        mu /= (double)npairs;
        mul(&R, x, ax);
        mul_t(&R, y, mty);
        double res_p = 0.0, res_d = 0.0, pobj = 0.0, gx = 0.0, quad = 0.0;
        hess_mul(n, h0, h1, h2, x, grad);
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
            if (fabs(rp[k]) > res_p) res_p = fabs(rp[k]);
        }
#ifdef IPM_DEBUG
        fprintf(stderr, "it %ld mu %.3e res_p %.3e res_d %.3e pobj %.9e\n", it, mu, res_p, res_d, pobj);
#endif
        if (!isfinite(mu) || !isfinite(res_p) || !isfinite(res_d) || mu > 1e30) return -2;
        /* Converged when a dual bound proves it. For any row multipliers y, relaxing
         * M x = s gives the lower bound
         *     D(y) = sum_j min(u_j lx_j, u_j ux_j) + sum_k min(y_k lr_k, y_k ur_k),
         * u = c - M'y, minimised over the boxes (weak duality; -inf where a needed bound is
         * infinite). So c'x - D(y) <= tol (1 + |c'x|) with x feasible to tol is a certificate of
         * optimality that does not trust the dual residual, which rounding leaves at 1e-9 ..
         * 1e-4 of the multipliers' size on fine grids once the barrier weights reach ~1e12. */
        /* two candidates for y: the iterate, and w_l - w_u from the rows' bound multipliers
         * (they differ by the dual residual of s); either gives a valid bound */
        double dual = -HUGE_VAL;
        /* (only near convergence: far from it the bound is useless and costs a product) */
        const int near = res_p <= 1e-6 * scale_b && mu * (double)npairs <= 1e-3 * (1.0 + fabs(pobj));
        for (int cand = 0; cand < 2 * near; ++cand) {
            if (cand == 1 && pobj - (dual > best_dual ? dual : best_dual) <= gap_tol * (1.0 + fabs(pobj)))
                break; /* the first candidate proves it already */
            const double *yy = y;
            if (cand == 1) {
                for (long k = 0; k < m; ++k) tmp[k] = wl[k] - wu[k];
                mul_t(&R, tmp, rhs);
                yy = tmp;
            }
            const double *my = cand ? rhs : mty;
            double dv = 0.0;
            for (long k = 0; k < m && isfinite(dv); ++k) {
                if (yy[k] > 0.0) dv += hsl[k] ? yy[k] * lr[k] : -HUGE_VAL;
                else if (yy[k] < 0.0) dv += hsu[k] ? yy[k] * ur[k] : -HUGE_VAL;
            }
            for (long j = 0; j < n && isfinite(dv); ++j) {
                const double u = grad[j] - my[j];
                if (fixed[j]) dv += u * lx[j];
                else if (u > 0.0) dv += hxl[j] ? u * lx[j] : -HUGE_VAL;
                else if (u < 0.0) dv += hxu[j] ? u * ux[j] : -HUGE_VAL;
            }
            if (dv > dual) dual = dv;
        }
        /* convexity: f* >= f(x) + min over the feasible set of grad'(x* - x), and the LP bound
         * with cost grad bounds that minimum from below (for an LP, grad = c and this is D) */
        if (isfinite(dual)) dual += pobj - gx;
        if (dual > best_dual) best_dual = dual; /* a bound from any iteration stays valid */
        const double cert = pobj - best_dual;
        cert_out[0] = cert;
#ifdef IPM_DEBUG
        fprintf(stderr, "   cert %.3e rel %.3e\n", cert, cert / (1.0 + fabs(pobj)));
#endif
        /* the gap relative to the size of the objective's parts (a QP's progress and penalty
         * terms can nearly cancel: relative to their sum it would ask for more digits than
         * either term has) */
        const double size = 1.0 + fabs(pobj - quad) + fabs(quad);
        cert_out[1] = size;
        cert_out[2] = pobj;
        if (res_p <= tol * scale_b && cert <= gap_tol * size)
            return it - 1;
        last_ok = res_p <= 10.0 * tol * scale_b && cert <= gap_tol * size;

        /* the barrier weights and the factorisation, shared by both directions */
        /* from here on the slacks are used through their reciprocals: divisions are the
         * slowest operation of the loops */
        for (long j = 0; j < n; ++j) {
            xl[j] = 1.0 / xl[j];
            xu[j] = 1.0 / xu[j];
            sx[j] = (hxl[j] ? zl[j] * xl[j] : 0.0) + (hxu[j] ? zu[j] * xu[j] : 0.0) + 1e-14;
        }
        for (long k = 0; k < m; ++k) {
            sl[k] = 1.0 / sl[k];
            su[k] = 1.0 / su[k];
            ss[k] = (hsl[k] ? wl[k] * sl[k] : 0.0) + (hsu[k] ? wu[k] * su[k] : 0.0) + 1e-14;
            iss[k] = 1.0 / ss[k];
        }
        factor(&R, sx, ss, fixed, h0, h1, h2, d, e1, e2);

        double sigma_mu = 0.0;
        for (int pass = 0; pass < 2; ++pass) {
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
            }
            /* (Sx + M' Ss M) dx = -rho_x - M'(Ss rp + rho_s) */
            for (long k = 0; k < m; ++k) tmp[k] = ss[k] * rp[k] + rhos[k];
            mul_t(&R, tmp, rhs);
            for (long j = 0; j < n; ++j) rhs[j] = fixed[j] ? 0.0 : -rhox[j] - rhs[j];
            back(n, d, e1, e2, rhs);
            memcpy(dx, rhs, sizeof(double) * (size_t)n);
            /* dy = Ss (-rp - M dx) - rho_s,  ds = (-rho_s - dy) / Ss */
            mul(&R, dx, axd);
            for (long k = 0; k < m; ++k) {
                dy[k] = ss[k] * (-rp[k] - axd[k]) - rhos[k];
                ds[k] = (-rhos[k] - dy[k]) * iss[k];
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
            /* step lengths to the boundary: slack + a d(slack) >= 0 (slack = 1 / reciprocal) */
            double ap = 1.0, ad = 1.0;
            for (long j = 0; j < n; ++j) {
                if (hxl[j] && dx[j] * xl[j] * ap < -1.0) ap = -1.0 / (dx[j] * xl[j]);
                if (hxu[j] && dx[j] * xu[j] * ap > 1.0) ap = 1.0 / (dx[j] * xu[j]);
            }
            for (long k = 0; k < m; ++k) {
                if (hsl[k] && ds[k] * sl[k] * ap < -1.0) ap = -1.0 / (ds[k] * sl[k]);
                if (hsu[k] && ds[k] * su[k] * ap > 1.0) ap = 1.0 / (ds[k] * su[k]);
            }
            ad = max_step(n, zl, dzl, hxl, ad);
            ad = max_step(n, zu, dzu, hxu, ad);
            ad = max_step(m, wl, dwl, hsl, ad);
            ad = max_step(m, wu, dwu, hsu, ad);
            if (pass == 0) {
                /* predictor: sigma from the complementarity it would reach (Mehrotra) */
                double mu_aff = 0.0;
                for (long j = 0; j < n; ++j) {
                    if (hxl[j]) mu_aff += (x[j] - lx[j] + ap * dx[j]) * (zl[j] + ad * dzl[j]);
                    if (hxu[j]) mu_aff += (ux[j] - x[j] - ap * dx[j]) * (zu[j] + ad * dzu[j]);
                }
                for (long k = 0; k < m; ++k) {
                    if (hsl[k]) mu_aff += (s[k] - lr[k] + ap * ds[k]) * (wl[k] + ad * dwl[k]);
                    if (hsu[k]) mu_aff += (ur[k] - s[k] - ap * ds[k]) * (wu[k] + ad * dwu[k]);
                }
                mu_aff /= (double)npairs;
                double ratio = mu > 0.0 ? mu_aff / mu : 0.0;
                sigma_mu = ratio * ratio * ratio * mu;
                memcpy(dxa, dx, sizeof(double) * (size_t)n);
                memcpy(dsa, ds, sizeof(double) * (size_t)m);
                memcpy(dzla, dzl, sizeof(double) * (size_t)n);
                memcpy(dzua, dzu, sizeof(double) * (size_t)n);
                memcpy(dwla, dwl, sizeof(double) * (size_t)m);
                memcpy(dwua, dwu, sizeof(double) * (size_t)m);
                continue;
            }
            double check = ap + ad;
            for (long j = 0; j < n; ++j) check += dx[j];
            for (long k = 0; k < m; ++k) check += ds[k] + dy[k];
            if (!isfinite(check) || !(ap > 0.0)) {
                /* no usable direction left (the barrier weights overflow): stop at the current
                 * point, and say converged only if it nearly meets the criteria */
                return last_ok ? it - 1 : -2;
            }
            /* corrector: take the step, staying a little inside the boundary */
            ap = ap * ETA < 1.0 ? ap * ETA : 1.0;
            ad = ad * ETA < 1.0 ? ad * ETA : 1.0;
            for (long j = 0; j < n; ++j) {
                x[j] += ap * dx[j];
                zl[j] += ad * dzl[j];
                zu[j] += ad * dzu[j];
            }
            for (long k = 0; k < m; ++k) {
                s[k] += ap * ds[k];
                y[k] += ad * dy[k];
                wl[k] += ad * dwl[k];
                wu[k] += ad * dwu[k];
            }
        }
    }
    return -1;
}

/* The number of doubles and flag bytes banded_lp_ipm needs as work space. */
long banded_lp_ipm_work(long n, long m) { return 19 * n + 20 * m; }
long banded_lp_ipm_flags(long n, long m) { return 3 * n + 2 * m; }
