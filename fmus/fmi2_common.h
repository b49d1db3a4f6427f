/* What every FMU source of ours does the same way at fmi2Instantiate: the GUID check
 * against the one compiled in (config.h's MODEL_GUID) and a copy of the instance name
 * (the caller's string may be freed once fmi2Instantiate returns). */
#include <stdlib.h>
#include <string.h>

static int guid_matches(fmi2String name, fmi2String guid, const fmi2CallbackFunctions *cb) {
    if (!guid || strcmp(guid, MODEL_GUID) == 0) return 1;
    if (cb && cb->logger)
        cb->logger(cb->componentEnvironment, name, fmi2Error, "error",
                   "GUID %s does not match this binary", guid);
    return 0;
}

static char *copy_name(fmi2String name) {
    const char *given = name ? name : "";
    char *copy = (char *)malloc(strlen(given) + 1);
    if (copy) strcpy(copy, given);
    return copy;
}
