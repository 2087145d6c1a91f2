/* FMI 2.0 functions of a test plant: Model Exchange, and Co-Simulation when compiled
 * with -DWITH_CO_SIMULATION. The checks and the equations are in core.c and the plant's
 * own file; this file maps the FMI 2.0 calls onto them. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "core.h"

typedef struct {
    Core core;
    fmi2CallbackFunctions cb;
} Instance2;

static void log_fmi2(Core *c, int status, const char *category, const char *message) {
    Instance2 *inst = (Instance2 *)c->host;
    if (inst->cb.logger)
        inst->cb.logger(inst->cb.componentEnvironment, c->name, (fmi2Status)status, category, "%s", message);
}

#define CORE(comp) (&((Instance2 *)(comp))->core)
/* Every function checks its instance first. */
#define CHECK(comp) do { if (!(comp)) return fmi2Error; } while (0)
#define ALLOWED(comp, fn, set) do { CHECK(comp); if (core_allowed(CORE(comp), fn, set)) return fmi2Error; } while (0)
#define ANY_BUT_ERROR (~IN(ST_ERROR))

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    ALLOWED(c, "fmi2SetDebugLogging", ANY_BUT_ERROR);
    if (nCategories > 0 && !categories) return fmi2Error;
    CORE(c)->logging_on = loggingOn != fmi2False;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->logger) return NULL;
    Instance2 *inst = (Instance2 *)calloc(1, sizeof *inst);
    if (!inst) return NULL;
    inst->cb = *functions;
    core_init(&inst->core, instanceName, fmuType == fmi2CoSimulation, log_fmi2, inst, loggingOn != fmi2False);
    const char *why = NULL;
    if (!instanceName || !instanceName[0]) why = "missing instance name";
    else if (!fmuGUID || strcmp(fmuGUID, INSTANTIATION_TOKEN) != 0) why = "the GUID does not match " INSTANTIATION_TOKEN;
#ifndef WITH_CO_SIMULATION
    else if (fmuType == fmi2CoSimulation) why = MODEL_IDENTIFIER_STR " has no Co-Simulation interface";
#endif
    else if (fmuType != fmi2CoSimulation && fmuType != fmi2ModelExchange) why = "unknown fmuType";
    if (why) {
        core_logf(&inst->core, S_ERROR, "logStatusError", "fmi2Instantiate: %s", why);
        free(inst);
        return NULL;
    }
    return inst;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    ALLOWED(c, "fmi2SetupExperiment", IN(ST_INSTANTIATED));
    CORE(c)->m.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    ALLOWED(c, "fmi2EnterInitializationMode", IN(ST_INSTANTIATED));
    return (fmi2Status)core_enter_initialization(CORE(c), CORE(c)->m.time);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    ALLOWED(c, "fmi2ExitInitializationMode", IN(ST_INITIALIZATION));
    return (fmi2Status)core_exit_initialization(CORE(c));
}

fmi2Status fmi2Terminate(fmi2Component c) {
    ALLOWED(c, "fmi2Terminate", IN(ST_EVENT) | IN(ST_CONTINUOUS) | IN(ST_STEP));
    CORE(c)->state = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    CHECK(c);
    core_reset(CORE(c));
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    CHECK(c);
    return (fmi2Status)core_get(CORE(c), "fmi2GetReal", vr, nvr, value);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    CHECK(c);
    return (fmi2Status)core_set(CORE(c), "fmi2SetReal", vr, nvr, value);
}

/* The plants have Real variables only. */
static fmi2Status none(fmi2Component c, const char *fn, size_t nvr) {
    CHECK(c);
    if (nvr == 0) return fmi2OK;
    core_logf(CORE(c), S_ERROR, "logStatusError", "%s: " MODEL_IDENTIFIER_STR " has only Real variables", fn);
    return fmi2Error;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    (void)vr; (void)value; return none(c, "fmi2GetInteger", nvr);
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    (void)vr; (void)value; return none(c, "fmi2GetBoolean", nvr);
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)vr; (void)value; return none(c, "fmi2GetString", nvr);
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    (void)vr; (void)value; return none(c, "fmi2SetInteger", nvr);
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    (void)vr; (void)value; return none(c, "fmi2SetBoolean", nvr);
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)vr; (void)value; return none(c, "fmi2SetString", nvr);
}

static fmi2Status unsupported(fmi2Component c, const char *fn) {
    CHECK(c);
    core_logf(CORE(c), S_ERROR, "logStatusError", "%s: not supported by " MODEL_IDENTIFIER_STR, fn);
    return fmi2Error;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return unsupported(c, "fmi2GetFMUstate"); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)s; return unsupported(c, "fmi2SetFMUstate"); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return unsupported(c, "fmi2FreeFMUstate"); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)s; (void)n; return unsupported(c, "fmi2SerializedFMUstateSize");
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)s; (void)b; (void)n; return unsupported(c, "fmi2SerializeFMUstate");
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    (void)s; (void)b; (void)n; return unsupported(c, "fmi2DeSerializeFMUstate");
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[],
                                        fmi2Real dz[]) {
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}

/* ---------------------------------------------------------------- Model Exchange */

#define ME_ONLY(c, fn, set) do { ALLOWED(c, fn, set); if (CORE(c)->co_simulation) return unsupported(c, fn); } while (0)

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    ME_ONLY(c, "fmi2EnterEventMode", IN(ST_EVENT) | IN(ST_CONTINUOUS));
    CORE(c)->state = ST_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    ME_ONLY(c, "fmi2NewDiscreteStates", IN(ST_EVENT));
    if (!info) return fmi2Error;
    int changed, terminate, defined;
    double next;
    fmi2Status s = (fmi2Status)core_update_discrete(CORE(c), &changed, &terminate, &defined, &next);
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = terminate ? fmi2True : fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = changed ? fmi2True : fmi2False;
    info->nextEventTimeDefined = defined ? fmi2True : fmi2False;
    info->nextEventTime = next;
    return s;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    ME_ONLY(c, "fmi2EnterContinuousTimeMode", IN(ST_EVENT));
    CORE(c)->state = ST_CONTINUOUS;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    ME_ONLY(c, "fmi2CompletedIntegratorStep", IN(ST_CONTINUOUS));
    if (!enterEventMode || !terminateSimulation) return fmi2Error;
    int enter, terminate;
    fmi2Status s = (fmi2Status)core_completed_step(CORE(c), &enter, &terminate);
    *enterEventMode = enter ? fmi2True : fmi2False;
    *terminateSimulation = terminate ? fmi2True : fmi2False;
    return s;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    ME_ONLY(c, "fmi2SetTime", IN(ST_EVENT) | IN(ST_CONTINUOUS));
    return (fmi2Status)core_set_time(CORE(c), time);
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    ME_ONLY(c, "fmi2SetContinuousStates", IN(ST_CONTINUOUS));
    return (fmi2Status)core_set_states(CORE(c), x, nx);
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    ME_ONLY(c, "fmi2GetDerivatives", IN(ST_INITIALIZATION) | IN(ST_EVENT) | IN(ST_CONTINUOUS) | IN(ST_TERMINATED));
    return (fmi2Status)core_get_derivatives(CORE(c), derivatives, nx);
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    ME_ONLY(c, "fmi2GetEventIndicators", IN(ST_INITIALIZATION) | IN(ST_EVENT) | IN(ST_CONTINUOUS) | IN(ST_TERMINATED));
    return (fmi2Status)core_get_indicators(CORE(c), eventIndicators, ni);
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    ME_ONLY(c, "fmi2GetContinuousStates", IN(ST_INITIALIZATION) | IN(ST_EVENT) | IN(ST_CONTINUOUS) | IN(ST_TERMINATED));
    return (fmi2Status)core_get_states(CORE(c), x, nx);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    ME_ONLY(c, "fmi2GetNominalsOfContinuousStates", ANY_BUT_ERROR);
    return (fmi2Status)core_get_nominals(CORE(c), x_nominal, nx);
}

/* ---------------------------------------------------------------- Co-Simulation */
#ifdef WITH_CO_SIMULATION

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives");
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    ALLOWED(c, "fmi2DoStep", IN(ST_STEP));
    int terminate;
    double last;
    fmi2Status s = (fmi2Status)core_do_step(CORE(c), currentCommunicationPoint, communicationStepSize, &terminate, &last);
    if (s == fmi2OK && terminate) {
        /* FMI 2.0 Co-Simulation has no terminate flag on doStep: the step fails. */
        CORE(c)->state = ST_ERROR;
        return fmi2Error;
    }
    return s;
}

fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep"); }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value; return unsupported(c, "fmi2GetStatus");
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    CHECK(c);
    if (s == fmi2LastSuccessfulTime && value) { *value = CORE(c)->m.time; return fmi2OK; }
    return unsupported(c, "fmi2GetRealStatus");
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value; return unsupported(c, "fmi2GetIntegerStatus");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)s; (void)value; return unsupported(c, "fmi2GetBooleanStatus");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value; return unsupported(c, "fmi2GetStringStatus");
}

#endif
