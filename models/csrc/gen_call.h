/* One call of a CasADi-generated SX function, for the hand-written C that calls the
 * generated functions directly (ik.c, cartesian.c). Include after armcosim_gen.h (it
 * defines casadi_real and casadi_int).
 *
 * SX functions need no memory object, so mem 0 is used without checkout/release; their
 * argument and result counts are exactly their inputs and outputs, so arg and res are
 * passed as they are; their work sizes (none, for SX) are checked against the bounds
 * below on every call. */
#ifndef ARMCOSIM_GEN_CALL_H
#define ARMCOSIM_GEN_CALL_H

#define ACS_GEN_MAX_IW 64
#define ACS_GEN_MAX_W 1024

typedef int (*acs_gen_fn)(const casadi_real** arg, casadi_real** res, casadi_int* iw,
                          casadi_real* w, int mem);
typedef int (*acs_gen_work_fn)(casadi_int* sz_arg, casadi_int* sz_res, casadi_int* sz_iw,
                               casadi_int* sz_w);

/* f(arg, res) with work arrays on the stack; -1 if its sizes do not fit, else f's code. */
static inline int acs_gen_call(acs_gen_fn f, acs_gen_work_fn work, int n_in,
                               const casadi_real** arg, int n_out, casadi_real** res)
{
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    casadi_int iw[ACS_GEN_MAX_IW];
    casadi_real w[ACS_GEN_MAX_W];
    if (work(&sz_arg, &sz_res, &sz_iw, &sz_w) != 0 || sz_arg != n_in || sz_res != n_out
        || sz_iw > ACS_GEN_MAX_IW || sz_w > ACS_GEN_MAX_W)
        return -1;
    return f(arg, res, iw, w, 0);
}

/* acs_gen_call of the generated function `name` and its name_work companion. */
#define ACS_GEN_CALL(name, n_in, arg, n_out, res) \
    acs_gen_call(name, name##_work, n_in, arg, n_out, res)

#endif
