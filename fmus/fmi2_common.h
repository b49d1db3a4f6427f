/* What every FMU source of ours does the same way at fmi2Instantiate: the GUID check
 * against the one compiled in (config.h's MODEL_GUID) and a copy of the instance name
 * (the caller's string may be freed once fmi2Instantiate returns); and log messages
 * formatted here, so that a logger that does not expand printf arguments (ctypes
 * callbacks, fmpy's) still reads the whole message. */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* the message, formatted, with '%' doubled: it is passed as the logger's format */
static void log_formatted(const fmi2CallbackFunctions *cb, const char *instance,
                          fmi2Status st, const char *category, const char *fmt, ...) {
    if (!cb || !cb->logger) return;
    char text[400], escaped[800];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    size_t j = 0;
    for (size_t i = 0; text[i] && j + 2 < sizeof escaped; i++) {
        if (text[i] == '%') escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = 0;
    cb->logger(cb->componentEnvironment, instance, st, category, escaped);
}

static int guid_matches(fmi2String name, fmi2String guid, const fmi2CallbackFunctions *cb) {
    if (!guid || strcmp(guid, MODEL_GUID) == 0) return 1;
    log_formatted(cb, name, fmi2Error, "error", "GUID %s does not match this binary", guid);
    return 0;
}

static char *copy_name(fmi2String name) {
    const char *given = name ? name : "";
    char *copy = (char *)malloc(strlen(given) + 1);
    if (copy) strcpy(copy, given);
    return copy;
}
