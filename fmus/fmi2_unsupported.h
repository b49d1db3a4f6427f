/* The FMI 2.0 co-simulation functions our FMUs do not support, shared by every FMU
 * source: each reports fmi2Error. Included at the end of a model's core file. */
/* not supported: integers, booleans, strings, FMU state, derivatives */
#define UNSUPPORTED(...) { (void)c; return fmi2Error; }
#ifndef HAS_INTEGERS   /* a model with Integer variables defines its own */
FMI2_Export fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                      fmi2Integer v[]) { (void)vr; (void)n; (void)v; UNSUPPORTED() }
#endif
FMI2_Export fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                      fmi2Boolean v[]) { (void)vr; (void)n; (void)v; UNSUPPORTED() }
FMI2_Export fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                     fmi2String v[]) { (void)vr; (void)n; (void)v; UNSUPPORTED() }
#ifndef HAS_INTEGERS
FMI2_Export fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                      const fmi2Integer v[]) { (void)vr; (void)n; (void)v; UNSUPPORTED() }
#endif
FMI2_Export fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                      const fmi2Boolean v[]) { (void)vr; (void)n; (void)v; UNSUPPORTED() }
FMI2_Export fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                     const fmi2String v[]) { (void)vr; (void)n; (void)v; UNSUPPORTED() }
FMI2_Export fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; UNSUPPORTED() }
FMI2_Export fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)s; UNSUPPORTED() }
FMI2_Export fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; UNSUPPORTED() }
FMI2_Export fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)s; (void)n; UNSUPPORTED() }
FMI2_Export fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[],
                                             size_t n) { (void)s; (void)b; (void)n; UNSUPPORTED() }
FMI2_Export fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n,
                                               fmi2FMUstate *s) { (void)s; (void)b; (void)n; UNSUPPORTED() }
FMI2_Export fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[],
                                                    size_t nu, const fmi2ValueReference z[],
                                                    size_t nz, const fmi2Real dv[], fmi2Real dz[]) {
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz; UNSUPPORTED() }
FMI2_Export fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                                   size_t n, const fmi2Integer o[],
                                                   const fmi2Real v[]) {
    (void)vr; (void)n; (void)o; (void)v; UNSUPPORTED() }
FMI2_Export fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                                    size_t n, const fmi2Integer o[], fmi2Real v[]) {
    (void)vr; (void)n; (void)o; (void)v; UNSUPPORTED() }
FMI2_Export fmi2Status fmi2CancelStep(fmi2Component c) { UNSUPPORTED() }
FMI2_Export fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) {
    (void)k; (void)v; UNSUPPORTED() }
FMI2_Export fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    (void)k; (void)v; UNSUPPORTED() }
FMI2_Export fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k,
                                            fmi2Integer *v) { (void)k; (void)v; UNSUPPORTED() }
FMI2_Export fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k,
                                            fmi2Boolean *v) { (void)k; (void)v; UNSUPPORTED() }
FMI2_Export fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k,
                                           fmi2String *v) { (void)k; (void)v; UNSUPPORTED() }
