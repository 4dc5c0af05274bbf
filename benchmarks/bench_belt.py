"""Belt-drive co-simulation benchmark, measured in one run:

1. wall time per simulated second of the default belt-drive system (models/belt_drive.ssp as
   written: drive + tight + slack span, communication step 2e-4 s, span step 1e-4 s) through the
   project's fmpy master and under libcosim (``cosim.libcosim``), each timed after
   initialization, best of several runs, for the span FMUs built without the compiled kernel
   (``--kernel no``: the "before") and with it (the default), beside the host floor: the same
   hosts stepping three FMUs that do nothing, with the same variables;
2. sweep throughput (``--sweep``): engine-speed points serially and on a 2-worker LocalCluster
   (target: >= 1.6x on a 2-core machine), with and without the cluster start-up.

    python benchmarks/bench_belt.py [--t-end 0.5] [--runs 3] [--sweep --points 12 --workers 2]

Builds every FMU and SSP it needs into a temporary folder (``build_fmu.py``); ``--ssp`` names the
system of the sweep (default: the kernel build). Prints the load average, since other work on the
machine lowers the parallel speed-up.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "fmu_src"))

from viscostring.cosim import Master, read_ssp  # noqa: E402
from viscostring.studies.belt import (DEFAULT_STEP, BeltStudyConfig, resonance_sweep,  # noqa: E402
                                      write_belt_ssp)

RPM = 4632.0   # the sweep's warm-up point: the default band centre

#: A pythonfmu slave with the variables of another FMU (names, types, causalities, variabilities,
#: start values) whose doStep does nothing: the host floor of that FMU.
_TWIN_SLAVE = textwrap.dedent('''
    """Host floor: the variables of {model}, a doStep that does nothing."""
    from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real

    VARIABLES = {variables!r}


    class {name}(Fmi2Slave):
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            for var, kind, causality, variability, start in VARIABLES:
                setattr(self, var, start)
                cls = Real if kind == "Real" else Integer
                self.register_variable(cls(var, causality=Fmi2Causality[causality],
                                           variability=Fmi2Variability[variability]))

        def do_step(self, current_time, step_size):
            return True
''')


def build_twin(folder: Path, fmu: Path, name: str) -> Path:
    """An FMU with the variables of ``fmu`` that does nothing (pythonfmu's builder, in a subprocess)."""
    from fmpy import read_model_description
    md = read_model_description(str(fmu), validate=False)
    variables = [(v.name, v.type, v.causality, v.variability,
                  (float if v.type == "Real" else int)(v.start) if v.start is not None else
                  (0.0 if v.type == "Real" else 0)) for v in md.modelVariables]
    script = folder / f"viscostring_bench_{name.lower()}_slave.py"
    script.write_text(_TWIN_SLAVE.format(model=md.modelName, name=name, variables=variables))
    subprocess.run([sys.executable, "-c", "import sys; from pythonfmu.builder import FmuBuilder; "
                    "FmuBuilder.build_FMU(sys.argv[1], dest=sys.argv[2])", str(script), str(folder)],
                   check=True, capture_output=True)
    return folder / f"{name}.fmu"


def build_systems(folder: Path) -> dict[str, Path]:
    """The belt SSP three times: spans without the kernel, with it, and the do-nothing twins."""
    def build(*args) -> Path:
        out = folder / f"{'_'.join(a.strip('-') for a in args)}.fmu"
        proc = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), *args, "--output", str(out)],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise SystemExit(f"build_fmu.py {' '.join(args)} failed:\n{proc.stderr}")
        return out

    drive = build("--model", "BeltDrive")
    spans = {"numpy": build("--model", "ViscoelasticString", "--kernel", "no"),
             "kernel": build("--model", "ViscoelasticString", "--kernel", "yes")}
    twins = (build_twin(folder, spans["kernel"], "StringTwin"), build_twin(folder, drive, "DriveTwin"))
    systems = {label: write_belt_ssp(folder / f"belt_{label}.ssp", span, drive) for label, span in spans.items()}
    systems["floor"] = write_belt_ssp(folder / "belt_floor.ssp", *twins)
    return systems


def master_wall(ssp: Path, t_end: float) -> float:
    """Wall seconds per simulated second through the project's master, after initialization."""
    spec = read_ssp(ssp)
    with Master(spec) as master:
        master.initialize(stop_time=t_end)
        t0 = time.perf_counter()
        master.run(t_end, spec.step)
        return (time.perf_counter() - t0) / t_end


def libcosim_wall(ssp: Path, t_end: float) -> float:
    """Wall seconds per simulated second under libcosim, after its first (initializing) step."""
    from viscostring.cosim.libcosim import run_ssp
    res = run_ssp(ssp, t_end, DEFAULT_STEP, log_level="error")
    return res.wall_after_init / (t_end - DEFAULT_STEP)


def per_simulated_second(systems: dict, t_end: float, runs: int) -> dict:
    """Best of ``runs`` (interleaved) wall seconds per simulated second, per (host, system)."""
    hosts = {"fmpy master": master_wall, "libcosim": libcosim_wall}
    best = {(h, s): math.inf for h in hosts for s in systems}
    for _ in range(runs):
        for host, fn in hosts.items():
            for label, ssp in systems.items():
                best[host, label] = min(best[host, label], fn(ssp, t_end))
    return best


def report_per_second(best: dict, t_end: float, runs: int) -> None:
    print(f"belt-drive system as written (communication step {DEFAULT_STEP:g} s), {t_end:g} s "
          f"simulated, timed after initialization, best of {runs} interleaved runs:")
    print(f"  {'host':<12} {'floor [s/s]':>12} {'numpy [s/s]':>12} {'kernel [s/s]':>13} "
          f"{'numpy/kernel':>13} {'kernel/floor':>13} {'x real time':>12}")
    for host in ("fmpy master", "libcosim"):
        floor, before, after = (best[host, s] for s in ("floor", "numpy", "kernel"))
        print(f"  {host:<12} {floor:12.3f} {before:12.3f} {after:13.3f} {before / after:12.1f}x "
              f"{after / floor:12.1f}x {1 / after:11.2f}x")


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
    p.add_argument("--t-end", type=float, default=0.5, help="simulated seconds per timed run (default 0.5)")
    p.add_argument("--runs", type=int, default=3, help="timed runs per host and system, best kept (default 3)")
    p.add_argument("--sweep", action="store_true", help="also the sweep throughput (serial vs Dask)")
    p.add_argument("--points", type=int, default=12, help="sweep points (default 12)")
    p.add_argument("--sweep-t-end", type=float, default=1.0, help="simulated seconds per sweep point (default 1)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--ssp", type=Path, help="system of the sweep (default: the kernel build made here)")
    args = p.parse_args(argv)
    logging.disable(logging.WARNING)
    print(f"machine: {os.cpu_count()} cores, load average before {os.getloadavg()}")
    with tempfile.TemporaryDirectory(prefix="bench_belt_") as tmp:
        systems = build_systems(Path(tmp))
        report_per_second(per_simulated_second(systems, args.t_end, args.runs), args.t_end, args.runs)
        same = True
        if args.sweep:
            args.ssp = args.ssp or systems["kernel"]
            same = sweep(args)
    print(f"load average after {os.getloadavg()}")
    sys.stdout.flush()
    os._exit(0 if same else 1)      # past pythonfmu 0.7's library finalizer (README, known limitations)


def sweep(args) -> bool:
    """Serial and Dask sweep of the same points; True when both tables are identical."""
    cfg = BeltStudyConfig(t_end=args.sweep_t_end)
    rpms = [3000.0 + 2000.0 * k / (args.points - 1) for k in range(args.points)]
    with tempfile.TemporaryDirectory() as tmp:
        t0, c0 = time.perf_counter(), time.process_time()
        serial = resonance_sweep(args.ssp, cfg, rpms, Path(tmp) / "serial.csv", scheduler="serial",
                                 progress=False)
        t_serial, cpu_serial = time.perf_counter() - t0, time.process_time() - c0
        par = _timed_dask_sweep(args, cfg, rpms, Path(tmp) / "dask.csv")
    same = [{k: v for k, v in r.items() if k not in ("wall_s", "worker")} for r in serial.rows] == \
           [{k: v for k, v in r.items() if k not in ("wall_s", "worker")} for r in par.rows]
    print(f"sweep of {args.points} points x {args.sweep_t_end:g} s simulated:")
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
    return same


if __name__ == "__main__":
    sys.exit(main())
