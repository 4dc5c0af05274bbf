"""Build the project's FMUs into models/.

    python build_fmu.py                     # models/ViscoelasticString.fmu with 4 modes
    python build_fmu.py --modes 16 --output /tmp/String16.fmu
    python build_fmu.py --model BeltDrive --output /tmp/BeltDrive.fmu
    python build_fmu.py --kernel no         # the string FMU without its compiled kernel (numpy only)
    python build_fmu.py --backend native    # native C FMUs (no Python at run time) in models/native/
    python build_fmu.py --backend native --modes 16 --output /tmp/String16.fmu

Building all models (the default) also writes belt_drive.ssp beside the FMUs (models/ or
models/native/), the belt-drive system (BeltDrive + two ViscoelasticString spans) as an SSP
archive (viscostring.studies.belt) that holds the FMUs of that backend; its spans have
studies.belt.BELT_SPAN_MODES modes (a string FMU built for it), whatever --modes says.

Each pythonfmu FMU is a slave script in fmu_src/ plus its variable table; the generic machinery
(vendoring the package, configuration, documentation, checks) is viscostring.fmi.build. The
string FMU carries the compiled step kernel, built here from the package's C sources with the
install's own setuptools extension (``--kernel``); the output line says whether it does. The
native backend (``--backend native``: the C FMI layer and a model.c per model, the string on
the compiled step kernel, compiled with fmpy's CMake project) is viscostring.fmi.native.build.
Exit code 0 on success, 1 if a build or its checks failed, 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parent
SRC = ROOT / "fmu_src"
MODELS = ROOT / "models"
if str(SRC) not in sys.path:      # build from this checkout, whatever is installed
    sys.path.insert(0, str(SRC))


@dataclass(frozen=True)
class Target:
    """One buildable FMU: its slave script, its table, and its build options from the CLI."""

    name: str
    script: Path
    info: Callable[[], object]                    # lazy: imports the table only when needed
    options: Callable[[argparse.Namespace], dict]
    steps_string: bool = False                    # carries the compiled kernel

    def describe(self, options: dict) -> str:
        """What a build is, in words (``ViscoelasticString, 4 modes``)."""
        return ", ".join([self.name] + [f"{v} modes" if k == "n_modes" else f"{k} = {v}"
                                        for k, v in options.items()])


def _string_info():
    from viscostring.fmi.string_table import STRING_FMU
    return STRING_FMU


def _drive_info():
    from viscostring.fmi.drive_table import DRIVE_FMU
    return DRIVE_FMU


TARGETS = {
    "ViscoelasticString": Target("ViscoelasticString", SRC / "viscostring_string_slave.py",
                                 _string_info, lambda args: {"n_modes": args.modes}, steps_string=True),
    "BeltDrive": Target("BeltDrive", SRC / "viscostring_beltdrive_slave.py", _drive_info,
                        lambda args: {}),
}


def build(name: str, output: Path | None = None, folder: Path = MODELS, kernel: str = "auto",
          **options) -> Path:
    """Build the pythonfmu FMU ``name`` (a key of TARGETS) with build options (``kernel``:
    "auto", "yes" or "no" for the string FMU's compiled kernel); returns its path."""
    from viscostring.fmi.build import build_fmu
    target = TARGETS[name]
    output = Path(output) if output is not None else Path(folder) / f"{name}.fmu"
    return build_fmu(target.script, output, target.info(), options,
                     kernel=kernel if target.steps_string else None)


def built_line(name: str, path: Path, options: dict) -> str:
    """The build output line: what was written, and for the string FMU what steps it."""
    from viscostring.fmi import carried_kernel
    from viscostring.fmi.build import fmu_kernel
    what = TARGETS[name].describe(options)
    if TARGETS[name].steps_string:
        what += f"; {carried_kernel.describe(fmu_kernel(path))}"
    return f"wrote {path} ({what})"


def build_native(name: str, output: Path | None = None, folder: Path = MODELS / "native",
                 **options) -> Path:
    """Build the native (C) FMU ``name`` with build options; returns its path."""
    from viscostring.fmi.native.build import build_native_fmu
    output = Path(output) if output is not None else Path(folder) / f"{name}.fmu"
    return build_native_fmu(name, output, options)


#: backend -> (builder, subfolder of --dir for its FMUs and the belt-drive SSP)
BACKENDS = {"pythonfmu": (build, ""), "native": (build_native, "native")}


def _parser() -> argparse.ArgumentParser:
    from viscostring.fmi.string_table import DEFAULT_MODES
    p = argparse.ArgumentParser(description="Build the viscostring FMUs (FMI 2.0 co-simulation; "
                                            "pythonfmu, or native C with --backend native) into "
                                            "models/.")
    p.add_argument("--model", choices=sorted(TARGETS), action="append",
                   help="FMU to build (repeatable; default: all)")
    p.add_argument("--modes", type=int, default=DEFAULT_MODES,
                   help=f"number of sine modes N of the string (default {DEFAULT_MODES}); the "
                        f"FMU then has outputs f[1]..f[N]")
    p.add_argument("--kernel", choices=("auto", "yes", "no"), default="auto",
                   help="the string FMU's compiled step kernel (pythonfmu backend): auto (default) "
                        "builds it with the C compiler and carries it in the FMU, or says why not "
                        "and builds an FMU that runs on numpy; yes: fail without it; no: leave it out")
    p.add_argument("--backend", choices=tuple(BACKENDS), default="pythonfmu",
                   help="pythonfmu (default): Python slaves, need Python with numpy/scipy at run "
                        "time; native: C code compiled with the system C compiler, needs nothing "
                        "at run time (written to the native/ subfolder of --dir)")
    p.add_argument("--output", type=Path,
                   help="path of the .fmu to write (only with a single model, default "
                        "ViscoelasticString; default path models/<ModelName>.fmu)")
    p.add_argument("--dir", type=Path, default=MODELS,
                   help="folder of the FMUs and of belt_drive.ssp when building all (default "
                        "models/; the native backend writes into its native/ subfolder)")
    return p


def main(argv=None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    names = args.model or (["ViscoelasticString"] if args.output is not None else sorted(TARGETS))
    if args.output is not None and len(names) != 1:
        parser.error("--output needs exactly one --model")
    options = {}
    for name in names:              # every option checked before anything is written
        options[name] = TARGETS[name].options(args)
        try:
            TARGETS[name].info().resolve_config(options[name])
        except ValueError as exc:
            parser.error(f"--modes: {exc}" if "n_modes" in options[name] else str(exc))
    builder, subfolder = BACKENDS[args.backend]
    folder = args.dir / subfolder
    from viscostring.fmi.build import BuildError
    if args.backend == "native":
        from viscostring.fmi.native.build import find_tools
        try:
            find_tools()              # one line, before any work, when there is no compiler
        except BuildError as exc:
            print(f"build_fmu: {exc}", file=sys.stderr)
            return 1
    status = 0
    for name in names:
        try:
            extra = {"kernel": args.kernel} if args.backend == "pythonfmu" else {}
            path = builder(name, args.output, folder, **extra, **options[name])
        except (BuildError, ValueError) as exc:
            print(f"build_fmu: {name}: {exc}", file=sys.stderr)
            status = 1
            continue
        if args.backend == "native":
            print(f"wrote {path} ({TARGETS[name].describe(options[name])}, native)")
        else:
            print(built_line(name, path, options[name]))
    if status == 0 and args.output is None and {"ViscoelasticString", "BeltDrive"} <= set(names):
        try:
            ssp = _write_belt_system(args, builder, folder, options["ViscoelasticString"])
        except (BuildError, ValueError) as exc:
            print(f"build_fmu: belt_drive.ssp: {exc}", file=sys.stderr)
            return 1
        print(f"wrote {ssp} (the belt-drive system on the {args.backend} FMUs: BeltDrive and "
              f"two ViscoelasticString spans with {_belt_span_modes()} modes)")
    return status


def _belt_span_modes() -> int:
    from viscostring.studies.belt import BELT_SPAN_MODES as modes
    return modes


def _write_belt_system(args, builder, folder: Path, string_options: dict) -> Path:
    """belt_drive.ssp beside the FMUs; its spans have studies.belt.BELT_SPAN_MODES modes (the
    count that converges them), built for it unless the string FMU just built has that many."""
    import tempfile
    from viscostring.studies.belt import write_belt_ssp
    modes = _belt_span_modes()
    if string_options.get("n_modes") == modes:
        return write_belt_ssp(folder / "belt_drive.ssp", folder / "ViscoelasticString.fmu", folder / "BeltDrive.fmu")
    with tempfile.TemporaryDirectory() as tmp:
        extra = {"kernel": args.kernel} if args.backend == "pythonfmu" else {}
        span = builder("ViscoelasticString", Path(tmp) / "ViscoelasticString.fmu", Path(tmp), **extra,
                       **{**string_options, "n_modes": modes})
        return write_belt_ssp(folder / "belt_drive.ssp", span, folder / "BeltDrive.fmu")


if __name__ == "__main__":
    sys.exit(main())
