"""Material-frame hereditary law: the internal variables of Prony-type laws travel with the particles.

In the material frame each exponential term of a Prony law (three-parameter and Prony integral
laws, their differential forms) has an internal-variable field z(x, tau) on the span obeying

    z_tau + c(tau) z_x = lam (e - z),   z(0, tau) = z_in (the material enters relaxed),

instead of the paper's z_tau = lam (e - z) at a fixed point (docs/material_frame.md derives it from
the Boltzmann integral along the particle paths). The field is not a polynomial (it has an inflow
layer of width c / lam), but the Galerkin force needs only its cosine moments up to the strain's
degree K = 2N, and those obey a closed, exact system (the weak form):

    d/dtau (Mz_k + i Sz_k) = -(lam - i c k pi)(Mz_k + i Sz_k) + lam int e (cos + i sin)(k pi x) dx
                             - c ((-1)^k z(1) - z_in),

with Mz_k = int z cos(k pi x) dx, Sz_k = int z sin(k pi x) dx. The inflow layer is carried exactly by
the flux term c z_in; the only other unknown is the outflow trace z(1, tau). It comes from the
"extended" field z_ext (the same equation on the whole line with the strain's cosine polynomial,
exactly a trigonometric polynomial of degree K whose coefficients A_k + i B_k rotate and relax)
plus the decayed inflow mismatch z_in - z_ext(0) carried by the particle now leaving the span,
read from a record of past inflow values (a delay line, empty when lam / c_max > AGE_CUTOFF).
One scalar Z2 = int z^2 dx per term completes the energy. So the discretisation is exact in x;
only time is discretised: the exponential recursion of the integral laws on the rotating moments
(integral laws, both step rules, second order) or RK4 / ETDRK4 on the moments (differential laws,
fourth order). At c = 0 the moments are those of the spatial-frame z and the force is the same to
rounding.

The classes here plug into the unmodified ``Stepper`` and ``simulate``: ``MaterialFrameModel`` is
a ``StringModel`` whose ``material`` is a ``MaterialFrameLaw`` adapter. Prototype limits (to be
lifted by the wiring, see docs/material_frame.md): the history starts at the first right-hand-side
call (tau0 is taken from it), the adaptive method does not estimate the error of the hereditary
memory, and the state has no byte codec in ``StepperState`` yet (``FrameHistory.to_arrays``).
"""

from __future__ import annotations

import math

import numpy as np

from .excitation import Excitation
from .materials import Material, Prony, PronyDifferential
from .model import StringModel
from .parameters import check_finite

FRAMES = ("spatial", "material")

#: lam * age above which exp(-lam * age) < 4.3e-18, below the rounding of any O(1) quantity: the
#: inflow record older than that is dropped and its contribution to the outflow trace is zero.
AGE_CUTOFF = 40.0
#: |x| below which phi1(x) = (1 - e^-x)/x and phi2(x) = (x - 1 + e^-x)/x^2 use their Taylor series
#: (9 terms: truncation below 3e-16 there; the closed forms lose at most eps/|x| = 2e-15 above).
_PHI_SERIES = 0.1
_PHI_TERMS = 9
#: Newton iterations inverting the cubic Hermite sigma(tau) on one record interval (quadratic
#: convergence from the linear guess; the cubic deviates from linear by O(c' d^2)).
_NEWTON_ITERATIONS = 4


def phi12(x):
    """phi1(x) = (1 - e^-x)/x and phi2(x) = (x - 1 + e^-x)/x^2 for real or complex arrays ``x``.

    They are the exponential-integrator weights of the integral laws' step rules: a step d of
    q' = -mu q + S(t) with S linear in t gives q(d) = e^-x q(0) + d (phi1 - phi2) S(0) + d phi2 S(d),
    x = mu d; with S held at its mean, d phi1 (S(0) + S(d)) / 2 (the Lee-Rogers rule).
    """
    x = np.asarray(x)
    phi1 = np.empty_like(x)
    phi2 = np.empty_like(x)
    small = np.abs(x) < _PHI_SERIES
    big = ~small
    xl = x[big]
    em1 = np.expm1(-xl)
    phi1[big] = -em1 / xl
    phi2[big] = (xl + em1) / (xl * xl)
    if small.any():
        xs = -x[small]
        s1 = np.full_like(xs, 1.0 / math.factorial(_PHI_TERMS))
        s2 = np.full_like(xs, 1.0 / math.factorial(_PHI_TERMS + 1))
        for n in range(_PHI_TERMS - 1, 0, -1):          # Horner: sum_n (-x)^(n-1) / n!, / (n+1)!
            s1 = s1 * xs + 1.0 / math.factorial(n)
            s2 = s2 * xs + 1.0 / math.factorial(n + 1)
        phi1[small] = s1
        phi2[small] = s2
    return phi1, phi2


def advected_distance(excitation: Excitation, tau: float, theta: float) -> float:
    """int_tau^(tau+theta) c(r) dr by the Hermite rule theta (c0 + c1)/2 + theta^2 (c0' - c1')/12
    (exact for a cubic speed, so for the held inputs of a co-simulation step; O(theta^5) else)."""
    if theta == 0.0:
        return 0.0
    c0, dc0, _ = excitation.at(tau)
    c1, dc1, _ = excitation.at(tau + theta)
    return 0.5 * theta * (c0 + c1) + theta * theta * (dc0 - dc1) / 12.0


def check_speed(c: float, tau: float) -> float:
    """The material frame carries the material from x = 0 to x = 1: c must be >= 0."""
    if not c >= 0.0:
        raise ValueError(f"the material frame needs a transport speed c >= 0 (allowed range "
                         f"[0, 1)), got c={c!r} at tau={tau!r}")
    return c


class StrainSpectrum:
    """Cosine coefficients of the Galerkin strain and the moment operators on [0, 1].

    The strain e = sum_k ehat_k cos(k pi x) has degree K = 2N (local strain, from its values on the
    basis nodes, exactly) or K = 0 (span-averaged strain, e = e_bar).

    Attributes
    ----------
    k_max : int
        K.
    nu : ndarray, shape (K+1,)
        int cos^2(k pi x) dx: 1 for k = 0, 1/2 else (moments of e are nu * ehat).
    sine_moments : ndarray, shape (K+1, K+1)
        H[k, j] = int cos(j pi x) sin(k pi x) dx = k (1 - (-1)^(j+k)) / (pi (k^2 - j^2)).
    signs, kpi : ndarray, shape (K+1,)
        (-1)^k and k pi.
    """

    def __init__(self, basis=None):
        self.local = basis is not None
        K = 2 * basis.n_modes if self.local else 0
        self.k_max = K
        k = np.arange(K + 1)
        self.kpi = k * np.pi
        self.signs = np.where(k % 2 == 0, 1.0, -1.0)
        self.nu = np.where(k == 0, 1.0, 0.5)
        kk, jj = np.meshgrid(k.astype(float), k.astype(float), indexing="ij")
        odd = (k[:, None] + k[None, :]) % 2 == 1
        with np.errstate(divide="ignore", invalid="ignore"):
            self.sine_moments = np.where(odd, 2.0 * kk / (np.pi * (kk * kk - jj * jj)), 0.0)
        if self.local:
            cos_xk = np.cos(np.outer(basis.x, self.kpi))                # (M+1, K+1)
            # trapezoid moments are exact: e cos(k pi x) has degree <= 4N < 2M
            self._forward = (cos_xk * basis.weights[:, None]).T / self.nu[:, None]
            self._inverse = cos_xk / self.nu[None, :]                   # moments -> L2 projection
            self._weights = basis.weights

    def coefficients(self, e: np.ndarray) -> np.ndarray:
        """ehat (K+1,) from the strain at the nodes (local) or [e_bar] (averaged)."""
        return self._forward @ e if self.local else np.asarray(e, float).reshape(1)

    def projection(self, moments: np.ndarray) -> np.ndarray:
        """Nodal values of the L2 projection of z on the cosines of degree <= K, shape (..., M+1),
        from its moments (..., K+1): int z phi = int zhat phi for every Galerkin integrand phi."""
        return moments @ self._inverse.T

    def mean_square(self, e: np.ndarray) -> float:
        """int e^2 dx (exact on the nodes: degree 4N)."""
        return float(self._weights @ (e * e)) if self.local else float(e[0] ** 2)


class InflowRecord:
    """Past inflow data for the outflow trace of the internal variables (a delay line).

    At each step end it stores tau_r, the advected distance sigma_r = int_0^tau_r c, the speed c_r,
    and per exponential term the inflow mismatch Y = z_in - z_ext(0, tau_r) and its rate dY/dtau.
    The particle leaving the span at time tau entered at t_e with sigma(t_e) = sigma(tau) - 1 and
    carries exp(-lam (tau - t_e)) Y(t_e); both sigma and Y are cubic Hermite interpolants in time,
    so the trace is fourth-order accurate in the record spacing.
    """

    def __init__(self, n_terms: int, capacity: int = 64):
        self.n_terms = n_terms
        self.t = np.empty(capacity)
        self.s = np.empty(capacity)
        self.c = np.empty(capacity)
        self.Y = np.empty((capacity, n_terms))
        self.dY = np.empty((capacity, n_terms))
        self.start = 0
        self.end = 0

    def __len__(self) -> int:
        return self.end - self.start

    @property
    def last_time(self) -> float | None:
        return float(self.t[self.end - 1]) if self.end > self.start else None

    def append(self, t, s, c, Y, dY) -> None:
        """Add the record of the step end ``t``."""
        if self.end == self.t.size:
            self._compact()
        i = self.end
        self.t[i], self.s[i], self.c[i] = t, s, c
        self.Y[i] = Y
        self.dY[i] = dY
        self.end += 1

    def _compact(self) -> None:
        n = len(self)
        cap = max(64, 2 * n) if n > self.t.size // 2 else self.t.size
        for name in ("t", "s", "c", "Y", "dY"):
            old = getattr(self, name)
            new = np.empty((cap,) + old.shape[1:])
            new[:n] = old[self.start:self.end]
            setattr(self, name, new)
        self.start, self.end = 0, n

    def prune(self, tau: float, sigma: float, lam_min: float) -> None:
        """Drop records no future trace can need: before the interval holding sigma - 1 (the
        entry point of the particle leaving now; it only moves forward) or older than
        AGE_CUTOFF / lam_min. Two records always stay."""
        t, s = self.t[self.start:self.end], self.s[self.start:self.end]
        keep_s = int(np.searchsorted(s, sigma - 1.0, side="right")) - 1
        keep_t = int(np.searchsorted(t, tau - AGE_CUTOFF / lam_min, side="right")) - 1
        drop = min(max(keep_s, keep_t, 0), len(self) - 2)
        if drop > 0:
            self.start += drop

    def trace(self, tau: float, sigma: float, lam: np.ndarray) -> np.ndarray:
        """exp(-lam (tau - t_e)) Y(t_e) per term for the particle at x = 1 at time ``tau`` (zero
        while it is one of the particles in the span at the start, sigma < 1, or when its age
        exceeds AGE_CUTOFF / lam), shape (n_terms,)."""
        out = np.zeros(self.n_terms)
        target = sigma - 1.0
        if target < 0.0 or len(self) < 2:
            return out
        s = self.s[self.start:self.end]
        r = int(np.searchsorted(s, target, side="right")) - 1
        if r < 0:
            return out               # pruned: older than the age cutoff
        if r >= len(self) - 1:
            raise RuntimeError(f"outflow trace at tau={tau!r} needs inflow data newer than the "
                               f"last record (tau={self.last_time!r}): transit faster than a step")
        i = self.start + r
        t0, t1 = self.t[i], self.t[i + 1]
        h = t1 - t0
        u = _hermite_root(self.s[i], self.s[i + 1], h * self.c[i], h * self.c[i + 1], target)
        t_e = t0 + u * h
        Y = _hermite(u, self.Y[i], self.Y[i + 1], h * self.dY[i], h * self.dY[i + 1])
        age = lam * (tau - t_e)
        return np.where(age < AGE_CUTOFF, np.exp(-age) * Y, 0.0)

    def copy(self) -> "InflowRecord":
        other = InflowRecord(self.n_terms, capacity=max(64, len(self) + 16))
        n = len(self)
        for name in ("t", "s", "c", "Y", "dY"):
            getattr(other, name)[:n] = getattr(self, name)[self.start:self.end]
        other.end = n
        return other

    def to_arrays(self) -> dict:
        """The live records as arrays (for a state codec)."""
        return {name: getattr(self, name)[self.start:self.end].copy()
                for name in ("t", "s", "c", "Y", "dY")}

    @classmethod
    def from_arrays(cls, arrays: dict) -> "InflowRecord":
        n, n_terms = arrays["Y"].shape
        rec = cls(n_terms, capacity=max(64, n + 16))
        for name in ("t", "s", "c", "Y", "dY"):
            getattr(rec, name)[:n] = arrays[name]
        rec.end = n
        return rec


def _hermite(u, p0, p1, m0, m1):
    """Cubic Hermite interpolant at u in [0, 1] (m0, m1 are the end slopes times the interval)."""
    u2, u3 = u * u, u * u * u
    return ((2 * u3 - 3 * u2 + 1) * p0 + (u3 - 2 * u2 + u) * m0 + (-2 * u3 + 3 * u2) * p1
            + (u3 - u2) * m1)


def _hermite_root(p0, p1, m0, m1, target):
    """u in [0, 1] with Hermite(u) = target for a non-decreasing interpolant (Newton)."""
    span = p1 - p0
    if span <= 0.0:
        return 0.0
    u = min(1.0, max(0.0, (target - p0) / span))
    for _ in range(_NEWTON_ITERATIONS):
        u2 = u * u
        slope = (6 * u2 - 6 * u) * p0 + (3 * u2 - 4 * u + 1) * m0 + (-6 * u2 + 6 * u) * p1 + (3 * u2 - 2 * u) * m1
        if slope <= 0.0:
            break
        u = min(1.0, max(0.0, u - (_hermite(u, p0, p1, m0, m1) - target) / slope))
    return u


class FrameHistory:
    """Memory of the material-frame law at a step boundary.

    Attributes
    ----------
    tau, sigma : float
        Time of the step boundary (None before the first right-hand side) and int_0^tau c.
    Z, W : complex ndarray, shape (n_terms, K+1), or None
        Integral laws: moments Mz + i Sz of the field and coefficients A + i B of the extended field
        (differential laws keep them in the state vector).
    Z2, z1 : ndarray, shape (n_terms,), or None
        Integral laws: int z^2 dx and the outflow trace z(1, tau).
    record : InflowRecord
    """

    def __init__(self, n_terms: int, fields=None):
        self.tau = None
        self.sigma = 0.0
        self.Z, self.W, self.Z2, self.z1 = fields if fields is not None else (None,) * 4
        self.record = InflowRecord(n_terms)
        self.stages = {}

    def copy(self) -> "FrameHistory":
        other = FrameHistory.__new__(FrameHistory)
        other.tau, other.sigma = self.tau, self.sigma
        for name in ("Z", "W", "Z2", "z1"):
            value = getattr(self, name)
            setattr(other, name, None if value is None else value.copy())
        other.record = self.record.copy()
        other.stages = {}
        return other

    def to_arrays(self) -> dict:
        """Everything needed to continue, as plain arrays (the FMU state must carry these)."""
        out = {"tau": np.array(np.nan if self.tau is None else self.tau), "sigma": np.array(self.sigma)}
        for name in ("Z", "W", "Z2", "z1"):
            value = getattr(self, name)
            if value is not None:
                out[name] = value.copy()
        out.update({f"record_{k}": v for k, v in self.record.to_arrays().items()})
        return out

    @classmethod
    def from_arrays(cls, arrays: dict) -> "FrameHistory":
        h = cls.__new__(cls)
        tau = float(arrays["tau"])
        h.tau = None if math.isnan(tau) else tau
        h.sigma = float(arrays["sigma"])
        for name in ("Z", "W", "Z2", "z1"):
            setattr(h, name, arrays[name].copy() if name in arrays else None)
        h.record = InflowRecord.from_arrays({k[len("record_"):]: v for k, v in arrays.items()
                                             if k.startswith("record_")})
        h.stages = {}
        return h


class TravellingMemory:
    """The material-frame internal variables of one Prony-type law on a strain spectrum.

    Parameters
    ----------
    law : Prony or PronyDifferential
        Its exponential terms (g_i, lam_i) and, for the integral form, the step rule.
    spectrum : StrainSpectrum
    inflow_strain : float
        Strain at which the entering material is relaxed: z(0, tau) = inflow_strain for every term
        (0: the string enters straight, carrying no transverse strain).

    The differential form keeps per term the block [Mz (K+1), Sz (K+1), A (K+1), B (K+1), Z2]
    in the state vector (``block_size`` entries, all relaxing at lam_i).
    """

    def __init__(self, law: Material, spectrum: StrainSpectrum, inflow_strain: float = 0.0):
        if isinstance(law, PronyDifferential):
            self.rule = "differential"
        elif isinstance(law, Prony):
            self.rule = law.scheme
        else:
            raise ValueError(f"the material frame needs a law with internal-variable form (a Prony, "
                             f"three-parameter or differential law), got {law.name!r}")
        self.spectrum = spectrum
        self.g = np.asarray(law.g, float)
        self.lam = np.asarray(law.lam, float)
        self.g_inf = law.g_inf
        self.k1sq = law.k1sq
        self.z_in = check_finite("inflow_strain", inflow_strain)
        self.n_terms = self.g.size
        self.n_coeff = spectrum.k_max + 1
        self.block_size = 4 * self.n_coeff + 1
        self._lam = self.lam[:, None]
        self._lam2 = 2.0 * self.lam
        self._weights = {}

    @property
    def integral(self) -> bool:
        return self.rule != "differential"

    def initial_fields(self):
        """(Z, W, Z2, z1) at the start: the span holds material with the entering material's
        history, relaxed at z_in (so z is continuous at the front of the entered material; with
        the default z_in = 0 this is the spatial frame's "history starts at tau = 0")."""
        sp = self.spectrum
        k = np.arange(self.n_coeff)
        with np.errstate(divide="ignore", invalid="ignore"):
            sine = np.where(k > 0, (1.0 - sp.signs) / np.where(k > 0, sp.kpi, 1.0), 0.0)
        cosine = (k == 0).astype(float)
        Z = np.tile(self.z_in * (cosine + 1j * sine), (self.n_terms, 1))
        W = np.tile(self.z_in * cosine.astype(complex), (self.n_terms, 1))
        return Z, W, np.full(self.n_terms, self.z_in ** 2), np.full(self.n_terms, self.z_in)

    def initial_block(self):
        """The differential form's state block at the start (see ``initial_fields``)."""
        Z, W, Z2, _ = self.initial_fields()
        return np.concatenate([Z.real, Z.imag, W.real, W.imag, Z2[:, None]], axis=1).ravel()

    # -- pieces shared by both forms ----------------------------------------------------------
    def moment_source(self, ehat, c, z1):
        """lam int e (cos + i sin)(k pi x) dx - c ((-1)^k z(1) - z_in), shape (n_terms, K+1)."""
        sp = self.spectrum
        strain = (sp.nu * ehat) + 1j * (sp.sine_moments @ ehat)
        return self._lam * strain - c * (sp.signs * z1[:, None] - self.z_in)

    def outflow(self, A, y1):
        """z(1) = z_ext(1) + the decayed inflow mismatch y1, shape (n_terms,)."""
        return A @ self.spectrum.signs + y1

    def inflow_mismatch(self, A, dA):
        """Y = z_in - z_ext(0) and dY/dtau per term, for the record."""
        return self.z_in - A.sum(axis=1), -dA.sum(axis=1)

    def extended_rate(self, W, ehat, c):
        """d(A + iB)/dtau = -(lam - i c k pi)(A + iB) + lam ehat."""
        return -(self._lam - 1j * c * self.spectrum.kpi) * W + self._lam * ehat

    def initial_record(self, history, tau, c, ehat):
        """First inflow record at the start (z_ext = z_in)."""
        history.tau = tau
        _, W, _, _ = self.initial_fields()
        Y, dY = self.inflow_mismatch(W.real, self.extended_rate(W, ehat, c).real)
        history.record.append(tau, history.sigma, c, Y, dY)

    # -- integral laws: exponential recursion of the rotating moments ---------------------------
    def weights(self, theta, dsigma, rate):
        """(a, w0, w1) of one recursion step of length theta for q' = -(rate - i k pi c) q + S,
        the phase taken exactly from the advected distance; shape (n_terms, K+1). Cached: at
        constant speed a run uses a handful of (theta, dsigma)."""
        key = (theta, dsigma, id(rate))
        w = self._weights.get(key)
        if w is None:
            if len(self._weights) > 32:
                self._weights.clear()
            w = self._weights[key] = self._compute_weights(theta, dsigma, rate)
        return w

    def _compute_weights(self, theta, dsigma, rate):
        x = rate[:, None] * theta - 1j * self.spectrum.kpi[None, :] * dsigma
        a = np.exp(-x)
        p1, p2 = phi12(x)
        if self.rule == "lee-rogers":
            w0 = w1 = 0.5 * theta * p1
        else:
            w0, w1 = theta * (p1 - p2), theta * p2
        return a, w0, w1

    def stage(self, history, ehat_ref, theta, dsigma, c_theta, y1):
        """Frozen parts of the recursion from the step start to offset theta."""
        a, w0, w1 = self.weights(theta, dsigma, self.lam)
        c_ref = history.record.c[history.record.end - 1]
        S_ref = self.moment_source(ehat_ref, c_ref, history.z1)
        return {"Z": a * history.Z + w0 * S_ref,
                "W": a * history.W + w0 * (self._lam * ehat_ref),
                "w1": w1, "c": c_theta, "y1": y1}

    def at_stage(self, frozen, ehat):
        """Moments Mz (n_terms, K+1), outflow trace z1 and the full complex Z, W at the stage."""
        w1 = frozen["w1"]
        W = frozen["W"] + w1 * (self._lam * ehat)
        z1 = self.outflow(W.real, frozen["y1"])
        Z = frozen["Z"] + w1 * self.moment_source(ehat, frozen["c"], z1)
        return Z, W, z1

    def commit(self, history, ehat_ref, ehat_new, d, dsigma, c_new, y1_new):
        """Advance an integral law's history over a step of length d (in place)."""
        c_ref = history.record.c[history.record.end - 1]
        frozen = self.stage(history, ehat_ref, d, dsigma, c_new, y1_new)
        Z, W, z1 = self.at_stage(frozen, ehat_new)
        a2, v0, v1 = self.weights(d, 0.0, self._lam2)   # int z^2: real, rate 2 lam
        R_ref = self.square_source(ehat_ref, history.Z.real, history.z1, c_ref)
        R_new = self.square_source(ehat_new, Z.real, z1, c_new)
        history.Z2 = (a2[:, 0] * history.Z2 + v0[:, 0] * R_ref + v1[:, 0] * R_new).real
        history.Z, history.W, history.z1 = Z, W, z1
        history.tau += d
        history.sigma += dsigma
        Y, dY = self.inflow_mismatch(W.real, self.extended_rate(W, ehat_new, c_new).real)
        history.record.append(history.tau, history.sigma, c_new, Y, dY)
        history.record.prune(history.tau, history.sigma, float(self.lam.min()))
        history.stages.clear()
        return history

    def square_source(self, ehat, Mz, z1, c):
        """2 lam int e z dx - c (z(1)^2 - z_in^2): the source of d(int z^2)/dtau + 2 lam int z^2."""
        return 2.0 * self.lam * (Mz @ ehat) - c * (z1 * z1 - self.z_in ** 2)

    # -- differential laws: the moments in the state vector -------------------------------------
    def split(self, block):
        """Views (Mz, Sz, A, B, Z2) of the internal block, shapes (n_terms, K+1) and (n_terms,)."""
        b = block.reshape(self.n_terms, self.block_size)
        n = self.n_coeff
        return b[:, :n], b[:, n:2 * n], b[:, 2 * n:3 * n], b[:, 3 * n:4 * n], b[:, 4 * n]

    def rates(self, block, ehat, c, y1):
        """d(block)/dtau and the moments Mz, for the differential form."""
        Mz, Sz, A, B, Z2 = self.split(block)
        z1 = self.outflow(A, y1)
        rot = 1j * c * self.spectrum.kpi
        Z = Mz + 1j * Sz
        dZ = -(self._lam - rot) * Z + self.moment_source(ehat, c, z1)
        dW = self.extended_rate(A + 1j * B, ehat, c)
        dZ2 = -2.0 * self.lam * Z2 + self.square_source(ehat, Mz, z1, c)
        out = np.concatenate([dZ.real, dZ.imag, dW.real, dW.imag, dZ2[:, None]], axis=1)
        return out.ravel(), Mz

    def record_block(self, history, tau, c, ehat, block):
        """Append the inflow record of a differential law at step start ``tau`` (once)."""
        if history.record.last_time is not None and history.record.last_time >= tau:
            return
        _, _, A, B, _ = self.split(block)
        W = A + 1j * B
        Y, dY = self.inflow_mismatch(A, self.extended_rate(W, ehat, c).real)
        history.record.append(tau, history.sigma, c, Y, dY)
        history.record.prune(tau, history.sigma, float(self.lam.min()))

    # -- energy ---------------------------------------------------------------------------------
    def energy_terms(self, e, ehat, Mz, Sz, Z2, z1, c):
        """Stored energy int Phi, dissipation D, end flux c [Phi_v]_0^1 and the volume power
        c int s_v e_x dx of the relaxing stress s_v (docs/material_frame.md, energy budget):
        dW/dtau = -D - flux + volume at constant c and T."""
        sp = self.spectrum
        ee = sp.mean_square(e)
        ez = Mz @ ehat
        dev2 = ee - 2.0 * ez + Z2                                # int (e - z_i)^2 dx
        stored = 0.5 * self.k1sq * (self.g_inf * ee + float(self.g @ dev2))
        dissipation = self.k1sq * float((self.g * self.lam) @ dev2)
        e0, e1 = float(ehat.sum()), float(sp.signs @ ehat)
        phi_v0 = 0.5 * self.k1sq * float(self.g @ ((e0 - self.z_in) ** 2 * np.ones(self.n_terms)))
        phi_v1 = 0.5 * self.k1sq * float(self.g @ ((e1 - z1) ** 2))
        flux = c * (phi_v1 - phi_v0)
        z_ex = -(Sz @ (sp.kpi * ehat))                           # int z_i e_x dx
        volume = c * self.k1sq * float(self.g @ (0.5 * (e1 * e1 - e0 * e0) - z_ex))
        return stored, dissipation, flux, volume


class MaterialFrameLaw(Material):
    """Adapter the unmodified ``Stepper`` talks to: the law's name, order, rates and the history
    of the material-frame memory (``init_history``, ``commit``, ``copy_history``)."""

    def __init__(self, model: "MaterialFrameModel"):
        law = model.law
        super().__init__(law.k1)
        self.name = law.name
        self.order = law.order
        self.n_internal = law.n_internal
        self.lam = law.lam
        self._model = model

    def init_history(self, e0):
        mem = self._model.memory
        return FrameHistory(mem.n_terms, mem.initial_fields() if mem.integral else None)

    def copy_history(self, history):
        return history.copy()

    def commit(self, history, e_ref, e_new, d):
        return self._model.commit(history, e_ref, e_new, d)


class MaterialFrameModel(StringModel):
    """N-mode Galerkin model with the hereditary law in the material frame.

    Parameters
    ----------
    n_modes, strain, excitation, quadrature_intervals
        As for ``StringModel``.
    material : Prony, ThreeParameter, PronyDifferential or ThreeParameterDifferential
        A law with internal-variable form.
    inflow_strain : float
        Strain at which the material entering at x = 0 is relaxed (default 0); the material in
        the span at the start has the same history. With a nonzero value the c = 0 limit is the
        spatial frame started from z = inflow_strain, not from 0.

    State vector: [f (N), f' (N)] for integral laws; for differential laws followed by one block
    per exponential term [Mz, Sz, A, B (K+1 each), Z2] (see ``TravellingMemory``), K = 2N for the
    local strain and 0 for the span-averaged one. The speed must stay >= 0.
    """

    frame = "material"

    def __init__(self, n_modes: int, material: Material, strain: str = "local",
                 excitation: Excitation | None = None, quadrature_intervals: int | None = None,
                 inflow_strain: float = 0.0):
        super().__init__(n_modes, material, strain, excitation, quadrature_intervals)
        self.law = material
        self.spectrum = StrainSpectrum(self.basis if self.local else None)
        self.memory = TravellingMemory(material, self.spectrum, inflow_strain)
        self.n_points = self.memory.block_size if not self.memory.integral else 0
        self.n_internal = material.n_internal * self.n_points
        self.size = 2 * self.n_modes + self.n_internal
        self.material = MaterialFrameLaw(self)
        self._k1g = material.k1sq * self.memory.g

    def initial_state(self, f0, df0):
        block = self.memory.initial_block() if not self.memory.integral else np.zeros(0)
        return np.concatenate([f0, df0, block])

    def internal(self, y):
        n2 = 2 * self.n_modes
        return y[n2:n2 + self.n_internal]

    def stage_memory(self, history, e_ref, d):
        return (history, e_ref, d)

    # -- the step's frozen data -------------------------------------------------------------------
    def _stage(self, history, e_ref, theta):
        """Per step and offset: advected distance, speed, outflow delay term (and the frozen
        recursion of integral laws), cached in the history until the next commit."""
        st = history.stages.get(theta)
        if st is None:
            t0 = history.tau
            dsigma = advected_distance(self.excitation, t0, theta)
            c = check_speed(self.excitation.at(t0 + theta)[0], t0 + theta)
            y1 = history.record.trace(t0 + theta, history.sigma + dsigma, self.memory.lam)
            st = {"dsigma": dsigma, "c": c, "y1": y1}
            if self.memory.integral:
                ehat_ref = self.spectrum.coefficients(e_ref)
                st["frozen"] = self.memory.stage(history, ehat_ref, theta, dsigma, c, y1)
            history.stages[theta] = st
        return st

    def _start(self, history, tau, e_ref):
        """First call of a run: the history starts at this tau (the Stepper does not pass tau0)."""
        c = check_speed(self.excitation.at(tau)[0], tau)
        self.memory.initial_record(history, tau, c, self.spectrum.coefficients(e_ref))

    def rhs(self, tau, y, memory):
        history, e_ref, theta = memory
        if history.tau is None:
            self._start(history, tau - theta, e_ref)
        n = self.n_modes
        f, g = y[:n], y[n:2 * n]
        c, dc, T = self.excitation.at(tau)
        e, vx = self.strain(f)
        ehat = self.spectrum.coefficients(e)
        st = self._stage(history, e_ref, theta)
        mem = self.memory
        if mem.integral:
            Z, _, _ = mem.at_stage(st["frozen"], ehat)
            Mz, rates = Z.real, None
        else:
            block = self.internal(y)
            if theta == 0.0:
                mem.record_block(history, history.tau, st["c"], ehat, block)
            rates, Mz = mem.rates(block, ehat, st["c"], st["y1"])
        q = self._force(f, e, vx, Mz)
        acc = q - self._G @ (2.0 * c * g + dc * f) - ((T - c * c) * self._K) * f
        parts = [g, acc] if rates is None else [g, acc, rates]
        return np.concatenate(parts)

    def _force(self, f, e, vx, Mz):
        if self.local:
            s = self.law.k1sq * e - self._k1g @ self.spectrum.projection(Mz)
            return self._P @ (s * vx)
        s_bar = self.law.k1sq * e[0] - float(self._k1g @ Mz[:, 0])
        return -s_bar * self._K * f

    def commit(self, history, e_ref, e_new, d):
        """History after a completed step of length ``d`` (in place)."""
        t0 = history.tau
        dsigma = advected_distance(self.excitation, t0, d)
        c_new = check_speed(self.excitation.at(t0 + d)[0], t0 + d)
        if self.memory.integral:
            y1 = history.record.trace(t0 + d, history.sigma + dsigma, self.memory.lam)
            return self.memory.commit(history, self.spectrum.coefficients(e_ref),
                                      self.spectrum.coefficients(e_new), d, dsigma, c_new, y1)
        history.tau = t0 + d
        history.sigma += dsigma
        history.stages.clear()
        return history

    # -- diagnostics ------------------------------------------------------------------------------
    def fields(self, tau, y, history):
        """Moments, sine moments, int z^2 and outflow trace at a step boundary."""
        mem = self.memory
        if mem.integral:
            return history.Z.real, history.Z.imag, history.Z2, history.z1
        y1 = history.record.trace(tau, history.sigma, mem.lam) if history.tau is not None else np.zeros(mem.n_terms)
        Mz, Sz, A, _, Z2 = mem.split(self.internal(y))
        return Mz, Sz, Z2, mem.outflow(A, y1)

    def budget(self, tau, y, history) -> dict:
        """Energy W and the rates of its budget at a step boundary: ``W``, ``dissipation``,
        ``flux`` (stored energy of the relaxing terms carried out at x = 1 minus in at x = 0) and
        ``volume`` (c int s_v e_x dx); at constant c and T, dW/dtau = -dissipation - flux + volume."""
        n = self.n_modes
        f, g = y[:n], y[n:2 * n]
        c, _, T = self.excitation.at(tau)
        e, _ = self.strain(f)
        ehat = self.spectrum.coefficients(e)
        Mz, Sz, Z2, z1 = self.fields(tau, y, history)
        stored, dis, flux, vol = self.memory.energy_terms(e, ehat, Mz, Sz, Z2, z1, c)
        W = 0.25 * float(g @ g) + 0.25 * (T - c * c) * float(self._K @ (f * f)) + stored
        return {"W": W, "dissipation": dis, "flux": flux, "volume": vol}

    def energy(self, tau, y, history) -> float:
        return self.budget(tau, y, history)["W"]

    def mean_stress(self, y, history) -> float:
        f = y[:self.n_modes]
        e, _ = self.strain(f)
        Mz = self.fields(history.tau, y, history)[0]
        e_mean = float(self.basis.integrate(e)) if self.local else float(e[0])
        return self.law.k1sq * e_mean - float(self._k1g @ Mz[:, 0])

    def signature(self) -> dict:
        sig = super().signature()
        sig["frame"] = self.frame
        return sig

    def linear_rates(self) -> np.ndarray:
        """Diagonal linear part for ETDRK4 (what the wiring should take instead of repeating lam
        over ``n_points``): -lam_i on every entry of term i's block, 0 on f and f'."""
        L = np.zeros(self.size)
        L[2 * self.n_modes:] = -np.repeat(self.memory.lam, self.n_points)
        return L


def prescribed_strain_run(law: Material, n_modes: int, ehat, excitation: Excitation, tau_end: float,
                          n_steps: int, inflow_strain: float = 0.0):
    """Advance the material-frame memory of ``law`` under a prescribed strain history.

    The unit check of the discretisation (docs/material_frame.md): no string, the strain
    e(x, tau) = sum_k ehat(tau)[k] cos(k pi x) of degree <= 2 N is given, and the moments and the
    outflow trace at tau_end come out; integral laws by their step rule, differential laws by RK4.

    Parameters
    ----------
    law : Prony-type Material
    n_modes : int
        N; the strain may have degree up to K = 2N.
    ehat : callable
        ehat(tau) -> ndarray, shape (K+1,) (shorter arrays are padded with zeros).
    excitation : Excitation
        Supplies the speed c(tau) >= 0 and its derivative.
    tau_end : float
        End time; the run starts at 0 with z = inflow_strain on the span.
    n_steps : int
        Uniform steps.
    inflow_strain : float
        z(0, tau) of the entering material and z(x, 0) on the span.

    Returns
    -------
    dict
        ``Mz``, ``Sz`` (n_terms, K+1), ``Z2`` and ``z1`` (n_terms,) at tau_end.
    """
    from .basis import SineBasis
    spectrum = StrainSpectrum(SineBasis(n_modes))
    mem = TravellingMemory(law, spectrum, inflow_strain)
    K1 = mem.n_coeff

    def coeff(t):
        out = np.zeros(K1)
        v = np.asarray(ehat(t), float)
        out[:v.size] = v
        return out

    history = FrameHistory(mem.n_terms, mem.initial_fields() if mem.integral else None)
    mem.initial_record(history, 0.0, check_speed(excitation.at(0.0)[0], 0.0), coeff(0.0))
    block = mem.initial_block()
    d = tau_end / n_steps
    for k in range(n_steps):
        t = k * d
        if mem.integral:
            dsig = advected_distance(excitation, t, d)
            c_new = check_speed(excitation.at(t + d)[0], t + d)
            y1 = history.record.trace(t + d, history.sigma + dsig, mem.lam)
            mem.commit(history, coeff(t), coeff(t + d), d, dsig, c_new, y1)
            continue
        c0 = excitation.at(t)[0]
        mem.record_block(history, t, c0, coeff(t), block)

        def rate(theta, b):
            dsig = advected_distance(excitation, t, theta)
            c = check_speed(excitation.at(t + theta)[0], t + theta)
            y1 = history.record.trace(t + theta, history.sigma + dsig, mem.lam)
            return mem.rates(b, coeff(t + theta), c, y1)[0]

        k1 = rate(0.0, block)
        k2 = rate(0.5 * d, block + 0.5 * d * k1)
        k3 = rate(0.5 * d, block + 0.5 * d * k2)
        k4 = rate(d, block + d * k3)
        block = block + (d / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
        history.sigma += advected_distance(excitation, t, d)
        history.tau = t + d
    if mem.integral:
        return {"Mz": history.Z.real, "Sz": history.Z.imag, "Z2": history.Z2, "z1": history.z1}
    Mz, Sz, A, _, Z2 = mem.split(block)
    y1 = history.record.trace(tau_end, history.sigma, mem.lam)
    return {"Mz": Mz.copy(), "Sz": Sz.copy(), "Z2": Z2.copy(), "z1": mem.outflow(A, y1)}
