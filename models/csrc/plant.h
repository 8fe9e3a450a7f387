/* The arm plant advanced by one servo period in one call: n steps of the generated
 * RK4 (acs_rk4: the simulation law, regularised friction and the joint stops), then
 * the acceleration at the final state (acs_accel_sim), so that a Python caller (the
 * sim backend, and through it every simulated drive) touches the state once per
 * period instead of twice per inner step. No allocation, no global state.
 *
 * Units: q rad or m, qd rad/s or m/s, tau N·m or N, h s. x is (q[6], qd[6]).
 */
#ifndef ACS_PLANT_H
#define ACS_PLANT_H

#define ACS_PLANT_N 6

/* Return codes of acs_plant_step. */
#define ACS_PLANT_OK 0
#define ACS_PLANT_BAD_STEPS 1     /* n < 0 */
#define ACS_PLANT_MODEL_FAILED 2  /* acs_rk4 or acs_accel_sim returned non-zero */

/* x (12,) is advanced in place by n steps of length *h with the torque tau (6,),
 * constant over the period; qdd (6,) receives accel_sim(q, qd, tau) at the new
 * state. n = 0 only evaluates qdd. k: the kernel constants (acs_derive's output). */
int acs_plant_step(const double *k, double *x, const double *tau, const double *h, int n,
                   double *qdd);

/* acs_plant_step's arguments in one struct, filled once by a caller that steps the same
 * buffers every period (the sim backend): a call then passes one pointer, and a Python
 * caller pays ctypes' conversion of one argument instead of six (measured with
 * callgrind: ~3.7k instructions per call for six, on a ~22k-instruction 1-step period). */
typedef struct acs_plant {
    const double *k;
    double *x;
    const double *tau;
    const double *h;
    double *qdd;
    int n;
} acs_plant;

/* acs_plant_step(p->k, p->x, p->tau, p->h, p->n, p->qdd). */
int acs_plant_period(const acs_plant *p);

#endif
