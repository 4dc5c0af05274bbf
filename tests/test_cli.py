"""The command-line tool as a user runs it: subcommands on small cases, exit codes, messages, files."""

import csv
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from backends import needs_kernel
from viscostring.app.case import Case, case_to_toml, load_case
from viscostring.app.readme import render

ROOT = Path(__file__).resolve().parents[1]
SMALL = ["--duration", "0.005", "--output-interval", "0.0005", "--quiet"]


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "viscostring.app.cli", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd, timeout=600)


def cli(capsys, *args):
    """The CLI's main() in this process (fast, same code as the console script): (code, out, err)."""
    from viscostring.app.cli import main
    try:
        code = main([str(a) for a in args])
    except SystemExit as exc:           # argparse's usage errors and --help
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def read_csv(path):
    with open(path) as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


@pytest.mark.slow
def test_help_explains_every_simulate_option_with_units():
    out = run_cli("simulate", "--help").stdout
    for option, unit in (("--speed", "[m/s]"), ("--tension", "[N]"), ("--duration", "[s]"),
                         ("--eta2", "[Pa.s]"), ("--output-interval", "[s]"), ("--L", "[m]")):
        assert option in out and unit in out, f"{option} / {unit} missing from --help"
    top = run_cli("--help")
    assert top.returncode == 0 and "simulate" in top.stdout and "build" in top.stdout


@pytest.mark.slow
def test_simulate_core_writes_csv_and_png(tmp_path):
    proc = run_cli("simulate", "--engine", "core", "--modes", "3", *SMALL, "--out", tmp_path)
    assert proc.returncode == 0, proc.stderr
    header, data = read_csv(tmp_path / "simulate.csv")
    assert header == ["t_s", "f1", "f2", "f3", "w_mid_m", "truncation_error", "truncation_error_peak"]
    assert data.shape == (11, 7) and data[0, 1] == pytest.approx(0.01)
    assert data[-1, 0] == pytest.approx(0.005)
    import matplotlib.image
    img = matplotlib.image.imread(tmp_path / "simulate.png")
    assert img.shape[0] > 100 and img.shape[1] > 100


@pytest.mark.slow
@needs_kernel
@pytest.mark.parametrize("frame", [[], ["--frame", "material", "--inflow-strain", "0.0004", "--speed", "20"]],
                         ids=["spatial", "material"])
def test_simulate_through_the_fmu_matches_the_core(tmp_path, kernel_string_fmu, frame):
    """Constant speed and tension: the FMU's held inputs are exact, so both engines step the same
    equations on the same internal grid (in either frame: the FMU engine passes the case's)."""
    fmu = run_cli("simulate", "--engine", "fmu", "--fmu", kernel_string_fmu, *SMALL, *frame, "--out", tmp_path,
                  "--name", "fmu")
    core = run_cli("simulate", "--engine", "core", "--modes", "4", *SMALL, *frame, "--out", tmp_path, "--name", "core")
    assert fmu.returncode == 0 and core.returncode == 0, fmu.stderr + core.stderr
    assert "ViscoelasticString steps on the compiled kernel" in fmu.stdout, fmu.stdout + fmu.stderr
    _, a = read_csv(tmp_path / "fmu.csv")
    _, b = read_csv(tmp_path / "core.csv")
    assert np.abs(a[:, 1:6] - b[:, 1:6]).max() < 1e-12


@pytest.mark.slow
@needs_kernel
def test_the_readme_main_job_through_the_fmu_is_converged_and_quiet(tmp_path, build_string_fmu):
    """`viscostring simulate` as the README runs it (the fmu engine, on the FMU of the case's 24
    modes): no warning (the FMU's truncation_error stays within its convergence_tolerance), only
    the backend line and the files written on stdout, and the FMU's estimate column agrees with
    the core engine's (measured: both 2.8e-4 at most)."""
    fmu = build_string_fmu(Case().modes)
    main = run_cli("simulate", "--fmu", fmu, "--quiet", "--out", tmp_path, "--name", "main")
    assert main.returncode == 0 and main.stderr == "", main.stderr
    lines = main.stdout.splitlines()
    assert len(lines) == 2 and "steps on the compiled kernel" in lines[0] and lines[1].startswith("wrote "), lines
    header, data = read_csv(tmp_path / "main.csv")
    assert header[-2:] == ["w_mid_m", "truncation_error_peak"], header
    core = run_cli("simulate", "--engine", "core", "--quiet", "--out", tmp_path, "--name", "core")
    _, ref = read_csv(tmp_path / "core.csv")
    print(f"main job through the FMU: estimate max {data[:, -1].max():.2e}; core engine {ref[:, -1].max():.2e}")
    assert data[:, -1].max() < 1e-3 and data[:, -1].max() == pytest.approx(ref[:, -1].max(), rel=0.05)


@pytest.mark.slow
def test_the_readme_main_job_is_converged_and_quiet(tmp_path):
    """`viscostring simulate --engine core` on its defaults (the Fig. 4 case, N = 24, tau <= 3.5):
    no warning, the estimate within the default tolerance at every output (measured 2.8e-4 of the
    peak amplitude), and the run within it against 96 modes (measured 2.7e-4)."""
    from viscostring.core.truncation import peak_relative_difference
    main = run_cli("simulate", "--engine", "core", "--quiet", "--out", tmp_path, "--name", "main")
    assert main.returncode == 0 and "warning" not in main.stderr, main.stderr
    header, data = read_csv(tmp_path / "main.csv")
    assert header[25:] == ["w_mid_m", "truncation_error", "truncation_error_peak"], header
    assert abs(data[-1, 0] - Case().duration) <= Case().output_interval and np.max(data[:, -1]) < 5e-4, data[-1]
    fine = run_cli("simulate", "--engine", "core", "--quiet", "--modes", "96", "--out", tmp_path, "--name", "fine")
    assert fine.returncode == 0, fine.stderr
    _, ref = read_csv(tmp_path / "fine.csv")
    phys = Case().physical()
    measured = float(np.max(peak_relative_difference(phys.tau(data[:, 0]), data[:, 1:25], ref[:, 1:97])))
    print(f"main job: estimate max {np.max(data[:, -1]):.2e}, measured against 96 modes {measured:.2e}")
    assert measured < 1e-3, measured


@pytest.mark.slow
def test_case_file_round_trip_and_override(tmp_path):
    case = Case(modes=3, speed=10.0, f0=[0.002, 0.001], tension_amplitude=5.0, tension_frequency=50.0)
    path = tmp_path / "case.toml"
    path.write_text(case_to_toml(case))
    back = load_case(path, speed=12.0)
    assert back.modes == 3 and back.f0 == [0.002, 0.001] and back.speed == 12.0
    assert back.tension_amplitude == 5.0
    proc = run_cli("simulate", "--engine", "core", "--case", path, *SMALL, "--out", tmp_path)
    assert proc.returncode == 0, proc.stderr
    header, _ = read_csv(tmp_path / "simulate.csv")
    assert header[1:4] == ["f1", "f2", "f3"]


def test_readme_case_file_example_shows_the_real_defaults(tmp_path):
    text = (ROOT / "README.md").read_text()
    block = re.search(r"```toml\n(.*?)```", text, re.S).group(1)
    path = tmp_path / "readme_case.toml"
    path.write_text(block)
    assert load_case(path) == Case(), "the README's case file must hold exactly the defaults"
    assert "L = 1.0 " in block and "T0 = 100.0 " in block, "the Fig. 4 string, not another case"


def test_readme_generated_blocks_are_current():
    """The FMU table and the case-file example are generated; a stale copy fails here."""
    text = (ROOT / "README.md").read_text()
    assert render(text) == text, "README blocks are stale: run python -m viscostring.app.readme README.md"


@pytest.mark.parametrize("args, message", [
    (["simulate", "--modes", "0"], "modes must be an integer in [1, "),
    (["simulate", "--tension", "-5"], "tension must be > 0"),
    (["simulate", "--material", "steel"], "invalid choice: 'steel'"),
    (["simulate", "--duration", "nan"], "duration must be a finite real number"),
    (["simulate", "--tension-amplitude", "150"], "tension_amplitude must be < tension"),
    (["simulate", "--case", "/nonexistent/case.toml"], "does not exist"),
    (["simulate", "--engine", "fmu", "--fmu", "/nonexistent.fmu"], "does not exist"),
    (["simulate", "--modes", "four"], "invalid"),
    (["simulate", "--no-such"], "unrecognized arguments"),
    (["simulate", "--frame", "lagrangian"], "invalid choice: 'lagrangian'"),
    (["simulate", "--inflow-strain", "0.01"], "inflow_strain = 0.01 is the strain of the material entering"),
    (["simulate", "--frame", "material", "--speed", "-1"], "the speed must stay >= 0, got speed = -1.0"),
    (["frobnicate"], "invalid choice"),
    ([], "required"),
])
def test_usage_errors_give_one_line_and_exit_2(capsys, args, message):
    """argparse's convention for everything wrong on the command line, in one prefix style."""
    simulate = bool(args) and args[0] == "simulate"
    engine = ["--engine", "core"] if simulate and "--engine" not in args else []
    rest = [*SMALL, *engine] if simulate else []
    code, _, err = cli(capsys, *args[:1], *rest, *args[1:])      # the options under test come last and win
    assert code == 2, (code, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "error: " in lines[0], err
    assert lines[0].startswith("viscostring"), f"one prefix style: {lines[0]}"


#: k3 = 1 (eta2 1000 times the default) over tau = 2.9: the material frame changes f1 by ~1e-4.
FRAME_CASE = ["--eta2", "614231226.8", "--modes", "4", "--duration", "0.03", "--output-interval", "0.003", "--quiet"]


@pytest.mark.slow
def test_simulate_in_the_material_frame(capsys, tmp_path):
    """--frame material runs StringModel(frame="material") through the case's span: the CSV equals
    the library run of the same case, and differs from the spatial frame by the frame's effect."""
    runs = {}
    for frame in ("spatial", "material"):
        code, out, err = cli(capsys, "simulate", "--engine", "core", *FRAME_CASE, "--frame", frame, "--out", tmp_path,
                             "--name", frame)
        assert code == 0, err
        runs[frame] = read_csv(tmp_path / f"{frame}.csv")[1]
    case = Case(eta2=614231226.8, modes=4, duration=0.03, output_interval=0.003, frame="material")
    span = case.span()
    assert span.model.frame == "material" and span.model.frame_law is not None
    for t in case.times():
        span.advance_to(float(t))
    assert np.abs(runs["material"][-1, 1:5] - span.f).max() < 1e-12, "CLI and library differ"
    gap = np.abs(runs["material"][:, 1:5] - runs["spatial"][:, 1:5]).max()
    assert 1e-6 < gap < 1e-3, f"frames differ by {gap:.2e} (k3 = 1: expected ~1e-4)"


def test_frame_in_case_files_and_help(capsys, tmp_path):
    path = tmp_path / "frame.toml"
    path.write_text('[model]\nframe = "material"\ninflow_strain = 1e-4\n')
    case = load_case(path)
    assert case.frame == "material" and case.inflow_strain == 1e-4
    assert load_case(tmp_path / "frame.toml", frame="material").span().model.inflow_strain == 1e-4
    assert 'frame = "material"' in case_to_toml(case) and "inflow_strain = 0.0001" in case_to_toml(case)
    code, out, _ = cli(capsys, "simulate", "--help")
    text = " ".join(out.split())
    assert code == 0 and "--frame {spatial,material}" in text and "(default: spatial)" in text
    assert "--inflow-strain" in text and "(default: 0)" in text
    assert case.fmu_start_values()["frame"] == 1


def test_the_fmu_engine_without_a_frame_parameter_refuses_the_material_frame(tmp_path, monkeypatch):
    """Until the FMU declares ``frame``, a material-frame case cannot run through it: one clear error
    (a spatial case passes the parameters the FMU has)."""
    from viscostring.app import runner

    class Variable:
        def __init__(self, name):
            self.name = name

    class Description:
        modelVariables = [Variable(n) for n in Case().fmu_start_values()
                          if n not in ("frame", "inflow_strain")]
    monkeypatch.setattr("fmpy.read_model_description", lambda path: Description())
    spatial = runner.fmu_start_values(Case(), "any.fmu")
    assert "frame" not in spatial and spatial["material"] == Case().fmu_start_values()["material"]
    with pytest.raises(ValueError, match="has no parameter frame .*frame = 'material'.*--engine core"):
        runner.fmu_start_values(Case(frame="material"), "any.fmu")


@pytest.mark.parametrize("body, message", [
    ("[model]\nmodes = 0\n", "modes must be an integer in [1, "),
    ("[excitation]\nspeeed = 3.0\n", "excitation.speeed is unknown"),
    ("[initial]\nf0 = \"0.01\"\n", "f0 must be a number (mode 1) or a list of numbers, got the string '0.01'"),
])
def test_bad_case_files_are_runtime_failures_naming_the_key(capsys, tmp_path, body, message):
    path = tmp_path / "bad.toml"
    path.write_text(body)
    code, _, err = cli(capsys, "simulate", "--engine", "core", "--case", path, *SMALL)
    assert code == 1, (code, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("viscostring simulate: error: ") and message in lines[0], err


@pytest.mark.parametrize("key, value, expected", [("f0", "0.02", [0.02]), ("df0", "1", [1.0]),
                                                  ("f0", "[0.01, 0.002]", [0.01, 0.002])])
def test_case_file_scalar_amplitude_means_mode_1(tmp_path, key, value, expected):
    path = tmp_path / "scalar.toml"
    path.write_text(f"[initial]\n{key} = {value}\n")
    case = load_case(path)
    assert getattr(case, key) == expected, f"{key} = {value} read as {getattr(case, key)}"


@pytest.mark.slow
def test_simulate_warns_of_supercritical_speed(tmp_path):
    proc = run_cli("simulate", "--engine", "core", "--speed", "120", *SMALL, "--out", tmp_path)
    assert "critical speed" in proc.stderr, proc.stderr


@pytest.mark.slow
def test_readme_python_example_runs():
    text = (ROOT / "README.md").read_text()
    block = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    namespace = {}
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        exec(compile(block, "README.md", "exec"), namespace)
    res = namespace["res"]
    assert res.f.shape == (1001, 16) and abs(res.f[0, 0] - 0.01) < 1e-15
    span = namespace["span"]
    assert span.time == pytest.approx(0.01) and span.converged, (span.time, span.truncation_error)
    imports = re.findall(r"^\s*(?:from|import)\s+([\w.]+)", block, re.M)
    assert all(m in ("numpy", "viscostring") for m in imports), f"only top-level imports: {imports}"


@pytest.mark.slow
def test_figures_subcommand_writes_readable_png_and_csv(tmp_path):
    proc = run_cli("figures", "--quick", "--only", "3,5", "--out", tmp_path, "--quiet")
    assert proc.returncode == 0, proc.stderr
    import matplotlib.image
    for name in ("fig3", "fig5"):
        assert matplotlib.image.imread(tmp_path / f"{name}.png").shape[0] > 100
        header, data = read_csv(tmp_path / f"{name}.csv")
        assert len(header) >= 2 and data.shape[0] > 10, name
    bad = run_cli("figures", "--only", "12", "--out", tmp_path)
    assert bad.returncode == 1 and len(bad.stderr.strip().splitlines()) == 1, bad.stderr


@pytest.mark.slow
def test_validate_subcommand_writes_the_report_and_its_figures(tmp_path):
    page = tmp_path / "VALIDATION.md"
    proc = run_cli("validate", "--quick", "--output", page)
    assert proc.returncode == 0, proc.stderr
    text = page.read_text()
    for needle in ("Conclusion", "docs/model.md", "misprint"):
        assert needle.lower() in text.lower(), needle
    links = re.findall(r"\]\(([^)]+\.png)\)", text)
    assert links and all((tmp_path / link).is_file() for link in links), links[:3]


@pytest.mark.slow
def test_stability_subcommand_chart_and_errors(tmp_path):
    proc = run_cli("stability", "chart", "--grid", "4", "3", "--scheduler", "serial", "--out", tmp_path)
    assert proc.returncode == 0, proc.stderr
    with open(tmp_path / "chart.csv", newline="") as fh:       # an ordinary CSV: header, then rows
        rows = list(csv.reader(fh))
    assert rows[0][:3] == ["b1", "Omega0", "growth_rate"], rows[0]
    rows = rows[1:]
    assert len(rows) == 12 and all(abs(float(r[2])) < 1e-12 for r in rows if float(r[0]) == 0.0)
    assert (tmp_path / "chart.csv.meta.json").is_file(), "the chart's description goes to a sidecar"
    assert (tmp_path / "chart.png").stat().st_size > 1000
    usage = run_cli("stability", "chart", "--grid", "4")
    assert usage.returncode == 2 and len(usage.stderr.strip().splitlines()) == 1, usage.stderr
    bad = run_cli("stability", "chart", "--fixed", "b9=1", "--scheduler", "serial", "--out", tmp_path)
    assert bad.returncode == 2 and "--fixed expects NAME=VALUE" in bad.stderr and "Traceback" not in bad.stderr
    assert bad.stderr.startswith("viscostring stability chart: error: "), bad.stderr
    assert "units of the wave speed" in run_cli("stability", "chart", "--help").stdout


@pytest.mark.slow
def test_belt_subcommand_run_writes_plot_and_table(tmp_path, belt_ssp):
    proc = run_cli("belt", "run", "--ssp", belt_ssp, "--rpm", "3000", "--t-end", "0.02", "--out", tmp_path)
    assert proc.returncode == 0, proc.stderr
    header, data = read_csv(tmp_path / "belt_run_3000rpm.csv")
    assert data.shape[0] >= 100 and any("tension" in h for h in header), header
    assert (tmp_path / "belt_run_3000rpm.png").stat().st_size > 1000
    out = proc.stdout
    assert "{" not in out and "tight span (L = 0.3 m)" in out and "slack span (L = 0.25 m)" in out, out
    assert "mode 1" in out and "growth" in out and "tension" in out and "3000 rpm" in out, out
    missing = run_cli("belt", "run", "--ssp", tmp_path / "none.ssp")
    assert missing.returncode == 2 and "viscostring build" in missing.stderr
    assert len(missing.stderr.strip().splitlines()) == 1 and "Traceback" not in missing.stderr
    assert missing.stderr.startswith("viscostring belt run: error: "), missing.stderr
    bad = run_cli("belt", "run", "--ssp", belt_ssp, "--T-pre", "-1")
    assert bad.returncode == 2 and "T_pre = -1.0 N is not allowed" in bad.stderr, bad.stderr
    assert "[rpm]" in run_cli("belt", "sweep", "--help").stdout


#: Runs the CLI where dask.distributed cannot be imported (as without the 'dask' extra).
NO_DASK = ("import sys; sys.modules['distributed'] = None; "
           "from viscostring.app.cli import main; sys.exit(main(sys.argv[1:]))")


@pytest.mark.slow
@pytest.mark.parametrize("args", [["stability", "chart", "--grid", "3", "2"], ["belt", "sweep", "--rpm-start", "3000",
                                                                            "--rpm-stop", "3000", "--t-end", "0.01"]])
def test_dask_commands_without_dask_name_the_extra(tmp_path, belt_ssp, args):
    extra = ["--ssp", str(belt_ssp)] if args[0] == "belt" else []
    proc = subprocess.run([sys.executable, "-c", NO_DASK, *args, *extra, "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1, (proc.returncode, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "viscostring[dask]" in lines[0] and "--scheduler serial" in lines[0], lines[0]
    assert lines[0].startswith(f"viscostring {args[0]} {args[1]}: error: "), lines[0]


@pytest.mark.slow
def test_simulate_takes_the_mode_count_from_the_fmu(tmp_path, build_string_fmu):
    fmu8 = build_string_fmu(8)
    proc = run_cli("simulate", "--engine", "fmu", "--fmu", fmu8, *SMALL, "--out", tmp_path)
    assert proc.returncode == 0, proc.stderr
    header, _ = read_csv(tmp_path / "simulate.csv")
    assert header[1:9] == [f"f{i}" for i in range(1, 9)], header
    clash = run_cli("simulate", "--engine", "fmu", "--fmu", fmu8, "--modes", "4", *SMALL, "--out", tmp_path)
    assert clash.returncode == 2 and "built with 8 modes" in clash.stderr, clash.stderr


@pytest.mark.slow
def test_stability_chart_says_all_stable_and_warns_of_supercritical_speed(tmp_path):
    """A plane without any unstable point says so in the output and on the plot; a supercritical
    mean speed in --fixed is computed but warned about."""
    args = ["stability", "chart", "--x", "Omega_f", "--x-range", "1", "2", "--y", "nu", "--y-range", "0", "0.01",
            "--grid", "3", "2", "--modes", "2", "--scheduler", "serial", "--out", tmp_path]
    proc = run_cli(*args)
    assert proc.returncode == 0, proc.stderr
    assert "all stable" in proc.stdout, proc.stdout
    from viscostring.studies.stability_output import chart_figure, load_chart_csv
    chart = load_chart_csv(tmp_path / "chart.csv")
    fig = chart_figure(chart)
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert any("all stable" in t for t in texts) and len(fig.axes) == 1, (texts, len(fig.axes))
    fast = run_cli(*args, "--fixed", "b0=1.2")
    assert fast.returncode == 0 and "warning" in fast.stderr and "supercritical" in fast.stderr, fast.stderr


@pytest.mark.slow
def test_build_subcommand_builds_a_valid_fmu(tmp_path):
    out = tmp_path / "String2.fmu"
    proc = run_cli("build", "--model", "ViscoelasticString", "--modes", "2", "--output", out)
    assert proc.returncode == 0, proc.stderr
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu
    assert validate_fmu(str(out)) == []
    names = [v.name for v in read_model_description(str(out)).modelVariables]
    assert "f[2]" in names and "f[3]" not in names
    bad = run_cli("build", "--model", "ViscoelasticString", "--modes", "0", "--output", out)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1, bad.stderr
    plain = run_cli("build", "--modes", "3", "--output", tmp_path / "plain.fmu")   # no --model
    from viscostring.core.kernel import platform_folder
    said = f"(ViscoelasticString, 3 modes; carries the compiled kernel for {platform_folder()})"
    assert plain.returncode == 0 and said in plain.stdout, plain.stdout


@pytest.mark.slow
def test_build_subcommand_builds_a_native_fmu_and_says_so_without_a_compiler(tmp_path):
    import zipfile
    from xml.etree import ElementTree
    out = tmp_path / "String3.fmu"
    proc = run_cli("build", "--backend", "native", "--modes", "3", "--output", out)
    assert proc.returncode == 0 and "(ViscoelasticString, 3 modes, native)" in proc.stdout, \
        proc.stdout + proc.stderr
    root = ElementTree.fromstring(zipfile.ZipFile(out).read("modelDescription.xml"))
    assert "native" in root.get("generationTool")
    assert [v.get("name") for v in root.iter("ScalarVariable") if v.get("name").startswith("f[")] \
        == ["f[1]", "f[2]", "f[3]"]
    env = dict(os.environ, CC=str(tmp_path / "no-such-cc"))
    missing = subprocess.run([sys.executable, "-m", "viscostring.app.cli", "build", "--backend",
                              "native", "--dir", str(tmp_path / "models")], capture_output=True,
                             text=True, env=env, timeout=300)
    lines = missing.stderr.strip().splitlines()
    assert missing.returncode == 1 and len(lines) == 1, missing.stderr
    assert lines[0].startswith("viscostring build: error: FMU build failed: ") \
        and "no C compiler found" in lines[0], lines
    assert not (tmp_path / "models").exists()


@pytest.mark.slow
def test_build_checks_its_options_before_writing_anything(tmp_path):
    """Building all models with a bad mode count used to write BeltDrive.fmu first."""
    folder = tmp_path / "models"
    proc = run_cli("build", "--modes", "0", "--dir", folder)
    assert proc.returncode == 2 and "modes" in proc.stderr, proc.stderr
    written = sorted(p.name for p in folder.rglob("*")) if folder.exists() else []
    assert not written, f"a refused build wrote {written}"


def test_every_option_of_every_subcommand_shows_its_default():
    import argparse
    from viscostring.app.cli import build_parser

    def options(parser, path):
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    yield from options(sub, path + [name])
            elif action.option_strings and action.dest != "help":
                yield " ".join(path), action

    seen = {}
    for path, action in options(build_parser(), ["viscostring"]):
        assert action.help and "default" in action.help, f"{path} {action.option_strings[0]}: {action.help!r}"
        seen[(path, action.option_strings[0])] = action.help
    for path, flag, shown in (("viscostring stability chart", "--grid", "(default: 100 100)"),
                              ("viscostring belt run", "--t-end", "(default: 2)"),
                              ("viscostring belt sweep", "--step", "(default: 0.0002)"),
                              ("viscostring belt run", "--rpm", "(default: 4630)"),
                              ("viscostring simulate", "--modes", "(default: 24)"),
                              ("viscostring simulate", "--convergence-tolerance", "(default: 0.001)")):
        assert shown in seen[(path, flag)], f"{path} {flag}: {seen[(path, flag)]!r}"


def test_belt_run_summary_lists_the_lowest_modes_and_says_where_the_rest_are():
    """The shipped spans have 72 modes: the one-run summary shows the lowest SUMMARY_MODES per span
    and points to the CSV for the others (a line per span, not 72 entries)."""
    from viscostring.app.cli_belt import SUMMARY_MODES, summary
    from viscostring.studies.belt import SPANS, BeltStudyConfig
    n = 72
    metrics = {}
    for span in SPANS:
        metrics.update({f"{span}_peak_{i}_m": 1e-5 / i for i in range(1, n + 1)})
        metrics.update({f"{span}_growth_{i}_per_s": 0.0 for i in range(1, n + 1)})
        metrics.update({f"{span}_w_mid_peak_m": 1e-5, f"{span}_tension_min_N": 390.0,
                        f"{span}_tension_max_N": 400.0, f"{span}_speed_ratio_max": 0.4})
    text = summary(metrics, BeltStudyConfig(), 3000.0)
    lines = [line for line in text.splitlines() if "peak L f_n" in line]
    assert len(lines) == len(SPANS)
    for line in lines:
        assert line.count("mode ") == SUMMARY_MODES, line
        assert f"mode {SUMMARY_MODES} " in line and f"mode {SUMMARY_MODES + 1} " not in line, line
        assert line.endswith(f"modes {SUMMARY_MODES + 1}-{n} in the CSV"), line
