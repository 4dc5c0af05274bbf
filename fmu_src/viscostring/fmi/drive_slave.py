"""The BeltDrive FMU's slave: FMI variables -> :class:`core.belt_drive.BeltDrive` and back.

No physics here: parameters -> DriveParameters, inputs -> the held span feedback, drive state ->
outputs. The variables are declared once in ``drive_table``; the FMI machinery is
``slave.TableSlave``.
"""

from __future__ import annotations

import numpy as np

from ..core.belt_drive import DEFAULT_MAX_STEP, BeltDrive as Drive, BeltSlackError, DriveParameters
from .drive_table import DRIVE_FMU
from .slave import StepRejected, TableSlave

#: FMI parameter name -> DriveParameters field (the same names).
_PARAMETERS = DriveParameters.field_names()


class BeltDrive(TableSlave):
    """Two-pulley belt drive with a slack-side tensioner (FMI 2.0 co-simulation)."""

    info = DRIVE_FMU

    def build(self, start_time: float) -> None:
        params = DriveParameters(**{name: self.value(name) for name in _PARAMETERS})
        max_step = self.value("max_step") or DEFAULT_MAX_STEP
        self._two_way = self.value("two_way") == 1
        self._drive = Drive(params, t0=start_time, max_step=max_step)

    def _apply_feedback(self) -> None:
        if self._two_way:
            self._drive.set_feedback(self.value("tight_dynamic_tension"),
                                     self.value("slack_dynamic_tension"))

    def step(self, current_time: float, step_size: float) -> None:
        self._apply_feedback()
        try:
            self._drive.advance_to(current_time + step_size)
        except BeltSlackError as exc:
            raise StepRejected(str(exc), persistent=True) from None

    def outputs(self) -> dict:
        self._apply_feedback()   # the accelerations depend on the inputs at this instant
        o = self._drive.outputs()
        return {
            "tight_speed": o.speed, "tight_acceleration": o.acceleration,
            "tight_tension": o.tension_tight,
            "slack_speed": o.speed, "slack_acceleration": o.acceleration,
            "slack_tension": o.tension_slack,
            "stretch": o.stretch, "crank_speed": o.crank_speed,
            "alternator_speed": o.alternator_speed,
        }

    def set_real(self, vrs, values):
        super().set_real(vrs, values)
        if any(vr in self._input_refs for vr in vrs):
            self._outputs_stale = True   # direct feedthrough to the accelerations

    def save_solver(self) -> bytes:
        return np.array(self._drive.get_state(), float).tobytes()

    def load_solver(self, blob: bytes) -> None:
        self._drive.set_state(np.frombuffer(blob, float))
