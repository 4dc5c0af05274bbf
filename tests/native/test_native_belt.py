"""The belt-drive system on native FMUs (the SSP ``build_fmu.py --backend native`` writes to
models/native/): under the project's fmpy master, under libcosim and through the study's own
run, equal to the same system on the pythonfmu FMUs."""

from __future__ import annotations

import numpy as np
import pytest

from viscostring.cosim import read_ssp, simulate
from viscostring.studies.belt import (DRIVE_SOURCE, STRING_SOURCE, BeltStudyConfig, point_metrics,
                                      record_names, run_belt, write_belt_ssp)

#: The issue's bound on |native - pythonfmu| relative to each signal's largest magnitude. The
#: FMUs agree to the bit step by step (test_native_physics, test_native_string) and the hosts
#: do the same arithmetic for both, so the measured difference is far below it (0 here).
AGREEMENT = 1e-10
RPM = 4630.0                    # in the tight span's band: the spans move
PARAMS = {"drive.rpm": RPM}
NAMES = record_names(4) + ["drive.stretch", "drive.alternator_speed", "drive.tight_acceleration"]

#: Whole module in the full suite only (builds and runs of several seconds each).
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def native_belt_ssp(tmp_path_factory, native_string_fmu, native_drive_fmu):
    """The belt system on the native FMUs, written as build_fmu.py writes it."""
    return write_belt_ssp(tmp_path_factory.mktemp("native_ssp") / "belt_drive.ssp",
                          native_string_fmu, native_drive_fmu)


def worst(a, b) -> float:
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), np.finfo(float).tiny))


def test_the_native_ssp_is_the_same_system(belt_ssp, native_belt_ssp):
    native, python = read_ssp(native_belt_ssp), read_ssp(belt_ssp)
    assert [c.name for c in native.components] == [c.name for c in python.components]
    for a, b in zip(native.components, python.components):
        assert a.source == b.source and a.source in (STRING_SOURCE, DRIVE_SOURCE)
        assert a.parameters == b.parameters, f"{a.name}: parameters differ"
    assert native.connections == python.connections
    assert (native.step, native.stop_time, native.scheme) == (python.step, python.stop_time,
                                                              python.scheme)


def test_native_ssp_under_the_project_master_equals_the_pythonfmu_ssp(belt_ssp, native_belt_ssp):
    runs = [simulate(str(ssp), stop_time=0.02, step=2e-4, parameters=PARAMS, record=NAMES)
            for ssp in (native_belt_ssp, belt_ssp)]
    assert runs[0].time.size == runs[1].time.size == 101
    for name in NAMES:
        err = worst(runs[0][name], runs[1][name])
        assert err <= AGREEMENT, f"{name}: native differs from pythonfmu by {err:.3g} (relative)"
    assert np.ptp(runs[0]["tight.f[1]"]) > 0, "the span moves"


def test_native_ssp_under_libcosim_equals_the_pythonfmu_ssp(belt_ssp, native_belt_ssp):
    pytest.importorskip("libcosimpy", reason="libcosimpy is part of the test extra on Linux x86_64")
    from viscostring.cosim.libcosim import run_ssp
    native = run_ssp(native_belt_ssp, 0.02, 2e-4, record=NAMES, parameters=PARAMS)
    python = run_ssp(belt_ssp, 0.02, 2e-4, record=NAMES, parameters=PARAMS)
    ours = simulate(str(native_belt_ssp), stop_time=0.02, step=2e-4, parameters=PARAMS,
                    record=NAMES)
    assert native.steps == python.steps == 100
    for name in NAMES:
        assert worst(native[name], python[name]) <= AGREEMENT, f"{name}: libcosim native vs pythonfmu"
        assert worst(native[name], np.asarray(ours[name])[1:]) <= AGREEMENT, \
            f"{name}: libcosim vs the project master on the native FMUs"


@pytest.mark.slow
def test_a_sweep_point_gives_the_same_metrics_on_native_fmus(belt_ssp, native_belt_ssp):
    """The study's run (spans at their automatic step, 0.1 s) and its table columns (the regime
    columns are words and equal)."""
    config = BeltStudyConfig(t_end=0.1, block=0.02)
    native, python = (point_metrics(run_belt(ssp, config, RPM)) for ssp in (native_belt_ssp, belt_ssp))
    assert native.keys() == python.keys()
    for key in native:
        if isinstance(python[key], str):
            assert native[key] == python[key], (key, native[key], python[key])
            continue
        scale = max(abs(python[key]), 1e-300)
        assert abs(native[key] - python[key]) <= AGREEMENT * scale, (key, native[key], python[key])
