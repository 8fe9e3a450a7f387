/*
 * model_data.h: the arm FMU's ModelData, plain data (no pointers), so that an FMU
 * state is one copy of this block. The variables are in models/fmu_variables.py;
 * the sizes and value-reference blocks come from the generated arm_layout.h.
 */
#ifndef MODEL_DATA_H
#define MODEL_DATA_H

#include "arm_layout.h"

typedef struct ModelData {
    /* parameters */
    double p[ARM_N_P];        /* raw parameters, layout of models/params.py */
    double q0[ARM_N_JOINTS];  /* initial state */
    double qd0[ARM_N_JOINTS];
    double h_internal;        /* s, co-simulation RK4 step */
    double base_rotation_form; /* 0: base rotation from p's matrix, 1: from base_rpy */
    double base_rpy[3];       /* rad, R = Rz(yaw) Ry(pitch) Rx(roll) */
    double tool_rotation_form;
    double tool_rpy[3];
    double robot_hash;        /* constant output: identity of the robot file */
    /* calculated parameters */
    double k[ARM_N_K];        /* kernel constants, acs_derive(p) */
    /* inputs */
    double tau[ARM_N_JOINTS];
    /* continuous states */
    double q[ARM_N_JOINTS];
    double qd[ARM_N_JOINTS];
    /* calculated outputs */
    double qdd[ARM_N_JOINTS];
    double tool[ARM_N_TOOL]; /* x_tool (3), quat_tool (4), rpy_tool (3) */
} ModelData;

#endif /* MODEL_DATA_H */
