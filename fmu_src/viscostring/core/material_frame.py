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
read from a record of past inflow values (a delay line). One scalar Z2 = int z^2 dx per term
completes the energy. So the discretisation is exact in x; only time is discretised: the
exponential recursion of the integral laws on the rotating moments (both step rules, second
order) or RK4 / ETDRK4 on the moments (differential laws, fourth order). At c = 0 the moments are
those of the spatial-frame z and the force is the same to rounding.

``StringModel(frame="material")`` uses :class:`MaterialFrame` for all of this. The hereditary
memory the Stepper keeps (``history``) is one float64 array, the *frame memory*, with the layout
of :class:`MemoryLayout`; the compiled kernel (vs_frame.c) steps the very same array, so a state
saved under one backend continues under the other.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .basis import SineBasis
from .excitation import Excitation
from .materials import Material, Prony, PronyDifferential
from .parameters import check_finite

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
#: Inflow-record entries of a new frame memory (numpy grows the record on demand; the Stepper
#: reserves room before each compiled-kernel call, see ``record_reserve``).
INITIAL_RECORD_CAPACITY = 16
#: Entries a record needs beyond the steps of its live window: the graded initial-layer steps
#: (at most 64: each doubles the last, from LAYER_FIRST_STEP / lam_max to max_step), the record
#: kept before the window, the two always kept and the new one (= VS_FRAME_RECORD_MARGIN).
RECORD_MARGIN = 70
#: Speed of the first record entry until the first step sets it: the stepper's initial state is
#: built before the inputs of a co-simulation are known (= VS_FRAME_UNSET_SPEED).
UNSET_SPEED = -1.0
#: RK4's stability limit on the negative real axis (|1 + z + z^2/2 + z^3/6 + z^4/24| <= 1 for
#: z >= -2.7853): the differential form's int z^2 relaxes at 2 lam, so RK4 needs 2 lam_max d below it.
RK4_REAL_STABILITY = 2.7853
#: Relative slack between the stepper's time and the time of the newest record entry (the last
#: step of an interval ends at t + d, the stepper lands on the target, which differ by rounding).
_TIME_SLACK = 1e-9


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


def has_internal_variables(law: Material) -> bool:
    """True for the laws the material frame covers: Prony-type integral and differential laws."""
    return isinstance(law, (Prony, PronyDifferential))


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

    def __init__(self, basis: SineBasis | None = None):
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
            self.forward = (cos_xk * basis.weights[:, None]).T / self.nu[:, None]
            self.inverse = cos_xk / self.nu[None, :]                    # moments -> L2 projection
            self._weights = basis.weights

    def coefficients(self, e: np.ndarray) -> np.ndarray:
        """ehat (K+1,) from the strain at the nodes (local) or [e_bar] (averaged)."""
        return self.forward @ e if self.local else np.asarray(e, float).reshape(1)

    def projection(self, moments: np.ndarray) -> np.ndarray:
        """Nodal values of the L2 projection of z on the cosines of degree <= K, shape (..., M+1),
        from its moments (..., K+1): int z phi = int zhat phi for every Galerkin integrand phi."""
        return moments @ self.inverse.T

    def mean_square(self, e: np.ndarray) -> float:
        """int e^2 dx (exact on the nodes: degree 4N)."""
        return float(self._weights @ (e * e)) if self.local else float(e[0] ** 2)


class MemoryLayout:
    """Layout of the frame memory: one float64 array, the same for numpy and the compiled kernel.

    ::

        [0] capacity R of the inflow record, [1] index of its oldest entry, [2] entries in use
        integral laws: Re Z, Im Z, Re W, Im W (n_terms x (K+1) each), Z2, z1 (n_terms each)
        the record (a ring buffer, one column per quantity): t (R), s (R), c (R),
        Y (n_terms x R), dY (n_terms x R)

    Z = Mz + i Sz are the moments of each term's field, W = A + i B the coefficients of its
    extended field, Z2 = int z^2 dx, z1 = z(1); differential laws keep those in the state vector.
    Record entry r: time t_r, advected distance s_r = int_0^t_r c, speed c_r, and per term the
    inflow mismatch Y = z_in - z_ext(0) and its rate. The newest entry is the last step boundary,
    so its s is the current advected distance sigma.
    """

    HEADER = 3

    def __init__(self, n_terms: int, n_coeff: int, integral: bool):
        self.n_terms, self.n_coeff, self.integral = n_terms, n_coeff, integral
        self.fields = (4 * n_coeff + 2) * n_terms if integral else 0
        self.entry = 3 + 2 * n_terms
        self.ring = self.HEADER + self.fields

    def size(self, capacity: int) -> int:
        """Length of a frame memory whose record holds ``capacity`` entries."""
        return self.ring + capacity * self.entry

    @staticmethod
    def header(mem: np.ndarray) -> tuple[int, int, int]:
        """(capacity, head, count) of the record."""
        return int(mem[0]), int(mem[1]), int(mem[2])

    def columns(self, mem: np.ndarray):
        """Views t, s, c (R,), Y, dY (n_terms, R) of the record columns."""
        R, J, o = int(mem[0]), self.n_terms, self.ring
        return (mem[o:o + R], mem[o + R:o + 2 * R], mem[o + 2 * R:o + 3 * R],
                mem[o + 3 * R:o + (3 + J) * R].reshape(J, R),
                mem[o + (3 + J) * R:o + (3 + 2 * J) * R].reshape(J, R))

    def field_views(self, mem: np.ndarray):
        """Views Re Z, Im Z, Re W, Im W (n_terms, K+1), Z2, z1 (n_terms,) of an integral law."""
        J, K1, o = self.n_terms, self.n_coeff, self.HEADER
        n = J * K1
        blocks = [mem[o + i * n:o + (i + 1) * n].reshape(J, K1) for i in range(4)]
        return (*blocks, mem[o + 4 * n:o + 4 * n + J], mem[o + 4 * n + J:o + 4 * n + 2 * J])

    def check(self, mem, tau: float | None = None) -> None:
        """ValueError unless ``mem`` is a frame memory of this layout (at time ``tau``)."""
        if not (isinstance(mem, np.ndarray) and mem.dtype == np.float64 and mem.ndim == 1):
            raise ValueError(f"the frame memory must be a 1-d float64 array, got {type(mem).__name__} "
                             f"{getattr(mem, 'dtype', '')} {getattr(mem, 'shape', '')}")
        if mem.size < self.ring:
            raise ValueError(f"frame memory has {mem.size} values, this model needs at least {self.ring}")
        R, head, n = mem[0], mem[1], mem[2]
        for name, v, low, high in (("capacity", R, 2, None), ("head", head, 0, R - 1), ("count", n, 1, R)):
            if not (math.isfinite(v) and v == int(v) and v >= low and (high is None or v <= high)):
                raise ValueError(f"frame memory: record {name} {v!r} is not an integer in "
                                 f"[{low}, {'inf' if high is None else int(high)}]")
        if mem.size != self.size(int(R)):
            raise ValueError(f"frame memory has {mem.size} values, its record capacity {int(R)} needs "
                             f"{self.size(int(R))}")
        if tau is not None:
            t_last = self.columns(mem)[0][(int(head) + int(n) - 1) % int(R)]
            if not abs(t_last - tau) <= _TIME_SLACK * max(1.0, abs(tau)):
                raise ValueError(f"frame memory belongs to tau={float(t_last)!r}, the state to tau={tau!r}")


class FrameStage(NamedTuple):
    """The frozen material-frame data of one stage offset theta into a step.

    c : the speed at the stage; y1 : (n_terms,) decayed inflow mismatch of the particle leaving at
    the stage; integral laws: Zf, Wf, w1 (n_terms, K+1) complex, with Z = Zf + w1 S(stage) and
    W = Wf + w1 lam ehat(stage) (the recursion from the step start, its end-point weight w1)."""

    c: float
    y1: np.ndarray
    Zf: np.ndarray | None = None
    Wf: np.ndarray | None = None
    w1: np.ndarray | None = None


class TravellingMemory:
    """The material-frame internal variables of one Prony-type law on a strain spectrum, and the
    operations on its frame memory (record, recursion, rates).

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
        self.layout = MemoryLayout(self.n_terms, self.n_coeff, self.integral)
        self.lam_min = float(self.lam.min())
        self._lam = self.lam[:, None]
        self._lam2 = 2.0 * self.lam
        self._weights = {}

    @property
    def integral(self) -> bool:
        return self.rule != "differential"

    # -- the start ------------------------------------------------------------------------------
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

    def new_memory(self, ehat0, tau0: float, capacity: int = INITIAL_RECORD_CAPACITY) -> np.ndarray:
        """The frame memory at the start ``tau0`` for the strain coefficients ``ehat0``: the
        initial fields (integral laws) and the first record entry (z_ext = z_in, the speed unset)."""
        lay = self.layout
        mem = np.zeros(lay.size(capacity))
        mem[0], mem[1], mem[2] = capacity, 0, 1
        Z, W, Z2, z1 = self.initial_fields()
        if self.integral:
            self._store_fields(mem, Z, W, Z2, z1)
        t, s, c, Y, dY = lay.columns(mem)
        t[0], s[0], c[0] = tau0, 0.0, UNSET_SPEED
        # the extended field starts at z_in: B = 0, so the speed does not enter dY
        Y[:, 0], dY[:, 0] = self.inflow_mismatch(W.real, self.extended_rate(W, ehat0, 0.0).real)
        return mem

    def _store_fields(self, mem, Z, W, Z2, z1) -> None:
        rz, iz, rw, iw, z2, o1 = self.layout.field_views(mem)
        rz[:], iz[:], rw[:], iw[:], z2[:], o1[:] = Z.real, Z.imag, W.real, W.imag, Z2, z1

    def fields(self, mem):
        """Integral laws: (Z, W) complex (n_terms, K+1), Z2, z1 (n_terms,) from the frame memory."""
        rz, iz, rw, iw, z2, z1 = self.layout.field_views(mem)
        return rz + 1j * iz, rw + 1j * iw, z2, z1

    # -- the inflow record ----------------------------------------------------------------------
    def newest(self, mem) -> tuple[float, float]:
        """(t, s) of the newest record entry: the last step boundary and sigma there."""
        R, head, n = self.layout.header(mem)
        t, s = self.layout.columns(mem)[:2]
        i = (head + n - 1) % R
        return float(t[i]), float(s[i])

    @staticmethod
    def _count_up_to(col, head, n, value) -> int:
        """Live entries (logical order from ``head``, ``n`` of them) whose ``col`` value is <= value;
        the column is non-decreasing in that order."""
        R = col.size
        end = head + n
        if end <= R:
            return int(np.searchsorted(col[head:end], value, side="right"))
        k = int(np.searchsorted(col[head:R], value, side="right"))
        if k < R - head:
            return k
        return (R - head) + int(np.searchsorted(col[:end - R], value, side="right"))

    def trace(self, mem, tau: float, sigma: float) -> np.ndarray:
        """exp(-lam (tau - t_e)) Y(t_e) per term for the particle at x = 1 at time ``tau``, where
        ``sigma`` is the advected distance then: zero while it is one of the particles in the span
        at the start (sigma < 1) or when its age exceeds AGE_CUTOFF / lam, shape (n_terms,)."""
        out = np.zeros(self.n_terms)
        R, head, n = self.layout.header(mem)
        target = sigma - 1.0
        if target < 0.0 or n < 2:
            return out
        t, s, c, Y, dY = self.layout.columns(mem)
        r = self._count_up_to(s, head, n, target) - 1
        if r < 0:
            return out               # pruned: older than the age cutoff
        if r >= n - 1:
            raise ValueError(f"the material frame's outflow trace at tau={tau!r} needs inflow data "
                             f"newer than the last step: the material crosses the span within one step "
                             f"(reduce max_step below 1 / c)")
        i0, i1 = (head + r) % R, (head + r + 1) % R
        h = t[i1] - t[i0]
        u = _hermite_root(s[i0], s[i1], h * c[i0], h * c[i1], target)
        t_e = t[i0] + u * h
        Yu = _hermite(u, Y[:, i0], Y[:, i1], h * dY[:, i0], h * dY[:, i1])
        age = self.lam * (tau - t_e)
        return np.where(age < AGE_CUTOFF, np.exp(-np.minimum(age, AGE_CUTOFF)) * Yu, 0.0)

    def _append(self, mem, t_new, s_new, c_new, Y, dY) -> np.ndarray:
        """Drop the records no future trace can need, then add the entry of the step end
        ``t_new``; returns the memory (a larger copy when the record was full)."""
        lay = self.layout
        R, head, n = lay.header(mem)
        t, s = lay.columns(mem)[:2]
        # records before the interval holding s_new - 1 (the entry point of the particle leaving
        # now, which only moves forward) or older than the age cutoff; the newest always stays
        keep_s = self._count_up_to(s, head, n, s_new - 1.0) - 1
        keep_t = self._count_up_to(t, head, n, t_new - AGE_CUTOFF / self.lam_min) - 1
        drop = min(max(keep_s, keep_t, 0), n - 1)
        head, n = (head + drop) % R, n - drop
        mem[1], mem[2] = head, n
        if n == R:
            mem = self.relayout(mem, 2 * R)
            R, head = 2 * R, 0
        i = (head + n) % R
        t, s, c, Ycol, dYcol = lay.columns(mem)
        t[i], s[i], c[i] = t_new, s_new, c_new
        Ycol[:, i], dYcol[:, i] = Y, dY
        mem[2] = n + 1
        return mem

    def relayout(self, mem, capacity: int) -> np.ndarray:
        """A copy of the frame memory with a record of ``capacity`` entries (>= those in use), its
        live entries moved to the front in order."""
        lay = self.layout
        R, head, n = lay.header(mem)
        if capacity < n:
            raise ValueError(f"record capacity {capacity} below the {n} entries in use")
        out = np.zeros(lay.size(capacity))
        out[:lay.ring] = mem[:lay.ring]
        out[0], out[1] = capacity, 0
        order = (head + np.arange(n)) % R
        for old, new in zip(lay.columns(mem), lay.columns(out)):
            new[..., :n] = old[..., order]
        return out

    def reserve(self, mem, extra: int) -> np.ndarray:
        """The memory with room for ``extra`` more record entries (the same array when it has)."""
        R, _, n = self.layout.header(mem)
        return mem if R >= n + extra else self.relayout(mem, n + extra)

    def live_records(self, mem) -> dict:
        """The record entries in use, oldest first: {"t", "s", "c": (n,), "Y", "dY": (n_terms, n)}."""
        R, head, n = self.layout.header(mem)
        order = (head + np.arange(n)) % R
        return {name: col[..., order].copy() for name, col in zip(("t", "s", "c", "Y", "dY"),
                                                                  self.layout.columns(mem))}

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

    def square_source(self, ehat, Mz, z1, c):
        """2 lam int e z dx - c (z(1)^2 - z_in^2): the source of d(int z^2)/dtau + 2 lam int z^2."""
        return 2.0 * self.lam * (Mz @ ehat) - c * (z1 * z1 - self.z_in ** 2)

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

    def stage(self, mem, ehat_ref, excitation: Excitation, t0: float, theta: float) -> FrameStage:
        """The frozen data of offset ``theta`` into the step that starts at ``t0``."""
        dsigma = advected_distance(excitation, t0, theta)
        c = check_speed(excitation.at(t0 + theta)[0], t0 + theta)
        y1 = self.trace(mem, t0 + theta, self.newest(mem)[1] + dsigma)
        if not self.integral:
            return FrameStage(c, y1)
        c_ref = check_speed(excitation.at(t0)[0], t0)
        a, w0, w1 = self.weights(theta, dsigma, self.lam)
        Z, W, _, z1 = self.fields(mem)
        S_ref = self.moment_source(ehat_ref, c_ref, z1)
        return FrameStage(c, y1, a * Z + w0 * S_ref, a * W + w0 * (self._lam * ehat_ref), w1)

    def at_stage(self, st: FrameStage, ehat):
        """Integral laws: Z, W (n_terms, K+1) and the outflow trace z1 at the stage strain ``ehat``."""
        W = st.Wf + st.w1 * (self._lam * ehat)
        z1 = self.outflow(W.real, st.y1)
        Z = st.Zf + st.w1 * self.moment_source(ehat, st.c, z1)
        return Z, W, z1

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

    # -- the step's end -------------------------------------------------------------------------
    def commit(self, mem, ehat_ref, ehat_new, block_new, excitation: Excitation, t0: float,
               d: float) -> np.ndarray:
        """The frame memory after the step [t0, t0 + d] (in place, or a larger copy when the record
        had to grow): integral laws advance their fields by the recursion; every law records the
        inflow mismatch at the step end (differential laws from the new state block)."""
        lay = self.layout
        R, head, n = lay.header(mem)
        dsigma = advected_distance(excitation, t0, d)
        c0 = check_speed(excitation.at(t0)[0], t0)
        c_new = check_speed(excitation.at(t0 + d)[0], t0 + d)
        speeds = lay.columns(mem)[2]
        last = (head + n - 1) % R
        if speeds[last] == UNSET_SPEED:
            speeds[last] = c0
        s_new = self.newest(mem)[1] + dsigma
        if self.integral:
            Z0, _, Z2, z10 = self.fields(mem)
            Z, W, z1 = self.at_stage(self.stage(mem, ehat_ref, excitation, t0, d), ehat_new)
            a2, v0, v1 = self.weights(d, 0.0, self._lam2)   # int z^2: real, rate 2 lam
            R_ref = self.square_source(ehat_ref, Z0.real, z10, c0)
            R_new = self.square_source(ehat_new, Z.real, z1, c_new)
            Z2 = (a2[:, 0] * Z2 + v0[:, 0] * R_ref + v1[:, 0] * R_new).real
            self._store_fields(mem, Z, W, Z2, z1)
            A, dA = W.real, self.extended_rate(W, ehat_new, c_new).real
        else:
            _, _, A, B, _ = self.split(block_new)
            dA = self.extended_rate(A + 1j * B, ehat_new, c_new).real
        Y, dY = self.inflow_mismatch(A, dA)
        return self._append(mem, t0 + d, s_new, c_new, Y, dY)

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


def record_reserve(lam_min: float, max_step: float, span: float, n_targets: int) -> int:
    """Record entries a run of ``n_targets`` target times over ``span`` (in tau) can add to the
    live record: at most one per fixed step (ceil(span / max_step) + one per target + the graded
    initial layer), and never more than the steps of the live window AGE_CUTOFF / lam_min, whose
    fixed steps are at least max_step / 2 long (a target closer than max_step adds one short step).
    The Stepper reserves this much before each compiled-kernel call, so the kernel never meets a
    full record (numpy grows it on demand)."""
    window = 2.0 * AGE_CUTOFF / lam_min
    steps = math.ceil(min(span, window) / max_step) + 1
    return steps + n_targets + RECORD_MARGIN


class MaterialFrame:
    """The material-frame law of one StringModel: the right-hand side, the stage and commit of
    the frame memory, the state layout and the diagnostics (``StringModel(frame="material")``).

    Parameters
    ----------
    model : StringModel
        The model it serves (basis, strain, excitation, matrices).
    law : Prony or PronyDifferential
        A law with internal-variable form.
    inflow_strain : float
        Strain at which the material entering at x = 0 is relaxed (default 0); the material in
        the span at the start has the same history. With a nonzero value the c = 0 limit is the
        spatial frame started from z = inflow_strain, not from 0.

    State vector: [f (N), f' (N)] for integral laws; for differential laws followed by one block
    per exponential term [Mz, Sz, A, B (K+1 each), Z2] (see ``TravellingMemory``), K = 2N for the
    local strain and 0 for the span-averaged one. The speed must stay >= 0.
    """

    def __init__(self, model, law: Material, inflow_strain: float = 0.0):
        self.model = model
        self.law = law
        self.spectrum = StrainSpectrum(model.basis if model.local else None)
        self.memory = TravellingMemory(law, self.spectrum, inflow_strain)
        self.layout = self.memory.layout
        self.n_points = 0 if self.memory.integral else self.memory.block_size
        self._k1g = law.k1sq * self.memory.g

    # -- the Stepper's interface ----------------------------------------------------------------
    def initial_block(self) -> np.ndarray:
        return np.zeros(0) if self.memory.integral else self.memory.initial_block()

    def init_history(self, e0: np.ndarray, tau0: float) -> np.ndarray:
        return self.memory.new_memory(self.spectrum.coefficients(e0), tau0)

    def stage_memory(self, history, e_ref, theta: float, tau: float) -> FrameStage:
        ehat_ref = self.spectrum.coefficients(e_ref) if self.memory.integral else None
        return self.memory.stage(history, ehat_ref, self.model.excitation, tau, theta)

    def commit(self, history, tau, e_ref, e_new, y_new, d) -> np.ndarray:
        sp = self.spectrum
        block = None if self.memory.integral else self.model.internal(y_new).ravel()
        ehat_ref = sp.coefficients(e_ref) if self.memory.integral else None
        return self.memory.commit(history, ehat_ref, sp.coefficients(e_new), block,
                                  self.model.excitation, tau, d)

    def linear_rates(self) -> np.ndarray:
        """Diagonal linear part for ETDRK4 on the moment blocks: -lam_i on the moments of term i
        (their rotation c k pi is explicit), -2 lam_i on its int z^2, exactly the rate it relaxes at."""
        L = -np.repeat(self.memory.lam, self.n_points).reshape(self.memory.n_terms, self.n_points)
        L[:, -1] = -2.0 * self.memory.lam
        return L.ravel()

    def memory_values(self, history) -> np.ndarray:
        """The memory's own state for the adaptive error estimate: the integral-law fields Z, W,
        Z2 (empty for differential laws, whose moments are in the state vector)."""
        if not self.memory.integral:
            return np.zeros(0)
        lay = self.layout
        return history[lay.HEADER:lay.ring - self.memory.n_terms]     # all fields but z1

    def snapshot(self, history) -> np.ndarray:
        """A compact copy: the record holds exactly its live entries (for saved states)."""
        _, _, n = self.layout.header(history)
        return self.memory.relayout(history, max(n, 2))

    def canonical(self, history) -> np.ndarray:
        """The memory's values independent of the record's capacity and position: the integral
        fields and the live record entries, oldest first (to compare two memories)."""
        rec = self.memory.live_records(history)
        return np.concatenate([history[self.layout.HEADER:self.layout.ring]]
                              + [rec[k].ravel() for k in ("t", "s", "c", "Y", "dY")])

    # -- right-hand side ------------------------------------------------------------------------
    def rhs(self, tau, y, st: FrameStage) -> np.ndarray:
        model, mem = self.model, self.memory
        n = model.n_modes
        f, g = y[:n], y[n:2 * n]
        c, dc, T = model.excitation.at(tau)
        e, vx = model.strain(f)
        ehat = self.spectrum.coefficients(e)
        if mem.integral:
            Z, _, _ = mem.at_stage(st, ehat)
            Mz, rates = Z.real, None
        else:
            rates, Mz = mem.rates(model.internal(y).ravel(), ehat, st.c, st.y1)
        q = self._force(f, e, vx, Mz)
        acc = q - model._G @ (2.0 * c * g + dc * f) - ((T - c * c) * model._K) * f
        parts = [g, acc] if rates is None else [g, acc, rates]
        return np.concatenate(parts)

    def _force(self, f, e, vx, Mz):
        model = self.model
        if model.local:
            s = self.law.k1sq * e - self._k1g @ self.spectrum.projection(Mz)
            return model._P @ (s * vx)
        s_bar = self.law.k1sq * e[0] - float(self._k1g @ Mz[:, 0])
        return -s_bar * model._K * f

    # -- diagnostics ----------------------------------------------------------------------------
    def fields(self, y, history):
        """Moments Mz, sine moments Sz (n_terms, K+1), int z^2 and outflow trace z(1) (n_terms,)
        at a step boundary (the newest record entry's time and advected distance)."""
        mem = self.memory
        if mem.integral:
            Z, _, Z2, z1 = mem.fields(history)
            return Z.real, Z.imag, Z2, z1
        y1 = mem.trace(history, *mem.newest(history))
        Mz, Sz, A, _, Z2 = mem.split(self.model.internal(y).ravel())
        return Mz, Sz, Z2, mem.outflow(A, y1)

    def budget(self, tau, y, history) -> dict:
        """Energy W and the rates of its budget at a step boundary: ``W``, ``dissipation``,
        ``flux`` (stored energy of the relaxing terms carried out at x = 1 minus in at x = 0) and
        ``volume`` (c int s_v e_x dx); at constant c and T, dW/dtau = -dissipation - flux + volume."""
        model = self.model
        n = model.n_modes
        f, g = y[:n], y[n:2 * n]
        c, _, T = model.excitation.at(tau)
        e, _ = model.strain(f)
        ehat = self.spectrum.coefficients(e)
        Mz, Sz, Z2, z1 = self.fields(y, history)
        stored, dis, flux, vol = self.memory.energy_terms(e, ehat, Mz, Sz, Z2, z1, c)
        W = 0.25 * float(g @ g) + 0.25 * (T - c * c) * float(model._K @ (f * f)) + stored
        return {"W": W, "dissipation": dis, "flux": flux, "volume": vol}

    def mean_stress(self, y, history) -> float:
        model = self.model
        e, _ = model.strain(y[:model.n_modes])
        Mz = self.fields(y, history)[0]
        e_mean = float(model.basis.integrate(e)) if model.local else float(e[0])
        return self.law.k1sq * e_mean - float(self._k1g @ Mz[:, 0])

    def end_stress(self, y, history) -> tuple[float, float]:
        """Stress at the supports as the Galerkin force sees it: k1^2 e - sum_i k1^2 g_i zhat_i at
        x = 0 and 1, zhat the L2 projection of the moments (the unresolved part of a thin inflow
        layer is not in it; at c = 0 it is the spatial frame's); the span average for the averaged
        strain."""
        model = self.model
        if not model.local:
            s = self.mean_stress(y, history)
            return s, s
        e, _ = model.strain(y[:model.n_modes])
        Mz = self.fields(y, history)[0]
        s = self.law.k1sq * e - self._k1g @ self.spectrum.projection(Mz)
        return float(s[0]), float(s[-1])


def prescribed_strain_run(law: Material, n_modes: int, ehat, excitation: Excitation, tau_end: float,
                          n_steps: int, inflow_strain: float = 0.0):
    """Advance the material-frame memory of ``law`` under a prescribed strain history.

    The unit check of the discretisation (docs/material_frame.md): no string, the strain
    e(x, tau) = sum_k ehat(tau)[k] cos(k pi x) of degree <= 2 N is given, and the moments and the
    outflow trace at tau_end come out. It drives the same stage, rate and commit operations as
    ``StringModel(frame="material")``; integral laws by their step rule, differential laws by RK4.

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
    spectrum = StrainSpectrum(SineBasis(n_modes))
    mem = TravellingMemory(law, spectrum, inflow_strain)
    K1 = mem.n_coeff

    def coeff(t):
        out = np.zeros(K1)
        v = np.asarray(ehat(t), float)
        out[:v.size] = v
        return out

    memory = mem.new_memory(coeff(0.0), 0.0)
    block = None if mem.integral else mem.initial_block()
    d = tau_end / n_steps
    for k in range(n_steps):
        t = k * d
        if not mem.integral:
            def rate(theta, b):
                st = mem.stage(memory, None, excitation, t, theta)
                return mem.rates(b, coeff(t + theta), st.c, st.y1)[0]

            k1 = rate(0.0, block)
            k2 = rate(0.5 * d, block + 0.5 * d * k1)
            k3 = rate(0.5 * d, block + 0.5 * d * k2)
            k4 = rate(d, block + d * k3)
            block = block + (d / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
        memory = mem.commit(memory, coeff(t), coeff(t + d), block, excitation, t, d)
    if mem.integral:
        Z, _, Z2, z1 = mem.fields(memory)
        return {"Mz": Z.real.copy(), "Sz": Z.imag.copy(), "Z2": Z2.copy(), "z1": z1.copy()}
    Mz, Sz, A, _, Z2 = mem.split(block)
    y1 = mem.trace(memory, tau_end, mem.newest(memory)[1])
    return {"Mz": Mz.copy(), "Sz": Sz.copy(), "Z2": Z2.copy(), "z1": mem.outflow(A, y1)}
