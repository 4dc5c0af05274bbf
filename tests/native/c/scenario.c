/* Scenario driver: loads a native FMU with dlopen and runs it as a host would, checking as it
 * goes. Built by tests/native (CMake) against the FMU's own sources, under AddressSanitizer and
 * UndefinedBehaviorSanitizer (or ThreadSanitizer for "threads" mode).
 *
 *   scenario LIBRARY MODE [name=value ...]     MODE: all | threads
 *
 * Checks: a run with varying inputs and uneven communication steps; FMU-state rollback replayed
 * twice to the bit; a state serialized, deserialized into another instance and continued to the
 * bit; a bad call sequence answered with fmi2Error and a message, and recovery by fmi2Reset and
 * fmi2SetFMUstate; two instances in two threads equal to their solo runs; every allocation
 * freed. The model comes from the FMU's generated table (model_variables.c), so the driver
 * works for any native FMU. Prints "scenario: N checks passed, M failed".
 */
#include <math.h>
#include <stdint.h>

#include "fmi_host.h"
#include "model_variables.h"
#include "vs_table.h"

#define STEPS 60
#define MAX_OUT 64

static fmu_api fmu;
static int passed = 0, failed = 0;
static int n_overrides = 0;
static char **overrides = NULL;

#define CHECK(cond, ...)                                             \
    do {                                                             \
        if (cond) {                                                  \
            passed++;                                                \
        } else {                                                     \
            failed++;                                                \
            fprintf(stderr, "FAILED %s:%d: ", __FILE__, __LINE__);   \
            fprintf(stderr, __VA_ARGS__);                            \
            fprintf(stderr, "\n");                                   \
        }                                                            \
    } while (0)

static const double STEP_SIZES[] = {1e-4, 2.5e-4, 3.7e-5, 1e-4, 6e-4};

static double step_size(int k) { return STEP_SIZES[k % 5]; }

static int output_refs(fmi2ValueReference *vr) {
    int n = 0;
    for (size_t i = 0; i < VS_TABLE.n_variables && n < MAX_OUT; i++)
        if (VS_TABLE.variables[i].causality == VS_OUTPUT && VS_TABLE.variables[i].type == VS_REAL)
            vr[n++] = (fmi2ValueReference)i;
    return n;
}

/* The value name=value among the overrides gives variable i, else its start value. */
static double base_value(size_t i) {
    const char *name = VS_TABLE.variables[i].name;
    const size_t n = strlen(name);
    for (int j = 0; j < n_overrides; j++)
        if (strncmp(overrides[j], name, n) == 0 && overrides[j][n] == '=')
            return strtod(overrides[j] + n + 1, NULL);
    return VS_TABLE.variables[i].start;
}

/* Inputs at step k of sequence seed: start values (or their overrides) plus a slow sine of 10 %
 * (at least 10). */
static void set_inputs(fmi2Component c, int seed, int k) {
    for (size_t i = 0; i < VS_TABLE.n_variables; i++) {
        const vs_variable *v = &VS_TABLE.variables[i];
        if (v->causality != VS_INPUT || v->type != VS_REAL) continue;
        {
            const double base = base_value(i);
            double amp = fabs(base) * 0.1 > 10.0 ? fabs(base) * 0.1 : 10.0;
            fmi2ValueReference vr = (fmi2ValueReference)i;
            fmi2Real x = base + amp * sin(0.37 * k * (double)(i + 1) + seed);
            fmu.SetReal(c, &vr, 1, &x);
        }
    }
}

static fmi2ValueReference ref_of(const char *name) {
    for (size_t i = 0; i < VS_TABLE.n_variables; i++)
        if (strcmp(VS_TABLE.variables[i].name, name) == 0) return (fmi2ValueReference)i;
    fprintf(stderr, "unknown variable %s\n", name);
    exit(2);
}

static void apply_overrides(fmi2Component c) {
    for (int i = 0; i < n_overrides; i++) {
        char name[64];
        const char *eq = strchr(overrides[i], '=');
        size_t n = eq ? (size_t)(eq - overrides[i]) : 0;
        fmi2ValueReference vr;
        if (n == 0 || n >= sizeof name) continue;
        memcpy(name, overrides[i], n);
        name[n] = '\0';
        vr = ref_of(name);
        if (VS_TABLE.variables[vr].type == VS_INTEGER) {
            fmi2Integer x = atoi(eq + 1);
            fmu.SetInteger(c, &vr, 1, &x);
        } else {
            fmi2Real x = strtod(eq + 1, NULL);
            fmu.SetReal(c, &vr, 1, &x);
        }
    }
}

/* A call succeeded: fmi2OK, or fmi2Warning (a logged warning, e.g. a string whose modal
 * series is not converged; the result stands). */
static int succeeded(fmi2Status status) { return status == fmi2OK || status == fmi2Warning; }

static fmi2Component start(const char *name, fmu_log *log) {
    fmi2CallbackFunctions cb = host_callbacks(log);
    fmi2Component c = fmu.Instantiate(name, fmi2CoSimulation, VS_TABLE.guid, NULL, &cb,
                                      fmi2False, fmi2True);
    /* the FMU copies the callbacks: cb may go out of scope */
    CHECK(c != NULL, "fmi2Instantiate failed: %s", log->last);
    if (c == NULL) return NULL;
    CHECK(fmu.SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) == fmi2OK, "setup");
    CHECK(fmu.EnterInitializationMode(c) == fmi2OK, "enter");
    apply_overrides(c);
    CHECK(succeeded(fmu.ExitInitializationMode(c)), "exit: %s", log->last);
    return c;
}

/* Steps k0 .. k1-1 from time *t, outputs after each step into out[(k - k0) * n_out ...]. */
static int run(fmi2Component c, int seed, int k0, int k1, double *t, double *out) {
    fmi2ValueReference vr[MAX_OUT];
    int n_out = output_refs(vr);
    for (int k = k0; k < k1; k++) {
        set_inputs(c, seed, k);
        if (!succeeded(fmu.DoStep(c, *t, step_size(k), fmi2True))) return 0;
        *t += step_size(k);
        if (!succeeded(fmu.GetReal(c, vr, (size_t)n_out,
                                   out + (size_t)(k - k0) * (size_t)n_out)))
            return 0;
    }
    return 1;
}

typedef struct {
    int seed;
    double out[STEPS * MAX_OUT];
    int ok;
} solo_run;

static void *solo(void *arg) {
    solo_run *r = (solo_run *)arg;
    fmu_log log = {0};
    char name[32];
    double t = 0.0;
    fmi2CallbackFunctions cb = host_callbacks(&log);
    fmi2Component c;
    snprintf(name, sizeof name, "solo%d", r->seed);
    c = fmu.Instantiate(name, fmi2CoSimulation, VS_TABLE.guid, NULL, &cb, fmi2False, fmi2False);
    r->ok = c != NULL && fmu.SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) == fmi2OK
            && fmu.EnterInitializationMode(c) == fmi2OK;
    if (r->ok) {
        apply_overrides(c);
        r->ok = succeeded(fmu.ExitInitializationMode(c)) && run(c, r->seed, 0, STEPS, &t, r->out);
    }
    if (c != NULL) fmu.FreeInstance(c);
    return NULL;
}

static void check_threads(void) {
    static solo_run alone[2], together[2];
    pthread_t threads[2];
    int n_out;
    fmi2ValueReference vr[MAX_OUT];
    n_out = output_refs(vr);
    for (int i = 0; i < 2; i++) {
        alone[i].seed = together[i].seed = i + 1;
        solo(&alone[i]);
    }
    for (int i = 0; i < 2; i++) pthread_create(&threads[i], NULL, solo, &together[i]);
    for (int i = 0; i < 2; i++) pthread_join(threads[i], NULL);
    for (int i = 0; i < 2; i++) {
        CHECK(alone[i].ok && together[i].ok, "thread run %d failed", i);
        CHECK(memcmp(alone[i].out, together[i].out, sizeof(double) * STEPS * (size_t)n_out) == 0,
              "instance %d in a thread differs from its solo run", i);
    }
    CHECK(n_out > 0 && memcmp(alone[0].out, alone[0].out + (STEPS - 1) * n_out,
                              sizeof(double) * (size_t)n_out) != 0,
          "the outputs do not move over the run");
}

static void check_rollback_and_serialization(void) {
    fmu_log log = {0}, log2 = {0};
    static double first[STEPS * MAX_OUT], again[STEPS * MAX_OUT];
    fmi2ValueReference vr[MAX_OUT];
    int n_out = output_refs(vr), half = STEPS / 2;
    size_t bytes = sizeof(double) * (size_t)(STEPS - half) * (size_t)n_out, size = 0;
    double t = 0.0, t_saved;
    fmi2FMUstate state = NULL, state2 = NULL, copy = NULL;
    fmi2Byte *blob;
    fmi2Component c = start("rollback", &log), d;
    if (c == NULL) return;
    CHECK(run(c, 3, 0, half, &t, first), "first half: %s", log.last);
    t_saved = t;
    CHECK(fmu.GetFMUstate(c, &state) == fmi2OK && state != NULL, "get state: %s", log.last);
    CHECK(run(c, 3, half, STEPS, &t, first), "second half: %s", log.last);
    for (int rep = 0; rep < 2; rep++) {
        t = t_saved;
        CHECK(fmu.SetFMUstate(c, state) == fmi2OK, "set state: %s", log.last);
        CHECK(run(c, 3, half, STEPS, &t, again), "replay: %s", log.last);
        CHECK(memcmp(first, again, bytes) == 0, "replay %d differs", rep + 1);
    }
    /* serialized and continued in another instance */
    CHECK(fmu.SerializedFMUstateSize(c, state, &size) == fmi2OK && size > 0, "size");
    blob = (fmi2Byte *)malloc(size);
    CHECK(fmu.SerializeFMUstate(c, state, blob, size) == fmi2OK, "serialize: %s", log.last);
    d = start("restored", &log2);
    if (d != NULL) {
        CHECK(fmu.DeSerializeFMUstate(d, blob, size, &state2) == fmi2OK, "deserialize: %s",
              log2.last);
        CHECK(fmu.SetFMUstate(d, state2) == fmi2OK, "set deserialized: %s", log2.last);
        t = t_saved;
        memset(again, 0, sizeof again);
        CHECK(run(d, 3, half, STEPS, &t, again), "continue: %s", log2.last);
        CHECK(memcmp(first, again, bytes) == 0, "continued run differs");
        /* a state of another instance is refused: states belong to their instance */
        CHECK(fmu.SetFMUstate(d, state) == fmi2Error, "a state of another instance was accepted");
        CHECK(fmu.Reset(d) == fmi2OK, "reset after refusal");
        fmu.FreeInstance(d);   /* frees state2 with it */
    }
    /* truncated, corrupted, extended blobs are refused */
    CHECK(fmu.DeSerializeFMUstate(c, blob, size - 1, &copy) == fmi2Error && copy == NULL,
          "truncated blob accepted");
    CHECK(strstr(log.last, "truncated") != NULL, "message: %s", log.last);
    CHECK(fmu.Reset(c) == fmi2OK, "reset");
    blob[size / 2] ^= 0x40;
    CHECK(fmu.DeSerializeFMUstate(c, blob, size, &copy) == fmi2Error && copy == NULL,
          "corrupted blob accepted");
    CHECK(strstr(log.last, "checksum") != NULL || strstr(log.last, "inconsistent") != NULL,
          "message: %s", log.last);
    blob[size / 2] ^= 0x40;
    CHECK(fmu.SetFMUstate(c, state) == fmi2OK, "restore after errors: %s", log.last);
    t = t_saved;
    CHECK(run(c, 3, half, STEPS, &t, again) && memcmp(first, again, bytes) == 0,
          "run after restoring from the error state differs");
    CHECK(fmu.FreeFMUstate(c, &state) == fmi2OK && state == NULL, "free state");
    CHECK(fmu.FreeFMUstate(c, &state) == fmi2OK, "freeing a NULL state is ignored");
    free(blob);
    fmu.FreeInstance(c);
}

static void check_bad_sequence(void) {
    fmu_log log = {0};
    fmi2CallbackFunctions cb = host_callbacks(&log);
    fmi2ValueReference vr = 0, out_vr[MAX_OUT];
    fmi2Real x = 0.0;
    fmi2FMUstate good = NULL;
    int errors;
    fmi2Component c = fmu.Instantiate("bad", fmi2CoSimulation, VS_TABLE.guid, NULL, &cb,
                                      fmi2False, fmi2False);
    output_refs(out_vr);
    CHECK(c != NULL, "instantiate");
    if (c == NULL) return;
    CHECK(fmu.DoStep(c, 0.0, 1e-4, fmi2True) == fmi2Error, "doStep before initialization");
    CHECK(strstr(log.last, "fmi2DoStep") && strstr(log.last, "instantiated"), "msg: %s", log.last);
    CHECK(fmu.SetReal(c, &vr, 1, &x) == fmi2Error, "setReal in the error state");
    CHECK(strstr(log.last, "error state") != NULL, "msg: %s", log.last);
    CHECK(fmu.GetReal(c, NULL, 1, &x) == fmi2Error, "NULL vr");
    CHECK(fmu.Reset(c) == fmi2OK, "reset from the error state");
    CHECK(fmu.SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) == fmi2OK, "setup");
    CHECK(fmu.EnterInitializationMode(c) == fmi2OK, "enter");
    CHECK(fmu.ExitInitializationMode(c) == fmi2OK, "exit: %s", log.last);
    CHECK(fmu.GetFMUstate(c, &good) == fmi2OK, "get state");
    CHECK(fmu.SetReal(c, &out_vr[0], 1, &x) == fmi2Error, "setting an output");
    CHECK(strstr(log.last, "causality output") != NULL, "msg: %s", log.last);
    CHECK(fmu.DoStep(c, 0.0, 1e-4, fmi2True) == fmi2Error, "doStep in the error state");
    CHECK(fmu.SetFMUstate(c, good) == fmi2OK, "restore");
    CHECK(fmu.DoStep(c, 1.0, 1e-4, fmi2True) == fmi2Error, "doStep at the wrong time");
    CHECK(strstr(log.last, "does not match") != NULL, "msg: %s", log.last);
    CHECK(fmu.SetFMUstate(c, good) == fmi2OK, "restore again");
    CHECK(fmu.DoStep(c, 0.0, -1e-4, fmi2True) == fmi2Error, "negative step");
    CHECK(fmu.SetFMUstate(c, good) == fmi2OK, "restore once more");
    CHECK(fmu.DoStep(c, 0.0, 1e-4, fmi2True) == fmi2OK, "doStep after restore: %s", log.last);
    CHECK(fmu.CancelStep(c) == fmi2Error, "cancelStep without a pending step");
    errors = log.by_status[fmi2Error];
    CHECK(errors == 8, "expected 8 error messages, got %d", errors);
    CHECK(fmu.DoStep(NULL, 0.0, 1e-4, fmi2True) == fmi2Error, "NULL instance");
    fmu.FreeInstance(NULL);
    fmu.FreeInstance(c);   /* frees the state good too */
}

int main(int argc, char **argv) {
    const char *mode;
    if (argc < 3) {
        fprintf(stderr, "usage: %s LIBRARY all|threads [name=value ...]\n", argv[0]);
        return 2;
    }
    mode = argv[2];
    overrides = argv + 3;
    n_overrides = argc - 3;
    if (!fmu_load(&fmu, argv[1])) return 2;
    CHECK(strcmp(fmu.GetVersion(), "2.0") == 0, "version %s", fmu.GetVersion());
    CHECK(strcmp(fmu.GetTypesPlatform(), "default") == 0, "types platform");
    if (strcmp(mode, "all") == 0) {
        check_rollback_and_serialization();
        check_bad_sequence();
    }
    check_threads();
    CHECK(host_live_allocations == 0, "%ld allocations not freed", host_live_allocations);
    printf("scenario: %d checks passed, %d failed (%ld allocations through the host)\n", passed,
           failed, host_total_allocations);
    dlclose(fmu.handle);
    return failed == 0 ? 0 : 1;
}
