"""The FMU's documentation/index.html and the README's variable table, both from the table."""

from __future__ import annotations

import html
from typing import Mapping

from .table import ModelInfo, Variable

_CSS = ("body{font-family:sans-serif;max-width:62em;margin:2em auto;line-height:1.45}"
        "table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:.25em .5em;"
        "vertical-align:top}th{background:#eee}code,pre{background:#f6f6f6}")


def _start_text(var: Variable, config: Mapping[str, int]) -> str:
    if var.start is None:
        return ""
    if var.size is None:
        value = var.start
        return repr(float(value)) if var.type == "Real" else str(value)
    n = config[var.size]
    values = [var.start(i) if callable(var.start) else var.start for i in range(1, n + 1)]
    if len(set(values)) == 1:
        return f"{values[0]!r} (all)"
    first = values[0]
    rest = set(values[1:])
    if len(rest) == 1:
        return f"{first!r} for [1], {rest.pop()!r} for the others"
    return ", ".join(repr(v) for v in values)


def rows(info: ModelInfo, config: Mapping[str, int] | None = None) -> list[dict]:
    """One dict per table row (arrays collapsed to ``name[1..N]``), in table order."""
    config = info.resolve_config(config)
    out = []
    for var in info.variables:
        name = var.name if var.size is None else f"{var.name}[1..{config[var.size]}]"
        desc = var.description.replace("_{i}", "_n").replace("{i}", "n")
        out.append({
            "name": name, "type": var.type, "causality": var.causality,
            "variability": var.variability, "unit": var.unit or "",
            "start": _start_text(var, config),
            "range": var.range_text() if var.causality in ("input", "parameter") else "",
            "description": desc,
        })
    return out


_COLUMNS = ("name", "causality", "type", "unit", "start", "range", "description")


def markdown_table(info: ModelInfo, config: Mapping[str, int] | None = None) -> str:
    """The variable table as GitHub markdown (for the README)."""
    lines = ["| " + " | ".join(_COLUMNS) + " |", "|" + "---|" * len(_COLUMNS)]
    for row in rows(info, config):
        cells = [f"`{row['name']}`"] + [row[c].replace("|", "\\|") for c in _COLUMNS[1:]]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


#: Backends an FMU is built with, and how the page introduces each.
BACKENDS = {
    "pythonfmu": "FMI 2.0 co-simulation",
    "native": "FMI 2.0 co-simulation, native build (C code: no Python at run time; the "
              "sources/ folder holds every C file, so it rebuilds on other platforms)",
}


def sections(info: ModelInfo, backend: str = "pythonfmu") -> list[tuple[str, str]]:
    """The (title, body template) sections of the page for ``backend``: the table's
    documentation, with the native build's own sections in place of those with its titles."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {sorted(BACKENDS)}, got {backend!r}")
    out = list(info.documentation)
    if backend == "native":
        titles = [title for title, _ in out]
        for title, body in info.native_documentation:
            if title in titles:
                out[titles.index(title)] = (title, body)
            else:
                out.append((title, body))
    return out


def documentation_html(info: ModelInfo, config: Mapping[str, int] | None = None, *,
                       backend: str = "pythonfmu") -> str:
    """documentation/index.html: the model, usage notes and every variable.

    ``backend`` ("pythonfmu" or "native") picks the sections that differ between the builds
    (errors and statuses); the variables and the model are the same for both.
    """
    config = info.resolve_config(config)
    values = dict(info.documentation_values(config)) if info.documentation_values else {}
    body_sections = sections(info, backend)
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(info.model_name)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{html.escape(info.model_name)}</h1>",
        f"<p>{html.escape(info.description)}</p>",
        f"<p>{html.escape(BACKENDS[backend])}. Build options: "
        + ", ".join(f"<code>{html.escape(k)} = {v}</code>" for k, v in config.items())
        + (f". Version {html.escape(str(info.version))}." if info.version else ".") + "</p>",
    ]
    for title, body in body_sections:
        parts.append(f"<h2>{html.escape(title)}</h2>")
        parts.append(body.format(**values))
    parts.append("<h2>Variables</h2>")
    parts.append("<p>Units are SI; \"1\" marks a nondimensional quantity. Ranges are checked by "
                 "the FMU (see Errors, statuses and logging).</p>")
    parts.append("<table><tr>" + "".join(f"<th>{c}</th>" for c in _COLUMNS) + "</tr>")
    for row in rows(info, config):
        cells = [f"<code>{html.escape(row['name'])}</code>"]
        cells += [html.escape(row[c]) for c in _COLUMNS[1:]]
        parts.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    parts.append("</table>")
    de = info.default_experiment
    if de:
        parts.append("<h2>Default experiment</h2><p>"
                     + ", ".join(f"{html.escape(k)} = {v:g}{'' if k == 'tolerance' else ' s'}"
                                 for k, v in de.items()) + "</p>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"
