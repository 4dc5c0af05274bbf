"""truncation_error and convergence_tolerance in both string FMUs (pythonfmu, native): the output
equals the core Span's estimate to the bit on the same backend, the warnings come once per crossing
in simulate's words (core.truncation.CrossingWarnings) with a mode count that holds when the run is
repeated with it, or say that no mode count converges where the local strain steepens; a converged
run is quiet; the FMU state carries the monitor and the warnings' memory (rollback and another
process to the bit)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from backends import needs_kernel
from fmu_support import CoreDriver, Session
from native_support import OTHER_STRING_MODES, continues_to_the_bit_in_another_process, replays_to_the_bit
from viscostring.core.parameters import MAX_MODES, fig4_physical
from viscostring.core.truncation import TruncationRecord, estimate_to_array, peak_relative_difference

H = 1e-4
C2 = fig4_physical().wave_speed
SPEED = 0.2 * C2                  # the Fig. 4 case's c = 0.2
TOL = 1e-3                        # the default convergence_tolerance
#: The Fig. 4 case (local strain, f1(0) = 0.01) with 12 modes over 350 steps (tau = 3.42, inside
#: the window docs/truncation.md calibrates before the steepening): the estimate crosses 1e-3 twice.
N, STEPS = 12, 350
WARNING = 1
#: The prefix the native layer puts before a model's message (the FMI function and the time).
NATIVE_PREFIX = re.compile(r"^fmi2(DoStep at t = \S+ s|Terminate): ")


@pytest.fixture(scope="module")
def fmus(build_string_fmu, build_native_string):
    """{build: path} of the 12-mode string FMUs: pythonfmu on the kernel ("c"), pythonfmu without
    it ("numpy"), native."""
    return {"c": build_string_fmu(N, "c"), "numpy": build_string_fmu(N, "numpy"), "native": build_native_string(N)}


def fig4_run(path, steps=STEPS, parameters=None):
    """truncation_error after each step and the convergence warnings (native prefix removed) of the
    Fig. 4 run."""
    s = Session(path, parameters=parameters)
    out = []
    try:
        s.set(speed=SPEED)
        for _ in range(steps):
            s.step(H)
            out.append(s.get("truncation_error")[0])
    finally:
        s.close()
    return np.array(out), convergence_warnings(s)


def convergence_warnings(s: Session) -> list[str]:
    """The session's warnings about the modal series (the native prefix removed)."""
    return [NATIVE_PREFIX.sub("", m) for m in s.texts(WARNING) if "modal series" in m]


def core_run(n, steps=STEPS, backend="auto", f1=0.01):
    """The core Span fed as the FMU is: (tau, f, the estimate's rows) after each step."""
    core = CoreDriver(n, backend=backend, f0=[f1])
    tau, f, rows = [], [], []
    for _ in range(steps):
        core.step(H, SPEED, 0.0, 100.0)
        tau.append(core.span.stepper.tau)
        f.append(core.span.f)
        rows.append(estimate_to_array(core.span.truncation))
    return np.array(tau), np.array(f), np.array(rows)


@pytest.mark.parametrize("build, backend", [pytest.param("c", "c", marks=needs_kernel), ("numpy", "numpy"),
                                            pytest.param("native", "c", marks=needs_kernel)])
def test_truncation_error_equals_the_core_estimate_to_the_bit(fmus, build, backend):
    got, _ = fig4_run(fmus[build])
    _, _, rows = core_run(N, backend=backend)
    expected = TruncationRecord(np.zeros(STEPS), rows, TOL).peak_error
    assert got.tobytes() == expected.tobytes(), f"{build}: differs by {np.abs(got - expected).max():.3g}"
    assert got.max() > TOL, "the case should cross the tolerance"


@pytest.mark.slow
@needs_kernel
def test_a_non_converged_run_warns_once_per_crossing_with_a_count_that_holds(fmus, build_native_string):
    """Both builds log the same words, one warning per excursion of the core's record; each count
    they state, followed, gives a run without a warning whose error against 4x its modes (the core
    Span, same inputs) is within the tolerance."""
    runs = {build: fig4_run(fmus[build]) for build in ("c", "native")}
    texts = runs["c"][1]
    assert runs["native"][1] == texts, runs["native"][1]
    tau, _, rows = core_run(N)
    excursions = TruncationRecord(tau, rows, TOL).excursions()
    print("\n".join(texts))
    assert len(texts) == len(excursions) == 2, (texts, excursions)
    assert all(t.startswith("modal series not converged to the tolerance 0.001 from t = ") for t in texts)
    counts = [int(re.search(r"; n_modes = (\d+) is predicted to meet it$", t).group(1)) for t in texts]
    for count in sorted(set(counts)):
        error, again = fig4_run(build_native_string(count))
        _, f, _ = core_run(count)
        tau_ref, f_ref, _ = core_run(min(MAX_MODES, 4 * count))
        measured = float(np.max(peak_relative_difference(tau_ref, f, f_ref)))
        print(f"N = {N} predicts {count}: rerun estimate max {error.max():.3g}, {len(again)} warnings; "
              f"measured against {4 * count} modes {measured:.3g}")
        assert not again, again
        assert error.max() <= TOL and measured <= TOL, (count, error.max(), measured)


@pytest.mark.slow
@needs_kernel
def test_steepening_warns_that_no_mode_count_converges(build_string_fmu, build_native_string):
    """Fig. 8 (k1 = 20, f1(0) = 0.05, local strain) with 16 modes: one warning, logged by the step
    where the estimate turns "not converging" (not at the end), offering the span-averaged strain
    and the horizon before the crossing; the same words in both builds."""
    texts = {}
    for build, path in (("pythonfmu", build_string_fmu(OTHER_STRING_MODES)),
                        ("native", build_native_string(OTHER_STRING_MODES))):
        s = Session(path, parameters={"f0[1]": 0.05})
        try:
            s.set(speed=SPEED)
            for _ in range(100):
                s.step(H)
            texts[build] = convergence_warnings(s)
        finally:
            s.close()
        assert not any(m.startswith("fmi2Terminate") for m in s.texts(WARNING)), s.messages
    print(texts["native"])
    assert texts["native"] == texts["pythonfmu"] and len(texts["native"]) == 1, texts
    text = texts["native"][0]
    assert "so no mode count converges" in text and "is predicted" not in text, text
    assert "the span-averaged strain (strain = 1)" in text and "a run that ends before t = " in text, text


@pytest.mark.parametrize("build", ["numpy", pytest.param("native", marks=needs_kernel)])
def test_a_converged_run_logs_no_warning(fmus, build):
    """The same run as above at convergence_tolerance = 1e-2 (its estimate peaks at 1.3e-3)."""
    error, texts = fig4_run(fmus[build], parameters={"convergence_tolerance": 1e-2})
    assert texts == [] and 1e-3 < error.max() < 1e-2, (build, texts, error.max())


def test_the_warnings_memory_is_part_of_the_fmu_state(fmus):
    """A state taken inside the second excursion (before its warning) restored into a fresh
    instance: ending the run there logs that excursion's warning with its start time; the warning
    of the first excursion is not repeated."""
    _, texts = fig4_run(fmus["native"])
    for build in ("c", "native"):
        s = Session(fmus[build])
        try:
            s.set(speed=SPEED)
            for _ in range(300):
                s.step(H)
            state = s.fmu.serializeFMUstate(s.fmu.getFMUstate())
        finally:
            s.close()
        again = Session(fmus[build])
        again.fmu.setFMUstate(again.fmu.deSerializeFMUstate(state))
        again.close()
        logged = convergence_warnings(again)
        head = texts[1][:texts[1].index(", largest")]
        assert len(logged) == 1 and logged[0].startswith(head), (build, logged, head)


@pytest.mark.parametrize("build", ["c", pytest.param("native", marks=needs_kernel)])
def test_no_stiffness_at_a_support_is_said_and_its_state_restores(fmus, build):
    """Tension 3 N at c = 0.2, f1(0) = 1e-4 (T/T0 + s_bar = 0.03 < c^2: no restoring stiffness
    at the supports): the warning says why no mode count converges and offers what helps; the FMU
    state then (no decay exponent measured) saves, restores and steps on."""
    s = Session(fmus[build], parameters={"strain": 1, "f0[1]": 1e-4})
    try:
        s.set(speed=SPEED, tension=3.0)
        for _ in range(5):
            s.step(H)
        assert s.get("truncation_error")[0] == np.inf
        texts = convergence_warnings(s)
        assert len(texts) == 1 and "no restoring stiffness at a support from t = 0.0001 s" in texts[0], texts
        assert "a speed below the critical speed or a higher tension" in texts[0] and "span-averaged" not in texts[0]
        state = s.fmu.deSerializeFMUstate(s.fmu.serializeFMUstate(s.fmu.getFMUstate()))
        s.step(H)
        s.fmu.setFMUstate(state)
        s.time -= H
        s.step(H)
    finally:
        s.close()
    assert not [m for st, _, m in s.messages if st > WARNING], s.messages


# -- FMU state: the existing helpers, on both builds ---------------------------------------------

def run(path, params, n_steps, k0=0, session=None) -> np.ndarray:
    """Outputs at the start (own session) and after each step of the Fig. 4 case with a tension
    that changes every step."""
    s = session or Session(path, parameters=params)
    rows = [s.outputs()] if session is None else []
    try:
        for k in range(k0, k0 + n_steps):
            s.set(speed=SPEED, tension=100.0 + 5.0 * np.sin(0.3 * k))
            s.step(H)
            rows.append(s.outputs())
    finally:
        if session is None:
            s.close()
    return np.array(rows)


PARAMS = {"f0[1]": 0.01, "f0[3]": 0.002}


@pytest.mark.parametrize("build", ["c", "numpy", "native"])
def test_rollback_replays_the_estimate_to_the_bit(fmus, build):
    replays_to_the_bit(fmus[build], PARAMS, run)


@pytest.mark.parametrize("build", ["c", "native"])
def test_serialized_state_continues_the_estimate_to_the_bit_in_another_process(fmus, build, tmp_path):
    continues_to_the_bit_in_another_process(fmus[build], PARAMS, run, tmp_path)


# -- the shipped belt-drive system: converged and quiet ------------------------------------------

#: Stop time of the shipped system's check [s]: 40 times the 5 ms within which the old indicator
#: warned under libcosim; each run takes about 2 s on the 72-mode spans.
BELT_STOP = 0.2


@pytest.fixture(scope="module")
def shipped_ssps(build_string_fmu, build_native_string, drive_fmu, native_drive_fmu, tmp_path_factory):
    """{build: the belt SSP as build_fmu.py writes it (BELT_SPAN_MODES-mode spans, max_step 0)}."""
    from viscostring.studies.belt import BELT_SPAN_MODES, write_belt_ssp
    folder = tmp_path_factory.mktemp("shipped")
    return {"pythonfmu": write_belt_ssp(folder / "python.ssp", build_string_fmu(BELT_SPAN_MODES), drive_fmu),
            "native": write_belt_ssp(folder / "native.ssp", build_native_string(BELT_SPAN_MODES), native_drive_fmu)}


@pytest.mark.slow
@needs_kernel
@pytest.mark.parametrize("host", ["master", "libcosim"])
@pytest.mark.parametrize("build", ["pythonfmu", "native"])
def test_the_shipped_belt_system_logs_no_warning_and_prints_nothing(shipped_ssps, build, host, capfd, caplog):
    """The issue's acceptance test: the shipped SSP at its defaults (3000 rpm) under the project's
    fmpy master and under libcosim, on either build of the FMUs: no FMU warning, nothing on
    stdout or stderr (libcosim writes the FMUs' messages there), and both spans' truncation_error
    within the default tolerance."""
    from viscostring.cosim import read_ssp, simulate
    from viscostring.studies.belt import BELT_SPAN_MODES, SPANS
    ssp = shipped_ssps[build]
    spec = read_ssp(ssp)
    for span in SPANS:
        assert spec.component(span).parameters["max_step"] == 0.0
        assert sum(1 for k in spec.component(span).parameters if k.startswith("f0[")) == BELT_SPAN_MODES
    names = [f"{span}.truncation_error" for span in SPANS]
    capfd.readouterr()
    caplog.set_level("INFO", logger="viscostring")
    if host == "master":
        res = simulate(str(ssp), stop_time=BELT_STOP, record=names)
        warned = [m for messages in res.messages.values() for m in messages if not m.startswith("[OK]")]
        assert not warned, warned
        errors = {n: float(np.max(res[n])) for n in names}
    else:
        pytest.importorskip("libcosimpy", reason="libcosimpy is part of the test extra on Linux x86_64")
        from viscostring.cosim.libcosim import run_ssp
        res = run_ssp(ssp, BELT_STOP, 2e-4, record=names)
        errors = {n: float(np.max(res[n])) for n in names}
    out, err = capfd.readouterr()
    print(f"{build} under {host}, {BELT_STOP} s: largest truncation_error {errors}")
    assert out == "" and err == "", (out, err)
    assert not [r for r in caplog.records if r.levelname != "INFO" or "[WARNING]" in r.getMessage()], caplog.text
    assert all(0.0 < e <= TOL for e in errors.values()), errors
