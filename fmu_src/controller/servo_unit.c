/*
 * servo_unit.c: the gateway's servo laws (models/csrc/servo.c, staged as servo.inc),
 * compiled into the controller FMU unchanged and hidden: the FMU exports only fmi*
 * functions, whatever flags an importer rebuilds it with.
 */
#include <math.h>
#include <string.h>

#if (defined(__GNUC__) || defined(__clang__)) && !defined(_WIN32)
#define CASADI_SYMBOL_EXPORT __attribute__((visibility("hidden")))
#pragma GCC visibility push(hidden)
#endif

#include "servo.inc"

#if (defined(__GNUC__) || defined(__clang__)) && !defined(_WIN32)
#pragma GCC visibility pop
#endif
