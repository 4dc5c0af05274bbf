"""Transverse vibration of the axially moving viscoelastic string (Fung, Huang & Chen 1997).

The stable public API: import these names from ``viscostring`` itself; the modules inside the
subpackages may be reorganised, these names stay. The subpackages ``viscostring.stability``
(Floquet analysis) and ``viscostring.cosim`` (co-simulation master, SSP files) re-export their
own public names and are stable at that level too. Only the physics layer (core) is imported
here: every FMU loads this package, and needs none of the rest. Case files and the command line
(``viscostring.app``) are the user layer, not part of this API.

    >>> import numpy as np
    >>> from viscostring import (StringModel, simulate, make_material,
    ...                          NondimensionalParameters, Constant)
    >>> nd = NondimensionalParameters(k1=20.0, k2=0.5, k3=1000.0)
    >>> model = StringModel(8, make_material("three-parameter", nd), excitation=Constant(0.2))
    >>> res = simulate(model, f0=[0.01], tau_eval=np.linspace(0, 1, 11), warn=False)
"""

__version__ = "0.1.0"

from .core.excitation import Constant, Excitation, Function, Harmonic, Held, Programme
from .core.integrate import (CONVERGENCE_TOLERANCE, ConvergenceWarning, NonFiniteStateError,
                             SimulationResult, Stepper, StepperState, default_max_step,
                             default_method, simulate)
from .core.kernel import KernelUnavailableError
from .core.truncation import TruncationEstimate, TruncationMonitor, truncation_estimate
from .core.materials import (MATERIALS, REGISTRY, Elastic, HereditaryKernel, Material, MaterialKind,
                             Prony, PronyDifferential, ThreeParameter, ThreeParameterDifferential,
                             make_material, material_kind, three_parameter_relaxation)
from .core.model import (FRAME_REGISTRY, FRAMES, STRAIN_REGISTRY, STRAINS, FrameKind, StrainKind, StringModel,
                         frame_kind, linear_frequencies, strain_kind)
from .core.parameters import FIG4, NondimensionalParameters, PhysicalParameters, fig4_physical
from .core.span import Span

__all__ = [
    "__version__",
    # parameters (SI <-> nondimensional: PhysicalParameters.to_nondimensional, .tau, .t, ...)
    "NondimensionalParameters", "PhysicalParameters", "FIG4", "fig4_physical",
    # excitation
    "Excitation", "Constant", "Harmonic", "Function", "Held", "Programme",
    # constitutive laws and their registry
    "MATERIALS", "REGISTRY", "MaterialKind", "material_kind", "make_material", "Material", "Elastic",
    "Prony", "ThreeParameter", "PronyDifferential", "ThreeParameterDifferential", "HereditaryKernel",
    "three_parameter_relaxation",
    # model and time integration
    "STRAINS", "STRAIN_REGISTRY", "StrainKind", "strain_kind", "FRAMES", "FRAME_REGISTRY", "FrameKind",
    "frame_kind", "StringModel", "linear_frequencies",
    "Stepper", "StepperState", "simulate", "SimulationResult", "default_max_step", "default_method",
    "CONVERGENCE_TOLERANCE", "ConvergenceWarning", "TruncationEstimate",
    "TruncationMonitor", "truncation_estimate", "NonFiniteStateError", "KernelUnavailableError",
    # one span in SI units
    "Span",
]
