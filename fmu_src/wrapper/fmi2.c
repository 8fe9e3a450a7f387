/*
 * fmi2.c: every FMI 2.0 function, for Model Exchange and Co-Simulation.
 *
 * Each function checks its allowed modes (the MASK_ table below reads like the
 * standard's tables of allowed calls), its arguments and sizes, then delegates to
 * fmu_core.c and leaves through the one exit of FMU_END.
 */
#include <stdio.h>

#include "fmi2Functions.h"
#include "fmu_core.h"

/* clang-format off */
#define M_INST  FMU_MODE_INSTANTIATED
#define M_INIT  FMU_MODE_INITIALIZATION
#define M_EVENT FMU_MODE_EVENT
#define M_CT    FMU_MODE_CONTINUOUS_TIME
#define M_STEP  FMU_MODE_STEP          /* stepComplete */
#define M_FAIL  FMU_MODE_STEP_FAILED   /* stepFailed */
#define M_TERM  FMU_MODE_TERMINATED
#define M_ERR   FMU_MODE_ERROR         /* after Error: values for debugging only */

#define MASK_fmi2SetDebugLogging                FMU_MODE_ANY_LIVE
#define MASK_fmi2SetupExperiment                M_INST
#define MASK_fmi2EnterInitializationMode        M_INST
#define MASK_fmi2ExitInitializationMode         M_INIT
#define MASK_fmi2Terminate                      (M_EVENT | M_CT | M_STEP | M_FAIL)
#define MASK_fmi2Reset                          FMU_MODE_ANY_LIVE
#define MASK_fmi2GetReal                        (M_INIT | M_EVENT | M_CT | M_STEP | M_FAIL | M_TERM | M_ERR)
#define MASK_fmi2GetOther                       MASK_fmi2GetReal
#define MASK_fmi2SetReal                        (M_INST | M_INIT | M_EVENT | M_CT | M_STEP)
#define MASK_fmi2SetOther                       (M_INST | M_INIT | M_EVENT | M_STEP)
#define MASK_fmi2FMUstate                       FMU_MODE_ANY_LIVE
#define MASK_fmi2GetDirectionalDerivative       (M_INIT | M_EVENT | M_CT | M_TERM | M_ERR)
/* Model Exchange */
#define MASK_fmi2EnterEventMode                 (M_EVENT | M_CT)
#define MASK_fmi2NewDiscreteStates              M_EVENT
#define MASK_fmi2EnterContinuousTimeMode        M_EVENT
#define MASK_fmi2CompletedIntegratorStep        M_CT
/* in eventMode only for a pure discrete-time FMU (FMI 2.0.5 section 3.2.3, condition 8) */
#if FMU_N_STATES > 0
#define MASK_fmi2SetTime                        M_CT
#else
#define MASK_fmi2SetTime                        (M_EVENT | M_CT)
#endif
#define MASK_fmi2SetContinuousStates            M_CT
#define MASK_fmi2GetDerivatives                 (M_INIT | M_EVENT | M_CT | M_TERM | M_ERR)
#define MASK_fmi2GetEventIndicators             (M_INIT | M_EVENT | M_CT | M_TERM | M_ERR)
#define MASK_fmi2GetContinuousStates            (M_INIT | M_EVENT | M_CT | M_TERM | M_ERR)
#define MASK_fmi2GetNominalsOfContinuousStates  (M_INST | M_INIT | M_EVENT | M_CT | M_TERM | M_ERR)
/* Co-Simulation */
#define MASK_fmi2SetRealInputDerivatives        (M_INST | M_INIT | M_STEP)
#define MASK_fmi2GetRealOutputDerivatives       (M_STEP | M_FAIL | M_TERM | M_ERR)
#define MASK_fmi2DoStep                         M_STEP
/* stepInProgress only: never, doStep is synchronous */
#define MASK_fmi2CancelStep                     0u
/* not in error: FMI 2.0.5 section 4.2.4 allows the status in terminated only */
#define MASK_fmi2GetStatus                      (M_STEP | M_FAIL | M_TERM)
/* clang-format on */

#define ME FMU_MODEL_EXCHANGE
#define CS FMU_CO_SIMULATION
#define ANY FMU_ANY_INTERFACE

/* ------------------------------------------------------------------------
 * Helpers
 * ------------------------------------------------------------------------ */

/* The FMI 2 logger treats the message as a printf format: double every '%'. */
static void fmi2_escape(const char *message, char *escaped, size_t capacity) {
    size_t j = 0;
    for (size_t i = 0; message[i] != '\0' && j + 2 < capacity; i++) {
        if (message[i] == '%') {
            escaped[j++] = '%';
        }
        escaped[j++] = message[i];
    }
    escaped[j] = '\0';
}

static void fmi2_sink(const FmuInstance *instance, FmuStatus status, const char *category,
                      const char *message) {
    const fmi2CallbackLogger logger = (fmi2CallbackLogger)instance->logger;
    if (logger != NULL) {
        char escaped[2 * FMU_MESSAGE_CAPACITY];
        fmi2_escape(message, escaped, sizeof escaped);
        logger(instance->environment, instance->instance_name, (fmi2Status)status, category,
               escaped);
    }
}

/* ------------------------------------------------------------------------
 * Inquire platform and version, set debug logging, instantiate and free
 * ------------------------------------------------------------------------ */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component instance, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    FMU_BEGIN("fmi2SetDebugLogging", MASK_fmi2SetDebugLogging, ANY);
    FMU_CALL(fmu_core_set_debug_logging(inst, fn, loggingOn != fmi2False, nCategories,
                                        categories));
    FMU_END(fmi2Status);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    (void)fmuResourceLocation; /* the FMU has no resources */
    (void)visible;
    if (functions == NULL) {
        return NULL; /* no logger to tell */
    }
    FmuInstantiateArgs args = {0};
    args.fmi_version = 2;
    args.interface_type = fmuType == fmi2CoSimulation ? FMU_CO_SIMULATION : FMU_MODEL_EXCHANGE;
    args.instance_name = instanceName;
    args.instantiation_token = fmuGUID;
    args.logging_on = loggingOn != fmi2False;
    args.environment = functions->componentEnvironment;
    args.sink = fmi2_sink;
    args.logger = (FmuAnyFunction)functions->logger;
    args.allocate = functions->allocateMemory;
    args.release = functions->freeMemory;
    char reason[FMU_MESSAGE_CAPACITY];
    if (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation) {
        snprintf(reason, sizeof reason, "fmuType = %d, expected fmi2ModelExchange (%d) or "
                 "fmi2CoSimulation (%d)", (int)fmuType, (int)fmi2ModelExchange,
                 (int)fmi2CoSimulation);
    } else {
        FmuInstance *instance = fmu_core_instantiate(&args, reason, sizeof reason);
        if (instance != NULL) {
            return instance;
        }
    }
    if (functions->logger != NULL) {
        char message[FMU_MESSAGE_CAPACITY + 32];
        char escaped[2 * sizeof message];
        snprintf(message, sizeof message, "fmi2Instantiate: %s", reason);
        fmi2_escape(message, escaped, sizeof escaped);
        functions->logger(functions->componentEnvironment,
                          instanceName != NULL ? instanceName : "", fmi2Error,
                          "logStatusError", escaped);
    }
    return NULL;
}

void fmi2FreeInstance(fmi2Component instance) {
    FmuInstance *inst = (FmuInstance *)instance;
    if (inst == NULL) {
        return;
    }
    fmu_log(inst, FMU_OK, FMU_LOG_CALLS, "fmi2FreeInstance");
    fmu_core_free_instance(inst);
}

/* ------------------------------------------------------------------------
 * Initialization, termination, reset
 * ------------------------------------------------------------------------ */

fmi2Status fmi2SetupExperiment(fmi2Component instance, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    FMU_BEGIN("fmi2SetupExperiment", MASK_fmi2SetupExperiment, ANY);
    (void)toleranceDefined; /* fixed-step model: no tolerance to honour */
    (void)tolerance;
    FMU_CALL(fmu_core_setup_experiment(inst, fn, startTime, stopTimeDefined != fmi2False,
                                       stopTime));
    FMU_END(fmi2Status);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component instance) {
    FMU_BEGIN("fmi2EnterInitializationMode", MASK_fmi2EnterInitializationMode, ANY);
    FMU_CALL(fmu_core_enter_initialization_mode(inst, fn));
    FMU_END(fmi2Status);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component instance) {
    FMU_BEGIN("fmi2ExitInitializationMode", MASK_fmi2ExitInitializationMode, ANY);
    FMU_CALL(fmu_core_exit_initialization_mode(inst, fn));
    FMU_END(fmi2Status);
}

fmi2Status fmi2Terminate(fmi2Component instance) {
    FMU_BEGIN("fmi2Terminate", MASK_fmi2Terminate, ANY);
    FMU_CALL(fmu_core_set_mode(inst, fn, FMU_MODE_TERMINATED));
    FMU_END(fmi2Status);
}

fmi2Status fmi2Reset(fmi2Component instance) {
    FMU_BEGIN("fmi2Reset", MASK_fmi2Reset, ANY);
    FMU_CALL(fmu_core_reset(inst, fn));
    FMU_END(fmi2Status);
}

/* ------------------------------------------------------------------------
 * Getting and setting variable values
 * ------------------------------------------------------------------------ */

fmi2Status fmi2GetReal(fmi2Component instance, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    FMU_BEGIN("fmi2GetReal", MASK_fmi2GetReal, ANY);
    FMU_CALL(fmu_core_get_float64(inst, fn, vr, nvr, value));
    FMU_END(fmi2Status);
}

fmi2Status fmi2SetReal(fmi2Component instance, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    FMU_BEGIN("fmi2SetReal", MASK_fmi2SetReal, ANY);
    FMU_CALL(fmu_core_set_float64(inst, fn, vr, nvr, value));
    FMU_END(fmi2Status);
}

/* The FMU has Real variables only: Integer, Boolean and String are rejected. */
fmi2Status fmi2GetInteger(fmi2Component instance, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    FMU_BEGIN("fmi2GetInteger", MASK_fmi2GetOther, ANY);
    (void)value;
    FMU_CALL(fmu_core_reject_type(inst, fn, "Integer", vr, nvr));
    FMU_END(fmi2Status);
}

fmi2Status fmi2GetBoolean(fmi2Component instance, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    FMU_BEGIN("fmi2GetBoolean", MASK_fmi2GetOther, ANY);
    (void)value;
    FMU_CALL(fmu_core_reject_type(inst, fn, "Boolean", vr, nvr));
    FMU_END(fmi2Status);
}

fmi2Status fmi2GetString(fmi2Component instance, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    FMU_BEGIN("fmi2GetString", MASK_fmi2GetOther, ANY);
    (void)value;
    FMU_CALL(fmu_core_reject_type(inst, fn, "String", vr, nvr));
    FMU_END(fmi2Status);
}

fmi2Status fmi2SetInteger(fmi2Component instance, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    FMU_BEGIN("fmi2SetInteger", MASK_fmi2SetOther, ANY);
    (void)value;
    FMU_CALL(fmu_core_reject_type(inst, fn, "Integer", vr, nvr));
    FMU_END(fmi2Status);
}

fmi2Status fmi2SetBoolean(fmi2Component instance, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    FMU_BEGIN("fmi2SetBoolean", MASK_fmi2SetOther, ANY);
    (void)value;
    FMU_CALL(fmu_core_reject_type(inst, fn, "Boolean", vr, nvr));
    FMU_END(fmi2Status);
}

fmi2Status fmi2SetString(fmi2Component instance, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    FMU_BEGIN("fmi2SetString", MASK_fmi2SetOther, ANY);
    (void)value;
    FMU_CALL(fmu_core_reject_type(inst, fn, "String", vr, nvr));
    FMU_END(fmi2Status);
}

/* ------------------------------------------------------------------------
 * FMU state
 * ------------------------------------------------------------------------ */

fmi2Status fmi2GetFMUstate(fmi2Component instance, fmi2FMUstate *FMUstate) {
    FMU_BEGIN("fmi2GetFMUstate", MASK_fmi2FMUstate, ANY);
    FMU_CALL(fmu_core_get_fmu_state(inst, fn, FMUstate));
    FMU_END(fmi2Status);
}

fmi2Status fmi2SetFMUstate(fmi2Component instance, fmi2FMUstate FMUstate) {
    FMU_BEGIN("fmi2SetFMUstate", MASK_fmi2FMUstate, ANY);
    FMU_CALL(fmu_core_set_fmu_state(inst, fn, FMUstate));
    FMU_END(fmi2Status);
}

fmi2Status fmi2FreeFMUstate(fmi2Component instance, fmi2FMUstate *FMUstate) {
    FMU_BEGIN("fmi2FreeFMUstate", MASK_fmi2FMUstate, ANY);
    FMU_CALL(fmu_core_free_fmu_state(inst, fn, FMUstate));
    FMU_END(fmi2Status);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component instance, fmi2FMUstate FMUstate,
                                      size_t *size) {
    FMU_BEGIN("fmi2SerializedFMUstateSize", MASK_fmi2FMUstate, ANY);
    FMU_CALL(fmu_core_serialized_size(inst, fn, FMUstate, size));
    FMU_END(fmi2Status);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component instance, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size) {
    FMU_BEGIN("fmi2SerializeFMUstate", MASK_fmi2FMUstate, ANY);
    FMU_CALL(fmu_core_serialize(inst, fn, FMUstate, (unsigned char *)serializedState, size));
    FMU_END(fmi2Status);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component instance, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate) {
    FMU_BEGIN("fmi2DeSerializeFMUstate", MASK_fmi2FMUstate, ANY);
    FMU_CALL(fmu_core_deserialize(inst, fn, (const unsigned char *)serializedState, size,
                                  FMUstate));
    FMU_END(fmi2Status);
}

/* ------------------------------------------------------------------------
 * Partial derivatives
 * ------------------------------------------------------------------------ */

fmi2Status fmi2GetDirectionalDerivative(fmi2Component instance,
                                        const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    FMU_BEGIN("fmi2GetDirectionalDerivative", MASK_fmi2GetDirectionalDerivative, ME);
    FMU_CALL(fmu_core_get_directional_derivative(inst, fn, vUnknown_ref, nUnknown, vKnown_ref,
                                                 nKnown, dvKnown, dvUnknown));
    FMU_END(fmi2Status);
}

/* ------------------------------------------------------------------------
 * Model Exchange
 * ------------------------------------------------------------------------ */

fmi2Status fmi2EnterEventMode(fmi2Component instance) {
    FMU_BEGIN("fmi2EnterEventMode", MASK_fmi2EnterEventMode, ME);
    FMU_CALL(fmu_core_set_mode(inst, fn, FMU_MODE_EVENT));
    FMU_END(fmi2Status);
}

fmi2Status fmi2NewDiscreteStates(fmi2Component instance, fmi2EventInfo *eventInfo) {
    FMU_BEGIN("fmi2NewDiscreteStates", MASK_fmi2NewDiscreteStates, ME);
    FMU_CALL(fmu_core_check_pointer(inst, fn, "fmi2eventInfo", eventInfo));
    /* No discrete states, no time events. */
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = fmi2False;
    eventInfo->nextEventTimeDefined = fmi2False;
    eventInfo->nextEventTime = 0.0;
    FMU_END(fmi2Status);
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component instance) {
    FMU_BEGIN("fmi2EnterContinuousTimeMode", MASK_fmi2EnterContinuousTimeMode, ME);
    FMU_CALL(fmu_core_set_mode(inst, fn, FMU_MODE_CONTINUOUS_TIME));
    FMU_END(fmi2Status);
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component instance,
                                       fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation) {
    FMU_BEGIN("fmi2CompletedIntegratorStep", MASK_fmi2CompletedIntegratorStep, ME);
    (void)noSetFMUStatePriorToCurrentPoint;
    FMU_CALL(fmu_core_check_pointer(inst, fn, "enterEventMode", enterEventMode));
    FMU_CALL(fmu_core_check_pointer(inst, fn, "terminateSimulation", terminateSimulation));
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    FMU_END(fmi2Status);
}

fmi2Status fmi2SetTime(fmi2Component instance, fmi2Real time) {
    FMU_BEGIN("fmi2SetTime", MASK_fmi2SetTime, ME);
    FMU_CALL(fmu_core_set_time(inst, fn, time));
    FMU_END(fmi2Status);
}

fmi2Status fmi2SetContinuousStates(fmi2Component instance, const fmi2Real x[], size_t nx) {
    FMU_BEGIN("fmi2SetContinuousStates", MASK_fmi2SetContinuousStates, ME);
    FMU_CALL(fmu_core_set_continuous_states(inst, fn, x, nx));
    FMU_END(fmi2Status);
}

fmi2Status fmi2GetDerivatives(fmi2Component instance, fmi2Real derivatives[], size_t nx) {
    FMU_BEGIN("fmi2GetDerivatives", MASK_fmi2GetDerivatives, ME);
    FMU_CALL(fmu_core_get_derivatives(inst, fn, derivatives, nx));
    FMU_END(fmi2Status);
}

fmi2Status fmi2GetEventIndicators(fmi2Component instance, fmi2Real eventIndicators[],
                                  size_t ni) {
    FMU_BEGIN("fmi2GetEventIndicators", MASK_fmi2GetEventIndicators, ME);
    FMU_CALL(fmu_core_get_event_indicators(inst, fn, eventIndicators, ni));
    FMU_END(fmi2Status);
}

fmi2Status fmi2GetContinuousStates(fmi2Component instance, fmi2Real x[], size_t nx) {
    FMU_BEGIN("fmi2GetContinuousStates", MASK_fmi2GetContinuousStates, ME);
    FMU_CALL(fmu_core_get_continuous_states(inst, fn, x, nx));
    FMU_END(fmi2Status);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component instance, fmi2Real x_nominal[],
                                             size_t nx) {
    FMU_BEGIN("fmi2GetNominalsOfContinuousStates", MASK_fmi2GetNominalsOfContinuousStates, ME);
    FMU_CALL(fmu_core_get_nominals(inst, fn, x_nominal, nx));
    FMU_END(fmi2Status);
}

/* ------------------------------------------------------------------------
 * Co-Simulation
 * ------------------------------------------------------------------------ */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component instance, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    FMU_BEGIN("fmi2SetRealInputDerivatives", MASK_fmi2SetRealInputDerivatives, CS);
    (void)vr;
    (void)order;
    (void)value;
    if (nvr > 0) {
        FMU_CALL(fmu_core_not_supported(inst, fn, "canInterpolateInputs = false"));
    }
    FMU_END(fmi2Status);
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component instance, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    FMU_BEGIN("fmi2GetRealOutputDerivatives", MASK_fmi2GetRealOutputDerivatives, CS);
    (void)vr;
    (void)order;
    (void)value;
    if (nvr > 0) {
        FMU_CALL(fmu_core_not_supported(inst, fn, "maxOutputDerivativeOrder = 0"));
    }
    FMU_END(fmi2Status);
}

fmi2Status fmi2DoStep(fmi2Component instance, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    FMU_BEGIN("fmi2DoStep", MASK_fmi2DoStep, CS);
    (void)noSetFMUStatePriorToCurrentPoint;
    FMU_CALL(fmu_core_do_step(inst, fn, currentCommunicationPoint, communicationStepSize));
    FMU_END(fmi2Status);
}

fmi2Status fmi2CancelStep(fmi2Component instance) {
    FMU_BEGIN("fmi2CancelStep", MASK_fmi2CancelStep, CS);
    FMU_END(fmi2Status);
}

fmi2Status fmi2GetStatus(fmi2Component instance, const fmi2StatusKind s, fmi2Status *value) {
    FMU_BEGIN("fmi2GetStatus", MASK_fmi2GetStatus, CS);
    (void)value;
    FMU_CALL(fmu_discard(inst, "%s: status kind %d is not provided: fmi2DoStep never returns "
                         "fmi2Pending", fn, (int)s));
    FMU_END(fmi2Status);
}

fmi2Status fmi2GetRealStatus(fmi2Component instance, const fmi2StatusKind s, fmi2Real *value) {
    FMU_BEGIN("fmi2GetRealStatus", MASK_fmi2GetStatus, CS);
    FMU_CALL(fmu_core_check_pointer(inst, fn, "value", value));
    if (s != fmi2LastSuccessfulTime) {
        FMU_CALL(fmu_discard(inst, "%s: status kind %d is not provided; only "
                             "fmi2LastSuccessfulTime (%d)", fn, (int)s,
                             (int)fmi2LastSuccessfulTime));
    }
    *value = inst->sim.last_successful_time;
    FMU_END(fmi2Status);
}

fmi2Status fmi2GetIntegerStatus(fmi2Component instance, const fmi2StatusKind s,
                                fmi2Integer *value) {
    FMU_BEGIN("fmi2GetIntegerStatus", MASK_fmi2GetStatus, CS);
    (void)value;
    FMU_CALL(fmu_discard(inst, "%s: status kind %d is not provided", fn, (int)s));
    FMU_END(fmi2Status);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component instance, const fmi2StatusKind s,
                                fmi2Boolean *value) {
    FMU_BEGIN("fmi2GetBooleanStatus", MASK_fmi2GetStatus, CS);
    FMU_CALL(fmu_core_check_pointer(inst, fn, "value", value));
    if (s != fmi2Terminated) {
        FMU_CALL(fmu_discard(inst, "%s: status kind %d is not provided; only fmi2Terminated "
                             "(%d)", fn, (int)s, (int)fmi2Terminated));
    }
    *value = inst->sim.step_terminated ? fmi2True : fmi2False;
    FMU_END(fmi2Status);
}

fmi2Status fmi2GetStringStatus(fmi2Component instance, const fmi2StatusKind s,
                               fmi2String *value) {
    FMU_BEGIN("fmi2GetStringStatus", MASK_fmi2GetStatus, CS);
    (void)value;
    FMU_CALL(fmu_discard(inst, "%s: status kind %d is not provided: fmi2DoStep never returns "
                         "fmi2Pending", fn, (int)s));
    FMU_END(fmi2Status);
}
