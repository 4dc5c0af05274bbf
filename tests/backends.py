"""The stepping backends the physics tests run on: numpy always, the compiled kernel when built."""

import pytest

from viscostring.core import kernel

#: Skip marker for runs on the compiled kernel when it is not built (no C compiler at install).
needs_kernel = pytest.mark.skipif(not kernel.available(),
                                  reason=f"compiled kernel not available: {kernel.unavailable_reason()}")

#: Parameters of the ``backend`` fixture.
BACKENDS = ["numpy", pytest.param("c", marks=needs_kernel)]
