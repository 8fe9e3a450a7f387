/* Closed-form inverse kinematics, all solutions: the numeric half.
 *
 * The derivation is in models/symbolic/inverse.py. The generated acs_ik_* functions
 * give the decoupled target, the coefficients of the one univariate equation of
 * each case and the closed-form back-substitution; this file finds the real roots
 * (quadratic, cubic, quartic, and trigonometric equations of degree 1 or 2), does
 * every branch, validates each arm candidate by its wrist-centre residual, and
 * sorts the solutions.
 */
#include "ik.h"

#include <math.h>
#include <stddef.h>

#include "armcosim_gen.h"
#include "gen_call.h"

/* Special geometry (a1 = 0, sin alpha1 = 0, ...) when |e| <= GEOM_TOL; a robot near it
 * takes the special case and the Newton step on pc removes the model error, which
 * is better conditioned than the generic quartic's nearly double roots. Measured on
 * robots 1e-9 ... 1e-4 off a special geometry (tests/models/test_ikine.py), 1e-6 is
 * the crossover: 1e-9 and 1e-5 both lose more solutions near the workspace boundary. */
#define GEOM_TOL 1e-6
/* A relative discriminant within +-CLAMP is a double root (exact tangency). */
#define CLAMP_TOL 1e-13
/* Candidates are generous (near-real roots, slightly negative discriminants): the
 * wrist-centre residual decides. NEAR_REAL_TOL bounds the imaginary part of a root
 * taken as real, relative to 1 + |root|: a double root perturbed by rounding splits
 * by ~1e-8. */
#define NEAR_REAL_TOL 1e-6
#define REJECT_TOL 1e-8
/* Equation coefficients below ZERO_TOL * (their scale) are zero. */
#define ZERO_TOL 1e-12
/* Residual |pc(q) - pc| relative to (L + |pc|): polish above, reject above accept. */
#define POLISH_TOL 1e-13
#define ACCEPT_TOL 1e-11
#define POLISH_STEPS 2
/* |sin theta5| below this: wrist singular (orientation error of the representative
 * is at most this, in rad). */
#define WRIST_TOL 1e-10
/* Arm solutions whose joints all agree within this (rad, or relative to the length
 * scale) after wrapping are one: at an exact tangency (stretched elbow) rounding
 * splits the double root into two candidates ~1e-7 apart. */
#define DEDUP_TOL 1e-6
#define LIMIT_TOL 1e-10
/* T must be rigid to this tolerance. */
#define RIGID_TOL 1e-6
/* Prismatic joint values beyond this many length scales are not solutions of a real
 * arm (a nearly degenerate geometry, e.g. two almost parallel prismatic axes, needs
 * them, and loses their digits to cancellation). */
#define FAR_ROOT 1e4

#define IK_MAX_ARM 8 /* candidates: 4 roots x 2 branches */

#define IK_PI 3.14159265358979323846

typedef struct {
    double info[8]; /* kind, e1, e2, case table[4], L */
    double revolute[6];
    double qlim[12]; /* column-major 6 x 2: lo then hi */
} ik_robot;

typedef struct {
    double q[3];
    double cs[6];
    double res;
} ik_arm;

/* ---- real roots of polynomials --------------------------------------------- */

static double poly_eval(const double* c, int n, double x, double* deriv)
{
    /* c[0] + c[1] x + ... + c[n] x^n, Horner, with the derivative. */
    double p = c[n], dp = 0.0;
    int i;
    for (i = n - 1; i >= 0; --i) {
        dp = dp * x + p;
        p = p * x + c[i];
    }
    *deriv = dp;
    return p;
}

/* A few Newton steps on the polynomial, kept only while they reduce |p|. */
static double poly_polish(const double* c, int n, double x)
{
    int it;
    double dp, p = poly_eval(c, n, x, &dp);
    for (it = 0; it < 3 && p != 0.0; ++it) {
        double x_new, dp_new, p_new;
        if (dp == 0.0) break;
        x_new = x - p / dp;
        p_new = poly_eval(c, n, x_new, &dp_new);
        if (!(fabs(p_new) < fabs(p))) break;
        x = x_new;
        p = p_new;
        dp = dp_new;
    }
    return x;
}

/* a x^2 + b x + c = 0, a != 0. Roots are O(1) here (u = tan(phi/2) with the largest
 * |F| at u = inf, or a length over the arm's length scale), so a complex pair whose
 * imaginary part is tiny against 1 + |x| gives its real part (a double root perturbed
 * by rounding). Close real roots are kept apart: a genuine close pair (a robot near a
 * special geometry) differs in the other joints, and arm candidates are deduplicated
 * in joint space. */
static int solve_quadratic(double a, double b, double c, double* x)
{
    double re = -b / (2.0 * a), disc = b * b - 4.0 * a * c, half, qq;
    half = sqrt(fabs(disc)) / (2.0 * fabs(a));
    if (disc < 0.0) {
        if (!(half <= NEAR_REAL_TOL * (1.0 + fabs(re)))) return 0;
        x[0] = re;
        return 1;
    }
    if (half == 0.0) {
        x[0] = re;
        return 1;
    }
    qq = -0.5 * (b + copysign(sqrt(disc), b));
    x[0] = qq / a;
    x[1] = c / qq;
    return 2;
}

/* x^3 + a x^2 + b x + c = 0 (monic): real roots, a near-double pair as one. */
static int solve_cubic(double a, double b, double c, double* x)
{
    double Q = (a * a - 3.0 * b) / 9.0, R = (2.0 * a * a * a - 9.0 * a * b + 27.0 * c) / 54.0;
    double Q3 = Q * Q * Q, R2 = R * R, shift = a / 3.0, coef[4];
    int n, i;
    if (R2 < Q3) {
        double t = acos(fmax(-1.0, fmin(1.0, R / sqrt(Q3)))), m = -2.0 * sqrt(Q);
        x[0] = m * cos(t / 3.0) - shift;
        x[1] = m * cos((t + 2.0 * IK_PI) / 3.0) - shift;
        x[2] = m * cos((t - 2.0 * IK_PI) / 3.0) - shift;
        n = 3;
    } else {
        double A = -copysign(cbrt(fabs(R) + sqrt(R2 - Q3)), R), B = A != 0.0 ? Q / A : 0.0;
        x[0] = A + B - shift;
        n = 1;
        /* the complex pair -(A+B)/2 - a/3 +- i sqrt(3)/2 (A-B) is nearly a double root */
        if (0.8660254037844386 * fabs(A - B) <= NEAR_REAL_TOL * (1.0 + fabs(0.5 * (A + B) + shift)))
            x[n++] = -0.5 * (A + B) - shift;
    }
    coef[0] = c;
    coef[1] = b;
    coef[2] = a;
    coef[3] = 1.0;
    for (i = 0; i < n; ++i) x[i] = poly_polish(coef, 3, x[i]);
    return n;
}

/* Solve the 4x4 system A x = r in place (Gaussian elimination, partial pivoting). */
static int solve4(double A[4][5], double* x)
{
    int i, j, c;
    double big = 0.0;
    for (i = 0; i < 4; ++i)
        for (j = 0; j < 4; ++j)
            if (fabs(A[i][j]) > big) big = fabs(A[i][j]);
    for (c = 0; c < 4; ++c) {
        int piv = c;
        for (i = c + 1; i < 4; ++i)
            if (fabs(A[i][c]) > fabs(A[piv][c])) piv = i;
        if (!(fabs(A[piv][c]) > 1e-14 * big)) return -1;
        if (piv != c)
            for (j = 0; j < 5; ++j) {
                double t = A[c][j];
                A[c][j] = A[piv][j];
                A[piv][j] = t;
            }
        for (i = c + 1; i < 4; ++i) {
            double f = A[i][c] / A[c][c];
            for (j = c; j < 5; ++j) A[i][j] -= f * A[c][j];
        }
    }
    for (i = 3; i >= 0; --i) {
        double t = A[i][4];
        for (j = i + 1; j < 4; ++j) t -= A[i][j] * x[j];
        x[i] = t / A[i][i];
    }
    return 0;
}

/* Newton on the factorisation x^4 + a x^3 + b x^2 + c x + d = (x^2 + f[0] x + f[1])
 * (x^2 + f[2] x + f[3]). Refining the factors, not the roots, keeps a close root pair
 * (both in one factor) accurate: Ferrari alone loses about half the digits there. */
static void refine_factors(double a, double b, double c, double d, double* f)
{
    double scale = fabs(a) + fabs(b) + fabs(c) + fabs(d) + 1.0, err_old = HUGE_VAL;
    int it, i;
    for (it = 0; it < 6; ++it) {
        double A[4][5], dx[4], g[4], err;
        g[0] = f[0] + f[2] - a;
        g[1] = f[1] + f[3] + f[0] * f[2] - b;
        g[2] = f[0] * f[3] + f[2] * f[1] - c;
        g[3] = f[1] * f[3] - d;
        err = fabs(g[0]) + fabs(g[1]) + fabs(g[2]) + fabs(g[3]);
        if (!(err < err_old) || err <= 1e-17 * scale) break;
        err_old = err;
        A[0][0] = 1.0;  A[0][1] = 0.0;  A[0][2] = 1.0;  A[0][3] = 0.0;
        A[1][0] = f[2]; A[1][1] = 1.0;  A[1][2] = f[0]; A[1][3] = 1.0;
        A[2][0] = f[3]; A[2][1] = f[2]; A[2][2] = f[1]; A[2][3] = f[0];
        A[3][0] = 0.0;  A[3][1] = f[3]; A[3][2] = 0.0;  A[3][3] = f[1];
        for (i = 0; i < 4; ++i) A[i][4] = g[i];
        if (solve4(A, dx) != 0) break;
        for (i = 0; i < 4; ++i) f[i] -= dx[i];
    }
}

/* x^4 + a x^3 + b x^2 + c x + d = 0 (monic): Ferrari with the largest resolvent root
 * gives two real quadratic factors, refined by refine_factors, then solved. */
static int solve_quartic(double a, double b, double c, double d, double* x)
{
    double a2 = a * a, shift = a / 4.0;
    double p = b - 3.0 * a2 / 8.0;
    double q = c - a * b / 2.0 + a2 * a / 8.0;
    double r = d - a * c / 4.0 + a2 * b / 16.0 - 3.0 * a2 * a2 / 256.0;
    double m_roots[3], m, s2, coef[5], y[2][2], f[4];
    int n_m, i, j, n = 0;
    n_m = solve_cubic(-p / 2.0, -r, p * r / 2.0 - q * q / 8.0, m_roots);
    m = m_roots[0];
    for (i = 1; i < n_m; ++i)
        if (m_roots[i] > m) m = m_roots[i];
    s2 = 2.0 * m - p;
    /* factors y^2 + y[i][0] y + y[i][1] of the depressed quartic */
    if (s2 <= 1e-12 * (fabs(p) + fabs(m)) || q == 0.0) {
        /* q ~ 0: (y^2 + p/2)^2 = p^2/4 - r */
        double e = sqrt(fmax(p * p / 4.0 - r, 0.0));
        y[0][0] = 0.0;
        y[0][1] = p / 2.0 + e;
        y[1][0] = 0.0;
        y[1][1] = p / 2.0 - e;
    } else {
        double s = sqrt(s2), t = q / (2.0 * s);
        y[0][0] = -s;
        y[0][1] = m + t;
        y[1][0] = s;
        y[1][1] = m - t;
    }
    /* back to x = y - a/4: (x + a/4)^2 + A (x + a/4) + B */
    for (i = 0; i < 2; ++i) {
        f[2 * i] = a / 2.0 + y[i][0];
        f[2 * i + 1] = a2 / 16.0 + y[i][0] * shift + y[i][1];
    }
    refine_factors(a, b, c, d, f);
    coef[0] = d;
    coef[1] = c;
    coef[2] = b;
    coef[3] = a;
    coef[4] = 1.0;
    for (i = 0; i < 2; ++i) {
        double z[2];
        int nz = solve_quadratic(1.0, f[2 * i], f[2 * i + 1], z);
        for (j = 0; j < nz; ++j) x[n++] = poly_polish(coef, 4, z[j]);
    }
    return n;
}

/* Real roots of c[0] + ... + c[4] x^4; leading coefficients below tiny are zero. */
static int solve_poly(const double* c, double tiny, double* x)
{
    int deg = 4, n, i;
    double lead;
    while (deg > 0 && fabs(c[deg]) <= tiny) --deg;
    if (deg == 0) return 0;
    lead = c[deg];
    if (deg == 1) {
        x[0] = -c[0] / c[1];
        return 1;
    }
    if (deg == 2) return solve_quadratic(c[2], c[1], c[0], x);
    if (deg == 3) {
        n = solve_cubic(c[2] / lead, c[1] / lead, c[0] / lead, x);
    } else {
        n = solve_quartic(c[3] / lead, c[2] / lead, c[1] / lead, c[0] / lead, x);
    }
    for (i = 0; i < n; ++i) x[i] = poly_polish(c, deg, x[i]);
    return n;
}

/* ---- the stage-1 equations ---------------------------------------------------- */

/* F = A0 + A1 c + B1 s + A2 c2 + B2 s2 = 0: roots as (cos, sin) pairs. Sets *degenerate
 * when F does not depend on the angle. */
static int trig_roots(const double* coef, double scale, double (*xs)[2], int* degenerate)
{
    static const double cpsi[8] = {1.0, 0.70710678118654752, 0.0, -0.70710678118654752,
                                   -1.0, -0.70710678118654752, 0.0, 0.70710678118654752};
    static const double spsi[8] = {0.0, 0.70710678118654752, 1.0, 0.70710678118654752,
                                   0.0, -0.70710678118654752, -1.0, -0.70710678118654752};
    double A0 = coef[0], A1 = coef[1], B1 = coef[2], A2 = coef[3], B2 = coef[4];
    double amp1 = hypot(A1, B1), amp2 = hypot(A2, B2);
    int n = 0, i;
    *degenerate = 0;
    if (amp1 + amp2 <= ZERO_TOL * scale) {
        *degenerate = 1;
        return 0;
    }
    if (amp2 <= 1e-13 * (amp1 + fabs(A0))) {
        /* A1 c + B1 s = r cos(theta - phi0) = -A0 */
        double cc = -A0 / amp1, ss;
        if (fabs(cc) > 1.0 + REJECT_TOL) return 0;
        if (fabs(cc) >= 1.0 - CLAMP_TOL) {
            cc = copysign(1.0, cc);
            ss = 0.0;
        } else {
            ss = sqrt((1.0 - cc) * (1.0 + cc));
        }
        xs[n][0] = (A1 * cc - B1 * ss) / amp1;
        xs[n][1] = (B1 * cc + A1 * ss) / amp1;
        ++n;
        if (ss != 0.0) {
            xs[n][0] = (A1 * cc + B1 * ss) / amp1;
            xs[n][1] = (B1 * cc - A1 * ss) / amp1;
            ++n;
        }
        return n;
    }
    {
        /* theta = beta + phi, u = tan(phi/2); beta puts the largest sampled |F| at u = inf. */
        double best = -1.0, cb, sb, c2b, s2b, A1r, B1r, A2r, B2r, e[5], u[4];
        int k_best = 0, nu;
        for (i = 0; i < 8; ++i) {
            double c2 = cpsi[i] * cpsi[i] - spsi[i] * spsi[i], s2 = 2.0 * cpsi[i] * spsi[i];
            double F = fabs(A0 + A1 * cpsi[i] + B1 * spsi[i] + A2 * c2 + B2 * s2);
            if (F > best) {
                best = F;
                k_best = i;
            }
        }
        cb = -cpsi[k_best];
        sb = -spsi[k_best];
        c2b = cb * cb - sb * sb;
        s2b = 2.0 * cb * sb;
        A1r = A1 * cb + B1 * sb;
        B1r = -A1 * sb + B1 * cb;
        A2r = A2 * c2b + B2 * s2b;
        B2r = -A2 * s2b + B2 * c2b;
        e[4] = A0 - A1r + A2r;
        e[3] = 2.0 * B1r - 4.0 * B2r;
        e[2] = 2.0 * A0 - 6.0 * A2r;
        e[1] = 2.0 * B1r + 4.0 * B2r;
        e[0] = A0 + A1r + A2r;
        nu = solve_poly(e, 0.0, u);
        for (i = 0; i < nu; ++i) {
            double den = 1.0 + u[i] * u[i], cphi = (1.0 - u[i] * u[i]) / den,
                   sphi = 2.0 * u[i] / den;
            xs[n][0] = cb * cphi - sb * sphi;
            xs[n][1] = sb * cphi + cb * sphi;
            ++n;
        }
        return n;
    }
}

static int poly_roots(const double* coef, double scale, double (*xs)[2], int* degenerate)
{
    double x[4];
    int n, i, m = 0;
    *degenerate = 0;
    if (fabs(coef[1]) + fabs(coef[2]) + fabs(coef[3]) + fabs(coef[4]) <= ZERO_TOL * scale) {
        *degenerate = 1;
        return 0;
    }
    n = solve_poly(coef, 1e-14 * scale, x);
    for (i = 0; i < n; ++i) {
        if (!(fabs(x[i]) <= FAR_ROOT)) continue;
        xs[m][0] = x[i];
        xs[m][1] = 0.0;
        ++m;
    }
    return m;
}

/* ---- helpers ----------------------------------------------------------------- */

/* atan2(y, x) in (-pi, pi], within 3 ulp of libm's correctly rounded atan2, which
 * was a third of the solve time (4e7 random arguments, a tenth of them scaled by up
 * to 2^+-1000: 96 % equal, the rest 1-3 ulp, at most 4.4e-16 absolute; the rounding
 * of n - c m is what is left). With n = min(|x|, |y|) and
 * m = max: atan(n / m) = theta_k + atan(t), t = (n - c m) / (m + c n), c = tan(k
 * pi/16) the nearest centre and theta_k = atan(c) of the double c, so |t| <= tan(pi/32)
 * ~ 0.0985 and the Taylor series of atan to t^17 leaves an error below 5e-19 (an
 * alternating series: at most the first omitted term, t^19 / 19). The quadrant is a
 * table entry B + sg atan(t) (B = theta_k, pi/2 - theta_k, pi - theta_k or pi/2 +
 * theta_k in two parts, computed in 300-bit arithmetic), branch-free. Zeros, inf,
 * NaN and magnitudes where c m could lose bits (subnormal) or m + c n overflow go to
 * libm. */
static double ik_atan2(double y, double x)
{
    static const double cen[5] = {0.0, 0.198912367379658, 0.41421356237309503,
                                  0.6681786379192989, 1.0};
    /* index k + 5 swap + 10 (x < 0), swap = |y| > |x| */
    static const double base_hi[20] = {
        0.0, 0.19634954084936207, 0.39269908169872414, 0.5890486225480862,
        0.7853981633974483, 1.5707963267948966, 1.3744467859455345, 1.1780972450961724,
        0.9817477042468105, 0.7853981633974483, 3.141592653589793, 2.9452431127404313,
        2.748893571891069, 2.552544031041707, 2.356194490192345, 1.5707963267948966,
        1.7671458676442586, 1.9634954084936207, 2.159844949342983, 2.356194490192345};
    static const double base_lo[20] = {
        0.0, 6.846802412842648e-18, 3.060132146563891e-18, -5.412106055318847e-18,
        3.061616997868383e-17, 6.123233995736766e-17, 5.438553754452501e-17,
        5.817220781080377e-17, -4.437785644982915e-17, 3.061616997868383e-17,
        1.2246467991473532e-16, -1.0642672742313864e-16, 1.1940454776817144e-16,
        -9.416781895497714e-17, 9.184850993605148e-17, 6.123233995736766e-17,
        6.807914237021031e-17, 6.429247210393156e-17, -1.662243710229825e-16,
        9.184850993605148e-17};
    static const double sg[4] = {1.0, -1.0, -1.0, 1.0};
    double ax = fabs(x), ay = fabs(y), sw, n, m, c, t, z, z2, z4, p;
    int k, swap, q;
    /* min and max without a branch (it would be mispredicted half the time): one of
     * the products is an exact 0 */
    swap = ay > ax;
    sw = (double)swap;
    n = sw * ax + (1.0 - sw) * ay;
    m = sw * ay + (1.0 - sw) * ax;
    if (!(m >= 1e-290 && m <= 1e300)) return atan2(y, x);
    /* boundaries tan((2k + 1) pi/32) between the centres */
    k = (n > 0.09849140335716425 * m) + (n > 0.3033466836073424 * m)
        + (n > 0.5345111359507917 * m) + (n > 0.8206787908286604 * m);
    c = cen[k];
    t = (n - c * m) / (m + c * n);
    z = t * t;
    z2 = z * z;
    z4 = z2 * z2;
    /* atan(t) = t + t z P(z), P = -1/3 + z/5 - ... - z^7/17 (Estrin) */
    p = ((-1.0 / 3.0 + z * (1.0 / 5.0)) + z2 * (-1.0 / 7.0 + z * (1.0 / 9.0)))
        + z4 * ((-1.0 / 11.0 + z * (1.0 / 13.0)) + z2 * (-1.0 / 15.0 + z * (1.0 / 17.0)));
    q = swap + 2 * (signbit(x) != 0);
    k += 5 * q;
    return copysign(base_hi[k] + (base_lo[k] + sg[q] * (t + t * z * p)), y);
}

static double wrap_angle(double q)
{
    /* to (-pi, pi]; the fast paths (in range, or one period off, e.g. a wrist branch
     * theta + pi) give what the general formula gives there, without its slow ceil */
    double r;
    if (q > -IK_PI && q <= IK_PI) return q;
    if (q > IK_PI && q <= 3.0 * IK_PI)
        r = q - 2.0 * IK_PI;
    else if (q <= -IK_PI && q > -3.0 * IK_PI)
        r = q + 2.0 * IK_PI;
    else
        r = q - 2.0 * IK_PI * ceil((q - IK_PI) / (2.0 * IK_PI));
    if (r <= -IK_PI) r += 2.0 * IK_PI;
    if (r > IK_PI) r -= 2.0 * IK_PI;
    return r;
}

static double joint_diff(double a, double b, int revolute)
{
    return revolute ? fabs(wrap_angle(a - b)) : fabs(a - b);
}

/* Solve J x = r (3x3, column-major) by Gaussian elimination with partial pivoting. */
static int solve3(const double* J, const double* r, double* x)
{
    double A[3][4], big = 0.0;
    int i, j, c;
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            A[i][j] = J[i + 3 * j];
            if (fabs(A[i][j]) > big) big = fabs(A[i][j]);
        }
        A[i][3] = r[i];
    }
    for (c = 0; c < 3; ++c) {
        int piv = c;
        for (i = c + 1; i < 3; ++i)
            if (fabs(A[i][c]) > fabs(A[piv][c])) piv = i;
        if (!(fabs(A[piv][c]) > 1e-12 * big)) return -1;
        if (piv != c)
            for (j = 0; j < 4; ++j) {
                double t = A[c][j];
                A[c][j] = A[piv][j];
                A[piv][j] = t;
            }
        for (i = c + 1; i < 3; ++i) {
            double f = A[i][c] / A[c][c];
            for (j = c; j < 4; ++j) A[i][j] -= f * A[c][j];
        }
    }
    for (i = 2; i >= 0; --i) {
        double s = A[i][3];
        for (j = i + 1; j < 3; ++j) s -= A[i][j] * x[j];
        x[i] = s / A[i][i];
    }
    return 0;
}

/* Newton steps on pc(q1..q3) = pc for a candidate whose residual is not tiny; keeps
 * the best iterate (q, its cos/sin and residual). */
static int polish_arm(ik_arm* arm, const double* pc, const double* k, double tol)
{
    double q[3];
    int step, i;
    for (i = 0; i < 3; ++i) q[i] = arm->q[i];
    for (step = 0; step < POLISH_STEPS; ++step) {
        double pc_q[3], J[9], cs[6], r[3], dq[3], res;
        const double* arg[2];
        double* out[3];
        arg[0] = q;
        arg[1] = k;
        out[0] = pc_q;
        out[1] = J;
        out[2] = cs;
        if (ACS_GEN_CALL(acs_ik_arm, 2, arg, 3, out) != 0) return -1;
        for (i = 0; i < 3; ++i) r[i] = pc_q[i] - pc[i];
        if (step > 0) {
            res = sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
            if (!(res < arm->res)) break;
            arm->res = res;
            for (i = 0; i < 3; ++i) arm->q[i] = q[i];
            for (i = 0; i < 6; ++i) arm->cs[i] = cs[i];
            if (res <= tol) break;
        }
        if (solve3(J, r, dq) != 0) break;
        /* a step this large has left the basin of the closed-form root: stop */
        if (fabs(dq[0]) + fabs(dq[1]) + fabs(dq[2]) > 0.1) break;
        for (i = 0; i < 3; ++i) q[i] -= dq[i];
        if (step == POLISH_STEPS - 1) {
            /* evaluate the last step */
            arg[0] = q;
            if (ACS_GEN_CALL(acs_ik_arm, 2, arg, 3, out) != 0) return -1;
            for (i = 0; i < 3; ++i) r[i] = pc_q[i] - pc[i];
            res = sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
            if (res < arm->res) {
                arm->res = res;
                for (i = 0; i < 3; ++i) arm->q[i] = q[i];
                for (i = 0; i < 6; ++i) arm->cs[i] = cs[i];
            }
        }
    }
    return 0;
}

static int check_pose(const double* T)
{
    int i, j, l;
    for (i = 0; i < 16; ++i)
        if (!isfinite(T[i])) return 0;
    if (fabs(T[3]) > RIGID_TOL || fabs(T[7]) > RIGID_TOL || fabs(T[11]) > RIGID_TOL
        || fabs(T[15] - 1.0) > RIGID_TOL)
        return 0;
    for (i = 0; i < 3; ++i)
        for (j = i; j < 3; ++j) { /* R^T R is symmetric */
            double s = 0.0;
            for (l = 0; l < 3; ++l) s += T[l + 4 * i] * T[l + 4 * j];
            if (fabs(s - (i == j ? 1.0 : 0.0)) > RIGID_TOL) return 0;
        }
    /* a reflection is orthonormal too */
    return T[0] * (T[5] * T[10] - T[9] * T[6]) - T[4] * (T[1] * T[10] - T[9] * T[2])
               + T[8] * (T[1] * T[6] - T[5] * T[2])
           > 0.0;
}

static int lex_less(const double* a, const double* b, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        if (a[i] < b[i]) return 1;
        if (a[i] > b[i]) return 0;
    }
    return 0;
}

/* ---- the solver ----------------------------------------------------------------- */

static int stage1(const ik_robot* rb, int which, const double* pc, const double* k,
                  double (*xs)[2], int* n_roots, int* degenerate)
{
    double coef[6];
    const double* arg[2];
    double* out[1];
    int rc;
    arg[0] = pc;
    arg[1] = k;
    out[0] = coef;
    if (which == 0)
        rc = ACS_GEN_CALL(acs_ik_eq0, 2, arg, 1, out);
    else if (which == 1)
        rc = ACS_GEN_CALL(acs_ik_eq1, 2, arg, 1, out);
    else
        rc = ACS_GEN_CALL(acs_ik_eq2, 2, arg, 1, out);
    if (rc != 0) return -1;
    if (rb->info[0] == 0.0)
        *n_roots = trig_roots(coef, coef[5], xs, degenerate);
    else
        *n_roots = poly_roots(coef, coef[5], xs, degenerate);
    return 0;
}

static int back_substitute(int which, const double* pc, const double* x, const double* k,
                           double* q, double* cs, double* res, double* disc)
{
    const double clamp = CLAMP_TOL;
    const double* arg[4];
    double* out[4];
    arg[0] = pc;
    arg[1] = x;
    arg[2] = &clamp;
    arg[3] = k;
    out[0] = q;
    out[1] = cs;
    out[2] = res;
    out[3] = disc;
    if (which == 0) return ACS_GEN_CALL(acs_ik_back0, 4, arg, 4, out);
    if (which == 1) return ACS_GEN_CALL(acs_ik_back1, 4, arg, 4, out);
    return ACS_GEN_CALL(acs_ik_back2, 4, arg, 4, out);
}

static int arm_solutions(const ik_robot* rb, const double* pc, const double* k, ik_arm* arms,
                         int* reason)
{
    double xs[4][2], S, L = rb->info[7];
    int which, n_roots = 0, degenerate = 0, n_arm = 0, i, b, j;
    int z1 = fabs(rb->info[1]) <= GEOM_TOL, z2 = fabs(rb->info[2]) <= GEOM_TOL;
    which = (int)rb->info[3 + z1 + 2 * z2];
    if (which < 0) {
        *reason = ACS_IK_DEGENERATE;
        return 0;
    }
    if (stage1(rb, which, pc, k, xs, &n_roots, &degenerate) != 0) {
        *reason = ACS_IK_EVAL_FAILED;
        return 0;
    }
    if (degenerate) {
        *reason = ACS_IK_DEGENERATE;
        return 0;
    }
    S = L + sqrt(pc[0] * pc[0] + pc[1] * pc[1] + pc[2] * pc[2]);
    for (i = 0; i < n_roots; ++i) {
        double q[6], cs[12], res[2], disc[2], ang[3] = {0.0, 0.0, 0.0};
        int have_ang = 0;
        if (back_substitute(which, pc, xs[i], k, q, cs, res, disc) != 0) {
            *reason = ACS_IK_EVAL_FAILED;
            return 0;
        }
        for (b = 0; b < 2; ++b) {
            ik_arm cand;
            int dup = 0;
            if (!(disc[b] >= -REJECT_TOL)) continue;
            for (j = 0; j < 3; ++j) cand.q[j] = q[3 * b + j];
            for (j = 0; j < 3; ++j)
                if (rb->revolute[j] == 0.0 && !(fabs(cand.q[j]) <= FAR_ROOT * L)) dup = 1;
            if (dup) continue;
            for (j = 0; j < 6; ++j) cand.cs[j] = cs[6 * b + j];
            /* back-substitution gives q0; a revolute joint adds its angle (the root's
             * own joint has the same cos/sin in both branches: taken once) */
            for (j = 0; j < 3; ++j) {
                double c = cand.cs[2 * j], sn = cand.cs[2 * j + 1];
                if (rb->revolute[j] == 0.0) continue;
                if (!(have_ang && c == cs[2 * j] && sn == cs[2 * j + 1]
                      && signbit(sn) == signbit(cs[2 * j + 1])))
                    ang[j] = ik_atan2(sn, c);
                cand.q[j] += ang[j];
            }
            have_ang = b == 0;
            cand.res = res[b];
            if (!(cand.res <= POLISH_TOL * S)) {
                if (polish_arm(&cand, pc, k, POLISH_TOL * S) != 0) {
                    *reason = ACS_IK_EVAL_FAILED;
                    return 0;
                }
            }
            if (!(cand.res <= ACCEPT_TOL * S)) continue;
            for (j = 0; j < n_arm && !dup; ++j) {
                int l, same = 1;
                for (l = 0; l < 3 && same; ++l)
                    same = joint_diff(arms[j].q[l], cand.q[l], rb->revolute[l] != 0.0)
                           <= DEDUP_TOL * (rb->revolute[l] != 0.0 ? 1.0 : L);
                dup = same;
            }
            if (!dup && n_arm < IK_MAX_ARM) arms[n_arm++] = cand;
        }
    }
    if (n_arm == 0) *reason = ACS_IK_UNREACHABLE;
    return n_arm;
}

static int solve_pose(const double* T, const double* k, double* q_out, int* flags,
                      int* reason)
{
    ik_robot rb;
    ik_arm arms[IK_MAX_ARM];
    double pc[3], Rw[9];
    int arm_within[IK_MAX_ARM], order[IK_MAX_ARM];
    int n_arm, n = 0, i, j;
    *reason = ACS_IK_OK;
    if (!check_pose(T)) {
        *reason = ACS_IK_BAD_INPUT;
        return 0;
    }
    {
        const double* arg[2];
        double* out[3];
        arg[0] = k;
        out[0] = rb.info;
        out[1] = rb.revolute;
        out[2] = rb.qlim;
        if (ACS_GEN_CALL(acs_ik_info, 1, arg, 3, out) != 0) {
            *reason = ACS_IK_EVAL_FAILED;
            return 0;
        }
        arg[0] = T;
        arg[1] = k;
        out[0] = pc;
        out[1] = Rw;
        if (ACS_GEN_CALL(acs_ik_target, 2, arg, 2, out) != 0) {
            *reason = ACS_IK_EVAL_FAILED;
            return 0;
        }
        /* a non-finite k shows here without scanning all of it */
        for (i = 0; i < 9; ++i)
            if (!isfinite(Rw[i]) || (i < 3 && !isfinite(pc[i]))) {
                *reason = ACS_IK_BAD_INPUT;
                return 0;
            }
        if (!isfinite(rb.info[1]) || !isfinite(rb.info[2]) || !isfinite(rb.info[7])) {
            *reason = ACS_IK_BAD_INPUT;
            return 0;
        }
    }
    n_arm = arm_solutions(&rb, pc, k, arms, reason);
    /* Deterministic order: lexicographic in q. Kept arm solutions differ in some
     * joint (deduplicated), so sorting the arms by q1..q3 and then the wrist branches
     * of each arm by q4..q6 gives the full lexicographic order. */
    for (i = 0; i < n_arm; ++i) {
        int l, cur = i, within = 1;
        for (l = 0; l < 3; ++l) {
            double v = arms[i].q[l];
            if (rb.revolute[l] != 0.0) v = wrap_angle(v);
            arms[i].q[l] = v;
            within &= (v >= rb.qlim[l] - LIMIT_TOL) & (v <= rb.qlim[6 + l] + LIMIT_TOL);
        }
        arm_within[i] = within;
        order[i] = i;
        for (j = i; j > 0 && lex_less(arms[cur].q, arms[order[j - 1]].q, 3); --j)
            order[j] = order[j - 1];
        order[j] = cur;
    }
    for (i = 0; i < n_arm && n < ACS_IK_MAX_SOLUTIONS; ++i) {
        const ik_arm* arm = &arms[order[i]];
        double qw[6], yx[6], sigma, sb;
        const double* arg[3];
        double* out[4];
        int singular, n_branch, first, b, l, within[2];
        arg[0] = arm->cs;
        arg[1] = Rw;
        arg[2] = k;
        out[0] = yx;
        out[1] = qw;
        out[2] = &sigma;
        out[3] = &sb;
        if (ACS_GEN_CALL(acs_ik_wrist, 3, arg, 4, out) != 0) {
            *reason = ACS_IK_EVAL_FAILED;
            return 0;
        }
        singular = sb < WRIST_TOL;
        if (!singular) {
            /* q = q0 + (theta4, -+sigma b, c) for the two branches */
            double a = ik_atan2(yx[0], yx[1]), bb = sigma * ik_atan2(yx[2], yx[3]),
                   c = ik_atan2(yx[4], yx[5]);
            qw[0] += a;
            qw[1] -= bb;
            qw[2] += c;
            qw[3] += a;
            qw[4] += bb;
            qw[5] += c;
        } else {
            out[0] = qw;
            if (ACS_GEN_CALL(acs_ik_wrist_sing, 3, arg, 1, out) != 0) {
                *reason = ACS_IK_EVAL_FAILED;
                return 0;
            }
        }
        n_branch = singular ? 1 : 2;
        for (b = 0; b < n_branch; ++b) {
            within[b] = arm_within[order[i]];
            for (l = 0; l < 3; ++l) {
                double v = wrap_angle(qw[3 * b + l]); /* wrist joints are revolute */
                qw[3 * b + l] = v;
                within[b] &= (v >= rb.qlim[3 + l] - LIMIT_TOL) & (v <= rb.qlim[9 + l] + LIMIT_TOL);
            }
        }
        first = n_branch == 2 && lex_less(qw + 3, qw, 3);
        for (b = 0; b < n_branch && n < ACS_IK_MAX_SOLUTIONS; ++b) {
            int w = first ? 1 - b : b;
            for (l = 0; l < 3; ++l) q_out[6 * n + l] = arm->q[l];
            for (l = 0; l < 3; ++l) q_out[6 * n + 3 + l] = qw[3 * w + l];
            flags[n] = (within[w] ? ACS_IK_WITHIN_LIMITS : 0)
                       | (singular ? ACS_IK_WRIST_SINGULAR : 0);
            ++n;
        }
    }
    return n;
}

int acs_ikine(const double* T, const double* k, double* q, int* flags, int* reason)
{
    int why = ACS_IK_BAD_INPUT, n = 0;
    if (T != NULL && k != NULL && q != NULL && flags != NULL) n = solve_pose(T, k, q, flags, &why);
    if (reason != NULL) *reason = why;
    return n;
}

int acs_ikine_ws(acs_ik_workspace* ws)
{
    double Tc[16];
    int flags[ACS_IK_MAX_SOLUTIONS], n = 0, i, j;
    if (ws == NULL) return 0;
    ws->reason = ACS_IK_BAD_INPUT;
    if (ws->k == NULL) return 0;
    for (i = 0; i < 4; ++i)
        for (j = 0; j < 4; ++j) Tc[i + 4 * j] = ws->T[4 * i + j];
    n = solve_pose(Tc, ws->k, ws->q, flags, &ws->reason);
    for (i = 0; i < n; ++i) {
        ws->flags[i] = (flags[i] & ACS_IK_WITHIN_LIMITS) != 0;
        ws->flags[ACS_IK_MAX_SOLUTIONS + i] = (flags[i] & ACS_IK_WRIST_SINGULAR) != 0;
    }
    return n;
}

void acs_ikine_ws_layout(long* layout)
{
    if (layout == NULL) return;
    layout[0] = (long)sizeof(acs_ik_workspace);
    layout[1] = (long)offsetof(acs_ik_workspace, T);
    layout[2] = (long)offsetof(acs_ik_workspace, k);
    layout[3] = (long)offsetof(acs_ik_workspace, q);
    layout[4] = (long)offsetof(acs_ik_workspace, flags);
    layout[5] = (long)offsetof(acs_ik_workspace, reason);
}

int acs_ikine_batch(long n, const double* T, const double* k, double* q, int* flags, int* nsol,
                    int* reason)
{
    long i;
    int j;
    if (n < 0 || T == NULL || k == NULL || q == NULL || flags == NULL || nsol == NULL
        || reason == NULL)
        return -1;
    for (i = 0; i < n; ++i) {
        double* qi = q + i * 6 * ACS_IK_MAX_SOLUTIONS;
        int* fi = flags + i * ACS_IK_MAX_SOLUTIONS;
        nsol[i] = solve_pose(T + 16 * i, k, qi, fi, reason + i);
        for (j = nsol[i]; j < ACS_IK_MAX_SOLUTIONS; ++j) {
            int l;
            for (l = 0; l < 6; ++l) qi[6 * j + l] = NAN;
            fi[j] = 0;
        }
    }
    return 0;
}

const char* acs_ikine_reason_name(int reason)
{
    static const char* names[ACS_IK_N_REASONS] = {"ok", "unreachable", "bad input",
                                                  "degenerate", "evaluation failed"};
    return reason >= 0 && reason < ACS_IK_N_REASONS ? names[reason] : "unknown";
}

void acs_ikine_constants(int* max_solutions, int* flag_within_limits, int* flag_wrist_singular)
{
    if (max_solutions != NULL) *max_solutions = ACS_IK_MAX_SOLUTIONS;
    if (flag_within_limits != NULL) *flag_within_limits = ACS_IK_WITHIN_LIMITS;
    if (flag_wrist_singular != NULL) *flag_wrist_singular = ACS_IK_WRIST_SINGULAR;
}
