"""The built FMU as a file: validators, the modelDescription contract, resources, docs, CLI."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import pytest
from backends import needs_kernel
from fmu_support import rewrite_fmu
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from viscostring.core import kernel
from viscostring.core.kernel.extension import HEADERS, SOURCES, sources_digest
from viscostring.fmi.build import check_fmu
from viscostring.fmi.docs import markdown_table
from viscostring.fmi.string_table import STRING_FMU
from viscostring.fmi.table import Variable, check_value
from viscostring.core.parameters import PhysicalParameters

ROOT = Path(__file__).resolve().parents[1]
FMUTOOL = Path(sys.executable).with_name("fmutool")

INPUTS = {"speed": "m/s", "acceleration": "m/s2", "tension": "N"}
PARAMETERS = {"L": "m", "rho": "kg/m3", "A": "m2", "E1": "Pa", "E2": "Pa", "eta2": "Pa.s",
              "T0": "N", "max_step": "s"}


@pytest.mark.parametrize("n_modes, backend", [pytest.param(4, "c", marks=needs_kernel), (4, "numpy"),
                                              pytest.param(8, "c", marks=[pytest.mark.slow, needs_kernel]),
                                              pytest.param(16, "c", marks=[pytest.mark.slow, needs_kernel])])
def test_fmpy_validate_reports_no_problem(build_string_fmu, n_modes, backend):
    path = build_string_fmu(n_modes, backend)
    assert validate_fmu(str(path)) == [], f"fmpy validate found problems in the N={n_modes} build"
    proc = subprocess.run([sys.executable, "-c", "import sys; from fmpy.cli import main; sys.exit(main())",
                           "validate", str(path)], capture_output=True, text=True)
    assert proc.returncode == 0 and "No problems found" in proc.stdout, proc.stdout + proc.stderr


@pytest.mark.parametrize("n_modes, backend", [pytest.param(4, "c", marks=needs_kernel), (4, "numpy"),
                                              pytest.param(16, "c", marks=[pytest.mark.slow, needs_kernel])])
def test_fmu_manipulation_toolbox_check_passes(build_string_fmu, n_modes, backend):
    path = build_string_fmu(n_modes, backend)
    cmd = [str(FMUTOOL)] if FMUTOOL.exists() else [sys.executable, "-m", "fmu_manipulation_toolbox"]
    proc = subprocess.run(cmd + ["-input", str(path), "-check"], capture_output=True, text=True)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, f"fmutool -check failed (exit {proc.returncode}):\n{log}"
    assert "compliant with FMI-2.0" in log and "No semantic error" in log, log


def test_interface_names_units_and_causalities(string_fmu):
    md = read_model_description(str(string_fmu))
    assert md.modelName == "ViscoelasticString"
    assert md.coSimulation.modelIdentifier == "ViscoelasticString"
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    v = {x.name: x for x in md.modelVariables}
    for name, unit in INPUTS.items():
        assert (v[name].causality, v[name].variability, v[name].unit) == ("input", "continuous", unit), name
    for name, unit in PARAMETERS.items():
        assert (v[name].causality, v[name].variability, v[name].unit) == ("parameter", "fixed", unit), name
    for name in ("material", "strain"):
        assert v[name].type == "Integer" and v[name].causality == "parameter", name
    for i in range(1, 5):
        assert v[f"f0[{i}]"].causality == v[f"df0[{i}]"].causality == "parameter"
        assert v[f"f[{i}]"].causality == "output" and v[f"f[{i}]"].unit == "1"
    assert "f[5]" not in v and "f0[5]" not in v, "the default build has 4 modes"
    assert (v["w_mid"].unit, v["dynamic_tension"].unit) == ("m", "N")
    assert v["truncation_error"].causality == "output"
    missing = [x.name for x in md.modelVariables if not x.description]
    assert not missing, f"variables without a description: {missing}"
    defined = {u.name for u in md.unitDefinitions}
    assert {x.unit for x in md.modelVariables if x.unit} <= defined


def test_start_values_reproduce_fig4(string_fmu):
    md = read_model_description(str(string_fmu))
    s = {x.name: x.start for x in md.modelVariables}
    assert (float(s["speed"]), float(s["acceleration"]), float(s["tension"])) == (0.0, 0.0, 100.0)
    assert (float(s["L"]), float(s["rho"]), float(s["E1"]), float(s["E2"]), float(s["T0"])) == (
        1.0, 7860.0, 3e10, 3e10, 100.0)
    assert int(s["material"]) == 1 and int(s["strain"]) == 0 and float(s["max_step"]) == 0.0
    phys = PhysicalParameters(**{k: float(s[k]) for k in ("L", "rho", "A", "E1", "E2", "eta2", "T0")})
    nd = phys.to_nondimensional()
    assert math.isclose(nd.k1, 20.0, rel_tol=1e-12), nd
    assert math.isclose(nd.k2, 0.5, rel_tol=1e-12), nd
    assert math.isclose(nd.k3, 1000.0, rel_tol=1e-12), nd
    assert float(s["f0[1]"]) == 0.01 and all(float(s[f"f0[{i}]"]) == 0.0 for i in range(2, 5))
    assert all(float(s[f"df0[{i}]"]) == 0.0 for i in range(1, 5))
    de = md.defaultExperiment
    assert de.startTime == "0.0" or float(de.startTime) == 0.0
    assert float(de.stepSize) == 1e-4 and float(de.stopTime) > 0.0


def test_model_structure_outputs_and_initial_unknowns(string_fmu):
    md = read_model_description(str(string_fmu))
    outputs = {u.variable.name: u for u in md.outputs}
    expected = {f"f[{i}]" for i in range(1, 5)} | {"w_mid", "dynamic_tension", "truncation_error"}
    assert set(outputs) == expected
    for name, u in outputs.items():
        assert u.dependencies == [], f"{name}: outputs must not depend directly on inputs"
    initial = {u.variable.name: u for u in md.initialUnknowns}
    assert set(initial) == expected
    assert [d.name for d in initial["f[2]"].dependencies] == ["f0[2]"]
    assert {d.name for d in initial["w_mid"].dependencies} == {"L", "f0[1]", "f0[2]", "f0[3]", "f0[4]"}
    for u in md.initialUnknowns:
        assert all(d.causality == "parameter" for d in u.dependencies), u.variable.name


def test_archive_carries_package_config_and_documentation(string_fmu):
    with zipfile.ZipFile(string_fmu) as zf:
        names = set(zf.namelist())
        assert "resources/viscostring/core/integrate.py" in names
        assert "resources/viscostring/fmi/slave.py" in names
        assert "resources/viscostring_string_slave.py" in names
        assert "resources/pythonfmu/fmi2slave.py" in names
        assert not [n for n in names if "__pycache__" in n or n.endswith(".pyc")]
        assert json.loads(zf.read("resources/ViscoelasticString.json")) == {"n_modes": 4}
        page = zf.read("documentation/index.html").decode()
        root = ElementTree.fromstring(zf.read("modelDescription.xml"))
    for sv in root.iter("ScalarVariable"):
        base = sv.get("name").split("[")[0]
        assert f"<code>{base}" in page, f"documentation page does not describe {base}"
    for needle in ("LD_PRELOAD", "loggingOn", "numpy", "fmi2Discard", "N = 4"):
        assert needle in page, f"documentation page does not mention {needle}"


@pytest.mark.slow
@pytest.mark.parametrize("n_modes", [8, 16])
def test_larger_builds_have_all_modes(build_string_fmu, n_modes):
    md = read_model_description(str(build_string_fmu(n_modes)))
    names = {v.name for v in md.modelVariables}
    for prefix in ("f", "f0", "df0"):
        assert {f"{prefix}[{i}]" for i in range(1, n_modes + 1)} <= names, prefix
        assert f"{prefix}[{n_modes + 1}]" not in names, prefix
    assert len(md.outputs) == n_modes + 3


def test_build_cli_rejects_bad_mode_count(tmp_path):
    out = tmp_path / "bad.fmu"
    proc = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--modes", "0", "--output", str(out)],
                          capture_output=True, text=True)
    assert proc.returncode == 2, proc.stdout + proc.stderr        # a bad argument (argparse convention)
    assert "n_modes must be an integer in [1, 256], got 0" in proc.stderr, proc.stderr
    assert not out.exists() and not list(tmp_path.iterdir()), "a refused build must write nothing"


def test_value_check_messages_name_variable_value_and_range():
    tension = next(v for v in STRING_FMU.variables if v.name == "tension")
    assert check_value(tension, 100.0) is None
    for bad in (0.0, -5.0, math.nan, math.inf):
        msg = check_value(tension, bad)
        assert msg is not None and msg.startswith(f"tension = {bad!r} N"), msg
        assert "(0, inf)" in msg, msg
    material = next(v for v in STRING_FMU.variables if v.name == "material")
    msg = check_value(material, 3)
    assert "material = 3" in msg and "0 (elastic)" in msg and "2 (three-parameter differential law)" in msg
    e2 = next(v for v in STRING_FMU.variables if v.name == "E2")
    assert check_value(e2, 0.0) is None and "[0, inf)" in check_value(e2, -1.0)


def test_table_rejects_incomplete_rows():
    with pytest.raises(ValueError, match="description is required"):
        Variable("x", "Real", "input", "continuous", "")
    with pytest.raises(ValueError, match="unit 'furlong'"):
        Variable("x", "Real", "input", "continuous", "d", unit="furlong")
    with pytest.raises(ValueError, match="only Real"):
        Variable("n", "Integer", "parameter", "fixed", "d", unit="m")


def test_readme_table_lists_every_variable():
    table = markdown_table(STRING_FMU)
    for var in STRING_FMU.variables:
        assert f"`{var.name}" in table, var.name
    assert "`f[1..4]`" in table


# -- the compiled kernel the FMU carries (resources/kernel/, see viscostring.fmi.carried_kernel) -----
def _manifest(path) -> dict:
    with zipfile.ZipFile(path) as zf:
        return json.loads(zf.read("resources/kernel/kernel.json"))


def test_archive_carries_the_kernel_built_from_its_own_sources(build_string_fmu, fmu_backend, tmp_path):
    path = build_string_fmu(4, fmu_backend)
    manifest = _manifest(path)
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
        for name in SOURCES + HEADERS:
            (tmp_path / name).write_bytes(zf.read(f"resources/viscostring/core/kernel/{name}"))
    assert not [n for n in names if "/_vs_kernel." in n and not n.startswith("resources/kernel/")], \
        "the package copy must not carry an in-place library of the editable install"
    assert manifest["sources_sha256"] == sources_digest(tmp_path) == sources_digest(kernel.SOURCE_DIR)
    assert manifest["abi_version"] == kernel.ABI_VERSION
    libraries = [n for n in names if n.startswith("resources/kernel/") and not n.endswith(".json")]
    if fmu_backend == "c":
        platform = kernel.platform_folder()
        assert list(manifest["libraries"]) == [platform], manifest
        assert libraries == [f"resources/kernel/{manifest['libraries'][platform]}"], libraries
    else:
        assert manifest["libraries"] == {} and "--kernel no" in manifest["note"], manifest
        assert libraries == [], libraries
    assert check_fmu(path, STRING_FMU, {"n_modes": 4}, kernel=True) == []


@needs_kernel
def test_check_fmu_finds_a_kernel_that_does_not_match(build_string_fmu, tmp_path):
    path = build_string_fmu(4, "c")
    edited = tmp_path / "edited.fmu"
    rewrite_fmu(path, edited, lambda n, d: d + b"\n/* edited */\n" if n.endswith("core/kernel/vs_kernel.c") else d)
    problems = check_fmu(edited, STRING_FMU, {"n_modes": 4}, kernel=True)
    assert any("built from other sources" in p for p in problems), problems
    stripped = tmp_path / "stripped.fmu"
    rewrite_fmu(path, stripped, lambda n, d: None if n.endswith("_vs_kernel.so") else d)
    problems = check_fmu(stripped, STRING_FMU, {"n_modes": 4}, kernel=True)
    assert any("which is not in the archive" in p for p in problems), problems


@pytest.mark.slow
def test_build_without_a_compiler_says_so_and_runs_on_numpy(tmp_path):
    """CC names a missing program: --kernel auto builds an FMU without the kernel and says why;
    --kernel yes fails (exit 1) saying why; neither leaves a half-built file."""
    env = {**os.environ, "CC": "/nonexistent/cc"}
    out = tmp_path / "NoCompiler.fmu"
    proc = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--modes", "2", "--output", str(out)],
                          capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stderr
    assert "no compiled kernel, runs on numpy: the kernel could not be compiled" in proc.stdout, proc.stdout
    assert "/nonexistent/cc" in proc.stdout, proc.stdout
    assert _manifest(out)["libraries"] == {}
    strict = tmp_path / "Strict.fmu"
    proc = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--modes", "2", "--kernel", "yes",
                           "--output", str(strict)], capture_output=True, text=True, env=env)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "the compiled kernel could not be built" in proc.stderr, proc.stderr
    assert not strict.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["NoCompiler.fmu"]
