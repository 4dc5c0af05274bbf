"""Sine-mode Galerkin basis: gyroscopic matrix G, stiffness K and the exact quadrature grid.

V(xi) = sum_n f_n sin(n pi xi), projected with 2 int_0^1 (.) sin(m pi xi) dxi (docs/model.md section 3).
"""

from __future__ import annotations

import numpy as np

from .parameters import check_mode_count


class SineBasis:
    """Galerkin data for N sine modes.

    Attributes
    ----------
    n_modes : int
        Mode count N.
    wavenumbers : ndarray, shape (N,)
        n pi for n = 1..N.
    G : ndarray, shape (N, N)
        Skew gyroscopic matrix G_mn = 2 m n (1 - (-1)^(m+n)) / (m^2 - n^2).
    K : ndarray, shape (N,)
        Diagonal stiffness (n pi)^2.
    x : ndarray, shape (M+1,)
        Uniform quadrature nodes on [0, 1], M = 2N + 1, exact for the cosine polynomials of
        degree <= 4N that the projection produces.
    weights : ndarray, shape (M+1,)
        Trapezoidal weights.
    slope_matrix : ndarray, shape (M+1, N)
        C[j, n] = n pi cos(n pi x_j), so V_x(x_j) = C @ f.
    """

    def __init__(self, n_modes: int, quadrature_intervals: int | None = None):
        self.n_modes = n = check_mode_count("n_modes", n_modes)
        m_min = 2 * n + 1
        if quadrature_intervals is None:
            quadrature_intervals = m_min
        if int(quadrature_intervals) < m_min:
            raise ValueError(f"quadrature_intervals must be >= 2*n_modes+1 = {m_min} for exact "
                             f"projection, got {quadrature_intervals!r}")
        self.quadrature_intervals = M = int(quadrature_intervals)
        idx = np.arange(1, n + 1)
        self.wavenumbers = idx * np.pi
        self.K = self.wavenumbers ** 2
        self.G = gyroscopic_matrix(n)
        self.x = np.linspace(0.0, 1.0, M + 1)
        w = np.full(M + 1, 1.0 / M)
        w[0] = w[-1] = 0.5 / M
        self.weights = w
        self.slope_matrix = np.cos(np.outer(self.x, self.wavenumbers)) * self.wavenumbers
        # Q = -2 C^T (w * s * Vx): fold the factor -2 and the weights into one matrix.
        self.projection_matrix = -2.0 * (self.slope_matrix * w[:, None]).T

    def slope(self, f: np.ndarray) -> np.ndarray:
        """V_x at the quadrature nodes, shape (M+1,)."""
        return self.slope_matrix @ f

    def displacement(self, f: np.ndarray, x: np.ndarray) -> np.ndarray:
        """V(x) for nodes x in [0, 1]."""
        return np.sin(np.outer(np.asarray(x, float), self.wavenumbers)) @ f

    def project_stress(self, s: np.ndarray, vx: np.ndarray) -> np.ndarray:
        """Q_m = -2 m pi int s V_x cos(m pi x) dx, exact for the Galerkin polynomials."""
        return self.projection_matrix @ (s * vx)

    def integrate(self, values: np.ndarray) -> np.ndarray:
        """Trapezoidal integral over [0, 1] along the last axis."""
        return values @ self.weights


def gyroscopic_matrix(n_modes: int) -> np.ndarray:
    """G_mn = 2 int_0^1 n pi cos(n pi x) sin(m pi x) dx = 2 m n (1 - (-1)^(m+n)) / (m^2 - n^2)."""
    m = np.arange(1, n_modes + 1)[:, None].astype(float)
    n = np.arange(1, n_modes + 1)[None, :].astype(float)
    odd = ((m + n) % 2 == 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        G = np.where(odd, 4.0 * m * n / (m ** 2 - n ** 2), 0.0)
    return G
