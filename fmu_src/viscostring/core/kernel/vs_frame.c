/*
 * vs_frame.c - the material-frame law of the step kernel (pure C99; see vs_frame.h).
 *
 * Each function follows viscostring/core/material_frame.py (TravellingMemory, MaterialFrame) term
 * by term; complex numbers are (re, im) pairs with numpy's formulas for the product, Smith's
 * quotient and expm1, so the two backends agree to round-off (numpy's vectorised complex loops
 * may fuse multiply-adds; the difference stays at the last bit per operation).
 */
#include "vs_kernel.h"
#include "vs_frame.h"

#include <math.h>
#include <string.h>

/* material_frame._PHI_SERIES, _PHI_TERMS, _NEWTON_ITERATIONS */
#define PHI_SERIES 0.1
#define PHI_TERMS 9
#define NEWTON_ITERATIONS 4
#define PI 3.14159265358979323846
/* marks a stage slot whose cached recursion weights are valid for the key stored with them */
#define WEIGHTS_MAGIC 4321.8765

/* ============================================================================================
 * Complex helpers (numpy's formulas)
 * ============================================================================================ */
static void cmul(double ar, double ai, double br, double bi, double *r, double *i)
{
    double re = ar * br - ai * bi, im = ar * bi + ai * br;
    *r = re;
    *i = im;
}

/* Smith's algorithm with the reciprocal scale, as numpy's complex divide */
static void cdiv(double ar, double ai, double br, double bi, double *r, double *i)
{
    double rat, scl;
    if (fabs(br) >= fabs(bi)) {
        rat = bi / br;
        scl = 1.0 / (br + bi * rat);
        *r = (ar + ai * rat) * scl;
        *i = (ai - ar * rat) * scl;
    } else {
        rat = br / bi;
        scl = 1.0 / (bi + br * rat);
        *r = (ar * rat + ai) * scl;
        *i = (ai * rat - ar) * scl;
    }
}

/* material_frame.phi12 for one complex x */
static void phi12(double xr, double xi, double *p1r, double *p1i, double *p2r, double *p2i)
{
    if (hypot(xr, xi) < PHI_SERIES) {
        double fact[PHI_TERMS + 2], s1r, s1i = 0.0, s2r, s2i = 0.0, xsr = -xr, xsi = -xi;
        int n;
        fact[0] = 1.0;
        for (n = 1; n <= PHI_TERMS + 1; ++n) fact[n] = fact[n - 1] * (double)n;
        s1r = 1.0 / fact[PHI_TERMS];
        s2r = 1.0 / fact[PHI_TERMS + 1];
        for (n = PHI_TERMS - 1; n >= 1; --n) {
            cmul(s1r, s1i, xsr, xsi, &s1r, &s1i);
            s1r = s1r + 1.0 / fact[n];
            cmul(s2r, s2i, xsr, xsi, &s2r, &s2i);
            s2r = s2r + 1.0 / fact[n + 1];
        }
        *p1r = s1r; *p1i = s1i; *p2r = s2r; *p2i = s2i;
    } else {
        double ar = -xr, ai = -xi, h = sin(ai / 2.0), er, ei, xxr, xxi;
        er = expm1(ar) * cos(ai) - 2.0 * h * h;            /* expm1(-x) */
        ei = exp(ar) * sin(ai);
        cdiv(-er, -ei, xr, xi, p1r, p1i);
        cmul(xr, xi, xr, xi, &xxr, &xxi);
        cdiv(xr + er, xi + ei, xxr, xxi, p2r, p2i);
    }
}

/* TravellingMemory._compute_weights for one entry: q' = -(rate - i kpi c) q + S over theta with
   the advected distance dsigma: a = exp(-x), and the source weights w0, w1 of the step rule */
typedef struct { double ar, ai, w0r, w0i, w1r, w1i; } weights_t;

static weights_t weights(int rule, double rate, double theta, double kpi, double dsigma)
{
    weights_t w;
    double xr = rate * theta, xi = -(kpi * dsigma), e = exp(-xr), p1r, p1i, p2r, p2i;
    w.ar = e * cos(-xi);
    w.ai = e * sin(-xi);
    phi12(xr, xi, &p1r, &p1i, &p2r, &p2i);
    if (rule == VS_RULE_LEE_ROGERS) {
        double half = 0.5 * theta;
        w.w0r = w.w1r = half * p1r;
        w.w0i = w.w1i = half * p1i;
    } else {
        w.w0r = theta * (p1r - p2r);
        w.w0i = theta * (p1i - p2i);
        w.w1r = theta * p2r;
        w.w1i = theta * p2i;
    }
    return w;
}

static double advected_distance(double theta, double c0, double dc0, double c1, double dc1)
{
    if (theta == 0.0) return 0.0;
    return 0.5 * theta * (c0 + c1) + theta * theta * (dc0 - dc1) / 12.0;
}

/* ============================================================================================
 * Layout
 * ============================================================================================ */
void vs_frame_setup(vs_frame *fr, int integral, int rule, int local, int J, int K1, int P, double z_in,
                    double lam_min, size_t capacity)
{
    fr->on = 1;
    fr->integral = integral;
    fr->rule = rule;
    fr->local = local;
    fr->J = J; fr->K1 = K1; fr->P = P;
    fr->z_in = z_in;
    fr->lam_min = lam_min;
    fr->block = 4 * (size_t)K1 + 1;
    fr->fields = integral ? (4 * (size_t)K1 + 2) * (size_t)J : 0;
    fr->entry = 3 + 2 * (size_t)J;
    fr->capacity = capacity;
}

size_t vs_frame_model_doubles(const vs_frame *fr)
{
    size_t K1 = (size_t)fr->K1, P = (size_t)fr->P;
    return 2 * K1 * P + K1 * K1 + 3 * K1;
}

size_t vs_frame_memory_doubles(const vs_frame *fr, size_t capacity)
{
    return VS_FRAME_HEADER + fr->fields + capacity * fr->entry;
}

/* stage slot: c, y1 (J), Zf, Wf, w1 (2 J K1 each); then the cached weights of the last
   (theta, dsigma): key (5 + J: magic, theta, dsigma, rule, K1, lam[J]), a, w0 (2 J K1 each) */
static size_t slot_frozen(const vs_frame *fr) { return 1 + (size_t)fr->J + 6 * (size_t)fr->J * (size_t)fr->K1; }

size_t vs_frame_slot_doubles(const vs_frame *fr)
{
    return slot_frozen(fr) + 5 + (size_t)fr->J + 4 * (size_t)fr->J * (size_t)fr->K1;
}

/* the weights a, w0 (in the slot's cache) and w1 (in the slot) of offset theta and advected
   distance dsigma, recomputed only when the key differs (at constant speed a run has three) */
static void stage_weights(const vs_frame_view *v, double theta, double dsigma, double *slot, const double **a,
                          const double **w0)
{
    const vs_frame *fr = v->fr;
    size_t J = (size_t)fr->J, K1 = (size_t)fr->K1, JK = J * K1, i, k;
    double *key = slot + slot_frozen(fr), *ca = key + 5 + J, *cw0 = ca + 2 * JK, *w1 = slot + 1 + J + 4 * JK;
    int valid = key[0] == WEIGHTS_MAGIC && key[1] == theta && key[2] == dsigma && key[3] == (double)fr->rule
        && key[4] == (double)fr->K1;
    for (i = 0; valid && i < J; ++i) valid = key[5 + i] == v->lam[i];
    *a = ca;
    *w0 = cw0;
    if (valid) return;
    for (i = 0; i < J; ++i)
        for (k = 0; k < K1; ++k) {
            size_t o = i * K1 + k;
            weights_t w = weights(fr->rule, v->lam[i], theta, v->kpi[k], dsigma);
            ca[o] = w.ar; ca[JK + o] = w.ai;
            cw0[o] = w.w0r; cw0[JK + o] = w.w0i;
            w1[o] = w.w1r; w1[JK + o] = w.w1i;
        }
    key[1] = theta; key[2] = dsigma; key[3] = (double)fr->rule; key[4] = (double)fr->K1;
    for (i = 0; i < J; ++i) key[5 + i] = v->lam[i];
    key[0] = WEIGHTS_MAGIC;
}

/* the scratch part of the frame workspace (after the three stage slots and ehat_ref) */
typedef struct {
    double *ehat, *sre, *sim, *Zr, *Zi, *Wr, *Wi, *z1, *Y, *dY, *zhat;
} scratch_t;

static double *scratch_base(const vs_frame *fr, double *work)
{
    return work + 3 * vs_frame_slot_doubles(fr) + (size_t)fr->K1;
}

static scratch_t scratch_of(const vs_frame *fr, double *work)
{
    size_t K1 = (size_t)fr->K1, JK = (size_t)fr->J * K1;
    double *p = scratch_base(fr, work);
    scratch_t s;
    s.ehat = p; p += K1;
    s.sre = p; p += K1;
    s.sim = p; p += K1;
    s.Zr = p; p += JK;
    s.Zi = p; p += JK;
    s.Wr = p; p += JK;
    s.Wi = p; p += JK;
    s.z1 = p; p += (size_t)fr->J;
    s.Y = p; p += (size_t)fr->J;
    s.dY = p; p += (size_t)fr->J;
    s.zhat = p;
    return s;
}

size_t vs_frame_work_doubles(const vs_frame *fr)
{
    size_t K1 = (size_t)fr->K1, J = (size_t)fr->J;
    return 3 * vs_frame_slot_doubles(fr) + K1 + 3 * K1 + 4 * J * K1 + 3 * J + J * (size_t)fr->P;
}

void vs_frame_build(const vs_frame *fr, int M, const double *weights_in, double *F, double *inv, double *H,
                    double *kpi, double *signs, double *nu)
{
    size_t K1 = (size_t)fr->K1, P = (size_t)fr->P, k, j, p;
    double step = 1.0 / (double)M;
    for (k = 0; k < K1; ++k) {
        kpi[k] = (double)k * PI;
        signs[k] = k % 2 == 0 ? 1.0 : -1.0;
        nu[k] = k == 0 ? 1.0 : 0.5;
    }
    for (k = 0; k < K1; ++k)
        for (j = 0; j < K1; ++j) {
            double kk = (double)k, jj = (double)j;
            H[j * K1 + k] = (k + j) % 2 == 1 ? 2.0 * kk / (PI * (kk * kk - jj * jj)) : 0.0;
        }
    if (!fr->local) {
        F[0] = 1.0;
        inv[0] = 1.0;
        return;
    }
    for (p = 0; p < P; ++p) {
        double x = p == P - 1 ? 1.0 : (double)p * step;
        for (k = 0; k < K1; ++k) {
            double cxk = cos(x * kpi[k]);
            F[p * K1 + k] = cxk * weights_in[p] / nu[k];
            inv[k * P + p] = cxk / nu[k];
        }
    }
}

size_t vs_frame_entries(double lam_min, double c_min, double min_interval, double max_step)
{
    double window = VS_FRAME_AGE_CUTOFF / lam_min, d_min = 0.5 * max_step, count;
    if (c_min > 0.0 && 1.0 / c_min < window) window = 1.0 / c_min;
    if (min_interval < d_min) d_min = min_interval;
    count = ceil(window / d_min);
    if (!(count < 1e15)) return 0;      /* no finite record suffices */
    return (size_t)count + VS_FRAME_RECORD_MARGIN;
}

/* ============================================================================================
 * The record
 * ============================================================================================ */
typedef struct {
    size_t R, head, n;
    double *t, *s, *c, *Y, *dY;     /* Y, dY: J rows of R */
} record_t;

static record_t record_of(const vs_frame *fr, const double *mem)
{
    record_t r;
    double *base = (double *)mem + VS_FRAME_HEADER + fr->fields;
    r.R = (size_t)mem[0];
    r.head = (size_t)mem[1];
    r.n = (size_t)mem[2];
    r.t = base;
    r.s = base + r.R;
    r.c = base + 2 * r.R;
    r.Y = base + 3 * r.R;
    r.dY = base + (3 + (size_t)fr->J) * r.R;
    return r;
}

static size_t newest(const record_t *r) { return (r->head + r->n - 1) % r->R; }

/* live entries (logical order from the oldest) whose col value is <= value (non-decreasing col) */
static size_t count_up_to(const record_t *r, const double *col, double value)
{
    size_t lo = 0, hi = r->n;
    while (lo < hi) {
        size_t mid = lo + (hi - lo) / 2;
        if (col[(r->head + mid) % r->R] <= value) lo = mid + 1;
        else hi = mid;
    }
    return lo;
}

static double hermite(double u, double p0, double p1, double m0, double m1)
{
    double u2 = u * u, u3 = u * u * u;
    return (2.0 * u3 - 3.0 * u2 + 1.0) * p0 + (u3 - 2.0 * u2 + u) * m0 + (-2.0 * u3 + 3.0 * u2) * p1
        + (u3 - u2) * m1;
}

static double clamp01(double v)
{
    v = v > 0.0 ? v : 0.0;
    return v < 1.0 ? v : 1.0;
}

static double hermite_root(double p0, double p1, double m0, double m1, double target)
{
    double span = p1 - p0, u;
    int k;
    if (span <= 0.0) return 0.0;
    u = clamp01((target - p0) / span);
    for (k = 0; k < NEWTON_ITERATIONS; ++k) {
        double u2 = u * u;
        double slope = (6.0 * u2 - 6.0 * u) * p0 + (3.0 * u2 - 4.0 * u + 1.0) * m0 + (-6.0 * u2 + 6.0 * u) * p1
            + (3.0 * u2 - 2.0 * u) * m1;
        if (slope <= 0.0) break;
        u = clamp01(u - (hermite(u, p0, p1, m0, m1) - target) / slope);
    }
    return u;
}

/* TravellingMemory.trace into y1 (J): 0, or 1 when the material crosses the span within a step */
static int trace(const vs_frame_view *v, const double *mem, double tau, double sigma, double *y1)
{
    const vs_frame *fr = v->fr;
    record_t r = record_of(fr, mem);
    size_t J = (size_t)fr->J, i, i0, i1, cnt;
    double target = sigma - 1.0, h, u, t_e;
    for (i = 0; i < J; ++i) y1[i] = 0.0;
    if (target < 0.0 || r.n < 2) return 0;
    cnt = count_up_to(&r, r.s, target);
    if (cnt == 0) return 0;                  /* pruned: older than the age cutoff */
    if (cnt - 1 >= r.n - 1) return 1;
    i0 = (r.head + cnt - 1) % r.R;
    i1 = (r.head + cnt) % r.R;
    h = r.t[i1] - r.t[i0];
    u = hermite_root(r.s[i0], r.s[i1], h * r.c[i0], h * r.c[i1], target);
    t_e = r.t[i0] + u * h;
    for (i = 0; i < J; ++i) {
        const double *Y = r.Y + i * r.R, *dY = r.dY + i * r.R;
        double Yu = hermite(u, Y[i0], Y[i1], h * dY[i0], h * dY[i1]);
        double age = v->lam[i] * (tau - t_e);
        y1[i] = age < VS_FRAME_AGE_CUTOFF ? exp(-age) * Yu : 0.0;
    }
    return 0;
}

/* ============================================================================================
 * State
 * ============================================================================================ */
static int is_count(double x, double low, double high) { return x >= low && x <= high && x == floor(x); }

int vs_frame_check_memory(const vs_frame *fr, const double *mem, size_t size)
{
    double R;
    if (size < VS_FRAME_HEADER + fr->fields) return VS_ERR_SIZE;
    R = mem[0];
    if (!is_count(R, 2.0, 1e15) || !is_count(mem[1], 0.0, R - 1.0) || !is_count(mem[2], 1.0, R))
        return VS_ERR_ARGUMENT;
    if ((double)(size - VS_FRAME_HEADER - fr->fields) < R * (double)fr->entry) return VS_ERR_SIZE;
    return VS_OK;
}

/* TravellingMemory.initial_fields: Z = z_in (delta_k0 + i sine_k), W = z_in delta_k0, Z2 = z_in^2 */
static void initial_fields(const vs_frame_view *v, double *Zr, double *Zi, double *Wr, double *Wi)
{
    size_t K1 = (size_t)v->fr->K1, k;
    double zin = v->fr->z_in;
    for (k = 0; k < K1; ++k) {
        double sine = k > 0 ? (1.0 - v->signs[k]) / v->kpi[k] : 0.0;
        Zr[k] = zin * (k == 0 ? 1.0 : 0.0);
        Zi[k] = zin * sine;
        Wr[k] = zin * (k == 0 ? 1.0 : 0.0);
        Wi[k] = 0.0;
    }
}

void vs_frame_init(const vs_frame_view *v, const double *e0, double tau0, double *mem, double *z_block)
{
    const vs_frame *fr = v->fr;
    size_t J = (size_t)fr->J, K1 = (size_t)fr->K1, JK = J * K1, i, k;
    double zin = fr->z_in, sumA = 0.0;
    record_t r;
    mem[0] = (double)fr->capacity;
    mem[1] = 0.0;
    mem[2] = 1.0;
    for (i = 0; i < J; ++i) {
        double *Zr, *Zi, *Wr, *Wi, *Z2;
        if (fr->integral) {
            double *base = mem + VS_FRAME_HEADER;
            Zr = base + i * K1; Zi = base + JK + i * K1; Wr = base + 2 * JK + i * K1; Wi = base + 3 * JK + i * K1;
            Z2 = base + 4 * JK + i;
            Z2[J] = zin;                                  /* z1 */
        } else {
            double *b = z_block + i * fr->block;
            Zr = b; Zi = b + K1; Wr = b + 2 * K1; Wi = b + 3 * K1; Z2 = b + 4 * K1;
        }
        initial_fields(v, Zr, Zi, Wr, Wi);
        *Z2 = zin * zin;
    }
    /* the first record entry: z_ext = z_in (A = z_in delta_k0, B = 0: the speed does not enter
       dY), the speed unset until the first step */
    r = record_of(fr, mem);
    r.t[0] = tau0;
    r.s[0] = 0.0;
    r.c[0] = VS_FRAME_UNSET_SPEED;
    for (k = 0; k < K1; ++k) sumA += zin * (k == 0 ? 1.0 : 0.0);
    for (i = 0; i < J; ++i) {
        double lam = v->lam[i], sum = 0.0;
        for (k = 0; k < K1; ++k) {
            double A = zin * (k == 0 ? 1.0 : 0.0), ek = 0.0;
            size_t p;
            if (fr->local)
                for (p = 0; p < (size_t)fr->P; ++p) ek += v->F[p * K1 + k] * e0[p];
            else
                ek = e0[0];
            sum += -lam * A + lam * ek;
        }
        r.Y[i * r.R] = zin - sumA;
        r.dY[i * r.R] = -sum;
    }
}

/* ============================================================================================
 * A step
 * ============================================================================================ */
void vs_frame_coefficients(const vs_frame_view *v, const double *e, double *ehat)
{
    if (v->fr->local) vs_matvec_transposed(v->F, e, (size_t)v->fr->K1, (size_t)v->fr->P, ehat);
    else ehat[0] = e[0];
}

/* nu ehat and H ehat: the cosine and sine moments of the strain */
static void strain_moments(const vs_frame_view *v, const double *ehat, double *sre, double *sim)
{
    size_t K1 = (size_t)v->fr->K1, k;
    for (k = 0; k < K1; ++k) sre[k] = v->nu[k] * ehat[k];
    vs_matvec_transposed(v->H, ehat, K1, K1, sim);
}

static const double *slot_y1(const double *slot) { return slot + 1; }

int vs_frame_stage(const vs_frame_view *v, const double *mem, const double *ehat_ref, double t0, double theta,
                   double c0, double dc0, double c1, double dc1, double *slot, double *work, double *tau_fail)
{
    const vs_frame *fr = v->fr;
    size_t J = (size_t)fr->J, K1 = (size_t)fr->K1, JK = J * K1, i, k;
    record_t r = record_of(fr, mem);
    double dsigma, *Zf, *Wf;
    const double *ca, *cw0;
    scratch_t sc = scratch_of(fr, work);
    const double *base = mem + VS_FRAME_HEADER;
    if (!(c1 >= 0.0) || !(c0 >= 0.0)) {
        *tau_fail = !(c0 >= 0.0) ? t0 : t0 + theta;
        return VS_ERR_SPEED;
    }
    dsigma = advected_distance(theta, c0, dc0, c1, dc1);
    slot[0] = c1;
    if (trace(v, mem, t0 + theta, r.s[newest(&r)] + dsigma, slot + 1)) {
        *tau_fail = t0 + theta;
        return VS_ERR_SPEED;
    }
    if (!fr->integral) return VS_OK;
    Zf = slot + 1 + J;
    Wf = Zf + 2 * JK;
    stage_weights(v, theta, dsigma, slot, &ca, &cw0);
    strain_moments(v, ehat_ref, sc.sre, sc.sim);
    for (i = 0; i < J; ++i) {
        double lam = v->lam[i], z1 = base[4 * JK + J + i];
        const double *Zr = base + i * K1, *Zi = base + JK + i * K1, *Wr = base + 2 * JK + i * K1,
                     *Wi = base + 3 * JK + i * K1;
        for (k = 0; k < K1; ++k) {
            size_t o = i * K1 + k;
            double Sr = lam * sc.sre[k] - c0 * (v->signs[k] * z1 - fr->z_in), Si = lam * sc.sim[k];
            double le = lam * ehat_ref[k], ar, ai, br, bi;
            cmul(ca[o], ca[JK + o], Zr[k], Zi[k], &ar, &ai);
            cmul(cw0[o], cw0[JK + o], Sr, Si, &br, &bi);
            Zf[o] = ar + br;
            Zf[JK + o] = ai + bi;
            cmul(ca[o], ca[JK + o], Wr[k], Wi[k], &ar, &ai);
            Wf[o] = ar + cw0[o] * le;
            Wf[JK + o] = ai + cw0[JK + o] * le;
        }
    }
    return VS_OK;
}

/* TravellingMemory.at_stage: Z, W (re, im) and z1 of every term at the stage strain ehat */
static void at_stage(const vs_frame_view *v, const double *slot, const double *ehat, const double *sre,
                     const double *sim, double *Zr, double *Zi, double *Wr, double *Wi, double *z1)
{
    const vs_frame *fr = v->fr;
    size_t J = (size_t)fr->J, K1 = (size_t)fr->K1, JK = J * K1, i, k;
    double c = slot[0];
    const double *y1 = slot_y1(slot), *Zf = slot + 1 + J, *Wf = Zf + 2 * JK, *w1 = Wf + 2 * JK;
    for (i = 0; i < J; ++i) {
        double lam = v->lam[i], out = 0.0;
        for (k = 0; k < K1; ++k) {
            size_t o = i * K1 + k;
            double le = lam * ehat[k];
            Wr[o] = Wf[o] + w1[o] * le;
            Wi[o] = Wf[JK + o] + w1[JK + o] * le;
            out += Wr[o] * v->signs[k];
        }
        z1[i] = out + y1[i];
        for (k = 0; k < K1; ++k) {
            size_t o = i * K1 + k;
            double Sr = lam * sre[k] - c * (v->signs[k] * z1[i] - fr->z_in), Si = lam * sim[k], pr, pi;
            cmul(w1[o], w1[JK + o], Sr, Si, &pr, &pi);
            Zr[o] = Zf[o] + pr;
            Zi[o] = Zf[JK + o] + pi;
        }
    }
}

/* s = k1^2 e - sum_i k1^2 g_i zhat_i, zhat_i the projection of the moments Mz_i (row stride) */
static void stress_from_moments(const vs_frame_view *v, const double *e, const double *Mz, size_t stride,
                                double *zhat, double *s)
{
    const vs_frame *fr = v->fr;
    size_t J = (size_t)fr->J, P = (size_t)fr->P, K1 = (size_t)fr->K1, i, p;
    if (!fr->local) {
        double sum = v->cg[0] * Mz[0];
        for (i = 1; i < J; ++i) sum += v->cg[i] * Mz[i * stride];
        s[0] = v->k1sq * e[0] - sum;
        return;
    }
    for (i = 0; i < J; ++i) vs_matvec_transposed(v->inv, Mz + i * stride, P, K1, zhat + i * P);
    for (p = 0; p < P; ++p) {
        double sum = v->cg[0] * zhat[p];
        for (i = 1; i < J; ++i) sum += v->cg[i] * zhat[i * P + p];
        s[p] = v->k1sq * e[p] - sum;
    }
}

/* TravellingMemory.rates for every term: the rates of the moment blocks */
static void block_rates(const vs_frame_view *v, double c, const double *y1, const double *ehat,
                        const double *sre, const double *sim, const double *z, double *zdot)
{
    const vs_frame *fr = v->fr;
    size_t J = (size_t)fr->J, K1 = (size_t)fr->K1, i, k;
    for (i = 0; i < J; ++i) {
        const double *Mz = z + i * fr->block, *Sz = Mz + K1, *A = Sz + K1, *B = A + K1;
        double *dMz = zdot + i * fr->block, *dSz = dMz + K1, *dA = dSz + K1, *dB = dA + K1;
        double lam = v->lam[i], z1 = 0.0, ez = 0.0, Z2 = Mz[4 * K1];
        for (k = 0; k < K1; ++k) z1 += A[k] * v->signs[k];
        z1 = z1 + y1[i];
        for (k = 0; k < K1; ++k) {
            double ck = c * v->kpi[k];
            dMz[k] = (-lam * Mz[k] - ck * Sz[k]) + (lam * sre[k] - c * (v->signs[k] * z1 - fr->z_in));
            dSz[k] = (-lam * Sz[k] + ck * Mz[k]) + lam * sim[k];
            dA[k] = (-lam * A[k] - ck * B[k]) + lam * ehat[k];
            dB[k] = -lam * B[k] + ck * A[k];
            ez += Mz[k] * ehat[k];
        }
        dMz[4 * K1] = -2.0 * lam * Z2 + (2.0 * lam * ez - c * (z1 * z1 - fr->z_in * fr->z_in));
    }
}

void vs_frame_stress(const vs_frame_view *v, const double *slot, const double *e, const double *z, double *s,
                     double *zdot, double *work)
{
    const vs_frame *fr = v->fr;
    scratch_t sc = scratch_of(fr, work);
    vs_frame_coefficients(v, e, sc.ehat);
    strain_moments(v, sc.ehat, sc.sre, sc.sim);
    if (fr->integral) {
        at_stage(v, slot, sc.ehat, sc.sre, sc.sim, sc.Zr, sc.Zi, sc.Wr, sc.Wi, sc.z1);
        stress_from_moments(v, e, sc.Zr, (size_t)fr->K1, sc.zhat, s);
    } else {
        block_rates(v, slot[0], slot_y1(slot), sc.ehat, sc.sre, sc.sim, z, zdot);
        stress_from_moments(v, e, z, fr->block, sc.zhat, s);
    }
}

/* sum_k x_k y_k in index order */
static double dot(const double *x, const double *y, size_t n)
{
    double s = 0.0;
    size_t k;
    for (k = 0; k < n; ++k) s += x[k] * y[k];
    return s;
}

static double sum_of(const double *x, size_t n)
{
    double s = 0.0;
    size_t k;
    for (k = 0; k < n; ++k) s += x[k];
    return s;
}

/* records before the interval holding s_new - 1 or older than the age cutoff (the newest stays) */
static size_t prunable(const vs_frame *fr, const record_t *r, double t_new, double s_new)
{
    long ks = (long)count_up_to(r, r->s, s_new - 1.0) - 1;
    long kt = (long)count_up_to(r, r->t, t_new - VS_FRAME_AGE_CUTOFF / fr->lam_min) - 1;
    long drop = ks > kt ? ks : kt;
    if (drop < 0) drop = 0;
    if ((size_t)drop > r->n - 1) drop = (long)(r->n - 1);
    return (size_t)drop;
}

int vs_frame_commit(const vs_frame_view *v, double *mem, const double *e_new, const double *z_new, double t0, double d, double c0, double dc0, double c1, double dc1,
                    double *work, double *tau_fail)
{
    const vs_frame *fr = v->fr;
    size_t J = (size_t)fr->J, K1 = (size_t)fr->K1, JK = J * K1, i, k, drop, at;
    record_t r = record_of(fr, mem);
    scratch_t sc = scratch_of(fr, work);
    const double *slot = work + 2 * vs_frame_slot_doubles(fr), *ehat_ref = work + 3 * vs_frame_slot_doubles(fr);
    double *base = mem + VS_FRAME_HEADER, *Y = sc.Y, *dY = sc.dY, s_new, t_new, zin = fr->z_in;
    if (!(c0 >= 0.0) || !(c1 >= 0.0)) {
        *tau_fail = !(c0 >= 0.0) ? t0 : t0 + d;
        return VS_ERR_SPEED;
    }
    s_new = r.s[newest(&r)] + advected_distance(d, c0, dc0, c1, dc1);
    t_new = t0 + d;
    drop = prunable(fr, &r, t_new, s_new);
    if (r.n - drop == r.R) return VS_ERR_CAPACITY;
    vs_frame_coefficients(v, e_new, sc.ehat);
    if (fr->integral) {
        /* the stage at d (slot 2) is this step's recursion: Z, W, z1 at the new strain */
        strain_moments(v, sc.ehat, sc.sre, sc.sim);
        at_stage(v, slot, sc.ehat, sc.sre, sc.sim, sc.Zr, sc.Zi, sc.Wr, sc.Wi, sc.z1);
        for (i = 0; i < J; ++i) {
            double lam = v->lam[i], lam2 = 2.0 * lam, *Z2 = base + 4 * JK + i, *z1 = Z2 + J;
            weights_t w2 = weights(fr->rule, lam2, d, 0.0, 0.0);
            double R_ref = 2.0 * lam * dot(base + i * K1, ehat_ref, K1) - c0 * (*z1 * *z1 - zin * zin);
            double R_new = 2.0 * lam * dot(sc.Zr + i * K1, sc.ehat, K1) - c1 * (sc.z1[i] * sc.z1[i] - zin * zin);
            double sum_rate = 0.0;
            *Z2 = w2.ar * *Z2 + w2.w0r * R_ref + w2.w1r * R_new;
            for (k = 0; k < K1; ++k) {
                double A = sc.Wr[i * K1 + k], B = sc.Wi[i * K1 + k];
                sum_rate += (-lam * A - c1 * v->kpi[k] * B) + lam * sc.ehat[k];
            }
            Y[i] = zin - sum_of(sc.Wr + i * K1, K1);
            dY[i] = -sum_rate;
        }
        memcpy(base, sc.Zr, JK * sizeof(double));
        memcpy(base + JK, sc.Zi, JK * sizeof(double));
        memcpy(base + 2 * JK, sc.Wr, JK * sizeof(double));
        memcpy(base + 3 * JK, sc.Wi, JK * sizeof(double));
        for (i = 0; i < J; ++i) base[4 * JK + J + i] = sc.z1[i];
    } else {
        for (i = 0; i < J; ++i) {
            const double *A = z_new + i * fr->block + 2 * K1, *B = A + K1;
            double lam = v->lam[i], sum_rate = 0.0;
            for (k = 0; k < K1; ++k) sum_rate += (-lam * A[k] - c1 * v->kpi[k] * B[k]) + lam * sc.ehat[k];
            Y[i] = zin - sum_of(A, K1);
            dY[i] = -sum_rate;
        }
    }
    if (r.c[newest(&r)] == VS_FRAME_UNSET_SPEED) r.c[newest(&r)] = c0;
    r.head = (r.head + drop) % r.R;
    r.n -= drop;
    at = (r.head + r.n) % r.R;
    r.t[at] = t_new;
    r.s[at] = s_new;
    r.c[at] = c1;
    for (i = 0; i < J; ++i) {
        r.Y[i * r.R + at] = Y[i];
        r.dY[i * r.R + at] = dY[i];
    }
    mem[1] = (double)r.head;
    mem[2] = (double)(r.n + 1);
    return VS_OK;
}

/* ============================================================================================
 * Diagnostics at a step boundary
 * ============================================================================================ */
static const double *moments_at_boundary(const vs_frame *fr, const double *mem, const double *z, size_t *stride)
{
    if (fr->integral) {
        *stride = (size_t)fr->K1;
        return mem + VS_FRAME_HEADER;
    }
    *stride = fr->block;
    return z;
}

double vs_frame_stored_energy(const vs_frame_view *v, const double *mem, const double *e, const double *z,
                              double *work)
{
    const vs_frame *fr = v->fr;
    size_t J = (size_t)fr->J, K1 = (size_t)fr->K1, i, stride;
    scratch_t sc = scratch_of(fr, work);
    const double *Mz = moments_at_boundary(fr, mem, z, &stride);
    double ee, sum = 0.0;
    vs_frame_coefficients(v, e, sc.ehat);
    if (fr->local) {
        size_t p;
        ee = 0.0;
        for (p = 0; p < (size_t)fr->P; ++p) ee += v->w[p] * (e[p] * e[p]);
    } else {
        ee = e[0] * e[0];
    }
    for (i = 0; i < J; ++i) {
        double Z2 = fr->integral ? mem[VS_FRAME_HEADER + 4 * J * K1 + i] : z[i * fr->block + 4 * K1];
        double ez = dot(Mz + i * stride, sc.ehat, K1);
        double dev2 = ee - 2.0 * ez + Z2;
        sum = i == 0 ? v->g[0] * dev2 : sum + v->g[i] * dev2;
    }
    return 0.5 * v->k1sq * (v->g_inf * ee + sum);
}

void vs_frame_end_stress(const vs_frame_view *v, const double *mem, const double *e, const double *z,
                         double *s, double *work, double *out)
{
    const vs_frame *fr = v->fr;
    size_t stride;
    const double *Mz = moments_at_boundary(fr, mem, z, &stride);
    scratch_t sc = scratch_of(fr, work);
    stress_from_moments(v, e, Mz, stride, sc.zhat, s);
    out[0] = s[0];
    out[1] = fr->local ? s[fr->P - 1] : s[0];
}

double vs_frame_mean_stress(const vs_frame_view *v, const double *mem, const double *e, const double *z,
                            double *work)
{
    const vs_frame *fr = v->fr;
    size_t J = (size_t)fr->J, i, stride;
    const double *Mz = moments_at_boundary(fr, mem, z, &stride);
    double e_mean, sum;
    (void)work;
    e_mean = fr->local ? dot(e, v->w, (size_t)fr->P) : e[0];
    sum = v->cg[0] * Mz[0];
    for (i = 1; i < J; ++i) sum += v->cg[i] * Mz[i * stride];
    return v->k1sq * e_mean - sum;
}
