"""Studies users run, measurement separated from rendering.

Measurement: ``tasks`` (the one task runner: serial or Dask, retries, progress, failure reports),
``sweep`` (resumable results tables on it), ``belt`` (the belt-drive resonance study), ``stability_maps``
(charts, saturation runs, the paper's Figs. 9-10), ``figures`` (the paper's Figs. 3-10) and
``report`` (the validation checks). Rendering: ``belt_output``, ``stability_output``,
``figure_output`` (PNG and CSV), ``report_page`` and ``markdown`` (VALIDATION.md), on the
backend-free canvases of ``plotting``.
"""
