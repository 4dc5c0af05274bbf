/* FMU state blobs of the native layer: one self-checking byte format, used for the in-memory
 * FMU states (fmi2GetFMUstate) and their serialized form alike.
 *
 * Layout, every number little-endian, doubles as IEEE-754 binary64 bit patterns:
 *   magic "VSN2STAT" | u32 format version | u32 model state version | u64 total length |
 *   u64 layout hash | u16 n + model identifier | u16 n + GUID |
 *   u8 phase | u8 configured | u8 stop time defined | u8 0 |
 *   f64 time | f64 start time | f64 stop time |
 *   u32 n + f64 values[n] (one per value reference) | u32 m + f64 model state[m] |
 *   u64 FNV-1a checksum of all preceding bytes
 * Every read is bounds-checked, so a truncated, corrupted or foreign blob is refused with a
 * reason and never read past its end. Pure C99.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "vs_layer.h"

static const unsigned char MAGIC[8] = {'V', 'S', 'N', '2', 'S', 'T', 'A', 'T'};
#define FORMAT_VERSION 1u
#define FIXED_HEADER 32u   /* magic, versions, length, layout hash */

/* -- writing --------------------------------------------------------------------------------- */

typedef struct {
    unsigned char *out;   /* NULL: only count */
    size_t pos;
} writer;

static void put_bytes(writer *w, const void *p, size_t n) {
    if (w->out != NULL && n > 0) memcpy(w->out + w->pos, p, n);
    w->pos += n;
}

static void put_uint(writer *w, uint64_t x, unsigned bytes) {
    unsigned char b[8];
    for (unsigned i = 0; i < bytes; i++) b[i] = (unsigned char)(x >> (8 * i));
    put_bytes(w, b, bytes);
}

static void put_f64(writer *w, double x) {
    uint64_t bits;
    memcpy(&bits, &x, sizeof bits);
    put_uint(w, bits, 8);
}

static void put_text(writer *w, const char *text) {
    size_t n = strlen(text);
    put_uint(w, n, 2);
    put_bytes(w, text, n);
}

static uint64_t fnv1a(const unsigned char *p, size_t n) {
    uint64_t h = 0xcbf29ce484222325ULL;
    for (size_t i = 0; i < n; i++) {
        h ^= p[i];
        h *= 0x100000001b3ULL;
    }
    return h;
}

/* 1 if the model holds the instance's current state. A model configured in initialization mode
 * from parameters that were set again since holds a stale initial state, whose size may not
 * even match the new parameters (the string's memory depends on its law): such a blob records
 * the model as not configured, and the restored instance rebuilds it from the restored
 * parameters when it needs it. */
static int holds_current_state(const vs_instance *s) {
    return s->configured
           && !(s->parameters_changed
                && !(s->phase & (VS_STEP_COMPLETE | VS_STEP_FAILED | VS_TERMINATED)));
}

/* Write the state of s into out (NULL: nothing written); returns the blob's length. */
size_t vs_state_encode(const vs_instance *s, unsigned char *out) {
    writer w = {out, 0};
    const int configured = holds_current_state(s);
    size_t n_state = configured ? s->state_buffer_size : 0;
    put_bytes(&w, MAGIC, sizeof MAGIC);
    put_uint(&w, FORMAT_VERSION, 4);
    put_uint(&w, VS_MODEL.state_version, 4);
    put_uint(&w, 0, 8);                       /* total length, patched below */
    put_uint(&w, VS_TABLE.layout_hash, 8);
    put_text(&w, VS_TABLE.model_identifier);
    put_text(&w, VS_TABLE.guid);
    put_uint(&w, (uint64_t)s->phase, 1);
    put_uint(&w, configured ? 1u : 0u, 1);
    put_uint(&w, s->stop_time_defined ? 1u : 0u, 1);
    put_uint(&w, 0, 1);
    put_f64(&w, s->time);
    put_f64(&w, s->start_time);
    put_f64(&w, s->stop_time);
    put_uint(&w, VS_TABLE.n_variables, 4);
    for (size_t i = 0; i < VS_TABLE.n_variables; i++) put_f64(&w, s->values[i]);
    put_uint(&w, n_state, 4);
    if (n_state > 0) {
        VS_MODEL.save_state(s->data, s->state_buffer);
        for (size_t i = 0; i < n_state; i++) put_f64(&w, s->state_buffer[i]);
    }
    if (out != NULL) {
        writer length = {out + 16, 0};
        put_uint(&length, w.pos + 8, 8);
        put_uint(&w, fnv1a(out, w.pos), 8);
    } else {
        w.pos += 8;
    }
    return w.pos;
}

/* -- reading --------------------------------------------------------------------------------- */

typedef struct {
    const unsigned char *p;
    size_t size, pos;
    int ok;               /* 0 once a read went past the end */
} reader;

static const unsigned char *take(reader *r, size_t n) {
    if (!r->ok || n > r->size - r->pos) {
        r->ok = 0;
        return NULL;
    }
    r->pos += n;
    return r->p + r->pos - n;
}

static uint64_t get_uint(reader *r, unsigned bytes) {
    const unsigned char *b = take(r, bytes);
    uint64_t x = 0;
    if (b == NULL) return 0;
    for (unsigned i = 0; i < bytes; i++) x |= (uint64_t)b[i] << (8 * i);
    return x;
}

static double get_f64(reader *r) {
    uint64_t bits = get_uint(r, 8);
    double x;
    memcpy(&x, &bits, sizeof x);
    return x;
}

/* 1 if the next text field equals expected. */
static int text_is(reader *r, const char *expected) {
    size_t n = (size_t)get_uint(r, 2);
    const unsigned char *b = take(r, n);
    return b != NULL && n == strlen(expected) && memcmp(b, expected, n) == 0;
}

static int valid_phase(uint64_t code) {
    return code == VS_INSTANTIATED || code == VS_INITIALIZATION_MODE || code == VS_STEP_COMPLETE
        || code == VS_STEP_FAILED || code == VS_TERMINATED || code == VS_ERROR_STATE;
}

/* Integer and Boolean values are stored as doubles: integral and within fmi2Integer. */
static int representable(const vs_variable *v, double x) {
    if (v->type == VS_REAL) return 1;
    return isfinite(x) && x == floor(x) && x >= -2147483648.0 && x <= 2147483647.0;
}

static int check_values(reader *r, char *why, size_t why_size) {
    size_t n = (size_t)get_uint(r, 4);
    if (r->ok && n != VS_TABLE.n_variables) {
        snprintf(why, why_size, "the FMU state holds %lu variables, %s has %lu", (unsigned long)n,
                 VS_TABLE.model_identifier, (unsigned long)VS_TABLE.n_variables);
        return 0;
    }
    for (size_t i = 0; i < VS_TABLE.n_variables && r->ok; i++) {
        const vs_variable *v = &VS_TABLE.variables[i];
        double x = get_f64(r);
        int settable = v->causality == VS_PARAMETER || v->causality == VS_INPUT;
        if (r->ok && (!representable(v, x) || (settable && !vs_value_allowed(v, x)))) {
            char text[256];
            vs_value_text(v, x, text, sizeof text);
            snprintf(why, why_size, "the FMU state is inconsistent: %s", text);
            return 0;
        }
    }
    return 1;
}

/* 1 if blob[0:size] is a complete, intact state of this FMU; else 0 with the reason in why. */
static int check(const unsigned char *blob, size_t size, char *why, size_t why_size) {
    reader r = {blob, size, 0, 1};
    const unsigned char *magic = take(&r, sizeof MAGIC);
    uint64_t version, length, phase, configured, stop_defined;
    if (magic == NULL || memcmp(magic, MAGIC, sizeof MAGIC) != 0) {
        snprintf(why, why_size, "the %lu bytes are not an FMU state of a viscostring native FMU "
                 "(bad magic)", (unsigned long)size);
        return 0;
    }
    version = get_uint(&r, 4);
    if (r.ok && version != FORMAT_VERSION) {
        snprintf(why, why_size, "FMU state format version %lu is not supported (this FMU reads "
                 "version %u)", (unsigned long)version, FORMAT_VERSION);
        return 0;
    }
    (void)get_uint(&r, 4);
    length = get_uint(&r, 8);
    if (!r.ok || length != size || size < FIXED_HEADER + 8) {
        snprintf(why, why_size, "the FMU state is truncated or has trailing bytes (%lu bytes "
                 "given, its header says %lu)", (unsigned long)size, (unsigned long)length);
        return 0;
    }
    {
        reader tail = {blob, size, size - 8, 1};
        if (get_uint(&tail, 8) != fnv1a(blob, size - 8)) {
            snprintf(why, why_size, "the FMU state is corrupt (checksum mismatch)");
            return 0;
        }
    }
    r.size = size - 8;   /* the checksum is not part of the content */
    {
        reader id = {blob, size - 8, 12, 1};
        uint64_t state_version = get_uint(&id, 4);
        uint64_t layout;
        (void)get_uint(&id, 8);
        layout = get_uint(&id, 8);
        if (!text_is(&id, VS_TABLE.model_identifier)) {
            snprintf(why, why_size, "the FMU state belongs to another model, not %s",
                     VS_TABLE.model_identifier);
            return 0;
        }
        if (!text_is(&id, VS_TABLE.guid)) {
            snprintf(why, why_size, "the FMU state comes from another build of %s (its GUID "
                     "differs from %s)", VS_TABLE.model_identifier, VS_TABLE.guid);
            return 0;
        }
        if (layout != VS_TABLE.layout_hash || state_version != VS_MODEL.state_version) {
            snprintf(why, why_size, "the FMU state has a different variable or state layout");
            return 0;
        }
        r.pos = id.pos;
    }
    phase = get_uint(&r, 1);
    configured = get_uint(&r, 1);
    stop_defined = get_uint(&r, 1);
    (void)get_uint(&r, 1);
    if (r.ok && (!valid_phase(phase) || configured > 1 || stop_defined > 1
                 || (!configured && (phase & (VS_STEP_COMPLETE | VS_STEP_FAILED | VS_TERMINATED))))) {
        snprintf(why, why_size, "the FMU state is inconsistent (phase %lu, configured %lu)",
                 (unsigned long)phase, (unsigned long)configured);
        return 0;
    }
    {
        double time = get_f64(&r), start = get_f64(&r), stop = get_f64(&r);
        if (r.ok && (!isfinite(time) || !isfinite(start) || (stop_defined && !isfinite(stop)))) {
            snprintf(why, why_size, "the FMU state is inconsistent (non-finite time)");
            return 0;
        }
    }
    if (!check_values(&r, why, why_size)) return 0;
    {
        size_t m = (size_t)get_uint(&r, 4);
        if (r.ok && (m > (r.size - r.pos) / 8 || (!configured && m != 0))) {
            snprintf(why, why_size, "the FMU state is truncated (model state of %lu values)",
                     (unsigned long)m);
            return 0;
        }
        r.pos += r.ok ? 8 * m : 0;
    }
    if (!r.ok || r.pos != r.size) {
        snprintf(why, why_size, "the FMU state is truncated or corrupt (content ends at byte %lu "
                 "of %lu)", (unsigned long)r.pos, (unsigned long)r.size);
        return 0;
    }
    return 1;
}

int vs_state_check(vs_instance *s, const unsigned char *blob, size_t size) {
    char why[400];
    if (check(blob, size, why, sizeof why)) return 1;
    vs_fail(s, fmi2Error, "%s", why);
    return 0;
}

/* Make a checked blob the instance's state: variables, time, phase, then the model rebuilt from
 * the restored parameters with its dynamic state loaded. */
fmi2Status vs_state_apply(vs_instance *s, const unsigned char *blob, size_t size) {
    reader r = {blob, size - 8, 12 + 4 + 8 + 8, 1};
    vs_phase phase;
    int configured;
    size_t n_state;
    fmi2Status status;
    if (!vs_state_check(s, blob, size)) return fmi2Error;
    (void)text_is(&r, VS_TABLE.model_identifier);
    (void)text_is(&r, VS_TABLE.guid);
    phase = (vs_phase)get_uint(&r, 1);
    configured = (int)get_uint(&r, 1);
    s->stop_time_defined = (int)get_uint(&r, 1);
    (void)get_uint(&r, 1);
    s->time = get_f64(&r);
    s->start_time = get_f64(&r);
    s->stop_time = get_f64(&r);
    (void)get_uint(&r, 4);
    for (size_t i = 0; i < VS_TABLE.n_variables; i++) s->values[i] = get_f64(&r);
    n_state = (size_t)get_uint(&r, 4);
    s->outputs_valid = 0;
    s->parameters_changed = 1;
    s->phase = phase;
    if (!configured) {
        if (s->configured && VS_MODEL.release != NULL) VS_MODEL.release(s, s->data);
        s->configured = 0;
        return fmi2OK;
    }
    status = vs_configure(s);   /* a warning of the model (e.g. on its parameters) stands */
    if (status > fmi2Warning) return fmi2Error;
    if (n_state != s->state_buffer_size && VS_MODEL.fit_state != NULL
        && VS_MODEL.fit_state(s, s->data, n_state) && vs_fit_state_buffer(s) != fmi2OK)
        return fmi2Error;
    if (n_state != s->state_buffer_size) {
        return vs_fail(s, fmi2Error, "the FMU state holds %lu model state values, the model "
                       "configured from its parameters has %lu", (unsigned long)n_state,
                       (unsigned long)s->state_buffer_size);
    }
    for (size_t i = 0; i < n_state; i++) s->state_buffer[i] = get_f64(&r);
    if (n_state > 0 && VS_MODEL.load_state(s, s->data, s->state_buffer) >= VS_FMU_ERROR) {
        s->phase = VS_ERROR_STATE;
        return fmi2Error;
    }
    return r.ok ? status : vs_fail(s, fmi2Error, "the FMU state could not be read");
}
