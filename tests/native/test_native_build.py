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
from native_support import OTHER_STRING_MODES
from viscostring.fmi.docs import BACKENDS, documentation_html, sections
from viscostring.fmi.drive_table import DRIVE_FMU
from viscostring.fmi.native.build import C_DIR, LAYER_HEADERS, LAYER_SOURCES, TARGETS
from viscostring.fmi.native.nothing_table import NOTHING_FMU
from viscostring.fmi.string_table import STRING_FMU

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


def _native(request, model: str) -> Path:
    """The native FMU of a test parameter: a model name, or "ViscoelasticString-N"."""
    if "-" in model:
        return request.getfixturevalue("build_native_string")(int(model.split("-")[1]))
    return request.getfixturevalue("native_fmus")[model]


NATIVE_BUILDS = ["BeltDrive", "Nothing", "ViscoelasticString",
                 pytest.param(f"ViscoelasticString-{OTHER_STRING_MODES}", marks=pytest.mark.slow)]


@pytest.mark.parametrize("model", NATIVE_BUILDS)
def test_fmpy_validate_and_fmutool_check_report_no_problem(request, model):
    path = _native(request, model)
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
@pytest.mark.parametrize("model, step, fmu_warnings", [
    ("BeltDrive", 2e-4, ()), ("Nothing", 1e-3, ()),
    # the default Fig. 4 case at rest: the estimate is at its floor, no warning
    ("ViscoelasticString", 1e-4, ()),
    # with 16 modes the interior fit sees the local strain steepen from t = 0.073 s (tau = 7.1,
    # docs/truncation.md): one warning, at the end of the run (the excursion is still open)
    (f"ViscoelasticString-{OTHER_STRING_MODES}", 1e-4, ("fmi2Terminate: modal series not converged",))])
def test_compliance_checker_simulates_without_ld_preload(request, tmp_path, model, step,
                                                         fmu_warnings):
    env = {k: v for k, v in os.environ.items() if k != "LD_PRELOAD"}
    out = tmp_path / "out.csv"
    proc = subprocess.run([FMUCHECK, "-h", str(step), "-s", "0.1", "-n", "0", "-o", str(out),
                           str(_native(request, model))], capture_output=True, text=True, env=env,
                          timeout=120)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, log
    assert "Simulation finished successfully at time 0.1" in log, log
    summary = log[log.index("FMU check summary"):]
    reported = [line for line in log.splitlines() if "[FMU]" in line]
    assert len(reported) == len(fmu_warnings) and all(
        "[FMU status:Warning]" in line and words in line
        for line, words in zip(reported, fmu_warnings)), reported
    assert f"{len(fmu_warnings)} warning(s) and error(s)" in summary and "0 Warning(s)" in summary \
        and "0 Error(s)" in summary, summary
    rows = np.genfromtxt(out, delimiter=",", names=True)
    values = rows.view((float, len(rows.dtype)))
    assert rows.size >= round(0.1 / step) and np.all(np.isfinite(values)), \
        f"the checker's simulation should give finite results at every step ({rows.size} rows)"


#: (pythonfmu fixture, native fixture, table, build options) of each model with both builds.
BOTH_BUILDS = {
    "BeltDrive": ("drive_fmu", "native_drive_fmu", DRIVE_FMU, {}),
    "ViscoelasticString": ("kernel_string_fmu", "native_string_fmu", STRING_FMU, {"n_modes": 4}),
}


def _both(request, model):
    python, native, info, config = BOTH_BUILDS[model]
    return request.getfixturevalue(python), request.getfixturevalue(native), info, config


@pytest.mark.parametrize("model", sorted(BOTH_BUILDS))
def test_model_descriptions_equal_variable_by_variable(request, model):
    """Names, value references, causality, variability, initial, type, unit, start, min/max,
    description, units, log categories, default experiment and ModelStructure are the same;
    only what must differ does: no needsExecutionTool, the host's memory callbacks, SourceFiles,
    and each build's own GUID, generation tool and date."""
    python_fmu, native_fmu, info, config = _both(request, model)
    py, nat = _root(python_fmu), _root(native_fmu)
    py_vars, nat_vars = list(py.iter("ScalarVariable")), list(nat.iter("ScalarVariable"))
    assert len(py_vars) == len(nat_vars) == len(info.expand(config))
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


#: The section of each model's page that says what the build returns on errors.
ERRORS_SECTION = {"BeltDrive": "Errors and statuses",
                  "ViscoelasticString": "Errors, statuses and logging"}


@pytest.mark.parametrize("model", sorted(BOTH_BUILDS))
def test_documentation_page_is_the_generated_one(request, model):
    """The same page (fmi.docs) for both builds, but for the sections on what each build is and
    returns (errors; for the string also warnings, FMU states and how to run it)."""
    python_fmu, native_fmu, info, config = _both(request, model)
    native_page = zipfile.ZipFile(native_fmu).read("documentation/index.html").decode()
    python_page = zipfile.ZipFile(python_fmu).read("documentation/index.html").decode()
    assert native_page == documentation_html(info, config, backend="native")
    assert python_page == documentation_html(info, config)
    values = info.documentation_values(info.resolve_config(config))
    bodies = {backend: {title: body.format(**values) for title, body in sections(info, backend)}
              for backend in BACKENDS}
    errors = {backend: bodies[backend][ERRORS_SECTION[model]] for backend in BACKENDS}
    assert "fmi2Discard" in errors["pythonfmu"] and "fmi2Discard" not in errors["native"]
    assert "fmi2Error" in errors["native"] and "fmi2SetFMUstate" in errors["native"]
    swapped = native_page.replace(html.escape(BACKENDS["native"]), html.escape(BACKENDS["pythonfmu"]))
    for title, _ in info.native_documentation:
        swapped = swapped.replace(bodies["native"][title], bodies["pythonfmu"][title])
    assert swapped == python_page, "the pages differ beyond the build line and the native sections"
    if model == "ViscoelasticString":
        running = bodies["native"]["Running the FMU"]
        assert "LD_PRELOAD" in running and "no Python" in running and "numpy" in running


@pytest.mark.parametrize("model", ["BeltDrive", "ViscoelasticString"])
def test_sources_are_complete_listed_and_current(native_fmus, model):
    root = _root(native_fmus[model])
    listed = [f.get("name") for f in root.iter("File")]
    with zipfile.ZipFile(native_fmus[model]) as zf:
        sources = {n[len("sources/"):]: zf.read(n) for n in zf.namelist() if n.startswith("sources/")}
    assert sorted(listed) == sorted(n for n in sources if n.endswith(".c")), \
        "<SourceFiles> must list exactly the C files of sources/"
    for name in LAYER_SOURCES + LAYER_HEADERS:
        assert sources[name] == (C_DIR / name).read_bytes(), f"sources/{name} is not the layer's"
    assert sources["model.c"] == (C_DIR / "models" / model / "model.c").read_bytes()
    for path in TARGETS[model].extra_sources():
        assert sources[path.name] == path.read_bytes(), f"sources/{path.name} is not the package's"
    if model == "ViscoelasticString":
        assert {"vs_kernel.c", "vs_frame.c"} <= set(listed) and {"vs_kernel.h", "vs_frame.h"} <= set(sources), \
            "the step kernel (vs_kernel.c, vs_frame.c) is compiled in"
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


def _run_string(path, unzip_dir, steps=120) -> np.ndarray:
    s = Session(path, unzip_dir=unzip_dir, parameters={"material": 2, "df0[2]": 0.05})
    rows = []
    try:
        for k in range(steps):
            s.set(speed=20.0 * np.sin(0.1 * k), acceleration=300.0, tension=100.0 + 5.0 * (k % 4))
            s.step(1e-4 if k % 3 else 3.7e-5)
            rows.append(s.outputs())
    finally:
        s.close()
    return np.array(rows)


@pytest.mark.slow
@pytest.mark.parametrize("model, runner", [("BeltDrive", _run_drive),
                                           ("ViscoelasticString", _run_string)])
def test_rebuild_from_the_fmus_own_sources_gives_identical_results(native_fmus, tmp_path, model,
                                                                   runner):
    """What a user on another platform does: fmpy's build support (``fmpy compile``) with its
    default settings, from the FMU's sources/ alone."""
    from fmpy.build import build_platform_binary
    fmu = native_fmus[model]
    original = Path(extract(str(fmu), unzipdir=str(tmp_path / "original")))
    rebuilt = Path(extract(str(fmu), unzipdir=str(tmp_path / "rebuilt")))
    shutil.rmtree(rebuilt / "binaries")
    (tmp_path / "build").mkdir()
    build_platform_binary(rebuilt, build_dir=tmp_path / "build")
    assert _binary(rebuilt, model).is_file()
    a = runner(fmu, str(original))
    b = runner(fmu, str(rebuilt))
    assert np.all(np.isfinite(a)) and np.abs(np.diff(a, axis=0)).max() > 0, "the run moves"
    assert a.tobytes() == b.tobytes(), f"rebuilt binary differs by {np.abs(a - b).max():.3g}"


@pytest.mark.parametrize("model", ["BeltDrive", "Nothing", "ViscoelasticString"])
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


@pytest.mark.parametrize("model", ["BeltDrive", "Nothing", "ViscoelasticString"])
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


@pytest.mark.slow
def test_one_string_fmu_with_its_mode_count(tmp_path):
    """``--backend native --modes N --output PATH`` builds one string FMU (f[1..N]) and nothing
    else; an impossible mode count is a usage error before any work."""
    out = tmp_path / "String6.fmu"
    proc = _build_cmd("--backend", "native", "--modes", "6", "--output", str(out))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["String6.fmu"], "only the string FMU"
    names = [sv.get("name") for sv in _root(out).iter("ScalarVariable")]
    assert [n for n in names if n.startswith("f[")] == [f"f[{i}]" for i in range(1, 7)]
    assert "native" in _root(out).get("generationTool")
    bad = _build_cmd("--backend", "native", "--modes", "0", "--output", str(tmp_path / "x.fmu"))
    assert bad.returncode == 2 and "--modes" in bad.stderr and not (tmp_path / "x.fmu").exists()


@pytest.mark.slow
def test_building_all_writes_both_fmus_and_the_belt_ssp_under_native(tmp_path):
    from viscostring.cosim import read_ssp
    from viscostring.studies.belt import BELT_SPAN_MODES, string_mode_count
    proc = _build_cmd("--backend", "native", "--dir", str(tmp_path))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    folder = tmp_path / "native"
    assert sorted(p.name for p in folder.iterdir()) == ["BeltDrive.fmu", "ViscoelasticString.fmu",
                                                        "belt_drive.ssp"]
    spec = read_ssp(folder / "belt_drive.ssp")
    assert [c.name for c in spec.components] == ["tight", "slack", "drive"]
    with zipfile.ZipFile(folder / "belt_drive.ssp") as zf:
        assert zf.read("resources/BeltDrive.fmu") == (folder / "BeltDrive.fmu").read_bytes(), "the SSP holds BeltDrive.fmu"
        span_fmu = tmp_path / "span.fmu"
        span_fmu.write_bytes(zf.read("resources/ViscoelasticString.fmu"))
    # the SSP's spans are a string FMU built with the converged mode count, the standalone one has --modes
    assert string_mode_count(span_fmu) == BELT_SPAN_MODES and string_mode_count(folder / "ViscoelasticString.fmu") == 4
    assert all(len([k for k in spec.component(span).parameters if k.startswith("f0[")]) == BELT_SPAN_MODES
               for span in ("tight", "slack"))


@pytest.mark.parametrize("args", [("--model", "BeltDrive", "--output", "BeltDrive.fmu"),
                                  ("--modes", "8", "--output", "String.fmu"), ()])
def test_without_a_compiler_the_build_fails_with_one_clear_line(tmp_path, args):
    args = [str(tmp_path / a) if a.endswith(".fmu") else a for a in args]
    env = dict(os.environ, CC=str(tmp_path / "no-such-cc"))
    proc = _build_cmd("--backend", "native", "--dir", str(tmp_path / "models"), *args, env=env)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "no C compiler found" in lines[0] and "no-such-cc" in lines[0], lines
    assert "Traceback" not in proc.stderr and not list(tmp_path.rglob("*.fmu"))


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
