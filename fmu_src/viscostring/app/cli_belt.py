"""``viscostring belt run | sweep``: the belt-drive co-simulation study on the command line.

The drive options (units, defaults, help) come from the BeltDrive FMU's variable table; the
study's own options from ``studies.belt``'s defaults.
"""

from __future__ import annotations

import math
from pathlib import Path

from .options import UsageError, checked, flag, option

#: Drive parameters offered as options (the others keep the table's defaults).
DRIVE_OPTIONS = ("T_pre", "L_t", "L_s", "M2", "eps_idle", "I2", "k_tens", "EA")
#: Engine speed of ``belt run`` by default: the loaded tight span's band (docs/belt_drive.md).
DEFAULT_RUN_RPM = 4630.0


def _default_ssp(repo: Path) -> Path:
    from ..studies.belt import SSP_NAME
    return repo / "models" / f"{SSP_NAME}.ssp"


def _drive_option(parser, var) -> None:
    from ..core.parameters import check_finite
    from ..fmi.table import check_value

    def check(name, value):
        problem = check_value(var, check_finite(name, value))
        if problem:
            raise ValueError(problem)
        return value
    option(parser, f"--{var.name.replace('_', '-')}", dest=var.name, type=checked(float, check, var.name),
           help=f"drive: {var.description}", unit=var.unit, show=var.start)


def _common(parser, repo: Path) -> None:
    from ..fmi.drive_table import DRIVE_FMU
    from ..studies.belt import BeltStudyConfig
    d = BeltStudyConfig()
    option(parser, "--ssp", type=Path, default=_default_ssp(repo),
           help="belt-drive system file (written by viscostring build)")
    option(parser, "--out", type=Path, default=Path("out"), help="output folder")
    option(parser, "--t-end", type=float, default=d.t_end, unit="s", help="simulated time per run")
    option(parser, "--step", type=float, default=d.step, unit="s", help="communication step")
    option(parser, "--span-max-step", type=float, default=d.span_max_step, unit="s",
           help="internal step bound of the span FMUs (0: their automatic step)")
    option(parser, "--scheme", choices=("gauss-seidel", "jacobi"), default=d.scheme,
           help="co-simulation coupling order")
    option(parser, "--seed", type=float, default=d.seed, unit="1",
           help="initial nondimensional amplitude f1(0) of both spans")
    flag(parser, "--two-way", help="feed the spans' dynamic tensions back to the drive")
    table = {v.name: v for v in DRIVE_FMU.variables}
    for name in DRIVE_OPTIONS:
        _drive_option(parser, table[name])


def add_commands(sub, repo: Path) -> None:
    """Mount ``belt`` with its ``run`` and ``sweep`` subcommands on the main parser's ``sub``."""
    from ..studies.belt import (DEFAULT_REFINE_STEP, DEFAULT_RPM, DEFAULT_RPM_STEP)
    belt = sub.add_parser("belt", help="belt-drive co-simulation: one run with time plots (run), the "
                                       "engine-speed resonance map on Dask (sweep)",
                          description="Belt-drive co-simulation: the BeltDrive FMU and the tight and "
                                      "slack span FMUs (models/belt_drive.ssp, written by viscostring "
                                      "build). The drive is described in docs/belt_drive.md.")
    commands = belt.add_subparsers(dest="subcommand", metavar="SUBCOMMAND", parser_class=type(belt))
    commands.required = True
    run = commands.add_parser("run", help="one co-simulation: time plots (PNG) and table (CSV)")
    _common(run, repo)
    option(run, "--rpm", type=float, default=DEFAULT_RUN_RPM, unit="rpm", help="engine speed")
    run.set_defaults(func=cmd_run)
    sw = commands.add_parser("sweep", help="engine-speed sweep on Dask (the 'dask' extra): resonance map")
    _common(sw, repo)
    option(sw, "--rpm-start", type=float, default=DEFAULT_RPM[0], unit="rpm", help="lowest engine speed")
    option(sw, "--rpm-stop", type=float, default=DEFAULT_RPM[1], unit="rpm", help="highest engine speed")
    option(sw, "--rpm-step", type=float, default=DEFAULT_RPM_STEP, unit="rpm", help="uniform grid spacing")
    option(sw, "--refine-step", type=float, default=DEFAULT_REFINE_STEP, unit="rpm",
           help="spacing near the bands linear theory predicts (0: no refinement)")
    option(sw, "--scheduler", show="a local Dask cluster",
           help="'serial' (this process), or a Dask scheduler address tcp://host:port")
    option(sw, "--workers", type=int, show="one per core", help="workers of the local cluster")
    option(sw, "--results", type=Path, show="OUT/resonance.csv", help="results table (CSV)")
    flag(sw, "--overwrite", help="discard existing results instead of resuming")
    sw.set_defaults(func=cmd_sweep)


def _config(args):
    from ..core.belt_drive import DriveParameters
    from ..studies.belt import BeltStudyConfig
    if not args.ssp.is_file():
        raise UsageError(f"--ssp {str(args.ssp)!r} does not exist; build it with `viscostring build`")
    drive = DriveParameters().with_(**{k: getattr(args, k) for k in DRIVE_OPTIONS if getattr(args, k) is not None})
    try:
        return BeltStudyConfig(drive=drive, seed=args.seed, t_end=args.t_end, step=args.step,
                               span_max_step=args.span_max_step, scheme=args.scheme, two_way=args.two_way)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


#: Modes per span in the one-run summary (the shipped spans have 72; the CSV has every one).
SUMMARY_MODES = 4


def summary(metrics: dict, config, rpm: float) -> str:
    """A few labelled lines of a run's point metrics (units in the text)."""
    from ..core.belt_drive import span_length
    from ..studies.belt import SPANS
    cfg = config.at_rpm(rpm)
    lines = [f"belt drive at {rpm:g} rpm, {cfg.t_end:g} s simulated (order {cfg.drive.order:g}, "
             f"crank speed fluctuation eps = {cfg.drive.eps:.3g}); steady state = last "
             f"{100 * cfg.window:g} % of the run:"]
    for span in SPANS:
        n = sum(1 for k in metrics if k.startswith(f"{span}_peak_"))
        shown = min(n, SUMMARY_MODES)
        modes = ", ".join(f"mode {i} {1e3 * metrics[f'{span}_peak_{i}_m']:.3g} mm "
                          f"({_rate(metrics[f'{span}_growth_{i}_per_s'])})" for i in range(1, shown + 1))
        rest = f"; modes {shown + 1}-{n} in the CSV" if n > shown else ""
        lines.append(f"  {span} span (L = {span_length(cfg.drive, span):g} m): peak L f_n: {modes}{rest}")
        lines.append(f"    midspan peak {1e3 * metrics[f'{span}_w_mid_peak_m']:.3g} mm; tension "
                     f"{metrics[f'{span}_tension_min_N']:.4g}-{metrics[f'{span}_tension_max_N']:.4g} N; "
                     f"largest v / critical speed {metrics[f'{span}_speed_ratio_max']:.3g}")
    return "\n".join(lines)


def _rate(value: float) -> str:
    return "growth n/a: run too short" if not math.isfinite(value) else f"growth {value:+.3g} 1/s"


def cmd_run(args) -> None:
    from ..studies.belt import point_metrics, run_belt
    from ..studies.belt_output import plot_run, write_run_csv
    config = _config(args)
    run = run_belt(args.ssp, config, args.rpm, progress=True)
    png = plot_run(run, args.out / f"belt_run_{args.rpm:g}rpm.png")
    table = write_run_csv(run, args.out / f"belt_run_{args.rpm:g}rpm.csv")
    print(summary(point_metrics(run), config, args.rpm))
    print(f"wrote {png} and {table}")


def cmd_sweep(args) -> int:
    import sys
    from ..studies.belt import resonance_sweep, sweep_rpms
    from ..studies.belt_output import plot_resonance_map
    config = _config(args)
    rpms = sweep_rpms(config, args.rpm_start, args.rpm_stop, args.rpm_step, args.refine_step)
    results = args.results or args.out / "resonance.csv"
    report = resonance_sweep(args.ssp, config, rpms, results, scheduler=args.scheduler,
                             n_workers=args.workers, overwrite=args.overwrite)
    png = plot_resonance_map(report.rows, config, results.with_suffix(".png"))
    regimes = [r for r in report.rows if r["status"] == "ok" and r.get("regime", "taut") not in ("taut", "")]
    print(f"{len(report.computed)} points computed, {len(report.reused)} reused, "
          f"{len(report.failed)} failed, {len(regimes)} in the slack or supercritical regime; wrote {results} and {png}")
    for r in report.failed:
        print(f"viscostring belt sweep: failed at {r['rpm']:g} rpm: {r['error']}", file=sys.stderr)
    return 1 if report.failed else 0
