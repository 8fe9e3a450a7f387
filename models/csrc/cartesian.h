/* Cartesian straight-line tool paths through the closed-form IK: the one implementation
 * of armcosim.gateway.trajectory.CartesianLine (through the arm type's library) and of
 * the controller FMU's Cartesian path (fmu_src/controller/cartesian_unit.c compiles this
 * file, ik.c and the generated functions it calls into the FMU).
 *
 * The tool moves on the straight line from T0 = fkine(q_start) to T1 while its
 * orientation turns about one fixed axis (slerp), both along the quintic time scaling
 * s(t) = 10u^3 - 15u^4 + 6u^5 (u = t / duration). Joint values are the IK solution
 * (acs_ikine) nearest to a reference q (largest joint difference, revolute joints
 * compared modulo 2 pi, continued across +-pi); joint rates solve J qd = xd and
 * J qdd = xdd - Jd qd (paper eqs. 16, 18). Planning follows the IK branch from q_start
 * over ACS_CART_CHECK_POINTS + 1 evenly spaced s and refuses a path that leaves the
 * workspace, where the smallest singular value of J drops below sigma_min, or where
 * the nearest solution jumps by more than ACS_CART_BRANCH_JUMP (a branch switch);
 * evaluation at a time starts from the branch table's entry at the first check point
 * at or after its s.
 *
 * Poses here are 4x4 row-major (NumPy's order); positions m, angles rad, times s. No
 * allocation, no global state; the caller checks the arguments (finite, T1 rigid,
 * duration > 0).
 */
#ifndef ACS_CARTESIAN_H
#define ACS_CARTESIAN_H

#define ACS_CART_CHECK_POINTS 400 /* intervals of the branch table (plus both ends) */
#define ACS_CART_BRANCH_JUMP 0.2  /* rad or m between check points: a branch switch */
#define ACS_CART_SIGMA_MIN 1e-3   /* default smallest singular value of J allowed */

/* Why a plan or an evaluation failed (ACS_CART_OK when it did not). */
#define ACS_CART_OK 0
#define ACS_CART_UNREACHABLE 1 /* no IK solution at *s_fail */
#define ACS_CART_SINGULAR 2    /* sigma_min(J) = *detail < sigma_min at *s_fail */
#define ACS_CART_BRANCH 3      /* the nearest solution jumps near *s_fail */
#define ACS_CART_FAILED 4      /* a generated function failed, or J is singular in a solve */

typedef struct {
    double duration;   /* s, > 0 */
    double sigma_min;  /* smallest singular value of J allowed along the path */
    double T0[16];     /* start pose, row-major */
    double dp[3];      /* m, T1's position minus T0's */
    double axis[3];    /* unit axis (in T0's tool frame) of the turn from R0 to R1 */
    double angle;      /* rad, in [0, pi] */
    double revolute[6]; /* 1 revolute, 0 prismatic */
    double q_grid[(ACS_CART_CHECK_POINTS + 1) * 6]; /* the branch followed, (401, 6) */
} acs_cart_line;

/* Plans the line from the pose of q_start (6) to T1 (16, row-major) in duration s with
 * the kernel constants k, joint kinds revolute (6: 1 or 0). Returns ACS_CART_OK, or a
 * reason with *s_fail the path parameter in [0, 1] where it happens and *detail the
 * smallest singular value (ACS_CART_SINGULAR). */
int acs_cart_plan(acs_cart_line *line, const double *k, const double *q_start,
                  const double *T1, double duration, double sigma_min,
                  const double *revolute, double *s_fail, double *detail);

/* The tool pose T (16, row-major) at path parameter s in [0, 1]. */
void acs_cart_pose(const acs_cart_line *line, double s, double *T);

/* The time scaling at local time t (s): s, ds/dt, d2s/dt2 into out (3). */
void acs_cart_scaling(const acs_cart_line *line, double t, double *out);

/* q, qd, qdd (n_t, 6) at local times t (n_t), each clamped into [0, duration].
 * Returns ACS_CART_OK, or a reason with *s_fail where. */
int acs_cart_eval(const acs_cart_line *line, const double *k, long n_t, const double *t,
                  double *q, double *qd, double *qdd, double *s_fail);

/* sizeof(acs_cart_line), for bindings to check theirs. */
long acs_cart_line_size(void);

#endif
