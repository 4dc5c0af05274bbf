"""Build an FMU from any table slave script: vendor the package, write the build configuration
and the documentation page, let pythonfmu assemble the archive, then check the result.

The slave's own ``to_xml`` writes the complete modelDescription (see ``xml``); this module only
supplies what pythonfmu cannot: the package copy in resources/, the configuration (array sizes)
the slave reads at run time, documentation/index.html, and a post-build check.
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

from .docs import documentation_html
from .table import ModelInfo

#: The package folder vendored into every FMU (this package).
PACKAGE_DIR = Path(__file__).resolve().parents[1]
_IGNORE = shutil.ignore_patterns("__pycache__", "*.pyc", "*.pyo", "*.egg-info")


class BuildError(RuntimeError):
    """The FMU could not be built, or the built FMU failed its checks."""


def build_fmu(script: str | Path, output: str | Path, info: ModelInfo,
              options: Mapping[str, int] | None = None, *, package_dir: str | Path = PACKAGE_DIR,
              check: bool = True) -> Path:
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
            built = Path(FmuBuilder.build_FMU(script, dest=partial, project_files=[package, config_file],
                                              documentation_folder=docs))
        if built.resolve() != partial.resolve():
            raise BuildError(f"pythonfmu wrote {built}, expected {partial}")
        if check:
            problems = check_fmu(partial, info, config, package_name=package_dir.name)
            if problems:
                raise BuildError(f"{output.name} failed its checks:\n  " + "\n  ".join(problems))
        os.replace(partial, output)
    finally:
        partial.unlink(missing_ok=True)
    return output


def check_fmu(path: str | Path, info: ModelInfo, config: Mapping[str, int] | None = None,
              package_name: str = PACKAGE_DIR.name) -> list[str]:
    """Problems of a built FMU: missing parts, a modelDescription that does not match the table,
    and (if fmpy is installed) fmpy's validation. An empty list means none found."""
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
    try:
        from fmpy.validation import validate_fmu
    except ImportError:
        return problems
    problems += [f"fmpy: {p}" for p in validate_fmu(str(path))]
    return problems
