"""The kernel from C alone: tests/c/kernel_driver.c (bad arguments to every entry point, every code
path, known answers) built by CMake with -Wall -Wextra -pedantic -Werror, run under AddressSanitizer
+ UndefinedBehaviorSanitizer and again optimized (ctest)."""

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CMAKE, CTEST = shutil.which("cmake"), shutil.which("ctest")   # cmake from PyPI comes with FMPy
COMPILER = shutil.which(os.environ.get("CC", "cc"))


@pytest.mark.slow
@pytest.mark.skipif(CMAKE is None or CTEST is None or COMPILER is None,
                    reason="needs cmake, ctest and a C compiler")
def test_kernel_driver_is_clean_under_sanitizers_and_strict_warnings(tmp_path):
    build = tmp_path / "build"
    for cmd in ([CMAKE, "-S", str(ROOT / "tests" / "c"), "-B", str(build)], [CMAKE, "--build", str(build)]):
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, f"{' '.join(cmd)} failed:\n{proc.stdout}\n{proc.stderr}"
    proc = subprocess.run([CTEST, "--test-dir", str(build), "-V"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"kernel driver failed:\n{proc.stdout[-6000:]}\n{proc.stderr[-3000:]}"
    runs = re.findall(r"kernel driver: (\d+) checks, (\d+) failed", proc.stdout)
    assert len(runs) == 2, proc.stdout[-3000:]              # sanitized and optimized
    for checks, failed in runs:
        assert int(failed) == 0 and int(checks) > 50000, runs
    assert "runtime error" not in proc.stdout and "Sanitizer" not in proc.stdout, proc.stdout[-3000:]
