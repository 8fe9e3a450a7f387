/*
 * fmu_core.h: the part of the wrapper shared by fmi2.c and fmi3.c.
 *
 * fmu_core.c knows FMI semantics (modes, which variables may be set when, the
 * co-simulation step loop, FMU state) but includes no FMI header: fmi2.c and
 * fmi3.c translate their types and callbacks and pass the function name (`fn`)
 * for messages. Every fmu_core_* function that takes `fn` logs its own errors.
 */
#ifndef FMU_CORE_H
#define FMU_CORE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "fmu_model.h"

/* Modes of the FMI 2 and FMI 3 state machines, as bits so that a set of modes is a
 * mask. FMI 2's "error" state is a mode of its own: it allows fewer calls than
 * terminated (no fmi2GetXXXStatus, FMI 2.0.5 section 4.2.4); FMI 3 has none, an error
 * ends in Terminated there. */
enum {
    FMU_MODE_INSTANTIATED = 1u << 0,
    FMU_MODE_INITIALIZATION = 1u << 1,
    FMU_MODE_EVENT = 1u << 2,
    FMU_MODE_CONTINUOUS_TIME = 1u << 3,
    FMU_MODE_STEP = 1u << 4,        /* FMI 2 stepComplete, FMI 3 Step Mode */
    FMU_MODE_STEP_FAILED = 1u << 5, /* after doStep returned Discard (FMI 2 stepFailed) */
    FMU_MODE_TERMINATED = 1u << 6,
    FMU_MODE_FATAL = 1u << 7,       /* only fmi*FreeInstance is allowed */
    /* FMI 3 modes this FMU never enters: no structural parameters, clocks or
     * intermediate update. They appear in masks so that the masks read like the
     * standard's tables. */
    FMU_MODE_CONFIGURATION = 1u << 8,
    FMU_MODE_RECONFIGURATION = 1u << 9,
    FMU_MODE_CLOCK_ACTIVATION = 1u << 10,
    FMU_MODE_INTERMEDIATE_UPDATE = 1u << 11,
    FMU_MODE_ERROR = 1u << 12 /* FMI 2 only: after a function returned Error */
};
#define FMU_MODE_ANY_LIVE (~(unsigned)FMU_MODE_FATAL)
#define FMU_MODE_ANY (~0u)

typedef enum { FMU_MODEL_EXCHANGE = 1, FMU_CO_SIMULATION = 2 } FmuInterfaceType;
#define FMU_ANY_INTERFACE (FMU_MODEL_EXCHANGE | FMU_CO_SIMULATION)

/* Delivers one formatted message to the importer (fmi2.c / fmi3.c). */
typedef void (*FmuLogSink)(const FmuInstance *instance, FmuStatus status, const char *category,
                           const char *message);
/* calloc-like and free-like; FMI 2 importers may supply their own. */
typedef void *(*FmuAllocate)(size_t n_objects, size_t size);
typedef void (*FmuRelease)(void *pointer);
/* Any function pointer; the sink casts it back to the FMI callback type. */
typedef void (*FmuAnyFunction)(void);

/* Everything an FMU state captures: restoring it continues the simulation exactly. */
typedef struct {
    unsigned mode;
    double time;
    uint64_t n_steps; /* internal co-simulation steps taken since instantiation or reset */
    double start_time;
    double stop_time;
    bool stop_time_defined;
    bool parameters_changed; /* fmu_model_parameters_changed is due */
    bool values_changed;     /* fmu_model_calculate_values is due */
    bool step_terminated;    /* last doStep was discarded */
    double last_successful_time;
    ModelData data;
} FmuSimulationState;

#define FMU_MESSAGE_CAPACITY 1024

struct FmuInstance {
    int fmi_version; /* 2 or 3 */
    FmuInterfaceType interface_type;
    char *instance_name;
    void *environment;
    FmuLogSink sink;
    FmuAnyFunction logger;
    FmuAllocate allocate;
    FmuRelease release;
    unsigned log_mask;
    FmuSimulationState sim;
    char message[FMU_MESSAGE_CAPACITY];
};

typedef struct {
    int fmi_version;
    FmuInterfaceType interface_type;
    const char *instance_name;
    const char *instantiation_token;
    bool logging_on;
    void *environment;
    FmuLogSink sink;
    FmuAnyFunction logger;
    FmuAllocate allocate; /* NULL: calloc */
    FmuRelease release;   /* NULL: free */
} FmuInstantiateArgs;

/* Returns NULL and writes the reason to `reason` when the arguments are invalid. */
FMU_HIDDEN FmuInstance *fmu_core_instantiate(const FmuInstantiateArgs *args, char *reason,
                                             size_t reason_capacity);
FMU_HIDDEN void fmu_core_free_instance(FmuInstance *instance);

/* Entry and exit of every FMI function that takes an instance. */
FMU_HIDDEN bool fmu_core_begin(FmuInstance *instance, const char *fn, unsigned allowed_modes,
                               unsigned allowed_interfaces);
FMU_HIDDEN FmuStatus fmu_core_end(FmuInstance *instance, const char *fn, FmuStatus status);

FMU_HIDDEN const char *fmu_core_mode_name(const FmuInstance *instance, unsigned mode);

/* Argument checks. */
FMU_HIDDEN FmuStatus fmu_core_check_pointer(FmuInstance *instance, const char *fn,
                                            const char *argument, const void *pointer);
FMU_HIDDEN FmuStatus fmu_core_check_array(FmuInstance *instance, const char *fn,
                                          const char *argument, const void *pointer,
                                          size_t n);
FMU_HIDDEN FmuStatus fmu_core_check_size(FmuInstance *instance, const char *fn,
                                         const char *argument, size_t expected, size_t actual);

FMU_HIDDEN FmuStatus fmu_core_set_debug_logging(FmuInstance *instance, const char *fn,
                                                bool logging_on, size_t n_categories,
                                                const char *const categories[]);

FMU_HIDDEN FmuStatus fmu_core_setup_experiment(FmuInstance *instance, const char *fn,
                                               double start_time, bool stop_time_defined,
                                               double stop_time);
FMU_HIDDEN FmuStatus fmu_core_enter_initialization_mode(FmuInstance *instance, const char *fn);
FMU_HIDDEN FmuStatus fmu_core_exit_initialization_mode(FmuInstance *instance, const char *fn);
FMU_HIDDEN FmuStatus fmu_core_set_mode(FmuInstance *instance, const char *fn, unsigned mode);
FMU_HIDDEN FmuStatus fmu_core_reset(FmuInstance *instance, const char *fn);

FMU_HIDDEN FmuStatus fmu_core_get_float64(FmuInstance *instance, const char *fn,
                                          const FmuValueReference vr[], size_t nvr,
                                          double values[]);
FMU_HIDDEN FmuStatus fmu_core_set_float64(FmuInstance *instance, const char *fn,
                                          const FmuValueReference vr[], size_t nvr,
                                          const double values[]);
/* For every type the FMU has no variables of: OK for nvr = 0, else an error naming
 * the first value reference and its actual type. */
FMU_HIDDEN FmuStatus fmu_core_reject_type(FmuInstance *instance, const char *fn,
                                          const char *type_name, const FmuValueReference vr[],
                                          size_t nvr);
FMU_HIDDEN FmuStatus fmu_core_not_supported(FmuInstance *instance, const char *fn,
                                            const char *reason);

/* Model exchange. */
FMU_HIDDEN FmuStatus fmu_core_set_time(FmuInstance *instance, const char *fn, double time);
FMU_HIDDEN FmuStatus fmu_core_get_continuous_states(FmuInstance *instance, const char *fn,
                                                    double x[], size_t n);
FMU_HIDDEN FmuStatus fmu_core_set_continuous_states(FmuInstance *instance, const char *fn,
                                                    const double x[], size_t n);
FMU_HIDDEN FmuStatus fmu_core_get_derivatives(FmuInstance *instance, const char *fn,
                                              double dx[], size_t n);
FMU_HIDDEN FmuStatus fmu_core_get_nominals(FmuInstance *instance, const char *fn,
                                           double nominals[], size_t n);
FMU_HIDDEN FmuStatus fmu_core_get_event_indicators(FmuInstance *instance, const char *fn,
                                                   double z[], size_t n);
FMU_HIDDEN FmuStatus fmu_core_get_directional_derivative(
    FmuInstance *instance, const char *fn, const FmuValueReference unknowns[],
    size_t n_unknowns, const FmuValueReference knowns[], size_t n_knowns, const double seed[],
    double sensitivity[]);

/* Co-simulation: one communication step from `communication_point` of size `h`. */
FMU_HIDDEN FmuStatus fmu_core_do_step(FmuInstance *instance, const char *fn,
                                      double communication_point, double h);

/* FMU state. The opaque state is an FmuSnapshot allocated with the instance's
 * allocator; its serialized form is the same bytes. */
FMU_HIDDEN FmuStatus fmu_core_get_fmu_state(FmuInstance *instance, const char *fn,
                                            void **state);
FMU_HIDDEN FmuStatus fmu_core_set_fmu_state(FmuInstance *instance, const char *fn,
                                            const void *state);
FMU_HIDDEN FmuStatus fmu_core_free_fmu_state(FmuInstance *instance, const char *fn,
                                             void **state);
FMU_HIDDEN FmuStatus fmu_core_serialized_size(FmuInstance *instance, const char *fn,
                                              const void *state, size_t *size);
FMU_HIDDEN FmuStatus fmu_core_serialize(FmuInstance *instance, const char *fn,
                                        const void *state, unsigned char buffer[],
                                        size_t size);
FMU_HIDDEN FmuStatus fmu_core_deserialize(FmuInstance *instance, const char *fn,
                                          const unsigned char buffer[], size_t size,
                                          void **state);

/* Shared shape of every FMI function body:
 *
 *     FMU_BEGIN("fmi3DoStep", MASK_fmi3DoStep, FMU_CO_SIMULATION);
 *     FMU_CALL(fmu_core_check_pointer(...));
 *     ...
 *     FMU_END(fmi3Status);
 *
 * The function's instance parameter must be called `instance`. FMU_CALL keeps the
 * worst status and jumps to the one exit on anything worse than
 * Warning; fmu_core_end moves the instance to Terminated on Error. */
#define FMU_BEGIN(fn_name, allowed_modes, allowed_interfaces)               \
    static const char fn[] = fn_name;                                       \
    FmuInstance *const inst = (FmuInstance *)instance;                      \
    FmuStatus status = FMU_OK;                                              \
    if (!fmu_core_begin(inst, fn, (allowed_modes), (allowed_interfaces))) { \
        status = FMU_ERROR;                                                 \
        goto EXIT;                                                          \
    }

#define FMU_CALL(expression)                         \
    do {                                             \
        const FmuStatus call_status_ = (expression); \
        if (call_status_ > status) {                 \
            status = call_status_;                   \
        }                                            \
        if (status > FMU_WARNING) {                  \
            goto EXIT;                               \
        }                                            \
    } while (0)

#define FMU_END(status_type) \
    EXIT:                    \
    return (status_type)fmu_core_end(inst, fn, status)

#endif /* FMU_CORE_H */
