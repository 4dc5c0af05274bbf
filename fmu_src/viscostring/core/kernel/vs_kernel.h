/*
 * vs_kernel.h - the compiled step kernel of viscostring (pure C99, no Python).
 *
 * Advances the N-mode Galerkin model of the axially moving viscoelastic string in time with
 * fixed steps, exactly as the numpy Stepper of viscostring.core.integrate does (same step
 * sequence, same formulas; the numpy code is the readable specification):
 *
 *   f'' + 2 c G f' + c' G f + (T^ - c^2) K f = Q(f, memory),  Q_m = -2 m pi int s V_x cos(m pi x) dx
 *
 * state y = [f (N), f' (N), z (n_terms * P, differential law), D (1, if tracked)], the
 * hereditary memory h (n_terms * P, integral law) and the strain at the last step e_ref (P),
 * with P = M + 1 quadrature nodes (local strain; M = 2N + 1 intervals by default) or P = 1
 * (span-averaged strain).
 *
 * Material frame (spec.frame = VS_FRAME_MATERIAL; docs/material_frame.md): the internal variables
 * travel with the material, which enters at x = 0 relaxed at spec.inflow_strain. With K1 = 2N + 1
 * cosine coefficients (local strain) or K1 = 1 (averaged), z in y is per term the moment block
 * [Mz (K1), Sz (K1), A (K1), B (K1), Z2] (differential law; none for the integral law), and the
 * hereditary memory is the frame memory (history_size = 3 + fields + R (3 + 2 J) doubles):
 *   [0] record capacity R, [1] index of the oldest record entry, [2] entries in use (1..R)
 *   integral law only: Re Z, Im Z, Re W, Im W (J x K1 each), Z2 (J), z1 (J)
 *   the inflow record, a ring buffer by columns: t (R), s (R), c (R), Y (J x R), dY (J x R)
 * Each step appends one record entry; entries no future step can read are dropped. R is
 * spec.record_capacity in the memory vs_state_init lays out (a caller may pass a larger ring:
 * the kernel reads R from the header and checks the array holds it). A step that would need more
 * entries than R is not taken (VS_ERR_CAPACITY); vs_frame_record_capacity gives an R that never
 * runs out. The speed must stay >= 0 (VS_ERR_SPEED otherwise). The elastic law has no memory and
 * is the same in both frames.
 *
 * Extension points: a constitutive law is one block of functions behind the law table in
 * vs_kernel.c (stage stress, affine form, internal-variable rate, commit of the memory, energy
 * densities) plus a VS_LAW_* code; a diagnostic is one function plus a VS_DIAG_* index.
 *
 * Three kinds of data, kept apart:
 *   vs_model  constant description: mode count, quadrature grid and matrices, material
 *             coefficients, strain kind, method, step settings. Built once (vs_model_init in
 *             caller memory sized by vs_model_size, or vs_model_create through a replaceable
 *             allocator); never written afterwards, so one model may serve several threads.
 *   vs_state  the mutable state: tau, y, e_ref, the hereditary memory, the initial-layer step
 *             and the adaptive step hint, in caller-owned arrays (sizes from vs_model_dims).
 *             These are the very arrays the numpy Stepper holds, so a state saved under one
 *             backend continues under the other.
 *   work      scratch memory of vs_dims.work_bytes bytes (double-aligned), one per thread. It
 *             also caches the step coefficients of the last step size (recomputed when the
 *             model coefficients or the step differ), so results never depend on its contents.
 *
 * No global or static mutable data: every function is reentrant. Every entry point checks its
 * arguments and returns a vs_status; none aborts, none reads or writes outside the sizes it is
 * given. A step whose result is not finite is not taken: the call stops, keeps the last finite
 * state and returns VS_NONFINITE_STATE with the failing time in the report.
 */
#ifndef VS_KERNEL_H
#define VS_KERNEL_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Two build configurations:
 *   VS_KERNEL_SHARED defined (setup.py: the standalone library the Python binding loads): the
 *     API is exported, and vs_model_create without an allocator uses malloc/free.
 *   not defined (vs_kernel.c compiled into another binary, e.g. a native FMU, which lists it
 *     among its sources): the API stays internal to that binary (hidden ELF visibility: the
 *     binary exports only its own interface, and two such binaries in one process never bind to
 *     each other's kernel), and the kernel calls no allocation function at all -- all its memory
 *     comes from the caller, for an FMU from the host's callbacks (vs_model_create then needs an
 *     allocator and answers VS_ERR_NULL without one). */
#if defined(VS_KERNEL_SHARED)
#if defined(_WIN32)
#define VS_API __declspec(dllexport)
#elif defined(__GNUC__) && __GNUC__ >= 4
#define VS_API __attribute__((visibility("default")))
#else
#define VS_API
#endif
#elif defined(__GNUC__) && __GNUC__ >= 4 && !defined(_WIN32) && !defined(__CYGWIN__)
#define VS_API __attribute__((visibility("hidden")))
#else
#define VS_API
#endif

/* -- versions and limits --------------------------------------------------------------------- */
#define VS_KERNEL_VERSION_MAJOR 1
#define VS_KERNEL_VERSION_MINOR 1
/* Layout version of the public structs below; bumped whenever one of them changes. */
#define VS_KERNEL_ABI_VERSION 4

#define VS_MAX_MODES 256              /* = viscostring.core.parameters.MAX_MODES */
#define VS_MAX_TERMS 64               /* Prony terms of one law */
#define VS_MAX_QUADRATURE_INTERVALS 65536

/* -- codes ------------------------------------------------------------------------------------ */
typedef enum vs_status {
    VS_OK = 0,
    VS_ERR_NULL = 1,           /* a required pointer argument is NULL */
    VS_ERR_SIZE = 2,           /* a buffer or array is smaller than required, or misaligned */
    VS_ERR_ARGUMENT = 3,       /* a value is out of range or not finite */
    VS_ERR_UNSUPPORTED = 4,    /* a valid combination the kernel does not cover */
    VS_ERR_TIME = 5,           /* a target time before the current time, or decreasing outputs */
    VS_ERR_VERSION = 6,        /* the caller's structs have another layout (abi_version) */
    VS_NONFINITE_STATE = 7,    /* a step gave NaN/inf: stopped, last finite state kept */
    VS_ERR_SPEED = 8,          /* material frame: a speed c < 0, or a step longer than the transit
                                  time 1 / c: stopped, last state kept, the time in tau_fail */
    VS_ERR_CAPACITY = 9        /* material frame: the inflow record is full: stopped, last state kept */
} vs_status;

/* Constitutive laws (codes = the FMU's material codes for the registered laws). */
enum { VS_LAW_ELASTIC = 0, VS_LAW_PRONY_INTEGRAL = 1, VS_LAW_PRONY_DIFFERENTIAL = 2, VS_LAW_COUNT = 3 };
/* Hereditary step rule of the integral law. */
enum { VS_RULE_LINEAR = 0, VS_RULE_LEE_ROGERS = 1 };
/* Strain measure (codes = the FMU's strain codes). */
enum { VS_STRAIN_LOCAL = 0, VS_STRAIN_AVERAGED = 1 };
/* Frame of the hereditary law (codes = the FMU's frame codes). */
enum { VS_FRAME_SPATIAL = 0, VS_FRAME_MATERIAL = 1 };
/* Fixed-step time integration method. */
enum { VS_METHOD_RK4 = 0, VS_METHOD_ETDRK4 = 1 };
/* Excitation over the advanced interval. */
enum { VS_INPUT_CONSTANT = 0, VS_INPUT_HELD = 1, VS_INPUT_HARMONIC = 2 };
/* Diagnostics at a step boundary (indices of vs_diagnose's output and vs_record.diag). */
enum {
    VS_DIAG_ENERGY = 0,        /* W (MODEL.md 7.2-7.3; H for the elastic law) at the state time */
    VS_DIAG_MEAN_STRESS = 1,   /* span-averaged perturbed stress int s dx (sigma A / T0) */
    VS_DIAG_DISSIPATED = 2,    /* accumulated dissipation (NaN unless tracked) */
    VS_DIAG_COUNT = 3
};
/* Arguments of vs_struct_size. */
enum { VS_STRUCT_MODEL_SPEC = 0, VS_STRUCT_DIMS = 1, VS_STRUCT_STATE = 2, VS_STRUCT_INPUTS = 3,
       VS_STRUCT_REPORT = 4, VS_STRUCT_RECORD = 5, VS_STRUCT_ALLOCATOR = 6 };

/* -- public structs ---------------------------------------------------------------------------- */
/* What a model is built from (read only during vs_model_size / vs_model_init; arrays copied). */
typedef struct vs_model_spec {
    int abi_version;             /* VS_KERNEL_ABI_VERSION */
    int n_modes;                 /* N in [1, VS_MAX_MODES] */
    int quadrature_intervals;    /* M >= 2N + 1 (local strain), 0 for the default 2N + 1 */
    int strain;                  /* VS_STRAIN_* */
    int law;                     /* VS_LAW_* */
    int rule;                    /* VS_RULE_* (integral law only) */
    int method;                  /* VS_METHOD_*; ETDRK4 needs the differential law */
    int track_dissipation;       /* 0 or 1: append D to the state */
    int n_terms;                 /* Prony terms J: 0 for the elastic law, 1..VS_MAX_TERMS otherwise */
    double k1;                   /* wave-speed ratio, Ebar(0) = k1^2, finite >= 0 */
    const double *g;             /* [J] relaxing fractions, > 0, sum <= 1 */
    const double *lam;           /* [J] relaxation rates, > 0 */
    double max_step;             /* fixed step bound in tau, finite > 0 */
    /* Optional quadrature data (all three or none; NULL: computed here). The Python binding
       passes numpy's arrays so that both backends use the same bits. Local strain only. */
    const double *slope_matrix;       /* [P * N] row-major: n pi cos(n pi x_j) */
    const double *projection_matrix;  /* [N * P] row-major: -2 w_j n pi cos(n pi x_j) */
    const double *weights;            /* [P] trapezoidal weights */
    /* Material frame (zero: the spatial frame). */
    int frame;                        /* VS_FRAME_*; MATERIAL needs track_dissipation = 0 */
    double inflow_strain;             /* strain of the entering material, finite */
    size_t record_capacity;           /* inflow-record entries R of vs_state_init's memory, >= 2;
                                         0: vs_frame_record_capacity(spec, 0, max_step) */
} vs_model_spec;

typedef struct vs_model vs_model;    /* opaque */

/* Sizes a caller needs (vs_model_dims). */
typedef struct vs_dims {
    int n_modes;
    int n_points;          /* P: strain points (quadrature nodes, or 1 for the averaged strain) */
    int n_terms;
    size_t state_size;     /* length of y */
    size_t history_size;   /* length of the hereditary memory (0: none) */
    size_t work_bytes;     /* scratch bytes for vs_advance / vs_run / vs_diagnose */
} vs_dims;

/* The mutable state: scalars by value, arrays owned by the caller (lengths checked). */
typedef struct vs_state {
    double tau;            /* current nondimensional time */
    double layer_step;     /* next graded initial-layer step (0: grading over) */
    double step_hint;      /* adaptive step proposal of the numpy stepper (carried unchanged) */
    double *y;             /* [y_size >= state_size] */
    double *e_ref;         /* [e_ref_size >= n_points] strain at the last step */
    double *history;       /* [history_size >= dims.history_size]; NULL allowed when 0 */
    size_t y_size;
    size_t e_ref_size;
    size_t history_size;
} vs_state;

/* Speed c, acceleration c' = dc/dtau and tension ratio T^ over the advanced interval. */
typedef struct vs_inputs {
    int kind;              /* VS_INPUT_* */
    double c;              /* CONSTANT, HELD: speed (HELD: at tau_k) */
    double dc;             /* HELD: c' (speed c + dc (tau - tau_k)) */
    double tension;        /* CONSTANT, HELD: T^ > 0 */
    double tau_k;          /* HELD: start of the hold */
    double b0, b1, omega0; /* HARMONIC: c = b0 + b1 sin(omega0 tau), c' exact */
    double nu, omega_f;    /* HARMONIC: T^ = 1 + nu cos(omega_f tau), |nu| < 1 */
} vs_inputs;

/* What a call did. */
typedef struct vs_report {
    long long n_steps;     /* accepted steps in this call */
    size_t n_done;         /* vs_run: outputs completed */
    double tau_fail;       /* VS_NONFINITE_STATE: end time of the step that was not taken */
} vs_report;

/* Outputs of vs_run; each pointer NULL (not recorded) or an array of the stated length. */
typedef struct vs_record {
    double *f;                     /* [n_out * N] row-major */
    double *df;                    /* [n_out * N] */
    double *diag[VS_DIAG_COUNT];   /* [n_out] each */
} vs_record;

/* Replaceable allocation (vs_model_create); NULL allocator: malloc/free. */
typedef struct vs_allocator {
    void *(*allocate)(void *context, size_t bytes);   /* memory aligned for double */
    void (*release)(void *context, void *memory);
    void *context;
} vs_allocator;

/* -- functions --------------------------------------------------------------------------------- */
VS_API int vs_abi_version(void);
/* sizeof of a public struct (VS_STRUCT_*), 0 for an unknown code: lets bindings check layouts. */
VS_API size_t vs_struct_size(int which);
/* A static English description of a status code (never NULL). */
VS_API const char *vs_status_message(int status);

/* Bytes of caller memory a model of this spec needs (validates the spec). */
VS_API int vs_model_size(const vs_model_spec *spec, size_t *bytes);
/* Build a model in caller memory of at least vs_model_size bytes, aligned for double. */
VS_API int vs_model_init(const vs_model_spec *spec, void *memory, size_t bytes, vs_model **model);
/* Build a model in memory from the allocator (NULL: malloc, in the VS_KERNEL_SHARED build only);
   free it with vs_model_destroy. */
VS_API int vs_model_create(const vs_model_spec *spec, const vs_allocator *allocator, vs_model **model);
VS_API int vs_model_destroy(vs_model *model);
VS_API int vs_model_dims(const vs_model *model, vs_dims *dims);

/* Initial state at tau0: f0, df0 [N] (NULL: zeros); the state's arrays must be attached. */
VS_API int vs_state_init(const vs_model *model, const double *f0, const double *df0, double tau0,
                         vs_state *state);

/* Advance to exactly tau_target >= state->tau (the numpy Stepper.advance_to). */
VS_API int vs_advance(const vs_model *model, vs_state *state, const vs_inputs *inputs,
                      double tau_target, void *work, size_t work_bytes, vs_report *report);

/* Advance through n_out non-decreasing output times and record (the numpy simulate loop). */
VS_API int vs_run(const vs_model *model, vs_state *state, const vs_inputs *inputs,
                  const double *tau_out, size_t n_out, const vs_record *record,
                  void *work, size_t work_bytes, vs_report *report);

/* Material frame: inflow-record entries that never run out for a run whose speed stays >= c_min
   (0: any speed >= 0) and whose every vs_advance call (every vs_run output interval that advances)
   spans at least min_interval: ceil(min(40 / lam_min, 1 / c_min) / min(min_interval, max_step / 2))
   + 70 (the steps of the record's live window, the graded initial layer and the kept entries). */
VS_API int vs_frame_record_capacity(const vs_model_spec *spec, double c_min, double min_interval,
                                    size_t *entries);

/* Diagnostics at the state's time: out[VS_DIAG_*] for every bit (1u << VS_DIAG_*) in which. */
VS_API int vs_diagnose(const vs_model *model, const vs_state *state, const vs_inputs *inputs,
                       unsigned which, void *work, size_t work_bytes, double *out);

#ifdef __cplusplus
}
#endif
#endif /* VS_KERNEL_H */
