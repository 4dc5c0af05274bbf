"""One span built and stepped from SI inputs: the single place where a physical span meets the solver.

A :class:`Span` holds the physical parameters, the mode count, the constitutive law and the
strain measure (by registry name or code), the initial modal state and the internal step bound,
and steps the Galerkin model in one of two ways:

- held inputs (the FMU, the test driver): :meth:`Span.step` takes the speed, acceleration and
  tension at the start of a communication step [t_k, t_k + h] and holds them as docs/model.md
  section 8 says: T = T_k, v(t) = v_k + a_k (t - t_k);
- a continuous programme (the case runner, the monolithic belt model): ``programme(t) -> (v, a,
  T)`` in SI units, evaluated at every Runge-Kutta stage; :meth:`Span.advance_to` integrates to
  any time.

The outputs are SI (or the paper's nondimensional f_n): ``f``, ``w_mid``, ``dynamic_tension``,
``truncation`` (the estimated truncation error in N, docs/truncation.md), ``truncation_error``
(its peak-relative error) and ``time``. The state round-trips through
bytes (:meth:`get_state` / :meth:`set_state`), also into another process.
"""

from __future__ import annotations

import math
import operator
import struct
from dataclasses import fields
from typing import Callable, Mapping

import numpy as np

from .excitation import Held, Programme
from .integrate import CONVERGENCE_TOLERANCE, Stepper, StepperState, check_tolerance, default_max_step
from .truncation import TruncationEstimate
from .materials import make_material, material_kind
from .model import StringModel, frame_kind, strain_kind
from .parameters import PhysicalParameters, check_finite, check_nonnegative, check_positive

#: Names of the physical parameters (SI) of a span, as PhysicalParameters fields.
PHYSICAL_PARAMETERS = tuple(f.name for f in fields(PhysicalParameters))
#: Every parameter :meth:`Span.from_parameters` reads; the string FMU's parameters have these names.
PARAMETERS = PHYSICAL_PARAMETERS + ("material", "strain", "frame", "inflow_strain", "max_step", "f0",
                                     "df0", "convergence_tolerance")

#: Header of a serialized Span state (followed by the time [s] and the stepper's own bytes).
_STATE_MAGIC = b"VSSPAN01"


class Span:
    """One span of an axially moving viscoelastic string in SI units.

    Parameters
    ----------
    physical : PhysicalParameters
        L [m], rho [kg/m3], A [m2], E1, E2 [Pa], eta2 [Pa s], T0 [N].
    n_modes : int
        Number of sine modes N.
    material : str or int
        Constitutive law by registry name or code (``core.materials.REGISTRY``).
    strain : str or int
        Strain measure by name or code (``core.model.STRAIN_REGISTRY``).
    frame : str or int
        Frame of the hereditary law by name or code (``core.model.FRAME_REGISTRY``): "spatial"
        (0, the paper's) or "material" (1, the stress history travels with the material).
    inflow_strain : float
        Material frame: the strain at which the entering material is relaxed (nondimensional).
    f0, df0 : array_like, shape (<= N,), or float
        Initial nondimensional amplitudes f_n(0) and rates df_n/dtau (a scalar is mode 1; missing
        entries are zero).
    max_step : float
        Upper bound on the internal RK4 step [s]; 0 (or None) is the automatic step.
    start_time : float
        Time [s] of the initial state.
    programme : callable, optional
        ``programme(t) -> (speed [m/s], acceleration [m/s2], tension [N])``, the acceleration the
        derivative of the speed. Without it the span takes held inputs through :meth:`step`.
    scheme : {"linear", "lee-rogers"}
        Hereditary step rule of the integral law.
    convergence_tolerance : float
        Tolerance of the estimated truncation error (``converged``), in (1e-13, 1].
    **stepper_options
        Passed unchanged to :class:`core.integrate.Stepper` (``method``, ``rtol``, ``atol``, ...).
    """

    def __init__(self, physical: PhysicalParameters, n_modes: int, *, material="three-parameter",
                 strain="local", frame="spatial", inflow_strain: float = 0.0, f0=None, df0=None,
                 max_step: float | None = 0.0,
                 start_time: float = 0.0, programme: Callable[[float], tuple] | None = None,
                 scheme: str = "linear", convergence_tolerance: float = CONVERGENCE_TOLERANCE,
                 **stepper_options):
        if not isinstance(physical, PhysicalParameters):
            raise ValueError(f"physical must be a PhysicalParameters, got {physical!r}")
        self.physical = physical
        self.material = material_kind(material)
        self.strain = strain_kind(strain)
        self.frame = frame_kind(frame)
        max_step = check_nonnegative("max_step", 0.0 if max_step is None else max_step)
        self.convergence_tolerance = check_tolerance("convergence_tolerance", convergence_tolerance)
        start_time = check_finite("start_time", start_time)
        if programme is None:
            self._held = excitation = Held()
        else:
            self._held = None
            excitation = Programme(physical, programme)
        self.programme = programme
        law = make_material(self.material.code, physical.to_nondimensional(), scheme)
        model = StringModel(n_modes, law, strain=self.strain.name, excitation=excitation,
                            frame=self.frame.name, inflow_strain=inflow_strain)
        self.model = model
        self.stepper = Stepper(model, f0, df0, tau0=physical.tau(start_time),
                               max_step=None if max_step == 0.0 else physical.tau(max_step),
                               **stepper_options)
        self._automatic = default_max_step(model, self.stepper.method)
        self.time = start_time
        self._midspan = model.basis.displacement(np.eye(model.n_modes), (0.5,))[0].tolist()
        # the scales of the per-step input conversion, once (the same operations as
        # PhysicalParameters.speed_to_c, acceleration_to_dc, tension_ratio and tau)
        self._c2, self._L, self._T0 = physical.wave_speed, physical.L, physical.T0
        self._mass_per_length = physical.mass_per_length
        self._c2_squared, self._time_scale = physical.wave_speed ** 2, physical.time_scale
        # numpy's overflow surfaces as NonFiniteStateError; the kernel reports it itself
        self._on_numpy = self.stepper.backend == "numpy"

    @classmethod
    def from_parameters(cls, values: Mapping, n_modes: int, start_time: float = 0.0,
                        **options) -> "Span":
        """Span from a mapping keyed by :data:`PARAMETERS` (the physical ones required).

        The string FMU's parameters carry exactly these names, so its slave passes its parameter
        values as they are; unknown keys are an error naming them.
        """
        unknown = sorted(set(values) - set(PARAMETERS))
        if unknown:
            raise ValueError(f"unknown span parameter(s) {unknown}; allowed: {list(PARAMETERS)}")
        missing = [k for k in PHYSICAL_PARAMETERS if k not in values]
        if missing:
            raise ValueError(f"missing span parameter(s) {missing}")
        physical = PhysicalParameters(**{k: values[k] for k in PHYSICAL_PARAMETERS})
        rest = {k: values[k] for k in PARAMETERS[len(PHYSICAL_PARAMETERS):] if k in values}
        return cls(physical, n_modes, start_time=start_time, **rest, **options)

    # -- properties ------------------------------------------------------------------------------
    @property
    def n_modes(self) -> int:
        return self.model.n_modes

    @property
    def automatic_step(self) -> float:
        """The automatic internal step [s] for this mode count and law."""
        return self.physical.t(self._automatic)

    @property
    def max_step(self) -> float:
        """The internal step bound in use [s]."""
        return self.physical.t(self.stepper.max_step)

    @property
    def max_step_exceeds_automatic(self) -> bool:
        """True when a user bound is larger than the automatic step (accuracy not assured)."""
        return self.stepper.max_step > self._automatic

    def critical_speed(self, tension: float | None = None) -> float:
        """sqrt(T / (rho A)) [m/s] at ``tension`` [N] (default T0): the linear string diverges at
        or above it."""
        if tension is None:
            tension = self._T0
        elif not (type(tension) is float and 0.0 < tension < math.inf):   # fast path: per-step calls
            tension = check_positive("tension", tension)
        return math.sqrt(tension / self._mass_per_length)

    # -- stepping --------------------------------------------------------------------------------
    def step(self, t: float, h: float, speed: float, acceleration: float, tension: float) -> None:
        """One communication step [t, t + h] [s] with inputs held as in docs/model.md section 8.

        ``speed`` [m/s], ``acceleration`` [m/s2] and ``tension`` [N] are the values at t; over the
        step T = tension and v = speed + acceleration (t' - t). Sub-steps land exactly on t + h.

        Raises
        ------
        ValueError
            An input is not finite, the tension is not > 0, the step is not > 0, or the
            nondimensional inputs overflow (the message names the inputs).
        NonFiniteStateError
            The state became non-finite (the span keeps its last finite state).
        """
        if self._held is None:
            raise RuntimeError("this span follows a programme: use advance_to(t), not step()")
        if not (type(t) is type(h) is type(speed) is type(acceleration) is type(tension) is float
                and math.isfinite(t) and math.isfinite(speed) and math.isfinite(acceleration)
                and 0.0 < h < math.inf and 0.0 < tension < math.inf):
            t, h, speed, acceleration, tension = (          # the checks that name the argument
                check_finite("t", t), check_positive("h", h), check_finite("speed", speed),
                check_finite("acceleration", acceleration), check_positive("tension", tension))
        st = self.stepper
        c = speed / self._c2
        dc = acceleration * self._L / self._c2_squared
        t_hat = tension / self._T0
        if not (math.isfinite(c) and math.isfinite(dc) and 0.0 < t_hat < math.inf):
            raise ValueError(f"speed = {speed!r} m/s, acceleration = {acceleration!r} m/s2, "
                             f"tension = {tension!r} N overflow in nondimensional form "
                             f"(c = {c!r}, dc/dtau = {dc!r}, T/T0 = {t_hat!r})")
        tau = st.tau
        tau_end = (t + h) / self._time_scale
        held = self._held
        held.c, held.dc, held.tension, held.tau_k = c, dc, t_hat, tau
        if tau_end > tau:
            if self._on_numpy:
                with np.errstate(all="ignore"):
                    st.advance_to(tau_end)
            else:
                st.advance_to(tau_end)
        self.time = t + h

    def advance_to(self, t: float) -> None:
        """Integrate the programme to time ``t`` [s] (>= the current time)."""
        if self._held is not None:
            raise RuntimeError("this span takes held inputs: use step(t, h, speed, acceleration, "
                               "tension), or build it with a programme")
        t = check_finite("t", t)
        self.stepper.advance_to(self.physical.tau(t))
        self.time = t

    # -- outputs ---------------------------------------------------------------------------------
    @property
    def f(self) -> np.ndarray:
        """Nondimensional modal amplitudes f_n, shape (N,) (the physical amplitude is L f_n)."""
        return self.stepper.f

    @property
    def df(self) -> np.ndarray:
        """Nondimensional modal rates df_n/dtau, shape (N,)."""
        return self.stepper.df

    @property
    def w_mid(self) -> float:
        """Transverse displacement at midspan [m]."""
        return self._midspan_displacement(self.stepper.y[:self.model.n_modes].tolist())

    def _midspan_displacement(self, f: list) -> float:
        """w(L/2) [m] of the amplitudes ``f``: L sum_n f_n sin(n pi / 2), the sum exactly rounded."""
        return self._L * math.fsum(map(operator.mul, self._midspan, f))

    @property
    def dynamic_tension(self) -> float:
        """Span-averaged perturbed tension A sigma [N]."""
        return self._T0 * self.stepper.mean_stress()

    def outputs(self) -> tuple[list, float, float, float]:
        """The co-simulation outputs together: (f as a list of N floats, w_mid [m],
        dynamic_tension [N], truncation_error), equal to the properties one by one. Cheap on
        the kernel backend (its step recorded the mean stress and the estimate)."""
        st = self.stepper
        f = st.y[:len(self._midspan)].tolist()
        return f, self._midspan_displacement(f), self._T0 * st.mean_stress(), self.truncation_error

    @property
    def truncation_error(self) -> float:
        """The estimated truncation error in N relative to the peak amplitude (``truncation.peak_error``,
        what a tolerance is compared with; the string FMUs' output of that name)."""
        return self.stepper.truncation_summary()[0]

    @property
    def truncation(self) -> TruncationEstimate:
        """The estimated truncation error in N at the current time (docs/truncation.md):
        ``error`` (relative to max_x |w_N|), ``peak_error`` (relative to the peak amplitude),
        ``regime``, ``modes_needed(tol)``."""
        return self.stepper.truncation

    @property
    def converged(self) -> bool:
        """False when the estimated truncation error, relative to the peak amplitude, exceeds
        ``convergence_tolerance`` now (more modes needed)."""
        return not self.truncation.peak_error > self.convergence_tolerance

    # -- state -----------------------------------------------------------------------------------
    def get_state(self) -> bytes:
        """The full state (time, modal state, hereditary memory, held inputs) as bytes."""
        return _STATE_MAGIC + struct.pack("<d", self.time) + self.stepper.get_state().to_bytes()

    def set_state(self, blob: bytes) -> None:
        """Restore a state from :meth:`get_state` (of a span built with the same parameters)."""
        blob = bytes(blob)
        head = len(_STATE_MAGIC)
        if not blob.startswith(_STATE_MAGIC) or len(blob) < head + 8:
            raise ValueError("not a span state (bad header)")
        (time,) = struct.unpack_from("<d", blob, head)
        self.stepper.set_state(StepperState.from_bytes(blob[head + 8:]))
        self.time = time
