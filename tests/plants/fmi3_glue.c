/* FMI 3.0 functions of a test plant: Model Exchange, and Co-Simulation when compiled with
 * -DWITH_CO_SIMULATION. The checks and the equations are in core.c and the plant's own
 * file; this file maps the FMI 3.0 calls onto them. Scheduled Execution, clocks and the
 * types other than Float64 are refused with a message. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "core.h"

typedef struct {
    Core core;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback logger;
} Instance3;

static void log_fmi3(Core *c, int status, const char *category, const char *message) {
    Instance3 *inst = (Instance3 *)c->host;
    /* An FMI 3.0 logger takes the message as it is (no format string). */
    if (inst->logger) inst->logger(inst->env, (fmi3Status)status, category, message);
}

#define CORE(inst) (&((Instance3 *)(inst))->core)
#define CHECK(inst) do { if (!(inst)) return fmi3Error; } while (0)
#define ALLOWED(inst, fn, set) do { CHECK(inst); if (core_allowed(CORE(inst), fn, set)) return fmi3Error; } while (0)
#define ANY_BUT_ERROR (~IN(ST_ERROR))

static fmi3Status unsupported(fmi3Instance inst, const char *fn) {
    CHECK(inst);
    core_logf(CORE(inst), S_ERROR, "logStatusError", "%s: not supported by " MODEL_IDENTIFIER_STR, fn);
    return fmi3Error;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance inst, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    ALLOWED(inst, "fmi3SetDebugLogging", ANY_BUT_ERROR);
    if (nCategories > 0 && !categories) return fmi3Error;
    CORE(inst)->logging_on = loggingOn;
    return fmi3OK;
}

static fmi3Instance instantiate(const char *fn, int cs, fmi3String instanceName, fmi3String token,
                                fmi3Boolean loggingOn, fmi3InstanceEnvironment env, fmi3LogMessageCallback logger) {
    Instance3 *inst = (Instance3 *)calloc(1, sizeof *inst);
    if (!inst) return NULL;
    inst->env = env;
    inst->logger = logger;
    core_init(&inst->core, instanceName, cs, log_fmi3, inst, loggingOn);
    const char *why = NULL;
    if (!instanceName || !instanceName[0]) why = "missing instance name";
    else if (!token || strcmp(token, INSTANTIATION_TOKEN) != 0) why = "the instantiationToken does not match " INSTANTIATION_TOKEN;
    if (why) {
        core_logf(&inst->core, S_ERROR, "logStatusError", "%s: %s", fn, why);
        free(inst);
        return NULL;
    }
    return inst;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath; (void)visible;
    return instantiate("fmi3InstantiateModelExchange", 0, instanceName, instantiationToken, loggingOn,
                       instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
#ifdef WITH_CO_SIMULATION
    if (eventModeUsed) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: " MODEL_IDENTIFIER_STR " does not provide the event mode (hasEventMode=\"false\")");
        return NULL;
    }
    return instantiate("fmi3InstantiateCoSimulation", 1, instanceName, instantiationToken, loggingOn,
                       instanceEnvironment, logMessage);
#else
    (void)instanceName; (void)instantiationToken; (void)loggingOn; (void)eventModeUsed;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateCoSimulation: " MODEL_IDENTIFIER_STR " has no Co-Simulation interface");
    return NULL;
#endif
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: " MODEL_IDENTIFIER_STR " has no Scheduled Execution interface");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance inst) { free(inst); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance inst, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    ALLOWED(inst, "fmi3EnterInitializationMode", IN(ST_INSTANTIATED));
    return (fmi3Status)core_enter_initialization(CORE(inst), startTime);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance inst) {
    ALLOWED(inst, "fmi3ExitInitializationMode", IN(ST_INITIALIZATION));
    return (fmi3Status)core_exit_initialization(CORE(inst));
}

fmi3Status fmi3EnterEventMode(fmi3Instance inst) {
    ALLOWED(inst, "fmi3EnterEventMode", IN(ST_EVENT) | IN(ST_CONTINUOUS));
    if (CORE(inst)->co_simulation) return unsupported(inst, "fmi3EnterEventMode");
    CORE(inst)->state = ST_EVENT;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance inst) {
    ALLOWED(inst, "fmi3Terminate", IN(ST_EVENT) | IN(ST_CONTINUOUS) | IN(ST_STEP));
    CORE(inst)->state = ST_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance inst) {
    CHECK(inst);
    core_reset(CORE(inst));
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance inst, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                          size_t nValues) {
    CHECK(inst);
    if (nValues != nvr) return unsupported(inst, "fmi3GetFloat64 (arrays)");
    return (fmi3Status)core_get(CORE(inst), "fmi3GetFloat64", vr, nvr, values);
}

fmi3Status fmi3SetFloat64(fmi3Instance inst, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 values[],
                          size_t nValues) {
    CHECK(inst);
    if (nValues != nvr) return unsupported(inst, "fmi3SetFloat64 (arrays)");
    return (fmi3Status)core_set(CORE(inst), "fmi3SetFloat64", vr, nvr, values);
}

/* The plants have Float64 variables only: any other type is refused unless empty. */
static fmi3Status none(fmi3Instance inst, const char *fn, size_t nvr) {
    CHECK(inst);
    if (nvr == 0) return fmi3OK;
    core_logf(CORE(inst), S_ERROR, "logStatusError", "%s: " MODEL_IDENTIFIER_STR " has only Float64 variables", fn);
    return fmi3Error;
}

#define NO_GET(Name, T)                                                                                        \
    fmi3Status fmi3Get##Name(fmi3Instance inst, const fmi3ValueReference vr[], size_t nvr, T values[],        \
                             size_t nValues) {                                                                \
        (void)vr; (void)values; (void)nValues; return none(inst, "fmi3Get" #Name, nvr);                        \
    }
#define NO_SET(Name, T)                                                                                        \
    fmi3Status fmi3Set##Name(fmi3Instance inst, const fmi3ValueReference vr[], size_t nvr, const T values[],  \
                             size_t nValues) {                                                                \
        (void)vr; (void)values; (void)nValues; return none(inst, "fmi3Set" #Name, nvr);                        \
    }
#define NO_TYPE(Name, T) NO_GET(Name, T) NO_SET(Name, T)
NO_TYPE(Float32, fmi3Float32)
NO_TYPE(Int8, fmi3Int8)
NO_TYPE(UInt8, fmi3UInt8)
NO_TYPE(Int16, fmi3Int16)
NO_TYPE(UInt16, fmi3UInt16)
NO_TYPE(Int32, fmi3Int32)
NO_TYPE(UInt32, fmi3UInt32)
NO_TYPE(Int64, fmi3Int64)
NO_TYPE(UInt64, fmi3UInt64)
NO_TYPE(Boolean, fmi3Boolean)
NO_TYPE(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance inst, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues) {
    (void)vr; (void)valueSizes; (void)values; (void)nValues; return none(inst, "fmi3GetBinary", nvr);
}
fmi3Status fmi3SetBinary(fmi3Instance inst, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    (void)vr; (void)valueSizes; (void)values; (void)nValues; return none(inst, "fmi3SetBinary", nvr);
}
fmi3Status fmi3GetClock(fmi3Instance inst, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
    (void)vr; (void)values; return none(inst, "fmi3GetClock", nvr);
}
fmi3Status fmi3SetClock(fmi3Instance inst, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]) {
    (void)vr; (void)values; return none(inst, "fmi3SetClock", nvr);
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance inst, fmi3ValueReference vr, size_t *n) {
    (void)vr; (void)n; return unsupported(inst, "fmi3GetNumberOfVariableDependencies");
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance inst, fmi3ValueReference dependent, size_t a[],
                                       fmi3ValueReference b[], size_t c[], fmi3DependencyKind k[], size_t n) {
    (void)dependent; (void)a; (void)b; (void)c; (void)k; (void)n;
    return unsupported(inst, "fmi3GetVariableDependencies");
}
fmi3Status fmi3GetFMUState(fmi3Instance inst, fmi3FMUState *s) { (void)s; return unsupported(inst, "fmi3GetFMUState"); }
fmi3Status fmi3SetFMUState(fmi3Instance inst, fmi3FMUState s) { (void)s; return unsupported(inst, "fmi3SetFMUState"); }
fmi3Status fmi3FreeFMUState(fmi3Instance inst, fmi3FMUState *s) { (void)s; return unsupported(inst, "fmi3FreeFMUState"); }
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance inst, fmi3FMUState s, size_t *n) {
    (void)s; (void)n; return unsupported(inst, "fmi3SerializedFMUStateSize");
}
fmi3Status fmi3SerializeFMUState(fmi3Instance inst, fmi3FMUState s, fmi3Byte b[], size_t n) {
    (void)s; (void)b; (void)n; return unsupported(inst, "fmi3SerializeFMUState");
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance inst, const fmi3Byte b[], size_t n, fmi3FMUState *s) {
    (void)s; (void)b; (void)n; return unsupported(inst, "fmi3DeserializeFMUState");
}
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance inst, const fmi3ValueReference u[], size_t nu,
                                        const fmi3ValueReference k[], size_t nk, const fmi3Float64 seed[],
                                        size_t ns, fmi3Float64 sens[], size_t nsens) {
    (void)u; (void)nu; (void)k; (void)nk; (void)seed; (void)ns; (void)sens; (void)nsens;
    return unsupported(inst, "fmi3GetDirectionalDerivative");
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance inst, const fmi3ValueReference u[], size_t nu,
                                    const fmi3ValueReference k[], size_t nk, const fmi3Float64 seed[], size_t ns,
                                    fmi3Float64 sens[], size_t nsens) {
    (void)u; (void)nu; (void)k; (void)nk; (void)seed; (void)ns; (void)sens; (void)nsens;
    return unsupported(inst, "fmi3GetAdjointDerivative");
}
fmi3Status fmi3EnterConfigurationMode(fmi3Instance inst) { return unsupported(inst, "fmi3EnterConfigurationMode"); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance inst) { return unsupported(inst, "fmi3ExitConfigurationMode"); }
fmi3Status fmi3GetIntervalDecimal(fmi3Instance inst, const fmi3ValueReference vr[], size_t n, fmi3Float64 iv[],
                                  fmi3IntervalQualifier q[]) {
    (void)vr; (void)n; (void)iv; (void)q; return unsupported(inst, "fmi3GetIntervalDecimal");
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance inst, const fmi3ValueReference vr[], size_t n, fmi3UInt64 c[],
                                   fmi3UInt64 r[], fmi3IntervalQualifier q[]) {
    (void)vr; (void)n; (void)c; (void)r; (void)q; return unsupported(inst, "fmi3GetIntervalFraction");
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance inst, const fmi3ValueReference vr[], size_t n, fmi3Float64 s[]) {
    (void)vr; (void)n; (void)s; return unsupported(inst, "fmi3GetShiftDecimal");
}
fmi3Status fmi3GetShiftFraction(fmi3Instance inst, const fmi3ValueReference vr[], size_t n, fmi3UInt64 c[],
                                fmi3UInt64 r[]) {
    (void)vr; (void)n; (void)c; (void)r; return unsupported(inst, "fmi3GetShiftFraction");
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance inst, const fmi3ValueReference vr[], size_t n, const fmi3Float64 iv[]) {
    (void)vr; (void)n; (void)iv; return unsupported(inst, "fmi3SetIntervalDecimal");
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance inst, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 c[],
                                   const fmi3UInt64 r[]) {
    (void)vr; (void)n; (void)c; (void)r; return unsupported(inst, "fmi3SetIntervalFraction");
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance inst, const fmi3ValueReference vr[], size_t n, const fmi3Float64 s[]) {
    (void)vr; (void)n; (void)s; return unsupported(inst, "fmi3SetShiftDecimal");
}
fmi3Status fmi3SetShiftFraction(fmi3Instance inst, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 c[],
                                const fmi3UInt64 r[]) {
    (void)vr; (void)n; (void)c; (void)r; return unsupported(inst, "fmi3SetShiftFraction");
}
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance inst) { return unsupported(inst, "fmi3EvaluateDiscreteStates"); }

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance inst, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    ALLOWED(inst, "fmi3UpdateDiscreteStates", IN(ST_EVENT));
    if (!discreteStatesNeedUpdate || !terminateSimulation || !nominalsOfContinuousStatesChanged ||
        !valuesOfContinuousStatesChanged || !nextEventTimeDefined || !nextEventTime)
        return unsupported(inst, "fmi3UpdateDiscreteStates with a NULL argument");
    int changed, terminate, defined;
    double next;
    fmi3Status s = (fmi3Status)core_update_discrete(CORE(inst), &changed, &terminate, &defined, &next);
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = terminate ? fmi3True : fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = changed ? fmi3True : fmi3False;
    *nextEventTimeDefined = defined ? fmi3True : fmi3False;
    *nextEventTime = next;
    return s;
}

/* ---------------------------------------------------------------- Model Exchange */

#define ME_ONLY(inst, fn, set) do { ALLOWED(inst, fn, set); if (CORE(inst)->co_simulation) return unsupported(inst, fn); } while (0)
#define ME_READ (IN(ST_INITIALIZATION) | IN(ST_EVENT) | IN(ST_CONTINUOUS) | IN(ST_TERMINATED))

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance inst) {
    ME_ONLY(inst, "fmi3EnterContinuousTimeMode", IN(ST_EVENT));
    CORE(inst)->state = ST_CONTINUOUS;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance inst, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    ME_ONLY(inst, "fmi3CompletedIntegratorStep", IN(ST_CONTINUOUS));
    if (!enterEventMode || !terminateSimulation) return unsupported(inst, "fmi3CompletedIntegratorStep with a NULL argument");
    int enter, terminate;
    fmi3Status s = (fmi3Status)core_completed_step(CORE(inst), &enter, &terminate);
    *enterEventMode = enter ? fmi3True : fmi3False;
    *terminateSimulation = terminate ? fmi3True : fmi3False;
    return s;
}

fmi3Status fmi3SetTime(fmi3Instance inst, fmi3Float64 time) {
    ME_ONLY(inst, "fmi3SetTime", IN(ST_EVENT) | IN(ST_CONTINUOUS));
    return (fmi3Status)core_set_time(CORE(inst), time);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance inst, const fmi3Float64 x[], size_t nx) {
    ME_ONLY(inst, "fmi3SetContinuousStates", IN(ST_EVENT) | IN(ST_CONTINUOUS));
    return (fmi3Status)core_set_states(CORE(inst), x, nx);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance inst, fmi3Float64 dx[], size_t nx) {
    ME_ONLY(inst, "fmi3GetContinuousStateDerivatives", ME_READ);
    return (fmi3Status)core_get_derivatives(CORE(inst), dx, nx);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance inst, fmi3Float64 z[], size_t nz) {
    ME_ONLY(inst, "fmi3GetEventIndicators", ME_READ);
    return (fmi3Status)core_get_indicators(CORE(inst), z, nz);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance inst, fmi3Float64 x[], size_t nx) {
    ME_ONLY(inst, "fmi3GetContinuousStates", ME_READ);
    return (fmi3Status)core_get_states(CORE(inst), x, nx);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance inst, fmi3Float64 nominals[], size_t nx) {
    ME_ONLY(inst, "fmi3GetNominalsOfContinuousStates", ANY_BUT_ERROR);
    return (fmi3Status)core_get_nominals(CORE(inst), nominals, nx);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance inst, size_t *n) {
    ALLOWED(inst, "fmi3GetNumberOfEventIndicators", ANY_BUT_ERROR);
    if (!n) return fmi3Error;
    *n = NZ;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance inst, size_t *n) {
    ALLOWED(inst, "fmi3GetNumberOfContinuousStates", ANY_BUT_ERROR);
    if (!n) return fmi3Error;
    *n = NX;
    return fmi3OK;
}

/* ---------------------------------------------------------------- Co-Simulation
 * Present in every build (a host may look up every FMI 3.0 function); without
 * -DWITH_CO_SIMULATION no instance can reach Step Mode, so they refuse. */

fmi3Status fmi3EnterStepMode(fmi3Instance inst) { return unsupported(inst, "fmi3EnterStepMode (no event mode)"); }

fmi3Status fmi3GetOutputDerivatives(fmi3Instance inst, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues) {
    (void)vr; (void)nvr; (void)orders; (void)values; (void)nValues;
    return unsupported(inst, "fmi3GetOutputDerivatives");
}

fmi3Status fmi3DoStep(fmi3Instance inst, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    (void)noSetFMUStatePriorToCurrentPoint;
    ALLOWED(inst, "fmi3DoStep", IN(ST_STEP));
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return unsupported(inst, "fmi3DoStep with a NULL argument");
    int terminate;
    double last;
    fmi3Status s = (fmi3Status)core_do_step(CORE(inst), currentCommunicationPoint, communicationStepSize, &terminate, &last);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = terminate ? fmi3True : fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = last;
    return s;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance inst, fmi3ValueReference clockReference, fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return unsupported(inst, "fmi3ActivateModelPartition");
}
