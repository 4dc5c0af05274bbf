"""Time-varying excitation: transport speed c(tau), its derivative c'(tau) and tension ratio T(tau)/T0.

Every excitation answers ``at(tau) -> (c, dc, T_hat)`` in nondimensional units (docs/model.md section 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from .parameters import check_finite, check_nonnegative, check_positive


class Excitation:
    """Base class: speed, acceleration and tension ratio as functions of nondimensional time."""

    def at(self, tau: float) -> tuple[float, float, float]:
        """Return (c, dc/dtau, T/T0) at ``tau``."""
        raise NotImplementedError

    def period(self) -> float | None:
        """Period in tau if the excitation is periodic, else None (used by the stability tools)."""
        return None


@dataclass
class Constant(Excitation):
    """Constant speed ``c`` and tension ratio ``tension``."""

    c: float = 0.0
    tension: float = 1.0

    def __post_init__(self):
        self.c = check_finite("c", self.c)
        self.tension = check_positive("tension", self.tension)

    def at(self, tau):
        return self.c, 0.0, self.tension


@dataclass
class Harmonic(Excitation):
    """c = b0 + b1 sin(Omega0 tau) with exact c' = b1 Omega0 cos(Omega0 tau), and
    T/T0 = 1 + nu cos(Omega_f tau) (docs/model.md errata for eq. 16b and the tension term).

    Either part may be switched off by a zero amplitude.
    """

    b0: float = 0.0
    b1: float = 0.0
    Omega0: float = 0.0
    nu: float = 0.0
    Omega_f: float = 0.0

    def __post_init__(self):
        self.b0 = check_finite("b0", self.b0)
        self.b1 = check_finite("b1", self.b1)
        self.Omega0 = check_nonnegative("Omega0", self.Omega0)
        self.nu = check_finite("nu", self.nu)
        self.Omega_f = check_nonnegative("Omega_f", self.Omega_f)
        if abs(self.nu) >= 1.0:
            raise ValueError(f"nu must lie in (-1, 1) so that the tension stays positive, got {self.nu!r}")

    def at(self, tau):
        w0 = self.Omega0 * tau
        c = self.b0 + self.b1 * math.sin(w0)
        dc = self.b1 * self.Omega0 * math.cos(w0)
        T = 1.0 + self.nu * math.cos(self.Omega_f * tau)
        return c, dc, T

    def period(self):
        freqs = [w for w, a in ((self.Omega0, self.b1), (self.Omega_f, self.nu)) if a != 0.0 and w > 0.0]
        if not freqs:
            return None
        if len(freqs) == 2 and not math.isclose(freqs[0], freqs[1], rel_tol=1e-12):
            ratio = freqs[0] / freqs[1]
            for q in range(1, 65):
                p = round(ratio * q)
                if p > 0 and abs(ratio * q - p) < 1e-9 * q:
                    return 2.0 * math.pi * q / freqs[1]
            return None
        return 2.0 * math.pi / freqs[0]


def harmonic_speed(b0: float, b1: float, Omega0: float) -> Harmonic:
    """Speed b0 + b1 sin(Omega0 tau), constant tension."""
    return Harmonic(b0=b0, b1=b1, Omega0=Omega0)


def harmonic_tension(nu: float, Omega_f: float, c: float = 0.0) -> Harmonic:
    """Tension ratio 1 + nu cos(Omega_f tau) at constant speed c."""
    return Harmonic(b0=c, nu=nu, Omega_f=Omega_f)


@dataclass
class Function(Excitation):
    """User callables: ``speed(tau)``, ``acceleration(tau)`` (its derivative) and ``tension(tau)``."""

    speed: Callable[[float], float]
    acceleration: Callable[[float], float]
    tension: Callable[[float], float] = lambda tau: 1.0

    def at(self, tau):
        return float(self.speed(tau)), float(self.acceleration(tau)), float(self.tension(tau))


class Held(Excitation):
    """Inputs fed step by step from outside (docs/model.md section 8).

    On a step starting at ``tau_k`` the caller sets (c_k, a_k, T_k); within the step the speed is
    c_k + a_k (tau - tau_k), its derivative a_k, and the tension ratio T_k.
    """

    def __init__(self, c: float = 0.0, dc: float = 0.0, tension: float = 1.0, tau_k: float = 0.0):
        self.set(c, dc, tension, tau_k)

    def set(self, c: float, dc: float, tension: float, tau_k: float) -> None:
        """Hold new inputs from ``tau_k`` on."""
        self.c = check_finite("c", c)
        self.dc = check_finite("dc", dc)
        self.tension = check_positive("tension", tension)
        self.tau_k = check_finite("tau_k", tau_k)

    def at(self, tau):
        return self.c + self.dc * (tau - self.tau_k), self.dc, self.tension

    def get_state(self) -> tuple[float, float, float, float]:
        return (self.c, self.dc, self.tension, self.tau_k)

    def set_state(self, state) -> None:
        self.c, self.dc, self.tension, self.tau_k = (float(v) for v in state)


class Programme(Excitation):
    """Speed, acceleration and tension given in SI units by one callable of physical time.

    ``programme(t) -> (v [m/s], a [m/s2], T [N])`` at time ``t`` [s]; seen through ``physical``
    as at(tau) = (v / c2, a L / c2^2, T / T0) at t = tau L / c2 (docs/model.md section 1). The
    acceleration must be the derivative of the speed (the equations use both).
    """

    def __init__(self, physical, programme):
        if not callable(programme):
            raise ValueError(f"programme must be a callable t -> (speed, acceleration, tension), "
                             f"got {programme!r}")
        self.physical = physical
        self.programme = programme

    def at(self, tau):
        p = self.physical
        v, a, T = self.programme(p.t(tau))
        return p.speed_to_c(float(v)), p.acceleration_to_dc(float(a)), p.tension_ratio(float(T))
