"""Master step of the ViscoelasticString FMU against an empty pythonfmu FMU, measured in one run.

Setup (issue "Compiled step kernel", FMU benchmark): a master loop as a user writes it, through
fmpy's FMU2Slave (loggingOn off): set the inputs, doStep, get the outputs; communication step
h = 1e-4 s, default parameters (the Fig. 4 material, f1(0) = 0.01, at rest, T = T0), the FMU's
automatic internal step. Target: at most 2x the floor for N = 4.

Compared in the same process, rounds interleaved (load changes on the shared machine hit all
alike), best round kept:

- floor: an empty pythonfmu FMU with one input and one output (the same loop: set 1, doStep,
  get 1), built here from a tiny slave script;
- wide floor: the same with the string FMU's interface (3 inputs, 7 outputs), to separate the
  host's cost of the wider interface from the FMU's own;
- the string FMU built with the compiled kernel (``build_fmu.py``, the default), and built
  without it (``--kernel no``: numpy, the "before") for N = 4, 16 and 64.

Run:  python benchmarks/bench_fmu.py                 (about two minutes)
      python benchmarks/bench_fmu.py --clock cpu     (process CPU time: for a loaded machine)
      python benchmarks/bench_fmu.py --modes 4       (N = 4 only)
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
H = 1e-4                      # communication step [s]
MODES = (4, 16, 64)
TARGET = 2.0                  # the bound on kernel master step / floor for N = 4
#: Each timed round lasts about this long (steps per round are set from a first round).
ROUND_SECONDS = 0.25

_FLOOR_SLAVE = textwrap.dedent('''
    """The platform floor: a pythonfmu slave whose doStep does nothing; {n_in} input(s), {n_out} output(s)."""
    from pythonfmu import Fmi2Causality, Fmi2Slave, Real


    class {name}(Fmi2Slave):
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            for name in {inputs!r}:
                setattr(self, name, 0.0)
                self.register_variable(Real(name, causality=Fmi2Causality.input))
            for k in range({n_out}):
                setattr(self, f"y{{k}}", 0.0)
                self.register_variable(Real(f"y{{k}}", causality=Fmi2Causality.output))

        def do_step(self, current_time, step_size):
            return True
''')


def build_floor(folder: Path, name: str, inputs: tuple, n_out: int) -> Path:
    """An empty pythonfmu FMU (pythonfmu's own builder, in a subprocess)."""
    script = folder / f"viscostring_bench_{name.lower()}_slave.py"
    script.write_text(_FLOOR_SLAVE.format(name=name, inputs=inputs, n_in=len(inputs), n_out=n_out))
    subprocess.run([sys.executable, "-c", "import sys; from pythonfmu.builder import FmuBuilder; "
                    "FmuBuilder.build_FMU(sys.argv[1], dest=sys.argv[2])", str(script), str(folder)],
                   check=True, capture_output=True)
    return folder / f"{name}.fmu"


def build_string(folder: Path, n: int, kernel: str) -> Path:
    out = folder / f"ViscoelasticString_N{n}_{kernel}.fmu"
    proc = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--modes", str(n), "--kernel", kernel,
                           "--output", str(out)], capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"build_fmu.py --modes {n} --kernel {kernel} failed:\n{proc.stderr}")
    return out


class Master:
    """One FMU instance stepped by the master loop; ``round(steps)`` -> seconds per master step."""

    def __init__(self, path: Path, clock):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        md = read_model_description(str(path), validate=False)
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        vr = {v.name: v.valueReference for v in md.modelVariables}
        names = [n for n in ("speed", "acceleration", "tension") if n in vr] or \
                [v.name for v in md.modelVariables if v.causality == "input"]
        self.inputs = [vr[n] for n in names]
        self.values = [{"tension": 100.0}.get(n, 0.0) for n in names]
        self.outputs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
        self.clock, self.k = clock, 0

    def round(self, steps: int) -> float:
        fmu, inputs, values, outputs, k = self.fmu, self.inputs, self.values, self.outputs, self.k
        set_real, do_step, get_real = fmu.setReal, fmu.doStep, fmu.getReal
        t0 = self.clock()
        for k in range(k, k + steps):
            set_real(inputs, values)
            do_step(k * H, H)
            get_real(outputs)
        elapsed = self.clock() - t0
        self.k = k + 1
        return elapsed / steps


def best_interleaved(masters: dict, rounds: int) -> dict:
    """Best seconds per master step of each; a first round sizes the rounds and warms up."""
    steps = {name: max(20, int(ROUND_SECONDS / max(m.round(50), 1e-9))) for name, m in masters.items()}
    best = {name: math.inf for name in masters}
    for _ in range(rounds):
        for name, m in masters.items():
            best[name] = min(best[name], m.round(steps[name]))
    return best


def internal_steps(path: Path) -> float:
    """Internal steps per doStep of the FMU's automatic step (from the core Span it builds on)."""
    sys.path.insert(0, str(ROOT / "fmu_src"))
    from fmpy import read_model_description
    from viscostring.core.parameters import fig4_physical
    from viscostring.core.span import Span
    n = sum(1 for v in read_model_description(str(path)).modelVariables if v.name.startswith("f["))
    span = Span(fig4_physical(), n, f0=[0.01], backend="numpy")
    for k in range(100):
        span.step(k * H, H, 0.0, 0.0, 100.0)
    return span.stepper.n_steps / 100


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--modes", type=int, nargs="+", default=list(MODES), help="mode counts N (default 4 16 64)")
    p.add_argument("--rounds", type=int, default=7, help="timed rounds, best kept (default 7)")
    p.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                   help="wall time (default) or this process's CPU time (for a loaded machine)")
    args = p.parse_args(argv)
    clock = time.perf_counter if args.clock == "wall" else time.process_time
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()}")
    with tempfile.TemporaryDirectory(prefix="bench_fmu_") as tmp:
        folder = Path(tmp)
        fmus = {"floor (1 in, 1 out)": build_floor(folder, "EmptyFloor", ("u",), 1),
                "wide floor (3 in, 7 out)": build_floor(folder, "WideFloor", ("speed", "acceleration", "tension"), 7)}
        for n in args.modes:
            for kernel, label in (("yes", "kernel"), ("no", "numpy")):
                fmus[f"N = {n}, {label}"] = build_string(folder, n, kernel)
        masters = {name: Master(path, clock) for name, path in fmus.items()}
        best = best_interleaved(masters, args.rounds)
        floor = best["floor (1 in, 1 out)"]
        wide = best["wide floor (3 in, 7 out)"]
        print(f"master step (set inputs, doStep, get outputs) through fmpy FMU2Slave, h = {H:g} s, "
              f"defaults; best of {args.rounds} interleaved rounds, {args.clock} clock")
        print(f"{'FMU':<26} {'steps/doStep':>12} {'master [us]':>12} {'x floor':>8} {'x wide floor':>13} "
              f"{'numpy / kernel':>15}")
        for name, t in best.items():
            n = name.split(",")[0].removeprefix("N = ") if name.startswith("N = ") else None
            sub = f"{internal_steps(fmus[name]):12.2f}" if n else f"{'':12}"
            speedup = ""
            if name.endswith("kernel"):
                speedup = f"{best[name.replace('kernel', 'numpy')] / t:14.1f}x"
            print(f"{name:<26} {sub} {1e6 * t:12.2f} {t / floor:8.2f} {t / wide:13.2f} {speedup:>15}")
        if "N = 4, kernel" in best:
            ratio = best["N = 4, kernel"] / floor
            print(f"N = 4 on the kernel: {ratio:.2f}x the floor (target <= {TARGET:g}x: "
                  f"{'met' if ratio <= TARGET else 'MISSED'}); the wider interface alone costs "
                  f"{wide / floor:.2f}x")
        for m in masters.values():
            m.fmu.terminate()
            m.fmu.freeInstance()
    print(f"load average after {os.getloadavg()}")
    sys.stdout.flush()
    os._exit(0)    # past pythonfmu 0.7's library finalizer (see README, known limitations)


if __name__ == "__main__":
    sys.exit(main())
