/* The BeltDrive model: the rotational belt drive of viscostring.core.belt_drive, in C.
 *
 * Same equations, the same floating-point operations in the same order, and the same libm
 * calls as the Python drive (BeltDrive, PeriodicSteadyState), so the two agree to rounding:
 *   theta1'  = Omega_e (1 + eps sin(k Omega_e t)),  eps = eps_idle (rpm_idle/rpm)^2
 *   d'       = r1 theta1' - r2 omega2
 *   I2 omega2' = r2 (k_t + k_s)(d + beta d') + r2 (dT_tight - dT_slack) - M2 - c_alt omega2
 *   T_tight  = T_pre + k_t (d + beta d'),  T_slack = T_pre - k_s (d + beta d')
 * State (t, d, omega2), fixed-step RK4 sub-steps landing on each communication point, the
 * exact periodic steady state (without feedback) as the initial state, and a tension <= 0
 * (the belt goes slack) as a persistent failure. Pure C99.
 */
#include <math.h>

#include "model_variables.h"
#include "vs_model.h"

/* A fused multiply-add would round differently from the Python drive. GCC contracts only in
 * GNU mode and only where the target has FMA; it ignores this pragma (build with ISO C99 or
 * -ffp-contract=off there), Clang honours it. */
#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#endif

#define VS_PI 3.14159265358979323846
/* Upper bound on the RK4 sub-steps of one doStep: keeps their count exact (it is a double and
 * an integer) and a doStep bounded in time (~1e9 * 40 ns). */
#define MAX_SUBSTEPS 1e9

typedef struct {
    double r1, r2, beta, T_pre, k_tight, k_slack, rpm, max_step;
    int two_way;
    /* right-hand side constants, folded as in BeltDrive.__init__ */
    double w, V, V_eps, K_r2_I2, r2_I2, M2_I2, c_I2;
    /* state */
    double t, d, omega2;
    /* span feedback held over the step (zero when one-way) */
    double dT_tight, dT_slack;
} drive;

/* -- complex arithmetic as CPython 3.11 does it (Objects/complexobject.c) -------------------- */

typedef struct { double re, im; } cplx;

static cplx c_make(double re, double im) { cplx z; z.re = re; z.im = im; return z; }
static cplx c_real(double x) { return c_make(x, 0.0); }
static cplx c_sum(cplx a, cplx b) { return c_make(a.re + b.re, a.im + b.im); }
static cplx c_diff(cplx a, cplx b) { return c_make(a.re - b.re, a.im - b.im); }

static cplx c_prod(cplx a, cplx b) {
    return c_make(a.re * b.re - a.im * b.im, a.re * b.im + a.im * b.re);
}

static cplx c_quot(cplx a, cplx b) {
    const double abs_re = b.re < 0 ? -b.re : b.re, abs_im = b.im < 0 ? -b.im : b.im;
    if (abs_re >= abs_im) {
        if (abs_re == 0.0) return c_make(0.0, 0.0);
        {
            const double ratio = b.im / b.re, denom = b.re + b.im * ratio;
            return c_make((a.re + a.im * ratio) / denom, (a.im - a.re * ratio) / denom);
        }
    }
    if (abs_im >= abs_re) {
        const double ratio = b.re / b.im, denom = b.re * ratio + b.im;
        return c_make((a.re * ratio + a.im) / denom, (a.im * ratio - a.re) / denom);
    }
    return c_make(NAN, NAN);
}

/* cmath.exp(z) for finite z */
static cplx c_exp(cplx z) {
    const double l = exp(z.re);
    return c_make(l * cos(z.im), l * sin(z.im));
}

static const cplx J = {0.0, 1.0};   /* the literal 1j */

/* PeriodicSteadyState(params).state(t): the exact periodic (d, omega2) without feedback. */
static void periodic_state(const double *v, double t, double *d, double *omega2) {
    const double omega_e = 2.0 * VS_PI * v[VS_VR_rpm] / 60.0;
    const double eps = v[VS_VR_eps_idle] * pow(v[VS_VR_rpm_idle] / v[VS_VR_rpm], 2.0);
    const double V = v[VS_VR_r1] * omega_e, w = v[VS_VR_order] * omega_e;
    const double r2 = v[VS_VR_r2];
    const double m = v[VS_VR_I2] / pow(r2, 2.0), cv = v[VS_VR_c_alt] / pow(r2, 2.0);
    const double k_tight = v[VS_VR_EA] / v[VS_VR_L_t];
    const double k_slack = 1.0 / (v[VS_VR_L_s] / v[VS_VR_EA] + 1.0 / v[VS_VR_k_tens]);
    const double K = k_tight + k_slack;
    const double d_mean = (v[VS_VR_M2] / r2 + cv * V) / K;
    const cplx jw = c_prod(J, c_real(w));
    const cplx s_amp = c_prod(c_prod(c_make(-J.re, -J.im), c_real(V)), c_real(eps));
    const cplx Z = c_sum(c_quot(c_real(K), jw), c_real(K * v[VS_VR_beta]));
    const cplx u_amp = c_quot(c_prod(Z, s_amp), c_sum(c_sum(c_prod(jw, c_real(m)), Z), c_real(cv)));
    const cplx d_amp = c_quot(c_diff(s_amp, u_amp), jw);
    const cplx e = c_exp(c_prod(jw, c_real(t)));
    *d = d_mean + c_prod(d_amp, e).re;
    *omega2 = (V + c_prod(u_amp, e).re) / r2;
}

/* -- the drive (BeltDrive) ------------------------------------------------------------------- */

/* BeltDrive._rates: (d', omega2') and the crank surface speed s1 and acceleration a1. */
static void rates(const drive *p, double t, double d, double omega2, double *dd,
                  double *domega2, double *s1, double *a1) {
    const double ph = p->w * t;
    *s1 = p->V + p->V_eps * sin(ph);
    *a1 = p->V_eps * p->w * cos(ph);
    *dd = *s1 - p->r2 * omega2;
    *domega2 = p->K_r2_I2 * (d + p->beta * *dd) + p->r2_I2 * (p->dT_tight - p->dT_slack)
               - p->M2_I2 - p->c_I2 * omega2;
}

static void tensions(const drive *p, double *T_tight, double *T_slack) {
    double dd, domega2, s1, a1, stretch_term;
    rates(p, p->t, p->d, p->omega2, &dd, &domega2, &s1, &a1);
    stretch_term = p->d + p->beta * dd;
    *T_tight = p->T_pre + p->k_tight * stretch_term;
    *T_slack = p->T_pre - p->k_slack * stretch_term;
}

/* BeltDrive.check_tensions: VS_FMU_ERROR (logged) if a span tension is <= 0 now. */
static vs_fmu_status check_tensions(vs_ctx *ctx, const drive *p, const char *lead) {
    double T[2];
    static const char *const SPANS[2] = {"tight", "slack"};
    tensions(p, &T[0], &T[1]);
    for (int i = 0; i < 2; i++) {
        if (!(T[i] > 0.0)) {
            vs_log(ctx, VS_FMU_ERROR, "%s%s span tension %.4g N <= 0 at t=%.6g s (rpm=%g): the "
                   "belt goes slack and the taut Kelvin-belt drive model does not apply", lead,
                   SPANS[i], T[i], p->t, p->rpm);
            return VS_FMU_ERROR;
        }
    }
    return VS_FMU_OK;
}

static void rk4(drive *p, double t, double h) {
    const double d = p->d, w = p->omega2;
    double k1d, k1w, k2d, k2w, k3d, k3w, k4d, k4w, s1, a1;
    rates(p, t, d, w, &k1d, &k1w, &s1, &a1);
    rates(p, t + 0.5 * h, d + 0.5 * h * k1d, w + 0.5 * h * k1w, &k2d, &k2w, &s1, &a1);
    rates(p, t + 0.5 * h, d + 0.5 * h * k2d, w + 0.5 * h * k2w, &k3d, &k3w, &s1, &a1);
    rates(p, t + h, d + h * k3d, w + h * k3w, &k4d, &k4w, &s1, &a1);
    p->d = d + h / 6.0 * (k1d + 2.0 * k2d + 2.0 * k3d + k4d);
    p->omega2 = w + h / 6.0 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w);
}

/* BeltDrive.advance_to: RK4 steps of at most max_step, the last one landing on t_end. */
static vs_fmu_status advance_to(vs_ctx *ctx, drive *p, double t_end) {
    const double span = t_end - p->t, t0 = p->t;
    double n, h;
    vs_repr_buf a, b;
    if (span < -VS_BELT_TIME_EPS * fmax(1.0, fabs(t_end))) {
        vs_log(ctx, VS_FMU_ERROR, "the step ends at t = %s s, before the drive's time %s s",
               vs_repr(t_end, &a), vs_repr(p->t, &b));
        return VS_FMU_ERROR;
    }
    if (span <= 0.0) return VS_FMU_OK;
    n = fmax(1.0, ceil(span / p->max_step * (1.0 - VS_BELT_TIME_EPS)));
    if (!(n <= MAX_SUBSTEPS)) {
        vs_log(ctx, VS_FMU_ERROR, "the step of %s s needs %.3g internal steps of at most "
               "max_step = %s s (allowed: at most %.0e per doStep)", vs_repr(span, &a), n,
               vs_repr(p->max_step, &b), MAX_SUBSTEPS);
        return VS_FMU_ERROR;
    }
    h = span / n;
    for (double i = 0.0; i < n; i += 1.0) {
        rk4(p, t0 + i * h, h);
        p->t = t0 + (i + 1.0) * h;
        if (!(isfinite(p->d) && isfinite(p->omega2))) {
            vs_log(ctx, VS_FMU_ERROR, "the drive state became non-finite at t=%.6g s (stretch "
                   "= %s m, alternator_speed = %s rad/s)", p->t, vs_repr(p->d, &a),
                   vs_repr(p->omega2, &b));
            return VS_FMU_ERROR;
        }
        if (check_tensions(ctx, p, "") != VS_FMU_OK) return VS_FMU_ERROR;
    }
    p->t = t_end;
    return VS_FMU_OK;
}

static void apply_feedback(drive *p, const double *values) {
    if (p->two_way) {
        p->dT_tight = values[VS_VR_tight_dynamic_tension];
        p->dT_slack = values[VS_VR_slack_dynamic_tension];
    }
}

/* -- the model interface --------------------------------------------------------------------- */

static vs_fmu_status configure(vs_ctx *ctx, void *data, const double *v, double start_time) {
    drive *p = (drive *)data;
    const double eps = v[VS_VR_eps_idle] * pow(v[VS_VR_rpm_idle] / v[VS_VR_rpm], 2.0);
    const double omega_e = 2.0 * VS_PI * v[VS_VR_rpm] / 60.0;
    vs_repr_buf a, b, c;
    if (!(eps < 1.0)) {
        vs_log(ctx, VS_FMU_ERROR, "invalid parameters: the crank speed fluctuation eps = eps_idle "
               "(rpm_idle/rpm)^2 = %g must be < 1 (crank speed stays positive); got rpm=%s, "
               "eps_idle=%s, rpm_idle=%s", eps, vs_repr(v[VS_VR_rpm], &a),
               vs_repr(v[VS_VR_eps_idle], &b), vs_repr(v[VS_VR_rpm_idle], &c));
        return VS_FMU_ERROR;
    }
    p->r1 = v[VS_VR_r1];
    p->r2 = v[VS_VR_r2];
    p->beta = v[VS_VR_beta];
    p->T_pre = v[VS_VR_T_pre];
    p->rpm = v[VS_VR_rpm];
    p->k_tight = v[VS_VR_EA] / v[VS_VR_L_t];
    p->k_slack = 1.0 / (v[VS_VR_L_s] / v[VS_VR_EA] + 1.0 / v[VS_VR_k_tens]);
    p->max_step = v[VS_VR_max_step] != 0.0 ? v[VS_VR_max_step] : VS_BELT_DEFAULT_MAX_STEP;
    p->two_way = v[VS_VR_two_way] == 1.0;
    p->w = v[VS_VR_order] * omega_e;
    p->V = p->r1 * omega_e;
    p->V_eps = p->V * eps;
    p->K_r2_I2 = p->r2 * (p->k_tight + p->k_slack) / v[VS_VR_I2];
    p->r2_I2 = p->r2 / v[VS_VR_I2];
    p->M2_I2 = v[VS_VR_M2] / v[VS_VR_I2];
    p->c_I2 = v[VS_VR_c_alt] / v[VS_VR_I2];
    p->t = start_time;
    periodic_state(v, start_time, &p->d, &p->omega2);
    p->dT_tight = 0.0;
    p->dT_slack = 0.0;
    return check_tensions(ctx, p, "invalid parameters: ");
}

static vs_fmu_status step(vs_ctx *ctx, void *data, const double *values, double t, double h) {
    drive *p = (drive *)data;
    apply_feedback(p, values);
    return advance_to(ctx, p, t + h);
}

static void outputs(const void *data, double *values) {
    drive p = *(const drive *)data;
    double dd, domega2, s1, a1, stretch_term, speed, acceleration;
    apply_feedback(&p, values);   /* the accelerations depend on the inputs at this instant */
    rates(&p, p.t, p.d, p.omega2, &dd, &domega2, &s1, &a1);
    stretch_term = p.d + p.beta * dd;
    speed = 0.5 * (s1 + p.r2 * p.omega2);
    acceleration = 0.5 * (a1 + p.r2 * domega2);
    values[VS_VR_tight_speed] = speed;
    values[VS_VR_tight_acceleration] = acceleration;
    values[VS_VR_tight_tension] = p.T_pre + p.k_tight * stretch_term;
    values[VS_VR_slack_speed] = speed;
    values[VS_VR_slack_acceleration] = acceleration;
    values[VS_VR_slack_tension] = p.T_pre - p.k_slack * stretch_term;
    values[VS_VR_stretch] = p.d;
    values[VS_VR_crank_speed] = s1 / p.r1;
    values[VS_VR_alternator_speed] = p.omega2;
}

static size_t state_size(const void *data) {
    (void)data;
    return 3;
}

static void save_state(const void *data, double *state) {
    const drive *p = (const drive *)data;
    state[0] = p->t;
    state[1] = p->d;
    state[2] = p->omega2;
}

static vs_fmu_status load_state(vs_ctx *ctx, void *data, const double *state) {
    drive *p = (drive *)data;
    if (!(isfinite(state[0]) && isfinite(state[1]) && isfinite(state[2]))) {
        vs_log(ctx, VS_FMU_ERROR, "the FMU state holds a non-finite drive state");
        return VS_FMU_ERROR;
    }
    p->t = state[0];
    p->d = state[1];
    p->omega2 = state[2];
    return VS_FMU_OK;
}

const vs_fmu_model VS_MODEL = {1u, sizeof(drive), configure, NULL, step, outputs,
                           state_size, save_state, load_state, NULL, NULL};
