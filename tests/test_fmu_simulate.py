"""The FMU driven through fmpy against the core solver driven by the same inputs (docs/model.md 8),
and against the independent finite-difference reference on the paper's Fig. 4 case."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import simulate_fmu

from fmu_support import CoreDriver, Session, array_parameters, check_fig4_against_reference
from viscostring.core.parameters import fig4_physical

FIG4 = fig4_physical()
C2 = FIG4.wave_speed
H = 1e-4   # communication step [s]


def signal_table(t_end: float) -> np.ndarray:
    """Time-varying speed (with its exact derivative) and tension on a grid coarser than the
    communication step, so fmpy interpolates between samples."""
    t = np.linspace(0.0, t_end, 41)
    w_v, w_T = 2 * np.pi * 60.0, 2 * np.pi * 85.0
    sig = np.zeros(t.size, dtype=[("time", float), ("speed", float), ("acceleration", float),
                                  ("tension", float)])
    sig["time"] = t
    sig["speed"] = 0.2 * C2 + 8.0 * np.sin(w_v * t)
    sig["acceleration"] = 8.0 * w_v * np.cos(w_v * t)
    sig["tension"] = 100.0 + 12.0 * np.sin(w_T * t)
    return sig


def fmpy_interpolation(time: float, t: np.ndarray, v: np.ndarray) -> float:
    """The linear interpolation fmpy's Input applies (continuous input, no events)."""
    i = int(np.searchsorted(t, time))
    if i == 0:
        return float(v[0])
    if i == t.size:
        return float(v[-1])
    w0 = (t[i] - time) / (t[i] - t[i - 1])
    return float(w0 * v[i - 1] + (1 - w0) * v[i])


def result_matrix(res, n_modes: int) -> np.ndarray:
    names = [f"f[{i}]" for i in range(1, n_modes + 1)] + ["w_mid", "dynamic_tension",
                                                          "truncation_error"]
    return np.column_stack([res[n] for n in names])


def assert_matches_core(fmu_out: np.ndarray, core_out: np.ndarray, n_modes: int, what: str):
    """f, dynamic_tension and truncation_error identical to the bit (same code, same operations);
    w_mid to rounding (its sum may be ordered differently)."""
    n = n_modes
    np.testing.assert_array_equal(fmu_out[:, :n], core_out[:, :n], err_msg=f"{what}: f differs")
    np.testing.assert_array_equal(fmu_out[:, n + 1], core_out[:, n + 1],
                                  err_msg=f"{what}: dynamic_tension differs")
    np.testing.assert_allclose(fmu_out[:, n], core_out[:, n], rtol=1e-13, atol=1e-18,
                               err_msg=f"{what}: w_mid differs")
    np.testing.assert_array_equal(fmu_out[:, n + 2], core_out[:, n + 2],
                                  err_msg=f"{what}: truncation_error differs")


def test_simulate_fmu_with_input_signal_matches_core(string_fmu, fmu_backend):
    n, steps = 4, 200
    t_end = steps * H
    sig = signal_table(t_end)
    res = simulate_fmu(str(string_fmu), stop_time=t_end, output_interval=H, input=sig)
    assert res["time"].size == steps + 1, "simulate_fmu ended early (a step was discarded)"

    core = CoreDriver(n, backend=fmu_backend)
    rows = [core.outputs()]
    for k in range(steps):
        t = k * H   # fmpy's communication points: start + k * interval
        u = [fmpy_interpolation(t, sig["time"], sig[name]) for name in ("speed", "acceleration", "tension")]
        core.step((k + 1) * H - t, *u, t=t)
        rows.append(core.outputs())
    assert_matches_core(result_matrix(res, n), np.array(rows), n, "simulate_fmu")

    still = simulate_fmu(str(string_fmu), stop_time=t_end, output_interval=H)
    moved = np.abs(res["f[2]"] - still["f[2]"]).max()
    assert moved > 1e-5, f"the inputs changed f2 by only {moved:.2e}: are they applied?"


@pytest.mark.parametrize("material, strain", [(1, 0), (0, 0), (2, 1), (1, 1)])
def test_hand_written_loop_matches_core(string_fmu, fmu_backend, material, strain):
    """FMU2Slave loop with uneven communication steps and inputs changing every step."""
    params = {"material": material, "strain": strain, **array_parameters("f0", [0.01, 0.0, 0.002]),
              "df0[2]": 0.05}
    s = Session(string_fmu, parameters=params)
    core = CoreDriver(4, backend=fmu_backend, material=material, strain=strain, f0=[0.01, 0.0, 0.002],
                      df0=[0.0, 0.05])
    rng = np.random.default_rng(7)
    steps = rng.choice([3.7e-5, 1e-4, 2.5e-4, 1.3e-6], size=60)
    fmu_rows, core_rows = [s.outputs()], [core.outputs()]
    try:
        for h in steps:
            u = dict(speed=rng.uniform(-30, 30), acceleration=rng.uniform(-2e3, 2e3),
                     tension=rng.uniform(60, 140))
            s.set(**u)
            s.step(float(h))
            core.step(float(h), u["speed"], u["acceleration"], u["tension"])
            fmu_rows.append(s.outputs())
            core_rows.append(core.outputs())
    finally:
        s.close()
    assert_matches_core(np.array(fmu_rows), np.array(core_rows), 4, f"material={material} strain={strain}")
    bad = [(st, m) for st, _, m in s.messages if st > 1]
    assert not bad, f"unexpected Discard/Error messages: {bad}"


@pytest.mark.slow
@pytest.mark.parametrize("n_modes", [8, 16])
def test_larger_builds_match_core(build_string_fmu, n_modes):
    steps = 40
    res = simulate_fmu(str(build_string_fmu(n_modes)), stop_time=steps * H, output_interval=H,
                       start_values={"speed": 0.3 * C2, "tension": 90.0})
    core = CoreDriver(n_modes)
    rows = [core.outputs()]
    for k in range(steps):
        core.step((k + 1) * H - k * H, 0.3 * C2, 0.0, 90.0, t=k * H)
        rows.append(core.outputs())
    assert_matches_core(result_matrix(res, n_modes), np.array(rows), n_modes, f"N={n_modes}")


@pytest.mark.slow
def test_fig4_case_against_finite_difference_reference(build_string_fmu):
    """k1 = 20, k2 = 0.5, k3 = 1000, c = 0.2, f1(0) = 0.01 (the defaults plus the speed), 16
    modes, tau in [0, 1.5]: within the reference's own (Richardson) error estimate."""
    check_fig4_against_reference(build_string_fmu(16))


def test_outputs_read_one_at_a_time_equal_outputs_read_together(string_fmu):
    """Outputs are computed lazily, per requested variable; the order of reads must not matter."""
    together, apart = Session(string_fmu), Session(string_fmu)
    try:
        for k in range(5):
            for s in (together, apart):
                s.set(speed=10.0 * k)
                s.step(H)
            all_at_once = together.outputs()
            names = ["dynamic_tension", "f[3]", "truncation_error", "w_mid", "f[1]", "f[2]", "f[4]"]
            one_by_one = dict(zip(names, [apart.get(n)[0] for n in names]))
            order = [f"f[{i}]" for i in range(1, 5)] + ["w_mid", "dynamic_tension", "truncation_error"]
            assert np.array([one_by_one[n] for n in order]).tobytes() == all_at_once.tobytes()
    finally:
        apart.close()
        together.close()
