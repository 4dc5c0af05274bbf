"""The shipped belt-drive system's span settings: the automatic internal step (no max_step above
it) and a mode count (studies.belt.BELT_SPAN_MODES) that converges both spans in N to the default
tolerance at the drive's default speed over the default run, measured on the core Span fed as the
co-simulation feeds the FMUs (studies.belt.held_input_run)."""

import numpy as np
import pytest

from viscostring.core.span import Span
from viscostring.core.truncation import peak_relative_difference
from viscostring.studies.belt import (BELT_SPAN_MODES, SPANS, BeltStudyConfig, belt_system_spec, held_input_run)

TOLERANCE = 1e-3      # the default convergence_tolerance


def test_the_shipped_system_steps_the_spans_at_their_automatic_step():
    """max_step = 0 in the SSP's span parameters: the FMU's automatic step, never a larger one."""
    config = BeltStudyConfig()
    spec = belt_system_spec(config, BELT_SPAN_MODES)
    for span in SPANS:
        assert spec.component(span).parameters["max_step"] == 0.0
        phys = config.span_parameters(span)
        sp = Span(phys, BELT_SPAN_MODES, material=config.span.material, strain=config.span.strain,
                  f0=[config.seed], max_step=0.0)
        print(f"{span}: automatic step {sp.automatic_step:.3g} s, in use {sp.max_step:.3g} s")
        assert sp.max_step == sp.automatic_step and not sp.max_step_exceeds_automatic


@pytest.mark.slow
def test_the_shipped_mode_count_converges_both_spans_to_the_default_tolerance():
    """At 3000 rpm over 2 s (the shipped system's defaults): the slack span (the harder one)
    against twice the modes is within the tolerance of its peak amplitude, and the estimate of
    both spans stays below it (no warning). Measured when chosen: N = 72: slack 9.3e-4 against
    144 modes (N = 64: 1.3e-3), estimate max 5.4e-4 (slack), 3.9e-4 (tight)."""
    config = BeltStudyConfig()
    rpm = config.drive.rpm
    tau, f, est = held_input_run(config, rpm, "slack", BELT_SPAN_MODES, config.t_end)
    _, f_ref, _ = held_input_run(config, rpm, "slack", 2 * BELT_SPAN_MODES, config.t_end)
    measured = peak_relative_difference(tau, f, f_ref)[1:]
    worst = {"slack": max(e.peak_error for e in est[1:])}
    worst["tight"] = max(e.peak_error for e in held_input_run(config, rpm, "tight", BELT_SPAN_MODES, config.t_end)[2][1:])
    print(f"N = {BELT_SPAN_MODES} at {rpm:g} rpm over {config.t_end:g} s: slack span measured against "
          f"{2 * BELT_SPAN_MODES} modes max {measured.max():.3g}; estimate max slack {worst['slack']:.3g}, "
          f"tight {worst['tight']:.3g}")
    assert measured.max() <= TOLERANCE, measured.max()
    assert all(np.isfinite(v) and v <= TOLERANCE for v in worst.values()), worst
