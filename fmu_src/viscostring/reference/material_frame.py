"""Independent finite-volume reference for the hereditary law in either frame, on a graded grid.

Solves V_tt + 2 c V_xt + c' V_x + (c^2 - T^) V_xx = (s V_x)_x, V(0) = V(1) = 0, with a Prony-type
law s = k1^2 (e - sum_t g_t z_t), each internal variable obeying, in the material frame
(docs/material_frame.md),

    z_tau + c z_x = lam_t (e - z),   z(0, tau) = z_in,   z(x, 0) = z_in (0 by default),

or z_tau = lam_t (e - z) in the paper's spatial frame; strain local (e = V_x^2 / 2) or span-averaged
(e_bar = int V_x^2 / 2 dx, uniform; the string's tension is then the span average of the stress
field, s_bar = int s dx). It shares no code with the Galerkin solvers (only ``parameters`` and
``excitation`` from the core), so agreement of the two is an independent check of both.

Grid
----
In the material frame the entering material is relaxed, so z rises from z_in to ~e across an
inflow layer of width c / lam (2e-4 for the paper's c = 0.2, k3 = 1000), and with the local strain
the stress there is the glassy one: (T^ - c^2 + s) V_x is continuous, so the slope V_x changes by
~ k1^2 k2 e / (1 - c^2) (9 % at f1 = 0.01, k1 = 20) across the layer. Both are resolved by a
graded grid x = X(xi), xi = i / J uniform, with

    xi(x) = [ln(1 + x / a) + b x] / [ln(1 + 1 / a) + b],

geometric near x = 0 (spacing ~ (x + a) L / J: the same number of points, J / L per e-fold, in a
layer of any width above a) and uniform, ~ L / (b J), in the bulk; a = layer_width / 4,
b = GRADING_BULK (see their comments). The map is smooth, so refining xi refines the grid smoothly (nested: J -> 2J).

Discretisation (second order in 1 / J)
--------------------------------------
V, V_t on the interior nodes; the slope D_j = (V_{j+1} - V_j) / h_j, the strain, the stress and
the cell averages z_j on the J cells. Momentum: h_bar_i V_tt = F_i - F_{i-1} - h_bar_i (2 c dV_t
+ c' dV) with the flux F_j = (T^ - c^2 + s_j) D_j and the central difference d (skew in the
h_bar-weighted product, so the gyroscopic term does no work). Internal variables: finite volumes,
h_j z_j' = c (z_{j-1/2} - z_{j+1/2}) + lam h_j (e_j - z_j), the face values reconstructed upwind
by the quadratic through three cell averages (j - 1, j, j + 1; the inflow value z_in at x = 0 for
the first cell; fully upwind at the outflow), so the total int z dx obeys the exact balance with
the inflow flux c z_in.

Time: scipy's Radau (L-stable, order 5) with the analytic sparse Jacobian (for the span-averaged
strain the dense rank-one couplings through e_bar and s_bar are left out: a modified Newton
iteration, still converging to the tolerance). The absolute tolerance of a nodal or cell value
is atol / (J w_i), w_i its node or cell width: the error control weighs values by what they
contribute to the integrals (modes, force), not by their number. Measured why: in the material
frame the forming inflow layer excites grid-scale waves on the finest cells (damping ratio ~1e-3,
periods ~h_min); they carry nothing into the modes (node weight ~1e-5), but with a uniform atol
the controller resolves them (J = 32, tau <= 0.3: 390 000 evaluations with BDF or Radau at
atol = 1e-13, 7 000 with the weighted atol, the modes equal to 1e-15).
Output f_m = 2 int V sin(m pi x) dx by the trapezoidal rule on the grid.

Measured: see ``python -m viscostring.reference.material_frame`` and tests/test_frame_reference.py.
"""

from __future__ import annotations

import numbers
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.integrate import solve_ivp

from ..core.excitation import Constant
from ..core.parameters import check_finite, check_nonnegative, check_positive, check_range
from .solver import richardson_combine

FRAMES = ("spatial", "material")
STRAINS = ("local", "averaged")
METHODS = ("Radau", "BDF")

#: Grid intervals accepted: below 16 the graded grid has no bulk left; above 8192 the sparse LU of
#: the implicit step makes a run impractically slow.
MIN_INTERVALS, MAX_INTERVALS = 16, 8192
DEFAULT_INTERVALS = 256
#: Bulk density of the grid map (xi = [ln(1 + x/a) + b x] / L). With a = 5e-5 (the Fig. 4 layer,
#: c / k3 = 2e-4) b = 10 gives L = 20: bulk spacing ~2 / J, half the points in the geometric part,
#: cell ratio exp(L / J) (1.17 at J = 128) and the first cell ~ layer / 25 at J = 128. Measured:
#: with b = 20, a = layer / 10 the extrapolated Fig. 4 modes agree with these to 2e-10, but the
#: slope at the wall (the end fluxes of the energy budget) needs ~1.1 per cell, which this reaches
#: at half the points.
GRADING_BULK = 10.0
#: The first-cell scale a is this fraction of the thinnest inflow layer c / lam to resolve.
LAYER_FRACTION = 0.25
#: Floor of the speed used for the default layer width (a slower flow has a thinner layer whose
#: effect, ~ c / lam, is then negligible) and floor of the layer width itself.
SPEED_FLOOR, LAYER_FLOOR = 0.05, 1e-7
#: Newton iterations inverting the grid map (quadratic convergence from x = xi).
_MAP_ITERATIONS = 60
RTOL_RANGE = (1e-13, 1e-3)


@dataclass
class FrameReferenceResult:
    """Finite-volume solution projected on the sine modes.

    Attributes
    ----------
    tau : ndarray, shape (K,)
    f, df : ndarray, shape (K, n_out)
        f_m = 2 int V sin(m pi x) dx and its rate.
    nodes : ndarray, shape (J+1,)
        Grid nodes including the ends.
    V, V_t : ndarray, shape (K, J-1)
        Interior values.
    z : ndarray, shape (K, n_terms, J)
        Cell averages of the internal variables.
    frame, strain, method : str
    nfev, njev : int
    wall_time : float
        Seconds in solve_ivp.
    params : dict
        k1, g, lam, inflow_strain, layer_width, excitation.
    error_estimate : ndarray or None
        From :func:`solve_frame_reference_extrapolated`: max over tau of |f_J - f_2J| / 3.
    """

    tau: np.ndarray
    f: np.ndarray
    df: np.ndarray
    nodes: np.ndarray
    V: np.ndarray
    V_t: np.ndarray
    z: np.ndarray
    frame: str
    strain: str
    method: str
    nfev: int
    njev: int
    wall_time: float
    params: dict = field(default_factory=dict)
    error_estimate: np.ndarray | None = None


# ---------------------------------------------------------------------------------------------
# Grid
# ---------------------------------------------------------------------------------------------

def graded_nodes(n_intervals: int, layer_width: float) -> np.ndarray:
    """Nodes 0 = x_0 < ... < x_J = 1 of the graded map (uniform when ``layer_width`` is 0).

    Parameters
    ----------
    n_intervals : int
        J.
    layer_width : float
        Thinnest inflow layer to resolve; the first-cell scale is a = LAYER_FRACTION * width.

    Returns
    -------
    ndarray, shape (J+1,)
    """
    xi = np.arange(n_intervals + 1) / n_intervals
    if layer_width == 0.0:
        return xi
    a = LAYER_FRACTION * layer_width
    b = GRADING_BULK
    L = np.log1p(1.0 / a) + b
    target = xi * L
    x = xi.copy()
    for _ in range(_MAP_ITERATIONS):             # Newton on ln(1 + x/a) + b x = xi L (concave)
        g = np.log1p(x / a) + b * x - target
        x = np.clip(x - g / (1.0 / (a + x) + b), 0.0, 1.0)
    x[0], x[-1] = 0.0, 1.0
    return x


def _reconstruction(nodes: np.ndarray) -> tuple[sp.csr_matrix, np.ndarray]:
    """Face values z_f (J+1 faces) = R @ z + r * z_in of the upwind-biased quadratic
    reconstruction from cell averages (see the module docstring); face 0 is the inflow."""
    J = nodes.size - 1
    rows, cols, vals = [], [], []
    r_in = np.zeros(J + 1)
    r_in[0] = 1.0

    def cell_moments(j, xf):
        a, b = nodes[j] - xf, nodes[j + 1] - xf
        return [1.0] + [(b ** (n + 1) - a ** (n + 1)) / ((n + 1) * (b - a)) for n in (1, 2)]

    for f in range(1, J + 1):
        xf = nodes[f]
        if f == 1:                                  # point value z_in at x = 0, cells 0 and 1
            stencil = [None, 0, 1]
        elif f == J:                                # outflow: fully upwind
            stencil = [J - 3, J - 2, J - 1]
        else:
            stencil = [f - 2, f - 1, f]
        A = np.array([[1.0, -xf, xf * xf] if j is None else cell_moments(j, xf) for j in stencil])
        w = np.linalg.solve(A.T, np.array([1.0, 0.0, 0.0]))   # weights giving q(xf) = alpha
        for j, wj in zip(stencil, w):
            if j is None:
                r_in[f] = wj
            else:
                rows.append(f)
                cols.append(j)
                vals.append(wj)
    R = sp.csr_matrix((vals, (rows, cols)), shape=(J + 1, J))
    return R, r_in


class _FrameSystem:
    """Right side and sparse Jacobian of y = [V (J-1), V_t (J-1), z (n_terms * J)]."""

    def __init__(self, nodes, k1, g, lam, frame, strain, excitation, inflow_strain):
        self.x = nodes
        self.J = J = nodes.size - 1
        self.n = J - 1
        self.h = np.diff(nodes)
        self.hbar = 0.5 * (self.h[:-1] + self.h[1:])
        self.k1sq = k1 * k1
        self.g = np.asarray(g, float)
        self.lam = np.asarray(lam, float)
        self.g_inf = 1.0 - float(self.g.sum())
        self.n_terms = self.g.size
        self.material = frame == "material"
        self.local = strain == "local"
        self.excitation = excitation
        self.z_in = inflow_strain
        n = self.n
        # D = B V (cells), with V_0 = V_J = 0
        rows = np.concatenate([np.arange(n), np.arange(1, J)])
        cols = np.concatenate([np.arange(n), np.arange(n)])
        vals = np.concatenate([1.0 / self.h[:n], -1.0 / self.h[1:]])
        self.B = sp.csr_matrix((vals, (rows, cols)), shape=(J, n))
        # flux divergence at the nodes: (F_i - F_{i-1}) / hbar_i = Dv @ F
        self.Dv = sp.diags(1.0 / self.hbar) @ (-(self.B.T @ sp.diags(self.h)))
        # central derivative (u_{i+1} - u_{i-1}) / (x_{i+1} - x_{i-1}), u_0 = u_J = 0
        inv = 1.0 / (nodes[2:] - nodes[:-2])
        self.C = sp.diags([-inv[1:], inv[:-1]], [-1, 1], shape=(n, n), format="csr")
        self.R, self.r_in = _reconstruction(nodes)
        # advection: c (z_{j-1/2} - z_{j+1/2}) / h_j = c (Adv @ z + adv_in * z_in)
        diff = sp.diags([np.ones(J), -np.ones(J)], [0, 1], shape=(J, J + 1))
        self.Adv = (sp.diags(1.0 / self.h) @ diff @ self.R).tocsr()
        self.adv_in = (diff @ self.r_in) / self.h

    def split(self, y):
        n, J = self.n, self.J
        return y[:n], y[n:2 * n], y[2 * n:].reshape(self.n_terms, J)

    def strain(self, D):
        e = 0.5 * D * D
        return e if self.local else np.full(self.J, self.h @ e)

    def stress(self, e, z):
        """Cell stresses s_j (local) or the uniform span average s_bar (averaged)."""
        s = self.k1sq * (e - self.g @ z)
        return s if self.local else np.full(self.J, self.h @ s)

    def __call__(self, tau, y):
        c, dc, T = self.excitation.at(tau)
        if self.material and c < 0.0:
            raise ValueError(f"the material frame needs a transport speed c >= 0, got c={c!r} "
                             f"at tau={tau!r}")
        V, W, z = self.split(y)
        D = self.B @ V
        e = self.strain(D)
        s = self.stress(e, z)
        acc = self.Dv @ (((T - c * c) + s) * D) - 2.0 * c * (self.C @ W) - dc * (self.C @ V)
        dz = self.lam[:, None] * (e[None, :] - z)
        if self.material:
            dz += c * (self.Adv @ z.T).T + c * self.z_in * self.adv_in[None, :]
        return np.concatenate((W, acc, dz.ravel()))

    def jacobian(self, tau, y):
        """Sparse Jacobian (exact for the local strain; without the dense rank-one couplings of
        e_bar and s_bar for the averaged strain)."""
        c, dc, T = self.excitation.at(tau)
        V, W, z = self.split(y)
        n, J, B = self.n, self.J, self.B
        D = B @ V
        e = self.strain(D)
        s = self.stress(e, z)
        dflux = (T - c * c) + s + (self.k1sq * D * D if self.local else 0.0)
        J_vv = self.Dv @ sp.diags(dflux) @ B - dc * self.C
        eye = sp.identity(n, format="csr")
        zz = sp.identity(J, format="csr")
        blocks = [[None, eye] + [None] * self.n_terms, [J_vv, -2.0 * c * self.C] + [None] * self.n_terms]
        for t in range(self.n_terms):
            lam = self.lam[t]
            diag = -lam * zz + c * self.Adv if self.material else -lam * zz
            row = [lam * sp.diags(D) @ B if self.local else None, None] + [None] * self.n_terms
            row[2 + t] = diag
            blocks.append(row)
            if self.local:
                blocks[1][2 + t] = self.Dv @ sp.diags(-self.k1sq * self.g[t] * D)
        return sp.bmat(blocks, format="csc")


# ---------------------------------------------------------------------------------------------
# Projection and energies
# ---------------------------------------------------------------------------------------------

def project_on_modes(nodes: np.ndarray, values: np.ndarray, n_out: int) -> np.ndarray:
    """f_m = 2 int_0^1 V sin(m pi x) dx by the trapezoidal rule on the (graded) nodes.

    Parameters
    ----------
    nodes : ndarray, shape (J+1,)
    values : ndarray, shape (..., J-1)
        Interior values (zero at both ends).
    n_out : int

    Returns
    -------
    ndarray, shape (..., n_out)
    """
    w = np.zeros(nodes.size)
    h = np.diff(nodes)
    w[:-1] += 0.5 * h
    w[1:] += 0.5 * h
    m = np.arange(1, n_out + 1) * np.pi
    kernel = 2.0 * (w[1:-1, None] * np.sin(np.outer(nodes[1:-1], m)))
    return np.asarray(values) @ kernel


def _end_slopes(nodes, D):
    """V_x at x = 0 and x = 1, linear extrapolation of the cell slopes (second order)."""
    mid = 0.5 * (nodes[:-1] + nodes[1:])
    v0 = D[..., 0] + (D[..., 1] - D[..., 0]) * (0.0 - mid[0]) / (mid[1] - mid[0])
    v1 = D[..., -1] + (D[..., -1] - D[..., -2]) * (1.0 - mid[-1]) / (mid[-1] - mid[-2])
    return v0, v1


def frame_energy_budget(res: FrameReferenceResult) -> dict:
    """Physical energy of the span and the rates of its budget at each output time (constant c, T).

    E_p = int [(V_t + c V_x)^2 / 2 + T^ V_x^2 / 2 + Phi] dx (Phi: stored energy of the law) obeys, in
    the material frame (docs/material_frame.md),

        dE_p/dtau = -D - c [Phi]_0^1 + [c V_x^2 ((T^ - c^2)/2 + s*)]_0^1,

    s* = s (local strain) or s_bar / 2 (span-averaged), D = k1^2 sum_t g_t lam_t int (e - z_t)^2.

    Returns
    -------
    dict of ndarray, shape (K,)
        ``E`` and ``dissipation``, ``flux`` (the bracketed end terms, with sign: dE/dtau =
        -dissipation + flux).
    """
    p = res.params
    c, _, T = p["excitation"].at(float(res.tau[0]))
    k1sq, g, lam = p["k1"] ** 2, np.asarray(p["g"]), np.asarray(p["lam"])
    g_inf, z_in = 1.0 - g.sum(), p["inflow_strain"]
    nodes = res.nodes
    h = np.diff(nodes)
    hbar = 0.5 * (h[:-1] + h[1:])
    V = np.pad(res.V, ((0, 0), (1, 1)))
    D = np.diff(V, axis=1) / h
    Vx_nodes = (V[:, 2:] - V[:, :-2]) / (nodes[2:] - nodes[:-2])
    local = res.strain == "local"
    e = 0.5 * D * D if local else np.repeat((0.5 * D * D) @ h, h.size).reshape(D.shape)
    dev = e[:, None, :] - res.z                                   # (K, terms, J)
    phi = 0.5 * k1sq * (g_inf * e * e + np.einsum("t,ktj->kj", g, dev * dev))
    s = k1sq * (e - np.einsum("t,ktj->kj", g, res.z))
    if not local:
        s = np.repeat(s @ h, h.size).reshape(s.shape)
    E = (0.5 * ((res.V_t + c * Vx_nodes) ** 2) @ hbar + 0.5 * T * (D * D) @ h + phi @ h)
    dissipation = k1sq * np.einsum("t,ktj,j->k", g * lam, dev * dev, h)
    vx0, vx1 = _end_slopes(nodes, D)
    R, r_in = _reconstruction(nodes)
    z_out = np.einsum("j,ktj->kt", R[-1].toarray().ravel(), res.z) + r_in[-1] * z_in
    e0, e1 = 0.5 * vx0 ** 2, 0.5 * vx1 ** 2
    if not local:
        e0 = e1 = e[:, 0]

    def stored(ev, zv):
        return 0.5 * k1sq * (g_inf * ev * ev + ((ev[:, None] - zv) ** 2) @ g)

    def stress(ev, zv):
        return k1sq * (ev - zv @ g)

    zin = np.full((res.tau.size, g.size), z_in)
    s0 = stress(e0, zin) if local else 0.5 * s[:, 0]
    s1 = stress(e1, z_out) if local else 0.5 * s[:, 0]
    flux = (c * vx1 ** 2 * (0.5 * (T - c * c) + s1) - c * vx0 ** 2 * (0.5 * (T - c * c) + s0)
            - c * (stored(e1, z_out) - stored(e0, zin)))
    if res.frame == "spatial":
        raise ValueError("frame_energy_budget holds in the material frame (frame='material'), got "
                         "a spatial-frame result")
    return {"E": E, "dissipation": dissipation, "flux": flux}


# ---------------------------------------------------------------------------------------------
# Driver
# ---------------------------------------------------------------------------------------------

def _check_law(k1, g, lam):
    k1 = check_nonnegative("k1", k1)
    g = np.atleast_1d(np.asarray(g, float))
    lam = np.atleast_1d(np.asarray(lam, float))
    if g.ndim != 1 or g.shape != lam.shape or g.size == 0:
        raise ValueError(f"g and lam must be 1-d arrays of equal nonzero length, got shapes "
                         f"{g.shape} and {lam.shape}")
    for i in range(g.size):
        check_positive(f"g[{i}]", g[i])
        check_positive(f"lam[{i}]", lam[i])
    if g.sum() > 1.0 + 1e-12:
        raise ValueError(f"sum(g) must be <= 1 (allowed range (0, 1]), got {g.sum()!r}")
    return k1, g, lam


def _check_choice(name, value, allowed):
    if value not in allowed:
        raise ValueError(f"{name} must be one of {allowed}, got {value!r}")
    return value


def _check_intervals(value) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not (
            MIN_INTERVALS <= value <= MAX_INTERVALS):
        raise ValueError(f"n_intervals must be an integer in [{MIN_INTERVALS}, {MAX_INTERVALS}], "
                         f"got {value!r}")
    return int(value)


def default_layer_width(excitation, lam) -> float:
    """Thinnest inflow layer the default grid resolves: max(c(0), SPEED_FLOOR) / max(lam)."""
    c0 = excitation.at(0.0)[0]
    return max(abs(c0), SPEED_FLOOR) / float(np.max(lam))


def solve_frame_reference(k1, g, lam, f0, df0, tau_eval, excitation=None, frame="material",
                          strain="local", n_intervals=DEFAULT_INTERVALS, layer_width=None,
                          inflow_strain=0.0, n_out=None, rtol=1e-10, atol=1e-13,
                          method="Radau") -> FrameReferenceResult:
    """Integrate the finite-volume string from modal initial data and project on sine modes.

    Parameters
    ----------
    k1 : float
        sqrt(E1 A / T0) >= 0.
    g, lam : array_like, shape (n_terms,)
        Prony weights (sum <= 1) and rates > 0; the three-parameter law is g = [k2], lam = [k3].
    f0, df0 : array_like
        Initial modal amplitudes of V and V_t (at rest: df0 = [0]).
    tau_eval : array_like, shape (K,)
        Increasing output times >= 0; the run starts at 0.
    excitation : object with ``at(tau) -> (c, dc, T_hat)``, optional
        Default: at rest. The material frame needs c >= 0.
    frame : {"material", "spatial"}
    strain : {"local", "averaged"}
    n_intervals : int
        J.
    layer_width : float, optional
        Thinnest inflow layer to resolve (default :func:`default_layer_width`); 0 gives a uniform
        grid.
    inflow_strain : float
        z of the entering material and of the span at tau = 0 (material frame).
    n_out : int, optional
        Output modes (default max(len(f0), len(df0))).
    rtol, atol : float
        solve_ivp tolerances; atol is scaled per value by 1 / (J w_i) (module docstring).
    method : {"Radau", "BDF"}

    Returns
    -------
    FrameReferenceResult
    """
    J = _check_intervals(n_intervals)
    k1, g, lam = _check_law(k1, g, lam)
    _check_choice("frame", frame, FRAMES)
    _check_choice("strain", strain, STRAINS)
    _check_choice("method", method, METHODS)
    excitation = Constant() if excitation is None else excitation
    if not callable(getattr(excitation, "at", None)):
        raise ValueError(f"excitation must have a method at(tau) -> (c, dc, T_hat), got {excitation!r}")
    inflow_strain = check_finite("inflow_strain", inflow_strain)
    width = default_layer_width(excitation, lam) if layer_width is None else check_nonnegative(
        "layer_width", layer_width)
    if 0.0 < width < LAYER_FLOOR:
        raise ValueError(f"layer_width must be 0 (uniform grid) or >= {LAYER_FLOOR:g}, got {width!r}")
    f0 = np.atleast_1d(np.asarray(f0, float))
    df0 = np.atleast_1d(np.asarray(df0, float))
    t = np.asarray(tau_eval, float)
    if t.ndim != 1 or t.size == 0 or t[0] < 0.0 or np.any(np.diff(t) <= 0.0) or not np.all(np.isfinite(t)):
        raise ValueError("tau_eval must be a non-empty, strictly increasing 1-d array of finite "
                         "times >= 0")
    n_out = max(f0.size, df0.size) if n_out is None else n_out
    rtol = check_range("rtol", rtol, *RTOL_RANGE)
    atol = check_positive("atol", atol)

    nodes = graded_nodes(J, width)
    sys = _FrameSystem(nodes, k1, g, lam, frame, strain, excitation, inflow_strain)
    x = nodes[1:-1]
    V0 = np.sin(np.outer(x, np.arange(1, f0.size + 1) * np.pi)) @ f0
    W0 = np.sin(np.outer(x, np.arange(1, df0.size + 1) * np.pi)) @ df0
    z0 = inflow_strain if frame == "material" else 0.0       # the span starts relaxed like the inflow
    y0 = np.concatenate((V0, W0, np.full(g.size * J, z0)))
    start = time.perf_counter()
    if t[-1] > 0.0:
        weights = J * np.concatenate((sys.hbar, sys.hbar, np.tile(sys.h, g.size)))
        sol = solve_ivp(sys, (0.0, t[-1]), y0, method=method, t_eval=t, rtol=rtol,
                        atol=atol / weights, jac=sys.jacobian)
        if not sol.success:
            raise RuntimeError(f"solve_ivp ({method}) failed: {sol.message}")
        Y, nfev, njev = sol.y.T, sol.nfev, sol.njev
    else:
        Y, nfev, njev = y0[None, :], 0, 0
    wall = time.perf_counter() - start
    n = J - 1
    V, Vt, z = Y[:, :n], Y[:, n:2 * n], Y[:, 2 * n:].reshape(t.size, g.size, J)
    return FrameReferenceResult(
        tau=t, f=project_on_modes(nodes, V, n_out), df=project_on_modes(nodes, Vt, n_out),
        nodes=nodes, V=V, V_t=Vt, z=z, frame=frame, strain=strain, method=method,
        nfev=int(nfev), njev=int(njev), wall_time=wall,
        params=dict(k1=k1, g=g, lam=lam, inflow_strain=inflow_strain, layer_width=width,
                    excitation=excitation))


def solve_frame_reference_extrapolated(*args, n_intervals=DEFAULT_INTERVALS, **kwargs):
    """Richardson extrapolation (4 f_2J - f_J) / 3 of :func:`solve_frame_reference` on J and 2J
    (the grids are nested; the error expands in 1/J^2 plus an upwind 1/J^3 term).

    Returns the fine result with extrapolated ``f``, ``df`` and ``error_estimate`` set; costs summed.
    """
    J = _check_intervals(n_intervals)
    if 2 * J > MAX_INTERVALS:
        raise ValueError(f"n_intervals must be <= {MAX_INTERVALS // 2} for extrapolation, got {J!r}")
    coarse = solve_frame_reference(*args, n_intervals=J, **kwargs)
    fine = solve_frame_reference(*args, n_intervals=2 * J, **kwargs)
    return richardson_combine(coarse, fine)
