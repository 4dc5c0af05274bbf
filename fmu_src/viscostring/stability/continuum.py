"""The continuum (N -> infinity) verdict under speed fluctuation: the exact round-trip map of the waves."""

from __future__ import annotations

import numpy as np

from .charts import ChartSpec

def round_trip_map(b0, b1, Omega0, trips: int = 2000, transient: int = 500):
    """Exact continuum (N -> infinity) stability of the linear string under c = b0 + b1 sin(Omega0 tau), T^ = 1.

    With T^ = 1 the linear operator factors, (d_t + (c+1) d_x)(d_t + (c-1) d_x) V = 0 (c depends
    on tau only), so V = F(x - X+(tau)) + G(x - X-(tau)), X+- = int_0^tau c +- tau. A wave leaving
    x = 0 at tau returns there, after reflections at x = 1 and x = 0, at R(tau) with
    int_tau^t1 (1 + c) = 1 and int_t1^R (1 - c) = 1. R is the lift of a circle map (period
    2 pi / Omega0). Where it is phase-locked (rational rotation number) pulses are compressed
    onto the attracting orbit by R'(tau) per round trip, and the energy grows like 1 / prod R':
    the amplitude growth rate (in the energy norm, comparable with a Floquet growth rate) is
    -<ln R'> / (2 <R - tau>). Where it is not locked, nothing grows.

    Parameters
    ----------
    b0, b1, Omega0 : float or array_like (broadcast), with |b0| + |b1| < 1 (subcritical always).
    trips : int
        Round trips averaged (after ``transient`` round trips discarded).

    Returns
    -------
    rotation : ndarray
        Mean round-trip time in excitation periods (integer/rational where locked).
    growth_rate : ndarray
        Continuum amplitude growth rate [1/tau] (~0 up to O(1/trips) where not locked).
    """
    b0, b1, w = (np.asarray(v, float) for v in np.broadcast_arrays(b0, b1, Omega0))
    shape = b0.shape
    b0, b1, w = b0.ravel(), b1.ravel(), w.ravel()
    if np.any(np.abs(b0) + np.abs(b1) >= 1.0):
        raise ValueError("round_trip_map needs |b0| + |b1| < 1 (subcritical at every instant)")
    if np.any(w <= 0.0):
        raise ValueError("Omega0 must be > 0")
    c = lambda t: b0 + b1 * np.sin(w * t)
    P = lambda t: b0 * t + (b1 / w) * (1.0 - np.cos(w * t))

    def solve(t_from, sign):
        # int_{t_from}^{t} (1 + sign c) = 1 by Newton from the constant-speed guess (monotone, convex-safe)
        target = t_from + sign * P(t_from) + 1.0
        t = t_from + 1.0 / (1.0 + sign * b0)
        for _ in range(50):
            g = t + sign * P(t) - target
            t_new = t - g / (1.0 + sign * c(t))
            if np.all(np.abs(t_new - t) <= 1e-14 * np.maximum(1.0, np.abs(t_new))):
                t = t_new
                break
            t = t_new
        return t

    def trip(tau):
        t1 = solve(tau, 1.0)
        t2 = solve(t1, -1.0)
        log_d = (np.log1p(c(tau)) - np.log1p(c(t1)) + np.log1p(-c(t1)) - np.log1p(-c(t2)))
        return t2, log_d

    tau = np.zeros_like(b0)
    for _ in range(int(transient)):
        tau, _ = trip(tau)
    start = tau.copy()
    total = np.zeros_like(b0)
    for _ in range(int(trips)):
        tau, log_d = trip(tau)
        total += log_d
    span = tau - start
    rotation = span / trips / (2 * np.pi / w)
    growth = -total / (2.0 * span)
    return rotation.reshape(shape), growth.reshape(shape)


#: A continuum round-trip growth rate above this (1/tau) counts as locked/unstable; unlocked maps
#: give |rate| < 1e-3 after 1000 round trips (measured max 9.4e-4 over a 100 x 100 speed chart,
#: an O(1/trips) average of a bounded sum).
CONTINUUM_GROWTH_TOL = 1e-3


def continuum_chart(spec: ChartSpec, trips: int = 1000, transient: int = 300) -> dict[str, np.ndarray]:
    """:func:`round_trip_map` on every point of a speed-fluctuation chart (the N -> infinity answer).

    Valid where nu = 0 (tension constant), b1 != 0, Omega0 > 0 and |b0| + |b1| < 1; elsewhere NaN.
    Returns arrays of shape spec.shape: ``rotation`` (round trip in excitation periods),
    ``growth_rate`` (continuum amplitude growth, energy norm) and ``unstable``
    (growth_rate > CONTINUUM_GROWTH_TOL).
    """
    pts = spec.point_arrays(np.arange(spec.shape[0]))
    ok = ((pts["nu"] == 0.0) & (pts["b1"] != 0.0) & (pts["Omega0"] > 0.0)
          & (np.abs(pts["b0"]) + np.abs(pts["b1"]) < 1.0))
    rot = np.full(ok.shape, np.nan)
    g = np.full(ok.shape, np.nan)
    if ok.any():
        rot[ok], g[ok] = round_trip_map(pts["b0"][ok], pts["b1"][ok], pts["Omega0"][ok], trips, transient)
    shape = spec.shape
    return {"rotation": rot.reshape(shape), "growth_rate": g.reshape(shape),
            "unstable": (np.nan_to_num(g, nan=0.0) > CONTINUUM_GROWTH_TOL).reshape(shape)}
