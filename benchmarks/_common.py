"""Shared helpers of the benchmark scripts: repeat-and-take-the-best timing, peak memory."""

import time
import tracemalloc


def best_time(fn, repeats=3):
    """Smallest wall time of ``repeats`` calls of fn() (the machine is shared: the minimum is the
    least disturbed measurement), and the last return value."""
    best, out = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def peak_memory(fn):
    """Peak traced allocation (bytes) during fn(), numpy buffers included."""
    tracemalloc.start()
    tracemalloc.reset_peak()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def best_times_interleaved(fns, rounds=3):
    """Smallest wall time of each of ``fns`` over ``rounds`` rounds that call them in turn (the
    load of the shared machine then affects all alike), and the last return values."""
    best, out = [float("inf")] * len(fns), [None] * len(fns)
    for _ in range(rounds):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            out[i] = fn()
            best[i] = min(best[i], time.perf_counter() - t0)
    return best, out
