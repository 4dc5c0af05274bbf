"""The string FMU in the material frame (frame = 1), on the build with the compiled kernel and on
the --kernel no build: equal to the core's Span and simulate with frame="material" (bit for bit
where the same code steps), a step whose speed would turn negative refused before the state
changes, and the inflow strain the core refuses in the spatial frame refused at initialization.
The native build against this one, FMU states and bad values: tests/native/test_native_frame.py."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException

from fmu_support import (DISCARD, ERROR, FATAL, FRAME_SEEDED, SLOW_RELAXATION, Session,
                         default_parameters, run_core_frame, run_frame)
from viscostring.core.excitation import Constant
from viscostring.core.integrate import simulate
from viscostring.core.materials import make_material
from viscostring.core.model import StringModel
from viscostring.core.parameters import PhysicalParameters

H = 1e-4
LAWS_STRAINS = [(1, 0), (1, 1), (2, 0), (2, 1)]
#: Relative bound of the FMU's simulate_fmu run against the core's simulate: the two take the
#: same internal steps (each communication interval cut alike) on the same inputs; only the
#: held-input form c + c' (tau - tau_k) with c' = 0 against the constant excitation may differ,
#: by rounding.
SIMULATE_RTOL = 1e-12


@pytest.mark.parametrize("material, strain", LAWS_STRAINS)
def test_frame_one_equals_the_core_bit_for_bit(string_fmu, fmu_backend, material, strain):
    """300 uneven steps with speed, acceleration and tension changing every step: the FMU is the
    core Span on the same backend, to the bit (f, w_mid, dynamic_tension, the indicator)."""
    params = {**FRAME_SEEDED, **SLOW_RELAXATION, "material": material, "strain": strain}
    fmu = run_frame(string_fmu, params, 300)
    core = run_core_frame(params, 4, 300, fmu_backend)
    assert np.array_equal(fmu, core, equal_nan=True), \
        f"FMU - core up to {np.nanmax(np.abs(fmu - core)):.3g}"
    spatial = run_frame(string_fmu, {**params, "frame": 0, "inflow_strain": 0.0}, 300)
    change = np.abs(fmu[:, :4] - spatial[:, :4]).max()
    assert change > 1e-6, f"the frame should change the run (by {change:.3g})"


def test_simulate_fmu_equals_the_core_simulate(string_fmu):
    """fmpy's own master loop at constant speed c = 0.3 against core.simulate with a Constant
    excitation (the Fig. 4 span from f1 = 0.01, k3 = 1, differential law, span-averaged strain): f_1..f_4 over 200 communication steps."""
    params = {"frame": 1, "inflow_strain": 4e-4, **SLOW_RELAXATION, "material": 2, "strain": 1}
    physical = PhysicalParameters(**{k: params.get(k, default_parameters()[k])
                                     for k in ("L", "rho", "A", "E1", "E2", "eta2", "T0")})
    c = 0.3
    res = simulate_fmu(str(string_fmu), stop_time=200 * H, output_interval=H,
                       start_values={**params,
                                     "speed": c * physical.wave_speed})
    assert res["time"].size == 201, "the run ended early"
    model = StringModel(4, make_material(2, physical.to_nondimensional()), "averaged", Constant(c=c),
                        frame="material", inflow_strain=params["inflow_strain"])
    # warn=False: 4 modes do not converge this amplitude (the FMU warns alike); equal work is compared
    core = simulate(model, [0.01], None, physical.tau(res["time"]), warn=False)
    fmu = np.column_stack([res[f"f[{i}]"] for i in range(1, 5)])
    scale = np.abs(core.f).max(axis=0)
    worst = float((np.abs(fmu - core.f) / scale).max())
    assert worst <= SIMULATE_RTOL, f"simulate_fmu against simulate: {worst:.3e} relative"


def test_a_step_whose_speed_turns_negative_is_refused_before_the_state_changes(string_fmu):
    """The material frame carries the material from x = 0 to x = L: a step that starts below 0,
    or decelerates below 0 within the step, is discarded naming the speed; the next valid step
    gives what a run without the refused step gives."""
    s = Session(string_fmu, parameters=FRAME_SEEDED)
    try:
        s.set(speed=20.0)
        s.step(H)
        before = s.outputs()
        for speed, acceleration, words in ((-1.0, 0.0, "speed = -1.0 m/s (-1 m/s at the end"),
                                           (20.0, -3e5, "speed = 20.0 m/s (-10 m/s at the end")):
            s.set(speed=speed, acceleration=acceleration)
            with pytest.raises(FMICallException) as exc:
                s.step(H)
            assert exc.value.status == DISCARD
            message = s.texts(DISCARD)[-1]
            assert message.startswith(f"doStep at t = {s.time!r} s rejected: {words}") and \
                "(allowed range: [0, inf) over the step)" in message, message
            assert np.array_equal(s.outputs(), before), "a refused step changed the state"
        s.set(speed=20.0, acceleration=0.0)
        s.step(H)
        after = s.outputs()
    finally:
        s.close()
    clean = Session(string_fmu, parameters=FRAME_SEEDED)
    try:
        clean.set(speed=20.0)
        clean.step(H)
        clean.step(H)
        assert np.array_equal(clean.outputs(), after), "the refused steps left a trace"
        assert not clean.texts(FATAL)
    finally:
        clean.close()


def test_an_inflow_strain_in_the_spatial_frame_fails_every_step(string_fmu):
    """The core refuses an inflow strain in the spatial frame (it is the material frame's): the
    FMU logs its words as an Error on leaving initialization; outputs NaN, every step fails."""
    s = Session(string_fmu, parameters={"frame": 0, "inflow_strain": 0.01})
    try:
        expected = ("invalid parameters: inflow_strain=0.01 is the strain of the material entering "
                    "in the material frame; with frame='spatial' it must be 0")
        assert s.texts(ERROR) == [expected], s.texts(ERROR)
        assert np.all(np.isnan(s.outputs()))
        for _ in range(2):
            with pytest.raises(FMICallException) as exc:
                s.step(H)
            assert exc.value.status == DISCARD
            assert s.texts(ERROR)[-1] == f"doStep at t = 0.0 s rejected: {expected}"
        assert not s.texts(FATAL)
    finally:
        s.close()
