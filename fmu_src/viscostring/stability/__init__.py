"""Floquet stability of the linearized travelling string under periodic speed and tension (MODEL.md 3, 7.5-7.7).

The linear Galerkin system (MODEL.md section 3 without its nonlinear right side) is

    f'' + 2 c G f' + (c' G + (T^ - c^2) K) f = 0,   c = b0 + b1 sin(Omega0 tau),  T^ = 1 + nu cos(Omega_f tau).

It is Lagrangian, L = |f'|^2/2 + c f'.G f - (T^ - c^2) f.K f/2 (G skew), so with the momentum
p = f' + c G f it is the Hamiltonian system z' = A_H(tau) z, z = [f, p],

    A_H = [[-c G, I], [c^2 G^2 - (T^ - c^2) K, -c G]],

in which c' does not appear. We integrate in the balanced canonical coordinates q = Lambda^(1/2) f,
P = Lambda^(-1/2) p (Lambda = diag(n pi), a symplectic scaling that makes the unexcited generator
normal, [[0, n pi], [-n pi, 0]] per mode at c = 0), with the sixth-order Magnus integrator on three
Gauss nodes. Why Magnus: the generator lies in the Lie algebra sp(2N) and commutators stay in it,
so every step is exp(Omega) with Omega Hamiltonian: the computed monodromy matrix is symplectic to
round-off whatever the step, multipliers come in exact reciprocal pairs, and an undamped unexcited
system has them on the unit circle (a Runge-Kutta method damps or amplifies them by its stability
function, which biases small growth rates). The exponential also treats the fast free oscillation
of the top modes exactly, so the step is set by h ||A||_1 <= 1, not by a stability limit.

Everything is vectorized over batches of parameter points with numpy's stacked matmul: one step
of one batch costs about fifteen (P, 2N, 2N) matrix products. The step count of a point depends on
that point only (quantized to a ladder so that points share batches), so a chart computed in
chunks, serially or on a cluster, is bitwise the same.

Multipliers are those of the monodromy in (f, f') at tau = 0 (a similarity transform of the
canonical one, since c is periodic). Growth rate = ln max|mu| / period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from ..core.basis import SineBasis
from ..core.excitation import Excitation, Harmonic
from ..core.parameters import check_finite, check_mode_count, check_nonnegative, check_positive

#: Step-size rule of the Magnus integrator: h * ||A(tau)||_1 <= MAGNUS_STEP_NORM, with ||A||_1
#: bounded over the period from the excitation amplitudes. Measured against solve_ivp (DOP853,
#: rtol = atol = 1e-13) for N = 4...16 on six speed/tension/combined cases: relative monodromy
#: error <= 2e-6 and growth-rate error <= 5e-10 at 2.0 (<= 2e-8 and 1e-11 at 1.0; the error
#: scales as the sixth power). tests/test_stability.py checks it.
MAGNUS_STEP_NORM = 2.0

#: At least this many Magnus steps per cycle of the fastest excitation component (the generator
#: varies as sin(Omega tau)). It decides the step for few modes: at 8 a Mathieu tongue edge was
#: off by 1e-7 relative, at 16 by < 1e-9 (tests/test_stability.py, zero-speed Mathieu limit).
MIN_STEPS_PER_CYCLE = 16

#: Scaling threshold of the batched matrix exponential: X / 2^s has ||.||_1 <= 1, where the
#: degree-19 Taylor polynomial has truncation error <= e / 20! ~ 1e-18, below round-off (a Magnus
#: exponent at MAGNUS_STEP_NORM = 2 then costs one squaring).
_EXPM_NORM = 1.0
_TAYLOR_DEGREE = 19

#: A point is called unstable when ln max|mu| exceeds this. Stable multipliers of the computed
#: (symplectic to round-off) monodromy sit on the unit circle to ~1e-13, except at a collision
#: (tongue edge) where a defective double eigenvalue is only determined to ~sqrt(eps) ~ 1e-8;
#: 1e-6 per period stays clear of both and moves a tongue edge by < 1e-9 in frequency for the
#: growth rates of interest (growth ~ sqrt(distance) near an edge).
UNSTABLE_LOG_MULTIPLIER = 1.0e-6

#: Names of the Harmonic parameters that a chart may vary.
PARAMETERS = ("b0", "b1", "Omega0", "nu", "Omega_f")

# Gauss-Legendre nodes on [0, 1] for the sixth-order Magnus method.
_GAUSS3 = (0.5 - math.sqrt(15.0) / 10.0, 0.5, 0.5 + math.sqrt(15.0) / 10.0)


# --------------------------------------------------------------------------------------------
# The linear system
# --------------------------------------------------------------------------------------------

class LinearizedString:
    """Linear Galerkin system of N sine modes in balanced canonical coordinates.

    The generator is A(c, T) = A0 + c A1 + c^2 A2 + T A3 (shape (2N, 2N)), Hamiltonian:
    J A symmetric, J = [[0, I], [-I, 0]].

    Parameters
    ----------
    n_modes : int
        Mode count N, in [1, MAX_MODES].
    """

    def __init__(self, n_modes: int):
        self.n_modes = n = check_mode_count("n_modes", n_modes)
        basis = SineBasis(n)
        self.G = basis.G
        self.K = basis.K
        lam = basis.wavenumbers
        self.wavenumbers = lam
        root = np.sqrt(lam)
        g_hat = root[:, None] * self.G / root[None, :]
        w = (self.G @ self.G) / root[:, None] / root[None, :]
        z = np.zeros((n, n))
        diag = np.diag(lam)
        self._g_hat_neg, self._g_hat_t, self._w_plus = -g_hat, g_hat.T.copy(), w + diag
        self.A0 = np.block([[z, diag], [z, z]])
        self.A1 = np.block([[-g_hat, z], [z, g_hat.T]])
        self.A2 = np.block([[z, z], [w + diag, z]])
        self.A3 = np.block([[z, z], [-diag, z]])
        self._norms = tuple(_norm1(a) for a in (self.A0, self.A1, self.A2, self.A3))
        self.generator_basis = np.stack([self.A0, self.A1, self.A2, self.A3])
        # balanced canonical (q, P) -> (f, p): f = Lambda^-1/2 q, p = Lambda^1/2 P
        self._unbalance = np.concatenate([1.0 / root, root])
        self.J = np.block([[z, np.eye(n)], [-np.eye(n), z]])

    def generator(self, c, T) -> np.ndarray:
        """A(c, T); c, T scalars or arrays of shape (P,), result (2N, 2N) or (P, 2N, 2N)."""
        c = np.asarray(c, float)
        T = np.asarray(T, float)
        ce, te = c[..., None, None], T[..., None, None]
        return self.A0 + ce * self.A1 + (ce * ce) * self.A2 + te * self.A3

    def assemble(self, w: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """sum_m w[..., m] A_m for coefficient arrays w of shape (..., 4), by blocks.

        A0 and A3 are diagonal blocks, A1 block-diagonal, A2 one block: this is four times cheaper
        than four full products, and elementwise, so each matrix is rounded the same way
        whatever stack it sits in. ``out`` must come from :meth:`assemble_buffer` (its
        off-diagonal upper-right entries are zero and stay so).
        """
        n = self.n_modes
        if out is None:
            out = np.zeros(w.shape[:-1] + (2 * n, 2 * n))
        w0, w1, w2, w3 = (w[..., m, None, None] for m in range(4))
        np.multiply(w1, self._g_hat_neg, out=out[..., :n, :n])
        np.multiply(w1, self._g_hat_t, out=out[..., n:, n:])
        np.multiply(w2, self._w_plus, out=out[..., n:, :n])
        d = np.arange(n)
        out[..., d, n + d] = w0[..., 0] * self.wavenumbers
        out[..., n + d, d] -= w3[..., 0] * self.wavenumbers
        return out

    def assemble_buffer(self, p: int) -> np.ndarray:
        """Zeroed (3, p, 2N, 2N) buffer for :meth:`assemble`."""
        return np.zeros((3, p, 2 * self.n_modes, 2 * self.n_modes))

    def norm_bound(self, c_max, T_max) -> np.ndarray:
        """Upper bound of ||A(c, T)||_1 over |c| <= c_max, T <= T_max (arrays broadcast)."""
        n0, n1, n2, n3 = self._norms
        c_max = np.asarray(c_max, float)
        return n0 + c_max * n1 + c_max ** 2 * n2 + np.asarray(T_max, float) * n3

    def to_velocity(self, c0) -> np.ndarray:
        """Matrix S with [f, f'] = S z for balanced canonical z at speed c0 (shape (2N, 2N))."""
        n = self.n_modes
        d = np.diag(self._unbalance)
        shear = np.eye(2 * n)
        shear[n:, :n] = -float(c0) * self.G          # f' = p - c G f
        return shear @ d

    def natural_frequencies(self, c: float, tension: float = 1.0) -> np.ndarray:
        """Galerkin natural frequencies (shape (N,), ascending) of the unexcited string at speed c.

        They converge from above to the continuum values n pi (T^ - c^2) / sqrt(T^) (MODEL.md 7.1
        at T^ = 1). Meaningful for subcritical speeds c^2 < T^ only.
        """
        lam = np.linalg.eigvals(self.generator(c, tension))
        w = np.sort(np.abs(lam.imag))
        return w[1::2]


def _norm1(a: np.ndarray) -> np.ndarray:
    """Matrix 1-norm (max column sum) over the last two axes."""
    return np.abs(a).sum(axis=-2).max(axis=-1)


class _Workspace:
    """Preallocated (P, d, d) buffers of the step loop.

    The loop makes ~20 stack-sized temporaries per step; allocating them anew costs little with
    glibc's default malloc, but Dask workers set MALLOC_TRIM_THRESHOLD_, which turns every
    allocation above 128 kB into mmap/munmap with page zeroing (measured: 1.7x slower serially,
    several times slower in workers). All products therefore go into these buffers.
    """

    def __init__(self, p: int, d: int, count: int = 8):
        self.buf = [np.empty((p, d, d)) for _ in range(count)]
        self.diag = np.arange(d)
        self.shape = (p, d, d)


def expm_batch(x: np.ndarray) -> np.ndarray:
    """Matrix exponential of a stack (P, n, n) (or one (n, n)) by scaling, Taylor degree 19 and squaring.

    The scaling power is chosen per matrix from its own 1-norm, and every operation acts on each
    matrix separately, so the result of one matrix does not depend on the others in the stack.
    """
    x = np.asarray(x, float)
    single = x.ndim == 2
    x = np.array(x[None] if single else x, dtype=float, order="C")
    ws = _Workspace(x.shape[0], x.shape[-1])
    out = _expm_inplace(x, ws)
    return (out[0] if single else out).copy()


_TAYLOR_BLOCKS = np.array([[1.0 / math.factorial(4 * i + r) for r in range(4)]
                           for i in range(_TAYLOR_DEGREE // 4 + 1)])


def _expm_inplace(x: np.ndarray, ws: _Workspace) -> np.ndarray:
    """exp of the stack ``x`` (overwritten: scaled in place); result in one of ws.buf[4:7].

    Paterson-Stockmeyer in x^4 for sum_{j<=19} x^j / j! (7 matrix products). Elementwise
    combinations, not one BLAS call over the stack: a GEMM's rounding may depend on where a
    matrix sits in the stack, and charts must not depend on how points are batched.
    """
    b = ws.buf
    x2, x3, x4, acc, blk, tmp, sq = b[1], b[2], b[3], b[4], b[5], b[6], b[7]
    np.abs(x, out=tmp)
    norms = tmp.sum(axis=-2).max(axis=-1)
    with np.errstate(divide="ignore"):
        s = np.where(norms > _EXPM_NORM, np.ceil(np.log2(norms / _EXPM_NORM)), 0.0).astype(int)
    if s.any():
        x *= np.ldexp(1.0, -s)[:, None, None]
    np.matmul(x, x, out=x2)
    np.matmul(x2, x, out=x3)
    np.matmul(x2, x2, out=x4)
    diag = ws.diag

    def block(i, out):
        c = _TAYLOR_BLOCKS[i]
        np.multiply(x3, c[3], out=out)
        np.multiply(x2, c[2], out=tmp)
        out += tmp
        np.multiply(x, c[1], out=tmp)
        out += tmp
        out[:, diag, diag] += c[0]

    block(_TAYLOR_BLOCKS.shape[0] - 1, acc)
    for i in range(_TAYLOR_BLOCKS.shape[0] - 2, -1, -1):
        np.matmul(x4, acc, out=sq)
        block(i, blk)
        blk += sq
        acc, blk = blk, acc
    for k in range(int(s.max(initial=0))):
        np.matmul(acc, acc, out=sq)
        np.copyto(acc, sq, where=(s > k)[:, None, None])
    return acc


# Magnus exponent from the Gauss-node generators A_j (Blanes, Casas & Ros 2000, sixth order):
# alpha1 = h A_2, alpha2 = sqrt(15)/3 h (A_3 - A_1), alpha3 = 10/3 h (A_3 - 2 A_2 + A_1);
# C1 = [a1, a2], C2 = -[a1, 2 a3 + C1] / 60, Omega = a1 + a3/12 + [-20 a1 - a3 + C1, a2 + C2] / 240.
_R15 = math.sqrt(15.0)
_ALPHA = np.array([[0.0, 1.0, 0.0], [-_R15 / 3.0, 0.0, _R15 / 3.0], [10.0 / 3.0, -20.0 / 3.0, 10.0 / 3.0]])


def _magnus6_inplace(a1, a2, a3, ws: _Workspace) -> np.ndarray:
    """Sixth-order Magnus exponent from the alpha combinations (each (P, d, d)); result is ws.buf[0]."""
    t0, t1, t2, t3 = ws.buf[0], ws.buf[1], ws.buf[2], ws.buf[3]
    np.matmul(a1, a2, out=t0)
    np.matmul(a2, a1, out=t1)
    t0 -= t1                                   # C1
    np.multiply(a3, 2.0, out=t1)
    t1 += t0                                   # 2 a3 + C1
    np.matmul(a1, t1, out=t2)
    np.matmul(t1, a1, out=t3)
    t2 -= t3
    t2 *= -1.0 / 60.0                          # C2
    np.multiply(a1, -20.0, out=t1)
    t1 -= a3
    t1 += t0                                   # -20 a1 - a3 + C1
    np.add(a2, t2, out=t3)                     # a2 + C2
    np.matmul(t1, t3, out=t0)
    np.matmul(t3, t1, out=t2)
    t0 -= t2
    t0 *= 1.0 / 240.0
    np.multiply(a3, 1.0 / 12.0, out=t1)
    t0 += t1
    t0 += a1
    return t0


def _propagate(system: LinearizedString, coefficients, periods: np.ndarray, n_steps: int) -> np.ndarray:
    """Canonical fundamental matrices over one period for a batch sharing ``n_steps``.

    ``coefficients(tau)`` maps node times of shape (P,) to (c, T) arrays of shape (P,).
    Returns shape (P, 2N, 2N).
    """
    p = periods.shape[0]
    dim = 2 * system.n_modes
    h = periods / n_steps
    ws = _Workspace(p, dim)
    alpha = system.assemble_buffer(p)
    y = np.broadcast_to(np.eye(dim), (p, dim, dim)).copy()
    y_next = np.empty_like(y)
    coef = np.empty((3, p, 4))
    coef[..., 0] = 1.0
    for k in range(n_steps):
        t0 = k * h
        # generator coefficients [1, c, c^2, T] at the three nodes: shape (3, P, 4)
        for j, node in enumerate(_GAUSS3):
            c, T = coefficients(t0 + node * h)
            coef[j, :, 1], coef[j, :, 2], coef[j, :, 3] = c, c * c, T
        # alpha_i = h sum_j ALPHA_ij A(node j), elementwise (batch-independent rounding)
        w = (_ALPHA[:, 0, None, None] * coef[0] + _ALPHA[:, 1, None, None] * coef[1]
             + _ALPHA[:, 2, None, None] * coef[2]) * h[None, :, None]
        system.assemble(w, out=alpha)
        omega = _magnus6_inplace(alpha[0], alpha[1], alpha[2], ws)
        e = _expm_inplace(omega, ws)
        np.matmul(e, y, out=y_next)
        y, y_next = y_next, y
    return y


# --------------------------------------------------------------------------------------------
# Harmonic parameter points (vectorized)
# --------------------------------------------------------------------------------------------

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


def _ladder(n: np.ndarray) -> np.ndarray:
    """Round step counts up to {1, 1.25, 1.5, 1.75} x 2^k (at most 25 % extra work), so that
    points with nearby counts share one batch while each point's count depends on it alone."""
    n = np.maximum(np.asarray(n, float), 4.0)
    k = np.floor(np.log2(n))
    base = np.ldexp(1.0, k.astype(int))
    frac = np.ceil(n / base * 4.0 - 1e-12) / 4.0
    return np.ceil(base * frac).astype(int)


def step_counts(system: LinearizedString, points: dict, periods: np.ndarray) -> np.ndarray:
    """Magnus steps per period for each point (see MAGNUS_STEP_NORM, MIN_STEPS_PER_CYCLE)."""
    c_max = np.abs(points["b0"]) + np.abs(points["b1"])
    t_max = 1.0 + np.abs(points["nu"])
    by_norm = periods * system.norm_bound(c_max, t_max) / MAGNUS_STEP_NORM
    w_max = np.maximum(np.where(points["b1"] != 0.0, points["Omega0"], 0.0),
                       np.where(points["nu"] != 0.0, points["Omega_f"], 0.0))
    by_cycle = MIN_STEPS_PER_CYCLE * periods * w_max / (2.0 * math.pi)
    return _ladder(np.ceil(np.maximum(by_norm, by_cycle)))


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
            out[idx] = _propagate(system, _harmonic_coefficients(points, idx), periods[idx], int(n))
    return BatchMonodromy(system, out, periods, counts, points)


# --------------------------------------------------------------------------------------------
# Multipliers, growth and the modes that take part
# --------------------------------------------------------------------------------------------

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


# --------------------------------------------------------------------------------------------
# Single excitation (any periodic Excitation)
# --------------------------------------------------------------------------------------------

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
            n_steps = int(_ladder(np.ceil(max(period * rho / MAGNUS_STEP_NORM, MIN_STEPS_PER_CYCLE))))
        else:
            n_steps = int(steps)
        y = _propagate(system, _excitation_coefficients(excitation), np.array([period]), n_steps)[0]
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


# --------------------------------------------------------------------------------------------
# Charts
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ChartSpec:
    """A plane of Harmonic parameters: ``y`` rows against ``x`` columns, others fixed.

    Parameters
    ----------
    x, y : str
        Names from PARAMETERS (distinct).
    x_values, y_values : tuple of float
        Column and row values.
    fixed : tuple of (name, value)
        The remaining parameters (missing ones are 0).
    n_modes : int
    """

    x: str
    x_values: tuple
    y: str
    y_values: tuple
    fixed: tuple = ()
    n_modes: int = 8

    def __post_init__(self):
        for name in (self.x, self.y):
            if name not in PARAMETERS:
                raise ValueError(f"chart axis must be one of {PARAMETERS}, got {name!r}")
        if self.x == self.y:
            raise ValueError(f"x and y must differ, both are {self.x!r}")
        object.__setattr__(self, "x_values", tuple(float(v) for v in np.ravel(self.x_values)))
        object.__setattr__(self, "y_values", tuple(float(v) for v in np.ravel(self.y_values)))
        if not self.x_values or not self.y_values:
            raise ValueError("x_values and y_values must be non-empty")
        fixed = dict(self.fixed)
        for name, value in fixed.items():
            if name not in PARAMETERS:
                raise ValueError(f"fixed parameter must be one of {PARAMETERS}, got {name!r}")
            if name in (self.x, self.y):
                raise ValueError(f"{name!r} is a chart axis and cannot also be fixed")
            check_finite(name, value)
        object.__setattr__(self, "fixed", tuple(sorted((k, float(v)) for k, v in fixed.items())))
        object.__setattr__(self, "n_modes", check_mode_count("n_modes", self.n_modes))

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.y_values), len(self.x_values)

    def point_arrays(self, rows) -> dict[str, np.ndarray]:
        """The five parameters on grid rows ``rows`` (flat, row-major, len(rows) * nx)."""
        rows = np.asarray(rows, int)
        xv = np.asarray(self.x_values)
        yv = np.asarray(self.y_values)[rows]
        xx, yy = np.meshgrid(xv, yv)
        pts = {k: np.zeros(xx.size) for k in PARAMETERS}
        for k, v in self.fixed:
            pts[k][:] = v
        pts[self.x] = xx.ravel()
        pts[self.y] = yy.ravel()
        return pts


#: Fields of a chart, all arrays of shape (rows, nx).
CHART_FIELDS = ("growth_rate", "max_multiplier", "unstable", "mode", "second_mode", "mode_share",
                "sine_mode", "period", "steps")


def chart_rows(spec: ChartSpec, rows, batch_size: int = 256) -> dict[str, np.ndarray]:
    """Stability figures on the grid rows ``rows`` of ``spec`` (each field shape (len(rows), nx)).

    This is the unit of work of a parallel chart: its values depend on each point alone.
    """
    rows = np.atleast_1d(np.asarray(rows, int))
    if rows.size and (rows.min() < 0 or rows.max() >= spec.shape[0]):
        raise ValueError(f"rows must lie in [0, {spec.shape[0] - 1}], got {rows.min()}..{rows.max()}")
    pts = spec.point_arrays(rows)
    batch = monodromy_batch(spec.n_modes, batch_size=batch_size, **pts)
    summ = summarize(batch)
    shape = (rows.size, len(spec.x_values))
    fields = {"growth_rate": summ.growth_rate, "max_multiplier": summ.max_multiplier,
              "unstable": summ.unstable, "mode": summ.mode, "second_mode": summ.second_mode,
              "mode_share": summ.mode_share, "sine_mode": summ.sine_mode, "period": summ.periods,
              "steps": summ.steps}
    return {k: np.asarray(v).reshape(shape) for k, v in fields.items()}


@dataclass
class Chart:
    """A computed stability chart: ``spec`` and the CHART_FIELDS arrays of shape spec.shape."""

    spec: ChartSpec
    fields: dict

    def __getitem__(self, name: str) -> np.ndarray:
        return self.fields[name]


def assemble_chart(spec: ChartSpec, pieces) -> Chart:
    """Chart from (rows, chart_rows(...)) pieces covering every row once."""
    ny, nx = spec.shape
    out = {}
    seen = np.zeros(ny, int)
    for rows, fields in pieces:
        rows = np.atleast_1d(np.asarray(rows, int))
        seen[rows] += 1
        for k, v in fields.items():
            if k not in out:
                out[k] = np.full((ny, nx), np.nan if v.dtype.kind == "f" else 0, dtype=v.dtype)
            out[k][rows] = v
    if not np.all(seen == 1):
        raise ValueError(f"pieces must cover each row exactly once; missing rows "
                         f"{np.flatnonzero(seen == 0).tolist()}, repeated {np.flatnonzero(seen > 1).tolist()}")
    return Chart(spec, out)


def stability_chart(spec: ChartSpec, rows_per_chunk: int | None = None) -> Chart:
    """Serial chart: every row of ``spec`` (in chunks of ``rows_per_chunk`` rows, default all)."""
    ny = spec.shape[0]
    step = ny if rows_per_chunk is None else max(1, int(rows_per_chunk))
    chunks = [np.arange(i, min(i + step, ny)) for i in range(0, ny, step)]
    return assemble_chart(spec, [(r, chart_rows(spec, r)) for r in chunks])


# --------------------------------------------------------------------------------------------
# Tongues: edges, centre, half-width; theory for the tension tongue
# --------------------------------------------------------------------------------------------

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

    MODEL.md 7.5: centre 2 n pi (1 - b0^2), half-width nu |sin(n pi b0)| / (2 b0), growth rate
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
    only to itself (the sum resonance of MODEL.md 7.5, ``rungs=0``) but, through difference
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


# --------------------------------------------------------------------------------------------
# Independent check: the linear transient and its measured growth rate
# --------------------------------------------------------------------------------------------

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
