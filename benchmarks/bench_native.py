"""Per-doStep cost of the native FMUs, timed from C (no Python in the loop).

Builds the native Nothing, BeltDrive and ViscoelasticString FMUs (N = 4, 16, 64;
``viscostring.fmi.native``) in a temporary folder in subprocesses, builds the C timing driver of
benchmarks/native/ with CMake, and runs it on each FMU's binary: one instance, default
parameters (the string: the paper's Fig. 4 case at rest), ``--steps`` communication steps of
size h per round (fewer for the larger strings), every round from the state after
initialization, the best of ``--rounds`` rounds, rounds of the FMUs interleaved so load changes
on the shared machine hit them alike. Reported per FMU: microseconds per fmi2DoStep, per master
step (set every Real input, doStep, get every Real output), and the ratio to the Nothing FMU
(the same FMI layer with no physics: the floor of what a call costs). For the strings also the
internal RK4/ETDRK4 steps per doStep (the automatic step of core.integrate) and, for N = 4, the
split of a doStep into a fixed part and a part per internal step (h = 5e-5, 1e-4, 2e-4 s give
1, 2 and 4 internal steps). With ``--pythonfmu`` the pythonfmu BeltDrive and ViscoelasticString
(N = 4) are timed by the same driver too (their binaries need libpython preloaded, as in any C
host).

Run:  python benchmarks/bench_native.py                 (about a minute)
      python benchmarks/bench_native.py --pythonfmu     (adds the pythonfmu rows)
      python benchmarks/bench_native.py --csv out.csv
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree

ROOT = Path(__file__).resolve().parents[1]
DRIVER_DIR = Path(__file__).resolve().parent / "native"
#: Communication steps [s]: the BeltDrive's default experiment step (4 RK4 sub-steps of at most
#: 5e-5 s each) and the string benchmark's 1e-4 s.
STEP_SIZES = (2e-4, 1e-4)
#: String builds timed, and the communication steps of the N = 4 split (1, 2, 4 internal steps).
STRING_MODES = (4, 16, 64)
SPLIT_STEPS = (5e-5, 1e-4, 2e-4)


def _run(cmd, crash_at_exit_ok: bool = False, **kw) -> subprocess.CompletedProcess:
    """Run cmd; a failure ends the benchmark. ``crash_at_exit_ok``: a process that printed its
    result line and then died (pythonfmu 0.7's finalizer at exit, see the README) counts."""
    proc = subprocess.run(cmd, capture_output=True, text=True, **kw)
    printed = proc.stdout.strip().endswith("}")
    if proc.returncode != 0 and not (crash_at_exit_ok and printed):
        raise SystemExit(f"{' '.join(map(str, cmd[:3]))} failed (exit {proc.returncode}):\n"
                         f"{proc.stdout}{proc.stderr}")
    return proc


def build_fmu(name: str, folder: Path, backend: str = "native", modes: int | None = None) -> Path:
    out = folder / f"{name}_{backend}{modes or ''}.fmu"
    if backend == "native" and name == "Nothing":
        cmd = [sys.executable, "-m", "viscostring.fmi.native.build", name, str(out)]
    else:
        cmd = [sys.executable, str(ROOT / "build_fmu.py"), "--backend", backend, "--model", name,
               "--output", str(out)] + (["--modes", str(modes)] if modes else [])
    _run(cmd, cwd=ROOT)
    unzipped = folder / out.stem
    with zipfile.ZipFile(out) as zf:
        zf.extractall(unzipped)
    return unzipped


def build_driver(folder: Path, name: str = "bench_driver") -> Path:
    """Build the C drivers of benchmarks/native/ into folder/driver; returns the one named."""
    import fmpy
    cmake = shutil.which("cmake", path=str(Path(sys.executable).parent) + os.pathsep
                         + os.environ.get("PATH", ""))
    headers = Path(fmpy.__file__).parent / "c-code"
    build = folder / "driver"
    _run([cmake, "-S", str(DRIVER_DIR), "-B", str(build), f"-DFMI_HEADERS={headers}",
          "-DCMAKE_BUILD_TYPE=Release"])
    _run([cmake, "--build", str(build)])
    return build / name


def driver_arguments(unzipped: Path) -> tuple[Path, str, list[str]]:
    """(binary, GUID, in:VR=START / out:VR of the Real inputs and outputs)."""
    import fmpy
    root = ElementTree.parse(unzipped / "modelDescription.xml").getroot()
    identifier = root.find("CoSimulation").get("modelIdentifier")
    refs = []
    for sv in root.iter("ScalarVariable"):
        real = sv.find("Real")
        if real is not None and sv.get("causality") == "input":
            refs.append(f"in:{sv.get('valueReference')}={real.get('start', '0')}")
        elif real is not None and sv.get("causality") == "output":
            refs.append(f"out:{sv.get('valueReference')}")
    binary = unzipped / "binaries" / fmpy.platform / f"{identifier}{fmpy.sharedLibraryExtension}"
    return binary, root.get("guid"), refs


def pythonfmu_environment(unzipped: Path) -> dict:
    """What a C host needs to load a pythonfmu FMU: libpython preloaded, the venv's packages."""
    libpython = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY")
    if not libpython.is_file():
        raise SystemExit(f"--pythonfmu needs a shared libpython ({libpython} not found)")
    return dict(os.environ, LD_PRELOAD=str(libpython),
                PYTHONPATH=sysconfig.get_paths()["purelib"],
                FMU_RESOURCES=(unzipped / "resources").as_uri())


def clock_environment(env: dict | None, clock: str) -> dict:
    """The driver's environment with its clock (BENCH_CLOCK: wall or cpu)."""
    return dict(os.environ if env is None else env, BENCH_CLOCK=clock)


def measure(driver: Path, unzipped: Path, h: float, steps: int, env=None, clock="wall") -> dict:
    binary, guid, refs = driver_arguments(unzipped)
    out = _run([str(driver), str(binary), guid, repr(h), str(steps), "1", "restore", *refs],
               crash_at_exit_ok=env is not None, env=clock_environment(env, clock), timeout=600)
    return json.loads(out.stdout.strip().splitlines()[-1])


def internal_steps(n_modes: int, h: float) -> int:
    """Internal steps of one doStep of the default string (core.span: the automatic step)."""
    import math
    sys.path.insert(0, str(ROOT / "fmu_src"))
    from viscostring.fmi.string_table import STRING_FMU
    from viscostring.core.span import Span
    values = {v.name: v.start for v in STRING_FMU.variables if v.causality == "parameter"}
    values["f0"], values["df0"] = [0.01], [0.0]
    step = Span.from_parameters(values, n_modes).automatic_step
    return math.ceil(h / step * (1.0 - 1e-9))


def plan(args, folder: Path) -> list[dict]:
    """The timed cases: label, unzipped FMU, environment, step sizes, doSteps per round."""
    cases = [{"fmu": "Nothing (native)", "dir": build_fmu("Nothing", folder), "h": STEP_SIZES},
             {"fmu": "BeltDrive (native)", "dir": build_fmu("BeltDrive", folder), "h": STEP_SIZES}]
    for n in STRING_MODES:
        cases.append({"fmu": f"String N={n} (native)", "modes": n,
                      "dir": build_fmu("ViscoelasticString", folder, modes=n),
                      "h": SPLIT_STEPS if n == 4 else (1e-4,), "steps": max(200, args.steps * 4 // n)})
    if args.pythonfmu:
        for name, label, extra in (("BeltDrive", "BeltDrive (pythonfmu)", {"h": STEP_SIZES}),
                                   ("ViscoelasticString", "String N=4 (pythonfmu)",
                                    {"h": (1e-4,), "modes": 4})):
            unzipped = build_fmu(name, folder, backend="pythonfmu", modes=extra.get("modes"))
            cases.append({"fmu": label, "dir": unzipped, "env": pythonfmu_environment(unzipped),
                          "steps": max(1, args.steps // 50), **extra})
    return cases


def measure_all(args, cases, driver) -> dict:
    """{(label, h): best {"step_us", "master_step_us"}} over interleaved rounds."""
    best: dict = {}
    for r in range(args.rounds):
        print(f"round {r + 1}/{args.rounds}", flush=True)
        for case in cases:
            for h in case["h"]:
                m = measure(driver, case["dir"], h, case.get("steps", args.steps), case.get("env"),
                            args.clock)
                old = best.get((case["fmu"], h))
                best[(case["fmu"], h)] = {k: min(m[k], old[k]) if old else m[k]
                                          for k in ("step_us", "master_step_us")}
    return best


def report(args, cases, best) -> list[dict]:
    rows = []
    for case in cases:
        for h in case["h"]:
            floor = best[("Nothing (native)", 1e-4 if h not in STEP_SIZES else h)]
            m = best[(case["fmu"], h)]
            n = internal_steps(case["modes"], h) if "modes" in case else None
            rows.append({"fmu": case["fmu"], "h_s": h, "internal_steps": n,
                         "doStep_us": m["step_us"], "master_step_us": m["master_step_us"],
                         "doStep_over_nothing": m["step_us"] / floor["step_us"],
                         "master_over_nothing": m["master_step_us"] / floor["master_step_us"]})
    print(f"\nbest of {args.rounds} rounds of {args.steps} doSteps (strings: {args.steps} x 4 / N, "
          f"pythonfmu: {max(1, args.steps // 50)}), timed in C ({args.clock} clock); load average "
          f"{os.getloadavg()}")
    print(f"{'FMU':<24}{'h [s]':>8}{'steps':>7}{'doStep [us]':>13}{'x Nothing':>11}"
          f"{'master step [us]':>18}{'x Nothing':>11}")
    for row in rows:
        steps = "" if row["internal_steps"] is None else str(row["internal_steps"])
        print(f"{row['fmu']:<24}{row['h_s']:>8.0e}{steps:>7}{row['doStep_us']:>13.4g}"
              f"{row['doStep_over_nothing']:>11.1f}{row['master_step_us']:>18.4g}"
              f"{row['master_over_nothing']:>11.1f}")
    return rows


def split_report(rows) -> None:
    """Least-squares doStep(n) = fixed + n * per_step over the N = 4 rows with 1, 2, 4 steps."""
    import numpy as np
    pts = [(r["internal_steps"], r["doStep_us"]) for r in rows if r["fmu"] == "String N=4 (native)"]
    n, t = np.array(pts, float).T
    per_step, fixed = np.polyfit(n, t, 1)
    floor = next(r["doStep_us"] for r in rows if r["fmu"] == "Nothing (native)" and r["h_s"] == 1e-4)
    at = next(r for r in rows if r["fmu"] == "String N=4 (native)" and r["h_s"] == 1e-4)
    print(f"String N=4 doStep = {fixed:.3g} us fixed + {per_step:.3g} us per internal step "
          f"(fit over {len(pts)} step sizes); at h = 1e-4 s ({at['internal_steps']} steps): "
          f"{at['doStep_us']:.3g} us = {floor:.3g} us FMI layer (Nothing) + "
          f"{fixed - floor:.3g} us model per doStep + {at['internal_steps'] * per_step:.3g} us "
          f"kernel steps; the 2x-of-Nothing goal would allow {2 * floor:.3g} us")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000, help="doSteps per round (default 20000)")
    parser.add_argument("--rounds", type=int, default=7, help="rounds; the best is kept (default 7)")
    parser.add_argument("--pythonfmu", action="store_true",
                        help="also time the pythonfmu BeltDrive and string with the same C driver")
    parser.add_argument("--csv", type=Path, help="write the table to this CSV file")
    parser.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                        help="wall time, or the driver process's CPU time (default wall)")
    args = parser.parse_args(argv)
    if args.steps < 1 or args.rounds < 1:
        parser.error(f"--steps and --rounds must be >= 1, got {args.steps}, {args.rounds}")
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()}")
    with tempfile.TemporaryDirectory(prefix="bench_native_") as tmp:
        folder = Path(tmp)
        print("building the FMUs and the C driver ...", flush=True)
        cases = plan(args, folder)
        driver = build_driver(folder)
        best = measure_all(args, cases, driver)
    rows = report(args, cases, best)
    split_report(rows)
    if args.pythonfmu:
        for name, h in (("BeltDrive", 2e-4), ("BeltDrive", 1e-4), ("String N=4", 1e-4)):
            ratio = best[(f"{name} (pythonfmu)", h)]["step_us"] / best[(f"{name} (native)", h)]["step_us"]
            print(f"{name} doStep at h = {h:.0e} s: native {ratio:.0f}x faster than pythonfmu")
    if args.csv:
        with open(args.csv, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
        print(f"wrote {args.csv}")
    return 0

if __name__ == "__main__":
    sys.exit(main())
