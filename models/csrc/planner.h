/* Joint-space path planning: the one implementation of the gateway's trajectory
 * arithmetic (armcosim.gateway.trajectory, through ctypes) and of the controller FMU's
 * (fmu_src/controller/planner_unit.c compiles this file into the FMU).
 *
 * Polynomial pieces (the paper's cubic, the quintic), via velocities (clamped spline,
 * Craig's heuristic) and accelerations, evaluation of piecewise polynomials with their
 * first two derivatives, the path-rate sample grid, and the servo-rate interpolation
 * of path samples (cubic Hermite for q and qd, linear for qdd), and the rest-to-rest
 * linear segment with parabolic blends (LSPB, trapezoidal velocity) per joint.
 *
 * Units: positions rad or m, times s, rates Hz. Arrays are row-major and shaped as
 * the comments say, n = number of joints. No allocation, no global state; the caller
 * checks every argument (finite values, times > 0 where stated).
 */
#ifndef ACS_PLANNER_H
#define ACS_PLANNER_H

#define ACS_PLAN_ABI 2

/* Via-velocity methods of acs_plan_via_velocities. */
#define ACS_VIA_SPLINE 0    /* clamped cubic spline: acceleration continuous too */
#define ACS_VIA_HEURISTIC 1 /* Craig: mean of the adjacent slopes, 0 where the sign changes */

int acs_plan_abi(void);

/* Via velocities of the p + 1 knots pr (p + 1, n) with segment times h (p), each > 0.
 * vel (p + 1, n): rows 0 and p hold the end velocities on entry and are kept; rows
 * 1 .. p-1 are written. work: at least p doubles (the spline's eliminated diagonal).
 * Returns 0, or -1 for an unknown method or p < 1. */
int acs_plan_via_velocities(int method, long p, int n, const double *pr, const double *h,
                            double *vel, double *work);

/* Heuristic via accelerations (quintic pieces): acc[k] = (vel[k+1] - vel[k-1]) /
 * (h[k-1] + h[k]) for k = 1 .. p-1; rows 0 and p of acc (p + 1, n) are the given end
 * accelerations and are kept. */
void acs_plan_via_accelerations(long p, int n, const double *vel, const double *h,
                                double *acc);

/* Ascending coefficients c (p, degree + 1, n) of the p pieces between the knots pr
 * (p + 1, n), piece k of duration h[k] >= 0 meeting vel (p + 1, n) and, for degree 5,
 * acc (p + 1, n) at its ends (acc unused for degree 3; may be NULL). A piece of
 * duration 0 is the constant pr[k] (with a2 = acc[k] / 2 for degree 5).
 * Returns 0, or -1 for a degree other than 3 or 5. */
int acs_plan_pieces(int degree, long p, int n, const double *pr, const double *h,
                    const double *vel, const double *acc, double *c);

/* q, qd, qdd (n_t, n) at local times t (n_t) of the piecewise polynomial with
 * n_pieces >= 1 pieces starting at starts (n_pieces, increasing, starts[0] = 0) with
 * ascending coefficients c (n_pieces, n_coef, n), n_coef >= 1: each time uses the
 * last piece starting at or before it (the first piece before 0), Horner's scheme on
 * the coefficients and on their derivatives. qd or qdd may be NULL. */
void acs_path_eval(long n_pieces, int n_coef, int n, const double *starts, const double *c,
                   long n_t, const double *t, double *q, double *qd, double *qdd);

/* The sample grid of a path of duration >= 0 s at rate > 0 Hz: sample k at k / rate,
 * the last one at exactly duration. If duration * rate is a whole number N (within
 * 1e-9, or 1e-12 relative) the grid has N + 1 samples (*exact = 1), else
 * floor(duration * rate) + 2 (*exact = 0: the last interval is shorter). Returns the
 * number of samples, as a double (no overflow for absurd rates: the caller bounds it). */
double acs_path_grid(double duration, double rate, int *exact);

/* Time (s) of sample k of a grid of n_samples samples (acs_path_grid). */
double acs_path_grid_time(double n_samples, double rate, double duration, double k);

/* The times t (n_samples) of the whole grid: t[k] = acs_path_grid_time(..., k). */
void acs_path_grid_times(long n_samples, double rate, double duration, double *t);

/* Coefficients coef (4, 3, n) per power of s = (t - t_i) / h of the set-point on one
 * path interval of length h > 0 between the samples node (2, 3, n): rows q_i, qd_i,
 * qdd_i, q_i+1, qd_i+1, qdd_i+1. q is the cubic Hermite through q_i, q_i+1 with slopes
 * qd_i, qd_i+1, qd its time derivative, qdd linear between qdd_i and qdd_i+1. */
void acs_interp_coeffs(int n, double h, const double *node, double *coef);

/* The set-point out (3, n) = (q, qd, qdd) at s in [0, 1) from coef (acs_interp_coeffs). */
void acs_interp_eval(int n, const double *coef, double s, double *out);

/* Why acs_lspb_plan refuses a plan (ACS_LSPB_OK when it does not). */
#define ACS_LSPB_OK 0
#define ACS_LSPB_TOO_SHORT 1 /* duration < the minimum time of joint *slowest */

/* Rest-to-rest LSPB of n joints from q0 to qf (n) within vmax, amax (n, each > 0).
 * Joint j moves D = |qf - q0|; with a cruise phase at vmax (D > 0 and D >= vmax² /
 * amax) its minimum time is D / vmax + vmax / amax, else (a triangle) 2 sqrt(D / amax).
 * Synchronised (synchronise != 0), every joint takes the time total = duration, or the
 * slowest joint's minimum time if duration < 0; a joint with slack keeps amax and
 * cruises at v = 2 D / (T + sqrt(T² - 4 D / amax)), the smaller root of
 * v² / amax - v T + D = 0; a joint whose minimum time is exactly total keeps its
 * minimum-time profile. Unsynchronised, each joint runs its minimum time (duration is
 * ignored) and total is the longest.
 * Out: t_min (n) minimum times (s), v (n) peak speeds |qd|, tb (n) blend (acceleration
 * = deceleration) times, tj (n) arrival times, *total (s), *slowest the first joint of
 * the longest minimum time. Returns ACS_LSPB_OK, or ACS_LSPB_TOO_SHORT (the outputs
 * but *total, *slowest and t_min then unset) if duration >= 0 is below t_min[*slowest]. */
int acs_lspb_plan(int n, const double *q0, const double *qf, const double *vmax,
                  const double *amax, double duration, int synchronise, double *t_min,
                  double *v, double *tb, double *tj, double *total, int *slowest);

/* q, qd, qdd (n_t, n) of the plan (acs_lspb_plan) at local times t (n_t), each in
 * [0, total]: acceleration at amax while t < tb, cruise at v, deceleration at amax
 * (written from the goal, so q(tj) = qf exactly) from tj - tb; at a switch the later
 * phase's values; a joint past its tj holds qf at rest. */
void acs_lspb_eval(int n, const double *q0, const double *qf, const double *amax,
                   const double *v, const double *tb, const double *tj, long n_t,
                   const double *t, double *q, double *qd, double *qdd);

#endif
