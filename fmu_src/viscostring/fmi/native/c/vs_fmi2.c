/* The FMI 2.0 co-simulation functions of every native viscostring FMU, written once.
 *
 * Each function: NULL instance -> fmi2Error (nobody to tell); a call in a state where FMI 2.0
 * does not allow it -> fmi2Error with a message naming the function and the state; NULL or
 * inconsistent pointer and size arguments, unknown or mistyped value references and values out
 * of the table's range -> fmi2Error with a message naming the argument, its value and the
 * allowed range. Every fmi2Error moves the instance to the FMI error state, where only
 * fmi2Reset, fmi2SetFMUstate, fmi2FreeInstance and the other calls FMI allows there are
 * accepted. The physics is VS_MODEL's (vs_model.h), the variables VS_TABLE's (vs_table.h).
 * Memory comes only from the host's allocateMemory / freeMemory; nothing here is static and
 * mutable. Pure C99.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "model_variables.h"
#include "vs_layer.h"

/* -- which call is allowed where (FMI 2.0.4, table of section 4.2.4) ------------------------ */

#define ANY_BUT_FATAL (VS_ALL_PHASES & ~VS_FATAL_STATE)
#define AFTER_INIT (VS_STEP_COMPLETE | VS_STEP_FAILED | VS_TERMINATED | VS_ERROR_STATE)
#define READABLE (VS_INITIALIZATION_MODE | AFTER_INIT)
#define SETTABLE (VS_INSTANTIATED | VS_INITIALIZATION_MODE | VS_STEP_COMPLETE)

typedef struct {
    const char *name;
    int phases;
} vs_function;

static const vs_function SET_DEBUG_LOGGING = {"fmi2SetDebugLogging", ANY_BUT_FATAL};
static const vs_function SETUP_EXPERIMENT = {"fmi2SetupExperiment", VS_INSTANTIATED};
static const vs_function ENTER_INITIALIZATION = {"fmi2EnterInitializationMode", VS_INSTANTIATED};
static const vs_function EXIT_INITIALIZATION = {"fmi2ExitInitializationMode",
                                                VS_INITIALIZATION_MODE};
static const vs_function TERMINATE = {"fmi2Terminate", VS_STEP_COMPLETE | VS_STEP_FAILED};
static const vs_function RESET = {"fmi2Reset", ANY_BUT_FATAL};
static const vs_function GET_REAL = {"fmi2GetReal", READABLE};
static const vs_function GET_INTEGER = {"fmi2GetInteger", READABLE};
static const vs_function GET_BOOLEAN = {"fmi2GetBoolean", READABLE};
static const vs_function GET_STRING = {"fmi2GetString", READABLE};
static const vs_function SET_REAL = {"fmi2SetReal", SETTABLE};
static const vs_function SET_INTEGER = {"fmi2SetInteger", SETTABLE};
static const vs_function SET_BOOLEAN = {"fmi2SetBoolean", SETTABLE};
static const vs_function SET_STRING = {"fmi2SetString", SETTABLE};
static const vs_function GET_FMU_STATE = {"fmi2GetFMUstate", ANY_BUT_FATAL};
static const vs_function SET_FMU_STATE = {"fmi2SetFMUstate", ANY_BUT_FATAL};
static const vs_function FREE_FMU_STATE = {"fmi2FreeFMUstate", ANY_BUT_FATAL};
static const vs_function SERIALIZED_SIZE = {"fmi2SerializedFMUstateSize", ANY_BUT_FATAL};
static const vs_function SERIALIZE = {"fmi2SerializeFMUstate", ANY_BUT_FATAL};
static const vs_function DESERIALIZE = {"fmi2DeSerializeFMUstate", ANY_BUT_FATAL};
static const vs_function DIRECTIONAL_DERIVATIVE = {"fmi2GetDirectionalDerivative", READABLE};
static const vs_function SET_INPUT_DERIVATIVES = {"fmi2SetRealInputDerivatives", SETTABLE};
static const vs_function GET_OUTPUT_DERIVATIVES = {"fmi2GetRealOutputDerivatives", AFTER_INIT};
static const vs_function DO_STEP = {"fmi2DoStep", VS_STEP_COMPLETE};
static const vs_function CANCEL_STEP = {"fmi2CancelStep", 0};   /* only in stepInProgress */
static const vs_function GET_STATUS = {"fmi2GetStatus", AFTER_INIT};
static const vs_function GET_REAL_STATUS = {"fmi2GetRealStatus", AFTER_INIT};
static const vs_function GET_INTEGER_STATUS = {"fmi2GetIntegerStatus", AFTER_INIT};
static const vs_function GET_BOOLEAN_STATUS = {"fmi2GetBooleanStatus", AFTER_INIT};
static const vs_function GET_STRING_STATUS = {"fmi2GetStringStatus", AFTER_INIT};

static const char *const TYPE_NAMES[] = {"Real", "Integer", "Boolean", "String"};
static const char *const CAUSALITY_NAMES[] = {"parameter", "calculatedParameter", "input",
                                              "output", "local"};
static const char *const CATEGORIES[VS_N_LOG_CATEGORIES] = {
    "logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal", "logAll"};
#define STRING_TYPE 3

/* The instance behind c if the call is allowed in its state; else NULL (logged). */
static vs_instance *begin(fmi2Component c, const vs_function *f) {
    vs_instance *s = (vs_instance *)c;
    char allowed[200];
    if (s == NULL || s->magic != VS_INSTANCE_MAGIC) return NULL;
    vs_enter_call(s, f->name);
    if (s->phase & f->phases) return s;
    vs_phase_list(f->phases, allowed, sizeof allowed);
    vs_fail(s, fmi2Error, "not allowed in the %s state (allowed in: %s)", vs_phase_name(s->phase),
            f->phases ? allowed : "the stepInProgress state of an asynchronous doStep, which "
            "this FMU never enters");
    return NULL;
}

static int is_parameter(const vs_variable *v) { return v->causality == VS_PARAMETER; }

/* -- model lifecycle ------------------------------------------------------------------------- */

static fmi2Status model_status(vs_instance *s, vs_fmu_status status) {
    if (status >= VS_FMU_ERROR) s->phase = status == VS_FMU_FATAL ? VS_FATAL_STATE : VS_ERROR_STATE;
    return (fmi2Status)status;
}

static void release_model(vs_instance *s) {
    if (s->configured && VS_MODEL.release != NULL) VS_MODEL.release(s, s->data);
    s->configured = 0;
    vs_free(s, s->state_buffer);
    s->state_buffer = NULL;
    s->state_buffer_size = 0;
}

/* The state buffer resized to the model's current state size (it grows with the run for some
 * models: VS_MODEL.fit_state). */
fmi2Status vs_fit_state_buffer(vs_instance *s) {
    const size_t n = VS_MODEL.state_size(s->data);
    double *buffer = NULL;
    if (n == s->state_buffer_size) return fmi2OK;
    if (n > 0) {
        buffer = (double *)vs_calloc(s, n, sizeof(double));
        if (buffer == NULL)
            return vs_fail(s, fmi2Error, "out of memory (model state of %lu values)",
                           (unsigned long)n);
    }
    vs_free(s, s->state_buffer);
    s->state_buffer = buffer;
    s->state_buffer_size = n;
    return fmi2OK;
}

/* Build the model from the current parameters (each checked against the table first). */
fmi2Status vs_configure(vs_instance *s) {
    vs_fmu_status status;
    for (size_t i = 0; i < VS_TABLE.n_variables; i++) {
        const vs_variable *v = &VS_TABLE.variables[i];
        if (is_parameter(v) && !vs_value_allowed(v, s->values[i])) {
            char text[256];
            vs_value_text(v, s->values[i], text, sizeof text);
            return vs_fail(s, fmi2Error, "invalid parameter: %s", text);
        }
    }
    release_model(s);
    if (VS_MODEL.data_size > 0) memset(s->data, 0, VS_MODEL.data_size);
    status = VS_MODEL.configure(s, s->data, s->values, s->start_time);
    if (status >= VS_FMU_ERROR) return model_status(s, status);
    s->configured = 1;
    s->parameters_changed = 0;
    s->outputs_valid = 0;
    if (vs_fit_state_buffer(s) != fmi2OK) {
        release_model(s);
        return fmi2Error;
    }
    return (fmi2Status)status;
}

/* Outputs of the current state into values (NaN where there is no valid state). */
static fmi2Status refresh_outputs(vs_instance *s) {
    fmi2Status status = fmi2OK;
    if (s->outputs_valid && s->phase != VS_ERROR_STATE) return fmi2OK;
    if (s->phase == VS_INITIALIZATION_MODE && (!s->configured || s->parameters_changed)) {
        status = vs_configure(s);   /* initial unknowns from the parameters set so far */
        if (status > fmi2Warning) return status;
    }
    if (s->configured && s->phase != VS_ERROR_STATE) {
        VS_MODEL.outputs(s->data, s->values);
        s->outputs_valid = 1;
    } else {
        for (size_t i = 0; i < VS_TABLE.n_variables; i++)
            if (VS_TABLE.variables[i].causality == VS_OUTPUT) s->values[i] = NAN;
        s->outputs_valid = 0;
    }
    return status;
}

static void set_start_values(vs_instance *s) {
    for (size_t i = 0; i < VS_TABLE.n_variables; i++) s->values[i] = VS_TABLE.variables[i].start;
    s->time = 0.0;
    s->start_time = 0.0;
    s->stop_time = 0.0;
    s->stop_time_defined = 0;
    s->parameters_changed = 1;
    s->outputs_valid = 0;
}

static void set_logging(vs_instance *s, int on) {
    for (int i = 0; i < VS_N_LOG_CATEGORIES; i++) s->category_on[i] = on;
}

/* -- instances ------------------------------------------------------------------------------- */

static fmi2Component refuse_instance(const fmi2CallbackFunctions *functions, const char *name,
                                     const char *format, const char *detail) {
    char text[512];
    snprintf(text, sizeof text, format, detail);
    vs_log_raw(functions->logger, functions->componentEnvironment, name, 1, fmi2Error, text);
    return NULL;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    vs_instance *s;
    char shown[80];
    size_t name_length;
    (void)fmuResourceLocation;   /* the native models need no resources */
    (void)visible;
    if (functions == NULL || functions->logger == NULL) return NULL;   /* nobody to tell */
    if (instanceName == NULL || instanceName[0] == '\0')
        return refuse_instance(functions, "?", "fmi2Instantiate: instanceName %s must be a "
                               "non-empty string", instanceName == NULL ? "(NULL)" : "\"\"");
    if (functions->allocateMemory == NULL || functions->freeMemory == NULL)
        return refuse_instance(functions, instanceName, "fmi2Instantiate: %s: the callbacks "
                               "allocateMemory and freeMemory are required (this FMU allocates "
                               "only through them)", VS_TABLE.model_identifier);
    if (fmuType != fmi2CoSimulation) {
        snprintf(shown, sizeof shown, "%d", (int)fmuType);
        return refuse_instance(functions, instanceName, "fmi2Instantiate: fmuType = %s is not "
                               "allowed (allowed: 1 = fmi2CoSimulation; this FMU implements "
                               "co-simulation only)", shown);
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, VS_TABLE.guid) != 0) {
        char text[300];
        vs_sanitize(fmuGUID, shown, sizeof shown);
        snprintf(text, sizeof text, "fmi2Instantiate: fmuGUID = %s does not match this %s "
                 "binary's GUID %s (modelDescription.xml and binary from different builds)",
                 shown, VS_TABLE.model_identifier, VS_TABLE.guid);
        return refuse_instance(functions, instanceName, "%s", text);
    }
    s = (vs_instance *)functions->allocateMemory(1, sizeof *s);
    if (s == NULL)
        return refuse_instance(functions, instanceName, "fmi2Instantiate: %s", "out of memory");
    memset(s, 0, sizeof *s);
    s->allocate = functions->allocateMemory;
    s->release_memory = functions->freeMemory;
    s->logger = functions->logger;
    s->environment = functions->componentEnvironment;
    name_length = strlen(instanceName);
    s->name = (char *)vs_calloc(s, name_length + 1, 1);
    s->values = (double *)vs_calloc(s, VS_TABLE.n_variables, sizeof(double));
    s->data = VS_MODEL.data_size > 0 ? vs_calloc(s, 1, VS_MODEL.data_size) : NULL;
    if (s->name == NULL || s->values == NULL || (VS_MODEL.data_size > 0 && s->data == NULL)) {
        vs_free(s, s->name);
        vs_free(s, s->values);
        vs_free(s, s->data);
        s->release_memory(s);
        return refuse_instance(functions, instanceName, "fmi2Instantiate: %s", "out of memory");
    }
    memcpy(s->name, instanceName, name_length + 1);
    s->magic = VS_INSTANCE_MAGIC;
    s->logging_at_instantiation = loggingOn ? 1 : 0;
    set_logging(s, s->logging_at_instantiation);
    set_start_values(s);
    s->phase = VS_INSTANTIATED;
    return s;
}

void fmi2FreeInstance(fmi2Component c) {
    vs_instance *s = (vs_instance *)c;
    if (s == NULL || s->magic != VS_INSTANCE_MAGIC) return;
    release_model(s);
    while (s->states != NULL) {
        vs_fmu_state *next = s->states->next;
        s->release_memory(s->states);
        s->states = next;
    }
    vs_free(s, s->data);
    vs_free(s, s->values);
    vs_free(s, s->name);
    s->magic = 0;
    s->release_memory(s);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    vs_instance *s = begin(c, &SET_DEBUG_LOGGING);
    int pick[VS_N_LOG_CATEGORIES] = {0};
    if (s == NULL) return fmi2Error;
    if (nCategories == 0) {
        set_logging(s, loggingOn ? 1 : 0);
        return fmi2OK;
    }
    if (categories == NULL)
        return vs_fail(s, fmi2Error, "categories is NULL while nCategories = %lu",
                       (unsigned long)nCategories);
    for (size_t i = 0; i < nCategories; i++) {
        int found = -1;
        for (int k = 0; k < VS_N_LOG_CATEGORIES && categories[i] != NULL; k++)
            if (strcmp(categories[i], CATEGORIES[k]) == 0) found = k;
        if (found < 0) {
            char shown[80];
            vs_sanitize(categories[i], shown, sizeof shown);
            return vs_fail(s, fmi2Error, "categories[%lu] = %s is not a log category of %s "
                           "(declared: logStatusWarning, logStatusDiscard, logStatusError, "
                           "logStatusFatal, logAll)", (unsigned long)i, shown,
                           VS_TABLE.model_identifier);
        }
        pick[found] = 1;
    }
    for (int k = 0; k < VS_N_LOG_CATEGORIES; k++)
        if (pick[k]) s->category_on[k] = loggingOn ? 1 : 0;
    return fmi2OK;
}

/* -- experiment and modes -------------------------------------------------------------------- */

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime) {
    vs_instance *s = begin(c, &SETUP_EXPERIMENT);
    vs_repr_buf a, b;
    (void)toleranceDefined;   /* fixed-step models: a tolerance does not apply */
    (void)tolerance;
    if (s == NULL) return fmi2Error;
    if (!isfinite(startTime))
        return vs_fail(s, fmi2Error, "startTime = %s s is not allowed (allowed range: finite)",
                       vs_repr(startTime, &a));
    if (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime))
        return vs_fail(s, fmi2Error, "stopTime = %s s is not allowed (allowed range: finite, "
                       ">= startTime = %s s)", vs_repr(stopTime, &a), vs_repr(startTime, &b));
    s->start_time = startTime;
    s->time = startTime;
    s->stop_time_defined = stopTimeDefined ? 1 : 0;
    s->stop_time = stopTimeDefined ? stopTime : 0.0;
    s->parameters_changed = 1;   /* the initial state depends on the start time */
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    vs_instance *s = begin(c, &ENTER_INITIALIZATION);
    if (s == NULL) return fmi2Error;
    s->phase = VS_INITIALIZATION_MODE;
    s->outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    vs_instance *s = begin(c, &EXIT_INITIALIZATION);
    fmi2Status status = fmi2OK;
    if (s == NULL) return fmi2Error;
    if (!s->configured || s->parameters_changed) {
        status = vs_configure(s);
        if (status > fmi2Warning) return status;
    }
    s->phase = VS_STEP_COMPLETE;
    s->outputs_valid = 0;
    return status;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    vs_instance *s = begin(c, &TERMINATE);
    fmi2Status status = fmi2OK;
    if (s == NULL) return fmi2Error;
    if (s->phase == VS_STEP_COMPLETE && s->configured && VS_MODEL.terminate != NULL)
        status = VS_MODEL.terminate(s, s->data) == VS_FMU_WARNING ? fmi2Warning : fmi2OK;
    s->phase = VS_TERMINATED;
    return status;
}

fmi2Status fmi2Reset(fmi2Component c) {
    vs_instance *s = begin(c, &RESET);
    if (s == NULL) return fmi2Error;
    release_model(s);
    if (VS_MODEL.data_size > 0) memset(s->data, 0, VS_MODEL.data_size);
    set_start_values(s);
    set_logging(s, s->logging_at_instantiation);
    s->phase = VS_INSTANTIATED;
    return fmi2OK;
}

/* -- variable access ------------------------------------------------------------------------- */

/* fmi2OK if vr[0..nvr) and value are usable for type; else the failure (logged). */
static fmi2Status check_references(vs_instance *s, int type, const fmi2ValueReference vr[],
                                   size_t nvr, const void *value, int *any_output) {
    *any_output = 0;
    if (nvr == 0) return fmi2OK;
    if (vr == NULL)
        return vs_fail(s, fmi2Error, "vr is NULL while nvr = %lu", (unsigned long)nvr);
    if (value == NULL)
        return vs_fail(s, fmi2Error, "value is NULL while nvr = %lu", (unsigned long)nvr);
    for (size_t i = 0; i < nvr; i++) {
        const vs_variable *v;
        if (vr[i] >= VS_TABLE.n_variables)
            return vs_fail(s, fmi2Error, "vr[%lu] = %u is not a valueReference of %s (allowed "
                           "range: 0 .. %lu)", (unsigned long)i, (unsigned)vr[i],
                           VS_TABLE.model_identifier, (unsigned long)(VS_TABLE.n_variables - 1));
        v = &VS_TABLE.variables[vr[i]];
        if ((int)v->type != type)
            return vs_fail(s, fmi2Error, "valueReference %u (%s) is of type %s, not %s",
                           (unsigned)vr[i], v->name, TYPE_NAMES[v->type], TYPE_NAMES[type]);
        if (v->causality == VS_OUTPUT) *any_output = 1;
    }
    return fmi2OK;
}

/* begin() and check_references() of a getter or setter: the instance, or NULL (logged). */
static vs_instance *begin_access(fmi2Component c, const vs_function *f, int type,
                                 const fmi2ValueReference vr[], size_t nvr, const void *value,
                                 int *any_output) {
    vs_instance *s = begin(c, f);
    if (s == NULL || check_references(s, type, vr, nvr, value, any_output) != fmi2OK) return NULL;
    return s;
}

static fmi2Status get_values(fmi2Component c, const vs_function *f, int type,
                             const fmi2ValueReference vr[], size_t nvr, void *value) {
    int any_output;
    fmi2Status status = fmi2OK;
    vs_instance *s = begin_access(c, f, type, vr, nvr, value, &any_output);
    if (s == NULL) return fmi2Error;
    if (any_output) {
        status = refresh_outputs(s);
        if (status > fmi2Warning) return status;
    }
    for (size_t i = 0; i < nvr; i++) {
        double x = s->values[vr[i]];
        if (type == VS_REAL) ((fmi2Real *)value)[i] = x;
        else if (type == VS_INTEGER) ((fmi2Integer *)value)[i] = (fmi2Integer)x;
        else ((fmi2Boolean *)value)[i] = x != 0.0 ? fmi2True : fmi2False;
    }
    return status;
}

/* The reason v cannot be set now, or NULL. */
static const char *not_settable(const vs_instance *s, const vs_variable *v) {
    if (v->causality == VS_INPUT) return NULL;
    if (v->causality != VS_PARAMETER || v->variability == VS_CONSTANT) return "causality";
    if (v->variability == VS_FIXED && s->phase == VS_STEP_COMPLETE) return "fixed";
    return NULL;
}

static fmi2Status set_values(fmi2Component c, const vs_function *f, int type,
                             const fmi2ValueReference vr[], size_t nvr, const void *value) {
    int any_output;
    vs_instance *s = begin_access(c, f, type, vr, nvr, value, &any_output);
    if (s == NULL) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {   /* check everything before changing anything */
        const vs_variable *v = &VS_TABLE.variables[vr[i]];
        const char *why = not_settable(s, v);
        double x = type == VS_REAL      ? ((const fmi2Real *)value)[i]
                   : type == VS_INTEGER ? (double)((const fmi2Integer *)value)[i]
                                        : (((const fmi2Boolean *)value)[i] ? 1.0 : 0.0);
        if (why != NULL) {
            vs_repr_buf shown;
            char number[48];
            if (type == VS_REAL) snprintf(number, sizeof number, "%s", vs_repr(x, &shown));
            else snprintf(number, sizeof number, "%.0f", x);
            if (why[0] == 'f')
                return vs_fail(s, fmi2Error, "%s is a fixed parameter and can only be set before "
                               "fmi2ExitInitializationMode; value %s ignored", v->name, number);
            return vs_fail(s, fmi2Error, "%s has causality %s and cannot be set; value %s "
                           "ignored", v->name, CAUSALITY_NAMES[v->causality], number);
        }
        if (!vs_value_allowed(v, x)) {
            char text[256];
            vs_value_text(v, x, text, sizeof text);
            return vs_fail(s, fmi2Error, "%s%s", is_parameter(v) ? "invalid parameter: " : "",
                           text);
        }
    }
    for (size_t i = 0; i < nvr; i++) {
        const vs_variable *v = &VS_TABLE.variables[vr[i]];
        s->values[vr[i]] = type == VS_REAL      ? ((const fmi2Real *)value)[i]
                           : type == VS_INTEGER ? (double)((const fmi2Integer *)value)[i]
                                                : (((const fmi2Boolean *)value)[i] ? 1.0 : 0.0);
        if (is_parameter(v)) s->parameters_changed = 1;
    }
    if (nvr > 0) s->outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    return get_values(c, &GET_REAL, VS_REAL, vr, nvr, value);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    return get_values(c, &GET_INTEGER, VS_INTEGER, vr, nvr, value);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    return get_values(c, &GET_BOOLEAN, VS_BOOLEAN, vr, nvr, value);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    return get_values(c, &GET_STRING, STRING_TYPE, vr, nvr, (void *)value);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    return set_values(c, &SET_REAL, VS_REAL, vr, nvr, value);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    return set_values(c, &SET_INTEGER, VS_INTEGER, vr, nvr, value);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    return set_values(c, &SET_BOOLEAN, VS_BOOLEAN, vr, nvr, value);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    return set_values(c, &SET_STRING, STRING_TYPE, vr, nvr, (const void *)value);
}

/* -- FMU states ------------------------------------------------------------------------------ */

/* The state of s at address p, or NULL: only the addresses are compared, so a pointer that is
 * not (or no longer) one of this instance's states is never dereferenced. */
static vs_fmu_state *find_state(const vs_instance *s, const void *p) {
    for (vs_fmu_state *x = s->states; x != NULL; x = x->next)
        if ((const void *)x == p) return x;
    return NULL;
}

static fmi2Status unknown_state(vs_instance *s, const char *argument, const void *p) {
    return vs_fail(s, fmi2Error, "%s = %p is not an FMU state of this instance (never created "
                   "by it, or already freed)", argument, p);
}

static void unlink_state(vs_instance *s, vs_fmu_state *target) {
    for (vs_fmu_state **link = &s->states; *link != NULL; link = &(*link)->next) {
        if (*link == target) {
            *link = target->next;
            return;
        }
    }
}

/* A new state of size bytes in the instance's list (NULL if out of memory, logged). */
static vs_fmu_state *new_state(vs_instance *s, size_t size) {
    vs_fmu_state *x;
    if (size > (size_t)-1 - sizeof *x) {
        vs_fail(s, fmi2Error, "an FMU state of %lu bytes is too large", (unsigned long)size);
        return NULL;
    }
    x = (vs_fmu_state *)s->allocate(1, sizeof *x + size);
    if (x == NULL) {
        vs_fail(s, fmi2Error, "out of memory for an FMU state of %lu bytes", (unsigned long)size);
        return NULL;
    }
    x->size = size;
    x->next = s->states;
    s->states = x;
    return x;
}

/* Replace *slot (one of s's states, or NULL) by a state holding bytes[0:size]. */
static fmi2Status store_state(vs_instance *s, fmi2FMUstate *slot, size_t size,
                              const unsigned char *bytes) {
    vs_fmu_state *old = (vs_fmu_state *)*slot, *x = old;
    if (old == NULL || old->size != size) {
        x = new_state(s, size);
        if (x == NULL) return fmi2Error;
        if (old != NULL) {
            unlink_state(s, old);
            s->release_memory(old);
        }
    }
    if (bytes != NULL) memcpy(x->bytes, bytes, size);
    else vs_state_encode(s, x->bytes);
    *slot = x;
    return fmi2OK;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    vs_instance *s = begin(c, &GET_FMU_STATE);
    if (s == NULL) return fmi2Error;
    if (FMUstate == NULL) return vs_fail(s, fmi2Error, "FMUstate is NULL");
    if (*FMUstate != NULL && find_state(s, *FMUstate) == NULL)
        return unknown_state(s, "*FMUstate", *FMUstate);
    return store_state(s, FMUstate, vs_state_encode(s, NULL), NULL);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    vs_instance *s = begin(c, &SET_FMU_STATE);
    vs_fmu_state *x;
    if (s == NULL) return fmi2Error;
    if (FMUstate == NULL) return vs_fail(s, fmi2Error, "FMUstate is NULL");
    x = find_state(s, FMUstate);
    if (x == NULL) return unknown_state(s, "FMUstate", FMUstate);
    return vs_state_apply(s, x->bytes, x->size);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    vs_instance *s = begin(c, &FREE_FMU_STATE);
    vs_fmu_state *x;
    if (s == NULL) return fmi2Error;
    if (FMUstate == NULL) return vs_fail(s, fmi2Error, "FMUstate is NULL");
    if (*FMUstate == NULL) return fmi2OK;   /* FMI 2.0: a NULL state is ignored */
    x = find_state(s, *FMUstate);
    if (x == NULL) return unknown_state(s, "*FMUstate", *FMUstate);
    unlink_state(s, x);
    s->release_memory(x);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    vs_instance *s = begin(c, &SERIALIZED_SIZE);
    vs_fmu_state *x;
    if (s == NULL) return fmi2Error;
    if (size == NULL) return vs_fail(s, fmi2Error, "size is NULL");
    x = find_state(s, FMUstate);
    if (x == NULL) return unknown_state(s, "FMUstate", FMUstate);
    *size = x->size;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size) {
    vs_instance *s = begin(c, &SERIALIZE);
    vs_fmu_state *x;
    if (s == NULL) return fmi2Error;
    x = find_state(s, FMUstate);
    if (x == NULL) return unknown_state(s, "FMUstate", FMUstate);
    if (serializedState == NULL) return vs_fail(s, fmi2Error, "serializedState is NULL");
    if (size != x->size)
        return vs_fail(s, fmi2Error, "size = %lu does not match fmi2SerializedFMUstateSize = %lu",
                       (unsigned long)size, (unsigned long)x->size);
    memcpy(serializedState, x->bytes, size);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate) {
    vs_instance *s = begin(c, &DESERIALIZE);
    if (s == NULL) return fmi2Error;
    if (serializedState == NULL) return vs_fail(s, fmi2Error, "serializedState is NULL");
    if (FMUstate == NULL) return vs_fail(s, fmi2Error, "FMUstate is NULL");
    if (*FMUstate != NULL && find_state(s, *FMUstate) == NULL)
        return unknown_state(s, "*FMUstate", *FMUstate);
    if (!vs_state_check(s, (const unsigned char *)serializedState, size)) return fmi2Error;
    return store_state(s, FMUstate, size, (const unsigned char *)serializedState);
}

/* -- what this FMU does not provide (its modelDescription says so) --------------------------- */

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    vs_instance *s = begin(c, &DIRECTIONAL_DERIVATIVE);
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown;
    (void)dvUnknown;
    if (s == NULL) return fmi2Error;
    return vs_fail(s, fmi2Error, "not provided (providesDirectionalDerivative = false)");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    vs_instance *s = begin(c, &SET_INPUT_DERIVATIVES);
    (void)vr, (void)nvr, (void)order, (void)value;
    if (s == NULL) return fmi2Error;
    return vs_fail(s, fmi2Error, "not provided (canInterpolateInputs = false: inputs are held "
                   "over the communication step)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    vs_instance *s = begin(c, &GET_OUTPUT_DERIVATIVES);
    (void)vr, (void)nvr, (void)order, (void)value;
    if (s == NULL) return fmi2Error;
    return vs_fail(s, fmi2Error, "not provided (maxOutputDerivativeOrder = 0)");
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    vs_instance *s = begin(c, &CANCEL_STEP);
    (void)s;   /* never allowed: doStep never returns fmi2Pending */
    return fmi2Error;
}

/* -- stepping -------------------------------------------------------------------------------- */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    vs_instance *s = begin(c, &DO_STEP);
    const double t = currentCommunicationPoint, h = communicationStepSize;
    vs_repr_buf a, b;
    double tolerance;
    vs_fmu_status status;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (s == NULL) return fmi2Error;
    s->call_words = VS_WORDS_REJECTED;   /* "fmi2DoStep at t = ... s rejected: " */
    s->call_time = t;
    if (!(isfinite(h) && h > 0.0))
        return vs_fail(s, fmi2Error, "communicationStepSize = %s s is not allowed (allowed "
                       "range: finite, (0, inf))", vs_repr(h, &a));
    if (!isfinite(t))
        return vs_fail(s, fmi2Error, "currentCommunicationPoint = %s s is not finite",
                       vs_repr(t, &a));
    tolerance = VS_TIME_RTOL * fmax(fabs(s->time), h);
    if (fabs(t - s->time) > tolerance)
        return vs_fail(s, fmi2Error, "currentCommunicationPoint = %s s does not match the FMU's "
                       "current time %s s (allowed: within %.3g s); restore an FMU state to go "
                       "back in time", vs_repr(t, &a), vs_repr(s->time, &b), tolerance);
    if (s->stop_time_defined
        && t + h > s->stop_time + VS_TIME_RTOL * fmax(fabs(s->stop_time), h))
        return vs_fail(s, fmi2Error, "the step would end at %s s, after stopTime = %s s "
                       "(fmi2SetupExperiment)", vs_repr(t + h, &a), vs_repr(s->stop_time, &b));
    s->call_words = VS_WORDS_BY_STATUS;  /* the model's messages: failed, rejected or plain */
    s->outputs_valid = 0;
    status = VS_MODEL.step(s, s->data, s->values, t, h);
    if (status >= VS_FMU_ERROR) return model_status(s, status);
    if (status == VS_FMU_DISCARD) {
        s->phase = VS_STEP_FAILED;
        return fmi2Discard;
    }
    if (vs_fit_state_buffer(s) != fmi2OK) return fmi2Error;
    if (s->state_buffer_size > 0) {   /* whatever the model checks: never a non-finite state */
        VS_MODEL.save_state(s->data, s->state_buffer);
        for (size_t i = 0; i < s->state_buffer_size; i++)
            if (!isfinite(s->state_buffer[i]))
                return vs_fail(s, fmi2Error, "the model state became non-finite (state[%lu] = "
                               "%s)", (unsigned long)i, vs_repr(s->state_buffer[i], &a));
    }
    s->time = t + h;
    return (fmi2Status)status;
}

/* -- status inquiry (a synchronous FMU: no pending step) -------------------------------------- */

/* fmi2OK if kind is the status of this function (wanted; -1: none), else Discard or Error. */
static fmi2Status status_kind(vs_instance *s, fmi2StatusKind kind, int wanted, const void *value) {
    static const char *const KINDS[] = {"fmi2DoStepStatus", "fmi2PendingStatus",
                                        "fmi2LastSuccessfulTime", "fmi2Terminated"};
    if (value == NULL) return vs_fail(s, fmi2Error, "value is NULL");
    if ((int)kind < (int)fmi2DoStepStatus || (int)kind > (int)fmi2Terminated)
        return vs_fail(s, fmi2Error, "s = %d is not an fmi2StatusKind (allowed range: 0 .. 3)",
                       (int)kind);
    if ((int)kind != wanted) {
        vs_log(s, VS_FMU_DISCARD, "%s is not a status of this type (use the fmi2Get...Status "
               "function of its type)", KINDS[kind]);
        return fmi2Discard;
    }
    return fmi2OK;
}

/* begin() and status_kind() of one inquiry; a kind the FMU never has (unavailable != NULL) is
 * answered fmi2Discard with that reason. The instance goes to *out. */
static fmi2Status inquire(fmi2Component c, const vs_function *f, fmi2StatusKind kind, int wanted,
                          const void *value, const char *unavailable, vs_instance **out) {
    vs_instance *s = begin(c, f);
    fmi2Status status;
    *out = s;
    if (s == NULL) return fmi2Error;
    status = status_kind(s, kind, wanted, value);
    if (status != fmi2OK || unavailable == NULL) return status;
    vs_log(s, VS_FMU_DISCARD, "%s", unavailable);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Status *value) {
    vs_instance *s;
    return inquire(c, &GET_STATUS, kind, (int)fmi2DoStepStatus, value, "fmi2DoStepStatus is "
                   "only defined after fmi2DoStep returned fmi2Pending, which this FMU never does",
                   &s);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Real *value) {
    vs_instance *s;
    fmi2Status status = inquire(c, &GET_REAL_STATUS, kind, (int)fmi2LastSuccessfulTime, value,
                                NULL, &s);
    if (status == fmi2OK) *value = s->time;
    return status;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Integer *value) {
    vs_instance *s;
    return inquire(c, &GET_INTEGER_STATUS, kind, -1, value, NULL, &s);   /* FMI 2.0 has none */
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Boolean *value) {
    vs_instance *s;
    fmi2Status status = inquire(c, &GET_BOOLEAN_STATUS, kind, (int)fmi2Terminated, value, NULL,
                                &s);
    if (status == fmi2OK) *value = fmi2False;   /* the FMU never asks to end the simulation */
    return status;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind kind, fmi2String *value) {
    vs_instance *s;
    return inquire(c, &GET_STRING_STATUS, kind, (int)fmi2PendingStatus, value, "fmi2PendingStatus "
                   "is only defined while an asynchronous fmi2DoStep is pending, which this FMU "
                   "never has", &s);
}
