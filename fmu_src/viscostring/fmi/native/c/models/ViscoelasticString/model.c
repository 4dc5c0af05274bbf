/* The ViscoelasticString model: one span of the axially moving viscoelastic string on the
 * compiled step kernel (core/kernel/vs_kernel.c), the C twin of viscostring.core.span.Span.
 *
 * What the pythonfmu FMU does through core/parameters.py, core/span.py and core/integrate.py,
 * done here with the same formulas in the same order of operations and the same libm calls, so
 * both builds give the same numbers (the kernel itself follows the numpy Stepper to the bit):
 *   parameters   c2 = sqrt(T0/(rho A)), k1 = sqrt(E1 A/T0), k2 = E1/(E1+E2),
 *                k3 = (E1+E2) L/(eta2 c2), tau = t/(L/c2); checked as parameters.py checks them
 *   law, method  material code -> kernel law (the codes are the registry's); ETDRK4 for the
 *                differential law, RK4 otherwise (integrate.default_method); the automatic step
 *                integrate.default_max_step
 *   frame        frame code -> kernel frame, inflow_strain (StringModel's checks); in the
 *                material frame the frame memory's inflow record grows before each step as the
 *                Stepper's (material_frame.record_reserve), so the model state grows with it
 *   held inputs  over [t_k, t_k + h]: T held, v(t) = v_k + a_k (t - t_k) (docs/model.md 8), as
 *                Span.step: c = v/c2, c' = a L/c2^2, T^ = T/T0, from the stepper's time tau_k
 *   outputs      f, w_mid = L sum_n f_n sin(n pi/2), dynamic_tension = T0 int s dx (vs_diagnose),
 *                and truncation_error, the peak-relative error of the kernel's truncation
 *                monitor (vs_truncation.h; updated as the Stepper updates it)
 * Diagnostics and warnings live in one section below. The model's memory (the kernel model, its
 * workspace and state arrays) comes from the host through vs_calloc; nothing is static and
 * mutable. Pure C99.
 */
#include <math.h>
#include <string.h>

#include <stdio.h>

#include "model_variables.h"
#include "vs_kernel.h"
#include "vs_model.h"
#include "vs_truncation.h"

#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF   /* GCC: ISO C mode or -ffp-contract=off (the build sets both) */
#endif

#define VS_PI 3.14159265358979323846
#define N_MODES ((int)VS_SIZE_f)
/* Upper bound on the internal steps of one doStep (as the BeltDrive's): keeps a doStep bounded
 * in time and the step count exact. */
#define MAX_SUBSTEPS 1e9
/* Layout version of the model state vector (save_state); bump on any change. */
#define STATE_VERSION 3u
/* Scalars at the head of the model state vector (see save_state). */
#define STATE_HEAD 8
/* The convergence warnings' memory: truncation.WARNING_FIELDS, in that order. */
enum { W_CHECKED, W_START, W_START_ERROR, W_LARGEST, W_LARGEST_TIME, W_COUNT, W_NO_COUNT, W_BAD,
       W_BAD_TIME, W_BAD_REASON, W_BAD_RATE, W_FIRST, W_FIRST_START, W_LOGGED, W_SIZE };

typedef struct {
    /* physical parameters and scales (parameters.PhysicalParameters) */
    double L, rho, A, T0, c2, time_scale, mass_per_length;
    double max_step_tau;         /* internal step bound in tau */
    double automatic_tau;        /* integrate.default_max_step in tau */
    /* the kernel: model in host memory, workspace, state arrays, the inputs held now */
    void *kernel_memory;
    const vs_model *kernel;
    vs_dims dims;
    void *work;
    vs_state state;
    vs_inputs held;
    double *midspan;             /* sin(n pi / 2), n = 1..N */
    /* material frame with a memory: the frame memory's layout (docs/material_frame.md 6) */
    int travelling;              /* frame 1 and a law with a memory */
    double lam_min;              /* smallest relaxation rate */
    size_t ring, entry;          /* offset of the record (header + fields), doubles per entry */
    /* the truncation monitor (Stepper's) and its estimate of the last update */
    vs_trunc_basis basis;
    vs_trunc_memory monitor;
    vs_trunc_estimate estimate;
    /* convergence warnings (truncation.CrossingWarnings): tolerance, strain, memory */
    double tolerance;
    int local_strain;
    double warnings[W_SIZE];
    /* warnings given and not yet cleared (once per crossing) */
    int warned_supercritical;
} span;

static double tau_of(const span *p, double t) { return t / p->time_scale; }   /* tau(t) */

static double t_of(const span *p, double tau) { return tau * p->time_scale; } /* t(tau) */

/* -- parameter checks with the words of core/parameters.py ----------------------------------- */

/* check_finite, check_positive, check_range(low_open) of parameters.py: VS_FMU_OK, or
 * VS_FMU_ERROR with "invalid parameters: <name> must ..., got <value>" logged. */
static vs_fmu_status bad_parameter(vs_ctx *ctx, const char *name, const char *rule, double x) {
    vs_repr_buf shown;
    vs_log(ctx, VS_FMU_ERROR, "invalid parameters: %s must %s, got %s", name, rule,
           vs_repr(x, &shown));
    return VS_FMU_ERROR;
}

static vs_fmu_status check_finite(vs_ctx *ctx, const char *name, double x) {
    return isfinite(x) ? VS_FMU_OK : bad_parameter(ctx, name, "be a finite real number", x);
}

static vs_fmu_status check_nonnegative(vs_ctx *ctx, const char *name, double x) {
    if (check_finite(ctx, name, x) != VS_FMU_OK) return VS_FMU_ERROR;
    return x >= 0.0 ? VS_FMU_OK : bad_parameter(ctx, name, "be >= 0 (allowed range [0, inf))", x);
}

static vs_fmu_status check_positive(vs_ctx *ctx, const char *name, double x) {
    if (check_finite(ctx, name, x) != VS_FMU_OK) return VS_FMU_ERROR;
    return x > 0.0 ? VS_FMU_OK : bad_parameter(ctx, name, "be > 0 (allowed range (0, inf))", x);
}

static vs_fmu_status check_fraction(vs_ctx *ctx, const char *name, double x) {   /* (0, 1] */
    if (check_finite(ctx, name, x) != VS_FMU_OK) return VS_FMU_ERROR;
    return (x > 0.0 && x <= 1.0) ? VS_FMU_OK : bad_parameter(ctx, name, "lie in (0, 1]", x);
}

/* -- building the span (Span.__init__) ------------------------------------------------------- */

/* The kernel law of a material code, and of a strain code (codegen constants from the
 * registries, so the codes cannot drift from the Python side). */
static int law_of(double material) {
    return material == 0.0 ? VS_STRING_LAW_OF_MATERIAL_0
           : material == 1.0 ? VS_STRING_LAW_OF_MATERIAL_1 : VS_STRING_LAW_OF_MATERIAL_2;
}

static int strain_of(double strain) {
    return strain == 0.0 ? VS_STRING_KERNEL_STRAIN_0 : VS_STRING_KERNEL_STRAIN_1;
}

static int frame_of(double frame) {
    return frame == 0.0 ? VS_STRING_KERNEL_FRAME_0 : VS_STRING_KERNEL_FRAME_1;
}

/* StringModel's check of the combination: the inflow strain belongs to the material frame. */
static vs_fmu_status check_frame(vs_ctx *ctx, int frame, double inflow_strain) {
    vs_repr_buf shown;
    if (frame == VS_FRAME_MATERIAL || inflow_strain == 0.0) return VS_FMU_OK;
    vs_log(ctx, VS_FMU_ERROR, "invalid parameters: inflow_strain=%s is the strain of the material "
           "entering in the material frame; with frame='spatial' it must be 0",
           vs_repr(inflow_strain, &shown));
    return VS_FMU_ERROR;
}

/* integrate.default_max_step for the default method of the law. */
static double automatic_step(int law, double k3) {
    const double omega = VS_STRING_STIFFENING_MARGIN * (double)N_MODES * VS_PI;
    double d = fmin(VS_STRING_MAX_AUTO_STEP, 1.0 / (VS_STRING_STEPS_PER_RADIAN * omega));
    if (law == VS_LAW_PRONY_DIFFERENTIAL) d = fmin(d, VS_STRING_ETD_STIFF_FACTOR / k3);
    return d;
}

static void release(vs_ctx *ctx, void *data) {
    span *p = (span *)data;
    vs_free(ctx, p->kernel_memory);
    vs_free(ctx, p->work);
    vs_free(ctx, p->state.y);
    vs_free(ctx, p->state.e_ref);
    vs_free(ctx, p->state.history);
    vs_free(ctx, p->midspan);
    memset(p, 0, sizeof *p);
}

static vs_fmu_status kernel_failure(vs_ctx *ctx, const char *what, int status) {
    vs_log(ctx, VS_FMU_ERROR, "%s failed: %s", what, vs_status_message(status));
    return VS_FMU_ERROR;
}

/* 1 (logged) if the initial strain of finite amplitudes f0 overflows: a state that no step and
 * no FMU state restore could use. */
static int initial_strain_overflows(vs_ctx *ctx, const span *p, const double *v) {
    int largest = 0;
    vs_repr_buf shown;
    for (int j = 0; j < p->dims.n_points; j++)
        if (!isfinite(p->state.e_ref[j])) {
            for (int n = 1; n < N_MODES; n++)
                if (fabs(v[VS_VR_f0 + n]) > fabs(v[VS_VR_f0 + largest])) largest = n;
            vs_log(ctx, VS_FMU_ERROR, "invalid parameters: the initial strain of the amplitudes "
                   "f0 overflows (f0[%d] = %s; allowed: amplitudes with a finite strain)",
                   largest + 1, vs_repr(v[VS_VR_f0 + largest], &shown));
            return 1;
        }
    return 0;
}

/* Stepper._observe: a monitor update at the current state with the held inputs (at the time of
 * the last update it leaves the memory as it is and gives that update's estimate again). */
static int observe(span *p) {
    const vs_inputs *in = &p->held;
    double sigma[2];
    int status = vs_end_stress(p->kernel, &p->state, p->work, p->dims.work_bytes, sigma);
    if (status != VS_OK) return status;
    return vs_trunc_update(&p->basis, &p->monitor, p->state.tau, p->state.y, p->state.y + N_MODES,
                           in->c + in->dc * (p->state.tau - in->tau_k), in->dc, in->tension,
                           sigma[0], sigma[1], &p->estimate);
}

/* The Stepper's monitor and its first update, at the initial state. */
static vs_fmu_status start_monitor(vs_ctx *ctx, span *p) {
    int status = vs_trunc_basis_init(&p->basis, N_MODES);
    if (status == VS_OK) status = vs_trunc_memory_reset(&p->monitor);
    if (status == VS_OK) status = observe(p);
    if (status != VS_OK) return kernel_failure(ctx, "the truncation monitor", status);
    return VS_FMU_OK;
}

/* The kernel model and state in host memory (vs_model_init, vs_state_init). */
static vs_fmu_status build_kernel(vs_ctx *ctx, span *p, const vs_model_spec *spec,
                                  const double *v, double tau0) {
    size_t bytes = 0;
    vs_model *model = NULL;
    int status = vs_model_size(spec, &bytes);
    if (status != VS_OK) return kernel_failure(ctx, "the step kernel's vs_model_size", status);
    p->kernel_memory = vs_calloc(ctx, bytes, 1);
    if (p->kernel_memory == NULL) goto out_of_memory;
    status = vs_model_init(spec, p->kernel_memory, bytes, &model);
    if (status != VS_OK) return kernel_failure(ctx, "the step kernel's vs_model_init", status);
    p->kernel = model;
    status = vs_model_dims(p->kernel, &p->dims);
    if (status != VS_OK) return kernel_failure(ctx, "the step kernel's vs_model_dims", status);
    p->work = vs_calloc(ctx, p->dims.work_bytes, 1);
    p->state.y = (double *)vs_calloc(ctx, p->dims.state_size, sizeof(double));
    p->state.e_ref = (double *)vs_calloc(ctx, (size_t)p->dims.n_points, sizeof(double));
    p->state.history = p->dims.history_size == 0
        ? NULL : (double *)vs_calloc(ctx, p->dims.history_size, sizeof(double));
    p->midspan = (double *)vs_calloc(ctx, (size_t)N_MODES, sizeof(double));
    if (p->work == NULL || p->state.y == NULL || p->state.e_ref == NULL || p->midspan == NULL
        || (p->dims.history_size > 0 && p->state.history == NULL))
        goto out_of_memory;
    p->state.y_size = p->dims.state_size;
    p->state.e_ref_size = (size_t)p->dims.n_points;
    p->state.history_size = p->dims.history_size;
    if (p->travelling) {          /* the record's offset and entry size, from R and its length */
        p->entry = 3u + 2u * (size_t)spec->n_terms;
        p->ring = p->dims.history_size - spec->record_capacity * p->entry;
    }
    status = vs_state_init(p->kernel, v + VS_VR_f0, v + VS_VR_df0, tau0, &p->state);
    if (status != VS_OK) return kernel_failure(ctx, "the step kernel's vs_state_init", status);
    if (initial_strain_overflows(ctx, p, v)) return VS_FMU_ERROR;
    for (int n = 0; n < N_MODES; n++) p->midspan[n] = sin(0.5 * ((double)(n + 1) * VS_PI));
    p->held.kind = VS_INPUT_HELD;   /* Held(): at rest, T = T0, from tau0 */
    p->held.c = 0.0;
    p->held.dc = 0.0;
    p->held.tension = 1.0;
    p->held.tau_k = tau0;
    return start_monitor(ctx, p);
out_of_memory:
    vs_log(ctx, VS_FMU_ERROR, "out of memory for the step kernel of %d modes", N_MODES);
    return VS_FMU_ERROR;
}

static vs_fmu_status check_max_step(vs_ctx *ctx, const span *p, double max_step);

static vs_fmu_status configure(vs_ctx *ctx, void *data, const double *v, double start_time) {
    span *p = (span *)data;
    const double E1 = v[VS_VR_E1], E2 = v[VS_VR_E2], max_step = v[VS_VR_max_step];
    const int law = law_of(v[VS_VR_material]), frame = frame_of(v[VS_VR_frame]);
    double k1, k2, k3, tau0, g[1], lam[1];
    vs_model_spec spec;
    p->L = v[VS_VR_L];
    p->rho = v[VS_VR_rho];
    p->A = v[VS_VR_A];
    p->T0 = v[VS_VR_T0];
    p->mass_per_length = p->rho * p->A;
    p->c2 = sqrt(p->T0 / (p->rho * p->A));
    p->time_scale = p->L / p->c2;
    /* PhysicalParameters.to_nondimensional, checked by NondimensionalParameters */
    k1 = sqrt(E1 * p->A / p->T0);
    k2 = E1 / (E1 + E2);
    k3 = (E1 + E2) * p->L / (v[VS_VR_eta2] * p->c2);
    if (check_nonnegative(ctx, "k1", k1) != VS_FMU_OK || check_fraction(ctx, "k2", k2) != VS_FMU_OK
        || check_positive(ctx, "k3", k3) != VS_FMU_OK)
        return VS_FMU_ERROR;
    if (check_frame(ctx, frame, v[VS_VR_inflow_strain]) != VS_FMU_OK) return VS_FMU_ERROR;
    p->automatic_tau = automatic_step(law, k3);
    p->max_step_tau = p->automatic_tau;
    if (max_step != 0.0) {                                  /* Stepper(max_step=tau(max_step)) */
        p->max_step_tau = tau_of(p, max_step);
        if (check_positive(ctx, "max_step", p->max_step_tau) != VS_FMU_OK) return VS_FMU_ERROR;
    }
    p->tolerance = v[VS_VR_convergence_tolerance];
    p->local_strain = v[VS_VR_strain] == 0.0;
    memset(p->warnings, 0, sizeof p->warnings);
    tau0 = tau_of(p, start_time);
    if (check_finite(ctx, "tau0", tau0) != VS_FMU_OK) return VS_FMU_ERROR;
    g[0] = k2;
    lam[0] = k3;
    memset(&spec, 0, sizeof spec);
    spec.abi_version = VS_KERNEL_ABI_VERSION;
    spec.n_modes = N_MODES;
    spec.quadrature_intervals = 0;                           /* 2N + 1, as SineBasis */
    spec.strain = strain_of(v[VS_VR_strain]);
    spec.law = law;
    spec.rule = VS_RULE_LINEAR;                              /* Span's default scheme */
    spec.method = law == VS_LAW_PRONY_DIFFERENTIAL ? VS_METHOD_ETDRK4 : VS_METHOD_RK4;
    spec.n_terms = law == VS_LAW_ELASTIC ? 0 : 1;
    spec.k1 = k1;
    spec.g = g;
    spec.lam = lam;
    spec.max_step = p->max_step_tau;
    spec.frame = frame;
    spec.inflow_strain = v[VS_VR_inflow_strain];
    p->travelling = frame == VS_FRAME_MATERIAL && law != VS_LAW_ELASTIC;
    p->lam_min = k3;
    if (p->travelling) spec.record_capacity = VS_STRING_INITIAL_RECORD_CAPACITY;
    if (build_kernel(ctx, p, &spec, v, tau0) != VS_FMU_OK) {
        release(ctx, p);                  /* the layer releases only a configured model */
        return VS_FMU_ERROR;
    }
    return check_max_step(ctx, p, max_step);
}

/* -- diagnostics and warnings ----------------------------------------------------------------
 * Everything the model reports beyond its state: the kernel's diagnostics (vs_diagnose) behind
 * the outputs, and the three warnings of the string slave, each logged once per crossing (again
 * only after its condition cleared): a supercritical speed, a max_step above the automatic step,
 * and a modal series that is not converged (checked after every step). */

static vs_fmu_status check_max_step(vs_ctx *ctx, const span *p, double max_step) {
    vs_repr_buf shown;
    if (!(p->max_step_tau > p->automatic_tau)) return VS_FMU_OK;
    vs_log(ctx, VS_FMU_WARNING, "max_step = %s s is larger than the automatic step %.4g s for "
           "this mode count and material; the results may be inaccurate or the state may "
           "diverge", vs_repr(max_step, &shown), t_of(p, p->automatic_tau));
    return VS_FMU_WARNING;
}

/* The diagnostics of mask (1u << VS_DIAG_*) at the current state into out[VS_DIAG_COUNT]. */
static void diagnose(const span *p, unsigned mask, double *out) {
    for (int i = 0; i < VS_DIAG_COUNT; i++) out[i] = NAN;
    if (p->kernel != NULL)
        vs_diagnose(p->kernel, &p->state, &p->held, mask, p->work, p->dims.work_bytes, out);
}

/* ViscoelasticString._check_supercritical: |v| over the step against sqrt(T/(rho A)). */
static vs_fmu_status check_supercritical(vs_ctx *ctx, span *p, double v_start, double v_end,
                                         double tension) {
    const double critical = sqrt(tension / p->mass_per_length);
    const double fastest = fmax(fabs(v_start), fabs(v_end));
    vs_repr_buf a, b;
    if (!(fastest >= critical)) {
        p->warned_supercritical = 0;
        return VS_FMU_OK;
    }
    if (p->warned_supercritical) return VS_FMU_OK;
    p->warned_supercritical = 1;
    vs_log(ctx, VS_FMU_WARNING, "speed = %s m/s (|v| up to %.6g m/s in this step) is "
           "supercritical: at or above sqrt(tension/(rho A)) = %.6g m/s for tension = %s N; "
           "simulated, but the linear string diverges (logged once until the speed is "
           "subcritical again)", vs_repr(v_start, &a), fastest, critical, vs_repr(tension, &b));
    return VS_FMU_WARNING;
}

/* -- convergence warnings: truncation.CrossingWarnings, the same words (crossing_text,
 *    count_text, no_count_text of core/truncation.py) ------------------------------------------ */

/* truncation._held_error, _error_held: the memory holds an infinite error as -1 (a finite state). */
static double held_error(double e) { return e == HUGE_VAL ? -1.0 : e; }

static double error_held(double h) { return h < 0.0 ? HUGE_VAL : h; }

/* crossing_text + count_text or no_count_text of the memory w, into out. */
static void warning_text(const span *p, char *out, size_t size) {
    const double *w = p->warnings;
    int n = snprintf(out, size, "modal series not converged to the tolerance %g from t = %.6g s: "
                     "estimated error %.2g there, largest %.2g at t = %.6g s", p->tolerance,
                     w[W_START], error_held(w[W_START_ERROR]), error_held(w[W_LARGEST]), w[W_LARGEST_TIME]);
    const int reason = (int)w[W_BAD_REASON];
    int helps = 0;
    if (n < 0 || (size_t)n >= size) return;
    out += n;
    size -= (size_t)n;
    if (w[W_BAD] == 0.0) {
        if (w[W_NO_COUNT] != 0.0)
            snprintf(out, size, "; no mode count up to 2^20 is predicted to meet it");
        else
            snprintf(out, size, "; n_modes = %d is predicted to meet it",
                     w[W_COUNT] > VS_TRUNC_MIN_MODES ? (int)w[W_COUNT] : VS_TRUNC_MIN_MODES);
        return;
    }
    if (reason == VS_TRUNC_REASON_NO_STIFFNESS)
        n = snprintf(out, size, "; there is no restoring stiffness at a support from t = %.6g s "
                     "(T + sigma - c^2 <= 0: the speed reaches the critical speed or the span goes "
                     "slack), so no mode count converges; what helps: a speed below the critical "
                     "speed or a higher tension", w[W_BAD_TIME]);
    else if (reason == VS_TRUNC_REASON_STEEPENING)
        n = snprintf(out, size, "; from t = %.6g s the top modes decay like m^-%.2f, slower than "
                     "m^-%g (a steepening slope or energy climbing the mode ladder), so no mode "
                     "count converges", w[W_BAD_TIME], w[W_BAD_RATE], VS_TRUNC_MIN_DECAY_RATE);
    else
        n = snprintf(out, size, "; from t = %.6g s the top modes do not decay, so no mode count "
                     "converges", w[W_BAD_TIME]);
    helps = reason == VS_TRUNC_REASON_NO_STIFFNESS;
    if (n < 0 || (size_t)n >= size) return;
    out += n;
    size -= (size_t)n;
    if (reason == VS_TRUNC_REASON_STEEPENING && p->local_strain) {
        n = snprintf(out, size, "; what helps: the span-averaged strain (strain = 1), which does "
                     "not steepen");
        helps = 1;
        if (n < 0 || (size_t)n >= size) return;
        out += n;
        size -= (size_t)n;
    }
    if (w[W_FIRST] == 1.0)
        snprintf(out, size, "%sa run that ends before t = %.6g s (converged to the tolerance "
                 "until then)", helps ? "; or " : "; what helps: ", w[W_FIRST_START]);
}

static vs_fmu_status log_warning(vs_ctx *ctx, span *p) {
    char text[900];
    warning_text(p, text, sizeof text);
    vs_log(ctx, VS_FMU_WARNING, "%s", text);
    return VS_FMU_WARNING;
}

/* CrossingWarnings.check after a step ending at time t [s], on the monitor's last estimate. */
static vs_fmu_status check_convergence(vs_ctx *ctx, span *p, double t) {
    double *w = p->warnings;
    const vs_trunc_estimate *e = &p->estimate;
    const double pe = e->peak_error;
    const int was_above = p->monitor.above != 0.0;
    int crossed = 0, above, modes = 0, log_now = 0;
    if (e->regime == (double)VS_TRUNC_NOT_CONVERGING) {
        if (w[W_BAD] == 0.0) {
            w[W_BAD] = 1.0;
            w[W_BAD_TIME] = t;
            w[W_BAD_REASON] = e->reason;
            w[W_BAD_RATE] = isfinite(e->decay_rate) ? e->decay_rate : 0.0;   /* a finite state */
        }
    } else if (pe > VS_TRUNC_PREDICTION_SAFETY * p->tolerance && e->error != 0.0) {
        vs_trunc_modes_needed(e, p->tolerance, e->peak_amplitude > 0.0 ? e->peak_amplitude : e->amplitude,
                              &modes);
        if (modes == 0) w[W_NO_COUNT] = 1.0;
        else if ((double)modes > w[W_COUNT]) w[W_COUNT] = (double)modes;
    }
    vs_trunc_crossing(&p->monitor, e, p->tolerance, &crossed);
    above = p->monitor.above != 0.0;
    if (crossed) {
        w[W_START] = w[W_LARGEST_TIME] = t;
        w[W_START_ERROR] = w[W_LARGEST] = held_error(pe);
        w[W_LOGGED] = 0.0;
        if (w[W_FIRST] == 0.0) {
            w[W_FIRST] = w[W_CHECKED] != 0.0 ? 1.0 : 2.0;
            w[W_FIRST_START] = t;
        }
    } else if (above && pe > error_held(w[W_LARGEST])) {
        w[W_LARGEST] = held_error(pe);
        w[W_LARGEST_TIME] = t;
    } else if (was_above && !above && w[W_LOGGED] == 0.0) {
        log_now = 1;
    }
    if (above && w[W_BAD] != 0.0 && w[W_LOGGED] == 0.0) {
        log_now = 1;
        w[W_LOGGED] = 1.0;
    }
    w[W_CHECKED] = 1.0;
    return log_now ? log_warning(ctx, p) : VS_FMU_OK;
}

/* CrossingWarnings.finish: the warning of an excursion still open at the end of the run. */
static vs_fmu_status terminate(vs_ctx *ctx, void *data) {
    span *p = (span *)data;
    if (p->monitor.above == 0.0 || p->warnings[W_LOGGED] != 0.0) return VS_FMU_OK;
    p->warnings[W_LOGGED] = 1.0;
    return log_warning(ctx, p);
}

static void outputs(const void *data, double *values) {
    const span *p = (const span *)data;
    double d[VS_DIAG_COUNT], mid = 0.0;
    diagnose(p, 1u << VS_DIAG_MEAN_STRESS, d);
    for (int n = 0; n < N_MODES; n++) {
        values[VS_VR_f + n] = p->state.y[n];
        mid += p->midspan[n] * p->state.y[n];
    }
    values[VS_VR_w_mid] = p->L * mid;
    values[VS_VR_dynamic_tension] = p->T0 * d[VS_DIAG_MEAN_STRESS];
    values[VS_VR_truncation_error] = p->kernel != NULL ? p->estimate.peak_error : NAN;
}

/* -- stepping (Span.step) -------------------------------------------------------------------- */

/* Internal steps the kernel takes to reach tau_end (its graded initial-layer steps aside). */
static double substeps(const span *p, double tau_end) {
    return ceil((tau_end - p->state.tau) / p->max_step_tau * (1.0 - 1e-9));
}

/* Record entries a call over span_tau can add (material_frame.record_reserve, one target). */
static size_t record_reserve(const span *p, double span_tau) {
    const double window = 2.0 * VS_STRING_RECORD_AGE_CUTOFF / p->lam_min;
    const double steps = ceil(fmin(span_tau, window) / p->max_step_tau) + 1.0;
    return (size_t)steps + 1u + (size_t)VS_STRING_RECORD_MARGIN;
}

/* The frame memory with a record of R entries (>= those in use, >= 2), its live entries moved
 * to the front in order (MaterialFrame.relayout); 0 when out of memory. */
static int relayout_record(vs_ctx *ctx, span *p, size_t R) {
    const double *old = p->state.history;
    const size_t R_old = (size_t)old[0], head = (size_t)old[1], n = (size_t)old[2];
    double *mem = (double *)vs_calloc(ctx, p->ring + R * p->entry, sizeof(double));
    if (mem == NULL) return 0;
    memcpy(mem, old, p->ring * sizeof(double));
    mem[0] = (double)R;
    mem[1] = 0.0;
    for (size_t col = 0; col < p->entry; col++)      /* t, s, c, Y (J), dY (J): R values each */
        for (size_t i = 0; i < n; i++)
            mem[p->ring + col * R + i] = old[p->ring + col * R_old + (head + i) % R_old];
    vs_free(ctx, p->state.history);
    p->state.history = mem;
    p->state.history_size = p->ring + R * p->entry;
    return 1;
}

/* Room in the inflow record for the call (the Stepper's _reserve_record), growing the ring at
 * least twofold so that a long run relays it out O(log) times. */
static vs_fmu_status reserve_record(vs_ctx *ctx, span *p, double span_tau) {
    const size_t R = (size_t)p->state.history[0], n = (size_t)p->state.history[2];
    const size_t needed = n + record_reserve(p, span_tau);
    if (R >= needed) return VS_FMU_OK;
    if (relayout_record(ctx, p, needed > 2 * R ? needed : 2 * R)) return VS_FMU_OK;
    vs_log(ctx, VS_FMU_ERROR, "out of memory for an inflow record of %lu entries",
           (unsigned long)(needed > 2 * R ? needed : 2 * R));
    return VS_FMU_ERROR;
}

static vs_fmu_status advance(vs_ctx *ctx, span *p, double h, double tau_end) {
    vs_report report;
    vs_repr_buf a, b;
    const double n = substeps(p, tau_end);
    int status;
    if (!(n <= MAX_SUBSTEPS)) {
        vs_log(ctx, VS_FMU_ERROR, "the step of %s s needs %.3g internal steps of at most "
               "max_step = %s s (allowed: at most %.0e per doStep)", vs_repr(h, &a), n,
               vs_repr(t_of(p, p->max_step_tau), &b), MAX_SUBSTEPS);
        return VS_FMU_ERROR;
    }
    if (p->travelling && tau_end > p->state.tau
        && reserve_record(ctx, p, tau_end - p->state.tau) != VS_FMU_OK)
        return VS_FMU_ERROR;
    status = vs_advance_monitored(p->kernel, &p->state, &p->held, &p->basis, &p->monitor, tau_end,
                                  p->work, p->dims.work_bytes, &report, &p->estimate);
    if (status == VS_NONFINITE_STATE) {
        vs_log(ctx, VS_FMU_ERROR, "the solver state became non-finite (state became non-finite "
               "at tau=%.6g (last finite state kept at tau=%.6g)); restore an earlier FMU state, "
               "or reduce max_step or the amplitudes", report.tau_fail, p->state.tau);
        return VS_FMU_ERROR;
    }
    if (status == VS_ERR_SPEED) {     /* the transit time: speeds < 0 were refused before */
        vs_log(ctx, VS_FMU_ERROR, "the material frame needs a transport speed c >= 0 (allowed "
               "range [0, 1)) and a step shorter than the transit time 1 / c; the kernel stopped "
               "at tau=%s", vs_repr(report.tau_fail, &a));
        return VS_FMU_ERROR;
    }
    if (status != VS_OK) return kernel_failure(ctx, "the step kernel's vs_advance_monitored", status);
    return VS_FMU_OK;
}

/* ViscoelasticString._check_frame_speed: in the material frame (with a memory) the speed must
 * stay >= 0 over the step; the step is not taken (the state is unchanged), fmi2Error as for the
 * other inputs this FMU cannot step with (the pythonfmu FMU can only Discard). */
static vs_fmu_status check_frame_speed(vs_ctx *ctx, const span *p, double v_start, double v_end) {
    vs_repr_buf a;
    if (!p->travelling || (v_start >= 0.0 && v_end >= 0.0)) return VS_FMU_OK;
    vs_log(ctx, VS_FMU_ERROR, "speed = %s m/s (%.6g m/s at the end of this step) is not allowed "
           "in the material frame (frame = 1), which carries the material from x = 0 to x = L "
           "(allowed range: [0, inf) over the step)", vs_repr(v_start, &a), v_end);
    return VS_FMU_ERROR;
}

static vs_fmu_status step(vs_ctx *ctx, void *data, const double *v, double t, double h) {
    span *p = (span *)data;
    const double speed = v[VS_VR_speed], acceleration = v[VS_VR_acceleration];
    const double tension = v[VS_VR_tension];
    double c, dc, t_hat, tau_end;
    vs_fmu_status status, warned;
    vs_repr_buf a, b, d, e, f, g;
    if (check_frame_speed(ctx, p, speed, speed + acceleration * h) != VS_FMU_OK)
        return VS_FMU_ERROR;
    warned = check_supercritical(ctx, p, speed, speed + acceleration * h, tension);
    c = speed / p->c2;
    dc = acceleration * p->L / pow(p->c2, 2.0);
    t_hat = tension / p->T0;
    if (!(isfinite(c) && isfinite(dc) && 0.0 < t_hat && t_hat < HUGE_VAL)) {
        vs_log(ctx, VS_FMU_ERROR, "speed = %s m/s, acceleration = %s m/s2, tension = %s N "
               "overflow in nondimensional form (c = %s, dc/dtau = %s, T/T0 = %s)",
               vs_repr(speed, &a), vs_repr(acceleration, &b), vs_repr(tension, &d),
               vs_repr(c, &e), vs_repr(dc, &f), vs_repr(t_hat, &g));
        return VS_FMU_ERROR;
    }
    tau_end = tau_of(p, t + h);
    if (!(tau_end > p->state.tau)) tau_end = p->state.tau;    /* max(st.tau, tau(t + h)) */
    p->held.c = c;                                            /* Held.set_state */
    p->held.dc = dc;
    p->held.tension = t_hat;
    p->held.tau_k = p->state.tau;
    status = advance(ctx, p, h, tau_end);
    if (status != VS_FMU_OK) return status;
    status = check_convergence(ctx, p, t + h);
    return status > warned ? status : warned;
}

/* -- FMU state: [tau, layer_step, step_hint, held c, c', T^, tau_k, the supercritical warning
 *    flag, the truncation monitor's memory, the convergence warnings' memory, y, e_ref,
 *    hereditary memory]; the monitor's last estimate is computed again on restore, as the
 *    Stepper does ------------------------------------------------------------------------------ */

#define MONITOR_SIZE (VS_TRUNC_MEMORY_SIZE + W_SIZE)

static size_t state_size(const void *data) {
    const span *p = (const span *)data;
    return STATE_HEAD + MONITOR_SIZE + p->dims.state_size + (size_t)p->dims.n_points
           + p->state.history_size;
}

static void save_state(const void *data, double *x) {
    const span *p = (const span *)data;
    const vs_state *s = &p->state;
    x[0] = s->tau;
    x[1] = s->layer_step;
    x[2] = s->step_hint;
    x[3] = p->held.c;
    x[4] = p->held.dc;
    x[5] = p->held.tension;
    x[6] = p->held.tau_k;
    x[7] = p->warned_supercritical;
    x += STATE_HEAD;
    memcpy(x, &p->monitor, sizeof p->monitor);
    x += VS_TRUNC_MEMORY_SIZE;
    memcpy(x, p->warnings, sizeof p->warnings);
    x += W_SIZE;
    memcpy(x, s->y, p->dims.state_size * sizeof(double));
    x += p->dims.state_size;
    memcpy(x, s->e_ref, (size_t)p->dims.n_points * sizeof(double));
    x += p->dims.n_points;
    if (s->history_size > 0) memcpy(x, s->history, s->history_size * sizeof(double));
}

/* 1 unless a material-frame memory's header [R, head, count] is not the ring it is stored in
 * (R its capacity, 0 <= head < R, 1 <= count <= R, all integers). */
static int record_header_fits(const span *p, const double *mem) {
    double R, head, count;
    if (!p->travelling) return 1;     /* no frame memory: mem is past the end */
    R = mem[0];
    head = mem[1];
    count = mem[2];
    return R == (double)((p->state.history_size - p->ring) / p->entry) && head == floor(head)
           && head >= 0.0 && head < R && count == floor(count) && count >= 1.0 && count <= R;
}

static vs_fmu_status load_state(vs_ctx *ctx, void *data, const double *x) {
    span *p = (span *)data;
    vs_state *s = &p->state;
    const size_t n = state_size(p);
    for (size_t i = 0; i < n; i++) {
        /* the monitor's memory may overflow at huge amplitudes (its energy), before any step
         * checks the state: such a state still restores (the estimate then reads inf or NaN) */
        const int in_monitor = i >= STATE_HEAD && i < STATE_HEAD + VS_TRUNC_MEMORY_SIZE;
        if (!in_monitor && !isfinite(x[i])) {
            vs_log(ctx, VS_FMU_ERROR, "the FMU state holds a non-finite solver state");
            return VS_FMU_ERROR;
        }
    }
    if (x[1] < 0.0 || x[2] <= 0.0 || x[5] <= 0.0 || (x[7] != 0.0 && x[7] != 1.0)
        || !record_header_fits(p, x + STATE_HEAD + MONITOR_SIZE + p->dims.state_size
                                  + p->dims.n_points)) {
        vs_log(ctx, VS_FMU_ERROR, "the FMU state holds an inconsistent solver state");
        return VS_FMU_ERROR;
    }
    s->tau = x[0];
    s->layer_step = x[1];
    s->step_hint = x[2];
    p->held.c = x[3];
    p->held.dc = x[4];
    p->held.tension = x[5];
    p->held.tau_k = x[6];
    p->warned_supercritical = x[7] != 0.0;
    x += STATE_HEAD;
    memcpy(&p->monitor, x, sizeof p->monitor);
    x += VS_TRUNC_MEMORY_SIZE;
    memcpy(p->warnings, x, sizeof p->warnings);
    x += W_SIZE;
    memcpy(s->y, x, p->dims.state_size * sizeof(double));
    x += p->dims.state_size;
    memcpy(s->e_ref, x, (size_t)p->dims.n_points * sizeof(double));
    x += p->dims.n_points;
    if (s->history_size > 0) memcpy(s->history, x, s->history_size * sizeof(double));
    if (observe(p) != VS_OK) {
        vs_log(ctx, VS_FMU_ERROR, "the FMU state holds an inconsistent truncation monitor");
        return VS_FMU_ERROR;
    }
    return VS_FMU_OK;
}

/* The material frame's state grows with its inflow record: a saved vector of n values has a
 * record of R = (n - the fixed part) / entry entries, which its header must state (load_state). */
static int fit_state(vs_ctx *ctx, void *data, size_t n) {
    span *p = (span *)data;
    const size_t fixed = STATE_HEAD + MONITOR_SIZE + p->dims.state_size + (size_t)p->dims.n_points
                         + p->ring;
    if (!p->travelling || n < fixed + 2 * p->entry || (n - fixed) % p->entry != 0) return 0;
    return relayout_record(ctx, p, (n - fixed) / p->entry);
}

const vs_fmu_model VS_MODEL = {STATE_VERSION, sizeof(span), configure, release, step, outputs,
                               state_size, save_state, load_state, fit_state, terminate};
