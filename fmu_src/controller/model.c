/*
 * model.c: the controller FMU's model glue: the gateway's control loop
 * (gateway/loop.py) for one servo step, as FMI co-simulation.
 *
 * Per communication point t_k = t_start + k * servo_period (never accumulated):
 *   reference  (q_ref, qd_ref, qdd_ref) = the path at t_k: the samples of the
 *              path through the parameters points[i,j] with segment times
 *              durations[i], or the LSPB from points[1,j] to points[2,j] within
 *              vmax[j], amax[j] (planned, sampled at path_hz and interpolated at the
 *              servo rate by models/csrc/planner.c, the C the gateway's
 *              MultiSegmentPath, TrapezoidalSegment, Trajectory.sample and
 *              PathInterpolator call: cubic
 *              Hermite for q and qd, linear for qdd, holds outside), or the stop ramp
 *              once a controlled stop began;
 *   supervise  e = q_ref - q; acs_servo_limits (position, velocity, tracking error):
 *              any violation starts the stop ramp from (q, qd, t_k), and the
 *              reference of this step is the ramp's;
 *   servo      acs_servo_step (models/csrc/servo.c): tau, saturation;
 *              a saturated torque with torque_reaction = 1 starts the ramp for the
 *              steps after this one.
 * Outputs are computed from the inputs of the same point (lazily, on a get); doStep
 * computes the same and commits it (integrator, ramp, k). This is gateway/loop.py's
 * order: read the state, reference, check, control, write, advance.
 */
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "armcosim_gen.h"
#include "controller_robots.h"
#include "fmu_model.h"

#define CTRL_STATIC_ASSERT(name, condition) \
    typedef char ctrl_static_assert_##name[(condition) ? 1 : -1]

CTRL_STATIC_ASSERT(q, vr_q_1 == CTRL_VR_Q && vr_qd_6 == CTRL_VR_QD + 5);
CTRL_STATIC_ASSERT(out, vr_tau_1 == CTRL_VR_TAU && vr_e_6 == CTRL_VR_E + 5 &&
                            vr_status == CTRL_VR_STATUS && vr_limit_mask == CTRL_VR_LIMIT_MASK);
CTRL_STATIC_ASSERT(par, vr_kp_1 == CTRL_VR_KP && vr_robot_hash == CTRL_VR_ROBOT_HASH &&
                            vr_arm_robot_hash == CTRL_VR_ARM_HASH);
CTRL_STATIC_ASSERT(n, ACS_SERVO_N == NJ && FMU_N_STATES == 0);

#define CTRL_STATUS_TRACKING 0.0
#define CTRL_STATUS_CLIPPED 1.0
#define CTRL_STATUS_STOPPING 2.0
#define CTRL_TORQUE_BIT 18

/* ------------------------------------------------------------------------
 * Robot identity
 * ------------------------------------------------------------------------ */

static const char *ctrl_robot_name(double hash) {
    for (int i = 0; i < CTRL_N_KNOWN_ROBOTS; i++) {
        if (ctrl_known_robots[i].hash == hash) {
            return ctrl_known_robots[i].name;
        }
    }
    return NULL;
}

/* The arm's robot must be the one whose model the controller runs: the arm FMU's
 * constant output robot_hash (models/fmu_variables.py) wired to arm_robot_hash. */
static FmuStatus ctrl_check_arm(FmuInstance *instance, const ModelData *m, const char *caller) {
    if (m->arm_hash == 0.0 || m->arm_hash == m->robot_hash) {
        return FMU_OK;
    }
    const char *arm = ctrl_robot_name(m->arm_hash);
    return fmu_error(instance,
                     "%s: this controller was built for robot '%s' (robot_hash %.0f) but its "
                     "arm FMU is %s%s%s (arm_robot_hash %.0f): wire it to the arm FMU of '%s' "
                     "(armcosim build --robot %s), or build the loop for the arm's robot",
                     caller, CTRL_ROBOT_NAME, m->robot_hash, arm ? "robot '" : "",
                     arm ? arm : "of a robot file not shipped with armcosim", arm ? "'" : "",
                     m->arm_hash, CTRL_ROBOT_NAME, CTRL_ROBOT_NAME);
}

/* ------------------------------------------------------------------------
 * The path: MultiSegmentPath (durations given) or TrapezoidalSegment (CTRL_KIND, the
 * run file's trajectory.kind) and its samples at path_hz
 *
 * The arithmetic is the gateway's own: models/csrc/planner.c (planner_unit.c), which
 * armcosim.gateway.trajectory calls through libarmcosim_planner.so. Here only the
 * path's structure (zero-duration segments joining equal points into one knot, end
 * velocities and accelerations 0), the checks and the storage. Samples are evaluated
 * when the interpolator needs them, not stored.
 * ------------------------------------------------------------------------ */

/* The checks every kind makes of the path rate and of its points (CTRL_N_POINTS rows:
 * the start alone for a Cartesian line), as the run file does. */
static FmuStatus ctrl_check_rate_points(FmuInstance *instance, const ModelData *m,
                                        const char *fn) {
    if (!(m->path_hz > 0.0) || !isfinite(m->path_hz)) {
        return fmu_error(instance, "%s: path_hz = %.16g, expected a finite rate > 0 Hz", fn,
                         m->path_hz);
    }
    for (int i = 0; i < CTRL_N_POINTS * NJ; i++) {
        if (!isfinite(m->points[i])) {
            return fmu_error(instance, "%s: points[%d,%d] = %.16g, expected a finite number", fn,
                             i / NJ + 1, i % NJ + 1, m->points[i]);
        }
    }
    return FMU_OK;
}

/* The time of sample k of the path grid at rate (Hz), s (Trajectory.sample's grid). */
static double ctrl_sample_time(const CtrlPath *path, double rate, double k) {
    return acs_path_grid_time(path->n_samples, rate, path->duration, k);
}

#if CTRL_KIND == CTRL_KIND_CARTESIAN
/* Sample k of the path into node (3, NJ): q, qd, qdd (CartesianLine._evaluate). The
 * plan evaluated every sample once (ctrl_plan_path), so this one succeeds. */
static int ctrl_cart_sample(const ModelData *m, double rate, double k, double *node,
                            double *s_fail) {
    const CtrlPath *path = &m->path;
    const double t = ctrl_sample_time(path, rate, k);
    return acs_cart_eval(&path->line, m->k_const, 1, &t, node, node + NJ, node + 2 * NJ,
                         s_fail);
}

static void ctrl_sample(const ModelData *m, double rate, double k, double *node) {
    double s_fail;
    (void)ctrl_cart_sample(m, rate, k, node, &s_fail);
}

/* The checks CartesianLine and the run file make of the start, the target and the
 * duration; then the plan (acs_cart_plan: the IK branch followed from points[1,j], the
 * workspace, singularity and branch-switch checks) and, as Trajectory.sample does when
 * the gateway builds the path, every sample evaluated once. */
static FmuStatus ctrl_plan_path(FmuInstance *instance, ModelData *m, const char *fn) {
    static const double revolute[NJ] = CTRL_REVOLUTE;
    CtrlPath *path = &m->path;
    const double T = m->durations[0];
    double T1[16], s_fail = 0.0, detail = 0.0, node[3 * NJ];
    FmuStatus st = ctrl_check_rate_points(instance, m, fn);
    if (st != FMU_OK) {
        return st;
    }
    for (int i = 0; i < 3; i++) {
        if (!isfinite(m->target_xyz[i]) || !isfinite(m->target_rpy[i])) {
            return fmu_error(instance, "%s: target_xyz[%d] = %.16g, target_rpy[%d] = %.16g, "
                             "expected finite numbers (m, rad)", fn, i + 1, m->target_xyz[i],
                             i + 1, m->target_rpy[i]);
        }
    }
    if (!(T > 0.0) || !isfinite(T)) {
        return fmu_error(instance, "%s: durations[1] = %.16g s, expected a time > 0 s", fn, T);
    }
    {
        /* Rz(yaw) Ry(pitch) Rx(roll), as armcosim.models.robot.rpy_to_matrix */
        const double cr = cos(m->target_rpy[0]), sr = sin(m->target_rpy[0]);
        const double cp = cos(m->target_rpy[1]), sp = sin(m->target_rpy[1]);
        const double cy = cos(m->target_rpy[2]), sy = sin(m->target_rpy[2]);
        const double R[9] = {cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
                             sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
                             -sp,     cp * sr,                cp * cr};
        memset(T1, 0, sizeof T1);
        for (int i = 0; i < 3; i++) {
            for (int j = 0; j < 3; j++) {
                T1[i * 4 + j] = R[i * 3 + j];
            }
            T1[i * 4 + 3] = m->target_xyz[i];
        }
        T1[15] = 1.0;
    }
    memset(path, 0, sizeof *path);
    int rc = acs_cart_plan(&path->line, m->k_const, m->points, T1, T, ACS_CART_SIGMA_MIN,
                           revolute, &s_fail, &detail);
    path->duration = T;
    path->n_samples = acs_path_grid(path->duration, m->path_hz, &path->exact);
    for (double k = 0.0; rc == ACS_CART_OK && k < path->n_samples; k += 1.0) {
        rc = ctrl_cart_sample(m, m->path_hz, k, node, &s_fail);
    }
    switch (rc) {
    case ACS_CART_OK:
        return FMU_OK;
    case ACS_CART_UNREACHABLE:
        return fmu_error(instance, "%s: the Cartesian path (target_xyz, target_rpy, "
                         "durations[1]) leaves the workspace at s = %.4f", fn, s_fail);
    case ACS_CART_SINGULAR:
        return fmu_error(instance, "%s: the Cartesian path (target_xyz, target_rpy) crosses a "
                         "singularity at s = %.4f (smallest singular value of J %.3g < %g)",
                         fn, s_fail, detail, ACS_CART_SIGMA_MIN);
    case ACS_CART_BRANCH:
        return fmu_error(instance, "%s: the Cartesian path (target_xyz, target_rpy) needs an "
                         "IK branch switch near s = %.4f", fn, s_fail);
    default:
        return fmu_error(instance, "%s: the Cartesian path failed at s = %.4f (a generated "
                         "function failed, or J is singular)", fn, s_fail);
    }
}
#elif CTRL_KIND == CTRL_KIND_LSPB
/* The checks TrapezoidalSegment and the run file make of an LSPB's parameters; then the
 * plan (acs_lspb_plan: a duration below the slowest joint's minimum time is refused). */
static FmuStatus ctrl_plan_path(FmuInstance *instance, ModelData *m, const char *fn) {
    CtrlPath *path = &m->path;
    const double T = m->durations[0];
    int slowest = 0;
    FmuStatus st = ctrl_check_rate_points(instance, m, fn);
    if (st != FMU_OK) {
        return st;
    }
    for (int j = 0; j < NJ; j++) {
        if (!(m->vmax[j] > 0.0) || !isfinite(m->vmax[j]) || !(m->amax[j] > 0.0) ||
            !isfinite(m->amax[j])) {
            return fmu_error(instance, "%s: vmax[%d] = %.16g and amax[%d] = %.16g, expected "
                             "finite limits > 0", fn, j + 1, m->vmax[j], j + 1, m->amax[j]);
        }
    }
    if (!(m->synchronise == 0.0 || m->synchronise == 1.0)) {
        return fmu_error(instance, "%s: synchronise = %.16g, expected 0 or 1", fn,
                         m->synchronise);
    }
    if (!(T >= 0.0) || !isfinite(T) || (m->synchronise == 0.0 && T != 0.0)) {
        return fmu_error(instance, "%s: durations[1] = %.16g s, expected %s", fn, T,
                         m->synchronise == 0.0 ? "0 with synchronise = 0 (each joint runs "
                                                 "its minimum time)"
                                               : "a duration >= 0 s (0: the minimum time)");
    }
    memset(path, 0, sizeof *path);
    if (acs_lspb_plan(NJ, m->points, m->points + NJ, m->vmax, m->amax, T > 0.0 ? T : -1.0,
                      m->synchronise != 0.0, path->t_min, path->v, path->tb, path->tj,
                      &path->duration, &slowest) != ACS_LSPB_OK) {
        const int j = slowest;
        return fmu_error(instance, "%s: durations[1] = %.16g s, expected >= %.16g s, the "
                         "minimum time of joint %d (distance %.16g, vmax[%d] = %.16g, "
                         "amax[%d] = %.16g)", fn, T, path->t_min[j], j + 1,
                         fabs(m->points[NJ + j] - m->points[j]), j + 1, m->vmax[j], j + 1,
                         m->amax[j]);
    }
    path->n_samples = acs_path_grid(path->duration, m->path_hz, &path->exact);
    return FMU_OK;
}

/* Sample k of the path into node (3, NJ): q, qd, qdd (TrapezoidalSegment._evaluate). */
static void ctrl_sample(const ModelData *m, double rate, double k, double *node) {
    const CtrlPath *path = &m->path;
    const double t = ctrl_sample_time(path, rate, k);
    acs_lspb_eval(NJ, m->points, m->points + NJ, m->amax, path->v, path->tb, path->tj, 1, &t,
                  node, node + NJ, node + 2 * NJ);
}
#else
static double ctrl_point(const ModelData *m, int i, int j) { return m->points[i * NJ + j]; }

/* The checks MultiSegmentPath and the run file make of points and durations. */
static FmuStatus ctrl_check_path(FmuInstance *instance, const ModelData *m, const char *fn) {
    double total = 0.0;
    FmuStatus st = ctrl_check_rate_points(instance, m, fn);
    if (st != FMU_OK) {
        return st;
    }
    for (int i = 0; i < CTRL_N_SEGMENTS; i++) {
        const double h = m->durations[i];
        if (!(h >= 0.0) || !isfinite(h)) {
            return fmu_error(instance, "%s: durations[%d] = %.16g, expected a segment time >= 0 s",
                             fn, i + 1, h);
        }
        for (int j = 0; j < NJ && h == 0.0; j++) {
            if (ctrl_point(m, i, j) != ctrl_point(m, i + 1, j)) {
                return fmu_error(instance, "%s: durations[%d] = 0 s between points[%d,%d] = "
                                 "%.16g and points[%d,%d] = %.16g: a zero-duration segment "
                                 "cannot move (expected > 0 s)", fn, i + 1, i + 1, j + 1,
                                 ctrl_point(m, i, j), i + 2, j + 1, ctrl_point(m, i + 1, j));
            }
        }
        total += h;
    }
    if (!(total > 0.0)) {
        return fmu_error(instance, "%s: durations add up to %.16g s, expected a path longer "
                         "than 0 s", fn, total);
    }
    return FMU_OK;
}

/* Checks points, durations (ctrl_check_path) and plans the path into m->path. */
static FmuStatus ctrl_plan_path(FmuInstance *instance, ModelData *m, const char *fn) {
    CtrlPath *path = &m->path;
    double pr[CTRL_N_POINTS][NJ], hr[CTRL_N_SEGMENTS], vel[CTRL_N_POINTS][NJ];
    double acc[CTRL_N_POINTS][NJ], work[CTRL_N_SEGMENTS];
    long p = 0;
    const FmuStatus ok = ctrl_check_path(instance, m, fn);
    if (ok != FMU_OK) {
        return ok;
    }
    for (int j = 0; j < NJ; j++) {
        pr[0][j] = ctrl_point(m, 0, j);
    }
    for (int i = 0; i < CTRL_N_SEGMENTS; i++) {
        if (m->durations[i] > 0.0) { /* points joined by a zero-duration segment: one knot */
            hr[p] = m->durations[i];
            for (int j = 0; j < NJ; j++) {
                pr[p + 1][j] = ctrl_point(m, i + 1, j);
            }
            p++;
        }
    }
    memset(vel, 0, sizeof vel); /* end velocities and accelerations 0 */
    memset(acc, 0, sizeof acc);
    /* p >= 1 (ctrl_check_path): the method and the degree are compiled in, valid */
    (void)acs_plan_via_velocities(CTRL_VIA_SPLINE ? ACS_VIA_SPLINE : ACS_VIA_HEURISTIC, p, NJ,
                                  &pr[0][0], hr, &vel[0][0], work);
#if CTRL_DEGREE == 5
    acs_plan_via_accelerations(p, NJ, &vel[0][0], hr, &acc[0][0]);
#endif
    memset(path, 0, sizeof *path);
    path->n_pieces = p;
    (void)acs_plan_pieces(CTRL_DEGREE, p, NJ, &pr[0][0], hr, &vel[0][0], &acc[0][0],
                          &path->c[0][0][0]);
    double start = 0.0;
    for (long k = 0; k < p; k++) {
        path->starts[k] = start;
        start += hr[k];
    }
    path->duration = start;
    path->n_samples = acs_path_grid(path->duration, m->path_hz, &path->exact);
    return FMU_OK;
}

/* Sample k of the path into node (3, NJ): q, qd, qdd (MultiSegmentPath._evaluate). */
static void ctrl_sample(const ModelData *m, double rate, double k, double *node) {
    const CtrlPath *path = &m->path;
    const double t = ctrl_sample_time(path, rate, k);
    acs_path_eval(path->n_pieces, CTRL_DEGREE + 1, NJ, path->starts, &path->c[0][0][0], 1, &t,
                  node, node + NJ, node + 2 * NJ);
}
#endif

/* ------------------------------------------------------------------------
 * Parameters
 * ------------------------------------------------------------------------ */

void fmu_model_set_start_values(ModelData *m) {
    memset(&m->d, 0, sizeof m->d);
    m->pending_valid = 0;
}

static void ctrl_servo_config(ModelData *m) {
    acs_servo *s = &m->d.servo;
    s->law = (int)m->law;
    s->d_on_measurement = m->d_on_measurement != 0.0;
    s->dt = m->servo_period;
    memcpy(s->kp, m->kp, sizeof s->kp);
    memcpy(s->kd, m->kd, sizeof s->kd);
    memcpy(s->kff, m->kff, sizeof s->kff);
    memcpy(s->tau_max, m->tau_max, sizeof s->tau_max);
    memcpy(s->i_max, m->i_max, sizeof s->i_max);
    /* Bumpless change of ki, as Servo.set_gains: ki * integral stays continuous. */
    for (int j = 0; j < NJ; j++) {
        if (m->ki[j] > 0.0 && s->ki[j] > 0.0) {
            s->integ[j] *= s->ki[j] / m->ki[j];
        }
        s->ki[j] = m->ki[j];
    }
}

FmuStatus fmu_model_parameters_changed(FmuInstance *instance, ModelData *m) {
    static const char fn[] = "fmu_model_parameters_changed";
    const double law = m->law;
    if (!(law == 0.0 || law == 1.0 || law == 2.0)) {
        return fmu_error(instance, "%s: law = %.16g, expected 0 (PID), 1 (PID with gravity) or "
                         "2 (computed torque)", fn, law);
    }
    for (int j = 0; j < NJ; j++) {
        if (!(m->tau_max[j] > 0.0) || !(m->i_max[j] > 0.0) || !(m->stop_decel[j] > 0.0)) {
            return fmu_error(instance, "%s: tau_max[%d] = %.16g, i_max[%d] = %.16g and "
                             "stop_deceleration[%d] = %.16g must be > 0", fn, j + 1,
                             m->tau_max[j], j + 1, m->i_max[j], j + 1, m->stop_decel[j]);
        }
        if (!(m->q_lo[j] < m->q_hi[j])) {
            return fmu_error(instance, "%s: q_lo[%d] = %.16g must be less than q_hi[%d] = %.16g",
                             fn, j + 1, m->q_lo[j], j + 1, m->q_hi[j]);
        }
    }
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    if (acs_derive_work(&sz_arg, &sz_res, &sz_iw, &sz_w) != 0 || sz_iw > ACS_SERVO_IW ||
        sz_w > ACS_SERVO_W) {
        return fmu_error(instance, "%s: acs_derive needs more work memory than the servo's",
                         fn);
    }
    casadi_int iw[ACS_SERVO_IW];
    double w[ACS_SERVO_W];
    double k[CTRL_N_K];
    const double *arg[] = {m->p};
    double *res[] = {k};
    if (acs_derive(arg, res, iw, w, 0) != 0) {
        return fmu_error(instance, "%s: acs_derive failed", fn);
    }
    for (int i = 0; i < CTRL_N_K; i++) {
        if (!isfinite(k[i])) {
            return fmu_error(instance, "%s: acs_derive gives k[%d] = %.16g, not a finite number",
                             fn, i, k[i]);
        }
    }
    memcpy(m->k_const, k, sizeof k);
    const FmuStatus path_ok = ctrl_plan_path(instance, m, fn);
    if (path_ok != FMU_OK) {
        return path_ok;
    }
    ctrl_servo_config(m);
    m->pending_valid = 0;
    return FMU_OK;
}

FmuStatus fmu_model_exit_initialization(FmuInstance *instance, ModelData *m) {
    memset(m->d.servo.integ, 0, sizeof m->d.servo.integ);
    m->pending_valid = 0;
    return ctrl_check_arm(instance, m, "fmu_model_exit_initialization");
}

/* ------------------------------------------------------------------------
 * Reference: PathInterpolator.at and _StopRamp.at
 * ------------------------------------------------------------------------ */

static void ctrl_path_at(const ModelData *m, double t, double q[NJ], double qd[NJ],
                         double qdd[NJ]) {
    const CtrlPath *path = &m->path;
    const double rate = m->path_hz;
    const double n = path->n_samples;
    const double t_last = ctrl_sample_time(path, rate, n - 1.0);
    double node[2][3][NJ], coef[4][3][NJ], out[3][NJ];
    if (t < 0.0 || t >= t_last) {
        const int exact = t == t_last;
        ctrl_sample(m, rate, t >= t_last ? n - 1.0 : 0.0, &node[0][0][0]);
        for (int j = 0; j < NJ; j++) {
            q[j] = node[0][0][j];
            qd[j] = exact ? node[0][1][j] : 0.0;
            qdd[j] = exact ? node[0][2][j] : 0.0;
        }
        return;
    }
    /* bisect_right(t_samples, t) - 1: the last sample at or before t (in double: an
     * absurd path_hz must not overflow an integer) */
    double i = floor(t * rate);
    i = i < 0.0 ? 0.0 : i > n - 2.0 ? n - 2.0 : i;
    while (i + 1.0 < n - 1.0 && ctrl_sample_time(path, rate, i + 1.0) <= t) {
        i += 1.0;
    }
    while (i > 0.0 && ctrl_sample_time(path, rate, i) > t) {
        i -= 1.0;
    }
    const double t0 = ctrl_sample_time(path, rate, i);
    const double h = ctrl_sample_time(path, rate, i + 1.0) - t0;
    ctrl_sample(m, rate, i, &node[0][0][0]);
    ctrl_sample(m, rate, i + 1.0, &node[1][0][0]);
    /* PathInterpolator.at: the same C */
    acs_interp_coeffs(NJ, h, &node[0][0][0], &coef[0][0][0]);
    acs_interp_eval(NJ, &coef[0][0][0], (t - t0) / h, &out[0][0]);
    memcpy(q, out[0], sizeof out[0]);
    memcpy(qd, out[1], sizeof out[1]);
    memcpy(qdd, out[2], sizeof out[2]);
}

static void ctrl_ramp_at(const CtrlDiscrete *d, const double decel[NJ], double t, double q[NJ],
                         double qd[NJ], double qdd[NJ]) {
    for (int j = 0; j < NJ; j++) {
        const double qd0 = d->ramp_qd0[j];
        const double a = qd0 > 0.0 ? -decel[j] : qd0 < 0.0 ? decel[j] : 0.0;
        const double T = fabs(qd0) / decel[j];
        const double dt = t - d->ramp_t0;
        const double tau = fmin(fmax(dt, 0.0), T);
        const int moving = dt < T;
        q[j] = d->ramp_q0[j] + qd0 * tau + 0.5 * a * tau * tau;
        qd[j] = moving ? qd0 + a * tau : 0.0;
        qdd[j] = moving ? a : 0.0;
    }
}

static void ctrl_begin_stop(CtrlDiscrete *d, const ModelData *m, double t, double mask) {
    d->stopping = 1;
    d->ramp_t0 = t;
    memcpy(d->ramp_q0, m->q, sizeof d->ramp_q0);
    memcpy(d->ramp_qd0, m->qd, sizeof d->ramp_qd0);
    d->limit_mask = mask;
}

/* ------------------------------------------------------------------------
 * One servo step from the current inputs into *d (a copy, or the committed state)
 * ------------------------------------------------------------------------ */

static FmuStatus ctrl_step(FmuInstance *instance, ModelData *m, CtrlDiscrete *d, double t,
                           const char *caller) {
    if (d->k == 0.0) {
        d->t_start = t;
    }
    const double t_k = d->t_start + d->k * m->servo_period;
    double q_ref[NJ], qd_ref[NJ], qdd_ref[NJ], e[NJ], lim[4 * NJ], tau[NJ];
    for (int j = 0; j < NJ; j++) {
        if (!(isfinite(m->q[j]) && isfinite(m->qd[j]))) {
            return fmu_error(instance, "%s: q[%d] = %.16g, qd[%d] = %.16g at t = %.16g: not a "
                             "finite state", caller, j + 1, m->q[j], j + 1, m->qd[j], t_k);
        }
    }
    if (d->stopping) {
        ctrl_ramp_at(d, m->stop_decel, t_k, q_ref, qd_ref, qdd_ref);
    } else {
        ctrl_path_at(m, t_k, q_ref, qd_ref, qdd_ref);
    }
    for (int j = 0; j < NJ; j++) {
        e[j] = q_ref[j] - m->q[j];
        lim[j] = m->q_lo[j];
        lim[NJ + j] = m->q_hi[j];
        lim[2 * NJ + j] = m->qd_max[j];
        lim[3 * NJ + j] = m->e_max;
    }
    const int violated = acs_servo_limits(m->q, m->qd, e, lim);
    if (violated && !d->stopping) {
        ctrl_begin_stop(d, m, t_k, (double)violated);
        fmu_log(instance, FMU_OK, FMU_LOG_EVENTS, "t = %.16g s: controlled stop (limit bits "
                "0x%x: position 0-5, velocity 6-11, tracking error 12-17)", t_k, violated);
        ctrl_ramp_at(d, m->stop_decel, t_k, q_ref, qd_ref, qdd_ref);
        for (int j = 0; j < NJ; j++) {
            e[j] = q_ref[j] - m->q[j];
        }
    }
    const int rc = acs_servo_step(&d->servo, m->k_const, m->q, m->qd, q_ref, qd_ref, qdd_ref,
                                  tau);
    if (rc != ACS_SERVO_OK) {
        static const char *const why[] = {"ok", "unknown control law",
                                          "a generated model function failed",
                                          "work vectors too small for the generated code",
                                          "the torque is not finite"};
        return fmu_error(instance, "%s: servo step at t = %.16g s failed: %s", caller, t_k,
                         rc >= 0 && rc <= 4 ? why[rc] : "unknown code");
    }
    const int saturated = d->servo.saturated;
    if (saturated && m->reaction != 0.0 && !d->stopping) {
        /* as the gateway: the ramp starts now, its reference from the next step on */
        ctrl_begin_stop(d, m, t_k, (double)(1 << CTRL_TORQUE_BIT));
        fmu_log(instance, FMU_OK, FMU_LOG_EVENTS, "t = %.16g s: controlled stop (torque limit, "
                "saturated joints 0x%x)", t_k, saturated);
    }
    memcpy(m->tau, tau, sizeof tau);
    memcpy(m->q_ref, q_ref, sizeof q_ref);
    memcpy(m->qd_ref, qd_ref, sizeof qd_ref);
    memcpy(m->e, e, sizeof e);
    m->stop = d->stopping ? 1.0 : 0.0;
    m->limit_mask = d->limit_mask;
    m->status = d->stopping ? CTRL_STATUS_STOPPING
                : saturated ? CTRL_STATUS_CLIPPED : CTRL_STATUS_TRACKING;
    return FMU_OK;
}

FmuStatus fmu_model_calculate_values(FmuInstance *instance, ModelData *m, double t) {
    m->pending = m->d; /* outputs only: doStep commits */
    const FmuStatus status = ctrl_step(instance, m, &m->pending, t,
                                       "fmu_model_calculate_values");
    m->pending_valid = status == FMU_OK;
    return status;
}

/* ------------------------------------------------------------------------
 * Get and set
 * ------------------------------------------------------------------------ */

static int ctrl_block(FmuValueReference vr, int first, int n) {
    const long i = (long)vr - (long)first;
    return i >= 0 && i < n ? (int)i : -1;
}

/* Look-ups generated from the variable table's blocks (controller_layout.h): an
 * array block NAME of n elements is the ModelData member field[n], a scalar one field. */
#define CTRL_ARRAY_AT(NAME, field, n)                                                       \
    if ((i = ctrl_block(vr, CTRL_VR_##NAME, n)) >= 0) return &m->field[i];
#define CTRL_SCALAR_AT(NAME, field)                                                         \
    if (vr == CTRL_VR_##NAME) return &m->field;

/* The Float64 storage of a parameter or input, or NULL. */
static double *ctrl_slot(ModelData *m, FmuValueReference vr) {
    int i;
    CTRL_SETTABLE_BLOCKS(CTRL_ARRAY_AT, CTRL_SCALAR_AT)
    return NULL;
}

/* An output of the current communication point, or NULL. */
static const double *ctrl_output(const ModelData *m, FmuValueReference vr) {
    int i;
    CTRL_OUTPUT_BLOCKS(CTRL_ARRAY_AT, CTRL_SCALAR_AT)
    return NULL;
}

#undef CTRL_ARRAY_AT
#undef CTRL_SCALAR_AT

FmuStatus fmu_model_set_float64(FmuInstance *instance, ModelData *m, FmuValueReference vr,
                                double value) {
    double *slot = ctrl_slot(m, vr);
    if (slot == NULL) {
        return fmu_error(instance, "fmu_model_set_float64: %s (value reference %u) cannot be set",
                         fmu_variable_name(vr), (unsigned)vr);
    }
    *slot = value;
    m->pending_valid = 0;
    return FMU_OK;
}

FmuStatus fmu_model_get_float64(FmuInstance *instance, const ModelData *m, FmuValueReference vr,
                                double *value) {
    const double *src = ctrl_slot((ModelData *)m, vr); /* read only */
    src = src != NULL ? src : ctrl_output(m, vr);
    if (src == NULL) {
        return fmu_error(instance, "fmu_model_get_float64: value reference %u is not a variable "
                         "of the controller", (unsigned)vr);
    }
    *value = *src;
    return FMU_OK;
}

/* ------------------------------------------------------------------------
 * No continuous states: co-simulation only
 * ------------------------------------------------------------------------ */

void fmu_model_get_continuous_states(const ModelData *m, double x[]) {
    (void)m;
    (void)x;
}

void fmu_model_set_continuous_states(ModelData *m, const double x[]) {
    (void)m;
    (void)x;
}

FmuStatus fmu_model_get_derivatives(FmuInstance *instance, ModelData *m, double t, double dx[]) {
    (void)m;
    (void)t;
    (void)dx;
    return fmu_error(instance, "fmu_model_get_derivatives: the controller has no continuous "
                     "states");
}

double fmu_model_internal_step(const ModelData *m) { return m->servo_period; }

FmuStatus fmu_model_do_step(FmuInstance *instance, ModelData *m, double t, double h) {
    static const char fn[] = "fmu_model_do_step";
    if (!(fabs(h - m->servo_period) <= 1e-9 * m->servo_period)) {
        return fmu_error(instance, "%s: a step of %.16g s from t = %.16g: the communication step "
                         "must be a whole multiple of servo_period = %.16g s", fn, h, t,
                         m->servo_period);
    }
    FmuStatus status = ctrl_check_arm(instance, m, fn);
    if (status != FMU_OK) {
        return status;
    }
    CtrlDiscrete next;
    if (m->pending_valid) {
        next = m->pending; /* the outputs' step, from the same inputs and state */
    } else {
        next = m->d;
        status = ctrl_step(instance, m, &next, t, fn);
        if (status != FMU_OK) {
            return status;
        }
    }
    next.k += 1.0;
    m->d = next;
    m->pending_valid = 0;
    return FMU_OK;
}
