/* The velocity-limit filter in C: exactly problems.obstacle_filter._reference_loop, point by
 * point (the specification; same IEEE operations in the same order, compiled without fast-math
 * and fused multiply-add); below it, the safe obstacle model's two steps, plan_times and
 * obstacle_along, exactly their numpy references (_plan_times_reference, _along_reference).
 *
 * n points s, v_road; m obstacles given by s_in, t_in, t_out, s_out, v (s_out computed by the
 * caller as Obstacle.s_out). Writes v_hat and t (n each), relevant (m: -1 undecided, 0 cut in
 * behind, 1 ahead) and ev (m x 6, row-major: s_alpha, t_alpha, v_alpha, s_beta, t_beta,
 * stop_at; NaN where the loop has None).
 */
#include <math.h>

#include "jerkplan_native.h"

static double segment_time(double ds, double v_here, double v_next)
{
    if (v_here > 0) return ds / v_here;
    if (v_next > 0) return 2.0 * ds / v_next;
    return HUGE_VAL;
}

void obstacle_filter(long n, const double *s, const double *v_road, long m, const double *s_in,
                     const double *t_in, const double *t_out, const double *s_out, const double *vo,
                     double d_alpha, double d_beta, double *v_hat, double *t, long *relevant, double *ev)
{
    for (long k = 0; k < m; ++k) {
        relevant[k] = -1;
        for (int q = 0; q < 6; ++q) ev[6 * k + q] = NAN;
    }
    int stopped = 0;
    for (long i = 0; i < n; ++i) {
        const double s_i = s[i];
        if (i > 0) t[i] = t[i - 1] + segment_time(s_i - s[i - 1], v_hat[i - 1], v_road[i]);
        else t[i] = 0.0;
        const double t_i = t[i];
        if (stopped) {
            v_hat[i] = 0.0;
            continue;
        }
        double limit = v_road[i];
        int stop_now = 0;
        for (long k = 0; k < m; ++k) {
            double *e = ev + 6 * k;
            if (relevant[k] < 0 && t_i >= t_in[k]) {
                /* decide once, when the obstacle appears: ahead of the ego, or cut in behind? */
                double s_ego;
                if (i == 0) s_ego = s_i;
                else if (isinf(t_i)) s_ego = s[i - 1];
                else {
                    const double w = (t_in[k] - t[i - 1]) / (t_i - t[i - 1]);
                    s_ego = s[i - 1] + w * (s_i - s[i - 1]);
                }
                relevant[k] = s_ego <= s_in[k];
            }
            if (relevant[k] != 1 || !(t_in[k] <= t_i && t_i <= t_out[k])) continue;
            const double gap = s_in[k] + vo[k] * (t_i - t_in[k]) - s_i;
            if (gap <= d_beta) {
                if (isnan(e[3])) {
                    e[3] = s_i;
                    e[4] = t_i;
                }
                if (vo[k] < limit) limit = vo[k];
                if (vo[k] <= 0.0) e[5] = s_i;
            } else if (gap <= d_alpha) {
                if (isnan(e[2])) {
                    e[0] = s_i;
                    e[1] = t_i;
                    e[2] = t_i < t_out[k] ? (s_out[k] - s_i) / (t_out[k] - t_i) : HUGE_VAL;
                }
                if (e[2] < limit) limit = e[2];
            }
        }
        v_hat[i] = limit;
        for (long k = 0; k < m; ++k)
            if (!isnan(ev[6 * k + 5])) stop_now = 1;
        if (stop_now) {
            stopped = 1; /* waiting for a static obstacle: the plan ends in a stop */
            v_hat[i] = 0.0;
        }
    }
}

/* Arrival times of a profile v with the exact segment time 2 ds / (v_i + v_{i+1}): exactly
 * problems.obstacle_filter._plan_times_reference (np.diff, the where of a non-positive or NaN
 * sum to inf, np.cumsum: sequential sums). n >= 1 points. */
void plan_times(long n, const double *s, const double *v, double *t)
{
    if (n < 1) return;
    t[0] = 0.0;
    for (long i = 0; i + 1 < n; ++i) {
        const double vsum = v[i] + v[i + 1];
        const double seg = vsum > 0 ? 2.0 * (s[i + 1] - s[i]) / vsum : HUGE_VAL;
        t[i + 1] = i == 0 ? seg : t[i] + seg; /* (cumsum starts at seg, not at 0 + seg: -0.0) */
    }
}

/* The rule of velocity_limit_along along given times: exactly
 * problems.obstacle_filter._along_reference for the obstacles it did not ignore, obstacle after
 * obstacle. n points s, t (the times: any values; a point is in an obstacle's window when t is
 * finite and <= t_out); m obstacles as in obstacle_filter; relevant[k] != 0 for those the caller
 * found ahead of the reference when they enter (the others are skipped). Lowers v_hat (n) in
 * place; writes ev (m x 6, as obstacle_filter: s_alpha, t_alpha, v_alpha, s_beta, t_beta,
 * stop_at; NaN where not reached). */
static double gap_at(double s_i, double t_i, double s_in, double t_in, double vo)
{
    const double t_w = PY_MAX(t_i, t_in); /* np.maximum of two finite values */
    return s_in + vo * (t_w - t_in) - s_i;
}

void obstacle_along(long n, const double *s, const double *t, long m, const double *s_in,
                    const double *t_in, const double *t_out, const double *s_out, const double *vo,
                    const double *relevant, double d_alpha, double d_beta, double *v_hat, double *ev)
{
    for (long k = 0; k < m; ++k) {
        double *e = ev + 6 * k;
        for (int q = 0; q < 6; ++q) e[q] = NAN;
        if (relevant[k] == 0.0) continue;
        long first_alpha = -1, first_beta = -1;
        for (long i = 0; i < n; ++i) {
            if (!(isfinite(t[i]) && t[i] <= t_out[k])) continue;
            const double gap = gap_at(s[i], t[i], s_in[k], t_in[k], vo[k]);
            if (gap <= d_beta) {
                if (first_beta < 0) first_beta = i;
            } else if (gap <= d_alpha && first_alpha < 0) {
                first_alpha = i;
            }
        }
        if (first_alpha >= 0) {
            const long i = first_alpha;
            const double v_alpha = t[i] < t_out[k] ? (s_out[k] - s[i]) / (t_out[k] - t[i]) : HUGE_VAL;
            for (long j = i; j < n; ++j) {
                if (!(isfinite(t[j]) && t[j] <= t_out[k])) continue;
                const double gap = gap_at(s[j], t[j], s_in[k], t_in[k], vo[k]);
                if (gap > d_beta && gap <= d_alpha) v_hat[j] = np_minimum(v_hat[j], v_alpha);
            }
            e[0] = s[i];
            e[1] = t[i];
            e[2] = v_alpha;
        }
        if (first_beta >= 0) {
            const long i = first_beta;
            e[3] = s[i];
            e[4] = t[i];
            if (vo[k] <= 0.0) {
                for (long j = i; j < n; ++j) v_hat[j] = 0.0; /* wait behind it: the plan ends in a stop */
                e[5] = s[i];
            } else {
                for (long j = i; j < n; ++j) {
                    if (!(isfinite(t[j]) && t[j] <= t_out[k])) continue;
                    if (gap_at(s[j], t[j], s_in[k], t_in[k], vo[k]) <= d_beta) v_hat[j] = np_minimum(v_hat[j], vo[k]);
                }
            }
        }
    }
}
