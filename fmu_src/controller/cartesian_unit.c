/*
 * cartesian_unit.c: the gateway's Cartesian line (models/csrc/cartesian.c, staged as
 * cartesian.inc) and the closed-form IK it calls (models/csrc/ik.c, staged as ik.inc),
 * compiled into the controller FMU unchanged and hidden: the FMU exports only fmi*
 * functions, whatever flags an importer rebuilds it with. The gateway's CartesianLine
 * calls the same files through the arm type's libarmcosim_<T>.so.
 */
#include <math.h>
#include <stddef.h>
#include <string.h>

#if (defined(__GNUC__) || defined(__clang__)) && !defined(_WIN32)
#define CASADI_SYMBOL_EXPORT __attribute__((visibility("hidden")))
#pragma GCC visibility push(hidden)
#endif

#include "ik.inc"
#include "cartesian.inc"

#if (defined(__GNUC__) || defined(__clang__)) && !defined(_WIN32)
#pragma GCC visibility pop
#endif
