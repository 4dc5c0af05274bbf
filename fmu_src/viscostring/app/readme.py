"""Keep the README's FMU variable table generated from the table the FMU is built from.

    python -m viscostring.app.readme README.md      # rewrite the table between the markers
"""

from __future__ import annotations

import sys
from pathlib import Path

START, END = "<!-- fmu-table:start -->", "<!-- fmu-table:end -->"


def fmu_table_markdown(n_modes: int = 4) -> str:
    """Markdown table of the ViscoelasticString variables for a build with ``n_modes`` modes."""
    from ..fmi.docs import markdown_table
    from ..fmi.string_table import STRING_FMU
    return markdown_table(STRING_FMU, {"n_modes": n_modes}).strip()


def render(text: str, n_modes: int = 4) -> str:
    """``text`` with the block between the markers replaced by the generated table."""
    try:
        head, rest = text.split(START, 1)
        _, tail = rest.split(END, 1)
    except ValueError:
        raise ValueError(f"README has no {START} ... {END} block") from None
    return f"{head}{START}\n{fmu_table_markdown(n_modes)}\n{END}{tail}"


def update(path) -> bool:
    """Rewrite the table in the file at ``path``; True if it changed."""
    path = Path(path)
    old = path.read_text()
    new = render(old)
    if new != old:
        path.write_text(new)
    return new != old


if __name__ == "__main__":
    changed = update(sys.argv[1] if len(sys.argv) > 1 else "README.md")
    print("README table updated" if changed else "README table already up to date")
