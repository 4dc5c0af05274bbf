"""The description of a co-simulated system: FMU components, start values, connections, experiment."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Mapping

#: Coupling orders of the master.
SCHEMES = ("gauss-seidel", "jacobi")


@dataclass
class ComponentSpec:
    """One FMU instance: ``name`` (unique), ``source`` (FMU path; relative paths are resolved
    against the system's base directory) and start values ``parameters`` {variable: value}."""

    name: str
    source: str
    parameters: dict = field(default_factory=dict)


@dataclass(frozen=True)
class ConnectionSpec:
    """``end`` input := factor * ``start`` output + offset; ends are (component, variable)."""

    start: tuple[str, str]
    end: tuple[str, str]
    factor: float = 1.0
    offset: float = 0.0

    def __str__(self):
        return f"{self.start[0]}.{self.start[1]} -> {self.end[0]}.{self.end[1]}"


@dataclass
class SystemSpec:
    """A co-simulated system.

    Parameters
    ----------
    name : str
    components : list of ComponentSpec
        In Gauss-Seidel order.
    connections : list of ConnectionSpec
    start_time, stop_time : float
        Default experiment [s].
    step : float, optional
        Default communication step [s].
    scheme : {"gauss-seidel", "jacobi"}
    base_dir : str, optional
        Directory against which relative component sources are resolved.
    description : str
    """

    name: str
    components: list
    connections: list = field(default_factory=list)
    start_time: float = 0.0
    stop_time: float | None = None
    step: float | None = None
    scheme: str = "gauss-seidel"
    base_dir: str | None = None
    description: str = ""

    def component(self, name: str) -> ComponentSpec:
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(f"no component named {name!r}; components are {[c.name for c in self.components]}")

    def with_parameters(self, values: Mapping[str, object]) -> "SystemSpec":
        """Copy with start values changed; keys are ``"component.variable"``."""
        comps = [replace(c, parameters=dict(c.parameters)) for c in self.components]
        new = replace(self, components=comps, connections=list(self.connections))
        for key, value in values.items():
            comp, var = split_name(key)
            new.component(comp).parameters[var] = value
        return new

    def validate(self) -> None:
        """Raise ValueError on duplicate names, unknown connection ends or an input fed twice."""
        names = [c.name for c in self.components]
        if len(set(names)) != len(names):
            raise ValueError(f"component names must be unique, got {names}")
        if not names:
            raise ValueError("a system needs at least one component")
        if self.scheme not in SCHEMES:
            raise ValueError(f"scheme must be one of {SCHEMES}, got {self.scheme!r}")
        seen = set()
        for con in self.connections:
            for comp, _ in (con.start, con.end):
                if comp not in names:
                    raise ValueError(f"connection {con}: unknown component {comp!r} (components: {names})")
            if con.end in seen:
                raise ValueError(f"connection {con}: input {con.end[0]}.{con.end[1]} is already connected")
            seen.add(con.end)


def split_name(key: str) -> tuple[str, str]:
    comp, sep, var = key.partition(".")
    if not sep or not comp or not var:
        raise ValueError(f"expected 'component.variable', got {key!r}")
    return comp, var


def as_float(name, value) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    return x


def as_int(name, value) -> int:
    if isinstance(value, str):
        value = value.strip()
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an integer, got {value!r}") from None
    if not x.is_integer():
        raise ValueError(f"{name} must be an integer, got {value!r}")
    return int(x)


def as_bool(name, value) -> bool:
    if isinstance(value, str):
        low = value.strip().lower()
        if low in ("true", "1"):
            return True
        if low in ("false", "0"):
            return False
        raise ValueError(f"{name} must be a boolean (true/false), got {value!r}")
    return bool(value)
