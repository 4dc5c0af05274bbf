"""Run a Case with the core solver or through the ViscoelasticString FMU (fmpy), and write the
results as CSV and PNG. Orchestration and I/O only: the physics is in the core modules."""

from __future__ import annotations

import csv
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from .case import Case
from ..fmi.carried_kernel import backend_of_message
from ..core.truncation import TruncationRecord, estimate_to_array
from ..studies.plotting import subplots

ENGINES = ("fmu", "core")
#: The string FMU's estimated truncation error (relative to the peak amplitude).
FMU_ERROR = "truncation_error"
#: The words that open the string FMU's convergence warnings (core.truncation.crossing_text).
FMU_WARNING_HEAD = "modal series not converged"


@dataclass
class RunResult:
    """Time series of one run.

    Attributes
    ----------
    t : ndarray, shape (K,)
        Time [s].
    f : ndarray, shape (K, N)
        Nondimensional modal amplitudes.
    w_mid : ndarray, shape (K,)
        Midspan displacement [m].
    engine : str
        "core" or "fmu".
    truncation : TruncationRecord or None
        The estimated truncation error in N at each output (core engine; docs/truncation.md).
    truncation_error : ndarray, shape (K,) or None
        The FMU's ``truncation_error`` output (fmu engine): the estimate relative to the peak
        amplitude, what ``tolerance`` is compared with.
    tolerance : float
        The convergence tolerance of the run (fmu engine; the core's is ``truncation.tolerance``).
    fmu_warnings : list of str
        The FMU's convergence warnings, as it logged them (fmu engine).
    backend : str
        What stepped: "c" (the compiled kernel) or "numpy"; for the FMU as its instance said.
    backend_note : str
        The FMU's message about it (empty for the core).
    """

    t: np.ndarray
    f: np.ndarray
    w_mid: np.ndarray
    engine: str
    truncation: TruncationRecord | None = None
    truncation_error: np.ndarray | None = None
    tolerance: float = math.nan
    fmu_warnings: list = None
    backend: str = ""
    backend_note: str = ""

    @property
    def converged(self) -> bool:
        """The estimate within the case's tolerance at every output."""
        return not bool(np.any(self.exceeded()))

    def exceeded(self) -> np.ndarray:
        """Mask (K,) of the outputs where the estimate exceeds the tolerance."""
        if self.truncation is not None:
            return self.truncation.peak_error > self.truncation.tolerance
        return self.truncation_error > self.tolerance

    @property
    def peak_error(self) -> np.ndarray:
        """The estimated truncation error relative to the peak amplitude at each output, (K,)."""
        return self.truncation.peak_error if self.truncation is not None else self.truncation_error


def run_core(case: Case, progress: Callable[[int, int], None] | None = None) -> RunResult:
    """Integrate the case with the core solver (continuous speed and tension programme)."""
    span = case.span()
    t = case.times()
    f = np.empty((t.size, case.modes))
    w_mid = np.empty(t.size)
    tau = np.empty(t.size)
    rows = None
    for k, tk in enumerate(t):
        span.advance_to(float(tk))
        f[k], w_mid[k], tau[k] = span.f, span.w_mid, span.stepper.tau
        row = estimate_to_array(span.truncation)
        rows = np.empty((t.size, row.size)) if rows is None else rows
        rows[k] = row
        if progress is not None:
            progress(k + 1, t.size)
    return RunResult(t, f, w_mid, "core", TruncationRecord(tau, rows, case.convergence_tolerance),
                     backend=span.stepper.backend)


def convergence_messages(result: RunResult, case: Case) -> list[str]:
    """The warnings of a run (one per crossing of the tolerance), times in seconds."""
    if result.truncation is None:            # the FMU's own warnings, in the core's words
        return list(result.fmu_warnings or [])
    phys = case.physical()
    return result.truncation.messages(local_strain=case.strain == "local",
                                      time_text=lambda tau: f"t = {phys.t(tau):.4g} s")


def input_signals(case: Case) -> np.ndarray:
    """Structured input array (time, speed, acceleration, tension) for fmpy.simulate_fmu,
    sampled at the communication points."""
    t = case.times()
    sig = np.zeros(t.size, dtype=[("time", float), ("speed", float), ("acceleration", float), ("tension", float)])
    sig["time"] = t
    sig["speed"] = case.speed_at(t)
    sig["acceleration"] = case.acceleration_at(t)
    sig["tension"] = case.tension_at(t)
    return sig


def fmu_mode_count(fmu_path) -> int:
    """Mode count N of a built ViscoelasticString FMU (number of f[n] outputs)."""
    from fmpy import read_model_description
    md = read_model_description(str(fmu_path))
    return sum(1 for v in md.modelVariables if v.name.startswith("f[") and v.causality == "output")


def fmu_start_values(case: Case, fmu_path) -> dict:
    """The case's start values for the parameters the FMU declares; a case setting that the FMU
    cannot take (a parameter it does not have, at a value other than the built-in one) is an error."""
    from fmpy import read_model_description
    declared = {v.name for v in read_model_description(str(fmu_path)).modelVariables}
    values = case.fmu_start_values()
    defaults = Case().fmu_start_values()
    missing = sorted(k for k in values if k not in declared and values[k] != defaults.get(k))
    if missing:
        raise ValueError(f"the FMU {str(fmu_path)!r} has no parameter {', '.join(missing)} (the case sets "
                         + ", ".join(f"{k} = {getattr(case, k, values[k])!r}" for k in missing)
                         + "): run with the core engine (--engine core)")
    return {k: v for k, v in values.items() if k in declared}


def run_fmu(case: Case, fmu_path, progress: Callable[[int, int], None] | None = None) -> RunResult:
    """Run the case through a built ViscoelasticString FMU with fmpy.simulate_fmu (co-simulation,
    communication step = case.output_interval, inputs held over each step)."""
    from fmpy import simulate_fmu
    n_fmu = fmu_mode_count(fmu_path)
    if n_fmu != case.modes:
        raise ValueError(f"modes = {case.modes} but the FMU {str(fmu_path)!r} was built with {n_fmu} modes "
                         f"(rebuild with: python build_fmu.py --modes {case.modes})")
    t = case.times()
    names = [f"f[{i + 1}]" for i in range(case.modes)] + ["w_mid", FMU_ERROR]
    total = t.size
    def step_cb(time, recorder):
        progress(min(total, int(round(time / case.output_interval)) + 1), total)
        return True

    said: list[tuple[str, str]] = []        # (backend, message) of the instance's backend message
    warned: list[str] = []                  # its convergence warnings

    def logger(env, instance, status, category, message):
        text = message.decode(errors="replace")
        backend = backend_of_message(text)
        if backend is not None:
            said.append((backend, text))
        head = text.find(FMU_WARNING_HEAD)
        if head >= 0:
            warned.append(text[head:])

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = simulate_fmu(str(fmu_path), start_values=fmu_start_values(case, fmu_path), input=input_signals(case),
                           output=names, stop_time=float(t[-1]), output_interval=case.output_interval,
                           step_finished=None if progress is None else step_cb,
                           debug_logging=True, logger=logger)
    if res["time"].size < t.size or not math.isclose(res["time"][-1], t[-1], rel_tol=1e-9, abs_tol=1e-12):
        raise RuntimeError(f"the FMU stopped early at t = {res['time'][-1]:.6g} s of {t[-1]:.6g} s "
                           f"(a step failed; run with the core engine or see the FMU log)")
    f = np.column_stack([res[n] for n in names[:case.modes]])
    backend, note = said[0] if said else ("", "the FMU did not say what steps it (built before it carried the kernel?)")
    return RunResult(res["time"], f, res["w_mid"], "fmu", truncation_error=res[FMU_ERROR],
                     tolerance=case.convergence_tolerance, fmu_warnings=warned, backend=backend,
                     backend_note=note)


def write_csv(result: RunResult, path) -> Path:
    """CSV with columns t_s, f1..fN, w_mid_m and the convergence columns: truncation_error (the
    estimated max_x |w_N - w| / max_x |w_N|) and truncation_error_peak (relative to the peak
    amplitude, what the tolerance is compared with); the fmu engine writes the FMU's
    truncation_error, which is the latter, as truncation_error_peak."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    N = result.f.shape[1]
    if result.truncation is not None:
        extra_names = ["truncation_error", "truncation_error_peak"]
        extra = np.column_stack([result.truncation.error, result.truncation.peak_error])
    else:
        extra_names, extra = ["truncation_error_peak"], result.truncation_error[:, None]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t_s"] + [f"f{i + 1}" for i in range(N)] + ["w_mid_m"] + extra_names)
        for k in range(result.t.size):
            w.writerow([f"{result.t[k]:.9g}"] + [f"{v:.10g}" for v in result.f[k]]
                       + [f"{result.w_mid[k]:.10g}"] + [f"{v:.4g}" for v in extra[k]])
    return path


def _shade(ax, t, mask) -> None:
    """Shade the stretches of ``t`` where ``mask`` holds."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    for a, b in zip(edges[::2], edges[1::2]):
        ax.axvspan(t[a], t[min(b, t.size - 1)], color="tab:red", alpha=0.15, lw=0)


def plot_amplitudes(result: RunResult, case: Case, path) -> Path:
    """PNG of the modal amplitudes against time, one panel per mode (up to 4), midspan, and the
    estimated truncation error with the tolerance; shaded where the estimate exceeds it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    n_panels = min(4, result.f.shape[1])
    fig, axes = subplots(n_panels + 2, 1, figsize=(8, 1.8 * (n_panels + 2)), sharex=True)
    t_ms = 1e3 * result.t
    bad = result.exceeded()
    for i in range(n_panels):
        axes[i].plot(t_ms, result.f[:, i], lw=1)
        axes[i].set_ylabel(f"f{i + 1}")
    axes[n_panels].plot(t_ms, 1e3 * result.w_mid, lw=1, color="k")
    axes[n_panels].set_ylabel("w(L/2) [mm]")
    ax = axes[-1]
    tolerance = result.truncation.tolerance if result.truncation is not None else result.tolerance
    ax.semilogy(t_ms, result.peak_error, lw=1, color="tab:blue", label="estimated error / peak amplitude")
    ax.axhline(tolerance, color="tab:red", ls=":", lw=1, label="tolerance")
    ax.set_ylabel("truncation error")
    ax.legend(fontsize=7, loc="upper left")
    for a in axes:
        a.grid(alpha=0.3)
        if bad.any():
            _shade(a, t_ms, bad)
    axes[-1].set_xlabel("t [ms]")
    p = case.physical().to_nondimensional()
    if result.converged:
        status = f"converged in N to {tolerance:g}"
    else:
        status = f"NOT converged in N to {tolerance:g} (shaded)"
    axes[0].set_title(f"{case.material}, {case.strain} strain, {case.frame} frame, N = {case.modes} "
                      f"({result.engine} engine), "
                      f"k1 = {p.k1:.3g}, k2 = {p.k2:.3g}, k3 = {p.k3:.4g}\n"
                      f"speed {case.speed:.4g} m/s, tension {case.tension:.4g} N; {status}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    return path
