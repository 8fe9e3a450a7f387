/*
 * fmi3.c: every FMI 3.0 function, for Model Exchange and Co-Simulation.
 *
 * Each function checks its allowed modes (the MASK_ table below reads like the
 * standard's table of allowed calls), its arguments and sizes, then delegates to
 * fmu_core.c and leaves through the one exit of FMU_END.
 */
#include <stdio.h>

#include "fmi3Functions.h"
#include "fmu_core.h"

/* clang-format off */
#define M_INST  FMU_MODE_INSTANTIATED
#define M_INIT  FMU_MODE_INITIALIZATION
#define M_EVENT FMU_MODE_EVENT
#define M_CT    FMU_MODE_CONTINUOUS_TIME
#define M_STEP  FMU_MODE_STEP
#define M_DISC  FMU_MODE_STEP_FAILED
#define M_TERM  FMU_MODE_TERMINATED
#define M_CONF  FMU_MODE_CONFIGURATION
#define M_RECO  FMU_MODE_RECONFIGURATION
#define M_CLOCK FMU_MODE_CLOCK_ACTIVATION
#define M_INTER FMU_MODE_INTERMEDIATE_UPDATE
/* Modes this FMU never enters, kept where the standard lists all four together. */
#define M_NEVER (M_CONF | M_RECO | M_CLOCK | M_INTER)

#define MASK_fmi3SetDebugLogging                FMU_MODE_ANY_LIVE
#define MASK_fmi3EnterInitializationMode        M_INST
#define MASK_fmi3ExitInitializationMode         M_INIT
#define MASK_fmi3EnterEventMode                 M_CT
#define MASK_fmi3Terminate                      (M_EVENT | M_CT | M_STEP | M_DISC | M_CLOCK)
#define MASK_fmi3Reset                          FMU_MODE_ANY_LIVE
/* Instantiated too: start values and values set so far (FMI 3.0, unlike FMI 2) */
#define MASK_fmi3GetFloat64                     \
    (M_INST | M_INIT | M_EVENT | M_CT | M_STEP | M_DISC | M_TERM | M_NEVER)
#define MASK_fmi3GetOther                       MASK_fmi3GetFloat64
#define MASK_fmi3SetFloat64                     \
    (M_INST | M_INIT | M_EVENT | M_CT | M_STEP | M_NEVER)
#define MASK_fmi3SetOther                       (M_INST | M_INIT | M_EVENT | M_STEP | M_NEVER)
#define MASK_fmi3GetVariableDependencies        \
    (M_INIT | M_EVENT | M_CT | M_STEP | M_DISC | M_TERM | M_CONF | M_RECO)
#define MASK_fmi3FMUState                       \
    (M_INST | M_INIT | M_EVENT | M_CT | M_STEP | M_DISC | M_TERM)
#define MASK_fmi3GetDirectionalDerivative       (M_INIT | M_EVENT | M_CT | M_TERM)
#define MASK_fmi3GetAdjointDerivative           MASK_fmi3GetDirectionalDerivative
#define MASK_fmi3EnterConfigurationMode         (M_INST | M_EVENT | M_STEP | M_CLOCK)
#define MASK_fmi3ExitConfigurationMode          (M_CONF | M_RECO)
#define MASK_fmi3Clocks                         (M_EVENT | M_CLOCK | M_INTER | M_INIT)
#define MASK_fmi3EvaluateDiscreteStates         (M_EVENT | M_CLOCK)
#define MASK_fmi3UpdateDiscreteStates           (M_EVENT | M_CLOCK)
#define MASK_fmi3EnterContinuousTimeMode        M_EVENT
#define MASK_fmi3CompletedIntegratorStep        M_CT
/* Continuous-Time Mode only: Event Mode does not list it (FMI 3.0.2 section 2.3.5) */
#define MASK_fmi3SetTime                        M_CT
#define MASK_fmi3SetContinuousStates            M_CT
#define MASK_fmi3GetContinuousStateDerivatives  (M_INIT | M_EVENT | M_CT | M_TERM)
#define MASK_fmi3GetEventIndicators             (M_INIT | M_EVENT | M_CT | M_TERM)
#define MASK_fmi3GetContinuousStates            (M_INIT | M_EVENT | M_CT | M_TERM)
/* Initialization Mode, super state Initialized, Terminated: not Instantiated */
#define MASK_fmi3GetNominalsOfContinuousStates  (M_INIT | M_EVENT | M_CT | M_TERM)
/* the two states that list them: Instantiated and Event Mode (FMI 3.0.2 2.3.2, 2.3.5) */
#define MASK_fmi3GetNumberOfEventIndicators     (M_INST | M_EVENT)
#define MASK_fmi3GetNumberOfContinuousStates    MASK_fmi3GetNumberOfEventIndicators
#define MASK_fmi3EnterStepMode                  M_EVENT
#define MASK_fmi3GetOutputDerivatives           (M_STEP | M_DISC | M_TERM)
#define MASK_fmi3DoStep                         M_STEP
#define MASK_fmi3ActivateModelPartition         M_CLOCK
/* clang-format on */

#define ME FMU_MODEL_EXCHANGE
#define CS FMU_CO_SIMULATION
#define ANY FMU_ANY_INTERFACE

/* ------------------------------------------------------------------------
 * Helpers
 * ------------------------------------------------------------------------ */

static void fmi3_sink(const FmuInstance *instance, FmuStatus status, const char *category,
                      const char *message) {
    const fmi3LogMessageCallback log_message = (fmi3LogMessageCallback)instance->logger;
    if (log_message != NULL) {
        log_message(instance->environment, (fmi3Status)status, category, message);
    }
}

static fmi3Instance fmi3_instantiate(const char *fn, FmuInterfaceType interface_type,
                                     fmi3String instance_name, fmi3String token,
                                     fmi3Boolean logging_on, fmi3InstanceEnvironment environment,
                                     fmi3LogMessageCallback log_message) {
    FmuInstantiateArgs args = {0};
    args.fmi_version = 3;
    args.interface_type = interface_type;
    args.instance_name = instance_name;
    args.instantiation_token = token;
    args.logging_on = logging_on;
    args.environment = environment;
    args.sink = fmi3_sink;
    args.logger = (FmuAnyFunction)log_message;
    char reason[FMU_MESSAGE_CAPACITY];
    FmuInstance *instance = fmu_core_instantiate(&args, reason, sizeof reason);
    if (instance == NULL && log_message != NULL) {
        char message[FMU_MESSAGE_CAPACITY + 64];
        snprintf(message, sizeof message, "%s: %s", fn, reason);
        log_message(environment, fmi3Error, "logStatusError", message);
    }
    return instance;
}

/* All variables are scalars: nValues must equal nValueReferences. */
static FmuStatus fmi3_check_n_values(FmuInstance *instance, const char *fn, size_t nvr,
                                     size_t n_values) {
    if (nvr != n_values) {
        return fmu_error(instance, "%s: nValues = %zu, expected %zu: the %zu value references "
                         "refer to scalar variables", fn, n_values, nvr, nvr);
    }
    return FMU_OK;
}

/* ------------------------------------------------------------------------
 * Inquire version, set debug logging, instantiate and free
 * ------------------------------------------------------------------------ */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    FMU_BEGIN("fmi3SetDebugLogging", MASK_fmi3SetDebugLogging, ANY);
    FMU_CALL(fmu_core_set_debug_logging(inst, fn, loggingOn, nCategories, categories));
    FMU_END(fmi3Status);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath; /* the FMU has no resources */
    (void)visible;
    return fmi3_instantiate("fmi3InstantiateModelExchange", FMU_MODEL_EXCHANGE, instanceName,
                            instantiationToken, loggingOn, instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed; /* the FMU never returns early */
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate; /* providesIntermediateUpdate = false */
    static const char fn[] = "fmi3InstantiateCoSimulation";
    if (eventModeUsed || nRequiredIntermediateVariables > 0) {
        if (logMessage != NULL) {
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       eventModeUsed
                           ? "fmi3InstantiateCoSimulation: eventModeUsed = true, but the FMU "
                             "declares hasEventMode = false"
                           : "fmi3InstantiateCoSimulation: nRequiredIntermediateVariables > 0, "
                             "but the FMU declares providesIntermediateUpdate = false");
        }
        return NULL;
    }
    return fmi3_instantiate(fn, FMU_CO_SIMULATION, instanceName, instantiationToken, loggingOn,
                            instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    if (logMessage != NULL) {
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: the FMU provides Model Exchange and "
                   "Co-Simulation only, not Scheduled Execution");
    }
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    FmuInstance *inst = (FmuInstance *)instance;
    if (inst == NULL) {
        return;
    }
    fmu_log(inst, FMU_OK, FMU_LOG_CALLS, "fmi3FreeInstance");
    fmu_core_free_instance(inst);
}

/* ------------------------------------------------------------------------
 * Initialization, event mode, terminate, reset
 * ------------------------------------------------------------------------ */

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    FMU_BEGIN("fmi3EnterInitializationMode", MASK_fmi3EnterInitializationMode, ANY);
    (void)toleranceDefined; /* fixed-step model: no tolerance to honour */
    (void)tolerance;
    FMU_CALL(fmu_core_setup_experiment(inst, fn, startTime, stopTimeDefined, stopTime));
    FMU_CALL(fmu_core_enter_initialization_mode(inst, fn));
    FMU_END(fmi3Status);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    FMU_BEGIN("fmi3ExitInitializationMode", MASK_fmi3ExitInitializationMode, ANY);
    FMU_CALL(fmu_core_exit_initialization_mode(inst, fn));
    FMU_END(fmi3Status);
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    FMU_BEGIN("fmi3EnterEventMode", MASK_fmi3EnterEventMode, ME);
    FMU_CALL(fmu_core_set_mode(inst, fn, FMU_MODE_EVENT));
    FMU_END(fmi3Status);
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    FMU_BEGIN("fmi3Terminate", MASK_fmi3Terminate, ANY);
    FMU_CALL(fmu_core_set_mode(inst, fn, FMU_MODE_TERMINATED));
    FMU_END(fmi3Status);
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    FMU_BEGIN("fmi3Reset", MASK_fmi3Reset, ANY);
    FMU_CALL(fmu_core_reset(inst, fn));
    FMU_END(fmi3Status);
}

/* ------------------------------------------------------------------------
 * Getting and setting variable values
 * ------------------------------------------------------------------------ */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    FMU_BEGIN("fmi3GetFloat64", MASK_fmi3GetFloat64, ANY);
    FMU_CALL(fmi3_check_n_values(inst, fn, nValueReferences, nValues));
    FMU_CALL(fmu_core_get_float64(inst, fn, valueReferences, nValueReferences, values));
    FMU_END(fmi3Status);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    FMU_BEGIN("fmi3SetFloat64", MASK_fmi3SetFloat64, ANY);
    FMU_CALL(fmi3_check_n_values(inst, fn, nValueReferences, nValues));
    FMU_CALL(fmu_core_set_float64(inst, fn, valueReferences, nValueReferences, values));
    FMU_END(fmi3Status);
}

/* The FMU has Float64 variables only: every other type is rejected with a message. */
#define FMI3_REJECT_GET(type_name, value_type)                                              \
    fmi3Status fmi3Get##type_name(fmi3Instance instance,                                    \
                                  const fmi3ValueReference valueReferences[],               \
                                  size_t nValueReferences, value_type values[],             \
                                  size_t nValues) {                                         \
        FMU_BEGIN("fmi3Get" #type_name, MASK_fmi3GetOther, ANY);                            \
        (void)values;                                                                       \
        (void)nValues;                                                                      \
        FMU_CALL(fmu_core_reject_type(inst, fn, #type_name, valueReferences, nValueReferences)); \
        FMU_END(fmi3Status);                                                                \
    }

#define FMI3_REJECT_SET(type_name, value_type)                                              \
    fmi3Status fmi3Set##type_name(fmi3Instance instance,                                    \
                                  const fmi3ValueReference valueReferences[],               \
                                  size_t nValueReferences, const value_type values[],       \
                                  size_t nValues) {                                         \
        FMU_BEGIN("fmi3Set" #type_name, MASK_fmi3SetOther, ANY);                            \
        (void)values;                                                                       \
        (void)nValues;                                                                      \
        FMU_CALL(fmu_core_reject_type(inst, fn, #type_name, valueReferences, nValueReferences)); \
        FMU_END(fmi3Status);                                                                \
    }

FMI3_REJECT_GET(Float32, fmi3Float32)
FMI3_REJECT_GET(Int8, fmi3Int8)
FMI3_REJECT_GET(UInt8, fmi3UInt8)
FMI3_REJECT_GET(Int16, fmi3Int16)
FMI3_REJECT_GET(UInt16, fmi3UInt16)
FMI3_REJECT_GET(Int32, fmi3Int32)
FMI3_REJECT_GET(UInt32, fmi3UInt32)
FMI3_REJECT_GET(Int64, fmi3Int64)
FMI3_REJECT_GET(UInt64, fmi3UInt64)
FMI3_REJECT_GET(Boolean, fmi3Boolean)
FMI3_REJECT_GET(String, fmi3String)

FMI3_REJECT_SET(Float32, fmi3Float32)
FMI3_REJECT_SET(Int8, fmi3Int8)
FMI3_REJECT_SET(UInt8, fmi3UInt8)
FMI3_REJECT_SET(Int16, fmi3Int16)
FMI3_REJECT_SET(UInt16, fmi3UInt16)
FMI3_REJECT_SET(Int32, fmi3Int32)
FMI3_REJECT_SET(UInt32, fmi3UInt32)
FMI3_REJECT_SET(Int64, fmi3Int64)
FMI3_REJECT_SET(UInt64, fmi3UInt64)
FMI3_REJECT_SET(Boolean, fmi3Boolean)
FMI3_REJECT_SET(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[],
                         size_t nValues) {
    FMU_BEGIN("fmi3GetBinary", MASK_fmi3GetOther, ANY);
    (void)valueSizes;
    (void)values;
    (void)nValues;
    FMU_CALL(fmu_core_reject_type(inst, fn, "Binary", valueReferences, nValueReferences));
    FMU_END(fmi3Status);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    FMU_BEGIN("fmi3SetBinary", MASK_fmi3SetOther, ANY);
    (void)valueSizes;
    (void)values;
    (void)nValues;
    FMU_CALL(fmu_core_reject_type(inst, fn, "Binary", valueReferences, nValueReferences));
    FMU_END(fmi3Status);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Clock values[]) {
    FMU_BEGIN("fmi3GetClock", MASK_fmi3Clocks, ANY);
    (void)values;
    FMU_CALL(fmu_core_reject_type(inst, fn, "Clock", valueReferences, nValueReferences));
    FMU_END(fmi3Status);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Clock values[]) {
    FMU_BEGIN("fmi3SetClock", MASK_fmi3Clocks, ANY);
    (void)values;
    FMU_CALL(fmu_core_reject_type(inst, fn, "Clock", valueReferences, nValueReferences));
    FMU_END(fmi3Status);
}

/* ------------------------------------------------------------------------
 * Variable dependencies
 * ------------------------------------------------------------------------ */

#define FMI3_NO_PER_ELEMENT_DEPENDENCIES                                                 \
    "providesPerElementDependencies = false: every variable is a scalar and the "        \
    "dependencies are stated in the ModelStructure of modelDescription.xml"

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    FMU_BEGIN("fmi3GetNumberOfVariableDependencies", MASK_fmi3GetVariableDependencies, ANY);
    (void)valueReference;
    (void)nDependencies;
    FMU_CALL(fmu_core_not_supported(inst, fn, FMI3_NO_PER_ELEMENT_DEPENDENCIES));
    FMU_END(fmi3Status);
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    FMU_BEGIN("fmi3GetVariableDependencies", MASK_fmi3GetVariableDependencies, ANY);
    (void)dependent;
    (void)elementIndicesOfDependent;
    (void)independents;
    (void)elementIndicesOfIndependents;
    (void)dependencyKinds;
    (void)nDependencies;
    FMU_CALL(fmu_core_not_supported(inst, fn, FMI3_NO_PER_ELEMENT_DEPENDENCIES));
    FMU_END(fmi3Status);
}

/* ------------------------------------------------------------------------
 * FMU state
 * ------------------------------------------------------------------------ */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    FMU_BEGIN("fmi3GetFMUState", MASK_fmi3FMUState, ANY);
    FMU_CALL(fmu_core_get_fmu_state(inst, fn, FMUState));
    FMU_END(fmi3Status);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    FMU_BEGIN("fmi3SetFMUState", MASK_fmi3FMUState, ANY);
    FMU_CALL(fmu_core_set_fmu_state(inst, fn, FMUState));
    FMU_END(fmi3Status);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    FMU_BEGIN("fmi3FreeFMUState", MASK_fmi3FMUState, ANY);
    FMU_CALL(fmu_core_free_fmu_state(inst, fn, FMUState));
    FMU_END(fmi3Status);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                      size_t *size) {
    FMU_BEGIN("fmi3SerializedFMUStateSize", MASK_fmi3FMUState, ANY);
    FMU_CALL(fmu_core_serialized_size(inst, fn, FMUState, size));
    FMU_END(fmi3Status);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size) {
    FMU_BEGIN("fmi3SerializeFMUState", MASK_fmi3FMUState, ANY);
    FMU_CALL(fmu_core_serialize(inst, fn, FMUState, serializedState, size));
    FMU_END(fmi3Status);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState) {
    FMU_BEGIN("fmi3DeserializeFMUState", MASK_fmi3FMUState, ANY);
    FMU_CALL(fmu_core_deserialize(inst, fn, serializedState, size, FMUState));
    FMU_END(fmi3Status);
}

/* ------------------------------------------------------------------------
 * Partial derivatives
 * ------------------------------------------------------------------------ */

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[],
                                        size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity) {
    FMU_BEGIN("fmi3GetDirectionalDerivative", MASK_fmi3GetDirectionalDerivative, ME);
    FMU_CALL(fmu_core_check_size(inst, fn, "nSeed", nKnowns, nSeed));
    FMU_CALL(fmu_core_check_size(inst, fn, "nSensitivity", nUnknowns, nSensitivity));
    FMU_CALL(fmu_core_get_directional_derivative(inst, fn, unknowns, nUnknowns, knowns, nKnowns,
                                                 seed, sensitivity));
    FMU_END(fmi3Status);
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity) {
    FMU_BEGIN("fmi3GetAdjointDerivative", MASK_fmi3GetAdjointDerivative, ANY);
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    FMU_CALL(fmu_core_not_supported(inst, fn, "providesAdjointDerivatives = false"));
    FMU_END(fmi3Status);
}

/* ------------------------------------------------------------------------
 * Configuration mode and clocks: the FMU has no structural parameters and no clocks
 * ------------------------------------------------------------------------ */

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    FMU_BEGIN("fmi3EnterConfigurationMode", MASK_fmi3EnterConfigurationMode, ANY);
    FMU_CALL(fmu_core_not_supported(inst, fn, "the FMU has no structural parameters"));
    FMU_END(fmi3Status);
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    FMU_BEGIN("fmi3ExitConfigurationMode", MASK_fmi3ExitConfigurationMode, ANY);
    FMU_END(fmi3Status);
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance,
                                  const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    FMU_BEGIN("fmi3GetIntervalDecimal", MASK_fmi3Clocks, ANY);
    (void)intervals;
    (void)qualifiers;
    FMU_CALL(fmu_core_reject_type(inst, fn, "Clock", valueReferences, nValueReferences));
    FMU_END(fmi3Status);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance,
                                   const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]) {
    FMU_BEGIN("fmi3GetIntervalFraction", MASK_fmi3Clocks, ANY);
    (void)counters;
    (void)resolutions;
    (void)qualifiers;
    FMU_CALL(fmu_core_reject_type(inst, fn, "Clock", valueReferences, nValueReferences));
    FMU_END(fmi3Status);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
    FMU_BEGIN("fmi3GetShiftDecimal", MASK_fmi3Clocks, ANY);
    (void)shifts;
    FMU_CALL(fmu_core_reject_type(inst, fn, "Clock", valueReferences, nValueReferences));
    FMU_END(fmi3Status);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[]) {
    FMU_BEGIN("fmi3GetShiftFraction", MASK_fmi3Clocks, ANY);
    (void)counters;
    (void)resolutions;
    FMU_CALL(fmu_core_reject_type(inst, fn, "Clock", valueReferences, nValueReferences));
    FMU_END(fmi3Status);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance,
                                  const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) {
    FMU_BEGIN("fmi3SetIntervalDecimal", MASK_fmi3Clocks, ANY);
    (void)intervals;
    FMU_CALL(fmu_core_reject_type(inst, fn, "Clock", valueReferences, nValueReferences));
    FMU_END(fmi3Status);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance,
                                   const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    FMU_BEGIN("fmi3SetIntervalFraction", MASK_fmi3Clocks, ANY);
    (void)counters;
    (void)resolutions;
    FMU_CALL(fmu_core_reject_type(inst, fn, "Clock", valueReferences, nValueReferences));
    FMU_END(fmi3Status);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
    FMU_BEGIN("fmi3SetShiftDecimal", MASK_fmi3Clocks, ANY);
    (void)shifts;
    FMU_CALL(fmu_core_reject_type(inst, fn, "Clock", valueReferences, nValueReferences));
    FMU_END(fmi3Status);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[]) {
    FMU_BEGIN("fmi3SetShiftFraction", MASK_fmi3Clocks, ANY);
    (void)counters;
    (void)resolutions;
    FMU_CALL(fmu_core_reject_type(inst, fn, "Clock", valueReferences, nValueReferences));
    FMU_END(fmi3Status);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    FMU_BEGIN("fmi3EvaluateDiscreteStates", MASK_fmi3EvaluateDiscreteStates, ANY);
    FMU_CALL(fmu_core_not_supported(inst, fn, "providesEvaluateDiscreteStates = false"));
    FMU_END(fmi3Status);
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    FMU_BEGIN("fmi3UpdateDiscreteStates", MASK_fmi3UpdateDiscreteStates, ANY);
    FMU_CALL(fmu_core_check_pointer(inst, fn, "discreteStatesNeedUpdate",
                                    discreteStatesNeedUpdate));
    FMU_CALL(fmu_core_check_pointer(inst, fn, "terminateSimulation", terminateSimulation));
    FMU_CALL(fmu_core_check_pointer(inst, fn, "nominalsOfContinuousStatesChanged",
                                    nominalsOfContinuousStatesChanged));
    FMU_CALL(fmu_core_check_pointer(inst, fn, "valuesOfContinuousStatesChanged",
                                    valuesOfContinuousStatesChanged));
    FMU_CALL(fmu_core_check_pointer(inst, fn, "nextEventTimeDefined", nextEventTimeDefined));
    FMU_CALL(fmu_core_check_pointer(inst, fn, "nextEventTime", nextEventTime));
    /* No discrete states, no time events. */
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = fmi3False;
    *nextEventTime = 0.0;
    FMU_END(fmi3Status);
}

/* ------------------------------------------------------------------------
 * Model Exchange
 * ------------------------------------------------------------------------ */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    FMU_BEGIN("fmi3EnterContinuousTimeMode", MASK_fmi3EnterContinuousTimeMode, ME);
    FMU_CALL(fmu_core_set_mode(inst, fn, FMU_MODE_CONTINUOUS_TIME));
    FMU_END(fmi3Status);
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation) {
    FMU_BEGIN("fmi3CompletedIntegratorStep", MASK_fmi3CompletedIntegratorStep, ME);
    (void)noSetFMUStatePriorToCurrentPoint;
    FMU_CALL(fmu_core_check_pointer(inst, fn, "enterEventMode", enterEventMode));
    FMU_CALL(fmu_core_check_pointer(inst, fn, "terminateSimulation", terminateSimulation));
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    FMU_END(fmi3Status);
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    FMU_BEGIN("fmi3SetTime", MASK_fmi3SetTime, ME);
    FMU_CALL(fmu_core_set_time(inst, fn, time));
    FMU_END(fmi3Status);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    FMU_BEGIN("fmi3SetContinuousStates", MASK_fmi3SetContinuousStates, ME);
    FMU_CALL(fmu_core_set_continuous_states(inst, fn, continuousStates, nContinuousStates));
    FMU_END(fmi3Status);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    FMU_BEGIN("fmi3GetContinuousStateDerivatives", MASK_fmi3GetContinuousStateDerivatives, ME);
    FMU_CALL(fmu_core_get_derivatives(inst, fn, derivatives, nContinuousStates));
    FMU_END(fmi3Status);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators) {
    FMU_BEGIN("fmi3GetEventIndicators", MASK_fmi3GetEventIndicators, ME);
    FMU_CALL(fmu_core_get_event_indicators(inst, fn, eventIndicators, nEventIndicators));
    FMU_END(fmi3Status);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    FMU_BEGIN("fmi3GetContinuousStates", MASK_fmi3GetContinuousStates, ME);
    FMU_CALL(fmu_core_get_continuous_states(inst, fn, continuousStates, nContinuousStates));
    FMU_END(fmi3Status);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    FMU_BEGIN("fmi3GetNominalsOfContinuousStates", MASK_fmi3GetNominalsOfContinuousStates, ME);
    FMU_CALL(fmu_core_get_nominals(inst, fn, nominals, nContinuousStates));
    FMU_END(fmi3Status);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    FMU_BEGIN("fmi3GetNumberOfEventIndicators", MASK_fmi3GetNumberOfEventIndicators, ME);
    FMU_CALL(fmu_core_check_pointer(inst, fn, "nEventIndicators", nEventIndicators));
    *nEventIndicators = FMU_N_EVENT_INDICATORS;
    FMU_END(fmi3Status);
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    FMU_BEGIN("fmi3GetNumberOfContinuousStates", MASK_fmi3GetNumberOfContinuousStates, ME);
    FMU_CALL(fmu_core_check_pointer(inst, fn, "nContinuousStates", nContinuousStates));
    *nContinuousStates = FMU_N_STATES;
    FMU_END(fmi3Status);
}

/* ------------------------------------------------------------------------
 * Co-Simulation
 * ------------------------------------------------------------------------ */

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    /* Only reachable from Event Mode, which this FMU's co-simulation never enters
     * (hasEventMode = false): the mask turns every call into a clear error. */
    FMU_BEGIN("fmi3EnterStepMode", MASK_fmi3EnterStepMode, CS);
    FMU_CALL(fmu_core_set_mode(inst, fn, FMU_MODE_STEP));
    FMU_END(fmi3Status);
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance,
                                    const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[],
                                    fmi3Float64 values[], size_t nValues) {
    FMU_BEGIN("fmi3GetOutputDerivatives", MASK_fmi3GetOutputDerivatives, CS);
    (void)valueReferences;
    (void)orders;
    (void)values;
    (void)nValues;
    if (nValueReferences > 0) {
        FMU_CALL(fmu_core_not_supported(inst, fn, "maxOutputDerivativeOrder = 0"));
    }
    FMU_END(fmi3Status);
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    FMU_BEGIN("fmi3DoStep", MASK_fmi3DoStep, CS);
    (void)noSetFMUStatePriorToCurrentPoint;
    FMU_CALL(fmu_core_check_pointer(inst, fn, "eventHandlingNeeded", eventHandlingNeeded));
    FMU_CALL(fmu_core_check_pointer(inst, fn, "terminateSimulation", terminateSimulation));
    FMU_CALL(fmu_core_check_pointer(inst, fn, "earlyReturn", earlyReturn));
    FMU_CALL(fmu_core_check_pointer(inst, fn, "lastSuccessfulTime", lastSuccessfulTime));
    {
        const FmuStatus step_status =
            fmu_core_do_step(inst, fn, currentCommunicationPoint, communicationStepSize);
        *eventHandlingNeeded = fmi3False;
        *terminateSimulation = step_status == FMU_DISCARD && inst->sim.step_terminated;
        *earlyReturn = fmi3False;
        *lastSuccessfulTime = inst->sim.last_successful_time;
        FMU_CALL(step_status);
    }
    FMU_END(fmi3Status);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    FMU_BEGIN("fmi3ActivateModelPartition", MASK_fmi3ActivateModelPartition, ANY);
    (void)activationTime;
    FMU_CALL(fmu_core_reject_type(inst, fn, "Clock", &clockReference, 1));
    FMU_END(fmi3Status);
}
