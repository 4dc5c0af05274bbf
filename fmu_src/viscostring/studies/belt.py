"""Belt-drive study: the BeltDrive FMU with two ViscoelasticString spans, one run and the rpm sweep.

The system (``models/belt_drive.ssp``, written by ``build_fmu.py``): the drive feeds each span's
speed, acceleration and tension; each span returns its dynamic tension (used by the drive when
``two_way``). Components step in the order tight, slack, drive (Gauss-Seidel): the spans use the
drive's outputs at the start of the step, as docs/model.md section 8 intends, and the drive uses the
spans' newest dynamic tensions.

Parametric excitation needs a seed: every span starts from f1(0) = ``seed`` (docs/belt_drive.md). Per run
the study reports, per span and mode, the steady-state peak of the physical modal amplitude L f_n
(largest |L f_n| over the last ``window`` of the run) and the growth rate of its envelope (slope of
ln(block peak) over the growing part of the run). The linear prediction of the band (docs/model.md 7.5
with the drive's mean tension and tension swing) comes from ``belt_drive.parametric_band``.

A point where a span goes slack (tension <= 0: the taut Kelvin-belt drive does not apply) or
supercritical (speed >= sqrt(T / (rho A)): the span has no restoring stiffness) is a physical
result, its own regime (:func:`drive_regime`, from the drive's exact periodic steady state, which
the drive FMU starts on): the sweep records it (regime, span, first time, minimum tension or
largest speed ratio) instead of co-simulating, and ``run_belt`` raises :class:`DriveRegimeError`.

On the command line: ``viscostring belt run | sweep`` (``app.cli_belt``); plots and tables:
``belt_output``.
"""

from __future__ import annotations

import hashlib
import math
import os
import tempfile
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Sequence

import numpy as np

from ..core.belt_drive import DriveParameters, PeriodicSteadyState, parametric_band, span_length
from ..core.excitation import Programme
from ..core.parameters import PhysicalParameters, check_positive, check_range
from ..core.span import Span
from ..cosim import ComponentSpec, ConnectionSpec, CosimResult, SystemSpec, read_ssp, simulate, write_ssp
from ..cosim.master import CosimError
from ..stability import floquet

SPANS = ("tight", "slack")
DRIVE = "drive"
STRING_SOURCE = "resources/ViscoelasticString.fmu"
DRIVE_SOURCE = "resources/BeltDrive.fmu"
SSP_NAME = "belt_drive"

#: Default communication step [s]: 25 points per period of the order-2 excitation at 6000 rpm
#: (200 Hz), 35 per period of the tight span's first mode at rest (~110 Hz at 527 N).
DEFAULT_STEP = 2.0e-4
#: Default simulated time per sweep point [s]: in the default band the linear growth rate is
#: ~2.9 1/s (docs/model.md 7.5 with nu = 0.03), so 2 s grow the seed ~300-fold, past saturation.
DEFAULT_T_END = 2.0
#: Default internal step bound of the span FMUs [s]: 0, their automatic step (the largest they
#: accept without warning that it exceeds the automatic one; on the compiled kernel it is cheap).
DEFAULT_SPAN_MAX_STEP = 0.0
#: Modes of the spans in the shipped belt-drive system (build_fmu.py builds the SSP's string FMU
#: with this many). Chosen so that both spans at the drive's default speed (3000 rpm) over the
#: default 2 s are converged in N to 1e-3 of the peak amplitude with the automatic step and the
#: 2e-4 s communication step: measured max |w_N - w_2N| / peak |w_N| (held_input_run, the core
#: Span): N = 64: tight 5.9e-4, slack 1.3e-3 (too large); N = 72: tight 4.1e-4, slack 9.3e-4;
#: the truncation estimate stays below the tolerance at N = 72 (max 3.9e-4 tight, 5.4e-4 slack;
#: tests/test_belt_shipped.py, docs/belt_drive.md).
BELT_SPAN_MODES = 72
#: Default sweep: docs/belt_drive.md's engine-speed range.
DEFAULT_RPM = (600.0, 6000.0)
#: Default rpm spacing of the uniform grid; around every band that linear theory predicts in the
#: range the grid is refined to DEFAULT_REFINE_STEP over +-REFINE_HALFWIDTHS half-widths (at least
#: +-MIN_REFINE_RPM): the default tight-span band is only ~30 rpm wide (belt_drive.parametric_band).
DEFAULT_RPM_STEP = 25.0
DEFAULT_REFINE_STEP = 5.0
REFINE_HALFWIDTHS = 2.0
MIN_REFINE_RPM = 10.0


@dataclass(frozen=True)
class SpanMaterial:
    """Belt cross-section and three-parameter material of both spans (docs/belt_drive.md defaults).

    Parameters
    ----------
    rho_A : float
        Mass per length [kg/m].
    A : float
        Cross-section area [m2] (only E and rho individually depend on it).
    E2_over_E1 : float
        E2 / E1 (9 gives k2 = E1/(E1+E2) = 0.1); E1 A is the drive's EA.
    relaxation_time : float
        eta2 / (E1 + E2) [s].
    material : int
        String FMU material code (1: three-parameter integral law).
    strain : int
        String FMU strain code (1: span-averaged; k1 = sqrt(EA/T) ~ 15 >> 1, so longitudinal waves
        are much faster than transverse ones and the Kirchhoff-Carrier limit applies, docs/model.md 3).
    """

    rho_A: float = 0.12
    A: float = 1.0e-4
    E2_over_E1: float = 9.0
    relaxation_time: float = 1.6e-3
    material: int = 1
    strain: int = 1

    def __post_init__(self):
        for name in ("rho_A", "A", "relaxation_time"):
            check_positive(name, getattr(self, name))
        check_range("E2_over_E1", self.E2_over_E1, 0.0, math.inf)

    def physical(self, EA: float, L: float, T0: float) -> PhysicalParameters:
        E1 = EA / self.A
        E2 = self.E2_over_E1 * E1
        return PhysicalParameters(L=L, rho=self.rho_A / self.A, A=self.A, E1=E1, E2=E2,
                                  eta2=self.relaxation_time * (E1 + E2), T0=T0)


@dataclass(frozen=True)
class BeltStudyConfig:
    """Everything a belt-drive run depends on besides the engine speed.

    Parameters
    ----------
    drive : DriveParameters
        Drive parameters (``drive.rpm`` is replaced by each run's speed).
    span : SpanMaterial
    seed : float
        Initial nondimensional amplitude f1(0) of both spans (physical L * seed).
    span_max_step : float
        String FMU internal step bound [s]; 0 = its automatic step (see DEFAULT_SPAN_MAX_STEP).
    t_end : float
        Simulated time per run [s].
    step : float
        Communication step [s].
    scheme : {"gauss-seidel", "jacobi"}
    two_way : bool
        Feed the spans' dynamic tensions back to the drive.
    window : float
        Fraction of the run at its end taken as steady state, in (0, 1].
    block : float
        Block length [s] of the envelope (block peaks) used for the growth rate.
    """

    drive: DriveParameters = field(default_factory=DriveParameters)
    span: SpanMaterial = field(default_factory=SpanMaterial)
    seed: float = 1.0e-4
    span_max_step: float = DEFAULT_SPAN_MAX_STEP
    t_end: float = DEFAULT_T_END
    step: float = DEFAULT_STEP
    scheme: str = "gauss-seidel"
    two_way: bool = False
    window: float = 0.25
    block: float = 0.02

    def __post_init__(self):
        check_positive("t_end", self.t_end)
        check_positive("step", self.step)
        check_range("window", self.window, 0.0, 1.0, low_open=True)
        check_positive("block", self.block)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "BeltStudyConfig":
        d = dict(d)
        d["drive"] = DriveParameters(**d.get("drive", {}))
        d["span"] = SpanMaterial(**d.get("span", {}))
        return cls(**d)

    def at_rpm(self, rpm: float) -> "BeltStudyConfig":
        return replace(self, drive=self.drive.with_(rpm=float(rpm)))

    def span_parameters(self, span: str) -> PhysicalParameters:
        """SI parameters of ``span``; T0 is the drive's mean tension of that span."""
        T0 = PeriodicSteadyState(self.drive).mean_tension(span)
        return self.span.physical(self.drive.EA, span_length(self.drive, span), T0)


# -- the system ----------------------------------------------------------------------------------
def belt_system_spec(config: BeltStudyConfig | None = None, n_modes: int = 4) -> SystemSpec:
    """The three-component SystemSpec (archive-relative FMU sources) with ``config``'s values."""
    config = config or BeltStudyConfig()
    comps = [ComponentSpec(span, STRING_SOURCE, span_start_values(config, span, n_modes))
             for span in SPANS]
    comps.append(ComponentSpec(DRIVE, DRIVE_SOURCE, drive_start_values(config)))
    cons = []
    for span in SPANS:
        for var in ("speed", "acceleration", "tension"):
            cons.append(ConnectionSpec((DRIVE, f"{span}_{var}"), (span, var)))
        cons.append(ConnectionSpec((span, "dynamic_tension"), (DRIVE, f"{span}_dynamic_tension")))
    return SystemSpec(name=SSP_NAME, components=comps, connections=cons, start_time=0.0,
                      stop_time=config.t_end, step=config.step, scheme=config.scheme,
                      description="Belt drive (crank, alternator, slack-side tensioner) with the "
                                  "tight and the slack span as viscoelastic strings")


def drive_start_values(config: BeltStudyConfig) -> dict:
    values = {name: float(getattr(config.drive, name)) for name in DriveParameters.field_names()}
    values["two_way"] = int(bool(config.two_way))
    return values


def span_start_values(config: BeltStudyConfig, span: str, n_modes: int) -> dict:
    p = config.span_parameters(span)
    values = {"L": p.L, "rho": p.rho, "A": p.A, "E1": p.E1, "E2": p.E2, "eta2": p.eta2, "T0": p.T0,
              "material": int(config.span.material), "strain": int(config.span.strain),
              "max_step": float(config.span_max_step)}
    for i in range(1, n_modes + 1):
        values[f"f0[{i}]"] = float(config.seed) if i == 1 else 0.0
        values[f"df0[{i}]"] = 0.0
    return values


def string_mode_count(fmu_path) -> int:
    """Number of modes N of a built string FMU (its outputs f[1]..f[N])."""
    from fmpy import read_model_description
    md = read_model_description(str(fmu_path), validate=False)
    return sum(1 for v in md.modelVariables if v.causality == "output" and v.name.startswith("f["))


def write_belt_ssp(path, string_fmu, drive_fmu, config: BeltStudyConfig | None = None) -> Path:
    """Write the belt-drive system as an SSP archive holding both FMUs."""
    n = string_mode_count(string_fmu)
    spec = belt_system_spec(config, n)
    return write_ssp(spec, path, {STRING_SOURCE: string_fmu, DRIVE_SOURCE: drive_fmu})


def configured_system(ssp: SystemSpec | str | os.PathLike, config: BeltStudyConfig) -> tuple[SystemSpec, int]:
    """The SSP's system with every start value taken from ``config``; returns (spec, n_modes)."""
    spec = ssp if isinstance(ssp, SystemSpec) else read_ssp(ssp)
    n = sum(1 for k in spec.component(SPANS[0]).parameters if k.startswith("f0["))
    fresh = belt_system_spec(config, n)
    values = {f"{c.name}.{k}": v for c in fresh.components for k, v in c.parameters.items()}
    spec = spec.with_parameters(values)
    spec.scheme = config.scheme
    return spec, n


# -- regimes --------------------------------------------------------------------------------------
#: Regimes of a sweep point: the taut belt the study models, a span going slack, a span at or
#: above its critical speed.
REGIMES = ("taut", "slack", "supercritical")
#: Samples per excitation period when locating the first slack or supercritical instant (then
#: refined by bisection to TIME_TOLERANCE).
REGIME_SAMPLES = 2000
#: Time resolution [s] of the regime's first instant.
TIME_TOLERANCE = 1e-9


@dataclass(frozen=True)
class DriveRegime:
    """A physical regime outside the study's taut, subcritical spans.

    Attributes
    ----------
    kind : {"slack", "supercritical"}
    span : str
    time : float
        First instant [s] (nan when only known to lie within the run).
    value : float
        The minimum tension [N] (slack) or the largest speed ratio v / sqrt(T / (rho A)) over a
        period (supercritical).
    rpm : float
    """

    kind: str
    span: str
    time: float
    value: float
    rpm: float

    def describe(self) -> str:
        """One line saying what happens, when and why there is no result."""
        when = "within the run" if math.isnan(self.time) else f"at t = {self.time:.4g} s"
        if self.kind == "slack":
            return (f"at {self.rpm:g} rpm the {self.span} span goes slack {when} (minimum tension "
                    f"{self.value:.4g} N): the taut Kelvin-belt drive model does not apply, so there is no "
                    f"span vibration to compute")
        return (f"at {self.rpm:g} rpm the {self.span} span is supercritical {when} (speed up to "
                f"{self.value:.3g} times sqrt(T / (rho A))): the span has no restoring stiffness, so there is "
                f"no span vibration to compute")

    def columns(self) -> dict:
        """The regime columns of the results table."""
        return {"regime": self.kind, "regime_span": self.span, "regime_time_s": self.time,
                "regime_value": self.value}


class DriveRegimeError(RuntimeError):
    """The run is in a physical regime the study does not simulate (``regime``: DriveRegime)."""

    def __init__(self, regime: DriveRegime):
        self.regime = regime
        super().__init__(regime.describe())


def _first_instant(fn, t: np.ndarray, values: np.ndarray) -> float:
    """First t where fn(t) >= 0 from samples ``values`` = fn(t), refined by bisection."""
    k = int(np.argmax(values >= 0.0))
    if k == 0:
        return float(t[0])
    lo, hi = float(t[k - 1]), float(t[k])
    while hi - lo > TIME_TOLERANCE:
        mid = 0.5 * (lo + hi)
        if fn(mid) >= 0.0:
            hi = mid
        else:
            lo = mid
    return hi


def drive_regime(config: BeltStudyConfig, rpm: float) -> DriveRegime | None:
    """The regime at ``rpm`` from the drive's exact periodic steady state (the drive FMU starts on
    it; without feedback it is the drive's motion): a slack span if a tension reaches <= 0, else
    a supercritical span if v / sqrt(T / (rho A)) reaches >= 1, else None (taut). The earliest
    instant wins; with two-way coupling the spans' feedback shifts the tensions slightly (a run
    that still goes slack is caught by :func:`run_belt`)."""
    cfg = config.at_rpm(rpm)
    pss = PeriodicSteadyState(cfg.drive)
    period = 2.0 * math.pi / cfg.drive.excitation_frequency
    t = np.linspace(0.0, min(period, cfg.t_end), REGIME_SAMPLES + 1)
    sig = pss.signals(t)
    found = []
    for span in SPANS:
        col = 2 if span == "tight" else 3

        def slack(x, col=col):
            return -pss.at(x)[col]

        def ratio(x, col=col):
            v, _, *T = pss.at(x)
            return v / math.sqrt(max(T[col - 2], 0.0) / cfg.span.rho_A) - 1.0 if T[col - 2] > 0.0 else 1.0

        tension = sig[f"tension_{span}"]
        if np.min(tension) <= 0.0:
            found.append(DriveRegime("slack", span, _first_instant(slack, t, -tension),
                                     float(pss.min_tension(span)), float(rpm)))
            continue
        r = sig["speed"] / np.sqrt(tension / cfg.span.rho_A)
        if np.max(r) >= 1.0:
            found.append(DriveRegime("supercritical", span, _first_instant(ratio, t, r - 1.0), float(np.max(r)),
                                     float(rpm)))
    if not found:
        return None
    found.sort(key=lambda g: (g.kind != "slack", g.time))
    return found[0]


#: The drive's slack message (core.belt_drive.BeltSlackError) as its FMU logs it.
_SLACK_MESSAGE = "goes slack"


def _regime_of_failure(err: CosimError, rpm: float) -> DriveRegime | None:
    """A drive FMU that stopped because a span went slack (a two-way run the steady state did not
    predict) is that regime; any other failure is a failure."""
    if err.component != DRIVE or not any(_SLACK_MESSAGE in m for m in err.messages):
        return None
    text = next(m for m in err.messages if _SLACK_MESSAGE in m)
    span = next((s for s in SPANS if f"{s} span" in text), SPANS[0])
    return DriveRegime("slack", span, float(err.time), math.nan, float(rpm))


# -- one run ---------------------------------------------------------------------------------------
@dataclass
class BeltRun:
    """Recorded signals of one co-simulation (SI units).

    ``time`` (K,); per span: ``speed``, ``tension``, ``dynamic_tension``, ``w_mid`` (K,) and
    ``amplitude`` (K, N) = L f_n, the physical modal amplitudes [m].
    """

    rpm: float
    time: np.ndarray
    signals: dict
    config: BeltStudyConfig

    def amplitude(self, span: str) -> np.ndarray:
        return self.signals[span]["amplitude"]


def record_names(n_modes: int) -> list[str]:
    names = []
    for span in SPANS:
        names += [f"{DRIVE}.{span}_speed", f"{DRIVE}.{span}_tension", f"{span}.dynamic_tension",
                  f"{span}.w_mid"] + [f"{span}.f[{i}]" for i in range(1, n_modes + 1)]
    return names


def run_belt(ssp, config: BeltStudyConfig, rpm: float, progress: bool = False) -> BeltRun:
    """Co-simulate the belt drive at ``rpm`` with ``config`` (``ssp``: path or SystemSpec).

    Raises
    ------
    DriveRegimeError
        A span goes slack or supercritical at this speed (:func:`drive_regime`, or the drive FMU
        stopped on a slack span during the run).
    """
    regime = drive_regime(config, rpm)
    if regime is not None:
        raise DriveRegimeError(regime)
    config = config.at_rpm(rpm)
    spec, n = configured_system(ssp, config)
    try:
        res = simulate(spec, stop_time=config.t_end, step=config.step, record=record_names(n),
                       progress=progress)
    except CosimError as err:
        regime = _regime_of_failure(err, rpm)
        if regime is None:
            raise
        raise DriveRegimeError(regime) from err
    return _belt_run(res, config, n)


def _belt_run(res: CosimResult, config: BeltStudyConfig, n: int) -> BeltRun:
    signals = {}
    for span in SPANS:
        L = span_length(config.drive, span)
        signals[span] = {
            "speed": res[f"{DRIVE}.{span}_speed"],
            "tension": res[f"{DRIVE}.{span}_tension"],
            "dynamic_tension": res[f"{span}.dynamic_tension"],
            "w_mid": res[f"{span}.w_mid"],
            "amplitude": L * np.column_stack([res[f"{span}.f[{i}]"] for i in range(1, n + 1)]),
        }
    return BeltRun(config.drive.rpm, res.time, signals, config)


def envelope(t: np.ndarray, x: np.ndarray, block: float) -> tuple[np.ndarray, np.ndarray]:
    """Block peaks of |x|: (block centre times, max |x| per block) over consecutive blocks."""
    n_per = max(1, int(round(block / (t[1] - t[0]))))
    nb = (len(t) - 1) // n_per
    if nb < 1:
        raise ValueError(f"block = {block!r} s is longer than the record")
    xs = np.abs(x[1:1 + nb * n_per]).reshape(nb, n_per)
    ts = t[1:1 + nb * n_per].reshape(nb, n_per)
    return ts.mean(axis=1), xs.max(axis=1)


#: The growth fit uses the blocks before the envelope first reaches this fraction of its peak
#: (the exponential phase; beyond it the nonlinear detuning saturates the growth).
GROWTH_PHASE = 0.5
#: Fewest blocks in a growth fit.
MIN_FIT_BLOCKS = 3


def growth_rate(t: np.ndarray, x: np.ndarray, block: float) -> float:
    """Exponential growth rate [1/s] of the envelope of x: least-squares slope of ln(block peak)
    over the second half of the growing phase (the blocks before the envelope first reaches
    GROWTH_PHASE of its peak; the whole record if there is no such phase). Near zero
    or negative outside instability bands; NaN for a record shorter than MIN_FIT_BLOCKS blocks."""
    if (t[-1] - t[0]) < MIN_FIT_BLOCKS * block:
        return math.nan   # too short a record for a fit
    tc, env = envelope(t, x, block)
    env = np.maximum(env, np.finfo(float).tiny)
    above = np.nonzero(env >= GROWTH_PHASE * env.max())[0]
    end = int(above[0]) + 1 if above.size else env.size
    if end < 2 * MIN_FIT_BLOCKS:
        start, end = 0, env.size          # no growth phase: fit everything
    else:
        # Skip the first half of the growing phase: a pure-sine seed starts with equal parts of the
        # growing and the decaying Floquet solution (envelope ~ cosh(sigma t), slope sigma tanh(sigma t)).
        start = end // 2
    return float(np.polyfit(tc[start:end], np.log(env[start:end]), 1)[0])


def point_metrics(run: BeltRun) -> dict:
    """Table columns of one run (see :func:`metric_columns`)."""
    cfg = run.config
    t = run.time
    k0 = int(np.searchsorted(t, t[-1] - cfg.window * (t[-1] - t[0])))
    out = {"regime": "taut", "regime_span": "", "regime_time_s": "", "regime_value": ""}   # empty: no regime
    for span in SPANS:
        s = run.signals[span]
        amp = s["amplitude"]
        for i in range(amp.shape[1]):
            out[f"{span}_peak_{i + 1}_m"] = float(np.max(np.abs(amp[k0:, i])))
            out[f"{span}_growth_{i + 1}_per_s"] = growth_rate(t, amp[:, i], cfg.block)
        out[f"{span}_w_mid_peak_m"] = float(np.max(np.abs(s["w_mid"][k0:])))
        out[f"{span}_tension_min_N"] = float(np.min(s["tension"]))
        out[f"{span}_tension_max_N"] = float(np.max(s["tension"]))
        crit = np.sqrt(np.maximum(s["tension"], 0.0) / cfg.span.rho_A)
        out[f"{span}_speed_ratio_max"] = float(np.max(s["speed"] / crit))
    return out


def metric_columns(n_modes: int) -> list[str]:
    """Result columns of a sweep point, SI units in the names: per span and mode the steady-state
    peak of L f_n [m] and its envelope growth rate [1/s]; per span the midspan peak [m], the
    tension range [N] and the largest v / sqrt(T / (rho A)); first the regime (REGIMES), its span,
    first instant [s] and value (minimum tension [N] or largest speed ratio)."""
    cols = ["regime", "regime_span", "regime_time_s", "regime_value"]
    for span in SPANS:
        cols += [f"{span}_peak_{i}_m" for i in range(1, n_modes + 1)]
        cols += [f"{span}_growth_{i}_per_s" for i in range(1, n_modes + 1)]
        cols += [f"{span}_w_mid_peak_m", f"{span}_tension_min_N", f"{span}_tension_max_N",
                 f"{span}_speed_ratio_max"]
    return cols


# -- the sweep ---------------------------------------------------------------------------------------
def _ssp_path_from_bytes(blob: bytes) -> str:
    """A local copy of an SSP archive given as bytes (content-addressed, written once)."""
    digest = hashlib.sha1(blob).hexdigest()[:16]
    path = Path(tempfile.gettempdir()) / f"viscostring_{digest}.ssp"
    if not path.is_file() or path.stat().st_size != len(blob):
        tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        tmp.write_bytes(blob)
        os.replace(tmp, path)
    return str(path)


def sweep_point(point: dict, ssp: bytes, config: dict) -> dict:
    """One sweep point (module level, so Dask workers import it): co-simulate at point["rpm"]
    and return its metrics. ``ssp`` is the archive's bytes, ``config`` a BeltStudyConfig dict."""
    cfg = BeltStudyConfig.from_dict(config)
    try:
        run = run_belt(_ssp_path_from_bytes(ssp), cfg, float(point["rpm"]))
    except DriveRegimeError as regime:      # a physical result, not a failure: recorded, not retried
        return regime.regime.columns()
    return point_metrics(run)


def rpm_grid(start: float = DEFAULT_RPM[0], stop: float = DEFAULT_RPM[1],
             step: float = DEFAULT_RPM_STEP) -> list[float]:
    """Engine speeds start, start + step, ..., stop (inclusive)."""
    check_positive("step", step)
    n = int(math.floor((stop - start) / step + 1e-9))
    if n < 0:
        raise ValueError(f"stop must be >= start, got start={start!r}, stop={stop!r}")
    return [round(start + k * step, 9) for k in range(n + 1)]


def sweep_rpms(config: BeltStudyConfig, start: float = DEFAULT_RPM[0], stop: float = DEFAULT_RPM[1],
               step: float = DEFAULT_RPM_STEP, refine_step: float = DEFAULT_REFINE_STEP) -> list[float]:
    """The uniform grid :func:`rpm_grid` plus, if ``refine_step`` > 0, points every
    ``refine_step`` rpm over +-REFINE_HALFWIDTHS half-widths (at least +-MIN_REFINE_RPM) around each
    band of :func:`predicted_bands` inside [start, stop]; sorted, without duplicates."""
    rpms = set(rpm_grid(start, stop, step))
    if refine_step > 0:
        for lo, c, hi in predicted_bands(config).values():
            half = max(REFINE_HALFWIDTHS * 0.5 * (hi - lo), MIN_REFINE_RPM)
            # multiples of refine_step, so the refined points read as round numbers
            a = max(start, math.ceil((c - half) / refine_step) * refine_step)
            b = min(stop, math.floor((c + half) / refine_step) * refine_step)
            if a <= b:
                rpms.update(r for r in rpm_grid(a, b, refine_step))
    return sorted(rpms)


def resonance_sweep(ssp, config: BeltStudyConfig, rpms: Sequence[float], results, *,
                    scheduler=None, n_workers: int | None = None, retries: int = 1,
                    resume: bool = True, overwrite: bool = False, progress: bool = True,
                    on_result=None):
    """Run one co-simulation per engine speed on Dask and write the table to ``results`` (CSV).

    Returns the :class:`viscostring.studies.sweep.SweepReport`. See ``viscostring.studies.sweep.run_sweep`` for
    ``scheduler``, ``n_workers``, ``retries``, ``resume``, ``overwrite``, ``on_result``.
    """
    from .sweep import run_sweep
    from . import belt as belt_study   # the importable module, also when this file runs as __main__,
    func = belt_study.sweep_point   # so workers import the function instead of unpickling a copy
    blob = Path(ssp).read_bytes()
    n = sum(1 for k in read_ssp(ssp).component(SPANS[0]).parameters if k.startswith("f0["))
    meta = {"study": "belt_drive_resonance", "config": config.to_dict(), "n_modes": n,
            "ssp_sha1": hashlib.sha1(blob).hexdigest()}
    return run_sweep(func, [{"rpm": float(r)} for r in rpms], results,
                     columns=metric_columns(n), meta=meta,
                     shared={"ssp": blob, "config": config.to_dict()}, scheduler=scheduler,
                     n_workers=n_workers, retries=retries, resume=resume, overwrite=overwrite,
                     progress=progress, desc="rpm sweep", on_result=on_result)


def predicted_bands(config: BeltStudyConfig, modes: Sequence[int] = (1, 2),
                    rpm_range: tuple[float, float] = (100.0, 20000.0)) -> dict:
    """{(span, n): (rpm_low, rpm_centre, rpm_high)} of the principal parametric resonances that
    linear theory (docs/model.md 7.5, tension fluctuation) places in ``rpm_range``."""
    out = {}
    for span in SPANS:
        for n in modes:
            try:
                out[(span, n)] = parametric_band(config.drive, span, config.span.rho_A, n, rpm_range)
            except ValueError:
                continue
    return out


# -- monolithic reference and exact linear theory ----------------------------------------------------
def span_programme(config: BeltStudyConfig, span: str):
    """``programme(t) -> (speed [m/s], acceleration [m/s2], tension [N])`` of ``span`` in the
    drive's exact periodic steady state (one-way: no span feedback), continuous in time."""
    pss = PeriodicSteadyState(config.drive)
    col = 2 if span == "tight" else 3

    def programme(t: float) -> tuple[float, float, float]:
        signals = pss.at(t)
        return signals[0], signals[1], signals[col]

    return programme


def monolithic_run(config: BeltStudyConfig, rpm: float, span: str, t_eval: np.ndarray,
                   n_modes: int = 4, max_step: float | None = None) -> np.ndarray:
    """Modal amplitudes L f_n(t) of ``span`` (shape (K, N)) from the drive's exact periodic
    solution and the core span in one process: the inputs are continuous functions of time (no
    communication step), so this is the limit h -> 0 of the one-way co-simulation.

    ``max_step`` [s] bounds the span's RK4 step (default: its automatic step).
    """
    cfg = config.at_rpm(rpm)
    phys = cfg.span_parameters(span)
    model = Span(phys, n_modes, material=cfg.span.material, strain=cfg.span.strain, f0=[cfg.seed],
                 max_step=max_step, programme=span_programme(cfg, span))
    out = np.empty((len(t_eval), n_modes))
    for k, t in enumerate(t_eval):
        model.advance_to(float(t))
        out[k] = phys.L * model.f
    return out


def held_input_run(config: BeltStudyConfig, rpm: float, span: str, n_modes: int, t_end: float,
                   step: float | None = None) -> tuple[np.ndarray, np.ndarray, list]:
    """The one-way co-simulation of ``span`` in one process: the drive's exact periodic speed,
    acceleration and tension sampled at each communication point and held over the step, as the
    master feeds the string FMU, the span's Stepper at its automatic step monitoring itself.

    Parameters
    ----------
    config : BeltStudyConfig
    rpm : float
        Engine speed [rpm].
    span : {"tight", "slack"}
    n_modes : int
    t_end : float
        Simulated time [s].
    step : float, optional
        Communication step [s] (default ``config.step``).

    Returns
    -------
    tau : ndarray, shape (K + 1,)
        Nondimensional time at the communication points.
    f : ndarray, shape (K + 1, n_modes)
        Nondimensional modal amplitudes there.
    estimates : list of TruncationEstimate, length K + 1
        The span's truncation estimate there.
    """
    cfg = config.at_rpm(rpm)
    h = float(step if step is not None else cfg.step)
    phys = cfg.span_parameters(span)
    programme = span_programme(cfg, span)
    sp = Span(phys, n_modes, material=cfg.span.material, strain=cfg.span.strain, f0=[cfg.seed])
    steps = int(round(t_end / h))
    tau, f, est = np.empty(steps + 1), np.empty((steps + 1, n_modes)), [sp.truncation]
    tau[0], f[0] = sp.stepper.tau, sp.f
    for k in range(steps):
        sp.step(k * h, h, *programme(k * h))
        tau[k + 1], f[k + 1] = sp.stepper.tau, sp.f
        est.append(sp.truncation)
    return tau, f, est


def floquet_growth(config: BeltStudyConfig, rpm: float, span: str = "tight", n_modes: int = 4) -> float:
    """Largest Floquet growth rate [1/s] of the linearized span under the drive's exact periodic
    speed, acceleration and tension (one-way), from ``stability.floquet`` over one drive period.

    This is the exact linear theory of the co-simulated system (both the tension and the speed
    fluctuation, all N modes); its band centre is what 2 f1 (1 - c^2) approximates.
    """
    cfg = config.at_rpm(rpm)
    phys = cfg.span_parameters(span)
    period = phys.tau(2.0 * math.pi / cfg.drive.excitation_frequency)
    result = floquet(Programme(phys, span_programme(cfg, span)), n_modes, period=period)
    return result.growth_rate / phys.time_scale
