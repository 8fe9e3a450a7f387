/* Cartesian straight-line tool paths; see cartesian.h. The formulas are those
 * gateway/trajectory/cartesian.py documents; this file is their only implementation,
 * compiled into every arm library and into the controller FMU. */
#include "cartesian.h"

#include <math.h>
#include <stddef.h>
#include <string.h>

#include "armcosim_gen.h"
#include "gen_call.h"
#include "ik.h"

#define CART_PI 3.14159265358979323846

/* Column-major (CasADi) 6x6 into row-major. */
static void cart_rows(const double *cm, double *rm)
{
    int i, j;
    for (i = 0; i < 6; ++i)
        for (j = 0; j < 6; ++j) rm[i * 6 + j] = cm[j * 6 + i];
}

static int cart_jacob0(const double *q, const double *k, double *J)
{
    double cm[36];
    const casadi_real *arg[2];
    casadi_real *res[1];
    arg[0] = q;
    arg[1] = k;
    res[0] = cm;
    if (ACS_GEN_CALL(acs_jacob0, 2, arg, 1, res) != 0) return -1;
    cart_rows(cm, J);
    return 0;
}

static int cart_jacob0_dot(const double *q, const double *qd, const double *k, double *Jd)
{
    double cm[36];
    const casadi_real *arg[3];
    casadi_real *res[1];
    arg[0] = q;
    arg[1] = qd;
    arg[2] = k;
    res[0] = cm;
    if (ACS_GEN_CALL(acs_jacob0_dot, 3, arg, 1, res) != 0) return -1;
    cart_rows(cm, Jd);
    return 0;
}

/* x = A^-1 b for a 6x6 row-major A, Gaussian elimination with partial pivoting (as
 * LAPACK's dgesv). Returns -1 for an exactly singular A. */
static int cart_solve(const double *A_in, const double *b, double *x)
{
    double A[6][7];
    int i, j, r;
    for (i = 0; i < 6; ++i) {
        for (j = 0; j < 6; ++j) A[i][j] = A_in[i * 6 + j];
        A[i][6] = b[i];
    }
    for (j = 0; j < 6; ++j) {
        int p = j;
        for (r = j + 1; r < 6; ++r)
            if (fabs(A[r][j]) > fabs(A[p][j])) p = r;
        if (A[p][j] == 0.0) return -1;
        if (p != j)
            for (i = 0; i < 7; ++i) {
                const double tmp = A[j][i];
                A[j][i] = A[p][i];
                A[p][i] = tmp;
            }
        for (r = j + 1; r < 6; ++r) {
            const double l = A[r][j] / A[j][j];
            for (i = j; i < 7; ++i) A[r][i] -= l * A[j][i];
        }
    }
    for (j = 5; j >= 0; --j) {
        double y = A[j][6];
        for (i = j + 1; i < 6; ++i) y -= A[j][i] * x[i];
        x[j] = y / A[j][j];
    }
    return 0;
}

/* Smallest singular value of a 6x6 row-major J: one-sided Jacobi (Hestenes) on its
 * columns, which converges to orthogonal columns whose norms are the singular values,
 * to full relative accuracy. */
static double cart_sigma_min(const double *J)
{
    double U[6][6]; /* U[c][r]: column c */
    int sweep, a, b, r;
    double smallest;
    for (r = 0; r < 6; ++r)
        for (a = 0; a < 6; ++a) U[a][r] = J[r * 6 + a];
    for (sweep = 0; sweep < 60; ++sweep) {
        int rotated = 0;
        for (a = 0; a < 5; ++a) {
            for (b = a + 1; b < 6; ++b) {
                double alpha = 0.0, beta = 0.0, gamma = 0.0;
                for (r = 0; r < 6; ++r) {
                    alpha += U[a][r] * U[a][r];
                    beta += U[b][r] * U[b][r];
                    gamma += U[a][r] * U[b][r];
                }
                if (fabs(gamma) <= 1e-15 * sqrt(alpha * beta) || gamma == 0.0) continue;
                rotated = 1;
                {
                    const double zeta = (beta - alpha) / (2.0 * gamma);
                    const double t = (zeta >= 0.0 ? 1.0 : -1.0) /
                                     (fabs(zeta) + sqrt(1.0 + zeta * zeta));
                    const double c = 1.0 / sqrt(1.0 + t * t), s = c * t;
                    for (r = 0; r < 6; ++r) {
                        const double ua = U[a][r], ub = U[b][r];
                        U[a][r] = c * ua - s * ub;
                        U[b][r] = s * ua + c * ub;
                    }
                }
            }
        }
        if (!rotated) break;
    }
    smallest = INFINITY;
    for (a = 0; a < 6; ++a) {
        double n = 0.0;
        for (r = 0; r < 6; ++r) n += U[a][r] * U[a][r];
        smallest = fmin(smallest, sqrt(n));
    }
    return smallest;
}

/* R = I + sin(angle) K + (1 - cos(angle)) K K, K the cross-product matrix of axis. */
static void cart_rotation(const double *axis, double angle, double *R)
{
    const double K[9] = {0.0, -axis[2], axis[1], axis[2], 0.0, -axis[0],
                         -axis[1], axis[0], 0.0};
    const double s = sin(angle), c1 = 1.0 - cos(angle);
    int i, j, m;
    for (i = 0; i < 3; ++i)
        for (j = 0; j < 3; ++j) {
            double kk = 0.0;
            for (m = 0; m < 3; ++m) kk += K[i * 3 + m] * K[m * 3 + j];
            R[i * 3 + j] = (i == j ? 1.0 : 0.0) + s * K[i * 3 + j] + c1 * kk;
        }
}

/* Axis and angle in [0, pi] of a rotation matrix R (row-major). */
static void cart_rotation_log(const double *R, double *axis, double *angle)
{
    const double c = fmax(-1.0, fmin(1.0, (R[0] + R[4] + R[8] - 1.0) / 2.0));
    *angle = acos(c);
    if (*angle < 1e-12) {
        axis[0] = 1.0;
        axis[1] = axis[2] = 0.0;
        *angle = 0.0;
    } else if (CART_PI - *angle < 1e-6) {
        /* near pi the antisymmetric part vanishes: the axis from R + I */
        int col = 0, i;
        double n = 0.0;
        for (i = 1; i < 3; ++i)
            if ((R[i * 4] + 1.0) / 2.0 > (R[col * 4] + 1.0) / 2.0) col = i;
        for (i = 0; i < 3; ++i) {
            axis[i] = (R[i * 3 + col] + (i == col ? 1.0 : 0.0)) / 2.0;
            n += axis[i] * axis[i];
        }
        n = sqrt(n);
        for (i = 0; i < 3; ++i) axis[i] /= n;
    } else {
        const double d = 2.0 * sin(*angle);
        axis[0] = (R[7] - R[5]) / d;
        axis[1] = (R[2] - R[6]) / d;
        axis[2] = (R[3] - R[1]) / d;
    }
}

void acs_cart_pose(const acs_cart_line *line, double s, double *T)
{
    double Rs[9];
    int i, j, m;
    cart_rotation(line->axis, s * line->angle, Rs);
    memset(T, 0, 16 * sizeof *T);
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            double v = 0.0;
            for (m = 0; m < 3; ++m) v += line->T0[i * 4 + m] * Rs[m * 3 + j];
            T[i * 4 + j] = v;
        }
        T[i * 4 + 3] = line->T0[i * 4 + 3] + s * line->dp[i];
    }
    T[15] = 1.0;
}

void acs_cart_scaling(const acs_cart_line *line, double t, double *out)
{
    const double T = line->duration;
    const double u = fmin(fmax(t / T, 0.0), 1.0);
    out[0] = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
    out[1] = 30.0 * u * u * (1.0 - u) * (1.0 - u) / T;
    out[2] = 60.0 * u * (1.0 - 3.0 * u + 2.0 * u * u) / (T * T);
}

/* The IK solution of pose T (row-major) nearest to q_prev into q_new: the smallest
 * largest joint difference, revolute differences wrapped to (-pi, pi] and added to
 * q_prev (continuous across +-pi). Returns ACS_CART_OK, UNREACHABLE or FAILED. */
static int cart_nearest(const acs_cart_line *line, const double *k, const double *T,
                        const double *q_prev, double *q_new)
{
    double Tc[16], sols[ACS_IK_MAX_SOLUTIONS * 6], best = INFINITY, d[6];
    int flags[ACS_IK_MAX_SOLUTIONS], reason = ACS_IK_OK, n, i, j, found = -1;
    for (i = 0; i < 4; ++i)
        for (j = 0; j < 4; ++j) Tc[j * 4 + i] = T[i * 4 + j];
    n = acs_ikine(Tc, k, sols, flags, &reason);
    if (n <= 0) return reason == ACS_IK_EVAL_FAILED ? ACS_CART_FAILED : ACS_CART_UNREACHABLE;
    for (i = 0; i < n; ++i) {
        double worst = 0.0;
        for (j = 0; j < 6; ++j) {
            double dj = sols[i * 6 + j] - q_prev[j];
            if (line->revolute[j] != 0.0) dj = atan2(sin(dj), cos(dj));
            worst = fmax(worst, fabs(dj));
        }
        if (worst < best) {
            best = worst;
            found = i;
        }
    }
    for (j = 0; j < 6; ++j) {
        d[j] = sols[found * 6 + j] - q_prev[j];
        if (line->revolute[j] != 0.0) d[j] = atan2(sin(d[j]), cos(d[j]));
        q_new[j] = q_prev[j] + d[j];
    }
    return ACS_CART_OK;
}

int acs_cart_plan(acs_cart_line *line, const double *k, const double *q_start,
                  const double *T1, double duration, double sigma_min,
                  const double *revolute, double *s_fail, double *detail)
{
    double cm[16], Rrel[9], T[16], J[36], q[6];
    const casadi_real *arg[2];
    casadi_real *res[1];
    int i, j, m, rc;
    long n;
    memset(line, 0, sizeof *line);
    *s_fail = 0.0;
    *detail = 0.0;
    line->duration = duration;
    line->sigma_min = sigma_min;
    for (j = 0; j < 6; ++j) line->revolute[j] = revolute[j];
    arg[0] = q_start;
    arg[1] = k;
    res[0] = cm;
    if (ACS_GEN_CALL(acs_fkine, 2, arg, 1, res) != 0) return ACS_CART_FAILED;
    for (i = 0; i < 4; ++i)
        for (j = 0; j < 4; ++j) line->T0[i * 4 + j] = cm[j * 4 + i];
    for (i = 0; i < 3; ++i) line->dp[i] = T1[i * 4 + 3] - line->T0[i * 4 + 3];
    /* R0^T R1 */
    for (i = 0; i < 3; ++i)
        for (j = 0; j < 3; ++j) {
            double v = 0.0;
            for (m = 0; m < 3; ++m) v += line->T0[m * 4 + i] * T1[m * 4 + j];
            Rrel[i * 3 + j] = v;
        }
    cart_rotation_log(Rrel, line->axis, &line->angle);
    /* the branch table: the IK solution followed along the path from q_start */
    memcpy(q, q_start, sizeof q);
    for (n = 0; n <= ACS_CART_CHECK_POINTS; ++n) {
        const double s = n == ACS_CART_CHECK_POINTS ? 1.0
                                                    : (double)n * (1.0 / ACS_CART_CHECK_POINTS);
        double q_new[6], sigma, jump = 0.0;
        acs_cart_pose(line, s, T);
        rc = cart_nearest(line, k, T, q, q_new);
        if (rc != ACS_CART_OK) {
            *s_fail = s;
            return rc;
        }
        if (cart_jacob0(q_new, k, J) != 0) return ACS_CART_FAILED;
        sigma = cart_sigma_min(J);
        if (sigma < sigma_min) {
            *s_fail = s;
            *detail = sigma;
            return ACS_CART_SINGULAR;
        }
        /* between neighbouring check points (1/400 of the path) the joints move little:
         * a jump is the nearest solution changing branch */
        for (j = 0; j < 6; ++j) jump = fmax(jump, fabs(q_new[j] - q[j]));
        if (n > 0 && jump > ACS_CART_BRANCH_JUMP) {
            *s_fail = s;
            return ACS_CART_BRANCH;
        }
        memcpy(q, q_new, sizeof q);
        memcpy(line->q_grid + n * 6, q, sizeof q);
    }
    return ACS_CART_OK;
}

int acs_cart_eval(const acs_cart_line *line, const double *k, long n_t, const double *t,
                  double *q, double *qd, double *qdd, double *s_fail)
{
    double w_dir[3], T[16], J[36], Jd[36], sc[3], xd[6], xdd[6];
    long it;
    int i, j;
    *s_fail = 0.0;
    for (i = 0; i < 3; ++i) {
        double v = 0.0;
        for (j = 0; j < 3; ++j) v += line->T0[i * 4 + j] * line->axis[j];
        w_dir[i] = v * line->angle;
    }
    for (it = 0; it < n_t; ++it) {
        double *qn = q + it * 6, *qdn = qd + it * 6, *qddn = qdd + it * 6;
        long lo = 0, hi = ACS_CART_CHECK_POINTS;
        int rc;
        acs_cart_scaling(line, t[it], sc);
        /* the first check point at or after s (searchsorted left) */
        while (lo < hi) {
            const long mid = lo + (hi - lo) / 2;
            const double sm = mid == ACS_CART_CHECK_POINTS
                                  ? 1.0 : (double)mid * (1.0 / ACS_CART_CHECK_POINTS);
            if (sm < sc[0]) lo = mid + 1; else hi = mid;
        }
        acs_cart_pose(line, sc[0], T);
        rc = cart_nearest(line, k, T, line->q_grid + lo * 6, qn);
        if (rc != ACS_CART_OK) {
            *s_fail = sc[0];
            return rc;
        }
        for (i = 0; i < 3; ++i) {
            xd[i] = line->dp[i] * sc[1];
            xd[3 + i] = w_dir[i] * sc[1];
            xdd[i] = line->dp[i] * sc[2];
            xdd[3 + i] = w_dir[i] * sc[2];
        }
        if (cart_jacob0(qn, k, J) != 0 || cart_solve(J, xd, qdn) != 0 ||
            cart_jacob0_dot(qn, qdn, k, Jd) != 0) {
            *s_fail = sc[0];
            return ACS_CART_FAILED;
        }
        for (i = 0; i < 6; ++i)
            for (j = 0; j < 6; ++j) xdd[i] -= Jd[i * 6 + j] * qdn[j];
        if (cart_solve(J, xdd, qddn) != 0) {
            *s_fail = sc[0];
            return ACS_CART_FAILED;
        }
    }
    return ACS_CART_OK;
}

long acs_cart_line_size(void) { return (long)sizeof(acs_cart_line); }
