"""The belt-drive SSP under a third-party host, libcosim (libcosimpy): it loads the project's SSP
file and FMUs as they are and gives the project master's results."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("libcosimpy", reason="libcosimpy is part of the test extra on Linux x86_64")

from viscostring.cosim import simulate  # noqa: E402
from viscostring.cosim.libcosim import run_ssp  # noqa: E402

NAMES = ["tight.f[1]", "tight.f[2]", "slack.f[1]", "drive.tight_tension", "drive.slack_speed"]
#: Both hosts step the same FMUs with the same held inputs; only the order of floating-point
#: operations outside the FMUs may differ.
AGREEMENT = 1e-12


def test_libcosim_runs_the_belt_ssp_like_the_project_master(belt_ssp):
    params = {"drive.rpm": 4630.0}
    lc = run_ssp(belt_ssp, 0.02, 2e-4, record=NAMES, parameters=params)
    ours = simulate(str(belt_ssp), stop_time=0.02, step=2e-4, parameters=params, record=NAMES)
    assert lc.steps == 100 and np.allclose(lc.time, ours.time[1:], rtol=0, atol=1e-15)
    for name in NAMES:
        a, b = np.asarray(ours[name])[1:], lc[name]
        err = float(np.max(np.abs(a - b)) / np.max(np.abs(a)))
        assert err < AGREEMENT, f"{name}: libcosim differs from the project master by {err:.3g} (relative)"


def test_run_ssp_names_a_bad_variable(belt_ssp):
    with pytest.raises(ValueError, match="tight.nope"):
        run_ssp(belt_ssp, 0.001, 2e-4, record=["tight.nope"])
    with pytest.raises(ValueError, match="stop_time"):
        run_ssp(belt_ssp, 0.00105, 2e-4)
