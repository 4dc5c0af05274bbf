"""Co-simulation: a fixed-step master on fmpy's FMU2Slave and SSP 1.0 system files (read and write).

A system is a list of FMU components with start values and output -> input connections
(:class:`SystemSpec`, module ``system``). It is stored as a standard SSP archive (module ``ssp``:
``SystemStructure.ssd`` plus the FMUs and one parameter-value file per component under
``resources/``), so any SSP-capable FMI tool can run the same system. The master (module
``master``) initializes consistently, steps Gauss-Seidel or Jacobi with every input held over the
step, records outputs and reports the first failing FMU call as :class:`CosimError`.
"""

from .master import CosimError, CosimResult, Master, simulate
from .ssp import read_ssp, write_ssp
from .system import SCHEMES, ComponentSpec, ConnectionSpec, SystemSpec

__all__ = ["SCHEMES", "ComponentSpec", "ConnectionSpec", "SystemSpec", "Master", "CosimError",
           "CosimResult", "simulate", "read_ssp", "write_ssp"]
