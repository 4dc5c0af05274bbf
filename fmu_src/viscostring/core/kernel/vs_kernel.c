/*
 * vs_kernel.c - the compiled step kernel of viscostring (pure C99; see vs_kernel.h).
 *
 * Each formula follows viscostring/core/{model,materials,integrate}.py term by term and in the
 * same order of operations, so that the two backends agree to round-off (the matrix products
 * sum in another order than numpy's BLAS). Sections: small helpers; the model (validation,
 * layout, basis); the laws (one block per constitutive law behind a table of functions); the
 * right-hand side; the steppers (RK4, ETDRK4) and the step sequence; diagnostics; the entry
 * points.
 *
 * Build with floating-point contraction off (-ffp-contract=off): fused multiply-adds would
 * change the last bits against numpy.
 */
#include "vs_kernel.h"
#include "vs_frame.h"
#include "vs_truncation.h"   /* hook: the truncation monitor inside the step loop */

#include <math.h>
#include <stdint.h>
#include <string.h>
#if defined(VS_KERNEL_SHARED)
#include <stdlib.h>   /* the default allocator only */
#endif

/* -- constants shared with the numpy code (viscostring.core) --------------------------------- */
/* integrate._STEP_SLACK: relative slack when deciding how many fixed steps fit into an interval */
#define STEP_SLACK 1e-9
/* integrate.LAYER_FIRST_STEP and LAYER_THRESHOLD: graded initial-layer steps */
#define LAYER_FIRST_STEP 0.05
#define LAYER_THRESHOLD 0.5
/* materials._SERIES_SWITCH: below this lam*d the weight (1 - exp(-x))/x is its series */
#define SERIES_SWITCH 1e-8
/* materials.Prony: tolerance on sum(g) <= 1 */
#define SUM_G_SLACK 1e-12
/* integrate._ETD_SERIES_RADIUS, _ETD_SERIES_TERMS: ETDRK4 weights by series for |d L| <= radius */
#define ETD_SERIES_RADIUS 2.0
#define ETD_SERIES_TERMS 30
/* More fixed steps than this in one interval is refused (the count must fit a double exactly). */
#define MAX_STEPS_PER_CALL 4.0e15

#define MODEL_MAGIC 0x76736d31u   /* "vsm1" */
#define CACHE_MAGIC 1234.5678     /* marks an initialised coefficient cache in the workspace */
#define PI 3.14159265358979323846

/* ============================================================================================
 * Small helpers
 * ============================================================================================ */
static int is_finite(double x) { return isfinite(x) != 0; }

static int aligned_for_double(const void *p) { return (uintptr_t)p % sizeof(double) == 0; }

static double dot(const double *a, const double *b, int n)
{
    double s = 0.0;
    int i;
    for (i = 0; i < n; ++i) s += a[i] * b[i];
    return s;
}

/* y = A x for A (rows x cols) given as its transpose AT (cols x rows, row-major): y accumulates
   a_c x_c column by column, in the order of the row dot product, as vectorisable axpy loops over
   blocks of four columns (the left-to-right sum keeps that order, so the bits do not change). */
static void matvec_transposed(const double *AT, const double *x, size_t rows, size_t cols, double *y)
{
    size_t r, c = 0;
    for (r = 0; r < rows; ++r) y[r] = 0.0;
    for (; c + 4 <= cols; c += 4) {
        const double *a0 = AT + c * rows, *a1 = a0 + rows, *a2 = a1 + rows, *a3 = a2 + rows;
        double x0 = x[c], x1 = x[c + 1], x2 = x[c + 2], x3 = x[c + 3];
        for (r = 0; r < rows; ++r) y[r] = y[r] + a0[r] * x0 + a1[r] * x1 + a2[r] * x2 + a3[r] * x3;
    }
    for (; c < cols; ++c) {
        const double *col = AT + c * rows;
        double xc = x[c];
        for (r = 0; r < rows; ++r) y[r] += col[r] * xc;
    }
}

/* the same product for vs_frame.c */
void vs_matvec_transposed(const double *AT, const double *x, size_t rows, size_t cols, double *y)
{
    matvec_transposed(AT, x, rows, cols, y);
}

/* ============================================================================================
 * The model: validation, memory layout, basis
 * ============================================================================================ */
struct vs_model {
    unsigned magic;
    int owned;                 /* built by vs_model_create: release through alloc */
    vs_allocator alloc;
    int N, M, P, J;
    int strain, law, rule, method, track;
    size_t n_internal;         /* internal ODE variables in y (J * zstride for the differential law) */
    size_t zstride;            /* internal variables per term: P, or the moment block (material frame) */
    vs_frame frame;            /* material frame (frame.on = 0: spatial frame or no memory) */
    size_t size;               /* length of y */
    size_t history_size;       /* hereditary memory (J * P for the integral law) */
    size_t work_doubles;
    double k1, k1sq, g_inf, max_step, lam_max;
    /* byte offsets from the model's address of its arrays (the block is relocatable); the slope
       gyroscopic, slope and projection matrices are stored transposed (GT: N x N, CT: N x P,
       PmT: P x N) so that their products run as vectorisable axpy loops, summing in the order
       of a row dot product */
    size_t off_K, off_G, off_C, off_Pm, off_w, off_g, off_lam, off_cg, off_glam, off_L;
    /* workspace layout (offsets in doubles) */
    size_t w_cache, w_slots, w_etd, w_vec, w_enew, w_vx, w_e, w_s, w_u, w_h, w_beta, w_v, w_gv,
        w_q, w_diss, w_frame;
};

#define MARR(m, off) ((const double *)((const char *)(m) + (m)->off))
#define MARR_MUT(m, off) ((double *)((char *)(m) + (m)->off))

static size_t round_up(size_t bytes) { return (bytes + 15u) / 16u * 16u; }

static int spec_quadrature(const vs_model_spec *s) { return s->quadrature_intervals ? s->quadrature_intervals : 2 * s->n_modes + 1; }

/* ---- material frame: the frame of a spec, the record capacity rule (vs_frame.c) ---- */
static double spec_lam_min(const vs_model_spec *s)
{
    double lam_min = s->lam[0];
    int i;
    for (i = 1; i < s->n_terms; ++i)
        if (s->lam[i] < lam_min) lam_min = s->lam[i];
    return lam_min;
}

static int vs_frame_record_capacity_unchecked(const vs_model_spec *s, double c_min, double min_interval,
                                              size_t *entries)
{
    if (!is_finite(c_min) || c_min < 0.0 || !is_finite(min_interval) || !(min_interval > 0.0))
        return VS_ERR_ARGUMENT;
    *entries = vs_frame_entries(spec_lam_min(s), c_min, min_interval, s->max_step);
    return *entries ? VS_OK : VS_ERR_ARGUMENT;
}

/* The material frame of a (validated) spec; frame.on = 0 without a frame memory. */
static vs_frame frame_of_spec(const vs_model_spec *s)
{
    vs_frame fr;
    memset(&fr, 0, sizeof fr);
    if (s->frame == VS_FRAME_MATERIAL && s->law != VS_LAW_ELASTIC) {
        int local = s->strain == VS_STRAIN_LOCAL;
        size_t capacity = s->record_capacity;
        if (capacity == 0) vs_frame_record_capacity_unchecked(s, 0.0, s->max_step, &capacity);
        vs_frame_setup(&fr, s->law == VS_LAW_PRONY_INTEGRAL, s->rule, local, s->n_terms,
                       local ? 2 * s->n_modes + 1 : 1, local ? spec_quadrature(s) + 1 : 1, s->inflow_strain,
                       spec_lam_min(s), capacity);
    }
    return fr;
}

static int validate_spec(const vs_model_spec *s)
{
    int i, M;
    double sum_g = 0.0;
    if (s == NULL) return VS_ERR_NULL;
    if (s->abi_version != VS_KERNEL_ABI_VERSION) return VS_ERR_VERSION;
    if (s->n_modes < 1 || s->n_modes > VS_MAX_MODES) return VS_ERR_ARGUMENT;
    M = spec_quadrature(s);
    if (M < 2 * s->n_modes + 1 || M > VS_MAX_QUADRATURE_INTERVALS) return VS_ERR_ARGUMENT;
    if (s->strain != VS_STRAIN_LOCAL && s->strain != VS_STRAIN_AVERAGED) return VS_ERR_ARGUMENT;
    if (s->law < 0 || s->law >= VS_LAW_COUNT) return VS_ERR_ARGUMENT;
    if (s->rule != VS_RULE_LINEAR && s->rule != VS_RULE_LEE_ROGERS) return VS_ERR_ARGUMENT;
    if (s->method != VS_METHOD_RK4 && s->method != VS_METHOD_ETDRK4) return VS_ERR_ARGUMENT;
    if (s->track_dissipation != 0 && s->track_dissipation != 1) return VS_ERR_ARGUMENT;
    if (!is_finite(s->k1) || s->k1 < 0.0) return VS_ERR_ARGUMENT;
    if (!is_finite(s->max_step) || !(s->max_step > 0.0)) return VS_ERR_ARGUMENT;
    if (s->law == VS_LAW_ELASTIC) {
        if (s->n_terms != 0) return VS_ERR_ARGUMENT;
    } else {
        if (s->n_terms < 1 || s->n_terms > VS_MAX_TERMS) return VS_ERR_ARGUMENT;
        if (s->g == NULL || s->lam == NULL) return VS_ERR_NULL;
        for (i = 0; i < s->n_terms; ++i) {
            if (!is_finite(s->g[i]) || !(s->g[i] > 0.0)) return VS_ERR_ARGUMENT;
            if (!is_finite(s->lam[i]) || !(s->lam[i] > 0.0)) return VS_ERR_ARGUMENT;
            sum_g += s->g[i];
        }
        if (sum_g > 1.0 + SUM_G_SLACK) return VS_ERR_ARGUMENT;
    }
    if (s->method == VS_METHOD_ETDRK4 && s->law != VS_LAW_PRONY_DIFFERENTIAL) return VS_ERR_UNSUPPORTED;
    /* -- material frame -- */
    if (s->frame != VS_FRAME_SPATIAL && s->frame != VS_FRAME_MATERIAL) return VS_ERR_ARGUMENT;
    if (!is_finite(s->inflow_strain) || s->record_capacity == 1) return VS_ERR_ARGUMENT;
    if (s->frame == VS_FRAME_MATERIAL && s->law != VS_LAW_ELASTIC) {
        size_t entries;
        if (s->track_dissipation) return VS_ERR_UNSUPPORTED;
        if (s->record_capacity == 0 && vs_frame_record_capacity_unchecked(s, 0.0, s->max_step, &entries) != VS_OK)
            return VS_ERR_ARGUMENT;
    }
    if (s->strain == VS_STRAIN_LOCAL) {
        int given = (s->slope_matrix != NULL) + (s->projection_matrix != NULL) + (s->weights != NULL);
        if (given != 0 && given != 3) return VS_ERR_NULL;
        if (given == 3) {
            size_t k, np = (size_t)(M + 1) * (size_t)s->n_modes;
            for (k = 0; k < np; ++k)
                if (!is_finite(s->slope_matrix[k]) || !is_finite(s->projection_matrix[k])) return VS_ERR_ARGUMENT;
            for (k = 0; k < (size_t)(M + 1); ++k)
                if (!is_finite(s->weights[k])) return VS_ERR_ARGUMENT;
        }
    }
    return VS_OK;
}

/* Sizes and offsets of everything; fills m when non-NULL. Returns the model's bytes. */
static size_t layout(const vs_model_spec *s, struct vs_model *m)
{
    int N = s->n_modes, M = spec_quadrature(s), J = s->n_terms;
    int P = s->strain == VS_STRAIN_LOCAL ? M + 1 : 1;
    size_t nN = (size_t)N, nP = (size_t)P, nJ = (size_t)J;
    size_t local = s->strain == VS_STRAIN_LOCAL;
    vs_frame fr = frame_of_spec(s);
    size_t zstride = fr.on ? fr.block : nP, K1 = (size_t)fr.K1, frP = (size_t)fr.P;
    size_t n_internal = s->law == VS_LAW_PRONY_DIFFERENTIAL ? nJ * zstride : 0;
    size_t size = 2 * nN + n_internal + (size_t)s->track_dissipation;
    size_t off = round_up(sizeof(struct vs_model)), w = 0;
#define TAKE(field, count) do { if (m) m->field = off; off = round_up(off + (count) * sizeof(double)); } while (0)
    TAKE(off_K, nN);
    TAKE(off_G, nN * nN);
    TAKE(off_C, local * nP * nN);
    TAKE(off_Pm, local * nN * nP);
    TAKE(off_w, nP);
    TAKE(off_g, nJ);
    TAKE(off_lam, nJ);
    TAKE(off_cg, nJ);
    TAKE(off_glam, nJ);
    TAKE(off_L, size);
#undef TAKE
#define FTAKE(field, count) do { fr.field = off; off = round_up(off + (count) * sizeof(double)); } while (0)
    if (fr.on) {                           /* the material frame's spectrum (vs_frame_build) */
        FTAKE(off_F, K1 * frP);
        FTAKE(off_inv, K1 * frP);
        FTAKE(off_H, K1 * K1);
        FTAKE(off_kpi, K1);
        FTAKE(off_signs, K1);
        FTAKE(off_nu, K1);
    }
#undef FTAKE
    if (m) {
        m->N = N; m->M = M; m->P = P; m->J = J;
        m->n_internal = n_internal;
        m->zstride = zstride;
        m->frame = fr;
        m->size = size;
        m->history_size = fr.on ? vs_frame_memory_doubles(&fr, fr.capacity)
                                : (s->law == VS_LAW_PRONY_INTEGRAL ? nJ * nP : 0);
    }
    /* workspace, in doubles */
#define WTAKE(field, count) do { if (m) m->field = w; w += (count); } while (0)
    WTAKE(w_cache, 5 + 2 * nJ);            /* magic, d, k1sq, rule, J, g[J], lam[J] */
    WTAKE(w_slots, 4 * (4 * nJ + 2));      /* offsets 0, d/2, d (cached), 0 (diagnostics): a, 1-a,
                                              b, k1^2 g a; alpha, cgq */
    WTAKE(w_etd, 6 * (2 * nJ + 1));        /* E, E2, Q, f1, f2, f3 per distinct linear rate: 0,
                                              -lam_i, and -2 lam_i (the frame's int z^2) */
    WTAKE(w_vec, 8 * size);                /* stage vectors */
    WTAKE(w_enew, nP);
    WTAKE(w_vx, nP);
    WTAKE(w_e, nP);
    WTAKE(w_s, nP);
    WTAKE(w_u, nP);
    WTAKE(w_h, nJ * nP);
    WTAKE(w_beta, 3 * nP);                 /* affine stress offsets per stage offset */
    WTAKE(w_v, nN);
    WTAKE(w_gv, nN);
    WTAKE(w_q, nN);
    WTAKE(w_diss, nP);
    WTAKE(w_frame, fr.on ? vs_frame_work_doubles(&fr) : 0);
#undef WTAKE
    if (m) m->work_doubles = w;
    return off;
}

/* Quadrature nodes x_j = j / M, the slope matrix n pi cos(n pi x_j), trapezoid weights and the
   projection -2 w_j n pi cos(n pi x_j) (basis.SineBasis). */
static void compute_basis(struct vs_model *m)
{
    double *CT = MARR_MUT(m, off_C), *PmT = MARR_MUT(m, off_Pm), *w = MARR_MUT(m, off_w);
    size_t j, n, P = (size_t)m->P, N = (size_t)m->N;
    double step = 1.0 / (double)m->M;
    for (j = 0; j < P; ++j) {
        double x = j == P - 1 ? 1.0 : (double)j * step;
        w[j] = (j == 0 || j == P - 1) ? 0.5 / (double)m->M : 1.0 / (double)m->M;
        for (n = 0; n < N; ++n) {
            double k = (double)(n + 1) * PI;
            CT[n * P + j] = cos(x * k) * k;
            PmT[j * N + n] = -2.0 * (CT[n * P + j] * w[j]);
        }
    }
}

static void build_model(const vs_model_spec *s, struct vs_model *m)
{
    double *K, *G, *g, *lam, *cg, *glam, *L;
    int i, j, N = s->n_modes;
    size_t k;
    double sum_g = 0.0;
    layout(s, m);
    m->magic = MODEL_MAGIC;
    m->owned = 0;
    m->alloc.allocate = NULL; m->alloc.release = NULL; m->alloc.context = NULL;
    m->strain = s->strain; m->law = s->law; m->rule = s->rule; m->method = s->method;
    m->track = s->track_dissipation;
    m->k1 = s->k1;
    m->k1sq = s->k1 * s->k1;
    m->max_step = s->max_step;
    K = MARR_MUT(m, off_K); G = MARR_MUT(m, off_G);
    for (i = 0; i < N; ++i) {
        double wn = (double)(i + 1) * PI;
        K[i] = wn * wn;
    }
    for (i = 0; i < N; ++i)
        for (j = 0; j < N; ++j) {
            double mm = (double)(i + 1), nn = (double)(j + 1);
            G[(size_t)j * (size_t)N + (size_t)i] = ((i + j) % 2 == 1) ? 4.0 * mm * nn / (mm * mm - nn * nn) : 0.0;
        }
    if (m->strain == VS_STRAIN_LOCAL) {
        if (s->slope_matrix != NULL) {
            double *CT = MARR_MUT(m, off_C), *PmT = MARR_MUT(m, off_Pm);
            size_t P = (size_t)m->P, nN = (size_t)N, p, n;
            for (p = 0; p < P; ++p)
                for (n = 0; n < nN; ++n) {
                    CT[n * P + p] = s->slope_matrix[p * nN + n];
                    PmT[p * nN + n] = s->projection_matrix[n * P + p];
                }
            memcpy(MARR_MUT(m, off_w), s->weights, P * sizeof(double));
        } else {
            compute_basis(m);
        }
    } else {
        MARR_MUT(m, off_w)[0] = 1.0;
    }
    g = MARR_MUT(m, off_g); lam = MARR_MUT(m, off_lam); cg = MARR_MUT(m, off_cg); glam = MARR_MUT(m, off_glam);
    m->lam_max = 0.0;
    for (i = 0; i < m->J; ++i) {
        g[i] = s->g[i];
        lam[i] = s->lam[i];
        cg[i] = m->k1sq * g[i];
        glam[i] = g[i] * lam[i];
        sum_g += g[i];
        if (lam[i] > m->lam_max) m->lam_max = lam[i];
    }
    m->g_inf = 1.0 - sum_g > 0.0 ? 1.0 - sum_g : 0.0;
    /* diagonal linear part of ETDRK4: -lam_i on the internal variables of term i */
    L = MARR_MUT(m, off_L);
    for (k = 0; k < m->size; ++k) L[k] = 0.0;
    if (m->law == VS_LAW_PRONY_DIFFERENTIAL)
        for (i = 0; i < m->J; ++i)
            for (k = 0; k < m->zstride; ++k) L[2 * (size_t)N + (size_t)i * m->zstride + k] = -lam[i];
    if (m->law == VS_LAW_PRONY_DIFFERENTIAL && m->frame.on)    /* int z^2 relaxes at 2 lam */
        for (i = 0; i < m->J; ++i) L[2 * (size_t)N + (size_t)i * m->zstride + 4 * (size_t)m->frame.K1] = -2.0 * lam[i];
    if (m->frame.on)
        vs_frame_build(&m->frame, m->M, MARR(m, off_w), MARR_MUT(m, frame.off_F), MARR_MUT(m, frame.off_inv),
                       MARR_MUT(m, frame.off_H), MARR_MUT(m, frame.off_kpi), MARR_MUT(m, frame.off_signs),
                       MARR_MUT(m, frame.off_nu));
}

/* The model data of the material frame as pointers (vs_frame.c works on them). */
static vs_frame_view frame_view(const vs_model *m)
{
    vs_frame_view v;
    v.fr = &m->frame;
    v.F = MARR(m, frame.off_F);
    v.inv = MARR(m, frame.off_inv);
    v.H = MARR(m, frame.off_H);
    v.kpi = MARR(m, frame.off_kpi);
    v.signs = MARR(m, frame.off_signs);
    v.nu = MARR(m, frame.off_nu);
    v.g = MARR(m, off_g);
    v.lam = MARR(m, off_lam);
    v.cg = MARR(m, off_cg);
    v.w = MARR(m, off_w);
    v.k1sq = m->k1sq;
    v.g_inf = m->g_inf;
    return v;
}

static int check_model(const vs_model *m)
{
    if (m == NULL) return VS_ERR_NULL;
    return m->magic == MODEL_MAGIC ? VS_OK : VS_ERR_ARGUMENT;
}

/* ============================================================================================
 * Step coefficients (cached in the workspace per step size)
 * ============================================================================================ */
/* Weights of the hereditary recursion at offset t into a step (materials.Prony._weights and
   _affine_weights): a = exp(-lam t), 1 - a, b = (1 - a)/(lam t) (series below the switch),
   k1^2 g a; alpha and cgq of the affine form s = alpha e + beta. */
typedef struct {
    const double *a, *oma, *b, *cga;
    double alpha, cgq;
} slot;

static slot slot_at(const vs_model *m, const double *work, int index)
{
    const double *base = work + m->w_slots + (size_t)index * (4 * (size_t)m->J + 2);
    size_t J = (size_t)m->J;
    slot s;
    s.a = base; s.oma = base + J; s.b = base + 2 * J; s.cga = base + 3 * J;
    s.alpha = base[4 * J]; s.cgq = base[4 * J + 1];
    return s;
}

static void compute_slot(const vs_model *m, double *work, int index, double t)
{
    double *base = work + m->w_slots + (size_t)index * (4 * (size_t)m->J + 2);
    size_t J = (size_t)m->J, i;
    const double *lam = MARR(m, off_lam), *cg = MARR(m, off_cg);
    double sum_p = 0.0, sum_q = 0.0;
    for (i = 0; i < J; ++i) {
        double x = lam[i] * t, a = exp(-x), b, p, q;
        b = x > SERIES_SWITCH ? -expm1(-x) / x : 1.0 - 0.5 * x;
        base[i] = a;
        base[J + i] = 1.0 - a;
        base[2 * J + i] = b;
        base[3 * J + i] = cg[i] * a;
        if (m->rule == VS_RULE_LEE_ROGERS) {
            p = q = 0.5 * (1.0 - a);
        } else {
            p = 1.0 - b;
            q = b - a;
        }
        sum_p += cg[i] * p;
        sum_q += cg[i] * q;
    }
    base[4 * J] = m->k1sq - sum_p;
    base[4 * J + 1] = sum_q;
}

/* ETDRK4 coefficients of dy/dtau = L y + N(y) for one diagonal entry L (integrate.etd_weights):
   E = e^z, E2 = e^(z/2) and d times Q = (e^(z/2) - 1)/z, f1 = (-4 - z + e^z (4 - 3z + z^2))/z^3,
   f2 = (2 + z + e^z (z - 2))/z^3, f3 = (-4 - 3z - z^2 + e^z (4 - z))/z^3 with z = d L; f1..f3 by
   their Taylor series (Horner) for |z| <= ETD_SERIES_RADIUS, where the closed forms cancel. The
   series coefficients are built by the same products as in the numpy code, so every bit agrees. */
static void etd_entry(double d, double L, double *out)
{
    double z = d * L, fact = 6.0, a[ETD_SERIES_TERMS], b[ETD_SERIES_TERMS], c[ETD_SERIES_TERMS];
    double w1, w2, w3;
    int j;
    out[0] = exp(d * L);
    out[1] = exp(0.5 * d * L);
    out[2] = d * (z == 0.0 ? 0.5 : expm1(0.5 * z) / z);
    if (fabs(z) <= ETD_SERIES_RADIUS) {
        for (j = 0; j < ETD_SERIES_TERMS; ++j) {
            if (j > 0) fact *= (double)(j + 3);
            a[j] = (double)((j + 1) * (j + 1)) / fact;
            b[j] = (double)(j + 1) / fact;
            c[j] = (double)(1 - j) / fact;
        }
        w1 = w2 = w3 = 0.0;
        for (j = ETD_SERIES_TERMS - 1; j >= 0; --j) {
            w1 = w1 * z + a[j];
            w2 = w2 * z + b[j];
            w3 = w3 * z + c[j];
        }
    } else {
        double e = exp(z), z3 = z * z * z;
        w1 = (-4.0 - z + e * (4.0 - 3.0 * z + z * z)) / z3;
        w2 = (2.0 + z + e * (-2.0 + z)) / z3;
        w3 = (-4.0 - 3.0 * z - z * z + e * (4.0 - z)) / z3;
    }
    out[3] = d * w1;
    out[4] = d * w2;
    out[5] = d * w3;
}

/* Make the workspace hold the coefficients of step d for this model's coefficients. */
static void ensure_coefficients(const vs_model *m, double *work, double d)
{
    double *key = work + m->w_cache;
    const double *g = MARR(m, off_g), *lam = MARR(m, off_lam);
    size_t J = (size_t)m->J, i;
    int valid = key[0] == CACHE_MAGIC && key[1] == d && key[2] == m->k1sq && key[3] == (double)m->rule
        && key[4] == (double)(m->J + 1000 * m->method);
    for (i = 0; valid && i < J; ++i) valid = key[5 + i] == g[i] && key[5 + J + i] == lam[i];
    if (valid) return;
    if (m->J > 0) {
        compute_slot(m, work, 0, 0.0);
        compute_slot(m, work, 1, 0.5 * d);
        compute_slot(m, work, 2, d);
    }
    if (m->method == VS_METHOD_ETDRK4) {
        double *etd = work + m->w_etd;
        etd_entry(d, 0.0, etd);
        for (i = 0; i < J; ++i) etd_entry(d, -lam[i], etd + 6 * (i + 1));
        if (m->frame.on)
            for (i = 0; i < J; ++i) etd_entry(d, -2.0 * lam[i], etd + 6 * (J + i + 1));
    }
    key[1] = d; key[2] = m->k1sq; key[3] = (double)m->rule; key[4] = (double)(m->J + 1000 * m->method);
    for (i = 0; i < J; ++i) { key[5 + i] = g[i]; key[5 + J + i] = lam[i]; }
    key[0] = CACHE_MAGIC;
}

/* ============================================================================================
 * Constitutive laws (materials.py). Each law is a block of functions behind law_ops; a new law
 * adds one block and one table entry.
 *   affine:     fills alpha, beta (P) with s = alpha e + beta over the step at an offset, or
 *               returns 0 when the law is not affine in the current strain (internal ODEs)
 *   stress:     s (P) from e, the internal variables z, the frozen memory and the offset weights;
 *               q_eff receives the internal variable the energy densities use (z or the
 *               stage-updated history h), or NULL
 *   rate:       dz/dtau of the internal variables (or nothing); gets the stage, so a law whose
 *               internal fields are advected along the span can use the transport speed
 *   commit:     hereditary memory after a completed step
 *   stored / dissipation: energy densities (P) for strain e and internal variable q
 * ============================================================================================ */
typedef struct {
    double c, dc, T;           /* excitation at the stage time */
    const double *history;     /* frozen hereditary memory (J x P) or NULL */
    const double *e_ref;       /* strain at the step start */
    slot w;                    /* weights at the stage offset */
    int affine;                /* s = alpha e + beta */
    double alpha;
    const double *beta;        /* [P] */
    double *frame_slot;        /* material frame: the frozen stage data (vs_frame_stage) */
} stage;

typedef struct {
    int (*affine)(const vs_model *m, const double *history, const double *e_ref, const slot *w,
                  double *alpha, double *beta);
    void (*stress)(const vs_model *m, const double *e, const double *z, const stage *st, double *s,
                   double *h_scratch, const double **q_eff);
    void (*rate)(const vs_model *m, const stage *st, const double *e, const double *z, double *zdot);
    void (*commit)(const vs_model *m, double *history, const double *e_ref, const double *e_new, const slot *w);
    void (*stored)(const vs_model *m, const double *e, const double *q, double *out);
    void (*dissipation)(const vs_model *m, const double *e, const double *q, double *out);
} law_ops;

/* -- shared by the Prony laws ------------------------------------------------------------------- */
/* materials.Prony._advance: h(t) = a H + ... for strain e at offset t (weights w) */
static void prony_advance(const vs_model *m, const double *H, const double *e_ref, const double *e,
                          const slot *w, double *h)
{
    size_t P = (size_t)m->P, J = (size_t)m->J, i, p;
    for (i = 0; i < J; ++i) {
        double a = w->a[i], oma = w->oma[i], b = w->b[i];
        const double *Hi = H + i * P;
        double *hi = h + i * P;
        if (m->rule == VS_RULE_LEE_ROGERS)
            for (p = 0; p < P; ++p) hi[p] = a * Hi[p] + oma * (0.5 * (e[p] + e_ref[p]));
        else
            for (p = 0; p < P; ++p) hi[p] = a * Hi[p] + e[p] - a * e_ref[p] - b * (e[p] - e_ref[p]);
    }
}

/* s = k1^2 e - sum_i k1^2 g_i q_i */
static void prony_stress_from(const vs_model *m, const double *e, const double *q, double *s)
{
    size_t P = (size_t)m->P, J = (size_t)m->J, i, p;
    const double *cg = MARR(m, off_cg);
    for (p = 0; p < P; ++p) {
        double sum = cg[0] * q[p];
        for (i = 1; i < J; ++i) sum += cg[i] * q[i * P + p];
        s[p] = m->k1sq * e[p] - sum;
    }
}

/* sum_i w_i (e - q_i)^2 at one strain point; q_i = q[i * P] */
static double weighted_squares(const double *w, size_t J, double e, const double *q, size_t P)
{
    double d0 = e - q[0], sum = w[0] * (d0 * d0);
    size_t i;
    for (i = 1; i < J; ++i) {
        double di = e - q[i * P];
        sum += w[i] * (di * di);
    }
    return sum;
}

static void prony_stored(const vs_model *m, const double *e, const double *q, double *out)
{
    size_t P = (size_t)m->P, J = (size_t)m->J, p;
    const double *g = MARR(m, off_g);
    for (p = 0; p < P; ++p)
        out[p] = 0.5 * m->k1sq * (m->g_inf * (e[p] * e[p]) + weighted_squares(g, J, e[p], q + p, P));
}

static void prony_dissipation(const vs_model *m, const double *e, const double *q, double *out)
{
    size_t P = (size_t)m->P, J = (size_t)m->J, p;
    const double *glam = MARR(m, off_glam);
    for (p = 0; p < P; ++p) out[p] = m->k1sq * weighted_squares(glam, J, e[p], q + p, P);
}

static void no_rate(const vs_model *m, const stage *st, const double *e, const double *z, double *zdot)
{
    (void)m; (void)st; (void)e; (void)z; (void)zdot;
}

static void no_commit(const vs_model *m, double *history, const double *e_ref, const double *e_new, const slot *w)
{
    (void)m; (void)history; (void)e_ref; (void)e_new; (void)w;
}

/* -- elastic: s = k1^2 e ------------------------------------------------------------------------ */
static int elastic_affine(const vs_model *m, const double *history, const double *e_ref, const slot *w,
                          double *alpha, double *beta)
{
    int p;
    (void)history; (void)e_ref; (void)w;
    *alpha = m->k1sq;
    for (p = 0; p < m->P; ++p) beta[p] = 0.0;
    return 1;
}

static void elastic_stress(const vs_model *m, const double *e, const double *z, const stage *st, double *s,
                           double *h_scratch, const double **q_eff)
{
    int p;
    (void)z; (void)st; (void)h_scratch;
    for (p = 0; p < m->P; ++p) s[p] = m->k1sq * e[p];
    *q_eff = NULL;
}

static void elastic_stored(const vs_model *m, const double *e, const double *q, double *out)
{
    int p;
    (void)q;
    for (p = 0; p < m->P; ++p) out[p] = 0.5 * m->k1sq * (e[p] * e[p]);
}

static void elastic_dissipation(const vs_model *m, const double *e, const double *q, double *out)
{
    int p;
    (void)e; (void)q;
    for (p = 0; p < m->P; ++p) out[p] = 0.0;
}

/* -- Prony integral law with the O(1) recursion (materials.Prony) -------------------------------- */
static int integral_affine(const vs_model *m, const double *history, const double *e_ref, const slot *w,
                           double *alpha, double *beta)
{
    size_t P = (size_t)m->P, J = (size_t)m->J, i, p;
    *alpha = w->alpha;
    for (p = 0; p < P; ++p) {
        double sum = w->cga[0] * history[p];
        for (i = 1; i < J; ++i) sum += w->cga[i] * history[i * P + p];
        beta[p] = -(sum + w->cgq * e_ref[p]);
    }
    return 1;
}

static void integral_stress(const vs_model *m, const double *e, const double *z, const stage *st, double *s,
                            double *h_scratch, const double **q_eff)
{
    (void)z;
    prony_advance(m, st->history, st->e_ref, e, &st->w, h_scratch);
    prony_stress_from(m, e, h_scratch, s);
    *q_eff = h_scratch;
}

static void integral_commit(const vs_model *m, double *history, const double *e_ref, const double *e_new, const slot *w)
{
    /* in place: each entry of h depends only on the same entry of H */
    prony_advance(m, history, e_ref, e_new, w, history);
}

/* -- Prony differential law: s = k1^2 e - k1^2 sum g_i z_i, z_i' = lam_i (e - z_i) ---------------- */
static int differential_affine(const vs_model *m, const double *history, const double *e_ref, const slot *w,
                               double *alpha, double *beta)
{
    (void)m; (void)history; (void)e_ref; (void)w; (void)alpha; (void)beta;
    return 0;
}

static void differential_stress(const vs_model *m, const double *e, const double *z, const stage *st, double *s,
                                double *h_scratch, const double **q_eff)
{
    (void)st; (void)h_scratch;
    prony_stress_from(m, e, z, s);
    *q_eff = z;
}

static void differential_rate(const vs_model *m, const stage *st, const double *e, const double *z, double *zdot)
{
    size_t P = (size_t)m->P, J = (size_t)m->J, i, p;
    const double *lam = MARR(m, off_lam);
    (void)st;
    for (i = 0; i < J; ++i)
        for (p = 0; p < P; ++p) zdot[i * P + p] = lam[i] * (e[p] - z[i * P + p]);
}

static const law_ops LAWS[VS_LAW_COUNT] = {
    {elastic_affine, elastic_stress, no_rate, no_commit, elastic_stored, elastic_dissipation},
    {integral_affine, integral_stress, no_rate, integral_commit, prony_stored, prony_dissipation},
    {differential_affine, differential_stress, differential_rate, no_commit, prony_stored, prony_dissipation},
};

/* ============================================================================================
 * The semi-discrete model (model.StringModel)
 * ============================================================================================ */
static void excitation_at(const vs_inputs *in, double tau, double *c, double *dc, double *T)
{
    if (in->kind == VS_INPUT_HARMONIC) {
        double w0 = in->omega0 * tau;
        *c = in->b0 + in->b1 * sin(w0);
        *dc = in->b1 * in->omega0 * cos(w0);
        *T = 1.0 + in->nu * cos(in->omega_f * tau);
    } else if (in->kind == VS_INPUT_HELD) {
        *c = in->c + in->dc * (tau - in->tau_k);
        *dc = in->dc;
        *T = in->tension;
    } else {
        *c = in->c;
        *dc = 0.0;
        *T = in->tension;
    }
}

/* e at the strain points (and V_x at the nodes for the local strain) */
static void strain_of(const vs_model *m, const double *f, double *e, double *vx)
{
    int p;
    if (m->strain == VS_STRAIN_LOCAL) {
        matvec_transposed(MARR(m, off_C), f, (size_t)m->P, (size_t)m->N, vx);
        for (p = 0; p < m->P; ++p) e[p] = 0.5 * vx[p] * vx[p];
    } else {
        const double *K = MARR(m, off_K);
        double kff = 0.0;
        int n;
        for (n = 0; n < m->N; ++n) kff += K[n] * (f[n] * f[n]);
        e[0] = 0.25 * kff;
    }
}

static double integrate_points(const vs_model *m, const double *values)
{
    return m->strain == VS_STRAIN_LOCAL ? dot(values, MARR(m, off_w), m->P) : values[0];
}

/* out[N:2N] = q - G (2 c g + c' f) - ((T - c^2) K) f, the linear part of the modal equations */
static void modal_acceleration(const vs_model *m, const stage *st, const double *f, const double *g,
                               const double *q, double *work, double *acc)
{
    const double *K = MARR(m, off_K);
    double *v = work + m->w_v, *gv = work + m->w_gv;
    double two_c = 2.0 * st->c, coef = st->T - st->c * st->c;
    int N = m->N, i, j;
    for (j = 0; j < N; ++j) v[j] = two_c * g[j] + st->dc * f[j];
    matvec_transposed(MARR(m, off_G), v, (size_t)N, (size_t)N, gv);   /* G is stored transposed */
    for (i = 0; i < N; ++i) acc[i] = q[i] - gv[i] - (coef * K[i]) * f[i];
}

/* dy/dtau (model.StringModel.rhs) */
static void rhs(const vs_model *m, const stage *st, const double *y, double *out, double *work)
{
    int N = m->N, P = m->P, n, p;
    const double *f = y, *g = y + N;
    double *vx = work + m->w_vx, *u = work + m->w_u, *q = work + m->w_q;
    const double *K = MARR(m, off_K);
    for (n = 0; n < N; ++n) out[n] = g[n];
    if (st->affine) {                               /* s = alpha e + beta */
        if (m->strain == VS_STRAIN_LOCAL) {
            double half_alpha = 0.5 * st->alpha;
            matvec_transposed(MARR(m, off_C), f, (size_t)P, (size_t)N, vx);
            for (p = 0; p < P; ++p) u[p] = vx[p] * (half_alpha * (vx[p] * vx[p]) + st->beta[p]);
            matvec_transposed(MARR(m, off_Pm), u, (size_t)N, (size_t)P, q);
        } else {
            double kff = 0.0, s;
            for (n = 0; n < N; ++n) kff += K[n] * (f[n] * f[n]);
            s = st->alpha * 0.25 * kff + st->beta[0];
            for (n = 0; n < N; ++n) q[n] = -s * K[n] * f[n];
        }
        modal_acceleration(m, st, f, g, q, work, out + N);
        return;
    }
    {
        const law_ops *law = &LAWS[m->law];
        double *e = work + m->w_e, *s = work + m->w_s;
        const double *z = y + 2 * N, *q_eff = NULL;
        strain_of(m, f, e, vx);
        if (m->frame.on) {             /* material frame: stress from the moments, their rates */
            vs_frame_view v = frame_view(m);
            vs_frame_stress(&v, st->frame_slot, e, z, s, out + 2 * N, work + m->w_frame);
        } else {
            law->stress(m, e, z, st, s, work + m->w_h, &q_eff);
        }
        if (m->strain == VS_STRAIN_LOCAL) {
            for (p = 0; p < P; ++p) u[p] = s[p] * vx[p];
            matvec_transposed(MARR(m, off_Pm), u, (size_t)N, (size_t)P, q);
        } else {
            for (n = 0; n < N; ++n) q[n] = -s[0] * K[n] * f[n];
        }
        modal_acceleration(m, st, f, g, q, work, out + N);
        if (m->n_internal && !m->frame.on) law->rate(m, st, e, z, out + 2 * N);
        if (m->track) {
            double *diss = work + m->w_diss;
            law->dissipation(m, e, q_eff, diss);
            out[m->size - 1] = integrate_points(m, diss);
        }
    }
}

/* ============================================================================================
 * Steppers (integrate.Stepper._rk4, _etdrk4) and the step sequence (_advance_fixed)
 * ============================================================================================ */
/* The three stage memories of a step: offsets 0, d/2, d (model.stage_memory). VS_OK, or the
   material frame's VS_ERR_SPEED with the time in *tau_fail. */
static int prepare_stages(const vs_model *m, const vs_state *state, const vs_inputs *in, double tau,
                          double d, double *work, stage st[3], double *tau_fail)
{
    const law_ops *law = &LAWS[m->law];
    double times[3], thetas[3];
    int k;
    times[0] = tau; times[1] = tau + 0.5 * d; times[2] = tau + d;
    thetas[0] = 0.0; thetas[1] = 0.5 * d; thetas[2] = d;
    for (k = 0; k < 3; ++k) {
        double *beta = work + m->w_beta + (size_t)k * (size_t)m->P;
        excitation_at(in, times[k], &st[k].c, &st[k].dc, &st[k].T);
        st[k].history = state->history;
        st[k].e_ref = state->e_ref;
        if (m->J > 0) st[k].w = slot_at(m, work, k);
        else memset(&st[k].w, 0, sizeof(slot));
        st[k].affine = !m->track && !m->frame.on
            && law->affine(m, state->history, state->e_ref, &st[k].w, &st[k].alpha, beta);
        st[k].beta = beta;
        st[k].frame_slot = NULL;
    }
    if (m->frame.on) {                 /* material frame: speed, outflow data, recursion per offset */
        vs_frame_view v = frame_view(m);
        double *fw = work + m->w_frame, *ehat_ref = fw + 3 * vs_frame_slot_doubles(&m->frame);
        if (m->frame.integral) vs_frame_coefficients(&v, state->e_ref, ehat_ref);
        for (k = 0; k < 3; ++k) {
            int status;
            st[k].frame_slot = fw + (size_t)k * vs_frame_slot_doubles(&m->frame);
            status = vs_frame_stage(&v, state->history, ehat_ref, tau, thetas[k], st[0].c, st[0].dc, st[k].c,
                                    st[k].dc, st[k].frame_slot, fw, tau_fail);
            if (status != VS_OK) return status;
        }
    }
    return VS_OK;
}

static void rk4_step(const vs_model *m, const stage st[3], const double *y, double d, double *work,
                     double *y_new)
{
    size_t n = m->size, i;
    double *k1 = work + m->w_vec, *k2 = k1 + n, *k3 = k2 + n, *k4 = k3 + n, *ys = k4 + n;
    double h2 = 0.5 * d, d6 = d / 6.0;
    rhs(m, &st[0], y, k1, work);
    for (i = 0; i < n; ++i) ys[i] = y[i] + h2 * k1[i];
    rhs(m, &st[1], ys, k2, work);
    for (i = 0; i < n; ++i) ys[i] = y[i] + h2 * k2[i];
    rhs(m, &st[1], ys, k3, work);
    for (i = 0; i < n; ++i) ys[i] = y[i] + d * k3[i];
    rhs(m, &st[2], ys, k4, work);
    for (i = 0; i < n; ++i) y_new[i] = y[i] + d6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
}

/* ETDRK4 coefficient index of state component i: 0 for L = 0, 1 + term for the internal variables,
   1 + J + term for the material frame's int z^2 of a term (L = -2 lam) */
static size_t etd_index(const vs_model *m, size_t i)
{
    size_t lo = 2 * (size_t)m->N, term;
    if (i < lo || i >= lo + m->n_internal) return 0;
    term = (i - lo) / m->zstride;
    if (m->frame.on && (i - lo) % m->zstride == 4 * (size_t)m->frame.K1) return 1 + (size_t)m->J + term;
    return 1 + term;
}

static void etdrk4_step(const vs_model *m, const stage st[3], const double *y, double *work, double *y_new)
{
    size_t n = m->size, i;
    const double *L = MARR(m, off_L), *etd = work + m->w_etd;
    double *Nu = work + m->w_vec, *Na = Nu + n, *Nb = Na + n, *Nc = Nb + n, *a = Nc + n, *b = a + n,
           *c = b + n;
    rhs(m, &st[0], y, Nu, work);
    for (i = 0; i < n; ++i) {
        const double *cf = etd + 6 * etd_index(m, i);
        Nu[i] = Nu[i] - L[i] * y[i];
        a[i] = cf[1] * y[i] + cf[2] * Nu[i];
    }
    rhs(m, &st[1], a, Na, work);
    for (i = 0; i < n; ++i) {
        const double *cf = etd + 6 * etd_index(m, i);
        Na[i] = Na[i] - L[i] * a[i];
        b[i] = cf[1] * y[i] + cf[2] * Na[i];
    }
    rhs(m, &st[1], b, Nb, work);
    for (i = 0; i < n; ++i) {
        const double *cf = etd + 6 * etd_index(m, i);
        Nb[i] = Nb[i] - L[i] * b[i];
        c[i] = cf[1] * a[i] + cf[2] * (2.0 * Nb[i] - Nu[i]);
    }
    rhs(m, &st[2], c, Nc, work);
    for (i = 0; i < n; ++i) {
        const double *cf = etd + 6 * etd_index(m, i);
        Nc[i] = Nc[i] - L[i] * c[i];
        y_new[i] = cf[0] * y[i] + cf[3] * Nu[i] + 2.0 * cf[4] * (Na[i] + Nb[i]) + cf[5] * Nc[i];
    }
}

/* One step of length d from the state at time tau; accepts it unless the result is not finite. */
static int take_step(const vs_model *m, vs_state *state, const vs_inputs *in, double tau, double d,
                     double tau_new, double *work, vs_report *report)
{
    stage st[3];
    double *y_new = work + m->w_vec + 7 * m->size, *e_new = work + m->w_enew;
    size_t i;
    int status;
    ensure_coefficients(m, work, d);
    status = prepare_stages(m, state, in, tau, d, work, st, &report->tau_fail);
    if (status != VS_OK) return status;
    if (m->method == VS_METHOD_ETDRK4) etdrk4_step(m, st, state->y, work, y_new);
    else rk4_step(m, st, state->y, d, work, y_new);
    for (i = 0; i < m->size; ++i)
        if (!is_finite(y_new[i])) {
            report->tau_fail = tau_new;
            return VS_NONFINITE_STATE;
        }
    strain_of(m, y_new, e_new, work + m->w_vx);
    if (m->frame.on) {                 /* material frame: moments and the inflow record */
        vs_frame_view v = frame_view(m);
        status = vs_frame_commit(&v, state->history, e_new, y_new + 2 * m->N, tau, d, st[0].c, st[0].dc, st[2].c,
                                 st[2].dc, work + m->w_frame, &report->tau_fail);
        if (status != VS_OK) {
            if (status == VS_ERR_CAPACITY) report->tau_fail = tau_new;
            return status;
        }
    } else if (m->history_size) {
        slot w = slot_at(m, work, 2);
        LAWS[m->law].commit(m, state->history, state->e_ref, e_new, &w);
    }
    memcpy(state->y, y_new, m->size * sizeof(double));
    memcpy(state->e_ref, e_new, (size_t)m->P * sizeof(double));
    state->tau = tau_new;
    report->n_steps += 1;
    return VS_OK;
}

/* integrate.Stepper.advance_to / _advance_fixed: graded initial-layer steps, then equal steps
   landing exactly on tau_target. */
/* Hook of the truncation monitor (vs_truncation.h): NULL for the plain calls. */
typedef struct monitor_hook monitor_hook;
static int monitor_after_step(const vs_model *m, const vs_state *state, const vs_inputs *in, monitor_hook *hook,
                              double tau_target, double d);

static int advance_impl(const vs_model *m, vs_state *state, const vs_inputs *in, double tau_target,
                        double *work, vs_report *report, monitor_hook *hook)
{
    double span = tau_target - state->tau, count, d, tau0;
    long long n, k;
    int status;
    if (span < 0.0) return VS_ERR_TIME;
    if (span == 0.0) return VS_OK;
    while (state->layer_step != 0.0 && span > 0.0) {
        d = state->layer_step <= span ? state->layer_step : span;
        if (d >= span * (1.0 - STEP_SLACK)) d = span;
        status = take_step(m, state, in, state->tau, d, d == span ? tau_target : state->tau + d, work, report);
        if (status != VS_OK) return status;
        if (hook != NULL && (status = monitor_after_step(m, state, in, hook, tau_target, d)) != VS_OK) return status;
        span = tau_target - state->tau;
        state->layer_step = 2.0 * state->layer_step >= m->max_step ? 0.0 : 2.0 * state->layer_step;
    }
    if (span <= 0.0) {
        state->tau = tau_target;
        return VS_OK;
    }
    count = ceil(span / m->max_step * (1.0 - STEP_SLACK));
    if (!(count <= MAX_STEPS_PER_CALL)) return VS_ERR_ARGUMENT;
    n = count < 1.0 ? 1 : (long long)count;
    d = span / (double)n;
    tau0 = state->tau;
    for (k = 0; k < n; ++k) {
        double tau = tau0 + (double)k * d;
        status = take_step(m, state, in, tau, d, tau + d, work, report);
        if (status != VS_OK) return status;
        if (hook != NULL && (status = monitor_after_step(m, state, in, hook, tau_target, d)) != VS_OK) return status;
    }
    state->tau = tau_target;
    return VS_OK;
}

/* ============================================================================================
 * Diagnostics at a step boundary (model.StringModel.energy, mean_stress, dissipated).
 * One function per VS_DIAG_* entry; a new diagnostic adds one function and one table entry.
 * ============================================================================================ */
/* slot of the offset-0 weights used at step boundaries (outside the step cache) */
#define DIAG_SLOT 3

typedef double (*diag_fn)(const vs_model *m, const vs_state *state, const vs_inputs *in, double *work);

/* strain, and the law's stress / internal variable at offset 0 with the memory up to date */
static const double *boundary_internal(const vs_model *m, const vs_state *state, double *work, double *e,
                                       double *s)
{
    stage st;
    const double *q_eff = NULL;
    strain_of(m, state->y, e, work + m->w_vx);
    memset(&st, 0, sizeof st);
    st.history = state->history;
    st.e_ref = e;
    if (m->J > 0) {
        compute_slot(m, work, DIAG_SLOT, 0.0);
        st.w = slot_at(m, work, DIAG_SLOT);
    }
    LAWS[m->law].stress(m, e, state->y + 2 * m->N, &st, s, work + m->w_h, &q_eff);
    return q_eff;
}

static double diag_energy(const vs_model *m, const vs_state *state, const vs_inputs *in, double *work)
{
    const double *f = state->y, *g = state->y + m->N, *K = MARR(m, off_K), *q;
    double *e = work + m->w_e, *s = work + m->w_s, *stored = work + m->w_diss;
    double c, dc, T, kff = 0.0, stored_total;
    int n;
    excitation_at(in, state->tau, &c, &dc, &T);
    if (m->frame.on) {
        vs_frame_view v = frame_view(m);
        strain_of(m, state->y, e, work + m->w_vx);
        stored_total = vs_frame_stored_energy(&v, state->history, e, state->y + 2 * m->N, work + m->w_frame);
    } else {
        q = boundary_internal(m, state, work, e, s);
        LAWS[m->law].stored(m, e, q, stored);
        stored_total = integrate_points(m, stored);
    }
    for (n = 0; n < m->N; ++n) kff += K[n] * (f[n] * f[n]);
    return 0.25 * dot(g, g, m->N) + 0.25 * (T - c * c) * kff + stored_total;
}

static double diag_mean_stress(const vs_model *m, const vs_state *state, const vs_inputs *in, double *work)
{
    double *e = work + m->w_e, *s = work + m->w_s;
    (void)in;
    if (m->frame.on) {
        vs_frame_view v = frame_view(m);
        strain_of(m, state->y, e, work + m->w_vx);
        return vs_frame_mean_stress(&v, state->history, e, state->y + 2 * m->N, work + m->w_frame);
    }
    boundary_internal(m, state, work, e, s);
    return integrate_points(m, s);
}

static double diag_dissipated(const vs_model *m, const vs_state *state, const vs_inputs *in, double *work)
{
    (void)in; (void)work;
    return m->track ? state->y[m->size - 1] : NAN;
}

static const diag_fn DIAGNOSTICS[VS_DIAG_COUNT] = {diag_energy, diag_mean_stress, diag_dissipated};

/* ============================================================================================
 * Entry points
 * ============================================================================================ */
int vs_abi_version(void) { return VS_KERNEL_ABI_VERSION; }

size_t vs_struct_size(int which)
{
    switch (which) {
    case VS_STRUCT_MODEL_SPEC: return sizeof(vs_model_spec);
    case VS_STRUCT_DIMS: return sizeof(vs_dims);
    case VS_STRUCT_STATE: return sizeof(vs_state);
    case VS_STRUCT_INPUTS: return sizeof(vs_inputs);
    case VS_STRUCT_REPORT: return sizeof(vs_report);
    case VS_STRUCT_RECORD: return sizeof(vs_record);
    case VS_STRUCT_ALLOCATOR: return sizeof(vs_allocator);
    default: return 0;
    }
}

const char *vs_status_message(int status)
{
    switch (status) {
    case VS_OK: return "ok";
    case VS_ERR_NULL: return "a required pointer argument is NULL";
    case VS_ERR_SIZE: return "a buffer or array is too small or misaligned";
    case VS_ERR_ARGUMENT: return "an argument is out of range or not finite";
    case VS_ERR_UNSUPPORTED: return "the combination is not covered by the kernel";
    case VS_ERR_TIME: return "the target time lies before the current time, or output times decrease";
    case VS_ERR_VERSION: return "the caller's structures have another layout (abi_version)";
    case VS_NONFINITE_STATE: return "the state became non-finite; the last finite state is kept";
    case VS_ERR_SPEED: return "material frame: the transport speed is negative, or a step is longer than the "
                              "transit time 1/c; the last state is kept";
    case VS_ERR_CAPACITY: return "material frame: the inflow record is full (give the state a larger record, "
                                 "see vs_frame_record_capacity); the last state is kept";
    default: return "unknown status";
    }
}

int vs_model_size(const vs_model_spec *spec, size_t *bytes)
{
    int status;
    if (bytes == NULL) return VS_ERR_NULL;
    status = validate_spec(spec);
    if (status != VS_OK) return status;
    *bytes = layout(spec, NULL);
    return VS_OK;
}

int vs_frame_record_capacity(const vs_model_spec *spec, double c_min, double min_interval, size_t *entries)
{
    int status;
    if (entries == NULL) return VS_ERR_NULL;
    status = validate_spec(spec);
    if (status != VS_OK) return status;
    *entries = 0;
    if (spec->frame != VS_FRAME_MATERIAL || spec->law == VS_LAW_ELASTIC) return VS_OK;
    return vs_frame_record_capacity_unchecked(spec, c_min, min_interval, entries);
}

int vs_model_init(const vs_model_spec *spec, void *memory, size_t bytes, vs_model **model)
{
    size_t need;
    int status;
    if (model == NULL || memory == NULL) return VS_ERR_NULL;
    *model = NULL;
    status = vs_model_size(spec, &need);
    if (status != VS_OK) return status;
    if (bytes < need || !aligned_for_double(memory)) return VS_ERR_SIZE;
    build_model(spec, (struct vs_model *)memory);
    *model = (struct vs_model *)memory;
    return VS_OK;
}

#if defined(VS_KERNEL_SHARED)
/* the default allocator of the standalone library (see vs_kernel.h: build configurations) */
static void *default_allocate(void *context, size_t bytes) { (void)context; return malloc(bytes); }
static void default_release(void *context, void *memory) { (void)context; free(memory); }
#endif

int vs_model_create(const vs_model_spec *spec, const vs_allocator *allocator, vs_model **model)
{
    vs_allocator alloc;
    size_t need;
    void *memory;
    int status;
    if (model == NULL) return VS_ERR_NULL;
    *model = NULL;
    if (allocator != NULL && (allocator->allocate == NULL || allocator->release == NULL)) return VS_ERR_NULL;
#if !defined(VS_KERNEL_SHARED)
    if (allocator == NULL) return VS_ERR_NULL;   /* embedded: memory only from the caller */
#endif
    status = vs_model_size(spec, &need);
    if (status != VS_OK) return status;
#if defined(VS_KERNEL_SHARED)
    if (allocator == NULL) {
        alloc.allocate = default_allocate;
        alloc.release = default_release;
        alloc.context = NULL;
    } else
#endif
    alloc = *allocator;
    memory = alloc.allocate(alloc.context, need);
    if (memory == NULL) return VS_ERR_SIZE;
    if (!aligned_for_double(memory)) {
        alloc.release(alloc.context, memory);
        return VS_ERR_SIZE;
    }
    build_model(spec, (struct vs_model *)memory);
    ((struct vs_model *)memory)->owned = 1;
    ((struct vs_model *)memory)->alloc = alloc;
    *model = (struct vs_model *)memory;
    return VS_OK;
}

int vs_model_destroy(vs_model *model)
{
    vs_allocator alloc;
    int status = check_model(model);
    if (status != VS_OK) return status;
    if (!model->owned) return VS_ERR_ARGUMENT;   /* caller memory: the caller frees it */
    alloc = model->alloc;
    model->magic = 0u;
    alloc.release(alloc.context, model);
    return VS_OK;
}

int vs_model_dims(const vs_model *model, vs_dims *dims)
{
    int status = check_model(model);
    if (status != VS_OK) return status;
    if (dims == NULL) return VS_ERR_NULL;
    dims->n_modes = model->N;
    dims->n_points = model->P;
    dims->n_terms = model->J;
    dims->state_size = model->size;
    dims->history_size = model->history_size;
    dims->work_bytes = model->work_doubles * sizeof(double);
    return VS_OK;
}

static int check_state(const vs_model *m, const vs_state *state)
{
    if (state == NULL || state->y == NULL || state->e_ref == NULL) return VS_ERR_NULL;
    if (m->history_size && state->history == NULL) return VS_ERR_NULL;
    if (state->y_size < m->size || state->e_ref_size < (size_t)m->P
        || (!m->frame.on && state->history_size < m->history_size))
        return VS_ERR_SIZE;
    if (m->frame.on) {                 /* the frame memory's record: its own capacity */
        int status = vs_frame_check_memory(&m->frame, state->history, state->history_size);
        if (status != VS_OK) return status;
    }
    if (!is_finite(state->tau) || !is_finite(state->layer_step) || state->layer_step < 0.0
        || !is_finite(state->step_hint))
        return VS_ERR_ARGUMENT;
    return VS_OK;
}

static int check_inputs(const vs_inputs *in)
{
    if (in == NULL) return VS_ERR_NULL;
    switch (in->kind) {
    case VS_INPUT_CONSTANT:
        return is_finite(in->c) && is_finite(in->tension) && in->tension > 0.0 ? VS_OK : VS_ERR_ARGUMENT;
    case VS_INPUT_HELD:
        return is_finite(in->c) && is_finite(in->dc) && is_finite(in->tau_k) && is_finite(in->tension)
            && in->tension > 0.0 ? VS_OK : VS_ERR_ARGUMENT;
    case VS_INPUT_HARMONIC:
        return is_finite(in->b0) && is_finite(in->b1) && is_finite(in->omega0) && in->omega0 >= 0.0
            && is_finite(in->nu) && fabs(in->nu) < 1.0 && is_finite(in->omega_f) && in->omega_f >= 0.0
            ? VS_OK : VS_ERR_ARGUMENT;
    default:
        return VS_ERR_ARGUMENT;
    }
}

static int check_work(const vs_model *m, const void *work, size_t work_bytes)
{
    if (work == NULL) return VS_ERR_NULL;
    if (work_bytes < m->work_doubles * sizeof(double) || !aligned_for_double(work)) return VS_ERR_SIZE;
    return VS_OK;
}

static void clear_report(vs_report *report)
{
    report->n_steps = 0;
    report->n_done = 0;
    report->tau_fail = NAN;
}

/* The checks of every call on a state: model, state arrays, inputs, workspace; clears the report. */
static int check_call(const vs_model *m, const vs_state *state, const vs_inputs *in, const void *work,
                      size_t work_bytes, vs_report *report)
{
    int status = check_model(m);
    if (status != VS_OK) return status;
    if (report != NULL) clear_report(report);
    if ((status = check_state(m, state)) != VS_OK) return status;
    if ((status = check_inputs(in)) != VS_OK) return status;
    return check_work(m, work, work_bytes);
}

int vs_state_init(const vs_model *model, const double *f0, const double *df0, double tau0, vs_state *state)
{
    int status = check_model(model), n;
    size_t k;
    if (status != VS_OK) return status;
    if (state == NULL || state->y == NULL || state->e_ref == NULL) return VS_ERR_NULL;
    if (model->history_size && state->history == NULL) return VS_ERR_NULL;
    if (state->y_size < model->size || state->e_ref_size < (size_t)model->P
        || state->history_size < model->history_size)
        return VS_ERR_SIZE;
    if (!is_finite(tau0)) return VS_ERR_ARGUMENT;
    for (n = 0; n < model->N; ++n)
        if ((f0 && !is_finite(f0[n])) || (df0 && !is_finite(df0[n]))) return VS_ERR_ARGUMENT;
    for (k = 0; k < model->size; ++k) state->y[k] = 0.0;
    for (n = 0; n < model->N; ++n) {
        state->y[n] = f0 ? f0[n] : 0.0;
        state->y[model->N + n] = df0 ? df0[n] : 0.0;
    }
    for (k = 0; k < model->history_size; ++k) state->history[k] = 0.0;
    /* strain at tau0 (strain_of without V_x scratch: there is no workspace here) */
    if (model->strain == VS_STRAIN_LOCAL) {
        const double *CT = MARR(model, off_C);
        size_t p, P = (size_t)model->P, c;
        for (p = 0; p < P; ++p) {
            double v = 0.0;
            for (c = 0; c < (size_t)model->N; ++c) v += CT[c * P + p] * state->y[c];
            state->e_ref[p] = 0.5 * v * v;
        }
    } else {
        strain_of(model, state->y, state->e_ref, NULL);
    }
    if (model->frame.on) {
        vs_frame_view v = frame_view(model);
        vs_frame_init(&v, state->e_ref, tau0, state->history, state->y + 2 * model->N);
    }
    state->tau = tau0;
    state->step_hint = model->max_step;
    state->layer_step = 0.0;
    if (model->law != VS_LAW_ELASTIC && model->lam_max * model->max_step > LAYER_THRESHOLD)
        state->layer_step = LAYER_FIRST_STEP / model->lam_max;
    return VS_OK;
}

int vs_advance(const vs_model *model, vs_state *state, const vs_inputs *inputs, double tau_target,
               void *work, size_t work_bytes, vs_report *report)
{
    int status;
    if (report == NULL) return VS_ERR_NULL;
    if ((status = check_call(model, state, inputs, work, work_bytes, report)) != VS_OK) return status;
    if (!is_finite(tau_target)) return VS_ERR_ARGUMENT;
    return advance_impl(model, state, inputs, tau_target, (double *)work, report, NULL);
}

static void record_output(const vs_model *m, const vs_state *state, const vs_inputs *in, const vs_record *rec,
                          size_t k, double *work)
{
    size_t N = (size_t)m->N;
    int j;
    if (rec->f) memcpy(rec->f + k * N, state->y, N * sizeof(double));
    if (rec->df) memcpy(rec->df + k * N, state->y + N, N * sizeof(double));
    for (j = 0; j < VS_DIAG_COUNT; ++j)
        if (rec->diag[j]) rec->diag[j][k] = DIAGNOSTICS[j](m, state, in, work);
}

int vs_run(const vs_model *model, vs_state *state, const vs_inputs *inputs, const double *tau_out, size_t n_out,
           const vs_record *record, void *work, size_t work_bytes, vs_report *report)
{
    size_t k;
    int status;
    if (report == NULL) return VS_ERR_NULL;
    if ((status = check_call(model, state, inputs, work, work_bytes, report)) != VS_OK) return status;
    if (record == NULL || (tau_out == NULL && n_out > 0)) return VS_ERR_NULL;
    for (k = 0; k < n_out; ++k) {
        if (!is_finite(tau_out[k])) return VS_ERR_ARGUMENT;
        if (tau_out[k] < (k == 0 ? state->tau : tau_out[k - 1])) return VS_ERR_TIME;
    }
    for (k = 0; k < n_out; ++k) {
        status = advance_impl(model, state, inputs, tau_out[k], (double *)work, report, NULL);
        if (status != VS_OK) return status;
        record_output(model, state, inputs, record, k, (double *)work);
        report->n_done = k + 1;
    }
    return VS_OK;
}

int vs_diagnose(const vs_model *model, const vs_state *state, const vs_inputs *inputs, unsigned which,
                void *work, size_t work_bytes, double *out)
{
    int status, j;
    if ((status = check_call(model, state, inputs, work, work_bytes, NULL)) != VS_OK) return status;
    if (out == NULL) return VS_ERR_NULL;
    if (which >= (1u << VS_DIAG_COUNT)) return VS_ERR_ARGUMENT;
    for (j = 0; j < VS_DIAG_COUNT; ++j)
        if (which & (1u << j)) out[j] = DIAGNOSTICS[j](model, state, inputs, (double *)work);
    return VS_OK;
}

/* ============================================================================================
 * Truncation monitor hooks (vs_truncation.h): the end stresses of the boundary law, and the
 * monitored advance and run. Rule (= integrate.Stepper): after a step that ends at least
 * VS_TRUNC_UPDATE_INTERVAL after the last update and is not the last step of the call, and at the
 * end of every call that advanced (unless the last update is at that very time).
 * ============================================================================================ */
struct monitor_hook {
    double *work;
    const vs_trunc_basis *basis;
    vs_trunc_memory *memory;
    vs_trunc_estimate *estimate;
    int updated;               /* an update happened in this call */
};

/* s = k1^2 e - sum_i k1^2 g_i q_i at strain point p, q the committed memory or internal variable */
static double point_stress(const vs_model *m, const vs_state *state, double e, size_t p)
{
    const double *cg = MARR(m, off_cg), *q = NULL;
    double sum;
    size_t i, P = (size_t)m->P;
    if (m->law == VS_LAW_PRONY_INTEGRAL) q = state->history + p;
    else if (m->law == VS_LAW_PRONY_DIFFERENTIAL) q = state->y + 2 * (size_t)m->N + p;
    if (q == NULL) return m->k1sq * e;
    sum = cg[0] * q[0];
    for (i = 1; i < (size_t)m->J; ++i) sum += cg[i] * q[i * P];
    return m->k1sq * e - sum;
}

static void end_stress_of(const vs_model *m, const vs_state *state, double *work, double *out)
{
    if (m->frame.on) {                 /* material frame: the stress from the moments at the boundary */
        vs_frame_view v = frame_view(m);
        double *e = work + m->w_e;
        strain_of(m, state->y, e, work + m->w_vx);
        vs_frame_end_stress(&v, state->history, e, state->y + 2 * m->N, work + m->w_s, work + m->w_frame, out);
        if (m->strain == VS_STRAIN_LOCAL) {
            out[0] *= 3.0;
            out[1] *= 3.0;
        }
    } else if (m->strain == VS_STRAIN_LOCAL) {
        const double *CT = MARR(m, off_C);
        size_t n, P = (size_t)m->P;
        double v0 = 0.0, v1 = 0.0;
        for (n = 0; n < (size_t)m->N; ++n) {
            v0 += CT[n * P] * state->y[n];
            v1 += CT[n * P + P - 1] * state->y[n];
        }
        out[0] = 3.0 * point_stress(m, state, 0.5 * v0 * v0, 0);
        out[1] = 3.0 * point_stress(m, state, 0.5 * v1 * v1, P - 1);
    } else {
        double e;
        strain_of(m, state->y, &e, NULL);
        out[0] = out[1] = point_stress(m, state, e, 0);
    }
}

int vs_end_stress(const vs_model *model, const vs_state *state, void *work, size_t work_bytes, double *out)
{
    int status = check_model(model);
    if (status != VS_OK) return status;
    if ((status = check_state(model, state)) != VS_OK) return status;
    if ((status = check_work(model, work, work_bytes)) != VS_OK) return status;
    if (out == NULL) return VS_ERR_NULL;
    end_stress_of(model, state, (double *)work, out);
    return VS_OK;
}

static int monitor_observe(const vs_model *m, const vs_state *state, const vs_inputs *in, monitor_hook *hook)
{
    double c, dc, T, sigma[2];
    excitation_at(in, state->tau, &c, &dc, &T);
    end_stress_of(m, state, hook->work, sigma);
    hook->updated = 1;
    return vs_trunc_update(hook->basis, hook->memory, state->tau, state->y, state->y + m->N, c, dc, T, sigma[0],
                           sigma[1], hook->estimate);
}

static int monitor_after_step(const vs_model *m, const vs_state *state, const vs_inputs *in, monitor_hook *hook,
                              double tau_target, double d)
{
    if (state->tau - hook->memory->tau >= VS_TRUNC_UPDATE_INTERVAL && tau_target - state->tau > 0.5 * d)
        return monitor_observe(m, state, in, hook);
    return VS_OK;
}

static int monitored_advance(const vs_model *m, vs_state *state, const vs_inputs *in, double tau_target,
                             vs_report *report, monitor_hook *hook)
{
    double span = tau_target - state->tau;
    int status = advance_impl(m, state, in, tau_target, hook->work, report, hook);
    if (status != VS_OK || !(span > 0.0)) return status;
    if (hook->memory->started == 0.0 || hook->memory->tau != state->tau) return monitor_observe(m, state, in, hook);
    return VS_OK;
}

/* The checks of a monitored call and its hook (the estimate of each update written to estimate). */
static int monitor_begin(const vs_model *model, const vs_state *state, const vs_inputs *inputs,
                         const vs_trunc_basis *basis, vs_trunc_memory *memory, void *work, size_t work_bytes,
                         vs_report *report, vs_trunc_estimate *estimate, monitor_hook *hook)
{
    int status;
    if (report == NULL) return VS_ERR_NULL;
    if ((status = check_call(model, state, inputs, work, work_bytes, report)) != VS_OK) return status;
    if (basis == NULL || memory == NULL) return VS_ERR_NULL;
    if (basis->n_modes != model->N) return VS_ERR_ARGUMENT;
    hook->work = (double *)work;
    hook->basis = basis;
    hook->memory = memory;
    hook->estimate = estimate;
    hook->updated = 0;
    return VS_OK;
}

int vs_advance_monitored(const vs_model *model, vs_state *state, const vs_inputs *inputs,
                         const vs_trunc_basis *basis, vs_trunc_memory *memory, double tau_target,
                         void *work, size_t work_bytes, vs_report *report, vs_trunc_estimate *estimate)
{
    vs_trunc_estimate local;
    monitor_hook hook;
    int status = monitor_begin(model, state, inputs, basis, memory, work, work_bytes, report,
                               estimate != NULL ? estimate : &local, &hook);
    if (status != VS_OK) return status;
    if (!is_finite(tau_target)) return VS_ERR_ARGUMENT;
    return monitored_advance(model, state, inputs, tau_target, report, &hook);
}

int vs_run_monitored(const vs_model *model, vs_state *state, const vs_inputs *inputs,
                     const vs_trunc_basis *basis, vs_trunc_memory *memory, const double *tau_out, size_t n_out,
                     const vs_record *record, vs_trunc_estimate *estimates, void *work, size_t work_bytes,
                     vs_report *report)
{
    vs_trunc_estimate last;
    monitor_hook hook;
    size_t k;
    int status = monitor_begin(model, state, inputs, basis, memory, work, work_bytes, report, &last, &hook);
    if (status != VS_OK) return status;
    if (record == NULL || (tau_out == NULL && n_out > 0)) return VS_ERR_NULL;
    for (k = 0; k < n_out; ++k) {
        if (!is_finite(tau_out[k])) return VS_ERR_ARGUMENT;
        if (tau_out[k] < (k == 0 ? state->tau : tau_out[k - 1])) return VS_ERR_TIME;
    }
    for (k = 0; k < n_out; ++k) {
        status = monitored_advance(model, state, inputs, tau_out[k], report, &hook);
        /* an output at the starting time: an update at the same time (it leaves the memory as it is) */
        if (status == VS_OK && !hook.updated) status = monitor_observe(model, state, inputs, &hook);
        if (status != VS_OK) return status;
        record_output(model, state, inputs, record, k, (double *)work);
        if (estimates != NULL) estimates[k] = last;
        report->n_done = k + 1;
    }
    return VS_OK;
}
