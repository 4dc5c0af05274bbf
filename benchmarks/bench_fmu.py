"""Per-doStep wall time of the ViscoelasticString FMU against an empty pythonfmu FMU (the floor).

Setup (issue "FMI 2.0 co-simulation FMU", benchmark): communication step 1e-4 s, default
parameters (Fig. 4 material k1 = 20, k2 = 0.5, k3 = 1000, f1(0) = 0.01, at rest, T = T0), N = 4,
8, 16, internal error about 1e-6.

Internal error: the max-norm error of f over a calibration run (CALIBRATION_STEPS communication
steps from t = 0, which includes the initial relaxation layer) against a converged reference
(the differential form of the same law at a much smaller step; docs/model.md 4: both forms converge
to the same solution), relative to max |f| (``--error relative``, the default and the stricter
reading: 1e-6 of the amplitude) or absolute (``--error absolute``: 1e-6 in f, i.e. 1e-4 of
f1 = 0.01). Two settings per N: the automatic step (max_step = 0), and the cheapest
max_step = h / k (k internal steps per communication step h) whose error meets the target.

Both FMUs are built into a temporary folder in subprocesses and driven in this process through
fmpy's FMU2Slave (loggingOn off, as in a production run), so the floor contains the same ctypes,
wrapper and Python-call overhead. Reported: the floor, the FMU's doStep, their ratio, a full
master step (set 3 inputs, doStep, get all outputs), the core solver's own time for the same
advance, and the adapter's overhead (doStep - floor - core). Rounds of all four are interleaved
and the best round is kept, so load changes on a shared machine hit them alike.

Run:  python benchmarks/bench_fmu.py                       (about three minutes)
      python benchmarks/bench_fmu.py --error absolute
      python benchmarks/bench_fmu.py --clock cpu            (CPU time: for a loaded machine)
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
H = 1e-4                      # communication step [s]
TARGET_ERROR = 1e-6           # the "internal error about 1e-6"
#: Internal steps per communication step tried for the target (cheapest first).
SUBSTEPS = (1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64, 96, 128)
CALIBRATION_STEPS = 200       # 0.02 s = 2 tau: the initial layer and a fifth of a period
REFERENCE_DIVISOR = 16        # reference step = automatic step / this, differential law
MODES = (4, 8, 16)
#: Timer of the measurements: wall time (the issue's figure) or this process's CPU time (less
#: disturbed on a shared machine; --clock cpu).
CLOCK = time.perf_counter

_EMPTY_SLAVE = textwrap.dedent('''
    """The platform floor: a pythonfmu slave with no variables whose doStep does nothing."""
    from pythonfmu import Fmi2Slave


    class EmptyFloor(Fmi2Slave):
        def do_step(self, current_time, step_size):
            return True
''')


def build(folder: Path) -> tuple[Path, dict[int, Path]]:
    """Build the floor FMU and one string FMU per mode count (each in its own subprocess)."""
    script = folder / "viscostring_bench_empty_slave.py"
    script.write_text(_EMPTY_SLAVE)
    subprocess.run([sys.executable, "-c", "import sys; from pythonfmu.builder import FmuBuilder; "
                    "FmuBuilder.build_FMU(sys.argv[1], dest=sys.argv[2])", str(script), str(folder)],
                   check=True, capture_output=True)
    strings = {}
    for n in MODES:
        out = folder / f"ViscoelasticString_N{n}.fmu"
        subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--modes", str(n), "--output",
                        str(out)], check=True, capture_output=True)
        strings[n] = out
    return folder / "EmptyFloor.fmu", strings


# -- internal error of the core at a given max_step ------------------------------------------------
def core_run(n: int, material: str, max_step_tau: float | None, steps: int):
    """f at each communication point, the span (for its step count) and the wall time."""
    from viscostring.core.parameters import fig4_physical
    from viscostring.core.span import Span
    from viscostring.fmi.string_table import STRING_FMU

    phys = fig4_physical()
    f0 = next(v for v in STRING_FMU.variables if v.name == "f0").start
    span = Span(phys, n, material=material, f0=[f0(i) for i in range(1, n + 1)],
                max_step=0.0 if max_step_tau is None else phys.t(max_step_tau))
    rows = np.empty((steps, n))
    t0 = CLOCK()
    for k in range(steps):
        span.step(k * H, H, 0.0, 0.0, phys.T0)
        rows[k] = span.f
    return rows, span, CLOCK() - t0


def _fig4():
    from viscostring.core.parameters import fig4_physical
    return fig4_physical()


def automatic_step(n: int, material: str) -> float:
    from viscostring.core.integrate import default_max_step
    _, span, _ = core_run(n, material, None, 1)
    return default_max_step(span.model)


def calibrate(n: int, kind: str) -> dict:
    """Errors of the automatic step and the cheapest max_step = H / k meeting TARGET_ERROR."""
    h_tau = _fig4().tau(H)
    d_auto = automatic_step(n, "three-parameter")
    d_ref = min(d_auto, automatic_step(n, "three-parameter-differential")) / REFERENCE_DIVISOR
    ref, _, _ = core_run(n, "three-parameter-differential", d_ref, CALIBRATION_STEPS)
    ref2, _, _ = core_run(n, "three-parameter-differential", d_ref / 2, CALIBRATION_STEPS)
    scale = np.abs(ref2).max() if kind == "relative" else 1.0

    def error(max_step_tau):
        f, span, _ = core_run(n, "three-parameter", max_step_tau, CALIBRATION_STEPS)
        return np.abs(f - ref2).max() / scale, span.stepper.n_steps / CALIBRATION_STEPS

    auto = error(None)
    for k in SUBSTEPS:
        target = error(h_tau / k)
        if target[0] <= TARGET_ERROR:
            break
    return {"auto": (0.0,) + auto, "target": (H / k,) + target,
            "reference_error": np.abs(ref - ref2).max() / scale}


# -- timing through fmpy ------------------------------------------------------------------------------
def open_fmu(path: Path, start_values: dict):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(str(path), validate=False)   # the floor has no variables at all
    unzip = extract(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="bench")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    for name, value in start_values.items():
        fmu.setReal([vr[name]], [value])
    fmu.exitInitializationMode()
    return fmu, vr, md


class FmuRunner:
    """Steps one FMU instance through fmpy; ``round(steps)`` returns the mean wall time [s]."""

    def __init__(self, path: Path, start_values=None, master=False):
        self.fmu, vr, md = open_fmu(path, start_values or {})
        self.inputs = [vr[n] for n in ("speed", "acceleration", "tension") if n in vr]
        self.values = [0.0, 0.0, 100.0][:len(self.inputs)]
        self.outputs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
        self.master = master
        self.k = 0

    def round(self, steps: int) -> float:
        do_step, set_real, get_real = self.fmu.doStep, self.fmu.setReal, self.fmu.getReal
        inputs, values, outputs, k = self.inputs, self.values, self.outputs, self.k
        t0 = CLOCK()
        if self.master:
            for k in range(k, k + steps):
                set_real(inputs, values)
                do_step(k * H, H)
                get_real(outputs)
        else:
            for k in range(k, k + steps):
                do_step(k * H, H)
        wall = CLOCK() - t0
        self.k = k + 1
        return wall / steps

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


class CoreRunner:
    """The core span alone, stepped like the FMU (held inputs, one Span.step per communication step)."""

    def __init__(self, n: int, max_step_tau: float | None):
        _, self.span, _ = core_run(n, "three-parameter", max_step_tau, 1)
        self.k = 1

    def round(self, steps: int) -> float:
        span, T0 = self.span, self.span.physical.T0
        t0 = CLOCK()
        for k in range(self.k, self.k + steps):
            span.step(k * H, H, 0.0, 0.0, T0)
        self.k += steps
        return (CLOCK() - t0) / steps

    def close(self):
        pass


def best_interleaved(runners, steps: int, repeats: int) -> list[float]:
    """Best mean time per step of each runner; rounds interleaved so that load changes on the
    shared machine hit all of them alike. The first round only warms up."""
    best = [math.inf] * len(runners)
    for rep in range(repeats + 1):
        for i, runner in enumerate(runners):
            wall = runner.round(steps)
            if rep:
                best[i] = min(best[i], wall)
    for runner in runners:
        runner.close()
    return best


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--steps", type=int, default=1000, help="doSteps per timed round (default 1000)")
    p.add_argument("--repeats", type=int, default=5, help="timed rounds, best kept (default 5)")
    p.add_argument("--error", choices=("relative", "absolute"), default="relative",
                   help="internal error relative to max |f| (default) or absolute in f")
    p.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                   help="wall time (default) or the process's CPU time (for a loaded machine)")
    args = p.parse_args(argv)
    global CLOCK
    CLOCK = time.perf_counter if args.clock == "wall" else time.process_time
    sys.path.insert(0, str(ROOT / "fmu_src"))
    with tempfile.TemporaryDirectory(prefix="bench_fmu_") as tmp:
        floor_fmu, string_fmus = build(Path(tmp))
        print(f"communication step {H:g} s, default parameters, {args.steps} doSteps x "
              f"{args.repeats} rounds (best, interleaved, {args.clock} clock), internal error "
              f"{args.error}, target {TARGET_ERROR:g}")
        print(f"{'N':>3} {'setting':>8} {'max_step [s]':>12} {'sub/step':>8} {'error':>9} "
              f"{'floor [us]':>10} {'doStep [us]':>11} {'x floor':>8} {'master [us]':>11} "
              f"{'core [us]':>9} {'adapter [us]':>12}")
        for n in MODES:
            cal = calibrate(n, args.error)
            for setting in ("auto", "target"):
                max_step, err, substeps = cal[setting]
                start = {"max_step": max_step} if max_step else {}
                d = _fig4().tau(max_step) if max_step else None
                floor, fmu_t, master_t, core_t = best_interleaved(
                    [FmuRunner(floor_fmu), FmuRunner(string_fmus[n], start),
                     FmuRunner(string_fmus[n], start, master=True), CoreRunner(n, d)],
                    args.steps, args.repeats)
                print(f"{n:3d} {setting:>8} {max_step:12.4g} {substeps:8.2f} {err:9.2e} "
                      f"{1e6 * floor:10.2f} {1e6 * fmu_t:11.1f} {fmu_t / floor:8.1f} "
                      f"{1e6 * master_t:11.1f} {1e6 * core_t:9.1f} "
                      f"{1e6 * (fmu_t - floor - core_t):12.1f}", flush=True)
        print(f"max_step 0 = automatic; error over the first {CALIBRATION_STEPS} steps against "
              f"a reference with self-error {cal['reference_error']:.1e} (N = {MODES[-1]})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
