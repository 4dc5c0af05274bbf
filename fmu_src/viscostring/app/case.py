"""A simulation case in physical (SI) units, run by the core solver or through the FMU with fmpy.

A case is what a user states about one span: geometry and material, mode count and laws, initial
modal amplitudes, and the speed and tension programme. It reads from a TOML file (sections
``[string]``, ``[model]``, ``[initial]``, ``[excitation]``, ``[run]``; every key optional, the
defaults are the paper's Fig. 4 case) and converts to the nondimensional core model or to FMU
start values and input signals, so that both engines see the same case.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np

from ..core.materials import MATERIALS, material_kind
from ..core.model import STRAINS, strain_kind
from ..core.span import Span
from ..core.parameters import (PhysicalParameters, check_finite, check_mode_count, check_nonnegative, check_positive,
                         fig4_physical)

_FIG4 = fig4_physical()
#: The Fig. 4 transport speed c = 0.2 in m/s for the default string.
FIG4_SPEED = 0.2 * _FIG4.wave_speed


@dataclass
class Case:
    """One span, SI units. Speed v(t) = speed + speed_amplitude sin(2 pi speed_frequency t),
    tension T(t) = tension + tension_amplitude cos(2 pi tension_frequency t) (the paper's forms)."""

    # string (FMU parameters of the same names)
    L: float = _FIG4.L
    rho: float = _FIG4.rho
    A: float = _FIG4.A
    E1: float = _FIG4.E1
    E2: float = _FIG4.E2
    eta2: float = _FIG4.eta2
    T0: float = _FIG4.T0
    # model
    modes: int = 4
    material: str = "three-parameter"
    strain: str = "local"
    # initial nondimensional modal amplitudes and rates d/dtau
    f0: list = field(default_factory=lambda: [0.01])
    df0: list = field(default_factory=list)
    # excitation
    speed: float = FIG4_SPEED
    speed_amplitude: float = 0.0
    speed_frequency: float = 0.0
    tension: float = _FIG4.T0
    tension_amplitude: float = 0.0
    tension_frequency: float = 0.0
    # run
    duration: float = 10.0 * _FIG4.time_scale
    output_interval: float = 1e-4

    def __post_init__(self):
        self.physical()   # validates the string parameters
        self.modes = check_mode_count("modes", self.modes)
        if self.material not in MATERIALS:
            raise ValueError(f"material must be one of {MATERIALS}, got {self.material!r}")
        if self.strain not in STRAINS:
            raise ValueError(f"strain must be one of {STRAINS}, got {self.strain!r}")
        for name in ("speed", "speed_amplitude"):
            setattr(self, name, check_finite(name, getattr(self, name)))
        for name in ("speed_frequency", "tension_amplitude", "tension_frequency"):
            setattr(self, name, check_nonnegative(name, getattr(self, name)))
        self.tension = check_positive("tension", self.tension)
        if self.tension_amplitude >= self.tension:
            raise ValueError(f"tension_amplitude must be < tension = {self.tension!r} so the tension stays "
                             f"positive, got {self.tension_amplitude!r}")
        self.duration = check_positive("duration", self.duration)
        self.output_interval = check_positive("output_interval", self.output_interval)
        if self.output_interval > self.duration:
            raise ValueError(f"output_interval must be <= duration = {self.duration!r}, got "
                             f"{self.output_interval!r}")
        for name in ("f0", "df0"):
            values = [check_finite(f"{name}[{i + 1}]", v) for i, v in enumerate(getattr(self, name))]
            if len(values) > self.modes:
                raise ValueError(f"{name} has {len(values)} values, more than modes = {self.modes}")
            setattr(self, name, values)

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
                    f0=self.f0, df0=self.df0, programme=self.programme)

    def fmu_start_values(self) -> dict:
        """Start values of the ViscoelasticString FMU parameters for this case."""
        values = {name: getattr(self, name) for name in ("L", "rho", "A", "E1", "E2", "eta2", "T0")}
        values["material"] = material_kind(self.material).code
        values["strain"] = strain_kind(self.strain).code
        for i in range(self.modes):
            values[f"f0[{i + 1}]"] = self.f0[i] if i < len(self.f0) else 0.0
            values[f"df0[{i + 1}]"] = self.df0[i] if i < len(self.df0) else 0.0
        return values

    def critical_speed(self) -> float:
        """Lowest critical speed sqrt(T_min / (rho A)) over the programme [m/s]."""
        return math.sqrt((self.tension - self.tension_amplitude) / (self.rho * self.A))

    def to_dict(self) -> dict:
        return asdict(self)


#: TOML section of every Case field (the file layout users write).
SECTIONS = {
    "string": ("L", "rho", "A", "E1", "E2", "eta2", "T0"),
    "model": ("modes", "material", "strain"),
    "initial": ("f0", "df0"),
    "excitation": ("speed", "speed_amplitude", "speed_frequency", "tension", "tension_amplitude",
                   "tension_frequency"),
    "run": ("duration", "output_interval"),
}


def load_case(path, **overrides) -> Case:
    """Read a TOML case file; ``overrides`` (non-None values) win over the file."""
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
    known = {f.name for f in fields(Case)}
    kwargs = {}
    for section, body in data.items():
        if section not in SECTIONS:
            raise ValueError(f"case file section [{section}] is unknown; allowed: {sorted(SECTIONS)}")
        for key, value in body.items():
            if key not in SECTIONS[section]:
                raise ValueError(f"case file key {section}.{key} is unknown; allowed in [{section}]: "
                                 f"{list(SECTIONS[section])}")
            kwargs[key] = value
    kwargs.update({k: v for k, v in overrides.items() if v is not None and k in known})
    return Case(**kwargs)


def case_to_toml(case: Case) -> str:
    """TOML text of a case (round-trips through load_case)."""
    lines = []
    d = case.to_dict()
    for section, keys in SECTIONS.items():
        lines.append(f"[{section}]")
        for k in keys:
            v = d[k]
            lines.append(f"{k} = {v!r}" if not isinstance(v, str) else f'{k} = "{v}"')
        lines.append("")
    return "\n".join(lines)
