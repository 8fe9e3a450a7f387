/*
 * model.c: the arm FMU's model glue, the only caller of the CasADi-generated functions.
 *
 * The generated C (arm_casadi.inc, one per arm type, compiled in arm_casadi_unit.c)
 * provides, all with the kernel constants k as last input:
 *
 *   acs_derive(p) -> k                             once per parameter change
 *   acs_rk4(q, qd, tau, h, k) -> (q', qd')         one co-simulation RK4 step
 *   acs_accel_sim(q, qd, tau, k) -> qdd            Model Exchange derivatives, outputs
 *   acs_accel_sim_jvp(q, qd, tau, dq, dqd, dtau, k) -> dqdd   directional derivatives
 *   acs_tool(q, k) -> (x, quat, rpy)               tool pose outputs
 *   acs_tool_jvp(q, dq, k) -> (dx, dquat, drpy)
 *
 * The variables are in models/fmu_variables.py; arm_layout.h (generated from it) gives
 * the value-reference blocks and parameter indices, and the checks below tie them to
 * model_config.h at compile time. Work vectors live on the stack, sized by
 * arm_casadi_sizes.h and checked against the generated <fn>_work functions, so
 * ModelData stays plain data. No global mutable state.
 */
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "arm_casadi.h"
#include "arm_casadi_sizes.h"
#include "fmu_model.h"

#define NJ ARM_N_JOINTS

/* C99 has no _Static_assert: a negative array size stops the build. */
#define ARM_STATIC_ASSERT(name, condition) typedef char arm_static_assert_##name[(condition) ? 1 : -1]

/* The value-reference blocks of arm_layout.h are those of the variable table. */
ARM_STATIC_ASSERT(tau, vr_tau_1 == ARM_VR_TAU && vr_tau_6 == ARM_VR_TAU + 5);
ARM_STATIC_ASSERT(q, vr_q_1 == ARM_VR_Q && vr_q_6 == ARM_VR_Q + 5);
ARM_STATIC_ASSERT(qd, vr_qd_1 == ARM_VR_QD && vr_qd_6 == ARM_VR_QD + 5);
ARM_STATIC_ASSERT(qdd, vr_qdd_1 == ARM_VR_QDD && vr_qdd_6 == ARM_VR_QDD + 5);
ARM_STATIC_ASSERT(tool, vr_x_tool_1 == ARM_VR_X_TOOL && vr_quat_tool_1 == ARM_VR_QUAT_TOOL &&
                            vr_rpy_tool_1 == ARM_VR_RPY_TOOL &&
                            vr_rpy_tool_3 == ARM_VR_X_TOOL + ARM_N_TOOL - 1);
ARM_STATIC_ASSERT(der, vr_der_q_1 == ARM_VR_DER_Q && vr_der_qd_6 == ARM_VR_DER_QD + 5);
ARM_STATIC_ASSERT(initial, vr_q0_1 == ARM_VR_Q0 && vr_qd0_6 == ARM_VR_QD0 + 5 &&
                               vr_h_internal == ARM_VR_H_INTERNAL &&
                               vr_robot_hash == ARM_VR_ROBOT_HASH);
ARM_STATIC_ASSERT(rotation, vr_base_rotation_form == ARM_VR_BASE_ROTATION_FORM &&
                                vr_base_rpy_1 == ARM_VR_BASE_RPY &&
                                vr_base_rpy_3 == ARM_VR_BASE_RPY + 2 &&
                                vr_tool_rotation_form == ARM_VR_TOOL_ROTATION_FORM &&
                                vr_tool_rpy_1 == ARM_VR_TOOL_RPY &&
                                vr_tool_rpy_3 == ARM_VR_TOOL_RPY + 2);
ARM_STATIC_ASSERT(p, vr_a_1 == ARM_VR_P + ARM_P_A && vr_G_3 == ARM_VR_P + ARM_P_G +
                         2 * ARM_P_JOINT_STRIDE && vr_d_stop == ARM_VR_P + ARM_P_D_STOP &&
                         ARM_P_D_STOP == ARM_N_P - 1);
ARM_STATIC_ASSERT(states, FMU_N_STATES == 2 * NJ);

/* ------------------------------------------------------------------------
 * Calling the generated functions
 * ------------------------------------------------------------------------ */

typedef int (*ArmFunction)(const casadi_real **arg, casadi_real **res, casadi_int *iw,
                           casadi_real *w, int mem);
typedef int (*ArmWork)(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw,
                       casadi_int *sz_w);
typedef casadi_int (*ArmCount)(void);

typedef struct {
    const char *name;
    ArmFunction eval;
    ArmWork work;
    ArmCount n_in;
    ArmCount n_out;
    casadi_int expected_in;
    casadi_int expected_out;
} ArmFunctionInfo;

enum { ARM_DERIVE, ARM_RK4, ARM_ACCEL, ARM_ACCEL_JVP, ARM_TOOL, ARM_TOOL_JVP, ARM_N_FUNCTIONS };

static const ArmFunctionInfo arm_functions[ARM_N_FUNCTIONS] = {
    {"acs_derive", acs_derive, acs_derive_work, acs_derive_n_in, acs_derive_n_out, 1, 1},
    {"acs_rk4", acs_rk4, acs_rk4_work, acs_rk4_n_in, acs_rk4_n_out, 5, 2},
    {"acs_accel_sim", acs_accel_sim, acs_accel_sim_work, acs_accel_sim_n_in,
     acs_accel_sim_n_out, 4, 1},
    {"acs_accel_sim_jvp", acs_accel_sim_jvp, acs_accel_sim_jvp_work, acs_accel_sim_jvp_n_in,
     acs_accel_sim_jvp_n_out, 7, 1},
    {"acs_tool", acs_tool, acs_tool_work, acs_tool_n_in, acs_tool_n_out, 2, 3},
    {"acs_tool_jvp", acs_tool_jvp, acs_tool_jvp_work, acs_tool_jvp_n_in, acs_tool_jvp_n_out, 3,
     3},
};

/* Evaluate generated function `which` with n_in inputs and n_out outputs. */
static FmuStatus arm_eval(FmuInstance *instance, const char *caller, int which,
                          const double *const in[], size_t n_in, double *const out[],
                          size_t n_out) {
    const casadi_real *arg[ARM_SZ_ARG];
    casadi_real *res[ARM_SZ_RES];
    casadi_int iw[ARM_SZ_IW];
    casadi_real w[ARM_SZ_W];
    for (size_t i = 0; i < n_in; i++) {
        arg[i] = in[i];
    }
    for (size_t i = 0; i < n_out; i++) {
        res[i] = out[i];
    }
    const int rc = arm_functions[which].eval(arg, res, iw, w, 0);
    if (rc != 0) {
        return fmu_error(instance, "%s: %s returned %d, expected 0", caller,
                         arm_functions[which].name, rc);
    }
    return FMU_OK;
}

/* The generated functions are those this glue was written for, and their work
 * vectors fit the buffers of arm_eval. */
static FmuStatus arm_check_functions(FmuInstance *instance, const char *caller) {
    for (int i = 0; i < ARM_N_FUNCTIONS; i++) {
        const ArmFunctionInfo *f = &arm_functions[i];
        casadi_int sz_arg = -1, sz_res = -1, sz_iw = -1, sz_w = -1;
        const int rc = f->work(&sz_arg, &sz_res, &sz_iw, &sz_w);
        if (rc != 0) {
            return fmu_error(instance, "%s: %s_work returned %d, expected 0", caller, f->name, rc);
        }
        if (sz_arg > ARM_SZ_ARG || sz_res > ARM_SZ_RES || sz_iw > ARM_SZ_IW || sz_w > ARM_SZ_W) {
            return fmu_error(instance,
                             "%s: %s needs work vectors of sizes arg %lld, res %lld, iw %lld, "
                             "w %lld; arm_casadi_sizes.h provides %d, %d, %d, %d (the generated "
                             "files do not belong together)",
                             caller, f->name, (long long)sz_arg, (long long)sz_res,
                             (long long)sz_iw, (long long)sz_w, ARM_SZ_ARG, ARM_SZ_RES,
                             ARM_SZ_IW, ARM_SZ_W);
        }
        if (f->n_in() != f->expected_in || f->n_out() != f->expected_out) {
            return fmu_error(instance, "%s: %s has %lld inputs and %lld outputs, expected %lld "
                             "and %lld", caller, f->name, (long long)f->n_in(),
                             (long long)f->n_out(), (long long)f->expected_in,
                             (long long)f->expected_out);
        }
    }
    const casadi_int *p_shape = acs_derive_sparsity_in(0);
    const casadi_int *k_shape = acs_derive_sparsity_out(0);
    if (p_shape[0] * p_shape[1] != ARM_N_P || k_shape[0] * k_shape[1] != ARM_N_K) {
        return fmu_error(instance, "%s: acs_derive maps %lld parameters to %lld constants, "
                         "expected %d to %d", caller, (long long)(p_shape[0] * p_shape[1]),
                         (long long)(k_shape[0] * k_shape[1]), ARM_N_P, ARM_N_K);
    }
    return FMU_OK;
}

/* ------------------------------------------------------------------------
 * Parameters
 * ------------------------------------------------------------------------ */

#define P_JOINT(m, name, j) ((m)->p[ARM_P_##name + (j) * ARM_P_JOINT_STRIDE])

/* Name of p[index], e.g. "I_xx[2]", from the variable table. */
static const char *arm_p_name(int index) {
    return fmu_variable_name((FmuValueReference)(ARM_VR_P + index));
}

static const char *arm_p_unit(int index) {
    return fmu_variable_unit((FmuValueReference)(ARM_VR_P + index));
}

/* Rotation part of the base (offset ARM_P_BASE_00) or tool transform. Orthonormal with
 * det +1 to 1e-9 is used as given; up to 1e-2 (a hand-typed 0.866 for cos 30 deg is off
 * by 4e-5) the nearest rotation is used instead, with a warning; beyond, an error. The
 * robot file loader (models/robot.py) applies the same two tolerances. */
#define ARM_RIGID_TOLERANCE 1e-9
#define ARM_RIGID_TYPED_TOLERANCE 1e-2

/* G = R^T R. */
static void arm_gram(double R[3][3], double G[3][3]) { /* not const: ISO C99 */
    for (int a = 0; a < 3; a++) {
        for (int b = 0; b < 3; b++) {
            G[a][b] = R[0][a] * R[0][b] + R[1][a] * R[1][b] + R[2][a] * R[2][b];
        }
    }
}

/* max |R^T R - I| */
static double arm_rigid_defect(double R[3][3]) {
    double G[3][3];
    arm_gram(R, G);
    double worst = 0.0;
    for (int a = 0; a < 3; a++) {
        for (int b = 0; b < 3; b++) {
            worst = fmax(worst, fabs(G[a][b] - (a == b ? 1.0 : 0.0)));
        }
    }
    return worst;
}

/* R <- R (3 I - R^T R) / 2 (Bjorck and Bowie 1971): converges quadratically to the
 * orthogonal polar factor of R, the rotation nearest to R in the Frobenius norm (what
 * the loader's SVD gives), when max |R^T R - I| is well below 1. */
static void arm_bjorck_step(double R[3][3]) {
    double S[3][3];
    arm_gram(R, S);
    for (int a = 0; a < 3; a++) {
        for (int b = 0; b < 3; b++) {
            S[a][b] = 0.5 * ((a == b ? 3.0 : 0.0) - S[a][b]);
        }
    }
    double X[3][3];
    for (int r = 0; r < 3; r++) {
        for (int c = 0; c < 3; c++) {
            X[r][c] = R[r][0] * S[0][c] + R[r][1] * S[1][c] + R[r][2] * S[2][c];
        }
    }
    memcpy(R, X, sizeof X);
}

/* Checks the rotation at p[offset ..] and, within the typed tolerance, replaces it in p
 * (the evaluation copy, never the values the importer set) by the nearest rotation. */
static FmuStatus arm_check_rigid(FmuInstance *instance, double *p, int offset,
                                 const char *what) {
    double R[3][3];
    for (int r = 0; r < 3; r++) {
        for (int c = 0; c < 3; c++) {
            R[r][c] = p[offset + 4 * r + c];
        }
    }
    const double worst = arm_rigid_defect(R);
    const double det = R[0][0] * (R[1][1] * R[2][2] - R[1][2] * R[2][1]) -
                       R[0][1] * (R[1][0] * R[2][2] - R[1][2] * R[2][0]) +
                       R[0][2] * (R[1][0] * R[2][1] - R[1][1] * R[2][0]);
    if (!(worst <= ARM_RIGID_TYPED_TOLERANCE) || !(det > 0.0)) {
        return fmu_error(instance,
                         "fmu_model_parameters_changed: the %s transform is not rigid: its "
                         "rotation %s_00 .. %s_22 = [%.16g %.16g %.16g; %.16g %.16g %.16g; "
                         "%.16g %.16g %.16g] has max |R^T R - I| = %.3g (expected <= %g, and "
                         "up to %g is re-orthonormalised) and det = %.16g (expected +1)",
                         what, what, what, R[0][0], R[0][1], R[0][2], R[1][0], R[1][1], R[1][2],
                         R[2][0], R[2][1], R[2][2], worst, ARM_RIGID_TOLERANCE,
                         ARM_RIGID_TYPED_TOLERANCE, det);
    }
    if (worst <= ARM_RIGID_TOLERANCE) {
        return FMU_OK;
    }
    double fixed[3][3];
    memcpy(fixed, R, sizeof R);
    /* From 1e-2 the error squares each step: 1e-4, 1e-8, 1e-16; a few more steps settle
     * the last bits. */
    for (int i = 0; i < 8; i++) {
        arm_bjorck_step(fixed);
    }
    double change = 0.0;
    for (int r = 0; r < 3; r++) {
        for (int c = 0; c < 3; c++) {
            change = fmax(change, fabs(fixed[r][c] - R[r][c]));
            p[offset + 4 * r + c] = fixed[r][c];
        }
    }
    fmu_log(instance, FMU_WARNING, FMU_LOG_STATUS_WARNING,
            "fmu_model_parameters_changed: the %s rotation %s_00 .. %s_22 has max |R^T R - I| "
            "= %.3g (> %g): the nearest rotation [%.16g %.16g %.16g; %.16g %.16g %.16g; %.16g "
            "%.16g %.16g] is used (entries change by up to %.3g); the parameters keep the "
            "values set",
            what, what, what, worst, ARM_RIGID_TOLERANCE, fixed[0][0], fixed[0][1], fixed[0][2],
            fixed[1][0], fixed[1][1], fixed[1][2], fixed[2][0], fixed[2][1], fixed[2][2],
            change);
    return FMU_WARNING;
}

/* The base (offset ARM_P_BASE_00) or tool rotation actually used, into p (the
 * evaluation copy): with form 0 the matrix in p, checked by arm_check_rigid; with form 1
 * R = Rz(yaw) Ry(pitch) Rx(roll) of the angles, replacing the matrix (the robot files'
 * {xyz, rpy}, models/robot.py rpy_to_matrix, term by term). The setters have refused
 * non-finite angles already. */
static FmuStatus arm_rotation(FmuInstance *instance, double *p, int offset, const char *what,
                              double form, const double rpy[3]) {
    if (form == 0.0) {
        return arm_check_rigid(instance, p, offset, what);
    }
    if (form != 1.0) {
        return fmu_error(instance,
                         "fmu_model_parameters_changed: %s_rotation_form = %.16g, expected 0 "
                         "(the rotation is %s_00 .. %s_22) or 1 (it is roll, pitch, yaw "
                         "%s_rpy[1..3])",
                         what, form, what, what, what);
    }
    const double cr = cos(rpy[0]), sr = sin(rpy[0]), cp = cos(rpy[1]), sp = sin(rpy[1]);
    const double cy = cos(rpy[2]), sy = sin(rpy[2]);
    const double R[3][3] = {{cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr},
                            {sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr},
                            {-sp, cp * sr, cp * cr}};
    for (int r = 0; r < 3; r++) {
        for (int c = 0; c < 3; c++) {
            p[offset + 4 * r + c] = R[r][c];
        }
    }
    return FMU_OK;
}

/* Inertia about the COG must be positive semi-definite: every principal minor of the
 * tensor [Ixx Ixy Ixz; Ixy Iyy Iyz; Ixz Iyz Izz] >= 0, within a relative 1e-12. */
static FmuStatus arm_check_inertia(FmuInstance *instance, const ModelData *m, int j) {
    const double xx = P_JOINT(m, I_XX, j), yy = P_JOINT(m, I_YY, j), zz = P_JOINT(m, I_ZZ, j);
    const double xy = P_JOINT(m, I_XY, j), yz = P_JOINT(m, I_YZ, j), xz = P_JOINT(m, I_XZ, j);
    const double scale = fmax(fmax(fabs(xx), fabs(yy)), fmax(fmax(fabs(zz), fabs(xy)),
                                                             fmax(fabs(yz), fabs(xz))));
    const double tol = 1e-12 * scale;
    const double minors[7] = {xx, yy, zz, xx * yy - xy * xy, yy * zz - yz * yz,
                              xx * zz - xz * xz,
                              xx * (yy * zz - yz * yz) - xy * (xy * zz - yz * xz) +
                                  xz * (xy * yz - yy * xz)};
    const double tols[7] = {tol, tol, tol, tol * scale, tol * scale, tol * scale,
                            tol * scale * scale};
    static const char *const labels[7] = {"Ixx", "Iyy", "Izz", "Ixx*Iyy - Ixy^2",
                                          "Iyy*Izz - Iyz^2", "Ixx*Izz - Ixz^2", "det"};
    for (int i = 0; i < 7; i++) {
        if (minors[i] < -tols[i]) {
            return fmu_error(instance,
                             "fmu_model_parameters_changed: the inertia tensor of link %d is not "
                             "positive semi-definite: %s = %.16g < 0 with I_xx[%d] = %.16g, "
                             "I_yy[%d] = %.16g, I_zz[%d] = %.16g, I_xy[%d] = %.16g, I_yz[%d] = "
                             "%.16g, I_xz[%d] = %.16g kg.m2",
                             j + 1, labels[i], minors[i], j + 1, xx, j + 1, yy, j + 1, zz,
                             j + 1, xy, j + 1, yz, j + 1, xz);
        }
    }
    return FMU_OK;
}

/* Checks the parameters; pe, a copy of m->p, gets the rotations actually used. */
static FmuStatus arm_check_parameters(FmuInstance *instance, const ModelData *m, double *pe) {
    static const char fn[] = "fmu_model_parameters_changed";
    for (int j = 0; j < NJ; j++) {
        const int lo = ARM_P_QLIM_LO + j * ARM_P_JOINT_STRIDE;
        const int hi = ARM_P_QLIM_HI + j * ARM_P_JOINT_STRIDE;
        if (!(m->p[lo] < m->p[hi])) {
            return fmu_error(instance, "%s: %s = %.16g %s must be less than %s = %.16g %s", fn,
                             arm_p_name(lo), m->p[lo], arm_p_unit(lo), arm_p_name(hi), m->p[hi],
                             arm_p_unit(hi));
        }
        const int g = ARM_P_G + j * ARM_P_JOINT_STRIDE;
        if (m->p[g] == 0.0) {
            return fmu_error(instance, "%s: %s = 0, expected a non-zero gear ratio (motor "
                             "inertia and friction are reflected by G^2 and |G|)", fn,
                             arm_p_name(g));
        }
        const FmuStatus s = arm_check_inertia(instance, m, j);
        if (s != FMU_OK) {
            return s;
        }
    }
    const FmuStatus base = arm_rotation(instance, pe, ARM_P_BASE_00, "base",
                                        m->base_rotation_form, m->base_rpy);
    if (base > FMU_WARNING) {
        return base;
    }
    const FmuStatus tool = arm_rotation(instance, pe, ARM_P_TOOL_00, "tool",
                                        m->tool_rotation_form, m->tool_rpy);
    return tool > base ? tool : base;
}

void fmu_model_set_start_values(ModelData *m) {
    (void)m; /* every field is a variable with a start value, or calculated */
}

FmuStatus fmu_model_parameters_changed(FmuInstance *instance, ModelData *m) {
    static const char fn[] = "fmu_model_parameters_changed";
    double pe[ARM_N_P];
    memcpy(pe, m->p, sizeof pe);
    FmuStatus status = arm_check_functions(instance, fn);
    if (status == FMU_OK) {
        status = arm_check_parameters(instance, m, pe);
    }
    if (status > FMU_WARNING) {
        return status;
    }
    const FmuStatus checked = status;
    double k[ARM_N_K];
    const double *in[] = {pe};
    double *out[] = {k};
    status = arm_eval(instance, fn, ARM_DERIVE, in, 1, out, 1);
    if (status != FMU_OK) {
        return status;
    }
    for (int i = 0; i < ARM_N_K; i++) {
        if (!isfinite(k[i])) {
            return fmu_error(instance, "%s: acs_derive gives k[%d] = %.16g, not a finite number",
                             fn, i, k[i]);
        }
    }
    memcpy(m->k, k, sizeof k);
    return checked;
}

FmuStatus fmu_model_exit_initialization(FmuInstance *instance, ModelData *m) {
    FmuStatus status = FMU_OK;
    memcpy(m->q, m->q0, sizeof m->q);
    memcpy(m->qd, m->qd0, sizeof m->qd);
    for (int j = 0; j < NJ; j++) {
        const int lo = ARM_P_QLIM_LO + j * ARM_P_JOINT_STRIDE;
        const int hi = ARM_P_QLIM_HI + j * ARM_P_JOINT_STRIDE;
        if (m->q0[j] < m->p[lo] || m->q0[j] > m->p[hi]) {
            fmu_log(instance, FMU_WARNING, FMU_LOG_STATUS_WARNING,
                    "fmu_model_exit_initialization: q0[%d] = %.16g %s is outside [%s, %s] = "
                    "[%.16g, %.16g] %s: the joint stop (k_stop = %.16g, d_stop = %.16g) pushes "
                    "it back",
                    j + 1, m->q0[j], fmu_variable_unit((FmuValueReference)(ARM_VR_Q0 + j)),
                    arm_p_name(lo), arm_p_name(hi), m->p[lo], m->p[hi], arm_p_unit(lo),
                    m->p[ARM_P_K_STOP], m->p[ARM_P_D_STOP]);
            status = FMU_WARNING;
        }
    }
    return status;
}

/* ------------------------------------------------------------------------
 * Evaluation
 * ------------------------------------------------------------------------ */

static FmuStatus arm_accel(FmuInstance *instance, const char *caller, const ModelData *m,
                           double qdd[NJ]) {
    const double *in[] = {m->q, m->qd, m->tau, m->k};
    double *out[] = {qdd};
    return arm_eval(instance, caller, ARM_ACCEL, in, 4, out, 1);
}

/* Discard (the importer may retry with another state) if a result is not finite. */
static FmuStatus arm_check_finite(FmuInstance *instance, const char *caller, const char *what,
                                  const double x[], int n, double t) {
    for (int i = 0; i < n; i++) {
        if (!isfinite(x[i])) {
            return fmu_discard(instance, "%s: %s[%d] = %.16g at t = %.16g is not a finite number "
                               "(is the inertia matrix singular: a joint whose link has m = 0 "
                               "and I = 0 and whose motor has Jm = 0?)",
                               caller, what, i + 1, x[i], t);
        }
    }
    return FMU_OK;
}

FmuStatus fmu_model_calculate_values(FmuInstance *instance, ModelData *m, double t) {
    static const char fn[] = "fmu_model_calculate_values";
    double qdd[NJ], tool[ARM_N_TOOL];
    FmuStatus status = arm_accel(instance, fn, m, qdd);
    if (status != FMU_OK) {
        return status;
    }
    const double *in[] = {m->q, m->k};
    double *out[] = {tool, tool + 3, tool + 7};
    status = arm_eval(instance, fn, ARM_TOOL, in, 2, out, 3);
    if (status == FMU_OK) {
        status = arm_check_finite(instance, fn, "qdd", qdd, NJ, t);
    }
    if (status == FMU_OK) {
        status = arm_check_finite(instance, fn, "tool pose", tool, ARM_N_TOOL, t);
    }
    if (status != FMU_OK) {
        return status;
    }
    memcpy(m->qdd, qdd, sizeof qdd);
    memcpy(m->tool, tool, sizeof tool);
    return FMU_OK;
}

/* ------------------------------------------------------------------------
 * Get and set
 * ------------------------------------------------------------------------ */

/* Index of vr in the block [first, first + n), or -1. */
static int arm_block(FmuValueReference vr, int first, int n) {
    const long i = (long)vr - (long)first;
    return i >= 0 && i < n ? (int)i : -1;
}

FmuStatus fmu_model_set_float64(FmuInstance *instance, ModelData *m, FmuValueReference vr,
                                double value) {
    int i;
    if ((i = arm_block(vr, ARM_VR_P, ARM_N_P)) >= 0) {
        m->p[i] = value;
    } else if ((i = arm_block(vr, ARM_VR_TAU, NJ)) >= 0) {
        m->tau[i] = value;
    } else if ((i = arm_block(vr, ARM_VR_Q0, NJ)) >= 0) {
        m->q0[i] = value; /* fixed: only before the end of initialization, when q = q0 */
        m->q[i] = value;
    } else if ((i = arm_block(vr, ARM_VR_QD0, NJ)) >= 0) {
        m->qd0[i] = value;
        m->qd[i] = value;
    } else if (vr == ARM_VR_H_INTERNAL) {
        m->h_internal = value;
    } else if (vr == ARM_VR_BASE_ROTATION_FORM) {
        m->base_rotation_form = value;
    } else if ((i = arm_block(vr, ARM_VR_BASE_RPY, 3)) >= 0) {
        m->base_rpy[i] = value;
    } else if (vr == ARM_VR_TOOL_ROTATION_FORM) {
        m->tool_rotation_form = value;
    } else if ((i = arm_block(vr, ARM_VR_TOOL_RPY, 3)) >= 0) {
        m->tool_rpy[i] = value;
    } else if (vr == ARM_VR_ROBOT_HASH) {
        m->robot_hash = value; /* constant: written once, from its start value */
    } else {
        return fmu_error(instance, "fmu_model_set_float64: %s (value reference %u) cannot be set",
                         fmu_variable_name(vr), (unsigned)vr);
    }
    return FMU_OK;
}

FmuStatus fmu_model_get_float64(FmuInstance *instance, const ModelData *m, FmuValueReference vr,
                                double *value) {
    int i;
    if ((i = arm_block(vr, ARM_VR_P, ARM_N_P)) >= 0) {
        *value = m->p[i];
    } else if ((i = arm_block(vr, ARM_VR_TAU, NJ)) >= 0) {
        *value = m->tau[i];
    } else if ((i = arm_block(vr, ARM_VR_Q, NJ)) >= 0) {
        *value = m->q[i];
    } else if ((i = arm_block(vr, ARM_VR_QD, NJ)) >= 0 ||
               (i = arm_block(vr, ARM_VR_DER_Q, NJ)) >= 0) {
        *value = m->qd[i];
    } else if ((i = arm_block(vr, ARM_VR_QDD, NJ)) >= 0 ||
               (i = arm_block(vr, ARM_VR_DER_QD, NJ)) >= 0) {
        *value = m->qdd[i];
    } else if ((i = arm_block(vr, ARM_VR_X_TOOL, ARM_N_TOOL)) >= 0) {
        *value = m->tool[i];
    } else if ((i = arm_block(vr, ARM_VR_Q0, NJ)) >= 0) {
        *value = m->q0[i];
    } else if ((i = arm_block(vr, ARM_VR_QD0, NJ)) >= 0) {
        *value = m->qd0[i];
    } else if (vr == ARM_VR_H_INTERNAL) {
        *value = m->h_internal;
    } else if (vr == ARM_VR_BASE_ROTATION_FORM) {
        *value = m->base_rotation_form;
    } else if ((i = arm_block(vr, ARM_VR_BASE_RPY, 3)) >= 0) {
        *value = m->base_rpy[i];
    } else if (vr == ARM_VR_TOOL_ROTATION_FORM) {
        *value = m->tool_rotation_form;
    } else if ((i = arm_block(vr, ARM_VR_TOOL_RPY, 3)) >= 0) {
        *value = m->tool_rpy[i];
    } else if (vr == ARM_VR_ROBOT_HASH) {
        *value = m->robot_hash;
    } else {
        return fmu_error(instance, "fmu_model_get_float64: value reference %u is not a variable "
                         "of the arm model", (unsigned)vr);
    }
    return FMU_OK;
}

/* ------------------------------------------------------------------------
 * Model exchange
 * ------------------------------------------------------------------------ */

void fmu_model_get_continuous_states(const ModelData *m, double x[]) {
    memcpy(x, m->q, sizeof m->q);
    memcpy(x + NJ, m->qd, sizeof m->qd);
}

void fmu_model_set_continuous_states(ModelData *m, const double x[]) {
    memcpy(m->q, x, sizeof m->q);
    memcpy(m->qd, x + NJ, sizeof m->qd);
}

FmuStatus fmu_model_get_derivatives(FmuInstance *instance, ModelData *m, double t, double dx[]) {
    (void)t; /* autonomous */
    memcpy(dx, m->qd, sizeof m->qd);
    return arm_accel(instance, "fmu_model_get_derivatives", m, dx + NJ);
}

/* Knowns are states and inputs: accumulate the seed into (dq, dqd, dtau). */
static FmuStatus arm_seed(FmuInstance *instance, const FmuValueReference knowns[],
                          size_t n_knowns, const double seed[], double dx[3 * NJ]) {
    memset(dx, 0, 3 * NJ * sizeof dx[0]);
    for (size_t j = 0; j < n_knowns; j++) {
        int i;
        if ((i = arm_block(knowns[j], ARM_VR_Q, NJ)) >= 0) {
            dx[i] += seed[j];
        } else if ((i = arm_block(knowns[j], ARM_VR_QD, NJ)) >= 0) {
            dx[NJ + i] += seed[j];
        } else if ((i = arm_block(knowns[j], ARM_VR_TAU, NJ)) >= 0) {
            dx[2 * NJ + i] += seed[j];
        } else {
            return fmu_error(instance, "fmu_model_get_directional_derivative: knowns[%zu] = %s "
                             "(value reference %u), expected a state (q[i], qd[i]) or an input "
                             "(tau[i])", j, fmu_variable_name(knowns[j]), (unsigned)knowns[j]);
        }
    }
    return FMU_OK;
}

FmuStatus fmu_model_get_directional_derivative(FmuInstance *instance, ModelData *m,
                                               const FmuValueReference unknowns[],
                                               size_t n_unknowns,
                                               const FmuValueReference knowns[], size_t n_knowns,
                                               const double seed[], double sensitivity[]) {
    static const char fn[] = "fmu_model_get_directional_derivative";
    double dx[3 * NJ]; /* dq, dqd, dtau */
    FmuStatus status = arm_seed(instance, knowns, n_knowns, seed, dx);
    if (status != FMU_OK) {
        return status;
    }
    bool need_accel = false, need_tool = false;
    for (size_t i = 0; i < n_unknowns; i++) {
        const FmuValueReference u = unknowns[i];
        if (arm_block(u, ARM_VR_QDD, NJ) >= 0 || arm_block(u, ARM_VR_DER_QD, NJ) >= 0) {
            need_accel = true;
        } else if (arm_block(u, ARM_VR_X_TOOL, ARM_N_TOOL) >= 0) {
            need_tool = true;
        } else if (arm_block(u, ARM_VR_Q, NJ) < 0 && arm_block(u, ARM_VR_QD, NJ) < 0 &&
                   arm_block(u, ARM_VR_DER_Q, NJ) < 0) {
            return fmu_error(instance, "%s: unknowns[%zu] = %s (value reference %u), expected a "
                             "derivative or an output", fn, i, fmu_variable_name(u), (unsigned)u);
        }
    }
    double dqdd[NJ] = {0}, dtool[ARM_N_TOOL] = {0};
    if (need_accel) {
        const double *in[] = {m->q, m->qd, m->tau, dx, dx + NJ, dx + 2 * NJ, m->k};
        double *out[] = {dqdd};
        status = arm_eval(instance, fn, ARM_ACCEL_JVP, in, 7, out, 1);
    }
    if (status == FMU_OK && need_tool) {
        const double *in[] = {m->q, dx, m->k};
        double *out[] = {dtool, dtool + 3, dtool + 7};
        status = arm_eval(instance, fn, ARM_TOOL_JVP, in, 3, out, 3);
    }
    if (status != FMU_OK) {
        return status;
    }
    for (size_t i = 0; i < n_unknowns; i++) {
        const FmuValueReference u = unknowns[i];
        int k;
        if ((k = arm_block(u, ARM_VR_Q, NJ)) >= 0) {
            sensitivity[i] = dx[k];
        } else if ((k = arm_block(u, ARM_VR_QD, NJ)) >= 0 ||
                   (k = arm_block(u, ARM_VR_DER_Q, NJ)) >= 0) {
            sensitivity[i] = dx[NJ + k];
        } else if ((k = arm_block(u, ARM_VR_QDD, NJ)) >= 0 ||
                   (k = arm_block(u, ARM_VR_DER_QD, NJ)) >= 0) {
            sensitivity[i] = dqdd[k];
        } else {
            sensitivity[i] = dtool[arm_block(u, ARM_VR_X_TOOL, ARM_N_TOOL)];
        }
    }
    return FMU_OK;
}

/* ------------------------------------------------------------------------
 * Co-simulation
 * ------------------------------------------------------------------------ */

double fmu_model_internal_step(const ModelData *m) { return m->h_internal; }

FmuStatus fmu_model_do_step(FmuInstance *instance, ModelData *m, double t, double h) {
    static const char fn[] = "fmu_model_do_step";
    double q1[NJ], qd1[NJ];
    const double *in[] = {m->q, m->qd, m->tau, &h, m->k};
    double *out[] = {q1, qd1};
    const FmuStatus status = arm_eval(instance, fn, ARM_RK4, in, 5, out, 2);
    if (status != FMU_OK) {
        return status;
    }
    for (int i = 0; i < NJ; i++) {
        if (!(isfinite(q1[i]) && isfinite(qd1[i]))) {
            return fmu_discard(instance, "%s: the RK4 step from t = %.16g with h = %.16g s would "
                               "give q[%d] = %.16g, qd[%d] = %.16g (not finite); the step is not "
                               "taken (a singular inertia matrix, or a step too large for the "
                               "joint stops with k_stop = %.16g?)",
                               fn, t, h, i + 1, q1[i], i + 1, qd1[i], m->p[ARM_P_K_STOP]);
        }
    }
    memcpy(m->q, q1, sizeof q1);
    memcpy(m->qd, qd1, sizeof qd1);
    return FMU_OK;
}
