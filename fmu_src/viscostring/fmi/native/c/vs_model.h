/* The model interface of the native FMI 2.0 layer: what a model.c implements, what it may call.
 *
 * The layer (vs_fmi2.c, vs_state.c, vs_util.c) owns everything FMI: the call-sequence state
 * machine, argument and range checks, the values of all variables (one double per value
 * reference, in the table's order), time, logging and FMU state blobs. A model owns only its
 * physics: a block of private data the layer allocates (data_size bytes, zeroed), built from the
 * parameter values by configure(), advanced by step(), read out by outputs(), and its dynamic
 * state as a vector of doubles (save_state / load_state) for FMU states.
 *
 * Contract:
 *  - values[] holds every variable by value reference (model_variables.h names them VS_VR_x);
 *    parameters and inputs in it have passed the table's range checks; Integer values are
 *    integral doubles. A model reads parameters and inputs and writes outputs only in outputs().
 *  - configure() may be called again (new parameters, reset, FMU state restore); the layer calls
 *    release() before every later configure() and before freeing the data. Memory a model needs
 *    beyond data_size comes from vs_calloc / vs_free (the host's callbacks), never from malloc.
 *  - A hook reports failure by returning VS_FMU_ERROR (or VS_FMU_DISCARD from step: the step is
 *    refused, the state is unchanged) after one vs_log() call saying what failed, naming the
 *    variable, its value and the allowed range; the layer prefixes the FMI function.
 *  - No static or global mutable data: several instances run in one process and in threads.
 * Pure C99.
 */
#ifndef VS_MODEL_H
#define VS_MODEL_H

#include <stddef.h>
#include "vs_table.h"

/* The names vs_fmu_status, VS_FMU_* and vs_fmu_model leave vs_status, VS_OK and vs_model to the
 * compiled step kernel (core/kernel/vs_kernel.h), which the string model includes beside this
 * header. */
typedef enum {
    VS_FMU_OK = 0, VS_FMU_WARNING = 1, VS_FMU_DISCARD = 2, VS_FMU_ERROR = 3, VS_FMU_FATAL = 4
} vs_fmu_status;

/* The calling instance as a model sees it: a handle for logging and memory. */
typedef struct vs_instance vs_ctx;

#if defined(__GNUC__)
#define VS_PRINTF(f, a) __attribute__((format(printf, f, a)))
#else
#define VS_PRINTF(f, a)
#endif

/* Log a message with the given status (Error and Fatal always reach the host's logger; the
 * others only when their log category is enabled). The layer prefixes "fmi2Xxx: ". */
VS_INTERNAL void vs_log(vs_ctx *ctx, vs_fmu_status status, const char *format, ...) VS_PRINTF(3, 4);

/* Zeroed memory from the host's allocateMemory callback (NULL on failure or n*size == 0). */
VS_INTERNAL void *vs_calloc(vs_ctx *ctx, size_t n, size_t size);
VS_INTERNAL void vs_free(vs_ctx *ctx, void *p);

/* Python's repr() of a float ("100.0", "1e-05", "nan", "-inf"), for messages worded like the
 * pythonfmu FMU's. Returns buf->text. */
typedef struct { char text[40]; } vs_repr_buf;
VS_INTERNAL const char *vs_repr(double x, vs_repr_buf *buf);

typedef struct {
    /* Version of the layout of save_state's vector (part of every FMU state blob). */
    unsigned state_version;
    /* Bytes of private data (a plain struct); 0 for none. */
    size_t data_size;
    /* Build the model from the parameter values at start_time [s]: check combinations of
     * parameters the table cannot (VS_FMU_ERROR with a message), set up the initial state. */
    vs_fmu_status (*configure)(vs_ctx *ctx, void *data, const double *values, double start_time);
    /* Free what configure took with vs_calloc (may be NULL). */
    void (*release)(vs_ctx *ctx, void *data);
    /* Advance from t to t + h [s] (t is the FMU's current time, h > 0 finite); inputs are in
     * values. VS_FMU_DISCARD refuses the step, VS_FMU_ERROR is a persistent failure. */
    vs_fmu_status (*step)(vs_ctx *ctx, void *data, const double *values, double t, double h);
    /* Write every output into values at the current state (inputs may act directly). */
    void (*outputs)(const void *data, double *values);
    /* Length of the dynamic state vector of the configured model. */
    size_t (*state_size)(const void *data);
    void (*save_state)(const void *data, double *state);
    /* Restore a vector from save_state into the freshly configured model (VS_FMU_ERROR if it is
     * not a valid state, e.g. non-finite). */
    vs_fmu_status (*load_state)(vs_ctx *ctx, void *data, const double *state);
    /* Optional (NULL: the state size is fixed by the parameters). A model whose state grows as
     * it runs (the string's inflow record in the material frame) makes the freshly configured
     * model hold a saved vector of n values before load_state; 0 if n is no state size of it.
     * The layer reads state_size again after every step and after this call. */
    int (*fit_state)(vs_ctx *ctx, void *data, size_t n);
    /* At fmi2Terminate of a configured model that completed its steps: what it reports at the
     * end of the run (VS_FMU_WARNING with a message; may be NULL). */
    vs_fmu_status (*terminate)(vs_ctx *ctx, void *data);
} vs_fmu_model;

/* Defined by the model's model.c. */
VS_INTERNAL extern const vs_fmu_model VS_MODEL;

#endif /* VS_MODEL_H */
