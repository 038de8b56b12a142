/* The FMI 2.0 API, implemented once for every corpet_cosim plant model.
 *
 * Co-Simulation: fmi2DoStep integrates the model over the communication step with
 * the classical fourth-order Runge-Kutta method, splitting the step into
 * ceil(h / maxStep) equal sub-steps (maxStep is the parameter `internalMaxStep`,
 * default 1e-3 s). Inputs are held constant over a step (zero-order hold), so the
 * local error per sub-step is O(maxStep^5) and, for the project's models and
 * communication steps of up to a few seconds, the global error stays below 1e-8.
 *
 * Model Exchange: states, derivatives, time and inputs are exposed as the
 * standard requires; the importer integrates. There are no event indicators.
 *
 * Several instances may live in one process: all state is in the instance.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model.h"

typedef enum { PHASE_INSTANTIATED, PHASE_INITIALIZATION, PHASE_RUNNING, PHASE_TERMINATED } Phase;

typedef struct {
    double *r;         /* real variables by value reference */
    double time;
    double max_step;
} Snapshot;

typedef struct {
    Snapshot s;
    fmi2Type type;
    Phase phase;
    char *name;
    const fmi2CallbackFunctions *cb;
    fmi2Boolean logging;
} Instance;

static void log_message(Instance *inst, fmi2Status status, const char *category, const char *fmt, ...) {
    char buffer[512];
    va_list args;
    if (!inst || !inst->cb || !inst->cb->logger) return;
    if (status == fmi2OK && !inst->logging) return;
    va_start(args, fmt);
    vsnprintf(buffer, sizeof buffer, fmt, args);
    va_end(args);
    inst->cb->logger(inst->cb->componentEnvironment, inst->name, status, category, "%s", buffer);
}

static fmi2Status fail(Instance *inst, const char *fmt, const char *what) {
    log_message(inst, fmi2Error, "logStatusError", fmt, what);
    return fmi2Error;
}

static int valid_vr(fmi2ValueReference vr) { return vr < model_n_reals || vr == CORE_VR_MAX_STEP; }

static double *real_slot(Instance *inst, fmi2ValueReference vr) {
    return vr == CORE_VR_MAX_STEP ? &inst->s.max_step : &inst->s.r[vr];
}

static void load_states(const Instance *inst, double *x) {
    for (size_t k = 0; k < model_n_states; k++) x[k] = inst->s.r[model_state_vr[k]];
}

static void store_states(Instance *inst, const double *x) {
    for (size_t k = 0; k < model_n_states; k++) inst->s.r[model_state_vr[k]] = x[k];
}

/* Evaluate the derivatives at the stored states and store them in their slots. */
static int update_derivatives(Instance *inst) {
    double x[CORE_MAX_STATES], dx[CORE_MAX_STATES];
    int rc;
    load_states(inst, x);
    rc = model_derivatives(inst->s.time, inst->s.r, x, dx);
    if (rc != 0) return rc;
    for (size_t k = 0; k < model_n_states; k++) inst->s.r[model_derivative_vr[k]] = dx[k];
    return 0;
}

/* One classical RK4 step of length h from (t, x), x updated in place; returns the model's code. */
static int rk4_step(const double *r, double t, double *x, double h) {
    const size_t n = model_n_states;
    double k1[CORE_MAX_STATES], k2[CORE_MAX_STATES], k3[CORE_MAX_STATES], k4[CORE_MAX_STATES];
    double y[CORE_MAX_STATES];
    size_t k;
    int rc;
    if ((rc = model_derivatives(t, r, x, k1)) != 0) return rc;
    for (k = 0; k < n; k++) y[k] = x[k] + 0.5 * h * k1[k];
    if ((rc = model_derivatives(t + 0.5 * h, r, y, k2)) != 0) return rc;
    for (k = 0; k < n; k++) y[k] = x[k] + 0.5 * h * k2[k];
    if ((rc = model_derivatives(t + 0.5 * h, r, y, k3)) != 0) return rc;
    for (k = 0; k < n; k++) y[k] = x[k] + h * k3[k];
    if ((rc = model_derivatives(t + h, r, y, k4)) != 0) return rc;
    for (k = 0; k < n; k++) x[k] += h / 6.0 * (k1[k] + 2.0 * k2[k] + 2.0 * k3[k] + k4[k]);
    return 0;
}

/* The status a model's return code maps to (1: discard, other non-zero: error). */
static fmi2Status model_status(Instance *inst, int rc, const char *where) {
    fmi2Status status = rc == 1 ? fmi2Discard : fmi2Error;
    log_message(inst, status, "logStatusError", "%s: the model could not be evaluated at t = %g", where,
                inst->s.time);
    return status;
}

/* ---------------------------------------------------------------- common API */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)nCategories;
    (void)categories;
    if (!c) return fmi2Error;
    ((Instance *)c)->logging = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance *inst;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || model_n_states > CORE_MAX_STATES) return NULL;
    if (!fmuGUID || strcmp(fmuGUID, model_guid) != 0) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                              "GUID mismatch: expected %s", model_guid);
        return NULL;
    }
    inst = (Instance *)calloc(1, sizeof(Instance));
    if (!inst) return NULL;
    inst->s.r = (double *)calloc(model_n_reals, sizeof(double));
    inst->name = (char *)malloc(strlen(instanceName ? instanceName : "") + 1);
    if (!inst->s.r || !inst->name) {
        free(inst->s.r);
        free(inst->name);
        free(inst);
        return NULL;
    }
    strcpy(inst->name, instanceName ? instanceName : "");
    memcpy(inst->s.r, model_start, model_n_reals * sizeof(double));
    inst->s.max_step = CORE_DEFAULT_MAX_STEP;
    inst->type = fmuType;
    inst->cb = functions;
    inst->logging = loggingOn;
    inst->phase = PHASE_INSTANTIATED;
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!inst) return;
    free(inst->s.r);
    free(inst->name);
    free(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (!c) return fmi2Error;
    ((Instance *)c)->s.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!inst) return fmi2Error;
    if (!(inst->s.max_step > 0.0) || !isfinite(inst->s.max_step))
        return fail(inst, "internalMaxStep must be positive and finite, got %s", "a non-positive value");
    inst->phase = PHASE_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!inst) return fmi2Error;
    int rc = update_derivatives(inst);
    if (rc) return model_status(inst, rc, "fmi2ExitInitializationMode");
    inst->phase = PHASE_RUNNING;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    if (!c) return fmi2Error;
    ((Instance *)c)->phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!inst) return fmi2Error;
    memcpy(inst->s.r, model_start, model_n_reals * sizeof(double));
    inst->s.max_step = CORE_DEFAULT_MAX_STEP;
    inst->s.time = 0.0;
    inst->phase = PHASE_INSTANTIATED;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    if (!inst) return fmi2Error;
    for (size_t k = 0; k < nvr; k++) {
        if (!valid_vr(vr[k])) return fail(inst, "fmi2GetReal: %s", "unknown value reference");
        value[k] = *real_slot(inst, vr[k]);
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    if (!inst) return fmi2Error;
    for (size_t k = 0; k < nvr; k++) {
        if (!valid_vr(vr[k])) return fail(inst, "fmi2SetReal: %s", "unknown value reference");
        *real_slot(inst, vr[k]) = value[k];
    }
    return fmi2OK;
}

static fmi2Status no_variables(fmi2Component c, size_t nvr) {
    if (!c) return fmi2Error;
    return nvr == 0 ? fmi2OK : fail((Instance *)c, "%s", "this model has only Real variables");
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    (void)vr;
    (void)value;
    return no_variables(c, nvr);
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    (void)vr;
    (void)value;
    return no_variables(c, nvr);
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)vr;
    (void)value;
    return no_variables(c, nvr);
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    (void)vr;
    (void)value;
    return no_variables(c, nvr);
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    (void)vr;
    (void)value;
    return no_variables(c, nvr);
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)vr;
    (void)value;
    return no_variables(c, nvr);
}

/* ------------------------------------------------------------- FMU state */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Instance *inst = (Instance *)c;
    Snapshot *snap;
    if (!inst || !FMUstate) return fmi2Error;
    snap = (Snapshot *)*FMUstate;
    if (!snap) {
        snap = (Snapshot *)calloc(1, sizeof(Snapshot));
        if (!snap) return fmi2Error;
        snap->r = (double *)calloc(model_n_reals, sizeof(double));
        if (!snap->r) {
            free(snap);
            return fmi2Error;
        }
    }
    memcpy(snap->r, inst->s.r, model_n_reals * sizeof(double));
    snap->time = inst->s.time;
    snap->max_step = inst->s.max_step;
    *FMUstate = snap;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    Instance *inst = (Instance *)c;
    const Snapshot *snap = (const Snapshot *)FMUstate;
    if (!inst || !snap) return fmi2Error;
    memcpy(inst->s.r, snap->r, model_n_reals * sizeof(double));
    inst->s.time = snap->time;
    inst->s.max_step = snap->max_step;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Snapshot *snap;
    if (!c || !FMUstate) return fmi2Error;
    snap = (Snapshot *)*FMUstate;
    if (snap) {
        free(snap->r);
        free(snap);
    }
    *FMUstate = NULL;
    return fmi2OK;
}

static size_t serialized_size(void) { return (model_n_reals + 2) * sizeof(double); }

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)FMUstate;
    if (!c || !size) return fmi2Error;
    *size = serialized_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    const Snapshot *snap = (const Snapshot *)FMUstate;
    if (!c || !snap || size < serialized_size()) return fmi2Error;
    memcpy(serializedState, snap->r, model_n_reals * sizeof(double));
    memcpy(serializedState + model_n_reals * sizeof(double), &snap->time, sizeof(double));
    memcpy(serializedState + (model_n_reals + 1) * sizeof(double), &snap->max_step, sizeof(double));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    Snapshot *snap;
    if (!c || !FMUstate || size < serialized_size()) return fmi2Error;
    if (fmi2GetFMUstate(c, FMUstate) != fmi2OK) return fmi2Error;
    snap = (Snapshot *)*FMUstate;
    memcpy(snap->r, serializedState, model_n_reals * sizeof(double));
    memcpy(&snap->time, serializedState + model_n_reals * sizeof(double), sizeof(double));
    memcpy(&snap->max_step, serializedState + (model_n_reals + 1) * sizeof(double), sizeof(double));
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return fail((Instance *)c, "%s", "directional derivatives are not provided");
}

/* --------------------------------------------------------- Model Exchange */

fmi2Status fmi2EnterEventMode(fmi2Component c) { return c ? fmi2OK : fmi2Error; }

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    if (!c || !info) return fmi2Error;
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { return c ? fmi2OK : fmi2Error; }

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!c || !enterEventMode || !terminateSimulation) return fmi2Error;
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    if (!c) return fmi2Error;
    ((Instance *)c)->s.time = time;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    Instance *inst = (Instance *)c;
    if (!inst || nx != model_n_states) return fmi2Error;
    store_states(inst, x);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    Instance *inst = (Instance *)c;
    if (!inst || nx != model_n_states) return fmi2Error;
    int rc = update_derivatives(inst);
    if (rc) return model_status(inst, rc, "fmi2GetDerivatives");
    for (size_t k = 0; k < nx; k++) derivatives[k] = inst->s.r[model_derivative_vr[k]];
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    (void)eventIndicators;
    return (c && ni == 0) ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    Instance *inst = (Instance *)c;
    if (!inst || nx != model_n_states) return fmi2Error;
    load_states(inst, x);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    if (!c || nx != model_n_states) return fmi2Error;
    for (size_t k = 0; k < nx; k++) x_nominal[k] = 1.0;
    return fmi2OK;
}

/* ------------------------------------------------------------ Co-Simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr;
    (void)order;
    (void)value;
    return nvr == 0 ? fmi2OK : fail((Instance *)c, "%s", "input derivatives are not supported");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr;
    (void)order;
    (void)value;
    return nvr == 0 ? fmi2OK : fail((Instance *)c, "%s", "output derivatives are not supported");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *inst = (Instance *)c;
    double x[CORE_MAX_STATES];
    double n_sub, h;
    long k, n;
    int rc;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!inst) return fmi2Error;
    if (inst->phase != PHASE_RUNNING) return fail(inst, "fmi2DoStep: %s", "not in step mode");
    if (communicationStepSize < 0.0 || !isfinite(communicationStepSize))
        return fail(inst, "fmi2DoStep: %s", "the communication step size must be finite and >= 0");
    n_sub = ceil(communicationStepSize / inst->s.max_step - 1e-9);
    if (n_sub < 1.0) n_sub = 1.0;
    if (n_sub > 1.0e9) return fail(inst, "fmi2DoStep: %s", "communication step too large for internalMaxStep");
    n = (long)n_sub;
    h = communicationStepSize / (double)n;
    load_states(inst, x);
    if (communicationStepSize > 0.0) {
        for (k = 0; k < n; k++) {
            rc = rk4_step(inst->s.r, currentCommunicationPoint + (double)k * h, x, h);
            if (rc) return model_status(inst, rc, "fmi2DoStep");
        }
    }
    store_states(inst, x);
    inst->s.time = currentCommunicationPoint + communicationStepSize;
    rc = update_derivatives(inst);
    if (rc) return model_status(inst, rc, "fmi2DoStep");
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    (void)c;
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s;
    if (!c || !value) return fmi2Error;
    *value = fmi2OK;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    if (!c || !value) return fmi2Error;
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = ((Instance *)c)->s.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}
