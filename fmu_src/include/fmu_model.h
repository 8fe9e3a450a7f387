/*
 * fmu_model.h: the only interface between the generic FMI wrapper and a model.
 *
 * The wrapper (fmu_src/wrapper/) implements every fmi2* / fmi3* function: the
 * state machine, argument checks, logging, FMU state and the co-simulation step
 * loop. A model plugs in by providing
 *
 *   - model_data.h: `typedef struct ModelData {...} ModelData;`, plain data with
 *     no pointers, so that an FMU state is a copy of one fixed-size block;
 *   - the fmu_model_* hooks declared below, in one or more C files;
 *   - the generated model_config.h (identifier, instantiation token, sizes,
 *     value references and the variable table, see FMU_VARIABLES).
 *
 * Per-variable checks that follow from the variable table (causality and
 * variability against the current mode, NaN/inf, declared min/max) are done by
 * the wrapper before fmu_model_set_float64 is called; a hook only adds checks
 * the table cannot express. Hooks report problems with fmu_log/fmu_error and
 * return a status; they never clamp a value.
 */
#ifndef FMU_MODEL_H
#define FMU_MODEL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#if (defined(__GNUC__) || defined(__clang__)) && !defined(_WIN32)
/* Hidden even when an importer rebuilds the sources without -fvisibility=hidden. */
#define FMU_HIDDEN __attribute__((visibility("hidden")))
#define FMU_PRINTF(format_index, first_arg) \
    __attribute__((format(printf, format_index, first_arg)))
#elif defined(__MINGW32__)
/* A DLL exports only what is marked dllexport (the fmi* functions, by the FMI
 * headers); the messages are formatted by MinGW's C99 printf (%zu). */
#define FMU_HIDDEN
#define FMU_PRINTF(format_index, first_arg) \
    __attribute__((format(gnu_printf, format_index, first_arg)))
#else
#define FMU_HIDDEN
#define FMU_PRINTF(format_index, first_arg)
#endif

/* Numerically equal to fmi2Status and fmi3Status (OK .. Fatal). */
typedef enum {
    FMU_OK = 0,
    FMU_WARNING = 1,
    FMU_DISCARD = 2,
    FMU_ERROR = 3,
    FMU_FATAL = 4
} FmuStatus;

/* Log categories; the names are the ones declared in modelDescription.xml. */
typedef enum {
    FMU_LOG_EVENTS = 1u << 0,         /* "logEvents": mode changes, resets */
    FMU_LOG_STATUS_WARNING = 1u << 1, /* "logStatusWarning" */
    FMU_LOG_STATUS_DISCARD = 1u << 2, /* "logStatusDiscard" */
    FMU_LOG_STATUS_ERROR = 1u << 3,   /* "logStatusError" */
    FMU_LOG_STATUS_FATAL = 1u << 4,   /* "logStatusFatal" */
    FMU_LOG_CALLS = 1u << 5           /* only enabled by "logAll": one line per FMI call */
} FmuLogCategory;

typedef enum {
    FMU_CAUSALITY_PARAMETER,
    FMU_CAUSALITY_CALCULATED_PARAMETER,
    FMU_CAUSALITY_INPUT,
    FMU_CAUSALITY_OUTPUT,
    FMU_CAUSALITY_LOCAL,
    FMU_CAUSALITY_INDEPENDENT
} FmuCausality;

typedef enum {
    FMU_VARIABILITY_CONSTANT,
    FMU_VARIABILITY_FIXED,
    FMU_VARIABILITY_TUNABLE,
    FMU_VARIABILITY_DISCRETE,
    FMU_VARIABILITY_CONTINUOUS
} FmuVariability;

typedef enum {
    FMU_INITIAL_NONE, /* inputs and the independent variable */
    FMU_INITIAL_EXACT,
    FMU_INITIAL_APPROX,
    FMU_INITIAL_CALCULATED
} FmuInitial;

typedef uint32_t FmuValueReference;

/* The wrapper's instance; opaque to the model, which only passes it to fmu_log. */
typedef struct FmuInstance FmuInstance;

#include "model_config.h"
#include "model_data.h"

/* ------------------------------------------------------------------------
 * Provided by the wrapper, for the model.
 * ------------------------------------------------------------------------ */

/* Format and send a message to the importer's logger if `category` is enabled;
 * costs one test when it is not. */
FMU_HIDDEN void fmu_log(FmuInstance *instance, FmuStatus status, FmuLogCategory category,
                        const char *format, ...) FMU_PRINTF(4, 5);

/* fmu_log(instance, FMU_ERROR, FMU_LOG_STATUS_ERROR, ...); returns FMU_ERROR. */
FMU_HIDDEN FmuStatus fmu_error(FmuInstance *instance, const char *format, ...) FMU_PRINTF(2, 3);

/* fmu_log(instance, FMU_DISCARD, FMU_LOG_STATUS_DISCARD, ...); returns FMU_DISCARD. */
FMU_HIDDEN FmuStatus fmu_discard(FmuInstance *instance, const char *format, ...) FMU_PRINTF(2, 3);

FMU_HIDDEN bool fmu_log_enabled(const FmuInstance *instance, FmuLogCategory category);

/* Name and unit of a variable from the table ("?" and "" when unknown). */
FMU_HIDDEN const char *fmu_variable_name(FmuValueReference vr);
FMU_HIDDEN const char *fmu_variable_unit(FmuValueReference vr);

/* ------------------------------------------------------------------------
 * Provided by the model.
 * ------------------------------------------------------------------------ */

/* Called after the wrapper zeroed `m` and wrote every declared start value through
 * fmu_model_set_float64 (at instantiation and reset): set what is not a variable. */
FMU_HIDDEN void fmu_model_set_start_values(ModelData *m);

/* Derive constants from parameters. Called when leaving Initialization Mode and,
 * after a tunable parameter changed, before the next evaluation. May reject an
 * inconsistent combination of parameters. */
FMU_HIDDEN FmuStatus fmu_model_parameters_changed(FmuInstance *instance, ModelData *m);

/* Called once in fmi*ExitInitializationMode after fmu_model_parameters_changed. */
FMU_HIDDEN FmuStatus fmu_model_exit_initialization(FmuInstance *instance, ModelData *m);

/* Compute outputs, derivatives and other calculated variables at time `t` from the
 * states, inputs and parameters. Called lazily: only when something changed since
 * the last call and a value is about to be read. */
FMU_HIDDEN FmuStatus fmu_model_calculate_values(FmuInstance *instance, ModelData *m, double t);

/* Store / load the Float64 variable `vr` (a value reference of the table, never the
 * independent variable). The wrapper has checked mode, finiteness and min/max. */
FMU_HIDDEN FmuStatus fmu_model_set_float64(FmuInstance *instance, ModelData *m,
                                           FmuValueReference vr, double value);
FMU_HIDDEN FmuStatus fmu_model_get_float64(FmuInstance *instance, const ModelData *m,
                                           FmuValueReference vr, double *value);

/* Model exchange: continuous states in the order of FMU_STATE_VRS and their
 * derivatives in the order of FMU_DERIVATIVE_VRS (FMU_N_STATES values each). */
FMU_HIDDEN void fmu_model_get_continuous_states(const ModelData *m, double x[]);
FMU_HIDDEN void fmu_model_set_continuous_states(ModelData *m, const double x[]);
FMU_HIDDEN FmuStatus fmu_model_get_derivatives(FmuInstance *instance, ModelData *m, double t,
                                               double dx[]);

/* Co-simulation: the fixed internal step size in s (may depend on a parameter). */
FMU_HIDDEN double fmu_model_internal_step(const ModelData *m);

/* Co-simulation: advance the states by exactly `h` seconds from time `t`. The
 * wrapper calls it with h = fmu_model_internal_step(m) and once with a shorter h to
 * land exactly on the end of a communication step. Return FMU_DISCARD (with `m`
 * unchanged) if the step cannot be taken, e.g. because the result is not finite. */
FMU_HIDDEN FmuStatus fmu_model_do_step(FmuInstance *instance, ModelData *m, double t, double h);

#if FMU_PROVIDES_DIRECTIONAL_DERIVATIVES
/* Model exchange: sensitivity = J * seed, with J the partial derivatives of the
 * `unknowns` (derivatives, outputs) with respect to the `knowns` (states, inputs)
 * at the current point. Calculated values are up to date when this is called. */
FMU_HIDDEN FmuStatus fmu_model_get_directional_derivative(
    FmuInstance *instance, ModelData *m,
    const FmuValueReference unknowns[], size_t n_unknowns,
    const FmuValueReference knowns[], size_t n_knowns,
    const double seed[], double sensitivity[]);
#endif

#endif /* FMU_MODEL_H */
