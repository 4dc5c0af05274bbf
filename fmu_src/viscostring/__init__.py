"""Transverse vibration of the axially moving viscoelastic string (Fung, Huang & Chen 1997).

The stable public API: import these names from ``viscostring`` itself; the subpackages
(``core``, ``reference``, ``stability``, ``fmi``, ``cosim``, ``studies``, ``app``) may be
reorganised, these names stay.

    >>> import numpy as np
    >>> from viscostring import (StringModel, simulate, make_material,
    ...                          NondimensionalParameters, Constant)
    >>> nd = NondimensionalParameters(k1=20.0, k2=0.5, k3=1000.0)
    >>> model = StringModel(8, make_material("three-parameter", nd), excitation=Constant(0.2))
    >>> res = simulate(model, f0=[0.01], tau_eval=np.linspace(0, 1, 11), warn=False)
"""

__version__ = "0.1.0"

from .core.excitation import Constant, Excitation, Function, Harmonic, Held
from .core.integrate import (ConvergenceWarning, NonFiniteStateError, SimulationResult, Stepper,
                             StepperState, default_max_step, default_method, simulate)
from .core.kernel import KernelUnavailableError
from .core.materials import (MATERIALS, Elastic, HereditaryKernel, Material, Prony,
                             PronyDifferential, ThreeParameter, ThreeParameterDifferential,
                             make_material)
from .core.model import STRAINS, StringModel, linear_frequencies
from .core.parameters import NondimensionalParameters, PhysicalParameters

__all__ = [
    "__version__",
    # parameters
    "NondimensionalParameters", "PhysicalParameters",
    # excitation
    "Excitation", "Constant", "Harmonic", "Function", "Held",
    # constitutive laws
    "MATERIALS", "make_material", "Material", "Elastic", "Prony", "ThreeParameter",
    "PronyDifferential", "ThreeParameterDifferential", "HereditaryKernel",
    # model and time integration
    "STRAINS", "StringModel", "linear_frequencies", "Stepper", "StepperState", "simulate",
    "SimulationResult", "default_max_step", "default_method", "ConvergenceWarning", "NonFiniteStateError",
    "KernelUnavailableError",
]
