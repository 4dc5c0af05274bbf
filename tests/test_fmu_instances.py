"""Several instances in one process (a drive has several spans) are independent."""

from __future__ import annotations

import numpy as np
import pytest

from fmu_support import CoreDriver, Session

H = 1e-4
SPAN_A = {}   # the defaults (Fig. 4 material)
SPAN_B = {"material": 0, "strain": 1, "L": 0.5, "T0": 150.0, "f0[1]": 0.004, "f0[2]": 0.002}


def inputs(span: str, k: int) -> dict:
    if span == "a":
        return {"speed": 20.0 + 5.0 * np.sin(0.2 * k), "acceleration": 1e3 * np.cos(0.2 * k), "tension": 100.0}
    return {"speed": 35.0, "acceleration": 0.0, "tension": 150.0 + 20.0 * np.sin(0.1 * k)}


def solo(path, params, span, n_steps) -> np.ndarray:
    s = Session(path, instance_name=f"solo_{span}", parameters=params)
    try:
        rows = []
        for k in range(n_steps):
            s.set(**inputs(span, k))
            s.step(H)
            rows.append(s.outputs())
        return np.array(rows)
    finally:
        s.close()


def test_two_instances_stepped_alternately_equal_their_solo_runs(string_fmu):
    n = 40
    a = Session(string_fmu, instance_name="span_a", parameters=SPAN_A)
    b = Session(string_fmu, instance_name="span_b", parameters=SPAN_B, unzip_dir=a.unzip_dir)
    rows = {"a": [], "b": []}
    try:
        for k in range(n):
            for name, s in (("a", a), ("b", b)):
                s.set(**inputs(name, k))
                s.step(H)
                rows[name].append(s.outputs())
    finally:
        b.close()
        a.close()
    alone_a = solo(string_fmu, SPAN_A, "a", n)
    alone_b = solo(string_fmu, SPAN_B, "b", n)
    assert np.array(rows["a"]).tobytes() == alone_a.tobytes(), "span a is disturbed by span b"
    assert np.array(rows["b"]).tobytes() == alone_b.tobytes(), "span b is disturbed by span a"
    assert np.abs(alone_a[:, 0] - alone_b[:, 0]).max() > 1e-3, "the two spans should differ"


@pytest.mark.slow
def test_builds_with_different_mode_counts_coexist(build_string_fmu):
    """An N = 4 and an N = 8 instance in one process each keep their own mode count."""
    s4 = Session(build_string_fmu(4), instance_name="n4")
    s8 = Session(build_string_fmu(8), instance_name="n8")
    c4, c8 = CoreDriver(4), CoreDriver(8)
    try:
        for _ in range(10):
            for s, c in ((s4, c4), (s8, c8)):
                s.set(speed=25.0)
                s.step(H)
                c.step(H, 25.0, 0.0, 100.0)
        assert s4.n_modes == 4 and s8.n_modes == 8
        np.testing.assert_array_equal(s4.outputs()[:4], c4.outputs()[:4])
        np.testing.assert_array_equal(s8.outputs()[:8], c8.outputs()[:8])
    finally:
        s8.close()
        s4.close()
