"""The independent finite-difference reference solver (method of lines), to validate the Galerkin core."""

from .solver import (ReferenceResult, default_method, grid_energy, linear_eigenfrequencies,
                     measure_grid_error, solve_reference, solve_reference_extrapolated)

__all__ = ["ReferenceResult", "default_method", "grid_energy", "linear_eigenfrequencies",
           "measure_grid_error", "solve_reference", "solve_reference_extrapolated"]
