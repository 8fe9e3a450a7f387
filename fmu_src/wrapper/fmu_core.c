/*
 * fmu_core.c: FMI semantics shared by the FMI 2 and FMI 3 entry points.
 *
 * No global mutable state: everything an instance needs lives in FmuInstance, so
 * any number of instances can run in one process.
 */
#if defined(__MINGW32__) && !defined(__USE_MINGW_ANSI_STDIO)
/* MinGW: C99 vsnprintf (%zu, %g as everywhere else), not the old MSVCRT one */
#define __USE_MINGW_ANSI_STDIO 1
#endif
#include "fmu_core.h"

#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ------------------------------------------------------------------------
 * The variable table, expanded from the generated FMU_VARIABLES X-macro.
 * ------------------------------------------------------------------------ */

typedef struct {
    FmuValueReference vr;
    const char *name;
    const char *unit;
    FmuCausality causality;
    FmuVariability variability;
    FmuInitial initial;
    bool has_start;
    double start;
    double min;
    double max;
} FmuVariable;

#define FMU_X_VARIABLE(index, vr, name, unit, causality, variability, initial, has_start, \
                       start, min, max)                                                 \
    {vr, name, unit, causality, variability, initial, has_start, start, min, max},
static const FmuVariable fmu_variables[FMU_N_VARIABLES] = {FMU_VARIABLES(FMU_X_VARIABLE)};
#undef FMU_X_VARIABLE

/* Value reference -> 1 + index into fmu_variables (0: no such variable). */
#define FMU_X_INDEX(index, vr, name, unit, causality, variability, initial, has_start, start, \
                    min, max)                                                              \
    [vr] = (index) + 1,
static const uint32_t fmu_variable_index[FMU_VR_MAX + 1] = {FMU_VARIABLES(FMU_X_INDEX)};
#undef FMU_X_INDEX

static const FmuVariable *fmu_core_lookup(FmuValueReference vr) {
    if (vr > FMU_VR_MAX || fmu_variable_index[vr] == 0) {
        return NULL;
    }
    return &fmu_variables[fmu_variable_index[vr] - 1];
}

const char *fmu_variable_name(FmuValueReference vr) {
    const FmuVariable *v = fmu_core_lookup(vr);
    return v ? v->name : "?";
}

const char *fmu_variable_unit(FmuValueReference vr) {
    const FmuVariable *v = fmu_core_lookup(vr);
    return v ? v->unit : "";
}

/* ------------------------------------------------------------------------
 * Logging
 * ------------------------------------------------------------------------ */

#define FMU_LOG_ALL_BITS                                                              \
    (FMU_LOG_EVENTS | FMU_LOG_STATUS_WARNING | FMU_LOG_STATUS_DISCARD |               \
     FMU_LOG_STATUS_ERROR | FMU_LOG_STATUS_FATAL | FMU_LOG_CALLS)
/* With loggingOn = false, every non-OK status still explains itself unless the
 * importer switches its category off with SetDebugLogging. */
#define FMU_LOG_DEFAULT_BITS                                                   \
    (FMU_LOG_STATUS_WARNING | FMU_LOG_STATUS_DISCARD | FMU_LOG_STATUS_ERROR |  \
     FMU_LOG_STATUS_FATAL)

static const struct {
    const char *name;
    unsigned bits;
} fmu_log_categories[] = {
    {"logEvents", FMU_LOG_EVENTS},
    {"logStatusWarning", FMU_LOG_STATUS_WARNING},
    {"logStatusDiscard", FMU_LOG_STATUS_DISCARD},
    {"logStatusError", FMU_LOG_STATUS_ERROR},
    {"logStatusFatal", FMU_LOG_STATUS_FATAL},
    {"logAll", FMU_LOG_ALL_BITS},
};
#define FMU_N_LOG_CATEGORIES (sizeof fmu_log_categories / sizeof fmu_log_categories[0])

static const char *fmu_core_category_name(FmuLogCategory category) {
    switch (category) {
    case FMU_LOG_EVENTS: return "logEvents";
    case FMU_LOG_STATUS_WARNING: return "logStatusWarning";
    case FMU_LOG_STATUS_DISCARD: return "logStatusDiscard";
    case FMU_LOG_STATUS_ERROR: return "logStatusError";
    case FMU_LOG_STATUS_FATAL: return "logStatusFatal";
    case FMU_LOG_CALLS: return "logAll";
    }
    return "logAll";
}

bool fmu_log_enabled(const FmuInstance *instance, FmuLogCategory category) {
    return instance != NULL && instance->sink != NULL &&
           (instance->log_mask & (unsigned)category) != 0;
}

static void fmu_core_vlog(FmuInstance *instance, FmuStatus status, FmuLogCategory category,
                          const char *format, va_list args) {
    vsnprintf(instance->message, sizeof instance->message, format, args);
    instance->sink(instance, status, fmu_core_category_name(category), instance->message);
}

void fmu_log(FmuInstance *instance, FmuStatus status, FmuLogCategory category,
             const char *format, ...) {
    if (!fmu_log_enabled(instance, category)) {
        return;
    }
    va_list args;
    va_start(args, format);
    fmu_core_vlog(instance, status, category, format, args);
    va_end(args);
}

FmuStatus fmu_error(FmuInstance *instance, const char *format, ...) {
    if (fmu_log_enabled(instance, FMU_LOG_STATUS_ERROR)) {
        va_list args;
        va_start(args, format);
        fmu_core_vlog(instance, FMU_ERROR, FMU_LOG_STATUS_ERROR, format, args);
        va_end(args);
    }
    return FMU_ERROR;
}

FmuStatus fmu_discard(FmuInstance *instance, const char *format, ...) {
    if (fmu_log_enabled(instance, FMU_LOG_STATUS_DISCARD)) {
        va_list args;
        va_start(args, format);
        fmu_core_vlog(instance, FMU_DISCARD, FMU_LOG_STATUS_DISCARD, format, args);
        va_end(args);
    }
    return FMU_DISCARD;
}

FmuStatus fmu_core_set_debug_logging(FmuInstance *instance, const char *fn, bool logging_on,
                                     size_t n_categories, const char *const categories[]) {
    unsigned bits = 0;
    if (n_categories == 0) {
        bits = FMU_LOG_ALL_BITS;
    } else if (categories == NULL) {
        return fmu_error(instance, "%s: categories[] is NULL but nCategories = %zu", fn,
                         n_categories);
    }
    for (size_t i = 0; i < n_categories; i++) {
        if (categories[i] == NULL) {
            return fmu_error(instance, "%s: categories[%zu] is NULL", fn, i);
        }
        size_t k = 0;
        while (k < FMU_N_LOG_CATEGORIES && strcmp(categories[i], fmu_log_categories[k].name)) {
            k++;
        }
        if (k == FMU_N_LOG_CATEGORIES) {
            return fmu_error(instance,
                             "%s: unknown log category \"%s\" (categories[%zu]); expected one "
                             "of logEvents, logStatusWarning, logStatusDiscard, "
                             "logStatusError, logStatusFatal, logAll",
                             fn, categories[i], i);
        }
        bits |= fmu_log_categories[k].bits;
    }
    if (logging_on) {
        instance->log_mask |= bits;
    } else {
        instance->log_mask &= ~bits;
    }
    return FMU_OK;
}

/* ------------------------------------------------------------------------
 * Modes
 * ------------------------------------------------------------------------ */

const char *fmu_core_mode_name(const FmuInstance *instance, unsigned mode) {
    const bool fmi2 = instance->fmi_version == 2;
    switch (mode) {
    case FMU_MODE_INSTANTIATED: return fmi2 ? "instantiated" : "Instantiated";
    case FMU_MODE_INITIALIZATION: return fmi2 ? "initializationMode" : "Initialization Mode";
    case FMU_MODE_EVENT: return fmi2 ? "eventMode" : "Event Mode";
    case FMU_MODE_CONTINUOUS_TIME: return fmi2 ? "continuousTimeMode" : "Continuous-Time Mode";
    case FMU_MODE_STEP: return fmi2 ? "stepComplete" : "Step Mode";
    case FMU_MODE_STEP_FAILED: return fmi2 ? "stepFailed" : "Step Discarded";
    case FMU_MODE_TERMINATED: return fmi2 ? "terminated" : "Terminated";
    case FMU_MODE_FATAL: return fmi2 ? "fatal" : "Fatal";
    case FMU_MODE_ERROR: return "error";
    case FMU_MODE_CONFIGURATION: return "Configuration Mode";
    case FMU_MODE_RECONFIGURATION: return "Reconfiguration Mode";
    case FMU_MODE_CLOCK_ACTIVATION: return "Clock Activation Mode";
    case FMU_MODE_INTERMEDIATE_UPDATE: return "Intermediate Update Mode";
    default: return "?";
    }
}

static const char *fmu_core_interface_name(unsigned interface_type) {
    return interface_type == FMU_MODEL_EXCHANGE ? "Model Exchange" : "Co-Simulation";
}

bool fmu_core_begin(FmuInstance *instance, const char *fn, unsigned allowed_modes,
                    unsigned allowed_interfaces) {
    if (instance == NULL) {
        return false; /* nobody to tell */
    }
    fmu_log(instance, FMU_OK, FMU_LOG_CALLS, "%s", fn);
    if ((instance->interface_type & allowed_interfaces) == 0) {
        fmu_error(instance, "%s: only available in %s; this instance is %s", fn,
                  fmu_core_interface_name(allowed_interfaces),
                  fmu_core_interface_name(instance->interface_type));
        return false;
    }
    if ((instance->sim.mode & allowed_modes) == 0) {
        if (fmu_log_enabled(instance, FMU_LOG_STATUS_ERROR)) {
            /* The modes this FMU can be in; the others never occur. */
            static const unsigned reachable[] = {
                FMU_MODE_INSTANTIATED, FMU_MODE_INITIALIZATION, FMU_MODE_EVENT,
                FMU_MODE_CONTINUOUS_TIME, FMU_MODE_STEP, FMU_MODE_STEP_FAILED,
                FMU_MODE_TERMINATED, FMU_MODE_ERROR};
            char allowed[256] = "";
            size_t used = 0;
            for (size_t i = 0; i < sizeof reachable / sizeof reachable[0]; i++) {
                if ((allowed_modes & reachable[i]) && used < sizeof allowed) {
                    used += (size_t)snprintf(allowed + used, sizeof allowed - used, "%s%s",
                                             used ? ", " : "",
                                             fmu_core_mode_name(instance, reachable[i]));
                }
            }
            fmu_error(instance, "%s: illegal call in %s (allowed in: %s)", fn,
                      fmu_core_mode_name(instance, instance->sim.mode),
                      used ? allowed : "no mode this FMU can be in");
        }
        return false;
    }
    return true;
}

FmuStatus fmu_core_end(FmuInstance *instance, const char *fn, FmuStatus status) {
    if (instance != NULL && status >= FMU_ERROR && instance->sim.mode != FMU_MODE_FATAL) {
        const unsigned target = status == FMU_FATAL          ? FMU_MODE_FATAL
                                : instance->fmi_version == 2 ? FMU_MODE_ERROR
                                                             : FMU_MODE_TERMINATED;
        if (instance->sim.mode != target) {
            fmu_log(instance, FMU_OK, FMU_LOG_EVENTS, "%s: %s -> %s after %s", fn,
                    fmu_core_mode_name(instance, instance->sim.mode),
                    fmu_core_mode_name(instance, target),
                    status == FMU_FATAL ? "a fatal error" : "an error");
            instance->sim.mode = target;
        }
    }
    return status;
}

FmuStatus fmu_core_set_mode(FmuInstance *instance, const char *fn, unsigned mode) {
    fmu_log(instance, FMU_OK, FMU_LOG_EVENTS, "%s: %s -> %s", fn,
            fmu_core_mode_name(instance, instance->sim.mode), fmu_core_mode_name(instance, mode));
    instance->sim.mode = mode;
    return FMU_OK;
}

/* ------------------------------------------------------------------------
 * Instantiation, start values, reset
 * ------------------------------------------------------------------------ */

/* Zero the simulation state and apply every declared start value. */
static FmuStatus fmu_core_apply_start_values(FmuInstance *instance) {
    FmuSimulationState *sim = &instance->sim;
    FmuStatus status = FMU_OK;
    memset(sim, 0, sizeof *sim);
    for (size_t i = 0; i < FMU_N_VARIABLES; i++) {
        const FmuVariable *v = &fmu_variables[i];
        if (v->has_start && v->causality != FMU_CAUSALITY_INDEPENDENT) {
            const FmuStatus s = fmu_model_set_float64(instance, &sim->data, v->vr, v->start);
            if (s > status) {
                status = s;
            }
        }
    }
    fmu_model_set_start_values(&sim->data);
    sim->mode = FMU_MODE_INSTANTIATED;
    sim->parameters_changed = true;
    sim->values_changed = true;
    return status;
}

static void fmu_core_copy_reason(char *reason, size_t capacity, const char *format, ...)
    FMU_PRINTF(3, 4);
static void fmu_core_copy_reason(char *reason, size_t capacity, const char *format, ...) {
    if (reason == NULL || capacity == 0) {
        return;
    }
    va_list args;
    va_start(args, format);
    vsnprintf(reason, capacity, format, args);
    va_end(args);
}

FmuInstance *fmu_core_instantiate(const FmuInstantiateArgs *args, char *reason,
                                  size_t reason_capacity) {
    static const unsigned provided = (FMU_HAS_MODEL_EXCHANGE ? FMU_MODEL_EXCHANGE : 0) |
                                     (FMU_HAS_CO_SIMULATION ? FMU_CO_SIMULATION : 0);
    if (args->instance_name == NULL || args->instance_name[0] == '\0') {
        fmu_core_copy_reason(reason, reason_capacity, "instanceName must be a non-empty string");
        return NULL;
    }
    if (args->instantiation_token == NULL) {
        fmu_core_copy_reason(reason, reason_capacity,
                             "the instantiation token is NULL, expected %s",
                             FMU_INSTANTIATION_TOKEN);
        return NULL;
    }
    if (strcmp(args->instantiation_token, FMU_INSTANTIATION_TOKEN) != 0) {
        fmu_core_copy_reason(reason, reason_capacity,
                             "the instantiation token is %s, expected %s: the binary and "
                             "modelDescription.xml do not belong together",
                             args->instantiation_token, FMU_INSTANTIATION_TOKEN);
        return NULL;
    }
    if ((provided & (unsigned)args->interface_type) == 0) {
        fmu_core_copy_reason(reason, reason_capacity, "this FMU does not provide %s",
                             fmu_core_interface_name(args->interface_type));
        return NULL;
    }
    if ((args->allocate == NULL) != (args->release == NULL)) {
        fmu_core_copy_reason(reason, reason_capacity,
                             "allocateMemory and freeMemory must both be given or both be NULL");
        return NULL;
    }
    const FmuAllocate allocate = args->allocate ? args->allocate : calloc;
    const FmuRelease release = args->release ? args->release : free;

    FmuInstance *instance = allocate(1, sizeof *instance);
    const size_t name_size = strlen(args->instance_name) + 1;
    char *name = allocate(name_size, 1);
    if (instance == NULL || name == NULL) {
        if (instance) {
            release(instance);
        }
        if (name) {
            release(name);
        }
        fmu_core_copy_reason(reason, reason_capacity, "out of memory (%zu bytes)",
                             sizeof *instance + name_size);
        return NULL;
    }
    memcpy(name, args->instance_name, name_size);
    memset(instance, 0, sizeof *instance);
    instance->fmi_version = args->fmi_version;
    instance->interface_type = args->interface_type;
    instance->instance_name = name;
    instance->environment = args->environment;
    instance->sink = args->sink;
    instance->logger = args->logger;
    instance->allocate = allocate;
    instance->release = release;
    instance->log_mask = args->logging_on ? FMU_LOG_ALL_BITS : FMU_LOG_DEFAULT_BITS;
    if (fmu_core_apply_start_values(instance) > FMU_WARNING) {
        fmu_core_copy_reason(reason, reason_capacity,
                             "the model rejected its own start values (see the messages above)");
        fmu_core_free_instance(instance);
        return NULL;
    }
    fmu_log(instance, FMU_OK, FMU_LOG_EVENTS, "instantiated %s for %s", instance->instance_name,
            fmu_core_interface_name(instance->interface_type));
    return instance;
}

void fmu_core_free_instance(FmuInstance *instance) {
    if (instance == NULL) {
        return;
    }
    const FmuRelease release = instance->release;
    release(instance->instance_name);
    release(instance);
}

FmuStatus fmu_core_reset(FmuInstance *instance, const char *fn) {
    fmu_log(instance, FMU_OK, FMU_LOG_EVENTS, "%s: %s -> %s, start values restored", fn,
            fmu_core_mode_name(instance, instance->sim.mode),
            fmu_core_mode_name(instance, FMU_MODE_INSTANTIATED));
    if (fmu_core_apply_start_values(instance) > FMU_WARNING) {
        return fmu_error(instance, "%s: the model rejected its own start values", fn);
    }
    return FMU_OK;
}

/* ------------------------------------------------------------------------
 * Argument checks
 * ------------------------------------------------------------------------ */

FmuStatus fmu_core_check_pointer(FmuInstance *instance, const char *fn, const char *argument,
                                 const void *pointer) {
    if (pointer == NULL) {
        return fmu_error(instance, "%s: argument %s is NULL", fn, argument);
    }
    return FMU_OK;
}

FmuStatus fmu_core_check_array(FmuInstance *instance, const char *fn, const char *argument,
                               const void *pointer, size_t n) {
    if (n > 0 && pointer == NULL) {
        return fmu_error(instance, "%s: argument %s is NULL but holds %zu values", fn, argument,
                         n);
    }
    return FMU_OK;
}

FmuStatus fmu_core_check_size(FmuInstance *instance, const char *fn, const char *argument,
                              size_t expected, size_t actual) {
    if (expected != actual) {
        return fmu_error(instance, "%s: %s = %zu, expected %zu", fn, argument, actual, expected);
    }
    return FMU_OK;
}

static bool fmu_core_is_calculated(const FmuVariable *v) {
    return v->causality == FMU_CAUSALITY_CALCULATED_PARAMETER ||
           v->initial == FMU_INITIAL_CALCULATED;
}

/* NULL if `v` may be set in the current mode, else why not. */
static const char *fmu_core_not_settable(const FmuInstance *instance, const FmuVariable *v) {
    const bool input = v->causality == FMU_CAUSALITY_INPUT;
    const bool tunable = v->causality == FMU_CAUSALITY_PARAMETER &&
                         v->variability == FMU_VARIABILITY_TUNABLE;
    if (v->causality == FMU_CAUSALITY_INDEPENDENT) {
        return "it is the independent variable, set through the time arguments of the FMI "
               "functions";
    }
    if (v->variability == FMU_VARIABILITY_CONSTANT) {
        return "it is a constant";
    }
    if (fmu_core_is_calculated(v)) {
        return "it is calculated by the FMU";
    }
    switch (instance->sim.mode) {
    case FMU_MODE_INSTANTIATED:
        return NULL; /* FMI 2 inputs too: see fmu_core_set_float64 */
    case FMU_MODE_INITIALIZATION:
        if (v->initial == FMU_INITIAL_APPROX && !input) {
            return "it has initial=\"approx\" and can only be set before entering "
                   "Initialization Mode";
        }
        return NULL;
    case FMU_MODE_EVENT:
    case FMU_MODE_STEP:
        if (input || tunable) {
            return NULL;
        }
        break;
    case FMU_MODE_CONTINUOUS_TIME:
        if (input && v->variability == FMU_VARIABILITY_CONTINUOUS) {
            return NULL;
        }
        if (input || tunable) {
            return "discrete inputs and tunable parameters can only be set in Event Mode";
        }
        break;
    default:
        return "no variable can be set in this mode";
    }
    if (v->causality == FMU_CAUSALITY_PARAMETER) {
        return "it is a fixed parameter, which can only be set before leaving "
               "Initialization Mode";
    }
    return "its start value can only be set before leaving Initialization Mode";
}

/* ------------------------------------------------------------------------
 * Lazy evaluation
 * ------------------------------------------------------------------------ */

static FmuStatus fmu_core_update_parameters(FmuInstance *instance) {
    FmuSimulationState *sim = &instance->sim;
    if (!sim->parameters_changed) {
        return FMU_OK;
    }
    const FmuStatus status = fmu_model_parameters_changed(instance, &sim->data);
    if (status <= FMU_WARNING) {
        sim->parameters_changed = false;
        sim->values_changed = true;
    }
    return status;
}

static FmuStatus fmu_core_update_values(FmuInstance *instance) {
    FmuSimulationState *sim = &instance->sim;
    FmuStatus status = fmu_core_update_parameters(instance);
    if (status > FMU_WARNING || !sim->values_changed) {
        return status;
    }
    const FmuStatus s = fmu_model_calculate_values(instance, &sim->data, sim->time);
    if (s <= FMU_WARNING) {
        sim->values_changed = false;
    }
    return s > status ? s : status;
}

/* ------------------------------------------------------------------------
 * Initialization
 * ------------------------------------------------------------------------ */

FmuStatus fmu_core_setup_experiment(FmuInstance *instance, const char *fn, double start_time,
                                    bool stop_time_defined, double stop_time) {
    if (!isfinite(start_time)) {
        return fmu_error(instance, "%s: startTime = %.16g, expected a finite number", fn,
                         start_time);
    }
    if (stop_time_defined && !(isfinite(stop_time) && stop_time >= start_time)) {
        return fmu_error(instance, "%s: stopTime = %.16g, expected a finite number >= startTime "
                         "= %.16g", fn, stop_time, start_time);
    }
    instance->sim.start_time = start_time;
    instance->sim.time = start_time;
    instance->sim.stop_time_defined = stop_time_defined;
    instance->sim.stop_time = stop_time_defined ? stop_time : 0.0;
    return FMU_OK;
}

FmuStatus fmu_core_enter_initialization_mode(FmuInstance *instance, const char *fn) {
    instance->sim.time = instance->sim.start_time;
    instance->sim.values_changed = true;
    return fmu_core_set_mode(instance, fn, FMU_MODE_INITIALIZATION);
}

FmuStatus fmu_core_exit_initialization_mode(FmuInstance *instance, const char *fn) {
    FmuSimulationState *sim = &instance->sim;
    sim->parameters_changed = true; /* derive constants at least once */
    FmuStatus status = fmu_core_update_parameters(instance);
    if (status > FMU_WARNING) {
        return status;
    }
    FmuStatus s = fmu_model_exit_initialization(instance, &sim->data);
    if (s > status) {
        status = s;
    }
    if (status > FMU_WARNING) {
        return status;
    }
    sim->values_changed = true;
    s = fmu_core_update_values(instance);
    if (s > status) {
        status = s;
    }
    if (status > FMU_WARNING) {
        return status;
    }
    sim->last_successful_time = sim->time;
    fmu_core_set_mode(instance, fn,
                      instance->interface_type == FMU_CO_SIMULATION ? FMU_MODE_STEP
                                                                    : FMU_MODE_EVENT);
    return status;
}

/* ------------------------------------------------------------------------
 * Get and set
 * ------------------------------------------------------------------------ */

FmuStatus fmu_core_get_float64(FmuInstance *instance, const char *fn,
                               const FmuValueReference vr[], size_t nvr, double values[]) {
    if (nvr == 0) {
        return FMU_OK;
    }
    if (vr == NULL || values == NULL) {
        return fmu_error(instance, "%s: %s is NULL but nValueReferences = %zu", fn,
                         vr == NULL ? "valueReferences[]" : "values[]", nvr);
    }
    /* FMI 3 Instantiated: the values set so far and the start values, as they are. The
     * model is not evaluated (its parameters may still be half set); calculated values
     * exist from Initialization Mode on. */
    const bool instantiated = instance->sim.mode == FMU_MODE_INSTANTIATED;
    FmuStatus status = instantiated ? FMU_OK : fmu_core_update_values(instance);
    if (status > FMU_WARNING) {
        return status;
    }
    const ModelData *data = &instance->sim.data;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] > FMU_VR_MAX || fmu_variable_index[vr[i]] == 0) {
            return fmu_error(instance, "%s: unknown value reference %u (valueReferences[%zu])",
                             fn, (unsigned)vr[i], i);
        }
        if (vr[i] == FMU_VR_TIME) {
            values[i] = instance->sim.time;
            continue;
        }
        if (instantiated) {
            const FmuVariable *v = fmu_core_lookup(vr[i]);
            if (v != NULL && fmu_core_is_calculated(v)) {
                return fmu_error(instance, "%s: %s (value reference %u) has no value in %s: "
                                 "it is calculated by the FMU, from Initialization Mode on",
                                 fn, v->name, (unsigned)v->vr,
                                 fmu_core_mode_name(instance, instance->sim.mode));
            }
        }
        const FmuStatus s = fmu_model_get_float64(instance, data, vr[i], &values[i]);
        if (s > status) {
            status = s;
            if (status > FMU_WARNING) {
                return status;
            }
        }
    }
    return status;
}

FmuStatus fmu_core_set_float64(FmuInstance *instance, const char *fn,
                               const FmuValueReference vr[], size_t nvr,
                               const double values[]) {
    if (nvr == 0) {
        return FMU_OK;
    }
    if (vr == NULL || values == NULL) {
        return fmu_error(instance, "%s: %s is NULL but nValueReferences = %zu", fn,
                         vr == NULL ? "valueReferences[]" : "values[]", nvr);
    }
    FmuSimulationState *sim = &instance->sim;
    FmuStatus status = FMU_OK;
    for (size_t i = 0; i < nvr; i++) {
        const FmuVariable *v = fmu_core_lookup(vr[i]);
        const double value = values[i];
        if (v == NULL) {
            return fmu_error(instance, "%s: unknown value reference %u (valueReferences[%zu])",
                             fn, (unsigned)vr[i], i);
        }
        const char *why_not = fmu_core_not_settable(instance, v);
        if (why_not != NULL) {
            return fmu_error(instance, "%s: cannot set %s (value reference %u) in %s: %s", fn,
                             v->name, (unsigned)v->vr,
                             fmu_core_mode_name(instance, sim->mode), why_not);
        }
        if (!isfinite(value)) {
            return fmu_error(instance, "%s: %s = %.16g is not a finite number (value reference "
                             "%u)", fn, v->name, value, (unsigned)v->vr);
        }
        if (value < v->min || value > v->max) {
            /* "1" (dimensionless) and no unit print as nothing, not "2 1" */
            const bool shown = v->unit[0] != '\0' && strcmp(v->unit, "1") != 0;
            return fmu_error(instance,
                             "%s: %s = %.16g%s%s is outside [%.16g, %.16g]%s%s (value "
                             "reference %u); the value is not clamped",
                             fn, v->name, value, shown ? " " : "", shown ? v->unit : "", v->min,
                             v->max, shown ? " " : "", shown ? v->unit : "", (unsigned)v->vr);
        }
        const FmuStatus s = fmu_model_set_float64(instance, &sim->data, v->vr, value);
        if (s > status) {
            status = s;
            if (status > FMU_WARNING) {
                return status;
            }
        }
        if (instance->fmi_version == 2 && sim->mode == FMU_MODE_INSTANTIATED &&
            v->causality == FMU_CAUSALITY_INPUT) {
            /* FMI 2.0.5 section 2.2.7 allows no input to be set before
             * fmi2EnterInitializationMode, but FMPy (start values) and the FMU Compliance
             * Checker (input files) do it: take it, and say so with logging on (not as a
             * warning: FMPy calls a stale logger after a simulate_fmu with its own one) */
            fmu_log(instance, FMU_OK, FMU_LOG_EVENTS,
                    "%s: non-conforming call: FMI 2 allows no input to be set before "
                    "fmi2EnterInitializationMode (FMI 2.0.5 section 2.2.7); %s = %.16g is "
                    "taken as its start value", fn, v->name, value);
        }
        if (v->causality == FMU_CAUSALITY_PARAMETER) {
            sim->parameters_changed = true;
        }
    }
    sim->values_changed = true;
    return status;
}

FmuStatus fmu_core_reject_type(FmuInstance *instance, const char *fn, const char *type_name,
                               const FmuValueReference vr[], size_t nvr) {
    if (nvr == 0) {
        return FMU_OK;
    }
    if (vr == NULL) {
        return fmu_error(instance, "%s: valueReferences[] is NULL but nValueReferences = %zu",
                         fn, nvr);
    }
    const FmuVariable *v = fmu_core_lookup(vr[0]);
    if (v == NULL) {
        return fmu_error(instance, "%s: unknown value reference %u (valueReferences[0]); this "
                         "FMU has no %s variables", fn, (unsigned)vr[0], type_name);
    }
    return fmu_error(instance, "%s: value reference %u (%s) is a Float64 variable, not %s; this "
                     "FMU has no %s variables", fn, (unsigned)vr[0], v->name, type_name,
                     type_name);
}

FmuStatus fmu_core_not_supported(FmuInstance *instance, const char *fn, const char *reason) {
    return fmu_error(instance, "%s: not supported: %s", fn, reason);
}

/* ------------------------------------------------------------------------
 * Model exchange
 * ------------------------------------------------------------------------ */

FmuStatus fmu_core_set_time(FmuInstance *instance, const char *fn, double time) {
    if (!isfinite(time)) {
        return fmu_error(instance, "%s: time = %.16g, expected a finite number", fn, time);
    }
    instance->sim.time = time;
    instance->sim.values_changed = true;
    return FMU_OK;
}

FmuStatus fmu_core_get_continuous_states(FmuInstance *instance, const char *fn, double x[],
                                         size_t n) {
    FmuStatus status = fmu_core_check_size(instance, fn, "nContinuousStates", FMU_N_STATES, n);
    if (status == FMU_OK) {
        status = fmu_core_check_array(instance, fn, "continuousStates[]", x, n);
    }
    if (status == FMU_OK && n > 0) {
        fmu_model_get_continuous_states(&instance->sim.data, x);
    }
    return status;
}

FmuStatus fmu_core_set_continuous_states(FmuInstance *instance, const char *fn, const double x[],
                                         size_t n) {
    FmuStatus status = fmu_core_check_size(instance, fn, "nContinuousStates", FMU_N_STATES, n);
    if (status == FMU_OK) {
        status = fmu_core_check_array(instance, fn, "continuousStates[]", x, n);
    }
    if (status != FMU_OK) {
        return status;
    }
    for (size_t i = 0; i < n; i++) {
        if (!isfinite(x[i])) {
            return fmu_error(instance, "%s: continuousStates[%zu] = %.16g is not a finite number",
                             fn, i, x[i]);
        }
    }
    if (n > 0) {
        fmu_model_set_continuous_states(&instance->sim.data, x);
    }
    instance->sim.values_changed = true;
    return FMU_OK;
}

FmuStatus fmu_core_get_derivatives(FmuInstance *instance, const char *fn, double dx[], size_t n) {
    FmuStatus status = fmu_core_check_size(instance, fn, "nContinuousStates", FMU_N_STATES, n);
    if (status == FMU_OK) {
        status = fmu_core_check_array(instance, fn, "derivatives[]", dx, n);
    }
    if (status != FMU_OK || n == 0) {
        return status;
    }
    status = fmu_core_update_parameters(instance);
    if (status > FMU_WARNING) {
        return status;
    }
    const FmuStatus s = fmu_model_get_derivatives(instance, &instance->sim.data,
                                                  instance->sim.time, dx);
    if (s > status) {
        status = s;
    }
    if (status > FMU_WARNING) {
        return status;
    }
    for (size_t i = 0; i < n; i++) {
        if (!isfinite(dx[i])) {
            return fmu_discard(instance, "%s: derivatives[%zu] = %.16g at time %.16g is not a "
                               "finite number", fn, i, dx[i], instance->sim.time);
        }
    }
    return status;
}

FmuStatus fmu_core_get_nominals(FmuInstance *instance, const char *fn, double nominals[],
                                size_t n) {
    FmuStatus status = fmu_core_check_size(instance, fn, "nContinuousStates", FMU_N_STATES, n);
    if (status == FMU_OK) {
        status = fmu_core_check_array(instance, fn, "nominals[]", nominals, n);
    }
    for (size_t i = 0; status == FMU_OK && i < n; i++) {
        nominals[i] = 1.0;
    }
    return status;
}

FmuStatus fmu_core_get_event_indicators(FmuInstance *instance, const char *fn, double z[],
                                        size_t n) {
    (void)z; /* the FMU has no event indicators */
    return fmu_core_check_size(instance, fn, "nEventIndicators", FMU_N_EVENT_INDICATORS, n);
}

FmuStatus fmu_core_get_directional_derivative(FmuInstance *instance, const char *fn,
                                              const FmuValueReference unknowns[],
                                              size_t n_unknowns,
                                              const FmuValueReference knowns[], size_t n_knowns,
                                              const double seed[], double sensitivity[]) {
#if FMU_PROVIDES_DIRECTIONAL_DERIVATIVES
    FmuStatus status = fmu_core_check_array(instance, fn, "unknowns[]", unknowns, n_unknowns);
    if (status == FMU_OK) {
        status = fmu_core_check_array(instance, fn, "knowns[]", knowns, n_knowns);
    }
    if (status == FMU_OK) {
        status = fmu_core_check_array(instance, fn, "seed[]", seed, n_knowns);
    }
    if (status == FMU_OK) {
        status = fmu_core_check_array(instance, fn, "sensitivity[]", sensitivity, n_unknowns);
    }
    if (status != FMU_OK) {
        return status;
    }
    for (size_t i = 0; i < n_unknowns; i++) {
        if (fmu_core_lookup(unknowns[i]) == NULL) {
            return fmu_error(instance, "%s: unknown value reference %u (unknowns[%zu])", fn,
                             (unsigned)unknowns[i], i);
        }
    }
    for (size_t i = 0; i < n_knowns; i++) {
        if (fmu_core_lookup(knowns[i]) == NULL) {
            return fmu_error(instance, "%s: unknown value reference %u (knowns[%zu])", fn,
                             (unsigned)knowns[i], i);
        }
        if (!isfinite(seed[i])) {
            return fmu_error(instance, "%s: seed[%zu] = %.16g is not a finite number", fn, i,
                             seed[i]);
        }
    }
    if (n_unknowns == 0) {
        return FMU_OK;
    }
    status = fmu_core_update_values(instance);
    if (status > FMU_WARNING) {
        return status;
    }
    const FmuStatus s = fmu_model_get_directional_derivative(
        instance, &instance->sim.data, unknowns, n_unknowns, knowns, n_knowns, seed,
        sensitivity);
    return s > status ? s : status;
#else
    (void)unknowns;
    (void)n_unknowns;
    (void)knowns;
    (void)n_knowns;
    (void)seed;
    (void)sensitivity;
    return fmu_core_not_supported(instance, fn,
                                  "the FMU does not provide directional derivatives");
#endif
}

/* ------------------------------------------------------------------------
 * Co-simulation
 * ------------------------------------------------------------------------ */

/* A communication step is n internal steps plus a remainder; a remainder below this
 * fraction of the internal step is rounding, not a step. */
#define FMU_STEP_REMAINDER_EPS 1e-9
/* Communication points differ by rounding when the importer computes them as
 * t0 + k*H or t += H; a larger difference is a missed or repeated step. */
#define FMU_TIME_RELATIVE_TOLERANCE (1024 * DBL_EPSILON)
/* Guard against steps that would take hours: a larger ratio is a unit mistake. */
#define FMU_MAX_INTERNAL_STEPS_PER_CALL 1e9

static FmuStatus fmu_core_internal_step(FmuInstance *instance, const char *fn, double t,
                                        double h) {
    FmuSimulationState *sim = &instance->sim;
    const FmuStatus status = fmu_model_do_step(instance, &sim->data, t, h);
    if (status > FMU_WARNING) {
        /* The model left its data as it was at t. */
        sim->time = t;
        sim->last_successful_time = t;
        sim->values_changed = true;
        if (status == FMU_DISCARD) {
            sim->step_terminated = true;
            fmu_log(instance, FMU_DISCARD, FMU_LOG_STATUS_DISCARD,
                    "%s: step from t = %.16g with h = %.16g discarded; the state is the one at "
                    "t = %.16g", fn, t, h, t);
            fmu_core_set_mode(instance, fn, FMU_MODE_STEP_FAILED);
        }
        return status;
    }
    sim->n_steps++;
    return status;
}

FmuStatus fmu_core_do_step(FmuInstance *instance, const char *fn, double communication_point,
                           double h) {
    FmuSimulationState *sim = &instance->sim;
    if (!(isfinite(h) && h > 0.0)) {
        return fmu_error(instance, "%s: communicationStepSize = %.16g, expected a finite number "
                         "> 0", fn, h);
    }
    const double tolerance = FMU_TIME_RELATIVE_TOLERANCE * fmax(1.0, fabs(sim->time));
    if (!(fabs(communication_point - sim->time) <= tolerance)) {
        return fmu_error(instance, "%s: currentCommunicationPoint = %.16g, expected %.16g (the "
                         "end of the previous step)", fn, communication_point, sim->time);
    }
    const double t_end = communication_point + h;
    if (sim->stop_time_defined && t_end > sim->stop_time + tolerance) {
        return fmu_error(instance, "%s: the step would end at %.16g, after stopTime = %.16g", fn,
                         t_end, sim->stop_time);
    }
    FmuStatus status = fmu_core_update_parameters(instance);
    if (status > FMU_WARNING) {
        return status;
    }
    const double h_internal = fmu_model_internal_step(&sim->data);
    if (!(isfinite(h_internal) && h_internal > 0.0)) {
        return fmu_error(instance, "%s: the internal step size is %.16g s, expected a finite "
                         "number > 0", fn, h_internal);
    }
    const double ratio = h / h_internal;
    if (ratio > FMU_MAX_INTERNAL_STEPS_PER_CALL) {
        return fmu_error(instance, "%s: communicationStepSize = %.16g s needs %.16g internal "
                         "steps of %.16g s, more than %.0f", fn, h, ratio, h_internal,
                         FMU_MAX_INTERNAL_STEPS_PER_CALL);
    }
    const uint64_t n_full = (uint64_t)floor(ratio + FMU_STEP_REMAINDER_EPS);
    const double t_grid = communication_point + (double)n_full * h_internal;
    const double remainder = t_end - t_grid;
    const bool short_step = remainder > FMU_STEP_REMAINDER_EPS * h_internal;
    if (short_step) {
        fmu_log(instance, FMU_OK, FMU_LOG_CALLS,
                "%s: t = %.16g, h = %.16g: %llu internal steps of %.16g s and one of %.16g s",
                fn, communication_point, h, (unsigned long long)n_full, h_internal, remainder);
    } else {
        fmu_log(instance, FMU_OK, FMU_LOG_CALLS,
                "%s: t = %.16g, h = %.16g: %llu internal steps of %.16g s", fn,
                communication_point, h, (unsigned long long)n_full, h_internal);
    }
    /* Internal times are t0 + k*h_internal, never accumulated. */
    for (uint64_t k = 0; k < n_full; k++) {
        const double t = communication_point + (double)k * h_internal;
        const FmuStatus s = fmu_core_internal_step(instance, fn, t, h_internal);
        if (s > status) {
            status = s;
        }
        if (status > FMU_WARNING) {
            return status;
        }
    }
    if (short_step) {
        const FmuStatus s = fmu_core_internal_step(instance, fn, t_grid, remainder);
        if (s > status) {
            status = s;
        }
        if (status > FMU_WARNING) {
            return status;
        }
    }
    sim->time = t_end;
    sim->last_successful_time = t_end;
    sim->values_changed = true;
    return status;
}

/* ------------------------------------------------------------------------
 * FMU state
 * ------------------------------------------------------------------------ */

#define FMU_SNAPSHOT_MAGIC "ACSFMUST"
#define FMU_SNAPSHOT_VERSION 1u

/* The opaque FMU state and, byte for byte, its serialized form. */
typedef struct {
    char magic[sizeof FMU_SNAPSHOT_MAGIC];
    uint32_t version;
    uint32_t size;
    uint32_t fmi_version;
    uint32_t interface_type;
    char token[sizeof FMU_INSTANTIATION_TOKEN];
    FmuSimulationState sim;
} FmuSnapshot;

/* NULL if `snapshot` was made by this FMU for an instance like `instance`. */
static const char *fmu_core_snapshot_problem(const FmuInstance *instance,
                                             const FmuSnapshot *snapshot) {
    if (memcmp(snapshot->magic, FMU_SNAPSHOT_MAGIC, sizeof snapshot->magic) != 0) {
        return "it is not an FMU state of this FMU (wrong magic number)";
    }
    if (snapshot->version != FMU_SNAPSHOT_VERSION) {
        return "it has another format version";
    }
    if (snapshot->size != sizeof *snapshot) {
        return "its recorded size does not match this FMU's state size";
    }
    if (memcmp(snapshot->token, FMU_INSTANTIATION_TOKEN, sizeof snapshot->token) != 0) {
        return "it belongs to another model (instantiation token differs)";
    }
    if (snapshot->fmi_version != (uint32_t)instance->fmi_version ||
        snapshot->interface_type != (uint32_t)instance->interface_type) {
        return "it was taken from an instance of another interface type";
    }
    return NULL;
}

static void fmu_core_fill_snapshot(const FmuInstance *instance, FmuSnapshot *snapshot) {
    memset(snapshot, 0, sizeof *snapshot);
    memcpy(snapshot->magic, FMU_SNAPSHOT_MAGIC, sizeof snapshot->magic);
    snapshot->version = FMU_SNAPSHOT_VERSION;
    snapshot->size = (uint32_t)sizeof *snapshot;
    snapshot->fmi_version = (uint32_t)instance->fmi_version;
    snapshot->interface_type = (uint32_t)instance->interface_type;
    memcpy(snapshot->token, FMU_INSTANTIATION_TOKEN, sizeof snapshot->token);
    memcpy(&snapshot->sim, &instance->sim, sizeof snapshot->sim);
}

FmuStatus fmu_core_get_fmu_state(FmuInstance *instance, const char *fn, void **state) {
    if (state == NULL) {
        return fmu_error(instance, "%s: argument FMUState is NULL", fn);
    }
    FmuSnapshot *snapshot = *state;
    if (snapshot != NULL) {
        const char *problem = fmu_core_snapshot_problem(instance, snapshot);
        if (problem != NULL) {
            return fmu_error(instance, "%s: cannot overwrite the given FMU state: %s", fn,
                             problem);
        }
    } else {
        snapshot = instance->allocate(1, sizeof *snapshot);
        if (snapshot == NULL) {
            return fmu_error(instance, "%s: out of memory (%zu bytes)", fn, sizeof *snapshot);
        }
    }
    fmu_core_fill_snapshot(instance, snapshot);
    *state = snapshot;
    return FMU_OK;
}

FmuStatus fmu_core_set_fmu_state(FmuInstance *instance, const char *fn, const void *state) {
    if (state == NULL) {
        return fmu_error(instance, "%s: argument FMUState is NULL", fn);
    }
    const FmuSnapshot *snapshot = state;
    const char *problem = fmu_core_snapshot_problem(instance, snapshot);
    if (problem != NULL) {
        return fmu_error(instance, "%s: cannot restore the FMU state: %s", fn, problem);
    }
    fmu_log(instance, FMU_OK, FMU_LOG_EVENTS, "%s: %s -> %s at t = %.16g", fn,
            fmu_core_mode_name(instance, instance->sim.mode),
            fmu_core_mode_name(instance, snapshot->sim.mode), snapshot->sim.time);
    memcpy(&instance->sim, &snapshot->sim, sizeof instance->sim);
    return FMU_OK;
}

/* True if the 8 bytes at `state` are a snapshot's magic number: the caller passed the
 * FMU state itself where the standard asks for the address of the variable holding it
 * (fmusim 0.0.39's FMISaveFMUStateToFile does). No conforming call looks like this: the
 * bytes "ACSFMUST" read as a 64-bit pointer are not a canonical address on x86-64 or
 * AArch64. On 32-bit targets the variable is 4 bytes and is never read past. */
static bool fmu_core_is_state_itself(void *const *state) {
#if UINTPTR_MAX > 0xFFFFFFFFu
    return memcmp(state, FMU_SNAPSHOT_MAGIC, sizeof(void *)) == 0;
#else
    (void)state;
    return false;
#endif
}

FmuStatus fmu_core_free_fmu_state(FmuInstance *instance, const char *fn, void **state) {
    if (state == NULL) {
        return fmu_error(instance, "%s: argument FMUState is NULL", fn);
    }
    if (fmu_core_is_state_itself(state)) {
        FmuSnapshot *snapshot = (FmuSnapshot *)(void *)state;
        const char *problem = fmu_core_snapshot_problem(instance, snapshot);
        if (problem != NULL) {
            return fmu_error(instance, "%s: cannot free the FMU state: %s", fn, problem);
        }
        /* A crash is no answer to a mistake that can be recognised: free it and say so,
         * as a warning (shown unless the importer switched warnings off), then go on. */
        fmu_log(instance, FMU_WARNING, FMU_LOG_STATUS_WARNING,
                "%s: non-conforming call: the argument is the FMU state itself, not the "
                "address of a variable holding it; the state was freed", fn);
        instance->release(snapshot);
        return FMU_OK;
    }
    if (*state == NULL) {
        return FMU_OK;
    }
    const char *problem = fmu_core_snapshot_problem(instance, *state);
    if (problem != NULL) {
        return fmu_error(instance, "%s: cannot free the FMU state: %s", fn, problem);
    }
    instance->release(*state);
    *state = NULL;
    return FMU_OK;
}

FmuStatus fmu_core_serialized_size(FmuInstance *instance, const char *fn, const void *state,
                                   size_t *size) {
    if (state == NULL || size == NULL) {
        return fmu_error(instance, "%s: argument %s is NULL", fn,
                         state == NULL ? "FMUState" : "size");
    }
    const char *problem = fmu_core_snapshot_problem(instance, state);
    if (problem != NULL) {
        return fmu_error(instance, "%s: %s", fn, problem);
    }
    *size = sizeof(FmuSnapshot);
    return FMU_OK;
}

FmuStatus fmu_core_serialize(FmuInstance *instance, const char *fn, const void *state,
                             unsigned char buffer[], size_t size) {
    if (state == NULL || buffer == NULL) {
        return fmu_error(instance, "%s: argument %s is NULL", fn,
                         state == NULL ? "FMUState" : "serializedState[]");
    }
    const char *problem = fmu_core_snapshot_problem(instance, state);
    if (problem != NULL) {
        return fmu_error(instance, "%s: %s", fn, problem);
    }
    if (size != sizeof(FmuSnapshot)) {
        return fmu_error(instance, "%s: size = %zu, expected %zu (from SerializedFMUStateSize)",
                         fn, size, sizeof(FmuSnapshot));
    }
    memcpy(buffer, state, size);
    return FMU_OK;
}

FmuStatus fmu_core_deserialize(FmuInstance *instance, const char *fn,
                               const unsigned char buffer[], size_t size, void **state) {
    if (buffer == NULL || state == NULL) {
        return fmu_error(instance, "%s: argument %s is NULL", fn,
                         buffer == NULL ? "serializedState[]" : "FMUState");
    }
    if (size != sizeof(FmuSnapshot)) {
        return fmu_error(instance, "%s: size = %zu, expected %zu: not a serialized state of "
                         "this FMU", fn, size, sizeof(FmuSnapshot));
    }
    FmuSnapshot header; /* the buffer may be unaligned: check a copy */
    memcpy(&header, buffer, sizeof header);
    const char *problem = fmu_core_snapshot_problem(instance, &header);
    if (problem != NULL) {
        return fmu_error(instance, "%s: cannot deserialize: %s", fn, problem);
    }
    FmuSnapshot *snapshot = *state;
    if (snapshot != NULL) {
        problem = fmu_core_snapshot_problem(instance, snapshot);
        if (problem != NULL) {
            return fmu_error(instance, "%s: cannot overwrite the given FMU state: %s", fn,
                             problem);
        }
    } else {
        snapshot = instance->allocate(1, sizeof *snapshot);
        if (snapshot == NULL) {
            return fmu_error(instance, "%s: out of memory (%zu bytes)", fn, sizeof *snapshot);
        }
    }
    memcpy(snapshot, &header, sizeof *snapshot);
    *state = snapshot;
    return FMU_OK;
}
