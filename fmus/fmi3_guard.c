/* fmi3_guard.c: the FMI 3.0 entry points of our FMI 3.0 editions, in front of pythonfmu3's library.
 *
 * Why (docs/design.md section 5.1): pythonfmu3 0.3.4 has the weaknesses of
 * pythonfmu 0.7 (every Python exception becomes fmi3Fatal, and fmi3FreeInstance after it releases
 * Python objects twice; a static interpreter state released twice at process exit) and some of
 * its own: the functions it does not implement throw a C++ exception out of an extern "C"
 * function (the host aborts), fmi3DoStep leaves eventHandlingNeeded and earlyReturn unwritten,
 * and fmi3EnterInitializationMode drops the start time. This library is the FMU's binary; it
 * loads pythonfmu3's unchanged library (binaries/x86_64-linux/<id>.pythonfmu3.so, loaded
 * privately) and forwards the calls pythonfmu3 implements, with the rules of fmi2_guard.c:
 *
 *  1. a call returns the worst status among pythonfmu3's own and the messages the FMU logged
 *     during it (warning, discard or error): our Python slaves never raise, they log the
 *     problem with its FMI status and return;
 *  2. messages with status warning or worse always reach the host's logger; lower ones only
 *     when the host switched debug logging on (instantiation's loggingOn or
 *     fmi3SetDebugLogging, with its categories);
 *  3. after fmi3Fatal the pythonfmu3 instance is never called again, and fmi3FreeInstance
 *     frees only this wrapper (leaking the broken instance is safe, releasing it is not);
 *  4. at process exit pythonfmu3's interpreter state is released once, before its library's
 *     static destructors run (the same double release as pythonfmu 0.7, same remedy);
 *
 * and three of its own:
 *
 *  5. every function pythonfmu3 leaves unimplemented (Float32, 8/16-bit and UInt32 values,
 *     Binary, Clock, dependencies, adjoint derivatives, intervals and shifts, event mode's
 *     fmi3UpdateDiscreteStates, model exchange, scheduled execution) returns fmi3Error with a
 *     message naming it, instead of throwing through C;
 *  6. fmi3DoStep writes all its output arguments (false, unless pythonfmu3 says otherwise);
 *  7. the start time of fmi3EnterInitializationMode is kept for the duration of that call and
 *     given to the Python slave on request (eppo_fmi3_start_time, read through ctypes by
 *     fmus/fmi3_edition.py), so that the slave sees it as its FMI 2.0 edition does.
 *
 * Our own code; it needs only the FMI 3.0 headers (shipped with fmpy) and the C library.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "guard_common.h"

#define INNER_SUFFIX ".pythonfmu3.so"

typedef struct {
    fmi3InstantiateCoSimulationTYPE *InstantiateCoSimulation;
    fmi3FreeInstanceTYPE *FreeInstance;
    fmi3EnterInitializationModeTYPE *EnterInitializationMode;
    fmi3ExitInitializationModeTYPE *ExitInitializationMode;
    fmi3EnterEventModeTYPE *EnterEventMode;
    fmi3EnterStepModeTYPE *EnterStepMode;
    fmi3EnterConfigurationModeTYPE *EnterConfigurationMode;
    fmi3ExitConfigurationModeTYPE *ExitConfigurationMode;
    fmi3TerminateTYPE *Terminate;
    fmi3ResetTYPE *Reset;
    fmi3GetFloat64TYPE *GetFloat64;
    fmi3GetInt32TYPE *GetInt32;
    fmi3GetInt64TYPE *GetInt64;
    fmi3GetUInt64TYPE *GetUInt64;
    fmi3GetBooleanTYPE *GetBoolean;
    fmi3GetStringTYPE *GetString;
    fmi3SetFloat64TYPE *SetFloat64;
    fmi3SetInt32TYPE *SetInt32;
    fmi3SetInt64TYPE *SetInt64;
    fmi3SetUInt64TYPE *SetUInt64;
    fmi3SetBooleanTYPE *SetBoolean;
    fmi3SetStringTYPE *SetString;
    fmi3GetFMUStateTYPE *GetFMUState;
    fmi3SetFMUStateTYPE *SetFMUState;
    fmi3FreeFMUStateTYPE *FreeFMUState;
    fmi3SerializedFMUStateSizeTYPE *SerializedFMUStateSize;
    fmi3SerializeFMUStateTYPE *SerializeFMUState;
    fmi3DeserializeFMUStateTYPE *DeserializeFMUState;
    fmi3DoStepTYPE *DoStep;
} Inner;

typedef struct {
    fmi3Instance c;                       /* pythonfmu3's instance */
    fmi3InstanceEnvironment host_env;     /* the host's environment and logger */
    fmi3LogMessageCallback host_log;
    fmi3Status worst;                     /* worst status logged during the current call */
    int fatal;                            /* pythonfmu3 returned fmi3Fatal: never call it again */
    int debug;                            /* the host's debug-logging switch */
    GuardCategories categories;      /* the host's debug-logging categories */
    char *name;
} Guard;

static Inner inner;
static void (*inner_finalize)(void);
static char load_error[1024];
static pthread_once_t load_once = PTHREAD_ONCE_INIT;

/* rule 7: the start time of the fmi3EnterInitializationMode call in progress on this thread */
static __thread int start_time_set;
static __thread double start_time_value;

__attribute__((visibility("default"))) int eppo_fmi3_start_time(double *value) {
    if (!start_time_set || !value) return 0;
    *value = start_time_value;
    return 1;
}

static void release_python_state_at_exit(void) {
    if (inner_finalize) inner_finalize();
}

static void load_inner(void) {
    char path[4096];
    void *lib = guard_open_inner("fmi3_guard", INNER_SUFFIX, path, sizeof path, load_error, sizeof load_error);
    if (!lib) return;
    int missing = 0;
#define LOAD(f) inner.f = (fmi3##f##TYPE *)guard_symbol(lib, "fmi3" #f, &missing)
    LOAD(InstantiateCoSimulation); LOAD(FreeInstance); LOAD(EnterInitializationMode);
    LOAD(ExitInitializationMode); LOAD(EnterEventMode); LOAD(EnterStepMode); LOAD(EnterConfigurationMode);
    LOAD(ExitConfigurationMode); LOAD(Terminate); LOAD(Reset);
    LOAD(GetFloat64); LOAD(GetInt32); LOAD(GetInt64); LOAD(GetUInt64); LOAD(GetBoolean); LOAD(GetString);
    LOAD(SetFloat64); LOAD(SetInt32); LOAD(SetInt64); LOAD(SetUInt64); LOAD(SetBoolean); LOAD(SetString);
    LOAD(GetFMUState); LOAD(SetFMUState); LOAD(FreeFMUState); LOAD(SerializedFMUStateSize);
    LOAD(SerializeFMUState); LOAD(DeserializeFMUState); LOAD(DoStep);
#undef LOAD
    if (missing) {
        snprintf(load_error, sizeof load_error, "fmi3_guard: %s lacks an FMI 3.0 function", path);
        inner.InstantiateCoSimulation = NULL;
        return;
    }
    inner_finalize = (void (*)(void))dlsym(lib, "finalizePythonInterpreter");   /* rule 4 */
    if (inner_finalize) atexit(release_python_state_at_exit);
}

static void emit(const Guard *g, fmi3Status status, fmi3String category, const char *message) {
    if (g->host_log) g->host_log(g->host_env, status, category ? category : "", message ? message : "");
}

static void guard_logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    Guard *g = (Guard *)env;
    if (status >= fmi3Warning && status <= fmi3Error && status > g->worst) g->worst = status;
    if (status >= fmi3Warning || (g->debug && guard_category_enabled(&g->categories, category))) emit(g, status, category, message);
}

static fmi3Status finish(Guard *g, fmi3Status status) {
    if (status == fmi3Fatal) {
        g->fatal = 1;
        return status;
    }
    return g->worst > status ? g->worst : status;
}

static fmi3Status refuse(Guard *g, const char *call) {
    char text[256];
    snprintf(text, sizeof text, "%s refused: the instance is unusable after an earlier fmi3Fatal", call);
    emit(g, fmi3Fatal, "logStatusFatal", text);
    return fmi3Fatal;
}

static fmi3Status unsupported(fmi3Instance instance, const char *call) {       /* rule 5 */
    Guard *g = (Guard *)instance;
    if (!g) return fmi3Error;
    char text[256];
    snprintf(text, sizeof text, "%s is not supported by this FMU (a pythonfmu3 co-simulation FMU with "
             "Float64, Int32, Boolean and String variables)", call);
    emit(g, fmi3Error, "logStatusError", text);
    return fmi3Error;
}

#define ENTER(call)                                     \
    Guard *g = (Guard *)instance;                       \
    if (!g) return fmi3Error;                           \
    if (g->fatal) return refuse(g, call);               \
    g->worst = fmi3OK

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    if (!instanceName) return NULL;
    Guard *g = calloc(1, sizeof *g);
    if (!g) return NULL;
    g->host_env = instanceEnvironment;
    g->host_log = logMessage;
    g->debug = loggingOn ? 1 : 0;
    g->name = strdup(instanceName);
    pthread_once(&load_once, load_inner);
    if (!inner.InstantiateCoSimulation || !g->name) {
        emit(g, fmi3Fatal, "logStatusFatal", load_error[0] ? load_error : "fmi3_guard: out of memory");
        free(g->name);
        free(g);
        return NULL;
    }
    (void)intermediateUpdate;                 /* no intermediate update: earlyReturn is never used */
    /* pythonfmu3 filters by category itself: give it none, filter here (rule 2) */
    g->c = inner.InstantiateCoSimulation(instanceName, instantiationToken, resourcePath, visible, fmi3True,
                                         eventModeUsed, earlyReturnAllowed, requiredIntermediateVariables,
                                         nRequiredIntermediateVariables, g, guard_logger, NULL);
    if (!g->c) {
        free(g->name);
        free(g);
        return NULL;
    }
    return g;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                               "fmi3InstantiateModelExchange: this FMU is co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                               "fmi3InstantiateScheduledExecution: this FMU is co-simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    Guard *g = (Guard *)instance;
    if (!g) return;
    if (!g->fatal) inner.FreeInstance(g->c);          /* rule 3: a fatal instance is leaked */
    guard_free_categories(&g->categories);
    free(g->name);
    free(g);
}

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    Guard *g = (Guard *)instance;
    if (!g) return fmi3Error;
    g->debug = loggingOn ? 1 : 0;
    if (!guard_set_categories(&g->categories, nCategories, categories)) return fmi3Error;
    return fmi3OK;
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    ENTER("fmi3EnterInitializationMode");
    start_time_set = 1;
    start_time_value = startTime;
    fmi3Status status = inner.EnterInitializationMode(g->c, toleranceDefined, tolerance, startTime,
                                                      stopTimeDefined, stopTime);
    start_time_set = 0;
    return finish(g, status);
}

#define FORWARD0(name)                                  \
    fmi3Status fmi3##name(fmi3Instance instance) {      \
        ENTER("fmi3" #name);                            \
        return finish(g, inner.name(g->c));             \
    }
FORWARD0(ExitInitializationMode)
FORWARD0(EnterEventMode)
FORWARD0(EnterStepMode)
FORWARD0(EnterConfigurationMode)
FORWARD0(ExitConfigurationMode)
FORWARD0(Terminate)
FORWARD0(Reset)

#define FORWARD_VALUES(name, qual, type)                                                         \
    fmi3Status fmi3##name(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,      \
                          qual type values[], size_t nValues) {                                   \
        ENTER("fmi3" #name);                                                                    \
        return finish(g, inner.name(g->c, vr, nvr, values, nValues));                           \
    }
FORWARD_VALUES(GetFloat64, , fmi3Float64)
FORWARD_VALUES(GetInt32, , fmi3Int32)
FORWARD_VALUES(GetInt64, , fmi3Int64)
FORWARD_VALUES(GetUInt64, , fmi3UInt64)
FORWARD_VALUES(GetBoolean, , fmi3Boolean)
FORWARD_VALUES(GetString, , fmi3String)
FORWARD_VALUES(SetFloat64, const, fmi3Float64)
FORWARD_VALUES(SetInt32, const, fmi3Int32)
FORWARD_VALUES(SetInt64, const, fmi3Int64)
FORWARD_VALUES(SetUInt64, const, fmi3UInt64)
FORWARD_VALUES(SetBoolean, const, fmi3Boolean)
FORWARD_VALUES(SetString, const, fmi3String)

#define UNSUPPORTED_VALUES(name, qual, type)                                                     \
    fmi3Status fmi3##name(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,      \
                          qual type values[], size_t nValues) {                                   \
        (void)vr; (void)nvr; (void)values; (void)nValues;                                       \
        return unsupported(instance, "fmi3" #name);                                             \
    }
UNSUPPORTED_VALUES(GetFloat32, , fmi3Float32)
UNSUPPORTED_VALUES(GetInt8, , fmi3Int8)
UNSUPPORTED_VALUES(GetUInt8, , fmi3UInt8)
UNSUPPORTED_VALUES(GetInt16, , fmi3Int16)
UNSUPPORTED_VALUES(GetUInt16, , fmi3UInt16)
UNSUPPORTED_VALUES(GetUInt32, , fmi3UInt32)
UNSUPPORTED_VALUES(SetFloat32, const, fmi3Float32)
UNSUPPORTED_VALUES(SetInt8, const, fmi3Int8)
UNSUPPORTED_VALUES(SetUInt8, const, fmi3UInt8)
UNSUPPORTED_VALUES(SetInt16, const, fmi3Int16)
UNSUPPORTED_VALUES(SetUInt16, const, fmi3UInt16)
UNSUPPORTED_VALUES(SetUInt32, const, fmi3UInt32)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)valueReferences; (void)nValueReferences; (void)valueSizes; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetBinary");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[], const fmi3Binary values[],
                         size_t nValues) {
    (void)valueReferences; (void)nValueReferences; (void)valueSizes; (void)values; (void)nValues;
    return unsupported(instance, "fmi3SetBinary");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Clock values[]) {
    (void)valueReferences; (void)nValueReferences; (void)values;
    return unsupported(instance, "fmi3GetClock");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Clock values[]) {
    (void)valueReferences; (void)nValueReferences; (void)values;
    return unsupported(instance, "fmi3SetClock");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference; (void)nDependencies;
    return unsupported(instance, "fmi3GetNumberOfVariableDependencies");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    return unsupported(instance, "fmi3GetVariableDependencies");
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    ENTER("fmi3GetFMUState");
    return finish(g, inner.GetFMUState(g->c, FMUState));
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    ENTER("fmi3SetFMUState");
    return finish(g, inner.SetFMUState(g->c, FMUState));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    ENTER("fmi3FreeFMUState");
    return finish(g, inner.FreeFMUState(g->c, FMUState));
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    ENTER("fmi3SerializedFMUStateSize");
    return finish(g, inner.SerializedFMUStateSize(g->c, FMUState, size));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    ENTER("fmi3SerializeFMUState");
    return finish(g, inner.SerializeFMUState(g->c, FMUState, serializedState, size));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    ENTER("fmi3DeserializeFMUState");
    return finish(g, inner.DeserializeFMUState(g->c, serializedState, size, FMUState));
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                        const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                        size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return unsupported(instance, "fmi3GetDirectionalDerivative");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                    const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                    size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return unsupported(instance, "fmi3GetAdjointDerivative");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalDecimal");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalFraction");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return unsupported(instance, "fmi3GetShiftDecimal");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3GetShiftFraction");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) {
    (void)valueReferences; (void)nValueReferences; (void)intervals;
    return unsupported(instance, "fmi3SetIntervalDecimal");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetIntervalFraction");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return unsupported(instance, "fmi3SetShiftDecimal");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetShiftFraction");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return unsupported(instance, "fmi3EvaluateDiscreteStates");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    (void)discreteStatesNeedUpdate; (void)terminateSimulation; (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged; (void)nextEventTimeDefined; (void)nextEventTime;
    return unsupported(instance, "fmi3UpdateDiscreteStates");
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterContinuousTimeMode");
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return unsupported(instance, "fmi3CompletedIntegratorStep");
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    (void)time;
    return unsupported(instance, "fmi3SetTime");
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    return unsupported(instance, "fmi3SetContinuousStates");
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    (void)derivatives; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetContinuousStateDerivatives");
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    (void)eventIndicators; (void)nEventIndicators;
    return unsupported(instance, "fmi3GetEventIndicators");
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetContinuousStates");
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    (void)nominals; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetNominalsOfContinuousStates");
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    (void)nEventIndicators;
    return unsupported(instance, "fmi3GetNumberOfEventIndicators");
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    (void)nContinuousStates;
    return unsupported(instance, "fmi3GetNumberOfContinuousStates");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetOutputDerivatives");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    ENTER("fmi3DoStep");
    fmi3Boolean event = fmi3False, terminate = fmi3False, early = fmi3False;     /* rule 6 */
    fmi3Float64 last = currentCommunicationPoint;
    fmi3Status status = inner.DoStep(g->c, currentCommunicationPoint, communicationStepSize,
                                     noSetFMUStatePriorToCurrentPoint, &event, &terminate, &early, &last);
    if (eventHandlingNeeded) *eventHandlingNeeded = event;
    if (terminateSimulation) *terminateSimulation = terminate;
    if (earlyReturn) *earlyReturn = early;
    if (lastSuccessfulTime) *lastSuccessfulTime = last;
    return finish(g, status);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return unsupported(instance, "fmi3ActivateModelPartition");
}
