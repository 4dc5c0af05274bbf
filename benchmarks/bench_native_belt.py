"""The belt-drive system on native against pythonfmu FMUs, timed after initialization.

Both SSPs are built as ``build_fmu.py`` builds them (models/belt_drive.ssp and
models/native/belt_drive.ssp: the same system, the same parameters), into a temporary folder.
Each host also steps a system of three Nothing FMUs wired like the belt (one setReal, doStep and
getReal per component and step, as for the belt): that floor is what the host itself costs.

1. A C host (benchmarks/native/cosim_driver.c: the project master's Gauss-Seidel coupling with
   no interpreter): microseconds per system step and the real-time factor h / step time (goal
   for the native FMUs: at least 20x faster than real time at h = 1e-4 s).
2. libcosim (``cosim.libcosim.run_ssp``; goal: the native system at least 10x faster than the
   pythonfmu one).
3. The project's own master (``cosim.Master``, fmpy from Python).
4. ``--sweep``: the belt study's resonance sweep (serial runner, the study's defaults: 2 s per
   point) over a reduced grid on both SSPs: wall time of each, and the two tables compared
   (identical apart from the timing columns).

The spans run at 4632 rpm (inside the tight span's band: they grow) with the study's span step
1e-4 s and again with their automatic step. Best of ``--rounds`` rounds; the load average of the
shared machine is printed.

    python benchmarks/bench_native_belt.py                  (about two minutes)
    python benchmarks/bench_native_belt.py --sweep          (adds the sweep, a few minutes more)
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import tempfile
import time
import zipfile
from pathlib import Path
from xml.etree import ElementTree

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "fmu_src"))

from bench_native import _run, build_driver, clock_environment, pythonfmu_environment  # noqa: E402
from viscostring.cosim import (ComponentSpec, ConnectionSpec, Master, SystemSpec,  # noqa: E402
                               read_ssp, write_ssp)
from viscostring.studies.belt import BeltStudyConfig, resonance_sweep  # noqa: E402

RPM = 4632.0
#: Communication steps [s]: the issue's 1e-4 s and the study's default 2e-4 s.
STEPS = (1e-4, 2e-4)
#: The study's span step (the SSP's max_step) and the spans' automatic step.
SPAN_STEPS = {"span step 1e-4 s": None, "automatic span step": 0.0}
#: System steps per timed round: native, pythonfmu.
ROUND_STEPS = {"native": 2000, "pythonfmu": 200, "Nothing": 2000}


def build_systems(folder: Path) -> dict[str, Path]:
    """{"pythonfmu": ssp, "native": ssp, "Nothing": ssp}, built as build_fmu.py builds them."""
    _run([sys.executable, str(ROOT / "build_fmu.py"), "--dir", str(folder)], cwd=ROOT)
    _run([sys.executable, str(ROOT / "build_fmu.py"), "--backend", "native", "--dir",
          str(folder)], cwd=ROOT)
    nothing = folder / "Nothing.fmu"
    _run([sys.executable, "-m", "viscostring.fmi.native.build", "Nothing", str(nothing)], cwd=ROOT)
    return {"pythonfmu": folder / "belt_drive.ssp", "native": folder / "native" / "belt_drive.ssp",
            "Nothing": write_ssp(nothing_system(), folder / "nothing.ssp",
                                 {"resources/Nothing.fmu": nothing})}


def nothing_system() -> SystemSpec:
    """Three Nothing FMUs named and wired like the belt (drive -> spans, a span -> drive)."""
    comps = [ComponentSpec(name, "resources/Nothing.fmu", {}) for name in ("tight", "slack", "drive")]
    cons = [ConnectionSpec(("drive", "y"), ("tight", "u")), ConnectionSpec(("drive", "y"), ("slack", "u")),
            ConnectionSpec(("slack", "y"), ("drive", "u"))]
    return SystemSpec(name="nothing", components=comps, connections=cons, start_time=0.0,
                      stop_time=1.0, step=1e-4, scheme="gauss-seidel")


def parameters(kind: str, span_step: float | None) -> dict:
    if kind == "Nothing":
        return {}
    out = {"drive.rpm": RPM}
    if span_step is not None:
        out.update({"tight.max_step": span_step, "slack.max_step": span_step})
    return out


# -- 1. the C host ------------------------------------------------------------------------------
def c_host_system(kind: str, ssp: Path, values: dict, folder: Path) -> tuple[Path, dict | None]:
    """The system file of cosim_driver for the SSP of ``kind`` (its FMUs unpacked into
    folder/kind), and the process environment its FMUs need (pythonfmu: libpython preloaded)."""
    import fmpy
    spec = read_ssp(ssp).with_parameters(values)
    lines, env, refs = [], None, {}
    with zipfile.ZipFile(ssp) as zf:
        for comp in spec.components:
            unzipped = folder / kind / Path(comp.source).stem
            if not unzipped.exists():
                zf.extract(comp.source, folder / kind)
                with zipfile.ZipFile(folder / kind / comp.source) as fz:
                    fz.extractall(unzipped)
            root = ElementTree.parse(unzipped / "modelDescription.xml").getroot()
            ident = root.find("CoSimulation").get("modelIdentifier")
            refs[comp.name] = {sv.get("name"): (sv.get("valueReference"),
                                                "real" if sv.find("Real") is not None else "integer")
                               for sv in root.iter("ScalarVariable")}
            python = "PythonFMU" in root.get("generationTool", "")
            resources = (unzipped / "resources").as_uri() if python else "-"
            if python:
                env = pythonfmu_environment(unzipped)
            binary = unzipped / "binaries" / fmpy.platform / f"{ident}{fmpy.sharedLibraryExtension}"
            lines.append(f"fmu {comp.name} {binary} {root.get('guid')} {resources}")
        for comp in spec.components:
            for name, value in comp.parameters.items():
                vr, kind = refs[comp.name][name]
                lines.append(f"{kind} {comp.name} {vr} {value!r}")
        for con in spec.connections:
            lines.append(f"link {con.start[0]} {refs[con.start[0]][con.start[1]][0]} "
                         f"{con.end[0]} {refs[con.end[0]][con.end[1]][0]}")
    path = folder / f"system_{len(list(folder.glob('system_*')))}.txt"
    path.write_text("\n".join(lines) + "\n")
    return path, env


def time_c_host(driver: Path, system: Path, env, h: float, steps: int, rounds: int,
                clock: str) -> float:
    out = _run([str(driver), str(system), repr(h), str(steps), str(rounds)],
               crash_at_exit_ok=env is not None, env=clock_environment(env, clock), timeout=1800)
    return json.loads(out.stdout.strip().splitlines()[-1])["step_us"]


# -- 2. libcosim, 3. the project master -----------------------------------------------------------
def time_libcosim(ssp: Path, values: dict, h: float, steps: int, rounds: int) -> float:
    from viscostring.cosim.libcosim import run_ssp
    best = float("inf")
    for _ in range(rounds):
        res = run_ssp(ssp, steps * h, h, parameters=values)
        best = min(best, res.wall_after_init / (res.steps - 1))
    return 1e6 * best


def time_master(ssp: Path, values: dict, h: float, steps: int, rounds: int) -> float:
    best = float("inf")
    with Master(read_ssp(ssp).with_parameters(values)) as master:
        master.initialize()
        for _ in range(rounds):
            t0 = time.perf_counter()
            for _ in range(steps):
                master.step(h)
            best = min(best, time.perf_counter() - t0)
    return 1e6 * best / steps


HOSTS = ("C host", "libcosim", "project master")


def system_table(args, ssps: dict, folder: Path) -> list[dict]:
    driver = build_driver(folder, "cosim_driver")
    rows = []
    for label, span_step in SPAN_STEPS.items():
        for h in STEPS:
            for kind in ("Nothing", "native", "pythonfmu"):
                if kind == "Nothing" and span_step is not None:
                    continue                                  # one floor per h
                values = parameters(kind, span_step)
                steps = ROUND_STEPS[kind]
                print(f"  {kind}, {label}, h = {h:g} s ...", flush=True)
                system, env = c_host_system(kind, ssps[kind], values, folder)
                rows.append({"fmus": kind, "span": "" if kind == "Nothing" else label, "h_s": h,
                             "C host": time_c_host(driver, system, env, h, steps, args.rounds,
                                                   args.clock),
                             "libcosim": time_libcosim(ssps[kind], values, h, steps, args.rounds),
                             "project master": time_master(ssps[kind], values, h, steps,
                                                           args.rounds)})
    return rows


def print_system_table(rows) -> None:
    print(f"\nmicroseconds per system step after initialization (3 FMUs, Gauss-Seidel), best of "
          f"rounds of {ROUND_STEPS['native']} steps ({ROUND_STEPS['pythonfmu']} for pythonfmu); load "
          f"average {os.getloadavg()}")
    print(f"{'FMUs':<11}{'spans':<21}{'h [s]':>7}" + "".join(f"{h:>17}" for h in HOSTS)
          + f"{'C host x real time':>20}")
    for r in rows:
        print(f"{r['fmus']:<11}{r['span']:<21}{r['h_s']:>7.0e}"
              + "".join(f"{r[h]:>17.4g}" for h in HOSTS) + f"{r['h_s'] * 1e6 / r['C host']:>19.1f}x")
    for span in SPAN_STEPS:
        for h in STEPS:
            pick = {r["fmus"]: r for r in rows if r["h_s"] == h and r["span"] in (span, "")}
            native, python, floor = pick["native"], pick["pythonfmu"], pick["Nothing"]
            print(f"{span}, h = {h:g} s: native faster than pythonfmu by "
                  + ", ".join(f"{python[host] / native[host]:.1f}x ({host})" for host in HOSTS)
                  + "; native above the host floor by "
                  + ", ".join(f"{native[host] - floor[host]:.3g} us ({host})" for host in HOSTS))


# -- 4. the sweep ----------------------------------------------------------------------------------
def sweep(args, ssps: dict, folder: Path) -> bool:
    config = BeltStudyConfig()
    rpms = [4600.0 + 80.0 * k / (args.sweep_points - 1) for k in range(args.sweep_points)]
    reports = {}
    for kind in ("native", "pythonfmu"):
        print(f"  sweep on the {kind} FMUs ...", flush=True)
        t0 = time.perf_counter()
        reports[kind] = resonance_sweep(ssps[kind], config, rpms, folder / f"sweep_{kind}.csv",
                                        scheduler="serial", progress=False)
        reports[kind].wall_time = time.perf_counter() - t0

    def table(report):
        return [{k: v for k, v in row.items() if k not in ("wall_s", "worker")} for row in report.rows]

    same = table(reports["native"]) == table(reports["pythonfmu"])
    failed = {k: sum(r["status"] != "ok" for r in rep.rows) for k, rep in reports.items()}
    print(f"\nresonance sweep, serial, {len(rpms)} points {rpms[0]:g}-{rpms[-1]:g} rpm x "
          f"{config.t_end:g} s simulated (h = {config.step:g} s, span step {config.span_max_step:g} s):")
    for kind, rep in reports.items():
        print(f"  {kind:<10} {rep.wall_time:7.1f} s ({rep.wall_time / len(rpms):.2f} s per point, "
              f"{failed[kind]} failed)")
    print(f"  native {reports['pythonfmu'].wall_time / reports['native'].wall_time:.1f}x faster; "
          f"tables identical apart from timing: {same}")
    peak = [(r["rpm"], r["tight_peak_1_m"]) for r in reports["native"].rows]
    print("  tight-span peak of L f1 [m] by rpm: " + ", ".join(f"{r:g}: {p:.3g}" for r, p in peak))
    return same


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rounds", type=int, default=5, help="timed rounds per case (default 5)")
    p.add_argument("--sweep", action="store_true", help="also run the resonance sweep on both SSPs")
    p.add_argument("--sweep-points", type=int, default=9, help="sweep points (default 9)")
    p.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                   help="clock of the C host: wall time or its CPU time (default wall; libcosim "
                        "and the project master are timed by the wall clock)")
    args = p.parse_args(argv)
    if args.rounds < 1 or args.sweep_points < 2:
        p.error("--rounds must be >= 1 and --sweep-points >= 2")
    logging.disable(logging.WARNING)     # the spans' max_step warnings, once per FMU instance
    print(f"machine: {os.cpu_count()} cores, load average before {os.getloadavg()}", flush=True)
    ok = True
    with tempfile.TemporaryDirectory(prefix="bench_native_belt_") as tmp:
        folder = Path(tmp)
        print("building the FMUs, the SSPs and the C host ...", flush=True)
        ssps = build_systems(folder)
        rows = system_table(args, ssps, folder)
        print_system_table(rows)
        if args.sweep:
            ok = sweep(args, ssps, folder)
    print(f"load average after {os.getloadavg()}", flush=True)
    sys.stdout.flush()
    os._exit(0 if ok else 1)     # past pythonfmu 0.7's finalizer (README, known limitations)


if __name__ == "__main__":
    main()
