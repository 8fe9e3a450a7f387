/*
 * controller_casadi_unit.c: compiles the CasADi-generated armcosim_gen.inc (the arm
 * type's acs_derive, acs_rne_sim and acs_gravload, the functions the servo laws call)
 * with hidden visibility, so that the controller FMU exports nothing but the fmi2* /
 * fmi3* functions even when an importer rebuilds the sources without
 * -fvisibility=hidden. Same scheme as fmu_src/arm/arm_casadi_unit.c.
 */
#include <math.h>

#if (defined(__GNUC__) || defined(__clang__)) && !defined(_WIN32)
#define CASADI_SYMBOL_EXPORT __attribute__((visibility("hidden")))
#pragma GCC visibility push(hidden)
#else
#define CASADI_SYMBOL_EXPORT
#endif

/* Not named .c, so that compiling every .c of sources/ defines it once. */
#include "armcosim_gen.inc"

#if (defined(__GNUC__) || defined(__clang__)) && !defined(_WIN32)
#pragma GCC visibility pop
#endif
