/* Batch evaluation of a generated CasADi function, for callers outside C (ctypes).
 *
 * One call evaluates f for n samples: input j of sample i starts at
 * in[j] + i * in_stride[j] (a stride of 0 passes the same block, e.g. the kernel
 * constants k, to every sample) and output j at out[j] + i * out_stride[j].
 * The caller supplies the argument/result pointer arrays and work vectors sized
 * from f_work, so this function allocates nothing. Returns 0, or the first
 * non-zero code of f together with the failing sample index in *failed.
 */
#include "armcosim_gen.h"

typedef int (*acs_fn)(const casadi_real **arg, casadi_real **res, casadi_int *iw,
                      casadi_real *w, int mem);

int acs_eval_batch(acs_fn f, long n, int n_in, const casadi_real *const *in,
                   const long *in_stride, int n_out, casadi_real *const *out,
                   const long *out_stride, const casadi_real **arg, casadi_real **res,
                   casadi_int *iw, casadi_real *w, long *failed)
{
    long i;
    int j, rc;
    for (i = 0; i < n; ++i) {
        for (j = 0; j < n_in; ++j) arg[j] = in[j] + i * in_stride[j];
        for (j = 0; j < n_out; ++j) res[j] = out[j] + i * out_stride[j];
        rc = f(arg, res, iw, w, 0);
        if (rc != 0) {
            *failed = i;
            return rc;
        }
    }
    *failed = -1;
    return 0;
}

/* sizeof(casadi_int) as this library was compiled: the ctypes binding (models/clib.py)
 * reads it instead of assuming CasADi's default. */
int acs_casadi_int_size(void) { return (int)sizeof(casadi_int); }
