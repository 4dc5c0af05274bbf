"""pythonfmu slave of the ViscoelasticString FMU: maps its FMI variables onto viscostring's solver.

Build with ``python build_fmu.py`` (not with ``pythonfmu build``: the build also vendors the
package and writes the mode count and the documentation). The variables are declared once in
``viscostring.fmi.string_table``; the FMI machinery (checks, statuses, state) is in
``viscostring.fmi.slave``. No physics here: parameters -> core objects, inputs -> the held
excitation of MODEL.md section 8, solver state -> outputs.

Inside the FMU this file sits in resources/ next to a copy of the viscostring package. It loads
that copy under a private module name, so an installed viscostring (or the host's own copy) is
never used, and the FMU runs where viscostring is not installed. The file name is unique because
pythonfmu imports the slave by file name and caches it in ``sys.modules``.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import math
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
_table = importlib.import_module(f"{_PKG}.fmi.string_table")
_parameters = importlib.import_module(f"{_PKG}.core.parameters")
_materials = importlib.import_module(f"{_PKG}.core.materials")
_model = importlib.import_module(f"{_PKG}.core.model")
_excitation = importlib.import_module(f"{_PKG}.core.excitation")
_integrate = importlib.import_module(f"{_PKG}.core.integrate")

#: The convergence indicator is checked (and warned about) at least every this many doSteps,
#: and whenever the host reads it; computing it costs about as much as a tenth of a step.
CONVERGENCE_CHECK_STEPS = 50

TableSlave = _fmi.TableSlave
StepRejected = _fmi.StepRejected
Fmi2Status = _fmi.Fmi2Status


class ViscoelasticString(TableSlave):
    """One span of an axially moving viscoelastic string (FMI 2.0 co-simulation)."""

    info = _table.STRING_FMU

    def build(self, start_time: float) -> None:
        v = self.value
        phys = _parameters.PhysicalParameters(L=v("L"), rho=v("rho"), A=v("A"), E1=v("E1"),
                                              E2=v("E2"), eta2=v("eta2"), T0=v("T0"))
        material = _materials.make_material(_table.MATERIAL_KINDS[v("material")],
                                            phys.to_nondimensional())
        held = _excitation.Held()
        model = _model.StringModel(self.config["n_modes"], material,
                                   strain=_table.STRAIN_KINDS[v("strain")], excitation=held)
        automatic = _integrate.default_max_step(model)
        max_step = None if v("max_step") == 0.0 else phys.tau(v("max_step"))
        if max_step is not None and max_step > automatic:
            self.log(f"max_step = {v('max_step')!r} s is larger than the automatic step "
                     f"{phys.t(automatic):.4g} s for this mode count and material; the results "
                     f"may be inaccurate or the state may diverge", Fmi2Status.warning)
        self._phys = phys
        self._held = held
        self._model = model
        n = model.n_modes
        self._midspan_row = model.basis.displacement(np.eye(n), (0.5,))[0]
        self._stepper = _integrate.Stepper(model, self.array("f0"), self.array("df0"),
                                           tau0=phys.tau(start_time), max_step=max_step)
        self._steps_unchecked = 0

    def step(self, current_time: float, step_size: float) -> None:
        phys, st = self._phys, self._stepper
        speed, acceleration, tension = (self.value(n) for n in ("speed", "acceleration", "tension"))
        c = phys.speed_to_c(speed)
        dc = phys.acceleration_to_dc(acceleration)
        t_hat = phys.tension_ratio(tension)
        if not (math.isfinite(c) and math.isfinite(dc) and 0.0 < t_hat < math.inf):
            # the inputs passed their range checks; only an overflow of the scaling gets here
            raise StepRejected(f"speed = {speed!r} m/s, acceleration = {acceleration!r} m/s2, "
                               f"tension = {tension!r} N overflow in nondimensional form "
                               f"(c = {c!r}, dc/dtau = {dc!r}, T/T0 = {t_hat!r})")
        tau_end = max(st.tau, phys.tau(current_time + step_size))
        # MODEL.md 8: v = v_k + a_k (t - t_k) and T = T_k held over the step
        self._held.set_state((c, dc, t_hat, st.tau))
        self._check_supercritical(speed, speed + acceleration * step_size, tension)
        try:
            with np.errstate(all="ignore"):   # overflow is reported as a non-finite state below
                st.advance_to(tau_end)
        except _integrate.NonFiniteStateError as exc:
            raise StepRejected(f"the solver state became non-finite ({exc}); restore an earlier "
                               f"FMU state, or reduce max_step or the amplitudes",
                               persistent=True) from None
        self._steps_unchecked += 1
        if self._steps_unchecked >= CONVERGENCE_CHECK_STEPS:   # warn even if nobody reads it
            self._steps_unchecked = 0
            self._convergence_indicator()

    def _check_supercritical(self, v_start: float, v_end: float, tension: float) -> None:
        critical = math.sqrt(tension / self._phys.mass_per_length)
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
        st, phys = self._stepper, self._phys
        f = st.f
        return {
            "f": f,
            "w_mid": lambda: phys.L * float(self._midspan_row @ f),
            "dynamic_tension": lambda: phys.T0 * st.mean_stress(),
            "top_energy_fraction": self._convergence_indicator,
        }

    def _convergence_indicator(self) -> float:
        """top_energy_fraction; warns once when the modal series is not converged."""
        fraction = self._stepper.top_energy_fraction()
        if fraction > _integrate.CONVERGENCE_THRESHOLD:
            self.warn_once("convergence",
                           f"top_energy_fraction = {fraction:.3g} exceeds "
                           f"{_integrate.CONVERGENCE_THRESHOLD:g} at t = {self.time:.6g} s: the "
                           f"modal series is not converged with {self.config['n_modes']} modes "
                           f"(build with more modes or use strain = 1)")
        return fraction

    def save_solver(self) -> bytes:
        return self._stepper.get_state().to_bytes()

    def load_solver(self, blob: bytes) -> None:
        self._stepper.set_state(_integrate.StepperState.from_bytes(blob))
