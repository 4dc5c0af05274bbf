/* The variable table of one native FMU, as generated from the Python table (fmi/table.py).
 *
 * model_variables.c (generated per build by viscostring.fmi.native.codegen) defines VS_TABLE;
 * the FMI layer reads it for value references, types, setter rules, start values, range checks
 * and the wording of their messages. Nothing in it is mutable. Pure C99.
 */
#ifndef VS_TABLE_H
#define VS_TABLE_H

#include <stddef.h>
#include <stdint.h>

/* Symbols shared between the FMU's own translation units but not exported from the binary:
 * only the fmi2 functions are, so two FMUs loaded into one process never bind to each other's
 * internals. */
#if defined(__GNUC__) && !defined(_WIN32) && !defined(__CYGWIN__)
#define VS_INTERNAL __attribute__((visibility("hidden")))
#else
#define VS_INTERNAL
#endif

typedef enum { VS_REAL = 0, VS_INTEGER = 1, VS_BOOLEAN = 2 } vs_type;

typedef enum {
    VS_PARAMETER = 0,
    VS_CALCULATED_PARAMETER = 1,
    VS_INPUT = 2,
    VS_OUTPUT = 3,
    VS_LOCAL = 4
} vs_causality;

typedef enum {
    VS_CONSTANT = 0,
    VS_FIXED = 1,
    VS_TUNABLE = 2,
    VS_DISCRETE = 3,
    VS_CONTINUOUS = 4
} vs_variability;

/* One FMI ScalarVariable; its value reference is its index in VS_TABLE.variables. */
typedef struct {
    const char *name;          /* FMI name, e.g. "rpm" or "f[2]" */
    vs_type type;
    vs_causality causality;
    vs_variability variability;
    double start;              /* start value (NaN for outputs without one) */
    int has_min, min_open;     /* allowed range, as table.Variable: open or closed bounds */
    double min;
    int has_max, max_open;
    double max;
    const int32_t *choices;    /* allowed Integer values (NULL: any in range) */
    size_t n_choices;
    const char *unit_suffix;   /* " N", " rev/min", or "" (no unit or "1") */
    const char *range_text;    /* table.Variable.range_text(), e.g. "finite, (0, inf)" */
} vs_variable;

typedef struct {
    const char *model_identifier;
    const char *guid;
    uint64_t layout_hash;      /* hash of names, types, causalities and value references */
    size_t n_variables;
    const vs_variable *variables;
} vs_table;

VS_INTERNAL extern const vs_table VS_TABLE;

#endif /* VS_TABLE_H */
