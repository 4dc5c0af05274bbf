"""Independent checks of the Floquet results: linear transients (scipy DOP853) and growth-rate fits."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from ..core.excitation import Excitation
from .floquet import FloquetResult
from .operator import LinearizedString

def linear_transient(excitation: Excitation, n_modes: int, f0, df0, tau_eval, rtol: float = 1e-10,
                     atol: float = 1e-14):
    """Integrate the linear Galerkin system in (f, f') with scipy's DOP853 (independent of Magnus).

    Returns (f, df) of shape (K, N) at ``tau_eval`` (starting at tau_eval[0]).
    """
    system = LinearizedString(n_modes)
    n = system.n_modes
    G, K = system.G, system.K
    f0 = np.broadcast_to(np.asarray(f0, float), (n,))
    df0 = np.broadcast_to(np.asarray(df0, float), (n,))
    tau_eval = np.asarray(tau_eval, float)

    def rhs(tau, y):
        f, v = y[:n], y[n:]
        c, dc, T = excitation.at(tau)
        return np.concatenate([v, -2.0 * c * (G @ v) - dc * (G @ f) - (T - c * c) * K * f])

    sol = solve_ivp(rhs, (tau_eval[0], tau_eval[-1]), np.concatenate([f0, df0]), method="DOP853",
                    t_eval=tau_eval, rtol=rtol, atol=atol)
    if not sol.success:
        raise RuntimeError(f"linear transient failed: {sol.message}")
    return sol.y[:n].T, sol.y[n:].T


def modal_amplitude(f: np.ndarray, df: np.ndarray) -> np.ndarray:
    """sqrt(sum_n |f_n'|^2 + (n pi)^2 f_n^2) per row of (K, N) arrays: an energy-like amplitude."""
    n = f.shape[-1]
    k = (np.arange(1, n + 1) * np.pi) ** 2
    return np.sqrt(np.sum(df ** 2 + k * f ** 2, axis=-1))


def fit_floquet_growth(result: FloquetResult, tau: np.ndarray, f: np.ndarray, df: np.ndarray,
                       window=None) -> tuple[float, np.ndarray, np.ndarray]:
    """Growth rate of the dominant Floquet component of a trajectory (e.g. a nonlinear run).

    At the stroboscopic times k T the amplitude a_k = w @ [f, f'] (w the left eigenvector) obeys
    a_{k+1} = mu a_k exactly while the dynamics is linear, whatever else the state contains; a
    complex pair (mu, conj mu) would otherwise beat in any norm. Returns (rate [1/tau], k T,
    |a_k|), the rate from a least-squares line through ln |a_k| for k T in ``window``.
    ``tau`` must contain the multiples of the period (to 1e-9 relative).
    """
    if result.left_eigenvector is None:
        raise ValueError("result has no left eigenvector (use stability.floquet)")
    tau = np.asarray(tau, float)
    T = result.period
    k = np.round(tau / T)
    strobe = np.flatnonzero(np.abs(tau - k * T) <= 1e-9 * max(T, abs(tau[-1])))
    n = f.shape[-1]
    w = result.left_eigenvector
    m = min(n, w.size // 2)
    y = np.concatenate([f[strobe, :m], df[strobe, :m]], axis=-1)
    wv = np.concatenate([w[:m], w[w.size // 2:w.size // 2 + m]])
    amp = np.abs(y @ wv)
    t = tau[strobe]
    lo, hi = (t[0], t[-1]) if window is None else window
    sel = (t >= lo) & (t <= hi) & (amp > 0)
    if sel.sum() < 3:
        raise ValueError(f"window {window!r} must hold at least 3 multiples of the period {T!r}")
    return float(np.polyfit(t[sel], np.log(amp[sel]), 1)[0]), t, amp


def fit_growth_rate(tau: np.ndarray, amplitude: np.ndarray, period: float, window=None) -> float:
    """Exponential growth rate of ``amplitude`` from the per-period maxima in ``window`` (tau range).

    The maxima over each full period remove the periodic modulation of a Floquet solution; a
    least-squares line through their logarithms gives the rate [1/tau].
    """
    tau = np.asarray(tau, float)
    amplitude = np.asarray(amplitude, float)
    lo, hi = (tau[0], tau[-1]) if window is None else window
    k = np.floor((tau - tau[0]) / period).astype(int)
    sel = (tau >= lo) & (tau <= hi)
    ks = np.unique(k[sel])
    ks = ks[[np.all(sel[k == j]) and np.count_nonzero(k == j) > 1 for j in ks]]
    if ks.size < 3:
        raise ValueError(f"window {window!r} must hold at least 3 full periods of {period!r}")
    t_mid = np.array([tau[k == j].mean() for j in ks])
    peaks = np.array([amplitude[k == j].max() for j in ks])
    slope = np.polyfit(t_mid, np.log(peaks), 1)[0]
    return float(slope)
