/* Randomized call-sequence driver: thousands of random sequences of FMI 2.0 calls, out of
 * order, repeated, after errors and after freed states, with random arguments (NaN, infinities,
 * negative and huge values, NULL pointers, wrong sizes, truncated, corrupted and foreign state
 * blobs), each answer checked against an oracle of what FMI 2.0 prescribes.
 *
 *   fuzz LIBRARY FOREIGN_LIBRARY FOREIGN_GUID SEQUENCES SEED
 *
 * The oracle is written here from the FMI 2.0.4 co-simulation state table and the variable
 * table (model_variables.c of the FMU under test): which calls are legal in which state, which
 * arguments are invalid, and which values are out of range. An illegal call must answer
 * fmi2Error with a logged message naming the function, and moves the oracle to the error
 * state; a legal call must answer OK (or, where the outcome depends on the physics -- leaving
 * initialization, a step, an output in initialization mode -- OK or fmi2Error with a message);
 * status inquiries FMI answers with fmi2Discard must do so. Every sequence ends by checking the
 * instance is usable again after fmi2Reset. Prints one JSON line of counts.
 */
#include <math.h>
#include <stdint.h>

#include "fmi_host.h"
#include "model_variables.h"
#include "vs_table.h"

/* -- oracle states (FMI 2.0 co-simulation) ---------------------------------------------------- */
enum { INST = 1, INIT = 2, SC = 4, SF = 8, TERM = 16, ERR = 32 };
#define ANY_STATE (INST | INIT | SC | SF | TERM | ERR)
#define READABLE (INIT | SC | SF | TERM | ERR)
#define SETTABLE (INST | INIT | SC)
#define AFTER_INIT (SC | SF | TERM | ERR)

enum { WANT_OK, WANT_ERROR, WANT_DISCARD, WANT_OK_OR_ERROR };

#define MAX_STATES 24
#define MAX_BLOBS 16
#define MAX_FREED 8

typedef struct {
    fmi2FMUstate p;
    int phase, stop_defined;
    double time, stop;
} owned_state;

typedef struct {
    fmi2Byte *bytes;
    size_t size;
    owned_state meta;
} blob;

typedef struct {
    fmi2Component c;
    fmu_log log;
    int phase, stop_defined, logging_at_start, cat[5];
    double time, stop;
    owned_state states[MAX_STATES];
    int n_states;
    fmi2FMUstate freed[MAX_FREED];
    int n_freed;
} instance;

static fmu_api fmu;
static uint64_t rng_state;
static blob blobs[MAX_BLOBS];
static int n_blobs = 0;
static blob foreign;
static long calls = 0, illegal = 0, errors_answered = 0, physics_errors = 0, discards = 0;
static long messages = 0, null_instance_calls = 0, mismatches = 0, instantiations_refused = 0;
static long sequences_usable = 0;
static int last_status = 0;   /* status of the last CALL */

/* The call did what was asked: fmi2OK, or fmi2Warning (done, with a warning logged). */
static int succeeded(int status) { return status == fmi2OK || status == fmi2Warning; }
/* coverage: legal calls that reached the model */
static long steps_ok = 0, exits_ok = 0, restores_ok = 0, deserialized_ok = 0;

static uint64_t next_random(void) {
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return rng_state * 2685821657736338717ULL;
}

static int pick(int n) { return (int)(next_random() % (uint64_t)n); }
static double uniform(void) { return (double)(next_random() >> 11) / 9007199254740992.0; }

/* -- expectations --------------------------------------------------------------------------- */

static void mismatch(const instance *I, const char *fn, const char *what, int status) {
    mismatches++;
    if (mismatches <= 25)
        fprintf(stderr, "MISMATCH %s: %s (status %d, oracle state %d, last message: %s)\n", fn,
                what, status, I->phase, I->log.last);
}

/* Discard messages reach the logger when logStatusDiscard (1) or logAll (4) is on. */
static int discard_logged(const instance *I) { return I->cat[1] || I->cat[4]; }

/* Check the answer of one call against the oracle's expectation and move the oracle. */
static void expect(instance *I, const char *fn, int want, int status, int count0, int errors0) {
    int new_errors = I->log.by_status[fmi2Error] - errors0;
    int new_messages = I->log.count - count0;
    calls++;
    messages += new_messages;
    if (want == WANT_ERROR) illegal++;
    if (status == fmi2Error) {
        if (want == WANT_ERROR) errors_answered++;
        else if (want == WANT_OK_OR_ERROR) physics_errors++;
        else mismatch(I, fn, "answered fmi2Error to a legal call", status);
        if (new_errors < 1) mismatch(I, fn, "fmi2Error without a logged error message", status);
        else if (strstr(I->log.last, fn) == NULL)
            mismatch(I, fn, "the error message does not name the function", status);
        I->phase = ERR;
        return;
    }
    if (want == WANT_ERROR) {
        mismatch(I, fn, "an illegal call was not answered with fmi2Error", status);
        I->phase = ERR;
        return;
    }
    if (want == WANT_DISCARD) {
        discards++;
        if (status != fmi2Discard) mismatch(I, fn, "expected fmi2Discard", status);
        if (discard_logged(I) != (new_messages > 0))
            mismatch(I, fn, "Discard message logged against the log categories", status);
        return;
    }
    if (status != fmi2OK && status != fmi2Warning) mismatch(I, fn, "expected fmi2OK", status);
    if (new_errors > 0) mismatch(I, fn, "an error message for a call answered OK", status);
}

#define CALL(I, fn, want, expr)                                                   \
    do {                                                                          \
        int count0_ = (I)->log.count, errors0_ = (I)->log.by_status[fmi2Error];   \
        int status_ = (int)(expr);                                                \
        last_status = status_;                                                    \
        expect((I), (fn), (want), status_, count0_, errors0_);                    \
    } while (0)

/* -- random arguments ----------------------------------------------------------------------- */

static double random_real(const vs_variable *v) {
    double start = v != NULL && isfinite(v->start) ? v->start : 1.0;
    if (pick(2)) return pick(2) ? start : start * (1.0 + 0.2 * (uniform() - 0.5));
    switch (pick(12)) {
    case 0: case 1: return start;
    case 2: return NAN;
    case 3: return INFINITY;
    case 4: return -INFINITY;
    case 5: return 0.0;
    case 6: return -1.0;
    case 7: return 1e300;
    case 8: return -1e300;
    case 9: return 1e-300;
    case 10: return start * (1.0 + 0.2 * (uniform() - 0.5));
    default: return -start;
    }
}

static fmi2Integer random_integer(const vs_variable *v) {
    static const fmi2Integer POOL[] = {0, 1, 2, -1, 2147483647, -2147483647 - 1};
    if (v != NULL && v->type == VS_INTEGER && pick(3) == 0) return (fmi2Integer)v->start;
    return POOL[pick(6)];
}

static int allowed(const vs_variable *v, double x) {   /* table.check_value */
    if (v->type == VS_BOOLEAN) return x == 0.0 || x == 1.0;
    if (!isfinite(x) || (v->type == VS_INTEGER && x != floor(x))) return 0;
    if (v->n_choices > 0) {
        for (size_t i = 0; i < v->n_choices; i++)
            if ((double)v->choices[i] == x) return 1;
        return 0;
    }
    if (v->has_min && (x < v->min || (v->min_open && x == v->min))) return 0;
    if (v->has_max && (x > v->max || (v->max_open && x == v->max))) return 0;
    return 1;
}

static fmi2ValueReference random_ref(void) {
    return (fmi2ValueReference)pick((int)VS_TABLE.n_variables + 3);
}

static const vs_variable *variable(fmi2ValueReference vr) {
    return vr < VS_TABLE.n_variables ? &VS_TABLE.variables[vr] : NULL;
}

/* -- variable access ------------------------------------------------------------------------ */

/* Oracle of the fmi2Set and fmi2Get functions for type (3: String). */
static int predict_access(const instance *I, int set, int type, const fmi2ValueReference *vr,
                          size_t n, const void *value, const double *x) {
    int any_output = 0;
    if (!(I->phase & (set ? SETTABLE : READABLE))) return WANT_ERROR;
    if (n == 0) return WANT_OK;
    if (vr == NULL || value == NULL) return WANT_ERROR;
    for (size_t i = 0; i < n; i++) {
        const vs_variable *v = variable(vr[i]);
        if (v == NULL || (int)v->type != type) return WANT_ERROR;
        if (v->causality == VS_OUTPUT) any_output = 1;
        if (!set) continue;
        if (v->causality != VS_INPUT && v->causality != VS_PARAMETER) return WANT_ERROR;
        if (v->causality == VS_PARAMETER
            && (v->variability == VS_CONSTANT || (v->variability == VS_FIXED && I->phase == SC)))
            return WANT_ERROR;
        if (!allowed(v, x[i])) return WANT_ERROR;
    }
    return (!set && any_output && I->phase == INIT) ? WANT_OK_OR_ERROR : WANT_OK;
}

static void op_access(instance *I) {
    static const char *const SET_NAMES[] = {"fmi2SetReal", "fmi2SetInteger", "fmi2SetBoolean",
                                            "fmi2SetString"};
    static const char *const GET_NAMES[] = {"fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean",
                                            "fmi2GetString"};
    fmi2ValueReference vr[4];
    fmi2Real reals[4];
    fmi2Integer ints[4];
    fmi2Boolean bools[4];
    fmi2String strings[4];
    double x[4];
    size_t n = (size_t)pick(4);
    int set = pick(2), roll = pick(20);
    int type = roll < 12 ? VS_REAL : roll < 17 ? VS_INTEGER : roll < 19 ? VS_BOOLEAN : 3;
    const fmi2ValueReference *vr_arg = pick(20) == 0 ? NULL : vr;
    int null_value = pick(20) == 0;
    void *value;
    int want;
    for (size_t i = 0; i < n; i++) {
        const vs_variable *v;
        vr[i] = random_ref();
        v = variable(vr[i]);
        reals[i] = random_real(v);
        ints[i] = random_integer(v);
        bools[i] = pick(5) == 0 ? 7 : pick(2);   /* any nonzero fmi2Boolean is true */
        strings[i] = pick(2) ? "text" : NULL;
        x[i] = type == VS_REAL ? reals[i] : type == VS_INTEGER ? (double)ints[i]
               : (bools[i] ? 1.0 : 0.0);
    }
    value = null_value ? NULL : type == VS_REAL ? (void *)reals : type == VS_INTEGER ? (void *)ints
            : type == VS_BOOLEAN ? (void *)bools : (void *)strings;
    want = predict_access(I, set, type, vr_arg, n, value, x);
    if (set) {
        const char *fn = SET_NAMES[type];
        switch (type) {
        case VS_REAL: CALL(I, fn, want, fmu.SetReal(I->c, vr_arg, n, (const fmi2Real *)value)); break;
        case VS_INTEGER: CALL(I, fn, want, fmu.SetInteger(I->c, vr_arg, n, (const fmi2Integer *)value)); break;
        case VS_BOOLEAN: CALL(I, fn, want, fmu.SetBoolean(I->c, vr_arg, n, (const fmi2Boolean *)value)); break;
        default: CALL(I, fn, want, fmu.SetString(I->c, vr_arg, n, (const fmi2String *)value)); break;
        }
    } else {
        const char *fn = GET_NAMES[type];
        switch (type) {
        case VS_REAL: CALL(I, fn, want, fmu.GetReal(I->c, vr_arg, n, (fmi2Real *)value)); break;
        case VS_INTEGER: CALL(I, fn, want, fmu.GetInteger(I->c, vr_arg, n, (fmi2Integer *)value)); break;
        case VS_BOOLEAN: CALL(I, fn, want, fmu.GetBoolean(I->c, vr_arg, n, (fmi2Boolean *)value)); break;
        default: CALL(I, fn, want, fmu.GetString(I->c, vr_arg, n, (fmi2String *)value)); break;
        }
    }
}

/* -- experiment, modes, steps --------------------------------------------------------------- */

static double random_time(double base) {
    static const double OFFSETS[] = {0.0, 0.0, 0.0, 1.5, -2.0};
    switch (pick(8)) {
    case 0: return NAN;
    case 1: return INFINITY;
    default: return base + OFFSETS[pick(5)];
    }
}

static void op_setup(instance *I) {
    double start = random_time(0.0), stop = random_time(start + 1.0);
    int stop_defined = pick(2);
    int want = WANT_OK;
    if (!(I->phase & INST) || !isfinite(start)
        || (stop_defined && !(isfinite(stop) && stop >= start)))
        want = WANT_ERROR;
    CALL(I, "fmi2SetupExperiment", want,
         fmu.SetupExperiment(I->c, pick(2), 1e-6, start, stop_defined, stop));
    if (want == WANT_OK) {
        I->time = start;
        I->stop_defined = stop_defined;
        I->stop = stop;
    }
}

static void op_modes(instance *I) {
    switch (pick(4)) {
    case 0:
        CALL(I, "fmi2EnterInitializationMode", (I->phase & INST) ? WANT_OK : WANT_ERROR,
             fmu.EnterInitializationMode(I->c));
        if (I->phase & INST) I->phase = INIT;
        break;
    case 1:
    case 2: {
        int legal = I->phase == INIT;
        CALL(I, "fmi2ExitInitializationMode", legal ? WANT_OK_OR_ERROR : WANT_ERROR,
             fmu.ExitInitializationMode(I->c));
        exits_ok += succeeded(last_status);
        if (legal && I->phase == INIT) I->phase = SC;
        break;
    }
    default: {
        int legal = I->phase & (SC | SF);
        CALL(I, "fmi2Terminate", legal ? WANT_OK : WANT_ERROR, fmu.Terminate(I->c));
        if (legal) I->phase = TERM;
    }
    }
}

static void reset_oracle(instance *I) {
    I->phase = INST;
    I->time = 0.0;
    I->stop_defined = 0;
    for (int k = 0; k < 5; k++) I->cat[k] = I->logging_at_start;
}

static void op_reset(instance *I) {
    CALL(I, "fmi2Reset", WANT_OK, fmu.Reset(I->c));
    reset_oracle(I);
}

static void op_step(instance *I) {
    static const double GOOD[] = {1e-4, 3e-4, 1e-3, 2.5e-5, 7e-6};
    static const double BAD[] = {0.0, -1e-4, NAN, INFINITY, 1e300, 1e-320, -INFINITY};
    double h = pick(10) < 7 ? GOOD[pick(5)] : BAD[pick(7)];
    double t;
    int want = WANT_OK_OR_ERROR;
    switch (pick(12)) {
    case 0: t = I->time + 1e-3; break;
    case 1: t = I->time - 1.0; break;
    case 2: t = NAN; break;
    case 3: t = INFINITY; break;
    default: t = I->time;
    }
    if (!(I->phase & SC) || !(isfinite(h) && h > 0.0) || !isfinite(t)
        || fabs(t - I->time) > VS_TIME_RTOL * fmax(fabs(I->time), h)
        || (I->stop_defined && t + h > I->stop + VS_TIME_RTOL * fmax(fabs(I->stop), h)))
        want = WANT_ERROR;
    CALL(I, "fmi2DoStep", want, fmu.DoStep(I->c, t, h, pick(2)));
    steps_ok += succeeded(last_status);
    if (want == WANT_OK_OR_ERROR && I->phase == SC) I->time = t + h;
}

static void op_logging(instance *I) {
    static const char *const NAMES[] = {"logAll", "logStatusError", "logStatusWarning",
                                        "logStatusDiscard", "logStatusFatal", "bogus", NULL};
    static const char *const KNOWN[] = {"logStatusWarning", "logStatusDiscard", "logStatusError",
                                        "logStatusFatal", "logAll"};
    fmi2String names[3];
    size_t n = (size_t)pick(4);
    int on = pick(2), want = WANT_OK, null_list = pick(20) == 0, picked[5] = {0};
    for (size_t i = 0; i < n; i++) names[i] = NAMES[pick(7)];
    if (!(I->phase & ANY_STATE)) want = WANT_ERROR;
    else if (n > 0 && null_list) want = WANT_ERROR;
    for (size_t i = 0; i < n && want == WANT_OK; i++) {
        int found = -1;
        for (int k = 0; k < 5 && names[i] != NULL; k++)
            if (strcmp(names[i], KNOWN[k]) == 0) found = k;
        if (found < 0) want = WANT_ERROR;
        else picked[found] = 1;
    }
    CALL(I, "fmi2SetDebugLogging", want,
         fmu.SetDebugLogging(I->c, on, n, null_list ? NULL : names));
    if (want == WANT_OK) {
        for (int k = 0; k < 5; k++)
            if (n == 0 || picked[k]) I->cat[k] = on;
    }
}

/* -- FMU states ----------------------------------------------------------------------------- */

static int owned_index(const instance *I, fmi2FMUstate p) {
    for (int i = 0; i < I->n_states; i++)
        if (I->states[i].p == p) return i;
    return -1;
}

static void forget_state(instance *I, fmi2FMUstate p) {
    int i = owned_index(I, p);
    if (i < 0) return;
    I->states[i] = I->states[--I->n_states];
    if (I->n_freed < MAX_FREED) I->freed[I->n_freed++] = p;
    else I->freed[pick(MAX_FREED)] = p;
}

static void remember_state(instance *I, fmi2FMUstate p, owned_state meta) {
    meta.p = p;
    if (owned_index(I, p) >= 0) I->states[owned_index(I, p)] = meta;
    else if (I->n_states < MAX_STATES) I->states[I->n_states++] = meta;
}

static owned_state current_meta(const instance *I) {
    owned_state m;
    m.p = NULL;
    m.phase = I->phase;
    m.time = I->time;
    m.stop = I->stop;
    m.stop_defined = I->stop_defined;
    return m;
}

/* A state pointer: NULL, one of the instance's, a freed one, or a never-created address. */
static fmi2FMUstate random_state(const instance *I, int null_weight) {
    static int never_created;   /* an address no FMU state can have */
    int roll = pick(10);
    if (roll < null_weight) return NULL;
    if (roll < 8 && I->n_states > 0) return I->states[pick(I->n_states)].p;
    if (roll < 9 && I->n_freed > 0) return I->freed[pick(I->n_freed)];
    return (fmi2FMUstate)&never_created;
}

static void keep_blob(const fmi2Byte *bytes, size_t size, owned_state meta) {
    blob *b = n_blobs < MAX_BLOBS ? &blobs[n_blobs++] : &blobs[pick(MAX_BLOBS)];
    free(b->bytes);
    b->bytes = (fmi2Byte *)malloc(size);
    memcpy(b->bytes, bytes, size);
    b->size = size;
    b->meta = meta;
}

static void op_get_state(instance *I) {
    fmi2FMUstate slot = random_state(I, 6), before = slot;
    int null_slot = pick(20) == 0;
    int want = WANT_OK;
    owned_state meta = current_meta(I);
    if (null_slot || (slot != NULL && owned_index(I, slot) < 0)) want = WANT_ERROR;
    CALL(I, "fmi2GetFMUstate", want, fmu.GetFMUstate(I->c, null_slot ? NULL : &slot));
    if (succeeded(last_status)) {
        if (before != NULL && slot != before) forget_state(I, before);
        remember_state(I, slot, meta);
    }
}

static void op_set_state(instance *I) {
    fmi2FMUstate p = random_state(I, 1);
    int i = p != NULL ? owned_index(I, p) : -1;
    int want = i < 0 ? WANT_ERROR : I->states[i].phase == ERR ? WANT_OK_OR_ERROR : WANT_OK;
    owned_state meta = current_meta(I);
    if (i >= 0) meta = I->states[i];
    CALL(I, "fmi2SetFMUstate", want, fmu.SetFMUstate(I->c, p));
    restores_ok += succeeded(last_status);
    if (i >= 0) {
        I->phase = meta.phase;
        I->time = meta.time;
        I->stop = meta.stop;
        I->stop_defined = meta.stop_defined;
    }
}

static void op_free_state(instance *I) {
    fmi2FMUstate slot = random_state(I, 2);
    int null_slot = pick(20) == 0;
    int want = null_slot || (slot != NULL && owned_index(I, slot) < 0) ? WANT_ERROR : WANT_OK;
    fmi2FMUstate before = slot;
    CALL(I, "fmi2FreeFMUstate", want, fmu.FreeFMUstate(I->c, null_slot ? NULL : &slot));
    if (succeeded(last_status) && before != NULL) {
        if (slot != NULL) mismatch(I, "fmi2FreeFMUstate", "*FMUstate not set to NULL", 0);
        forget_state(I, before);
    }
}

static void op_serialize(instance *I) {
    fmi2FMUstate p = random_state(I, 1);
    int i = p != NULL ? owned_index(I, p) : -1;
    size_t size = 0;
    int null_size = pick(20) == 0;
    CALL(I, "fmi2SerializedFMUstateSize", (i < 0 || null_size) ? WANT_ERROR : WANT_OK,
         fmu.SerializedFMUstateSize(I->c, p, null_size ? NULL : &size));
    if (succeeded(last_status)) {
        size_t given = pick(6) == 0 ? size + (size_t)pick(3) - 1 : size;
        fmi2Byte *buffer = (fmi2Byte *)malloc(size + 2);
        int null_buffer = pick(20) == 0;
        int want = (null_buffer || given != size) ? WANT_ERROR : WANT_OK;
        owned_state meta = I->states[i];
        CALL(I, "fmi2SerializeFMUstate", want,
             fmu.SerializeFMUstate(I->c, p, null_buffer ? NULL : buffer, given));
        if (succeeded(last_status)) keep_blob(buffer, size, meta);
        free(buffer);
    }
}

/* A blob to deserialize: kept (valid), or truncated, corrupted, extended, random, foreign. */
static fmi2Byte *random_blob(size_t *size, int *valid, owned_state *meta) {
    const blob *b = n_blobs > 0 ? &blobs[pick(n_blobs)] : &foreign;
    int kind = n_blobs > 0 ? pick(7) : 5;
    fmi2Byte *out = (fmi2Byte *)malloc(b->size + 8);
    memcpy(out, b->bytes, b->size);
    *size = b->size;
    *meta = b->meta;
    *valid = 0;
    switch (kind) {
    case 0: case 1: *valid = 1; break;
    case 2: *size = (size_t)pick((int)b->size); break;                      /* truncated */
    case 3: out[pick((int)b->size)] ^= (fmi2Byte)(1 + pick(255)); break;  /* corrupted */
    case 4: out[(*size)++] = 0; break;                                      /* extended */
    case 5: memcpy(out, foreign.bytes, foreign.size); *size = foreign.size; break;
    default:
        for (size_t k = 0; k < *size; k++) out[k] = (fmi2Byte)pick(256);   /* random */
    }
    return out;
}

static void op_deserialize(instance *I) {
    size_t size;
    int valid, want;
    owned_state meta;
    fmi2Byte *bytes = random_blob(&size, &valid, &meta);
    fmi2FMUstate slot = random_state(I, 8), before = slot;
    int null_bytes = pick(30) == 0, null_slot = pick(30) == 0;
    want = (!null_bytes && !null_slot && (slot == NULL || owned_index(I, slot) >= 0) && valid)
           ? WANT_OK : WANT_ERROR;
    CALL(I, "fmi2DeSerializeFMUstate", want,
         fmu.DeSerializeFMUstate(I->c, null_bytes ? NULL : bytes, size, null_slot ? NULL : &slot));
    deserialized_ok += succeeded(last_status);
    if (succeeded(last_status)) {
        if (before != NULL && slot != before) forget_state(I, before);
        remember_state(I, slot, meta);
    }
    free(bytes);
}

/* -- what the FMU does not provide, status inquiry, NULL instances -------------------------- */

static void op_unsupported(instance *I) {
    fmi2ValueReference vr = 0;
    fmi2Real x = 0.0;
    fmi2Integer order = 1;
    switch (pick(4)) {
    case 0: CALL(I, "fmi2GetDirectionalDerivative", WANT_ERROR,
                 fmu.GetDirectionalDerivative(I->c, &vr, 1, &vr, 1, &x, &x)); break;
    case 1: CALL(I, "fmi2SetRealInputDerivatives", WANT_ERROR,
                 fmu.SetRealInputDerivatives(I->c, &vr, 1, &order, &x)); break;
    case 2: CALL(I, "fmi2GetRealOutputDerivatives", WANT_ERROR,
                 fmu.GetRealOutputDerivatives(I->c, &vr, 1, &order, &x)); break;
    default: CALL(I, "fmi2CancelStep", WANT_ERROR, fmu.CancelStep(I->c));
    }
}

static void op_status(instance *I) {
    static const int KINDS[] = {0, 1, 2, 3, 7, -1};
    fmi2StatusKind kind = (fmi2StatusKind)KINDS[pick(6)];
    int null_value = pick(20) == 0, which = pick(5), want;
    int valid_kind = (int)kind >= 0 && (int)kind <= 3;
    static const int OWN_KIND[] = {-2, 2, -2, 3, -2};   /* kinds answered OK, per function */
    fmi2Status status_value;
    fmi2Real real_value = -1.0;
    fmi2Integer int_value;
    fmi2Boolean bool_value = fmi2True;
    fmi2String string_value;
    if (!(I->phase & AFTER_INIT) || null_value || !valid_kind) want = WANT_ERROR;
    else want = (int)kind == OWN_KIND[which] ? WANT_OK : WANT_DISCARD;
    switch (which) {
    case 0: CALL(I, "fmi2GetStatus", want,
                 fmu.GetStatus(I->c, kind, null_value ? NULL : &status_value)); break;
    case 1:
        CALL(I, "fmi2GetRealStatus", want,
             fmu.GetRealStatus(I->c, kind, null_value ? NULL : &real_value));
        if (want == WANT_OK && real_value != I->time)
            mismatch(I, "fmi2GetRealStatus", "fmi2LastSuccessfulTime is not the current time", 0);
        break;
    case 2: CALL(I, "fmi2GetIntegerStatus", want,
                 fmu.GetIntegerStatus(I->c, kind, null_value ? NULL : &int_value)); break;
    case 3:
        CALL(I, "fmi2GetBooleanStatus", want,
             fmu.GetBooleanStatus(I->c, kind, null_value ? NULL : &bool_value));
        if (want == WANT_OK && bool_value != fmi2False)
            mismatch(I, "fmi2GetBooleanStatus", "fmi2Terminated should be false", 0);
        break;
    default: CALL(I, "fmi2GetStringStatus", want,
                  fmu.GetStringStatus(I->c, kind, null_value ? NULL : &string_value));
    }
}

static void op_null_instance(void) {
    fmi2Real x = 0.0;
    fmi2ValueReference vr = 0;
    fmi2FMUstate s = NULL;
    int status;
    switch (pick(5)) {
    case 0: status = fmu.DoStep(NULL, 0.0, 1e-4, fmi2True); break;
    case 1: status = fmu.SetReal(NULL, &vr, 1, &x); break;
    case 2: status = fmu.GetFMUstate(NULL, &s); break;
    case 3: status = fmu.Reset(NULL); break;
    default: status = fmu.ExitInitializationMode(NULL);
    }
    calls++;
    null_instance_calls++;
    if (status != fmi2Error) {
        mismatches++;
        fprintf(stderr, "MISMATCH: a call with a NULL instance answered %d\n", status);
    }
    fmu.FreeInstance(NULL);
}

/* -- guided calls: legal in the current state, with valid arguments (deep sequences) --------- */

/* Set one input (or, before initialization ends, a parameter) to a value near its start. */
static void set_near_start(instance *I, int parameters) {
    for (int tries = 0; tries < 8; tries++) {
        fmi2ValueReference vr = (fmi2ValueReference)pick((int)VS_TABLE.n_variables);
        const vs_variable *v = &VS_TABLE.variables[vr];
        if (!(v->causality == VS_INPUT || (parameters && v->causality == VS_PARAMETER))) continue;
        if (v->type == VS_REAL) {
            fmi2Real x = isfinite(v->start) ? v->start * (1.0 + 0.1 * (uniform() - 0.5)) : 0.0;
            if (v->causality == VS_INPUT) x = v->start + 20.0 * (uniform() - 0.5);
            CALL(I, "fmi2SetReal", predict_access(I, 1, VS_REAL, &vr, 1, &x, &x),
                 fmu.SetReal(I->c, &vr, 1, &x));
        } else if (v->type == VS_INTEGER) {
            fmi2Integer x = (fmi2Integer)v->start;
            double d = (double)x;
            if (v->n_choices > 0) x = v->choices[pick((int)v->n_choices)], d = (double)x;
            CALL(I, "fmi2SetInteger", predict_access(I, 1, VS_INTEGER, &vr, 1, &x, &d),
                 fmu.SetInteger(I->c, &vr, 1, &x));
        }
        return;
    }
}

static void get_outputs(instance *I) {
    fmi2ValueReference vr[8];
    fmi2Real x[8];
    double unused[8] = {0};
    size_t n = 0;
    for (size_t i = 0; i < VS_TABLE.n_variables && n < 8; i++)
        if (VS_TABLE.variables[i].causality == VS_OUTPUT && VS_TABLE.variables[i].type == VS_REAL)
            vr[n++] = (fmi2ValueReference)i;
    CALL(I, "fmi2GetReal", predict_access(I, 0, VS_REAL, vr, n, x, unused),
         fmu.GetReal(I->c, vr, n, x));
}

static void op_guided(instance *I) {
    static const double STEPS[] = {1e-4, 3e-4, 1e-3, 2.5e-5};
    switch (I->phase) {
    case INST:
        if (pick(3) == 0) set_near_start(I, 1);
        else if (pick(2)) {
            CALL(I, "fmi2SetupExperiment", WANT_OK,
                 fmu.SetupExperiment(I->c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
            I->time = 0.0;
            I->stop_defined = 0;
        } else {
            CALL(I, "fmi2EnterInitializationMode", WANT_OK, fmu.EnterInitializationMode(I->c));
            if (succeeded(last_status)) I->phase = INIT;
        }
        break;
    case INIT:
        if (pick(3) == 0) set_near_start(I, 1);
        else if (pick(3) == 0) get_outputs(I);
        else {
            CALL(I, "fmi2ExitInitializationMode", WANT_OK_OR_ERROR,
                 fmu.ExitInitializationMode(I->c));
            exits_ok += succeeded(last_status);
            if (succeeded(last_status)) I->phase = SC;
        }
        break;
    case SC: {
        int roll = pick(10);
        if (roll < 3) set_near_start(I, 0);
        else if (roll < 5) get_outputs(I);
        else {
            double h = STEPS[pick(4)];
            CALL(I, "fmi2DoStep", WANT_OK_OR_ERROR, fmu.DoStep(I->c, I->time, h, fmi2True));
            steps_ok += succeeded(last_status);
            if (succeeded(last_status)) I->time += h;
        }
        break;
    }
    case TERM:
        if (pick(2)) get_outputs(I);
        else op_reset(I);
        break;
    default:
        if (pick(2)) op_reset(I);
        else op_set_state(I);
    }
}

/* -- sequences ------------------------------------------------------------------------------ */

/* fmi2Instantiate with (mostly) good and (sometimes) bad arguments; NULL when refused. */
static int instantiate(instance *I) {
    fmi2CallbackFunctions cb;
    const fmi2CallbackFunctions *cb_arg = &cb;
    const char *name = "fuzz", *guid = VS_TABLE.guid;
    fmi2Type type = fmi2CoSimulation;
    int bad = pick(7) == 0 ? 1 + pick(8) : 0, count0;
    memset(I, 0, sizeof *I);
    cb = host_callbacks(&I->log);
    switch (bad) {
    case 1: name = NULL; break;
    case 2: name = ""; break;
    case 3: guid = "{not-this-fmu}"; break;
    case 4: guid = NULL; break;
    case 5: type = fmi2ModelExchange; break;
    case 6: cb.allocateMemory = NULL; break;
    case 7: cb_arg = NULL; break;
    case 8: cb.logger = NULL; break;
    default: break;
    }
    I->logging_at_start = pick(2);
    count0 = I->log.count;
    I->c = fmu.Instantiate(name, type, guid, NULL, cb_arg, fmi2False, I->logging_at_start);
    calls++;
    if (bad) {
        instantiations_refused++;
        if (I->c != NULL) {
            mismatches++;
            fprintf(stderr, "MISMATCH: fmi2Instantiate accepted bad argument %d\n", bad);
            fmu.FreeInstance(I->c);
        } else if (bad != 7 && bad != 8 && I->log.count == count0) {
            mismatches++;
            fprintf(stderr, "MISMATCH: fmi2Instantiate refused argument %d silently\n", bad);
        }
        messages += I->log.count - count0;
        return 0;
    }
    if (I->c == NULL) {
        mismatches++;
        fprintf(stderr, "MISMATCH: fmi2Instantiate failed: %s\n", I->log.last);
        return 0;
    }
    reset_oracle(I);
    return 1;
}

/* After any sequence, FMI says fmi2Reset makes the instance usable again. */
static void check_usable(instance *I) {
    long before = mismatches;
    op_reset(I);
    CALL(I, "fmi2SetupExperiment", WANT_OK,
         fmu.SetupExperiment(I->c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CALL(I, "fmi2EnterInitializationMode", WANT_OK, fmu.EnterInitializationMode(I->c));
    CALL(I, "fmi2ExitInitializationMode", WANT_OK, fmu.ExitInitializationMode(I->c));
    for (int k = 0; k < 3; k++)
        CALL(I, "fmi2DoStep", WANT_OK, fmu.DoStep(I->c, k * 1e-4, 1e-4, fmi2True));
    if (mismatches == before) sequences_usable++;
}

static void run_sequence(int length) {
    instance I;
    if (!instantiate(&I)) return;
    for (int k = 0; k < length; k++) {
        int roll = pick(100);
        if (pick(2)) op_guided(&I);   /* half the calls follow the rules, half are random */
        else if (roll < 30) op_access(&I);
        else if (roll < 34) op_setup(&I);
        else if (roll < 46) op_modes(&I);
        else if (roll < 60) op_step(&I);
        else if (roll < 64) op_reset(&I);
        else if (roll < 67) op_logging(&I);
        else if (roll < 73) op_get_state(&I);
        else if (roll < 78) op_set_state(&I);
        else if (roll < 82) op_free_state(&I);
        else if (roll < 87) op_serialize(&I);
        else if (roll < 93) op_deserialize(&I);
        else if (roll < 95) op_unsupported(&I);
        else if (roll < 99) op_status(&I);
        else op_null_instance();
    }
    check_usable(&I);
    fmu.FreeInstance(I.c);   /* also frees the states still held */
}

/* The state blob of another native FMU (a valid blob of the wrong model). */
static int load_foreign(const char *path, const char *guid) {
    fmu_api other;
    fmu_log log = {0};
    fmi2CallbackFunctions cb = host_callbacks(&log);
    fmi2Component c;
    fmi2FMUstate s = NULL;
    if (!fmu_load(&other, path)) return 0;
    c = other.Instantiate("foreign", fmi2CoSimulation, guid, NULL, &cb, fmi2False, fmi2False);
    if (c == NULL || other.GetFMUstate(c, &s) != fmi2OK
        || other.SerializedFMUstateSize(c, s, &foreign.size) != fmi2OK)
        return 0;
    foreign.bytes = (fmi2Byte *)malloc(foreign.size);
    if (other.SerializeFMUstate(c, s, foreign.bytes, foreign.size) != fmi2OK) return 0;
    other.FreeInstance(c);
    dlclose(other.handle);
    return 1;
}

int main(int argc, char **argv) {
    int sequences;
    if (argc != 6) {
        fprintf(stderr, "usage: %s LIBRARY FOREIGN_LIBRARY FOREIGN_GUID SEQUENCES SEED\n", argv[0]);
        return 2;
    }
    sequences = atoi(argv[4]);
    rng_state = (uint64_t)strtoull(argv[5], NULL, 10) * 0x9E3779B97F4A7C15ULL + 1;
    if (!fmu_load(&fmu, argv[1]) || !load_foreign(argv[2], argv[3])) return 2;
    for (int i = 0; i < sequences; i++) run_sequence(40 + pick(40));
    for (int i = 0; i < n_blobs; i++) free(blobs[i].bytes);
    free(foreign.bytes);
    printf("{\"sequences\": %d, \"calls\": %ld, \"illegal\": %ld, \"errors_answered\": %ld, "
           "\"physics_errors\": %ld, \"discards\": %ld, \"messages\": %ld, "
           "\"null_instance_calls\": %ld, \"instantiations_refused\": %ld, "
           "\"sequences_usable\": %ld, \"steps_ok\": %ld, \"exits_ok\": %ld, "
           "\"restores_ok\": %ld, \"deserialized_ok\": %ld, \"live_allocations\": %ld, "
           "\"mismatches\": %ld}\n",
           sequences, calls, illegal, errors_answered, physics_errors, discards, messages,
           null_instance_calls, instantiations_refused, sequences_usable, steps_ok, exits_ok,
           restores_ok, deserialized_ok, host_live_allocations, mismatches);
    dlclose(fmu.handle);
    return mismatches == 0 && host_live_allocations == 0 ? 0 : 1;
}
