"""Stability charts: a plane of Harmonic parameters, computed row by row (serially or in chunks)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.parameters import check_finite, check_mode_count
from .floquet import summarize
from .harmonic import PARAMETERS, monodromy_batch

@dataclass(frozen=True)
class ChartSpec:
    """A plane of Harmonic parameters: ``y`` rows against ``x`` columns, others fixed.

    Parameters
    ----------
    x, y : str
        Names from PARAMETERS (distinct).
    x_values, y_values : tuple of float
        Column and row values.
    fixed : tuple of (name, value)
        The remaining parameters (missing ones are 0).
    n_modes : int
    """

    x: str
    x_values: tuple
    y: str
    y_values: tuple
    fixed: tuple = ()
    n_modes: int = 8

    def __post_init__(self):
        for name in (self.x, self.y):
            if name not in PARAMETERS:
                raise ValueError(f"chart axis must be one of {PARAMETERS}, got {name!r}")
        if self.x == self.y:
            raise ValueError(f"x and y must differ, both are {self.x!r}")
        object.__setattr__(self, "x_values", tuple(float(v) for v in np.ravel(self.x_values)))
        object.__setattr__(self, "y_values", tuple(float(v) for v in np.ravel(self.y_values)))
        if not self.x_values or not self.y_values:
            raise ValueError("x_values and y_values must be non-empty")
        fixed = dict(self.fixed)
        for name, value in fixed.items():
            if name not in PARAMETERS:
                raise ValueError(f"fixed parameter must be one of {PARAMETERS}, got {name!r}")
            if name in (self.x, self.y):
                raise ValueError(f"{name!r} is a chart axis and cannot also be fixed")
            check_finite(name, value)
        object.__setattr__(self, "fixed", tuple(sorted((k, float(v)) for k, v in fixed.items())))
        object.__setattr__(self, "n_modes", check_mode_count("n_modes", self.n_modes))

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.y_values), len(self.x_values)

    def point_arrays(self, rows) -> dict[str, np.ndarray]:
        """The five parameters on grid rows ``rows`` (flat, row-major, len(rows) * nx)."""
        rows = np.asarray(rows, int)
        xv = np.asarray(self.x_values)
        yv = np.asarray(self.y_values)[rows]
        xx, yy = np.meshgrid(xv, yv)
        pts = {k: np.zeros(xx.size) for k in PARAMETERS}
        for k, v in self.fixed:
            pts[k][:] = v
        pts[self.x] = xx.ravel()
        pts[self.y] = yy.ravel()
        return pts


#: Fields of a chart, all arrays of shape (rows, nx).
CHART_FIELDS = ("growth_rate", "max_multiplier", "unstable", "mode", "second_mode", "mode_share",
                "sine_mode", "period", "steps")


def chart_rows(spec: ChartSpec, rows, batch_size: int = 256) -> dict[str, np.ndarray]:
    """Stability figures on the grid rows ``rows`` of ``spec`` (each field shape (len(rows), nx)).

    This is the unit of work of a parallel chart: its values depend on each point alone.
    """
    rows = np.atleast_1d(np.asarray(rows, int))
    if rows.size and (rows.min() < 0 or rows.max() >= spec.shape[0]):
        raise ValueError(f"rows must lie in [0, {spec.shape[0] - 1}], got {rows.min()}..{rows.max()}")
    pts = spec.point_arrays(rows)
    batch = monodromy_batch(spec.n_modes, batch_size=batch_size, **pts)
    summ = summarize(batch)
    shape = (rows.size, len(spec.x_values))
    fields = {"growth_rate": summ.growth_rate, "max_multiplier": summ.max_multiplier,
              "unstable": summ.unstable, "mode": summ.mode, "second_mode": summ.second_mode,
              "mode_share": summ.mode_share, "sine_mode": summ.sine_mode, "period": summ.periods,
              "steps": summ.steps}
    return {k: np.asarray(v).reshape(shape) for k, v in fields.items()}


@dataclass
class Chart:
    """A computed stability chart: ``spec`` and the CHART_FIELDS arrays of shape spec.shape."""

    spec: ChartSpec
    fields: dict

    def __getitem__(self, name: str) -> np.ndarray:
        return self.fields[name]


def assemble_chart(spec: ChartSpec, pieces) -> Chart:
    """Chart from (rows, chart_rows(...)) pieces covering every row once."""
    ny, nx = spec.shape
    out = {}
    seen = np.zeros(ny, int)
    for rows, fields in pieces:
        rows = np.atleast_1d(np.asarray(rows, int))
        seen[rows] += 1
        for k, v in fields.items():
            if k not in out:
                out[k] = np.full((ny, nx), np.nan if v.dtype.kind == "f" else 0, dtype=v.dtype)
            out[k][rows] = v
    if not np.all(seen == 1):
        raise ValueError(f"pieces must cover each row exactly once; missing rows "
                         f"{np.flatnonzero(seen == 0).tolist()}, repeated {np.flatnonzero(seen > 1).tolist()}")
    return Chart(spec, out)


def stability_chart(spec: ChartSpec, rows_per_chunk: int | None = None) -> Chart:
    """Serial chart: every row of ``spec`` (in chunks of ``rows_per_chunk`` rows, default all)."""
    ny = spec.shape[0]
    step = ny if rows_per_chunk is None else max(1, int(rows_per_chunk))
    chunks = [np.arange(i, min(i + step, ny)) for i in range(0, ny, step)]
    return assemble_chart(spec, [(r, chart_rows(spec, r)) for r in chunks])
