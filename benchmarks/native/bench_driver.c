/* Times fmi2DoStep of one FMU from C (no Python in the loop): loads the FMU binary with dlopen,
 * initializes one instance with default parameters, then runs ROUNDS rounds of STEPS
 * communication steps of size H and prints the best round as microseconds per call, for
 * doStep alone and for a master step (set every Real input, doStep, get every Real output).
 * With the argument "restore" every round starts from the state right after initialization
 * (fmi2SetFMUstate), so each round times the same trajectory; without it the rounds continue in
 * time.
 *
 *   bench_driver LIBRARY GUID H STEPS ROUNDS [restore] [in:VR=VALUE ...] [out:VR ...]
 *
 * Inputs are held at VALUE (their start values), the first one varied slightly in the master
 * steps. fmi2Warning counts as success (e.g. a string FMU saying its modal series is not
 * converged). Output: one JSON line {"step_us": ..., "master_step_us": ..., "inputs": n,
 * "outputs": m}. POSIX + C99.
 */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bench_clock.h"
#include "fmi2Functions.h"

#define MAX_VARS 256

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env, (void)category;
    fprintf(stderr, "[%s] status %d: %s\n", name, (int)status, message);
}

#define LOAD(var, name)                                         \
    *(void **)(&var) = dlsym(lib, name);                        \
    if (var == NULL) {                                          \
        fprintf(stderr, "missing %s\n", name);                  \
        return 2;                                               \
    }

int main(int argc, char **argv) {
    void *lib;
    fmi2InstantiateTYPE *instantiate;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2DoStepTYPE *do_step;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2GetFMUstateTYPE *get_state;
    fmi2SetFMUstateTYPE *set_state;
    fmi2FMUstate initial = NULL;
    int restore = 0;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c;
    fmi2ValueReference in[MAX_VARS], out[MAX_VARS];
    fmi2Real in_values[MAX_VARS], in_start[MAX_VARS], out_values[MAX_VARS];
    size_t n_in = 0, n_out = 0;
    double h, t = 0.0, best_step = 1e300, best_master = 1e300;
    long steps, rounds;
    if (argc < 6) {
        fprintf(stderr, "usage: %s LIBRARY GUID H STEPS ROUNDS [in:VR ...] [out:VR ...]\n", argv[0]);
        return 2;
    }
    h = strtod(argv[3], NULL);
    steps = strtol(argv[4], NULL, 10);
    rounds = strtol(argv[5], NULL, 10);
    for (int i = 6; i < argc && n_in < MAX_VARS && n_out < MAX_VARS; i++) {
        if (strcmp(argv[i], "restore") == 0) restore = 1;
        if (strncmp(argv[i], "in:", 3) == 0) {
            const char *eq = strchr(argv[i], '=');
            in_start[n_in] = eq != NULL ? strtod(eq + 1, NULL) : 0.0;
            in[n_in++] = (fmi2ValueReference)atoi(argv[i] + 3);
        }
        if (strncmp(argv[i], "out:", 4) == 0) out[n_out++] = (fmi2ValueReference)atoi(argv[i] + 4);
    }
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        fprintf(stderr, "dlopen: %s\n", dlerror());
        return 2;
    }
    LOAD(instantiate, "fmi2Instantiate");
    LOAD(setup, "fmi2SetupExperiment");
    LOAD(enter, "fmi2EnterInitializationMode");
    LOAD(exit_init, "fmi2ExitInitializationMode");
    LOAD(do_step, "fmi2DoStep");
    LOAD(set_real, "fmi2SetReal");
    LOAD(get_real, "fmi2GetReal");
    LOAD(free_instance, "fmi2FreeInstance");
    LOAD(get_state, "fmi2GetFMUstate");
    LOAD(set_state, "fmi2SetFMUstate");
    c = instantiate("bench", fmi2CoSimulation, argv[2], getenv("FMU_RESOURCES"), &cb, fmi2False,
                    fmi2False);
    if (c == NULL || setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK
        || enter(c) != fmi2OK || exit_init(c) != fmi2OK) {
        fprintf(stderr, "initialization failed\n");
        return 1;
    }
    for (size_t i = 0; i < n_in; i++) in_values[i] = in_start[i];
    if (n_in > 0 && set_real(c, in, n_in, in_values) > fmi2Warning) return 1;
    if (restore && get_state(c, &initial) != fmi2OK) return 1;
    for (long r = 0; r < rounds; r++) {
        double t0, t1, t2, step_time;
        if (restore) {
            if (set_state(c, initial) > fmi2Warning) return 1;
            t = 0.0;
        }
        t0 = now();
        for (long k = 0; k < steps; k++) {
            if (do_step(c, t, h, fmi2True) > fmi2Warning) return 1;
            t += h;
        }
        step_time = now() - t0;
        if (restore) {                                      /* not timed */
            if (set_state(c, initial) > fmi2Warning) return 1;
            t = 0.0;
        }
        t1 = now();
        for (long k = 0; k < steps; k++) {
            if (n_in > 0) in_values[0] = in_start[0] + 1e-3 * (double)(k % 7);
            if (n_in > 0 && set_real(c, in, n_in, in_values) > fmi2Warning) return 1;
            if (do_step(c, t, h, fmi2True) > fmi2Warning) return 1;
            if (n_out > 0 && get_real(c, out, n_out, out_values) > fmi2Warning) return 1;
            t += h;
        }
        t2 = now();
        if (step_time < best_step) best_step = step_time;
        if ((t2 - t1) < best_master) best_master = t2 - t1;
    }
    printf("{\"step_us\": %.6g, \"master_step_us\": %.6g, \"inputs\": %lu, \"outputs\": %lu}\n",
           1e6 * best_step / (double)steps, 1e6 * best_master / (double)steps,
           (unsigned long)n_in, (unsigned long)n_out);
    fflush(stdout);   /* pythonfmu 0.7's finalizer may crash the process at exit (README) */
    free_instance(c);
    dlclose(lib);
    return 0;
}
