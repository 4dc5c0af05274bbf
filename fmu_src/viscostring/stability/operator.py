"""The linearized Galerkin string as a Hamiltonian system in balanced canonical coordinates (docs/model.md 3).

The linear Galerkin system (the equations of motion without their nonlinear right side) is

    f'' + 2 c G f' + (c' G + (T^ - c^2) K) f = 0.

It is Lagrangian, L = |f'|^2/2 + c f'.G f - (T^ - c^2) f.K f/2 (G skew), so with the momentum
p = f' + c G f it is the Hamiltonian system z' = A_H(tau) z, z = [f, p],

    A_H = [[-c G, I], [c^2 G^2 - (T^ - c^2) K, -c G]],

in which c' does not appear. :class:`LinearizedString` holds it in the balanced canonical
coordinates q = Lambda^(1/2) f, P = Lambda^(-1/2) p (Lambda = diag(n pi), a symplectic scaling
that makes the unexcited generator normal, [[0, n pi], [-n pi, 0]] per mode at c = 0).
"""

from __future__ import annotations

import numpy as np

from ..core.basis import SineBasis
from ..core.parameters import check_mode_count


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

        They converge from above to the continuum values n pi (T^ - c^2) / sqrt(T^) (docs/model.md 7.1
        at T^ = 1). Meaningful for subcritical speeds c^2 < T^ only.
        """
        lam = np.linalg.eigvals(self.generator(c, tension))
        w = np.sort(np.abs(lam.imag))
        return w[1::2]


def _norm1(a: np.ndarray) -> np.ndarray:
    """Matrix 1-norm (max column sum) over the last two axes."""
    return np.abs(a).sum(axis=-2).max(axis=-1)
