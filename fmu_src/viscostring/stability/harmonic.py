"""Monodromy matrices of many Harmonic excitation points at once (the unit of work of a chart).

c = b0 + b1 sin(Omega0 tau), T^ = 1 + nu cos(Omega_f tau). The step count of a point depends on
that point only (quantized to a ladder so that points share batches), so a chart computed in
chunks, serially or on a cluster, is bitwise the same.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.excitation import Harmonic
from .magnus import MAGNUS_STEP_NORM, MIN_STEPS_PER_CYCLE, ladder, propagate
from .operator import LinearizedString

#: Names of the Harmonic parameters that a chart may vary.
PARAMETERS = ("b0", "b1", "Omega0", "nu", "Omega_f")


def _as_points(**values) -> dict[str, np.ndarray]:
    """Broadcast the five Harmonic parameters to flat float arrays of one length, validated."""
    arrays = np.broadcast_arrays(*(np.asarray(values[k], float) for k in PARAMETERS))
    out = {k: a.ravel().copy() for k, a in zip(PARAMETERS, arrays)}
    for k, a in out.items():
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{k} must be finite, got {a[~np.isfinite(a)][:3]!r}")
    for k in ("Omega0", "Omega_f"):
        if np.any(out[k] < 0.0):
            raise ValueError(f"{k} must be >= 0, got {out[k][out[k] < 0.0][:3]!r}")
    if np.any(np.abs(out["nu"]) >= 1.0):
        raise ValueError(f"nu must lie in (-1, 1) so that the tension stays positive, got "
                         f"{out['nu'][np.abs(out['nu']) >= 1.0][:3]!r}")
    return out


def harmonic_period(b0=0.0, b1=0.0, Omega0=0.0, nu=0.0, Omega_f=0.0) -> float:
    """Period of the Harmonic excitation, also when both amplitudes vanish (then 2 pi / frequency).

    Raises ValueError if no positive frequency is given or the two frequencies are incommensurate
    (Harmonic.period() returns None).
    """
    per = Harmonic(b0=b0, b1=b1, Omega0=Omega0, nu=nu, Omega_f=Omega_f).period()
    if per is not None:
        return per
    active = [w for w, a in ((Omega0, b1), (Omega_f, nu)) if a != 0.0 and w > 0.0]
    if len(active) == 2:
        raise ValueError(f"Omega0 = {Omega0!r} and Omega_f = {Omega_f!r} are not commensurate "
                         "(ratio p/q with q <= 64): the excitation has no period")
    freqs = [w for w in (Omega0, Omega_f) if w > 0.0]
    if not freqs:
        raise ValueError("a period needs Omega0 > 0 or Omega_f > 0 (or pass period=...)")
    return 2.0 * math.pi / max(freqs)


def step_counts(system: LinearizedString, points: dict, periods: np.ndarray) -> np.ndarray:
    """Magnus steps per period for each point (see MAGNUS_STEP_NORM, MIN_STEPS_PER_CYCLE)."""
    c_max = np.abs(points["b0"]) + np.abs(points["b1"])
    t_max = 1.0 + np.abs(points["nu"])
    by_norm = periods * system.norm_bound(c_max, t_max) / MAGNUS_STEP_NORM
    w_max = np.maximum(np.where(points["b1"] != 0.0, points["Omega0"], 0.0),
                       np.where(points["nu"] != 0.0, points["Omega_f"], 0.0))
    by_cycle = MIN_STEPS_PER_CYCLE * periods * w_max / (2.0 * math.pi)
    return ladder(np.ceil(np.maximum(by_norm, by_cycle)))


def _harmonic_coefficients(points: dict, index: np.ndarray):
    b0, b1, w0 = points["b0"][index], points["b1"][index], points["Omega0"][index]
    nu, wf = points["nu"][index], points["Omega_f"][index]

    def coefficients(tau):
        return b0 + b1 * np.sin(w0 * tau), 1.0 + nu * np.cos(wf * tau)

    return coefficients


@dataclass
class BatchMonodromy:
    """Monodromy matrices of many Harmonic parameter points.

    Attributes
    ----------
    canonical : ndarray, shape (P, 2N, 2N)
        Monodromy in balanced canonical coordinates (same eigenvalues as in (f, f')).
    periods : ndarray, shape (P,)
        Period of each point.
    steps : ndarray of int, shape (P,)
        Magnus steps used per point.
    points : dict of ndarray
        The five parameters per point (flat).
    """

    system: LinearizedString
    canonical: np.ndarray
    periods: np.ndarray
    steps: np.ndarray
    points: dict


def monodromy_batch(n_modes: int | LinearizedString, *, b0=0.0, b1=0.0, Omega0=0.0, nu=0.0, Omega_f=0.0,
                    period=None, steps=None, batch_size: int = 256) -> BatchMonodromy:
    """Monodromy matrices of c = b0 + b1 sin(Omega0 tau), T^ = 1 + nu cos(Omega_f tau) at many points.

    Parameters
    ----------
    n_modes : int or LinearizedString
        Mode count N (or a prebuilt system).
    b0, b1, Omega0, nu, Omega_f : float or array_like
        Harmonic parameters, broadcast against each other to P points.
    period : float or array_like, optional
        Integration period per point; default from :func:`harmonic_period`.
    steps : int, optional
        Fixed Magnus step count per period for every point (default: the step-size rule).
    batch_size : int
        Points integrated together (stacked matmul); about 256 is fastest for N <= 16.

    Returns
    -------
    BatchMonodromy
    """
    system = n_modes if isinstance(n_modes, LinearizedString) else LinearizedString(n_modes)
    points = _as_points(b0=b0, b1=b1, Omega0=Omega0, nu=nu, Omega_f=Omega_f)
    size = points["b0"].shape[0]
    if period is None:
        periods = np.array([harmonic_period(*(points[k][i] for k in PARAMETERS)) for i in range(size)])
    else:
        periods = np.broadcast_to(np.asarray(period, float), (size,)).copy()
        if not np.all(np.isfinite(periods) & (periods > 0.0)):
            raise ValueError(f"period must be finite and > 0, got {period!r}")
    if steps is None:
        counts = step_counts(system, points, periods)
    else:
        if int(steps) < 1:
            raise ValueError(f"steps must be an integer >= 1, got {steps!r}")
        counts = np.full(size, int(steps))
    batch_size = int(batch_size)
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size!r}")
    dim = 2 * system.n_modes
    out = np.empty((size, dim, dim))
    for n in np.unique(counts):
        members = np.flatnonzero(counts == n)
        for start in range(0, members.size, batch_size):
            idx = members[start:start + batch_size]
            out[idx] = propagate(system, _harmonic_coefficients(points, idx), periods[idx], int(n))
    return BatchMonodromy(system, out, periods, counts, points)
