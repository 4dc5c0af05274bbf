"""The ViscoelasticString FMU's slave: FMI variables -> :class:`core.span.Span` and back.

No physics here: the parameters (the table's names are Span's) build a Span, each doStep is one
``Span.step`` with the held inputs of docs/model.md section 8, and the outputs are the Span's.
What is left is FMI: turning failures into statuses and log messages, warnings logged once.
The variables are declared once in ``string_table``; the FMI machinery is ``slave.TableSlave``.

Each instance steps on the compiled kernel the FMU carries in its resources (``carried_kernel``)
when it loads on this platform, and on numpy otherwise; one log message per instance says which
(status OK on the kernel, Warning on numpy, with the reason).
"""

from __future__ import annotations

import numpy as np

from ..core.integrate import NonFiniteStateError
from ..core.span import Span
from ..core.truncation import WARNING_SIZE, CrossingWarnings
from . import carried_kernel
from .slave import Fmi2Status, StepRejected, TableSlave
from .string_table import STRING_FMU

#: Header of the solver snapshot: the span's state follows the convergence warnings' memory.
_WARNINGS_BYTES = 8 * WARNING_SIZE


class ViscoelasticString(TableSlave):
    """One span of an axially moving viscoelastic string (FMI 2.0 co-simulation)."""

    info = STRING_FMU

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._kernel_library, self._kernel_note = carried_kernel.load(self.resources)
        self._backend_told = False
        self._speed_vr, self._acceleration_vr, self._tension_vr = (
            self._index[n] for n in ("speed", "acceleration", "tension"))
        self._f_refs = slice(self._index["f[1]"], self._index["f[1]"] + self.config["n_modes"])
        self._w_mid_vr, self._dynamic_tension_vr, self._error_vr = (
            self._index[n] for n in ("w_mid", "dynamic_tension", "truncation_error"))

    def build(self, start_time: float) -> None:
        library = self._kernel_library
        span = Span.from_parameters(self.parameter_values(), self.config["n_modes"], start_time,
                                    backend="numpy" if library is None else "auto", library=library)
        if span.max_step_exceeds_automatic:
            self.log(f"max_step = {self.value('max_step')!r} s is larger than the automatic step "
                     f"{span.automatic_step:.4g} s for this mode count and material; the results "
                     f"may be inaccurate or the state may diverge", Fmi2Status.warning)
        self._span = span
        self._travelling = span.model.frame_law is not None   # the material frame with a memory
        self._monitor = span.stepper.truncation_monitor
        self._convergence = CrossingWarnings(span.convergence_tolerance, span.model.local)
        if span.stepper.backend == "c":     # every output is cheap after a kernel step: all at once
            self._outputs = self._write_outputs
        else:                               # numpy: each output only when it is read
            self._outputs = {"f": lambda: span.f, "w_mid": lambda: span.w_mid,
                             "dynamic_tension": lambda: span.dynamic_tension,
                             "truncation_error": lambda: span.truncation_error}
        self._tell_backend(span)

    def _tell_backend(self, span: Span) -> None:
        """The one message per instance on what steps it: the carried kernel or numpy."""
        if self._backend_told:
            return
        self._backend_told = True
        if span.stepper.backend == "c":
            self.log(f"{self.info.model_name} {carried_kernel.ON_KERNEL} ({self._kernel_note})",
                     Fmi2Status.ok)
        else:
            why = (self._kernel_note if self._kernel_library is None else
                   f"the kernel does not cover this model ({span.stepper.method})")
            self.log(f"{self.info.model_name} {carried_kernel.ON_NUMPY}, and is slower: {why}",
                     Fmi2Status.warning)

    @property
    def backend(self) -> str:
        """"c" (the compiled kernel) or "numpy": what steps this instance (after the build)."""
        return self._span.stepper.backend

    def step(self, current_time: float, step_size: float) -> None:
        values = self.values
        speed, acceleration, tension = (values[self._speed_vr], values[self._acceleration_vr],
                                        values[self._tension_vr])
        if self._travelling:
            self._check_frame_speed(speed, speed + acceleration * step_size)
        self._check_supercritical(speed, speed + acceleration * step_size, tension)
        try:
            self._span.step(current_time, step_size, speed, acceleration, tension)
        except ValueError as exc:        # inputs passed their range checks: only an overflow
            raise StepRejected(str(exc)) from None
        except NonFiniteStateError as exc:
            raise StepRejected(f"the solver state became non-finite ({exc}); restore an earlier "
                               f"FMU state, or reduce max_step or the amplitudes",
                               persistent=True) from None
        text = self._convergence.check_stepper(self._span.time, self._span.stepper)
        if text is not None:
            self.log(text, Fmi2Status.warning)

    def terminate(self):
        super().terminate()
        try:
            if self._built_with is not None and self._failure is None:
                text = self._convergence.finish(self._monitor)
                if text is not None:
                    self.log(text, Fmi2Status.warning)
        except Exception as exc:  # never let an exception reach the wrapper
            self._error(f"fmi2Terminate: internal error {type(exc).__name__}: {exc}")

    @staticmethod
    def _check_frame_speed(v_start: float, v_end: float) -> None:
        """The material frame carries the material from x = 0 to x = L: the speed (linear over
        the step) must stay >= 0; otherwise the step is refused before the state changes."""
        if not (v_start >= 0.0 and v_end >= 0.0):
            raise StepRejected(f"speed = {v_start!r} m/s ({v_end:.6g} m/s at the end of this step) "
                               f"is not allowed in the material frame (frame = 1), which carries "
                               f"the material from x = 0 to x = L (allowed range: [0, inf) over "
                               f"the step)")

    def _check_supercritical(self, v_start: float, v_end: float, tension: float) -> None:
        critical = self._span.critical_speed(tension)
        if v_start >= critical or -v_start >= critical or v_end >= critical or -v_end >= critical:
            fastest = max(abs(v_start), abs(v_end))
            self.warn_once("supercritical", lambda:
                           f"speed = {v_start!r} m/s (|v| up to {fastest:.6g} m/s in this step) is "
                           f"supercritical: at or above sqrt(tension/(rho A)) = {critical:.6g} m/s "
                           f"for tension = {tension!r} N; simulated, but the linear string "
                           f"diverges (logged once until the speed is subcritical again)")
        elif "supercritical" in self._warned:
            self.clear_warning("supercritical")

    def outputs(self):
        return self._outputs

    def _write_outputs(self, values: list) -> None:
        """Every output of the current state into the value list (the kernel backend)."""
        f, w_mid, dynamic_tension, error = self._span.outputs()
        values[self._f_refs] = f
        values[self._w_mid_vr] = w_mid
        values[self._dynamic_tension_vr] = dynamic_tension
        values[self._error_vr] = error

    def save_solver(self) -> bytes:
        return self._convergence.memory.tobytes() + self._span.get_state()

    def load_solver(self, blob: bytes) -> None:
        if len(blob) < _WARNINGS_BYTES:
            raise ValueError("not a span state (too short)")
        self._span.set_state(blob[_WARNINGS_BYTES:])
        self._convergence.set_memory(np.frombuffer(blob[:_WARNINGS_BYTES], dtype=float))
