"""Instability tongues: measured edges, centre, half-width and growth; first-order theory (docs/model.md 7.5)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.parameters import check_finite, check_mode_count, check_positive
from .floquet import summarize
from .harmonic import PARAMETERS, monodromy_batch
from .operator import LinearizedString

@dataclass(frozen=True)
class Tongue:
    """An instability interval in one frequency at fixed amplitude.

    centre, half_width : float (frequency units); growth_rate : float at the centre [1/tau];
    edges : (low, high) or None for the theory.
    """

    centre: float
    half_width: float
    growth_rate: float
    edges: tuple | None = None


def tension_tongue_theory(n: int, b0: float, nu: float) -> Tongue:
    """First-order (in nu) principal tongue of mode n under T^ = 1 + nu cos(Omega_f tau), c = b0.

    docs/model.md 7.5: centre 2 n pi (1 - b0^2), half-width nu |sin(n pi b0)| / (2 b0), growth rate
    nu |sin(n pi b0)| / (4 b0) at the centre; b0 -> 0 gives the Mathieu values n pi nu / 2 and
    n pi nu / 4.
    """
    n = check_mode_count("n", n)
    b0 = check_finite("b0", b0)
    nu = abs(check_finite("nu", nu))
    coupling = n * math.pi if b0 == 0.0 else abs(math.sin(n * math.pi * b0)) / abs(b0)
    return Tongue(centre=2.0 * n * math.pi * (1.0 - b0 ** 2), half_width=nu * coupling / 2.0,
                  growth_rate=nu * coupling / 4.0)


def _travelling_overlap(k: np.ndarray, j: np.ndarray, c: float) -> np.ndarray:
    """D_kj = int_0^1 conj(phi_k) phi_j'' dx for phi_k = sin(k pi x) exp(i k pi c x), k, j != 0.

    phi_k' = k pi [(1+c)/2 e^{i k pi (c+1) x} + (1-c)/2 e^{i k pi (c-1) x}], and D_kj =
    -int conj(phi_k') phi_j' (the phi vanish at both ends), a sum of four exponential integrals.
    """
    out = np.zeros(np.broadcast(k, j).shape, complex)
    for sk, ak in ((1.0, 0.5 * (1 + c)), (-1.0, 0.5 * (1 - c))):
        for sj, aj in ((1.0, 0.5 * (1 + c)), (-1.0, 0.5 * (1 - c))):
            theta = np.pi * (j * (c + sj) - k * (c + sk))
            small = np.abs(theta) < 1e-12
            e = np.where(small, 1.0 + 0j, (np.exp(1j * theta) - 1.0) / (1j * np.where(small, 1.0, theta)))
            out += ak * aj * e
    return -(k * j * np.pi ** 2) * out


def tension_tongue_ladder(n: int, b0: float, nu: float, rungs: int = 12) -> Tongue:
    """First-order averaging of the continuum string for the principal tension tongue of mode n.

    The travelling modes phi_k = sin(k pi x) exp(i k pi b0 x), omega_k = k pi (1 - b0^2), have an
    exactly commensurate spectrum, so at Omega_f = 2 omega_n the tension term couples mode n not
    only to itself (the sum resonance of docs/model.md 7.5, ``rungs=0``) but, through difference
    resonances omega_{k+2n} - omega_k = Omega_f, to the whole ladder k = n (2m + 1), m in Z
    (negative k are the complex conjugates). The averaged amplitudes obey beta' = M beta with

        M_kk = -i k sigma / (2 n),   M_kj = -i omega_k nu D_kj / (2 m_k),  |j - k| = 2 n,

    sigma = Omega_f - 2 omega_n, m_k = (k pi)^2 (1 - b0^2) (Wickert-Mote modal mass), D from
    :func:`_travelling_overlap`. Returns centre, half-width (edges of max Re eig M > 0) and growth
    at the centre, first order in nu; ``rungs`` ladder levels on each side (the result converges
    by rungs ~ 5: b0 = 0.3 gives growth 0.98672 and half-width 1.00478 times the one-rung formula).
    """
    n = check_mode_count("n", n)
    b0 = check_finite("b0", b0)
    nu = abs(check_finite("nu", nu))
    if not abs(b0) < 1.0:
        raise ValueError(f"b0 must lie in (-1, 1) (subcritical), got {b0!r}")
    rungs = int(rungs)
    if rungs < 0:
        raise ValueError(f"rungs must be >= 0, got {rungs!r}")
    if b0 == 0.0 or nu == 0.0:
        return tension_tongue_theory(n, b0, nu)         # modes decouple: the Mathieu tongue
    ks = n * (2 * np.arange(-rungs - 1, rungs + 1) + 1)
    kk, jj = np.meshgrid(ks, ks, indexing="ij")
    omega = ks * np.pi * (1 - b0 ** 2)
    mass = (ks * np.pi) ** 2 * (1 - b0 ** 2)
    couple = np.where(np.abs(jj - kk) == 2 * n,
                      -1j * (omega * nu / (2 * mass))[:, None] * _travelling_overlap(kk, jj, b0), 0.0)

    def growth(sigma):
        m = couple + np.diag(-1j * ks * sigma / (2 * n))
        return float(np.linalg.eigvals(m).real.max())

    g0 = growth(0.0)
    one_rung = tension_tongue_theory(n, b0, nu)
    # edges: bisection on growth > tiny (first order, so edges are symmetric about sigma = 0)
    thresh = 1e-9 * max(g0, 1e-300)
    lo, hi = 0.0, 4.0 * one_rung.half_width
    while growth(hi) > thresh:
        hi *= 2.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if growth(mid) > thresh else (lo, mid)
    return Tongue(centre=one_rung.centre, half_width=0.5 * (lo + hi), growth_rate=g0)


def tongue_edges(n_modes: int, vary: str, inside: float, scan_width: float, *, fixed: dict,
                 rtol: float = 1e-9, samples: int = 16, max_expansions: int = 8) -> tuple[float, float]:
    """Edges of the unstable interval in parameter ``vary`` that contains ``inside``.

    Scans outward from ``inside`` in steps of ``scan_width`` until a stable point brackets each
    edge, then narrows both brackets together by ``samples``-section (one batched monodromy call
    per round) until they are shorter than rtol * |inside|.

    Parameters
    ----------
    n_modes : int
    vary : str
        Parameter name in PARAMETERS (typically "Omega_f" or "Omega0").
    inside : float
        A value inside the tongue (unstable), e.g. the predicted centre.
    scan_width : float
        Outward scan step (e.g. the predicted half-width).
    fixed : dict
        The other Harmonic parameters.
    """
    if vary not in PARAMETERS:
        raise ValueError(f"vary must be one of {PARAMETERS}, got {vary!r}")
    scan_width = check_positive("scan_width", scan_width)
    system = LinearizedString(n_modes)

    def unstable(values):
        pts = dict(fixed)
        pts[vary] = np.asarray(values, float)
        return summarize(monodromy_batch(system, **pts), modes=False).unstable

    if not unstable([inside])[0]:
        raise ValueError(f"{vary} = {inside!r} is not inside an unstable tongue")
    brackets = []
    for sign in (-1.0, 1.0):
        inner = inside
        for _ in range(max_expansions):
            trial = inner + sign * scan_width * (1.0 + np.arange(samples))
            flags = unstable(trial)
            if not flags.all():
                first = int(np.argmin(flags))          # first stable sample going outward
                outer = trial[first]
                inner = trial[first - 1] if first > 0 else inner
                break
            inner = trial[-1]
        else:
            raise ValueError(f"no stable {vary} found within {max_expansions * samples} scan widths "
                             f"of {inside!r}")
        brackets.append([inner, outer])
    tol = rtol * max(abs(inside), scan_width)
    while max(abs(b[1] - b[0]) for b in brackets) > tol:
        trials = [np.linspace(b[0], b[1], samples + 2)[1:-1] for b in brackets]
        flags = unstable(np.concatenate(trials)).reshape(2, samples)
        for b, t, f in zip(brackets, trials, flags):
            # last unstable sample from the inner side, first stable one after it
            k = int(np.argmin(f)) if not f.all() else samples
            b[0], b[1] = (t[k - 1] if k > 0 else b[0]), (t[k] if k < samples else b[1])
    low, high = (0.5 * (b[0] + b[1]) for b in brackets)
    return (min(low, high), max(low, high))


def measure_tongue(n_modes: int, vary: str, inside: float, scan_width: float, *, fixed: dict,
                   rtol: float = 1e-9) -> Tongue:
    """Edges, centre, half-width and the growth rate at the centre of the tongue around ``inside``."""
    low, high = tongue_edges(n_modes, vary, inside, scan_width, fixed=fixed, rtol=rtol)
    centre = 0.5 * (low + high)
    pts = dict(fixed)
    pts[vary] = centre
    g = summarize(monodromy_batch(n_modes, **pts), modes=False).growth_rate[0]
    return Tongue(centre=centre, half_width=0.5 * (high - low), growth_rate=float(g), edges=(low, high))
