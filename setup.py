"""Build the optional compiled step kernel; all project metadata lives in pyproject.toml.

The kernel (fmu_src/viscostring/core/kernel/vs_kernel.c and vs_truncation.c, pure C99) is built as a plain shared
library that viscostring.core.kernel loads with ctypes: no Python headers, no Python ABI tag in
its name, so the same file serves any Python version and the same source links into a native
FMU. It is an optional extension: without a working C compiler the install succeeds and the
package runs on numpy.
"""

import os
import sys

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

KERNEL = "viscostring.core.kernel._vs_kernel"
KERNEL_DIR = "fmu_src/viscostring/core/kernel"


class BuildPlainLibrary(build_ext):
    """build_ext for the ctypes kernel: a plain library name, exports marked in the header
    (VS_API) rather than a Python init function, C99 without floating-point contraction
    (fused multiply-adds would change the last bits against the numpy backend)."""

    def get_ext_filename(self, fullname):
        # called with the dotted full name and, by get_ext_fullpath, with its last part alone
        if fullname not in (KERNEL, KERNEL.rsplit(".", 1)[1]):
            return super().get_ext_filename(fullname)
        return os.path.join(*fullname.split(".")) + (".dll" if sys.platform == "win32" else ".so")

    def get_export_symbols(self, ext):
        return [] if ext.name == KERNEL else super().get_export_symbols(ext)

    def build_extension(self, ext):
        if ext.name == KERNEL:
            if self.compiler.compiler_type == "msvc":
                ext.extra_compile_args = ["/fp:precise"]
            else:
                ext.extra_compile_args = ["-std=c99", "-ffp-contract=off"]
        super().build_extension(ext)


setup(
    ext_modules=[Extension(
        KERNEL,
        sources=[f"{KERNEL_DIR}/vs_kernel.c", f"{KERNEL_DIR}/vs_truncation.c"],
        depends=[f"{KERNEL_DIR}/vs_kernel.h", f"{KERNEL_DIR}/vs_truncation.h"],
        define_macros=[("VS_KERNEL_SHARED", "1")],
        libraries=[] if sys.platform == "win32" else ["m"],
        optional=True,
    )],
    cmdclass={"build_ext": BuildPlainLibrary},
)
