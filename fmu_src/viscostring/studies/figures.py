"""The paper's Figs. 3-10 recomputed with its parameters, and the same cases converged in the number of modes.

Each figure has a pure function that computes its data (:class:`FigureData`: arrays plus the
measured frequencies and convergence figures of every run); ``figure_output`` draws them (PNG)
and writes their tables (CSV), and its ``reproduce_figures`` does both for every figure.

The paper's settings (Fung, Huang & Chen 1997, section 6): k1 = 20, k2 = 0.5, k3 = 1000, constant
speed c = 0.2, f1(0) = 0.01 (Figs. 4-7) or 0.05 (Figs. 8-10), the other amplitudes and all rates
zero, up to four sine modes (Figs. 4-8) and the two-term system of its eq. 15 (Figs. 9-10). The
text states no time span; we use tau in [0, 10]. "Elastic" in Fig. 7 is the paper's k3 -> infinity
limit (eta2 -> 0, its eq. 17), i.e. the elastic string with the relaxed modulus k1^2 (1 - k2).

Numerics: the integral law with the linear product-integration rule (``scheme="linear"``) in RK4,
except Fig. 5, which is about the paper's Lee-Rogers rule and its step. The "converged" variant of
a figure repeats each case with N = 16, 32, 64 modes (8 when quick) at the automatic step and
marks every run with the solver's estimated truncation error in N (docs/truncation.md; relative to
the peak amplitude, tolerance ``integrate.CONVERGENCE_TOLERANCE``) and with its difference to the
finest N.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..core.excitation import Constant, Harmonic
from ..core.integrate import CONVERGENCE_TOLERANCE, default_max_step, simulate
from ..core.materials import Elastic, make_material, three_parameter_relaxation
from ..core.model import StringModel
from ..core.parameters import NondimensionalParameters as ND
from ..core.truncation import MIN_MODES

# -- the paper's parameters (section 6) ------------------------------------------------------
K1, K2, K3 = 20.0, 0.5, 1000.0
SPEED = 0.2
F1_SMALL = 0.01            # Figs. 4-7
F1_LARGE = 0.05            # Figs. 8-10
FIG5_STEPS = (0.01, 0.001)
FIG6_SPEEDS = (0.2, 0.5, 0.8)
FIG7_K3 = (None, 0.1, 1.0, 10.0)          # None: elastic (k3 -> infinity)
FIG8_K1 = (0.0, 20.0, 25.0)               # 0: the linear string (k1 = k3 = 0)
B0 = 0.5
FIG9_OMEGA0 = math.pi * math.sqrt(1.0 - B0 ** 2)
FIG10_OMEGA0 = 2.0 * math.pi * math.sqrt(1.0 - B0 ** 2)
FIG9_B1 = (0.0, 0.4, 0.6)
FIG10_B1 = (0.0, 0.3, 0.4)
#: The paper's physical material (section 6): E1 = E2 = 30 000 MPa, eta2 = 300 MPa day.
PAPER_E1_MPA, PAPER_E2_MPA, PAPER_ETA2_MPA_DAY = 30000.0, 30000.0, 300.0

#: Fixed step of the paper-setting runs (N <= 4): the linear rule at k3 = 1000 is accurate to
#: ~1e-7 of f1 here (integrate module docstring: 1e-6 at 0.01-0.04).
PAPER_STEP = 0.005


@dataclass(frozen=True)
class Settings:
    """Time span, output spacing and mode counts of a figure run.

    Parameters
    ----------
    tau_end : float
        End of the time span [0, tau_end].
    output_step : float
        Spacing of the recorded (and written) outputs in tau.
    paper_modes : int
        Modes of the paper-setting runs of Figs. 5-8 (the paper's four-term approximation).
    harmonic_modes : int
        Modes of the paper-setting runs of Figs. 9-10 (its two-term eq. 15).
    fig4_modes : tuple of int
        The two-, three- and four-term approximations of Fig. 4.
    converged_modes : tuple of int
        Mode counts of the converged variants, increasing; the last is the finest.
    reference_step : float
        Step of the differential-law reference of Fig. 5 (ETDRK4, fourth order, no k3 limit).
    check_reference : bool
        Also run the Fig. 5 reference at half its step to measure its own error.
    """

    tau_end: float = 10.0
    output_step: float = 0.02
    paper_modes: int = 4
    harmonic_modes: int = 2
    fig4_modes: tuple = (2, 3, 4)
    converged_modes: tuple = (16, 32, 64)
    reference_step: float = 0.001
    check_reference: bool = True

    @property
    def tau(self) -> np.ndarray:
        """Output times, shape (K,)."""
        n = int(round(self.tau_end / self.output_step))
        return np.linspace(0.0, self.tau_end, n + 1)


#: The full set (a few minutes) and the fast one used by the tests and the CLI smoke test.
FULL = Settings()
QUICK = Settings(tau_end=4.0, output_step=0.02, converged_modes=(8,), reference_step=0.002,
                 check_reference=False)


def settings_for(quick: bool) -> Settings:
    """QUICK or FULL."""
    return QUICK if quick else FULL


@dataclass
class Series:
    """One curve family of a figure (one run, or one analytic function).

    Attributes
    ----------
    key : str
        Column prefix in the CSV, e.g. ``"c0.5_N64"``.
    label : str
        Legend text.
    values : dict of str to ndarray, each shape (K,)
        ``"f1"``, ``"f2"``, ... modal amplitudes; ``"truncation"`` the estimated truncation error
        relative to the peak amplitude; other names for analytic curves.
    case : str
        The physical case the run belongs to (rows of a converged figure).
    n_modes : int or None
        Galerkin modes (None for analytic curves).
    info : dict
        Measured numbers: ``frequency`` (mean angular frequency of f1 from its zero crossings),
        ``truncation_max`` (largest estimated error), ``converged`` (within CONVERGENCE_TOLERANCE
        throughout), ``unconverged_from`` (first tau above it, or None), ``not_converging_from``
        (first tau flagged "not converging", or None), ``modes_needed`` (the mode count predicted
        to meet the tolerance, None where no N converges), ``diff_to_finest`` (max |f1 - f1 of
        the finest N| / max |f1 of the finest N|), ``wall_time`` [s], and figure-specific items.
    """

    key: str
    label: str
    values: dict
    case: str = ""
    n_modes: int | None = None
    info: dict = field(default_factory=dict)


@dataclass
class FigureData:
    """Everything one figure shows.

    Attributes
    ----------
    name : str
        ``"fig3"`` ... ``"fig10"``, ``"fig4_converged"`` ...
    title : str
    x_name : str
        Name of the abscissa (``"tau"``, or ``"k3_tau"`` for Fig. 3).
    x : ndarray, shape (K,)
    series : list of Series
    panels : tuple of str
        Value names plotted, one panel each (``("f1", "f2")``).
    notes : list of str
        Statements printed under the plot and in the report (supercritical speed, convergence).
    metrics : dict
        Figure-level numbers (e.g. the step errors of Fig. 5).
    """

    name: str
    title: str
    x_name: str
    x: np.ndarray
    series: list
    panels: tuple = ("f1", "f2")
    notes: list = field(default_factory=list)
    metrics: dict = field(default_factory=dict)
    converged_variant: bool = False

    def columns(self) -> dict:
        """Flat CSV columns: the abscissa, then ``<series key>_<value name>`` in order."""
        cols = {self.x_name: self.x}
        for s in self.series:
            for name, v in s.values.items():
                cols[f"{s.key}_{name}"] = v
        return cols

    def get(self, key: str) -> Series:
        """The series with this key (KeyError if absent)."""
        for s in self.series:
            if s.key == key:
                return s
        raise KeyError(f"no series {key!r} in {self.name}; have {[s.key for s in self.series]}")


# ---------------------------------------------------------------------------------------------
# Measurements on a run
# ---------------------------------------------------------------------------------------------

def zero_crossings(tau: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Times where ``x`` changes sign, by linear interpolation between samples, shape (n,)."""
    tau = np.asarray(tau, float)
    x = np.asarray(x, float)
    i = np.flatnonzero(x[:-1] * x[1:] < 0.0)
    return tau[i] - x[i] * (tau[i + 1] - tau[i]) / (x[i + 1] - x[i])


def mean_frequency(tau: np.ndarray, x: np.ndarray) -> float:
    """Mean angular frequency of an oscillation from its zero crossings: pi (n - 1) / (t_n - t_1).

    The crossings are interpolated linearly, so with 100 samples per period the bias is far below
    the differences reported here (it is the same estimator for every curve of a figure). NaN if
    fewer than two crossings.

    Parameters
    ----------
    tau, x : ndarray, shape (K,)

    Returns
    -------
    float
        rad per unit tau.
    """
    tc = zero_crossings(tau, x)
    if tc.size < 2:
        return float("nan")
    return float(math.pi * (tc.size - 1) / (tc[-1] - tc[0]))


def supercritical_intervals(excitation, tau_end: float, samples: int = 20001) -> list:
    """Intervals of [0, tau_end] where the speed |c| >= 1 (the linear string has no restoring
    stiffness there), as a list of (start, end)."""
    t = np.linspace(0.0, tau_end, samples)
    sup = np.array([abs(excitation.at(float(ti))[0]) >= 1.0 for ti in t])
    out = []
    edges = np.flatnonzero(np.diff(sup.astype(int)))
    starts = ([0] if sup[0] else []) + [e + 1 for e in edges if not sup[e]]
    ends = [e for e in edges if sup[e]] + ([t.size - 1] if sup[-1] else [])
    for a, b in zip(starts, ends):
        out.append((float(t[a]), float(t[b])))
    return out


#: Runs already computed in this process, by physical case and numerics (see :func:`run_case`).
_RUN_CACHE: dict = {}


def clear_cache() -> None:
    """Forget the runs memoized in this process (they are deterministic, so this only costs time)."""
    _RUN_CACHE.clear()


def _physics_key(model: StringModel) -> str:
    mat = model.material
    parts = [type(mat).__name__, repr(mat.k1), repr(getattr(mat, "g", None)), repr(getattr(mat, "lam", None)),
             repr(getattr(mat, "scheme", None)), model.strain_kind, repr(model.excitation)]
    return "|".join(parts)


def run_case(key, label, case, model, f1_0, settings, max_step=None, method="rk4", n_show=2):
    """Simulate ``model`` from f1(0) = ``f1_0`` (other amplitudes and all rates zero) on
    ``settings.tau`` and package the run as a :class:`Series`.

    Parameters
    ----------
    key, label, case : str
        Series key (CSV column prefix), legend label and case name.
    model : StringModel
    f1_0 : float
        Initial amplitude of the first mode.
    settings : Settings
    max_step : float, optional
        Fixed step; default the solver's automatic step.
    method : {"rk4", "etdrk4"}
    n_show : int
        Amplitudes f1..f_n_show kept in ``values``.

    Returns
    -------
    Series
        With the measured ``info`` (frequency, indicator, timing).

    Notes
    -----
    Runs are memoized per process by (physics, N, f1(0), settings, step, method): the Fig. 4 case
    is also Fig. 6's c = 0.2, and Figs. 9 and 10 share b1 = 0. See :func:`clear_cache`."""
    memo = (_physics_key(model), model.n_modes, f1_0, settings, max_step, method, n_show)
    cached = _RUN_CACHE.get(memo)
    if cached is not None:
        out = copy.deepcopy(cached)
        out.key, out.label, out.case = key, label, case
        out.info["cached"] = True
        return out
    n = model.n_modes
    f0 = np.zeros(n)
    f0[0] = f1_0
    start, cpu = time.perf_counter(), time.process_time()
    res = simulate(model, f0, None, settings.tau, max_step=max_step, method=method, warn=False)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    values = {f"f{m + 1}": res.f[:, m].copy() for m in range(min(n_show, n))}
    record = res.truncation
    values["truncation"] = record.peak_error.copy()
    excursions = record.excursions()
    flagged = [k for k, r in enumerate(record.regime) if r == "not converging"]
    info = {
        "frequency": mean_frequency(res.tau, res.f[:, 0]),
        "truncation_max": float(np.max(record.peak_error)),
        "converged": bool(res.converged),
        "unconverged_from": float(res.tau[excursions[0][0]]) if excursions else None,
        "not_converging_from": float(res.tau[flagged[0]]) if flagged else None,
        "modes_needed": record.modes_needed(),
        "max_abs_f1": float(np.abs(res.f[:, 0]).max()),
        "wall_time": wall,
        "cpu_time": cpu,
        "n_steps": res.n_steps,
        "max_step": max_step if max_step is not None else default_max_step(model),
        "cached": False,
    }
    out = Series(key=key, label=label, values=values, case=case, n_modes=n, info=info)
    _RUN_CACHE[memo] = copy.deepcopy(out)
    return out


def _paper_step(model):
    return min(PAPER_STEP, default_max_step(model))


def _viscoelastic(k1=K1, k2=K2, k3=K3):
    return make_material("three-parameter", ND(k1, k2, k3), scheme="linear")


# ---------------------------------------------------------------------------------------------
# Fig. 3: the relaxation modulus
# ---------------------------------------------------------------------------------------------

def fig3_relaxation(settings: Settings = FULL, k2: float = K2, span: float = 5.0) -> FigureData:
    """E(t)/E(0) = (1 - k2) + k2 exp(-k3 tau) of the three-parameter solid against k3 tau.

    Also gives the paper's physical time axis (E1 = E2 = 30 000 MPa, eta2 = 300 MPa day: relaxation
    time eta2 / (E1 + E2) = 0.005 day with the corrected eq. 13) and E in MPa.
    """
    x = np.linspace(0.0, span, 501)
    phi = three_parameter_relaxation(k2, 1.0)(x)
    t_relax_days = PAPER_ETA2_MPA_DAY / (PAPER_E1_MPA + PAPER_E2_MPA)
    series = [
        Series("k2_%g" % k2, f"three-parameter, k2 = {k2:g}", {"E_over_E0": phi}),
        Series("paper_units", "E1 = E2 = 30 000 MPa, eta2 = 300 MPa day",
               {"t_days": x * t_relax_days, "E_MPa": PAPER_E1_MPA * phi}),
    ]
    notes = [f"E(t)/E(0) -> 1 - k2 = {1 - k2:g} (the paper: 'approaches a steady state value E1/2'); "
             f"relaxation time eta2/(E1+E2) = {t_relax_days:g} day with the corrected eq. 13."]
    return FigureData("fig3", "Fig. 3: relaxation modulus of the three-parameter solid", "k3_tau", x,
                      series, panels=("E_over_E0",), notes=notes,
                      metrics={"value_at_1": float(np.interp(1.0, x, phi)),
                               "expected_at_1": (1 - k2) + k2 * math.exp(-1.0),
                               "relaxation_time_days": t_relax_days})


# ---------------------------------------------------------------------------------------------
# Fig. 4: two-, three- and four-term approximations
# ---------------------------------------------------------------------------------------------

def _fig4_model(n):
    return StringModel(n, _viscoelastic(), excitation=Constant(SPEED))


def fig4_modes(settings: Settings = FULL) -> FigureData:
    """The Fig. 4 case (k1 = 20, k2 = 0.5, k3 = 1000, c = 0.2, f1(0) = 0.01) with 2, 3, 4 modes,
    amplitudes f1..f4."""
    series = []
    for n in settings.fig4_modes:
        model = _fig4_model(n)
        series.append(run_case(f"N{n}", f"{n}-term", "Fig. 4 case", model, F1_SMALL, settings,
                           max_step=_paper_step(model), n_show=4))
    data = FigureData("fig4", "Fig. 4: two-, three- and four-term approximations "
                      "(k1=20, k2=0.5, k3=1000, c=0.2, f1(0)=0.01)", "tau", settings.tau, series,
                      panels=("f1", "f2", "f3", "f4"))
    _fill_missing_panels(data)
    return data


def _fill_missing_panels(data):
    """Modes a run does not have (f3, f4 of the two-term run) are NaN columns."""
    nan = np.full(data.x.shape, np.nan)
    for s in data.series:
        for p in data.panels:
            s.values.setdefault(p, nan)
        s.values = {p: s.values[p] for p in list(data.panels) + [k for k in s.values if k not in data.panels]}


# ---------------------------------------------------------------------------------------------
# Converged variants: the same case at several N
# ---------------------------------------------------------------------------------------------

def _mode_study(case_key, case, make_model, f1_0, settings, paper_n):
    """Runs of one case: the paper's N at the paper step, then the converged N at the automatic step."""
    model = make_model(paper_n)
    runs = [run_case(f"{case_key}_N{paper_n}", f"N = {paper_n} (paper)", case, model, f1_0, settings,
                 max_step=_paper_step(model))]
    for n in settings.converged_modes:
        runs.append(run_case(f"{case_key}_N{n}", f"N = {n}", case, make_model(n), f1_0, settings))
    finest = runs[-1].values["f1"]
    scale = float(np.abs(finest).max())
    for r in runs:
        r.info["diff_to_finest"] = float(np.abs(r.values["f1"] - finest).max()) / scale
    # the finest run's own estimate: its difference to the next-finest
    runs[-1].info["diff_to_next_finest"] = runs[-2].info["diff_to_finest"] if len(runs) > 1 else float("nan")
    for r in runs:
        r.label = _convergence_label(r)
    return runs


def _convergence_label(r: Series) -> str:
    base = r.label.split(" [")[0]
    few = f", steepening unchecked at N < {MIN_MODES}" if r.n_modes < MIN_MODES else ""
    if r.info.get("converged"):
        return base + f" [converged to {CONVERGENCE_TOLERANCE:g}{few}]"
    if r.info.get("not_converging_from") is not None:
        return base + f" [NOT converged: no N converges from tau = {r.info['not_converging_from']:.2f}]"
    return base + f" [NOT converged: above {CONVERGENCE_TOLERANCE:g} from tau = {r.info['unconverged_from']:.2f}{few}]"


def _converged_figure(name, title, settings, cases, f1_0, paper_n, notes=()):
    """cases: list of (case_key, case_label, make_model(n))."""
    series = []
    for key, label, make in cases:
        series += _mode_study(key, label, make, f1_0, settings, paper_n)
    data = FigureData(name, title, "tau", settings.tau, series, panels=("f1", "f2", "truncation"),
                      notes=list(notes), converged_variant=True)
    data.notes += _convergence_notes(data)
    return data


def _convergence_notes(data):
    notes = []
    for case in dict.fromkeys(s.case for s in data.series):
        runs = [s for s in data.series if s.case == case]
        fin = runs[-1]
        paper = runs[0]
        verdict = _verdict(fin)
        notes.append(f"{case}: finest N = {fin.n_modes} {verdict}; |N={fin.n_modes} - N={runs[-2].n_modes}| = "
                     f"{fin.info['diff_to_next_finest']:.2g} of max|f1|; the paper's N = {paper.n_modes} "
                     f"differs from N = {fin.n_modes} by {paper.info['diff_to_finest']:.2g} of max|f1|.")
    return notes


def _verdict(r: Series) -> str:
    """The estimate's verdict on one run, in words."""
    if r.info["converged"]:
        return f"converged (estimated truncation error <= {r.info['truncation_max']:.2g} of the peak amplitude)"
    text = (f"NOT converged to {CONVERGENCE_TOLERANCE:g} (estimated error above it from tau = "
            f"{r.info['unconverged_from']:.2f}, largest {r.info['truncation_max']:.2g}")
    if r.info["not_converging_from"] is not None:
        return text + f"; no N converges from tau = {r.info['not_converging_from']:.2f})"
    return text + f"; N = {r.info['modes_needed']} predicted to meet it)"


def fig4_converged(settings: Settings = FULL) -> FigureData:
    """The Fig. 4 case with the paper's four modes and with N = 16, 32, 64."""
    return _converged_figure("fig4_converged", "Fig. 4 case converged in N (k1=20, k3=1000, c=0.2, f1(0)=0.01)",
                             settings, [("fig4", "Fig. 4 case", _fig4_model)], F1_SMALL, settings.paper_modes)


# ---------------------------------------------------------------------------------------------
# Fig. 5: integral method (Lee-Rogers) at two steps against the differential method
# ---------------------------------------------------------------------------------------------

def fig5_time_step(settings: Settings = FULL) -> FigureData:
    """Lee-Rogers integral rule at steps 0.01 and 0.001 against the differential form (ETDRK4 at
    ``settings.reference_step``), Fig. 4 case, the paper's four modes; also our linear rule at 0.01."""
    n = settings.paper_modes
    exc = Constant(SPEED)
    ref_model = StringModel(n, make_material("three-parameter-differential", ND(K1, K2, K3)), excitation=exc)
    ref = run_case("differential", f"differential method (ETDRK4, step {settings.reference_step:g})", "Fig. 5",
               ref_model, F1_SMALL, settings, max_step=settings.reference_step, method="etdrk4")
    series = [ref]
    runs = [("lee_rogers_%g" % d, f"integral, Lee-Rogers, step {d:g}", "lee-rogers", d) for d in FIG5_STEPS]
    runs.append(("linear_0.01", "integral, linear rule (ours), step 0.01", "linear", 0.01))
    metrics = {}
    for key, label, scheme, d in runs:
        model = StringModel(n, make_material("three-parameter", ND(K1, K2, K3), scheme=scheme), excitation=exc)
        s = run_case(key, label, "Fig. 5", model, F1_SMALL, settings, max_step=d)
        err = np.abs(s.values["f1"] - ref.values["f1"])
        err2 = np.abs(s.values["f2"] - ref.values["f2"])
        s.values["err1"] = err
        s.values["err2"] = err2
        s.info["max_error_f1"] = float(err.max())
        s.info["max_error_f2"] = float(err2.max())
        metrics[key] = {"step": d, "scheme": scheme, "max_error_f1": float(err.max()),
                        "max_error_f2": float(err2.max())}
        series.append(s)
    ref.values["err1"] = np.zeros_like(ref.values["f1"])
    ref.values["err2"] = np.zeros_like(ref.values["f1"])
    # the reference's own error: against ETDRK4 at half its step
    metrics["reference_error_f1"] = float("nan")
    if settings.check_reference:
        half = run_case("check", "", "", ref_model, F1_SMALL, settings, max_step=0.5 * settings.reference_step,
                    method="etdrk4")
        metrics["reference_error_f1"] = float(np.abs(half.values["f1"] - ref.values["f1"]).max())
    e1, e2 = metrics["lee_rogers_0.01"]["max_error_f1"], metrics["lee_rogers_0.001"]["max_error_f1"]
    notes = [f"max |f1 - f1_differential|: Lee-Rogers {e1:.2g} at step 0.01, {e2:.2g} at 0.001 (ratio {e1 / e2:.0f}); "
             f"linear rule {metrics['linear_0.01']['max_error_f1']:.2g} at 0.01; reference error "
             + (f"{metrics['reference_error_f1']:.1g}." if settings.check_reference else "not measured (quick).")]
    return FigureData("fig5", "Fig. 5: integral method (Lee-Rogers) at steps 0.01, 0.001 vs differential method",
                      "tau", settings.tau, series, panels=("f1", "f2", "err1", "err2"), notes=notes, metrics=metrics)


# ---------------------------------------------------------------------------------------------
# Fig. 6: transport speed
# ---------------------------------------------------------------------------------------------

def _speed_model(c):
    return lambda n: StringModel(n, _viscoelastic(), excitation=Constant(c))


def _paper_cases(settings, cases, f1_0, n, title, name, notes=()):
    series = []
    for key, label, make in cases:
        model = make(n)
        series.append(run_case(key, label, label, model, f1_0, settings, max_step=_paper_step(model)))
    return FigureData(name, title, "tau", settings.tau, series, notes=list(notes))


def _fig6_cases():
    return [(f"c{c:g}", f"c = {c:g}", _speed_model(c)) for c in FIG6_SPEEDS]


def fig6_speed(settings: Settings = FULL) -> FigureData:
    """Transport speed c = 0.2, 0.5, 0.8 (Fig. 4 case otherwise), the paper's four modes."""
    return _paper_cases(settings, _fig6_cases(), F1_SMALL, settings.paper_modes,
                        "Fig. 6: transport speed c = 0.2, 0.5, 0.8 (N = %d)" % settings.paper_modes, "fig6")


def fig6_converged(settings: Settings = FULL) -> FigureData:
    """Fig. 6 cases converged in N."""
    return _converged_figure("fig6_converged", "Fig. 6 cases converged in N", settings, _fig6_cases(),
                             F1_SMALL, settings.paper_modes)


# ---------------------------------------------------------------------------------------------
# Fig. 7: the material parameter k3
# ---------------------------------------------------------------------------------------------

def _k3_model(k3):
    if k3 is None:
        mat = Elastic(K1 * math.sqrt(1.0 - K2))
    else:
        mat = _viscoelastic(k3=k3)
    return lambda n: StringModel(n, mat, excitation=Constant(SPEED))


def _fig7_cases():
    return [("elastic" if k3 is None else f"k3_{k3:g}",
             "elastic (k3 -> inf, modulus k1^2 (1-k2))" if k3 is None else f"k3 = {k3:g}",
             _k3_model(k3)) for k3 in FIG7_K3]


def fig7_k3(settings: Settings = FULL) -> FigureData:
    """k3 = elastic, 0.1, 1, 10 (Fig. 4 case otherwise), the paper's four modes."""
    return _paper_cases(settings, _fig7_cases(), F1_SMALL, settings.paper_modes,
                        "Fig. 7: material parameter k3 (N = %d)" % settings.paper_modes, "fig7")


def fig7_converged(settings: Settings = FULL) -> FigureData:
    """Fig. 7 cases converged in N."""
    return _converged_figure("fig7_converged", "Fig. 7 cases converged in N", settings, _fig7_cases(),
                             F1_SMALL, settings.paper_modes)


# ---------------------------------------------------------------------------------------------
# Fig. 8: the wave-speed ratio k1, f1(0) = 0.05
# ---------------------------------------------------------------------------------------------

def _k1_model(k1):
    mat = Elastic(0.0) if k1 == 0.0 else _viscoelastic(k1=k1)
    return lambda n: StringModel(n, mat, excitation=Constant(SPEED))


def _fig8_cases():
    return [(f"k1_{k1:g}", "linear (k1 = k3 = 0)" if k1 == 0.0 else f"k1 = {k1:g}", _k1_model(k1))
            for k1 in FIG8_K1]


FIG8_NOTE = ("f1(0) = 0.05 at k1 = 20, 25 is in the wave-steepening regime of the local-strain model "
             "(docs/model.md 6): no N <= 64 converges; the curves are the paper's setting, not a converged answer.")


def fig8_k1(settings: Settings = FULL) -> FigureData:
    """k1 = 0 (linear), 20, 25 with f1(0) = 0.05, the paper's four modes."""
    return _paper_cases(settings, _fig8_cases(), F1_LARGE, settings.paper_modes,
                        "Fig. 8: wave-speed ratio k1, f1(0) = 0.05 (N = %d)" % settings.paper_modes, "fig8",
                        notes=[FIG8_NOTE])


def fig8_converged(settings: Settings = FULL) -> FigureData:
    """Fig. 8 cases at N = 16, 32, 64 (not converged for k1 > 0)."""
    return _converged_figure("fig8_converged", "Fig. 8 cases at increasing N (f1(0) = 0.05)", settings,
                             _fig8_cases(), F1_LARGE, settings.paper_modes, notes=[FIG8_NOTE])


# ---------------------------------------------------------------------------------------------
# Figs. 9 and 10: harmonic transport speed
# ---------------------------------------------------------------------------------------------

def _harmonic_model(b1, omega0):
    return lambda n: StringModel(n, _viscoelastic(), excitation=Harmonic(B0, b1, omega0))


def _harmonic_cases(b1s, omega0):
    return [(f"b1_{b1:g}", f"b1 = {b1:g}", _harmonic_model(b1, omega0)) for b1 in b1s]


def _supercritical_notes(b1s, omega0, tau_end):
    notes = []
    for b1 in b1s:
        if B0 + abs(b1) >= 1.0:
            exc = Harmonic(B0, b1, omega0)
            iv = supercritical_intervals(exc, tau_end)
            period = 2 * math.pi / omega0
            share = math.acos((1.0 - B0) / b1) / math.pi if b1 else 0.0
            notes.append(f"b1 = {b1:g}: b0 + b1 = {B0 + b1:g} >= 1, the speed is supercritical (c >= 1) for "
                         f"{100 * share:.1f} % of each period {period:.3f} ({len(iv)} intervals in [0, {tau_end:g}], "
                         f"first {iv[0][0]:.3f}-{iv[0][1]:.3f}, shaded); the linearized string has no "
                         f"restoring stiffness there and its Galerkin growth rate rises with N.")
    return notes


def _harmonic_figure(name, title, b1s, omega0, settings, converged):
    cases = _harmonic_cases(b1s, omega0)
    notes = _supercritical_notes(b1s, omega0, settings.tau_end) + [
        "f1(0) = 0.05 at k1 = 20 is in the wave-steepening regime (docs/model.md 6): not converged for any N <= 64."]
    if converged:
        data = _converged_figure(name + "_converged", title + " at increasing N", settings, cases, F1_LARGE,
                                 settings.harmonic_modes, notes=notes)
    else:
        data = _paper_cases(settings, cases, F1_LARGE, settings.harmonic_modes,
                            title + " (N = %d, eq. 15)" % settings.harmonic_modes, name, notes=notes)
    data.metrics["supercritical"] = {f"b1_{b1:g}": supercritical_intervals(Harmonic(B0, b1, omega0), settings.tau_end)
                                     for b1 in b1s if B0 + abs(b1) >= 1.0}
    data.metrics["Omega0"] = omega0
    return data


def fig9_harmonic(settings: Settings = FULL) -> FigureData:
    """c = 0.5 + b1 sin(Omega0 tau), Omega0 = pi sqrt(1 - b0^2), b1 = 0, 0.4, 0.6, f1(0) = 0.05, two modes."""
    return _harmonic_figure("fig9", "Fig. 9: c = 0.5 + b1 sin(Omega0 tau), Omega0 = pi sqrt(1-b0^2)",
                            FIG9_B1, FIG9_OMEGA0, settings, converged=False)


def fig9_converged(settings: Settings = FULL) -> FigureData:
    """Fig. 9 cases at N = 16, 32, 64."""
    return _harmonic_figure("fig9", "Fig. 9 cases", FIG9_B1, FIG9_OMEGA0, settings, converged=True)


def fig10_harmonic(settings: Settings = FULL) -> FigureData:
    """c = 0.5 + b1 sin(Omega0 tau), Omega0 = 2 pi sqrt(1 - b0^2), b1 = 0, 0.3, 0.4, f1(0) = 0.05, two modes."""
    return _harmonic_figure("fig10", "Fig. 10: c = 0.5 + b1 sin(Omega0 tau), Omega0 = 2 pi sqrt(1-b0^2)",
                            FIG10_B1, FIG10_OMEGA0, settings, converged=False)


def fig10_converged(settings: Settings = FULL) -> FigureData:
    """Fig. 10 cases at N = 16, 32, 64."""
    return _harmonic_figure("fig10", "Fig. 10 cases", FIG10_B1, FIG10_OMEGA0, settings, converged=True)


#: Figure name -> data function (Settings -> FigureData), in the paper's order.
FIGURES = {
    "fig3": fig3_relaxation,
    "fig4": fig4_modes, "fig4_converged": fig4_converged,
    "fig5": fig5_time_step,
    "fig6": fig6_speed, "fig6_converged": fig6_converged,
    "fig7": fig7_k3, "fig7_converged": fig7_converged,
    "fig8": fig8_k1, "fig8_converged": fig8_converged,
    "fig9": fig9_harmonic, "fig9_converged": fig9_converged,
    "fig10": fig10_harmonic, "fig10_converged": fig10_converged,
}


def select_figures(which=None) -> list:
    """Figure names for ``which``: None (all), or names of FIGURES and/or paper figure numbers
    (3..10, meaning the figure and its converged variant)."""
    if which is None:
        return list(FIGURES)
    if isinstance(which, (str, int)):
        which = [which]
    names = []
    for w in which:
        if isinstance(w, (int, np.integer)) or (isinstance(w, str) and w.isdigit()):
            found = [n for n in FIGURES if n == f"fig{int(w)}" or n == f"fig{int(w)}_converged"]
        else:
            found = [w] if w in FIGURES else []
        if not found:
            raise ValueError(f"which must name figures in {list(FIGURES)} or paper figure numbers 3-10, got {w!r}")
        names += [n for n in found if n not in names]
    return [n for n in FIGURES if n in names]


def compute_figure(name: str, quick: bool = False, settings: Settings | None = None) -> FigureData:
    """Data of one figure.

    Parameters
    ----------
    name : str
        A key of FIGURES.
    quick : bool
        QUICK instead of FULL settings.
    settings : Settings, optional
        Overrides ``quick``.

    Returns
    -------
    FigureData
        ``metrics["wall_time"]`` and ``metrics["cpu_time"]`` [s] are added (memoized runs cost ~0).
    """
    if name not in FIGURES:
        raise ValueError(f"name must be one of {list(FIGURES)}, got {name!r}")
    settings = settings_for(quick) if settings is None else settings
    start, cpu = time.perf_counter(), time.process_time()
    data = FIGURES[name](settings)
    data.metrics["wall_time"] = time.perf_counter() - start
    data.metrics["cpu_time"] = time.process_time() - cpu
    return data


def compute_figures(which=None, quick: bool = False, progress=None) -> dict:
    """Data of the selected figures without writing anything.

    Parameters
    ----------
    which : see :func:`reproduce_figures`
    quick : bool
    progress : callable, optional
        ``progress(name, done, total)`` after each figure.

    Returns
    -------
    dict of str to FigureData
        In the paper's order.
    """
    names = select_figures(which)
    out = {}
    for k, name in enumerate(names):
        out[name] = compute_figure(name, quick=quick)
        if progress is not None:
            progress(name, k + 1, len(names))
    return out
