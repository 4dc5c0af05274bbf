"""The FMU carries its own code: it runs where viscostring is not importable, and inside a
process that has viscostring it still uses the copy in its resources folder."""

from __future__ import annotations

import subprocess
import sys
import sysconfig
import textwrap
from pathlib import Path

import numpy as np
from fmpy import simulate_fmu

from fmu_support import Session

ROOT = Path(__file__).resolve().parents[1]

# Runs under ``python -I -S``: no site processing, so the editable install's .pth (which puts
# fmu_src on sys.path) is not read; site-packages is appended by hand for numpy, scipy and fmpy.
# A meta-path guard additionally refuses pythonfmu and the slave script from anywhere but the
# FMU's own resources folder.
_ISOLATED = textwrap.dedent("""
    import importlib.abc, importlib.machinery, importlib.util, sys
    site, fmu, out = sys.argv[1:4]
    sys.path.append(site)
    for name in ("viscostring", "viscostring_string_slave"):
        assert importlib.util.find_spec(name) is None, f"{name} is importable in the isolated process"
    import numpy as np
    from fmpy import extract, simulate_fmu
    unzip = str(extract(fmu))

    class OnlyFromTheFMU(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path, target=None):
            if path is None and name in ("pythonfmu", "viscostring_string_slave"):
                spec = importlib.machinery.PathFinder.find_spec(name)
                if spec is not None and not str(spec.origin).startswith(unzip):
                    raise ImportError(f"{name} would come from {spec.origin}, not from the FMU")
            return None

    sys.meta_path.insert(0, OnlyFromTheFMU())
    res = simulate_fmu(unzip, stop_time=0.005, output_interval=1e-4, start_values={"speed": 20.0})
    np.save(out, np.column_stack([res[n] for n in res.dtype.names]))
    foreign = [m.__file__ for k, m in list(sys.modules.items())
               if ("viscostring" in k or k.startswith("pythonfmu")) and getattr(m, "__file__", None)
               and not m.__file__.startswith(unzip)]
    assert not foreign, f"modules loaded from outside the FMU: {foreign}"
    print("ok", res.size)
""")


def test_fmu_runs_where_the_package_is_not_importable(string_fmu, tmp_path):
    out = tmp_path / "isolated.npy"
    site = sysconfig.get_paths()["purelib"]
    proc = subprocess.run([sys.executable, "-I", "-S", "-c", _ISOLATED, site, str(string_fmu), str(out)],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.startswith("ok 51"), proc.stdout
    here = simulate_fmu(str(string_fmu), stop_time=0.005, output_interval=1e-4, start_values={"speed": 20.0})
    there = np.load(out)
    mine = np.column_stack([here[n] for n in here.dtype.names])
    assert there.tobytes() == mine.tobytes(), "the isolated run differs from the run in this process"


def test_fmu_uses_its_own_package_copy_next_to_an_installed_one(string_fmu):
    import viscostring   # the installed (editable) package is loaded in this process

    s = Session(string_fmu)
    try:
        s.step(1e-4)
        slave = sys.modules["viscostring_string_slave"]
        copies = {k: m for k, m in sys.modules.items() if k.startswith("_viscostring_fmu_")}
    finally:
        s.close()
    installed = Path(viscostring.__file__).resolve().parent
    assert slave.__file__.endswith("resources/viscostring_string_slave.py"), slave.__file__
    assert copies, "the FMU did not load the package under its private name"
    for name, module in copies.items():
        origin = Path(module.__file__).resolve()
        assert installed not in origin.parents, f"{name} comes from the installed package {origin}"
        assert "resources" in origin.parts, f"{name} does not come from an FMU's resources: {origin}"
    cls = slave.ViscoelasticString
    for klass in (cls, cls.__mro__[1]):                  # the slave class and its TableSlave base
        assert klass.__module__.startswith("_viscostring_fmu_"), klass.__module__


def test_repeated_instantiation_keeps_the_slave_namespace_alive(string_fmu):
    """pythonfmu 0.7 executes the slave script again at every instantiation and then releases one
    reference to its namespace that it never took; the loader takes one per execution. Measured:
    without that, the namespace is freed after the first instance (the second one fails); with
    the stock pythonfmu script layout it grows by 6 references per instance. Each Session removes
    its extraction folder on close, so later instantiations must need no file of an earlier one."""
    counts = []
    for k in range(6):
        s = Session(string_fmu, instance_name=f"span{k}")
        try:
            s.step(1e-4)
        finally:
            s.close()
        counts.append(sys.getrefcount(sys.modules["viscostring_string_slave"].__dict__))
    assert len(set(counts)) == 1, f"references to the slave namespace drift per instance: {counts}"
