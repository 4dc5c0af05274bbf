"""Build the optional compiled step kernel; all project metadata lives in pyproject.toml.

The kernel (fmu_src/viscostring/core/kernel/vs_kernel.c, pure C99) is built as a plain shared
library that viscostring.core.kernel loads with ctypes: no Python headers, no Python ABI tag in
its name, so the same file serves any Python version and the same source links into a native
FMU. It is an optional extension: without a working C compiler the install succeeds and the
package runs on numpy. The Extension and its build_ext are defined once, in
core/kernel/extension.py, which the pythonfmu FMU build uses too (loaded by path: the package
itself needs numpy, which the isolated build environment does not have).
"""

import importlib.util
from pathlib import Path

from setuptools import setup

_spec = importlib.util.spec_from_file_location(
    "_vs_kernel_extension", Path(__file__).resolve().parent / "fmu_src/viscostring/core/kernel/extension.py")
extension = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(extension)

setup(ext_modules=[extension.kernel_extension()], cmdclass={"build_ext": extension.build_ext_class()})
