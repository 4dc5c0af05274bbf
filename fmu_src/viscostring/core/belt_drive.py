"""Rotational belt-drive model: crank with firing-order speed fluctuation, alternator, two Kelvin spans.

The drive of docs/belt_drive.md (SI units throughout):

    theta1'  = Omega_e (1 + eps sin(k Omega_e t)),  Omega_e = 2 pi rpm / 60,  eps = eps_idle (rpm_idle/rpm)^2
    d        = r1 theta1 - r2 theta2                       (belt fed into the tight span)
    T_tight  = T_pre + k_t (d + beta d'),                  k_t = EA / L_t
    T_slack  = T_pre - k_s (d + beta d'),                  k_s = 1 / (L_s / EA + 1 / k_tens)
    I2 theta2'' = r2 (T_tight + dT_tight - T_slack - dT_slack) - M2 - c_alt theta2'
    v        = (r1 theta1' + r2 theta2') / 2,  a = v'    (the same for both spans)

dT_tight, dT_slack are the spans' own dynamic tensions (the stretch from transverse vibration), fed
back in a two-way coupled run and zero otherwise. The state is (d, omega2 = theta2'); the crank is
prescribed, so the angles themselves are never needed.

The equations are linear with a harmonic forcing, so with zero feedback the drive has an exact
periodic steady state (:class:`PeriodicSteadyState`). It serves as the default initial state (no
start-up transient), as the exact drive in the monolithic check of the co-simulation, and as the
source of the mean span tension and the tension-fluctuation amplitude that the linear resonance
prediction needs (:func:`parametric_resonance_rpm`, :func:`parametric_band`).

Pure numpy/scipy: no FMI, no files.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass, fields, replace

import numpy as np
from scipy.optimize import brentq

from .parameters import check_finite, check_nonnegative, check_positive, check_range

#: Default internal RK4 step of the drive [s]. The fastest drive motion is the order-k forcing,
#: k Omega_e <= 2 * 2 pi * 6000/60 = 1257 rad/s at the top of the speed range; with h = 5e-5 s
#: omega h = 0.063 and the RK4 phase error per period is (omega h)^4 / 120 * 2 pi ~ 1e-6.
DEFAULT_MAX_STEP = 5.0e-5

#: Relative slack in comparisons of floating-point time instants (communication points).
TIME_EPS = 1.0e-12


class BeltSlackError(ValueError):
    """A span tension dropped to zero or below: the taut-belt (Kelvin spring) model does not apply."""


@dataclass(frozen=True)
class DriveParameters:
    """Parameters of the two-pulley drive with a slack-side tensioner (SI units).

    Defaults are the typical values of docs/belt_drive.md (6-rib ribbed belt, front-end accessory drive).

    Parameters
    ----------
    rpm : float
        Mean engine (crank) speed [1/min], > 0.
    r1 : float
        Crank pulley radius [m], > 0.
    r2 : float
        Alternator pulley radius [m], > 0.
    I2 : float
        Alternator rotor + pulley inertia [kg m2], > 0.
    M2 : float
        Alternator load torque [N m] (finite; negative would be a motoring alternator).
    c_alt : float
        Alternator viscous loss [N m s/rad], >= 0.
    EA : float
        Belt longitudinal stiffness [N], > 0.
    L_t, L_s : float
        Tight and slack span lengths [m], > 0.
    T_pre : float
        Installation (pre-)tension [N], > 0.
    k_tens : float
        Tensioner stiffness [N/m], > 0 (in series with the slack span).
    beta : float
        Kelvin damping ratio of the belt [s], >= 0 (tension term k (d + beta d')).
    order : float
        Dominant firing order k of the crank speed fluctuation, > 0 (2 for an inline four).
    eps_idle : float
        Relative crank speed fluctuation at idle, in [0, 1).
    rpm_idle : float
        Idle speed [1/min], > 0; eps = eps_idle (rpm_idle / rpm)^2.
    """

    rpm: float = 3000.0
    r1: float = 0.075
    r2: float = 0.030
    I2: float = 3.0e-3
    M2: float = 4.0
    c_alt: float = 0.0
    EA: float = 1.2e5
    L_t: float = 0.30
    L_s: float = 0.25
    T_pre: float = 400.0
    k_tens: float = 2.0e4
    beta: float = 2.0e-4
    order: float = 2.0
    eps_idle: float = 0.03
    rpm_idle: float = 800.0

    def __post_init__(self):
        for name in ("rpm", "r1", "r2", "I2", "EA", "L_t", "L_s", "T_pre", "k_tens", "order",
                     "rpm_idle"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))
        object.__setattr__(self, "M2", check_finite("M2", self.M2))
        for name in ("c_alt", "beta"):
            object.__setattr__(self, name, check_nonnegative(name, getattr(self, name)))
        object.__setattr__(self, "eps_idle", check_range("eps_idle", self.eps_idle, 0.0, 1.0,
                                                         high_open=True))
        if not self.eps < 1.0:
            raise ValueError(f"the crank speed fluctuation eps = eps_idle (rpm_idle/rpm)^2 = {self.eps:g} "
                             f"must be < 1 (crank speed stays positive); got rpm={self.rpm!r}, "
                             f"eps_idle={self.eps_idle!r}, rpm_idle={self.rpm_idle!r}")

    def with_(self, **changes) -> "DriveParameters":
        """Copy with some fields changed (validated again)."""
        return replace(self, **changes)

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    @property
    def omega_e(self) -> float:
        """Mean crank speed Omega_e = 2 pi rpm / 60 [rad/s]."""
        return 2.0 * math.pi * self.rpm / 60.0

    @property
    def eps(self) -> float:
        """Relative crank speed fluctuation eps_idle (rpm_idle / rpm)^2 [-]."""
        return self.eps_idle * (self.rpm_idle / self.rpm) ** 2

    @property
    def excitation_frequency(self) -> float:
        """Order-k excitation angular frequency k Omega_e [rad/s]."""
        return self.order * self.omega_e

    @property
    def belt_speed(self) -> float:
        """Mean belt speed r1 Omega_e [m/s]."""
        return self.r1 * self.omega_e

    @property
    def k_tight(self) -> float:
        """Tight-span longitudinal stiffness EA / L_t [N/m]."""
        return self.EA / self.L_t

    @property
    def k_slack(self) -> float:
        """Slack span in series with the tensioner, 1 / (L_s/EA + 1/k_tens) [N/m]."""
        return 1.0 / (self.L_s / self.EA + 1.0 / self.k_tens)

    @property
    def rotational_frequency(self) -> float:
        """Undamped natural frequency of the alternator on the belt, r2 sqrt((k_t + k_s) / I2) [rad/s]."""
        return self.r2 * math.sqrt((self.k_tight + self.k_slack) / self.I2)


@dataclass(frozen=True)
class DriveOutputs:
    """Drive signals at one instant (SI).

    ``speed`` and ``acceleration`` are the common span transport speed [m/s] and its derivative
    [m/s2]; ``tension_tight`` / ``tension_slack`` [N] the quasi-static span tensions (without the
    spans' own dynamic tension); ``stretch`` d [m]; ``crank_speed`` / ``alternator_speed`` [rad/s].
    """

    speed: float
    acceleration: float
    tension_tight: float
    tension_slack: float
    stretch: float
    crank_speed: float
    alternator_speed: float


def crank_kinematics(p: DriveParameters, t):
    """Crank speed theta1' [rad/s] and acceleration theta1'' [rad/s2] at time(s) ``t`` [s]."""
    w = p.excitation_frequency
    s = np.sin(w * t) if isinstance(t, np.ndarray) else math.sin(w * t)
    c = np.cos(w * t) if isinstance(t, np.ndarray) else math.cos(w * t)
    return p.omega_e * (1.0 + p.eps * s), p.omega_e * p.eps * w * c


class BeltDrive:
    """Time stepper of the drive (fixed-step RK4 on (d, omega2), sub-stepped to each target time).

    Parameters
    ----------
    params : DriveParameters
    t0 : float
        Start time [s].
    state : tuple(float, float), optional
        Initial (d [m], omega2 [rad/s]); default: the periodic steady state at ``t0``.
    max_step : float
        Largest internal RK4 step [s], > 0 (see :data:`DEFAULT_MAX_STEP`).

    Notes
    -----
    The span feedback (dynamic tensions) set by :meth:`set_feedback` is held constant until changed,
    as a co-simulation input over a communication step. Tensions are checked after every internal
    step; a tension <= 0 raises :class:`BeltSlackError`.
    """

    def __init__(self, params: DriveParameters, t0: float = 0.0, state=None,
                 max_step: float = DEFAULT_MAX_STEP):
        self.p = params
        self.max_step = check_positive("max_step", max_step)
        self.t = check_finite("t0", t0)
        if state is None:
            state = PeriodicSteadyState(params).state(self.t)
        self.d, self.omega2 = (check_finite(n, v) for n, v in zip(("d0", "omega2_0"), state))
        self.dT_tight = 0.0
        self.dT_slack = 0.0
        k_sum = params.k_tight + params.k_slack
        # Constants of the right-hand side, folded once.
        self._w = params.excitation_frequency
        self._V = params.r1 * params.omega_e
        self._V_eps = self._V * params.eps
        self._K_r2_I2 = params.r2 * k_sum / params.I2
        self._r2_I2 = params.r2 / params.I2
        self._M2_I2 = params.M2 / params.I2
        self._c_I2 = params.c_alt / params.I2
        self.check_tensions()

    # -- state -------------------------------------------------------------------------------
    def set_feedback(self, dT_tight: float, dT_slack: float) -> None:
        """Hold the spans' dynamic tensions [N] from now on."""
        self.dT_tight = check_finite("dT_tight", dT_tight)
        self.dT_slack = check_finite("dT_slack", dT_slack)

    def get_state(self) -> tuple[float, ...]:
        return (self.t, self.d, self.omega2, self.dT_tight, self.dT_slack)

    def set_state(self, state) -> None:
        self.t, self.d, self.omega2, self.dT_tight, self.dT_slack = (float(v) for v in state)

    # -- equations ---------------------------------------------------------------------------
    def _rates(self, t: float, d: float, omega2: float):
        """(d', omega2') and the crank surface speed/acceleration at (t, d, omega2)."""
        p = self.p
        ph = self._w * t
        s1 = self._V + self._V_eps * math.sin(ph)           # crank surface speed r1 theta1'
        a1 = self._V_eps * self._w * math.cos(ph)           # its derivative
        dd = s1 - p.r2 * omega2
        domega2 = (self._K_r2_I2 * (d + p.beta * dd) + self._r2_I2 * (self.dT_tight - self.dT_slack)
                   - self._M2_I2 - self._c_I2 * omega2)
        return dd, domega2, s1, a1

    def outputs(self) -> DriveOutputs:
        """Drive signals at the current time."""
        p = self.p
        dd, domega2, s1, a1 = self._rates(self.t, self.d, self.omega2)
        stretch_term = self.d + p.beta * dd
        return DriveOutputs(
            speed=0.5 * (s1 + p.r2 * self.omega2),
            acceleration=0.5 * (a1 + p.r2 * domega2),
            tension_tight=p.T_pre + p.k_tight * stretch_term,
            tension_slack=p.T_pre - p.k_slack * stretch_term,
            stretch=self.d,
            crank_speed=s1 / p.r1,
            alternator_speed=self.omega2,
        )

    def check_tensions(self) -> None:
        """Raise BeltSlackError if a span tension is <= 0 at the current time."""
        out = self.outputs()
        for span, T in (("tight", out.tension_tight), ("slack", out.tension_slack)):
            if not T > 0.0:
                raise BeltSlackError(
                    f"{span} span tension {T:.4g} N <= 0 at t={self.t:.6g} s (rpm={self.p.rpm:g}): "
                    f"the belt goes slack and the taut Kelvin-belt drive model does not apply")

    # -- stepping ----------------------------------------------------------------------------
    def advance_to(self, t_end: float) -> None:
        """Integrate to ``t_end`` (>= current time) with RK4 steps of at most ``max_step``."""
        t_end = check_finite("t_end", t_end)
        span = t_end - self.t
        if span < -TIME_EPS * max(1.0, abs(t_end)):
            raise ValueError(f"t_end must be >= the current time {self.t!r}, got {t_end!r}")
        if span <= 0.0:
            return
        n = max(1, math.ceil(span / self.max_step * (1.0 - TIME_EPS)))
        h = span / n
        t0 = self.t
        for i in range(n):
            self._rk4(t0 + i * h, h)
            self.t = t0 + (i + 1) * h
            self.check_tensions()
        self.t = t_end

    def _rk4(self, t: float, h: float) -> None:
        d, w = self.d, self.omega2
        k1d, k1w, _, _ = self._rates(t, d, w)
        k2d, k2w, _, _ = self._rates(t + 0.5 * h, d + 0.5 * h * k1d, w + 0.5 * h * k1w)
        k3d, k3w, _, _ = self._rates(t + 0.5 * h, d + 0.5 * h * k2d, w + 0.5 * h * k2w)
        k4d, k4w, _, _ = self._rates(t + h, d + h * k3d, w + h * k3w)
        self.d = d + h / 6.0 * (k1d + 2.0 * k2d + 2.0 * k3d + k4d)
        self.omega2 = w + h / 6.0 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w)


class PeriodicSteadyState:
    """Exact periodic solution of the drive without span feedback.

    With s(t) = r1 theta1' = V (1 + eps sin(w t)) (V = r1 Omega_e, w = k Omega_e), u = r2 omega2,
    m = I2 / r2^2, cv = c_alt / r2^2, K = k_t + k_s, the drive reads d' = s - u,
    m u' = K (d + beta (s - u)) - M2 / r2 - cv u. The mean part is u = V, d = (M2/r2 + cv V) / K;
    the harmonic part (complex amplitudes of e^{i w t}, s~ = -i V eps) is
    u~ = Z s~ / (i w m + Z + cv), d~ = (s~ - u~) / (i w), Z = K / (i w) + K beta.
    """

    def __init__(self, params: DriveParameters):
        p = self.p = params
        V = p.belt_speed
        w = p.excitation_frequency
        m = p.I2 / p.r2 ** 2
        cv = p.c_alt / p.r2 ** 2
        K = p.k_tight + p.k_slack
        self.d_mean = (p.M2 / p.r2 + cv * V) / K
        s_amp = -1j * V * p.eps
        Z = K / (1j * w) + K * p.beta
        self.u_amp = Z * s_amp / (1j * w * m + Z + cv)
        self.d_amp = (s_amp - self.u_amp) / (1j * w)
        self.s_amp = s_amp
        self.omega = w

    def _phasor(self, t):
        return np.exp(1j * self.omega * np.asarray(t, float))

    def state(self, t: float) -> tuple[float, float]:
        """(d [m], omega2 [rad/s]) at time t."""
        e = cmath.exp(1j * self.omega * t)
        d = self.d_mean + (self.d_amp * e).real
        u = self.p.belt_speed + (self.u_amp * e).real
        return d, u / self.p.r2

    def signals(self, t) -> dict[str, np.ndarray]:
        """speed, acceleration, tension_tight, tension_slack, stretch at time(s) t (arrays)."""
        p = self.p
        e = self._phasor(t)
        iw = 1j * self.omega
        s = p.belt_speed + (self.s_amp * e).real
        u = p.belt_speed + (self.u_amp * e).real
        stretch_term = self.d_mean + ((self.d_amp + p.beta * iw * self.d_amp) * e).real
        return {
            "speed": 0.5 * (s + u),
            "acceleration": (0.5 * iw * (self.s_amp + self.u_amp) * e).real,
            "tension_tight": p.T_pre + p.k_tight * stretch_term,
            "tension_slack": p.T_pre - p.k_slack * stretch_term,
            "stretch": self.d_mean + (self.d_amp * e).real,
        }

    def at(self, t: float) -> tuple[float, float, float, float]:
        """(speed [m/s], acceleration [m/s2], tension_tight [N], tension_slack [N]) at scalar t
        (the fast path of :meth:`signals` for per-stage evaluation)."""
        p = self.p
        e = cmath.exp(1j * self.omega * t)
        iw = 1j * self.omega
        su = (self.s_amp + self.u_amp) * e
        stretch_term = self.d_mean + (self.stretch_amplitude * e).real
        return (p.belt_speed + 0.5 * su.real, (0.5 * iw * su).real,
                p.T_pre + p.k_tight * stretch_term, p.T_pre - p.k_slack * stretch_term)

    # -- summary numbers used by the resonance prediction -------------------------------------
    @property
    def stretch_amplitude(self) -> complex:
        """Complex amplitude of d + beta d' (multiplies k_t for the tight, -k_s for the slack span)."""
        return self.d_amp * (1.0 + self.p.beta * 1j * self.omega)

    def mean_tension(self, span: str) -> float:
        """Mean tension of ``span`` ('tight' or 'slack') [N]."""
        p = self.p
        k = _span_stiffness(p, span)
        return p.T_pre + k * self.d_mean

    def tension_amplitude(self, span: str) -> float:
        """Amplitude of the tension fluctuation of ``span`` [N]."""
        return abs(_span_stiffness(self.p, span) * self.stretch_amplitude)

    def speed_amplitude(self) -> float:
        """Amplitude of the span speed fluctuation [m/s]."""
        return abs(0.5 * (self.s_amp + self.u_amp))

    def min_tension(self, span: str) -> float:
        """Smallest tension of ``span`` over a period [N] (<= 0 means the belt goes slack)."""
        return self.mean_tension(span) - self.tension_amplitude(span)


def _span_stiffness(p: DriveParameters, span: str) -> float:
    """Signed stiffness of T - T_pre in (d + beta d'): +k_t (tight), -k_s (slack)."""
    if span == "tight":
        return p.k_tight
    if span == "slack":
        return -p.k_slack
    raise ValueError(f"span must be 'tight' or 'slack', got {span!r}")


def span_length(p: DriveParameters, span: str) -> float:
    """Length of ``span`` [m]."""
    _span_stiffness(p, span)
    return p.L_t if span == "tight" else p.L_s


# -- linear resonance prediction ---------------------------------------------------------------
def parametric_detuning(p: DriveParameters, span: str, rho_A: float, n: int = 1) -> float:
    """Omega - 2 n pi (1 - c^2) in nondimensional units of ``span`` at the drive's speed.

    Uses the mean tension T_m of the span (c2 = sqrt(T_m / rho_A), tau = c2 t / L), the mean belt
    speed (c = V / c2) and the order frequency Omega = k Omega_e L / c2. Zero at the centre of the
    principal parametric resonance of mode n (docs/model.md 7.5: order frequency = 2 f_n (1 - c^2)).
    """
    rho_A = check_positive("rho_A", rho_A)
    L = span_length(p, span)
    c2 = math.sqrt(PeriodicSteadyState(p).mean_tension(span) / rho_A)
    c = p.belt_speed / c2
    Omega = p.excitation_frequency * L / c2
    return Omega - 2.0 * n * math.pi * (1.0 - c * c)


def parametric_resonance_rpm(p: DriveParameters, span: str, rho_A: float, n: int = 1,
                             rpm_range: tuple[float, float] = (100.0, 20000.0)) -> float:
    """Engine speed [1/min] at which the order frequency equals 2 f_n (1 - c^2) for ``span``.

    ``p.rpm`` is ignored (it is the unknown). The span tension is the drive's mean tension at that
    speed (independent of speed unless c_alt > 0). Raises ValueError if there is no root in
    ``rpm_range`` (e.g. the span would be supercritical first).
    """
    lo, hi = rpm_range
    base = p.with_(eps_idle=0.0)  # eps has no effect on the centre; 0 avoids eps < 1 limits

    def g(rpm):
        return parametric_detuning(base.with_(rpm=rpm), span, rho_A, n)

    if not g(lo) * g(hi) < 0.0:
        raise ValueError(f"no principal parametric resonance of {span} span mode {n} for rpm in "
                         f"{rpm_range} (detuning {g(lo):.3g} .. {g(hi):.3g})")
    return brentq(g, lo, hi, xtol=1e-6)


def tension_fluctuation_ratio(p: DriveParameters, span: str) -> float:
    """nu = tension amplitude / mean tension of ``span`` (the T^ = 1 + nu cos(...) of docs/model.md)."""
    pss = PeriodicSteadyState(p)
    return pss.tension_amplitude(span) / pss.mean_tension(span)


def parametric_band(p: DriveParameters, span: str, rho_A: float, n: int = 1,
                    rpm_range: tuple[float, float] = (100.0, 20000.0)) -> tuple[float, float, float]:
    """(rpm_low, rpm_centre, rpm_high) of the principal parametric instability of mode ``n``.

    Linear theory for the tension fluctuation alone (docs/model.md 7.5): unstable where
    |Omega - 2 n pi (1 - c^2)| < nu |sin(n pi c)| / (2 c), with nu, c evaluated at each speed. The
    drive's speed fluctuation also excites the span; it is small here (b1 ~ 1e-4 ... 1e-3) and is
    left out of this estimate, so the simulated band may be slightly wider.
    """
    centre = parametric_resonance_rpm(p, span, rho_A, n, rpm_range)

    def edge(sign):
        def h(rpm):
            q = p.with_(rpm=rpm)
            c = q.belt_speed / math.sqrt(PeriodicSteadyState(q).mean_tension(span) / rho_A)
            half = tension_fluctuation_ratio(q, span) * abs(math.sin(n * math.pi * c)) / (2.0 * c)
            return parametric_detuning(q, span, rho_A, n) - sign * half
        step = 0.2 * centre
        a, b = (centre, centre + step) if sign > 0 else (centre - step, centre)
        return brentq(h, a, b, xtol=1e-6)

    return edge(-1.0), centre, edge(+1.0)
