/* Times armcosim's closed-form inverse kinematics (acs_ikine) called from C.
 *
 * Usage:  ik_ours check LIB INPUT        every solution of every pose (%.17g)
 *         ik_ours time LIB INPUT MS      one timing round: ns per acs_ikine call, and
 *                                        ns per pose of one acs_ikine_batch call
 *         ik_ours count LIB INPUT N      N acs_ikine calls, untimed (for an
 *                                        instruction-counting profiler such as callgrind)
 *
 * LIB is build/lib/libarmcosim_<T>.so, loaded with dlopen exactly as the product
 * ships it. INPUT (text, written by bench/ik.py): n_k, then k (n_k values); n_poses,
 * then per pose its 16 values, column-major (world <- tool), as acs_ikine takes them.
 *
 * The timed loop cycles through the poses, so every call sees a new pose and nothing
 * can be hoisted; the solution count and one joint value of every call feed a
 * checksum that is printed, so no call can be dropped.
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "ik.h"

#define NJ 6
#define MAX_POSES 4096
#define MAX_K 4096

typedef int (*ikine_fn)(const double *T, const double *k, double *q, int *flags, int *reason);
typedef int (*ikine_batch_fn)(long n, const double *T, const double *k, double *q, int *flags,
                              int *nsol, int *reason);

static double g_k[MAX_K];
static long g_nk;
static double g_T[MAX_POSES][16];
static long g_np;
static double g_q[ACS_IK_MAX_SOLUTIONS * NJ];
static int g_flags[ACS_IK_MAX_SOLUTIONS];
static double g_bq[MAX_POSES * ACS_IK_MAX_SOLUTIONS * NJ];
static int g_bflags[MAX_POSES * ACS_IK_MAX_SOLUTIONS], g_bnsol[MAX_POSES], g_breason[MAX_POSES];
static ikine_fn g_ikine;
static ikine_batch_fn g_batch;
static double sink;

static void die(const char *msg)
{
    fprintf(stderr, "ik_ours: %s\n", msg);
    exit(2);
}

static void load(const char *lib)
{
    void *h = dlopen(lib, RTLD_NOW | RTLD_LOCAL);
    void *f, *b;
    if (!h) {
        fprintf(stderr, "ik_ours: dlopen: %s\n", dlerror());
        exit(2);
    }
    f = dlsym(h, "acs_ikine");
    b = dlsym(h, "acs_ikine_batch");
    if (!f || !b) die("the library has no acs_ikine / acs_ikine_batch");
    /* POSIX guarantees that a dlsym result converts to a function pointer. */
    memcpy(&g_ikine, &f, sizeof g_ikine);
    memcpy(&g_batch, &b, sizeof g_batch);
}

static void read_input(const char *path)
{
    FILE *fh = fopen(path, "r");
    long i, j;
    if (!fh) die("cannot open input");
    if (fscanf(fh, "%ld", &g_nk) != 1 || g_nk <= 0 || g_nk > MAX_K) die("bad n_k");
    for (i = 0; i < g_nk; ++i)
        if (fscanf(fh, "%lf", &g_k[i]) != 1) die("bad k");
    if (fscanf(fh, "%ld", &g_np) != 1 || g_np <= 0 || g_np > MAX_POSES) die("bad n_poses");
    for (i = 0; i < g_np; ++i)
        for (j = 0; j < 16; ++j)
            if (fscanf(fh, "%lf", &g_T[i][j]) != 1) die("bad pose");
    fclose(fh);
}

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

/* n calls of acs_ikine cycling through the poses from *s; returns a checksum term. */
static double run_ikine(long n, long *s)
{
    long i;
    double acc = 0.0;
    int reason, m;
    for (i = 0; i < n; ++i) {
        m = g_ikine(g_T[*s], g_k, g_q, g_flags, &reason);
        acc += (double)m + (double)reason;
        if (m > 0) acc += g_q[0];
        if (++*s == g_np) *s = 0;
    }
    return acc;
}

/* ns per acs_ikine call over a loop of about ms milliseconds (calibrated first). */
static double time_ikine(double ms)
{
    long n = 256, s = 0;
    double t0, t1, acc = 0.0;
    /* Calibrate: double the call count until one loop takes >= 1/8 of the budget. */
    for (;;) {
        t0 = now_ns();
        acc += run_ikine(n, &s);
        t1 = now_ns();
        if (t1 - t0 >= ms * 1e6 / 8.0) break;
        n *= 2;
    }
    n = (long)((double)n * ms * 1e6 / (t1 - t0)) + 1;
    t0 = now_ns();
    acc += run_ikine(n, &s);
    t1 = now_ns();
    sink += acc;
    return (t1 - t0) / (double)n;
}

/* reps calls of acs_ikine_batch over all poses. */
static void run_batch(long reps)
{
    long r;
    for (r = 0; r < reps; ++r) {
        if (g_batch(g_np, &g_T[0][0], g_k, g_bq, g_bflags, g_bnsol, g_breason) != 0)
            die("acs_ikine_batch failed");
        sink += (double)g_bnsol[r % g_np];
    }
}

/* ns per pose of acs_ikine_batch over all poses, repeated for about ms milliseconds. */
static double time_batch(double ms)
{
    long reps = 1;
    double t0, t1;
    for (;;) {
        t0 = now_ns();
        run_batch(reps);
        t1 = now_ns();
        if (t1 - t0 >= ms * 1e6 / 8.0) break;
        reps *= 2;
    }
    reps = (long)((double)reps * ms * 1e6 / (t1 - t0)) + 1;
    t0 = now_ns();
    run_batch(reps);
    t1 = now_ns();
    return (t1 - t0) / ((double)reps * (double)g_np);
}

int main(int argc, char **argv)
{
    long s;
    int i, j, m, reason;
    if (argc < 4) die("usage: ik_ours check|time|count LIB INPUT [MS|N]");
    load(argv[2]);
    read_input(argv[3]);

    if (strcmp(argv[1], "check") == 0) {
        /* Per pose: "pose n reason", then "q flags q1 .. q6" per solution. */
        for (s = 0; s < g_np; ++s) {
            m = g_ikine(g_T[s], g_k, g_q, g_flags, &reason);
            printf("pose %d %d\n", m, reason);
            for (i = 0; i < m; ++i) {
                printf("q %d", g_flags[i]);
                for (j = 0; j < NJ; ++j) printf(" %.17g", g_q[i * NJ + j]);
                printf("\n");
            }
        }
        return 0;
    }
    if (strcmp(argv[1], "time") == 0) {
        double ms = argc > 4 ? atof(argv[4]) : 50.0;
        printf("ikine %.3f\n", time_ikine(ms));
        printf("batch %.3f\n", time_batch(ms));
        printf("checksum %g\n", sink);
        return 0;
    }
    if (strcmp(argv[1], "count") == 0) {
        long n = argc > 4 ? atol(argv[4]) : 1000;
        s = 0;
        sink += run_ikine(n, &s);
        printf("checksum %g\n", sink);
        return 0;
    }
    die("unknown mode");
    return 2;
}
