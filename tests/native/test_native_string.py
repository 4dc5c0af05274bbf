"""The native ViscoelasticString's numbers: equal to the pythonfmu FMU (on the compiled kernel)
for every material and strain over runs with varying inputs and uneven communication steps; the
paper's Fig. 4 case against the finite-difference reference; FMU-state rollback and
cross-process continuation to the bit; instances in threads equal to solo runs; the warnings,
once per crossing."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from fmpy import simulate_fmu

from backends import needs_kernel
from fmu_support import Session, check_fig4_against_reference, default_parameters, run_uneven
from native_support import (OTHER_STRING_MODES, continues_to_the_bit_in_another_process,
                            equal_solo_runs_in_two_threads, replays_to_the_bit)
from viscostring.core import kernel
from viscostring.core.parameters import fig4_physical
from viscostring.core.span import Span
from viscostring.fmi.build import fmu_kernel

#: The issue's bound on |native - pythonfmu| relative to each output's largest magnitude over the
#: run. Both builds run the same kernel code from the same parameters (the native model repeats
#: the Python side's conversions operation by operation), so the measured difference is far
#: below it (0 on this platform; the quadrature matrices come from libm's cos in one build and
#: numpy's in the other, which may differ in the last bit elsewhere).
REL_TOL = 1e-12
H = 1e-4
CRITICAL = fig4_physical().wave_speed      # sqrt(T/(rho A)) at the default tension 100 N
MATERIALS_STRAINS = list(itertools.product((0, 1, 2), (0, 1)))
#: A span whose every input matters: moving, accelerating, with varying tension, and a state
#: with energy in three modes (the Fig. 4 material otherwise).
SEEDED = {"f0[1]": 0.01, "f0[3]": 0.002, "df0[2]": 0.05}
WARNING = 1


def inputs(k: int) -> dict:
    """Speed, acceleration and tension at step k: all changing every step, subcritical."""
    return {"speed": 10.0 + 25.0 * np.sin(0.3 * k), "acceleration": 1500.0 * np.cos(0.17 * k),
            "tension": 100.0 + 30.0 * np.sin(0.11 * k)}


def run(path, params, n_steps, k0=0, session=None) -> np.ndarray:
    """Outputs at the start (own session) and after each step, inputs changing every step."""
    return run_uneven(inputs, path, params, n_steps, k0, session)


def worst_relative(a: np.ndarray, b: np.ndarray) -> float:
    """Largest |a - b| relative to each column's largest |b| (NaN columns must agree as NaN)."""
    assert np.array_equal(np.isnan(a), np.isnan(b)), "NaN in one build only"
    a, b = np.nan_to_num(a), np.nan_to_num(b)
    scale = np.maximum(np.abs(b).max(axis=0), np.finfo(float).tiny)
    return float((np.abs(a - b) / scale).max())


@needs_kernel
def test_the_pythonfmu_fmu_compared_against_runs_on_the_kernel(kernel_string_fmu):
    """The reference of these tests is the pythonfmu FMU on the compiled kernel: it carries the
    kernel library, and the package it carries picks the kernel for every law here."""
    libraries = (fmu_kernel(kernel_string_fmu) or {}).get("libraries", {})
    assert kernel.platform_folder() in libraries, f"the FMU carries no kernel for this platform: {libraries}"
    for material, strain in MATERIALS_STRAINS:
        p = default_parameters()
        p.update(material=material, strain=strain, f0=[0.01], df0=[0.0])
        assert Span.from_parameters(p, 4).stepper.backend == "c", (material, strain)


@pytest.mark.parametrize("material, strain", MATERIALS_STRAINS)
def test_native_equals_pythonfmu(kernel_string_fmu, native_string_fmu, material, strain):
    params = {"material": material, "strain": strain, **SEEDED}
    python = run(kernel_string_fmu, params, 300)
    native = run(native_string_fmu, params, 300)
    worst = worst_relative(native, python)
    assert worst <= REL_TOL, f"material={material} strain={strain}: differ by {worst:.3e}"
    assert np.abs(np.diff(python[:, :4], axis=0)).max() > 1e-5, "the run does not move"


@pytest.mark.slow
def test_native_equals_pythonfmu_with_more_modes(build_string_fmu, build_native_string):
    n = OTHER_STRING_MODES
    params = {"material": 2, **SEEDED}
    python = run(build_string_fmu(n), params, 120)
    native = run(build_native_string(n), params, 120)
    assert python.shape[1] == n + 3
    assert worst_relative(native, python) <= REL_TOL, f"N = {n}: {worst_relative(native, python):.3e}"


def test_simulate_fmu_results_equal_between_the_builds(kernel_string_fmu, native_string_fmu):
    """fmpy's own master loop (input signal interpolated, fixed output interval)."""
    t = np.linspace(0.0, 0.02, 21)
    signal = np.zeros(t.size, dtype=[("time", float), ("speed", float), ("acceleration", float),
                                     ("tension", float)])
    signal["time"] = t
    signal["speed"] = 0.3 * CRITICAL + 8.0 * np.sin(2 * np.pi * 60.0 * t)
    signal["acceleration"] = 8.0 * 2 * np.pi * 60.0 * np.cos(2 * np.pi * 60.0 * t)
    signal["tension"] = 100.0 + 12.0 * np.sin(2 * np.pi * 85.0 * t)
    names = ["f[1]", "f[2]", "f[3]", "f[4]", "w_mid", "dynamic_tension", "truncation_error"]
    kwargs = dict(stop_time=0.02, output_interval=H, input=signal, output=names)
    python = simulate_fmu(str(kernel_string_fmu), **kwargs)
    native = simulate_fmu(str(native_string_fmu), **kwargs)
    assert native.size == python.size == 201, "a run ended early"
    a, b = (np.column_stack([r[n] for n in names]) for r in (native, python))
    assert worst_relative(a, b) <= REL_TOL, f"differ by {worst_relative(a, b):.3e}"


@pytest.mark.slow
def test_fig4_case_against_finite_difference_reference(build_native_string):
    """The pythonfmu FMU's check, unchanged (same case, N = 16, same tolerance)."""
    check_fig4_against_reference(build_native_string(OTHER_STRING_MODES))


def test_initial_unknowns_equal_between_the_builds(kernel_string_fmu, native_string_fmu):
    """Outputs read in initialization mode, from the parameters set so far."""
    got = {}
    for name, path in (("python", kernel_string_fmu), ("native", native_string_fmu)):
        s = Session(path, initialize=False)
        try:
            s.fmu.setupExperiment(startTime=0.013)
            s.fmu.enterInitializationMode()
            s.set(material=0, L=0.7, **SEEDED, speed=30.0)
            got[name] = s.outputs()
            s.fmu.exitInitializationMode()
        finally:
            s.close()
    assert np.all(np.isfinite(got["native"][:-1])) and got["native"][0] == 0.01
    assert worst_relative(got["native"][None], got["python"][None]) <= REL_TOL, got


PARAMS = {"material": 1, "strain": 0, "T0": 120.0, **SEEDED}


def test_rollback_replays_to_the_bit(native_string_fmu):
    replays_to_the_bit(native_string_fmu, PARAMS, run)


@pytest.mark.parametrize("material", [1, 2])
def test_serialized_state_continues_to_the_bit_in_another_process(native_string_fmu, tmp_path,
                                                                  material):
    """The integral law carries its hereditary memory, the differential one its internal
    variables and the initial-layer step; both continue exactly."""
    continues_to_the_bit_in_another_process(native_string_fmu, {**PARAMS, "material": material},
                                            run, tmp_path)


def test_two_instances_in_two_threads_equal_their_solo_runs(native_string_fmu):
    cases = [PARAMS, {"material": 0, "strain": 1, "L": 0.5, "f0[1]": 0.004, "f0[2]": 0.002}]
    solo = equal_solo_runs_in_two_threads(native_string_fmu, cases, run)
    assert np.abs(solo[0] - solo[1]).max() > 1e-3, "the two cases should differ"


def test_reset_instance_repeats_a_fresh_run_to_the_bit(native_string_fmu):
    fresh = run(native_string_fmu, PARAMS, 60)
    s = Session(native_string_fmu, parameters={"material": 0, "L": 3.0})
    try:
        run(None, None, 10, session=s)
        s.fmu.terminate()
        s.reinitialize(PARAMS)
        again = np.vstack([[s.outputs()], run(None, None, 60, session=s)])
    finally:
        s.close()
    assert again.tobytes() == fresh.tobytes()


def test_a_state_taken_in_initialization_mode_after_a_parameter_change_restores(
        native_string_fmu):
    """The model built for the initial unknowns of the integral law has a hereditary memory; the
    differential law set afterwards has none: the state taken then is rebuilt from its own
    parameters on restore, and runs as a fresh instance with those parameters does."""
    fresh = run(native_string_fmu, {"material": 2}, 20)
    s = Session(native_string_fmu, initialize=False)
    try:
        s.fmu.setupExperiment(startTime=0.0)
        s.fmu.enterInitializationMode()
        assert s.outputs()[0] == 0.01                     # builds the integral-law model
        s.set(material=2)
        state = s.fmu.getFMUstate()
        s.set(material=0, L=2.0)
        s.fmu.setFMUstate(state)
        s.fmu.exitInitializationMode()
        again = np.vstack([[s.outputs()], run(None, None, 20, session=s)])
    finally:
        s.close()
    assert again.tobytes() == fresh.tobytes()


# -- warnings: the pythonfmu FMU's words, logged once per crossing, status fmi2Warning ---------

def step_status(s: Session, h: float = H) -> int:
    """fmi2DoStep's status (fmpy raises above Warning)."""
    status = s.fmu.fmi2DoStep(s.fmu.component, s.time, h, 1)
    s.time += h
    return status


def warnings_about(s: Session, words: str) -> list[str]:
    return [m for m in s.texts(WARNING) if words in m]


#: The supercritical test's tolerance of the truncation estimate: at 1.05 times the critical speed
#: the estimate reaches 2.8e-3 within 3 steps, and its own warning (tests/native/test_truncation_fmus.py)
#: would come with the step statuses checked here.
LOOSE = {"convergence_tolerance": 1.0}


def test_supercritical_speed_warns_once_per_crossing_in_the_pythonfmu_words(kernel_string_fmu,
                                                                           native_string_fmu):
    python = Session(kernel_string_fmu, parameters=LOOSE)
    try:
        python.set(speed=1.05 * CRITICAL)
        python.step(H)
        python_message = warnings_about(python, "supercritical")[0]
    finally:
        python.close()
    s = Session(native_string_fmu, parameters=LOOSE)
    try:
        s.set(speed=1.05 * CRITICAL)
        statuses = [step_status(s) for _ in range(3)]
        assert statuses == [WARNING, 0, 0], "fmi2Warning with the message, then OK: simulated"
        assert warnings_about(s, "supercritical") == [f"fmi2DoStep at t = 0.0 s: {python_message}"]
        assert np.all(np.isfinite(s.outputs()))
        s.set(speed=0.0)
        assert step_status(s) == 0
        s.set(speed=2.0, tension=1e-3)                  # 2 m/s against sqrt(1e-3 / rho A) = 0.31
        assert step_status(s) == WARNING
        assert len(warnings_about(s, "supercritical")) == 2, "re-entering warns again"
        s.set(speed=0.0, acceleration=1e5)               # |v| reaches 10 m/s within the step
        step_status(s, 1e-4)
        assert len(warnings_about(s, "supercritical")) == 2, "still supercritical: no repeat"
    finally:
        s.close()


def test_max_step_above_the_automatic_step_warns_in_the_pythonfmu_words(kernel_string_fmu,
                                                                        native_string_fmu):
    python = Session(kernel_string_fmu, parameters={"max_step": 1e-4})
    python_message = warnings_about(python, "automatic step")[-1]
    python.close()
    s = Session(native_string_fmu, initialize=False)
    try:
        s.fmu.setupExperiment(startTime=0.0)
        s.fmu.enterInitializationMode()
        s.set(max_step=1e-4)
        assert s.fmu.fmi2ExitInitializationMode(s.fmu.component) == WARNING
        assert warnings_about(s, "automatic step") == \
            [f"fmi2ExitInitializationMode: {python_message}"]
        assert "max_step = 0.0001 s is larger than the automatic step 5.431e-05 s" in python_message
        s.step(H)
        assert not s.texts(2) and not s.texts(3)
    finally:
        s.close()
