/* Closed-form inverse kinematics, all solutions (see models/symbolic/inverse.py).
 *
 * One copy of ik.c is compiled into each build/lib/libarmcosim_<T>.so next to the
 * generated acs_ik_* functions of arm type T; these entry points are the same for
 * every type. Poses are 4x4 column-major world <- tool transforms in m; joint
 * values are rad (revolute, wrapped to (-pi, pi]) or m (prismatic).
 */
#ifndef ARMCOSIM_IK_H
#define ARMCOSIM_IK_H

/* At most 4 arm solutions times 2 wrist branches. */
#define ACS_IK_MAX_SOLUTIONS 8

/* Per-solution flag bits. */
#define ACS_IK_WITHIN_LIMITS 1  /* every q_i within [qlim_lo, qlim_hi] */
#define ACS_IK_WRIST_SINGULAR 2 /* |sin theta5| tiny: one representative theta4/theta6 split */

/* Why a pose has no solution (ACS_IK_OK when it has some). */
#define ACS_IK_OK 0
#define ACS_IK_UNREACHABLE 1  /* the wrist centre is outside the arm's workspace */
#define ACS_IK_BAD_INPUT 2    /* NULL pointer, non-finite or non-rigid T, non-finite k */
#define ACS_IK_DEGENERATE 3   /* degenerate geometry, or infinitely many arm solutions */
#define ACS_IK_EVAL_FAILED 4  /* a generated function failed (work size, return code) */
#define ACS_IK_N_REASONS 5

/* All solutions of one pose.
 * T: 16 doubles, column-major world <- tool pose. k: the kernel constants.
 * q: out, up to ACS_IK_MAX_SOLUTIONS rows of 6 (row-major). flags: out, one per row.
 * reason: out (may be NULL), ACS_IK_OK or why there is no solution.
 * Returns the number of solutions (0 .. ACS_IK_MAX_SOLUTIONS). */
int acs_ikine(const double* T, const double* k, double* q, int* flags, int* reason);

/* One-pose workspace for bindings, so that a call passes a single pointer (each
 * argument of a Python ctypes call costs about as much as 5 % of a solve). */
typedef struct {
    double T[16];  /* in: world <- tool pose, row-major (NumPy's C order) */
    const double* k;  /* in: the kernel constants */
    double q[ACS_IK_MAX_SOLUTIONS * 6];  /* out: solutions, row-major */
    /* out, 0 or 1: [i] solution i is within the joint limits, [ACS_IK_MAX_SOLUTIONS + i]
     * it is wrist-singular (two rows of booleans) */
    unsigned char flags[2 * ACS_IK_MAX_SOLUTIONS];
    int reason;  /* out: ACS_IK_OK or why there is no solution */
} acs_ik_workspace;

/* acs_ikine on a workspace: returns the number of solutions (0 for a NULL ws). */
int acs_ikine_ws(acs_ik_workspace* ws);

/* The workspace layout, for bindings to check theirs: sizeof, then the offsets of T,
 * k, q, flags and reason (6 values). */
void acs_ikine_ws_layout(long* layout);

/* n poses: T is n x 16, q is n x ACS_IK_MAX_SOLUTIONS x 6, flags n x MAX, nsol and
 * reason n. Unused rows of q are NaN. Returns 0, or -1 for a NULL pointer or n < 0. */
int acs_ikine_batch(long n, const double* T, const double* k, double* q, int* flags,
                    int* nsol, int* reason);

/* Name of a reason code ("ok", "unreachable", ...), "unknown" otherwise. */
const char* acs_ikine_reason_name(int reason);

/* The constants above, for bindings that cannot read this header. */
void acs_ikine_constants(int* max_solutions, int* flag_within_limits, int* flag_wrist_singular);

#endif
