/* guard_common.h: what fmi2_guard.c and fmi3_guard.c share (docs/design.md section 5):
 * loading pythonfmu's library from beside our own, and the host's debug-logging categories.
 * Header-only (static functions): each guard is one translation unit, compiled on its own. */
#ifndef EPPO_GUARD_COMMON_H
#define EPPO_GUARD_COMMON_H

#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static void *guard_symbol(void *lib, const char *name, int *missing) {
    void *f = dlsym(lib, name);
    if (!f) *missing = 1;
    return f;
}

static void guard_locate_self(void) { }

/* dlopen (privately) the library named like our own with ".so" replaced by `suffix`; on failure
 * NULL, with the reason (prefixed by `tag`) in `error`. `path` receives the library's path. */
static void *guard_open_inner(const char *tag, const char *suffix, char *path, size_t path_size,
                              char *error, size_t error_size) {
    Dl_info info;
    if (!dladdr((void *)&guard_locate_self, &info) || !info.dli_fname) {
        snprintf(error, error_size, "%s: cannot locate its own library", tag);
        return NULL;
    }
    size_t n = strlen(info.dli_fname);
    if (n < 3 || strcmp(info.dli_fname + n - 3, ".so") != 0 || n - 3 + strlen(suffix) + 1 > path_size) {
        snprintf(error, error_size, "%s: unexpected library name %s", tag, info.dli_fname);
        return NULL;
    }
    memcpy(path, info.dli_fname, n - 3);
    strcpy(path + n - 3, suffix);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) snprintf(error, error_size, "%s: cannot load %s: %s", tag, path, dlerror());
    return lib;
}

/* The host's categories: none given means every category. */
typedef struct {
    size_t n;
    char **names;
} GuardCategories;

static int guard_category_enabled(const GuardCategories *cats, const char *category) {
    if (cats->n == 0) return 1;
    for (size_t i = 0; i < cats->n; i++)
        if (category && strcmp(cats->names[i], category) == 0) return 1;
    return 0;
}

static void guard_free_categories(GuardCategories *cats) {
    for (size_t i = 0; i < cats->n; i++) free(cats->names[i]);
    free(cats->names);
    cats->names = NULL;
    cats->n = 0;
}

/* Replace the categories by `names[0..count)`; 0 when out of memory. */
static int guard_set_categories(GuardCategories *cats, size_t count, const char *const names[]) {
    guard_free_categories(cats);
    if (count == 0 || !names) return 1;
    cats->names = calloc(count, sizeof *cats->names);
    if (!cats->names) return 0;
    for (size_t i = 0; i < count; i++)
        if (names[i]) cats->names[cats->n++] = strdup(names[i]);
    return 1;
}

#endif
