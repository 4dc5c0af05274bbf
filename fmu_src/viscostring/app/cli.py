"""Command-line tool ``viscostring``: subcommands over library calls (parsing only, then one call).

    viscostring simulate                 # the Fig. 4 case through the FMU -> out/simulate.{csv,png}
    viscostring simulate --engine core --case my_span.toml
    viscostring build --modes 8
    viscostring figures --out out/figures
    viscostring validate
    viscostring belt run --rpm 4630 | viscostring belt sweep
    viscostring stability chart ...

Exit codes: 0 success, 1 the run failed (one-line message), 2 bad options.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

#: Repository root when running from a source checkout (build_fmu.py and the slave scripts).
REPO = Path(__file__).resolve().parents[3]


class CliError(Exception):
    """A user-facing failure: printed as one line, exit code 1."""


# -- progress ---------------------------------------------------------------------------------------
class Progress:
    """A progress bar on stderr (tqdm when installed), usable as progress(k, total)."""

    def __init__(self, label: str, enabled: bool = True):
        self.label, self.enabled, self._bar, self._last = label, enabled, None, -1

    def __call__(self, k: int, total: int) -> None:
        if not self.enabled:
            return
        if self._bar is None:
            try:
                from tqdm import tqdm
                self._bar = tqdm(total=total, desc=self.label, unit="step", leave=True, file=sys.stderr)
            except ImportError:
                self._bar = False
        if self._bar:
            self._bar.update(k - self._bar.n)
        else:
            pct = int(100 * k / max(total, 1))
            if pct // 10 != self._last // 10:
                print(f"{self.label}: {pct} %", file=sys.stderr, flush=True)
            self._last = pct

    def close(self):
        if self._bar:
            self._bar.close()


# -- subcommand: build ------------------------------------------------------------------------------
def _build_script() -> Path:
    script = REPO / "build_fmu.py"
    if not script.exists():
        raise CliError("building FMUs needs the source checkout (build_fmu.py beside fmu_src/); "
                       "install with 'pip install -e .' from a clone")
    return script


def build_fmus(models=None, modes=None, output=None) -> None:
    """Run build_fmu.py in a subprocess (pythonfmu caches slave modules by name in-process)."""
    cmd = [sys.executable, str(_build_script())]
    for m in models or ():
        cmd += ["--model", m]
    if modes is not None:
        cmd += ["--modes", str(modes)]
    if output is not None:
        cmd += ["--output", str(output)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        lines = [ln for ln in (proc.stderr or proc.stdout).strip().splitlines() if ln.strip()]
        raise CliError(f"FMU build failed: {lines[-1] if lines else 'no message'}")
    print(proc.stdout.strip())


def cmd_build(args) -> None:
    build_fmus(args.model, args.modes, args.output)


# -- subcommand: simulate ---------------------------------------------------------------------------
CASE_OPTIONS = (
    ("modes", int, "number of sine modes N (default 4)"),
    ("material", str, "constitutive law: elastic, three-parameter (integral law, default) or "
                      "three-parameter-differential"),
    ("strain", str, "strain measure: local (default, the paper's) or averaged (Kirchhoff-Carrier)"),
    ("L", float, "span length [m] (default 1)"),
    ("rho", float, "density [kg/m3] (default 7860)"),
    ("A", float, "cross-section area [m2] (default 1.333e-6, k1 = 20)"),
    ("E1", float, "instantaneous modulus E1 [Pa] (default 3e10)"),
    ("E2", float, "Voigt spring modulus E2 [Pa] (default 3e10; 0 = fluid type)"),
    ("eta2", float, "Voigt dashpot viscosity [Pa s] (default 6.14e5, k3 = 1000)"),
    ("T0", float, "reference tension [N] (default 100)"),
    ("speed", float, "mean transport speed [m/s] (default 19.54 = 0.2 c2, the paper's Fig. 4)"),
    ("speed_amplitude", float, "speed fluctuation amplitude [m/s] (default 0)"),
    ("speed_frequency", float, "speed fluctuation frequency [Hz] (default 0)"),
    ("tension", float, "mean span tension [N] (default 100)"),
    ("tension_amplitude", float, "tension fluctuation amplitude [N] (default 0)"),
    ("tension_frequency", float, "tension fluctuation frequency [Hz] (default 0)"),
    ("duration", float, "simulated time [s] (default 0.1024 = tau 10)"),
    ("output_interval", float, "output and FMU communication step [s] (default 1e-4)"),
)


def _floats(text: str) -> list:
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def _case_from_args(args):
    from .case import Case, load_case
    overrides = {name: getattr(args, name) for name, _, _ in CASE_OPTIONS}
    overrides["f0"], overrides["df0"] = args.f0, args.df0
    if args.case is not None:
        return load_case(args.case, **overrides)
    return Case(**{k: v for k, v in overrides.items() if v is not None})


def cmd_simulate(args) -> None:
    from .runner import plot_amplitudes, run_core, run_fmu, write_csv
    case = _case_from_args(args)
    if case.speed + abs(case.speed_amplitude) >= case.critical_speed():
        print(f"warning: speed reaches {case.speed + abs(case.speed_amplitude):.4g} m/s, at or above the "
              f"critical speed {case.critical_speed():.4g} m/s: the linear string is unstable there",
              file=sys.stderr)
    progress = Progress(f"simulate ({args.engine})", enabled=not args.quiet)
    if args.engine == "core":
        result = run_core(case, progress)
    else:
        fmu = args.fmu
        if fmu is None:
            fmu = REPO / "models" / ("ViscoelasticString.fmu" if case.modes == 4 else f"ViscoelasticString_N{case.modes}.fmu")
            if not fmu.exists():
                print(f"building {fmu} ...", file=sys.stderr)
                build_fmus(["ViscoelasticString"], case.modes, fmu)
        elif not Path(fmu).exists():
            raise CliError(f"--fmu {str(fmu)!r} does not exist")
        result = run_fmu(case, fmu, progress)
    progress.close()
    out = Path(args.out)
    csv_path = write_csv(result, out / f"{args.name}.csv")
    png_path = plot_amplitudes(result, case, out / f"{args.name}.png")
    print(f"wrote {csv_path} and {png_path}")
    if not result.converged:
        print("warning: the modal series is not converged (top_energy_fraction above threshold): "
              "raise --modes or use --strain averaged", file=sys.stderr)


# -- subcommands: figures, validate -----------------------------------------------------------------
def _figure_selection(text: str):
    items = [t.strip() for t in text.split(",") if t.strip()]
    return [int(t) if t.isdigit() else t for t in items]


def cmd_figures(args) -> None:
    from ..studies.figures import reproduce_figures
    bar = Progress("figures", enabled=not args.quiet)
    files = reproduce_figures(args.out, which=args.only, quick=args.quick,
                              progress=lambda name, done, total: bar(done, total))
    bar.close()
    print(f"wrote {len(files)} files under {args.out}")


def cmd_validate(args) -> None:
    from ..studies.report import write_validation_report
    bar = Progress("validate", enabled=not args.quiet)
    path = write_validation_report(args.output, figures_dir=args.figures, quick=args.quick,
                                   progress=lambda name, done, total: bar(done, total))
    bar.close()
    print(f"wrote {path}")


# -- delegated subcommands: the studies keep their own parsers ----------------------------------------
#: subcommand -> (module, help); ``viscostring NAME ARGS`` runs module.main(ARGS).
DELEGATED = {
    "belt": ("viscostring.studies.belt",
             "belt-drive co-simulation: one run with time plots (run), the engine-speed resonance map on "
             "Dask (sweep)"),
    "stability": ("viscostring.studies.stability_maps",
                  "Floquet stability charts (chart), nonlinear saturation maps (saturation), the paper's "
                  "Figs. 9-10 verdicts (paper)"),
}


def _delegate(name: str, argv: list) -> int:
    import importlib
    module = importlib.import_module(DELEGATED[name][0])
    try:
        return module.main(argv, prog=f"viscostring {name}", parser_class=_Parser)
    except (ValueError, FloatingPointError, MemoryError, RuntimeError, OSError) as err:
        print(f"viscostring {name}: error: {err}", file=sys.stderr)
        return 1


# -- parser -----------------------------------------------------------------------------------------
class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error and exit code 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="viscostring", description="Viscoelastic travelling string (Fung, Huang & Chen 1997): "
                "simulation through the core solver or the FMI 2.0 FMU, the paper's figures, validation, "
                "belt-drive co-simulation and stability maps.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    b = sub.add_parser("build", help="build the FMUs (and the belt-drive SSP) into models/")
    b.add_argument("--model", action="append", choices=["ViscoelasticString", "BeltDrive"],
                   help="FMU to build (repeatable; default: all)")
    b.add_argument("--modes", type=int, help="number of sine modes N of the string FMU (default 4)")
    b.add_argument("--output", type=Path, help="path of the .fmu (only with one --model)")
    b.set_defaults(func=cmd_build)

    s = sub.add_parser("simulate", help="simulate one span (a case) and write CSV + PNG",
                       description="Simulate one span. Options override the TOML case file; defaults are "
                                   "the paper's Fig. 4 case in SI units. Writes OUT/NAME.csv and OUT/NAME.png.")
    s.add_argument("--case", type=Path, help="TOML case file (sections [string] [model] [initial] "
                                             "[excitation] [run], SI units)")
    s.add_argument("--engine", choices=["fmu", "core"], default="fmu",
                   help="fmu: through the ViscoelasticString FMU with fmpy (built if missing; default); "
                        "core: the Python solver directly")
    s.add_argument("--fmu", type=Path, help="FMU to use with --engine fmu (default models/ViscoelasticString.fmu)")
    for name, typ, text in CASE_OPTIONS:
        s.add_argument(f"--{name.replace('_', '-')}", dest=name, type=typ, help=text)
    s.add_argument("--f0", type=_floats, help="initial nondimensional modal amplitudes f1,f2,... (default 0.01)")
    s.add_argument("--df0", type=_floats, help="initial modal rates df/dtau (default 0)")
    s.add_argument("--out", default="out", help="output folder (default out/)")
    s.add_argument("--name", default="simulate", help="file name stem (default simulate)")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=cmd_simulate)

    f = sub.add_parser("figures", help="reproduce the paper's Figs. 3-10 (PNG + CSV), also converged in N")
    f.add_argument("--out", default="out/figures", help="output folder (default out/figures)")
    f.add_argument("--only", type=_figure_selection,
                   help="comma-separated figure numbers 3-10 or names (e.g. 5,fig6_converged); default all")
    f.add_argument("--quick", action="store_true", help="short runs (tau <= 4, N = 8): seconds, for a look")
    f.add_argument("--quiet", action="store_true", help="no progress bar")
    f.set_defaults(func=cmd_figures)

    v = sub.add_parser("validate", help="regenerate the validation report (VALIDATION.md)")
    v.add_argument("--output", default=str(REPO / "VALIDATION.md"), help="report path (default VALIDATION.md)")
    v.add_argument("--figures", default=None,
                   help="folder for the figures the page links to (default validation/figures beside the page)")
    v.add_argument("--quick", action="store_true", help="short runs (for a smoke test)")
    v.add_argument("--quiet", action="store_true", help="no progress bar")
    v.set_defaults(func=cmd_validate)

    for name, (_, text) in DELEGATED.items():
        sub.add_parser(name, help=text + f" (see viscostring {name} --help)", add_help=False)
    return p


def main(argv=None) -> int:
    """Entry point of the console script; returns the exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] in DELEGATED:
        return _delegate(argv[0], argv[1:])
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        args.func(args)
    except CliError as err:
        print(f"viscostring: error: {err}", file=sys.stderr)
        return 1
    except (ValueError, FloatingPointError, MemoryError, RuntimeError, OSError) as err:
        print(f"viscostring {args.command}: error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("viscostring: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
