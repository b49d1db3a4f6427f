/* fmi2GetTypesPlatform, fmi2GetVersion, fmi2SetDebugLogging (a no-op), fmi2Instantiate
 * and fmi2FreeInstance for a model whose instance type INSTANCE (a macro naming it) has
 * the fields `cb` (the callbacks) and `name` (a copy of the instance name), and whose
 * `static void defaults(INSTANCE *)` sets its parameters and state. Included after both. */

FMI2_Export const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
FMI2_Export const char *fmi2GetVersion(void) { return fmi2Version; }

FMI2_Export fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n,
                                           const fmi2String cats[]) {
    (void)c; (void)on; (void)n; (void)cats;
    return fmi2OK;
}

FMI2_Export fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                                          fmi2String location, const fmi2CallbackFunctions *cb,
                                          fmi2Boolean visible, fmi2Boolean logging) {
    (void)location; (void)visible; (void)logging;
    if (type != fmi2CoSimulation) return NULL;
    if (!guid_matches(name, guid, cb)) return NULL;
    INSTANCE *m = (INSTANCE *)calloc(1, sizeof(INSTANCE));
    if (!m) return NULL;
    m->name = copy_name(name);
    if (!m->name) { free(m); return NULL; }
    if (cb) m->cb = *cb;
    defaults(m);
    return m;
}

FMI2_Export void fmi2FreeInstance(fmi2Component c) {
    if (!c) return;
    free(((INSTANCE *)c)->name);
    free(c);
}
