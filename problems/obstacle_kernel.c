/* The velocity-limit filter in C: exactly problems.obstacle_filter._reference_loop, point by
 * point (the specification; same IEEE operations in the same order, compiled without fast-math
 * and fused multiply-add).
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
