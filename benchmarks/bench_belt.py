"""Belt-drive co-simulation benchmark, measured in one run:

1. wall time per simulated second of the three-FMU system (drive + tight + slack span) at the
   default communication step, against the same run with the span FMUs' automatic internal step;
2. sweep throughput: the same engine-speed points serially and on a 2-worker LocalCluster
   (target: >= 1.6x on a 2-core machine), with and without the cluster start-up.

    /work/venv/bin/python benchmarks/bench_belt.py [--points 12] [--t-end 1.0] [--workers 2]

Uses models/belt_drive.ssp (``python build_fmu.py``). Prints the load average, since other work
on the machine lowers the parallel speed-up.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "fmu_src"))

from viscostring.studies.belt import (DEFAULT_STEP, BeltStudyConfig, resonance_sweep,  # noqa: E402
                                    run_belt)

RPM = 4632.0   # the default band centre: the span grows, the solver is not idle


def per_simulated_second(ssp: Path, t_end: float, span_max_step: float | None) -> tuple[float, float]:
    """(wall seconds per simulated second, set-up seconds) at the default communication step."""
    kw = {} if span_max_step is None else {"span_max_step": span_max_step}
    t0 = time.perf_counter()
    run_belt(ssp, BeltStudyConfig(t_end=20 * DEFAULT_STEP, **kw), RPM)
    setup = time.perf_counter() - t0
    t0 = time.perf_counter()
    run_belt(ssp, BeltStudyConfig(t_end=t_end, **kw), RPM)
    wall = time.perf_counter() - t0
    return (wall - setup) / t_end, setup


def _warm_up(ssp_bytes: bytes, config: dict) -> float:
    """Import everything and load the FMUs once in a worker (a long sweep amortizes this)."""
    from viscostring.studies.belt import sweep_point
    t0 = time.perf_counter()
    sweep_point({"rpm": RPM}, ssp_bytes, config)
    return time.perf_counter() - t0


def _timed_dask_sweep(args, cfg, rpms, path):
    """The sweep on a fresh LocalCluster configured as the studies' TaskRunner configures its own (no Dask
    profiler): start-up and worker warm-up timed separately, and the workers' CPU time."""
    import dask
    from distributed import Client, LocalCluster
    t0 = time.perf_counter()
    with dask.config.set({"distributed.worker.profile.enabled": False}), \
            LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                         dashboard_address=None, silence_logs=50) as cluster, Client(cluster) as client:
        t_up = time.perf_counter() - t0
        tiny = BeltStudyConfig(t_end=10 * DEFAULT_STEP).to_dict()
        client.run(_warm_up, args.ssp.read_bytes(), tiny)
        t_warm = time.perf_counter() - t0 - t_up
        before = client.run(time.process_time)
        report = resonance_sweep(args.ssp, cfg, rpms, path, scheduler=client, progress=False)
        after = client.run(time.process_time)
    report.wall_time = time.perf_counter() - t0
    report.startup_time, report.warmup_time = t_up, t_warm
    report.worker_cpu = sum(after[w] - before.get(w, 0.0) for w in after)
    return report


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--points", type=int, default=12, help="sweep points (default 12)")
    p.add_argument("--t-end", type=float, default=1.0, help="simulated seconds per point (default 1)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--ssp", type=Path, default=ROOT / "models" / "belt_drive.ssp")
    args = p.parse_args(argv)
    if not args.ssp.is_file():
        print(f"{args.ssp} not found: run `python build_fmu.py` first", file=sys.stderr)
        return 2
    logging.disable(logging.WARNING)
    print(f"machine: {os.cpu_count()} cores, load average before {os.getloadavg()}")

    wall_default, setup = per_simulated_second(args.ssp, 1.0, None)
    wall_auto, _ = per_simulated_second(args.ssp, 0.25, 0.0)
    print(f"three-FMU system, communication step {DEFAULT_STEP:g} s, {RPM:g} rpm:")
    print(f"  {wall_default:.2f} s wall per simulated second (span step 1e-4 s; set-up {setup:.2f} s per run)")
    print(f"  {wall_auto:.2f} s wall per simulated second with the span FMUs' automatic step "
          f"(ratio {wall_auto / wall_default:.2f}x)")

    cfg = BeltStudyConfig(t_end=args.t_end)
    rpms = [3000.0 + 2000.0 * k / (args.points - 1) for k in range(args.points)]
    with tempfile.TemporaryDirectory() as tmp:
        t0, c0 = time.perf_counter(), time.process_time()
        serial = resonance_sweep(args.ssp, cfg, rpms, Path(tmp) / "serial.csv", scheduler="serial",
                                 progress=False)
        t_serial, cpu_serial = time.perf_counter() - t0, time.process_time() - c0
        par = _timed_dask_sweep(args, cfg, rpms, Path(tmp) / "dask.csv")
    same = [{k: v for k, v in r.items() if k not in ("wall_s", "worker")} for r in serial.rows] == \
           [{k: v for k, v in r.items() if k not in ("wall_s", "worker")} for r in par.rows]
    print(f"sweep of {args.points} points x {args.t_end:g} s simulated:")
    print(f"  serial                 {t_serial:7.1f} s  ({args.points / t_serial:.3f} points/s)")
    print(f"  LocalCluster x{par.n_workers}        {par.wall_time:7.1f} s  incl. cluster start-up "
          f"({par.startup_time:.1f} s) and worker warm-up ({par.warmup_time:.1f} s) "
          f"-> speed-up {t_serial / par.wall_time:.2f}x")
    print(f"                         {par.compute_time:7.1f} s  warm workers, from first submission "
          f"-> speed-up {t_serial / par.compute_time:.2f}x (target >= 1.6x)")
    print(f"  tables identical: {same}")
    cpu_par = par.worker_cpu
    print(f"  CPU seconds: serial {cpu_serial:.1f} in {t_serial:.1f} s wall "
          f"({cpu_serial / t_serial:.0%} of a core); workers {cpu_par:.1f} in {par.compute_time:.1f} s "
          f"({cpu_par / par.compute_time / par.n_workers:.0%} of {par.n_workers} cores)")
    print(f"  speed-up if every process had a core to itself (workers x serial CPU / worker CPU): "
          f"{par.n_workers * cpu_serial / cpu_par:.2f}x")
    print(f"load average after {os.getloadavg()}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
