/* Joint-space path planning; see planner.h. The formulas are those the gateway's
 * trajectory module documents (gateway/trajectory/polynomial.py, multipoint.py,
 * base.py, interpolator.py, trapezoidal.py); this file is their only implementation. */
#include <math.h>
#include <stddef.h>

#include "planner.h"

/* duration * rate this close to an integer N counts as "exactly N periods": the
 * product is rounded, so e.g. 0.3 s at 10 Hz must not grow an extra sample a
 * rounding error away. */
#define GRID_ABS_TOL 1e-9
#define GRID_REL_TOL 1e-12

int acs_plan_abi(void) { return ACS_PLAN_ABI; }

/* Straight-line slope of joint j over segment k. */
static double slope(int n, const double *pr, const double *h, long k, int j)
{
    return (pr[(k + 1) * n + j] - pr[k * n + j]) / h[k];
}

static double sign(double x) { return (double)((x > 0.0) - (x < 0.0)); }

int acs_plan_via_velocities(int method, long p, int n, const double *pr, const double *h,
                            double *vel, double *work)
{
    long k, r;
    int j;
    if (p < 1 || (method != ACS_VIA_SPLINE && method != ACS_VIA_HEURISTIC)) return -1;
    if (p == 1) return 0;
    if (method == ACS_VIA_HEURISTIC) {
        for (k = 1; k < p; ++k) {
            for (j = 0; j < n; ++j) {
                const double a = slope(n, pr, h, k - 1, j), b = slope(n, pr, h, k, j);
                vel[k * n + j] = sign(a) * sign(b) > 0.0 ? 0.5 * (a + b) : 0.0;
            }
        }
        return 0;
    }
    /* Continuity of qdd at interior knot r + 1 (Bartels/de Boor form):
     *   h[r+1] v[r] + 2 (h[r] + h[r+1]) v[r+1] + h[r] v[r+2] = 3 (h[r+1] d[r] + h[r] d[r+1])
     * with the end velocities moved to the right-hand side. The matrix is diagonally
     * dominant, so elimination without pivoting is what LAPACK's dgtsv does; diag
     * (work) is its eliminated diagonal and the interior rows of vel its right-hand
     * side, then its solution. */
    {
        const long m = p - 1; /* unknowns */
        double *diag = work;
        for (r = 0; r < m; ++r) {
            double l = 0.0;
            diag[r] = 2.0 * (h[r] + h[r + 1]);
            if (r > 0) {
                l = h[r + 1] / diag[r - 1];
                diag[r] -= l * h[r - 1];
            }
            for (j = 0; j < n; ++j) {
                double y = 3.0 * (h[r + 1] * slope(n, pr, h, r, j) +
                                  h[r] * slope(n, pr, h, r + 1, j));
                if (r == 0) y -= h[1] * vel[j];
                if (r == m - 1) y -= h[p - 2] * vel[p * n + j];
                if (r > 0) y -= l * vel[r * n + j];
                vel[(r + 1) * n + j] = y;
            }
        }
        for (r = m - 1; r >= 0; --r) {
            for (j = 0; j < n; ++j) {
                const double y = vel[(r + 1) * n + j];
                vel[(r + 1) * n + j] = (r + 1 < m ? y - h[r] * vel[(r + 2) * n + j] : y) / diag[r];
            }
        }
    }
    return 0;
}

void acs_plan_via_accelerations(long p, int n, const double *vel, const double *h,
                                double *acc)
{
    long k;
    int j;
    for (k = 1; k < p; ++k) {
        for (j = 0; j < n; ++j) {
            acc[k * n + j] = (vel[(k + 1) * n + j] - vel[(k - 1) * n + j]) / (h[k - 1] + h[k]);
        }
    }
}

int acs_plan_pieces(int degree, long p, int n, const double *pr, const double *h,
                    const double *vel, const double *acc, double *c)
{
    long k;
    int i, j;
    if (degree != 3 && degree != 5) return -1;
    for (k = 0; k < p; ++k) {
        const double T = h[k];
        double *a = c + k * (long)(degree + 1) * n; /* a[i * n + j]: power i, joint j */
        for (j = 0; j < n; ++j) {
            const double q0 = pr[k * n + j], dq = pr[(k + 1) * n + j] - q0;
            const double v0 = vel[k * n + j], v1 = vel[(k + 1) * n + j];
            for (i = 2; i <= degree; ++i) a[i * n + j] = 0.0;
            a[j] = q0;
            a[n + j] = v0;
            if (degree == 3) {
                if (T > 0.0) {
                    a[2 * n + j] = 3.0 * dq / pow(T, 2.0) - (2.0 * v0 + v1) / T;
                    a[3 * n + j] = -2.0 * dq / pow(T, 3.0) + (v0 + v1) / pow(T, 2.0);
                }
            } else {
                const double a0 = acc[k * n + j], a1 = acc[(k + 1) * n + j];
                a[2 * n + j] = a0 / 2.0;
                if (T > 0.0) {
                    a[3 * n + j] = (20.0 * dq - (8.0 * v1 + 12.0 * v0) * T -
                                    (3.0 * a0 - a1) * pow(T, 2.0)) / (2.0 * pow(T, 3.0));
                    a[4 * n + j] = (-30.0 * dq + (14.0 * v1 + 16.0 * v0) * T +
                                    (3.0 * a0 - 2.0 * a1) * pow(T, 2.0)) / (2.0 * pow(T, 4.0));
                    a[5 * n + j] = (12.0 * dq - 6.0 * (v1 + v0) * T + (a1 - a0) * pow(T, 2.0)) /
                                   (2.0 * pow(T, 5.0));
                }
            }
        }
    }
    return 0;
}

/* Horner's scheme on the d-th derivative (d = 0, 1, 2) of sum_i a[i * n] tau^i, its
 * coefficients formed on the fly: a[i+1] (i+1), then (a[i+2] (i+2)) (i+1). */
static double horner(const double *a, int n_coef, int n, int d, double tau)
{
    int i;
    double out;
    if (n_coef <= d) return 0.0;
#define ACS_DCOEF(i) \
    (d == 0 ? a[(i) * n] : d == 1 ? a[((i) + 1) * n] * (double)((i) + 1) \
                                  : a[((i) + 2) * n] * (double)((i) + 2) * (double)((i) + 1))
    out = ACS_DCOEF(n_coef - 1 - d);
    for (i = n_coef - 2 - d; i >= 0; --i) {
        out *= tau;
        out += ACS_DCOEF(i);
    }
#undef ACS_DCOEF
    return out;
}

void acs_path_eval(long n_pieces, int n_coef, int n, const double *starts, const double *c,
                   long n_t, const double *t, double *q, double *qd, double *qdd)
{
    long s;
    int j;
    for (s = 0; s < n_t; ++s) {
        /* the last piece starting at or before t (searchsorted right, minus one) */
        long lo = 0, hi = n_pieces; /* starts[lo..hi) */
        const double ts = t[s];
        double tau;
        const double *a;
        while (hi - lo > 1) {
            const long mid = lo + (hi - lo) / 2;
            if (starts[mid] <= ts) lo = mid; else hi = mid;
        }
        tau = ts - starts[lo];
        a = c + lo * (long)n_coef * n;
        for (j = 0; j < n; ++j) {
            q[s * n + j] = horner(a + j, n_coef, n, 0, tau);
            if (qd) qd[s * n + j] = horner(a + j, n_coef, n, 1, tau);
            if (qdd) qdd[s * n + j] = horner(a + j, n_coef, n, 2, tau);
        }
    }
}

double acs_path_grid(double duration, double rate, int *exact)
{
    const double periods = duration * rate;
    double whole = nearbyint(periods); /* round half to even, as Python's round */
    /* math.isclose(periods, whole, rel_tol, abs_tol) */
    const double tol = fmax(GRID_REL_TOL * fmax(fabs(periods), fabs(whole)), GRID_ABS_TOL);
    *exact = fabs(periods - whole) <= tol;
    if (!*exact) whole = floor(periods);
    return whole + 1.0 + (*exact ? 0.0 : 1.0);
}

double acs_path_grid_time(double n_samples, double rate, double duration, double k)
{
    return k == n_samples - 1.0 ? duration : k / rate;
}

void acs_path_grid_times(long n_samples, double rate, double duration, double *t)
{
    long k;
    for (k = 0; k < n_samples; ++k) {
        t[k] = acs_path_grid_time((double)n_samples, rate, duration, (double)k);
    }
}

void acs_interp_coeffs(int n, double h, const double *node, double *coef)
{
    int j;
    const double *q0 = node, *v0 = node + n, *a0 = node + 2 * n;
    const double *q1 = node + 3 * n, *v1 = node + 4 * n, *a1 = node + 5 * n;
    /* coef[(3 p + r) n + j]: power p of s, output r (q, qd, qdd), joint j */
    for (j = 0; j < n; ++j) {
        /* q = (1-3s²+2s³) q_i + h(s-2s²+s³) qd_i + (3s²-2s³) q_i+1 + h(s³-s²) qd_i+1 */
        coef[j] = q0[j];
        coef[3 * n + j] = h * v0[j];
        coef[6 * n + j] = -3.0 * q0[j] + -2.0 * h * v0[j] + 3.0 * q1[j] + -h * v1[j];
        coef[9 * n + j] = 2.0 * q0[j] + h * v0[j] + -2.0 * q1[j] + h * v1[j];
        /* qd = d/dt of q = (1/h) d/ds */
        coef[n + j] = v0[j];
        coef[4 * n + j] = -6.0 / h * q0[j] + -4.0 * v0[j] + 6.0 / h * q1[j] + -2.0 * v1[j];
        coef[7 * n + j] = 6.0 / h * q0[j] + 3.0 * v0[j] + -6.0 / h * q1[j] + 3.0 * v1[j];
        coef[10 * n + j] = 0.0;
        /* qdd = (1-s) qdd_i + s qdd_i+1 */
        coef[2 * n + j] = a0[j];
        coef[5 * n + j] = -a0[j] + a1[j];
        coef[8 * n + j] = 0.0;
        coef[11 * n + j] = 0.0;
    }
}

void acs_interp_eval(int n, const double *coef, double s, double *out)
{
    int i;
    const double s2 = s * s, s3 = s * s * s;
    for (i = 0; i < 3 * n; ++i) {
        out[i] = coef[i] + s * coef[3 * n + i] + s2 * coef[6 * n + i] + s3 * coef[9 * n + i];
    }
}

int acs_lspb_plan(int n, const double *q0, const double *qf, const double *vmax,
                  const double *amax, double duration, int synchronise, double *t_min,
                  double *v, double *tb, double *tj, double *total, int *slowest)
{
    int j;
    double longest = 0.0;
    *slowest = 0;
    /* the minimum-time profile of each joint: into t_min, v, tb */
    for (j = 0; j < n; ++j) {
        const double d = fabs(qf[j] - q0[j]), vl = vmax[j], al = amax[j];
        /* D >= v²/a: a cruise phase at vmax exists (D = 0 is never a trapezoid) */
        const int reaches = d > 0.0 && d >= vl * vl / al;
        tb[j] = reaches ? vl / al : sqrt(d / al);
        t_min[j] = reaches ? d / vl + vl / al : 2.0 * tb[j];
        v[j] = reaches ? vl : al * tb[j];
        if (j == 0 || t_min[j] > longest) {
            longest = t_min[j];
            *slowest = j;
        }
    }
    if (!synchronise) {
        for (j = 0; j < n; ++j) tj[j] = t_min[j];
        *total = longest;
        return ACS_LSPB_OK;
    }
    *total = duration < 0.0 ? longest : duration;
    if (*total < longest) return ACS_LSPB_TOO_SHORT;
    for (j = 0; j < n; ++j) {
        const double T = *total, d = fabs(qf[j] - q0[j]), al = amax[j];
        tj[j] = T;
        /* a joint whose minimum time is the common time keeps its exact profile; the
         * rest cruise slower (the stable form of the quadratic's smaller root) */
        if (t_min[j] != T) {
            const double disc = sqrt(fmax(T * T - 4.0 * d / al, 0.0));
            const double denom = T + disc;
            v[j] = denom > 0.0 ? 2.0 * d / denom : 0.0;
            tb[j] = v[j] / al;
        }
    }
    return ACS_LSPB_OK;
}

void acs_lspb_eval(int n, const double *q0, const double *qf, const double *amax,
                   const double *v, const double *tb, const double *tj, long n_t,
                   const double *t, double *q, double *qd, double *qdd)
{
    long s;
    int j;
    for (s = 0; s < n_t; ++s) {
        const double ts = t[s];
        for (j = 0; j < n; ++j) {
            const double dir = sign(qf[j] - q0[j]), a = amax[j], to_go = tj[j] - ts;
            double *out_q = q + s * n + j, *out_qd = qd + s * n + j, *out_qdd = qdd + s * n + j;
            if (ts > tj[j]) { /* unsynchronised joints that already arrived hold their goal */
                *out_q = qf[j];
                *out_qd = 0.0;
                *out_qdd = 0.0;
            } else if (ts < tb[j]) {
                *out_q = q0[j] + dir * (0.5 * a) * (ts * ts);
                *out_qd = dir * a * ts;
                *out_qdd = dir * a;
            } else if (ts >= tj[j] - tb[j]) {
                /* at a phase switch the later phase (right-continuous, like the knots of a
                 * multi-segment path): a triangle's apex reports -amax, not 0 */
                *out_q = qf[j] - dir * (0.5 * a) * (to_go * to_go);
                *out_qd = dir * a * to_go;
                *out_qdd = -dir * a;
            } else {
                *out_q = q0[j] + dir * v[j] * (ts - 0.5 * tb[j]);
                *out_qd = dir * v[j];
                *out_qdd = 0.0;
            }
        }
    }
}
