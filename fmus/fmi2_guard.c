/* fmi2_guard.c: the FMI 2.0 entry points of our FMUs, in front of pythonfmu 0.7's library.
 *
 * Why (docs/design.md section 5, "Errors"): pythonfmu 0.7 gives a Python slave no way to return
 * fmi2Error (every Python exception becomes fmi2Fatal, and fmi2FreeInstance after it releases
 * Python objects twice and crashes the host), and it drops every log message, errors included,
 * unless the host switched debug logging on. This small library is the FMU's binary; it loads
 * pythonfmu's unchanged library (binaries/linux64/<id>.pythonfmu.so, loaded privately) and
 * forwards every call to it, adding three rules:
 *
 *  1. a call returns the worst status among pythonfmu's own status and the messages the FMU
 *     logged during it (warning, discard or error): our Python slaves never raise; they log
 *     the problem with its FMI status and return, and the host sees that status;
 *  2. messages with status warning or worse always reach the host's logger; lower ones
 *     (debug, ok) only when the host switched debug logging on (fmi2Instantiate's loggingOn or
 *     fmi2SetDebugLogging, with its categories);
 *  3. after fmi2Fatal the pythonfmu instance is never called again, and fmi2FreeInstance frees
 *     only this wrapper: leaking the broken instance is safe, releasing it is not;
 *  4. at process exit pythonfmu's interpreter state is released once, before pythonfmu's own
 *     static destructors run: pythonfmu 0.7 destroys its static shared_ptr<PyState> at exit and
 *     then resets it again in its library destructor (finalizePythonInterpreter from
 *     onLibraryUnload), a double release that corrupts the heap at exit now and then (seen with
 *     valgrind: "Invalid read ... in finalizePythonInterpreter"). An atexit handler registered
 *     after loading the library runs before that library's static destructors and calls
 *     finalizePythonInterpreter first; the later calls then find an empty pointer.
 *
 * Our own code; it needs only the FMI 2.0 headers (shipped with fmpy) and the C library.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "guard_common.h"

#define INNER_SUFFIX ".pythonfmu.so"

typedef struct {
    fmi2InstantiateTYPE *Instantiate;
    fmi2FreeInstanceTYPE *FreeInstance;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInitializationMode;
    fmi2ExitInitializationModeTYPE *ExitInitializationMode;
    fmi2TerminateTYPE *Terminate;
    fmi2ResetTYPE *Reset;
    fmi2GetRealTYPE *GetReal;
    fmi2GetIntegerTYPE *GetInteger;
    fmi2GetBooleanTYPE *GetBoolean;
    fmi2GetStringTYPE *GetString;
    fmi2SetRealTYPE *SetReal;
    fmi2SetIntegerTYPE *SetInteger;
    fmi2SetBooleanTYPE *SetBoolean;
    fmi2SetStringTYPE *SetString;
    fmi2GetFMUstateTYPE *GetFMUstate;
    fmi2SetFMUstateTYPE *SetFMUstate;
    fmi2FreeFMUstateTYPE *FreeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *SerializedFMUstateSize;
    fmi2SerializeFMUstateTYPE *SerializeFMUstate;
    fmi2DeSerializeFMUstateTYPE *DeSerializeFMUstate;
    fmi2GetDirectionalDerivativeTYPE *GetDirectionalDerivative;
    fmi2SetRealInputDerivativesTYPE *SetRealInputDerivatives;
    fmi2GetRealOutputDerivativesTYPE *GetRealOutputDerivatives;
    fmi2DoStepTYPE *DoStep;
    fmi2CancelStepTYPE *CancelStep;
    fmi2GetStatusTYPE *GetStatus;
    fmi2GetRealStatusTYPE *GetRealStatus;
    fmi2GetIntegerStatusTYPE *GetIntegerStatus;
    fmi2GetBooleanStatusTYPE *GetBooleanStatus;
    fmi2GetStringStatusTYPE *GetStringStatus;
} Inner;

typedef struct {
    fmi2Component c;                 /* pythonfmu's instance */
    fmi2CallbackFunctions host;      /* the host's callbacks */
    fmi2CallbackFunctions mine;      /* given to pythonfmu: our logger, this struct as environment */
    char *name;
    fmi2Status worst;                /* worst status logged during the current call */
    int fatal;                       /* pythonfmu returned fmi2Fatal: never call it again */
    int debug;                       /* the host's debug-logging switch */
    GuardCategories categories;      /* the host's debug-logging categories */
} Guard;

static Inner inner;
static void (*inner_finalize)(void);

static void release_python_state_at_exit(void) {
    if (inner_finalize) inner_finalize();
}
static char load_error[1024];
static pthread_once_t load_once = PTHREAD_ONCE_INIT;

static void load_inner(void) {
    char path[4096];
    void *lib = guard_open_inner("fmi2_guard", INNER_SUFFIX, path, sizeof path, load_error, sizeof load_error);
    if (!lib) return;
    int missing = 0;
#define LOAD(f) inner.f = (fmi2##f##TYPE *)guard_symbol(lib, "fmi2" #f, &missing)
    LOAD(Instantiate); LOAD(FreeInstance); LOAD(SetupExperiment); LOAD(EnterInitializationMode);
    LOAD(ExitInitializationMode); LOAD(Terminate); LOAD(Reset); LOAD(GetReal); LOAD(GetInteger);
    LOAD(GetBoolean); LOAD(GetString); LOAD(SetReal); LOAD(SetInteger); LOAD(SetBoolean); LOAD(SetString);
    LOAD(GetFMUstate); LOAD(SetFMUstate); LOAD(FreeFMUstate); LOAD(SerializedFMUstateSize);
    LOAD(SerializeFMUstate); LOAD(DeSerializeFMUstate); LOAD(GetDirectionalDerivative);
    LOAD(SetRealInputDerivatives); LOAD(GetRealOutputDerivatives); LOAD(DoStep); LOAD(CancelStep);
    LOAD(GetStatus); LOAD(GetRealStatus); LOAD(GetIntegerStatus); LOAD(GetBooleanStatus); LOAD(GetStringStatus);
#undef LOAD
    if (missing) {
        snprintf(load_error, sizeof load_error, "fmi2_guard: %s lacks an FMI 2.0 function", path);
        inner.Instantiate = NULL;
        return;
    }
    inner_finalize = (void (*)(void))dlsym(lib, "finalizePythonInterpreter");   /* rule 4 */
    if (inner_finalize) atexit(release_python_state_at_exit);
}

/* The message is the logger's printf format: a text without '%' is its own format (readable
 * also by hosts that do not format); any other goes through "%s". */
static void emit(const Guard *g, fmi2Status status, fmi2String category, const char *message) {
    if (!g->host.logger) return;
    if (strchr(message, '%'))
        g->host.logger(g->host.componentEnvironment, g->name, status, category, "%s", message);
    else
        g->host.logger(g->host.componentEnvironment, g->name, status, category, message);
}

/* pythonfmu passes its finished text as the format argument, with no arguments: forwarded as text. */
static void guard_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                         fmi2String category, fmi2String message, ...) {
    Guard *g = (Guard *)env;
    (void)name;
    if (status >= fmi2Warning && status <= fmi2Error && status > g->worst) g->worst = status;
    if (status >= fmi2Warning || (g->debug && guard_category_enabled(&g->categories, category)))
        emit(g, status, category, message ? message : "");
}

static fmi2Status finish(Guard *g, fmi2Status status) {
    if (status == fmi2Fatal) {
        g->fatal = 1;
        return status;
    }
    if (status == fmi2Pending) return status;
    return g->worst > status ? g->worst : status;
}

static fmi2Status refuse(Guard *g, const char *call) {
    char text[256];
    snprintf(text, sizeof text, "%s refused: the instance is unusable after an earlier fmi2Fatal", call);
    emit(g, fmi2Fatal, "logStatusFatal", text);
    return fmi2Fatal;
}

#define ENTER(call)                                     \
    Guard *g = (Guard *)c;                              \
    if (!g) return fmi2Error;                           \
    if (g->fatal) return refuse(g, call);               \
    g->worst = fmi2OK

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    if (!functions || !instanceName) return NULL;
    Guard *g = calloc(1, sizeof *g);
    if (!g) return NULL;
    g->host = *functions;
    g->mine = *functions;
    g->mine.logger = guard_logger;
    g->mine.componentEnvironment = g;
    g->debug = loggingOn ? 1 : 0;
    g->name = strdup(instanceName);
    pthread_once(&load_once, load_inner);
    if (!inner.Instantiate || !g->name) {
        emit(g, fmi2Fatal, "logStatusFatal", load_error[0] ? load_error : "fmi2_guard: out of memory");
        free(g->name);
        free(g);
        return NULL;
    }
    /* pythonfmu filters by debug logging itself: keep it on, filter here (rule 2) */
    g->c = inner.Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, &g->mine, visible, fmi2True);
    if (!g->c) {
        free(g->name);
        free(g);
        return NULL;
    }
    return g;
}

void fmi2FreeInstance(fmi2Component c) {
    Guard *g = (Guard *)c;
    if (!g) return;
    if (!g->fatal) inner.FreeInstance(g->c);          /* rule 3: a fatal instance is leaked */
    guard_free_categories(&g->categories);
    free(g->name);
    free(g);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    Guard *g = (Guard *)c;
    if (!g) return fmi2Error;
    g->debug = loggingOn ? 1 : 0;
    if (!guard_set_categories(&g->categories, nCategories, categories)) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    ENTER("fmi2SetupExperiment");
    return finish(g, inner.SetupExperiment(g->c, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime));
}

#define FORWARD0(name)                                  \
    fmi2Status fmi2##name(fmi2Component c) {            \
        ENTER("fmi2" #name);                            \
        return finish(g, inner.name(g->c));             \
    }
FORWARD0(EnterInitializationMode)
FORWARD0(ExitInitializationMode)
FORWARD0(Terminate)
FORWARD0(Reset)
FORWARD0(CancelStep)

#define FORWARD_VALUES(name, qual, type)                                                        \
    fmi2Status fmi2##name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, qual type value[]) { \
        ENTER("fmi2" #name);                                                                   \
        return finish(g, inner.name(g->c, vr, nvr, value));                                    \
    }
FORWARD_VALUES(GetReal, , fmi2Real)
FORWARD_VALUES(GetInteger, , fmi2Integer)
FORWARD_VALUES(GetBoolean, , fmi2Boolean)
FORWARD_VALUES(GetString, , fmi2String)
FORWARD_VALUES(SetReal, const, fmi2Real)
FORWARD_VALUES(SetInteger, const, fmi2Integer)
FORWARD_VALUES(SetBoolean, const, fmi2Boolean)
FORWARD_VALUES(SetString, const, fmi2String)

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    ENTER("fmi2GetFMUstate");
    return finish(g, inner.GetFMUstate(g->c, state));
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    ENTER("fmi2SetFMUstate");
    return finish(g, inner.SetFMUstate(g->c, state));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    ENTER("fmi2FreeFMUstate");
    return finish(g, inner.FreeFMUstate(g->c, state));
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    ENTER("fmi2SerializedFMUstateSize");
    return finish(g, inner.SerializedFMUstateSize(g->c, state, size));
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    ENTER("fmi2SerializeFMUstate");
    return finish(g, inner.SerializeFMUstate(g->c, state, bytes, size));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state) {
    ENTER("fmi2DeSerializeFMUstate");
    return finish(g, inner.DeSerializeFMUstate(g->c, bytes, size, state));
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    ENTER("fmi2GetDirectionalDerivative");
    return finish(g, inner.GetDirectionalDerivative(g->c, vUnknown_ref, nUnknown, vKnown_ref, nKnown, dvKnown,
                                                    dvUnknown));
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    ENTER("fmi2SetRealInputDerivatives");
    return finish(g, inner.SetRealInputDerivatives(g->c, vr, nvr, order, value));
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    ENTER("fmi2GetRealOutputDerivatives");
    return finish(g, inner.GetRealOutputDerivatives(g->c, vr, nvr, order, value));
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    ENTER("fmi2DoStep");
    return finish(g, inner.DoStep(g->c, currentCommunicationPoint, communicationStepSize,
                                  noSetFMUStatePriorToCurrentPoint));
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    ENTER("fmi2GetStatus");
    return finish(g, inner.GetStatus(g->c, s, value));
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    ENTER("fmi2GetRealStatus");
    return finish(g, inner.GetRealStatus(g->c, s, value));
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    ENTER("fmi2GetIntegerStatus");
    return finish(g, inner.GetIntegerStatus(g->c, s, value));
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    ENTER("fmi2GetBooleanStatus");
    return finish(g, inner.GetBooleanStatus(g->c, s, value));
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    ENTER("fmi2GetStringStatus");
    return finish(g, inner.GetStringStatus(g->c, s, value));
}
