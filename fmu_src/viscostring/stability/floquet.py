"""Floquet multipliers, growth rates and the modes that take part, for batches and single excitations.

Multipliers are those of the monodromy in (f, f') at tau = 0 (a similarity transform of the
canonical one, since c is periodic). Growth rate = ln max|mu| / period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..core.excitation import Excitation, Harmonic
from ..core.parameters import check_positive
from .harmonic import BatchMonodromy, harmonic_period, monodromy_batch
from .magnus import MAGNUS_STEP_NORM, MIN_STEPS_PER_CYCLE, ladder, propagate
from .operator import LinearizedString

#: A point is called unstable when ln max|mu| exceeds this. Stable multipliers of the computed
#: (symplectic to round-off) monodromy sit on the unit circle to ~1e-13, except at a collision
#: (tongue edge) where a defective double eigenvalue is only determined to ~sqrt(eps) ~ 1e-8;
#: 1e-6 per period stays clear of both and moves a tongue edge by < 1e-9 in frequency for the
#: growth rates of interest (growth ~ sqrt(distance) near an edge).
UNSTABLE_LOG_MULTIPLIER = 1.0e-6


@dataclass
class FloquetSummary:
    """Per-point stability figures (arrays of shape (P,) unless stated).

    Attributes
    ----------
    growth_rate : ln max|mu| / period, 1/tau units (>= 0 up to round-off: undamped system).
    max_multiplier : max |mu|.
    unstable : ln max|mu| > UNSTABLE_LOG_MULTIPLIER.
    multipliers : shape (P, 2N), sorted by decreasing modulus.
    mode : 1-based travelling mode (eigenmode of the unexcited string at the mean speed) carrying
        the largest energy share of the dominant Floquet solution; 0 where stable or undefined.
    second_mode : the next one (summation resonances have two); 0 where stable.
    mode_share : energy share of ``mode``, NaN where undefined.
    sine_mode : 1-based sine mode sin(n pi x) with the largest share of the modal energy
        |f_n'|^2 + (n pi)^2 |f_n|^2; 0 where stable.
    """

    growth_rate: np.ndarray
    max_multiplier: np.ndarray
    unstable: np.ndarray
    multipliers: np.ndarray
    mode: np.ndarray
    second_mode: np.ndarray
    mode_share: np.ndarray
    sine_mode: np.ndarray
    periods: np.ndarray
    steps: np.ndarray


def summarize(batch: BatchMonodromy, modes: bool = True) -> FloquetSummary:
    """Multipliers, growth rates and participating modes of a :class:`BatchMonodromy`."""
    system = batch.system
    if modes:
        mu, vec = np.linalg.eig(batch.canonical)
    else:
        mu, vec = np.linalg.eigvals(batch.canonical), None
    order = np.argsort(-np.abs(mu), axis=-1, kind="stable")
    mu = np.take_along_axis(mu, order, axis=-1)
    top = np.abs(mu[:, 0])
    log_top = np.log(top)
    growth = log_top / batch.periods
    unstable = log_top > UNSTABLE_LOG_MULTIPLIER
    size = mu.shape[0]
    mode = np.zeros(size, int)
    second = np.zeros(size, int)
    share = np.full(size, np.nan)
    sine = np.zeros(size, int)
    if modes and np.any(unstable):
        idx = np.flatnonzero(unstable)
        z = vec[idx, :, order[idx, 0]]                       # dominant eigenvector, canonical
        shares = travelling_mode_shares(system, batch.points["b0"][idx], z)
        ok = np.all(np.isfinite(shares), axis=-1)
        rank = np.argsort(-np.nan_to_num(shares, nan=-1.0), axis=-1, kind="stable")
        mode[idx] = np.where(ok, rank[:, 0] + 1, 0)
        second[idx] = np.where(ok, rank[:, 1] + 1 if system.n_modes > 1 else 0, 0)
        share[idx] = np.where(ok, np.take_along_axis(shares, rank[:, :1], -1)[:, 0], np.nan)
        sine[idx] = np.argmax(sine_mode_energy(system, batch.points["b0"][idx], z), axis=-1) + 1
    return FloquetSummary(growth, top, unstable, mu, mode, second, share, sine, batch.periods, batch.steps)


def sine_mode_energy(system: LinearizedString, c0, z: np.ndarray) -> np.ndarray:
    """Share of |f_n'|^2 + (n pi)^2 |f_n|^2 per sine mode of canonical vectors z (P, 2N) at speed c0 (P,).

    ``c0`` is the speed at tau = 0 (c(0) = b0 for the Harmonic speed law). Shape (P, N), rows sum to 1.
    """
    n = system.n_modes
    z = np.atleast_2d(z)
    c0 = np.broadcast_to(np.asarray(c0, float), (z.shape[0],))
    f = z[:, :n] * system._unbalance[:n]
    p = z[:, n:] * system._unbalance[n:]
    gf = np.array([system.G @ row for row in f]).reshape(f.shape)   # per row: batch-independent
    df = p - c0[:, None] * gf
    e = np.abs(df) ** 2 + system.K * np.abs(f) ** 2
    return e / e.sum(axis=-1, keepdims=True)


def travelling_mode_shares(system: LinearizedString, c_mean, z: np.ndarray) -> np.ndarray:
    """Energy shares of canonical vectors z (P, 2N) in the travelling modes at mean speed c_mean (P,).

    The unexcited string at speed c has energy H = z.S z / 2 with S = -J A(c, 1), positive
    definite for |c| < 1; A is S-skew-adjoint, so its eigenvectors (frequencies +-omega_k) are
    S-orthogonal and the shares |<v, z>_S|^2 / (<v, v>_S <z, z>_S), summed over the +- pair of
    mode k, add up to 1. Shape (P, N), modes ordered by ascending omega_k; NaN rows where
    |c_mean| >= 1 (no positive energy).
    """
    n = system.n_modes
    z = np.atleast_2d(z)
    c_mean = np.broadcast_to(np.asarray(c_mean, float), (z.shape[0],))
    out = np.full((z.shape[0], n), np.nan)
    for c in np.unique(c_mean):
        rows = np.flatnonzero(c_mean == c)
        if abs(c) >= 1.0:
            continue
        a = system.generator(c, 1.0)
        s = -system.J @ a
        s = 0.5 * (s + s.T)
        lam, v = np.linalg.eig(a)
        freq = lam.imag
        order = np.argsort(np.abs(freq), kind="stable")     # +- pairs adjacent, ascending
        v = v[:, order]
        sv = s @ v
        vnorm = np.einsum("ik,ik->k", v.conj(), sv).real
        for r in rows:                                         # per vector: batch-independent
            zr = z[r]
            proj = zr.conj() @ sv                              # <z, v_k>_S, shape (2N,)
            znorm = (zr.conj() @ (s @ zr)).real
            share = np.abs(proj) ** 2 / vnorm / znorm
            out[r] = share.reshape(n, 2).sum(axis=-1)
    return out


#: Relative mismatch allowed between an Excitation's acceleration and the central difference of
#: its speed (step 1e-5 period: truncation ~1e-10, rounding ~1e-11 relative), since the
#: canonical form takes c' from c(tau).
_ACCELERATION_CONSISTENCY = 1e-6


@dataclass
class FloquetResult:
    """Floquet analysis of one periodic excitation.

    Attributes
    ----------
    monodromy : ndarray, shape (2N, 2N)
        Fundamental matrix of y = [f, f'] over one period from tau = 0.
    multipliers : ndarray, shape (2N,)
        Its eigenvalues, by decreasing modulus.
    period : float
    growth_rate : float
        ln max|mu| / period [1/tau].
    unstable : bool
    eigenvector : ndarray, shape (2N,)
        Dominant Floquet solution at tau = 0 as [f, f'], scaled to unit max entry.
    sine_mode_energy : ndarray, shape (N,)
        Share of |f_n'|^2 + (n pi)^2 |f_n|^2 per sine mode in ``eigenvector``.
    travelling_mode_share : ndarray, shape (N,)
        Energy share per travelling mode of the unexcited string at the mean speed (NaN if
        supercritical). Meaningful for the dominant multiplier when ``unstable``.
    steps : int
        Magnus steps per period.
    mean_speed : float
    left_eigenvector : ndarray, shape (2N,)
        Row w with w @ eigenvector = 1 and w @ (other eigenvectors) = 0: w @ [f, f'](k T) is the
        amplitude of the dominant Floquet solution in any trajectory (see :func:`fit_floquet_growth`).
    """

    monodromy: np.ndarray
    multipliers: np.ndarray
    period: float
    growth_rate: float
    unstable: bool
    eigenvector: np.ndarray
    sine_mode_energy: np.ndarray
    travelling_mode_share: np.ndarray
    steps: int
    mean_speed: float = field(default=0.0)
    left_eigenvector: np.ndarray | None = None

    @property
    def exponents(self) -> np.ndarray:
        """Floquet exponents ln(mu) / period (complex, shape (2N,), principal branch)."""
        return np.log(self.multipliers.astype(complex)) / self.period

    @property
    def dominant_mode(self) -> int:
        """1-based travelling mode with the largest share in the dominant solution (0 if undefined)."""
        s = self.travelling_mode_share
        return int(np.nanargmax(s)) + 1 if np.any(np.isfinite(s)) else 0


def _excitation_coefficients(excitation: Excitation):
    def coefficients(tau):
        vals = np.array([excitation.at(float(t))[::2] for t in np.ravel(tau)])
        return vals[:, 0], vals[:, 1]
    return coefficients


def _check_acceleration(excitation: Excitation, period: float) -> None:
    d = 1e-5 * period
    for t in (np.arange(6) + 0.1) * period / 6.0:
        t = float(t)
        c, dc, _ = excitation.at(t)
        fd = (excitation.at(t + d)[0] - excitation.at(t - d)[0]) / (2.0 * d)
        scale = max(abs(fd), abs(dc), abs(c) / period, 1e-12)
        if abs(fd - dc) > _ACCELERATION_CONSISTENCY * scale:
            raise ValueError(f"excitation acceleration {dc!r} at tau = {t!r} is not the derivative "
                             f"of its speed ({fd!r}); the Floquet analysis takes c' = dc/dtau")


def floquet(excitation: Excitation, n_modes: int, period: float | None = None,
            steps: int | None = None) -> FloquetResult:
    """Monodromy, multipliers, growth rate and participating modes of one periodic excitation.

    Parameters
    ----------
    excitation : Excitation
        Harmonic (vectorized path) or any Excitation whose acceleration is the derivative of its
        speed (e.g. Constant, Function).
    n_modes : int
        Galerkin modes N.
    period : float, optional
        Default ``excitation.period()`` (for a Harmonic with a zero amplitude, 2 pi over the
        given frequency); required for non-periodic (e.g. Constant) excitations.
    steps : int, optional
        Magnus steps per period (default from MAGNUS_STEP_NORM).

    Returns
    -------
    FloquetResult
    """
    system = LinearizedString(n_modes)
    if period is None and isinstance(excitation, Harmonic):
        period = harmonic_period(excitation.b0, excitation.b1, excitation.Omega0, excitation.nu,
                                 excitation.Omega_f)
    if period is None:
        period = excitation.period()
        if period is None:
            raise ValueError("excitation has no period; pass period=... (any positive time works "
                             "for a constant excitation)")
    period = check_positive("period", period)
    if isinstance(excitation, Harmonic):
        batch = monodromy_batch(system, b0=excitation.b0, b1=excitation.b1, Omega0=excitation.Omega0,
                                nu=excitation.nu, Omega_f=excitation.Omega_f, period=period, steps=steps)
        y, n_steps = batch.canonical[0], int(batch.steps[0])
        c_mean = excitation.b0
    else:
        _check_acceleration(excitation, period)
        taus = np.linspace(0.0, period, 65)[:-1]
        cs = np.array([excitation.at(t)[0] for t in taus])
        ts = np.array([excitation.at(t)[2] for t in taus])
        if steps is None:
            rho = system.norm_bound(np.abs(cs).max(), ts.max())
            # unknown spectral content: at least MIN_STEPS_PER_CYCLE per period
            n_steps = int(ladder(np.ceil(max(period * rho / MAGNUS_STEP_NORM, MIN_STEPS_PER_CYCLE))))
        else:
            n_steps = int(steps)
        y = propagate(system, _excitation_coefficients(excitation), np.array([period]), n_steps)[0]
        c_mean = float(cs.mean())
    c0 = excitation.at(0.0)[0]
    s = system.to_velocity(c0)
    mono = s @ y @ np.linalg.inv(s)
    mu, vec = np.linalg.eig(y)
    order = np.argsort(-np.abs(mu), kind="stable")
    mu, vec = mu[order], vec[:, order]
    z = vec[:, 0]
    top = abs(mu[0])
    right = s @ vec
    right[:, 0] /= right[np.argmax(np.abs(right[:, 0])), 0]
    ev = right[:, 0]
    left = np.linalg.inv(right)[0]                   # left @ ev = 1, left @ (other eigvecs) = 0
    return FloquetResult(
        monodromy=mono, multipliers=mu, period=period, growth_rate=math.log(top) / period,
        unstable=bool(math.log(top) > UNSTABLE_LOG_MULTIPLIER), eigenvector=ev, left_eigenvector=left,
        sine_mode_energy=sine_mode_energy(system, c0, z[None])[0],
        travelling_mode_share=travelling_mode_shares(system, c_mean, z[None])[0],
        steps=n_steps, mean_speed=c_mean)


def monodromy(excitation: Excitation, n_modes: int, period: float | None = None,
              steps: int | None = None) -> np.ndarray:
    """Monodromy matrix (2N, 2N) of y = [f, f'] over one period; see :func:`floquet`."""
    return floquet(excitation, n_modes, period, steps).monodromy
