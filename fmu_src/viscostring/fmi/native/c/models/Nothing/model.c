/* The Nothing model: one input, one output y = u, and a doStep that does nothing. Built with the
 * same FMI layer as the real models, it measures what the layer and the host cost per call (the
 * floor of the native benchmarks). Pure C99.
 */
#include "model_variables.h"
#include "vs_model.h"

static vs_fmu_status configure(vs_ctx *ctx, void *data, const double *values, double start_time) {
    (void)ctx, (void)data, (void)values, (void)start_time;
    return VS_FMU_OK;
}

static vs_fmu_status step(vs_ctx *ctx, void *data, const double *values, double t, double h) {
    (void)ctx, (void)data, (void)values, (void)t, (void)h;
    return VS_FMU_OK;
}

static void outputs(const void *data, double *values) {
    (void)data;
    values[VS_VR_y] = values[VS_VR_u];
}

static size_t state_size(const void *data) {
    (void)data;
    return 0;
}

static void save_state(const void *data, double *state) { (void)data, (void)state; }

static vs_fmu_status load_state(vs_ctx *ctx, void *data, const double *state) {
    (void)ctx, (void)data, (void)state;
    return VS_FMU_OK;
}

const vs_fmu_model VS_MODEL = {1u, 0, configure, NULL, step, outputs, state_size, save_state,
                           load_state, NULL, NULL};
