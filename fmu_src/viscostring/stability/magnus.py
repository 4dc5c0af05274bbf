"""Monodromy by the sixth-order Magnus integrator on three Gauss nodes, batched over parameter points.

Why Magnus: the generator lies in the Lie algebra sp(2N) and commutators stay in it, so every
step is exp(Omega) with Omega Hamiltonian: the computed monodromy matrix is symplectic to
round-off whatever the step, multipliers come in exact reciprocal pairs, and an undamped
unexcited system has them on the unit circle (a Runge-Kutta method damps or amplifies them by its
stability function, which biases small growth rates). The exponential also treats the fast free
oscillation of the top modes exactly, so the step is set by h ||A||_1 <= MAGNUS_STEP_NORM, not by
a stability limit.

Everything is vectorized over batches of points with numpy's stacked matmul: one step of one
batch costs about fifteen (P, 2N, 2N) matrix products, and every operation acts on each matrix
separately, so a point's result does not depend on the batch it sits in.
"""

from __future__ import annotations

import math

import numpy as np

from .operator import LinearizedString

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

# Gauss-Legendre nodes on [0, 1] for the sixth-order Magnus method.
_GAUSS3 = (0.5 - math.sqrt(15.0) / 10.0, 0.5, 0.5 + math.sqrt(15.0) / 10.0)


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


def propagate(system: LinearizedString, coefficients, periods: np.ndarray, n_steps: int) -> np.ndarray:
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


def ladder(n: np.ndarray) -> np.ndarray:
    """Round step counts up to {1, 1.25, 1.5, 1.75} x 2^k (at most 25 % extra work), so that
    points with nearby counts share one batch while each point's count depends on it alone."""
    n = np.maximum(np.asarray(n, float), 4.0)
    k = np.floor(np.log2(n))
    base = np.ldexp(1.0, k.astype(int))
    frac = np.ceil(n / base * 4.0 - 1e-12) / 4.0
    return np.ceil(base * frac).astype(int)
