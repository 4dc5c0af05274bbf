"""The native BeltDrive's numbers: equal to the pythonfmu BeltDrive (the Python drive) over runs
with varying feedback inputs and uneven communication steps, one-way and two-way; FMU-state
rollback and cross-process continuation to the bit; instances in threads equal to solo runs."""

from __future__ import annotations


import numpy as np
import pytest
from fmpy import simulate_fmu

from fmu_support import Session
from native_support import (continues_to_the_bit_in_another_process, equal_solo_runs_in_two_threads,
                            replays_to_the_bit)

#: The issue's bound on |native - pythonfmu| relative to each output's magnitude over the run.
#: The C model performs the Python drive's floating-point operations in the same order with the
#: same libm functions, so the measured difference is far below it (0 on this platform).
REL_TOL = 1e-12
OUTPUTS = ("tight_speed", "tight_acceleration", "tight_tension", "slack_speed",
           "slack_acceleration", "slack_tension", "stretch", "crank_speed", "alternator_speed")
#: Uneven communication steps [s], including one far below the drive's internal step.
STEPS = (2e-4, 3.7e-5, 1e-4, 5e-4, 1.3e-6, 2.5e-4)
CASES = {
    "one-way defaults": {},
    "two-way near resonance": {"two_way": 1, "rpm": 4632.0, "M2": 3.0, "eps_idle": 0.05},
    "two-way damped, own step": {"two_way": 1, "rpm": 2500.0, "c_alt": 2e-3, "beta": 5e-4,
                                 "max_step": 3e-5, "order": 3.0},
}


def feedback(k: int) -> dict:
    return {"tight_dynamic_tension": 40.0 * np.sin(0.21 * k),
            "slack_dynamic_tension": -15.0 * np.cos(0.13 * k)}


def run(path, params, n_steps, k0=0, session=None) -> np.ndarray:
    """Outputs at the start and after each step with the feedback inputs changing every step."""
    s = session or Session(path, parameters=params)
    rows = [s.get(*OUTPUTS)] if session is None else []
    try:
        for k in range(k0, k0 + n_steps):
            s.set(**feedback(k))
            s.step(STEPS[k % len(STEPS)])
            rows.append(s.get(*OUTPUTS))
    finally:
        if session is None:
            s.close()
    return np.array(rows)


def worst_relative(a: np.ndarray, b: np.ndarray) -> float:
    scale = np.maximum(np.abs(b).max(axis=0), np.finfo(float).tiny)
    return float((np.abs(a - b) / scale).max())


@pytest.mark.parametrize("case", sorted(CASES))
def test_native_equals_pythonfmu_drive(drive_fmu, native_drive_fmu, case):
    params = CASES[case]
    python = run(drive_fmu, params, 400)
    native = run(native_drive_fmu, params, 400)
    worst = worst_relative(native, python)
    assert worst <= REL_TOL, f"{case}: native and pythonfmu differ by {worst:.3e} (relative)"
    moved = np.abs(np.diff(python[:, OUTPUTS.index("stretch")])).max()
    assert moved > 0.0, "the run does not move"


def test_feedback_acts_only_when_two_way(native_drive_fmu):
    one_way = run(native_drive_fmu, {}, 50)
    quiet = Session(native_drive_fmu)
    try:
        still = [quiet.get(*OUTPUTS)]
        for k in range(50):
            quiet.step(STEPS[k % len(STEPS)])
            still.append(quiet.get(*OUTPUTS))
    finally:
        quiet.close()
    assert np.array(still).tobytes() == one_way.tobytes(), "one-way ignores the inputs"
    two_way = run(native_drive_fmu, {"two_way": 1}, 50)
    assert np.abs(two_way - one_way).max() > 1e-6, "two-way feeds the inputs back"


def test_simulate_fmu_results_equal_between_the_builds(drive_fmu, native_drive_fmu):
    """fmpy's own master loop (input signal interpolated, fixed output interval)."""
    t = np.linspace(0.0, 0.05, 26)
    signal = np.zeros(t.size, dtype=[("time", float), ("tight_dynamic_tension", float),
                                     ("slack_dynamic_tension", float)])
    signal["time"] = t
    signal["tight_dynamic_tension"] = 30.0 * np.sin(2 * np.pi * 80.0 * t)
    signal["slack_dynamic_tension"] = 10.0 * np.cos(2 * np.pi * 55.0 * t)
    kwargs = dict(stop_time=0.05, output_interval=2e-4, input=signal,
                  start_values={"two_way": 1, "rpm": 3800.0})
    python = simulate_fmu(str(drive_fmu), **kwargs)
    native = simulate_fmu(str(native_drive_fmu), **kwargs)
    assert native.size == python.size == 251, "a run ended early"
    a = np.column_stack([native[n] for n in OUTPUTS])
    b = np.column_stack([python[n] for n in OUTPUTS])
    assert worst_relative(a, b) <= REL_TOL, f"differ by {worst_relative(a, b):.3e}"


def test_rollback_replays_to_the_bit(native_drive_fmu):
    replays_to_the_bit(native_drive_fmu, CASES["two-way near resonance"], run)


def test_serialized_state_continues_to_the_bit_in_another_process(native_drive_fmu, tmp_path):
    continues_to_the_bit_in_another_process(native_drive_fmu, CASES["two-way damped, own step"],
                                            run, tmp_path)


def test_two_instances_in_two_threads_equal_their_solo_runs(native_drive_fmu):
    cases = [CASES["two-way near resonance"], CASES["two-way damped, own step"]]
    solo = equal_solo_runs_in_two_threads(native_drive_fmu, cases, run)
    assert np.abs(solo[0] - solo[1]).max() > 1.0, "the two cases should differ"


def test_reset_instance_repeats_a_fresh_run_to_the_bit(native_drive_fmu):
    fresh = run(native_drive_fmu, CASES["two-way near resonance"], 60)
    s = Session(native_drive_fmu, parameters={"rpm": 1700.0})
    try:
        s.fmu.terminate()
        s.reinitialize(CASES["two-way near resonance"])
        again = np.vstack([[s.get(*OUTPUTS)], run(None, None, 60, session=s)])
    finally:
        s.close()
    assert again.tobytes() == fresh.tobytes()


def test_initial_unknowns_equal_between_the_builds(drive_fmu, native_drive_fmu):
    """Outputs read in initialization mode (from the parameters and inputs set so far)."""
    got = {}
    for name, path in (("python", drive_fmu), ("native", native_drive_fmu)):
        s = Session(path, initialize=False)
        try:
            s.fmu.setupExperiment(startTime=0.013)
            s.fmu.enterInitializationMode()
            s.set(two_way=1, rpm=4100.0, tight_dynamic_tension=25.0)
            got[name] = np.array(s.get(*OUTPUTS))
            s.fmu.exitInitializationMode()
        finally:
            s.close()
    assert np.all(np.isfinite(got["native"]))
    assert worst_relative(got["native"][None], got["python"][None]) <= REL_TOL, got
