/* The clock of the timing drivers: the wall clock, or with BENCH_CLOCK=cpu the CPU time of the
 * process (all its threads), which is what the work costs when other jobs share the machine.
 * POSIX + C99. */
#ifndef BENCH_CLOCK_H
#define BENCH_CLOCK_H

#include <stdlib.h>
#include <string.h>
#include <time.h>

static double now(void) {
    static const char *mode = NULL;
    struct timespec ts;
    if (mode == NULL) mode = getenv("BENCH_CLOCK") != NULL ? getenv("BENCH_CLOCK") : "wall";
    clock_gettime(strcmp(mode, "cpu") == 0 ? CLOCK_PROCESS_CPUTIME_ID : CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

#endif /* BENCH_CLOCK_H */
