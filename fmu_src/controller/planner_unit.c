/*
 * planner_unit.c: the gateway's path planner (models/csrc/planner.c, staged as
 * planner.inc), compiled into the controller FMU unchanged and hidden: the FMU exports
 * only fmi* functions, whatever flags an importer rebuilds it with. The gateway's
 * trajectories call the same file through libarmcosim_planner.so.
 */
#include <math.h>
#include <stddef.h>

#if (defined(__GNUC__) || defined(__clang__)) && !defined(_WIN32)
#pragma GCC visibility push(hidden)
#endif

#include "planner.inc"

#if (defined(__GNUC__) || defined(__clang__)) && !defined(_WIN32)
#pragma GCC visibility pop
#endif
