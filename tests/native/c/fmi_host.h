/* A minimal FMI 2.0 host for the test drivers: loads an FMU binary with dlopen, resolves every
 * co-simulation function, and provides callbacks that record log messages per instance and
 * count the FMU's allocations (so a driver can check that everything was freed).
 * POSIX + C99 (the drivers are the host, so they may use globals; the FMU may not).
 */
#ifndef FMI_HOST_H
#define FMI_HOST_H

#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

typedef struct {
    void *handle;
    fmi2GetTypesPlatformTYPE *GetTypesPlatform;
    fmi2GetVersionTYPE *GetVersion;
    fmi2SetDebugLoggingTYPE *SetDebugLogging;
    fmi2InstantiateTYPE *Instantiate;
    fmi2FreeInstanceTYPE *FreeInstance;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInitializationMode;
    fmi2ExitInitializationModeTYPE *ExitInitializationMode;
    fmi2TerminateTYPE *Terminate;
    fmi2ResetTYPE *Reset;
    fmi2GetRealTYPE *GetReal;
    fmi2GetIntegerTYPE *GetInteger;
    fmi2GetBooleanTYPE *GetBoolean;
    fmi2GetStringTYPE *GetString;
    fmi2SetRealTYPE *SetReal;
    fmi2SetIntegerTYPE *SetInteger;
    fmi2SetBooleanTYPE *SetBoolean;
    fmi2SetStringTYPE *SetString;
    fmi2GetFMUstateTYPE *GetFMUstate;
    fmi2SetFMUstateTYPE *SetFMUstate;
    fmi2FreeFMUstateTYPE *FreeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *SerializedFMUstateSize;
    fmi2SerializeFMUstateTYPE *SerializeFMUstate;
    fmi2DeSerializeFMUstateTYPE *DeSerializeFMUstate;
    fmi2GetDirectionalDerivativeTYPE *GetDirectionalDerivative;
    fmi2SetRealInputDerivativesTYPE *SetRealInputDerivatives;
    fmi2GetRealOutputDerivativesTYPE *GetRealOutputDerivatives;
    fmi2DoStepTYPE *DoStep;
    fmi2CancelStepTYPE *CancelStep;
    fmi2GetStatusTYPE *GetStatus;
    fmi2GetRealStatusTYPE *GetRealStatus;
    fmi2GetIntegerStatusTYPE *GetIntegerStatus;
    fmi2GetBooleanStatusTYPE *GetBooleanStatus;
    fmi2GetStringStatusTYPE *GetStringStatus;
} fmu_api;

/* Messages logged for one instance (the logger's componentEnvironment). */
typedef struct {
    int count;
    int by_status[5];
    char last[1200];
    int last_status;
} fmu_log;

static pthread_mutex_t host_lock = PTHREAD_MUTEX_INITIALIZER;
static long host_live_allocations = 0;
static long host_total_allocations = 0;

static void *host_allocate(size_t n, size_t size) {
    void *p = calloc(n, size);
    if (p != NULL) {
        pthread_mutex_lock(&host_lock);
        host_live_allocations++;
        host_total_allocations++;
        pthread_mutex_unlock(&host_lock);
    }
    return p;
}

static void host_free(void *p) {
    if (p == NULL) return;
    pthread_mutex_lock(&host_lock);
    host_live_allocations--;
    pthread_mutex_unlock(&host_lock);
    free(p);
}

static void host_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                        fmi2String category, fmi2String message, ...) {
    fmu_log *log = (fmu_log *)env;
    va_list args;
    (void)name;
    (void)category;
    if (log == NULL) return;
    va_start(args, message);
    vsnprintf(log->last, sizeof log->last, message, args);   /* the FMU escapes '%' */
    va_end(args);
    log->count++;
    if ((int)status >= 0 && (int)status < 5) log->by_status[status]++;
    log->last_status = (int)status;
    if (getenv("FMI_HOST_ECHO") != NULL) fprintf(stderr, "[%s] %d %s\n", name, (int)status, log->last);
}

static fmi2CallbackFunctions host_callbacks(fmu_log *log) {
    fmi2CallbackFunctions cb;
    cb.logger = host_logger;
    cb.allocateMemory = host_allocate;
    cb.freeMemory = host_free;
    cb.stepFinished = NULL;
    cb.componentEnvironment = log;
    return cb;
}

#define HOST_LOAD(api, name)                                                        \
    do {                                                                            \
        *(void **)(&(api)->name) = dlsym((api)->handle, "fmi2" #name);              \
        if ((api)->name == NULL) {                                                  \
            fprintf(stderr, "missing symbol fmi2" #name "\n");                      \
            return 0;                                                               \
        }                                                                           \
    } while (0)

/* 1 if every FMI 2.0 co-simulation function was found in the library at path. */
static int fmu_load(fmu_api *api, const char *path) {
    memset(api, 0, sizeof *api);
    api->handle = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (api->handle == NULL) {
        fprintf(stderr, "dlopen(%s): %s\n", path, dlerror());
        return 0;
    }
    HOST_LOAD(api, GetTypesPlatform);
    HOST_LOAD(api, GetVersion);
    HOST_LOAD(api, SetDebugLogging);
    HOST_LOAD(api, Instantiate);
    HOST_LOAD(api, FreeInstance);
    HOST_LOAD(api, SetupExperiment);
    HOST_LOAD(api, EnterInitializationMode);
    HOST_LOAD(api, ExitInitializationMode);
    HOST_LOAD(api, Terminate);
    HOST_LOAD(api, Reset);
    HOST_LOAD(api, GetReal);
    HOST_LOAD(api, GetInteger);
    HOST_LOAD(api, GetBoolean);
    HOST_LOAD(api, GetString);
    HOST_LOAD(api, SetReal);
    HOST_LOAD(api, SetInteger);
    HOST_LOAD(api, SetBoolean);
    HOST_LOAD(api, SetString);
    HOST_LOAD(api, GetFMUstate);
    HOST_LOAD(api, SetFMUstate);
    HOST_LOAD(api, FreeFMUstate);
    HOST_LOAD(api, SerializedFMUstateSize);
    HOST_LOAD(api, SerializeFMUstate);
    HOST_LOAD(api, DeSerializeFMUstate);
    HOST_LOAD(api, GetDirectionalDerivative);
    HOST_LOAD(api, SetRealInputDerivatives);
    HOST_LOAD(api, GetRealOutputDerivatives);
    HOST_LOAD(api, DoStep);
    HOST_LOAD(api, CancelStep);
    HOST_LOAD(api, GetStatus);
    HOST_LOAD(api, GetRealStatus);
    HOST_LOAD(api, GetIntegerStatus);
    HOST_LOAD(api, GetBooleanStatus);
    HOST_LOAD(api, GetStringStatus);
    return 1;
}

#endif /* FMI_HOST_H */
