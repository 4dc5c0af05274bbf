"""The FMU variable table: declaration, expansion of arrays, allowed ranges and SI units.

A table is a tuple of :class:`Variable` rows plus a :class:`ModelInfo` header. It is declared once
per FMU and read by the slave (registration, range checks, log messages), by ``xml`` (the
modelDescription), by ``docs`` (the documentation page and the README table) and by ``build``.
Array variables (``size`` set) expand to elements ``name[1] .. name[n]`` with ``n`` taken from
the build configuration (e.g. the mode count), so one table serves every build.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from typing import Callable, Mapping

TYPES = ("Real", "Integer", "Boolean")
CAUSALITIES = ("parameter", "calculatedParameter", "input", "output", "local")
VARIABILITIES = ("constant", "fixed", "tunable", "discrete", "continuous")

#: Units a table may use, as exponents of the SI base units (FMI 2.0 <BaseUnit> attributes);
#: an optional "factor" converts to the base units (value_SI = factor * value, e.g. rev/min).
#: Names follow the Modelica convention ("m/s2", "Pa.s"); "1" marks a nondimensional quantity.
SI_UNITS: Mapping[str, Mapping[str, float]] = {
    "1": {},
    "s": {"s": 1},
    "1/s": {"s": -1},
    "Hz": {"s": -1},
    "m": {"m": 1},
    "m2": {"m": 2},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "kg": {"kg": 1},
    "kg/m": {"kg": 1, "m": -1},
    "kg/m3": {"kg": 1, "m": -3},
    "kg.m2": {"kg": 1, "m": 2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "Pa.s": {"kg": 1, "m": -1, "s": -1},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "rev/min": {"rad": 1, "s": -1, "factor": 2.0 * math.pi / 60.0},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
}


@dataclass(frozen=True)
class Variable:
    """One row of an FMU variable table.

    Parameters
    ----------
    name : str
        FMI name (for an array: the base name; elements are ``name[i]``).
    type : {"Real", "Integer", "Boolean"}
    causality, variability : str
        FMI 2.0 causality and variability.
    description : str
        Shown in the modelDescription and the docs; ``{i}`` is replaced by the element index.
    unit : str, optional
        A key of SI_UNITS (Real only).
    start : number or callable, optional
        Start value; for arrays a callable ``start(i)`` of the 1-based index or one number.
    initial : str, optional
        FMI 2.0 initial attribute (omitted: the standard's default for the combination).
    minimum, maximum : float, optional
        Allowed range, checked by the slave. Written as FMI min/max only when inclusive.
    min_open, max_open : bool
        Whether the bounds themselves are excluded.
    choices : tuple of (int, str)
        Allowed values of an Integer with their meaning (an enumeration in the docs).
    size : str, optional
        Configuration key giving the array length (``None``: scalar).
    initial_dependencies : tuple of str, optional
        For outputs: the knowns they depend on at initialization (InitialUnknowns). A base name
        stands for all its elements; ``"f0[{i}]"`` means the element with the same index.
        ``None`` omits the attribute (depends on all knowns).
    output_dependencies : tuple of str
        For outputs: the inputs they depend on directly at communication points (default none).
    """

    name: str
    type: str
    causality: str
    variability: str
    description: str
    unit: str | None = None
    start: object = None
    initial: str | None = None
    minimum: float | None = None
    maximum: float | None = None
    min_open: bool = False
    max_open: bool = False
    choices: tuple = ()
    size: str | None = None
    initial_dependencies: tuple | None = None
    output_dependencies: tuple = ()

    def __post_init__(self):
        if self.type not in TYPES:
            raise ValueError(f"Variable {self.name}: type must be one of {TYPES}, got {self.type!r}")
        if self.causality not in CAUSALITIES:
            raise ValueError(f"Variable {self.name}: causality must be one of {CAUSALITIES}, "
                             f"got {self.causality!r}")
        if self.variability not in VARIABILITIES:
            raise ValueError(f"Variable {self.name}: variability must be one of {VARIABILITIES}, "
                             f"got {self.variability!r}")
        if self.unit is not None and self.type != "Real":
            raise ValueError(f"Variable {self.name}: only Real variables carry a unit in FMI 2.0")
        if self.unit is not None and self.unit not in SI_UNITS:
            raise ValueError(f"Variable {self.name}: unit {self.unit!r} is not in SI_UNITS")
        if not self.description:
            raise ValueError(f"Variable {self.name}: a description is required")

    @property
    def is_array(self) -> bool:
        return self.size is not None

    def range_text(self) -> str:
        """The allowed values in words, e.g. ``(0, inf)`` or ``0 (elastic), 1 (...)``."""
        if self.choices:
            return ", ".join(f"{v} ({meaning})" for v, meaning in self.choices)
        if self.type == "Boolean":
            return "true, false"
        lo = "-inf" if self.minimum is None else f"{self.minimum:g}"
        hi = "inf" if self.maximum is None else f"{self.maximum:g}"
        left = "(" if self.minimum is None or self.min_open else "["
        right = ")" if self.maximum is None or self.max_open else "]"
        kind = "finite, " if self.type == "Real" else "integer, "
        return f"{kind}{left}{lo}, {hi}{right}"


@dataclass(frozen=True)
class Scalar:
    """One FMI ScalarVariable: a table row, or one element of an array row."""

    variable: Variable
    name: str
    index: int | None
    value_reference: int
    start: object
    description: str

    def __getattr__(self, item):  # causality, type, unit, ... come from the row
        return getattr(self.variable, item)

    def check(self, value) -> str | None:
        """None if ``value`` is allowed, else a message naming the variable, value and range."""
        return check_value(self.variable, value, self.name)


def check_value(var: Variable, value, name: str | None = None) -> str | None:
    """None if ``value`` is allowed for ``var``, else a message with name, value and range."""
    if is_allowed(var, value):
        return None                     # no message is formatted for a valid value
    name = var.name if name is None else name
    unit = f" {var.unit}" if var.unit and var.unit != "1" else ""
    return f"{name} = {value!r}{unit} is not allowed (allowed range: {var.range_text()})"


def is_allowed(var: Variable, value) -> bool:
    """True if ``value`` lies in the range of ``var`` (type, finiteness, choices, bounds)."""
    if var.type == "Boolean":
        return isinstance(value, (bool, numbers.Integral))
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return False
    if var.type == "Integer" and not float(value).is_integer():
        return False
    x = float(value)
    if not math.isfinite(x):
        return False
    if var.choices:
        return int(x) in {v for v, _ in var.choices}
    if var.minimum is not None and (x < var.minimum or (var.min_open and x == var.minimum)):
        return False
    if var.maximum is not None and (x > var.maximum or (var.max_open and x == var.maximum)):
        return False
    return True


def open_bounds(var: Variable) -> tuple[float, float]:
    """(lo, hi) such that a float x is allowed for the Real variable ``var`` (no choices) exactly
    when lo < x < hi: a closed bound b becomes the float next to it outside the range, a missing
    one -inf or inf (which also refuses infinities and NaN). The per-step input check."""
    if var.type != "Real" or var.choices:
        raise ValueError(f"{var.name}: open bounds exist for Real variables without choices")
    lo = -math.inf if var.minimum is None else (var.minimum if var.min_open
                                                else math.nextafter(var.minimum, -math.inf))
    hi = math.inf if var.maximum is None else (var.maximum if var.max_open
                                               else math.nextafter(var.maximum, math.inf))
    return float(lo), float(hi)


@dataclass(frozen=True)
class ModelInfo:
    """Header of a variable table: what the modelDescription says about the model as a whole.

    Parameters
    ----------
    model_name : str
        modelName and modelIdentifier (also the binary's name).
    description : str
        One paragraph for the modelDescription and the docs.
    variables : tuple of Variable
        The table.
    config : mapping of str to (int, int, int)
        Build options giving array sizes: name -> (default, lowest, highest).
    default_experiment : mapping
        startTime, stopTime, stepSize (and optionally tolerance) in seconds.
    capabilities : mapping
        CoSimulation attributes beyond the FMI defaults.
    documentation : tuple of (str, str)
        Extra (title, HTML body) sections for documentation/index.html; the bodies are
        ``str.format`` templates filled from ``documentation_values(config)``.
    documentation_values : callable, optional
        Build configuration -> values for the documentation templates.
    native_documentation : tuple of (str, str)
        Sections of the native build's page (``docs.documentation_html(backend="native")``):
        each replaces the section of ``documentation`` with the same title (or is appended).
    """

    model_name: str
    description: str
    variables: tuple
    config: Mapping[str, tuple] = field(default_factory=dict)
    default_experiment: Mapping[str, float] = field(default_factory=dict)
    capabilities: Mapping[str, bool] = field(default_factory=dict)
    author: str | None = None
    version: str | None = None
    license: str | None = None
    log_categories: Mapping[str, str] = field(default_factory=lambda: dict(LOG_CATEGORIES))
    documentation: tuple = ()
    documentation_values: Callable[[Mapping[str, int]], Mapping[str, object]] | None = None
    native_documentation: tuple = ()

    def __post_init__(self):
        names = [v.name for v in self.variables]
        if len(set(names)) != len(names):
            raise ValueError(f"{self.model_name}: duplicate variable names in the table")
        for v in self.variables:
            if v.size is not None and v.size not in self.config:
                raise ValueError(f"{self.model_name}: variable {v.name} has size {v.size!r}, "
                                 f"which is not a config option {sorted(self.config)}")

    @property
    def config_file(self) -> str:
        """Name of the build configuration file in the FMU's resources folder."""
        return f"{self.model_name}.json"

    def resolve_config(self, options: Mapping[str, object] | None = None) -> dict:
        """Build options with defaults filled in; ValueError naming a bad option and its range."""
        options = dict(options or {})
        unknown = set(options) - set(self.config)
        if unknown:
            raise ValueError(f"{self.model_name}: unknown build option(s) {sorted(unknown)}; "
                             f"known: {sorted(self.config)}")
        out = {}
        for key, (default, low, high) in self.config.items():
            value = options.get(key, default)
            if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not low <= value <= high:
                raise ValueError(f"{key} must be an integer in [{low}, {high}], got {value!r}")
            out[key] = int(value)
        return out

    def expand(self, config: Mapping[str, int] | None = None) -> list[Scalar]:
        """The scalar variables in modelDescription order (value reference = position)."""
        config = self.resolve_config(config)
        scalars: list[Scalar] = []
        for var in self.variables:
            if var.size is None:
                scalars.append(Scalar(var, var.name, None, len(scalars), _start(var, None),
                                      var.description))
                continue
            for i in range(1, config[var.size] + 1):
                scalars.append(Scalar(var, f"{var.name}[{i}]", i, len(scalars), _start(var, i),
                                      var.description.replace("{i}", str(i))))
        return scalars


def _start(var: Variable, i: int | None):
    if var.start is None:
        return None
    value = var.start(i) if callable(var.start) else var.start
    if var.type == "Real":
        return float(value)
    if var.type == "Integer":
        return int(value)
    return bool(value)


def resolve_dependencies(spec: tuple, scalar: Scalar, scalars: list[Scalar]) -> list[Scalar]:
    """The scalars named by a dependency spec (see Variable.initial_dependencies)."""
    by_name = {s.name: s for s in scalars}
    by_base: dict[str, list[Scalar]] = {}
    for s in scalars:
        by_base.setdefault(s.variable.name, []).append(s)
    out: list[Scalar] = []
    for item in spec:
        if "{i}" in item:
            if scalar.index is None:
                raise ValueError(f"{scalar.name}: dependency {item!r} needs an array element")
            item = item.replace("{i}", str(scalar.index))
        if item in by_name:
            out.append(by_name[item])
        elif item in by_base:
            out.extend(by_base[item])
        else:
            raise ValueError(f"{scalar.name}: dependency {item!r} is not a variable of the table")
    return sorted(set(out), key=lambda s: s.value_reference)


#: CoSimulation capabilities of every FMU built on ``slave.TableSlave`` (pythonfmu 0.7).
TABLE_SLAVE_CAPABILITIES: Mapping[str, bool] = {
    "needsExecutionTool": True,           # a Python interpreter with numpy and scipy
    "canHandleVariableCommunicationStepSize": True,
    "canInterpolateInputs": False,
    "canBeInstantiatedOnlyOncePerProcess": False,
    "canGetAndSetFMUstate": True,
    "canSerializeFMUstate": True,
    "providesDirectionalDerivative": False,
}

#: Log categories every table slave declares (the wrapper filters on them when asked to).
LOG_CATEGORIES = {
    "logStatusWarning": "Messages with status Warning (e.g. supercritical speed, non-converged modes).",
    "logStatusDiscard": "Messages with status Discard (a rejected step or input).",
    "logStatusError": "Messages with status Error (invalid parameters, non-finite state, bad calls).",
    "logStatusFatal": "Messages with status Fatal.",
    "logAll": "All messages.",
}

