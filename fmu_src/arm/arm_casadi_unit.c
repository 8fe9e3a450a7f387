/*
 * arm_casadi_unit.c: compiles the CasADi-generated arm_casadi.inc (included below) with
 * hidden visibility, so that the FMU binary exports nothing but the fmi2* / fmi3*
 * functions even when an importer rebuilds the sources without -fvisibility=hidden:
 * the generated entry points are declared with CASADI_SYMBOL_EXPORT, its helpers
 * (casadi_sq, casadi_fmax, ...) with no attribute at all.
 *
 * This is the translation unit that holds the arm type's generated kinematics and
 * dynamics; its object depends only on the arm type, never on the robot, and is
 * reused for every robot and both FMI versions. The model glue (model.c) is its
 * only caller.
 */
/* The system headers the generated file includes, first: libm must stay visible. */
#include <math.h>

#if (defined(__GNUC__) || defined(__clang__)) && !defined(_WIN32)
#define CASADI_SYMBOL_EXPORT __attribute__((visibility("hidden")))
#pragma GCC visibility push(hidden)
#else /* a Windows DLL exports only dllexport symbols: nothing to hide */
#define CASADI_SYMBOL_EXPORT
#endif

/* The generated C; not named .c, so that compiling every .c of sources/ defines it once. */
#include "arm_casadi.inc"

#if (defined(__GNUC__) || defined(__clang__)) && !defined(_WIN32)
#pragma GCC visibility pop
#endif
