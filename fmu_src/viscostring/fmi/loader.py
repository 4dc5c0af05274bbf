"""Load the viscostring copy inside an FMU under a private name and hand out its slave class (stdlib only).

Each pythonfmu slave script of this project is a stub that runs this file by path from its own
resources folder and asks for its class::

    if "slave_class" not in globals():
        slave_class = runpy.run_path(<resources>/viscostring/fmi/loader.py)["slave_class"]
    ViscoelasticString = slave_class(globals(), "ViscoelasticString")

The package folder next to the script is imported under ``_viscostring_fmu_<hash of its path>``,
so neither an installed viscostring nor another FMU's copy is ever used, and the FMU runs where
viscostring is not installed (also under ``python -I -S``). Nothing here may import numpy or the
package itself by its public name.

A defect of pythonfmu 0.7 is handled here too: at every ``fmi2Instantiate`` its C++ ``findClass``
executes the script's source again in the module's namespace and then releases one reference to
that namespace that it never took (``Py_DECREF`` of the borrowed ``PyModule_GetDict``). Unbalanced,
the namespace is freed while still in use: heap corruption, seen as ``corrupted double-linked
list`` and exit code 134 at interpreter exit, or a failing second instantiation. The stub calls
:func:`slave_class` on every execution, and each call takes one reference, which balances it.
Those later executions must not need any file: the FMU's extraction folder may be gone by then
(fmpy removes it after a run), so the loader and the package alias are taken from the namespace.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import sys
from pathlib import Path

PACKAGE = "viscostring"

#: Model name -> (module of the package's ``fmi`` subpackage, class name) of every FMU slave.
SLAVES = {
    "ViscoelasticString": ("string_slave", "ViscoelasticString"),
    "BeltDrive": ("drive_slave", "BeltDrive"),
}


def private_name(directory) -> str:
    """The module name under which the package folder ``directory`` is loaded."""
    digest = hashlib.sha1(str(Path(directory).resolve()).encode()).hexdigest()[:12]
    return f"_{PACKAGE}_fmu_{digest}"


def load_package_beside(script, package: str = PACKAGE) -> str:
    """Import the ``package`` folder next to ``script`` under its private name; return that name."""
    directory = Path(script).resolve().parent / package
    alias = private_name(directory)
    if alias not in sys.modules:
        spec = importlib.util.spec_from_file_location(
            alias, directory / "__init__.py", submodule_search_locations=[str(directory)])
        if spec is None:
            raise ImportError(f"no {package} package beside {script} (looked in {directory})")
        module = importlib.util.module_from_spec(spec)
        sys.modules[alias] = module
        try:
            spec.loader.exec_module(module)
        except BaseException:
            del sys.modules[alias]
            raise
    return alias


#: Keys in a slave script's namespace: the references taken for pythonfmu's findClass, and the
#: private name of the package copy loaded on the first execution.
_REFERENCES = "_pythonfmu_namespace_references"
_ALIAS = "_viscostring_package_alias"


def slave_class(namespace: dict, model_name: str):
    """The slave class of ``model_name`` from the package copy beside the slave script.

    ``namespace`` is the script's ``globals()`` (its ``__file__`` locates the package); one
    reference to it is kept per call (see the module docstring).
    """
    try:
        module_name, class_name = SLAVES[model_name]
    except KeyError:
        raise ValueError(f"unknown FMU model {model_name!r}; known: {sorted(SLAVES)}") from None
    namespace.setdefault(_REFERENCES, []).append(namespace)
    alias = namespace.get(_ALIAS) or load_package_beside(namespace["__file__"])
    namespace[_ALIAS] = alias
    return getattr(importlib.import_module(f"{alias}.fmi.{module_name}"), class_name)
