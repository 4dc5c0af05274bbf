"""Helpers for the FMU integration tests: drive a built FMU through fmpy's FMU2Slave with the
log messages captured, and drive the core span (``core.span.Span``) the way the FMU should.

FMU2Slave raises FMICallException on any status above Warning, so a test sees statuses as
exceptions (``.status``: 2 Discard, 3 Error, 4 Fatal).
"""

from __future__ import annotations

import shutil
import tempfile
import zipfile

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, calloc, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, free)

from viscostring.core.excitation import Constant
from viscostring.core.parameters import fig4_physical
from viscostring.core.span import Span
from viscostring.fmi.string_table import STRING_FMU
from viscostring.reference.solver import solve_reference_extrapolated

DISCARD, ERROR, FATAL = 2, 3, 4
OUTPUT_SCALARS = ("w_mid", "dynamic_tension", "truncation_error")


class Session:
    """One FMU instance, instantiated with loggingOn and a capturing logger.

    ``messages`` collects (status, category, text) of every log message.
    """

    def __init__(self, path, instance_name="span", start_time=0.0, parameters=None,
                 unzip_dir=None, initialize=True):
        self.md = read_model_description(str(path))
        self._own_dir = unzip_dir is None
        self.unzip_dir = extract(str(path)) if unzip_dir is None else unzip_dir
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.n_modes = sum(1 for v in self.md.modelVariables if v.name.startswith("f["))
        self.messages: list[tuple[int, str, str]] = []
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(self._log)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks = cb   # keep the ctypes callbacks alive
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzip_dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=instance_name)
        self.fmu.instantiate(callbacks=cb, loggingOn=True)
        self.time = start_time
        if initialize:
            self.fmu.setupExperiment(startTime=start_time)
            self.fmu.enterInitializationMode()
            self.set(**(parameters or {}))
            self.fmu.exitInitializationMode()

    def _log(self, env, name, status, category, message):
        self.messages.append((status, (category or b"").decode(), message.decode()))

    def set(self, **values):
        """Set variables by name (``f0[1]`` as ``**{"f0[1]": x}``)."""
        for name, value in values.items():
            if self.types[name] == "Integer":
                self.fmu.setInteger([self.vr[name]], [int(value)])
            else:
                self.fmu.setReal([self.vr[name]], [float(value)])

    def get(self, *names):
        out = []
        for name in names:
            if self.types[name] == "Integer":
                out += self.fmu.getInteger([self.vr[name]])
            else:
                out += self.fmu.getReal([self.vr[name]])
        return out

    def outputs(self) -> np.ndarray:
        """[f[1..N], w_mid, dynamic_tension, truncation_error]."""
        names = [f"f[{i}]" for i in range(1, self.n_modes + 1)] + list(OUTPUT_SCALARS)
        return np.array(self.fmu.getReal([self.vr[n] for n in names]))

    def reinitialize(self, parameters=None, start_time=0.0):
        """fmi2Reset, then set up and initialize again with ``parameters`` (as a fresh session)."""
        self.fmu.reset()
        self.fmu.setupExperiment(startTime=start_time)
        self.fmu.enterInitializationMode()
        self.set(**(parameters or {}))
        self.fmu.exitInitializationMode()
        self.time = start_time

    def step(self, h, t=None):
        """doStep from the current time (or ``t``); advances ``self.time`` on success."""
        t = self.time if t is None else t
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        self.time = t + h

    def texts(self, status=None):
        return [m for s, _, m in self.messages if status is None or s == status]

    def close(self):
        try:
            self.fmu.terminate()
        except FMICallException:
            pass
        self.fmu.freeInstance()
        if self._own_dir:
            shutil.rmtree(self.unzip_dir, ignore_errors=True)


def default_parameters() -> dict:
    """Start values of the FMU's parameters from the table (scalars and arrays by base name)."""
    out = {}
    for var in STRING_FMU.variables:
        if var.causality == "parameter":
            out[var.name] = var.start
    return out


class CoreDriver:
    """The core span (``core.span.Span``) driven directly, with the FMU's default parameters:
    what the FMU must reproduce bit for bit when given the same inputs. ``backend``: the core's
    stepping backend, "c" or "numpy" as the FMU build compared with ("auto": the kernel if built)."""

    def __init__(self, n_modes, start_time=0.0, backend="auto", **overrides):
        p = default_parameters()
        p.update(overrides)
        p["f0"], p["df0"] = _modal(p["f0"], n_modes), _modal(p["df0"], n_modes)
        self.span = Span.from_parameters(p, n_modes, start_time, backend=backend)

    @property
    def time(self) -> float:
        return self.span.time

    def step(self, h, speed, acceleration, tension, t=None):
        """One communication step [t, t + h] (t: the master's current time, default own)."""
        self.span.step(self.span.time if t is None else t, h, speed, acceleration, tension)

    def outputs(self) -> np.ndarray:
        s = self.span
        return np.concatenate([s.f, [s.w_mid, s.dynamic_tension, s.truncation_error]])


#: The Fig. 4 span in the material frame with energy in three modes, the entering material
#: relaxed at a strain of the order of the span's (f1 = 0.01: e ~ (pi f1)^2 / 2 = 5e-4).
FRAME_SEEDED = {"frame": 1, "inflow_strain": 4e-4, "f0[1]": 0.01, "f0[3]": 0.002, "df0[2]": 0.05}
#: k3 = 1 (eta2 1000 times the Fig. 4 value): the inflow record spans the whole transit time.
SLOW_RELAXATION = {"eta2": 1000.0 * default_parameters()["eta2"]}
#: Uneven communication steps [s], from far below to above the automatic internal step.
UNEVEN_STEPS = (1e-4, 3.7e-5, 2.5e-4, 1.3e-6, 6e-4, 1e-4, 7e-5)


def frame_inputs(k: int) -> dict:
    """Speed, acceleration and tension at step k of a material-frame run: all changing every
    step, the speed 5-55 m/s (c = 0.05-0.56), positive over every step as the frame needs."""
    return {"speed": 30.0 + 25.0 * np.sin(0.3 * k), "acceleration": 1500.0 * np.cos(0.17 * k),
            "tension": 100.0 + 30.0 * np.sin(0.11 * k)}


def run_uneven(inputs, path, params, n_steps, k0=0, session=None) -> np.ndarray:
    """Outputs at the start (own session: ``path`` with ``params``) and after each of ``n_steps``
    steps k0, k0 + 1, ... with ``inputs(k)`` set before step k and the steps ``UNEVEN_STEPS``."""
    s = session or Session(path, parameters=params)
    rows = [s.outputs()] if session is None else []
    try:
        for k in range(k0, k0 + n_steps):
            s.set(**inputs(k))
            s.step(UNEVEN_STEPS[k % len(UNEVEN_STEPS)])
            rows.append(s.outputs())
    finally:
        if session is None:
            s.close()
    return np.array(rows)


def run_frame(path, params, n_steps, k0=0, session=None) -> np.ndarray:
    """``run_uneven`` with ``frame_inputs`` (the ``run`` of the FMU-state helpers)."""
    return run_uneven(frame_inputs, path, params, n_steps, k0, session)


def run_core_frame(params, n_modes, n_steps, backend) -> np.ndarray:
    """``run_frame`` on the core span (``CoreDriver``) with the FMU parameters ``params``
    (scalars and ``f0[i]``/``df0[i]`` as FMU names)."""
    scalars = {k: v for k, v in params.items() if "[" not in k}
    for base in ("f0", "df0"):
        values = _modal(default_parameters()[base], n_modes)
        for k, v in params.items():
            if k.startswith(base + "["):
                values[int(k[len(base) + 1:-1]) - 1] = v
        scalars[base] = values
    core = CoreDriver(n_modes, backend=backend, **scalars)
    rows = [core.outputs()]
    for k in range(n_steps):
        u = frame_inputs(k)
        core.step(UNEVEN_STEPS[k % len(UNEVEN_STEPS)], u["speed"], u["acceleration"], u["tension"])
        rows.append(core.outputs())
    return np.array(rows)


def _modal(spec, n):
    if callable(spec):
        return np.array([spec(i) for i in range(1, n + 1)], float)
    if np.ndim(spec) == 0:
        return np.full(n, float(spec))
    out = np.zeros(n)
    out[:len(spec)] = spec
    return out


def array_parameters(prefix, values) -> dict:
    """{"f0[1]": v1, ...} for setting an array parameter through Session.set."""
    return {f"{prefix}[{i}]": float(v) for i, v in enumerate(values, start=1)}


def temporary_copy(path) -> str:
    """A private unzip directory of the FMU (for instances that must not share one)."""
    return extract(str(path), unzipdir=tempfile.mkdtemp(prefix="fmu_"))


def check_fig4_against_reference(path, steps: int = 150, h: float = 1e-4) -> None:
    """The paper's Fig. 4 case through a string FMU of 16 modes (k1 = 20, k2 = 0.5, k3 = 1000,
    c = 0.2, f1(0) = 0.01: the defaults plus the speed), tau in [0, 1.5], for the integral and
    the differential law: f_1..f_4 within twice the extrapolated finite-difference reference's
    own (Richardson) error estimate, and f1 within 1e-4 of its amplitude."""
    from fmpy import simulate_fmu
    fig4 = fig4_physical()
    tau = np.arange(1, steps + 1) * h / fig4.time_scale
    ref = solve_reference_extrapolated(20.0, 0.5, 1000.0, [0.01], [0.0], tau,
                                       excitation=Constant(c=0.2), n_intervals=64, n_out=4)
    for material in (1, 2):
        res = simulate_fmu(str(path), stop_time=steps * h, output_interval=h,
                           start_values={"speed": 0.2 * fig4.wave_speed, "material": material})
        assert res["time"].size == steps + 1, f"material={material}: the run ended early"
        f = np.column_stack([res[f"f[{i}]"] for i in range(1, 5)])[1:]
        err = np.abs(f - ref.f).max(axis=0)
        bound = 2.0 * ref.error_estimate + 1e-9
        assert np.all(err <= bound), (f"material={material}: |FMU - reference| = {err} exceeds "
                                      f"twice the reference error estimate {ref.error_estimate}")
        assert err[0] < 1e-4 * np.abs(ref.f[:, 0]).max(), f"material={material}: f1 error {err[0]:.2e}"


def rewrite_fmu(src, dst, change) -> None:
    """Copy the FMU archive src to dst with each member rewritten by change(name, data) -> data,
    or dropped when it returns None (for FMUs with a broken or missing part)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = change(item.filename, zin.read(item.filename))
            if data is not None:
                zout.writestr(item, data)
