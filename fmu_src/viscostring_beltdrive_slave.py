"""pythonfmu slave of the BeltDrive FMU: maps its FMI variables onto ``viscostring.core.belt_drive``.

Build with ``python build_fmu.py --model BeltDrive``. The variables are declared once in
``viscostring.fmi.drive_table``; the FMI machinery (checks, statuses, state) is
``viscostring.fmi.slave``. No physics here: parameters -> DriveParameters, inputs -> the held span
feedback, drive state -> outputs.

Inside the FMU this file sits in resources/ next to a copy of the viscostring package and loads
that copy under a private module name (as the string FMU does). The file name is unique because
pythonfmu imports the slave by file name and caches it in ``sys.modules``.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import sys
from pathlib import Path

import numpy as np


def _load_package_beside(script: str, package: str = "viscostring") -> str:
    """Import the ``package`` folder next to ``script`` under a private name; return that name."""
    directory = Path(script).resolve().parent / package
    alias = f"_{package}_fmu_{hashlib.sha1(str(directory).encode()).hexdigest()[:12]}"
    if alias not in sys.modules:
        spec = importlib.util.spec_from_file_location(
            alias, directory / "__init__.py", submodule_search_locations=[str(directory)])
        module = importlib.util.module_from_spec(spec)
        sys.modules[alias] = module
        try:
            spec.loader.exec_module(module)
        except BaseException:
            del sys.modules[alias]
            raise
    return alias


_PKG = _load_package_beside(__file__)
_fmi = importlib.import_module(f"{_PKG}.fmi.slave")
_table = importlib.import_module(f"{_PKG}.fmi.drive_table")
_drive = importlib.import_module(f"{_PKG}.core.belt_drive")

TableSlave = _fmi.TableSlave
StepRejected = _fmi.StepRejected

#: FMI parameter name -> DriveParameters field (the same names).
_PARAMETERS = _drive.DriveParameters.field_names()


class BeltDrive(TableSlave):
    """Two-pulley belt drive with a slack-side tensioner (FMI 2.0 co-simulation)."""

    info = _table.DRIVE_FMU

    def build(self, start_time: float) -> None:
        params = _drive.DriveParameters(**{name: self.value(name) for name in _PARAMETERS})
        max_step = self.value("max_step") or _drive.DEFAULT_MAX_STEP
        self._two_way = self.value("two_way") == 1
        self._drive = _drive.BeltDrive(params, t0=start_time, max_step=max_step)

    def _apply_feedback(self) -> None:
        if self._two_way:
            self._drive.set_feedback(self.value("tight_dynamic_tension"),
                                     self.value("slack_dynamic_tension"))

    def step(self, current_time: float, step_size: float) -> None:
        self._apply_feedback()
        try:
            self._drive.advance_to(current_time + step_size)
        except _drive.BeltSlackError as exc:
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
        if self._two_way_inputs(vrs):
            self._outputs_stale = True   # direct feedthrough to the accelerations

    def _two_way_inputs(self, vrs) -> bool:
        return any(vr in self._input_refs for vr in vrs)

    def save_solver(self) -> bytes:
        return np.array(self._drive.get_state(), float).tobytes()

    def load_solver(self, blob: bytes) -> None:
        self._drive.set_state(np.frombuffer(blob, float))
