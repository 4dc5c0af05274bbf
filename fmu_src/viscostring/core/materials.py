"""Constitutive laws behind one small interface (nondimensional: stress s = sigma A / T0).

A law maps the strain history e(tau) at a set of points (the quadrature nodes for the local
strain, one point for the span-averaged strain) to the stress s. Two kinds of memory exist:

* hereditary memory (``history``): data updated once per completed time step by ``commit``,
  frozen inside a step; ``stress`` evaluates the law at an offset ``d`` into the step from the
  strain at the step start ``e_ref`` and the current strain ``e`` (docs/model.md section 4). Used by
  the Lee-Rogers / Prony recursions and by the full-history sum of a general kernel;
* internal ODE variables (``z``), integrated by the time stepper together with the modal
  coordinates (the differential form of the three-parameter / Prony law).

Every law also gives its stored-energy and dissipation densities for the W identity of
docs/model.md section 7.3, and its relaxation function phi(tau) = Ebar(tau) / Ebar(0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .parameters import (NondimensionalParameters, check_finite, check_nonnegative, check_positive,
                         registry_entry)

#: Below this value of lambda*d the weight (1 - exp(-x))/x is evaluated by its series.
_SERIES_SWITCH = 1e-8


class Material:
    """Interface of a constitutive law. Subclasses set the class attributes below.

    Attributes
    ----------
    name : str
        Registry name.
    k1 : float
        Wave-speed ratio; Ebar(0) = k1^2.
    order : int
        Order in the step size of the law's time discretisation combined with RK4
        (4 when the law is exact inside RK4, 2 for the hereditary trapezoid rules); used by the
        adaptive stepper's error control.
    n_internal : int
        Internal ODE variables per strain point.
    """

    name = "material"
    order = 4
    n_internal = 0

    def __init__(self, k1: float):
        self.k1 = check_nonnegative("k1", k1)
        self.k1sq = self.k1 ** 2

    # -- hereditary memory -------------------------------------------------------------------
    def init_history(self, e0: np.ndarray):
        """History at tau = 0 for the initial strain ``e0`` (shape (P,)); None if memoryless."""
        return None

    def commit(self, history, e_ref: np.ndarray, e_new: np.ndarray, d: float):
        """History after a completed step of length ``d`` from strain ``e_ref`` to ``e_new``."""
        return history

    def copy_history(self, history):
        """Deep copy of a history object."""
        return None if history is None else history.copy()

    # -- stress ---------------------------------------------------------------------------------
    def stress(self, e, z, history, e_ref, d):
        """Stress s at offset ``d`` into the current step.

        Parameters
        ----------
        e : ndarray, shape (P,)
            Strain at the evaluation time.
        z : ndarray, shape (n_internal, P)
            Internal variables at the evaluation time (empty if none).
        history : object
            History at the step start (frozen during the step).
        e_ref : ndarray, shape (P,)
            Strain at the step start.
        d : float
            Offset into the step, >= 0.
        """
        raise NotImplementedError

    def affine_stress(self, history, e_ref, d):
        """(alpha, beta) with s = alpha e + beta over the current step at offset ``d``, when the
        law is affine in the current strain given its frozen memory (all laws without internal
        ODE variables); None otherwise. alpha is a float, beta a float or an array (P,)."""
        return None

    def internal_rate(self, e, z):
        """dz/dtau, shape (n_internal, P)."""
        return np.empty((0, e.shape[0]))

    def init_internal(self, e0):
        """Internal variables at tau = 0, shape (n_internal, P)."""
        return np.zeros((self.n_internal, e0.shape[0]))

    def effective_internal(self, e, z, history, e_ref, d):
        """The internal variable the energy and dissipation densities use at offset ``d`` into a
        step: z for differential laws, the stage-updated history h for hereditary laws."""
        return z

    # -- energy ---------------------------------------------------------------------------------
    def relaxation(self, tau):
        """Normalised relaxation function phi(tau) = Ebar(tau) / Ebar(0)."""
        return np.ones_like(np.asarray(tau, float))

    def stored_energy(self, e, q):
        """Stored-energy density (docs/model.md 7.3), shape (P,), for strain ``e`` and internal
        variable ``q`` = effective_internal(...)."""
        return 0.5 * self.k1sq * e ** 2

    def dissipation(self, e, q):
        """Dissipation density >= 0 with dW/dtau = -int dissipation dx, shape (P,)."""
        return np.zeros_like(e)


class Elastic(Material):
    """Hookean string: s = k1^2 e."""

    name = "elastic"

    def stress(self, e, z, history, e_ref, d):
        return self.k1sq * e

    def affine_stress(self, history, e_ref, d):
        return self.k1sq, 0.0


class Prony(Material):
    """Prony series phi(tau) = g_inf + sum_i g_i exp(-lam_i tau) (g_inf = 1 - sum g_i >= 0),
    integral (Boltzmann) law evaluated with the exact O(1)-per-step recursion of docs/model.md 4.

    s = k1^2 e - k1^2 sum_i g_i h_i, and per step of length d with a_i = exp(-lam_i d):

    * ``scheme="lee-rogers"`` (the paper's eq. 11): h_i <- a_i h_i + (e_new + e_ref)/2 (1 - a_i);
    * ``scheme="linear"`` (product integration with the strain linear over the step):
      h_i <- a_i h_i + e_new - a_i e_ref - (e_new - e_ref)(1 - a_i)/(lam_i d),
      which stays accurate when lam_i d >> 1 (stiff kernels, e.g. k3 = 1000 at d = 0.01).

    Both are second order in d; h_0 = 0 (the strain jumps to e(0) at tau = 0). The default is
    "linear": at the paper's k3 = 1000 it reaches 1e-6 at a step 80x larger than Lee-Rogers
    (benchmarks/bench_solve_ivp.py); pass scheme="lee-rogers" to reproduce the paper's eq. 11.
    """

    name = "prony"
    order = 2
    SCHEMES = ("lee-rogers", "linear")

    def __init__(self, k1: float, g, lam, scheme: str = "linear"):
        super().__init__(k1)
        g = np.atleast_1d(np.asarray(g, float))
        lam = np.atleast_1d(np.asarray(lam, float))
        if g.ndim != 1 or g.shape != lam.shape or g.size == 0:
            raise ValueError(f"g and lam must be 1-d arrays of equal nonzero length, got shapes "
                             f"{g.shape} and {lam.shape}")
        for i, (gi, li) in enumerate(zip(g, lam)):
            check_positive(f"g[{i}]", gi)
            check_positive(f"lam[{i}]", li)
        if g.sum() > 1.0 + 1e-12:
            raise ValueError(f"sum(g) must be <= 1 (allowed range (0, 1]), got {g.sum()!r}")
        if scheme not in self.SCHEMES:
            raise ValueError(f"scheme must be one of {self.SCHEMES}, got {scheme!r}")
        self.g = g
        self.lam = lam
        self.g_inf = max(0.0, 1.0 - float(g.sum()))
        self.scheme = scheme
        self._col_g = (self.k1sq * g)[:, None]
        self._cache = {}

    def _weights(self, d: float):
        """(a, 1 - a, b) with a = exp(-lam d), b = (1 - a)/(lam d), cached per offset d (an RK
        step uses a handful of distinct offsets, so the cache stays tiny)."""
        w = self._cache.get(d)
        if w is None:
            x = self.lam * d
            a = np.exp(-x)
            with np.errstate(divide="ignore", invalid="ignore"):
                b = np.where(x > _SERIES_SWITCH, -np.expm1(-x) / np.where(x > 0, x, 1.0), 1.0 - 0.5 * x)
            if len(self._cache) > 32:
                self._cache.clear()
            w = self._cache[d] = (a[:, None], (1.0 - a)[:, None], b[:, None])
        return w

    def init_history(self, e0):
        return np.zeros((self.g.size, e0.shape[0]))

    def _advance(self, history, e_ref, e_new, d):
        a, one_minus_a, b = self._weights(d)
        if self.scheme == "lee-rogers":
            return a * history + one_minus_a * (0.5 * (e_new + e_ref))
        return a * history + e_new - a * e_ref - b * (e_new - e_ref)

    def commit(self, history, e_ref, e_new, d):
        return self._advance(history, e_ref, e_new, d)

    def stress(self, e, z, history, e_ref, d):
        h = self._advance(history, e_ref, e, d)
        return self.k1sq * e - (self._col_g * h).sum(axis=0)

    def effective_internal(self, e, z, history, e_ref, d):
        return self._advance(history, e_ref, e, d)

    def _affine_weights(self, d):
        """alpha and the per-term weights of H and e_ref in s = alpha e + beta at offset d:
        h(d) = a H + p e + q e_ref with (p, q) = ((1-a)/2, (1-a)/2) or (1 - b, b - a)."""
        key = ("affine", d)
        w = self._cache.get(key)
        if w is None:
            a, one_minus_a, b = self._weights(d)
            if self.scheme == "lee-rogers":
                p = q = 0.5 * one_minus_a
            else:
                p, q = 1.0 - b, b - a
            alpha = self.k1sq - float((self._col_g * p).sum())
            w = self._cache[key] = (alpha, self._col_g * a, float((self._col_g * q).sum()))
        return w

    def affine_stress(self, history, e_ref, d):
        alpha, cga, cgq = self._affine_weights(d)
        if cga.shape[0] == 1:
            return alpha, -(cga[0, 0] * history[0] + cgq * e_ref)
        return alpha, -((cga * history).sum(axis=0) + cgq * e_ref)

    def relaxation(self, tau):
        tau = np.asarray(tau, float)
        return self.g_inf + (self.g[:, None] * np.exp(-np.outer(self.lam, tau.ravel()))).sum(axis=0).reshape(tau.shape)

    def stored_energy(self, e, q):
        return 0.5 * self.k1sq * (self.g_inf * e ** 2 + (self.g[:, None] * (e - q) ** 2).sum(axis=0))

    def dissipation(self, e, q):
        return self.k1sq * ((self.g * self.lam)[:, None] * (e - q) ** 2).sum(axis=0)


class ThreeParameter(Prony):
    """Standard linear solid (the paper's three-parameter model), integral form:
    phi(tau) = (1 - k2) + k2 exp(-k3 tau); s = k1^2 e - k1^2 k2 h (docs/model.md 1 and 4)."""

    name = "three-parameter"

    def __init__(self, k1: float, k2: float, k3: float, scheme: str = "linear"):
        nd = NondimensionalParameters(k1, k2, k3)
        super().__init__(nd.k1, [nd.k2], [nd.k3], scheme=scheme)
        self.k2, self.k3 = nd.k2, nd.k3


class PronyDifferential(Material):
    """Differential (internal-variable) form of a Prony law, exact for its kernel:
    s = k1^2 e - k1^2 sum_i g_i z_i,  z_i' = lam_i (e - z_i),  z_i(0) = 0 (docs/model.md 4)."""

    name = "prony-differential"
    order = 4

    def __init__(self, k1: float, g, lam):
        ref = Prony(k1, g, lam)  # validation and the kernel data
        super().__init__(k1)
        self.g, self.lam, self.g_inf = ref.g, ref.lam, ref.g_inf
        self.n_internal = self.g.size
        self._col_g = (self.k1sq * self.g)[:, None]
        self._col_lam = self.lam[:, None]

    def stress(self, e, z, history, e_ref, d):
        return self.k1sq * e - (self._col_g * z).sum(axis=0)

    def internal_rate(self, e, z):
        return self._col_lam * (e - z)

    relaxation = Prony.relaxation
    stored_energy = Prony.stored_energy
    dissipation = Prony.dissipation


class ThreeParameterDifferential(PronyDifferential):
    """The paper's "differential method": s = k1^2 e - k1^2 k2 z, z' = k3 (e - z), z(0) = 0."""

    name = "three-parameter-differential"

    def __init__(self, k1: float, k2: float, k3: float):
        nd = NondimensionalParameters(k1, k2, k3)
        super().__init__(nd.k1, [nd.k2], [nd.k3])
        self.k2, self.k3 = nd.k2, nd.k3


class _KernelHistory:
    """Strain history for the full Boltzmann sum: step times and strains, grown in blocks."""

    def __init__(self, e0: np.ndarray, capacity: int):
        self.times = np.zeros(capacity)
        self.strains = np.zeros((capacity, e0.shape[0]))
        self.strains[0] = e0
        self.count = 1

    def copy(self):
        other = _KernelHistory.__new__(_KernelHistory)
        other.times = self.times.copy()
        other.strains = self.strains.copy()
        other.count = self.count
        return other


class HereditaryKernel(Material):
    """General relaxation function with the full Lee-Rogers history sum (paper eq. 11-12).

    s(tau) = k1^2 [ e(tau) - sum_r (e_{r+1} + e_r)/2 (phi(tau - tau_{r+1}) - phi(tau - tau_r)) ],
    the last interval ending at the evaluation time. Cost O(R) per evaluation after R steps
    (O(R^2) per run) and memory O(R P): the history is bounded by ``max_bytes`` and a clear
    MemoryError is raised beyond it; ``horizon`` (in tau) optionally drops intervals older than
    it, which is exact when phi is constant beyond the horizon (fading memory) and otherwise an
    approximation whose size the user controls. Prefer a Prony fit for long runs.

    Parameters
    ----------
    k1 : float
        Wave-speed ratio (Ebar(0) = k1^2).
    relaxation : callable or (tau_table, phi_table)
        phi(tau) = E(t)/E(0) as a vectorised callable of nondimensional time, or a measured table
        (increasing tau starting at 0, phi(0) = 1), interpolated linearly and held constant beyond
        its end.
    max_bytes : int
        Memory bound of the stored history.
    horizon : float or None
        Memory horizon in tau.
    """

    name = "kernel"
    order = 2

    def __init__(self, k1: float, relaxation, max_bytes: int = 256 * 2 ** 20, horizon: float | None = None):
        super().__init__(k1)
        if callable(relaxation):
            self._phi = relaxation
        else:
            tau_t, phi_t = (np.asarray(a, float) for a in relaxation)
            if tau_t.ndim != 1 or tau_t.shape != phi_t.shape or tau_t.size < 2:
                raise ValueError("relaxation table must be two 1-d arrays of equal length >= 2")
            if tau_t[0] != 0.0 or np.any(np.diff(tau_t) <= 0):
                raise ValueError(f"relaxation table times must start at 0 and increase, got "
                                 f"tau[0]={tau_t[0]!r}")
            if not np.all(np.isfinite(phi_t)):
                raise ValueError("relaxation table values must be finite")
            self._phi = lambda t: np.interp(t, tau_t, phi_t)
        phi0 = float(np.asarray(self._phi(np.array([0.0])))[0])
        if not math.isclose(phi0, 1.0, rel_tol=1e-9):
            raise ValueError(f"relaxation phi(0) must be 1 (normalised E(t)/E(0)), got {phi0!r}")
        self.max_bytes = int(check_positive("max_bytes", max_bytes))
        self.horizon = None if horizon is None else check_positive("horizon", horizon)

    def relaxation(self, tau):
        return np.asarray(self._phi(np.asarray(tau, float)), float)

    def init_history(self, e0):
        return _KernelHistory(e0, capacity=1024)

    def copy_history(self, history):
        return history.copy()

    def commit(self, history, e_ref, e_new, d):
        t_new = history.times[history.count - 1] + d
        if history.count == history.times.size:
            self._grow(history)
        history.times[history.count] = t_new
        history.strains[history.count] = e_new
        history.count += 1
        if self.horizon is not None:
            self._drop_old(history)
        return history

    def _grow(self, history):
        new_cap = 2 * history.times.size
        nbytes = new_cap * (history.strains.shape[1] + 1) * 8
        if nbytes > self.max_bytes:
            raise MemoryError(f"kernel history would need {nbytes} bytes, above max_bytes="
                              f"{self.max_bytes}; use a Prony fit, a horizon, or raise max_bytes")
        times = np.zeros(new_cap)
        strains = np.zeros((new_cap, history.strains.shape[1]))
        times[:history.count] = history.times[:history.count]
        strains[:history.count] = history.strains[:history.count]
        history.times, history.strains = times, strains

    def _drop_old(self, history):
        now = history.times[history.count - 1]
        old = np.searchsorted(history.times[:history.count], now - self.horizon) - 1
        if old > 0:
            keep = history.count - old
            history.times[:keep] = history.times[old:history.count]
            history.strains[:keep] = history.strains[old:history.count]
            history.count = keep

    def stress(self, e, z, history, e_ref, d):
        n = history.count
        t = history.times[:n]
        now = t[-1] + d
        phi = self.relaxation(now - t)                     # phi(tau - tau_r), r = 0..R
        # Interval r = 0..R-1 between stored points, interval R from the last point to now.
        weights = np.empty(n)
        weights[:-1] = phi[1:] - phi[:-1]
        weights[-1] = 1.0 - phi[-1]
        s_hist = history.strains[:n]
        avg = np.empty_like(s_hist)
        avg[:-1] = 0.5 * (s_hist[1:] + s_hist[:-1])
        avg[-1] = 0.5 * (e + s_hist[-1])
        return self.k1sq * (e - weights @ avg)

    def affine_stress(self, history, e_ref, d):
        # the last interval contributes (1 - phi(d)) (e + e_R)/2: split off its e part
        n = history.count
        t = history.times[:n]
        phi = self.relaxation(t[-1] + d - t)
        w = np.empty(n)
        w[:-1] = phi[1:] - phi[:-1]
        w[-1] = 1.0 - phi[-1]
        s_hist = history.strains[:n]
        past = (0.5 * w[:-1]) @ (s_hist[1:] + s_hist[:-1]) + 0.5 * w[-1] * s_hist[-1]
        return self.k1sq * (1.0 - 0.5 * w[-1]), -self.k1sq * past

    def stored_energy(self, e, q):
        """Not defined for a general kernel (no finite internal state): nan."""
        return np.full_like(e, np.nan)

    def dissipation(self, e, q):
        return np.full_like(e, np.nan)


@dataclass(frozen=True)
class MaterialKind:
    """One entry of the material registry: the law's stable integer code, its name and builder.

    Attributes
    ----------
    code : int
        The FMU's ``material`` Integer and the code in case files; fixed once published and never
        reused, so reordering the registry cannot swap a law.
    name : str
        Name accepted by ``make_material``, the case files and the CLI.
    label : str
        A few words for tables and enumerations (``"three-parameter integral law"``).
    description : str
        One sentence for documentation and ``--help``.
    build : callable
        ``build(nd, scheme) -> Material`` from the nondimensional set and the hereditary rule.
    """

    code: int
    name: str
    label: str
    description: str
    build: Callable[[NondimensionalParameters, str], Material]


#: The material registry: every law the FMU, the case files and the CLI can name.
REGISTRY: tuple[MaterialKind, ...] = (
    MaterialKind(0, "elastic", "elastic",
                 "elastic string (sigma = E1 e)",
                 lambda nd, scheme: Elastic(nd.k1)),
    MaterialKind(1, "three-parameter", "three-parameter integral law",
                 "three-parameter (standard linear) solid as an integral (Boltzmann) law, its "
                 "hereditary integral updated by an exact O(1) recursion per step",
                 lambda nd, scheme: ThreeParameter(nd.k1, nd.k2, nd.k3, scheme=scheme)),
    MaterialKind(2, "three-parameter-differential", "three-parameter differential law",
                 "the same solid in differential (internal-variable) form",
                 lambda nd, scheme: ThreeParameterDifferential(nd.k1, nd.k2, nd.k3)),
)


def _check_registry(entries) -> None:
    codes = [k.code for k in entries]
    names = [k.name for k in entries]
    if len(set(codes)) != len(codes) or len(set(names)) != len(names):
        raise RuntimeError(f"material registry codes and names must be unique: {codes}, {names}")


_check_registry(REGISTRY)

#: Registry names accepted by make_material (in registry order).
MATERIALS = tuple(k.name for k in REGISTRY)


def material_kind(key) -> MaterialKind:
    """The registry entry for a name (str) or an integer code; ValueError naming the allowed ones."""
    return registry_entry(REGISTRY, key, "material kind")


def make_material(kind, nd: NondimensionalParameters, scheme: str = "linear") -> Material:
    """Build a registered law from the nondimensional set.

    Parameters
    ----------
    kind : str or int
        Registry name (``"elastic"``, ``"three-parameter"``, ``"three-parameter-differential"``)
        or its integer code (0, 1, 2; see ``REGISTRY``).
    nd : NondimensionalParameters
        k1, k2, k3.
    scheme : {"linear", "lee-rogers"}
        Hereditary step rule of the integral law (ignored by the others); "lee-rogers" is the
        paper's eq. 11, "linear" the more accurate product integration (default).
    """
    return material_kind(kind).build(nd, scheme)


def three_parameter_relaxation(k2: float, k3: float) -> Callable[[np.ndarray], np.ndarray]:
    """phi(tau) = (1 - k2) + k2 exp(-k3 tau) as a vectorised callable (for HereditaryKernel)."""
    k2 = check_finite("k2", k2)
    k3 = check_positive("k3", k3)
    return lambda tau: (1.0 - k2) + k2 * np.exp(-k3 * np.asarray(tau, float))
