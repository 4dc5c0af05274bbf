"""How the compiled kernel is built: the setuptools Extension and build_ext of setup.py, and a
build of the same library into any folder (for the pythonfmu FMU). Stdlib and setuptools only.

One definition serves both builds, so the FMU's library is compiled exactly like the installed
one (C99, no floating-point contraction: fused multiply-adds would change the last bits against
the numpy backend). setup.py and :func:`build_library` load this file by path, never through
the package (whose ``__init__`` needs numpy, which an isolated build environment lacks).

Run as a script, it builds the library into a folder and prints its path::

    python extension.py DEST_DIR [SOURCE_DIR]
"""

from __future__ import annotations

import hashlib
import os
import shutil
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

#: Dotted name of the extension (setup.py builds it in place as core/kernel/_vs_kernel.so).
KERNEL = "viscostring.core.kernel._vs_kernel"
#: The library's file name stem (no Python ABI tag: it is a plain C library loaded by ctypes).
LIBRARY_STEM = KERNEL.rsplit(".", 1)[1]
#: The C sources beside this file: compiled (.c) and depended on (.h).
SOURCES = ("vs_kernel.c", "vs_frame.c", "vs_truncation.c")
HEADERS = ("vs_kernel.h", "vs_frame.h", "vs_truncation.h")
SOURCE_DIR = Path(__file__).resolve().parent
#: Seconds a build may take before it counts as failed.
BUILD_TIMEOUT = 300


def library_name() -> str:
    """File name of the built library on this platform (``_vs_kernel.so`` or ``.dll``)."""
    return LIBRARY_STEM + (".dll" if sys.platform == "win32" else ".so")


def platform_folder() -> str:
    """The FMI 2.0 platform name of this process (``linux64``, ``win64``, ``darwin64``, ...): an
    FMU keeps one kernel library per platform under that name."""
    system = {"win32": "win", "darwin": "darwin"}.get(sys.platform, sys.platform.rstrip("0123456789"))
    return f"{system}{8 * struct.calcsize('P')}"


def sources_digest(source_dir: str | os.PathLike = SOURCE_DIR) -> str:
    """SHA-256 over the kernel's C sources and headers (names and contents), hex."""
    digest = hashlib.sha256()
    for name in SOURCES + HEADERS:
        digest.update(name.encode() + b"\0" + (Path(source_dir) / name).read_bytes() + b"\0")
    return digest.hexdigest()


def kernel_extension(source_dir: str | os.PathLike | None = None):
    """The setuptools Extension of the kernel; sources relative to the project root (setup.py)
    by default, or in ``source_dir``."""
    from setuptools import Extension
    base = "fmu_src/viscostring/core/kernel" if source_dir is None else str(source_dir)
    return Extension(
        KERNEL,
        sources=[f"{base}/{name}" for name in SOURCES],
        depends=[f"{base}/{name}" for name in HEADERS],
        define_macros=[("VS_KERNEL_SHARED", "1")],
        libraries=[] if sys.platform == "win32" else ["m"],
        optional=source_dir is None,     # the install succeeds without a compiler; a build for an FMU says why not
    )


def build_ext_class():
    """build_ext for the ctypes kernel: a plain library name, exports marked in the header
    (VS_API) rather than a Python init function, C99 without floating-point contraction."""
    from setuptools.command.build_ext import build_ext

    class BuildPlainLibrary(build_ext):
        def get_ext_filename(self, fullname):
            # called with the dotted full name and, by get_ext_fullpath, with its last part alone
            if fullname not in (KERNEL, LIBRARY_STEM):
                return super().get_ext_filename(fullname)
            return os.path.join(*fullname.split(".")[:-1], library_name())

        def get_export_symbols(self, ext):
            return [] if ext.name == KERNEL else super().get_export_symbols(ext)

        def build_extension(self, ext):
            if ext.name == KERNEL:
                if self.compiler.compiler_type == "msvc":
                    ext.extra_compile_args = ["/fp:precise"]
                else:
                    ext.extra_compile_args = ["-std=c99", "-ffp-contract=off"]
            super().build_extension(ext)

    return BuildPlainLibrary


class KernelBuildError(RuntimeError):
    """The kernel library could not be built (no compiler, a compile or link error)."""


def build_library(dest_dir: str | os.PathLike, source_dir: str | os.PathLike = SOURCE_DIR) -> Path:
    """Compile the kernel from ``source_dir`` with setuptools' build_ext into ``dest_dir``.

    Runs in a subprocess (setuptools patches global state; the compiler's output is captured).
    Returns the library's path; raises KernelBuildError with the reason (the compiler's last
    lines) when it cannot be built.
    """
    dest_dir = Path(dest_dir).resolve()
    dest_dir.mkdir(parents=True, exist_ok=True)
    try:
        proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), str(dest_dir),
                               str(Path(source_dir).resolve())],
                              capture_output=True, text=True, timeout=BUILD_TIMEOUT)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise KernelBuildError(f"the kernel build could not run: {exc}") from None
    library = dest_dir / library_name()
    if proc.returncode != 0 or not library.is_file():
        last = (proc.stderr.strip() or proc.stdout.strip() or f"exit code {proc.returncode}").splitlines()[-1]
        raise KernelBuildError(f"the kernel could not be compiled ({last})")
    return library


def _build_here(dest_dir: Path, source_dir: Path) -> Path:
    """build_ext of :func:`kernel_extension` into temporary folders, the library moved to dest_dir."""
    from setuptools import Distribution
    with tempfile.TemporaryDirectory(prefix="vs_kernel_build_") as tmp:
        dist = Distribution({"name": "viscostring-kernel", "ext_modules": [kernel_extension(source_dir)],
                             "cmdclass": {"build_ext": build_ext_class()}})
        cmd = dist.get_command_obj("build_ext")
        cmd.build_lib, cmd.build_temp, cmd.inplace = str(Path(tmp) / "lib"), str(Path(tmp) / "tmp"), False
        cmd.ensure_finalized()
        cmd.run()
        built = Path(cmd.get_ext_fullpath(KERNEL))
        target = dest_dir / library_name()
        dest_dir.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(built, target)
    return target


def _main(argv) -> int:
    try:
        print(_build_here(Path(argv[0]), Path(argv[1]) if len(argv) > 1 else SOURCE_DIR))
    except Exception as exc:       # a compiler or setuptools failure: one line for the caller
        print(f"{type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
