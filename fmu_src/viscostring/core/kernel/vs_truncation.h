/*
 * vs_truncation.h - the a-posteriori truncation-error estimate of viscostring in C99 (no Python).
 *
 * The same arithmetic as viscostring.core.truncation (steps a-h of its module docstring; the
 * derivation and calibration are in docs/truncation.md): from the modal state f, f' of an N-mode
 * run, the speed c, acceleration c', tension ratio T and the stresses at the supports, it
 * estimates max_x |w_N - w| / max_x |w_N| (w the converged solution), says whether the run is in
 * a regime where more modes help, and predicts the mode count that meets a tolerance.
 *
 * Three kinds of data, kept apart (all caller-owned, no allocation, no global mutable state:
 * every function is reentrant):
 *   vs_trunc_basis     constants of one mode count (vs_trunc_basis_init), read only afterwards;
 *   vs_trunc_memory    what the estimate carries between calls along a run: VS_TRUNC_MEMORY_SIZE
 *                      doubles in a fixed order (the smoothed band powers, the drift's time shift
 *                      and its last rate, the smoothed linear energy of the growth rate, the
 *                      peak-hold amplitude, the crossing state of a tolerance). It is a struct of
 *                      doubles only, so it can be stored and restored as a plain double array (a
 *                      solver state, an FMU state);
 *   vs_trunc_estimate  the result of one call (doubles only, VS_TRUNC_ESTIMATE_SIZE of them).
 *
 * The kernel (vs_kernel.c) calls vs_trunc_update from vs_advance_monitored / vs_run_monitored
 * (declared below): after every step that ends at least VS_TRUNC_UPDATE_INTERVAL after the last
 * update (except the last step of the call) and at the end of every call.
 */
#ifndef VS_TRUNCATION_H
#define VS_TRUNCATION_H

#include "vs_kernel.h"

#ifdef __cplusplus
extern "C" {
#endif

/* -- constants (= viscostring.core.truncation) ------------------------------------------------- */
#define VS_TRUNC_MIN_MODES 12                /* fewest modes for the interior fit */
#define VS_TRUNC_AMPLITUDE_INTERVALS 8       /* amplitude sampled at x = j / 8 */
#define VS_TRUNC_MEMORY_TIME 1.0             /* smoothing time of the band powers [tau] */
#define VS_TRUNC_MIN_DECAY_RATE 2.0          /* interior decay below m^-2: not converging */
#define VS_TRUNC_INTERIOR_NEGLIGIBLE 0.1     /* interior tail below this share of t_b: no verdict */
#define VS_TRUNC_NOISE_FLOOR 1e-13           /* relative errors below this are round-off */
#define VS_TRUNC_KAPPA_BOUNDARY 0.383924     /* peak of sum_{m>N} sin(m pi x) m^-3 times (N+1/2)^2 */
#define VS_TRUNC_MODE_SEARCH_LIMIT 1048576   /* largest predicted mode count */
#define VS_TRUNC_PREDICTION_SAFETY 0.7       /* the prediction aims at 0.7 tol */
#define VS_TRUNC_BANDS 3
#define VS_TRUNC_IN_PHASE_SHARE 0.5          /* in-phase share of the drift error */
#define VS_TRUNC_GROWTH_MEMORY 10.0          /* smoothing time of the linear energy [tau] */
#define VS_TRUNC_PEAK_MEMORY 4.0             /* hold time of the peak amplitude [tau] */
#define VS_TRUNC_REARM_FRACTION 0.5          /* a crossing ends at peak_error <= 0.5 tol */
/* The stepper's rule (integrate.TRUNCATION_INTERVAL): update at least this often in tau. */
#define VS_TRUNC_UPDATE_INTERVAL 0.1

/* Regimes (= truncation.REGIMES) and reasons (= truncation.REASONS). */
enum { VS_TRUNC_CONVERGING = 0, VS_TRUNC_NOT_CONVERGING = 1, VS_TRUNC_UNDETERMINED = 2 };
enum {
    VS_TRUNC_REASON_BOUNDARY_ONLY = 0,   /* interior residual at round-off */
    VS_TRUNC_REASON_CONVERGING = 1,      /* boundary tail and a fast-decaying interior */
    VS_TRUNC_REASON_NO_STIFFNESS = 2,    /* T + sigma - c^2 <= 0 at a support */
    VS_TRUNC_REASON_NO_DECAY = 3,        /* top band resolved, another not */
    VS_TRUNC_REASON_STEEPENING = 4,      /* interior decays slower than m^-2 */
    VS_TRUNC_REASON_FEW_MODES = 5        /* N < VS_TRUNC_MIN_MODES */
};
/* Arguments of vs_trunc_struct_size. */
enum { VS_TRUNC_STRUCT_BASIS = 0, VS_TRUNC_STRUCT_MEMORY = 1, VS_TRUNC_STRUCT_ESTIMATE = 2 };

/* -- structs ----------------------------------------------------------------------------------- */
typedef struct vs_trunc_basis {
    int n_modes;
    int pairs;                          /* J pairs in the window (0 for N < MIN_MODES) */
    int m0;                             /* first mode of the window */
    int edges[VS_TRUNC_BANDS + 1];      /* band b holds the pairs edges[b] <= i < edges[b+1] */
    double h;                           /* N + 1/2 */
    double band_x[VS_TRUNC_BANDS];      /* mean of ln(mu_i) over each band */
    double band_weight[VS_TRUNC_BANDS]; /* 1 / (2 n_b) */
    double band_mu_top;                 /* exp(band_x[2]) */
    double sines[2 * VS_TRUNC_AMPLITUDE_INTERVALS];   /* sin(pi r / 8), r = 0..15 */
    double law[VS_MAX_MODES];           /* 2 / (m pi)^3 for m = m0..N (index m - m0) */
} vs_trunc_basis;

#define VS_TRUNC_MEMORY_SIZE 10
typedef struct vs_trunc_memory {
    double started;                     /* 0 before the first update, then 1 */
    double tau;                         /* time of the last update */
    double power[VS_TRUNC_BANDS];       /* smoothed band powers (0 for N < MIN_MODES) */
    double shift;                       /* accumulated time shift S of the drift */
    double rate;                        /* its rate E_b / E at the last update */
    double energy;                      /* smoothed linear energy Hs */
    double peak;                        /* peak-hold amplitude */
    double above;                       /* crossing state of vs_trunc_crossing (0/1) */
} vs_trunc_memory;

#define VS_TRUNC_ESTIMATE_SIZE 17
typedef struct vs_trunc_estimate {
    double error;               /* estimated max_x |w_N - w| / max_x |w_N| */
    double absolute_error;      /* estimated max_x |w_N - w| */
    double amplitude;           /* max_x |w_N| (sampled) */
    double peak_amplitude;      /* peak-hold amplitude */
    double peak_error;          /* absolute_error / peak_amplitude: what a tolerance is held to */
    double boundary_tail;       /* t_b / amp */
    double interior_tail;       /* t_i / amp */
    double drift;               /* drift_abs / amp */
    double decay_rate;          /* p (NaN when not measured) */
    double decay_rate_spread;   /* NaN when not measured */
    double tail_boundary;       /* t_b (absolute; step g) */
    double tail_interior;       /* t_i (absolute) */
    double drift_absolute;      /* drift_abs */
    double stiffness;           /* min(s_0, s_1) */
    double regime;              /* VS_TRUNC_CONVERGING, ... */
    double reason;              /* VS_TRUNC_REASON_* */
    double n_modes;             /* N of the estimated run */
} vs_trunc_estimate;

/* -- functions --------------------------------------------------------------------------------- */
/* sizeof of a struct (VS_TRUNC_STRUCT_*), 0 for an unknown code. */
VS_API size_t vs_trunc_struct_size(int which);
/* Constants of n_modes in [1, VS_MAX_MODES]. */
VS_API int vs_trunc_basis_init(vs_trunc_basis *basis, int n_modes);
/* A fresh memory (all zeros: the next update starts a run). */
VS_API int vs_trunc_memory_reset(vs_trunc_memory *memory);
/* The estimate of one state without memory (no drift, no smoothing; truncation_estimate). */
VS_API int vs_trunc_estimate_state(const vs_trunc_basis *basis, const double *f, const double *df, double c,
                                   double dc, double tension, double sigma0, double sigma1,
                                   vs_trunc_estimate *out);
/* The estimate at tau >= the last update's time, updating the memory (TruncationMonitor.update). */
VS_API int vs_trunc_update(const vs_trunc_basis *basis, vs_trunc_memory *memory, double tau, const double *f,
                           const double *df, double c, double dc, double tension, double sigma0,
                           double sigma1, vs_trunc_estimate *out);
/* Step g: the estimate extrapolated to n_modes, relative to amplitude > 0 (NaN on bad arguments). */
VS_API double vs_trunc_extrapolated(const vs_trunc_estimate *estimate, int n_modes, double amplitude);
/* Step g: the predicted mode count for tol (> NOISE_FLOOR) relative to amplitude (> 0; the
   estimate's amplitude or peak_amplitude); *modes = 0 when none (not converging, or beyond
   VS_TRUNC_MODE_SEARCH_LIMIT). */
VS_API int vs_trunc_modes_needed(const vs_trunc_estimate *estimate, double tol, double amplitude, int *modes);
/* Step h, the warning rule: *crossed = 1 when the estimate (of the last update) starts a new
   excursion of peak_error above tol (memory->above was 0); memory->above stays 1 until peak_error
   <= VS_TRUNC_REARM_FRACTION * tol. */
VS_API int vs_trunc_crossing(vs_trunc_memory *memory, const vs_trunc_estimate *estimate, double tol,
                             int *crossed);

/* -- in the kernel (vs_kernel.c) ----------------------------------------------------------------- */
/* The stresses (sigma_0, sigma_1) of the boundary law at the state's time (truncation.end_stress):
   3 s(0), 3 s(1) for the local strain, (s_bar, s_bar) for the span-averaged strain, in either
   frame (the material frame's from the moments at the boundary). O(N + J) in the spatial frame.
   work: the model's work_bytes of scratch. */
VS_API int vs_end_stress(const vs_model *model, const vs_state *state, void *work, size_t work_bytes,
                         double *out);
/* vs_advance with the monitor updated by the rule above; *estimate (may be NULL) receives the
   estimate of the last update, and the monitor's memory holds it. */
VS_API int vs_advance_monitored(const vs_model *model, vs_state *state, const vs_inputs *inputs,
                                const vs_trunc_basis *basis, vs_trunc_memory *memory, double tau_target,
                                void *work, size_t work_bytes, vs_report *report, vs_trunc_estimate *estimate);
/* vs_run with the monitor; estimates (may be NULL) receives n_out estimates, one per output. */
VS_API int vs_run_monitored(const vs_model *model, vs_state *state, const vs_inputs *inputs,
                            const vs_trunc_basis *basis, vs_trunc_memory *memory, const double *tau_out,
                            size_t n_out, const vs_record *record, vs_trunc_estimate *estimates,
                            void *work, size_t work_bytes, vs_report *report);

#ifdef __cplusplus
}
#endif
#endif /* VS_TRUNCATION_H */
