/*
 * vs_frame.h - internal interface of the material-frame law (vs_frame.c) to the step kernel
 * (vs_kernel.c). Not part of the public API (vs_kernel.h); pure C99.
 *
 * In the material frame the internal variables of each exponential term travel with the
 * material (viscostring/core/material_frame.py is the readable specification, docs/material_frame.md
 * the derivation): the Galerkin force needs only the cosine moments Mz_k of each term's field,
 * k <= K (K = 2N for the local strain, 0 for the span-averaged one), and they obey an exact
 * system with an inflow flux and the outflow trace z(1), read from a record of past inflow data.
 *
 * The frame memory (vs_state.history) is one double array:
 *   [0] record capacity R, [1] index of the oldest entry, [2] entries in use
 *   integral laws: Re Z, Im Z, Re W, Im W (J x K1 each), Z2 (J), z1 (J)
 *   the record, a ring buffer by columns: t (R), s (R), c (R), Y (J x R), dY (J x R)
 * Differential laws keep per term the block [Mz, Sz, A, B (K1 each), Z2] in y instead of the
 * fields. The functions below never read or write outside the sizes they are given; those that
 * change the memory check first and change nothing unless they return VS_OK.
 */
#ifndef VS_FRAME_H
#define VS_FRAME_H

/* Functions shared by vs_frame.c and vs_kernel.c only: hidden from the library's (or the native
 * FMU's) exported symbols, which are the public API alone. */
#if defined(__GNUC__) && __GNUC__ >= 4 && !defined(_WIN32) && !defined(__CYGWIN__)
#define VS_INTERNAL __attribute__((visibility("hidden")))
#else
#define VS_INTERNAL
#endif

#include <stddef.h>

/* material_frame.MemoryLayout.HEADER, AGE_CUTOFF, RECORD_MARGIN, UNSET_SPEED */
#define VS_FRAME_HEADER 3
#define VS_FRAME_AGE_CUTOFF 40.0
#define VS_FRAME_RECORD_MARGIN 70
#define VS_FRAME_UNSET_SPEED (-1.0)

/* Sizes and settings of one model's material frame (constant after the model is built); the
   arrays are at byte offsets from the model block (off_*), see vs_frame_view. */
typedef struct vs_frame {
    int on;              /* a frame memory exists (material frame, law with internal variables) */
    int integral;        /* integral law: the moments live in the memory; else in y */
    int rule;            /* VS_RULE_* of the integral law */
    int local;           /* local strain (K = 2N) or span-averaged (K = 0) */
    int J, K1, P;        /* exponential terms, cosine coefficients K + 1, strain points */
    double z_in;         /* inflow strain */
    double lam_min;
    size_t block;        /* 4 K1 + 1: the moment block of one term in y (differential law) */
    size_t fields;       /* doubles of the integral-law fields in the memory */
    size_t entry;        /* doubles of one record entry: 3 + 2 J */
    size_t capacity;     /* record entries of the memory vs_state_init lays out */
    size_t off_F, off_inv, off_H, off_kpi, off_signs, off_nu;
} vs_frame;

/* The model data the frame arithmetic reads, as pointers (built per call by the kernel). */
typedef struct vs_frame_view {
    const vs_frame *fr;
    const double *F;          /* [K1 x P] strain values -> cosine coefficients, stored transposed (P x K1) */
    const double *inv;        /* [P x K1] moments -> L2 projection at the nodes, stored transposed (K1 x P) */
    const double *H;          /* [K1 x K1] sine moments H[k][j], stored transposed */
    const double *kpi, *signs, *nu;   /* [K1] */
    const double *g, *lam, *cg;       /* [J]: fractions, rates, k1^2 g */
    const double *w;          /* [P] trapezoidal weights */
    double k1sq, g_inf;
} vs_frame_view;

/* y = A x for A (rows x cols) given as its transpose (vs_kernel.c, the kernel's summation order). */
VS_INTERNAL void vs_matvec_transposed(const double *AT, const double *x, size_t rows, size_t cols, double *y);

/* -- layout ----------------------------------------------------------------------------------- */
/* Fill the sizes of fr (not the offsets). */
VS_INTERNAL void vs_frame_setup(vs_frame *fr, int integral, int rule, int local, int J, int K1, int P, double z_in,
                                double lam_min, size_t capacity);
/* Doubles of the model data (the spectrum matrices) and of a frame memory with R entries. */
VS_INTERNAL size_t vs_frame_model_doubles(const vs_frame *fr);
VS_INTERNAL size_t vs_frame_memory_doubles(const vs_frame *fr, size_t capacity);
/* Doubles of workspace vs_frame_* functions need (the stage slots and scratch). */
VS_INTERNAL size_t vs_frame_work_doubles(const vs_frame *fr);
/* Compute the spectrum matrices on the M + 1 nodes x_j = j / M into the model block. */
VS_INTERNAL void vs_frame_build(const vs_frame *fr, int M, const double *weights, double *F, double *inv, double *H,
                                double *kpi, double *signs, double *nu);
/* Record entries a run needs at most: speed >= c_min (0: any), every vs_advance call (vs_run
   output interval) at least min_interval long, the fixed step bound max_step. */
VS_INTERNAL size_t vs_frame_entries(double lam_min, double c_min, double min_interval, double max_step);

/* -- state -------------------------------------------------------------------------------------- */
/* VS_OK, VS_ERR_ARGUMENT (header not a record: capacity, head, count) or VS_ERR_SIZE (the array
   is shorter than its capacity needs). */
VS_INTERNAL int vs_frame_check_memory(const vs_frame *fr, const double *mem, size_t size);
/* The initial memory (capacity fr->capacity) at tau0 for the initial strain e0 (P) and, for the
   differential law, the moment blocks in y (z_block: J x block). */
VS_INTERNAL void vs_frame_init(const vs_frame_view *v, const double *e0, double tau0, double *mem, double *z_block);

/* -- a step -------------------------------------------------------------------------------------- */
/* Doubles of one stage slot: c, y1 (J), Zf, Wf, w1 (2 x J x K1 each, re then im). */
VS_INTERNAL size_t vs_frame_slot_doubles(const vs_frame *fr);
/* The stage at offset theta into the step from t0 (speed c0, c0' at t0; c1, c1' at t0 + theta)
   into slot; ehat_ref: the strain coefficients at the step start (integral laws). VS_OK, or
   VS_ERR_SPEED (c1 < 0, or the material crosses the span within the step) with *tau_fail. */
VS_INTERNAL int vs_frame_stage(const vs_frame_view *v, const double *mem, const double *ehat_ref, double t0, double theta,
                               double c0, double dc0, double c1, double dc1, double *slot, double *work, double *tau_fail);
/* Strain coefficients (K1) of the strain e (P). */
VS_INTERNAL void vs_frame_coefficients(const vs_frame_view *v, const double *e, double *ehat);
/* The stress s (P) at the stage strain e (P) and, for the differential law, the rates zdot of the
   moment blocks z (J x block). */
VS_INTERNAL void vs_frame_stress(const vs_frame_view *v, const double *slot, const double *e, const double *z, double *s,
                                 double *zdot, double *work);
/* The memory after the step [t0, t0 + d] whose stages vs_frame_stage prepared in work (slot 2 is
   the recursion to the step end): VS_OK, VS_ERR_SPEED (with *tau_fail) or VS_ERR_CAPACITY (the
   record is full); nothing changes unless VS_OK. e_new: the new strain (P); z_new: the new moment
   blocks (differential law). */
VS_INTERNAL int vs_frame_commit(const vs_frame_view *v, double *mem, const double *e_new, const double *z_new, double t0,
                                double d, double c0, double dc0, double c1, double dc1, double *work, double *tau_fail);

/* -- diagnostics at a step boundary ------------------------------------------------------------ */
/* int Phi dx (the stored energy of the law) and int s dx for strain e (P), blocks z. */
VS_INTERNAL double vs_frame_stored_energy(const vs_frame_view *v, const double *mem, const double *e, const double *z,
                                          double *work);
/* (s(0), s(1)) at the boundary for strain e (P), blocks z: the local strain's stress at the ends
   (s: P doubles of scratch), the span mean twice for the averaged strain. */
VS_INTERNAL void vs_frame_end_stress(const vs_frame_view *v, const double *mem, const double *e, const double *z,
                                     double *s, double *work, double *out);
VS_INTERNAL double vs_frame_mean_stress(const vs_frame_view *v, const double *mem, const double *e, const double *z,
                                        double *work);

#endif /* VS_FRAME_H */
