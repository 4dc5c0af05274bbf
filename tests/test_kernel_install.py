"""The install builds the kernel when a C compiler exists and still succeeds without one.

A copy of the worktree's tracked files is installed into a fresh virtual environment (numpy and
scipy are linked in from this environment rather than downloaded): first ``pip install .`` with the
compiler (the library lands in site-packages and loads), then ``pip install -e .`` with
CC=/nonexistent/cc (the install succeeds, "auto" runs numpy with a one-line notice, backend="c"
raises saying why)."""

import os
import shutil
import subprocess
import sys
import venv
from pathlib import Path

import numpy
import pytest
import scipy

ROOT = Path(__file__).resolve().parents[1]

PROBE = """
import sys, numpy as np
from viscostring import Constant, StringModel, make_material, simulate, NondimensionalParameters
from viscostring.core import kernel
from viscostring.core.kernel import KernelUnavailableError
print("source", kernel.SOURCE_DIR)
print("available", kernel.available())
model = StringModel(4, make_material("three-parameter", NondimensionalParameters(20.0)), excitation=Constant(0.2))
for _ in range(2):
    print("backend", simulate(model, [0.01], None, np.linspace(0, 0.1, 3), warn=False).backend)
try:
    print("c", simulate(model, [0.01], None, [0.1], backend="c").backend)
except KernelUnavailableError as exc:
    print("error", exc)
"""


def _copy_tracked_files(dest: Path) -> None:
    files = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    for name in files.decode().split("\0"):
        if name and (ROOT / name).is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, dest / name)


def _fresh_environment(path: Path) -> Path:
    venv.create(path, with_pip=True)
    python = path / ("Scripts/python.exe" if sys.platform == "win32" else "bin/python")
    site = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    deps = path / "linked-deps"
    deps.mkdir()
    for module in (numpy, scipy):               # this environment's builds, for the same Python
        src = Path(module.__file__).parent
        for entry in src.parent.iterdir():
            if entry.name == src.name or entry.name.startswith(f"{src.name}.libs"):
                (deps / entry.name).symlink_to(entry)
    Path(site, "linked_deps.pth").write_text(str(deps) + "\n")
    return python


def _pip_install(python: Path, args: list[str], env: dict) -> subprocess.CompletedProcess:
    proc = subprocess.run([str(python), "-m", "pip", "install", "--no-deps", "-v", *args], capture_output=True,
                          text=True, env=env, timeout=600)
    assert proc.returncode == 0, f"pip install {' '.join(args)} failed:\n{proc.stdout[-4000:]}\n{proc.stderr[-4000:]}"
    return proc


def _probe(python: Path, cwd: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith("VISCOSTRING")}
    proc = subprocess.run([str(python), "-c", PROBE], capture_output=True, text=True, cwd=cwd, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return proc


@pytest.mark.slow
@pytest.mark.skipif(shutil.which(os.environ.get("CC", "cc")) is None, reason="needs a C compiler")
def test_install_with_and_without_a_compiler(tmp_path):
    src = tmp_path / "src"
    _copy_tracked_files(src)
    python = _fresh_environment(tmp_path / "venv")
    env = {k: v for k, v in os.environ.items() if k not in ("CC", "LDSHARED")}

    # 1. non-editable install with the compiler: the library is built into site-packages
    _pip_install(python, [str(src)], env)
    out = _probe(python, tmp_path).stdout
    assert "available True" in out and "c c" in out and out.count("backend c") == 2, out
    installed = Path(out.split("source ", 1)[1].splitlines()[0])
    assert "site-packages" in str(installed) and (installed / "_vs_kernel.so").is_file(), installed
    for name in ("vs_kernel.c", "vs_kernel.h", "vs_truncation.c", "vs_truncation.h"):
        assert (installed / name).is_file(), f"C source {name} not shipped"

    # 2. editable install without a compiler: succeeds, runs on numpy, says so once
    pip = _pip_install(python, ["-e", str(src)], dict(env, CC="/nonexistent/cc"))
    assert "/nonexistent/cc" in pip.stdout + pip.stderr, "the build did not try the given compiler"
    assert not list((src / "fmu_src").rglob("_vs_kernel.*")), "no library can have been built"
    proc = _probe(python, tmp_path)
    out = proc.stdout
    assert f"source {src}" in out and "available False" in out, out
    assert out.count("backend numpy") == 2, out
    assert "error backend='c' needs the compiled kernel, which is not available: the library _vs_kernel was not " \
           "built" in out, out
    notices = [line for line in proc.stderr.splitlines() if "compiled kernel not available" in line]
    assert len(notices) == 1 and notices[0].endswith("running on numpy"), proc.stderr
