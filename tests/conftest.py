"""Shared fixtures. FMUs are built once per session, in a subprocess (``python build_fmu.py``),
so the test process never imports the slave script itself (pythonfmu caches it by name).

The string FMU comes in two builds: "c" carries the compiled kernel (``--kernel yes``) and
"numpy" leaves it out (``--kernel no``). The kernel is chosen per FMU file (each instance loads
the library in its own resources), so both builds run side by side in this process even though
pythonfmu shares the slave code of the first one loaded. ``string_fmu`` runs a test on both."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from backends import BACKENDS, needs_kernel
from viscostring.core import kernel

ROOT = Path(__file__).resolve().parents[1]
#: The string FMU's builds: with the compiled kernel, and without it (runs on numpy).
FMU_BACKENDS = [pytest.param("c", marks=needs_kernel), "numpy"]
_KERNEL_OPTION = {"c": "yes", "numpy": "no"}


@pytest.fixture(params=BACKENDS)
def backend(request) -> str:
    """The stepping backend of a physics test: "numpy", then "c" (the compiled kernel)."""
    return request.param


@pytest.fixture(scope="session")
def build_string_fmu(tmp_path_factory):
    """build_string_fmu(n_modes=4, backend=None) -> path of a ViscoelasticString FMU built for this
    session, with the compiled kernel ("c") or without it ("numpy"); None: with it if this install
    has the kernel."""
    built: dict[tuple, Path] = {}
    folder = tmp_path_factory.mktemp("fmus")

    def build(n_modes: int = 4, backend: str | None = None) -> Path:
        backend = backend or ("c" if kernel.available() else "numpy")
        key = (n_modes, backend)
        if key not in built:
            out = folder / f"ViscoelasticString_N{n_modes}_{backend}.fmu"
            proc = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--modes", str(n_modes),
                                   "--kernel", _KERNEL_OPTION[backend], "--output", str(out)],
                                  capture_output=True, text=True, timeout=300)
            assert proc.returncode == 0, f"build_fmu.py --modes {n_modes} ({backend}) failed:\n{proc.stderr}"
            built[key] = out
        return built[key]

    return build


@pytest.fixture(params=FMU_BACKENDS)
def fmu_backend(request) -> str:
    """What the string FMU of a test steps on: "c" (the build with the kernel), then "numpy"."""
    return request.param


@pytest.fixture
def string_fmu(build_string_fmu, fmu_backend) -> Path:
    """The default build (4 modes), with the kernel and without it (see ``fmu_backend``)."""
    return build_string_fmu(4, fmu_backend)


@pytest.fixture(scope="session")
def kernel_string_fmu(build_string_fmu) -> Path:
    """The default build with the compiled kernel when this install has one (the belt system and
    the CLI use it), else without."""
    return build_string_fmu(4)


@pytest.fixture(scope="session")
def drive_fmu(tmp_path_factory) -> Path:
    """A BeltDrive FMU built for this session (``build_fmu.py --model BeltDrive``)."""
    out = tmp_path_factory.mktemp("drive_fmu") / "BeltDrive.fmu"
    proc = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--model", "BeltDrive",
                           "--output", str(out)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"build_fmu.py --model BeltDrive failed:\n{proc.stderr}"
    return out


@pytest.fixture(scope="session")
def belt_ssp(tmp_path_factory, kernel_string_fmu, drive_fmu) -> Path:
    """The belt-drive system (drive + tight and slack span) as an SSP archive, written by the same
    function build_fmu.py uses for models/belt_drive.ssp."""
    from viscostring.studies.belt import write_belt_ssp
    return write_belt_ssp(tmp_path_factory.mktemp("ssp") / "belt_drive.ssp", kernel_string_fmu, drive_fmu)
