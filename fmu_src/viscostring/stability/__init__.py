"""Floquet stability of the linearized travelling string under periodic speed and tension (docs/model.md 3, 7.5-7.7).

The package is split by concern; every public name is re-exported here, so import from
``viscostring.stability`` itself:

- ``operator``: the linear Galerkin system as a Hamiltonian generator (:class:`LinearizedString`);
- ``magnus``: the batched sixth-order Magnus monodromy and matrix exponential;
- ``harmonic``: monodromy matrices of many Harmonic parameter points (:func:`monodromy_batch`);
- ``floquet``: multipliers, growth rates, participating modes (:func:`floquet`, :func:`summarize`);
- ``charts``: planes of parameters computed row by row (:class:`ChartSpec`, :func:`stability_chart`);
- ``tongues``: measured tongue edges and the first-order and ladder theories;
- ``continuum``: the exact continuum round-trip map under speed fluctuation;
- ``transients``: linear transients and growth-rate fits (the independent checks).
"""

from .charts import CHART_FIELDS, Chart, ChartSpec, assemble_chart, chart_rows, stability_chart
from .continuum import CONTINUUM_GROWTH_TOL, continuum_chart, round_trip_map
from .floquet import (UNSTABLE_LOG_MULTIPLIER, FloquetResult, FloquetSummary, floquet, monodromy,
                      sine_mode_energy, summarize, travelling_mode_shares)
from .harmonic import PARAMETERS, BatchMonodromy, harmonic_period, monodromy_batch, step_counts
from .magnus import MAGNUS_STEP_NORM, MIN_STEPS_PER_CYCLE, expm_batch
from .operator import LinearizedString
from .tongues import (Tongue, measure_tongue, tension_tongue_ladder, tension_tongue_theory,
                      tongue_edges)
from .transients import fit_floquet_growth, fit_growth_rate, linear_transient, modal_amplitude

__all__ = [
    "LinearizedString", "expm_batch", "MAGNUS_STEP_NORM", "MIN_STEPS_PER_CYCLE",
    "PARAMETERS", "BatchMonodromy", "harmonic_period", "monodromy_batch", "step_counts",
    "UNSTABLE_LOG_MULTIPLIER", "FloquetResult", "FloquetSummary", "floquet", "monodromy",
    "sine_mode_energy", "summarize", "travelling_mode_shares",
    "CHART_FIELDS", "Chart", "ChartSpec", "assemble_chart", "chart_rows", "stability_chart",
    "Tongue", "measure_tongue", "tension_tongue_ladder", "tension_tongue_theory", "tongue_edges",
    "CONTINUUM_GROWTH_TOL", "continuum_chart", "round_trip_map",
    "fit_floquet_growth", "fit_growth_rate", "linear_transient", "modal_amplitude",
]
