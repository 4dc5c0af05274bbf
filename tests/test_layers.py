"""The package's imports point down the layers: core < reference, stability < fmi < cosim < studies < app.

Every module's imports are read from its syntax tree (also imports inside functions), relative
ones resolved against the module's package. An import of a higher layer, an import between the
two independent checks (reference and stability), an absolute ``import viscostring...`` inside
the package (the FMU loads its private copy under another name) and anything but core in the
top-level public API are violations. A synthetic package shows that each kind is detected.
"""

from __future__ import annotations

import ast
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "fmu_src" / "viscostring"

#: Rank of each subpackage, lowest first; equal ranks may not import each other.
LAYERS = {"core": 0, "reference": 1, "stability": 1, "fmi": 2, "cosim": 3, "studies": 4, "app": 5}
#: What the top-level __init__ (the public API, imported by every FMU) may import.
API_IMPORTS = {"core"}


def module_name(path: Path, root: Path) -> tuple[str, ...]:
    parts = path.relative_to(root.parent).with_suffix("").parts
    return parts[:-1] if parts[-1] == "__init__" else parts


def imports(path: Path, root: Path) -> list[tuple[int, tuple[str, ...]]]:
    """(line, imported module as name parts) of every import in the file at ``path``."""
    name = module_name(path, root)
    package = name if path.name == "__init__.py" else name[:-1]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, tuple(alias.name.split("."))) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                base = tuple(node.module.split("."))
            else:
                base = package[:len(package) - node.level + 1] + (tuple(node.module.split(".")) if node.module else ())
            if node.module is None:           # from .. import stability: the names are modules
                out += [(node.lineno, base + (alias.name,)) for alias in node.names]
            else:
                out.append((node.lineno, base))
    return out


def violations(root: Path) -> list[str]:
    """Every import in the package at ``root`` that breaks the layer rules."""
    top = root.name
    found = []
    for path in sorted(root.rglob("*.py")):
        here = module_name(path, root)
        layer = here[1] if len(here) > 1 else None          # None: the top-level API
        where = f"{path.relative_to(root.parent)}"
        for line, target in imports(path, root):
            if target[0] != top:
                continue
            if path.read_text().splitlines()[line - 1].lstrip().startswith(("import " + top, "from " + top)):
                found.append(f"{where}:{line}: absolute import of {'.'.join(target)} (use a relative import)")
                continue
            other = target[1] if len(target) > 1 else None
            if other not in LAYERS:
                continue                                     # the package's own __init__ (version)
            if layer is None:
                if other not in API_IMPORTS:
                    found.append(f"{where}:{line}: the public API imports {other}")
            elif layer in LAYERS and other != layer:
                up = LAYERS[other] > LAYERS[layer]
                sideways = LAYERS[other] == LAYERS[layer]
                if up or sideways:
                    found.append(f"{where}:{line}: {layer} (layer {LAYERS[layer]}) imports {'.'.join(target[1:])} "
                                 f"(layer {LAYERS[other]})")
    return found


def test_no_import_runs_up_the_layers():
    found = violations(PACKAGE)
    assert not found, "imports against the layers:\n" + "\n".join(found)


def test_every_subpackage_has_a_layer():
    subpackages = {p.parent.name for p in PACKAGE.glob("*/__init__.py")}
    assert subpackages == set(LAYERS), f"subpackages {sorted(subpackages)} vs layers {sorted(LAYERS)}"


def test_the_check_detects_each_kind_of_violation(tmp_path):
    """A synthetic package: core importing app, stability importing reference, an absolute
    import, and the API importing studies must each be reported; legal imports must not."""
    root = tmp_path / "viscostring"
    files = {
        "__init__.py": "from .core.model import X\nfrom .studies import sweep\n",
        "core/__init__.py": "", "core/model.py": "from ..app import cli\nfrom .basis import B\n",
        "core/basis.py": "import numpy\n",
        "reference/__init__.py": "", "reference/solver.py": "from ..core import model\n",
        "stability/__init__.py": "", "stability/floquet.py": "def f():\n    from ..reference import solver\n",
        "fmi/__init__.py": "", "fmi/table.py": "import viscostring.core.model\n",
        "cosim/__init__.py": "", "studies/__init__.py": "", "studies/sweep.py": "from .. import stability\n",
        "app/__init__.py": "", "app/cli.py": "from ..studies import sweep\n",
    }
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(textwrap.dedent(text))
    found = violations(root)
    expected = ["core/model.py:1: core", "stability/floquet.py:2: stability", "fmi/table.py:1: absolute",
                "viscostring/__init__.py:2: the public API imports studies"]
    for needle in expected:
        assert any(needle in f for f in found), f"not detected: {needle!r}; found {found}"
    assert len(found) == len(expected), f"legal imports reported as violations: {found}"


@pytest.mark.parametrize("name", ["loader.py"])
def test_the_fmu_loader_needs_only_the_standard_library(name):
    """fmi/loader.py runs before the package is importable (python -I -S, FMU resources)."""
    modules = {target[0] for _, target in imports(PACKAGE / "fmi" / name, PACKAGE)}
    foreign = sorted(m for m in modules if m not in sys.stdlib_module_names and m != "__future__")
    assert not foreign, f"fmi/{name} imports {foreign}"


def test_library_code_never_picks_a_matplotlib_backend():
    """Plots draw on Agg Figure canvases (studies.plotting); no module may call matplotlib.use or
    import pyplot (its global state would override a caller's backend)."""
    offenders = []
    for path in sorted(PACKAGE.rglob("*.py")):
        for line, target in imports(path, PACKAGE):
            if target[:2] == ("matplotlib", "pyplot"):
                offenders.append(f"{path.relative_to(PACKAGE.parent)}:{line}: imports matplotlib.pyplot")
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module == "matplotlib" \
                    and any(a.name == "pyplot" for a in node.names):
                offenders.append(f"{path.relative_to(PACKAGE.parent)}:{node.lineno}: imports pyplot")
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "use" \
                    and isinstance(node.func.value, ast.Name) and node.func.value.id == "matplotlib":
                offenders.append(f"{path.relative_to(PACKAGE.parent)}:{node.lineno}: matplotlib.use()")
    assert not offenders, offenders
