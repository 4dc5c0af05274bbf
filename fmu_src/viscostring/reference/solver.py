"""Independent finite-difference reference solver (method of lines in x) for the travelling string.

Solves the nondimensional PDE of docs/model.md section 2 in the spatial frame, fixed ends,

    V_tt + 2 c V_xt + c' V_x + (c^2 - T^) V_xx = d/dx ( s V_x ),   V(0) = V(1) = 0,

with the Lagrangian strain e = V_x^2 / 2 and the stress s from one of

* ``material="elastic"``: s = k1^2 e;
* ``material="three-parameter"``: the differential form of the standard linear solid,
  s = k1^2 e - k1^2 k2 z, z_tau = k3 (e - z), z(0) = 0 (docs/model.md section 4);

and the strain either local (``strain="local"``) or span-averaged (``strain="averaged"``,
Kirchhoff-Carrier: e_bar = 1/2 int V_x^2 dx, one scalar z, uniform stress).

It shares no code with the Galerkin solver (only ``parameters`` and ``excitation``), so agreement
of the two is an independent check of both.

Discretisation (conservative, second order in h = 1/J)
------------------------------------------------------
Uniform grid x_i = i h, i = 0..J. V and V_t live on the interior nodes i = 1..J-1; the slope
D_{i+1/2} = (V_{i+1} - V_i) / h, the strain, the stress and z live on the J midpoints. The
elastic and nonlinear force is the flux difference

    [((T^ - c^2) + s) D]_{i+1/2} - [((T^ - c^2) + s) D]_{i-1/2}   divided by h,

and the first derivatives in 2 c V_xt and c' V_x are central, (u_{i+1} - u_{i-1}) / (2 h), a
skew-symmetric operator. Summation by parts then gives exact discrete analogues of the invariants
of docs/model.md section 7: for constant c and T^ the elastic energy (:func:`grid_energy`)

    H_h = h sum_i V_t,i^2 / 2 + h sum_{i+1/2} [ (T^ - c^2) D^2 / 2 + k1^2 D^4 / 8 ]

is conserved by the semi-discrete system, and the three-parameter W_h
(e^2 -> (1 - k2) e^2 + k2 (e - z)^2 in the last term) obeys
dW_h/dtau = -k1^2 k2 k3 h sum (e - z)^2 exactly; the time integrator alone causes any drift.

Output
------
f_m = 2 int_0^1 V sin(m pi x) dx by the trapezoidal rule on the grid, i.e. the type-I discrete
sine transform. It is exact for sine polynomials of degree < J (discrete orthogonality), and for
a general smooth V vanishing at the ends its error is O(h^4) (Euler-Maclaurin: the first endpoint
term involves g''' = 3 m pi V_xx at the ends), below the O(h^2) error of the scheme.

Time integration and measured cost (2-core machine, other jobs running)
-----------------------------------------------------------------------
The semi-discrete system has grid wave frequencies up to ~2 J sqrt(1 + 3/2 k1^2 V_x^2) and the
relaxation rate k3. At rtol = 1e-10 the explicit step is nevertheless set by accuracy, not by
stability, up to k3 ~ 3000 and J = 1024 (the evaluation count does not change with J), so the
default is DOP853, switching to BDF with the analytic sparse Jacobian for k3 > K3_IMPLICIT
(see :func:`default_method` for the measurements behind the choice).

Fig. 4 case (k1 = 20, k2 = 0.5, k3 = 1000, c = 0.2, f1(0) = 0.01, tau in [0, 3], 301 outputs,
rtol = 1e-10, atol = 1e-13, DOP853), local strain; error = Richardson estimate
(4/3) max_tau |f_J - f_2J| per mode; the ratio of successive differences is 4.00 (f1) to 4.01 (f4):

    J      wall    RHS evals   grid error f1      f2        f3        f4
    128    1.1 s   29897       1.6e-6    1.0e-6    5.1e-7    6.8e-7
    256    1.1 s   29837       3.9e-7    2.6e-7    1.3e-7    1.7e-7
    512    1.3 s   29921       9.8e-8    6.5e-8    3.2e-8    4.2e-8
    1024   1.7 s   30113

(|f1| <= 0.01, so J = 256 is good to ~4e-5 relative to the amplitude.) Other methods at
J = 128 / 256: LSODA 0.33 / 0.40 s, BDF 1.4 / 1.8 s, RK45 1.4 s, Radau 2.3 s (J = 128); all agree
to 1e-12. Span-averaged strain, same case: error 1.6e-6, 8.1e-7, 4.8e-7, 1.8e-7 at J = 128 and
3.9e-7, 2.0e-7, 1.2e-7, 4.5e-8 at J = 256 (0.7 s each). The scheme is centred, its error is even
in h, and :func:`solve_reference_extrapolated` on (256, 512) agrees with (512, 1024) to 5e-11.

Longer runs (tau in [0, 10]): the Fig. 4 case stays resolved (J = 256 vs 512 differ by 1.5e-6 at
tau = 10, convergence ratio still ~4); with k3 = 1 (same k1, c, f1) a steep front forms after
tau ~ 5 that no grid resolves (the share of slope energy in m > J/2 stays ~1e-2 for J = 128, 256,
512 and successive grid differences stop shrinking): docs/model.md section 6, here at f1 = 0.01.

Comparing with the Galerkin solver: for c != 0 the PDE forces V_xx = 2 c V_xt / (T^ - c^2 + s + k1^2 V_x^2)
!= 0 at the ends (at c = 0 it vanishes), so the sine coefficients decay like m^-3 and an N-mode
Galerkin solution converges like N^-3, not spectrally. Measured (Galerkin code as of 842be30,
ThreeParameterDifferential, ETDRK4, against ``solve_reference_extrapolated(n_intervals=256)``,
Fig. 4 case, max over f1..f4 and tau in [0, 3]): 1.8e-6, 2.7e-7, 3.5e-8, 4.7e-9 for N = 8, 16,
32, 64; at c = 0: 5e-9 for every N >= 8 with step 1e-3, 5e-10 with step 5e-4 (the RK4 error).
So compare against the extrapolated reference (error ~1e-10); the plain J = 256 grid (3.9e-7) is
no more accurate than N = 16.

Run ``python -m viscostring.reference.solver`` to repeat the Fig. 4 table.
"""

from __future__ import annotations

import numbers
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.fft
import scipy.sparse as sp
from scipy.integrate import solve_ivp

from ..core.excitation import Constant
from ..core.parameters import check_finite, check_nonnegative, check_positive, check_range

#: Grid sizes accepted. Below 8 intervals the grid cannot carry even a few modes; above 16384 the
#: dense output arrays (K x J) and the O(J) right side make a run impractically slow.
MIN_INTERVALS, MAX_INTERVALS = 8, 16384
DEFAULT_INTERVALS = 256

MATERIALS = ("three-parameter", "elastic")
STRAINS = ("local", "averaged")
METHODS = ("RK45", "DOP853", "Radau", "BDF", "LSODA")

#: Relaxation rate above which the default integrator is implicit (BDF): measured crossover of
#: DOP853 and BDF cost at rtol = 1e-10 (see :func:`default_method`).
K3_IMPLICIT = 3000.0

#: Smallest and largest relative tolerance accepted. Below 1e-13 the error control of solve_ivp
#: is dominated by rounding (2.2e-16 times the condition of the step); above 1e-3 the result is
#: no longer a reference.
RTOL_RANGE = (1e-13, 1e-3)

#: Fraction of the slope energy sum (m pi f_m)^2 allowed in the top half of the grid spectrum
#: (m > J/2) before a run is reported as under-resolved. A second-order scheme has a phase error
#: of ~ (k h)^2 / 24, > 10% for k h > pi/2, so content there is not trustworthy. A smooth solution
#: still has some: for c != 0 the PDE forces V_xx != 0 at the ends, the sine coefficients decay
#: like m^-3 and this fraction like J^-3 (measured on the Fig. 4 case: 2.1e-6, 2.7e-7, 3.5e-8 at
#: J = 128, 256, 512, 1.1e-4 at J = 32); 1e-3 leaves room for that down to J ~ 16 and flags
#: real steepening (the Fig. 8 setting f1 = 0.05 at J = 128: 0.58).
RESOLUTION_WARNING_FRACTION = 1e-3


@dataclass
class ReferenceResult:
    """Finite-difference solution, projected on the sine modes.

    Attributes
    ----------
    tau : ndarray, shape (K,)
        Output times (nondimensional).
    f : ndarray, shape (K, n_out)
        Modal amplitudes f_m(tau) = 2 int_0^1 V sin(m pi x) dx, m = 1..n_out.
    df : ndarray, shape (K, n_out)
        Their time derivatives (projections of V_t).
    grid_intervals : int
        J; the grid spacing is 1 / J.
    x : ndarray, shape (J-1,)
        Interior nodes.
    V, V_t : ndarray, shape (K, J-1)
        Grid values of the displacement and velocity.
    z : ndarray, shape (K, J) or (K, 1) or (K, 0)
        Strain-history state on the midpoints (local), one scalar (averaged), none (elastic).
    tail_fraction : float
        Largest over the output times of the share of sum (m pi f_m)^2 held by modes m > J/2
        (see RESOLUTION_WARNING_FRACTION).
    method : str
        solve_ivp method used.
    nfev, njev : int
        Right-side and Jacobian evaluations.
    wall_time : float
        Seconds spent in solve_ivp.
    material, strain : str
        The options the run used.
    params : dict
        k1, k2, k3 as used (k2 = k3 = 0 for the elastic law).
    error_estimate : ndarray, shape (n_out,), or None
        Only from :func:`solve_reference_extrapolated`: max over tau of |f_J - f_2J| / 3, the
        estimated error of the J-grid result, an upper bound for the extrapolated one.
    """

    tau: np.ndarray
    f: np.ndarray
    df: np.ndarray
    grid_intervals: int
    x: np.ndarray
    V: np.ndarray
    V_t: np.ndarray
    z: np.ndarray
    tail_fraction: float
    method: str
    nfev: int
    njev: int
    wall_time: float
    material: str
    strain: str
    params: dict = field(default_factory=dict)
    error_estimate: np.ndarray | None = None


# ---------------------------------------------------------------------------------------------
# Grid operators and transforms
# ---------------------------------------------------------------------------------------------

def difference_matrix(n_intervals: int) -> sp.csr_matrix:
    """Node-to-midpoint slope operator B: D = B V, D_{i+1/2} = (V_{i+1} - V_i) / h.

    Parameters
    ----------
    n_intervals : int
        J.

    Returns
    -------
    B : sparse matrix, shape (J, J-1)
        With V_0 = V_J = 0 built in. The flux divergence is -B^T and the Laplacian -B^T B.
    """
    J = n_intervals
    n = J - 1
    rows = np.concatenate([np.arange(n), np.arange(1, J)])
    cols = np.concatenate([np.arange(n), np.arange(n)])
    vals = np.concatenate([np.ones(n), -np.ones(n)]) * J
    return sp.csr_matrix((vals, (rows, cols)), shape=(J, n))


def central_matrix(n_intervals: int) -> sp.csr_matrix:
    """Central first derivative at the interior nodes, (u_{i+1} - u_{i-1}) / (2 h), u_0 = u_J = 0.

    Returns
    -------
    C : sparse matrix, shape (J-1, J-1)
        Skew-symmetric, so the gyroscopic term does no work on the grid.
    """
    n = n_intervals - 1
    off = np.full(n - 1, 0.5 * n_intervals)
    return sp.diags([-off, off], [-1, 1], shape=(n, n), format="csr")


def grid_nodes(n_intervals: int) -> np.ndarray:
    """Interior nodes x_i = i / J, i = 1..J-1, shape (J-1,)."""
    return np.arange(1, n_intervals) / n_intervals


def modes_to_grid(amplitudes, n_intervals: int) -> np.ndarray:
    """Grid values of sum_n a_n sin(n pi x) at the interior nodes.

    Parameters
    ----------
    amplitudes : array_like, shape (N,) or (K, N)
        Sine amplitudes a_1..a_N, N <= J - 1.
    n_intervals : int
        J.

    Returns
    -------
    ndarray, shape (J-1,) or (K, J-1)
    """
    a = np.atleast_2d(np.asarray(amplitudes, dtype=float))
    padded = np.zeros(a.shape[:-1] + (n_intervals - 1,))
    padded[..., : a.shape[-1]] = a
    # DST-I: y_k = 2 sum_n x_n sin(pi (k+1)(n+1) / J); we need sum_n a_n sin(n pi i / J).
    values = 0.5 * scipy.fft.dst(padded, type=1, axis=-1)
    return values[0] if np.ndim(amplitudes) == 1 else values


def grid_to_modes(values, n_out: int) -> np.ndarray:
    """Trapezoidal projection f_m = 2 h sum_i V_i sin(m pi x_i), m = 1..n_out (a DST-I).

    Parameters
    ----------
    values : array_like, shape (..., J-1)
        Interior grid values (the end values are zero).
    n_out : int
        Number of modes returned, <= J - 1.

    Returns
    -------
    ndarray, shape (..., n_out)
    """
    v = np.asarray(values, dtype=float)
    J = v.shape[-1] + 1
    return scipy.fft.dst(v, type=1, axis=-1)[..., :n_out] / J


# ---------------------------------------------------------------------------------------------
# Semi-discrete system
# ---------------------------------------------------------------------------------------------

class _System:
    """Right side and analytic Jacobian of y = [V (J-1), V_t (J-1), z (J, 1 or 0)]."""

    def __init__(self, J, k1, k2, k3, material, strain, excitation):
        self.J, self.h, self.n = J, 1.0 / J, J - 1
        self.k1sq = k1 * k1
        self.k2 = k2 if material == "three-parameter" else 0.0
        self.k3 = k3 if material == "three-parameter" else 0.0
        self.viscous = material == "three-parameter"
        self.local = strain == "local"
        self.n_z = 0 if not self.viscous else (J if self.local else 1)
        self.excitation = excitation
        self.B = difference_matrix(J)
        self.C = central_matrix(J)

    def split(self, y):
        n = self.n
        return y[:n], y[n:2 * n], y[2 * n:]

    def slopes(self, V):
        """Midpoint slopes D, shape (J,)."""
        return np.diff(V, prepend=0.0, append=0.0) * self.J

    def central(self, u):
        """Central derivative at the nodes, shape (J-1,)."""
        p = np.concatenate(([0.0], u, [0.0]))
        return (p[2:] - p[:-2]) * (0.5 * self.J)

    def strain(self, D):
        """Local strain at the midpoints (J,) or span average (1,)."""
        e = 0.5 * D * D
        return e if self.local else np.array([self.h * e.sum()])

    def stress(self, e, z):
        """s = k1^2 (e - k2 z) (z is empty for the elastic law)."""
        return self.k1sq * (e - self.k2 * z) if self.viscous else self.k1sq * e

    def __call__(self, tau, y):
        c, dc, T = self.excitation.at(tau)
        V, W, z = self.split(y)
        D = self.slopes(V)
        e = self.strain(D)
        s = self.stress(e, z)
        flux = ((T - c * c) + s) * D
        acc = np.diff(flux) * self.J - 2.0 * c * self.central(W) - dc * self.central(V)
        dz = self.k3 * (e - z) if self.viscous else np.empty(0)
        return np.concatenate((W, acc, dz))

    def jacobian(self, tau, y):
        """d(rhs)/dy: sparse (local strain) or dense (averaged: the uniform stress couples all)."""
        c, dc, T = self.excitation.at(tau)
        V, W, z = self.split(y)
        n, B, C = self.n, self.B, self.C
        D = self.slopes(V)
        e = self.strain(D)
        s = self.stress(e, z)
        eye = sp.identity(n, format="csr")
        if self.local:
            dflux = (T - c * c) + s + self.k1sq * D * D
            J_vv = -dc * C - B.T @ sp.diags(dflux) @ B
            blocks = [[None, eye, None], [J_vv, -2.0 * c * C, None], [None, None, None]]
            if self.viscous:
                blocks[1][2] = B.T @ sp.diags(self.k1sq * self.k2 * D)
                blocks[2][0] = self.k3 * sp.diags(D) @ B
                blocks[2][2] = -self.k3 * sp.identity(self.J)
            else:
                blocks = [row[:2] for row in blocks[:2]]
            return sp.bmat(blocks, format="csc")
        lap = -(B.T @ B)
        LV = lap @ V
        de_dV = self.h * (B.T @ D)
        J_vv = (-dc * C + ((T - c * c) + s[0]) * lap).toarray() + self.k1sq * np.outer(LV, de_dV)
        m = 2 * n + self.n_z
        jac = np.zeros((m, m))
        jac[:n, n:2 * n] = np.eye(n)
        jac[n:2 * n, :n] = J_vv
        jac[n:2 * n, n:2 * n] = -2.0 * c * C.toarray()
        if self.viscous:
            jac[n:2 * n, 2 * n] = -self.k1sq * self.k2 * LV
            jac[2 * n, :n] = self.k3 * de_dV
            jac[2 * n, 2 * n] = -self.k3
        return jac

    def dense_jacobian(self, tau, y):
        """:meth:`jacobian` as a dense array, shape (M, M)."""
        jac = self.jacobian(tau, y)
        return jac.toarray() if sp.issparse(jac) else jac


# ---------------------------------------------------------------------------------------------
# Energies (docs/model.md section 7, items 2 and 3, on the grid)
# ---------------------------------------------------------------------------------------------

def grid_energy(V, V_t, z, k1, k2=0.0, c=0.0, tension=1.0, strain="local"):
    """Discrete energy H_h (elastic, z empty) or W_h (three-parameter), per output time.

    Local strain (e = D^2 / 2 and z on the midpoints):

        W_h = h sum_i V_t^2/2 + h sum_mid [(T^ - c^2) D^2/2 + k1^2 (1-k2) e^2/2 + k1^2 k2 (e-z)^2/2]

    Averaged strain: the same with the last two terms taken once for the scalar
    e_bar = h sum_mid D^2 / 2 and scalar z (the span has unit length). With z empty (elastic)
    the strain terms become k1^2 e^2 / 2, the H of docs/model.md 7.2, and k2 is ignored.

    Parameters
    ----------
    V, V_t : ndarray, shape (K, J-1)
        Grid displacement and velocity.
    z : ndarray, shape (K, J), (K, 1) or (K, 0)
        History state (empty for the elastic law).
    k1, k2 : float
        Material parameters.
    c, tension : float
        Constant speed and tension ratio (the energy is an invariant only for constant inputs).
    strain : {"local", "averaged"}

    Returns
    -------
    ndarray, shape (K,)
    """
    V = np.atleast_2d(V)
    V_t = np.atleast_2d(V_t)
    z = np.asarray(z, dtype=float).reshape(V.shape[0], -1)
    J = V.shape[1] + 1
    h = 1.0 / J
    D = np.diff(np.pad(V, ((0, 0), (1, 1))), axis=1) * J
    e = 0.5 * D * D
    kinetic = 0.5 * h * np.sum(V_t * V_t, axis=1)
    linear = 0.5 * (tension - c * c) * h * np.sum(D * D, axis=1)
    k1sq = k1 * k1
    if strain == "averaged":
        e = h * np.sum(e, axis=1, keepdims=True)
        weight = 1.0
    else:
        weight = h
    if z.shape[1] == 0:
        nonlinear = 0.5 * k1sq * e * e
    else:
        nonlinear = 0.5 * k1sq * ((1.0 - k2) * e * e + k2 * (e - z) ** 2)
    return kinetic + linear + weight * np.sum(nonlinear, axis=1)


def grid_dissipation(V, z, k1, k2, k3, strain="local"):
    """Dissipation rate k1^2 k2 k3 int (e - z)^2 dx on the grid (so dW_h/dtau = -this), shape (K,)."""
    V = np.atleast_2d(V)
    z = np.asarray(z, dtype=float).reshape(V.shape[0], -1)
    J = V.shape[1] + 1
    D = np.diff(np.pad(V, ((0, 0), (1, 1))), axis=1) * J
    e = 0.5 * D * D
    if strain == "averaged":
        e = np.sum(e, axis=1, keepdims=True) / J
        weight = 1.0
    else:
        weight = 1.0 / J
    return k1 * k1 * k2 * k3 * weight * np.sum((e - z) ** 2, axis=1)


def linear_eigenfrequencies(c: float, n_intervals: int, n_freq: int = 4, tension: float = 1.0):
    """Lowest natural frequencies of the linear (k1 = 0) semi-discrete string at constant c.

    Parameters
    ----------
    c : float
        Transport speed, |c| < sqrt(tension) (subcritical).
    n_intervals : int
        J.
    n_freq : int
        How many frequencies to return.
    tension : float
        T^.

    Returns
    -------
    ndarray, shape (n_freq,)
        Ascending positive frequencies; the continuum values are n pi (T^ - c^2) / sqrt(T^).
    """
    J = _check_intervals(n_intervals)
    sys = _System(J, 0.0, 0.0, 0.0, "elastic", "local", Constant(c=c, tension=tension))
    jac = sys.jacobian(0.0, np.zeros(2 * (J - 1))).toarray()
    lam = np.linalg.eigvals(jac)
    freqs = np.sort(np.abs(lam.imag[lam.imag > 0]))
    return freqs[:n_freq]


# ---------------------------------------------------------------------------------------------
# Validation
# ---------------------------------------------------------------------------------------------

def _check_intervals(value) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"n_intervals must be an integer in [{MIN_INTERVALS}, {MAX_INTERVALS}], "
                         f"got {value!r}")
    if not MIN_INTERVALS <= value <= MAX_INTERVALS:
        raise ValueError(f"n_intervals must be an integer in [{MIN_INTERVALS}, {MAX_INTERVALS}], "
                         f"got {value!r}")
    return int(value)


def _check_choice(name, value, allowed):
    if value not in allowed:
        raise ValueError(f"{name} must be one of {allowed}, got {value!r}")
    return value


def _check_amplitudes(name, value, J) -> np.ndarray:
    a = np.asarray(value, dtype=float) if value is not None else None
    if a is None or a.ndim != 1 or a.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-d sequence of modal amplitudes, got {value!r}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if a.size > J - 1:
        raise ValueError(f"{name} has {a.size} modes; the grid of n_intervals={J} carries at most "
                         f"{J - 1} (allowed length [1, {J - 1}])")
    return a


def _check_times(tau_eval) -> np.ndarray:
    t = np.asarray(tau_eval, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"tau_eval must be a non-empty 1-d array of times, got shape {t.shape}")
    if not np.all(np.isfinite(t)) or t[0] < 0.0:
        raise ValueError(f"tau_eval must be finite and >= 0 (the history starts at tau = 0), "
                         f"got min {t.min()!r}")
    if np.any(np.diff(t) <= 0.0):
        raise ValueError("tau_eval must be strictly increasing")
    return t


def _check_material(material, k2, k3):
    _check_choice("material", material, MATERIALS)
    if material == "elastic":
        return 0.0, 0.0
    k2 = check_range("k2", k2, 0.0, 1.0, low_open=True)
    k3 = check_positive("k3", k3)
    return k2, k3


def _check_excitation(excitation):
    if excitation is None:
        return Constant()
    if not callable(getattr(excitation, "at", None)):
        raise ValueError(f"excitation must have a method at(tau) -> (c, dc, T_hat), got {excitation!r}")
    c, dc, T = (check_finite(name, v) for name, v in zip(("c", "dc", "T_hat"), excitation.at(0.0)))
    if T <= 0.0:
        raise ValueError(f"excitation tension ratio T_hat must be > 0, got {T!r} at tau = 0")
    if c * c >= T:
        warnings.warn(f"supercritical speed at tau = 0: c^2 = {c * c:g} >= T_hat = {T:g}; the "
                      f"linear string diverges", RuntimeWarning, stacklevel=3)
    return excitation


# ---------------------------------------------------------------------------------------------
# Driver
# ---------------------------------------------------------------------------------------------

def default_method(material: str, k3: float) -> str:
    """The solve_ivp method used when none is given: DOP853, or BDF for fast relaxation.

    Measured (J = 128-256, rtol = 1e-10, Fig. 4 case unless stated; all methods agree to 1e-12):

    * At k3 = 1000 the explicit step is set by accuracy, not stability: DOP853 needs ~30000
      right-side evaluations at both J = 128 and 256 (1.3 s), as fast as BDF and Radau or faster.
    * DOP853 cost grows with k3 (60000 evaluations at k3 = 3000, 118000 at 1e4, 210000 at 3e4,
      730000 at 1e5) while BDF with the analytic sparse Jacobian stays at ~15000-21000
      (2.4-3.1 s at J = 256): the crossover is near K3_IMPLICIT = 3000.
    * LSODA is the fastest on the Fig. 4 case (0.4 s) but on a steep case (k3 = 1, f1 = 0.05,
      J = 128) it switches to its stiff mode with a dense Jacobian and takes 32 s against 0.8 s
      for DOP853, so it is not the default. Radau is never the fastest.

    Parameters
    ----------
    material : {"three-parameter", "elastic"}
    k3 : float
        Relaxation rate (ignored for the elastic law).
    """
    _check_choice("material", material, MATERIALS)
    if material == "three-parameter" and k3 > K3_IMPLICIT:
        return "BDF"
    return "DOP853"


def solve_reference(k1, k2, k3, f0, df0, tau_eval, excitation=None, material="three-parameter",
                    strain="local", n_intervals=DEFAULT_INTERVALS, n_out=None, rtol=1e-10,
                    atol=1e-13, method=None) -> ReferenceResult:
    """Integrate the finite-difference string from modal initial data and project on sine modes.

    Parameters
    ----------
    k1 : float
        Nondimensional modulus sqrt(E1 A / T0), >= 0 (0: linear string).
    k2 : float or None
        Relaxing fraction in (0, 1]; ignored (may be None) for ``material="elastic"``.
    k3 : float or None
        Relaxation rate > 0; ignored (may be None) for ``material="elastic"``.
    f0, df0 : array_like, shape (N0,) and (N1,)
        Initial modal amplitudes of V and V_t at tau = 0 (V = sum f0_n sin(n pi x)),
        at most J - 1 each.
    tau_eval : array_like, shape (K,)
        Output times, strictly increasing, >= 0. The run starts at tau = 0 with z = 0.
    excitation : object with ``at(tau) -> (c, dc, T_hat)``, optional
        Speed, acceleration and tension ratio; default c = 0, T_hat = 1.
    material : {"three-parameter", "elastic"}
    strain : {"local", "averaged"}
    n_intervals : int
        J, grid intervals, in [MIN_INTERVALS, MAX_INTERVALS].
    n_out : int, optional
        Number of output modes, in [1, J - 1]; default max(N0, N1).
    rtol, atol : float
        solve_ivp tolerances; rtol in RTOL_RANGE, atol > 0.
    method : str, optional
        One of METHODS; default :func:`default_method`.

    Returns
    -------
    ReferenceResult
    """
    J = _check_intervals(n_intervals)
    k1 = check_nonnegative("k1", k1)
    k2, k3 = _check_material(material, k2, k3)
    _check_choice("strain", strain, STRAINS)
    f0 = _check_amplitudes("f0", f0, J)
    df0 = _check_amplitudes("df0", df0, J)
    t = _check_times(tau_eval)
    excitation = _check_excitation(excitation)
    if n_out is None:
        n_out = max(f0.size, df0.size)
    if isinstance(n_out, bool) or not isinstance(n_out, numbers.Integral) or not 1 <= n_out <= J - 1:
        raise ValueError(f"n_out must be an integer in [1, {J - 1}] (n_intervals - 1), got {n_out!r}")
    rtol = check_range("rtol", rtol, *RTOL_RANGE)
    atol = check_positive("atol", atol)
    method = default_method(material, k3) if method is None else method
    _check_choice("method", method, METHODS)

    sys = _System(J, k1, k2, k3, material, strain, excitation)
    y0 = np.concatenate((modes_to_grid(f0, J), modes_to_grid(df0, J), np.zeros(sys.n_z)))
    options = {}
    if method in ("Radau", "BDF"):
        options["jac"] = sys.jacobian
    elif method == "LSODA":
        options["jac"] = sys.dense_jacobian  # scipy's LSODA takes dense (or banded) only
    start = time.perf_counter()
    if t[-1] > 0.0:
        sol = solve_ivp(sys, (0.0, t[-1]), y0, method=method, t_eval=t, rtol=rtol, atol=atol,
                        **options)
        if not sol.success:
            raise RuntimeError(f"solve_ivp ({method}) failed: {sol.message}")
        Y, nfev, njev = sol.y.T, sol.nfev, sol.njev
    else:
        Y, nfev, njev = y0[None, :], 0, 0
    wall = time.perf_counter() - start
    return _result(sys, t, Y, n_out, method, nfev, njev, wall, material, strain,
                   dict(k1=k1, k2=k2, k3=k3))


def solve_reference_extrapolated(*args, n_intervals=DEFAULT_INTERVALS, **kwargs) -> ReferenceResult:
    """Richardson extrapolation of :func:`solve_reference` on the grids J and 2 J.

    The scheme is centred, so its error expands in even powers of h and
    (4 f_2J - f_J) / 3 is fourth-order accurate. Measured on the Fig. 4 case: the extrapolation
    from (256, 512) agrees with that from (512, 1024) to 5e-11 in f1..f4, against 1e-7 for the
    plain J = 512 result.

    Parameters
    ----------
    *args, **kwargs
        As for :func:`solve_reference`.
    n_intervals : int
        The coarse grid J; the fine grid is 2 J (so J <= MAX_INTERVALS / 2).

    Returns
    -------
    ReferenceResult
        Extrapolated ``f`` and ``df``; the grid fields (``V``, ``V_t``, ``z``, ``x``,
        ``grid_intervals``) and the costs are those of the fine run, ``wall_time`` and ``nfev``
        the sums of both; ``error_estimate`` is set.
    """
    J = _check_intervals(n_intervals)
    if 2 * J > MAX_INTERVALS:
        raise ValueError(f"n_intervals must be <= {MAX_INTERVALS // 2} for extrapolation (the fine "
                         f"grid is 2 * n_intervals), got {n_intervals!r}")
    coarse = solve_reference(*args, n_intervals=J, **kwargs)
    fine = solve_reference(*args, n_intervals=2 * J, **kwargs)
    return richardson_combine(coarse, fine)


def richardson_combine(coarse, fine):
    """Second-order Richardson step on a result pair of grids J and 2J (in place on ``fine``).

    Sets ``fine.f``, ``fine.df`` to (4 fine - coarse) / 3, ``fine.error_estimate`` to
    max over tau of |fine.f - coarse.f| / 3 per mode (the estimated error of the fine run), and
    adds the coarse run's ``wall_time``, ``nfev``, ``njev``; returns ``fine``.
    """
    fine.error_estimate = np.abs(fine.f - coarse.f).max(axis=0) / 3.0
    fine.f = (4.0 * fine.f - coarse.f) / 3.0
    fine.df = (4.0 * fine.df - coarse.df) / 3.0
    fine.wall_time += coarse.wall_time
    fine.nfev += coarse.nfev
    fine.njev += coarse.njev
    return fine


def _tail_fraction(V, J):
    """Share of sum (m pi f_m)^2 in the modes m > J/2, max over rows of V (K, J-1)."""
    a = grid_to_modes(V, J - 1) * (np.pi * np.arange(1, J))
    power = a * a
    total = power.sum(axis=1)
    tail = power[:, J // 2:].sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(total > 0.0, tail / total, 0.0)
    return float(frac.max())


def _result(sys, t, Y, n_out, method, nfev, njev, wall, material, strain, params):
    J, n = sys.J, sys.n
    V, W, z = Y[:, :n], Y[:, n:2 * n], Y[:, 2 * n:]
    tail = _tail_fraction(V, J)
    if tail > RESOLUTION_WARNING_FRACTION:
        warnings.warn(f"grid n_intervals={J} under-resolves the solution: {tail:.2e} of the slope "
                      f"energy is in modes m > J/2 (limit {RESOLUTION_WARNING_FRACTION:g}); "
                      f"refine the grid or reduce the amplitude", RuntimeWarning, stacklevel=3)
    return ReferenceResult(tau=t, f=grid_to_modes(V, n_out), df=grid_to_modes(W, n_out),
                           grid_intervals=J, x=grid_nodes(J), V=V, V_t=W, z=z,
                           tail_fraction=tail, method=method, nfev=int(nfev), njev=int(njev),
                           wall_time=wall, material=material, strain=strain, params=params)


# ---------------------------------------------------------------------------------------------
# Measurement of the grid error (the numbers quoted in the module docstring)
# ---------------------------------------------------------------------------------------------

def measure_grid_error(intervals=(128, 256, 512), tau_end=3.0, n_times=301, n_out=4, k1=20.0,
                       k2=0.5, k3=1000.0, c=0.2, f1=0.01, material="three-parameter",
                       strain="local", method=None):
    """Run the same case on successively doubled grids and compare the projected modes.

    Defaults are the Fig. 4 case. The error of the grid J is estimated by Richardson,
    (4/3) |f_J - f_2J| (second order), as a maximum over the output times.

    Parameters
    ----------
    intervals : sequence of int
        Grid sizes J, each the double of the previous one.
    tau_end : float
        Final time; outputs on ``n_times`` uniform points of [0, tau_end].
    n_out : int
        Modes compared.
    k1, k2, k3, c, f1 : float
        Material, constant speed and initial amplitude of mode 1 (at rest).
    material, strain, method : str
        As in :func:`solve_reference`.

    Returns
    -------
    list of dict
        Per grid: ``J``, ``wall_time`` [s], ``nfev``, ``tail_fraction``, and for all but the
        finest grid ``error`` (ndarray, shape (n_out,)): the Richardson error estimate per mode,
        and ``ratio``: max|f_J - f_2J| / max|f_2J - f_4J| per mode (4 for second order).
    """
    tau = np.linspace(0.0, tau_end, n_times)
    runs = [solve_reference(k1, k2, k3, [f1], [0.0], tau, excitation=Constant(c=c),
                            material=material, strain=strain, n_intervals=J, n_out=n_out,
                            method=method) for J in intervals]
    rows = []
    for i, r in enumerate(runs):
        row = dict(J=r.grid_intervals, wall_time=r.wall_time, nfev=r.nfev,
                   tail_fraction=r.tail_fraction)
        if i + 1 < len(runs):
            diff = np.abs(r.f - runs[i + 1].f).max(axis=0)
            row["error"] = 4.0 / 3.0 * diff
            if i + 2 < len(runs):
                row["ratio"] = diff / np.abs(runs[i + 1].f - runs[i + 2].f).max(axis=0)
        rows.append(row)
    return rows


def _main():
    """Print the Fig. 4 grid-error and timing table (``python -m viscostring.reference.solver``)."""
    np.set_printoptions(precision=3)
    for row in measure_grid_error():
        print(f"J={row['J']:5d}  {row['wall_time']:6.2f} s  nfev={row['nfev']:6d}  "
              f"tail={row['tail_fraction']:.1e}  "
              f"error f1..f4={row.get('error', '-')}  ratio={row.get('ratio', '-')}")


if __name__ == "__main__":
    _main()
