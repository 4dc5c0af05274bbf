/*
 * vs_truncation.c - the truncation-error estimate in C99 (see vs_truncation.h).
 *
 * Each step follows viscostring/core/truncation.py (steps a-h of its module docstring) formula
 * by formula and in the same order of operations; the sums run in another order than numpy's, so
 * the two agree to round-off (tests/test_truncation_c.py holds them to 1e-13 relative).
 * Build with floating-point contraction off, like vs_kernel.c.
 */
#include "vs_truncation.h"

#include <math.h>
#include <string.h>

#define PI 3.14159265358979323846
#define N_SAMPLES (VS_TRUNC_AMPLITUDE_INTERVALS / 2)

/* not finite(): glibc declares one without strict C99 (fmpy's default build of an FMU's sources) */
static int trunc_finite(double x) { return isfinite(x) != 0; }
static double max2(double a, double b) { return a > b ? a : b; }

size_t vs_trunc_struct_size(int which)
{
    switch (which) {
    case VS_TRUNC_STRUCT_BASIS: return sizeof(vs_trunc_basis);
    case VS_TRUNC_STRUCT_MEMORY: return sizeof(vs_trunc_memory);
    case VS_TRUNC_STRUCT_ESTIMATE: return sizeof(vs_trunc_estimate);
    default: return 0;
    }
}

int vs_trunc_basis_init(vs_trunc_basis *b, int n)
{
    int i, r;
    if (b == NULL) return VS_ERR_NULL;
    if (n < 1 || n > VS_MAX_MODES) return VS_ERR_ARGUMENT;
    memset(b, 0, sizeof *b);
    b->n_modes = n;
    b->h = (double)n + 0.5;
    for (r = 0; r < 2 * VS_TRUNC_AMPLITUDE_INTERVALS; ++r)
        b->sines[r] = sin(PI * ((double)r / (double)VS_TRUNC_AMPLITUDE_INTERVALS));
    b->pairs = n >= VS_TRUNC_MIN_MODES ? (n - n / 4) / 2 : 0;
    if (b->pairs) {
        int J = b->pairs, band;
        b->m0 = n - 2 * J + 1;
        for (i = 0; b->m0 + i <= n; ++i) b->law[i] = 2.0 / pow((double)(b->m0 + i) * PI, 3.0);
        for (band = 0; band <= VS_TRUNC_BANDS; ++band) b->edges[band] = (band * J) / VS_TRUNC_BANDS;
        for (band = 0; band < VS_TRUNC_BANDS; ++band) {
            double sum = 0.0;
            int count = b->edges[band + 1] - b->edges[band];
            for (i = b->edges[band]; i < b->edges[band + 1]; ++i) sum += log((double)b->m0 + 2.0 * (double)i + 0.5);
            b->band_x[band] = sum / (double)count;
            b->band_weight[band] = 1.0 / (double)(2 * count);
        }
        b->band_mu_top = exp(b->band_x[VS_TRUNC_BANDS - 1]);
    }
    return VS_OK;
}

int vs_trunc_memory_reset(vs_trunc_memory *memory)
{
    if (memory == NULL) return VS_ERR_NULL;
    memset(memory, 0, sizeof *memory);
    return VS_OK;
}

/* Step a and the parity sums of step b for one field v (f or g): max_j |S_o +- S_e| and X_o, X_e. */
static double sampled(const vs_trunc_basis *b, const double *v, double *odd_sum, double *even_sum,
                      double *squares)
{
    double so[N_SAMPLES] = {0.0}, se[N_SAMPLES] = {0.0}, xo = 0.0, xe = 0.0, sq = 0.0, amp = 0.0;
    int n, j;
    for (n = 1; n <= b->n_modes; ++n) {
        double x = v[n - 1], k = (double)n * PI;
        double *s = (n % 2 == 1) ? so : se;
        for (j = 1; j <= N_SAMPLES; ++j) s[j - 1] += b->sines[(n * j) % (2 * VS_TRUNC_AMPLITUDE_INTERVALS)] * x;
        if (n % 2 == 1) xo += k * x;
        else xe += k * x;
        sq += x * x;
    }
    for (j = 0; j < N_SAMPLES; ++j) {
        amp = max2(amp, fabs(so[j] + se[j]));
        amp = max2(amp, fabs(so[j] - se[j]));
    }
    *odd_sum = xo;
    *even_sum = xe;
    *squares = sq;
    return amp;
}

static double relative(double value, double amp)
{
    if (amp > 0.0) return value / amp;
    return value > 0.0 ? INFINITY : 0.0;
}

/* Step c: fills p, spread, t_i, the smoothed powers; returns the reason code. */
static int interior(const vs_trunc_basis *b, const double *f, double a_bnd, double b_bnd, double amp, double t_b,
                    const vs_trunc_memory *memory, double dt, double *p_out, double *spread_out, double *ti_out,
                    double powers[VS_TRUNC_BANDS])
{
    double q[VS_TRUNC_BANDS], floor, l1, l2, p, spread, r, t_i;
    const double *x = b->band_x;
    int band, i;
    for (band = 0; band < VS_TRUNC_BANDS; ++band) {
        double sum = 0.0;
        for (i = 2 * b->edges[band]; i < 2 * b->edges[band + 1]; ++i) {
            int m = b->m0 + i;
            double law = b->law[i], signed_law = (m % 2 == 1) ? -law : law;
            double d = (f[m - 1] + a_bnd * law) - b_bnd * signed_law;
            sum += d * d;
        }
        q[band] = b->band_weight[band] * sum;
    }
    if (memory == NULL) {
        for (band = 0; band < VS_TRUNC_BANDS; ++band) powers[band] = q[band];
    } else {
        double w = -expm1(-dt / VS_TRUNC_MEMORY_TIME);
        for (band = 0; band < VS_TRUNC_BANDS; ++band)
            powers[band] = memory->power[band] + w * (q[band] - memory->power[band]);
    }
    *p_out = *spread_out = NAN;
    *ti_out = 0.0;
    floor = pow(VS_TRUNC_NOISE_FLOOR * amp, 2.0);
    if (!(powers[VS_TRUNC_BANDS - 1] > floor)) return VS_TRUNC_REASON_BOUNDARY_ONLY;
    for (band = 0; band < VS_TRUNC_BANDS; ++band)
        if (!(powers[band] > floor)) return VS_TRUNC_REASON_NO_DECAY;
    l1 = log(powers[1] / powers[0]);
    l2 = log(powers[2] / powers[0]);
    p = -l2 / (2.0 * (x[2] - x[0]));
    spread = 0.25 * fabs(l1 / (x[1] - x[0]) - (l2 - l1) / (x[2] - x[1]));
    r = exp((p - 1.0) * (x[2] - log(b->h)));
    t_i = p > 1.0 ? sqrt(powers[2]) * b->band_mu_top * r / (p - 1.0) : INFINITY;
    *p_out = p;
    *spread_out = spread;
    *ti_out = t_i;
    if (p < VS_TRUNC_MIN_DECAY_RATE && t_i > VS_TRUNC_INTERIOR_NEGLIGIBLE * t_b) return VS_TRUNC_REASON_STEEPENING;
    return VS_TRUNC_REASON_CONVERGING;
}

static int regime_of(int reason)
{
    switch (reason) {
    case VS_TRUNC_REASON_NO_STIFFNESS:
    case VS_TRUNC_REASON_NO_DECAY:
    case VS_TRUNC_REASON_STEEPENING: return VS_TRUNC_NOT_CONVERGING;
    case VS_TRUNC_REASON_FEW_MODES: return VS_TRUNC_UNDETERMINED;
    default: return VS_TRUNC_CONVERGING;
    }
}

static int check_inputs(const vs_trunc_basis *b, const double *f, const double *df, double c, double dc,
                        double tension, double sigma0, double sigma1, const vs_trunc_estimate *out)
{
    int n;
    if (b == NULL || f == NULL || df == NULL || out == NULL) return VS_ERR_NULL;
    if (b->n_modes < 1 || b->n_modes > VS_MAX_MODES) return VS_ERR_ARGUMENT;
    if (!trunc_finite(c) || !trunc_finite(dc) || !trunc_finite(tension) || !(tension > 0.0)
        || !trunc_finite(sigma0) || !trunc_finite(sigma1))
        return VS_ERR_ARGUMENT;
    for (n = 0; n < b->n_modes; ++n)
        if (!trunc_finite(f[n]) || !trunc_finite(df[n])) return VS_ERR_ARGUMENT;
    return VS_OK;
}

/* Steps a-f and h; memory NULL: a single call. The memory is written only on success. */
static void estimate(const vs_trunc_basis *b, vs_trunc_memory *memory, double tau, const double *f,
                     const double *g, double c, double dc, double tension, double sigma0, double sigma1,
                     vs_trunc_estimate *out)
{
    double xo, xe, yo, ye, fsq, gsq, amp, amp_t, s0, s1, a_bnd, b_bnd, t_b, e_b, dt = 0.0;
    double p = NAN, spread = NAN, t_i = 0.0, powers[VS_TRUNC_BANDS] = {0.0, 0.0, 0.0};
    double ef = 0.0, mf = 0.0, eg = 0.0, mg = 0.0, energy, mass, omega, rate, linear;
    double smoothed, shift, peak, above, drift_abs, tail, error, absolute, peak_error;
    int reason, n, started = memory != NULL && memory->started != 0.0;
    amp = sampled(b, f, &xo, &xe, &fsq);
    amp = max2(amp, sqrt(0.5 * fsq));
    s0 = tension + sigma0 - c * c;
    s1 = tension + sigma1 - c * c;
    out->stiffness = s0 < s1 ? s0 : s1;
    out->amplitude = amp;
    if (!(s0 > 0.0 && s1 > 0.0)) {
        out->error = out->absolute_error = out->boundary_tail = out->tail_boundary = out->peak_error = INFINITY;
        out->interior_tail = out->drift = out->decay_rate = out->decay_rate_spread = NAN;
        out->tail_interior = out->drift_absolute = NAN;
        out->peak_amplitude = started ? max2(amp, memory->peak) : amp;
        out->reason = VS_TRUNC_REASON_NO_STIFFNESS;
        out->regime = VS_TRUNC_NOT_CONVERGING;
        out->n_modes = (double)b->n_modes;
        return;
    }
    amp_t = sampled(b, g, &yo, &ye, &gsq);
    amp_t = max2(amp_t, sqrt(0.5 * gsq));
    a_bnd = (2.0 * c * (yo + ye) + dc * (xo + xe)) / s0;
    b_bnd = (2.0 * c * (ye - yo) + dc * (xe - xo)) / s1;
    t_b = (2.0 * VS_TRUNC_KAPPA_BOUNDARY / pow(PI, 3.0)) * max2(fabs(a_bnd), fabs(b_bnd)) / pow(b->h, 2.0);
    e_b = (4.0 / pow(PI, 4.0)) * (a_bnd * a_bnd + b_bnd * b_bnd) / (3.0 * pow(b->h, 3.0));
    if (started) dt = tau - memory->tau;
    if (b->pairs)
        reason = interior(b, f, a_bnd, b_bnd, amp, t_b, started ? memory : NULL, dt, &p, &spread, &t_i, powers);
    else
        reason = VS_TRUNC_REASON_FEW_MODES;
    for (n = 1; n <= b->n_modes; ++n) {
        double k = (double)n * PI, k2 = k * k, f2 = f[n - 1] * f[n - 1], g2 = g[n - 1] * g[n - 1];
        ef += k2 * f2;
        mf += f2;
        eg += g2;
        mg += (1.0 / k2) * g2;
    }
    energy = ef + eg;
    mass = mf + mg;
    omega = mass > 0.0 ? sqrt(energy / mass) : 0.0;
    rate = energy > 0.0 ? e_b / energy : 0.0;
    linear = eg + (tension - c * c) * ef;
    if (started) {
        double sigma = 0.0;
        smoothed = memory->energy + (-expm1(-dt / VS_TRUNC_GROWTH_MEMORY)) * (linear - memory->energy);
        if (dt > 0.0 && smoothed > 0.0 && memory->energy > 0.0) sigma = log(smoothed / memory->energy) / (2.0 * dt);
        shift = memory->shift * exp(-max2(sigma, 0.0) * dt) + 0.5 * (rate + memory->rate) * dt;
        peak = max2(amp, memory->peak * exp(-dt / VS_TRUNC_PEAK_MEMORY));
        above = memory->above;
    } else {
        smoothed = linear;
        shift = 0.0;
        peak = amp;
        above = 0.0;
    }
    drift_abs = shift * hypot(amp_t, VS_TRUNC_IN_PHASE_SHARE * omega * amp);
    tail = hypot(t_b, t_i);
    if (energy == 0.0) error = 0.0;
    else if (amp == 0.0) error = tail + drift_abs > 0.0 ? INFINITY : VS_TRUNC_NOISE_FLOOR;
    else error = max2(VS_TRUNC_NOISE_FLOOR, (tail + drift_abs) / amp);
    absolute = energy == 0.0 ? 0.0 : max2(VS_TRUNC_NOISE_FLOOR * amp, tail + drift_abs);
    if (energy == 0.0) peak_error = 0.0;
    else if (peak == 0.0) peak_error = absolute > 0.0 ? INFINITY : VS_TRUNC_NOISE_FLOOR;
    else peak_error = max2(VS_TRUNC_NOISE_FLOOR, absolute / peak);
    if (memory != NULL) {
        memory->started = 1.0;
        memory->tau = tau;
        for (n = 0; n < VS_TRUNC_BANDS; ++n) memory->power[n] = powers[n];
        memory->shift = shift;
        memory->rate = rate;
        memory->energy = smoothed;
        memory->peak = peak;
        memory->above = above;
    }
    out->error = error;
    out->absolute_error = absolute;
    out->peak_amplitude = peak;
    out->peak_error = peak_error;
    out->boundary_tail = relative(t_b, amp);
    out->interior_tail = relative(t_i, amp);
    out->drift = relative(drift_abs, amp);
    out->decay_rate = p;
    out->decay_rate_spread = spread;
    out->tail_boundary = t_b;
    out->tail_interior = t_i;
    out->drift_absolute = drift_abs;
    out->reason = (double)reason;
    out->regime = (double)regime_of(reason);
    out->n_modes = (double)b->n_modes;
}

int vs_trunc_estimate_state(const vs_trunc_basis *basis, const double *f, const double *df, double c, double dc,
                            double tension, double sigma0, double sigma1, vs_trunc_estimate *out)
{
    int status = check_inputs(basis, f, df, c, dc, tension, sigma0, sigma1, out);
    if (status != VS_OK) return status;
    estimate(basis, NULL, 0.0, f, df, c, dc, tension, sigma0, sigma1, out);
    return VS_OK;
}

int vs_trunc_update(const vs_trunc_basis *basis, vs_trunc_memory *memory, double tau, const double *f,
                    const double *df, double c, double dc, double tension, double sigma0, double sigma1,
                    vs_trunc_estimate *out)
{
    int status = check_inputs(basis, f, df, c, dc, tension, sigma0, sigma1, out);
    if (status != VS_OK) return status;
    if (memory == NULL) return VS_ERR_NULL;
    if (!trunc_finite(tau)) return VS_ERR_ARGUMENT;
    if (memory->started != 0.0 && tau < memory->tau) return VS_ERR_TIME;
    estimate(basis, memory, tau, f, df, c, dc, tension, sigma0, sigma1, out);
    return VS_OK;
}

double vs_trunc_extrapolated(const vs_trunc_estimate *e, int n_modes, double amplitude)
{
    double h, h2, tb, ti = 0.0;
    if (e == NULL || n_modes < 1 || !(amplitude > 0.0) || !trunc_finite(amplitude)) return NAN;
    h = e->n_modes + 0.5;
    h2 = (double)n_modes + 0.5;
    tb = e->tail_boundary * pow(h / h2, 2.0);
    if (trunc_finite(e->decay_rate)) ti = e->tail_interior * pow(h2 / h, 1.0 - e->decay_rate);
    return (hypot(tb, ti) + e->drift_absolute * pow(h / h2, 3.0)) / amplitude;
}

int vs_trunc_modes_needed(const vs_trunc_estimate *e, double tol, double amplitude, int *modes)
{
    double target;
    int lo, hi;
    if (e == NULL || modes == NULL) return VS_ERR_NULL;
    *modes = 0;
    if (!trunc_finite(tol) || !(tol > VS_TRUNC_NOISE_FLOOR) || !trunc_finite(amplitude) || !(amplitude > 0.0))
        return VS_ERR_ARGUMENT;
    if (e->regime == (double)VS_TRUNC_NOT_CONVERGING || !trunc_finite(e->error)) return VS_OK;
    if (e->error == 0.0) {
        *modes = VS_TRUNC_MIN_MODES;
        return VS_OK;
    }
    target = VS_TRUNC_PREDICTION_SAFETY * tol;
    lo = hi = VS_TRUNC_MIN_MODES;
    if (vs_trunc_extrapolated(e, lo, amplitude) <= target) {
        *modes = lo;
        return VS_OK;
    }
    while (vs_trunc_extrapolated(e, hi, amplitude) > target) {
        lo = hi;
        hi = 2 * hi;
        if (hi > VS_TRUNC_MODE_SEARCH_LIMIT) return VS_OK;
    }
    while (hi - lo > 1) {
        int mid = (lo + hi) / 2;
        if (vs_trunc_extrapolated(e, mid, amplitude) <= target) hi = mid;
        else lo = mid;
    }
    *modes = hi;
    return VS_OK;
}

int vs_trunc_crossing(vs_trunc_memory *memory, const vs_trunc_estimate *e, double tol, int *crossed)
{
    int above;
    if (memory == NULL || e == NULL || crossed == NULL) return VS_ERR_NULL;
    if (!trunc_finite(tol) || !(tol > 0.0)) return VS_ERR_ARGUMENT;
    above = e->peak_error > (memory->above != 0.0 ? VS_TRUNC_REARM_FRACTION * tol : tol);
    *crossed = above && memory->above == 0.0;
    memory->above = above ? 1.0 : 0.0;
    return VS_OK;
}
