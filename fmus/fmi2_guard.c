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
 *  5. fmi2GetReal, fmi2SetReal, fmi2DoStep (and fmi2GetInteger) call our Python slave directly when it offers
 *     itself (guard_python.h): the same Python methods pythonfmu calls, without its per-value
 *     costs. The guard then keeps what pythonfmu 0.7 keeps about the steps and answers
 *     fmi2GetRealStatus(fmi2LastSuccessfulTime) (NaN before the first step; t + h after a step
 *     done, t after one discarded) and fmi2GetBooleanStatus(fmi2Terminated) (true from the first
 *     discarded step on, also after fmi2Reset), as pythonfmu would.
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
#include "guard_python.h"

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
    GuardSlave py;                   /* rule 5: the slave's own methods, when it offered them */
    double last_successful_time;     /* rule 5: fmi2LastSuccessfulTime of the direct doSteps */
    int terminated;                  /* rule 5: a direct doStep was discarded */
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
    g->last_successful_time = 0.0 / 0.0;              /* NaN, as pythonfmu before the first step */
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
    gpy_claim(&g->py, g->name);
    return g;
}

void fmi2FreeInstance(fmi2Component c) {
    Guard *g = (Guard *)c;
    if (!g) return;
    gpy_detach(&g->py);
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
FORWARD0(CancelStep)

/* pythonfmu's Reset makes a new Python slave: the old one's methods are dropped first. */
fmi2Status fmi2Reset(fmi2Component c) {
    ENTER("fmi2Reset");
    gpy_detach(&g->py);
    fmi2Status status = inner.Reset(g->c);
    if (status != fmi2Fatal) gpy_claim(&g->py, g->name);
    return finish(g, status);
}

/* Rule 5 (guard_python.h). The slave's log queue goes to guard_logger as pythonfmu forwards it
 * (every message, its status and category; then the queue is emptied). The GIL is held. */
static void py_forward_log(Guard *g) {
    GuardPyObject *queue = g->py.log_queue;
    ssize_t n = gpy.List_Size(queue);
    for (ssize_t i = 0; i < n; i++) {
        GuardPyObject *msg = gpy.List_GetItem(queue, i);
        GuardPyObject *status = msg ? gpy.Object_GetAttrString(msg, "status") : NULL;
        GuardPyObject *text = msg ? gpy.Object_GetAttrString(msg, "msg") : NULL;
        GuardPyObject *category = msg ? gpy.Object_GetAttrString(msg, "category") : NULL;
        GuardPyObject *text_bytes = text ? gpy.Unicode_AsUTF8String(text) : NULL;
        GuardPyObject *category_bytes = category && category != gpy.None ? gpy.Unicode_AsUTF8String(category) : NULL;
        long level = status ? gpy.Long_AsLong(status) : (long)fmi2Error;
        const char *chars = text_bytes ? gpy.Bytes_AsString(text_bytes) : NULL;
        const char *cat = category_bytes ? gpy.Bytes_AsString(category_bytes) : NULL;
        if (gpy.Err_Occurred()) gpy.Err_Clear();
        guard_logger(g, g->name, (fmi2Status)level, cat ? cat : "", chars ? chars : "(unreadable log message)");
        if (category_bytes) gpy.DecRef(category_bytes);
        if (text_bytes) gpy.DecRef(text_bytes);
        if (category) gpy.DecRef(category);
        if (text) gpy.DecRef(text);
        if (status) gpy.DecRef(status);
    }
    if (n > 0) gpy.List_SetSlice(queue, 0, n, NULL);
    if (gpy.Err_Occurred()) gpy.Err_Clear();
}

/* A Python error in the direct path: cleared, logged as fmi2Error naming the call.
 * (py_get_real, py_set_real and py_do_step are not inlined: orchestrator/bench_callgrind.py
 * finds them by name.) */
static fmi2Status py_failed(Guard *g, const char *call, const char *what) {
    char text[512], message[700];
    if (gpy.Err_Occurred()) gpy_error_text(text, sizeof text);
    else snprintf(text, sizeof text, "out of memory");
    snprintf(message, sizeof message, "%s: %s: %s", call, what, text);
    emit(g, fmi2Error, "logStatusError", message);
    return fmi2Error;
}

__attribute__((noinline)) static fmi2Status py_get_real(Guard *g, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    int gil = gpy.GILState_Ensure();
    fmi2Status status = fmi2OK;
    GuardPyObject *vrs = gpy_vr_tuple(&g->py, vr, nvr);
    GuardPyObject *out = vrs ? gpy.Object_CallFunctionObjArgs(g->py.get_real, vrs, NULL) : NULL;
    if (!out) {
        status = py_failed(g, "fmi2GetReal", "the slave's get_real");
    } else {
        int tuples = g->py.tuples;
        ssize_t size = tuples ? gpy.Tuple_Size(out) : gpy.List_Size(out);
        if (size != (ssize_t)nvr) {
            status = py_failed(g, "fmi2GetReal", "get_real did not give one value per reference");
        } else {
            for (size_t i = 0; i < nvr; i++) {
                GuardPyObject *item = tuples ? gpy.Tuple_GetItem(out, (ssize_t)i) : gpy.List_GetItem(out, (ssize_t)i);
                double v = gpy.Float_AsDouble(item);
                if (v == -1.0 && gpy.Err_Occurred()) {
                    status = py_failed(g, "fmi2GetReal", "a value is not a number");
                    break;
                }
                value[i] = v;
            }
        }
        gpy.DecRef(out);
    }
    py_forward_log(g);
    gpy.GILState_Release(gil);
    return finish(g, status);
}

__attribute__((noinline)) static fmi2Status py_set_real(Guard *g, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    int gil = gpy.GILState_Ensure();
    fmi2Status status = fmi2OK;
    GuardPyObject *vrs = gpy_vr_tuple(&g->py, vr, nvr);
    GuardPyObject *values = vrs ? gpy.Tuple_New((ssize_t)nvr) : NULL;
    for (size_t i = 0; values && i < nvr; i++) {
        GuardPyObject *item = gpy.Float_FromDouble(value[i]);
        if (!item || gpy.Tuple_SetItem(values, (ssize_t)i, item) != 0) {
            gpy.DecRef(values);
            values = NULL;
        }
    }
    GuardPyObject *out = values ? gpy.Object_CallFunctionObjArgs(g->py.set_real, vrs, values, NULL) : NULL;
    if (!out) status = py_failed(g, "fmi2SetReal", "the slave's set_real");
    else gpy.DecRef(out);
    if (values) gpy.DecRef(values);
    py_forward_log(g);
    gpy.GILState_Release(gil);
    return finish(g, status);
}

/* fmi2GetInteger through the slave's get_integer (as pythonfmu: each value read as a C long). */
__attribute__((noinline)) static fmi2Status py_get_integer(Guard *g, const fmi2ValueReference vr[], size_t nvr,
                                                            fmi2Integer value[]) {
    int gil = gpy.GILState_Ensure();
    fmi2Status status = fmi2OK;
    GuardPyObject *vrs = gpy_vr_tuple(&g->py, vr, nvr);
    GuardPyObject *out = vrs ? gpy.Object_CallFunctionObjArgs(g->py.get_integer, vrs, NULL) : NULL;
    if (!out) {
        status = py_failed(g, "fmi2GetInteger", "the slave's get_integer");
    } else {
        if (gpy.List_Size(out) != (ssize_t)nvr) {
            status = py_failed(g, "fmi2GetInteger", "get_integer did not give one value per reference");
        } else {
            for (size_t i = 0; i < nvr; i++) {
                long v = gpy.Long_AsLong(gpy.List_GetItem(out, (ssize_t)i));
                if (v == -1 && gpy.Err_Occurred()) {
                    status = py_failed(g, "fmi2GetInteger", "a value is not an integer");
                    break;
                }
                value[i] = (fmi2Integer)v;
            }
        }
        gpy.DecRef(out);
    }
    py_forward_log(g);
    gpy.GILState_Release(gil);
    return finish(g, status);
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    ENTER("fmi2GetReal");
    if (g->py.get_real) return py_get_real(g, vr, nvr, value);
    return finish(g, inner.GetReal(g->c, vr, nvr, value));
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    ENTER("fmi2SetReal");
    if (g->py.set_real) return py_set_real(g, vr, nvr, value);
    return finish(g, inner.SetReal(g->c, vr, nvr, value));
}

#define FORWARD_VALUES(name, qual, type)                                                        \
    fmi2Status fmi2##name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, qual type value[]) { \
        ENTER("fmi2" #name);                                                                   \
        return finish(g, inner.name(g->c, vr, nvr, value));                                    \
    }
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    ENTER("fmi2GetInteger");
    if (g->py.get_integer) return py_get_integer(g, vr, nvr, value);
    return finish(g, inner.GetInteger(g->c, vr, nvr, value));
}
FORWARD_VALUES(GetBoolean, , fmi2Boolean)
FORWARD_VALUES(GetString, , fmi2String)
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

__attribute__((noinline)) static fmi2Status py_do_step(Guard *g, fmi2Real t, fmi2Real h) {
    int gil = gpy.GILState_Ensure();
    fmi2Status status = fmi2OK;
    GuardPyObject *pt = gpy.Float_FromDouble(t);
    GuardPyObject *ph = pt ? gpy.Float_FromDouble(h) : NULL;
    GuardPyObject *out = ph ? gpy.Object_CallFunctionObjArgs(g->py.do_step, pt, ph, NULL) : NULL;
    int done = out ? gpy.Object_IsTrue(out) : -1;
    if (done < 0) {
        status = py_failed(g, "fmi2DoStep", "the slave's do_step");
    } else if (done) {
        g->last_successful_time = t + h;
    } else {                                           /* pythonfmu: discard, terminated */
        g->last_successful_time = t;
        g->terminated = 1;
        status = fmi2Discard;
    }
    if (out) gpy.DecRef(out);
    if (ph) gpy.DecRef(ph);
    if (pt) gpy.DecRef(pt);
    py_forward_log(g);
    gpy.GILState_Release(gil);
    return finish(g, status);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    ENTER("fmi2DoStep");
    if (g->py.do_step) return py_do_step(g, currentCommunicationPoint, communicationStepSize);
    return finish(g, inner.DoStep(g->c, currentCommunicationPoint, communicationStepSize,
                                  noSetFMUStatePriorToCurrentPoint));
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    ENTER("fmi2GetStatus");
    return finish(g, inner.GetStatus(g->c, s, value));
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    ENTER("fmi2GetRealStatus");
    if (g->py.do_step && s == fmi2LastSuccessfulTime && value) {
        *value = g->last_successful_time;
        return fmi2OK;
    }
    return finish(g, inner.GetRealStatus(g->c, s, value));
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    ENTER("fmi2GetIntegerStatus");
    return finish(g, inner.GetIntegerStatus(g->c, s, value));
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    ENTER("fmi2GetBooleanStatus");
    if (g->py.do_step && s == fmi2Terminated && value) {
        *value = g->terminated ? fmi2True : fmi2False;
        return fmi2OK;
    }
    return finish(g, inner.GetBooleanStatus(g->c, s, value));
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    ENTER("fmi2GetStringStatus");
    return finish(g, inner.GetStringStatus(g->c, s, value));
}
