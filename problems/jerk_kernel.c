/* The jerk filter's two passes in C: exactly problems.jerk_filter._pass, step for step (and,
 * at the end, its merge's rollout, exactly _first_overrun_reference, the braking envelope of
 * the pre-check, exactly _braking_envelope_reference, and the safe obstacle model's earliest
 * arrivals, the forward pass with problems.obstacle_filter.plan_times).
 *
 * Same IEEE operations in the same order as the Python reference (compiled without
 * -ffast-math and with -ffp-contract=off, so no fused multiply-add changes a bit), and its
 * min/max (PY_MIN, PY_MAX of jerkplan_native.h: Python's choice of operand, so NaN and signed
 * zeros too give the same bits); the cube roots `rest` are computed by the caller with numpy,
 * as the reference does.
 *
 * All arrays have n points, except ds, rest_fw and rest_bw (n - 1 segments):
 *   rest_fw[i] = (6 ds[i] / j_max[i])^(1/3),  rest_bw[i] = (6 ds[i] / -j_min[i+1])^(1/3).
 * The backward pass runs from the end towards the start under the same limit v_lim (not under
 * the forward profile), from v_lim[n-1] at rest acceleration, with |a_min| and |j_min|, and is
 * written back in the forward direction (accelerations negated), as jerk_filter does with the
 * reversed arrays.
 */
#include <math.h>

#include "jerkplan_native.h"

#define STEP(v, a, h, jm, al, vc, rest)                    \
    do {                                                   \
        double dt = PY_MIN((h) / PY_MAX(v, 1e-6), (rest)); \
        double j = PY_MIN((jm), ((al) - a) / dt);          \
        v = v + a * dt + 0.5 * j * dt * dt;                \
        a = a + j * dt;                                    \
        if (v > (vc)) {                                    \
            v = (vc);                                      \
            a = 0.0;                                       \
        } else if (v < 0.0) {                              \
            v = 0.0;                                       \
            a = 0.0;                                       \
        }                                                  \
    } while (0)

/* The two passes are independent chains of dependent divisions (latency-bound): run in one
 * loop, step i of the forward pass beside step n-2-i of the backward pass, the processor
 * overlaps them (about twice as fast as one after the other). Each chain's operations and
 * their order are unchanged, so are the bits. */
void jerk_passes(long n, const double *ds, const double *v_lim, double v0, double a0,
                 const double *a_min, const double *a_max, const double *j_min, const double *j_max,
                 const double *rest_fw, const double *rest_bw,
                 double *v_fw, double *a_fw, double *v_bw, double *a_bw)
{
    if (n < 1) return;
    double vf = v0, af = a0;
    double vb = v_lim[n - 1], ab = 0.0;
    v_fw[0] = vf;
    a_fw[0] = af;
    v_bw[n - 1] = vb;
    a_bw[n - 1] = -ab;
    for (long i = 0, k = n - 2; i < n - 1; ++i, --k) {
        STEP(vf, af, ds[i], j_max[i], a_max[i + 1], v_lim[i + 1], rest_fw[i]);
        STEP(vb, ab, ds[k], -j_min[k + 1], -a_min[k], v_lim[k], rest_bw[k]);
        v_fw[i + 1] = vf;
        a_fw[i + 1] = af;
        v_bw[k] = vb;
        a_bw[k] = -ab;
    }
}

/* The merge's rollout: exactly problems.jerk_filter._first_overrun_reference (Python's max, its
 * float ** 2 through the C library's pow, math.sqrt), from the state (b, a) at point start: the
 * first point where the LP's hardest braking under the ceiling and jerk reference v ends above
 * v^2 (1 + 1e-9) + tol_b, or -1 once a <= 0 and b <= min_{j >= k} v_j^2 (it cannot rise again)
 * or at the end. settle (n) is workspace: its points after start get the suffix minima of v
 * (NaN as np.minimum propagates it). */
static double square(double x)
{
    static volatile double two = 2.0; /* pow(x, 2.0) itself: the compiler would make it x * x */
    return pow(x, two);
}

long jerk_overrun(long n, const double *ds, const double *v, const double *a_min, const double *j_min,
                  long start, double b, double a, double tol_b, double *settle)
{
    if (start < 0 || start >= n - 1) return -1;
    double low = v[n - 1];
    settle[n - 1] = low;
    for (long k = n - 2; k > start; --k) {
        const double x = v[k];
        if (x < low || isnan(x)) low = x;
        settle[k] = low;
    }
    for (long i = start; i < n - 1; ++i) {
        const double h = ds[i];
        const double b_next = PY_MAX(b + 2.0 * a * h, 0.0);
        const double ref = PY_MAX(v[i], sqrt(PY_MAX(b, 0.0)));
        double a_next = a_min[i + 1];
        if (ref > 0.0) a_next = PY_MAX(a_next, a + j_min[i] * h / ref);
        b = b_next;
        a = a_next;
        if (b > square(v[i + 1]) * (1 + 1e-9) + tol_b) return i + 1;
        if (a <= 0.0 && b <= square(settle[i + 1])) return -1;
    }
    return -1;
}

/* The braking envelope: exactly problems.jerk_filter._braking_envelope_reference (Python's max,
 * math.sqrt), the lower bound (b, a) of every trajectory of the discrete model at the n points:
 * from b[0] = b0 (the caller's v0 ** 2, as the reference computes it) and a[0] = a0,
 *   b[i+1] = max(b[i] + 2 a[i] ds[i], 0),
 *   a[i+1] = max(a_min[i+1], a[i] + j_min[i] ds[i] / sqrt(max(b[i], 0)))
 * with the jerk term only where jerk != 0 and the speed is > 0 (else a[i+1] = a_min[i+1]). One
 * chain of dependent square roots and divisions: about 8 ns a point where the reference loop
 * takes 0.8 us. */
void jerk_braking_envelope(long n, const double *ds, double b0, double a0, const double *a_min,
                           const double *j_min, long jerk, double *b_out, double *a_out)
{
    if (n < 1) return;
    double b = b0, a = a0;
    b_out[0] = b;
    a_out[0] = a;
    for (long i = 0; i < n - 1; ++i) {
        const double h = ds[i];
        const double b_next = PY_MAX(b + 2.0 * a * h, 0.0);
        const double v = sqrt(PY_MAX(b, 0.0));
        double a_next = a_min[i + 1];
        if (jerk && v > 0.0) a_next = PY_MAX(a_next, a + j_min[i] * h / v);
        b = b_next;
        a = a_next;
        b_out[i + 1] = b;
        a_out[i + 1] = a;
    }
}

/* The safe obstacle model's earliest arrivals: the forward pass of jerk_passes under v_lim,
 * met with v_lim (np.minimum), and the arrival times of problems.obstacle_filter.plan_times
 * along it, in one loop: exactly
 * plan_times(s, np.minimum(forward_pass_problem(problem), v_limit)). (Which zero np.minimum
 * keeps of -0.0 and 0.0 cannot show: a sum of speeds that is zero is not > 0 either way.)
 * t has n points. */
void jerk_earliest_times(long n, const double *ds, const double *v_lim, double v0, double a0,
                         const double *a_max, const double *j_max, const double *rest_fw, double *t)
{
    if (n < 1) return;
    double v = v0, a = a0;
    double here = np_minimum(v0, v_lim[0]);
    t[0] = 0.0;
    for (long i = 0; i < n - 1; ++i) {
        STEP(v, a, ds[i], j_max[i], a_max[i + 1], v_lim[i + 1], rest_fw[i]);
        const double next = np_minimum(v, v_lim[i + 1]);
        const double vsum = here + next;
        const double seg = vsum > 0 ? 2.0 * ds[i] / vsum : HUGE_VAL;
        t[i + 1] = i == 0 ? seg : t[i] + seg; /* (as np.cumsum: the first is seg itself) */
        here = next;
    }
}
