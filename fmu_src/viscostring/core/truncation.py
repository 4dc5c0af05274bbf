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
   harmonics of the local strain, steepening, interior weak discontinuities, energy climbing the
   mode ladder), measured by a power-law fit of the residual spectrum over the upper three
   quarters of the modes (three bands, smoothed in time) and summed beyond N. Its decay exponent
   decides the regime: below MIN_DECAY_RATE (a slope discontinuity, the wave-steepening signature
   of the local-strain model) no N converges;
3. the drift of the retained modes. The gyroscopic coupling to the missing slaved tail raises the
   retained frequencies by the relative amount E_tail / E (the Rayleigh quotient of the truncated
   mode), the same for every retained mode to leading order: the N-mode motion runs ahead of the
   converged one by a time shift s that grows at the rate E_tail / E, and the error it makes is
   s V_t (plus an in-phase share for the mode-to-mode spread of that rate). A motion that grows
   exponentially (a parametric resonance) is locked to its excitation and forgets the shift at
   its growth rate, measured from the conserved linear energy. This part needs memory, kept by
   :class:`TruncationMonitor` with the smoothed band powers of part 2 and a peak-hold amplitude.

Arithmetic (the definition the compiled re-implementation vs_truncation.c reproduces to 1e-13)
----------------------------------------------------------------------------------------------
Inputs at one time tau: f_n, g_n = f_n' (n = 1..N), speed c, acceleration c' = dc/dtau, tension
ratio T, end stresses (sigma_0, sigma_1) (3 s at x = 0, 1 for the local strain, the uniform s_bar
for the span-averaged one; :func:`end_stress`). Write k_n = n pi, h = N + 1/2, and
K = KAPPA_BOUNDARY = 0.383924 (= max_y y^2 int_y^inf sin(pi v) v^-3 dv, the peak of
sum_{m>N} sin(m pi x) m^-3 times h^2, exact to 0.3 % for N >= 8). The sines at the sample points
are sin(k_n x_j) = sin(pi r / 8) with r = (n j) mod 16 (an exact reduction of the argument).

a. Amplitude. For j = 1..4 (AMPLITUDE_INTERVALS / 2) and x_j = j / 8:
   S_o(j) = sum_{n odd} f_n sin(k_n x_j), S_e(j) = sum_{n even} f_n sin(k_n x_j) (so that
   w(x_j) = S_o + S_e and w(1 - x_j) = S_o - S_e);
   amp = max( max_j |S_o(j) + S_e(j)|, max_j |S_o(j) - S_e(j)|, sqrt(0.5 sum_n f_n^2) ).
   amp_t is the same of g (the velocity amplitude max_x |V_t|).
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
   p = nan, t_i = 0. Top band resolved but another not: p = nan, t_i = 0, regime
   "not converging" (no measurable decay). Otherwise, with l_1 = ln(P_1 / P_0), l_2 = ln(P_2 / P_0):
   p = -l_2 / (2 (x_2 - x_0)) (decay exponent, |d_m| ~ m^-p, the line through bands 0 and 2),
   spread = |l_1 / (x_1 - x_0) - (l_2 - l_1) / (x_2 - x_1)| / 4 (half the difference of the lower
   and upper slopes: 0 for an exact power law), r = exp((p - 1) (x_2 - ln h)) (= (mu_2 / h)^(p-1)
   with mu_2 = exp(x_2));
   t_i = sqrt(P_2) mu_2 r / (p - 1) if p > 1 else inf (the sum over m > N of the line
   sqrt(P_2) (m / mu_2)^-p, integrated from h).
d. Drift. E = sum (k_n^2 f_n^2 + g_n^2), M = sum (f_n^2 + g_n^2 / k_n^2), omega = sqrt(E / M)
   (0 if M = 0); rate = E_b / E (0 if E = 0), the relative frequency error. Growth: the linear
   energy H = sum g_n^2 + (T - c^2) sum k_n^2 f_n^2 (conserved by the linear system at constant c
   and T), smoothed Hs <- Hs + (1 - exp(-dt / GROWTH_MEMORY)) (H - Hs) (Hs = H on the first call);
   sigma = ln(Hs / Hs_prev) / (2 dt) when dt > 0 and both are > 0, else 0; lam = max(sigma, 0).
   Shift (memory): S <- S exp(-lam dt) + (rate + rate_prev) dt / 2 (S = 0 on the first call and
   without memory). Drift error: drift_abs = S hypot(amp_t, IN_PHASE_SHARE omega amp).
e. Estimate. tail = hypot(t_b, t_i). error = (tail + drift_abs) / amp, then max(error, NOISE_FLOOR);
   the zero state (E = 0) gives error = 0; amp = 0 gives inf with a nonzero tail or drift, else
   NOISE_FLOOR. absolute_error = max(NOISE_FLOOR amp, tail + drift_abs) (0 for the zero state).
   drift (relative) = drift_abs / amp (0 or inf at amp = 0).
f. Regime (N >= MIN_MODES): "converging" unless step b or c said otherwise or
   (p < MIN_DECAY_RATE and t_i > INTERIOR_NEGLIGIBLE * t_b): "not converging".
   N < MIN_MODES: "undetermined" (step c skipped: t_i = 0, p = nan).
g. Mode count for a tolerance tol relative to an amplitude a (amp, or the peak of step h): for
   N' >= MIN_MODES, h' = N' + 1/2,
   e(N') = (hypot(t_b h^2 / h'^2, t_i (h'/h)^(1-p)) + drift_abs (h/h')^3) / a
   (the t_i term is absent when p is nan); the answer is the smallest N' with
   e(N') <= PREDICTION_SAFETY * tol, found by doubling from MIN_MODES and bisection (the terms
   all fall with N' for p > 1), None when not converging or when no N' <= MODE_SEARCH_LIMIT
   qualifies.
h. Peak-relative error (what a warning compares with its tolerance; the relative error of step e
   follows the oscillation, large where the string is momentarily flat). Peak-hold amplitude
   (memory): peak = amp on the first call (and without memory), afterwards
   peak <- max(amp, peak exp(-dt / PEAK_MEMORY)). peak_error = max(NOISE_FLOOR, absolute_error /
   peak) (0 for the zero state; inf or NOISE_FLOOR at peak = 0 as in step e). Crossing (the
   warning rule, :meth:`TruncationMonitor.crossing`): an update whose peak_error exceeds tol while
   the previous crossing state was "below" is a new crossing; the state then stays "above" until
   peak_error <= REARM_FRACTION * tol (a hysteresis: an error hovering at tol crosses once).

Memory (MEMORY_SIZE doubles, this order; :data:`MEMORY_FIELDS`): started (0/1), tau of the last
update, the three smoothed band powers (0 for N < MIN_MODES), the shift S, the previous rate, the
smoothed linear energy Hs, the peak-hold amplitude, the crossing state (0/1).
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
#: In-phase share of the drift error: a uniform time shift s makes the error s V_t, which vanishes
#: where the string is at its largest; the relative frequency errors of the retained modes differ
#: (they are not exactly E_tail / E each), which leaves an in-phase error. Measured on the belt
#: spans' drift-dominated runs (docs/truncation.md): the error at the instants of largest
#: displacement is 0.2-0.5 of s omega amp; 0.5 keeps the estimate within x3 at every time.
IN_PHASE_SHARE = 0.5
#: Smoothing time (in tau) of the linear energy from which the growth rate is measured: several
#: periods of the vibration (2-6) and of a parametric excitation (~1-3), far below the growth times
#: of parametric resonances (1 / sigma ~ 50-100 in the belt spans).
GROWTH_MEMORY = 10.0
#: The crossing state of a tolerance returns to "below" when the peak-relative error falls to this
#: share of the tolerance (an error that hovers at the tolerance warns once, not at every wiggle:
#: the Fig. 4 case at N = 16 goes 1.0e-3, 0.96e-3, 1.1e-3 between tau = 3.76 and 4.84).
REARM_FRACTION = 0.5
#: Hold time (in tau) of the peak amplitude: |w| peaks twice per period, every 1 / (1 - c^2) in tau
#: (1-2.8 for c <= 0.8), so the held peak falls by at most a factor 0.5 between two peaks.
PEAK_MEMORY = 4.0

REGIMES = ("converging", "not converging", "undetermined")
#: Why the regime is what it is (codes shared with vs_truncation.h, VS_TRUNC_REASON_*).
REASONS = ("boundary only", "converging", "no stiffness", "no decay", "steepening", "few modes")

#: Layout of the monitor's memory (a flat float64 array, the vs_trunc_memory struct of the C code).
MEMORY_FIELDS = ("started", "tau", "power_0", "power_1", "power_2", "shift", "rate", "energy", "peak", "above")
MEMORY_SIZE = len(MEMORY_FIELDS)
_STARTED, _TAU, _POWER, _SHIFT, _RATE, _ENERGY, _PEAK, _ABOVE = 0, 1, 2, 5, 6, 7, 8, 9


def reason_text(code: int, n_modes: int, decay_rate: float, stiffness: float) -> str:
    """The one-line reason of a regime from its code (REASONS) and the numbers it quotes."""
    name = REASONS[code]
    if name == "boundary only":
        return "boundary tail only: the interior residual is at round-off"
    if name == "converging":
        return f"boundary tail m^-3 and interior residual m^-{decay_rate:.2f}"
    if name == "no stiffness":
        return (f"no restoring stiffness at a support: T + sigma - c^2 = {stiffness:.3g} <= 0 "
                f"(supercritical speed or slack span)")
    if name == "no decay":
        return "no measurable decay of the top modes"
    if name == "steepening":
        return (f"the top modes decay like m^-{decay_rate:.2f} (slower than m^-{MIN_DECAY_RATE:g}): wave "
                "steepening or no decay, no mode count converges")
    return (f"N = {n_modes} < {MIN_MODES} modes: boundary tail and drift only, the interior spectrum "
            "(steepening) is not checked")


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
    peak_amplitude : float
        The peak-hold amplitude of step h (= amplitude without memory).
    peak_error : float
        absolute_error / peak_amplitude (step h): what a tolerance is compared with.
    boundary_tail, interior_tail : float
        The missing-tail parts t_b / amp and t_i / amp.
    drift : float
        The drift part drift_abs / amp of the retained modes (0 without memory).
    decay_rate : float
        Exponent p of the interior residual, |d_m| ~ m^-p (nan when not measured).
    decay_rate_spread : float
        Goodness of the power law: half the difference of the slopes over the lower and the upper
        part of the window (0 for an exact power law; nan when not measured).
    regime : {"converging", "not converging", "undetermined"}
    reason : str
        One line saying why the regime is what it is.
    n_modes : int
    reason_code : int
        Index into REASONS.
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
    peak_amplitude: float = math.nan
    peak_error: float = math.nan
    reason_code: int = 0
    _parts: tuple = field(default=(0.0, 0.0, 0.0), repr=False)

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
        now, doubled = self.extrapolated(self.n_modes), self.extrapolated(2 * self.n_modes)
        return math.log(now / doubled) / math.log(2.0) if doubled > 0.0 else math.nan

    def extrapolated(self, n: int, amplitude: float | None = None) -> float:
        """The estimate of step g extrapolated to n modes, relative to ``amplitude`` (default: this
        time's amplitude)."""
        t_b, t_i, drift_abs = self._parts
        p = self.decay_rate
        h, h2 = self.n_modes + 0.5, n + 0.5
        tb = t_b * (h / h2) ** 2
        ti = t_i * (h2 / h) ** (1.0 - p) if math.isfinite(p) else 0.0
        a = self.amplitude if amplitude is None else amplitude
        return (math.hypot(tb, ti) + drift_abs * (h / h2) ** 3) / a

    def modes_needed(self, tol: float, amplitude: float | None = None) -> int | None:
        """Predicted smallest mode count (>= MIN_MODES) whose error estimate is at most
        PREDICTION_SAFETY * ``tol`` (step g), or None when not converging or beyond MODE_SEARCH_LIMIT.

        Parameters
        ----------
        tol : float
            Relative tolerance in (NOISE_FLOOR, inf).
        amplitude : float, optional
            The amplitude the error is relative to: default this time's amplitude (the relative
            error of step e); the peak amplitude gives the peak-relative error of step h.
        """
        tol = check_finite("tol", tol)
        if not tol > NOISE_FLOOR:
            raise ValueError(f"tol must be > {NOISE_FLOOR:g} (allowed range ({NOISE_FLOOR:g}, inf)), got {tol!r}")
        if self.regime == "not converging" or not math.isfinite(self.error):
            return None
        if self.error == 0.0:
            return MIN_MODES
        a = self.amplitude if amplitude is None else check_positive("amplitude", amplitude)
        target = PREDICTION_SAFETY * tol
        lo = MIN_MODES
        if self.extrapolated(lo, a) <= target:
            return lo
        hi = lo
        while self.extrapolated(hi, a) > target:
            lo, hi = hi, 2 * hi
            if hi > MODE_SEARCH_LIMIT:
                return None
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if self.extrapolated(mid, a) <= target:
                hi = mid
            else:
                lo = mid
        return hi


#: The estimate as a flat array (the vs_trunc_estimate struct of the C code, a row of a record).
ESTIMATE_FIELDS = ("error", "absolute_error", "amplitude", "peak_amplitude", "peak_error", "boundary_tail",
                   "interior_tail", "drift", "decay_rate", "decay_rate_spread", "tail_boundary",
                   "tail_interior", "drift_absolute", "stiffness", "regime", "reason", "n_modes")
ESTIMATE_SIZE = len(ESTIMATE_FIELDS)


def estimate_from_array(row) -> TruncationEstimate:
    """The TruncationEstimate of a flat estimate (ESTIMATE_FIELDS; a vs_trunc_estimate)."""
    v = dict(zip(ESTIMATE_FIELDS, (float(x) for x in row)))
    n, code, p = int(v["n_modes"]), int(v["reason"]), v["decay_rate"]
    return TruncationEstimate(v["error"], v["absolute_error"], v["amplitude"], v["boundary_tail"],
                              v["interior_tail"], v["drift"], p, v["decay_rate_spread"], REGIMES[int(v["regime"])],
                              reason_text(code, n, p, v["stiffness"]), n, v["peak_amplitude"], v["peak_error"],
                              code, (v["tail_boundary"], v["tail_interior"], v["drift_absolute"]))


def estimate_to_array(est: TruncationEstimate, stiffness: float = math.nan) -> np.ndarray:
    """Inverse of :func:`estimate_from_array` (the support stiffness is not kept by the estimate)."""
    t_b, t_i, drift_abs = est._parts
    values = {"error": est.error, "absolute_error": est.absolute_error, "amplitude": est.amplitude,
              "peak_amplitude": est.peak_amplitude, "peak_error": est.peak_error,
              "boundary_tail": est.boundary_tail, "interior_tail": est.interior_tail, "drift": est.drift,
              "decay_rate": est.decay_rate, "decay_rate_spread": est.decay_rate_spread, "tail_boundary": t_b,
              "tail_interior": t_i, "drift_absolute": drift_abs, "stiffness": stiffness,
              "regime": REGIMES.index(est.regime), "reason": est.reason_code, "n_modes": est.n_modes}
    return np.array([values[k] for k in ESTIMATE_FIELDS], dtype=float)


def _sample_sines(n: int) -> np.ndarray:
    """sin(n pi j / 8) for j = 1..4 (rows) and n = 1..N (columns), by the exact reduction
    r = (n j) mod 16 of the argument (the C code computes the same 16 values)."""
    idx = np.arange(1, n + 1)
    j = np.arange(1, AMPLITUDE_INTERVALS // 2 + 1)
    table = np.sin(math.pi * (np.arange(2 * AMPLITUDE_INTERVALS) / float(AMPLITUDE_INTERVALS)))
    return table[np.outer(j, idx) % (2 * AMPLITUDE_INTERVALS)]


class _Basis:
    """Per-N constants of the estimate: the rows of the sums of steps a, b and d, and the window
    and bands of step c (zero entries stand for the parity masks; the sums are the same)."""

    def __init__(self, n_modes: int):
        self.n = n = check_mode_count("n_modes", n_modes)
        idx = np.arange(1, n + 1)
        k = idx * math.pi
        odd = (idx % 2 == 1).astype(float)
        sines = _sample_sines(n)
        # rows: S_o(j), S_e(j), X_o, X_e (the same rows serve f and g)
        self.rows = np.vstack([sines * odd, sines * (1.0 - odd), k * odd, k * (1.0 - odd)])
        self.n_samples = sines.shape[0]
        self.k2 = k * k
        self.inv_k2 = 1.0 / (k * k)
        self.h = n + 0.5
        self.pairs = (n - n // 4) // 2 if n >= MIN_MODES else 0
        if self.pairs:
            self.m0 = n - 2 * self.pairs + 1
            m = np.arange(self.m0, n + 1)
            self.law = 2.0 / (m * math.pi) ** 3                  # d_m = f_m + law (A - (-1)^m B)
            self.law_signed = np.where(m % 2 == 1, -1.0, 1.0) * self.law
            log_mu = np.log(self.m0 + 2.0 * np.arange(self.pairs) + 0.5)
            self.edges = [(b * self.pairs) // BANDS for b in range(BANDS + 1)]
            self.band_x = tuple(float(np.sum(log_mu[self.edges[b]:self.edges[b + 1]]))
                                / (self.edges[b + 1] - self.edges[b]) for b in range(BANDS))
            self.band_mu_top = math.exp(self.band_x[-1])
            self.band_weight = tuple(1.0 / (2 * (self.edges[b + 1] - self.edges[b])) for b in range(BANDS))

    def amplitude(self, sums) -> float:
        """max_j |S_o + S_e|, |S_o - S_e| from the sampled sums (step a, without the L2 floor)."""
        ns = self.n_samples
        so, se = sums[:ns], sums[ns:2 * ns]
        return max(float(np.max(np.abs(so + se))), float(np.max(np.abs(so - se))))


def _interior(basis: _Basis, f, a_bnd, b_bnd, amp, t_b, memory, dt):
    """Step c: (p, spread, t_i, smoothed band powers, regime, reason code)."""
    d = f[basis.m0 - 1:] + a_bnd * basis.law - b_bnd * basis.law_signed
    d2 = d * d
    e = basis.edges
    q = [basis.band_weight[b] * float(np.sum(d2[2 * e[b]:2 * e[b + 1]])) for b in range(BANDS)]
    if memory is None:
        powers = q
    else:
        w = -math.expm1(-dt / MEMORY_TIME)
        powers = [pb + w * (qb - pb) for pb, qb in zip(memory[_POWER:_POWER + BANDS], q)]
    floor = (NOISE_FLOOR * amp) ** 2
    if not powers[-1] > floor:
        return math.nan, math.nan, 0.0, powers, "converging", 0
    if not min(powers) > floor:
        return math.nan, math.nan, 0.0, powers, "not converging", 3
    x = basis.band_x
    l1 = math.log(powers[1] / powers[0])
    l2 = math.log(powers[2] / powers[0])
    p = -l2 / (2.0 * (x[2] - x[0]))
    spread = 0.25 * abs(l1 / (x[1] - x[0]) - (l2 - l1) / (x[2] - x[1]))
    h = basis.h
    r = math.exp((p - 1.0) * (x[2] - math.log(h)))
    t_i = math.sqrt(powers[2]) * basis.band_mu_top * r / (p - 1.0) if p > 1.0 else math.inf
    if p < MIN_DECAY_RATE and t_i > INTERIOR_NEGLIGIBLE * t_b:
        return p, spread, t_i, powers, "not converging", 4
    return p, spread, t_i, powers, "converging", 1


def _relative(value: float, amp: float) -> float:
    if amp > 0.0:
        return value / amp
    return math.inf if value > 0.0 else 0.0


def _estimate(basis: _Basis, f, g, c, dc, tension, end_stress, memory: np.ndarray | None, tau):
    """Steps a-f and h for one state; returns (estimate, memory after the call or None)."""
    n = basis.n
    sf = basis.rows @ f
    sg = basis.rows @ g
    ns = basis.n_samples
    amp = max(basis.amplitude(sf), math.sqrt(0.5 * float(f @ f)))
    s0 = tension + end_stress[0] - c * c
    s1 = tension + end_stress[1] - c * c
    if not (s0 > 0.0 and s1 > 0.0):
        peak = amp if memory is None or not memory[_STARTED] else max(amp, memory[_PEAK])
        est = TruncationEstimate(math.inf, math.inf, amp, math.inf, math.nan, math.nan, math.nan, math.nan,
                                 "not converging", reason_text(2, n, math.nan, min(s0, s1)), n,
                                 peak, math.inf, 2, (math.inf, math.nan, math.nan))
        return est, memory
    x_o, x_e = float(sf[2 * ns]), float(sf[2 * ns + 1])
    y_o, y_e = float(sg[2 * ns]), float(sg[2 * ns + 1])
    a_bnd = (2.0 * c * (y_o + y_e) + dc * (x_o + x_e)) / s0
    b_bnd = (2.0 * c * (y_e - y_o) + dc * (x_e - x_o)) / s1
    h = basis.h
    t_b = (2.0 * KAPPA_BOUNDARY / math.pi ** 3) * max(abs(a_bnd), abs(b_bnd)) / h ** 2
    e_b = (4.0 / math.pi ** 4) * (a_bnd * a_bnd + b_bnd * b_bnd) / (3.0 * h ** 3)
    started = memory is not None and bool(memory[_STARTED])
    dt = tau - memory[_TAU] if started else 0.0
    if basis.pairs:
        p, spread, t_i, powers, regime, code = _interior(basis, f, a_bnd, b_bnd, amp, t_b,
                                                         memory if started else None, dt)
    else:
        p = spread = math.nan
        t_i = 0.0
        powers = [0.0] * BANDS
        regime, code = "undetermined", 5
    f2, g2 = f * f, g * g
    ef, mf = float(basis.k2 @ f2), float(np.sum(f2))
    eg, mg = float(np.sum(g2)), float(basis.inv_k2 @ g2)
    energy, mass = ef + eg, mf + mg
    omega = math.sqrt(energy / mass) if mass > 0.0 else 0.0
    rate = e_b / energy if energy > 0.0 else 0.0
    linear = eg + (tension - c * c) * ef
    if started:
        smoothed = memory[_ENERGY] + (-math.expm1(-dt / GROWTH_MEMORY)) * (linear - memory[_ENERGY])
        sigma = 0.0
        if dt > 0.0 and smoothed > 0.0 and memory[_ENERGY] > 0.0:
            sigma = math.log(smoothed / memory[_ENERGY]) / (2.0 * dt)
        shift = memory[_SHIFT] * math.exp(-max(sigma, 0.0) * dt) + 0.5 * (rate + memory[_RATE]) * dt
        peak = max(amp, memory[_PEAK] * math.exp(-dt / PEAK_MEMORY))
        above = memory[_ABOVE]
    else:
        smoothed, shift, peak, above = linear, 0.0, amp, 0.0
    amp_t = max(basis.amplitude(sg), math.sqrt(0.5 * float(g @ g)))
    drift_abs = shift * math.hypot(amp_t, IN_PHASE_SHARE * omega * amp)
    tail = math.hypot(t_b, t_i)
    if energy == 0.0:
        error = 0.0
    elif amp == 0.0:
        error = math.inf if tail + drift_abs > 0.0 else NOISE_FLOOR
    else:
        error = max(NOISE_FLOOR, (tail + drift_abs) / amp)
    absolute = 0.0 if energy == 0.0 else max(NOISE_FLOOR * amp, tail + drift_abs)
    if energy == 0.0:
        peak_error = 0.0
    elif peak == 0.0:
        peak_error = math.inf if absolute > 0.0 else NOISE_FLOOR
    else:
        peak_error = max(NOISE_FLOOR, absolute / peak)
    new_memory = None
    if memory is not None:
        new_memory = np.array([1.0, tau, *powers, shift, rate, smoothed, peak, above])
    est = TruncationEstimate(error, absolute, amp, _relative(t_b, amp), _relative(t_i, amp),
                             _relative(drift_abs, amp), p, spread, regime,
                             reason_text(code, n, p, min(s0, s1)), n, peak, peak_error, code,
                             (t_b, t_i, drift_abs))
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
    """The estimate along a run: smooths the residual band powers, accumulates the drift, holds
    the peak amplitude and the crossing state of a tolerance.

    Call :meth:`update` (or :meth:`observe` with a Stepper) at increasing times, at least every
    ~0.1 in tau (the drift is integrated by the trapezoid rule between calls, and its rate
    oscillates at twice the vibration frequency); a :class:`~viscostring.core.integrate.Stepper`
    does this itself (``Stepper.truncation``). Memory: MEMORY_SIZE numbers (:data:`MEMORY_FIELDS`;
    :meth:`memory` / :meth:`set_memory`, or :meth:`get_state` / :meth:`set_state` as a dict).

    Parameters
    ----------
    n_modes : int
        Mode count N of the states that will be passed.
    """

    def __init__(self, n_modes: int):
        self._basis = _Basis(n_modes)
        self.n_modes = self._basis.n
        self._memory = np.zeros(MEMORY_SIZE)

    def reset(self) -> None:
        """Forget the memory (the next call starts a new run)."""
        self._memory[:] = 0.0

    @property
    def started(self) -> bool:
        """True once an update has been taken in."""
        return bool(self._memory[_STARTED])

    @property
    def tau(self) -> float:
        """Time of the last update (nan before the first)."""
        return float(self._memory[_TAU]) if self.started else math.nan

    def update(self, tau: float, f, df, speed: float = 0.0, acceleration: float = 0.0, tension: float = 1.0,
               end_stress=(0.0, 0.0)) -> TruncationEstimate:
        """Estimate at ``tau`` (>= the previous call's time); arguments as in :func:`truncation_estimate`."""
        tau = check_finite("tau", tau)
        if self.started and tau < self._memory[_TAU]:
            raise ValueError(f"tau must be >= the previous update's time {self._memory[_TAU]!r}, got {tau!r}")
        f = _as_state("f", f, self.n_modes)
        df = _as_state("df", df, self.n_modes)
        est, memory = _estimate(self._basis, f, df, check_finite("speed", speed),
                                check_finite("acceleration", acceleration), check_positive("tension", tension),
                                _pair("end_stress", end_stress), self._memory, tau)
        self._memory[:] = memory
        return est

    def observe(self, stepper) -> TruncationEstimate:
        """Estimate of a :class:`~viscostring.core.integrate.Stepper`'s current state (speed,
        acceleration and tension from its model's excitation, end stresses from :func:`end_stress`)."""
        model = stepper.model
        c, dc, tension = model.excitation.at(stepper.tau)
        n = model.n_modes
        return self.update(stepper.tau, stepper.y[:n], stepper.y[n:2 * n], c, dc, tension,
                           end_stress(model, stepper.y, stepper.history))

    def crossing(self, estimate: TruncationEstimate, tol: float) -> bool:
        """The warning rule of step h: True when ``estimate`` (of the last update) starts a new
        excursion of the peak-relative error above ``tol``; updates the crossing state."""
        was_above = bool(self._memory[_ABOVE])
        above = estimate.peak_error > (REARM_FRACTION * tol if was_above else tol)
        self._memory[_ABOVE] = 1.0 if above else 0.0
        return above and not was_above

    def memory(self) -> np.ndarray:
        """Copy of the memory, shape (MEMORY_SIZE,) (all zeros before the first update)."""
        return self._memory.copy()

    def memory_view(self) -> np.ndarray:
        """The memory array itself (the compiled backend updates it in place)."""
        return self._memory

    def set_memory(self, memory) -> None:
        """Restore a memory from :meth:`memory`."""
        arr = np.asarray(memory, dtype=float)
        if arr.shape != (MEMORY_SIZE,) or not np.isfinite(arr).all():
            raise ValueError(f"memory must be a finite array of shape ({MEMORY_SIZE},), got {arr!r}")
        self._memory[:] = arr

    def get_state(self) -> dict:
        """Copy of the memory as a dict (empty dict before the first call)."""
        m = self._memory
        if not m[_STARTED]:
            return {}
        powers = m[_POWER:_POWER + BANDS].copy() if self._basis.pairs else np.empty(0)
        return {"tau": float(m[_TAU]), "powers": powers, "shift": float(m[_SHIFT]), "rate": float(m[_RATE]),
                "energy": float(m[_ENERGY]), "peak": float(m[_PEAK]), "above": bool(m[_ABOVE])}

    def set_state(self, state: dict) -> None:
        """Restore a memory from :meth:`get_state` (an empty dict resets)."""
        if not state:
            self.reset()
            return
        powers = np.array(state["powers"], dtype=float)
        want = (BANDS,) if self._basis.pairs else (0,)
        if powers.shape != want:
            raise ValueError(f"state powers must have shape {want} for n_modes={self.n_modes}, got {powers.shape}")
        m = np.zeros(MEMORY_SIZE)
        m[_STARTED] = 1.0
        m[_TAU] = check_finite("tau", state["tau"])
        m[_POWER:_POWER + powers.size] = [check_nonnegative("powers", v) for v in powers]
        m[_SHIFT] = check_nonnegative("shift", state["shift"])
        m[_RATE] = check_nonnegative("rate", state["rate"])
        m[_ENERGY] = check_finite("energy", state["energy"])
        m[_PEAK] = check_nonnegative("peak", state["peak"])
        m[_ABOVE] = 1.0 if state["above"] else 0.0
        self._memory[:] = m


def _time_text(tau: float) -> str:
    return f"tau = {tau:.4g}"


@dataclass
class TruncationRecord:
    """The truncation-error estimates of a run at its output times, and the verdict against a
    tolerance (the warning rule of step h, applied at the outputs).

    Attributes
    ----------
    tau : ndarray, shape (K,)
        Output times.
    values : ndarray, shape (K, ESTIMATE_SIZE)
        One flat estimate per output (ESTIMATE_FIELDS).
    tolerance : float
        The tolerance of the peak-relative error.
    """

    tau: np.ndarray
    values: np.ndarray
    tolerance: float

    def __getitem__(self, name: str) -> np.ndarray:
        """One field over the outputs (a name of ESTIMATE_FIELDS)."""
        return self.values[:, ESTIMATE_FIELDS.index(name)]

    @property
    def error(self) -> np.ndarray:
        """Estimated relative error at each output (step e), shape (K,)."""
        return self["error"]

    @property
    def peak_error(self) -> np.ndarray:
        """Estimated error relative to the peak-hold amplitude (step h), shape (K,)."""
        return self["peak_error"]

    @property
    def regime(self) -> list[str]:
        """The regime at each output."""
        return [REGIMES[int(v)] for v in self["regime"]]

    def estimates(self) -> list[TruncationEstimate]:
        """The estimates as TruncationEstimate objects."""
        return [estimate_from_array(row) for row in self.values]

    @property
    def converged(self) -> bool:
        """True when the peak-relative error stays within the tolerance at every output."""
        return not bool(np.any(self.peak_error > self.tolerance))

    def excursions(self) -> list[tuple[int, int]]:
        """(first, last) output index of each excursion of the peak-relative error above the
        tolerance: one per crossing (the rule of :meth:`TruncationMonitor.crossing`: an excursion
        ends where the error falls to REARM_FRACTION of the tolerance)."""
        pe, tol = self.peak_error, self.tolerance
        out, start, last = [], None, None
        for k, v in enumerate(pe):
            if start is None:
                if v > tol:
                    start = last = k
            elif v > REARM_FRACTION * tol:
                if v > tol:
                    last = k
            else:
                out.append((start, last))
                start = None
        if start is not None:
            out.append((start, last))
        return out

    def modes_needed(self, last: int | None = None) -> int | None:
        """The mode count predicted to meet the tolerance at every output (up to index ``last``):
        the largest of step g over the outputs, relative to the peak amplitude; None when an
        output is "not converging" or no count qualifies."""
        counts = []
        for est in self.estimates()[:None if last is None else last + 1]:
            if est.regime == "not converging":
                return None
            if est.error == 0.0:
                continue
            count = est.modes_needed(self.tolerance, est.peak_amplitude if est.peak_amplitude > 0.0 else None)
            if count is None:
                return None
            counts.append(count)
        return max(counts, default=MIN_MODES)

    def messages(self, local_strain: bool | None = None, time_text=_time_text) -> list[str]:
        """One warning text per crossing of the tolerance: the estimated error and when, and either
        the mode count predicted to meet the tolerance or, in a regime where no mode count
        converges, why, and what does help (only where it does)."""
        excursions = self.excursions()
        if not excursions:
            return []
        estimates = self.estimates()
        pe = self.peak_error
        first_ok = self.tau[excursions[0][0]] if excursions[0][0] > 0 else None
        out = []
        for k0, k1 in excursions:
            kw = k0 + int(np.argmax(pe[k0:k1 + 1]))
            text = crossing_text(self.tolerance, time_text(self.tau[k0]), pe[k0], pe[kw], time_text(self.tau[kw]))
            bad = next((k for k in range(k1 + 1) if estimates[k].regime == "not converging"), None)
            if bad is None:
                # the count for the run up to its first "not converging" output (past it no count holds)
                first_bad = next((k for k, e in enumerate(estimates) if e.regime == "not converging"), None)
                end = self.tau.size - 1 if first_bad is None else first_bad - 1
                span = "" if end == self.tau.size - 1 else f" up to {time_text(self.tau[end])}"
                out.append(text + count_text(self.modes_needed(end), span))
                continue
            out.append(text + "; " + no_count_text(estimates[bad].reason_code, estimates[bad].decay_rate,
                                                   time_text(self.tau[bad]), local_strain,
                                                   None if first_ok is None else time_text(first_ok)))
        return out


def crossing_text(tol: float, start: str, start_error: float, largest: float, largest_at: str) -> str:
    """The head of a convergence warning: the tolerance, when the excursion starts, its error
    there, and its largest error and when (the same words in simulate and both string FMUs)."""
    return (f"modal series not converged to the tolerance {tol:g} from {start}: "
            f"estimated error {start_error:.2g} there, largest {largest:.2g} at {largest_at}")


def count_text(count: int | None, span: str = "") -> str:
    """The tail of a convergence warning where more modes help: the predicted mode count."""
    return (f"; n_modes = {count} is predicted to meet it{span}" if count is not None
            else "; no mode count up to 2^20 is predicted to meet it")


def no_count_text(reason_code: int, decay_rate: float, when: str, local_strain: bool | None,
                  converged_until: str | None, averaged: str = "strain averaged") -> str:
    """Why no mode count converges (the estimate's reason code and decay exponent), and what
    helps (only what does; ``averaged`` names the span-averaged strain option of the caller)."""
    name = REASONS[reason_code]
    if name == "no stiffness":
        why = ("there is no restoring stiffness at a support from " + when + " (T + sigma - c^2 <= 0: the speed "
               "reaches the critical speed or the span goes slack), so no mode count converges")
        helps = ["a speed below the critical speed or a higher tension"]
    elif name == "steepening":
        why = (f"from {when} the top modes decay like m^-{decay_rate:.2f}, slower than m^-{MIN_DECAY_RATE:g} "
               "(a steepening slope or energy climbing the mode ladder), so no mode count converges")
        helps = [f"the span-averaged strain ({averaged}), which does not steepen"] if local_strain else []
    else:
        why = f"from {when} the top modes do not decay, so no mode count converges"
        helps = []
    if converged_until is not None:
        helps.append(f"a run that ends before {converged_until} (converged to the tolerance until then)")
    return why + ("; what helps: " + "; or ".join(helps) if helps else "")


#: Layout of a :class:`CrossingWarnings` memory (floats; the native string FMU keeps the same):
#: checked (0/1: a check was taken), the open excursion's start time, its error there, its largest
#: error and when, the largest predicted count so far (0: none yet), no_count (1: a check predicted
#: none), bad (1: a "not converging" estimate was seen) with its time, reason code and decay rate,
#: first (0: no crossing yet, 1: the first crossing came after the first check, 2: at it) with the
#: first crossing's time, logged (1: the open excursion's warning was logged). The memory is
#: finite (an FMU state): an infinite error is held as -1 (errors are >= 0 otherwise).
WARNING_FIELDS = ("checked", "start", "start_error", "largest", "largest_time", "count", "no_count", "bad",
                  "bad_time", "bad_reason", "bad_rate", "first", "first_start", "logged")
WARNING_SIZE = len(WARNING_FIELDS)
(_W_CHECKED, _W_START, _W_START_ERROR, _W_LARGEST, _W_LARGEST_TIME, _W_COUNT, _W_NO_COUNT, _W_BAD, _W_BAD_TIME,
 _W_BAD_REASON, _W_BAD_RATE, _W_FIRST, _W_FIRST_START, _W_LOGGED) = range(WARNING_SIZE)


def _held_error(e: float) -> float:
    return -1.0 if e == math.inf else e


def _error_held(h: float) -> float:
    return math.inf if h < 0.0 else h


def fmu_time_text(t: float) -> str:
    """A time [s] in the string FMUs' warnings."""
    return f"t = {t:.6g} s"


class CrossingWarnings:
    """simulate's convergence warnings along a run checked step by step (the string FMUs): one
    warning per crossing of the tolerance by the peak-relative error (the rule of
    :meth:`TruncationMonitor.crossing`, its state in the monitor's memory), in simulate's words,
    logged as soon as its verdict is known: at once when a "not converging" estimate has been seen
    (no mode count converges), else when the excursion ends or the run ends (:meth:`finish`), with
    the excursion's largest error and the mode count predicted for the run so far (the largest
    over the checks, as ``TruncationRecord.modes_needed``). Memory: WARNING_SIZE floats
    (:data:`WARNING_FIELDS`), part of the FMU state.

    Parameters
    ----------
    tolerance : float
        The tolerance of the peak-relative error (``check_tolerance``).
    local_strain : bool
        The run uses the local strain (the span-averaged strain is offered where it helps).
    averaged : str
        How the caller names the span-averaged strain option.
    """

    def __init__(self, tolerance: float, local_strain: bool, averaged: str = "strain = 1"):
        self.tolerance = tolerance
        self.local_strain = local_strain
        self.averaged = averaged
        self.memory = np.zeros(WARNING_SIZE)

    def check_stepper(self, t: float, stepper) -> str | None:
        """:meth:`check` on a Stepper's last estimate, cheaply where nothing can happen (no open
        excursion, "converging", the error within PREDICTION_SAFETY of the tolerance: the estimate
        is then not even built on the kernel backend)."""
        peak_error, not_converging = stepper.truncation_summary()
        monitor = stepper.truncation_monitor
        if not not_converging and not monitor.memory_view()[_ABOVE] and peak_error <= PREDICTION_SAFETY * self.tolerance:
            self.memory[_W_CHECKED] = 1.0
            return None
        return self.check(t, stepper.truncation, monitor)

    def check(self, t: float, estimate: TruncationEstimate, monitor: "TruncationMonitor") -> str | None:
        """Take the estimate of the monitor's last update, at time ``t`` [s]; returns the warning
        text to log now, or None. Updates the monitor's crossing state."""
        m, tol = self.memory, self.tolerance
        pe = estimate.peak_error
        if estimate.regime == "not converging":
            if not m[_W_BAD]:   # the memory stays finite (an FMU state): no measured decay is 0
                rate = estimate.decay_rate if math.isfinite(estimate.decay_rate) else 0.0
                m[_W_BAD:_W_BAD_RATE + 1] = 1.0, t, estimate.reason_code, rate
        elif pe > PREDICTION_SAFETY * tol and estimate.error != 0.0:
            # below 0.7 tol the count is at most N, below any count of an excursion: not needed
            amplitude = estimate.peak_amplitude if estimate.peak_amplitude > 0.0 else None
            count = estimate.modes_needed(tol, amplitude)
            if count is None:
                m[_W_NO_COUNT] = 1.0
            elif count > m[_W_COUNT]:
                m[_W_COUNT] = count
        was_above = bool(monitor.memory_view()[_ABOVE])
        crossed = monitor.crossing(estimate, tol)
        above = bool(monitor.memory_view()[_ABOVE])
        text = None
        if crossed:
            m[_W_START:_W_LARGEST_TIME + 1] = t, _held_error(pe), _held_error(pe), t
            m[_W_LOGGED] = 0.0
            if not m[_W_FIRST]:
                m[_W_FIRST:_W_FIRST_START + 1] = (1.0 if m[_W_CHECKED] else 2.0), t
        elif above and pe > _error_held(m[_W_LARGEST]):
            m[_W_LARGEST:_W_LARGEST_TIME + 1] = _held_error(pe), t
        elif was_above and not above and not m[_W_LOGGED]:
            text = self._text()
        if above and m[_W_BAD] and not m[_W_LOGGED]:
            text = self._text()
            m[_W_LOGGED] = 1.0
        m[_W_CHECKED] = 1.0
        return text

    def finish(self, monitor: "TruncationMonitor") -> str | None:
        """At the end of the run: the warning of an excursion still open and not yet logged."""
        if monitor.memory_view()[_ABOVE] and not self.memory[_W_LOGGED]:
            self.memory[_W_LOGGED] = 1.0
            return self._text()
        return None

    def _text(self) -> str:
        m = self.memory
        text = crossing_text(self.tolerance, fmu_time_text(m[_W_START]), _error_held(m[_W_START_ERROR]),
                             _error_held(m[_W_LARGEST]), fmu_time_text(m[_W_LARGEST_TIME]))
        if not m[_W_BAD]:
            count = None if m[_W_NO_COUNT] else max(int(m[_W_COUNT]), MIN_MODES)
            return text + count_text(count)
        until = fmu_time_text(m[_W_FIRST_START]) if m[_W_FIRST] == 1.0 else None
        return text + "; " + no_count_text(int(m[_W_BAD_REASON]), m[_W_BAD_RATE], fmu_time_text(m[_W_BAD_TIME]),
                                           self.local_strain, until, self.averaged)

    def set_memory(self, memory) -> None:
        """Restore a memory (WARNING_SIZE finite floats)."""
        arr = np.asarray(memory, dtype=float)
        if arr.shape != (WARNING_SIZE,) or not np.isfinite(arr).all():
            raise ValueError(f"warning memory must be a finite array of shape ({WARNING_SIZE},), got {arr!r}")
        self.memory[:] = arr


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
    custom = getattr(model, "end_stress", None)
    if callable(custom):                     # a model that knows its support stresses
        return custom(y, history)
    n = model.n_modes
    if model.frame_law is not None:           # material frame: z_in enters, the trace z(1) leaves
        s0, s1 = model.frame_law.end_stress(y, history)
        return (s0, s1) if not model.local else (3.0 * s0, 3.0 * s1)
    if not model.local:
        s = model.mean_stress(y, history)
        return s, s
    if np.ndim(model.internal(y)) != 2:
        # internal variables that are not pointwise (the material frame's moments): the span-mean
        # stress stands in for the support stress (the secant stiffness enters T + sigma - c^2,
        # where it is a small share at the amplitudes where the estimate converges)
        s = 3.0 * model.mean_stress(y, history)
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




def peak_relative_difference(tau, f, f_ref) -> np.ndarray:
    """Measured counterpart of the peak-relative error (step h): max_x |w_N - w_ref| divided by the
    peak-hold of max_x |w_N| (hold time PEAK_MEMORY) at each time.

    Parameters
    ----------
    tau : array_like, shape (K,)
        Increasing times.
    f, f_ref : array_like, shape (K, N), (K, N_ref)
        As for :func:`series_difference`.

    Returns
    -------
    ndarray, shape (K,)
    """
    tau = np.asarray(tau, dtype=float)
    f = np.atleast_2d(np.asarray(f, dtype=float))
    f_ref = np.atleast_2d(np.asarray(f_ref, dtype=float))
    n, n_ref = f.shape[1], f_ref.shape[1]
    x = np.linspace(0.0, 1.0, DIFFERENCE_POINTS_PER_MODE * n_ref + 1)
    sines = np.sin(np.outer(np.arange(1, n_ref + 1) * math.pi, x))
    diff = f_ref.copy()
    diff[:, :n] -= f
    amp = np.max(np.abs(f @ sines[:n]), axis=1)
    peak = amp.copy()
    for k in range(1, amp.size):
        peak[k] = max(amp[k], peak[k - 1] * math.exp(-(tau[k] - tau[k - 1]) / PEAK_MEMORY))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(peak > 0.0, np.max(np.abs(diff @ sines), axis=1) / peak, np.nan)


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
