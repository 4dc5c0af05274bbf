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
   power-law fit of the residual spectrum over the upper three quarters of the modes (three
   bands, smoothed in time) and summed beyond N. Its decay exponent decides the regime: below
   MIN_DECAY_RATE (a slope discontinuity, the wave-steepening signature of the local-strain
   model) no N converges;
3. the drift of the retained modes. The gyroscopic coupling to the missing modes shifts the
   retained frequencies by about omega * (energy of the missing tail / energy) (the Rayleigh
   quotient of the truncated mode), so the retained coefficients drift in phase at that rate; the
   estimate integrates it over time. This part needs memory (one number per part), kept by
   :class:`TruncationMonitor` together with the three smoothed band powers of part 2.

Arithmetic (the definition a compiled re-implementation must reproduce to 1e-13)
---------------------------------------------------------------------------------
Inputs at one time tau: f_n, g_n = f_n' (n = 1..N), speed c, acceleration c' = dc/dtau, tension
ratio T, end stresses (sigma_0, sigma_1) (3 s at x = 0, 1 for the local strain, the uniform s_bar
for the span-averaged one; :func:`end_stress`). Write k_n = n pi, h = N + 1/2, and
K = KAPPA_BOUNDARY = 0.383924 (= max_y y^2 int_y^inf sin(pi v) v^-3 dv, the peak of
sum_{m>N} sin(m pi x) m^-3 times h^2, exact to 0.3 % for N >= 8).

a. Amplitude. For j = 1..4 (AMPLITUDE_INTERVALS / 2) and x_j = j / 8:
   S_o(j) = sum_{n odd} f_n sin(k_n x_j), S_e(j) = sum_{n even} f_n sin(k_n x_j) (so that
   w(x_j) = S_o + S_e and w(1 - x_j) = S_o - S_e);
   amp = max( max_j |S_o(j) + S_e(j)|, max_j |S_o(j) - S_e(j)|, sqrt(0.5 sum_n f_n^2) ).
b. Boundary law. With the parity sums X_o = sum_{n odd} k_n f_n, X_e = sum_{n even} k_n f_n and
   Y_o, Y_e the same of g: V_x0 = X_o + X_e, V_x1 = X_e - X_o, V_xt0 = Y_o + Y_e, V_xt1 = Y_e - Y_o.
   s_0 = T + sigma_0 - c^2, s_1 = T + sigma_1 - c^2 (if either is <= 0: regime "not converging",
   error = inf, nothing else computed, memory unchanged);
   A = (2 c V_xt0 + c' V_x0) / s_0, B = (2 c V_xt1 + c' V_x1) / s_1;
   t_b = (2 K / pi^3) max(|A|, |B|) / h^2;  E_b = (4 / pi^4) (A^2 + B^2) / (3 h^3).
c. Interior residual (only for N >= MIN_MODES). J = floor((N - floor(N/4)) / 2) pairs of modes
   ending at N, m0 = N - 2J + 1; pair i = 0..J-1 holds modes m0 + 2i and m0 + 2i + 1, centre
   mu_i = m0 + 2i + 1/2. Three bands b = 0, 1, 2 hold the pairs floor(b J / 3) <= i < floor((b+1) J / 3)
   (n_b pairs); x_b = mean of ln(mu_i) over band b.
   d_m = f_m + (2 / (m pi)^3) (A - (-1)^m B) for m = m0..N (the coefficient minus the boundary law);
   Q_b = sum_{m in band b} d_m^2 / (2 n_b) (the mean pair power of the band).
   Smoothed powers (memory): P_b = Q_b on the first call; afterwards, with dt = tau - tau_prev,
   P_b <- P_b + (1 - exp(-dt / MEMORY_TIME)) (Q_b - P_b). Without memory (a single call) P_b = Q_b.
   Resolved: P_b > (NOISE_FLOOR amp)^2. Top band not resolved: the interior is at round-off,
   p = nan, t_i = E_i = 0. Top band resolved but another not: p = nan, t_i = E_i = 0, regime
   "not converging" (no measurable decay). Otherwise, with l_1 = ln(P_1 / P_0), l_2 = ln(P_2 / P_0):
   p = -l_2 / (2 (x_2 - x_0)) (decay exponent, |d_m| ~ m^-p, the line through bands 0 and 2),
   spread = |l_1 / (x_1 - x_0) - (l_2 - l_1) / (x_2 - x_1)| / 4 (half the difference of the lower
   and upper slopes: 0 for an exact power law), r = exp((p - 1) (x_2 - ln h)) (= (mu_2 / h)^(p-1)
   with mu_2 = exp(x_2));
   t_i = sqrt(P_2) mu_2 r / (p - 1) if p > 1 else inf (the sum over m > N of the line
   sqrt(P_2) (m / mu_2)^-p, integrated from h);
   E_i = pi^2 P_2 mu_2^2 h r^2 / (2p - 3) if p > 3/2 else 0 (the same for sum (m pi)^2 d_m^2).
d. Drift. E = sum (k_n^2 f_n^2 + g_n^2), M = sum (f_n^2 + g_n^2 / k_n^2), omega = sqrt(E / M)
   (0 if M = 0); rate_b = omega E_b / E, rate_i = omega E_i / E (0 if E = 0). With memory:
   D_b <- D_b + (rate_b + rate_b_prev) dt / 2 and the same for D_i (trapezoid between calls;
   D_b = D_i = 0 on the first call). Without memory D_b = D_i = 0.
e. Estimate. error = hypot(t_b, t_i) / amp + D_b + D_i, then max(error, NOISE_FLOOR); the zero
   state (E = 0) gives error = 0; amp = 0 gives inf with a nonzero tail or drift, else NOISE_FLOOR.
   absolute_error = max(NOISE_FLOOR amp, hypot(t_b, t_i) + (D_b + D_i) amp) (0 for the zero state).
f. Regime (N >= MIN_MODES): "converging" unless step b or c said otherwise or
   (p < MIN_DECAY_RATE and t_i > INTERIOR_NEGLIGIBLE * t_b): "not converging".
   N < MIN_MODES: "undetermined" (step c skipped: t_i = E_i = 0, p = nan).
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
#: Sampling of max_x |w_N| on x = j / 8: a shape dominated by mode n is found to within
#: 1 - cos(n pi / 16) (2 % for n = 1, 8 % for n = 2; measured >= 0.956 of the true maximum in the
#: calibration runs); the L2 norm guards single high modes.
AMPLITUDE_INTERVALS = 8
#: Memory time (in tau) of the smoothed band powers: about one period of the squared amplitudes at
#: c = 0 (the fundamental period is 2); 0.5-2 give the same calibration.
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
#: estimate to measured error in the calibration is 0.76 (docs/truncation.md), and at the worst
#: time of a run the estimate is tight (ratio ~1), so without a margin the rerun lands on tol.
PREDICTION_SAFETY = 0.7
#: Bands of the interior fit (three: an end-to-end slope and a curvature check).
BANDS = 3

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
        Exponent p of the interior residual, |d_m| ~ m^-p (nan when not measured).
    decay_rate_spread : float
        Goodness of the power law: half the difference of the slopes over the lower and the upper
        part of the window (0 for an exact power law; nan when not measured).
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
    decay_rate_spread: float
    regime: str
    reason: str
    n_modes: int
    _parts: tuple = field(default=(0.0, 0.0, 0.0, 0.0), repr=False)

    @property
    def converging(self) -> bool:
        """True when the regime is "converging"."""
        return self.regime == "converging"

    @property
    def error_order(self) -> float:
        """Order q of the estimated convergence, error ~ N^-q near this N (from the extrapolation
        of step g between N and 2N): 2 for the boundary tail, 3 for its drift, p - 1 for the
        interior tail; nan when not converging or the error is 0."""
        if self.regime == "not converging" or not (0.0 < self.error < math.inf):
            return math.nan
        now, doubled = self._extrapolated(self.n_modes), self._extrapolated(2 * self.n_modes)
        return math.log(now / doubled) / math.log(2.0) if doubled > 0.0 else math.nan

    def _extrapolated(self, n: int) -> float:
        """The estimate of step g extrapolated to n modes."""
        t_b, t_i, d_b, d_i = self._parts
        p = self.decay_rate
        h, h2 = self.n_modes + 0.5, n + 0.5
        tb, rest = t_b * (h / h2) ** 2, d_b * (h / h2) ** 3
        ti = 0.0
        if math.isfinite(p):
            ti = t_i * (h2 / h) ** (1.0 - p)
            rest += d_i * (h / h2) ** (2.0 * p - 3.0)
        return math.hypot(tb, ti) / self.amplitude + rest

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
        target = PREDICTION_SAFETY * tol
        lo = MIN_MODES
        if self._extrapolated(lo) <= target:
            return lo
        hi = lo
        while self._extrapolated(hi) > target:
            lo, hi = hi, 2 * hi
            if hi > MODE_SEARCH_LIMIT:
                return None
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if self._extrapolated(mid) <= target:
                hi = mid
            else:
                lo = mid
        return hi


class _Basis:
    """Per-N constants of the estimate: the rows of the sums of steps a, b and d, and the window
    and bands of step c (zero entries stand for the parity masks; the sums are the same)."""

    def __init__(self, n_modes: int):
        self.n = n = check_mode_count("n_modes", n_modes)
        idx = np.arange(1, n + 1)
        k = idx * math.pi
        odd = (idx % 2 == 1).astype(float)
        j = np.arange(1, AMPLITUDE_INTERVALS // 2 + 1)
        sines = np.sin(np.outer(j / AMPLITUDE_INTERVALS, k))
        # f rows: S_o(j), S_e(j), X_o, X_e; g rows: Y_o, Y_e
        self.f_rows = np.vstack([sines * odd, sines * (1.0 - odd), k * odd, k * (1.0 - odd)])
        self.g_rows = np.vstack([k * odd, k * (1.0 - odd)])
        self.n_samples = j.size
        self.f_weights = np.vstack([k * k, np.ones(n)])       # sum k^2 f^2, sum f^2
        self.g_weights = np.vstack([np.ones(n), 1.0 / (k * k)])  # sum g^2, sum g^2 / k^2
        self.h = n + 0.5
        self.pairs = (n - n // 4) // 2 if n >= MIN_MODES else 0
        if self.pairs:
            self.m0 = n - 2 * self.pairs + 1
            m = np.arange(self.m0, n + 1)
            self.law = 2.0 / (m * math.pi) ** 3                  # d_m = f_m + law (A - (-1)^m B)
            self.law_signed = np.where(m % 2 == 1, -1.0, 1.0) * self.law
            log_mu = np.log(self.m0 + 2.0 * np.arange(self.pairs) + 0.5)
            edges = [(b * self.pairs) // BANDS for b in range(BANDS + 1)]
            self.band_x = tuple(float(log_mu[edges[b]:edges[b + 1]].mean()) for b in range(BANDS))
            self.band_mu_top = math.exp(self.band_x[-1])
            rows = np.zeros((BANDS, m.size))
            for b in range(BANDS):
                rows[b, 2 * edges[b]:2 * edges[b + 1]] = 1.0 / (2 * (edges[b + 1] - edges[b]))
            self.band_rows = rows


@dataclass
class _Memory:
    """What the estimate carries between calls (step c smoothing, step d accumulation)."""

    tau: float
    powers: np.ndarray
    drift_boundary: float = 0.0
    drift_interior: float = 0.0
    rate_boundary: float = 0.0
    rate_interior: float = 0.0


def _interior(basis: _Basis, f, a_bnd, b_bnd, amp, t_b, memory, dt):
    """Step c: (p, spread, t_i, E_i, smoothed band powers, regime, reason)."""
    d = f[basis.m0 - 1:] + a_bnd * basis.law - b_bnd * basis.law_signed
    q = basis.band_rows @ (d * d)
    powers = q if memory is None else memory.powers + (-math.expm1(-dt / MEMORY_TIME)) * (q - memory.powers)
    powers = [float(v) for v in powers]
    floor = (NOISE_FLOOR * amp) ** 2
    if not powers[-1] > floor:
        return (math.nan, math.nan, 0.0, 0.0, powers, "converging",
                "boundary tail only: the interior residual is at round-off")
    if not min(powers) > floor:
        return math.nan, math.nan, 0.0, 0.0, powers, "not converging", "no measurable decay of the top modes"
    x = basis.band_x
    l1 = math.log(powers[1] / powers[0])
    l2 = math.log(powers[2] / powers[0])
    p = -l2 / (2.0 * (x[2] - x[0]))
    spread = 0.25 * abs(l1 / (x[1] - x[0]) - (l2 - l1) / (x[2] - x[1]))
    h = basis.h
    r = math.exp((p - 1.0) * (x[2] - math.log(h)))
    mu2 = basis.band_mu_top
    t_i = math.sqrt(powers[2]) * mu2 * r / (p - 1.0) if p > 1.0 else math.inf
    e_i = math.pi ** 2 * powers[2] * mu2 * mu2 * h * r * r / (2.0 * p - 3.0) if p > 1.5 else 0.0
    if p < MIN_DECAY_RATE and t_i > INTERIOR_NEGLIGIBLE * t_b:
        return p, spread, t_i, e_i, powers, "not converging", (
            f"the top modes decay like m^-{p:.2f} (slower than m^-{MIN_DECAY_RATE:g}): wave steepening "
            "or no decay, no mode count converges")
    return p, spread, t_i, e_i, powers, "converging", f"boundary tail m^-3 and interior residual m^-{p:.2f}"


def _estimate(basis: _Basis, f, g, c, dc, tension, end_stress, memory: _Memory | None, tau):
    """Steps a-f for one state; returns (estimate, memory after the call)."""
    n = basis.n
    sf = basis.f_rows @ f
    sg = basis.g_rows @ g
    ns = basis.n_samples
    so, se = sf[:ns], sf[ns:2 * ns]
    amp = max(float(np.max(np.abs(so + se))), float(np.max(np.abs(so - se))), math.sqrt(0.5 * float(f @ f)))
    s0 = tension + end_stress[0] - c * c
    s1 = tension + end_stress[1] - c * c
    if not (s0 > 0.0 and s1 > 0.0):
        reason = (f"no restoring stiffness at a support: T + sigma - c^2 = {min(s0, s1):.3g} <= 0 "
                  f"(supercritical speed or slack span)")
        est = TruncationEstimate(math.inf, math.inf, amp, math.inf, math.nan, math.nan, math.nan, math.nan,
                                 "not converging", reason, n)
        return est, memory
    x_o, x_e = float(sf[2 * ns]), float(sf[2 * ns + 1])
    y_o, y_e = float(sg[0]), float(sg[1])
    a_bnd = (2.0 * c * (y_o + y_e) + dc * (x_o + x_e)) / s0
    b_bnd = (2.0 * c * (y_e - y_o) + dc * (x_e - x_o)) / s1
    h = basis.h
    t_b = (2.0 * KAPPA_BOUNDARY / math.pi ** 3) * max(abs(a_bnd), abs(b_bnd)) / h ** 2
    e_b = (4.0 / math.pi ** 4) * (a_bnd * a_bnd + b_bnd * b_bnd) / (3.0 * h ** 3)
    dt = 0.0 if memory is None else tau - memory.tau
    if basis.pairs:
        p, spread, t_i, e_i, powers, regime, reason = _interior(basis, f, a_bnd, b_bnd, amp, t_b, memory, dt)
    else:
        p = spread = math.nan
        t_i = e_i = 0.0
        powers = np.empty(0)
        regime = "undetermined"
        reason = (f"N = {n} < {MIN_MODES} modes: boundary tail and drift only, the interior spectrum "
                  "(steepening) is not checked")
    ef, mf = basis.f_weights @ (f * f)
    eg, mg = basis.g_weights @ (g * g)
    energy, mass = float(ef + eg), float(mf + mg)
    omega = math.sqrt(energy / mass) if mass > 0.0 else 0.0
    rate_b = omega * e_b / energy if energy > 0.0 else 0.0
    rate_i = omega * e_i / energy if energy > 0.0 else 0.0
    drift_b = drift_i = 0.0
    if memory is not None:
        drift_b = memory.drift_boundary + 0.5 * (rate_b + memory.rate_boundary) * dt
        drift_i = memory.drift_interior + 0.5 * (rate_i + memory.rate_interior) * dt
    new_memory = _Memory(tau, np.asarray(powers, dtype=float), drift_b, drift_i, rate_b, rate_i)
    tail = math.hypot(t_b, t_i)
    if energy == 0.0:
        error = 0.0
    elif amp == 0.0:
        error = math.inf if tail + drift_b + drift_i > 0.0 else NOISE_FLOOR
    else:
        error = max(NOISE_FLOOR, tail / amp + drift_b + drift_i)
    rel = (lambda v: v / amp) if amp > 0.0 else (lambda v: math.inf if v > 0.0 else 0.0)
    absolute = 0.0 if energy == 0.0 else max(NOISE_FLOOR * amp, tail + (drift_b + drift_i) * amp)
    est = TruncationEstimate(error, absolute, amp, rel(t_b), rel(t_i), drift_b + drift_i, p, spread,
                             regime, reason, n, (t_b, t_i, drift_b, drift_i))
    return est, new_memory


def _as_state(name: str, value, n: int | None) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 1 or arr.size == 0 or (n is not None and arr.size != n):
        want = "a non-empty 1-d array" if n is None else f"a 1-d array of n_modes={n} values"
        raise ValueError(f"{name} must be {want}, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite, got {arr.tolist()!r}")
    return arr


def _pair(name: str, value) -> tuple[float, float]:
    v = np.atleast_1d(np.asarray(value, dtype=float))
    if v.shape not in ((1,), (2,)):
        raise ValueError(f"{name} must be a number or a pair (x = 0, x = 1), got shape {v.shape}")
    return check_finite(f"{name}[0]", float(v[0])), check_finite(f"{name}[1]", float(v[-1]))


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
                       _pair("end_stress", end_stress), None, 0.0)
    return est


class TruncationMonitor:
    """The estimate along a run: smooths the residual band powers and integrates the drift.

    Call :meth:`update` (or :meth:`observe` with a Stepper) at increasing times, at least every
    ~0.1 in tau (the drift is integrated by the trapezoid rule between calls, and its rate
    oscillates at twice the vibration frequency). Memory: 3 band powers, 2 drifts, 2 rates and
    the last time (:meth:`get_state`).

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
                                      check_positive("tension", tension), _pair("end_stress", end_stress),
                                      self._memory, tau)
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
        """Copy of the memory (empty dict before the first call)."""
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
        want = (BANDS,) if self._basis.pairs else (0,)
        if powers.shape != want:
            raise ValueError(f"state powers must have shape {want} for n_modes={self.n_modes}, got {powers.shape}")
        self._memory = _Memory(check_finite("tau", state["tau"]), powers,
                               check_nonnegative("drift_boundary", state["drift_boundary"]),
                               check_nonnegative("drift_interior", state["drift_interior"]),
                               check_nonnegative("rate_boundary", state["rate_boundary"]),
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

    Returns
    -------
    (float, float)
        Nondimensional stresses (sigma A / T0) at x = 0 and x = 1.
    """
    n = model.n_modes
    if model.frame_law is not None:           # material frame: z_in enters, the trace z(1) leaves
        s0, s1 = model.frame_law.end_stress(y, history)
        return (s0, s1) if not model.local else (3.0 * s0, 3.0 * s1)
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


def run_with_estimates(stepper, tau_eval) -> tuple[np.ndarray, np.ndarray, list]:
    """Advance a Stepper to each output time and estimate there (a fresh monitor, fed every output).

    Parameters
    ----------
    stepper : Stepper
        At its start time; advanced in place.
    tau_eval : array_like, shape (K,)
        Increasing output times >= the stepper's time.

    Returns
    -------
    f, df : ndarray, shape (K, N)
        Modal amplitudes and rates at the output times.
    estimates : list of TruncationEstimate, length K
    """
    n = stepper.model.n_modes
    tau_eval = np.asarray(tau_eval, dtype=float)
    monitor = TruncationMonitor(n)
    f = np.empty((tau_eval.size, n))
    df = np.empty((tau_eval.size, n))
    estimates = []
    for k, t in enumerate(tau_eval):
        stepper.advance_to(float(t))
        f[k] = stepper.y[:n]
        df[k] = stepper.y[n:2 * n]
        estimates.append(monitor.observe(stepper))
    return f, df, estimates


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




#: Cost of one call of exp, log or sqrt counted in flops (a typical libm cost).
LIBM_FLOPS = 20


def estimate_flops(n_modes: int) -> int:
    """Floating-point operations of one estimate (steps a-e, with memory) for N modes, counting a
    multiply-add as 2 flops and exp, log and sqrt as LIBM_FLOPS each.

    a: 4 sample points x N multiply-adds (with the parity split each mode enters one of S_o,
    S_e) and 2 N for the L2 norm; b: 4 N for the parity sums of k f and k g; c: 7 per window
    mode (residual, square, band sum), 9 for the smoothing, 3 libm calls (two logs, one exp) and
    ~25 flops for the fit (the smoothing weight exp(-dt / MEMORY_TIME) is one more libm call,
    constant for a fixed output step); d: 6 N for E and M (k^2 and 1/k^2 tabled; sum f^2 from a)
    and one sqrt; e and the scalars of b and d: ~50 flops.
    """
    n = check_mode_count("n_modes", n_modes)
    a = 2 * (AMPLITUDE_INTERVALS // 2) * n + 2 * n + 4 * (AMPLITUDE_INTERVALS // 2)
    b = 4 * n
    c = 0
    if n >= MIN_MODES:
        window = 2 * ((n - n // 4) // 2)
        c = 7 * window + 9 + 4 * LIBM_FLOPS + 25
    d = 6 * n + LIBM_FLOPS
    return a + b + c + d + 50
