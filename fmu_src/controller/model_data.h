/*
 * model_data.h: the controller FMU's ModelData, plain data (no pointers), so that an
 * FMU state is one copy of this block. The variables are in
 * gateway/fmu_loop/controller.py; sizes and value-reference blocks come from the
 * generated controller_layout.h.
 */
#ifndef MODEL_DATA_H
#define MODEL_DATA_H

#include "cartesian.h"
#include "controller_layout.h"
#include "planner.h"
#include "servo.h"

#define NJ CTRL_N_JOINTS

/* What a communication step commits: the servo's integrator, the stop ramp, the count. */
typedef struct {
    acs_servo servo;          /* law, gains, limits, integral of e */
    int stopping;             /* a controlled stop is under way */
    double ramp_t0;           /* s, when it began */
    double ramp_q0[NJ];       /* state it began from */
    double ramp_qd0[NJ];
    double limit_mask;        /* what requested the stop (bits, see the variable table) */
    double k;                 /* servo steps taken (an integer) */
    double t_start;           /* s, time of step 0 */
} CtrlDiscrete;

#if CTRL_KIND == CTRL_KIND_CARTESIAN
/* The planned Cartesian line (calculated from points (the start), target_xyz,
 * target_rpy, durations and path_hz when they are set, by models/csrc/cartesian.c's
 * acs_cart_plan): its geometry and the IK branch table. */
typedef struct {
    acs_cart_line line;
    double duration;      /* s */
    int exact;            /* duration * path_hz is whole */
    double n_samples;     /* path samples, both ends included */
} CtrlPath;
#elif CTRL_KIND == CTRL_KIND_LSPB
/* The planned LSPB (calculated from points, durations, vmax, amax, synchronise and
 * path_hz when they are set, by models/csrc/planner.c's acs_lspb_plan): per joint. */
typedef struct {
    double t_min[NJ];     /* s, minimum time of each joint */
    double v[NJ];         /* peak speed |qd| */
    double tb[NJ];        /* s, blend (acceleration = deceleration) time */
    double tj[NJ];        /* s, arrival time */
    double duration;      /* s */
    int exact;            /* duration * path_hz is whole */
    double n_samples;     /* path samples, both ends included */
} CtrlPath;
#else
/* The planned path (calculated from points, durations, path_hz when they are set by
 * models/csrc/planner.c): the polynomial pieces of positive duration and the sample
 * grid. */
typedef struct {
    long n_pieces;                                   /* segments of positive duration */
    double starts[CTRL_N_SEGMENTS];                  /* s, local start time of each piece */
    double c[CTRL_N_SEGMENTS][CTRL_DEGREE + 1][NJ];  /* ascending coefficients of q */
    double duration;                                 /* s */
    int exact;                                       /* duration * path_hz is whole */
    double n_samples;                                /* path samples, both ends included */
} CtrlPath;
#endif

typedef struct ModelData {
    /* parameters */
    double kp[NJ], ki[NJ], kd[NJ], kff[NJ];
    double tau_max[NJ], i_max[NJ];
    double q_lo[NJ], q_hi[NJ], qd_max[NJ], stop_decel[NJ];
    double e_max, reaction, law, d_on_measurement, servo_period, robot_hash;
    double p[CTRL_N_P];       /* robot parameters, layout of models/params.py */
    double points[CTRL_N_POINTS * NJ]; /* via points, row-major (point, joint), rad or m */
    double durations[CTRL_N_SEGMENTS]; /* s per segment */
    double path_hz;                    /* path sampling rate, Hz */
#if CTRL_KIND == CTRL_KIND_CARTESIAN
    double target_xyz[3];              /* m, the line's goal tool position */
    double target_rpy[3];              /* rad, its orientation Rz(yaw) Ry(pitch) Rx(roll) */
#endif
#if CTRL_KIND == CTRL_KIND_LSPB
    double vmax[NJ], amax[NJ];         /* LSPB limits, rad/s or m/s, rad/s2 or m/s2 */
    double synchronise;                /* 1: all joints arrive together, 0: each at its own */
#endif
    /* calculated parameters */
    double k_const[CTRL_N_K]; /* kernel constants, acs_derive(p) */
    CtrlPath path;            /* planned from points, durations and path_hz */
    /* inputs */
    double q[NJ], qd[NJ], arm_hash;
    /* discrete state */
    CtrlDiscrete d;
    /* the step computed for the outputs of the current point, and whether nothing it
     * depends on was set since: doStep then commits it instead of computing it again */
    CtrlDiscrete pending;
    int pending_valid;
    /* outputs of the current communication point */
    double tau[NJ], q_ref[NJ], qd_ref[NJ], e[NJ], status, stop;
    double limit_mask;
} ModelData;

#endif /* MODEL_DATA_H */
