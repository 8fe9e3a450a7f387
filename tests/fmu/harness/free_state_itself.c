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

#include "fmi2Functions.h"
#include "fmi3Functions.h"

static void *lib;

static void *sym(const char *prefix, const char *name) {
    char full[256];
    snprintf(full, sizeof full, "%s%s", prefix, name);
    void *f = dlsym(lib, full);
    if (f == NULL) {
        fprintf(stderr, "no symbol %s\n", full);
        exit(3);
    }
    return f;
}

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

static int run3(const char *token) {
    fmi3InstantiateCoSimulationTYPE *inst = sym("", "fmi3InstantiateCoSimulation");
    fmi3EnterInitializationModeTYPE *enter = sym("", "fmi3EnterInitializationMode");
    fmi3ExitInitializationModeTYPE *exit_ = sym("", "fmi3ExitInitializationMode");
    fmi3DoStepTYPE *step = sym("", "fmi3DoStep");
    fmi3GetFMUStateTYPE *get = sym("", "fmi3GetFMUState");
    fmi3SetFMUStateTYPE *set = sym("", "fmi3SetFMUState");
    fmi3FreeFMUStateTYPE *free_ = sym("", "fmi3FreeFMUState");
    fmi3TerminateTYPE *term = sym("", "fmi3Terminate");
    fmi3FreeInstanceTYPE *free_inst = sym("", "fmi3FreeInstance");
    fmi3Instance c = inst("harness", token, NULL, fmi3False, fmi3True, fmi3False, fmi3False,
                          NULL, 0, NULL, logger3, NULL);
    if (c == NULL) {
        fprintf(stderr, "instantiation failed\n");
        return 3;
    }
    fmi3Boolean event, terminate, early;
    fmi3Float64 last;
    check("fmi3EnterInitializationMode", enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0));
    check("fmi3ExitInitializationMode", exit_(c));
    check("fmi3DoStep", step(c, 0.0, 1e-3, fmi3True, &event, &terminate, &early, &last));
    for (int round = 0; round < 3; round++) {
        fmi3FMUState s = NULL;
        check("fmi3GetFMUState", get(c, &s));
        /* the non-conforming call, exactly as fmusim makes it */
        check("fmi3FreeFMUState(state itself)", free_(c, (fmi3FMUState *)s));
    }
    fmi3FMUState s = NULL; /* and the conforming one still works */
    check("fmi3GetFMUState", get(c, &s));
    check("fmi3DoStep", step(c, 1e-3, 1e-3, fmi3True, &event, &terminate, &early, &last));
    check("fmi3SetFMUState", set(c, s));
    check("fmi3FreeFMUState", free_(c, &s));
    printf("state after free: %s\n", s == NULL ? "NULL" : "not NULL");
    check("fmi3Terminate", term(c));
    free_inst(c);
    return failures == 0 ? 0 : 1;
}

static int run2(const char *token) {
    fmi2InstantiateTYPE *inst = sym("", "fmi2Instantiate");
    fmi2SetupExperimentTYPE *setup = sym("", "fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE *enter = sym("", "fmi2EnterInitializationMode");
    fmi2ExitInitializationModeTYPE *exit_ = sym("", "fmi2ExitInitializationMode");
    fmi2DoStepTYPE *step = sym("", "fmi2DoStep");
    fmi2GetFMUstateTYPE *get = sym("", "fmi2GetFMUstate");
    fmi2SetFMUstateTYPE *set = sym("", "fmi2SetFMUstate");
    fmi2FreeFMUstateTYPE *free_ = sym("", "fmi2FreeFMUstate");
    fmi2TerminateTYPE *term = sym("", "fmi2Terminate");
    fmi2FreeInstanceTYPE *free_inst = sym("", "fmi2FreeInstance");
    fmi2CallbackFunctions cb = {logger2, calloc, free, NULL, NULL};
    fmi2Component c = inst("harness", fmi2CoSimulation, token, NULL, &cb, fmi2False,
                           fmi2True);
    if (c == NULL) {
        fprintf(stderr, "instantiation failed\n");
        return 3;
    }
    check("fmi2SetupExperiment", setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    check("fmi2EnterInitializationMode", enter(c));
    check("fmi2ExitInitializationMode", exit_(c));
    check("fmi2DoStep", step(c, 0.0, 1e-3, fmi2True));
    for (int round = 0; round < 3; round++) {
        fmi2FMUstate s = NULL;
        check("fmi2GetFMUstate", get(c, &s));
        check("fmi2FreeFMUstate(state itself)", free_(c, (fmi2FMUstate *)s));
    }
    fmi2FMUstate s = NULL;
    check("fmi2GetFMUstate", get(c, &s));
    check("fmi2DoStep", step(c, 1e-3, 1e-3, fmi2True));
    check("fmi2SetFMUstate", set(c, s));
    check("fmi2FreeFMUstate", free_(c, &s));
    printf("state after free: %s\n", s == NULL ? "NULL" : "not NULL");
    check("fmi2Terminate", term(c));
    free_inst(c);
    return failures == 0 ? 0 : 1;
}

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
