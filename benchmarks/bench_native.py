"""Per-doStep cost of the native FMUs, timed from C (no Python in the loop).

Builds the native BeltDrive and Nothing FMUs (``viscostring.fmi.native``) in a temporary folder
in subprocesses, builds the C timing driver of benchmarks/native/ with CMake, and runs it on each
FMU's binary: one instance, default parameters, ``--steps`` communication steps of size h per
round, the best of ``--rounds`` rounds, rounds of the FMUs interleaved so load changes on the
shared machine hit them alike. Reported per FMU: microseconds per fmi2DoStep, per master step
(set every Real input, doStep, get every Real output), and the ratio to the Nothing FMU (the same
FMI layer with no physics: the floor of what a call costs). With ``--pythonfmu`` the pythonfmu
BeltDrive is timed by the same driver too (its binary needs libpython preloaded, as in any C
host).

The string rows (native ViscoelasticString, N = 4, 16, 64 at h = 1e-4 s) will be added with the
native string FMU.

Run:  python benchmarks/bench_native.py                 (about half a minute)
      python benchmarks/bench_native.py --pythonfmu     (adds the pythonfmu BeltDrive row)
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
#: 5e-5 s each) and the string benchmark's 1e-4 s (2 sub-steps).
STEP_SIZES = (2e-4, 1e-4)


def _run(cmd, **kw) -> subprocess.CompletedProcess:
    proc = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(map(str, cmd[:3]))} failed:\n{proc.stdout}{proc.stderr}")
    return proc


def build_fmu(name: str, folder: Path, backend: str = "native") -> Path:
    out = folder / f"{name}_{backend}.fmu"
    if backend == "native" and name == "Nothing":
        cmd = [sys.executable, "-m", "viscostring.fmi.native.build", name, str(out)]
    else:
        cmd = [sys.executable, str(ROOT / "build_fmu.py"), "--backend", backend, "--model", name,
               "--output", str(out)]
    _run(cmd, cwd=ROOT)
    unzipped = folder / out.stem
    with zipfile.ZipFile(out) as zf:
        zf.extractall(unzipped)
    return unzipped


def build_driver(folder: Path) -> Path:
    import fmpy
    cmake = shutil.which("cmake", path=str(Path(sys.executable).parent) + os.pathsep
                         + os.environ.get("PATH", ""))
    headers = Path(fmpy.__file__).parent / "c-code"
    build = folder / "driver"
    _run([cmake, "-S", str(DRIVER_DIR), "-B", str(build), f"-DFMI_HEADERS={headers}",
          "-DCMAKE_BUILD_TYPE=Release"])
    _run([cmake, "--build", str(build)])
    return build / "bench_driver"


def driver_arguments(unzipped: Path) -> tuple[Path, str, list[str]]:
    """(binary, GUID, in:/out: value references of the Real inputs and outputs)."""
    import fmpy
    root = ElementTree.parse(unzipped / "modelDescription.xml").getroot()
    identifier = root.find("CoSimulation").get("modelIdentifier")
    refs = []
    for sv in root.iter("ScalarVariable"):
        if sv.find("Real") is not None and sv.get("causality") in ("input", "output"):
            refs.append(f"{'in' if sv.get('causality') == 'input' else 'out'}:{sv.get('valueReference')}")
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


def measure(driver: Path, unzipped: Path, h: float, steps: int, env=None) -> dict:
    binary, guid, refs = driver_arguments(unzipped)
    out = _run([str(driver), str(binary), guid, repr(h), str(steps), "1", *refs], env=env,
               timeout=600)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000, help="doSteps per round (default 20000)")
    parser.add_argument("--rounds", type=int, default=7, help="rounds; the best is kept (default 7)")
    parser.add_argument("--pythonfmu", action="store_true",
                        help="also time the pythonfmu BeltDrive with the same C driver")
    parser.add_argument("--csv", type=Path, help="write the table to this CSV file")
    args = parser.parse_args(argv)
    if args.steps < 1 or args.rounds < 1:
        parser.error(f"--steps and --rounds must be >= 1, got {args.steps}, {args.rounds}")
    with tempfile.TemporaryDirectory(prefix="bench_native_") as tmp:
        folder = Path(tmp)
        print("building the FMUs and the C driver ...", flush=True)
        fmus = {"Nothing (native)": (build_fmu("Nothing", folder), None),
                "BeltDrive (native)": (build_fmu("BeltDrive", folder), None)}
        if args.pythonfmu:
            unzipped = build_fmu("BeltDrive", folder, backend="pythonfmu")
            fmus["BeltDrive (pythonfmu)"] = (unzipped, pythonfmu_environment(unzipped))
        driver = build_driver(folder)
        best: dict = {}
        for r in range(args.rounds):
            print(f"round {r + 1}/{args.rounds}", flush=True)
            for h in STEP_SIZES:
                for name, (unzipped, env) in fmus.items():
                    steps = args.steps if env is None else max(1, args.steps // 50)
                    m = measure(driver, unzipped, h, steps, env)
                    key = (name, h)
                    old = best.get(key)
                    best[key] = {k: min(m[k], old[k]) if old else m[k]
                                 for k in ("step_us", "master_step_us")}
    rows = []
    for h in STEP_SIZES:
        floor = best[("Nothing (native)", h)]
        for name in fmus:
            m = best[(name, h)]
            rows.append({"fmu": name, "h_s": h, "doStep_us": m["step_us"],
                         "master_step_us": m["master_step_us"],
                         "doStep_over_nothing": m["step_us"] / floor["step_us"],
                         "master_over_nothing": m["master_step_us"] / floor["master_step_us"]})
    print(f"\nbest of {args.rounds} rounds of {args.steps} doSteps, timed in C "
          f"(the pythonfmu row: {max(1, args.steps // 50)} per round)")
    print(f"{'FMU':<24}{'h [s]':>8}{'doStep [us]':>14}{'x Nothing':>11}{'master step [us]':>19}"
          f"{'x Nothing':>11}")
    for row in rows:
        print(f"{row['fmu']:<24}{row['h_s']:>8.0e}{row['doStep_us']:>14.4g}"
              f"{row['doStep_over_nothing']:>11.1f}{row['master_step_us']:>19.4g}"
              f"{row['master_over_nothing']:>11.1f}")
    if args.pythonfmu:
        for h in STEP_SIZES:
            ratio = best[("BeltDrive (pythonfmu)", h)]["step_us"] / best[("BeltDrive (native)", h)]["step_us"]
            print(f"BeltDrive doStep at h = {h:.0e} s: native {ratio:.0f}x faster than pythonfmu")
    if args.csv:
        with open(args.csv, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
        print(f"wrote {args.csv}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
