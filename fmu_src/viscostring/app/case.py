"""A simulation case in physical (SI) units, run by the core solver or through the FMU with fmpy.

A case is what a user states about one span: geometry and material, mode count and laws, initial
modal amplitudes, and the speed and tension programme. It reads from a TOML file (sections
``[string]``, ``[model]``, ``[initial]``, ``[excitation]``, ``[run]``; every key optional, the
defaults are the paper's Fig. 4 case) and converts to the core span or to FMU start values and
input signals, so that both engines see the same case.

The fields of :class:`Case` are the case schema: each carries its TOML section, unit and help
text (:func:`schema`), and the fields that are also FMU parameters take their default, unit and
description from the FMU's variable table. The command line, the case files and the README's
example are all generated from it.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np

from ..core.integrate import CONVERGENCE_TOLERANCE, check_tolerance
from ..core.materials import MATERIALS, REGISTRY, material_kind
from ..core.model import FRAME_REGISTRY, FRAMES, STRAIN_REGISTRY, STRAINS, frame_kind, strain_kind
from ..core.parameters import (PhysicalParameters, check_finite, check_mode_count, check_nonnegative,
                               check_positive)
from ..core.span import Span
from ..fmi.string_table import STRING_FMU

_TABLE = {v.name: v for v in STRING_FMU.variables}


@dataclass(frozen=True)
class CaseField:
    """What the schema says about one Case field.

    Attributes
    ----------
    name, section : str
        Field (and TOML key) name; TOML section.
    unit : str
        SI unit ("" for counts and names, "1" for nondimensional values).
    label : str
        A few words (the comment in the README's case-file example).
    help : str
        The full explanation for ``--help``.
    default : object
        The default value.
    kind : type
        float, int, str or list (of floats).
    choices : tuple
        Allowed values of a str field (empty: any).
    """

    name: str
    section: str
    unit: str
    label: str
    help: str
    default: object
    kind: type
    choices: tuple = ()


def _meta(section: str, label: str, unit: str | None = None, help: str | None = None,
          fmu: str | None = None, choices: tuple = ()) -> dict:
    """Field metadata; ``fmu`` names the FMU variable whose unit and description it takes."""
    if fmu is not None:
        var = _TABLE[fmu]
        unit = var.unit if unit is None else unit
        help = var.description.replace("_{i}", "_n").replace("{i}", "n") if help is None else help
    return {"case": (section, unit or "", label, help or label[0].upper() + label[1:] + ".", choices)}


def _fmu_start(name: str):
    var = _TABLE[name]
    return var.start(1) if callable(var.start) else var.start


_C2 = math.sqrt(_fmu_start("T0") / (_fmu_start("rho") * _fmu_start("A")))
#: The Fig. 4 transport speed c = 0.2 in m/s for the default string.
FIG4_SPEED = 0.2 * _C2
#: The main job (the defaults) is the paper's Fig. 4 case with its local strain, converged in N to
#: the default tolerance: the local strain steepens slowly at f1(0) = 0.01, and no mode count
#: converges it to 1e-3 over the paper's tau <= 10 (docs/truncation.md), so the run stops at
#: tau = 3.5, about 1.7 periods of f1, where N = 24 has an estimated error of 2.8e-4 of the peak
#: amplitude (measured against 96 modes: 2.7e-4). N = 16 would be 6.3e-4 (too close), tau = 4 at
#: N = 16 is not converged (1.9e-3).
DEFAULT_MODES = 24
DEFAULT_TAU = 3.5
#: Default duration: tau = DEFAULT_TAU for the default string [s].
DEFAULT_DURATION = DEFAULT_TAU * _fmu_start("L") / _C2


@dataclass
class Case:
    """One span, SI units. Speed v(t) = speed + speed_amplitude sin(2 pi speed_frequency t),
    tension T(t) = tension + tension_amplitude cos(2 pi tension_frequency t) (the paper's forms).

    Every field is optional; the defaults are the paper's Fig. 4 case (the FMU's defaults plus
    the speed c = 0.2) at N = 24 over tau <= 3.5, converged in N to the default tolerance.
    ``f0`` and ``df0`` accept one number (mode 1) or a list.
    """

    # string (FMU parameters of the same names)
    L: float = field(default=_fmu_start("L"), metadata=_meta("string", "span length", fmu="L"))
    rho: float = field(default=_fmu_start("rho"), metadata=_meta("string", "density", fmu="rho"))
    A: float = field(default=_fmu_start("A"), metadata=_meta("string", "cross-section area (k1 = 20)", fmu="A"))
    E1: float = field(default=_fmu_start("E1"), metadata=_meta("string", "series spring modulus", fmu="E1"))
    E2: float = field(default=_fmu_start("E2"), metadata=_meta("string", "Voigt spring modulus (k2 = 0.5)", fmu="E2"))
    eta2: float = field(default=_fmu_start("eta2"), metadata=_meta("string", "Voigt dashpot viscosity (k3 = 1000)", fmu="eta2"))
    T0: float = field(default=_fmu_start("T0"), metadata=_meta("string", "reference tension", fmu="T0"))
    # model
    modes: int = field(default=DEFAULT_MODES, metadata=_meta(
        "model", "number of sine modes N", "", "Number of sine modes N (for the FMU engine: its build "
        "option --modes; taken from the FMU when not given)."))
    material: str = field(default=material_kind(_fmu_start("material")).name, metadata=_meta(
        "model", " | ".join(MATERIALS), "", "Constitutive law: " + "; ".join(f"{k.name} = {k.description}" for k in REGISTRY) + ".",
        choices=MATERIALS))
    strain: str = field(default=strain_kind(_fmu_start("strain")).name, metadata=_meta(
        "model", " | ".join(STRAINS), "", "Strain measure: " + "; ".join(f"{k.name} = {k.description}" for k in STRAIN_REGISTRY) + ".",
        choices=STRAINS))
    frame: str = field(default="spatial", metadata=_meta(
        "model", " | ".join(FRAMES), "", "Frame of the hereditary law: " + "; ".join(
            f"{k.name} = {k.description}" for k in FRAME_REGISTRY) + " (docs/material_frame.md; needs a "
        "viscoelastic law and a speed >= 0; the elastic law is the same in both).", choices=FRAMES))
    inflow_strain: float = field(default=0.0, metadata=_meta(
        "model", "strain of the entering material (material frame)", "1",
        "Material frame: the strain at which the material entering the span is relaxed (nondimensional; "
        "0 = it enters straight)."))
    # initial nondimensional modal amplitudes and rates d/dtau
    f0: list = field(default_factory=lambda: [_fmu_start("f0")], metadata=_meta(
        "initial", "f_n(0) of modes 1, 2, ... (one number: mode 1)", "1",
        "Initial nondimensional amplitudes f_n(0) of modes 1, 2, ... (w = L sum_n f_n sin(n pi x / L); "
        "one number: mode 1)."))
    df0: list = field(default_factory=list, metadata=_meta(
        "initial", "df_n/dtau of modes 1, 2, ...", "1",
        "Initial nondimensional rates df_n/dtau (tau = c2 t / L) of modes 1, 2, ... (one number: mode 1)."))
    # excitation
    speed: float = field(default=FIG4_SPEED, metadata=_meta(
        "excitation", "mean transport speed (0.2 c2)", "m/s",
        "Mean transport speed (default: 0.2 c2, the paper's Fig. 4)."))
    speed_amplitude: float = field(default=0.0, metadata=_meta(
        "excitation", "speed fluctuation amplitude", "m/s", "Amplitude of the speed fluctuation."))
    speed_frequency: float = field(default=0.0, metadata=_meta(
        "excitation", "speed fluctuation frequency", "Hz", "Frequency of the speed fluctuation."))
    tension: float = field(default=_fmu_start("T0"), metadata=_meta(
        "excitation", "mean span tension", "N", "Mean span tension."))
    tension_amplitude: float = field(default=0.0, metadata=_meta(
        "excitation", "tension fluctuation amplitude", "N", "Amplitude of the tension fluctuation (below the mean tension)."))
    tension_frequency: float = field(default=0.0, metadata=_meta(
        "excitation", "tension fluctuation frequency", "Hz", "Frequency of the tension fluctuation."))
    # run
    duration: float = field(default=DEFAULT_DURATION, metadata=_meta(
        "run", f"simulated time (tau = {DEFAULT_TAU:g})", "s",
        f"Simulated time (default: tau = {DEFAULT_TAU:g} for the default string, where the local strain is "
        "still converged in N)."))
    output_interval: float = field(default=1e-4, metadata=_meta(
        "run", "output interval = FMU communication step", "s", "Output interval, also the FMU's communication step."))
    convergence_tolerance: float = field(default=CONVERGENCE_TOLERANCE, metadata=_meta(
        "run", "tolerance of the estimated truncation error", "1",
        "Tolerance of the estimated truncation error in N, relative to the peak amplitude (core engine): a "
        "warning per crossing, with the mode count predicted to meet it."))

    def __post_init__(self):
        for f in fields(self):
            setattr(self, f.name, check_field(f.name, getattr(self, f.name)))
        self.physical()   # the string parameters together
        if self.tension_amplitude >= self.tension:
            raise ValueError(f"tension_amplitude must be < tension = {self.tension!r} so the tension stays "
                             f"positive, got {self.tension_amplitude!r}")
        if self.output_interval > self.duration:
            raise ValueError(f"output_interval must be <= duration = {self.duration!r}, got "
                             f"{self.output_interval!r}")
        if self.frame == "spatial" and self.inflow_strain != 0.0:
            raise ValueError(f"inflow_strain = {self.inflow_strain!r} is the strain of the material entering in "
                             f"the material frame; with frame = \"spatial\" it must be 0")
        if self.frame == "material" and self.speed - abs(self.speed_amplitude) < 0.0:
            raise ValueError(f"frame = \"material\" carries the material from x = 0 to x = L: the speed must stay "
                             f">= 0, got speed = {self.speed!r} m/s with speed_amplitude = {self.speed_amplitude!r} m/s")
        for name in ("f0", "df0"):
            if len(getattr(self, name)) > self.modes:
                raise ValueError(f"{name} has {len(getattr(self, name))} values, more than modes = {self.modes}")

    # -- conversions -----------------------------------------------------------------------------
    def physical(self) -> PhysicalParameters:
        """The validated physical parameter set."""
        return PhysicalParameters(L=self.L, rho=self.rho, A=self.A, E1=self.E1, E2=self.E2,
                                  eta2=self.eta2, T0=self.T0)

    def speed_at(self, t):
        """v(t) [m/s]."""
        return self.speed + self.speed_amplitude * np.sin(2 * np.pi * self.speed_frequency * np.asarray(t))

    def acceleration_at(self, t):
        """dv/dt [m/s2]."""
        w = 2 * np.pi * self.speed_frequency
        return self.speed_amplitude * w * np.cos(w * np.asarray(t))

    def tension_at(self, t):
        """T(t) [N]."""
        return self.tension + self.tension_amplitude * np.cos(2 * np.pi * self.tension_frequency * np.asarray(t))

    def times(self) -> np.ndarray:
        """Output times [s], 0 .. duration by output_interval."""
        n = int(round(self.duration / self.output_interval))
        return np.arange(n + 1) * self.output_interval

    def programme(self, t: float) -> tuple[float, float, float]:
        """(speed [m/s], acceleration [m/s2], tension [N]) at time ``t`` [s]."""
        return float(self.speed_at(t)), float(self.acceleration_at(t)), float(self.tension_at(t))

    def span(self) -> Span:
        """The core span of this case, following its speed and tension programme."""
        return Span(self.physical(), self.modes, material=self.material, strain=self.strain,
                    frame=self.frame, inflow_strain=self.inflow_strain, f0=self.f0, df0=self.df0, programme=self.programme)

    def fmu_start_values(self) -> dict:
        """Start values of the ViscoelasticString FMU parameters for this case."""
        values = {name: getattr(self, name) for name in ("L", "rho", "A", "E1", "E2", "eta2", "T0")}
        values["material"] = material_kind(self.material).code
        values["strain"] = strain_kind(self.strain).code
        values["frame"] = frame_kind(self.frame).code
        values["inflow_strain"] = self.inflow_strain
        values["convergence_tolerance"] = self.convergence_tolerance
        for i in range(self.modes):
            values[f"f0[{i + 1}]"] = self.f0[i] if i < len(self.f0) else 0.0
            values[f"df0[{i + 1}]"] = self.df0[i] if i < len(self.df0) else 0.0
        return values

    def critical_speed(self) -> float:
        """Lowest critical speed sqrt(T_min / (rho A)) over the programme [m/s]."""
        return math.sqrt((self.tension - self.tension_amplitude) / (self.rho * self.A))

    def to_dict(self) -> dict:
        return asdict(self)


def _modal_values(name: str, value) -> list:
    """Modal amplitudes as a list of floats: one number is mode 1; strings are refused by name."""
    if isinstance(value, (str, bytes)):
        raise ValueError(f"{name} must be a number (mode 1) or a list of numbers, got the string {value!r}")
    if isinstance(value, numbers.Real):
        value = [value]
    try:
        items = list(value)
    except TypeError:
        raise ValueError(f"{name} must be a number (mode 1) or a list of numbers, got {value!r}") from None
    return [check_finite(f"{name}[{i + 1}]", v) for i, v in enumerate(items)]


def _one_of(allowed):
    def check(name, value):
        if value not in allowed:
            raise ValueError(f"{name} must be one of {allowed}, got {value!r}")
        return value
    return check


#: The check of each field on its own (ValueError naming the field, its value and the range);
#: Case also checks the fields against each other.
FIELD_CHECKS = {
    **{name: check_positive for name in ("L", "rho", "A", "E1", "eta2", "T0")},
    "E2": check_nonnegative,
    "modes": check_mode_count,
    "material": _one_of(MATERIALS),
    "strain": _one_of(STRAINS),
    "frame": _one_of(FRAMES),
    "inflow_strain": check_finite,
    "f0": _modal_values,
    "df0": _modal_values,
    "speed": check_finite,
    "speed_amplitude": check_finite,
    **{name: check_nonnegative for name in ("speed_frequency", "tension_amplitude", "tension_frequency")},
    **{name: check_positive for name in ("tension", "duration", "output_interval")},
    "convergence_tolerance": check_tolerance,
}


def check_field(name: str, value):
    """``value`` checked (and converted) as the Case field ``name`` on its own."""
    return FIELD_CHECKS[name](name, value)


def schema() -> list[CaseField]:
    """The case schema: one CaseField per Case field, in file order."""
    out = []
    for f in fields(Case):
        section, unit, label, text, choices = f.metadata["case"]
        default = f.default_factory() if f.default_factory is not field().default_factory else f.default
        kind = {"float": float, "int": int, "str": str, "list": list}[str(f.type)]
        out.append(CaseField(f.name, section, unit, label, text, default, kind, choices))
    return out


#: TOML sections and their keys, in file order (from the schema).
SECTIONS: dict[str, tuple[str, ...]] = {}
for _f in schema():
    SECTIONS[_f.section] = SECTIONS.get(_f.section, ()) + (_f.name,)


def read_case_file(path) -> dict:
    """The values a TOML case file sets, by field name (keys checked against the schema)."""
    try:
        import tomllib
    except ModuleNotFoundError:   # Python 3.10
        import tomli as tomllib
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"case file {str(path)!r} does not exist") from None
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"case file {str(path)!r} is not valid TOML: {err}") from None
    values = {}
    for section, body in data.items():
        if section not in SECTIONS or not isinstance(body, dict):
            raise ValueError(f"case file section [{section}] is unknown; allowed: {list(SECTIONS)}")
        for key, value in body.items():
            if key not in SECTIONS[section]:
                raise ValueError(f"case file key {section}.{key} is unknown; allowed in [{section}]: "
                                 f"{list(SECTIONS[section])}")
            values[key] = value
    return values


def load_case(path, **overrides) -> Case:
    """Read a TOML case file; ``overrides`` (non-None values) win over the file."""
    values = read_case_file(path)
    known = {f.name for f in fields(Case)}
    values.update({k: v for k, v in overrides.items() if v is not None and k in known})
    try:
        return Case(**values)
    except ValueError as exc:
        raise ValueError(f"case file {str(path)!r}: {exc}") from None


def _toml_value(value) -> str:
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, list):
        return "[" + ", ".join(repr(float(v)) for v in value) + "]"
    return repr(value)


def case_to_toml(case: Case, comments: bool = False) -> str:
    """TOML text of a case (round-trips through load_case); ``comments`` adds unit and help per key."""
    lines = []
    values = case.to_dict()
    meta = {f.name: f for f in schema()}
    for section, keys in SECTIONS.items():
        lines.append(f"[{section}]")
        for k in keys:
            line = f"{k} = {_toml_value(values[k])}"
            if comments:
                m = meta[k]
                unit = f"[{m.unit}] " if m.unit else ""
                line = f"{line:<36}# {unit}{m.label}"
            lines.append(line)
        lines.append("")
    return "\n".join(lines)
