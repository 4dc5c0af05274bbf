"""The stepping backends the physics tests run on: numpy always, the compiled kernel when built."""

import pytest

from viscostring.core import kernel

#: Skip marker for runs on the compiled kernel when it is not built (no C compiler at install).
needs_kernel = pytest.mark.skipif(not kernel.available(),
                                  reason=f"compiled kernel not available: {kernel.unavailable_reason()}")

#: Parameters of the ``backend`` fixture.
BACKENDS = ["numpy", pytest.param("c", marks=needs_kernel)]


def lane(values, fast):
    """Parameters of a matrix test's axis: the values in ``fast`` run in the fast lane
    (``-m "not slow"``), the others only in the full suite (marked slow). A test case runs in the
    fast lane when every axis value it takes does. A tuple value fills several parameter names
    (``parametrize("law, method", ...)``)."""
    def slow(value):
        return pytest.param(*(value if isinstance(value, tuple) else (value,)), marks=pytest.mark.slow)
    return [value if value in fast else slow(value) for value in values]
