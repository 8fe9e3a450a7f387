/* A tiny FMI importer that frees an FMU state the way fmusim 0.0.39's
 * FMISaveFMUStateToFile does: passing the state itself where the standard asks for
 * the address of the variable that holds it. Then it goes on using the instance, so a
 * corrupted heap or a crash shows.
 *
 * usage: free_state_itself 2|3 BINARY.so TOKEN
 * prints one line per call ("name status") and every log message ("log: ..."); exit 0
 * if every call returned OK. */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi_functions.h"

static int failures;

static void check(const char *what, int status) {
    printf("%s %d\n", what, status);
    if (status != 0) {
        failures++;
    }
}

static void logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                    fmi3String message) {
    (void)env;
    printf("log: [%d %s] %s\n", (int)status, category, message);
}

static void logger2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                    fmi2String category, fmi2String message, ...) {
    (void)env;
    (void)name;
    printf("log: [%d %s] %s\n", (int)status, category, message);
}

/* The functions each version calls, as f2.NAME and f3.NAME (fmi_functions.h) */
#define FMI2_FUNCTIONS(X)                                                                  \
    X(Instantiate) X(SetupExperiment) X(EnterInitializationMode) X(ExitInitializationMode) \
    X(DoStep) X(GetFMUstate) X(SetFMUstate) X(FreeFMUstate) X(Terminate) X(FreeInstance)
#define FMI3_FUNCTIONS(X)                                                                  \
    X(InstantiateCoSimulation) X(EnterInitializationMode) X(ExitInitializationMode)        \
    X(DoStep) X(GetFMUState) X(SetFMUState) X(FreeFMUState) X(Terminate) X(FreeInstance)
FMI_FUNCTIONS(2, FMI2_FUNCTIONS)
FMI_FUNCTIONS(3, FMI3_FUNCTIONS)

/* Up to the first step the versions differ in more than names: instantiated and
 * initialized (NULL if the instantiation failed), and one step of 1 ms. */
static fmi2Component start2(const char *token) {
    static const fmi2CallbackFunctions cb = {logger2, calloc, free, NULL, NULL};
    fmi2Component c = f2.Instantiate("harness", fmi2CoSimulation, token, NULL, &cb, fmi2False,
                                     fmi2True);
    if (c != NULL) {
        check("fmi2SetupExperiment",
              f2.SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
        check("fmi2EnterInitializationMode", f2.EnterInitializationMode(c));
        check("fmi2ExitInitializationMode", f2.ExitInitializationMode(c));
    }
    return c;
}
static fmi3Instance start3(const char *token) {
    fmi3Instance c = f3.InstantiateCoSimulation("harness", token, NULL, fmi3False, fmi3True,
                                                fmi3False, fmi3False, NULL, 0, NULL, logger3,
                                                NULL);
    if (c != NULL) {
        check("fmi3EnterInitializationMode",
              f3.EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0));
        check("fmi3ExitInitializationMode", f3.ExitInitializationMode(c));
    }
    return c;
}
static int step2(fmi2Component c, double t) { return f2.DoStep(c, t, 1e-3, fmi2True); }
static int step3(fmi3Instance c, double t) {
    fmi3Boolean event, terminate, early;
    fmi3Float64 last;
    return f3.DoStep(c, t, 1e-3, fmi3True, &event, &terminate, &early, &last);
}

/* From there on both versions make the same calls: RUN(V, S) makes runV, S spelling
 * "state" as version V does (fmi2FMUstate, fmi3FMUState). */
#define RUN(V, S)                                                                          \
    static int run##V(const char *token) {                                                 \
        load##V();                                                                         \
        void *c = start##V(token);                                                         \
        if (c == NULL) {                                                                   \
            fprintf(stderr, "instantiation failed\n");                                     \
            return 3;                                                                      \
        }                                                                                  \
        check("fmi" #V "DoStep", step##V(c, 0.0));                                         \
        for (int round = 0; round < 3; round++) {                                          \
            fmi##V##FMU##S s = NULL;                                                       \
            check("fmi" #V "GetFMU" #S, f##V.GetFMU##S(c, &s));                            \
            /* the non-conforming call, exactly as fmusim makes it */                      \
            check("fmi" #V "FreeFMU" #S "(state itself)",                                  \
                  f##V.FreeFMU##S(c, (fmi##V##FMU##S *)s));                                \
        }                                                                                  \
        fmi##V##FMU##S s = NULL; /* and the conforming one still works */                  \
        check("fmi" #V "GetFMU" #S, f##V.GetFMU##S(c, &s));                                \
        check("fmi" #V "DoStep", step##V(c, 1e-3));                                        \
        check("fmi" #V "SetFMU" #S, f##V.SetFMU##S(c, s));                                 \
        check("fmi" #V "FreeFMU" #S, f##V.FreeFMU##S(c, &s));                              \
        printf("state after free: %s\n", s == NULL ? "NULL" : "not NULL");                \
        check("fmi" #V "Terminate", f##V.Terminate(c));                                    \
        f##V.FreeInstance(c);                                                              \
        return failures == 0 ? 0 : 1;                                                      \
    }
RUN(2, state)
RUN(3, State)

int main(int argc, char **argv) {
    if (argc != 4) {
        fprintf(stderr, "usage: %s 2|3 BINARY.so TOKEN\n", argv[0]);
        return 2;
    }
    lib = dlopen(argv[2], RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        fprintf(stderr, "dlopen: %s\n", dlerror());
        return 3;
    }
    int rc = strcmp(argv[1], "2") == 0 ? run2(argv[3]) : run3(argv[3]);
    dlclose(lib);
    return rc;
}
