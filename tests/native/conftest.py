"""Fixtures of the native FMU tests: the native FMUs built once per session in a subprocess
(``build_fmu.py --backend native``, as a user builds them), and the C test drivers of c/ built
with CMake against each FMU's own sources/, under the sanitizers."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from native_support import MEMORY_SANITIZERS, STRING_MODES

ROOT = Path(__file__).resolve().parents[2]
DRIVERS = Path(__file__).resolve().parent / "c"
HERE = Path(__file__).resolve().parent


def pytest_collection_modifyitems(config, items):
    """Every test here needs native FMUs built with CMake first (about 10 s before the first
    test): the folder runs in the full suite only, not in the fast lane."""
    for item in items:
        if HERE in Path(item.path).resolve().parents:
            item.add_marker(pytest.mark.slow)


def _build(name: str, out: Path, *options: str) -> Path:
    if name == "Nothing":   # the benchmark floor has no build_fmu.py target
        cmd = [sys.executable, "-m", "viscostring.fmi.native.build", name, str(out)]
    else:
        cmd = [sys.executable, str(ROOT / "build_fmu.py"), "--backend", "native", "--model",
               name, "--output", str(out), *options]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, f"native build of {name} failed:\n{proc.stdout}{proc.stderr}"
    return out


@pytest.fixture(scope="session")
def native_fmus(tmp_path_factory) -> dict[str, Path]:
    """{"BeltDrive": path, "Nothing": path, "ViscoelasticString": path (N = 4)} of native FMUs
    built for this session."""
    folder = tmp_path_factory.mktemp("native_fmus")
    return {name: _build(name, folder / f"{name}.fmu")
            for name in ("BeltDrive", "Nothing", "ViscoelasticString")}


@pytest.fixture(scope="session")
def native_drive_fmu(native_fmus) -> Path:
    return native_fmus["BeltDrive"]


@pytest.fixture(scope="session")
def native_nothing_fmu(native_fmus) -> Path:
    return native_fmus["Nothing"]


@pytest.fixture(scope="session")
def native_string_fmu(native_fmus) -> Path:
    """The native ViscoelasticString FMU with the default 4 modes."""
    return native_fmus["ViscoelasticString"]


@pytest.fixture(scope="session")
def build_native_string(native_fmus, tmp_path_factory):
    """build_native_string(n_modes) -> path of a native ViscoelasticString FMU with n_modes."""
    built = {STRING_MODES: native_fmus["ViscoelasticString"]}
    folder = tmp_path_factory.mktemp("native_strings")

    def build(n_modes: int) -> Path:
        if n_modes not in built:
            built[n_modes] = _build("ViscoelasticString", folder / f"String{n_modes}.fmu",
                                    "--modes", str(n_modes))
        return built[n_modes]

    return build


def _cmake() -> str:
    found = shutil.which("cmake", path=str(Path(sys.executable).parent) + os.pathsep
                         + os.environ.get("PATH", ""))
    assert found, "cmake is a dependency of fmpy and should be in the venv"
    return found


def _build_drivers(fmus: dict[str, Path], folder: Path, sanitizers: str) -> Path:
    """Configure and build c/ for the FMUs' own sources; returns the build folder."""
    args = [f"-DFMUS={';'.join(fmus)}", f"-DSANITIZERS={sanitizers}"]
    for name, fmu in fmus.items():
        src = folder / f"{name}_fmu"
        with zipfile.ZipFile(fmu) as zf:
            zf.extractall(src)
        args.append(f"-D{name}_SOURCES={src / 'sources'}")
    build = folder / "build"
    for cmd in ([_cmake(), "-S", str(DRIVERS), "-B", str(build), *args],
                [_cmake(), "--build", str(build), "-j", "2"]):
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, f"{' '.join(cmd[:3])} failed:\n{proc.stdout}{proc.stderr}"
    return build


@pytest.fixture(scope="session")
def sanitized_drivers(native_fmus, tmp_path_factory) -> Path:
    """Build folder with lib_<M>/<M>.so, scenario_<M> and fuzz_<M> for each native FMU, all
    compiled with AddressSanitizer and UndefinedBehaviorSanitizer."""
    return _build_drivers(native_fmus, tmp_path_factory.mktemp("asan"), MEMORY_SANITIZERS)


@pytest.fixture(scope="session")
def thread_sanitized_drivers(native_drive_fmu, native_string_fmu, tmp_path_factory) -> Path:
    """The same for the BeltDrive and the ViscoelasticString under ThreadSanitizer."""
    return _build_drivers({"BeltDrive": native_drive_fmu, "ViscoelasticString": native_string_fmu},
                          tmp_path_factory.mktemp("tsan"), "thread")
