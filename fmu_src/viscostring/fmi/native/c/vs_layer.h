/* Internals of the FMI 2.0 layer shared by vs_fmi2.c, vs_state.c and vs_util.c (not for models).
 * Pure C99.
 */
#ifndef VS_LAYER_H
#define VS_LAYER_H

#include <stddef.h>
#include <stdint.h>

#include "fmi2Functions.h"
#include "vs_model.h"

/* FMI 2.0 co-simulation states (FMI 2.0.4, section 4.2.4). stepInProgress and stepCanceled
 * belong to asynchronous doStep, which this FMU does not offer (canRunAsynchronuously =
 * false), so no call ever enters them. */
typedef enum {
    VS_INSTANTIATED = 1 << 0,
    VS_INITIALIZATION_MODE = 1 << 1,
    VS_STEP_COMPLETE = 1 << 2,
    VS_STEP_FAILED = 1 << 3,
    VS_TERMINATED = 1 << 4,
    VS_ERROR_STATE = 1 << 5,
    VS_FATAL_STATE = 1 << 6
} vs_phase;

#define VS_ALL_PHASES 0x7F

/* Log categories of the table (fmi/table.py LOG_CATEGORIES), in this order. */
enum { VS_LOG_WARNING, VS_LOG_DISCARD, VS_LOG_ERROR, VS_LOG_FATAL, VS_LOG_ALL, VS_N_LOG_CATEGORIES };

/* One FMU state: an immutable serialized blob (vs_state.c format), owned by its instance. */
typedef struct vs_fmu_state {
    struct vs_fmu_state *next;
    size_t size;
    unsigned char bytes[];       /* C99 flexible array member */
} vs_fmu_state;

#define VS_INSTANCE_MAGIC 0x56534E4154495645ULL  /* "VSNATIVE" */
#define VS_PREFIX_SIZE 160   /* longest message prefix */

struct vs_instance {
    uint64_t magic;
    /* host callbacks (copied at fmi2Instantiate) */
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocate;
    fmi2CallbackFreeMemory release_memory;
    fmi2ComponentEnvironment environment;
    char *name;
    /* logging */
    int logging_at_instantiation;
    int category_on[VS_N_LOG_CATEGORIES];
    /* the call in progress, for the prefix of its messages (formatted only when one is
     * logged: "fmi2Xxx: ", or for doStep "fmi2DoStep at t = 0.1 s rejected: " and the like) */
    const char *call;
    int call_words;               /* VS_WORDS_PLAIN, VS_WORDS_REJECTED or VS_WORDS_BY_STATUS */
    double call_time;
    /* FMI state */
    vs_phase phase;
    double time;                 /* current communication point */
    double start_time;
    double stop_time;
    int stop_time_defined;
    /* variables and model */
    double *values;              /* one per value reference */
    void *data;                  /* VS_MODEL.data_size bytes */
    int configured;              /* data built from the current parameter values */
    int parameters_changed;      /* a parameter was set since the last configure */
    int outputs_valid;           /* outputs in values are those of the current state */
    double *state_buffer;        /* VS_MODEL.state_size doubles, for checks and FMU states */
    size_t state_buffer_size;
    vs_fmu_state *states;        /* FMU states of this instance (freed with it) */
};

typedef struct vs_instance vs_instance;

/* vs_util.c */
enum { VS_WORDS_PLAIN, VS_WORDS_REJECTED, VS_WORDS_BY_STATUS };
VS_INTERNAL void vs_enter_call(vs_instance *s, const char *function);
VS_INTERNAL fmi2Status vs_fail(vs_instance *s, fmi2Status status, const char *format, ...)
    VS_PRINTF(3, 4);
VS_INTERNAL void vs_log_raw(fmi2CallbackLogger logger, fmi2ComponentEnvironment env,
                            const char *name, int category_on_all, fmi2Status status,
                            const char *text);
VS_INTERNAL int vs_value_allowed(const vs_variable *v, double x);
VS_INTERNAL void vs_value_text(const vs_variable *v, double x, char *out, size_t size);
VS_INTERNAL void vs_sanitize(const char *in, char *out, size_t size);
VS_INTERNAL const char *vs_phase_name(vs_phase phase);
VS_INTERNAL void vs_phase_list(int mask, char *out, size_t size);

/* vs_state.c */
VS_INTERNAL fmi2Status vs_fit_state_buffer(vs_instance *s);
VS_INTERNAL size_t vs_state_encode(const vs_instance *s, unsigned char *out);
VS_INTERNAL int vs_state_check(vs_instance *s, const unsigned char *blob, size_t size);
VS_INTERNAL fmi2Status vs_state_apply(vs_instance *s, const unsigned char *blob, size_t size);

/* vs_fmi2.c: used by vs_state.c to rebuild the model from restored parameters */
VS_INTERNAL fmi2Status vs_configure(vs_instance *s);

#endif /* VS_LAYER_H */
