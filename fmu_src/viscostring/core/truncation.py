"""A-posteriori estimate of the modal truncation error max_x |w_N - w| / max_x |w_N| (docs/truncation.md).

The estimate has three parts, each derived from the Galerkin equations (docs/truncation.md gives
the derivations and the calibration):

1. the boundary tail. The sine series of any smooth field V with V(0) = V(1) = 0 has coefficients
   b_m = -(2 / (m pi)^3) (V_xx(0) - (-1)^m V_xx(1)) + O(m^-5). For a travelling string the
   equation of motion at a support (V = V_t = V_tt = 0 there) fixes
   V_xx = (2 c V_xt + c' V_x) / (T^ + sigma - c^2), which is not zero for c != 0: the series decays
   only like m^-3 and the missing modes m > N carry an error ~N^-2 in the max norm, concentrated
   within ~0.3/N of the supports. V_x and V_xt at the supports converge fast (their series
   terms fall like m^-2), so the retained modes give this tail without any fit;
2. the interior tail: what the retained top modes hold beyond that boundary law (nonlinear
   harmonics of the local strain, steepening, interior weak discontinuities), measured by a
   power-law fit of the residual spectrum over the upper three quarters of the modes and summed
   beyond N. Its decay exponent decides the regime: below MIN_DECAY_RATE (a slope discontinuity,
   the wave-steepening signature of the local-strain model) no N converges;
3. the drift of the retained modes. The gyroscopic coupling to the missing modes shifts the
   retained frequencies by about omega * (energy of the missing tail / energy) (the Rayleigh
   quotient of the truncated mode), so the retained coefficients drift in phase at that rate; the
   estimate integrates it over time. This part needs memory (one number per part), kept by
   :class:`TruncationMonitor`.

Arithmetic (the definition a compiled re-implementation must reproduce to 1e-13)
---------------------------------------------------------------------------------
Inputs at one time tau: f_n, g_n = f_n' (n = 1..N), speed c, acceleration c' = dc/dtau, tension
ratio T, end stresses (sigma_0, sigma_1) (3 s at x = 0, 1 for the local strain, the uniform s_bar
for the span-averaged one; :func:`end_stress`). Write k_n = n pi, h = N + 1/2, and
K = KAPPA_BOUNDARY = 0.383924 (= max_y y^2 int_y^inf sin(pi v) v^-3 dv, the peak of
sum_{m>N} sin(m pi x) m^-3 times h^2, exact to 0.3 % for N >= 8).

a. Amplitude. For j = 1..8 (AMPLITUDE_INTERVALS / 2) and x_j = j / 16:
   S_o(j) = sum_{n odd} f_n sin(k_n x_j), S_e(j) = sum_{n even} f_n sin(k_n x_j) (so that
   w(x_j) = S_o + S_e and w(1 - x_j) = S_o - S_e);
   amp = max( max_j |S_o + S_e|, max_j |S_o - S_e|, sqrt(0.5 sum_n f_n^2) ).
b. Boundary law. V_x0 = sum k_n f_n, V_x1 = sum (-1)^n k_n f_n, V_xt0 = sum k_n g_n,
   V_xt1 = sum (-1)^n k_n g_n; s_0 = T + sigma_0 - c^2, s_1 = T + sigma_1 - c^2 (if either is
   <= 0: regime "not converging", error = inf, stop);
   A = (2 c V_xt0 + c' V_x0) / s_0, B = (2 c V_xt1 + c' V_x1) / s_1;
   t_b = (2 K / pi^3) max(|A|, |B|) / h^2;  E_b = (4 / pi^4) (A^2 + B^2) / (3 h^3).
c. Interior residual (only for N >= MIN_MODES). J = floor((N - floor(N/4)) / 2) pairs, m0 = N - 2J + 1;
   pair i = 0..J-1 holds modes a = m0 + 2i and a + 1, mu_i = a + 1/2, x_i = ln(mu_i).
   d_m = f_m + (2 / (m pi)^3) (A - (-1)^m B);  q_i = (d_a^2 + d_{a+1}^2) / 2.
   Smoothed powers (memory): on the first call P_i = q_i; afterwards, with dt = tau - tau_prev,
   w = 1 - exp(-dt / MEMORY_TIME), P_i <- P_i + w (q_i - P_i). Without memory (a single call)
   P_i = q_i.
   Resolved pairs: P_i > (NOISE_FLOOR amp)^2. If the top pair (i = J-1) is not resolved, the
   interior is at round-off: p = nan, t_i = 0, E_i = 0. If fewer than 3 pairs are resolved (and the
   top one is): p = nan, regime "not converging" (no measurable decay), t_i = E_i = 0.
   Otherwise, over the K resolved pairs, y_i = ln(P_i) / 2, xbar, ybar their means,
   Sxx = sum (x_i - xbar)^2, p = -sum (x_i - xbar)(y_i - ybar) / Sxx,
   r_i = y_i - ybar + p (x_i - xbar), sigma_p = sqrt(sum r_i^2 / (K - 2) / Sxx);
   C = sum_i sqrt(q_i) mu_i^-p / sum_i mu_i^-2p (instantaneous amplitude at the fitted exponent);
   t_i = C h^(1-p) / (p - 1) if p > 1 else inf;  E_i = pi^2 C^2 h^(3-2p) / (2p - 3) if p > 3/2 else 0.
d. Drift. E = sum (k_n^2 f_n^2 + g_n^2), M = sum (f_n^2 + g_n^2 / k_n^2), omega = sqrt(E / M)
   (0 if M = 0); rate_b = omega E_b / E, rate_i = omega E_i / E (0 if E = 0). With memory:
   D_b <- D_b + (rate_b + rate_b_prev) dt / 2 and the same for D_i (trapezoid between calls;
   D = 0 and rate_prev = rate on the first call). Without memory D_b = D_i = 0.
e. Estimate. error = hypot(t_b, t_i) / amp + D_b + D_i, then max(error, NOISE_FLOOR); the zero
   state (all f, g zero) gives error = 0; amp = 0 with a nonzero tail gives inf.
   absolute_error = error * amp.
f. Regime (N >= MIN_MODES): "converging" unless step b or c said otherwise or
   (p < MIN_DECAY_RATE and t_i > INTERIOR_NEGLIGIBLE * t_b): "not converging".
   N < MIN_MODES: "undetermined" (steps c skipped: t_i = E_i = 0).
g. Mode count for a tolerance tol: for N' >= MIN_MODES, h' = N' + 1/2,
   e(N') = hypot(t_b h^2 / h'^2, t_i (h'/h)^(1-p)) / amp + D_b (h/h')^3 + D_i (h/h')^(2p-3)
   (the t_i and D_i terms are absent when p is nan); the answer is the smallest N' with
   e(N') <= PREDICTION_SAFETY * tol, found by doubling from MIN_MODES and bisection (the terms
   all fall with N' for p > 3/2), None when not converging or when no N' <= MODE_SEARCH_LIMIT
   qualifies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .parameters import check_finite, check_mode_count, check_nonnegative, check_positive

#: Fewest modes for the interior fit: the window then holds >= 4 pairs. Measured: at N = 8
#: (3 pairs) the steepening runs of Fig. 8 are flagged at only 40 % of the times after tau = 1,
#: at N = 10 at 80-99 %, from N = 12 at 100 %.
MIN_MODES = 12
#: Sampling of max_x |w_N| on x = j / 16: a shape dominated by mode n is found to within
#: 1 - cos(n pi / 32) (0.5 % for n = 1, 2 % for n = 2); the L2 norm guards high single modes.
AMPLITUDE_INTERVALS = 16
#: Memory time (in tau) of the smoothed residual spectrum: about one period of the squared
#: amplitudes at c = 0 (the fundamental period is 2); 0.5-2 give the same calibration.
MEMORY_TIME = 1.0
#: Interior decay exponent below which the run is "not converging": coefficients ~m^-2 belong to
#: a slope discontinuity, the shock of the local strain's quasilinear wave equation, which the
#: energy-conserving truncated system cannot represent (its top modes fill up instead).
MIN_DECAY_RATE = 2.0
#: Interior tail below this share of the boundary tail does not decide the regime (the decay of a
#: negligible residual is noise).
INTERIOR_NEGLIGIBLE = 0.1
#: Relative errors below this are round-off (the coefficients carry ~1e-16 relative error,
#: accumulated over ~1e4 steps and summed over N modes).
NOISE_FLOOR = 1e-13
#: max_y y^2 int_y^inf sin(pi v) v^-3 dv (at y = 0.27867): the peak of sum_{m>N} sin(m pi x) / m^3
#: is KAPPA_BOUNDARY / (N + 1/2)^2 to within 0.3 % for N >= 8.
KAPPA_BOUNDARY = 0.383924
#: Largest mode count the prediction searches.
MODE_SEARCH_LIMIT = 1 << 20
#: The predicted mode count aims at an estimate of PREDICTION_SAFETY * tol: the smallest ratio of
#: estimate to measured error in the calibration is 0.74 (docs/truncation.md), and at the worst
#: time of a run the estimate is tight (ratio ~1), so without a margin the rerun lands on tol.
PREDICTION_SAFETY = 0.7

REGIMES = ("converging", "not converging", "undetermined")


@dataclass(frozen=True)
class TruncationEstimate:
    """The estimate at one time (see the module docstring for the arithmetic).

    Attributes
    ----------
    error : float
        Estimated max_x |w_N - w| / max_x |w_N| (relative, >= NOISE_FLOOR; 0 for the zero state;
        inf when there is no restoring stiffness at a support or amp = 0 with a nonzero tail).
    absolute_error : float
        Estimated max_x |w_N - w| in units of the span (nondimensional V = w / L).
    amplitude : float
        max_x |w_N| sampled as in step a.
    boundary_tail, interior_tail : float
        The missing-tail parts t_b / amp and t_i / amp.
    drift : float
        Accumulated phase drift D_b + D_i of the retained modes (0 without memory).
    decay_rate : float
        Fitted exponent p of the interior residual (|d_m| ~ m^-p); nan when not measured.
    decay_rate_error : float
        Standard error of p from the fit residuals (nan when not measured).
    regime : {"converging", "not converging", "undetermined"}
    reason : str
        One line saying why the regime is what it is.
    n_modes : int
    """

    error: float
    absolute_error: float
    amplitude: float
    boundary_tail: float
    interior_tail: float
    drift: float
    decay_rate: float
    decay_rate_error: float
    regime: str
    reason: str
    n_modes: int
    _parts: tuple = field(default=(0.0, 0.0, 0.0, 0.0), repr=False)

    @property
    def converging(self) -> bool:
        """True when the regime is "converging"."""
        return self.regime == "converging"

    def modes_needed(self, tol: float) -> int | None:
        """Predicted smallest mode count (>= MIN_MODES) whose error estimate is at most
        PREDICTION_SAFETY * ``tol`` (step g), or None when not converging or beyond MODE_SEARCH_LIMIT.

        Parameters
        ----------
        tol : float
            Relative tolerance in (NOISE_FLOOR, inf).
        """
        tol = check_finite("tol", tol)
        if not tol > NOISE_FLOOR:
            raise ValueError(f"tol must be > {NOISE_FLOOR:g} (allowed range ({NOISE_FLOOR:g}, inf)), got {tol!r}")
        if self.regime == "not converging" or not math.isfinite(self.error):
            return None
        if self.error == 0.0:
            return MIN_MODES
        t_b, t_i, d_b, d_i = self._parts
        p = self.decay_rate
        h = self.n_modes + 0.5
        interior = math.isfinite(p)

        def predicted(n: int) -> float:
            h2 = n + 0.5
            tb, rest = t_b * (h / h2) ** 2, d_b * (h / h2) ** 3
            ti = 0.0
            if interior:
                ti = t_i * (h2 / h) ** (1.0 - p)
                rest += d_i * (h / h2) ** (2.0 * p - 3.0)
            return math.hypot(tb, ti) / self.amplitude + rest

        target = PREDICTION_SAFETY * tol
        lo = MIN_MODES
        if predicted(lo) <= target:
            return lo
        hi = lo
        while predicted(hi) > target:
            lo, hi = hi, 2 * hi
            if hi > MODE_SEARCH_LIMIT:
                return None
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if predicted(mid) <= target:
                hi = mid
            else:
                lo = mid
        return hi


class _Basis:
    """Per-N constants of the estimate (sine table of step a, window of step c)."""

    def __init__(self, n_modes: int):
        self.n = n = check_mode_count("n_modes", n_modes)
        idx = np.arange(1, n + 1)
        self.k = idx * math.pi
        self.sign = np.where(idx % 2 == 1, -1.0, 1.0)          # (-1)^n
        self.odd = idx % 2 == 1
        j = np.arange(1, AMPLITUDE_INTERVALS // 2 + 1)
        table = np.sin(np.outer(j / AMPLITUDE_INTERVALS, self.k))
        self.sin_odd, self.sin_even = table[:, self.odd], table[:, ~self.odd]
        self.h = n + 0.5
        if n >= MIN_MODES:
            self.pairs = (n - n // 4) // 2
            self.m0 = n - 2 * self.pairs + 1
            m = np.arange(self.m0, n + 1)
            self.window_k3 = (m * math.pi) ** 3
            self.window_sign = np.where(m % 2 == 1, -1.0, 1.0)
            self.mu = self.m0 + 2.0 * np.arange(self.pairs) + 0.5
            self.log_mu = np.log(self.mu)
        else:
            self.pairs = 0


def _as_state(name: str, value, n: int | None) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 1 or arr.size == 0 or (n is not None and arr.size != n):
        want = "a non-empty 1-d array" if n is None else f"a 1-d array of n_modes={n} values"
        raise ValueError(f"{name} must be {want}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()!r}")
    return arr


def _pair_or_scalar(name: str, value) -> tuple[float, float]:
    v = np.atleast_1d(np.asarray(value, dtype=float))
    if v.shape not in ((1,), (2,)):
        raise ValueError(f"{name} must be a number or a pair (x = 0, x = 1), got shape {v.shape}")
    a, b = (float(v[0]), float(v[-1]))
    return check_finite(f"{name}[0]", a), check_finite(f"{name}[1]", b)


@dataclass
class _Memory:
    """What the estimate carries between calls (step c smoothing, step d accumulation)."""

    tau: float
    powers: np.ndarray
    drift_boundary: float = 0.0
    drift_interior: float = 0.0
    rate_boundary: float = 0.0
    rate_interior: float = 0.0


def _estimate(basis: _Basis, f, g, c, dc, tension, end_stress, memory: _Memory | None, tau):
    """Steps a-f for one state; returns (estimate, new memory or None)."""
    n = basis.n
    # a. amplitude
    so = basis.sin_odd @ f[basis.odd]
    se = basis.sin_even @ f[~basis.odd]
    amp = max(float(np.max(np.abs(so + se))), float(np.max(np.abs(so - se))), math.sqrt(0.5 * float(f @ f)))
    # b. boundary law
    s0 = tension + end_stress[0] - c * c
    s1 = tension + end_stress[1] - c * c
    if not (s0 > 0.0 and s1 > 0.0):
        reason = (f"no restoring stiffness at a support: T + sigma - c^2 = {min(s0, s1):.3g} <= 0 "
                  f"(supercritical speed or slack span)")
        est = TruncationEstimate(math.inf, math.inf, amp, math.inf, math.nan, math.nan, math.nan, math.nan,
                                 "not converging", reason, n)
        return est, memory
    kf, kg = basis.k * f, basis.k * g
    a_bnd = (2.0 * c * float(np.sum(kg)) + dc * float(np.sum(kf))) / s0
    b_bnd = (2.0 * c * float(basis.sign @ kg) + dc * float(basis.sign @ kf)) / s1
    h = basis.h
    t_b = (2.0 * KAPPA_BOUNDARY / math.pi ** 3) * max(abs(a_bnd), abs(b_bnd)) / h ** 2
    e_b = (4.0 / math.pi ** 4) * (a_bnd * a_bnd + b_bnd * b_bnd) / (3.0 * h ** 3)
    # c. interior residual
    p = sigma_p = math.nan
    t_i = e_i = 0.0
    regime, reason = "converging", "boundary tail only: the interior residual is at round-off"
    dt = 0.0 if memory is None else tau - memory.tau
    new_memory = None
    if basis.pairs:
        d = f[basis.m0 - 1:] + 2.0 * (a_bnd - basis.window_sign * b_bnd) / basis.window_k3
        q = 0.5 * (d[0::2] ** 2 + d[1::2] ** 2)
        if memory is None:
            powers = q
        else:
            powers = memory.powers + (-math.expm1(-dt / MEMORY_TIME)) * (q - memory.powers)
        new_memory = _Memory(tau, powers)
        resolved = powers > (NOISE_FLOOR * amp) ** 2
        if resolved[-1] and np.count_nonzero(resolved) < 3:
            regime, reason = "not converging", "no measurable decay of the top modes"
        elif resolved[-1]:
            p, sigma_p, cfit = _fit(basis, powers, q, resolved)
            t_i = cfit * h ** (1.0 - p) / (p - 1.0) if p > 1.0 else math.inf
            e_i = math.pi ** 2 * cfit * cfit * h ** (3.0 - 2.0 * p) / (2.0 * p - 3.0) if p > 1.5 else 0.0
            if p < MIN_DECAY_RATE and t_i > INTERIOR_NEGLIGIBLE * t_b:
                regime = "not converging"
                reason = (f"the top modes decay like m^-{p:.2f} (< m^-{MIN_DECAY_RATE:g}): wave steepening "
                          "or no decay, no mode count converges")
            else:
                reason = f"boundary tail m^-3 and interior residual m^-{p:.2f}"
    else:
        regime = "undetermined"
        reason = (f"N = {n} < {MIN_MODES} modes: boundary tail and drift only, the interior spectrum "
                  "(steepening) is not checked")
    # d. drift
    energy = float(kf @ kf + g @ g)
    mass = float(f @ f + (g / basis.k) @ (g / basis.k))
    omega = math.sqrt(energy / mass) if mass > 0.0 else 0.0
    rate_b = omega * e_b / energy if energy > 0.0 else 0.0
    rate_i = omega * e_i / energy if energy > 0.0 else 0.0
    drift_b = drift_i = 0.0
    if memory is not None:
        drift_b = memory.drift_boundary + 0.5 * (rate_b + memory.rate_boundary) * dt
        drift_i = memory.drift_interior + 0.5 * (rate_i + memory.rate_interior) * dt
    if new_memory is None:
        new_memory = _Memory(tau, np.empty(0))
    new_memory.drift_boundary, new_memory.drift_interior = drift_b, drift_i
    new_memory.rate_boundary, new_memory.rate_interior = rate_b, rate_i
    # e. estimate
    tail = math.hypot(t_b, t_i)
    if energy == 0.0:
        error = 0.0
    elif amp == 0.0:
        error = math.inf if tail + drift_b + drift_i > 0.0 else NOISE_FLOOR
    else:
        error = max(NOISE_FLOOR, tail / amp + drift_b + drift_i)
    est = TruncationEstimate(error, error * amp, amp, t_b / amp if amp else math.nan,
                             t_i / amp if amp else math.nan, drift_b + drift_i, p, sigma_p, regime, reason,
                             n, (t_b, t_i, drift_b, drift_i))
    return est, new_memory


def _fit(basis: _Basis, powers, q, resolved):
    """Least-squares exponent of the smoothed pair powers and the instantaneous amplitude."""
    x = basis.log_mu[resolved]
    y = 0.5 * np.log(powers[resolved])
    xc = x - x.mean()
    yc = y - y.mean()
    sxx = float(xc @ xc)
    p = -float(xc @ yc) / sxx
    r = yc + p * xc
    sigma_p = math.sqrt(float(r @ r) / (x.size - 2) / sxx)
    mup = basis.mu[resolved] ** (-p)
    cfit = float(np.sqrt(q[resolved]) @ mup) / float(mup @ mup)
    return p, sigma_p, cfit


def truncation_estimate(f, df, speed: float = 0.0, acceleration: float = 0.0, tension: float = 1.0,
                        end_stress=(0.0, 0.0)) -> TruncationEstimate:
    """Truncation-error estimate of one state, without memory (no drift, no smoothing).

    Parameters
    ----------
    f, df : array_like, shape (N,)
        Modal amplitudes f_n and rates df_n/dtau (nondimensional).
    speed, acceleration : float
        c and dc/dtau at this time.
    tension : float
        Tension ratio T / T0 (> 0).
    end_stress : float or (float, float)
        sigma at x = 0 and x = 1: 3 s(end) for the local strain, the uniform s_bar for the
        span-averaged strain (see :func:`end_stress`); 0 for the linear string.

    Returns
    -------
    TruncationEstimate
        Without the drift part: the missing tail only. Use :class:`TruncationMonitor` along a
        run for the full estimate.
    """
    f = _as_state("f", f, None)
    df = _as_state("df", df, f.size)
    est, _ = _estimate(_Basis(f.size), f, df, check_finite("speed", speed),
                       check_finite("acceleration", acceleration), check_positive("tension", tension),
                       _pair_or_scalar("end_stress", end_stress), None, 0.0)
    return est


class TruncationMonitor:
    """The estimate along a run: smooths the residual spectrum and integrates the drift.

    Call :meth:`update` (or :meth:`observe` with a Stepper) at increasing times, at least every
    ~0.1 in tau (the drift is integrated by the trapezoid rule between calls, and its rate
    oscillates at twice the vibration frequency). Memory: O(N) numbers (:meth:`get_state`).

    Parameters
    ----------
    n_modes : int
        Mode count N of the states that will be passed.
    """

    def __init__(self, n_modes: int):
        self._basis = _Basis(n_modes)
        self.n_modes = self._basis.n
        self._memory: _Memory | None = None

    def reset(self) -> None:
        """Forget the memory (the next call starts a new run)."""
        self._memory = None

    def update(self, tau: float, f, df, speed: float = 0.0, acceleration: float = 0.0, tension: float = 1.0,
               end_stress=(0.0, 0.0)) -> TruncationEstimate:
        """Estimate at ``tau`` (>= the previous call's time); arguments as in :func:`truncation_estimate`."""
        tau = check_finite("tau", tau)
        if self._memory is not None and tau < self._memory.tau:
            raise ValueError(f"tau must be >= the previous update's time {self._memory.tau!r}, got {tau!r}")
        f = _as_state("f", f, self.n_modes)
        df = _as_state("df", df, self.n_modes)
        est, self._memory = _estimate(self._basis, f, df, check_finite("speed", speed),
                                      check_finite("acceleration", acceleration),
                                      check_positive("tension", tension),
                                      _pair_or_scalar("end_stress", end_stress), self._memory, tau)
        return est

    def observe(self, stepper) -> TruncationEstimate:
        """Estimate of a :class:`~viscostring.core.integrate.Stepper`'s current state (speed,
        acceleration and tension from its model's excitation, end stresses from :func:`end_stress`)."""
        model = stepper.model
        c, dc, tension = model.excitation.at(stepper.tau)
        n = model.n_modes
        return self.update(stepper.tau, stepper.y[:n], stepper.y[n:2 * n], c, dc, tension,
                           end_stress(model, stepper.y, stepper.history))

    def get_state(self) -> dict:
        """Copy of the memory as plain numbers and one array (empty dict before the first call)."""
        m = self._memory
        if m is None:
            return {}
        return {"tau": m.tau, "powers": m.powers.copy(), "drift_boundary": m.drift_boundary,
                "drift_interior": m.drift_interior, "rate_boundary": m.rate_boundary,
                "rate_interior": m.rate_interior}

    def set_state(self, state: dict) -> None:
        """Restore a memory from :meth:`get_state` (an empty dict resets)."""
        if not state:
            self._memory = None
            return
        powers = np.array(state["powers"], dtype=float)
        if powers.shape != (self._basis.pairs,):
            raise ValueError(f"state powers must have shape ({self._basis.pairs},) for n_modes={self.n_modes}, "
                             f"got {powers.shape}")
        self._memory = _Memory(float(state["tau"]), powers, float(state["drift_boundary"]),
                               float(state["drift_interior"]), check_nonnegative("rate_boundary", state["rate_boundary"]),
                               check_nonnegative("rate_interior", state["rate_interior"]))


def end_stress(model, y: np.ndarray, history) -> tuple[float, float]:
    """sigma at the supports for the boundary law: 3 s(0), 3 s(1) for the local strain (the
    elastic relation (s V_x)_x = 3 s V_xx with the secant modulus), (s_bar, s_bar) for the
    span-averaged strain ((s_bar V_x)_x = s_bar V_xx exactly). O(N) for laws whose memory is
    an array per strain point; a general kernel's history is evaluated in full.

    Parameters
    ----------
    model : StringModel
    y : ndarray, shape (model.size,)
        State at a step boundary.
    history : object
        The stepper's hereditary memory at that time.
    """
    n = model.n_modes
    if not model.local:
        s = model.mean_stress(y, history)
        return s, s
    f = y[:n]
    k = model.basis.wavenumbers
    sign = np.where(np.arange(1, n + 1) % 2 == 1, -1.0, 1.0)
    vx = np.array([k @ f, (sign * k) @ f])
    e = 0.5 * vx * vx
    z = model.internal(y)[:, [0, -1]]
    if history is None or isinstance(history, np.ndarray):
        hist = None if history is None else history[..., [0, -1]]
        s = model.material.stress(e, z, hist, e, 0.0)
    else:
        e_all, _ = model.strain(f)
        s = model.material.stress(e_all, model.internal(y), history, e_all, 0.0)[[0, -1]]
    return 3.0 * float(s[0]), 3.0 * float(s[1])


#: Points per mode of the finer series on which :func:`series_difference` takes its maxima.
DIFFERENCE_POINTS_PER_MODE = 8


def series_difference(f, f_ref) -> np.ndarray:
    """Measured counterpart of the estimate: max_x |w_N - w_ref| / max_x |w_N| at each time.

    Parameters
    ----------
    f : array_like, shape (K, N)
        Modal amplitudes of the N-mode run at K times.
    f_ref : array_like, shape (K, N_ref)
        The same times from a run with N_ref >= N modes (its modes above N are the tail).

    Returns
    -------
    ndarray, shape (K,)
        Maxima over DIFFERENCE_POINTS_PER_MODE * N_ref + 1 uniform points of [0, 1] (nan where
        w_N vanishes there).
    """
    f = np.atleast_2d(np.asarray(f, dtype=float))
    f_ref = np.atleast_2d(np.asarray(f_ref, dtype=float))
    n, n_ref = f.shape[1], f_ref.shape[1]
    if f_ref.shape[0] != f.shape[0] or n_ref < n:
        raise ValueError(f"f_ref must have the rows of f and at least its {n} modes, got shapes "
                         f"{f.shape} and {f_ref.shape}")
    x = np.linspace(0.0, 1.0, DIFFERENCE_POINTS_PER_MODE * n_ref + 1)
    sines = np.sin(np.outer(np.arange(1, n_ref + 1) * math.pi, x))
    diff = f_ref.copy()
    diff[:, :n] -= f
    amp = np.max(np.abs(f @ sines[:n]), axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(amp > 0.0, np.max(np.abs(diff @ sines), axis=1) / amp, np.nan)


def estimate_flops(n_modes: int) -> int:
    """Floating-point operations of one estimate (steps a-e with memory) for N modes, counting a
    multiply-add as 2 and exp, log, pow and sqrt as LIBM_FLOPS each.

    a: 8 sample points x N modes (2 per product-sum) + N (the L2 norm); b: 4 sums of N
    products plus the scaled copies (6 N); c: 6 per window mode, 7 per pair, LIBM_FLOPS x (2 J + 2)
    for the logs, the smoothing weight and the powers mu^-p, and 8 per pair for the fit;
    d: 8 N for E and M.
    """
    n = check_mode_count("n_modes", n_modes)
    a = 2 * (AMPLITUDE_INTERVALS // 2) * n + 2 * n + 4 * (AMPLITUDE_INTERVALS // 2)
    b = 6 * n + 4 * 2 * n + 2 * LIBM_FLOPS
    c = 0
    if n >= MIN_MODES:
        pairs = (n - n // 4) // 2
        c = 6 * 2 * pairs + 7 * pairs + LIBM_FLOPS * (2 * pairs + 2) + 8 * pairs
    d = 8 * n + 4 * LIBM_FLOPS
    return a + b + c + d


#: Cost of one call of exp, log, pow or sqrt counted in flops (a typical libm cost).
LIBM_FLOPS = 20
