"""The native FMUs as files: validators, the same interface as the pythonfmu build (variable by
variable), the documentation page, the source FMU and its rebuild, the binary's dependencies and
exports, and the build command's failures."""

from __future__ import annotations

import html
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest
from fmpy import extract, platform, sharedLibraryExtension
from fmpy.validation import validate_fmu

from fmu_support import Session
from viscostring.fmi.docs import BACKENDS, documentation_html, sections
from viscostring.fmi.drive_table import DRIVE_FMU
from viscostring.fmi.native.build import C_DIR, LAYER_HEADERS, LAYER_SOURCES
from viscostring.fmi.native.nothing_table import NOTHING_FMU

ROOT = Path(__file__).resolve().parents[2]
FMUTOOL = Path(sys.executable).with_name("fmutool")
#: The FMU Compliance Checker (modelica-tools/FMUComplianceChecker), if one is installed: the
#: executable's path in $FMUCHECK, or fmuCheck.linux64 on PATH. See README, "Native FMUs".
FMUCHECK = os.environ.get("FMUCHECK") or shutil.which("fmuCheck.linux64")
#: Attributes that must differ between the builds (each build has its own GUID and date).
OWN_ATTRIBUTES = {"guid", "generationTool", "generationDateAndTime"}
#: Symbols the toolchain itself puts in .data/.bss of a shared library (crtstuff).
TOOLCHAIN_DATA = {"__dso_handle", "completed.0", "__TMC_END__"}


def _root(fmu) -> ElementTree.Element:
    return ElementTree.fromstring(zipfile.ZipFile(fmu).read("modelDescription.xml"))


def _shape(element: ElementTree.Element) -> tuple:
    """An element without its whitespace: (tag, attributes, children)."""
    return element.tag, dict(element.attrib), [_shape(child) for child in element]


def _binary(unzipped: Path, name: str) -> Path:
    return Path(unzipped) / "binaries" / platform / f"{name}{sharedLibraryExtension}"


@pytest.mark.parametrize("model", ["BeltDrive", "Nothing"])
def test_fmpy_validate_and_fmutool_check_report_no_problem(native_fmus, model):
    path = native_fmus[model]
    assert validate_fmu(str(path)) == [], f"fmpy validate found problems in {model}"
    proc = subprocess.run([sys.executable, "-c", "import sys; from fmpy.cli import main; "
                           "sys.exit(main())", "validate", str(path)], capture_output=True, text=True)
    assert proc.returncode == 0 and "No problems found" in proc.stdout, proc.stdout + proc.stderr
    cmd = [str(FMUTOOL)] if FMUTOOL.exists() else [sys.executable, "-m", "fmu_manipulation_toolbox"]
    proc = subprocess.run(cmd + ["-input", str(path), "-check"], capture_output=True, text=True)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, f"fmutool -check failed (exit {proc.returncode}):\n{log}"
    assert "compliant with FMI-2.0" in log and "No semantic error" in log, log


@pytest.mark.skipif(FMUCHECK is None, reason="FMU Compliance Checker not installed (set "
                    "FMUCHECK to its fmuCheck executable; see README, Native FMUs)")
@pytest.mark.parametrize("model, step", [("BeltDrive", 2e-4), ("Nothing", 1e-3)])
def test_compliance_checker_simulates_without_ld_preload(native_fmus, tmp_path, model, step):
    env = {k: v for k, v in os.environ.items() if k != "LD_PRELOAD"}
    out = tmp_path / "out.csv"
    proc = subprocess.run([FMUCHECK, "-h", str(step), "-s", "0.1", "-o", str(out),
                           str(native_fmus[model])], capture_output=True, text=True, env=env,
                          timeout=120)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, log
    assert "Simulation finished successfully at time 0.1" in log, log
    summary = log[log.index("FMU check summary"):]
    assert "0 warning(s) and error(s)" in summary and "0 Warning(s)" in summary \
        and "0 Error(s)" in summary, summary
    rows = np.genfromtxt(out, delimiter=",", names=True)
    values = rows.view((float, len(rows.dtype)))
    assert rows.size >= round(0.1 / step) and np.all(np.isfinite(values)), \
        f"the checker's simulation should give finite results at every step ({rows.size} rows)"


def test_model_descriptions_equal_variable_by_variable(drive_fmu, native_drive_fmu):
    """Names, value references, causality, variability, initial, type, unit, start, min/max,
    description, units, log categories, default experiment and ModelStructure are the same;
    only what must differ does: no needsExecutionTool, the host's memory callbacks, SourceFiles,
    and each build's own GUID, generation tool and date."""
    py, nat = _root(drive_fmu), _root(native_drive_fmu)
    py_vars, nat_vars = list(py.iter("ScalarVariable")), list(nat.iter("ScalarVariable"))
    assert len(py_vars) == len(nat_vars) == len(DRIVE_FMU.expand())
    for a, b in zip(py_vars, nat_vars):
        assert a.attrib == b.attrib, f"{a.get('name')}: {a.attrib} != {b.attrib}"
        (ta,), (tb,) = list(a), list(b)
        assert (ta.tag, ta.attrib) == (tb.tag, tb.attrib), f"{a.get('name')}: type element differs"
    for tag in ("UnitDefinitions", "LogCategories", "DefaultExperiment", "ModelStructure"):
        assert _shape(py.find(tag)) == _shape(nat.find(tag)), tag
    assert {k: v for k, v in py.attrib.items() if k not in OWN_ATTRIBUTES} == \
        {k: v for k, v in nat.attrib.items() if k not in OWN_ATTRIBUTES}
    assert "native" in nat.get("generationTool") and "PythonFMU" in py.get("generationTool")
    cs_py, cs_nat = dict(py.find("CoSimulation").attrib), dict(nat.find("CoSimulation").attrib)
    assert cs_py.pop("needsExecutionTool") == "true" and "needsExecutionTool" not in cs_nat
    assert cs_py.pop("canNotUseMemoryManagementFunctions") == "true"
    assert cs_nat.pop("canNotUseMemoryManagementFunctions") == "false"
    assert cs_py == cs_nat, "the other capabilities are the same"
    assert cs_nat["canHandleVariableCommunicationStepSize"] == "true"
    assert py.find("CoSimulation/SourceFiles") is None
    assert nat.find("CoSimulation/SourceFiles") is not None


def test_documentation_page_is_the_generated_one(drive_fmu, native_drive_fmu):
    """The same page (fmi.docs) for both builds, but for what each build returns on errors."""
    native_page = zipfile.ZipFile(native_drive_fmu).read("documentation/index.html").decode()
    python_page = zipfile.ZipFile(drive_fmu).read("documentation/index.html").decode()
    assert native_page == documentation_html(DRIVE_FMU, backend="native")
    assert python_page == documentation_html(DRIVE_FMU)
    values = DRIVE_FMU.documentation_values({})
    errors = {backend: dict(sections(DRIVE_FMU, backend))["Errors and statuses"].format(**values)
              for backend in BACKENDS}
    assert "fmi2Discard" in errors["pythonfmu"] and "fmi2Discard" not in errors["native"]
    assert "fmi2Error" in errors["native"] and "fmi2SetFMUstate" in errors["native"]
    swapped = (native_page.replace(html.escape(BACKENDS["native"]), html.escape(BACKENDS["pythonfmu"]))
               .replace(errors["native"], errors["pythonfmu"]))
    assert swapped == python_page, "the pages differ beyond the build line and the errors section"


def test_sources_are_complete_listed_and_current(native_drive_fmu):
    root = _root(native_drive_fmu)
    listed = [f.get("name") for f in root.iter("File")]
    with zipfile.ZipFile(native_drive_fmu) as zf:
        sources = {n[len("sources/"):]: zf.read(n) for n in zf.namelist() if n.startswith("sources/")}
    assert sorted(listed) == sorted(n for n in sources if n.endswith(".c")), \
        "<SourceFiles> must list exactly the C files of sources/"
    for name in LAYER_SOURCES + LAYER_HEADERS:
        assert sources[name] == (C_DIR / name).read_bytes(), f"sources/{name} is not the layer's"
    assert sources["model.c"] == (C_DIR / "models" / "BeltDrive" / "model.c").read_bytes()
    for header in ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h",
                   "model_variables.h"):
        assert header in sources, f"sources/ lacks {header}"
    assert root.get("guid").encode() in sources["model_variables.c"], \
        "the binary must carry the modelDescription's GUID"


def _run_drive(path, unzip_dir, steps=120) -> np.ndarray:
    s = Session(path, unzip_dir=unzip_dir, parameters={"two_way": 1, "rpm": 3500.0})
    names = [v.name for v in s.md.modelVariables if v.causality == "output"]
    rows = []
    try:
        for k in range(steps):
            s.set(tight_dynamic_tension=30.0 * np.sin(0.1 * k), slack_dynamic_tension=5.0)
            s.step(2e-4 if k % 3 else 7e-5)
            rows.append(s.get(*names))
    finally:
        s.close()
    return np.array(rows)


@pytest.mark.slow
def test_rebuild_from_the_fmus_own_sources_gives_identical_results(native_drive_fmu, tmp_path):
    """What a user on another platform does: fmpy's build support (``fmpy compile``) with its
    default settings, from the FMU's sources/ alone."""
    from fmpy.build import build_platform_binary
    original = Path(extract(str(native_drive_fmu), unzipdir=str(tmp_path / "original")))
    rebuilt = Path(extract(str(native_drive_fmu), unzipdir=str(tmp_path / "rebuilt")))
    shutil.rmtree(rebuilt / "binaries")
    (tmp_path / "build").mkdir()
    build_platform_binary(rebuilt, build_dir=tmp_path / "build")
    assert _binary(rebuilt, "BeltDrive").is_file()
    a = _run_drive(native_drive_fmu, str(original))
    b = _run_drive(native_drive_fmu, str(rebuilt))
    assert a.tobytes() == b.tobytes(), f"rebuilt binary differs by {np.abs(a - b).max():.3g}"


@pytest.mark.parametrize("model", ["BeltDrive", "Nothing"])
def test_binary_needs_no_python_exports_only_fmi_and_allocates_only_through_the_host(
        native_fmus, tmp_path, model):
    unzipped = Path(extract(str(native_fmus[model]), unzipdir=str(tmp_path / model)))
    binary = _binary(unzipped, model)
    ldd = subprocess.run(["ldd", str(binary)], capture_output=True, text=True).stdout
    assert "libpython" not in ldd and "python" not in ldd.lower(), ldd
    exported = subprocess.run(["nm", "-D", "--defined-only", str(binary)], capture_output=True,
                              text=True).stdout
    names = [line.split()[-1] for line in exported.splitlines() if line.strip()]
    assert names and all(n.startswith("fmi2") for n in names), \
        f"only fmi2 functions may be exported: {[n for n in names if not n.startswith('fmi2')]}"
    assert len(names) == 34, f"the 34 FMI 2.0 common and co-simulation functions, got {len(names)}"
    imported = subprocess.run(["nm", "-D", "--undefined-only", str(binary)], capture_output=True,
                              text=True).stdout
    for forbidden in ("malloc", "calloc", "realloc", " free"):
        assert forbidden not in imported, f"the FMU calls {forbidden.strip()}; memory must come " \
                                          f"from the host's callbacks"


@pytest.mark.parametrize("model", ["BeltDrive", "Nothing"])
def test_binary_has_no_mutable_static_data(native_fmus, tmp_path, model):
    """Only the toolchain's own entries live in .data/.bss: no global or static mutable state,
    so instances in one process and in threads cannot interfere."""
    unzipped = Path(extract(str(native_fmus[model]), unzipdir=str(tmp_path / model)))
    table = subprocess.run(["objdump", "-t", str(_binary(unzipped, model))], capture_output=True,
                           text=True).stdout
    writable = [line.split()[-1] for line in table.splitlines()
                if any(f" {section}\t" in line for section in (".data", ".bss"))]
    assert set(writable) <= TOOLCHAIN_DATA, f"mutable static data: {set(writable) - TOOLCHAIN_DATA}"


def _build_cmd(*args, env=None):
    return subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), *args], capture_output=True,
                          text=True, env=env, timeout=300, cwd=ROOT)


def test_string_model_is_not_built_natively_yet(tmp_path):
    out = tmp_path / "String.fmu"
    proc = _build_cmd("--backend", "native", "--model", "ViscoelasticString", "--output", str(out))
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "not built natively yet" in lines[0] and "pythonfmu" in lines[0], lines
    assert "Traceback" not in proc.stderr and not out.exists()


def test_without_a_compiler_the_build_fails_with_one_clear_line(tmp_path):
    out = tmp_path / "BeltDrive.fmu"
    env = dict(os.environ, CC=str(tmp_path / "no-such-cc"))
    proc = _build_cmd("--backend", "native", "--model", "BeltDrive", "--output", str(out), env=env)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "no C compiler found" in lines[0] and "no-such-cc" in lines[0], lines
    assert "Traceback" not in proc.stderr and not out.exists()


def test_pythonfmu_stays_the_default_backend():
    sys.path.insert(0, str(ROOT))
    try:
        import build_fmu
    finally:
        sys.path.remove(str(ROOT))
    args = build_fmu._parser().parse_args([])
    assert args.backend == "pythonfmu"


def test_nothing_fmu_passes_its_input_through(native_nothing_fmu):
    s = Session(native_nothing_fmu)
    try:
        for k, u in enumerate((0.5, -3.0, 1e6)):
            s.fmu.setReal([s.vr["u"]], [u])
            s.step(1e-3)
            assert s.fmu.getReal([s.vr["y"]]) == [u]
        assert NOTHING_FMU.model_name == s.md.modelName
    finally:
        s.close()
