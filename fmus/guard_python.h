/* guard_python.h: fmi2_guard.c's direct path to our Python slave for fmi2GetReal and fmi2SetReal
 * (docs/design.md section 11, "The FMI path").
 *
 * pythonfmu 0.7 builds, at every get or set, a new Python int per value reference and a float per
 * value with Py_BuildValue, looks the method up by its C name, and formats four attribute names
 * to read its log queue: about 16 000 instructions per call on the paper flight, six calls a step.
 * Our slaves (fmus/support.py, TableSlave) offer their get_real, set_real and do_step to this
 * library when it asks, right after pythonfmu created them (fmus.support.claim_for_guard); the
 * guard then calls them itself, with a tuple of value references kept from the previous call with
 * the same list, reads the result list as doubles, and forwards the slave's log queue to its own
 * logger exactly as pythonfmu does (every message, with its status and category). For doStep it
 * keeps what pythonfmu 0.7 keeps for fmi2GetRealStatus(fmi2LastSuccessfulTime) and
 * fmi2GetBooleanStatus(fmi2Terminated) (fmi2_guard.c, rule 5). Everything else still goes
 * through pythonfmu, and so does every call when the slave offers nothing (another slave class,
 * another Python), or when this process's Python lacks a function below.
 *
 * No Python header: the functions are looked up at run time in the process (pythonfmu's library
 * does not link libpython either; the host or the preloaded libpython provides it), and all of
 * them are in Python's stable ABI, so this needs no rebuild per Python version.
 * A Python error in the direct path (none is expected: the slaves catch their own) is cleared and
 * reported as fmi2Error with its text, through the guard's logger (rule 1).
 * Header-only (static functions), for fmi2_guard.c alone. */
#ifndef EPPO_GUARD_PYTHON_H
#define EPPO_GUARD_PYTHON_H

#include <dlfcn.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <sys/types.h>

typedef struct GuardPyObject GuardPyObject;     /* PyObject, opaque */

static struct {
    int ok;
    int (*GILState_Ensure)(void);
    void (*GILState_Release)(int);
    GuardPyObject *(*Tuple_New)(ssize_t);
    int (*Tuple_SetItem)(GuardPyObject *, ssize_t, GuardPyObject *);
    GuardPyObject *(*Tuple_GetItem)(GuardPyObject *, ssize_t);
    ssize_t (*Tuple_Size)(GuardPyObject *);
    GuardPyObject *(*Long_FromUnsignedLong)(unsigned long);
    long (*Long_AsLong)(GuardPyObject *);
    GuardPyObject *(*Float_FromDouble)(double);
    double (*Float_AsDouble)(GuardPyObject *);
    ssize_t (*List_Size)(GuardPyObject *);
    GuardPyObject *(*List_GetItem)(GuardPyObject *, ssize_t);
    int (*List_SetSlice)(GuardPyObject *, ssize_t, ssize_t, GuardPyObject *);
    GuardPyObject *(*Object_CallFunctionObjArgs)(GuardPyObject *, ...);
    GuardPyObject *(*Object_GetAttrString)(GuardPyObject *, const char *);
    GuardPyObject *(*Object_Str)(GuardPyObject *);
    int (*Object_IsTrue)(GuardPyObject *);
    GuardPyObject *(*Import_ImportModule)(const char *);
    GuardPyObject *(*Unicode_FromString)(const char *);
    GuardPyObject *(*Unicode_AsUTF8String)(GuardPyObject *);
    char *(*Bytes_AsString)(GuardPyObject *);
    GuardPyObject *(*Err_Occurred)(void);
    void (*Err_Clear)(void);
    void (*Err_Fetch)(GuardPyObject **, GuardPyObject **, GuardPyObject **);
    void (*IncRef)(GuardPyObject *);
    void (*DecRef)(GuardPyObject *);
    GuardPyObject *None;
} gpy;

static pthread_once_t gpy_once = PTHREAD_ONCE_INIT;

static void gpy_load(void) {
    int missing = 0;
#define PYF(field, name) *(void **)&gpy.field = guard_symbol(RTLD_DEFAULT, name, &missing)
    PYF(GILState_Ensure, "PyGILState_Ensure"); PYF(GILState_Release, "PyGILState_Release");
    PYF(Tuple_New, "PyTuple_New"); PYF(Tuple_SetItem, "PyTuple_SetItem"); PYF(Tuple_GetItem, "PyTuple_GetItem");
    PYF(Tuple_Size, "PyTuple_Size");
    PYF(Long_FromUnsignedLong, "PyLong_FromUnsignedLong"); PYF(Long_AsLong, "PyLong_AsLong");
    PYF(Float_FromDouble, "PyFloat_FromDouble"); PYF(Float_AsDouble, "PyFloat_AsDouble");
    PYF(List_Size, "PyList_Size"); PYF(List_GetItem, "PyList_GetItem"); PYF(List_SetSlice, "PyList_SetSlice");
    PYF(Object_CallFunctionObjArgs, "PyObject_CallFunctionObjArgs");
    PYF(Object_GetAttrString, "PyObject_GetAttrString"); PYF(Object_Str, "PyObject_Str");
    PYF(Object_IsTrue, "PyObject_IsTrue"); PYF(Import_ImportModule, "PyImport_ImportModule");
    PYF(Unicode_FromString, "PyUnicode_FromString"); PYF(Unicode_AsUTF8String, "PyUnicode_AsUTF8String");
    PYF(Bytes_AsString, "PyBytes_AsString");
    PYF(Err_Occurred, "PyErr_Occurred"); PYF(Err_Clear, "PyErr_Clear"); PYF(Err_Fetch, "PyErr_Fetch");
    PYF(IncRef, "Py_IncRef"); PYF(DecRef, "Py_DecRef");
    PYF(None, "_Py_NoneStruct");
#undef PYF
    gpy.ok = !missing;
}

/* One remembered list of value references and the tuple of Python ints made for it. */
typedef struct {
    size_t n;
    unsigned int *vr;
    GuardPyObject *tuple;
} GuardVrs;

#define GUARD_VR_SLOTS 4

/* What a claimed slave gives the guard (new references, dropped by gpy_detach); get_integer
 * only from a slave that offers it (fmi2GetInteger then takes the direct path too). */
typedef struct {
    GuardPyObject *get_real, *set_real, *do_step, *log_queue, *get_integer;
    int tuples;                     /* protocol 2: get_real gives a tuple (else a list) */
    GuardVrs vrs[GUARD_VR_SLOTS];
    unsigned next_slot;
} GuardSlave;

/* The tuple of Python ints for vr[0..n): the remembered one when the same list was used
 * recently (hosts pass the same lists at every step), else a new one that replaces the oldest.
 * A borrowed reference (owned by `s`); NULL with a Python error set when out of memory. */
static GuardPyObject *gpy_vr_tuple(GuardSlave *s, const unsigned int vr[], size_t n) {
    for (unsigned k = 0; k < GUARD_VR_SLOTS; k++) {
        GuardVrs *e = &s->vrs[k];
        if (e->tuple && e->n == n && (n == 0 || memcmp(e->vr, vr, n * sizeof *vr) == 0)) return e->tuple;
    }
    GuardPyObject *tuple = gpy.Tuple_New((ssize_t)n);
    if (!tuple) return NULL;
    for (size_t i = 0; i < n; i++) {
        GuardPyObject *item = gpy.Long_FromUnsignedLong(vr[i]);
        if (!item || gpy.Tuple_SetItem(tuple, (ssize_t)i, item) != 0) {
            gpy.DecRef(tuple);
            return NULL;
        }
    }
    unsigned int *copy = malloc(n ? n * sizeof *vr : 1);
    if (!copy) {                                /* usable now, just not remembered */
        gpy.DecRef(tuple);
        return NULL;
    }
    memcpy(copy, vr, n * sizeof *vr);
    GuardVrs *e = &s->vrs[s->next_slot++ % GUARD_VR_SLOTS];
    if (e->tuple) gpy.DecRef(e->tuple);
    free(e->vr);
    e->n = n, e->vr = copy, e->tuple = tuple;
    return tuple;
}

/* Drop what the slave gave (the GIL must be held). */
static void gpy_release(GuardSlave *s) {
    if (s->get_real) gpy.DecRef(s->get_real);
    if (s->set_real) gpy.DecRef(s->set_real);
    if (s->do_step) gpy.DecRef(s->do_step);
    if (s->log_queue) gpy.DecRef(s->log_queue);
    if (s->get_integer) gpy.DecRef(s->get_integer);
    for (unsigned k = 0; k < GUARD_VR_SLOTS; k++) {
        if (s->vrs[k].tuple) gpy.DecRef(s->vrs[k].tuple);
        free(s->vrs[k].vr);
    }
    memset(s, 0, sizeof *s);
}

/* The text of the pending Python error (cleared), into `text`. */
static void gpy_error_text(char *text, size_t size) {
    GuardPyObject *type = NULL, *value = NULL, *tb = NULL;
    gpy.Err_Fetch(&type, &value, &tb);
    snprintf(text, size, "(no text)");
    GuardPyObject *str = (value || type) ? gpy.Object_Str(value ? value : type) : NULL;
    GuardPyObject *bytes = str ? gpy.Unicode_AsUTF8String(str) : NULL;
    const char *chars = bytes ? gpy.Bytes_AsString(bytes) : NULL;
    if (chars) snprintf(text, size, "%s", chars);
    if (bytes) gpy.DecRef(bytes);
    if (str) gpy.DecRef(str);
    if (type) gpy.DecRef(type);
    if (value) gpy.DecRef(value);
    if (tb) gpy.DecRef(tb);
    gpy.Err_Clear();
}

/* Ask fmus.support for the slave this thread has just created (named `name`); 1 if it gave
 * its get_real, set_real, do_step and log queue (protocol 2: get_real gives a tuple, and get_integer
 * comes fifth; fmus.support.claim_for_guard).
 * Any problem: 0, nothing kept, no error left set. */
static int gpy_claim(GuardSlave *s, const char *name) {
    memset(s, 0, sizeof *s);
    pthread_once(&gpy_once, gpy_load);
    if (!gpy.ok) return 0;
    int gil = gpy.GILState_Ensure();
    int claimed = 0;
    GuardPyObject *module = gpy.Import_ImportModule("fmus.support");
    GuardPyObject *claim = module ? gpy.Object_GetAttrString(module, "claim_for_guard") : NULL;
    GuardPyObject *pyname = claim ? gpy.Unicode_FromString(name) : NULL;
    /* protocol 2: get_real gives a tuple, get_integer fifth (an fmus.support of before it takes
     * the name only, and gives protocol 1) */
    GuardPyObject *two = pyname ? gpy.Long_FromUnsignedLong(2) : NULL;
    GuardPyObject *got = two ? gpy.Object_CallFunctionObjArgs(claim, pyname, two, NULL) : NULL;
    if (two) gpy.DecRef(two);
    if (!got && pyname && gpy.Err_Occurred()) {
        gpy.Err_Clear();
        got = gpy.Object_CallFunctionObjArgs(claim, pyname, NULL);
    }
    ssize_t offered = got && got != gpy.None ? gpy.Tuple_Size(got) : -1;
    if (offered == 4 || offered == 5) {
        s->get_real = gpy.Tuple_GetItem(got, 0);
        s->set_real = gpy.Tuple_GetItem(got, 1);
        s->do_step = gpy.Tuple_GetItem(got, 2);
        s->log_queue = gpy.Tuple_GetItem(got, 3);
        if (s->get_real && s->set_real && s->do_step && s->log_queue && gpy.List_Size(s->log_queue) >= 0) {
            gpy.IncRef(s->get_real), gpy.IncRef(s->set_real), gpy.IncRef(s->do_step), gpy.IncRef(s->log_queue);
            claimed = 1;
            if (offered == 5) {
                s->get_integer = gpy.Tuple_GetItem(got, 4);
                if (s->get_integer) gpy.IncRef(s->get_integer);
                s->tuples = 1;
            }
        } else {
            s->get_real = s->set_real = s->do_step = s->log_queue = NULL;
        }
    }
    if (got) gpy.DecRef(got);
    if (pyname) gpy.DecRef(pyname);
    if (claim) gpy.DecRef(claim);
    if (module) gpy.DecRef(module);
    if (gpy.Err_Occurred()) gpy.Err_Clear();
    gpy.GILState_Release(gil);
    return claimed;
}

static void gpy_detach(GuardSlave *s) {
    if (!s->get_real) return;
    int gil = gpy.GILState_Ensure();
    gpy_release(s);
    gpy.GILState_Release(gil);
}

#endif
