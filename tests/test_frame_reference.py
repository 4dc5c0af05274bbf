"""The graded-grid finite-volume reference (either frame) against the uniform reference and its
own refinement; its physical-energy budget with the end fluxes; its independence and input checks."""

from __future__ import annotations

import ast
import pathlib

import numpy as np
import pytest
from scipy.integrate import simpson

from viscostring.core.excitation import Constant
from viscostring.reference import material_frame as frame_ref
from viscostring.reference.material_frame import (frame_energy_budget, graded_nodes,
                                                  solve_frame_reference,
                                                  solve_frame_reference_extrapolated)
from viscostring.reference.solver import solve_reference_extrapolated

FIG4 = dict(k1=20.0, g=[0.5], lam=[1000.0])
#: Accepted band of the ratio of successive differences for a second-order scheme on doubled
#: grids (measured 3.99-4.01 for the Fig. 4 modes).
SECOND_ORDER_RATIO = (3.6, 4.4)


def test_graded_grid_is_nested_and_resolves_the_layer():
    """Refining J -> 2J keeps every node (the map is fixed); at J = 128 the Fig. 4 layer
    (width c / k3 = 2e-4) gets 10 cells per width, the first cell is below 1/20 of it, and the
    cell ratio stays below 1.2 (measured 11 cells, 8.4e-6, 1.17)."""
    coarse, fine = graded_nodes(64, 2e-4), graded_nodes(128, 2e-4)
    assert np.abs(fine[::2] - coarse).max() < 1e-15, "grids J and 2J are not nested"
    cells = int(np.sum(fine < 2e-4))
    assert cells >= 10, f"only {cells} cells inside one layer width at J = 128"
    assert fine[1] < 2e-4 / 20, f"first cell {fine[1]:.2e} does not resolve the layer"
    h = np.diff(fine)
    assert (h[1:] / h[:-1]).max() < 1.2, "grid ratio above 1.2 at J = 128"


def test_zero_speed_gives_identical_frames():
    tau = np.linspace(0.0, 0.3, 4)
    runs = [solve_frame_reference(**FIG4, f0=[0.01, 0.002], df0=[0.0], tau_eval=tau,
                                  excitation=Constant(0.0), frame=frame, n_intervals=32, n_out=3)
            for frame in ("spatial", "material")]
    gap = np.abs(runs[0].f - runs[1].f).max()
    assert gap == 0.0, f"frames differ by {gap:.2e} at c = 0 (the advection term is multiplied by c)"


@pytest.mark.slow
def test_graded_spatial_frame_matches_the_uniform_reference():
    """Spatial frame, Fig. 4 case, tau <= 1: the graded finite-volume grid extrapolated from
    J = 64, 128 equals the uniform reference extrapolated from 256, 512 (error ~1e-10). Measured
    7.7e-9, and 4.8e-10 from J = 128, 256 (the extrapolation gains x16 per doubling here)."""
    tau = np.linspace(0.0, 1.0, 11)
    uniform = solve_reference_extrapolated(20.0, 0.5, 1000.0, [0.01], [0.0], tau, excitation=Constant(0.2),
                                           n_intervals=256, n_out=4)
    graded = solve_frame_reference_extrapolated(**FIG4, f0=[0.01], df0=[0.0], tau_eval=tau,
                                                excitation=Constant(0.2), frame="spatial",
                                                n_intervals=64, n_out=4, atol=1e-11)
    gap = np.abs(graded.f - uniform.f).max()
    # 2e-8 = 2e-6 of the amplitude, 2.6 times the measured gap
    assert gap < 2e-8, f"graded and uniform references differ by {gap:.2e}"


@pytest.mark.slow
@pytest.mark.parametrize("strain", ["local", "averaged"])
def test_material_frame_converges_at_second_order(strain):
    """Fig. 4 material, c = 0.2, tau <= 0.5: differences on J = 32, 64, 128 shrink x4."""
    tau = np.linspace(0.0, 0.5, 6)
    f = [solve_frame_reference(**FIG4, f0=[0.01], df0=[0.0], tau_eval=tau, excitation=Constant(0.2),
                               strain=strain, n_intervals=J, n_out=3, atol=1e-11).f for J in (32, 64, 128)]
    ratio = np.abs(f[0] - f[1]).max() / np.abs(f[1] - f[2]).max()
    assert SECOND_ORDER_RATIO[0] < ratio < SECOND_ORDER_RATIO[1], f"{strain}: ratio {ratio:.2f}"


def _budget_residual(strain, J):
    tau = np.linspace(0.0, 0.6, 241)
    res = solve_frame_reference(20.0, [0.5], [10.0], [0.01, 0.003], [0.0], tau, excitation=Constant(0.3),
                                strain=strain, n_intervals=J, n_out=2, atol=1e-11)
    b = frame_energy_budget(res)
    flux = simpson(b["flux"], x=tau)
    return b["E"][-1] - b["E"][0] - simpson(-b["dissipation"] + b["flux"], x=tau), flux


@pytest.mark.slow
@pytest.mark.parametrize("strain", ["local", "averaged"])
def test_physical_energy_budget_closes_with_end_fluxes_only(strain):
    """E_p = int [(V_t + c V_x)^2/2 + T^ V_x^2/2 + Phi] dx obeys dE_p/dtau = -D - c [Phi]_0^1 +
    [c V_x^2 ((T^ - c^2)/2 + s*)]_0^1 in the material frame. On the grid the residual is a
    discretisation error: measured 1.3e-6, 4.9e-7, 2.0e-7 (local) for J = 32, 64, 128, against an
    end flux of 5.9e-5; with s* = s_bar instead of s_bar/2 (averaged) it stalls at 4.5e-6."""
    r = [_budget_residual(strain, J) for J in (32, 64, 128)]
    res = [abs(x[0]) for x in r]
    assert res[0] / res[1] > 2.0 and res[1] / res[2] > 2.0, f"{strain}: residuals {res} not converging"
    assert res[2] < 0.01 * abs(r[2][1]), f"{strain}: residual {res[2]:.2e} vs end flux {r[2][1]:.2e}"


def test_spatial_frame_result_has_no_end_flux_budget():
    res = solve_frame_reference(**FIG4, f0=[0.01], df0=[0.0], tau_eval=[0.0, 0.01], frame="spatial",
                                n_intervals=16)
    with pytest.raises(ValueError, match="frame='material'"):
        frame_energy_budget(res)


GOOD = dict(k1=20.0, g=[0.5], lam=[1000.0], f0=[0.01], df0=[0.0], tau_eval=[0.0, 0.01])


@pytest.mark.parametrize("name, value", [
    ("k1", -1.0), ("g", [0.0]), ("g", [1.5]), ("lam", [0.0]), ("frame", "lagrangian"),
    ("strain", "global"), ("n_intervals", 8), ("n_intervals", 64.0), ("layer_width", -1.0),
    ("layer_width", 1e-9), ("inflow_strain", float("inf")), ("rtol", 1e-20), ("atol", 0.0),
    ("method", "RK45"), ("excitation", 3.0), ("tau_eval", [0.1, 0.0]),
])
def test_bad_input_raises_naming_the_parameter(name, value):
    with pytest.raises(ValueError, match=name if name not in ("g",) else r"g\[|sum\(g\)"):
        solve_frame_reference(**dict(GOOD, **{name: value}))


def test_negative_speed_is_refused_in_the_material_frame():
    with pytest.raises(ValueError, match="c >= 0"):
        solve_frame_reference(**dict(GOOD, excitation=Constant(-0.1), n_intervals=16))


def test_reference_is_independent_of_the_galerkin_code():
    """The reference may import only parameters and excitation from the core, and the spatial
    reference (whose own test holds it to the same rule)."""
    source = pathlib.Path(frame_ref.__file__).read_text()
    imported = {node.module for node in ast.walk(ast.parse(source))
                if isinstance(node, ast.ImportFrom) and node.level > 0}
    assert imported <= {"core.parameters", "core.excitation", "solver"}, f"reference imports {imported}"
