/* Logging, memory, value checks and number formatting of the native FMI 2.0 layer. Pure C99. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "vs_layer.h"

#define VS_MESSAGE_SIZE 1024

static const char *const CATEGORY_NAMES[VS_N_LOG_CATEGORIES] = {
    "logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal", "logAll"};

/* -- logging --------------------------------------------------------------------------------- */

static int category_of(fmi2Status status) {
    switch (status) {
    case fmi2Warning: return VS_LOG_WARNING;
    case fmi2Discard: return VS_LOG_DISCARD;
    case fmi2Error: return VS_LOG_ERROR;
    case fmi2Fatal: return VS_LOG_FATAL;
    default: return VS_LOG_ALL;
    }
}

/* The FMI logger takes a printf format: every '%' of the text is doubled. */
static void escape_percent(const char *in, char *out, size_t size) {
    size_t j = 0;
    for (size_t i = 0; in[i] != '\0' && j + 2 < size; i++) {
        out[j++] = in[i];
        if (in[i] == '%') out[j++] = '%';
    }
    out[j] = '\0';
}

void vs_log_raw(fmi2CallbackLogger logger, fmi2ComponentEnvironment env, const char *name,
                int category_on, fmi2Status status, const char *text) {
    char escaped[2 * VS_MESSAGE_SIZE];
    /* Error and Fatal are always reported (FMI 2.0 section 2.1.3: the logger "was called");
     * Warning, Discard and information only when their category is enabled. */
    if (logger == NULL || (status < fmi2Error && !category_on)) return;
    escape_percent(text, escaped, sizeof escaped);
    logger(env, name != NULL ? name : "?", status, CATEGORY_NAMES[category_of(status)], escaped);
}

/* "fmi2Xxx: " or, for a step, "fmi2DoStep at t = 0.1 s failed: " (by the message's status). */
static void format_prefix(const vs_instance *s, fmi2Status status, char *out, size_t size) {
    vs_repr_buf t;
    const char *words = ": ";
    if (s->call_words == VS_WORDS_PLAIN) {
        snprintf(out, size, "%s: ", s->call);
        return;
    }
    if (s->call_words == VS_WORDS_REJECTED || status == fmi2Discard) words = " rejected: ";
    else if (status >= fmi2Error) words = " failed: ";
    snprintf(out, size, "%s at t = %s s%s", s->call, vs_repr(s->call_time, &t), words);
}

static void emit(vs_instance *s, fmi2Status status, const char *format, va_list args) {
    char prefix[VS_PREFIX_SIZE], body[VS_MESSAGE_SIZE], text[VS_MESSAGE_SIZE + VS_PREFIX_SIZE];
    int category = category_of(status);
    int on = s->category_on[category] || s->category_on[VS_LOG_ALL];
    if (status < fmi2Error && !on) return;   /* nothing to format */
    format_prefix(s, status, prefix, sizeof prefix);
    vsnprintf(body, sizeof body, format, args);
    snprintf(text, sizeof text, "%s%s", prefix, body);
    vs_log_raw(s->logger, s->environment, s->name, on, status, text);
}

void vs_log(vs_ctx *ctx, vs_fmu_status status, const char *format, ...) {
    va_list args;
    va_start(args, format);
    emit(ctx, (fmi2Status)status, format, args);
    va_end(args);
}

fmi2Status vs_fail(vs_instance *s, fmi2Status status, const char *format, ...) {
    va_list args;
    va_start(args, format);
    emit(s, status, format, args);
    va_end(args);
    if (status == fmi2Error && s->phase != VS_FATAL_STATE) s->phase = VS_ERROR_STATE;
    if (status == fmi2Fatal) s->phase = VS_FATAL_STATE;
    return status;
}

void vs_enter_call(vs_instance *s, const char *function) {
    s->call = function;
    s->call_words = VS_WORDS_PLAIN;
}

/* -- memory ---------------------------------------------------------------------------------- */

void *vs_calloc(vs_ctx *ctx, size_t n, size_t size) {
    if (n == 0 || size == 0 || n > (size_t)-1 / size) return NULL;
    return ctx->allocate(n, size);
}

void vs_free(vs_ctx *ctx, void *p) {
    if (p != NULL) ctx->release_memory(p);
}

/* -- number formatting ----------------------------------------------------------------------- */

/* Replace the locale's decimal separator (snprintf and strtod follow the C locale of the host
 * process) by '.', so messages read the same everywhere. */
static void dot_decimal(char *text) {
    for (char *p = text; *p != '\0'; p++) {
        if (!((*p >= '0' && *p <= '9') || *p == '-' || *p == '+' || *p == 'e')) *p = '.';
    }
}

const char *vs_repr(double x, vs_repr_buf *buf) {
    char sci[40], digits[24];
    int precision, exponent, n = 0, point;
    char *out = buf->text;
    if (isnan(x)) return strcpy(out, "nan");
    if (isinf(x)) return strcpy(out, x > 0 ? "inf" : "-inf");
    /* Shortest round-trip digits, as Python's repr (17 significant digits always suffice). */
    for (precision = 1; precision <= 17; precision++) {
        snprintf(sci, sizeof sci, "%.*e", precision - 1, x);
        if (strtod(sci, NULL) == x) break;
    }
    dot_decimal(sci);
    {
        const char *p = sci;
        if (*p == '-') p++;
        for (; *p != 'e' && *p != '\0'; p++)
            if (*p >= '0' && *p <= '9' && n < (int)sizeof digits - 1) digits[n++] = *p;
        digits[n] = '\0';
        exponent = (*p == 'e') ? atoi(p + 1) : 0;
    }
    while (n > 1 && digits[n - 1] == '0') digits[--n] = '\0';
    if (signbit(x)) *out++ = '-';
    point = exponent + 1;   /* digits d1 d2 ... are 0.d1d2... x 10^point */
    if (point <= -4 || point > 16) {
        /* d[.ddd]e[+-]XX with at least two exponent digits */
        *out++ = digits[0];
        if (n > 1) {
            *out++ = '.';
            memcpy(out, digits + 1, (size_t)(n - 1));
            out += n - 1;
        }
        char tail[16];   /* |exponent| <= 324 */
        snprintf(tail, sizeof tail, "e%c%02d", exponent < 0 ? '-' : '+',
                 exponent < 0 ? -exponent : exponent);
        strcpy(out, tail);
    } else if (point <= 0) {
        *out++ = '0';
        *out++ = '.';
        for (int i = 0; i < -point; i++) *out++ = '0';
        memcpy(out, digits, (size_t)n + 1);
    } else if (point >= n) {
        memcpy(out, digits, (size_t)n);
        out += n;
        for (int i = n; i < point; i++) *out++ = '0';
        strcpy(out, ".0");
    } else {
        memcpy(out, digits, (size_t)point);
        out += point;
        *out++ = '.';
        memcpy(out, digits + point, (size_t)(n - point) + 1);
    }
    return buf->text;
}

/* -- values ---------------------------------------------------------------------------------- */

/* 1 if x is an allowed value of v (table.check_value), else 0. */
int vs_value_allowed(const vs_variable *v, double x) {
    if (v->type == VS_BOOLEAN) return x == 0.0 || x == 1.0;
    if (!isfinite(x)) return 0;
    if (v->type == VS_INTEGER && x != floor(x)) return 0;
    if (v->n_choices > 0) {
        for (size_t i = 0; i < v->n_choices; i++)
            if ((double)v->choices[i] == x) return 1;
        return 0;
    }
    if (v->has_min && (x < v->min || (v->min_open && x == v->min))) return 0;
    if (v->has_max && (x > v->max || (v->max_open && x == v->max))) return 0;
    return 1;
}

/* "name = value unit is not allowed (allowed range: ...)", as table.check_value words it. */
void vs_value_text(const vs_variable *v, double x, char *out, size_t size) {
    vs_repr_buf buf;
    char number[48];
    if (v->type == VS_REAL) {
        snprintf(number, sizeof number, "%s", vs_repr(x, &buf));
    } else if (isfinite(x) && fabs(x) < 1e18) {
        snprintf(number, sizeof number, "%.0f", x);
    } else {
        snprintf(number, sizeof number, "%s", vs_repr(x, &buf));
    }
    snprintf(out, size, "%s = %s%s is not allowed (allowed range: %s)", v->name, number,
             v->unit_suffix, v->range_text);
}

/* Host-provided text in a message: printable ASCII only, at most size - 1 characters. */
void vs_sanitize(const char *in, char *out, size_t size) {
    size_t j = 0;
    if (in == NULL) in = "(NULL)";
    for (size_t i = 0; in[i] != '\0' && j + 1 < size; i++) {
        unsigned char c = (unsigned char)in[i];
        out[j++] = (c >= 32 && c < 127 && c != '%') ? (char)c : '?';
    }
    out[j] = '\0';
}

/* -- states ---------------------------------------------------------------------------------- */

const char *vs_phase_name(vs_phase phase) {
    switch (phase) {
    case VS_INSTANTIATED: return "instantiated";
    case VS_INITIALIZATION_MODE: return "initialization mode";
    case VS_STEP_COMPLETE: return "step complete";
    case VS_STEP_FAILED: return "step failed";
    case VS_TERMINATED: return "terminated";
    case VS_ERROR_STATE: return "error";
    case VS_FATAL_STATE: return "fatal";
    }
    return "unknown";
}

/* "instantiated, initialization mode, ..." for a mask of phases. */
void vs_phase_list(int mask, char *out, size_t size) {
    size_t used = 0;
    out[0] = '\0';
    for (int bit = 1; bit <= VS_FATAL_STATE; bit <<= 1) {
        if (!(mask & bit)) continue;
        int n = snprintf(out + used, size - used, "%s%s", used ? ", " : "",
                         vs_phase_name((vs_phase)bit));
        if (n < 0 || (size_t)n >= size - used) break;
        used += (size_t)n;
    }
}
