"""``viscostring stability chart | saturation | paper``: the stability studies on the command line."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from .options import UsageError, flag, option, warn

#: The nondimensional units of the Harmonic parameters, for --help.
PARAMETER_UNITS = ("nondimensional: b0, b1 speeds in units of the wave speed c2; Omega0, Omega_f "
                   "frequencies in rad per unit tau = c2 t / L; nu tension amplitude as a fraction of T0")
#: Defaults of the plane of a chart and of a saturation map.
DEFAULTS = {"x": "Omega0", "x_range": (2.0, 12.0), "y": "b1", "y_range": (0.0, 0.2), "fixed": ["b0=0.3"],
            "modes": 8}
GRIDS = {"chart": (100, 100), "saturation": (8, 6)}


def add_commands(sub) -> None:
    """Mount ``stability`` with ``chart``, ``saturation`` and ``paper`` on the main parser's ``sub``."""
    from ..stability import PARAMETERS
    top = sub.add_parser("stability", help="Floquet stability charts (chart), nonlinear saturation maps "
                                           "(saturation), the paper's Figs. 9-10 verdicts (paper)",
                         description="Floquet stability charts, nonlinear saturation maps and the paper's "
                                     "Figs. 9-10 verdicts (CSV + PNG). Parameters are " + PARAMETER_UNITS + ".")
    commands = top.add_subparsers(dest="subcommand", metavar="SUBCOMMAND", parser_class=type(top))
    commands.required = True
    for name in ("chart", "saturation"):
        q = commands.add_parser(name, help=f"{name} over a plane of Harmonic parameters "
                                           "(a local Dask cluster: the 'dask' extra)",
                                description=f"Stability {name} over a plane of the Harmonic parameters "
                                            f"(c = b0 + b1 sin(Omega0 tau), T/T0 = 1 + nu cos(Omega_f tau)); "
                                            + PARAMETER_UNITS + ".")
        option(q, "--x", default=DEFAULTS["x"], choices=PARAMETERS, help="parameter on the x axis")
        option(q, "--x-range", type=float, nargs=2, default=DEFAULTS["x_range"], metavar=("LO", "HI"),
               help="x range", unit="1")
        option(q, "--y", default=DEFAULTS["y"], choices=PARAMETERS, help="parameter on the y axis")
        option(q, "--y-range", type=float, nargs=2, default=DEFAULTS["y_range"], metavar=("LO", "HI"),
               help="y range")
        option(q, "--fixed", nargs="*", default=DEFAULTS["fixed"], metavar="NAME=VALUE",
               help="the other parameters (unset ones are 0)")
        option(q, "--modes", type=int, default=DEFAULTS["modes"], help="number of sine modes N")
        option(q, "--grid", type=int, nargs=2, default=GRIDS[name], metavar=("NX", "NY"),
               help="grid points per axis")
        option(q, "--scheduler", show="a local Dask cluster",
               help="'serial' (this process), or a Dask scheduler address tcp://host:port")
        option(q, "--workers", type=int, show="one per core", help="workers of the local cluster")
        option(q, "--out", type=Path, default=Path("out/stability"), help="output folder")
        if name == "chart":
            flag(q, "--continuum", help="overlay the continuum round-trip-map verdict (speed fluctuation only)")
        q.set_defaults(func=cmd_chart if name == "chart" else cmd_saturation)
    q = commands.add_parser("paper", help="Figs. 9 and 10: multipliers for N = 2..32 and the continuum verdict")
    option(q, "--out", type=Path, default=Path("out/stability"), help="output folder")
    q.set_defaults(func=cmd_paper)


def parse_fixed(items) -> dict:
    """``["b0=0.3", ...]`` -> {"b0": 0.3, ...}; UsageError naming a bad item."""
    from ..stability import PARAMETERS
    out = {}
    for item in items or []:
        name, _, value = item.partition("=")
        try:
            if name not in PARAMETERS:
                raise ValueError
            out[name] = float(value)
        except ValueError:
            raise UsageError(f"--fixed expects NAME=VALUE with NAME in {PARAMETERS}, got {item!r}") from None
    return out


def _spec(a):
    from ..stability import ChartSpec
    fixed = parse_fixed(a.fixed)
    prog = f"viscostring stability {a.subcommand}"
    if abs(fixed.get("b0", 0.0)) >= 1.0:
        warn(prog, f"--fixed b0={fixed['b0']:g} is a supercritical mean speed (|b0| >= 1, at or above "
                   f"the wave speed): the linear string diverges there and the multipliers only say so")
    try:
        return ChartSpec(x=a.x, x_values=np.linspace(a.x_range[0], a.x_range[1], a.grid[0]), y=a.y,
                         y_values=np.linspace(a.y_range[0], a.y_range[1], a.grid[1]), fixed=fixed,
                         n_modes=a.modes)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def cmd_chart(a) -> None:
    from ..stability import continuum_chart
    from ..studies.stability_maps import run_chart
    from ..studies.stability_output import plot_chart, save_chart_csv, stability_summary
    spec = _spec(a)
    run = run_chart(spec, scheduler=a.scheduler, n_workers=a.workers, progress=True)
    csv_path = save_chart_csv(run.chart, a.out / "chart.csv")
    cont = continuum_chart(spec) if a.continuum else None
    png = plot_chart(run.chart, a.out / "chart.png", continuum=cont)
    print(stability_summary(run.chart))
    print(f"{run.n_tasks} tasks on {run.n_workers} worker(s), {run.compute_time:.2f} s compute, "
          f"{run.wall_time:.2f} s wall; wrote {csv_path} and {png}")


def cmd_saturation(a) -> int:
    from ..studies.stability_maps import run_chart, saturation_map
    from ..studies.stability_output import plot_saturation
    spec = _spec(a)
    report, arrays = saturation_map(spec, a.out / "saturation.csv", scheduler=a.scheduler,
                                    n_workers=a.workers, progress=True)
    chart = run_chart(spec, scheduler="serial").chart
    png = plot_saturation(spec, arrays, a.out / "saturation.png", chart)
    print(f"{len(report.failed)} failed point(s); wrote {report.path} and {png}")
    for r in report.failed:
        print(f"viscostring stability saturation: failed point {r}", file=sys.stderr)
    return 1 if report.failed else 0


def cmd_paper(a) -> None:
    from ..studies.stability_maps import paper_verdicts
    from ..studies.stability_output import write_paper_verdicts
    rows = paper_verdicts()
    path = write_paper_verdicts(rows, a.out / "paper_figs_9_10.csv")
    for r in rows:
        print(f"{r['figure']} b1 = {r['b1']}: {r['verdict']}")
    print(f"wrote {path}")
