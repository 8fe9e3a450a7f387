/* The plant step; see plant.h. The same two generated functions, with the same
 * arguments, the sim backend's Python loop called once per inner step: the results
 * are those of that loop, bit for bit. */
#include <string.h>

#include "armcosim_gen.h"
#include "plant.h"

/* CasADi's work sizes of this arm type, from the generated header; +1 keeps an
 * empty work vector a legal C array. */
#define RK4_W (acs_rk4_SZ_W + 1)
#define RK4_IW (acs_rk4_SZ_IW + 1)
#define ACC_W (acs_accel_sim_SZ_W + 1)
#define ACC_IW (acs_accel_sim_SZ_IW + 1)

int acs_plant_step(const double *k, double *x, const double *tau, const double *h, int n,
                   double *qdd)
{
    const casadi_real *arg[acs_rk4_SZ_ARG > acs_accel_sim_SZ_ARG ? acs_rk4_SZ_ARG
                                                                 : acs_accel_sim_SZ_ARG];
    casadi_real *res[acs_rk4_SZ_RES > acs_accel_sim_SZ_RES ? acs_rk4_SZ_RES
                                                           : acs_accel_sim_SZ_RES];
    casadi_int iw[RK4_IW > ACC_IW ? RK4_IW : ACC_IW];
    casadi_real w[RK4_W > ACC_W ? RK4_W : ACC_W];
    /* CasADi may read an input after writing an output: never alias them. */
    double q1[ACS_PLANT_N], qd1[ACS_PLANT_N];
    int i;

    if (n < 0) return ACS_PLANT_BAD_STEPS;
    for (i = 0; i < n; ++i) {
        arg[0] = x; arg[1] = x + ACS_PLANT_N; arg[2] = tau; arg[3] = h; arg[4] = k;
        res[0] = q1; res[1] = qd1;
        if (acs_rk4(arg, res, iw, w, 0) != 0) return ACS_PLANT_MODEL_FAILED;
        memcpy(x, q1, sizeof q1);
        memcpy(x + ACS_PLANT_N, qd1, sizeof qd1);
    }
    arg[0] = x; arg[1] = x + ACS_PLANT_N; arg[2] = tau; arg[3] = k;
    res[0] = qdd;
    if (acs_accel_sim(arg, res, iw, w, 0) != 0) return ACS_PLANT_MODEL_FAILED;
    return ACS_PLANT_OK;
}

int acs_plant_period(const acs_plant *p)
{
    return acs_plant_step(p->k, p->x, p->tau, p->h, p->n, p->qdd);
}
