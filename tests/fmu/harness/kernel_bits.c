/* Prints, in C99's exact hexadecimal form (%a), what the FMU's generated kernels give:
 * an RK4 trajectory (acs_rk4) and, at its first states, acs_accel_sim, acs_tool and
 * their directional derivatives. Linked once with the FMU's object (kernels compiled
 * for several instruction sets, one picked at load time) and once with the same C
 * compiled for the baseline only; the two outputs must be equal to the last bit.
 *
 * Usage:  kernel_bits P_FILE N_STEPS
 *
 * P_FILE holds the raw parameters p (models/params.py layout), then q0 (6 numbers).
 */
#include <stdio.h>
#include <stdlib.h>

#include "arm_casadi.h"
#include "arm_casadi_sizes.h"

#define MAX_P 1024
#define N_CHECKED 50

static void print(const char *what, long step, const double *x, int n) {
    printf("%s %ld", what, step);
    for (int i = 0; i < n; i++) {
        printf(" %a", x[i]);
    }
    printf("\n");
}

static int call(int (*f)(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int),
                const casadi_real **arg, casadi_real **res) {
    casadi_int iw[ARM_SZ_IW];
    casadi_real w[ARM_SZ_W];
    return f(arg, res, iw, w, 0);
}

int main(int argc, char **argv) {
    static double p[MAX_P], k[MAX_P];
    double q[6], qd[6], tau[6], q1[6], qd1[6], h = 1e-3;
    double dq[6], dqd[6], dtau[6], qdd[6], dqdd[6], tool[10], dtool[10];
    if (argc != 3 || acs_derive_sparsity_in(0)[0] > MAX_P ||
        acs_derive_sparsity_out(0)[0] > MAX_P) {
        fprintf(stderr, "usage: kernel_bits P_FILE N_STEPS\n");
        return 2;
    }
    FILE *fh = fopen(argv[1], "r");
    if (fh == NULL) {
        fprintf(stderr, "kernel_bits: cannot open %s\n", argv[1]);
        return 2;
    }
    for (casadi_int i = 0; i < acs_derive_sparsity_in(0)[0]; i++) {
        if (fscanf(fh, "%lf", &p[i]) != 1) {
            fprintf(stderr, "kernel_bits: bad p[%lld]\n", (long long)i);
            return 2;
        }
    }
    for (int j = 0; j < 6; j++) {
        if (fscanf(fh, "%lf", &q[j]) != 1) {
            fprintf(stderr, "kernel_bits: bad q0[%d]\n", j);
            return 2;
        }
        qd[j] = 0.5 - 0.2 * j; /* moving, so that friction and the stops take part */
        dq[j] = 1.0 + j;
        dqd[j] = 0.25 * j - 0.5;
        dtau[j] = 0.1 * (j + 1);
    }
    fclose(fh);
    const casadi_real *arg[ARM_SZ_ARG];
    casadi_real *res[ARM_SZ_RES];
    arg[0] = p;
    res[0] = k;
    int rc = call(acs_derive, arg, res);
    const long n_steps = atol(argv[2]);
    for (long s = 0; s < n_steps && rc == 0; s++) {
        for (int j = 0; j < 6; j++) {
            tau[j] = (double)((s * (j + 3)) % 17) - 8.0; /* a torque that changes every step */
        }
        if (s < N_CHECKED) {
            const casadi_real *a_accel[] = {q, qd, tau, k};
            casadi_real *r_accel[] = {qdd};
            const casadi_real *a_jvp[] = {q, qd, tau, dq, dqd, dtau, k};
            casadi_real *r_jvp[] = {dqdd};
            const casadi_real *a_tool[] = {q, k};
            casadi_real *r_tool[] = {tool, tool + 3, tool + 7};
            const casadi_real *a_tool_jvp[] = {q, dq, k};
            casadi_real *r_tool_jvp[] = {dtool, dtool + 3, dtool + 7};
            rc |= call(acs_accel_sim, a_accel, r_accel) | call(acs_accel_sim_jvp, a_jvp, r_jvp) |
                  call(acs_tool, a_tool, r_tool) | call(acs_tool_jvp, a_tool_jvp, r_tool_jvp);
            print("qdd", s, qdd, 6);
            print("dqdd", s, dqdd, 6);
            print("tool", s, tool, 10);
            print("dtool", s, dtool, 10);
        }
        const casadi_real *a_rk4[] = {q, qd, tau, &h, k};
        casadi_real *r_rk4[] = {q1, qd1};
        rc |= call(acs_rk4, a_rk4, r_rk4);
        for (int j = 0; j < 6; j++) {
            q[j] = q1[j];
            qd[j] = qd1[j];
        }
        print("q", s, q, 6);
        print("qd", s, qd, 6);
    }
    if (rc != 0) {
        fprintf(stderr, "kernel_bits: a kernel returned %d\n", rc);
        return 1;
    }
    return 0;
}
