/* The logger the master gives every FMU. fmi2CallbackLogger is printf-style and variadic,
 * which stable Rust cannot define: this shim formats the message with its arguments and
 * hands the finished text to the master (cosim_master_log, in instance.rs). */
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>

typedef void *fmi2ComponentEnvironment;
typedef const char *fmi2String;
typedef int fmi2Status;

/* fmi2CallbackFunctions as fmi2FunctionTypes.h declares it. */
typedef struct {
    void (*logger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

extern void cosim_master_log(fmi2ComponentEnvironment env, fmi2String instance,
                             fmi2Status status, fmi2String category, fmi2String message);

void cosim_master_logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                         fmi2String category, fmi2String format, ...) {
    char small[1024];
    va_list args;
    if (format == NULL) {
        cosim_master_log(env, instance, status, category, "");
        return;
    }
    va_start(args, format);
    int needed = vsnprintf(small, sizeof small, format, args);
    va_end(args);
    if (needed < 0) {
        /* Not a valid format: the text as it is. */
        cosim_master_log(env, instance, status, category, format);
        return;
    }
    if ((size_t)needed < sizeof small) {
        cosim_master_log(env, instance, status, category, small);
        return;
    }
    char *large = malloc((size_t)needed + 1);
    if (large == NULL) {
        cosim_master_log(env, instance, status, category, small); /* cut, but said */
        return;
    }
    va_start(args, format);
    vsnprintf(large, (size_t)needed + 1, format, args);
    va_end(args);
    cosim_master_log(env, instance, status, category, large);
    free(large);
}

/* For the layout test: the struct's size, then each field's offset. */
size_t cosim_master_callbacks_layout(size_t *out, size_t n) {
    size_t layout[6] = {
        sizeof(fmi2CallbackFunctions),
        offsetof(fmi2CallbackFunctions, logger),
        offsetof(fmi2CallbackFunctions, allocateMemory),
        offsetof(fmi2CallbackFunctions, freeMemory),
        offsetof(fmi2CallbackFunctions, stepFinished),
        offsetof(fmi2CallbackFunctions, componentEnvironment),
    };
    size_t i;
    for (i = 0; i < n && i < 6; i++) {
        out[i] = layout[i];
    }
    return i;
}
