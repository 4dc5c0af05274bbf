/*
 * kernel_driver.c - checks of the compiled kernel from C alone (no Python), built by
 * tests/c/CMakeLists.txt with -Wall -Wextra -pedantic -Werror and run under ASan/UBSan by
 * tests/test_kernel_c.py.
 *
 * 1. every entry point refuses bad arguments (NULL, short or misaligned buffers, NaN or
 *    out-of-range settings, wrong ABI version) with the documented status;
 * 2. every code path runs (laws x strains x methods x dissipation tally x inputs x N) through
 *    vs_run, vs_advance and vs_diagnose in caller and allocator memory, and the results are
 *    finite, reproducible and equal between the two ways of stepping;
 * 3. known answers: the linear string follows a cos(pi tau); the kernel's own basis agrees with
 *    a caller-given one; a diverging run stops with VS_NONFINITE_STATE and a finite state;
 *    two interleaved instances equal their solo runs;
 * 4. the material frame: c = 0 gives the spatial frame to rounding; a run that reads and prunes
 *    the inflow record gives the same bits in a ring of the rule's capacity (wrapping around) as
 *    in one that never wraps; a full ring stops with VS_ERR_CAPACITY, a negative speed with
 *    VS_ERR_SPEED, both keeping the state; a corrupt record header is refused.
 * 5. the truncation estimate (vs_truncation.h): bad arguments; the boundary tail, the degenerate
 *    states and the mode count against closed forms; the crossing rule's hysteresis; the monitored
 *    advance and run leave the state bit for bit as the plain ones and keep the memory current;
 *    two interleaved memories equal their solo runs.
 * Prints one line per failed check and "kernel driver: N checks, 0 failed"; exit 1 on failure.
 */
#include "vs_kernel.h"
#include "vs_truncation.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int n_checks = 0, n_failed = 0;

#define CHECK(cond, ...) do { ++n_checks; if (!(cond)) { ++n_failed; \
    printf("FAILED %s:%d: ", __FILE__, __LINE__); printf(__VA_ARGS__); printf("\n"); } } while (0)
#define EXPECT_STATUS(call, expected) do { int got_ = (call); CHECK(got_ == (expected), \
    "%s returned %d (%s), expected %d", #call, got_, vs_status_message(got_), (expected)); } while (0)

/* -- a model instance with its state arrays and workspace ------------------------------------ */
typedef struct {
    vs_model *model;
    void *memory;          /* caller memory of vs_model_init, or NULL (vs_model_create) */
    vs_dims dims;
    vs_state state;
    double *work;
    double g[2], lam[2];
} instance;

static vs_model_spec make_spec(int n_modes, int strain, int law, int rule, int method, int track,
                               int n_terms, const double *g, const double *lam, double max_step)
{
    /* frame, inflow_strain, record_capacity: zero (the spatial frame) */
    vs_model_spec s;
    memset(&s, 0, sizeof s);
    s.abi_version = VS_KERNEL_ABI_VERSION;
    s.n_modes = n_modes;
    s.strain = strain;
    s.law = law;
    s.rule = rule;
    s.method = method;
    s.track_dissipation = track;
    s.n_terms = law == VS_LAW_ELASTIC ? 0 : n_terms;
    s.k1 = 20.0;
    s.g = g;
    s.lam = lam;
    s.max_step = max_step;
    return s;
}

static int open_instance(instance *in, const vs_model_spec *spec, int caller_memory)
{
    size_t bytes = 0;
    int status;
    memset(in, 0, sizeof *in);
    if (caller_memory) {
        status = vs_model_size(spec, &bytes);
        if (status != VS_OK) return status;
        in->memory = malloc(bytes);
        status = vs_model_init(spec, in->memory, bytes, &in->model);
    } else {
        status = vs_model_create(spec, NULL, &in->model);
    }
    if (status != VS_OK) return status;
    vs_model_dims(in->model, &in->dims);
    in->state.y = calloc(in->dims.state_size, sizeof(double));
    in->state.e_ref = calloc((size_t)in->dims.n_points, sizeof(double));
    in->state.history = in->dims.history_size ? calloc(in->dims.history_size, sizeof(double)) : NULL;
    in->state.y_size = in->dims.state_size;
    in->state.e_ref_size = (size_t)in->dims.n_points;
    in->state.history_size = in->dims.history_size;
    in->work = calloc(in->dims.work_bytes / sizeof(double) + 1, sizeof(double));
    return VS_OK;
}

static void close_instance(instance *in)
{
    if (in->memory) free(in->memory);
    else if (in->model) vs_model_destroy(in->model);
    free(in->state.y);
    free(in->state.e_ref);
    free(in->state.history);
    free(in->work);
}

static int all_finite(const double *x, size_t n)
{
    size_t i;
    for (i = 0; i < n; ++i)
        if (!isfinite(x[i])) return 0;
    return 1;
}

/* -- 1. bad arguments --------------------------------------------------------------------------- */
static void check_bad_arguments(void)
{
    double g[1] = {0.5}, lam[1] = {1000.0}, bad_g[2] = {0.6, 0.6}, bad_lam[1] = {-1.0};
    double f0[4] = {0.01, 0.0, 0.0, 0.0}, out[VS_DIAG_COUNT], tau_out[2] = {0.2, 0.1}, nan = NAN;
    vs_model_spec spec = make_spec(4, VS_STRAIN_LOCAL, VS_LAW_PRONY_INTEGRAL, VS_RULE_LINEAR, VS_METHOD_RK4, 0,
                                   1, g, lam, 0.005);
    vs_model_spec s;
    vs_model *model = NULL;
    vs_inputs inputs;
    vs_report report;
    vs_record record;
    instance in;
    size_t bytes;
    char *block;

    EXPECT_STATUS(vs_model_size(NULL, &bytes), VS_ERR_NULL);
    EXPECT_STATUS(vs_model_size(&spec, NULL), VS_ERR_NULL);
    s = spec; s.abi_version = 99; EXPECT_STATUS(vs_model_size(&s, &bytes), VS_ERR_VERSION);
    s = spec; s.n_modes = 0; EXPECT_STATUS(vs_model_size(&s, &bytes), VS_ERR_ARGUMENT);
    s = spec; s.n_modes = VS_MAX_MODES + 1; EXPECT_STATUS(vs_model_size(&s, &bytes), VS_ERR_ARGUMENT);
    s = spec; s.quadrature_intervals = 8; EXPECT_STATUS(vs_model_size(&s, &bytes), VS_ERR_ARGUMENT);
    s = spec; s.strain = 2; EXPECT_STATUS(vs_model_size(&s, &bytes), VS_ERR_ARGUMENT);
    s = spec; s.law = VS_LAW_COUNT; EXPECT_STATUS(vs_model_size(&s, &bytes), VS_ERR_ARGUMENT);
    s = spec; s.rule = -1; EXPECT_STATUS(vs_model_size(&s, &bytes), VS_ERR_ARGUMENT);
    s = spec; s.method = 5; EXPECT_STATUS(vs_model_size(&s, &bytes), VS_ERR_ARGUMENT);
    s = spec; s.track_dissipation = 2; EXPECT_STATUS(vs_model_size(&s, &bytes), VS_ERR_ARGUMENT);
    s = spec; s.k1 = nan; EXPECT_STATUS(vs_model_size(&s, &bytes), VS_ERR_ARGUMENT);
    s = spec; s.k1 = -1.0; EXPECT_STATUS(vs_model_size(&s, &bytes), VS_ERR_ARGUMENT);
    s = spec; s.max_step = nan; EXPECT_STATUS(vs_model_size(&s, &bytes), VS_ERR_ARGUMENT);
    s = spec; s.max_step = 0.0; EXPECT_STATUS(vs_model_size(&s, &bytes), VS_ERR_ARGUMENT);
    s = spec; s.max_step = INFINITY; EXPECT_STATUS(vs_model_size(&s, &bytes), VS_ERR_ARGUMENT);
    s = spec; s.n_terms = 0; EXPECT_STATUS(vs_model_size(&s, &bytes), VS_ERR_ARGUMENT);
    s = spec; s.n_terms = VS_MAX_TERMS + 1; EXPECT_STATUS(vs_model_size(&s, &bytes), VS_ERR_ARGUMENT);
    s = spec; s.g = NULL; EXPECT_STATUS(vs_model_size(&s, &bytes), VS_ERR_NULL);
    s = spec; s.g = bad_lam; EXPECT_STATUS(vs_model_size(&s, &bytes), VS_ERR_ARGUMENT);          /* g < 0 */
    s = spec; s.lam = bad_lam; EXPECT_STATUS(vs_model_size(&s, &bytes), VS_ERR_ARGUMENT);
    s = spec; s.n_terms = 2; s.g = bad_g; s.lam = (double[2]){1.0, 2.0};                         /* sum g > 1 */
    EXPECT_STATUS(vs_model_size(&s, &bytes), VS_ERR_ARGUMENT);
    s = spec; s.g = (double[1]){nan}; EXPECT_STATUS(vs_model_size(&s, &bytes), VS_ERR_ARGUMENT);
    s = spec; s.law = VS_LAW_ELASTIC; EXPECT_STATUS(vs_model_size(&s, &bytes), VS_ERR_ARGUMENT);  /* n_terms 1 */
    s = spec; s.method = VS_METHOD_ETDRK4; EXPECT_STATUS(vs_model_size(&s, &bytes), VS_ERR_UNSUPPORTED);
    s = spec; s.slope_matrix = g; EXPECT_STATUS(vs_model_size(&s, &bytes), VS_ERR_NULL);       /* partial basis */
    s = spec; s.frame = 2; EXPECT_STATUS(vs_model_size(&s, &bytes), VS_ERR_ARGUMENT);
    s = spec; s.frame = VS_FRAME_MATERIAL; s.inflow_strain = nan; EXPECT_STATUS(vs_model_size(&s, &bytes), VS_ERR_ARGUMENT);
    s = spec; s.frame = VS_FRAME_MATERIAL; s.record_capacity = 1; EXPECT_STATUS(vs_model_size(&s, &bytes), VS_ERR_ARGUMENT);
    s = spec; s.frame = VS_FRAME_MATERIAL; s.track_dissipation = 1;
    EXPECT_STATUS(vs_model_size(&s, &bytes), VS_ERR_UNSUPPORTED);
    s = spec; s.frame = VS_FRAME_MATERIAL; s.law = VS_LAW_ELASTIC; s.n_terms = 0; s.track_dissipation = 1;
    EXPECT_STATUS(vs_model_size(&s, &bytes), VS_OK);                                  /* no memory */
    s = spec; s.frame = VS_FRAME_MATERIAL;
    EXPECT_STATUS(vs_frame_record_capacity(&s, 0.0, 1e-3, NULL), VS_ERR_NULL);
    EXPECT_STATUS(vs_frame_record_capacity(&s, -0.1, 1e-3, &bytes), VS_ERR_ARGUMENT);
    EXPECT_STATUS(vs_frame_record_capacity(&s, 0.0, 0.0, &bytes), VS_ERR_ARGUMENT);
    EXPECT_STATUS(vs_frame_record_capacity(&s, nan, 1e-3, &bytes), VS_ERR_ARGUMENT);
    EXPECT_STATUS(vs_frame_record_capacity(&s, 0.5, 1e-3, &bytes), VS_OK);
    /* lam = 1000: the age window 40 / lam = 0.04 beats the transit 2; steps >= min(1e-3, max_step / 2) */
    CHECK(bytes == 40 + 70, "record capacity %lu, expected 110", (unsigned long)bytes);
    EXPECT_STATUS(vs_frame_record_capacity(&spec, 0.5, 1e-3, &bytes), VS_OK);
    CHECK(bytes == 0, "spatial frame: no record, got %lu", (unsigned long)bytes);

    EXPECT_STATUS(vs_model_size(&spec, &bytes), VS_OK);
    block = malloc(bytes + 8);
    EXPECT_STATUS(vs_model_init(&spec, NULL, bytes, &model), VS_ERR_NULL);
    EXPECT_STATUS(vs_model_init(&spec, block, bytes, NULL), VS_ERR_NULL);
    EXPECT_STATUS(vs_model_init(&spec, block, bytes - 1, &model), VS_ERR_SIZE);
    EXPECT_STATUS(vs_model_init(&spec, block + 1, bytes, &model), VS_ERR_SIZE);     /* misaligned */
    CHECK(model == NULL, "a failed init must leave the model NULL");
    EXPECT_STATUS(vs_model_init(&spec, block, bytes, &model), VS_OK);
    EXPECT_STATUS(vs_model_destroy(model), VS_ERR_ARGUMENT);                        /* caller memory */
    EXPECT_STATUS(vs_model_destroy(NULL), VS_ERR_NULL);
    EXPECT_STATUS(vs_model_dims(model, NULL), VS_ERR_NULL);
    memset(block, 0, bytes);                                                        /* not a model */
    EXPECT_STATUS(vs_model_dims(model, &in.dims), VS_ERR_ARGUMENT);
    free(block);
    EXPECT_STATUS(vs_model_create(&spec, NULL, NULL), VS_ERR_NULL);
    {
        vs_allocator broken = {NULL, NULL, NULL};
        EXPECT_STATUS(vs_model_create(&spec, &broken, &model), VS_ERR_NULL);
    }

    CHECK(open_instance(&in, &spec, 0) == VS_OK, "open");
    EXPECT_STATUS(vs_state_init(in.model, f0, NULL, 0.0, NULL), VS_ERR_NULL);
    EXPECT_STATUS(vs_state_init(in.model, f0, NULL, nan, &in.state), VS_ERR_ARGUMENT);
    EXPECT_STATUS(vs_state_init(in.model, (double[4]){nan, 0, 0, 0}, NULL, 0.0, &in.state), VS_ERR_ARGUMENT);
    in.state.y_size -= 1;
    EXPECT_STATUS(vs_state_init(in.model, f0, NULL, 0.0, &in.state), VS_ERR_SIZE);
    in.state.y_size += 1;
    EXPECT_STATUS(vs_state_init(in.model, f0, NULL, 0.0, &in.state), VS_OK);

    memset(&inputs, 0, sizeof inputs);
    inputs.kind = VS_INPUT_CONSTANT;
    inputs.c = 0.2;
    inputs.tension = 1.0;
    EXPECT_STATUS(vs_advance(in.model, &in.state, &inputs, 0.1, in.work, in.dims.work_bytes, NULL), VS_ERR_NULL);
    EXPECT_STATUS(vs_advance(NULL, &in.state, &inputs, 0.1, in.work, in.dims.work_bytes, &report), VS_ERR_NULL);
    EXPECT_STATUS(vs_advance(in.model, NULL, &inputs, 0.1, in.work, in.dims.work_bytes, &report), VS_ERR_NULL);
    EXPECT_STATUS(vs_advance(in.model, &in.state, NULL, 0.1, in.work, in.dims.work_bytes, &report), VS_ERR_NULL);
    EXPECT_STATUS(vs_advance(in.model, &in.state, &inputs, 0.1, NULL, in.dims.work_bytes, &report), VS_ERR_NULL);
    EXPECT_STATUS(vs_advance(in.model, &in.state, &inputs, 0.1, in.work, in.dims.work_bytes - 8, &report), VS_ERR_SIZE);
    EXPECT_STATUS(vs_advance(in.model, &in.state, &inputs, 0.1, (char *)in.work + 4, in.dims.work_bytes - 8, &report),
                  VS_ERR_SIZE);
    EXPECT_STATUS(vs_advance(in.model, &in.state, &inputs, nan, in.work, in.dims.work_bytes, &report), VS_ERR_ARGUMENT);
    EXPECT_STATUS(vs_advance(in.model, &in.state, &inputs, -1.0, in.work, in.dims.work_bytes, &report), VS_ERR_TIME);
    inputs.tension = 0.0;
    EXPECT_STATUS(vs_advance(in.model, &in.state, &inputs, 0.1, in.work, in.dims.work_bytes, &report), VS_ERR_ARGUMENT);
    inputs.tension = 1.0; inputs.c = nan;
    EXPECT_STATUS(vs_advance(in.model, &in.state, &inputs, 0.1, in.work, in.dims.work_bytes, &report), VS_ERR_ARGUMENT);
    inputs.c = 0.2; inputs.kind = 9;
    EXPECT_STATUS(vs_advance(in.model, &in.state, &inputs, 0.1, in.work, in.dims.work_bytes, &report), VS_ERR_ARGUMENT);
    inputs.kind = VS_INPUT_HARMONIC; inputs.nu = 1.0;
    EXPECT_STATUS(vs_advance(in.model, &in.state, &inputs, 0.1, in.work, in.dims.work_bytes, &report), VS_ERR_ARGUMENT);
    inputs.nu = 0.1; inputs.omega0 = -1.0;
    EXPECT_STATUS(vs_advance(in.model, &in.state, &inputs, 0.1, in.work, in.dims.work_bytes, &report), VS_ERR_ARGUMENT);
    inputs.kind = VS_INPUT_HELD; inputs.tau_k = nan;
    EXPECT_STATUS(vs_advance(in.model, &in.state, &inputs, 0.1, in.work, in.dims.work_bytes, &report), VS_ERR_ARGUMENT);
    inputs.kind = VS_INPUT_CONSTANT;
    in.state.layer_step = nan;
    EXPECT_STATUS(vs_advance(in.model, &in.state, &inputs, 0.1, in.work, in.dims.work_bytes, &report), VS_ERR_ARGUMENT);
    in.state.layer_step = 0.0;
    in.state.history_size = 0;
    EXPECT_STATUS(vs_advance(in.model, &in.state, &inputs, 0.1, in.work, in.dims.work_bytes, &report), VS_ERR_SIZE);
    in.state.history_size = in.dims.history_size;
    CHECK(in.state.tau == 0.0, "a refused call must not step (tau %g)", in.state.tau);
    /* more fixed steps than a double counts exactly */
    EXPECT_STATUS(vs_advance(in.model, &in.state, &inputs, 1e300, in.work, in.dims.work_bytes, &report), VS_ERR_ARGUMENT);

    memset(&record, 0, sizeof record);
    EXPECT_STATUS(vs_run(in.model, &in.state, &inputs, tau_out, 2, &record, in.work, in.dims.work_bytes, &report),
                  VS_ERR_TIME);                                                       /* decreasing */
    EXPECT_STATUS(vs_run(in.model, &in.state, &inputs, NULL, 2, &record, in.work, in.dims.work_bytes, &report),
                  VS_ERR_NULL);
    EXPECT_STATUS(vs_run(in.model, &in.state, &inputs, tau_out, 1, NULL, in.work, in.dims.work_bytes, &report),
                  VS_ERR_NULL);
    tau_out[0] = nan;
    EXPECT_STATUS(vs_run(in.model, &in.state, &inputs, tau_out, 1, &record, in.work, in.dims.work_bytes, &report),
                  VS_ERR_ARGUMENT);
    EXPECT_STATUS(vs_run(in.model, &in.state, &inputs, tau_out, 0, &record, in.work, in.dims.work_bytes, &report),
                  VS_OK);
    EXPECT_STATUS(vs_diagnose(in.model, &in.state, &inputs, 1u << VS_DIAG_COUNT, in.work, in.dims.work_bytes, out),
                  VS_ERR_ARGUMENT);
    EXPECT_STATUS(vs_diagnose(in.model, &in.state, &inputs, 1u, in.work, in.dims.work_bytes, NULL), VS_ERR_NULL);
    close_instance(&in);

    CHECK(vs_struct_size(-1) == 0 && vs_struct_size(VS_STRUCT_MODEL_SPEC) == sizeof(vs_model_spec),
          "vs_struct_size");
    CHECK(vs_abi_version() == VS_KERNEL_ABI_VERSION, "vs_abi_version");
    {
        int code;
        for (code = -1; code <= VS_NONFINITE_STATE + 1; ++code)
            CHECK(vs_status_message(code) != NULL && vs_status_message(code)[0] != '\0', "message %d", code);
    }
}

/* -- 2. every code path ------------------------------------------------------------------------ */
#define N_OUT 40

static int run_case(int n, int strain, int law, int rule, int method, int track, int input_kind, int caller_memory,
                    int frame)
{
    static const double g[2] = {0.3, 0.2}, lam[2] = {2.0, 400.0};
    double max_step = method == VS_METHOD_ETDRK4 || law == VS_LAW_ELASTIC ? 0.004 : 0.002;
    vs_model_spec spec = make_spec(n, strain, law, rule, method, track, 2, g, lam, max_step);
    double f0[17], df0[17], tau_out[N_OUT], f[N_OUT * 17], df[N_OUT * 17], diag[VS_DIAG_COUNT][N_OUT];
    double out[VS_DIAG_COUNT], y_run[600];
    vs_inputs inputs;
    vs_report report;
    vs_record record;
    instance a;
    int k, j, failed_before = n_failed;
    for (k = 0; k < n; ++k) {
        f0[k] = k == 0 ? 0.01 : 0.002 / (k + 1);
        df0[k] = k == 1 ? 0.01 : 0.0;
    }
    for (k = 0; k < N_OUT; ++k) tau_out[k] = 0.01 * (k + 1) + (k == 7 ? 0.01 : 0.0);   /* one repeat */
    tau_out[8] = tau_out[7];
    memset(&inputs, 0, sizeof inputs);
    inputs.kind = input_kind;
    inputs.c = 0.2; inputs.dc = 0.3; inputs.tension = 1.1; inputs.tau_k = 0.0;
    inputs.b0 = 0.2; inputs.b1 = 0.05; inputs.omega0 = 5.0; inputs.nu = 0.1; inputs.omega_f = 7.0;
    spec.frame = frame;
    spec.inflow_strain = frame ? 1e-5 : 0.0;
    spec.record_capacity = 0;                       /* the rule for any speed >= 0 */
    CHECK(open_instance(&a, &spec, caller_memory) == VS_OK, "open n=%d law=%d frame=%d", n, law, frame);
    CHECK(a.dims.state_size <= 600, "state size");
    /* vs_run through all outputs with every record */
    EXPECT_STATUS(vs_state_init(a.model, f0, df0, 0.0, &a.state), VS_OK);
    record.f = f;
    record.df = df;
    for (j = 0; j < VS_DIAG_COUNT; ++j) record.diag[j] = diag[j];
    EXPECT_STATUS(vs_run(a.model, &a.state, &inputs, tau_out, N_OUT, &record, a.work, a.dims.work_bytes, &report), VS_OK);
    CHECK(report.n_done == N_OUT && report.n_steps >= N_OUT, "run report %lu %lld", (unsigned long)report.n_done,
          report.n_steps);
    CHECK(all_finite(f, (size_t)(N_OUT * n)) && all_finite(df, (size_t)(N_OUT * n)), "finite f");
    CHECK(all_finite(diag[VS_DIAG_ENERGY], N_OUT) && all_finite(diag[VS_DIAG_MEAN_STRESS], N_OUT), "finite diag");
    CHECK(track ? all_finite(diag[VS_DIAG_DISSIPATED], N_OUT) : isnan(diag[VS_DIAG_DISSIPATED][0]), "dissipated");
    CHECK(a.state.tau == tau_out[N_OUT - 1], "landed at %.17g", a.state.tau);
    memcpy(y_run, a.state.y, a.dims.state_size * sizeof(double));
    /* the same outputs one vs_advance each: identical bits */
    EXPECT_STATUS(vs_state_init(a.model, f0, df0, 0.0, &a.state), VS_OK);
    for (k = 0; k < N_OUT; ++k) {
        EXPECT_STATUS(vs_advance(a.model, &a.state, &inputs, tau_out[k], a.work, a.dims.work_bytes, &report), VS_OK);
        EXPECT_STATUS(vs_diagnose(a.model, &a.state, &inputs, (1u << VS_DIAG_COUNT) - 1u, a.work, a.dims.work_bytes, out),
                      VS_OK);
        for (j = 0; j < VS_DIAG_COUNT; ++j)
            CHECK(memcmp(&out[j], &diag[j][k], sizeof(double)) == 0, "diag %d at output %d differs", j, k);
        CHECK(memcmp(a.state.y, f + k * n, (size_t)n * sizeof(double)) == 0, "f at output %d differs", k);
    }
    CHECK(memcmp(a.state.y, y_run, a.dims.state_size * sizeof(double)) == 0, "advance != run");
    close_instance(&a);
    return n_failed == failed_before;
}

static void check_every_path(void)
{
    static const int modes[3] = {1, 4, 17};
    int law, strain, rule, method, track, kind, m, frame, cases = 0, ok = 0;
    for (frame = 0; frame < 2; ++frame)
        for (law = 0; law < VS_LAW_COUNT; ++law)
            for (strain = 0; strain < 2; ++strain)
                for (rule = 0; rule < 2; ++rule)
                    for (method = 0; method < 2; ++method)
                        for (track = 0; track < 2; ++track)
                            for (kind = 0; kind < 3; ++kind)
                                for (m = 0; m < 3; ++m) {
                                    if (method == VS_METHOD_ETDRK4 && law != VS_LAW_PRONY_DIFFERENTIAL) continue;
                                    if (rule == VS_RULE_LEE_ROGERS && law != VS_LAW_PRONY_INTEGRAL) continue;
                                    if (frame && track && law != VS_LAW_ELASTIC) continue;   /* unsupported */
                                    ++cases;
                                    ok += run_case(modes[m], strain, law, rule, method, track, kind, (cases % 2) == 0,
                                                   frame);
                                }
    CHECK(ok == cases, "%d of %d path cases failed", cases - ok, cases);
}

/* -- 3. known answers ---------------------------------------------------------------------------- */
static void check_linear_string(void)
{
    /* k1 = 0, c = 0, T = 1, one mode: f'' + pi^2 f = 0, so f = a cos(pi tau); RK4 at d = 1e-3
       over tau = 1: error ~ (pi d)^4 / 120 * pi = 2.5e-14 relative per unit time */
    vs_model_spec spec = make_spec(1, VS_STRAIN_LOCAL, VS_LAW_ELASTIC, 0, VS_METHOD_RK4, 0, 0, NULL, NULL, 1e-3);
    vs_inputs inputs;
    vs_report report;
    instance a;
    double a0 = 1e-3;
    spec.k1 = 0.0;
    memset(&inputs, 0, sizeof inputs);
    inputs.kind = VS_INPUT_CONSTANT;
    inputs.tension = 1.0;
    CHECK(open_instance(&a, &spec, 1) == VS_OK, "open");
    EXPECT_STATUS(vs_state_init(a.model, &a0, NULL, 0.0, &a.state), VS_OK);
    EXPECT_STATUS(vs_advance(a.model, &a.state, &inputs, 1.0, a.work, a.dims.work_bytes, &report), VS_OK);
    CHECK(report.n_steps == 1000, "steps %lld", report.n_steps);
    CHECK(fabs(a.state.y[0] / a0 - cos(3.14159265358979323846)) < 1e-10, "f(1) = %.17g, expected -a", a.state.y[0] / a0);
    close_instance(&a);
}

static void check_basis_override(void)
{
    /* the same model with a caller-given basis (computed here independently) */
    double g[1] = {0.5}, lam[1] = {10.0}, f0[3] = {0.01, 0.003, 0.0}, C[8 * 3], Pm[3 * 8], w[8], y_own[6];
    vs_model_spec spec = make_spec(3, VS_STRAIN_LOCAL, VS_LAW_PRONY_INTEGRAL, VS_RULE_LINEAR, VS_METHOD_RK4, 0,
                                   1, g, lam, 0.002);
    vs_inputs inputs;
    vs_report report;
    instance a;
    int j, n, pass;
    double worst = 0.0;
    memset(&inputs, 0, sizeof inputs);
    inputs.kind = VS_INPUT_CONSTANT;
    inputs.c = 0.2;
    inputs.tension = 1.0;
    for (j = 0; j < 8; ++j) {
        double x = j / 7.0;
        w[j] = (j == 0 || j == 7) ? 0.5 / 7.0 : 1.0 / 7.0;
        for (n = 0; n < 3; ++n) {
            double k = (n + 1) * 3.14159265358979323846;
            C[j * 3 + n] = k * cos(k * x);
            Pm[n * 8 + j] = -2.0 * w[j] * C[j * 3 + n];
        }
    }
    for (pass = 0; pass < 2; ++pass) {
        if (pass == 1) {
            spec.slope_matrix = C;
            spec.projection_matrix = Pm;
            spec.weights = w;
        }
        CHECK(open_instance(&a, &spec, pass) == VS_OK, "open");
        EXPECT_STATUS(vs_state_init(a.model, f0, NULL, 0.0, &a.state), VS_OK);
        EXPECT_STATUS(vs_advance(a.model, &a.state, &inputs, 0.5, a.work, a.dims.work_bytes, &report), VS_OK);
        for (j = 0; j < 6; ++j) {
            if (pass == 0) y_own[j] = a.state.y[j];
            else if (fabs(a.state.y[j] - y_own[j]) > worst) worst = fabs(a.state.y[j] - y_own[j]);
        }
        close_instance(&a);
    }
    CHECK(worst < 1e-13 * 0.03, "kernel basis and caller basis differ by %.3g", worst);
}

static void check_nonfinite(void)
{
    /* RK4 on the differential law at k3 d = 2.9, beyond RK4's stability limit 2.78 */
    double g[1] = {0.5}, lam[1] = {1000.0}, f0[2] = {0.01, 0.0};
    vs_model_spec spec = make_spec(2, VS_STRAIN_LOCAL, VS_LAW_PRONY_DIFFERENTIAL, 0, VS_METHOD_RK4, 0, 1, g, lam, 2.9e-3);
    vs_inputs inputs;
    vs_report report;
    instance a;
    memset(&inputs, 0, sizeof inputs);
    inputs.kind = VS_INPUT_CONSTANT;
    inputs.c = 0.2;
    inputs.tension = 1.0;
    CHECK(open_instance(&a, &spec, 0) == VS_OK, "open");
    EXPECT_STATUS(vs_state_init(a.model, f0, NULL, 0.0, &a.state), VS_OK);
    EXPECT_STATUS(vs_advance(a.model, &a.state, &inputs, 50.0, a.work, a.dims.work_bytes, &report), VS_NONFINITE_STATE);
    CHECK(all_finite(a.state.y, a.dims.state_size) && all_finite(a.state.e_ref, (size_t)a.dims.n_points),
          "the last finite state must be kept");
    CHECK(a.state.tau < report.tau_fail && report.tau_fail < 50.0 && report.n_steps > 100,
          "tau %g, fail at %g, steps %lld", a.state.tau, report.tau_fail, report.n_steps);
    close_instance(&a);
}

static int counted_allocations = 0;
static void *counting_allocate(void *context, size_t bytes) { ++*(int *)context; return malloc(bytes); }
static void counting_release(void *context, void *memory) { --*(int *)context; free(memory); }

static void check_instances_and_allocator(void)
{
    /* two models stepped alternately equal their solo runs (no shared state); the allocator's
       functions are used for vs_model_create and vs_model_destroy */
    double g[1] = {0.5}, lam[1] = {1000.0}, f0[4] = {0.01, 0.0, 0.001, 0.0}, solo[2][8];
    vs_allocator alloc;
    vs_model_spec specs[2];
    vs_inputs inputs;
    vs_report report;
    instance x[2];
    vs_model *counted = NULL;
    int i, k, round;
    specs[0] = make_spec(4, VS_STRAIN_LOCAL, VS_LAW_PRONY_INTEGRAL, VS_RULE_LINEAR, VS_METHOD_RK4, 0, 1, g, lam, 0.005);
    specs[1] = make_spec(4, VS_STRAIN_AVERAGED, VS_LAW_PRONY_DIFFERENTIAL, 0, VS_METHOD_ETDRK4, 1, 1, g, lam, 0.002);
    memset(&inputs, 0, sizeof inputs);
    inputs.kind = VS_INPUT_HELD;
    inputs.c = 0.2;
    inputs.tension = 1.0;
    for (round = 0; round < 2; ++round) {
        for (i = 0; i < 2; ++i) {
            CHECK(open_instance(&x[i], &specs[i], i) == VS_OK, "open");
            EXPECT_STATUS(vs_state_init(x[i].model, f0, NULL, 0.0, &x[i].state), VS_OK);
        }
        for (k = 1; k <= 20; ++k)
            for (i = 0; i < 2; ++i) {
                if (round == 0 && i == 1) continue;        /* round 0: instance 0 solo, then 1 */
                inputs.tau_k = x[i].state.tau;
                inputs.dc = 0.1 * k;
                EXPECT_STATUS(vs_advance(x[i].model, &x[i].state, &inputs, 0.013 * k, x[i].work, x[i].dims.work_bytes,
                                         &report), VS_OK);
            }
        if (round == 0)
            for (k = 1; k <= 20; ++k) {
                inputs.tau_k = x[1].state.tau;
                inputs.dc = 0.1 * k;
                EXPECT_STATUS(vs_advance(x[1].model, &x[1].state, &inputs, 0.013 * k, x[1].work, x[1].dims.work_bytes,
                                         &report), VS_OK);
            }
        for (i = 0; i < 2; ++i) {
            if (round == 0) memcpy(solo[i], x[i].state.y, 8 * sizeof(double));
            else CHECK(memcmp(solo[i], x[i].state.y, 8 * sizeof(double)) == 0, "instance %d: interleaved != solo", i);
            close_instance(&x[i]);
        }
    }
    alloc.allocate = counting_allocate;
    alloc.release = counting_release;
    alloc.context = &counted_allocations;
    EXPECT_STATUS(vs_model_create(&specs[0], &alloc, &counted), VS_OK);
    CHECK(counted_allocations == 1, "allocations %d", counted_allocations);
    EXPECT_STATUS(vs_model_destroy(counted), VS_OK);
    CHECK(counted_allocations == 0, "allocations after destroy %d", counted_allocations);
}


/* -- 4. the material frame ----------------------------------------------------------------------- */
static vs_inputs constant_inputs(double c)
{
    vs_inputs inputs;
    memset(&inputs, 0, sizeof inputs);
    inputs.kind = VS_INPUT_CONSTANT;
    inputs.c = c;
    inputs.tension = 1.0;
    return inputs;
}

static double max_abs_diff(const double *a, const double *b, size_t n)
{
    double worst = 0.0;
    size_t i;
    for (i = 0; i < n; ++i)
        if (fabs(a[i] - b[i]) > worst) worst = fabs(a[i] - b[i]);
    return worst;
}

static void check_frame_zero_speed(void)
{
    /* c = 0 with a fluctuating tension: the moments are those of the spatial z, which is itself
       a cosine polynomial of the strain's degree: the same solution to rounding */
    double g[1] = {0.5}, lam[1] = {1000.0}, f0[6] = {0.01, 0.002, -0.001, 0.0, 0.0, 0.0};
    int law, strain;
    for (law = VS_LAW_PRONY_INTEGRAL; law <= VS_LAW_PRONY_DIFFERENTIAL; ++law)
        for (strain = 0; strain < 2; ++strain) {
            int method = law == VS_LAW_PRONY_DIFFERENTIAL ? VS_METHOD_ETDRK4 : VS_METHOD_RK4;
            vs_model_spec spec = make_spec(6, strain, law, VS_RULE_LINEAR, method, 0, 1, g, lam, 1e-3);
            vs_inputs inputs;
            vs_report report;
            instance a, b;
            memset(&inputs, 0, sizeof inputs);
            inputs.kind = VS_INPUT_HARMONIC;
            inputs.nu = 0.2;
            inputs.omega_f = 7.0;
            CHECK(open_instance(&a, &spec, 1) == VS_OK, "open spatial");
            spec.frame = VS_FRAME_MATERIAL;
            spec.record_capacity = 600;
            CHECK(open_instance(&b, &spec, 0) == VS_OK, "open material");
            EXPECT_STATUS(vs_state_init(a.model, f0, NULL, 0.0, &a.state), VS_OK);
            EXPECT_STATUS(vs_state_init(b.model, f0, NULL, 0.0, &b.state), VS_OK);
            EXPECT_STATUS(vs_advance(a.model, &a.state, &inputs, 0.4, a.work, a.dims.work_bytes, &report), VS_OK);
            EXPECT_STATUS(vs_advance(b.model, &b.state, &inputs, 0.4, b.work, b.dims.work_bytes, &report), VS_OK);
            CHECK(max_abs_diff(a.state.y, b.state.y, 12) < 1e-15 && fabs(a.state.y[0]) > 1e-3,
                  "law %d strain %d: frames differ by %.3g at c = 0", law, strain, max_abs_diff(a.state.y, b.state.y, 12));
            close_instance(&a);
            close_instance(&b);
        }
}

/* a material-frame instance whose record holds `capacity` entries (0: the spec's) */
static int open_frame(instance *in, int law, double max_step, size_t capacity, const double *g, const double *lam)
{
    vs_model_spec spec = make_spec(4, VS_STRAIN_LOCAL, law, VS_RULE_LINEAR,
                                   law == VS_LAW_PRONY_DIFFERENTIAL ? VS_METHOD_ETDRK4 : VS_METHOD_RK4, 0, 1, g, lam,
                                   max_step);
    spec.frame = VS_FRAME_MATERIAL;
    spec.record_capacity = capacity;
    return open_instance(in, &spec, 1);
}

static void check_frame_record(void)
{
    /* k3 = 1, c = 0.6, tau <= 6 in 60 calls of 20 steps: the record is read from tau = 1.7 on and
       pruned to the ~330 entries of one transit; the rule's capacity for c_min = 0.5 and calls of
       0.1 (870 entries) takes the 1200 entries by wrapping around, a ring of 5000 without; both
       give the same bits */
    double g[1] = {0.5}, lam[1] = {1.0}, f0[4] = {0.005, 0.0, 0.0, 0.0}, max_step = 5e-3;
    int law;
    for (law = VS_LAW_PRONY_INTEGRAL; law <= VS_LAW_PRONY_DIFFERENTIAL; ++law) {
        vs_model_spec spec = make_spec(4, VS_STRAIN_LOCAL, law, VS_RULE_LINEAR, VS_METHOD_RK4, 0, 1, g, lam, max_step);
        vs_inputs inputs = constant_inputs(0.6);
        vs_report report;
        instance small, big;
        size_t capacity = 0;
        int k, status = VS_OK;
        spec.frame = VS_FRAME_MATERIAL;
        EXPECT_STATUS(vs_frame_record_capacity(&spec, 0.5, 0.1, &capacity), VS_OK);
        CHECK(capacity == 800 + 70, "rule capacity %lu", (unsigned long)capacity);
        CHECK(open_frame(&small, law, max_step, capacity, g, lam) == VS_OK, "open small");
        CHECK(open_frame(&big, law, max_step, 5000, g, lam) == VS_OK, "open big");
        EXPECT_STATUS(vs_state_init(small.model, f0, NULL, 0.0, &small.state), VS_OK);
        EXPECT_STATUS(vs_state_init(big.model, f0, NULL, 0.0, &big.state), VS_OK);
        for (k = 1; k <= 60 && status == VS_OK; ++k) {
            status = vs_advance(small.model, &small.state, &inputs, 0.1 * k, small.work, small.dims.work_bytes, &report);
            EXPECT_STATUS(vs_advance(big.model, &big.state, &inputs, 0.1 * k, big.work, big.dims.work_bytes, &report),
                          VS_OK);
        }
        EXPECT_STATUS(status, VS_OK);
        CHECK(memcmp(small.state.y, big.state.y, small.dims.state_size * sizeof(double)) == 0,
              "law %d: the ring's capacity changed the result by %.3g", law,
              max_abs_diff(small.state.y, big.state.y, small.dims.state_size));
        CHECK(small.state.history[2] > 300.0 && small.state.history[2] < (double)capacity,
              "live record entries %g (capacity %lu)", small.state.history[2], (unsigned long)capacity);
        CHECK(big.state.history[1] > 500.0, "the record was not pruned (oldest entry %g)", big.state.history[1]);
        close_instance(&small);
        close_instance(&big);
    }
}

static void check_frame_errors(void)
{
    double g[1] = {0.5}, lam[1] = {1.0}, f0[4] = {0.005, 0.0, 0.0, 0.0}, y[8], head[3];
    vs_inputs inputs = constant_inputs(0.6);
    vs_report report;
    instance a;
    int status;
    /* a full ring: 8 entries, the 8th step needs a 9th live one */
    CHECK(open_frame(&a, VS_LAW_PRONY_INTEGRAL, 0.01, 8, g, lam) == VS_OK, "open");
    EXPECT_STATUS(vs_state_init(a.model, f0, NULL, 0.0, &a.state), VS_OK);
    EXPECT_STATUS(vs_advance(a.model, &a.state, &inputs, 1.0, a.work, a.dims.work_bytes, &report), VS_ERR_CAPACITY);
    CHECK(report.n_steps == 7 && fabs(a.state.tau - 0.07) < 1e-15 && a.state.history[2] == 8.0,
          "full ring: %lld steps, tau %g, %g entries", report.n_steps, a.state.tau, a.state.history[2]);
    CHECK(all_finite(a.state.y, a.dims.state_size), "the kept state must be finite");
    /* a negative speed: refused at the first stage, the state kept */
    memcpy(y, a.state.y, sizeof y);
    inputs.c = -0.1;
    EXPECT_STATUS(vs_advance(a.model, &a.state, &inputs, 0.08, a.work, a.dims.work_bytes, &report), VS_ERR_SPEED);
    CHECK(fabs(report.tau_fail - 0.07) < 1e-15 && memcmp(y, a.state.y, sizeof y) == 0, "negative speed: tau_fail %g",
          report.tau_fail);
    /* a step longer than the transit time 1 / c: refused (the outflow trace has no data) */
    inputs.c = 200.0;
    status = vs_advance(a.model, &a.state, &inputs, 0.08, a.work, a.dims.work_bytes, &report);
    CHECK(status == VS_ERR_SPEED || status == VS_ERR_CAPACITY, "c d = 2 > 1: status %d", status);
    /* corrupt record headers and short arrays */
    inputs.c = 0.6;
    memcpy(head, a.state.history, sizeof head);
    a.state.history[0] = 7.5;
    EXPECT_STATUS(vs_advance(a.model, &a.state, &inputs, 0.08, a.work, a.dims.work_bytes, &report), VS_ERR_ARGUMENT);
    a.state.history[0] = head[0];
    a.state.history[1] = head[0];
    EXPECT_STATUS(vs_advance(a.model, &a.state, &inputs, 0.08, a.work, a.dims.work_bytes, &report), VS_ERR_ARGUMENT);
    a.state.history[1] = head[1];
    a.state.history[2] = 0.0;
    EXPECT_STATUS(vs_diagnose(a.model, &a.state, &inputs, 1u, a.work, a.dims.work_bytes, y), VS_ERR_ARGUMENT);
    a.state.history[2] = head[2];
    a.state.history[0] = 1e12;                      /* a capacity the array cannot hold */
    EXPECT_STATUS(vs_advance(a.model, &a.state, &inputs, 0.08, a.work, a.dims.work_bytes, &report), VS_ERR_SIZE);
    a.state.history[0] = head[0];
    a.state.history_size -= 1;
    EXPECT_STATUS(vs_advance(a.model, &a.state, &inputs, 0.08, a.work, a.dims.work_bytes, &report), VS_ERR_SIZE);
    a.state.history_size += 1;
    EXPECT_STATUS(vs_advance(a.model, &a.state, &inputs, 0.08, a.work, a.dims.work_bytes, &report), VS_ERR_CAPACITY);
    close_instance(&a);
}

/* -- 5. the truncation estimate ----------------------------------------------------------------- */
#define KAPPA 0.383924
#define PI_ 3.14159265358979323846

static void check_truncation_arguments(void)
{
    vs_trunc_basis b;
    vs_trunc_memory mem;
    vs_trunc_estimate e;
    double f[16], g[16], nan_f[16];
    int i, modes, crossed;
    for (i = 0; i < 16; ++i) { f[i] = 0.01 / (double)((i + 1) * (i + 1) * (i + 1)); g[i] = 0.0; nan_f[i] = f[i]; }
    nan_f[3] = NAN;
    EXPECT_STATUS(vs_trunc_basis_init(NULL, 16), VS_ERR_NULL);
    EXPECT_STATUS(vs_trunc_basis_init(&b, 0), VS_ERR_ARGUMENT);
    EXPECT_STATUS(vs_trunc_basis_init(&b, VS_MAX_MODES + 1), VS_ERR_ARGUMENT);
    EXPECT_STATUS(vs_trunc_basis_init(&b, 16), VS_OK);
    EXPECT_STATUS(vs_trunc_memory_reset(NULL), VS_ERR_NULL);
    EXPECT_STATUS(vs_trunc_memory_reset(&mem), VS_OK);
    EXPECT_STATUS(vs_trunc_estimate_state(&b, NULL, g, 0.2, 0.0, 1.0, 0.0, 0.0, &e), VS_ERR_NULL);
    EXPECT_STATUS(vs_trunc_estimate_state(&b, f, g, 0.2, 0.0, 1.0, 0.0, 0.0, NULL), VS_ERR_NULL);
    EXPECT_STATUS(vs_trunc_estimate_state(&b, nan_f, g, 0.2, 0.0, 1.0, 0.0, 0.0, &e), VS_ERR_ARGUMENT);
    EXPECT_STATUS(vs_trunc_estimate_state(&b, f, g, 0.2, 0.0, 0.0, 0.0, 0.0, &e), VS_ERR_ARGUMENT);
    EXPECT_STATUS(vs_trunc_estimate_state(&b, f, g, NAN, 0.0, 1.0, 0.0, 0.0, &e), VS_ERR_ARGUMENT);
    EXPECT_STATUS(vs_trunc_update(&b, NULL, 0.0, f, g, 0.2, 0.0, 1.0, 0.0, 0.0, &e), VS_ERR_NULL);
    EXPECT_STATUS(vs_trunc_update(&b, &mem, 1.0, f, g, 0.2, 0.0, 1.0, 0.0, 0.0, &e), VS_OK);
    EXPECT_STATUS(vs_trunc_update(&b, &mem, 0.5, f, g, 0.2, 0.0, 1.0, 0.0, 0.0, &e), VS_ERR_TIME);
    EXPECT_STATUS(vs_trunc_update(&b, &mem, INFINITY, f, g, 0.2, 0.0, 1.0, 0.0, 0.0, &e), VS_ERR_ARGUMENT);
    EXPECT_STATUS(vs_trunc_modes_needed(&e, 1e-13, 1.0, &modes), VS_ERR_ARGUMENT);
    EXPECT_STATUS(vs_trunc_modes_needed(&e, 1e-3, 0.0, &modes), VS_ERR_ARGUMENT);
    EXPECT_STATUS(vs_trunc_modes_needed(NULL, 1e-3, 1.0, &modes), VS_ERR_NULL);
    EXPECT_STATUS(vs_trunc_crossing(&mem, &e, 0.0, &crossed), VS_ERR_ARGUMENT);
    EXPECT_STATUS(vs_trunc_crossing(&mem, NULL, 1e-3, &crossed), VS_ERR_NULL);
    CHECK(isnan(vs_trunc_extrapolated(&e, 0, 1.0)) && isnan(vs_trunc_extrapolated(&e, 16, -1.0)),
          "extrapolated accepts bad arguments");
    CHECK(vs_trunc_struct_size(VS_TRUNC_STRUCT_MEMORY) == VS_TRUNC_MEMORY_SIZE * sizeof(double)
          && vs_trunc_struct_size(VS_TRUNC_STRUCT_ESTIMATE) == VS_TRUNC_ESTIMATE_SIZE * sizeof(double)
          && vs_trunc_struct_size(99) == 0, "struct sizes");
}

static double rel(double a, double b) { return fabs(a - b) / fabs(b); }

static void check_truncation_answers(void)
{
    vs_trunc_basis b8, b16;
    vs_trunc_memory mem;
    vs_trunc_estimate e;
    double f[16] = {0.0}, g[16] = {0.0}, c = 0.2, s0 = 1.0 - 0.04, A, want, h, hn;
    int modes, expected, crossed, k;
    vs_trunc_basis_init(&b8, 8);
    vs_trunc_basis_init(&b16, 16);
    /* the zero state is exact */
    EXPECT_STATUS(vs_trunc_estimate_state(&b16, f, g, 0.3, 0.0, 1.0, 0.0, 0.0, &e), VS_OK);
    CHECK(e.error == 0.0 && e.regime == VS_TRUNC_CONVERGING, "zero state: error %g regime %g", e.error, e.regime);
    vs_trunc_modes_needed(&e, 1e-3, 1.0, &modes);
    CHECK(modes == VS_TRUNC_MIN_MODES, "zero state asks for %d modes", modes);
    /* f = 0.01 sin(pi x), V_t = 0.1 sin(pi x): V_xt(0) = 0.1 pi, the boundary law A = 2 c V_xt(0) / s0 */
    f[0] = 0.01;
    g[0] = 0.1;
    EXPECT_STATUS(vs_trunc_estimate_state(&b8, f, g, c, 0.0, 1.0, 0.0, 0.0, &e), VS_OK);
    A = 2.0 * c * 0.1 * PI_ / s0;
    h = 8.5;
    want = 2.0 * KAPPA / (PI_ * PI_ * PI_) * A / (h * h);
    CHECK(rel(e.tail_boundary, want) < 1e-14, "boundary tail %.17g, closed form %.17g", e.tail_boundary, want);
    CHECK(e.regime == VS_TRUNC_UNDETERMINED && e.drift_absolute == 0.0, "N = 8: regime %g drift %g", e.regime,
          e.drift_absolute);
    CHECK(rel(e.amplitude, 0.01) < 1e-15, "amplitude %.17g (the sample at x = 1/2 is the maximum)", e.amplitude);
    /* the tail alone scales like (N + 1/2)^-2: the smallest N' with t_b (h/h')^2 / amp <= 0.7 tol */
    hn = h * sqrt(e.tail_boundary / (0.7 * 1e-4 * e.amplitude));
    expected = (int)ceil(hn - 0.5);
    vs_trunc_modes_needed(&e, 1e-4, e.amplitude, &modes);
    CHECK(modes == expected && modes > VS_TRUNC_MIN_MODES, "modes needed %d, closed form %d", modes, expected);
    /* no stiffness at a support: no estimate, no mode count */
    EXPECT_STATUS(vs_trunc_estimate_state(&b16, f, g, 1.1, 0.0, 1.0, 0.0, 0.0, &e), VS_OK);
    CHECK(e.error == INFINITY && e.regime == VS_TRUNC_NOT_CONVERGING && e.reason == VS_TRUNC_REASON_NO_STIFFNESS,
          "supercritical: error %g regime %g", e.error, e.regime);
    vs_trunc_modes_needed(&e, 1e-3, 1.0, &modes);
    CHECK(modes == 0, "supercritical asks for %d modes", modes);
    /* a flat string moving: infinite relative, finite absolute error */
    f[0] = 0.0;
    vs_trunc_estimate_state(&b16, f, g, 0.2, 0.0, 1.0, 0.0, 0.0, &e);
    CHECK(e.error == INFINITY && e.absolute_error > 0.0 && isfinite(e.absolute_error), "flat string: %g %g",
          e.error, e.absolute_error);
    /* the crossing rule: once per excursion above tol, re-armed at REARM_FRACTION * tol */
    vs_trunc_memory_reset(&mem);
    {
        const double errors[] = {0.5e-3, 2e-3, 0.8e-3, 1.5e-3, 0.4e-3, 2e-3};
        const int wanted[] = {0, 1, 0, 0, 0, 1};
        for (k = 0; k < 6; ++k) {
            e.peak_error = errors[k];
            vs_trunc_crossing(&mem, &e, 1e-3, &crossed);
            CHECK(crossed == wanted[k], "crossing %d: got %d, expected %d", k, crossed, wanted[k]);
        }
    }
}

/* the monitored advance and run: the same state bits as the plain ones, the memory current */
static void check_monitored_stepping(void)
{
    const double g[1] = {0.5}, lam[1] = {1000.0}, tau_out[4] = {0.0, 0.05, 0.6, 1.3};
    vs_model_spec spec = make_spec(16, VS_STRAIN_LOCAL, VS_LAW_PRONY_INTEGRAL, VS_RULE_LINEAR, VS_METHOD_RK4, 0,
                                   1, g, lam, 0.004);
    double f0[16] = {0.01, 0.002}, f_rec[4 * 16], f_plain[4 * 16];
    instance a, b;
    vs_trunc_basis basis, basis4;
    vs_trunc_memory mem, mem2, solo;
    vs_trunc_estimate est, ests[4];
    double est_sigma[2];
    vs_inputs in;
    vs_report rep;
    vs_record rec, rec_plain;
    int k;
    memset(&in, 0, sizeof in);
    in.kind = VS_INPUT_CONSTANT;
    in.c = 0.2;
    in.tension = 1.0;
    open_instance(&a, &spec, 1);
    open_instance(&b, &spec, 0);
    vs_state_init(a.model, f0, NULL, 0.0, &a.state);
    vs_state_init(b.model, f0, NULL, 0.0, &b.state);
    vs_trunc_basis_init(&basis, 16);
    vs_trunc_basis_init(&basis4, 4);
    vs_trunc_memory_reset(&mem);
    EXPECT_STATUS(vs_advance_monitored(a.model, &a.state, &in, &basis4, &mem, 1.0, a.work, a.dims.work_bytes, &rep,
                                       &est), VS_ERR_ARGUMENT);
    EXPECT_STATUS(vs_advance_monitored(a.model, &a.state, &in, &basis, NULL, 1.0, a.work, a.dims.work_bytes, &rep,
                                       &est), VS_ERR_NULL);
    EXPECT_STATUS(vs_end_stress(a.model, &a.state, a.work, a.dims.work_bytes, NULL), VS_ERR_NULL);
    EXPECT_STATUS(vs_end_stress(a.model, &a.state, NULL, a.dims.work_bytes, est_sigma), VS_ERR_NULL);
    EXPECT_STATUS(vs_advance_monitored(a.model, &a.state, &in, &basis, &mem, 1.0, a.work, a.dims.work_bytes, &rep,
                                       &est), VS_OK);
    EXPECT_STATUS(vs_advance(b.model, &b.state, &in, 1.0, b.work, b.dims.work_bytes, &rep), VS_OK);
    CHECK(memcmp(a.state.y, b.state.y, a.dims.state_size * sizeof(double)) == 0, "the monitor changed the state");
    CHECK(mem.started == 1.0 && mem.tau == 1.0 && isfinite(est.error) && est.error > 0.0 && mem.shift > 0.0,
          "memory after the advance: started %g tau %g error %g shift %g", mem.started, mem.tau, est.error, mem.shift);
    /* the run: estimates at every output, also at the starting time; records equal the plain run */
    vs_state_init(a.model, f0, NULL, 0.0, &a.state);
    vs_state_init(b.model, f0, NULL, 0.0, &b.state);
    vs_trunc_memory_reset(&mem);
    memset(&rec, 0, sizeof rec);
    memset(&rec_plain, 0, sizeof rec_plain);
    rec.f = f_rec;
    rec_plain.f = f_plain;
    EXPECT_STATUS(vs_run_monitored(a.model, &a.state, &in, &basis, &mem, tau_out, 4, &rec, ests, a.work,
                                   a.dims.work_bytes, &rep), VS_OK);
    EXPECT_STATUS(vs_run(b.model, &b.state, &in, tau_out, 4, &rec_plain, b.work, b.dims.work_bytes, &rep), VS_OK);
    CHECK(memcmp(f_rec, f_plain, sizeof f_rec) == 0, "the monitored run records other f");
    for (k = 0; k < 4; ++k) CHECK(isfinite(ests[k].error) && ests[k].n_modes == 16.0, "estimate %d: %g", k, ests[k].error);
    CHECK(ests[0].drift_absolute == 0.0 && ests[3].drift_absolute > ests[2].drift_absolute,
          "the drift grows: %g %g %g", ests[0].drift_absolute, ests[2].drift_absolute, ests[3].drift_absolute);
    CHECK(mem.tau == 1.3, "memory tau %g", mem.tau);
    /* reentrant: two memories on one basis, interleaved, equal the solo run */
    vs_trunc_memory_reset(&mem);
    vs_trunc_memory_reset(&mem2);
    vs_trunc_memory_reset(&solo);
    for (k = 0; k < 20; ++k) {
        double ff[16] = {0.01 * cos(0.3 * k), 0.002 * sin(0.7 * k)}, gg[16] = {0.03 * sin(0.3 * k), 0.01};
        vs_trunc_update(&basis, &solo, 0.05 * k, ff, gg, 0.2, 0.0, 1.0, 0.0, 0.0, &est);
        vs_trunc_update(&basis, &mem, 0.05 * k, ff, gg, 0.2, 0.0, 1.0, 0.0, 0.0, &est);
        vs_trunc_update(&basis, &mem2, 0.05 * k, gg, ff, 0.3, 0.1, 1.1, 0.0, 0.0, &est);
    }
    CHECK(memcmp(&solo, &mem, sizeof mem) == 0, "interleaved memory != solo");
    close_instance(&a);
    close_instance(&b);
}

int main(void)
{
    check_bad_arguments();
    check_every_path();
    check_linear_string();
    check_basis_override();
    check_nonfinite();
    check_instances_and_allocator();
    check_frame_zero_speed();
    check_frame_record();
    check_frame_errors();
    check_truncation_arguments();
    check_truncation_answers();
    check_monitored_stepping();
    printf("kernel driver: %d checks, %d failed\n", n_checks, n_failed);
    return n_failed == 0 ? 0 : 1;
}
