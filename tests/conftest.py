"""Shared fixtures. FMUs are built once per session, in a subprocess (``python build_fmu.py``),
so the test process never imports the slave script itself (pythonfmu caches it by name)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from backends import BACKENDS

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(params=BACKENDS)
def backend(request) -> str:
    """The stepping backend of a physics test: "numpy", then "c" (the compiled kernel)."""
    return request.param


@pytest.fixture(scope="session")
def build_string_fmu(tmp_path_factory):
    """build_string_fmu(n_modes=4) -> path of a ViscoelasticString FMU built for this session."""
    built: dict[int, Path] = {}
    folder = tmp_path_factory.mktemp("fmus")

    def build(n_modes: int = 4) -> Path:
        if n_modes not in built:
            out = folder / f"ViscoelasticString_N{n_modes}.fmu"
            proc = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--modes", str(n_modes),
                                   "--output", str(out)], capture_output=True, text=True, timeout=300)
            assert proc.returncode == 0, f"build_fmu.py --modes {n_modes} failed:\n{proc.stderr}"
            built[n_modes] = out
        return built[n_modes]

    return build


@pytest.fixture(scope="session")
def string_fmu(build_string_fmu) -> Path:
    """The default build (4 modes)."""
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
def belt_ssp(tmp_path_factory, string_fmu, drive_fmu) -> Path:
    """The belt-drive system (drive + tight and slack span) as an SSP archive, written by the same
    function build_fmu.py uses for models/belt_drive.ssp."""
    from viscostring.studies.belt import write_belt_ssp
    return write_belt_ssp(tmp_path_factory.mktemp("ssp") / "belt_drive.ssp", string_fmu, drive_fmu)
