/* A fixed-step co-simulation host in C for timing a system of FMUs (no Python in the loop):
 * the coupling of the project's master (viscostring.cosim.master, Gauss-Seidel) without its
 * interpreter. Reads a system from a text file, loads each FMU binary with dlopen, sets the
 * start values, exchanges outputs -> inputs until consistent in initialization mode, then runs
 * ROUNDS rounds of STEPS communication steps of size H, continuing in time, and prints the best
 * round as microseconds per system step. Per step and component, in file order: set its inputs
 * (one fmi2SetReal), fmi2DoStep, get its connected outputs (one fmi2GetReal), as the master does.
 *
 *   cosim_driver SYSTEM_FILE H STEPS ROUNDS
 *
 * SYSTEM_FILE, one item per line (value references already resolved):
 *   fmu NAME LIBRARY GUID RESOURCE_URI|-      a component, in stepping order
 *   real COMPONENT VR VALUE                  a Real start value
 *   integer COMPONENT VR VALUE               an Integer start value
 *   link FROM_COMPONENT VR TO_COMPONENT VR   an output -> input connection
 * Components are numbered by their fmu lines from 0. fmi2Warning counts as success.
 * Output: one JSON line {"step_us": ..., "steps": ..., "components": n}. POSIX + C99.
 */
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bench_clock.h"
#include "fmi2Functions.h"

#define MAX_FMUS 8
#define MAX_LINKS 64
#define MAX_STARTS 256
#define INIT_PASSES 4

typedef struct {
    char name[64];
    void *lib;
    fmi2Component c;
    fmi2DoStepTYPE *do_step;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2ValueReference in[MAX_LINKS], out[MAX_LINKS];
    int in_link[MAX_LINKS], out_link[MAX_LINKS];   /* link index of each input / output */
    fmi2Real in_values[MAX_LINKS], out_values[MAX_LINKS];
    size_t n_in, n_out;
} component;

typedef struct {
    int from, to;
    fmi2ValueReference from_vr, to_vr;
    double value;   /* last value read from the source */
} link;

static component fmus[MAX_FMUS];
static link links[MAX_LINKS];
static int n_fmus = 0, n_links = 0;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env, (void)category;
    if (status > fmi2Warning) fprintf(stderr, "[%s] status %d: %s\n", name, (int)status, message);
}

static int fail(const char *what, const char *detail) {
    fprintf(stderr, "cosim_driver: %s %s\n", what, detail);
    return 0;
}

static int find(const char *name) {
    for (int i = 0; i < n_fmus; i++)
        if (strcmp(fmus[i].name, name) == 0) return i;
    return -1;
}

static void *symbol(void *lib, const char *name) {
    void *p = dlsym(lib, name);
    if (p == NULL) fprintf(stderr, "cosim_driver: missing %s\n", name);
    return p;
}

/* Instantiate a component and set up its experiment (start values follow). */
static int load(component *f, const char *library, const char *guid, const char *resources) {
    static const fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2InstantiateTYPE *instantiate;
    fmi2SetupExperimentTYPE *setup;
    f->lib = dlopen(library, RTLD_NOW | RTLD_LOCAL);
    if (f->lib == NULL) return fail("dlopen", dlerror());
    *(void **)&instantiate = symbol(f->lib, "fmi2Instantiate");
    *(void **)&setup = symbol(f->lib, "fmi2SetupExperiment");
    *(void **)&f->do_step = symbol(f->lib, "fmi2DoStep");
    *(void **)&f->set_real = symbol(f->lib, "fmi2SetReal");
    *(void **)&f->get_real = symbol(f->lib, "fmi2GetReal");
    if (!instantiate || !setup || !f->do_step || !f->set_real || !f->get_real) return 0;
    f->c = instantiate(f->name, fmi2CoSimulation, guid, strcmp(resources, "-") ? resources : NULL,
                       &cb, fmi2False, fmi2True);
    if (f->c == NULL) return fail("fmi2Instantiate failed for", f->name);
    if (setup(f->c, fmi2False, 0.0, 0.0, fmi2False, 0.0) > fmi2Warning)
        return fail("fmi2SetupExperiment failed for", f->name);
    return 1;
}

static int read_system(const char *path) {
    char line[2048], a[512], b[512], c[512], d[512];
    FILE *in = fopen(path, "r");
    if (in == NULL) return fail("cannot open", path);
    while (fgets(line, sizeof line, in) != NULL) {
        if (sscanf(line, "fmu %63s %511s %511s %511s", a, b, c, d) == 4) {
            if (n_fmus == MAX_FMUS) return fail("too many components at", a);
            strcpy(fmus[n_fmus].name, a);
            if (!load(&fmus[n_fmus], b, c, d)) return 0;
            n_fmus++;
        } else if (sscanf(line, "real %511s %511s %511s", a, b, c) == 3
                   || sscanf(line, "integer %511s %511s %511s", a, b, c) == 3) {
            int i = find(a);
            fmi2ValueReference vr = (fmi2ValueReference)strtoul(b, NULL, 10);
            fmi2Status status;
            if (i < 0) return fail("unknown component", a);
            if (line[0] == 'r') {
                fmi2Real x = strtod(c, NULL);
                status = fmus[i].set_real(fmus[i].c, &vr, 1, &x);
            } else {
                fmi2SetIntegerTYPE *set_integer;
                fmi2Integer x = (fmi2Integer)strtol(c, NULL, 10);
                *(void **)&set_integer = symbol(fmus[i].lib, "fmi2SetInteger");
                status = set_integer ? set_integer(fmus[i].c, &vr, 1, &x) : fmi2Error;
            }
            if (status > fmi2Warning) return fail("start value refused:", line);
        } else if (sscanf(line, "link %511s %511s %511s %511s", a, b, c, d) == 4) {
            link *l = &links[n_links];
            if (n_links == MAX_LINKS) return fail("too many links at", line);
            l->from = find(a);
            l->to = find(c);
            if (l->from < 0 || l->to < 0) return fail("unknown component in", line);
            l->from_vr = (fmi2ValueReference)strtoul(b, NULL, 10);
            l->to_vr = (fmi2ValueReference)strtoul(d, NULL, 10);
            fmus[l->to].in_link[fmus[l->to].n_in] = n_links;
            fmus[l->to].in[fmus[l->to].n_in++] = l->to_vr;
            fmus[l->from].out_link[fmus[l->from].n_out] = n_links;
            fmus[l->from].out[fmus[l->from].n_out++] = l->from_vr;
            n_links++;
        }
    }
    fclose(in);
    return n_fmus > 0;
}

static int read_outputs(component *f) {
    if (f->n_out == 0) return 1;
    if (f->get_real(f->c, f->out, f->n_out, f->out_values) > fmi2Warning) return 0;
    for (size_t k = 0; k < f->n_out; k++) links[f->out_link[k]].value = f->out_values[k];
    return 1;
}

static int write_inputs(component *f) {
    if (f->n_in == 0) return 1;
    for (size_t k = 0; k < f->n_in; k++) f->in_values[k] = links[f->in_link[k]].value;
    return f->set_real(f->c, f->in, f->n_in, f->in_values) <= fmi2Warning;
}

/* The master's initialization: into initialization mode (start values are set), exchange
 * until the inputs settle, then leave the mode. */
static int initialize(void) {
    for (int i = 0; i < n_fmus; i++) {
        fmi2EnterInitializationModeTYPE *enter;
        *(void **)&enter = symbol(fmus[i].lib, "fmi2EnterInitializationMode");
        if (enter == NULL || enter(fmus[i].c) > fmi2Warning)
            return fail("fmi2EnterInitializationMode failed for", fmus[i].name);
    }
    for (int pass = 0; pass < INIT_PASSES; pass++) {
        for (int i = 0; i < n_fmus; i++)
            if (!read_outputs(&fmus[i])) return fail("fmi2GetReal failed for", fmus[i].name);
        for (int i = 0; i < n_fmus; i++)
            if (!write_inputs(&fmus[i])) return fail("fmi2SetReal failed for", fmus[i].name);
    }
    for (int i = 0; i < n_fmus; i++) {
        fmi2ExitInitializationModeTYPE *exit_init;
        *(void **)&exit_init = symbol(fmus[i].lib, "fmi2ExitInitializationMode");
        if (exit_init == NULL || exit_init(fmus[i].c) > fmi2Warning)
            return fail("fmi2ExitInitializationMode failed for", fmus[i].name);
    }
    for (int i = 0; i < n_fmus; i++)
        if (!read_outputs(&fmus[i])) return 0;
    return 1;
}

static int step(double t, double h) {
    for (int i = 0; i < n_fmus; i++) {
        component *f = &fmus[i];
        if (!write_inputs(f) || f->do_step(f->c, t, h, fmi2True) > fmi2Warning || !read_outputs(f))
            return fail("the step failed for", f->name);
    }
    return 1;
}

int main(int argc, char **argv) {
    double h, t = 0.0, best = HUGE_VAL;
    long steps, rounds, k = 0;
    if (argc != 5) {
        fprintf(stderr, "usage: %s SYSTEM_FILE H STEPS ROUNDS\n", argv[0]);
        return 2;
    }
    h = strtod(argv[2], NULL);
    steps = strtol(argv[3], NULL, 10);
    rounds = strtol(argv[4], NULL, 10);
    if (!read_system(argv[1]) || !initialize()) return 1;
    for (long r = 0; r < rounds; r++) {
        double t0 = now();
        for (long s = 0; s < steps; s++, k++) {
            t = (double)k * h;   /* the master's grid points, no accumulated round-off */
            if (!step(t, h)) return 1;
        }
        t0 = now() - t0;
        if (t0 < best) best = t0;
    }
    printf("{\"step_us\": %.6g, \"steps\": %ld, \"components\": %d}\n",
           1e6 * best / (double)steps, k, n_fmus);
    fflush(stdout);   /* pythonfmu 0.7's finalizer may crash the process at exit (README) */
    for (int i = 0; i < n_fmus; i++) {
        fmi2FreeInstanceTYPE *free_instance;
        *(void **)&free_instance = symbol(fmus[i].lib, "fmi2FreeInstance");
        if (free_instance != NULL) free_instance(fmus[i].c);
    }
    return 0;
}
