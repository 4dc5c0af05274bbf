"""Command-line tool ``viscostring``: subcommands over library calls (parsing only, then one call).

    viscostring simulate                 # the Fig. 4 case through the FMU -> out/simulate.{csv,png}
    viscostring simulate --engine core --case my_span.toml
    viscostring build --modes 8
    viscostring figures --out out/figures
    viscostring validate
    viscostring belt run --rpm 4630 | viscostring belt sweep
    viscostring stability chart ...

Options, units, defaults and help of ``simulate`` come from the case schema (``app.case``), whose
string fields come from the FMU's variable table. Exit codes and error style: ``app.options``
(0 success, 1 the work failed, 2 a usage error).
"""

from __future__ import annotations

import atexit
import os
import subprocess
import sys
from pathlib import Path

from . import cli_belt, cli_stability
from .options import (FAILED, OK, USAGE, Failure, Parser, Progress, UsageError, checked,
                      existing_file, flag, floats, option, warn)

#: Repository root when running from a source checkout (build_fmu.py and the slave scripts).
REPO = Path(__file__).resolve().parents[3]
PROG = "viscostring"

#: Exceptions of the library that mean "the work failed" (exit 1); anything else is a bug.
RUNTIME_ERRORS = (Failure, ValueError, FloatingPointError, MemoryError, RuntimeError, OSError)


# -- subcommand: build ------------------------------------------------------------------------------
def _build_script() -> Path:
    script = REPO / "build_fmu.py"
    if not script.exists():
        raise Failure("building FMUs needs the source checkout (build_fmu.py beside fmu_src/); "
                      "install with 'pip install -e .' from a clone")
    return script


def build_fmus(models=None, modes=None, output=None, folder=None, backend=None) -> str:
    """Run build_fmu.py in a subprocess (pythonfmu caches slave modules by name in-process);
    returns what it printed."""
    cmd = [sys.executable, str(_build_script())]
    for m in models or ():
        cmd += ["--model", m]
    for name, value in (("--modes", modes), ("--output", output), ("--dir", folder),
                        ("--backend", backend)):
        if value is not None:
            cmd += [name, str(value)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        lines = [ln for ln in (proc.stderr or proc.stdout).strip().splitlines() if ln.strip()]
        raise Failure(f"FMU build failed: {lines[-1] if lines else 'no message'}")
    return proc.stdout.strip()


def cmd_build(args) -> None:
    print(build_fmus(args.model, args.modes, args.output, args.dir, args.backend))


def _modes_type():
    from ..fmi.string_table import STRING_FMU

    def check(name, value):
        return STRING_FMU.resolve_config({"n_modes": value})["n_modes"]
    return checked(int, check, "modes")


# -- subcommand: simulate ---------------------------------------------------------------------------
def _case_values(args) -> dict:
    """Values given on the command line for the case fields (the parser's dests are field names)."""
    from .case import schema
    return {f.name: getattr(args, f.name) for f in schema() if getattr(args, f.name) is not None}


def _simulation_case(args):
    """The Case of the command line and case file; N from the FMU when --fmu is given and the
    mode count is set nowhere else."""
    from .case import Case, read_case_file
    from .runner import fmu_mode_count
    given = _case_values(args)
    values = {**(read_case_file(args.case) if args.case is not None else {}), **given}
    if args.engine == "fmu" and args.fmu is not None:
        n_fmu = fmu_mode_count(args.fmu)
        if "modes" not in values:
            values["modes"] = n_fmu
        elif values["modes"] != n_fmu:
            where = "--modes" if "modes" in given else f"the case file {str(args.case)!r}"
            raise UsageError(f"modes = {values['modes']} ({where}) but {str(args.fmu)!r} was built with "
                             f"{n_fmu} modes: drop the mode count or rebuild with --modes")
    try:
        return Case(**values)
    except ValueError as exc:
        if args.case is not None:
            raise Failure(f"case file {str(args.case)!r} with the options given: {exc}") from None
        raise UsageError(str(exc)) from None


def cmd_simulate(args) -> None:
    from .runner import convergence_messages, plot_amplitudes, run_core, run_fmu, write_csv
    case = _simulation_case(args)
    prog = f"{PROG} simulate"
    if case.speed + abs(case.speed_amplitude) >= case.critical_speed():
        warn(prog, f"speed reaches {case.speed + abs(case.speed_amplitude):.4g} m/s, at or above the "
                   f"critical speed {case.critical_speed():.4g} m/s: the linear string is unstable there")
    progress = Progress(f"simulate ({args.engine})", enabled=not args.quiet)
    if args.engine == "core":
        result = run_core(case, progress)
    else:
        fmu = args.fmu
        if fmu is None:
            fmu = REPO / "models" / ("ViscoelasticString.fmu" if case.modes == 4
                                     else f"ViscoelasticString_N{case.modes}.fmu")
            if not fmu.exists():
                print(f"building {fmu} ...", file=sys.stderr)
                build_fmus(["ViscoelasticString"], case.modes, fmu)
        result = run_fmu(case, fmu, progress)
    progress.close()
    if result.engine == "fmu":
        if result.backend == "c":
            print(result.backend_note)
        else:
            warn(prog, result.backend_note)
    out = Path(args.out)
    csv_path = write_csv(result, out / f"{args.name}.csv")
    png_path = plot_amplitudes(result, case, out / f"{args.name}.png")
    print(f"wrote {csv_path} and {png_path}")
    for message in convergence_messages(result, case):
        warn(prog, message)


def _add_case_options(parser) -> None:
    from .case import check_field, schema
    convert = {float: float, int: int, str: str, list: floats}
    for f in schema():
        kw = {"type": checked(convert[f.kind], check_field, f.name)}
        if f.choices:
            kw = {"choices": f.choices}
        if f.kind is list:
            kw["metavar"] = "V1,V2,..."
        option(parser, f"--{f.name.replace('_', '-')}", dest=f.name, help=f.help, unit=f.unit,
               show=f.default, **kw)


# -- subcommands: figures, validate -----------------------------------------------------------------
def _figure_selection(text: str):
    items = [t.strip() for t in text.split(",") if t.strip()]
    return [int(t) if t.isdigit() else t for t in items]


def _with_progress(label: str, quiet: bool, work):
    """``work(progress)`` with a progress bar fed as progress(name, done, total)."""
    bar = Progress(label, enabled=not quiet)
    try:
        return work(lambda name, done, total: bar(done, total))
    finally:
        bar.close()


def cmd_figures(args) -> None:
    from ..studies.figure_output import reproduce_figures
    files = _with_progress("figures", args.quiet, lambda progress: reproduce_figures(
        args.out, which=args.only, quick=args.quick, progress=progress))
    print(f"wrote {len(files)} files under {args.out}")


def cmd_validate(args) -> None:
    from ..studies.report_page import write_validation_report
    path = _with_progress("validate", args.quiet, lambda progress: write_validation_report(
        args.output, figures_dir=args.figures, quick=args.quick, progress=progress))
    print(f"wrote {path}")


# -- parser -----------------------------------------------------------------------------------------
def build_parser() -> Parser:
    from ..fmi.string_table import DEFAULT_MODES
    p = Parser(prog=PROG, description="Viscoelastic travelling string (Fung, Huang & Chen 1997): "
               "simulation through the core solver or the FMI 2.0 FMU, the paper's figures, validation, "
               "belt-drive co-simulation and stability maps. Exit codes: 0 success, 1 the work failed, "
               "2 a usage error.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True

    b = sub.add_parser("build", help="build the FMUs (and the belt-drive SSP) into models/",
                       description="Build the FMUs with build_fmu.py (a source checkout is needed): "
                                   "pythonfmu FMUs (need Python with numpy and scipy at run time) "
                                   "or, with --backend native, FMUs compiled from C with the system "
                                   "C compiler (need nothing at run time) into models/native/.")
    b.add_argument("--model", action="append", choices=["ViscoelasticString", "BeltDrive"],
                   help="FMU to build, repeatable (default: all, and the belt-drive SSP)")
    option(b, "--modes", type=_modes_type(), help="number of sine modes N of the string FMU",
           show=DEFAULT_MODES)
    option(b, "--backend", choices=["pythonfmu", "native"], default="pythonfmu",
           help="pythonfmu: Python slaves; native: C code compiled with the system C compiler "
                "(written to the native/ subfolder of --dir)")
    option(b, "--output", type=Path, help="path of the .fmu (one model; without --model the "
                                          "ViscoelasticString FMU)", show="models/<ModelName>.fmu")
    option(b, "--dir", type=Path, help="folder of the FMUs and the SSP when building all "
                                       "(native: its native/ subfolder)", show="models/")
    b.set_defaults(func=cmd_build)

    s = sub.add_parser("simulate", help="simulate one span (a case) and write CSV + PNG",
                       description="Simulate one span. Options override the TOML case file; defaults are "
                                   "the paper's Fig. 4 case in SI units. Writes OUT/NAME.csv and OUT/NAME.png.")
    option(s, "--case", type=existing_file, help="TOML case file (sections [string] [model] [initial] "
                                                 "[excitation] [run], SI units; every key optional)")
    option(s, "--engine", choices=["fmu", "core"], default="fmu",
           help="fmu: through the ViscoelasticString FMU with fmpy (built if missing); core: the "
                "Python solver directly")
    option(s, "--fmu", type=existing_file, help="FMU to use with --engine fmu; its mode count is used "
                                                "when --modes is not given",
           show="models/ViscoelasticString.fmu, built if missing")
    _add_case_options(s)
    option(s, "--out", default="out", help="output folder")
    option(s, "--name", default="simulate", help="file name stem")
    flag(s, "--quiet", help="no progress bar")
    s.set_defaults(func=cmd_simulate)

    f = sub.add_parser("figures", help="reproduce the paper's Figs. 3-10 (PNG + CSV), also converged in N")
    option(f, "--out", default="out/figures", help="output folder")
    option(f, "--only", type=_figure_selection, show="all",
           help="comma-separated figure numbers 3-10 or names (e.g. 5,fig6_converged)")
    flag(f, "--quick", help="short runs (tau <= 4, N = 8): seconds, for a look")
    flag(f, "--quiet", help="no progress bar")
    f.set_defaults(func=cmd_figures)

    v = sub.add_parser("validate", help="regenerate the validation report (VALIDATION.md, about 3 minutes)")
    option(v, "--output", default=str(REPO / "VALIDATION.md"), help="report path", show="VALIDATION.md")
    option(v, "--figures", show="validation/figures beside the page",
           help="folder for the figures the page links to")
    flag(v, "--quick", help="short runs (for a smoke test)")
    flag(v, "--quiet", help="no progress bar")
    v.set_defaults(func=cmd_validate)

    cli_belt.add_commands(sub, REPO)
    cli_stability.add_commands(sub)
    return p


def main(argv=None) -> int:
    """Parse ``argv`` and run the subcommand; returns the exit code (see ``app.options``)."""
    parser = build_parser()
    args = parser.parse_args(sys.argv[1:] if argv is None else list(argv))
    prog = " ".join([PROG, args.command] + ([args.subcommand] if getattr(args, "subcommand", None) else []))
    try:
        return args.func(args) or OK
    except UsageError as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return USAGE
    except RUNTIME_ERRORS as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return FAILED
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130


def run() -> None:
    """Console-script entry point: :func:`main`, then exit with its code.

    A process that ran a pythonfmu FMU exits without the C-level exit handlers: pythonfmu 0.7's
    library finalizer reads its interpreter state after the C++ exit handlers have freed it
    (valgrind: invalid read in ``finalizePythonInterpreter``), which aborts some runs with
    ``corrupted double-linked list`` and exit code 134 after all the work is done. Python's own
    exit functions still run and the output is flushed.
    """
    code = main()
    if "pythonfmu" in sys.modules:
        atexit._run_exitfuncs()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    run()
