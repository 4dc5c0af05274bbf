"""Build a native FMU: stage the source FMU, compile it with fmpy's CMake project, zip, check.

Staging writes everything an FMU needs into one folder: ``sources/`` (the FMI layer, the model's
``model.c``, the generated variable table of ``codegen`` and the FMI 2.0 headers fmpy ships),
a modelDescription.xml from the same table as the pythonfmu build (``fmi.xml``) that lists the C
files in <SourceFiles>, and documentation/index.html (``fmi.docs``). The binary is then compiled
from that folder exactly as a user rebuilding the source FMU would (``fmpy.build``: fmpy's
``c-code/CMakeLists.txt`` and its cache settings), here as strict ISO C99 with all warnings as
errors, and installed into ``binaries/<platform>/``.

    python -m viscostring.fmi.native.build Nothing /tmp/Nothing.fmu   # tests and benchmarks
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping
from xml.etree import ElementTree

from ... import __version__
from ..build import BuildError
from ..docs import documentation_html
from ..table import ModelInfo
from ..xml import model_description, to_bytes
from . import codegen

C_DIR = Path(__file__).resolve().parent / "c"
#: The FMI layer's files, the same for every model.
LAYER_SOURCES = ("vs_fmi2.c", "vs_state.c", "vs_util.c")
LAYER_HEADERS = ("vs_layer.h", "vs_model.h", "vs_table.h")
#: The FMI 2.0 headers, copied from fmpy's c-code folder into sources/.
FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
#: CMake settings of the build (added to fmpy's): ISO C99, warnings are errors, libm linked (a
#: C host that does not link libm itself can still load the FMU).
CMAKE_OPTIONS = {
    "CMAKE_C_STANDARD:STRING": "99",
    "CMAKE_C_STANDARD_REQUIRED:BOOL": "ON",
    "CMAKE_C_EXTENSIONS:BOOL": "OFF",
    "CMAKE_COMPILE_WARNING_AS_ERROR:BOOL": "ON",
}
if os.name != "nt":
    CMAKE_OPTIONS["CMAKE_C_STANDARD_LIBRARIES:STRING"] = "-lm"
    # no fused multiply-adds: the string model and the step kernel keep numpy's bits (GCC in ISO
    # mode contracts nothing anyway; Clang would contract within expressions)
    CMAKE_OPTIONS["CMAKE_C_FLAGS:STRING"] = "-ffp-contract=off"
GENERATION_TOOL = f"viscostring {__version__} (native FMI 2.0 C layer, fmi/native)"


@dataclass(frozen=True)
class NativeTarget:
    """One natively buildable model.

    ``info`` gives its table; its physics is ``c/models/<name>/model.c`` (vs_model.h);
    ``constants`` are numbers shared with the Python side, written into model_variables.h;
    ``extra_sources`` are further C files and headers the model needs (e.g. the compiled step
    kernel of core/kernel), copied into sources/ beside it (the .c files are compiled).
    """

    name: str
    info: Callable[[], ModelInfo]
    constants: Callable[[], Mapping[str, float]] = dict
    extra_sources: Callable[[], tuple[Path, ...]] = tuple

    @property
    def model_source(self) -> Path:
        return C_DIR / "models" / self.name / "model.c"

    def sources(self) -> list[Path]:
        """Every file of the model's own (layer files excluded)."""
        return [self.model_source, *self.extra_sources()]


def _drive_info() -> ModelInfo:
    from ..drive_table import DRIVE_FMU
    return DRIVE_FMU


def _drive_constants() -> dict:
    from ...core.belt_drive import DEFAULT_MAX_STEP, TIME_EPS
    return {"VS_BELT_DEFAULT_MAX_STEP": DEFAULT_MAX_STEP, "VS_BELT_TIME_EPS": TIME_EPS}


def _string_info() -> ModelInfo:
    from ..string_table import STRING_FMU
    return STRING_FMU


#: Material and strain codes the native string model (c/models/ViscoelasticString) handles.
STRING_MATERIAL_CODES = (0, 1, 2)
STRING_STRAIN_CODES = (0, 1)
STRING_FRAME_CODES = (0, 1)


def _string_constants() -> dict:
    """The numbers the native string model shares with the Python side: the automatic step
    (core.integrate; the truncation monitor's constants are vs_truncation.h's), and the kernel law and strain of each
    material and strain code (from the registries and the kernel binding's coverage rule)."""
    from ...core import integrate, kernel
    from ...core.materials import REGISTRY
    from ...core import material_frame
    from ...core.model import FRAME_REGISTRY, STRAIN_REGISTRY
    from ...core.parameters import FIG4
    codes = (tuple(k.code for k in REGISTRY), tuple(k.code for k in STRAIN_REGISTRY),
             tuple(k.code for k in FRAME_REGISTRY))
    if codes != (STRING_MATERIAL_CODES, STRING_STRAIN_CODES, STRING_FRAME_CODES):
        raise BuildError(f"the native string model handles material codes {STRING_MATERIAL_CODES}, "
                         f"strain codes {STRING_STRAIN_CODES} and frame codes {STRING_FRAME_CODES}; "
                         f"the registries have {codes}")
    out = {"VS_STRING_STEPS_PER_RADIAN": integrate.STEPS_PER_RADIAN,
           "VS_STRING_STIFFENING_MARGIN": integrate.STIFFENING_MARGIN,
           "VS_STRING_MAX_AUTO_STEP": integrate.MAX_AUTO_STEP,
           "VS_STRING_ETD_STIFF_FACTOR": integrate.ETD_STIFF_FACTOR,
           # the material frame's inflow record: first capacity, and material_frame.record_reserve
           "VS_STRING_INITIAL_RECORD_CAPACITY": material_frame.INITIAL_RECORD_CAPACITY,
           "VS_STRING_RECORD_AGE_CUTOFF": material_frame.AGE_CUTOFF,
           "VS_STRING_RECORD_MARGIN": material_frame.RECORD_MARGIN}
    for kind in REGISTRY:
        law = kernel.COVERED_MATERIALS.get(type(kind.build(FIG4, "linear")))
        if law is None:
            raise BuildError(f"material {kind.code} ({kind.name}) is not covered by the step kernel")
        out[f"VS_STRING_LAW_OF_MATERIAL_{kind.code}"] = law
    for kind in STRAIN_REGISTRY:
        out[f"VS_STRING_KERNEL_STRAIN_{kind.code}"] = kernel.STRAINS[kind.name]
    for kind in FRAME_REGISTRY:      # the binding passes the registry's code (vs_kernel.h VS_FRAME_*)
        out[f"VS_STRING_KERNEL_FRAME_{kind.code}"] = kind.code
    return out


def _kernel_sources() -> tuple[Path, ...]:
    from ...core.kernel.extension import HEADERS, SOURCE_DIR, SOURCES
    return tuple(SOURCE_DIR / name for name in SOURCES + HEADERS)


def _nothing_info() -> ModelInfo:
    from .nothing_table import NOTHING_FMU
    return NOTHING_FMU


TARGETS = {
    "BeltDrive": NativeTarget("BeltDrive", _drive_info, _drive_constants),
    "ViscoelasticString": NativeTarget("ViscoelasticString", _string_info, _string_constants,
                                       _kernel_sources),
    "Nothing": NativeTarget("Nothing", _nothing_info),
}


def native_capabilities(info: ModelInfo) -> dict:
    """CoSimulation attributes of the native build: no execution tool needed, and the host's
    memory callbacks are used (canNotUseMemoryManagementFunctions = false)."""
    caps = {k: v for k, v in info.capabilities.items() if k != "needsExecutionTool"}
    caps["canNotUseMemoryManagementFunctions"] = False
    return caps


def _source_digest(target: NativeTarget) -> str:
    h = hashlib.sha256()
    for path in [C_DIR / n for n in LAYER_SOURCES + LAYER_HEADERS] + target.sources():
        h.update(path.name.encode() + b"\0" + path.read_bytes())
    return h.hexdigest()


def native_guid(target: NativeTarget, config: Mapping[str, int]) -> str:
    """A GUID determined by the sources and the table: the same build gives the same GUID."""
    info = target.info()
    key = (f"viscostring-native/{__version__}/{info.model_name}/{sorted(config.items())}/"
           f"{codegen.layout_hash(info, config):016x}/{sorted(target.constants().items())}/"
           f"{_source_digest(target)}")
    return "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, key)) + "}"


def _fmpy_c_code() -> Path:
    import fmpy
    return Path(fmpy.__file__).resolve().parent / "c-code"


def stage(target: NativeTarget, folder: Path, config: Mapping[str, int]) -> list[str]:
    """Write the source FMU of ``target`` into ``folder``; returns the C files it compiles."""
    info = target.info()
    guid = native_guid(target, config)
    sources = folder / "sources"
    sources.mkdir(parents=True)
    for name in LAYER_SOURCES + LAYER_HEADERS:
        shutil.copyfile(C_DIR / name, sources / name)
    shutil.copyfile(target.model_source, sources / "model.c")
    extra = target.extra_sources()
    for path in extra:
        if (sources / path.name).exists():
            raise BuildError(f"{path.name} of {target.name} clashes with a file of sources/")
        shutil.copyfile(path, sources / path.name)
    for name in FMI_HEADERS:
        shutil.copyfile(_fmpy_c_code() / name, sources / name)
    (sources / codegen.HEADER).write_text(codegen.header(info, config, constants=target.constants()))
    (sources / codegen.SOURCE).write_text(codegen.source(info, config, guid=guid))
    c_files = sorted(LAYER_SOURCES + ("model.c", codegen.SOURCE)
                     + tuple(p.name for p in extra if p.suffix == ".c"))
    root = model_description(info, config, guid=guid, generation_tool=GENERATION_TOOL,
                             capabilities=native_capabilities(info), source_files=c_files)
    (folder / "modelDescription.xml").write_bytes(to_bytes(root))
    (folder / "documentation").mkdir()
    (folder / "documentation" / "index.html").write_text(
        documentation_html(info, config, backend="native"), encoding="utf-8")
    return c_files


def find_tools() -> tuple[str, str]:
    """(cmake, C compiler) executables; BuildError saying what is missing."""
    bin_dir = str(Path(sys.executable).parent)     # the venv's cmake (a dependency of fmpy)
    cmake = shutil.which("cmake", path=bin_dir + os.pathsep + os.environ.get("PATH", ""))
    if cmake is None:
        raise BuildError("--backend native needs CMake (pip install cmake, or the system's)")
    wanted = os.environ.get("CC")
    candidates = [wanted] if wanted else ["cc", "gcc", "clang"]
    for name in candidates:
        found = shutil.which(name)
        if found:
            return cmake, found
    raise BuildError(f"no C compiler found ({'CC=' + wanted if wanted else 'cc, gcc, clang'}): "
                     f"--backend native compiles the FMU's C sources (install gcc or clang, or "
                     f"set CC)")


def compile_binary(folder: Path, *, cmake_options: Mapping[str, str] | None = None) -> Path:
    """Compile the staged source FMU in ``folder`` with fmpy's CMake project; returns the
    binary in folder/binaries/<platform>/."""
    from fmpy import platform, sharedLibraryExtension
    from fmpy.build import create_cmake_settings
    cmake, compiler = find_tools()
    options = dict(CMAKE_OPTIONS)
    options.update(cmake_options or {})
    env = dict(os.environ, CC=compiler)
    with tempfile.TemporaryDirectory(prefix="vs_native_build_") as build_dir:
        create_cmake_settings(folder, build_dir, configuration="Release", all_warnings=True,
                              cmake_options=options)
        for command in ([cmake, "-S", str(_fmpy_c_code()), "-B", build_dir],
                        [cmake, "--build", build_dir, "--target", "install", "--config",
                         "Release"]):
            proc = subprocess.run(command, capture_output=True, text=True, env=env)
            if proc.returncode != 0:
                log = (proc.stdout + proc.stderr).strip().splitlines()
                raise BuildError(f"compiling {folder.name} failed ({' '.join(command[:2])}):\n  "
                                 + "\n  ".join(log[-25:]))
    md = ElementTree.parse(folder / "modelDescription.xml").getroot()
    identifier = md.find("CoSimulation").get("modelIdentifier")
    binary = folder / "binaries" / platform / f"{identifier}{sharedLibraryExtension}"
    if not binary.is_file():
        raise BuildError(f"CMake did not install {binary.relative_to(folder)}")
    return binary


def _zip(folder: Path, output: Path) -> None:
    files = sorted(p for p in folder.rglob("*") if p.is_file())
    with zipfile.ZipFile(output, "w", zipfile.ZIP_DEFLATED) as zf:
        for path in files:
            zf.write(path, path.relative_to(folder).as_posix())


def build_native_fmu(name: str, output: str | Path, options: Mapping[str, int] | None = None, *,
                     check: bool = True) -> Path:
    """Build the native FMU ``name`` (a key of TARGETS) into ``output``.

    Parameters
    ----------
    name : str
        Model name ("BeltDrive", "ViscoelasticString", "Nothing").
    output : path
        The .fmu file to write (parent folders are created).
    options : mapping, optional
        Build options of the model's table (array sizes: ``{"n_modes": N}`` for the string).
    check : bool
        Check the archive and the modelDescription against the table, and run fmpy's validation.

    Returns
    -------
    Path of the written FMU.
    """
    if name not in TARGETS:
        raise BuildError(f"no native build of {name!r} (native models: {sorted(TARGETS)})")
    target = TARGETS[name]
    output = Path(output).resolve()
    if output.suffix != ".fmu":
        raise BuildError(f"output must be a .fmu file, got {str(output)!r}")
    info = target.info()
    config = info.resolve_config(options)
    find_tools()                                     # fail early, before any work
    output.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="vs_native_fmu_") as tmp:
        folder = Path(tmp) / name
        stage(target, folder, config)
        compile_binary(folder)
        if output.exists():
            output.unlink()
        _zip(folder, output)
    if check:
        problems = check_native_fmu(output, info, config)
        if problems:
            raise BuildError(f"{output.name} failed its checks:\n  " + "\n  ".join(problems))
    return output


def check_native_fmu(path: str | Path, info: ModelInfo,
                     config: Mapping[str, int] | None = None) -> list[str]:
    """Problems of a built native FMU (empty list: none found): missing parts, source files
    listed but absent, variables that differ from the table, fmpy's validation."""
    from fmpy import platform, sharedLibraryExtension
    from fmpy.validation import validate_fmu
    config = info.resolve_config(config)
    problems = []
    with zipfile.ZipFile(path) as zf:
        names = set(zf.namelist())
        binary = f"binaries/{platform}/{info.model_name}{sharedLibraryExtension}"
        required = ["modelDescription.xml", "documentation/index.html", binary,
                    f"sources/{codegen.HEADER}", f"sources/{codegen.SOURCE}"]
        problems += [f"missing {n}" for n in required if n not in names]
        if "modelDescription.xml" in names:
            root = ElementTree.fromstring(zf.read("modelDescription.xml"))
            listed = [f.get("name") for f in root.iter("File")]
            problems += [f"<SourceFiles> lists {n}, which is not in sources/" for n in listed
                         if f"sources/{n}" not in names]
            if not listed:
                problems.append("no <SourceFiles> in the modelDescription")
            got = [sv.get("name") for sv in root.iter("ScalarVariable")]
            if got != [s.name for s in info.expand(config)]:
                problems.append("the modelDescription variables differ from the table")
    problems += [f"fmpy: {p}" for p in validate_fmu(str(path))]
    return problems


def main(argv: list[str] | None = None) -> int:
    """``python -m viscostring.fmi.native.build MODEL OUTPUT``: build one native FMU."""
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 2:
        print("usage: python -m viscostring.fmi.native.build MODEL OUTPUT.fmu "
              f"(MODEL: {', '.join(sorted(TARGETS))})", file=sys.stderr)
        return 2
    try:
        print(f"wrote {build_native_fmu(argv[0], argv[1])}")
    except (BuildError, ValueError) as exc:
        print(f"build: {argv[0]}: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
