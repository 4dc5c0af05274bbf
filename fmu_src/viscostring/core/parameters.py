"""Physical (SI) and nondimensional parameter sets of the travelling string, with validation.

Scaling (docs/model.md section 1): c2 = sqrt(T0/(rho A)), tau = c2 t / L, xi = x / L, V = w / L,
k1^2 = E1 A / T0, k2 = E1 / (E1 + E2), k3 = (E1 + E2) L / (eta2 c2).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from functools import cached_property

#: Largest mode count accepted; the solver is exercised up to 64 modes, this leaves headroom.
MAX_MODES = 256


def check_finite(name: str, value) -> float:
    """Return ``value`` as float, or raise ValueError naming ``name`` if it is not a finite real."""
    if type(value) is float and math.isfinite(value):    # fast path (per-step calls of the FMU)
        return value
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a finite real number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be a finite real number, got {value!r}")
    return value


def check_positive(name: str, value) -> float:
    """Return ``value`` as float; raise ValueError unless it is finite and > 0."""
    value = check_finite(name, value)
    if not value > 0.0:
        raise ValueError(f"{name} must be > 0 (allowed range (0, inf)), got {value!r}")
    return value


def check_nonnegative(name: str, value) -> float:
    """Return ``value`` as float; raise ValueError unless it is finite and >= 0."""
    value = check_finite(name, value)
    if not value >= 0.0:
        raise ValueError(f"{name} must be >= 0 (allowed range [0, inf)), got {value!r}")
    return value


def check_range(name: str, value, low: float, high: float, low_open=False, high_open=False) -> float:
    """Return ``value`` as float; raise ValueError unless it lies in the stated interval."""
    value = check_finite(name, value)
    ok_low = value > low if low_open else value >= low
    ok_high = value < high if high_open else value <= high
    if not (ok_low and ok_high):
        interval = f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
        raise ValueError(f"{name} must lie in {interval}, got {value!r}")
    return value


def check_mode_count(name: str, value) -> int:
    """Return ``value`` as int; raise ValueError unless it is an integer in [1, MAX_MODES]."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        if isinstance(value, numbers.Real) and float(value).is_integer():
            value = int(value)
        else:
            raise ValueError(f"{name} must be an integer in [1, {MAX_MODES}], got {value!r}")
    value = int(value)
    if not 1 <= value <= MAX_MODES:
        raise ValueError(f"{name} must be an integer in [1, {MAX_MODES}], got {value!r}")
    return value


def registry_entry(entries, key, what: str):
    """The entry of a registry (items with ``code`` and ``name``) named by ``key``: a name (str)
    or an integer code; ValueError naming ``what`` and the allowed codes and names."""
    for entry in entries:
        if (isinstance(key, str) and key == entry.name) or (
                not isinstance(key, (str, bool)) and isinstance(key, numbers.Integral) and key == entry.code):
            return entry
    allowed = ", ".join(f"{e.code} ({e.name})" for e in entries)
    raise ValueError(f"{what} must be one of {allowed}, got {key!r}")


@dataclass(frozen=True)
class NondimensionalParameters:
    """The paper's nondimensional material set.

    Parameters
    ----------
    k1 : float
        Wave-speed ratio sqrt(E1 A / T0), >= 0 (0 gives the linear string).
    k2 : float
        Relaxing fraction E1 / (E1 + E2), in (0, 1] (1 is the fluid-type material, E2 = 0).
    k3 : float
        Nondimensional relaxation rate (E1 + E2) L / (eta2 c2), > 0.
    """

    k1: float
    k2: float = 0.5
    k3: float = 1000.0

    def __post_init__(self):
        object.__setattr__(self, "k1", check_nonnegative("k1", self.k1))
        object.__setattr__(self, "k2", check_range("k2", self.k2, 0.0, 1.0, low_open=True))
        object.__setattr__(self, "k3", check_positive("k3", self.k3))


@dataclass(frozen=True)
class PhysicalParameters:
    """Physical (SI) parameters of one span with a three-parameter (standard linear solid) material.

    Parameters
    ----------
    L : float
        Span length [m], > 0.
    rho : float
        Density [kg/m3], > 0.
    A : float
        Cross-section area [m2], > 0.
    E1 : float
        Instantaneous (series) spring modulus [Pa], > 0.
    E2 : float
        Voigt-element spring modulus [Pa], >= 0 (0 is the fluid-type material).
    eta2 : float
        Voigt-element dashpot viscosity [Pa s], > 0.
    T0 : float
        Reference (steady) tension [N], > 0.
    """

    L: float
    rho: float
    A: float
    E1: float
    E2: float
    eta2: float
    T0: float

    def __post_init__(self):
        for name in ("L", "rho", "A", "E1", "eta2", "T0"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))
        object.__setattr__(self, "E2", check_nonnegative("E2", self.E2))

    # the scales are computed once per parameter set (the instance is immutable): the input
    # conversions below run at every co-simulation step
    @cached_property
    def mass_per_length(self) -> float:
        """rho A [kg/m]."""
        return self.rho * self.A

    @cached_property
    def wave_speed(self) -> float:
        """c2 = sqrt(T0 / (rho A)) [m/s]."""
        return math.sqrt(self.T0 / (self.rho * self.A))

    @cached_property
    def time_scale(self) -> float:
        """L / c2 [s]: one unit of nondimensional time tau."""
        return self.L / self.wave_speed

    def to_nondimensional(self) -> NondimensionalParameters:
        """Return (k1, k2, k3) as in docs/model.md section 1."""
        k1 = math.sqrt(self.E1 * self.A / self.T0)
        k2 = self.E1 / (self.E1 + self.E2)
        k3 = (self.E1 + self.E2) * self.L / (self.eta2 * self.wave_speed)
        return NondimensionalParameters(k1, k2, k3)

    @classmethod
    def from_nondimensional(cls, nd: NondimensionalParameters, L: float, rho: float, A: float,
                            T0: float) -> "PhysicalParameters":
        """Physical set with the given geometry, density and tension that has the material ``nd``.

        Requires k1 > 0 (a zero modulus has no physical three-parameter material).
        """
        if not nd.k1 > 0.0:
            raise ValueError(f"k1 must be > 0 to build a physical material, got {nd.k1!r}")
        L, rho, A, T0 = (check_positive(n, v) for n, v in (("L", L), ("rho", rho), ("A", A), ("T0", T0)))
        E1 = nd.k1 ** 2 * T0 / A
        E2 = E1 * (1.0 - nd.k2) / nd.k2
        c2 = math.sqrt(T0 / (rho * A))
        eta2 = (E1 + E2) * L / (nd.k3 * c2)
        return cls(L=L, rho=rho, A=A, E1=E1, E2=E2, eta2=eta2, T0=T0)

    # Conversions of the time-varying inputs (docs/model.md section 1 and 8).
    def speed_to_c(self, v: float) -> float:
        """Nondimensional transport speed c = v / c2."""
        return v / self.wave_speed

    def acceleration_to_dc(self, a: float) -> float:
        """Nondimensional acceleration dc/dtau = a L / c2^2."""
        return a * self.L / self.wave_speed ** 2

    def tension_ratio(self, T: float) -> float:
        """T / T0."""
        return T / self.T0

    def tau(self, t: float) -> float:
        """Nondimensional time of physical time t [s]."""
        return t / self.time_scale

    def t(self, tau: float) -> float:
        """Physical time [s] of nondimensional time tau."""
        return tau * self.time_scale


#: The paper's Fig. 4 case: k1 = 20, k2 = 0.5, k3 = 1000.
FIG4 = NondimensionalParameters(k1=20.0, k2=0.5, k3=1000.0)


def fig4_physical(L: float = 1.0, rho: float = 7860.0, E1: float = 3.0e10, E2: float = 3.0e10,
                  T0: float = 100.0, k1: float = 20.0, k3: float = 1000.0) -> PhysicalParameters:
    """Physical set reproducing the Fig. 4 case: A from k1, eta2 from k3 (E1 = E2 gives k2 = 0.5)."""
    A = k1 ** 2 * T0 / E1
    c2 = math.sqrt(T0 / (rho * A))
    eta2 = (E1 + E2) * L / (k3 * c2)
    return PhysicalParameters(L=L, rho=rho, A=A, E1=E1, E2=E2, eta2=eta2, T0=T0)
