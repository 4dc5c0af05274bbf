"""The variable table of the Nothing FMU: one input, one output y = u, a doStep that does nothing.

Built natively with the same FMI layer as the real models, it is the floor of the native
benchmarks: what the layer and the host cost per call, with no physics.
"""

from __future__ import annotations

from ... import __version__
from ..drive_table import DRIVE_FMU
from ..table import ModelInfo, Variable

NOTHING_FMU = ModelInfo(
    model_name="Nothing",
    description=("An FMU that does nothing: its output y is its input u and fmi2DoStep returns "
                 "at once. The floor against which the native FMUs' cost per step is measured."),
    variables=(
        Variable("u", "Real", "input", "continuous", "Input (any finite value).", unit="1",
                 start=0.0),
        Variable("y", "Real", "output", "continuous", "Output, equal to u.", unit="1",
                 initial="calculated", initial_dependencies=("u",), output_dependencies=("u",)),
    ),
    default_experiment={"startTime": 0.0, "stopTime": 1.0, "stepSize": 1e-3},
    # the capabilities of the model it is the floor for (the native build drops
    # needsExecutionTool and declares the host's memory callbacks)
    capabilities=DRIVE_FMU.capabilities,
    documentation=(("Model", "<pre>y = u</pre><p>fmi2DoStep does nothing.</p>"),),
    version=__version__,
)
