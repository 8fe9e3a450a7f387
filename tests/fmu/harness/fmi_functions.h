/* The FMI functions a harness calls, looked up in the FMU's binary (`lib`, which the
 * harness dlopens).
 *
 *   #define FMI2_FUNCTIONS(X) X(Instantiate) X(DoStep) ...   (the names without "fmi2")
 *   FMI_FUNCTIONS(2, FMI2_FUNCTIONS)
 *
 * makes f2.Instantiate, f2.DoStep, ... typed as fmi2Functions.h declares fmi2Instantiate,
 * fmi2DoStep, ..., and load2(), which fills them in the order listed; a missing symbol
 * ends the harness with exit 3, naming it. Likewise for FMI 3. */
#ifndef HARNESS_FMI_FUNCTIONS_H
#define HARNESS_FMI_FUNCTIONS_H

#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>

#include "fmi2Functions.h"
#include "fmi3Functions.h"

static void *lib;

static void *sym(const char *name) {
    void *f = dlsym(lib, name);
    if (f == NULL) {
        fprintf(stderr, "no symbol %s\n", name);
        exit(3);
    }
    return f;
}

#define FMI_MEMBER2(name) fmi2##name##TYPE *name;
#define FMI_MEMBER3(name) fmi3##name##TYPE *name;
#define FMI_LOAD2(name) f2.name = (fmi2##name##TYPE *)sym("fmi2" #name);
#define FMI_LOAD3(name) f3.name = (fmi3##name##TYPE *)sym("fmi3" #name);
#define FMI_FUNCTIONS(V, LIST)                                                             \
    static struct {                                                                        \
        LIST(FMI_MEMBER##V)                                                                \
    } f##V;                                                                                \
    static void load##V(void) { LIST(FMI_LOAD##V) }

#endif
