"""The semi-discrete Galerkin equations of the travelling viscoelastic string (docs/model.md section 3).

    f'' + 2 c G f' + c' G f + (T^ - c^2) K f = Q(f, memory),   Q_m = -2 m pi int s V_x cos(m pi x) dx

State vector y = [f (N), f' (N), z (n_internal * P), D (optional, 1)], where z are the material's
internal ODE variables at the P strain points and D the accumulated dissipation (for the W budget).
The hereditary memory of integral laws is not part of y: the stepper keeps it and passes it in.

With ``frame="material"`` the internal variables travel with the material (docs/material_frame.md,
``core.material_frame``): z is then the block of moments of each term's field, and the memory is
the frame memory (the moments of integral laws and the inflow record).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .basis import SineBasis
from .excitation import Constant, Excitation
from .material_frame import MaterialFrame, has_internal_variables
from .materials import Elastic, Material
from .parameters import check_finite, registry_entry

@dataclass(frozen=True)
class StrainKind:
    """One strain measure: its stable integer code (the FMU's ``strain`` Integer), name and label."""

    code: int
    name: str
    label: str
    description: str


#: The strain registry (codes fixed once published, as for the materials).
STRAIN_REGISTRY: tuple[StrainKind, ...] = (
    StrainKind(0, "local", "local", "local Lagrangian strain w_x^2/2 (the paper's)"),
    StrainKind(1, "averaged", "span-averaged", "span-averaged (Kirchhoff-Carrier) strain"),
)
#: Strain names accepted by StringModel (in registry order).
STRAINS = tuple(k.name for k in STRAIN_REGISTRY)


def strain_kind(key) -> StrainKind:
    """The strain entry for a name (str) or an integer code; ValueError naming the allowed ones."""
    return registry_entry(STRAIN_REGISTRY, key, "strain")


@dataclass(frozen=True)
class FrameKind:
    """One frame of the hereditary law: its stable integer code (the FMU's ``frame`` Integer),
    name and description."""

    code: int
    name: str
    label: str
    description: str


#: The frame registry (codes fixed once published).
FRAME_REGISTRY: tuple[FrameKind, ...] = (
    FrameKind(0, "spatial", "spatial frame",
              "the hereditary integral at a fixed point of the span (the paper's)"),
    FrameKind(1, "material", "material frame",
              "the stress history travels with the material, which enters the span relaxed at "
              "the inflow strain"),
)
#: Frame names accepted by StringModel (in registry order).
FRAMES = tuple(k.name for k in FRAME_REGISTRY)


def frame_kind(key) -> FrameKind:
    """The frame entry for a name (str) or an integer code; ValueError naming the allowed ones."""
    return registry_entry(FRAME_REGISTRY, key, "frame")


class StringModel:
    """N-mode Galerkin model.

    Parameters
    ----------
    n_modes : int
        Number of sine modes N (>= 1).
    material : Material
        Constitutive law (see ``materials``).
    strain : {"local", "averaged"}
        The paper's local Lagrangian strain e = V_x^2/2 (stress varies along the span), or the
        span-averaged Kirchhoff-Carrier strain e = 1/2 int V_x^2 dx (uniform stress).
    excitation : Excitation, optional
        Speed, acceleration and tension ratio in time; default: at rest, T = T0.
    quadrature_intervals : int, optional
        Quadrature intervals M for the local strain (default 2N + 1, the least that is exact).
    track_dissipation : bool
        Append the accumulated dissipation int_0^tau int D dx dtau to the state (for the W budget;
        spatial frame only: the material frame's budget has advective end terms, see ``budget``).
    frame : {"spatial", "material"}
        Where the hereditary law is evaluated: at a fixed point of the span (the paper's law, the
        default) or along the particles, which enter at x = 0 relaxed at ``inflow_strain``
        (docs/material_frame.md). The material frame needs a law with internal-variable form
        (three-parameter or Prony, integral or differential) and a speed c >= 0; the elastic law
        has no memory and is the same in both frames.
    inflow_strain : float
        Material frame: the strain at which the entering material (and the material in the span at
        the start) is relaxed; 0 (default) is a string that enters straight.
    """

    def __init__(self, n_modes: int, material: Material, strain: str = "local",
                 excitation: Excitation | None = None, quadrature_intervals: int | None = None,
                 track_dissipation: bool = False, frame: str = "spatial", inflow_strain: float = 0.0):
        if not isinstance(material, Material):
            raise ValueError(f"material must be a viscostring.core.materials.Material, got {material!r}")
        if strain not in STRAINS:
            raise ValueError(f"strain must be one of {STRAINS}, got {strain!r}")
        if frame not in FRAMES:
            raise ValueError(f"frame must be one of {FRAMES}, got {frame!r}")
        inflow_strain = check_finite("inflow_strain", inflow_strain)
        travelling = frame == "material" and not isinstance(material, Elastic)
        if travelling and not has_internal_variables(material):
            raise ValueError(f"frame='material' needs a law with internal-variable form (three-parameter "
                             f"or Prony, integral or differential; the elastic law has no memory), got "
                             f"material {material.name!r}; use frame='spatial'")
        if frame == "spatial" and inflow_strain != 0.0:
            raise ValueError(f"inflow_strain={inflow_strain!r} is the strain of the material entering in the "
                             f"material frame; with frame='spatial' it must be 0")
        if travelling and track_dissipation:
            raise ValueError("track_dissipation=True is for frame='spatial': in the material frame the W "
                             "budget has advective end terms (StringModel.budget gives them all)")
        if excitation is None:
            excitation = Constant()
        if not hasattr(excitation, "at"):
            raise ValueError(f"excitation must provide at(tau) -> (c, dc, T), got {excitation!r}")
        self.basis = SineBasis(n_modes, quadrature_intervals)
        self.n_modes = self.basis.n_modes
        self.material = material
        self.strain_kind = strain
        self.local = strain == "local"
        self.excitation = excitation
        self.frame = frame
        self.inflow_strain = inflow_strain
        self.n_points = self.basis.x.size if self.local else 1
        #: The material-frame law (None in the spatial frame and for the elastic law).
        self.frame_law = MaterialFrame(self, material, inflow_strain) if travelling else None
        if travelling:
            self.n_points = self.frame_law.n_points        # the moment block of each term
        self.n_internal = material.n_internal * self.n_points
        self.track_dissipation = bool(track_dissipation)
        self.size = 2 * self.n_modes + self.n_internal + (1 if self.track_dissipation else 0)
        self._K = self.basis.K
        self._G = self.basis.G
        self._C = self.basis.slope_matrix
        self._P = self.basis.projection_matrix
        self._zshape = (material.n_internal, self.n_points)

    # -- pieces of the right-hand side -------------------------------------------------------
    def strain(self, f: np.ndarray):
        """Strain at the strain points and the slope V_x at the nodes (None when averaged)."""
        if self.local:
            vx = self._C @ f
            return 0.5 * vx * vx, vx
        return np.array([0.25 * float(self._K @ (f * f))]), None

    def generalized_force(self, f: np.ndarray, s: np.ndarray, vx) -> np.ndarray:
        """Q(f) for stress s at the strain points."""
        if self.local:
            return self._P @ (s * vx)
        return -s[0] * self._K * f

    def internal(self, y: np.ndarray) -> np.ndarray:
        """Internal ODE variables z, shape (n_internal_per_point, P) (material frame: (terms,
        moment block), see ``core.material_frame``)."""
        n2 = 2 * self.n_modes
        return y[n2:n2 + self.n_internal].reshape(self._zshape)

    def initial_state(self, f0: np.ndarray, df0: np.ndarray) -> np.ndarray:
        """State vector at tau = 0 (internal variables from the material's initial state)."""
        if self.frame_law is not None:
            return np.concatenate([f0, df0, self.frame_law.initial_block()])
        e0, _ = self.strain(f0)
        parts = [f0, df0, self.material.init_internal(e0).ravel()]
        if self.track_dissipation:
            parts.append(np.zeros(1))
        return np.concatenate(parts)

    # -- the hereditary memory (the Stepper's interface) ---------------------------------------
    def init_history(self, e0: np.ndarray, tau0: float):
        """The hereditary memory at the start ``tau0`` for the initial strain ``e0`` (shape (P,)):
        the law's (spatial frame) or the frame memory (material frame; ``core.material_frame``)."""
        if self.frame_law is not None:
            return self.frame_law.init_history(e0, tau0)
        return self.material.init_history(e0)

    def commit(self, history, tau: float, e_ref: np.ndarray, e_new: np.ndarray, y_new: np.ndarray,
               d: float):
        """The memory after the completed step [tau, tau + d] from strain ``e_ref`` to ``e_new``
        with the new state ``y_new`` (the frame memory records the inflow data from it)."""
        if self.frame_law is not None:
            return self.frame_law.commit(history, tau, e_ref, e_new, y_new, d)
        return self.material.commit(history, e_ref, e_new, d)

    def copy_history(self, history, compact: bool = False):
        """Deep copy of a memory; ``compact``: the frame memory's record cut to its live entries
        (for saved states, which then hold nothing but what the run needs)."""
        if self.frame_law is not None:
            return self.frame_law.snapshot(history) if compact else history.copy()
        return self.material.copy_history(history)

    def check_history(self, history, tau: float) -> None:
        """ValueError unless ``history`` is a memory this model can continue from at ``tau``
        (the frame memory's layout, record and time; the spatial frame's are not checked here)."""
        if self.frame_law is not None:
            self.frame_law.layout.check(history, tau)

    def memory_values(self, history) -> np.ndarray | None:
        """The memory's own state values (their local error enters the adaptive step control), or
        None when the memory is not an array of values."""
        if self.frame_law is not None:
            return self.frame_law.memory_values(history)
        return history if isinstance(history, np.ndarray) else None

    def history_values(self, history) -> np.ndarray:
        """The memory's values in a form independent of its storage (the frame memory's record
        capacity and position), to compare two memories; empty when there is none."""
        if self.frame_law is not None:
            return self.frame_law.canonical(history)
        return np.zeros(0) if history is None else np.asarray(history, float).ravel()

    def linear_rates(self) -> np.ndarray:
        """Diagonal linear part L of the state for ETDRK4: -lam_i on the internal variables of
        term i (at every strain point; in the material frame on its moments, and -2 lam_i on its
        int z^2), 0 on f, f' and D."""
        L = np.zeros(self.size)
        n2 = 2 * self.n_modes
        if self.frame_law is not None:
            L[n2:n2 + self.n_internal] = self.frame_law.linear_rates()
        else:
            L[n2:n2 + self.n_internal] = -np.repeat(self.material.lam, self.n_points)
        return L

    def stage_memory(self, history, e_ref: np.ndarray, d: float, tau: float = 0.0):
        """What the right-hand side needs of the frozen memory at offset ``d`` into the step that
        starts at ``tau``.

        For laws affine in the current strain this folds the memory into s = alpha e + beta once
        per stage offset (a handful per step) instead of once per evaluation; the material frame
        freezes its speed, outflow data and recursion there (``material_frame.FrameStage``)."""
        if self.frame_law is not None:
            return self.frame_law.stage_memory(history, e_ref, d, tau)
        if not self.track_dissipation:
            coeffs = self.material.affine_stress(history, e_ref, d)
            if coeffs is not None:
                return coeffs
        return (history, e_ref, d)

    def rhs(self, tau: float, y: np.ndarray, memory) -> np.ndarray:
        """dy/dtau at ``tau``; ``memory`` from stage_memory for the stage's offset into the step."""
        if self.frame_law is not None:
            return self.frame_law.rhs(tau, y, memory)
        n = self.n_modes
        f = y[:n]
        g = y[n:2 * n]
        c, dc, T = self.excitation.at(tau)
        if len(memory) == 2:                       # affine law: s = alpha e + beta
            alpha, beta = memory
            if self.local:
                vx = self._C @ f
                q = self._P @ (vx * ((0.5 * alpha) * (vx * vx) + beta))
            else:
                s = alpha * 0.25 * float(self._K @ (f * f)) + float(np.sum(beta))
                q = -s * self._K * f
            out = np.empty(2 * n)
            out[:n] = g
            out[n:] = q - self._G @ (2.0 * c * g + dc * f) - ((T - c * c) * self._K) * f
            return out
        history, e_ref, d = memory
        e, vx = self.strain(f)
        z = self.internal(y)
        mat = self.material
        s = mat.stress(e, z, history, e_ref, d)
        acc = self.generalized_force(f, s, vx) - self._G @ (2.0 * c * g + dc * f) - (T - c * c) * self._K * f
        parts = [g, acc]
        if self.n_internal:
            parts.append(mat.internal_rate(e, z).ravel())
        if self.track_dissipation:
            q = mat.effective_internal(e, z, history, e_ref, d)
            parts.append(np.array([self._integrate(mat.dissipation(e, q))]))
        return np.concatenate(parts)

    def _integrate(self, values: np.ndarray) -> float:
        return float(self.basis.integrate(values)) if self.local else float(values[0])

    # -- diagnostics ---------------------------------------------------------------------------
    def mean_stress(self, y: np.ndarray, history) -> float:
        """Span-averaged perturbed stress s_bar = int s dx (nondimensional sigma A / T0) at a step
        boundary (the history is up to date with the current strain)."""
        if self.frame_law is not None:
            return self.frame_law.mean_stress(y, history)
        f = y[:self.n_modes]
        e, _ = self.strain(f)
        s = self.material.stress(e, self.internal(y), history, e, 0.0)
        return self._integrate(s)

    def modal_energies(self, y: np.ndarray) -> np.ndarray:
        """Linear energy per mode (f_n'^2 + (n pi)^2 f_n^2) / 4 (unit tension, at rest)."""
        n = self.n_modes
        f, g = y[:n], y[n:2 * n]
        return 0.25 * (g * g + self._K * f * f)

    def energy(self, tau: float, y: np.ndarray, history) -> float:
        """The functional W (docs/model.md 7.2 and 7.3) at a step boundary:
        int [V_t^2/2 + (T^ - c^2) V_x^2/2] dx + int (stored energy of the law) dx.
        For the elastic law this is H; for a dissipative law dW/dtau = -int D dx at constant c, T
        (in the material frame with the advective end terms of ``budget``)."""
        if self.frame_law is not None:
            return self.frame_law.budget(tau, y, history)["W"]
        n = self.n_modes
        f, g = y[:n], y[n:2 * n]
        c, _, T = self.excitation.at(tau)
        e, _ = self.strain(f)
        q = self.material.effective_internal(e, self.internal(y), history, e, 0.0)
        stored = self.material.stored_energy(e, q)
        return 0.25 * float(g @ g) + 0.25 * (T - c * c) * float(self._K @ (f * f)) + self._integrate(stored)

    def budget(self, tau: float, y: np.ndarray, history) -> dict:
        """Material frame: W and the rates of its budget at a step boundary, ``W``,
        ``dissipation``, ``flux`` (stored energy of the relaxing terms carried out at x = 1 minus
        in at x = 0) and ``volume`` (c int s_v e_x dx): dW/dtau = -dissipation - flux + volume at
        constant c and T (docs/material_frame.md section 3)."""
        if self.frame_law is None:
            raise ValueError("budget() is the material frame's W budget; in the spatial frame use "
                             "track_dissipation=True (dW/dtau = -dissipation)")
        return self.frame_law.budget(tau, y, history)

    def dissipated(self, y: np.ndarray) -> float:
        """Accumulated dissipation (only with track_dissipation=True)."""
        if not self.track_dissipation:
            raise ValueError("dissipated() needs a model built with track_dissipation=True")
        return float(y[-1])

    def signature(self) -> dict:
        """What a saved stepper state must match to be restored into this model."""
        return {"n_modes": self.n_modes, "strain": self.strain_kind, "material": self.material.name,
                "size": self.size, "n_points": self.n_points, "frame": self.frame}


def linear_system_matrix(n_modes: int, c: float, tension: float = 1.0) -> np.ndarray:
    """First-order matrix A (2N x 2N) of the linear system at constant speed and tension:
    d/dtau [f, f'] = A [f, f'] with f'' = -2 c G f' - (T^ - c^2) K f."""
    basis = SineBasis(n_modes)
    n = basis.n_modes
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -(tension - c * c) * np.diag(basis.K)
    A[n:, n:] = -2.0 * c * basis.G
    return A


def linear_frequencies(n_modes: int, c: float, tension: float = 1.0) -> np.ndarray:
    """Natural frequencies (rad per unit tau, ascending) of the N-mode linear Galerkin system at
    constant subcritical speed; they converge from above to n pi (T^ - c^2) / sqrt(T^)."""
    lam = np.linalg.eigvals(linear_system_matrix(n_modes, c, tension))
    return np.sort(lam.imag[lam.imag > 0.0])
