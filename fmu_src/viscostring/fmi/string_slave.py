"""The ViscoelasticString FMU's slave: FMI variables -> :class:`core.span.Span` and back.

No physics here: the parameters (the table's names are Span's) build a Span, each doStep is one
``Span.step`` with the held inputs of docs/model.md section 8, and the outputs are the Span's.
What is left is FMI: turning failures into statuses and log messages, warnings logged once.
The variables are declared once in ``string_table``; the FMI machinery is ``slave.TableSlave``.
"""

from __future__ import annotations

from ..core.integrate import CONVERGENCE_THRESHOLD, NonFiniteStateError
from ..core.span import Span
from .slave import Fmi2Status, StepRejected, TableSlave
from .string_table import STRING_FMU

#: The convergence indicator is checked (and warned about) at least every this many doSteps,
#: and whenever the host reads it; computing it costs about as much as a tenth of a step.
CONVERGENCE_CHECK_STEPS = 50


class ViscoelasticString(TableSlave):
    """One span of an axially moving viscoelastic string (FMI 2.0 co-simulation)."""

    info = STRING_FMU

    def build(self, start_time: float) -> None:
        span = Span.from_parameters(self.parameter_values(), self.config["n_modes"], start_time)
        if span.max_step_exceeds_automatic:
            self.log(f"max_step = {self.value('max_step')!r} s is larger than the automatic step "
                     f"{span.automatic_step:.4g} s for this mode count and material; the results "
                     f"may be inaccurate or the state may diverge", Fmi2Status.warning)
        self._span = span
        self._steps_unchecked = 0

    def step(self, current_time: float, step_size: float) -> None:
        speed, acceleration, tension = (self.value(n) for n in ("speed", "acceleration", "tension"))
        self._check_supercritical(speed, speed + acceleration * step_size, tension)
        try:
            self._span.step(current_time, step_size, speed, acceleration, tension)
        except ValueError as exc:        # inputs passed their range checks: only an overflow
            raise StepRejected(str(exc)) from None
        except NonFiniteStateError as exc:
            raise StepRejected(f"the solver state became non-finite ({exc}); restore an earlier "
                               f"FMU state, or reduce max_step or the amplitudes",
                               persistent=True) from None
        self._steps_unchecked += 1
        if self._steps_unchecked >= CONVERGENCE_CHECK_STEPS:   # warn even if nobody reads it
            self._steps_unchecked = 0
            self._convergence_indicator()

    def _check_supercritical(self, v_start: float, v_end: float, tension: float) -> None:
        critical = self._span.critical_speed(tension)
        fastest = max(abs(v_start), abs(v_end))
        if fastest >= critical:
            self.warn_once("supercritical",
                           f"speed = {v_start!r} m/s (|v| up to {fastest:.6g} m/s in this step) is "
                           f"supercritical: at or above sqrt(tension/(rho A)) = {critical:.6g} m/s "
                           f"for tension = {tension!r} N; simulated, but the linear string "
                           f"diverges (logged once until the speed is subcritical again)")
        else:
            self.clear_warning("supercritical")

    def outputs(self) -> dict:
        span = self._span
        return {"f": span.f, "w_mid": lambda: span.w_mid,
                "dynamic_tension": lambda: span.dynamic_tension,
                "top_energy_fraction": self._convergence_indicator}

    def _convergence_indicator(self) -> float:
        """top_energy_fraction; warns once when the modal series is not converged."""
        fraction = self._span.top_energy_fraction
        if fraction > CONVERGENCE_THRESHOLD:
            self.warn_once("convergence",
                           f"top_energy_fraction = {fraction:.3g} exceeds "
                           f"{CONVERGENCE_THRESHOLD:g} at t = {self.time:.6g} s: the modal series "
                           f"is not converged with {self.config['n_modes']} modes (build with "
                           f"more modes or use strain = 1)")
        return fraction

    def save_solver(self) -> bytes:
        return self._span.get_state()

    def load_solver(self, blob: bytes) -> None:
        self._span.set_state(blob)
