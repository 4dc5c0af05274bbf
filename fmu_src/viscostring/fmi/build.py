"""Build an FMU from any table slave script: vendor the package, write the build configuration
and the documentation page, let pythonfmu assemble the archive, then check the result.

The slave's own ``to_xml`` writes the complete modelDescription (see ``xml``); this module only
supplies what pythonfmu cannot: the package copy in resources/, the configuration (array sizes)
the slave reads at run time, documentation/index.html, the compiled kernel for FMUs that step
the string (built here from the package's C sources, see ``carried_kernel``), and a post-build
check.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import zipfile
from pathlib import Path
from typing import Mapping
from xml.etree import ElementTree

from ..core.kernel.extension import (HEADERS, LIBRARY_STEM, SOURCES, KernelBuildError, build_library,
                                     sources_digest)
from . import carried_kernel
from .docs import documentation_html
from .table import ModelInfo

#: The package folder vendored into every FMU (this package).
PACKAGE_DIR = Path(__file__).resolve().parents[1]
#: Never vendored: caches, and a kernel library built in place by an editable install (the FMU
#: carries the one built for it, under resources/kernel/).
_IGNORE = shutil.ignore_patterns("__pycache__", "*.pyc", "*.pyo", "*.egg-info", f"{LIBRARY_STEM}.*")
#: ``kernel`` choices of build_fmu: build it and carry it if a C compiler works (else say why and
#: build without), require it (a failed kernel build fails the FMU build), leave it out.
KERNEL_CHOICES = ("auto", "yes", "no")


class BuildError(RuntimeError):
    """The FMU could not be built, or the built FMU failed its checks."""


def build_fmu(script: str | Path, output: str | Path, info: ModelInfo,
              options: Mapping[str, int] | None = None, *, package_dir: str | Path = PACKAGE_DIR,
              check: bool = True, kernel: str | None = None) -> Path:
    """Build one FMU.

    Parameters
    ----------
    script : path
        The pythonfmu slave script (a TableSlave subclass whose ``info`` is ``info``).
    output : path
        The .fmu file to write (parent folders are created).
    info : ModelInfo
        The slave's table (for the configuration and the documentation).
    options : mapping, optional
        Build options of ``info.config`` (e.g. ``{"n_modes": 8}``).
    package_dir : path
        Package folder copied into resources/ (default: viscostring itself).
    check : bool
        Validate the result (archive contents; ``fmpy`` validation if fmpy is installed).
    kernel : {"auto", "yes", "no"} or None
        For an FMU that steps the string: compile the kernel from the package copy's C sources
        and carry it in resources/kernel/ ("auto": if a C compiler works, otherwise the manifest
        records why not; "yes": or fail with BuildError; "no": leave it out, the manifest says
        so). None (default): an FMU that has no use for the kernel; nothing is added.

    Returns
    -------
    Path of the written FMU.
    """
    from pythonfmu.builder import FmuBuilder   # build-time dependency only

    script = Path(script).resolve()
    output = Path(output).resolve()
    if output.suffix != ".fmu":
        raise BuildError(f"output must be a .fmu file, got {str(output)!r}")
    package_dir = Path(package_dir).resolve()
    if not (package_dir / "__init__.py").is_file():
        raise BuildError(f"package_dir {str(package_dir)!r} is not a Python package")
    if kernel is not None and kernel not in KERNEL_CHOICES:
        raise BuildError(f"kernel must be one of {KERNEL_CHOICES} or None, got {kernel!r}")
    config = info.resolve_config(options)
    output.parent.mkdir(parents=True, exist_ok=True)
    # built and checked under a temporary name, then moved into place: a failed build leaves an
    # existing FMU at ``output`` untouched
    partial = output.with_name(f".{output.stem}.building-{os.getpid()}.fmu")
    try:
        with tempfile.TemporaryDirectory(prefix="fmu_build_") as tmp:
            stage = Path(tmp)
            package = stage / package_dir.name
            shutil.copytree(package_dir, package, ignore=_IGNORE)
            config_file = stage / info.config_file
            config_file.write_text(json.dumps(config, indent=1) + "\n")
            docs = stage / "documentation"
            docs.mkdir()
            (docs / "index.html").write_text(documentation_html(info, config), encoding="utf-8")
            project_files = [package, config_file]
            if kernel is not None:
                project_files.append(_stage_kernel(stage, package / "core" / "kernel", kernel))
            built = Path(FmuBuilder.build_FMU(script, dest=partial, project_files=project_files,
                                              documentation_folder=docs))
        if built.resolve() != partial.resolve():
            raise BuildError(f"pythonfmu wrote {built}, expected {partial}")
        if check:
            problems = check_fmu(partial, info, config, package_name=package_dir.name,
                                 kernel=kernel is not None)
            if problems:
                raise BuildError(f"{output.name} failed its checks:\n  " + "\n  ".join(problems))
        os.replace(partial, output)
    finally:
        partial.unlink(missing_ok=True)
    return output


def _stage_kernel(stage: Path, source_dir: Path, mode: str) -> Path:
    """Build the kernel from ``source_dir`` into ``stage/kernel`` (mode as build_fmu's
    ``kernel``) with its manifest; returns the folder (it becomes resources/kernel)."""
    folder = stage / carried_kernel.FOLDER
    if mode == "no":
        carried_kernel.write(stage, None, "left out: build_fmu.py --kernel no", source_dir)
        return folder
    with tempfile.TemporaryDirectory(prefix="vs_kernel_") as tmp:
        try:
            library = build_library(tmp, source_dir)
        except KernelBuildError as exc:
            if mode == "yes":
                raise BuildError(f"the compiled kernel could not be built: {exc}") from None
            carried_kernel.write(stage, None, str(exc), source_dir)
            return folder
        carried_kernel.write(stage, library, "built by build_fmu.py", source_dir)
    return folder


def fmu_kernel(path: str | Path) -> dict | None:
    """The kernel manifest of a built FMU (resources/kernel/kernel.json), None if it has none."""
    with zipfile.ZipFile(path) as zf:
        name = f"resources/{carried_kernel.FOLDER}/{carried_kernel.MANIFEST}"
        return json.loads(zf.read(name)) if name in zf.namelist() else None


def check_fmu(path: str | Path, info: ModelInfo, config: Mapping[str, int] | None = None,
              package_name: str = PACKAGE_DIR.name, kernel: bool = False) -> list[str]:
    """Problems of a built FMU: missing parts, a modelDescription that does not match the table,
    (``kernel``) a kernel manifest that does not match the carried sources or names a missing
    library, and (if fmpy is installed) fmpy's validation. An empty list means none found."""
    config = info.resolve_config(config)
    problems = []
    with zipfile.ZipFile(path) as zf:
        names = set(zf.namelist())
        required = ["modelDescription.xml", "documentation/index.html",
                    f"resources/{info.config_file}", f"resources/{package_name}/__init__.py",
                    "resources/slavemodule.txt"]
        problems += [f"missing {n}" for n in required if n not in names]
        if not any(n.startswith("binaries/") for n in names):
            problems.append("no binaries/ in the archive")
        if "modelDescription.xml" in names:
            root = ElementTree.fromstring(zf.read("modelDescription.xml"))
            if root.get("modelName") != info.model_name:
                problems.append(f"modelName is {root.get('modelName')!r}, expected {info.model_name!r}")
            got = [sv.get("name") for sv in root.iter("ScalarVariable")]
            want = [s.name for s in info.expand(config)]
            if got != want:
                problems.append("the modelDescription variables differ from the table")
        if f"resources/{info.config_file}" in names:
            stored = json.loads(zf.read(f"resources/{info.config_file}"))
            if stored != config:
                problems.append(f"resources/{info.config_file} holds {stored}, expected {config}")
        if kernel:
            problems += _kernel_problems(zf, names, package_name)
    try:
        from fmpy.validation import validate_fmu
    except ImportError:
        return problems
    problems += [f"fmpy: {p}" for p in validate_fmu(str(path))]
    return problems


def _kernel_problems(zf: zipfile.ZipFile, names: set, package_name: str) -> list[str]:
    """The carried kernel against the carried sources: the manifest exists, every library it
    names is in the archive, and it was built from the C sources in the package copy."""
    folder = f"resources/{carried_kernel.FOLDER}"
    manifest_name = f"{folder}/{carried_kernel.MANIFEST}"
    if manifest_name not in names:
        return [f"missing {manifest_name}"]
    manifest = json.loads(zf.read(manifest_name))
    problems = [f"{manifest_name} names {folder}/{rel}, which is not in the archive"
                for rel in (manifest.get("libraries") or {}).values() if f"{folder}/{rel}" not in names]
    with tempfile.TemporaryDirectory(prefix="fmu_check_") as tmp:
        sources = Path(tmp)
        for name in SOURCES + HEADERS:
            member = f"resources/{package_name}/core/kernel/{name}"
            if member not in names:
                return problems + [f"missing {member}"]
            (sources / name).write_bytes(zf.read(member))
        if manifest.get("sources_sha256") != sources_digest(sources):
            problems.append(f"{manifest_name}: the kernel was built from other sources than the "
                            f"package copy carries")
    return problems
